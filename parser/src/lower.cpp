// Lowering: the checked statements into a BondGraphBuilder, and the checks that need the graph
// (inputs against states and bonds, outputs, initial states).

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "bondgraph/suggest.hpp"
#include "checker.hpp"

namespace bondgraph {

namespace {

// "in instance 'front' of submodel 'corner'": {front, corner}.
std::pair<std::string, std::string> instance_names(const Instantiation& c) {
  const std::string& d = c.description;
  const std::size_t a = d.find('\'') + 1;
  const std::size_t b = d.find('\'', a);
  const std::size_t c1 = d.find('\'', b + 1) + 1;
  return {d.substr(a, b - a), d.substr(c1, d.size() - c1 - 1)};
}

// The message as the submodel's body reads: the instance's names without its prefix.
std::string in_body(const std::string& message, const std::string& instance) {
  const std::string underscore = "'" + instance + "_";
  const std::string dot = "'" + instance + ".";
  std::string out;
  out.reserve(message.size());
  for (std::size_t i = 0; i < message.size();) {
    if (message.compare(i, underscore.size(), underscore) == 0 ||
        message.compare(i, dot.size(), dot) == 0) {
      out += '\'';
      i += underscore.size();
    } else {
      out += message[i++];
    }
  }
  return out;
}

}  // namespace

namespace {

// The port `K.a` of a field: its bond, and the state's name if it stores ("q_K.a", "p_K.a").
struct FieldPort {
  BondId bond = kInvalidId;
  std::string state;
};
std::optional<FieldPort> field_port_named(const BondGraph& g, std::string_view target) {
  const std::size_t dot = target.find('.');
  if (dot == std::string_view::npos) return std::nullopt;
  const auto el = g.find_element(target.substr(0, dot));
  if (!el || !is_field(g.element(*el).kind)) return std::nullopt;
  const std::vector<BondId> bonds = g.field_bonds(*el);
  for (std::size_t i = 0; i < bonds.size(); ++i) {
    if (g.port_label(*el, field_port(i)) != target.substr(dot + 1)) continue;
    const Element& f = g.element(*el);
    FieldPort out{bonds[i], {}};
    if (is_storage_field(f.kind))
      out.state = (f.field.momentum_port(f.kind, i) ? "p_" : "q_") + std::string(target);
    return out;
  }
  return std::nullopt;
}

}  // namespace

std::vector<Diagnostic> merge_instances(std::vector<Diagnostic> diagnostics) {
  struct Group {
    std::size_t first;
    std::vector<const Instantiation*> places;
  };
  // An error of a loop's body that does not depend on the iteration is grouped by the loop
  // around it (the iteration's own context); one in a submodel's body by the place alone.
  using Key = std::tuple<int, std::string, std::uint32_t, std::uint32_t, std::string,
                         const Instantiation*>;
  std::map<Key, Group> groups;
  std::vector<bool> keep(diagnostics.size(), true);
  for (std::size_t i = 0; i < diagnostics.size(); ++i) {
    const Diagnostic& d = diagnostics[i];
    const Instantiation* c = d.location.context.get();
    if (c == nullptr) continue;
    const bool instance = c->description.starts_with("in instance '");
    const Key key{static_cast<int>(d.severity),
                  d.location.file.str(),
                  d.location.line,
                  d.location.column,
                  instance ? in_body(d.message, instance_names(*c).first) : d.message,
                  instance ? nullptr : c->location.context.get()};
    auto [it, fresh] = groups.try_emplace(key, Group{i, {}});
    it->second.places.push_back(c);
    if (!fresh) keep[i] = false;
  }
  constexpr std::size_t kListed = 5;
  for (auto& [key, group] : groups) {
    if (group.places.size() < 2) continue;
    Diagnostic& d = diagnostics[group.first];
    // The first place is d's own context: held here, since d's location is given another below.
    const std::shared_ptr<const Instantiation> hold = d.location.context;
    const Instantiation& first = *group.places.front();
    std::string names;
    std::string note;
    if (first.description.starts_with("in instance '")) {
      for (std::size_t k = 0; k < group.places.size() && k < kListed; ++k)
        names += (k == 0 ? "'" : ", '") + instance_names(*group.places[k]).first + "'";
      if (group.places.size() > kListed)
        names += " and " + std::to_string(group.places.size() - kListed) + " more";
      note = "in instances " + names + " of submodel '" + instance_names(first).second + "'";
      // Said once, in the body's words, at the body: the instances are the note's.
      d.message = std::get<4>(key);
      d.location.context.reset();
    } else {
      // "in iteration n = 3": the values of each.
      const std::string prefix = "in iteration ";
      const std::string var = first.description.substr(
          prefix.size(), first.description.find(" = ") - prefix.size());
      for (std::size_t k = 0; k < group.places.size() && k < kListed; ++k) {
        const std::string& dsc = group.places[k]->description;
        names += (k == 0 ? "" : ", ") + dsc.substr(dsc.find(" = ") + 3);
      }
      if (group.places.size() > kListed)
        names += " and " + std::to_string(group.places.size() - kListed) + " more";
      note = "in iterations " + var + " = " + names;
      d.location.context = first.location.context;  // the loop's own place, and around it
    }
    SourceLocation at = first.location;
    at.context.reset();
    d.notes.insert(d.notes.begin(), {Severity::kNote, std::move(note), std::move(at), {}});
  }
  std::vector<Diagnostic> out;
  out.reserve(diagnostics.size());
  for (std::size_t i = 0; i < diagnostics.size(); ++i) {
    if (keep[i]) out.push_back(std::move(diagnostics[i]));
  }
  return out;
}

void Checker::throw_if_errors() {
  if (errors_.empty()) return;
  throw ModelError(merge_instances(std::move(errors_)));
}

namespace {

// The accessor a placeholder symbol '@FN:TARGET:LINE:COL' stands for: {FN, TARGET}.
struct Accessor {
  std::string fn, target;
};
std::optional<Accessor> accessor_of(const std::string& name) {
  if (name.empty() || name[0] != '@') return std::nullopt;
  const auto c1 = name.find(':');
  const auto c2 = name.find(':', c1 + 1);
  return Accessor{name.substr(1, c1 - 1), name.substr(c1 + 1, c2 - c1 - 1)};
}

// Whether `e` may read a placeholder: most values and laws read none, and substitute() would
// rebuild them whole. A walk of a tree; an expression of shared nodes larger than the bound is
// taken to read one (and substitute() decides).
bool may_read_accessor(const Expr& e) {
  std::size_t budget = 4096;
  auto walk = [&budget](const Expr& x, const auto& self) -> bool {
    if (budget == 0) return true;
    --budget;
    if (x.kind() == Expr::Kind::kSymbol) return !x.name().empty() && x.name()[0] == '@';
    for (const Expr& op : x.operands()) {
      if (self(op, self)) return true;
    }
    return false;
  };
  return walk(e, walk);
}

}  // namespace

Expr Checker::resolve_placeholders(const Expr& e, const BondGraph& graph,
                                  const SourceLocation& where) {
  if (!may_read_accessor(e)) return e;
  return e.substitute([&](const std::string& name) -> std::optional<Expr> {
    const auto accessor = accessor_of(name);
    if (!accessor) return std::nullopt;
    const auto& [fn, target] = *accessor;
    if (fn == "effort" || fn == "flow") {
      std::optional<BondId> b = graph.find_bond(target);
      if (!b) {
        if (auto el = graph.find_element(target); el && graph.bonds_of(*el).size() == 1)
          b = graph.bonds_of(*el)[0];
      }
      if (!b) {
        if (const auto port = field_port_named(graph, target)) b = port->bond;
      }
      if (!b) {
        error(fn + "(" + target + "): no bond, and no element with a single bond, is called '" +
                  target + "'",
              where);
        return Expr(0.0);
      }
      return Expr::symbol((fn == "effort" ? "e_" : "f_") + graph.bond(*b).name);
    }
    // state(x) and der(x): x is a state name or a storage element's name.
    std::string state = target;
    if (auto el = graph.find_element(target); el && is_storage(graph.element(*el).kind)) {
      state = (graph.element(*el).kind == ElementKind::kI ? "p_" : "q_") + target;
    } else if (const auto port = field_port_named(graph, target); port && !port->state.empty()) {
      state = port->state;
    }
    return Expr::symbol(fn == "der" ? "der_" + state : state);
  });
}

Expr Checker::element_accessors(const Expr& e, const ElementDecl& d) {
  if (!may_read_accessor(e)) return e;
  return e.substitute([&](const std::string& name) -> std::optional<Expr> {
    const auto accessor = accessor_of(name);
    if (!accessor) return std::nullopt;
    const auto& [fn, target] = *accessor;
    if (fn == "state") return state_of(target);
    if (fn == "effort") return effort_of(target);
    if (fn == "flow") return flow_of(target);
    error(element_description(d) + ": der(" + target +
              ") is a state's rate, which only outputs may read; an element reads "
              "state(), effort() and flow()",
          d.location);
    return Expr(0.0);
  });
}

// An element whose declaration had an error still exists for the bonds that name it, so that
// one mistake gives one message; the model is rejected anyway.
void Checker::placeholder(BondGraphBuilder& b, const ElementDecl& d) {
  if (is_storage(d.kind) || d.kind == ElementKind::kR) {
    b.add_storage_or_r(d.name, d.kind, ConstitutiveLaw::linear(1.0), d.location);
  } else {
    b.add_element(d.name, d.kind, 1.0, d.location);
  }
}

void Checker::check_range(ParamDecl& p, double value) {
  const elaborated::ParamRange& r = *p.range;
  // The unit the parameter is written in, for the message (SI: values are in SI).
  const std::string unit = p.unit ? " " + p.unit->to_string() : std::string();
  std::string low_text, high_text;
  bool bounds_known = true;
  auto bound_value = [&](const elaborated::Bound& b, const char* which, std::string& text) {
    if (b.unit && p.unit && !(*b.unit == *p.unit)) {
      error("parameter '" + p.name + "': the " + which + " bound of its range is in " +
                b.unit->to_string() + ", the parameter in " + p.unit->to_string(),
            b.location);
      bounds_known = false;
      return 0.0;
    }
    double v = 0.0;
    try {
      v = b.expression.evaluate([this](const std::string& n) { return known_parameter(n); });
    } catch (const EvaluationError& e) {
      error("parameter '" + p.name + "': the " + which + " bound of its range: " + e.what(),
            b.location);
      bounds_known = false;
      return 0.0;
    }
    if (!std::isfinite(v)) {
      error("parameter '" + p.name + "': the " + which + " bound of its range is not finite (" +
                format_number(v) + ")",
            b.location);
      bounds_known = false;
    }
    text = format_number(v);
    return v;
  };
  const double low = r.low ? bound_value(*r.low, "low", low_text) : 0.0;
  const double high = r.high ? bound_value(*r.high, "high", high_text) : 0.0;
  if (!bounds_known) return;
  if (r.low && r.high && low > high) {
    error("parameter '" + p.name + "': its range " + low_text + " .. " + high_text + unit +
              " is empty (the low bound is above the high one)",
          r.location);
    return;
  }
  if (!std::isfinite(value)) return;  // refused where it is used, with its own message
  const bool below = r.low && value < low;
  const bool above = r.high && value > high;
  if (!below && !above) return;
  std::vector<Diagnostic> notes;
  if (p.set_by >= 0) {
    const elaborated::Override& o = overrides_[static_cast<std::size_t>(p.set_by)];
    notes.push_back(
        {Severity::kNote, "the value is given by --set " + o.key + "=" + o.text, {}, {}});
  }
  notes.push_back({Severity::kNote, "the range is written here", r.location, {}});
  error("parameter '" + p.name + "' = " + format_number(value) + unit + " is " +
            (below ? "below the low bound of its range, " + low_text
                   : "above the high bound of its range, " + high_text) +
            unit,
        p.location, std::move(notes));
}

// --set NAME=VALUE: a parameter takes the value, or a simulation setting is added.
void Checker::apply_overrides() {
  for (std::size_t i = 0; i < overrides_.size(); ++i) {
    elaborated::Override& o = overrides_[i];
    const std::string& key = o.key;
    const std::string& text = o.text;
    if (!o.problem.empty()) {
      error("--set " + key + "=" + text + ": " + o.problem, {});
      continue;
    }
    bool found = false;
    for (ParamDecl& p : params_) {
      if (p.name != key) continue;
      p.expression = o.expression;
      p.scale = o.scale;
      p.set_by = static_cast<std::int32_t>(i);
      found = true;
      const auto& unit = o.unit;
      if (!unit) continue;  // a plain number: in SI, of the declared unit
      if (p.unit && !(*p.unit == *unit)) {
        error("--set " + key + "=" + text + ": '" + key + "' is in " + p.unit->to_string() +
                  ", not " + unit->to_string(),
              {}, {{Severity::kNote, "'" + key + "' declared here", p.location, {}}});
        continue;  // one error: the model is checked in the declared unit
      }
      p.unit = unit;
    }
    if (!found && kSimulationSettings.count(key) != 0) {
      SettingDecl sd;
      sd.name = key;
      sd.text = o.value_text;
      sd.expression = o.expression;
      sd.scale = o.scale;
      sd.unit = o.unit;
      settings_.push_back(std::move(sd));
      found = true;
    }
    if (found) {
      for (Diagnostic& d : o.diagnostics)
        error(std::move(d.message), std::move(d.location), std::move(d.notes));
    } else {
      std::vector<std::string> names(kSimulationSettings.begin(), kSimulationSettings.end());
      for (const ParamDecl& p : params_) names.push_back(p.name);
      std::string msg = "--set: no parameter or setting is called '" + key + "'";
      if (auto m = suggest(key, names)) msg += "; did you mean '" + *m + "'?";
      error(msg, {});
    }
  }
}

// The parameters, signals, elements, bonds and hints into a builder (the graph is built after).
BondGraphBuilder Checker::lower_statements() {
  BondGraphBuilder b;
  b.reserve(elements_.size(), bonds_.size(), params_.size());
  for (ParamDecl& p : params_) {
    const double v = parameter_value(p);
    if (p.range) check_range(p, v);
    b.add_parameter(p.name, v, p.location);
  }
  for (const Signal& sig : signals_) b.add_signal(sig.name);
  for (ElementDecl& d : elements_) {
    // state(X), effort(X), flow(X) in a value or law read the system's own variables; the
    // builder resolves them once the bonds exist.
    for (std::optional<Expr>* expr : {&d.value, &d.law}) {
      if (*expr) **expr = element_accessors(**expr, d);
    }
    if (d.field) {  // the builder checks the law: form, shape, symmetry, definiteness
      b.add_field(d.name, d.kind, std::move(*d.field), d.location);
      continue;
    }
    if (!d.value && !d.law && is_junction(d.kind)) {
      b.add_junction(d.name, d.kind, d.location);  // the commonest element: nothing to check
      continue;
    }
    auto who = [&d] { return element_description(d); };  // for messages only
    if (is_storage(d.kind) || d.kind == ElementKind::kR) {
      ConstitutiveLaw law;
      if (d.value) {
        law = ConstitutiveLaw::linear(*d.value);
      } else if (d.law) {
        const char var = *d.law_var;
        if (d.kind == ElementKind::kI && var != 'f') {
          error(who() + ": an I law gives the flow: '" + d.name + " : f = <expression in p>'",
                d.location);
          placeholder(b, d);
          continue;
        }
        if (d.kind == ElementKind::kC && var != 'e') {
          error(who() + ": a C law gives the effort: '" + d.name + " : e = <expression in q>'",
                d.location);
          placeholder(b, d);
          continue;
        }
        law = var == 'e' ? ConstitutiveLaw::effort(*d.law) : ConstitutiveLaw::flow(*d.law);
      } else {
        const char* what = d.kind == ElementKind::kI   ? "inertia"
                           : d.kind == ElementKind::kC ? "compliance"
                                                       : "resistance";
        error(who() + " needs a value: '" + std::string(kind_name(d.kind)) + " " + d.name + " = <" +
                  what + ">' or a law '" + std::string(kind_name(d.kind)) + " " + d.name + " : " +
                  (d.kind == ElementKind::kI ? "f" : "e") + " = ...'",
              d.location);
        placeholder(b, d);
        continue;
      }
      b.add_storage_or_r(d.name, d.kind, law, d.location);
      continue;
    }
    if (d.law) {
      error(who() + " takes a value '= ...', not a law", d.location);
      placeholder(b, d);
      continue;
    }
    if (is_junction(d.kind)) {
      if (d.value) error("junction '" + d.name + "' takes no value", d.location);
      b.add_junction(d.name, d.kind, d.location);
      continue;
    }
    if (!d.value) {
      error(who() + " needs a value: '" + std::string(kind_name(d.kind)) + " " + d.name + " = <" +
                (is_source(d.kind) ? "source value or signal" : "modulus") + ">'",
            d.location);
      placeholder(b, d);
      continue;
    }
    b.add_element(d.name, d.kind, *d.value, d.location);
  }
  // Each bond dropped once the builder has it: the two lists are never held whole at once.
  for (; !bonds_.empty(); bonds_.pop_front()) {
    BondDecl& bd = *bonds_.front();
    // INSTANCE.PORT names the instance's port element.
    bool bad_port = false;
    for (elaborated::Endpoint* end : {&bd.tail, &bd.head}) {
      const auto inst = instance_ports_.find(end->element);
      if (inst == instance_ports_.end() && instances_.count(end->element) == 0) continue;
      const std::map<std::string, std::string> none;
      const auto& ports = inst == instance_ports_.end() ? none : inst->second;
      const auto port = ports.find(end->port);
      if (port == ports.end()) {
        std::vector<std::string> names;
        for (const auto& [n, unused] : ports) names.push_back(n);
        std::string list;
        for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
        std::string msg = "'" + end->element +
                          "' is an instance; its ports are: " + (list.empty() ? "(none)" : list);
        if (end->port.empty()) {
          msg = "bond to instance '" + end->element + "' needs a port, " + end->element +
                ".PORT; ports: " + (list.empty() ? "(none)" : list);
        } else if (auto m = suggest(end->port, names)) {
          msg = "instance '" + end->element + "' has no port '" + end->port + "'; did you mean '" +
                *m + "'?";
        }
        error(msg, end->location);
        bad_port = true;
        continue;
      }
      end->element = port->second;
      end->port.clear();
    }
    if (bad_port) continue;
    b.add_bond({std::move(bd.tail.element), std::move(bd.tail.port)},
               {std::move(bd.head.element), std::move(bd.head.port)},
               {std::move(bd.name), bd.hint, std::move(bd.location)});
  }
  decltype(bonds_)().swap(bonds_);  // its last block too
  std::unordered_map<std::string, const ElementDecl*> by_name;
  if (!hints_.empty()) {
    by_name.reserve(elements_.size());
    for (const ElementDecl& d : elements_) by_name.emplace(d.name, &d);
  }
  for (const HintDecl& h : hints_) {
    auto it = by_name.find(h.element);
    if (it == by_name.end()) {
      std::string msg = "hint: unknown element '" + h.element + "'";
      if (can_suggest()) {
        std::vector<std::string> names;
        names.reserve(elements_.size());
        for (const ElementDecl& d : elements_) names.push_back(d.name);
        if (auto m = suggest(h.element, names)) msg += "; did you mean '" + *m + "'?";
      }
      error(msg, h.location);
      continue;
    }
    const ElementKind k = it->second->kind;
    const bool storage_word = h.causality == "integral" || h.causality == "derivative";
    if ((is_storage(k) && !storage_word) || (k == ElementKind::kR && storage_word) ||
        (!is_storage(k) && k != ElementKind::kR)) {
      error("hint '" + h.causality + "' does not apply to '" + h.element + "' (" +
                std::string(kind_name(k)) +
                "); I and C take integral or derivative, R takes resistance or conductance",
            h.location);
      continue;
    }
    CausalityHint hint;
    if (h.causality == "integral") hint = CausalityHint::integral(k, h.strength);
    if (h.causality == "derivative") hint = CausalityHint::derivative(k, h.strength);
    if (h.causality == "resistance") hint = {h.strength, true};
    if (h.causality == "conductance") hint = {h.strength, false};
    b.set_hint(h.element, hint);
  }
  return b;
}

// The `simulate` settings and the --set ones, checked.
SimulationSettings Checker::simulation_settings() {
  SimulationSettings simulation;
  for (const SettingDecl& s : settings_) {
    if (kSimulationSettings.count(s.name) == 0) {
      std::vector<std::string> names(kSimulationSettings.begin(), kSimulationSettings.end());
      std::string msg = "unknown simulation setting '" + s.name + "'";
      if (auto m = suggest(s.name, names)) msg += "; did you mean '" + *m + "'?";
      error(msg, s.location);
      continue;
    }
    if (s.name == "solver") {
      // A solver name like cvode-bdf parses as the expression cvode − bdf: take the text.
      std::string name = s.text;
      name.erase(
          std::remove_if(name.begin(), name.end(), [](char ch) { return ch == ' ' || ch == '\t'; }),
          name.end());
      if (std::find(kSolverNames.begin(), kSolverNames.end(), name) == kSolverNames.end()) {
        error("unknown solver '" + name + "'; solvers are: " + solver_names(), s.location);
        continue;
      }
      simulation.solver = name;
      simulation.integrator_given = true;
      continue;
    }
    double v = 0.0;
    try {
      v = s.expression.evaluate([this](const std::string& n) { return known_parameter(n); }) *
          s.scale;
    } catch (const EvaluationError& e) {
      error("simulation setting '" + s.name + "': " + e.what(), s.location);
      continue;
    }
    if (!std::isfinite(v) || v <= 0.0) {
      error("simulation setting '" + s.name + "' must be positive, got " + format_number(v),
            s.location);
      continue;
    }
    if (s.name == "t_end") simulation.t_end = v;
    if (s.name == "dt") simulation.dt = v;
    if (s.name == "rtol") simulation.rtol = v;
    if (s.name == "atol") simulation.atol = v;
    if (s.name == "rtol" || s.name == "atol") simulation.integrator_given = true;
  }
  return simulation;
}

// `init NAME = VALUE`: the states they set, by state name.
void Checker::lower_inits(Model& model) {
  std::unordered_map<std::string, double> init_values;  // the parameters, once
  for (const InitDecl& init : inits_) {
    std::string state = init.name;
    if (auto el = model.graph.find_element(init.name)) {
      const Element& e = model.graph.element(*el);
      if (!is_storage(e.kind)) {
        error("init: '" + init.name + "' (" + std::string(kind_name(e.kind)) +
                  ") has no state; only I and C elements do",
              init.location);
        continue;
      }
      state = (e.kind == ElementKind::kI ? "p_" : "q_") + init.name;
    } else if (const auto port = field_port_named(model.graph, init.name);
               port && !port->state.empty()) {
      state = port->state;
    } else if (!((state.rfind("p_", 0) == 0 || state.rfind("q_", 0) == 0) &&
                 (model.graph.find_element(state.substr(2)) ||
                  field_port_named(model.graph, state.substr(2))))) {
      error("init: no storage element or state is called '" + init.name + "'", init.location);
      continue;
    }
    if (init_values.empty()) {
      for (const Parameter& p : model.graph.parameters()) init_values.emplace(p.name, p.value);
    }
    try {
      const double v = init.value.evaluate(init_values);
      if (!std::isfinite(v)) {
        error(
            "init '" + init.name + "': the initial value is not finite (" + format_number(v) + ")",
            init.location);
        continue;
      }
      model.initial.emplace_back(state, v);
    } catch (const EvaluationError& e) {
      error("init '" + init.name + "': " + e.what(), init.location);
    }
  }
}

// `output NAME = ...`: the requests, accessors resolved against the graph.
void Checker::lower_outputs(Model& model) {
  std::unordered_map<std::string, const OutputDecl*> output_names;
  for (const OutputDecl& o : outputs_) {
    if (auto [it, fresh] = output_names.emplace(o.name, &o); !fresh) {
      error("duplicate output '" + o.name + "'", o.location,
            {{Severity::kNote, "'" + o.name + "' first defined here", it->second->location, {}}});
      continue;
    }
    OutputRequest r;
    r.name = o.name;
    const Expr& e = o.expression;
    if (e.is_symbol() && e.name()[0] == '@') {
      const std::string& n = e.name();
      const auto c1 = n.find(':');
      const auto c2 = n.find(':', c1 + 1);
      const std::string fn = n.substr(1, c1 - 1);
      r.target = n.substr(c1 + 1, c2 - c1 - 1);
      r.kind = fn == "effort"  ? OutputRequest::Kind::kEffort
               : fn == "flow"  ? OutputRequest::Kind::kFlow
               : fn == "state" ? OutputRequest::Kind::kState
                               : OutputRequest::Kind::kStateDerivative;
      const BondGraph& g = model.graph;
      if (r.kind == OutputRequest::Kind::kState ||
          r.kind == OutputRequest::Kind::kStateDerivative) {
        if (auto el = g.find_element(r.target); el && is_storage(g.element(*el).kind)) {
          r.target = (g.element(*el).kind == ElementKind::kI ? "p_" : "q_") + r.target;
        } else if (const auto port = field_port_named(g, r.target); port && !port->state.empty()) {
          r.target = port->state;
        } else if (const auto port2 = field_port_named(g, std::string_view(r.target).substr(
                       std::min<std::size_t>(2, r.target.size())));
                   port2 && port2->state == r.target) {
          // q_K.a, p_M.a: a field port's state by its name
        } else if (!((r.target.rfind("p_", 0) == 0 || r.target.rfind("q_", 0) == 0) &&
                     g.find_element(r.target.substr(2)) &&
                     is_storage(g.element(*g.find_element(r.target.substr(2))).kind))) {
          error(fn + "(" + r.target + "): no storage element or state is called '" + r.target + "'",
                o.location);
        }
      } else {
        const auto el = g.find_element(r.target);
        if (const auto port = field_port_named(g, r.target)) {
          r.target = g.bond(port->bond).name;  // the bond on the field's port
        } else if (!g.find_bond(r.target) && !(el && g.bonds_of(*el).size() == 1)) {
          error(fn + "(" + r.target + "): no bond, and no element with a single bond, is called '" +
                    r.target + "'",
                o.location);
        }
      }
    } else {
      r.kind = OutputRequest::Kind::kExpression;
      r.expression = resolve_placeholders(e, model.graph, o.location);
    }
    r.location = o.location;
    model.outputs.push_back(std::move(r));
  }
}

Model Checker::finish() {
  apply_overrides();
  index_param_reads();  // every parameter declared and its expression final

  warn_unread_parameters();
  warn_unread_command_line_inputs();

  // Values computed while reading (road settings, delays) predate the overrides: recompute all.
  if (!overrides_.empty()) {
    for (ParamDecl& p : params_) p.value.reset();
  }
  // Before the graph is built, which would otherwise report an element reading the input as
  // reading the state.
  if (check_signal_names()) throw_if_errors();
  BondGraphBuilder b = lower_statements();
  const SimulationSettings simulation = simulation_settings();
  std::optional<BondGraph> graph;
  try {
    graph = std::move(b).build();
  } catch (const ModelError& e) {
    for (const Diagnostic& d : e.diagnostics()) {
      if (errors_.size() >= kMaxErrors) {
        error("", d.location);  // the "too many errors" line, once
        break;
      }
      errors_.push_back(d);
    }
  }
  if (!graph) {
    throw_if_errors();
    throw ModelError({{Severity::kError, "internal: the graph was not built", {}, {}}});
  }
  check_signals();
  recheck_roads_and_tables(simulation.t_end);
  Model model{std::move(*graph), {}, signals_, {}, simulation, version_, {}, {}, {}, {}};
  lower_inits(model);
  lower_outputs(model);
  check_output_names(model);
  check_dimensions(model);
  throw_if_errors();
  model.warnings = model.graph.warnings();
  model.warnings.insert(model.warnings.end(), warnings_.begin(), warnings_.end());
  model.warnings = merge_instances(std::move(model.warnings));
  return model;
}

// Every name in an output expression is a parameter, t, a source (its input), a
// storage element's state or derivative (p_X, q_X, der_p_X, der_q_X) or a bond variable (e_B,
// f_B); anything else is reported at the output, with the name meant.
void Checker::check_output_names(const Model& model) {
  const BondGraph& g = model.graph;
  std::unordered_set<std::string> inputs;
  for (const Signal& sig : signals_) inputs.insert(sig.name);
  auto storage = [&g](std::string_view element) {
    const auto e = g.find_element(element);
    return e && is_storage(g.element(*e).kind);
  };
  auto known = [&](const std::string& n) {
    if (n == "t" || is_param(n)) return true;
    if (const auto e = g.find_element(n); e && is_source(g.element(*e).kind)) return true;
    std::string_view v = n;
    if (v.starts_with("der_")) v.remove_prefix(4);
    if ((v.starts_with("p_") || v.starts_with("q_")) && storage(v.substr(2))) return true;
    if (const auto port = field_port_named(g, v.substr(std::min<std::size_t>(2, v.size())));
        port && port->state == v)
      return true;
    return n.size() > 2 && (n.starts_with("e_") || n.starts_with("f_")) &&
           g.find_bond(std::string_view(n).substr(2)).has_value();
  };
  std::vector<std::string> candidates;  // built at the first unknown name
  for (const OutputRequest& r : model.outputs) {
    if (r.kind != OutputRequest::Kind::kExpression) continue;
    for (const std::string& name : r.expression.symbols()) {
      if (known(name)) continue;
      if (inputs.count(name) != 0) {
        error("output '" + r.name + "': '" + name +
                  "' is an input; an output reads it through the source it drives, effort(S) "
                  "or flow(S)",
              r.location);
        continue;
      }
      if (candidates.empty()) {
        for (const ParamDecl& p : params_) candidates.push_back(p.name);
        for (const Signal& sig : signals_) candidates.push_back(sig.name);
      }
      std::string msg = "output '" + r.name + "': unknown name '" + name +
                        "' (an output reads parameters, t, and the model through effort(), "
                        "flow(), state() and der())";
      if (auto m = suggest(name, candidates)) msg += "; did you mean '" + *m + "'?";
      error(msg, r.location);
    }
  }
}

}  // namespace bondgraph
