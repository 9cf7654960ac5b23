// bgsim's command line: every command's options declared once, on CLI11, and both the parsing and
// every help text (bgsim help, bgsim help COMMAND, bgsim COMMAND --help, the man page and the
// bash completion, which read those) made from the declarations, so that they cannot drift.
//
// The only translation unit that includes CLI11 (a large header-only library): the commands get
// plain Arguments (common.hpp). One CLI::App per command, built when that command runs, rather
// than one App with a subcommand each: the command functions are entry points of their own
// (the tests call simulate_command(args) without a program name or command word), and a run
// builds only its command's declarations; the whole set is built only to print the overview.
//
// Where CLI11 2.1 would do worse, the code here is ours, over CLI11's declarations:
// - the help text: CLI11's formatter wraps no description, writes a default as "T=10" and has no
//   synopsis; ours walks the same App (names, value names, defaults, required, repeatable).
// - the messages: CLI11 says "The following arguments were not expected: --tend" and
//   "--t-end: 1 required TEXT missing", with no did-you-mean; unknown options are left to us
//   (allow_extras) and a missing value is reworded.
// - the values: CLI11's validators (IsMember, Range, PositiveNumber) cannot read "80km/h" or
//   "2 * 60 [s]" and word their errors their own way, so each command still reads its values
//   with parse_quantity and its own checks, and counts its operands.
// - `--name=` (an empty value), which CLI11 reads as "take the next argument", and --help, which
//   it would take as a preceding option's value (`--t-end --help`): see parse() and main().

#include <CLI/CLI.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <stdexcept>

#include "bondgraph/road.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/suggest.hpp"
#include "common.hpp"

