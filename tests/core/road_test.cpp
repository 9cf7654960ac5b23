#include "bondgraph/road.hpp"

#include <cmath>
#include <complex>
#include <random>

#include <doctest/doctest.h>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/parser.hpp"
#include "test_util.hpp"

using namespace bondgraph;

TEST_CASE("Road: class limits and means map to Gd(n0)") {
  using C = RoadSpec::Convention;
  // Paper (class upper bounds): 2^(2k−1)·10⁻⁶ with k = 3 for A: 32, 128, 512, 2048 ·10⁻⁶.
  CHECK(iso8608_gd('A', C::kPaper) == 32e-6);
  CHECK(iso8608_gd('B', C::kPaper) == 128e-6);
  CHECK(iso8608_gd('C', C::kPaper) == 512e-6);
  CHECK(iso8608_gd('D', C::kPaper) == 2048e-6);
  // ISO 8608 geometric class means: 16, 64, 256, 1024, 4096 ·10⁻⁶.
  CHECK(iso8608_gd('A', C::kMean) == 16e-6);
  CHECK(iso8608_gd('B', C::kMean) == 64e-6);
  CHECK(iso8608_gd('E', C::kMean) == 4096e-6);
  CHECK_THROWS_WITH_AS((void)iso8608_gd('I', C::kPaper),
                       "ISO 8608 road class 'I': classes are A to H", Error);
}

TEST_CASE("Road: amplitudes are the paper's Eq. 49 with the i = 0 term skipped") {
  RoadSpec spec;  // class A, paper convention, L = 250 m
  spec.harmonics = 100;  // the paper's N
  const RoadProfile road(spec);
  REQUIRE(road.amplitudes().size() == 100);
  const double dn = 1.0 / 250.0;
  for (int i = 1; i <= 100; ++i) {
    // A_i = sqrt(Δn) · 2^k · 10⁻³ · n0/(i Δn), k = 3
    const double eq49 = std::sqrt(dn) * 8.0 * 1e-3 * (0.1 / (i * dn));
    CHECK(road.amplitudes()[static_cast<std::size_t>(i - 1)] ==
          doctest::Approx(eq49).epsilon(1e-14));
  }
  CHECK(road.frequencies().back() == doctest::Approx(0.4));
}

TEST_CASE("Road: the periodogram of a sampled profile is Gd(n) at every harmonic") {
  RoadSpec spec;
  spec.road_class = 'C';
  spec.convention = RoadSpec::Convention::kMean;
  spec.seed = 42;
  const RoadProfile road(spec);
  const int m = 8192;  // samples over one road length: the profile is periodic in L
  const double dx = spec.length_m / m;
  std::vector<double> h(m);
  for (int k = 0; k < m; ++k) h[static_cast<std::size_t>(k)] = road.height(k * dx);
  const double dn = 1.0 / spec.length_m;
  double worst = 0.0;
  const int harmonics = road_harmonics(spec);
  REQUIRE(harmonics == 708);
  for (int i = 1; i <= harmonics; ++i) {
    std::complex<double> x = 0.0;
    for (int k = 0; k < m; ++k)
      x += h[static_cast<std::size_t>(k)] * std::polar(1.0, -2.0 * M_PI * i * k / m);
    const double amplitude = 2.0 * std::abs(x) / m;
    const double periodogram = amplitude * amplitude / (2.0 * dn);  // one-sided PSD estimate [m³]
    worst = std::max(worst, std::abs(periodogram / road.psd(i * dn) - 1.0));
  }
  // Exact to rounding: each harmonic falls on one DFT bin. Tolerance for 8192-term sums.
  CHECK(worst < 1e-9);
  // And Gd(n) itself: Gd(n0) (n/n0)^-2 with Gd(n0) = 256e-6 for class C (mean).
  CHECK(road.psd(0.1) == doctest::Approx(256e-6));
  CHECK(road.psd(0.2) == doctest::Approx(64e-6));
}

