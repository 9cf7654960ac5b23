#include "bondgraph/parser.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <deque>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <span>
#include <sstream>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include <tao/pegtl/contrib/parse_tree.hpp>

#include "bondgraph/suggest.hpp"
#include "csv.hpp"
#include "grammar.hpp"
#include "units.hpp"

namespace bondgraph {

// ---------------------------------------------------------------------------------------------
// SourceManager

void SourceManager::add(std::string path, std::string text, std::uint32_t first_line) {
  files_[std::move(path)][std::max<std::uint32_t>(first_line, 1)] = std::move(text);
}

const std::string* SourceManager::text(const std::string& path) const {
  auto it = files_.find(path);
  return it == files_.end() || it->second.empty() ? nullptr : &it->second.begin()->second;
}

std::string SourceManager::render(const Diagnostic& d) const {
  std::string out = d.location.to_string();
  if (!out.empty()) out += ": ";
  out += to_string(d.severity);
  out += ": " + d.message + "\n";
  const auto file = files_.find(d.location.file);
  // The part of the file that holds the line: the last one that starts at or before it.
  const auto part = file == files_.end() ? std::map<std::uint32_t, std::string>::const_iterator{}
                                         : file->second.upper_bound(d.location.line);
  if (d.location.known() && file != files_.end() && part != file->second.begin()) {
    const auto& [first_line, text_of_part] = *std::prev(part);
    const std::string* t = &text_of_part;
    {
      std::size_t begin = 0;
      for (std::uint32_t line = first_line; line < d.location.line && begin != std::string::npos;
           ++line) {
        begin = t->find('\n', begin);
        if (begin != std::string::npos) ++begin;
      }
      if (begin != std::string::npos && begin <= t->size()) {
        const std::size_t end = std::min(t->find('\n', begin), t->size());
        std::string line = t->substr(begin, end - begin);
        if (!line.empty() && line.back() == '\r') line.pop_back();
        out += "  " + line + "\n  ";
        // Keep tabs so the caret lines up under the column in a terminal.
        for (std::uint32_t c = 1; c < d.location.column && c - 1 < line.size(); ++c) {
          out += line[c - 1] == '\t' ? '\t' : ' ';
        }
        out += "^\n";
      }
    }
  }
  for (const Diagnostic& n : d.notes) out += render(n);
  return out;
}

std::string SourceManager::render(const std::vector<Diagnostic>& ds) const {
  std::string out;
  for (const Diagnostic& d : ds) out += render(d);
  return out;
}

namespace {

// A parse-tree node that refers to its input's name instead of holding a copy: lines of loop
// iterations are read from inputs named "FILE[n=1234]", and a copy of that in every node of
// every line was most of the cost of reading a large loop. Nodes never outlive their input.
//
// The parser makes and drops a node for every attempt at a selected rule, and allocation was
// about a third of the cost of reading a large model: nodes come from a per-thread free list
// (bounded), except under AddressSanitizer, which should see every node's life.
#if defined(__SANITIZE_ADDRESS__)
#define BONDGRAPH_ADDRESS_SANITIZER 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define BONDGRAPH_ADDRESS_SANITIZER 1
#endif
#endif
struct Node : tao::pegtl::parse_tree::basic_node<Node, std::string_view> {
#if !defined(BONDGRAPH_ADDRESS_SANITIZER)
  static void* operator new(std::size_t size) {
    std::vector<void*>& free = free_list();
    if (size != sizeof(Node) || free.empty()) return ::operator new(size);
    void* p = free.back();
    free.pop_back();
    return p;
  }
  static void operator delete(void* p, std::size_t size) noexcept {
    std::vector<void*>& free = free_list();
    if (size != sizeof(Node) || free.size() >= kMaxFree) {
      ::operator delete(p);
      return;
    }
    free.push_back(p);  // capacity reserved: never throws
  }

 private:
  static constexpr std::size_t kMaxFree = 4096;
  // Nodes kept for reuse; freed with the thread.
  struct FreeList : std::vector<void*> {
    FreeList() { reserve(kMaxFree); }
    ~FreeList() {
      for (void* p : *this) ::operator delete(p);
    }
    FreeList(const FreeList&) = delete;
    FreeList& operator=(const FreeList&) = delete;
  };
  static std::vector<void*>& free_list() {
    thread_local FreeList list;
    return list;
  }
#endif
};
namespace g = bg;

// Conversions that report overflow instead of throwing.
std::optional<int> to_int(const std::string& text) {
  int v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

std::optional<double> to_double(const std::string& text) {
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size() || !std::isfinite(v))
    return std::nullopt;
  return v;
}

template <typename... Rules>
bool is(const Node& n) {
  return (n.is_type<Rules>() || ...);
}

// Element declarations as written, before the builder sees them.
struct ElementDecl {
  std::string name;
  ElementKind kind;
  std::optional<Expr> value;      // "= expr [unit]"
  std::optional<Dimension> unit;  // of the value, when written
  std::optional<char> law_var;    // ": e = ..." or ": f = ..."
  std::optional<Expr> law;
  SourceLocation location;
};

struct ParamDecl {
  std::string name;
  Expr expression;
  double scale = 1.0;
  SourceLocation location;
  std::optional<double> value;
  bool evaluating = false;
  std::optional<Dimension> unit;     // as written: [kg]
  std::optional<Quantity> quantity;  // the dimensional check's, once worked out
};

struct Endpoint_ {
  std::string element;
  std::string port;
  SourceLocation location;
};

struct BondDecl {
  Endpoint_ tail, head;
  std::string name;
  CausalityHint hint;
  SourceLocation location;
};

struct HintDecl {
  std::string element;
  std::string causality;
  HintStrength strength = HintStrength::kPreferred;
  SourceLocation location;
};

struct OutputDecl {
  std::string name;
  Expr expression;
  SourceLocation location;
};

struct SettingDecl {
  std::string name;
  Expr expression;
  double scale = 1.0;
  std::optional<Dimension> unit;
  std::string text;
  SourceLocation location;
};

constexpr std::uintmax_t kMaxFileBytes = 64ULL << 20;  // a model larger than this is not a model
constexpr std::size_t kMaxIncludeDepth = 64;

const std::set<std::string> kSettings = {"t_end", "dt", "solver", "rtol", "atol"};
const std::set<std::string> kSolvers = {"cvode-bdf", "cvode-adams", "arkode-erk", "rk4", "ida"};

// The tables that do not extrapolate and are read outside their rows by a simulation from t0 to
// t1: every signal is read over [t0, t1], and a delay reads its source over the span it is read
// over, shifted by the delay. In order from the signals nobody reads to the ones they read.
std::vector<Diagnostic> table_span_errors(const std::vector<Signal>& signals,
                                          const std::unordered_map<std::string, double>& params,
                                          double t0, double t1) {
  const std::size_t n = signals.size();
  std::unordered_map<std::string, std::size_t> index;
  for (std::size_t i = 0; i < n; ++i) index.emplace(signals[i].name, i);
  std::vector<std::vector<std::pair<std::size_t, double>>> reads(n);  // signal read, delay
  std::vector<std::size_t> readers(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const Signal& s = signals[i];
    std::set<std::string> names;
    if (s.kind == Signal::Kind::kExpression) names = s.expression.symbols();
    if (!s.source.empty()) names.insert(s.source);
    double delay = 0.0;
    if (s.kind == Signal::Kind::kDelay) {
      try {
        delay = s.expression.evaluate(params);
      } catch (const EvaluationError&) {
        delay = 0.0;  // reported with the delay's own statement
      }
      if (!std::isfinite(delay)) delay = 0.0;
    }
    for (const std::string& name : names) {
      const auto it = index.find(name);
      if (it == index.end() || it->second == i) continue;
      reads[i].emplace_back(it->second, delay);
      ++readers[it->second];
    }
  }
  std::vector<double> lo(n, t0);
  std::vector<double> hi(n, t1);
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < n; ++i) {
    if (readers[i] == 0) order.push_back(i);
  }
  for (std::size_t q = 0; q < order.size(); ++q) {  // signals in a cycle are never reached
    const std::size_t i = order[q];
    for (const auto& [j, delay] : reads[i]) {
      lo[j] = std::min(lo[j], lo[i] - delay);
      hi[j] = std::max(hi[j], hi[i] - delay);
      if (--readers[j] == 0) order.push_back(j);
    }
  }
  std::vector<Diagnostic> out;
  for (std::size_t i = 0; i < n; ++i) {
    const Signal& s = signals[i];
    if (s.kind != Signal::Kind::kTable || !s.table ||
        s.table->extrapolation() != TimeTable::Extrapolation::kError)
      continue;
    const TimeTable& table = *s.table;
    const double slack = 1e-12 * std::max({1.0, std::abs(lo[i]), std::abs(hi[i])});
    if (lo[i] >= table.t_first() - slack && hi[i] <= table.t_last() + slack) continue;
    std::string message = "input '" + s.name + "': the table '" + s.table_file +
                          "' covers t = " + format_number(table.t_first()) + " .. " +
                          format_number(table.t_last()) + " s, but the simulation ";
    if (lo[i] == t0 && hi[i] == t1) {
      message += "runs over t = " + format_number(t0) + " .. " + format_number(t1) + " s";
    } else {
      message += "(t = " + format_number(t0) + " .. " + format_number(t1) +
                 " s) reads it over t = " + format_number(lo[i]) + " .. " + format_number(hi[i]) +
                 " s through delays";
    }
    message += "; extend the table, shorten the simulation, or choose extrapolate = hold or linear";
    out.push_back({Severity::kError, std::move(message), s.location, {}});
  }
  return out;
}

class Parser {
 public:
  Parser(SourceManager& sources, const ParseOptions& options)
      : sources_(sources), options_(options) {}

  Model run(std::string_view text, const std::string& file) {
    parse_file(std::string(text), file);
    return finish();
  }

 private:
  SourceLocation at(const Node& n) const {
    // The nodes of one statement share their input's name: it is made a SourceFile once.
    if (n.source != at_file_.str()) at_file_ = SourceFile(std::string(n.source));
    return {at_file_, static_cast<std::uint32_t>(n.m_begin.line),
            static_cast<std::uint32_t>(n.m_begin.column)};
  }
  mutable SourceFile at_file_;  // the file name of the last location made by at()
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
  [[nodiscard]] std::optional<std::string> suggest(std::string_view name,
                                                   std::span<const std::string> candidates) const {
    if (errors_.size() >= kMaxErrors) return std::nullopt;
    return closest_match(name, candidates);
  }

  void parse_file(const std::string& text, const std::string& file);
  // One line through the grammar and into statement(); false when the file is not ours.
  bool parse_line(std::string_view text, const std::string& file, std::size_t byte, int line,
                  bool& first_statement, bool& header_seen);

  // Submodels: `submodel NAME(P, Q = DEFAULT)` ... `end` records body lines; `instance X =
  // NAME(P = ...)` replays them with every local name prefixed "X_" (ports reached as X.port
  // in bonds). A text-level expansion, so that every statement keeps its full meaning inside.
  struct SubmodelLine {
    std::string text;
    int line = 0;
  };
  struct Submodel {
    std::string name;
    std::vector<std::pair<std::string, std::string>> params;  // name, default text ("" = none)
    std::vector<SubmodelLine> lines;
    SourceLocation location;
  };
  // `for VAR = FIRST .. LAST` ... `end`: the body's lines, replayed once for each value with the
  // variable replaced by the number and each `{EXPR}` in a name by its whole-number value, in a
  // virtual file FILE[VAR=VALUE] per iteration so that diagnostics show the expanded line.
  struct Loop {
    std::string var;
    std::string first, last;  // the bounds' texts
    std::uint32_t first_column = 0, last_column = 0;
    SourceLocation location;
    bool valid = true;  // a header with errors: the body is skipped
    std::vector<SubmodelLine> lines;
  };
  // One sequence of lines: a file, an instance's body, a loop's iteration. A submodel definition
  // or a loop body is recorded until its `end`.
  struct Stream {
    std::string file;
    bool header_seen = true;
    bool in_loop = false;  // a loop's iteration: its `{EXPR}` are read already
    std::vector<std::pair<std::string, SourceLocation>> loop_vars;  // of the loops around
    std::optional<Submodel> submodel;
    std::optional<Loop> loop;
    int nesting = 0;  // for ... end inside the block recorded
  };
  void process_line(Stream& s, std::string_view text, int line, int depth);
  void close_stream(Stream& s);
  void open_submodel(Stream& s, std::string_view text, std::string_view rest, int line);
  void open_loop(Stream& s, std::string_view text, std::string_view rest, int line);
  void expand_loop(const Loop& loop, const Stream& s, int depth);
  std::optional<std::string> interpolate(std::string_view text, const std::string& file, int line);
  std::optional<double> declared_constant(const std::string& name);
  std::optional<double> constant_expression(std::string_view text, const std::string& file,
                                            int line, std::uint32_t column,
                                            const std::string& what);
  void spend_expansion(std::size_t lines, const SourceLocation& where);
  std::optional<std::pair<Expr, double>> early_override(const std::string& name);
  void instantiate(const std::string& text, const std::string& file, int line, int depth);
  std::map<std::string, Submodel> submodels_;
  std::map<std::string, std::map<std::string, std::string>>
      instance_ports_;  // instance → port → element
  std::map<std::string, SourceLocation> instances_;
  // Instances multiply: a budget on the lines they expand to keeps every input bounded.
  static constexpr std::size_t kMaxExpandedLines = 500000;
  static constexpr std::size_t kMaxInstances = 50000;
  std::size_t expanded_lines_ = 0;
  bool expansion_exhausted_ = false;
  static const Node* lone_call(const Node& sum);
  void road_signal(const Node& call, Signal& sig);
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
  void table_signal(const Node& call, const std::string& file, Signal& sig, double to_si);
  std::shared_ptr<const CsvData> read_table_file(const std::string& path,
                                                 const SourceLocation& named_at, const Signal& sig);
  // Each CSV file is read once, however many inputs use it (nullptr: it had errors).
  std::map<std::string, std::shared_ptr<const CsvData>> csv_files_;
  void missing_format(const std::string& file, int line, std::string_view text);
  void statement(const Node& n, const std::string& file, bool& header_seen);
  Expr expression(const Node& n);
  Expr product(const Node& n);
  Expr unary(const std::vector<std::unique_ptr<Node>>& children, std::size_t& i);
  Expr operand(const Node& n);
  std::pair<Expr, double> value(const Node& n);
  double unit_scale(const Node& unit);
  // The dimension of the unit written after a value ("expression [unit]"), if any; unknown unit
  // names are reported by unit_scale and skipped here.
  std::optional<Dimension> value_unit(const Node& value);
  // A unit's scale to SI and its dimension; `report`: say what is wrong with it.
  std::pair<double, Dimension> unit_value(const Node& unit, bool report);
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
    const auto it = param_index_.find(name);
    if (it == param_index_.end()) throw EvaluationError("unknown symbol '" + name + "'");
    return parameter_value(params_[it->second]);
  }
  Model finish();
  void check_output_names(const Model& model);
  static void placeholder(BondGraphBuilder& b, const ElementDecl& d);
  Expr resolve_placeholders(const Expr& e, const BondGraph& graph, const SourceLocation& where);
  // The accessors of an element's value or law as the library names them (state_of(), ...).
  Expr element_accessors(const Expr& e, const std::string& who, const SourceLocation& where);

  SourceManager& sources_;
  const ParseOptions& options_;
  std::vector<Diagnostic> errors_;
  std::vector<Diagnostic> warnings_;
  std::vector<std::string> include_stack_;
  // Files read so far (normalised), with the include or import that read each (none: the model).
  std::unordered_map<std::string, SourceLocation> files_read_;
  SourceLocation include_at_;  // the include or import whose file parse_file() reads next
  std::vector<ParamDecl> params_;
  std::unordered_map<std::string, std::size_t> param_index_;  // name → first declaration in params_
  // Deques: a 10^5-element model grows these without ever moving what they hold.
  std::deque<ElementDecl> elements_;
  std::deque<BondDecl> bonds_;
  std::vector<HintDecl> hints_;
  std::vector<OutputDecl> outputs_;
  std::vector<Signal> signals_;
  struct InitDecl {
    std::string name;
    Expr value;
    SourceLocation location;
    std::optional<Dimension> unit;
  };
  std::vector<InitDecl> inits_;
  std::vector<SettingDecl> settings_;
  int version_ = kFormatVersion;
};

void Parser::missing_format(const std::string& file, int line, std::string_view text) {
  Diagnostic d{Severity::kError,
               "missing format line: a bgsim model starts with 'bondgraph " +
                   std::to_string(kFormatVersion) + "'",
               {file, static_cast<std::uint32_t>(line), 1},
               {}};
  // Another bond-graph tool writes YAML into files named .bg: recognise it and say so.
  const bool yaml = text.rfind("---", 0) == 0 || text.find(": ") != std::string_view::npos ||
                    (!text.empty() && text.back() == ':');
  if (yaml) {
    d.notes.push_back(
        {Severity::kNote,
         "this looks like YAML, as another bond-graph tool writes into .bg files; bgsim "
         "reads only its own format",
         {},
         {}});
  }
  errors_.push_back(std::move(d));
}

