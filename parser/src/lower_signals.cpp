// Lowering, the checks of the signals: names, references and cycles, delays, rates, and the
// road settings and table spans that need the parameters' final values.

#include <algorithm>
#include <set>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "bondgraph/suggest.hpp"
#include "checker.hpp"

namespace bondgraph {

// An input may not take the name of a state (p_I, q_C) or a bond variable (e_B, f_B): outputs
// and modulated elements would read the state. True when one does (each is an error).
bool Checker::check_signal_names() {
  std::vector<const Signal*> prefixed;
  for (const Signal& sig : signals_) {
    const std::string& n = sig.name;
    if (n.size() >= 3 && n[1] == '_' && (n[0] == 'p' || n[0] == 'q' || n[0] == 'e' || n[0] == 'f'))
      prefixed.push_back(&sig);
  }
  if (prefixed.empty()) return false;  // the usual case: no table of names
  std::unordered_map<std::string_view, const ElementDecl*> element_named;
  std::unordered_map<std::string_view, const BondDecl*> bond_named;
  for (const ElementDecl& d : elements_) element_named.emplace(d.name, &d);
  for (const std::unique_ptr<BondDecl>& d : bonds_) {
    if (!d->name.empty()) bond_named.emplace(d->name, d.get());
  }
  auto end = [](const elaborated::Endpoint& e) {
    return e.port.empty() ? e.element : e.element + "." + e.port;
  };
  bool found = false;
  for (const Signal* sig : prefixed) {
    const std::string& n = sig->name;
    const std::string_view rest = std::string_view(n).substr(2);
    if (n[0] == 'p' || n[0] == 'q') {
      const auto it = element_named.find(rest);
      if (it == element_named.end() ||
          it->second->kind != (n[0] == 'p' ? ElementKind::kI : ElementKind::kC))
        continue;
      const ElementDecl& d = *it->second;
      error("input '" + n + "' has the name of the state of '" + d.name + "' (" +
                std::string(kind_name(d.kind)) +
                "); outputs and modulated elements would read the state, so give the input "
                "another name",
            sig->location, {{Severity::kNote, "'" + d.name + "' is defined here", d.location, {}}});
    } else {
      const auto it = bond_named.find(rest);
      if (it == bond_named.end()) continue;
      const BondDecl& d = *it->second;
      error("input '" + n + "' has the name of the " + (n[0] == 'e' ? "effort" : "flow") +
                " of bond '" + d.name + "' (" + end(d.tail) + " -> " + end(d.head) +
                "); outputs and modulated elements would read the bond variable, so give the "
                "input another name",
            sig->location, {{Severity::kNote, "the bond is defined here", d.location, {}}});
    }
    found = true;
  }
  return found;
}

// Signals: expressions of t, the parameters and other signals, without cycles; delays that look
// back; rates only of signals that do not jump.
void Checker::check_signals() {
  std::unordered_map<std::string, const Signal*> by_signal;
  for (const Signal& sig : signals_) {
    if (auto [it, fresh] = by_signal.emplace(sig.name, &sig); !fresh) {
      error("duplicate input '" + sig.name + "'", sig.location,
            {{Severity::kNote, "'" + sig.name + "' first defined here", it->second->location, {}}});
    }
  }
  // An input may not take a parameter's name: expressions would read the parameter.
  for (const Signal& sig : signals_) {
    if (const std::size_t p = find_param(sig.name); p != kNoParam) {
      error("input '" + sig.name +
                "' has the name of a parameter; expressions would read the "
                "parameter, so give the input another name",
            sig.location,
            {{Severity::kNote,
              "parameter '" + sig.name + "' is defined here",
              params_[p].location,
              {}}});
    }
  }
  // What an input's expression may read: t, the parameters, the inputs. The list of their names
  // is made only for a suggestion.
  auto is_known = [&](const std::string& name) {
    return name == "t" || is_param(name) || by_signal.count(name) != 0;
  };
  std::vector<std::string> known;
  auto known_names = [&]() -> const std::vector<std::string>& {
    if (known.empty()) {
      known.reserve(params_.size() + signals_.size() + 1);
      for (const ParamDecl& p : params_) known.push_back(p.name);
      for (const Signal& sig : signals_) known.push_back(sig.name);
      known.emplace_back("t");
    }
    return known;
  };
  // A source's value or a modulus may name an input no statement defines: the caller
  // supplies it (frequency responses, the library). One that is a near miss of a declared
  // name is most likely a typo, and is said so.
  std::vector<std::string> inputs;
  for (const Signal& sig : signals_) inputs.push_back(sig.name);
  for (const ElementDecl& d : elements_) {
    if (!d.value || !(is_source(d.kind) || is_modulated(d.kind))) continue;
    for (const std::string& name : d.value->symbols()) {
      if (is_known(name) || name.starts_with('@') || name.ends_with(')') ||
          name.size() < 3)
        continue;
      if (auto m = suggest(name, inputs)) {
        warnings_.push_back({Severity::kWarning,
                             "element '" + d.name + "' (" + std::string(kind_name(d.kind)) +
                                 "): '" + name +
                                 "' is not a parameter or an input, so it is "
                                 "left to the caller as an external input; did you mean '" +
                                 *m + "'?",
                             d.location,
                             {}});
      }
    }
  }
  auto deps = [](const Signal& sig) {
    std::set<std::string> d = sig.expression.symbols();
    if (!sig.source.empty()) d.insert(sig.source);
    return d;
  };
  for (const Signal& sig : signals_) {
    for (const std::string& name : deps(sig)) {
      if (is_known(name)) continue;
      std::string msg = "input '" + sig.name + "': unknown name '" + name +
                        "' (an input is an expression of t, "
                        "the parameters and other inputs)";
      if (auto m = suggest(name, known_names())) msg += "; did you mean '" + *m + "'?";
      error(msg, sig.location);
    }
  }
  // Cycles: depth-first over the signal references.
  // An explicit stack: a loop can write a chain of inputs far longer than the call stack.
  std::unordered_map<std::string, int> mark;  // 1 visiting, 2 done
  auto visit = [&](const Signal& root) {
    struct Frame {
      const Signal* signal;
      std::vector<std::string> deps;
      std::size_t next = 0;
    };
    std::vector<Frame> stack;
    mark[root.name] = 1;
    stack.push_back({&root, {}, 0});
    const std::set<std::string> root_deps = deps(root);
    stack.back().deps.assign(root_deps.begin(), root_deps.end());
    while (!stack.empty()) {
      Frame& f = stack.back();
      if (f.next == f.deps.size()) {
        mark[f.signal->name] = 2;
        stack.pop_back();
        continue;
      }
      const auto it = by_signal.find(f.deps[f.next++]);
      if (it == by_signal.end()) continue;
      int& m = mark[it->second->name];
      if (m == 2) continue;
      if (m == 1) return false;
      m = 1;
      const std::set<std::string> d = deps(*it->second);
      stack.push_back({it->second, {d.begin(), d.end()}, 0});
    }
    return true;
  };
  for (const Signal& sig : signals_) {
    if (mark[sig.name] == 0 && !visit(sig))
      error("input '" + sig.name + "' depends on itself", sig.location);
  }
  // A delay looks back: a negative one would read the signal ahead of time.
  for (const Signal& sig : signals_) {
    if (sig.kind != Signal::Kind::kDelay) continue;
    double delay = 0.0;
    try {
      delay = sig.expression.evaluate(
          [this](const std::string& name) { return known_parameter(name); });
    } catch (const EvaluationError&) {
      continue;  // a name that is not a parameter: reported at the delay's statement
    }
    if (!(delay >= 0.0)) {
      error("input '" + sig.name + "': the delay '" + sig.expression.to_string() + "' is " +
                format_number(delay) +
                " s; a delay must be zero or positive (it reads the signal's past)",
            sig.location);
    }
  }
  // A hold table jumps: the rate of a signal made from one does not exist.
  for (const Signal& sig : signals_) {
    if (sig.kind != Signal::Kind::kRate) continue;
    std::vector<std::string> todo{sig.source};
    std::set<std::string> seen;
    while (!todo.empty()) {
      const std::string name = todo.back();
      todo.pop_back();
      const auto it = by_signal.find(name);
      if (!seen.insert(name).second || it == by_signal.end()) continue;
      const Signal& s = *it->second;
      if (s.kind == Signal::Kind::kTable && s.table &&
          s.table->interpolation() == TimeTable::Interpolation::kHold) {
        error("input '" + sig.name + "': " +
                  (s.name == sig.source ? "the rate of the table '" + s.name + "'"
                                        : "the rate of '" + sig.source +
                                              "' needs the rate of "
                                              "the table '" +
                                              s.name + "'") +
                  ", which holds its values (interpolation = hold) and so jumps; a rate needs "
                  "interpolation = linear",
              sig.location);
        break;
      }
      if (s.kind == Signal::Kind::kExpression) {
        // step() and sign() jump where their argument crosses zero: a rate through them would
        // lose the impulse (their derivative is taken as 0), so it is refused.
        const std::string jump = first_jump(s.expression, [&](const std::string& n) {
          return n == "t" || by_signal.count(n) != 0;
        });
        if (!jump.empty()) {
          error("input '" + sig.name + "': " +
                    (s.name == sig.source
                         ? "the rate of '" + s.name + "'"
                         : "the rate of '" + sig.source + "' needs the rate of '" + s.name + "'") +
                    ", which jumps at '" + jump +
                    "' (its rate there is an impulse, which a signal cannot carry); write the "
                    "rate out as an input of its own, or smooth the jump (tanh, a ramp)",
                sig.location);
          break;
        }
      }
      if (s.kind == Signal::Kind::kRate) continue;  // a rate of a rate is refused on its own
      for (const std::string& n : deps(s)) todo.push_back(n);
    }
  }
}

// Road settings and table spans, once every parameter has its final value (after --set).
void Checker::recheck_roads_and_tables(double t_end) {
  // Road settings that are expressions of parameters take the parameters' final values, after
  // --set: `iso8608(speed = speed)` follows `--set speed=80 [km/h]`.
  if (!pending_road_.empty() && !overrides_.empty()) {
    std::unordered_map<std::string, double> values;
    for (ParamDecl& p : params_) values.emplace(p.name, parameter_value(p));
    for (const PendingRoadSetting& r : pending_road_) {
      const auto it = std::find_if(signals_.begin(), signals_.end(),
                                   [&](const Signal& sig) { return sig.name == r.signal; });
      if (it == signals_.end()) continue;
      double x = 0.0;
      try {
        x = r.value.evaluate(values);
      } catch (const EvaluationError& e) {
        error("iso8608 " + r.key + ": " + e.what(), r.where);
        continue;
      }
      if (!road_setting_fits(r.key, x, r.where)) continue;
      apply_road_setting(*it, r.key, x);
    }
    road_harmonics_ = 0;  // counted again with the settings' final values
    for (const Signal& sig : signals_) {
      if (sig.kind != Signal::Kind::kRoad) continue;
      validate_road(sig, sig.location);
      if (!(sig.speed > 0.0))
        error("iso8608: the speed must be positive, got " + std::to_string(sig.speed) + " m/s",
              sig.location);
    }
    throw_if_errors();
  }
  // Tables that do not extrapolate cover the simulation's span, from 0 to t_end.
  if (std::any_of(signals_.begin(), signals_.end(),
                  [](const Signal& sig) { return sig.kind == Signal::Kind::kTable; })) {
    std::unordered_map<std::string, double> values;
    for (ParamDecl& p : params_) values.emplace(p.name, parameter_value(p));
    for (Diagnostic& d : table_span_errors(signals_, values, 0.0, t_end))
      error(std::move(d.message), std::move(d.location));
  }
}

}  // namespace bondgraph
