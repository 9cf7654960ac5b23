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
  const Options o = parse_options("check", args);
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
  const Options o = parse_options("equations", args);
  const auto d = derive(o);
  return d ? write_equations(d->system, &d->model, o, "") : 1;
}

int road(const std::vector<std::string>& args) {
  const Arguments a = parse_command_line("road", args);
  // A whole number from `least` to `most`: the spec's integers are never cast from a double out
  // of their range.
  auto whole = [&](const std::string& option, double least, double most,
                   const std::string& most_text = "") {
    const std::string text = *a.value(option);
    std::size_t pos = 0;
    double v = 0.0;
    try {
      v = std::stod(text, &pos);
    } catch (const std::exception&) {
      pos = 0;
    }
    if (pos != text.size() || !(v >= least && v <= most) || v != std::floor(v)) {
      throw UsageError{"--" + option + " takes a whole number from " +
                       bondgraph::format_number(least) + " to " +
                       (most_text.empty() ? bondgraph::format_number(most) : most_text) +
                       ", got '" + text + "'"};
    }
    return v;
  };
  // Values with a unit are read as every option's; the defaults are the declarations' (cli.cpp).
  auto quantity = [&](const std::string& option) {
    return parse_quantity(*a.value(option), "--" + option);
  };
  bondgraph::RoadSpec spec;
  const std::string road_class = *a.value("class");
  if (road_class.size() != 1) throw UsageError{"--class takes one letter, A to H"};
  spec.road_class = road_class[0];
  const std::string convention = *a.value("convention");
  if (convention != "paper" && convention != "mean")
    throw UsageError{"--convention is paper or mean"};
  spec.convention = convention == "paper" ? bondgraph::RoadSpec::Convention::kPaper
                                          : bondgraph::RoadSpec::Convention::kMean;
  spec.length_m = quantity("length");
  if (a.value("harmonics")) spec.harmonics = static_cast<int>(whole("harmonics", 1.0, 1e6));
  // The largest double below 2^64, so that the cast is defined.
  spec.seed = static_cast<std::uint64_t>(whole("seed", 0.0, 0x1p64 - 0x1p11, "2^64 - 1"));
  const std::optional<double> speed = a.number("speed");  // units allowed: 72km/h
  const double t_end = quantity("t-end"), dt = quantity("dt"), dx = quantity("dx");
  const double max_rows = whole("max-rows", 1.0, 0x1p53);
  const std::optional<std::string> file = a.value("output-file");
  if (speed) {
    if (!(*speed > 0.0) || !(dt > 0.0) || !(t_end > 0.0))
      throw UsageError{"road: --speed, --dt and --t-end must be positive"};
  } else if (!(dx > 0.0)) {
    throw UsageError{"road: --dx must be positive"};
  }
  // The rows are counted before anything is made: a step of a nanometre over the default road
  // would be 2.5e11 of them.
  const double span = speed ? t_end : spec.length_m, step = speed ? dt : dx;
  const double rows = std::floor(span / step + 1e-9) + 1.0;
  if (!(rows <= max_rows)) {
    throw UsageError{"road: " + bondgraph::format_number(rows) + " rows (" +
                     (speed ? "--t-end / --dt" : "--length / --dx") + " + 1), more than the " +
                     bondgraph::format_number(max_rows) + " of --max-rows"};
  }
  const bondgraph::RoadProfile profile(spec);
  const auto n = static_cast<long>(rows) - 1;
  return emit_stream(
      [&](std::ostream& out) {
        char buf[96];
        out << (speed ? "t,z,zdot\n# units: s,m,m/s\n" : "x,h\n# units: m,m\n");
        for (long k = 0; k <= n; ++k) {
          if (speed) {
            const double t = static_cast<double>(k) * dt;
            std::snprintf(buf, sizeof buf, "%.10g,%.10g,%.10g\n", t, profile.height(*speed * t),
                          *speed * profile.slope(*speed * t));
          } else {
            const double x = static_cast<double>(k) * dx;
            std::snprintf(buf, sizeof buf, "%.10g,%.10g\n", x, profile.height(x));
          }
          out << buf;
        }
        return static_cast<bool>(out);
      },
      file);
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
  const Options o = parse_options("draw", args);
  bondgraph::SourceManager sources;
  const auto model = load(o, sources);
  if (!model) return 1;
  const bondgraph::CausalityResult r = bondgraph::assign_causality(model->graph);
  std::cerr << sources.render(r.diagnostics(model->graph));
  const int rc = render_with_dot(bondgraph::to_dot(model->graph, &r), *o.file);
  return rc != 0 ? rc : (r.has_conflicts() ? 1 : 0);
}

