// simulate_exact_linear and harmonic_inputs: the exact response of a linear model to constant
// and harmonic inputs, against closed forms, against CVODE at tight tolerances on the paper's
// truck, and the harmonic reading of the inputs against their evaluation by signal_inputs.

#include <cmath>
#include <functional>
#include <numbers>
#include <random>
#include <sstream>

#include <doctest/doctest.h>

#include "../../libbondgraph/src/sparse_exponential.hpp"  // the fill's bound, a detail
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace exact_linear {

std::vector<HarmonicSignal> harmonic_or_fail(const test::ParsedModel& p) {
  auto h = harmonic_inputs(p.model, p.system);
  REQUIRE(h.has_value());
  return *h;
}

// The paper's truck with its road, or (`sine`) the road replaced by the sine test's profile.
std::string truck_text(bool sine) {
  std::string text = test::read_file(test::kSource / "models/truck/paper.bg");
  if (!sine) return text;
  const std::string road_line = "input road = iso8608(";
  const auto at = text.find(road_line);
  REQUIRE(at != std::string::npos);
  const auto end = text.find('\n', at);
  text.replace(at, end - at,
               "param a0 = 0.01 [m]\nparam f0 = 50 [Hz]\n"
               "input road = a0 * (1 - cos(2 * pi * f0 * t))");
  return text;
}

// A random network of `masses` masses: a chain of spring–damper links, `extra` more links
// between random pairs (so that A is not banded in the derivation's order), a grounded spring
// and damper on two masses (no rigid mode), a force c + a sin(w t) on one mass; outputs: three
// velocities and a link's deflection.
std::string random_network(std::mt19937& rng, int masses, int extra) {
  std::uniform_real_distribution<double> mass(0.5, 2.0), stiff(1e2, 1e4), damp(0.5, 20.0);
  std::uniform_int_distribution<int> pick(1, masses);
  std::ostringstream t;
  t.precision(17);
  t << "bondgraph 1\ninput force = 0.7 + 2 * sin(3.1 * t)\nSe F0 = force\n";
  for (int i = 1; i <= masses; ++i)
    t << "1 v" << i << "\nI m" << i << " = " << mass(rng) << "\nbond v" << i << " -> m" << i
      << "\n";
  t << "bond F0 -> v" << pick(rng) << "\n";
  for (const int g : {1, pick(rng)}) {
    t << "C g" << g << " = " << 1.0 / stiff(rng) << "\nR gd" << g << " = " << damp(rng)
      << "\nbond v" << g << " -> g" << g << "\nbond v" << g << " -> gd" << g << "\n";
  }
  int links = 0;
  auto link = [&](int a, int b) {
    ++links;
    t << "0 F" << links << "\n1 dv" << links << "\nC k" << links << " = " << 1.0 / stiff(rng)
      << "\nR c" << links << " = " << damp(rng) << "\nbond v" << a << " -> F" << links << " -> dv"
      << links << " -> k" << links << "\nbond dv" << links << " -> c" << links << "\nbond F"
      << links << " -> v" << b << "\n";
  };
  for (int i = 1; i < masses; ++i) link(i, i + 1);
  for (int e = 0; e < extra; ++e) {
    const int a = pick(rng);
    int b = pick(rng);
    if (b == a) b = a % masses + 1;
    link(a, b);
  }
  for (int j = 0; j < 3; ++j) t << "output u" << j << " = flow(m" << pick(rng) << ")\n";
  t << "output defl = state(k" << links / 2 << ")\n";
  return t.str();
}

// The largest difference between two runs' columns, each relative to the reference column's
// largest |value|.
double relative_difference(const SimulationResult& a, const SimulationResult& ref) {
  REQUIRE(a.columns.size() == ref.columns.size());
  double worst = 0.0;
  for (std::size_t c = 0; c < ref.columns.size(); ++c) {
    REQUIRE(a.columns[c].size() == ref.columns[c].size());
    double scale = 0.0, diff = 0.0;
    for (std::size_t k = 0; k < ref.columns[c].size(); ++k) {
      scale = std::max(scale, std::abs(ref.columns[c][k]));
      diff = std::max(diff, std::abs(a.columns[c][k] - ref.columns[c][k]));
    }
    if (scale > 0.0) worst = std::max(worst, diff / scale);
  }
  return worst;
}

// tests/bench/chain.bg with `cells` cells.
std::string chain_text(int cells) {
  std::string text = test::read_file(test::kSource / "tests/bench/chain.bg");
  const std::string line = "param cells = 200";
  const auto at = text.find(line);
  REQUIRE(at != std::string::npos);
  text.replace(at, line.size(), "param cells = " + std::to_string(cells));
  return text;
}

}  // namespace exact_linear

