#pragma once
// The elaborator's state, shared by elaborate.cpp (names, expressions, constants, files) and
// elaborate_statements.cpp (one handler per kind of statement). Internal to the parser.

#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <cmath>
#include <deque>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <span>
#include <unordered_map>
#include <unordered_set>

#include "bondgraph/name_index.hpp"
#include "bondgraph/suggest.hpp"
#include "elaborate.hpp"
#include "files.hpp"
#include "parse.hpp"
#include "units.hpp"

namespace bondgraph::detail {

inline constexpr std::size_t kMaxErrors = 200;  // past this the model is refused without reading on
inline constexpr int kMaxInstanceDepth = 16;
inline constexpr std::size_t kMaxLoopDepth = 16;

// Words a loop variable cannot be: they mean something else where they stand.
inline const std::set<std::string> kReservedWords = {
    "t",        "pi",       "e",     "f",    "p",      "q",       "bondgraph", "include",
    "param",    "bond",     "hint",  "output", "input", "init",   "simulate",  "submodel",
    "instance", "port",     "end",   "for",  "fixed",  "table",   "iso8608",   "delay",
    "rate",     "Se",       "Sf",    "MSe",  "MSf",    "I",       "C",         "R",
    "TF",       "MTF",      "GY",    "MGY",  "0",      "1"};

inline std::optional<double> to_double(const std::string& text) {
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size() || !std::isfinite(v))
    return std::nullopt;
  return v;
}

