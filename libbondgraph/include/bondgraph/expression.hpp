#pragma once
/// @file
/// Immutable symbolic expressions: numbers, symbols, sums, products, powers and functions.
///
/// Sums and products are n-ary and kept flat; subtraction is a sum with a −1 coefficient and
/// division a product with a −1 power, so that simplification works on one canonical shape and
/// the printer turns it back into `a - b` and `a/b`. Nodes are shared, never copied: an
/// expression that appears in many equations is stored once.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace bondgraph {

/// The functions an expression may call. All are real-valued functions of real arguments.
enum class Function : std::uint8_t {
  kSin,
  kCos,
  kTan,
  kAsin,
  kAcos,
  kAtan,
  kSinh,
  kCosh,
  kTanh,
  kExp,
  kLog,
  kSqrt,
  kAbs,
  kSign,
  kAtan2,
  kMin,
  kMax,
  kStep,  ///< Heaviside step: 1 for x ≥ 0, else 0 (its derivative is taken as 0)
};

/// The name used in text ("sin", "atan2", ...).
[[nodiscard]] std::string_view function_name(Function function);
/// The function called `name`, if there is one.
[[nodiscard]] std::optional<Function> function_from_name(std::string_view name);
/// Number of arguments `function` takes (1 or 2).
[[nodiscard]] int function_arity(Function function);
/// `function` applied to its arguments (function_arity(function) of them).
[[nodiscard]] double apply_function(Function function, const double* args);

class Expr {
 public:
  enum class Kind : std::uint8_t { kNumber, kSymbol, kAdd, kMul, kPow, kCall };

  /// The number 0.
  Expr();
  /// A number. Implicit, so that `2.0 * x` reads as written.
  Expr(double value);  // NOLINT(google-explicit-constructor)
  /// A named symbol (a parameter, an input, a port variable). Throws Error for an empty name.
  [[nodiscard]] static Expr symbol(std::string name);
  /// `function(args...)`. Throws Error when the number of arguments is wrong.
  [[nodiscard]] static Expr call(Function function, std::vector<Expr> args);

  [[nodiscard]] Kind kind() const;
  [[nodiscard]] bool is_number() const { return kind() == Kind::kNumber; }
  [[nodiscard]] bool is_number(double value) const;
  [[nodiscard]] bool is_symbol() const { return kind() == Kind::kSymbol; }
  /// The value of a number. Precondition: is_number().
  [[nodiscard]] double value() const;
  /// The name of a symbol. Precondition: is_symbol().
  [[nodiscard]] const std::string& name() const;
  /// The function of a call. Precondition: kind() == Kind::kCall.
  [[nodiscard]] Function function() const;
  /// Terms of a sum, factors of a product, {base, exponent} of a power, arguments of a call.
  [[nodiscard]] std::span<const Expr> operands() const;

  /// Value with each symbol looked up in `values`. Throws EvaluationError for an unknown symbol.
  [[nodiscard]] double evaluate(const std::unordered_map<std::string, double>& values) const;
  /// Value with each symbol's value supplied by `lookup`, which may throw.
  [[nodiscard]] double evaluate(const std::function<double(const std::string&)>& lookup) const;

  /// Every symbol the expression mentions, sorted.
  [[nodiscard]] std::set<std::string> symbols() const;
  /// Calls `visit` with the name of each symbol the expression reads, without gathering them: a
  /// name read in several places may be given more than once. For the many small expressions of
  /// a large model, where building symbols()' set is most of the cost of a lookup.
  void for_each_symbol(const std::function<void(const std::string&)>& visit) const;
  [[nodiscard]] bool depends_on(std::string_view symbol) const;
  /// The expression with the given symbols replaced, re-simplified.
  [[nodiscard]] Expr substitute(const std::map<std::string, Expr, std::less<>>& replacements) const;
  /// The expression with each symbol for which `lookup` returns a value replaced by it.
  [[nodiscard]] Expr substitute(
      const std::function<std::optional<Expr>(const std::string&)>& lookup) const;
  /// Symbolic partial derivative with respect to `symbol`, simplified.
  /// d|x|/dx is sign(x), d sign(x)/dx and d step(x)/dx are 0; min and max differentiate
  /// piecewise via sign.
  [[nodiscard]] Expr derivative(std::string_view symbol) const;

  /// Readable infix text with the fewest parentheses that keep its meaning: `c*f + c2*f*abs(f)`.
  [[nodiscard]] std::string to_string() const;

  /// Same tree (numbers compared exactly). Not mathematical equivalence: `a + b` ≠ `b + a`.
  [[nodiscard]] bool identical(const Expr& other) const;
  [[nodiscard]] std::size_t hash() const;
  /// Number of distinct nodes (shared nodes counted once).
  [[nodiscard]] std::size_t node_count() const;

  friend Expr operator+(const Expr& a, const Expr& b);
  friend Expr operator-(const Expr& a, const Expr& b);
  friend Expr operator*(const Expr& a, const Expr& b);
  friend Expr operator/(const Expr& a, const Expr& b);
  friend Expr operator-(const Expr& a);
  friend Expr pow(const Expr& base, const Expr& exponent);

  struct Node;  // defined in expression.cpp

 private:
  explicit Expr(std::shared_ptr<const Node> node) : node_(std::move(node)) {}
  std::shared_ptr<const Node> node_;  // shared: immutable sub-expressions are reused, not copied
  friend struct ExprAccess;
};

/// Sum of `terms`, flattened and with numbers and like terms collected.
[[nodiscard]] Expr sum(std::vector<Expr> terms);
/// Product of `factors`, flattened and with numbers and equal bases collected.
[[nodiscard]] Expr product(std::vector<Expr> factors);
/// `e` with every sum of fractions over one common denominator, bottom up: 1 + b/a → (a + b)/a,
/// and so T/(1 + b/a) → a·T/(a + b). The denominators are the powers with negative integer
/// exponents; the common one takes each base at its highest power. Nothing is expanded or
/// cancelled beyond what product() and sum() do.
[[nodiscard]] Expr together(const Expr& e);

[[nodiscard]] Expr sin(const Expr& x);
[[nodiscard]] Expr cos(const Expr& x);
[[nodiscard]] Expr tan(const Expr& x);
[[nodiscard]] Expr exp(const Expr& x);
[[nodiscard]] Expr log(const Expr& x);
[[nodiscard]] Expr sqrt(const Expr& x);
[[nodiscard]] Expr abs(const Expr& x);
[[nodiscard]] Expr sign(const Expr& x);
[[nodiscard]] Expr tanh(const Expr& x);

/// The first step() or sign() call in `e` whose argument reads a name for which `moves` holds,
/// as text ("step(t - 1)"); empty when there is none. Its time derivative would be an impulse,
/// which derivative() drops (d step/dx is taken as 0), so callers refuse to differentiate it.
[[nodiscard]] std::string first_jump(const Expr& e,
                                     const std::function<bool(const std::string&)>& moves);

/// How tightly `e` binds in printed text, for the printers' parentheses: 1 a sum (or a negative
/// number), 2 a product, 3 a power, 4 an atom.
[[nodiscard]] int print_precedence(const Expr& e);

/// Shortest text that reads back as exactly `value` ("0.1", "4350", "1.05e+08").
[[nodiscard]] std::string format_number(double value);

}  // namespace bondgraph
