#include "bondgraph/export.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <iterator>
#include <map>
#include <memory>
#include <optional>
#include <ostream>
#include <set>
#include <sstream>
#include <string_view>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include "equation_data.hpp"
#include "simple_factor.hpp"

namespace bondgraph {

namespace {

// Words an exported name must not be: keywords of C (to C23) and C++ (a C++ program includes the
// header), macros of the headers the C includes, and keywords of Octave/MATLAB. Sorted.
constexpr std::string_view kReservedWords[] = {"EOF",
                                               "HUGE_VAL",
                                               "INFINITY",
                                               "NAN",
                                               "NULL",
                                               "_Alignas",
                                               "_Alignof",
                                               "_Atomic",
                                               "_BitInt",
                                               "_Bool",
                                               "_Complex",
                                               "_Decimal128",
                                               "_Decimal32",
                                               "_Decimal64",
                                               "_Generic",
                                               "_Imaginary",
                                               "_Noreturn",
                                               "_Pragma",
                                               "_Static_assert",
                                               "_Thread_local",
                                               "__FILE__",
                                               "__LINE__",
                                               "alignas",
                                               "alignof",
                                               "and",
                                               "and_eq",
                                               "asm",
                                               "auto",
                                               "bitand",
                                               "bitor",
                                               "bool",
                                               "break",
                                               "case",
                                               "catch",
                                               "char",
                                               "char16_t",
                                               "char32_t",
                                               "char8_t",
                                               "class",
                                               "classdef",
                                               "co_await",
                                               "co_return",
                                               "co_yield",
                                               "compl",
                                               "concept",
                                               "const",
                                               "const_cast",
                                               "consteval",
                                               "constexpr",
                                               "constinit",
                                               "continue",
                                               "decltype",
                                               "default",
                                               "delete",
                                               "do",
                                               "double",
                                               "dynamic_cast",
                                               "else",
                                               "elseif",
                                               "end",
                                               "end_try_catch",
                                               "end_unwind_protect",
                                               "endclassdef",
                                               "endenumeration",
                                               "endevents",
                                               "endfor",
                                               "endfunction",
                                               "endif",
                                               "endmethods",
                                               "endparfor",
                                               "endproperties",
                                               "endswitch",
                                               "endwhile",
                                               "enum",
                                               "enumeration",
                                               "errno",
                                               "events",
                                               "explicit",
                                               "export",
                                               "extern",
                                               "false",
                                               "float",
                                               "for",
                                               "friend",
                                               "function",
                                               "global",
                                               "goto",
                                               "if",
                                               "inline",
                                               "int",
                                               "long",
                                               "methods",
                                               "mutable",
                                               "namespace",
                                               "new",
                                               "noexcept",
                                               "not",
                                               "not_eq",
                                               "nullptr",
                                               "offsetof",
                                               "operator",
                                               "or",
                                               "or_eq",
                                               "otherwise",
                                               "parfor",
                                               "persistent",
                                               "private",
                                               "properties",
                                               "protected",
                                               "public",
                                               "register",
                                               "reinterpret_cast",
                                               "requires",
                                               "restrict",
                                               "return",
                                               "short",
                                               "signed",
                                               "sizeof",
                                               "static",
                                               "static_assert",
                                               "static_cast",
                                               "struct",
                                               "switch",
                                               "template",
                                               "this",
                                               "thread_local",
                                               "throw",
                                               "true",
                                               "try",
                                               "typedef",
                                               "typeid",
                                               "typename",
                                               "typeof",
                                               "typeof_unqual",
                                               "union",
                                               "unsigned",
                                               "until",
                                               "unwind_protect",
                                               "unwind_protect_cleanup",
                                               "using",
                                               "virtual",
                                               "void",
                                               "volatile",
                                               "wchar_t",
                                               "while",
                                               "xor",
                                               "xor_eq"};
static_assert(std::is_sorted(std::begin(kReservedWords), std::end(kReservedWords)));

}  // namespace

std::string c_identifier(std::string_view name) {
  std::string out;
  out.reserve(name.size() + 1);
  for (char c : name) {
    const bool ok =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
    out += ok ? c : '_';
  }
  if (out.empty() || (out[0] >= '0' && out[0] <= '9')) out.insert(out.begin(), '_');
  if (std::binary_search(std::begin(kReservedWords), std::end(kReservedWords), out)) out += '_';
  return out;
}

namespace {

using Kind = Expr::Kind;

// What a symbol of an exported expression stands for.
struct Symbols {
  std::unordered_map<std::string, std::string> target;  // name → text in the target language

