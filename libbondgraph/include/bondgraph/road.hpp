#pragma once
/// @file
/// ISO 8608 random road profiles by harmonic superposition.
///
/// h(x) = Σ_{i=1..N} A_i cos(2π n_i x + φ_i),  n_i = i Δn,  Δn = 1/L,
/// A_i = sqrt(2 Gd(n_i) Δn),  Gd(n) = Gd(n0) (n/n0)^(−w),  n0 = 0.1 cycles/m.
/// With w = 2 and the paper's convention this is the paper's Eq. 49:
/// A_i = sqrt(Δn) 2^k 10⁻³ n0/(i Δn), Gd(n0) = 2^(2k−1) 10⁻⁶ m³, k = 3 for class A … 10 for H.

#include <complex>
#include <cstdint>
#include <string>
#include <vector>

namespace bondgraph {

/// The spatial frequencies over which ISO 8608 classifies roads [cycles/m]: from 0.011 to 2.83.
inline constexpr double kIso8608BandLow = 0.011;
inline constexpr double kIso8608BandHigh = 2.83;

struct RoadSpec {
  /// Which Gd(n0) a class letter means.
  enum class Convention : std::uint8_t {
    kPaper,  ///< the class's upper bound, 2^(2k−1)·10⁻⁶ m³ (A: 32e-6), as the paper uses
    kMean,   ///< ISO 8608's geometric class mean (A: 16e-6, B: 64e-6, …)
  };
  char road_class = 'A';  ///< 'A' … 'H'
  Convention convention = Convention::kPaper;
  double length_m = 250.0;  ///< [m] road length L; Δn = 1/L; the profile repeats after L
  /// N, the harmonics n_i = i/L, i = 1..N. 0 (the default) chooses the fewest that reach n_max,
  /// or the top of ISO 8608's classification band (kIso8608BandHigh) when n_max is 0: 708 with
  /// L = 250 m, so that the road covers 0.004 to 2.832 cycles/m. (The paper's road is N = 100,
  /// n up to 0.4 cycles/m: it must say so.)
  int harmonics = 0;
  double waviness = 2.0;    ///< w
  double n_min = 0.0;       ///< [cycles/m] harmonics below are left out (0: none)
  double n_max = 0.0;       ///< [cycles/m] harmonics above are left out (0: none)
  std::uint64_t seed = 1;   ///< the phases' seed: the same seed gives the same road everywhere
};

/// The N that RoadProfile uses for `spec`: spec.harmonics when it is set, else the fewest
/// harmonics i/L that reach n_max (kIso8608BandHigh when n_max is 0). Throws Error when that
/// would take more than 10⁶ (a road of 10⁶ m).
[[nodiscard]] int road_harmonics(const RoadSpec& spec);

/// Gd(n0) [m³] of `road_class` under `convention`. Throws Error for a letter outside A–H.
[[nodiscard]] double iso8608_gd(char road_class, RoadSpec::Convention convention);

class RoadProfile {
 public:
  /// Throws Error for an invalid spec (class, length, harmonics, band).
  explicit RoadProfile(const RoadSpec& spec);

  /// Height [m] at distance x [m].
  [[nodiscard]] double height(double x) const;
  /// dh/dx [m/m] at x.
  [[nodiscard]] double slope(double x) const;

  [[nodiscard]] const std::vector<double>& frequencies() const { return n_; }  ///< [cycles/m]
  [[nodiscard]] const std::vector<double>& amplitudes() const { return a_; }   ///< [m]
  [[nodiscard]] const std::vector<double>& phases() const { return phi_; }     ///< [rad]
  /// The band the profile realises [cycles/m]: its lowest and highest harmonic (0, 0 when the
  /// band keeps none).
  [[nodiscard]] double lowest_frequency() const { return n_.empty() ? 0.0 : n_.front(); }
  [[nodiscard]] double highest_frequency() const { return n_.empty() ? 0.0 : n_.back(); }
  /// The one-sided displacement PSD the profile realises, Gd(n) [m³].
  [[nodiscard]] double psd(double n) const;

 private:
  [[nodiscard]] std::complex<double> phasor_sum(double x, bool slope) const;

  RoadSpec spec_;
  double gd0_ = 0.0;
  std::vector<double> n_, a_, phi_, k_;  // k_ = 2π n_
  std::vector<std::complex<double>> c_;  // a_i e^{jφ_i}
  std::vector<int> index_;               // harmonic number i: n_i = i / L
};

}  // namespace bondgraph
