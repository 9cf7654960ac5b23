#pragma once
/// @file
/// State equations derived from a causally completed bond graph.
///
/// Sign conventions (see docs/equations.md): every bond carries effort e and flow f, positive in
/// the bond's power direction. A one-port's port flow is the bond flow when the bond points into
/// it (storage, R) or out of it (sources), and its negative otherwise. TF ports follow the
/// standard p1-in / p2-out convention in the same way: e1 = m e2, f2 = m f1; GY: e1 = r f2,
/// e2 = r f1.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/SparseCore>

#include "bondgraph/bond_graph.hpp"
#include "bondgraph/causality.hpp"
#include "bondgraph/expression.hpp"

namespace bondgraph {

namespace detail {
class EquationData;
class CompiledProgram;
struct EquationAccess;
}

/// A state: the momentum of an I or the displacement of a C in integral causality, or of one
/// port of an I- or C-field in integral causality.
struct StateVariable {
  std::string name;  ///< "p_<element>" or "q_<element>"; "p_<field>.<port>", "q_<field>.<port>"
  ElementId element = kInvalidId;
  BondId bond = kInvalidId;
  std::string port;  ///< the field's port name; empty for a one-port
};

/// An input: a source's effort or flow, or a signal that modulates an element.
struct InputVariable {
  std::string name;                ///< the source element's name, or the signal's name
  ElementId element = kInvalidId;  ///< the source, or the first element it modulates
  /// What drives it: the source's parameter expression (a number, parameters, or a signal name
  /// for the simulator to supply), or the signal symbol itself for modulations.
  Expr signal;
};

/// An output the caller asks for.
struct OutputRequest {
  enum class Kind : std::uint8_t {
    kEffort,           ///< effort of `target`: a bond name, or a one-port element's name
    kFlow,             ///< flow of `target`, likewise
    kState,            ///< the state named `target`
    kStateDerivative,  ///< the derivative of the state named `target` (an acceleration is ṗ/m)
    kExpression,       ///< `expression` over states, inputs, parameters, bond variables and der_*
  };
  std::string name;
  Kind kind = Kind::kEffort;
  std::string target;
  Expr expression;
  SourceLocation location =
      {};  ///< where the model asks for it; errors about it are reported there
};

/// One step of the assignment program: `name := value`, in evaluation order.
struct Assignment {
  std::string name;  ///< "e_<bond>" or "f_<bond>"
  Expr value;        ///< over parameters, states, inputs and earlier assignments
};

/// A storage element (or a port of a storage field) in derivative causality, eliminated exactly.
struct EliminatedStorage {
  ElementId element = kInvalidId;
  std::string port;  ///< the field's port name; empty for a one-port
  std::vector<std::string> coupled_states;  ///< the states its momentum or charge follows
  /// The tie passes through state-modulated elements: the inertia (compliance) it adds depends
  /// on the configuration, and the tied state derivatives solve a mass matrix M(x).
  bool configuration_dependent = false;
  std::string message;
};

/// An algebraic loop met during derivation and how it was solved.
struct SolvedLoop {
  std::vector<std::string> unknowns;  ///< bond variables solved for together
  bool symbolic = false;              ///< solved symbolically (small loops) or numerically
  std::string message;
  /// A nonzero entry of `matrix`.
  struct Entry {
    std::size_t row = 0, column = 0;
    Expr value;
  };
  /// A numerically solved loop (symbolic false) as the linear system M v = r, v the `unknowns`:
  /// the program's steps for v hold M⁻¹ r with M⁻¹ evaluated at the parameters' values, and
  /// these keep what it takes to solve it again at other values (CompiledSystem does with its
  /// overrides, the C and Octave exports at run time from their parameters): the nonzero entries
  /// of M, over parameters only, and each r_i, over the program's other variables, states,
  /// inputs and parameters. Empty for a symbolic loop, whose solution is over the parameters.
  std::vector<Entry> matrix;
  std::vector<Expr> rhs;
};

/// An algebraic variable of a semi-explicit DAE: a quantity the derivation cannot write
/// explicitly, determined at run time by its residual equation 0 = residual (by IDA, or by KINSOL
/// inside the right-hand side of an ODE solver).
struct AlgebraicVariable {
  enum class Kind : std::uint8_t {
    /// A bond variable torn out of a nonlinear algebraic loop: the loop's other members follow
    /// from it explicitly, and the residual is its own definition, value − definition.
    kLoop,
    /// The output of an R whose nonlinear law is written for the other causality (`f = φ(e)` in
    /// resistance causality): the residual is the law itself.
    kInvertedLaw,
    /// The momentum or displacement of a nonlinear storage element in derivative causality,
    /// fixed by its law and the flow or effort the rest of the graph imposes: φ(x) − imposed.
    kStorageState,
  };
  std::string name;  ///< "f_<bond>", "e_<bond>", or "p_<element>" / "q_<element>"
  Kind kind = Kind::kLoop;
  ElementId element = kInvalidId;  ///< the element whose law the residual is
  std::string element_name;        ///< its name
  std::vector<std::string> bonds;  ///< kLoop: the loop's member bonds, sorted
  Expr residual;        ///< over program variables, states, inputs and algebraic variables
  std::string message;  ///< what it is and why, in one sentence
};

/// ẋ = A x + B u + F u̇, y = C x + D u + G u̇. F and G are zero unless derivative causality ties
/// a storage element to a source (an inertia driven by a flow source needs the source's rate).
struct LinearModel {
  Eigen::MatrixXd A, B, C, D, F, G;  ///< dense; empty above DerivationOptions::dense_limit
  Eigen::SparseMatrix<double, Eigen::RowMajor> A_sparse, B_sparse, C_sparse, D_sparse, F_sparse,
      G_sparse;
  /// Outputs that are not linear in x and u; their rows of C, D, G are zero.
  std::vector<std::string> nonlinear_outputs;
  [[nodiscard]] bool has_input_derivatives() const {
    return F_sparse.nonZeros() != 0 || G_sparse.nonZeros() != 0;
  }

