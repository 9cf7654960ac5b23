#pragma once
/// @file
/// The .bg model language: parsing text into a checked BondGraph, and diagnostics that show the
/// source line. See docs/language.md.

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "bondgraph/analysis.hpp"
#include "bondgraph/bond_graph.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/dimensions.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/export.hpp"
#include "bondgraph/road.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/table.hpp"

namespace bondgraph {

/// The texts of every file read, so that diagnostics can show their lines.
class SourceManager {
 public:
  /// Keeps `text` as the contents of `path`; adding the same path again replaces it.
  void add(std::string path, std::string text);
  /// The text of `path`, or nullptr if it was never added.
  [[nodiscard]] const std::string* text(const std::string& path) const;
  /// Every path added, in order: the model, the files it includes and imports, its tables, and
  /// the names given to command-line values ("--input NAME", "--set"), which are not files.
  [[nodiscard]] std::vector<std::string> paths() const;
  /// The diagnostic as a compiler prints it: "file:line:col: error: message", then the source
  /// line and a caret under the column; then, inside an instance or a loop, where it was made
  /// ("note: in instance 'front' of submodel 'corner'"), and the notes likewise.
  [[nodiscard]] std::string render(const Diagnostic& d) const;
  [[nodiscard]] std::string render(const std::vector<Diagnostic>& ds) const;

