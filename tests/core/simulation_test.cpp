#include "bondgraph/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <span>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "bondgraph/analysis.hpp"
#include "bondgraph/compiled.hpp"
#include "bondgraph/examples.hpp"
#include "bondgraph/model_simulation.hpp"
#include "bondgraph/parser.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

using Run = test::SimulatedModel;

Run run(const std::string& text, const SimulationOptions& o = {}) {
  return test::parse_and_simulate(text, o);
}

using test::column;

const char* kSeriesRlc =
    "bondgraph 1\n"
    "param R = 2\nparam L = 1\nparam C = 0.25\n"
    "input u = step(t)\n"
    "Se V = u\n1 loop\nR resistor = R\nI inductor = L\nC capacitor = C\n"
    "bond V -> loop -> resistor\nbond loop -> inductor\nbond loop -> capacitor\n"
    "output v_C = effort(capacitor)\n"
    "output P_in = effort(V) * flow(V)\n"
    "output P_R = effort(resistor) * flow(resistor)\n";

}  // namespace

TEST_CASE("Simulation: series RLC step response matches the closed form to 1e-6") {
  SimulationOptions o;
  o.t_end = 10.0;
  o.dt = 0.01;
  o.rtol = 1e-10;
  o.atol = 1e-12;
  for (Solver solver : {Solver::kCvodeBdf, Solver::kCvodeAdams, Solver::kArkodeErk}) {
    o.solver = solver;
    const Run r = run(kSeriesRlc, o);
    REQUIRE(r.result.ok);
    REQUIRE(r.result.time.size() == 1001);
    const auto& v = column(r.result, "v_C");
    double worst = 0.0;
    for (std::size_t i = 0; i < r.result.time.size(); ++i) {
      const double t = r.result.time[i];
      // v_C(t) = 1 − e^(−t) (cos √3 t + sin(√3 t)/√3)  (physics brief §6)
      const double exact = 1.0 - std::exp(-t) * (std::cos(std::sqrt(3.0) * t) +
                                                 std::sin(std::sqrt(3.0) * t) / std::sqrt(3.0));
      worst = std::max(worst, std::abs(v[i] - exact));
    }
    INFO("solver ", to_string(solver));
    CHECK(worst < 1e-6);
    CHECK(r.result.statistics.steps > 0);
  }
}

TEST_CASE("Simulation: fixed-step RK4 converges at fourth order") {
  // Error at t = 2 of the RLC step response for h and h/2: the ratio must be near 2^4 = 16.
  auto error_at_2 = [](double h) {
    SimulationOptions o;
    o.t_end = 2.0;
    o.dt = h;
    o.solver = Solver::kRk4;
    const Run r = run(kSeriesRlc, o);
    REQUIRE(r.result.ok);
    const double t = r.result.time.back();
    const double exact = 1.0 - std::exp(-t) * (std::cos(std::sqrt(3.0) * t) +
                                               std::sin(std::sqrt(3.0) * t) / std::sqrt(3.0));
    return std::abs(column(r.result, "v_C").back() - exact);
  };
  const double e1 = error_at_2(0.05), e2 = error_at_2(0.025);
  INFO("errors ", e1, " ", e2);
  CHECK(e1 / e2 > 14.0);
  CHECK(e1 / e2 < 18.0);
  CHECK(e2 < 1e-6);
}

TEST_CASE("Simulation: energy balance along the RLC trajectory") {
  SimulationOptions o;
  o.t_end = 4.0;
  o.dt = 1e-3;
  o.rtol = 1e-10;
  o.atol = 1e-12;
  const Run r = run(kSeriesRlc, o);
  REQUIRE(r.result.ok);
  const auto& p_in = column(r.result, "P_in");
  const auto& p_r = column(r.result, "P_R");
  const auto& p = column(r.result, "p_inductor");
  const auto& q = column(r.result, "q_capacitor");
  // H(T) − H(0) = ∫ (P_in − P_R) dt, by Simpson's rule on the output grid.
  const std::size_t n = r.result.time.size();
  REQUIRE(n % 2 == 1);
  double integral = 0.0;
  for (std::size_t i = 0; i + 2 < n; i += 2) {
    integral += o.dt / 3.0 *
                ((p_in[i] - p_r[i]) + 4 * (p_in[i + 1] - p_r[i + 1]) + (p_in[i + 2] - p_r[i + 2]));
  }
  const double h_end = p[n - 1] * p[n - 1] / 2.0 + q[n - 1] * q[n - 1] / (2 * 0.25);
  // The step switches the source on at t = 0: the first sample has P_in = 0 · i = 0 anyway.
  CHECK(integral == doctest::Approx(h_end).epsilon(1e-6));
}

TEST_CASE("Simulation: free vibration of a mass-spring-damper from an initial displacement") {
  SimulationOptions o;
  o.t_end = 5.0;
  o.dt = 0.01;
  o.rtol = 1e-10;
  o.atol = 1e-12;
  o.x0 = {0.0, 0.01};  // p = 0, q = 1 cm
  const Run r =
      run("bondgraph 1\nparam m = 2\nparam k = 200\nparam c = 4\n"
          "Se F = 0\n1 v\nI mass = m\nC spring = 1 / k\nR damper = c\n"
          "bond F -> v -> mass\nbond v -> spring\nbond v -> damper\noutput x = state(spring)\n",
          o);
  REQUIRE(r.result.ok);
  const double wn = std::sqrt(200.0 / 2.0), zeta = 4.0 / (2.0 * std::sqrt(200.0 * 2.0));
  const double wd = wn * std::sqrt(1 - zeta * zeta);
  const auto& x = column(r.result, "x");
  double worst = 0.0;
  for (std::size_t i = 0; i < r.result.time.size(); ++i) {
    const double t = r.result.time[i];
    const double exact = 0.01 * std::exp(-zeta * wn * t) *
                         (std::cos(wd * t) + zeta / std::sqrt(1 - zeta * zeta) * std::sin(wd * t));
    worst = std::max(worst, std::abs(x[i] - exact));
  }
  CHECK(worst < 1e-8);
}

TEST_CASE("Simulation: initial conditions from the model's init statements") {
  SourceManager sources;
  const Model m = parse_model(
      "bondgraph 1\nparam m = 2\nparam k = 200\nSe F = 0\n1 v\nI mass = m\nC spring = 1 / k\n"
      "bond F -> v -> mass\nbond v -> spring\ninit spring = 1 [cm]\ninit p_mass = 0.5\n",
      "m.bg", sources);
  const EquationSystem s = test::derive(m.graph);
  const std::vector<double> x0 = initial_state(m, s);
  REQUIRE(x0.size() == 2);
  CHECK(x0[0] == 0.5);   // p_mass
  CHECK(x0[1] == 0.01);  // q_spring, from centimetres
  SimulationOptions o;
  o.t_end = 1.0;
  o.dt = 0.1;
  o.rtol = 1e-10;
  o.atol = 1e-12;
  o.x0 = x0;
  const SimulationResult r = simulate(s, signal_inputs(m, s), o);
  // Undamped: q(t) = q0 cos ωt + (p0/(m ω)) sin ωt, ω = 10 rad/s.
  const auto& q = column(r, "q_spring");
  for (std::size_t i = 0; i < r.time.size(); ++i) {
    const double t = r.time[i];
    CHECK(q[i] ==
          doctest::Approx(0.01 * std::cos(10 * t) + 0.5 / 20.0 * std::sin(10 * t)).epsilon(1e-7));
  }
  CHECK_THROWS_WITH_AS(
      (void)parse_model("bondgraph 1\nSe F = 1\n1 v\nbond F -> v\ninit v = 1\n", "m.bg", sources),
      "m.bg:5:6: error: init: 'v' (1) has no state; only I and C elements do", ModelError);
}