TEST_CASE("Road: by default the harmonics reach the top of ISO 8608's classification band") {
  // ISO 8608 classifies over 0.011 to 2.83 cycles/m. With Δn = 1/L and N = ceil(2.83 L) the
  // road's harmonics cover it: 1/250 = 0.004 to 708/250 = 2.832 cycles/m.
  RoadSpec spec;
  const RoadProfile road(spec);
  CHECK(road.frequencies().size() == 708);
  CHECK(road.lowest_frequency() == 1.0 / 250.0);
  CHECK(road.highest_frequency() == 708.0 / 250.0);
  CHECK(road.lowest_frequency() <= kIso8608BandLow);
  CHECK(road.highest_frequency() >= kIso8608BandHigh);
  // The fewest that reach the top: 283 over 100 m reach 2.83 exactly (no 284th for rounding).
  spec.length_m = 100.0;
  CHECK(road_harmonics(spec) == 283);
  CHECK(RoadProfile(spec).highest_frequency() == doctest::Approx(2.83).epsilon(1e-15));
  // An n_max of its own: the fewest that reach it, and none above it.
  spec.n_max = 1.005;
  CHECK(road_harmonics(spec) == 101);
  CHECK(RoadProfile(spec).highest_frequency() == doctest::Approx(1.0).epsilon(1e-15));
  // Harmonics given are kept: the paper's 100 over 250 m stop at 0.4 cycles/m.
  RoadSpec paper;
  paper.harmonics = 100;
  CHECK(road_harmonics(paper) == 100);
  CHECK(RoadProfile(paper).highest_frequency() == doctest::Approx(0.4));
  // The first 100 harmonics of the default road are the paper road's: same phases, same
  // amplitudes (the phases are drawn in harmonic order).
  const RoadProfile wide{RoadSpec{}}, narrow(paper);
  for (std::size_t i = 0; i < 100; ++i) {
    CHECK(wide.phases()[i] == narrow.phases()[i]);
    CHECK(wide.amplitudes()[i] == narrow.amplitudes()[i]);
  }
  // A road so long that the band would need more than 10⁶ harmonics is refused, not built.
  RoadSpec huge;
  huge.length_m = 1e6;
  CHECK_THROWS_WITH_AS((void)RoadProfile(huge),
                       "a road of 1e+06 m needs 2830000 harmonics to reach 2.83 cycles/m, more "
                       "than 1000000: give harmonics or n_max, or a shorter length",
                       Error);
}

TEST_CASE("Road: the same seed gives the same road, on every machine") {
  // The phases come from std::mt19937_64, whose sequence the C++ standard fixes: its 10000th
  // output from the default seed is 9981545732273789042 on every conforming library.
  std::mt19937_64 reference;
  reference.discard(9999);
  CHECK(reference() == 9981545732273789042ULL);
  RoadSpec a, b;
  a.seed = b.seed = 7;
  const RoadProfile r1(a), r2(b);
  CHECK(r1.phases() == r2.phases());
  CHECK(r1.height(123.4) == r2.height(123.4));
  b.seed = 8;
  CHECK(RoadProfile(b).phases() != r1.phases());
  // A band keeps the phases of the harmonics it keeps.
  RoadSpec banded = a;
  banded.n_min = 0.2;
  const RoadProfile r3(banded);
  CHECK(r3.phases().front() == r1.phases()[49]);
}

TEST_CASE("Road: signals in the language — profile, delayed rear axle, exact rate") {
  SourceManager sources;
  const Model m = parse_model(
      "bondgraph 1\n"
      "param v = 72 [km/h]\n"
      "param wheelbase = 2.8 [m]\n"
      "input front = iso8608(class = B, speed = v, seed = 3, convention = mean)\n"
      "input rear = delay(front, wheelbase / v)\n"
      "input front_rate = rate(front)\n"
      "input twice = 2 * rear + t\n"
      "input twice_rate = rate(twice)\n"
      "param per_s = 1 [1/s]\n"  // a road height is a displacement; a flow source takes a velocity
      "Sf a = per_s * front\nSf b = per_s * rear\nSf c = front_rate\nSf d = twice_rate\n"
      "0 j\nC k = 1\nbond a -> j\nbond b -> j\nbond c -> j\nbond d -> j\nbond j -> k\n",
      "m.bg", sources);
  const EquationSystem s = test::derive(m.graph);
  const InputFunction u = signal_inputs(m, s);
  RoadSpec spec;
  spec.road_class = 'B';
  spec.convention = RoadSpec::Convention::kMean;
  spec.seed = 3;
  const RoadProfile road(spec);
  const double v = 20.0, delay = 2.8 / 20.0;
  std::vector<double> values(4), plus(4), minus(4);
  for (double t : {0.0, 0.37, 1.5, 7.25}) {
    u(t, values);
    CHECK(values[0] == doctest::Approx(road.height(v * t)).epsilon(1e-14));
    CHECK(values[1] == doctest::Approx(road.height(v * (t - delay))).epsilon(1e-14));
    const double h = 1e-6;
    u(t + h, plus);
    u(t - h, minus);
    CHECK(values[2] == doctest::Approx((plus[0] - minus[0]) / (2 * h)).epsilon(1e-6));
    CHECK(values[3] == doctest::Approx(2.0 * v * road.slope(v * (t - delay)) + 1.0).epsilon(1e-12));
  }
}

