#include "bondgraph/road.hpp"

#include <cmath>
#include <random>

#include "bondgraph/diagnostic.hpp"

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

RoadProfile::RoadProfile(const RoadSpec& spec) : spec_(spec), gd0_(iso8608_gd(spec.road_class, spec.convention)) {
  if (!(spec.length_m > 0.0) || !std::isfinite(spec.length_m)) throw Error("road length must be positive");
  if (spec.harmonics < 1 || spec.harmonics > 1000000) throw Error("road harmonics must be from 1 to 1000000");
  if (!(spec.waviness > 0.0)) throw Error("road waviness must be positive");
  if (spec.n_max > 0.0 && spec.n_min >= spec.n_max) throw Error("road band: n_min must be below n_max");
  const double dn = 1.0 / spec.length_m;
  // Phases from a 64-bit Mersenne Twister, whose sequence the C++ standard fixes, turned into
  // [0, 2π) by integer arithmetic: the same seed gives bit-identical roads on every machine.
  std::mt19937_64 rng(spec.seed);
  for (int i = 1; i <= spec.harmonics; ++i) {
    const double n = i * dn;
    const double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;
    if ((spec.n_min > 0.0 && n < spec.n_min) || (spec.n_max > 0.0 && n > spec.n_max)) continue;
    n_.push_back(n);
    a_.push_back(std::sqrt(2.0 * psd(n) * dn));
    phi_.push_back(2.0 * M_PI * u);
    k_.push_back(2.0 * M_PI * n);
  }
}

double RoadProfile::psd(double n) const { return gd0_ * std::pow(n / kN0, -spec_.waviness); }

double RoadProfile::height(double x) const {
  double h = 0.0;
  for (std::size_t i = 0; i < a_.size(); ++i) h += a_[i] * std::cos(k_[i] * x + phi_[i]);
  return h;
}

double RoadProfile::slope(double x) const {
  double s = 0.0;
  for (std::size_t i = 0; i < a_.size(); ++i) s -= a_[i] * k_[i] * std::sin(k_[i] * x + phi_[i]);
  return s;
}

}  // namespace bondgraph
