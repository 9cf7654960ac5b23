// State-modulated elements: moduli, source values and laws that read the system's own states and
// bond variables. Each model is checked against a truth derived here, independently of the
// library's derivation: a closed form, a Lagrangian written by hand, a hand linearisation.

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <numbers>
#include <random>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "bondgraph/analysis.hpp"
#include "bondgraph/linearize.hpp"
#include "test_util.hpp"

using namespace bondgraph;
using bondgraph::test::column;

namespace {

const std::filesystem::path kExamples =
    std::filesystem::path(BONDGRAPH_SOURCE_DIR) / "models" / "examples";

struct Loaded {
  std::unique_ptr<SourceManager> sources;  // the model's text, for diagnostics
  Model model;
  EquationSystem system;
};

Loaded load_example(const std::string& file, const ParseOptions& po = {}) {
  auto sources = std::make_unique<SourceManager>();
  Model model = [&] {
    try {
      return load_model(kExamples / file, *sources, po);
    } catch (const ModelError& e) {
      FAIL(sources->render(e.diagnostics()));
      throw;
    }
  }();
  DerivationOptions d;
  d.outputs = model.outputs;
  EquationSystem system = derive_equations(model.graph, assign_causality(model.graph), d);
  return {std::move(sources), std::move(model), std::move(system)};
}

SimulationResult run(const Loaded& l, double t_end, double dt) {
  SimulationOptions o;
  o.t_end = t_end;
  o.dt = dt;
  o.rtol = l.model.simulation.rtol;
  o.atol = l.model.simulation.atol;
  o.x0 = initial_state(l.model, l.system);
  return simulate(l.system, signal_inputs(l.model, l.system), o);
}

double parameter(const Loaded& l, const std::string& name) {
  return *l.model.graph.parameter_value(name);
}

// Times at which `v` crosses zero going from positive to negative, by linear interpolation.
std::vector<double> downward_crossings(const std::vector<double>& t, const std::vector<double>& v) {
  std::vector<double> out;
  for (std::size_t k = 1; k < t.size(); ++k) {
    if (v[k - 1] > 0.0 && v[k] <= 0.0)
      out.push_back(t[k - 1] + (t[k] - t[k - 1]) * v[k - 1] / (v[k - 1] - v[k]));
  }
  return out;
}

}  // namespace

TEST_CASE("Modulated: the pendulum through an MTF that reads its angle keeps the exact period") {
  const Loaded l = load_example("pendulum.bg");
  CHECK_FALSE(l.system.is_linear());
  REQUIRE(l.system.states().size() == 2);
  const double g = parameter(l, "g"), len = parameter(l, "l"), m = parameter(l, "m");
  const double theta0 = 150.0 * std::numbers::pi / 180.0;
  // T = 4 sqrt(l/g) K(k), k = sin(θ0/2); K by the arithmetic–geometric mean, and by the
  // standard library's elliptic integral as a second opinion.
  const double k = std::sin(theta0 / 2.0);
  double a = 1.0, b = std::sqrt(1.0 - k * k);
  for (int i = 0; i < 40; ++i) {
    const double next = 0.5 * (a + b);
    b = std::sqrt(a * b);
    a = next;
  }
  const double big_k = std::numbers::pi / (2.0 * a);
  CHECK(big_k == doctest::Approx(std::comp_ellint_1(k)).epsilon(1e-14));
  const double period = 4.0 * std::sqrt(len / g) * big_k;
  const SimulationResult r = run(l, 20.25 * period, 1e-3);
  REQUIRE(r.ok);
  // From rest at +150° the swing rate goes negative; it crosses zero upwards at −150° and
  // downwards at each return to +150°, a whole number of periods from the start.
  const auto& omega = column(r, "omega");
  const std::vector<double> returns = downward_crossings(r.time, omega);
  REQUIRE(returns.size() >= 20);
  const double measured = returns[19] / 20.0;
  CAPTURE(measured);
  MESSAGE("pendulum period error " << std::abs(measured - period) / period);
  CAPTURE(period);
  CHECK(std::abs(measured - period) / period < 1e-6);
  // The energy, kinetic plus potential, computed here from the states.
  const auto& theta = column(r, "theta");
  const auto& p = column(r, "p_arm");
  const double e0 = m * g * len * (1.0 - std::cos(theta0));
  double worst = 0.0;
  for (std::size_t i = 0; i < r.time.size(); ++i) {
    const double e = p[i] * p[i] / (2.0 * m * len * len) + m * g * len * (1.0 - std::cos(theta[i]));
    worst = std::max(worst, std::abs(e - e0) / e0);
  }
  CAPTURE(worst);
  CHECK(worst < 1e-8);
}

