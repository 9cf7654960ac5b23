#pragma once
/// @file
/// Modal description of a uniform free–free beam (Euler–Bernoulli or Rayleigh), the flexible part
/// of a modal (Karnopp) bond graph: each flexible mode n is a 1-junction with a modal mass m_n, a
/// modal stiffness k_n and, with Kelvin–Voigt damping, a resistance R_n = η k_n; the beam's points
/// are tied to it by transformers whose moduli are the mode shapes there. See docs/truck-study.md.
///
/// Euler–Bernoulli shapes: W_n(x) = cosh βx + cos βx − σ_n (sinh βx + sin βx) with cos βL cosh βL =
/// 1, ∫₀ᴸ W_n² dx = L and ∫₀ᴸ W_n''² dx = β_n⁴ L, so m_n = m' L and k_n = EI β_n⁴ L.
///
/// Rayleigh beam (rotary inertia ρI = m' r²): a Rayleigh–Ritz solution over the two rigid shapes
/// and the first Euler–Bernoulli shapes, with the kinetic energy ½∫(m' ẇ² + m' r² ẇ'²) dx. Its
/// flexible shapes are combinations of Euler–Bernoulli shapes (and of the rigid ones, since rotary
/// inertia couples the slope of pitch to the even modes), orthogonal in the Rayleigh mass inner
/// product.

#include <cstdint>
#include <string_view>
#include <vector>

#include <Eigen/Core>

namespace bondgraph {

enum class BeamTheory : std::uint8_t {
  kEulerBernoulli,  ///< no rotary inertia
  kRayleigh,        ///< rotary inertia m' r², by Rayleigh–Ritz
};

/// How mode shapes are scaled. Physical responses do not depend on it; modal masses do.
enum class ShapeNormalization : std::uint8_t {
  kLength,    ///< ∫₀ᴸ W² dx = L (the classical free–free scaling: W(0) = 2)
  kUnitMass,  ///< modal mass 1 kg
  kUnitEnd,   ///< W(0) = 1
};

/// "euler-bernoulli"/"rayleigh"; throws Error for anything else.
[[nodiscard]] BeamTheory parse_beam_theory(std::string_view name);
/// "length"/"mass"/"end"; throws Error for anything else.
[[nodiscard]] ShapeNormalization parse_shape_normalization(std::string_view name);
[[nodiscard]] const char* to_string(BeamTheory t);
[[nodiscard]] const char* to_string(ShapeNormalization n);

struct BeamProperties {
  double length = 10.0;             ///< [m] L
  double mass = 4350.0;             ///< [kg] total; m' = mass / L
  double EI = 1.05e8;               ///< [N m²] flexural rigidity
  double radius_of_gyration = 0.0;  ///< [m] r of the cross-section (r² = I/A); Rayleigh only
  BeamTheory theory = BeamTheory::kEulerBernoulli;
  /// Rayleigh only: the Rayleigh–Ritz basis holds the rigid shapes and this many
  /// Euler–Bernoulli shapes beyond the modes kept (more converges the kept frequencies further;
  /// the cost grows as the cube of the basis). 0 to 100.
  int extra_ritz_shapes = 12;
};

/// β_n L of the n-th (n ≥ 1) free–free flexible mode: the n-th positive root of cos x cosh x = 1,
/// to machine precision. Throws Error for n < 1.
[[nodiscard]] double free_free_root(int n);

struct FlexibleMode {
  int index = 0;                 ///< n ≥ 1
  double modal_mass = 0.0;       ///< [kg] for the chosen normalisation
  double modal_stiffness = 0.0;  ///< [N/m] likewise
  double omega = 0.0;            ///< [rad/s] undamped natural frequency √(k_n / m_n)
  [[nodiscard]] double frequency_hz() const;
};

/// The first `count` flexible modes of a uniform free–free beam. Immutable.
class FreeFreeBeam {
 public:
  /// Throws Error for non-positive length, mass or EI, a negative radius of gyration, count or
  /// extra_ritz_shapes out of 0 to 100.
  FreeFreeBeam(const BeamProperties& beam, int count,
               ShapeNormalization normalization = ShapeNormalization::kLength);

  [[nodiscard]] const BeamProperties& properties() const { return beam_; }
  [[nodiscard]] const std::vector<FlexibleMode>& modes() const { return modes_; }
  /// W_n(x) of flexible mode n (1-based) at 0 ≤ x ≤ L, in the chosen normalisation.
  [[nodiscard]] double shape(int n, double x) const;
  /// dW_n/dx at x.
  [[nodiscard]] double slope(int n, double x) const;

  /// The shapes in their basis: column n − 1 is W_n = c₀ + c₁ (x − L/2) + Σ_m c_{m+1} E_m(x),
  /// E_m the Euler–Bernoulli shape m with ∫E_m² dx = L (the identity's columns for
  /// Euler–Bernoulli, the Rayleigh–Ritz solution otherwise; β_m L = free_free_root(m)), in the
  /// chosen normalisation.
  [[nodiscard]] const Eigen::MatrixXd& coefficients() const { return coefficients_; }

 private:
  // What Euler–Bernoulli shape m's values need that does not depend on x: β, σ, 1 − σ, 1 + σ.
  struct EbConstants {
    double beta = 0.0;  // [1/m]
    double sigma = 0.0;
    double one_minus_sigma = 0.0;
    double one_plus_sigma = 0.0;
  };
  // Euler–Bernoulli shape m (1-based), ∫W² = L, at x: its value and derivatives of order 1 and 2,
  // all three from one evaluation of the exponentials and the sine and cosine.
  void eb_shape(int m, double x, double (&derivatives)[3]) const;
  // One of them, of order 0, 1 or 2.
  [[nodiscard]] double eb_shape(int m, double x, int derivative) const;
  // Shape n as combination: rigid coefficients (1, x − L/2) then Euler–Bernoulli coefficients.
  [[nodiscard]] double combined(int n, double x, int derivative) const;

  BeamProperties beam_;
  std::vector<EbConstants> basis_;  // the Euler–Bernoulli shapes of the basis, shape m at m − 1
  std::vector<FlexibleMode> modes_;
  Eigen::MatrixXd coefficients_;  // column n − 1: shape n in the basis (2 rigid, then E–B)
};

}  // namespace bondgraph
