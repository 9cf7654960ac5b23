#pragma once
/// @file
/// Linearisation of nonlinear state equations about an operating point, for the linear analyses
/// (modes, frequency response, random vibration) of state-modulated and nonlinear models.

#include <string>
#include <vector>

#include <Eigen/Dense>

#include "bondgraph/equations.hpp"

namespace bondgraph {

/// Where a model is linearised: the states, the inputs and the time (for laws that read t).
struct OperatingPoint {
  Eigen::VectorXd x;  ///< one value per EquationSystem::states()
  Eigen::VectorXd u;  ///< one value per EquationSystem::inputs()
  double t = 0.0;     ///< [s]
};

/// The state equations linearised about `point`: A = ∂f/∂x, B = ∂f/∂u, F = ∂f/∂u̇, and C, D, G
/// likewise for the outputs, every entry the symbolic partial derivative of the explicit form
/// evaluated at the point (exact; no difference quotients). A model that is linear already
/// gives its own matrices whatever the point. The point need not be an equilibrium: the
/// linearisation then describes small deviations from the trajectory through it, and
/// `residual_rate` (ẋ there) says how far it is from one.
///
/// Throws Error for state equations that read t (time-varying: a linearisation at one instant
/// does not describe them), for a DAE (its algebraic variables would need eliminating first) and
/// for a model without the explicit form (above DerivationOptions::symbolic_limit bonds), and when
/// the point's sizes do not match the system's or a derivative is not finite there.
[[nodiscard]] LinearModel linearize(const EquationSystem& system, const OperatingPoint& point,
                                    Eigen::VectorXd* residual_rate = nullptr);

}  // namespace bondgraph