TEST_CASE("Simulation: an inertia driven by a velocity source needs the source's rate") {
  SimulationOptions o;
  o.t_end = 2.0;
  o.dt = 0.1;
  const Run r =
      run("bondgraph 1\nparam m = 4\nparam c = 0.5\ninput v = sin(t)\n"
          "Sf drive = v\n1 j\nI mass = m\nR damper = c\n"
          "bond d: drive -> j\nbond j -> mass\nbond j -> damper\noutput force = effort(d)\n",
          o);
  REQUIRE(r.result.ok);
  const auto& f = column(r.result, "force");
  for (std::size_t i = 0; i < r.result.time.size(); ++i) {
    const double t = r.result.time[i];
    CHECK(f[i] == doctest::Approx(4.0 * std::cos(t) + 0.5 * std::sin(t)).epsilon(1e-6));
  }
}

TEST_CASE("Simulation: a solver failure says when and why, and keeps the results up to then") {
  // ṗ = p³ from p = 1 escapes to infinity at t = 1/2: CVODE must fail there.
  SimulationOptions o;
  o.t_end = 2.0;
  o.dt = 0.01;
  o.x0 = {1.0};
  const Run r =
      run("bondgraph 1\nSe F = 0\n1 v\nI mass = 1\nR antidamper : e = -f^3\n"
          "bond F -> v -> mass\nbond v -> antidamper\n",
          o);
  CHECK_FALSE(r.result.ok);
  CHECK(r.result.message.rfind("CVODE failed at t = 0.", 0) == 0);
  CHECK(r.result.t_reached > 0.45);
  CHECK(r.result.t_reached <= 0.5);
  REQUIRE(r.result.time.size() >= 45);
  CHECK(r.result.time.back() < 0.5);
  // The kept part is right: p(t) = 1/sqrt(1 − 2t).
  const auto& p = column(r.result, "p_mass");
  CHECK(p[20] == doctest::Approx(1.0 / std::sqrt(1.0 - 2 * 0.2)).epsilon(1e-4));
}

TEST_CASE("Simulation: large linear models take the sparse KLU path") {
  // 1001 cells: 2001 states, past the dense limit. Compare with Adams (no linear algebra).
  const BondGraph g = examples::mass_spring_damper_chain(1001);
  const EquationSystem s = derive_equations(g, assign_causality(g));
  const InputFunction force = [](double t, std::span<double> u) { u[0] = std::sin(50 * t); };
  SimulationOptions o;
  o.t_end = 0.05;
  o.dt = 0.01;
  o.rtol = 1e-9;
  o.atol = 1e-12;
  const SimulationResult bdf = simulate(s, force, o);
  o.solver = Solver::kCvodeAdams;
  const SimulationResult adams = simulate(s, force, o);
  REQUIRE(bdf.ok);
  REQUIRE(adams.ok);
  CHECK(bdf.statistics.jacobian_evaluations > 0);
  const std::size_t last = bdf.time.size() - 1;
  for (std::size_t k = 0; k < 5; ++k) {
    CHECK(bdf.columns[k][last] ==
          doctest::Approx(adams.columns[k][last]).epsilon(1e-5).scale(1e-9));
  }
}

TEST_CASE("Simulation: undefined signals and bad options are errors") {
  SourceManager sources;
  const Model m =
      parse_model("bondgraph 1\nSf road = zdot\nI m = 1\nbond road -> m\n", "m.bg", sources);
  const EquationSystem s = derive_equations(m.graph, assign_causality(m.graph));
  try {
    (void)signal_inputs(m, s);
    FAIL("an undefined signal must be refused");
  } catch (const ModelError& e) {  // at the source that reads it
    CHECK(sources.render(e.diagnostics()) ==
          "m.bg:2:4: error: 'road' reads the signal 'zdot', which no 'input' statement defines; "
          "add 'input zdot = <expression of t>', or give it with --input zdot=EXPRESSION\n"
          "  Sf road = zdot\n"
          "     ^\n");
  }
  SimulationOptions o;
  o.dt = 0.0;
  CHECK_THROWS_AS((void)simulate(
                      s, [](double, std::span<double>) {}, o),
                  Error);
}

TEST_CASE("Simulation: quarter car on an ISO 8608 road matches the white-noise closed forms") {
  // With waviness 2 the road velocity is white, E[ż(t) ż(t+τ)] = q δ(τ), q = 2π² n0² Gd(n0) V
  // (physics brief §6). The harmonic road is white up to n_max; 0.02…8 cycles/m at 10 m/s covers
  // 0.2–80 Hz, past the wheel hop (≈ 11 Hz). Over one period L/V of the road, after the transient,
  // the mean square of the response is deterministic (the phases only shift the harmonics).
  const double ms = 250, mu = 35, ks = 16e3, cs = 1e3, kt = 160e3, v = 10.0;
  const double gd = 256e-6;  // class C, ISO mean
  const double q = 2 * M_PI * M_PI * 0.01 * gd * v;
  const double acc_closed =
      std::sqrt(q * (kt * cs * cs + ks * ks * (ms + mu)) / (2 * cs * ms * ms));
  const double deflection_closed = std::sqrt(q * (ms + mu) / (2 * cs));
  SimulationOptions o;
  o.t_end = 15.0;  // 5 s of transient, then one 10 s period of the 100 m road
  o.dt = 1e-3;
  o.rtol = 1e-8;
  o.atol = 1e-10;
  o.max_step = 2e-3;  // resolve the 80 Hz end of the road spectrum
  const Run r =
      run("bondgraph 1\n"
          "param ms = 250\nparam mu = 35\nparam ks = 16000\nparam cs = 1000\nparam kt = 160000\n"
          "input z = iso8608(class = C, convention = mean, speed = 10, length = 100, harmonics = "
          "800, seed = 11)\n"
          "input zdot = rate(z)\n"
          "Sf road = zdot\n0 tyre\nC kt_spring = 1 / kt\n1 wheel\nI wheel_mass = mu\n0 strut\n1 "
          "deflection\n"
          "C spring = 1 / ks\nR damper = cs\n1 body\nI body_mass = ms\n"
          "bond road -> tyre -> kt_spring\nbond tyre -> wheel -> wheel_mass\n"
          "bond wheel -> strut -> deflection -> spring\nbond deflection -> damper\nbond strut -> "
          "body -> body_mass\n"
          "output acc = der(body_mass) / ms\noutput deflection = state(spring)\n",
          o);
  REQUIRE(r.result.ok);
  auto rms_after = [&](const std::vector<double>& v_col, double t0) {
    double sum = 0.0;
    int count = 0;
    for (std::size_t i = 0; i < r.result.time.size(); ++i) {
      if (r.result.time[i] <= t0 + 1e-9) continue;
      sum += v_col[i] * v_col[i];
      ++count;
    }
    return std::sqrt(sum / count);
  };
  const double acc = rms_after(column(r.result, "acc"), 5.0);
  const double deflection = rms_after(column(r.result, "deflection"), 5.0);
  INFO("acc rms ", acc, " closed ", acc_closed, "; deflection rms ", deflection, " closed ",
       deflection_closed);
  CHECK(acc == doctest::Approx(acc_closed).epsilon(0.03));
  CHECK(deflection == doctest::Approx(deflection_closed).epsilon(0.03));
}