void Parser::parse_file(const std::string& text, const std::string& file) {
  files_read_.emplace(std::filesystem::path(file).lexically_normal().string(), include_at_);
  include_at_ = {};
  sources_.add(file, text);
  include_stack_.push_back(file);
  Stream stream;
  stream.file = file;
  stream.header_seen = false;
  bool first_statement = true;
  std::size_t begin = 0;
  int line = 1;
  while (begin <= text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string::npos) end = text.size();
    // CRLF files (written on Windows) read as LF files: the '\r' is not part of the line.
    const std::size_t stop = end > begin && text[end - 1] == '\r' ? end - 1 : end;
    const std::string_view this_line(text.data() + begin, stop - begin);
    if (first_statement) {
      if (!parse_line(this_line, file, begin, line, first_statement, stream.header_seen)) {
        include_stack_.pop_back();
        return;  // not our format: reading on would only produce noise
      }
    } else {
      process_line(stream, this_line, line, 0);
    }
    if (end == text.size()) break;
    begin = end + 1;
    ++line;
  }
  close_stream(stream);
  if (first_statement) {
    error(
        "empty model: a bgsim model starts with 'bondgraph " + std::to_string(kFormatVersion) + "'",
        {file, 1, 1});
  }
  include_stack_.pop_back();
}

namespace {

// The number of blanks before a line's first word.
std::size_t trimmed_start(std::string_view line) {
  std::size_t i = 0;
  while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
  return i;
}

}  // namespace

bool Parser::parse_line(std::string_view text, const std::string& file, std::size_t byte, int line,
                        bool& first_statement, bool& header_seen) {
  const char* b = text.data();
  const char* e = text.data() + text.size();
  tao::pegtl::memory_input<> in(b, e, file, byte, static_cast<std::size_t>(line), 1);
  try {
    g::nesting depth;
    auto root = tao::pegtl::parse_tree::parse<g::statement, Node, g::selector, tao::pegtl::nothing,
                                              g::control>(in, depth);
    if (root && !root->children.empty()) {
      const Node& st = *root->children.front();
      if (first_statement && !is<g::header>(st)) {
        missing_format(file, line, text);
        return false;
      }
      first_statement = false;
      statement(st, file, header_seen);
    }
  } catch (const tao::pegtl::parse_error& pe) {
    const auto& pos = pe.positions().front();
    if (first_statement) {
      // The first statement must be the format line; say that rather than what else went wrong.
      missing_format(file, line, text);
      return false;
    }
    std::string message(pe.message());
    // A misspelt statement word at the start of the line: name the statement meant.
    if (pos.byte == byte + trimmed_start(text) &&
        message.starts_with("unexpected text; a statement is one of")) {
      static const std::vector<std::string> kWords = {
          "bondgraph", "include",  "import",   "param",    "bond", "hint", "input", "init",
          "output",    "simulate", "submodel", "instance", "for",  "port", "end"};
      std::string_view word = text.substr(trimmed_start(text));
      word = word.substr(
          0,
          std::min(word.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ_"),
                   word.size()));
      if (auto m = suggest(word, kWords))
        message = "unknown statement '" + std::string(word) + "'; did you mean '" + *m + "'?";
    }
    error(std::move(message),
          {file, static_cast<std::uint32_t>(pos.line), static_cast<std::uint32_t>(pos.column)});
  }
  return true;
}

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

// The line without its comment (a '#' outside a string).
std::string_view code_of(std::string_view s) {
  bool in_string = false;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '"') in_string = !in_string;
    if (s[i] == '#' && !in_string) return trim(s.substr(0, i));
  }
  return trim(s);
}

// ASCII, as the grammar's identifiers (and not the locale's letters).
bool is_ident_start(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_';
}
bool is_ident(char c) {
  return is_ident_start(c) || (c >= '0' && c <= '9');
}

// "word rest": the leading identifier and what follows it.
std::pair<std::string, std::string_view> leading_word(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size() && (is_ident(s[i]))) ++i;
  return {std::string(s.substr(0, i)), trim(s.substr(i))};
}

// Splits at commas outside parentheses and brackets.
std::vector<std::string> split_top_level(std::string_view s) {
  std::vector<std::string> out;
  int depth = 0;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= s.size(); ++i) {
    if (i == s.size() || (s[i] == ',' && depth == 0)) {
      const std::string_view part = trim(s.substr(start, i - start));
      if (!part.empty()) out.emplace_back(part);
      start = i + 1;
    } else if (s[i] == '(' || s[i] == '[') {
      ++depth;
    } else if (s[i] == ')' || s[i] == ']') {
      --depth;
    }
  }
  return out;
}

// Names the language keeps for itself: time and π never renamed, the law variables e f p q not
// inside a law (after the ':' of an element statement).
const std::set<std::string> kUnrenamed = {"t", "pi"};
const std::set<std::string> kLawVariables = {"e", "f", "p", "q"};
const std::set<std::string> kElementKinds = {"Se", "Sf",  "MSe", "MSf", "I", "C", "R",
                                             "TF", "MTF", "GY",  "MGY", "0", "1"};

// The names a submodel body declares, and the nested instances whose elements it names
// `inner_element`.
struct LocalNames {
  std::set<std::string> names;
  std::vector<std::string> nested_prefixes;  // "inner_" for each nested instance
  // Names written with `{EXPR}` inside a loop of the body: the word before the first '{' of
  // each ("m" for m{n}), and the whole pattern ("m{n}") for ports.
  std::set<std::string> stems;
  std::vector<std::string> patterns;
  [[nodiscard]] bool contains(const std::string& word) const {
    if (names.count(word) != 0) return true;
    return std::any_of(nested_prefixes.begin(), nested_prefixes.end(), [&](const std::string& p) {
      return word.size() > p.size() && word.compare(0, p.size(), p) == 0;
    });
  }
};

// Whether `name` is what the pattern `m{n}` (or `a{i}b{j}`) gives for some whole numbers.
bool matches_pattern(std::string_view name, std::string_view pattern) {
  std::size_t i = 0;
  std::size_t j = 0;
  while (i < pattern.size()) {
    if (pattern[i] == '{') {
      const std::size_t close = pattern.find('}', i);
      if (close == std::string_view::npos) return false;
      const std::size_t digits_start = j;
      while (j < name.size() && std::isdigit(static_cast<unsigned char>(name[j])) != 0) ++j;
      if (j == digits_start) return false;
      i = close + 1;
    } else {
      if (j >= name.size() || name[j] != pattern[i]) return false;
      ++i;
      ++j;
    }
  }
  return j == name.size();
}

// Every identifier of `line` that is local gets `prefix`, outside comments, strings, unit
// brackets and after a '.' (ports, dotted output names).
std::string rename_locals(std::string_view line, const LocalNames& local,
                          const std::string& prefix) {
  std::string out;
  std::size_t i = 0;
  int bracket = 0;
  bool in_string = false;
  // Where an element statement's law begins: its law variables are not names.
  std::size_t law_start = std::string_view::npos;
  {
    std::size_t k = 0;
    while (k < line.size() && (line[k] == ' ' || line[k] == '\t')) ++k;
    std::size_t w = k;
    while (w < line.size() && is_ident(line[w])) ++w;
    if (kElementKinds.count(std::string(line.substr(k, w - k))) != 0) law_start = line.find(':', w);
  }
  while (i < line.size()) {
    const char c = line[i];
    if (in_string) {
      out += c;
      in_string = c != '"';
      ++i;
    } else if (c == '"') {
      in_string = true;
      out += c;
      ++i;
    } else if (c == '#') {
      out.append(line.substr(i));
      break;
    } else if (c == '[' || c == ']') {
      bracket += c == '[' ? 1 : -1;
      out += c;
      ++i;
    } else if (is_ident_start(c) && (i == 0 || !is_ident(line[i - 1]))) {
      std::size_t j = i;
      while (j < line.size() && is_ident(line[j])) ++j;
      const std::string word(line.substr(i, j - i));
      // The rest of a name with `{EXPR}` in it (the "b" of a{n}b) is not a name of its own.
      const bool after_dot = i > 0 && (line[i - 1] == '.' || line[i - 1] == '}');
      const bool stem = j < line.size() && line[j] == '{';
      const bool rename = stem ? local.stems.count(word) != 0 : local.contains(word);
      const bool from_loop =
          !stem && !rename &&
          std::any_of(local.patterns.begin(), local.patterns.end(),
                      [&](const std::string& pattern) { return matches_pattern(word, pattern); });
      const bool law_variable =
          law_start != std::string_view::npos && i > law_start && kLawVariables.count(word) != 0;
      if (bracket == 0 && !after_dot && (rename || from_loop) && kUnrenamed.count(word) == 0 &&
          !law_variable)
        out += prefix;
      out += word;
      i = j;
    } else {
      out += c;
      ++i;
    }
  }
  return out;
}

// "name rest": the leading name, with the `{EXPR}` parts of a loop's names (m{n+1}_x).
std::pair<std::string, std::string_view> leading_name(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size()) {
    if (is_ident(s[i])) {
      ++i;
    } else if (s[i] == '{' && i > 0) {
      const std::size_t close = s.find('}', i);
      if (close == std::string_view::npos) break;
      i = close + 1;
    } else {
      break;
    }
  }
  return {std::string(s.substr(0, i)), trim(s.substr(i))};
}

// Words a loop variable cannot be: they would be replaced where they mean something else.
const std::set<std::string> kStatementWords = {
    "bondgraph", "include",  "param",    "bond",     "hint", "output", "input",
    "init",      "simulate", "submodel", "instance", "port", "end",    "for",
    "fixed",     "table",    "iso8608",  "delay",    "rate"};

// `line` with every use of the loop variable `var` replaced by `value`: outside comments,
// strings and unit brackets, not after a '.', not in a name written with `{}` (the m of m{n}),
// and not as the variable of a nested loop's header (which is an error of its own).
std::string substitute_variable(std::string_view line, const std::string& var,
                                const std::string& value) {
  std::string out;
  out.reserve(line.size() + 8);
  int bracket = 0;
  bool in_string = false;
  std::size_t skip_at = std::string_view::npos;  // the variable of `for VAR = ...`
  {
    const std::string_view code = trim(line);
    if (leading_word(code).first == "for") {
      const std::string_view after = leading_word(code).second;
      skip_at = static_cast<std::size_t>(after.data() - line.data());
    }
  }
  std::size_t i = 0;
  int string_brace = 0;  // inside `{...}` of a string: the variable is replaced there too
  while (i < line.size()) {
    const char c = line[i];
    if (in_string) {
      if (string_brace > 0 && is_ident_start(c) && !is_ident(line[i - 1])) {
        std::size_t j = i;
        while (j < line.size() && is_ident(line[j])) ++j;
        const std::string_view word = line.substr(i, j - i);
        if (word == var) {
          out += value;
        } else {
          out.append(word);
        }
        i = j;
        continue;
      }
      if (c == '{') ++string_brace;
      if (c == '}' && string_brace > 0) --string_brace;
      out += c;
      in_string = c != '"';
      if (!in_string) string_brace = 0;
      ++i;
    } else if (c == '"') {
      in_string = true;
      out += c;
      ++i;
    } else if (c == '#') {
      out.append(line.substr(i));
      break;
    } else if (c == '[' || c == ']') {
      bracket += c == '[' ? 1 : -1;
      out += c;
      ++i;
    } else if (is_ident_start(c) && (i == 0 || !is_ident(line[i - 1]))) {
      std::size_t j = i;
      while (j < line.size() && is_ident(line[j])) ++j;
      const std::string_view word = line.substr(i, j - i);
      const bool part_of_name = (i > 0 && (line[i - 1] == '.' || line[i - 1] == '}')) ||
                                (j < line.size() && line[j] == '{');
      if (word == var && bracket == 0 && !part_of_name && i != skip_at) {
        out += value;
      } else {
        out += word;
      }
      i = j;
    } else {
      out += c;
      ++i;
    }
  }
  return out;
}

// The arithmetic of `{EXPR}` in a name: numbers, names (`lookup`), + - * / ^, parentheses.
// Throws std::string, the message, on a mistake.
class NameArithmetic {
 public:
  NameArithmetic(std::string_view text,
                 const std::function<std::optional<double>(const std::string&)>& lookup)
      : text_(text), lookup_(lookup) {}
  double run() {
    const double v = sum();
    skip();
    if (pos_ != text_.size()) throw "unexpected '" + std::string(text_.substr(pos_, 1)) + "'";
    return v;
  }

 private:
  void skip() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\t')) ++pos_;
  }
  bool take(char c) {
    skip();
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  double sum() {
    double v = product();
    while (true) {
      if (take('+')) {
        v += product();
      } else if (take('-')) {
        v -= product();
      } else {
        return v;
      }
    }
  }
  double product() {
    double v = unary();
    while (true) {
      if (take('*')) {
        v *= unary();
      } else if (take('/')) {
        v /= unary();
      } else {
        return v;
      }
    }
  }
  double unary() {
    if (++depth_ > 50) throw std::string("nested too deeply");
    double v = 0.0;
    if (take('-')) {
      v = -unary();
    } else if (take('+')) {
      v = unary();
    } else {
      v = operand();
      if (take('^')) v = std::pow(v, unary());
    }
    --depth_;
    return v;
  }
  double operand() {
    skip();
    if (take('(')) {
      const double v = sum();
      if (!take(')')) throw std::string("expected ')'");
      return v;
    }
    const std::size_t start = pos_;
    if (pos_ < text_.size() && is_ident_start(text_[pos_])) {
      while (pos_ < text_.size() && is_ident(text_[pos_])) ++pos_;
      const std::string name(text_.substr(start, pos_ - start));
      if (const auto v = lookup_(name)) return *v;
      throw "'" + name + "' is not a loop variable or a parameter declared before this line";
    }
    while (pos_ < text_.size() &&
           (std::isdigit(static_cast<unsigned char>(text_[pos_])) != 0 || text_[pos_] == '.'))
      ++pos_;
    if (pos_ == start) throw std::string("expected a number, a name or '('");
    const auto v = to_double(std::string(text_.substr(start, pos_ - start)));
    if (!v) throw "'" + std::string(text_.substr(start, pos_ - start)) + "' is not a number";
    return *v;
  }

  std::string_view text_;
  const std::function<std::optional<double>(const std::string&)>& lookup_;
  std::size_t pos_ = 0;
  int depth_ = 0;
};

}  // namespace

// Every line of a file, an instance's body or a loop's iteration comes through here: submodel
// definitions and loop bodies are recorded until their `end`, instances and loops expanded, the
// other statements parsed.
void Parser::process_line(Stream& s, std::string_view text, int line, int depth) {
  const std::string_view code = code_of(text);
  const auto [word, rest] = leading_word(code);
  const SourceLocation where{s.file, static_cast<std::uint32_t>(line),
                             static_cast<std::uint32_t>(code.data() - text.data() + 1)};
  const bool end = word == "end" && rest.empty();
  if (s.submodel || s.loop) {
    // Recording a block; `for` ... `end` inside it are the block's own lines.
    const std::string what = s.submodel ? "a submodel" : "a for loop";
    if (word == "for") {
      ++s.nesting;
    } else if (end && s.nesting > 0) {
      --s.nesting;
    } else if (end) {
      if (s.submodel) {
        submodels_[s.submodel->name] = std::move(*s.submodel);
        s.submodel.reset();
      } else {
        const Loop loop = std::move(*s.loop);
        s.loop.reset();
        expand_loop(loop, s, depth);
      }
      return;
    } else if (word == "submodel") {
      error(s.submodel ? "a submodel cannot be defined inside another; close '" + s.submodel->name +
                             "' with 'end' first"
                       : std::string("a submodel cannot be defined inside a for loop"),
            where);
      return;
    } else if (word == "include") {
      error("'include' inside " + what + " is not allowed", where);
      return;
    }
    auto& lines = s.submodel ? s.submodel->lines : s.loop->lines;
    lines.push_back({std::string(text), line});
    return;
  }
  if (word == "submodel") {
    open_submodel(s, text, rest, line);
    return;
  }
  if (word == "for") {
    open_loop(s, text, rest, line);
    return;
  }
  if (end) {
    error("'end' without a submodel or a for loop", where);
    return;
  }
  if (!s.in_loop) {
    // `{EXPR}` outside a loop would be a syntax error far from its cause: say what it is.
    bool in_string = false;
    for (std::size_t i = 0; i < code.size(); ++i) {
      in_string = code[i] == '"' ? !in_string : in_string;
      if (code[i] == '{' && !in_string) {
        error("'{...}' in a name is read only inside a for loop",
              {s.file, static_cast<std::uint32_t>(line),
               static_cast<std::uint32_t>(code.data() - text.data() + 1 + i)});
        return;
      }
    }
  }
  if (word == "instance") {
    instantiate(std::string(text), s.file, line, depth);
    return;
  }
  bool first = false;
  parse_line(text, s.file, 0, line, first, s.header_seen);
}

void Parser::close_stream(Stream& s) {
  if (s.submodel) error("submodel '" + s.submodel->name + "' has no 'end'", s.submodel->location);
  if (s.loop) error("for loop '" + s.loop->var + "' has no 'end'", s.loop->location);
  s.submodel.reset();
  s.loop.reset();
}

