#include "elaborate.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <deque>
#include <filesystem>
#include <fstream>
#include <set>
#include <span>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include "bondgraph/suggest.hpp"
#include "parse.hpp"
#include "units.hpp"

namespace bondgraph {

namespace {

constexpr std::uintmax_t kMaxFileBytes = 64ULL << 20;  // a model larger than this is not a model
constexpr std::size_t kMaxIncludeDepth = 64;
constexpr std::size_t kMaxErrors = 200;  // past this the model is refused without reading on
constexpr int kMaxInstanceDepth = 16;
constexpr std::size_t kMaxLoopDepth = 16;

// Words a loop variable cannot be: they mean something else where they stand.
const std::set<std::string> kReservedWords = {
    "t",        "pi",       "e",     "f",    "p",      "q",       "bondgraph", "include",
    "param",    "bond",     "hint",  "output", "input", "init",   "simulate",  "submodel",
    "instance", "port",     "end",   "for",  "fixed",  "table",   "iso8608",   "delay",
    "rate",     "Se",       "Sf",    "MSe",  "MSf",    "I",       "C",         "R",
    "TF",       "MTF",      "GY",    "MGY",  "0",      "1"};

std::optional<double> to_double(const std::string& text) {
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size() || !std::isfinite(v))
    return std::nullopt;
  return v;
}

std::optional<int> to_int(const std::string& text) {
  int v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size()) return std::nullopt;
  return v;
}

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
                          std::is_same_v<T, syntax::Input>) {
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
struct Scope {
  std::string file;      // the file being read: includes and tables are relative to it
  std::string instance;  // "front" inside instance front (its outputs are front.NAME)
  std::string prefix;    // "front_"
  const LocalNames* locals = nullptr;
  std::vector<std::pair<std::string, long long>> loops;  // bound variables, innermost last
  std::vector<SourceLocation> loop_locations;
  std::shared_ptr<const Instantiation> context;
  bool* header_seen = nullptr;
  int depth = 0;  // instances nested around
};

// Thrown to stop elaborating: a budget is spent, or there are too many errors to go on.
struct Stop {};

class Elaborator {
 public:
  Elaborator(SourceManager& sources, const ParseOptions& options)
      : sources_(sources), options_(options) {}

  elaborated::Model run(const syntax::File& root) {
    try {
      read_file(root, {});
    } catch (const Stop&) {
      // The stop is the last statement: nothing after it would be elaborated anyway.
    }
    for (const auto& [key, text] : options_.overrides) {
      elaborated::Override o{key, text, {}, Expr(0.0), 1.0, std::nullopt, {}, {}};
      if (const auto p = parse_override(key, text, o.problem)) {
        sink_ = &o.diagnostics;
        Lowered v = value(p->value, Scope{});
        sink_ = nullptr;
        o.expression = std::move(v.expression);
        o.scale = v.scale;
        o.unit = v.unit;
        o.value_text = p->value.text;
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
  [[nodiscard]] std::optional<std::string> suggest(std::string_view name,
                                                   std::span<const std::string> candidates) const {
    return closest_match(name, candidates);
  }
  static SourceLocation in(const SourceLocation& where, const Scope& s) {
    SourceLocation at = where;
    at.context = s.context;
    return at;
  }

  // Every statement a model is made of counts against the budget, wherever it came from.
  template <typename T>
  void emit(T statement) {
    if (++statements_ > options_.limits.max_statements) {
      if (!budget_reported_) {
        budget_reported_ = true;
        fatal("instances and loops expand to more than " +
                  std::to_string(options_.limits.max_statements) +
                  " statements; a model this large is more likely a mistake in nesting (the "
                  "limit is ParseLimits::max_statements)",
              current_);
      }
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
      const std::string what = "{" + part.text + "}";
      const auto v = constant(*part.expr, s, what, in(part.location, s),
                              s.loops.empty()
                                  ? "is not a parameter declared before this line"
                                  : "is not a loop variable or a parameter declared before this "
                                    "line");
      if (!v) return std::nullopt;
      if (!(*v >= 0.0 && *v < 1e15) || *v != std::floor(*v)) {
        error(what + " is " + format_number(*v) + "; a name takes whole numbers from 0",
              in(part.location, s));
        return std::nullopt;
      }
      out += std::to_string(static_cast<long long>(*v));
    }
    return out;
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
    return full(*raw, s, &t);
  }

  // --- expressions ------------------------------------------------------------------------
  enum class Mode : std::uint8_t { kValue, kLaw };

  Expr lower(const syntax::Expr& e, const Scope& s, Mode mode = Mode::kValue) {
    using K = syntax::Expr::Kind;
    switch (e.kind) {
      case K::kNumber: {
        const auto v = to_double(e.text);
        if (!v) {
          error("number out of range: " + e.text, in(e.location, s));
          return 0.0;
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
        return Expr::symbol(full(*raw, s, &e.name));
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

  // --- constants: loop bounds and `{EXPR}` ------------------------------------------------
  struct Known {
    Expr expression;  // in SI
    std::optional<double> value;
  };
  void declare_parameter(const std::string& name, const Expr& expression) {
    if (known_index_.count(name) != 0) return;  // the first declaration wins, as in check()
    known_index_.emplace(name, known_.size());
    known_.push_back({expression, std::nullopt});
  }
  // A parameter's value, when it and every parameter it reads are declared already.
  std::optional<double> declared_constant(const std::string& name) {
    const auto it = known_index_.find(name);
    if (it == known_index_.end()) return std::nullopt;
    // Depth first on an explicit stack: a chain of any length takes no call stack.
    std::vector<std::pair<std::size_t, bool>> stack{{it->second, false}};
    std::unordered_set<std::size_t> open;
    while (!stack.empty()) {
      auto [k, expanded] = stack.back();
      Known& p = known_[k];
      if (p.value) {
        stack.pop_back();
        continue;
      }
      if (!expanded) {
        if (!open.insert(k).second) return std::nullopt;  // a cycle: check() reports it
        stack.back().second = true;
        for (const std::string& n : p.expression.symbols()) {
          const auto j = known_index_.find(n);
          if (j == known_index_.end()) return std::nullopt;
          if (!known_[j->second].value) stack.emplace_back(j->second, false);
        }
        continue;
      }
      try {
        p.value = p.expression.evaluate([&](const std::string& n) {
          return known_[known_index_.at(n)].value.value_or(0.0);
        });
      } catch (const EvaluationError&) {
        return std::nullopt;
      }
      open.erase(k);
      stack.pop_back();
    }
    return known_[it->second].value;
  }
  std::optional<double> constant(const syntax::Expr& e, const Scope& s, const std::string& what,
                                 const SourceLocation& where, const std::string& unknown) {
    const std::size_t before = out_.statements.size();
    const Expr x = lower(e, s);
    if (out_.statements.size() != before) return std::nullopt;  // reported by lower()
    try {
      return x.evaluate([&](const std::string& name) {
        if (const auto v = declared_constant(name)) return *v;
        throw EvaluationError("'" + name + "' " + unknown);
      });
    } catch (const EvaluationError& ex) {
      error(what + ": " + ex.what(), where);
      return std::nullopt;
    }
  }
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
      Lowered v = value(p->value, Scope{});
      sink_ = nullptr;
      if (quiet.empty()) found = std::move(v);
    }
    return found;
  }

  // --- files ------------------------------------------------------------------------------
  void read_file(const syntax::File& file, const SourceLocation& included_at) {
    files_read_.emplace(std::filesystem::path(file.name).lexically_normal().string(),
                        included_at);
    if (file.not_a_model) {
      error(file.not_a_model->message, file.not_a_model->location, file.not_a_model->notes);
      return;
    }
    include_stack_.push_back(file.name);
    bool header_seen = false;
    Scope top;
    top.file = file.name;
    top.header_seen = &header_seen;
    walk(file.statements, top);
    include_stack_.pop_back();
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
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      error("cannot include '" + key + "': not a regular file", at);
      return;
    }
    if (std::filesystem::file_size(path, ec) > kMaxFileBytes ||
        include_stack_.size() >= kMaxIncludeDepth) {
      error("cannot include '" + key + "': larger than 64 MiB or nested more than 64 deep", at);
      return;
    }
    std::ifstream stream(path, std::ios::binary);
    if (!stream) {
      error("cannot open included file '" + key + "'", at);
      return;
    }
    std::stringstream buffer;
    buffer << stream.rdbuf();
    std::string text = buffer.str();
    sources_.add(key, text);
    files_.push_back(parse_text(text, key));
    read_file(files_.back(), in(st.location, s));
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

  void on(const syntax::Statement& st, const syntax::Broken& b, const Scope& s) {
    if (!reported_.insert(&st).second) return;
    Diagnostic d = b.diagnostic;
    d.location.context = s.context;
    error(std::move(d.message), std::move(d.location), std::move(d.notes));
  }

  void on(const syntax::Statement& st, const syntax::Header& h, const Scope& s) {
    const int v = to_int(h.version).value_or(-1);
    if (*s.header_seen) {
      error("a second format line", in(st.location, s));
    } else if (v != kFormatVersion) {
      error("unsupported format version " + h.version + "; this bgsim reads version " +
                std::to_string(kFormatVersion),
            in(h.version_location, s));
    }
    *s.header_seen = true;
    out_.version = v;
  }

  void on(const syntax::Statement& st, const syntax::Include& inc, const Scope& s) {
    include(st, inc, s);
  }

  void on(const syntax::Statement& /*st*/, const syntax::Param& p, const Scope& s) {
    const auto name = resolve(p.name, s);
    Lowered v = value(p.value, s);
    if (!name) return;
    if (*name == "pi") {
      error("'pi' is a built-in constant and cannot be redefined", in(p.name.location, s));
      return;
    }
    if (auto o = early_override(*name)) {  // the value of the --set, in the declared unit
      v.expression = std::move(o->expression);
      v.scale = o->scale;
    }
    declare_parameter(*name, v.scale == 1.0 ? v.expression : v.expression * v.scale);
    parameter_locations_.emplace(*name, in(p.name.location, s));
    emit(elaborated::Param{*name, std::move(v.expression), v.scale, in(p.name.location, s),
                           v.unit});
  }

  void on(const syntax::Statement& /*st*/, const syntax::Element& e, const Scope& s) {
    elaborated::Element d;
    d.kind = *kind_from_name(e.kind);
    const auto name = resolve(e.name, s);
    if (!name) return;
    d.name = *name;
    d.location = in(e.name.location, s);
    if (e.value) {
      Lowered v = value(*e.value, s);
      d.value = v.scale == 1.0 ? v.expression : v.expression * v.scale;
      d.unit = v.unit;
    } else if (e.law) {
      d.law_var = e.law_variable;
      d.law = lower(*e.law, s, Mode::kLaw);
    }
    emit(std::move(d));
  }

  void on(const syntax::Statement& /*st*/, const syntax::Bond& b, const Scope& s) {
    std::string bond_name;
    if (b.name) {
      const auto n = resolve(*b.name, s);
      if (!n) return;
      bond_name = *n;
    }
    std::vector<elaborated::Endpoint> ends;
    for (const syntax::Endpoint& ep : b.ends) {
      const auto element = resolve(ep.element, s);
      std::optional<std::string> port = std::string();
      if (ep.port) port = text_of(*ep.port, s, false);
      if (!element || !port) return;
      ends.push_back({*element, *port, in(ep.location, s)});
    }
    bool any_stroke = false;
    for (std::size_t k = 0; k + 1 < ends.size(); ++k) {
      elaborated::Bond bd;
      bd.tail = ends[k];
      bd.head = ends[k + 1];
      bd.location = bd.tail.location;
      const std::string& link = b.links[k];
      if (link != "->") {
        bd.hint.strength = b.fixed ? HintStrength::kFixed : HintStrength::kPreferred;
        // ->| puts the causal stroke at the head: the head receives the effort, the tail sets it.
        bd.hint.sets_effort = link == "->|";
        any_stroke = true;
      }
      if (!bond_name.empty() && ends.size() == 2) bd.name = bond_name;
      emit(std::move(bd));
    }
    if (b.fixed && !any_stroke) {
      error("'fixed' needs a causal stroke on the bond: write 'a ->| b' or 'a |-> b'",
            in(b.fixed_location, s));
    }
    if (!bond_name.empty() && ends.size() != 2) {
      error("a bond name names one bond; this chain has " + std::to_string(ends.size() - 1),
            in(b.name_location, s));
    }
  }

  void on(const syntax::Statement& /*st*/, const syntax::Hint& h, const Scope& s) {
    const auto element = resolve(h.element, s);
    if (!element) return;
    elaborated::Hint out{*element, h.causality, HintStrength::kPreferred, in(h.element.location, s)};
    if (h.strength == "fixed") out.strength = HintStrength::kFixed;
    if (h.strength == "indifferent") out.strength = HintStrength::kIndifferent;
    emit(std::move(out));
  }

  void on(const syntax::Statement& /*st*/, const syntax::Output& o, const Scope& s) {
    auto name = resolve(o.name, s);
    if (!name) return;
    // Outputs of an instance are named INSTANCE.NAME.
    if (!s.instance.empty()) name = s.instance + "." + *name;
    Expr e = lower(o.expression, s);
    emit(elaborated::Output{std::move(*name), std::move(e), in(o.name.location, s)});
  }

  void on(const syntax::Statement& /*st*/, const syntax::Init& i, const Scope& s) {
    const auto name = resolve(i.name, s);
    Lowered v = value(i.value, s);
    if (!name) return;
    emit(elaborated::Init{*name, v.expression * v.scale, in(i.name.location, s), v.unit});
  }

  void on(const syntax::Statement& /*st*/, const syntax::Input& i, const Scope& s) {
    const auto name = resolve(i.name, s);
    if (!name) return;
    auto in_ = std::make_unique<elaborated::Input>();
    elaborated::Input& sig = *in_;
    sig.name = *name;
    sig.location = in(i.name.location, s);
    sig.call_location = in(i.call_location, s);
    if (i.unit) {
      std::tie(sig.unit_scale, sig.unit_dimension) = unit(*i.unit, s);
      sig.has_unit = true;
      sig.unit_location = in(i.unit->location, s);
    }
    const auto setting = [&](const syntax::Setting& st) {
      elaborated::Setting out;
      out.name = st.key;
      out.location = in(st.location, s);
      if (st.quoted) {
        const auto text = text_of(*st.quoted, s, true);
        out.text = "\"" + text.value_or(st.quoted->text) + "\"";
        out.quoted = true;
      } else {
        Lowered v = value(*st.value, s);
        out.expression = std::move(v.expression);
        out.scale = v.scale;
        out.unit = v.unit;
        out.text = st.value->text;
      }
      return out;
    };
    switch (i.form) {
      case syntax::Input::Form::kRoad:
        sig.form = elaborated::Input::Form::kRoad;
        for (const syntax::Setting& st : i.settings) sig.settings.push_back(setting(st));
        break;
      case syntax::Input::Form::kTable: {
        sig.form = elaborated::Input::Form::kTable;
        const auto file = text_of(i.table_file, s, true);
        if (!file) return;
        sig.table_file = *file;
        sig.file_location = in(i.table_file.location, s);
        sig.table_path =
            (std::filesystem::path(s.file).parent_path() / *file).lexically_normal().string();
        for (const syntax::Setting& st : i.settings) sig.settings.push_back(setting(st));
        break;
      }
      case syntax::Input::Form::kExpression: {
        const syntax::Expr& e = i.expression;
        if (e.kind == syntax::Expr::Kind::kCall && (e.text == "delay" || e.text == "rate")) {
          sig.form = e.text == "delay" ? elaborated::Input::Form::kDelay
                                       : elaborated::Input::Form::kRate;
          sig.call_location = in(e.location, s);
          for (const syntax::Expr& a : e.operands) {
            sig.arguments.push_back(lower(a, s));
            sig.argument_locations.push_back(in(a.location, s));
          }
        } else {
          sig.expression = lower(e, s);
        }
        break;
      }
    }
    emit(std::move(in_));
  }

  void on(const syntax::Statement& /*st*/, const syntax::Simulate& sim, const Scope& s) {
    auto out = std::make_unique<elaborated::Simulate>();
    for (const syntax::Setting& st : sim.settings) {
      elaborated::Setting sd;
      sd.name = st.key;
      sd.location = in(st.key_location, s);
      sd.text = st.value->text;
      Lowered v = value(*st.value, s);
      sd.expression = std::move(v.expression);
      sd.scale = v.scale;
      sd.unit = v.unit;
      out->settings.push_back(std::move(sd));
    }
    emit(std::move(out));
  }

  void on(const syntax::Statement& st, const syntax::Submodel& sub, const Scope& s) {
    if (sub.name.empty()) return;  // a header that does not parse, reported: never defined
    const SourceLocation where = in(st.location, s);
    if (!sub.closed) {
      error("submodel '" + sub.name + "' has no 'end'", where);
      return;
    }
    report_broken(sub.body, s);
    if (const auto it = submodels_.find(sub.name); it != submodels_.end()) {
      error("duplicate submodel '" + sub.name + "'", where,
            {{Severity::kNote, "'" + sub.name + "' first defined here", it->second.location, {}}});
    }
    SubmodelDef def{&sub, where, s.file, {}};
    for (const auto& p : sub.parameters) def.locals.names.insert(p.name);
    def.locals.declare_all(sub.body);
    submodels_[sub.name] = std::move(def);
  }

  void on(const syntax::Statement& st, const syntax::For& loop, const Scope& s) {
    if (loop.variable.empty()) return;  // a header that does not parse, reported
    const SourceLocation where = in(st.location, s);
    if (!loop.closed) {
      error("for loop '" + loop.variable + "' has no 'end'", where);
      return;
    }
    const std::string& var = loop.variable;
    {
      std::vector<Diagnostic> notes;
      std::string problem;
      if (kReservedWords.count(var) != 0) {
        problem = "'" + var + "' is a word of the language";
      } else if (const auto p = parameter_locations_.find(var); p != parameter_locations_.end()) {
        problem = "'" + var + "' is a parameter";
        notes.push_back({Severity::kNote, "'" + var + "' is declared here", p->second, {}});
      } else {
        for (std::size_t k = 0; k < s.loops.size(); ++k) {
          if (s.loops[k].first != var) continue;
          problem = "'" + var + "' is the variable of an enclosing loop";
          notes.push_back({Severity::kNote, "the enclosing loop", s.loop_locations[k], {}});
        }
      }
      if (!problem.empty()) {
        error("loop variable '" + var + "': " + problem + "; choose another name",
              in(loop.variable_location, s), std::move(notes));
        return;
      }
    }
    report_broken(loop.body, s);
    if (s.loops.size() >= kMaxLoopDepth) {
      error("for loops nested more than 16 deep", where);
      return;
    }
    const std::string what = "for " + var;
    const std::string unknown = "is not a parameter declared before this line";
    const auto first =
        constant(loop.first, s, what, in(loop.first.location, s), unknown);
    const auto last = constant(loop.last, s, what, in(loop.last.location, s), unknown);
    if (!first || !last) return;
    for (const auto& [bound, at] :
         {std::pair{*first, loop.first.location}, {*last, loop.last.location}}) {
      if (bound != std::floor(bound) || std::abs(bound) > 1e9) {
        error(what + ": the bound " + format_number(bound) +
                  (std::abs(bound) > 1e9 ? " is out of range (at most 10^9 in size)"
                                         : " is not a whole number"),
              in(at, s));
        return;
      }
    }
    const auto from = static_cast<long long>(*first);
    const auto to = static_cast<long long>(*last);
    if (to < from) return;  // an empty range: no iteration
    const auto count = static_cast<std::size_t>(to - from + 1);
    const std::size_t per_iteration = std::max<std::size_t>(loop.body.size(), 1);
    const std::size_t budget = options_.limits.max_statements;
    if (count > budget / per_iteration || statements_ + count * per_iteration > budget) {
      fatal(what + " = " + std::to_string(from) + " .. " + std::to_string(to) + ": " +
                std::to_string(count) + " iterations of " + std::to_string(loop.body.size()) +
                " statements are more than the " + std::to_string(budget) +
                " statements a model may expand to (the limit is ParseLimits::max_statements)",
            where);
    }
    Scope iteration = s;
    iteration.loops.emplace_back(var, 0);
    iteration.loop_locations.push_back(where);
    for (long long v = from; v <= to; ++v) {
      iteration.loops.back().second = v;
      iteration.context = std::make_shared<const Instantiation>(
          Instantiation{"in iteration " + var + " = " + std::to_string(v), where});
      walk(loop.body, iteration);
    }
  }

  void on(const syntax::Statement& st, const syntax::Instance& inst, const Scope& s) {
    const SourceLocation where = in(st.location, s);
    const auto name = resolve(inst.name, s);
    if (!name) return;
    const auto it = submodels_.find(inst.submodel);
    if (it == submodels_.end()) {
      std::vector<std::string> names;
      for (const auto& [n, unused] : submodels_) names.push_back(n);
      std::string msg = "unknown submodel '" + inst.submodel + "'";
      if (auto m = suggest(inst.submodel, names)) msg += "; did you mean '" + *m + "'?";
      error(msg + " (submodels are defined before use: submodel NAME(...) ... end)", where);
      return;
    }
    if (s.depth >= kMaxInstanceDepth) {
      error("instance '" + *name + "': submodels nested more than 16 deep (does '" +
                inst.submodel + "' contain itself?)",
            where);
      return;
    }
    if (auto [prev, fresh] = out_.instances.emplace(*name, where); !fresh) {
      error("duplicate instance '" + *name + "'", where,
            {{Severity::kNote, "'" + *name + "' first defined here", prev->second, {}}});
      return;
    }
    if (out_.instances.size() > options_.limits.max_instances) {
      fatal("instances and loops expand to more than " +
                std::to_string(options_.limits.max_instances) +
                " instances; a model this large is more likely a mistake in nesting (the limit "
                "is ParseLimits::max_instances)",
            where);
    }
    const SubmodelDef& sub = it->second;
    const std::string& sub_name = inst.submodel;
    std::map<std::string, const syntax::Instance::Argument*> args;
    std::vector<std::string> known;
    for (const auto& p : sub.syntax->parameters) known.push_back(p.name);
    for (const syntax::Instance::Argument& a : inst.arguments) {
      if (std::find(known.begin(), known.end(), a.name) == known.end()) {
        std::string msg = "instance '" + *name + "': submodel '" + sub_name +
                          "' has no parameter '" + a.name + "'";
        if (auto m = suggest(a.name, known)) msg += "; did you mean '" + *m + "'?";
        error(msg, where,
              {{Severity::kNote, "'" + sub_name + "' is defined here", sub.location, {}}});
        continue;
      }
      args[a.name] = &a;
    }
    bool header = true;
    Scope body;
    body.file = sub.file;
    body.instance = *name;
    body.prefix = *name + "_";
    body.locals = &sub.locals;
    body.header_seen = &header;
    body.depth = s.depth + 1;
    body.context = std::make_shared<const Instantiation>(
        Instantiation{"in instance '" + *name + "' of submodel '" + sub_name + "'", where});
    // The parameters: arguments are read where the instance stands, defaults in the submodel.
    for (const auto& p : sub.syntax->parameters) {
      const auto a = args.find(p.name);
      if (a == args.end() && !p.fallback) {
        error("instance '" + *name + "': submodel '" + sub_name + "' needs the parameter '" +
                  p.name + "'",
              where, {{Severity::kNote, "'" + sub_name + "' is defined here", sub.location, {}}});
        continue;
      }
      const std::string full_name = body.prefix + p.name;
      Lowered v = a != args.end() ? value(a->second->value, s) : value(*p.fallback, body);
      const SourceLocation at =
          a != args.end() ? in(a->second->location, s) : in(p.location, body);
      if (auto o = early_override(full_name)) {
        v.expression = std::move(o->expression);
        v.scale = o->scale;
      }
      declare_parameter(full_name, v.scale == 1.0 ? v.expression : v.expression * v.scale);
      parameter_locations_.emplace(full_name, at);
      emit(elaborated::Param{full_name, std::move(v.expression), v.scale, at, v.unit});
    }
    walk(sub.syntax->body, body);
  }

  void on(const syntax::Statement& st, const syntax::Port& port, const Scope& s) {
    if (s.locals == nullptr) {
      error("'port' names the ports of a submodel, in its body", in(st.location, s));
      return;
    }
    for (const syntax::Template& t : port.names) {
      const auto raw = text_of(t, s, false);
      if (!raw) continue;
      if (!s.locals->contains(*raw)) {
        error("submodel '" + submodel_of(s) + "': port '" + *raw + "' is not one of its elements",
              in(t.location, s));
        continue;
      }
      out_.instance_ports[s.instance][*raw] = s.prefix + *raw;
    }
  }
  // The name of the submodel an instance scope instantiates (from its context's description).
  static std::string submodel_of(const Scope& s) {
    const Instantiation* c = s.context.get();
    while (c != nullptr && c->description.rfind("in instance ", 0) != 0)
      c = c->location.context.get();
    if (c == nullptr) return {};
    const std::string& d = c->description;
    const std::size_t open = d.rfind(" '");
    return d.substr(open + 2, d.size() - open - 3);
  }

  SourceManager& sources_;
  const ParseOptions& options_;
  elaborated::Model out_;
  std::vector<Diagnostic>* sink_ = nullptr;  // set: diagnostics go here, not into the model
  std::size_t errors_ = 0;
  std::size_t statements_ = 0;
  bool budget_reported_ = false;
  SourceLocation current_;  // the statement being elaborated
  std::deque<syntax::File> files_;  // the included files' trees, which submodels point into
  std::map<std::string, SubmodelDef> submodels_;
  std::vector<std::string> include_stack_;
  std::unordered_map<std::string, SourceLocation> files_read_;
  std::set<const syntax::Statement*> reported_;
  std::vector<Known> known_;
  std::unordered_map<std::string, std::size_t> known_index_;
  std::unordered_map<std::string, SourceLocation> parameter_locations_;
};

}  // namespace

elaborated::Model elaborate(const syntax::File& root, SourceManager& sources,
                            const ParseOptions& options) {
  return Elaborator(sources, options).run(root);
}

}  // namespace bondgraph
