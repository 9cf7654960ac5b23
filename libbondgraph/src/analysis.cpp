#include "bondgraph/analysis.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <queue>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SparseLU>
#include <boost/math/quadrature/gauss_kronrod.hpp>

#include "balance.hpp"
#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
using Complex = std::complex<double>;

using detail::balance;
using detail::Balanced;

// The eigenvalues of A (and, when asked for, its right eigenvectors), from the balanced matrix B,
// each refined there by one Newton step: λ + zᵀ(Bx − λx) / (zᵀx) with x the right eigenvector
// and zᵀ the left one (an eigenvector z of Bᵀ for λ), i.e. the two-sided Rayleigh quotient
// zᵀBx / zᵀx. Its error is second order in the eigenvectors' errors, so it is as accurate as the
// residual Bx − λx, which is summed in long double to get below the ε‖B‖ of a double product.
// Eigenvalues that are ill-conditioned (|zᵀx| tiny against ‖z‖‖x‖: multiple or defective ones,
// such as the zero eigenvalue of an integrator behind a free mass) keep QR's value, as does a
// step larger than QR's error could be (a left vector paired with the wrong eigenvalue).
struct Eigenpairs {
  Eigen::VectorXcd values;
  Eigen::MatrixXcd vectors;  // columns, of A (not of B); empty when not asked for
};

Eigenpairs balanced_eigen(const Eigen::MatrixXd& a, bool vectors) {
  Eigenpairs out;
  const Eigen::Index n = a.rows();
  if (n == 0) return out;
  const Balanced b = balance(a);
  const Eigen::EigenSolver<Eigen::MatrixXd> right(b.matrix, true);
  if (right.info() != Eigen::Success) throw Error("error: the eigenvalues of A did not converge");
  out.values = right.eigenvalues();
  const Eigen::MatrixXcd& x = right.eigenvectors();
  const Eigen::EigenSolver<Eigen::MatrixXd> left(b.matrix.transpose(), true);
  if (left.info() == Eigen::Success) {
    using Wide = std::complex<long double>;
    const Eigen::VectorXcd& mu = left.eigenvalues();
    const Eigen::MatrixXcd& z = left.eigenvectors();
    const double bound = 1e-10 * b.matrix.norm();  // QR's error is about n ε ‖B‖
    // B's nonzeros by row, for the residuals.
    std::vector<std::vector<std::pair<Eigen::Index, long double>>> rows(
        static_cast<std::size_t>(n));
    for (Eigen::Index row = 0; row < n; ++row) {
      for (Eigen::Index k = 0; k < n; ++k) {
        if (b.matrix(row, k) != 0.0)
          rows[static_cast<std::size_t>(row)].emplace_back(k, b.matrix(row, k));
      }
    }
    for (Eigen::Index i = 0; i < n; ++i) {
      const Complex lambda = out.values(i);
      Eigen::Index j = 0;  // the eigenvalue of Bᵀ nearest to λ
      (mu.array() - lambda).abs().minCoeff(&j);
      const Complex s = z.col(j).transpose() * x.col(i);
      if (!(z.col(j).norm() * x.col(i).norm() < 1e8 * std::abs(s))) continue;
      Wide numerator = 0.0L;  // zᵀ (B x − λ x)
      for (Eigen::Index row = 0; row < n; ++row) {
        Wide r = -Wide(lambda) * Wide(x(row, i));
        for (const auto& [k, value] : rows[static_cast<std::size_t>(row)])
          r += value * Wide(x(k, i));
        numerator += Wide(z(row, j)) * r;
      }
      const auto delta = static_cast<Complex>(numerator / Wide(s));
      if (std::abs(delta) <= bound) out.values(i) += delta;
    }
  }
  if (vectors) out.vectors = b.scale.asDiagonal() * x;
  return out;
}

// A coefficient that is not finite (a parameter's value overflows it: 1 / 1e-320) leaves the
// eigenvalues and every solve with nothing to work on: said, at the first such entry, before.
void require_finite(const LinearModel& model) {
  const std::pair<const char*, const Eigen::SparseMatrix<double, Eigen::RowMajor>*> matrices[] = {
      {"A", &model.A_sparse}, {"B", &model.B_sparse}, {"C", &model.C_sparse},
      {"D", &model.D_sparse}, {"F", &model.F_sparse}, {"G", &model.G_sparse}};
  for (const auto& [name, m] : matrices) {
    for (Eigen::Index row = 0; row < m->outerSize(); ++row) {
      for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(*m, row); it; ++it) {
        if (std::isfinite(it.value())) continue;
        throw Error(std::string("error: the linear model's ") + name + "(" +
                    std::to_string(it.row()) + ", " + std::to_string(it.col()) + ") is " +
                    format_number(it.value()) +
                    " (rows and columns count from 0, in the order of bgsim equations): a "
                    "parameter's value overflows it; bgsim simulate --solver cvode-bdf names the "
                    "element");
      }
    }
  }
}

}  // namespace

