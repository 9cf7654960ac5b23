#include "bondgraph/expression.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cassert>
#include <charconv>
#include <cmath>
#include <limits>
#include <span>
#include <unordered_set>

#include <boost/container/small_vector.hpp>

#include "bondgraph/diagnostic.hpp"
#include "simple_factor.hpp"

namespace bondgraph {

struct Expr::Node {
  Kind kind = Kind::kNumber;
  Function function = Function::kSin;
  double value = 0.0;
  std::string name;
  std::vector<Expr> operands;
  std::size_t hash = 0;
};

// Grants the free functions of this file access to the private node constructor.
struct ExprAccess {
  static Expr make(Expr::Node node) {
    std::size_t h = std::hash<int>{}(static_cast<int>(node.kind));
    auto mix = [&h](std::size_t v) { h ^= v + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2); };
    switch (node.kind) {
      case Expr::Kind::kNumber:
        mix(std::hash<double>{}(node.value == 0.0 ? 0.0 : node.value));  // +0 and −0 alike
        break;
      case Expr::Kind::kSymbol: mix(std::hash<std::string>{}(node.name)); break;
      case Expr::Kind::kCall: mix(static_cast<std::size_t>(node.function)); [[fallthrough]];
      default:
        for (const Expr& op : node.operands) mix(op.node_->hash);
    }
    node.hash = h;
    return Expr(std::make_shared<const Expr::Node>(std::move(node)));
  }
  static const Expr::Node& node(const Expr& e) { return *e.node_; }
  static const void* id(const Expr& e) { return e.node_.get(); }
};

namespace {

using Kind = Expr::Kind;

struct FunctionInfo {
  Function function;
  std::string_view name;
  int arity;
};

constexpr std::array kFunctions = {
    FunctionInfo{Function::kSin, "sin", 1},     FunctionInfo{Function::kCos, "cos", 1},
    FunctionInfo{Function::kTan, "tan", 1},     FunctionInfo{Function::kAsin, "asin", 1},
    FunctionInfo{Function::kAcos, "acos", 1},   FunctionInfo{Function::kAtan, "atan", 1},
    FunctionInfo{Function::kSinh, "sinh", 1},   FunctionInfo{Function::kCosh, "cosh", 1},
    FunctionInfo{Function::kTanh, "tanh", 1},   FunctionInfo{Function::kExp, "exp", 1},
    FunctionInfo{Function::kLog, "log", 1},     FunctionInfo{Function::kSqrt, "sqrt", 1},
    FunctionInfo{Function::kAbs, "abs", 1},     FunctionInfo{Function::kSign, "sign", 1},
    FunctionInfo{Function::kAtan2, "atan2", 2}, FunctionInfo{Function::kMin, "min", 2},
    FunctionInfo{Function::kMax, "max", 2},     FunctionInfo{Function::kStep, "step", 1},
};

const FunctionInfo& info(Function f) {
  return kFunctions.at(static_cast<std::size_t>(f));
}

double apply(Function f, const double* x) {
  switch (f) {
    case Function::kSin: return std::sin(x[0]);
    case Function::kCos: return std::cos(x[0]);
    case Function::kTan: return std::tan(x[0]);
    case Function::kAsin: return std::asin(x[0]);
    case Function::kAcos: return std::acos(x[0]);
    case Function::kAtan: return std::atan(x[0]);
    case Function::kSinh: return std::sinh(x[0]);
    case Function::kCosh: return std::cosh(x[0]);
    case Function::kTanh: return std::tanh(x[0]);
    case Function::kExp: return std::exp(x[0]);
    case Function::kLog: return std::log(x[0]);
    case Function::kSqrt: return std::sqrt(x[0]);
    case Function::kAbs: return std::fabs(x[0]);
    case Function::kSign: return x[0] > 0.0 ? 1.0 : (x[0] < 0.0 ? -1.0 : 0.0);
    case Function::kAtan2: return std::atan2(x[0], x[1]);
    case Function::kMin: return std::fmin(x[0], x[1]);
    case Function::kMax: return std::fmax(x[0], x[1]);
    case Function::kStep: return x[0] >= 0.0 ? 1.0 : 0.0;
  }
  return 0.0;  // unreachable: every enumerator is handled above
}

Expr make_number(double v) {
  Expr::Node n;
  n.kind = Kind::kNumber;
  n.value = v;
  return ExprAccess::make(std::move(n));
}

Expr make_nary(Kind kind, std::vector<Expr> operands) {
  Expr::Node n;
  n.kind = kind;
  n.operands = std::move(operands);
  return ExprAccess::make(std::move(n));
}

bool is_integer(double v) {
  return std::isfinite(v) && v == std::floor(v);
}

// A term of a sum as coefficient × rest (rest is 1 for a pure number).
std::pair<double, Expr> split_coefficient(const Expr& term) {
  if (term.is_number()) return {term.value(), Expr(1.0)};
  if (term.kind() == Kind::kMul) {
    auto ops = term.operands();
    if (ops.front().is_number()) {
      if (ops.size() == 2) return {ops.front().value(), ops[1]};
      return {ops.front().value(), make_nary(Kind::kMul, {ops.begin() + 1, ops.end()})};
    }
  }
  return {1.0, term};
}

// A factor of a product as base ^ exponent.
std::pair<Expr, Expr> split_power(const Expr& factor) {
  if (factor.kind() == Kind::kPow) return {factor.operands()[0], factor.operands()[1]};
  return {factor, Expr(1.0)};
}

// Groups equal expressions in order of first appearance. Sums and products are mostly short, so
// a linear scan over hashes serves them; a hash index is built only past kScanLimit keys.
class Grouper {
 public:
  std::size_t index_of(const Expr& e) {
    const std::size_t h = e.hash();
    if (keys_.size() < kScanLimit) {
      for (std::size_t i = 0; i < keys_.size(); ++i) {
        if (hashes_[i] == h && keys_[i].identical(e)) return i;
      }
    } else {
      if (index_.empty()) {
        for (std::size_t i = 0; i < keys_.size(); ++i) index_.emplace(hashes_[i], i);
      }
      auto [first, last] = index_.equal_range(h);
      for (auto it = first; it != last; ++it) {
        if (keys_[it->second].identical(e)) return it->second;
      }
      index_.emplace(h, keys_.size());
    }
    keys_.push_back(e);
    hashes_.push_back(h);
    return keys_.size() - 1;
  }
  [[nodiscard]] const Expr& key(std::size_t i) const { return keys_[i]; }

