#pragma once
/// @file
/// Linear analysis of ẋ = A x + B u + F u̇, y = C x + D u + G u̇: modes, frequency response and
/// the stationary response to a random excitation, computed in the frequency domain (no Monte
/// Carlo). Works for any linear model the derivation produces (EquationSystem::linear()).

#include <complex>
#include <cstddef>
#include <functional>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "bondgraph/equations.hpp"

namespace bondgraph {

/// One eigenvalue of A (for a complex pair, the member with Im λ > 0).
struct Mode {
  std::complex<double> eigenvalue;    ///< λ [1/s]
  double natural_frequency_hz = 0.0;  ///< |λ| / 2π
  double damped_frequency_hz = 0.0;   ///< Im λ / 2π; 0 for a real eigenvalue
  double damping_ratio = 0.0;         ///< −Re λ / |λ|; 1 for a real negative eigenvalue
  bool oscillatory = false;           ///< a complex pair
  std::size_t dominant_state = 0;     ///< the state with the largest |component| of the eigenvector
  Eigen::VectorXcd vector;            ///< right eigenvector over the states, largest component 1
};

struct ModalOptions {
  /// |λ| ≤ zero_tolerance · max(1, max |λ|) counts as a zero eigenvalue (rigid-body motion or a
  /// pure integrator); relative, so that the unit of time does not matter.
  double zero_tolerance = 1e-9;
  /// Per-state weights for Mode::dominant_state: the state with the largest weight·|v_i|² wins.
  /// States have different units (momenta, displacements), so unweighted components mislead;
  /// the stored-energy weights ∂²H/∂x_i² (storage_weights()) compare them as energies. Empty:
  /// unweighted. A mode whose weighted components are all zero falls back to unweighted.
  Eigen::VectorXd state_weights;
};

/// ∂²H/∂x_i² at x = 0 for every state of a linear model (1/m for a momentum, k for a
/// displacement): the weights that make Mode::dominant_state an energy comparison.
[[nodiscard]] Eigen::VectorXd storage_weights(const EquationSystem& system);

struct ModalAnalysis {
  std::vector<Mode> modes;       ///< nonzero eigenvalues, by natural frequency then damping
  std::vector<Mode> zero_modes;  ///< zero eigenvalues, listed apart
};

/// Eigen-analysis of the dense A. A is balanced first (an exact diagonal similarity by powers of
/// two that evens out the rows and columns of states in different units) and each simple
/// eigenvalue is refined by one Newton step with an extended-precision residual, so that
/// eigenvalues far below ‖A‖ keep their relative accuracy (docs/truck-study.md, "Accuracy with
/// many modes"). Throws Error when A is not available densely (more states than
/// DerivationOptions::dense_limit) or the eigensolver fails.
[[nodiscard]] ModalAnalysis modal_analysis(const LinearModel& model,
                                           const ModalOptions& options = {});

/// Frequency response H(j2πf) = C (j2πf I − A)⁻¹ (B + j2πf F) + D + j2πf G. Dense complex LU up
/// to the dense limit, sparse LU beyond. Holds references: the model must outlive it.
class FrequencyResponse {
 public:
  /// Computes the eigenvalues of a dense A once (up to 400 states), to recognise a frequency on
  /// a pole; larger models rely on the solve's non-finite result at an exact pole.
  explicit FrequencyResponse(const LinearModel& model);
  [[nodiscard]] std::size_t outputs() const;
  [[nodiscard]] std::size_t inputs() const;
  /// Every output for the input phasor u = w (one complex amplitude per input) at f [Hz].
  /// Throws Error when j2πf is an eigenvalue of A (the response is unbounded there).
  [[nodiscard]] Eigen::VectorXcd response(double frequency_hz,
                                          const Eigen::VectorXcd& input_phasor) const;
  /// The outputs × inputs matrix H(j2πf).
  [[nodiscard]] Eigen::MatrixXcd matrix(double frequency_hz) const;
  /// The eigenvalues of A for models up to 400 states with a dense A; empty otherwise.
  [[nodiscard]] const Eigen::VectorXcd& poles() const { return poles_; }

 private:
  const LinearModel& model_;
  bool dense_ = false;
  Eigen::MatrixXcd a_;     // dense A balanced, D⁻¹ A D, when the model has it
  Eigen::VectorXd scale_;  // diag D (powers of two)
  Eigen::SparseMatrix<std::complex<double>, Eigen::RowMajor> b_, c_, d_, f_, g_;
  Eigen::VectorXcd poles_;
};

/// One model input driven by a shared scalar excitation s(t):
/// u_k(t) = gain · dⁿs/dtⁿ (t − delay), n = derivative (0, 1 or 2).
/// Two axles on one road are two channels with delays 0 and wheelbase / speed.
struct ExcitationChannel {
  std::size_t input = 0;  ///< index into EquationSystem::inputs()
  double delay = 0.0;     ///< [s]
  int derivative = 0;     ///< 0: s itself; 1: its rate ṡ; 2: s̈
  double gain = 1.0;
};

struct SpectralOptions {
  double f_min = 0.0;  ///< [Hz] lower end of the band
  double f_max = 0.0;  ///< [Hz] upper end; must exceed f_min
  /// |W(f)|² applied to every output (a comfort weighting); empty: none.
  std::function<double(double frequency_hz)> weighting_squared;
  /// Adaptive Gauss–Kronrod (7–15) until every output's variance is within this relative error.
  double relative_tolerance = 1e-7;
  /// The most quadrature intervals, the first ones (the band's grid, the modes' peaks) included;
  /// needing more is an Error.
  std::size_t max_intervals = 200000;
  /// Also return the one-sided output PSDs at these frequencies [Hz] (weighted when a weighting
  /// is set; zero outside the band).
  std::vector<double> psd_frequencies;
};

struct SpectralResult {
  std::vector<double> rms;                ///< per model output: √ of the variance in the band
  std::vector<std::vector<double>> psd;   ///< [output][k] at SpectralOptions::psd_frequencies
  std::size_t intervals = 0;              ///< quadrature intervals used
  double estimated_relative_error = 0.0;  ///< the worst output's
};

/// The stationary variance of every output under a random excitation s whose one-sided PSD is
/// `psd(f)` [unit²/Hz]: σ_y² = ∫ |Σ_k H_yk(j2πf) gain_k (j2πf)^n_k e^(−j2πf τ_k)|² |W(f)|² G_s(f)
/// df over [f_min, f_max]; the delays' cross-spectra are exact. Throws Error for an empty band or
/// channels naming inputs that do not exist.
[[nodiscard]] SpectralResult random_response(const LinearModel& model,
                                             const std::vector<ExcitationChannel>& channels,
                                             const std::function<double(double frequency_hz)>& psd,
                                             const SpectralOptions& options);

/// The steady-state RMS of every output when s is a sum of harmonics
/// s(t) = Σ_i a_i cos(2π f_i t + φ_i): σ_y² = Σ_i a_i²/2 |Σ_k H_yk(j2πf_i) …|² (|W(f_i)|² too).
/// The exact mean-square over a common period of a harmonic road such as RoadProfile's.
[[nodiscard]] std::vector<double> harmonic_response_rms(
    const LinearModel& model, const std::vector<ExcitationChannel>& channels,
    const std::vector<double>& frequencies_hz, const std::vector<double>& amplitudes,
    const std::function<double(double frequency_hz)>& weighting_squared = {});

}  // namespace bondgraph
