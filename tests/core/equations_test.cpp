#include "bondgraph/equations.hpp"

#include <cmath>
#include <random>

#include <doctest/doctest.h>
#include <Eigen/Eigenvalues>

#include "bondgraph/examples.hpp"
#include "test_util.hpp"

using namespace bondgraph;
using namespace bondgraph::test;
using K = ElementKind;

namespace {

// Values of the parameters, plus the given states and inputs, for evaluating expressions.
std::unordered_map<std::string, double> point(const EquationSystem& s, const Eigen::VectorXd& x,
                                              const Eigen::VectorXd& u) {
  auto v = s.parameter_values();
  for (std::size_t i = 0; i < s.states().size(); ++i)
    v[s.states()[i].name] = x[static_cast<Eigen::Index>(i)];
  for (std::size_t j = 0; j < s.inputs().size(); ++j) {
    v[s.inputs()[j].name] = u[static_cast<Eigen::Index>(j)];
    v["der_" + s.inputs()[j].name] = 0.0;
  }
  return v;
}

// Checks, at random states and inputs, that
//  - the program, the explicit equations and (if linear) A x + B u agree with `expected`;
//  - power balance holds: supplied = dH/dt + dissipated, with dH/dt = ∇H·ẋ from stored_energy.
void check_system(
    const EquationSystem& s,
    const std::function<Eigen::VectorXd(const Eigen::VectorXd&, const Eigen::VectorXd&)>& expected,
    unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> d(-2.0, 2.0);
  const auto n = static_cast<Eigen::Index>(s.states().size());
  const auto m = static_cast<Eigen::Index>(s.inputs().size());
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd x(n), u(m);
    for (Eigen::Index i = 0; i < n; ++i) x[i] = d(rng);
    for (Eigen::Index j = 0; j < m; ++j) u[j] = d(rng);
    const Eigen::VectorXd want = expected(x, u);
    Eigen::VectorXd xdot;
    s.evaluate(x, u, 0.0, xdot);
    INFO("trial ", trial);
    for (Eigen::Index i = 0; i < n; ++i) {
      CHECK(xdot[i] == doctest::Approx(want[i]).epsilon(1e-12).scale(1.0));
      if (s.has_explicit_form()) {
        CHECK(s.explicit_state_equations()[static_cast<std::size_t>(i)].evaluate(point(s, x, u)) ==
              doctest::Approx(want[i]).epsilon(1e-12).scale(1.0));
      }
    }
    if (s.is_linear()) {
      const Eigen::VectorXd lin = s.linear().A_sparse * x + s.linear().B_sparse * u;
      for (Eigen::Index i = 0; i < n; ++i)
        CHECK(lin[i] == doctest::Approx(want[i]).epsilon(1e-12).scale(1.0));
    }
    const auto v = s.evaluate_all(x, u, 0.0);
    const double supplied = s.supplied_power().evaluate(v);
    const double stored = s.storage_power().evaluate(v);
    const double dissipated = s.dissipated_power().evaluate(v);
    // Tolerance relative to the size of the individual power terms, which cancel.
    double magnitude = 0.0;
    for (const Expr& e : {s.supplied_power(), s.storage_power(), s.dissipated_power()}) {
      if (e.kind() != Expr::Kind::kAdd) {
        magnitude += std::abs(e.evaluate(v));
        continue;
      }
      for (const Expr& term : e.operands()) magnitude += std::abs(term.evaluate(v));
    }
    CHECK(std::abs(supplied - stored - dissipated) <= 1e-13 * magnitude);
    // dH/dt along ẋ by a central difference of the energy oracle.
    const double h = 1e-6;
    const double dh = (s.stored_energy(x + h * xdot) - s.stored_energy(x - h * xdot)) / (2 * h);
    bool has_eliminated = !s.eliminated_storage().empty();
    if (!has_eliminated) CHECK(dh == doctest::Approx(stored).epsilon(1e-6).scale(1.0));
  }
}

}  // namespace

