// Semi-explicit DAEs: nonlinear algebraic loops, R laws written for the other causality and
// nonlinear storage in derivative causality. Each example is checked against an independent
// derivation (a closed form, or the hand-derived explicit ODE integrated here by classical RK4
// at a step small enough that its error is far below the tolerance), under IDA and under CVODE
// with KINSOL, with the energy oracle on top.

#include <cmath>
#include <functional>
#include <random>

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include "bondgraph/export.hpp"
#include "bondgraph/simulation.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

using Run = test::SimulatedModel;

Run run(const std::string& text, const SimulationOptions& o = {}) {
  return test::parse_and_simulate(text, o);
}

using test::column;

// x(t) of the scalar ODE ẋ = f(x) from x(0) = x0 by classical RK4 with step h, sampled every
// `every` steps.
std::vector<double> rk4(const std::function<double(double)>& f, double x0, double h, int steps,
                        int every) {
  std::vector<double> out{x0};
  double x = x0;
  for (int k = 1; k <= steps; ++k) {
    const double k1 = f(x), k2 = f(x + 0.5 * h * k1), k3 = f(x + 0.5 * h * k2), k4 = f(x + h * k3);
    x += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
    if (k % every == 0) out.push_back(x);
  }
  return out;
}

// Power balance of the junction structure at random states, algebraic values and inputs:
// Σ storage power = supplied − dissipated holds for any values, solved or not.
void check_power_balance(const EquationSystem& s, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<double> d(-2.0, 2.0);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd x(static_cast<Eigen::Index>(s.states().size()));
    Eigen::VectorXd z(static_cast<Eigen::Index>(s.algebraic().size()));
    Eigen::VectorXd u(static_cast<Eigen::Index>(s.inputs().size()));
    for (auto* v : {&x, &z, &u}) {
      for (Eigen::Index i = 0; i < v->size(); ++i) (*v)[i] = d(gen);
    }
    const auto values = s.evaluate_all(x, u, 0.0, z);
    const double stored = s.storage_power().evaluate(values);
    const double balance =
        s.supplied_power().evaluate(values) - s.dissipated_power().evaluate(values);
    CHECK(stored == doctest::Approx(balance).epsilon(1e-12));
  }
}

// Two resistors in a loop with no storage between them (models/examples/resistor_loop.bg), the
// second one quadratic, e = k f |f|. Causality puts r2 in conductance causality (f from e): with
// the law written for it, f = sign(e) √(|e|/k), the loop is torn at r2's flow; with the law
// written as e = k f |f|, that flow is solved from the law. Same physics, two DAEs.
std::string loop_model(const std::string& r2_law) {
  return "bondgraph 1\n"
         "param R1 = 1\nparam k = 2\nparam R3 = 3\nparam L = 0.5\n"
         "input E = 1\n"
         "Se source = E\n1 a\nR r1 = R1\n0 b\nR r2 : " +
         r2_law +
         "\n1 c\nR r3 = R3\nI coil = L\n"
         "bond source -> a -> r1\nbond a -> b -> r2\nbond b -> c -> r3\nbond c -> coil\n"
         "output i = flow(coil)\n";
}
const std::string kLoopTorn = loop_model("f = sign(e)*sqrt(abs(e)/k)");
const std::string kLoopInverted = loop_model("e = k*f*abs(f)");

// The hand derivation: with i = p/L and c = E − R1 i, the r2 flow solves R1 f + k f|f| = c
// (a quadratic on either sign of c), e_b = k f|f|, and ṗ = e_b − R3 i.
double loop_rhs(double p) {
  const double R1 = 1, k = 2, R3 = 3, L = 0.5, E = 1;
  const double i = p / L, c = E - R1 * i;
  const double f = c >= 0 ? (-R1 + std::sqrt(R1 * R1 + 4 * k * c)) / (2 * k)
                          : (R1 - std::sqrt(R1 * R1 - 4 * k * c)) / (2 * k);
  return k * f * std::abs(f) - R3 * i;
}

}  // namespace

