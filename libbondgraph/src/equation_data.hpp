#pragma once
// The data behind bondgraph::EquationSystem (its public header shows only the interface): the
// assignment program in compact form, the symbolic forms, the storage laws for the energy.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "bondgraph/equations.hpp"

namespace bondgraph::detail {

/// What EquationSystem holds: the derived equations, built by Deriver and read by
/// CompiledSystem. Library-internal; EquationSystem forwards its interface here.
class EquationData {
 public:
  // EquationSystem's interface (documented in its header), which forwards here.
  [[nodiscard]] const std::vector<StateVariable>& states() const { return states_; }
  [[nodiscard]] const std::vector<InputVariable>& inputs() const { return inputs_; }
  [[nodiscard]] const std::vector<OutputRequest>& outputs() const { return outputs_; }
  [[nodiscard]] const std::vector<Parameter>& parameters() const { return parameters_; }
  [[nodiscard]] std::unordered_map<std::string, double> parameter_values() const;

  [[nodiscard]] std::vector<Assignment> program() const;
  [[nodiscard]] Assignment program_step(std::size_t k) const;
  [[nodiscard]] std::size_t program_size() const { return steps_.size(); }
  [[nodiscard]] const std::vector<Expr>& state_derivatives() const { return state_derivatives_; }
  [[nodiscard]] const std::vector<Expr>& output_values() const { return output_values_; }

  [[nodiscard]] bool has_explicit_form() const { return has_explicit_; }
  [[nodiscard]] const std::vector<Expr>& explicit_state_equations() const { return explicit_f_; }
  [[nodiscard]] const std::vector<Expr>& explicit_outputs() const { return explicit_g_; }

  [[nodiscard]] bool is_linear() const { return linear_.has_value(); }
  [[nodiscard]] const LinearModel& linear() const;
  [[nodiscard]] const std::vector<std::vector<Expr>>& symbolic_A() const { return sym_a_; }
  [[nodiscard]] const std::vector<std::vector<Expr>>& symbolic_B() const { return sym_b_; }

  [[nodiscard]] const std::vector<EliminatedStorage>& eliminated_storage() const {
    return eliminated_;
  }
  [[nodiscard]] const std::vector<SolvedLoop>& solved_loops() const { return loops_; }

  [[nodiscard]] std::optional<std::string> parameters_fixed() const;

  [[nodiscard]] const std::vector<AlgebraicVariable>& algebraic() const { return algebraic_; }
  [[nodiscard]] bool is_dae() const { return !algebraic_.empty(); }
  [[nodiscard]] bool uses_input_rates() const { return uses_input_rates_; }

  [[nodiscard]] double stored_energy(const Eigen::VectorXd& x) const;
  [[nodiscard]] double stored_energy(const Eigen::VectorXd& x, const Eigen::VectorXd& z) const;
  [[nodiscard]] Expr storage_power() const { return power_sum(PowerTerm::Kind::kStorage); }
  [[nodiscard]] Expr dissipated_power() const { return power_sum(PowerTerm::Kind::kDissipated); }
  [[nodiscard]] Expr supplied_power() const { return power_sum(PowerTerm::Kind::kSupplied); }

  void evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t, Eigen::VectorXd& xdot,
                Eigen::VectorXd* y = nullptr) const;
  void evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& z, const Eigen::VectorXd& u,
                double t, Eigen::VectorXd& xdot, Eigen::VectorXd& residual,
                Eigen::VectorXd* y = nullptr) const;
  [[nodiscard]] std::unordered_map<std::string, double> evaluate_all(
      const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t,
      const Eigen::VectorXd& z = {}) const;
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
  // symbol_name(symbol) appended to `out`.
  void append_symbol_name(std::uint32_t symbol, std::string& out) const;
  // Step k's terms for a writer that prints the step without building it (export_json): false
  // when the step has a general part or a coefficient that is not a number, a symbol or a
  // symbol's power with a number exponent; otherwise true, with `terms` its operands in order,
  // those whose coefficient is the number 0 (and the kDependency ones) left out. Each term's
  // product coefficient · symbol is then made by product()'s first case (a coefficient of 1 is
  // the symbol itself; any other a two-factor product), unless the coefficient's symbol is the
  // operand's; and where no two terms name the same symbol, program_step(k).value is those
  // products as they are: 0 for none, the product for one, their sum in this order for more.
  [[nodiscard]] bool simple_step(std::size_t k, std::vector<Operand>& terms) const;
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

// What the library's writers read of an EquationSystem beyond its public interface.
struct EquationAccess {
  static const EquationData& data(const EquationSystem& s) { return *s.data_; }
};

}  // namespace bondgraph::detail