TEST_CASE("Modulated: a torque-driven slider-crank keeps its kinematics and its energy balance") {
  const Loaded l = load_example("slider_crank.bg");
  // The slider's inertia is tied to the crank's through the angle-dependent modulus: eliminated
  // exactly, and said to depend on the configuration.
  REQUIRE(l.system.eliminated_storage().size() == 1);
  CHECK(l.system.eliminated_storage()[0].message.find("depends on the configuration") !=
        std::string::npos);
  CHECK_FALSE(l.system.is_dae());
  const double r = parameter(l, "r"), len = parameter(l, "L"), j = parameter(l, "J");
  const double ms = parameter(l, "ms"), torque = parameter(l, "torque");
  auto position = [&](double th) {
    return r * std::cos(th) + std::sqrt(len * len - r * r * std::sin(th) * std::sin(th));
  };
  auto ratio = [&](double th) {  // dx/dθ
    const double s = std::sin(th), c = std::cos(th);
    return -r * s * (1.0 + r * c / std::sqrt(len * len - r * r * s * s));
  };
  const SimulationResult res = run(l, 3.0, 1e-3);
  REQUIRE(res.ok);
  const auto& theta = column(res, "angle");
  const auto& omega = column(res, "omega");
  const auto& x = column(res, "position");
  const auto& v = column(res, "velocity");
  CHECK(theta.back() - theta.front() > 4.0 * std::numbers::pi);  // two turns and more
  double kinematic = 0.0, velocity = 0.0, balance = 0.0;
  const double ke0 = 0.5 * j * omega[0] * omega[0] + 0.5 * ms * v[0] * v[0];
  double work_scale = 0.0;
  for (std::size_t i = 0; i < res.time.size(); ++i) {
    // The slider's integrated position against the crank's: the rod's length is kept.
    kinematic = std::max(kinematic, std::abs(x[i] - position(theta[i])));
    velocity = std::max(velocity, std::abs(v[i] - ratio(theta[i]) * omega[i]));
    // Kinetic energy gained = work of the torque (no friction).
    const double ke = 0.5 * j * omega[i] * omega[i] + 0.5 * ms * v[i] * v[i];
    const double work = torque * (theta[i] - theta[0]);
    work_scale = std::max(work_scale, std::abs(work));
    balance = std::max(balance, std::abs(ke - ke0 - work));
  }
  CAPTURE(kinematic);
  CAPTURE(velocity);
  CAPTURE(balance);
  CHECK(kinematic < 1e-8);
  CHECK(velocity < 1e-8);
  CHECK(balance / work_scale < 1e-8);
}