TEST_CASE("Equations: series RLC matches the hand derivation") {
  const EquationSystem s = derive(series_rlc());
  REQUIRE(s.states().size() == 2);
  CHECK(s.states()[0].name == "p_L");
  CHECK(s.states()[1].name == "q_C");
  REQUIRE(s.inputs().size() == 1);
  CHECK(s.inputs()[0].name == "V");
  CHECK(s.explicit_state_equations()[0].to_string() == "V - R*p_L/L - q_C/C");
  CHECK(s.explicit_state_equations()[1].to_string() == "p_L/L");
  // ṗ = V − R p/L − q/C, q̇ = p/L
  check_system(s, [](const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
    Eigen::VectorXd f(2);
    f << u[0] - 2.0 * x[0] / 1.0 - x[1] / 0.25, x[0] / 1.0;
    return f;
  });
  Eigen::MatrixXd a(2, 2), b(2, 1);
  a << -2.0, -4.0, 1.0, 0.0;
  b << 1.0, 0.0;
  CHECK(s.linear().A.isApprox(a));
  CHECK(s.linear().B.isApprox(b));
  CHECK(s.symbolic_A()[0][0].to_string() == "-R/L");
  CHECK(s.symbolic_A()[0][1].to_string() == "-1/C");
  CHECK(s.symbolic_B()[0][0].to_string() == "1");
}

TEST_CASE("Equations: quarter car A and B against an independent assembly") {
  const EquationSystem s = derive(examples::quarter_car());
  const double ms = 250, mu = 35, ks = 16e3, cs = 1e3, kt = 160e3;
  // x = (q_kt, p_mu, q_ks, p_ms): tyre deflection, wheel momentum, spring deflection, body momentum
  Eigen::MatrixXd a(4, 4), b(4, 1);
  a << 0, -1 / mu, 0, 0,           //
      kt, -cs / mu, -ks, cs / ms,  //
      0, 1 / mu, 0, -1 / ms,       //
      0, cs / mu, ks, -cs / ms;
  b << 1, 0, 0, 0;
  CHECK(s.linear().A.isApprox(a, 1e-14));
  CHECK(s.linear().B.isApprox(b, 1e-14));
  check_system(s, [&](const Eigen::VectorXd& x, const Eigen::VectorXd& u) -> Eigen::VectorXd {
    return a * x + b * u;
  });
}

TEST_CASE("Equations: DC motor couples the two domains through the gyrator") {
  BondGraphBuilder g;
  g.add_parameter("Ra", 1.2)
      .add_parameter("La", 0.5e-3)
      .add_parameter("Km", 0.05)
      .add_parameter("J", 1e-4)
      .add_parameter("b", 1e-5);
  g.add_element("V", K::kSe, sym("V"))
      .add_junction("i", K::kOne)
      .add_storage_or_r("Ra", K::kR, lin("Ra"))
      .add_storage_or_r("La", K::kI, lin("La"))
      .add_element("K", K::kGY, sym("Km"))
      .add_junction("w", K::kOne)
      .add_storage_or_r("J", K::kI, lin("J"))
      .add_storage_or_r("b", K::kR, lin("b"))
      .add_element("load", K::kSe, sym("tau"))
      .add_bond("V", "i")
      .add_bond("i", "Ra")
      .add_bond("i", "La")
      .add_bond("i", "K")
      .add_bond("K", "w")
      .add_bond("w", "J")
      .add_bond("w", "b")
      .add_bond("load", "w");
  const EquationSystem s = derive(g.build());
  // L di/dt = V − Ra i − K ω,  J dω/dt = K i − b ω + τ
  check_system(s, [](const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
    const double i = x[0] / 0.5e-3, w = x[1] / 1e-4;
    Eigen::VectorXd f(2);
    f << u[0] - 1.2 * i - 0.05 * w, 0.05 * i - 1e-5 * w + u[1];
    return f;
  });
}

TEST_CASE("Equations: the lever transformer scales force and velocity") {
  BondGraphBuilder g;
  g.add_parameter("m", 2.0)
      .add_parameter("n", 3.0)
      .add_parameter("Ck", 1e-3)
      .add_parameter("c", 5.0);
  g.add_element("F", K::kSe, sym("F"))
      .add_junction("a", K::kOne)
      .add_storage_or_r("m", K::kI, lin("m"))
      .add_element("lever", K::kTF, sym("n"))
      .add_junction("tip", K::kOne)
      .add_storage_or_r("k", K::kC, lin("Ck"))
      .add_storage_or_r("c", K::kR, lin("c"))
      .add_bond("F", "a")
      .add_bond("a", "m")
      .add_bond("a", "lever")
      .add_bond("lever", "tip")
      .add_bond("tip", "k")
      .add_bond("tip", "c");
  const EquationSystem s = derive(g.build());
  // e1 = n e2, f2 = n f1:  tip velocity 3 v, force at the mass 3 × tip force.
  check_system(s, [](const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
    const double v = x[0] / 2.0, vt = 3.0 * v;
    const double tip_force = x[1] / 1e-3 + 5.0 * vt;
    Eigen::VectorXd f(2);
    f << u[0] - 3.0 * tip_force, vt;
    return f;
  });
}