void Parser::open_submodel(Stream& s, std::string_view text, std::string_view rest, int line) {
  // submodel NAME(P, Q = default, ...)
  const std::string_view code = code_of(text);
  const SourceLocation where{s.file, static_cast<std::uint32_t>(line),
                             static_cast<std::uint32_t>(code.data() - text.data() + 1)};
  const auto [name, after] = leading_word(rest);
  Submodel sub;
  sub.name = name;
  sub.location = where;
  if (name.empty() || !is_ident_start(name[0])) {
    error("expected a submodel name: submodel NAME(PARAM, PARAM = DEFAULT)", where);
    return;
  }
  if (!after.empty()) {
    if (after.front() != '(' || after.back() != ')') {
      error("expected the parameters in parentheses after the submodel name", where);
      return;
    }
    for (const std::string& p : split_top_level(after.substr(1, after.size() - 2))) {
      const auto eq = p.find('=');
      const std::string pname(trim(std::string_view(p).substr(0, eq)));
      if (pname.empty() || !is_ident_start(pname[0]) ||
          !std::all_of(pname.begin(), pname.end(), is_ident)) {
        error("submodel '" + name + "': '" + p + "' is not a parameter (NAME or NAME = DEFAULT)",
              where);
        continue;
      }
      sub.params.emplace_back(pname, eq == std::string::npos
                                         ? ""
                                         : std::string(trim(std::string_view(p).substr(eq + 1))));
    }
  }
  if (submodels_.count(name) != 0) {
    error(
        "duplicate submodel '" + name + "'", where,
        {{Severity::kNote, "'" + name + "' first defined here", submodels_.at(name).location, {}}});
  }
  s.submodel = std::move(sub);
  s.nesting = 0;
}

void Parser::open_loop(Stream& s, std::string_view text, std::string_view rest, int line) {
  // for VAR = FIRST .. LAST
  const std::string_view code = code_of(text);
  const auto column = [&](std::string_view part) {
    return static_cast<std::uint32_t>(part.data() - text.data() + 1);
  };
  Loop loop;
  loop.location = {s.file, static_cast<std::uint32_t>(line), column(code)};
  const auto [var, after_var] = leading_word(rest);
  loop.var = var;
  const std::size_t dots = after_var.find("..");
  if (var.empty() || !is_ident_start(var[0]) || after_var.empty() || after_var.front() != '=' ||
      dots == std::string_view::npos) {
    error("expected 'for NAME = FIRST .. LAST'", loop.location);
    loop.valid = false;
  } else {
    const std::string_view first = trim(after_var.substr(1, dots - 1));
    const std::string_view last = trim(after_var.substr(dots + 2));
    loop.first = std::string(first);
    loop.last = std::string(last);
    loop.first_column = first.empty() ? column(after_var) : column(first);
    loop.last_column = last.empty() ? column(after_var.substr(dots)) : column(last);
    const SourceLocation var_at{s.file, static_cast<std::uint32_t>(line), column(rest)};
    std::vector<Diagnostic> notes;
    std::string problem;
    if (kUnrenamed.count(var) != 0 || kLawVariables.count(var) != 0 ||
        kStatementWords.count(var) != 0 || kElementKinds.count(var) != 0) {
      problem = "'" + var + "' is a word of the language";
    } else if (const auto p = param_index_.find(var); p != param_index_.end()) {
      problem = "'" + var + "' is a parameter";
      notes.push_back(
          {Severity::kNote, "'" + var + "' is declared here", params_[p->second].location, {}});
    } else {
      for (const auto& [outer, at_outer] : s.loop_vars) {
        if (outer != var) continue;
        problem = "'" + var + "' is the variable of an enclosing loop";
        notes.push_back({Severity::kNote, "the enclosing loop", at_outer, {}});
      }
    }
    if (!problem.empty()) {
      error("loop variable '" + var + "': " + problem + "; choose another name", var_at,
            std::move(notes));
      loop.valid = false;
    }
  }
  s.loop = std::move(loop);
  s.nesting = 0;
}

std::optional<double> Parser::declared_constant(const std::string& name) {
  const auto it = param_index_.find(name);
  if (it == param_index_.end()) return std::nullopt;
  // Only with every parameter it depends on declared already: a later one is not known yet.
  std::vector<std::size_t> todo{it->second};
  std::set<std::size_t> seen;
  while (!todo.empty()) {
    const std::size_t k = todo.back();
    todo.pop_back();
    if (!seen.insert(k).second || params_[k].value) continue;
    for (const std::string& n : params_[k].expression.symbols()) {
      const auto j = param_index_.find(n);
      if (j == param_index_.end()) return std::nullopt;
      todo.push_back(j->second);
    }
  }
  return parameter_value(params_[it->second]);
}

std::optional<double> Parser::constant_expression(std::string_view text, const std::string& file,
                                                  int line, std::uint32_t column,
                                                  const std::string& what) {
  const SourceLocation where{file, static_cast<std::uint32_t>(line), column};
  tao::pegtl::memory_input<> in(text.data(), text.data() + text.size(), file, 0,
                                static_cast<std::size_t>(line), column);
  std::unique_ptr<Node> root;
  try {
    g::nesting depth;
    root = tao::pegtl::parse_tree::parse<tao::pegtl::seq<g::expression, tao::pegtl::eof>, Node,
                                         g::selector, tao::pegtl::nothing, g::control>(in, depth);
  } catch (const tao::pegtl::parse_error& pe) {
    const auto& pos = pe.positions().front();
    error(what + ": " + std::string(pe.message()),
          {file, static_cast<std::uint32_t>(pos.line), static_cast<std::uint32_t>(pos.column)});
    return std::nullopt;
  }
  if (!root || root->children.empty()) {
    error(what + ": expected an expression of parameters", where);
    return std::nullopt;
  }
  const std::size_t errors_before = errors_.size();
  const Expr e = expression(*root->children.front());
  if (errors_.size() != errors_before) return std::nullopt;
  try {
    return e.evaluate([&](const std::string& name) {
      if (const auto v = declared_constant(name)) return *v;
      throw EvaluationError("'" + name + "' is not a parameter declared before this line");
    });
  } catch (const EvaluationError& ex) {
    error(what + ": " + ex.what(), where);
    return std::nullopt;
  }
}

std::optional<std::pair<Expr, double>> Parser::early_override(const std::string& name) {
  std::optional<std::pair<Expr, double>> found;
  for (const auto& [key, text] : options_.overrides) {  // the last one wins, as in finish()
    if (key != name) continue;
    const std::string line = "param " + key + " = " + text;
    tao::pegtl::memory_input<> in(line, "--set");
    try {
      g::nesting depth;
      const auto root = tao::pegtl::parse_tree::parse<g::statement, Node, g::selector,
                                                      tao::pegtl::nothing, g::control>(in, depth);
      if (!root || root->children.empty() || !is<g::param_stmt>(*root->children[0])) continue;
      const std::size_t errors_before = errors_.size();
      auto v = value(*root->children[0]->children[1]);
      if (errors_.size() != errors_before) {
        errors_.resize(errors_before);  // finish() reports them
        continue;
      }
      found = std::move(v);
    } catch (const tao::pegtl::parse_error&) {
      continue;  // finish() reports it
    }
  }
  return found;
}

// Instances and loops multiply: a budget on the lines they expand to keeps every input bounded.
void Parser::spend_expansion(std::size_t lines, const SourceLocation& where) {
  // Past the error limit the model is refused anyway: expanding more would only take time.
  if (errors_.size() > kMaxErrors) throw ModelError(std::move(errors_));
  expanded_lines_ += lines;
  if (expanded_lines_ <= kMaxExpandedLines && instances_.size() <= kMaxInstances) return;
  if (!expansion_exhausted_) {
    error("instances and loops expand to more than " + std::to_string(kMaxExpandedLines) +
              " lines or " + std::to_string(kMaxInstances) +
              " instances; a model this large is more likely a mistake in nesting",
          where);
  }
  expansion_exhausted_ = true;
  // Stop here: what is not expanded would only add errors about its missing names.
  throw ModelError(std::move(errors_));
}

std::optional<std::string> Parser::interpolate(std::string_view text, const std::string& file,
                                               int line) {
  std::string out;
  bool in_string = false;
  const auto lookup = [this](const std::string& name) { return declared_constant(name); };
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '"') in_string = !in_string;
    if (c == '#' && !in_string) {
      out.append(text.substr(i));
      break;
    }
    if (c != '{') {  // in names and in strings alike: table("force{n}.csv")
      out += c;
      continue;
    }
    const SourceLocation where{file, static_cast<std::uint32_t>(line),
                               static_cast<std::uint32_t>(i + 1)};
    const std::size_t close = text.find_first_of("{}", i + 1);
    if (close == std::string_view::npos || text[close] != '}') {
      error(std::string("'{' ") + (in_string ? "in a string" : "in a name") + " needs its '}'",
            where);
      return std::nullopt;
    }
    const std::string_view inside = text.substr(i + 1, close - i - 1);
    // Most braces hold a plain whole number once the loop variable is replaced ({12}).
    if (!inside.empty() && inside.size() <= 15 &&
        std::all_of(inside.begin(), inside.end(), [](char d) { return d >= '0' && d <= '9'; })) {
      const std::size_t nonzero = inside.find_first_not_of('0');
      out.append(nonzero == std::string_view::npos ? std::string_view("0")
                                                   : inside.substr(nonzero));
      i = close;
      continue;
    }
    double v = 0.0;
    try {
      v = NameArithmetic(inside, lookup).run();
    } catch (const std::string& message) {
      error("{" + std::string(inside) + "}: " + message, where);
      return std::nullopt;
    }
    if (!(v >= 0.0 && v < 1e15) || v != std::floor(v)) {
      error("{" + std::string(inside) + "} is " + format_number(v) +
                "; a name takes whole numbers from 0",
            where);
      return std::nullopt;
    }
    out += std::to_string(static_cast<long long>(v));
    i = close;
  }
  return out;
}

void Parser::expand_loop(const Loop& loop, const Stream& s, int depth) {
  if (!loop.valid) return;
  if (s.loop_vars.size() >= 16) {
    error("for loops nested more than 16 deep", loop.location);
    return;
  }
  const std::string what = "for " + loop.var;
  const int line = static_cast<int>(loop.location.line);
  const auto first = constant_expression(loop.first, s.file, line, loop.first_column, what);
  const auto last = constant_expression(loop.last, s.file, line, loop.last_column, what);
  if (!first || !last) return;
  for (const auto& [bound, column] :
       {std::pair{*first, loop.first_column}, {*last, loop.last_column}}) {
    if (bound != std::floor(bound) || std::abs(bound) > 1e9) {
      error("for " + loop.var + ": the bound " + format_number(bound) +
                (std::abs(bound) > 1e9 ? " is out of range (at most 10^9 in size)"
                                       : " is not a whole number"),
            {s.file, static_cast<std::uint32_t>(line), column});
      return;
    }
  }
  const auto from = static_cast<long long>(*first);
  const auto to = static_cast<long long>(*last);
  if (to < from) return;  // an empty range: no iteration
  const auto count = static_cast<std::size_t>(to - from + 1);
  const std::size_t per_iteration = std::max<std::size_t>(loop.lines.size(), 1);
  if (count > kMaxExpandedLines / per_iteration) {
    error("for " + loop.var + " = " + std::to_string(from) + " .. " + std::to_string(to) + ": " +
              std::to_string(count) + " iterations of " + std::to_string(loop.lines.size()) +
              " lines are more than the " + std::to_string(kMaxExpandedLines) +
              " lines a model may expand to",
          loop.location);
    throw ModelError(std::move(errors_));
  }
  auto vars = s.loop_vars;
  vars.emplace_back(loop.var, loop.location);
  for (long long v = from; v <= to; ++v) {
    spend_expansion(per_iteration, loop.location);
    const std::string value = v < 0 ? "(" + std::to_string(v) + ")" : std::to_string(v);
    Stream iteration;
    iteration.file = s.file + "[" + loop.var + "=" + std::to_string(v) + "]";
    iteration.in_loop = true;
    iteration.loop_vars = vars;
    // The body with the variable replaced; its own statements' `{EXPR}` read now, those of the
    // loops inside it when they expand.
    std::vector<std::pair<int, std::string>> lines;
    std::vector<bool> parse;
    int nesting = 0;
    for (const SubmodelLine& l : loop.lines) {
      std::string t = substitute_variable(l.text, loop.var, value);
      const auto [w, rest] = leading_word(code_of(t));
      bool ok = true;
      if (nesting == 0 && w != "for") {
        if (auto e = interpolate(t, iteration.file, l.line)) {
          t = std::move(*e);
        } else {
          ok = false;
        }
      }
      if (w == "for") ++nesting;
      if (w == "end" && rest.empty() && nesting > 0) --nesting;
      lines.emplace_back(l.line, std::move(t));
      parse.push_back(ok);
    }
    std::string text;
    for (const auto& [n, t] : lines) text += t + "\n";
    sources_.add(iteration.file, std::move(text),
                 lines.empty() ? 1U : static_cast<std::uint32_t>(lines.front().first));
    for (std::size_t k = 0; k < lines.size(); ++k) {
      if (parse[k]) process_line(iteration, lines[k].second, lines[k].first, depth);
    }
    close_stream(iteration);
  }
}

