#include "bondgraph/parser.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <doctest/doctest.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/simulation.hpp"
#include "test_util.hpp"

using namespace bondgraph;
namespace fs = std::filesystem;

namespace {

using bondgraph::test::read_file;

using bondgraph::test::kSource;


Model parse(const std::string& text, ParseOptions o = {}) {
  SourceManager sources;
  try {
    return parse_model(text, "m.bg", sources, o);
  } catch (const ModelError& e) {
    FAIL(sources.render(e.diagnostics()));
    throw;
  }
}

std::string errors(const std::string& text, ParseOptions o = {}) {
  SourceManager sources;
  try {
    (void)parse_model(text, "m.bg", sources, o);
  } catch (const ModelError& e) {
    return sources.render(e.diagnostics());
  }
  return "";
}

double param(const Model& m, const std::string& name) {
  return *m.graph.parameter_value(name);
}

// What `bgsim check` reports, followed by the explicit equations: the golden text of a model.
std::string describe(const Model& m) {
  const CausalityResult c = assign_causality(m.graph);
  std::string out = std::to_string(m.graph.num_elements()) + " elements, " +
                    std::to_string(m.graph.num_bonds()) + " bonds, " +
                    std::to_string(c.num_states()) +
                    " states; causality: " + to_string(c.classification) + "\n";
  DerivationOptions o;
  o.outputs = m.outputs;
  const EquationSystem s = derive_equations(m.graph, c, o);
  if (!s.has_explicit_form()) {
    // Large tied systems are eliminated in numbers (docs/equations.md, "Fields"): the physics
    // is checked where the model is tested (the FE beam: tests/parser/field_syntax_test.cpp).
    return out + "no explicit form: " + s.parameters_fixed().value_or("(no reason given)") + "\n";
  }
  for (std::size_t i = 0; i < s.states().size(); ++i) {
    out += "d" + s.states()[i].name + "/dt = " + s.explicit_state_equations()[i].to_string() + "\n";
  }
  for (std::size_t k = 0; k < s.outputs().size(); ++k) {
    out += s.outputs()[k].name + " = " + s.explicit_outputs()[k].to_string() + "\n";
  }
  for (const AlgebraicVariable& z : s.algebraic()) out += "0 = " + z.residual.to_string() + "\n";
  return out;
}

}  // namespace

TEST_CASE("Language: expressions keep the usual precedence and associativity") {
  const Model m = parse(
      "bondgraph 1\n"
      "param a = 2 - 3 - 4\n"        // left associative: −5
      "param b = 2 ^ 3 ^ 2\n"        // right associative: 512
      "param c = -2 ^ 2\n"           // −(2²) = −4
      "param d = 2 * (3 + 4) / 7\n"  // 2
      "param e = sqrt(16) + abs(-3) + atan2(0, 1)\n"
      "param f = .5e1 + 1.\n"  // 6
      "param g = a * b\n");    // parameters may use parameters
  CHECK(param(m, "a") == -5.0);
  CHECK(param(m, "b") == 512.0);
  CHECK(param(m, "c") == -4.0);
  CHECK(param(m, "d") == 2.0);
  CHECK(param(m, "e") == 7.0);
  CHECK(param(m, "f") == 6.0);
  CHECK(param(m, "g") == -2560.0);
}

TEST_CASE("Language: units scale values to SI") {
  const Model m = parse(
      "bondgraph 1\n"
      "param v = 100 [km/h]\n"
      "param k = 375 [kN/m]\n"
      "param c = 31.895 [kN*s/m]\n"
      "param a = 1 [m/s^2]\n"
      "param w = 60 [rpm]\n"
      "param x = 3 [mm]\n");
  CHECK(param(m, "v") == doctest::Approx(100.0 / 3.6));
  CHECK(param(m, "k") == doctest::Approx(375e3));
  CHECK(param(m, "c") == doctest::Approx(31895.0));
  CHECK(param(m, "a") == 1.0);
  CHECK(param(m, "w") == doctest::Approx(2 * M_PI));
  CHECK(param(m, "x") == doctest::Approx(3e-3));
}

TEST_CASE("Language: outputs naming nothing are errors with the name") {
  CHECK(errors("bondgraph 1\nSe F = 1\nI m = 1\nbond F -> m\noutput v = flow(nowhere)\n") ==
        "m.bg:5:8: error: flow(nowhere): no bond, and no element with a single bond, is called "
        "'nowhere'\n"
        "  output v = flow(nowhere)\n"
        "         ^\n");
}

