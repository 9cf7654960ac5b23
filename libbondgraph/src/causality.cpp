#include "bondgraph/causality.hpp"

#include <algorithm>
#include <cassert>
#include <map>
#include <numeric>
#include <set>
#include <string_view>

namespace bondgraph {

const char* to_string(CausalityClass c) {
  switch (c) {
    case CausalityClass::kIntegral: return "integral";
    case CausalityClass::kDerivative: return "derivative";
    case CausalityClass::kAlgebraicLoop: return "algebraic loop";
    case CausalityClass::kConflict: return "conflict";
  }
  return "conflict";
}

namespace {

// Choices made in later phases are the arbitrary ones that make algebraic loops.
enum class Phase : std::uint8_t { kUnassigned, kFixed, kPreferred, kStorage, kLoop };

std::string junction_word(ElementKind k) {
  return k == ElementKind::kZero ? "0-junction" : "1-junction";
}

// Where a conflict is reported, in words: "0-junction 'J'", "TF 'lever'", "Se 'S'".
std::string place(const BondGraph& g, ElementId e) {
  const Element& el = g.element(e);
  if (is_junction(el.kind)) return junction_word(el.kind) + " '" + el.name + "'";
  return std::string(kind_name(el.kind)) + " '" + el.name + "'";
}

class Assigner {
 public:
  explicit Assigner(const BondGraph& g)
      : g_(g),
        setter_(g.num_bonds(), kInvalidId),
        cause_(g.num_bonds()),
        phase_(g.num_bonds(), Phase::kUnassigned),
        unassigned_(g.num_elements()),
        strong_(g.num_elements(), 0),
        effort_out_(g.num_elements(), 0),
        open_xor_(g.num_elements(), 0),
        first_strong_(g.num_elements(), kInvalidId),
        second_strong_(g.num_elements(), kInvalidId),
        last_assigned_(g.num_elements(), kInvalidId),
        conflicted_(g.num_elements(), false) {
    for (ElementId e = 0; e < g.num_elements(); ++e) {
      auto bonds = g.bonds_of(e);
      unassigned_[e] = static_cast<std::uint32_t>(bonds.size());
      for (BondId b : bonds) open_xor_[e] ^= b;
    }
  }

