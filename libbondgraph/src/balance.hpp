#pragma once
// Balancing of a dense state matrix (the eigen-analysis, frequency responses and the exact
// linear runs).

#include <cmath>

#include <Eigen/Core>

namespace bondgraph::detail {

// A diagonal similarity D⁻¹ A D that brings each state's row and column to comparable norms
// (Parlett and Reinsch's balancing, the scheme of LAPACK's dgebal without its permutations).
// The states of a bond graph mix units — a momentum's row of A holds stiffnesses (10¹³ N/m for
// a high beam mode), a displacement's holds reciprocal masses (10⁻⁴/kg) — so ‖A‖ is far above
// the eigenvalues, and QR's backward error, about ε‖A‖, is then a large relative error in the
// small ones. D holds powers of two: the scaling is exact, and D⁻¹ A D has A's eigenvalues.
struct Balanced {
  Eigen::MatrixXd matrix;  // D⁻¹ A D
  Eigen::VectorXd scale;   // diag D: an eigenvector of A is D times one of the balanced matrix
};

inline Balanced balance(const Eigen::MatrixXd& a) {
  const Eigen::Index n = a.rows();
  Balanced b{a, Eigen::VectorXd::Ones(n)};
  Eigen::MatrixXd& m = b.matrix;
  constexpr double kRadix = 2.0;
  // Stay well inside the exponent range: a scale never takes an entry near under- or overflow.
  constexpr double kSmall = 0x1p-500, kLarge = 0x1p500;
  bool changed = true;
  for (int sweep = 0; changed && sweep < 100; ++sweep) {
    changed = false;
    for (Eigen::Index i = 0; i < n; ++i) {
      // Off-diagonal norms of column i and row i; the diagonal does not change under scaling.
      double c = 0.0, r = 0.0;
      for (Eigen::Index k = 0; k < n; ++k) {
        if (k == i) continue;
        c += m(k, i) * m(k, i);
        r += m(i, k) * m(i, k);
      }
      c = std::sqrt(c);
      r = std::sqrt(r);
      // A zero row or column decouples the state (an isolated eigenvalue): nothing to balance.
      if (c == 0.0 || r == 0.0) continue;
      // The power of two f nearest to √(r/c): column i times f and row i over f equalises them.
      double f = 1.0;
      const double sum = c + r;
      while (c * kRadix < r && f < kLarge && b.scale(i) * f < kLarge) {
        f *= kRadix;
        c *= kRadix;
        r /= kRadix;
      }
      while (c > r * kRadix && f > kSmall && b.scale(i) * f > kSmall) {
        f /= kRadix;
        c /= kRadix;
        r *= kRadix;
      }
      // Only a real improvement, so that the sweeps end.
      if (c + r >= 0.95 * sum) continue;
      b.scale(i) *= f;
      m.col(i) *= f;
      m.row(i) /= f;
      changed = true;
    }
  }
  return b;
}

}  // namespace bondgraph::detail
