#include "bondgraph/linearize.hpp"

#include <cmath>
#include <functional>
#include <unordered_map>

namespace bondgraph {

namespace {

using Sparse = Eigen::SparseMatrix<double, Eigen::RowMajor>;

// ∂rows/∂names at `values`, dense; names[j] absent from an expression give a structural zero.
Eigen::MatrixXd jacobian(const std::vector<Expr>& rows, const std::vector<std::string>& names,
                         const std::unordered_map<std::string, double>& values, const char* what) {
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(rows.size()),
                                            static_cast<Eigen::Index>(names.size()));
  for (std::size_t i = 0; i < rows.size(); ++i) {
    for (std::size_t j = 0; j < names.size(); ++j) {
      if (!rows[i].depends_on(names[j])) continue;
      const double v = rows[i].derivative(names[j]).evaluate(values);
      if (!std::isfinite(v)) {
        throw Error("error: linearisation: the derivative of " + std::string(what) + " " +
                    std::to_string(i + 1) + " by " + names[j] + " is " + format_number(v) +
                    " at the operating point");
      }
      m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = v;
    }
  }
  return m;
}

}  // namespace

LinearModel linearize(const EquationSystem& system, const OperatingPoint& point,
                      Eigen::VectorXd* residual_rate) {
  const std::size_t n = system.states().size(), m = system.inputs().size();
  if (static_cast<std::size_t>(point.x.size()) != n ||
      static_cast<std::size_t>(point.u.size()) != m) {
    throw Error("error: linearisation: expected " + std::to_string(n) + " states and " +
                std::to_string(m) + " inputs, got " + std::to_string(point.x.size()) + " and " +
                std::to_string(point.u.size()));
  }
  if (system.is_linear()) {
    if (residual_rate != nullptr) {
      const LinearModel& lm = system.linear();
      *residual_rate = lm.A_sparse * point.x + lm.B_sparse * point.u;
    }
    return system.linear();
  }
  if (system.is_dae()) {
    throw Error(
        "error: linearisation of a DAE is not supported: its algebraic variables would have to "
        "be eliminated first");
  }
  if (!system.has_explicit_form()) {
    throw Error(
        "error: linearisation needs the explicit state equations, which are built for models up "
        "to DerivationOptions::symbolic_limit bonds");
  }
  // Equations that read t change with time: a linearisation at one instant says nothing of
  // their modes or of a stationary response (a parametrically excited oscillator grows where
  // its frozen linearisation decays).
  for (std::size_t i = 0; i < n; ++i) {
    if (system.explicit_state_equations()[i].depends_on("t")) {
      throw Error("error: linearisation: d" + system.states()[i].name +
                  "/dt reads t: the equations vary in time, and a linearisation at one instant "
                  "does not describe them");
    }
  }
  std::unordered_map<std::string, double> values = system.parameter_values();
  values["t"] = point.t;
  std::vector<std::string> xs, us, rates;
  for (std::size_t i = 0; i < n; ++i) {
    xs.push_back(system.states()[i].name);
    values[xs.back()] = point.x[static_cast<Eigen::Index>(i)];
  }
  for (std::size_t j = 0; j < m; ++j) {
    us.push_back(system.inputs()[j].name);
    values[us.back()] = point.u[static_cast<Eigen::Index>(j)];
    rates.push_back("der_" + us.back());
    values[rates.back()] = 0.0;  // the point is held still: its inputs do not move
  }
  const auto& f = system.explicit_state_equations();
  const auto& g = system.explicit_outputs();
  LinearModel lm;
  lm.A = jacobian(f, xs, values, "state equation");
  lm.B = jacobian(f, us, values, "state equation");
  lm.F = jacobian(f, rates, values, "state equation");
  lm.C = jacobian(g, xs, values, "output");
  lm.D = jacobian(g, us, values, "output");
  lm.G = jacobian(g, rates, values, "output");
  lm.A_sparse = lm.A.sparseView();
  lm.B_sparse = lm.B.sparseView();
  lm.F_sparse = lm.F.sparseView();
  lm.C_sparse = lm.C.sparseView();
  lm.D_sparse = lm.D.sparseView();
  lm.G_sparse = lm.G.sparseView();
  if (residual_rate != nullptr) {
    residual_rate->resize(static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i)
      (*residual_rate)[static_cast<Eigen::Index>(i)] = f[i].evaluate(values);
  }
  return lm;
}

}  // namespace bondgraph