  CausalityResult run() {
    const auto& elements = g_.elements();
    // 1. Sources, then fixed hints.
    for (ElementId e = 0; e < elements.size(); ++e) {
      if (!is_source(elements[e].kind)) continue;
      const BondId b = g_.bonds_of(e)[0];
      choose(b, is_effort_source(elements[e].kind) ? e : other(b, e), {CauseKind::kSource, e},
             Phase::kFixed);
    }
    apply_hints(HintStrength::kFixed, CauseKind::kFixedHint, Phase::kFixed);
    // 2. Preferred hints.
    apply_hints(HintStrength::kPreferred, CauseKind::kPreferredHint, Phase::kPreferred);
    // 3. Integral causality on each remaining storage element.
    for (ElementId e = 0; e < elements.size(); ++e) {
      if (!is_storage(elements[e].kind) ||
          elements[e].hint.strength == HintStrength::kIndifferent) {
        continue;
      }
      const BondId b = g_.bonds_of(e)[0];
      choose(b, integral_setter(b, e), {CauseKind::kStorage, e}, Phase::kStorage);
    }
    // ... and the storage fields: a field takes any causality on any port (a linear one by
    // block inversion). First every field whose ports are all still open takes integral
    // causality on all of them, so that fields sharing junctions alternate, one whole in
    // integral causality and its neighbour in derivative causality. Taken port by port in
    // order, each field of a chain (finite elements sharing nodes) would instead be mixed and
    // pass its neighbour's flows on through its matrix, and rounding would grow along the
    // chain as the product of those blocks (1.77 per Hermite element).
    for (ElementId e = 0; e < elements.size(); ++e) {
      if (!is_storage_field(elements[e].kind) || unassigned_[e] != g_.bonds_of(e).size()) {
        continue;
      }
      for (BondId b : g_.bonds_of(e)) {
        choose(b, field_integral_setter(b, e), {CauseKind::kStorage, e}, Phase::kStorage);
      }
    }
    // Then each port still open, one by one like one-ports.
    for (ElementId e = 0; e < elements.size(); ++e) {
      if (!is_storage_field(elements[e].kind)) continue;
      for (BondId b : g_.bonds_of(e)) {
        choose(b, field_integral_setter(b, e), {CauseKind::kStorage, e}, Phase::kStorage);
      }
    }
    // 4. Remaining R elements and R-field ports: each choice here means an algebraic loop.
    for (ElementId e = 0; e < elements.size(); ++e) {
      if (elements[e].kind != ElementKind::kRField) continue;
      const bool conductance = elements[e].field.form == FieldLaw::Form::kConductance;
      for (BondId b : g_.bonds_of(e)) {
        choose(b, conductance ? other(b, e) : e, {CauseKind::kResistor, e}, Phase::kLoop);
      }
    }
    for (ElementId e = 0; e < elements.size(); ++e) {
      if (elements[e].kind != ElementKind::kR ||
          elements[e].hint.strength == HintStrength::kIndifferent) {
        continue;
      }
      const BondId b = g_.bonds_of(e)[0];
      choose(b, resistor_setter(b, e), {CauseKind::kResistor, e}, Phase::kLoop);
    }
    // 5. Indifferent elements, then any bond still open (junction structure alone decides nothing).
    for (ElementId e = 0; e < elements.size(); ++e) {
      if (elements[e].hint.strength != HintStrength::kIndifferent) continue;
      const BondId b = g_.bonds_of(e)[0];
      const bool storage = is_storage(elements[e].kind);
      choose(b, storage ? integral_setter(b, e) : resistor_setter(b, e),
             {storage ? CauseKind::kStorage : CauseKind::kResistor, e},
             storage ? Phase::kStorage : Phase::kLoop);
    }
    for (BondId b = 0; b < g_.num_bonds(); ++b) {
      choose(b, g_.bond(b).tail, {CauseKind::kArbitrary, kInvalidId}, Phase::kLoop);
    }
    return finish();
  }

 private:
  ElementId other(BondId b, ElementId e) const { return g_.bond(b).other(e); }

  ElementId integral_setter(BondId b, ElementId e) const {
    return g_.element(e).kind == ElementKind::kC ? e : other(b, e);
  }
  // A field's displacement port in integral causality sets the effort (e from q), its momentum
  // port the flow (f from p).
  ElementId field_integral_setter(BondId b, ElementId e) const {
    const Element& el = g_.element(e);
    return el.field.momentum_port(el.kind, field_port_index(g_.port_of(b, e))) ? other(b, e) : e;
  }
  ElementId resistor_setter(BondId b, ElementId e) const {
    const Element& el = g_.element(e);
    if (el.hint.active()) return el.hint.sets_effort ? e : other(b, e);
    // A law written as f = φ(e) is explicit in conductance causality; everything else in
    // resistance.
    return el.law.form == ConstitutiveLaw::Form::kFlowOf ? other(b, e) : e;
  }

  void apply_hints(HintStrength strength, CauseKind kind, Phase phase) {
    for (ElementId e = 0; e < g_.num_elements(); ++e) {
      const Element& el = g_.element(e);
      if (el.hint.strength != strength) continue;
      const BondId b = g_.bonds_of(e)[0];
      choose(b, el.hint.sets_effort ? e : other(b, e), {kind, e}, phase);
    }
    for (BondId b = 0; b < g_.num_bonds(); ++b) {
      const Bond& bond = g_.bond(b);
      if (bond.hint.strength != strength) continue;
      choose(b, bond.hint.sets_effort ? bond.tail : bond.head, {kind, kInvalidId}, phase);
    }
  }

  // A direct choice: taken if the bond is open, checked against a fixed demand otherwise.
  void choose(BondId b, ElementId setter, BondCause cause, Phase phase) {
    if (setter_[b] == kInvalidId) {
      assign(b, setter, cause, phase);
      propagate();
    } else if (setter_[b] != setter && cause.kind == CauseKind::kFixedHint) {
      conflict_against(b, setter, cause);
    }
  }