  LinearModel() = default;
  LinearModel(const LinearModel&) = default;
  LinearModel& operator=(const LinearModel&) = default;
  /// Moves swap the sparse matrices: Eigen 3.4's SparseMatrix has no move of its own, so a
  /// defaulted move would copy them (megabytes for a large model).
  LinearModel(LinearModel&& other) noexcept;
  LinearModel& operator=(LinearModel&& other) noexcept;
  ~LinearModel() = default;
};

struct DerivationOptions {
  std::vector<OutputRequest> outputs;
  /// Symbolic forms (explicit equations, symbolic matrix entries) are built up to this many
  /// bonds; above it only the assignment program and the numeric matrices exist, so that size
  /// stays linear in the number of bonds. [bonds]
  std::size_t symbolic_limit = 2000;
  /// Dense A, B, C, D are filled up to this many states; sparse ones always. [states]
  std::size_t dense_limit = 2000;
};

/// The state equations of a bond graph: immutable once derived. Copies share the derived data.
class EquationSystem {
 public:
  /// No states, inputs or outputs: what a derivation fills.
  EquationSystem();
  [[nodiscard]] const std::vector<StateVariable>& states() const;
  [[nodiscard]] const std::vector<InputVariable>& inputs() const;
  [[nodiscard]] const std::vector<OutputRequest>& outputs() const;
  [[nodiscard]] const std::vector<Parameter>& parameters() const;
  [[nodiscard]] std::unordered_map<std::string, double> parameter_values() const;

  /// Bond-variable assignments in evaluation order (linear in the number of bonds). Built from
  /// the compact internal program on each call: O(bonds) time and memory.
  [[nodiscard]] std::vector<Assignment> program() const;
  /// Number of steps in program().
  [[nodiscard]] std::size_t program_size() const;
  /// program()[k] alone, built on each call: a large program can be read a step at a time
  /// without holding all of it. Precondition: k < program_size().
  [[nodiscard]] Assignment program_step(std::size_t k) const;
  /// ẋ_i over the program's variables, states, inputs and parameters.
  [[nodiscard]] const std::vector<Expr>& state_derivatives() const;
  /// y_j, likewise.
  [[nodiscard]] const std::vector<Expr>& output_values() const;

  /// Whether the symbolic explicit forms below exist (the model is within symbolic_limit).
  [[nodiscard]] bool has_explicit_form() const;
  /// ẋ = f(x, u) with every bond variable substituted, over states, inputs and parameters.
  [[nodiscard]] const std::vector<Expr>& explicit_state_equations() const;
  /// y = g(x, u), likewise.
  [[nodiscard]] const std::vector<Expr>& explicit_outputs() const;

  /// Linear with constant coefficients: every law linear, no modulation.
  [[nodiscard]] bool is_linear() const;
  /// Throws Error when the model is not linear.
  [[nodiscard]] const LinearModel& linear() const;
  /// Symbolic A, B, C, D entries (row-major), for small linear models; empty otherwise.
  [[nodiscard]] const std::vector<std::vector<Expr>>& symbolic_A() const;
  [[nodiscard]] const std::vector<std::vector<Expr>>& symbolic_B() const;

  [[nodiscard]] const std::vector<EliminatedStorage>& eliminated_storage() const;
  [[nodiscard]] const std::vector<SolvedLoop>& solved_loops() const;

