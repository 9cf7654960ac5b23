// The exact response of a linear time-invariant model to constant and harmonic inputs
// (simulate_exact_linear, bondgraph/simulation.hpp; docs/simulation.md, "Exact linear runs").

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <numbers>

#include <unsupported/Eigen/MatrixFunctions>

#include "balance.hpp"
#include "bondgraph/analysis.hpp"
#include "bondgraph/simulation.hpp"
#include "simulation_detail.hpp"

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

}  // namespace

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
  if (n > kMostStates) {
    throw Error("simulate_exact_linear: " + std::to_string(n) + " states, more than the " +
                std::to_string(kMostStates) + " whose matrix exponential is formed densely");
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
  // Dense A, B, C, D, F, G (the sparse forms are always there; the dense ones up to a size).
  // (F, the inputs' rates into ẋ, enters through FrequencyResponse only.)
  const Eigen::MatrixXd A(lm.A_sparse), B(lm.B_sparse), C(lm.C_sparse), D(lm.D_sparse),
      G(lm.G_sparse);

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
  // Column c = S.row(c) · x + Dsel.row(c) · u + Gsel.row(c) · u̇.
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(nc, ni);
  Eigen::MatrixXd Dsel = Eigen::MatrixXd::Zero(nc, static_cast<Eigen::Index>(m));
  Eigen::MatrixXd Gsel = Eigen::MatrixXd::Zero(nc, static_cast<Eigen::Index>(m));
  for (Eigen::Index c = 0; c < nc; ++c) {
    const std::size_t k = selected[static_cast<std::size_t>(c)];
    if (k < n_out) {
      const auto r = static_cast<Eigen::Index>(k);
      S.row(c) = C.row(r);
      if (m > 0) {
        Dsel.row(c) = D.row(r);
        Gsel.row(c) = G.row(r);
      }
    } else {
      S(c, static_cast<Eigen::Index>(k - n_out)) = 1.0;
    }
  }

  // The constant part of the inputs, and the harmonics grouped by frequency: P(ω) over inputs.
  Eigen::VectorXd constant = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(m));
  std::map<double, Eigen::VectorXcd> by_omega;
  for (std::size_t j = 0; j < m; ++j) {
    const HarmonicSignal& in = inputs[j];
    if (in.omega.size() != in.phasor.size())
      throw Error("simulate_exact_linear: input '" + system.inputs()[j].name + "' has " +
                  std::to_string(in.omega.size()) + " frequencies and " +
                  std::to_string(in.phasor.size()) + " phasors");
    constant[static_cast<Eigen::Index>(j)] = in.constant;
    for (std::size_t k = 0; k < in.omega.size(); ++k) {
      if (in.omega[k] == 0.0) {
        constant[static_cast<Eigen::Index>(j)] += in.phasor[k].real();
        continue;
      }
      auto [it, fresh] = by_omega.try_emplace(in.omega[k]);
      if (fresh) it->second = Eigen::VectorXcd::Zero(static_cast<Eigen::Index>(m));
      it->second[static_cast<Eigen::Index>(j)] += in.phasor[k];
    }
  }
  // Per frequency: the particular state X(ω) = (iω I − A)⁻¹ (B + iω F) P(ω), by
  // FrequencyResponse's balanced solve (the states' mixed units leave iω I − A badly conditioned
  // unbalanced: on the truck, 2e-7 of a displacement), and its columns H(ω) = S X + (D + iω G) P.
  LinearModel states_model = lm;
  states_model.C = Eigen::MatrixXd::Identity(ni, ni);
  states_model.D = Eigen::MatrixXd::Zero(ni, static_cast<Eigen::Index>(m));
  states_model.G = states_model.D;
  states_model.C_sparse = states_model.C.sparseView();
  states_model.D_sparse = states_model.D.sparseView();
  states_model.G_sparse = states_model.G.sparseView();
  const auto nw = static_cast<Eigen::Index>(by_omega.size());
  std::vector<double> omega;
  Eigen::MatrixXcd X(ni, nw), H(nc, nw);
  if (nw > 0) {
    const FrequencyResponse states_response(states_model);
    Eigen::Index w = 0;
    for (const auto& [om, P] : by_omega) {
      omega.push_back(om);
      const double hz = om / (2.0 * std::numbers::pi);
      try {
        X.col(w) = states_response.response(hz, P);
      } catch (const Error&) {
        throw Error("simulate_exact_linear: iω I − A is singular at ω = " + format_number(om) +
                    " rad/s (an undamped mode at a forcing frequency has no bounded particular "
                    "solution)");
      }
      H.col(w) = S * X.col(w) + (Dsel.cast<std::complex<double>>() +
                                 std::complex<double>(0.0, om) * Gsel.cast<std::complex<double>>()) *
                                    P;
      ++w;
    }
  }
  // The free response with the constant inputs, over one output step: the exponential of the
  // augmented matrix [[A, B c], [0, 0]] dt gives e^{A dt} and ∫₀^dt e^{Aσ} dσ B c; formed
  // balanced, e^{A dt} = D e^{D⁻¹ A D dt} D⁻¹ (D powers of two).
  const detail::Balanced balanced = detail::balance(A);
  const Eigen::VectorXd& scale = balanced.scale;
  Eigen::MatrixXd aug = Eigen::MatrixXd::Zero(ni + 1, ni + 1);
  aug.topLeftCorner(ni, ni) = balanced.matrix * o.dt;
  if (m > 0) aug.topRightCorner(ni, 1) = scale.cwiseInverse().asDiagonal() * (B * constant) * o.dt;
  const Eigen::MatrixXd expo = aug.exp();
  const Eigen::MatrixXd phi =
      scale.asDiagonal() * expo.topLeftCorner(ni, ni) * scale.cwiseInverse().asDiagonal();
  const Eigen::VectorXd gamma = scale.asDiagonal() * expo.topRightCorner(ni, 1);
  const Eigen::VectorXd offset = m > 0 ? Eigen::VectorXd(Dsel * constant) : Eigen::VectorXd::Zero(nc);
  if (!phi.allFinite() || !gamma.allFinite() || !X.allFinite() || !H.allFinite()) {
    throw Error("simulate_exact_linear: the step's matrix exponential is not finite (dt = " +
                format_number(o.dt) + " s on eigenvalues this large)");
  }

  // The harmonic part of the columns, a block of kBlock output times at a time: at the block's
  // first time t0, a(ω) = H(ω) e^{iω t0}, and at t0 + j dt the columns take Re Σ_ω a(ω) e^{iω j dt}
  // = [Re a, −Im a] · [cos ω j dt; sin ω j dt]: a product per column and block against a table
  // made once (product_by_chunks).
  const long block = std::min<long>(kBlock, steps + 1);
  const long chunks = chunks_of(block);
  Eigen::MatrixXd phases(block, 2 * nw);
  for (Eigen::Index w = 0; w < nw; ++w) {
    for (long j = 0; j < block; ++j) {
      const double a = omega[static_cast<std::size_t>(w)] * static_cast<double>(j) * o.dt;
      phases(j, w) = std::cos(a);
      phases(j, nw + w) = std::sin(a);
    }
  }
  const std::vector<double> table = by_chunks(phases);
  const Eigen::MatrixXd Hr = H.real(), Hi = H.imag();
  Eigen::MatrixXd a_block(2 * nw, nc),
      harmonic = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(chunks * kChunk), nc);
  // e^{iω t0}: from sincos every kResyncBlocks blocks, between them carried from block to block
  // by e^{iω block dt} (a few roundings, never more than kResyncBlocks of them).
  Eigen::ArrayXd c0(nw), s0(nw), cb(nw), sb(nw), c_next(nw);
  for (Eigen::Index w = 0; w < nw; ++w) {
    const double a = omega[static_cast<std::size_t>(w)] * static_cast<double>(block) * o.dt;
    cb[w] = std::cos(a);
    sb[w] = std::sin(a);
  }
  long blocks = 0;
  auto harmonic_block = [&](double t0) {
    if (blocks++ % kResyncBlocks == 0) {
      for (Eigen::Index w = 0; w < nw; ++w) {
        const double a = omega[static_cast<std::size_t>(w)] * t0;
        c0[w] = std::cos(a);
        s0[w] = std::sin(a);
      }
    } else {
      c_next = c0 * cb - s0 * sb;
      s0 = c0 * sb + s0 * cb;
      c0 = c_next;
    }
    // a = (Hr + i Hi)(c0 + i s0): [Re a, −Im a].
    a_block.topRows(nw) = (Hr.array().rowwise() * c0.transpose() -
                           Hi.array().rowwise() * s0.transpose()).matrix().transpose();
    a_block.bottomRows(nw) = (-(Hr.array().rowwise() * s0.transpose()) -
                              Hi.array().rowwise() * c0.transpose()).matrix().transpose();
    for (Eigen::Index c = 0; c < nc; ++c) {
      product_by_chunks(table.data(), chunks, 2 * nw, a_block.col(c).data(),
                        harmonic.col(c).data());
    }
  };
  // w = x − x_p, the part stepped by e^{A dt}; x_p(t_start) = Re X e^{iω t_start}.
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(ni);
  for (std::size_t i = 0; i < o.x0.size(); ++i) x0[static_cast<Eigen::Index>(i)] = o.x0[i];
  Eigen::VectorXd free = x0;
  for (Eigen::Index w = 0; w < nw; ++w) {
    const double a = omega[static_cast<std::size_t>(w)] * o.t_start;
    free -= X.col(w).real() * std::cos(a) - X.col(w).imag() * std::sin(a);
  }

  SimulationResult r;
  for (const std::size_t k : selected) r.names.push_back(all[k]);
  if (!o.sink) {
    r.columns.assign(r.names.size(), {});
    for (auto& c : r.columns) c.reserve(static_cast<std::size_t>(steps) + 1);
    r.time.reserve(static_cast<std::size_t>(steps) + 1);
  }
  // One product a step gives the columns' free part and the next free state: [S; e^{A dt}] w.
  Eigen::MatrixXd step_matrix(nc + ni, ni);
  step_matrix << S, phi;
  const std::vector<double> step = by_chunks(step_matrix);
  const long step_chunks = chunks_of(nc + ni);
  Eigen::VectorXd row(nc), out(step_chunks * kChunk);
  for (long k = 0; k <= steps; ++k) {
    const double t = o.t_start + static_cast<double>(k) * o.dt;
    const long j = k % block;
    if (j == 0 && nw > 0) harmonic_block(t);
    product_by_chunks(step.data(), step_chunks, ni, free.data(), out.data());
    row = out.head(nc) + offset;
    if (nw > 0) row += harmonic.row(static_cast<Eigen::Index>(j)).transpose();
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
      return r;
    }
    free = out.segment(nc, ni) + gamma;
  }
  r.statistics.steps = steps;
  return r;
}

}  // namespace bondgraph
