// The exact response of a linear time-invariant model to constant and harmonic inputs
// (simulate_exact_linear, bondgraph/simulation.hpp; docs/simulation.md, "Exact linear runs").

#include <algorithm>
#include <cmath>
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
// e^{iω t} is carried from output time to output time by one multiplication and made afresh
// from ω t this often, so that rounding does not build up over long runs.
constexpr long kResync = 64;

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
  // Per frequency: the particular state X(ω) = (iω I − A)⁻¹ (B + iω F) P(ω) and its columns
  // H(ω) = S X + (D + iω G) P, by FrequencyResponse's balanced solve (the states' mixed units
  // leave iω I − A badly conditioned unbalanced: on the truck, 2e-7 of a displacement).
  LinearModel columns_model = lm, states_model = lm;
  columns_model.C = S;
  columns_model.D = Dsel;
  columns_model.G = Gsel;
  states_model.C = Eigen::MatrixXd::Identity(ni, ni);
  states_model.D = Eigen::MatrixXd::Zero(ni, static_cast<Eigen::Index>(m));
  states_model.G = states_model.D;
  for (LinearModel* model : {&columns_model, &states_model}) {
    model->C_sparse = model->C.sparseView();
    model->D_sparse = model->D.sparseView();
    model->G_sparse = model->G.sparseView();
  }
  const auto nw = static_cast<Eigen::Index>(by_omega.size());
  std::vector<double> omega;
  Eigen::MatrixXcd X(ni, nw), H(nc, nw);
  if (nw > 0) {
    const FrequencyResponse columns_response(columns_model), states_response(states_model);
    Eigen::Index w = 0;
    for (const auto& [om, P] : by_omega) {
      omega.push_back(om);
      const double hz = om / (2.0 * std::numbers::pi);
      try {
        H.col(w) = columns_response.response(hz, P);
        X.col(w) = states_response.response(hz, P);
      } catch (const Error&) {
        throw Error("simulate_exact_linear: iω I − A is singular at ω = " + format_number(om) +
                    " rad/s (an undamped mode at a forcing frequency has no bounded particular "
                    "solution)");
      }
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

  // e^{iωt} as its real and imaginary parts zs = [zr; zi], so that Re(H z) = [Hr, −Hi] zs is
  // one real product per step, most of a step's work on a road of many harmonics.
  Eigen::VectorXd zs(2 * nw), cs(2 * nw), zr_next(nw);
  auto phasors_at = [&](double t, Eigen::VectorXd& out) {
    for (Eigen::Index w = 0; w < nw; ++w) {
      const double a = omega[static_cast<std::size_t>(w)] * t;
      out[w] = std::cos(a);
      out[nw + w] = std::sin(a);
    }
  };
  phasors_at(o.t_start, zs);
  phasors_at(o.dt, cs);
  auto zr = zs.head(nw);
  auto zi = zs.tail(nw);
  const auto cr = cs.head(nw);
  const auto ci = cs.tail(nw);
  Eigen::MatrixXd Hs(nc, 2 * nw);
  Hs << H.real(), -H.imag();
  // w = x − x_p, the part stepped by e^{A dt}.
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(ni);
  for (std::size_t i = 0; i < o.x0.size(); ++i) x0[static_cast<Eigen::Index>(i)] = o.x0[i];
  Eigen::VectorXd free = x0 - X.real() * zr + X.imag() * zi;

  SimulationResult r;
  for (const std::size_t k : selected) r.names.push_back(all[k]);
  if (!o.sink) {
    r.columns.assign(r.names.size(), {});
    for (auto& c : r.columns) c.reserve(static_cast<std::size_t>(steps) + 1);
    r.time.reserve(static_cast<std::size_t>(steps) + 1);
  }
  Eigen::VectorXd row(nc), next(ni);
  for (long k = 0; k <= steps; ++k) {
    const double t = o.t_start + static_cast<double>(k) * o.dt;
    if (k > 0 && k % kResync == 0) phasors_at(t, zs);
    row.noalias() = S * free + offset;
    if (nw > 0) row.noalias() += Hs * zs;
    if (o.sink) {
      o.sink(t, std::span<const double>(row.data(), static_cast<std::size_t>(nc)));
    } else {
      r.time.push_back(t);
      for (Eigen::Index c = 0; c < nc; ++c) r.columns[static_cast<std::size_t>(c)].push_back(row[c]);
    }
    r.t_reached = t;
    if (k > 0 && o.progress) o.progress(t);
    next.noalias() = phi * free;
    free = next + gamma;
    // (zr + i zi)(cr + i ci)
    zr_next = zr.cwiseProduct(cr) - zi.cwiseProduct(ci);
    zi = zr.cwiseProduct(ci) + zi.cwiseProduct(cr);
    zr = zr_next;
  }
  r.statistics.steps = steps;
  return r;
}

}  // namespace bondgraph
