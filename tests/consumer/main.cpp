// Builds a series RLC circuit through the installed headers and checks its causality.
#include <bondgraph/causality.hpp>

#include <iostream>

int main() {
  using bondgraph::ElementKind;
  using bondgraph::Expr;
  bondgraph::BondGraphBuilder b;
  b.add_element("V", ElementKind::kSe, Expr::symbol("V"))
      .add_junction("loop", ElementKind::kOne)
      .add_storage_or_r("R", ElementKind::kR, bondgraph::ConstitutiveLaw::linear(2.0))
      .add_storage_or_r("L", ElementKind::kI, bondgraph::ConstitutiveLaw::linear(1.0))
      .add_storage_or_r("C", ElementKind::kC, bondgraph::ConstitutiveLaw::linear(0.25))
      .add_bond("V", "loop")
      .add_bond("loop", "R")
      .add_bond("loop", "L")
      .add_bond("loop", "C");
  const bondgraph::BondGraph graph = b.build();
  const bondgraph::CausalityResult result = bondgraph::assign_causality(graph);
  std::cout << bondgraph::format_causality(graph, result);
  return result.classification == bondgraph::CausalityClass::kIntegral && result.num_states() == 2 ? 0 : 1;
}
