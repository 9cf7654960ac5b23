#include "bondgraph/equations.hpp"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <span>
#include <string_view>

#include <Eigen/LU>

#include "equation_data.hpp"
#include "linear_rows.hpp"
#include "simple_factor.hpp"
#include "symbolic_solve.hpp"

namespace bondgraph {

namespace {

// The constant coefficient k when `law` is k·var (linear through the origin, k free of var and of
// signals), else nothing.
std::optional<Expr> linear_coefficient(const Expr& law, std::string_view var) {
  const std::string v(var);
  const Expr k = law.derivative(v);
  for (const std::string& name : k.symbols()) {
    if (name == v) return std::nullopt;
  }
  const Expr offset = law.substitute({{v, Expr(0.0)}});
  if (!offset.is_number() || offset.value() != 0.0) return std::nullopt;
  return k;
}

// 20-point Gauss–Legendre nodes and weights on [−1, 1] (half of them; the rule is symmetric).
constexpr std::array<double, 10> kGaussNodes = {
    0.0765265211334973, 0.2277858511416451, 0.3737060887154195, 0.5108670019508271,
    0.6360536807265150, 0.7463319064601508, 0.8391169718222188, 0.9122344282513259,
    0.9639719272779138, 0.9931285991850949};
constexpr std::array<double, 10> kGaussWeights = {
    0.1527533871307258, 0.1491729864726037, 0.1420961093183820, 0.1316886384491766,
    0.1181945319615184, 0.1019301198172404, 0.0832767415767048, 0.0626720483341091,
    0.0406014298003869, 0.0176140071391521};

constexpr double kNotConstant = std::numeric_limits<double>::quiet_NaN();
// The most state derivatives tied by derivative causality that a linear model solves
// symbolically.
constexpr std::size_t kSymbolicCouplingLimit = 8;
// The most ports of one non-quadratic energy field in derivative causality: their block of the
// Hessian is inverted symbolically over the state.
constexpr std::size_t kFieldInvertedEnergyLimit = 4;

// Frees the memory of `v`; `v = {}` would pick the initializer_list assignment, which only clears.
template <class T>
void release(std::vector<T>& v) {
  std::vector<T>().swap(v);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// LinearModel

LinearModel::LinearModel(LinearModel&& other) noexcept
    : A(std::move(other.A)),
      B(std::move(other.B)),
      C(std::move(other.C)),
      D(std::move(other.D)),
      F(std::move(other.F)),
      G(std::move(other.G)),
      nonlinear_outputs(std::move(other.nonlinear_outputs)) {
  A_sparse.swap(other.A_sparse);
  B_sparse.swap(other.B_sparse);
  C_sparse.swap(other.C_sparse);
  D_sparse.swap(other.D_sparse);
  F_sparse.swap(other.F_sparse);
  G_sparse.swap(other.G_sparse);
}

LinearModel& LinearModel::operator=(LinearModel&& other) noexcept {
  A = std::move(other.A);
  B = std::move(other.B);
  C = std::move(other.C);
  D = std::move(other.D);
  F = std::move(other.F);
  G = std::move(other.G);
  A_sparse.swap(other.A_sparse);
  B_sparse.swap(other.B_sparse);
  C_sparse.swap(other.C_sparse);
  D_sparse.swap(other.D_sparse);
  F_sparse.swap(other.F_sparse);
  G_sparse.swap(other.G_sparse);
  nonlinear_outputs = std::move(other.nonlinear_outputs);
  return *this;
}

// ---------------------------------------------------------------------------------------------
// EquationSystem

// EquationSystem: the interface, forwarded to the data it shares.
EquationSystem::EquationSystem() : data_(std::make_shared<const detail::EquationData>()) {}
EquationSystem::EquationSystem(std::shared_ptr<const detail::EquationData> data)
    : data_(std::move(data)) {}
const std::vector<StateVariable>& EquationSystem::states() const { return data_->states_; }
const std::vector<InputVariable>& EquationSystem::inputs() const { return data_->inputs_; }
const std::vector<OutputRequest>& EquationSystem::outputs() const { return data_->outputs_; }
const std::vector<Parameter>& EquationSystem::parameters() const { return data_->parameters_; }
std::unordered_map<std::string, double> EquationSystem::parameter_values() const {
  return data_->parameter_values();
}
std::vector<Assignment> EquationSystem::program() const { return data_->program(); }
std::size_t EquationSystem::program_size() const { return data_->steps_.size(); }
Assignment EquationSystem::program_step(std::size_t k) const {
  assert(k < data_->steps_.size());
  return data_->program_step(k);
}
const std::vector<Expr>& EquationSystem::state_derivatives() const {
  return data_->state_derivatives_;
}
const std::vector<Expr>& EquationSystem::output_values() const { return data_->output_values_; }
bool EquationSystem::has_explicit_form() const { return data_->has_explicit_; }
const std::vector<Expr>& EquationSystem::explicit_state_equations() const {
  return data_->explicit_f_;
}
const std::vector<Expr>& EquationSystem::explicit_outputs() const { return data_->explicit_g_; }
bool EquationSystem::is_linear() const { return data_->linear_.has_value(); }
const LinearModel& EquationSystem::linear() const { return data_->linear(); }
const std::vector<std::vector<Expr>>& EquationSystem::symbolic_A() const { return data_->sym_a_; }
const std::vector<std::vector<Expr>>& EquationSystem::symbolic_B() const { return data_->sym_b_; }
const std::vector<EliminatedStorage>& EquationSystem::eliminated_storage() const {
  return data_->eliminated_;
}
const std::vector<SolvedLoop>& EquationSystem::solved_loops() const { return data_->loops_; }
std::optional<std::string> EquationSystem::parameters_fixed() const {
  return data_->parameters_fixed();
}
const std::vector<AlgebraicVariable>& EquationSystem::algebraic() const {
  return data_->algebraic_;
}
bool EquationSystem::is_dae() const { return !data_->algebraic_.empty(); }
bool EquationSystem::uses_input_rates() const { return data_->uses_input_rates_; }
double EquationSystem::stored_energy(const Eigen::VectorXd& x) const {
  return data_->stored_energy(x);
}
double EquationSystem::stored_energy(const Eigen::VectorXd& x, const Eigen::VectorXd& z) const {
  return data_->stored_energy(x, z);
}
Expr EquationSystem::storage_power() const { return data_->storage_power(); }
Expr EquationSystem::dissipated_power() const { return data_->dissipated_power(); }
Expr EquationSystem::supplied_power() const { return data_->supplied_power(); }
void EquationSystem::evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t,
                              Eigen::VectorXd& xdot, Eigen::VectorXd* y) const {
  data_->evaluate(x, u, t, xdot, y);
}
void EquationSystem::evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& z,
                              const Eigen::VectorXd& u, double t, Eigen::VectorXd& xdot,
                              Eigen::VectorXd& residual, Eigen::VectorXd* y) const {
  data_->evaluate(x, z, u, t, xdot, residual, y);
}
std::unordered_map<std::string, double> EquationSystem::evaluate_all(
    const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t, const Eigen::VectorXd& z) const {
  return data_->evaluate_all(x, u, t, z);
}

std::unordered_map<std::string, double> detail::EquationData::parameter_values() const {
  std::unordered_map<std::string, double> v;
  for (const Parameter& p : parameters_) v.emplace(p.name, p.value);
  return v;
}

std::optional<std::string> detail::EquationData::parameters_fixed() const {
  // Above symbolic_limit, or with more tied state derivatives than a symbolic solve is made
  // for, storage in derivative causality is eliminated on the numeric rows: the steps of its
  // elimination hold numbers (docs/equations.md, Derivation, 5).
  if (has_explicit_ || eliminated_.empty()) return std::nullopt;
  const std::size_t k = eliminated_.size();
  return "storage in derivative causality (" + std::to_string(k) +
         (k == 1 ? " element or field port" : " elements or field ports") +
         ") is eliminated numerically (in a model above symbolic_limit, or one that ties more "
         "than " +
         std::to_string(kSymbolicCouplingLimit) +
         " state derivatives): the coefficients of the "
         "elimination are numbers computed from the parameters' values, which other values do "
         "not change; derive the model again with the values wanted (--set)";
}

const LinearModel& detail::EquationData::linear() const {
  if (!linear_) throw Error("the model is not linear with constant coefficients");
  return *linear_;
}

std::string detail::EquationData::symbol_name(std::uint32_t symbol) const {
  const auto nb = static_cast<std::uint32_t>(2 * bond_names_.size());
  const auto n = static_cast<std::uint32_t>(states_.size());
  const auto m = static_cast<std::uint32_t>(inputs_.size());
  if (symbol < nb)
    return std::string(symbol % 2 == 0 ? "e_" : "f_").append(bond_names_[symbol / 2]);
  symbol -= nb;
  if (symbol < n) return states_[symbol].name;
  if (symbol < n + m) return inputs_[symbol - n].name;
  if (symbol < 2 * n + m) return "der_" + states_[symbol - n - m].name;
  if (symbol < 2 * n + 2 * m) return "der_" + inputs_[symbol - 2 * n - m].name;
  return extra_names_[symbol - 2 * n - 2 * m];
}

void detail::EquationData::append_symbol_name(std::uint32_t symbol, std::string& out) const {
  if (symbol < 2 * bond_names_.size()) {
    out.append(symbol % 2 == 0 ? "e_" : "f_").append(bond_names_[symbol / 2]);
    return;
  }
  out.append(symbol_name(symbol));
}

bool detail::EquationData::simple_step(std::size_t k, std::vector<Operand>& terms) const {
  terms.clear();
  const Step& s = steps_[k];
  if (s.general >= 0) return false;
  for (std::uint32_t i = s.begin; i < s.end; ++i) {
    const Operand& op = operands_[i];
    if (op.coefficient == kDependency) continue;
    const Expr& c = coefficients_[op.coefficient];
    if (c.is_number()) {
      if (c.value() == 0.0) continue;  // product() gives the number 0, which sum() drops
    } else if (detail::symbol_or_power_base(c) == nullptr) {
      return false;  // product() would group it
    }
    terms.push_back(op);
  }
  return true;
}

std::vector<Assignment> detail::EquationData::program() const {
  std::vector<Assignment> out;
  out.reserve(steps_.size());
  for (std::size_t k = 0; k < steps_.size(); ++k) out.push_back(program_step(k));
  return out;
}

Assignment detail::EquationData::program_step(std::size_t k) const {
  const Step& s = steps_[k];
  std::vector<Expr> terms;
  for (std::uint32_t i = s.begin; i < s.end; ++i) {
    if (operands_[i].coefficient == kDependency) continue;
    terms.push_back(coefficients_[operands_[i].coefficient] *
                    Expr::symbol(symbol_name(operands_[i].symbol)));
  }
  if (s.general >= 0) terms.push_back(generals_[static_cast<std::size_t>(s.general)].expression);
  return {symbol_name(s.target), sum(std::move(terms))};
}

Expr detail::EquationData::power_sum(PowerTerm::Kind kind) const {
  std::vector<Expr> terms;
  for (const PowerTerm& p : power_terms_) {
    if (p.kind != kind) continue;
    terms.push_back(static_cast<double>(p.sign) * Expr::symbol(symbol_name(2 * p.bond)) *
                    Expr::symbol(symbol_name(2 * p.bond + 1)));
  }
  return sum(std::move(terms));
}

void detail::EquationData::run_program(std::vector<double>& values, double t) const {
  const auto params = parameter_values();
  for (const Step& s : steps_) {
    double v = 0.0;
    for (std::uint32_t k = s.begin; k < s.end; ++k) {
      const Operand& op = operands_[k];
      if (op.coefficient == kDependency) continue;
      double c = coefficient_values_[op.coefficient];
      if (std::isnan(c)) {  // a modulated coefficient: its signals are inputs, states or t
        c = coefficients_[op.coefficient].evaluate([&](const std::string& name) {
          if (name == "t") return t;
          if (auto it = params.find(name); it != params.end()) return it->second;
          for (std::size_t j = 0; j < inputs_.size(); ++j) {
            if (inputs_[j].name == name) return values[2 * bond_names_.size() + states_.size() + j];
          }
          throw EvaluationError("unknown symbol '" + name + "'");
        });
      }
      v += c * values[op.symbol];
    }
    if (s.general >= 0) {
      const General& gen = generals_[static_cast<std::size_t>(s.general)];
      v += gen.expression.evaluate([&](const std::string& name) {
        if (name == "t") return t;
        auto it = std::lower_bound(gen.symbols.begin(), gen.symbols.end(), name,
                                   [](const auto& a, const std::string& b) { return a.first < b; });
        if (it != gen.symbols.end() && it->first == name) return values[it->second];
        if (auto p = params.find(name); p != params.end()) return p->second;
        throw EvaluationError("unknown symbol '" + name + "'");
      });
    }
    values[s.target] = v;
  }
}

std::unordered_map<std::string, double> detail::EquationData::evaluate_all(
    const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t, const Eigen::VectorXd& z) const {
  const std::size_t nb = 2 * bond_names_.size(), n = states_.size(), m = inputs_.size();
  if (static_cast<std::size_t>(x.size()) != n || static_cast<std::size_t>(u.size()) != m) {
    throw Error("evaluate: expected " + std::to_string(n) + " states and " + std::to_string(m) +
                " inputs, got " + std::to_string(x.size()) + " and " + std::to_string(u.size()));
  }
  if (static_cast<std::size_t>(z.size()) != algebraic_.size() &&
      (z.size() != 0 || !algebraic_.empty())) {
    throw Error("evaluate: expected " + std::to_string(algebraic_.size()) +
                " algebraic values, got " + std::to_string(z.size()));
  }
  if (z.size() == 0 && !algebraic_.empty()) {
    throw Error("evaluate: the equations are a DAE; give the values of its " +
                std::to_string(algebraic_.size()) + " algebraic variables");
  }
  std::vector<double> values(nb + 2 * (n + m) + extra_names_.size(), 0.0);
  for (std::size_t i = 0; i < n; ++i) values[nb + i] = x[static_cast<Eigen::Index>(i)];
  for (std::size_t j = 0; j < m; ++j) values[nb + n + j] = u[static_cast<Eigen::Index>(j)];
  for (std::size_t k = 0; k < algebraic_.size(); ++k) {
    values[algebraic_symbols_[k]] = z[static_cast<Eigen::Index>(k)];
  }
  run_program(values, t);
  std::unordered_map<std::string, double> out = parameter_values();
  out["t"] = t;
  for (std::size_t k = 0; k < values.size(); ++k) {
    out[symbol_name(static_cast<std::uint32_t>(k))] = values[k];
  }
  return out;
}

void detail::EquationData::evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& z,
                              const Eigen::VectorXd& u, double t, Eigen::VectorXd& xdot,
                              Eigen::VectorXd& residual, Eigen::VectorXd* y) const {
  const auto v = evaluate_all(x, u, t, z);
  xdot.resize(static_cast<Eigen::Index>(states_.size()));
  for (std::size_t i = 0; i < states_.size(); ++i) {
    xdot[static_cast<Eigen::Index>(i)] = state_derivatives_[i].evaluate(v);
  }
  residual.resize(static_cast<Eigen::Index>(algebraic_.size()));
  for (std::size_t k = 0; k < algebraic_.size(); ++k) {
    residual[static_cast<Eigen::Index>(k)] =
        generals_[static_cast<std::size_t>(residual_generals_[k])].expression.evaluate(v);
  }
  if (y != nullptr) {
    y->resize(static_cast<Eigen::Index>(outputs_.size()));
    for (std::size_t k = 0; k < outputs_.size(); ++k) {
      (*y)[static_cast<Eigen::Index>(k)] = output_values_[k].evaluate(v);
    }
  }
}

void detail::EquationData::evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t,
                              Eigen::VectorXd& xdot, Eigen::VectorXd* y) const {
  const auto v = evaluate_all(x, u, t);
  xdot.resize(static_cast<Eigen::Index>(states_.size()));
  for (std::size_t i = 0; i < states_.size(); ++i) {
    xdot[static_cast<Eigen::Index>(i)] = state_derivatives_[i].evaluate(v);
  }
  if (y != nullptr) {
    y->resize(static_cast<Eigen::Index>(outputs_.size()));
    for (std::size_t k = 0; k < outputs_.size(); ++k) {
      (*y)[static_cast<Eigen::Index>(k)] = output_values_[k].evaluate(v);
    }
  }
}

