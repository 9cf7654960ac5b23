// Storage fields whose energy is not quadratic, with a port in derivative causality: the port's
// momentum (displacement) is an algebraic variable fixed by the energy's gradient and what the
// graph imposes, and its rate follows from the Hessian (docs/equations.md, "Fields"). Each model
// is checked against its hand-derived ODE, integrated here by classical RK4 (step 1e-4 s, far
// below the tolerance), under IDA and under CVODE with KINSOL, and by its energy balance.

#include <cmath>
#include <functional>

#include <doctest/doctest.h>

#include "bondgraph/simulation.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace field_dae {

// Classical RK4 for ẏ = f(t, y) from y(0) = y0 with step h; y sampled every `every` steps.
std::vector<Eigen::Vector2d> rk4(const std::function<Eigen::Vector2d(double, const Eigen::Vector2d&)>& f,
                                 const Eigen::Vector2d& y0, double h, int steps, int every) {
  std::vector<Eigen::Vector2d> out{y0};
  Eigen::Vector2d y = y0;
  for (int k = 0; k < steps; ++k) {
    const double t = k * h;
    const Eigen::Vector2d k1 = f(t, y), k2 = f(t + 0.5 * h, y + 0.5 * h * k1),
                          k3 = f(t + 0.5 * h, y + 0.5 * h * k2), k4 = f(t + h, y + h * k3);
    y += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
    if ((k + 1) % every == 0) out.push_back(y);
  }
  return out;
}

// ∫ g dt over samples spaced dt (an even number of intervals), by Simpson's rule.
double simpson(const std::vector<double>& g, double dt) {
  double total = 0.0;
  for (std::size_t k = 0; k + 2 < g.size(); k += 2) total += dt / 3 * (g[k] + 4 * g[k + 1] + g[k + 2]);
  return total;
}

// A run from the model's initial state at tight tolerances.
SimulationResult run(const test::ParsedModel& p, Solver solver, double t_end) {
  SimulationOptions o;
  o.t_end = t_end;
  o.dt = 0.01;
  o.solver = solver;
  o.x0 = initial_state(p.model, p.system);
  o.rtol = 1e-10;
  o.atol = 1e-12;
  return simulate(p.system, signal_inputs(p.model, p.system), o);
}

// H(end) − H(start) by the library, from the run's columns of every state and algebraic
// variable.
double stored_energy_change(const EquationSystem& s, const SimulationResult& r) {
  const auto n = static_cast<Eigen::Index>(s.states().size());
  const auto nz = static_cast<Eigen::Index>(s.algebraic().size());
  Eigen::VectorXd x0(n), xe(n), z0(nz), ze(nz);
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto& c = test::column(r, s.states()[static_cast<std::size_t>(i)].name);
    x0[i] = c.front();
    xe[i] = c.back();
  }
  for (Eigen::Index i = 0; i < nz; ++i) {
    const auto& c = test::column(r, s.algebraic()[static_cast<std::size_t>(i)].name);
    z0[i] = c.front();
    ze[i] = c.back();
  }
  return s.stored_energy(xe, ze) - s.stored_energy(x0, z0);
}

// A mass on port a of a 2-port spring field whose port b is pulled by a force F(t): b is in
// derivative causality, its displacement q_b algebraic,
//   H = ½ k1 qa² + ½ k2 qb² + ¼ β (qa − qb)⁴,   ∂H/∂qb = k2 qb − β (qa − qb)³ = F(t).
constexpr double kM = 2.0, kC = 0.8, kK1 = 50.0, kK2 = 30.0, kBeta = 400.0, kF0 = 3.0, kW = 5.0;
const char* const kPulledSpring =
    "bondgraph 1\n"
    "param m = 2\nparam c = 0.8\nparam k1 = 50\nparam k2 = 30\nparam beta = 400\n"
    "param F0 = 3\nparam w = 5\n"
    "Se F = F0*sin(w*t)\n"
    "1 v\nI mass = m\nR damper = c\n"
    "C field K ports (a, b) : energy = 0.5*k1*q1^2 + 0.5*k2*q2^2 + 0.25*beta*(q1 - q2)^4\n"
    "bond v -> mass\nbond v -> damper\nbond v -> K.a\nbond F -> K.b\n"
    "init K.a = 0.1\ninit mass = 0.3\n"
    "output vb = flow(F)\noutput v = flow(mass)\n";

