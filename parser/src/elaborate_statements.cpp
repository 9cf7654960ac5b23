// elaborate(): one handler per kind of statement (elaborator.hpp).

#include <filesystem>

#include "elaborator.hpp"

namespace bondgraph::detail {

void Elaborator::on(const syntax::Statement& st, const syntax::Broken& b, const Scope& s) {
  if (!reported_.insert(&st).second) return;
  Diagnostic d = b.diagnostic;
  d.location.context = s.context;
  error(std::move(d.message), std::move(d.location), std::move(d.notes));
}

void Elaborator::on(const syntax::Statement& st, const syntax::Header& h, const Scope& s) {
  const int v = to_int(h.version).value_or(-1);
  if (*s.header_seen) {
    error("a second format line", in(st.location, s));
  } else if (v != kFormatVersion) {
    error("unsupported format version " + h.version + "; this bgsim reads version " +
              std::to_string(kFormatVersion),
          in(h.version_location, s));
  }
  *s.header_seen = true;
  out_.version = v;
}

void Elaborator::on(const syntax::Statement& st, const syntax::Include& inc, const Scope& s) {
  include(st, inc, s);
}

void Elaborator::on(const syntax::Statement& /*st*/, const syntax::Param& p, const Scope& s) {
  const auto name = resolve(p.name, s);
  Lowered v = value(*p.value, s);
  if (!name) return;
  if (*name == "pi") {
    error("'pi' is a built-in constant and cannot be redefined", in(p.name.location, s));
    return;
  }
  if (auto o = early_override(*name)) {  // the value of the --set, in the declared unit
    v.expression = std::move(o->expression);
    v.scale = o->scale;
  }
  std::shared_ptr<const elaborated::ParamRange> range;
  if (p.range) {
    auto r = std::make_shared<elaborated::ParamRange>();
    r->location = in(p.range->location, s);
    if (!p.range->low && !p.range->high) {
      error("parameter '" + *name + "': a range needs a bound: in LOW .., in .. HIGH or in LOW .. HIGH",
            r->location);
    }
    auto bound = [&](const std::optional<syntax::Value>& b) -> std::optional<elaborated::Bound> {
      if (!b) return std::nullopt;
      Lowered lowered = value(*b, s);
      return elaborated::Bound{lowered.scale == 1.0 ? std::move(lowered.expression)
                                                    : lowered.expression * lowered.scale,
                               lowered.unit, in(b->location, s)};
    };
    r->low = bound(p.range->low);
    r->high = bound(p.range->high);
    range = std::move(r);
  }
  declare_parameter(elaborated::Param{*name, std::move(v.expression), v.scale,
                                      in(p.name.location, s), v.unit, std::move(range)});
}

void Elaborator::on(const syntax::Statement& /*st*/, const syntax::Element& e, const Scope& s) {
  elaborated::Element d;
  d.kind = *kind_from_name(e.kind);
  const auto name = resolve(e.name, s);
  if (!name) return;
  d.name = *name;
  d.location = in(e.name.location, s);
  if (e.value) {
    Lowered v = value(*e.value, s);
    d.value = v.scale == 1.0 ? v.expression : v.expression * v.scale;
    d.unit = v.unit;
  } else if (e.law) {
    d.law_var = e.law_variable;
    d.law = lower(*e.law, s, Mode::kLaw);
  }
  emit(std::move(d));
}

void Elaborator::on(const syntax::Statement& /*st*/, const syntax::Bond& b, const Scope& s) {
  std::string bond_name;
  if (b.name) {
    const auto n = resolve(*b.name, s);
    if (!n) return;
    bond_name = *n;
  }
  std::vector<elaborated::Endpoint> ends;
  for (const syntax::Endpoint& ep : b.ends) {
    const auto element = resolve(ep.element, s);
    std::optional<std::string> port = std::string();
    if (ep.port) port = text_of(*ep.port, s, false);
    if (!element || !port) return;
    ends.push_back({*element, *port, in(ep.location, s)});
  }
  bool any_stroke = false;
  for (std::size_t k = 0; k + 1 < ends.size(); ++k) {
    elaborated::Bond bd;
    bd.tail = ends[k];
    bd.head = ends[k + 1];
    bd.location = bd.tail.location;
    const std::string& link = b.links[k];
    if (link != "->") {
      bd.hint.strength = b.fixed ? HintStrength::kFixed : HintStrength::kPreferred;
      // ->| puts the causal stroke at the head: the head receives the effort, the tail sets it.
      bd.hint.sets_effort = link == "->|";
      any_stroke = true;
    }
    if (!bond_name.empty() && ends.size() == 2) bd.name = bond_name;
    emit(std::make_unique<elaborated::Bond>(std::move(bd)));
  }
  if (b.fixed && !any_stroke) {
    error("'fixed' needs a causal stroke on the bond: write 'a ->| b' or 'a |-> b'",
          in(b.fixed_location, s));
  }
  if (!bond_name.empty() && ends.size() != 2) {
    error("a bond name names one bond; this chain has " + std::to_string(ends.size() - 1),
          in(b.name_location, s));
  }
}

void Elaborator::on(const syntax::Statement& /*st*/, const syntax::Hint& h, const Scope& s) {
  const auto element = resolve(h.element, s);
  if (!element) return;
  elaborated::Hint out{*element, h.causality, HintStrength::kPreferred, in(h.element.location, s)};
  if (h.strength == "fixed") out.strength = HintStrength::kFixed;
  if (h.strength == "indifferent") out.strength = HintStrength::kIndifferent;
  emit(std::move(out));
}

void Elaborator::on(const syntax::Statement& /*st*/, const syntax::Output& o, const Scope& s) {
  auto name = resolve(o.name, s);
  if (!name) return;
  // Outputs of an instance are named INSTANCE.NAME.
  if (!s.instance.empty()) name = s.instance + "." + *name;
  Expr e = lower(*o.expression, s);
  emit(elaborated::Output{std::move(*name), std::move(e), in(o.name.location, s)});
}

void Elaborator::on(const syntax::Statement& /*st*/, const syntax::Init& i, const Scope& s) {
  const auto name = resolve(i.name, s);
  Lowered v = value(*i.value, s);
  if (!name) return;
  emit(elaborated::Init{*name, v.expression * v.scale, in(i.name.location, s), v.unit});
}

void Elaborator::on(const syntax::Statement& /*st*/, const syntax::Input& i, const Scope& s) {
  const auto name = resolve(i.name, s);
  if (!name) return;
  if (InputOverride* o = input_override(*name)) {  // --input NAME=...: in this one's place
    o->used = true;
    reading_override_ = true;
    statement(o->statement, Scope{});
    reading_override_ = false;
    return;
  }
  auto in_ = std::make_unique<elaborated::Input>();
  elaborated::Input& sig = *in_;
  sig.name = *name;
  sig.location = in(i.name.location, s);
  sig.call_location = in(i.call_location, s);
  sig.command_line = reading_override_;
  if (i.unit) {
    std::tie(sig.unit_scale, sig.unit_dimension) = unit(*i.unit, s);
    sig.has_unit = true;
    sig.unit_location = in(i.unit->location, s);
  }
  const auto setting = [&](const syntax::Setting& st) {
    elaborated::Setting out;
    out.name = st.key;
    out.location = in(st.location, s);
    if (st.quoted) {
      const auto text = text_of(*st.quoted, s, true);
      out.text = "\"" + text.value_or(st.quoted->text) + "\"";
      out.quoted = true;
    } else {
      Lowered v = value(*st.value, s);
      out.expression = std::move(v.expression);
      out.scale = v.scale;
      out.unit = v.unit;
      out.text = st.value->text;
    }
    return out;
  };
  switch (i.form) {
    case syntax::Input::Form::kRoad:
      sig.form = elaborated::Input::Form::kRoad;
      for (const syntax::Setting& st : i.settings) sig.settings.push_back(setting(st));
      break;
    case syntax::Input::Form::kTable: {
      sig.form = elaborated::Input::Form::kTable;
      const auto file = text_of(i.table_file, s, true);
      if (!file) return;
      sig.table_file = *file;
      sig.file_location = in(i.table_file.location, s);
      sig.table_path =
          (std::filesystem::path(s.file).parent_path() / *file).lexically_normal().string();
      for (const syntax::Setting& st : i.settings) sig.settings.push_back(setting(st));
      break;
    }
    case syntax::Input::Form::kExpression: {
      const syntax::Expr& e = *i.expression;
      if (e.kind == syntax::Expr::Kind::kCall && (e.text == "delay" || e.text == "rate")) {
        sig.form = e.text == "delay" ? elaborated::Input::Form::kDelay
                                     : elaborated::Input::Form::kRate;
        sig.call_location = in(e.location, s);
        for (const syntax::Expr& a : e.operands) {
          sig.arguments.push_back(lower(a, s));
          sig.argument_locations.push_back(in(a.location, s));
        }
      } else {
        sig.expression = lower(e, s);
      }
      break;
    }
  }
  emit(std::move(in_));
}

void Elaborator::on(const syntax::Statement& /*st*/, const syntax::Simulate& sim, const Scope& s) {
  auto out = std::make_unique<elaborated::Simulate>();
  for (const syntax::Setting& st : sim.settings) {
    elaborated::Setting sd;
    sd.name = st.key;
    sd.location = in(st.key_location, s);
    sd.text = st.value->text;
    Lowered v = value(*st.value, s);
    sd.expression = std::move(v.expression);
    sd.scale = v.scale;
    sd.unit = v.unit;
    out->settings.push_back(std::move(sd));
  }
  emit(std::move(out));
}

void Elaborator::on(const syntax::Statement& st, const syntax::Submodel& sub, const Scope& s) {
  if (sub.name.empty()) return;  // a header that does not parse, reported: never defined
  const SourceLocation where = in(st.location, s);
  if (!sub.closed) {
    error("submodel '" + sub.name + "' has no 'end'", where);
    return;
  }
  report_broken(sub.body, s);
  if (const auto it = submodels_.find(sub.name); it != submodels_.end()) {
    error("duplicate submodel '" + sub.name + "'", where,
          {{Severity::kNote, "'" + sub.name + "' first defined here", it->second.location, {}}});
  }
  SubmodelDef def{&sub, where, s.file, {}};
  for (const auto& p : sub.parameters) def.locals.names.insert(p.name);
  def.locals.declare_all(sub.body);
  submodels_[sub.name] = std::move(def);
}

void Elaborator::on(const syntax::Statement& st, const syntax::For& loop, const Scope& s) {
  if (loop.variable.empty()) return;  // a header that does not parse, reported
  const SourceLocation where = in(st.location, s);
  if (!loop.closed) {
    error("for loop '" + loop.variable + "' has no 'end'", where);
    return;
  }
  const std::string& var = loop.variable;
  {
    std::vector<Diagnostic> notes;
    std::string problem;
    if (kReservedWords.count(var) != 0) {
      problem = "'" + var + "' is a word of the language";
    } else if (const elaborated::Param* p = declared(var)) {
      problem = "'" + var + "' is a parameter";
      notes.push_back({Severity::kNote, "'" + var + "' is declared here", p->location, {}});
    } else {
      for (std::size_t k = 0; k < s.loops.size(); ++k) {
        if (s.loops[k].first != var) continue;
        problem = "'" + var + "' is the variable of an enclosing loop";
        notes.push_back({Severity::kNote, "the enclosing loop", s.loop_locations[k], {}});
      }
    }
    if (!problem.empty()) {
      error("loop variable '" + var + "': " + problem + "; choose another name",
            in(loop.variable_location, s), std::move(notes));
      return;
    }
  }
  report_broken(loop.body, s);
  if (s.loops.size() >= kMaxLoopDepth) {
    error("for loops nested more than 16 deep", where);
    return;
  }
  const std::string what = "for " + var;
  const std::string unknown = "is not a parameter declared before this line";
  const auto first =
      constant(*loop.first, s, what, in(loop.first->location, s), unknown);
  const auto last = constant(*loop.last, s, what, in(loop.last->location, s), unknown);
  if (!first || !last) return;
  for (const auto& [bound, at] :
       {std::pair{*first, loop.first->location}, {*last, loop.last->location}}) {
    if (bound != std::floor(bound) || std::abs(bound) > 1e9) {
      error(what + ": the bound " + format_number(bound) +
                (std::abs(bound) > 1e9 ? " is out of range (at most 10^9 in size)"
                                       : " is not a whole number"),
            in(at, s));
      return;
    }
  }
  const auto from = static_cast<long long>(*first);
  const auto to = static_cast<long long>(*last);
  if (to < from) return;  // an empty range: no iteration
  const auto count = static_cast<std::size_t>(to - from + 1);
  const std::size_t budget = options_.limits.max_statements;
  const std::size_t per_iteration =
      std::max<std::size_t>(fewest_statements(loop.body, s, budget + 1), 1);
  if (count > budget / per_iteration || statements_ + count * per_iteration > budget) {
    fatal(what + " = " + std::to_string(from) + " .. " + std::to_string(to) + ": " +
              std::to_string(count) + " iterations of " +
              (per_iteration > budget ? "more than " + std::to_string(budget)
                                      : "at least " + std::to_string(per_iteration)) +
              " statements each are more than the " + std::to_string(budget) +
              " statements a model may expand to (the limit is ParseLimits::max_statements; "
              "bgsim --limit statements=N)",
          where);
  }
  // A model too large for this machine is refused before it is built, with its estimated size.
  const std::uintmax_t memory = memory_limit();
  const auto statements = static_cast<double>(statements_ + count * per_iteration);
  const double need = statements * static_cast<double>(ParseLimits::kBytesPerStatement);
  if (need > static_cast<double>(memory)) {
    auto gb = [](double bytes) { return format_number(std::round(bytes / 1e8) / 10.0) + " GB"; };
    fatal(what + " = " + std::to_string(from) + " .. " + std::to_string(to) +
              " makes the model at least " + format_number(statements) +
              " statements, which need about " + gb(need) + " to build and check (" +
              std::to_string(ParseLimits::kBytesPerStatement) +
              " bytes a statement at least); the limit is " + gb(static_cast<double>(memory)) +
              (options_.limits.max_memory_bytes == 0 ? ", this machine's memory" : "") +
              " (ParseLimits::max_memory_bytes; bgsim --limit memory=BYTES)",
          where);
  }
  Scope iteration = s;
  iteration.loops.emplace_back(var, 0);
  iteration.loop_locations.push_back(where);
  for (long long v = from; v <= to; ++v) {
    iteration.loops.back().second = v;
    iteration.context = std::make_shared<const Instantiation>(
        Instantiation{"in iteration " + var + " = " + std::to_string(v), where});
    walk(loop.body, iteration);
  }
}

std::size_t Elaborator::fewest_statements(const std::vector<syntax::Statement>& body,
                                          const Scope& s, std::size_t cap, int depth) {
  std::size_t n = 0;
  for (const syntax::Statement& b : body) {
    std::size_t here = 1;  // a statement, an instance (its submodel is counted when it expands)
    if (const auto* bond = std::get_if<syntax::Bond>(&b.node)) {
      here = std::max<std::size_t>(bond->links.size(), 1);  // a chain: a statement per link
    } else if (const auto* inner = std::get_if<syntax::For>(&b.node);
               inner != nullptr && inner->first && inner->last &&
               depth < static_cast<int>(kMaxLoopDepth)) {  // a broken header has no bounds
      const auto first = known_constant(*inner->first, s);
      const auto last = known_constant(*inner->last, s);
      if (first && last && *first == std::floor(*first) && *last == std::floor(*last) &&
          std::abs(*first) <= 1e9 && std::abs(*last) <= 1e9) {
        const auto count = *last < *first ? 0 : static_cast<std::size_t>(*last - *first + 1);
        const std::size_t each = fewest_statements(inner->body, s, cap, depth + 1);
        here = each != 0 && count > cap / each ? cap : count * each;
      }
    }
    n = std::min(cap, n + here);
  }
  return n;
}

void Elaborator::on(const syntax::Statement& st, const syntax::Instance& inst, const Scope& s) {
  const SourceLocation where = in(st.location, s);
  const auto name = resolve(inst.name, s);
  if (!name) return;
  const auto it = submodels_.find(inst.submodel);
  if (it == submodels_.end()) {
    std::vector<std::string> names;
    for (const auto& [n, unused] : submodels_) names.push_back(n);
    std::string msg = "unknown submodel '" + inst.submodel + "'";
    if (auto m = suggest(inst.submodel, names)) msg += "; did you mean '" + *m + "'?";
    error(msg + " (submodels are defined before use: submodel NAME(...) ... end)", where);
    return;
  }
  {
    // "s0 → s1 → s2": the submodels from the outermost, this one last.
    std::vector<std::string_view> chain{inst.submodel};
    bool recursive = false;
    for (const SubmodelChain* c = s.submodels.get(); c != nullptr; c = c->outer.get()) {
      chain.push_back(c->name);
      if (c->name == inst.submodel) {
        recursive = true;
        break;
      }
    }
    if (recursive || s.depth >= kMaxInstanceDepth) {
      std::string path;
      for (auto c = chain.rbegin(); c != chain.rend(); ++c) {
        path += (path.empty() ? "" : " -> ") + std::string(*c);
      }
      error(recursive ? "instance '" + *name + "': submodel '" + inst.submodel +
                            "' contains itself (" + path + "); a submodel cannot be recursive"
                      : "instance '" + *name + "': submodels nested more than " +
                            std::to_string(kMaxInstanceDepth) + " deep (" + path + ")",
            where);
      return;
    }
  }
  if (auto [prev, fresh] = out_.instances.emplace(*name, where); !fresh) {
    error("duplicate instance '" + *name + "'", where,
          {{Severity::kNote, "'" + *name + "' first defined here", prev->second, {}}});
    return;
  }
  if (out_.instances.size() > options_.limits.max_instances) {
    fatal("instances and loops expand to more than " +
              std::to_string(options_.limits.max_instances) +
              " instances; a model this large is more likely a mistake in nesting (the limit "
              "is ParseLimits::max_instances; bgsim --limit instances=N)",
          where);
  }
  const SubmodelDef& sub = it->second;
  const std::string& sub_name = inst.submodel;
  std::map<std::string, const syntax::Instance::Argument*> args;
  std::vector<std::string> known;
  for (const auto& p : sub.syntax->parameters) known.push_back(p.name);
  for (const syntax::Instance::Argument& a : inst.arguments) {
    if (std::find(known.begin(), known.end(), a.name) == known.end()) {
      std::string msg = "instance '" + *name + "': submodel '" + sub_name +
                        "' has no parameter '" + a.name + "'";
      if (auto m = suggest(a.name, known)) msg += "; did you mean '" + *m + "'?";
      error(msg, where,
            {{Severity::kNote, "'" + sub_name + "' is defined here", sub.location, {}}});
      continue;
    }
    args[a.name] = &a;
  }
  bool header = true;
  Scope body;
  body.file = sub.file;
  body.instance = *name;
  body.prefix = *name + "_";
  body.locals = &sub.locals;
  body.header_seen = &header;
  body.depth = s.depth + 1;
  body.submodels = std::make_shared<const SubmodelChain>(SubmodelChain{sub_name, s.submodels});
  body.context = std::make_shared<const Instantiation>(
      Instantiation{"in instance '" + *name + "' of submodel '" + sub_name + "'", where});
  // The parameters: arguments are read where the instance stands, defaults in the submodel.
  for (const auto& p : sub.syntax->parameters) {
    const auto a = args.find(p.name);
    if (a == args.end() && !p.fallback) {
      error("instance '" + *name + "': submodel '" + sub_name + "' needs the parameter '" +
                p.name + "'",
            where, {{Severity::kNote, "'" + sub_name + "' is defined here", sub.location, {}}});
      continue;
    }
    const std::string full_name = body.prefix + p.name;
    Lowered v = a != args.end() ? value(a->second->value, s) : value(*p.fallback, body);
    const SourceLocation at =
        a != args.end() ? in(a->second->location, s) : in(p.location, body);
    if (auto o = early_override(full_name)) {
      v.expression = std::move(o->expression);
      v.scale = o->scale;
    }
    declare_parameter(
        elaborated::Param{full_name, std::move(v.expression), v.scale, at, v.unit, nullptr});
  }
  walk(sub.syntax->body, body);
}

void Elaborator::on(const syntax::Statement& st, const syntax::Port& port, const Scope& s) {
  if (s.locals == nullptr) {
    error("'port' names the ports of a submodel, in its body", in(st.location, s));
    return;
  }
  for (const syntax::Template& t : port.names) {
    const auto raw = text_of(t, s, false);
    if (!raw) continue;
    if (!s.locals->contains(*raw)) {
      error("submodel '" + submodel_of(s) + "': port '" + *raw + "' is not one of its elements",
            in(t.location, s));
      continue;
    }
    out_.instance_ports[s.instance][*raw] = s.prefix + *raw;
  }
}

// The name of the submodel an instance scope instantiates (from its context's description).
std::string Elaborator::submodel_of(const Scope& s) {
  const Instantiation* c = s.context.get();
  while (c != nullptr && c->description.rfind("in instance ", 0) != 0)
    c = c->location.context.get();
  if (c == nullptr) return {};
  const std::string& d = c->description;
  const std::size_t open = d.rfind(" '");
  return d.substr(open + 2, d.size() - open - 3);
}

}  // namespace bondgraph::detail

