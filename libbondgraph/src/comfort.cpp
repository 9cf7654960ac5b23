#include "bondgraph/comfort.hpp"

#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>

#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

namespace {

using Complex = std::complex<double>;

constexpr double kRadPerHz = 2.0 * std::numbers::pi;  // ω per Hz
constexpr double kF1 = 0.4;    // [Hz] band limit, high pass
constexpr double kF2 = 100.0;  // [Hz] band limit, low pass

struct WeightingParameters {
  double f3, f4, q4;      // a–v transition [Hz, Hz, –]
  bool step;              // whether there is an upward step
  double f5, q5, f6, q6;  // upward step [Hz, –, Hz, –]
};

constexpr WeightingParameters kWkParameters{12.5, 12.5, 0.63, true, 2.37, 0.91, 3.35, 0.91};
constexpr WeightingParameters kWdParameters{2.0, 2.0, 0.63, false, 0.0, 0.0, 0.0, 0.0};

// s² + s ω/Q + ω²: every factor is written as a ratio of these monic polynomials, so s = 0
// needs no special case.
Complex monic(Complex s, double omega, double q) {
  return s * s + s * (omega / q) + omega * omega;
}

Complex weighting(const WeightingParameters& p, double frequency_hz) {
  const Complex s(0.0, kRadPerHz * frequency_hz);
  const double w1 = kRadPerHz * kF1, w2 = kRadPerHz * kF2, w3 = kRadPerHz * p.f3, w4 = kRadPerHz * p.f4;
  // Butterworth (Q = 1/√2) band limits.
  const Complex hh = s * s / monic(s, w1, std::numbers::sqrt2 / 2.0);
  const Complex hl = w2 * w2 / monic(s, w2, std::numbers::sqrt2 / 2.0);
  // (1 + s/ω3) / (1 + s/(Q4 ω4) + (s/ω4)²) = (ω4²/ω3) (s + ω3) / (s² + s ω4/Q4 + ω4²).
  const Complex ht = (w4 * w4 / w3) * (s + w3) / monic(s, w4, p.q4);
  Complex w = hh * hl * ht;
  if (p.step) {
    // (s² + s ω5/Q5 + ω5²) / (s² + s ω6/Q6 + ω6²): gain (f5/f6)² at 0, 1 at ∞ (Table 3's form).
    w *= monic(s, kRadPerHz * p.f5, p.q5) / monic(s, kRadPerHz * p.f6, p.q6);
  }
  return w;
}

std::string format(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

}  // namespace

const char* to_string(Weighting w) {
  switch (w) {
    case Weighting::kNone: return "none";
    case Weighting::kWk: return "wk";
    case Weighting::kWd: return "wd";
  }
  return "none";
}

Weighting parse_weighting(std::string_view name) {
  for (const Weighting w : {Weighting::kNone, Weighting::kWk, Weighting::kWd}) {
    if (name == to_string(w)) return w;
  }
  throw Error("unknown frequency weighting '" + std::string(name) + "': expected none, wk or wd");
}

Complex weighting_response(Weighting w, double frequency_hz) {
  if (!std::isfinite(frequency_hz)) {
    throw Error("frequency weighting: the frequency must be finite, not " + format(frequency_hz) +
                " Hz");
  }
  switch (w) {
    case Weighting::kNone: return {1.0, 0.0};
    case Weighting::kWk: return weighting(kWkParameters, frequency_hz);
    case Weighting::kWd: return weighting(kWdParameters, frequency_hz);
  }
  return {1.0, 0.0};
}

const std::array<ComfortReaction, 6>& comfort_reactions() {
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  static const std::array<ComfortReaction, 6> reactions{{
      {0.0, 0.315, "not uncomfortable"},
      {0.315, 0.63, "a little uncomfortable"},
      {0.5, 1.0, "fairly uncomfortable"},
      {0.8, 1.6, "uncomfortable"},
      {1.25, 2.5, "very uncomfortable"},
      {2.0, kInf, "extremely uncomfortable"},
  }};
  return reactions;
}

std::string comfort_reaction(double weighted_rms) {
  if (std::isnan(weighted_rms) || weighted_rms < 0.0) {
    throw Error("comfort reaction: the weighted RMS acceleration must be non-negative, not " +
                format(weighted_rms) + " m/s^2");
  }
  std::string out;
  for (const ComfortReaction& r : comfort_reactions()) {
    // The last range is open above: +∞ is "extremely uncomfortable" too.
    if (weighted_rms >= r.low && (weighted_rms < r.high || std::isinf(r.high))) {
      if (!out.empty()) out += " / ";
      out += r.label;
    }
  }
  return out;
}

}  // namespace bondgraph