 private:
  static constexpr std::size_t kScanLimit = 16;
  std::unordered_multimap<std::size_t, std::size_t> index_;
  // Inline storage: building a short sum or product allocates nothing here.
  boost::container::small_vector<Expr, 8> keys_;
  boost::container::small_vector<std::size_t, 8> hashes_;
};

}  // namespace

std::string_view function_name(Function function) {
  return info(function).name;
}

std::optional<Function> function_from_name(std::string_view name) {
  for (const auto& f : kFunctions) {
    if (f.name == name) return f.function;
  }
  return std::nullopt;
}

int function_arity(Function function) {
  return info(function).arity;
}

double apply_function(Function function, const double* args) {
  return apply(function, args);
}

std::string format_number(double value) {
  if (value == 0.0) return "0";  // also −0
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  std::array<char, 64> buf{};
  auto result = std::to_chars(buf.data(), buf.data() + buf.size(), value);
  return {buf.data(), result.ptr};
}

Expr::Expr() : Expr(0.0) {}

Expr::Expr(double value) {
  // The numbers every model is full of share one node each (immutable, so sharing is safe).
  static const Expr zero = make_number(0.0);
  static const Expr one = make_number(1.0);
  static const Expr minus_one = make_number(-1.0);
  if (value == 0.0 && !std::signbit(value)) {
    node_ = zero.node_;
  } else if (value == 1.0) {
    node_ = one.node_;
  } else if (value == -1.0) {
    node_ = minus_one.node_;
  } else {
    node_ = make_number(value).node_;
  }
}

Expr Expr::symbol(std::string name) {
  if (name.empty()) throw Error("a symbol needs a name");
  Node n;
  n.kind = Kind::kSymbol;
  n.name = std::move(name);
  return ExprAccess::make(std::move(n));
}

Expr Expr::call(Function function, std::vector<Expr> args) {
  if (static_cast<int>(args.size()) != function_arity(function)) {
    throw Error(std::string(function_name(function)) + " takes " +
                std::to_string(function_arity(function)) + " argument(s), got " +
                std::to_string(args.size()));
  }
  if (std::all_of(args.begin(), args.end(), [](const Expr& a) { return a.is_number(); })) {
    std::array<double, 2> x{};
    for (std::size_t i = 0; i < args.size(); ++i) x[i] = args[i].value();
    double v = apply(function, x.data());
    if (std::isfinite(v)) return v;
  }
  Node n;
  n.kind = Kind::kCall;
  n.function = function;
  n.operands = std::move(args);
  return ExprAccess::make(std::move(n));
}

Expr::Kind Expr::kind() const {
  return node_->kind;
}
bool Expr::is_number(double value) const {
  return is_number() && node_->value == value;
}
double Expr::value() const {
  assert(is_number());
  return node_->value;
}
const std::string& Expr::name() const {
  assert(is_symbol());
  return node_->name;
}
Function Expr::function() const {
  assert(kind() == Kind::kCall);
  return node_->function;
}
std::span<const Expr> Expr::operands() const {
  return node_->operands;
}
std::size_t Expr::hash() const {
  return node_->hash;
}