TEST_CASE("Simulation: nonlinear models get the symbolic Jacobian, equal to difference quotients") {
  // A Duffing oscillator: hardening spring e = k1 q + k3 q³, quadratic damper, harmonic force.
  const char* model =
      "bondgraph 1\nparam m = 2\nparam k1 = 50\nparam k3 = 4000\nparam c = 1\nparam c2 = 3\n"
      "input F = 10*sin(7*t)\n"
      "Se force = F\n1 v\nI mass = m\nC spring : e = k1*q + k3*q^3\nR damper : e = c*f + "
      "c2*f*abs(f)\n"
      "bond force -> v -> mass\nbond v -> spring\nbond v -> damper\n"
      "output x = state(spring)\n";
  const test::ParsedModel p = test::parse_and_derive(model);
  REQUIRE_FALSE(p.system.is_linear());
  const CompiledSystem c(p.system);
  REQUIRE(c.has_jacobian());
  EvaluationWorkspace w = c.workspace();
  // Against central differences of the compiled f at a few states (step 1e-6, rel 1e-6).
  for (const auto& [q, mom] : {std::pair{0.1, -0.4}, std::pair{-0.05, 0.9}, std::pair{0.3, 0.02}}) {
    const std::vector<double> x{mom, q}, u{2.0};
    std::vector<double> jac(4), fp(2), fm(2);
    c.jacobian(0.0, x, u, {}, jac, w);
    for (std::size_t j = 0; j < 2; ++j) {
      std::vector<double> xp = x, xm = x;
      xp[j] += 1e-6;
      xm[j] -= 1e-6;
      c.rhs(0.0, xp, u, {}, fp, w);
      c.rhs(0.0, xm, u, {}, fm, w);
      for (std::size_t i = 0; i < 2; ++i) {
        CAPTURE(i);
        CAPTURE(j);
        CHECK(jac[j * 2 + i] == doctest::Approx((fp[i] - fm[i]) / 2e-6).epsilon(1e-6).scale(1.0));
      }
    }
  }
  // The same trajectory with either Jacobian (to 1e-7 m on a 5 mm response, the integration
  // error at rtol 1e-9 over 5 s).
  SimulationOptions o;
  o.t_end = 5.0;
  o.dt = 0.01;
  o.rtol = 1e-9;
  o.atol = 1e-12;
  const InputFunction inputs = signal_inputs(p.model, p.system);
  const SimulationResult symbolic = simulate(p.system, inputs, o);
  o.difference_quotients = true;
  const SimulationResult dq = simulate(p.system, inputs, o);
  REQUIRE(symbolic.ok);
  REQUIRE(dq.ok);
  const auto& xs = column(symbolic, "x");
  const auto& xd = column(dq, "x");
  for (std::size_t k = 0; k < xs.size(); ++k) CHECK(std::abs(xs[k] - xd[k]) < 1e-7);
  CHECK(symbolic.statistics.jacobian_evaluations > 0);
  // IDA takes the same Jacobian.
  o.solver = Solver::kIda;
  const SimulationResult ida = simulate(p.system, inputs, o);
  REQUIRE(ida.ok);
  const auto& xi = column(ida, "x");
  for (std::size_t k = 0; k < xs.size(); ++k) CHECK(std::abs(xi[k] - xs[k]) < 1e-7);
}

namespace {

// The largest deviation between two runs over every column, relative to the largest magnitude
// of its kind (the columns whose names share the first two letters: all momenta "p_", all
// deflections "q_"), so that a cell the wave has not reached yet, at 1e-12 of the rest, is
// measured on the scale of the motion.
double max_relative_deviation(const SimulationResult& a, const SimulationResult& b) {
  REQUIRE(a.names == b.names);
  REQUIRE(a.time.size() == b.time.size());
  std::map<std::string, double> scale;
  for (std::size_t k = 0; k < b.columns.size(); ++k) {
    double& s = scale[b.names[k].substr(0, 2)];
    for (double v : b.columns[k]) s = std::max(s, std::abs(v));
  }
  double worst = 0.0;
  for (std::size_t k = 0; k < a.columns.size(); ++k) {
    const double s = std::max(1e-300, scale[b.names[k].substr(0, 2)]);
    for (std::size_t i = 0; i < a.time.size(); ++i)
      worst = std::max(worst, std::abs(a.columns[k][i] - b.columns[k][i]) / s);
  }
  return worst;
}

}  // namespace

TEST_CASE("Simulation: a large nonlinear chain runs on KLU with the sparse analytic Jacobian") {
  // 300 cells with cubic springs and quadratic dampers, 30 N at 2 Hz on the first mass for 0.3 s:
  // the first springs pass 1 mm, where the cubic force overtakes the linear one.
  DerivationOptions d;
  d.symbolic_limit = 0;
  // Sanitized: 150 cells, still KLU's (above 100 states).
  const EquationSystem s = test::derive(examples::nonlinear_chain(test::kSanitized ? 150 : 300), d);
  REQUIRE_FALSE(s.is_linear());
  const InputFunction force = [](double t, std::span<double> u) {
    u[0] = 30.0 * std::sin(2 * 3.141592653589793 * 2.0 * t);
  };
  SimulationOptions o;
  o.t_end = 0.3;
  o.dt = 0.01;
  o.rtol = 1e-11;
  o.atol = 1e-13;
  const SimulationResult reference = simulate(s, force, o);
  o.rtol = 1e-8;
  o.atol = 1e-10;
  const SimulationResult sparse = simulate(s, force, o);
  REQUIRE_MESSAGE(reference.ok, reference.message);
  REQUIRE_MESSAGE(sparse.ok, sparse.message);
  CHECK(sparse.statistics.jacobian == JacobianMethod::kSparse);
  CHECK(sparse.statistics.jacobian_evaluations > 0);
  double q1 = 0.0;
  for (double v : column(sparse, "q_k1")) q1 = std::max(q1, std::abs(v));
  MESSAGE("largest deflection of the first spring: " << q1 << " m");
  CHECK(q1 > 1e-3);
  o.difference_quotients = true;
  const SimulationResult dq = simulate(s, force, o);
  REQUIRE_MESSAGE(dq.ok, dq.message);
  CHECK(dq.statistics.jacobian == JacobianMethod::kDenseDifferenceQuotients);
  o.difference_quotients = false;
  o.solver = Solver::kIda;
  const SimulationResult ida = simulate(s, force, o);
  REQUIRE_MESSAGE(ida.ok, ida.message);
  CHECK(ida.statistics.jacobian == JacobianMethod::kSparse);
  CHECK(ida.statistics.jacobian_evaluations > 0);
  // The Jacobian only steers Newton's iteration, so every run at rtol 1e-8 carries the same
  // kind of integration error, measured against the run at rtol 1e-11: each within 2e-5 of the
  // largest momentum or deflection, and the sparse run no worse than twice the dense one.
  const double e_sparse = max_relative_deviation(sparse, reference);
  const double e_dq = max_relative_deviation(dq, reference);
  const double e_ida = max_relative_deviation(ida, reference);
  MESSAGE("deviation from rtol 1e-11: CVODE sparse "
          << e_sparse << ", CVODE difference quotients " << e_dq << ", IDA sparse " << e_ida
          << "; sparse vs difference quotients " << max_relative_deviation(sparse, dq));
  MESSAGE("Jacobian evaluations: sparse " << sparse.statistics.jacobian_evaluations
                                          << ", difference quotients "
                                          << dq.statistics.jacobian_evaluations);
  CHECK(e_sparse < 2e-5);
  CHECK(e_dq < 2e-5);
  CHECK(e_ida < 2e-5);
  CHECK(e_sparse < 2 * e_dq);
}

