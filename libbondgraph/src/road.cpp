#include "bondgraph/road.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <random>
#include <string>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/expression.hpp"

namespace bondgraph {

namespace {
constexpr double kN0 = 0.1;  // [cycles/m] reference spatial frequency of ISO 8608
}

double iso8608_gd(char road_class, RoadSpec::Convention convention) {
  if (road_class < 'A' || road_class > 'H') {
    throw Error(std::string("ISO 8608 road class '") + road_class + "': classes are A to H");
  }
  const int index = road_class - 'A';  // A = 0
  if (convention == RoadSpec::Convention::kPaper) {
    const int k = 3 + index;  // class upper bound: 2^(2k−1)·10⁻⁶
    return std::ldexp(1.0, 2 * k - 1) * 1e-6;
  }
  return 16e-6 * std::ldexp(1.0, 2 * index);  // class mean: 16·4^index·10⁻⁶
}

int road_harmonics(const RoadSpec& spec) {
  if (spec.harmonics != 0) return spec.harmonics;
  if (!(spec.length_m > 0.0) || !std::isfinite(spec.length_m))
    throw Error("road length must be positive");
  const double top = spec.n_max > 0.0 ? spec.n_max : kIso8608BandHigh;
  // The fewest i with i/L ≥ top, forgiving the rounding of a product that is a whole number.
  const double n = std::ceil(top * spec.length_m * (1.0 - 1e-12));
  if (!(n <= 1e6)) {
    throw Error("a road of " + format_number(spec.length_m) + " m needs " + format_number(n) +
                " harmonics to reach " + format_number(top) +
                " cycles/m, more than 1000000: give harmonics or n_max, or a shorter length");
  }
  return std::max(1, static_cast<int>(n));
}

RoadProfile::RoadProfile(const RoadSpec& spec)
    : spec_(spec), gd0_(iso8608_gd(spec.road_class, spec.convention)) {
  if (!(spec.length_m > 0.0) || !std::isfinite(spec.length_m))
    throw Error("road length must be positive");
  if (spec.harmonics < 0 || spec.harmonics > 1000000)
    throw Error("road harmonics must be from 1 to 1000000 (or 0: automatic)");
  spec_.harmonics = road_harmonics(spec);
  if (!(spec.waviness > 0.0)) throw Error("road waviness must be positive");
  if (spec.n_max > 0.0 && spec.n_min >= spec.n_max)
    throw Error("road band: n_min must be below n_max");
  const double dn = 1.0 / spec.length_m;
  // Phases from a 64-bit Mersenne Twister, whose sequence the C++ standard fixes, turned into
  // [0, 2π) by integer arithmetic: the same seed gives bit-identical roads on every machine.
  std::mt19937_64 rng(spec.seed);
  for (int i = 1; i <= spec_.harmonics; ++i) {
    const double n = i * dn;
    const double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;
    if ((spec.n_min > 0.0 && n < spec.n_min) || (spec.n_max > 0.0 && n > spec.n_max)) continue;
    n_.push_back(n);
    a_.push_back(std::sqrt(2.0 * psd(n) * dn));
    phi_.push_back(2.0 * M_PI * u);
    k_.push_back(2.0 * M_PI * n);
    c_.push_back(std::polar(a_.back(), phi_.back()));
    index_.push_back(i);
  }
}

double RoadProfile::psd(double n) const {
  return gd0_ * std::pow(n / kN0, -spec_.waviness);
}

// Σ a_i e^{j(k_i x + φ_i)}. The harmonics are consecutive multiples of Δn, so e^{j k_i x} follows
// from its predecessor by one complex multiplication instead of a sine and a cosine; the rotation
// is re-anchored with std::polar every 32 harmonics so that rounding cannot accumulate. x is
// reduced modulo the road length first (the profile repeats after it), which keeps the phase
// accurate on long runs.
std::complex<double> RoadProfile::phasor_sum(double x, bool slope) const {
  const double length = spec_.length_m;
  x = std::fmod(x, length);
  if (x < 0.0) x += length;
  const double theta = 2.0 * M_PI * x / length;  // k_i x = i θ for harmonic number i
  std::complex<double> sum = 0.0;
  const std::complex<double> step = std::polar(1.0, theta);
  std::complex<double> w;
  for (std::size_t i = 0; i < c_.size(); ++i) {
    if (i % 32 == 0) {
      w = std::polar(1.0, std::fmod(static_cast<double>(index_[i]) * theta, 2.0 * M_PI));
    } else {
      w *= step;
    }
    sum += (slope ? c_[i] * k_[i] : c_[i]) * w;
  }
  return sum;
}

double RoadProfile::height(double x) const {
  return phasor_sum(x, false).real();
}

// d/dx Re(c e^{jkx}) = Re(j k c e^{jkx}) = −Im(k c e^{jkx}).
double RoadProfile::slope(double x) const {
  return -phasor_sum(x, true).imag();
}

}  // namespace bondgraph