namespace {

// The two-link arm of models/examples/planar_arm.bg as a Lagrangian written by hand: absolute
// angles φ1, φ2; M(φ) ω̇ = τ(φ, ω), integrated by classical Runge–Kutta at a small fixed step.
struct ArmLagrangian {
  double m1, l1, m2, l2, lc2, g;
  std::array<double, 4> rate(const std::array<double, 4>& s) const {
    const double p1 = s[0], p2 = s[1], w1 = s[2], w2 = s[3];
    const double j1 = m1 * l1 * l1, jc2 = m2 * l2 * l2 / 12.0, c = m2 * l1 * lc2;
    const double d = p1 - p2;
    const double m11 = j1 + m2 * l1 * l1, m22 = jc2 + m2 * lc2 * lc2, m12 = c * std::cos(d);
    const double r1 = -c * std::sin(d) * w2 * w2 - (m1 + m2) * g * l1 * std::sin(p1);
    const double r2 = c * std::sin(d) * w1 * w1 - m2 * g * lc2 * std::sin(p2);
    const double det = m11 * m22 - m12 * m12;
    return {w1, w2, (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det};
  }
  std::array<double, 4> step(const std::array<double, 4>& s, double h) const {
    auto add = [](const std::array<double, 4>& a, const std::array<double, 4>& b, double k) {
      std::array<double, 4> out{};
      for (int i = 0; i < 4; ++i) out[i] = a[i] + k * b[i];
      return out;
    };
    const auto k1 = rate(s), k2 = rate(add(s, k1, h / 2)), k3 = rate(add(s, k2, h / 2)),
               k4 = rate(add(s, k3, h));
    std::array<double, 4> out{};
    for (int i = 0; i < 4; ++i) out[i] = s[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    return out;
  }
};

}  // namespace

TEST_CASE("Modulated: a two-link arm under gravity follows its Lagrangian equations") {
  const Loaded l = load_example("planar_arm.bg");
  CHECK(l.system.eliminated_storage().size() == 2);
  CHECK_FALSE(l.system.is_dae());
  const ArmLagrangian arm{parameter(l, "m1"), parameter(l, "l1"),  parameter(l, "m2"),
                          parameter(l, "l2"), parameter(l, "lc2"), parameter(l, "g")};
  const SimulationResult r = run(l, 3.0, 0.01);
  REQUIRE(r.ok);
  const auto& phi1 = column(r, "angle1");
  const auto& phi2 = column(r, "angle2");
  const auto& w1 = column(r, "rate1");
  const auto& w2 = column(r, "rate2");
  std::array<double, 4> s{0.8, -0.4, 0.0, 0.0};
  CHECK(phi1[0] == s[0]);
  CHECK(phi2[0] == s[1]);
  const double h = 1e-4;  // 100 steps per output interval
  double worst = 0.0;
  for (std::size_t i = 1; i < r.time.size(); ++i) {
    for (int k = 0; k < 100; ++k) s = arm.step(s, h);
    worst = std::max({worst, std::abs(phi1[i] - s[0]), std::abs(phi2[i] - s[1]),
                      std::abs(w1[i] - s[2]), std::abs(w2[i] - s[3])});
  }
  CAPTURE(worst);
  CHECK(worst < 1e-8);
  CHECK(std::abs(phi1.back() - 0.8) > 0.1);  // it moved
}

TEST_CASE("Modulated: maglev linearised about its equilibrium has the hand-derived eigenvalues") {
  const Loaded l = load_example("maglev.bg");
  CHECK_FALSE(l.system.is_linear());
  REQUIRE(l.system.states().size() == 3);
  const double res = parameter(l, "R"), l1 = parameter(l, "L1"), l0 = parameter(l, "L0");
  const double a = parameter(l, "a"), m = parameter(l, "m"), x0 = parameter(l, "x0");
  const double i0 = parameter(l, "i0");
  // L(x) = L1 + L0/(1 + x/a) and its derivatives at x0, by hand.
  const double u = 1.0 + x0 / a;
  const double ind = l1 + l0 / u, d1 = -l0 / (a * u * u), d2 = 2.0 * l0 / (a * a * u * u * u);
  // λ̇ = V − R λ/L, ṗ = m g + ½ i² L', ẋ = p/m with i = λ/L: the Jacobian in (λ, p, x).
  Eigen::Matrix3d hand;
  hand << -res / ind, 0.0, res * i0 * d1 / ind,                           //
      i0 * d1 / ind, 0.0, -i0 * i0 * d1 * d1 / ind + 0.5 * i0 * i0 * d2,  //
      0.0, 1.0 / m, 0.0;
  // The library's states, in its order, at the model's initial state (the equilibrium).
  OperatingPoint point;
  const std::vector<double> x = initial_state(l.model, l.system);
  point.x = Eigen::Map<const Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
  point.u = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(l.system.inputs().size()));
  signal_inputs(l.model, l.system)(0.0, {point.u.data(), l.system.inputs().size()});
  Eigen::VectorXd rate;
  const LinearModel lin = linearize(l.system, point, &rate);
  // An equilibrium: nothing moves there (up to rounding of i0 and the flux).
  CHECK(rate.cwiseAbs().maxCoeff() < 1e-12);
  Eigen::EigenSolver<Eigen::Matrix3d> expected(hand);
  Eigen::EigenSolver<Eigen::MatrixXd> got(lin.A);
  auto sorted = [](Eigen::VectorXcd v) {
    std::vector<std::complex<double>> out(v.data(), v.data() + v.size());
    std::sort(out.begin(), out.end(), [](auto p, auto q) {
      return p.real() != q.real() ? p.real() < q.real() : p.imag() < q.imag();
    });
    return out;
  };
  const auto e = sorted(expected.eigenvalues()), gv = sorted(got.eigenvalues());
  REQUIRE(gv.size() == 3);
  for (std::size_t k = 0; k < 3; ++k) {
    CAPTURE(e[k]);
    CAPTURE(gv[k]);
    CHECK(std::abs(gv[k] - e[k]) / std::abs(e[k]) < 1e-9);
  }
  CHECK(e.back().real() > 0.0);  // the unstable pole of levitation
  // The same through the modal analysis the modes command uses.
  const ModalAnalysis modes = modal_analysis(lin);
  CHECK(modes.modes.size() + modes.zero_modes.size() >= 2);
}

TEST_CASE("Modulated: state(), effort() and flow() resolve to the system's variables") {
  // A damper whose resistance grows with the spring's extension, and a force fed back from the
  // mass's velocity: ẋ by hand.
  const auto p = test::parse_and_derive(R"(bondgraph 1
param m = 2
param k = 50
param c0 = 3
param c1 = 7
param gain = 0.5
1 v
I mass = m
C spring = 1 / k
R damper = c0 + c1 * state(spring)^2
MSe push = -gain * flow(mass)
bond push -> v
bond v -> mass
bond v -> spring
bond v -> damper
)");
  const EquationSystem& s = p.system;
  REQUIRE(s.states().size() == 2);
  CHECK(s.inputs().empty());  // the controlled source is no input
  const double pm = 0.7, q = 0.3;
  Eigen::VectorXd x(2), xdot;
  x << pm, q;  // p_mass, q_spring
  s.evaluate(x, Eigen::VectorXd(), 0.0, xdot);
  const double v = pm / 2.0;
  CHECK(xdot[0] == doctest::Approx(-0.5 * v - 50 * q - (3 + 7 * q * q) * v).epsilon(1e-14));
  CHECK(xdot[1] == doctest::Approx(v).epsilon(1e-14));
  // The compiled form and its analytic Jacobian agree.
  const CompiledSystem c(s);
  CHECK(test::sparse_jacobian_error(c, {pm, q}, {}, 0.0) < 1e-7);
}

TEST_CASE("Modulated: the compiled analytic Jacobian includes the moduli's derivatives exactly") {
  // Against the symbolic partial derivatives of the explicit form (linearize()), at random
  // states: a different route to the same derivatives, so agreement to rounding.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (const char* file : {"pendulum.bg", "slider_crank.bg", "planar_arm.bg", "maglev.bg"}) {
    CAPTURE(std::string(file));
    const Loaded l = load_example(file);
    const CompiledSystem c(l.system);
    REQUIRE(c.has_sparse_jacobian());
    const std::size_t n = l.system.states().size(), m = l.system.inputs().size();
    EvaluationWorkspace w = c.workspace();
    const std::vector<double> x0 = initial_state(l.model, l.system);
    for (int trial = 0; trial < 5; ++trial) {
      OperatingPoint point;
      point.x.resize(static_cast<Eigen::Index>(n));
      for (std::size_t i = 0; i < n; ++i)  // about the initial state, within 10 %
        point.x[static_cast<Eigen::Index>(i)] =
            x0[i] * (1.0 + 0.1 * uniform(rng)) + 0.1 * uniform(rng) * (x0[i] == 0.0);
      point.u = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(m));
      signal_inputs(l.model, l.system)(0.0, {point.u.data(), m});
      const Eigen::MatrixXd exact = linearize(l.system, point).A;
      std::vector<double> values(c.jacobian_columns().size());
      c.sparse_jacobian(0.0, {point.x.data(), n}, {point.u.data(), m}, {}, values, w);
      Eigen::MatrixXd got = Eigen::MatrixXd::Zero(exact.rows(), exact.cols());
      for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t k = c.jacobian_row_begin()[i]; k < c.jacobian_row_begin()[i + 1]; ++k)
          got(static_cast<Eigen::Index>(i), c.jacobian_columns()[k]) = values[k];
      }
      const double err = (got - exact).cwiseAbs().maxCoeff() / (1.0 + exact.cwiseAbs().maxCoeff());
      CAPTURE(err);
      CHECK(err < 1e-12);
    }
  }
}