  [[nodiscard]] std::string operator()(const std::string& name) const {
    auto it = target.find(name);
    return it == target.end() ? c_identifier(name) : it->second;
  }
};

// Infix printing for C and Octave; LaTeX has its own printer below.
struct Dialect {
  bool octave = false;
  const Symbols* symbols = nullptr;
};

std::string c_number(double v) {
  if (std::isinf(v)) return v > 0 ? "HUGE_VAL" : "(-HUGE_VAL)";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  std::string s = buf;
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

void print(const Expr& e, const Dialect& d, std::string& out);

void print_at(const Expr& e, int min_prec, const Dialect& d, std::string& out) {
  if (print_precedence(e) < min_prec) {
    out += '(';
    print(e, d, out);
    out += ')';
  } else {
    print(e, d, out);
  }
}

// Factors with a negative numeric exponent go to the denominator, with the exponent negated.
std::pair<std::vector<Expr>, std::vector<Expr>> split_fraction(const std::vector<Expr>& factors) {
  std::vector<Expr> num, den;
  for (const Expr& f : factors) {
    if (f.kind() == Kind::kPow && f.operands()[1].is_number() && f.operands()[1].value() < 0) {
      den.push_back(pow(f.operands()[0], -f.operands()[1].value()));
    } else {
      num.push_back(f);
    }
  }
  return {std::move(num), std::move(den)};
}

void print_factors(const std::vector<Expr>& factors, const Dialect& d, std::string& out) {
  const auto [num, den] = split_fraction(factors);
  if (num.empty()) out += d.octave ? "1" : "1.0";
  for (std::size_t i = 0; i < num.size(); ++i) {
    if (i > 0) out += '*';
    print_at(num[i], 2, d, out);
  }
  if (den.empty()) return;
  out += '/';
  if (den.size() == 1) {
    print_at(den[0], 3, d, out);
  } else {
    out += '(';
    print_factors(den, d, out);
    out += ')';
  }
}

void print(const Expr& e, const Dialect& d, std::string& out) {
  switch (e.kind()) {
    case Kind::kNumber: out += d.octave ? format_number(e.value()) : c_number(e.value()); return;
    case Kind::kSymbol: out += (*d.symbols)(e.name()); return;
    case Kind::kAdd: {
      bool first = true;
      for (const Expr& t : e.operands()) {
        double c = 1.0;
        Expr rest = t;
        if (t.is_number()) {
          c = t.value();
          rest = 1.0;
        } else if (t.kind() == Kind::kMul && t.operands().front().is_number()) {
          c = t.operands().front().value();
          std::vector<Expr> f(t.operands().begin() + 1, t.operands().end());
          rest = f.size() == 1 ? f[0] : product(f);
        }
        out += first ? (c < 0 ? "-" : "") : (c < 0 ? " - " : " + ");
        first = false;
        const double mag = std::fabs(c);
        std::vector<Expr> factors;
        if (mag != 1.0 || rest.is_number(1.0)) factors.emplace_back(mag);
        if (!rest.is_number(1.0)) {
          if (rest.kind() == Kind::kMul) {
            factors.insert(factors.end(), rest.operands().begin(), rest.operands().end());
          } else {
            factors.push_back(rest);
          }
        }
        print_factors(factors, d, out);
      }
      return;
    }
    case Kind::kMul: {
      std::vector<Expr> f(e.operands().begin(), e.operands().end());
      if (f.front().is_number() && f.front().value() < 0) {
        out += '-';
        f.front() = Expr(-f.front().value());
        if (f.front().is_number(1.0)) f.erase(f.begin());
        std::string inner;
        print_factors(f, d, inner);
        out += '(' + inner + ')';
        return;
      }
      print_factors(f, d, out);
      return;
    }
    case Kind::kPow: {
      const Expr& b = e.operands()[0];
      const Expr& n = e.operands()[1];
      if (n.is_number() && n.value() < 0) {
        print_factors({e}, d, out);
        return;
      }
      if (d.octave) {
        print_at(b, 4, d, out);
        out += '^';
        print_at(n, 4, d, out);
        return;
      }
      if (n.is_number(2.0)) {
        out += '(';
        print_at(b, 3, d, out);
        out += '*';
        print_at(b, 3, d, out);
        out += ')';
      } else if (n.is_number(0.5)) {
        out += "sqrt(";
        print(b, d, out);
        out += ')';
      } else {
        out += "pow(";
        print(b, d, out);
        out += ", ";
        print(n, d, out);
        out += ')';
      }
      return;
    }
    case Kind::kCall: {
      std::string name(function_name(e.function()));
      if (!d.octave) {
        if (e.function() == Function::kAbs) name = "fabs";
        if (e.function() == Function::kSign) name = "bg_sign";
        if (e.function() == Function::kMin) name = "fmin";
        if (e.function() == Function::kMax) name = "fmax";
        if (e.function() == Function::kStep) name = "bg_step";
      } else if (e.function() == Function::kStep) {
        out += "double((";
        print(e.operands()[0], d, out);
        out += ") >= 0)";
        return;
      }
      out += name + '(';
      bool first = true;
      for (const Expr& a : e.operands()) {
        if (!first) out += ", ";
        first = false;
        print(a, d, out);
      }
      out += ')';
      return;
    }
  }
}

std::string print_c(const Expr& e, const Symbols& s) {
  std::string out;
  print(e, {false, &s}, out);
  return out;
}

std::string print_octave(const Expr& e, const Symbols& s) {
  std::string out;
  print(e, {true, &s}, out);
  return out;
}

// LaTeX: p_L → p_{L}; names with several underscores keep the rest upright.
std::string latex_symbol(const std::string& name) {
  auto escape = [](std::string_view s) {
    std::string o;
    for (char c : s) {
      if (c == '_') {
        o += "\\_";
      } else {
        o += c;
      }
    }
    return o;
  };
  auto body = [&](std::string_view s) {
    return s.size() == 1 ? std::string(s) : "\\mathrm{" + escape(s) + "}";
  };
  // der_p_m → \dot{p}_{m}: the dot sits on the base letter, the subscript stays outside.
  const bool dot = name.rfind("der_", 0) == 0;
  const std::string_view plain = dot ? std::string_view(name).substr(4) : std::string_view(name);
  const auto us = plain.find('_');
  std::string base = body(plain.substr(0, us));
  if (dot) base = "\\dot{" + base + "}";
  if (us == std::string::npos) return base;
  return base + "_{" + body(plain.substr(us + 1)) + "}";
}

void latex(const Expr& e, std::string& out);

void latex_at(const Expr& e, int min_prec, std::string& out) {
  if (print_precedence(e) < min_prec) {
    out += "\\left(";
    latex(e, out);
    out += "\\right)";
  } else {
    latex(e, out);
  }
}

void latex_factors(const std::vector<Expr>& factors, std::string& out) {
  const auto [num, den] = split_fraction(factors);
  auto join = [](const std::vector<Expr>& fs, std::string& o) {
    if (fs.empty()) o += "1";
    for (std::size_t i = 0; i < fs.size(); ++i) {
      if (i > 0) o += " \\, ";
      latex_at(fs[i], 2, o);
    }
  };
  if (den.empty()) {
    join(num, out);
    return;
  }
  out += "\\frac{";
  join(num, out);
  out += "}{";
  join(den, out);
  out += "}";
}

void latex(const Expr& e, std::string& out) {
  switch (e.kind()) {
    case Kind::kNumber: {
      std::string s = format_number(e.value());
      const auto ep = s.find('e');
      if (ep != std::string::npos) {
        const int exponent = std::stoi(s.substr(ep + 1));
        s = s.substr(0, ep) + " \\cdot 10^{" + std::to_string(exponent) + "}";
      }
      out += s;
      return;
    }
    case Kind::kSymbol: out += latex_symbol(e.name()); return;
    case Kind::kAdd: {
      bool first = true;
      for (const Expr& t : e.operands()) {
        const bool negative = (t.is_number() && t.value() < 0) ||
                              (t.kind() == Kind::kMul && t.operands().front().is_number() &&
                               t.operands().front().value() < 0);
        out += first ? (negative ? "-" : "") : (negative ? " - " : " + ");
        first = false;
        latex_at(negative ? -t : t, 2, out);
      }
      return;
    }
    case Kind::kMul: {
      std::vector<Expr> f(e.operands().begin(), e.operands().end());
      if (f.front().is_number(-1.0)) {
        out += '-';
        f.erase(f.begin());
      }
      latex_factors(f, out);
      return;
    }
    case Kind::kPow: {
      const Expr& n = e.operands()[1];
      if (n.is_number() && n.value() < 0) {
        latex_factors({e}, out);
        return;
      }
      if (n.is_number(0.5)) {
        out += "\\sqrt{";
        latex(e.operands()[0], out);
        out += "}";
        return;
      }
      latex_at(e.operands()[0], 4, out);
      out += "^{";
      latex(n, out);
      out += "}";
      return;
    }
    case Kind::kCall: {
      const Function f = e.function();
      if (f == Function::kAbs) {
        out += "\\left|";
        latex(e.operands()[0], out);
        out += "\\right|";
        return;
      }
      static const std::set<Function> named = {
          Function::kSin,  Function::kCos, Function::kTan, Function::kSinh, Function::kCosh,
          Function::kTanh, Function::kExp, Function::kLog, Function::kMin,  Function::kMax};
      if (f == Function::kSqrt) {
        out += "\\sqrt{";
        latex(e.operands()[0], out);
        out += "}";
        return;
      }
      out += named.count(f) != 0 ? "\\" + std::string(function_name(f))
                                 : "\\operatorname{" + std::string(function_name(f)) + "}";
      out += "\\left(";
      bool first = true;
      for (const Expr& a : e.operands()) {
        if (!first) out += ", ";
        first = false;
        latex(a, out);
      }
      out += "\\right)";
      return;
    }
  }
}

std::string print_latex(const Expr& e) {
  std::string out;
  latex(e, out);
  return out;
}

nlohmann::json tree(const Expr& e) {
  using nlohmann::json;
  switch (e.kind()) {
    case Kind::kNumber: return json{{"num", e.value()}};
    case Kind::kSymbol: return json{{"sym", e.name()}};
    default: break;
  }
  json args = json::array();
  for (const Expr& a : e.operands()) args.push_back(tree(a));
  switch (e.kind()) {
    case Kind::kAdd: return json{{"op", "add"}, {"args", args}};
    case Kind::kMul: return json{{"op", "mul"}, {"args", args}};
    case Kind::kPow: return json{{"op", "pow"}, {"args", args}};
    default:
      return json{{"op", "call"}, {"fn", std::string(function_name(e.function()))}, {"args", args}};
  }
}

const char* algebraic_kind(AlgebraicVariable::Kind k) {
  switch (k) {
    case AlgebraicVariable::Kind::kLoop: return "loop";
    case AlgebraicVariable::Kind::kInvertedLaw: return "inverted_law";
    case AlgebraicVariable::Kind::kStorageState: return "storage_state";
  }
  return "loop";
}

const char* output_kind(OutputRequest::Kind k) {
  switch (k) {
    case OutputRequest::Kind::kEffort: return "effort";
    case OutputRequest::Kind::kFlow: return "flow";
    case OutputRequest::Kind::kState: return "state";
    case OutputRequest::Kind::kStateDerivative: return "state_derivative";
    case OutputRequest::Kind::kExpression: return "expression";
  }
  return "expression";
}

// The program as the C and Octave exports run it: its steps in order, except that the steps of a
// numerically solved loop hold M⁻¹ r at the parameters' values, so the loop is one unit instead,
// solved at run time from the parameters (SolvedLoop::matrix, rhs), at its first member's place.
struct Unit {
  const Assignment* step = nullptr;  // a step, or
  const SolvedLoop* loop = nullptr;  // a loop and
  std::size_t index = 0;             // its index among the units that are loops
};

std::vector<Unit> program_units(const EquationSystem& s, const std::vector<Assignment>& program) {
  std::unordered_map<std::string, const SolvedLoop*> member;
  for (const SolvedLoop& l : s.solved_loops()) {
    if (l.symbolic) continue;
    for (const std::string& u : l.unknowns) member.emplace(u, &l);
  }
  std::vector<Unit> units;
  std::set<const SolvedLoop*> placed;
  for (const Assignment& a : program) {
    const auto it = member.find(a.name);
    if (it == member.end()) {
      units.push_back({&a, nullptr, 0});
    } else if (placed.insert(it->second).second) {
      units.push_back({nullptr, it->second, placed.size() - 1});
    }
  }
  return units;
}

// The names a unit reads and assigns.
std::set<std::string> unit_reads(const Unit& u) {
  if (u.step != nullptr) return u.step->value.symbols();
  std::set<std::string> reads;
  for (const Expr& r : u.loop->rhs) {
    for (const std::string& name : r.symbols()) reads.insert(name);
  }
  for (const SolvedLoop::Entry& en : u.loop->matrix) {
    for (const std::string& name : en.value.symbols()) reads.insert(name);
  }
  return reads;
}
std::vector<std::string> unit_writes(const Unit& u) {
  if (u.step != nullptr) return {u.step->name};
  return u.loop->unknowns;
}

// Forward-mode derivatives of the program with respect to the independent variables `wrt` (the
// states, and for a DAE the algebraic variables after them): for each program variable v and
// column j with ∂v/∂w_j ≠ 0, an assignment d_<v>_<j> := expression over earlier d_ symbols,
// program variables, states, inputs and parameters. Sparse: the work is proportional to the
// number of nonzero partials, which for bond graphs of local structure is linear in bonds.
// A numerically solved loop M v = r gives M ∂v/∂w_j = ∂r/∂w_j (M is over parameters only),
// solved together for the columns j where some ∂r_i/∂w_j is not zero.
struct TangentStep {
  Assignment assignment;               // a step d_<v>_<j> := value, unless `loop`
  const Unit* loop = nullptr;          // or the tangents of a loop's unknowns:
  std::vector<std::size_t> columns;    //   the columns j solved for
  std::vector<std::vector<Expr>> rhs;  //   rhs[i][c] = ∂r_i/∂w_columns[c]
  std::vector<std::string> names;      //   d_<v_i>_<columns[c]> at i · columns.size() + c
  std::vector<bool> used;              //   per name: whether the Jacobian reads it
};
struct Tangents {
  std::vector<TangentStep> steps;
  std::vector<std::map<std::size_t, Expr>> jacobian;  // per row of `rows`: column → ∂row/∂w_j
};

Tangents tangents(const std::vector<Unit>& program, const std::vector<std::string>& wrt,
                  const std::vector<Expr>& rows) {
  std::unordered_map<std::string, std::size_t> state_index;
  for (std::size_t j = 0; j < wrt.size(); ++j) state_index.emplace(wrt[j], j);
  std::unordered_map<std::string, std::map<std::size_t, Expr>> grad;  // program var → sparse row
  auto gradient_of = [&](const Expr& value) {
    std::map<std::size_t, std::vector<Expr>> acc;
    for (const std::string& sym : value.symbols()) {
      if (auto st = state_index.find(sym); st != state_index.end()) {
        acc[st->second].push_back(value.derivative(sym));
        continue;
      }
      auto g = grad.find(sym);
      if (g == grad.end() || g->second.empty()) continue;
      const Expr partial = value.derivative(sym);
      if (partial.is_number(0.0)) continue;
      for (const auto& [j, d] : g->second) acc[j].push_back(partial * d);
    }
    std::map<std::size_t, Expr> out;
    for (auto& [j, terms] : acc) {
      Expr e = sum(std::move(terms));
      if (!e.is_number(0.0)) out.emplace(j, e);
    }
    return out;
  };
  Tangents t;
  for (const Unit& u : program) {
    if (u.step != nullptr) {
      const Assignment& a = *u.step;
      std::map<std::size_t, Expr> row = gradient_of(a.value);
      std::map<std::size_t, Expr> named;
      for (const auto& [j, d] : row) {
        const std::string name = "d_" + c_identifier(a.name) + "_" + std::to_string(j);
        t.steps.push_back({{name, d}, nullptr, {}, {}, {}, {}});
        named.emplace(j, Expr::symbol(name));
      }
      grad.emplace(a.name, std::move(named));
      continue;
    }
    std::vector<std::map<std::size_t, Expr>> rhs;
    std::set<std::size_t> columns;
    for (const Expr& r : u.loop->rhs) {
      rhs.push_back(gradient_of(r));
      for (const auto& [j, d] : rhs.back()) columns.insert(j);
    }
    TangentStep step{{}, &u, {columns.begin(), columns.end()}, {}, {}, {}};
    for (std::size_t i = 0; i < rhs.size(); ++i) {
      std::vector<Expr> row;
      std::map<std::size_t, Expr> named;
      for (std::size_t j : step.columns) {
        auto it = rhs[i].find(j);
        row.push_back(it == rhs[i].end() ? Expr(0.0) : it->second);
        step.names.push_back("d_" + c_identifier(u.loop->unknowns[i]) + "_" + std::to_string(j));
        named.emplace(j, Expr::symbol(step.names.back()));
      }
      step.rhs.push_back(std::move(row));
      grad.emplace(u.loop->unknowns[i], std::move(named));
    }
    if (!step.columns.empty()) t.steps.push_back(std::move(step));
  }
  for (const Expr& f : rows) t.jacobian.push_back(gradient_of(f));
  // Keep only the tangent steps the Jacobian entries need, walking back from them.
  std::set<std::string> needed;
  for (const auto& row : t.jacobian) {
    for (const auto& [j, e] : row) {
      for (const std::string& name : e.symbols()) needed.insert(name);
    }
  }
  std::vector<TangentStep> kept;
  for (auto it = t.steps.rbegin(); it != t.steps.rend(); ++it) {
    if (it->loop == nullptr) {
      if (needed.count(it->assignment.name) == 0) continue;
      for (const std::string& name : it->assignment.value.symbols()) needed.insert(name);
    } else {
      for (const std::string& name : it->names) it->used.push_back(needed.count(name) != 0);
      if (std::find(it->used.begin(), it->used.end(), true) == it->used.end()) continue;
      for (const auto& row : it->rhs) {
        for (const Expr& e : row) {
          for (const std::string& name : e.symbols()) needed.insert(name);
        }
      }
    }
    kept.push_back(std::move(*it));
  }
  t.steps.assign(std::make_move_iterator(kept.rbegin()), std::make_move_iterator(kept.rend()));
  return t;
}

}  // namespace

namespace {

// A streaming writer of the document nlohmann::json::dump(2) writes, key by key and element by
// element, so that the whole document is never held (a 10⁵-cell chain's program alone is 6·10⁵
// elements) and the text is byte for byte what dump(2) of the whole would give. nlohmann::json
// keeps object keys sorted, so the keys are written in sorted order. The many small values
// (strings, numbers, expression trees) are written directly, as nlohmann's serializer writes
// them: building each as a json value and dumping it was most of the export's time (6 s of the
// 10⁵-cell chain's 6.7 s). The text goes through a buffer of its own to the stream in large
// blocks, since std::ostream::write costs a sentry per call.
class JsonWriter {
 public:
  explicit JsonWriter(std::ostream& out) : out_(out), buffer_(new char[kBlock]) {}
  JsonWriter(const JsonWriter&) = delete;
  JsonWriter& operator=(const JsonWriter&) = delete;
  ~JsonWriter() { flush(); }
  // `value`'s dump(2) at the current depth.
  void value(const nlohmann::json& v) {
    const std::string text = v.dump(2);
    std::size_t from = 0;
    for (std::size_t at = text.find('\n'); at != std::string::npos; at = text.find('\n', from)) {
      raw(std::string_view(text).substr(from, at + 1 - from));
      indent();
      from = at + 1;
    }
    raw(std::string_view(text).substr(from));
  }
  // A string as dump() writes it. Printable ASCII needs no escaping; anything else (escapes,
  // UTF-8, which dump() checks and refuses when invalid) goes through nlohmann::json itself.
  void string(std::string_view text) {
    auto plain = [](char c) { return c >= 0x20 && c < 0x7f && c != '"' && c != '\\'; };
    // Checked while copied where it fits in the buffer: one pass over the text.
    if (text.size() + 2 <= kBlock - used_) {
      char* const start = buffer_.get() + used_;
      char* out = start;
      *out++ = '"';
      for (const char c : text) {
        if (!plain(c)) {
          raw(nlohmann::json(std::string(text)).dump());
          return;
        }
        *out++ = c;
      }
      *out++ = '"';
      used_ += static_cast<std::size_t>(out - start);
      return;
    }
    if (!std::all_of(text.begin(), text.end(), plain)) {
      raw(nlohmann::json(std::string(text)).dump());
      return;
    }
    put('"');
    raw(text);
    put('"');
  }
  // A double as dump() writes it: nlohmann's own shortest round-trip digits, null when not
  // finite.
  void number(double x) {
    if (!std::isfinite(x)) {
      raw("null");
      return;
    }
    std::array<char, 64> digits{};
    const char* end = nlohmann::detail::to_chars(digits.data(), digits.data() + digits.size(), x);
    raw(std::string_view(digits.data(), static_cast<std::size_t>(end - digits.data())));
  }
  void integer(std::int64_t k) {
    std::array<char, 24> digits{};
    const auto r = std::to_chars(digits.data(), digits.data() + digits.size(), k);
    raw(std::string_view(digits.data(), static_cast<std::size_t>(r.ptr - digits.data())));
  }
  void raw(std::string_view text) {
    if (text.size() <= kBlock - used_) {
      std::memcpy(buffer_.get() + used_, text.data(), text.size());
      used_ += text.size();
      return;
    }
    flush();
    if (text.size() > kBlock) {
      out_.write(text.data(), static_cast<std::streamsize>(text.size()));
      return;
    }
    std::memcpy(buffer_.get() + used_, text.data(), text.size());
    used_ += text.size();
  }
  // Objects and arrays opened and closed as dump(2) writes them: "{}" or "[]" when empty.
  void open(char bracket) {
    put(bracket);
    ++depth_;
    first_.push_back(1);
  }
  void close(char bracket) {
    --depth_;
    if (first_.back() == 0) new_line();
    first_.pop_back();
    put(bracket);
  }
  // The separator before the next member or element, and a member's key.
  void next() {
    if (first_.back() != 0) {
      first_.back() = 0;
    } else {
      put(',');
    }
    new_line();
  }
  // `k` is one of the export's own keys, plain ASCII: no escaping to look for.
  void key(std::string_view k) {
    next();
    put('"');
    raw(k);
    raw("\": ");
  }
  // A member whose value is a string.
  void member(std::string_view k, std::string_view text) {
    key(k);
    string(text);
  }
  template <typename F>
  void array(std::string_view k, std::size_t count, const F& element) {
    key(k);
    open('[');
    for (std::size_t i = 0; i < count; ++i) {
      next();
      element(i);
    }
    close(']');
  }
  void flush() {
    out_.write(buffer_.get(), static_cast<std::streamsize>(used_));
    used_ = 0;
  }

