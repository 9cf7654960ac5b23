// bgsim: the command-line front end. Thin by design: arguments → library calls → exit code.
//
// Exit codes: 0 success, 1 the model has errors (diagnostics printed), 2 bad command line,
// 4 an output file could not be written.

#include <unistd.h>
#include <array>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <new>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bondgraph/causality.hpp"
#include "bondgraph/diagram.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/examples.hpp"
#include "bondgraph/export.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/road.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/suggest.hpp"
#include "common.hpp"
#include "equations_text.hpp"
#include "interrupt.hpp"
#include "plot.hpp"

namespace bgsim {

namespace {

constexpr std::string_view kUsage = R"(usage: bgsim <command> [arguments]

MODEL may be - (the model on stdin); -o - writes to stdout, everything else goes to stderr.

commands:
  check MODEL [--set NAME=VALUE]...
        parse and check a .bg model, assign causality, print a summary
  fmt FILE...|- [--check] [-o OUT|-]
        rewrite .bg files in canonical form (docs/language.md, "Canonical form"), each in place
        and atomically when it changes; --check writes nothing and exits 1 naming the files that
        would change, with their first differing line; -o writes one FILE's canonical form to
        OUT, or to stdout for -; FILE - reads stdin and writes its canonical form to stdout
  equations MODEL [--format F] [-o FILE] [--set NAME=VALUE]...
        derive the state equations; F is text (default), json, latex, c or octave;
        with -o the result is written to FILE (for c: FILE.c and FILE.h), atomically
  simulate MODEL [-o FILE.csv|FILE.json|-] [--t-end T] [--dt DT] [--solver S] [--rtol R] [--atol A]
           [--max-step H] [--initial-step H] [--init STATE=VALUE]... [--state-atol STATE=A]...
           [--set NAME=VALUE]... [--max-rows N] [--precision N] [--output NAME,...] [--states]
           [--plot FILE.svg|png|pdf [--overlay]] [--stats] [--summary [--settle T]] [--speed V]
        simulate with SUNDIALS (solvers: cvode-bdf, cvode-adams, arkode-erk, rk4, ida; or exact,
        a linear model on harmonic inputs solved exactly); writes t and
        the model's outputs (its states when it has none), or the outputs and states of --output,
        and with --states every state and algebraic variable too; only those are computed; as CSV
        to stdout or FILE, or as JSON with the run's metadata for FILE.json, streamed as the run goes;
        numbers are the shortest text that reads back exactly, or N significant digits (like
        %.Ng) with --precision N; a solver failure keeps the results so far and exits with 3;
        --summary prints min, max, mean and RMS (from --settle on); --plot draws with gnuplot, one
        panel per column or overlaid; a progress bar on a terminal for runs over a second;
        an output grid (t_end / dt) that floating point cannot represent, or of more than N rows
        (--max-rows, default 10000000), is refused before integrating (exit 1)
        every command that takes --set takes --input NAME=EXPRESSION (repeatable; not
        response): a signal defined, or the model's own replaced, read as `input NAME = ...`
        simulate, response and rms take --speed V (m/s, or with a unit: 80km/h): the speed of
        every iso8608 road, set through the parameter its `speed =` names, so that the delays
        written with it follow; and they warn when a road's band stops below a mode that the
        outputs see
  road [--class A..H] [--convention paper|mean] [--length L] [--harmonics N] [--seed S]
       [--speed V [--t-end T] [--dt DT]] [--dx DX] [-o FILE.csv]
        an ISO 8608 road: the profile (x, h) every DX metres over the road length, or with
        --speed [m/s] the time signal (t, z, zdot) seen by a wheel
  draw MODEL -o FILE.svg|FILE.png|FILE.pdf|FILE.dot|- [--set NAME=VALUE]...
        draw the bond graph with Graphviz: half-arrows for power, causal strokes,
        conflicts in red
  demo [quarter-car | chain N] [--format F] [-o FILE]
        the same for a built-in model
  beam SPEC.json [-o MODEL.bg] [--check]
        generate the modal bond graph of a flexible chassis on suspensions from its JSON
        spec (docs/truck-study.md); --check exits 1 when MODEL.bg is not what SPEC generates
  modes MODEL [--json] [-o FILE] [--set NAME=VALUE]...
        eigenvalues of A: natural and damped frequencies, damping ratios, the dominant state,
        mode shapes at the displacement outputs; zero eigenvalues listed apart
        modes, response and rms take [--at NAME=VALUE,...]: a nonlinear model is linearised
        about that operating point (states by name, units allowed; the initial state
        elsewhere; inputs at t = 0), which is printed
  response MODEL --input NAME --output NAME[,NAME...] [--f-min F] [--f-max F] [--points N]
           [--json] [-o FILE] [--plot FILE.svg|png|pdf] [--speed V]
        frequency response (magnitude, phase) on a logarithmic grid, CSV by default
  rms MODEL [--road iso8608] [--class A..H] [--speed V] [--convention paper|mean]
      [--band N_MIN,N_MAX] [--output NAME,...] [--weighting none|wk|wd]
      [--method integral|harmonics] [--json] [--psd FILE.csv] [--psd-plot FILE.svg]
        stationary RMS of the outputs on the model's ISO 8608 road, exactly in the frequency
        domain (axle delays included); with wk or wd the ISO
        2631-1 weighted RMS and the comfort reaction of acceleration outputs
  study STUDY.json [-o DIR] [--jobs N]
        the truck study: sine test, random-road grid (time domain and spectral), comfort;
        writes CSV, Markdown tables, plots and report.md into DIR
  sweep SWEEP.json [-o DIR] [--jobs N] [--no-progress] [--no-plots] [--resume]
        a sweep of a .bg model (docs/sweeps.md): axes of parameters, settings, road class and
        seeds (lists, grids, Latin hypercube and random samples); per case spectral RMS, modes,
        ISO 2631-1 comfort, time-domain RMS/peak/min/max over a window; writes table.csv,
        table.json (units, metadata, groups), summary.csv (mean and 95 % interval over the
        seeds) and plots for one or two axes into DIR, atomically; N threads; bgsim-mpi under
        mpirun spreads the cases over the ranks (the same files); 3 when a case failed;
        finished cases go to DIR.checkpoint as they end, and --resume runs only the cases an
        interrupted run of the same sweep file and model left
  help [COMMAND]    show this text, or a command's
  version           print the version

exit codes: 0 success, 1 model errors or causality conflicts, 2 bad command line,
            3 the solver failed, 4 an output file could not be written (or Graphviz failed)
            (a value given with --set, --t-end, --dt, --solver, ... is part of the model: its
            mistakes are model errors, 1, reported like the model's own)
)";

// Prints the result of a derivation in the requested format, with the model's units.
int write_equations(const bondgraph::EquationSystem& system, const bondgraph::Model* model,
                    const Options& o, const std::string& text_header) {
  if (o.format == "text") return emit(text_header + equations_text(system), o.file);
  const bondgraph::UnitOf units =
      model ? bondgraph::quantity_units(*model, system) : bondgraph::UnitOf{};
  if (o.format == "json") {
    return emit_stream(
        [&](std::ostream& out) {
          bondgraph::export_json(system, out, units);
          return true;
        },
        o.file);
  }
  if (o.format == "latex") return emit(bondgraph::export_latex(system), o.file);
  const std::string stem = o.file ? std::filesystem::path(*o.file).stem().string()
                                  : (o.format == "c" ? "model" : "model_rhs");
  if (o.format == "octave") return emit(bondgraph::export_octave(system, stem, units), o.file);
  const std::string header_file = o.file ? stem + ".h" : std::string();
  const bondgraph::CExport c = bondgraph::export_c(system, stem, header_file, units);
  if (!o.file) {
    std::cout << c.header << '\n' << c.source;
    return 0;
  }
  const std::filesystem::path base = std::filesystem::path(*o.file).replace_extension();
  const int rc = emit(c.header, base.string() + ".h");
  return rc != 0 ? rc : emit(c.source, base.string() + ".c");
}

// Loads a model file; on errors prints them with their source lines and returns nothing.
int check(const std::vector<std::string>& args) {
  const Options o = parse_options(args, true);
  bondgraph::SourceManager sources;
  const auto model = load(o, sources);
  if (!model) return 1;
  const bondgraph::BondGraph& g = model->graph;
  const bondgraph::CausalityResult r = bondgraph::assign_causality(g);
  std::cerr << sources.render(r.diagnostics(g));
  std::size_t storage = 0, fields = 0, field_ports = 0;
  for (const auto& e : g.elements()) {
    storage += bondgraph::is_storage(e.kind) ? 1 : 0;
    if (bondgraph::is_storage_field(e.kind)) {
      ++fields;
      field_ports += e.field.size();
    }
  }
  auto count = [](std::size_t n, const char* one, const char* many) {
    return std::to_string(n) + " " + (n == 1 ? one : many);
  };
  std::string storage_text = count(storage, "storage element", "storage elements");
  if (fields > 0) {
    storage_text += " and " + count(fields, "storage field", "storage fields") + " (" +
                    count(field_ports, "port", "ports") + ")";
  }
  std::cout << o.positional[0] << ": " << count(g.num_elements(), "element", "elements") << ", "
            << count(g.num_bonds(), "bond", "bonds") << ", " << storage_text << ", "
            << count(r.num_states(), "state", "states") << ", "
            << count(model->outputs.size(), "output", "outputs")
            << "; causality: " << bondgraph::to_string(r.classification) << "\n";
  // The bonds' physical domains, as far as the model's units determine them.
  std::array<std::size_t, bondgraph::kNumDomains> per_domain{};
  std::size_t undetermined = 0;
  for (const auto& d : model->bond_domains) {
    if (d)
      ++per_domain[static_cast<std::size_t>(*d)];
    else
      ++undetermined;
  }
  std::string domains;
  for (const bondgraph::DomainInfo& d : bondgraph::domains()) {
    const std::size_t n = per_domain[static_cast<std::size_t>(d.domain)];
    if (n != 0)
      domains += (domains.empty() ? "" : ", ") + std::to_string(n) + " " + std::string(d.name);
  }
  if (undetermined != 0)
    domains +=
        (domains.empty() ? "" : ", ") + std::to_string(undetermined) + " not determined by units";
  std::cout << "bond domains: " << (domains.empty() ? "none (no bonds)" : domains) << "\n";
  if (r.has_conflicts()) return 1;
  // What the derivation leaves implicit, one line per algebraic variable.
  bondgraph::DerivationOptions d;
  d.outputs = model->outputs;
  std::optional<bondgraph::EquationSystem> derived;
  try {
    derived = bondgraph::derive_equations(g, r, d);
  } catch (const bondgraph::ModelError& e) {  // an output the equations cannot give, ...
    std::cerr << sources.render(e.diagnostics());
    return 1;
  }
  const bondgraph::EquationSystem& system = *derived;
  for (const bondgraph::EliminatedStorage& es : system.eliminated_storage()) {
    if (es.configuration_dependent)
      std::cout << "configuration-dependent mass matrix: " << es.message << "\n";
  }
  if (system.is_dae()) {
    std::cout << "semi-explicit DAE, " << system.algebraic().size() << " algebraic variable"
              << (system.algebraic().size() == 1 ? "" : "s") << ":\n";
    for (const bondgraph::AlgebraicVariable& z : system.algebraic())
      std::cout << "  " << z.message << "\n";
  }
  return 0;
}

int equations(const std::vector<std::string>& args) {
  const Options o = parse_options(args, true);
  const auto d = derive(o);
  return d ? write_equations(d->system, &d->model, o, "") : 1;
}

int road(const std::vector<std::string>& args) {
  bondgraph::RoadSpec spec;
  std::optional<std::string> file;
  std::optional<double> speed;
  double t_end = 10.0, dt = 1e-3, dx = 0.05;
  auto number = [](const std::string& option, const std::string& text) {
    std::size_t pos = 0;
    double v = 0.0;
    try {
      v = std::stod(text, &pos);
    } catch (const std::exception&) {
      pos = 0;
    }
    if (pos != text.size() || !std::isfinite(v))
      throw UsageError{option + " needs a number, got '" + text + "'"};
    return v;
  };
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (i + 1 == args.size()) throw UsageError{"road: " + a + " needs a value"};
    const std::string& v = args[++i];
    if (a == "--class") {
      if (v.size() != 1) throw UsageError{"--class takes one letter, A to H"};
      spec.road_class = v[0];
    } else if (a == "--convention") {
      if (v != "paper" && v != "mean") throw UsageError{"--convention is paper or mean"};
      spec.convention = v == "paper" ? bondgraph::RoadSpec::Convention::kPaper
                                     : bondgraph::RoadSpec::Convention::kMean;
    } else if (a == "--length") {
      spec.length_m = parse_quantity(v, a);
    } else if (a == "--harmonics") {
      spec.harmonics = static_cast<int>(number(a, v));
    } else if (a == "--seed") {
      spec.seed = static_cast<std::uint64_t>(number(a, v));
    } else if (a == "--speed") {
      speed = parse_quantity(v, a);  // units allowed: 72km/h
    } else if (a == "--t-end") {
      t_end = parse_quantity(v, a);
    } else if (a == "--dt") {
      dt = parse_quantity(v, a);
    } else if (a == "--dx") {
      dx = parse_quantity(v, a);
    } else if (a == "-o") {
      file = v;
    } else {
      throw UsageError{"road: unknown option '" + a + "'"};
    }
  }
  const bondgraph::RoadProfile profile(spec);
  std::string out;
  char buf[96];
  if (speed) {
    if (!(*speed > 0.0) || !(dt > 0.0) || !(t_end > 0.0))
      throw UsageError{"road: --speed, --dt and --t-end must be positive"};
    out = "t,z,zdot\n# units: s,m,m/s\n";
    const auto n = static_cast<long>(std::floor(t_end / dt + 1e-9));
    for (long k = 0; k <= n; ++k) {
      const double t = static_cast<double>(k) * dt;
      std::snprintf(buf, sizeof buf, "%.10g,%.10g,%.10g\n", t, profile.height(*speed * t),
                    *speed * profile.slope(*speed * t));
      out += buf;
    }
  } else {
    if (!(dx > 0.0)) throw UsageError{"road: --dx must be positive"};
    out = "x,h\n# units: m,m\n";
    const auto n = static_cast<long>(std::floor(spec.length_m / dx + 1e-9));
    for (long k = 0; k <= n; ++k) {
      const double x = static_cast<double>(k) * dx;
      std::snprintf(buf, sizeof buf, "%.10g,%.10g\n", x, profile.height(x));
      out += buf;
    }
  }
  return emit(out, file);
}

// Runs Graphviz `dot` on `dot_text`, writing FILE atomically (dot writes a temporary file that is
// renamed into place only when dot succeeded).
int render_with_dot(const std::string& dot_text, const std::string& file) {
  if (file == "-") {  // SVG on stdout: dot writes to the stdout it inherits
    std::error_code ec;
    const std::filesystem::path source =
        std::filesystem::temp_directory_path(ec) /
        ("bgsim-draw-" + std::to_string(::getpid()) + ".dot");
    if (ec || !write_atomically(source, dot_text)) {
      std::cerr << "bgsim: error: cannot write a temporary file for Graphviz\n";
      return 4;
    }
    std::cout.flush();
    const int status = run_program({"dot", "-Tsvg", source.string()});
    std::filesystem::remove(source, ec);
    if (status != 0) {
      std::cerr << (status < 0 ? "bgsim: error: cannot run Graphviz 'dot' (is graphviz "
                                 "installed? tools/setup.sh installs it)\n"
                               : "bgsim: error: Graphviz 'dot' failed\n");
      return 4;
    }
    return 0;
  }
  const std::filesystem::path out(file);
  const std::string ext = out.extension().string();
  if (ext == ".dot" || ext == ".gv") return emit(dot_text, file);
  if (ext != ".svg" && ext != ".png" && ext != ".pdf") {
    throw UsageError{"draw: unknown output type '" + ext + "'; use .svg, .png, .pdf or .dot"};
  }
  const std::string pid = std::to_string(::getpid());
  const std::string source = file + ".tmp" + pid + ".dot";
  const std::string target = file + ".tmp" + pid + ext;
  if (!write_atomically(source, dot_text)) {  // the temporary beside the target
    std::cerr << "bgsim: error: cannot write '" << file
              << "': its folder does not exist or is not writable\n";
    return 4;
  }
  const int status = run_program({"dot", "-T" + ext.substr(1), "-o", target, source});
  std::error_code ec;
  std::filesystem::remove(source, ec);
  if (status < 0) {
    std::cerr << "bgsim: error: cannot run Graphviz 'dot' (is graphviz installed? tools/setup.sh "
                 "installs it)\n";
    return 4;
  }
  if (status != 0) {
    std::filesystem::remove(target, ec);
    std::cerr << "bgsim: error: Graphviz 'dot' failed drawing '" << file << "'\n";
    return 4;
  }
  std::filesystem::rename(target, file, ec);
  if (ec) {
    std::filesystem::remove(target, ec);
    std::cerr << "bgsim: error: cannot write '" << file << "'\n";
    return 4;
  }
  return 0;
}

int draw(const std::vector<std::string>& args) {
  const Options o = parse_options(args, true);
  if (!o.file) throw UsageError{"draw needs -o FILE (.svg, .png, .pdf or .dot; - for SVG on stdout)"};
  bondgraph::SourceManager sources;
  const auto model = load(o, sources);
  if (!model) return 1;
  const bondgraph::CausalityResult r = bondgraph::assign_causality(model->graph);
  std::cerr << sources.render(r.diagnostics(model->graph));
  const int rc = render_with_dot(bondgraph::to_dot(model->graph, &r), *o.file);
  return rc != 0 ? rc : (r.has_conflicts() ? 1 : 0);
}

int demo(const std::vector<std::string>& args) {
  const Options o = parse_options(args, false);
  const std::string which = o.positional.empty() ? "quarter-car" : o.positional[0];
  std::optional<bondgraph::BondGraph> graph;
  std::string title;
  if (which == "quarter-car") {
    if (o.positional.size() > 1) throw UsageError{"demo quarter-car takes no further arguments"};
    graph = bondgraph::examples::quarter_car();
    title = "quarter car";
  } else if (which == "chain") {
    if (o.positional.size() != 2) throw UsageError{"demo chain needs the number of cells"};
    std::size_t pos = 0;
    unsigned long cells = 0;
    try {
      cells = std::stoul(o.positional[1], &pos);
    } catch (const std::exception&) {
      pos = 0;
    }
    if (pos != o.positional[1].size() || cells == 0 || cells > 10'000'000UL) {
      throw UsageError{"demo chain: '" + o.positional[1] +
                       "' is not a cell count from 1 to 10000000"};
    }
    graph = bondgraph::examples::mass_spring_damper_chain(cells);
    title = "chain of " + o.positional[1] + " mass-spring-damper cells";
  } else {
    throw UsageError{"unknown demo '" + which + "'; demos are: quarter-car, chain"};
  }
  const bondgraph::SourceManager none;
  const auto r = causality(*graph, none);
  if (!r) return 1;
  const std::string header = title + ": " + std::to_string(graph->num_elements()) + " elements, " +
                             std::to_string(graph->num_bonds()) + " bonds\n\n" +
                             bondgraph::format_causality(*graph, *r) + "\n";
  return write_equations(bondgraph::derive_equations(*graph, *r), nullptr, o, header);
}

// The lines of kUsage that describe `command`: from "  command " to the next command's line.
std::string command_usage(const std::string& command) {
  if (command.empty()) return "";
  const std::string_view usage = kUsage;
  const std::string start = "\n  " + command + " ";
  std::size_t at = usage.find(start);
  if (at == std::string_view::npos) at = usage.find("\n  " + command + "\n");
  if (at == std::string_view::npos) return "";
  ++at;
  std::size_t end = at;
  for (;;) {
    const std::size_t next = usage.find('\n', end);
    if (next == std::string_view::npos || next + 1 >= usage.size()) break;
    const std::string_view line = usage.substr(next + 1, usage.find('\n', next + 1) - next - 1);
    // A command line starts with two spaces and a letter; continuation lines are indented more.
    const bool new_command = line.size() > 2 && line[0] == ' ' && line[1] == ' ' && line[2] != ' ';
    if (line.empty() || new_command) {
      end = next;
      break;
    }
    end = next + 1 + line.size();
  }
  return "usage: bgsim " + std::string(usage.substr(at + 2, end - at - 2)) + "\n";
}

}  // namespace

}  // namespace bgsim