int demo(const std::vector<std::string>& args) {
  const Options o = parse_options("demo", args);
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
  std::optional<bondgraph::CausalityResult> r = causality(*graph, none);
  if (!r) return 1;
  // The causality table heads the text only (the other formats have no header).
  std::string header;
  if (o.format == "text") {
    header = title + ": " + std::to_string(graph->num_elements()) + " elements, " +
             std::to_string(graph->num_bonds()) + " bonds\n\n" +
             bondgraph::format_causality(*graph, *r) + "\n";
  }
  const bondgraph::EquationSystem system = bondgraph::derive_equations(*graph, *r);
  // The equations hold nothing of the graph: freed before the export, whose allocations then
  // reuse its memory (a 10^5-cell chain's graph is 260 MB, touched again otherwise).
  r.reset();
  graph.reset();
  return write_equations(system, nullptr, o, header);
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
    if (command == "--version" || (command == "version" && rest.empty())) {
      std::cout << "bgsim " BGSIM_VERSION "\n";  // before any parsing: start-up stays short
      return 0;
    }
    // `bgsim simulate --help` anywhere on the line, even as what looks like an option's value,
    // prints the command's help: asking for help never runs anything.
    const bool wants_help = std::any_of(
        rest.begin(), rest.end(), [](const std::string& a) { return a == "--help" || a == "-h"; });
    if (command == "--help" || command == "-h" || wants_help) {
      const std::string topic = command.starts_with("-") ? "" : command;
      const std::string text = help_text(topic);
      if (text.empty()) throw UsageError{"help: unknown command '" + topic + "'"};
      std::cout << text;
      return 0;
    }
    using Run = int (*)(const std::vector<std::string>&);
    const std::array<std::pair<std::string_view, Run>, 15> run{{
        {"check", check},
        {"fmt", fmt_command},
        {"equations", equations},
        {"simulate", simulate_command},
        {"road", road},
        {"draw", draw},
        {"demo", demo},
        {"beam", beam_command},
        {"modes", modes_command},
        {"response", response_command},
        {"rms", rms_command},
        {"study", study_command},
        {"sweep", sweep_command},
        {"help", help_command},
        {"version",
         [](const std::vector<std::string>& a) {
           (void)parse_command_line("version", a);  // refuses what it was given
           std::cout << "bgsim " BGSIM_VERSION "\n";
           return 0;
         }},
    }};
    for (const auto& [name, function] : run) {
      if (command == name) return function(rest);
    }
    std::string msg = "unknown command '" + command + "'";
    const std::vector<std::string> commands = command_names();
    if (auto m = bondgraph::closest_match(command, commands)) {
      msg += "; did you mean '" + *m + "'?";
    } else {
      std::string all;
      for (const std::string& c : commands) all += (all.empty() ? "" : ", ") + c;
      msg += "; commands are: " + all;
    }
    throw UsageError{msg};
  } catch (const UsageError& e) {
    // The whole usage for a missing or unknown command; one line pointing at it otherwise.
    const bool no_command = args.empty();
    std::cerr << "bgsim: error: " << bondgraph::printable(e.message, true) << "\n";
    if (no_command) {
      std::cerr << "\n" << help_text("");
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