 private:
  static constexpr std::size_t kBlock = std::size_t{1} << 16;
  static constexpr std::string_view kSpaces = "                                                  ";
  void put(char c) {
    if (used_ == kBlock) flush();
    buffer_[used_++] = c;
  }
  // A line break and the indentation of the current depth, in one copy up to depth 40.
  void new_line() {
    const std::size_t n = 1 + 2 * static_cast<std::size_t>(depth_);
    if (n <= kNewLine.size()) {
      raw(kNewLine.substr(0, n));
      return;
    }
    put('\n');
    indent();
  }
  static constexpr std::string_view kNewLine =
      "\n                                                                                ";
  void indent() {
    for (std::size_t left = 2 * static_cast<std::size_t>(depth_); left > 0;) {
      const std::size_t n = std::min(left, kSpaces.size());
      raw(kSpaces.substr(0, n));
      left -= n;
    }
  }
  std::ostream& out_;
  std::unique_ptr<char[]> buffer_;  // kBlock bytes, used_ of them written
  std::size_t used_ = 0;
  int depth_ = 0;
  std::vector<char> first_;  // per open object or array: whether nothing is in it yet
};

// An expression's tree ({"num": …}, {"sym": …} or {"args": […], "fn": …, "op": …}), as dump(2)
// writes the json value tree() makes.
void write_tree(JsonWriter& w, const Expr& e) {
  w.open('{');
  switch (e.kind()) {
    case Kind::kNumber:
      w.key("num");
      w.number(e.value());
      w.close('}');
      return;
    case Kind::kSymbol:
      w.member("sym", e.name());
      w.close('}');
      return;
    default: break;
  }
  w.key("args");
  w.open('[');
  for (const Expr& a : e.operands()) {
    w.next();
    write_tree(w, a);
  }
  w.close(']');
  switch (e.kind()) {
    case Kind::kAdd: w.member("op", "add"); break;
    case Kind::kMul: w.member("op", "mul"); break;
    case Kind::kPow: w.member("op", "pow"); break;
    default:
      w.member("fn", function_name(e.function()));
      w.member("op", "call");
      break;
  }
  w.close('}');
}

// Dense matrices are written up to this many states (A alone is n² numbers, 55 MB of text for
// the 2000 states of a 1000-cell chain); the sparse forms always.
constexpr Eigen::Index kDenseJsonStates = 100;

void dense_matrix(JsonWriter& w, std::string_view name, const Eigen::MatrixXd& m) {
  w.array(name, static_cast<std::size_t>(m.rows()), [&](std::size_t i) {
    w.open('[');
    for (Eigen::Index j = 0; j < m.cols(); ++j) {
      w.next();
      w.number(m(static_cast<Eigen::Index>(i), j));
    }
    w.close(']');
  });
}

void sparse_matrix(JsonWriter& w, std::string_view name,
                   const Eigen::SparseMatrix<double, Eigen::RowMajor>& m) {
  w.key(name);
  w.open('{');
  w.key("cols");
  w.integer(m.cols());
  w.key("entries");
  w.open('[');
  for (Eigen::Index i = 0; i < m.outerSize(); ++i) {
    for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(m, i); it; ++it) {
      w.next();
      w.open('[');
      w.next();
      w.integer(it.row());
      w.next();
      w.integer(it.col());
      w.next();
      w.number(it.value());
      w.close(']');
    }
  }
  w.close(']');
  w.key("rows");
  w.integer(m.rows());
  w.close('}');
}

}  // namespace

namespace {

// Where a template's names go: characters no name of a model has.
constexpr char kFirstName = '\x01';
constexpr char kSecondName = '\x02';
constexpr char kOtherName = '\x03';

// How to_string() writes a term t (over the symbols kFirstName and, if `names` is 2,
// kSecondName) as a whole expression, as the first term of a sum and as a later one, with those
// characters where the names go. print() writes a symbol as its name, and a sum's term the same
// whatever the sum's other terms are; so a term of the same shape over any other symbols prints
// as the template with their names in place. Nothing when t is not such a term (a number, a sum,
// a name not once in each text).
struct TermTemplate {
  std::string alone, first, later;
};
std::optional<TermTemplate> term_template(const Expr& t, int names) {
  const Expr other = Expr::symbol(std::string(1, kOtherName));
  TermTemplate out{t.to_string(), sum({t, other}).to_string(), sum({other, t}).to_string()};
  const std::string tail = std::string(" + ") + kOtherName;
  if (!out.first.ends_with(tail) || !out.later.starts_with(kOtherName)) return std::nullopt;
  out.first.resize(out.first.size() - tail.size());
  out.later.erase(0, 1);
  for (const std::string* text : {&out.alone, &out.first, &out.later}) {
    if (std::count(text->begin(), text->end(), kFirstName) != 1 ||
        std::count(text->begin(), text->end(), kSecondName) != (names == 2 ? 1 : 0) ||
        std::count(text->begin(), text->end(), kOtherName) != 0)
      return std::nullopt;
  }
  return out;
}

// `text` with the names in their places.
void fill_template(std::string& out, std::string_view text, std::string_view first,
                   std::string_view second = {}) {
  for (const char c : text) {
    if (c == kFirstName) {
      out.append(first);
    } else if (c == kSecondName) {
      out.append(second);
    } else {
      out.push_back(c);
    }
  }
}

// s.storage_power() (or the others, by kind) as to_string() writes it, without building it where
// no two of its terms are of one bond: the sum of sign · e_b · f_b over the one-ports' terms is
// then those products in order, none grouped with another (bond names are distinct), each the
// template's shape: e_b*f_b, or for sign −1 the product −1 · e_b · f_b.
std::string power_text(const detail::EquationData& d, detail::EquationData::PowerTerm::Kind kind,
                       Expr (EquationSystem::*general)() const, const EquationSystem& s) {
  using Term = detail::EquationData::PowerTerm;
  std::vector<char> seen(d.bond_names_.size(), 0);
  std::size_t count = 0;
  for (const Term& p : d.power_terms_) {
    if (p.kind != kind) continue;
    if ((p.sign != 1 && p.sign != -1) || seen[p.bond] != 0) return (s.*general)().to_string();
    seen[p.bond] = 1;
    ++count;
  }
  if (count == 0) return (s.*general)().to_string();
  const Expr e = Expr::symbol(std::string(1, kFirstName));
  const Expr f = Expr::symbol(std::string(1, kSecondName));
  const std::optional<TermTemplate> plus = term_template(1.0 * e * f, 2);
  const std::optional<TermTemplate> minus = term_template(-1.0 * e * f, 2);
  if (!plus || !minus) return (s.*general)().to_string();
  std::string out, effort, flow;
  bool first = true;
  for (const Term& p : d.power_terms_) {
    if (p.kind != kind) continue;
    const TermTemplate& t = p.sign == 1 ? *plus : *minus;
    effort.assign("e_").append(d.bond_names_[p.bond]);
    flow.assign("f_").append(d.bond_names_[p.bond]);
    fill_template(out, count == 1 ? t.alone : first ? t.first : t.later, effort, flow);
    first = false;
  }
  return out;
}

// The program's steps, written as program_step(k) would build them (its tree, its to_string()),
// from the compact operands where EquationData::simple_step allows: building each step's
// expression node by node was a third of the 10⁵-cell chain's export.
class ProgramWriter {
 public:
  explicit ProgramWriter(const EquationSystem& s)
      : s_(s),
        d_(detail::EquationAccess::data(s)),
        made_(d_.coefficients_.size(), 0),
        templates_(d_.coefficients_.size()) {}

