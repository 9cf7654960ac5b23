#include "bondgraph/expression.hpp"

#include <doctest/doctest.h>
#include <cmath>
#include <random>

#include "bondgraph/diagnostic.hpp"

using bondgraph::Expr;
using bondgraph::Function;

namespace {
const Expr x = Expr::symbol("x");
const Expr y = Expr::symbol("y");
const Expr c = Expr::symbol("c");
}  // namespace

TEST_CASE("Expression: printing uses the fewest parentheses and reads as written") {
  const Expr f = Expr::symbol("f");
  const Expr c2 = Expr::symbol("c2");
  CHECK((c * f + c2 * f * abs(f)).to_string() == "c*f + c2*f*abs(f)");
  CHECK((x - y).to_string() == "x - y");
  CHECK((-x + y).to_string() == "-x + y");
  CHECK((x / y).to_string() == "x/y");
  CHECK((x / (y * c)).to_string() == "x/(y*c)");
  CHECK((1.0 / x).to_string() == "1/x");
  CHECK(((x + y) * c).to_string() == "(x + y)*c");
  CHECK(pow(x + y, 2.0).to_string() == "(x + y)^2");
  CHECK(pow(x, y + 1.0).to_string() == "x^(y + 1)");
  CHECK((-(x + y)).to_string() == "-x - y");
  CHECK((x - 2.0 * y).to_string() == "x - 2*y");
  CHECK((4350.0 / 2.0 * x).to_string() == "2175*x");
  CHECK(Expr(0.1).to_string() == "0.1");
  CHECK(Expr(1.05e8).to_string() == "1.05e+08");
  CHECK(Expr(4350.0).to_string() == "4350");
  CHECK(Expr(-2.5).to_string() == "-2.5");
  CHECK(Expr::call(Function::kAtan2, {y, x}).to_string() == "atan2(y, x)");
}

TEST_CASE("Expression: construction folds constants and collects like terms and powers") {
  CHECK((x + 0.0).identical(x));
  CHECK((x * 1.0).identical(x));
  CHECK((x * 0.0).is_number(0.0));
  CHECK((2.0 * x + 3.0 * x).to_string() == "5*x");
  CHECK((x - x).is_number(0.0));
  CHECK((x * x).to_string() == "x^2");
  CHECK((x * pow(x, 2.0) / x).to_string() == "x^2");
  CHECK((x / x).is_number(1.0));
  CHECK(((x + 1.0) + (y + 2.0)).to_string() == "x + y + 3");
  CHECK((2.0 * (x + 1.0)).to_string() == "2*x + 2");
  CHECK(sin(Expr(0.0)).is_number(0.0));
  CHECK(pow(Expr(2.0), 10.0).is_number(1024.0));
  CHECK((1.0 / (2.0 * x)).to_string() == "0.5/x");
  CHECK(bondgraph::sum({}).is_number(0.0));
  CHECK(bondgraph::product({}).is_number(1.0));
}

TEST_CASE("Expression: evaluation binds symbols and reports unknown ones") {
  const Expr e = c * x + 2.0 * pow(y, 3.0) - sqrt(x) / y;
  const std::unordered_map<std::string, double> v{{"x", 4.0}, {"y", 2.0}, {"c", 0.5}};
  CHECK(e.evaluate(v) == doctest::Approx(0.5 * 4.0 + 2.0 * 8.0 - 2.0 / 2.0).epsilon(1e-15));
  CHECK_THROWS_WITH_AS((void)e.evaluate({{"x", 1.0}, {"c", 1.0}}), "unknown symbol 'y'",
                       bondgraph::EvaluationError);
  CHECK(e.symbols() == std::set<std::string>{"c", "x", "y"});
  CHECK(e.depends_on("c"));
  CHECK_FALSE(e.depends_on("z"));
}

TEST_CASE("Expression: substitution replaces symbols and re-simplifies") {
  const Expr e = c * x + y;
  CHECK(e.substitute({{"x", Expr(0.0)}}).identical(y));
  CHECK(e.substitute({{"c", Expr(2.0)}, {"y", x}}).to_string() == "3*x");
}

