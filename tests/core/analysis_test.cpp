#include "bondgraph/analysis.hpp"

#include <cmath>
#include <complex>
#include <functional>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "bondgraph/examples.hpp"
#include "bondgraph/parser.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

using Complex = std::complex<double>;
using bondgraph::test::kPi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;

struct Derived {
  Model model;
  EquationSystem system;
  [[nodiscard]] const LinearModel& linear() const { return system.linear(); }
  [[nodiscard]] std::size_t state_index(const std::string& name) const {
    for (std::size_t i = 0; i < system.states().size(); ++i) {
      if (system.states()[i].name == name) return i;
    }
    FAIL("no state " << name);
    return 0;
  }
};

// parse_model → assign_causality → derive_equations with the model's outputs.
Derived derive_text(const std::string& text,
                    std::size_t dense_limit = DerivationOptions{}.dense_limit) {
  DerivationOptions d;
  d.dense_limit = dense_limit;
  test::ParsedModel p = test::parse_and_derive(text, d);
  return {std::move(p.model), std::move(p.system)};
}

// Mass–spring–damper m ẍ + c ẋ + k x = F; outputs x, v, a.
std::string msd_text(double m, double k, double c) {
  return "bondgraph 1\nparam m = " + std::to_string(m) + "\nparam k = " + std::to_string(k) +
         "\nparam c = " + std::to_string(c) +
         "\nSe F = u\n1 v\nI mass = m\nC spring = 1 / k\nR damper = c\n"
         "bond F -> v -> mass\nbond v -> spring\nbond v -> damper\n"
         "output x = state(spring)\noutput vel = flow(mass)\noutput acc = der(mass) / m\n";
}

// Closed forms of the mass–spring–damper: H_x = 1/(k − mω² + jcω), H_v = jω H_x, H_a = −ω² H_x.
struct Msd {
  double m, k, c;
  [[nodiscard]] Complex hx(double f) const {
    const double w = kTwoPi * f;
    return 1.0 / Complex(k - m * w * w, c * w);
  }
  [[nodiscard]] Complex h(std::size_t output, double f) const {
    const double w = kTwoPi * f;
    const Complex jw(0.0, w);
    return output == 0 ? hx(f) : output == 1 ? jw * hx(f) : jw * jw * hx(f);
  }
};

double rel_err(Complex got, Complex exact) {
  return std::abs(got - exact) / std::abs(exact);
}

// Composite Simpson on n (even) panels over [a, b].
double simpson(const std::function<double(double)>& g, double a, double b, int n) {
  const double h = (b - a) / n;
  double sum = g(a) + g(b);
  for (int i = 1; i < n; ++i) sum += g(a + i * h) * (i % 2 == 1 ? 4.0 : 2.0);
  return sum * h / 3.0;
}

OutputRequest request(const std::string& name, OutputRequest::Kind kind,
                      const std::string& target) {
  OutputRequest r;
  r.name = name;
  r.kind = kind;
  r.target = target;
  return r;
}

}  // namespace

