#pragma once
/// @file
/// ISO 2631-1 frequency weightings and ride-comfort reactions.
///
/// With s = j2πf and ωi = 2π fi, a weighting is W(s) = H_h · H_l · H_t · H_s:
///   band limiting, high pass  H_h = 1 / (1 + √2 ω1/s + (ω1/s)²),  f1 = 0.4 Hz,
///   band limiting, low pass   H_l = 1 / (1 + √2 s/ω2 + (s/ω2)²),  f2 = 100 Hz,
///   a–v transition            H_t = (1 + s/ω3) / (1 + s/(Q4 ω4) + (s/ω4)²),
///   upward step               H_s = (s² + s ω5/Q5 + ω5²) / (s² + s ω6/Q6 + ω6²)
///                                 = (ω5/ω6)² (1 + s/(Q5ω5) + (s/ω5)²) / (1 + s/(Q6ω6) + (s/ω6)²).
/// H_s tends to (f5/f6)² ≈ 0.5 well below f5 and to 1 well above f6; this is the form that
/// reproduces the standard's Table 3 (|Wk| = 0.482 at 1 Hz, 1.036 at 8 Hz). Without the
/// (ω5/ω6)² factor every Wk value above would be twice as large.
///   Wk (vertical, z):      f3 = f4 = 12.5 Hz, Q4 = 0.63,
///                          f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91;
///   Wd (horizontal, x, y): f3 = f4 = 2.0 Hz, Q4 = 0.63, no upward step (H_s = 1).

#include <array>
#include <complex>
#include <cstdint>
#include <string>
#include <string_view>

namespace bondgraph {

/// An ISO 2631-1 frequency weighting for whole-body vibration of a seated person.
enum class Weighting : std::uint8_t {
  kNone,  ///< no weighting: W = 1
  kWk,    ///< vertical (z) acceleration, health and comfort
  kWd,    ///< horizontal (x, y) acceleration, health and comfort
};

/// "none", "wk", "wd".
[[nodiscard]] const char* to_string(Weighting w);
/// The weighting `name` as to_string writes it ("wk"). Throws Error naming the bad value and the
/// valid ones.
[[nodiscard]] Weighting parse_weighting(std::string_view name);

/// Complex weighting W(j 2π f) (band limiting included) at `frequency_hz` [Hz]; kNone gives 1.
/// W(0) = 0 for Wk and Wd; a negative frequency gives the complex conjugate of the positive one.
/// Throws Error for a frequency that is not finite.
[[nodiscard]] std::complex<double> weighting_response(Weighting w, double frequency_hz);

/// One of ISO 2631-1 Annex C's likely reactions: weighted RMS accelerations in [low, high).
struct ComfortReaction {
  double low;         ///< [m/s²] lower bound, included
  double high;        ///< [m/s²] upper bound, excluded; +∞ for the last
  const char* label;  ///< "not uncomfortable" … "extremely uncomfortable"
};

/// The six reactions of ISO 2631-1 Annex C, mildest first. The ranges overlap.
[[nodiscard]] const std::array<ComfortReaction, 6>& comfort_reactions();

/// ISO 2631-1 Annex C likely reactions for a weighted RMS acceleration [m/s²]; the ranges overlap,
/// so every matching label is returned, joined by " / " ("a little uncomfortable / fairly
/// uncomfortable"). Every range is half-open, [low, high): 0.63 is only "fairly uncomfortable",
/// 2.0 is "very uncomfortable / extremely uncomfortable". Throws Error for a negative or NaN value.
[[nodiscard]] std::string comfort_reaction(double weighted_rms);

}  // namespace bondgraph
