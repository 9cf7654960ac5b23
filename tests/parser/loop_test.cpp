// for loops: a model written with loops derives exactly the equations of the same model written
// out. The rendered errors are in tests/parser/fail/loop_*.bg.
#include <doctest/doctest.h>

#include <string>
#include <tuple>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

EquationSystem derived(const std::string& text, const ParseOptions& o = {}) {
  return test::parse_and_derive(text, {}, o).system;
}

// The same linear system: states in the same order, and A, B, C, D equal to the last bit.
void check_same(const EquationSystem& a, const EquationSystem& b) {
  REQUIRE(a.states().size() == b.states().size());
  for (std::size_t i = 0; i < a.states().size(); ++i)
    CHECK(a.states()[i].name == b.states()[i].name);
  REQUIRE(a.inputs().size() == b.inputs().size());
  REQUIRE(a.outputs().size() == b.outputs().size());
  for (std::size_t k = 0; k < a.outputs().size(); ++k)
    CHECK(a.outputs()[k].name == b.outputs()[k].name);
  const LinearModel& la = a.linear();
  const LinearModel& lb = b.linear();
  CHECK(la.A.size() > 0);
  CHECK((la.A - lb.A).norm() == 0.0);
  CHECK((la.B - lb.B).norm() == 0.0);
  CHECK((la.C - lb.C).norm() == 0.0);
  CHECK((la.D - lb.D).norm() == 0.0);
}

const char* kModalLoop =
    "bondgraph 1\n"
    "param N = 3\n"
    "param mass = 2 [kg]\n"
    "param stiff = 100 [N/m]\n"
    "param damp = 0.5\n"
    "Se F = force\n"
    "0 shaft\n"
    "bond F -> shaft\n"
    "for n = 1 .. N\n"
    "  I m{n} = mass / n\n"
    "  C k{n} = 1 / (stiff * n^2)\n"
    "  R d{n} = damp * n\n"
    "  1 j{n}\n"
    "  bond shaft -> j{n}\n"
    "  bond j{n} -> m{n}\n"
    "  bond j{n} -> k{n}\n"
    "  bond j{n} -> d{n}\n"
    "  output x{n} = state(k{n})\n"
    "end\n"
    "input force = step(t)\n";

}  // namespace

