#pragma once
/// @file
/// A compiled, allocation-free evaluator of derived state equations: the form solvers call.
///
/// Compilation folds the assignment program into a flat tape: copies (the bulk of a junction
/// structure) become aliases, steps nothing reads are dropped, coefficients become numbers, and
/// nonlinear expressions become stack-machine bytecode. Evaluation then touches each remaining
/// operand once.

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "bondgraph/equations.hpp"

namespace bondgraph {

namespace detail {
class CompiledProgram;
}

/// Scratch memory for one evaluation thread. Create one per solver run with
/// CompiledSystem::workspace(); it is not shared between threads.
class EvaluationWorkspace {
 public:
  EvaluationWorkspace() = default;

 private:
  friend class detail::CompiledProgram;
  std::vector<double> slots;
  std::vector<double> coefficients;
  std::vector<double> stack;
  std::vector<double> gradients;  // the sparse Jacobian's intermediate rows, then its rows
};

/// The part of a compiled program that some of its outputs read: CompiledSystem::select_outputs()
/// makes it, CompiledSystem::outputs(selection, ...) evaluates it.
class OutputSelection {
 public:
  OutputSelection() = default;
  /// Whether the selected outputs read the inputs u, or their rates u̇ (directly or through the
  /// program steps they need): when not, the caller need not compute them.
  [[nodiscard]] bool reads_inputs() const { return inputs_; }
  [[nodiscard]] bool reads_input_rates() const { return rates_; }
  /// The number of program steps one evaluation runs (for reporting).
  [[nodiscard]] std::size_t steps() const { return steps_.size(); }

 private:
  friend class detail::CompiledProgram;
  std::vector<std::uint32_t> outputs_;       // into CompiledSystem's outputs
  std::vector<std::uint32_t> steps_;         // into its steps, in program order
  std::vector<std::uint32_t> coefficients_;  // into its variable coefficients
  bool all_steps_ = false;  // a modulated coefficient reads a computed slot: run every step
  bool inputs_ = false, rates_ = false;
};

class CompiledSystem {
 public:
  /// Compiles `system`; the parameters are bound at their values in the system unless
  /// `parameters` overrides some of them by name. Every parameter can be overridden: numerically
  /// solved algebraic loops are solved again at the values given. Throws Error for an unknown
  /// parameter name, for a loop that is singular at the values given, and for an override that
  /// changes a value when system.parameters_fixed() says why it cannot.
  explicit CompiledSystem(const EquationSystem& system,
                          const std::unordered_map<std::string, double>& parameters = {});

  [[nodiscard]] std::size_t num_states() const;
  [[nodiscard]] std::size_t num_inputs() const;
  [[nodiscard]] std::size_t num_outputs() const;
  /// Number of algebraic variables (EquationSystem::algebraic()); 0 for an explicit ODE.
  [[nodiscard]] std::size_t num_algebraic() const;
  /// Number of tape operations after compilation (for reporting).
  [[nodiscard]] std::size_t tape_size() const;

  [[nodiscard]] EvaluationWorkspace workspace() const;

  /// ẋ = f(t, x, u, u̇). `du` may be empty (input rates taken as zero).
  void rhs(double t, std::span<const double> x, std::span<const double> u,
           std::span<const double> du, std::span<double> xdot, EvaluationWorkspace& w) const;
  /// For a DAE: ẋ = f(t, x, z, u, u̇) and the residuals g(t, x, z, u, u̇) (zero on the solution)
  /// at algebraic values z.
  void rhs(double t, std::span<const double> x, std::span<const double> z,
           std::span<const double> u, std::span<const double> du, std::span<double> xdot,
           std::span<double> residual, EvaluationWorkspace& w) const;
  /// Whether jacobian() is available: an explicit nonlinear ODE of at most 400 states small
  /// enough to have explicit equations (EquationSystem::has_explicit_form()), or any nonlinear
  /// explicit ODE with a sparse Jacobian. Linear models use A itself, unless compiled with
  /// overrides (A is of the system's values): then they have the sparse Jacobian too.
  [[nodiscard]] bool has_jacobian() const;
  /// ∂f/∂x at (t, x, u, u̇), column-major n × n into `jac`: from the symbolic derivatives of the
  /// explicit equations where they exist, otherwise from the sparse Jacobian.
  void jacobian(double t, std::span<const double> x, std::span<const double> u,
                std::span<const double> du, std::span<double> jac, EvaluationWorkspace& w) const;

  /// Whether the sparse Jacobian is available: for every nonlinear model, ODE or DAE, unless its
  /// derivatives fill more than a budget linear in the size of the tape (a dense coupling).
  /// Linear models use A itself, unless compiled with overrides.
  [[nodiscard]] bool has_sparse_jacobian() const;
  /// Rows and columns of the sparse Jacobian: the states, then a DAE's algebraic variables.
  [[nodiscard]] std::size_t jacobian_dimension() const;
  /// The pattern of ∂(f, g)/∂(x, z) in compressed sparse rows: row i holds the entries
  /// [row_begin[i], row_begin[i + 1]) of jacobian_columns(), columns ascending. Every diagonal
  /// entry is in it, an explicit zero where a row does not depend on its own variable, because
  /// solvers form I − γJ in place. Empty unless has_sparse_jacobian().
  [[nodiscard]] const std::vector<std::size_t>& jacobian_row_begin() const;
  [[nodiscard]] const std::vector<std::uint32_t>& jacobian_columns() const;
  /// The entries of ∂f/∂x in pattern order (jacobian_columns().size() of them) at (t, x, u, u̇):
  /// the local symbolic derivatives of each nonlinear law, compiled, chained through the
  /// assignment program; no equation is expanded. Precondition: has_sparse_jacobian(), an ODE.
  void sparse_jacobian(double t, std::span<const double> x, std::span<const double> u,
                       std::span<const double> du, std::span<double> values,
                       EvaluationWorkspace& w) const;
  /// For a DAE: the entries of ∂(f, g)/∂(x, z) at algebraic values z, rows and columns ordered
  /// states first, then algebraic variables.
  void sparse_jacobian(double t, std::span<const double> x, std::span<const double> z,
                       std::span<const double> u, std::span<const double> du,
                       std::span<double> values, EvaluationWorkspace& w) const;
  /// y = g(t, x, u, u̇), after rhs() on the same workspace and arguments.
  void outputs(std::span<double> y, EvaluationWorkspace& w) const;
  /// The outputs `which` (indices into EquationSystem::outputs(), in the order wanted) with just
  /// the program steps they read: a state's value reads none, a bond variable the steps on its
  /// path from the states and inputs. For an explicit ODE (num_algebraic() == 0).
  [[nodiscard]] OutputSelection select_outputs(std::span<const std::size_t> which) const;
  /// The selected outputs at (t, x, u, u̇), in the selection's order, without running the rest of
  /// the program (bit for bit what rhs() then outputs() give). `u` and `du` are read only when
  /// the selection reads_inputs() and reads_input_rates(); otherwise they may hold anything of
  /// the right size (`du` may be empty).
  void outputs(const OutputSelection& selection, double t, std::span<const double> x,
               std::span<const double> u, std::span<const double> du, std::span<double> y,
               EvaluationWorkspace& w) const;

 private:
  std::shared_ptr<const detail::CompiledProgram> program_;
};

}  // namespace bondgraph