namespace bgsim {

namespace {

constexpr std::size_t kWidth = 100;  // help lines are wrapped here
constexpr std::size_t kColumn = 30;  // where an option's description starts

// ---------------------------------------------------------------------------------------------
// Declarations

// A value option; given twice, the last one counts.
CLI::Option* value(CLI::App& app, const std::string& names, const std::string& value_name,
                   const std::string& help) {
  return app.add_option(names)->description(help)->type_name(value_name)->take_last();
}
// A value option that may be given any number of times, each one kept in order.
CLI::Option* repeated(CLI::App& app, const std::string& names, const std::string& value_name,
                      const std::string& help) {
  return app.add_option(names)->description(help)->type_name(value_name)->take_all();
}
CLI::Option* flag(CLI::App& app, const std::string& names, const std::string& help) {
  return app.add_flag(names)->description(help);
}
// The operands. Any number is collected, so that each command says itself, in its own words,
// how many it wanted ("expected exactly one MODEL file"); `shown` is their synopsis.
void operands(CLI::App& app, const std::string& shown, const std::string& help) {
  app.add_option("operands")
      ->description(help)
      ->type_name(shown)
      ->expected(0, -1)
      ->allow_extra_args();
}

void model_operand(CLI::App& app) {
  operands(app, "MODEL", "the model, a .bg file; - reads it from stdin");
}
// What every command that reads a model takes: overrides, signals and the reader's limits.
void model_options(CLI::App& app, bool signals = true) {
  repeated(app, "--set", "NAME=VALUE",
           "a parameter or a simulation setting (t_end, dt, solver, ...) given its value, as "
           "the model's own statement would; a mistake in VALUE is a model error (exit 1)");
  if (signals) {
    repeated(app, "--input", "NAME=EXPRESSION",
             "a signal defined, or the model's own replaced, read as `input NAME = EXPRESSION`");
  }
  repeated(app, "--limit", "NAME=N",
           "a bound of the model reader raised or lowered: file-bytes, include-bytes, "
           "include-depth, statements, instances, memory, road-harmonics (docs/limits.md)");
}
CLI::Option* output_file(CLI::App& app, const std::string& value_name, const std::string& help,
                         const std::string& names = "-o,--output-file") {
  return value(app, names, value_name, help + "; - writes to stdout");
}
void at_option(CLI::App& app) {
  value(app, "--at", "NAME=VALUE,...",
        "a nonlinear model is linearised about this operating point: states by name, units "
        "allowed; the initial state elsewhere, inputs at t = 0; the point is printed");
}
void speed_option(CLI::App& app) {
  value(app, "--speed", "V",
        "the speed of every iso8608 road [m/s, or with a unit: 80km/h], set through the "
        "parameter its `speed =` names, so that the delays written with it follow");
}
void format_option(CLI::App& app) {
  value(app, "--format", "F", "text, json, latex, c (FILE.c and FILE.h) or octave")
      ->default_str("text");
}
std::string number_text(double x) {
  std::string s = std::to_string(x);
  s.erase(s.find_last_not_of('0') + 1);
  if (s.back() == '.') s.pop_back();
  return s;
}

void declare_check(CLI::App& app) {
  model_operand(app);
  model_options(app);
}

void declare_fmt(CLI::App& app) {
  operands(app, "FILE...",
           "the .bg files, each rewritten in place when it changes; - reads stdin "
           "and writes its canonical form to stdout");
  flag(app, "--check",
       "write nothing; exit 1 naming the files that would change, with their first differing "
       "line");
  output_file(app, "OUT", "write one FILE's canonical form to OUT");
}

void declare_equations(CLI::App& app) {
  model_operand(app);
  format_option(app);
  output_file(app, "FILE", "write the result to FILE (for c: FILE.c and FILE.h), atomically",
              "-o,--output");
  model_options(app);
}

void declare_simulate(CLI::App& app) {
  model_operand(app);
  output_file(app, "FILE.csv|FILE.json",
              "where the rows go, as CSV, or as JSON with the run's metadata for FILE.json "
              "(default: CSV on stdout)");
  value(app, "--t-end", "T", "the end time [s] (--set t_end=T)");
  value(app, "--dt", "DT", "the output step [s] (--set dt=DT)");
  value(app, "--solver", "S",
        "cvode-bdf, cvode-adams, arkode-erk, rk4, ida, or exact: a linear model on harmonic "
        "inputs solved exactly (--set solver=S)");
  value(app, "--rtol", "R", "the relative tolerance (--set rtol=R)");
  value(app, "--atol", "A", "the absolute tolerance (--set atol=A)");
  value(app, "--max-step", "H", "the largest step the solver takes [s]");
  value(app, "--initial-step", "H", "the solver's first step [s]");
  repeated(app, "--init", "STATE=VALUE",
           "a state's initial value, by its name (q_spring) or its element's (spring), in the "
           "state's unit");
  repeated(app, "--state-atol", "STATE=A", "a state's own absolute tolerance");
  value(app, "--output", "NAME,...", "the columns: outputs or states (default: the outputs)");
  flag(app, "--states", "write every state and algebraic variable too");
  value(app, "--precision", "N",
        "N significant digits (like %.Ng), 1 to 17 (default: the shortest text that reads back "
        "exactly)");
  value(app, "--max-rows", "N",
        "refuse, before integrating, an output grid of more than N rows (default: " +
            std::to_string(bondgraph::SimulationOptions{}.max_output_rows) + ")");
  value(app, "--plot", "FILE.svg|png|pdf", "draw the columns with gnuplot, one panel each");
  flag(app, "--overlay", "--plot draws every column in one panel");
  flag(app, "--stats", "print the solver's statistics");
  flag(app, "--summary", "print min, max, mean and RMS of each column");
  value(app, "--settle", "T", "--summary from this time on [s]");
  flag(app, "--no-progress", "no progress bar (one is drawn on a terminal for runs over a second)");
  speed_option(app);
  model_options(app);
  app.footer(
      "Writes t and the model's outputs (its states when it has none), or the columns of "
      "--output; only those are computed, streamed as the run goes. A solver failure keeps the "
      "results so far and exits with 3. An output grid (t_end / dt) that floating point cannot "
      "represent is refused before integrating (exit 1). A road whose band stops below a mode "
      "that the outputs see is warned about.");
}

void declare_road(CLI::App& app) {
  const bondgraph::RoadSpec spec;
  value(app, "--class", "A..H", "the ISO 8608 class")->default_str(std::string(1, spec.road_class));
  value(app, "--convention", "paper|mean",
        "Gd(n0) of a class: its upper bound (paper) or ISO 8608's geometric class mean")
      ->default_str(spec.convention == bondgraph::RoadSpec::Convention::kPaper ? "paper" : "mean");
  value(app, "--length", "L", "the road length [m]; the profile repeats after it")
      ->default_str(number_text(spec.length_m));
  value(app, "--harmonics", "N",
        "the number of harmonics (default: the fewest that reach 2.83 cycles/m)");
  value(app, "--seed", "S", "the phases' seed")->default_str(std::to_string(spec.seed));
  value(app, "--speed", "V",
        "write the time signal (t, z, zdot) seen by a wheel at this speed [m/s, or with a "
        "unit: 72km/h]");
  value(app, "--t-end", "T", "with --speed: the signal's length [s]")->default_str("10");
  value(app, "--dt", "DT", "with --speed: the time step [s]")->default_str("0.001");
  value(app, "--dx", "DX", "without --speed: the profile's step [m]")->default_str("0.05");
  value(app, "--max-rows", "N", "refuse, before writing anything, more than N rows")
      ->default_str(std::to_string(bondgraph::SimulationOptions{}.max_output_rows));
  output_file(app, "FILE.csv", "where the CSV goes (default: stdout)");
}

void declare_draw(CLI::App& app) {
  model_operand(app);
  output_file(app, "FILE.svg|FILE.png|FILE.pdf|FILE.dot",
              "the drawing, by its extension; - for SVG", "-o,--output")
      ->required();
  model_options(app);
}

void declare_demo(CLI::App& app) {
  operands(app, "[quarter-car | chain N]",
           "the built-in model: the quarter car, or a chain of N mass-spring-damper cells "
           "(default: quarter-car)");
  format_option(app);
  output_file(app, "FILE", "write the result to FILE (for c: FILE.c and FILE.h)", "-o,--output");
}

void declare_beam(CLI::App& app) {
  operands(app, "SPEC.json", "the truck's spec (docs/truck-study.md)");
  output_file(app, "MODEL.bg", "where the model goes (default: stdout)");
  flag(app, "--check", "write nothing; exit 1 when MODEL.bg is not what SPEC generates");
  flag(app, "--quiet", "do not list the beam's modes on stderr");
}

void declare_modes(CLI::App& app) {
  model_operand(app);
  flag(app, "--json", "write JSON");
  output_file(app, "FILE", "where the table goes (default: stdout)");
  at_option(app);
  model_options(app);
}

void declare_response(CLI::App& app) {
  model_operand(app);
  value(app, "--input", "NAME", "the source that drives the model")->required();
  value(app, "--output", "NAME,...", "the outputs whose response is computed")->required();
  value(app, "--f-min", "F", "the lowest frequency [Hz]")->default_str("0.1");
  value(app, "--f-max", "F", "the highest frequency [Hz]")->default_str("100");
  value(app, "--points", "N", "the number of frequencies, 2 to 10^6")->default_str("400");
  flag(app, "--json", "write JSON, not CSV");
  output_file(app, "FILE", "where the table goes (default: stdout)");
  value(app, "--plot", "FILE.svg|png|pdf", "draw the Bode plot with gnuplot");
  at_option(app);
  speed_option(app);
  model_options(app, false);  // its --input names a source
}

void declare_rms(CLI::App& app) {
  model_operand(app);
  value(app, "--road", "iso8608", "the road model (only iso8608)");
  value(app, "--class", "A..H", "the ISO 8608 class (default: the model's road's)");
  speed_option(app);
  value(app, "--convention", "paper|mean",
        "Gd(n0) of a class: its upper bound (paper) or ISO 8608's geometric class mean");
  value(app, "--band", "N_MIN,N_MAX",
        "the wavenumber band [cycles/m, or with a unit: 0.011 [1/m]]");
  value(app, "--output", "NAME,...", "the outputs (default: all)");
  value(app, "--weighting", "none|wk|wd",
        "ISO 2631-1 weighted RMS and the comfort reaction of acceleration outputs")
      ->default_str("none");
  value(app, "--method", "integral|harmonics",
        "the spectral integral, or the sum over the road's harmonics")
      ->default_str("integral");
  flag(app, "--json", "write JSON");
  output_file(app, "FILE", "where the table goes (default: stdout)");
  value(app, "--psd", "FILE.csv", "write the outputs' power spectral densities");
  value(app, "--psd-plot", "FILE.svg", "plot them with gnuplot");
  at_option(app);
  model_options(app);
}

void declare_study(CLI::App& app) {
  operands(app, "STUDY.json", "the study's configuration (docs/truck-study.md)");
  output_file(app, "DIR", "the folder of results (default: the study's name + -results)");
  value(app, "--jobs", "N", "threads, 1 to 256 (default: every core)");
  flag(app, "--no-progress", "no progress lines");
}

void declare_sweep(CLI::App& app) {
  operands(app, "SWEEP.json", "the sweep's configuration (docs/sweeps.md)");
  output_file(app, "DIR", "the folder of results (default: the sweep's name + -results)");
  value(app, "--jobs", "N", "threads, 1 to 256 (default: every core)");
  flag(app, "--no-progress", "no progress bar");
  flag(app, "--no-plots", "write the tables only");
  flag(app, "--resume",
       "run only the cases that an interrupted run of the same sweep file and model left "
       "(DIR.checkpoint)");
  app.footer(
      "Axes of parameters, settings, road class and seeds (lists, grids, Latin hypercube and "
      "random samples); per case spectral RMS, modes, ISO 2631-1 comfort, time-domain "
      "RMS/peak/min/max over a window. Writes table.csv, table.json (units, metadata, groups), "
      "summary.csv (mean and 95 % interval over the seeds) and plots for one or two axes into "
      "DIR, atomically; finished cases go to DIR.checkpoint as they end. bgsim-mpi under mpirun "
      "spreads the cases over the ranks (the same files). Exits with 3 when a case failed.");
}

void declare_help(CLI::App& app) {
  operands(app, "[COMMAND]", "the command to describe (default: all of them, briefly)");
  flag(app, "--all", "every command's full description, one after the other");
  flag(app, "--commands", "the commands' names, one a line (for completion)");
  flag(app, "--options", "COMMAND's options, one a line (for completion)");
}

void declare_version(CLI::App&) {}

struct Command {
  const char* name;
  const char* summary;  // a line of the overview and the head of the command's help
  void (*declare)(CLI::App&);
  bool reads_model;  // takes --set, --input and --limit; refuses them by name when false
  bool signals;      // its --input defines a signal (response's names a source)
};

// In the order of the overview.
constexpr std::array<Command, 15> kCommands{{
    {"check", "parse and check a .bg model, assign causality, print a summary", declare_check, true,
     true},
    {"fmt",
     "rewrite .bg files in canonical form (docs/language.md, \"Canonical form\"), each in place "
     "and atomically when it changes",
     declare_fmt, false, false},
    {"equations", "derive the state equations, as text, JSON, LaTeX, C or Octave",
     declare_equations, true, true},
    {"simulate",
     "simulate with SUNDIALS (or exactly, a linear model on harmonic inputs) and write the "
     "results",
     declare_simulate, true, true},
    {"road",
     "an ISO 8608 road: the profile (x, h) every DX metres, or with --speed the time signal "
     "(t, z, zdot) seen by a wheel",
     declare_road, false, false},
    {"draw",
     "draw the bond graph with Graphviz: half-arrows for power, causal strokes, conflicts in "
     "red",
     declare_draw, true, true},
    {"demo", "the equations of a built-in model", declare_demo, false, false},
    {"beam",
     "generate the modal bond graph of a flexible chassis on suspensions from its JSON spec",
     declare_beam, false, false},
    {"modes",
     "eigenvalues of A: natural and damped frequencies, damping ratios, the dominant state, mode "
     "shapes at the displacement outputs; zero eigenvalues listed apart",
     declare_modes, true, true},
    {"response", "frequency response (magnitude, phase) on a logarithmic grid, CSV by default",
     declare_response, true, false},
    {"rms",
     "stationary RMS of the outputs on the model's ISO 8608 road, exactly in the frequency "
     "domain (axle delays included)",
     declare_rms, true, true},
    {"study",
     "the truck study: sine test, random-road grid (time domain and spectral), comfort; CSV, "
     "Markdown tables, plots and report.md into DIR",
     declare_study, false, false},
    {"sweep", "a sweep of a .bg model's parameters, settings, road class and seeds", declare_sweep,
     false, false},
    {"help", "show the commands, or a command's options", declare_help, false, false},
    {"version", "print the version", declare_version, false, false},
}};

const Command* find_command(std::string_view name) {
  for (const Command& c : kCommands) {
    if (name == c.name) return &c;
  }
  return nullptr;
}

std::unique_ptr<CLI::App> make_app(const Command& c) {
  auto app = std::make_unique<CLI::App>(c.summary, std::string("bgsim ") + c.name);
  // main() answers --help wherever it is on the line, before any parsing (so that it is never
  // read as a value); declared here as a flag of each command so that the help lists it.
  app->set_help_flag();
  flag(*app, "-h,--help", "print this help");
  app->allow_extras();  // unknown options are ours to word, with a did-you-mean
  c.declare(*app);
  return app;
}

bool is_operands(const CLI::Option& o) {
  return o.get_positional();
}
bool is_help(const CLI::Option& o) {
  return o.check_lname("help");
}
bool is_flag(const CLI::Option& o) {
  return o.get_items_expected_max() == 0;
}
bool is_repeated(const CLI::Option& o) {
  return o.get_multi_option_policy() == CLI::MultiOptionPolicy::TakeAll && !o.get_positional();
}
// The name the commands read an option by: the long name without its dashes.
std::string key(const CLI::Option& o) {
  return o.get_lnames().empty() ? o.get_snames().front() : o.get_lnames().front();
}

// ---------------------------------------------------------------------------------------------
// Help

// `text` as lines of at most kWidth indented by `indent`, the first beside `first` when `first`
// ends two columns before the indent (help2man tells an option from its description by two
// spaces), else below it.
std::string wrap(const std::string& first, const std::string& text, std::size_t indent) {
  std::string out = first;
  std::size_t column = first.size();
  if (!first.empty() && column + 2 > indent && !text.empty()) {
    out += "\n";
    column = 0;
  }
  std::size_t i = 0;
  bool line_start = true;
  while (i < text.size()) {
    const std::size_t end = std::min(text.find(' ', i), text.size());
    const std::string word = text.substr(i, end - i);
    i = end + 1;
    if (word.empty()) continue;
    if (!line_start && column + 1 + word.size() > kWidth) {
      out += "\n";
      column = 0;
      line_start = true;
    }
    if (line_start) {
      out += std::string(indent - std::min(indent, column), ' ');
      column = std::max(column, indent);
    } else {
      out += ' ';
      ++column;
    }
    out += word;
    column += word.size();
    line_start = false;
  }
  return out + "\n";
}

std::string option_names(const CLI::Option& o) {
  std::string names;
  for (const std::string& s : o.get_snames()) names += (names.empty() ? "-" : ", -") + s;
  for (const std::string& l : o.get_lnames()) names += (names.empty() ? "--" : ", --") + l;
  return names;
}

// An option as the synopsis and the messages name it: "-o FILE", "--t-end T", "--json".
std::string usage_of(const CLI::Option& o) {
  const std::string name =
      o.get_snames().empty() ? "--" + o.get_lnames().front() : "-" + o.get_snames().front();
  return is_flag(o) ? name : name + " " + o.get_type_name();
}

// "usage: bgsim simulate MODEL [-o FILE.csv|FILE.json] [--t-end T] ... [--set NAME=VALUE]...",
// wrapped under the operands.
std::string synopsis(const CLI::App& app, const Command& c) {
  std::vector<std::string> parts;
  for (const CLI::Option* o : app.get_options()) {
    if (is_operands(*o)) parts.insert(parts.begin(), o->get_type_name());
  }
  for (const CLI::Option* o : app.get_options()) {
    if (is_operands(*o) || is_help(*o)) continue;
    const std::string part = usage_of(*o);
    parts.push_back((o->get_required() ? part : "[" + part + "]") + (is_repeated(*o) ? "..." : ""));
  }
  std::string out = "usage: bgsim " + std::string(c.name);
  const std::size_t indent = out.size() + 1;
  std::size_t column = out.size();
  for (const std::string& p : parts) {
    if (column + 1 + p.size() > kWidth && column > indent) {
      out += "\n" + std::string(indent, ' ');
      column = indent;
    } else {
      out += ' ';
      ++column;
    }
    out += p;
    column += p.size();
  }
  return out + "\n";
}

std::string command_help(const CLI::App& app, const Command& c) {
  std::string out = synopsis(app, c);
  out += "\n" + wrap("", std::string(c.summary) + ".", 0);
  if (!app.get_footer().empty()) out += "\n" + wrap("", app.get_footer(), 0);
  std::string arguments, options;
  for (const CLI::Option* o : app.get_options()) {
    if (is_operands(*o)) {
      arguments += wrap("  " + o->get_type_name(), o->get_description(), kColumn);
      continue;
    }
    std::string description = o->get_description();
    if (!o->get_default_str().empty()) description += " (default: " + o->get_default_str() + ")";
    if (o->get_required()) description += " (needed)";
    if (is_repeated(*o)) description += "; repeatable, in order";
    options += wrap("  " + option_names(*o) + (is_flag(*o) ? "" : " " + o->get_type_name()),
                    description, kColumn);
  }
  if (!arguments.empty()) out += "\narguments:\n" + arguments;
  if (!options.empty()) out += "\noptions:\n" + options;
  return out;
}

std::string command_help(const Command& c) {
  return command_help(*make_app(c), c);
}

constexpr std::string_view kExitCodes =
    "exit codes: 0 success, 1 model errors or causality conflicts, 2 bad command line, 3 the "
    "solver failed, 4 an output file could not be written (or Graphviz failed). A value given "
    "with --set, --t-end, --dt, --solver, ... is part of the model: its mistakes are model "
    "errors, 1, reported like the model's own.";

// "simulate MODEL [options]": the overview's line of a command, whose help has the rest.
std::string short_synopsis(const CLI::App& app, const Command& c) {
  std::string out = c.name;
  bool options = false;
  for (const CLI::Option* o : app.get_options()) {
    if (is_operands(*o))
      out.append(" ").append(o->get_type_name());
    else if (!is_help(*o))
      options = true;
  }
  return options ? out + " [options]" : out;
}

std::string overview() {
  std::string out =
      "usage: bgsim COMMAND [arguments]\n\n" +
      wrap("",
           "Checks, derives, simulates and analyses bond-graph models (.bg files). MODEL may "
           "be - (the model on stdin); -o - writes to stdout, everything else goes to "
           "stderr. bgsim help COMMAND, or bgsim COMMAND --help, describes a command's "
           "options; bgsim help --all describes them all.",
           0) +
      "\ncommands:\n";
  for (const Command& c : kCommands)
    out += wrap("  " + short_synopsis(*make_app(c), c), c.summary, kColumn);
  return out + "\n" + wrap("", std::string(kExitCodes), 0);
}

// ---------------------------------------------------------------------------------------------
// Parsing

void apply_limit(bondgraph::ParseLimits& limits, const std::string& kv) {
  const auto eq = kv.find('=');
  const std::string name = kv.substr(0, eq);
  // Each limit sets its field of ParseLimits, whatever the field's integer type.
  struct Limit {
    const char* name;
    std::function<void(std::uintmax_t)> set;
  };
  const std::array<Limit, 7> known{{
      {"file-bytes", [&](std::uintmax_t v) { limits.max_file_bytes = v; }},
      {"include-bytes", [&](std::uintmax_t v) { limits.max_include_bytes = v; }},
      {"include-depth", [&](std::uintmax_t v) { limits.max_include_depth = v; }},
      {"statements", [&](std::uintmax_t v) { limits.max_statements = v; }},
      {"instances", [&](std::uintmax_t v) { limits.max_instances = v; }},
      {"memory", [&](std::uintmax_t v) { limits.max_memory_bytes = v; }},
      {"road-harmonics", [&](std::uintmax_t v) { limits.max_road_harmonics = v; }},
  }};
  const auto it =
      std::find_if(known.begin(), known.end(), [&](const Limit& l) { return name == l.name; });
  if (eq == std::string::npos || it == known.end()) {
    std::string names;
    for (const Limit& l : known) names += std::string(names.empty() ? "" : ", ") + l.name;
    throw UsageError{"--limit needs NAME=N with NAME one of " + names + " (docs/limits.md), got '" +
                     kv + "'"};
  }
  const std::string text = kv.substr(eq + 1);
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);  // 2e9 as well as 2000000000
  if (end == text.c_str() || *end != '\0' || !(v >= 1.0) || v != std::floor(v) || !(v < 0x1p63)) {
    throw UsageError{"--limit " + name + " takes a whole number, 1 or more, got '" + text + "'"};
  }
  it->set(static_cast<std::uintmax_t>(v));
}

// "NAME=VALUE" of --set and --input, split at the first '=' (a value may hold more).
std::pair<std::string, std::string> name_and_value(const std::string& kv, const char* option,
                                                   const char* value) {
  const auto eq = kv.find('=');
  if (eq == std::string::npos || eq == 0)
    throw UsageError{std::string(option) + " needs NAME=" + value + ", got '" + kv + "'"};
  return {kv.substr(0, eq), kv.substr(eq + 1)};
}

// The option an argument names ("--t-end=1": --t-end), or null.
const CLI::Option* named_option(const CLI::App& app, const std::string& arg) {
  if (arg.size() < 2 || arg[0] != '-' || arg == "--") return nullptr;
  const std::string name = arg.substr(0, arg.find('='));
  for (const CLI::Option* o : app.get_options()) {
    if (!o->get_positional() && o->check_name(name)) return o;
  }
  return nullptr;
}

[[noreturn]] void unknown_option(const CLI::App& app, const Command& c, const std::string& arg) {
  const std::string name = arg.substr(0, arg.find('='));
  if (!c.reads_model && (name == "--set" || name == "--input" || name == "--limit"))
    throw UsageError{std::string(c.name) + " takes no " + name};
  std::vector<std::string> known;
  for (const CLI::Option* o : app.get_options()) {
    if (o->get_positional() || is_help(*o)) continue;  // -h is no likely meaning of -o or -q
    for (const std::string& s : o->get_snames()) known.push_back("-" + s);
    for (const std::string& l : o->get_lnames()) known.push_back("--" + l);
  }
  std::string msg = "unknown option '" + arg + "'";
  if (auto m = bondgraph::closest_match(name, known)) msg += "; did you mean '" + *m + "'?";
  throw UsageError{msg};
}

Arguments parse(const Command& c, const std::vector<std::string>& args) {
  const std::unique_ptr<CLI::App> app = make_app(c);
  // CLI11 reads the argument after `--name=` (an empty value) as the value; ours is the empty
  // text, as `--name ''`. And a flag refuses a value rather than read `--json=0` as false.
  std::vector<std::string> given;
  for (const std::string& arg : args) {
    const CLI::Option* o = arg.starts_with("--") ? named_option(*app, arg) : nullptr;
    if (o != nullptr && is_flag(*o) && arg.find('=') != std::string::npos)
      throw UsageError{arg.substr(0, arg.find('=')) + " takes no value, got '" + arg + "'"};
    if (o != nullptr && arg.ends_with('=') && arg.find('=') == arg.size() - 1) {
      given.push_back(arg.substr(0, arg.size() - 1));
      given.emplace_back();
    } else {
      given.push_back(arg);
    }
  }
  std::vector<std::string> reversed(given.rbegin(), given.rend());  // as CLI11 takes them
  // With no operands declared, CLI11 leaves an operand among the unknown options.
  const auto refuse_extras = [&] {
    for (const std::string& extra : app->remaining()) {
      if (extra == "--") continue;  // the end of the options, which CLI11 leaves among the extras
      if (extra.size() < 2 || extra[0] != '-')
        throw UsageError{std::string(c.name) + " takes no argument '" + extra + "'"};
      unknown_option(*app, c, extra);
    }
  };
  try {
    app->parse(reversed);
  } catch (const CLI::ArgumentMismatch&) {
    // An option that needs a value was the last argument.
    throw UsageError{args.back() + " needs a value"};
  } catch (const CLI::RequiredError&) {
    // A misspelt name of the option that is missing says more (CLI11 checks this first).
    refuse_extras();
    for (const CLI::Option* o : app->get_options()) {
      if (o->get_required() && o->count() == 0) {
        throw UsageError{std::string(c.name) + " needs " + usage_of(*o)};
      }
    }
    throw;
  } catch (const CLI::ParseError& e) {
    throw UsageError{e.what()};
  }
  refuse_extras();

  Arguments a;
  for (const CLI::Option* o : app->get_options()) {
    if (o->get_positional() || is_help(*o)) continue;
    a.declared.push_back(key(*o));
    if (!o->get_default_str().empty()) a.defaults.emplace_back(key(*o), o->get_default_str());
  }
  // Every value in the order given, whatever option it belongs to: --set and --input apply in
  // that order, and the last of an option counts.
  std::map<const CLI::Option*, std::size_t> taken;
  for (const CLI::Option* o : app->parse_order()) {
    const std::string& text = o->results()[taken[o]++];
    if (o->get_positional()) {
      a.positional.push_back(text);
      continue;
    }
    const std::string name = key(*o);
    if (is_flag(*o)) {
      a.flags.push_back(name);
    } else if (name == "set") {
      a.parse.overrides.push_back(name_and_value(text, "--set", "VALUE"));
    } else if (name == "input" && c.signals) {
      a.parse.inputs.push_back(name_and_value(text, "--input", "EXPRESSION"));
    } else if (name == "limit") {
      apply_limit(a.parse.limits, text);
    } else {
      a.values.emplace_back(name, text);
    }
  }
  return a;
}

const Command& command(std::string_view name) {
  const Command* c = find_command(name);
  if (c == nullptr)
    throw std::logic_error("bgsim: no command '" + std::string(name) + "' declared");
  return *c;
}

}  // namespace