TEST_CASE("Exact linear: a damped oscillator forced by a sine from rest, against the closed form") {
  // m ẍ + c ẋ + k x = F0 sin(w t) + F1, x(0) = ẋ(0) = 0: x = x_p + e^{−ζω₀t}(a cos ω_d t + b sin ω_d t).
  const double m = 2.0, c = 0.6, k = 50.0, F0 = 3.0, w = 7.0, F1 = 0.5;
  const std::string text =
      "bondgraph 1\nparam m = 2\nparam c = 0.6\nparam k = 50\nparam F0 = 3\nparam w = 7\n"
      "param F1 = 0.5\n"
      "input force = F0 * sin(w * t) + F1\n"
      "Se F = force\n1 v\nI mass = m\nR damper = c\nC spring = 1/k\n"
      "bond F -> v\nbond v -> mass\nbond v -> damper\nbond v -> spring\n"
      "output x = state(spring)\noutput v = flow(mass)\n";
  const test::ParsedModel p = test::parse_and_derive(text);
  const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
  REQUIRE(in.size() == 1);
  CHECK(in[0].constant == doctest::Approx(F1).epsilon(1e-15));
  for (const ExactMethod method : {ExactMethod::kDense, ExactMethod::kSparse}) {
    CAPTURE(std::string(to_string(method)));
    SimulationOptions o;
    o.t_end = 20.0;
    o.dt = 0.01;
    o.exact_method = method;
    const SimulationResult r = simulate_exact_linear(p.system, in, o);
    REQUIRE(r.ok);
    CHECK(r.statistics.exact_method == method);
    CHECK(r.names == result_names(p.system));
    REQUIRE(r.names[0] == "x");
    REQUIRE(r.names[1] == "v");
    // The closed form.
    const std::complex<double> xp = F0 / std::complex<double>(k - m * w * w, c * w);  // of e^{iwt}
    const double w0 = std::sqrt(k / m), zeta = c / (2 * std::sqrt(k * m)),
                 wd = w0 * std::sqrt(1 - zeta * zeta);
    // x_p(t) = Im(xp e^{iwt}) + F1/k; initial x(0) = 0, ẋ(0) = 0.
    const double xp0 = xp.imag() + F1 / k, vp0 = w * xp.real();
    const double a = -xp0, b = (-vp0 + zeta * w0 * a) / wd;
    double worst = 0.0, worst_v = 0.0;
    for (std::size_t i = 0; i < r.time.size(); ++i) {
      const double t = r.time[i], decay = std::exp(-zeta * w0 * t);
      const std::complex<double> e = xp * std::polar(1.0, w * t);
      const double x = e.imag() + F1 / k + decay * (a * std::cos(wd * t) + b * std::sin(wd * t));
      const double v =
          w * e.real() + decay * (-zeta * w0 * (a * std::cos(wd * t) + b * std::sin(wd * t)) +
                                  wd * (-a * std::sin(wd * t) + b * std::cos(wd * t)));
      worst = std::max(worst, std::abs(r.columns[0][i] - x));
      worst_v = std::max(worst_v, std::abs(r.columns[1][i] - v));
    }
    MESSAGE("oscillator (" << std::string(to_string(method)) << "): largest error in x " << worst
                           << " m, in v " << worst_v << " m/s");
    CHECK(worst < 1e-13);
    CHECK(worst_v < 1e-12);
  }
}