void Parser::instantiate(const std::string& text, const std::string& file, int line, int depth) {
  const std::string_view code = code_of(text);
  const SourceLocation where{file, static_cast<std::uint32_t>(line),
                             static_cast<std::uint32_t>(code.data() - text.data() + 1)};
  // instance X = NAME(P = value, ...)
  const auto [instance, after_keyword] = leading_word(leading_word(code).second);
  const std::string_view rest = after_keyword;
  if (instance.empty() || rest.empty() || rest.front() != '=') {
    error("expected 'instance NAME = SUBMODEL(PARAM = VALUE, ...)'", where);
    return;
  }
  const auto [sub_name, call] = leading_word(trim(rest.substr(1)));
  const auto it = submodels_.find(sub_name);
  if (it == submodels_.end()) {
    std::vector<std::string> names;
    for (const auto& [n, unused] : submodels_) names.push_back(n);
    std::string msg = "unknown submodel '" + sub_name + "'";
    if (auto m = suggest(sub_name, names)) msg += "; did you mean '" + *m + "'?";
    error(msg + " (submodels are defined before use: submodel NAME(...) ... end)", where);
    return;
  }
  if (depth > 16) {
    error("instance '" + instance + "': submodels nested more than 16 deep (does '" + sub_name +
              "' contain itself?)",
          where);
    return;
  }
  if (auto [prev, fresh] = instances_.emplace(instance, where); !fresh) {
    error("duplicate instance '" + instance + "'", where,
          {{Severity::kNote, "'" + instance + "' first defined here", prev->second, {}}});
    return;
  }
  const Submodel& sub = it->second;
  spend_expansion(sub.lines.size() + sub.params.size(), where);
  std::map<std::string, std::string> args;
  if (!call.empty()) {
    if (call.front() != '(' || call.back() != ')') {
      error("expected the arguments in parentheses: " + sub_name + "(PARAM = VALUE, ...)", where);
      return;
    }
    for (const std::string& a : split_top_level(call.substr(1, call.size() - 2))) {
      const auto eq = a.find('=');
      const std::string name(trim(std::string_view(a).substr(0, eq == std::string::npos ? 0 : eq)));
      if (eq == std::string::npos || name.empty()) {
        error("instance '" + instance + "': arguments are named, PARAM = VALUE; got '" + a + "'",
              where);
        continue;
      }
      std::vector<std::string> known;
      for (const auto& [p, unused] : sub.params) known.push_back(p);
      if (std::find(known.begin(), known.end(), name) == known.end()) {
        std::string msg = "instance '" + instance + "': submodel '" + sub_name +
                          "' has no parameter '" + name + "'";
        if (auto m = suggest(name, known)) msg += "; did you mean '" + *m + "'?";
        error(msg, where,
              {{Severity::kNote, "'" + sub_name + "' is defined here", sub.location, {}}});
        continue;
      }
      args[name] = std::string(trim(std::string_view(a).substr(eq + 1)));
    }
  }
  // The local names: parameters, and every name the body declares.
  LocalNames local;
  for (const auto& [p, unused] : sub.params) local.names.insert(p);
  const auto declare = [&local](const std::string& declared, bool nested) {
    if (const std::size_t brace = declared.find('{'); brace != std::string::npos) {
      local.stems.insert(declared.substr(0, brace));  // m{n}, written in a loop of the body
      local.patterns.push_back(declared);
      return;
    }
    local.names.insert(declared);
    if (nested) local.nested_prefixes.push_back(declared + "_");
  };
  for (const SubmodelLine& l : sub.lines) {
    const auto [w, rest_of_line] = leading_word(code_of(l.text));
    if (w == "param" || w == "input" || w == "instance" || kElementKinds.count(w) != 0) {
      const std::string declared = leading_name(rest_of_line).first;
      if (declared.empty()) continue;  // not a name: the statement's own error will say so
      declare(declared, w == "instance");
    } else if (w == "bond") {
      const auto [maybe_name, after] = leading_name(rest_of_line);
      if (!after.empty() && after.front() == ':' && !maybe_name.empty()) declare(maybe_name, false);
    }
  }
  const std::string prefix = instance + "_";
  // The expansion lives in a file of its own, so that a diagnostic shows the expanded line with
  // its caret; its lines are numbered as the submodel's body in the defining file.
  const std::string virtual_file = file + "[" + instance + "]";
  std::vector<std::pair<int, std::string>> expanded;
  std::vector<std::string> parameters;  // in a file of their own: "file[instance](parameters)"
  for (const auto& [p, fallback] : sub.params) {
    const auto a = args.find(p);
    if (a == args.end() && fallback.empty()) {
      error("instance '" + instance + "': submodel '" + sub_name + "' needs the parameter '" + p +
                "'",
            where, {{Severity::kNote, "'" + sub_name + "' is defined here", sub.location, {}}});
      continue;
    }
    // Arguments are read where the instance stands; defaults where the submodel is defined.
    const std::string value = a != args.end() ? a->second : rename_locals(fallback, local, prefix);
    parameters.push_back("param " + prefix + p + " = " + value);
  }
  for (const SubmodelLine& l : sub.lines) {
    const auto [w, rest_of_line] = leading_word(code_of(l.text));
    if (w == "port") {
      for (const std::string& port : split_top_level(rest_of_line)) {
        const bool from_loop =
            std::any_of(local.patterns.begin(), local.patterns.end(),
                        [&](const std::string& pattern) { return matches_pattern(port, pattern); });
        if (local.names.count(port) == 0 && !from_loop) {
          error("submodel '" + sub_name + "': port '" + port + "' is not one of its elements",
                {sub.location.file, static_cast<std::uint32_t>(l.line), 1});
          continue;
        }
        instance_ports_[instance][port] = prefix + port;
      }
      continue;
    }
    std::string renamed = rename_locals(l.text, local, prefix);
    if (w == "instance") {
      // A nested instance: its name and argument values are local; its argument names belong to
      // the inner submodel and its submodel name is global.
      const std::string_view code_line = code_of(l.text);
      const auto [kw, after_kw] = leading_word(code_line);
      const auto [inner, after_inner] = leading_name(after_kw);
      std::string rebuilt = "instance " + rename_locals(inner, local, prefix) + " ";
      const std::string_view rhs = after_inner;  // "= SUB(args)"
      const std::size_t open = rhs.find('(');
      if (open == std::string_view::npos || rhs.back() != ')') {
        rebuilt += std::string(rhs);
      } else {
        rebuilt += std::string(rhs.substr(0, open + 1));
        bool first_arg = true;
        for (const std::string& arg :
             split_top_level(rhs.substr(open + 1, rhs.size() - open - 2))) {
          const auto eq = arg.find('=');
          rebuilt += first_arg ? "" : ", ";
          first_arg = false;
          if (eq == std::string::npos) {
            rebuilt += rename_locals(arg, local, prefix);
          } else {
            rebuilt += std::string(trim(std::string_view(arg).substr(0, eq))) + " = " +
                       rename_locals(trim(std::string_view(arg).substr(eq + 1)), local, prefix);
          }
        }
        rebuilt += ")";
      }
      (void)kw;
      renamed =
          std::string(static_cast<std::size_t>(code_line.data() - l.text.data()), ' ') + rebuilt;
    }
    if (w == "output") {
      // Outputs of an instance are named INSTANCE.NAME.
      const std::string_view code_line = code_of(renamed);
      const auto [kw, after] = leading_word(code_line);
      const auto [name, rest2] = leading_word(after);
      if (!name.empty()) {
        const std::size_t at_name = static_cast<std::size_t>(after.data() - renamed.data());
        renamed.replace(at_name, name.size(), instance + "." + name);
      }
      (void)kw;
      (void)rest2;
    }
    expanded.emplace_back(l.line, renamed);
  }
  std::string virtual_text;
  int at_line = expanded.empty() ? 1 : expanded.front().first;
  for (const auto& [n, t] : expanded) {
    while (at_line < n) {
      virtual_text += "\n";
      ++at_line;
    }
    virtual_text += t + "\n";
    ++at_line;
  }
  sources_.add(virtual_file, virtual_text,
               expanded.empty() ? 1U : static_cast<std::uint32_t>(expanded.front().first));
  bool first = false;
  bool header = true;
  const std::string parameter_file = virtual_file + "(parameters)";
  std::string parameter_text;
  for (const std::string& line_text : parameters) parameter_text += line_text + "\n";
  sources_.add(parameter_file, parameter_text);
  for (std::size_t i = 0; i < parameters.size(); ++i) {
    parse_line(parameters[i], parameter_file, 0, static_cast<int>(i + 1), first, header);
  }
  Stream body;
  body.file = virtual_file;
  for (const auto& [n, t] : expanded) process_line(body, t, n, depth + 1);
  close_stream(body);
}

void Parser::statement(const Node& st, const std::string& file, bool& header_seen) {
  const auto& c = st.children;
  if (is<g::header>(st)) {
    const int v = to_int(c[0]->string()).value_or(-1);
    if (header_seen) {
      error("a second format line", at(st));
    } else if (v != kFormatVersion) {
      error("unsupported format version " + c[0]->string() + "; this bgsim reads version " +
                std::to_string(kFormatVersion),
            at(*c[0]));
    }
    header_seen = true;
    version_ = v;
    return;
  }
  if (is<g::include_stmt, g::import_stmt>(st)) {
    const std::string quoted = c[0]->string();
    const std::string rel = quoted.substr(1, quoted.size() - 2);
    const std::filesystem::path path = std::filesystem::path(file).parent_path() / rel;
    const std::string key = path.lexically_normal().string();
    for (const std::string& open : include_stack_) {
      if (std::filesystem::path(open).lexically_normal().string() == key) {
        std::string chain;
        for (const std::string& f : include_stack_) chain += f + " -> ";
        error("include cycle: " + chain + key, at(*c[0]));
        return;
      }
    }
    if (const auto read = files_read_.find(key); read != files_read_.end()) {
      if (is<g::import_stmt>(st)) return;  // read already: import reads a file once
      // Everything a file defines has a name: reading it again would define each twice.
      std::vector<Diagnostic> notes;
      if (read->second.known())
        notes.push_back({Severity::kNote, "'" + key + "' is read here", read->second, {}});
      error("'" + key +
                "' is read already; 'include' reads a file each time, 'import' once: import a "
                "file that several others share",
            at(*c[0]), std::move(notes));
      return;
    }
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      error("cannot include '" + key + "': not a regular file", at(*c[0]));
      return;
    }
    if (std::filesystem::file_size(path, ec) > kMaxFileBytes ||
        include_stack_.size() >= kMaxIncludeDepth) {
      error("cannot include '" + key + "': larger than 64 MiB or nested more than 64 deep",
            at(*c[0]));
      return;
    }
    std::ifstream in(path, std::ios::binary);
    if (!in) {
      error("cannot open included file '" + key + "'", at(*c[0]));
      return;
    }
    std::stringstream buffer;
    buffer << in.rdbuf();
    include_at_ = at(st);
    parse_file(buffer.str(), key);
    return;
  }
  if (is<g::param_stmt>(st)) {
    auto [expr, scale] = value(*c[1]);
    if (c[0]->string() == "pi") {
      error("'pi' is a built-in constant and cannot be redefined", at(*c[0]));
      return;
    }
    // A --set override takes effect at once, so that a loop's bounds follow it (finish()
    // applies it again, reporting its mistakes).
    if (const auto o = early_override(c[0]->string())) std::tie(expr, scale) = *o;
    param_index_.emplace(c[0]->string(), params_.size());  // the first declaration wins
    params_.push_back({c[0]->string(), expr, scale, at(*c[0]), std::nullopt, false,
                       value_unit(*c[1]), std::nullopt});
    return;
  }
  if (is<g::element_stmt>(st)) {
    ElementDecl d;
    d.kind = *kind_from_name(c[0]->string());
    d.name = c[1]->string();
    d.location = at(*c[1]);
    if (c.size() > 2) {
      if (is<g::assign>(*c[2])) {
        auto [expr, scale] = value(*c[3]);
        d.value = scale == 1.0 ? expr : expr * scale;
        d.unit = value_unit(*c[3]);
      } else {  // colon, law
        const Node& law = *c[3];
        d.law_var = law.children[0]->string()[0];
        d.law = expression(*law.children[1]);
      }
    }
    elements_.push_back(std::move(d));
    return;
  }
  if (is<g::bond_stmt>(st)) {
    std::size_t i = 0;
    std::string bond_name;
    SourceLocation name_loc;
    if (is<g::bond_name>(*c[0])) {
      bond_name = c[0]->children[0]->string();
      name_loc = at(*c[0]);
      i = 1;
    }
    const bool fixed = is<g::fixed>(*c.back());
    const std::size_t last = fixed ? c.size() - 1 : c.size();
    auto endpoint = [this](const Node& n) {
      Endpoint_ ep{n.children[0]->string(), n.children.size() > 1 ? n.children[1]->string() : "",
                   at(n)};
      return ep;
    };
    const std::size_t first_bond = bonds_.size();  // the chain goes straight onto bonds_
    bool any_stroke = false;
    for (std::size_t k = i; k + 2 < last + 1 && k + 1 < last; k += 2) {
      BondDecl bd;
      bd.tail = endpoint(*c[k]);
      bd.head = endpoint(*c[k + 2]);
      bd.location = bd.tail.location;
      const Node& link = *c[k + 1];
      if (!is<g::link_plain>(link)) {
        bd.hint.strength = fixed ? HintStrength::kFixed : HintStrength::kPreferred;
        // ->| puts the causal stroke at the head: the head receives the effort, the tail sets it.
        bd.hint.sets_effort = is<g::link_stroke_head>(link);
      }
      any_stroke = any_stroke || !is<g::link_plain>(link);
      bonds_.push_back(std::move(bd));
    }
    if (fixed && !any_stroke) {
      error("'fixed' needs a causal stroke on the bond: write 'a ->| b' or 'a |-> b'",
            at(*c.back()));
    }
    if (!bond_name.empty()) {
      const std::size_t in_chain = bonds_.size() - first_bond;
      if (in_chain != 1) {
        error("a bond name names one bond; this chain has " + std::to_string(in_chain), name_loc);
      } else {
        bonds_.back().name = std::move(bond_name);
      }
    }
    return;
  }
  if (is<g::hint_stmt>(st)) {
    HintDecl h{c[0]->string(), c[1]->string(), HintStrength::kPreferred, at(*c[0])};
    if (c.size() > 2) {
      const std::string s = c[2]->string();
      h.strength = s == "fixed"         ? HintStrength::kFixed
                   : s == "indifferent" ? HintStrength::kIndifferent
                                        : HintStrength::kPreferred;
    }
    hints_.push_back(h);
    return;
  }
  if (is<g::output_stmt>(st)) {
    outputs_.push_back({c[0]->string(), expression(*c[1]), at(*c[0])});
    return;
  }
  if (is<g::init_stmt>(st)) {
    auto [expr, scale] = value(*c[1]);
    inits_.push_back({c[0]->string(), expr * scale, at(*c[0]), value_unit(*c[1])});
    return;
  }
  if (is<g::input_stmt>(st)) {
    Signal sig;
    sig.name = c[0]->string();
    sig.location = at(*c[0]);
    // A unit after the value: the scale converts a table's column or an expression to SI.
    const Node* unit = c.size() > 2 ? c[2].get() : nullptr;
    double scale = 1.0;
    if (unit != nullptr) {
      const auto [factor, dimension] = unit_value(*unit, true);
      scale = factor;
      sig.unit = dimension;
    }
    if (unit != nullptr && is<g::road_call>(*c[1])) {
      error("input '" + sig.name +
                "': an iso8608 road is a height in m and takes no unit; scale it in an "
                "expression of another input",
            at(*unit));
      return;
    }
    if (is<g::road_call>(*c[1])) {
      road_signal(*c[1], sig);
    } else if (is<g::table_call>(*c[1])) {
      table_signal(*c[1], file, sig, scale);
    } else if (const Node* call = lone_call(*c[1]);
               call != nullptr &&
               (call->children[0]->string() == "delay" || call->children[0]->string() == "rate")) {
      const bool delay = call->children[0]->string() == "delay";
      const std::size_t args = call->children.size() - 1;
      const Expr first = args >= 1 ? expression(*call->children[1]) : Expr(0.0);
      if (args != (delay ? 2U : 1U) || !first.is_symbol()) {
        error(delay ? "delay() takes a signal name and a delay: delay(front, wheelbase / speed)"
                    : "rate() takes one signal name: rate(front)",
              at(*call));
        return;
      }
      if (unit != nullptr) {
        error("input '" + sig.name + "': a " + (delay ? "delayed signal" : "rate") +
                  " has the unit of its signal" + (delay ? "" : " per second") +
                  "; write the unit where '" + first.name() + "' is defined",
              at(*unit));
        return;
      }
      sig.kind = delay ? Signal::Kind::kDelay : Signal::Kind::kRate;
      sig.source = first.name();
      if (delay) {
        sig.expression = expression(*call->children[2]);
        for (const std::string& name : sig.expression.symbols()) {
          if (std::none_of(params_.begin(), params_.end(),
                           [&](const ParamDecl& p) { return p.name == name; })) {
            error("delay of '" + sig.name +
                      "': the delay must be an expression of parameters, and '" + name +
                      "' is not a parameter (declared before this line)",
                  at(*call->children[2]));
          }
        }
      }
    } else {
      sig.expression = expression(*c[1]);
      if (unit != nullptr) {
        if (scale != 1.0) written_inputs_.emplace(sig.name, sig.expression);
        if (scale != 1.0) sig.expression = sig.expression * scale;
      }
    }
    signals_.push_back(std::move(sig));
    return;
  }
  if (is<g::simulate_stmt>(st)) {
    for (const auto& s : c) {
      SettingDecl sd;
      sd.name = s->children[0]->string();
      sd.location = at(*s->children[0]);
      const Node& v = *s->children[1];
      sd.text = v.string();
      auto [expr, scale] = value(v);
      sd.expression = expr;
      sd.scale = scale;
      sd.unit = value_unit(v);
      settings_.push_back(std::move(sd));
    }
    return;
  }
}

// The call a lone expression consists of (`delay(a, 1)`), or nullptr.
const Node* Parser::lone_call(const Node& sum) {
  if (!is<g::sum>(sum) || sum.children.size() != 1) return nullptr;
  const Node& product = *sum.children[0];
  if (product.children.size() != 1) return nullptr;
  const Node& power = *product.children[0];
  if (!is<g::power>(power) || power.children.size() != 1 || !is<g::call>(*power.children[0]))
    return nullptr;
  return power.children[0].get();
}

// A seed and a number of harmonics are counts: whole numbers, not negative.
bool Parser::road_setting_fits(const std::string& key, double x, const SourceLocation& where) {
  if (key != "seed" && key != "harmonics") return true;
  if (x >= 0.0 && x == std::floor(x)) return true;
  error("iso8608 " + key + " is a whole number, 0 or more; got " + format_number(x), where);
  return false;
}

void Parser::apply_road_setting(Signal& sig, const std::string& key, double x) {
  if (key == "speed") sig.speed = x;
  if (key == "seed")
    sig.road.seed = static_cast<std::uint64_t>(std::llround(std::clamp(x, 0.0, 9e18)));
  if (key == "length") sig.road.length_m = x;
  if (key == "harmonics")
    sig.road.harmonics = static_cast<int>(std::llround(std::clamp(x, 0.0, 2e6)));
  if (key == "waviness") sig.road.waviness = x;
  if (key == "n_min") sig.road.n_min = x;
  if (key == "n_max") sig.road.n_max = x;
}

void Parser::road_signal(const Node& call, Signal& sig) {
  static const std::vector<std::string> keys = {
      "class", "speed", "seed", "length", "harmonics", "waviness", "n_min", "n_max", "convention"};
  sig.kind = Signal::Kind::kRoad;
  bool has_speed = false;
  for (const auto& child : call.children) {
    const Node& setting = *child;
    if (!is<g::setting>(setting)) continue;
    const std::string key = setting.children[0]->string();
    const Node& v = *setting.children[1];
    std::string text = v.string();
    text.erase(
        std::remove_if(text.begin(), text.end(), [](char ch) { return ch == ' ' || ch == '\t'; }),
        text.end());
    auto number = [&]() -> std::optional<double> {
      auto [expr, scale] = value(v);
      try {
        return expr.evaluate([this](const std::string& n) { return known_parameter(n); }) * scale;
      } catch (const EvaluationError& e) {
        error("iso8608 " + key + ": " + e.what(), at(setting));
        return std::nullopt;
      }
    };
    if (key == "class") {
      if (text.size() != 1 || text[0] < 'A' || text[0] > 'H') {
        error("iso8608 class must be a letter from A to H, got '" + text + "'", at(setting));
        continue;
      }
      sig.road.road_class = text[0];
    } else if (key == "convention") {
      if (text != "paper" && text != "mean") {
        error(
            "iso8608 convention is 'paper' (class upper bound, the paper's reading) or 'mean' (ISO "
            "class mean), got '" +
                text + "'",
            at(setting));
        continue;
      }
      sig.road.convention =
          text == "paper" ? RoadSpec::Convention::kPaper : RoadSpec::Convention::kMean;
    } else if (std::find(keys.begin(), keys.end(), key) != keys.end()) {
      const auto x = number();
      if (!x || !road_setting_fits(key, *x, at(setting))) continue;
      has_speed = has_speed || key == "speed";
      apply_road_setting(sig, key, *x);
      auto [expr, scale] = value(v);
      pending_road_.push_back({sig.name, key, expr * scale, at(setting), value_unit(v)});
    } else {
      std::string msg = "iso8608: unknown setting '" + key + "'";
      if (auto m = suggest(key, keys)) msg += "; did you mean '" + *m + "'?";
      error(msg +
                "; settings are: class, speed, seed, length, harmonics, waviness, n_min, n_max, "
                "convention",
            at(setting));
    }
  }
  if (!has_speed)
    error("iso8608 needs the vehicle speed: iso8608(class = A, speed = 100 [km/h])", at(call));
  if (has_speed && !(sig.speed > 0.0)) error("iso8608: the speed must be positive", at(call));
  try {
    const RoadProfile check(sig.road);  // validates the spec now, with the location
    (void)check;
  } catch (const Error& e) {
    error(std::string("iso8608: ") + e.what(), at(call));
  }
}

