#pragma once
// The program behind bondgraph::CompiledSystem (its public header shows only the interface):
// the flat tape, the bytecode of nonlinear expressions, the Jacobians' tapes.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "bondgraph/compiled.hpp"

namespace bondgraph::detail {

/// What CompiledSystem holds: the tape and its programs. Library-internal; CompiledSystem
/// forwards its interface here.
class CompiledProgram {
 public:
  // CompiledSystem's interface (documented in its header), which forwards here.
  explicit CompiledProgram(const EquationSystem& system,
                          const std::unordered_map<std::string, double>& parameters = {});

  [[nodiscard]] std::size_t num_states() const { return n_; }
  [[nodiscard]] std::size_t num_inputs() const { return m_; }
  [[nodiscard]] std::size_t num_outputs() const { return outputs_.size(); }
  [[nodiscard]] std::size_t num_algebraic() const { return algebraic_slots_.size(); }
  [[nodiscard]] std::size_t tape_size() const { return steps_.size(); }

  [[nodiscard]] EvaluationWorkspace workspace() const;

  void rhs(double t, std::span<const double> x, std::span<const double> u,
           std::span<const double> du, std::span<double> xdot, EvaluationWorkspace& w) const;
  void rhs(double t, std::span<const double> x, std::span<const double> z,
           std::span<const double> u, std::span<const double> du, std::span<double> xdot,
           std::span<double> residual, EvaluationWorkspace& w) const;
  [[nodiscard]] bool has_jacobian() const {
    return has_jacobian_ || (has_sparse_jacobian_ && algebraic_slots_.empty());
  }
  void jacobian(double t, std::span<const double> x, std::span<const double> u,
                std::span<const double> du, std::span<double> jac, EvaluationWorkspace& w) const;

  [[nodiscard]] bool has_sparse_jacobian() const { return has_sparse_jacobian_; }
  [[nodiscard]] std::size_t jacobian_dimension() const { return n_ + algebraic_slots_.size(); }
  [[nodiscard]] const std::vector<std::size_t>& jacobian_row_begin() const {
    return jacobian_row_begin_;
  }
  [[nodiscard]] const std::vector<std::uint32_t>& jacobian_columns() const {
    return jacobian_columns_;
  }
  void sparse_jacobian(double t, std::span<const double> x, std::span<const double> u,
                       std::span<const double> du, std::span<double> values,
                       EvaluationWorkspace& w) const;
  void sparse_jacobian(double t, std::span<const double> x, std::span<const double> z,
                       std::span<const double> u, std::span<const double> du,
                       std::span<double> values, EvaluationWorkspace& w) const;
  void outputs(std::span<double> y, EvaluationWorkspace& w) const;
  [[nodiscard]] OutputSelection select_outputs(std::span<const std::size_t> which) const;
  void outputs(const OutputSelection& selection, double t, std::span<const double> x,
               std::span<const double> u, std::span<const double> du, std::span<double> y,
               EvaluationWorkspace& w) const;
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
  // Runs the program: every slot at (t, x, u, u̇), the algebraic slots as loaded.
  void run_steps(double t, std::span<const double> x, std::span<const double> u,
                 std::span<const double> du, EvaluationWorkspace& w) const;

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

  // The sparse Jacobian as a second tape over the first one's values. Every slot that ẋ (or a
  // residual) depends on has a gradient row: its nonzero derivatives with respect to x (and z),
  // stored at [begin, begin + size) of the workspace's gradients. A gradient step builds one
  // such row as Σ weight · (a source row), each source entry landing at its position in the
  // target (map_). The rows of the Jacobian themselves are the last rows, in row order.
  struct GradientStep {
    std::uint32_t begin, size;
    std::uint32_t first, last;  // into contributions_
  };
  struct Contribution {
    bool partial;  // the weight is partials_[index] (∂ law/∂ source), else coefficient `index`
    std::uint32_t index;
    std::uint32_t source, size;  // the source row in gradients
    std::uint32_t map;           // into map_: size positions relative to the target's begin
  };
  bool build_sparse_jacobian(const detail::EquationData& s,
                             const std::unordered_map<std::string, std::uint32_t>& names,
                             const std::unordered_map<std::string, double>& params,
                             const std::vector<std::int32_t>& general_sources);
  void run_gradients(EvaluationWorkspace& w) const;
  bool has_sparse_jacobian_ = false;
  std::vector<GradientStep> gradient_steps_;
  std::vector<Contribution> contributions_;
  std::vector<std::uint32_t> map_;
  std::vector<Program> partials_;
  std::uint32_t gradient_leaves_ = 0;  // rows of x and z (one entry, 1), never recomputed
  std::uint32_t gradient_size_ = 0;
  std::uint32_t jacobian_begin_ = 0;  // where the Jacobian's rows start in gradients
  std::vector<std::size_t> jacobian_row_begin_;
  std::vector<std::uint32_t> jacobian_columns_;
  std::vector<Program> residuals_;
};

}  // namespace bondgraph::detail