TEST_CASE("Exact linear: a free mass under a constant force (A singular) and a resonance refused") {
  const test::ParsedModel p = test::parse_and_derive(
      "bondgraph 1\nparam m = 4\nparam F = 2\nSe push = F\n1 v\nI mass = m\nC x : e = 0*q\n"
      "bond push -> v\nbond v -> mass\nbond v -> x\noutput pos = state(x)\n");
  SimulationOptions o;
  o.t_end = 3.0;
  o.dt = 0.1;
  o.columns = {"pos"};
  // A is a nilpotent Jordan block: no eigenvectors to speak of, and both exponentials exact.
  for (const ExactMethod method : {ExactMethod::kDense, ExactMethod::kSparse}) {
    CAPTURE(std::string(to_string(method)));
    o.exact_method = method;
    const SimulationResult r =
        simulate_exact_linear(p.system, exact_linear::harmonic_or_fail(p), o);
    for (std::size_t i = 0; i < r.time.size(); ++i)
      CHECK(r.columns[0][i] ==
            doctest::Approx(0.5 * 2.0 / 4.0 * r.time[i] * r.time[i]).epsilon(1e-13));
  }
  o.exact_method = ExactMethod::kAuto;
  // An undamped oscillator forced at its own frequency has no bounded particular solution.
  o.columns.clear();
  const test::ParsedModel q = test::parse_and_derive(
      "bondgraph 1\nparam m = 1\nparam k = 4\nSe push = sin(2 * t)\n1 v\nI mass = m\n"
      "C spring = 1/k\nbond push -> v\nbond v -> mass\nbond v -> spring\n");
  CHECK_THROWS_WITH_AS((void)simulate_exact_linear(q.system, exact_linear::harmonic_or_fail(q), o),
                       doctest::Contains("iω I − A is singular at ω = 2 rad/s"), Error);
  // Inputs that are not harmonic, nor piecewise: a ramp, a product of two signals, a step that
  // falls (1 up to and at t = 1: not right-continuous), a switched ramp. (The rate of a step is
  // refused by the language itself: an impulse.)
  for (const char* signal : {"t", "sin(t) * cos(2 * t)", "sin(t^2)", "step(1 - t)",
                             "step(t) * t"}) {
    CAPTURE(signal);
    const test::ParsedModel s = test::parse_and_derive(
        std::string("bondgraph 1\nSe push = ") + signal +
        "\n1 v\nI mass = 1\nR d = 1\nbond push -> v\nbond v -> mass\nbond v -> d\n");
    CHECK(!harmonic_inputs(s.model, s.system).has_value());
  }
}