ModalAnalysis modal_analysis(const LinearModel& model, const ModalOptions& options) {
  require_finite(model);
  const auto n = model.A_sparse.rows();
  if (model.A.rows() != n) {
    throw Error("error: modal analysis needs the dense A matrix; this model has " +
                std::to_string(n) + " states, above the dense limit");
  }
  ModalAnalysis result;
  if (n == 0) return result;
  const Eigenpairs eigen = balanced_eigen(model.A, true);
  const Eigen::VectorXcd& lambda = eigen.values;
  const double scale = std::max(1.0, lambda.cwiseAbs().maxCoeff());
  const bool weighted = options.state_weights.size() == n;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Complex l = lambda(i);
    const double magnitude = std::abs(l);
    const bool zero = magnitude <= options.zero_tolerance * scale;
    // A multiple zero eigenvalue may come out as a tiny complex pair: zeros count with their
    // multiplicity, so they are recognised before pairs are halved.
    const bool pair = !zero && std::abs(l.imag()) > 1e-12 * std::max(magnitude, 1e-300);
    if (pair && l.imag() < 0.0) continue;  // keep the upper member of each pair
    Mode mode;
    mode.eigenvalue = pair ? l : Complex(l.real(), 0.0);
    mode.oscillatory = pair;
    mode.natural_frequency_hz = magnitude / kTwoPi;
    mode.damped_frequency_hz = pair ? l.imag() / kTwoPi : 0.0;
    mode.damping_ratio = magnitude > 0.0 ? -l.real() / magnitude : 0.0;
    mode.vector = eigen.vectors.col(i);
    Eigen::Index k = 0;
    mode.vector.cwiseAbs().maxCoeff(&k);
    mode.vector /= mode.vector(k);  // largest component 1
    if (weighted && !zero) {
      // The first state holding at least 90 % of the largest energy share: a momentum and its
      // displacement share an oscillation's energy equally, and the momentum comes first. Zero
      // modes (integrators, rigid motion) keep the unweighted choice: their states store nothing.
      const Eigen::VectorXd energy = options.state_weights.cwiseProduct(mode.vector.cwiseAbs2());
      const double top = energy.maxCoeff();
      if (top > 0.0) {
        for (Eigen::Index i2 = 0; i2 < n; ++i2) {
          if (energy(i2) >= 0.9 * top) {
            k = i2;
            break;
          }
        }
      }
    }
    mode.dominant_state = static_cast<std::size_t>(k);
    if (zero) {
      mode.eigenvalue = 0.0;
      mode.natural_frequency_hz = mode.damped_frequency_hz = mode.damping_ratio = 0.0;
      result.zero_modes.push_back(std::move(mode));
    } else {
      result.modes.push_back(std::move(mode));
    }
  }
  // A multiple zero eigenvalue has a whole eigenspace, and the solver's basis vectors for it can
  // share their largest component; name distinct states, each vector's largest not yet named.
  std::vector<bool> named(static_cast<std::size_t>(n), false);
  for (Mode& z : result.zero_modes) {
    Eigen::Index best = -1;
    for (Eigen::Index i = 0; i < n; ++i) {
      if (!named[static_cast<std::size_t>(i)] &&
          (best < 0 || std::abs(z.vector(i)) > std::abs(z.vector(best))))
        best = i;
    }
    if (best >= 0) {
      z.dominant_state = static_cast<std::size_t>(best);
      named[static_cast<std::size_t>(best)] = true;
    }
  }
  std::stable_sort(result.modes.begin(), result.modes.end(), [](const Mode& a, const Mode& b) {
    if (a.natural_frequency_hz != b.natural_frequency_hz)
      return a.natural_frequency_hz < b.natural_frequency_hz;
    return a.damping_ratio < b.damping_ratio;
  });
  return result;
}

Eigen::VectorXd storage_weights(const EquationSystem& system) {
  const auto n = static_cast<Eigen::Index>(system.states().size());
  Eigen::VectorXd w(n);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    x(i) = 1.0;
    w(i) = 2.0 * system.stored_energy(x);  // H = ½ w x² for a linear law
    x(i) = 0.0;
  }
  return w;
}