namespace {

// The energy ∫₀ˣ φ(ξ) dξ stored at state x by a storage law; exact for linear laws, 20-point
// Gauss–Legendre for nonlinear ones. A law that reads other states (state-modulated) is
// integrated with them held at their values in `others`.
double storage_energy(const ConstitutiveLaw& law, std::string_view port_variable, double x,
                      const std::unordered_map<std::string, double>& params,
                      const std::unordered_map<std::string, double>& others = {}) {
  auto lookup = [&](const std::string& name) {
    if (auto it = params.find(name); it != params.end()) return it->second;
    if (auto it = others.find(name); it != others.end()) return it->second;
    throw Error("error: the stored energy of a law that reads '" + name +
                "' is not defined (only states and parameters have values here)");
  };
  if (law.form == ConstitutiveLaw::Form::kLinear)
    return 0.5 * x * x / law.expression.evaluate(lookup);
  auto phi = [&](double xi) {
    return law.expression.evaluate([&](const std::string& name) {
      if (name == port_variable) return xi;
      return lookup(name);
    });
  };
  const double half = 0.5 * x;
  double total = 0.0;
  for (std::size_t k = 0; k < kGaussNodes.size(); ++k) {
    total += kGaussWeights[k] *
             (phi(half * (1.0 + kGaussNodes[k])) + phi(half * (1.0 - kGaussNodes[k])));
  }
  return half * total;
}

}  // namespace

double detail::EquationData::stored_energy(const Eigen::VectorXd& x, const Eigen::VectorXd& z) const {
  double h = stored_energy_at(x, &z);
  const auto params = parameter_values();
  for (const AlgebraicStorage& s : algebraic_storage_) {
    h += storage_energy(s.law, s.port_variable, z[static_cast<Eigen::Index>(s.algebraic)], params);
  }
  return h;
}

double detail::EquationData::stored_energy(const Eigen::VectorXd& x) const {
  return stored_energy_at(x, nullptr);
}

double detail::EquationData::stored_energy_at(const Eigen::VectorXd& x, const Eigen::VectorXd* z) const {
  const auto params = parameter_values();
  std::unordered_map<std::string, double> states;  // for laws that read other states
  for (const StorageLaw& s : storage_laws_) {
    for (const std::string& name : s.law.expression.symbols()) {
      if (name != s.port_variable && params.count(name) == 0 && states.empty()) {
        for (std::size_t i = 0; i < states_.size(); ++i)
          states.emplace(states_[i].name, x[static_cast<Eigen::Index>(i)]);
      }
    }
  }
  double h = 0.0;
  for (std::size_t i = 0; i < states_.size(); ++i) {
    if (storage_law_of_[i] == kFieldState) continue;
    const StorageLaw& s = storage_laws_[storage_law_of_[i]];
    h += storage_energy(s.law, s.port_variable, x[static_cast<Eigen::Index>(i)], params, states);
  }
  for (const FieldEnergy& f : field_energy_) {
    const std::size_t k = f.states.size();
    if (!f.quadratic.empty()) {
      for (std::size_t a = 0; a < k; ++a) {
        for (std::size_t b = 0; b < k; ++b) {
          h += 0.5 * x[static_cast<Eigen::Index>(f.states[a])] *
               f.quadratic[a][b].evaluate(params) * x[static_cast<Eigen::Index>(f.states[b])];
        }
      }
      continue;
    }
    h += f.energy.evaluate([&](const std::string& name) {
      for (std::uint32_t i : f.states) {
        if (states_[i].name == name) return x[static_cast<Eigen::Index>(i)];
      }
      for (const auto& [zname, index] : f.algebraic) {
        if (zname != name) continue;
        if (z == nullptr) {
          throw Error("error: the energy of a field reads its port's algebraic variable '" +
                      name + "' (a port in derivative causality): use stored_energy(x, z)");
        }
        return (*z)[static_cast<Eigen::Index>(index)];
      }
      if (auto it = params.find(name); it != params.end()) return it->second;
      throw Error("error: the energy of a field reads '" + name + "', which has no value here");
    });
  }
  return h;
}

// ---------------------------------------------------------------------------------------------
// Derivation

namespace {

// Strongly connected components of the dependency graph (edges dependency → dependent) in
// topological order, as one flat array: members[begin[c] .. begin[c + 1]) is component c. With
// no cycle every component is one vertex and `begin` stays empty.
struct Components {
  std::vector<std::uint32_t> members;
  std::vector<std::uint32_t> begin;

  [[nodiscard]] std::size_t size() const {
    return begin.empty() ? members.size() : begin.size() - 1;
  }
  [[nodiscard]] std::span<const std::uint32_t> operator[](std::size_t c) const {
    if (begin.empty()) return {members.data() + c, 1};
    return {members.data() + begin[c], begin[c + 1] - begin[c]};
  }
};

// Strong components by Pearce's space-efficient variant of Tarjan's algorithm (one index per
// vertex instead of three), iterative. Depth-first from each vertex in index order, each
// vertex's edges in CSR order, so components are numbered 0, 1, ... in the order they complete,
// as boost::strong_components numbers them. Returns the number of components; `component` gets
// each vertex's.
std::uint32_t strong_components(const std::vector<std::uint32_t>& first,
                                const std::vector<std::uint32_t>& target,
                                std::vector<std::uint32_t>& component) {
  constexpr std::uint32_t kUnvisited = std::numeric_limits<std::uint32_t>::max();
  const auto n = static_cast<std::uint32_t>(first.size() - 1);
  // While a vertex is open: its depth-first index, lowered to the least index it reaches; once
  // its component is complete: n − 1 − the component's number, above every index still in use.
  std::vector<std::uint32_t>& rindex = component;
  rindex.assign(n, kUnvisited);
  struct Frame {
    std::uint32_t vertex;
    std::uint32_t next;  // position in `target` of the edge to follow next
    bool root;           // no edge has led below the vertex's own index so far
  };
  std::vector<Frame> frames;
  std::vector<std::uint32_t> open;  // vertices left behind by their component's root
  std::uint32_t index = 0, count = 0;
  for (std::uint32_t start = 0; start < n; ++start) {
    if (rindex[start] != kUnvisited) continue;
    rindex[start] = index++;
    frames.push_back({start, first[start], true});
    while (!frames.empty()) {
      Frame& f = frames.back();
      const std::uint32_t v = f.vertex;
      if (f.next < first[v + 1]) {
        const std::uint32_t w = target[f.next];
        if (rindex[w] == kUnvisited) {  // descend; the edge is looked at again on return
          rindex[w] = index++;
          frames.push_back({w, first[w], true});
          continue;
        }
        ++f.next;
        if (rindex[w] < rindex[v]) {
          rindex[v] = rindex[w];
          f.root = false;
        }
        continue;
      }
      const bool root = f.root;
      frames.pop_back();
      if (!root) {
        open.push_back(v);
        continue;
      }
      const std::uint32_t done = n - 1 - count++;
      --index;
      while (!open.empty() && rindex[v] <= rindex[open.back()]) {
        rindex[open.back()] = done;
        open.pop_back();
        --index;
      }
      rindex[v] = done;
    }
  }
  for (std::uint32_t& c : rindex) c = n - 1 - c;
  return count;
}

// The components in topological order: Kahn's algorithm on the condensation, taking the last
// ready component first. `for_each_edge(f)` calls f(from, to) for every edge of the graph on `n`
// vertices, in the same order each time.
template <class ForEachEdge>
Components ordered_components(std::size_t n, const ForEachEdge& for_each_edge) {
  std::vector<std::uint32_t> component;
  std::uint32_t count = 0;
  std::vector<std::uint32_t> first(n + 1, 0), target;  // the edges by source, in order
  {
    for_each_edge([&](std::uint32_t from, std::uint32_t) { ++first[from + 1]; });
    for (std::size_t v = 0; v < n; ++v) first[v + 1] += first[v];
    target.resize(first.back());
    // first[v] serves as v's fill position, ending up at first[v + 1]; shifted back after.
    for_each_edge([&](std::uint32_t from, std::uint32_t to) { target[first[from]++] = to; });
    for (std::size_t v = n; v > 0; --v) first[v] = first[v - 1];
    first[0] = 0;
    count = strong_components(first, target, component);
  }
  Components out;
  std::vector<std::uint32_t> ready;
  if (count == n) {
    // No cycles (the common case): the condensation is the graph itself, component c the vertex
    // `vertex_of[c]`, and its edges are at hand by source. The component numbers are done with
    // once vertex_of is built: their array holds the in-degrees.
    std::vector<std::uint32_t>& indegree = component;
    {
      std::vector<std::uint32_t> vertex_of(n);
      for (std::uint32_t v = 0; v < n; ++v) vertex_of[component[v]] = v;
      std::fill(indegree.begin(), indegree.end(), 0);
      for (std::uint32_t v = 0; v < n; ++v) {
        for (std::uint32_t k = first[v]; k < first[v + 1]; ++k) {
          if (target[k] != v) ++indegree[target[k]];  // a self-loop is no dependency on another
        }
      }
      for (std::uint32_t c = 0; c < count; ++c) {
        if (indegree[vertex_of[c]] == 0) ready.push_back(vertex_of[c]);
      }
    }
    out.members.reserve(n);
    while (!ready.empty()) {
      const std::uint32_t v = ready.back();
      ready.pop_back();
      out.members.push_back(v);
      for (std::uint32_t k = first[v]; k < first[v + 1]; ++k) {
        const std::uint32_t t = target[k];
        if (t != v && --indegree[t] == 0) ready.push_back(t);
      }
    }
    assert(out.members.size() == count);
    return out;
  }
  release(first);
  release(target);
  // The condensation's edges by source component, in edge order.
  std::vector<std::uint32_t> indegree(count, 0), succ_begin(count + 1, 0), succ;
  for_each_edge([&](std::uint32_t from, std::uint32_t to) {
    if (component[from] != component[to]) ++succ_begin[component[from] + 1];
  });
  for (std::uint32_t c = 0; c < count; ++c) succ_begin[c + 1] += succ_begin[c];
  succ.resize(succ_begin.back());
  {
    std::vector<std::uint32_t> fill(succ_begin.begin(), succ_begin.end() - 1);
    for_each_edge([&](std::uint32_t from, std::uint32_t to) {
      if (component[from] == component[to]) return;
      succ[fill[component[from]]++] = component[to];
      ++indegree[component[to]];
    });
  }
  std::vector<std::uint32_t> member_begin(count + 1, 0), members(n);
  for (std::uint32_t v = 0; v < n; ++v) ++member_begin[component[v] + 1];
  for (std::uint32_t c = 0; c < count; ++c) member_begin[c + 1] += member_begin[c];
  {
    std::vector<std::uint32_t> fill(member_begin.begin(), member_begin.end() - 1);
    for (std::uint32_t v = 0; v < n; ++v) members[fill[component[v]]++] = v;
  }
  out.members.reserve(n);
  out.begin.reserve(count + 1);
  for (std::uint32_t c = 0; c < count; ++c) {
    if (indegree[c] == 0) ready.push_back(c);
  }
  while (!ready.empty()) {
    const std::uint32_t c = ready.back();
    ready.pop_back();
    out.begin.push_back(static_cast<std::uint32_t>(out.members.size()));
    out.members.insert(out.members.end(), members.begin() + member_begin[c],
                       members.begin() + member_begin[c + 1]);
    for (std::uint32_t k = succ_begin[c]; k < succ_begin[c + 1]; ++k) {
      if (--indegree[succ[k]] == 0) ready.push_back(succ[k]);
    }
  }
  assert(out.begin.size() == count);
  out.begin.push_back(static_cast<std::uint32_t>(out.members.size()));
  return out;
}

}  // namespace

// The graph's parameters by name through its own index, without a copy of them: count() and a
// lookup for Expr::evaluate, as the std::unordered_map it replaces gave.
class GraphParameters {
 public:
  explicit GraphParameters(const BondGraph& g) : g_(&g) {}
  [[nodiscard]] std::size_t count(const std::string& name) const {
    return g_->find_parameter(name) ? 1 : 0;
  }
  double operator()(const std::string& name) const {
    const auto k = g_->find_parameter(name);
    if (!k) throw EvaluationError("unknown symbol '" + name + "'");
    return g_->parameters()[*k].value;
  }

 private:
  const BondGraph* g_;
};

// Builds an EquationSystem; one use.
class Deriver {
 public:
  Deriver(const BondGraph& g, const CausalityResult& c, const DerivationOptions& o)
      : g_(g), c_(c), o_(o), param_values_(g) {}

  EquationSystem run();

 private:
  using Operand = detail::EquationData::Operand;
  using Step = detail::EquationData::Step;

  // The definition of one bond variable: Σ coefficient · symbol over operands_[begin, end),
  // or factor · d/dt(of) (a Derivative, kept apart), or a nonlinear `general` expression (its
  // bond-variable dependencies listed as operands with coefficient kDependency). 16 bytes: there
  // are two per bond.
  struct Definition {
    ElementId by = kInvalidId;
    std::uint32_t begin = 0, end = 0;
    std::int32_t general = -1;
  };
  // A storage element in derivative causality: its output is Σ factor · d/dt(of), plus the
  // operands of its Definition (a field's port in derivative causality also reads the rates of
  // the field's states). Rare.
  struct Derivative {
    std::vector<std::pair<std::uint32_t, std::uint32_t>> terms;  // (of, factor coefficient)
  };
  const Derivative* derivative(std::uint32_t v) const {
    if (derivatives_.empty()) return nullptr;
    auto it = derivatives_.find(v);
    return it == derivatives_.end() ? nullptr : &it->second;
  }
  static constexpr std::uint32_t kDependency = detail::EquationData::kDependency;

  static std::uint32_t effort(BondId b) { return 2 * b; }
  static std::uint32_t flow(BondId b) { return 2 * b + 1; }
  std::uint32_t leaf(std::uint32_t l) const { return nb_ + l; }  // symbol of leaf l
  std::uint32_t state_symbol(std::uint32_t i) const { return leaf(i); }
  std::uint32_t input_symbol(std::uint32_t j) const {
    return leaf(static_cast<std::uint32_t>(n_) + j);
  }

  // +1 when the bond points into `e` (storage, R, junction, TF p1).
  int into(BondId b, ElementId e) const { return g_.bond(b).head == e ? 1 : -1; }

  std::uint32_t intern(const Expr& c);
  double value_of(std::uint32_t coefficient) const { return sys_.coefficient_values_[coefficient]; }
  const Expr& symbol(std::uint32_t s);
  bool depends_on_signals(const Expr& e) const {
    for (const std::string& s : e.symbols()) {
      if (param_values_.count(s) == 0) return true;
    }
    return false;
  }
  // s·c, or s/c when `divide`, for a law or modulus c, interned. Remembered by c: the elements of
  // a large model mostly share their laws, and building the same product again for each one
  // only to find it interned already costs several allocations per element.
  std::uint32_t scaled(double s, const Expr& c, bool divide);
  // Emits the definition of `v`: Σ coefficient·symbol over `terms` (coefficients interned).
  void emit(std::uint32_t v, ElementId by, std::initializer_list<Operand> terms);
  void emit(std::uint32_t v, ElementId by, const std::vector<Operand>& terms);
  // v := Σ operands + Σ factor · d/dt(of) over `rates` (a field port in derivative causality).
  void emit_rates(std::uint32_t v, ElementId by, const std::vector<Operand>& operands,
                  std::vector<std::pair<std::uint32_t, std::uint32_t>> rates);
  void emit_general(std::uint32_t v, ElementId by, Expr general, std::vector<std::uint32_t> deps);
  void emit_derivative(std::uint32_t v, ElementId by, std::uint32_t of, Expr factor);
  // Emits v := value for an element that reads the system's variables or signals: a general
  // expression over the program's variables, with the bond variables it reads as dependencies.
  void emit_modulated(std::uint32_t v, ElementId by, const Expr& value,
                      std::vector<std::uint32_t> deps);
  std::int32_t add_general(Expr e);
  // Makes `v` (a bond variable, or a new symbol when v is kInvalidId) an algebraic variable
  // determined by 0 = residual; returns its symbol.
  std::uint32_t add_algebraic(std::uint32_t v, AlgebraicVariable var);
  void tear_nonlinear_loops(Components& components);
  // The dependency graph over bond variables, edges dependency → dependent, as a generator for
  // ordered_components: by dependent, then in operand order. Algebraic variables depend on
  // nothing here (the DAE solver supplies them).
  auto dependencies() const {
    return [this](const auto& edge) {
      for (std::uint32_t v = 0; v < nb_; ++v) {
        if (algebraic_[v]) continue;
        const Definition& d = defs_[v];
        for (std::uint32_t k = d.begin; k < d.end; ++k) {
          if (sys_.operands_[k].symbol < nb_) edge(sys_.operands_[k].symbol, v);
        }
        if (const Derivative* der = derivative(v)) {
          for (const auto& term : der->terms) edge(term.first, v);
        }
      }
    };
  }
  bool depends_on_algebraic(const Expr& e) const {
    for (const std::string& s : e.symbols()) {
      if (algebraic_names_.count(s) != 0) return true;
    }
    return false;
  }