inline std::optional<int> to_int(const std::string& text) {
  int v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

// Whether `name` is what the pattern `m{n}` (or `a{i}b{j}`) gives for some whole numbers.
inline bool matches_pattern(std::string_view name, std::string_view pattern) {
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

// The names a submodel's body declares: its instance's own, every other name is the model's.
struct LocalNames {
  std::unordered_set<std::string> names;
  std::vector<std::string> nested_prefixes;  // "inner_" for each nested instance
  // Names written with `{EXPR}` (in a loop of the body): the word before the first '{' of each
  // ("m" for m{n}), and the whole pattern ("m{n}").
  std::unordered_set<std::string> stems;
  std::vector<std::string> patterns;

  void declare(const syntax::Template& name, bool instance) {
    if (!name.plain()) {
      stems.insert(name.text.substr(0, name.text.find('{')));
      patterns.push_back(name.text);
      return;
    }
    names.insert(name.text);
    if (instance) nested_prefixes.push_back(name.text + "_");
  }
  void declare_all(const std::vector<syntax::Statement>& body) {
    for (const syntax::Statement& st : body) {
      std::visit(
          [this](const auto& n) {
            using T = std::decay_t<decltype(n)>;
            if constexpr (std::is_same_v<T, syntax::Param> || std::is_same_v<T, syntax::Element> ||
                          std::is_same_v<T, syntax::Field> || std::is_same_v<T, syntax::Input>) {
              declare(n.name, false);
            } else if constexpr (std::is_same_v<T, syntax::Instance>) {
              declare(n.name, true);
            } else if constexpr (std::is_same_v<T, syntax::Bond>) {
              if (n.name) declare(*n.name, false);
            } else if constexpr (std::is_same_v<T, syntax::For>) {
              declare_all(n.body);
            }
          },
          st.node);
    }
  }
  [[nodiscard]] bool contains(const std::string& word) const {
    if (names.count(word) != 0) return true;
    if (std::any_of(nested_prefixes.begin(), nested_prefixes.end(), [&](const std::string& p) {
          return word.size() > p.size() && word.compare(0, p.size(), p) == 0;
        }))
      return true;
    return std::any_of(patterns.begin(), patterns.end(),
                       [&](const std::string& pattern) { return matches_pattern(word, pattern); });
  }
};

struct SubmodelDef {
  const syntax::Submodel* syntax = nullptr;
  SourceLocation location;
  std::string file;  // the file that defines it
  LocalNames locals;
};

// Where a statement is elaborated: the instance whose names it declares, the loop variables
// bound around it, the context its locations carry.
// The submodels instantiated around a statement, innermost first: a linked list, so that
// copying a scope (once per loop iteration) copies a pointer.
struct SubmodelChain {
  std::string name;
  std::shared_ptr<const SubmodelChain> outer;
};

struct Scope {
  std::string file;      // the file being read: includes and tables are relative to it
  std::string instance;  // "front" inside instance front (its outputs are front.NAME)
  std::string prefix;    // "front_"
  const LocalNames* locals = nullptr;
  std::vector<std::pair<std::string, long long>> loops;  // bound variables, innermost last
  std::vector<SourceLocation> loop_locations;
  std::shared_ptr<const Instantiation> context;
  bool* header_seen = nullptr;
  int depth = 0;                                   // instances nested around
  std::shared_ptr<const SubmodelChain> submodels;  // their submodels
};

// Thrown to stop elaborating: a budget is spent, or there are too many errors to go on.
struct Stop {};

class Elaborator {
 public:
  Elaborator(SourceManager& sources, const ParseOptions& options)
      : sources_(sources), options_(options) {}

  elaborated::Model run(StatementReader& root) {
    try {
      read_input_overrides();
      read_file(root, {});
      // --input signals the model does not define: after it, at its top level.
      for (InputOverride& o : input_overrides_) {
        if (o.used) continue;
        o.used = true;
        reading_override_ = true;
        statement(o.statement, Scope{});
        reading_override_ = false;
      }
    } catch (const Stop&) {
      // The stop is the last statement: nothing after it would be elaborated anyway.
    }
    for (const auto& [key, text] : options_.overrides) {
      elaborated::Override o{key, text, {}, Expr(0.0), 1.0, std::nullopt, {}, {}};
      if (const auto p = parse_override(key, text, o.problem)) {
        sink_ = &o.diagnostics;
        Lowered v = value(*p->value, Scope{});
        sink_ = nullptr;
        o.expression = std::move(v.expression);
        o.scale = v.scale;
        o.unit = v.unit;
        o.value_text = p->value->text;
      }
      out_.overrides.push_back(std::move(o));
    }
    return std::move(out_);
  }

 private:
  // --- diagnostics ------------------------------------------------------------------------
  void error(std::string message, SourceLocation where, std::vector<Diagnostic> notes = {}) {
    Diagnostic d{Severity::kError, std::move(message), std::move(where), std::move(notes)};
    if (sink_ != nullptr) {
      sink_->push_back(std::move(d));
      return;
    }
    out_.statements.emplace_back(
        std::make_unique<elaborated::Report>(elaborated::Report{std::move(d), false}));
    if (++errors_ > kMaxErrors) stop();
  }
  // The model is refused here: a last diagnostic that ends the checks.
  [[noreturn]] void fatal(std::string message, SourceLocation where) {
    out_.statements.emplace_back(std::make_unique<elaborated::Report>(elaborated::Report{
        {Severity::kError, std::move(message), std::move(where), {}}, true}));
    throw Stop{};
  }
  [[noreturn]] void stop() {
    out_.statements.emplace_back(
        std::make_unique<elaborated::Report>(elaborated::Report{{}, true}));
    throw Stop{};
  }
  // A close name, for the first kMaxSuggestions misses (each costs a scan of `candidates`).
  [[nodiscard]] std::optional<std::string> suggest(std::string_view name,
                                                   std::span<const std::string> candidates) {
    if (suggestions_ == kMaxSuggestions) return std::nullopt;
    ++suggestions_;
    return closest_match(name, candidates);
  }
  static constexpr std::size_t kMaxSuggestions = 50;
  std::size_t suggestions_ = 0;
  static SourceLocation in(const SourceLocation& where, const Scope& s) {
    SourceLocation at = where;
    at.context = s.context;
    return at;
  }

  // Every statement a model is made of counts against the budget, wherever it came from.
  template <typename T>
  void emit(T statement) {
    if (++statements_ > options_.limits.max_statements) {
      fatal("instances and loops expand to more than " +
                std::to_string(options_.limits.max_statements) +
                " statements; a model this large is more likely a mistake in nesting (the "
                "limit is ParseLimits::max_statements; bgsim --limit statements=N)",
            current_);
    }
    out_.statements.emplace_back(std::move(statement));
  }

  // --- names ------------------------------------------------------------------------------
  // The text of a name or string, its `{EXPR}` parts evaluated in the scope's loops.
  // Outside a loop a name's `{EXPR}` reads the parameters declared before it (`effort(C{N})`
  // after the loop that made C1 .. CN); a string's braces are only characters there.
  std::optional<std::string> text_of(const syntax::Template& t, const Scope& s, bool string) {
    if (t.plain() || (string && s.loops.empty())) return t.text;
    std::string out;
    for (const syntax::Template::Part& part : t.parts) {
      if (!part.expr) {
        out += part.text;
        continue;
      }
      if (const auto w = whole_in_loops(*part.expr, s);
          w && *w >= 0 && static_cast<double>(*w) < kLargestNameNumber) {
        out += std::to_string(*w);  // `{n}`, `{n-1}`: what constant() gives, without building it
        continue;
      }
      const std::string what = "{" + part.text + "}";
      const auto v = constant(*part.expr, s, what, in(part.location, s),
                              s.loops.empty()
                                  ? "is not a parameter declared before this line"
                                  : "is not a loop variable or a parameter declared before this "
                                    "line");
      if (!v) return std::nullopt;
      if (!(*v >= 0.0 && *v < kLargestNameNumber) || *v != std::floor(*v)) {
        error(what + " is " + format_number(*v) + "; a name takes whole numbers from 0",
              in(part.location, s));
        return std::nullopt;
      }
      out += std::to_string(static_cast<long long>(*v));
    }
    return out;
  }
  static constexpr double kLargestNameNumber = 1e15;  // one past the largest `{EXPR}` in a name
  // `{n}`, `{n - 1}`, `{2*i + 1}`: the loops' variables and whole literals added, subtracted and
  // multiplied, every value whole and far below 2^53, so that this is exactly what constant()
  // computes in floating point; nullopt for anything else (which constant() evaluates).
  static std::optional<long long> whole_in_loops(const syntax::Expr& e, const Scope& s,
                                                 int depth = 0) {
    using K = syntax::Expr::Kind;
    constexpr long long kBound = 1LL << 50;
    if (depth > 8) return std::nullopt;
    switch (e.kind) {
      case K::kNumber: {
        if (e.text.empty() || e.text.size() > 15 ||
            e.text.find_first_not_of("0123456789") != std::string::npos)
          return std::nullopt;
        return std::stoll(e.text);
      }
      case K::kName: {
        if (!e.name.plain()) return std::nullopt;
        for (auto it = s.loops.rbegin(); it != s.loops.rend(); ++it) {
          if (it->first == e.name.text) return it->second;
        }
        return std::nullopt;
      }
      case K::kNegate: {
        const auto a = whole_in_loops(e.operands[0], s, depth + 1);
        if (!a) return std::nullopt;
        return -*a;
      }
      case K::kAdd:
      case K::kSubtract:
      case K::kMultiply: {
        const auto a = whole_in_loops(e.operands[0], s, depth + 1);
        if (!a || *a <= -kBound || *a >= kBound) return std::nullopt;
        const auto b = whole_in_loops(e.operands[1], s, depth + 1);
        if (!b || *b <= -kBound || *b >= kBound) return std::nullopt;
        if (e.kind == K::kMultiply) {
          long long r = 0;
          if (__builtin_mul_overflow(*a, *b, &r) || r <= -kBound || r >= kBound)
            return std::nullopt;
          return r;
        }
        return e.kind == K::kAdd ? *a + *b : *a - *b;
      }
      default: return std::nullopt;
    }
  }
  // A name as the model knows it: an instance's own names carry its prefix.
  static std::string full(const std::string& raw, const Scope& s, const syntax::Template* written) {
    if (s.locals == nullptr || raw == "t" || raw == "pi") return raw;
    bool local = false;
    if (written != nullptr && !written->plain()) {
      local = s.locals->stems.count(written->text.substr(0, written->text.find('{'))) != 0;
    } else {
      local = s.locals->contains(raw);
    }
    return local ? s.prefix + raw : raw;
  }
  std::optional<std::string> resolve(const syntax::Template& t, const Scope& s) {
    auto raw = text_of(t, s, false);
    if (!raw) return std::nullopt;
    return dotted(*raw, s, &t);
  }
  // A name that may be a field's port, `K.a`: the field's name is resolved, the port is its own.
  static std::string dotted(const std::string& raw, const Scope& s,
                            const syntax::Template* written) {
    const std::size_t dot = raw.find('.');
    if (dot == std::string::npos) return full(raw, s, written);
    return full(raw.substr(0, dot), s, nullptr) + raw.substr(dot);
  }

  // --- expressions ------------------------------------------------------------------------
  // kLaw: e f p q are the law's variables; kEnergy: q1.. and p1.. are a field's port variables.
  enum class Mode : std::uint8_t { kValue, kLaw, kEnergy };

  Expr lower(const syntax::Expr& e, const Scope& s, Mode mode = Mode::kValue) {
    using K = syntax::Expr::Kind;
    switch (e.kind) {
      case K::kNumber: {
        const auto v = to_double(e.text);
        if (!v) {
          error("number out of range: " + e.text, in(e.location, s));
          // inf for 1e400 (0 for 1e-400), so that what reads it says "not finite", not "0".
          return std::strtod(e.text.c_str(), nullptr);
        }
        return *v;
      }
      case K::kName: {
        const auto raw = text_of(e.name, s, false);
        if (!raw) return 0.0;
        if (e.name.plain()) {
          for (auto it = s.loops.rbegin(); it != s.loops.rend(); ++it) {
            if (it->first != *raw) continue;
            const auto v = static_cast<double>(it->second);
            return v < 0.0 ? -Expr(-v) : Expr(v);
          }
        }
        if (*raw == "pi") return M_PI;  // the one built-in constant
        if (mode == Mode::kLaw && (*raw == "e" || *raw == "f" || *raw == "p" || *raw == "q"))
          return Expr::symbol(*raw);
        if (mode == Mode::kEnergy && raw->size() > 1 && (raw->front() == 'p' || raw->front() == 'q') &&
            raw->find_first_not_of("0123456789", 1) == std::string::npos)
          return Expr::symbol(*raw);
        return Expr::symbol(dotted(*raw, s, &e.name));
      }
      case K::kCall: return call(e, s, mode);
      case K::kNegate: return -lower(e.operands[0], s, mode);
      case K::kAdd: {
        Expr a = lower(e.operands[0], s, mode);
        return a + lower(e.operands[1], s, mode);
      }
      case K::kSubtract: {
        Expr a = lower(e.operands[0], s, mode);
        return a - lower(e.operands[1], s, mode);
      }
      case K::kMultiply: {
        Expr a = lower(e.operands[0], s, mode);
        return a * lower(e.operands[1], s, mode);
      }
      case K::kDivide: {
        Expr a = lower(e.operands[0], s, mode);
        return a / lower(e.operands[1], s, mode);
      }
      case K::kPower: {
        Expr a = lower(e.operands[0], s, mode);
        return pow(a, lower(e.operands[1], s, mode));
      }
    }
    return 0.0;
  }

  Expr call(const syntax::Expr& e, const Scope& s, Mode mode) {
    const std::string& fname = e.text;
    std::vector<Expr> args;
    args.reserve(e.operands.size());
    for (const syntax::Expr& a : e.operands) args.push_back(lower(a, s, mode));
    const SourceLocation at = in(e.location, s);
    // Bond-graph accessors, resolved once the graph exists: effort(x), flow(x), state(x), der(x).
    if (fname == "effort" || fname == "flow" || fname == "state" || fname == "der") {
      if (args.size() != 1 || !args[0].is_symbol() || args[0].name().starts_with('@')) {
        error(fname + "() takes one name: a bond, an element or a state", at);
        return 0.0;
      }
      return Expr::symbol("@" + fname + ":" + args[0].name() + ":" + std::to_string(at.line) +
                          ":" + std::to_string(at.column));
    }
    const auto f = function_from_name(fname);
    if (!f) {
      std::vector<std::string> names = {"effort", "flow", "state", "der"};
      for (int k = 0; k <= static_cast<int>(Function::kStep); ++k)
        names.emplace_back(function_name(static_cast<Function>(k)));
      std::string msg = "unknown function '" + fname + "'";
      if (auto m = suggest(fname, names)) msg += "; did you mean '" + *m + "'?";
      error(msg, at);
      return 0.0;
    }
    if (static_cast<int>(args.size()) != function_arity(*f)) {
      error(fname + " takes " + std::to_string(function_arity(*f)) + " argument(s), got " +
                std::to_string(args.size()),
            at);
      return 0.0;
    }
    return Expr::call(*f, std::move(args));
  }

  // A unit's scale to SI and its dimension; unknown names are reported and skipped.
  std::pair<double, Dimension> unit(const syntax::Unit& u, const Scope& s) {
    double scale = 1.0;
    Dimension dimension;
    for (const syntax::Unit::Factor& f : u.factors) {
      int power = 1;
      if (!f.power.empty()) {
        const auto p = to_int(f.power.substr(1));
        if (!p || *p > 64 || *p < -64) {
          error("unit power out of range (at most 64)", in(f.power_location, s));
          continue;
        }
        power = *p;
      }
      const auto found = units::find(f.name);
      if (!found) {
        std::vector<std::string> names = units::names();
        std::string msg = "unknown unit '" + f.name + "'";
        if (auto m = suggest(f.name, names)) msg += "; did you mean '" + *m + "'?";
        error(msg, in(f.location, s));
        continue;
      }
      const double factor = std::pow(found->scale, power);
      const Dimension d = *found->dimension.pow(power);  // |power| <= 64 of a base unit: fits
      scale = f.divide ? scale / factor : scale * factor;
      dimension = f.divide ? dimension / d : dimension * d;
    }
    return {scale, dimension};
  }

  struct Lowered {
    Expr expression;
    double scale = 1.0;
    std::optional<Dimension> unit;
  };
  Lowered value(const syntax::Value& v, const Scope& s) {
    Lowered out{lower(v.expression, s), 1.0, std::nullopt};
    if (v.unit) std::tie(out.scale, out.unit) = unit(*v.unit, s);
    return out;
  }

  // ParseLimits::max_memory_bytes, or this machine's physical memory when it is 0.
  std::uintmax_t memory_limit() const {
    if (options_.limits.max_memory_bytes != 0) return options_.limits.max_memory_bytes;
    const long pages = ::sysconf(_SC_PHYS_PAGES);
    const long page = ::sysconf(_SC_PAGE_SIZE);
    if (pages <= 0 || page <= 0) return std::numeric_limits<std::uintmax_t>::max();
    return static_cast<std::uintmax_t>(pages) * static_cast<std::uintmax_t>(page);
  }

  // --- constants: loop bounds and `{EXPR}` ------------------------------------------------
  // Loop bounds and names are whole numbers computed in floating point, where a quotient is a
  // product by a reciprocal: `j * cells / 10` at cells = 20000 and j = 3 is 6000.000000000001.
  // A value within 10⁻¹² (relative) of a whole number is that number; anything farther (n / 3
  // at n = 10) stays what it is, and is refused where a whole number is needed.
  static double snap_whole(double v) {
    const double r = std::round(v);
    return std::abs(v - r) <= 1e-12 * std::max(1.0, std::abs(r)) ? r : v;
  }
  // A parameter declared so far: its statement (in out_.statements, which never moves them)
  // and its value once declared_constant() has worked it out.
  struct Known {
    std::size_t statement;
    std::optional<double> value;
  };
  [[nodiscard]] const elaborated::Param& known_param(std::size_t k) const {
    return std::get<elaborated::Param>(out_.statements[known_[k].statement]);
  }
  [[nodiscard]] auto known_name() const {
    return [this](std::uint32_t k) -> std::string_view { return known_param(k).name; };
  }
  // Emits the parameter's statement and declares it; the first declaration of a name wins, as
  // in check().
  void declare_parameter(elaborated::Param p) {
    emit(std::move(p));
    const auto k = static_cast<std::uint32_t>(known_.size());
    known_.push_back({out_.statements.size() - 1, std::nullopt});
    if (known_index_.insert(k, known_name()) != k) known_.pop_back();
  }
  // The first declaration of the parameter `name`, or nullptr.
  [[nodiscard]] const elaborated::Param* declared(std::string_view name) const {
    const std::uint32_t k = known_index_.find(name, known_name());
    return k == name_index::kNone ? nullptr : &known_param(k);
  }
  // A parameter's value, when it and every parameter it reads are declared already.
  std::optional<double> declared_constant(const std::string& name) {
    const std::uint32_t root = known_index_.find(name, known_name());
    if (root == name_index::kNone) return std::nullopt;
    // Depth first on an explicit stack: a chain of any length takes no call stack.
    std::vector<std::pair<std::size_t, bool>> stack{{root, false}};
    std::unordered_set<std::size_t> open;
    while (!stack.empty()) {
      auto [k, expanded] = stack.back();
      Known& p = known_[k];
      const elaborated::Param& declaration = known_param(k);
      if (p.value) {
        stack.pop_back();
        continue;
      }
      if (!expanded) {
        if (!open.insert(k).second) return std::nullopt;  // a cycle: check() reports it
        stack.back().second = true;
        for (const std::string& n : declaration.expression.symbols()) {
          const std::uint32_t j = known_index_.find(n, known_name());
          if (j == name_index::kNone) return std::nullopt;
          if (!known_[j].value) stack.emplace_back(j, false);
        }
        continue;
      }
      try {
        const Expr si = declaration.scale == 1.0 ? declaration.expression
                                                 : declaration.expression * declaration.scale;
        p.value = si.evaluate([&](const std::string& n) {
          return known_[known_index_.find(n, known_name())].value.value_or(0.0);
        });
      } catch (const EvaluationError&) {
        return std::nullopt;
      }
      open.erase(k);
      stack.pop_back();
    }
    return known_[root].value;
  }
  std::optional<double> constant(const syntax::Expr& e, const Scope& s, const std::string& what,
                                 const SourceLocation& where, const std::string& unknown) {
    const std::size_t before = out_.statements.size();
    const Expr x = lower(e, s);
    if (out_.statements.size() != before) return std::nullopt;  // reported by lower()
    try {
      return snap_whole(x.evaluate([&](const std::string& name) {
        if (const auto v = declared_constant(name)) {
          out_.constant_reads.insert(name);  // the structure depends on it: it is read
          return *v;
        }
        throw EvaluationError("'" + name + "' " + unknown);
      }));
    } catch (const EvaluationError& ex) {
      error(what + ": " + ex.what(), where);
      return std::nullopt;
    }
  }
  // The value of an expression when it is known before any loop runs (numbers and the
  // parameters declared before it; not an enclosing loop's variable), found quietly.
  std::optional<double> known_constant(const syntax::Expr& e, const Scope& s) {
    std::vector<Diagnostic> quiet;
    auto* const outer = sink_;
    sink_ = &quiet;
    const Expr x = lower(e, s);
    sink_ = outer;
    if (!quiet.empty()) return std::nullopt;
    try {
      return snap_whole(x.evaluate([&](const std::string& name) {
        if (const auto v = declared_constant(name)) return *v;
        throw EvaluationError(name);
      }));
    } catch (const EvaluationError&) {
      return std::nullopt;
    }
  }
  // The fewest statements `body` expands to, counting loops inside it whose bounds are known
  // now: a nest of loops is refused before it runs, not after it has filled the budget.
  // Saturates at `cap`.
  std::size_t fewest_statements(const std::vector<syntax::Statement>& body, const Scope& s,
                                std::size_t cap, int depth = 0);
  // A --set of the parameter `name`, read now so that loops' bounds follow it (check() applies
  // it again, reporting its mistakes).
  std::optional<Lowered> early_override(const std::string& name) {
    std::optional<Lowered> found;
    for (const auto& [key, text] : options_.overrides) {  // the last one wins
      if (key != name) continue;
      std::string problem;
      const auto p = parse_override(key, text, problem);
      if (!p) continue;
      std::vector<Diagnostic> quiet;
      sink_ = &quiet;
      Lowered v = value(*p->value, Scope{});
      sink_ = nullptr;
      if (quiet.empty()) found = std::move(v);
    }
    return found;
  }

  // --- --input NAME=EXPR ------------------------------------------------------------------
  struct InputOverride {
    std::string name;
    syntax::Statement statement;  // an Input, read as the line "input NAME = EXPR"
    bool used = false;
  };
  // Each --input as its own one-line source ("--input NAME"), so that its mistakes are located
  // and shown with a caret; the last of a name wins.
  void read_input_overrides() {
    for (const auto& [key, text] : options_.inputs) {
      const std::string& name = key;  // a structured binding cannot be captured (C++20, clang 14)
      const std::string file = "--input " + name;
      if (text.find_first_of("\r\n") != std::string::npos) {
        error("--input " + name + ": the expression is one line", {});
        continue;
      }
      const std::string line = "input " + name + " = " + text;
      sources_.add(file, line);
      syntax::Statement st = parse_input_override(line, file);
      if (std::holds_alternative<syntax::Broken>(st.node)) {
        statement(st, Scope{});  // reports it
        continue;
      }
      const auto it = std::find_if(input_overrides_.begin(), input_overrides_.end(),
                                   [&](const InputOverride& o) { return o.name == name; });
      if (it != input_overrides_.end()) {
        it->statement = std::move(st);
      } else {
        input_overrides_.push_back({name, std::move(st), false});
      }
    }
  }
  // The --input that takes the place of the model's `input NAME` (its full name), once.
  InputOverride* input_override(const std::string& name) {
    for (InputOverride& o : input_overrides_)
      if (!o.used && o.name == name) return &o;
    return nullptr;
  }

  // --- files ------------------------------------------------------------------------------
  // A file's statements as the reader gives them: each elaborated, then dropped, except the
  // blocks (submodels are kept for their instances, and the syntax errors of a body already
  // reported are known by their statements' addresses).
  void read_file(StatementReader& file, const SourceLocation& included_at) {
    files_read_.emplace(std::filesystem::path(file.name()).lexically_normal().string(),
                        included_at);
    include_stack_.push_back(file.name());
    bool header_seen = false;
    Scope top;
    top.file = file.name();
    top.header_seen = &header_seen;
    while (std::optional<syntax::Statement> st = file.next()) {
      if (std::holds_alternative<syntax::Submodel>(st->node) ||
          std::holds_alternative<syntax::For>(st->node)) {
        kept_.push_back(std::move(*st));
        statement(kept_.back(), top);
      } else {
        statement(*st, top);
        // The next statement may take this one's address: it is not the same statement.
        reported_.erase(&*st);
      }
    }
    include_stack_.pop_back();
    if (const std::optional<Diagnostic>& d = file.not_a_model())
      error(d->message, d->location, d->notes);
  }

  void include(const syntax::Statement& st, const syntax::Include& inc, const Scope& s) {
    const SourceLocation at = in(inc.path_location, s);
    const std::string rel = inc.path.text;
    const std::filesystem::path path = std::filesystem::path(s.file).parent_path() / rel;
    const std::string key = path.lexically_normal().string();
    for (const std::string& open : include_stack_) {
      if (std::filesystem::path(open).lexically_normal().string() == key) {
        std::string chain;
        for (const std::string& f : include_stack_) chain += f + " -> ";
        error("include cycle: " + chain + key, at);
        return;
      }
    }
    if (const auto read = files_read_.find(key); read != files_read_.end()) {
      if (inc.import) return;  // read already: import reads a file once
      // Everything a file defines has a name: reading it again would define each twice.
      std::vector<Diagnostic> notes;
      if (read->second.known())
        notes.push_back({Severity::kNote, "'" + key + "' is read here", read->second, {}});
      error("'" + key +
                "' is read already; 'include' reads a file each time, 'import' once: import a "
                "file that several others share",
            at, std::move(notes));
      return;
    }
    if (include_stack_.size() >= options_.limits.max_include_depth) {
      error("cannot include '" + key + "': includes nested more than " +
                std::to_string(options_.limits.max_include_depth) +
                " deep (ParseLimits::max_include_depth, --limit include-depth=N)",
            at);
      return;
    }
    FileText file = read_bounded(path, options_.limits.max_include_bytes);
    if (!file.refusal.empty()) {
      error("cannot include '" + key + "': " + file.refusal +
                (file.too_large ? " (ParseLimits::max_include_bytes, --limit include-bytes=N)"
                                : ""),
            at);
      return;
    }
    sources_.add(key, std::move(file.text));
    StatementReader reader(*sources_.text(key), key);
    read_file(reader, in(st.location, s));
  }

  // --- statements -------------------------------------------------------------------------
  void walk(const std::vector<syntax::Statement>& body, const Scope& s) {
    for (const syntax::Statement& st : body) statement(st, s);
  }

  // The syntax errors of a block's body, once, where the block is defined or first read.
  void report_broken(const std::vector<syntax::Statement>& body, const Scope& s) {
    for (const syntax::Statement& st : body) {
      if (const auto* b = std::get_if<syntax::Broken>(&st.node)) {
        if (reported_.insert(&st).second) {
          Diagnostic d = b->diagnostic;
          d.location.context = s.context;
          error(std::move(d.message), std::move(d.location), std::move(d.notes));
        }
      } else if (const auto* f = std::get_if<syntax::For>(&st.node)) {
        report_broken(f->body, s);
      } else if (const auto* sub = std::get_if<syntax::Submodel>(&st.node)) {
        report_broken(sub->body, s);
      }
    }
  }

  void statement(const syntax::Statement& st, const Scope& s) {
    current_ = in(st.location, s);
    std::visit([&](const auto& node) { this->on(st, node, s); }, st.node);
  }

  void on(const syntax::Statement& st, const syntax::Broken& b, const Scope& s);
  void on(const syntax::Statement& st, const syntax::Header& h, const Scope& s);
  void on(const syntax::Statement& st, const syntax::Include& inc, const Scope& s);
  void on(const syntax::Statement& /*st*/, const syntax::Param& p, const Scope& s);
  void on(const syntax::Statement& /*st*/, const syntax::Element& e, const Scope& s);
  void on(const syntax::Statement& st, const syntax::Field& f, const Scope& s);
  void on(const syntax::Statement& /*st*/, const syntax::Bond& b, const Scope& s);
  void on(const syntax::Statement& /*st*/, const syntax::Hint& h, const Scope& s);
  void on(const syntax::Statement& /*st*/, const syntax::Output& o, const Scope& s);
  void on(const syntax::Statement& /*st*/, const syntax::Init& i, const Scope& s);
  void on(const syntax::Statement& /*st*/, const syntax::Input& i, const Scope& s);
  void on(const syntax::Statement& /*st*/, const syntax::Simulate& sim, const Scope& s);
  void on(const syntax::Statement& st, const syntax::Submodel& sub, const Scope& s);
  void on(const syntax::Statement& st, const syntax::For& loop, const Scope& s);
  void on(const syntax::Statement& st, const syntax::Instance& inst, const Scope& s);
  void on(const syntax::Statement& st, const syntax::Port& port, const Scope& s);
  static std::string submodel_of(const Scope& s);

  SourceManager& sources_;
  const ParseOptions& options_;
  elaborated::Model out_;
  std::vector<Diagnostic>* sink_ = nullptr;  // set: diagnostics go here, not into the model
  std::size_t errors_ = 0;
  std::size_t statements_ = 0;
  SourceLocation current_;  // the statement being elaborated
  std::deque<syntax::Statement> kept_;  // the files' blocks, which submodels point into
  std::map<std::string, SubmodelDef> submodels_;
  std::vector<std::string> include_stack_;
  std::unordered_map<std::string, SourceLocation> files_read_;
  std::set<const syntax::Statement*> reported_;
  std::vector<Known> known_;
  name_index::NameIndex known_index_;
  std::deque<InputOverride> input_overrides_;  // a deque: statements point into it
  bool reading_override_ = false;              // elaborating an --input's statement
};

}  // namespace bondgraph::detail