TEST_CASE("Language: a model's parts arrive in the graph as written") {
  const Model m = parse(
      "bondgraph 1\n"
      "param c = 2\n"
      "Se F = force\n"
      "1 v\n"
      "I mass = 3 [kg]\n"
      "C spring : e = 4*q + q^3\n"
      "R damper : e = c*f + 0.5*f*abs(f)\n"
      "TF lever = 2\n"
      "1 tip\n"
      "R tipdamp = 1\n"
      "bond F ->| v -> mass\n"
      "bond v -> spring\n"
      "bond v -> damper\n"
      "bond lin: v -> lever.p1\n"
      "bond lever.p2 ->| tip -> tipdamp fixed\n"
      "hint mass integral fixed\n"
      "output a = der(mass) / 3\n"
      "output s = effort(spring)\n"
      "output w = flow(lin)\n"
      "simulate t_end = 2 [min], dt = 5 [ms], solver = cvode-adams, rtol = 1e-8\n");
  const BondGraph& g = m.graph;
  CHECK(g.num_elements() == 8);
  REQUIRE(g.num_bonds() == 7);
  // F ->| v: the stroke at v, so F sets the effort, preferred.
  CHECK(g.bond(0).hint.strength == HintStrength::kPreferred);
  CHECK(g.bond(0).hint.sets_effort);
  CHECK_FALSE(g.bond(1).hint.active());
  CHECK(g.bond(4).name == "lin");
  CHECK(g.bond(4).head_port == Port::kP1);
  CHECK(g.bond(5).tail_port == Port::kP2);
  CHECK(g.bond(5).hint.strength == HintStrength::kFixed);  // 'fixed' applies to the stroked link
  CHECK_FALSE(g.bond(6).hint.active());
  const Element& spring = g.element(*g.find_element("spring"));
  CHECK(spring.law.form == ConstitutiveLaw::Form::kEffortOf);
  CHECK(spring.law.expression.to_string() == "4*q + q^3");
  const Element& damper = g.element(*g.find_element("damper"));
  CHECK(damper.law.expression.to_string() == "c*f + 0.5*f*abs(f)");
  CHECK(g.element(*g.find_element("mass")).hint.strength == HintStrength::kFixed);
  REQUIRE(m.outputs.size() == 3);
  CHECK(m.outputs[0].kind == OutputRequest::Kind::kExpression);
  CHECK(m.outputs[0].expression.to_string() == "0.3333333333333333*der_p_mass");
  CHECK(m.outputs[1].kind == OutputRequest::Kind::kEffort);
  CHECK(m.outputs[1].target == "spring");
  CHECK(m.outputs[2].kind == OutputRequest::Kind::kFlow);
  CHECK(m.simulation.t_end == 120.0);
  CHECK(m.simulation.dt == doctest::Approx(5e-3));
  CHECK(m.simulation.solver == "cvode-adams");
  CHECK(m.simulation.rtol == 1e-8);
}

TEST_CASE("Language: --set overrides parameters and settings, with units") {
  ParseOptions o;
  o.overrides = {{"k", "20 [kN/m]"}, {"t_end", "3"}, {"solver", "rk4"}};
  const Model m = parse("bondgraph 1\nparam k = 1\nsimulate t_end = 10\n", o);
  CHECK(param(m, "k") == 20e3);
  CHECK(m.simulation.t_end == 3.0);
  CHECK(m.simulation.solver == "rk4");
  ParseOptions bad;
  bad.overrides = {{"kk", "1"}};
  CHECK(errors("bondgraph 1\nparam k = 1\n", bad) ==
        "error: --set: no parameter or setting is called 'kk'; did you mean 'k'?\n");
}

TEST_CASE("Language: includes are read relative to the including file") {
  const fs::path dir = fs::temp_directory_path() / "bondgraph_include_test";
  fs::create_directories(dir / "parts");
  std::ofstream(dir / "parts" / "params.bg") << "bondgraph 1\nparam m = 2 [kg]\n";
  std::ofstream(dir / "model.bg")
      << "bondgraph 1\ninclude \"parts/params.bg\"\nSe F = 1\nI mass = m\nbond F -> mass\n";
  SourceManager sources;
  const Model m = load_model(dir / "model.bg", sources);
  CHECK(param(m, "m") == 2.0);
  CHECK(m.graph.num_bonds() == 1);
  // The include's bounds are options (ParseLimits; --limit include-bytes=N, include-depth=N).
  auto refusal = [&](const ParseOptions& o) {
    SourceManager s;
    try {
      (void)load_model(dir / "model.bg", s, o);
    } catch (const ModelError& e) {
      return s.render(e.diagnostics());
    }
    return std::string();
  };
  ParseOptions small;
  small.limits.max_include_bytes = 10;
  CHECK(refusal(small).find("parts/params.bg': larger than 10 bytes "
                            "(ParseLimits::max_include_bytes, --limit include-bytes=N)") !=
        std::string::npos);
  ParseOptions shallow;
  shallow.limits.max_include_depth = 1;  // the model itself is one level
  CHECK(refusal(shallow).find("includes nested more than 1 deep (ParseLimits::max_include_depth") !=
        std::string::npos);
  shallow.limits.max_include_depth = 2;
  CHECK(refusal(shallow).empty());
  fs::remove_all(dir);
}

// The roads' harmonics are bounded in all (ParseLimits::max_road_harmonics), before any is
// generated: one error, at the road that goes over, also when --set raises a road's harmonics.
TEST_CASE("Language: the harmonics of all the roads together are bounded") {
  const std::string text =
      "bondgraph 1\nparam n = 100\n"
      "input z1 = iso8608(class = C, speed = 72 [km/h], seed = 1, harmonics = n)\n"
      "input z2 = iso8608(class = C, speed = 72 [km/h], seed = 2, harmonics = n)\n"
      "input z3 = iso8608(class = C, speed = 72 [km/h], seed = 3, harmonics = 100)\n"
      "Se F = 1 [N]\nI m = 1 [kg]\nbond F -> m\n";
  auto refusal = [&](const ParseOptions& o) {
    SourceManager s;
    try {
      (void)parse_model(text, "roads.bg", s, o);
    } catch (const ModelError& e) {
      return s.render(e.diagnostics());
    }
    return std::string();
  };
  ParseOptions o;
  o.limits.max_road_harmonics = 300;
  CHECK(refusal(o).empty());
  o.limits.max_road_harmonics = 250;
  CHECK(refusal(o) ==
        "roads.bg:5:12: error: iso8608: with this road's 100 harmonics the model's roads have 300, "
        "more than the 250 allowed in all (each is summed at every evaluation of its road); give "
        "the roads fewer harmonics, or raise the limit (ParseLimits::max_road_harmonics, bgsim "
        "--limit road-harmonics=N)\n"
        "  input z3 = iso8608(class = C, speed = 72 [km/h], seed = 3, harmonics = 100)\n"
        "             ^\n");
  // Raised by an override after the check: counted again with the final values, once.
  o.limits.max_road_harmonics = 300;
  o.overrides = {{"n", "150"}};
  const std::string raised = refusal(o);
  CHECK(raised.find("roads.bg:4:12: error: iso8608: with this road's 150 harmonics the model's "
                    "roads have 300, more than the 300") == std::string::npos);
  CHECK(raised.find("roads.bg:5:12: error: iso8608: with this road's 100 harmonics the model's "
                    "roads have 400, more than the 300 allowed in all") != std::string::npos);
  CHECK(raised.find("error", raised.find("error") + 1) == std::string::npos);
}