// q_b(qa, t) by Newton on the monotone ∂H/∂qb − F.
double pulled_qb(double qa, double t) {
  const double f = kF0 * std::sin(kW * t);
  double qb = 0.0;
  for (int it = 0; it < 60; ++it) {
    const double d = qa - qb, r = kK2 * qb - kBeta * d * d * d - f;
    const double step = r / (kK2 + 3 * kBeta * d * d);
    qb -= step;
    if (std::abs(step) < 1e-16) break;
  }
  return qb;
}

// Two states (qa, p): q̇a = p/m, ṗ = −(k1 qa + β (qa − qb)³) − c p/m.
Eigen::Vector2d pulled_rhs(double t, const Eigen::Vector2d& y) {
  const double qa = y[0], p = y[1], d = qa - pulled_qb(qa, t);
  return {p / kM, -(kK1 * qa + kBeta * d * d * d) - kC * p / kM};
}

double pulled_energy(double qa, double qb, double p) {
  const double d = qa - qb;
  return 0.5 * kK1 * qa * qa + 0.5 * kK2 * qb * qb + 0.25 * kBeta * d * d * d * d +
         0.5 * p * p / kM;
}

// A spring on port a of a 2-port inertia field whose kinetic energy couples the momenta, its
// port b driven at the velocity V(t): b is in derivative causality, its momentum p_b algebraic,
//   H = pa²/(2 m1) + pb²/(2 m2) + ¼ ε pa² pb²,   ∂H/∂pb = pb (1/m2 + ½ ε pa²) = V(t),
// so pb is explicit here, the closed form the tool's Newton is checked against.
constexpr double kM1 = 1.5, kM2 = 0.5, kEps = 0.8, kSpring = 20.0, kV0 = 0.6, kWv = 3.0;
const char* const kDrivenInertia =
    "bondgraph 1\n"
    "param m1 = 1.5\nparam m2 = 0.5\nparam eps = 0.8\nparam k = 20\nparam V0 = 0.6\n"
    "param w = 3\n"
    "Sf V = V0*sin(w*t)\n"
    "I field M ports (a, b) : energy = 0.5*p1^2/m1 + 0.5*p2^2/m2 + 0.25*eps*p1^2*p2^2\n"
    "1 j\nC spring = 1/k\n"
    "bond j -> M.a\nbond j -> spring\nbond V -> M.b\n"
    "init M.a = 0.4\ninit spring = 0.05\n"
    "output force = effort(V)\n";

double driven_pb(double pa, double t) {
  return kV0 * std::sin(kWv * t) / (1.0 / kM2 + 0.5 * kEps * pa * pa);
}

// Two states (q, pa): q̇ = ∂H/∂pa = pa/m1 + ½ ε pa pb², ṗa = −k q.
Eigen::Vector2d driven_rhs(double t, const Eigen::Vector2d& y) {
  const double q = y[0], pa = y[1], pb = driven_pb(pa, t);
  return {pa / kM1 + 0.5 * kEps * pa * pb * pb, -kSpring * q};
}

}  // namespace field_dae

