#include "bondgraph/compiled.hpp"

#include <random>

#include <doctest/doctest.h>

#include "bondgraph/examples.hpp"
#include "test_util.hpp"

using namespace bondgraph;
using namespace bondgraph::test;
using K = ElementKind;

namespace {


// The compiled evaluator must agree with the reference evaluation of the program.
void check_compiled(const EquationSystem& s, unsigned seed = 11) {
  const CompiledSystem c(s);
  EvaluationWorkspace w = c.workspace();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> d(-1.5, 1.5);
  const auto n = static_cast<Eigen::Index>(s.states().size());
  const auto m = static_cast<Eigen::Index>(s.inputs().size());
  for (int trial = 0; trial < 4; ++trial) {
    Eigen::VectorXd x(n), u(m);
    for (Eigen::Index i = 0; i < n; ++i) x[i] = d(rng);
    for (Eigen::Index j = 0; j < m; ++j) u[j] = d(rng);
    Eigen::VectorXd want, want_y;
    s.evaluate(x, u, 0.25, want, &want_y);
    std::vector<double> xdot(static_cast<std::size_t>(n)), y(s.outputs().size());
    c.rhs(0.25, {x.data(), static_cast<std::size_t>(n)}, {u.data(), static_cast<std::size_t>(m)}, {}, xdot, w);
    c.outputs(y, w);
    for (Eigen::Index i = 0; i < n; ++i) CHECK(xdot[static_cast<std::size_t>(i)] == doctest::Approx(want[i]).epsilon(1e-13));
    for (std::size_t k = 0; k < y.size(); ++k) CHECK(y[k] == doctest::Approx(want_y[static_cast<Eigen::Index>(k)]).epsilon(1e-13));
  }
}


}  // namespace

TEST_CASE("Compiled: agrees with the program on linear models, small and large") {
  DerivationOptions o;
  o.outputs = {{"body_velocity", OutputRequest::Kind::kFlow, "ms", {}},
               {"body_accel", OutputRequest::Kind::kStateDerivative, "p_ms", {}}};
  check_compiled(derive(examples::quarter_car(), o));
  DerivationOptions large;
  large.symbolic_limit = 0;
  check_compiled(derive(examples::mass_spring_damper_chain(30), large));
  const CompiledSystem c(derive(examples::mass_spring_damper_chain(30), large));
  // Copies and sign flips of the junction structure are aliases, not operations.
  CHECK(c.tape_size() < derive(examples::mass_spring_damper_chain(30), large).program_size() / 3);
}

TEST_CASE("Compiled: nonlinear laws, modulated transformer, time and outputs") {
  BondGraphBuilder g;
  const Expr q = sym("q"), f = sym("f");
  g.add_parameter("m", 1.5).add_parameter("k", 4.0).add_parameter("k3", 2.0)
      .add_parameter("c", 0.2).add_parameter("c2", 0.1);
  g.add_element("F", K::kSe, sym("force"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m", K::kI, lin("m"))
      .add_element("lever", K::kMTF, 0.8 + 0.5 * sym("theta"))
      .add_junction("tip", K::kOne)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::effort(sym("k") * q + sym("k3") * pow(q, 3.0)))
      .add_storage_or_r("d", K::kR, ConstitutiveLaw::effort(sym("c") * f + sym("c2") * f * abs(f)))
      .add_bond("F", "v").add_bond("v", "m").add_bond("v", "lever").add_bond("lever", "tip")
      .add_bond("tip", "k").add_bond("tip", "d");
  DerivationOptions o;
  o.outputs = {{"tip_velocity", OutputRequest::Kind::kFlow, "d", {}},
               {"power", OutputRequest::Kind::kExpression, {}, sym("e_b6") * sym("f_b6") * sin(sym("t"))}};
  check_compiled(derive(g.build(), o));
}

TEST_CASE("Compiled: derivative causality and algebraic loops") {
  BondGraphBuilder g;
  g.add_parameter("m1", 1.5).add_parameter("m2", 3.5);
  g.add_element("F", K::kSe, sym("F")).add_junction("v", K::kOne)
      .add_storage_or_r("m1", K::kI, lin("m1")).add_storage_or_r("m2", K::kI, lin("m2"))
      .add_bond("F", "v").add_bond("v", "m1").add_bond("v", "m2");
  check_compiled(derive(g.build()));

  BondGraphBuilder l;
  l.add_element("E", K::kSe, sym("E"))
      .add_junction("1a", K::kOne).add_storage_or_r("R1", K::kR, ConstitutiveLaw::linear(1.0))
      .add_junction("0b", K::kZero).add_storage_or_r("R2", K::kR, ConstitutiveLaw::linear(2.0))
      .add_junction("1c", K::kOne).add_storage_or_r("R3", K::kR, ConstitutiveLaw::linear(3.0))
      .add_storage_or_r("L", K::kI, ConstitutiveLaw::linear(0.5))
      .add_bond("E", "1a").add_bond("1a", "R1").add_bond("1a", "0b").add_bond("0b", "R2")
      .add_bond("0b", "1c").add_bond("1c", "R3").add_bond("1c", "L");
  check_compiled(derive(l.build()));
  DerivationOptions large;
  large.symbolic_limit = 0;
  check_compiled(derive(l.build(), large));
}

TEST_CASE("Compiled: parameters can be overridden by name, and unknown names are errors") {
  const EquationSystem s = derive(examples::quarter_car());
  const CompiledSystem stiff(s, {{"ks", 32e3}});
  EvaluationWorkspace w = stiff.workspace();
  std::vector<double> x{0.0, 0.0, 0.01, 0.0}, u{0.0}, xdot(4);
  stiff.rhs(0.0, x, u, {}, xdot, w);
  CHECK(xdot[3] == doctest::Approx(32e3 * 0.01));  // spring force on the body
  CHECK_THROWS_WITH_AS(CompiledSystem(s, {{"kss", 1.0}}), "unknown parameter 'kss'", Error);
}