Arguments parse_command_line(std::string_view name, const std::vector<std::string>& args) {
  return parse(command(name), args);
}

Options parse_options(std::string_view name, const std::vector<std::string>& args) {
  const Arguments a = parse_command_line(name, args);
  Options o;
  o.positional = a.positional;
  o.parse = a.parse;
  if (a.declares("format")) o.format = *a.value("format");
  if (a.declares("output")) o.file = a.value("output");
  if (o.format != "text" && o.format != "json" && o.format != "latex" && o.format != "c" &&
      o.format != "octave") {
    throw UsageError{"unknown format '" + o.format +
                     "'; formats are: text, json, latex, c, octave"};
  }
  return o;
}

std::vector<std::string> command_names() {
  std::vector<std::string> names;
  for (const Command& c : kCommands) names.emplace_back(c.name);
  return names;
}

std::string help_text(std::string_view name) {
  if (name.empty()) return overview();
  const Command* c = find_command(name);
  return c == nullptr ? std::string() : command_help(*c);
}

int help_command(const std::vector<std::string>& args) {
  const Arguments a = parse_command_line("help", args);
  if (a.positional.size() > 1) throw UsageError{"help takes one COMMAND"};
  const std::string topic = a.positional.empty() ? "" : a.positional[0];
  if (!topic.empty() && find_command(topic) == nullptr) {
    std::string msg = "help: unknown command '" + topic + "'";
    if (auto m = bondgraph::closest_match(topic, command_names()))
      msg += "; did you mean '" + *m + "'?";
    throw UsageError{msg};
  }
  if (a.flag("commands")) {
    for (const Command& c : kCommands) std::cout << c.name << "\n";
  } else if (a.flag("options")) {
    if (topic.empty()) throw UsageError{"help --options needs a COMMAND"};
    const std::unique_ptr<CLI::App> app = make_app(command(topic));
    for (const CLI::Option* o : app->get_options()) {
      for (const std::string& s : o->get_snames()) std::cout << "-" << s << "\n";
      for (const std::string& l : o->get_lnames()) std::cout << "--" << l << "\n";
    }
  } else if (a.flag("all")) {
    std::cout << overview();
    // Each under a heading at the left margin, ending in ':', its usage line indented: help2man
    // makes a subsection of each in the man page.
    for (const Command& c : kCommands)
      std::cout << "\nbgsim " << c.name << ":\n  " << command_help(c);
  } else {
    std::cout << help_text(topic);
  }
  return 0;
}

}  // namespace bgsim