FrequencyResponse::FrequencyResponse(const LinearModel& model)
    : model_(model),
      dense_(model.A.rows() == model.A_sparse.rows()),
      b_(model.B_sparse.cast<Complex>()),
      c_(model.C_sparse.cast<Complex>()),
      d_(model.D_sparse.cast<Complex>()),
      f_(model.F_sparse.cast<Complex>()),
      g_(model.G_sparse.cast<Complex>()) {
  require_finite(model);
  if (dense_ && model.A.rows() > 0) {
    // Balanced, as for the eigenvalues: (sI − A)⁻¹ = D (sI − D⁻¹AD)⁻¹ D⁻¹ with D exact powers of
    // two, and the LU's error is then relative to the balanced matrix's norm, not to the 10¹³ of
    // a stiff mode's row (2e-10 of |H| at 5 kHz on the 40-mode truck before, 4e-14 after).
    const Balanced balanced = balance(model.A);
    a_ = balanced.matrix.cast<Complex>();
    scale_ = balanced.scale;
  }
  // The poles, to refuse a frequency on one; an eigen-solve is O(n³) with a large constant, so
  // only for small models (the LU's non-finite result catches an exact pole on the others).
  if (dense_ && model.A.rows() > 0 && model.A.rows() <= 400) {
    try {
      poles_ = balanced_eigen(model.A, false).values;
    } catch (const Error&) {
      // No poles known: the LU's non-finite result still catches an exact one.
    }
  }
}

std::size_t FrequencyResponse::outputs() const {
  return static_cast<std::size_t>(model_.C_sparse.rows());
}
std::size_t FrequencyResponse::inputs() const {
  return static_cast<std::size_t>(model_.B_sparse.cols());
}

Eigen::VectorXcd FrequencyResponse::response(double frequency_hz,
                                             const Eigen::VectorXcd& input_phasor) const {
  const Eigen::Index n = model_.A_sparse.rows();
  if (input_phasor.size() != model_.B_sparse.cols()) {
    throw Error("error: the input phasor has " + std::to_string(input_phasor.size()) +
                " entries for " + std::to_string(model_.B_sparse.cols()) + " inputs");
  }
  const Complex s(0.0, kTwoPi * frequency_hz);
  auto singular = [&]() {
    return Error("error: j2πf is an eigenvalue of A at f = " + std::to_string(frequency_hz) +
                 " Hz: the response is unbounded there");
  };
  // On a pole (to rounding): an undamped mode driven at its frequency.
  // |s − p| ≤ 1e-12 max(1, |p|), squared: no square root per pole per frequency.
  for (Eigen::Index i = 0; i < poles_.size(); ++i) {
    if (std::norm(s - poles_(i)) <= 1e-24 * std::max(1.0, std::norm(poles_(i)))) throw singular();
  }
  Eigen::VectorXcd rhs = b_ * input_phasor;
  if (f_.nonZeros() != 0) rhs += s * (f_ * input_phasor);
  Eigen::VectorXcd x(n);
  if (n == 0) {
    x.resize(0);
  } else if (dense_) {
    // No condition-number test: the states' units (momenta and displacements) leave the matrix
    // badly conditioned, balanced or not, although the solve is accurate; a true pole was
    // recognised above.
    Eigen::MatrixXcd m = -a_;
    m.diagonal().array() += s;
    x = scale_.asDiagonal() *
        Eigen::PartialPivLU<Eigen::MatrixXcd>(m).solve(scale_.cwiseInverse().asDiagonal() * rhs);
  } else {
    Eigen::SparseMatrix<Complex> m = -model_.A_sparse.cast<Complex>();
    for (Eigen::Index i = 0; i < n; ++i) m.coeffRef(i, i) += s;
    m.makeCompressed();
    Eigen::SparseLU<Eigen::SparseMatrix<Complex>> lu;
    lu.compute(m);
    if (lu.info() != Eigen::Success) throw singular();
    x = lu.solve(rhs);
  }
  if (!x.allFinite()) throw singular();
  Eigen::VectorXcd y = c_ * x + d_ * input_phasor;
  if (g_.nonZeros() != 0) y += s * (g_ * input_phasor);
  return y;
}

Eigen::MatrixXcd FrequencyResponse::matrix(double frequency_hz) const {
  const auto m = static_cast<Eigen::Index>(inputs());
  Eigen::MatrixXcd h(static_cast<Eigen::Index>(outputs()), m);
  for (Eigen::Index j = 0; j < m; ++j)
    h.col(j) = response(frequency_hz, Eigen::VectorXcd::Unit(m, j));
  return h;
}