// Every file in tests/parser/fail is a model with mistakes; beside it, the exact diagnostics.
TEST_CASE("Language: the failing models give exactly their expected diagnostics") {
  const fs::path dir = kSource / "tests" / "parser" / "fail";
  const fs::path saved = fs::current_path();
  fs::current_path(dir);  // diagnostics name files as given: relative to this folder
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".bg") continue;
    ++count;
    const std::string name = entry.path().filename().string();
    SourceManager sources;
    std::string got;
    try {
      const Model m = load_model(name, sources);
      got = sources.render(m.warnings);
      const CausalityResult c = assign_causality(m.graph);
      got += sources.render(c.diagnostics(m.graph));
    } catch (const ModelError& e) {
      got = sources.render(e.diagnostics());
    }
    INFO("model ", name);
    CHECK(got == read_file(entry.path().parent_path() / (entry.path().stem().string() + ".expected")));
  }
  fs::current_path(saved);
  CHECK(count >= 19);
}

// Every model in models/examples parses, and gives the equations written beside it in
// tests/parser/expected (checked by hand against the physics; tests/core derives the same
// systems from graphs built in code).
TEST_CASE("Language: the example models give their expected equations") {
  const fs::path dir = kSource / "models" / "examples";
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".bg") continue;
    ++count;
    SourceManager sources;
    INFO("model ", entry.path().filename().string());
    try {
      const Model m = load_model(entry.path(), sources);
      CHECK(describe(m) == read_file(kSource / "tests" / "parser" / "expected" /
                                (entry.path().stem().string() + ".txt")));
    } catch (const ModelError& e) {
      FAIL(sources.render(e.diagnostics()));
    }
  }
  CHECK(count >= 8);
}

TEST_CASE("Language: the series RLC file reproduces the closed-form natural frequency") {
  SourceManager sources;
  const Model m = load_model(kSource / "models" / "examples" / "series_rlc.bg", sources);
  const EquationSystem s = derive_equations(m.graph, assign_causality(m.graph));
  // ẍ + (R/L) ẋ + x/(LC) = 0 with R = 2, L = 1, C = 0.25: λ = −1 ± j√3.
  const Eigen::MatrixXd a = s.linear().A;
  CHECK(a.trace() == doctest::Approx(-2.0));
  CHECK(a.determinant() == doctest::Approx(4.0));
}

// Inputs that once broke the parser (or were written to try): each must end in a model or a
// ModelError, never a crash, a hang or a stack overflow.
TEST_CASE("Language: fuzz regressions parse or fail cleanly") {
  const fs::path dir = kSource / "tests" / "parser" / "fuzz_regressions";
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    ++count;
    SourceManager sources;
    INFO("input ", entry.path().filename().string());
    try {
      const Model m = parse_model(read_file(entry.path()), entry.path().filename().string(), sources);
      (void)assign_causality(m.graph);
    } catch (const ModelError& e) {
      CHECK_FALSE(e.diagnostics().empty());
    }
  }
  CHECK(count >= 6);
}

TEST_CASE("Language: nesting is bounded with a clear error") {
  CHECK(
      errors("bondgraph 1\nparam a = " + std::string(300, '(') + "1" + std::string(300, ')') + "\n")
          .rfind("m.bg:2:211: error: expression nested too deeply (more than 200 levels)\n", 0) ==
      0);
  // A chain is a tree as deep as it is long: bounded at 1000, wherever an expression is read.
  auto chain = [](const char* op, int terms) {
    std::string e = "2";
    for (int k = 1; k < terms; ++k) e += std::string(" ") + op + " 2";
    return e;
  };
  const std::string model = "\nSe s = x\nC c = 1\n0 j\nbond s -> j -> c\n";
  CHECK(errors("bondgraph 1\nparam x = " + chain("+", 1000) + model).empty());
  CHECK(errors("bondgraph 1\nparam x = " + chain("-", 1001) + model)
            .rfind("m.bg:2:4009: error: expression too deep: more than 1000 operations in a chain "
                   "(split a long sum or product with parameters)\n",
                   0) == 0);
  // 10⁵ terms overflowed the stack (SIGSEGV) before the bound.
  CHECK(errors("bondgraph 1\nparam x = " + chain("+", 100000) + model).find("too deep") !=
        std::string::npos);
  CHECK(errors("bondgraph 1\nparam x = (" + chain("*", 600) + ") - " + chain("-", 500) + model)
            .find("error: expression too deep") != std::string::npos);
  CHECK(errors("bondgraph 1\nparam x = -(" + chain("^", 150) + ")" + model)
            .find("expression too deep") == std::string::npos);  // 200 levels nest before
  ParseOptions deep;
  deep.overrides = {{"x", chain("+", 5000)}};
  CHECK(errors("bondgraph 1\nparam x = 1" + model, deep).find("expression too deep") !=
        std::string::npos);
  CHECK(errors("bondgraph 1\ninclude \"/dev/zero\"\n") ==
        "m.bg:2:9: error: cannot include '/dev/zero': not a regular file (a device, a FIFO or a "
        "socket)\n"
        "  include \"/dev/zero\"\n"
        "          ^\n");
  CHECK(errors("bondgraph 1\ninclude \"/nonexistent/part.bg\"\n")
            .rfind("m.bg:2:9: error: cannot include '/nonexistent/part.bg': no such file\n", 0) == 0);
  CHECK(errors("bondgraph 1\ninclude \"/tmp\"\n")
            .rfind("m.bg:2:9: error: cannot include '/tmp': it is a directory\n", 0) == 0);
}