  /// Why the program holds numbers computed from the parameters' values that it keeps nothing
  /// to compute again from other values, or nothing when every parameter reaches it (as a
  /// symbol, or beside the numbers, as for numerically solved loops). This is the case of
  /// storage in derivative causality in a model above symbolic_limit, eliminated numerically.
  /// Such a system holds at its own parameter values only: CompiledSystem refuses overrides that
  /// change them, and the C and Octave exports refuse other values at run time (NaN, error());
  /// derive the model again with the values wanted instead (the parser's --set).
  [[nodiscard]] std::optional<std::string> parameters_fixed() const;

  /// The algebraic variables z when the equations are a semi-explicit DAE
  /// ẋ = f(x, z, u), 0 = g(x, z, u); empty for an explicit ODE.
  [[nodiscard]] const std::vector<AlgebraicVariable>& algebraic() const;
  [[nodiscard]] bool is_dae() const;
  /// Whether ẋ or y read input rates u̇ (derivative causality tied to a source).
  [[nodiscard]] bool uses_input_rates() const;

  /// Stored energy H(x) [J]. Symbolic for linear laws; nonlinear laws are integrated
  /// numerically (20-point Gauss–Legendre) from 0 to the state. A C- or I-field adds ½ xᵀ S x
  /// over its states, S its matrix (stiffness, inverse mass) on the ports in integral causality
  /// with the imposed variables of its ports in derivative causality at zero (the Schur
  /// complement of the block inversion), or its energy function at the states. Storage in
  /// derivative causality adds nothing, one-ports and fields alike: its energy depends on the
  /// flow (effort) the graph imposes, not on x alone.
  [[nodiscard]] double stored_energy(const Eigen::VectorXd& x) const;
  /// H(x, z) of a DAE: storage whose state is algebraic (kStorageState) adds its energy at z.
  /// A field with a non-quadratic energy and ports in derivative causality needs this form.
  [[nodiscard]] double stored_energy(const Eigen::VectorXd& x, const Eigen::VectorXd& z) const;
  /// Σ over storage of (port effort × port flow) = dH/dt along the trajectory [W], over program
  /// variables. Built on each call.
  [[nodiscard]] Expr storage_power() const;
  /// Power dissipated by R elements, Σ e f (positive for passive R) [W].
  [[nodiscard]] Expr dissipated_power() const;
  /// Power delivered by sources into the graph [W].
  [[nodiscard]] Expr supplied_power() const;

  /// Evaluates ẋ and y at (x, u, t) by running the assignment program on numbers; input
  /// derivatives are taken as zero. A reference path for checks; simulation compiles its own.
  void evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t, Eigen::VectorXd& xdot,
                Eigen::VectorXd* y = nullptr) const;
  /// The same for a DAE at algebraic values z (in algebraic() order), also giving the residuals.
  void evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& z, const Eigen::VectorXd& u,
                double t, Eigen::VectorXd& xdot, Eigen::VectorXd& residual,
                Eigen::VectorXd* y = nullptr) const;
  /// Every program variable, state, input, algebraic variable and parameter at (x, z, u, t), by
  /// name; `z` may be empty for an ODE.
  [[nodiscard]] std::unordered_map<std::string, double> evaluate_all(
      const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t,
      const Eigen::VectorXd& z = {}) const;

 private:
  friend class Deriver;
  friend class detail::CompiledProgram;
  friend struct detail::EquationAccess;
  explicit EquationSystem(std::shared_ptr<const detail::EquationData> data);
  std::shared_ptr<const detail::EquationData> data_;
};

/// Derives the state equations. Nonlinear algebraic loops, R laws written for the other
/// causality and nonlinear storage in derivative causality give a semi-explicit DAE (see
/// AlgebraicVariable). Throws ModelError when causality has conflicts, and Error for what this
/// version cannot derive (derivative causality of index above one, nonlinear derivative
/// causality in models above symbolic_limit), naming the element or bonds concerned.
[[nodiscard]] EquationSystem derive_equations(const BondGraph& graph,
                                              const CausalityResult& causality,
                                              const DerivationOptions& options = {});

/// Whether derive_equations gives graph `a` with `a_options` the equations it gives `b` with
/// `b_options`, without deriving either: the same elements and bonds in the same order, the same
/// hints, laws, moduli and outputs as expression trees, and every parameter these read of the
/// same value in both. Parameters that nothing in the graph or the outputs reads may differ (a
/// road's speed, read by inputs only): a system derived from `a` then serves `b`, though its
/// parameters() list `a`'s values. False may be conservative (`x + y` against `y + x`); true is
/// exact. Linear in the size of the graphs.
[[nodiscard]] bool same_equations(const BondGraph& a, const DerivationOptions& a_options,
                                  const BondGraph& b, const DerivationOptions& b_options);

}  // namespace bondgraph