TEST_CASE("Expression: derivatives agree with central differences") {
  // Every function with a derivative, at points where all are smooth.
  const std::vector<Expr> cases = {
      c * x + 2.0 * pow(x, 3.0),
      sin(x) * cos(x),
      Expr::call(Function::kTan, {x}),
      exp(c * x) / (1.0 + x * x),
      log(x) * sqrt(x),
      abs(x - 3.0) * x,
      Expr::call(Function::kAsin, {x / 4.0}),
      Expr::call(Function::kAcos, {x / 4.0}),
      Expr::call(Function::kAtan, {x}),
      Expr::call(Function::kSinh, {x}),
      Expr::call(Function::kCosh, {x}),
      tanh(x),
      Expr::call(Function::kAtan2, {x, c}),
      Expr::call(Function::kMax, {x, c * 2.0}),
      Expr::call(Function::kMin, {x, c * 2.0}),
      pow(x, x),
  };
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> point(0.3, 2.5);
  for (const Expr& e : cases) {
    const Expr d = e.derivative("x");
    for (int k = 0; k < 5; ++k) {
      const double x0 = point(rng);
      const double h = 1e-6;
      auto at = [&](const Expr& f, double xv) { return f.evaluate({{"x", xv}, {"c", 0.7}}); };
      const double numeric = (at(e, x0 + h) - at(e, x0 - h)) / (2 * h);
      INFO(e.to_string(), " at x = ", x0, ", derivative ", d.to_string());
      CHECK(at(d, x0) == doctest::Approx(numeric).epsilon(1e-6));
    }
  }
  CHECK((c * x).derivative("c").identical(x));
  CHECK(sign(x).derivative("x").is_number(0.0));
}

TEST_CASE("Expression: shared subexpressions are stored once") {
  Expr e = x + y;
  for (int i = 0; i < 50; ++i) e = sin(e) * e;  // a tree of 2^50 paths, 101 nodes plus leaves
  CHECK(e.node_count() < 250);
  CHECK(e.derivative("x").node_count() < 2000);
}

TEST_CASE("Expression: wrong use is an error, not a crash") {
  CHECK_THROWS_AS((void)Expr::symbol(""), bondgraph::Error);
  CHECK_THROWS_WITH((void)Expr::call(Function::kAtan2, {x}), "atan2 takes 2 argument(s), got 1");
  CHECK(bondgraph::function_from_name("tanh") == Function::kTanh);
  CHECK_FALSE(bondgraph::function_from_name("tanhh").has_value());
}

TEST_CASE("Expressions: together puts a sum of fractions over one denominator") {
  const Expr a = Expr::symbol("a"), b = Expr::symbol("b"), t = Expr::symbol("t");
  CHECK(together(1.0 + b / a).to_string() == "(b + a)/a");
  // The two-inertia solve: T/(1 + b/a) → a·T/(a + b).
  const Expr joined = together(t / (1.0 + b / a));
  CHECK(joined.to_string() == "t*a/(b + a)");
  // Equal in value everywhere it is defined.
  const std::unordered_map<std::string, double> at{{"a", 0.7}, {"b", -2.3}, {"t", 1.9}};
  CHECK(joined.evaluate(at) == doctest::Approx((t / (1.0 + b / a)).evaluate(at)).epsilon(1e-15));
  // Powers: the common denominator takes each base at its highest power.
  const Expr mixed = together(1.0 / (a * a) + 1.0 / (a * b));
  CHECK(mixed.evaluate(at) == doctest::Approx(1 / (0.7 * 0.7) + 1 / (0.7 * -2.3)).epsilon(1e-14));
  CHECK(mixed.to_string() == "(b + a)/(a^2*b)");
  // Nothing to join: unchanged.
  CHECK(together(a + b).identical(a + b));
  // Like terms of the numerator cancel once it is multiplied out: t - b*t/(b + a) is a*t/(b + a),
  // whatever order the factors were written in.
  const Expr cancelled = together(t - b * t / (b + a));
  CHECK(cancelled.to_string() == "a*t/(b + a)");
  CHECK(cancelled.evaluate(at) ==
        doctest::Approx((t - b * t / (b + a)).evaluate(at)).epsilon(1e-14));
  // A square of a sum is multiplied out too: ((a + b)^2 - a^2)/b is (2*a*b + b^2)/b over b.
  const Expr square = together(pow(a + b, 2.0) / b - a * a / b);
  CHECK(square.to_string() == "(2*a*b + b^2)/b");
  CHECK(square.evaluate(at) == doctest::Approx(2 * 0.7 + -2.3).epsilon(1e-14));
}

TEST_CASE("Expr::for_each_symbol visits the names symbols() gives, small trees and shared DAGs") {
  const Expr k = Expr::symbol("k");  // x and y: the file's
  auto visited = [](const Expr& e) {
    std::set<std::string> names;
    std::size_t calls = 0;
    e.for_each_symbol([&](const std::string& n) {
      names.insert(n);
      ++calls;
    });
    return std::make_pair(names, calls);
  };
  // Small: each place a name is read, once.
  const Expr small = k * x + k * y + sin(x);
  const auto [names, calls] = visited(small);
  CHECK(names == small.symbols());
  CHECK(names == std::set<std::string>{"k", "x", "y"});
  CHECK(calls >= 3);
  CHECK(visited(Expr(2.5)).second == 0);
  // A DAG whose tree would have 2^60 leaves: each shared node walked once.
  Expr e = x;
  for (int i = 0; i < 60; ++i) e = e * e + (i % 2 == 0 ? y : k);
  const auto [dag_names, dag_calls] = visited(e);
  CHECK(dag_names == e.symbols());
  CHECK(dag_names == std::set<std::string>{"k", "x", "y"});
  CHECK(dag_calls <= 200);
}