TEST_CASE("Language: a model file is read only when it is a regular file within the size bound") {
  auto refusal = [](const std::filesystem::path& path, std::uintmax_t max_bytes) {
    try {
      (void)read_input_file(path, max_bytes, "model");
    } catch (const ModelError& e) {
      REQUIRE(e.diagnostics().size() == 1);
      return e.diagnostics().front().message;
    }
    return std::string("read");
  };
  // A device would be read for ever (/dev/zero) or block (a FIFO): refused before reading.
  CHECK(refusal("/dev/zero", 1 << 30) ==
        "cannot read the model '/dev/zero': not a regular file (a device, a FIFO or a socket)");
  CHECK(refusal("/tmp", 1 << 30) == "cannot read the model '/tmp': it is a directory");
  CHECK(refusal("/nonexistent/m.bg", 1 << 30) ==
        "cannot read the model '/nonexistent/m.bg': no such file");
  const std::filesystem::path model = kSource / "models/examples/quarter_car.bg";
  const auto size = std::filesystem::file_size(model);
  CHECK(read_input_file(model, size, "model") == read_file(model));
  CHECK(refusal(model, size - 1).find("bytes, more than the " + std::to_string(size - 1) +
                                      " read at most (ParseLimits::max_file_bytes") !=
        std::string::npos);
  // load_model takes its bound from ParseOptions.
  SourceManager sources;
  ParseOptions po;
  po.limits.max_file_bytes = 10;
  CHECK_THROWS_AS((void)load_model(model, sources, po), ModelError);
  CHECK_NOTHROW((void)load_model(model, sources));
}

