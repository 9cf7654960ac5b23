#include "bondgraph/compiled.hpp"

#include <algorithm>
#include <filesystem>
#include <random>

#include <doctest/doctest.h>

#include "bondgraph/examples.hpp"
#include "bondgraph/parser.hpp"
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
    c.rhs(0.25, {x.data(), static_cast<std::size_t>(n)}, {u.data(), static_cast<std::size_t>(m)},
          {}, xdot, w);
    c.outputs(y, w);
    for (Eigen::Index i = 0; i < n; ++i)
      CHECK(xdot[static_cast<std::size_t>(i)] == doctest::Approx(want[i]).epsilon(1e-13));
    for (std::size_t k = 0; k < y.size(); ++k)
      CHECK(y[k] == doctest::Approx(want_y[static_cast<Eigen::Index>(k)]).epsilon(1e-13));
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
  g.add_parameter("m", 1.5)
      .add_parameter("k", 4.0)
      .add_parameter("k3", 2.0)
      .add_parameter("c", 0.2)
      .add_parameter("c2", 0.1);
  g.add_element("F", K::kSe, sym("force"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m", K::kI, lin("m"))
      .add_element("lever", K::kMTF, 0.8 + 0.5 * sym("theta"))
      .add_junction("tip", K::kOne)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::effort(sym("k") * q + sym("k3") * pow(q, 3.0)))
      .add_storage_or_r("d", K::kR, ConstitutiveLaw::effort(sym("c") * f + sym("c2") * f * abs(f)))
      .add_bond("F", "v")
      .add_bond("v", "m")
      .add_bond("v", "lever")
      .add_bond("lever", "tip")
      .add_bond("tip", "k")
      .add_bond("tip", "d");
  DerivationOptions o;
  o.outputs = {
      {"tip_velocity", OutputRequest::Kind::kFlow, "d", {}},
      {"power", OutputRequest::Kind::kExpression, {}, sym("e_b6") * sym("f_b6") * sin(sym("t"))}};
  check_compiled(derive(g.build(), o));
}

