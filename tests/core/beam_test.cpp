// Tests of the free–free beam modes (bondgraph/beam.hpp) against closed forms and against an
// independent exact solution of the Rayleigh beam's frequency equation written here.
#include "bondgraph/beam.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <string>
#include <vector>

#include <doctest/doctest.h>
#include <Eigen/LU>

#include "bondgraph/diagnostic.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

using bondgraph::test::kPi;

// The truck-study beam: L = 10 m, 4350 kg, EI = 1.05e8 N m².
BeamProperties truck_beam(BeamTheory theory = BeamTheory::kEulerBernoulli, double radius = 0.0) {
  BeamProperties b;
  b.length = 10.0;
  b.mass = 4350.0;
  b.EI = 1.05e8;
  b.radius_of_gyration = radius;
  b.theory = theory;
  return b;
}

double relative(double got, double expected) {
  return std::abs(got - expected) / std::abs(expected);
}

// Composite 5-point Gauss–Legendre rule on [0, L] with `panels` panels (exact for degree 9 per
// panel); written here, independent of the library's Boost rule.
double integrate(const std::function<double(double)>& f, double length, int panels = 400) {
  const double s70 = std::sqrt(70.0);
  const double x1 = std::sqrt(5.0 - 2.0 * std::sqrt(10.0 / 7.0)) / 3.0;
  const double x2 = std::sqrt(5.0 + 2.0 * std::sqrt(10.0 / 7.0)) / 3.0;
  const std::array<double, 5> nodes = {-x2, -x1, 0.0, x1, x2};
  const std::array<double, 5> weights = {(322.0 - 13.0 * s70) / 900.0, (322.0 + 13.0 * s70) / 900.0,
                                         128.0 / 225.0, (322.0 + 13.0 * s70) / 900.0,
                                         (322.0 - 13.0 * s70) / 900.0};
  const double h = length / panels;
  double sum = 0.0;
  for (int p = 0; p < panels; ++p) {
    const double mid = (p + 0.5) * h;
    for (std::size_t i = 0; i < nodes.size(); ++i) sum += weights[i] * f(mid + nodes[i] * h / 2.0);
  }
  return sum * h / 2.0;
}

// The classical Euler–Bernoulli free–free shape, evaluated naively in long double (the
// cancellation in cosh βx − σ sinh βx costs ~e^{βL}·ε_long ≈ 1e-8 at βL = 26.7).
double reference_shape(double beta_l, double length, double x) {
  const long double bl = beta_l;
  const long double b = bl * static_cast<long double>(x / length);
  const long double sigma = (std::cosh(bl) - std::cos(bl)) / (std::sinh(bl) - std::sin(bl));
  return static_cast<double>(std::cosh(b) + std::cos(b) - sigma * (std::sinh(b) + std::sin(b)));
}