TEST_CASE("Simulation: small nonlinear models keep the dense analytic Jacobian") {
  // 40 cells: 79 states, below the 100 where KLU takes over; with and without explicit equations.
  DerivationOptions no_explicit;
  no_explicit.symbolic_limit = 0;
  const InputFunction force = [](double t, std::span<double> u) { u[0] = 20.0 * std::sin(12 * t); };
  SimulationOptions o;
  o.t_end = 0.5;
  o.dt = 0.01;
  o.rtol = 1e-8;
  o.atol = 1e-10;
  for (const DerivationOptions& d : {DerivationOptions{}, no_explicit}) {
    const EquationSystem s = test::derive(examples::nonlinear_chain(40), d);
    CAPTURE(s.has_explicit_form());
    o.difference_quotients = false;
    const SimulationResult analytic = simulate(s, force, o);
    o.difference_quotients = true;
    const SimulationResult dq = simulate(s, force, o);
    REQUIRE(analytic.ok);
    REQUIRE(dq.ok);
    CHECK(analytic.statistics.jacobian == JacobianMethod::kDense);
    CHECK(dq.statistics.jacobian == JacobianMethod::kDenseDifferenceQuotients);
    CHECK(max_relative_deviation(analytic, dq) < 1e-6);
  }
}

TEST_CASE("Simulation: per-state absolute tolerances reach every adaptive solver") {
  // States of the series RLC: p_inductor, q_capacitor.
  for (Solver solver : {Solver::kCvodeBdf, Solver::kCvodeAdams, Solver::kArkodeErk, Solver::kIda}) {
    const std::string name = to_string(solver);
    CAPTURE(name);
    SimulationOptions o;
    o.t_end = 5.0;
    o.dt = 0.05;
    o.solver = solver;
    o.rtol = 1e-4;
    o.atol = 1e-9;
    const Run scalar = run(kSeriesRlc, o);
    // The same tolerance given per state: the same run, step for step.
    o.state_atol = {{"p_inductor", 1e-9}, {"q_capacitor", 1e-9}};
    const Run same = run(kSeriesRlc, o);
    // Loose on both states (1e-2 against values near 0.25): far fewer steps.
    o.state_atol = {{"p_inductor", 1e-2}, {"q_capacitor", 1e-2}};
    const Run loose = run(kSeriesRlc, o);
    REQUIRE(scalar.result.ok);
    REQUIRE(same.result.ok);
    REQUIRE(loose.result.ok);
    CHECK(same.result.statistics.steps == scalar.result.statistics.steps);
    CHECK(column(same.result, "v_C") == column(scalar.result, "v_C"));
    MESSAGE(name << " steps: atol 1e-9 " << scalar.result.statistics.steps << ", 1e-2 per state "
                 << loose.result.statistics.steps);
    CHECK(loose.result.statistics.steps < scalar.result.statistics.steps);
  }
}

TEST_CASE("Simulation: a per-state absolute tolerance keeps a small state accurate") {
  // Two separate RC discharges, q1 from 1 C (τ = 1 s) and q2 from 1 µC (τ = 0.05 s): one atol of
  // 1e-6 leaves q2 almost uncontrolled; 1e-14 on q2 alone makes it as accurate as q1.
  const char* model =
      "bondgraph 1\n"
      "C c1 = 1\n0 n1\nR r1 = 1\nbond n1 -> c1\nbond n1 -> r1\n"
      "C c2 = 0.05\n0 n2\nR r2 = 1\nbond n2 -> c2\nbond n2 -> r2\n"
      "init c1 = 1\ninit c2 = 1e-6\n";
  const test::ParsedModel p = test::parse_and_derive(model);
  // The larger error of either charge over 0.5 s, relative to its initial value.
  auto errors = [&](const SimulationOptions& o) {
    const SimulationResult r = simulate(p.system, signal_inputs(p.model, p.system), o);
    REQUIRE_MESSAGE(r.ok, r.message);
    double e1 = 0.0, e2 = 0.0;
    for (std::size_t k = 0; k < r.time.size(); ++k) {
      const double t = r.time[k];
      e1 = std::max(e1, std::abs(column(r, "q_c1")[k] - std::exp(-t)));
      e2 = std::max(e2, std::abs(column(r, "q_c2")[k] - 1e-6 * std::exp(-t / 0.05)) / 1e-6);
    }
    return std::pair{e1, e2};
  };
  for (Solver solver : {Solver::kCvodeBdf, Solver::kCvodeAdams, Solver::kArkodeErk, Solver::kIda}) {
    const std::string name = to_string(solver);
    CAPTURE(name);
    SimulationOptions o;
    o.t_end = 0.5;
    o.dt = 0.01;
    o.solver = solver;
    o.rtol = 1e-6;
    o.atol = 1e-6;
    o.x0 = initial_state(p.model, p.system);
    const auto [q1_scalar, q2_scalar] = errors(o);
    o.state_atol = {{"q_c2", 1e-14}};
    const auto [q1_per_state, q2_per_state] = errors(o);
    MESSAGE(name << ": relative error of q2 with atol 1e-6 " << q2_scalar << ", with 1e-14 on q2 "
                 << q2_per_state << "; of q1 " << q1_scalar << ", " << q1_per_state);
    CHECK(q2_per_state < 1e-4);
    CHECK(q2_scalar > 10 * q2_per_state);
    CHECK(q1_per_state < 1e-4);
  }
}

TEST_CASE("Simulation: per-state absolute tolerances are checked") {
  SimulationOptions o;
  o.t_end = 1.0;
  o.state_atol = {{"q_capacitr", 1e-6}};
  CHECK_THROWS_WITH_AS(run(kSeriesRlc, o),
                       "simulate: state_atol names 'q_capacitr', which is not a state; did you "
                       "mean 'q_capacitor'?",
                       Error);
  o.state_atol = {{"v_C", 1e-6}};  // an output, not a state
  CHECK_THROWS_WITH_AS(run(kSeriesRlc, o),
                       "simulate: state_atol names 'v_C', which is not a state; the states are: "
                       "p_inductor, q_capacitor",
                       Error);
  o.state_atol = {{"q_capacitor", -1.0}};
  CHECK_THROWS_WITH_AS(
      run(kSeriesRlc, o),
      "simulate: state_atol of 'q_capacitor' is -1; it must be positive and finite", Error);
  o.state_atol = {{"p_inductor", 0.0}};
  CHECK_THROWS_WITH_AS(run(kSeriesRlc, o),
                       "simulate: state_atol of 'p_inductor' is 0; it must be positive and finite",
                       Error);
  o.state_atol = {{"p_inductor", std::numeric_limits<double>::infinity()}};
  CHECK_THROWS_AS(run(kSeriesRlc, o), Error);
}