TEST_CASE("DAE: a nonlinear algebraic loop is torn at the nonlinear law and named") {
  const test::ParsedModel p = test::parse_and_derive(kLoopTorn);
  const EquationSystem& s = p.system;
  REQUIRE(s.is_dae());
  REQUIRE(s.algebraic().size() == 1);
  const AlgebraicVariable& z = s.algebraic()[0];
  CHECK(z.kind == AlgebraicVariable::Kind::kLoop);
  CHECK(z.name == "f_b4");
  CHECK(z.bonds == std::vector<std::string>{"b2", "b3", "b4"});  // r1, a–b, r2
  CHECK(z.message ==
        "nonlinear algebraic loop through bonds b2, b3, b4: f_b4 (the law of 'r2' (R)) is an "
        "algebraic variable solved at run time");
  CHECK_FALSE(s.is_linear());
  // The residual is zero exactly where f_b4 is r2's flow in the solved loop.
  const double p0 = 0.3;
  const double i = p0 / 0.5, c = 1 - i;
  const double f = (-1 + std::sqrt(1 + 8 * c)) / 4;
  Eigen::VectorXd x(1), zv(1), u(1), xdot, residual;
  x << p0;
  u << 1.0;
  zv << f;
  s.evaluate(x, zv, u, 0.0, xdot, residual);
  CHECK(std::abs(residual[0]) < 1e-14);
  CHECK(xdot[0] == doctest::Approx(loop_rhs(p0)).epsilon(1e-13));
  zv << 0.1;
  s.evaluate(x, zv, u, 0.0, xdot, residual);
  CHECK(std::abs(residual[0]) > 1e-3);
  check_power_balance(s, 1);

  // Written as e = k f |f|, the same flow is solved from the law instead.
  const test::ParsedModel q = test::parse_and_derive(kLoopInverted);
  REQUIRE(q.system.algebraic().size() == 1);
  CHECK(q.system.algebraic()[0].kind == AlgebraicVariable::Kind::kInvertedLaw);
  CHECK(q.system.algebraic()[0].name == "f_b4");
  zv << f;
  q.system.evaluate(x, zv, u, 0.0, xdot, residual);
  CHECK(std::abs(residual[0]) < 1e-14);
  CHECK(xdot[0] == doctest::Approx(loop_rhs(p0)).epsilon(1e-13));
  check_power_balance(q.system, 5);
  // An ODE-only evaluation of a DAE is refused, not silently wrong.
  CHECK_THROWS_AS(s.evaluate(x, u, 0.0, xdot), Error);
}

TEST_CASE("DAE: the nonlinear loop under IDA and under CVODE with KINSOL matches the hand ODE") {
  // Reference: RK4 at h = 1e-4 s (error ~1e-13 here) on the hand-derived ODE.
  const std::vector<double> ref = rk4(loop_rhs, 0.0, 1e-4, 20000, 100);  // every 10 ms to 2 s
  for (const std::string& model : {kLoopTorn, kLoopInverted}) {
    for (const Solver solver : {Solver::kIda, Solver::kCvodeBdf, Solver::kRk4}) {
      CAPTURE(model);
      const std::string name = to_string(solver);
      CAPTURE(name);
      SimulationOptions o;
      o.t_end = 2.0;
      o.dt = 0.01;
      o.solver = solver;
      o.rtol = 1e-10;
      o.atol = 1e-12;
      o.max_step = 1e-3;  // RK4's fixed step
      const Run r = run(model, o);
      REQUIRE_MESSAGE(r.result.ok, r.result.message);
      const auto& p = column(r.result, "p_coil");
      const auto& flow = column(r.result, "f_b4");  // the algebraic variable is a result column
      REQUIRE(p.size() == ref.size());
      double worst = 0.0;
      for (std::size_t k = 0; k < p.size(); ++k) {
        worst = std::max(worst, std::abs(p[k] - ref[k]));
        const double i = p[k] / 0.5, c = 1 - i;
        const double f = c >= 0 ? (-1 + std::sqrt(1 + 8 * c)) / 4 : (1 - std::sqrt(1 - 8 * c)) / 4;
        CHECK(flow[k] == doctest::Approx(f).epsilon(1e-7));
      }
      MESSAGE(name << ": max |p - p_ref| = " << worst);
      CHECK(worst < (solver == Solver::kRk4 ? 1e-6 : 1e-7));
      if (solver == Solver::kCvodeBdf) {
        CHECK(r.result.statistics.algebraic_solves > 0);
      }
    }
  }
}