// ---- Exact Rayleigh beam (independent of the library) -------------------------------------------
//
// EI W'''' + ω² ρI W'' − ω² ρA W = 0 with ρA = m', ρI = m' r². With W = e^{λx}:
// λ⁴ + q λ² − p = 0, q = ω² m' r² / EI, p = ω² m' / EI, so λ² = a² > 0 or λ² = −b² < 0 with
// s = √(q² + 4p), b² = (q + s)/2, a² = (s − q)/2 = 2p/(q + s). General solution
// W = A cosh ax + B sinh ax + C cos bx + D sin bx. Free ends (x = 0 and x = L): bending moment
// EI W'' = 0 and shear EI W''' + ω² ρI W' = 0, i.e. W'' = 0 and W''' + q W' = 0.
// The frequency equation is det M(ω) = 0 for the 4×4 matrix of those conditions on (A, B, C, D).
// Evaluated in long double: near a root the determinant cancels like 1 − cos bL cosh aL, which
// would cost ~e^{aL}·ε of the root's accuracy in double.
double rayleigh_determinant(const BeamProperties& beam, double omega_in) {
  using R = long double;
  const R omega = omega_in;
  const R m_per_length = static_cast<R>(beam.mass) / static_cast<R>(beam.length);
  const R r = beam.radius_of_gyration;
  const R L = beam.length;
  const R EI = beam.EI;
  const R p = omega * omega * m_per_length / EI;
  const R q = omega * omega * m_per_length * r * r / EI;
  const R s = std::sqrt(q * q + 4 * p);
  const R b = std::sqrt((q + s) / 2);
  const R a = std::sqrt(2 * p / (q + s));
  const R ch = std::cosh(a * L);
  const R sh = std::sinh(a * L);
  const R c = std::cos(b * L);
  const R sn = std::sin(b * L);
  const R ka = a * a * a + q * a;  // shear factor of the hyperbolic terms
  const R kb = b * b * b - q * b;  // shear factor of the trigonometric terms (> 0)
  Eigen::Matrix<R, 4, 4> m;
  // W''(0) = 0
  m.row(0) << a * a, 0, -b * b, 0;
  // W'''(0) + q W'(0) = 0
  m.row(1) << 0, ka, 0, -kb;
  // W''(L) = 0, and the shear at L; both rows divided by cosh aL > 0 (the sign is kept).
  m.row(2) << a * a, a * a * sh / ch, -b * b * c / ch, -b * b * sn / ch;
  m.row(3) << ka * sh / ch, ka, kb * sn / ch, -kb * c / ch;
  return static_cast<double>(m.partialPivLu().determinant());
}

// The first `count` roots ω > 0 of the Rayleigh frequency equation: a scan for sign changes from
// below the first flexible frequency, then bisection to full precision.
std::vector<double> exact_rayleigh_omegas(const BeamProperties& beam, int count) {
  const double scale = std::sqrt(beam.EI / (beam.mass / beam.length * std::pow(beam.length, 4)));
  const double omega_eb1 = std::pow(4.730040744862704, 2) * scale;
  const double step = omega_eb1 / 400.0;
  std::vector<double> roots;
  double lo = 0.3 * omega_eb1;
  double f_lo = rayleigh_determinant(beam, lo);
  while (static_cast<int>(roots.size()) < count && lo < 1e3 * omega_eb1) {
    const double hi = lo + step;
    const double f_hi = rayleigh_determinant(beam, hi);
    if (f_lo == 0.0) {
      roots.push_back(lo);
    } else if ((f_lo < 0.0) != (f_hi < 0.0)) {
      double x0 = lo, x1 = hi, f0 = f_lo;
      for (int it = 0; it < 200 && x1 - x0 > 1e-15 * x1; ++it) {
        const double mid = 0.5 * (x0 + x1);
        const double fm = rayleigh_determinant(beam, mid);
        if (fm == 0.0) {
          x0 = x1 = mid;
          break;
        }
        if ((fm < 0.0) == (f0 < 0.0)) {
          x0 = mid;
          f0 = fm;
        } else {
          x1 = mid;
        }
      }
      roots.push_back(0.5 * (x0 + x1));
    }
    lo = hi;
    f_lo = f_hi;
  }
  return roots;
}

double eb_omega(const BeamProperties& beam, int n) {
  const double bl = free_free_root(n);
  return bl * bl * std::sqrt(beam.EI / (beam.mass / beam.length * std::pow(beam.length, 4)));
}

}  // namespace