TEST_SUITE("loops") {
  TEST_CASE("a modal model written with a loop is the model written out") {
    const char* written =
        "bondgraph 1\n"
        "param N = 3\n"
        "param mass = 2 [kg]\n"
        "param stiff = 100 [N/m]\n"
        "param damp = 0.5\n"
        "Se F = force\n"
        "0 shaft\n"
        "bond F -> shaft\n"
        "I m1 = mass / 1\nC k1 = 1 / (stiff * 1^2)\nR d1 = damp * 1\n1 j1\n"
        "bond shaft -> j1\nbond j1 -> m1\nbond j1 -> k1\nbond j1 -> d1\noutput x1 = state(k1)\n"
        "I m2 = mass / 2\nC k2 = 1 / (stiff * 2^2)\nR d2 = damp * 2\n1 j2\n"
        "bond shaft -> j2\nbond j2 -> m2\nbond j2 -> k2\nbond j2 -> d2\noutput x2 = state(k2)\n"
        "I m3 = mass / 3\nC k3 = 1 / (stiff * 3^2)\nR d3 = damp * 3\n1 j3\n"
        "bond shaft -> j3\nbond j3 -> m3\nbond j3 -> k3\nbond j3 -> d3\noutput x3 = state(k3)\n"
        "input force = step(t)\n";
    check_same(derived(kModalLoop), derived(written));
  }

  TEST_CASE("--set reaches a loop's bound, an empty range gives no iteration") {
    ParseOptions five;
    five.overrides = {{"N", "5"}};
    CHECK(derived(kModalLoop, five).states().size() == 10);
    ParseOptions none;
    none.overrides = {{"N", "0"}};
    const Model m = test::parse_and_derive(kModalLoop, {}, none).model;
    CHECK(m.graph.num_elements() == 2);  // F and the shaft
  }

  TEST_CASE("nested loops: the inner bounds and names use the outer variable") {
    // A triangle of springs: c{i}_{j} for j ≤ i, each on its own 1-junction with a mass.
    const Model m = test::parse_and_derive(
                        "bondgraph 1\n"
                        "param rows = 3\n"
                        "Se F = 1\n0 base\nbond F -> base\n"
                        "for i = 1 .. rows\n"
                        "  for j = 1 .. i\n"
                        "    1 v{i}_{j}\n"
                        "    I m{i}_{j} = i + j / 10\n"
                        "    C c{i}_{j} = 1 / (i * j)\n"
                        "    bond base -> v{i}_{j} -> m{i}_{j}\n"
                        "    bond v{i}_{j} -> c{i}_{j}\n"
                        "  end\n"
                        "end\n")
                        .model;
    CHECK(m.graph.num_elements() == 2 + 3 * 6);
    for (const char* name : {"m1_1", "m2_1", "m2_2", "m3_1", "m3_3", "c3_2"}) {
      CAPTURE(name);
      CHECK(m.graph.find_element(name).has_value());
    }
    CHECK_FALSE(m.graph.find_element("m1_2").has_value());
    const Element& mass = m.graph.element(*m.graph.find_element("m3_2"));
    CHECK(mass.law.expression.is_number(3.2));
  }

  TEST_CASE("loops inside submodels, instances inside loops") {
    // A chain of `cells` masses and springs as a submodel, instantiated twice by a loop; the
    // ports are the chain's ends. Checked against the same model written out.
    const char* looped =
        "bondgraph 1\n"
        "submodel chain(cells, k = 1000)\n"
        "  for n = 1 .. cells\n"
        "    1 v{n}\n"
        "    I m{n} = 1 + n\n"
        "    bond v{n} -> m{n}\n"
        "  end\n"
        "  for n = 1 .. cells - 1\n"
        "    0 s{n}\n"
        "    C k{n} = 1 / k\n"
        "    bond v{n} -> s{n} -> v{n+1}\n"
        "    bond s{n} -> k{n}\n"
        "  end\n"
        "  port v1\n"
        "  output end_speed = flow(m1)   # a name the loop made\n"
        "end\n"
        "param base = 500\n"
        "for side = 1 .. 2\n"
        "  Se push{side} = side\n"
        "  instance c{side} = chain(cells = 2 + side, k = base * side)\n"
        "  bond push{side} -> c{side}.v1\n"
        "end\n";
    std::string written =
        "bondgraph 1\n"
        "param base = 500\n";
    for (int side = 1; side <= 2; ++side) {
      const std::string c = std::string("c").append(std::to_string(side));
      const int cells = 2 + side;
      written += "param " + c + "_cells = " + std::to_string(cells) + "\n";
      written += "param " + c + "_k = base * " + std::to_string(side) + "\n";
      for (int n = 1; n <= cells; ++n) {
        const std::string i = std::to_string(n);
        written += "1 " + c + "_v" + i + "\nI " + c + "_m" + i + " = 1 + " + i + "\n";
        written += "bond " + c + "_v" + i + " -> " + c + "_m" + i + "\n";
      }
      for (int n = 1; n < cells; ++n) {
        const std::string i = std::to_string(n);
        const std::string next = std::to_string(n + 1);
        written += "0 " + c + "_s" + i + "\nC " + c + "_k" + i + " = 1 / " + c + "_k\n";
        written += "bond " + c + "_v" + i + " -> " + c + "_s" + i + " -> " + c + "_v" + next + "\n";
        written += "bond " + c + "_s" + i + " -> " + c + "_k" + i + "\n";
      }
      written += "output " + c + ".end_speed = flow(" + c + "_m1)\n";
      written += "Se push" + std::to_string(side) + " = " + std::to_string(side) + "\n";
      written += "bond push" + std::to_string(side) + " -> " + c + "_v1\n";
    }
    // The written-out model declares in another order; compare by sorting nothing: the states
    // follow the storage elements' order, so write the pushes as the loop does.
    const EquationSystem a = derived(looped);
    const EquationSystem b = derived(written);
    std::vector<std::string> sa, sb;
    for (const auto& s : a.states()) sa.push_back(s.name);
    for (const auto& s : b.states()) sb.push_back(s.name);
    CHECK(sa == sb);
    check_same(a, b);
  }

  TEST_CASE("a diagnostic inside a loop shows the body's line and names the iteration") {
    SourceManager sources;
    try {
      (void)parse_model(
          "bondgraph 1\nSe F = 1\n0 j\nbond F -> j\nfor n = 1 .. 2\n  C k{n} = 1 / stif\n  bond j "
          "-> "
          "k{n}\nend\n",
          "model.bg", sources);
      FAIL("expected an error");
    } catch (const ModelError& e) {
      CHECK(sources.render(e.diagnostics()) ==
            "model.bg:6:5: error: element 'k1' (C): unknown parameter 'stif'\n"
            "    C k{n} = 1 / stif\n"
            "      ^\n"
            "model.bg:5:1: note: in iteration n = 1\n"
            "  for n = 1 .. 2\n"
            "  ^\n"
            "model.bg:6:5: error: element 'k2' (C): unknown parameter 'stif'\n"
            "    C k{n} = 1 / stif\n"
            "      ^\n"
            "model.bg:5:1: note: in iteration n = 2\n"
            "  for n = 1 .. 2\n"
            "  ^\n");
    }
  }

  TEST_CASE("a long chain of inputs written by a loop is checked without deep recursion") {
    // 10^5 links in the Release run; the sanitized one samples 3*10^4.
    const std::size_t n = test::kSanitized ? 30000 : 100000;
    const std::string last = std::to_string(n), past = std::to_string(n + 1);
    std::string text =
        "bondgraph 1\ninput s0 = t\nfor n = 1 .. " + last + "\n  input s{n} = s{n-1}\nend\n";
    text += "Se F = s" + last + "\nI m = 1\nbond F -> m\n";
    const Model m = test::parse_and_derive(text).model;
    CHECK(m.signals.size() == n + 1);
    // The same chain the other way round: each input reads the next one, so the dimensional
    // check meets the longest chain first. It stays bounded and the model reads.
    std::string reversed = "bondgraph 1\nparam v = 1 [m/s]\nfor n = 1 .. " + last +
                           "\n  input s{n} = s{n+1}\nend\n";
    reversed += "input s" + past + " = v\nSf F = s1\nI m = 1 [kg]\nbond F -> m\n";
    const Model r = test::parse_and_derive(reversed).model;
    CHECK(r.signals.size() == n + 1);
    CHECK(quantity_dimension(r, "s" + last)->to_string() == "m/s");
  }

  TEST_CASE("der() of a storage element in derivative causality is a located error") {
    const std::string text =
        "bondgraph 1\nSe T = 1\n1 j\nI rotor1 = 1\nI rotor2 = 2\nR fr : e = f*abs(f)\n"
        "bond T -> j -> rotor1\nbond j -> rotor2\nbond j -> fr\noutput a2 = der(rotor2) / 2\n";
    SourceManager sources;
    const Model m = parse_model(text, "m.bg", sources);
    DerivationOptions d;
    d.outputs = m.outputs;
    try {
      (void)derive_equations(m.graph, assign_causality(m.graph), d);
      FAIL("der() of a storage element without a state must be refused");
    } catch (const ModelError& e) {
      CHECK(sources.render(e.diagnostics()) ==
            "m.bg:10:8: error: output 'a2': der(rotor2): storage 'rotor2' (I) is in derivative "
            "causality, so it has no state and no der() of its own; ask for its effort or flow, or "
            "for the state it is tied to\n  output a2 = der(rotor2) / 2\n         ^\n");
    }
  }

  TEST_CASE("a long chain of parameters is evaluated in either order without recursion") {
    // p{n} = p{n+1} + 1 declared from the top down: evaluating p1 first meets the whole chain.
    std::string text = "bondgraph 1\nfor n = 1 .. 100000\n  param p{n} = p{n+1} + 1 [N]\nend\n";
    text += "param p100001 = 0.5 [N]\nSe F = p1\nI m = 1 [kg]\nbond F -> m\n";
    const Model m = test::parse_and_derive(text).model;
    CHECK(m.graph.parameter_value("p1") == 100000.5);  // exact in binary
    CHECK(quantity_dimension(m, "p1")->to_string() == "N");
    // A cycle through the chain is still one error, at the parameter met again.
    const std::string cycle = "bondgraph 1\nparam a = c + 1\nparam b = a * 2\nparam c = b\n";
    SourceManager sources;
    try {
      (void)parse_model(cycle + "Se F = a\nI m = 1\nbond F -> m\n", "m.bg", sources);
      FAIL("a cycle of parameters must be refused");
    } catch (const ModelError& e) {
      CHECK(sources.render(e.diagnostics()) ==
            "m.bg:2:7: error: parameter 'a' depends on itself\n  param a = c + 1\n        ^\n");
    }
  }
}