TEST_CASE("DAE: an R law written for the other causality is solved from the law") {
  // A charged capacitor discharging through a diode-like R whose law gives the effort,
  // e = V0 sinh(f/I0), while the capacitor sets the effort: f = I0 asinh(e/V0) at run time.
  const char* model =
      "bondgraph 1\n"
      "param C0 = 0.5\nparam V0 = 0.2\nparam I0 = 0.1\n"
      "C cap = C0\n0 node\nR diode : e = V0*sinh(f/I0)\n"
      "bond node -> cap\nbond node -> diode\n"
      "init cap = 1\n"
      "output v = effort(cap)\n";
  const test::ParsedModel p = test::parse_and_derive(model);
  REQUIRE(p.system.algebraic().size() == 1);
  const AlgebraicVariable& z = p.system.algebraic()[0];
  CHECK(z.kind == AlgebraicVariable::Kind::kInvertedLaw);
  CHECK(z.name == "f_b2");
  CHECK(z.message ==
        "'diode' (R): its law gives the effort but causality needs the flow, so f_b2 is an "
        "algebraic variable solved from the law at run time");
  check_power_balance(p.system, 2);
  // q̇ = −I0 asinh(q/(C0 V0)).
  const std::vector<double> ref =
      rk4([](double q) { return -0.1 * std::asinh(q / (0.5 * 0.2)); }, 1.0, 1e-4, 30000, 100);
  for (const Solver solver : {Solver::kIda, Solver::kCvodeBdf}) {
    const std::string name = to_string(solver);
    CAPTURE(name);
    SimulationOptions o;
    o.t_end = 3.0;
    o.dt = 0.01;
    o.solver = solver;
    o.rtol = 1e-10;
    o.atol = 1e-12;
    o.x0 = initial_state(p.model, p.system);
    const SimulationResult r = simulate(p.system, signal_inputs(p.model, p.system), o);
    REQUIRE_MESSAGE(r.ok, r.message);
    const auto& q = column(r, "q_cap");
    REQUIRE(q.size() == ref.size());
    double worst = 0.0;
    for (std::size_t k = 0; k < q.size(); ++k) worst = std::max(worst, std::abs(q[k] - ref[k]));
    MESSAGE(name << ": max |q - q_ref| = " << worst);
    CHECK(worst < 1e-7);
    // Energy: H(0) − H(t) = ∫ e f dt dissipated, by Simpson over the 10 ms output grid.
    const auto& v = column(r, "v");
    const auto& f = column(r, "f_b2");
    double dissipated = 0.0;
    for (std::size_t k = 0; k + 2 < q.size(); k += 2) {
      dissipated += 0.01 / 3 * (v[k] * f[k] + 4 * v[k + 1] * f[k + 1] + v[k + 2] * f[k + 2]);
    }
    const std::size_t last = q.size() - 1 - (q.size() - 1) % 2;
    const double h_end = q[last] * q[last] / (2 * 0.5), h0 = 1.0 / (2 * 0.5);
    CHECK(h0 - h_end == doctest::Approx(dissipated).epsilon(1e-6));
  }
}