std::shared_ptr<const CsvData> Parser::read_table_file(const std::string& path,
                                                       const SourceLocation& named_at,
                                                       const Signal& sig) {
  if (const auto it = csv_files_.find(path); it != csv_files_.end()) return it->second;
  std::shared_ptr<const CsvData>& cached = csv_files_[path];  // nullptr until read
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(status)) {
    error("cannot read the table '" + path + "': no such file", named_at);
    return nullptr;
  }
  if (!std::filesystem::is_regular_file(status)) {
    error("cannot read the table '" + path + "': not a regular file", named_at);
    return nullptr;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    error("cannot read the table '" + path + "': it cannot be opened", named_at);
    return nullptr;
  }
  // Read in pieces, to the limit: some files (in /proc) claim a size of zero and never end.
  std::string text;
  std::array<char, 1 << 16> buffer{};
  while (in.read(buffer.data(), buffer.size()) || in.gcount() > 0) {
    text.append(buffer.data(), static_cast<std::size_t>(in.gcount()));
    if (text.size() > kMaxFileBytes) {
      error("cannot read the table '" + path + "': larger than 64 MiB", named_at);
      return nullptr;
    }
  }
  if (in.bad()) {
    error("cannot read the table '" + path + "': a read error", named_at);
    return nullptr;
  }
  sources_.add(path, text);
  std::vector<Diagnostic> found;
  std::optional<CsvData> data = read_csv(text, path, found);
  for (Diagnostic& d : found) {
    d.notes.push_back({Severity::kNote, "in the table of input '" + sig.name + "'", named_at, {}});
    error(std::move(d.message), std::move(d.location), std::move(d.notes));
  }
  if (data) cached = std::make_shared<const CsvData>(std::move(*data));
  return cached;
}

void Parser::table_signal(const Node& call, const std::string& file, Signal& sig, double to_si) {
  static const std::vector<std::string> keys = {"column", "interpolation", "extrapolate"};
  sig.kind = Signal::Kind::kTable;
  const Node& file_node = *call.children[0];
  const std::string quoted = file_node.string();
  sig.table_file = quoted.substr(1, quoted.size() - 2);
  const std::string& name = sig.table_file;
  const SourceLocation file_at = at(file_node);
  auto interpolation = TimeTable::Interpolation::kLinear;
  auto extrapolation = TimeTable::Extrapolation::kError;
  std::optional<std::string> column_name;
  std::optional<std::size_t> column_number;
  SourceLocation column_at;
  bool ok = true;
  std::set<std::string> seen;
  for (std::size_t k = 1; k < call.children.size(); ++k) {
    const Node& setting = *call.children[k];
    if (!is<g::table_setting>(setting)) continue;
    const std::string key = setting.children[0]->string();
    const Node& v = *setting.children[1];
    const SourceLocation where = at(setting);
    const bool quoted_value = is<g::setting_text>(v);
    std::string word = v.string();
    word.erase(
        std::remove_if(word.begin(), word.end(), [](char ch) { return ch == ' ' || ch == '\t'; }),
        word.end());
    if (std::find(keys.begin(), keys.end(), key) == keys.end()) {
      std::string msg = "table: unknown setting '" + key + "'";
      if (auto m = suggest(key, keys)) msg += "; did you mean '" + *m + "'?";
      error(msg + "; settings are: column, interpolation, extrapolate", where);
      ok = false;
      continue;
    }
    if (!seen.insert(key).second) {
      error("table: the setting '" + key + "' is given twice", where);
      ok = false;
      continue;
    }
    if (key == "column") {
      column_at = where;
      if (quoted_value) {
        column_name = word.substr(1, word.size() - 2);
        continue;
      }
      auto [expr, scale] = value(v);
      double x = 0.0;
      try {
        x = expr.evaluate([this](const std::string& n) { return known_parameter(n); }) * scale;
      } catch (const EvaluationError&) {
        x = -1.0;  // a name that is not a parameter: said below
      }
      if (!(x >= 1.0 && x <= 1e9 && x == std::floor(x))) {
        error("table column is a quoted header name or a column number (1 is the time), got '" +
                  word + "'",
              where);
        ok = false;
        continue;
      }
      column_number = static_cast<std::size_t>(x);
    } else if (key == "interpolation") {
      if (quoted_value || (word != "linear" && word != "hold")) {
        error("table interpolation is 'linear' (the default) or 'hold', got '" + word + "'", where);
        ok = false;
        continue;
      }
      interpolation =
          word == "hold" ? TimeTable::Interpolation::kHold : TimeTable::Interpolation::kLinear;
    } else {  // extrapolate
      if (quoted_value || (word != "error" && word != "hold" && word != "linear")) {
        error("table extrapolate is 'error' (the default), 'hold' or 'linear', got '" + word + "'",
              where);
        ok = false;
        continue;
      }
      extrapolation = word == "hold"     ? TimeTable::Extrapolation::kHold
                      : word == "linear" ? TimeTable::Extrapolation::kLinear
                                         : TimeTable::Extrapolation::kError;
    }
  }
  if (interpolation == TimeTable::Interpolation::kHold &&
      extrapolation == TimeTable::Extrapolation::kLinear) {
    error("table: extrapolate = linear needs interpolation = linear", at(call));
    ok = false;
  }
  // The file, relative to the model file that names it.
  const std::filesystem::path path = std::filesystem::path(file).parent_path() / name;
  const std::shared_ptr<const CsvData> data =
      read_table_file(path.lexically_normal().string(), file_at, sig);
  if (!data || !ok) return;
  const std::size_t columns = data->columns.size();
  if (columns < 2) {
    error("table '" + name + "' has one column; the first column is the time, the next the values",
          file_at);
    return;
  }
  if (data->rows < 2) {
    error("table '" + name + "' has " + std::to_string(data->rows) + " row" +
              (data->rows == 1 ? "" : "s") + " of data; a table needs at least 2",
          file_at);
    return;
  }
  std::string names;  // "time, force, torque" or "" without a header
  for (const std::string& h : data->header) names += (names.empty() ? "" : ", ") + h;
  std::size_t column = 1;  // 0-based: the first value column
  if (column_name) {
    if (data->header.empty()) {
      error("table '" + name +
                "' has no header row, so its columns have no names; choose one by number: "
                "column = 2",
            column_at);
      return;
    }
    const auto it = std::find(data->header.begin() + 1, data->header.end(), *column_name);
    if (it == data->header.end()) {
      std::string msg = *column_name == data->header[0]
                            ? "table '" + name + "': '" + *column_name +
                                  "' is the time column; the values are in the columns after it"
                            : "table '" + name + "' has no column '" + *column_name + "'";
      const std::vector<std::string> values(data->header.begin() + 1, data->header.end());
      if (*column_name != data->header[0]) {
        if (auto m = suggest(*column_name, values)) msg += "; did you mean '" + *m + "'?";
      }
      error(msg + " (columns: " + names + ")", column_at);
      return;
    }
    column = static_cast<std::size_t>(it - data->header.begin());
  } else if (column_number) {
    if (*column_number == 1 || *column_number > columns) {
      error("table '" + name + "': column " + std::to_string(*column_number) +
                (*column_number == 1 ? " is the time" : " does not exist") +
                "; the values are in columns 2 to " + std::to_string(columns),
            column_at);
      return;
    }
    column = *column_number - 1;
  } else if (columns > 2) {
    const std::string example =
        data->header.empty() ? "column = 2" : "column = \"" + data->header[1] + "\" or column = 2";
    error("table '" + name + "' has " + std::to_string(columns - 1) + " value columns" +
              (names.empty() ? "" : " (" + names.substr(names.find(", ") + 2) + ")") +
              "; choose one: " + example,
          at(call));
    return;
  }
  try {
    std::vector<double> values = data->columns[column];
    if (to_si != 1.0) {
      for (double& v : values) v *= to_si;  // to SI, as the unit after the table says
    }
    sig.table = std::make_shared<const TimeTable>(data->columns[0], std::move(values),
                                                  interpolation, extrapolation);
  } catch (const Error& e) {
    error(e.what(), at(call));  // read_csv checked the rows: not expected
  }
}

std::pair<Expr, double> Parser::value(const Node& n) {
  // value: expression [unit]
  const Node& e = *n.children[0];
  Expr expr = expression(e);
  double scale = 1.0;
  if (n.children.size() > 1) scale = unit_scale(*n.children[1]);
  return {expr, scale};
}

double Parser::unit_scale(const Node& unit) {
  return unit_value(unit, true).first;
}

std::optional<Dimension> Parser::value_unit(const Node& value) {
  if (value.children.size() < 2) return std::nullopt;
  return unit_value(*value.children[1], false).second;
}

std::pair<double, Dimension> Parser::unit_value(const Node& unit, bool report) {
  double scale = 1.0;
  Dimension dimension;
  bool divide = false;
  for (std::size_t k = 0; k < unit.children.size(); ++k) {
    const Node& f = *unit.children[k];
    if (is<g::unit_operator>(f)) {
      divide = f.string() == "/";
      continue;
    }
    if (!is<g::unit_name>(f)) continue;
    int power = 1;
    if (k + 1 < unit.children.size() && is<g::unit_power>(*unit.children[k + 1])) {
      const auto p = to_int(unit.children[k + 1]->string().substr(1));
      if (!p || *p > 64 || *p < -64) {
        if (report) error("unit power out of range (at most 64)", at(*unit.children[k + 1]));
        continue;
      }
      power = *p;
    }
    const std::string name = f.string();
    const auto u = units::find(name);
    if (!u) {
      if (!report) continue;
      std::vector<std::string> names = units::names();
      std::string msg = "unknown unit '" + name + "'";
      if (auto m = suggest(name, names)) msg += "; did you mean '" + *m + "'?";
      error(msg, at(f));
      continue;
    }
    const double factor = std::pow(u->scale, power);
    const Dimension d = *u->dimension.pow(power);  // |power| <= 64 of a base unit: fits
    scale = divide ? scale / factor : scale * factor;
    dimension = divide ? dimension / d : dimension * d;
  }
  return {scale, dimension};
}

Expr Parser::expression(const Node& n) {
  // sum: product (sum_operator product)*
  if (!is<g::sum>(n)) return operand(n);
  Expr out = product(*n.children[0]);
  for (std::size_t k = 1; k + 1 < n.children.size(); k += 2) {
    const Expr rhs = product(*n.children[k + 1]);
    out = n.children[k]->string() == "+" ? out + rhs : out - rhs;
  }
  return out;
}

Expr Parser::product(const Node& n) {
  // product: unary (product_operator unary)*, where a unary is negate* power
  std::size_t i = 0;
  Expr out = unary(n.children, i);
  while (i < n.children.size()) {
    const bool divide = n.children[i]->string() == "/";
    ++i;
    const Expr rhs = unary(n.children, i);
    out = divide ? out / rhs : out * rhs;
  }
  return out;
}

Expr Parser::unary(const std::vector<std::unique_ptr<Node>>& children, std::size_t& i) {
  bool negative = false;
  while (i < children.size() && is<g::negate>(*children[i])) {
    negative = !negative;
    ++i;
  }
  const Node& p = *children[i++];
  Expr base;
  if (is<g::unary, g::expect_operand>(p)) {  // a signed operand kept as a node: negate ... operand
    std::size_t j = 0;
    base = unary(p.children, j);
  } else {  // power: operand [exponent, itself a unary]
    base = operand(*p.children[0]);
    if (p.children.size() > 1) {
      std::size_t j = 1;
      base = pow(base, unary(p.children, j));
    }
  }
  return negative ? -base : base;
}

Expr Parser::operand(const Node& n) {
  if (is<g::number>(n)) {
    const auto v = to_double(n.string());
    if (!v) {
      error("number out of range: " + n.string(), at(n));
      return 0.0;
    }
    return *v;
  }
  if (is<g::symbol>(n)) {
    if (n.string() == "pi") return M_PI;  // the one built-in constant
    return Expr::symbol(n.string());
  }
  if (is<g::sum>(n)) return expression(n);
  if (is<g::product, g::expect_product>(n)) return product(n);
  if (is<g::power>(n)) {
    Expr base = operand(*n.children[0]);
    if (n.children.size() > 1) {
      std::size_t j = 1;
      base = pow(base, unary(n.children, j));
    }
    return base;
  }
  if (is<g::call>(n)) {
    const std::string fname = n.children[0]->string();
    std::vector<Expr> args;
    for (std::size_t k = 1; k < n.children.size(); ++k) args.push_back(expression(*n.children[k]));
    // Bond-graph accessors, resolved once the graph exists: effort(x), flow(x), state(x), der(x).
    if (fname == "effort" || fname == "flow" || fname == "state" || fname == "der") {
      if (args.size() != 1 || !args[0].is_symbol() || args[0].name().starts_with('@')) {
        error(fname + "() takes one name: a bond, an element or a state", at(n));
        return 0.0;
      }
      return Expr::symbol("@" + fname + ":" + args[0].name() + ":" + std::to_string(at(n).line) +
                          ":" + std::to_string(at(n).column));
    }
    const auto f = function_from_name(fname);
    if (!f) {
      std::vector<std::string> names = {"effort", "flow", "state", "der"};
      for (int k = 0; k <= static_cast<int>(Function::kStep); ++k) {
        names.emplace_back(function_name(static_cast<Function>(k)));
      }
      std::string msg = "unknown function '" + fname + "'";
      if (auto m = suggest(fname, names)) msg += "; did you mean '" + *m + "'?";
      error(msg, at(*n.children[0]));
      return 0.0;
    }
    if (static_cast<int>(args.size()) != function_arity(*f)) {
      error(fname + " takes " + std::to_string(function_arity(*f)) + " argument(s), got " +
                std::to_string(args.size()),
            at(n));
      return 0.0;
    }
    return Expr::call(*f, std::move(args));
  }
  error("internal: unexpected expression node " + std::string(n.type), at(n));
  return 0.0;
}

double Parser::parameter_value(ParamDecl& root) {
  if (root.value) return *root.value;
  // Depth first over the parameters `root` is defined through, on an explicit stack: each is
  // evaluated once every parameter it names has a value, so evaluation never recurses into
  // another parameter and a chain of any length takes no call stack.
  struct Pending {
    ParamDecl* param;
    std::vector<ParamDecl*> reads;  // the parameters its expression names
    std::size_t next = 0;
  };
  std::vector<Pending> stack;
  const auto push = [&](ParamDecl& p) {
    p.evaluating = true;
    Pending pending{&p, {}};
    for (const std::string& name : p.expression.symbols()) {
      if (const auto it = param_index_.find(name); it != param_index_.end())
        pending.reads.push_back(&params_[it->second]);
    }
    stack.push_back(std::move(pending));
  };
  push(root);
  try {
    while (!stack.empty()) {
      Pending& top = stack.back();
      if (top.next < top.reads.size()) {
        ParamDecl& read = *top.reads[top.next++];
        if (read.value) continue;
        if (read.evaluating) {
          error("parameter '" + read.name + "' depends on itself", read.location);
          read.value = 0.0;
          continue;
        }
        push(read);
        continue;
      }
      ParamDecl& p = *top.param;
      p.value = p.expression.evaluate([&](const std::string& name) {
        if (const auto it = param_index_.find(name); it != param_index_.end())
          return params_[it->second].value.value_or(0.0);  // valued above
        std::vector<std::string> names;
        for (const ParamDecl& q : params_) names.push_back(q.name);
        std::string msg = "parameter '" + p.name + "': unknown name '" + name + "'";
        if (auto m = suggest(name, names)) msg += "; did you mean '" + *m + "'?";
        error(msg, p.location);
        return 0.0;
      }) * p.scale;
      p.evaluating = false;
      stack.pop_back();
    }
  } catch (...) {
    for (const Pending& pending : stack) pending.param->evaluating = false;
    throw;
  }
  return *root.value;
}

namespace {

// The accessor a placeholder symbol '@FN:TARGET:LINE:COL' stands for: {FN, TARGET}.
struct Accessor {
  std::string fn, target;
};
std::optional<Accessor> accessor_of(const std::string& name) {
  if (name.empty() || name[0] != '@') return std::nullopt;
  const auto c1 = name.find(':');
  const auto c2 = name.find(':', c1 + 1);
  return Accessor{name.substr(1, c1 - 1), name.substr(c1 + 1, c2 - c1 - 1)};
}

}  // namespace

