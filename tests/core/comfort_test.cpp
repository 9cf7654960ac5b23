#include "bondgraph/comfort.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <string>

#include <doctest/doctest.h>

#include "bondgraph/diagnostic.hpp"

using namespace bondgraph;

namespace {

double magnitude(Weighting w, double f) {
  return std::abs(weighting_response(w, f));
}
/// |actual/expected − 1|: a purely relative error (doctest::Approx adds an absolute scale of 1).
double relative_error(double actual, double expected) {
  return std::abs(actual / expected - 1.0);
}

}  // namespace

TEST_SUITE("comfort") {
  TEST_CASE("Comfort: weighting names round-trip and a bad name lists the valid ones") {
    for (const Weighting w : {Weighting::kNone, Weighting::kWk, Weighting::kWd}) {
      CHECK(parse_weighting(to_string(w)) == w);
    }
    CHECK(std::string(to_string(Weighting::kWk)) == "wk");
    CHECK_THROWS_WITH_AS((void)parse_weighting("wb"),
                         "unknown frequency weighting 'wb': expected none, wk or wd", Error);
    CHECK_THROWS_AS((void)parse_weighting(""), Error);
    CHECK_THROWS_AS((void)parse_weighting("Wk"), Error);  // names are lower case, as printed
  }

  TEST_CASE("Comfort: no weighting is exactly 1") {
    for (const double f : {0.0, 0.01, 1.0, 16.0, 1e4}) {
      const std::complex<double> w = weighting_response(Weighting::kNone, f);
      CHECK(w.real() == 1.0);
      CHECK(w.imag() == 0.0);
    }
  }

  TEST_CASE("Comfort: Wk matches ISO 2631-1 Table 3 to 0.2 %") {
    // Table 3 rounds to three digits (≤ 0.1 % here); the formula gives 0.48247, 0.96721,
    // 1.03637, 0.76872.
    CHECK(relative_error(magnitude(Weighting::kWk, 1.0), 0.482) < 2e-3);
    CHECK(relative_error(magnitude(Weighting::kWk, 4.0), 0.967) < 2e-3);
    CHECK(relative_error(magnitude(Weighting::kWk, 8.0), 1.036) < 2e-3);
    CHECK(relative_error(magnitude(Weighting::kWk, 16.0), 0.769) < 2e-3);
  }

  TEST_CASE("Comfort: Wd matches ISO 2631-1 Table 3 to 0.2 %") {
    CHECK(relative_error(magnitude(Weighting::kWd, 1.0), 1.011) < 2e-3);
    CHECK(relative_error(magnitude(Weighting::kWd, 4.0), 0.512) < 2e-3);
    CHECK(relative_error(magnitude(Weighting::kWd, 8.0), 0.253) < 2e-3);
    CHECK(relative_error(magnitude(Weighting::kWd, 16.0), 0.125) < 5e-3);
    // Wd is flat near 1 Hz: its peak over 0.5–2 Hz is just above 1 (1.0126 at about 1.2 Hz).
    double peak = 0.0;
    for (int i = 50; i <= 200; ++i) peak = std::max(peak, magnitude(Weighting::kWd, 0.01 * i));
    CHECK(peak > 1.0);
    CHECK(peak < 1.02);
  }

  TEST_CASE("Comfort: asymptotes follow from the factors") {
    // Well below f1 only the high pass and the step's DC gain remain: |W| → (f/f1)² (f5/f6)².
    const double step_dc = (2.37 / 3.35) * (2.37 / 3.35);
    for (const double f : {0.005, 0.01}) {
      CHECK(relative_error(magnitude(Weighting::kWk, f), (f / 0.4) * (f / 0.4) * step_dc) < 1e-4);
      CHECK(relative_error(magnitude(Weighting::kWd, f), (f / 0.4) * (f / 0.4)) < 1e-4);
    }
    // Between the transition and the low pass |H_t| → f4/f and H_s → 1: |Wk| ≈ 12.5 Hz/f over
    // 16–50 Hz, |Wd| ≈ 2 Hz/f over 4–40 Hz, each within 3 % (the band limits bend the ends).
    for (const double f : {16.0, 20.0, 25.0, 31.5, 40.0, 50.0}) {
      CAPTURE(f);
      CHECK(relative_error(magnitude(Weighting::kWk, f), 12.5 / f) < 0.03);
    }
    for (const double f : {4.0, 5.0, 8.0, 10.0, 16.0, 20.0, 31.5, 40.0}) {
      CAPTURE(f);
      CHECK(relative_error(magnitude(Weighting::kWd, f), 2.0 / f) < 0.03);
    }
    // Far above f2 the low pass adds two more decades per decade: |W| ∝ f⁻³.
    const double ratio = magnitude(Weighting::kWk, 1e5) / magnitude(Weighting::kWk, 1e4);
    CHECK(relative_error(ratio, 1e-3) < 1e-3);
  }

  TEST_CASE("Comfort: the response is the transfer function on the imaginary axis") {
    for (const Weighting w : {Weighting::kWk, Weighting::kWd}) {
      CHECK(weighting_response(w, 0.0) == std::complex<double>(0.0, 0.0));
      const std::complex<double> pos = weighting_response(w, 3.0);
      const std::complex<double> neg = weighting_response(w, -3.0);
      CHECK(neg.real() == doctest::Approx(pos.real()).epsilon(1e-12));
      CHECK(neg.imag() == doctest::Approx(-pos.imag()).epsilon(1e-12));
    }
    // The high pass's double zero at s = 0 leads by 180° well below f1 (0.0038 rad short of it
    // at 1 mHz); the other factors' phases vanish there.
    for (const Weighting w : {Weighting::kWk, Weighting::kWd}) {
      CHECK(std::abs(std::arg(weighting_response(w, 1e-3)) - M_PI) < 0.01);
    }
    CHECK_THROWS_AS((void)weighting_response(Weighting::kWk, std::nan("")), Error);
    CHECK_THROWS_AS(
        (void)weighting_response(Weighting::kWd, std::numeric_limits<double>::infinity()), Error);
  }

  TEST_CASE("Comfort: Annex C reactions, their overlaps and boundaries") {
    CHECK(comfort_reaction(0.0) == "not uncomfortable");
    CHECK(comfort_reaction(0.3) == "not uncomfortable");
    CHECK(comfort_reaction(0.315) == "a little uncomfortable");  // "less than 0.315" is not
    CHECK(comfort_reaction(0.4) == "a little uncomfortable");
    CHECK(comfort_reaction(0.5) == "a little uncomfortable / fairly uncomfortable");
    CHECK(comfort_reaction(0.6) == "a little uncomfortable / fairly uncomfortable");
    CHECK(comfort_reaction(0.63) == "fairly uncomfortable");  // ranges are [low, high)
    CHECK(comfort_reaction(0.8) == "fairly uncomfortable / uncomfortable");
    CHECK(comfort_reaction(1.0) == "uncomfortable");
    CHECK(comfort_reaction(1.25) == "uncomfortable / very uncomfortable");
    CHECK(comfort_reaction(1.6) == "very uncomfortable");
    CHECK(comfort_reaction(2.0) == "very uncomfortable / extremely uncomfortable");
    CHECK(comfort_reaction(2.5) == "extremely uncomfortable");
    CHECK(comfort_reaction(100.0) == "extremely uncomfortable");
    CHECK(comfort_reaction(std::numeric_limits<double>::infinity()) == "extremely uncomfortable");
    CHECK(comfort_reactions().front().low == 0.0);
    CHECK(std::isinf(comfort_reactions().back().high));
  }

  TEST_CASE("Comfort: a negative or NaN RMS is an error") {
    CHECK_THROWS_WITH_AS((void)comfort_reaction(-0.1),
                         "comfort reaction: the weighted RMS acceleration must be non-negative, "
                         "not -0.1 m/s^2",
                         Error);
    CHECK_THROWS_AS((void)comfort_reaction(std::nan("")), Error);
    CHECK(comfort_reaction(-0.0) == "not uncomfortable");
  }
}
