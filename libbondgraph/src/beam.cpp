#include "bondgraph/beam.hpp"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include <Eigen/Eigenvalues>
#include <boost/math/quadrature/gauss.hpp>

#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

BeamTheory parse_beam_theory(std::string_view name) {
  if (name == "euler-bernoulli") return BeamTheory::kEulerBernoulli;
  if (name == "rayleigh") return BeamTheory::kRayleigh;
  throw Error("error: beam theory '" + std::string(name) +
              "' is unknown; use 'euler-bernoulli' or 'rayleigh'");
}

ShapeNormalization parse_shape_normalization(std::string_view name) {
  if (name == "length") return ShapeNormalization::kLength;
  if (name == "mass") return ShapeNormalization::kUnitMass;
  if (name == "end") return ShapeNormalization::kUnitEnd;
  throw Error(
      "error: mode-shape normalisation '" + std::string(name) +
      "' is unknown; use 'length' (∫W² dx = L), 'mass' (modal mass 1 kg) or 'end' (W(0) = 1)");
}

const char* to_string(BeamTheory t) {
  return t == BeamTheory::kRayleigh ? "rayleigh" : "euler-bernoulli";
}

const char* to_string(ShapeNormalization n) {
  switch (n) {
    case ShapeNormalization::kLength: return "length";
    case ShapeNormalization::kUnitMass: return "mass";
    case ShapeNormalization::kUnitEnd: return "end";
  }
  return "length";
}

double FlexibleMode::frequency_hz() const {
  return omega / (2.0 * std::numbers::pi);
}

double free_free_root(int n) {
  if (n < 1) throw Error("error: free-free mode numbers start at 1, got " + std::to_string(n));
  // cos x cosh x = 1  ⇔  g(x) = cos x − 1/cosh x = 0; the root lies within 0.02 of (2n+1)π/2 and g
  // is monotone there, so Newton from that guess converges quadratically.
  double x = (2.0 * n + 1.0) * std::numbers::pi / 2.0;
  for (int it = 0; it < 50; ++it) {
    const double g = std::cos(x) - 1.0 / std::cosh(x);
    const double dg = -std::sin(x) + std::tanh(x) / std::cosh(x);
    const double step = g / dg;
    x -= step;
    if (std::abs(step) <= 1e-16 * x) break;
  }
  return x;
}

namespace {

// Composite Gauss–Legendre nodes and weights on [0, L]: exact far beyond the polynomial degree
// the shapes need (a 20-point rule per panel, enough panels for the highest wavenumber).
void quadrature(double length, int panels, std::vector<double>& nodes,
                std::vector<double>& weights) {
  using Rule = boost::math::quadrature::gauss<double, 20>;
  const auto& abscissa = Rule::abscissa();  // non-negative half of the symmetric rule
  const auto& weight = Rule::weights();
  const double h = length / panels;
  for (int p = 0; p < panels; ++p) {
    const double mid = (p + 0.5) * h;
    for (std::size_t i = 0; i < abscissa.size(); ++i) {
      const double dx = abscissa[i] * h / 2.0;
      const double w = weight[i] * h / 2.0;
      if (abscissa[i] == 0.0) {
        nodes.push_back(mid);
        weights.push_back(w);
      } else {
        nodes.push_back(mid - dx);
        weights.push_back(w);
        nodes.push_back(mid + dx);
        weights.push_back(w);
      }
    }
  }
}

}  // namespace

void FreeFreeBeam::eb_shape(int m, double x, double (&derivatives)[3]) const {
  const EbConstants& k = basis_[static_cast<std::size_t>(m - 1)];
  const double beta = k.beta;
  const double b = beta * x;
  const double grow = k.one_minus_sigma * std::exp(b);
  const double decay = k.one_plus_sigma * std::exp(-b);
  const double h0 = (grow + decay) / 2.0;  // cosh βx − σ sinh βx
  const double h1 = (grow - decay) / 2.0;  // sinh βx − σ cosh βx
  const double c = std::cos(b);
  const double s = std::sin(b);
  derivatives[0] = h0 + c - k.sigma * s;
  derivatives[1] = beta * (h1 - s - k.sigma * c);
  derivatives[2] = beta * beta * (h0 - c + k.sigma * s);
}