TEST_CASE("Exact linear: steps and switched sines, on and between output times, against closed forms") {
  // An RL loop, L di/dt = u − R i, from rest: for a step of size U at τ, i = U/R (1 − e^{−R(t−τ)/L})
  // after τ. The state is the inductor's momentum p = L i.
  const double R = 2.0, L = 0.5;
  auto rl = [](const std::string& signal) {
    return "bondgraph 1\nparam R = 2\nparam L = 0.5\ninput u = " + signal +
           "\nSe V = u\n1 loop\nR r = R\nI coil = L\nbond V -> loop -> r\nbond loop -> coil\n"
           "output i = flow(coil)\n";
  };
  auto step_response = [&](double t, double tau, double size) {
    return t < tau ? 0.0 : size / R * (1.0 - std::exp(-R * (t - tau) / L));
  };
  SimulationOptions o;
  o.t_end = 3.0;
  o.dt = 0.01;
  o.columns = {"i"};
  struct Case {
    const char* signal;
    std::function<double(double)> exact;
  };
  const std::vector<Case> cases = {
      // On the grid (t = 1 is output time 100), off it (1.0037 between 100 and 101), two in one
      // step, a delayed one, and a step scaled and offset.
      {"step(t - 1)", [&](double t) { return step_response(t, 1.0, 1.0); }},
      {"step(t - 1.0037)", [&](double t) { return step_response(t, 1.0037, 1.0); }},
      {"3 * step(2 * t - 2.0074) - step(t - 1.0052) + 0.5",
       [&](double t) {
         return step_response(t, 0.0, 0.5) + step_response(t, 1.0037, 3.0) -
                step_response(t, 1.0052, 1.0);
       }},
  };
  for (const ExactMethod method : {ExactMethod::kDense, ExactMethod::kSparse})
    for (const Case& c : cases) {
      CAPTURE(c.signal);
      CAPTURE(std::string(to_string(method)));
      o.exact_method = method;
      const test::ParsedModel p = test::parse_and_derive(rl(c.signal));
      const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
      const SimulationResult r = simulate_exact_linear(p.system, in, o);
      REQUIRE(r.ok);
      REQUIRE(r.time.size() == 301);
      double worst = 0.0;
      for (std::size_t k = 0; k < r.time.size(); ++k)
        worst = std::max(worst, std::abs(r.columns[0][k] - c.exact(r.time[k])));
      MESSAGE(std::string(c.signal) << ": largest error " << worst << " A");
      CHECK(worst < 1e-13);
    }
  // A delay moves the switch: step(t) delayed by 1.0037 s is the second case.
  {
    const test::ParsedModel p = test::parse_and_derive(
        "bondgraph 1\nparam R = 2\nparam L = 0.5\ninput s = step(t)\ninput u = delay(s, 1.0037)\n"
        "Se V = u\n1 loop\nR r = R\nI coil = L\nbond V -> loop -> r\nbond loop -> coil\n"
        "output i = flow(coil)\n");
    const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
    REQUIRE(in[0].switch_times.size() == 1);
    CHECK(in[0].switch_times[0] == doctest::Approx(1.0037).epsilon(1e-15));
    const SimulationResult r = simulate_exact_linear(p.system, in, o);
    double worst = 0.0;
    for (std::size_t k = 0; k < r.time.size(); ++k)
      worst = std::max(worst, std::abs(r.columns[0][k] - step_response(r.time[k], 1.0037, 1.0)));
    CHECK(worst < 1e-13);
  }
  // A sine switched off at t = 1.0037 (between output times): i follows the sine's particular
  // solution and its transient, then decays freely from where it was. Closed form: for
  // u = sin(w t), i_p = Im(e^{iwt} / (R + i w L)), and i = i_p − i_p(0) e^{−Rt/L} before the
  // switch; after it, i(τ) e^{−R(t−τ)/L}.
  {
    const double w = 9.0, tau = 1.0037;
    const test::ParsedModel p = test::parse_and_derive(
        rl("sin(9 * t) * (1 - step(t - 1.0037))"));
    const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
    REQUIRE(in[0].after.size() == 1);
    CHECK(in[0].after[0].omega.empty());  // switched off: no harmonics left
    auto on = [&](double t) {
      const std::complex<double> z = std::polar(1.0, w * t) / std::complex<double>(R, w * L);
      const double ip0 = (1.0 / std::complex<double>(R, w * L)).imag();
      return z.imag() - ip0 * std::exp(-R * t / L);
    };
    auto exact = [&](double t) { return t < tau ? on(t) : on(tau) * std::exp(-R * (t - tau) / L); };
    for (const ExactMethod method : {ExactMethod::kDense, ExactMethod::kSparse}) {
      o.exact_method = method;
      const SimulationResult r = simulate_exact_linear(p.system, in, o);
      double worst = 0.0;
      for (std::size_t k = 0; k < r.time.size(); ++k)
        worst = std::max(worst, std::abs(r.columns[0][k] - exact(r.time[k])));
      MESSAGE("switched sine (" << std::string(to_string(method)) << "): largest error " << worst
                                << " A");
      CHECK(worst < 1e-13);
    }
    o.exact_method = ExactMethod::kAuto;
  }
  // A switch whose rate reaches an output (a velocity source on a mass: its force is m u̇ + k q,
  // G ≠ 0) is an impulse there: not read as piecewise, and refused when given so.
  {
    const test::ParsedModel p = test::parse_and_derive(
        "bondgraph 1\ninput v = step(t - 1)\nSf drive = v\n1 j\nI mass = 1\nC spring = 1\n"
        "bond drive -> j\nbond j -> mass\nbond j -> spring\noutput force = effort(drive)\n");
    REQUIRE(p.system.linear().has_input_derivatives());
    CHECK(!harmonic_inputs(p.model, p.system).has_value());
    HarmonicSignal switched;
    switched.switch_times = {1.0};
    switched.after = {HarmonicSignal{1.0, {}, {}, {}, {}}};
    o.columns.clear();
    CHECK_THROWS_WITH_AS((void)simulate_exact_linear(p.system, std::vector{switched}, o),
                         doctest::Contains("its rate reaches the state equations"), Error);
  }
}

TEST_CASE("Exact linear: the truck's road inputs read as harmonics equal signal_inputs") {
  for (const bool sine : {false, true}) {
    CAPTURE(sine);
    const test::ParsedModel p = test::parse_and_derive(exact_linear::truck_text(sine));
    const std::vector<HarmonicSignal> h = exact_linear::harmonic_or_fail(p);
    const InputFunction u = signal_inputs(p.model, p.system);
    std::vector<double> values(p.system.inputs().size());
    std::mt19937_64 gen(7);
    std::uniform_real_distribution<double> time(0.0, 100.0);
    double worst = 0.0, scale = 0.0;
    for (int trial = 0; trial < 200; ++trial) {
      const double t = time(gen);
      u(t, values);
      for (std::size_t j = 0; j < h.size(); ++j) {
        std::complex<double> sum = h[j].constant;
        for (std::size_t k = 0; k < h[j].omega.size(); ++k)
          sum += h[j].phasor[k] * std::polar(1.0, h[j].omega[k] * t);
        worst = std::max(worst, std::abs(sum.real() - values[j]));
        scale = std::max(scale, std::abs(values[j]));
      }
    }
    MESSAGE((sine ? "sine" : "road") << ": largest difference " << worst << " of inputs up to "
                                     << scale);
    CHECK(worst <= 1e-12 * scale);
  }
}

