#pragma once
// Exact solution of small linear systems whose coefficients are expressions.

#include <vector>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/expression.hpp"

namespace bondgraph::detail {

/// Solves a X = B for the columns of B at once (B is n rows of m entries) by Gaussian
/// elimination, pivoting on the first entry that is not the number 0: the elimination of a is
/// done once for all the columns. Throws Error when a column of a has no such entry (the system
/// is structurally singular).
inline std::vector<std::vector<Expr>> solve_linear_columns(std::vector<std::vector<Expr>> a,
                                                           std::vector<std::vector<Expr>> b) {
  const std::size_t n = b.size();
  const std::size_t m = n == 0 ? 0 : b[0].size();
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
      for (std::size_t j = 0; j < m; ++j) b[row][j] = b[row][j] - factor * b[col][j];
    }
  }
  std::vector<std::vector<Expr>> x(n, std::vector<Expr>(m));
  for (std::size_t j = 0; j < m; ++j) {
    for (std::size_t i = n; i-- > 0;) {
      Expr s = b[i][j];
      for (std::size_t k = i + 1; k < n; ++k) s = s - a[i][k] * x[k][j];
      // One fraction where that is simpler: J1·T/(J1 + J2) rather than T/(J1·(J2/J1 + 1)).
      const Expr plain = s / a[i][i];
      const Expr joined = together(plain);
      x[i][j] = joined.node_count() < plain.node_count() ? joined : plain;
    }
  }
  return x;
}

/// Solves a x = b (see solve_linear_columns).
inline std::vector<Expr> solve_linear(std::vector<std::vector<Expr>> a, std::vector<Expr> b) {
  std::vector<std::vector<Expr>> columns(b.size());
  for (std::size_t i = 0; i < b.size(); ++i) columns[i].push_back(std::move(b[i]));
  std::vector<std::vector<Expr>> x = solve_linear_columns(std::move(a), std::move(columns));
  std::vector<Expr> out(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) out[i] = std::move(x[i][0]);
  return out;
}

/// The inverse of a: a X = I solved for all the columns at once. Throws Error when a is
/// structurally singular.
inline std::vector<std::vector<Expr>> invert(const std::vector<std::vector<Expr>>& a) {
  const std::size_t n = a.size();
  std::vector<std::vector<Expr>> identity(n, std::vector<Expr>(n, Expr(0.0)));
  for (std::size_t j = 0; j < n; ++j) identity[j][j] = Expr(1.0);
  return solve_linear_columns(a, std::move(identity));
}

}  // namespace bondgraph::detail