TEST_CASE("Field DAE: a non-quadratic C-field pulled at one port against the hand ODE") {
  using namespace field_dae;
  const test::ParsedModel p = test::parse_and_derive(kPulledSpring);
  const EquationSystem& s = p.system;
  REQUIRE(s.states().size() == 2);
  REQUIRE(s.algebraic().size() == 1);
  const AlgebraicVariable& z = s.algebraic()[0];
  CHECK(z.name == "q_K.b");
  CHECK(z.kind == AlgebraicVariable::Kind::kStorageState);
  CHECK(z.message ==
        "port b of storage field 'K' (C-field) is in derivative causality with a non-quadratic "
        "energy: its displacement q_K.b is an algebraic variable, fixed by the energy's gradient "
        "and the effort the graph imposes");
  REQUIRE(s.eliminated_storage().size() == 1);
  CHECK(s.eliminated_storage()[0].message ==
        "port b of storage field 'K' (C-field) is in derivative causality with a non-quadratic "
        "energy: its displacement is the algebraic variable and output 'q_K.b'");
  const std::size_t iq = test::state_index(s, "q_K.a"), ip = test::state_index(s, "p_mass");

  for (const Solver solver : {Solver::kIda, Solver::kCvodeBdf}) {
    const std::string name = to_string(solver);
    CAPTURE(name);
    const SimulationResult r = run(p, solver, 3.0);
    REQUIRE_MESSAGE(r.ok, r.message);
    const auto hand = rk4(pulled_rhs, {0.1, 0.3}, 1e-4, 30000, 100);
    REQUIRE(hand.size() == r.time.size());
    const auto& qa = test::column(r, "q_K.a");
    const auto& pm = test::column(r, "p_mass");
    const auto& qb = test::column(r, "q_K.b");
    const auto& vb = test::column(r, "vb");
    const auto& v = test::column(r, "v");
    double worst = 0.0, worst_qb = 0.0, worst_rate = 0.0;
    std::vector<double> supplied(r.time.size());
    for (std::size_t k = 0; k < r.time.size(); ++k) {
      const double t = r.time[k];
      worst = std::max({worst, std::abs(qa[k] - hand[k][0]), std::abs(pm[k] - hand[k][1]) / 10});
      worst_qb = std::max(worst_qb, std::abs(qb[k] - pulled_qb(qa[k], t)));
      // q̇b from the time derivative of k2 qb − β d³ = F: (k2 + 3βd²) q̇b = Ḟ + 3βd² q̇a.
      const double d = qa[k] - qb[k], g = 3 * kBeta * d * d;
      const double rate = (kF0 * kW * std::cos(kW * t) + g * v[k]) / (kK2 + g);
      worst_rate = std::max(worst_rate, std::abs(vb[k] - rate));
      supplied[k] = kF0 * std::sin(kW * t) * vb[k] - kC * v[k] * v[k];
    }
    MESSAGE(name << ": largest state error " << worst << ", q_K.b error " << worst_qb
                 << ", port b rate error " << worst_rate);
    CHECK(worst < 1e-8);
    CHECK(worst_qb < 1e-9);
    CHECK(worst_rate < 1e-8);
    // Energy: H(end) − H(0) = ∫ (F q̇b − c v²) dt, H at the algebraic q_b from the library.
    Eigen::VectorXd xe(2), ze(1);
    xe[static_cast<Eigen::Index>(iq)] = qa.back();
    xe[static_cast<Eigen::Index>(ip)] = pm.back();
    ze << qb.back();
    CHECK(s.stored_energy(xe, ze) ==
          doctest::Approx(pulled_energy(qa.back(), qb.back(), pm.back())).epsilon(1e-13));
    CHECK(stored_energy_change(s, r) == doctest::Approx(simpson(supplied, 0.01)).epsilon(1e-5));
  }
  // Without z the field's energy is not defined: a clear error, not a number.
  Eigen::VectorXd x = Eigen::VectorXd::Zero(2);
  CHECK_THROWS_WITH_AS((void)s.stored_energy(x),
                       "error: the energy of a field reads its port's algebraic variable 'q_K.b' "
                       "(a port in derivative causality): use stored_energy(x, z)",
                       Error);
}

TEST_CASE("Field DAE: a non-quadratic I-field driven at one port's velocity against the hand ODE") {
  using namespace field_dae;
  const test::ParsedModel p = test::parse_and_derive(kDrivenInertia);
  const EquationSystem& s = p.system;
  REQUIRE(s.states().size() == 2);
  REQUIRE(s.algebraic().size() == 1);
  CHECK(s.algebraic()[0].name == "p_M.b");
  CHECK(test::state_index(s, "p_M.a") < 2);

  for (const Solver solver : {Solver::kIda, Solver::kCvodeBdf}) {
    const std::string name = to_string(solver);
    CAPTURE(name);
    const SimulationResult r = run(p, solver, 3.0);
    REQUIRE_MESSAGE(r.ok, r.message);
    const auto hand = rk4(driven_rhs, {0.05, 0.4}, 1e-4, 30000, 100);
    REQUIRE(hand.size() == r.time.size());
    const auto& q = test::column(r, "q_spring");
    const auto& pa = test::column(r, "p_M.a");
    const auto& pb = test::column(r, "p_M.b");
    const auto& force = test::column(r, "force");
    double worst = 0.0, worst_pb = 0.0, worst_force = 0.0;
    std::vector<double> supplied(r.time.size());
    for (std::size_t k = 0; k < r.time.size(); ++k) {
      const double t = r.time[k];
      worst = std::max({worst, std::abs(q[k] - hand[k][0]), std::abs(pa[k] - hand[k][1])});
      worst_pb = std::max(worst_pb, std::abs(pb[k] - driven_pb(pa[k], t)));
      // The force the source gives: ṗb = d/dt [V / D(pa)], D = 1/m2 + ½ ε pa², ṗa = −k q.
      const double dd = 1.0 / kM2 + 0.5 * kEps * pa[k] * pa[k];
      const double vel = kV0 * std::sin(kWv * t), acc = kV0 * kWv * std::cos(kWv * t);
      const double expected = acc / dd - vel * kEps * pa[k] * (-kSpring * q[k]) / (dd * dd);
      worst_force = std::max(worst_force, std::abs(force[k] - expected));
      supplied[k] = force[k] * vel;
    }
    MESSAGE(name << ": largest state error " << worst << ", p_M.b error " << worst_pb
                 << ", force error " << worst_force);
    CHECK(worst < 1e-8);
    CHECK(worst_pb < 1e-9);
    CHECK(worst_force < 1e-8);
    CHECK(stored_energy_change(s, r) == doctest::Approx(simpson(supplied, 0.01)).epsilon(1e-5));
  }
}