  void assign(BondId b, ElementId setter, BondCause cause, Phase phase) {
    assert(setter_[b] == kInvalidId);
    setter_[b] = setter;
    cause_[b] = cause;
    phase_[b] = phase;
    const Bond& bond = g_.bond(b);
    for (ElementId e : {bond.tail, bond.head}) {
      --unassigned_[e];
      open_xor_[e] ^= b;
      last_assigned_[e] = b;
      const ElementKind k = g_.element(e).kind;
      if (setter == e) ++effort_out_[e];
      const bool strong =
          (k == ElementKind::kZero && setter != e) || (k == ElementKind::kOne && setter == e);
      if (strong) {
        if (++strong_[e] == 1) {
          first_strong_[e] = b;
        } else if (strong_[e] == 2) {
          second_strong_[e] = b;
        }
      }
      work_.push_back(e);
    }
  }

  void propagate() {
    while (!work_.empty()) {
      const ElementId e = work_.back();
      work_.pop_back();
      visit(e);
    }
  }

  // Applies the causal rule of `e` to what is known of its bonds.
  void visit(ElementId e) {
    if (conflicted_[e]) return;
    const Element& el = g_.element(e);
    const ElementKind k = el.kind;
    if (is_junction(k)) {
      const bool zero = k == ElementKind::kZero;
      if (strong_[e] > 1) {
        junction_conflict(e, {first_strong_[e], second_strong_[e]});
      } else if (strong_[e] == 1 && unassigned_[e] > 0) {
        const BondCause cause{CauseKind::kPropagated, e, first_strong_[e]};
        for (BondId b : g_.bonds_of(e)) {
          if (setter_[b] == kInvalidId)
            assign(b, zero ? e : other(b, e), cause, phase_[first_strong_[e]]);
        }
      } else if (strong_[e] == 0 && unassigned_[e] == 1) {
        const BondId b = open_xor_[e];
        const BondId from = last_assigned_[e];
        assign(b, zero ? other(b, e) : e, {CauseKind::kPropagated, e, from}, phase_[from]);
      } else if (strong_[e] == 0 && unassigned_[e] == 0) {
        auto bonds = g_.bonds_of(e);
        junction_conflict(e, {bonds.begin(), bonds.end()});
      }
    } else if (is_two_port(k)) {
      const auto bonds = g_.bonds_of(e);
      if (unassigned_[e] == 1) {
        const BondId open = open_xor_[e];
        const BondId known = bonds[0] == open ? bonds[1] : bonds[0];
        const bool out_on_known = setter_[known] == e;
        // TF: effort in on one port, out on the other. GY: in on both, or out on both.
        const bool out_on_open = is_transformer(k) ? !out_on_known : out_on_known;
        assign(open, out_on_open ? e : other(open, e), {CauseKind::kPropagated, e, known},
               phase_[known]);
      } else if (unassigned_[e] == 0) {
        const bool ok = is_transformer(k) ? effort_out_[e] == 1 : effort_out_[e] != 1;
        if (!ok) two_port_conflict(e);
      }
    } else if (is_source(k)) {
      const BondId b = g_.bonds_of(e)[0];
      if (setter_[b] == kInvalidId) return;
      const bool wants_effort_out = is_effort_source(k);
      if ((setter_[b] == e) != wants_effort_out) {
        conflicted_[e] = true;
        conflict_against(b, wants_effort_out ? e : other(b, e),
                         {CauseKind::kSource, e, kInvalidId});
      }
    }
  }

  // The element whose own choice started the chain that gave `b` its causality.
  std::pair<ElementId, BondId> root(BondId b) const {
    while (cause_[b].kind == CauseKind::kPropagated) b = cause_[b].from;
    return {cause_[b].via, b};
  }

  std::string describe_origin(BondId b) const {
    auto [origin, first] = root(b);
    if (origin == kInvalidId) {
      return cause_[first].kind == CauseKind::kArbitrary
                 ? "an arbitrary choice on bond '" + g_.bond(first).name + "'"
                 : "the hint on bond '" + g_.bond(first).name + "'";
    }
    return g_.describe_element(origin);
  }