TEST_SUITE("analysis") {
  // ---------------------------------------------------------------------------------------------
  // 1. Modes

  TEST_CASE(
      "modal_analysis: underdamped mass-spring-damper has omega_n = sqrt(k/m), zeta = c/(2 "
      "sqrt(km)) (rel 1e-10)") {
    const double m = 2, k = 800, c = 8;
    const Derived d = derive_text(msd_text(m, k, c));
    const ModalAnalysis r = modal_analysis(d.linear());
    REQUIRE(r.modes.size() == 1);
    CHECK(r.zero_modes.empty());
    const Mode& mode = r.modes[0];
    const double wn = std::sqrt(k / m), zeta = c / (2.0 * std::sqrt(k * m)),
                 wd = wn * std::sqrt(1 - zeta * zeta);
    CHECK(mode.oscillatory);
    CHECK(mode.natural_frequency_hz * kTwoPi == doctest::Approx(wn).epsilon(1e-10));
    CHECK(mode.damping_ratio == doctest::Approx(zeta).epsilon(1e-10));
    CHECK(mode.damped_frequency_hz * kTwoPi == doctest::Approx(wd).epsilon(1e-10));
    CHECK(rel_err(mode.eigenvalue, Complex(-zeta * wn, wd)) <
          1e-10);  // the upper member of the pair
    // The eigenvector: A v = λ v, scaled so its largest component (the momentum: |q/p| = 1/(m ωn))
    // is 1.
    const Eigen::MatrixXcd a = d.linear().A.cast<Complex>();
    CHECK((a * mode.vector - mode.eigenvalue * mode.vector).norm() < 1e-10 * a.norm());
    CHECK(mode.dominant_state == d.state_index("p_mass"));
    CHECK(std::abs(mode.vector(static_cast<Eigen::Index>(mode.dominant_state)) - 1.0) < 1e-14);
    CHECK(mode.vector.cwiseAbs().maxCoeff() == doctest::Approx(1.0).epsilon(1e-14));
  }

  TEST_CASE(
      "modal_analysis: overdamped mass-spring-damper gives the two real roots of m s^2 + c s + k "
      "(rel 1e-10)") {
    const double m = 2, k = 800, c = 200;  // ζ = 2.5
    const Derived d = derive_text(msd_text(m, k, c));
    const ModalAnalysis r = modal_analysis(d.linear());
    REQUIRE(r.modes.size() == 2);
    CHECK(r.zero_modes.empty());
    // s = (−c ± √(c² − 4mk)) / 2m; the small root from the product of the roots, without
    // cancellation.
    const double disc = std::sqrt(c * c - 4 * m * k);
    const double big = (-c - disc) / (2 * m);
    const double small = (k / m) / big;
    // By natural frequency: the slow root first.
    CHECK(r.modes[0].eigenvalue.real() == doctest::Approx(small).epsilon(1e-10));
    CHECK(r.modes[1].eigenvalue.real() == doctest::Approx(big).epsilon(1e-10));
    for (const Mode& mode : r.modes) {
      CHECK_FALSE(mode.oscillatory);
      CHECK(mode.eigenvalue.imag() == 0.0);
      CHECK(mode.damped_frequency_hz == 0.0);
      CHECK(mode.damping_ratio == doctest::Approx(1.0).epsilon(1e-14));
      CHECK(mode.natural_frequency_hz * kTwoPi ==
            doctest::Approx(-mode.eigenvalue.real()).epsilon(1e-14));
    }
  }

  TEST_CASE("modal_analysis: a free mass has a zero mode, listed in zero_modes") {
    SUBCASE("a lone mass: A = [0]") {
      const Derived d =
          derive_text("bondgraph 1\nparam m = 3\nSe F = u\n1 v\nI mass = m\nbond F -> v -> mass\n");
      const ModalAnalysis r = modal_analysis(d.linear());
      CHECK(r.modes.empty());
      REQUIRE(r.zero_modes.size() == 1);
      CHECK(r.zero_modes[0].eigenvalue == Complex(0.0, 0.0));
      CHECK(r.zero_modes[0].natural_frequency_hz == 0.0);
      CHECK(std::abs(r.zero_modes[0].vector(0) - 1.0) < 1e-15);
    }
    SUBCASE(
        "two masses on a spring, free-free: a rigid-body mode and omega^2 = k (m1 + m2) / (m1 "
        "m2)") {
      const double m1 = 2, m2 = 3, k = 600;
      const Derived d = derive_text(
          "bondgraph 1\nparam m1 = 2\nparam m2 = 3\nparam k = 600\n"
          "Se F = u\n1 v1\nI mass1 = m1\n0 s\nC spring = 1 / k\n1 v2\nI mass2 = m2\n"
          "bond F -> v1 -> mass1\nbond v1 -> s -> spring\nbond s -> v2 -> mass2\n");
      REQUIRE(d.system.states().size() == 3);
      const ModalAnalysis r = modal_analysis(d.linear());
      REQUIRE(r.zero_modes.size() == 1);
      REQUIRE(r.modes.size() == 1);
      const double w = std::sqrt(k * (m1 + m2) / (m1 * m2));
      CHECK(r.modes[0].oscillatory);
      CHECK(r.modes[0].natural_frequency_hz * kTwoPi == doctest::Approx(w).epsilon(1e-10));
      CHECK(std::abs(r.modes[0].damping_ratio) < 1e-12);
      // Rigid-body motion: both masses at one velocity (p1/m1 = p2/m2), the spring unstretched.
      const Mode& z = r.zero_modes[0];
      CHECK(z.eigenvalue == Complex(0.0, 0.0));
      CHECK(z.dominant_state == d.state_index("p_mass2"));
      CHECK(std::abs(z.vector(static_cast<Eigen::Index>(d.state_index("p_mass1"))) - m1 / m2) <
            1e-10);
      CHECK(std::abs(z.vector(static_cast<Eigen::Index>(d.state_index("q_spring")))) < 1e-10);
    }
  }

  TEST_CASE("modal_analysis: modes are sorted by natural frequency") {
    // Two decoupled oscillators in one graph, the stiffer one first in the file:
    // a: ωn = 100 rad/s, ζ = 0.01; b: ωn = 10 rad/s, ζ = 0.01.
    const Derived d = derive_text(
        "bondgraph 1\n"
        "Se Fa = ua\n1 va\nI mass_a = 1\nC spring_a = 1 / 10000\nR damper_a = 2\n"
        "bond Fa -> va -> mass_a\nbond va -> spring_a\nbond va -> damper_a\n"
        "Se Fb = ub\n1 vb\nI mass_b = 4\nC spring_b = 1 / 400\nR damper_b = 0.8\n"
        "bond Fb -> vb -> mass_b\nbond vb -> spring_b\nbond vb -> damper_b\n");
    const ModalAnalysis r = modal_analysis(d.linear());
    REQUIRE(r.modes.size() == 2);
    CHECK(r.modes[0].natural_frequency_hz * kTwoPi == doctest::Approx(10.0).epsilon(1e-10));
    CHECK(r.modes[1].natural_frequency_hz * kTwoPi == doctest::Approx(100.0).epsilon(1e-10));
    CHECK(r.modes[0].damping_ratio == doctest::Approx(0.01).epsilon(1e-10));
    CHECK(r.modes[1].damping_ratio == doctest::Approx(0.01).epsilon(1e-10));
    CHECK(r.modes[0].dominant_state == d.state_index("p_mass_b"));
    CHECK(r.modes[1].dominant_state == d.state_index("p_mass_a"));
    // Decoupled: the slow mode does not move oscillator a at all.
    CHECK(std::abs(r.modes[0].vector(static_cast<Eigen::Index>(d.state_index("p_mass_a")))) <
          1e-12);
    CHECK(std::abs(r.modes[0].vector(static_cast<Eigen::Index>(d.state_index("q_spring_a")))) <
          1e-12);
  }

  TEST_CASE("modal_analysis: storage_weights make dominant_state an energy comparison") {
    // Overdamped m = 2, k = 800, c = 200: eigenvector (p, q) with q = p/(m λ). Unweighted, the
    // momentum is the larger component in both modes; by energy (p²/m against k q², ratio k/(m λ²))
    // the slow mode (λ ≈ −4.17: ratio 23) lives in the spring and the fast one (λ ≈ −95.8: ratio
    // 0.04) in the mass.
    const Derived d = derive_text(msd_text(2, 800, 200));
    const Eigen::VectorXd w = storage_weights(d.system);
    REQUIRE(w.size() == 2);
    CHECK(w(static_cast<Eigen::Index>(d.state_index("p_mass"))) ==
          doctest::Approx(1.0 / 2.0).epsilon(1e-12));
    CHECK(w(static_cast<Eigen::Index>(d.state_index("q_spring"))) ==
          doctest::Approx(800.0).epsilon(1e-12));
    const ModalAnalysis plain = modal_analysis(d.linear());
    ModalOptions o;
    o.state_weights = w;
    const ModalAnalysis weighted = modal_analysis(d.linear(), o);
    REQUIRE(plain.modes.size() == 2);
    REQUIRE(weighted.modes.size() == 2);
    CHECK(plain.modes[0].dominant_state == d.state_index("p_mass"));
    CHECK(plain.modes[1].dominant_state == d.state_index("p_mass"));
    CHECK(weighted.modes[0].dominant_state == d.state_index("q_spring"));
    CHECK(weighted.modes[1].dominant_state == d.state_index("p_mass"));
  }

  // ---------------------------------------------------------------------------------------------
  // 2. Frequency response

  TEST_CASE(
      "FrequencyResponse: mass-spring-damper under a force matches 1/(k - m w^2 + j c w) (rel "
      "1e-10)") {
    const Msd msd{2, 800, 8};
    const Derived d = derive_text(msd_text(msd.m, msd.k, msd.c));
    const FrequencyResponse fr(d.linear());
    REQUIRE(fr.outputs() == 3);
    REQUIRE(fr.inputs() == 1);
    const double fn = std::sqrt(msd.k / msd.m) / kTwoPi;
    for (const double f : {0.0, 0.01, 0.5, 2.0, fn, 1.05 * fn, 10.0, 100.0, 1e4}) {
      const Eigen::VectorXcd y = fr.response(f, Eigen::VectorXcd::Ones(1));
      for (std::size_t i = 0; i < 3; ++i) {
        if (f == 0.0 && i > 0) {  // v and a vanish at f = 0
          CHECK(std::abs(y(static_cast<Eigen::Index>(i))) < 1e-15);
          continue;
        }
        INFO("f = ", f, " Hz, output ", i, ": got ", y(static_cast<Eigen::Index>(i)), ", exact ",
             msd.h(i, f));
        CHECK(rel_err(y(static_cast<Eigen::Index>(i)), msd.h(i, f)) < 1e-10);
      }
      // A complex input phasor scales the response linearly.
      const Complex w(0.3, -1.7);
      const Eigen::VectorXcd yw = fr.response(f, Eigen::VectorXcd::Constant(1, w));
      CHECK((yw - w * y).norm() <= 1e-12 * std::abs(w) * y.norm());
    }
    // A phasor of the wrong size is an error.
    CHECK_THROWS_AS((void)fr.response(1.0, Eigen::VectorXcd::Ones(2)), Error);
  }

  TEST_CASE("FrequencyResponse: matrix() equals response() to unit phasors") {
    // Two force sources on the same mass: both columns equal the single-input response.
    const Msd msd{2, 800, 8};
    const Derived d = derive_text(
        "bondgraph 1\nparam m = 2\nparam k = 800\nparam c = 8\n"
        "Se F1 = u1\nSe F2 = u2\n1 v\nI mass = m\nC spring = 1 / k\nR damper = c\n"
        "bond F1 -> v -> mass\nbond F2 -> v\nbond v -> spring\nbond v -> damper\n"
        "output x = state(spring)\noutput vel = flow(mass)\noutput acc = der(mass) / m\n");
    const FrequencyResponse fr(d.linear());
    REQUIRE(fr.inputs() == 2);
    for (const double f : {0.1, 3.0, 30.0}) {
      const Eigen::MatrixXcd h = fr.matrix(f);
      REQUIRE(h.rows() == 3);
      REQUIRE(h.cols() == 2);
      for (Eigen::Index j = 0; j < 2; ++j) {
        const Eigen::VectorXcd col = fr.response(f, Eigen::VectorXcd::Unit(2, j));
        CHECK((h.col(j) - col).norm() == 0.0);
        for (std::size_t i = 0; i < 3; ++i)
          CHECK(rel_err(h(static_cast<Eigen::Index>(i), j), msd.h(i, f)) < 1e-10);
      }
      Eigen::VectorXcd w(2);
      w << Complex(1.0, 2.0), Complex(-0.5, 0.25);
      CHECK((fr.response(f, w) - h * w).norm() <= 1e-12 * (h * w).norm());
    }
  }

  TEST_CASE("FrequencyResponse: input rates (F, G nonzero) from derivative causality (rel 1e-10)") {
    SUBCASE("a velocity source on a mass and a damper: force = (c + j w m) v, only D and G") {
      const double m = 4, c = 0.5;
      const Derived d = derive_text(
          "bondgraph 1\nparam m = 4\nparam c = 0.5\n"
          "Sf drive = v\n1 j\nI mass = m\nR damper = c\n"
          "bond d: drive -> j\nbond j -> mass\nbond j -> damper\noutput force = effort(d)\noutput "
          "vm = flow(mass)\n");
      const LinearModel& l = d.linear();
      REQUIRE(d.system.states().empty());
      REQUIRE(l.has_input_derivatives());
      CHECK(l.G_sparse.nonZeros() != 0);
      const FrequencyResponse fr(l);
      // The eliminated mass's momentum is appended as an output (docs/tutorial.md): p = m v.
      REQUIRE(fr.outputs() == 3);
      CHECK(d.system.outputs()[2].name == "p_mass");
      for (const double f : {0.0, 0.2, 1.0, 50.0}) {
        const Eigen::VectorXcd y = fr.response(f, Eigen::VectorXcd::Ones(1));
        const Complex jw(0.0, kTwoPi * f);
        CHECK(rel_err(y(0), c + jw * m) < 1e-10);
        CHECK(rel_err(y(1), 1.0) < 1e-14);
        CHECK(rel_err(y(2), m) < 1e-14);
      }
    }
    SUBCASE(
        "a velocity source on two masses in series: the state equation needs the source's rate (F "
        "!= 0)") {
      // v = v1 + v2, one force F through both: F = (j w m1 + c) V1 = j w m2 V2, so
      // F = V / (1/(j w m1 + c) + 1/(j w m2)); mass1 is in derivative causality.
      const double m1 = 3, m2 = 5, c = 7;
      const Derived d = derive_text(
          "bondgraph 1\nparam m1 = 3\nparam m2 = 5\nparam c = 7\n"
          "Sf drive = v\n0 n\nI mass2 = m2\n1 j\nI mass1 = m1\nR damper = c\n"
          "bond d: drive -> n\nbond n -> mass2\nbond n -> j\nbond j -> mass1\nbond j -> damper\n"
          "output force = effort(d)\noutput v1 = flow(mass1)\noutput v2 = flow(mass2)\n");
      const LinearModel& l = d.linear();
      REQUIRE(d.system.states().size() == 1);
      CHECK(l.F_sparse.nonZeros() != 0);
      CHECK(l.G_sparse.nonZeros() != 0);
      const FrequencyResponse fr(l);
      REQUIRE(fr.outputs() == 4);  // + the eliminated p_mass1
      for (const double f : {0.05, 0.3, 1.0, 10.0, 1e3}) {
        const Complex jw(0.0, kTwoPi * f);
        const Complex z1 = jw * m1 + c, z2 = jw * m2;
        const Complex force = 1.0 / (1.0 / z1 + 1.0 / z2);
        const Eigen::VectorXcd y = fr.response(f, Eigen::VectorXcd::Ones(1));
        INFO("f = ", f);
        CHECK(rel_err(y(0), force) < 1e-10);
        CHECK(rel_err(y(1), force / z1) < 1e-10);
        CHECK(rel_err(y(2), force / z2) < 1e-10);
        CHECK(rel_err(y(3), m1 * force / z1) < 1e-10);
      }
    }
  }

  TEST_CASE("FrequencyResponse: exactly at an eigenvalue (undamped, f = f_n) is an Error") {
    // m = 1, k = 4π²: ωn = 2π, f_n = 1 Hz.
    const Derived d = derive_text(
        "bondgraph 1\nparam k = 4 * pi^2\nSe F = u\n1 v\nI mass = 1\nC spring = 1 / k\n"
        "bond F -> v -> mass\nbond v -> spring\noutput x = state(spring)\n");
    const FrequencyResponse fr(d.linear());
    CHECK_THROWS_AS((void)fr.response(1.0, Eigen::VectorXcd::Ones(1)), Error);
    CHECK_THROWS_AS((void)fr.matrix(1.0), Error);
    // Off the eigenvalue it is the closed form 1/(k − ω²).
    const Msd msd{1, 4 * kPi * kPi, 0};
    for (const double f : {0.999, 1.001, 2.0}) {
      CHECK(rel_err(fr.response(f, Eigen::VectorXcd::Ones(1))(0), msd.hx(f)) < 1e-10);
    }
  }

  // ---------------------------------------------------------------------------------------------
  // 3. Random response

  TEST_CASE("random_response: mass-spring-damper under white force matches q/(2kc) and q/(2mc)") {
    // One-sided PSD G0 of the force over f ≥ 0 ⇔ two-sided intensity q = G0/2 (E[F(t)F(t+τ)] = q
    // δ(τ)): σ² = ∫₀^∞ |H(j2πf)|² G0 df = (G0/2) ∫_−∞^∞ |H|² df = q ∫ |H(jω)|² dω/2π, which for m ẍ
    // + c ẋ + k x = F gives σ²(x) = q/(2kc), σ²(v) = q/(2mc).
    const Msd msd{2, 800, 8};
    const double g0 = 3.0, q = g0 / 2.0;
    const Derived d = derive_text(msd_text(msd.m, msd.k, msd.c));
    SpectralOptions o;
    o.f_min = 1e-4;
    o.f_max = 1e4;
    o.psd_frequencies = {0.5, 3.0, std::sqrt(msd.k / msd.m) / kTwoPi, 20.0};
    const SpectralResult r = random_response(
        d.linear(), {ExcitationChannel{}}, [&](double) { return g0; }, o);
    REQUIRE(r.rms.size() == 3);
    const double var_x = q / (2 * msd.k * msd.c), var_v = q / (2 * msd.m * msd.c);
    // Truncation of the band: below f_min |H_x|² ≈ 1/k², missing G0 f_min/k² (relative 4 c f_min/k
    // = 4e-6 of σ²(x)); above f_max |H_v|² ≈ 1/(m ω)², missing G0/(4π² m² f_max) (relative 4.1e-5
    // of σ²(v)). The other two tails are below 1e-11. So: within 1e-4 uncorrected, and within 1e-6
    // once the two leading tails are taken off (what remains is the quadrature's 1e-7).
    const double tail_x = g0 * o.f_min / (msd.k * msd.k);
    const double tail_v = g0 / (4 * kPi * kPi * msd.m * msd.m * o.f_max);
    CHECK(tail_x / var_x == doctest::Approx(4e-6).epsilon(1e-3));
    CHECK(tail_v / var_v == doctest::Approx(4.05e-5).epsilon(1e-2));
    CHECK(r.rms[0] * r.rms[0] == doctest::Approx(var_x).epsilon(1e-4));
    CHECK(r.rms[1] * r.rms[1] == doctest::Approx(var_v).epsilon(1e-4));
    CHECK(r.rms[0] * r.rms[0] == doctest::Approx(var_x - tail_x).epsilon(1e-6));
    CHECK(r.rms[1] * r.rms[1] == doctest::Approx(var_v - tail_v).epsilon(1e-6));
    CHECK(r.estimated_relative_error <= o.relative_tolerance);
    CHECK(r.intervals > 0);
    // The PSDs at the requested points: |H|² G0 (rel 1e-10).
    REQUIRE(r.psd.size() == 3);
    for (std::size_t i = 0; i < 3; ++i) {
      REQUIRE(r.psd[i].size() == o.psd_frequencies.size());
      for (std::size_t k = 0; k < o.psd_frequencies.size(); ++k) {
        const double f = o.psd_frequencies[k];
        CHECK(r.psd[i][k] == doctest::Approx(std::norm(msd.h(i, f)) * g0).epsilon(1e-10));
      }
    }
    // Without psd_frequencies, no PSDs.
    o.psd_frequencies.clear();
    CHECK(random_response(
              d.linear(), {ExcitationChannel{}}, [&](double) { return g0; }, o)
              .psd.empty());
  }

  TEST_CASE(
      "random_response: two delayed channels weight |H|^2 by 2 + 2 cos(w tau) (Simpson, rel "
      "1e-5)") {
    const Msd msd{2, 800, 8};
    const double g0 = 0.7, tau = 0.07, f_min = 0.01, f_max = 50.0;
    const Derived d = derive_text(msd_text(msd.m, msd.k, msd.c));
    SpectralOptions o;
    o.f_min = f_min;
    o.f_max = f_max;
    std::vector<ExcitationChannel> channels(2);
    channels[1].delay = tau;
    const SpectralResult r = random_response(
        d.linear(), channels, [&](double) { return g0; }, o);
    REQUIRE(r.rms.size() == 3);
    for (std::size_t i = 0; i < 3; ++i) {
      const double exact = simpson(
          [&](double f) {
            return std::norm(msd.h(i, f)) * (2.0 + 2.0 * std::cos(kTwoPi * f * tau)) * g0;
          },
          f_min, f_max, 400000);
      INFO("output ", i);
      CHECK(r.rms[i] * r.rms[i] == doctest::Approx(exact).epsilon(1e-5));
    }
    // The delays matter: one undelayed channel with gain 2 gives 4 |H|², not 2 + 2 cos ωτ.
    std::vector<ExcitationChannel> doubled(1);
    doubled[0].gain = 2.0;
    const SpectralResult r2 = random_response(
        d.linear(), doubled, [&](double) { return g0; }, o);
    const double exact_x =
        simpson([&](double f) { return 4.0 * std::norm(msd.hx(f)) * g0; }, f_min, f_max, 400000);
    CHECK(r2.rms[0] * r2.rms[0] == doctest::Approx(exact_x).epsilon(1e-5));
    CHECK(std::abs(r2.rms[0] - r.rms[0]) > 1e-3 * r2.rms[0]);
  }

  TEST_CASE(
      "random_response: a rate channel weights by (gain w)^2, a weighting by |W|^2 (Simpson, rel "
      "1e-5)") {
    const Msd msd{2, 800, 8};
    const double f_min = 0.01, f_max = 50.0;
    const auto psd = [](double f) { return 0.4 / (1.0 + (f / 5.0) * (f / 5.0)); };
    const Derived d = derive_text(msd_text(msd.m, msd.k, msd.c));
    SpectralOptions o;
    o.f_min = f_min;
    o.f_max = f_max;
    SUBCASE("derivative = 1, gain 0.5") {
      std::vector<ExcitationChannel> channels(1);
      channels[0].derivative = 1;
      channels[0].gain = 0.5;
      const SpectralResult r = random_response(d.linear(), channels, psd, o);
      for (std::size_t i = 0; i < 3; ++i) {
        const double exact = simpson(
            [&](double f) {
              const double w = kTwoPi * f;
              return 0.25 * w * w * std::norm(msd.h(i, f)) * psd(f);
            },
            f_min, f_max, 400000);
        INFO("output ", i);
        CHECK(r.rms[i] * r.rms[i] == doctest::Approx(exact).epsilon(1e-5));
      }
    }
    SUBCASE("derivative = 2 (the code accepts 0..2)") {
      std::vector<ExcitationChannel> channels(1);
      channels[0].derivative = 2;
      const SpectralResult r = random_response(d.linear(), channels, psd, o);
      const double exact = simpson(
          [&](double f) {
            const double w = kTwoPi * f;
            return w * w * w * w * std::norm(msd.hx(f)) * psd(f);
          },
          f_min, f_max, 400000);
      CHECK(r.rms[0] * r.rms[0] == doctest::Approx(exact).epsilon(1e-5));
    }
    SUBCASE("weighting_squared is applied to the variance and to the PSDs") {
      const auto w2 = [](double f) {
        return (f * f / (1.0 + f * f)) / (1.0 + (f / 8.0) * (f / 8.0));
      };
      o.weighting_squared = w2;
      o.psd_frequencies = {0.2, 3.0, 11.0};
      const SpectralResult r = random_response(d.linear(), {ExcitationChannel{}}, psd, o);
      for (std::size_t i = 0; i < 3; ++i) {
        const double exact =
            simpson([&](double f) { return std::norm(msd.h(i, f)) * psd(f) * w2(f); }, f_min, f_max,
                    400000);
        INFO("output ", i);
        CHECK(r.rms[i] * r.rms[i] == doctest::Approx(exact).epsilon(1e-5));
        for (std::size_t k = 0; k < o.psd_frequencies.size(); ++k) {
          const double f = o.psd_frequencies[k];
          CHECK(r.psd[i][k] ==
                doctest::Approx(std::norm(msd.h(i, f)) * psd(f) * w2(f)).epsilon(1e-10));
        }
      }
    }
  }

  TEST_CASE("random_response: bad bands, channels and budgets are errors") {
    const Derived d = derive_text(msd_text(2, 800, 8));
    const auto white = [](double) { return 1.0; };
    const std::vector<ExcitationChannel> one(1);
    auto band = [](double a, double b) {
      SpectralOptions o;
      o.f_min = a;
      o.f_max = b;
      return o;
    };
    CHECK_THROWS_AS((void)random_response(d.linear(), one, white, SpectralOptions{}),
                    Error);  // [0, 0]
    CHECK_THROWS_AS((void)random_response(d.linear(), one, white, band(1.0, 1.0)), Error);
    CHECK_THROWS_AS((void)random_response(d.linear(), one, white, band(2.0, 1.0)), Error);
    CHECK_THROWS_AS((void)random_response(d.linear(), one, white, band(-1.0, 1.0)), Error);
    CHECK_THROWS_AS((void)random_response(d.linear(), one, white,
                                          band(0.0, std::numeric_limits<double>::quiet_NaN())),
                    Error);
    CHECK_NOTHROW((void)random_response(d.linear(), one, white, band(0.0, 10.0)));
    std::vector<ExcitationChannel> bad(1);
    bad[0].input = 1;  // the model has one input
    CHECK_THROWS_AS((void)random_response(d.linear(), bad, white, band(0.1, 10.0)), Error);
    bad[0].input = 0;
    bad[0].derivative = 3;
    CHECK_THROWS_AS((void)random_response(d.linear(), bad, white, band(0.1, 10.0)), Error);
    bad[0].derivative = -1;
    CHECK_THROWS_AS((void)random_response(d.linear(), bad, white, band(0.1, 10.0)), Error);
    SpectralOptions tight = band(0.1, 10.0);
    tight.relative_tolerance = 1e-300;
    tight.max_intervals = 2;
    CHECK_THROWS_AS((void)random_response(d.linear(), one, white, tight), Error);
    // The budget bounds the first intervals too, also where they would already be accurate
    // enough: the result never holds more intervals than it allows.
    SpectralOptions loose = band(0.1, 10.0);
    loose.relative_tolerance = 0.5;
    const SpectralResult enough = random_response(d.linear(), one, white, loose);
    REQUIRE(enough.intervals > 2);
    loose.max_intervals = enough.intervals;
    CHECK(random_response(d.linear(), one, white, loose).intervals <= loose.max_intervals);
    loose.max_intervals = 2;
    CHECK_THROWS_WITH_AS((void)random_response(d.linear(), one, white, loose),
                         doctest::Contains("intervals to start"), Error);
  }

  // ---------------------------------------------------------------------------------------------
  // 4. Harmonic response

  TEST_CASE("harmonic_response_rms: a/sqrt(2) |H| per harmonic, variances add (rel 1e-12)") {
    const Msd msd{2, 800, 8};
    const Derived d = derive_text(msd_text(msd.m, msd.k, msd.c));
    const std::vector<ExcitationChannel> one(1);
    SUBCASE("one harmonic") {
      const double a = 0.3, f = 2.0;
      const std::vector<double> rms = harmonic_response_rms(d.linear(), one, {f}, {a});
      REQUIRE(rms.size() == 3);
      for (std::size_t i = 0; i < 3; ++i)
        CHECK(rms[i] == doctest::Approx(a / std::sqrt(2.0) * std::abs(msd.h(i, f))).epsilon(1e-12));
    }
    SUBCASE("several harmonics, two delayed channels and a weighting") {
      const std::vector<double> fs = {0.5, 2.0, std::sqrt(msd.k / msd.m) / kTwoPi, 7.0};
      const std::vector<double> as = {1.0, 0.3, 0.05, 0.2};
      const double tau = 0.11;
      const auto w2 = [](double f) { return 1.0 / (1.0 + f * f); };
      std::vector<ExcitationChannel> two(2);
      two[1].delay = tau;
      two[1].gain = 0.5;
      const std::vector<double> rms = harmonic_response_rms(d.linear(), one, fs, as);
      const std::vector<double> rms_two = harmonic_response_rms(d.linear(), two, fs, as, w2);
      for (std::size_t i = 0; i < 3; ++i) {
        double var = 0.0, var_two = 0.0;
        for (std::size_t k = 0; k < fs.size(); ++k) {
          const double w = kTwoPi * fs[k];
          const double channels = std::norm(1.0 + 0.5 * std::exp(Complex(0.0, -w * tau)));
          var += as[k] * as[k] / 2.0 * std::norm(msd.h(i, fs[k]));
          var_two += as[k] * as[k] / 2.0 * std::norm(msd.h(i, fs[k])) * channels * w2(fs[k]);
        }
        CHECK(rms[i] == doctest::Approx(std::sqrt(var)).epsilon(1e-12));
        CHECK(rms_two[i] == doctest::Approx(std::sqrt(var_two)).epsilon(1e-12));
      }
    }
    SUBCASE("no harmonics, and mismatched lists") {
      const std::vector<double> rms = harmonic_response_rms(d.linear(), one, {}, {});
      REQUIRE(rms.size() == 3);
      for (const double v : rms) CHECK(v == 0.0);
      CHECK_THROWS_AS((void)harmonic_response_rms(d.linear(), one, {1.0, 2.0}, {1.0}), Error);
      std::vector<ExcitationChannel> bad(1);
      bad[0].input = 5;
      CHECK_THROWS_AS((void)harmonic_response_rms(d.linear(), bad, {1.0}, {1.0}), Error);
    }
  }

  // ---------------------------------------------------------------------------------------------
  // 5. Beyond the dense limit

  namespace {

  struct Chain {
    BondGraph graph;
    EquationSystem system;
  };

  // examples::mass_spring_damper_chain(cells): m = 1, k = 1e4, c = 10; 2 cells − 1 states.
  Chain derive_chain(std::size_t cells, std::size_t dense_limit) {
    using K = OutputRequest::Kind;
    std::string last = "m";  // (not "m" + to_string(): GCC 12's -Wrestrict false positive)
    last += std::to_string(cells);
    DerivationOptions d;
    d.dense_limit = dense_limit;
    d.outputs = {request("p1", K::kState, "m1"), request("v1", K::kFlow, "m1"),
                 request("dp1", K::kStateDerivative, "m1"), request("x1", K::kState, "k1"),
                 request("v_last", K::kFlow, last)};
    BondGraph g = examples::mass_spring_damper_chain(cells);
    EquationSystem s = derive_equations(g, assign_causality(g), d);
    return {std::move(g), std::move(s)};
  }

  // The chain's outputs in closed form, by impedances from the free end: Z_N = jωm,
  // Z_i = jωm + 1/(1/Z_link + 1/Z_{i+1}) with Z_link = k/(jω) + c (spring ∥ damper); v_1 = F/Z_1,
  // the force passed on by mass i is F_i − jωm v_i, and v_{i+1} = v_i − (that force)/Z_link.
  // Outputs: p1 = m v1, v1, ṗ1 = jωm v1, x1 = (v1 − v2)/(jω), v_N; for a unit force.
  Eigen::VectorXcd chain_closed_form(std::size_t cells, double f) {
    const double m = 1.0, k = 1e4, c = 10.0;
    const Complex jw(0.0, kTwoPi * f);
    const Complex z_link = k / jw + c;
    std::vector<Complex> z(cells), v(cells);
    z[cells - 1] = jw * m;
    for (std::size_t i = cells - 1; i-- > 0;) z[i] = jw * m + 1.0 / (1.0 / z_link + 1.0 / z[i + 1]);
    Complex force = 1.0;
    for (std::size_t i = 0; i < cells; ++i) {
      v[i] = force / z[i];
      force -= jw * m * v[i];
    }
    Eigen::VectorXcd y(5);
    y << m * v[0], v[0], jw * m * v[0], (v[0] - v[1]) / jw, v[cells - 1];
    return y;
  }

  void check_each(const Eigen::VectorXcd& got, const Eigen::VectorXcd& expected, double tol) {
    REQUIRE(got.size() == expected.size());
    for (Eigen::Index i = 0; i < got.size(); ++i) {
      INFO("output ", i, ": got ", got(i), ", expected ", expected(i));
      CHECK((got(i) == expected(i) ||
             rel_err(got(i), expected(i)) < tol));  // == : both underflow to 0 far down a chain
    }
  }

  }  // namespace

  TEST_CASE(
      "FrequencyResponse: the sparse path (dense_limit = 10) agrees with the dense path (rel "
      "1e-9)") {
    for (const std::size_t cells : {std::size_t{8}, std::size_t{60}}) {
      INFO(cells, " cells");
      const Chain sparse = derive_chain(cells, 10);
      const Chain dense = derive_chain(cells, DerivationOptions{}.dense_limit);
      const LinearModel& ls = sparse.system.linear();
      const LinearModel& ld = dense.system.linear();
      const auto n = static_cast<Eigen::Index>(2 * cells - 1);
      REQUIRE(ls.A_sparse.rows() == n);
      REQUIRE(ls.A.rows() == 0);  // no dense A: FrequencyResponse takes the sparse LU
      REQUIRE(ld.A.rows() == n);
      const FrequencyResponse fs(ls), fd(ld);
      for (const double f : {0.01, 0.5, 5.0, 12.0, 20.0, 300.0}) {
        INFO("f = ", f);
        const Eigen::VectorXcd yd = fd.response(f, Eigen::VectorXcd::Ones(1));
        check_each(fs.response(f, Eigen::VectorXcd::Ones(1)), yd, 1e-9);
        check_each(yd, chain_closed_form(cells, f), 1e-9);
      }
      // Only the dense model has modes: a free chain has one rigid-body mode and cells − 1 pairs.
      CHECK_THROWS_AS((void)modal_analysis(ls), Error);
      const ModalAnalysis modes = modal_analysis(ld);
      CHECK(modes.modes.size() == cells - 1);
      CHECK(modes.zero_modes.size() == 1);
      // The rigid-body pole: f = 0 is unbounded on the dense path.
      CHECK_THROWS_AS((void)fd.response(0.0, Eigen::VectorXcd::Ones(1)), Error);
    }
    // random_response and harmonic_response_rms take the sparse path too (no modal breakpoints
    // there).
    const Chain sparse = derive_chain(8, 10);
    const Chain dense = derive_chain(8, DerivationOptions{}.dense_limit);
    SpectralOptions o;
    o.f_min = 0.01;
    o.f_max = 100.0;
    o.relative_tolerance = 1e-9;
    const auto white = [](double) { return 1.0; };
    const SpectralResult rs =
        random_response(sparse.system.linear(), {ExcitationChannel{}}, white, o);
    const SpectralResult rd =
        random_response(dense.system.linear(), {ExcitationChannel{}}, white, o);
    REQUIRE(rs.rms.size() == rd.rms.size());
    for (std::size_t i = 0; i < rs.rms.size(); ++i)
      CHECK(rs.rms[i] == doctest::Approx(rd.rms[i]).epsilon(1e-6));
  }

  TEST_CASE(
      "FrequencyResponse: 2001 states, past the default dense limit, on the sparse path (closed "
      "form, rel 1e-9)") {
    // 1001 cells: 2001 states > DerivationOptions::dense_limit = 2000.
    const std::size_t cells = 1001;
    const Chain chain = derive_chain(cells, DerivationOptions{}.dense_limit);
    const LinearModel& l = chain.system.linear();
    REQUIRE(l.A_sparse.rows() == 2001);
    REQUIRE(l.A.rows() == 0);
    CHECK_THROWS_AS((void)modal_analysis(l), Error);
    const FrequencyResponse fr(l);
    // Up to 20 Hz (inside the pass band 2√(k/m)/2π ≈ 32 Hz); v_last is ~1e-46 at 20 Hz and still
    // right.
    for (const double f : {0.01, 0.5, 5.0, 20.0}) {
      INFO("f = ", f);
      check_each(fr.response(f, Eigen::VectorXcd::Ones(1)), chain_closed_form(cells, f), 1e-9);
    }
    const std::vector<double> rms = harmonic_response_rms(l, {ExcitationChannel{}}, {5.0}, {2.0});
    const Eigen::VectorXcd h = chain_closed_form(cells, 5.0);
    for (std::size_t i = 0; i < rms.size(); ++i) {
      CHECK(rms[i] ==
            doctest::Approx(2.0 / std::sqrt(2.0) * std::abs(h(static_cast<Eigen::Index>(i))))
                .epsilon(1e-9));
    }
  }

  // Skipped by default: since FrequencyResponse's constructor eigen-decomposes a dense A, the dense
  // model of 2001 states costs ~40 s here. Run with -ts=analysis --no-skip.
  TEST_CASE("FrequencyResponse: 2001 states, sparse against dense (rel 1e-9)" * doctest::skip()) {
    const Chain sparse = derive_chain(1001, DerivationOptions{}.dense_limit);
    const Chain dense = derive_chain(1001, 2001);
    REQUIRE(sparse.system.linear().A.rows() == 0);
    REQUIRE(dense.system.linear().A.rows() == 2001);
    const FrequencyResponse fs(sparse.system.linear()), fd(dense.system.linear());
    for (const double f : {0.5, 20.0}) {
      INFO("f = ", f);
      check_each(fs.response(f, Eigen::VectorXcd::Ones(1)),
                 fd.response(f, Eigen::VectorXcd::Ones(1)), 1e-9);
    }
  }

}  // TEST_SUITE