namespace {

// The input phasor of the channels at f for a unit excitation phasor.
Eigen::VectorXcd channel_phasor(const std::vector<ExcitationChannel>& channels, std::size_t inputs,
                                double f) {
  Eigen::VectorXcd w = Eigen::VectorXcd::Zero(static_cast<Eigen::Index>(inputs));
  const double omega = kTwoPi * f;
  for (const ExcitationChannel& c : channels) {
    Complex factor = c.gain * std::exp(Complex(0.0, -omega * c.delay));
    for (int d = 0; d < c.derivative; ++d) factor *= Complex(0.0, omega);
    w(static_cast<Eigen::Index>(c.input)) += factor;
  }
  return w;
}

void check_channels(const LinearModel& model, const std::vector<ExcitationChannel>& channels) {
  for (const ExcitationChannel& c : channels) {
    if (c.input >= static_cast<std::size_t>(model.B_sparse.cols())) {
      throw Error("error: excitation channel names input " + std::to_string(c.input) +
                  " of a model with " + std::to_string(model.B_sparse.cols()) + " inputs");
    }
    if (c.derivative < 0 || c.derivative > 2)
      throw Error("error: excitation channels take derivatives of order 0 to 2");
  }
}

// One Gauss–Kronrod 7–15 interval, every output at once.
struct Interval {
  double a = 0.0, b = 0.0;
  Eigen::VectorXd kronrod, error;
  double score = 0.0;
};

}  // namespace