bool Expr::identical(const Expr& other) const {
  if (node_ == other.node_) return true;
  const Node& a = *node_;
  const Node& b = *other.node_;
  if (a.hash != b.hash || a.kind != b.kind || a.operands.size() != b.operands.size()) return false;
  switch (a.kind) {
    case Kind::kNumber: return a.value == b.value;
    case Kind::kSymbol: return a.name == b.name;
    case Kind::kCall:
      if (a.function != b.function) return false;
      break;
    default: break;
  }
  for (std::size_t i = 0; i < a.operands.size(); ++i) {
    if (!a.operands[i].identical(b.operands[i])) return false;
  }
  return true;
}

Expr sum(std::vector<Expr> terms) {
  // Flatten nested sums, then collect like terms: 2*x + 3*x → 5*x, numbers into one constant.
  const bool nested =
      std::any_of(terms.begin(), terms.end(), [](const Expr& t) { return t.kind() == Kind::kAdd; });
  std::vector<Expr> flat;
  if (nested) {
    for (Expr& t : terms) {
      if (t.kind() == Kind::kAdd) {
        flat.insert(flat.end(), t.operands().begin(), t.operands().end());
      } else {
        flat.push_back(std::move(t));
      }
    }
  }
  const std::vector<Expr>& all = nested ? flat : terms;
  double constant = 0.0;
  Grouper groups;
  boost::container::small_vector<double, 8> coefficients;
  for (const Expr& t : all) {
    if (t.is_number()) {
      constant += t.value();
      continue;
    }
    auto [c, rest] = split_coefficient(t);
    std::size_t g = groups.index_of(rest);
    if (g == coefficients.size()) coefficients.push_back(0.0);
    coefficients[g] += c;
  }
  std::vector<Expr> out;
  out.reserve(coefficients.size() + 1);
  for (std::size_t g = 0; g < coefficients.size(); ++g) {
    const double c = coefficients[g];
    const Expr& rest = groups.key(g);
    if (c == 0.0) continue;
    if (c == 1.0) {
      out.push_back(rest);
    } else if (rest.kind() == Kind::kMul) {
      std::vector<Expr> f{Expr(c)};
      f.insert(f.end(), rest.operands().begin(), rest.operands().end());
      out.push_back(make_nary(Kind::kMul, std::move(f)));
    } else {
      out.push_back(make_nary(Kind::kMul, {Expr(c), rest}));
    }
  }
  if (constant != 0.0 || std::isnan(constant)) out.emplace_back(constant);
  if (out.empty()) return 0.0;
  if (out.size() == 1) return out.front();
  return make_nary(Kind::kAdd, std::move(out));
}

Expr pow(const Expr& base, const Expr& exponent) {
  if (exponent.is_number(0.0)) return 1.0;
  if (exponent.is_number(1.0)) return base;
  if (base.is_number(1.0)) return 1.0;
  if (base.is_number() && exponent.is_number()) {
    double v = std::pow(base.value(), exponent.value());
    if (std::isfinite(v)) return v;
  }
  if (exponent.is_number() && is_integer(exponent.value())) {
    // (x^a)^n = x^(a n) and (x y)^n = x^n y^n hold for every integer n.
    if (base.kind() == Kind::kPow) return pow(base.operands()[0], base.operands()[1] * exponent);
    if (base.kind() == Kind::kMul) {
      std::vector<Expr> f;
      for (const Expr& op : base.operands()) f.push_back(pow(op, exponent));
      return product(std::move(f));
    }
  }
  return make_nary(Kind::kPow, {base, exponent});
}

namespace {

// What the general product below makes of a · b in the cases the derivation and the exports
// build by the million (a coefficient times a bond variable), without its grouping: a number,
// a symbol or a symbol's power (never to the power 0 or 1: pow() folds those) times a symbol
// that is not that symbol. Nothing otherwise.
std::optional<Expr> simple_product(const Expr& a, const Expr& b) {
  if (!b.is_symbol()) return std::nullopt;
  if (a.is_number()) {
    const double c = a.value();
    if (c == 0.0) return Expr(0.0);
    if (c == 1.0) return b;
    return make_nary(Kind::kMul, {Expr(c), b});
  }
  const Expr* base = detail::symbol_or_power_base(a);
  if (base == nullptr || base->identical(b)) return std::nullopt;
  return make_nary(Kind::kMul, {a, b});
}

}  // namespace