TEST_CASE(
    "DAE: a nonlinear capacitor in derivative causality keeps its charge as an algebraic "
    "variable") {
  // A current source charges a linear C1 in parallel with a nonlinear C2, e = E0 sinh(q/Q0):
  // C2 is in derivative causality. With a constant current I, I t = C1 e + Q0 asinh(e/E0)
  // exactly: a closed form for t(e) to check every output against.
  const char* model =
      "bondgraph 1\n"
      "param I = 2\nparam C1 = 0.5\nparam E0 = 1\nparam Q0 = 0.25\n"
      "Sf source = I\n0 node\nC c1 = C1\nC c2 : e = E0*sinh(q/Q0)\n"
      "bond source -> node -> c1\nbond node -> c2\n"
      "output e = effort(c1)\n";
  const test::ParsedModel p = test::parse_and_derive(model);
  const EquationSystem& s = p.system;
  REQUIRE(s.states().size() == 1);
  REQUIRE(s.algebraic().size() == 1);
  const AlgebraicVariable& z = s.algebraic()[0];
  CHECK(z.kind == AlgebraicVariable::Kind::kStorageState);
  CHECK(z.name == "q_c2");
  REQUIRE(s.eliminated_storage().size() == 1);
  CHECK(s.eliminated_storage()[0].message ==
        "storage 'c2' (C) is in derivative causality with a nonlinear law: its displacement is "
        "the algebraic variable and output 'q_c2'");
  REQUIRE(s.has_explicit_form());
  // 0 = E0 sinh(q_c2/Q0) − q_c1/C1, over states and algebraic variables only.
  Eigen::VectorXd x(1), zv(1), u(1), xdot, residual;
  x << 0.3;
  zv << 0.1;
  u << 2.0;
  s.evaluate(x, zv, u, 0.0, xdot, residual);
  CHECK(residual[0] == doctest::Approx(std::sinh(0.1 / 0.25) - 0.3 / 0.5).epsilon(1e-13));
  // ẋ: the source current splits by the differential capacitances, C1 : Q0/(E0 cosh(q2/Q0)).
  const double c2 = 0.25 / std::cosh(0.1 / 0.25);
  CHECK(xdot[0] == doctest::Approx(2.0 * 0.5 / (0.5 + c2)).epsilon(1e-13));
  check_power_balance(s, 3);

  for (const Solver solver : {Solver::kIda, Solver::kCvodeBdf, Solver::kCvodeAdams}) {
    const std::string name = to_string(solver);
    CAPTURE(name);
    SimulationOptions o;
    o.t_end = 1.0;
    o.dt = 0.01;
    o.solver = solver;
    o.rtol = 1e-10;
    o.atol = 1e-12;
    const SimulationResult r = simulate(s, signal_inputs(p.model, s), o);
    REQUIRE_MESSAGE(r.ok, r.message);
    const auto& e = column(r, "e");
    const auto& q2 = column(r, "q_c2");
    double worst = 0.0;
    for (std::size_t k = 0; k < r.time.size(); ++k) {
      const double t_of_e = (0.5 * e[k] + 0.25 * std::asinh(e[k])) / 2.0;
      worst = std::max(worst, std::abs(t_of_e - r.time[k]));
      CHECK(1.0 * std::sinh(q2[k] / 0.25) == doctest::Approx(e[k]).epsilon(1e-8));
    }
    MESSAGE(name << ": max |t(e) - t| = " << worst);
    CHECK(worst < 1e-8);
    // Energy: the source delivered ∫ e I dt = H(q1) + H(q2), with q2's energy from its law.
    Eigen::VectorXd xe(1), ze(1);
    xe << column(r, "q_c1").back();
    ze << q2.back();
    double supplied = 0.0;
    for (std::size_t k = 0; k + 2 < e.size(); k += 2)
      supplied += 0.01 / 3 * 2.0 * (e[k] + 4 * e[k + 1] + e[k + 2]);
    CHECK(s.stored_energy(xe, ze) == doctest::Approx(supplied).epsilon(1e-6));
    // Closed form of the stored energy: q1²/(2 C1) + E0 Q0 (cosh(q2/Q0) − 1).
    CHECK(s.stored_energy(xe, ze) ==
          doctest::Approx(xe[0] * xe[0] / 1.0 + 0.25 * (std::cosh(ze[0] / 0.25) - 1.0))
              .epsilon(1e-9));
  }
}