TEST_CASE("Exact linear: the paper's truck on its road against CVODE at tight tolerances") {
  for (const bool sine : {false, true}) {
    CAPTURE(sine);
    const test::ParsedModel p = test::parse_and_derive(exact_linear::truck_text(sine));
    SimulationOptions o;
    // Sanitized: 3 s of the road (every axle's delay passed) and 1 s of the sine.
    o.t_end = sine ? (test::kSanitized ? 1.0 : 2.0) : (test::kSanitized ? 3.0 : 10.0);
    o.dt = 1e-3;
    for (const OutputRequest& out : p.system.outputs()) o.columns.push_back(out.name);
    const SimulationResult exact =
        simulate_exact_linear(p.system, exact_linear::harmonic_or_fail(p), o);
    o.rtol = 1e-12;
    o.atol = 1e-15;
    o.check_tolerances = false;
    const SimulationResult cvode = simulate(p.system, signal_inputs(p.model, p.system), o);
    REQUIRE(cvode.ok);
    REQUIRE(exact.names == cvode.names);
    for (std::size_t c = 0; c < exact.names.size(); ++c) {
      double worst = 0.0, scale = 0.0;
      for (std::size_t i = 0; i < exact.time.size(); ++i) {
        worst = std::max(worst, std::abs(exact.columns[c][i] - cvode.columns[c][i]));
        scale = std::max(scale, std::abs(cvode.columns[c][i]));
      }
      MESSAGE(exact.names[c] << ": " << worst / scale);
      CHECK(worst <= 5e-8 * scale);
    }
  }
}
TEST_CASE("Exact linear: the truck's run is its own at a quarter of the step, and RK4's at 50 us") {
  const test::ParsedModel p = test::parse_and_derive(exact_linear::truck_text(false));
  const std::vector<HarmonicSignal> h = exact_linear::harmonic_or_fail(p);
  SimulationOptions o;
  o.t_end = test::kSanitized ? 3.0 : 10.0;
  o.dt = 1e-3;
  o.columns = {"cg.disp", "cg.vel", "cab.disp"};
  const SimulationResult a = simulate_exact_linear(p.system, h, o);
  o.dt = 2.5e-4;
  const SimulationResult quarter = simulate_exact_linear(p.system, h, o);
  o.dt = 1e-3;
  o.solver = Solver::kRk4;
  o.max_step = 5e-5;
  o.check_tolerances = false;
  const SimulationResult rk4 = simulate(p.system, signal_inputs(p.model, p.system), o);
  REQUIRE(rk4.ok);
  for (std::size_t c = 0; c < a.names.size(); ++c) {
    double self = 0.0, against = 0.0, scale = 0.0;
    for (std::size_t i = 0; i < a.time.size(); ++i) {
      self = std::max(self, std::abs(a.columns[c][i] - quarter.columns[c][4 * i]));
      against = std::max(against, std::abs(a.columns[c][i] - rk4.columns[c][i]));
      scale = std::max(scale, std::abs(a.columns[c][i]));
    }
    MESSAGE(a.names[c] << ": against dt/4 " << self / scale << ", against RK4 " << against / scale);
    CHECK(self <= 1e-11 * scale);
    CHECK(against <= 1e-8 * scale);
  }
}