  void step(JsonWriter& w, std::size_t k) {
    if (!simple(k)) {
      const Assignment a = s_.program_step(k);
      w.open('{');
      w.member("name", a.name);
      w.key("tree");
      write_tree(w, a.value);
      w.member("value", a.value.to_string());
      w.close('}');
      return;
    }
    target_.clear();
    d_.append_symbol_name(d_.steps_[k].target, target_);
    w.open('{');
    w.member("name", target_);
    w.key("tree");
    const std::size_t n = terms_.size();
    if (n == 0) {
      write_tree(w, Expr(0.0));
    } else if (n == 1) {
      term_tree(w, 0);
    } else {
      w.open('{');
      w.key("args");
      w.open('[');
      for (std::size_t i = 0; i < n; ++i) {
        w.next();
        term_tree(w, i);
      }
      w.close(']');
      w.member("op", "add");
      w.close('}');
    }
    text_.clear();
    if (n == 0) text_ = Expr(0.0).to_string();
    for (std::size_t i = 0; i < n; ++i) {
      const TermTemplate& t = *templates_[terms_[i].coefficient];
      fill_template(text_, n == 1 ? t.alone : i == 0 ? t.first : t.later, names_[i]);
    }
    w.member("value", text_);
    w.close('}');
  }

 private:
  // Whether step k is a simple step whose terms read distinct symbols, none its coefficient's,
  // each with a template: then terms_ and names_ hold them.
  bool simple(std::size_t k) {
    if (!d_.simple_step(k, terms_)) return false;
    if (names_.size() < terms_.size()) names_.resize(terms_.size());
    for (std::size_t i = 0; i < terms_.size(); ++i) {
      std::string& name = names_[i];
      name.clear();
      d_.append_symbol_name(terms_[i].symbol, name);
      const Expr* base = detail::symbol_or_power_base(d_.coefficients_[terms_[i].coefficient]);
      if (base != nullptr && base->name() == name) return false;  // product() groups c · its symbol
      for (std::size_t j = 0; j < i; ++j) {
        if (names_[j] == name) return false;  // sum() would group the two
      }
      if (!has_template(terms_[i].coefficient)) return false;
    }
    return true;
  }
  bool has_template(std::uint32_t c) {
    if (made_[c] == 0) {
      templates_[c] =
          term_template(d_.coefficients_[c] * Expr::symbol(std::string(1, kFirstName)), 1);
      made_[c] = 1;
    }
    return templates_[c].has_value();
  }
  // The tree of coefficient · symbol as product() makes it: the symbol for a coefficient 1, else
  // the product of the two.
  void term_tree(JsonWriter& w, std::size_t i) {
    const Expr& c = d_.coefficients_[terms_[i].coefficient];
    if (c.is_number(1.0)) {
      symbol_tree(w, names_[i]);
      return;
    }
    w.open('{');
    w.key("args");
    w.open('[');
    w.next();
    write_tree(w, c);
    w.next();
    symbol_tree(w, names_[i]);
    w.close(']');
    w.member("op", "mul");
    w.close('}');
  }
  static void symbol_tree(JsonWriter& w, std::string_view name) {
    w.open('{');
    w.member("sym", name);
    w.close('}');
  }