 private:
  [[nodiscard]] std::string render_one(const Diagnostic& d) const;   // without its notes
  [[nodiscard]] std::string render_note(const Diagnostic& d) const;  // no instantiation stack
  std::map<std::string, std::string> files_;  // path → text
};

/// The simulation block of a model, every value overridable with --set. SI units.
struct SimulationSettings {
  double t_end = 10.0;  ///< [s] end time; 10 s, the length of the paper's runs
  double dt = 1e-3;     ///< [s] output step; 1 ms resolves the truck's modes (< 100 Hz)
  std::string solver = "cvode-bdf";  ///< stiff BDF by default: bond graphs are often stiff
  double rtol = 1e-6;                ///< relative tolerance
  double atol = 1e-9;                ///< absolute tolerance
  /// Whether the model or an override named the solver, rtol or atol. When none is named,
  /// `bgsim simulate` solves a linear model on harmonic inputs exactly (solver `exact`).
  bool integrator_given = false;
};

/// A named input signal (`input NAME = ...`).
struct Signal {
  enum class Kind : std::uint8_t {
    kExpression,  ///< an expression of t, the parameters and other signals: `step(t - 1)`
    kRoad,        ///< an ISO 8608 road seen at a speed: `iso8608(class = A, speed = 100 [km/h])`
    kDelay,       ///< another signal delayed: `delay(front, wheelbase / speed)`
    kRate,        ///< the exact time derivative of another signal: `rate(front)`
    kTable,       ///< a column of a CSV file against its first: `table("road.csv", column = 2)`
  };
  Kind kind = Kind::kExpression;
  std::string name;
  Expr expression;                         ///< kExpression: the value; kDelay: the delay [s]
  std::string source;                      ///< kDelay, kRate: the signal delayed or differentiated
  RoadSpec road;                           ///< kRoad
  double speed = 0.0;                      ///< kRoad [m/s]
  /// kRoad: the parameter the speed is, when the model writes `speed = NAME` (so that the delays
  /// written with NAME follow it: `bgsim --speed` sets it); empty for any other expression.
  std::string speed_parameter;
  std::shared_ptr<const TimeTable> table;  ///< kTable
  std::string table_file;                  ///< kTable: the file as the model names it
  /// The unit written after an expression or a table (`[kN]`), as a dimension. The value is
  /// converted to SI already: `expression` and `table` hold newtons.
  std::optional<Dimension> unit;
  SourceLocation location;
};

/// A parsed model: the graph, what to output, how to simulate.
struct Model {
  BondGraph graph;
  std::vector<OutputRequest> outputs;
  std::vector<Signal> signals;
  /// `init NAME = VALUE`: initial states, by state name (p_<element>, q_<element>). SI units.
  std::vector<std::pair<std::string, double>> initial;
  SimulationSettings simulation;
  int format_version = 1;
  std::vector<Diagnostic> warnings;
  /// The physical domain of each bond (by BondId), where the model's units determine it; see
  /// docs/language.md, Units.
  std::vector<std::optional<Domain>> bond_domains;
  /// The dimension of each input and output whose units the model determines, by name.
  std::unordered_map<std::string, Dimension> dimensions;
  /// The dimension of each parameter, in the order of graph.parameters(); nullopt where the
  /// model's units do not determine it. quantity_dimension() reads both.
  std::vector<std::optional<Dimension>> parameter_dimensions;
};

/// The dimension of a quantity of `model` by name: `t`, a parameter, an input, an output, a
/// state (`p_X`, `q_X`), a state derivative (`der_p_X`), a bond variable (`e_B`, `f_B`); nullopt
/// when the model's units do not say.
[[nodiscard]] std::optional<Dimension> quantity_dimension(const Model& model,
                                                          std::string_view name);

/// The SI units of `system`'s quantities as `model`'s units determine them, for the exports
/// (export_json, export_c, export_octave): states, algebraic variables, outputs and parameters
/// by quantity_dimension(); an input (a source) by the signal it reads when that is a name. The
/// function keeps references to both: use it while they live.
[[nodiscard]] UnitOf quantity_units(const Model& model, const EquationSystem& system);

/// Bounds on what a model may expand to through loops and instances (docs/language.md, Loops).
struct ParseLimits {
  /// Statements made in all (parameters, elements, a bond per link of a chain, ...), counting
  /// each iteration and each instance: a 10⁶-cell chain of 12 a cell takes 1.2·10⁷.
  std::size_t max_statements = 20'000'000;
  std::size_t max_instances = 100'000;  ///< instances of submodels, in all
  /// The largest model file load_model() reads [bytes]: 1 GiB.
  std::uintmax_t max_file_bytes = std::uintmax_t{1} << 30;
  /// The largest file an `include` or `import` reads, and the largest `table(...)` CSV [bytes].
  std::uintmax_t max_include_bytes = std::uintmax_t{64} << 20;
  std::size_t max_include_depth = 64;  ///< includes nested inside one another
  /// Harmonics of all the model's iso8608 roads together (each road has at most 10⁶): every one
  /// is summed at each evaluation of its road, and checking a road generates them (about 0.15 s
  /// for 10⁶); 10⁷ keep a model's roads within a few seconds to check and 240 MB to hold.
  std::size_t max_road_harmonics = 10'000'000;
  /// The memory a model may be estimated to need before it is built [bytes]; 0: this machine's
  /// physical memory. A loop whose expansion is known to need more (kBytesPerStatement for each
  /// statement it makes, at least) is refused before it runs, with the estimate.
  std::uintmax_t max_memory_bytes = 0;
  /// What checking a model takes per statement, at least (bgsim check, its peak): measured
  /// 0.44 kB on 10⁶ parameter lines (442 MB, the cheapest statement), 0.68 kB on a chain of 10⁵
  /// cells (1.2·10⁶ statements, 815 MB), 1.4 kB on a generated truck of 10⁴ suspensions.
  static constexpr std::uintmax_t kBytesPerStatement = 400;
};

struct ParseOptions {
  /// `--set name=value` overrides of parameters and simulation settings, in order. A value is an
  /// expression with an optional unit ("2.5", "100 [km/h]", "cvode-adams" for the solver).
  std::vector<std::pair<std::string, std::string>> overrides;
  /// `--input NAME=EXPR` signals, in order (the last of a name wins): each is read as the
  /// statement `input NAME = EXPR` would be at the model's top level (an expression of t with a
  /// unit, `iso8608(...)`, `table(...)` relative to the working folder, `delay`, `rate`) and
  /// checked the same way, its diagnostics located in a source named "--input NAME". It takes the
  /// place of the model's own `input NAME` (by its full name), or is added after the model.
  std::vector<std::pair<std::string, std::string>> inputs;
  ParseLimits limits;
};

/// The format version this library reads and writes.
inline constexpr int kFormatVersion = 1;

/// Parses a model from text; `file_name` names it in diagnostics and resolves includes.
/// Throws ModelError carrying every error found (render them with `sources`).
[[nodiscard]] Model parse_model(std::string_view text, const std::string& file_name,
                                SourceManager& sources, const ParseOptions& options = {});

/// The inputs of `system` as functions of time, from the model's `input` statements: each
/// source's value, with signal names replaced by their expressions, must come down to an
/// expression of t and the parameters. Throws Error naming a source whose signal is undefined.
[[nodiscard]] InputFunction signal_inputs(const Model& model, const EquationSystem& system);

/// Every table input that does not extrapolate (`extrapolate = error`, the default) must cover
/// the times a simulation from `t_start` to `t_end` reads it at: that span, shifted by the
/// delays through which other inputs read it. Throws ModelError with one diagnostic per table
/// that does not, located at its `table(...)`. parse_model checks the model's own span, from 0 to
/// its `t_end` (after --set); call this for another.
void check_table_spans(const Model& model, double t_start, double t_end);

/// The initial state of `system` from the model's `init` statements (zero elsewhere). Throws
/// Error naming an `init` whose element has no state (not storage, or in derivative causality).
[[nodiscard]] std::vector<double> initial_state(const Model& model, const EquationSystem& system);

/// How a model's inputs follow its one ISO 8608 road, for frequency-domain analysis: each input
/// whose signal comes down to the road through `delay` and `rate` is a channel
/// u_k(t) = dⁿz/dtⁿ(t − τ_k) of the road height z(t).
struct RoadExcitation {
  const Signal* road = nullptr;             ///< the model's iso8608 signal
  std::vector<ExcitationChannel> channels;  ///< one per road-driven input
  std::vector<std::string> other_inputs;    ///< inputs not driven by the road (constant loads, ...)
};
/// `base` names the excitation signal; empty means the model's one iso8608 road. Throws Error when
/// there is no such signal (or more than one road), or an input uses it in a way that is not a
/// delay or a rate of it (a sum, a product, a function).
[[nodiscard]] RoadExcitation road_excitation(const Model& model, const EquationSystem& system,
                                             const std::string& base = {});

/// Each input of `system` as a constant plus a sum of harmonics, or piecewise one, for
/// simulate_exact_linear, when every input is one: constants, iso8608 roads, `sin` and `cos` of
/// `a*t + b`, `step(a*t + b)` for a > 0, and sums, constant multiples, delays and rates of
/// these, and products of steps with any of them (a sine switched on or off). Nothing when any
/// input is something else (a table, a ramp, a product of two harmonic signals, more than 1000
/// switches, the rate of a step), or when an input that switches reaches ẋ or an output through
/// its rate: those need a solver.
[[nodiscard]] std::optional<std::vector<HarmonicSignal>> harmonic_inputs(
    const Model& model, const EquationSystem& system);

/// The whole of the file `path` as text. Throws ModelError (naming the file, no location) when it
/// does not exist, is not a regular file (a directory, a device such as /dev/zero, a FIFO: read
/// whole, these would never end or never come) or is larger than `max_bytes`; `what` names it in
/// the message ("model", "study file", ...).
[[nodiscard]] std::string read_input_file(const std::filesystem::path& path,
                                          std::uintmax_t max_bytes, std::string_view what);

/// The `--set` overrides that give every ISO 8608 road of `model` the speed `speed` [m/s]: one
/// per parameter that a road's `speed =` names (written "V [m/s]", exactly), so that the delays
/// written with that parameter follow, whatever the model calls it. Throws ModelError located at
/// each road whose speed is any other expression (a number, `v / 3.6`: which delays follow it
/// cannot be known), and Error when the model has no road or the speed is not positive.
[[nodiscard]] std::vector<std::pair<std::string, std::string>> road_speed_overrides(
    const Model& model, double speed);

/// same_equations (bondgraph/equations.hpp) of two models, each derived with its own outputs:
/// whether a system derived from `a` serves `b` (a road's class or speed changes the inputs only).
[[nodiscard]] bool same_equations(const Model& a, const Model& b);

/// Reads and parses the model file `path` (read_input_file, up to options.limits.max_file_bytes).
[[nodiscard]] Model load_model(const std::filesystem::path& path, SourceManager& sources,
                               const ParseOptions& options = {});

}  // namespace bondgraph