TEST_CASE("Modulated: linearize() gives a linear model's own matrices and refuses a DAE") {
  const Loaded lin = load_example("quarter_car.bg");
  REQUIRE(lin.system.is_linear());
  OperatingPoint point;
  point.x = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(lin.system.states().size()), 0.3);
  point.u = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(lin.system.inputs().size()));
  CHECK(linearize(lin.system, point).A.isApprox(lin.system.linear().A, 0.0));
  point.u.resize(0);
  CHECK_THROWS_WITH_AS((void)linearize(lin.system, point),
                       doctest::Contains("expected 4 states and 1"), Error);
  const Loaded dae = load_example("nonlinear_loop.bg");
  REQUIRE(dae.system.is_dae());
  OperatingPoint p2;
  p2.x = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(dae.system.states().size()));
  p2.u = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(dae.system.inputs().size()));
  CHECK_THROWS_WITH_AS((void)linearize(dae.system, p2), doctest::Contains("DAE is not supported"),
                       Error);
}

namespace {

// The derivation's error for a model text, or "" when it derives.
std::string derivation_error(const std::string& text) {
  SourceManager sources;
  const Model m = parse_model(text, "m.bg", sources);
  DerivationOptions d;
  d.outputs = m.outputs;
  try {
    (void)derive_equations(m.graph, assign_causality(m.graph), d);
  } catch (const Error& e) {
    return e.what();
  }
  return {};
}

// Two inertias rigidly joined (m2 in derivative causality) and `extra` lines.
std::string tied(const std::string& extra) {
  return "bondgraph 1\nparam I1 = 1\nparam I2 = 3\nSe F = 1\n1 a\nI m1 = I1\nI m2 = I2\n"
         "bond F -> a\nbond a -> m1\nbond a -> m2\n" +
         extra;
}

}  // namespace

