// The exact response of a linear time-invariant model to constant and harmonic inputs
// (simulate_exact_linear, bondgraph/simulation.hpp; docs/simulation.md, "Exact linear runs").

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <numbers>
#include <optional>
#include <utility>

#include <unsupported/Eigen/MatrixFunctions>

#include "balance.hpp"
#include "bondgraph/analysis.hpp"
#include "bondgraph/simulation.hpp"
#include "simulation_detail.hpp"
#include "sparse_exponential.hpp"

namespace bondgraph {

namespace {

constexpr std::size_t kMostStates = 400;
// Output times whose harmonic part is formed by one matrix product (see below), and how many
// such blocks take their phasors from the one before.
constexpr long kBlock = 64;
constexpr long kResyncBlocks = 16;

// y = M x for a matrix M stored by chunks (by_chunks): the two products of an exact run, the
// harmonic part of a block of output times (M the table of cos ω j dt, sin ω j dt over 200
// harmonics or so, most of the run's work on a road) and the step [S; e^{A dt}] w. A chunk is
// kChunk rows, its columns one after the other, read in order; its rows stay in four vector
// registers across the whole sum (GCC's vector extension: AVX where the processor has it, pairs
// of SSE2 registers where not). On the truck the table (100 kB) is read from the second-level
// cache, which sets the speed: more sums in flight gained nothing. Compiled twice by GCC, for x86-64-v3 (AVX2, FMA) and for the baseline,
// the one run chosen at start-up by what the processor has.
constexpr long kChunk = 16;
using Lanes = double __attribute__((vector_size(32)));

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
[[gnu::target_clones("arch=x86-64-v3", "default")]]
#endif
void product_by_chunks(const double* __restrict table, long chunks, long cols,
                       const double* __restrict a, double* __restrict y) {
  // memcpy for the loads and stores: unaligned, no aliasing assumed, one vector move each.
  for (long chunk = 0; chunk < chunks; ++chunk, y += kChunk) {
    Lanes acc0 = {}, acc1 = {}, acc2 = {}, acc3 = {}, t0, t1, t2, t3;
    for (long w = 0; w < cols; ++w, table += kChunk) {
      const Lanes aw = {a[w], a[w], a[w], a[w]};
      std::memcpy(&t0, table, sizeof t0);
      std::memcpy(&t1, table + 4, sizeof t1);
      std::memcpy(&t2, table + 8, sizeof t2);
      std::memcpy(&t3, table + 12, sizeof t3);
      acc0 += t0 * aw;
      acc1 += t1 * aw;
      acc2 += t2 * aw;
      acc3 += t3 * aw;
    }
    std::memcpy(y, &acc0, sizeof acc0);
    std::memcpy(y + 4, &acc1, sizeof acc1);
    std::memcpy(y + 8, &acc2, sizeof acc2);
    std::memcpy(y + 12, &acc3, sizeof acc3);
  }
}

long chunks_of(Eigen::Index rows) {
  return (static_cast<long>(rows) + kChunk - 1) / kChunk;
}

// M laid out by chunks of kChunk rows (the last padded with zeros), each chunk column-major.
std::vector<double> by_chunks(const Eigen::MatrixXd& m) {
  const long rows = m.rows(), cols = m.cols();
  std::vector<double> out(static_cast<std::size_t>(chunks_of(rows) * kChunk * cols), 0.0);
  if (out.empty()) return out;  // no harmonics: nothing to lay out (and no pointer to offset)
  for (long i = 0; i < rows; ++i) {
    double* row = out.data() + (i / kChunk) * kChunk * cols + i % kChunk;
    for (long j = 0; j < cols; ++j) row[j * kChunk] = m(i, j);
  }
  return out;
}

using detail::Bands;
using detail::bands_of;
using detail::inner_form;
using detail::InnerForm;
using detail::product;
using detail::RowSparse;
using detail::sparse_fills;
using detail::sparse_propagator;
using detail::SparseStep;
using detail::Stretches;
using detail::stretches_of;

}  // namespace

ExactMethod exact_method_for(const EquationSystem& system, const SimulationOptions& options) {
  if (!system.is_linear() || !system.algebraic().empty()) {
    throw Error("simulate_exact_linear: the model is not linear time-invariant");
  }
  const std::size_t n = system.states().size();
  if (n <= kMostDenseExactStates) return ExactMethod::kDense;
  if (!sparse_fills(inner_form(system.linear().A_sparse), options.dt)) return ExactMethod::kSparse;
  return n <= kMostStates ? ExactMethod::kDense : ExactMethod::kAuto;
}

const char* to_string(ExactMethod m) {
  switch (m) {
    case ExactMethod::kAuto: return "auto";
    case ExactMethod::kDense: return "dense";
    case ExactMethod::kSparse: return "sparse";
  }
  return "?";
}

SimulationResult simulate_exact_linear(const EquationSystem& system,
                                       std::span<const HarmonicSignal> inputs,
                                       const SimulationOptions& o) {
  const std::size_t n = system.states().size();
  const std::size_t m = system.inputs().size();
  const std::size_t n_out = system.outputs().size();
  const auto steps = static_cast<long>(output_rows(o) - 1);
  if (!system.is_linear() || !system.algebraic().empty()) {
    throw Error("simulate_exact_linear: the model is not linear time-invariant");
  }
  // Dense up to kMostDenseExactStates states unless sparse is asked for; above, sparse unless
  // asked for dense (or the sparse exponential fills: below).
  bool sparse = o.exact_method == ExactMethod::kSparse ||
                (o.exact_method == ExactMethod::kAuto && n > kMostDenseExactStates);
  if (!sparse && n > kMostStates) {
    throw Error("simulate_exact_linear: " + std::to_string(n) + " states, more than the " +
                std::to_string(kMostStates) +
                " whose matrix exponential is formed densely (the sparse method has no such "
                "limit)");
  }
  if (inputs.size() != m) {
    throw Error("simulate_exact_linear: " + std::to_string(inputs.size()) + " input signals for " +
                std::to_string(m) + " inputs");
  }
  if (!o.x0.empty() && o.x0.size() != n) {
    throw Error("simulate_exact_linear: " + std::to_string(o.x0.size()) +
                " initial values for " + std::to_string(n) + " states");
  }
  const LinearModel& lm = system.linear();
  const auto ni = static_cast<Eigen::Index>(n);
  // The sparse method in the reverse Cuthill–McKee order of the states, A balanced there; its
  // fill decides, under kAuto, whether it pays.
  std::vector<Eigen::Index> position;
  RowSparse a_inner, b_inner;  // D⁻¹ P A Pᵀ D, P B
  Eigen::VectorXd d_inner;
  auto to_inner = [&](const Eigen::VectorXd& v) {
    if (!sparse) return v;
    Eigen::VectorXd out(v.size());
    for (Eigen::Index i = 0; i < v.size(); ++i) out(position[static_cast<std::size_t>(i)]) = v(i);
    return out;
  };
  SolverStatistics stats;
  if (sparse) {
    InnerForm form = inner_form(lm.A_sparse);
    // Under kAuto, a step matrix stored past a quarter of the dense one saves too little: dense
    // (up to kMostStates states).
    if (o.exact_method == ExactMethod::kAuto && n <= kMostStates && sparse_fills(form, o.dt)) {
      sparse = false;
    } else {
      position = std::move(form.position);
      a_inner = std::move(form.a);
      d_inner = std::move(form.d);
      std::vector<Eigen::Triplet<double>> entries;
      for (Eigen::Index i = 0; i < lm.B_sparse.outerSize(); ++i) {
        const Eigen::Index r = position[static_cast<std::size_t>(i)];
        for (RowSparse::InnerIterator it(lm.B_sparse, i); it; ++it)
          entries.emplace_back(r, it.col(), it.value());
      }
      b_inner.resize(ni, static_cast<Eigen::Index>(m));
      b_inner.setFromTriplets(entries.begin(), entries.end());
    }
  }
  // Dense A, B (the sparse forms are always there; the dense ones up to a size), for the dense
  // method only. (F, the inputs' rates into ẋ, enters through FrequencyResponse only.)
  const Eigen::MatrixXd A = sparse ? Eigen::MatrixXd() : Eigen::MatrixXd(lm.A_sparse);
  const Eigen::MatrixXd B = sparse ? Eigen::MatrixXd(b_inner) : Eigen::MatrixXd(lm.B_sparse);

  // The recorded columns: outputs (by their rows of C, D, G) and states; with no algebraic
  // variables, result_names() is exactly those.
  const std::vector<std::string> all = result_names(system);
  const std::vector<std::size_t> selected = detail::selected_columns(all, o.columns);
  for (const std::size_t k : selected) {
    if (k < n_out && std::find(lm.nonlinear_outputs.begin(), lm.nonlinear_outputs.end(), all[k]) !=
                         lm.nonlinear_outputs.end()) {
      throw Error("simulate_exact_linear: output '" + all[k] + "' is not linear in the states and inputs");
    }
  }
  const auto nc = static_cast<Eigen::Index>(selected.size());
  // Column c = S.row(c) · x + Dsel.row(c) · u + Gsel.row(c) · u̇ (S sparse: with every state
  // recorded it is n × n).
  Eigen::MatrixXd Dsel = Eigen::MatrixXd::Zero(nc, static_cast<Eigen::Index>(m));
  Eigen::MatrixXd Gsel = Eigen::MatrixXd::Zero(nc, static_cast<Eigen::Index>(m));
  std::vector<Eigen::Triplet<double>> s_entries;
  for (Eigen::Index c = 0; c < nc; ++c) {
    const std::size_t k = selected[static_cast<std::size_t>(c)];
    if (k < n_out) {
      const auto r = static_cast<Eigen::Index>(k);
      for (RowSparse::InnerIterator it(lm.C_sparse, r); it; ++it)
        s_entries.emplace_back(c, it.col(), it.value());
      for (RowSparse::InnerIterator it(lm.D_sparse, r); it; ++it) Dsel(c, it.col()) = it.value();
      for (RowSparse::InnerIterator it(lm.G_sparse, r); it; ++it) Gsel(c, it.col()) = it.value();
    } else {
      s_entries.emplace_back(c, static_cast<Eigen::Index>(k - n_out), 1.0);
    }
  }
  RowSparse S_sparse(nc, ni);
  S_sparse.setFromTriplets(s_entries.begin(), s_entries.end());
  const Eigen::MatrixXd S = sparse ? Eigen::MatrixXd() : Eigen::MatrixXd(S_sparse);

  // The switches of piecewise inputs inside the run; one before or at t_start only chooses the
  // piece the run starts with.
  const double t_last = o.t_start + static_cast<double>(steps) * o.dt;
  std::vector<double> switches;
  // Whether input j's rate enters ẋ (F) or an output (G); either may be empty when none does.
  auto rate_reaches = [&](std::size_t j) {
    for (const auto* f : {&lm.F_sparse, &lm.G_sparse}) {
      for (Eigen::Index row = 0; row < f->outerSize(); ++row) {
        for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(*f, row); it; ++it) {
          if (static_cast<std::size_t>(it.col()) == j && it.value() != 0.0) return true;
        }
      }
    }
    return false;
  };
  for (std::size_t j = 0; j < m; ++j) {
    const HarmonicSignal& in = inputs[j];
    if (in.after.size() != in.switch_times.size() ||
        !std::is_sorted(in.switch_times.begin(), in.switch_times.end()))
      throw Error("simulate_exact_linear: input '" + system.inputs()[j].name + "' has " +
                  std::to_string(in.switch_times.size()) + " switch times, not increasing, or " +
                  std::to_string(in.after.size()) + " signals after them");
    bool switches_here = false;
    for (const double t : in.switch_times) {
      if (!std::isfinite(t))
        throw Error("simulate_exact_linear: input '" + system.inputs()[j].name +
                    "' switches at a time that is not finite");
      if (t > o.t_start && t <= t_last) {
        switches.push_back(t);
        switches_here = true;
      }
    }
    // A switch's rate is a Dirac impulse: nothing to sample where the rate reaches ẋ or y.
    if (switches_here && rate_reaches(j))
      throw Error("simulate_exact_linear: input '" + system.inputs()[j].name +
                  "' switches, and its rate reaches the state equations or the outputs");
  }
  std::sort(switches.begin(), switches.end());
  switches.erase(std::unique(switches.begin(), switches.end()), switches.end());
  // The piece of input j in force at t (right-continuous).
  auto piece = [&](std::size_t j, double t) -> const HarmonicSignal& {
    const HarmonicSignal& in = inputs[j];
    const auto k = std::upper_bound(in.switch_times.begin(), in.switch_times.end(), t) -
                   in.switch_times.begin();
    return k == 0 ? in : in.after[static_cast<std::size_t>(k - 1)];
  };