Expr Parser::resolve_placeholders(const Expr& e, const BondGraph& graph,
                                  const SourceLocation& where) {
  return e.substitute([&](const std::string& name) -> std::optional<Expr> {
    const auto accessor = accessor_of(name);
    if (!accessor) return std::nullopt;
    const auto& [fn, target] = *accessor;
    if (fn == "effort" || fn == "flow") {
      std::optional<BondId> b = graph.find_bond(target);
      if (!b) {
        if (auto el = graph.find_element(target); el && graph.bonds_of(*el).size() == 1)
          b = graph.bonds_of(*el)[0];
      }
      if (!b) {
        error(fn + "(" + target + "): no bond, and no element with a single bond, is called '" +
                  target + "'",
              where);
        return Expr(0.0);
      }
      return Expr::symbol((fn == "effort" ? "e_" : "f_") + graph.bond(*b).name);
    }
    // state(x) and der(x): x is a state name or a storage element's name.
    std::string state = target;
    if (auto el = graph.find_element(target); el && is_storage(graph.element(*el).kind)) {
      state = (graph.element(*el).kind == ElementKind::kI ? "p_" : "q_") + target;
    }
    return Expr::symbol(fn == "der" ? "der_" + state : state);
  });
}

Expr Parser::element_accessors(const Expr& e, const std::string& who, const SourceLocation& where) {
  return e.substitute([&](const std::string& name) -> std::optional<Expr> {
    const auto accessor = accessor_of(name);
    if (!accessor) return std::nullopt;
    const auto& [fn, target] = *accessor;
    if (fn == "state") return state_of(target);
    if (fn == "effort") return effort_of(target);
    if (fn == "flow") return flow_of(target);
    error(who + ": der(" + target +
              ") is a state's rate, which only outputs may read; an element reads "
              "state(), effort() and flow()",
          where);
    return Expr(0.0);
  });
}

// An element whose declaration had an error still exists for the bonds that name it, so that
// one mistake gives one message; the model is rejected anyway.
void Parser::placeholder(BondGraphBuilder& b, const ElementDecl& d) {
  if (is_storage(d.kind) || d.kind == ElementKind::kR) {
    b.add_storage_or_r(d.name, d.kind, ConstitutiveLaw::linear(1.0), d.location);
  } else {
    b.add_element(d.name, d.kind, 1.0, d.location);
  }
}

Model Parser::finish() {
  // Overrides: parameters and settings.
  for (const auto& [key, text] : options_.overrides) {
    const std::string line = "param " + key + " = " + text;
    tao::pegtl::memory_input<> in(line, "--set");
    std::unique_ptr<Node> root;
    try {
      g::nesting depth;
      root = tao::pegtl::parse_tree::parse<g::statement, Node, g::selector, tao::pegtl::nothing,
                                           g::control>(in, depth);
    } catch (const tao::pegtl::parse_error& pe) {
      error("--set " + key + "=" + text + ": " + std::string(pe.message()), {});
      continue;
    }
    if (!root || root->children.empty() || !is<g::param_stmt>(*root->children[0])) {
      error("--set " + key + "=" + text + ": expected name=value", {});
      continue;
    }
    const Node& st = *root->children[0];
    bool found = false;
    for (ParamDecl& p : params_) {
      if (p.name != key) continue;
      auto [expr, scale] = value(*st.children[1]);
      p.expression = expr;
      p.scale = scale;
      found = true;
      const auto unit = value_unit(*st.children[1]);
      if (!unit) continue;  // a plain number: in SI, of the declared unit
      if (p.unit && !(*p.unit == *unit)) {
        error("--set " + key + "=" + text + ": '" + key + "' is in " + p.unit->to_string() +
                  ", not " + unit->to_string(),
              {}, {{Severity::kNote, "'" + key + "' declared here", p.location, {}}});
        continue;  // one error: the model is checked in the declared unit
      }
      p.unit = unit;
    }
    if (!found && kSettings.count(key) != 0) {
      SettingDecl sd;
      sd.name = key;
      sd.text = st.children[1]->string();
      auto [expr, scale] = value(*st.children[1]);
      sd.expression = expr;
      sd.scale = scale;
      sd.unit = value_unit(*st.children[1]);
      settings_.push_back(std::move(sd));
      found = true;
    }
    if (!found) {
      std::vector<std::string> names(kSettings.begin(), kSettings.end());
      for (const ParamDecl& p : params_) names.push_back(p.name);
      std::string msg = "--set: no parameter or setting is called '" + key + "'";
      if (auto m = suggest(key, names)) msg += "; did you mean '" + *m + "'?";
      error(msg, {});
    }
  }

  // Values computed while reading (road settings, delays) predate the overrides: recompute all.
  if (!options_.overrides.empty()) {
    for (ParamDecl& p : params_) p.value.reset();
  }
  BondGraphBuilder b;
  b.reserve(elements_.size(), bonds_.size());
  for (ParamDecl& p : params_) b.add_parameter(p.name, parameter_value(p), p.location);
  for (const Signal& sig : signals_) b.add_signal(sig.name);
  for (ElementDecl& d : elements_) {
    const std::string who = "element '" + d.name + "' (" + std::string(kind_name(d.kind)) + ")";
    // state(X), effort(X), flow(X) in a value or law read the system's own variables; the
    // builder resolves them once the bonds exist.
    for (std::optional<Expr>* expr : {&d.value, &d.law}) {
      if (*expr) **expr = element_accessors(**expr, who, d.location);
    }
    if (is_storage(d.kind) || d.kind == ElementKind::kR) {
      ConstitutiveLaw law;
      if (d.value) {
        law = ConstitutiveLaw::linear(*d.value);
      } else if (d.law) {
        const char var = *d.law_var;
        if (d.kind == ElementKind::kI && var != 'f') {
          error(who + ": an I law gives the flow: '" + d.name + " : f = <expression in p>'",
                d.location);
          placeholder(b, d);
          continue;
        }
        if (d.kind == ElementKind::kC && var != 'e') {
          error(who + ": a C law gives the effort: '" + d.name + " : e = <expression in q>'",
                d.location);
          placeholder(b, d);
          continue;
        }
        law = var == 'e' ? ConstitutiveLaw::effort(*d.law) : ConstitutiveLaw::flow(*d.law);
      } else {
        const char* what = d.kind == ElementKind::kI   ? "inertia"
                           : d.kind == ElementKind::kC ? "compliance"
                                                       : "resistance";
        error(who + " needs a value: '" + std::string(kind_name(d.kind)) + " " + d.name + " = <" +
                  what + ">' or a law '" + std::string(kind_name(d.kind)) + " " + d.name + " : " +
                  (d.kind == ElementKind::kI ? "f" : "e") + " = ...'",
              d.location);
        placeholder(b, d);
        continue;
      }
      b.add_storage_or_r(d.name, d.kind, law, d.location);
      continue;
    }
    if (d.law) {
      error(who + " takes a value '= ...', not a law", d.location);
      placeholder(b, d);
      continue;
    }
    if (is_junction(d.kind)) {
      if (d.value) error("junction '" + d.name + "' takes no value", d.location);
      b.add_junction(d.name, d.kind, d.location);
      continue;
    }
    if (!d.value) {
      error(who + " needs a value: '" + std::string(kind_name(d.kind)) + " " + d.name + " = <" +
                (is_source(d.kind) ? "source value or signal" : "modulus") + ">'",
            d.location);
      placeholder(b, d);
      continue;
    }
    b.add_element(d.name, d.kind, *d.value, d.location);
  }
  for (BondDecl& bd : bonds_) {
    // INSTANCE.PORT names the instance's port element.
    bool bad_port = false;
    for (Endpoint_* end : {&bd.tail, &bd.head}) {
      const auto inst = instance_ports_.find(end->element);
      if (inst == instance_ports_.end() && instances_.count(end->element) == 0) continue;
      const std::map<std::string, std::string> none;
      const auto& ports = inst == instance_ports_.end() ? none : inst->second;
      const auto port = ports.find(end->port);
      if (port == ports.end()) {
        std::vector<std::string> names;
        for (const auto& [n, unused] : ports) names.push_back(n);
        std::string list;
        for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
        std::string msg = "'" + end->element +
                          "' is an instance; its ports are: " + (list.empty() ? "(none)" : list);
        if (end->port.empty()) {
          msg = "bond to instance '" + end->element + "' needs a port, " + end->element +
                ".PORT; ports: " + (list.empty() ? "(none)" : list);
        } else if (auto m = suggest(end->port, names)) {
          msg = "instance '" + end->element + "' has no port '" + end->port + "'; did you mean '" +
                *m + "'?";
        }
        error(msg, end->location);
        bad_port = true;
        continue;
      }
      end->element = port->second;
      end->port.clear();
    }
    if (bad_port) continue;
    b.add_bond({std::move(bd.tail.element), std::move(bd.tail.port)},
               {std::move(bd.head.element), std::move(bd.head.port)},
               {std::move(bd.name), bd.hint, std::move(bd.location)});
  }
  std::deque<BondDecl>().swap(bonds_);  // the builder holds the bonds now
  std::unordered_map<std::string, const ElementDecl*> by_name;
  for (const ElementDecl& d : elements_) by_name.emplace(d.name, &d);
  for (const HintDecl& h : hints_) {
    auto it = by_name.find(h.element);
    if (it == by_name.end()) {
      std::vector<std::string> names;
      names.reserve(elements_.size());
      for (const ElementDecl& d : elements_) names.push_back(d.name);
      std::string msg = "hint: unknown element '" + h.element + "'";
      if (auto m = suggest(h.element, names)) msg += "; did you mean '" + *m + "'?";
      error(msg, h.location);
      continue;
    }
    const ElementKind k = it->second->kind;
    const bool storage_word = h.causality == "integral" || h.causality == "derivative";
    if ((is_storage(k) && !storage_word) || (k == ElementKind::kR && storage_word) ||
        (!is_storage(k) && k != ElementKind::kR)) {
      error("hint '" + h.causality + "' does not apply to '" + h.element + "' (" +
                std::string(kind_name(k)) +
                "); I and C take integral or derivative, R takes resistance or conductance",
            h.location);
      continue;
    }
    CausalityHint hint;
    if (h.causality == "integral") hint = CausalityHint::integral(k, h.strength);
    if (h.causality == "derivative") hint = CausalityHint::derivative(k, h.strength);
    if (h.causality == "resistance") hint = {h.strength, true};
    if (h.causality == "conductance") hint = {h.strength, false};
    b.set_hint(h.element, hint);
  }

  SimulationSettings simulation;
  for (const SettingDecl& s : settings_) {
    if (kSettings.count(s.name) == 0) {
      std::vector<std::string> names(kSettings.begin(), kSettings.end());
      std::string msg = "unknown simulation setting '" + s.name + "'";
      if (auto m = suggest(s.name, names)) msg += "; did you mean '" + *m + "'?";
      error(msg, s.location);
      continue;
    }
    if (s.name == "solver") {
      // A solver name like cvode-bdf parses as the expression cvode − bdf: take the text.
      std::string name = s.text;
      name.erase(
          std::remove_if(name.begin(), name.end(), [](char ch) { return ch == ' ' || ch == '\t'; }),
          name.end());
      if (kSolvers.count(name) == 0) {
        std::vector<std::string> names(kSolvers.begin(), kSolvers.end());
        std::string msg = "unknown solver '" + name +
                          "'; solvers are: cvode-bdf, cvode-adams, arkode-erk, rk4, ida";
        error(msg, s.location);
        continue;
      }
      simulation.solver = name;
      continue;
    }
    double v = 0.0;
    try {
      v = s.expression.evaluate([this](const std::string& n) { return known_parameter(n); }) *
          s.scale;
    } catch (const EvaluationError& e) {
      error("simulation setting '" + s.name + "': " + e.what(), s.location);
      continue;
    }
    if (!std::isfinite(v) || v <= 0.0) {
      error("simulation setting '" + s.name + "' must be positive, got " + format_number(v),
            s.location);
      continue;
    }
    if (s.name == "t_end") simulation.t_end = v;
    if (s.name == "dt") simulation.dt = v;
    if (s.name == "rtol") simulation.rtol = v;
    if (s.name == "atol") simulation.atol = v;
  }
  std::optional<BondGraph> graph;
  try {
    graph = std::move(b).build();
  } catch (const ModelError& e) {
    for (const Diagnostic& d : e.diagnostics()) {
      if (errors_.size() >= kMaxErrors) {
        error("", d.location);  // the "too many errors" line, once
        break;
      }
      errors_.push_back(d);
    }
  }
  if (!graph) throw ModelError(std::move(errors_));
  // Signals: expressions of t, the parameters and other signals, without cycles.
  {
    std::unordered_map<std::string, const Signal*> by_signal;
    for (const Signal& sig : signals_) {
      if (auto [it, fresh] = by_signal.emplace(sig.name, &sig); !fresh) {
        error(
            "duplicate input '" + sig.name + "'", sig.location,
            {{Severity::kNote, "'" + sig.name + "' first defined here", it->second->location, {}}});
      }
    }
    // An input may not take a parameter's name: expressions would read the parameter.
    for (const Signal& sig : signals_) {
      if (const auto p = param_index_.find(sig.name); p != param_index_.end()) {
        error("input '" + sig.name +
                  "' has the name of a parameter; expressions would read the "
                  "parameter, so give the input another name",
              sig.location,
              {{Severity::kNote,
                "parameter '" + sig.name + "' is defined here",
                params_[p->second].location,
                {}}});
      }
    }
    // Nor the name of a state or a bond variable: an element that reads it would read the state.
    for (const Signal& sig : signals_) {
      const std::string& n = sig.name;
      if (n.size() < 3 || n[1] != '_') continue;
      const std::string rest = n.substr(2);
      if (n[0] == 'p' || n[0] == 'q') {
        const auto el = graph->find_element(rest);
        if (!el || graph->element(*el).kind != (n[0] == 'p' ? ElementKind::kI : ElementKind::kC))
          continue;
        error("input '" + n + "' has the name of the state of " + graph->describe_element(*el) +
                  "; outputs and modulated elements would read the state, so give the input "
                  "another name",
              sig.location,
              {{Severity::kNote,
                "'" + rest + "' is defined here",
                graph->element(*el).location,
                {}}});
      } else if (n[0] == 'e' || n[0] == 'f') {
        const auto bond = graph->find_bond(rest);
        if (!bond) continue;
        error("input '" + n + "' has the name of the " + (n[0] == 'e' ? "effort" : "flow") +
                  " of " + graph->describe_bond(*bond) +
                  "; outputs and modulated elements would read the bond variable, so give the "
                  "input another name",
              sig.location,
              {{Severity::kNote, "the bond is defined here", graph->bond(*bond).location, {}}});
      }
    }
    std::vector<std::string> known;
    for (const ParamDecl& p : params_) known.push_back(p.name);
    for (const Signal& sig : signals_) known.push_back(sig.name);
    known.emplace_back("t");
    const std::unordered_set<std::string> known_set(known.begin(), known.end());
    // A source's value or a modulus may name an input no statement defines: the caller
    // supplies it (frequency responses, the library). One that is a near miss of a declared
    // name is most likely a typo, and is said so.
    std::vector<std::string> inputs;
    for (const Signal& sig : signals_) inputs.push_back(sig.name);
    for (const ElementDecl& d : elements_) {
      if (!d.value || !(is_source(d.kind) || is_modulated(d.kind))) continue;
      for (const std::string& name : d.value->symbols()) {
        if (known_set.count(name) != 0 || name.starts_with('@') || name.ends_with(')') ||
            name.size() < 3)
          continue;
        if (auto m = suggest(name, inputs)) {
          warnings_.push_back({Severity::kWarning,
                               "element '" + d.name + "' (" + std::string(kind_name(d.kind)) +
                                   "): '" + name +
                                   "' is not a parameter or an input, so it is "
                                   "left to the caller as an external input; did you mean '" +
                                   *m + "'?",
                               d.location,
                               {}});
        }
      }
    }
    auto deps = [](const Signal& sig) {
      std::set<std::string> d = sig.expression.symbols();
      if (!sig.source.empty()) d.insert(sig.source);
      return d;
    };
    for (const Signal& sig : signals_) {
      for (const std::string& name : deps(sig)) {
        if (known_set.count(name) != 0) continue;
        std::string msg = "input '" + sig.name + "': unknown name '" + name +
                          "' (an input is an expression of t, "
                          "the parameters and other inputs)";
        if (auto m = suggest(name, known)) msg += "; did you mean '" + *m + "'?";
        error(msg, sig.location);
      }
    }
    // Cycles: depth-first over the signal references.
    // An explicit stack: a loop can write a chain of inputs far longer than the call stack.
    std::unordered_map<std::string, int> mark;  // 1 visiting, 2 done
    auto visit = [&](const Signal& root) {
      struct Frame {
        const Signal* signal;
        std::vector<std::string> deps;
        std::size_t next = 0;
      };
      std::vector<Frame> stack;
      mark[root.name] = 1;
      stack.push_back({&root, {}, 0});
      const std::set<std::string> root_deps = deps(root);
      stack.back().deps.assign(root_deps.begin(), root_deps.end());
      while (!stack.empty()) {
        Frame& f = stack.back();
        if (f.next == f.deps.size()) {
          mark[f.signal->name] = 2;
          stack.pop_back();
          continue;
        }
        const auto it = by_signal.find(f.deps[f.next++]);
        if (it == by_signal.end()) continue;
        int& m = mark[it->second->name];
        if (m == 2) continue;
        if (m == 1) return false;
        m = 1;
        const std::set<std::string> d = deps(*it->second);
        stack.push_back({it->second, {d.begin(), d.end()}, 0});
      }
      return true;
    };
    for (const Signal& sig : signals_) {
      if (mark[sig.name] == 0 && !visit(sig))
        error("input '" + sig.name + "' depends on itself", sig.location);
    }
    // A delay looks back: a negative one would read the signal ahead of time.
    for (const Signal& sig : signals_) {
      if (sig.kind != Signal::Kind::kDelay) continue;
      double delay = 0.0;
      try {
        delay = sig.expression.evaluate(
            [this](const std::string& name) { return known_parameter(name); });
      } catch (const EvaluationError&) {
        continue;  // a name that is not a parameter: reported at the delay's statement
      }
      if (!(delay >= 0.0)) {
        error("input '" + sig.name + "': the delay '" + sig.expression.to_string() + "' is " +
                  format_number(delay) +
                  " s; a delay must be zero or positive (it reads the signal's past)",
              sig.location);
      }
    }
    // A hold table jumps: the rate of a signal made from one does not exist.
    for (const Signal& sig : signals_) {
      if (sig.kind != Signal::Kind::kRate) continue;
      std::vector<std::string> todo{sig.source};
      std::set<std::string> seen;
      while (!todo.empty()) {
        const std::string name = todo.back();
        todo.pop_back();
        const auto it = by_signal.find(name);
        if (!seen.insert(name).second || it == by_signal.end()) continue;
        const Signal& s = *it->second;
        if (s.kind == Signal::Kind::kTable && s.table &&
            s.table->interpolation() == TimeTable::Interpolation::kHold) {
          error("input '" + sig.name + "': " +
                    (s.name == sig.source ? "the rate of the table '" + s.name + "'"
                                          : "the rate of '" + sig.source +
                                                "' needs the rate of "
                                                "the table '" +
                                                s.name + "'") +
                    ", which holds its values (interpolation = hold) and so jumps; a rate needs "
                    "interpolation = linear",
                sig.location);
          break;
        }
        if (s.kind == Signal::Kind::kExpression) {
          // step() and sign() jump where their argument crosses zero: a rate through them would
          // lose the impulse (their derivative is taken as 0), so it is refused.
          const std::string jump = first_jump(s.expression, [&](const std::string& n) {
            return n == "t" || by_signal.count(n) != 0;
          });
          if (!jump.empty()) {
            error("input '" + sig.name + "': " +
                      (s.name == sig.source ? "the rate of '" + s.name + "'"
                                            : "the rate of '" + sig.source +
                                                  "' needs the rate of '" + s.name + "'") +
                      ", which jumps at '" + jump +
                      "' (its rate there is an impulse, which a signal cannot carry); write the "
                      "rate out as an input of its own, or smooth the jump (tanh, a ramp)",
                  sig.location);
            break;
          }
        }
        if (s.kind == Signal::Kind::kRate) continue;  // a rate of a rate is refused on its own
        for (const std::string& n : deps(s)) todo.push_back(n);
      }
    }
  }
  // Road settings that are expressions of parameters take the parameters' final values, after
  // --set: `iso8608(speed = speed)` follows `--set speed=80 [km/h]`.
  if (!pending_road_.empty() && !options_.overrides.empty()) {
    std::unordered_map<std::string, double> values;
    for (ParamDecl& p : params_) values.emplace(p.name, parameter_value(p));
    for (const PendingRoadSetting& r : pending_road_) {
      const auto it = std::find_if(signals_.begin(), signals_.end(),
                                   [&](const Signal& sig) { return sig.name == r.signal; });
      if (it == signals_.end()) continue;
      double x = 0.0;
      try {
        x = r.value.evaluate(values);
      } catch (const EvaluationError& e) {
        error("iso8608 " + r.key + ": " + e.what(), r.where);
        continue;
      }
      if (!road_setting_fits(r.key, x, r.where)) continue;
      apply_road_setting(*it, r.key, x);
    }
    for (const Signal& sig : signals_) {
      if (sig.kind != Signal::Kind::kRoad) continue;
      try {
        const RoadProfile check(sig.road);
        (void)check;
      } catch (const Error& e) {
        error(std::string("iso8608: ") + e.what(), sig.location);
      }
      if (!(sig.speed > 0.0))
        error("iso8608: the speed must be positive, got " + std::to_string(sig.speed) + " m/s",
              sig.location);
    }
    if (!errors_.empty()) throw ModelError(std::move(errors_));
  }
  // Tables that do not extrapolate cover the simulation's span, from 0 to t_end.
  {
    std::unordered_map<std::string, double> values;
    for (ParamDecl& p : params_) values.emplace(p.name, parameter_value(p));
    for (Diagnostic& d : table_span_errors(signals_, values, 0.0, simulation.t_end))
      error(std::move(d.message), std::move(d.location));
  }
  Model model{std::move(*graph), {}, signals_, {}, simulation, version_, {}, {}, {}};
  std::unordered_map<std::string, double> init_values;  // the parameters, once
  for (const InitDecl& init : inits_) {
    std::string state = init.name;
    if (auto el = model.graph.find_element(init.name)) {
      const Element& e = model.graph.element(*el);
      if (!is_storage(e.kind)) {
        error("init: '" + init.name + "' (" + std::string(kind_name(e.kind)) +
                  ") has no state; only I and C elements do",
              init.location);
        continue;
      }
      state = (e.kind == ElementKind::kI ? "p_" : "q_") + init.name;
    } else if (!((state.rfind("p_", 0) == 0 || state.rfind("q_", 0) == 0) &&
                 model.graph.find_element(state.substr(2)))) {
      error("init: no storage element or state is called '" + init.name + "'", init.location);
      continue;
    }
    if (init_values.empty()) {
      for (const Parameter& p : model.graph.parameters()) init_values.emplace(p.name, p.value);
    }
    try {
      model.initial.emplace_back(state, init.value.evaluate(init_values));
    } catch (const EvaluationError& e) {
      error("init '" + init.name + "': " + e.what(), init.location);
    }
  }
  std::unordered_map<std::string, const OutputDecl*> output_names;
  for (const OutputDecl& o : outputs_) {
    if (auto [it, fresh] = output_names.emplace(o.name, &o); !fresh) {
      error("duplicate output '" + o.name + "'", o.location,
            {{Severity::kNote, "'" + o.name + "' first defined here", it->second->location, {}}});
      continue;
    }
    OutputRequest r;
    r.name = o.name;
    const Expr& e = o.expression;
    if (e.is_symbol() && e.name()[0] == '@') {
      const std::string& n = e.name();
      const auto c1 = n.find(':');
      const auto c2 = n.find(':', c1 + 1);
      const std::string fn = n.substr(1, c1 - 1);
      r.target = n.substr(c1 + 1, c2 - c1 - 1);
      r.kind = fn == "effort"  ? OutputRequest::Kind::kEffort
               : fn == "flow"  ? OutputRequest::Kind::kFlow
               : fn == "state" ? OutputRequest::Kind::kState
                               : OutputRequest::Kind::kStateDerivative;
      const BondGraph& g = model.graph;
      if (r.kind == OutputRequest::Kind::kState ||
          r.kind == OutputRequest::Kind::kStateDerivative) {
        if (auto el = g.find_element(r.target); el && is_storage(g.element(*el).kind)) {
          r.target = (g.element(*el).kind == ElementKind::kI ? "p_" : "q_") + r.target;
        } else if (!((r.target.rfind("p_", 0) == 0 || r.target.rfind("q_", 0) == 0) &&
                     g.find_element(r.target.substr(2)) &&
                     is_storage(g.element(*g.find_element(r.target.substr(2))).kind))) {
          error(fn + "(" + r.target + "): no storage element or state is called '" + r.target + "'",
                o.location);
        }
      } else {
        const auto el = g.find_element(r.target);
        if (!g.find_bond(r.target) && !(el && g.bonds_of(*el).size() == 1)) {
          error(fn + "(" + r.target + "): no bond, and no element with a single bond, is called '" +
                    r.target + "'",
                o.location);
        }
      }
    } else {
      r.kind = OutputRequest::Kind::kExpression;
      r.expression = resolve_placeholders(e, model.graph, o.location);
    }
    r.location = o.location;
    model.outputs.push_back(std::move(r));
  }
  check_output_names(model);
  check_dimensions(model);
  if (!errors_.empty()) throw ModelError(std::move(errors_));
  model.warnings = model.graph.warnings();
  model.warnings.insert(model.warnings.end(), warnings_.begin(), warnings_.end());
  return model;
}

