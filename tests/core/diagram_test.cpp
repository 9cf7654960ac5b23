#include "bondgraph/diagram.hpp"

#include <doctest/doctest.h>

#include "bondgraph/examples.hpp"

using namespace bondgraph;

TEST_CASE("Diagram: half-arrows for power, strokes where the effort is received") {
  const BondGraph g = examples::quarter_car();
  const CausalityResult r = assign_causality(g);
  const std::string dot = to_dot(g, &r);
  CHECK(dot.rfind("digraph bondgraph {\n", 0) == 0);
  CHECK(dot.find("n0 [label=\"Sf:road\", tooltip=\"road\"];") != std::string::npos);
  CHECK(dot.find("n1 [label=\"0\\ntyre\", tooltip=\"tyre\"];") != std::string::npos);
  // b1 road -> tyre: the tyre junction sets the effort, so the road end (tail) gets the stroke.
  CHECK(dot.find("n0 -> n1 [dir=both, arrowhead=lnormal, arrowtail=tee, label=\"b1\"];") !=
        std::string::npos);
  // b4 wheel -> mu: the junction sets the effort on the mass (integral), the stroke is at the mass.
  CHECK(dot.find("n3 -> n4 [dir=both, arrowhead=teelnormal, arrowtail=none, label=\"b4\"];") !=
        std::string::npos);
  // Without causality only the power direction is drawn.
  CHECK(to_dot(g).find("n0 -> n1 [dir=both, arrowhead=lnormal, arrowtail=none, label=\"b1\"];") !=
        std::string::npos);
}

TEST_CASE("Diagram: conflicting bonds are red") {
  BondGraphBuilder b;
  b.add_element("v1", ElementKind::kSf, 1.0)
      .add_element("v2", ElementKind::kSf, 2.0)
      .add_junction("J", ElementKind::kOne)
      .add_storage_or_r("R", ElementKind::kR, ConstitutiveLaw::linear(1.0))
      .add_bond("v1", "J")
      .add_bond("v2", "J")
      .add_bond("J", "R");
  const BondGraph g = b.build();
  const CausalityResult r = assign_causality(g);
  const std::string dot = to_dot(g, &r);
  CHECK(dot.find("label=\"b1\", color=red") != std::string::npos);
  CHECK(dot.find("label=\"b2\", color=red") != std::string::npos);
  CHECK(dot.find("label=\"b3\", color=red") == std::string::npos);
}
