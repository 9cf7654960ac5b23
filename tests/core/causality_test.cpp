#include "bondgraph/causality.hpp"

#include <doctest/doctest.h>

#include "bondgraph/examples.hpp"
#include "test_util.hpp"

using namespace bondgraph;
using namespace bondgraph::test;
using K = ElementKind;

namespace {

// Name of the element that sets the effort on the bond named `bond`.
std::string setter(const BondGraph& g, const CausalityResult& r, std::string_view bond) {
  const auto b = g.find_bond(bond);
  REQUIRE_MESSAGE(b.has_value(), "no bond ", bond);
  return g.element(r.effort_setter[*b]).name;
}

std::vector<std::string> names(const BondGraph& g, const std::vector<ElementId>& ids) {
  std::vector<std::string> out;
  for (ElementId id : ids) out.push_back(id == kInvalidId ? "<none>" : g.element(id).name);
  return out;
}

std::vector<std::string> bond_names(const BondGraph& g, const std::vector<BondId>& ids) {
  std::vector<std::string> out;
  for (BondId id : ids) out.push_back(g.bond(id).name);
  return out;
}

BondGraphBuilder::BondOptions named(std::string name, CausalityHint hint = {}) {
  return {std::move(name), hint, {}};
}

// Checks that every junction and two-port rule holds for the result, independently of how it was
// reached: the invariant the algorithm must leave behind when it reports no conflict.
void check_rules(const BondGraph& g, const CausalityResult& r) {
  for (ElementId e = 0; e < g.num_elements(); ++e) {
    const Element& el = g.element(e);
    int effort_out = 0;
    for (BondId b : g.bonds_of(e)) effort_out += r.effort_setter[b] == e ? 1 : 0;
    const int n = static_cast<int>(g.bonds_of(e).size());
    INFO("element ", el.name);
    switch (el.kind) {
      case K::kZero: CHECK(effort_out == n - 1); break;  // effort in on exactly one bond
      case K::kOne: CHECK(effort_out == 1); break;       // flow in on exactly one bond
      case K::kTF:
      case K::kMTF: CHECK(effort_out == 1); break;
      case K::kGY:
      case K::kMGY: CHECK(effort_out != 1); break;
      case K::kSe:
      case K::kMSe: CHECK(effort_out == 1); break;
      case K::kSf:
      case K::kMSf: CHECK(effort_out == 0); break;
      default: break;
    }
  }
}

}  // namespace

