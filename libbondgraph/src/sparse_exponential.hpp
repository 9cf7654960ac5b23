#pragma once
// The sparse exact step of a linear model (simulate_exact_linear's ExactMethod::kSparse;
// docs/simulation.md, "Dense and sparse exponentials"): the states in a banded order, A balanced
// there, e^{A h} formed on sparse matrices, and the step's product by rows' stretches.

#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace bondgraph::detail {

using RowSparse = Eigen::SparseMatrix<double, Eigen::RowMajor>;

// A matrix stored by rows, each row the stretch of columns from its first to its last nonzero
// (zeros inside kept): y = M x is then a dense dot product a row, vectorised, which after a
// reverse Cuthill–McKee order of the states is the band of e^{A dt}.
struct Stretches {
  std::vector<long> first, count, offset;
  std::vector<double> values;
  [[nodiscard]] long rows() const { return static_cast<long>(first.size()); }
  [[nodiscard]] long stored() const { return static_cast<long>(values.size()); }
};

[[nodiscard]] Stretches stretches_of(const RowSparse& m);
// y = M x (y holds M.rows() values; x and y do not overlap).
void product(const Stretches& s, const double* x, double* y);

// M stored by groups of kBandRows rows, each group the window of columns from the first to the
// last nonzero of its rows, column by column (kBandRows values a column, zeros where a row has
// none): y = M x is then, a group at a time, x_j broadcast times a column's values into vector
// registers, as the dense kernel does, with no sum across a vector a row. For e^{A dt} in a
// banded order, whose rows' windows shift by about a column a row, the window of a group is
// kBandRows − 1 columns wider than a row's band.
inline constexpr long kBandRows = 8;
struct Bands {
  std::vector<long> first, count, offset;  // per group
  std::vector<double> values;
  long rows = 0;
  [[nodiscard]] long groups() const { return static_cast<long>(first.size()); }
  [[nodiscard]] long stored() const { return static_cast<long>(values.size()); }
};

[[nodiscard]] Bands bands_of(const RowSparse& m);
void product(const Bands& b, const double* x, double* y);

// The sparse method's order of the states (order[new] = old, position[old] = new) and A there,
// balanced (D⁻¹ P A Pᵀ D, diag D).
struct InnerForm {
  std::vector<Eigen::Index> order, position;
  RowSparse a;
  Eigen::VectorXd d;
};

// The reverse Cuthill–McKee order of A's states and A balanced there.
[[nodiscard]] InnerForm inner_form(const RowSparse& a_states);

// e^{A h} and ∫₀^h e^{Aσ} dσ · inputs (its columns constant input vectors B c), for A = D Ab D⁻¹
// with Ab balanced, formed sparse: the exponential of the augmented [[Ab h, D⁻¹ inputs h], [0,
// 0]], scaled by 2⁻ˢ to a 1-norm at most 1, by its Taylor series to degree 18 (remainder below
// e/19! ≈ 2.2e-17 of the unit norm) in Horner's form, then squared s times. `dropped` bounds
// ‖ΔΦ‖₁ in the balanced coordinates, the change the dropped entries make to a step, relative to
// ‖w‖₁ there (its growth through the squarings included: Δ ← 2‖T‖₁Δ + Δ² + the new drops).
struct SparseStep {
  RowSparse phi;             // e^{A h}, in A's coordinates
  Eigen::MatrixXd integral;  // ∫₀^h e^{Aσ} dσ · inputs
  double dropped = 0.0;
};

[[nodiscard]] SparseStep sparse_propagator(const RowSparse& ab, const Eigen::VectorXd& d,
                                           const Eigen::MatrixXd& inputs, double h);

// The degree of sparse_propagator's Taylor sum.
inline constexpr int kTaylorDegree = 18;

// Whether e^{A dt} formed sparse stores more than a quarter of the dense one's n² entries
// (stretches_of its e^{A h} with no inputs). Decided by stored_bound where that is at most a
// quarter, else by forming it (sparse_fills_formed).
[[nodiscard]] bool sparse_fills(const InnerForm& f, double dt);
[[nodiscard]] bool sparse_fills_formed(const InnerForm& f, double dt);
// A bound on the entries the stretches of sparse_propagator's e^{A dt} (no inputs) store, from
// A's band alone: at most n² (infinite when A dt's norm is not finite).
[[nodiscard]] double stored_bound(const InnerForm& f, double dt);

}  // namespace bondgraph::detail