  std::string suggest(const std::vector<ElementId>& origins) const {
    auto all = [&](auto pred) {
      return !origins.empty() && std::all_of(origins.begin(), origins.end(), [&](ElementId o) {
        return o != kInvalidId && pred(g_.element(o));
      });
    };
    if (all([](const Element& e) { return e.kind == ElementKind::kI; })) {
      return "the inertias are rigidly joined: put a compliance (C) between them, or drop the "
             "fixed hint so that one of them takes derivative causality";
    }
    if (all([](const Element& e) { return e.kind == ElementKind::kC; })) {
      return "the compliances are joined with nothing between them: put a resistance (R) or an "
             "inertia (I) between them, or drop the fixed hint so that one of them takes "
             "derivative causality";
    }
    if (all([](const Element& e) { return is_effort_source(e.kind); })) {
      return "two effort sources cannot both impose the effort: remove one, or put a resistance "
             "(R) "
             "or an inertia (I) between them";
    }
    if (all([](const Element& e) { return is_source(e.kind) && !is_effort_source(e.kind); })) {
      return "two flow sources cannot both impose the flow: remove one, or put a resistance (R) "
             "or a compliance (C) between them";
    }
    if (all([](const Element& e) { return is_source(e.kind); })) {
      return "these sources fix both the effort and the flow of one port: remove one, or put a "
             "storage or R element between them";
    }
    if (std::any_of(origins.begin(), origins.end(), [](ElementId o) { return o == kInvalidId; })) {
      return "a fixed hint on a bond contradicts the rest of the graph: make it preferred or drop "
             "it";
    }
    return "check the hints and sources that meet here; a storage or R element between them "
           "usually "
           "resolves it";
  }

  void record(CausalityConflict c) { conflicts_.push_back(std::move(c)); }

  // Two bonds at a junction both impose its common variable, or none does.
  void junction_conflict(ElementId e, std::vector<BondId> bonds) {
    conflicted_[e] = true;
    const Element& el = g_.element(e);
    const bool zero = el.kind == ElementKind::kZero;
    const std::string var = zero ? "effort" : "flow";
    CausalityConflict c;
    c.where = e;
    c.bonds = bonds;
    for (BondId b : bonds) c.origins.push_back(root(b).first);
    c.rule = "a " + junction_word(el.kind) + " takes its " + var + " from exactly one bond";
    std::string names;
    for (BondId b : bonds) names += (names.empty() ? "" : ", ") + g_.bond(b).name;
    if (strong_[e] > 1) {
      c.message = "causality conflict at " + place(g_, e) + ": both " + describe_origin(bonds[0]) +
                  " and " + describe_origin(bonds[1]) + " impose " + var + " (bonds " + names + ")";
    } else {
      c.message = "causality conflict at " + place(g_, e) + ": no bond sets its " + var +
                  " (bonds " + names + " all take it from the junction)";
    }
    c.suggestion = suggest(c.origins);
    record(std::move(c));
  }

  void two_port_conflict(ElementId e) {
    conflicted_[e] = true;
    const Element& el = g_.element(e);
    auto bonds = g_.bonds_of(e);
    CausalityConflict c;
    c.where = e;
    c.bonds = {bonds.begin(), bonds.end()};
    for (BondId b : bonds) c.origins.push_back(root(b).first);
    const std::string both = effort_out_[e] == 0 ? "enters on both ports" : "leaves on both ports";
    if (is_transformer(el.kind)) {
      c.rule = "a " + std::string(kind_name(el.kind)) +
               " passes effort through: it takes effort in on exactly one port";
      c.message = "causality conflict at " + place(g_, e) + ": effort " + both + " (" +
                  describe_origin(bonds[0]) + " on bond '" + g_.bond(bonds[0]).name + "', " +
                  describe_origin(bonds[1]) + " on bond '" + g_.bond(bonds[1]).name + "')";
    } else {
      c.rule = "a " + std::string(kind_name(el.kind)) +
               " turns flow into effort: it takes effort in on both ports or on neither";
      c.message = "causality conflict at " + place(g_, e) + ": effort enters on one port and " +
                  "leaves on the other (" + describe_origin(bonds[0]) + " on bond '" +
                  g_.bond(bonds[0]).name + "', " + describe_origin(bonds[1]) + " on bond '" +
                  g_.bond(bonds[1]).name + "')";
    }
    c.suggestion = suggest(c.origins);
    record(std::move(c));
  }

