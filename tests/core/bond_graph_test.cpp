#include "bondgraph/bond_graph.hpp"

#include <cmath>
#include <limits>

#include <doctest/doctest.h>

#include "bondgraph/suggest.hpp"
#include "test_util.hpp"

using namespace bondgraph;
using K = ElementKind;

namespace {

// The messages of every error build() reports, in order.
std::vector<std::string> errors_of(const BondGraphBuilder& b) {
  std::vector<std::string> out;
  try {
    (void)b.build();
  } catch (const ModelError& e) {
    for (const Diagnostic& d : e.diagnostics()) out.push_back(d.to_string());
  }
  return out;
}

SourceLocation at(std::uint32_t line, std::uint32_t column) {
  return {"m.bg", line, column};
}

// Se -> 1 <- I, the smallest valid graph.
BondGraphBuilder small() {
  BondGraphBuilder b;
  b.add_element("S", K::kSe, 1.0)
      .add_junction("J", K::kOne)
      .add_storage_or_r("m", K::kI, ConstitutiveLaw::linear(2.0))
      .add_bond("S", "J")
      .add_bond("J", "m");
  return b;
}

}  // namespace

TEST_CASE("BondGraph: a valid graph keeps its elements, bonds and incidence") {
  BondGraph g = small().build();
  REQUIRE(g.num_elements() == 3);
  REQUIRE(g.num_bonds() == 2);
  CHECK(g.bond(0).name == "b1");
  CHECK(g.bond(1).name == "b2");
  const ElementId j = *g.find_element("J");
  REQUIRE(g.bonds_of(j).size() == 2);
  CHECK(g.bonds_of(j)[0] == 0);
  CHECK(g.bonds_of(j)[1] == 1);
  CHECK(g.describe_bond(1) == "bond 'b2' (J -> m)");
  CHECK(g.warnings().empty());
  CHECK_FALSE(g.find_element("nope").has_value());
}

TEST_CASE("BondGraph: an unnamed bond does not take a name given to another bond") {
  BondGraphBuilder b;
  b.add_element("S", K::kSe, 1.0)
      .add_junction("J", K::kOne)
      .add_storage_or_r("m", K::kI, ConstitutiveLaw::linear(2.0))
      .add_storage_or_r("r", K::kR, ConstitutiveLaw::linear(1.0))
      .add_bond("S", "J", {"b2", {}, {}})  // the first bond, named like the second's default
      .add_bond("J", "m")
      .add_bond("J", "r");
  const BondGraph g = std::move(b).build();
  CHECK(g.bond(0).name == "b2");
  CHECK(g.bond(1).name == "b2_2");
  CHECK(g.bond(2).name == "b3");
}

TEST_CASE("BondGraph: two-port ports default to p1 for power in and p2 for power out") {
  BondGraphBuilder b;
  b.add_element("S", K::kSf, 1.0)
      .add_element("lever", K::kTF, 2.0)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(1.0))
      .add_bond("S", "lever")
      .add_bond("lever", "k");
  BondGraph g = b.build();
  CHECK(g.bond(0).head_port == Port::kP1);
  CHECK(g.bond(1).tail_port == Port::kP2);
  CHECK(g.describe_bond(1) == "bond 'b2' (lever.p2 -> k)");
  CHECK(g.bond_at(*g.find_element("lever"), Port::kP1) == 0);

  BondGraphBuilder named;
  named.add_element("S", K::kSf, 1.0)
      .add_element("lever", K::kTF, 2.0)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(1.0))
      .add_bond("S", {"lever", "p2"})
      .add_bond("lever", "k");
  BondGraph h = named.build();
  CHECK(h.bond(0).head_port == Port::kP2);
  CHECK(h.bond(1).tail_port == Port::kP1);
}

TEST_CASE("Validation: wrong number of bonds names the element and the rule") {
  BondGraphBuilder b;
  b.add_element("S", K::kSe, 1.0, at(1, 1))
      .add_junction("J", K::kOne, at(2, 1))
      .add_junction("J2", K::kZero, at(3, 1))
      .add_element("tf", K::kTF, 2.0, at(4, 1))
      .add_storage_or_r("m", K::kI, ConstitutiveLaw::linear(1.0), at(5, 1))
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(1.0), at(6, 1))
      .add_bond("S", "J")
      .add_bond("S", "J2")
      .add_bond("J", {"tf", "p1"})
      .add_bond({"tf", "p2"}, "J2")
      .add_bond("J2", "tf")
      .add_bond("J2", "k");
  CHECK(errors_of(b) ==
        std::vector<std::string>{
            "m.bg:1:1: error: element 'S' (Se) has 2 bonds (b1, b2); an Se takes exactly one",
            "m.bg:4:1: error: element 'tf' (TF) has 3 bonds (b3, b4, b5); a TF takes exactly "
            "two, one on p1 and one on p2",
            "m.bg:5:1: error: element 'm' (I) has no bond; an I takes exactly one",
        });
}