TEST_SUITE("submodels") {
  // Two quarter-car corners from one submodel, with defaults, a local parameter, an output and a
  // nested instance; checked against the same model written out by hand.
  const char* kCorners =
      "bondgraph 1\n"
      "param ms = 250\n"
      "submodel spring_damper(k, c = 1000)\n"
      "  1 deflection\n  C spring = 1 / k\n  R damper = c\n"
      "  bond deflection -> spring\n  bond deflection -> damper\n"
      "  port deflection\n"
      "end\n"
      "submodel corner(k, c = 1000, mu = 35, kt = 160000)\n"
      "  param m_wheel = mu * 1   # local, from an argument\n"
      "  0 tyre\n  C tyre_spring = 1 / kt\n  1 wheel\n  I wheel_mass = m_wheel\n  0 strut\n"
      "  instance sd = spring_damper(k = k, c = c)\n"
      "  bond tyre -> tyre_spring\n  bond tyre -> wheel -> wheel_mass\n"
      "  bond wheel -> strut -> sd.deflection\n"
      "  port tyre, strut\n"
      "  output defl = state(sd_spring)\n"
      "end\n"
      "input zf = 0.01 * sin(2 * pi * t)\n"
      "input zr = delay(zf, 0.2)\n"
      "Sf front_road = zf\nSf rear_road = zr\n"
      "instance front = corner(k = 16000)\n"
      "instance rear = corner(k = 20 [kN/m], c = 1200, mu = 40)\n"
      "1 body\nI body_mass = ms\n"
      "bond front_road -> front.tyre\nbond rear_road -> rear.tyre\n"
      "bond front.strut -> body\nbond rear.strut -> body\nbond body -> body_mass\n"
      "output acc = der(body_mass) / ms\n";

  TEST_CASE(
      "instances: prefixed names, arguments and defaults, nested instances, outputs "
      "INSTANCE.NAME") {
    const Model m = parse(kCorners);
    for (const char* e : {"front_tyre", "front_wheel_mass", "front_sd_spring", "front_sd_damper",
                          "rear_sd_spring", "rear_wheel_mass"}) {
      CAPTURE(e);
      CHECK(m.graph.find_element(e).has_value());
    }
    std::map<std::string, double> p;
    for (const Parameter& q : m.graph.parameters()) p[q.name] = q.value;
    CHECK(p.at("front_k") == 16000.0);
    CHECK(p.at("front_c") == 1000.0);  // the default
    CHECK(p.at("rear_k") == 20000.0);  // with its unit
    CHECK(p.at("rear_mu") == 40.0);
    CHECK(p.at("rear_m_wheel") == 40.0);   // a local parameter of the body
    CHECK(p.at("front_sd_k") == 16000.0);  // the nested instance's, from the outer argument
    CHECK(p.at("rear_sd_c") == 1200.0);
    std::vector<std::string> outputs;
    for (const auto& o : m.outputs) outputs.push_back(o.name);
    CHECK(outputs == std::vector<std::string>{"front.defl", "rear.defl", "acc"});
  }

  TEST_CASE("an expanded model derives the same equations as the one written out") {
    const char* written =
        "bondgraph 1\n"
        "param ms = 250\n"
        "param front_k = 16000\nparam front_c = 1000\nparam front_mu = 35\nparam front_kt = "
        "160000\n"
        "param rear_k = 20000\nparam rear_c = 1200\nparam rear_mu = 40\nparam rear_kt = 160000\n"
        "input zf = 0.01 * sin(2 * pi * t)\ninput zr = delay(zf, 0.2)\n"
        "Sf front_road = zf\nSf rear_road = zr\n"
        "0 front_tyre\nC front_tyre_spring = 1 / front_kt\n1 front_wheel\nI front_wheel_mass = "
        "front_mu\n"
        "0 front_strut\n1 front_sd_deflection\nC front_sd_spring = 1 / front_k\nR front_sd_damper "
        "= front_c\n"
        "0 rear_tyre\nC rear_tyre_spring = 1 / rear_kt\n1 rear_wheel\nI rear_wheel_mass = rear_mu\n"
        "0 rear_strut\n1 rear_sd_deflection\nC rear_sd_spring = 1 / rear_k\nR rear_sd_damper = "
        "rear_c\n"
        "bond front_tyre -> front_tyre_spring\nbond front_tyre -> front_wheel -> front_wheel_mass\n"
        "bond front_wheel -> front_strut -> front_sd_deflection -> front_sd_spring\nbond "
        "front_sd_deflection -> front_sd_damper\n"
        "bond rear_tyre -> rear_tyre_spring\nbond rear_tyre -> rear_wheel -> rear_wheel_mass\n"
        "bond rear_wheel -> rear_strut -> rear_sd_deflection -> rear_sd_spring\nbond "
        "rear_sd_deflection -> rear_sd_damper\n"
        "1 body\nI body_mass = ms\n"
        "bond front_road -> front_tyre\nbond rear_road -> rear_tyre\n"
        "bond front_strut -> body\nbond rear_strut -> body\nbond body -> body_mass\n"
        "output acc = der(body_mass) / ms\n";
    auto linear = [](const Model& m) {
      DerivationOptions d;
      d.outputs = m.outputs;
      return derive_equations(m.graph, assign_causality(m.graph), d);
    };
    const Model a = parse(kCorners);
    const Model b = parse(written);
    const EquationSystem sa = linear(a);
    const EquationSystem sb = linear(b);
    REQUIRE(sa.states().size() == sb.states().size());
    for (std::size_t i = 0; i < sa.states().size(); ++i)
      CHECK(sa.states()[i].name == sb.states()[i].name);
    CHECK((sa.linear().A - sb.linear().A).norm() == 0.0);
    CHECK((sa.linear().B - sb.linear().B).norm() == 0.0);
    // The last output, acc, is row 2 of the expanded model and row 0 of the written one.
    CHECK((sa.linear().C.row(2) - sb.linear().C.row(0)).norm() == 0.0);
  }

  TEST_CASE("a submodel that instantiates itself is stopped") {
    const std::string e = errors(
        "bondgraph 1\nsubmodel loop(k)\n  instance inner = loop(k = k)\n  C c = 1 / "
        "k\nend\ninstance x = loop(k = 1)\n");
    CHECK_MESSAGE(e.find("instance 'x_inner': submodel 'loop' contains itself (loop -> loop); "
                         "a submodel cannot be recursive") != std::string::npos,
                  e);
    // Stopped at once: one note (the instance x), not sixteen.
    CHECK(e.find("x_inner_inner") == std::string::npos);
  }

  TEST_CASE("did-you-mean is computed for the first 50 unknown names, then no more") {
    // Each suggestion scans every name: bounded, so that 4000 misses cost 50 scans, not 4000.
    std::string text = "bondgraph 1\nfor i = 1 .. 120\n  C c{i} = 1\n  1 j{i}\n  bond j{i} -> c{i}\n"
                       "  bond x{i} -> j{i}\nend\n";
    SourceManager sources;
    try {
      (void)parse_model(text, "m.bg", sources);
      FAIL("accepted");
    } catch (const ModelError& e) {
      std::size_t unknown = 0, suggested = 0;
      for (const Diagnostic& d : e.diagnostics()) {
        if (d.message.find("unknown element 'x") == std::string::npos) continue;
        ++unknown;
        if (d.message.find("did you mean") != std::string::npos) ++suggested;
      }
      CHECK(unknown == 120);
      CHECK(suggested == 50);
    }
  }

  TEST_CASE("a nest of 17 distinct submodels is refused with its path, not called recursive") {
    std::string text = "bondgraph 1\nsubmodel s16(x)\n  C c = x\nend\n";
    for (int i = 15; i >= 0; --i) {
      text += "submodel s" + std::to_string(i) + "(x)\n  instance a = s" + std::to_string(i + 1) +
              "(x = x)\nend\n";
    }
    text += "instance top = s0(x = 1)\n";
    const std::string e = errors(text);
    CHECK_MESSAGE(e.find("submodels nested more than 16 deep (s0 -> s1 -> s2 -> s3 -> s4 -> s5 -> "
                         "s6 -> s7 -> s8 -> s9 -> s10 -> s11 -> s12 -> s13 -> s14 -> s15 -> "
                         "s16)") != std::string::npos,
                  e);
    CHECK(e.find("itself") == std::string::npos);
  }

  TEST_CASE("a nest of loops too large for the budget is refused before it runs") {
    ParseOptions o;
    o.limits.max_statements = 1'000'000;
    const std::string text =
        "bondgraph 1\nparam n = 10000\nfor i = 1 .. n\n  for j = 1 .. n\n    C c{i}_{j} = 1\n"
        "  end\nend\n";
    const std::string e = errors(text, o);
    CHECK_MESSAGE(e.find("for i = 1 .. 10000: 10000 iterations of at least 10000 statements "
                         "each are more than the 1000000 statements") != std::string::npos,
                  e);
  }

  TEST_CASE("--set reaches an instance's parameter by its prefixed name") {
    ParseOptions o;
    o.overrides = {{"rear_c", "900"}};
    const Model m = parse(kCorners, o);
    for (const Parameter& q : m.graph.parameters()) {
      if (q.name == "rear_c") CHECK(q.value == 900.0);
      if (q.name == "rear_sd_c") CHECK(q.value == 900.0);  // follows: its argument is rear_c
    }
  }
}

