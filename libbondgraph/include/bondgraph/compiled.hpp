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

/// Scratch memory for one evaluation thread. Create one per solver run with
/// CompiledSystem::workspace(); it is not shared between threads.
class EvaluationWorkspace {
 public:
  EvaluationWorkspace() = default;

 private:
  friend class CompiledSystem;
  std::vector<double> slots;
  std::vector<double> coefficients;
  std::vector<double> stack;
};

class CompiledSystem {
 public:
  /// Compiles `system`; the parameters are bound at their values in the system unless
  /// `parameters` overrides some of them by name. Throws Error for an unknown parameter name.
  explicit CompiledSystem(const EquationSystem& system,
                          const std::unordered_map<std::string, double>& parameters = {});

  [[nodiscard]] std::size_t num_states() const { return n_; }
  [[nodiscard]] std::size_t num_inputs() const { return m_; }
  [[nodiscard]] std::size_t num_outputs() const { return outputs_.size(); }
  /// Number of algebraic variables (EquationSystem::algebraic()); 0 for an explicit ODE.
  [[nodiscard]] std::size_t num_algebraic() const { return algebraic_slots_.size(); }
  /// Number of tape operations after compilation (for reporting).
  [[nodiscard]] std::size_t tape_size() const { return steps_.size(); }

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
  /// enough to have explicit equations (EquationSystem::has_explicit_form()). Linear models use
  /// A itself.
  [[nodiscard]] bool has_jacobian() const { return has_jacobian_; }
  /// ∂f/∂x at (t, x, u, u̇), column-major n × n into `jac`, from the symbolic derivatives of the
  /// explicit equations compiled like the rest.
  void jacobian(double t, std::span<const double> x, std::span<const double> u,
                std::span<const double> du, std::span<double> jac, EvaluationWorkspace& w) const;
  /// y = g(t, x, u, u̇), after rhs() on the same workspace and arguments.
  void outputs(std::span<double> y, EvaluationWorkspace& w) const;

 private:
  struct Op {  // bytecode of a nonlinear expression
    enum class Code : std::uint8_t { kConst, kSlot, kAdd, kMul, kPow, kNeg, kCall } code;
    std::uint8_t function = 0;
    std::uint32_t arg = 0;  // slot index, constant index, or operand count
  };
  struct Program {
    std::uint32_t begin = 0, end = 0;  // into ops_
  };
  struct Step {
    std::uint32_t target;
    std::uint32_t begin, end;  // into terms_
    std::int32_t general;      // into generals_, or −1
  };
  struct Term {
    std::uint32_t slot;
    std::uint32_t coefficient;  // into the coefficient array
  };

  Program compile(const Expr& e, const std::unordered_map<std::string, std::uint32_t>& slots,
                  const std::unordered_map<std::string, double>& params);
  double run(const Program& p, const EvaluationWorkspace& w) const;
  // Copies t, x, u and u̇ (zero when du is empty) into their slots.
  void load_leaves(double t, std::span<const double> x, std::span<const double> u,
                   std::span<const double> du, EvaluationWorkspace& w) const;
  void run_steps(double t, std::span<const double> x, std::span<const double> u,
                 std::span<const double> du, std::span<double> xdot, EvaluationWorkspace& w) const;

  std::size_t n_ = 0, m_ = 0;
  std::uint32_t x_slot_ = 0, u_slot_ = 0, dx_slot_ = 0, du_slot_ = 0, t_slot_ = 0, num_slots_ = 0;
  std::vector<Step> steps_;
  std::vector<Term> terms_;
  std::vector<double> constant_coefficients_;
  std::vector<std::pair<std::uint32_t, Program>> variable_coefficients_;  // recomputed per call
  std::vector<Program> generals_;
  std::vector<Op> ops_;
  std::vector<double> constants_;
  std::vector<Term> xdot_;  // ẋ_i = coefficient · slot
  std::vector<Program> outputs_;
  std::vector<std::uint32_t> algebraic_slots_;
  struct JacobianEntry {
    std::uint32_t index;  // j·n + i
    Program program;
  };
  bool has_jacobian_ = false;
  std::vector<JacobianEntry> jacobian_;
  std::vector<Program> residuals_;
};

}  // namespace bondgraph