TEST_CASE("Validation: a two-port with both bonds on one port") {
  BondGraphBuilder b;
  b.add_element("S", K::kSf, 1.0)
      .add_element("gy", K::kGY, 2.0)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(1.0))
      .add_bond("S", {"gy", "p1"})
      .add_bond({"gy", "p1"}, "k");
  CHECK(errors_of(b) ==
        std::vector<std::string>{
            "error: element 'gy' (GY): port p1 has 2 bonds (b1, b2); each port takes "
            "exactly one"});
}

TEST_CASE("Validation: names must be present and unique, with a note at the first one") {
  BondGraphBuilder b = small();
  b.add_storage_or_r("m", K::kI, ConstitutiveLaw::linear(1.0), at(7, 3))
      .add_junction("", K::kZero, at(8, 1));
  const auto errors = errors_of(b);
  REQUIRE_MESSAGE(errors.size() == 2, errors);
  CHECK(errors[0] == "m.bg:7:3: error: duplicate element name 'm'\nnote: 'm' first defined here");
  CHECK(errors[1] == "m.bg:8:1: error: element #5 (0) has an empty name");

  BondGraphBuilder p = small();
  p.add_parameter("k", 1.0, at(1, 1)).add_parameter("k", 2.0, at(2, 1));
  CHECK(errors_of(p) ==
        std::vector<std::string>{
            "m.bg:2:1: error: duplicate parameter 'k'\nm.bg:1:1: note: 'k' first defined here"});

  // Each duplicate's note names the first definition, also of a name first defined after the
  // first duplicate was found.
  BondGraphBuilder q = small();
  q.add_parameter("a", 1.0, at(1, 1))
      .add_parameter("b", 1.0, at(2, 1))
      .add_parameter("a", 2.0, at(3, 1))
      .add_parameter("c", 1.0, at(4, 1))
      .add_parameter("a", 3.0, at(5, 1))
      .add_parameter("c", 2.0, at(6, 1))
      .add_parameter("b", 2.0, at(7, 1));
  CHECK(errors_of(q) ==
        std::vector<std::string>{
            "m.bg:3:1: error: duplicate parameter 'a'\nm.bg:1:1: note: 'a' first defined here",
            "m.bg:5:1: error: duplicate parameter 'a'\nm.bg:1:1: note: 'a' first defined here",
            "m.bg:6:1: error: duplicate parameter 'c'\nm.bg:4:1: note: 'c' first defined here",
            "m.bg:7:1: error: duplicate parameter 'b'\nm.bg:2:1: note: 'b' first defined here"});
}

TEST_CASE("Validation: bonds to unknown elements suggest the closest name") {
  BondGraphBuilder b = small();
  b.add_storage_or_r("spring", K::kC, ConstitutiveLaw::linear(1.0));
  b.add_bond("J", "sprng", {.name = "", .hint = {}, .location = at(9, 5)});
  b.add_bond("J", "zzz");
  CHECK(errors_of(b) ==
        std::vector<std::string>{
            "m.bg:9:5: error: bond 'b3': unknown element 'sprng'; did you mean 'spring'?",
            "error: bond 'b4': unknown element 'zzz'",
            "error: element 'spring' (C) has no bond; a C takes exactly one",
        });
}

TEST_CASE("Validation: a bond from an element to itself") {
  BondGraphBuilder b = small();
  b.add_bond("J", "J");
  CHECK(errors_of(b) == std::vector<std::string>{"error: bond 'b3': connects 'J' (1) to itself"});
}

TEST_CASE("Validation: ports that do not exist list the valid ones") {
  BondGraphBuilder b;
  b.add_element("S", K::kSf, 1.0)
      .add_element("tf", K::kTF, 2.0)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(1.0))
      .add_bond("S", {"tf", "p3"})
      .add_bond({"tf", "p2"}, {"k", "p1"});
  CHECK(errors_of(b) ==
        std::vector<std::string>{
            "error: bond 'b1': element 'tf' (TF) has no port 'p3'; ports are: p1, p2",
            "error: bond 'b2': element 'k' (C) has no port 'p1'; it has no named ports",
            "error: element 'S' (Sf) has no bond; an Sf takes exactly one",
            "error: element 'tf' (TF) has no bond; a TF takes exactly two, one on p1 and "
            "one on p2",
            "error: element 'k' (C) has no bond; a C takes exactly one",
        });
}

