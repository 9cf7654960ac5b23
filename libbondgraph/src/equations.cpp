#include "bondgraph/equations.hpp"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <set>
#include <unordered_set>

#include <Eigen/LU>
#include <boost/graph/compressed_sparse_row_graph.hpp>
#include <boost/graph/strong_components.hpp>

#include "linear_rows.hpp"
#include "symbolic_solve.hpp"

namespace bondgraph {

std::unordered_map<std::string, double> EquationSystem::parameter_values() const {
  std::unordered_map<std::string, double> v;
  for (const Parameter& p : parameters_) v.emplace(p.name, p.value);
  return v;
}

const LinearModel& EquationSystem::linear() const {
  if (!linear_) throw Error("the model is not linear with constant coefficients");
  return *linear_;
}

namespace {

// 20-point Gauss–Legendre nodes and weights on [−1, 1] (half of them; the rule is symmetric).
constexpr std::array<double, 10> kGaussNodes = {
    0.0765265211334973, 0.2277858511416451, 0.3737060887154195, 0.5108670019508271,
    0.6360536807265150, 0.7463319064601508, 0.8391169718222188, 0.9122344282513259,
    0.9639719272779138, 0.9931285991850949};
constexpr std::array<double, 10> kGaussWeights = {
    0.1527533871307258, 0.1491729864726037, 0.1420961093183820, 0.1316886384491766,
    0.1181945319615184, 0.1019301198172404, 0.0832767415767048, 0.0626720483341091,
    0.0406014298003869, 0.0176140071391521};

}  // namespace

std::unordered_map<std::string, double> EquationSystem::evaluate_all(const Eigen::VectorXd& x,
                                                                     const Eigen::VectorXd& u,
                                                                     double t) const {
  if (static_cast<std::size_t>(x.size()) != states_.size() ||
      static_cast<std::size_t>(u.size()) != inputs_.size()) {
    throw Error("evaluate: expected " + std::to_string(states_.size()) + " states and " +
                std::to_string(inputs_.size()) + " inputs, got " + std::to_string(x.size()) +
                " and " + std::to_string(u.size()));
  }
  std::unordered_map<std::string, double> v = parameter_values();
  v["t"] = t;
  for (std::size_t i = 0; i < states_.size(); ++i) v[states_[i].name] = x[static_cast<Eigen::Index>(i)];
  for (std::size_t j = 0; j < inputs_.size(); ++j) {
    v[inputs_[j].name] = u[static_cast<Eigen::Index>(j)];
    v["der_" + inputs_[j].name] = 0.0;  // inputs held constant in this reference evaluation
  }
  for (const Assignment& a : program_) v[a.name] = a.value.evaluate(v);
  return v;
}

void EquationSystem::evaluate(const Eigen::VectorXd& x, const Eigen::VectorXd& u, double t,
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

double EquationSystem::stored_energy(const Eigen::VectorXd& x) const {
  const auto params = parameter_values();
  double h = 0.0;
  for (std::size_t i = 0; i < states_.size(); ++i) {
    const double xi = x[static_cast<Eigen::Index>(i)];
    const StorageLaw& s = storage_laws_[i];
    if (s.law.form == ConstitutiveLaw::Form::kLinear) {
      h += 0.5 * xi * xi / s.law.expression.evaluate(params);
      continue;
    }
    // H = ∫₀ˣ φ(ξ) dξ by Gauss–Legendre on [0, x].
    auto phi = [&](double xi_value) {
      return s.law.expression.evaluate([&](const std::string& name) {
        if (name == s.port_variable) return xi_value;
        auto it = params.find(name);
        if (it == params.end()) throw EvaluationError("unknown symbol '" + name + "'");
        return it->second;
      });
    };
    const double half = 0.5 * xi;
    double sum = 0.0;
    for (std::size_t k = 0; k < kGaussNodes.size(); ++k) {
      sum += kGaussWeights[k] * (phi(half * (1.0 + kGaussNodes[k])) + phi(half * (1.0 - kGaussNodes[k])));
    }
    h += half * sum;
  }
  return h;
}

// Builds an EquationSystem; one use.
class Deriver {
 public:
  Deriver(const BondGraph& g, const CausalityResult& c, const DerivationOptions& o)
      : g_(g), c_(c), o_(o) {}

  EquationSystem run();

 private:
  // Index spaces: bond variables v = 2b (effort) and 2b + 1 (flow); leaves for linear rows are
  // x (n) | u (m) | ẋ (n) | u̇ (m).
  static std::uint32_t effort(BondId b) { return 2 * b; }
  static std::uint32_t flow(BondId b) { return 2 * b + 1; }

  // The definition of one bond variable.
  struct Definition {
    ElementId by = kInvalidId;                          // the element that computes it
    std::vector<std::pair<std::uint32_t, Expr>> vars;   // Σ coefficient · bond variable
    std::vector<std::pair<std::uint32_t, Expr>> leaves; // Σ coefficient · leaf
    // value = factor · d/dt (bond variable `derivative_of`), for storage in derivative causality
    std::uint32_t derivative_of = kInvalidId;
    Expr factor;
    // A nonlinear law: value = general, an expression over symbols; its bond-variable
    // dependencies are listed in `vars` with empty coefficients.
    std::optional<Expr> general;
    bool defined = false;
  };

  std::string var_name(std::uint32_t v) const {
    return (v % 2 == 0 ? "e_" : "f_") + g_.bond(v / 2).name;
  }
  Expr var_symbol(std::uint32_t v) const { return Expr::symbol(var_name(v)); }

  // +1 when the bond points into `e` (storage, R, junction, TF p1) ...
  int into(BondId b, ElementId e) const { return g_.bond(b).head == e ? 1 : -1; }

  Definition& define(std::uint32_t v, ElementId by) {
    Definition& d = defs_[v];
    assert(!d.defined && "each bond variable has exactly one defining element");
    d.defined = true;
    d.by = by;
    return d;
  }

  Expr coefficient_of(const Element& e) const { return e.law.expression; }
  bool depends_on_signals(const Expr& e) const {
    for (const std::string& s : e.symbols()) {
      if (param_values_.count(s) == 0) return true;
    }
    return false;
  }

  void collect_states_and_inputs();
  void define_all();
  void define_element(ElementId e);
  void order_and_solve();
  void build_linear_model();
  void build_outputs();
  void build_explicit();
  void build_energy();
  [[noreturn]] void unsupported(const std::string& what, ElementId e) const;

  const BondGraph& g_;
  const CausalityResult& c_;
  const DerivationOptions& o_;
  EquationSystem sys_;
  std::unordered_map<std::string, double> param_values_;
  std::vector<Definition> defs_;
  std::vector<std::uint32_t> state_of_element_;  // kInvalidId if none
  std::unordered_map<std::string, std::uint32_t> input_index_;
  std::vector<std::uint32_t> input_of_source_;
  bool lti_ = true;        // linear with constant coefficients so far
  bool symbolic_ = false;  // build symbolic forms
  std::size_t n_ = 0, m_ = 0;
  detail::RowStore rows_;                  // numeric rows of bond variables over leaves (LTI only)
  std::vector<detail::Row> xdot_rows_;     // per state, over x | u | u̇ once solved
  std::vector<std::uint32_t> order_;       // bond variables in evaluation order
  std::unordered_map<std::string, Expr> expansion_;  // symbolic values (small models)
  std::vector<detail::Row> order_rows_;    // per bond variable (LTI only)
  std::vector<bool> has_row_;
  std::vector<detail::Row> output_rows_;   // per output, over x | u | u̇ (LTI only)
  std::vector<std::string> nonlinear_outputs_;
};

void Deriver::unsupported(const std::string& what, ElementId e) const {
  const Element& el = g_.element(e);
  std::string where = el.location.to_string();
  throw Error((where.empty() ? "" : where + ": ") + "error: " + g_.describe_element(e) + ": " + what);
}

void Deriver::collect_states_and_inputs() {
  for (const Parameter& p : g_.parameters()) {
    sys_.parameters_.push_back(p);
    param_values_.emplace(p.name, p.value);
  }
  state_of_element_.assign(g_.num_elements(), kInvalidId);
  for (ElementId e : c_.integral_storage) {
    const Element& el = g_.element(e);
    state_of_element_[e] = static_cast<std::uint32_t>(sys_.states_.size());
    sys_.states_.push_back({(el.kind == ElementKind::kI ? "p_" : "q_") + el.name, e, g_.bonds_of(e)[0]});
    sys_.storage_laws_.push_back({el.law, std::string(port_variable(el.kind, el.law.form))});
  }
  input_of_source_.assign(g_.num_elements(), kInvalidId);
  auto add_input = [this](const std::string& name, ElementId e, Expr signal) {
    auto [it, fresh] = input_index_.emplace(name, static_cast<std::uint32_t>(sys_.inputs_.size()));
    if (fresh) sys_.inputs_.push_back({name, e, std::move(signal)});
    return it->second;
  };
  for (ElementId e = 0; e < g_.num_elements(); ++e) {
    const Element& el = g_.element(e);
    if (is_source(el.kind)) input_of_source_[e] = add_input(el.name, e, el.parameter);
  }
  for (ElementId e = 0; e < g_.num_elements(); ++e) {
    const Element& el = g_.element(e);
    if (el.kind != ElementKind::kMTF && el.kind != ElementKind::kMGY) continue;
    for (const std::string& s : el.parameter.symbols()) {
      if (param_values_.count(s) == 0 && s != "t") add_input(s, e, Expr::symbol(s));
    }
  }
  n_ = sys_.states_.size();
  m_ = sys_.inputs_.size();
}

void Deriver::define_element(ElementId e) {
  const Element& el = g_.element(e);
  const auto bonds = g_.bonds_of(e);
  using F = ConstitutiveLaw::Form;
  switch (el.kind) {
    case ElementKind::kSe:
    case ElementKind::kMSe: {
      const BondId b = bonds[0];
      define(effort(b), e).leaves.emplace_back(n_ + input_of_source_[e], Expr(1.0));
      return;
    }
    case ElementKind::kSf:
    case ElementKind::kMSf: {
      const BondId b = bonds[0];
      const double s = g_.bond(b).tail == e ? 1.0 : -1.0;  // sources deliver power outwards
      define(flow(b), e).leaves.emplace_back(n_ + input_of_source_[e], Expr(s));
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
      Definition& d = define(out, e);
      const double port_sign = out == flow(b) ? s : 1.0;  // port flow = s · bond flow
      if (state != kInvalidId) {
        if (el.law.form == F::kLinear) {
          d.leaves.emplace_back(state, port_sign / coefficient_of(el));
        } else {
          const Expr phi = el.law.expression.substitute(
              {{std::string(port_variable(el.kind, el.law.form)), Expr::symbol(sys_.states_[state].name)}});
          d.general = port_sign * phi;
          lti_ = false;
        }
        return;
      }
      if (el.law.form != F::kLinear) {
        unsupported("derivative causality on a nonlinear storage element needs a DAE solver; "
                    "this version eliminates linear storage only",
                    e);
      }
      // I: p = I·(s f), e = ṗ = I s ḟ.  C: q = C e, s f = q̇ = C ė, f = s C ė.
      d.derivative_of = inertia ? flow(b) : effort(b);
      d.factor = s * coefficient_of(el);
      return;
    }
    case ElementKind::kR: {
      const BondId b = bonds[0];
      const double s = into(b, e);
      const bool resistance = c_.effort_setter[b] == e;
      if (el.law.form == F::kLinear) {
        if (resistance) {
          define(effort(b), e).vars.emplace_back(flow(b), s * coefficient_of(el));
        } else {
          const double r = coefficient_of(el).evaluate(param_values_);
          if (r == 0.0) unsupported("zero resistance in conductance causality (f = e/R)", e);
          define(flow(b), e).vars.emplace_back(effort(b), s / coefficient_of(el));
        }
        return;
      }
      const bool explicit_form = (el.law.form == F::kEffortOf) == resistance;
      if (!explicit_form) {
        unsupported(std::string("its law gives the ") + (resistance ? "flow" : "effort") +
                        " but causality needs the " + (resistance ? "effort" : "flow") +
                        ": inverting a nonlinear law needs an implicit solver, which this version "
                        "does not have",
                    e);
      }
      lti_ = false;
      const std::string var(port_variable(el.kind, el.law.form));
      if (resistance) {
        Definition& d = define(effort(b), e);
        d.general = el.law.expression.substitute({{var, s * var_symbol(flow(b))}});
        d.vars.emplace_back(flow(b), Expr());
      } else {
        Definition& d = define(flow(b), e);
        d.general = s * el.law.expression.substitute({{var, var_symbol(effort(b))}});
        d.vars.emplace_back(effort(b), Expr());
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
      Definition& sum_def = define(zero ? flow(strong) : effort(strong), e);
      for (BondId b : bonds) {
        if (b == strong) continue;
        if (zero) {
          define(effort(b), e).vars.emplace_back(effort(strong), Expr(1.0));
          sum_def.vars.emplace_back(flow(b), Expr(-sk * into(b, e)));
        } else {
          define(flow(b), e).vars.emplace_back(flow(strong), Expr(1.0));
          sum_def.vars.emplace_back(effort(b), Expr(-sk * into(b, e)));
        }
      }
      return;
    }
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
      if (is_transformer(el.kind)) {
        if (c_.effort_setter[b1] != e) {  // effort enters on p1
          define(effort(b2), e).vars.emplace_back(effort(b1), 1.0 / m);
          define(flow(b1), e).vars.emplace_back(flow(b2), s1 * s2 / m);
        } else {
          define(effort(b1), e).vars.emplace_back(effort(b2), m);
          define(flow(b2), e).vars.emplace_back(flow(b1), s1 * s2 * m);
        }
      } else if (c_.effort_setter[b1] == e) {  // the gyrator sets both efforts
        define(effort(b1), e).vars.emplace_back(flow(b2), s2 * m);
        define(effort(b2), e).vars.emplace_back(flow(b1), s1 * m);
      } else {
        define(flow(b1), e).vars.emplace_back(effort(b2), s1 / m);
        define(flow(b2), e).vars.emplace_back(effort(b1), s2 / m);
      }
      return;
    }
  }
}

void Deriver::define_all() {
  defs_.assign(2 * g_.num_bonds(), {});
  for (ElementId e = 0; e < g_.num_elements(); ++e) define_element(e);
  for (std::uint32_t v = 0; v < defs_.size(); ++v) {
    assert(defs_[v].defined && "causality leaves no bond variable undefined");
  }
}


namespace {

// Topological order of the strongly connected components of the dependency graph
// (edges dependency → dependent). Returns the components, each a list of bond variables.
std::vector<std::vector<std::uint32_t>> ordered_components(
    std::size_t n, const std::vector<std::pair<std::uint32_t, std::uint32_t>>& edges) {
  using Graph = boost::compressed_sparse_row_graph<boost::directedS>;
  Graph graph(boost::edges_are_unsorted_multi_pass, edges.begin(), edges.end(), n);
  std::vector<std::uint32_t> component(n);
  const std::size_t count = boost::strong_components(
      graph, boost::make_iterator_property_map(component.begin(), boost::get(boost::vertex_index, graph)));
  // Kahn's algorithm on the condensation.
  std::vector<std::uint32_t> indegree(count, 0);
  std::vector<std::vector<std::uint32_t>> successors(count);
  for (const auto& [from, to] : edges) {
    if (component[from] == component[to]) continue;
    successors[component[from]].push_back(component[to]);
    ++indegree[component[to]];
  }
  std::vector<std::vector<std::uint32_t>> members(count);
  for (std::uint32_t v = 0; v < n; ++v) members[component[v]].push_back(v);
  std::vector<std::uint32_t> ready;
  for (std::uint32_t c = 0; c < count; ++c) {
    if (indegree[c] == 0) ready.push_back(c);
  }
  std::vector<std::vector<std::uint32_t>> out;
  out.reserve(count);
  while (!ready.empty()) {
    const std::uint32_t c = ready.back();
    ready.pop_back();
    out.push_back(std::move(members[c]));
    for (std::uint32_t s : successors[c]) {
      if (--indegree[s] == 0) ready.push_back(s);
    }
  }
  assert(out.size() == count);
  return out;
}

}  // namespace

EquationSystem Deriver::run() {
  collect_states_and_inputs();
  sys_.outputs_ = o_.outputs;
  symbolic_ = g_.num_bonds() <= o_.symbolic_limit;
  define_all();
  order_and_solve();
  build_outputs();
  if (lti_) build_linear_model();
  if (symbolic_) build_explicit();
  build_energy();
  return std::move(sys_);
}

void Deriver::order_and_solve() {
  const std::size_t nv = defs_.size();
  const std::uint32_t leaves = static_cast<std::uint32_t>(2 * (n_ + m_));
  auto leaf_symbol = [this](std::uint32_t leaf) {
    if (leaf < n_) return Expr::symbol(sys_.states_[leaf].name);
    if (leaf < n_ + m_) return Expr::symbol(sys_.inputs_[leaf - n_].name);
    if (leaf < 2 * n_ + m_) return Expr::symbol("der_" + sys_.states_[leaf - n_ - m_].name);
    return Expr::symbol("der_" + sys_.inputs_[leaf - 2 * n_ - m_].name);
  };
  std::vector<std::pair<std::uint32_t, std::uint32_t>> edges;
  edges.reserve(2 * nv);
  for (std::uint32_t v = 0; v < nv; ++v) {
    for (const auto& [dep, coefficient] : defs_[v].vars) edges.emplace_back(dep, v);
    if (defs_[v].derivative_of != kInvalidId) edges.emplace_back(defs_[v].derivative_of, v);
  }
  const auto components = ordered_components(nv, edges);

  rows_ = detail::RowStore(leaves);
  std::vector<detail::Row> row(nv);
  std::vector<bool> has_row(nv, false);
  auto num = [this](const Expr& c) { return c.is_number() ? c.value() : c.evaluate(param_values_); };
  auto expansion_of = [this](std::uint32_t v) -> const Expr& { return expansion_.at(var_name(v)); };
  auto substitute_expansions = [this](const Expr& e) {
    return e.substitute([this](const std::string& name) -> std::optional<Expr> {
      auto it = expansion_.find(name);
      if (it == expansion_.end()) return std::nullopt;
      return it->second;
    });
  };
  // d/dt of an expression over states and inputs, as an expression over der_ symbols.
  auto time_derivative = [&](const Expr& e) {
    std::vector<Expr> terms;
    for (std::uint32_t leaf = 0; leaf < n_ + m_; ++leaf) {
      const Expr s = leaf_symbol(leaf);
      if (!e.depends_on(s.name())) continue;
      terms.push_back(e.derivative(s.name()) * leaf_symbol(leaf + static_cast<std::uint32_t>(n_ + m_)));
    }
    return sum(std::move(terms));
  };

  sys_.program_.reserve(nv);
  order_.reserve(nv);
  for (const auto& comp : components) {
    const std::uint32_t v0 = comp.front();
    const bool self_loop = std::any_of(defs_[v0].vars.begin(), defs_[v0].vars.end(),
                                       [v0](const auto& t) { return t.first == v0; });
    if (comp.size() == 1 && !self_loop) {
      const Definition& d = defs_[v0];
      Expr value;
      if (d.derivative_of != kInvalidId) {
        if (lti_) {
          for (const detail::RowEntry& en : rows_.entries(row[d.derivative_of])) {
            if (en.leaf >= n_ + m_) {
              unsupported("derivative causality whose flow or effort depends on another "
                          "derivative-causality element (index above 1) is not supported",
                          d.by);
            }
            rows_.add_leaf(en.leaf + static_cast<std::uint32_t>(n_ + m_), num(d.factor) * en.value);
          }
          row[v0] = rows_.commit();
          has_row[v0] = true;
        }
        if (symbolic_) {
          value = d.factor * time_derivative(expansion_of(d.derivative_of));
        } else {
          std::vector<Expr> terms;  // LTI is guaranteed here: nonlinear storage was rejected
          for (const detail::RowEntry& en : rows_.entries(row[v0])) terms.push_back(en.value * leaf_symbol(en.leaf));
          value = sum(std::move(terms));
        }
        if (symbolic_) expansion_.emplace(var_name(v0), value);
      } else {
        std::vector<Expr> terms;
        if (d.general) {
          terms.push_back(*d.general);
        } else {
          for (const auto& [dep, c] : d.vars) terms.push_back(c * var_symbol(dep));
        }
        for (const auto& [leaf, c] : d.leaves) terms.push_back(c * leaf_symbol(leaf));
        value = sum(std::move(terms));
        if (lti_) {
          for (const auto& [dep, c] : d.vars) rows_.add(row[dep], num(c));
          for (const auto& [leaf, c] : d.leaves) rows_.add_leaf(leaf, num(c));
          row[v0] = rows_.commit();
          has_row[v0] = true;
        }
        if (symbolic_) expansion_.emplace(var_name(v0), substitute_expansions(value));
      }
      sys_.program_.push_back({var_name(v0), value});
      order_.push_back(v0);
      continue;
    }

    // An algebraic loop: the members depend on each other. Linear loops are solved exactly.
    std::unordered_map<std::uint32_t, std::size_t> index;
    for (std::size_t k = 0; k < comp.size(); ++k) index.emplace(comp[k], k);
    std::vector<std::string> unknowns;
    for (std::uint32_t v : comp) {
      const Definition& d = defs_[v];
      if (d.general || d.derivative_of != kInvalidId) {
        unsupported("it takes part in a nonlinear algebraic loop (" + var_name(v) +
                        "); this version solves linear loops only",
                    d.by);
      }
      unknowns.push_back(var_name(v));
    }
    const std::size_t k = comp.size();
    // v = M v + r, with r over variables outside the loop and leaves.
    std::vector<std::vector<Expr>> a(k, std::vector<Expr>(k, Expr(0.0)));
    std::vector<Expr> r(k, Expr(0.0));
    for (std::size_t i = 0; i < k; ++i) {
      a[i][i] = 1.0;
      std::vector<Expr> rhs;
      for (const auto& [dep, c] : defs_[comp[i]].vars) {
        auto it = index.find(dep);
        if (it != index.end()) {
          a[i][it->second] = a[i][it->second] - c;
        } else {
          rhs.push_back(c * var_symbol(dep));
        }
      }
      for (const auto& [leaf, c] : defs_[comp[i]].leaves) rhs.push_back(c * leaf_symbol(leaf));
      r[i] = sum(std::move(rhs));
    }
    std::vector<Expr> solution;
    bool symbolic_solution = symbolic_ && k <= 8;
    Eigen::MatrixXd inverse;
    if (lti_) {
      Eigen::MatrixXd an(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(k));
      for (std::size_t i = 0; i < k; ++i) {
        for (std::size_t j = 0; j < k; ++j) an(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = num(a[i][j]);
      }
      Eigen::FullPivLU<Eigen::MatrixXd> lu(an);
      if (!lu.isInvertible()) unsupported("it takes part in a singular algebraic loop", defs_[v0].by);
      inverse = lu.inverse();
    } else if (!symbolic_solution) {
      unsupported("it takes part in an algebraic loop with modulated coefficients in a model too "
                  "large to solve it symbolically",
                  defs_[v0].by);
    }
    if (symbolic_solution) {
      try {
        solution = detail::solve_linear(a, r);
      } catch (const Error&) {
        unsupported("it takes part in a singular algebraic loop", defs_[v0].by);
      }
    } else {
      for (std::size_t i = 0; i < k; ++i) {
        std::vector<Expr> terms;
        for (std::size_t j = 0; j < k; ++j) {
          terms.push_back(inverse(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) * r[j]);
        }
        solution.push_back(sum(std::move(terms)));
      }
    }
    if (lti_) {
      // Rows of the right-hand sides, then rows of the members.
      std::vector<detail::Row> rhs_rows(k);
      for (std::size_t i = 0; i < k; ++i) {
        for (const auto& [dep, c] : defs_[comp[i]].vars) {
          if (index.count(dep) == 0) rows_.add(row[dep], num(c));
        }
        for (const auto& [leaf, c] : defs_[comp[i]].leaves) rows_.add_leaf(leaf, num(c));
        rhs_rows[i] = rows_.commit();
      }
      for (std::size_t i = 0; i < k; ++i) {
        for (std::size_t j = 0; j < k; ++j) {
          rows_.add(rhs_rows[j], inverse(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)));
        }
        row[comp[i]] = rows_.commit();
        has_row[comp[i]] = true;
      }
    }
    for (std::size_t i = 0; i < k; ++i) {
      sys_.program_.push_back({unknowns[i], solution[i]});
      order_.push_back(comp[i]);
      if (symbolic_) expansion_.emplace(unknowns[i], substitute_expansions(solution[i]));
    }
    std::string names;
    for (const std::string& u : unknowns) names += (names.empty() ? "" : ", ") + u;
    sys_.loops_.push_back({unknowns, symbolic_solution,
                           "algebraic loop in " + names + " solved " +
                               (symbolic_solution ? "symbolically" : "numerically")});
  }

  // State derivatives: ṗ = e (port effort) for I, q̇ = s f (port flow) for C.
  std::vector<detail::Row> xrow(n_);
  for (std::size_t i = 0; i < n_; ++i) {
    const StateVariable& st = sys_.states_[i];
    const bool inertia = g_.element(st.element).kind == ElementKind::kI;
    const std::uint32_t v = inertia ? effort(st.bond) : flow(st.bond);
    const double s = inertia ? 1.0 : into(st.bond, st.element);
    sys_.state_derivatives_.push_back(s * var_symbol(v));
    if (lti_) {
      rows_.add(row[v], s);
      xrow[i] = rows_.commit();
    }
  }

  // Derivative causality: the state derivatives depend on each other, (I − E) ẋ = R.
  std::vector<bool> coupled(n_, false);
  bool any_coupling = false;
  if (lti_) {
    for (std::size_t i = 0; i < n_; ++i) {
      for (const detail::RowEntry& en : rows_.entries(xrow[i])) {
        if (en.leaf >= n_ + m_ && en.leaf < 2 * n_ + m_) {
          coupled[i] = coupled[en.leaf - n_ - m_] = true;
          any_coupling = true;
        }
      }
    }
  } else {
    for (const Definition& d : defs_) any_coupling = any_coupling || d.derivative_of != kInvalidId;
  }
  xdot_rows_ = xrow;
  std::vector<Expr> solved_der(n_);  // explicit ẋ for coupled states (symbolic or numeric)
  if (any_coupling) {
    std::vector<std::uint32_t> kset;
    if (lti_) {
      for (std::uint32_t i = 0; i < n_; ++i) {
        if (coupled[i]) kset.push_back(i);
      }
      const auto kk = static_cast<Eigen::Index>(kset.size());
      std::vector<Eigen::Index> pos(n_, -1);
      for (Eigen::Index a = 0; a < kk; ++a) pos[kset[static_cast<std::size_t>(a)]] = a;
      Eigen::MatrixXd ie = Eigen::MatrixXd::Identity(kk, kk);
      std::vector<detail::Row> rest(kset.size());
      for (Eigen::Index a = 0; a < kk; ++a) {
        for (const detail::RowEntry& en : rows_.entries(xrow[kset[static_cast<std::size_t>(a)]])) {
          if (en.leaf >= n_ + m_ && en.leaf < 2 * n_ + m_) {
            ie(a, pos[en.leaf - n_ - m_]) -= en.value;
          } else {
            rows_.add_leaf(en.leaf, en.value);
          }
        }
        rest[static_cast<std::size_t>(a)] = rows_.commit();
      }
      Eigen::FullPivLU<Eigen::MatrixXd> lu(ie);
      if (!lu.isInvertible()) {
        throw Error("error: the storage elements in derivative causality make the state equations "
                    "singular");
      }
      const Eigen::MatrixXd inv = lu.inverse();
      for (Eigen::Index a = 0; a < kk; ++a) {
        for (Eigen::Index b = 0; b < kk; ++b) rows_.add(rest[static_cast<std::size_t>(b)], inv(a, b));
        xdot_rows_[kset[static_cast<std::size_t>(a)]] = rows_.commit();
      }
    }
    if (symbolic_) {
      // The same solve with symbolic coefficients.
      std::vector<Expr> f(n_);
      std::vector<std::uint32_t> ks;
      for (std::uint32_t i = 0; i < n_; ++i) {
        f[i] = substitute_expansions(sys_.state_derivatives_[i]);
        for (std::uint32_t j = 0; j < n_; ++j) {
          if (f[i].depends_on("der_" + sys_.states_[j].name)) {
            if (std::find(ks.begin(), ks.end(), i) == ks.end()) ks.push_back(i);
            if (std::find(ks.begin(), ks.end(), j) == ks.end()) ks.push_back(j);
          }
        }
      }
      std::sort(ks.begin(), ks.end());
      std::vector<std::vector<Expr>> a(ks.size(), std::vector<Expr>(ks.size()));
      std::vector<Expr> b(ks.size());
      std::map<std::string, Expr, std::less<>> zero;
      for (std::uint32_t j : ks) zero.emplace("der_" + sys_.states_[j].name, Expr(0.0));
      for (std::size_t r = 0; r < ks.size(); ++r) {
        for (std::size_t c = 0; c < ks.size(); ++c) {
          const Expr dfdx = f[ks[r]].derivative("der_" + sys_.states_[ks[c]].name);
          a[r][c] = (r == c ? Expr(1.0) : Expr(0.0)) - dfdx;
        }
        b[r] = f[ks[r]].substitute(zero);
      }
      const std::vector<Expr> sol = detail::solve_linear(a, b);
      for (std::size_t r = 0; r < ks.size(); ++r) solved_der[ks[r]] = sol[r];
      std::vector<Assignment> head;
      for (std::size_t r = 0; r < ks.size(); ++r) {
        const std::string name = "der_" + sys_.states_[ks[r]].name;
        head.push_back({name, sol[r]});
        expansion_.emplace(name, sol[r]);
      }
      // Expansions made before the solve still mention der_ symbols: resolve them.
      for (auto& [name, value] : expansion_) value = substitute_expansions(value);
      sys_.program_.insert(sys_.program_.begin(), head.begin(), head.end());
    } else {
      std::vector<Assignment> head;
      for (std::uint32_t i = 0; i < n_; ++i) {
        if (!coupled[i]) continue;
        std::vector<Expr> terms;
        for (const detail::RowEntry& en : rows_.entries(xdot_rows_[i])) terms.push_back(en.value * leaf_symbol(en.leaf));
        head.push_back({"der_" + sys_.states_[i].name, sum(std::move(terms))});
      }
      sys_.program_.insert(sys_.program_.begin(), head.begin(), head.end());
    }
  }

  // Report each eliminated storage element and expose its momentum or charge as an output.
  for (const DerivativeStorage& ds : c_.derivative_storage) {
    const Element& el = g_.element(ds.element);
    const BondId b = g_.bonds_of(ds.element)[0];
    const bool inertia = el.kind == ElementKind::kI;
    const std::uint32_t v = inertia ? flow(b) : effort(b);
    EliminatedStorage es;
    es.element = ds.element;
    std::set<std::string> coupled_names;
    if (lti_) {
      for (const detail::RowEntry& en : rows_.entries(row[v])) {
        if (en.leaf < n_) coupled_names.insert(sys_.states_[en.leaf].name);
      }
    } else if (symbolic_) {
      for (const StateVariable& st : sys_.states_) {
        if (expansion_.at(var_name(v)).depends_on(st.name)) coupled_names.insert(st.name);
      }
    }
    es.coupled_states.assign(coupled_names.begin(), coupled_names.end());
    std::string list;
    for (const std::string& sname : es.coupled_states) list += (list.empty() ? "" : ", ") + sname;
    const std::string stored = (inertia ? "p_" : "q_") + el.name;
    es.message = "storage " + g_.describe_element(ds.element) +
                 " is in derivative causality and eliminated exactly: its " +
                 (inertia ? "flow" : "effort") + " follows " + (list.empty() ? "the inputs" : list) +
                 "; its " + (inertia ? "momentum" : "displacement") + " is the output '" + stored + "'";
    sys_.eliminated_.push_back(std::move(es));
    const double s = inertia ? into(b, ds.element) : 1.0;
    sys_.outputs_.push_back({stored, OutputRequest::Kind::kExpression, {},
                             s * el.law.expression * var_symbol(v)});
  }
  order_rows_ = std::move(row);
  has_row_ = std::move(has_row);
  (void)solved_der;
}

void Deriver::build_outputs() {
  const std::uint32_t nm = static_cast<std::uint32_t>(n_ + m_);
  std::unordered_map<std::string, std::uint32_t> state_index;
  for (std::uint32_t i = 0; i < n_; ++i) state_index.emplace(sys_.states_[i].name, i);
  auto fail = [](const OutputRequest& r, const std::string& why) -> Error {
    return Error("error: output '" + r.name + "': " + why);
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
    throw fail(r, "no state is called '" + r.target + "'");
  };
  // der_<state> of uncoupled states is not in the program: it is the state derivative itself.
  std::set<std::string> program_names;
  for (const Assignment& a : sys_.program_) {
    if (a.name.rfind("der_", 0) == 0) program_names.insert(a.name);
  }
  auto resolve_der = [&](const Expr& e) {
    return e.substitute([&](const std::string& name) -> std::optional<Expr> {
      if (name.rfind("der_", 0) != 0 || program_names.count(name) != 0) return std::nullopt;
      auto it = state_index.find(name.substr(4));
      if (it == state_index.end()) return std::nullopt;
      return sys_.state_derivatives_[it->second];
    });
  };

  for (const OutputRequest& r : sys_.outputs_) {
    Expr value;
    switch (r.kind) {
      case OutputRequest::Kind::kEffort: value = var_symbol(effort(bond_of(r))); break;
      case OutputRequest::Kind::kFlow: value = var_symbol(flow(bond_of(r))); break;
      case OutputRequest::Kind::kState: value = Expr::symbol(sys_.states_[state_named(r)].name); break;
      case OutputRequest::Kind::kStateDerivative:
        value = sys_.state_derivatives_[state_named(r)];
        break;
      case OutputRequest::Kind::kExpression: value = resolve_der(r.expression); break;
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
      } else if ((sym.rfind("e_", 0) == 0 || sym.rfind("f_", 0) == 0) && g_.find_bond(sym.substr(2))) {
        const BondId b = *g_.find_bond(sym.substr(2));
        rows_.add(order_rows_[sym[0] == 'e' ? effort(b) : flow(b)], cv);
      } else {
        throw fail(r, "unknown name '" + sym + "'");
      }
    }
    // An affine offset (a constant added to the output) is not part of y = C x + D u either.
    if (linear && value.substitute(zero).evaluate(param_values_) != 0.0) linear = false;
    detail::Row raw = rows_.commit();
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
  LinearModel lm;
  const auto n = static_cast<Eigen::Index>(n_);
  const auto m = static_cast<Eigen::Index>(m_);
  const auto p = static_cast<Eigen::Index>(sys_.outputs_.size());
  const std::uint32_t nm = static_cast<std::uint32_t>(n_ + m_);
  using Triplets = std::vector<Eigen::Triplet<double>>;
  auto split = [&](const std::vector<detail::Row>& rows, Triplets& x, Triplets& u, Triplets& du) {
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const auto r = static_cast<Eigen::Index>(i);
      for (const detail::RowEntry& en : rows_.entries(rows[i])) {
        if (en.leaf < n_) {
          x.emplace_back(r, en.leaf, en.value);
        } else if (en.leaf < nm) {
          u.emplace_back(r, en.leaf - n_, en.value);
        } else if (en.leaf >= nm + n_) {
          du.emplace_back(r, en.leaf - nm - n_, en.value);
        } else {
          assert(false && "state derivatives were eliminated from the rows");
        }
      }
    }
  };
  Triplets ta, tb, tf, tc, td, tg;
  split(xdot_rows_, ta, tb, tf);
  split(output_rows_, tc, td, tg);
  lm.A_sparse.resize(n, n);
  lm.A_sparse.setFromTriplets(ta.begin(), ta.end());
  lm.B_sparse.resize(n, m);
  lm.B_sparse.setFromTriplets(tb.begin(), tb.end());
  lm.F_sparse.resize(n, m);
  lm.F_sparse.setFromTriplets(tf.begin(), tf.end());
  lm.C_sparse.resize(p, n);
  lm.C_sparse.setFromTriplets(tc.begin(), tc.end());
  lm.D_sparse.resize(p, m);
  lm.D_sparse.setFromTriplets(td.begin(), td.end());
  lm.G_sparse.resize(p, m);
  lm.G_sparse.setFromTriplets(tg.begin(), tg.end());
  if (n_ <= o_.dense_limit) {
    lm.A = Eigen::MatrixXd(lm.A_sparse);
    lm.B = Eigen::MatrixXd(lm.B_sparse);
    lm.F = Eigen::MatrixXd(lm.F_sparse);
    lm.C = Eigen::MatrixXd(lm.C_sparse);
    lm.D = Eigen::MatrixXd(lm.D_sparse);
    lm.G = Eigen::MatrixXd(lm.G_sparse);
  }
  lm.nonlinear_outputs = nonlinear_outputs_;
  sys_.linear_ = std::move(lm);
}

void Deriver::build_explicit() {
  auto expand = [this](const Expr& e) {
    return e.substitute([this](const std::string& name) -> std::optional<Expr> {
      auto it = expansion_.find(name);
      if (it == expansion_.end()) return std::nullopt;
      return it->second;
    });
  };
  for (const Expr& f : sys_.state_derivatives_) sys_.explicit_f_.push_back(expand(f));
  // der_<state> in outputs of uncoupled states were resolved in build_outputs; expand again.
  for (const Expr& y : sys_.output_values_) sys_.explicit_g_.push_back(expand(expand(y)));
  sys_.has_explicit_ = true;
  if (!lti_) return;
  for (const Expr& f : sys_.explicit_f_) {
    std::vector<Expr> a_row, b_row;
    for (const StateVariable& st : sys_.states_) a_row.push_back(f.derivative(st.name));
    for (const InputVariable& in : sys_.inputs_) b_row.push_back(f.derivative(in.name));
    sys_.sym_a_.push_back(std::move(a_row));
    sys_.sym_b_.push_back(std::move(b_row));
  }
}

void Deriver::build_energy() {
  std::vector<Expr> storage, dissipated, supplied;
  for (ElementId e = 0; e < g_.num_elements(); ++e) {
    const Element& el = g_.element(e);
    if (!is_one_port(el.kind)) continue;
    const BondId b = g_.bonds_of(e)[0];
    const Expr power = var_symbol(effort(b)) * var_symbol(flow(b));
    if (is_source(el.kind)) {
      supplied.push_back(g_.bond(b).tail == e ? power : -power);
    } else {
      (el.kind == ElementKind::kR ? dissipated : storage).push_back(into(b, e) * power);
    }
  }
  sys_.storage_power_ = sum(std::move(storage));
  sys_.dissipated_power_ = sum(std::move(dissipated));
  sys_.supplied_power_ = sum(std::move(supplied));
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