TEST_CASE("DAE: a nonlinear inertia rigidly joined to a linear one") {
  // A force F on two rigidly joined masses, m1 linear and m2 with f = v0 sinh(p/P0): momentum
  // F t = m1 v + P0 asinh(v/v0) for the common velocity v.
  const char* model =
      "bondgraph 1\n"
      "param F = 3\nparam m1 = 2\nparam v0 = 0.5\nparam P0 = 1\n"
      "Se force = F\n1 body\nI m1 = m1\nI m2 : f = v0*sinh(p/P0)\n"
      "bond force -> body -> m1\nbond body -> m2\n"
      "output v = flow(m1)\n";
  const test::ParsedModel p = test::parse_and_derive(model);
  REQUIRE(p.system.algebraic().size() == 1);
  CHECK(p.system.algebraic()[0].name == "p_m2");
  check_power_balance(p.system, 4);
  SimulationOptions o;
  o.t_end = 2.0;
  o.dt = 0.02;
  o.solver = Solver::kIda;
  o.rtol = 1e-10;
  o.atol = 1e-12;
  const SimulationResult r = simulate(p.system, signal_inputs(p.model, p.system), o);
  REQUIRE_MESSAGE(r.ok, r.message);
  const auto& v = column(r, "v");
  for (std::size_t k = 0; k < r.time.size(); ++k) {
    CHECK((2.0 * v[k] + std::asinh(v[k] / 0.5)) / 3.0 == doctest::Approx(r.time[k]).epsilon(1e-8));
  }
}

TEST_CASE("DAE: IDA also runs ODEs, with the analytic Jacobian of linear models") {
  // Series RLC (R 2, L 1, C 0.25) on a unit step: v_C = 1 − e^{−t}(cos √3 t + sin √3 t / √3).
  const char* model =
      "bondgraph 1\nparam R = 2\nparam L = 1\nparam C = 0.25\ninput u = step(t)\n"
      "Se V = u\n1 loop\nR resistor = R\nI inductor = L\nC capacitor = C\n"
      "bond V -> loop -> resistor\nbond loop -> inductor\nbond loop -> capacitor\n"
      "output v_C = effort(capacitor)\n";
  SimulationOptions o;
  o.t_end = 5.0;
  o.dt = 0.05;
  o.solver = Solver::kIda;
  o.rtol = 1e-10;
  o.atol = 1e-12;
  const Run r = run(model, o);
  REQUIRE_MESSAGE(r.result.ok, r.result.message);
  const auto& v = column(r.result, "v_C");
  const double w = std::sqrt(3.0);
  for (std::size_t k = 0; k < r.result.time.size(); ++k) {
    const double t = r.result.time[k];
    CHECK(std::abs(v[k] - (1 - std::exp(-t) * (std::cos(w * t) + std::sin(w * t) / w))) < 1e-6);
  }
  CHECK(r.result.statistics.jacobian_evaluations > 0);
}

TEST_CASE("DAE: an algebraic equation without a solution fails with the time and KINSOL's reason") {
  // A source sets the effort of an R whose law gives the effort, e = f²: f = √e, which has no
  // real solution once the source turns negative at t = 0.55 s.
  const char* direct =
      "bondgraph 1\ninput u = 1 - 2*step(t - 0.55)\n"
      "Se source = u\nR r : e = f*f\n"
      "bond source -> r\n"
      "output i = flow(r)\n";
  SimulationOptions o;
  o.t_end = 1.0;
  o.dt = 0.1;
  o.z0 = {1.0};  // the positive root (Newton cannot start at f = 0, where de/df = 0)
  const Run r = run(direct, o);
  REQUIRE(r.system.algebraic().size() == 1);
  CHECK_FALSE(r.result.ok);
  CHECK(r.result.t_reached == doctest::Approx(0.5).epsilon(1e-12));
  MESSAGE(r.result.message);
  const std::string& m = r.result.message;
  CHECK(m.rfind("KINSOL failed at t = 0.6", 0) == 0);
  CHECK(
      m.find(
          " s in KINSol: the algebraic equations have no solution near the last one at t = 0.6") !=
      std::string::npos);
  CHECK(m.find(": KIN_") != std::string::npos);
  // Results up to the failure are kept: t = 0 .. 0.5 with i = 1.
  REQUIRE(r.result.time.size() == 6);
  for (double i : column(r.result, "i")) CHECK(i == doctest::Approx(1.0).epsilon(1e-8));
}