  const EquationSystem& s_;
  const detail::EquationData& d_;
  std::vector<char> made_;  // per coefficient: whether templates_ holds what it can
  std::vector<std::optional<TermTemplate>> templates_;
  std::vector<detail::EquationData::Operand> terms_;
  std::vector<std::string> names_;
  std::string target_, text_;
};

}  // namespace

void export_json(const EquationSystem& s, std::ostream& out, const UnitOf& unit_of) {
  using nlohmann::json;
  JsonWriter w(out);
  const detail::EquationData& data = detail::EquationAccess::data(s);
  using PowerKind = detail::EquationData::PowerTerm::Kind;
  // "unit" beside the name, when it is known.
  auto with_unit = [&](json object, const std::string& name) {
    if (unit_of) {
      if (std::string u = unit_of(name); !u.empty()) object["unit"] = std::move(u);
    }
    return object;
  };
  // The same written directly, at its place in the sorted keys.
  auto unit_member = [&](const std::string& name) {
    if (!unit_of) return;
    if (const std::string u = unit_of(name); !u.empty()) w.member("unit", u);
  };
  w.open('{');
  w.array("algebraic", s.algebraic().size(), [&](std::size_t k) {
    const AlgebraicVariable& z = s.algebraic()[k];
    w.value(with_unit({{"name", z.name},
                       {"c_name", c_identifier(z.name)},
                       {"kind", algebraic_kind(z.kind)},
                       {"element", z.element_name},
                       {"bonds", z.bonds},
                       {"residual", z.residual.to_string()},
                       {"tree", tree(z.residual)},
                       {"message", z.message}},
                      z.name));
  });
  w.array("algebraic_loops", s.solved_loops().size(), [&](std::size_t k) {
    const SolvedLoop& l = s.solved_loops()[k];
    json loop = {{"unknowns", l.unknowns}, {"symbolic", l.symbolic}, {"message", l.message}};
    if (!l.symbolic) {
      // The program's steps for the unknowns hold numbers at the parameters' values: M and r
      // let a reader solve the loop at others.
      json entries = json::array(), rhs = json::array();
      for (const SolvedLoop::Entry& en : l.matrix)
        entries.push_back({en.row, en.column, en.value.to_string()});
      for (const Expr& r : l.rhs) rhs.push_back(r.to_string());
      loop["matrix"] = entries;
      loop["rhs"] = rhs;
    }
    w.value(loop);
  });
  w.array("eliminated_storage", s.eliminated_storage().size(), [&](std::size_t k) {
    const EliminatedStorage& e = s.eliminated_storage()[k];
    w.value({{"coupled_states", e.coupled_states}, {"message", e.message}});
  });
  w.key("energy");
  w.open('{');
  w.member("dissipated_power",
           power_text(data, PowerKind::kDissipated, &EquationSystem::dissipated_power, s));
  w.member("storage_power",
           power_text(data, PowerKind::kStorage, &EquationSystem::storage_power, s));
  w.member("supplied_power",
           power_text(data, PowerKind::kSupplied, &EquationSystem::supplied_power, s));
  w.close('}');
  if (s.has_explicit_form()) {
    w.array("explicit_outputs", s.outputs().size(), [&](std::size_t k) {
      w.open('{');
      w.member("explicit", s.explicit_outputs()[k].to_string());
      w.member("output", s.outputs()[k].name);
      w.close('}');
    });
  }
  w.key("format");
  w.string("bondgraph-equations");
  w.array("inputs", s.inputs().size(), [&](std::size_t k) {
    const InputVariable& in = s.inputs()[k];
    w.open('{');
    w.member("c_name", c_identifier(in.name));
    w.member("name", in.name);
    w.member("signal", in.signal.to_string());
    unit_member(in.name);
    w.close('}');
  });
  if (s.is_linear()) {
    const LinearModel& lm = s.linear();
    w.key("linear");
    w.open('{');
    if (lm.A.size() == lm.A_sparse.rows() * lm.A_sparse.cols() &&
        lm.A_sparse.rows() <= kDenseJsonStates) {
      dense_matrix(w, "A", lm.A);
      dense_matrix(w, "B", lm.B);
      dense_matrix(w, "C", lm.C);
      dense_matrix(w, "D", lm.D);
      if (lm.has_input_derivatives()) {
        dense_matrix(w, "F", lm.F);
        dense_matrix(w, "G", lm.G);
      }
    }
    w.key("nonlinear_outputs");
    w.value(lm.nonlinear_outputs);
    w.key("sparse");
    w.open('{');
    sparse_matrix(w, "A", lm.A_sparse);
    sparse_matrix(w, "B", lm.B_sparse);
    sparse_matrix(w, "C", lm.C_sparse);
    sparse_matrix(w, "D", lm.D_sparse);
    sparse_matrix(w, "F", lm.F_sparse);
    sparse_matrix(w, "G", lm.G_sparse);
    w.close('}');
    if (!s.symbolic_A().empty()) {
      auto rows = [&](const std::vector<std::vector<Expr>>& m) {
        return [&m, &w](std::size_t i) {
          w.open('[');
          for (const Expr& e : m[i]) {
            w.next();
            w.string(e.to_string());
          }
          w.close(']');
        };
      };
      w.key("symbolic");
      w.open('{');
      w.array("A", s.symbolic_A().size(), rows(s.symbolic_A()));
      w.array("B", s.symbolic_B().size(), rows(s.symbolic_B()));
      w.close('}');
    }
    w.close('}');
  }
  w.array("outputs", s.outputs().size(), [&](std::size_t k) {
    const OutputRequest& o = s.outputs()[k];
    w.open('{');
    w.member("c_name", c_identifier(o.name));
    w.member("kind", output_kind(o.kind));
    w.member("name", o.name);
    w.member("target", o.target);
    w.key("tree");
    write_tree(w, s.output_values()[k]);
    unit_member(o.name);
    w.member("value", s.output_values()[k].to_string());
    w.close('}');
  });
  w.array("parameters", s.parameters().size(), [&](std::size_t k) {
    const Parameter& p = s.parameters()[k];
    w.open('{');
    w.member("c_name", c_identifier(p.name));
    w.member("name", p.name);
    unit_member(p.name);
    w.key("value");
    w.number(p.value);
    w.close('}');
  });
  if (const auto fixed = s.parameters_fixed()) {
    w.key("parameters_fixed");
    w.string(*fixed);
  }
  // Each step is written in turn, never the whole program as Assignments (about 240 MB for a
  // 10⁵-cell chain).
  ProgramWriter program(s);
  w.array("program", s.program_size(), [&](std::size_t k) { program.step(w, k); });
  w.array("state_equations", s.states().size(), [&](std::size_t i) {
    w.open('{');
    if (s.has_explicit_form()) {
      w.member("explicit", s.explicit_state_equations()[i].to_string());
      w.key("explicit_tree");
      write_tree(w, s.explicit_state_equations()[i]);
    }
    w.member("state", s.states()[i].name);
    w.key("tree");
    write_tree(w, s.state_derivatives()[i]);
    w.member("value", s.state_derivatives()[i].to_string());
    w.close('}');
  });
  w.array("states", s.states().size(), [&](std::size_t i) {
    const StateVariable& st = s.states()[i];
    const bool momentum = st.name.rfind("p_", 0) == 0;
    // A field's state p_K.port names the element K and its port.
    const std::size_t element_chars =
        st.port.empty() ? st.name.size() - 2 : st.name.size() - 3 - st.port.size();
    w.open('{');
    w.member("c_name", c_identifier(st.name));
    w.member("element", std::string_view(st.name).substr(2, element_chars));
    w.member("kind", momentum ? "momentum" : "displacement");
    w.member("name", st.name);
    if (!st.port.empty()) w.member("port", st.port);
    unit_member(st.name);
    w.close('}');
  });
  w.key("version");
  w.integer(1);
  w.close('}');
  w.raw("\n");
}

std::string export_json(const EquationSystem& s, const UnitOf& unit_of) {
  std::ostringstream out;
  export_json(s, out, unit_of);
  return std::move(out).str();
}

std::string export_latex(const EquationSystem& s) {
  std::string out = "\\begin{align}\n";
  std::vector<std::string> lines;
  if (s.has_explicit_form()) {
    for (std::size_t i = 0; i < s.states().size(); ++i) {
      lines.push_back("  " + latex_symbol("der_" + s.states()[i].name) +
                      " &= " + print_latex(s.explicit_state_equations()[i]));
    }
    for (std::size_t k = 0; k < s.outputs().size(); ++k) {
      lines.push_back("  " + latex_symbol(s.outputs()[k].name) +
                      " &= " + print_latex(s.explicit_outputs()[k]));
    }
  } else {
    for (const Assignment& a : s.program())
      lines.push_back("  " + latex_symbol(a.name) + " &= " + print_latex(a.value));
    for (std::size_t i = 0; i < s.states().size(); ++i) {
      lines.push_back("  " + latex_symbol("der_" + s.states()[i].name) +
                      " &= " + print_latex(s.state_derivatives()[i]));
    }
  }
  for (const AlgebraicVariable& z : s.algebraic())
    lines.push_back("  0 &= " + print_latex(z.residual));
  for (std::size_t i = 0; i < lines.size(); ++i)
    out += lines[i] + (i + 1 < lines.size() ? " \\\\\n" : "\n");
  out += "\\end{align}\n";
  return out;
}

namespace {

// Names in C: parameters through the struct, states, algebraic variables and inputs by index,
// program variables as locals of their own names. Octave indexes from 1 and reads x and z out
// of ode15i's y = [x; z] before the program runs.
Symbols c_symbols(const EquationSystem& s, bool octave) {
  Symbols sym;
  auto index = [octave](const char* array, std::size_t i) {
    return std::string(array) +
           (octave ? "(" + std::to_string(i + 1) + ")" : "[" + std::to_string(i) + "]");
  };
  for (const Parameter& p : s.parameters()) sym.target.emplace(p.name, "p." + c_identifier(p.name));
  if (!octave) {
    for (const Parameter& p : s.parameters()) sym.target[p.name] = "p->" + c_identifier(p.name);
  }
  for (std::size_t i = 0; i < s.states().size(); ++i)
    sym.target.emplace(s.states()[i].name, index("x", i));
  for (std::size_t k = 0; k < s.algebraic().size(); ++k)
    sym.target.emplace(s.algebraic()[k].name, index("z", k));
  for (std::size_t j = 0; j < s.inputs().size(); ++j) {
    sym.target.emplace(s.inputs()[j].name, index("u", j));
    sym.target.emplace("der_" + s.inputs()[j].name, index("du", j));
  }
  sym.target.emplace("t", "t");
  return sym;
}

// Text that stays inside a one-line C or Octave comment, whatever names a builder gave.
std::string comment_text(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    out += c == '\n' || c == '\r' ? ' ' : c;
    if (c == '*' && i + 1 < text.size() && text[i + 1] == '/') out += ' ';  // no "*/"
  }
  return out;
}

// `text` as comment lines of at most 96 characters where its words allow, broken at spaces: the
// first line after `first`, the others after `lead`, and `last` after the text ("/* ", " * ",
// " */" in C).
std::string wrapped(const std::string& text, const std::string& first, const std::string& lead,
                    const std::string& last) {
  constexpr std::size_t kWidth = 96;
  std::string out, line = first;
  bool empty = true;  // no word on `line` yet
  std::istringstream words(comment_text(text) + last);
  for (std::string word; words >> word;) {
    if (!empty && line.size() + 1 + word.size() > kWidth) {
      out += line + "\n";
      line = lead;
      empty = true;
    }
    line += (empty ? "" : " ") + word;
    empty = false;
  }
  return out + line + "\n";
}

// "x[0]" in C, "x(1)" in Octave.
std::string comment_index(const char* array, std::size_t i, bool octave) {
  return std::string(array) +
         (octave ? "(" + std::to_string(i + 1) + ")" : "[" + std::to_string(i) + "]");
}

// What an algebraic variable is, in a few words for a file comment.
std::string algebraic_note(const AlgebraicVariable& z) {
  switch (z.kind) {
    case AlgebraicVariable::Kind::kLoop: return "nonlinear loop torn at '" + z.element_name + "'";
    case AlgebraicVariable::Kind::kInvertedLaw:
      return "law of '" + z.element_name + "' solved for it";
    case AlgebraicVariable::Kind::kStorageState:
      return "state of '" + z.element_name + "' in derivative causality";
  }
  return z.element_name;
}

// The listing of states, inputs and outputs for the file comment. A DAE in Octave lists ode15i's
// y = [x; z] and names the outputs `out`.
// " [unit]" after a name in a comment, when its unit is known; "" otherwise.
std::string comment_unit(const UnitOf& unit_of, const std::string& name) {
  if (!unit_of) return {};
  const std::string u = unit_of(name);
  return u.empty() ? std::string() : " [" + comment_text(u) + "]";
}

std::string comment_names(const EquationSystem& s, const std::string& lead, bool octave,
                          const UnitOf& unit_of) {
  const bool dae_octave = octave && s.is_dae();
  const std::size_t n = s.states().size();
  std::string out;
  for (std::size_t i = 0; i < n; ++i) {
    out += lead + comment_index(dae_octave ? "y" : "x", i, octave) + " " +
           comment_text(s.states()[i].name) + comment_unit(unit_of, s.states()[i].name) +
           (dae_octave ? " (state " + comment_index("x", i, true) + ")" : "") + "\n";
  }
  for (std::size_t k = 0; k < s.algebraic().size(); ++k) {
    const AlgebraicVariable& z = s.algebraic()[k];
    out += lead + comment_index(dae_octave ? "y" : "z", dae_octave ? n + k : k, octave) + " " +
           comment_text(z.name) + comment_unit(unit_of, z.name) + " (algebraic" +
           (dae_octave ? " " + comment_index("z", k, true) : std::string()) + ", " +
           comment_text(algebraic_note(z)) + ")\n";
  }
  for (std::size_t j = 0; j < s.inputs().size(); ++j) {
    out += lead + comment_index("u", j, octave) + " " + comment_text(s.inputs()[j].name) +
           comment_unit(unit_of, s.inputs()[j].name) + " (signal: " + comment_text(s.inputs()[j].signal.to_string()) + ")\n";
  }
  for (std::size_t k = 0; k < s.outputs().size(); ++k) {
    out += lead + comment_index(dae_octave ? "out" : "y", k, octave) + " " +
           comment_text(s.outputs()[k].name) + comment_unit(unit_of, s.outputs()[k].name) + "\n";
  }
  return out;
}

}  // namespace