namespace bondgraph::detail {

void Elaborator::on(const syntax::Statement& st, const syntax::Field& f, const Scope& s) {
  const auto name = resolve(f.name, s);
  if (!name) return;
  elaborated::Element d;
  d.kind = f.kind == "C"    ? ElementKind::kCField
           : f.kind == "I"  ? ElementKind::kIField
           : f.kind == "IC" ? ElementKind::kICField
                            : ElementKind::kRField;
  d.name = *name;
  d.location = in(f.name.location, s);
  static const std::vector<std::pair<std::string, FieldLaw::Form>> kForms = {
      {"stiffness", FieldLaw::Form::kStiffness},     {"compliance", FieldLaw::Form::kCompliance},
      {"mass", FieldLaw::Form::kMass},               {"inverse_mass", FieldLaw::Form::kInverseMass},
      {"resistance", FieldLaw::Form::kResistance},   {"conductance", FieldLaw::Form::kConductance},
      {"energy", FieldLaw::Form::kEnergy}};
  const auto form = std::find_if(kForms.begin(), kForms.end(),
                                 [&](const auto& entry) { return entry.first == f.form; });
  const std::string who = f.kind + " field '" + *name + "'";
  if (form == kForms.end()) {
    std::vector<std::string> names;
    for (const auto& entry : kForms) names.push_back(entry.first);
    std::string msg = who + ": unknown form '" + f.form + "'";
    if (auto m = suggest(f.form, names)) msg += "; did you mean '" + *m + "'?";
    error(msg + " (forms: stiffness, compliance, mass, inverse_mass, resistance, conductance, "
                "energy)",
          in(f.form_location, s));
    return;
  }
  if (form->second == FieldLaw::Form::kEnergy) {
    if (!f.energy || f.kind == "R") {
      error(who + ": " +
                (f.kind == "R" ? std::string("an R-field takes a matrix: resistance = [[...]] or "
                                             "conductance = [[...]]")
                               : std::string("an energy is an expression, not a matrix")),
            in(f.form_location, s));
      return;
    }
    if (f.ports.empty()) {
      error(who + ": a field given by its energy names its ports, which the energy reads as " +
                (f.kind == "C"   ? "q1, q2, ..."
                 : f.kind == "I" ? "p1, p2, ..."
                                 : "p1 or q1, p2 or q2, ...") +
                ": " + f.kind +
                " field " + f.name.text + " ports (a, b) : energy = ...",
            in(f.form_location, s));
      return;
    }
    Expr energy = lower(*f.energy, s, Mode::kEnergy);
    d.field = std::make_unique<FieldLaw>(
        FieldLaw::from_energy(std::move(energy), f.ports.size(), f.ports));
  } else {
    if (f.matrix.empty()) {
      error(who + ": the " + f.form + " is a matrix, written by rows: [[a, b], [c, d]]",
            in(f.form_location, s));
      return;
    }
    std::vector<std::vector<Expr>> rows;
    for (const auto& row : f.matrix) {
      std::vector<Expr> entries;
      for (const syntax::Expr& e : row) entries.push_back(lower(e, s));
      rows.push_back(std::move(entries));
    }
    if (!f.ports.empty() && f.ports.size() != rows.size()) {
      error(who + " names " + std::to_string(f.ports.size()) + " ports, but its " + f.form +
                " has " + std::to_string(rows.size()) + " rows",
            in(st.location, s));
      return;
    }
    d.field = std::make_unique<FieldLaw>(FieldLaw::linear(form->second, std::move(rows), f.ports));
  }
  emit(std::move(d));
}

}  // namespace bondgraph::detail