// Every name in an output expression is a parameter, t, a source (its input), a
// storage element's state or derivative (p_X, q_X, der_p_X, der_q_X) or a bond variable (e_B,
// f_B); anything else is reported at the output, with the name meant.
void Parser::check_output_names(const Model& model) {
  const BondGraph& g = model.graph;
  std::unordered_set<std::string> inputs;
  for (const Signal& sig : signals_) inputs.insert(sig.name);
  auto storage = [&g](std::string_view element) {
    const auto e = g.find_element(element);
    return e && is_storage(g.element(*e).kind);
  };
  auto known = [&](const std::string& n) {
    if (n == "t" || param_index_.count(n) != 0) return true;
    if (const auto e = g.find_element(n); e && is_source(g.element(*e).kind)) return true;
    std::string_view v = n;
    if (v.starts_with("der_")) v.remove_prefix(4);
    if ((v.starts_with("p_") || v.starts_with("q_")) && storage(v.substr(2))) return true;
    return n.size() > 2 && (n.starts_with("e_") || n.starts_with("f_")) &&
           g.find_bond(std::string_view(n).substr(2)).has_value();
  };
  std::vector<std::string> candidates;  // built at the first unknown name
  for (const OutputRequest& r : model.outputs) {
    if (r.kind != OutputRequest::Kind::kExpression) continue;
    for (const std::string& name : r.expression.symbols()) {
      if (known(name)) continue;
      if (inputs.count(name) != 0) {
        error("output '" + r.name + "': '" + name +
                  "' is an input; an output reads it through the source it drives, effort(S) "
                  "or flow(S)",
              r.location);
        continue;
      }
      if (candidates.empty()) {
        for (const ParamDecl& p : params_) candidates.push_back(p.name);
        for (const Signal& sig : signals_) candidates.push_back(sig.name);
      }
      std::string msg = "output '" + r.name + "': unknown name '" + name +
                        "' (an output reads parameters, t, and the model through effort(), "
                        "flow(), state() and der())";
      if (auto m = suggest(name, candidates)) msg += "; did you mean '" + *m + "'?";
      error(msg, r.location);
    }
  }
}

Quantity Parser::value_quantity(const Expr& expression, const std::optional<Dimension>& unit,
                                const SourceLocation& where, const std::string& what,
                                const QuantityLookup& lookup) {
  std::string problem;
  const Quantity q = infer_quantity(expression, lookup, problem);
  if (!problem.empty()) error(what + ": " + problem, where);
  if (!unit) return q;  // written without a unit: only as known as the names it uses
  if (problem.empty() && q.is_known() && !(q.dimension == *unit)) {
    error(what + ": '" + expression.to_string() + "' is in " + q.dimension.to_string() +
              ", but its unit is " + unit->to_string(),
          where);
  }
  return Quantity::known(*unit);
}

Quantity Parser::parameter_quantity(ParamDecl& p) {
  if (p.quantity) return *p.quantity;
  // Parameters and inputs defined through others, this deep, are not checked: the call stack
  // stays bounded whatever the order of a long chain.
  if (quantity_depth_ >= kMaxQuantityDepth) return Quantity::unknown();
  const DepthGuard guard(quantity_depth_);
  p.quantity = Quantity::unknown();  // while it is worked out: a cycle (reported already) stops
  Quantity q = value_quantity(p.expression, p.unit, p.location, "parameter '" + p.name + "'",
                              [this](const std::string& n) { return symbol_quantity(n); });
  // `param k = 2` says nothing of k's unit: a parameter written without one is not checked.
  if (q.kind == Quantity::Kind::kNumber) q = Quantity::unknown();
  p.quantity = q;
  return *p.quantity;
}

std::optional<Quantity> Parser::symbol_quantity(const std::string& name) {
  if (const auto it = param_index_.find(name); it != param_index_.end())
    return parameter_quantity(params_[it->second]);
  if (signal_index_.count(name) != 0) return signal_quantity(name);
  return std::nullopt;
}

Quantity Parser::signal_quantity(const std::string& name) {
  if (const auto it = signal_quantities_.find(name); it != signal_quantities_.end())
    return it->second;
  const auto at_index = signal_index_.find(name);
  if (at_index == signal_index_.end() || !signals_inferring_.insert(name).second)
    return Quantity::unknown();  // not a signal, or a cycle (reported already)
  if (quantity_depth_ >= kMaxQuantityDepth) {
    signals_inferring_.erase(name);
    return Quantity::unknown();  // as for parameters: not checked, not cached
  }
  const DepthGuard guard(quantity_depth_);
  const Signal& sig = signals_[at_index->second];
  const QuantityLookup lookup = [this](const std::string& n) { return symbol_quantity(n); };
  const std::string what = "input '" + sig.name + "'";
  Quantity q = Quantity::unknown();
  switch (sig.kind) {
    case Signal::Kind::kExpression: {
      // Checked as written, before the unit's scale: `F0 * step(t) [kN]` is F0's unit.
      const auto written = written_inputs_.find(sig.name);
      q = value_quantity(written == written_inputs_.end() ? sig.expression : written->second,
                         sig.unit, sig.location, what, lookup);
      break;
    }
    case Signal::Kind::kRoad: q = Quantity::known(Dimension::of(0, 1, 0)); break;
    case Signal::Kind::kDelay: {
      q = signal_quantity(sig.source);
      const Quantity delay =
          value_quantity(sig.expression, std::nullopt, sig.location, what, lookup);
      if (delay.is_known() && !(delay.dimension == Dimension::of(0, 0, 1))) {
        error(what + ": the delay '" + sig.expression.to_string() + "' is in " +
                  delay.dimension.to_string() + ", not s",
              sig.location);
      }
      break;
    }
    case Signal::Kind::kRate:
      q = signal_quantity(sig.source);
      if (q.has_dimension()) q.dimension = q.dimension / Dimension::of(0, 0, 1);
      break;
    case Signal::Kind::kTable:  // a CSV column has the unit written after the table, if any
      if (sig.unit) q = Quantity::known(*sig.unit);
      break;
  }
  signals_inferring_.erase(name);
  signal_quantities_.emplace(name, q);
  return q;
}

// 0 .. n−1 with every item after the items `deps_of` says it reads (depth first, by an explicit
// stack: chains of any length); items in a cycle come in some order.
std::vector<std::size_t> dependency_order(
    std::size_t n, const std::function<std::vector<std::size_t>(std::size_t)>& deps_of) {
  std::vector<std::size_t> order;
  order.reserve(n);
  std::vector<char> mark(n, 0);  // 1 on the stack, 2 placed
  std::vector<std::pair<std::size_t, std::vector<std::size_t>>> stack;
  for (std::size_t root = 0; root < n; ++root) {
    if (mark[root] != 0) continue;
    mark[root] = 1;
    stack.emplace_back(root, deps_of(root));
    while (!stack.empty()) {
      auto& [i, deps] = stack.back();
      if (deps.empty()) {
        mark[i] = 2;
        order.push_back(i);
        stack.pop_back();
        continue;
      }
      const std::size_t next = deps.back();
      deps.pop_back();
      if (mark[next] != 0) continue;
      mark[next] = 1;
      stack.emplace_back(next, deps_of(next));  // invalidates i and deps: not used after
    }
  }
  return order;
}