  void collect_states_and_inputs();
  void define_element(ElementId e);
  void order_and_solve();
  void solve_derivative_coupling();
  void report_eliminated();
  void build_outputs();
  void build_linear_model();
  void build_explicit();
  void build_energy();
  Expr expand(const Expr& e) const;
  [[noreturn]] void unsupported(const std::string& what, ElementId e) const;

  const BondGraph& g_;
  const CausalityResult& c_;
  const DerivationOptions& o_;
  detail::EquationData sys_;
  GraphParameters param_values_;
  std::uint32_t nb_ = 0;  // number of bond variables, 2B
  std::size_t n_ = 0, m_ = 0;
  std::vector<Definition> defs_;
  std::unordered_map<std::uint32_t, Derivative> derivatives_;  // by bond variable
  std::vector<bool> algebraic_;  // per bond variable: an unknown of the DAE, no step computes it
  std::vector<std::uint32_t> state_of_element_;  // kInvalidId if none
  std::unordered_map<BondId, std::uint32_t> field_state_of_bond_;  // a field port's state
  // A field port in derivative causality: its momentum (displacement) as an expression over the
  // program's variables, for the output that carries it.
  std::unordered_map<BondId, Expr> field_eliminated_;
  void define_field(ElementId e);
  // A storage field whose energy is not quadratic (define_field gives its gradient and
  // Hessian over the port variables, and which ports are natural and which inverted).
  void define_energy_field(ElementId e, const std::vector<Expr>& gradient,
                           const std::vector<std::vector<Expr>>& hessian,
                           const std::vector<std::size_t>& natural,
                           const std::vector<std::size_t>& inverted);
  // A storage field in mixed causality that passes the variables imposed on its inverted ports
  // on to its natural ports (y_A = S x_A + T y_D with T ≠ 0). Fields of this kind that feed each
  // other through junctions multiply their |T| along the chain, and so does the rounding.
  struct MixedField {
    std::vector<BondId> natural, inverted;
    Eigen::MatrixXd gain;  // |T| at the parameters' values, natural × inverted
  };
  std::unordered_map<ElementId, MixedField> mixed_fields_;
  void check_field_chains() const;
  bool is_momentum(const StateVariable& st) const {
    const ElementKind k = g_.element(st.element).kind;
    return is_storage_field(k) ? momentum_bond(st.element, st.bond) : k == ElementKind::kI;
  }
  // The variable a field's port on bond `b` receives where it does not compute it (derivative
  // or conductance causality), as (bond variable, sign): the port flow of a momentum port, the
  // effort otherwise.
  std::pair<std::uint32_t, double> imposed_operand(ElementId f, BondId b) const {
    if (momentum_bond(f, b)) return {flow(b), static_cast<double>(into(b, f))};
    return {effort(b), 1.0};
  }
  // Whether `b` is on a momentum port of field `f` (an I-field's, or an IC-field's p-port).
  bool momentum_bond(ElementId f, BondId b) const {
    const Element& el = g_.element(f);
    return el.field.momentum_port(el.kind, field_port_index(g_.port_of(b, f)));
  }
  std::unordered_map<std::string, std::uint32_t> input_index_;
  std::vector<std::uint32_t> input_of_source_;
  std::unordered_multimap<std::size_t, std::uint32_t> coefficient_index_;
  struct Scaled {
    Expr of;
    double s;
    bool divide;
    std::uint32_t coefficient;
  };
  std::unordered_multimap<std::size_t, Scaled> scaled_;  // by the hash of `of`

  std::unordered_map<std::uint32_t, Expr> symbols_;  // made on first use; few in large models
  bool lti_ = true;                                  // linear with constant coefficients so far
  bool symbolic_ = false;                            // build symbolic forms
  detail::RowStore rows_;                            // numeric rows over leaves (LTI only)
  std::vector<detail::Row> row_;                     // per bond variable
  std::vector<detail::Row> xdot_rows_;               // per state, over x | u | u̇ once solved
  std::vector<detail::Row> output_rows_;
  std::vector<std::string> nonlinear_outputs_;
  std::unordered_map<std::string, Expr> expansion_;  // symbolic values (small models)
  std::vector<bool> coupled_;                        // states whose derivatives are solved jointly
  std::set<std::string, std::less<>> algebraic_names_;

  // The system's own variables that values, moduli and laws may read (state-modulation): a
  // state, a bond variable, or the momentum / displacement of a storage element in derivative
  // causality, which is an expression of its bond variable (linear law) or an algebraic variable
  // (nonlinear law).
  struct SystemRead {
    Expr value;                       // the expression over program variables it stands for
    std::vector<std::uint32_t> deps;  // the bond variables that expression reads
  };
  std::optional<SystemRead> system_variable(const std::string& name) const;
  // `e` with the system's variables resolved, and the bond variables it reads added to `deps`;
  // nothing when `e` reads none of them (the common case, which allocates nothing more).
  std::optional<Expr> resolve_system(const Expr& e, std::vector<std::uint32_t>& deps) const;
  bool reads_system(const Expr& e) const;
  // Whether `e` names nothing but parameters (and `own`, a law's port variable).
  bool only_parameters(const Expr& e, std::string_view own) const;
  // Names of the storage elements in derivative causality, by their state names (p_X / q_X).
  std::unordered_map<std::string, ElementId> derivative_storage_;
  std::set<ElementId> state_modulated_;  // elements whose value, modulus or law reads the system
  std::set<ElementId> law_modulated_;    // I, C, R whose law reads anything but parameters
};

std::optional<Deriver::SystemRead> Deriver::system_variable(const std::string& name) const {
  if (name.size() < 3 || name[1] != '_') return std::nullopt;
  const char c = name[0];
  if (c == 'e' || c == 'f') {
    const auto b = g_.find_bond(std::string_view(name).substr(2));
    if (!b) return std::nullopt;
    const std::uint32_t v = c == 'e' ? effort(*b) : flow(*b);
    return SystemRead{Expr::symbol(name), {v}};
  }
  if (c != 'p' && c != 'q') return std::nullopt;
  const auto el = g_.find_element(std::string_view(name).substr(2));
  if (!el) {
    // p_K.port / q_K.port: a storage field's port.
    const auto dot = name.rfind('.');
    if (dot == std::string::npos || dot < 2) return std::nullopt;
    const auto f = g_.find_element(std::string_view(name).substr(2, dot - 2));
    if (!f) return std::nullopt;
    const Element& x = g_.element(*f);
    if (!is_storage_field(x.kind)) return std::nullopt;
    for (BondId b : g_.bonds_of(*f)) {
      if (g_.port_label(*f, g_.port_of(b, *f)) != std::string_view(name).substr(dot + 1)) continue;
      if (momentum_bond(*f, b) != (c == 'p')) return std::nullopt;
      if (field_state_of_bond_.count(b) != 0) return SystemRead{Expr::symbol(name), {}};
      unsupported("'" + name + "' is read, but that port is in derivative causality, so it has "
                  "no state; read the effort or flow of its bond instead",
                  *f);
    }
    return std::nullopt;
  }
  const Element& x = g_.element(*el);
  if (x.kind != (c == 'p' ? ElementKind::kI : ElementKind::kC)) return std::nullopt;
  if (state_of_element_[*el] != kInvalidId) return SystemRead{Expr::symbol(name), {}};
  // Derivative causality. Nonlinear law: the state is an algebraic variable of that name.
  if (x.law.form != ConstitutiveLaw::Form::kLinear) return SystemRead{Expr::symbol(name), {}};
  // Linear: p = I·(s f), q = C·e over its bond variables.
  const BondId b = g_.bonds_of(*el)[0];
  if (x.kind == ElementKind::kI) {
    const double s = into(b, *el);
    return SystemRead{s * x.law.expression * Expr::symbol(sys_.symbol_name(flow(b))), {flow(b)}};
  }
  return SystemRead{x.law.expression * Expr::symbol(sys_.symbol_name(effort(b))), {effort(b)}};
}

bool Deriver::reads_system(const Expr& e) const {
  if (only_parameters(e, {})) return false;
  const std::set<std::string> names = e.symbols();
  return std::any_of(names.begin(), names.end(), [&](const std::string& name) {
    return param_values_.count(name) == 0 && system_variable(name).has_value();
  });
}

bool Deriver::only_parameters(const Expr& e, std::string_view own) const {
  // Without allocating for the common shapes (a number, a parameter, k/p, ...).
  auto fits = [&](const Expr& x) {
    return !x.is_symbol() || x.name() == own || param_values_.count(x.name()) != 0;
  };
  if (e.is_number() || e.is_symbol()) return fits(e);
  std::vector<const Expr*> todo{&e};
  while (!todo.empty()) {
    const Expr* x = todo.back();
    todo.pop_back();
    if (!fits(*x)) return false;
    for (const Expr& op : x->operands()) todo.push_back(&op);
  }
  return true;
}

std::optional<Expr> Deriver::resolve_system(const Expr& e, std::vector<std::uint32_t>& deps) const {
  if (!reads_system(e)) return std::nullopt;
  return e.substitute([&](const std::string& name) -> std::optional<Expr> {
    if (param_values_.count(name) != 0) return std::nullopt;
    auto read = system_variable(name);
    if (!read) return std::nullopt;
    for (std::uint32_t v : read->deps) {
      if (std::find(deps.begin(), deps.end(), v) == deps.end()) deps.push_back(v);
    }
    return read->value;
  });
}

void Deriver::unsupported(const std::string& what, ElementId e) const {
  const Element& el = g_.element(e);
  std::string where = el.location.to_string();
  throw Error((where.empty() ? "" : where + ": ") + "error: " + g_.describe_element(e) + ": " +
              what);
}

std::uint32_t Deriver::intern(const Expr& c) {
  auto [first, last] = coefficient_index_.equal_range(c.hash());
  for (auto it = first; it != last; ++it) {
    if (sys_.coefficients_[it->second].identical(c)) return it->second;
  }
  const auto index = static_cast<std::uint32_t>(sys_.coefficients_.size());
  sys_.coefficients_.push_back(c);
  sys_.coefficient_values_.push_back(c.is_number()           ? c.value()
                                     : depends_on_signals(c) ? kNotConstant
                                                             : c.evaluate(param_values_));
  coefficient_index_.emplace(c.hash(), index);
  return index;
}

const Expr& Deriver::symbol(std::uint32_t s) {
  auto it = symbols_.find(s);
  if (it == symbols_.end()) it = symbols_.emplace(s, Expr::symbol(sys_.symbol_name(s))).first;
  return it->second;
}

std::uint32_t Deriver::scaled(double s, const Expr& c, bool divide) {
  auto [first, last] = scaled_.equal_range(c.hash());
  for (auto it = first; it != last; ++it) {
    const Scaled& k = it->second;
    if (k.s == s && k.divide == divide && k.of.identical(c)) return k.coefficient;
  }
  const std::uint32_t index = intern(divide ? s / c : s * c);
  scaled_.emplace(c.hash(), Scaled{c, s, divide, index});
  return index;
}

void Deriver::emit(std::uint32_t v, ElementId by, std::initializer_list<Operand> terms) {
  Definition& d = defs_[v];
  assert(d.by == kInvalidId && "each bond variable has exactly one defining element");
  d.by = by;
  d.begin = static_cast<std::uint32_t>(sys_.operands_.size());
  sys_.operands_.insert(sys_.operands_.end(), terms);
  d.end = static_cast<std::uint32_t>(sys_.operands_.size());
}

void Deriver::emit(std::uint32_t v, ElementId by, const std::vector<Operand>& terms) {
  Definition& d = defs_[v];
  assert(d.by == kInvalidId && "each bond variable has exactly one defining element");
  d.by = by;
  d.begin = static_cast<std::uint32_t>(sys_.operands_.size());
  sys_.operands_.insert(sys_.operands_.end(), terms.begin(), terms.end());
  d.end = static_cast<std::uint32_t>(sys_.operands_.size());
}

void Deriver::emit_rates(std::uint32_t v, ElementId by, const std::vector<Operand>& operands,
                         std::vector<std::pair<std::uint32_t, std::uint32_t>> rates) {
  emit(v, by, operands);
  derivatives_.emplace(v, Derivative{std::move(rates)});
}

std::int32_t Deriver::add_general(Expr e) {
  detail::EquationData::General gen;
  for (const std::string& name : e.symbols()) {
    if (param_values_.count(name) != 0 || name == "t") continue;
    gen.symbols.emplace_back(name, kInvalidId);  // resolved once every name has a symbol
  }
  gen.expression = std::move(e);
  sys_.generals_.push_back(std::move(gen));
  return static_cast<std::int32_t>(sys_.generals_.size() - 1);
}

std::uint32_t Deriver::add_algebraic(std::uint32_t v, AlgebraicVariable var) {
  var.element_name = g_.element(var.element).name;
  if (v == kInvalidId) {
    v = static_cast<std::uint32_t>(nb_ + 2 * (n_ + m_) + sys_.extra_names_.size());
    sys_.extra_names_.push_back(var.name);
  } else {
    var.name = sys_.symbol_name(v);
  }
  algebraic_names_.insert(var.name);
  sys_.algebraic_symbols_.push_back(v);
  sys_.residual_generals_.push_back(add_general(var.residual));
  sys_.algebraic_.push_back(std::move(var));
  lti_ = false;
  return v;
}

void Deriver::emit_general(std::uint32_t v, ElementId by, Expr general,
                           std::vector<std::uint32_t> deps) {
  Definition& d = defs_[v];
  assert(d.by == kInvalidId);
  d.by = by;
  d.begin = static_cast<std::uint32_t>(sys_.operands_.size());
  for (std::uint32_t s : deps) sys_.operands_.push_back({s, kDependency});
  d.end = static_cast<std::uint32_t>(sys_.operands_.size());
  d.general = add_general(std::move(general));
  lti_ = false;
}

void Deriver::emit_derivative(std::uint32_t v, ElementId by, std::uint32_t of, Expr factor) {
  Definition& d = defs_[v];
  assert(d.by == kInvalidId);
  d.by = by;
  derivatives_.emplace(v, Derivative{{{of, intern(factor)}}});
}

void Deriver::emit_modulated(std::uint32_t v, ElementId by, const Expr& value,
                             std::vector<std::uint32_t> deps) {
  Expr resolved = resolve_system(value, deps).value_or(value);
  emit_general(v, by, std::move(resolved), std::move(deps));
}