TEST_CASE("DAE: every export carries the residuals") {
  const test::ParsedModel p = test::parse_and_derive(kLoopTorn);
  const nlohmann::json j = nlohmann::json::parse(export_json(p.system));
  REQUIRE(j["algebraic"].size() == 1);
  CHECK(j["algebraic"][0]["name"] == "f_b4");
  CHECK(j["algebraic"][0]["kind"] == "loop");
  CHECK(j["algebraic"][0]["element"] == "r2");
  CHECK(j["algebraic"][0]["bonds"] == nlohmann::json::array({"b2", "b3", "b4"}));
  CHECK(j["algebraic"][0]["residual"] == p.system.algebraic()[0].residual.to_string());
  const std::string latex = export_latex(p.system);
  CHECK(latex.find("  0 &= f_{\\mathrm{b4}} - ") != std::string::npos);
  // C and Octave take z as an argument and compute the residual (tests/core/export_test.cpp
  // compiles the C and compares it with evaluate()).
  const CExport c = export_c(p.system);
  CHECK(c.header.find("#define MODEL_NUM_ALGEBRAIC 1\n") != std::string::npos);
  CHECK(c.source.find("void model_residual(") != std::string::npos);
  CHECK(export_octave(p.system, "loop").rfind("function [res, out] = loop(t, y, yp, u, p)\n", 0) ==
        0);
  // An explicit ODE has an empty list.
  const test::ParsedModel ode =
      test::parse_and_derive("bondgraph 1\nSe f = 1\nI m = 2\nbond f -> m\n");
  CHECK(nlohmann::json::parse(export_json(ode.system))["algebraic"].empty());
}

TEST_CASE("DAE: the sparse Jacobian ∂(f, g)/∂(x, z) equals central differences") {
  // Every kind of algebraic variable: a torn loop, an inverted law, a diode-like inverted law,
  // and nonlinear storage in derivative causality (capacitor and inertia).
  const std::vector<std::string> models = {
      kLoopTorn, kLoopInverted,
      "bondgraph 1\nparam C0 = 0.5\nparam V0 = 0.2\nparam I0 = 0.1\n"
      "C cap = C0\n0 node\nR diode : e = V0*sinh(f/I0)\nbond node -> cap\nbond node -> diode\n",
      "bondgraph 1\nparam I = 2\nparam C1 = 0.5\nparam E0 = 1\nparam Q0 = 0.25\n"
      "Sf source = I\n0 node\nC c1 = C1\nC c2 : e = E0*sinh(q/Q0)\n"
      "bond source -> node -> c1\nbond node -> c2\n",
      "bondgraph 1\nparam F = 3\nparam m1 = 2\nparam v0 = 0.5\nparam P0 = 1\n"
      "Se force = F\n1 body\nI m1 = m1\nI m2 : f = v0*sinh(p/P0)\n"
      "bond force -> body -> m1\nbond body -> m2\n"};
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  for (const std::string& model : models) {
    CAPTURE(model);
    const test::ParsedModel p = test::parse_and_derive(model);
    REQUIRE(p.system.is_dae());
    const CompiledSystem c(p.system);
    REQUIRE(c.has_sparse_jacobian());
    CHECK_FALSE(c.has_jacobian());  // no ∂f/∂x alone: z moves with x
    REQUIRE(c.jacobian_dimension() == p.system.states().size() + p.system.algebraic().size());
    for (int trial = 0; trial < 3; ++trial) {
      std::vector<double> y(c.jacobian_dimension()), u(p.system.inputs().size());
      for (double& v : y) v = 0.2 + 0.5 * d(rng);  // away from the kinks of sign and abs at 0
      for (double& v : u) v = 1.0 + 0.5 * d(rng);
      const double error = test::sparse_jacobian_error(c, y, u, 0.0);
      CHECK(error < 1e-6);
    }
  }
}