TEST_CASE("Language: errors stop at 200, the last line says so") {
  std::string text = "bondgraph 1\n";
  for (int i = 0; i < 500; ++i)
    text += "C c" + std::to_string(i) + " = 1 / unknown" + std::to_string(i) + "\n";
  SourceManager sources;
  try {
    (void)parse_model(text, "m.bg", sources);
    FAIL("expected errors");
  } catch (const ModelError& e) {
    CHECK(e.diagnostics().size() == 201);
    CHECK(e.diagnostics().back().message == "too many errors; the first 200 are shown");
  }
}

TEST_CASE("submodels: instances that multiply without bound are stopped with one error") {
  std::string text = "bondgraph 1\nsubmodel a0(k)\n  C c = 1 / k\nend\n";
  for (int i = 1; i <= 12; ++i) {
    text += "submodel a" + std::to_string(i) + "(k)\n";
    for (int j = 0; j < 10; ++j)
      text += "  instance x" + std::to_string(j) + " = a" + std::to_string(i - 1) + "(k = k)\n";
    text += "end\n";
  }
  text += "instance top = a12(k = 1)\n";
  SourceManager sources;
  try {
    (void)parse_model(text, "m.bg", sources);
    FAIL("expected an error");
  } catch (const ModelError& e) {
    REQUIRE(e.diagnostics().size() == 1);
    CHECK(e.diagnostics().front().message.find("instances and loops expand to more than") !=
          std::string::npos);
  }
}

TEST_CASE("Language: a file with CRLF line endings is the same model as with LF") {
  const std::string lf =
      "bondgraph 1\nparam k = 2\nSe F = 1\n1 v\nI m = 3\nC s = 1 / k\nbond F -> v -> m\nbond v -> "
      "s\n"
      "output x = state(s)\n";
  std::string crlf;
  for (char c : lf) crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  const test::ParsedModel a = test::parse_and_derive(lf);
  const test::ParsedModel b = test::parse_and_derive(crlf);
  CHECK(a.system.linear().A.isApprox(b.system.linear().A));
  CHECK(b.model.outputs.size() == 1);
  // A diagnostic shows the line without its '\r'.
  SourceManager sources;
  try {
    (void)parse_model("bondgraph 1\r\nI m = nowhere\r\n", "crlf.bg", sources);
    FAIL("expected an error");
  } catch (const ModelError& e) {
    const std::string text = sources.render(e.diagnostics());
    CHECK(text.find('\r') == std::string::npos);
    CHECK(text.rfind("crlf.bg:2:", 0) == 0);
  }
}

// The tutorial's files (docs/tutorial.md, models/tutorial/): each is loaded and simulated as the
// tutorial says, and the driven mass-spring-damper follows its closed form.
TEST_CASE("Tutorial: every step is a file that runs, the step response as the closed form") {
  SUBCASE("step 2: a force step on the mass-spring-damper, imported") {
    SourceManager sources;
    const Model m = load_model(kSource / "models" / "tutorial" / "driven_msd.bg", sources);
    const SimulationResult r = test::simulate_loaded(m, 1e-9, 1e-12);
    REQUIRE(r.ok);
    REQUIRE(r.names.front() == "x");
    CHECK(r.time.back() == doctest::Approx(5.0));
    // m x'' + c x' + k x = F step(t - t0), from rest: x = F/k (1 - e^(-z w τ) (cos wd τ +
    // z/sqrt(1 - z²) sin wd τ)), τ = t - t0, with m = 1, k = 100, c = 2, F = 10, t0 = 0.5.
    const double w = 10.0, z = 0.1, wd = w * std::sqrt(1.0 - z * z), t0 = 0.5;
    double worst = 0.0;
    for (std::size_t i = 0; i < r.time.size(); ++i) {
      const double tau = r.time[i] - t0;
      const double x = tau <= 0.0
                           ? 0.0
                           : 0.1 * (1.0 - std::exp(-z * w * tau) *
                                              (std::cos(wd * tau) +
                                               z / std::sqrt(1.0 - z * z) * std::sin(wd * tau)));
      worst = std::max(worst, std::abs(r.columns[0][i] - x));
    }
    CHECK(worst < 1e-6);  // the step at t0 falls on an output time, so no smearing
  }
  SUBCASE("step 3: the quarter car on a random road, and the road under the rear axle") {
    SourceManager sources;
    const Model m = load_model(kSource / "models" / "tutorial" / "quarter_car_road.bg", sources);
    const auto rear = std::find_if(m.signals.begin(), m.signals.end(),
                                   [](const Signal& sig) { return sig.name == "z_rear"; });
    REQUIRE(rear != m.signals.end());
    CHECK(rear->kind == Signal::Kind::kDelay);
    const SimulationResult r = test::simulate_loaded(m);
    REQUIRE(r.ok);
    CHECK(r.time.back() == doctest::Approx(2.0));
    // The tyre force is kt times the tyre's deflection, q_kt_spring: the two columns agree.
    const auto col = [&r](const std::string& name) {
      const auto it = std::find(r.names.begin(), r.names.end(), name);
      REQUIRE(it != r.names.end());
      return r.columns[static_cast<std::size_t>(it - r.names.begin())];
    };
    const std::vector<double> force = col("tyre_force"), q = col("q_kt_spring");
    double worst = 0.0, peak = 0.0;
    for (std::size_t i = 0; i < force.size(); ++i) {
      worst = std::max(worst, std::abs(force[i] - 160e3 * q[i]));
      peak = std::max(peak, std::abs(force[i]));
    }
    CHECK(peak > 10.0);  // a class C road at 72 km/h moves the wheel
    CHECK(worst < 1e-9 * peak);
  }
}