TEST_CASE("names a loop makes are read after it, by {EXPR} of the parameters, and follow --set") {
  const std::string text =
      "bondgraph 1\nparam N = 3\nSe F = 1\n0 shaft\nbond F -> shaft\nfor n = 1 .. N\n  1 j{n}\n"
      "  C k{n} = 1\n  R r{n} = 1\n  bond shaft -> j{n}\n  bond j{n} -> k{n}\n  bond j{n} -> r{n}\n"
      "end\noutput last = state(k{N})\noutput before = effort(r{N - 1})\n";
  for (const auto& [n, last, before] : {std::tuple{3, "q_k3", "r2"}, std::tuple{5, "q_k5", "r4"}}) {
    ParseOptions o;
    o.overrides = {{"N", std::to_string(n)}};
    SourceManager sources;
    const Model m = parse_model(text, "m.bg", sources, o);
    REQUIRE(m.outputs.size() == 2);
    CHECK(m.outputs[0].target == last);
    CHECK(m.outputs[1].target == before);
    // The same outputs written out by hand derive the same equations.
    std::string by_hand = text.substr(0, text.find("output last"));
    by_hand += "output last = state(k";
    by_hand += std::to_string(n);
    by_hand += ")\noutput before = effort(r";
    by_hand += std::to_string(n - 1);
    by_hand += ")\n";
    check_same(derived(text, o), derived(by_hand, o));
  }
  // Outside a loop, `{EXPR}` reads only parameters declared before it.
  SourceManager sources;
  try {
    (void)parse_model("bondgraph 1\nC c{M} = 1\n", "m.bg", sources);
    FAIL("expected an error");
  } catch (const ModelError& e) {
    CHECK(e.diagnostics().front().message ==
          "{M}: 'M' is not a parameter declared before this line");
  }
}