void Deriver::collect_states_and_inputs() {
  sys_.parameters_.assign(g_.parameters().begin(), g_.parameters().end());
  std::size_t chars = 0;
  for (const Bond& b : g_.bonds()) chars += b.name.size();
  sys_.bond_names_.reserve(g_.num_bonds(), chars);
  for (const Bond& b : g_.bonds()) sys_.bond_names_.push_back(b.name);
  nb_ = static_cast<std::uint32_t>(2 * g_.num_bonds());
  state_of_element_.assign(g_.num_elements(), kInvalidId);
  sys_.states_.reserve(c_.integral_storage.size());
  sys_.storage_law_of_.reserve(c_.integral_storage.size());
  std::unordered_multimap<std::size_t, std::uint32_t> law_index;  // by the law's hash
  for (std::size_t k = 0; k < c_.integral_storage.size(); ++k) {
    const ElementId e = c_.integral_storage[k];
    const Element& el = g_.element(e);
    if (is_storage_field(el.kind)) {
      // One state per port in integral causality, named p_K.port / q_K.port; the field's
      // energy is made when its law is (define_field).
      const Port port = c_.integral_ports.at(k);
      const BondId b = g_.bond_at(e, port);
      const std::string label = g_.port_label(e, port);
      field_state_of_bond_.emplace(b, static_cast<std::uint32_t>(sys_.states_.size()));
      sys_.states_.push_back(
          {(el.field.momentum_port(el.kind, field_port_index(port)) ? "p_" : "q_") + el.name +
               "." + label,
           e, b, label});
      sys_.storage_law_of_.push_back(detail::EquationData::kFieldState);
      continue;
    }
    state_of_element_[e] = static_cast<std::uint32_t>(sys_.states_.size());
    sys_.states_.push_back(
        {(el.kind == ElementKind::kI ? "p_" : "q_") + el.name, e, g_.bonds_of(e)[0], {}});
    // Storage laws are mostly shared between elements: each distinct one is kept once.
    const detail::EquationData::StorageLaw law{el.law, port_variable(el.kind, el.law.form)};
    auto [first, last] = law_index.equal_range(el.law.expression.hash());
    auto same = std::find_if(first, last, [&](const auto& entry) {
      const detail::EquationData::StorageLaw& known = sys_.storage_laws_[entry.second];
      return known.law.form == law.law.form && known.port_variable == law.port_variable &&
             known.law.expression.identical(law.law.expression);
    });
    if (same == last) {
      same = law_index.emplace(el.law.expression.hash(),
                               static_cast<std::uint32_t>(sys_.storage_laws_.size()));
      sys_.storage_laws_.push_back(law);
    }
    sys_.storage_law_of_.push_back(same->second);
  }
  input_of_source_.assign(g_.num_elements(), kInvalidId);
  auto add_input = [this](const std::string& name, ElementId e, Expr signal) {
    auto [it, fresh] = input_index_.emplace(name, static_cast<std::uint32_t>(sys_.inputs_.size()));
    if (fresh) sys_.inputs_.push_back({name, e, std::move(signal)});
    return it->second;
  };
  // A source is an input, unless its value reads the system's own variables (a controlled
  // source): then it is defined by that expression, and the signals it reads are inputs.
  for (ElementId e = 0; e < g_.num_elements(); ++e) {
    const Element& el = g_.element(e);
    if (!is_source(el.kind)) continue;
    if (reads_system(el.parameter)) {
      state_modulated_.insert(e);
      continue;
    }
    input_of_source_[e] = add_input(el.name, e, el.parameter);
  }
  // Signals that modulate: the names a modulus, a controlled source's value or a law reads that
  // are neither parameters nor the system's variables (nor t, nor a law's port variable).
  for (ElementId e = 0; e < g_.num_elements(); ++e) {
    const Element& el = g_.element(e);
    const Expr* read = nullptr;
    std::string_view own;
    if (el.kind == ElementKind::kMTF || el.kind == ElementKind::kMGY ||
        state_modulated_.count(e) != 0) {
      read = &el.parameter;
    } else if (is_storage(el.kind) || el.kind == ElementKind::kR) {
      if (el.law.expression.is_number()) continue;
      read = &el.law.expression;
      own = port_variable(el.kind, el.law.form);
    } else {
      continue;
    }
    if (only_parameters(*read, own)) continue;
    bool modulated = false;
    for (const std::string& s : read->symbols()) {
      if (param_values_.count(s) != 0 || s == own) continue;
      modulated = true;
      if (s != "t" && !system_variable(s)) add_input(s, e, Expr::symbol(s));
    }
    if (!modulated) continue;
    if (is_storage(el.kind) || el.kind == ElementKind::kR) {
      law_modulated_.insert(e);
    } else if (is_two_port(el.kind) && reads_system(*read)) {
      state_modulated_.insert(e);
    }
  }
  n_ = sys_.states_.size();
  m_ = sys_.inputs_.size();
  defs_.assign(nb_, {});
  algebraic_.assign(nb_, false);
}

void Deriver::define_element(ElementId e) {
  const Element& el = g_.element(e);
  const auto bonds = g_.bonds_of(e);
  using F = ConstitutiveLaw::Form;
  switch (el.kind) {
    case ElementKind::kSe:
    case ElementKind::kMSe:
      if (state_modulated_.count(e) != 0) {
        emit_modulated(effort(bonds[0]), e, el.parameter, {});
        return;
      }
      emit(effort(bonds[0]), e, {{input_symbol(input_of_source_[e]), intern(1.0)}});
      return;
    case ElementKind::kSf:
    case ElementKind::kMSf: {
      const double s = g_.bond(bonds[0]).tail == e ? 1.0 : -1.0;  // sources deliver power outwards
      if (state_modulated_.count(e) != 0) {
        emit_modulated(flow(bonds[0]), e, s * el.parameter, {});
        return;
      }
      emit(flow(bonds[0]), e, {{input_symbol(input_of_source_[e]), intern(s)}});
      return;
    }
    case ElementKind::kI:
    case ElementKind::kC: {
      const BondId b = bonds[0];
      const double s = into(b, e);
      const bool inertia = el.kind == ElementKind::kI;
      const std::uint32_t state = state_of_element_[e];
      // Integral: I gives the flow f = φ(p), C the effort e = φ(q). Derivative: the other one.
      const std::uint32_t out = inertia == (state != kInvalidId) ? flow(b) : effort(b);
      const double port_sign = out == flow(b) ? s : 1.0;  // port flow = s · bond flow
      const bool modulated = law_modulated_.count(e) != 0;
      if (state != kInvalidId && modulated) {
        // A law that reads inputs, t or the system's variables: evaluated at every instant.
        const Expr x = Expr::symbol(sys_.states_[state].name);
        const std::string var(port_variable(el.kind, el.law.form));
        emit_modulated(out, e,
                       el.law.form == F::kLinear
                           ? port_sign * x / el.law.expression
                           : port_sign * el.law.expression.substitute({{var, x}}),
                       {});
        return;
      }
      if (modulated) {
        unsupported(
            "it is in derivative causality and its law reads inputs, t or the system's own "
            "variables; its momentum or displacement would change with them, which this version "
            "does not derive: give it integral causality (a hint, or a small compliance or "
            "inertia beside it)",
            e);
      }
      if (state != kInvalidId) {
        if (el.law.form == F::kLinear) {
          emit(out, e, {{state_symbol(state), scaled(port_sign, el.law.expression, true)}});
        } else if (const auto k =
                       linear_coefficient(el.law.expression, port_variable(el.kind, el.law.form));
                   k && !depends_on_signals(*k)) {
          // A law written as an expression but linear in its variable (`e = k*q`, even `e = 0*q`)
          // keeps the model linear.
          emit(out, e, {{state_symbol(state), intern(port_sign * *k)}});
        } else {
          const Expr phi =
              el.law.expression.substitute({{std::string(port_variable(el.kind, el.law.form)),
                                             Expr::symbol(sys_.states_[state].name)}});
          emit_general(out, e, port_sign * phi, {});
        }
        return;
      }
      if (el.law.form != F::kLinear) {
        // Nonlinear: the state x is algebraic, φ(x) = the port flow (I) or effort (C) that the
        // graph imposes, and the other port variable is s·(d imposed/dt) / φ'(x).
        const std::string var(port_variable(el.kind, el.law.form));
        const std::string name = (inertia ? "p_" : "q_") + el.name;
        const Expr x = Expr::symbol(name);
        const Expr phi = el.law.expression.substitute({{var, x}});
        const Expr imposed = inertia ? s * symbol(flow(b)) : symbol(effort(b));
        AlgebraicVariable av;
        av.name = name;
        av.kind = AlgebraicVariable::Kind::kStorageState;
        av.element = e;
        av.residual = phi - imposed;
        av.message = "storage " + g_.describe_element(e) +
                     " is in derivative causality with a nonlinear law: its " +
                     (inertia ? "momentum " : "displacement ") + name +
                     " is an algebraic variable, " + "fixed by its law and the " +
                     (inertia ? "flow" : "effort") + " the graph imposes";
        add_algebraic(kInvalidId, std::move(av));
        sys_.algebraic_storage_.push_back(
            {sys_.algebraic_.size() - 1, el.law, port_variable(el.kind, el.law.form)});
        emit_derivative(out, e, inertia ? flow(b) : effort(b), s / phi.derivative(name));
        return;
      }
      // I: p = I·(s f), e = ṗ = I s ḟ.  C: q = C e, s f = q̇ = C ė, f = s C ė.
      emit_derivative(out, e, inertia ? flow(b) : effort(b), s * el.law.expression);
      return;
    }
    case ElementKind::kR: {
      const BondId b = bonds[0];
      const double s = into(b, e);
      const bool resistance = c_.effort_setter[b] == e;
      if (el.law.form == F::kLinear && law_modulated_.count(e) != 0) {
        if (resistance) {
          emit_modulated(effort(b), e, s * el.law.expression * symbol(flow(b)), {flow(b)});
        } else {
          emit_modulated(flow(b), e, s * symbol(effort(b)) / el.law.expression, {effort(b)});
        }
        return;
      }
      if (el.law.form == F::kLinear) {
        if (resistance) {
          emit(effort(b), e, {{flow(b), scaled(s, el.law.expression, false)}});
        } else {
          if (el.law.expression.evaluate(param_values_) == 0.0) {
            unsupported("zero resistance in conductance causality (f = e/R)", e);
          }
          emit(flow(b), e, {{effort(b), scaled(s, el.law.expression, true)}});
        }
        return;
      }
      const bool explicit_form = (el.law.form == F::kEffortOf) == resistance;
      const std::string var(port_variable(el.kind, el.law.form));
      if (!explicit_form) {
        // The law gives the variable causality does not need: the needed one is an algebraic
        // variable and the law its residual. Resistance causality with f = φ(e):
        // 0 = s·f_b − φ(e_b); conductance causality with e = φ(f): 0 = e_b − φ(s·f_b).
        const std::uint32_t unknown = resistance ? effort(b) : flow(b);
        Definition& d = defs_[unknown];
        d.by = e;
        d.begin = d.end = static_cast<std::uint32_t>(sys_.operands_.size());
        algebraic_[unknown] = true;
        AlgebraicVariable av;
        av.kind = AlgebraicVariable::Kind::kInvertedLaw;
        av.element = e;
        av.residual =
            resistance
                ? s * symbol(flow(b)) - el.law.expression.substitute({{var, symbol(effort(b))}})
                : symbol(effort(b)) - el.law.expression.substitute({{var, s * symbol(flow(b))}});
        std::vector<std::uint32_t> unused;
        if (auto r = resolve_system(av.residual, unused)) av.residual = *r;
        av.message = g_.describe_element(e) + ": its law gives the " +
                     (resistance ? "flow" : "effort") + " but causality needs the " +
                     (resistance ? "effort" : "flow") + ", so " + sys_.symbol_name(unknown) +
                     " is an algebraic variable solved from the law at run time";
        add_algebraic(unknown, std::move(av));
        return;
      }
      if (const auto k = linear_coefficient(el.law.expression, var); k && !depends_on_signals(*k)) {
        emit(resistance ? effort(b) : flow(b), e,
             {{resistance ? flow(b) : effort(b), intern(s * *k)}});
      } else if (resistance) {
        emit_modulated(effort(b), e, el.law.expression.substitute({{var, s * symbol(flow(b))}}),
                       {flow(b)});
      } else {
        emit_modulated(flow(b), e, s * el.law.expression.substitute({{var, symbol(effort(b))}}),
                       {effort(b)});
      }
      return;
    }
    case ElementKind::kZero:
    case ElementKind::kOne: {
      const bool zero = el.kind == ElementKind::kZero;
      BondId strong = kInvalidId;
      for (BondId b : bonds) {
        const bool junction_sets = c_.effort_setter[b] == e;
        if (zero != junction_sets) strong = b;  // 0: effort comes in; 1: the junction sets it
      }
      assert(strong != kInvalidId);
      const double sk = into(strong, e);
      // 0: common effort from the strong bond, its flow from the sum. 1: dual.
      for (BondId b : bonds) {
        if (b == strong) continue;
        if (zero) {
          emit(effort(b), e, {{effort(strong), intern(1.0)}});
        } else {
          emit(flow(b), e, {{flow(strong), intern(1.0)}});
        }
      }
      Definition& d = defs_[zero ? flow(strong) : effort(strong)];
      d.by = e;
      d.begin = static_cast<std::uint32_t>(sys_.operands_.size());
      for (BondId b : bonds) {
        if (b == strong) continue;
        sys_.operands_.push_back({zero ? flow(b) : effort(b), intern(Expr(-sk * into(b, e)))});
      }
      d.end = static_cast<std::uint32_t>(sys_.operands_.size());
      return;
    }
    case ElementKind::kCField:
    case ElementKind::kIField:
    case ElementKind::kICField:
    case ElementKind::kRField: define_field(e); return;
    case ElementKind::kTF:
    case ElementKind::kMTF:
    case ElementKind::kGY:
    case ElementKind::kMGY: {
      const BondId b1 = g_.bond_at(e, Port::kP1);
      const BondId b2 = g_.bond_at(e, Port::kP2);
      const double s1 = into(b1, e);
      const double s2 = g_.bond(b2).tail == e ? 1.0 : -1.0;  // p2 is standard when power leaves
      const Expr& m = el.parameter;
      if (depends_on_signals(m)) lti_ = false;
      if (state_modulated_.count(e) != 0) {
        // The modulus reads the system's variables: each relation is evaluated on them.
        const Expr e1 = symbol(effort(b1)), e2 = symbol(effort(b2));
        const Expr f1 = symbol(flow(b1)), f2 = symbol(flow(b2));
        if (is_transformer(el.kind)) {
          if (c_.effort_setter[b1] != e) {
            emit_modulated(effort(b2), e, e1 / m, {effort(b1)});
            emit_modulated(flow(b1), e, s1 * s2 * f2 / m, {flow(b2)});
          } else {
            emit_modulated(effort(b1), e, m * e2, {effort(b2)});
            emit_modulated(flow(b2), e, s1 * s2 * m * f1, {flow(b1)});
          }
        } else if (c_.effort_setter[b1] == e) {
          emit_modulated(effort(b1), e, s2 * m * f2, {flow(b2)});
          emit_modulated(effort(b2), e, s1 * m * f1, {flow(b1)});
        } else {
          emit_modulated(flow(b1), e, s1 * e2 / m, {effort(b2)});
          emit_modulated(flow(b2), e, s2 * e1 / m, {effort(b1)});
        }
        return;
      }
      if (is_transformer(el.kind)) {
        if (c_.effort_setter[b1] != e) {  // effort enters on p1
          emit(effort(b2), e, {{effort(b1), scaled(1.0, m, true)}});
          emit(flow(b1), e, {{flow(b2), scaled(s1 * s2, m, true)}});
        } else {
          emit(effort(b1), e, {{effort(b2), intern(m)}});
          emit(flow(b2), e, {{flow(b1), scaled(s1 * s2, m, false)}});
        }
      } else if (c_.effort_setter[b1] == e) {  // the gyrator sets both efforts
        emit(effort(b1), e, {{flow(b2), scaled(s2, m, false)}});
        emit(effort(b2), e, {{flow(b1), scaled(s1, m, false)}});
      } else {
        emit(flow(b1), e, {{effort(b2), scaled(s1, m, true)}});
        emit(flow(b2), e, {{effort(b1), scaled(s2, m, true)}});
      }
      return;
    }
  }
}

namespace {

using ExprMatrix = std::vector<std::vector<Expr>>;

ExprMatrix sub_matrix(const ExprMatrix& m, const std::vector<std::size_t>& rows,
                      const std::vector<std::size_t>& cols) {
  ExprMatrix out(rows.size(), std::vector<Expr>(cols.size()));
  for (std::size_t i = 0; i < rows.size(); ++i) {
    for (std::size_t j = 0; j < cols.size(); ++j) out[i][j] = m[rows[i]][cols[j]];
  }
  return out;
}

// a · b, scaled by `sign`.
ExprMatrix multiply(const ExprMatrix& a, const ExprMatrix& b, double sign = 1.0) {
  const std::size_t inner = b.size(), cols = b.empty() ? 0 : b[0].size();
  ExprMatrix out(a.size(), std::vector<Expr>(cols));
  for (std::size_t i = 0; i < a.size(); ++i) {
    for (std::size_t j = 0; j < cols; ++j) {
      std::vector<Expr> terms;
      for (std::size_t k = 0; k < inner; ++k) {
        if (a[i][k].is_number(0.0) || b[k][j].is_number(0.0)) continue;
        terms.push_back(a[i][k] * b[k][j]);
      }
      out[i][j] = sign * sum(std::move(terms));
    }
  }
  return out;
}

ExprMatrix add(const ExprMatrix& a, const ExprMatrix& b) {
  ExprMatrix out = a;
  for (std::size_t i = 0; i < a.size(); ++i) {
    for (std::size_t j = 0; j < a[i].size(); ++j) out[i][j] = a[i][j] + b[i][j];
  }
  return out;
}

}  // namespace