double FreeFreeBeam::eb_shape(int m, double x, int derivative) const {
  double derivatives[3];
  eb_shape(m, x, derivatives);
  return derivatives[derivative < 2 ? derivative : 2];
}

double FreeFreeBeam::combined(int n, double x, int derivative) const {
  const auto col = coefficients_.col(n - 1);
  double v = 0.0;
  if (derivative == 0) v = col(0) + col(1) * (x - beam_.length / 2.0);
  if (derivative == 1) v = col(1);
  for (Eigen::Index m = 2; m < col.size(); ++m) {
    if (col(m) != 0.0) v += col(m) * eb_shape(static_cast<int>(m - 1), x, derivative);
  }
  return v;
}

FreeFreeBeam::FreeFreeBeam(const BeamProperties& beam, int count, ShapeNormalization normalization)
    : beam_(beam) {
  if (!(beam.length > 0.0) || !(beam.mass > 0.0) || !(beam.EI > 0.0)) {
    throw Error("error: beam length, mass and EI must be positive");
  }
  if (!(beam.radius_of_gyration >= 0.0))
    throw Error("error: beam radius of gyration must be zero or positive");
  if (count < 0 || count > 100)
    throw Error("error: the number of flexible modes must be 0 to 100, got " +
                std::to_string(count));
  const bool rayleigh = beam.theory == BeamTheory::kRayleigh && beam.radius_of_gyration > 0.0;
  if (beam.extra_ritz_shapes < 0 || beam.extra_ritz_shapes > 100)
    throw Error("error: the extra Rayleigh-Ritz shapes must be 0 to 100, got " +
                std::to_string(beam.extra_ritz_shapes));
  const int basis = rayleigh ? count + beam.extra_ritz_shapes : count;
  for (int m = 1; m <= basis; ++m) {
    EbConstants k;
    k.beta = free_free_root(m) / beam.length;
    const double bl = k.beta * beam.length;
    // σ = (cosh βL − cos βL)/(sinh βL − sin βL) is 1 − O(e^−βL); the hyperbolic part
    // cosh βx − σ sinh βx is written with exponentials so that it never cancels catastrophically.
    const double denominator = std::sinh(bl) - std::sin(bl);
    k.sigma = (std::cosh(bl) - std::cos(bl)) / denominator;
    k.one_minus_sigma = (std::cos(bl) - std::sin(bl) - std::exp(-bl)) / denominator;
    k.one_plus_sigma = 1.0 + k.sigma;
    basis_.push_back(k);
  }

  const double m_per_length = beam.mass / beam.length;
  const Eigen::Index size = basis + 2;
  Eigen::MatrixXd mass = Eigen::MatrixXd::Zero(size, size);
  Eigen::MatrixXd stiffness = Eigen::MatrixXd::Zero(size, size);
  if (!rayleigh) {
    // Euler–Bernoulli shapes are the exact modes: no Ritz step.
    coefficients_ = Eigen::MatrixXd::Identity(size, size).rightCols(count);
    for (int m = 1; m <= count; ++m) {
      mass(m + 1, m + 1) = m_per_length * beam.length;
      stiffness(m + 1, m + 1) =
          beam.EI * std::pow(basis_[static_cast<std::size_t>(m - 1)].beta, 4) * beam.length;
    }
  } else {
    // One 20-point panel per shape: the integrands (products of two shapes, the highest
    // wavenumber 2β_basis ≈ 2π (basis + 1/2)/L, their hyperbolic parts growing as e^{2βx}) vary
    // by about 2π over a panel, where the rule's error, of order (2π/2)^40/40!, is 1e-28.
    std::vector<double> nodes, weights;
    quadrature(beam.length, basis + 2, nodes, weights);
    const double r2 = beam.radius_of_gyration * beam.radius_of_gyration;
    // The shapes at one node: the rigid ones (1, x − L/2), then the Euler–Bernoulli ones.
    std::vector<double> value(static_cast<std::size_t>(size)), slope(value.size()),
        curvature(value.size());
    slope[0] = 0.0;
    slope[1] = 1.0;
    curvature[0] = curvature[1] = 0.0;
    for (std::size_t q = 0; q < nodes.size(); ++q) {
      const double x = nodes[q];
      value[0] = 1.0;
      value[1] = x - beam.length / 2.0;
      for (int m = 1; m <= basis; ++m) {
        double d[3];
        eb_shape(m, x, d);
        const auto i = static_cast<std::size_t>(m + 1);
        value[i] = d[0];
        slope[i] = d[1];
        curvature[i] = d[2];
      }
      // M += w m' (φ φᵀ + r² φ' φ'ᵀ), K += w EI φ'' φ''ᵀ, one triangle and its mirror: the
      // products are symmetric to the bit.
      const double wm = weights[q] * m_per_length;
      const double wk = weights[q] * beam.EI;
      for (Eigen::Index j = 0; j < size; ++j) {
        const auto uj = static_cast<std::size_t>(j);
        for (Eigen::Index i = j; i < size; ++i) {
          const auto ui = static_cast<std::size_t>(i);
          mass(i, j) += wm * (value[ui] * value[uj] + r2 * (slope[ui] * slope[uj]));
          stiffness(i, j) += wk * (curvature[ui] * curvature[uj]);
        }
      }
    }
    for (Eigen::Index j = 0; j < size; ++j) {
      for (Eigen::Index i = j + 1; i < size; ++i) {
        mass(j, i) = mass(i, j);
        stiffness(j, i) = stiffness(i, j);
      }
    }
    // Ritz: K c = ω² M c over the basis; the two smallest eigenvalues are the rigid modes.
    const Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> solver(stiffness, mass);
    if (solver.info() != Eigen::Success)
      throw Error("error: the Rayleigh-Ritz eigenproblem did not converge");
    coefficients_ = solver.eigenvectors().middleCols(2, count);
  }
  for (int n = 1; n <= count; ++n) {
    auto c = coefficients_.col(n - 1);
    if (combined(n, 0.0, 0) < 0.0) c = -c;  // W(0) > 0, as the classical shapes
    double scale = 1.0;
    switch (normalization) {
      case ShapeNormalization::kLength: {
        // ∫Φ² dx over the basis: the E–B shapes are orthonormal to L, the rigid shapes to them.
        const double rigid =
            c(0) * c(0) * beam.length + c(1) * c(1) * std::pow(beam.length, 3) / 12.0;
        const double flexible = c.tail(c.size() - 2).squaredNorm() * beam.length;
        scale = std::sqrt(beam.length / (rigid + flexible));
        break;
      }
      case ShapeNormalization::kUnitMass: scale = 1.0 / std::sqrt(c.dot(mass * c)); break;
      case ShapeNormalization::kUnitEnd: scale = 1.0 / combined(n, 0.0, 0); break;
    }
    c *= scale;
    FlexibleMode mode;
    mode.index = n;
    mode.modal_mass = c.dot(mass * c);
    mode.modal_stiffness = c.dot(stiffness * c);
    mode.omega = std::sqrt(mode.modal_stiffness / mode.modal_mass);
    // Parameters at the ends of double's range (EI = 1e308 over a mass of 1e-308) overflow here.
    if (!(std::isfinite(mode.omega) && mode.omega > 0.0 && std::isfinite(mode.modal_mass) &&
          mode.modal_mass > 0.0 && std::isfinite(mode.modal_stiffness))) {
      char buf[512];
      std::snprintf(buf, sizeof buf,
                    "error: flexible mode %d of the beam (length %g m, mass %g kg, EI %g N m^2) "
                    "has modal mass %g and stiffness %g: not finite positive numbers; the "
                    "parameters are out of the range this computation can represent",
                    n, beam.length, beam.mass, beam.EI, mode.modal_mass, mode.modal_stiffness);
      throw Error(buf);
    }
    modes_.push_back(mode);
  }
}

double FreeFreeBeam::shape(int n, double x) const {
  return combined(n, x, 0);
}
double FreeFreeBeam::slope(int n, double x) const {
  return combined(n, x, 1);
}

}  // namespace bondgraph
