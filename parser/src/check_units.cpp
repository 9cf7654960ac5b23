// The model's units and dimensions (docs/language.md, Units): part of check(), after lowering,
// since elements are checked against the domains of their bonds.

#include <functional>
#include <set>
#include <tuple>

#include "checker.hpp"

namespace bondgraph {

namespace {
}  // namespace

Quantity Checker::value_quantity(const Expr& expression, const std::optional<Dimension>& unit,
                                const SourceLocation& where, const std::string& what,
                                const QuantityLookup& lookup) {
  std::string problem;
  const Quantity q = infer_quantity(expression, lookup, problem);
  if (!problem.empty()) error(what + ": " + problem, where);
  if (!unit) return q;  // written without a unit: only as known as the names it uses
  if (problem.empty() && q.is_known() && !(q.dimension == *unit)) {
    error(what + ": '" + expression.to_string() + "' is in " + q.dimension.to_string() +
              ", but its unit is " + unit->to_string(),
          where);
  }
  return Quantity::known(*unit);
}

Quantity Checker::parameter_quantity(ParamDecl& p) {
  if (p.quantity) return *p.quantity;
  if (p.expression.is_number()) {  // most parameters: nothing to infer, nothing to check
    p.quantity = p.unit ? Quantity::known(*p.unit) : Quantity::unknown();
    return *p.quantity;
  }
  // Parameters and inputs defined through others, this deep, are not checked: the call stack
  // stays bounded whatever the order of a long chain.
  if (quantity_depth_ >= kMaxQuantityDepth) return Quantity::unknown();
  const DepthGuard guard(quantity_depth_);
  p.quantity = Quantity::unknown();  // while it is worked out: a cycle (reported already) stops
  Quantity q = value_quantity(p.expression, p.unit, p.location, "parameter '" + p.name + "'",
                              [this](const std::string& n) { return symbol_quantity(n); });
  // `param k = 2` says nothing of k's unit: a parameter written without one is not checked.
  if (q.kind == Quantity::Kind::kNumber) q = Quantity::unknown();
  p.quantity = q;
  return *p.quantity;
}

std::optional<Quantity> Checker::symbol_quantity(const std::string& name) {
  if (const std::size_t k = find_param(name); k != kNoParam) return parameter_quantity(params_[k]);
  if (signal_index_.count(name) != 0) return signal_quantity(name);
  return std::nullopt;
}

Quantity Checker::signal_quantity(const std::string& name) {
  if (const auto it = signal_quantities_.find(name); it != signal_quantities_.end())
    return it->second;
  const auto at_index = signal_index_.find(name);
  if (at_index == signal_index_.end() || !signals_inferring_.insert(name).second)
    return Quantity::unknown();  // not a signal, or a cycle (reported already)
  if (quantity_depth_ >= kMaxQuantityDepth) {
    signals_inferring_.erase(name);
    return Quantity::unknown();  // as for parameters: not checked, not cached
  }
  const DepthGuard guard(quantity_depth_);
  const Signal& sig = signals_[at_index->second];
  const QuantityLookup lookup = [this](const std::string& n) { return symbol_quantity(n); };
  const std::string what = "input '" + sig.name + "'";
  Quantity q = Quantity::unknown();
  switch (sig.kind) {
    case Signal::Kind::kExpression: {
      // Checked as written, before the unit's scale: `F0 * step(t) [kN]` is F0's unit.
      const auto written = written_inputs_.find(sig.name);
      q = value_quantity(written == written_inputs_.end() ? sig.expression : written->second,
                         sig.unit, sig.location, what, lookup);
      break;
    }
    case Signal::Kind::kRoad: q = Quantity::known(Dimension::of(0, 1, 0)); break;
    case Signal::Kind::kDelay: {
      q = signal_quantity(sig.source);
      const Quantity delay =
          value_quantity(sig.expression, std::nullopt, sig.location, what, lookup);
      if (delay.is_known() && !(delay.dimension == Dimension::of(0, 0, 1))) {
        error(what + ": the delay '" + sig.expression.to_string() + "' is in " +
                  delay.dimension.to_string() + ", not s",
              sig.location);
      }
      break;
    }
    case Signal::Kind::kRate:
      q = signal_quantity(sig.source);
      if (q.has_dimension()) q.dimension = q.dimension / Dimension::of(0, 0, 1);
      break;
    case Signal::Kind::kTable:  // a CSV column has the unit written after the table, if any
      if (sig.unit) q = Quantity::known(*sig.unit);
      break;
  }
  signals_inferring_.erase(name);
  signal_quantities_.emplace(name, q);
  return q;
}

// 0 .. n−1 with every item after the items `deps_of` says it reads (depth first, by an explicit
// stack: chains of any length); items in a cycle come in some order.
std::vector<std::size_t> dependency_order(
    std::size_t n, const std::function<std::vector<std::size_t>(std::size_t)>& deps_of) {
  std::vector<std::size_t> order;
  order.reserve(n);
  std::vector<char> mark(n, 0);  // 1 on the stack, 2 placed
  std::vector<std::pair<std::size_t, std::vector<std::size_t>>> stack;
  for (std::size_t root = 0; root < n; ++root) {
    if (mark[root] != 0) continue;
    mark[root] = 1;
    stack.emplace_back(root, deps_of(root));
    while (!stack.empty()) {
      auto& [i, deps] = stack.back();
      if (deps.empty()) {
        mark[i] = 2;
        order.push_back(i);
        stack.pop_back();
        continue;
      }
      const std::size_t next = deps.back();
      deps.pop_back();
      if (mark[next] != 0) continue;
      mark[next] = 1;
      stack.emplace_back(next, deps_of(next));  // invalidates i and deps: not used after
    }
  }
  return order;
}

void Checker::check_dimensions(Model& model) {
  const std::size_t first_error = errors_.size();
  for (std::size_t i = 0; i < signals_.size(); ++i) signal_index_.emplace(signals_[i].name, i);
  const QuantityLookup lookup = [this](const std::string& n) { return symbol_quantity(n); };
  const Dimension second = Dimension::of(0, 0, 1);
  auto expect = [&](const Quantity& q, const Dimension& needed, const std::string& what,
                    const SourceLocation& where) {
    if (q.is_known() && !(q.dimension == needed)) {
      error(what + " is in " + q.dimension.to_string() + ", not " + needed.to_string(), where);
    }
  };
  // Each parameter and input after the ones it reads, so that a long chain of definitions is
  // worked out one link at a time, not by recursion down the chain.
  const auto param_deps = [&](std::size_t i) {
    std::vector<std::size_t> deps;
    for_each_param_read(i, [&](std::size_t k) { deps.push_back(k); });
    return deps;
  };
  for (const std::size_t i : dependency_order(params_.size(), param_deps))
    (void)parameter_quantity(params_[i]);
  const auto signal_deps = [&](std::size_t i) {
    std::vector<std::size_t> deps;
    std::set<std::string> names = signals_[i].expression.symbols();
    if (!signals_[i].source.empty()) names.insert(signals_[i].source);
    for (const std::string& n : names) {
      if (const auto it = signal_index_.find(n); it != signal_index_.end())
        deps.push_back(it->second);
    }
    return deps;
  };
  for (const std::size_t i : dependency_order(signals_.size(), signal_deps))
    (void)signal_quantity(signals_[i].name);
  for (const SettingDecl& sd : settings_) {
    if (sd.name == "solver" || kSimulationSettings.count(sd.name) == 0) continue;
    const std::string what = "simulation setting '" + sd.name + "'";
    const Quantity q = value_quantity(sd.expression, sd.unit, sd.location, what, lookup);
    if (sd.name == "t_end" || sd.name == "dt") expect(q, second, what, sd.location);
    if (sd.name == "rtol") expect(q, Dimension(), what, sd.location);
  }
  for (const PendingRoadSetting& r : pending_road_) {
    const std::string what = "iso8608 " + r.key;
    const Quantity q = value_quantity(r.value, r.unit, r.where, what, lookup);
    if (r.key == "speed") expect(q, Dimension::of(0, 1, -1), what, r.where);
    if (r.key == "length") expect(q, Dimension::of(0, 1, 0), what, r.where);
    if (r.key == "n_min" || r.key == "n_max") expect(q, Dimension::of(0, -1, 0), what, r.where);
    if (r.key == "seed" || r.key == "harmonics" || r.key == "waviness")
      expect(q, Dimension(), what, r.where);
  }

  // Elements against the domains of their bonds.
  std::unordered_map<std::string, Dimension> declared;
  for (const ElementDecl& d : elements_) {
    if (!d.unit || !d.value) continue;
    (void)value_quantity(*d.value, d.unit, d.location,
                         "element '" + d.name + "' (" + std::string(kind_name(d.kind)) + ")",
                         lookup);
    declared.emplace(d.name, *d.unit);
  }
  DomainAnalysis domains = analyse_domains(model.graph, lookup, declared);
  for (Diagnostic& d : domains.errors) error(std::move(d.message), d.location, std::move(d.notes));
  model.bond_domains = std::move(domains.bond_domains);
  const BondGraph& graph = model.graph;
  const auto& bond_domains = model.bond_domains;
  const QuantityLookup variables = [&](const std::string& n) -> std::optional<Quantity> {
    if (auto q = symbol_quantity(n)) return q;
    if (auto d = variable_dimension(graph, bond_domains, n)) return Quantity::known(*d);
    return std::nullopt;
  };

  for (const InitDecl& init : inits_) {
    std::string state = init.name;
    if (auto el = graph.find_element(init.name); el && is_storage(graph.element(*el).kind))
      state = (graph.element(*el).kind == ElementKind::kI ? "p_" : "q_") + init.name;
    const std::string what = "init '" + init.name + "'";
    const Quantity q = value_quantity(init.value, init.unit, init.location, what, lookup);
    if (const auto d = variable_dimension(graph, bond_domains, state))
      expect(q, *d, what + " (the state " + state + ")", init.location);
  }

  std::unordered_map<std::string, SourceLocation> output_at;
  for (const OutputDecl& o : outputs_) output_at.emplace(o.name, o.location);
  for (const OutputRequest& r : model.outputs) {
    std::optional<Dimension> d;
    switch (r.kind) {
      case OutputRequest::Kind::kEffort:
      case OutputRequest::Kind::kFlow: {
        std::optional<BondId> b = graph.find_bond(r.target);
        if (auto el = graph.find_element(r.target); !b && el && graph.bonds_of(*el).size() == 1)
          b = graph.bonds_of(*el)[0];
        if (b) {
          d = variable_dimension(
              graph, bond_domains,
              (r.kind == OutputRequest::Kind::kEffort ? "e_" : "f_") + graph.bond(*b).name);
        }
        break;
      }
      case OutputRequest::Kind::kState:
        d = variable_dimension(graph, bond_domains, r.target);
        break;
      case OutputRequest::Kind::kStateDerivative:
        d = variable_dimension(graph, bond_domains, "der_" + r.target);
        break;
      case OutputRequest::Kind::kExpression: {
        const Quantity q = value_quantity(r.expression, std::nullopt, output_at[r.name],
                                          "output '" + r.name + "'", variables);
        if (q.is_known()) d = q.dimension;
        break;
      }
    }
    if (d) model.dimensions.emplace(r.name, *d);
  }
  // By the graph's order of parameters: the first declaration of each name, in order (a repeated
  // one is an error, and then there is no model).
  model.parameter_dimensions.assign(graph.parameters().size(), std::nullopt);
  std::size_t k = 0;
  for (const ParamDecl& p : params_) {
    if (!p.first) continue;
    if (k >= graph.parameters().size() || graph.parameters()[k].name != p.name) {
      const auto at = graph.find_parameter(p.name);
      if (!at) continue;
      k = *at;
    }
    if (p.quantity && p.quantity->is_known()) model.parameter_dimensions[k] = p.quantity->dimension;
    ++k;
  }
  for (const auto& [name, q] : signal_quantities_) {
    if (q.is_known()) model.dimensions.emplace(name, q.dimension);
  }
  // Found in the order of the check; reported in the order of the text.
  const auto by_place = [](const Diagnostic& a, const Diagnostic& b) {
    return std::tie(a.location.file, a.location.line, a.location.column) <
           std::tie(b.location.file, b.location.line, b.location.column);
  };
  const auto begin = errors_.begin() + static_cast<std::ptrdiff_t>(first_error);
  if (errors_.size() <= kMaxErrors) std::stable_sort(begin, errors_.end(), by_place);
}

}  // namespace bondgraph