// Issue 13: t_end = 1e300 with dt = 1 ms, or t_end = 1e19 with dt = 1 s, ran with only the t = 0
// row and exited as a success (the step count overflowed a long); 1e18 rows ran without end.
TEST_CASE("Simulation: output grids that cannot be represented, or pass the row cap, are refused") {
  auto grid = [](double t_start, double t_end, double dt) {
    SimulationOptions o;
    o.t_start = t_start;
    o.t_end = t_end;
    o.dt = dt;
    return o;
  };
  // The message of output_rows(o), which must throw.
  auto refusal = [](const SimulationOptions& o) {
    try {
      (void)output_rows(o);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    FAIL("no error for t_start = " << o.t_start << ", t_end = " << o.t_end << ", dt = " << o.dt);
    return std::string();
  };
  auto contains = [](const std::string& text, const std::string& part) {
    INFO(text);
    CHECK(text.find(part) != std::string::npos);
  };

  SUBCASE("representable grids: rows = floor((t_end - t_start) / dt) + 1, to 1e-9 of a step") {
    CHECK(output_rows(grid(0.0, 10.0, 1e-3)) == 10001);
    CHECK(output_rows(grid(0.0, 1.0, 0.1)) == 11);  // 1/0.1 = 9.999999999999998
    CHECK(output_rows(grid(0.0, 1.0, 0.3)) == 4);   // 0, 0.3, 0.6, 0.9
    CHECK(output_rows(grid(-5.0, 5.0, 1.0)) == 11);
    CHECK(output_rows(grid(1e9, 1e9 + 1.0, 1e-3)) == 1001);  // epoch-like times, ms steps
  }
  SUBCASE("not finite, not positive, not after t_start") {
    contains(refusal(grid(0.0, INFINITY, 1e-3)), "simulate: t_end = inf is not a finite time");
    contains(refusal(grid(0.0, 1.0, NAN)), "simulate: dt = nan is not a finite time");
    contains(refusal(grid(-INFINITY, 1.0, 1e-3)), "simulate: t_start = -inf is not a finite time");
    contains(refusal(grid(0.0, 1.0, 0.0)), "simulate: dt = 0 s; it must be positive");
    contains(refusal(grid(0.0, 1.0, -1e-3)), "simulate: dt = -0.001 s; it must be positive");
    contains(refusal(grid(1.0, 1.0, 1e-3)), "simulate: t_end = 1 s is not after t_start = 1 s");
  }
  SUBCASE("t + dt == t: the issue's 1e300 / 1 ms and 1e19 / 1 s") {
    const std::string a = refusal(grid(0.0, 1e300, 1e-3));
    contains(a,
             "simulate: the output grid from t = 0 s to 1e+300 s in steps of dt = 0.001 s "
             "(1e+303 rows) cannot be represented: at t = 1e+300 s consecutive doubles are ");
    contains(a, "make dt at least ");
    const std::string b = refusal(grid(0.0, 1e19, 1.0));
    contains(b,
             "(1e+19 rows) cannot be represented: at t = 1e+19 s consecutive doubles are 2048 s "
             "apart, so t + dt is t or nearly; make dt at least 1.639e+04 s");
    // Far from 0, a step that rounding cannot resolve: 1e-9 s at t = 1e10 s (ulp 1.9e-6 s).
    contains(refusal(grid(1e10, 1e10 + 1e-3, 1e-9)), "or start the run nearer t = 0");
    // 8 ulps is the least step accepted.
    const double ulp = std::nextafter(1e10, INFINITY) - 1e10;
    SimulationOptions o = grid(1e10, 1e10 + 100 * ulp, 8 * ulp);
    CHECK(output_rows(o) == 13);
    o.dt = 7 * ulp;
    (void)refusal(o);
  }
  SUBCASE("a step longer than the run leaves only the initial row") {
    contains(refusal(grid(0.0, 1.0, 2.0)),
             "simulate: dt = 2 s is longer than the run, t_end - t_start = 1 s, so the only output "
             "would be the initial row; make dt at most 1 s");
  }
  SUBCASE("the row cap: 10^7 by default, overridable") {
    CHECK(SimulationOptions{}.max_output_rows == 10'000'000);
    // 1e18 rows (t_end = 1e15 s at 1 ms, which ran without end before) are 8 times finer than
    // time at 1e15 s can be told apart; 1e12 rows (1e9 s at 1 ms) are representable, and capped.
    contains(refusal(grid(0.0, 1e15, 1e-3)), "(1e+18 rows) cannot be represented");
    contains(refusal(grid(0.0, 1e9, 1e-3)),
             "simulate: the output grid from t = 0 s to 1e+09 s in steps of dt = 0.001 s "
             "(1e+12 rows) has more rows than max_output_rows = 1e+07 (each row is held in "
             "memory or written out); make dt larger or t_end smaller, or raise the cap "
             "(bgsim simulate --max-rows N)");
    CHECK(output_rows(grid(0.0, 9999.999, 1e-3)) == 10'000'000);  // exactly the cap
    SimulationOptions o = grid(0.0, 1e4, 1e-3);                   // one row more
    contains(refusal(o), "(1e+07 rows) has more rows than max_output_rows = 1e+07");
    o.max_output_rows = 10'000'001;
    CHECK(output_rows(o) == 10'000'001);
  }
  SUBCASE("simulate() refuses before integrating, and honours a raised cap") {
    SimulationOptions o = grid(0.0, 1e9, 1e-3);
    CHECK_THROWS_WITH_AS(run(kSeriesRlc, o), doctest::Contains("(1e+12 rows) has more rows"),
                         Error);
    o = grid(0.0, 1e300, 1e-3);
    CHECK_THROWS_WITH_AS(run(kSeriesRlc, o), doctest::Contains("cannot be represented"), Error);
    o = grid(0.0, 1.0, 0.1);
    o.max_output_rows = 10;
    CHECK_THROWS_WITH_AS(run(kSeriesRlc, o), doctest::Contains("max_output_rows = 10 "), Error);
    o.max_output_rows = 11;
    const Run r = run(kSeriesRlc, o);
    CHECK(r.result.ok);
    CHECK(r.result.time.size() == 11);
  }
}

namespace {

// The stiff mass-spring-damper of issue 13 (tests/parser/stiff_spring.bg): k = 1e12 N/m,
// m = 1e-6 kg, ζ = 0.1, a 1 N force from rest; ω_n = 1e9 rad/s, deflection F/k = 1e-12 m.
std::string stiff_spring(const std::string& spring_law = "C spring = 1 / k\n") {
  return "bondgraph 1\nparam k = 1e12 [N/m]\nparam m = 1e-6 [kg]\nparam c = 200 [N*s/m]\n"
         "input force = 1 [N]\nSe F = force\n1 v\nI mass = m\n" +
         spring_law +
         "R damper = c\nbond F -> v -> mass\nbond v -> spring\nbond v -> damper\n"
         "output x = state(spring)\nsimulate t_end = 5e-8 [s], dt = 1e-9 [s]\n";
}

// x(t) = F/k (1 − e^(−ζω t) (cos ω_d t + ζ/√(1−ζ²) sin ω_d t)), the closed form.
double stiff_deflection(double t) {
  const double k = 1e12, m = 1e-6, c = 200.0, force = 1.0;
  const double wn = std::sqrt(k / m), zeta = c / (2.0 * std::sqrt(k * m));
  const double wd = wn * std::sqrt(1.0 - zeta * zeta);
  return force / k *
         (1.0 - std::exp(-zeta * wn * t) *
                    (std::cos(wd * t) + zeta / std::sqrt(1.0 - zeta * zeta) * std::sin(wd * t)));
}

SimulationOptions model_options(const Model& m) {
  SimulationOptions o;
  o.t_end = m.simulation.t_end;
  o.dt = m.simulation.dt;
  o.rtol = m.simulation.rtol;
  o.atol = m.simulation.atol;
  return o;
}

std::vector<std::string> warning_texts(const SimulationResult& r) {
  std::vector<std::string> out;
  for (const StateWarning& w : r.warnings) out.push_back(w.diagnostic.message);
  return out;
}

}  // namespace

// Issue 13: at the default atol (1e-9) the stiff spring's states (1e-12 m, 1e-9 N s) are below the
// tolerance, the error test ignores them and the answer is 93 % wrong without a word.
TEST_CASE("Simulation: states far below their absolute tolerance are warned of, with the fix") {
  const test::ParsedModel p = test::parse_and_derive(stiff_spring());
  const InputFunction inputs = signal_inputs(p.model, p.system);
  SimulationOptions o = model_options(p.model);
  REQUIRE(o.atol == 1e-9);
  auto error = [&](const SimulationResult& r) {  // the worst error of x, relative to F/k
    double worst = 0.0;
    for (std::size_t k = 0; k < r.time.size(); ++k)
      worst = std::max(worst, std::abs(column(r, "x")[k] - stiff_deflection(r.time[k])) / 1e-12);
    return worst;
  };

  // The scales: the deflection's is its static value F/k, the momentum's the transient's √(mk)
  // times it (equal energies), within the estimate's factor √2.
  const std::vector<double> scales = state_scales(p.system, inputs, o);
  REQUIRE(scales.size() == 2);
  const std::size_t iq = p.system.states()[0].name == "q_spring" ? 0 : 1, ip = 1 - iq;
  REQUIRE(p.system.states()[iq].name == "q_spring");
  CHECK(scales[iq] == doctest::Approx(1e-12).epsilon(0.01));
  CHECK(scales[ip] > 1e-9 / std::sqrt(2.0) / 2.0);
  CHECK(scales[ip] < 1e-9 * std::sqrt(2.0));

  const SimulationResult loose = simulate(p.system, inputs, o);
  REQUIRE(loose.ok);
  const double loose_error = error(loose);
  MESSAGE("stiff spring at atol 1e-9: error of x " << loose_error << " of F/k, "
                                                   << loose.warnings.size() << " warnings");
  CHECK(loose_error > 0.5);  // the warning is warranted: the answer is wrong
  REQUIRE(loose.warnings.size() == 2);
  bool spring = false, mass = false;
  for (const StateWarning& w : loose.warnings) {
    const std::string& text = w.diagnostic.message;
    CHECK(w.diagnostic.severity == Severity::kWarning);
    CHECK(w.diagnostic.location.file.empty());  // bgsim locates it; the library cannot
    if (w.state == iq) {
      spring = true;
      CHECK(text ==
            "state 'q_spring' is about 9.97e-13 in size (its response to the inputs' sizes and "
            "the initial state), below its absolute tolerance 1e-09, so the solver's error test "
            "does not control it; give it an absolute tolerance of 1e-19 or less (rtol times its "
            "size): state_atol, or bgsim simulate --state-atol q_spring=1e-19");
    } else {
      mass = true;
      CHECK(text.find("state 'p_mass' is about ") == 0);
      CHECK(text.find("--state-atol p_mass=1e-16") != std::string::npos);
    }
  }
  CHECK((spring && mass));

  // With the tolerances the warnings name, no warning and the closed form to 1e-4 of F/k.
  o.state_atol = {{"q_spring", 1e-19}, {"p_mass", 1e-16}};
  const SimulationResult tight = simulate(p.system, inputs, o);
  REQUIRE(tight.ok);
  CHECK(tight.warnings.empty());
  MESSAGE("with the suggested state_atol: error of x " << error(tight) << " of F/k");
  CHECK(error(tight) < 1e-4);

  // check_tolerances = false: silent.
  o.state_atol.clear();
  o.check_tolerances = false;
  CHECK(simulate(p.system, inputs, o).warnings.empty());
}

// A nonlinear model has no a-priori scale (no A): the check after the run finds the state that
// stayed below its tolerance.
TEST_CASE("Simulation: after the run, a state that stayed below its atol is warned of") {
  const test::ParsedModel p = test::parse_and_derive(
      stiff_spring("param k3 = 1 [N/m^3]\nC spring : e = k * q + k3 * q^3\n"));
  REQUIRE(!p.system.is_linear());
  const InputFunction inputs = signal_inputs(p.model, p.system);
  SimulationOptions o = model_options(p.model);
  CHECK(state_scales(p.system, inputs, o).empty());
  const SimulationResult r = simulate(p.system, inputs, o);
  REQUIRE(r.ok);
  const std::vector<std::string> texts = warning_texts(r);
  INFO(texts);
  REQUIRE(r.warnings.size() >= 1);
  bool spring = false;
  for (const std::string& text : texts) {
    if (text.find("state 'q_spring' stayed below its absolute tolerance 1e-09 for the whole run "
                  "(largest |value| ") == 0) {
      spring = true;
      CHECK(text.find("so the solver's error test did not control it; give it an absolute "
                      "tolerance of ") != std::string::npos);
      CHECK(text.find("bgsim simulate --state-atol q_spring=1e-1") != std::string::npos);
    }
  }
  CHECK(spring);
}

TEST_CASE("Simulation: after the run, the warning comes whichever columns are recorded") {
  const test::ParsedModel p = test::parse_and_derive(
      stiff_spring("param k3 = 1 [N/m^3]\nC spring : e = k * q + k3 * q^3\n"));
  const InputFunction inputs = signal_inputs(p.model, p.system);
  SimulationOptions o = model_options(p.model);
  const SimulationResult all = simulate(p.system, inputs, o);
  REQUIRE(!p.system.outputs().empty());
  o.columns = {p.system.outputs()[0].name};  // no state among them
  std::size_t rows = 0;
  o.sink = [&](double, std::span<const double>) { ++rows; };
  const SimulationResult some = simulate(p.system, inputs, o);
  CHECK(rows == all.time.size());
  CHECK(warning_texts(some) == warning_texts(all));
  CHECK(!some.warnings.empty());
}

namespace {

SimulationResult simulate_file(const std::string& name, const SimulationOptions& changes,
                               bool use_model_solver = true) {
  SourceManager sources;
  const Model m = load_model(std::string(BONDGRAPH_SOURCE_DIR) + "/models/examples/" + name,
                             sources);
  DerivationOptions d;
  d.outputs = m.outputs;
  const EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
  SimulationOptions o = changes;
  o.t_end = m.simulation.t_end;
  o.dt = m.simulation.dt;
  if (use_model_solver && m.simulation.solver == "ida") o.solver = Solver::kIda;
  o.x0 = initial_state(m, s);
  return simulate(s, signal_inputs(m, s), o);
}

// The columns of `part` are those of `whole` of the same names, bit for bit.
void check_same_columns(const SimulationResult& whole, const SimulationResult& part) {
  REQUIRE(part.time == whole.time);
  for (std::size_t c = 0; c < part.names.size(); ++c) {
    CAPTURE(part.names[c]);
    const auto it = std::find(whole.names.begin(), whole.names.end(), part.names[c]);
    REQUIRE(it != whole.names.end());
    CHECK(part.columns[c] == whole.columns[static_cast<std::size_t>(it - whole.names.begin())]);
  }
}

}  // namespace

TEST_CASE("Simulation: only the columns asked for are recorded, equal to the whole run's") {
  for (const Solver solver : {Solver::kCvodeBdf, Solver::kIda, Solver::kArkodeErk}) {
    CAPTURE(to_string(solver));
    SimulationOptions o;
    o.solver = solver;
    const SimulationResult whole = simulate_file("quarter_car.bg", o, false);
    REQUIRE(whole.ok);
    CHECK(whole.names == std::vector<std::string>{"body_acc", "deflection_rate", "tyre_force",
                                                  "q_kt_spring", "p_wheel_mass", "q_spring",
                                                  "p_body_mass"});
    o.columns = {"tyre_force", "q_spring", "body_acc"};
    const SimulationResult part = simulate_file("quarter_car.bg", o, false);
    CHECK(part.names == o.columns);
    check_same_columns(whole, part);
    // Rows handed over as they come: nothing kept in the result.
    std::vector<double> times;
    std::vector<std::vector<double>> rows;
    o.sink = [&](double t, std::span<const double> v) {
      times.push_back(t);
      rows.emplace_back(v.begin(), v.end());
    };
    const SimulationResult streamed = simulate_file("quarter_car.bg", o, false);
    CHECK(streamed.time.empty());
    CHECK(streamed.columns.empty());
    CHECK(streamed.names == o.columns);
    CHECK(times == whole.time);
    REQUIRE(rows.size() == part.time.size());
    bool same = true;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      for (std::size_t c = 0; c < rows[i].size(); ++c) same = same && rows[i][c] == part.columns[c][i];
    }
    CHECK(same);
  }
  // A DAE, under IDA and under CVODE with KINSOL: the algebraic variable alone, or with a state.
  for (const Solver solver : {Solver::kIda, Solver::kCvodeBdf}) {
    CAPTURE(to_string(solver));
    SimulationOptions o;
    o.solver = solver;
    const SimulationResult whole = simulate_file("nonlinear_loop.bg", o, false);
    REQUIRE(whole.ok);
    for (const std::vector<std::string>& columns :
         {std::vector<std::string>{"f_b4"}, std::vector<std::string>{"p_coil", "i"}}) {
      o.columns = columns;
      check_same_columns(whole, simulate_file("nonlinear_loop.bg", o, false));
    }
  }
}

