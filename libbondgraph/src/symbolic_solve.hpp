#pragma once
// Exact solution of small linear systems whose coefficients are expressions.

#include <vector>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/expression.hpp"

namespace bondgraph::detail {

/// Solves a x = b by Gaussian elimination, pivoting on the first entry that is not the number 0.
/// Throws Error when a column has no such entry (the system is structurally singular).
inline std::vector<Expr> solve_linear(std::vector<std::vector<Expr>> a, std::vector<Expr> b) {
  const std::size_t n = b.size();
  for (std::size_t col = 0; col < n; ++col) {
    std::size_t pivot = col;
    while (pivot < n && a[pivot][col].is_number(0.0)) ++pivot;
    if (pivot == n) throw Error("singular linear system");
    std::swap(a[pivot], a[col]);
    std::swap(b[pivot], b[col]);
    for (std::size_t row = col + 1; row < n; ++row) {
      if (a[row][col].is_number(0.0)) continue;
      const Expr factor = a[row][col] / a[col][col];
      for (std::size_t k = col; k < n; ++k) a[row][k] = a[row][k] - factor * a[col][k];
      b[row] = b[row] - factor * b[col];
    }
  }
  std::vector<Expr> x(n);
  for (std::size_t i = n; i-- > 0;) {
    Expr s = b[i];
    for (std::size_t k = i + 1; k < n; ++k) s = s - a[i][k] * x[k];
    // One fraction where that is simpler: J1·T/(J1 + J2) rather than T/(J1·(J2/J1 + 1)).
    const Expr plain = s / a[i][i];
    const Expr joined = together(plain);
    x[i] = joined.node_count() < plain.node_count() ? joined : plain;
  }
  return x;
}

/// The inverse of a, column by column by solve_linear. Throws Error when a is structurally
/// singular.
inline std::vector<std::vector<Expr>> invert(const std::vector<std::vector<Expr>>& a) {
  const std::size_t n = a.size();
  std::vector<std::vector<Expr>> out(n, std::vector<Expr>(n));
  for (std::size_t j = 0; j < n; ++j) {
    std::vector<Expr> unit(n, Expr(0.0));
    unit[j] = Expr(1.0);
    const std::vector<Expr> column = solve_linear(a, std::move(unit));
    for (std::size_t i = 0; i < n; ++i) out[i][j] = column[i];
  }
  return out;
}

}  // namespace bondgraph::detail