TEST_CASE("an error in a submodel's body that no instance changes is reported once") {
  const std::string text =
      "bondgraph 1\nsubmodel cell(m)\n  I mass = m\n  R damper = cc\n  0 node\n  bond node -> mass\n"
      "  bond node -> damper\n  port node\nend\nfor n = 1 .. 4\n  instance c{n} = cell(m = n)\n"
      "end\n";
  SourceManager sources;
  try {
    (void)parse_model(text, "m.bg", sources);
    FAIL("expected an error");
  } catch (const ModelError& e) {
    // One error for the unknown 'cc' in the body, in the body's words, naming the instances.
    std::size_t unknown = 0;
    for (const Diagnostic& d : e.diagnostics()) {
      if (d.message.find("unknown parameter 'cc'") == std::string::npos) continue;
      ++unknown;
      CHECK(d.message == "element 'damper' (R): unknown parameter 'cc'");
      CHECK(d.location.line == 4);
      REQUIRE(!d.notes.empty());
      CHECK(d.notes.front().message == "in instances 'c1', 'c2', 'c3', 'c4' of submodel 'cell'");
    }
    CHECK(unknown == 1);
    // The rendering shows the body's line as written.
    CHECK(sources.render(e.diagnostics()).find("    R damper = cc\n") != std::string::npos);
  }
}