TEST_CASE("Simulation: columns that are not results are errors") {
  SimulationOptions o;
  o.columns = {"tyre_forc"};
  CHECK_THROWS_WITH_AS((void)simulate_file("quarter_car.bg", o),
                       "simulate: columns names 'tyre_forc', which is not an output, a state or "
                       "an algebraic variable; did you mean 'tyre_force'?",
                       Error);
  o.columns = {"q_spring", "q_spring"};
  CHECK_THROWS_WITH_AS((void)simulate_file("quarter_car.bg", o),
                       "simulate: columns names 'q_spring' twice", Error);
}

// No false alarms: every shipped model at its own settings (external inputs, which bgsim cannot
// simulate, driven by 1 in SI units, a unit step).
TEST_CASE("Simulation: the shipped models raise no tolerance warning") {
  std::vector<std::filesystem::path> files =
      test::shipped_models({"models/examples", "models/tutorial"});
  files.push_back(std::filesystem::path(BONDGRAPH_SOURCE_DIR) / "models/truck/paper.bg");
  CHECK(files.size() >= 10);
  for (std::size_t f = 0; f < files.size(); ++f) {
    if (!test::in_sample(f, 2)) continue;
    const auto& file = files[f];
    CAPTURE(file.string());
    SourceManager sources;
    const Model m = load_model(file, sources);
    DerivationOptions d;
    d.outputs = m.outputs;
    const EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
    InputFunction inputs;
    try {
      inputs = signal_inputs(m, s);
    } catch (const ModelError&) {
      inputs = [](double, std::span<double> u) { std::fill(u.begin(), u.end(), 1.0); };
    }
    SimulationOptions o = model_options(m);
    o.x0 = initial_state(m, s);
    const SimulationResult r = simulate(s, inputs, o);
    CHECK(r.ok);
    CHECK(warning_texts(r) == std::vector<std::string>{});
    // How far the states are from a warning: the smallest scale / atol (warned below 100).
    const std::vector<double> scales = state_scales(s, inputs, o);
    double margin = INFINITY;
    std::string closest;
    for (std::size_t i = 0; i < scales.size(); ++i) {
      if (scales[i] > 0.0 && scales[i] / o.atol < margin) {
        margin = scales[i] / o.atol;
        closest = s.states()[i].name;
      }
    }
    MESSAGE(file.filename().string()
            << ": smallest scale/atol " << margin << " (" << closest << ")");
  }
}