TEST_CASE("Modulated: what the derivation cannot do right is a located error, never a number") {
  // A controlled source reading a tied effort through a nonlinear function: the rates would
  // enter their own equations nonlinearly (no mass matrix).
  CHECK(derivation_error(tied("MSe ctl = 0.5 * sin(effort(m2))\nbond ctl -> a\n"))
            .find("m.bg:6:3: error: 'm1' (I): the state derivatives tied by derivative "
                  "causality enter dp_m1/dt nonlinearly") != std::string::npos);
  // ... linearly, it is a mass matrix and derives.
  CHECK(derivation_error(tied("MSe ctl = 0.5 * effort(m2)\nbond ctl -> a\n")).empty());
  // An imposed flow that reads a tied effort: index two.
  CHECK(derivation_error(tied("MSf src = 0.5 * effort(m2)\n1 b\nI m3 = 2\nbond src -> b\n"
                              "bond b -> m3\n"))
            .find("'m3' (I): derivative causality whose f_b5 reads the rate der_p_m1") !=
        std::string::npos);
  // A modulus that jumps in derivative causality would lose the momentum's jump.
  CHECK(derivation_error("bondgraph 1\nSe F = 1\n1 a\nI m1 = 1\nMTF tr = 1 + step(t - 1)\n"
                         "1 b\nI m2 = 2\nbond F -> a\nbond a -> m1\nbond a -> tr.p1\n"
                         "bond tr.p2 -> b\nbond b -> m2\n")
            .find("derivative causality ties it through 'step(t - 1)', which jumps") !=
        std::string::npos);
}

TEST_CASE("Modulated: a law that reads its own state is nonlinear in it, energy included") {
  // C c = 1 + state(c)^2 is the law e = q / (1 + q^2), whose energy is ln(1 + q^2) / 2.
  const auto p = test::parse_and_derive(
      "bondgraph 1\nSe F = 1\n1 v\nI m = 1\nC c = 1 + state(c)^2\nbond F -> v -> m\n"
      "bond v -> c\n");
  Eigen::VectorXd x(2);
  x << 0.0, 2.0;  // p_m, q_c
  CHECK(p.system.stored_energy(x) == doctest::Approx(0.5 * std::log(5.0)).epsilon(1e-12));
  Eigen::VectorXd xdot;
  p.system.evaluate(x, Eigen::VectorXd::Constant(1, 1.0), 0.0, xdot);
  CHECK(xdot[0] == doctest::Approx(1.0 - 2.0 / 5.0).epsilon(1e-14));
}

TEST_CASE("Modulated: equations that read t are not linearised at one instant") {
  // A Mathieu oscillator: frozen at t = 0 it would look stable; pumped, it grows.
  const auto p = test::parse_and_derive(
      "bondgraph 1\nI m = 1\n1 v\nR d = 0.05\nC k : e = (1 + 0.8 * sin(2 * t)) * q\n"
      "bond v -> m\nbond v -> d\nbond v -> k\n");
  OperatingPoint point;
  point.x = Eigen::VectorXd::Zero(2);
  point.u = Eigen::VectorXd::Zero(0);
  CHECK_THROWS_WITH_AS((void)linearize(p.system, point),
                       doctest::Contains("reads t: the equations vary"), Error);
}