CExport export_c(const EquationSystem& s, std::string_view prefix_view,
                 std::string_view header_file, const UnitOf& unit_of) {
  const std::string prefix = c_identifier(prefix_view);
  const std::string header_name = header_file.empty() ? prefix + ".h" : std::string(header_file);
  std::string upper;
  for (char c : prefix) upper += static_cast<char>(c >= 'a' && c <= 'z' ? c - 'a' + 'A' : c);
  const std::size_t n = s.states().size(), m = s.inputs().size(), p = s.outputs().size();
  const std::size_t nz = s.algebraic().size();
  const bool dae = s.is_dae();
  const Symbols sym = c_symbols(s, false);
  // The argument lists: a DAE's functions also take the algebraic values z.
  const std::string args = dae ? "double t, const double* x, const double* z, const double* u,\n"
                                 "    const double* du, const " +
                                     prefix + "_params* p"
                               : "double t, const double* x, const double* u, const double* du,\n"
                                 "    const " +
                                     prefix + "_params* p";

  CExport out;
  std::string& h = out.header;
  h += "/* " + prefix + ".h: state equations exported by libbondgraph. Self-contained C99. */\n";
  h += "#ifndef " + upper + "_H\n#define " + upper + "_H\n\n";
  h += "#define " + upper + "_NUM_STATES " + std::to_string(n) + "\n";
  if (dae) h += "#define " + upper + "_NUM_ALGEBRAIC " + std::to_string(nz) + "\n";
  h += "#define " + upper + "_NUM_INPUTS " + std::to_string(m) + "\n";
  h += "#define " + upper + "_NUM_OUTPUTS " + std::to_string(p) + "\n\n";
  h += "/*\n" + comment_names(s, " * ", false, unit_of) + " */\n\n";
  h += "typedef struct {\n";
  if (s.parameters().empty()) h += "  double unused; /* the model has no parameters */\n";
  for (const Parameter& par : s.parameters())
    h += "  double " + c_identifier(par.name) + "; /* " + comment_text(par.name) +
         comment_unit(unit_of, par.name) + " */\n";
  h += "} " + prefix + "_params;\n\n";
  h += "extern const " + prefix + "_params " + prefix + "_default_params;\n\n";
  if (!dae) {
    h += "/* xdot[n] = f(t, x, u); y[p] = g(t, x, u) unless y is NULL. du holds the input rates, "
         "or\n"
         " * NULL for zero rates; only models with storage in derivative causality read it. */\n";
    h += "void " + prefix + "_rhs(" + args + ", double* xdot, double* y);\n\n";
    h += "/* jac[i*n + j] = d f_i / d x_j, derived symbolically. */\n";
    h += "void " + prefix + "_jacobian(" + args + ", double* jac);\n\n";
  } else {
    // Kept in lines of their own so that a long prefix only lengthens the lines that name it.
    h += "/* A semi-explicit DAE: xdot = f(t, x, z, u), 0 = g(t, x, z, u), with the n states x\n"
         " * and the nz algebraic variables z listed above:\n"
         " *   n = " +
         upper + "_NUM_STATES, nz = " + upper +
         "_NUM_ALGEBRAIC.\n"
         " * z is an argument, not computed here. Either solve g = 0 for z at every evaluation\n"
         " * of f (Newton on the z columns of the g rows of " +
         prefix +
         "_jacobian,\n"
         " * warm-started at the last z), or integrate w = [x; z] with a DAE solver. For IDA,\n"
         " *   F(t, w, wp) = 0 with F[i] = wp[i] - xdot[i] (i < n), F[n + k] = res[k] (k < nz),\n"
         " * and its iteration matrix dF/dw + cj dF/dwp is cj I - jac in the x rows and x\n"
         " * columns, -jac in the x rows and z columns, and jac in the z rows. Initial values\n"
         " * must be consistent, g = 0 at t0 (IDACalcIC with IDA_YA_YDP_INIT, id = 1 for x and\n"
         " * 0 for z). du holds the input rates, or NULL for zero rates; only models with storage\n"
         " * in derivative causality read it. */\n\n";
    h += "/* xdot[n] = f(t, x, z, u); y[p] = the outputs unless y is NULL. */\n";
    h += "void " + prefix + "_rhs(" + args + ", double* xdot, double* y);\n\n";
    h +=
        "/* res[nz] = g(t, x, z, u): one residual per algebraic variable, zero at a solution. */\n";
    h += "void " + prefix + "_residual(" + args + ", double* res);\n\n";
    h += "/* jac[i*(n + nz) + j] = d F_i / d w_j for F = [f; g] and w = [x; z], row-major,\n"
         " * (n + nz) x (n + nz): rows 0..n-1 are f, rows n..n+nz-1 are g. Derived symbolically. "
         "*/\n";
    h += "void " + prefix + "_jacobian(" + args + ", double* jac);\n\n";
  }
  if (std::any_of(s.solved_loops().begin(), s.solved_loops().end(),
                  [](const SolvedLoop& l) { return !l.symbolic; })) {
    h += "/* Algebraic loops solved numerically are solved at every call, from p, by LU\n"
         " * decomposition with partial pivoting; a loop singular at p gives NaN in what depends "
         "on it. */\n\n";
  }
  if (!s.parameters().empty()) {
    if (const auto fixed = s.parameters_fixed()) {
      h +=
          wrapped("The parameters are fixed at " + prefix +
                      "_default_params: every function gives NaN for other values. Why: " + *fixed +
                      ".",
                  "/* ", " * ", " */") +
          "\n";
    }
  }
  h += "#endif\n";

  std::string& c = out.source;
  c += "/* " + prefix + ".c: state equations exported by libbondgraph. Self-contained C99. */\n";
  c += "#include \"" + header_name + "\"\n\n#include <math.h>\n#include <stddef.h>\n\n";
  c += "const " + prefix + "_params " + prefix + "_default_params = {";
  if (s.parameters().empty()) c += "0.0";
  for (std::size_t i = 0; i < s.parameters().size(); ++i) {
    c += (i ? ", " : "") + c_number(s.parameters()[i].value);
  }
  c += "};\n\n";
  const std::vector<Assignment> program = s.program();
  const std::vector<Unit> units = program_units(s, program);
  // A model whose parameters are fixed (EquationSystem::parameters_fixed()) refuses other values:
  // every function then gives NaN.
  const std::optional<std::string> fixed =
      s.parameters().empty() ? std::nullopt : s.parameters_fixed();
  auto refuse = [&](std::string& o, const std::string& array, std::size_t size, bool optional) {
    const std::string fill =
        "for (int k = 0; k < " + std::to_string(size) + "; ++k) " + array + "[k] = NAN;\n";
    if (size == 0) return;
    if (optional) {
      o += "    if (" + array + " != NULL) {\n      " + fill + "    }\n";
    } else {
      o += "    " + fill;
    }
  };
  auto guard = [&](std::string& o, const std::vector<std::pair<std::string, std::size_t>>& arrays,
                   const std::string& optional) {
    if (!fixed) return;
    o += "  if (bg_other_params(p)) {\n";
    for (const auto& [array, size] : arrays) refuse(o, array, size, array == optional);
    o += "    return;\n  }\n";
  };
  std::vector<bool> loop_used;
  for (const Unit& u : units) {
    if (u.loop != nullptr) loop_used.push_back(false);
  }
  // A loop solved in place: its right-hand sides, then bg_loop<i>, then its unknowns.
  auto emit_loop = [&](std::string& o, const Unit& u, const std::set<std::string>& needed) {
    const SolvedLoop& l = *u.loop;
    const std::string k = std::to_string(l.unknowns.size()), i = std::to_string(u.index);
    const std::string r = "bg_r" + i;
    o += "  double " + r + "[" + k + "] = {0.0};\n";
    for (std::size_t row = 0; row < l.rhs.size(); ++row) {
      if (l.rhs[row].is_number(0.0)) continue;
      o += "  " + r + "[" + std::to_string(row) + "] = " + print_c(l.rhs[row], sym) + ";\n";
    }
    o += "  bg_loop" + i + "(p, " + r + ", 1);\n";
    for (std::size_t row = 0; row < l.unknowns.size(); ++row) {
      if (needed.count(l.unknowns[row]) == 0) continue;
      o += "  const double " + c_identifier(l.unknowns[row]) + " = " + r + "[" +
           std::to_string(row) + "];\n";
    }
    loop_used[u.index] = true;
  };
  // Emits the program steps that the expressions in `uses` need, in order.
  auto body = [&](std::string& o, const std::vector<Expr>& uses) {
    std::set<std::string> needed;
    for (const Expr& e : uses) {
      for (const std::string& name : e.symbols()) needed.insert(name);
    }
    std::vector<const Unit*> kept;
    for (auto it = units.rbegin(); it != units.rend(); ++it) {
      const std::vector<std::string> writes = unit_writes(*it);
      if (std::none_of(writes.begin(), writes.end(),
                       [&](const std::string& name) { return needed.count(name) != 0; }))
        continue;
      for (const std::string& name : unit_reads(*it)) needed.insert(name);
      kept.push_back(&*it);
    }
    bool uses_rates = false;
    for (const InputVariable& in : s.inputs())
      uses_rates = uses_rates || needed.count("der_" + in.name) != 0;
    if (uses_rates) {
      o += "  static const double zero_rates[" + std::to_string(m) + "] = {0.0};\n";
      o += "  if (du == NULL) du = zero_rates;\n";
    }
    o += dae ? "  (void)t;\n  (void)x;\n  (void)z;\n  (void)u;\n  (void)du;\n  (void)p;\n"
             : "  (void)t;\n  (void)x;\n  (void)u;\n  (void)du;\n  (void)p;\n";
    for (auto it = kept.rbegin(); it != kept.rend(); ++it) {
      if ((*it)->loop != nullptr) {
        emit_loop(o, **it, needed);
        continue;
      }
      o += "  const double " + c_identifier((*it)->step->name) + " = " +
           print_c((*it)->step->value, sym) + ";\n";
    }
  };
  std::string functions;
  functions += "void " + prefix + "_rhs(" + args + ", double* xdot, double* y) {\n";
  guard(functions, {{"xdot", n}, {"y", p}}, "y");
  {
    std::vector<Expr> uses = s.state_derivatives();
    uses.insert(uses.end(), s.output_values().begin(), s.output_values().end());
    body(functions, uses);
  }
  for (std::size_t i = 0; i < n; ++i) {
    functions +=
        "  xdot[" + std::to_string(i) + "] = " + print_c(s.state_derivatives()[i], sym) + ";\n";
  }
  if (n == 0 && dae) functions += "  (void)xdot;\n";
  if (p > 0) {
    functions += "  if (y != NULL) {\n";
    for (std::size_t k = 0; k < p; ++k) {
      functions +=
          "    y[" + std::to_string(k) + "] = " + print_c(s.output_values()[k], sym) + ";\n";
    }
    functions += "  }\n";
  } else {
    functions += "  (void)y;\n";
  }
  functions += "}\n\n";

  std::vector<Expr> residuals;
  for (const AlgebraicVariable& z : s.algebraic()) residuals.push_back(z.residual);
  if (dae) {
    functions += "void " + prefix + "_residual(" + args + ", double* res) {\n";
    guard(functions, {{"res", nz}}, {});
    body(functions, residuals);
    for (std::size_t k = 0; k < nz; ++k)
      functions += "  res[" + std::to_string(k) + "] = " + print_c(residuals[k], sym) + ";\n";
    functions += "}\n\n";
  }

  // The Jacobian of f with respect to x; for a DAE of [f; g] with respect to [x; z].
  std::vector<std::string> wrt;
  for (const StateVariable& st : s.states()) wrt.push_back(st.name);
  for (const AlgebraicVariable& z : s.algebraic()) wrt.push_back(z.name);
  std::vector<Expr> rows = s.state_derivatives();
  rows.insert(rows.end(), residuals.begin(), residuals.end());
  const Tangents tg = tangents(units, wrt, rows);
  const std::size_t cols = wrt.size();
  functions += "void " + prefix + "_jacobian(" + args + ", double* jac) {\n";
  guard(functions, {{"jac", cols * cols}}, {});
  {
    std::vector<Expr> uses;
    for (const TangentStep& ts : tg.steps) {
      if (ts.loop == nullptr) uses.push_back(ts.assignment.value);
      for (const auto& row : ts.rhs) uses.insert(uses.end(), row.begin(), row.end());
    }
    for (const auto& row : tg.jacobian) {
      for (const auto& [j, e] : row) uses.push_back(e);
    }
    body(functions, uses);
  }
  for (const TangentStep& ts : tg.steps) {
    if (ts.loop == nullptr) {
      functions += "  const double " + ts.assignment.name + " = " +
                   print_c(ts.assignment.value, sym) + ";\n";
      continue;
    }
    // The loop's tangents: M dv/dw_j = dr/dw_j for every column j at once.
    const std::string i = std::to_string(ts.loop->index), d = "bg_dr" + i;
    const std::size_t k = ts.rhs.size(), nc = ts.columns.size();
    functions += "  double " + d + "[" + std::to_string(k * nc) + "] = {0.0};\n";
    for (std::size_t row = 0; row < k; ++row) {
      for (std::size_t col = 0; col < nc; ++col) {
        if (ts.rhs[row][col].is_number(0.0)) continue;
        functions += "  " + d + "[" + std::to_string(row * nc + col) +
                     "] = " + print_c(ts.rhs[row][col], sym) + ";\n";
      }
    }
    functions += "  bg_loop" + i + "(p, " + d + ", " + std::to_string(nc) + ");\n";
    for (std::size_t e = 0; e < ts.names.size(); ++e) {
      if (!ts.used[e]) continue;
      functions += "  const double " + ts.names[e] + " = " + d + "[" + std::to_string(e) + "];\n";
    }
    loop_used[ts.loop->index] = true;
  }
  if (cols > 0) {
    functions += "  for (int k = 0; k < " + std::to_string(cols * cols) + "; ++k) jac[k] = 0.0;\n";
  } else {
    functions += "  (void)jac;\n";
  }
  for (std::size_t i = 0; i < rows.size(); ++i) {
    for (const auto& [j, e] : tg.jacobian[i]) {
      functions += "  jac[" + std::to_string(i * cols + j) + "] = " + print_c(e, sym) + ";\n";
    }
  }
  functions += "}\n";

  c +=
      "static inline double bg_sign(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }\n";
  c += "static inline double bg_step(double v) { return v >= 0.0 ? 1.0 : 0.0; }\n\n";
  if (fixed) {
    c += "/* Whether p differs from " + prefix +
         "_default_params, which this model's parameters are fixed at\n"
         " * (see " +
         comment_text(header_name) + "). */\n";
    c += "static int bg_other_params(const " + prefix + "_params* p) {\n  return ";
    for (std::size_t i = 0; i < s.parameters().size(); ++i) {
      const std::string field = c_identifier(s.parameters()[i].name);
      c += (i ? " ||\n         " : "") + std::string("p->") + field + " != " + prefix +
           "_default_params." + field;
    }
    c += ";\n}\n\n";
  }
  if (std::find(loop_used.begin(), loop_used.end(), true) != loop_used.end()) {
    c += "/* Solves a x = b in place by LU decomposition with partial pivoting: a is n x n, "
         "row-major,\n"
         " * and is overwritten; b holds nrhs right-hand sides, b[i*nrhs + c], and receives the\n"
         " * solutions. A zero pivot (a singular matrix) makes every solution NaN. */\n";
    c += R"(static void bg_lu_solve(int n, double* a, double* b, int nrhs) {
  for (int k = 0; k < n; ++k) {
    int pivot = k;
    for (int i = k + 1; i < n; ++i) {
      if (fabs(a[i * n + k]) > fabs(a[pivot * n + k])) pivot = i;
    }
    if (!(fabs(a[pivot * n + k]) > 0.0)) {
      for (int i = 0; i < n * nrhs; ++i) b[i] = NAN;
      return;
    }
    if (pivot != k) {
      for (int j = 0; j < n; ++j) {
        const double s = a[k * n + j];
        a[k * n + j] = a[pivot * n + j];
        a[pivot * n + j] = s;
      }
      for (int c = 0; c < nrhs; ++c) {
        const double s = b[k * nrhs + c];
        b[k * nrhs + c] = b[pivot * nrhs + c];
        b[pivot * nrhs + c] = s;
      }
    }
    for (int i = k + 1; i < n; ++i) {
      const double l = a[i * n + k] / a[k * n + k];
      if (l == 0.0) continue;
      for (int j = k + 1; j < n; ++j) a[i * n + j] -= l * a[k * n + j];
      for (int c = 0; c < nrhs; ++c) b[i * nrhs + c] -= l * b[k * nrhs + c];
    }
  }
  for (int k = n - 1; k >= 0; --k) {
    for (int c = 0; c < nrhs; ++c) {
      double v = b[k * nrhs + c];
      for (int j = k + 1; j < n; ++j) v -= a[k * n + j] * b[j * nrhs + c];
      b[k * nrhs + c] = v / a[k * n + k];
    }
  }
}

)";
    for (const Unit& u : units) {
      if (u.loop == nullptr || !loop_used[u.index]) continue;
      const SolvedLoop& l = *u.loop;
      const std::size_t k = l.unknowns.size();
      std::string names;
      for (const std::string& v : l.unknowns) names += (names.empty() ? "" : ", ") + v;
      c += wrapped("The algebraic loop in " + names +
                       ", solved numerically: M v = r with M over the parameters, for nrhs "
                       "right-hand sides b[i*nrhs + c] in place.",
                   "/* ", " * ", " */");
      c += "static void bg_loop" + std::to_string(u.index) + "(const " + prefix +
           "_params* p, double* b, int nrhs) {\n";
      c += "  double m[" + std::to_string(k * k) + "] = {0.0};\n";
      bool reads_p = false;
      for (const SolvedLoop::Entry& en : l.matrix) {
        reads_p = reads_p || !en.value.symbols().empty();
        c += "  m[" + std::to_string(en.row * k + en.column) + "] = " + print_c(en.value, sym) +
             ";\n";
      }
      if (!reads_p) c += "  (void)p;\n";
      c += "  bg_lu_solve(" + std::to_string(k) + ", m, b, nrhs);\n}\n\n";
    }
  }
  c += functions;
  return out;
}