void Deriver::define_field(ElementId e) {
  const Element& el = g_.element(e);
  const FieldLaw& law = el.field;
  using Form = FieldLaw::Form;
  const std::vector<BondId> bonds = g_.field_bonds(e);
  const std::size_t n = bonds.size();
  const auto nm = static_cast<std::uint32_t>(n_ + m_);
  // Port i stores momentum (every port of an I-field, the p-ports of an IC-field): its state
  // gives the flow. The others are displacement ports (C) or an R-field's.
  auto momentum = [&](std::size_t i) { return law.momentum_port(el.kind, i); };
  // "Natural" ports: the field computes its W-side variable there (a displacement port: the
  // effort from q, a momentum port: the flow from p, R: the effort from f); on the others it
  // receives that variable.
  std::vector<std::size_t> natural, inverted;
  for (std::size_t i = 0; i < n; ++i) {
    const bool sets_effort = c_.effort_setter[bonds[i]] == e;
    (momentum(i) ? !sets_effort : sets_effort) ? natural.push_back(i) : inverted.push_back(i);
  }
  auto ports = [&](const std::vector<std::size_t>& idx) {
    std::string out;
    for (std::size_t i : idx) out += (out.empty() ? "" : ", ") + law.port_name(i);
    return out;
  };
  auto sign = [&](std::size_t i) { return static_cast<double>(into(bonds[i], e)); };
  auto state_of_port = [&](std::size_t i) { return field_state_of_bond_.at(bonds[i]); };
  std::vector<std::string> port_vars;
  for (std::size_t i = 0; i < n; ++i) port_vars.push_back(law.port_variable(el.kind, i));

  ExprMatrix w;  // the law as y = W x, or as x = Z y when !w_form
  bool w_form = law.form == Form::kStiffness || law.form == Form::kInverseMass ||
                law.form == Form::kResistance;
  if (law.form == Form::kEnergy) {
    // A quadratic energy (constant Hessian over parameters, no linear term) is a linear field
    // with its Hessian as stiffness (inverse mass): every causality works. Otherwise the
    // gradient is evaluated on the states, in integral causality only.
    std::map<std::string, Expr, std::less<>> at_zero;
    for (const std::string& v : port_vars) at_zero.emplace(v, Expr(0.0));
    bool quadratic = true;
    ExprMatrix hessian(n, std::vector<Expr>(n));
    std::vector<Expr> gradient(n);
    for (std::size_t i = 0; i < n; ++i) {
      gradient[i] = law.energy.derivative(port_vars[i]);
      const Expr g0 = gradient[i].substitute(at_zero);
      if (!g0.is_number(0.0)) quadratic = false;
      for (std::size_t j = 0; j < n; ++j) {
        hessian[i][j] = gradient[i].derivative(port_vars[j]);
        if (!only_parameters(hessian[i][j], {})) quadratic = false;
      }
    }
    if (!quadratic) {
      define_energy_field(e, gradient, hessian, natural, inverted);
      return;
    }
    w = std::move(hessian);
    w_form = true;
  } else {
    w = law.matrix;
  }

  // The block to invert, symbolically where it reads parameters (at most 12 ports), exactly in
  // numbers otherwise; singular at the parameters' values is an error naming the ports.
  auto invert = [&](const ExprMatrix& m, const std::vector<std::size_t>& idx,
                    const std::string& why) -> ExprMatrix {
    const auto k = static_cast<Eigen::Index>(m.size());
    Eigen::MatrixXd a(k, k);
    bool numbers = true;
    for (Eigen::Index i = 0; i < k; ++i) {
      for (Eigen::Index j = 0; j < k; ++j) {
        const Expr& x = m[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)];
        numbers = numbers && x.is_number();
        a(i, j) = x.evaluate(param_values_);
      }
    }
    Eigen::FullPivLU<Eigen::MatrixXd> lu(a);
    const std::string block = "the block of its " + std::string(field_form_name(law.form)) +
                              " matrix on port" + (idx.size() == 1 ? " " : "s ") + ports(idx);
    if (!lu.isInvertible()) {
      unsupported(why + ", which needs the inverse of " + block + ", and that block is singular (rank " +
                      std::to_string(lu.rank()) + " of " + std::to_string(k) + ")",
                  e);
    }
    const Eigen::MatrixXd inv = lu.inverse();
    ExprMatrix out(m.size(), std::vector<Expr>(m.size()));
    if (numbers) {
      for (Eigen::Index i = 0; i < k; ++i)
        for (Eigen::Index j = 0; j < k; ++j)
          out[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)] = Expr(inv(i, j));
      return out;
    }
    if (k > 12) {
      unsupported(why + ", which needs the inverse of " + block + ": " + std::to_string(k) +
                      " ports whose entries read parameters, more than the 12 inverted "
                      "symbolically; give the field in the other form or in numbers",
                  e);
    }
    out = detail::invert(m);
    for (std::size_t i = 0; i < m.size(); ++i) {
      for (std::size_t j = 0; j < m.size(); ++j) {
        // Checked against the numeric inverse: the symbolic elimination pivots on structure.
        const double v = out[i][j].evaluate(param_values_);
        const double want = inv(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
        if (!(std::abs(v - want) <= 1e-9 * std::max(1.0, inv.cwiseAbs().maxCoeff()))) {
          unsupported(why + ": the symbolic inverse of " + block +
                          " does not hold at the parameters' values (a pivot vanishes there)",
                      e);
        }
      }
    }
    return out;
  };

  // y_A = S x_A + T y_D, x_D = T' x_A + U y_D (see docs/equations.md, "Fields").
  ExprMatrix S, T, Tp, U;
  const std::string inverted_why =
      "port" + std::string(inverted.size() == 1 ? " " : "s ") + ports(inverted) + " " +
      (inverted.size() == 1 ? "is" : "are") + " in " +
      (el.kind == ElementKind::kRField ? "conductance causality" : "derivative causality");
  const std::string natural_why =
      "port" + std::string(natural.size() == 1 ? " " : "s ") + ports(natural) + " " +
      (natural.size() == 1 ? "is" : "are") + " in " +
      (el.kind == ElementKind::kRField ? "resistance" : "integral") + " causality";
  if (w_form) {
    if (inverted.empty()) {
      S = w;
    } else {
      U = invert(sub_matrix(w, inverted, inverted), inverted, inverted_why);
      T = multiply(sub_matrix(w, natural, inverted), U);
      Tp = multiply(U, sub_matrix(w, inverted, natural), -1.0);
      S = add(sub_matrix(w, natural, natural), multiply(sub_matrix(w, natural, inverted), Tp));
    }
  } else if (natural.empty()) {
    U = w;
  } else {
    S = invert(sub_matrix(w, natural, natural), natural, natural_why);
    T = multiply(S, sub_matrix(w, natural, inverted), -1.0);
    Tp = multiply(sub_matrix(w, inverted, natural), S);
    U = add(sub_matrix(w, inverted, inverted), multiply(sub_matrix(w, inverted, natural), T));
  }

  if (el.kind != ElementKind::kRField && !natural.empty() && !inverted.empty()) {
    MixedField mixed;
    mixed.gain.resize(static_cast<Eigen::Index>(natural.size()),
                      static_cast<Eigen::Index>(inverted.size()));
    bool passes = false;
    for (std::size_t a = 0; a < natural.size(); ++a) {
      mixed.natural.push_back(bonds[natural[a]]);
      for (std::size_t d = 0; d < inverted.size(); ++d) {
        const double g = std::abs(T[a][d].evaluate(param_values_));
        mixed.gain(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(d)) = g;
        passes = passes || g != 0.0;
      }
    }
    for (std::size_t i : inverted) mixed.inverted.push_back(bonds[i]);
    if (passes) mixed_fields_.emplace(e, std::move(mixed));
  }

  // The variables: x on natural ports (a state, or an R's port flow), y on inverted ports (the
  // variable the graph imposes), each as (bond variable or leaf, sign).
  auto x_operand = [&](std::size_t i) -> std::pair<std::uint32_t, double> {
    if (el.kind == ElementKind::kRField) return {flow(bonds[i]), sign(i)};
    return {state_symbol(state_of_port(i)), 1.0};
  };
  auto y_operand = [&](std::size_t i) { return imposed_operand(e, bonds[i]); };
  auto add_operand = [&](std::vector<Operand>& ops, std::uint32_t symbol, const Expr& c) {
    if (!c.is_number(0.0)) ops.push_back({symbol, intern(c)});
  };
  for (std::size_t a = 0; a < natural.size(); ++a) {
    const std::size_t i = natural[a];
    const double out_sign = momentum(i) ? sign(i) : 1.0;
    std::vector<Operand> ops;
    for (std::size_t j = 0; j < natural.size(); ++j) {
      const auto [sym, sg] = x_operand(natural[j]);
      add_operand(ops, sym, out_sign * sg * S[a][j]);
    }
    for (std::size_t k = 0; k < inverted.size(); ++k) {
      const auto [sym, sg] = y_operand(inverted[k]);
      add_operand(ops, sym, out_sign * sg * T[a][k]);
    }
    emit(momentum(i) ? flow(bonds[i]) : effort(bonds[i]), e, ops);
  }
  for (std::size_t d = 0; d < inverted.size(); ++d) {
    const std::size_t i = inverted[d];
    // C: the port flow q̇_d (bond flow s·q̇); I: the effort ṗ_d; R: the port flow (bond s·f).
    const double out_sign = momentum(i) ? 1.0 : sign(i);
    const std::uint32_t out = momentum(i) ? effort(bonds[i]) : flow(bonds[i]);
    std::vector<Operand> ops;
    if (el.kind == ElementKind::kRField) {
      for (std::size_t j = 0; j < natural.size(); ++j) {
        const auto [sym, sg] = x_operand(natural[j]);
        add_operand(ops, sym, out_sign * sg * Tp[d][j]);
      }
      for (std::size_t k = 0; k < inverted.size(); ++k) {
        const auto [sym, sg] = y_operand(inverted[k]);
        add_operand(ops, sym, out_sign * sg * U[d][k]);
      }
      emit(out, e, ops);
      continue;
    }
    // Storage: x_d = T' x_A + U y_D, and the output is its rate.
    std::vector<Expr> stored;
    std::vector<std::pair<std::uint32_t, std::uint32_t>> rates;
    for (std::size_t j = 0; j < natural.size(); ++j) {
      const std::uint32_t st = state_of_port(natural[j]);
      add_operand(ops, leaf(nm + st), out_sign * Tp[d][j]);
      if (!Tp[d][j].is_number(0.0)) stored.push_back(Tp[d][j] * symbol(state_symbol(st)));
    }
    for (std::size_t k = 0; k < inverted.size(); ++k) {
      const auto [sym, sg] = y_operand(inverted[k]);
      if (U[d][k].is_number(0.0)) continue;
      rates.emplace_back(sym, intern(out_sign * sg * U[d][k]));
      stored.push_back(sg * U[d][k] * symbol(sym));
    }
    emit_rates(out, e, ops, std::move(rates));
    field_eliminated_.emplace(bonds[i], sum(std::move(stored)));
  }
  if (el.kind != ElementKind::kRField && !natural.empty()) {
    detail::EquationData::FieldEnergy energy;
    for (std::size_t i : natural) energy.states.push_back(state_of_port(i));
    energy.quadratic = S;
    sys_.field_energy_.push_back(std::move(energy));
  }
}

// A storage field whose energy H is not quadratic. Its natural ports compute y_i = ∂H/∂x_i on
// the states. A port in derivative causality (the set D) has no state: its momentum or
// displacement x_d is an algebraic variable fixed by ∂H/∂x_d (x_A, x_D) = y_d, the variable the
// graph imposes there, and its output is the rate ẋ_D = H_DD⁻¹ (ẏ_D − H_DA ẋ_A), linear in the
// rates with coefficients over (x, z), which the coupled solve of step 5 takes as it takes
// one-port nonlinear storage in derivative causality (docs/equations.md, "Fields").
void Deriver::define_energy_field(ElementId e, const std::vector<Expr>& gradient,
                                  const std::vector<std::vector<Expr>>& hessian,
                                  const std::vector<std::size_t>& natural,
                                  const std::vector<std::size_t>& inverted) {
  const Element& el = g_.element(e);
  const FieldLaw& law = el.field;
  const std::vector<BondId> bonds = g_.field_bonds(e);
  const auto nm = static_cast<std::uint32_t>(n_ + m_);
  auto momentum = [&](std::size_t i) { return law.momentum_port(el.kind, i); };
  auto sign = [&](std::size_t i) { return static_cast<double>(into(bonds[i], e)); };
  auto label = [&](std::size_t i) { return g_.port_label(e, g_.port_of(bonds[i], e)); };
  auto stored_name = [&](std::size_t i) {
    return (momentum(i) ? "p_" : "q_") + el.name + "." + label(i);
  };
  std::string ports;
  for (std::size_t i : inverted) ports += (ports.empty() ? "" : ", ") + label(i);
  const std::string which = "port" + std::string(inverted.size() == 1 ? " " : "s ") + ports +
                            (inverted.size() == 1 ? " is" : " are") +
                            " in derivative causality and its energy is not quadratic";
  if (!inverted.empty() && !symbolic_) {
    unsupported(which + ", so the rates there need the symbolic derivative of its gradient, "
                        "which models above symbolic_limit (" +
                    std::to_string(o_.symbolic_limit) +
                    " bonds) do not get; give the port integral causality or raise the limit",
                e);
  }
  if (inverted.size() > kFieldInvertedEnergyLimit) {
    unsupported(which + ": " + std::to_string(inverted.size()) +
                    " such ports, more than the " + std::to_string(kFieldInvertedEnergyLimit) +
                    " whose block of the Hessian is inverted symbolically; give some of them "
                    "integral causality",
                e);
  }

  // The port variables as program variables: states on natural ports, algebraic on the others.
  std::map<std::string, Expr, std::less<>> to_program;
  detail::EquationData::FieldEnergy energy;
  for (std::size_t i : natural) {
    const std::uint32_t st = field_state_of_bond_.at(bonds[i]);
    to_program.emplace(law.port_variable(el.kind, i), symbol(state_symbol(st)));
    energy.states.push_back(st);
  }
  for (std::size_t i : inverted)
    to_program.emplace(law.port_variable(el.kind, i), Expr::symbol(stored_name(i)));
  for (std::size_t i : natural) {
    const Expr out = gradient[i].substitute(to_program);
    if (momentum(i)) {
      emit_general(flow(bonds[i]), e, sign(i) * out, {});
    } else {
      emit_general(effort(bonds[i]), e, out, {});
    }
  }
  energy.energy = law.energy.substitute(to_program);
  if (inverted.empty()) {
    sys_.field_energy_.push_back(std::move(energy));
    return;
  }

  // U = H_DD⁻¹ and H_DA over (x, z).
  const std::size_t k = inverted.size();
  std::vector<std::vector<Expr>> hdd(k, std::vector<Expr>(k)),
      hda(k, std::vector<Expr>(natural.size()));
  for (std::size_t a = 0; a < k; ++a) {
    for (std::size_t b = 0; b < k; ++b)
      hdd[a][b] = hessian[inverted[a]][inverted[b]].substitute(to_program);
    for (std::size_t j = 0; j < natural.size(); ++j)
      hda[a][j] = hessian[inverted[a]][natural[j]].substitute(to_program);
  }
  std::vector<std::vector<Expr>> u;
  try {
    u = detail::invert(hdd);
  } catch (const Error&) {
    std::string vars;
    for (std::size_t i : inverted)
      vars += (vars.empty() ? "" : ", ") + std::string(law.port_variable(el.kind, i));
    const bool p = momentum(inverted.front());
    unsupported(which + ": " +
                    (k == 1 ? "its second derivative in " + vars +
                                  " is zero whatever the state (the energy is linear in " + vars +
                                  ")"
                            : "its second derivatives in " + vars +
                                  " form a singular block whatever the state") +
                    ", so the imposed " + (p ? "flow" : "effort") + " cannot fix the port's " +
                    (p ? "momentum" : "displacement") + "; give the port integral causality",
                e);
  }

  auto imposed = [&](std::size_t i) { return imposed_operand(e, bonds[i]); };
  for (std::size_t a = 0; a < k; ++a) {
    const std::size_t i = inverted[a];
    const auto [y, ys] = imposed(i);
    AlgebraicVariable av;
    av.name = stored_name(i);
    av.kind = AlgebraicVariable::Kind::kStorageState;
    av.element = e;
    av.residual = gradient[i].substitute(to_program) - ys * symbol(y);
    av.message = "port " + label(i) + " of storage field " + g_.describe_element(e) +
                 " is in derivative causality with a non-quadratic energy: its " +
                 (momentum(i) ? "momentum " : "displacement ") + av.name +
                 " is an algebraic variable, fixed by the energy's gradient and the " +
                 (momentum(i) ? "flow" : "effort") + " the graph imposes";
    energy.algebraic.emplace_back(av.name, static_cast<std::uint32_t>(sys_.algebraic_.size()));
    add_algebraic(kInvalidId, std::move(av));
  }
  for (std::size_t a = 0; a < k; ++a) {
    const std::size_t i = inverted[a];
    // C: the port flow q̇_d (bond flow s·q̇); I: the effort ṗ_d.
    const double out_sign = momentum(i) ? 1.0 : sign(i);
    std::vector<Operand> ops;
    for (std::size_t j = 0; j < natural.size(); ++j) {
      std::vector<Expr> terms;
      for (std::size_t b = 0; b < k; ++b) {
        if (!hda[b][j].is_number(0.0) && !u[a][b].is_number(0.0)) terms.push_back(u[a][b] * hda[b][j]);
      }
      if (terms.empty()) continue;
      const std::uint32_t st = field_state_of_bond_.at(bonds[natural[j]]);
      ops.push_back({leaf(nm + st), intern(-out_sign * sum(std::move(terms)))});
    }
    std::vector<std::pair<std::uint32_t, std::uint32_t>> rates;
    for (std::size_t b = 0; b < k; ++b) {
      if (u[a][b].is_number(0.0)) continue;
      const auto [y, ys] = imposed(inverted[b]);
      rates.emplace_back(y, intern(out_sign * ys * u[a][b]));
    }
    emit_rates(momentum(i) ? effort(bonds[i]) : flow(bonds[i]), e, ops, std::move(rates));
    field_eliminated_.emplace(bonds[i], Expr::symbol(stored_name(i)));
  }
  sys_.field_energy_.push_back(std::move(energy));
}