  // Per frequency: the particular state X(ω) = (iω I − A)⁻¹ (B + iω F) P(ω), by
  // FrequencyResponse's balanced solve (the states' mixed units leave iω I − A badly conditioned
  // unbalanced: on the truck, 2e-7 of a displacement), and its columns H(ω) = S X + (D + iω G) P.
  // (Sparse: the model balanced in the states' own order, D⁻¹ A D, D⁻¹ B, D⁻¹ F, read out by
  // C = D, with no dense matrices, so that FrequencyResponse solves it by sparse LU.)
  LinearModel states_model;
  auto make_states_model = [&]() {
    states_model = lm;
    if (!sparse) {
      states_model.C = Eigen::MatrixXd::Identity(ni, ni);
      states_model.D = Eigen::MatrixXd::Zero(ni, static_cast<Eigen::Index>(m));
      states_model.G = states_model.D;
      states_model.C_sparse = states_model.C.sparseView();
      states_model.D_sparse = states_model.D.sparseView();
      states_model.G_sparse = states_model.G.sparseView();
      return;
    }
    Eigen::VectorXd d(ni);  // the balancing's scales in the states' order
    for (Eigen::Index i = 0; i < ni; ++i) d(i) = d_inner(position[static_cast<std::size_t>(i)]);
    auto scaled = [&](const RowSparse& x, bool columns) {
      RowSparse out = x;
      for (Eigen::Index i = 0; i < out.outerSize(); ++i)
        for (RowSparse::InnerIterator it(out, i); it; ++it)
          it.valueRef() = it.value() / d(i) * (columns ? d(it.col()) : 1.0);
      return out;
    };
    states_model.A = states_model.B = states_model.C = states_model.D = states_model.F =
        states_model.G = Eigen::MatrixXd();
    states_model.A_sparse = scaled(lm.A_sparse, true);
    states_model.B_sparse = scaled(lm.B_sparse, false);
    states_model.F_sparse = scaled(lm.F_sparse, false);
    std::vector<Eigen::Triplet<double>> diag;
    for (Eigen::Index i = 0; i < ni; ++i) diag.emplace_back(i, i, d(i));
    states_model.C_sparse.resize(ni, ni);
    states_model.C_sparse.setFromTriplets(diag.begin(), diag.end());
    states_model.D_sparse.resize(ni, static_cast<Eigen::Index>(m));
    states_model.D_sparse.setZero();
    states_model.G_sparse = states_model.D_sparse;
  };
  std::optional<FrequencyResponse> states_response;
  const long block = std::min<long>(kBlock, steps + 1);
  const long chunks = chunks_of(block);