TEST_CASE("Exact linear: two harmonics from a late start, runs shorter than a block and of many") {
  // m ẍ + c ẋ + k x = F1 sin(w1 t) + F2 cos(w2 t) from x = ẋ = 0 at t0 = 0.37 s; the harmonic
  // part is formed a block of output times at a time, so runs of 7 rows (less than one block),
  // 64 and 3001 rows (resynchronised many times) are each held against the closed form.
  const double m = 1.5, c = 0.4, k = 80.0, F1 = 2.0, w1 = 5.0, F2 = 0.7, w2 = 23.0, t0 = 0.37;
  const test::ParsedModel p = test::parse_and_derive(
      "bondgraph 1\nparam m = 1.5\nparam c = 0.4\nparam k = 80\n"
      "input force = 2 * sin(5 * t) + 0.7 * cos(23 * t)\n"
      "Se F = force\n1 v\nI mass = m\nR damper = c\nC spring = 1/k\n"
      "bond F -> v\nbond v -> mass\nbond v -> damper\nbond v -> spring\n"
      "output x = state(spring)\noutput a = der(mass) / m\n");
  const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
  using C = std::complex<double>;
  // Particular solution: Re(X1 e^{i w1 t}) with F1 sin = Re(−i F1 e^{i w1 t}), and F2 cos.
  const C X1 = C(0.0, -F1) / C(k - m * w1 * w1, c * w1), X2 = F2 / C(k - m * w2 * w2, c * w2);
  auto xp = [&](double t) {
    return (X1 * std::polar(1.0, w1 * t)).real() + (X2 * std::polar(1.0, w2 * t)).real();
  };
  auto vp = [&](double t) {
    return (C(0.0, w1) * X1 * std::polar(1.0, w1 * t)).real() +
           (C(0.0, w2) * X2 * std::polar(1.0, w2 * t)).real();
  };
  const double w0 = std::sqrt(k / m), zeta = c / (2 * std::sqrt(k * m)),
               wd = w0 * std::sqrt(1 - zeta * zeta);
  const double a = -xp(t0), b = (-vp(t0) + zeta * w0 * a) / wd;
  auto x = [&](double t) {
    const double s = t - t0;
    return xp(t) + std::exp(-zeta * w0 * s) * (a * std::cos(wd * s) + b * std::sin(wd * s));
  };
  for (const int rows : {7, 64, 3001}) {
    CAPTURE(rows);
    SimulationOptions o;
    o.t_start = t0;
    o.dt = 0.005;
    o.t_end = t0 + o.dt * (rows - 1);
    o.columns = {"x", "a"};
    const SimulationResult r = simulate_exact_linear(p.system, in, o);
    REQUIRE(r.time.size() == static_cast<std::size_t>(rows));
    double worst = 0.0, worst_a = 0.0;
    for (std::size_t i = 0; i < r.time.size(); ++i) {
      const double t = r.time[i];
      // m a = F(t) − c v − k x, with v from the closed form's derivative.
      const double s = t - t0, decay = std::exp(-zeta * w0 * s);
      const double v = vp(t) + decay * (-zeta * w0 * (a * std::cos(wd * s) + b * std::sin(wd * s)) +
                                        wd * (-a * std::sin(wd * s) + b * std::cos(wd * s)));
      const double force = F1 * std::sin(w1 * t) + F2 * std::cos(w2 * t);
      worst = std::max(worst, std::abs(r.columns[0][i] - x(t)));
      worst_a = std::max(worst_a, std::abs(r.columns[1][i] - (force - c * v - k * x(t)) / m));
    }
    MESSAGE(rows << " rows: largest error in x " << worst << " m, in a " << worst_a << " m/s²");
    CHECK(worst < 1e-14);
    CHECK(worst_a < 1e-12);
  }
}

TEST_CASE("Exact linear: the sparse method against the dense one on random networks") {
  // Random stable networks of 8 to 60 masses (23 to 240 states), a constant and harmonic force,
  // a random initial state, every output and state recorded: the two methods agree to 1e-9 of
  // each column's largest value (measured: below 1e-12).
  std::mt19937 rng(14);
  double worst = 0.0;
  for (int trial = 0; trial < 12; ++trial) {
    const int masses = 8 + static_cast<int>(rng() % 53), extra = static_cast<int>(rng() % 6);
    CAPTURE(trial);
    const test::ParsedModel p =
        test::parse_and_derive(exact_linear::random_network(rng, masses, extra));
    const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
    SimulationOptions o;
    o.t_end = 2.0;
    o.dt = 2e-3;
    std::normal_distribution<double> x0(0.0, 1e-3);
    for (std::size_t i = 0; i < p.system.states().size(); ++i) o.x0.push_back(x0(rng));
    o.exact_method = ExactMethod::kDense;
    const SimulationResult dense = simulate_exact_linear(p.system, in, o);
    o.exact_method = ExactMethod::kSparse;
    const SimulationResult sparse = simulate_exact_linear(p.system, in, o);
    REQUIRE(dense.ok);
    REQUIRE(sparse.ok);
    CHECK(dense.statistics.exact_method == ExactMethod::kDense);
    CHECK(sparse.statistics.exact_method == ExactMethod::kSparse);
    CHECK(sparse.statistics.exact_stored > 0);
    CHECK(sparse.statistics.exact_dropped < 1e-14);
    const double d = exact_linear::relative_difference(sparse, dense);
    CHECK(d < 1e-9);
    worst = std::max(worst, d);
  }
  MESSAGE("random networks: sparse against dense, largest relative difference " << worst);
}