std::string export_octave(const EquationSystem& s, std::string_view function_name_view,
                          const UnitOf& unit_of) {
  const std::string name = c_identifier(function_name_view);
  const std::size_t n = s.states().size(), m = s.inputs().size(), p = s.outputs().size();
  const std::size_t nz = s.algebraic().size();
  const bool dae = s.is_dae();
  const Symbols sym = c_symbols(s, true);
  std::string o;
  if (!dae) {
    o += "function [xdot, y] = " + name + "(t, x, u, p)\n";
    o += "  % " + name + ": state equations exported by libbondgraph.\n";
    o += "  % xdot = " + name +
         "(t, x, u, p); u and p are optional (zero inputs, default parameters),\n";
    o += "  % so that ode45(@(t, x) " + name + "(t, x), tspan, x0) works. y holds the outputs.\n";
  } else {
    const std::string nn = std::to_string(n), nt = std::to_string(n + nz);
    auto count = [](std::size_t k, const char* what) {
      return std::to_string(k) + " " + what + (k == 1 ? "" : "s");
    };
    o += "function [res, out] = " + name + "(t, y, yp, u, p)\n";
    o += "  % " + name + ": a semi-explicit DAE exported by libbondgraph, xdot = f(t, x, z, u),\n";
    o += "  % 0 = g(t, x, z, u), in the implicit form of ode15i: res = F(t, y, yp) with\n";
    o += "  % y = [x; z] (" + count(n, "state") + ", then " + count(nz, "algebraic variable") +
         "), res = [yp(1:" + nn + ") - f; g].\n";
    o += "  % u and p are optional (zero inputs, default parameters); out holds the outputs.\n";
    o += "  %\n";
    o += "  % Initial values must be consistent (g = 0, yp(1:" + nn +
         ") = f). Give the states x0 and a guess\n";
    o += "  % z0 for the algebraic values near the wanted solution, and let decic solve the rest\n";
    o += "  % with the states held fixed:\n";
    o += "  %   y0 = [x0; z0]; yp0 = zeros(" + nt + ", 1);\n";
    o += "  %   [y0, yp0] = decic(@" + name + ", 0, y0, [ones(" + nn + ", 1); zeros(" +
         std::to_string(nz) + ", 1)], yp0, zeros(" + nt + ", 1));\n";
    o += "  %   [t, y] = ode15i(@" + name + ", [0, t_end], y0, yp0);\n";
    o += "  % With inputs or other parameters, pass @(t, y, yp) " + name +
         "(t, y, yp, u, p) to both.\n";
    o += "  % ode15i estimates the Jacobian by differences; the C export carries the exact "
         "one.\n";
  }
  o += "  %\n";
  o += comment_names(s, "  %   ", true, unit_of);
  o += "  if nargin < " + std::string(dae ? "4" : "3") + " || isempty(u)\n    u = zeros(" +
       std::to_string(m) + ", 1);\n  end\n";
  o += "  if nargin < " + std::string(dae ? "5" : "4") + " || isempty(p)\n";
  for (const Parameter& par : s.parameters()) {
    const std::string unit = comment_unit(unit_of, par.name);
    o += "    p." + c_identifier(par.name) + " = " + format_number(par.value) + ";" +
         (unit.empty() ? "" : "  %" + unit) + "\n";
  }
  if (s.parameters().empty()) o += "    p = struct();\n";
  o += "  end\n";
  if (dae) {
    o += "  x = y(1:" + std::to_string(n) + ");\n";
    o += "  z = y(" + std::to_string(n + 1) + ":" + std::to_string(n + nz) + ");\n";
  }
  if (!s.parameters().empty()) {
    if (const auto fixed = s.parameters_fixed()) {
      // Other values would not reach the program: refused.
      std::string differs;
      for (const Parameter& par : s.parameters()) {
        differs += (differs.empty() ? "" : " || ") + std::string("p.") + c_identifier(par.name) +
                   " ~= " + format_number(par.value);
      }
      std::string why;
      for (char ch : *fixed) why += ch == '\'' ? std::string("''") : std::string(1, ch);
      o += "  if " + differs + "\n";
      o += "    error('" + name + ": the parameters are fixed at their defaults: " + why + "');\n";
      o += "  end\n";
    }
  }
  if (m > 0) o += "  du = zeros(" + std::to_string(m) + ", 1);\n";
  const std::vector<Assignment> program = s.program();
  for (const Unit& u : program_units(s, program)) {
    if (u.step != nullptr) {
      o += "  " + c_identifier(u.step->name) + " = " + print_octave(u.step->value, sym) + ";\n";
      continue;
    }
    // A numerically solved loop, solved here from p: M v = r.
    const SolvedLoop& l = *u.loop;
    const std::string k = std::to_string(l.unknowns.size());
    std::string names;
    for (const std::string& v : l.unknowns) names += (names.empty() ? "" : ", ") + v;
    o += wrapped("The algebraic loop in " + names + ": M v = r, M over the parameters.", "  % ",
                 "  % ", "");
    o += "  bg_M = zeros(" + k + ", " + k + ");\n";
    for (const SolvedLoop::Entry& en : l.matrix) {
      o += "  bg_M(" + std::to_string(en.row + 1) + ", " + std::to_string(en.column + 1) +
           ") = " + print_octave(en.value, sym) + ";\n";
    }
    o += "  bg_r = zeros(" + k + ", 1);\n";
    for (std::size_t i = 0; i < l.rhs.size(); ++i) {
      if (l.rhs[i].is_number(0.0)) continue;
      o += "  bg_r(" + std::to_string(i + 1) + ") = " + print_octave(l.rhs[i], sym) + ";\n";
    }
    o += "  bg_v = bg_M \\ bg_r;\n";
    for (std::size_t i = 0; i < l.unknowns.size(); ++i) {
      o += "  " + c_identifier(l.unknowns[i]) + " = bg_v(" + std::to_string(i + 1) + ");\n";
    }
  }
  o += "  xdot = zeros(" + std::to_string(n) + ", 1);\n";
  for (std::size_t i = 0; i < n; ++i) {
    o += "  xdot(" + std::to_string(i + 1) + ") = " + print_octave(s.state_derivatives()[i], sym) +
         ";\n";
  }
  const std::string outputs = dae ? "out" : "y";
  o += "  " + outputs + " = zeros(" + std::to_string(p) + ", 1);\n";
  for (std::size_t k = 0; k < p; ++k) {
    o += "  " + outputs + "(" + std::to_string(k + 1) +
         ") = " + print_octave(s.output_values()[k], sym) + ";\n";
  }
  if (dae) {
    o += "  res = zeros(" + std::to_string(n + nz) + ", 1);\n";
    if (n > 0)
      o += "  res(1:" + std::to_string(n) + ") = yp(1:" + std::to_string(n) + ") - xdot;\n";
    for (std::size_t k = 0; k < nz; ++k) {
      o += "  res(" + std::to_string(n + k + 1) +
           ") = " + print_octave(s.algebraic()[k].residual, sym) + ";\n";
    }
  }
  o += "end\n";
  return o;
}

}  // namespace bondgraph
