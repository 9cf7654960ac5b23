#include "bondgraph/compiled.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <set>

#include <Eigen/LU>

#include "compiled_program.hpp"
#include "equation_data.hpp"

namespace bondgraph {

// CompiledSystem: the interface, forwarded to the program it shares.
CompiledSystem::CompiledSystem(const EquationSystem& system,
                               const std::unordered_map<std::string, double>& parameters)
    : program_(std::make_shared<const detail::CompiledProgram>(system, parameters)) {}
std::size_t CompiledSystem::num_states() const { return program_->num_states(); }
std::size_t CompiledSystem::num_inputs() const { return program_->num_inputs(); }
std::size_t CompiledSystem::num_outputs() const { return program_->num_outputs(); }
std::size_t CompiledSystem::num_algebraic() const { return program_->num_algebraic(); }
std::size_t CompiledSystem::tape_size() const { return program_->tape_size(); }
EvaluationWorkspace CompiledSystem::workspace() const { return program_->workspace(); }
void CompiledSystem::rhs(double t, std::span<const double> x, std::span<const double> u,
                         std::span<const double> du, std::span<double> xdot,
                         EvaluationWorkspace& w) const {
  program_->rhs(t, x, u, du, xdot, w);
}
void CompiledSystem::rhs(double t, std::span<const double> x, std::span<const double> z,
                         std::span<const double> u, std::span<const double> du,
                         std::span<double> xdot, std::span<double> residual,
                         EvaluationWorkspace& w) const {
  program_->rhs(t, x, z, u, du, xdot, residual, w);
}
bool CompiledSystem::has_jacobian() const { return program_->has_jacobian(); }
void CompiledSystem::jacobian(double t, std::span<const double> x, std::span<const double> u,
                              std::span<const double> du, std::span<double> jac,
                              EvaluationWorkspace& w) const {
  program_->jacobian(t, x, u, du, jac, w);
}
bool CompiledSystem::has_sparse_jacobian() const { return program_->has_sparse_jacobian(); }
std::size_t CompiledSystem::jacobian_dimension() const { return program_->jacobian_dimension(); }
const std::vector<std::size_t>& CompiledSystem::jacobian_row_begin() const {
  return program_->jacobian_row_begin();
}
const std::vector<std::uint32_t>& CompiledSystem::jacobian_columns() const {
  return program_->jacobian_columns();
}
void CompiledSystem::sparse_jacobian(double t, std::span<const double> x,
                                     std::span<const double> u, std::span<const double> du,
                                     std::span<double> values, EvaluationWorkspace& w) const {
  program_->sparse_jacobian(t, x, u, du, values, w);
}
void CompiledSystem::sparse_jacobian(double t, std::span<const double> x,
                                     std::span<const double> z, std::span<const double> u,
                                     std::span<const double> du, std::span<double> values,
                                     EvaluationWorkspace& w) const {
  program_->sparse_jacobian(t, x, z, u, du, values, w);
}
void CompiledSystem::outputs(std::span<double> y, EvaluationWorkspace& w) const {
  program_->outputs(y, w);
}
OutputSelection CompiledSystem::select_outputs(std::span<const std::size_t> which) const {
  return program_->select_outputs(which);
}
void CompiledSystem::outputs(const OutputSelection& selection, double t,
                             std::span<const double> x, std::span<const double> u,
                             std::span<const double> du, std::span<double> y,
                             EvaluationWorkspace& w) const {
  program_->outputs(selection, t, x, u, du, y, w);
}

detail::CompiledProgram::Program detail::CompiledProgram::compile(
    const Expr& e, const std::unordered_map<std::string, std::uint32_t>& slots,
    const std::unordered_map<std::string, double>& params) {
  Program p{static_cast<std::uint32_t>(ops_.size()), 0};
  // Post-order: operands first, then the operator.
  auto emit = [&](auto& self, const Expr& x) -> void {
    switch (x.kind()) {
      case Expr::Kind::kNumber:
        ops_.push_back({Op::Code::kConst, 0, static_cast<std::uint32_t>(constants_.size())});
        constants_.push_back(x.value());
        return;
      case Expr::Kind::kSymbol: {
        if (auto it = params.find(x.name()); it != params.end()) {
          ops_.push_back({Op::Code::kConst, 0, static_cast<std::uint32_t>(constants_.size())});
          constants_.push_back(it->second);
          return;
        }
        auto it = slots.find(x.name());
        if (it == slots.end()) throw Error("compile: unknown symbol '" + x.name() + "'");
        ops_.push_back({Op::Code::kSlot, 0, it->second});
        return;
      }
      default: break;
    }
    for (const Expr& a : x.operands()) self(self, a);
    const auto count = static_cast<std::uint32_t>(x.operands().size());
    switch (x.kind()) {
      case Expr::Kind::kAdd: ops_.push_back({Op::Code::kAdd, 0, count}); return;
      case Expr::Kind::kMul: ops_.push_back({Op::Code::kMul, 0, count}); return;
      case Expr::Kind::kPow: ops_.push_back({Op::Code::kPow, 0, 2}); return;
      default:
        ops_.push_back({Op::Code::kCall, static_cast<std::uint8_t>(x.function()), count});
        return;
    }
  };
  emit(emit, e);
  p.end = static_cast<std::uint32_t>(ops_.size());
  return p;
}

double detail::CompiledProgram::run(const Program& p, const EvaluationWorkspace& w) const {
  // The stack lives in the workspace, sized at construction for the deepest program.
  double* stack = const_cast<double*>(w.stack.data());  // NOLINT: scratch owned by the caller
  std::size_t top = 0;
  for (std::uint32_t k = p.begin; k < p.end; ++k) {
    const Op& op = ops_[k];
    switch (op.code) {
      case Op::Code::kConst: stack[top++] = constants_[op.arg]; break;
      case Op::Code::kSlot: stack[top++] = w.slots[op.arg]; break;
      case Op::Code::kAdd: {
        double s = 0.0;
        for (std::uint32_t i = 0; i < op.arg; ++i) s += stack[top - op.arg + i];
        top -= op.arg;
        stack[top++] = s;
        break;
      }
      case Op::Code::kMul: {
        double s = 1.0;
        for (std::uint32_t i = 0; i < op.arg; ++i) s *= stack[top - op.arg + i];
        top -= op.arg;
        stack[top++] = s;
        break;
      }
      case Op::Code::kPow: {
        const double e = stack[--top];
        const double b = stack[top - 1];
        stack[top - 1] = e == 2.0 ? b * b : (e == -1.0 ? 1.0 / b : std::pow(b, e));
        break;
      }
      case Op::Code::kNeg: stack[top - 1] = -stack[top - 1]; break;
      case Op::Code::kCall: {
        top -= op.arg;
        stack[top] = apply_function(static_cast<Function>(op.function), stack + top);
        ++top;
        break;
      }
    }
  }
  assert(top == 1);
  return stack[0];
}

detail::CompiledProgram::CompiledProgram(const EquationSystem& system,
                               const std::unordered_map<std::string, double>& overrides)
    : n_(system.states().size()), m_(system.inputs().size()) {
  const detail::EquationData& s = *system.data_;
  std::unordered_map<std::string, double> params = s.parameter_values();
  const std::optional<std::string> fixed = s.parameters_fixed();
  for (const auto& [name, value] : overrides) {
    auto it = params.find(name);
    if (it == params.end()) throw Error("unknown parameter '" + name + "'");
    // Not NaN-safe on purpose: an override of NaN is a change too.
    if (fixed && !(value == it->second)) {
      throw Error("cannot override parameter '" + name + "': " + *fixed);
    }
    it->second = value;
  }
  const auto nb = static_cast<std::uint32_t>(2 * s.bond_names_.size());
  x_slot_ = nb;
  u_slot_ = x_slot_ + static_cast<std::uint32_t>(n_);
  dx_slot_ = u_slot_ + static_cast<std::uint32_t>(m_);
  du_slot_ = dx_slot_ + static_cast<std::uint32_t>(n_);
  t_slot_ = du_slot_ + static_cast<std::uint32_t>(m_);
  // Algebraic storage states (symbols after u̇) live after the time slot.
  num_slots_ = t_slot_ + 1 + static_cast<std::uint32_t>(s.extra_names_.size());
  auto slot_of = [this](std::uint32_t symbol) { return symbol < t_slot_ ? symbol : symbol + 1; };
  for (std::uint32_t symbol : s.algebraic_symbols_) algebraic_slots_.push_back(slot_of(symbol));

  // Names of the slots that expressions read, built only if some expression needs them.
  std::unordered_map<std::string, std::uint32_t> names;
  auto ensure_names = [&] {
    if (!names.empty()) return;
    for (std::uint32_t k = 0; k < t_slot_; ++k) names.emplace(s.symbol_name(k), k);
    names.emplace("t", t_slot_);
    for (std::size_t k = 0; k < s.extra_names_.size(); ++k) {
      names.emplace(s.extra_names_[k], t_slot_ + 1 + static_cast<std::uint32_t>(k));
    }
  };

  // Coefficients: numbers where constant, bytecode where modulated.
  constant_coefficients_.resize(s.coefficients_.size());
  for (std::size_t c = 0; c < s.coefficients_.size(); ++c) {
    const double v = s.coefficient_values_[c];
    if (!std::isnan(v) && overrides.empty()) {
      constant_coefficients_[c] = v;
    } else if (const std::set<std::string> names_in = s.coefficients_[c].symbols();
               std::none_of(names_in.begin(), names_in.end(),
                            [&](const std::string& name) { return params.count(name) == 0; })) {
      constant_coefficients_[c] = s.coefficients_[c].evaluate(params);
    } else {
      ensure_names();
      constant_coefficients_[c] = 0.0;
      variable_coefficients_.emplace_back(static_cast<std::uint32_t>(c),
                                          compile(s.coefficients_[c], names, params));
    }
  }
  std::vector<bool> variable(s.coefficients_.size(), false);
  for (const auto& [c, prog] : variable_coefficients_) variable[c] = true;

  // A numerically solved loop's steps hold M⁻¹ r at the system's parameter values: with
  // overrides it is solved again, and its steps take these terms (symbol, coefficient) instead.
  std::unordered_map<std::uint32_t, std::vector<std::pair<std::uint32_t, double>>> loop_terms;
  if (!overrides.empty()) {
    for (const detail::EquationData::NumericLoop& nl : s.numeric_loops_) {
      const SolvedLoop& loop = s.loops_[nl.loop];
      const auto k = static_cast<Eigen::Index>(nl.unknowns.size());
      Eigen::MatrixXd a = Eigen::MatrixXd::Zero(k, k);
      for (const SolvedLoop::Entry& en : loop.matrix) {
        a(static_cast<Eigen::Index>(en.row), static_cast<Eigen::Index>(en.column)) =
            en.value.evaluate(params);
      }
      Eigen::FullPivLU<Eigen::MatrixXd> lu(a);
      if (!lu.isInvertible()) {
        std::string list;
        for (const std::string& u : loop.unknowns) list += (list.empty() ? "" : ", ") + u;
        throw Error("the algebraic loop in " + list + " is singular at the parameter values given");
      }
      const Eigen::MatrixXd inverse = lu.inverse();
      for (Eigen::Index i = 0; i < k; ++i) {
        std::map<std::uint32_t, double> merged;
        for (Eigen::Index j = 0; j < k; ++j) {
          const auto row = static_cast<std::size_t>(j);
          for (std::uint32_t q = nl.rhs_begin[row]; q < nl.rhs_begin[row + 1]; ++q) {
            const detail::EquationData::Operand& op = s.loop_operands_[q];
            merged[op.symbol] += inverse(i, j) * constant_coefficients_[op.coefficient];
          }
        }
        auto& terms = loop_terms[nl.unknowns[static_cast<std::size_t>(i)]];
        for (const auto& [symbol, c] : merged) {
          if (c != 0.0) terms.emplace_back(symbol, c);
        }
      }
    }
  }

  // Aliases: a step v := c · w (constant c, nothing else) makes v an alias of w scaled by c.
  std::vector<std::uint32_t> alias(num_slots_);
  std::vector<double> scale(num_slots_, 1.0);
  for (std::uint32_t k = 0; k < num_slots_; ++k) alias[k] = k;
  struct Pending {
    std::uint32_t target;
    std::vector<std::pair<std::uint32_t, double>> constant_terms;  // resolved slot, value
    std::vector<std::pair<std::uint32_t, std::uint32_t>>
        variable_terms;  // resolved slot, coefficient
    std::int32_t general;
  };
  std::vector<Pending> pending;
  pending.reserve(s.steps_.size());
  std::vector<std::int32_t> general_sources;  // per compiled general: its index in s.generals_
  for (const detail::EquationData::Step& st : s.steps_) {
    Pending p{st.target, {}, {}, -1};
    std::vector<std::pair<std::uint32_t, double>> terms;
    bool has_variable = false;
    auto add_term = [&](std::uint32_t symbol, double value) {
      const std::uint32_t base = alias[symbol];
      const double c = value * scale[symbol];
      auto it = std::find_if(terms.begin(), terms.end(),
                             [base](const auto& t) { return t.first == base; });
      if (it == terms.end()) {
        terms.emplace_back(base, c);
      } else {
        it->second += c;
      }
    };
    if (const auto solved = loop_terms.find(st.target); solved != loop_terms.end()) {
      for (const auto& [symbol, value] : solved->second) add_term(symbol, value);
    } else {
      for (std::uint32_t k = st.begin; k < st.end; ++k) {
        const detail::EquationData::Operand& op = s.operands_[k];
        if (op.coefficient == detail::EquationData::kDependency) continue;
        if (variable[op.coefficient]) {
          // A modulated coefficient reads its operand's own slot, materialised below if aliased.
          p.variable_terms.emplace_back(op.symbol, op.coefficient);
          has_variable = true;
          continue;
        }
        add_term(op.symbol, constant_coefficients_[op.coefficient]);
      }
    }
    if (st.general < 0 && !has_variable && terms.size() == 1) {
      alias[st.target] = terms[0].first;
      scale[st.target] = terms[0].second;
      continue;
    }
    if (st.general < 0 && !has_variable && terms.empty()) {  // identically zero
      alias[st.target] = t_slot_;
      scale[st.target] = 0.0;
      continue;
    }
    p.constant_terms = std::move(terms);
    if (st.general >= 0) {
      ensure_names();
      p.general = static_cast<std::int32_t>(generals_.size());
      generals_.push_back(
          compile(s.generals_[static_cast<std::size_t>(st.general)].expression, names, params));
      general_sources.push_back(st.general);
    }
    pending.push_back(std::move(p));
  }
  // Slots read by modulated coefficients' operands or by bytecode must hold their own value even
  // when they are aliases: such slots are materialised (slot := scale · alias) before use.
  std::vector<bool> materialise(num_slots_, false);
  for (const Pending& p : pending) {
    for (const auto& [slot, c] : p.variable_terms) {
      if (alias[slot] != slot) materialise[slot] = true;
    }
  }

  // ẋ: each state derivative is c · (one bond variable) in every derivation; resolve it.
  std::vector<Program> xdot_programs;
  for (std::size_t i = 0; i < n_; ++i) {
    const Expr& f = s.state_derivatives_[i];
    double c = 1.0;
    const Expr* v = &f;
    if (f.kind() == Expr::Kind::kMul && f.operands().size() == 2 && f.operands()[0].is_number()) {
      c = f.operands()[0].value();
      v = &f.operands()[1];
    }
    assert(v->is_symbol());
    const std::string& name = v->name();
    const bool effort = name[0] == 'e';
    // The program names bond variables e_<bond>/f_<bond>; find the bond by the state's bond.
    const std::uint32_t slot = 2 * s.states_[i].bond + (effort ? 0 : 1);
    xdot_.push_back({alias[slot], 0});
    constant_coefficients_.push_back(c * scale[slot]);
    xdot_.back().coefficient = static_cast<std::uint32_t>(constant_coefficients_.size() - 1);
  }
  for (const Expr& y : s.output_values_) {
    ensure_names();
    outputs_.push_back(compile(y, names, params));
  }
  for (std::int32_t g : s.residual_generals_) {
    ensure_names();
    residuals_.push_back(
        compile(s.generals_[static_cast<std::size_t>(g)].expression, names, params));
  }

  // Dead-code elimination: keep the steps whose targets are read by ẋ, outputs, generals,
  // modulated coefficients or kept steps; aliased targets that bytecode reads are materialised.
  std::vector<bool> needed(num_slots_, false);
  for (const Term& t : xdot_) needed[t.slot] = true;
  auto mark_program = [&](const Program& p) {
    for (std::uint32_t k = p.begin; k < p.end; ++k) {
      if (ops_[k].code == Op::Code::kSlot) {
        const std::uint32_t slot = ops_[k].arg;
        needed[slot] = true;
        if (alias[slot] != slot) {
          materialise[slot] = true;
          needed[alias[slot]] = true;
        }
      }
    }
  };
  for (const Program& p : outputs_) mark_program(p);
  for (const Program& p : residuals_) mark_program(p);
  // ∂f/∂x of explicit nonlinear ODEs: the nonzero symbolic derivatives, over x, u, u̇ and t only
  // (the explicit equations have every bond variable substituted), so no step feeds them.
  if (s.has_explicit_ && !s.linear_ && s.algebraic_.empty() && n_ <= 400) {
    ensure_names();
    for (std::size_t i = 0; i < n_; ++i) {
      const Expr& f = s.explicit_f_[i];
      for (std::size_t j = 0; j < n_; ++j) {
        const std::string& xj = s.states_[j].name;
        if (!f.depends_on(xj)) continue;
        const Expr d = f.derivative(xj);
        if (d.is_number() && d.value() == 0.0) continue;
        jacobian_.push_back({static_cast<std::uint32_t>(j * n_ + i), compile(d, names, params)});
      }
    }
    has_jacobian_ = true;
  }
  for (const auto& [c, p] : variable_coefficients_) mark_program(p);
  for (const Program& p : generals_) mark_program(p);
  for (std::uint32_t k = 0; k < num_slots_; ++k) {
    if (materialise[k]) needed[alias[k]] = true;
  }
  std::vector<bool> keep(pending.size(), false);
  for (std::size_t k = pending.size(); k-- > 0;) {
    const Pending& p = pending[k];
    if (!needed[p.target]) continue;
    keep[k] = true;
    for (const auto& [slot, c] : p.constant_terms) needed[slot] = true;
    for (const auto& [slot, c] : p.variable_terms) {
      needed[slot] = true;
      needed[alias[slot]] = true;
    }
    if (p.general >= 0) mark_program(generals_[static_cast<std::size_t>(p.general)]);
  }
  // Materialisation steps (slot := scale · alias) go right after their source is computed; the
  // simplest correct place is before the first kept step that reads them, so emit them in
  // program order as we go.
  std::vector<std::int64_t> computed_at(num_slots_, -1);
  for (std::size_t k = 0; k < pending.size(); ++k) {
    if (!keep[k]) continue;
    const Pending& p = pending[k];
    auto read = [&](std::uint32_t slot) {
      if (alias[slot] == slot || !materialise[slot] || computed_at[slot] >= 0) return;
      const std::uint32_t c = static_cast<std::uint32_t>(constant_coefficients_.size());
      constant_coefficients_.push_back(scale[slot]);
      steps_.push_back({slot, static_cast<std::uint32_t>(terms_.size()), 0, -1});
      terms_.push_back({alias[slot], c});
      steps_.back().end = static_cast<std::uint32_t>(terms_.size());
      computed_at[slot] = 1;
    };
    for (const auto& [slot, c] : p.variable_terms) read(slot);
    if (p.general >= 0) {
      const Program& g = generals_[static_cast<std::size_t>(p.general)];
      for (std::uint32_t q = g.begin; q < g.end; ++q) {
        if (ops_[q].code == Op::Code::kSlot) read(ops_[q].arg);
      }
    }
    Step step{p.target, static_cast<std::uint32_t>(terms_.size()), 0, p.general};
    for (const auto& [slot, value] : p.constant_terms) {
      terms_.push_back({slot, static_cast<std::uint32_t>(constant_coefficients_.size())});
      constant_coefficients_.push_back(value);
    }
    for (const auto& [slot, c] : p.variable_terms) terms_.push_back({slot, c});
    step.end = static_cast<std::uint32_t>(terms_.size());
    steps_.push_back(step);
  }
  // Slots that outputs read through an alias, computed after the program.
  for (std::uint32_t slot = 0; slot < num_slots_; ++slot) {
    if (!materialise[slot] || computed_at[slot] >= 0) continue;
    const std::uint32_t c = static_cast<std::uint32_t>(constant_coefficients_.size());
    constant_coefficients_.push_back(scale[slot]);
    steps_.push_back({slot, static_cast<std::uint32_t>(terms_.size()), 0, -1});
    terms_.push_back({alias[slot], c});
    steps_.back().end = static_cast<std::uint32_t>(terms_.size());
  }
  // A linear model has A itself, at the system's parameter values: with overrides, the
  // Jacobian comes from the tape as for a nonlinear one.
  if ((!s.linear_ || !overrides.empty()) && n_ + algebraic_slots_.size() > 0) {
    ensure_names();
    has_sparse_jacobian_ = build_sparse_jacobian(s, names, params, general_sources);
  }
}

// The sparse Jacobian, by the chain rule through the program instead of expanding the
// equations: a slot's gradient row is Σ c · (row of each operand) + Σ ∂φ/∂s · (row of each slot s
// its law φ reads), with ∂φ/∂s the symbolic derivative of that one law, compiled. The rows are
// sparse, so building and evaluating them costs about the number of nonzeros they hold, which for
// a model of local couplings grows linearly with the number of bonds.
bool detail::CompiledProgram::build_sparse_jacobian(
    const detail::EquationData& s, const std::unordered_map<std::string, std::uint32_t>& names,
    const std::unordered_map<std::string, double>& params,
    const std::vector<std::int32_t>& general_sources) {
  const std::size_t nz = algebraic_slots_.size();
  const auto dim = static_cast<std::uint32_t>(n_ + nz);
  // A dense coupling (one junction joining every state) would hold n² entries in every row past
  // it; past this budget the caller keeps the dense or difference-quotient Jacobian instead.
  const std::size_t budget = 64 * (terms_.size() + ops_.size() + dim) + (std::size_t{1} << 22);

  // Liveness, backwards: the steps that ẋ or the residuals depend on.
  std::vector<bool> live(num_slots_, false);
  auto mark = [&](const Program& p) {
    for (std::uint32_t k = p.begin; k < p.end; ++k) {
      if (ops_[k].code == Op::Code::kSlot) live[ops_[k].arg] = true;
    }
  };
  for (const Term& t : xdot_) live[t.slot] = true;
  for (const Program& p : residuals_) mark(p);
  std::vector<bool> step_live(steps_.size(), false);
  for (std::size_t k = steps_.size(); k-- > 0;) {
    const Step& st = steps_[k];
    if (!live[st.target]) continue;
    step_live[k] = true;
    live[st.target] = false;
    for (std::uint32_t q = st.begin; q < st.end; ++q) live[terms_[q].slot] = true;
    if (st.general >= 0) mark(generals_[static_cast<std::size_t>(st.general)]);
  }

  struct Row {
    std::uint32_t begin = 0, size = 0;  // size 0: the slot does not depend on x or z
  };
  std::vector<Row> row_of(num_slots_);
  std::vector<std::uint32_t> pattern;  // the column of each gradient entry
  for (std::uint32_t i = 0; i < n_; ++i) {
    row_of[x_slot_ + i] = {static_cast<std::uint32_t>(pattern.size()), 1};
    pattern.push_back(i);
  }
  for (std::size_t k = 0; k < nz; ++k) {
    row_of[algebraic_slots_[k]] = {static_cast<std::uint32_t>(pattern.size()), 1};
    pattern.push_back(static_cast<std::uint32_t>(n_ + k));
  }
  gradient_leaves_ = static_cast<std::uint32_t>(pattern.size());

  struct Source {
    bool partial;
    std::uint32_t index;
    Row row;
  };
  std::vector<Source> sources;
  constexpr std::uint32_t kUnseen = 0xffffffffU;
  std::vector<std::uint32_t> seen(dim, kUnseen), position(dim, 0), columns;
  std::uint32_t stamp = 0;
  // Emits the gradient step that builds a row from `sources` (and the diagonal entry `diagonal`
  // when it is a Jacobian row): the union of their patterns, and where each entry lands.
  auto emit = [&](std::uint32_t diagonal) {
    columns.clear();
    auto see = [&](std::uint32_t c) {
      if (seen[c] == stamp) return;
      seen[c] = stamp;
      columns.push_back(c);
    };
    if (diagonal != kUnseen) see(diagonal);
    for (const Source& src : sources) {
      for (std::uint32_t e = src.row.begin; e < src.row.begin + src.row.size; ++e) see(pattern[e]);
    }
    ++stamp;
    const Row target{static_cast<std::uint32_t>(pattern.size()),
                     static_cast<std::uint32_t>(columns.size())};
    if (target.size == 0) return target;
    std::sort(columns.begin(), columns.end());
    for (std::uint32_t j = 0; j < target.size; ++j) {
      position[columns[j]] = j;
      pattern.push_back(columns[j]);
    }
    GradientStep step{target.begin, target.size, static_cast<std::uint32_t>(contributions_.size()),
                      0};
    for (const Source& src : sources) {
      contributions_.push_back({src.partial, src.index, src.row.begin, src.row.size,
                                static_cast<std::uint32_t>(map_.size())});
      for (std::uint32_t e = src.row.begin; e < src.row.begin + src.row.size; ++e)
        map_.push_back(position[pattern[e]]);
    }
    step.last = static_cast<std::uint32_t>(contributions_.size());
    gradient_steps_.push_back(step);
    return target;
  };
  // ∂e/∂s for every slot s that e reads and that depends on x or z, as sources; false when e
  // names something that is neither a parameter nor a slot.
  auto add_partials = [&](const Expr& e) {
    for (const std::string& name : e.symbols()) {
      if (params.count(name) != 0) continue;
      const auto it = names.find(name);
      if (it == names.end()) return false;
      const Row row = row_of[it->second];
      if (row.size == 0) continue;
      const Expr d = e.derivative(name);
      if (d.is_number(0.0)) continue;
      partials_.push_back(compile(d, names, params));
      sources.push_back({true, static_cast<std::uint32_t>(partials_.size() - 1), row});
    }
    return true;
  };
  auto fail = [&] {
    gradient_leaves_ = 0;
    jacobian_row_begin_.clear();
    gradient_steps_.clear();
    contributions_.clear();
    map_.clear();
    partials_.clear();
    return false;
  };
  // Modulated coefficients of the terms are taken as constants of the step: they read inputs
  // and time in every model the derivation makes. One that reads a state or an algebraic
  // variable in a term ẋ depends on leaves the model without a sparse Jacobian rather than
  // with a wrong one. (Coefficients that only feed expressions of their own, such as the
  // factor of nonlinear storage in derivative causality, are differentiated there.)
  std::vector<bool> variable(constant_coefficients_.size(), false), reads_leaves = variable;
  for (const auto& [c, program] : variable_coefficients_) {
    variable[c] = true;
    for (std::uint32_t k = program.begin; k < program.end; ++k) {
      if (ops_[k].code == Op::Code::kSlot && row_of[ops_[k].arg].size > 0) reads_leaves[c] = true;
    }
  }
  for (std::size_t k = 0; k < steps_.size(); ++k) {
    if (!step_live[k]) continue;
    const Step& st = steps_[k];
    sources.clear();
    for (std::uint32_t q = st.begin; q < st.end; ++q) {
      const Term& term = terms_[q];
      if (reads_leaves[term.coefficient]) return fail();
      const Row row = row_of[term.slot];
      if (row.size > 0 &&
          (variable[term.coefficient] || constant_coefficients_[term.coefficient] != 0.0))
        sources.push_back({false, term.coefficient, row});
    }
    if (st.general >= 0) {
      const auto source = general_sources[static_cast<std::size_t>(st.general)];
      if (!add_partials(s.generals_[static_cast<std::size_t>(source)].expression)) return fail();
    }
    row_of[st.target] = emit(kUnseen);
    if (pattern.size() + map_.size() > budget) return fail();
  }
  // The rows of the Jacobian: c · (row of ẋ_i's slot), then the residuals' partials.
  jacobian_begin_ = static_cast<std::uint32_t>(pattern.size());
  jacobian_row_begin_.assign(1, 0);
  for (std::uint32_t i = 0; i < n_; ++i) {
    sources.clear();
    const Row row = row_of[xdot_[i].slot];
    if (row.size > 0) sources.push_back({false, xdot_[i].coefficient, row});
    jacobian_row_begin_.push_back(jacobian_row_begin_.back() + emit(i).size);
  }
  for (std::size_t k = 0; k < nz; ++k) {
    sources.clear();
    const Expr& g = s.generals_[static_cast<std::size_t>(s.residual_generals_[k])].expression;
    if (!add_partials(g)) return fail();
    jacobian_row_begin_.push_back(jacobian_row_begin_.back() +
                                  emit(static_cast<std::uint32_t>(n_ + k)).size);
  }
  if (pattern.size() + map_.size() > budget) return fail();
  gradient_size_ = static_cast<std::uint32_t>(pattern.size());
  jacobian_columns_.assign(pattern.begin() + jacobian_begin_, pattern.end());
  return true;
}

EvaluationWorkspace detail::CompiledProgram::workspace() const {
  EvaluationWorkspace w;
  w.slots.assign(num_slots_, 0.0);
  w.coefficients = constant_coefficients_;
  std::size_t depth = 1;
  for (const Op& op : ops_)
    depth += op.code == Op::Code::kConst || op.code == Op::Code::kSlot ? 1 : 0;
  w.stack.assign(std::min<std::size_t>(depth, 1 << 16) + 8, 0.0);
  // The rows of x and z are their unit vectors, set once.
  w.gradients.assign(gradient_size_, 0.0);
  std::fill(w.gradients.begin(), w.gradients.begin() + gradient_leaves_, 1.0);
  return w;
}

void detail::CompiledProgram::rhs(double t, std::span<const double> x, std::span<const double> u,
                         std::span<const double> du, std::span<double> xdot,
                         EvaluationWorkspace& w) const {
  assert(algebraic_slots_.empty() && "a DAE needs its algebraic values");
  assert(xdot.size() == n_);
  run_steps(t, x, u, du, w);
  for (std::size_t i = 0; i < n_; ++i)
    xdot[i] = w.coefficients[xdot_[i].coefficient] * w.slots[xdot_[i].slot];
}

void detail::CompiledProgram::rhs(double t, std::span<const double> x, std::span<const double> z,
                         std::span<const double> u, std::span<const double> du,
                         std::span<double> xdot, std::span<double> residual,
                         EvaluationWorkspace& w) const {
  assert(z.size() == algebraic_slots_.size() && residual.size() == algebraic_slots_.size());
  assert(xdot.size() == n_);
  for (std::size_t k = 0; k < z.size(); ++k) w.slots[algebraic_slots_[k]] = z[k];
  run_steps(t, x, u, du, w);
  for (std::size_t i = 0; i < n_; ++i)
    xdot[i] = w.coefficients[xdot_[i].coefficient] * w.slots[xdot_[i].slot];
  for (std::size_t k = 0; k < residuals_.size(); ++k) residual[k] = run(residuals_[k], w);
}

void detail::CompiledProgram::load_leaves(double t, std::span<const double> x, std::span<const double> u,
                                 std::span<const double> du, EvaluationWorkspace& w) const {
  double* slots = w.slots.data();
  std::copy(x.begin(), x.end(), slots + x_slot_);
  std::copy(u.begin(), u.end(), slots + u_slot_);
  if (du.empty()) {
    std::fill(slots + du_slot_, slots + du_slot_ + m_, 0.0);
  } else {
    std::copy(du.begin(), du.end(), slots + du_slot_);
  }
  slots[t_slot_] = t;
}

void detail::CompiledProgram::run_steps(double t, std::span<const double> x, std::span<const double> u,
                               std::span<const double> du, EvaluationWorkspace& w) const {
  assert(x.size() == n_ && u.size() == m_);
  load_leaves(t, x, u, du, w);
  double* slots = w.slots.data();
  for (const auto& [c, p] : variable_coefficients_) w.coefficients[c] = run(p, w);
  const double* coefficients = w.coefficients.data();
  const Term* terms = terms_.data();
  for (const Step& st : steps_) {
    double v = 0.0;
    for (std::uint32_t k = st.begin; k < st.end; ++k)
      v += coefficients[terms[k].coefficient] * slots[terms[k].slot];
    if (st.general >= 0) v += run(generals_[static_cast<std::size_t>(st.general)], w);
    slots[st.target] = v;
  }
}

void detail::CompiledProgram::run_gradients(EvaluationWorkspace& w) const {
  double* g = w.gradients.data();
  std::fill(g + gradient_leaves_, g + gradient_size_, 0.0);
  const double* coefficients = w.coefficients.data();
  for (const GradientStep& st : gradient_steps_) {
    double* target = g + st.begin;
    for (std::uint32_t k = st.first; k < st.last; ++k) {
      const Contribution& c = contributions_[k];
      const double weight = c.partial ? run(partials_[c.index], w) : coefficients[c.index];
      const double* source = g + c.source;
      const std::uint32_t* map = map_.data() + c.map;
      for (std::uint32_t j = 0; j < c.size; ++j) target[map[j]] += weight * source[j];
    }
  }
}

void detail::CompiledProgram::jacobian(double t, std::span<const double> x, std::span<const double> u,
                              std::span<const double> du, std::span<double> jac,
                              EvaluationWorkspace& w) const {
  assert(has_jacobian() && jac.size() == n_ * n_);
  std::fill(jac.begin(), jac.end(), 0.0);
  if (has_jacobian_) {
    load_leaves(t, x, u, du, w);
    for (const JacobianEntry& e : jacobian_) jac[e.index] = run(e.program, w);
    return;
  }
  run_steps(t, x, u, du, w);
  run_gradients(w);
  const double* values = w.gradients.data() + jacobian_begin_;
  for (std::size_t i = 0; i < n_; ++i) {
    for (std::size_t k = jacobian_row_begin_[i]; k < jacobian_row_begin_[i + 1]; ++k)
      jac[jacobian_columns_[k] * n_ + i] = values[k];
  }
}

void detail::CompiledProgram::sparse_jacobian(double t, std::span<const double> x, std::span<const double> u,
                                     std::span<const double> du, std::span<double> values,
                                     EvaluationWorkspace& w) const {
  assert(has_sparse_jacobian_ && algebraic_slots_.empty() && "a DAE needs its algebraic values");
  assert(values.size() == jacobian_columns_.size());
  run_steps(t, x, u, du, w);
  run_gradients(w);
  std::copy(w.gradients.begin() + jacobian_begin_, w.gradients.begin() + gradient_size_,
            values.begin());
}

void detail::CompiledProgram::sparse_jacobian(double t, std::span<const double> x, std::span<const double> z,
                                     std::span<const double> u, std::span<const double> du,
                                     std::span<double> values, EvaluationWorkspace& w) const {
  assert(has_sparse_jacobian_ && z.size() == algebraic_slots_.size());
  assert(values.size() == jacobian_columns_.size());
  for (std::size_t k = 0; k < z.size(); ++k) w.slots[algebraic_slots_[k]] = z[k];
  run_steps(t, x, u, du, w);
  run_gradients(w);
  std::copy(w.gradients.begin() + jacobian_begin_, w.gradients.begin() + gradient_size_,
            values.begin());
}

void detail::CompiledProgram::outputs(std::span<double> y, EvaluationWorkspace& w) const {
  assert(y.size() == outputs_.size());
  for (std::size_t k = 0; k < outputs_.size(); ++k) y[k] = run(outputs_[k], w);
}

// Backward liveness from the selected outputs' reads: a step is kept when its target is read
// by a kept step or an output. Every slot is the target of one step at most, so one pass in
// reverse program order finds them all.
OutputSelection detail::CompiledProgram::select_outputs(std::span<const std::size_t> which) const {
  assert(algebraic_slots_.empty() && "a DAE's outputs need its algebraic values");
  OutputSelection sel;
  std::vector<bool> live(num_slots_, false);
  auto mark = [&](const Program& p) {
    for (std::uint32_t k = p.begin; k < p.end; ++k) {
      if (ops_[k].code == Op::Code::kSlot) live[ops_[k].arg] = true;
    }
  };
  for (const std::size_t k : which) {
    assert(k < outputs_.size());
    sel.outputs_.push_back(static_cast<std::uint32_t>(k));
    mark(outputs_[k]);
  }
  std::vector<std::int64_t> variable_index(constant_coefficients_.size(), -1);
  for (std::size_t v = 0; v < variable_coefficients_.size(); ++v)
    variable_index[variable_coefficients_[v].first] = static_cast<std::int64_t>(v);
  std::vector<bool> coefficient_used(variable_coefficients_.size(), false);
  std::vector<bool> written(num_slots_, false);
  for (const Step& st : steps_) written[st.target] = true;
  for (std::size_t k = steps_.size(); k-- > 0;) {
    const Step& st = steps_[k];
    if (!live[st.target]) continue;
    sel.steps_.push_back(static_cast<std::uint32_t>(k));
    for (std::uint32_t q = st.begin; q < st.end; ++q) {
      live[terms_[q].slot] = true;
      const std::int64_t v = variable_index[terms_[q].coefficient];
      if (v >= 0) coefficient_used[static_cast<std::size_t>(v)] = true;
    }
    if (st.general >= 0) mark(generals_[static_cast<std::size_t>(st.general)]);
  }
  std::reverse(sel.steps_.begin(), sel.steps_.end());
  for (std::size_t v = 0; v < variable_coefficients_.size(); ++v) {
    if (!coefficient_used[v]) continue;
    sel.coefficients_.push_back(static_cast<std::uint32_t>(v));
    const Program& p = variable_coefficients_[v].second;
    for (std::uint32_t k = p.begin; k < p.end; ++k) {
      if (ops_[k].code != Op::Code::kSlot) continue;
      live[ops_[k].arg] = true;
      // rhs() computes the modulated coefficients before the steps: one that reads a step's
      // target reads the value it had before, which only the whole program reproduces.
      if (written[ops_[k].arg]) sel.all_steps_ = true;
    }
  }
  if (sel.all_steps_) {
    sel.steps_.clear();
    sel.coefficients_.clear();
    sel.inputs_ = m_ > 0;
    sel.rates_ = m_ > 0;
    return sel;
  }
  for (std::size_t j = 0; j < m_; ++j) {
    sel.inputs_ = sel.inputs_ || live[u_slot_ + j];
    sel.rates_ = sel.rates_ || live[du_slot_ + j];
  }
  return sel;
}

void detail::CompiledProgram::outputs(const OutputSelection& sel, double t, std::span<const double> x,
                             std::span<const double> u, std::span<const double> du,
                             std::span<double> y, EvaluationWorkspace& w) const {
  assert(y.size() == sel.outputs_.size());
  if (sel.all_steps_) {
    run_steps(t, x, u, du, w);
  } else {
    load_leaves(t, x, u, du, w);
    for (const std::uint32_t v : sel.coefficients_) {
      const auto& [c, p] = variable_coefficients_[v];
      w.coefficients[c] = run(p, w);
    }
    double* slots = w.slots.data();
    const double* coefficients = w.coefficients.data();
    const Term* terms = terms_.data();
    for (const std::uint32_t k : sel.steps_) {
      const Step& st = steps_[k];
      double v = 0.0;
      for (std::uint32_t q = st.begin; q < st.end; ++q)
        v += coefficients[terms[q].coefficient] * slots[terms[q].slot];
      if (st.general >= 0) v += run(generals_[static_cast<std::size_t>(st.general)], w);
      slots[st.target] = v;
    }
  }
  for (std::size_t k = 0; k < sel.outputs_.size(); ++k) y[k] = run(outputs_[sel.outputs_[k]], w);
}

}  // namespace bondgraph