void Parser::check_dimensions(Model& model) {
  const std::size_t first_error = errors_.size();
  for (std::size_t i = 0; i < signals_.size(); ++i) signal_index_.emplace(signals_[i].name, i);
  const QuantityLookup lookup = [this](const std::string& n) { return symbol_quantity(n); };
  const Dimension second = Dimension::of(0, 0, 1);
  auto expect = [&](const Quantity& q, const Dimension& needed, const std::string& what,
                    const SourceLocation& where) {
    if (q.is_known() && !(q.dimension == needed)) {
      error(what + " is in " + q.dimension.to_string() + ", not " + needed.to_string(), where);
    }
  };
  // Each parameter and input after the ones it reads, so that a long chain of definitions is
  // worked out one link at a time, not by recursion down the chain.
  const auto param_deps = [&](std::size_t i) {
    std::vector<std::size_t> deps;
    for (const std::string& n : params_[i].expression.symbols()) {
      if (const auto it = param_index_.find(n); it != param_index_.end())
        deps.push_back(it->second);
    }
    return deps;
  };
  for (const std::size_t i : dependency_order(params_.size(), param_deps))
    (void)parameter_quantity(params_[i]);
  const auto signal_deps = [&](std::size_t i) {
    std::vector<std::size_t> deps;
    std::set<std::string> names = signals_[i].expression.symbols();
    if (!signals_[i].source.empty()) names.insert(signals_[i].source);
    for (const std::string& n : names) {
      if (const auto it = signal_index_.find(n); it != signal_index_.end())
        deps.push_back(it->second);
    }
    return deps;
  };
  for (const std::size_t i : dependency_order(signals_.size(), signal_deps))
    (void)signal_quantity(signals_[i].name);
  for (const SettingDecl& sd : settings_) {
    if (sd.name == "solver" || kSettings.count(sd.name) == 0) continue;
    const std::string what = "simulation setting '" + sd.name + "'";
    const Quantity q = value_quantity(sd.expression, sd.unit, sd.location, what, lookup);
    if (sd.name == "t_end" || sd.name == "dt") expect(q, second, what, sd.location);
    if (sd.name == "rtol") expect(q, Dimension(), what, sd.location);
  }
  for (const PendingRoadSetting& r : pending_road_) {
    const std::string what = "iso8608 " + r.key;
    const Quantity q = value_quantity(r.value, r.unit, r.where, what, lookup);
    if (r.key == "speed") expect(q, Dimension::of(0, 1, -1), what, r.where);
    if (r.key == "length") expect(q, Dimension::of(0, 1, 0), what, r.where);
    if (r.key == "n_min" || r.key == "n_max") expect(q, Dimension::of(0, -1, 0), what, r.where);
    if (r.key == "seed" || r.key == "harmonics" || r.key == "waviness")
      expect(q, Dimension(), what, r.where);
  }

  // Elements against the domains of their bonds.
  std::unordered_map<std::string, Dimension> declared;
  for (const ElementDecl& d : elements_) {
    if (!d.unit || !d.value) continue;
    (void)value_quantity(*d.value, d.unit, d.location,
                         "element '" + d.name + "' (" + std::string(kind_name(d.kind)) + ")",
                         lookup);
    declared.emplace(d.name, *d.unit);
  }
  DomainAnalysis domains = analyse_domains(model.graph, lookup, declared);
  for (Diagnostic& d : domains.errors) error(std::move(d.message), d.location, std::move(d.notes));
  model.bond_domains = std::move(domains.bond_domains);
  const BondGraph& graph = model.graph;
  const auto& bond_domains = model.bond_domains;
  const QuantityLookup variables = [&](const std::string& n) -> std::optional<Quantity> {
    if (auto q = symbol_quantity(n)) return q;
    if (auto d = variable_dimension(graph, bond_domains, n)) return Quantity::known(*d);
    return std::nullopt;
  };

  for (const InitDecl& init : inits_) {
    std::string state = init.name;
    if (auto el = graph.find_element(init.name); el && is_storage(graph.element(*el).kind))
      state = (graph.element(*el).kind == ElementKind::kI ? "p_" : "q_") + init.name;
    const std::string what = "init '" + init.name + "'";
    const Quantity q = value_quantity(init.value, init.unit, init.location, what, lookup);
    if (const auto d = variable_dimension(graph, bond_domains, state))
      expect(q, *d, what + " (the state " + state + ")", init.location);
  }

  std::unordered_map<std::string, SourceLocation> output_at;
  for (const OutputDecl& o : outputs_) output_at.emplace(o.name, o.location);
  for (const OutputRequest& r : model.outputs) {
    std::optional<Dimension> d;
    switch (r.kind) {
      case OutputRequest::Kind::kEffort:
      case OutputRequest::Kind::kFlow: {
        std::optional<BondId> b = graph.find_bond(r.target);
        if (auto el = graph.find_element(r.target); !b && el && graph.bonds_of(*el).size() == 1)
          b = graph.bonds_of(*el)[0];
        if (b) {
          d = variable_dimension(
              graph, bond_domains,
              (r.kind == OutputRequest::Kind::kEffort ? "e_" : "f_") + graph.bond(*b).name);
        }
        break;
      }
      case OutputRequest::Kind::kState:
        d = variable_dimension(graph, bond_domains, r.target);
        break;
      case OutputRequest::Kind::kStateDerivative:
        d = variable_dimension(graph, bond_domains, "der_" + r.target);
        break;
      case OutputRequest::Kind::kExpression: {
        const Quantity q = value_quantity(r.expression, std::nullopt, output_at[r.name],
                                          "output '" + r.name + "'", variables);
        if (q.is_known()) d = q.dimension;
        break;
      }
    }
    if (d) model.dimensions.emplace(r.name, *d);
  }
  for (ParamDecl& p : params_) {
    if (p.quantity && p.quantity->is_known())
      model.dimensions.emplace(p.name, p.quantity->dimension);
  }
  for (const auto& [name, q] : signal_quantities_) {
    if (q.is_known()) model.dimensions.emplace(name, q.dimension);
  }
  // Found in the order of the check; reported in the order of the text.
  const auto by_place = [](const Diagnostic& a, const Diagnostic& b) {
    return std::tie(a.location.file, a.location.line, a.location.column) <
           std::tie(b.location.file, b.location.line, b.location.column);
  };
  const auto begin = errors_.begin() + static_cast<std::ptrdiff_t>(first_error);
  if (errors_.size() <= kMaxErrors) std::stable_sort(begin, errors_.end(), by_place);
}

}  // namespace

namespace {

// Evaluates a model's signals by name at a time: values and exact time derivatives.
class SignalBank {
 public:
  SignalBank(const Model& model) {
    for (const Parameter& p : model.graph.parameters()) params_.emplace(p.name, p.value);
    for (const Signal& sig : model.signals) {
      Entry e{sig, std::nullopt, 0.0};
      if (sig.kind == Signal::Kind::kRoad) e.road.emplace(sig.road);
      if (sig.kind == Signal::Kind::kTable && !sig.table)
        throw Error("error: input '" + sig.name + "' is a table input without its table");
      signals_.emplace(sig.name, std::move(e));
    }
    check_depth();
    // Delays are constants of the parameters (the parser checked): evaluate them once, now that
    // every signal is known.
    for (auto& [name, e] : signals_) {
      if (e.signal.kind == Signal::Kind::kDelay) e.delay = evaluate(e.signal.expression, 0.0);
    }
  }

  // Evaluation follows a signal's definition down to t by recursion, one level per input it
  // reads: a chain deeper than this is refused with its length, not left to overflow the stack.
  static constexpr std::size_t kMaxDepth = 1000;

  // The longest chain of inputs under each input, worked out without recursion (the parser
  // refused cycles); throws Error naming the input at the top of a chain that is too long.
  void check_depth() const {
    std::unordered_map<std::string, std::size_t> depth;
    auto deps = [&](const Signal& sig) {
      std::vector<std::string> out;
      if (sig.kind == Signal::Kind::kExpression || sig.kind == Signal::Kind::kDelay) {
        for (const std::string& n : sig.expression.symbols()) {
          if (signals_.count(n) != 0) out.push_back(n);
        }
      }
      if (!sig.source.empty() && signals_.count(sig.source) != 0) out.push_back(sig.source);
      return out;
    };
    for (const auto& [root, unused] : signals_) {
      if (depth.count(root) != 0) continue;
      std::vector<std::pair<std::string, std::vector<std::string>>> stack;
      stack.emplace_back(root, deps(signals_.at(root).signal));
      while (!stack.empty()) {
        auto& [name, pending] = stack.back();
        while (!pending.empty() && depth.count(pending.back()) != 0) pending.pop_back();
        if (pending.empty()) {
          std::size_t d = 1;
          for (const std::string& n : deps(signals_.at(name).signal)) d = std::max(d, depth[n] + 1);
          if (d > kMaxDepth) {
            throw Error("error: input '" + name + "' is defined through a chain of more than " +
                        std::to_string(kMaxDepth) +
                        " inputs, each reading the next; write it through fewer levels");
          }
          depth[name] = d;
          stack.pop_back();
          continue;
        }
        const std::string next = pending.back();
        pending.pop_back();
        if (stack.size() > signals_.size()) break;  // a cycle: the parser reports those
        stack.emplace_back(next, deps(signals_.at(next).signal));
      }
    }
  }

  [[nodiscard]] bool has(const std::string& name) const { return signals_.count(name) != 0; }
  [[nodiscard]] bool has_param(const std::string& name) const { return params_.count(name) != 0; }

  double value(const std::string& name, double t) const {
    const Entry& e = signals_.at(name);
    switch (e.signal.kind) {
      case Signal::Kind::kExpression: return evaluate(e.signal.expression, t);
      case Signal::Kind::kRoad: return e.road->height(e.signal.speed * t);
      case Signal::Kind::kDelay: return value(e.signal.source, t - e.delay);
      case Signal::Kind::kRate: return rate(e.signal.source, t);
      case Signal::Kind::kTable: return e.signal.table->value(t);
    }
    return 0.0;
  }

  double rate(const std::string& name, double t) const {
    const Entry& e = signals_.at(name);
    switch (e.signal.kind) {
      case Signal::Kind::kExpression: return rate_of(e.signal.expression, t);
      case Signal::Kind::kRoad: return e.signal.speed * e.road->slope(e.signal.speed * t);
      case Signal::Kind::kDelay: return rate(e.signal.source, t - e.delay);
      case Signal::Kind::kRate:
        throw Error("error: input '" + name + "': the rate of a rate is not available");
      case Signal::Kind::kTable: return e.signal.table->rate(t);
    }
    return 0.0;
  }

  double evaluate(const Expr& e, double t) const {
    return e.evaluate([&](const std::string& n) {
      if (n == "t") return t;
      if (auto p = params_.find(n); p != params_.end()) return p->second;
      return value(n, t);
    });
  }

  // d/dt E(t, s1(t), ...) = ∂E/∂t + Σ ∂E/∂s_j · ṡ_j.
  double rate_of(const Expr& e, double t) const {
    double r = evaluate(e.derivative("t"), t);
    for (const std::string& n : e.symbols()) {
      if (signals_.count(n) != 0) r += evaluate(e.derivative(n), t) * rate(n, t);
    }
    return r;
  }

 private:
  struct Entry {
    Signal signal;
    std::optional<RoadProfile> road;
    double delay;
  };
  std::unordered_map<std::string, Entry> signals_;
  std::unordered_map<std::string, double> params_;
};

}  // namespace

std::optional<Dimension> quantity_dimension(const Model& model, std::string_view name) {
  if (const auto it = model.dimensions.find(std::string(name)); it != model.dimensions.end())
    return it->second;
  if (name == "t") return Dimension::of(0, 0, 1);
  return variable_dimension(model.graph, model.bond_domains, name);
}

std::vector<double> initial_state(const Model& model, const EquationSystem& system) {
  std::vector<double> x0(system.states().size(), 0.0);
  for (const auto& init : model.initial) {  // not a structured binding: clang 14 cannot capture one
    const std::string& name = init.first;
    const auto it = std::find_if(system.states().begin(), system.states().end(),
                                 [&name](const StateVariable& s) { return s.name == name; });
    if (it == system.states().end()) {
      // The storage element (p_X, q_X) is where the model can be changed.
      SourceLocation where;
      if (name.size() > 2) {
        if (auto el = model.graph.find_element(name.substr(2)))
          where = model.graph.element(*el).location;
      }
      throw ModelError({{Severity::kError,
                         "init '" + name +
                             "': this element is in derivative causality, so it has no state of "
                             "its own; its value follows from the states it is tied to",
                         where,
                         {}}});
    }
    x0[static_cast<std::size_t>(it - system.states().begin())] = init.second;
  }
  return x0;
}

InputFunction signal_inputs(const Model& model, const EquationSystem& system) {
  auto bank = std::make_shared<const SignalBank>(model);
  std::vector<Expr> expressions;
  std::vector<Diagnostic> undefined;
  std::vector<std::string> declared;  // the inputs' names, for did-you-mean: at the first error
  for (const InputVariable& in : system.inputs()) {
    for (const std::string& name : in.signal.symbols()) {
      if (name == "t" || bank->has_param(name) || bank->has(name)) continue;
      std::string msg =
          "'" + in.name + "' reads the signal '" + name + "', which no 'input' statement defines";
      if (declared.empty()) {
        for (const Signal& sig : model.signals) declared.push_back(sig.name);
      }
      if (auto m = closest_match(name, declared)) {
        msg += "; did you mean '" + *m + "'?";
      } else {
        msg += "; add 'input " + name + " = <expression of t>'";
      }
      const SourceLocation where =
          in.element != kInvalidId ? model.graph.element(in.element).location : SourceLocation{};
      undefined.push_back({Severity::kError, std::move(msg), where, {}});
    }
    expressions.push_back(in.signal);
  }
  if (!undefined.empty()) throw ModelError(std::move(undefined));
  for (const Signal& sig : model.signals) {
    if (sig.kind == Signal::Kind::kRate) {
      const auto it = std::find_if(model.signals.begin(), model.signals.end(),
                                   [&](const Signal& other) { return other.name == sig.source; });
      if (it != model.signals.end() && it->kind == Signal::Kind::kRate) {
        throw Error("error: input '" + sig.name + "': the rate of a rate is not available");
      }
    }
  }
  return [expressions, bank](double t, std::span<double> u) {
    for (std::size_t j = 0; j < expressions.size(); ++j) u[j] = bank->evaluate(expressions[j], t);
  };
}

void check_table_spans(const Model& model, double t_start, double t_end) {
  std::unordered_map<std::string, double> params;
  for (const Parameter& p : model.graph.parameters()) params.emplace(p.name, p.value);
  std::vector<Diagnostic> errors = table_span_errors(model.signals, params, t_start, t_end);
  if (!errors.empty()) throw ModelError(std::move(errors));
}

RoadExcitation road_excitation(const Model& model, const EquationSystem& system,
                               const std::string& base) {
  RoadExcitation result;
  for (const Signal& sig : model.signals) {
    if (!base.empty()) {
      if (sig.name == base) result.road = &sig;
      continue;
    }
    if (sig.kind != Signal::Kind::kRoad) continue;
    if (result.road != nullptr) {
      throw Error("error: the model has two iso8608 roads, '" + result.road->name + "' and '" +
                  sig.name + "'; frequency-domain analysis needs the axles on one road");
    }
    result.road = &sig;
  }
  if (result.road == nullptr && !base.empty())
    throw Error("error: the model has no input '" + base + "'");
  if (result.road == nullptr)
    throw Error("error: the model has no iso8608 road input (input z = iso8608(...))");
  std::unordered_map<std::string, double> params;
  for (const Parameter& p : model.graph.parameters()) params.emplace(p.name, p.value);
  auto find = [&](const std::string& name) -> const Signal* {
    for (const Signal& sig : model.signals) {
      if (sig.name == name) return &sig;
    }
    return nullptr;
  };
  // Whether the input reaches the road through any chain of signals.
  std::function<bool(const std::string&, int)> reaches = [&](const std::string& name, int depth) {
    if (name == result.road->name) return true;
    const Signal* s = find(name);
    if (s == nullptr || depth > 64) return false;
    if (!s->source.empty() && reaches(s->source, depth + 1)) return true;
    for (const std::string& n : s->expression.symbols()) {
      if (reaches(n, depth + 1)) return true;
    }
    return false;
  };
  auto refuse_if_road = [&](const InputVariable& in, const std::string& path) {
    for (const std::string& n : in.signal.symbols()) {
      if (reaches(n, 0)) {
        throw Error("error: input '" + in.name + "' uses the road through an expression (" + path +
                    "); frequency-domain analysis takes only delays and rates of the road");
      }
    }
  };
  for (std::size_t k = 0; k < system.inputs().size(); ++k) {
    const InputVariable& in = system.inputs()[k];
    const Expr& e = in.signal;
    if (e.kind() != Expr::Kind::kSymbol || find(e.name()) == nullptr) {
      refuse_if_road(in, in.name + " = " + e.to_string());
      result.other_inputs.push_back(in.name);
      continue;
    }
    ExcitationChannel channel;
    channel.input = k;
    const Signal* sig = find(e.name());
    std::string path = in.name;
    for (int guard = 0; sig != nullptr && guard < 64; ++guard) {
      path += " <- " + sig->name;
      if (sig == result.road) break;
      if (sig->kind == Signal::Kind::kRate) {
        ++channel.derivative;
      } else if (sig->kind == Signal::Kind::kDelay) {
        channel.delay += sig->expression.evaluate(params);
      } else if (sig->expression.kind() == Expr::Kind::kSymbol &&
                 find(sig->expression.name()) != nullptr) {
        sig = find(sig->expression.name());
        continue;
      } else {
        sig = nullptr;
        break;
      }
      sig = find(sig->source);
    }
    if (sig == nullptr) {
      // Not the road: a constant load or a function of time. It shifts the mean, not the spectrum,
      // unless it uses the road: then the analysis cannot represent it.
      refuse_if_road(in, path);
      result.other_inputs.push_back(in.name);
      continue;
    }
    result.channels.push_back(channel);
  }
  return result;
}

Model parse_model(std::string_view text, const std::string& file_name, SourceManager& sources,
                  const ParseOptions& options) {
  return Parser(sources, options).run(text, file_name);
}

Model load_model(const std::filesystem::path& path, SourceManager& sources,
                 const ParseOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw ModelError({{Severity::kError, "cannot open '" + path.string() + "'", {}, {}}});
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  return parse_model(buffer.str(), path.string(), sources, options);
}

}  // namespace bondgraph