  // A demand on bond `b` (a source's or a fixed hint's, described by `demand`) that its present
  // causality contradicts. Reported where the contradicting causality came from.
  void conflict_against(BondId b, ElementId wanted_setter, BondCause demand) {
    const BondCause& got = cause_[b];
    const std::string demander = demand.via != kInvalidId
                                     ? g_.describe_element(demand.via)
                                     : "the fixed hint on bond '" + g_.bond(b).name + "'";
    if (got.kind == CauseKind::kPropagated) {
      const ElementId at = got.via;
      const Element& el = g_.element(at);
      if (conflicted_[at]) return;  // already reported there
      conflicted_[at] = true;
      CausalityConflict c;
      c.where = at;
      c.bonds = {got.from, b};
      c.origins = {root(got.from).first, demand.via};
      const std::string bonds = " (bonds " + g_.bond(got.from).name + ", " + g_.bond(b).name + ")";
      const std::string here = "causality conflict at " + place(g_, at) + ": ";
      if (is_junction(el.kind)) {
        const bool zero = el.kind == ElementKind::kZero;
        const std::string var = zero ? "effort" : "flow";
        c.rule = "a " + junction_word(el.kind) + " takes its " + var + " from exactly one bond";
        // Would the demanded causality make `b` a second strong bond, or leave none?
        const bool demand_strong = zero ? wanted_setter != at : wanted_setter == at;
        c.message = demand_strong
                        ? here + "both " + describe_origin(got.from) + " and " + demander +
                              " impose " + var + bonds
                        : here + "no bond sets its " + var + " (" + describe_origin(got.from) +
                              " and " + demander + " both take it from the junction)" + bonds;
      } else {
        c.rule = is_transformer(el.kind) ? "a " + std::string(kind_name(el.kind)) +
                                               " takes effort in on exactly one port"
                                         : "a " + std::string(kind_name(el.kind)) +
                                               " takes effort in on both ports or on neither";
        const ElementId first = c.origins[0];
        const bool same_sources = first != kInvalidId && demand.via != kInvalidId &&
                                  is_source(g_.element(first).kind) &&
                                  is_source(g_.element(demand.via).kind) &&
                                  is_effort_source(g_.element(first).kind) ==
                                      is_effort_source(g_.element(demand.via).kind);
        c.message = same_sources
                        ? here + "both " + describe_origin(got.from) + " and " + demander +
                              " impose " +
                              (is_effort_source(g_.element(first).kind) ? "effort" : "flow") + bonds
                        : here + describe_origin(got.from) + " and " + demander +
                              " demand incompatible causality" + bonds;
      }
      c.suggestion = suggest(c.origins);
      record(std::move(c));
      return;
    }
    CausalityConflict c;
    c.where = demand.via != kInvalidId ? demand.via : g_.bond(b).tail;
    c.bonds = {b};
    c.origins = {got.via, demand.via};
    c.rule = "one end of a bond sets the effort and the other the flow";
    const std::string first = got.via != kInvalidId ? g_.describe_element(got.via)
                                                    : "the hint on bond '" + g_.bond(b).name + "'";
    if (demand.via != kInvalidId && is_source(g_.element(demand.via).kind)) {
      const char* var = is_effort_source(g_.element(demand.via).kind) ? "effort" : "flow";
      c.message = "causality conflict on " + g_.describe_bond(b) + ": " + first + " and " +
                  demander + " both impose its " + var;
    } else {
      c.message = "causality conflict on " + g_.describe_bond(b) + ": " + demander +
                  " contradicts the causality imposed by " + first;
    }
    c.suggestion = suggest(c.origins);
    record(std::move(c));
  }