// Rounding along chains of mixed fields. A mixed I-field passes the flows imposed on its
// inverted ports on to the flows of its natural ports through T; where an inverted port's
// 1-junction takes its flow from another mixed I-field's natural port, an error there reaches
// this field multiplied by |T| (for C-fields: efforts and 0-junctions). The amplification of
// each natural port is 1 + Σ_d |T_ad| · (the amplification of what sets port d), in order along
// the chains; above 1e6 the equations would lose more than six digits, so they are refused.
void Deriver::check_field_chains() const {
  if (mixed_fields_.empty()) return;
  constexpr double kLimit = 1e6;
  // What sets the variable imposed on `b`, an inverted port of field `f`: the mixed field and
  // its natural port index, when the junction at b's other end takes it from one.
  auto source = [&](ElementId f, BondId b) -> std::optional<std::pair<ElementId, std::size_t>> {
    const bool inertia = momentum_bond(f, b);
    const ElementId j = g_.bond(b).other(f);
    if (g_.element(j).kind != (inertia ? ElementKind::kOne : ElementKind::kZero)) return {};
    for (BondId s : g_.bonds_of(j)) {
      if (s == b || (c_.effort_setter[s] == j) != inertia) continue;
      const ElementId g = g_.bond(s).other(j);
      auto it = mixed_fields_.find(g);
      if (it == mixed_fields_.end() || momentum_bond(g, s) != inertia) return {};
      const auto& nat = it->second.natural;
      const auto at = std::find(nat.begin(), nat.end(), s);
      if (at == nat.end()) return {};
      return std::make_pair(g, static_cast<std::size_t>(at - nat.begin()));
    }
    return {};
  };
  // Amplification per field and natural port, by a depth-first walk with an explicit stack (a
  // chain may be long); a cycle, which the ordering reports as a loop, counts as no gain.
  std::unordered_map<ElementId, Eigen::VectorXd> amp;
  std::unordered_map<ElementId, std::size_t> length;  // fields along the longest chain
  std::unordered_map<ElementId, ElementId> next;      // the field that chain continues with
  std::set<ElementId> open;
  for (const auto& entry : mixed_fields_) {
    std::vector<ElementId> stack{entry.first};
    while (!stack.empty()) {
      const ElementId f = stack.back();
      if (amp.count(f) != 0) {
        stack.pop_back();
        continue;
      }
      const MixedField& mf = mixed_fields_.at(f);
      bool ready = true;
      if (open.insert(f).second) {
        for (BondId b : mf.inverted) {
          if (auto src = source(f, b); src && amp.count(src->first) == 0 &&
                                       open.count(src->first) == 0) {
            stack.push_back(src->first);
            ready = false;
          }
        }
        if (!ready) continue;
      }
      Eigen::VectorXd in(static_cast<Eigen::Index>(mf.inverted.size()));
      std::size_t longest = 0;
      ElementId via = kInvalidId;
      for (std::size_t d = 0; d < mf.inverted.size(); ++d) {
        const auto src = source(f, mf.inverted[d]);
        const bool known = src && amp.count(src->first) != 0;
        in(static_cast<Eigen::Index>(d)) =
            known ? amp.at(src->first)(static_cast<Eigen::Index>(src->second)) : 1.0;
        if (known && length.at(src->first) > longest) {
          longest = length.at(src->first);
          via = src->first;
        }
      }
      amp.emplace(f, (mf.gain * in).array() + 1.0);
      length.emplace(f, longest + 1);
      next.emplace(f, via);
      stack.pop_back();
    }
  }
  ElementId worst = kInvalidId;
  double worst_amp = 0.0;
  for (const auto& [f, a] : amp) {
    const double m = a.maxCoeff();
    if (m > worst_amp || (m == worst_amp && f < worst)) {
      worst_amp = m;
      worst = f;
    }
  }
  if (!(worst_amp > kLimit)) return;
  const std::size_t k = length.at(worst);
  std::string chain = "'" + g_.element(worst).name + "'";
  ElementId last = worst;
  while (next.at(last) != kInvalidId) last = next.at(last);
  if (last != worst) chain += " … '" + g_.element(last).name + "'";
  const bool inertia = momentum_bond(worst, mixed_fields_.at(worst).inverted.front());
  char gain[64];
  std::snprintf(gain, sizeof gain, "%.2g in all, about %.3g per field", worst_amp,
                std::pow(worst_amp, 1.0 / static_cast<double>(k)));
  unsupported(std::to_string(k) + " storage fields in mixed causality (" + chain +
                  ") pass the " + (inertia ? "flows" : "efforts") +
                  " imposed on their derivative-causality ports on to their neighbours "
                  "through their matrices, and rounding grows along the chain by " + gain +
                  ": the equations would lose more than six digits. Give the shared " +
                  (inertia ? "1" : "0") + "-junctions states of their own (" +
                  (inertia ? "an inertia" : "a compliance") +
                  " at each), or write the assembled matrix as one field",
              worst);
}

Expr Deriver::expand(const Expr& e) const {
  return e.substitute([this](const std::string& name) -> std::optional<Expr> {
    auto it = expansion_.find(name);
    if (it == expansion_.end()) return std::nullopt;
    return it->second;
  });
}

EquationSystem Deriver::run() {
  collect_states_and_inputs();
  sys_.outputs_ = o_.outputs;
  symbolic_ = g_.num_bonds() <= o_.symbolic_limit;
  // A junction of k bonds defines k − 1 variables by one operand each and one by k − 1; every
  // other element at most one operand per bond.
  std::size_t operands = 0;
  for (ElementId e = 0; e < g_.num_elements(); ++e) {
    const std::size_t k = g_.bonds_of(e).size();
    operands += !is_junction(g_.element(e).kind) ? k : k > 0 ? 2 * (k - 1) : 0;
  }
  sys_.operands_.reserve(operands);
  for (ElementId e = 0; e < g_.num_elements(); ++e) define_element(e);
  check_field_chains();
  for (const Definition& d : defs_) {
    (void)d;
    assert(d.by != kInvalidId && "causality leaves no bond variable undefined");
  }
  order_and_solve();
  // Working data is released as soon as it is done with, so that the parts of the result built
  // later reuse its memory instead of growing the process (in a large model they are tens of MB).
  release(defs_);
  solve_derivative_coupling();
  report_eliminated();
  // Resolve the symbols of nonlinear expressions to indices for the numeric program.
  std::unordered_map<std::string, std::uint32_t> names;
  for (auto& gen : sys_.generals_) {
    for (auto& [name, index] : gen.symbols) names.emplace(name, kInvalidId);
  }
  if (!names.empty()) {
    const auto total = static_cast<std::uint32_t>(nb_ + 2 * (n_ + m_) + sys_.extra_names_.size());
    for (std::uint32_t s = 0; s < total; ++s) {
      auto it = names.find(sys_.symbol_name(s));
      if (it != names.end()) it->second = s;
    }
    for (auto& gen : sys_.generals_) {
      for (auto& [name, index] : gen.symbols) {
        index = names.at(name);
        if (index == kInvalidId)
          throw Error("error: internal: the derived equations read '" + name +
                      "', which is no variable of the system");
      }
    }
  }
  build_outputs();
  release(row_);
  if (lti_) build_linear_model();
  rows_ = detail::RowStore();
  release(xdot_rows_);
  release(output_rows_);
  if (symbolic_) build_explicit();
  build_energy();
  // Input rates: read by a program operand or a nonlinear expression.
  const auto rates_begin = static_cast<std::uint32_t>(nb_ + 2 * n_ + m_);
  const auto rates_end = rates_begin + static_cast<std::uint32_t>(m_);
  auto is_rate = [&](std::uint32_t s) { return s >= rates_begin && s < rates_end; };
  for (const Step& st : sys_.steps_) {
    for (std::uint32_t k = st.begin; k < st.end; ++k) {
      if (is_rate(sys_.operands_[k].symbol)) sys_.uses_input_rates_ = true;
    }
  }
  for (const auto& gen : sys_.generals_) {
    for (const auto& [name, index] : gen.symbols) {
      if (is_rate(index)) sys_.uses_input_rates_ = true;
    }
  }
  for (const Expr& y : sys_.output_values_) {
    for (const std::string& name : y.symbols()) {
      if (name.rfind("der_", 0) == 0 && input_index_.count(name.substr(4)) != 0)
        sys_.uses_input_rates_ = true;
    }
  }
  return EquationSystem(std::make_shared<const detail::EquationData>(std::move(sys_)));
}

void Deriver::order_and_solve() {
  const auto nm = static_cast<std::uint32_t>(n_ + m_);
  Components components = ordered_components(nb_, dependencies());
  tear_nonlinear_loops(components);

  rows_ = detail::RowStore(2 * nm);
  rows_.reserve(sys_.operands_.size() + 2 * n_);  // about one entry per operand, plus ẋ rows
  row_.assign(nb_, {});
  auto& steps = sys_.steps_;
  auto& ops = sys_.operands_;  // definitions' operands are reused as program operands in place
  steps.reserve(nb_);
  // d/dt of an expression over states and inputs, as an expression over der_ symbols.
  // (The names `e` reads are listed once: a walk of `e` per state and input, depends_on, made
  // this quadratic in the model.)
  auto time_derivative = [&](const Expr& e) {
    std::vector<Expr> terms;
    const std::set<std::string> reads = e.symbols();
    for (std::uint32_t l = 0; l < nm; ++l) {
      const Expr& s = symbol(leaf(l));
      if (reads.count(s.name()) == 0) continue;
      terms.push_back(e.derivative(s.name()) * symbol(leaf(l + nm)));
    }
    if (reads.count("t") != 0) terms.push_back(e.derivative("t"));  // a modulus that reads t
    return sum(std::move(terms));
  };
  auto program_term = [&](const Operand& op) {
    return sys_.coefficients_[op.coefficient] * symbol(op.symbol);
  };
  auto add_row = [&](const Operand& op, double c) {
    if (op.symbol < nb_) {
      rows_.add(row_[op.symbol], c);
    } else {
      rows_.add_leaf(op.symbol - nb_, c);
    }
  };

  for (std::size_t ci = 0; ci < components.size(); ++ci) {
    const std::span<const std::uint32_t> comp = components[ci];
    const std::uint32_t v0 = comp.front();
    const Definition& d0 = defs_[v0];
    bool self_loop = false;
    for (std::uint32_t k = d0.begin; k < d0.end; ++k)
      self_loop = self_loop || sys_.operands_[k].symbol == v0;
    if (comp.size() == 1 && algebraic_[v0]) continue;  // supplied by the DAE solver
    if (comp.size() == 1 && !self_loop) {
      const Definition& d = d0;
      Step step{v0, static_cast<std::uint32_t>(ops.size()), 0, d.general};
      if (const Derivative* der = derivative(v0)) {
        // value = factor · Σ (∂ source/∂ leaf) · d(leaf)/dt, from the source's row (numeric) or
        // its expansion (symbolic).
        if (!lti_ && !symbolic_) {
          unsupported(
              "derivative causality in a model that is neither linear nor small enough to "
              "derive symbolically",
              d.by);
        }
        if (lti_) {
          for (std::uint32_t k = d.begin; k < d.end; ++k)
            add_row(sys_.operands_[k], value_of(sys_.operands_[k].coefficient));
          for (const auto& [of, factor] : der->terms) {
            for (const detail::RowEntry& en : rows_.entries(row_[of])) {
              if (en.leaf >= nm) {
                unsupported(
                    "derivative causality whose flow or effort depends on another "
                    "derivative-causality element (index above 1) is not supported",
                    d.by);
              }
              rows_.add_leaf(en.leaf + nm, value_of(factor) * en.value);
            }
          }
          row_[v0] = rows_.commit();
        }
        if (symbolic_) {
          std::vector<Expr> terms;
          for (std::uint32_t k = d.begin; k < d.end; ++k) {
            if (ops[k].coefficient != kDependency) terms.push_back(program_term(ops[k]));
          }
          for (const auto& [of, factor] : der->terms) {
          const auto source = expansion_.find(sys_.symbol_name(of));
          if (source == expansion_.end() || depends_on_algebraic(source->second)) {
            unsupported("derivative causality whose " + sys_.symbol_name(of) +
                            " depends on an algebraic variable of the DAE (a nonlinear loop, an "
                            "inverted law or another nonlinear storage element) has index above "
                            "one, which this version does not reduce",
                        d.by);
          }
          // Index above one through the system's own readings: the imposed flow (effort) already
          // reads a rate (an element reading the effort of a storage element in derivative
          // causality); its derivative would need the second derivative.
          for (const std::string& name : source->second.symbols()) {
            if (name.rfind("der_", 0) != 0) continue;
            unsupported("derivative causality whose " + sys_.symbol_name(of) +
                            " reads the rate " + name +
                            " (through an element that reads the effort or flow of a storage "
                            "element in derivative causality) has index above one, which this "
                            "version does not reduce",
                        d.by);
          }
          if (const std::string jump =
                  first_jump(source->second,
                             [&](const std::string& n) { return param_values_.count(n) == 0; });
              !jump.empty()) {
            unsupported("derivative causality ties it through '" + jump +
                            "', which jumps: its rate there is an impulse that the state "
                            "equations cannot carry, and a momentum (displacement) that jumps "
                            "would be lost without a word; smooth the jump (tanh, a ramp)",
                        d.by);
          }
          terms.push_back(sys_.coefficients_[factor] * time_derivative(source->second));
          }
          Expr value = sum(std::move(terms));
          expansion_.emplace(sys_.symbol_name(v0), value);
          step.general = add_general(std::move(value));
        } else {
          for (const detail::RowEntry& en : rows_.entries(row_[v0])) {
            ops.push_back({leaf(en.leaf), intern(Expr(en.value))});
          }
        }
      } else {
        step.begin = d.begin;
        step.end = d.end;
        if (lti_) {
          for (std::uint32_t k = d.begin; k < d.end; ++k)
            add_row(sys_.operands_[k], value_of(sys_.operands_[k].coefficient));
          row_[v0] = rows_.commit();
        }
        if (symbolic_) {
          std::vector<Expr> terms;
          for (std::uint32_t k = step.begin; k < step.end; ++k) {
            if (ops[k].coefficient != kDependency) terms.push_back(program_term(ops[k]));
          }
          if (d.general >= 0)
            terms.push_back(sys_.generals_[static_cast<std::size_t>(d.general)].expression);
          expansion_.emplace(sys_.symbol_name(v0), expand(sum(std::move(terms))));
        }
        steps.push_back(step);
        continue;
      }
      step.end = static_cast<std::uint32_t>(ops.size());
      steps.push_back(step);
      continue;
    }

    // An algebraic loop: the members depend on each other. Linear loops are solved exactly:
    // v = M v + r, with r over variables outside the loop and leaves.
    const std::size_t k = comp.size();
    std::unordered_map<std::uint32_t, std::size_t> index;
    for (std::size_t i = 0; i < k; ++i) index.emplace(comp[i], i);
    std::vector<std::string> unknowns;
    for (std::uint32_t v : comp) {
      const Definition& d = defs_[v];
      if (d.general >= 0 || derivative(v) != nullptr) {
        unsupported("it takes part in a nonlinear algebraic loop (" + sys_.symbol_name(v) +
                        "); this version solves linear loops only",
                    d.by);
      }
      unknowns.push_back(sys_.symbol_name(v));
    }
    std::vector<std::vector<Expr>> a(k, std::vector<Expr>(k, Expr(0.0)));
    std::vector<std::vector<Operand>> outside(k);
    for (std::size_t i = 0; i < k; ++i) {
      a[i][i] = 1.0;
      const Definition& d = defs_[comp[i]];
      for (std::uint32_t q = d.begin; q < d.end; ++q) {
        const Operand& op = sys_.operands_[q];
        auto it = index.find(op.symbol);
        if (it != index.end()) {
          a[i][it->second] = a[i][it->second] - sys_.coefficients_[op.coefficient];
        } else {
          outside[i].push_back(op);
        }
      }
    }
    const bool symbolic_solution = symbolic_ && k <= 8;
    Eigen::MatrixXd inverse;
    if (lti_) {
      Eigen::MatrixXd an(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(k));
      for (std::size_t i = 0; i < k; ++i) {
        for (std::size_t j = 0; j < k; ++j) {
          an(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) =
              a[i][j].evaluate(param_values_);
        }
      }
      Eigen::FullPivLU<Eigen::MatrixXd> lu(an);
      if (!lu.isInvertible()) unsupported("it takes part in a singular algebraic loop", d0.by);
      inverse = lu.inverse();
    } else if (!symbolic_solution) {
      unsupported(
          "it takes part in an algebraic loop with modulated coefficients in a model too "
          "large to solve it symbolically",
          d0.by);
    }
    std::vector<Expr> solution;
    if (symbolic_solution) {
      std::vector<Expr> r(k);
      for (std::size_t i = 0; i < k; ++i) {
        std::vector<Expr> terms;
        for (const Operand& op : outside[i]) terms.push_back(program_term(op));
        r[i] = sum(std::move(terms));
      }
      try {
        solution = detail::solve_linear(a, r);
      } catch (const Error&) {
        unsupported("it takes part in a singular algebraic loop", d0.by);
      }
    }
    std::vector<detail::Row> rhs_rows(k);
    if (lti_) {
      for (std::size_t i = 0; i < k; ++i) {
        for (const Operand& op : outside[i]) add_row(op, value_of(op.coefficient));
        rhs_rows[i] = rows_.commit();
      }
    }
    for (std::size_t i = 0; i < k; ++i) {
      Step step{comp[i], static_cast<std::uint32_t>(ops.size()), 0, -1};
      if (symbolic_solution) {
        step.general = add_general(solution[i]);
      } else {
        // Numeric: v_i = Σ_j inverse(i, j) · r_j, merged per outside symbol.
        std::map<std::uint32_t, double> merged;
        for (std::size_t j = 0; j < k; ++j) {
          const double w = inverse(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
          for (const Operand& op : outside[j]) merged[op.symbol] += w * value_of(op.coefficient);
        }
        for (const auto& [s, c] : merged) {
          if (c != 0.0) ops.push_back({s, intern(Expr(c))});
        }
      }
      step.end = static_cast<std::uint32_t>(ops.size());
      steps.push_back(step);
      if (lti_) {
        for (std::size_t j = 0; j < k; ++j) {
          rows_.add(rhs_rows[j],
                    inverse(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)));
        }
        row_[comp[i]] = rows_.commit();
      }
    }
    if (symbolic_) {
      for (std::size_t i = 0; i < k; ++i) {
        const Step& st = steps[steps.size() - k + i];
        std::vector<Expr> terms;
        for (std::uint32_t q = st.begin; q < st.end; ++q) terms.push_back(program_term(ops[q]));
        if (st.general >= 0)
          terms.push_back(sys_.generals_[static_cast<std::size_t>(st.general)].expression);
        expansion_.emplace(unknowns[i], expand(sum(std::move(terms))));
      }
    }
    std::string names;
    for (const std::string& u : unknowns) names += (names.empty() ? "" : ", ") + u;
    SolvedLoop solved{unknowns,
                      symbolic_solution,
                      "algebraic loop in " + names + " solved " +
                          (symbolic_solution ? "symbolically" : "numerically"),
                      {},
                      {}};
    if (!symbolic_solution) {
      // The steps above hold M⁻¹ r at these parameter values; M and r are kept beside them, so
      // that the loop can be solved again at others (CompiledSystem, the C and Octave exports).
      detail::EquationData::NumericLoop numeric{sys_.loops_.size(), {comp.begin(), comp.end()}, {}};
      for (std::size_t i = 0; i < k; ++i) {
        for (std::size_t j = 0; j < k; ++j) {
          if (!a[i][j].is_number(0.0)) solved.matrix.push_back({i, j, a[i][j]});
        }
        numeric.rhs_begin.push_back(static_cast<std::uint32_t>(sys_.loop_operands_.size()));
        std::vector<Expr> terms;
        for (const Operand& op : outside[i]) {
          sys_.loop_operands_.push_back(op);
          terms.push_back(program_term(op));
        }
        solved.rhs.push_back(sum(std::move(terms)));
      }
      numeric.rhs_begin.push_back(static_cast<std::uint32_t>(sys_.loop_operands_.size()));
      sys_.numeric_loops_.push_back(std::move(numeric));
    }
    sys_.loops_.push_back(std::move(solved));
  }
}