TEST_CASE("Road: mistakes in a road signal are located errors") {
  SourceManager sources;
  try {
    (void)parse_model("bondgraph 1\ninput z = iso8608(class = J, seed = 1, lenght = 100)\n", "m.bg",
                      sources);
    FAIL("expected errors");
  } catch (const ModelError& e) {
    CHECK(sources.render(e.diagnostics()) ==
          "m.bg:2:19: error: iso8608 class must be a letter from A to H, got 'J'\n"
          "  input z = iso8608(class = J, seed = 1, lenght = 100)\n"
          "                    ^\n"
          "m.bg:2:40: error: iso8608: unknown setting 'lenght'; did you mean 'length'?; settings "
          "are: class, speed, "
          "seed, length, harmonics, waviness, n_min, n_max, convention\n"
          "  input z = iso8608(class = J, seed = 1, lenght = 100)\n"
          "                                         ^\n"
          "m.bg:2:11: error: iso8608 needs the vehicle speed: iso8608(class = A, speed = 100 "
          "[km/h])\n"
          "  input z = iso8608(class = J, seed = 1, lenght = 100)\n"
          "            ^\n");
  }
}

TEST_CASE("Road: setting the speed of every road through the parameter its speed names") {
  SourceManager sources;
  const std::string text =
      "bondgraph 1\n"
      "param v = 72 [km/h]\n"
      "param wheelbase = 2.8 [m]\n"
      "input front = iso8608(class = B, speed = v, seed = 3)\n"
      "input rear = delay(front, wheelbase / v)\n"
      "input other = iso8608(class = C, speed = v, seed = 4)\n"
      "param per_s = 1 [1/s]\n"
      "Sf a = per_s * front\nSf b = per_s * rear\nSf c = per_s * other\n"
      "0 j\nC k = 1\nbond a -> j\nbond b -> j\nbond c -> j\nbond j -> k\n";
  const Model m = parse_model(text, "m.bg", sources);
  REQUIRE(m.signals.size() == 3);
  CHECK(m.signals[0].speed_parameter == "v");
  // Two roads on one parameter: one override, the speed written exactly.
  const auto set = road_speed_overrides(m, 25.0 / 0.9);
  REQUIRE(set.size() == 1);
  CHECK(set[0].first == "v");
  ParseOptions options;
  options.overrides = set;
  const Model fast = parse_model(text, "m.bg", sources, options);
  CHECK(fast.signals[0].speed == 25.0 / 0.9);
  CHECK(fast.signals[2].speed == 25.0 / 0.9);
  // The delay follows: wheelbase / v at the new speed.
  const EquationSystem s = test::derive(fast.graph);
  const InputFunction u = signal_inputs(fast, s);
  RoadSpec spec;
  spec.road_class = 'B';
  spec.seed = 3;
  const RoadProfile road(spec);
  std::vector<double> values(3);
  u(1.25, values);
  const double speed = 25.0 / 0.9;
  CHECK(values[1] == doctest::Approx(road.height(speed * (1.25 - 2.8 / speed))).epsilon(1e-13));

  // A speed that is not one parameter: which delays follow it cannot be known; located.
  const Model literal = parse_model(
      "bondgraph 1\ninput z = iso8608(class = A, speed = 20 [m/s])\ninput zd = rate(z)\n"
      "Sf a = zd\nC k = 1\n"
      "bond a -> k\n",
      "lit.bg", sources);
  CHECK(literal.signals[0].speed_parameter.empty());
  try {
    (void)road_speed_overrides(literal, 10.0);
    FAIL("expected a located error");
  } catch (const ModelError& e) {
    REQUIRE(e.diagnostics().size() == 1);
    CHECK(e.diagnostics()[0].location.line == 2);
    CHECK(e.diagnostics()[0].message.find("the road 'z' takes its speed from an expression") == 0);
  }
  const Model no_road =
      parse_model("bondgraph 1\nSe a = 1\nC k = 1\nbond a -> k\n", "none.bg", sources);
  CHECK_THROWS_AS((void)road_speed_overrides(no_road, 10.0), Error);
  CHECK_THROWS_AS((void)road_speed_overrides(m, -1.0), Error);
}