  std::string chain_text(const std::vector<BondId>& chain) const {
    std::string s;
    for (BondId b : chain) s += (s.empty() ? "" : ", ") + g_.bond(b).name;
    return s;
  }

  CausalityResult finish() {
    CausalityResult r;
    for (ElementId e = 0; e < g_.num_elements(); ++e) {
      const Element& el = g_.element(e);
      if (is_storage_field(el.kind)) {
        for (BondId b : g_.field_bonds(e)) {
          if (setter_[b] == field_integral_setter(b, e)) {
            r.integral_storage.push_back(e);
            r.integral_ports.push_back(g_.port_of(b, e));
          } else {
            r.derivative_storage.push_back(derivative_storage(e, b));
          }
        }
        continue;
      }
      if (!is_storage(el.kind)) continue;
      const BondId b = g_.bonds_of(e)[0];
      if (setter_[b] == integral_setter(b, e)) {
        r.integral_storage.push_back(e);
        r.integral_ports.push_back(Port::kNoPort);
        continue;
      }
      r.derivative_storage.push_back(derivative_storage(e, b));
    }
    finish_loops(r);
    return r;
  }

  // The chain that forced storage `e` (on its bond `b`) into derivative causality.
  DerivativeStorage derivative_storage(ElementId e, BondId b) const {
    const Element& el = g_.element(e);
    {
      DerivativeStorage d;
      d.element = e;
      d.port = g_.port_of(b, e);
      for (BondId c = b;; c = cause_[c].from) {
        d.chain.push_back(c);
        if (cause_[c].kind != CauseKind::kPropagated) break;
      }
      std::reverse(d.chain.begin(), d.chain.end());
      d.origin = cause_[d.chain.front()].via;
      std::string via;
      for (BondId c : d.chain) {
        if (cause_[c].kind == CauseKind::kPropagated)
          via += (via.empty() ? "" : ", ") + place(g_, cause_[c].via);
      }
      const bool inertia =
          el.kind == ElementKind::kI ||
          (d.port != Port::kNoPort && el.field.momentum_port(el.kind, field_port_index(d.port)));
      const std::string what = d.port == Port::kNoPort
                                   ? "storage " + g_.describe_element(e)
                                   : "port " + g_.port_label(e, d.port) + " of storage field " +
                                         g_.describe_element(e);
      d.message =
          what + " is in derivative causality: its " + (inertia ? "flow" : "effort") +
          " is set by " +
          (d.origin == kInvalidId ? std::string("a bond hint") : g_.describe_element(d.origin)) +
          (via.empty() ? std::string() : " through " + via) + " (bonds " + chain_text(d.chain) +
          ")";
      return d;
    }
  }