TEST_CASE("Exact linear: the benchmark chain, sparse against dense, and past the dense limit") {
  // 100 cells (199 states), the ten velocities over 2 s at 1 ms: sparse within 1e-9 of dense.
  {
    const test::ParsedModel p = test::parse_and_derive(exact_linear::chain_text(100));
    const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
    SimulationOptions o;
    o.t_end = 2.0;
    o.exact_method = ExactMethod::kDense;
    const SimulationResult dense = simulate_exact_linear(p.system, in, o);
    o.exact_method = ExactMethod::kAuto;  // 199 states: sparse, by itself
    const SimulationResult sparse = simulate_exact_linear(p.system, in, o);
    CHECK(sparse.statistics.exact_method == ExactMethod::kSparse);
    const double d = exact_linear::relative_difference(sparse, dense);
    MESSAGE("chain of 100 cells: sparse against dense, largest relative difference "
            << d << "; step matrix " << sparse.statistics.exact_stored << " entries (dense "
            << (10 + 199) * 199 << ")");
    CHECK(d < 1e-9);
    // With a step of 1 s, e^{A dt} fills: under kAuto the dense method runs.
    o.dt = 1.0;
    CHECK(simulate_exact_linear(p.system, in, o).statistics.exact_method == ExactMethod::kDense);
  }
  // 300 cells (599 states): past the dense method's 400, which refuses; the sparse one runs, and
  // the chain being free, the sum of its momenta is the impulse of the unit force, t.
  {
    const test::ParsedModel p = test::parse_and_derive(exact_linear::chain_text(300));
    const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
    SimulationOptions o;
    o.t_end = 1.0;
    o.exact_method = ExactMethod::kDense;
    CHECK_THROWS_WITH_AS((void)simulate_exact_linear(p.system, in, o),
                         doctest::Contains("599 states, more than the 400"), Error);
    o.exact_method = ExactMethod::kAuto;
    for (int i = 1; i <= 300; ++i) o.columns.push_back("p_m" + std::to_string(i));
    const SimulationResult r = simulate_exact_linear(p.system, in, o);
    REQUIRE(r.ok);
    CHECK(r.statistics.exact_method == ExactMethod::kSparse);
    double worst = 0.0;
    for (std::size_t k = 0; k < r.time.size(); ++k) {
      double sum = 0.0;
      for (const auto& c : r.columns) sum += c[k];
      worst = std::max(worst, std::abs(sum - r.time[k]));
    }
    MESSAGE("chain of 300 cells: sum of momenta against t, largest error " << worst << " N s");
    CHECK(worst < 1e-11);
  }
}

TEST_CASE("Exact linear: the fill of e^{A dt} decided by a bound on its band, or by forming it") {
  // Whether the sparse e^{A dt} fills (stores more than n²/4 entries) is decided without forming
  // it where a bound from A's band and norm shows that it cannot; the bound must hold, and the
  // decision be the exponential's: on the chain at 70 cells (139 states: 24 % stored at 1 ms,
  // close to the quarter) to 1000, and on six random networks.
  struct Case {
    std::string text;
    double dt;
  };
  std::vector<Case> cases;
  for (const auto& [cells, dt] : {std::pair{70, 1e-3},
                                  {70, 1e-2},
                                  {100, 1e-4},
                                  {100, 1e-3},
                                  {100, 1e-1},
                                  {300, 1e-3},
                                  {1000, 1e-3}})
    cases.push_back({exact_linear::chain_text(cells), dt});
  std::mt19937 rng(41);
  for (int trial = 0; trial < 6; ++trial) {
    const int masses = 8 + static_cast<int>(rng() % 53), extra = static_cast<int>(rng() % 6);
    cases.push_back({exact_linear::random_network(rng, masses, extra), 2e-3});
  }
  int decided_by_bound = 0;
  for (const Case& c : cases) {
    const test::ParsedModel p = test::parse_and_derive(c.text);
    const detail::InnerForm form = detail::inner_form(p.system.linear().A_sparse);
    const auto n = static_cast<double>(p.system.states().size());
    CAPTURE(n);
    CAPTURE(c.dt);
    const detail::SparseStep step =
        detail::sparse_propagator(form.a, form.d, Eigen::MatrixXd(form.a.rows(), 0), c.dt);
    const auto stored = static_cast<double>(detail::stretches_of(step.phi).stored());
    const double bound = detail::stored_bound(form, c.dt);
    MESSAGE(n << " states at dt " << c.dt << ": e^{A dt} stores " << stored << ", bound " << bound
              << ", n^2/4 " << n * n / 4);
    CHECK(bound >= stored);
    CHECK(bound <= n * n);
    const bool formed = detail::sparse_fills_formed(form, c.dt);
    CHECK(formed == (4.0 * stored > n * n));
    CHECK(detail::sparse_fills(form, c.dt) == formed);
    if (4.0 * bound <= n * n) ++decided_by_bound;
  }
  // The 300- and 1000-cell chains at 1 ms at least (the bound is 73 entries a row there).
  CHECK(decided_by_bound >= 2);
}