Expr product(std::vector<Expr> factors) {
  if (factors.size() == 2) {
    if (std::optional<Expr> p = simple_product(factors[0], factors[1])) return *std::move(p);
  }
  // Flatten nested products, multiply numbers, add exponents of equal bases: x * x^2 → x^3.
  double coefficient = 1.0;
  Grouper bases;
  boost::container::small_vector<Expr, 8> exponents;
  bool divides_by_zero = false;  // 0^-n, kept as it is: 0 times it is no number, not 0
  auto add_factor = [&](const Expr& f) {
    if (f.is_number()) {
      coefficient *= f.value();
      return;
    }
    if (f.kind() == Kind::kPow && f.operands()[0].is_number(0.0) && f.operands()[1].is_number() &&
        f.operands()[1].value() < 0.0) {
      divides_by_zero = true;
    }
    auto [b, e] = split_power(f);
    std::size_t g = bases.index_of(b);
    if (g == exponents.size()) {
      exponents.push_back(e);
    } else {
      exponents[g] = sum({exponents[g], e});
    }
  };
  for (const Expr& f : factors) {
    if (f.kind() == Kind::kMul) {
      for (const Expr& op : f.operands()) add_factor(op);
    } else {
      add_factor(f);
    }
  }
  if (coefficient == 0.0) return divides_by_zero ? std::numeric_limits<double>::quiet_NaN() : 0.0;
  std::vector<Expr> out;
  out.reserve(exponents.size() + 1);
  for (std::size_t g = 0; g < exponents.size(); ++g) {
    Expr p = pow(bases.key(g), exponents[g]);
    if (p.is_number()) {
      coefficient *= p.value();
    } else if (p.kind() == Kind::kMul) {  // a power that distributed over a product
      for (const Expr& op : p.operands()) {
        if (op.is_number()) {
          coefficient *= op.value();
        } else {
          out.push_back(op);
        }
      }
    } else {
      out.push_back(p);
    }
  }
  if (coefficient == 0.0) return 0.0;
  if (out.empty()) return coefficient;
  if (out.size() == 1 && out.front().kind() == Kind::kAdd && coefficient != 1.0) {
    // A number times a sum is distributed, so that signs and constants end up on the terms:
    // −(x + y) → −x − y, 2(x + 1) → 2x + 2.
    std::vector<Expr> terms;
    for (const Expr& t : out.front().operands()) terms.push_back(product({Expr(coefficient), t}));
    return sum(std::move(terms));
  }
  if (coefficient != 1.0) out.insert(out.begin(), Expr(coefficient));
  if (out.size() == 1) return out.front();
  return make_nary(Kind::kMul, std::move(out));
}

Expr operator+(const Expr& a, const Expr& b) {
  return sum({a, b});
}
Expr operator-(const Expr& a, const Expr& b) {
  return sum({a, -b});
}
Expr operator*(const Expr& a, const Expr& b) {
  return product({a, b});
}
Expr operator/(const Expr& a, const Expr& b) {
  return product({a, pow(b, -1.0)});
}

