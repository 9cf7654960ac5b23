// The sparse exact step (sparse_exponential.hpp; docs/simulation.md, "Dense and sparse
// exponentials").

#include "sparse_exponential.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include <boost/graph/adjacency_list.hpp>
#include <boost/graph/cuthill_mckee_ordering.hpp>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/expression.hpp"

namespace bondgraph::detail {

namespace {

using ColSparse = Eigen::SparseMatrix<double>;
// Four doubles in a vector register (GCC's vector extension), as the dense kernel's.
using Lanes = double __attribute__((vector_size(32)));

}  // namespace

Stretches stretches_of(const RowSparse& m) {
  Stretches s;
  for (Eigen::Index i = 0; i < m.outerSize(); ++i) {
    long lo = 0, hi = -1;
    for (RowSparse::InnerIterator it(m, i); it; ++it) {
      if (it.value() == 0.0) continue;
      const auto c = static_cast<long>(it.col());
      if (hi < lo) lo = hi = c;
      lo = std::min(lo, c);
      hi = std::max(hi, c);
    }
    s.first.push_back(hi < lo ? 0 : lo);
    s.count.push_back(hi < lo ? 0 : hi - lo + 1);
    s.offset.push_back(s.stored());
    s.values.resize(s.values.size() + static_cast<std::size_t>(s.count.back()), 0.0);
    for (RowSparse::InnerIterator it(m, i); it; ++it) {
      if (it.value() != 0.0)
        s.values[static_cast<std::size_t>(s.offset.back() + static_cast<long>(it.col()) - lo)] =
            it.value();
    }
  }
  return s;
}

namespace {

// Compiled for x86-64-v3 (AVX2, FMA) and for the baseline, chosen at start-up, as the dense
// kernel (exact_linear.cpp).
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
[[gnu::target_clones("arch=x86-64-v3", "default")]]
#endif
void stretches_product(const long* __restrict first, const long* __restrict count,
                       const long* __restrict offset, long rows, const double* __restrict values,
                       const double* __restrict x, double* __restrict y) {
  for (long i = 0; i < rows; ++i) {
    const double* v = values + offset[i];
    const double* xi = x + first[i];
    const long c = count[i];
    Lanes acc0 = {}, acc1 = {}, t0, t1, u0, u1;
    long j = 0;
    for (; j + 8 <= c; j += 8) {
      std::memcpy(&t0, v + j, sizeof t0);
      std::memcpy(&t1, v + j + 4, sizeof t1);
      std::memcpy(&u0, xi + j, sizeof u0);
      std::memcpy(&u1, xi + j + 4, sizeof u1);
      acc0 += t0 * u0;
      acc1 += t1 * u1;
    }
    acc0 += acc1;
    double sum = (acc0[0] + acc0[1]) + (acc0[2] + acc0[3]);
    for (; j < c; ++j) sum += v[j] * xi[j];
    y[i] = sum;
  }
}

}  // namespace

void product(const Stretches& s, const double* x, double* y) {
  stretches_product(s.first.data(), s.count.data(), s.offset.data(), s.rows(), s.values.data(), x,
                    y);
}

Bands bands_of(const RowSparse& m) {
  Bands b;
  b.rows = static_cast<long>(m.rows());
  for (long r0 = 0; r0 < b.rows; r0 += kBandRows) {
    const long r1 = std::min(b.rows, r0 + kBandRows);
    long lo = 0, hi = -1;
    for (long i = r0; i < r1; ++i) {
      for (RowSparse::InnerIterator it(m, i); it; ++it) {
        if (it.value() == 0.0) continue;
        const auto c = static_cast<long>(it.col());
        if (hi < lo) lo = hi = c;
        lo = std::min(lo, c);
        hi = std::max(hi, c);
      }
    }
    b.first.push_back(hi < lo ? 0 : lo);
    b.count.push_back(hi < lo ? 0 : hi - lo + 1);
    b.offset.push_back(b.stored());
    b.values.resize(b.values.size() + static_cast<std::size_t>(b.count.back() * kBandRows), 0.0);
    for (long i = r0; i < r1; ++i) {
      for (RowSparse::InnerIterator it(m, i); it; ++it) {
        if (it.value() == 0.0) continue;
        const long j = static_cast<long>(it.col()) - lo;
        b.values[static_cast<std::size_t>(b.offset.back() + j * kBandRows + (i - r0))] = it.value();
      }
    }
  }
  return b;
}

namespace {

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
[[gnu::target_clones("arch=x86-64-v3", "default")]]
#endif
void bands_product(const long* __restrict first, const long* __restrict count,
                   const long* __restrict offset, long groups, long rows,
                   const double* __restrict values, const double* __restrict x,
                   double* __restrict y) {
  static_assert(kBandRows == 8, "two vectors of four rows a column");
  for (long g = 0; g < groups; ++g) {
    const double* v = values + offset[g];
    const double* xg = x + first[g];
    const long c = count[g];
    // Two columns at a time into separate sums, so that four multiply-adds are in flight.
    Lanes a0 = {}, a1 = {}, b0 = {}, b1 = {}, t0, t1, t2, t3;
    long j = 0;
    for (; j + 2 <= c; j += 2, v += 2 * kBandRows) {
      const Lanes x0 = {xg[j], xg[j], xg[j], xg[j]};
      const Lanes x1 = {xg[j + 1], xg[j + 1], xg[j + 1], xg[j + 1]};
      std::memcpy(&t0, v, sizeof t0);
      std::memcpy(&t1, v + 4, sizeof t1);
      std::memcpy(&t2, v + 8, sizeof t2);
      std::memcpy(&t3, v + 12, sizeof t3);
      a0 += t0 * x0;
      a1 += t1 * x0;
      b0 += t2 * x1;
      b1 += t3 * x1;
    }
    if (j < c) {
      const Lanes x0 = {xg[j], xg[j], xg[j], xg[j]};
      std::memcpy(&t0, v, sizeof t0);
      std::memcpy(&t1, v + 4, sizeof t1);
      a0 += t0 * x0;
      a1 += t1 * x0;
    }
    a0 += b0;
    a1 += b1;
    double out[kBandRows];
    std::memcpy(out, &a0, sizeof a0);
    std::memcpy(out + 4, &a1, sizeof a1);
    const long r0 = g * kBandRows;
    for (long r = 0; r < kBandRows && r0 + r < rows; ++r) y[r0 + r] = out[r];
  }
}

}  // namespace

void product(const Bands& b, const double* x, double* y) {
  bands_product(b.first.data(), b.count.data(), b.offset.data(), b.groups(), b.rows,
                b.values.data(), x, y);
}

namespace {

// The reverse Cuthill–McKee order of the graph of A + Aᵀ (order[new] = old), by Boost.Graph:
// each component from a pseudo-peripheral node, neighbours taken by increasing degree. It makes
// the band of a chain's A (and so of e^{A dt}) narrow whatever order the derivation gave the
// states.
std::vector<Eigen::Index> reverse_cuthill_mckee(const RowSparse& a) {
  using Graph = boost::adjacency_list<
      boost::setS, boost::vecS, boost::undirectedS,
      boost::property<boost::vertex_color_t, boost::default_color_type,
                      boost::property<boost::vertex_degree_t, std::size_t>>>;
  const Eigen::Index n = a.rows();
  Graph g(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    for (RowSparse::InnerIterator it(a, i); it; ++it) {
      if (it.col() != i && it.value() != 0.0)
        boost::add_edge(static_cast<std::size_t>(i), static_cast<std::size_t>(it.col()), g);
    }
  }
  std::vector<std::size_t> order(static_cast<std::size_t>(n));
  boost::cuthill_mckee_ordering(g, order.rbegin(), boost::get(boost::vertex_color, g),
                                boost::make_degree_map(g));
  return {order.begin(), order.end()};
}

// detail::balance on a sparse matrix: the same sweeps (Parlett and Reinsch), each state's
// off-diagonal row and column norms of D⁻¹ A D read from A's entries and the scales so far, so
// a sweep costs the nonzeros. Returns diag D (powers of two).
Eigen::VectorXd sparse_balance(const RowSparse& a) {
  const Eigen::Index n = a.rows();
  const ColSparse by_col(a);
  Eigen::VectorXd d = Eigen::VectorXd::Ones(n);
  constexpr double kRadix = 2.0, kSmall = 0x1p-500, kLarge = 0x1p500;
  bool changed = true;
  for (int sweep = 0; changed && sweep < 100; ++sweep) {
    changed = false;
    for (Eigen::Index i = 0; i < n; ++i) {
      double c = 0.0, r = 0.0;
      for (ColSparse::InnerIterator it(by_col, i); it; ++it) {
        if (it.row() == i) continue;
        const double v = it.value() * d(i) / d(it.row());
        c += v * v;
      }
      for (RowSparse::InnerIterator it(a, i); it; ++it) {
        if (it.col() == i) continue;
        const double v = it.value() * d(it.col()) / d(i);
        r += v * v;
      }
      c = std::sqrt(c);
      r = std::sqrt(r);
      if (c == 0.0 || r == 0.0) continue;
      double f = 1.0;
      const double sum = c + r;
      while (c * kRadix < r && f < kLarge && d(i) * f < kLarge) {
        f *= kRadix;
        c *= kRadix;
        r /= kRadix;
      }
      while (c > r * kRadix && f > kSmall && d(i) * f > kSmall) {
        f /= kRadix;
        c /= kRadix;
        r *= kRadix;
      }
      if (c + r >= 0.95 * sum) continue;
      d(i) *= f;
      changed = true;
    }
  }
  return d;
}

// The largest column sum of |M|.
double norm1(const ColSparse& m) {
  double most = 0.0;
  for (Eigen::Index j = 0; j < m.outerSize(); ++j) {
    double sum = 0.0;
    for (ColSparse::InnerIterator it(m, j); it; ++it) sum += std::abs(it.value());
    most = std::max(most, sum);
  }
  return most;
}

// Entries of |value| at most 2⁻⁶⁰ of the largest are dropped; returns the largest column sum of
// what was dropped (a bound on ‖ΔM‖₁).
double drop_small(ColSparse& m) {
  double largest = 0.0;
  for (Eigen::Index j = 0; j < m.outerSize(); ++j)
    for (ColSparse::InnerIterator it(m, j); it; ++it)
      largest = std::max(largest, std::abs(it.value()));
  const double threshold = 0x1p-60 * largest;
  std::vector<double> dropped(static_cast<std::size_t>(m.cols()), 0.0);
  m.prune([&](Eigen::Index, Eigen::Index col, double v) {
    if (std::abs(v) > threshold) return true;
    dropped[static_cast<std::size_t>(col)] += std::abs(v);
    return false;
  });
  return dropped.empty() ? 0.0 : *std::max_element(dropped.begin(), dropped.end());
}

}  // namespace

SparseStep sparse_propagator(const RowSparse& ab, const Eigen::VectorXd& d,
                             const Eigen::MatrixXd& inputs, double h) {
  const Eigen::Index n = ab.rows(), k = inputs.cols();
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(static_cast<std::size_t>(ab.nonZeros() + n * k));
  for (Eigen::Index i = 0; i < n; ++i)
    for (RowSparse::InnerIterator it(ab, i); it; ++it)
      entries.emplace_back(i, it.col(), it.value() * h);
  // Each input column scaled by a power of two to a 1-norm near 1 (exact, and undone below), so
  // that the entries dropped are small against the exponential's, not against a large input.
  Eigen::VectorXd column_scale = Eigen::VectorXd::Ones(k);
  for (Eigen::Index j = 0; j < k; ++j) {
    double sum = 0.0;
    for (Eigen::Index i = 0; i < n; ++i) sum += std::abs(inputs(i, j) / d(i) * h);
    if (sum > 0.0 && std::isfinite(sum)) column_scale(j) = std::ldexp(1.0, std::ilogb(sum));
    for (Eigen::Index i = 0; i < n; ++i)
      if (inputs(i, j) != 0.0)
        entries.emplace_back(i, n + j, inputs(i, j) / d(i) * h / column_scale(j));
  }
  ColSparse x(n + k, n + k);
  x.setFromTriplets(entries.begin(), entries.end());
  int squarings = 0;
  const double norm = norm1(x);
  if (norm > 1.0) squarings = static_cast<int>(std::ceil(std::log2(norm)));
  x *= std::ldexp(1.0, -squarings);  // exact: a power of two
  ColSparse identity(n + k, n + k);
  identity.setIdentity();
  ColSparse t = identity;
  double dropped = 0.0;
  for (int j = kTaylorDegree; j >= 1; --j) {
    ColSparse xt = x * t;
    t = identity + xt / static_cast<double>(j);
    dropped += drop_small(t);
  }
  for (int q = 0; q < squarings; ++q) {
    const double norm_t = norm1(t);
    ColSparse tt = t * t;
    t = std::move(tt);
    dropped = 2.0 * norm_t * dropped + dropped * dropped + drop_small(t);
  }
  SparseStep out;
  out.dropped = dropped;
  out.integral = Eigen::MatrixXd::Zero(n, k);
  std::vector<Eigen::Triplet<double>> phi;
  phi.reserve(static_cast<std::size_t>(t.nonZeros()));
  for (Eigen::Index j = 0; j < n + k; ++j) {
    for (ColSparse::InnerIterator it(t, j); it; ++it) {
      if (it.row() >= n) continue;
      if (j < n) {
        phi.emplace_back(it.row(), j, it.value() * d(it.row()) / d(j));
      } else {
        out.integral(it.row(), j - n) = it.value() * d(it.row()) * column_scale(j - n);
      }
    }
  }
  out.phi.resize(n, n);
  out.phi.setFromTriplets(phi.begin(), phi.end());
  bool finite = out.integral.allFinite();
  for (Eigen::Index i = 0; i < n && finite; ++i)
    for (RowSparse::InnerIterator it(out.phi, i); it; ++it)
      finite = finite && std::isfinite(it.value());
  if (!finite || !std::isfinite(dropped)) {
    throw Error("simulate_exact_linear: the step's matrix exponential is not finite (dt = " +
                format_number(h) + " s on eigenvalues this large)");
  }
  return out;
}

InnerForm inner_form(const RowSparse& a_states) {
  InnerForm f;
  const Eigen::Index n = a_states.rows();
  f.order = reverse_cuthill_mckee(a_states);
  f.position.assign(static_cast<std::size_t>(n), 0);
  for (Eigen::Index i = 0; i < n; ++i)
    f.position[static_cast<std::size_t>(f.order[static_cast<std::size_t>(i)])] = i;
  std::vector<Eigen::Triplet<double>> entries;
  for (Eigen::Index i = 0; i < a_states.outerSize(); ++i)
    for (RowSparse::InnerIterator it(a_states, i); it; ++it)
      entries.emplace_back(f.position[static_cast<std::size_t>(i)],
                           f.position[static_cast<std::size_t>(it.col())], it.value());
  RowSparse a_perm(n, n);
  a_perm.setFromTriplets(entries.begin(), entries.end());
  f.d = sparse_balance(a_perm);
  for (Eigen::Index i = 0; i < n; ++i)
    for (RowSparse::InnerIterator it(a_perm, i); it; ++it)
      it.valueRef() = it.value() * f.d(it.col()) / f.d(i);
  f.a = std::move(a_perm);
  return f;
}

double stored_bound(const InnerForm& f, double dt) {
  const Eigen::Index n = f.a.rows();
  // The half bandwidths of A's stored entries (zeros stored count: the products read them).
  Eigen::Index below = 0, above = 0;
  Eigen::VectorXd column_sums = Eigen::VectorXd::Zero(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (RowSparse::InnerIterator it(f.a, i); it; ++it) {
      below = std::max(below, i - it.col());
      above = std::max(above, it.col() - i);
      const double v = std::abs(it.value() * dt);
      if (!std::isfinite(v)) return std::numeric_limits<double>::infinity();
      column_sums(it.col()) += v;
    }
  }
  // sparse_propagator's squarings, or more: its norm is summed in another order, which can round
  // the other way, so the norm is taken a little larger.
  const double norm = n > 0 ? column_sums.maxCoeff() * (1.0 + 1e-9) : 0.0;
  if (!std::isfinite(norm)) return std::numeric_limits<double>::infinity();
  const int squarings = norm > 1.0 ? static_cast<int>(std::ceil(std::log2(norm))) : 0;
  // A power p of a matrix of half bandwidths (b, a) has at most (p b, p a); the Taylor sum to
  // degree kTaylorDegree of I + X is such a power's pattern, and each squaring doubles it. The
  // dropped entries only take some away. A stretch never leaves the matrix.
  const double power = kTaylorDegree * std::ldexp(1.0, squarings);
  const double lower = power * static_cast<double>(below);
  const double upper = power * static_cast<double>(above);
  double stored = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    stored += std::min(static_cast<double>(i), lower) +
              std::min(static_cast<double>(n - 1 - i), upper) + 1.0;
  }
  return stored;
}

// Whether e^{A dt} formed sparse stores more than a quarter of the dense one's entries: where
// the bound on its band shows that it cannot, without forming it (linear in A's entries; the
// exponential of a 10^4-cell chain's 2·10^4 states at 1 ms took 0.4 s).
bool sparse_fills(const InnerForm& f, double dt) {
  const auto n = static_cast<long>(f.a.rows());
  if (4.0 * stored_bound(f, dt) <= static_cast<double>(n) * static_cast<double>(n)) return false;
  return sparse_fills_formed(f, dt);
}

bool sparse_fills_formed(const InnerForm& f, double dt) {
  const SparseStep probe = sparse_propagator(f.a, f.d, Eigen::MatrixXd(f.a.rows(), 0), dt);
  const auto n = static_cast<long>(f.a.rows());
  return 4 * stretches_of(probe.phi).stored() > n * n;
}

}  // namespace bondgraph::detail
