#pragma once
// check() and lower(): the elaborated statements (elaborated.hpp) into a checked Model. One
// class, in four files: check.cpp reads the statements in order (parameters, inputs with their
// roads and tables); lower.cpp builds the graph and checks what needs it (signals, outputs,
// inits); check_units.cpp checks units and dimensions; signals.cpp evaluates a parsed model's
// signals.

#include <map>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "bondgraph/name_index.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/suggest.hpp"
#include "chunked.hpp"
#include "csv.hpp"
#include "elaborated.hpp"

namespace bondgraph {

/// The settings of a `simulate` block.
inline const std::set<std::string> kSimulationSettings = {"t_end", "dt", "solver", "rtol",
                                                         "atol"};

/// The tables that do not extrapolate and are read outside their rows by a simulation from t0 to
/// t1: every signal is read over [t0, t1], and a delay reads its source over the span it is read
/// over, shifted by the delay.
[[nodiscard]] std::vector<Diagnostic> table_span_errors(
    const std::vector<Signal>& signals, const std::unordered_map<std::string, double>& params,
    double t0, double t1);

/// `diagnostics` with each one found alike in several instances of a submodel (the same place in
/// its body, the same message once the instance's prefix is taken off) kept once, in the body's
/// words, with a note naming the instances.
[[nodiscard]] std::vector<Diagnostic> merge_instances(std::vector<Diagnostic> diagnostics);

struct ParamDecl {
  std::string name;
  Expr expression;
  double scale = 1.0;
  SourceLocation location;
  std::optional<double> value;
  std::optional<Dimension> unit;     // as written: [kg]
  std::optional<Quantity> quantity;  // the dimensional check's, once worked out
  std::shared_ptr<const elaborated::ParamRange> range;  // `in LOW .. HIGH`; null: any value
  std::uint32_t id = 0;                                 // its place in the checker's parameters
  std::int32_t set_by = -1;  // the --set that gives its value (in the overrides), or -1
  bool evaluating = false;
  bool first = true;  // the first declaration of its name (a later one is an error)
};
using ElementDecl = elaborated::Element;
using BondDecl = elaborated::Bond;
using HintDecl = elaborated::Hint;
using OutputDecl = elaborated::Output;
using InitDecl = elaborated::Init;
using SettingDecl = elaborated::Setting;

class Checker {
 public:
  Checker(SourceManager& sources, const ParseLimits& limits) : sources_(sources), limits_(limits) {}

  /// The model, or ModelError with every error found (elaboration's among them, in order).
  Model run(elaborated::Model model);

 private:
  // Errors beyond this many are counted, not kept: a file of a million mistakes still ends fast
  // (and the did-you-mean searches, linear in the names each, stop too).
  static constexpr std::size_t kMaxErrors = 200;
  void error(std::string message, SourceLocation loc, std::vector<Diagnostic> notes = {}) {
    if (errors_.size() > kMaxErrors) return;
    if (errors_.size() == kMaxErrors) {
      errors_.push_back({Severity::kError,
                         "too many errors; the first " + std::to_string(kMaxErrors) + " are shown",
                         std::move(loc),
                         {}});
      return;
    }
    errors_.push_back({Severity::kError, readable_accessors(std::move(message)), std::move(loc),
                       std::move(notes)});
  }
  // An accessor the parser holds as '@state:X:LINE:COL' until the graph exists reads, in a
  // message, as written: 'state(X)'. Where one is not allowed (a parameter, an init, an input),
  // the message says where accessors belong.
  static std::string readable_accessors(std::string message) {
    bool found = false;
    for (std::size_t at = message.find("'@"); at != std::string::npos;
         at = message.find("'@", at + 1)) {
      const std::size_t end = message.find('\'', at + 1);
      if (end == std::string::npos) break;
      const std::string inner = message.substr(at + 2, end - at - 2);
      const auto c1 = inner.find(':');
      const auto c2 = inner.find(':', c1 == std::string::npos ? c1 : c1 + 1);
      if (c1 == std::string::npos || c2 == std::string::npos) continue;
      const std::string text = inner.substr(0, c1) + "(" + inner.substr(c1 + 1, c2 - c1 - 1) + ")";
      message.replace(at + 1, end - at - 1, text);
      found = true;
    }
    if (found && message.find("unknown name") != std::string::npos) {
      message +=
          "; state(), effort(), flow() and der() are read by outputs, and all but der() "
          "by elements";
    }
    return message;
  }
  // A close name, for the first kMaxSuggestions misses: each costs a scan of `candidates`, so
  // that thousands of unknown names stay linear in their number.
  [[nodiscard]] std::optional<std::string> suggest(std::string_view name,
                                                   std::span<const std::string> candidates) {
    if (errors_.size() >= kMaxErrors || suggestions_ == kMaxSuggestions) return std::nullopt;
    ++suggestions_;
    return closest_match(name, candidates);
  }
  // Whether suggest() would look: call sites that must first gather the names ask this.
  [[nodiscard]] bool can_suggest() const {
    return errors_.size() < kMaxErrors && suggestions_ < kMaxSuggestions;
  }
  static constexpr std::size_t kMaxSuggestions = 50;
  std::size_t suggestions_ = 0;