  // What a segment of the run (the inputs between two switches, or the whole run) needs: its
  // constant inputs, its harmonics' particular solution and their table over a block.
  struct Segment {
    Eigen::VectorXd constant;
    std::vector<double> omega;
    Eigen::MatrixXcd X, H;
    Eigen::MatrixXd Hr, Hi;
    std::vector<double> table;
    Eigen::ArrayXd cb, sb;  // e^{iω block dt}
    Eigen::VectorXd gamma, offset;
    [[nodiscard]] Eigen::Index harmonics() const { return static_cast<Eigen::Index>(omega.size()); }
    // x_p(t) = Re Σ X(ω) e^{iωt}.
    [[nodiscard]] Eigen::VectorXd particular(double t) const {
      Eigen::VectorXd x = Eigen::VectorXd::Zero(X.rows());
      for (Eigen::Index w = 0; w < harmonics(); ++w) {
        const double a = omega[static_cast<std::size_t>(w)] * t;
        x += X.col(w).real() * std::cos(a) - X.col(w).imag() * std::sin(a);
      }
      return x;
    }
  };
  auto make_segment = [&](double t) {
    Segment seg;
    // The constant part of the inputs, and the harmonics grouped by frequency: P(ω) over inputs.
    seg.constant = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(m));
    std::map<double, Eigen::VectorXcd> by_omega;
    for (std::size_t j = 0; j < m; ++j) {
      const HarmonicSignal& in = piece(j, t);
      if (in.omega.size() != in.phasor.size())
        throw Error("simulate_exact_linear: input '" + system.inputs()[j].name + "' has " +
                    std::to_string(in.omega.size()) + " frequencies and " +
                    std::to_string(in.phasor.size()) + " phasors");
      seg.constant[static_cast<Eigen::Index>(j)] = in.constant;
      for (std::size_t k = 0; k < in.omega.size(); ++k) {
        if (in.omega[k] == 0.0) {
          seg.constant[static_cast<Eigen::Index>(j)] += in.phasor[k].real();
          continue;
        }
        auto [it, fresh] = by_omega.try_emplace(in.omega[k]);
        if (fresh) it->second = Eigen::VectorXcd::Zero(static_cast<Eigen::Index>(m));
        it->second[static_cast<Eigen::Index>(j)] += in.phasor[k];
      }
    }
    const auto nw = static_cast<Eigen::Index>(by_omega.size());
    seg.X.resize(ni, nw);
    seg.H.resize(nc, nw);
    if (nw > 0 && !states_response) {
      make_states_model();
      states_response.emplace(states_model);
    }
    Eigen::Index w = 0;
    for (const auto& [om, P] : by_omega) {
      seg.omega.push_back(om);
      const double hz = om / (2.0 * std::numbers::pi);
      const double omega = om;  // a structured binding cannot be captured (C++20, clang 14)
      auto singular = [omega]() {
        return Error("simulate_exact_linear: iω I − A is singular at ω = " + format_number(omega) +
                     " rad/s (an undamped mode at a forcing frequency has no bounded particular "
                     "solution)");
      };
      try {
        seg.X.col(w) = states_response->response(hz, P);
      } catch (const Error&) {
        throw singular();
      }
      if (sparse) {
        // The sparse LU knows no eigenvalues: in the balanced coordinates, ‖rhs‖ / ‖x‖ bounds
        // the smallest singular value of iω I − A from above, and below 1e-12 max(1, ω) (the
        // dense method's distance to a pole) the frequency is on an undamped mode to rounding.
        const Eigen::VectorXcd rhs =
            lm.B_sparse.cast<std::complex<double>>() * P +
            std::complex<double>(0.0, om) * (lm.F_sparse.cast<std::complex<double>>() * P);
        double rhs_norm = 0.0, x_norm = 0.0;
        for (Eigen::Index i = 0; i < ni; ++i) {
          const double d = d_inner(position[static_cast<std::size_t>(i)]);
          rhs_norm = std::max(rhs_norm, std::abs(rhs(i)) / d);
          x_norm = std::max(x_norm, std::abs(seg.X(i, w)) / d);
        }
        if (x_norm > 0.0 && rhs_norm <= 1e-12 * std::max(1.0, std::abs(om)) * x_norm)
          throw singular();
      }
      seg.H.col(w) =
          (sparse ? Eigen::VectorXcd(S_sparse.cast<std::complex<double>>() * seg.X.col(w))
                  : Eigen::VectorXcd(S * seg.X.col(w))) +
          (Dsel.cast<std::complex<double>>() +
           std::complex<double>(0.0, om) * Gsel.cast<std::complex<double>>()) *
              P;
      ++w;
    }
    // The harmonic part of the columns, a block of kBlock output times at a time: at the
    // block's first time t0, a(ω) = H(ω) e^{iω t0}, and at t0 + j dt the columns take
    // Re Σ_ω a(ω) e^{iω j dt} = [Re a, −Im a] · [cos ω j dt; sin ω j dt]: a product per column
    // and block against a table made once (product_by_chunks).
    Eigen::MatrixXd phases(block, 2 * nw);
    seg.cb.resize(nw);
    seg.sb.resize(nw);
    for (Eigen::Index v = 0; v < nw; ++v) {
      for (long j = 0; j < block; ++j) {
        const double a = seg.omega[static_cast<std::size_t>(v)] * static_cast<double>(j) * o.dt;
        phases(j, v) = std::cos(a);
        phases(j, nw + v) = std::sin(a);
      }
      const double a = seg.omega[static_cast<std::size_t>(v)] * static_cast<double>(block) * o.dt;
      seg.cb[v] = std::cos(a);
      seg.sb[v] = std::sin(a);
    }
    seg.table = by_chunks(phases);
    seg.Hr = seg.H.real();
    seg.Hi = seg.H.imag();
    seg.offset = m > 0 ? Eigen::VectorXd(Dsel * seg.constant) : Eigen::VectorXd::Zero(nc);
    if (!seg.X.allFinite() || !seg.H.allFinite()) {
      throw Error("simulate_exact_linear: the step's matrix exponential is not finite (dt = " +
                  format_number(o.dt) + " s on eigenvalues this large)");
    }
    return seg;
  };

  // The free response with the constant inputs, over one output step: the exponential of the
  // augmented matrix [[A, B c], [0, 0]] dt gives e^{A dt} and ∫₀^dt e^{Aσ} dσ B c; formed
  // balanced, e^{A dt} = D e^{D⁻¹ A D dt} D⁻¹ (D powers of two). With switches, the constants
  // change from segment to segment: [[A, B], [0, 0]] dt gives ∫₀^dt e^{Aσ} dσ B once, for all.
  const detail::Balanced balanced = sparse ? detail::Balanced{} : detail::balance(A);
  const Eigen::VectorXd& scale = balanced.scale;
  // e^{A h} and ∫₀^h e^{Aσ} dσ B (columns: `inputs`, the constant vectors to integrate).
  auto propagator = [&](double h, const Eigen::MatrixXd& inputs_b) {
    const Eigen::Index k = inputs_b.cols();
    Eigen::MatrixXd aug = Eigen::MatrixXd::Zero(ni + k, ni + k);
    aug.topLeftCorner(ni, ni) = balanced.matrix * h;
    if (k > 0) aug.topRightCorner(ni, k) = scale.cwiseInverse().asDiagonal() * inputs_b * h;
    const Eigen::MatrixXd expo = aug.exp();
    std::pair<Eigen::MatrixXd, Eigen::MatrixXd> out{
        scale.asDiagonal() * expo.topLeftCorner(ni, ni) * scale.cwiseInverse().asDiagonal(),
        scale.asDiagonal() * expo.topRightCorner(ni, k)};
    if (!out.first.allFinite() || !out.second.allFinite()) {
      throw Error("simulate_exact_linear: the step's matrix exponential is not finite (dt = " +
                  format_number(h) + " s on eigenvalues this large)");
    }
    return out;
  };
  // The sparse method's e^{A h} and ∫₀^h e^{Aσ} dσ B (in its order of the states), and the
  // bound on its dropped entries over the run's exponentials.
  auto sparse_propagator_of = [&](double h, const Eigen::MatrixXd& inputs_b) {
    SparseStep st = sparse_propagator(a_inner, d_inner, inputs_b, h);
    stats.exact_dropped = std::max(stats.exact_dropped, st.dropped);
    return st;
  };
  Segment cur = make_segment(o.t_start);
  Eigen::MatrixXd phi, integral_b;  // integral_b: ∫₀^dt e^{Aσ} dσ B, with switches
  RowSparse phi_sparse;
  // [[A, B c], [0, 0]], a zero column without inputs (as the exponential has always been).
  const Eigen::MatrixXd first_inputs = !switches.empty() ? B
                                       : m > 0           ? Eigen::MatrixXd(B * cur.constant)
                                               : Eigen::MatrixXd(Eigen::MatrixXd::Zero(ni, 1));
  if (sparse) {
    SparseStep st = sparse_propagator_of(o.dt, first_inputs);
    phi_sparse = std::move(st.phi);
    if (switches.empty()) {
      cur.gamma = st.integral.col(0);
    } else {
      integral_b = std::move(st.integral);
    }
  } else if (switches.empty()) {
    auto [p, g] = propagator(o.dt, first_inputs);
    phi = std::move(p);
    cur.gamma = g.col(0);
  } else {
    auto [p, g] = propagator(o.dt, first_inputs);
    phi = std::move(p);
    integral_b = std::move(g);
  }
  // The free part over h (a fraction of the step, to or from a switch).
  auto advance = [&](Eigen::VectorXd& w, double h) {
    if (sparse) {
      const SparseStep st = sparse_propagator_of(h, B);
      w = st.phi * w + st.integral * cur.constant;
    } else {
      const auto [p, g] = propagator(h, B);
      w = p * w + g * cur.constant;
    }
  };
  auto with_gamma = [&](Segment seg) {
    if (!switches.empty()) seg.gamma = integral_b * seg.constant;
    return seg;
  };
  cur = with_gamma(std::move(cur));

  Eigen::MatrixXd a_block, harmonic;
  // e^{iω t0}: from sincos every kResyncBlocks blocks, between them carried from block to block
  // by e^{iω block dt} (a few roundings, never more than kResyncBlocks of them).
  Eigen::ArrayXd c0, s0, c_next;
  long blocks = 0;
  auto harmonic_block = [&](double t0) {
    const Eigen::Index nw = cur.harmonics();
    if (blocks++ % kResyncBlocks == 0) {
      c0.resize(nw);
      s0.resize(nw);
      for (Eigen::Index w = 0; w < nw; ++w) {
        const double a = cur.omega[static_cast<std::size_t>(w)] * t0;
        c0[w] = std::cos(a);
        s0[w] = std::sin(a);
      }
    } else {
      c_next = c0 * cur.cb - s0 * cur.sb;
      s0 = c0 * cur.sb + s0 * cur.cb;
      c0 = c_next;
    }
    // a = (Hr + i Hi)(c0 + i s0): [Re a, −Im a].
    a_block.resize(2 * nw, nc);
    harmonic.resize(static_cast<Eigen::Index>(chunks * kChunk), nc);
    a_block.topRows(nw) = (cur.Hr.array().rowwise() * c0.transpose() -
                           cur.Hi.array().rowwise() * s0.transpose()).matrix().transpose();
    a_block.bottomRows(nw) = (-(cur.Hr.array().rowwise() * s0.transpose()) -
                              cur.Hi.array().rowwise() * c0.transpose()).matrix().transpose();
    for (Eigen::Index c = 0; c < nc; ++c) {
      product_by_chunks(cur.table.data(), chunks, 2 * nw, a_block.col(c).data(),
                        harmonic.col(c).data());
    }
  };
  // w = x − x_p, the part stepped by e^{A dt}; x_p(t_start) = Re X e^{iω t_start}.
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(ni);
  for (std::size_t i = 0; i < o.x0.size(); ++i) x0[static_cast<Eigen::Index>(i)] = o.x0[i];
  Eigen::VectorXd free = to_inner(x0 - cur.particular(o.t_start));
  // At a switch at τ, x is continuous: w takes the jump x_p,before(τ) − x_p,after(τ).
  std::size_t next_switch = 0;
  long segment_start = 0;  // the output step the segment's blocks count from
  auto switch_at = [&](double tau, long k) {
    Segment after = with_gamma(make_segment(tau));
    free += to_inner(cur.particular(tau) - after.particular(tau));
    cur = std::move(after);
    segment_start = k;
    blocks = 0;
    ++next_switch;
  };

  SimulationResult r;
  for (const std::size_t k : selected) r.names.push_back(all[k]);
  if (!o.sink) {
    r.columns.assign(r.names.size(), {});
    for (auto& c : r.columns) c.reserve(static_cast<std::size_t>(steps) + 1);
    r.time.reserve(static_cast<std::size_t>(steps) + 1);
  }
  // One product a step gives the columns' free part and the next free state: [S; e^{A dt}] w,
  // dense by chunks, or sparse by rows' stretches (S's columns in the sparse method's order).
  std::vector<double> step;
  Stretches columns_stretches;  // S, by rows' stretches (a row or two of a few states each)
  Bands phi_bands;              // e^{A dt}, by groups of rows
  const long step_chunks = chunks_of(nc + ni);
  if (sparse) {
    std::vector<Eigen::Triplet<double>> entries;
    for (Eigen::Index c = 0; c < nc; ++c)
      for (RowSparse::InnerIterator it(S_sparse, c); it; ++it)
        entries.emplace_back(c, position[static_cast<std::size_t>(it.col())], it.value());
    RowSparse columns_matrix(nc, ni);
    columns_matrix.setFromTriplets(entries.begin(), entries.end());
    columns_stretches = stretches_of(columns_matrix);
    phi_bands = bands_of(phi_sparse);
    stats.exact_method = ExactMethod::kSparse;
    stats.exact_stored = columns_stretches.stored() + phi_bands.stored();
  } else {
    Eigen::MatrixXd step_matrix(nc + ni, ni);
    step_matrix << S, phi;
    step = by_chunks(step_matrix);
    stats.exact_method = ExactMethod::kDense;
  }
  Eigen::VectorXd row(nc), out(step_chunks * kChunk);
  for (long k = 0; k <= steps; ++k) {
    const double t = o.t_start + static_cast<double>(k) * o.dt;
    // Switches at this output time: the row is the new segment's (right-continuous).
    while (next_switch < switches.size() && switches[next_switch] <= t)
      switch_at(switches[next_switch], k);
    const long j = (k - segment_start) % block;
    if (j == 0 && cur.harmonics() > 0) harmonic_block(t);
    if (sparse) {
      product(columns_stretches, free.data(), out.data());
      product(phi_bands, free.data(), out.data() + nc);
    } else {
      product_by_chunks(step.data(), step_chunks, ni, free.data(), out.data());
    }
    row = out.head(nc) + cur.offset;
    if (cur.harmonics() > 0) row += harmonic.row(static_cast<Eigen::Index>(j)).transpose();
    if (o.sink) {
      o.sink(t, std::span<const double>(row.data(), static_cast<std::size_t>(nc)));
    } else {
      r.time.push_back(t);
      for (Eigen::Index c = 0; c < nc; ++c) r.columns[static_cast<std::size_t>(c)].push_back(row[c]);
    }
    r.t_reached = t;
    if (k > 0 && o.progress) o.progress(t);
    if (o.stop && k < steps && j == block - 1 && o.stop()) {
      r.ok = false;
      r.message = "stopped at t = " + format_number(t) + " s";
      r.statistics = stats;
      return r;
    }
    const double t_next = o.t_start + static_cast<double>(k + 1) * o.dt;
    if (k < steps && next_switch < switches.size() && switches[next_switch] < t_next) {
      // Switches between this output time and the next: stepped to, each by the exponential of
      // its own fraction of the step.
      double at = t;
      while (next_switch < switches.size() && switches[next_switch] < t_next) {
        const double tau = switches[next_switch];
        advance(free, tau - at);
        switch_at(tau, k + 1);
        at = tau;
      }
      advance(free, t_next - at);
    } else {
      free = out.segment(nc, ni) + cur.gamma;
    }
  }
  stats.steps = steps;
  r.statistics = stats;
  return r;
}

}  // namespace bondgraph