TEST_CASE("ModelSimulation: a loaded model simulated as its file says, in one call") {
  // A series RLC loop on a constant source: R = 2, L = 1, C = 0.25, u = 1 V from rest. The
  // current's step response: i(t) = (u/(L ω_d)) e^(−ζω_n t) sin(ω_d t), ω_n = 2, ζ = 0.5,
  // ω_d = √3; p_L = L i.
  const std::string text =
      "bondgraph 1\n"
      "input u = 1 [V]\n"
      "Se V = u\n1 loop\nR R = 2 [Ohm]\nI L = 1 [H]\nC C = 0.25 [F]\n"
      "bond V -> loop -> R\nbond loop -> L\nbond loop -> C\n"
      "output current = flow(L)\n"
      "simulate t_end = 3 [s], dt = 10 [ms]\n";
  SourceManager sources;
  const Model model = parse_model(text, "rlc.bg", sources);
  auto closed_form = [](double t) {
    const double wd = std::sqrt(3.0);
    return std::exp(-t) * std::sin(wd * t) / wd;
  };
  auto worst = [&](const SimulationResult& r) {
    double e = 0.0;
    const std::vector<double>& current = r.column("current");
    for (std::size_t k = 0; k < r.time.size(); ++k)
      e = std::max(e, std::abs(current[k] - closed_form(r.time[k])));
    return e;
  };
  // Nothing names the integrator and the model is linear on a constant input: exact.
  const SimulationResult r = simulate_model(model);
  REQUIRE(r.ok);
  CHECK(r.names == std::vector<std::string>{"current"});
  CHECK(r.time.size() == 301);
  CHECK(r.time.back() == doctest::Approx(3.0));
  CHECK(worst(r) < 1e-13);

  ModelSimulation sim(model);
  CHECK(sim.solver() == "exact");
  CHECK(sim.options().t_end == 3.0);
  CHECK(sim.options().dt == 0.01);
  // A solver by name, or a tolerance of its own: a SUNDIALS run, to its tolerance.
  sim.set_solver("cvode-adams");
  CHECK(sim.solver() == "cvode-adams");
  sim.options().rtol = 1e-10;
  sim.options().atol = 1e-12;
  const SimulationResult adams = sim.run();
  REQUIRE(adams.ok);
  CHECK(adams.statistics.steps > 0);
  CHECK(worst(adams) < 1e-8);
  CHECK(worst(adams) > 1e-15);  // integrated, not the exact discretisation
  sim.set_solver(Solver::kRk4);
  CHECK(sim.solver() == "rk4");
  sim.set_solver("exact");
  CHECK(sim.solver() == "exact");
  CHECK_THROWS_WITH_AS(sim.set_solver("cvode"),
                       "unknown solver 'cvode'; solvers are: cvode-bdf, cvode-adams, arkode-erk, "
                       "rk4, ida, exact",
                       Error);
  ModelSimulation tolerant(model);
  tolerant.options().rtol = 1e-9;  // names the integrator, as --rtol does
  CHECK(tolerant.solver() == "cvode-bdf");
  // The initial state from the file's init statements; the columns looked up by name.
  const Model deflected = parse_model(text + "init C = 0.5\n", "rlc_init.bg", sources);
  ModelSimulation from_init(deflected);
  const auto& states = from_init.system().states();
  REQUIRE(states.size() == 2);
  for (std::size_t k = 0; k < 2; ++k)
    CHECK(from_init.options().x0[k] == (states[k].name == "q_C" ? 0.5 : 0.0));
  CHECK_THROWS_WITH_AS((void)r.column("curent"),
                       "the results have no column 'curent'; did you mean 'current'? (columns: "
                       "current)",
                       Error);
  // A step is exact too: p_L = L i = (1/R)(1 − e^{−R(t−1)/L}) from t = 1 on (R = 2, L = 1).
  const Model stepped = parse_model(
      "bondgraph 1\ninput u = step(t - 1) [V]\nSe V = u\n1 loop\nR R = 2 [Ohm]\nI L = 1 [H]\n"
      "bond V -> loop -> R\nbond loop -> L\n",
      "step.bg", sources);
  CHECK(ModelSimulation(stepped).solver() == "exact");
  const SimulationResult step_run = simulate_model(stepped);
  REQUIRE(step_run.ok);
  double step_error = 0.0;
  for (std::size_t k = 0; k < step_run.time.size(); ++k) {
    const double t = step_run.time[k];
    const double p = t < 1.0 ? 0.0 : 0.5 * (1.0 - std::exp(-2.0 * (t - 1.0)));
    step_error = std::max(step_error, std::abs(step_run.column("p_L")[k] - p));
  }
  CHECK(step_error < 1e-13);
  // Chosen exact up to kMostChosenExactStates states (dense); above them where the step is
  // sparse at the run's dt (1 ms: e^{A dt} of the 139-state chain keeps 4650 of its 19321
  // entries), and CVODE where it fills (10 ms), whose sparse steps then cost less than the dense
  // exponential's n² a step, unless the exact run is asked for.
  struct ChainCase {
    const char* cells;
    const char* dt;
    const char* solver;
    ExactMethod method;
  };
  for (const ChainCase& c : {ChainCase{"60", "1e-3", "exact", ExactMethod::kDense},
                             ChainCase{"70", "1e-3", "exact", ExactMethod::kSparse},
                             ChainCase{"70", "1e-2", "cvode-bdf", ExactMethod::kDense}}) {
    ParseOptions po;
    po.overrides = {{"cells", c.cells}, {"dt", c.dt}, {"t_end", "0.05"}};
    SourceManager chain_sources;
    const Model chain = load_model(test::kSource / "tests/bench/chain.bg", chain_sources, po);
    ModelSimulation chain_run(chain);
    CAPTURE(chain_run.system().states().size());
    CAPTURE(c.dt);
    CHECK(chain_run.solver() == c.solver);
    chain_run.set_solver("exact");
    CHECK(chain_run.solver() == "exact");
    const SimulationResult exact = chain_run.run();
    REQUIRE(exact.ok);
    CHECK(exact.statistics.exact_method == c.method);
  }
  // The choice follows an output step set after loading: at 10 ms, CVODE again.
  {
    ParseOptions po;
    po.overrides = {{"cells", "70"}};
    SourceManager chain_sources;
    const Model chain = load_model(test::kSource / "tests/bench/chain.bg", chain_sources, po);
    ModelSimulation chain_run(chain);
    CHECK(chain_run.solver() == "exact");
    chain_run.options().dt = 1e-2;
    CHECK(chain_run.solver() == "cvode-bdf");
  }
  // Asked to be exact where it cannot be (a ramp): refused, saying why.
  const Model ramped = parse_model(
      "bondgraph 1\ninput u = t [V]\nSe V = u\n1 loop\nR R = 2 [Ohm]\nI L = 1 [H]\n"
      "bond V -> loop -> R\nbond loop -> L\nsimulate solver = exact\n",
      "ramp.bg", sources);
  CHECK_THROWS_AS((void)simulate_model(ramped), Error);
  // A coefficient that overflows (1 / 1e-320 is inf): not chosen exact, whose exponential would
  // fail naming no element; the integrator's failure names the law (bgsim simulate locates it at
  // the element). Asked to be exact: refused, saying why.
  const std::string tiny_mass = "bondgraph 1\nSe F = 1\n1 j\nI m = 1e-320\nR r = 1e300\n"
                                "bond F -> j -> m\nbond j -> r\n";
  const Model overflow = parse_model(tiny_mass, "tiny.bg", sources);
  CHECK(ModelSimulation(overflow).solver() == "cvode-bdf");
  // The linear analyses say which coefficient (QR gave "did not converge").
  const ModelSimulation overflowing(overflow);
  CHECK_THROWS_WITH_AS((void)modal_analysis(overflowing.system().linear()),
                       doctest::Contains("the linear model's A(0, 0) is -inf"), Error);
  CHECK_THROWS_WITH_AS(FrequencyResponse{overflowing.system().linear()},
                       doctest::Contains("the linear model's A(0, 0) is -inf"), Error);
  const SimulationResult failed = simulate_model(overflow);
  CHECK_FALSE(failed.ok);
  CHECK(failed.message.find("f_b2 = p_m/1e-320 is nan at t = 0 s, with p_m = 0") !=
        std::string::npos);
  const Model overflow_exact =
      parse_model(tiny_mass + "simulate solver = exact\n", "tiny_exact.bg", sources);
  CHECK_THROWS_WITH_AS((void)simulate_model(overflow_exact),
                       doctest::Contains("a coefficient of its linear form is not finite"), Error);
  // A model whose signal no input defines: the located error of signal_inputs.
  const Model open = parse_model(
      "bondgraph 1\nSe V = u\n1 loop\nR R = 2 [Ohm]\nbond V -> loop -> R\n", "open.bg", sources);
  CHECK_THROWS_AS(ModelSimulation{open}, ModelError);
}