void Deriver::tear_nonlinear_loops(Components& components) {
  // A loop that contains a nonlinear definition is torn there: each nonlinear member becomes an
  // algebraic variable (its definition the residual), which cuts every cycle through it. What
  // remains of the loop is linear and solved exactly below.
  bool torn = false;
  for (std::size_t ci = 0; ci < components.size(); ++ci) {
    const std::span<const std::uint32_t> comp = components[ci];
    const Definition& d0 = defs_[comp.front()];
    bool cyclic = comp.size() > 1;
    for (std::uint32_t k = d0.begin; k < d0.end && !cyclic; ++k)
      cyclic = sys_.operands_[k].symbol == comp.front();
    if (!cyclic) continue;
    if (std::none_of(comp.begin(), comp.end(),
                     [&](std::uint32_t v) { return defs_[v].general >= 0; }))
      continue;
    std::set<std::string> bond_set;
    for (std::uint32_t v : comp) bond_set.insert(std::string(sys_.bond_names_[v / 2]));
    std::string list;
    for (const std::string& b : bond_set) list += (list.empty() ? "" : ", ") + b;
    for (std::uint32_t v : comp) {
      Definition& d = defs_[v];
      if (d.general < 0) continue;
      std::vector<Expr> terms;
      for (std::uint32_t k = d.begin; k < d.end; ++k) {
        const Operand& op = sys_.operands_[k];
        if (op.coefficient != kDependency)
          terms.push_back(sys_.coefficients_[op.coefficient] * symbol(op.symbol));
      }
      terms.push_back(sys_.generals_[static_cast<std::size_t>(d.general)].expression);
      algebraic_[v] = true;
      AlgebraicVariable av;
      av.kind = AlgebraicVariable::Kind::kLoop;
      av.element = d.by;
      av.bonds.assign(bond_set.begin(), bond_set.end());
      av.residual = symbol(v) - sum(std::move(terms));
      av.message = "nonlinear algebraic loop through bonds " + list + ": " + sys_.symbol_name(v) +
                   " (the law of " + g_.describe_element(d.by) +
                   ") is an algebraic variable solved at run time";
      add_algebraic(v, std::move(av));
      torn = true;
    }
  }
  if (!torn) return;
  components = ordered_components(nb_, dependencies());  // without the edges into the torn ones
}

void Deriver::solve_derivative_coupling() {
  const auto nm = static_cast<std::uint32_t>(n_ + m_);
  // State derivatives: ṗ = e (port effort) for I, q̇ = s f (port flow) for C.
  std::vector<detail::Row> xrow(n_);
  sys_.state_derivatives_.reserve(n_);
  for (std::uint32_t i = 0; i < n_; ++i) {
    const StateVariable& st = sys_.states_[i];
    const bool inertia = is_momentum(st);
    const std::uint32_t v = inertia ? effort(st.bond) : flow(st.bond);
    const double s = inertia ? 1.0 : into(st.bond, st.element);
    // Above symbolic_limit nothing is expanded, so nothing gains from sharing these symbols'
    // nodes: they are made without the cache, which they would otherwise double.
    const Expr x = symbolic_ ? symbol(v) : Expr::symbol(sys_.symbol_name(v));
    sys_.state_derivatives_.push_back(s == 1.0 ? x : s * x);
    if (lti_) {
      rows_.add(row_[v], s);
      xrow[i] = rows_.commit();
    }
  }
  xdot_rows_ = xrow;
  coupled_.assign(n_, false);
  if (derivatives_.empty()) return;
  // The rates that steps of the program read (a field port in derivative causality reads the
  // rates of the field's states) are solved with the tied ones, so that the program computes
  // them before it reads them, tied or not.
  for (const Step& st : sys_.steps_) {
    for (std::uint32_t k = st.begin; k < st.end; ++k) {
      const std::uint32_t sym = sys_.operands_[k].symbol;
      if (sym >= leaf(nm) && sym < leaf(nm) + n_) coupled_[sym - leaf(nm)] = true;
    }
  }
  std::unordered_map<std::string, std::uint32_t> rate_of;
  for (const Step& st : sys_.steps_) {
    if (st.general < 0) continue;
    for (const auto& [name, index] : sys_.generals_[static_cast<std::size_t>(st.general)].symbols) {
      if (name.rfind("der_", 0) != 0) continue;
      if (rate_of.empty()) {
        for (std::uint32_t i = 0; i < n_; ++i) rate_of.emplace(sys_.symbol_name(leaf(nm + i)), i);
      }
      if (auto it = rate_of.find(name); it != rate_of.end()) coupled_[it->second] = true;
    }
  }

  // Derivative causality: the state derivatives depend on each other, (I − E) ẋ = R.
  std::vector<Step> head;
  if (lti_) {
    for (std::size_t i = 0; i < n_; ++i) {
      for (const detail::RowEntry& en : rows_.entries(xrow[i])) {
        if (en.leaf >= nm && en.leaf < nm + n_) coupled_[i] = coupled_[en.leaf - nm] = true;
      }
    }
    std::vector<std::uint32_t> kset;
    for (std::uint32_t i = 0; i < n_; ++i) {
      if (coupled_[i]) kset.push_back(i);
    }
    // A symbolic solve of many tied rates swells past use (a 40-element beam of consistent-mass
    // fields ties 80): above the limit the linear model's numbers are the equations, as above
    // symbolic_limit (parameters_fixed() says so).
    if (symbolic_ && kset.size() > kSymbolicCouplingLimit) symbolic_ = false;
    const auto kk = static_cast<Eigen::Index>(kset.size());
    std::vector<Eigen::Index> pos(n_, -1);
    for (Eigen::Index a = 0; a < kk; ++a) pos[kset[static_cast<std::size_t>(a)]] = a;
    Eigen::MatrixXd ie = Eigen::MatrixXd::Identity(kk, kk);
    std::vector<detail::Row> rest(kset.size());
    for (Eigen::Index a = 0; a < kk; ++a) {
      for (const detail::RowEntry& en : rows_.entries(xrow[kset[static_cast<std::size_t>(a)]])) {
        if (en.leaf >= nm && en.leaf < nm + n_) {
          ie(a, pos[en.leaf - nm]) -= en.value;
        } else {
          rows_.add_leaf(en.leaf, en.value);
        }
      }
      rest[static_cast<std::size_t>(a)] = rows_.commit();
    }
    Eigen::MatrixXd inv;  // stays empty when no state is coupled (Eigen's LU asserts on 0×0)
    if (kk > 0) {
      Eigen::FullPivLU<Eigen::MatrixXd> lu(ie);
      if (!lu.isInvertible()) {
        throw Error(
            "error: the storage elements in derivative causality make the state equations "
            "singular");
      }
      inv = lu.inverse();
    }
    for (Eigen::Index a = 0; a < kk; ++a) {
      for (Eigen::Index b = 0; b < kk; ++b) rows_.add(rest[static_cast<std::size_t>(b)], inv(a, b));
      const std::uint32_t i = kset[static_cast<std::size_t>(a)];
      xdot_rows_[i] = rows_.commit();
      if (!symbolic_) {
        Step step{leaf(nm + i), static_cast<std::uint32_t>(sys_.operands_.size()), 0, -1};
        for (const detail::RowEntry& en : rows_.entries(xdot_rows_[i])) {
          sys_.operands_.push_back({leaf(en.leaf), intern(Expr(en.value))});
        }
        step.end = static_cast<std::uint32_t>(sys_.operands_.size());
        head.push_back(step);
      }
    }
  }
  if (symbolic_) {
    // The same solve with symbolic coefficients.
    std::vector<Expr> f(n_);
    std::vector<std::uint32_t> ks;
    // Each expression's names listed once, not walked once per state (depends_on): n² walks of
    // expressions that grow with the model were most of a large mesh's derivation.
    for (std::uint32_t i = 0; i < n_; ++i) {
      f[i] = expand(sys_.state_derivatives_[i]);
      const std::set<std::string> reads = f[i].symbols();
      for (std::uint32_t j = 0; j < n_; ++j) {
        if (reads.count(symbol(leaf(nm + j)).name()) != 0) {
          coupled_[i] = coupled_[j] = true;
        }
      }
    }
    for (std::uint32_t i = 0; i < n_; ++i) {
      if (coupled_[i]) ks.push_back(i);
    }
    std::vector<std::vector<Expr>> a(ks.size(), std::vector<Expr>(ks.size()));
    std::vector<Expr> b(ks.size());
    std::map<std::string, Expr, std::less<>> zero;
    for (std::uint32_t j : ks) zero.emplace(symbol(leaf(nm + j)).name(), Expr(0.0));
    for (std::size_t r = 0; r < ks.size(); ++r) {
      for (std::size_t c = 0; c < ks.size(); ++c) {
        const Expr dfdx = f[ks[r]].derivative(symbol(leaf(nm + ks[c])).name());
        // The rates must enter linearly (a mass matrix): an element that reads a tied effort
        // through a nonlinear function would make them implicit.
        const std::set<std::string> slope_reads =
            dfdx.is_number() ? std::set<std::string>() : dfdx.symbols();
        for (std::uint32_t j : ks) {
          if (slope_reads.count(symbol(leaf(nm + j)).name()) == 0) continue;
          unsupported("the state derivatives tied by derivative causality enter d" +
                          sys_.states_[ks[r]].name + "/dt nonlinearly (through " +
                          symbol(leaf(nm + j)).name() +
                          ", an element reading the effort or flow of a storage element in "
                          "derivative causality through a nonlinear function); this version "
                          "solves a mass matrix linear in the rates only",
                      sys_.states_[ks[r]].element);
        }
        a[r][c] = (r == c ? Expr(1.0) : Expr(0.0)) - dfdx;
      }
      b[r] = f[ks[r]].substitute(zero);
    }
    const std::vector<Expr> sol = detail::solve_linear(a, b);
    for (std::size_t r = 0; r < ks.size(); ++r) {
      const std::uint32_t target = leaf(nm + ks[r]);
      head.push_back({target, static_cast<std::uint32_t>(sys_.operands_.size()),
                      static_cast<std::uint32_t>(sys_.operands_.size()), add_general(sol[r])});
      expansion_.emplace(sys_.symbol_name(target), sol[r]);
    }
    // Expansions made before the solve still mention der_ symbols: resolve them.
    for (auto& [name, value] : expansion_) value = expand(value);
  }
  sys_.steps_.insert(sys_.steps_.begin(), head.begin(), head.end());
}