SpectralResult random_response(const LinearModel& model,
                               const std::vector<ExcitationChannel>& channels,
                               const std::function<double(double)>& psd,
                               const SpectralOptions& options) {
  if (!(options.f_max > options.f_min) || !(options.f_min >= 0.0)) {
    throw Error("error: the frequency band must satisfy 0 <= f_min < f_max, got [" +
                std::to_string(options.f_min) + ", " + std::to_string(options.f_max) + "] Hz");
  }
  check_channels(model, channels);
  const FrequencyResponse fr(model);
  const auto outputs = static_cast<Eigen::Index>(fr.outputs());
  auto integrand = [&](double f) -> Eigen::VectorXd {
    const double g = psd(f) * (options.weighting_squared ? options.weighting_squared(f) : 1.0);
    if (g == 0.0) return Eigen::VectorXd::Zero(outputs);
    return fr.response(f, channel_phasor(channels, fr.inputs(), f)).cwiseAbs2() * g;
  };

  using Rule = boost::math::quadrature::gauss_kronrod<double, 15>;
  using Gauss = boost::math::quadrature::gauss<double, 7>;
  auto evaluate = [&](double a, double b) {
    Interval iv;
    iv.a = a;
    iv.b = b;
    const double mid = (a + b) / 2.0;
    const double half = (b - a) / 2.0;
    const auto& x = Rule::abscissa();
    const auto& wk = Rule::weights();
    const auto& wg = Gauss::weights();
    Eigen::VectorXd centre = integrand(mid);
    Eigen::VectorXd k = centre * wk[0];
    Eigen::VectorXd g = centre * wg[0];
    for (std::size_t i = 1; i < x.size(); ++i) {
      const Eigen::VectorXd sum = integrand(mid - half * x[i]) + integrand(mid + half * x[i]);
      k += sum * wk[i];
      if (i % 2 == 0) g += sum * wg[i / 2];
    }
    iv.kronrod = k * half;
    iv.error = ((k - g) * half).cwiseAbs();
    return iv;
  };

  // Breakpoints: the band, a logarithmic grid, and each lightly damped mode's peak and
  // half-power points, so that no resonance falls between the first nodes.
  std::vector<double> points = {options.f_min, options.f_max};
  const double f_low = std::max(options.f_min, options.f_max * 1e-6);
  if (f_low > options.f_min) points.push_back(f_low);
  const int decades = static_cast<int>(std::ceil(std::log10(options.f_max / f_low) * 8.0));
  for (int i = 1; i < decades; ++i)
    points.push_back(f_low * std::pow(options.f_max / f_low, double(i) / decades));
  // The poles the frequency response already found (small dense models): a pair λ = −ζω ± jω_d
  // peaks at ω_d with half-power half-width ζω = −Re λ.
  const Eigen::VectorXcd& poles = fr.poles();
  for (Eigen::Index i = 0; i < poles.size(); ++i) {
    if (!(poles(i).imag() > 0.0)) continue;
    const double bandwidth = std::max(-poles(i).real(), 1e-6 * std::abs(poles(i))) / kTwoPi;
    for (const double k : {-3.0, -1.0, 0.0, 1.0, 3.0}) {
      const double f = poles(i).imag() / kTwoPi + k * bandwidth;
      if (f > options.f_min && f < options.f_max) points.push_back(f);
    }
  }
  std::sort(points.begin(), points.end());
  points.erase(std::unique(points.begin(), points.end()), points.end());
  // The budget bounds the first intervals too (a model of many modes has five a mode), before
  // any is evaluated.
  if (points.size() - 1 > options.max_intervals) {
    throw Error("error: the spectral integral needs " + std::to_string(points.size() - 1) +
                " intervals to start (the band's grid and each lightly damped mode's peak), more "
                "than the " +
                std::to_string(options.max_intervals) + " of SpectralOptions::max_intervals");
  }

  Eigen::VectorXd total = Eigen::VectorXd::Zero(outputs);
  Eigen::VectorXd total_error = Eigen::VectorXd::Zero(outputs);
  auto score = [&](const Interval& iv) {
    double s = 0.0;
    for (Eigen::Index i = 0; i < outputs; ++i)
      s = std::max(s, iv.error(i) / std::max(std::abs(total(i)), 1e-300));
    return s;
  };
  auto less = [](const Interval& l, const Interval& r) { return l.score < r.score; };
  std::priority_queue<Interval, std::vector<Interval>, decltype(less)> queue(less);
  std::vector<Interval> initial;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    initial.push_back(evaluate(points[i], points[i + 1]));
    total += initial.back().kronrod;
    total_error += initial.back().error;
  }
  for (Interval& iv : initial) {
    iv.score = score(iv);
    queue.push(std::move(iv));
  }
  auto worst = [&]() {
    double w = 0.0;
    for (Eigen::Index i = 0; i < outputs; ++i) {
      if (total(i) > 0.0) w = std::max(w, total_error(i) / total(i));
    }
    return w;
  };
  std::size_t count = queue.size();
  while (!queue.empty() && worst() > options.relative_tolerance) {
    if (count >= options.max_intervals) {
      throw Error("error: the spectral integral did not converge within " +
                  std::to_string(options.max_intervals) + " intervals (relative error " +
                  std::to_string(worst()) + ")");
    }
    Interval top = queue.top();
    queue.pop();
    total -= top.kronrod;
    total_error -= top.error;
    const double mid = (top.a + top.b) / 2.0;
    for (auto [a, b] : {std::pair{top.a, mid}, std::pair{mid, top.b}}) {
      Interval half = evaluate(a, b);
      total += half.kronrod;
      total_error += half.error;
      half.score = score(half);
      queue.push(std::move(half));
    }
    ++count;
  }

  SpectralResult result;
  result.intervals = count;
  result.estimated_relative_error = worst();
  result.rms.resize(static_cast<std::size_t>(outputs));
  for (Eigen::Index i = 0; i < outputs; ++i)
    result.rms[static_cast<std::size_t>(i)] = std::sqrt(std::max(0.0, total(i)));
  if (!options.psd_frequencies.empty()) {
    result.psd.assign(static_cast<std::size_t>(outputs),
                      std::vector<double>(options.psd_frequencies.size()));
    for (std::size_t k = 0; k < options.psd_frequencies.size(); ++k) {
      const double f = options.psd_frequencies[k];
      if (f < options.f_min || f > options.f_max) continue;  // outside the band: zero
      const Eigen::VectorXd v = integrand(f);
      for (Eigen::Index i = 0; i < outputs; ++i) result.psd[static_cast<std::size_t>(i)][k] = v(i);
    }
  }
  return result;
}

std::vector<double> harmonic_response_rms(const LinearModel& model,
                                          const std::vector<ExcitationChannel>& channels,
                                          const std::vector<double>& frequencies_hz,
                                          const std::vector<double>& amplitudes,
                                          const std::function<double(double)>& weighting_squared) {
  if (frequencies_hz.size() != amplitudes.size())
    throw Error("error: harmonics need one amplitude per frequency");
  check_channels(model, channels);
  const FrequencyResponse fr(model);
  Eigen::VectorXd variance = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(fr.outputs()));
  for (std::size_t i = 0; i < frequencies_hz.size(); ++i) {
    const double f = frequencies_hz[i];
    const double w = weighting_squared ? weighting_squared(f) : 1.0;
    variance += fr.response(f, channel_phasor(channels, fr.inputs(), f)).cwiseAbs2() *
                (amplitudes[i] * amplitudes[i] / 2.0 * w);
  }
  std::vector<double> rms(static_cast<std::size_t>(variance.size()));
  for (Eigen::Index i = 0; i < variance.size(); ++i)
    rms[static_cast<std::size_t>(i)] = std::sqrt(variance(i));
  return rms;
}

}  // namespace bondgraph