TEST_CASE("Validation: inertia and compliance must be positive and finite") {
  for (double bad : {0.0, -1.0, std::numeric_limits<double>::infinity(),
                     std::numeric_limits<double>::quiet_NaN()}) {
    BondGraphBuilder b;
    b.add_element("S", K::kSe, 1.0)
        .add_junction("J", K::kOne)
        .add_storage_or_r("m", K::kI, ConstitutiveLaw::linear(bad))
        .add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(Expr::symbol("kc") * bad))
        .add_parameter("kc", 1.0)
        .add_bond("S", "J")
        .add_bond("J", "m")
        .add_bond("J", "k");
    const std::string what = std::isfinite(bad) ? "positive" : "finite";
    const std::string got = format_number(bad);
    CHECK(errors_of(b) == std::vector<std::string>{
                              "error: element 'm' (I): inertia must be " + what + ", got " + got,
                              "error: element 'k' (C): compliance must be " + what + ", got " + got,
                          });
  }
}

TEST_CASE("Validation: unknown parameters in laws, and wrong law forms") {
  BondGraphBuilder b;
  b.add_parameter("mass", 3.0)
      .add_element("S", K::kSe, 1.0)
      .add_junction("J", K::kOne)
      .add_storage_or_r("m", K::kI, ConstitutiveLaw::linear(Expr::symbol("mas")))
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::flow(Expr::symbol("q")))
      .add_storage_or_r("r", K::kR, ConstitutiveLaw::effort(Expr::symbol("c") * Expr::symbol("f")))
      .add_bond("S", "J")
      .add_bond("J", "m")
      .add_bond("J", "k")
      .add_bond("J", "r");
  CHECK(errors_of(b) ==
        std::vector<std::string>{
            "error: element 'm' (I): unknown parameter 'mas'; did you mean 'mass'?",
            "error: element 'k' (C): a nonlinear C law gives the effort as a function of "
            "the displacement (e = phi(q))",
            "error: element 'r' (R): unknown parameter 'c'",
        });
}

TEST_CASE("Validation: a nonlinear law in its port variable is accepted") {
  BondGraphBuilder b;
  const Expr f = Expr::symbol("f");
  b.add_parameter("c", 100.0)
      .add_parameter("c2", 5.0)
      .add_element("S", K::kSf, 1.0)
      .add_storage_or_r(
          "d", K::kR,
          ConstitutiveLaw::effort(Expr::symbol("c") * f + Expr::symbol("c2") * f * abs(f)))
      .add_bond("S", "d");
  BondGraph g = b.build();
  CHECK(g.element(1).law.expression.to_string() == "c*f + c2*f*abs(f)");
  CHECK(g.parameter_value("c2") == 5.0);
}

TEST_CASE(
    "Validation: warnings for disconnected parts, negative resistance, single-bond junctions") {
  BondGraphBuilder b = small();
  b.add_element("S2", K::kSf, 1.0)
      .add_storage_or_r("r", K::kR, ConstitutiveLaw::linear(-3.0))
      .add_bond("S2", "r")
      .add_junction("lonely", K::kZero)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(1.0))
      .add_bond("lonely", "k");
  BondGraph g = b.build();
  std::vector<std::string> warnings;
  for (const Diagnostic& d : g.warnings()) warnings.push_back(d.to_string());
  CHECK(warnings ==
        std::vector<std::string>{
            "warning: element 'r' (R): negative resistance -3 generates power instead of "
            "dissipating it",
            "warning: junction 'lonely' (0) has a single bond (b4); it forces that bond's flow "
            "to zero",
            "warning: the graph has 3 disconnected parts; part 2: S2, r; part 3: lonely, k",
        });
}

TEST_CASE("Validation: element hints only on I, C and R") {
  BondGraphBuilder b = small();
  b.set_hint("J", CausalityHint{HintStrength::kFixed, true});
  b.set_hint("mm", CausalityHint{HintStrength::kFixed, true});
  CHECK(errors_of(b) ==
        std::vector<std::string>{
            "error: causality hint on 'J' (1): only I, C and R elements take element "
            "hints; put the hint on a bond",
            "error: causality hint: unknown element 'mm'; did you mean 'm'?",
        });
}

TEST_CASE("Suggestions: edit distance and closest match") {
  CHECK(edit_distance("kitten", "sitting") == 3);
  CHECK(edit_distance("ab", "ba") == 1);
  CHECK(edit_distance("", "abc") == 3);
  const std::vector<std::string> names{"front", "rear", "cab"};
  CHECK(closest_match("frnt", names) == "front");
  CHECK(closest_match("raer", names) == "rear");
  CHECK_FALSE(closest_match("wheel", names).has_value());
}