TEST_SUITE("beam") {
  TEST_CASE("free_free_root: the roots of cos x cosh x = 1") {
    const std::array<double, 5> known = {4.730040744862704, 7.853204624095838, 10.995607838001671,
                                         14.137165491257464, 17.278759657399480};
    for (int n = 1; n <= 5; ++n) {
      CAPTURE(n);
      CHECK(relative(free_free_root(n), known[static_cast<std::size_t>(n - 1)]) < 1e-13);
    }
    for (int n = 1; n <= 40; ++n) {
      CAPTURE(n);
      const double x = free_free_root(n);
      // It is a root: the residual of cos x − 1/cosh x is at rounding level.
      CHECK(std::abs(std::cos(x) - 1.0 / std::cosh(x)) < 1e-14 * x);
      const double asymptote = (2.0 * n + 1.0) * kPi / 2.0;
      if (n >= 8) CHECK(std::abs(x - asymptote) < 1e-10);
      // Odd n lie above (2n+1)π/2, even n below (while the offset ~2e^{−x} exceeds rounding).
      if (n <= 10) CHECK((n % 2 == 1 ? x > asymptote : x < asymptote));
      if (n > 1) CHECK(x > free_free_root(n - 1));
    }
    for (int n : {100, 250, 1000}) {
      CAPTURE(n);
      CHECK(std::abs(free_free_root(n) - (2.0 * n + 1.0) * kPi / 2.0) < 1e-10);
    }
    CHECK_THROWS_AS((void)free_free_root(0), Error);
    CHECK_THROWS_AS((void)free_free_root(-3), Error);
  }

  TEST_CASE(
      "Euler-Bernoulli shapes: end values, normalisation, orthogonality to rigid and each other") {
    const BeamProperties props = truck_beam();
    const double L = props.length;
    const FreeFreeBeam beam(props, 8);
    REQUIRE(beam.modes().size() == 8);
    const double tol = 1e-9 * L;
    for (int n = 1; n <= 8; ++n) {
      CAPTURE(n);
      CHECK(beam.modes()[static_cast<std::size_t>(n - 1)].index == n);
      CHECK(std::abs(beam.shape(n, 0.0) - 2.0) < 1e-9);
      CHECK(std::abs(beam.shape(n, L) - 2.0 * (n % 2 == 1 ? 1.0 : -1.0)) < 1e-9);
      const auto w = [&](double x) { return beam.shape(n, x); };
      CHECK(std::abs(integrate([&](double x) { return w(x) * w(x); }, L) - L) < tol);
      CHECK(std::abs(integrate(w, L)) < tol);
      CHECK(std::abs(integrate([&](double x) { return (x - L / 2.0) * w(x); }, L)) < tol);
      for (int m = 1; m < n; ++m) {
        CAPTURE(m);
        CHECK(std::abs(integrate([&](double x) { return beam.shape(m, x) * w(x); }, L)) < tol);
      }
      // The closed form itself (long-double reference), at 41 points.
      const double bl = free_free_root(n);
      for (int i = 0; i <= 40; ++i) {
        const double x = L * i / 40.0;
        CAPTURE(x);
        CHECK(std::abs(beam.shape(n, x) - reference_shape(bl, L, x)) < 1e-7);
      }
    }
  }

  TEST_CASE("Euler-Bernoulli slope agrees with a difference quotient of the shape") {
    const BeamProperties props = truck_beam();
    const double L = props.length;
    const FreeFreeBeam beam(props, 8);
    const double h = 1e-3;
    for (int n = 1; n <= 8; ++n) {
      CAPTURE(n);
      const double beta = free_free_root(n) / L;
      // At the end: W'(0) = β(−σ − σ) = −2βσ, σ → 1.
      const double bl = beta * L;
      const double sigma = (std::cosh(bl) - std::cos(bl)) / (std::sinh(bl) - std::sin(bl));
      CHECK(std::abs(beam.slope(n, 0.0) + 2.0 * beta * sigma) < 1e-9 * beta);
      for (int i = 1; i < 50; ++i) {
        const double x = L * i / 50.0;
        CAPTURE(x);
        // Fourth-order central difference: truncation ~h⁴β⁵/30, rounding ~ε/h.
        const double fd = (-beam.shape(n, x + 2 * h) + 8.0 * beam.shape(n, x + h) -
                           8.0 * beam.shape(n, x - h) + beam.shape(n, x - 2 * h)) /
                          (12.0 * h);
        CHECK(std::abs(beam.slope(n, x) - fd) < 1e-8 * beta);
      }
    }
  }

  TEST_CASE("Euler-Bernoulli frequencies, modal mass and modal stiffness") {
    const BeamProperties props = truck_beam();
    const double L = props.length;
    const FreeFreeBeam beam(props, 8);
    const double m_per_length = props.mass / L;
    for (int n = 1; n <= 8; ++n) {
      CAPTURE(n);
      const FlexibleMode& mode = beam.modes()[static_cast<std::size_t>(n - 1)];
      const double bl = free_free_root(n);
      const double omega = bl * bl * std::sqrt(props.EI / (m_per_length * std::pow(L, 4)));
      CHECK(relative(mode.omega, omega) < 1e-9);
      CHECK(relative(mode.frequency_hz(), omega / (2.0 * kPi)) < 1e-12);
      CHECK(relative(mode.modal_mass, props.mass) < 1e-12);
      CHECK(relative(mode.modal_stiffness, props.EI * std::pow(bl / L, 4) * L) < 1e-12);
    }
    CHECK(std::abs(beam.modes()[0].frequency_hz() - 17.494) < 5e-4);
    CHECK(std::abs(beam.modes()[1].frequency_hz() - 48.224) < 5e-4);
    CHECK(std::abs(beam.modes()[2].frequency_hz() - 94.538) < 5e-4);

    const FreeFreeBeam none(props, 0);
    CHECK(none.modes().empty());
    const FreeFreeBeam many(props, 100);
    CHECK(many.modes().size() == 100);
    CHECK(relative(many.modes()[99].omega, eb_omega(props, 100)) < 1e-9);
  }

  TEST_CASE("the exact Rayleigh frequency equation reduces to Euler-Bernoulli at r = 0") {
    // A check of the test's own oracle before it is used against the library.
    const BeamProperties props = truck_beam(BeamTheory::kRayleigh, 0.0);
    const std::vector<double> roots = exact_rayleigh_omegas(props, 5);
    REQUIRE(roots.size() == 5);
    for (int n = 1; n <= 5; ++n) {
      CAPTURE(n);
      CHECK(relative(roots[static_cast<std::size_t>(n - 1)], eb_omega(props, n)) < 1e-10);
    }
  }

  TEST_CASE("Rayleigh beam: Rayleigh-Ritz frequencies against the exact frequency equation") {
    // Measured (library Ritz vs this file's exact solver), relative error of ω in %, modes 1..5:
    //   r/L = 0.01: +9.2e-8, +2.3e-6, +1.5e-5, +7.6e-5, +2.1e-4
    //   r/L = 0.05: +4.7e-5, +9.7e-4, +4.7e-3, +1.9e-2, +3.7e-2
    // (always above the exact value, as a Ritz bound must be). Requirement: below 0.5 %.
    for (double ratio : {0.01, 0.05}) {
      CAPTURE(ratio);
      const BeamProperties props = truck_beam(BeamTheory::kRayleigh, ratio * 10.0);
      const FreeFreeBeam beam(props, 5);
      REQUIRE(beam.modes().size() == 5);
      const std::vector<double> exact = exact_rayleigh_omegas(props, 5);
      REQUIRE(exact.size() == 5);
      std::string report = "Rayleigh r/L = " + std::to_string(ratio) + ":";
      for (int n = 1; n <= 5; ++n) {
        CAPTURE(n);
        const double got = beam.modes()[static_cast<std::size_t>(n - 1)].omega;
        const double want = exact[static_cast<std::size_t>(n - 1)];
        const double eb = eb_omega(props, n);
        char line[200];
        std::snprintf(line, sizeof line,
                      "\n  mode %d: exact %.6f rad/s, library %.6f rad/s, error %+.4e %%, E-B %.6f",
                      n, want, got, 100.0 * (got - want) / want, eb);
        report += line;
        CHECK(relative(got, want) < 5e-3);
        // Rayleigh–Ritz is an upper bound on the exact eigenvalues...
        CHECK(got >= want * (1.0 - 1e-9));
        // ...and rotary inertia lowers every frequency below Euler–Bernoulli.
        CHECK(got < eb);
        CHECK(want < eb);
      }
      MESSAGE(report);
    }
  }

  TEST_CASE("Rayleigh beam: modal mass and mass-orthogonality of the Ritz shapes") {
    const BeamProperties props = truck_beam(BeamTheory::kRayleigh, 0.5);
    const double L = props.length;
    const double mp = props.mass / L;
    const double r2 = props.radius_of_gyration * props.radius_of_gyration;
    const FreeFreeBeam beam(props, 5);
    for (int n = 1; n <= 5; ++n) {
      CAPTURE(n);
      const FlexibleMode& mode = beam.modes()[static_cast<std::size_t>(n - 1)];
      CHECK(beam.shape(n, 0.0) > 0.0);
      // kLength: ∫W² dx = L.
      CHECK(std::abs(integrate([&](double x) { return beam.shape(n, x) * beam.shape(n, x); }, L) -
                     L) < 1e-9 * L);
      // The modal mass is the Rayleigh kinetic-energy inner product ∫ m'(W² + r² W'²) dx.
      const double mass = integrate(
          [&](double x) {
            return mp *
                   (beam.shape(n, x) * beam.shape(n, x) + r2 * beam.slope(n, x) * beam.slope(n, x));
          },
          L);
      CHECK(relative(mode.modal_mass, mass) < 1e-9);
      // No momentum and no angular momentum about the centre (orthogonal to the rigid modes, with
      // the rotary inertia of pitch included).
      CHECK(std::abs(integrate([&](double x) { return mp * beam.shape(n, x); }, L)) < 1e-9 * mass);
      CHECK(std::abs(integrate(
                [&](double x) {
                  return mp * ((x - L / 2.0) * beam.shape(n, x) + r2 * beam.slope(n, x));
                },
                L)) < 1e-9 * mass * L);
      for (int m = 1; m < n; ++m) {
        CAPTURE(m);
        const double cross = integrate(
            [&](double x) {
              return mp * (beam.shape(m, x) * beam.shape(n, x) +
                           r2 * beam.slope(m, x) * beam.slope(n, x));
            },
            L);
        CHECK(std::abs(cross) < 1e-9 * mass);
      }
    }
  }

  TEST_CASE("Rayleigh beam: eight modes of the spec beam_fuzz found slow") {
    // tests/fuzz/found/beam_fuzz-slow-rayleigh: L = 7 m, 3000 kg, EI = 8e7 N m², r = 0.2 m, 8
    // modes normalised to W(0) = 1. The Ritz basis is 20 Euler–Bernoulli shapes, at 1760 nodes
    // then; the assembly took 2.2 s under ASan for the fuzz target's four solutions (each shape's
    // value, slope and curvature evaluated the exponentials and σ apart, and a matrix product per
    // node). The frequencies are those bgsim beam printed before that change, which kept every
    // bit; the quadrature of 440 nodes since (one panel per shape) keeps them to 1e-4 Hz.
    BeamProperties props;
    props.length = 7.0;
    props.mass = 3000.0;
    props.EI = 8e7;
    props.radius_of_gyration = 0.2;
    props.theory = BeamTheory::kRayleigh;
    const FreeFreeBeam beam(props, 8, ShapeNormalization::kUnitEnd);
    REQUIRE(beam.modes().size() == 8);
    const std::array<double, 8> hz = {30.7809,  82.9314,  158.0245, 252.6277,
                                      363.5603, 487.7932, 622.6989, 765.9526};
    const std::vector<double> exact = exact_rayleigh_omegas(props, 8);
    REQUIRE(exact.size() == 8);
    for (int n = 1; n <= 8; ++n) {
      CAPTURE(n);
      const auto i = static_cast<std::size_t>(n - 1);
      const FlexibleMode& mode = beam.modes()[i];
      CHECK(mode.index == n);
      CHECK(std::abs(mode.frequency_hz() - hz[i]) < 1e-4);
      CHECK(std::abs(beam.shape(n, 0.0) - 1.0) < 1e-12);
      CHECK(mode.omega >= exact[i] * (1.0 - 1e-9));  // a Ritz bound
      CHECK(relative(mode.omega, exact[i]) < 5e-3);
      CHECK(mode.omega < eb_omega(props, n));
    }
  }

  TEST_CASE("Rayleigh beam: a larger Ritz basis lowers every frequency toward the exact one") {
    // The bases are nested (the rigid shapes and the first modes + extra Euler–Bernoulli ones), so
    // each Ritz frequency is an upper bound of the exact one that can only fall as the basis
    // grows (Cauchy interlacing), and it converges to the frequency equation's root.
    const BeamProperties base = truck_beam(BeamTheory::kRayleigh, 0.5);  // r/L = 0.05
    const std::vector<double> exact = exact_rayleigh_omegas(base, 4);
    REQUIRE(exact.size() == 4);
    std::vector<double> previous;
    for (int extra : {0, 1, 3, 12, 40}) {
      CAPTURE(extra);
      BeamProperties props = base;
      props.extra_ritz_shapes = extra;
      const FreeFreeBeam beam(props, 4);
      REQUIRE(beam.coefficients().rows() == 2 + 4 + extra);
      std::vector<double> omegas;
      std::string report = "extra " + std::to_string(extra) + ", relative errors:";
      for (std::size_t i = 0; i < 4; ++i) {
        CAPTURE(i);
        const double omega = beam.modes()[i].omega;
        omegas.push_back(omega);
        char error[32];
        std::snprintf(error, sizeof error, " %.2g", relative(omega, exact[i]));
        report += error;
        CHECK(omega >= exact[i] * (1.0 - 1e-9));
        if (!previous.empty()) CHECK(omega <= previous[i] * (1.0 + 1e-12));
        if (extra >= 12) CHECK(relative(omega, exact[i]) < 5e-4);
      }
      MESSAGE(report);
      previous = omegas;
    }
    // Measured relative errors of modes 1..4: 2.9e-5 .. 5.0e-3 with no extra shape (the
    // Euler–Bernoulli modes themselves), 6.6e-7 .. 1.9e-4 with the default 12, 1.1e-5 at most
    // with 40: converging, if slowly (the Euler–Bernoulli shapes have no shear at the free
    // ends, the Rayleigh modes do).
    for (std::size_t i = 0; i < 4; ++i) CHECK(relative(previous[i], exact[i]) < 2e-5);
  }

  TEST_CASE("Rayleigh beam with r = 0 is exactly Euler-Bernoulli") {
    const FreeFreeBeam eb(truck_beam(BeamTheory::kEulerBernoulli), 6);
    const FreeFreeBeam ray(truck_beam(BeamTheory::kRayleigh, 0.0), 6);
    for (int n = 1; n <= 6; ++n) {
      CAPTURE(n);
      const auto i = static_cast<std::size_t>(n - 1);
      CHECK(ray.modes()[i].omega == eb.modes()[i].omega);
      CHECK(ray.modes()[i].modal_mass == eb.modes()[i].modal_mass);
      CHECK(ray.modes()[i].modal_stiffness == eb.modes()[i].modal_stiffness);
      for (double x : {0.0, 1.3, 5.0, 9.9, 10.0}) {
        CHECK(ray.shape(n, x) == eb.shape(n, x));
        CHECK(ray.slope(n, x) == eb.slope(n, x));
      }
    }
  }

  TEST_CASE("the shape normalisation changes modal masses, not physics") {
    const std::array<double, 4> points = {0.0, 2.5, 6.0, 10.0};
    for (double radius : {0.0, 0.5}) {
      CAPTURE(radius);
      const BeamTheory theory = radius > 0.0 ? BeamTheory::kRayleigh : BeamTheory::kEulerBernoulli;
      const BeamProperties props = truck_beam(theory, radius);
      const FreeFreeBeam by_length(props, 5, ShapeNormalization::kLength);
      const FreeFreeBeam by_mass(props, 5, ShapeNormalization::kUnitMass);
      const FreeFreeBeam by_end(props, 5, ShapeNormalization::kUnitEnd);
      for (int n = 1; n <= 5; ++n) {
        CAPTURE(n);
        const auto i = static_cast<std::size_t>(n - 1);
        const double omega = by_length.modes()[i].omega;
        CHECK(relative(by_mass.modes()[i].omega, omega) < 1e-12);
        CHECK(relative(by_end.modes()[i].omega, omega) < 1e-12);
        CHECK(std::abs(by_mass.modes()[i].modal_mass - 1.0) < 1e-12);
        CHECK(std::abs(by_end.shape(n, 0.0) - 1.0) < 1e-12);
        // The modal stiffness scales with the modal mass.
        CHECK(relative(by_mass.modes()[i].modal_stiffness, omega * omega) < 1e-12);
        for (double a : points) {
          for (double b : points) {
            CAPTURE(a);
            CAPTURE(b);
            // The point-to-point receptance residue W(a) W(b) / m_n does not depend on the scaling.
            const double ref =
                by_length.shape(n, a) * by_length.shape(n, b) / by_length.modes()[i].modal_mass;
            const double tol = 1e-10 * std::abs(ref) + 1e-14;
            CHECK(
                std::abs(by_mass.shape(n, a) * by_mass.shape(n, b) / by_mass.modes()[i].modal_mass -
                         ref) < tol);
            CHECK(std::abs(by_end.shape(n, a) * by_end.shape(n, b) / by_end.modes()[i].modal_mass -
                           ref) < tol);
          }
          const double ref_slope =
              by_length.slope(n, a) * by_length.shape(n, 0.0) / by_length.modes()[i].modal_mass;
          CHECK(std::abs(by_end.slope(n, a) * by_end.shape(n, 0.0) / by_end.modes()[i].modal_mass -
                         ref_slope) < 1e-10 * std::abs(ref_slope) + 1e-14);
        }
      }
    }
  }

  TEST_CASE("bad input is rejected") {
    const auto with = [](auto change) {
      BeamProperties p = truck_beam();
      change(p);
      return p;
    };
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) { p.length = 0.0; }), 3), Error);
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) { p.length = -1.0; }), 3), Error);
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) { p.mass = 0.0; }), 3), Error);
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) { p.mass = -4350.0; }), 3), Error);
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) { p.EI = 0.0; }), 3), Error);
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) { p.EI = -1.0; }), 3), Error);
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) { p.length = std::nan(""); }), 3),
                    Error);
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) { p.radius_of_gyration = -0.1; }), 3),
                    Error);
    CHECK_THROWS_AS(FreeFreeBeam(with([](BeamProperties& p) {
                                   p.theory = BeamTheory::kRayleigh;
                                   p.radius_of_gyration = -0.1;
                                 }),
                                 3),
                    Error);
    CHECK_THROWS_AS(FreeFreeBeam(truck_beam(), -1), Error);
    CHECK_THROWS_AS(FreeFreeBeam(truck_beam(), 101), Error);
    CHECK_NOTHROW(FreeFreeBeam(truck_beam(), 0));
    for (int extra : {-1, 101}) {
      BeamProperties p = truck_beam(BeamTheory::kRayleigh, 0.3);
      p.extra_ritz_shapes = extra;
      CHECK_THROWS_WITH_AS(FreeFreeBeam(p, 3),
                           doctest::Contains("extra Rayleigh-Ritz shapes must be 0 to 100"), Error);
    }

    CHECK(parse_beam_theory("euler-bernoulli") == BeamTheory::kEulerBernoulli);
    CHECK(parse_beam_theory("rayleigh") == BeamTheory::kRayleigh);
    CHECK_THROWS_AS((void)parse_beam_theory("timoshenko"), Error);
    CHECK(parse_shape_normalization("length") == ShapeNormalization::kLength);
    CHECK(parse_shape_normalization("mass") == ShapeNormalization::kUnitMass);
    CHECK(parse_shape_normalization("end") == ShapeNormalization::kUnitEnd);
    CHECK_THROWS_AS((void)parse_shape_normalization("x"), Error);
    CHECK(std::string(to_string(BeamTheory::kRayleigh)) == "rayleigh");
    CHECK(std::string(to_string(ShapeNormalization::kUnitEnd)) == "end");
  }

}  // TEST_SUITE