TEST_CASE("Language: a parameter that nothing reads is a warning with its line") {
  // Read: by elements (m, k), an init (x0), a setting (T), an output (gain), a road's speed (v)
  // and a parameter in use (w, through v). Not read: unused, and helper, which only dead reads.
  const std::string text =
      "bondgraph 1\nparam m = 2\nparam k = 50\nparam unused = 3\nparam helper = 4\n"
      "param dead = helper * 2\nparam x0 = 0.1\nparam T = 2 [s]\nparam gain = 3\n"
      "param w = 10 [m/s]\nparam v = 2 * w\n"
      "input road = iso8608(class = A, speed = v)\n"
      "MSe F = 1000 * road\n1 v1\nI mass = m\nC spring = 1 / k\n"
      "bond F -> v1\nbond v1 -> mass\nbond v1 -> spring\n"
      "init spring = x0\nsimulate t_end = T\noutput y = gain * state(spring)\n";
  auto warnings = [&](ParseOptions o) {
    SourceManager sources;
    const Model m = parse_model(text, "m.bg", sources, o);
    return sources.render(m.warnings);
  };
  CHECK(warnings({}) ==
        "m.bg:4:7: warning: parameter 'unused' is read by nothing (no element, input, output, "
        "init, setting or parameter in use reads it), so its value changes nothing\n"
        "  param unused = 3\n"
        "        ^\n"
        "m.bg:5:7: warning: parameter 'helper' is read by nothing (no element, input, output, "
        "init, setting or parameter in use reads it), so its value changes nothing\n"
        "  param helper = 4\n"
        "        ^\n"
        "m.bg:6:7: warning: parameter 'dead' is read by nothing (no element, input, output, "
        "init, setting or parameter in use reads it), so its value changes nothing\n"
        "  param dead = helper * 2\n"
        "        ^\n");
  // --set of such a parameter says that it changes nothing; of a read one, nothing is said.
  ParseOptions set;
  set.overrides = {{"unused", "5"}, {"w", "12"}};
  CHECK(warnings(set).find("so its value changes nothing; --set unused=5 changes nothing\n") !=
        std::string::npos);
  CHECK(warnings(set).find("'w'") == std::string::npos);
  // Setting dead to a value that reads k does not make helper read.
  set.overrides = {{"dead", "k"}};
  CHECK(warnings(set).find("'helper'") != std::string::npos);
  // Many: one warning listing them with their lines.
  SourceManager many_sources;
  const Model more = parse_model(text + "param a1 = 1\nparam a2 = 2\n", "m.bg", many_sources, {});
  const std::string many = many_sources.render(more.warnings);
  CHECK(many.starts_with("m.bg:4:7: warning: 5 parameters are read by nothing (no element, "
                         "input, output, init, setting or parameter in use reads them), so their "
                         "values change nothing: 'unused' (line 4), 'helper' (line 5), 'dead' "
                         "(line 6), 'a1' (line 23), 'a2' (line 24)\n"));
  // Past ten, the rest are counted, not listed (a generated file may hold millions); a --set
  // of one past the tenth is still said.
  std::string lots = text;
  for (int i = 0; i < 15; ++i) lots += "param b" + std::to_string(i) + " = 1\n";
  ParseOptions set_late;
  set_late.overrides = {{"b14", "3"}};
  SourceManager lots_sources;
  const std::string listed =
      lots_sources.render(parse_model(lots, "m.bg", lots_sources, set_late).warnings);
  CHECK(listed.starts_with("m.bg:4:7: warning: 18 parameters are read by nothing (no element, "
                           "input, output, init, setting or parameter in use reads them), so "
                           "their values change nothing: 'unused' (line 4), 'helper' (line 5), "
                           "'dead' (line 6), 'b0' (line 23), 'b1' (line 24), 'b2' (line 25), "
                           "'b3' (line 26), 'b4' (line 27), 'b5' (line 28), 'b6' (line 29) and 8 "
                           "more; --set b14=3 changes nothing\n"));
  // The shipped examples read every parameter they declare.
  for (const fs::path& file : test::shipped_models({"models/examples", "models/tutorial"})) {
    CAPTURE(file.string());
    SourceManager sources;
    const Model m = load_model(file, sources);
    CHECK(sources.render(m.warnings).find("read by nothing") == std::string::npos);
  }
}