int main(int argc, char** argv) {
  using namespace bgsim;  // NOLINT(google-build-using-namespace): the commands live there
  handle_interrupts();  // before any thread: they inherit the blocked signals
  const std::vector<std::string> args(argv + 1, argv + argc);
  try {
    if (args.empty()) throw UsageError{"no command given"};
    const std::string& command = args[0];
    const std::vector<std::string> rest(args.begin() + 1, args.end());
    const bool wants_help = std::any_of(
        rest.begin(), rest.end(), [](const std::string& a) { return a == "--help" || a == "-h"; });
    if (command == "help" || command == "--help" || command == "-h" || wants_help) {
      // `bgsim help simulate` and `bgsim simulate --help` print that command's part of the usage.
      const std::string topic = wants_help ? command : (rest.empty() ? "" : rest[0]);
      const std::string section = command_usage(topic);
      if (!topic.empty() && section.empty())
        throw UsageError{"help: unknown command '" + topic + "'"};
      std::cout << (section.empty() ? std::string(kUsage) : section);
      return 0;
    }
    if (command == "check") return check(rest);
    if (command == "fmt") return fmt_command(rest);
    if (command == "equations") return equations(rest);
    if (command == "simulate") return simulate_command(rest);
    if (command == "draw") return draw(rest);
    if (command == "road") return road(rest);
    if (command == "demo") return demo(rest);
    if (command == "beam") return beam_command(rest);
    if (command == "modes") return modes_command(rest);
    if (command == "response") return response_command(rest);
    if (command == "rms") return rms_command(rest);
    if (command == "study") return study_command(rest);
    if (command == "sweep") return sweep_command(rest);
    if (command == "version" || command == "--version") {
      std::cout << "bgsim " BGSIM_VERSION "\n";
      return 0;
    }
    const std::vector<std::string> commands = {
        "check", "fmt",   "equations", "simulate", "road",  "draw", "demo",
        "beam",  "modes", "response",  "rms",      "study", "sweep", "help", "version"};
    std::string msg = "unknown command '" + command + "'";
    if (auto m = bondgraph::closest_match(command, commands)) {
      msg += "; did you mean '" + *m + "'?";
    } else {
      msg +=
          "; commands are: check, fmt, equations, simulate, road, draw, demo, beam, modes, "
          "response, rms, study, sweep, help, version";
    }
    throw UsageError{msg};
  } catch (const UsageError& e) {
    // The whole usage for a missing or unknown command; one line pointing at it otherwise.
    const bool no_command = args.empty();
    std::cerr << "bgsim: error: " << bondgraph::printable(e.message, true) << "\n";
    if (no_command) {
      std::cerr << "\n" << kUsage;
    } else {
      std::cerr << "(bgsim help lists the commands and their options)\n";
    }
    return 2;
  } catch (const bondgraph::Error& e) {
    std::cerr << bondgraph::printable(e.what(), true) << '\n';
    return 1;
  } catch (const std::bad_alloc&) {
    // Memory ran out where no stage said what it was building (those throw Error naming it).
    std::string command_line = "bgsim";
    for (const std::string& a : args) command_line += " " + a;
    if (command_line.size() > 200) command_line = command_line.substr(0, 200) + "...";
    std::cerr << "bgsim: error: out of memory running '" << bondgraph::printable(command_line)
              << "': the model or its output is too large for this machine's memory (no file "
                 "was written)\n";
    return 1;
  }
}