void Deriver::report_eliminated() {
  for (const DerivativeStorage& ds : c_.derivative_storage) {
    const Element& el = g_.element(ds.element);
    const BondId b = ds.chain.back();  // the element's own bond (its port's, for a field)
    const bool field = is_storage_field(el.kind);
    const bool inertia = field ? momentum_bond(ds.element, b) : el.kind == ElementKind::kI;
    const std::uint32_t v = inertia ? flow(b) : effort(b);
    EliminatedStorage es;
    es.element = ds.element;
    if (field) es.port = g_.port_label(ds.element, ds.port);
    std::set<std::string> coupled_names;
    if (lti_) {
      for (const detail::RowEntry& en : rows_.entries(row_[v])) {
        if (en.leaf < n_) coupled_names.insert(sys_.states_[en.leaf].name);
      }
    } else if (symbolic_) {
      const std::set<std::string> reads = expansion_.at(sys_.symbol_name(v)).symbols();
      for (const StateVariable& st : sys_.states_) {
        if (reads.count(st.name) != 0) coupled_names.insert(st.name);
      }
    }
    es.coupled_states.assign(coupled_names.begin(), coupled_names.end());
    // Through state-modulated elements the coupling depends on the configuration: the tied
    // state derivatives then solve a state-dependent mass matrix, M(x) ẋ = r(x, u).
    bool configuration = false;
    if (!lti_ && symbolic_) {
      const Expr& imposed = expansion_.at(sys_.symbol_name(v));
      for (const std::string& a : es.coupled_states) {
        const std::set<std::string> slope_reads = imposed.derivative(a).symbols();
        for (const StateVariable& st : sys_.states_) {
          configuration |= slope_reads.count(st.name) != 0;
        }
      }
    }
    std::string list;
    for (const std::string& sname : es.coupled_states) list += (list.empty() ? "" : ", ") + sname;
    const std::string stored =
        (inertia ? "p_" : "q_") + el.name + (field ? "." + es.port : std::string());
    const std::string what = field ? "port " + es.port + " of storage field " +
                                         g_.describe_element(ds.element)
                                   : "storage " + g_.describe_element(ds.element);
    es.message = what + " is in derivative causality and eliminated exactly: its " +
                 (inertia ? "flow" : "effort") + " follows " +
                 (list.empty() ? "the inputs" : list) + "; its " +
                 (inertia ? "momentum" : "displacement") + " is the output '" + stored + "'";
    es.configuration_dependent = configuration;
    if (configuration) {
      es.message += std::string("; the tie passes through state-modulated elements, so the ") +
                    (inertia ? "inertia" : "compliance") +
                    " it adds depends on the configuration: the tied state derivatives solve "
                    "M(x) ẋ = r(x, u), derived symbolically and exact at every state";
    }
    if (field && algebraic_names_.count(stored) != 0) {
      es.message = what + " is in derivative causality with a non-quadratic energy: its " +
                   (inertia ? "momentum" : "displacement") +
                   " is the algebraic variable and output '" + stored + "'";
      sys_.eliminated_.push_back(std::move(es));
      sys_.outputs_.push_back({stored, OutputRequest::Kind::kExpression, {}, Expr::symbol(stored)});
      continue;
    }
    if (field) {
      es.message += "; the field's matrix is inverted in blocks";
      sys_.eliminated_.push_back(std::move(es));
      sys_.outputs_.push_back(
          {stored, OutputRequest::Kind::kExpression, {}, field_eliminated_.at(b)});
      continue;
    }
    if (el.law.form != ConstitutiveLaw::Form::kLinear) {
      es.message = "storage " + g_.describe_element(ds.element) +
                   " is in derivative causality with a nonlinear law: its " +
                   (inertia ? "momentum" : "displacement") +
                   " is the algebraic variable and output '" + stored + "'";
      sys_.eliminated_.push_back(std::move(es));
      sys_.outputs_.push_back({stored, OutputRequest::Kind::kExpression, {}, Expr::symbol(stored)});
      continue;
    }
    sys_.eliminated_.push_back(std::move(es));
    // I: p = I · (s f);  C: q = C e.
    const double s = inertia ? into(b, ds.element) : 1.0;
    sys_.outputs_.push_back(
        {stored, OutputRequest::Kind::kExpression, {}, s * el.law.expression * symbol(v)});
  }
}

void Deriver::build_outputs() {
  if (sys_.outputs_.empty()) return;
  const auto nm = static_cast<std::uint32_t>(n_ + m_);
  std::unordered_map<std::string, std::uint32_t> state_index;
  for (std::uint32_t i = 0; i < n_; ++i) state_index.emplace(sys_.states_[i].name, i);
  auto fail = [](const OutputRequest& r, const std::string& why) -> ModelError {
    return ModelError({{Severity::kError, "output '" + r.name + "': " + why, r.location, {}}});
  };
  // "no state ..., and why": a storage element in derivative causality has none of its own.
  // The element a state name p_X / q_X speaks of (X), or the name itself.
  auto element_of = [](const std::string& state) {
    const bool named = state.size() > 2 && (state[0] == 'p' || state[0] == 'q') && state[1] == '_';
    return named ? state.substr(2) : state;
  };
  auto no_state = [&](const std::string& state) {
    std::string why = "no state is called '" + state + "'";
    if (auto e = g_.find_element(element_of(state)); e && is_storage(g_.element(*e).kind)) {
      why = "storage " + g_.describe_element(*e) +
            " is in derivative causality, so it has no state and no der() of its own; ask for "
            "its effort or flow, or for the state it is tied to";
    }
    return why;
  };
  auto bond_of = [&](const OutputRequest& r) -> BondId {
    if (auto b = g_.find_bond(r.target)) return *b;
    if (auto e = g_.find_element(r.target)) {
      const auto bonds = g_.bonds_of(*e);
      if (bonds.size() == 1) return bonds[0];
      throw fail(r, "element " + g_.describe_element(*e) + " has " + std::to_string(bonds.size()) +
                        " bonds: name one of its bonds instead");
    }
    throw fail(r, "no bond or element is called '" + r.target + "'");
  };
  auto state_named = [&](const OutputRequest& r) -> std::uint32_t {
    auto it = state_index.find(r.target);
    if (it != state_index.end()) return it->second;
    if (auto e = g_.find_element(r.target); e && state_of_element_[*e] != kInvalidId) {
      return state_of_element_[*e];
    }
    throw fail(r, no_state(r.target));
  };
  // der_<state> of uncoupled states is not in the program: it is the state derivative itself.
  auto resolve_der = [&](const Expr& e) {
    return e.substitute([&](const std::string& name) -> std::optional<Expr> {
      if (name.rfind("der_", 0) != 0) return std::nullopt;
      auto it = state_index.find(name.substr(4));
      if (it == state_index.end() || coupled_[it->second]) return std::nullopt;
      return sys_.state_derivatives_[it->second];
    });
  };

  for (const OutputRequest& r : sys_.outputs_) {
    Expr value;
    switch (r.kind) {
      case OutputRequest::Kind::kEffort: value = symbol(effort(bond_of(r))); break;
      case OutputRequest::Kind::kFlow: value = symbol(flow(bond_of(r))); break;
      case OutputRequest::Kind::kState: value = symbol(state_symbol(state_named(r))); break;
      case OutputRequest::Kind::kStateDerivative:
        value = sys_.state_derivatives_[state_named(r)];
        break;
      case OutputRequest::Kind::kExpression: value = resolve_der(r.expression); break;
    }
    // der() of a storage element without a state is left over from resolve_der: no value.
    for (const std::string& sym : value.symbols()) {
      if (sym.rfind("der_", 0) != 0 || state_index.count(sym.substr(4)) != 0 ||
          input_index_.count(sym.substr(4)) != 0)
        continue;
      const std::string state = sym.substr(4);  // p_X or q_X: der(X) as the model writes it
      throw fail(r, "der(" + element_of(state) + "): " + no_state(state));
    }
    sys_.output_values_.push_back(value);
    if (!lti_) continue;
    // Linear row of the output: every symbol's coefficient must be constant.
    bool linear = true;
    std::map<std::string, Expr, std::less<>> zero;
    for (const std::string& sym : value.symbols()) {
      if (param_values_.count(sym) != 0) continue;
      if (sym == "t") {
        linear = false;
        continue;
      }
      zero.emplace(sym, Expr(0.0));
      const Expr c = value.derivative(sym);
      if (depends_on_signals(c)) {
        linear = false;
        continue;
      }
      const double cv = c.evaluate(param_values_);
      if (auto st = state_index.find(sym); st != state_index.end()) {
        rows_.add_leaf(st->second, cv);
      } else if (auto in = input_index_.find(sym); in != input_index_.end()) {
        rows_.add_leaf(static_cast<std::uint32_t>(n_) + in->second, cv);
      } else if (sym.rfind("der_", 0) == 0 && input_index_.count(sym.substr(4)) != 0) {
        rows_.add_leaf(nm + static_cast<std::uint32_t>(n_) + input_index_.at(sym.substr(4)), cv);
      } else if (sym.rfind("der_", 0) == 0 && state_index.count(sym.substr(4)) != 0) {
        rows_.add(xdot_rows_[state_index.at(sym.substr(4))], cv);
      } else if ((sym.rfind("e_", 0) == 0 || sym.rfind("f_", 0) == 0) &&
                 g_.find_bond(sym.substr(2))) {
        const BondId b = *g_.find_bond(sym.substr(2));
        rows_.add(row_[sym[0] == 'e' ? effort(b) : flow(b)], cv);
      } else {
        throw fail(r, "unknown name '" + sym + "'");
      }
    }
    // An affine offset (a constant added to the output) is not part of y = C x + D u either.
    if (linear && value.substitute(zero).evaluate(param_values_) != 0.0) linear = false;
    const detail::Row raw = rows_.commit();
    // Replace ẋ leaves by the solved state derivatives.
    for (const detail::RowEntry& en : rows_.entries(raw)) {
      if (en.leaf >= nm && en.leaf < nm + n_) {
        rows_.add(xdot_rows_[en.leaf - nm], en.value);
      } else {
        rows_.add_leaf(en.leaf, en.value);
      }
    }
    output_rows_.push_back(rows_.commit());
    if (!linear) nonlinear_outputs_.push_back(r.name);
  }
}

void Deriver::build_linear_model() {
  LinearModel& lm = sys_.linear_.emplace();
  const auto n = static_cast<Eigen::Index>(n_);
  const auto m = static_cast<Eigen::Index>(m_);
  const auto nm = static_cast<std::uint32_t>(n_ + m_);
  // Rows are sorted by leaf, so a row's x, u and u̇ parts are consecutive runs of it, already in
  // column order: each matrix is written in compressed row-major form directly, with no triplets
  // to sort and no transposed copy.
  using Sparse = Eigen::SparseMatrix<double, Eigen::RowMajor>;
  auto fill = [&](const std::vector<detail::Row>& rows, std::uint32_t first, Eigen::Index cols,
                  Sparse& mat) {
    const auto last = first + static_cast<std::uint32_t>(cols);
    auto in_block = [&](const detail::RowEntry& en) { return en.leaf >= first && en.leaf < last; };
    Eigen::Index nonzeros = 0;
    for (const detail::Row& r : rows) {
      for (const detail::RowEntry& en : rows_.entries(r)) {
        assert((en.leaf < nm || en.leaf >= nm + n_) &&
               "state derivatives were eliminated from the rows");
        nonzeros += in_block(en) ? 1 : 0;
      }
    }
    mat.resize(static_cast<Eigen::Index>(rows.size()), cols);
    mat.resizeNonZeros(nonzeros);
    Eigen::Index k = 0;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      mat.outerIndexPtr()[i] = static_cast<Sparse::StorageIndex>(k);
      for (const detail::RowEntry& en : rows_.entries(rows[i])) {
        if (!in_block(en)) continue;
        mat.innerIndexPtr()[k] = static_cast<Sparse::StorageIndex>(en.leaf - first);
        mat.valuePtr()[k] = en.value;
        ++k;
      }
    }
    mat.outerIndexPtr()[rows.size()] = static_cast<Sparse::StorageIndex>(k);
  };
  const auto rates = nm + static_cast<std::uint32_t>(n_);  // leaves of u̇ follow those of ẋ
  fill(xdot_rows_, 0, n, lm.A_sparse);
  fill(xdot_rows_, static_cast<std::uint32_t>(n_), m, lm.B_sparse);
  fill(xdot_rows_, rates, m, lm.F_sparse);
  fill(output_rows_, 0, n, lm.C_sparse);
  fill(output_rows_, static_cast<std::uint32_t>(n_), m, lm.D_sparse);
  fill(output_rows_, rates, m, lm.G_sparse);
  if (n_ <= o_.dense_limit) {
    lm.A = Eigen::MatrixXd(lm.A_sparse);
    lm.B = Eigen::MatrixXd(lm.B_sparse);
    lm.F = Eigen::MatrixXd(lm.F_sparse);
    lm.C = Eigen::MatrixXd(lm.C_sparse);
    lm.D = Eigen::MatrixXd(lm.D_sparse);
    lm.G = Eigen::MatrixXd(lm.G_sparse);
  }
  lm.nonlinear_outputs = nonlinear_outputs_;
}

void Deriver::build_explicit() {
  // Over one denominator with like terms collected, where that is smaller: two rigidly joined
  // inertias give J1*T/(J2 + J1), not T - J2*T/(J2 + J1).
  // Smaller as written: every occurrence counted, as a reader sees them (the quarter car's
  // kt*q_kt - ks*q_ks - cs*(p_mu/mu - p_ms/ms) stays; over mu*ms it would be longer).
  const auto written_size = [](const Expr& e) {
    std::size_t size = 0;
    std::vector<const Expr*> todo{&e};
    while (!todo.empty() && size < 10000) {
      const Expr* x = todo.back();
      todo.pop_back();
      ++size;
      for (const Expr& op : x->operands()) todo.push_back(&op);
    }
    return size;
  };
  const auto simplest = [&](const Expr& e) {
    const Expr plain = expand(e);
    if (written_size(plain) > 200) return plain;  // a large expression is left as it is
    const Expr joined = together(plain);
    return written_size(joined) < written_size(plain) ? joined : plain;
  };
  for (const Expr& f : sys_.state_derivatives_) sys_.explicit_f_.push_back(simplest(f));
  for (const Expr& y : sys_.output_values_) sys_.explicit_g_.push_back(simplest(y));
  for (std::size_t k = 0; k < sys_.algebraic_.size(); ++k) {
    sys_.algebraic_[k].residual =
        expand(sys_.generals_[static_cast<std::size_t>(sys_.residual_generals_[k])].expression);
  }
  sys_.has_explicit_ = true;
  if (!lti_) return;
  // Each equation differentiated by the names it reads only (a chain's reads two or three of
  // its hundreds of states): the derivative by any other name is the number 0.
  for (const Expr& f : sys_.explicit_f_) {
    std::vector<Expr> a_row, b_row;
    const std::set<std::string> reads = f.symbols();
    auto by = [&](const std::string& name) {
      return reads.count(name) != 0 ? f.derivative(name) : Expr(0.0);
    };
    for (const StateVariable& st : sys_.states_) a_row.push_back(by(st.name));
    for (const InputVariable& in : sys_.inputs_) b_row.push_back(by(in.name));
    sys_.sym_a_.push_back(std::move(a_row));
    sys_.sym_b_.push_back(std::move(b_row));
  }
}

void Deriver::build_energy() {
  using Kind = detail::EquationData::PowerTerm::Kind;
  std::size_t one_ports = 0;
  for (const Element& el : g_.elements()) one_ports += is_one_port(el.kind) ? 1 : 0;
  sys_.power_terms_.reserve(one_ports);
  for (ElementId e = 0; e < g_.num_elements(); ++e) {
    const Element& el = g_.element(e);
    if (is_field(el.kind)) {
      for (BondId b : g_.bonds_of(e)) {
        sys_.power_terms_.push_back(
            {el.kind == ElementKind::kRField ? Kind::kDissipated : Kind::kStorage,
             static_cast<std::int8_t>(into(b, e)), b});
      }
      continue;
    }
    if (!is_one_port(el.kind)) continue;
    const BondId b = g_.bonds_of(e)[0];
    if (is_source(el.kind)) {
      sys_.power_terms_.push_back(
          {Kind::kSupplied, static_cast<std::int8_t>(g_.bond(b).tail == e ? 1 : -1), b});
    } else {
      sys_.power_terms_.push_back({el.kind == ElementKind::kR ? Kind::kDissipated : Kind::kStorage,
                                   static_cast<std::int8_t>(into(b, e)), b});
    }
  }
}

EquationSystem derive_equations(const BondGraph& graph, const CausalityResult& causality,
                                const DerivationOptions& options) {
  if (causality.has_conflicts()) {
    std::vector<Diagnostic> errors;
    for (Diagnostic& d : causality.diagnostics(graph)) {
      if (d.severity == Severity::kError) errors.push_back(std::move(d));
    }
    throw ModelError(std::move(errors));
  }
  return Deriver(graph, causality, options).run();
}

}  // namespace bondgraph