TEST_CASE(
    "Exact linear: an undamped chain forced at a natural frequency is refused by both methods") {
  // 70 cells without dampers: free–free, ω_j = 2 √(k/m) sin(jπ/(2·70)); forced at ω_1 there is
  // no bounded particular solution, and neither method may give a number.
  std::string text = exact_linear::chain_text(70);
  for (const auto& [from, to] :
       {std::pair<std::string, std::string>{"param c = 10 [N*s/m]", "param c = 0 [N*s/m]"},
        {"input force = step(t)", "input force = sin(200.0 * sin(pi / 140) * t)"}}) {
    const auto at = text.find(from);
    REQUIRE(at != std::string::npos);
    text.replace(at, from.size(), to);
  }
  const test::ParsedModel p = test::parse_and_derive(text);
  REQUIRE(p.system.states().size() == 139);
  const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
  for (const ExactMethod method : {ExactMethod::kDense, ExactMethod::kSparse}) {
    CAPTURE(std::string(to_string(method)));
    SimulationOptions o;
    o.t_end = 0.1;
    o.exact_method = method;
    CHECK_THROWS_WITH_AS((void)simulate_exact_linear(p.system, in, o),
                         doctest::Contains("iω I − A is singular"), Error);
  }
  // 1e-6 off the mode the response is large but bounded: both methods run, and agree to 1e-6 of
  // the columns' size (the solve's condition is about 1e6 there, times the 1e-13 to which the
  // methods agree elsewhere; measured 4.5e-8). Over 2 s, so that the
  // far masses move (the wave crosses the chain in 0.7 s): before it, their values are the
  // rounding of a particular solution and a free part that cancel.
  std::vector<HarmonicSignal> off = in;
  for (double& w : off[0].omega) w *= 1.0 + 1e-6;
  SimulationOptions o;
  o.t_end = 2.0;
  o.exact_method = ExactMethod::kDense;
  const SimulationResult dense = simulate_exact_linear(p.system, off, o);
  o.exact_method = ExactMethod::kSparse;
  const SimulationResult sparse = simulate_exact_linear(p.system, off, o);
  const double d = exact_linear::relative_difference(sparse, dense);
  MESSAGE("undamped chain 1e-6 off its mode: sparse against dense " << d);
  CHECK(d < 1e-6);
}

TEST_CASE("Exact linear: a critically damped oscillator (a Jordan block) against its closed form") {
  // m = 1, k = 4, c = 4: ζ = 1, A has the double eigenvalue −2 with one eigenvector. From
  // x(0) = 0.3 at rest, with a force of 2 switched on at τ = 0.5037 s (between output times):
  // x = 0.3 (1 + 2t) e^{−2t} + [t ≥ τ] (2/4) (1 − (1 + 2(t − τ)) e^{−2(t − τ)}).
  const test::ParsedModel p = test::parse_and_derive(
      "bondgraph 1\ninput force = 2 * step(t - 0.5037)\nSe F = force\n1 v\nI mass = 1\n"
      "R damper = 4\nC spring = 1/4\nbond F -> v\nbond v -> mass\nbond v -> damper\n"
      "bond v -> spring\ninit spring = 0.3\noutput x = state(spring)\n");
  const std::vector<HarmonicSignal> in = exact_linear::harmonic_or_fail(p);
  const double tau = 0.5037;
  auto exact = [&](double t) {
    double x = 0.3 * (1 + 2 * t) * std::exp(-2 * t);
    if (t >= tau) x += 0.5 * (1 - (1 + 2 * (t - tau)) * std::exp(-2 * (t - tau)));
    return x;
  };
  for (const ExactMethod method : {ExactMethod::kDense, ExactMethod::kSparse}) {
    CAPTURE(std::string(to_string(method)));
    SimulationOptions o;
    o.t_end = 6.0;
    o.dt = 0.01;
    o.columns = {"x"};
    o.x0 = initial_state(p.model, p.system);
    o.exact_method = method;
    const SimulationResult r = simulate_exact_linear(p.system, in, o);
    REQUIRE(r.ok);
    CHECK(r.statistics.exact_method == method);
    double worst = 0.0;
    for (std::size_t k = 0; k < r.time.size(); ++k)
      worst = std::max(worst, std::abs(r.columns[0][k] - exact(r.time[k])));
    MESSAGE("critically damped (" << std::string(to_string(method)) << "): largest error " << worst
                                  << " m");
    CHECK(worst < 1e-13);
  }
  CHECK(std::string(to_string(ExactMethod::kAuto)) == "auto");
}