TEST_CASE("Causality: series RLC takes integral causality on L and C") {
  BondGraphBuilder b;
  b.add_element("V", K::kSe, Expr::symbol("V"))
      .add_junction("loop", K::kOne)
      .add_storage_or_r("R", K::kR, lin(2.0))
      .add_storage_or_r("L", K::kI, lin(1.0))
      .add_storage_or_r("C", K::kC, lin(0.25))
      .add_bond("V", "loop", named("v"))
      .add_bond("loop", "R", named("r"))
      .add_bond("loop", "L", named("l"))
      .add_bond("loop", "C", named("c"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kIntegral);
  CHECK(names(g, r.integral_storage) == std::vector<std::string>{"L", "C"});
  CHECK(r.num_states() == 2);
  CHECK(setter(g, r, "v") == "V");
  CHECK(setter(g, r, "l") == "loop");  // L receives effort: integral
  CHECK(setter(g, r, "c") == "C");     // C gives effort: integral
  CHECK(setter(g, r, "r") == "R");     // current through R is the loop's: resistance causality
  CHECK(r.conflicts.empty());
  CHECK(r.derivative_storage.empty());
  CHECK(r.algebraic_loops.empty());
  check_rules(g, r);
}

TEST_CASE("Causality: parallel RLC on a current source puts R in conductance causality") {
  BondGraphBuilder b;
  b.add_element("I0", K::kSf, 1.0)
      .add_junction("node", K::kZero)
      .add_storage_or_r("R", K::kR, lin(2.0))
      .add_storage_or_r("L", K::kI, lin(1.0))
      .add_storage_or_r("C", K::kC, lin(0.25))
      .add_bond("I0", "node", named("i"))
      .add_bond("node", "R", named("r"))
      .add_bond("node", "L", named("l"))
      .add_bond("node", "C", named("c"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kIntegral);
  CHECK(r.num_states() == 2);
  CHECK(setter(g, r, "c") == "C");
  CHECK(setter(g, r, "r") == "node");  // R sees the node voltage: f = e/R
  CHECK(setter(g, r, "l") == "node");
  CHECK(setter(g, r, "i") == "node");
  check_rules(g, r);
}

TEST_CASE("Causality: parallel C on a voltage source is forced into derivative causality") {
  BondGraphBuilder b;
  b.add_element("V", K::kSe, 1.0)
      .add_junction("node", K::kZero)
      .add_storage_or_r("R", K::kR, lin(2.0))
      .add_storage_or_r("C", K::kC, lin(0.25))
      .add_bond("V", "node", named("v"))
      .add_bond("node", "R", named("r"))
      .add_bond("node", "C", named("c"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kDerivative);
  CHECK(r.num_states() == 0);
  REQUIRE(r.derivative_storage.size() == 1);
  const DerivativeStorage& d = r.derivative_storage[0];
  CHECK(g.element(d.element).name == "C");
  CHECK(g.element(d.origin).name == "V");
  CHECK(bond_names(g, d.chain) == std::vector<std::string>{"v", "c"});
  CHECK(d.message ==
        "storage 'C' (C) is in derivative causality: its effort is set by 'V' (Se) through "
        "0-junction 'node' (bonds v, c)");
  check_rules(g, r);
}

TEST_CASE("Causality: mass-spring-damper driven by a force") {
  BondGraphBuilder b;
  b.add_element("F", K::kSe, Expr::symbol("F"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m", K::kI, lin(1.0))
      .add_storage_or_r("k", K::kC, lin(1e-3))
      .add_storage_or_r("c", K::kR, lin(10.0))
      .add_bond("F", "v")
      .add_bond("v", "m")
      .add_bond("v", "k")
      .add_bond("v", "c");
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kIntegral);
  CHECK(names(g, r.integral_storage) == std::vector<std::string>{"m", "k"});
  CHECK(setter(g, r, "b2") == "v");
  CHECK(setter(g, r, "b3") == "k");
  CHECK(setter(g, r, "b4") == "c");
  check_rules(g, r);
}

TEST_CASE("Causality: quarter car has four states and the damper in resistance causality") {
  // Road velocity → tyre spring → unsprung mass → (spring ‖ damper) → sprung mass.
  BondGraphBuilder b;
  b.add_element("road", K::kSf, Expr::symbol("zdot"))
      .add_junction("tyre", K::kZero)
      .add_storage_or_r("kt", K::kC, lin(1.0 / 160e3))
      .add_junction("wheel", K::kOne)
      .add_storage_or_r("mu", K::kI, lin(35.0))
      .add_junction("strut", K::kZero)
      .add_junction("rel", K::kOne)
      .add_storage_or_r("ks", K::kC, lin(1.0 / 16e3))
      .add_storage_or_r("cs", K::kR, lin(1e3))
      .add_junction("body", K::kOne)
      .add_storage_or_r("ms", K::kI, lin(250.0))
      .add_bond("road", "tyre", named("road"))
      .add_bond("tyre", "kt", named("kt"))
      .add_bond("tyre", "wheel", named("tw"))
      .add_bond("wheel", "mu", named("mu"))
      .add_bond("wheel", "strut", named("ws"))
      .add_bond("strut", "rel", named("sr"))
      .add_bond("rel", "ks", named("ks"))
      .add_bond("rel", "cs", named("cs"))
      .add_bond("strut", "body", named("sb"))
      .add_bond("body", "ms", named("ms"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kIntegral);
  CHECK(names(g, r.integral_storage) == std::vector<std::string>{"kt", "mu", "ks", "ms"});
  CHECK(setter(g, r, "road") == "tyre");  // the road imposes velocity, takes the tyre force
  CHECK(setter(g, r, "kt") == "kt");
  CHECK(setter(g, r, "mu") == "wheel");
  CHECK(setter(g, r, "ks") == "ks");
  CHECK(setter(g, r, "cs") == "cs");  // damper force from relative velocity
  CHECK(setter(g, r, "ms") == "body");
  check_rules(g, r);

  // The built-in example is the same model.
  const BondGraph q = examples::quarter_car();
  const CausalityResult rq = assign_causality(q);
  CHECK(rq.classification == CausalityClass::kIntegral);
  CHECK(rq.num_states() == 4);
}

TEST_CASE("Causality: DC motor passes causality through the gyrator") {
  BondGraphBuilder b;
  b.add_element("V", K::kSe, Expr::symbol("V"))
      .add_junction("i", K::kOne)
      .add_storage_or_r("Ra", K::kR, lin(1.0))
      .add_storage_or_r("La", K::kI, lin(0.5e-3))
      .add_element("K", K::kGY, 0.05)
      .add_junction("w", K::kOne)
      .add_storage_or_r("J", K::kI, lin(1e-4))
      .add_storage_or_r("b", K::kR, lin(1e-5))
      .add_element("load", K::kSe, Expr::symbol("tau_load"))
      .add_bond("V", "i")
      .add_bond("i", "Ra")
      .add_bond("i", "La")
      .add_bond("i", "K", named("elec"))
      .add_bond("K", "w", named("mech"))
      .add_bond("w", "J")
      .add_bond("w", "b")
      .add_bond("load", "w");
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kIntegral);
  CHECK(names(g, r.integral_storage) == std::vector<std::string>{"La", "J"});
  // The current (flow) comes from La; the gyrator turns the shaft speed into back-EMF and the
  // current into torque: it sets the effort on both of its bonds.
  CHECK(setter(g, r, "elec") == "K");
  CHECK(setter(g, r, "mech") == "K");
  check_rules(g, r);
}

TEST_CASE("Causality: lever (TF) between a mass and a spring-damper") {
  BondGraphBuilder b;
  b.add_element("F", K::kSe, Expr::symbol("F"))
      .add_junction("a", K::kOne)
      .add_storage_or_r("m", K::kI, lin(2.0))
      .add_element("lever", K::kTF, 3.0)
      .add_junction("tip", K::kOne)
      .add_storage_or_r("k", K::kC, lin(1e-3))
      .add_storage_or_r("c", K::kR, lin(5.0))
      .add_bond("F", "a")
      .add_bond("a", "m")
      .add_bond("a", "lever", named("in"))
      .add_bond("lever", "tip", named("out"))
      .add_bond("tip", "k")
      .add_bond("tip", "c");
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kIntegral);
  CHECK(names(g, r.integral_storage) == std::vector<std::string>{"m", "k"});
  CHECK(setter(g, r, "in") == "lever");  // the spring force comes back through the lever
  CHECK(setter(g, r, "out") == "tip");   // the mass velocity goes out through it
  check_rules(g, r);
}

TEST_CASE("Causality: two rigidly joined inertias put one in derivative causality") {
  BondGraphBuilder b;
  b.add_element("F", K::kSe, 1.0)
      .add_junction("v", K::kOne)
      .add_storage_or_r("m1", K::kI, lin(1.0))
      .add_storage_or_r("m2", K::kI, lin(2.0))
      .add_bond("F", "v", named("f"))
      .add_bond("v", "m1", named("b1"))
      .add_bond("v", "m2", named("b2"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kDerivative);
  CHECK(names(g, r.integral_storage) == std::vector<std::string>{"m1"});
  CHECK(r.num_states() == 1);
  REQUIRE(r.derivative_storage.size() == 1);
  const DerivativeStorage& d = r.derivative_storage[0];
  CHECK(g.element(d.element).name == "m2");
  CHECK(g.element(d.origin).name == "m1");
  CHECK(bond_names(g, d.chain) == std::vector<std::string>{"b1", "b2"});
  CHECK(d.message ==
        "storage 'm2' (I) is in derivative causality: its flow is set by 'm1' (I) through "
        "1-junction 'v' (bonds b1, b2)");
  check_rules(g, r);
}

TEST_CASE("Causality: the chain that forces derivative causality runs through a gear (TF)") {
  BondGraphBuilder b;
  b.add_element("T", K::kSe, 1.0)
      .add_junction("w1", K::kOne)
      .add_storage_or_r("J1", K::kI, lin(1.0))
      .add_element("gear", K::kTF, 4.0)
      .add_junction("w2", K::kOne)
      .add_storage_or_r("J2", K::kI, lin(1.0))
      .add_bond("T", "w1")
      .add_bond("w1", "J1", named("j1"))
      .add_bond("w1", "gear", named("g1"))
      .add_bond("gear", "w2", named("g2"))
      .add_bond("w2", "J2", named("j2"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  REQUIRE(r.derivative_storage.size() == 1);
  const DerivativeStorage& d = r.derivative_storage[0];
  CHECK(g.element(d.element).name == "J2");
  CHECK(bond_names(g, d.chain) == std::vector<std::string>{"j1", "g1", "g2", "j2"});
  CHECK(d.message ==
        "storage 'J2' (I) is in derivative causality: its flow is set by 'J1' (I) through "
        "1-junction 'w1', TF 'gear', 1-junction 'w2' (bonds j1, g1, g2, j2)");
  check_rules(g, r);
}

TEST_CASE("Causality: two resistors across a junction pair with no storage between form a loop") {
  // Se → 1a{R1} → 0b{R2} → 1c{R3, I}. The inertia fixes 1c and R3, but nothing fixes how the
  // source's effort divides between R1 and R2: an algebraic loop through R1 and R2 only.
  BondGraphBuilder b;
  b.add_element("E", K::kSe, 1.0)
      .add_junction("1a", K::kOne)
      .add_storage_or_r("R1", K::kR, lin(1.0))
      .add_junction("0b", K::kZero)
      .add_storage_or_r("R2", K::kR, lin(2.0))
      .add_junction("1c", K::kOne)
      .add_storage_or_r("R3", K::kR, lin(3.0))
      .add_storage_or_r("L", K::kI, lin(1.0))
      .add_bond("E", "1a", named("e"))
      .add_bond("1a", "R1", named("r1"))
      .add_bond("1a", "0b", named("ab"))
      .add_bond("0b", "R2", named("r2"))
      .add_bond("0b", "1c", named("bc"))
      .add_bond("1c", "R3", named("r3"))
      .add_bond("1c", "L", named("l"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kAlgebraicLoop);
  CHECK(r.num_states() == 1);
  REQUIRE(r.algebraic_loops.size() == 1);
  const AlgebraicLoop& loop = r.algebraic_loops[0];
  CHECK(names(g, loop.resistors) == std::vector<std::string>{"R1", "R2"});
  CHECK(bond_names(g, loop.bonds) == std::vector<std::string>{"r1", "ab", "r2"});
  CHECK(loop.message == "algebraic loop through 'R1' (R), 'R2' (R) (bonds r1, ab, r2)");
  CHECK(setter(g, r, "r3") == "R3");  // decided by the inertia, not part of the loop
  check_rules(g, r);
}

TEST_CASE("Causality: a resistor law written as f = phi(e) is chosen in conductance causality") {
  BondGraphBuilder b;
  b.add_element("E", K::kSe, 1.0)
      .add_junction("1a", K::kOne)
      .add_storage_or_r("R1", K::kR, ConstitutiveLaw::flow(Expr::symbol("e") * 0.5))
      .add_junction("0b", K::kZero)
      .add_storage_or_r("R2", K::kR, lin(2.0))
      .add_junction("1c", K::kOne)
      .add_storage_or_r("L", K::kI, lin(1.0))
      .add_bond("E", "1a")
      .add_bond("1a", "R1", named("r1"))
      .add_bond("1a", "0b")
      .add_bond("0b", "R2", named("r2"))
      .add_bond("0b", "1c")
      .add_bond("1c", "L");
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(setter(g, r, "r1") == "1a");  // R1 takes the effort and gives the flow
  CHECK(setter(g, r, "r2") == "R2");
  check_rules(g, r);
}

TEST_CASE("Conflict: two flow sources on one 1-junction") {
  BondGraphBuilder b;
  b.add_element("v1", K::kSf, 1.0, {"m.bg", 2, 1})
      .add_element("v2", K::kSf, 2.0, {"m.bg", 3, 1})
      .add_junction("J", K::kOne, {"m.bg", 4, 1})
      .add_storage_or_r("R", K::kR, lin(1.0))
      .add_bond("v1", "J", named("a"))
      .add_bond("v2", "J", named("b"))
      .add_bond("J", "R", named("r"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kConflict);
  REQUIRE(r.conflicts.size() == 1);
  const CausalityConflict& c = r.conflicts[0];
  CHECK(g.element(c.where).name == "J");
  CHECK(bond_names(g, c.bonds) == std::vector<std::string>{"a", "b"});
  CHECK(names(g, c.origins) == std::vector<std::string>{"v1", "v2"});
  CHECK(c.message ==
        "causality conflict at 1-junction 'J': both 'v1' (Sf) and 'v2' (Sf) impose flow "
        "(bonds a, b)");
  CHECK(c.rule == "a 1-junction takes its flow from exactly one bond");
  CHECK(c.suggestion ==
        "two flow sources cannot both impose the flow: remove one, or put a "
        "resistance (R) or a compliance (C) between them");
  const auto d = r.diagnostics(g);
  REQUIRE(d.size() == 1);
  CHECK(
      d[0].to_string() ==
      "m.bg:4:1: error: causality conflict at 1-junction 'J': both 'v1' (Sf) and 'v2' (Sf) impose "
      "flow (bonds a, b)\n"
      "note: a 1-junction takes its flow from exactly one bond\n"
      "m.bg:2:1: note: 'v1' (Sf) is declared here\n"
      "m.bg:3:1: note: 'v2' (Sf) is declared here\n"
      "note: help: two flow sources cannot both impose the flow: remove one, or put a resistance "
      "(R) or a compliance (C) between them");
}

TEST_CASE("Conflict: two effort sources on one 0-junction") {
  BondGraphBuilder b;
  b.add_element("E1", K::kSe, 1.0)
      .add_element("E2", K::kSe, 2.0)
      .add_junction("n", K::kZero)
      .add_storage_or_r("C", K::kC, lin(1.0))
      .add_bond("E1", "n", named("a"))
      .add_bond("E2", "n", named("b"))
      .add_bond("n", "C", named("c"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kConflict);
  REQUIRE(r.conflicts.size() == 1);
  CHECK(r.conflicts[0].message ==
        "causality conflict at 0-junction 'n': both 'E1' (Se) and 'E2' (Se) impose effort (bonds "
        "a, b)");
  CHECK(r.conflicts[0].rule == "a 0-junction takes its effort from exactly one bond");
  CHECK(r.conflicts[0].suggestion ==
        "two effort sources cannot both impose the effort: remove one, or put a resistance (R) or "
        "an inertia (I) between them");
}

TEST_CASE("Conflict: two flow sources alone on a 0-junction leave its effort undetermined") {
  BondGraphBuilder b;
  b.add_element("F1", K::kSf, 1.0)
      .add_element("F2", K::kSf, 2.0)
      .add_junction("n", K::kZero)
      .add_bond("F1", "n", named("a"))
      .add_bond("n", "F2", named("b"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  REQUIRE(r.conflicts.size() == 1);
  CHECK(
      r.conflicts[0].message ==
      "causality conflict at 0-junction 'n': no bond sets its effort ('F1' (Sf) and 'F2' (Sf) both "
      "take it from the junction) (bonds a, b)");
}

TEST_CASE("Conflict: fixed integral hints on two rigidly joined inertias") {
  BondGraphBuilder b;
  b.add_element("F", K::kSe, 1.0)
      .add_junction("shaft", K::kOne)
      .add_storage_or_r("J1", K::kI, lin(1.0))
      .add_storage_or_r("J2", K::kI, lin(2.0))
      .add_bond("F", "shaft")
      .add_bond("shaft", "J1", named("j1"))
      .add_bond("shaft", "J2", named("j2"))
      .set_hint("J1", CausalityHint::integral(K::kI, HintStrength::kFixed))
      .set_hint("J2", CausalityHint::integral(K::kI, HintStrength::kFixed));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kConflict);
  REQUIRE(r.conflicts.size() == 1);
  const CausalityConflict& c = r.conflicts[0];
  CHECK(g.element(c.where).name == "shaft");
  CHECK(c.message ==
        "causality conflict at 1-junction 'shaft': both 'J1' (I) and 'J2' (I) impose "
        "flow (bonds j1, j2)");
  CHECK(c.suggestion ==
        "the inertias are rigidly joined: put a compliance (C) between them, or drop "
        "the fixed hint so that one of them takes derivative causality");

  // Without the hints, the same graph is a plain derivative-causality case.
  BondGraphBuilder plain;
  plain.add_element("F", K::kSe, 1.0)
      .add_junction("shaft", K::kOne)
      .add_storage_or_r("J1", K::kI, lin(1.0))
      .add_storage_or_r("J2", K::kI, lin(2.0))
      .add_bond("F", "shaft")
      .add_bond("shaft", "J1")
      .add_bond("shaft", "J2");
  CHECK(assign_causality(plain.build()).classification == CausalityClass::kDerivative);
}

TEST_CASE("Conflict: a fixed bond hint that the junction rule contradicts") {
  // The source fixes the node effort; a fixed hint asks R to set it too.
  BondGraphBuilder b;
  b.add_element("E", K::kSe, 1.0)
      .add_junction("n", K::kZero)
      .add_storage_or_r("C", K::kC, lin(1.0))
      .add_storage_or_r("R", K::kR, lin(1.0))
      .add_bond("E", "n", named("e"))
      .add_bond("n", "C", named("c"))
      .add_bond("n", "R", named("r", {HintStrength::kFixed, false}));  // head (R) sets effort
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  REQUIRE(r.conflicts.size() == 1);
  CHECK(r.conflicts[0].message ==
        "causality conflict at 0-junction 'n': both 'E' (Se) and the fixed hint on bond 'r' impose "
        "effort (bonds e, r)");
  CHECK(r.conflicts[0].suggestion ==
        "a fixed hint on a bond contradicts the rest of the graph: make it preferred or drop it");
}

TEST_CASE("Conflict: a fixed bond hint against a source on the same bond") {
  BondGraphBuilder b;
  b.add_element("E", K::kSe, 1.0)
      .add_junction("n", K::kOne)
      .add_storage_or_r("m", K::kI, lin(1.0))
      .add_bond("E", "n", named("e", {HintStrength::kFixed, false}))
      .add_bond("n", "m");
  const CausalityResult r = assign_causality(b.build());
  REQUIRE(r.conflicts.size() == 1);
  CHECK(r.conflicts[0].message ==
        "causality conflict on bond 'e' (E -> n): the fixed hint on bond 'e' contradicts the "
        "causality imposed by 'E' (Se)");
}

TEST_CASE("Conflict: two effort sources joined by one bond") {
  BondGraphBuilder b;
  b.add_element("E1", K::kSe, 1.0).add_element("E2", K::kSe, 2.0).add_bond("E1", "E2", named("x"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  REQUIRE(r.conflicts.size() == 1);
  CHECK(
      r.conflicts[0].message ==
      "causality conflict on bond 'x' (E1 -> E2): 'E1' (Se) and 'E2' (Se) both impose its effort");
  CHECK(r.conflicts[0].rule == "one end of a bond sets the effort and the other the flow");
}

TEST_CASE("Conflict: flow sources on both sides of a transformer") {
  BondGraphBuilder b;
  b.add_element("F1", K::kSf, 1.0)
      .add_element("tf", K::kTF, 2.0)
      .add_element("F2", K::kSf, 1.0)
      .add_bond("F1", "tf", named("a"))
      .add_bond("tf", "F2", named("b"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  REQUIRE(r.conflicts.size() == 1);
  CHECK(g.element(r.conflicts[0].where).name == "tf");
  CHECK(r.conflicts[0].message ==
        "causality conflict at TF 'tf': both 'F1' (Sf) and 'F2' (Sf) impose flow (bonds a, b)");
  CHECK(r.conflicts[0].rule == "a TF takes effort in on exactly one port");
}

TEST_CASE("Conflict: an effort source and a flow source across a gyrator") {
  BondGraphBuilder b;
  b.add_element("E", K::kSe, 1.0)
      .add_element("gy", K::kGY, 2.0)
      .add_element("F", K::kSf, 1.0)
      .add_bond("E", "gy", named("a"))
      .add_bond("gy", "F", named("b"));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  REQUIRE(r.conflicts.size() == 1);
  CHECK(r.conflicts[0].message ==
        "causality conflict at GY 'gy': 'E' (Se) and 'F' (Sf) demand incompatible causality (bonds "
        "a, b)");
  CHECK(r.conflicts[0].rule == "a GY takes effort in on both ports or on neither");
  CHECK(
      r.conflicts[0].suggestion ==
      "these sources fix both the effort and the flow of one port: remove one, or put a storage or "
      "R element between them");
}

TEST_CASE("Hints: a preferred derivative hint is honoured when the graph allows it") {
  BondGraphBuilder b;
  b.add_element("F", K::kSe, 1.0)
      .add_junction("v", K::kOne)
      .add_storage_or_r("m1", K::kI, lin(1.0))
      .add_storage_or_r("m2", K::kI, lin(2.0))
      .add_bond("F", "v")
      .add_bond("v", "m1")
      .add_bond("v", "m2")
      .set_hint("m1", CausalityHint::derivative(K::kI, HintStrength::kPreferred));
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(names(g, r.integral_storage) == std::vector<std::string>{"m2"});
  REQUIRE(r.derivative_storage.size() == 1);
  CHECK(g.element(r.derivative_storage[0].element).name == "m1");
}

TEST_CASE("Hints: an indifferent storage element is decided after the others") {
  // With m1 indifferent, m2 takes integral causality first and m1 follows it.
  BondGraphBuilder b;
  b.add_element("F", K::kSe, 1.0)
      .add_junction("v", K::kOne)
      .add_storage_or_r("m1", K::kI, lin(1.0))
      .add_storage_or_r("m2", K::kI, lin(2.0))
      .add_bond("F", "v")
      .add_bond("v", "m1")
      .add_bond("v", "m2")
      .set_hint("m1", {HintStrength::kIndifferent, false});
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  CHECK(names(g, r.integral_storage) == std::vector<std::string>{"m2"});
}

TEST_CASE("Causality: a long chain is integral, with every rule satisfied") {
  const BondGraph g = examples::mass_spring_damper_chain(200);
  const CausalityResult r = assign_causality(g);
  CHECK(r.classification == CausalityClass::kIntegral);
  CHECK(r.num_states() == 200 + 199);
  check_rules(g, r);
}

TEST_CASE("Causality: the report names every bond's effort setter and the verdict") {
  const BondGraph g = examples::quarter_car();
  const std::string text = format_causality(g, assign_causality(g));
  CHECK(text.find("b2    tyre        kt          kt\n") != std::string::npos);
  CHECK(text.find("causality: integral; 4 state(s) from 4 storage element(s)\n") !=
        std::string::npos);
}