TEST_CASE("Compiled: derivative causality and algebraic loops") {
  BondGraphBuilder g;
  g.add_parameter("m1", 1.5).add_parameter("m2", 3.5);
  g.add_element("F", K::kSe, sym("F"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m1", K::kI, lin("m1"))
      .add_storage_or_r("m2", K::kI, lin("m2"))
      .add_bond("F", "v")
      .add_bond("v", "m1")
      .add_bond("v", "m2");
  check_compiled(derive(g.build()));

  BondGraphBuilder l;
  l.add_element("E", K::kSe, sym("E"))
      .add_junction("1a", K::kOne)
      .add_storage_or_r("R1", K::kR, ConstitutiveLaw::linear(1.0))
      .add_junction("0b", K::kZero)
      .add_storage_or_r("R2", K::kR, ConstitutiveLaw::linear(2.0))
      .add_junction("1c", K::kOne)
      .add_storage_or_r("R3", K::kR, ConstitutiveLaw::linear(3.0))
      .add_storage_or_r("L", K::kI, ConstitutiveLaw::linear(0.5))
      .add_bond("E", "1a")
      .add_bond("1a", "R1")
      .add_bond("1a", "0b")
      .add_bond("0b", "R2")
      .add_bond("0b", "1c")
      .add_bond("1c", "R3")
      .add_bond("1c", "L");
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

namespace {

// A random state of the nonlinear chain in its working range: spring deflections up to 2 mm
// (where the cubic term is 8 times the linear one) and momenta up to 0.5 kg m/s.
std::vector<double> chain_state(const EquationSystem& s, std::mt19937& rng) {
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  std::vector<double> x;
  for (const StateVariable& st : s.states()) x.push_back(d(rng) * (st.name[0] == 'q' ? 2e-3 : 0.5));
  return x;
}

}  // namespace

TEST_CASE(
    "Compiled: the sparse Jacobian of a 300-cell nonlinear chain equals central differences") {
  const std::size_t cells = 300;
  DerivationOptions no_explicit;
  no_explicit.symbolic_limit = 0;  // the assignment program only, as in models past 2000 bonds
  for (const DerivationOptions& o : {DerivationOptions{}, no_explicit}) {
    const EquationSystem s = derive(examples::nonlinear_chain(cells), o);
    CAPTURE(s.has_explicit_form());
    const CompiledSystem c(s);
    REQUIRE(c.has_sparse_jacobian());
    const std::size_t n = s.states().size();
    REQUIRE(n == 2 * cells - 1);
    REQUIRE(c.jacobian_dimension() == n);
    // ṗ_i = F_{i−1} − F_i with F_i = φ(q_i) + ψ((p_i − p_{i+1})/m) reads q_{i−1}, p_{i−1}, p_i,
    // q_i, p_{i+1} (three at either end); q̇_i = (p_i − p_{i+1})/m two, plus its diagonal zero.
    CHECK(c.jacobian_columns().size() == 8 * cells - 7);
    const auto& rows = c.jacobian_row_begin();
    REQUIRE(rows.size() == n + 1);
    for (std::size_t i = 0; i < n; ++i) {
      const auto first = c.jacobian_columns().begin() + static_cast<std::ptrdiff_t>(rows[i]);
      const auto last = c.jacobian_columns().begin() + static_cast<std::ptrdiff_t>(rows[i + 1]);
      CHECK(std::is_sorted(first, last));
      CHECK(std::binary_search(first, last, static_cast<std::uint32_t>(i)));
    }
    // Central differences with steps of 1e-7 (m or kg m/s): truncation k3 h² = 1e-4 N/m on
    // entries of 1e4 N/m and more, rounding 1e-16 · 100 N / 1e-7 = 1e-7; so 1e-6 relative to
    // 1 + |entry| holds with a margin of 100.
    std::mt19937 rng(5);
    const std::vector<double> u{20.0};
    for (int trial = 0; trial < 3; ++trial) {
      const std::vector<double> x = chain_state(s, rng);
      const double error = sparse_jacobian_error(c, x, u, 0.0, 1e-7);
      MESSAGE("300 cells, max |J - central difference| / (1 + |J|) = " << error);
      CHECK(error < 1e-6);
    }
    // Past 400 states jacobian() has no explicit equations to differentiate: it scatters the
    // sparse one.
    REQUIRE(c.has_jacobian());
    EvaluationWorkspace w = c.workspace();
    const std::vector<double> x = chain_state(s, rng);
    std::vector<double> dense(n * n), values(c.jacobian_columns().size());
    c.jacobian(0.0, x, u, {}, dense, w);
    c.sparse_jacobian(0.0, x, u, {}, values, w);
    std::vector<double> scattered(n * n, 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t k = rows[i]; k < rows[i + 1]; ++k)
        scattered[c.jacobian_columns()[k] * n + i] = values[k];
    }
    CHECK(dense == scattered);
  }
}

TEST_CASE("Compiled: the sparse Jacobian equals the derivatives of the explicit equations") {
  // Two independent derivations of ∂f/∂x: the explicit equations differentiated symbolically,
  // and the laws' own derivatives chained through the program.
  BondGraphBuilder lever;
  const Expr q = sym("q"), f = sym("f");
  lever.add_parameter("m", 1.5)
      .add_parameter("k", 4.0)
      .add_parameter("k3", 2.0)
      .add_parameter("c", 0.2)
      .add_parameter("c2", 0.1);
  lever.add_element("F", K::kSe, sym("force"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m", K::kI, lin("m"))
      .add_element("lever", K::kMTF, 0.8 + 0.5 * sym("theta"))
      .add_junction("tip", K::kOne)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::effort(sym("k") * q + sym("k3") * pow(q, 3.0)))
      .add_storage_or_r("d", K::kR, ConstitutiveLaw::effort(sym("c") * f + sym("c2") * f * abs(f)))
      .add_bond("F", "v")
      .add_bond("v", "m")
      .add_bond("v", "lever")
      .add_bond("lever", "tip")
      .add_bond("tip", "k")
      .add_bond("tip", "d");
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  for (const EquationSystem& s : {derive(examples::nonlinear_chain(12)), derive(lever.build())}) {
    const CompiledSystem c(s);
    REQUIRE(c.has_jacobian());
    REQUIRE(c.has_sparse_jacobian());
    const std::size_t n = s.states().size();
    EvaluationWorkspace w = c.workspace();
    for (int trial = 0; trial < 3; ++trial) {
      std::vector<double> x(n), u(s.inputs().size());
      for (double& v : x) v = 1e-3 * d(rng);
      for (double& v : u) v = d(rng);
      std::vector<double> dense(n * n), values(c.jacobian_columns().size());
      c.jacobian(0.1, x, u, {}, dense, w);  // the explicit equations' derivatives
      c.sparse_jacobian(0.1, x, u, {}, values, w);
      std::vector<double> scattered(n * n, 0.0);
      for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t k = c.jacobian_row_begin()[i]; k < c.jacobian_row_begin()[i + 1]; ++k)
          scattered[c.jacobian_columns()[k] * n + i] = values[k];
      }
      for (std::size_t k = 0; k < n * n; ++k) {
        CAPTURE(k);
        CHECK(scattered[k] == doctest::Approx(dense[k]).epsilon(1e-12).scale(1.0));
      }
      CHECK(sparse_jacobian_error(c, x, u, 0.1) < 1e-6);
    }
  }
}

TEST_CASE("Compiled: linear models have no sparse Jacobian of their own, A serves") {
  const CompiledSystem c(derive(examples::mass_spring_damper_chain(200)));
  CHECK_FALSE(c.has_sparse_jacobian());
  CHECK_FALSE(c.has_jacobian());
  CHECK(c.jacobian_columns().empty());
}

// Every shipped ODE with its outputs: each output alone, and all of them in reverse order, from
// only the steps they read, equal bit for bit to the whole program's outputs.
TEST_CASE("Compiled: a selection of outputs runs only the steps they read, bit for bit") {
  const std::vector<std::filesystem::path> files = test::shipped_models({"models/examples"});
  std::size_t checked = 0;
  for (const auto& file : files) {
    CAPTURE(file.string());
    SourceManager sources;
    const Model m = load_model(file, sources);
    DerivationOptions d;
    d.outputs = m.outputs;
    const EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
    if (s.is_dae() || s.outputs().empty()) continue;
    const CompiledSystem c(s);
    EvaluationWorkspace whole = c.workspace(), part = c.workspace();
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> dist(-1.5, 1.5);
    std::vector<double> x(s.states().size()), u(s.inputs().size()), du(s.inputs().size());
    std::vector<double> xdot(x.size()), y(s.outputs().size());
    std::vector<std::vector<std::size_t>> selections;
    for (std::size_t k = 0; k < y.size(); ++k) selections.push_back({k});
    selections.emplace_back();
    for (std::size_t k = y.size(); k-- > 0;) selections.back().push_back(k);
    for (int trial = 0; trial < 3; ++trial) {
      for (double& v : x) v = dist(rng);
      for (double& v : u) v = dist(rng);
      for (double& v : du) v = dist(rng);
      const double t = 0.3 + trial;
      c.rhs(t, x, u, du, xdot, whole);
      c.outputs(y, whole);
      for (const auto& which : selections) {
        const OutputSelection sel = c.select_outputs(which);
        CHECK(sel.steps() <= c.tape_size());
        std::vector<double> got(which.size());
        c.outputs(sel, t, x, u, du, got, part);
        for (std::size_t k = 0; k < which.size(); ++k) {
          CAPTURE(s.outputs()[which[k]].name);
          CHECK(got[k] == y[which[k]]);
        }
      }
    }
    ++checked;
  }
  CHECK(checked >= 8);
}

TEST_CASE("Compiled: a state output reads no step and no input, a far bond reads its path") {
  const ParsedModel p = parse_and_derive(
      "bondgraph 1\nparam m = 1\nparam k = 100\nparam c = 2\ninput push = sin(t)\n"
      "Se F = push\n1 v1\nI m1 = m\n0 j1\nC k1 = 1 / k\n1 v2\nI m2 = m\nR c2 = c\n"
      "bond F -> v1 -> m1\nbond v1 -> j1 -> k1\nbond j1 -> v2 -> m2\nbond v2 -> c2\n"
      "output x1 = state(k1)\noutput damper = effort(c2)\noutput a1 = der(m1)\n");
  const CompiledSystem c(p.system);
  const std::vector<std::size_t> state_only = {0}, damper = {1}, accel = {2};
  const OutputSelection s0 = c.select_outputs(state_only);
  CHECK(s0.steps() == 0);
  CHECK(!s0.reads_inputs());
  CHECK(!c.select_outputs(damper).reads_inputs());
  // der(m1) is the effort balance at v1: it reads the force source.
  const OutputSelection s2 = c.select_outputs(accel);
  CHECK(s2.reads_inputs());
  CHECK(!s2.reads_input_rates());
}