TEST_CASE("Field DAE: a linear field's port in derivative causality gives its rate to outputs") {
  // The quadratic version of the pulled spring: q_b = (F + κ qa)/(k2 + κ), and the flow of the
  // source is q̇b = (Ḟ + κ q̇a)/(k2 + κ). The rate q̇a is read by the output's program step
  // although no state derivative is tied to it (it once read 0 there).
  using namespace field_dae;
  std::string text = kPulledSpring;
  const std::string quartic = "0.25*beta*(q1 - q2)^4";
  text.replace(text.find(quartic), quartic.size(), "0.5*beta*(q1 - q2)^2");
  const test::ParsedModel p = test::parse_and_derive(text);
  const EquationSystem& s = p.system;
  REQUIRE(s.algebraic().empty());
  for (const Solver solver : {Solver::kIda, Solver::kCvodeBdf}) {
    const std::string name = to_string(solver);
    CAPTURE(name);
    const SimulationResult r = run(p, solver, 1.0);
    REQUIRE_MESSAGE(r.ok, r.message);
    const auto& qa = test::column(r, "q_K.a");
    const auto& qb = test::column(r, "q_K.b");
    const auto& vb = test::column(r, "vb");
    const auto& v = test::column(r, "v");
    double worst = 0.0;
    for (std::size_t k = 0; k < r.time.size(); ++k) {
      const double t = r.time[k];
      const double f = kF0 * std::sin(kW * t), df = kF0 * kW * std::cos(kW * t);
      worst = std::max({worst, std::abs(qb[k] - (f + kBeta * qa[k]) / (kK2 + kBeta)),
                        std::abs(vb[k] - (df + kBeta * v[k]) / (kK2 + kBeta))});
    }
    MESSAGE(name << ": largest error of q_K.b and its rate: " << worst);
    CHECK(worst < 1e-9);
  }
}

TEST_CASE("Field DAE: IDA starts where the algebraic constraint moves with an input at t0") {
  // The pulled spring at rest with F = F0 t: g = 0 holds at t = 0 with z = 0 but ż = F0/k2 ≠ 0.
  // With ż guessed 0 the first step's error estimate is O(h) in z and IDA gave up at h = 4e-11.
  using namespace field_dae;
  std::string text = kPulledSpring;
  text.replace(text.find("F0*sin(w*t)"), 11, "F0*t");
  text.replace(text.find("init K.a = 0.1\ninit mass = 0.3\n"), 31, "");
  const test::ParsedModel p = test::parse_and_derive(text);
  std::vector<std::vector<double>> q_b;
  for (const Solver solver : {Solver::kIda, Solver::kCvodeBdf}) {
    const std::string name = to_string(solver);
    CAPTURE(name);
    const SimulationResult r = run(p, solver, 0.5);
    REQUIRE_MESSAGE(r.ok, r.message);
    q_b.push_back(test::column(r, "q_K.b"));
    CHECK(test::column(r, "vb")[0] == doctest::Approx(kF0 / kK2).epsilon(1e-9));
  }
  double worst = 0.0;
  for (std::size_t k = 0; k < q_b[0].size(); ++k) worst = std::max(worst, std::abs(q_b[0][k] - q_b[1][k]));
  MESSAGE("IDA against CVODE with KINSOL: largest q_K.b difference " << worst);
  CHECK(worst < 1e-9);
}