TEST_CASE("Loops: a whole number computed in floating point is that number in names and bounds") {
  // j * cells / 10 at cells = 20000 and j = 3 evaluates to 6000.000000000001 (a quotient is a
  // product by the reciprocal 0.1; tests/bench/chain.bg failed so at cells = 20000): the name is
  // m6000, and a bound computed the same way is 6000. A value that is not a whole number
  // (10 / 4) is still refused.
  const std::string text =
      "bondgraph 1\nparam cells = 20000\nparam m = 1 [kg]\n"
      "Se F = 1 [N]\n1 v\nbond F -> v\n"
      "for j = 1 .. 10\n  I m{j * cells / 10} = m\n  bond v -> m{j * cells / 10}\n"
      "  output v{j} = flow(m{j * cells / 10})\nend\n"
      "for n = 3 * cells / 10 .. 3 * cells / 10\n  C k{n} = 1 [m/N]\n  bond v -> k{n}\nend\n";
  SourceManager sources;
  const Model m = parse_model(text, "snap.bg", sources);
  for (int j = 1; j <= 10; ++j)
    CHECK_MESSAGE(m.graph.find_element("m" + std::to_string(j * 2000)), j);
  CHECK(m.graph.find_element("k6000"));
  REQUIRE(m.outputs.size() == 10);
  try {
    (void)parse_model(
        "bondgraph 1\nparam n = 10\nSe F = 1 [N]\nI m{n / 4} = 1 [kg]\nbond F -> m{n / 4}\n",
        "quarter.bg", sources);
    FAIL("a name of 2.5 must be refused");
  } catch (const ModelError& e) {
    CHECK(e.diagnostics().front().message == "{n / 4} is 2.5; a name takes whole numbers from 0");
  }
}

TEST_CASE("Language: a parameter's range refuses a value outside it, written or set") {
  const std::string model =
      "bondgraph 1\n"
      "param F = 5 [N] in 0 .. Fmax\n"
      "param Fmax = 10 [N]\n"
      "Se s = F\n"
      "R r = 1 [N*s/m]\n"
      "bond s -> r\n";
  CHECK(param(parse(model), "F") == 5.0);
  auto with = [&](std::vector<std::pair<std::string, std::string>> overrides) {
    ParseOptions o;
    o.overrides = std::move(overrides);
    return errors(model, o);
  };
  // The bounds themselves: within, or on one.
  CHECK(with({{"F", "10"}}).empty());
  CHECK(with({{"F", "0 [kN]"}}).empty());
  // Above, by --set: located at the parameter, the --set and the range named.
  const std::string above = with({{"F", "12"}});
  CHECK(above.starts_with("m.bg:2:7: error: parameter 'F' = 12 N is above the high bound of its "
                          "range, 10 N\n"));
  CHECK(above.find("note: the value is given by --set F=12\n") != std::string::npos);
  CHECK(above.find("m.bg:2:17: note: the range is written here\n") != std::string::npos);
  // The range follows the parameters it reads; a unit converts the --set to SI first.
  CHECK(with({{"Fmax", "4"}}).starts_with(
      "m.bg:2:7: error: parameter 'F' = 5 N is above the high bound of its range, 4 N\n"));
  CHECK(with({{"F", "-0.5 [kN]"}}).starts_with(
      "m.bg:2:7: error: parameter 'F' = -500 N is below the low bound of its range, 0 N\n"));
  // Written in the file, and one-sided.
  CHECK(errors("bondgraph 1\nparam c = -1 [N*s/m] in 0 ..\nR r = c\n")
            .starts_with("m.bg:2:7: error: parameter 'c' = -1 N*s/m is below the low bound of its "
                         "range, 0 N*s/m\n"));
  CHECK(errors("bondgraph 1\nparam c = 3 in .. 2\nR r = c\n")
            .starts_with("m.bg:2:7: error: parameter 'c' = 3 is above the high bound of its range, "
                         "2\n"));
  // Ranges that cannot hold: a bound in another unit, an empty range, no bound.
  CHECK(errors("bondgraph 1\nparam x = 1 [m] in 0 [s] .. 2 [m]\nSe s = 1 [N]\nR r = 1 [N*s/m]\n"
               "bond s -> r\n")
            .starts_with("m.bg:2:20: error: parameter 'x': the low bound of its range is in s, "
                         "the parameter in m\n"));
  CHECK(errors("bondgraph 1\nparam x = 1 in 3 .. 2\nR r = x\n")
            .starts_with("m.bg:2:13: error: parameter 'x': its range 3 .. 2 is empty"));
  CHECK(errors("bondgraph 1\nparam x = 1 in ..\nR r = x\n")
            .starts_with("m.bg:2:13: error: parameter 'x': a range needs a bound"));
  CHECK(errors("bondgraph 1\nparam x = 1 in 0 2\nR r = x\n")
            .starts_with("m.bg:2:18: error: expected '..' in the parameter's range"));
  CHECK(errors("bondgraph 1\nparam x = 1 in 0 .. y\nR r = x\n").find("unknown symbol 'y'") !=
        std::string::npos);
  // A --set gives a value, never a range.
  CHECK(with({{"F", "5 in 0 .. 1"}}).find("--set F=5 in 0 .. 1: a value, not a range") !=
        std::string::npos);
}

TEST_CASE("Language: a parameter that a loop bound or a name reads is read") {
  // cells is read by the loop's bound only, last by a name's {EXPR} only: both change the model.
  const std::string text =
      "bondgraph 1\nparam cells = 3\nparam last = cells\nSe F = 1 [N]\n0 j0\nbond F -> j0\n"
      "for i = 1 .. cells\nC c{i} = 1 [m/N]\n0 j{i}\nbond j{i - 1} -> j{i} -> c{i}\nend\n"
      "R r{last} = 1 [N*s/m]\nbond j{last} -> r{last}\n";
  SourceManager sources;
  ParseOptions o;
  o.overrides = {{"cells", "5"}};
  const Model m = parse_model(text, "m.bg", sources, o);
  CHECK(sources.render(m.warnings).empty());
  CHECK(m.graph.find_element("r5").has_value());
}