namespace {

// `e` as a list of monomials (products with no sum inside), or nullopt when there would be more
// than `limit`: products distributed over sums, small whole powers of sums multiplied out.
std::optional<std::vector<Expr>> monomials(const Expr& e, std::size_t limit) {
  switch (e.kind()) {
    case Kind::kAdd: {
      std::vector<Expr> out;
      for (const Expr& t : e.operands()) {
        auto m = monomials(t, limit);
        if (!m || out.size() + m->size() > limit) return std::nullopt;
        out.insert(out.end(), m->begin(), m->end());
      }
      return out;
    }
    case Kind::kMul: {
      std::vector<Expr> out{Expr(1.0)};
      for (const Expr& f : e.operands()) {
        auto m = monomials(f, limit);
        if (!m || out.size() * m->size() > limit) return std::nullopt;
        std::vector<Expr> next;
        for (const Expr& a : out) {
          for (const Expr& b : *m) next.push_back(a * b);
        }
        out = std::move(next);
      }
      return out;
    }
    case Kind::kPow: {
      const Expr& base = e.operands()[0];
      const Expr& exponent = e.operands()[1];
      if (base.kind() != Kind::kAdd || !exponent.is_number() || !is_integer(exponent.value()) ||
          exponent.value() < 2.0 || exponent.value() > 4.0)
        return std::vector<Expr>{e};
      std::vector<Expr> factors(static_cast<std::size_t>(exponent.value()), base);
      return monomials(make_nary(Kind::kMul, std::move(factors)), limit);
    }
    default: return std::vector<Expr>{e};
  }
}

// A monomial with its factors in one order (numbers first, then by text), so that equal
// monomials are the same tree and a sum collects them: T*J2 and J2*T.
Expr sorted_monomial(const Expr& m) {
  if (m.kind() != Kind::kMul) return m;
  std::vector<std::pair<std::string, Expr>> keyed;
  for (const Expr& f : m.operands()) keyed.emplace_back(f.is_number() ? "" : f.to_string(), f);
  std::stable_sort(keyed.begin(), keyed.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<Expr> factors;
  for (auto& [key, f] : keyed) factors.push_back(std::move(f));
  return product(std::move(factors));
}

// The numerator of a sum put over one denominator, multiplied out and its like terms collected
// when that is smaller: T*(J2 + J1) - J2*T → J1*T.
Expr collected(const Expr& numerator) {
  constexpr std::size_t kMaxMonomials = 32;
  const auto m = monomials(numerator, kMaxMonomials);
  if (!m || m->size() < 2) return numerator;
  std::vector<Expr> terms;
  for (const Expr& t : *m) terms.push_back(sorted_monomial(t));
  Expr expanded = sum(std::move(terms));
  return expanded.node_count() < numerator.node_count() ? expanded : numerator;
}

}  // namespace

Expr together(const Expr& e) {
  switch (e.kind()) {
    case Kind::kNumber:
    case Kind::kSymbol: return e;
    case Kind::kCall: {
      std::vector<Expr> args;
      for (const Expr& a : e.operands()) args.push_back(together(a));
      return Expr::call(e.function(), std::move(args));
    }
    case Kind::kPow: return pow(together(e.operands()[0]), e.operands()[1]);
    case Kind::kMul: {
      std::vector<Expr> f;
      for (const Expr& a : e.operands()) f.push_back(together(a));
      return product(std::move(f));
    }
    case Kind::kAdd: break;
  }
  // A sum: split each term into its factors and its denominator (powers with negative integer
  // exponents); the common denominator takes each base at its highest power.
  struct Term {
    std::vector<Expr> numerator;
    std::vector<std::pair<Expr, double>> denominator;
  };
  std::vector<Term> terms;
  std::vector<std::pair<Expr, double>> common;
  auto find = [](std::vector<std::pair<Expr, double>>& v, const Expr& base) {
    return std::find_if(v.begin(), v.end(), [&](const auto& p) { return p.first.identical(base); });
  };
  for (const Expr& op : e.operands()) {
    const Expr t = together(op);
    Term term;
    const std::span<const Expr> factors =
        t.kind() == Kind::kMul ? t.operands() : std::span<const Expr>(&t, 1);
    for (const Expr& f : factors) {
      if (f.kind() == Kind::kPow && f.operands()[1].is_number() && f.operands()[1].value() < 0.0 &&
          is_integer(f.operands()[1].value())) {
        const Expr& base = f.operands()[0];
        const double power = -f.operands()[1].value();
        term.denominator.emplace_back(base, power);
        if (auto it = find(common, base); it == common.end()) {
          common.emplace_back(base, power);
        } else {
          it->second = std::max(it->second, power);
        }
      } else {
        term.numerator.push_back(f);
      }
    }
    terms.push_back(std::move(term));
  }
  if (common.empty()) {
    std::vector<Expr> plain;
    for (Term& t : terms) plain.push_back(product(std::move(t.numerator)));
    return sum(std::move(plain));
  }
  std::vector<Expr> numerator;
  for (Term& t : terms) {
    for (const auto& [base, power] : common) {
      const auto it = find(t.denominator, base);
      const double missing = power - (it == t.denominator.end() ? 0.0 : it->second);
      if (missing > 0.0) t.numerator.push_back(pow(base, missing));
    }
    numerator.push_back(product(std::move(t.numerator)));
  }
  std::vector<Expr> denominator;
  for (const auto& [base, power] : common) denominator.push_back(pow(base, power));
  return collected(sum(std::move(numerator))) / product(std::move(denominator));
}
Expr operator-(const Expr& a) {
  return product({Expr(-1.0), a});
}

Expr sin(const Expr& x) {
  return Expr::call(Function::kSin, {x});
}
Expr cos(const Expr& x) {
  return Expr::call(Function::kCos, {x});
}
Expr tan(const Expr& x) {
  return Expr::call(Function::kTan, {x});
}
Expr exp(const Expr& x) {
  return Expr::call(Function::kExp, {x});
}
Expr log(const Expr& x) {
  return Expr::call(Function::kLog, {x});
}
Expr sqrt(const Expr& x) {
  return Expr::call(Function::kSqrt, {x});
}
Expr abs(const Expr& x) {
  return Expr::call(Function::kAbs, {x});
}
Expr sign(const Expr& x) {
  return Expr::call(Function::kSign, {x});
}
Expr tanh(const Expr& x) {
  return Expr::call(Function::kTanh, {x});
}

double Expr::evaluate(const std::function<double(const std::string&)>& lookup) const {
  const Node& n = *node_;
  switch (n.kind) {
    case Kind::kNumber: return n.value;
    case Kind::kSymbol: return lookup(n.name);
    case Kind::kAdd: {
      double s = 0.0;
      for (const Expr& op : n.operands) s += op.evaluate(lookup);
      return s;
    }
    case Kind::kMul: {
      double p = 1.0;
      for (const Expr& op : n.operands) p *= op.evaluate(lookup);
      return p;
    }
    case Kind::kPow: {
      const double b = n.operands[0].evaluate(lookup);
      const Expr& e = n.operands[1];
      if (e.is_number(-1.0)) return 1.0 / b;
      if (e.is_number(2.0)) return b * b;
      return std::pow(b, e.evaluate(lookup));
    }
    case Kind::kCall: {
      std::array<double, 2> x{};
      for (std::size_t i = 0; i < n.operands.size(); ++i) x[i] = n.operands[i].evaluate(lookup);
      return apply(n.function, x.data());
    }
  }
  return 0.0;  // unreachable
}

double Expr::evaluate(const std::unordered_map<std::string, double>& values) const {
  return evaluate([&values](const std::string& name) {
    auto it = values.find(name);
    if (it == values.end()) throw EvaluationError("unknown symbol '" + name + "'");
    return it->second;
  });
}

void Expr::for_each_symbol(const std::function<void(const std::string&)>& visit) const {
  // Most expressions are small trees: they are walked as they are, without remembering the
  // nodes seen (a set of them was most of the cost), their symbols noted on the stack (no
  // allocation below 16) and visited once the walk is done. One that turns out larger may share
  // nodes, and a walk of shared nodes can grow exponentially: it is walked again, each node once.
  {
    constexpr std::size_t kSmall = 64;
    boost::container::small_vector<const Node*, 32> pending{node_.get()};
    boost::container::small_vector<const std::string*, 16> names;
    std::size_t visited = 0;
    while (!pending.empty() && visited <= kSmall) {
      const Node* n = pending.back();
      pending.pop_back();
      ++visited;
      if (n->kind == Kind::kSymbol) names.push_back(&n->name);
      for (const Expr& op : n->operands) pending.push_back(op.node_.get());
    }
    if (pending.empty()) {
      for (const std::string* name : names) visit(*name);
      return;
    }
  }
  std::unordered_set<const void*> seen;
  std::vector<const Expr*> stack{this};
  while (!stack.empty()) {
    const Expr* e = stack.back();
    stack.pop_back();
    if (!seen.insert(ExprAccess::id(*e)).second) continue;
    if (e->is_symbol()) visit(e->name());
    for (const Expr& op : e->operands()) stack.push_back(&op);
  }
}

std::set<std::string> Expr::symbols() const {
  std::set<std::string> out;
  for_each_symbol([&out](const std::string& name) { out.insert(name); });
  return out;
}

bool Expr::depends_on(std::string_view symbol) const {
  if (is_symbol()) return name() == symbol;
  return std::any_of(operands().begin(), operands().end(),
                     [symbol](const Expr& op) { return op.depends_on(symbol); });
}

std::size_t Expr::node_count() const {
  std::unordered_set<const void*> seen;
  std::vector<const Expr*> stack{this};
  while (!stack.empty()) {
    const Expr* e = stack.back();
    stack.pop_back();
    if (!seen.insert(ExprAccess::id(*e)).second) continue;
    for (const Expr& op : e->operands()) stack.push_back(&op);
  }
  return seen.size();
}

namespace {

// Rebuilds a node of the same kind from new operands, re-simplifying.
Expr rebuild(const Expr& e, std::vector<Expr> ops) {
  switch (e.kind()) {
    case Kind::kAdd: return sum(std::move(ops));
    case Kind::kMul: return product(std::move(ops));
    case Kind::kPow: return pow(ops[0], ops[1]);
    case Kind::kCall: return Expr::call(e.function(), std::move(ops));
    default: return e;
  }
}

template <typename Leaf>
Expr transform(const Expr& e, std::unordered_map<const void*, Expr>& memo, const Leaf& leaf) {
  if (auto it = memo.find(ExprAccess::id(e)); it != memo.end()) return it->second;
  Expr out = e;
  if (e.is_symbol()) {
    out = leaf(e);
  } else if (!e.operands().empty()) {
    std::vector<Expr> ops;
    ops.reserve(e.operands().size());
    bool changed = false;
    for (const Expr& op : e.operands()) {
      ops.push_back(transform(op, memo, leaf));
      changed = changed || ExprAccess::id(ops.back()) != ExprAccess::id(op);
    }
    if (changed) out = rebuild(e, std::move(ops));
  }
  memo.emplace(ExprAccess::id(e), out);
  return out;
}

Expr differentiate(const Expr& e, std::string_view x, std::unordered_map<const void*, Expr>& memo) {
  if (auto it = memo.find(ExprAccess::id(e)); it != memo.end()) return it->second;
  auto d = [&](const Expr& sub) { return differentiate(sub, x, memo); };
  Expr out;
  auto ops = e.operands();
  switch (e.kind()) {
    case Kind::kNumber: out = 0.0; break;
    case Kind::kSymbol: out = e.name() == x ? 1.0 : 0.0; break;
    case Kind::kAdd: {
      std::vector<Expr> terms;
      for (const Expr& op : ops) terms.push_back(d(op));
      out = sum(std::move(terms));
      break;
    }
    case Kind::kMul: {
      std::vector<Expr> terms;
      for (std::size_t i = 0; i < ops.size(); ++i) {
        Expr di = d(ops[i]);
        if (di.is_number(0.0)) continue;
        std::vector<Expr> f(ops.begin(), ops.end());
        f[i] = di;
        terms.push_back(product(std::move(f)));
      }
      out = sum(std::move(terms));
      break;
    }
    case Kind::kPow: {
      const Expr& b = ops[0];
      const Expr& n = ops[1];
      Expr db = d(b);
      Expr dn = d(n);
      if (dn.is_number(0.0)) {
        out = product({n, pow(b, n - 1.0), db});
      } else {
        out = pow(b, n) * (dn * log(b) + n * db / b);
      }
      break;
    }
    case Kind::kCall: {
      const Expr& u = ops[0];
      Expr du = d(u);
      switch (e.function()) {
        case Function::kSin: out = cos(u) * du; break;
        case Function::kCos: out = -sin(u) * du; break;
        case Function::kTan: out = (1.0 + pow(tan(u), 2.0)) * du; break;
        case Function::kAsin: out = du / sqrt(1.0 - pow(u, 2.0)); break;
        case Function::kAcos: out = -du / sqrt(1.0 - pow(u, 2.0)); break;
        case Function::kAtan: out = du / (1.0 + pow(u, 2.0)); break;
        case Function::kSinh: out = Expr::call(Function::kCosh, {u}) * du; break;
        case Function::kCosh: out = Expr::call(Function::kSinh, {u}) * du; break;
        case Function::kTanh: out = (1.0 - pow(tanh(u), 2.0)) * du; break;
        case Function::kExp: out = e * du; break;
        case Function::kLog: out = du / u; break;
        case Function::kSqrt: out = du / (2.0 * e); break;
        case Function::kAbs: out = sign(u) * du; break;
        case Function::kSign:
        case Function::kStep: out = 0.0; break;
        case Function::kAtan2: {
          const Expr& v = ops[1];
          out = (v * du - u * d(v)) / (pow(u, 2.0) + pow(v, 2.0));
          break;
        }
        case Function::kMin:
        case Function::kMax: {
          // max(u, v) = (u + v + |u − v|)/2, min(u, v) = (u + v − |u − v|)/2
          const Expr& v = ops[1];
          Expr dv = d(v);
          double s = e.function() == Function::kMax ? 1.0 : -1.0;
          out = 0.5 * (du + dv + s * sign(u - v) * (du - dv));
          break;
        }
      }
      break;
    }
  }
  memo.emplace(ExprAccess::id(e), out);
  return out;
}

// Precedence levels for the printer.
constexpr int kPrecSum = 1;
constexpr int kPrecProduct = 2;
constexpr int kPrecPower = 3;
constexpr int kPrecAtom = 4;

}  // namespace

int print_precedence(const Expr& e) {
  switch (e.kind()) {
    case Kind::kAdd: return kPrecSum;
    case Kind::kMul: return kPrecProduct;
    case Kind::kPow: return kPrecPower;
    case Kind::kNumber: return e.value() < 0.0 ? kPrecSum : kPrecAtom;
    default: return kPrecAtom;
  }
}

namespace {

void print(const Expr& e, std::string& out);

void print_at(const Expr& e, int min_prec, std::string& out) {
  if (print_precedence(e) < min_prec) {
    out += '(';
    print(e, out);
    out += ')';
  } else {
    print(e, out);
  }
}

// Prints a product whose numeric coefficient is `coefficient` (its sign already handled by the
// caller when `coefficient` is negative and `absolute` is set).
void print_product(std::span<const Expr> factors, std::string& out) {
  std::vector<Expr> numerator;
  std::vector<Expr> denominator;
  for (const Expr& f : factors) {
    if (f.kind() == Kind::kPow && f.operands()[1].is_number() && f.operands()[1].value() < 0.0) {
      denominator.push_back(pow(f.operands()[0], -f.operands()[1].value()));
    } else {
      numerator.push_back(f);
    }
  }
  if (numerator.empty()) {
    out += '1';
  } else if (numerator.size() == 1 && numerator[0].is_number() && numerator[0].value() < 0.0) {
    out += format_number(numerator[0].value());
  } else {
    for (std::size_t i = 0; i < numerator.size(); ++i) {
      if (i > 0) out += '*';
      if (i == 0 && numerator[i].is_number()) {
        out += format_number(numerator[i].value());
      } else {
        print_at(numerator[i], kPrecProduct, out);
      }
    }
  }
  if (denominator.empty()) return;
  out += '/';
  if (denominator.size() == 1) {
    print_at(denominator[0], kPrecPower, out);
  } else {
    out += '(';
    print_product(denominator, out);
    out += ')';
  }
}

void print(const Expr& e, std::string& out) {
  switch (e.kind()) {
    case Kind::kNumber: out += format_number(e.value()); return;
    case Kind::kSymbol: out += e.name(); return;
    case Kind::kAdd: {
      bool first = true;
      for (const Expr& term : e.operands()) {
        auto [c, rest] = split_coefficient(term);
        const bool negative = c < 0.0;
        if (first) {
          if (negative) out += '-';
        } else {
          out += negative ? " - " : " + ";
        }
        first = false;
        const double magnitude = std::fabs(c);
        if (rest.is_number(1.0)) {
          out += format_number(magnitude);
        } else if (magnitude == 1.0) {
          if (rest.kind() == Kind::kMul) {
            print_product(rest.operands(), out);
          } else {
            print_at(rest, kPrecProduct, out);
          }
        } else {
          std::vector<Expr> f{Expr(magnitude)};
          if (rest.kind() == Kind::kMul) {
            f.insert(f.end(), rest.operands().begin(), rest.operands().end());
          } else {
            f.push_back(rest);
          }
          print_product(f, out);
        }
      }
      return;
    }
    case Kind::kMul: {
      auto ops = e.operands();
      if (ops.front().is_number(-1.0)) {
        out += '-';
        std::vector<Expr> rest(ops.begin() + 1, ops.end());
        if (rest.size() == 1) {
          print_at(rest[0], kPrecPower, out);
        } else {
          print_product(rest, out);
        }
        return;
      }
      print_product(ops, out);
      return;
    }
    case Kind::kPow: {
      const Expr& b = e.operands()[0];
      const Expr& n = e.operands()[1];
      if (n.is_number() && n.value() < 0.0) {
        print_product(std::span<const Expr>(&e, 1), out);
        return;
      }
      print_at(b, kPrecAtom, out);
      out += '^';
      print_at(n, kPrecAtom, out);
      return;
    }
    case Kind::kCall: {
      out += function_name(e.function());
      out += '(';
      bool first = true;
      for (const Expr& a : e.operands()) {
        if (!first) out += ", ";
        first = false;
        print(a, out);
      }
      out += ')';
      return;
    }
  }
}

}  // namespace

Expr Expr::substitute(const std::map<std::string, Expr, std::less<>>& replacements) const {
  std::unordered_map<const void*, Expr> memo;
  return transform(*this, memo, [&replacements](const Expr& s) {
    auto it = replacements.find(s.name());
    return it == replacements.end() ? s : it->second;
  });
}

Expr Expr::substitute(const std::function<std::optional<Expr>(const std::string&)>& lookup) const {
  std::unordered_map<const void*, Expr> memo;
  return transform(*this, memo, [&lookup](const Expr& s) {
    std::optional<Expr> v = lookup(s.name());
    return v ? *v : s;
  });
}

Expr Expr::derivative(std::string_view symbol) const {
  std::unordered_map<const void*, Expr> memo;
  return differentiate(*this, symbol, memo);
}

std::string Expr::to_string() const {
  std::string out;
  print(*this, out);
  return out;
}

std::string first_jump(const Expr& e, const std::function<bool(const std::string&)>& moves) {
  std::vector<const Expr*> todo{&e};
  while (!todo.empty()) {
    const Expr* x = todo.back();
    todo.pop_back();
    if (x->kind() == Expr::Kind::kCall &&
        (x->function() == Function::kStep || x->function() == Function::kSign)) {
      const std::set<std::string> names = x->operands()[0].symbols();
      if (std::any_of(names.begin(), names.end(), moves)) return x->to_string();
    }
    for (const Expr& op : x->operands()) todo.push_back(&op);
  }
  return {};
}

}  // namespace bondgraph