  // The errors in the order of the text, an error found in several instances once (with the
  // instances named), and the model refused if there are any.
  void throw_if_errors();

  // The statements, in order.
  void on(elaborated::Param& p);
  void on(elaborated::Element& e);
  void on(std::unique_ptr<elaborated::Bond>& b);
  void on(elaborated::Hint& h);
  void on(elaborated::Output& o);
  void on(elaborated::Init& i);
  void on(std::unique_ptr<elaborated::Input>& in);
  void on(std::unique_ptr<elaborated::Simulate>& s);
  void on(std::unique_ptr<elaborated::Report>& r);

  void road_signal(const elaborated::Input& in, Signal& sig);
  static void apply_road_setting(Signal& sig, const std::string& key, double x);
  bool road_setting_fits(const std::string& key, double x, const SourceLocation& where);
  // A numeric iso8608 setting, re-evaluated once --set overrides are applied.
  struct PendingRoadSetting {
    std::string signal;
    std::string key;
    Expr value;
    SourceLocation where;
    std::optional<Dimension> unit;
  };
  std::vector<PendingRoadSetting> pending_road_;
  // The harmonics of the roads checked so far, against limits_.max_road_harmonics; the error for
  // going over it is given once.
  std::size_t road_harmonics_ = 0;
  bool road_harmonics_refused_ = false;
  // A road's spec, an error at `where` if it is invalid or its harmonics go over the budget
  // (counted before any is generated).
  void validate_road(const Signal& sig, const SourceLocation& where);
  void table_signal(const elaborated::Input& in, Signal& sig, double to_si);
  std::shared_ptr<const CsvData> read_table_file(const std::string& path,
                                                 const SourceLocation& named_at, const Signal& sig);
  // Each CSV file is read once, however many inputs use it (nullptr: it had errors).
  std::map<std::string, std::shared_ptr<const CsvData>> csv_files_;
  // The dimensional check (docs/language.md, Units): quantities of parameters and inputs, worked
  // out on demand and reported once.
  Quantity parameter_quantity(ParamDecl& p);
  Quantity signal_quantity(const std::string& name);
  std::optional<Quantity> symbol_quantity(const std::string& name);
  Quantity value_quantity(const Expr& expression, const std::optional<Dimension>& unit,
                          const SourceLocation& where, const std::string& what,
                          const QuantityLookup& lookup);
  void check_dimensions(Model& model);
  std::unordered_map<std::string, std::size_t> signal_index_;
  std::unordered_map<std::string, Quantity> signal_quantities_;
  // Inputs whose unit scales them (`... [kN]`): the expression as written, for the check.
  std::unordered_map<std::string, Expr> written_inputs_;
  static constexpr int kMaxQuantityDepth = 500;
  int quantity_depth_ = 0;
  struct DepthGuard {
    explicit DepthGuard(int& depth) : depth_(depth) { ++depth_; }
    ~DepthGuard() { --depth_; }
    DepthGuard(const DepthGuard&) = delete;
    DepthGuard& operator=(const DepthGuard&) = delete;
    int& depth_;
  };
  std::unordered_set<std::string> signals_inferring_;
  double parameter_value(ParamDecl& p);
  // A declared parameter's value, for evaluating an expression: without building a map of all
  // the parameters for each statement. Throws EvaluationError for another name.
  double known_parameter(const std::string& name) {
    const std::size_t k = find_param(name);
    if (k == kNoParam) throw EvaluationError("unknown symbol '" + name + "'");
    return parameter_value(params_[k]);
  }
  // The first declaration of the parameter `name` in params_, or kNoParam.
  static constexpr std::size_t kNoParam = name_index::kNone;
  [[nodiscard]] auto param_name() const {
    return [this](std::uint32_t k) -> std::string_view { return params_[k].name; };
  }
  [[nodiscard]] std::size_t find_param(std::string_view name) const {
    return param_index_.find(name, param_name());
  }
  [[nodiscard]] bool is_param(std::string_view name) const { return find_param(name) != kNoParam; }
  // finish() in its phases, in order (lower.cpp; the signals' in lower_signals.cpp).
  Model finish();
  void apply_overrides();
  bool check_signal_names();
  BondGraphBuilder lower_statements();
  SimulationSettings simulation_settings();
  void check_signals();
  void recheck_roads_and_tables(double t_end);
  void lower_inits(Model& model);
  void lower_outputs(Model& model);
  // A parameter's value against its range (`in LOW .. HIGH`), once the overrides are applied.
  void check_range(ParamDecl& p, double value);
  // The names an elaborated statement's expressions read (parameters' own expressions aside).
  void note_reads(const elaborated::Statement& st);
  // A warning, with its line, for each parameter that nothing in use reads (docs/language.md).
  void warn_unread_parameters();
  void check_output_names(const Model& model);
  static void placeholder(BondGraphBuilder& b, const ElementDecl& d);
  Expr resolve_placeholders(const Expr& e, const BondGraph& graph, const SourceLocation& where);
  // The accessors of an element's value or law as the library names them (state_of(), ...).
  Expr element_accessors(const Expr& e, const ElementDecl& d);
  // "element 'NAME' (KIND)", for messages.
  static std::string element_description(const ElementDecl& d) {
    return "element '" + d.name + "' (" + std::string(kind_name(d.kind)) + ")";
  }

