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

/// The state equations of a bond graph: immutable once derived.
class EquationSystem {
 public:
  [[nodiscard]] const std::vector<StateVariable>& states() const { return states_; }
  [[nodiscard]] const std::vector<InputVariable>& inputs() const { return inputs_; }
  [[nodiscard]] const std::vector<OutputRequest>& outputs() const { return outputs_; }
  [[nodiscard]] const std::vector<Parameter>& parameters() const { return parameters_; }
  [[nodiscard]] std::unordered_map<std::string, double> parameter_values() const;

  /// Bond-variable assignments in evaluation order (linear in the number of bonds). Built from
  /// the compact internal program on each call: O(bonds) time and memory.
  [[nodiscard]] std::vector<Assignment> program() const;
  /// Number of steps in program().
  [[nodiscard]] std::size_t program_size() const { return steps_.size(); }
  /// ẋ_i over the program's variables, states, inputs and parameters.
  [[nodiscard]] const std::vector<Expr>& state_derivatives() const { return state_derivatives_; }
  /// y_j, likewise.
  [[nodiscard]] const std::vector<Expr>& output_values() const { return output_values_; }

  /// Whether the symbolic explicit forms below exist (the model is within symbolic_limit).
  [[nodiscard]] bool has_explicit_form() const { return has_explicit_; }
  /// ẋ = f(x, u) with every bond variable substituted, over states, inputs and parameters.
  [[nodiscard]] const std::vector<Expr>& explicit_state_equations() const { return explicit_f_; }
  /// y = g(x, u), likewise.
  [[nodiscard]] const std::vector<Expr>& explicit_outputs() const { return explicit_g_; }

  /// Linear with constant coefficients: every law linear, no modulation.
  [[nodiscard]] bool is_linear() const { return linear_.has_value(); }
  /// Throws Error when the model is not linear.
  [[nodiscard]] const LinearModel& linear() const;
  /// Symbolic A, B, C, D entries (row-major), for small linear models; empty otherwise.
  [[nodiscard]] const std::vector<std::vector<Expr>>& symbolic_A() const { return sym_a_; }
  [[nodiscard]] const std::vector<std::vector<Expr>>& symbolic_B() const { return sym_b_; }

  [[nodiscard]] const std::vector<EliminatedStorage>& eliminated_storage() const {
    return eliminated_;
  }
  [[nodiscard]] const std::vector<SolvedLoop>& solved_loops() const { return loops_; }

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
  [[nodiscard]] const std::vector<AlgebraicVariable>& algebraic() const { return algebraic_; }
  [[nodiscard]] bool is_dae() const { return !algebraic_.empty(); }
  /// Whether ẋ or y read input rates u̇ (derivative causality tied to a source).
  [[nodiscard]] bool uses_input_rates() const { return uses_input_rates_; }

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
  [[nodiscard]] Expr storage_power() const { return power_sum(PowerTerm::Kind::kStorage); }
  /// Power dissipated by R elements, Σ e f (positive for passive R) [W].
  [[nodiscard]] Expr dissipated_power() const { return power_sum(PowerTerm::Kind::kDissipated); }
  /// Power delivered by sources into the graph [W].
  [[nodiscard]] Expr supplied_power() const { return power_sum(PowerTerm::Kind::kSupplied); }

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
  friend class CompiledSystem;

  // The assignment program, compactly: step k sets symbol `target` to
  // Σ coefficient[c] · symbol[s] over its operands, plus generals_[general] if general >= 0.
  // Operands whose coefficient is kDependency only record what a general expression reads.
  // Symbols: bond variables 0 .. 2B−1 (effort 2b, flow 2b+1), then x, u, ẋ, u̇, then the
  // algebraic storage states (kStorageState) that are not bond variables.
  struct Operand {
    std::uint32_t symbol;
    std::uint32_t coefficient;
  };
  static constexpr std::uint32_t kDependency = 0xffffffffU;
  struct Step {
    std::uint32_t target;
    std::uint32_t begin;
    std::uint32_t end;
    std::int32_t general;
  };
  struct General {
    Expr expression;
    std::vector<std::pair<std::string, std::uint32_t>> symbols;  // sorted by name; params excluded
  };
  struct PowerTerm {  // 8 bytes: there is one per one-port
    enum class Kind : std::uint8_t { kStorage, kDissipated, kSupplied } kind;
    std::int8_t sign;  // +1 or −1
    std::uint32_t bond;
  };
  [[nodiscard]] std::string symbol_name(std::uint32_t symbol) const;
  [[nodiscard]] Expr power_sum(PowerTerm::Kind kind) const;
  void run_program(std::vector<double>& values, double t) const;