TEST_CASE("DAE: IDA takes the analytic Jacobian of a DAE, dense when small, KLU when large") {
  // N cells of the nonlinear chain whose damper law gives the flow, f = e/c + e³/c3, while
  // causality needs its effort: one algebraic variable per cell, 3N − 2 unknowns.
  auto chain = [](int cells) {
    return "bondgraph 1\nparam cells = " + std::to_string(cells) +
           "\nparam m = 1\nparam k = 1e4\nparam k3 = 1e10\nparam c = 10\nparam c3 = 1000\n"
           "input force = 20*sin(12*t)\n"
           "Se F0 = force\n"
           "for n = 1 .. cells - 1\n"
           "  1 v{n}\n  I m{n} = m\n  bond F{n-1} -> v{n} -> m{n}\n"
           "  0 F{n}\n  1 dv{n}\n  C k{n} : e = k*q + k3*q^3\n  R c{n} : f = e/c + e^3/c3\n"
           "  bond v{n} -> F{n} -> dv{n} -> k{n}\n  bond dv{n} -> c{n}\n"
           "end\n"
           "for n = cells .. cells\n  1 v{n}\n  I m{n} = m\n  bond F{n-1} -> v{n} -> m{n}\nend\n";
  };
  for (const int cells : {5, 100}) {
    CAPTURE(cells);
    const test::ParsedModel p = test::parse_and_derive(chain(cells));
    REQUIRE(p.system.algebraic().size() == static_cast<std::size_t>(cells - 1));
    SimulationOptions o;
    o.t_end = test::kSanitized ? 0.2 : 0.5;
    o.dt = 0.01;
    o.solver = Solver::kIda;
    o.rtol = 1e-8;
    o.atol = 1e-10;
    const InputFunction inputs = signal_inputs(p.model, p.system);
    const SimulationResult analytic = simulate(p.system, inputs, o);
    o.difference_quotients = true;
    const SimulationResult dq = simulate(p.system, inputs, o);
    REQUIRE_MESSAGE(analytic.ok, analytic.message);
    REQUIRE_MESSAGE(dq.ok, dq.message);
    CHECK(analytic.statistics.jacobian ==
          (cells > 50 ? JacobianMethod::kSparse : JacobianMethod::kDense));
    CHECK(dq.statistics.jacobian == JacobianMethod::kDenseDifferenceQuotients);
    CHECK(analytic.statistics.jacobian_evaluations > 0);
    // Every state and algebraic variable agrees to 1e-6 of its column's largest magnitude: two
    // runs at rtol 1e-8 whose step sequences differ only through their Jacobians.
    double worst = 0.0;
    REQUIRE(analytic.names == dq.names);
    for (std::size_t k = 0; k < analytic.columns.size(); ++k) {
      double scale = 1e-12, deviation = 0.0;
      for (std::size_t i = 0; i < analytic.time.size(); ++i) {
        scale = std::max(scale, std::abs(dq.columns[k][i]));
        deviation = std::max(deviation, std::abs(analytic.columns[k][i] - dq.columns[k][i]));
      }
      worst = std::max(worst, deviation / scale);
    }
    MESSAGE(cells << " cells under IDA: analytic vs difference quotients, max relative deviation "
                  << worst << "; Jacobian evaluations " << analytic.statistics.jacobian_evaluations
                  << " vs " << dq.statistics.jacobian_evaluations);
    CHECK(worst < 1e-6);
  }
}