  void finish_loops(CausalityResult& r) {

    // Algebraic loops: bonds decided by arbitrary choices, grouped by the elements they join.
    std::vector<ElementId> parent(g_.num_elements());
    std::iota(parent.begin(), parent.end(), 0);
    auto find = [&parent](ElementId x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    for (BondId b = 0; b < g_.num_bonds(); ++b) {
      if (phase_[b] != Phase::kLoop) continue;
      parent[find(g_.bond(b).tail)] = find(g_.bond(b).head);
    }
    std::vector<std::uint32_t> group_of(g_.num_elements(), kInvalidId);
    for (BondId b = 0; b < g_.num_bonds(); ++b) {
      if (phase_[b] != Phase::kLoop) continue;
      const ElementId root_element = find(g_.bond(b).tail);
      if (group_of[root_element] == kInvalidId) {
        group_of[root_element] = static_cast<std::uint32_t>(r.algebraic_loops.size());
        r.algebraic_loops.emplace_back();
      }
      AlgebraicLoop& loop = r.algebraic_loops[group_of[root_element]];
      loop.bonds.push_back(b);
      for (ElementId e : {g_.bond(b).tail, g_.bond(b).head}) {
        const ElementKind k = g_.element(e).kind;
        if (k == ElementKind::kR || k == ElementKind::kRField) loop.resistors.push_back(e);
      }
    }
    for (AlgebraicLoop& loop : r.algebraic_loops) {
      std::sort(loop.resistors.begin(), loop.resistors.end());
      loop.resistors.erase(std::unique(loop.resistors.begin(), loop.resistors.end()),
                           loop.resistors.end());
      std::string names;
      for (ElementId e : loop.resistors)
        names += (names.empty() ? "" : ", ") + g_.describe_element(e);
      loop.message =
          loop.resistors.empty()
              ? "junction structure with undetermined causality (bonds " + chain_text(loop.bonds) +
                    ")"
              : "algebraic loop through " + names + " (bonds " + chain_text(loop.bonds) + ")";
    }

    r.conflicts = std::move(conflicts_);
    r.effort_setter = std::move(setter_);
    r.cause = std::move(cause_);
    if (!r.conflicts.empty()) {
      r.classification = CausalityClass::kConflict;
    } else if (!r.algebraic_loops.empty()) {
      r.classification = CausalityClass::kAlgebraicLoop;
    } else if (!r.derivative_storage.empty()) {
      r.classification = CausalityClass::kDerivative;
    }
  }

  const BondGraph& g_;
  std::vector<ElementId> setter_;
  std::vector<BondCause> cause_;
  std::vector<Phase> phase_;
  // Per element: open bonds, strong bonds (junctions), bonds it sets the effort on (two-ports),
  // XOR of open bond ids (names the last open bond in O(1)), and reporting aids.
  std::vector<std::uint32_t> unassigned_;
  std::vector<std::uint32_t> strong_;
  std::vector<std::uint32_t> effort_out_;
  std::vector<BondId> open_xor_;
  std::vector<BondId> first_strong_;
  std::vector<BondId> second_strong_;
  std::vector<BondId> last_assigned_;
  std::vector<bool> conflicted_;
  std::vector<ElementId> work_;
  std::vector<CausalityConflict> conflicts_;
};

}  // namespace

CausalityResult assign_causality(const BondGraph& graph) {
  return Assigner(graph).run();
}

namespace {
// What the graph imposes on a storage field's ports in derivative causality.
const char* imposed_on(ElementKind field) {
  if (field == ElementKind::kIField) return "flows";
  return field == ElementKind::kICField ? "efforts and flows" : "efforts";
}
}  // namespace

std::vector<Diagnostic> CausalityResult::diagnostics(const BondGraph& graph) const {
  std::vector<Diagnostic> out;
  for (const CausalityConflict& c : conflicts) {
    Diagnostic d{Severity::kError, c.message, graph.element(c.where).location, {}};
    d.notes.push_back({Severity::kNote, c.rule, {}, {}});
    for (ElementId o : c.origins) {
      if (o == kInvalidId) continue;
      d.notes.push_back({Severity::kNote,
                         graph.describe_element(o) + " is declared here",
                         graph.element(o).location,
                         {}});
    }
    d.notes.push_back({Severity::kNote, "help: " + c.suggestion, {}, {}});
    out.push_back(std::move(d));
  }
  // Field ports whose variable another storage field sets (element fields sharing the nodes of
  // a mesh) are told per field, and in one warning when there are many; the rest port by port.
  std::vector<ElementId> tied_fields;
  std::map<ElementId, std::vector<std::string>> tied_ports;
  std::map<ElementId, std::set<ElementId>> tied_by;
  for (const DerivativeStorage& s : derivative_storage) {
    const bool by_field = s.port != Port::kNoPort && s.origin != kInvalidId &&
                          is_storage_field(graph.element(s.origin).kind);
    if (!by_field) {
      out.push_back({Severity::kWarning, s.message, graph.element(s.element).location, {}});
      continue;
    }
    auto& ports = tied_ports[s.element];
    if (ports.empty()) tied_fields.push_back(s.element);
    ports.push_back(graph.port_label(s.element, s.port));
    tied_by[s.element].insert(s.origin);
  }
  auto names = [&](const std::vector<std::string>& list) {
    std::string text;
    for (const std::string& n : list) text += (text.empty() ? "" : ", ") + n;
    return text;
  };
  auto set_by = [&](ElementId f) {
    std::string text;
    for (ElementId o : tied_by.at(f)) text += (text.empty() ? "'" : ", '") + graph.element(o).name + "'";
    return text;
  };
  constexpr std::size_t kFieldsTold = 3;
  if (tied_fields.size() <= kFieldsTold) {
    for (ElementId f : tied_fields) {
      const auto& ports = tied_ports.at(f);
      const std::string imposed = imposed_on(graph.element(f).kind);
      out.push_back({Severity::kWarning,
                     std::string(ports.size() == 1 ? "port " : "ports ") + names(ports) +
                         " of storage field " + graph.describe_element(f) +
                         (ports.size() == 1 ? " is" : " are") + " in derivative causality: " +
                         imposed + " set by " + set_by(f) +
                         " at the junctions they share",
                     graph.element(f).location,
                     {}});
    }
  } else {
    std::size_t ports = 0;
    std::string list;
    for (std::size_t k = 0; k < tied_fields.size(); ++k) {
      ports += tied_ports.at(tied_fields[k]).size();
      if (k < kFieldsTold) {
        list += (k == 0 ? "'" : "; '") + graph.element(tied_fields[k]).name + "' (" +
                names(tied_ports.at(tied_fields[k])) + ")";
      }
    }
    const ElementId first = tied_fields.front();
    const std::string imposed = imposed_on(graph.element(first).kind);
    out.push_back({Severity::kWarning,
                   std::to_string(tied_fields.size()) + " storage fields take derivative "
                   "causality on " + std::to_string(ports) + " ports where they share junctions "
                   "with other fields, which set their " + imposed +
                   " (as the element fields of a mesh do; eliminated exactly): " + list + "; …",
                   graph.element(first).location,
                   {}});
  }
  for (const AlgebraicLoop& l : algebraic_loops) {
    SourceLocation where =
        l.resistors.empty() ? SourceLocation{} : graph.element(l.resistors.front()).location;
    out.push_back({Severity::kWarning, l.message, where, {}});
  }
  return out;
}

std::string format_causality(const BondGraph& graph, const CausalityResult& result) {
  std::size_t w_bond = 4, w_end = 4;
  for (const Bond& b : graph.bonds()) {
    w_bond = std::max(w_bond, b.name.size());
    w_end = std::max({w_end, graph.element(b.tail).name.size(), graph.element(b.head).name.size()});
  }
  // Written into `out` piece by piece: a line of temporaries per bond was most of the time.
  std::string out;
  out.reserve((w_bond + 3 * w_end + 8) * (graph.num_bonds() + 1) + 64);
  auto padded = [&out](std::string_view s, std::size_t w) {
    out += s;
    out.append(w > s.size() ? w - s.size() : 0, ' ');
  };
  padded("bond", w_bond);
  out += "  ";
  padded("tail", w_end);
  out += "  ";
  padded("head", w_end);
  out += "  effort set by\n";
  for (BondId b = 0; b < graph.num_bonds(); ++b) {
    const Bond& bond = graph.bond(b);
    const ElementId s = result.effort_setter[b];
    padded(bond.name, w_bond);
    out += "  ";
    padded(graph.element(bond.tail).name, w_end);
    out += "  ";
    padded(graph.element(bond.head).name, w_end);
    out += "  ";
    out += s == kInvalidId ? std::string_view("?") : std::string_view(graph.element(s).name);
    out += '\n';
  }
  std::size_t storage = 0;
  for (const Element& e : graph.elements()) {
    storage += is_storage(e.kind) ? 1 : is_storage_field(e.kind) ? e.field.size() : 0;
  }
  out += "causality: " + std::string(to_string(result.classification)) + "; " +
         std::to_string(result.num_states()) + " state(s) from " + std::to_string(storage) +
         " storage element(s)\n";
  for (const DerivativeStorage& d : result.derivative_storage)
    out += "  derivative: " + d.message + "\n";
  for (const AlgebraicLoop& l : result.algebraic_loops) out += "  loop: " + l.message + "\n";
  for (const CausalityConflict& c : result.conflicts) {
    out +=
        "  conflict: " + c.message + "\n    rule: " + c.rule + "\n    help: " + c.suggestion + "\n";
  }
  return out;
}

}  // namespace bondgraph