  std::vector<StateVariable> states_;
  std::vector<InputVariable> inputs_;
  std::vector<OutputRequest> outputs_;
  std::vector<Parameter> parameters_;
  // Names packed end to end in one buffer: a std::string each would take 32 bytes per bond.
  class Names {
   public:
    void reserve(std::size_t names, std::size_t chars) {
      ends_.reserve(names);
      chars_.reserve(chars);
    }
    void push_back(std::string_view name) {
      chars_.append(name);
      ends_.push_back(static_cast<std::uint32_t>(chars_.size()));
    }
    [[nodiscard]] std::size_t size() const { return ends_.size(); }
    [[nodiscard]] std::string_view operator[](std::size_t i) const {
      const std::uint32_t begin = i == 0 ? 0 : ends_[i - 1];
      return std::string_view(chars_).substr(begin, ends_[i] - begin);
    }

   private:
    std::string chars_;
    std::vector<std::uint32_t> ends_;
  };
  Names bond_names_;
  std::vector<Expr> coefficients_;
  std::vector<double> coefficient_values_;  // NaN where a coefficient is not a constant
  std::vector<Operand> operands_;
  std::vector<Step> steps_;
  std::vector<General> generals_;
  std::vector<PowerTerm> power_terms_;
  std::vector<Expr> state_derivatives_;
  std::vector<Expr> output_values_;
  bool has_explicit_ = false;
  std::vector<Expr> explicit_f_;
  std::vector<Expr> explicit_g_;
  std::optional<LinearModel> linear_;
  std::vector<std::vector<Expr>> sym_a_, sym_b_;
  std::vector<EliminatedStorage> eliminated_;
  std::vector<SolvedLoop> loops_;
  // The numerically solved loops in the program's own terms, for CompiledSystem to solve them
  // again at overridden parameters: r_i is Σ coefficient · symbol over loop_operands_[rhs_begin[i],
  // rhs_begin[i + 1]), and the steps whose targets are `unknowns` hold row i of M⁻¹ r.
  struct NumericLoop {
    std::size_t loop = 0;                  // into loops_
    std::vector<std::uint32_t> unknowns;   // symbols, in row order
    std::vector<std::uint32_t> rhs_begin;  // k + 1 offsets
  };
  std::vector<NumericLoop> numeric_loops_;
  std::vector<Operand> loop_operands_;
  std::vector<AlgebraicVariable> algebraic_;
  std::vector<std::uint32_t> algebraic_symbols_;  // per algebraic variable
  std::vector<std::int32_t> residual_generals_;   // per algebraic variable, into generals_
  std::vector<std::string> extra_names_;          // names of the symbols after u̇
  bool uses_input_rates_ = false;
  struct AlgebraicStorage {  // energy of kStorageState variables
    std::size_t algebraic;
    ConstitutiveLaw law;
    std::string_view port_variable;  // a literal, from bondgraph::port_variable()
  };
  std::vector<AlgebraicStorage> algebraic_storage_;
  struct StorageLaw {
    ConstitutiveLaw law;             // of the storage element
    std::string_view port_variable;  // a literal, from bondgraph::port_variable()
  };
  std::vector<StorageLaw> storage_laws_;       // the distinct laws of the states
  std::vector<std::uint32_t> storage_law_of_;  // per state, into storage_laws_; kFieldState
  static constexpr std::uint32_t kFieldState = 0xffffffffU;  // a field's state: field_energy_
  struct FieldEnergy {  // H of a storage field over its states
    std::vector<std::uint32_t> states;       // the field's states, in port order
    std::vector<std::vector<Expr>> quadratic;  // S over parameters: H = ½ xᵀ S x; or empty,
    Expr energy;                               // then H over the states' names, and over
    // the algebraic variables of its ports in derivative causality: (name, index into z)
    std::vector<std::pair<std::string, std::uint32_t>> algebraic;
  };
  double stored_energy_at(const Eigen::VectorXd& x, const Eigen::VectorXd* z) const;
  std::vector<FieldEnergy> field_energy_;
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
