#include "bondgraph/analysis.hpp"

#include <iostream>

#include <doctest/doctest.h>

#include "bondgraph/parser.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {
EquationSystem derive_text(const std::string& text) {
  SourceManager sources;
  Model m = parse_model(text, "m.bg", sources);
  DerivationOptions d;
  d.outputs = m.outputs;
  return derive_equations(m.graph, assign_causality(m.graph), d);
}
void dump(const EquationSystem& s) {
  const LinearModel& l = s.linear();
  for (const auto& st : s.states()) std::cout << st.name << " ";
  for (const auto& o : s.outputs()) std::cout << "[" << o.name << "]";
  std::cout << " C " << l.C.rows() << "x" << l.C.cols() << " D " << l.D.rows() << "x" << l.D.cols() << " G " << l.G.rows() << "x" << l.G.cols() << " Gs " << l.G_sparse.rows() << "x" << l.G_sparse.cols();
  std::cout << "\nA\n" << l.A << "\nB\n" << l.B << "\nC\n" << l.C << "\nD\n" << l.D << "\nF\n" << l.F << "\nG\n" << l.G << "\n";
}
}  // namespace

TEST_SUITE("analysis") {
TEST_CASE("explore") {
  dump(derive_text("bondgraph 1\nparam m = 2\nparam k = 800\nparam c = 8\nSe F = u\n1 v\nI mass = m\nC spring = 1 / k\nR damper = c\n"
                   "bond F -> v -> mass\nbond v -> spring\nbond v -> damper\noutput x = state(spring)\noutput vel = flow(mass)\noutput a = der(mass) / m\n"));
  dump(derive_text("bondgraph 1\nparam m = 4\nparam c = 0.5\n"
      "Sf drive = v\n1 j\nI mass = m\nR damper = c\n"
      "bond d: drive -> j\nbond j -> mass\nbond j -> damper\noutput force = effort(d)\noutput vm = flow(mass)\n"));
  dump(derive_text("bondgraph 1\nparam m1 = 3\nparam m2 = 5\nparam c = 7\n"
      "Sf drive = v\n0 n\nI mass2 = m2\n1 j\nI mass1 = m1\nR damper = c\n"
      "bond d: drive -> n\nbond n -> mass2\nbond n -> j\nbond j -> mass1\nbond j -> damper\noutput force = effort(d)\noutput v1 = flow(mass1)\noutput v2 = flow(mass2)\n"));
}
}