  SourceManager& sources_;
  ParseLimits limits_;
  std::vector<Diagnostic> errors_;
  std::vector<Diagnostic> warnings_;
  std::vector<elaborated::Override> overrides_;
  std::map<std::string, std::map<std::string, std::string>> instance_ports_;
  std::map<std::string, SourceLocation> instances_;
  ChunkedDeque<ParamDecl> params_;  // a model of 10^6 parameters grows without moving them
  // The parameters each parameter's expression names (a name read twice, twice): params_[k]'s
  // are param_reads_[param_reads_begin_[k] .. param_reads_begin_[k + 1]). Found in one walk of
  // the expressions once the overrides are applied (index_param_reads), for the walks after it
  // (unread parameters, evaluation order, dimensions); empty before.
  std::vector<std::uint32_t> param_reads_, param_reads_begin_;
  void index_param_reads();
  // f(j) for each parameter j that params_[k]'s expression names.
  template <class F>
  void for_each_param_read(std::size_t k, F&& f) const {
    if (!param_reads_begin_.empty()) {
      for (std::uint32_t i = param_reads_begin_[k]; i < param_reads_begin_[k + 1]; ++i)
        f(static_cast<std::size_t>(param_reads_[i]));
      return;
    }
    params_[k].expression.for_each_symbol([&](const std::string& name) {
      if (const std::size_t j = find_param(name); j != kNoParam) f(j);
    });
  }
  name_index::NameIndex param_index_;  // name → its first declaration in params_
  // Deques: a 10^5-element model grows these without ever moving what they hold.
  ChunkedDeque<ElementDecl> elements_;
  ChunkedDeque<std::unique_ptr<BondDecl>> bonds_;  // as elaborated: moved, not copied
  std::vector<HintDecl> hints_;
  std::vector<OutputDecl> outputs_;
  std::vector<Signal> signals_;
  std::vector<InitDecl> inits_;
  std::vector<SettingDecl> settings_;
  std::unordered_set<std::string> reads_;  // every name an element, input, output, init or setting reads
  std::vector<std::pair<std::string, SourceLocation>> command_line_inputs_;  // --input NAME=...
  void warn_unread_command_line_inputs();
  int version_ = kFormatVersion;
};

}  // namespace bondgraph