TEST_CASE("Equations: two rigidly joined inertias merge into one state") {
  BondGraphBuilder g;
  g.add_parameter("m1", 1.5).add_parameter("m2", 3.5);
  g.add_element("F", K::kSe, sym("F"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m1", K::kI, lin("m1"))
      .add_storage_or_r("m2", K::kI, lin("m2"))
      .add_bond("F", "v")
      .add_bond("v", "m1")
      .add_bond("v", "m2");
  const EquationSystem s = derive(g.build());
  REQUIRE(s.states().size() == 1);
  REQUIRE(s.eliminated_storage().size() == 1);
  CHECK(s.eliminated_storage()[0].coupled_states == std::vector<std::string>{"p_m1"});
  CHECK(
      s.eliminated_storage()[0].message ==
      "storage 'm2' (I) is in derivative causality and eliminated exactly: its flow follows p_m1; "
      "its momentum is the output 'p_m2'");
  // The common velocity v = p1/m1 obeys (m1 + m2) dv/dt = F.
  check_system(s, [](const Eigen::VectorXd&, const Eigen::VectorXd& u) {
    Eigen::VectorXd f(1);
    f << 1.5 * u[0] / (1.5 + 3.5);
    return f;
  });
  CHECK(s.linear().B(0, 0) == doctest::Approx(1.5 / 5.0));
  // The eliminated momentum is an output: p2 = m2 v.
  REQUIRE(s.outputs().size() == 1);
  CHECK(s.outputs()[0].name == "p_m2");
  CHECK(s.linear().C(0, 0) == doctest::Approx(3.5 / 1.5));
  // Power balance with the eliminated element included: F v = d/dt((m1 + m2) v²/2).
  Eigen::VectorXd x(1), u(1);
  x << 0.7;
  u << 2.0;
  const auto v = s.evaluate_all(x, u, 0.0);
  CHECK(s.supplied_power().evaluate(v) == doctest::Approx(s.storage_power().evaluate(v)));
}

TEST_CASE("Equations: a loop of resistors is solved exactly") {
  BondGraphBuilder g;
  g.add_parameter("R1", 1.0).add_parameter("R2", 2.0).add_parameter("R3", 3.0).add_parameter("L",
                                                                                             0.5);
  g.add_element("E", K::kSe, sym("E"))
      .add_junction("1a", K::kOne)
      .add_storage_or_r("R1", K::kR, lin("R1"))
      .add_junction("0b", K::kZero)
      .add_storage_or_r("R2", K::kR, lin("R2"))
      .add_junction("1c", K::kOne)
      .add_storage_or_r("R3", K::kR, lin("R3"))
      .add_storage_or_r("L", K::kI, lin("L"))
      .add_bond("E", "1a")
      .add_bond("1a", "R1")
      .add_bond("1a", "0b")
      .add_bond("0b", "R2")
      .add_bond("0b", "1c")
      .add_bond("1c", "R3")
      .add_bond("1c", "L");
  const EquationSystem s = derive(g.build());
  REQUIRE(s.solved_loops().size() == 1);
  CHECK(s.solved_loops()[0].symbolic);
  // Thevenin: L di/dt = E R2/(R1+R2) − (R3 + R1 R2/(R1+R2)) i
  check_system(s, [](const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
    const double i = x[0] / 0.5;
    Eigen::VectorXd f(1);
    f << u[0] * 2.0 / 3.0 - (3.0 + 2.0 / 3.0) * i;
    return f;
  });
}

TEST_CASE("Equations: an inertia driven by a flow source needs the source's rate") {
  BondGraphBuilder g;
  g.add_parameter("m", 4.0).add_parameter("c", 0.5);
  g.add_element("v", K::kSf, sym("v"))
      .add_junction("j", K::kOne)
      .add_storage_or_r("m", K::kI, lin("m"))
      .add_storage_or_r("c", K::kR, lin("c"))
      .add_bond("v", "j", {"drive", {}, {}})
      .add_bond("j", "m")
      .add_bond("j", "c");
  DerivationOptions o;
  o.outputs.push_back({"force", OutputRequest::Kind::kEffort, "drive", {}});
  const EquationSystem s = derive(g.build(), o);
  CHECK(s.states().empty());
  // F = m dv/dt + c v: D = c, G = m.
  CHECK(s.linear().D(0, 0) == doctest::Approx(0.5));
  CHECK(s.linear().G(0, 0) == doctest::Approx(4.0));
  CHECK(s.linear().has_input_derivatives());
  CHECK(s.explicit_outputs()[0].to_string() == "m*der_v + c*v");
}

TEST_CASE("Equations: reversing bond directions changes signs, not physics") {
  // The same mass-spring-damper twice; the second with every bond drawn the other way.
  auto make = [](bool reversed) {
    BondGraphBuilder g;
    g.add_parameter("m", 2.0).add_parameter("Ck", 0.01).add_parameter("c", 0.3);
    g.add_element("F", K::kSe, sym("F"))
        .add_junction("v", K::kOne)
        .add_storage_or_r("m", K::kI, lin("m"))
        .add_storage_or_r("k", K::kC, lin("Ck"))
        .add_storage_or_r("c", K::kR, lin("c"));
    for (const char* e : {"m", "k", "c"}) {
      if (reversed) {
        g.add_bond(e, "v");
      } else {
        g.add_bond("v", e);
      }
    }
    if (reversed) {
      g.add_bond("v", "F");
    } else {
      g.add_bond("F", "v");
    }
    return derive(g.build());
  };
  const EquationSystem a = make(false), b = make(true);
  const auto ea = Eigen::EigenSolver<Eigen::MatrixXd>(a.linear().A).eigenvalues();
  const auto eb = Eigen::EigenSolver<Eigen::MatrixXd>(b.linear().A).eigenvalues();
  // ω² = k/m = 50, 2ζω = c/m = 0.15
  for (const auto& lambda : {ea, eb}) {
    for (Eigen::Index i = 0; i < 2; ++i) {
      CHECK(lambda[i].real() == doctest::Approx(-0.075));
      CHECK(std::abs(lambda[i].imag()) == doctest::Approx(std::sqrt(50.0 - 0.075 * 0.075)));
    }
  }
  // The source pushes backwards when its bond is reversed and power still balances.
  for (const EquationSystem* s : {&a, &b}) {
    check_system(*s, [s](const Eigen::VectorXd& x, const Eigen::VectorXd& u) -> Eigen::VectorXd {
      return s->linear().A * x + s->linear().B * u;
    });
  }
}

TEST_CASE("Equations: nonlinear spring and damper laws, with the energy oracle integrating them") {
  BondGraphBuilder g;
  const Expr q = sym("q"), f = sym("f");
  g.add_parameter("m", 1.0)
      .add_parameter("k", 4.0)
      .add_parameter("k3", 2.0)
      .add_parameter("c", 0.2)
      .add_parameter("c2", 0.1);
  g.add_element("F", K::kSe, sym("F"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m", K::kI, lin("m"))
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::effort(sym("k") * q + sym("k3") * pow(q, 3.0)))
      .add_storage_or_r("d", K::kR, ConstitutiveLaw::effort(sym("c") * f + sym("c2") * f * abs(f)))
      .add_bond("F", "v")
      .add_bond("v", "m")
      .add_bond("v", "k")
      .add_bond("v", "d");
  const EquationSystem s = derive(g.build());
  CHECK_FALSE(s.is_linear());
  check_system(s, [](const Eigen::VectorXd& x, const Eigen::VectorXd& u) {
    const double v = x[0], qv = x[1];
    Eigen::VectorXd fx(2);
    fx << u[0] - (4.0 * qv + 2.0 * qv * qv * qv) - (0.2 * v + 0.1 * v * std::abs(v)), v;
    return fx;
  });
  Eigen::VectorXd x(2);
  x << 0.3, 1.1;
  // H = p²/2m + k q²/2 + k3 q⁴/4
  CHECK(s.stored_energy(x) ==
        doctest::Approx(0.045 + 2.0 * 1.21 + 0.5 * std::pow(1.1, 4)).epsilon(1e-12));
}

TEST_CASE(
    "Equations: large models keep the program and sparse matrices, small ones also symbolic") {
  const BondGraph g = examples::mass_spring_damper_chain(40);
  DerivationOptions big;
  big.symbolic_limit = 10;  // force the large-model path
  const EquationSystem small = derive(g), large = derive(g, big);
  CHECK(small.has_explicit_form());
  CHECK_FALSE(large.has_explicit_form());
  CHECK(
      Eigen::MatrixXd(small.linear().A_sparse).isApprox(Eigen::MatrixXd(large.linear().A_sparse)));
  CHECK(large.program_size() == 2 * g.num_bonds());
  CHECK(large.program().size() == 2 * g.num_bonds());
  check_system(large, [&](const Eigen::VectorXd& x, const Eigen::VectorXd& u) -> Eigen::VectorXd {
    return small.linear().A * x + small.linear().B * u;
  });
}

TEST_CASE("Equations: outputs of efforts, flows, states, derivatives and expressions") {
  DerivationOptions o;
  o.outputs = {{"i", OutputRequest::Kind::kFlow, "L", {}},
               {"vC", OutputRequest::Kind::kEffort, "C", {}},
               {"q", OutputRequest::Kind::kState, "q_C", {}},
               {"di", OutputRequest::Kind::kStateDerivative, "p_L", {}},
               {"vR_plus_vC", OutputRequest::Kind::kExpression, {}, sym("e_b2") + sym("e_b4")},
               {"power", OutputRequest::Kind::kExpression, {}, sym("e_b2") * sym("f_b2")}};
  const EquationSystem s = derive(series_rlc(), o);
  CHECK(s.explicit_outputs()[0].to_string() == "p_L/L");
  CHECK(s.explicit_outputs()[1].to_string() == "q_C/C");
  CHECK(s.explicit_outputs()[2].to_string() == "q_C");
  CHECK(s.explicit_outputs()[3].to_string() == "V - R*p_L/L - q_C/C");
  CHECK(s.explicit_outputs()[4].to_string() == "R*p_L/L + q_C/C");
  Eigen::MatrixXd c(6, 2), d(6, 1);
  c << 1, 0, 0, 4, 0, 1, -2, -4, 2, 4, 0, 0;
  d << 0, 0, 0, 1, 0, 0;
  CHECK(s.linear().C.isApprox(c));
  CHECK(s.linear().D.isApprox(d));
  CHECK(s.linear().nonlinear_outputs == std::vector<std::string>{"power"});

  DerivationOptions bad;
  bad.outputs = {{"x", OutputRequest::Kind::kFlow, "nowhere", {}}};
  CHECK_THROWS_WITH_AS((void)derive(series_rlc(), bad),
                       "error: output 'x': no bond or element is called 'nowhere'", Error);
}

TEST_CASE("Equations: conflicts and unsupported cases are errors that name the element") {
  BondGraphBuilder g;
  g.add_element("v1", K::kSf, 1.0)
      .add_element("v2", K::kSf, 1.0)
      .add_junction("J", K::kOne)
      .add_storage_or_r("R", K::kR, ConstitutiveLaw::linear(1.0))
      .add_bond("v1", "J")
      .add_bond("v2", "J")
      .add_bond("J", "R");
  CHECK_THROWS_AS((void)derive(g.build()), ModelError);

  BondGraphBuilder n;
  n.add_element("F", K::kSe, 1.0)
      .add_junction("v", K::kOne)
      .add_storage_or_r("m1", K::kI, ConstitutiveLaw::linear(1.0))
      .add_storage_or_r("m2", K::kI, ConstitutiveLaw::flow(sym("p") * sym("p")), {"x.bg", 3, 1})
      .add_bond("F", "v")
      .add_bond("v", "m1")
      .add_bond("v", "m2");
  // Small enough to derive symbolically, this is a DAE (tests/core/dae_test.cpp); above the
  // symbolic limit the index reduction it needs is not available, and the error says so.
  CHECK(derive(n.build()).is_dae());
  DerivationOptions numeric;
  numeric.symbolic_limit = 0;
  CHECK_THROWS_WITH_AS((void)derive(n.build(), numeric),
                       "x.bg:3:1: error: 'm2' (I): derivative causality in a model that is neither "
                       "linear nor small enough to derive symbolically",
                       Error);
}

TEST_CASE("same_equations: a road's speed and class change the inputs only, a law's parameter, an "
          "output, a bond's direction or a parameter becoming an input change the equations") {
  const std::string truck = read_file(kSource / "models/truck/paper.bg");
  auto parse = [](const std::string& text, std::vector<std::pair<std::string, std::string>> set) {
    ParseOptions po;
    po.overrides = std::move(set);
    return parse_and_derive(text, {}, po);
  };
  auto same = [](const ParsedModel& a, const ParsedModel& b) {
    return same_equations(a.model, b.model);
  };
  const ParsedModel base = parse(truck, {});
  std::string class_c = truck;
  const auto at = class_c.find("class = A");
  REQUIRE(at != std::string::npos);
  class_c.replace(at, 9, "class = C");
  const ParsedModel slower = parse(class_c, {{"speed", "60 [km/h]"}});
  CHECK(same(base, slower));
  CHECK(same(slower, base));
  // The system derived from one serves the other: its run on the other's road is, bit for bit,
  // the other's own.
  const auto own_inputs = harmonic_inputs(slower.model, slower.system);
  const auto shared_inputs = harmonic_inputs(slower.model, base.system);
  REQUIRE(own_inputs.has_value());
  REQUIRE(shared_inputs.has_value());
  SimulationOptions o;
  o.t_end = 2.0;
  o.dt = 1e-3;
  o.columns = {"cg.acc", "cab.disp"};
  const SimulationResult own = simulate_exact_linear(slower.system, *own_inputs, o);
  const SimulationResult shared = simulate_exact_linear(base.system, *shared_inputs, o);
  CHECK(own.columns == shared.columns);
  // The speed does change the run: the test above is not of two equal roads.
  const SimulationResult base_run =
      simulate_exact_linear(base.system, *harmonic_inputs(base.model, base.system), o);
  CHECK(base_run.columns != shared.columns);

  // A parameter an element reads (eta, in the modes' dampers).
  CHECK_FALSE(same(base, parse(truck, {{"eta", "1e-4 [s]"}})));
  CHECK_FALSE(same(base, parse(truck, {{"M", "4351 [kg]"}})));

  // Small models: one change each.
  const std::string msd =
      "bondgraph 1\nparam m = 2\nparam k = 50\nparam unread = 1\nSe F = 1\n1 v\nI mass = m\n"
      "C spring = 1/k\nbond F -> v\nbond v -> mass\nbond v -> spring\noutput x = state(spring)\n";
  const ParsedModel a = parse(msd, {});
  CHECK(same(a, parse(msd, {{"unread", "7"}})));
  CHECK_FALSE(same(a, parse(msd, {{"k", "51"}})));
  auto edited = [&](const std::string& from, const std::string& to) {
    std::string text = msd;
    const auto p = text.find(from);
    REQUIRE(p != std::string::npos);
    text.replace(p, from.size(), to);
    return parse(text, {});
  };
  CHECK_FALSE(same(a, edited("output x = state(spring)", "output x = flow(mass)")));
  CHECK_FALSE(same(a, edited("output x = state(spring)", "output y = state(spring)")));
  CHECK_FALSE(same(a, edited("bond v -> spring", "bond spring -> v")));  // power reversed
  // m a parameter in one, an input in the other, read by the same tree (Se F = m).
  std::string reads_m = msd;
  reads_m.replace(reads_m.find("Se F = 1"), 8, "Se F = m");
  std::string input_m = reads_m;
  input_m.replace(input_m.find("param m = 2\n"), 12, "input m = 2\n");
  input_m.replace(input_m.find("I mass = m"), 10, "I mass = 2");
  std::string param_m = reads_m;
  param_m.replace(param_m.find("I mass = m"), 10, "I mass = 2");
  CHECK(same(parse(param_m, {}), parse(param_m, {{"unread", "3"}})));
  CHECK_FALSE(same(parse(param_m, {}), parse(input_m, {})));
}
