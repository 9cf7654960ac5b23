// Fields in the language: `C field`, `I field`, `R field` parse into the library's FieldLaw, so
// a model written in a .bg file derives exactly what the same model built through the API does;
// the shipped FE beam (models/examples/fe_beam.bg, written with loops) against the library's own
// FE beam and the Euler-Bernoulli closed form.
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

#include "bondgraph/analysis.hpp"
#include "bondgraph/fe_beam.hpp"
#include "bondgraph/format.hpp"
#include "bondgraph/parser.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

using bondgraph::test::kSource;

std::vector<double> frequencies(const EquationSystem& s, std::size_t count) {
  return test::flexible_frequencies(s, count);
}

// The paper's beam (L = 10 m, 435 kg/m, EI = 1.05e8 N m²), free–free, from the library's
// add_fe_beam with assembled mass: the lowest `count` flexible frequencies.
std::vector<double> library_beam_frequencies(int elements, BeamMassMatrix mass,
                                             std::size_t count) {
  FeBeamOptions o;
  o.elements = elements;
  o.length = Expr(10.0);
  o.EI = Expr(1.05e8);
  o.mass_per_length = Expr(435.0);
  o.mass = mass;
  o.support = BeamSupport::kFree;
  o.assembly = BeamMassAssembly::kAssembled;
  BondGraphBuilder b;
  add_fe_beam(b, o);
  return frequencies(test::derive(b.build()), count);
}

std::string parse_errors(const std::string& text) {
  SourceManager sources;
  try {
    (void)parse_model(text, "m.bg", sources);
  } catch (const ModelError& e) {
    return sources.render(e.diagnostics());
  }
  return "";
}

const char* const kTwoMasses =
    "bondgraph 1\nparam m1 = 2\nparam m2 = 0.5\nparam k1 = 300\nparam k2 = 120\nparam c = 3\n"
    "Se F = 1\n1 v1\n1 v2\nI m1 = m1\nI m2 = m2\nR c = c\n"
    "bond F -> v2\nbond v1 -> m1\nbond v2 -> m2\nbond v1 -> c\n";

}  // namespace

TEST_CASE("Field syntax: a 2-port C-field in a .bg file derives what the API's field does") {
  const std::string text = std::string(kTwoMasses) +
                           "C field K ports (a, b) : stiffness = [[k1 + k2, -k2], [-k2, k2]]\n"
                           "bond v1 -> K.a\nbond v2 -> K.b\n"
                           "output x1 = state(K.a)\noutput f2 = effort(K.b)\n"
                           "output v = flow(K.a) - flow(m1)\n";
  const test::ParsedModel parsed = test::parse_and_derive(text);
  // The same through the builder.
  BondGraphBuilder b;
  b.add_parameter("m1", 2.0).add_parameter("m2", 0.5).add_parameter("k1", 300.0);
  b.add_parameter("k2", 120.0).add_parameter("c", 3.0);
  b.add_element("F", ElementKind::kSe, Expr(1.0));
  b.add_junction("v1", ElementKind::kOne).add_junction("v2", ElementKind::kOne);
  b.add_storage_or_r("m1", ElementKind::kI, test::lin("m1"));
  b.add_storage_or_r("m2", ElementKind::kI, test::lin("m2"));
  b.add_storage_or_r("c", ElementKind::kR, test::lin("c"));
  b.add_bond("F", "v2").add_bond("v1", "m1").add_bond("v2", "m2").add_bond("v1", "c");
  const Expr k1 = Expr::symbol("k1"), k2 = Expr::symbol("k2");
  b.add_field("K", ElementKind::kCField,
              FieldLaw::linear(FieldLaw::Form::kStiffness, {{k1 + k2, -k2}, {-k2, k2}}, {"a", "b"}));
  b.add_bond("v1", Endpoint{"K", "a"}).add_bond("v2", Endpoint{"K", "b"});
  const EquationSystem api = test::derive(b.build());
  const EquationSystem& bg = parsed.system;
  REQUIRE(bg.states().size() == api.states().size());
  for (std::size_t i = 0; i < bg.states().size(); ++i)
    CHECK(bg.states()[i].name == api.states()[i].name);
  CHECK((bg.linear().A - api.linear().A).cwiseAbs().maxCoeff() == 0.0);
  // The outputs read the field's ports: x1 = q_K.a, f2 = k2 (q_K.b − q_K.a), v = 0.
  REQUIRE(parsed.model.outputs.size() == 3);
  CHECK(parsed.model.outputs[0].target == "q_K.a");
  const Eigen::MatrixXd& C = bg.linear().C;
  const auto col = [&](const std::string& state) {
    for (std::size_t i = 0; i < bg.states().size(); ++i) {
      if (bg.states()[i].name == state) return static_cast<Eigen::Index>(i);
    }
    FAIL("no state " << state);
    return Eigen::Index{0};
  };
  CHECK(C(0, col("q_K.a")) == 1.0);
  CHECK(C(1, col("q_K.b")) == doctest::Approx(120.0).epsilon(1e-15));
  CHECK(C(1, col("q_K.a")) == doctest::Approx(-120.0).epsilon(1e-15));
  CHECK(C.row(2).cwiseAbs().maxCoeff() < 1e-15);
}

TEST_CASE("Field syntax: the shipped FE beam, written with loops, is the library's FE beam") {
  std::ifstream in(kSource / "models" / "examples" / "fe_beam.bg");
  std::stringstream text;
  text << in.rdbuf();
  const test::ParsedModel parsed = test::parse_and_derive(text.str());
  const std::vector<double> bg = frequencies(parsed.system, 6);
  const std::vector<double> api = library_beam_frequencies(16, BeamMassMatrix::kLumped, 6);
  for (std::size_t k = 0; k < bg.size(); ++k) {
    CAPTURE(k);
    CHECK(bg[k] == doctest::Approx(api[k]).epsilon(1e-9));
    // Free-free: ω_k = (β_k L)² / L² √(EI/m'), cos βL cosh βL = 1; lumped mass converges as
    // h², 1.4e-2 low at k = 1 on 16 elements, 3.6e-2 at k = 3.
    static constexpr std::array<double, 6> kBetaL = {4.730041, 7.853205, 10.995608,
                                                     14.137165, 17.278760, 20.420352};
    const double exact = kBetaL[k] * kBetaL[k] / 100.0 * std::sqrt(1.05e8 / 435.0) /
                         (2.0 * std::numbers::pi);
    CHECK(std::abs(bg[k] / exact - 1.0) < 2e-2 * static_cast<double>(k + 1));
  }
}

// Sanitized runs skip it (24 s there): the export and simulation tests parse the same model.
TEST_CASE("Field syntax: the shipped consistent-mass FE beam converges as h^4 to Euler-Bernoulli" *
          doctest::skip(test::kSanitized)) {
  std::ifstream in(kSource / "models" / "examples" / "fe_beam_consistent.bg");
  std::stringstream text;
  text << in.rdbuf();
  // Free-free: omega_k = (beta_k L)^2 / L^2 sqrt(EI/m'), cos(beta L) cosh(beta L) = 1.
  static constexpr std::array<double, 3> kBetaL = {4.7300407448627040, 7.8532046240958376,
                                                   10.995607838001671};
  auto exact = [](std::size_t k) {
    return kBetaL[k] * kBetaL[k] / 100.0 * std::sqrt(1.05e8 / 435.0) / (2.0 * std::numbers::pi);
  };
  auto undamped = [&](int n) {
    ParseOptions po;
    po.overrides = {{"n", std::to_string(n)}, {"beta", "0"}};
    return frequencies(test::parse_and_derive(text.str(), {}, po).system, 3);
  };
  // 40 elements: within 1e-5 of the closed form, and the library's beam with assembled mass.
  const std::vector<double> f40 = undamped(40);
  const std::vector<double> api = library_beam_frequencies(40, BeamMassMatrix::kConsistent, 3);
  for (std::size_t k = 0; k < 3; ++k) {
    CAPTURE(k);
    MESSAGE("fe_beam_consistent.bg, 40 elements: mode " << k + 1 << " " << f40[k]
                                                        << " Hz, relative error "
                                                        << f40[k] / exact(k) - 1.0);
    CHECK(std::abs(f40[k] / exact(k) - 1.0) < 1e-5);
    CHECK(f40[k] == doctest::Approx(api[k]).epsilon(1e-10));
  }
  // The observed order from 12 to 24 elements: 4 (Hermite cubics with consistent mass).
  const std::vector<double> f12 = undamped(12), f24 = undamped(24);
  for (std::size_t k = 0; k < 3; ++k) {
    const double order = std::log2((f12[k] - exact(k)) / (f24[k] - exact(k)));
    MESSAGE("mode " << k + 1 << ": observed order " << order);
    CHECK(order == doctest::Approx(4.0).epsilon(0.04));
  }
  // As shipped, damped in proportion to the stiffness: zeta_k = beta omega_k / 2 exactly, with
  // the undamped natural frequencies.
  const test::ParsedModel shipped = test::parse_and_derive(text.str());
  const ModalAnalysis modes = modal_analysis(shipped.system.linear());
  std::vector<const Mode*> flexible;
  for (const Mode& md : modes.modes) {
    if (md.oscillatory && md.natural_frequency_hz > 1.0) flexible.push_back(&md);
  }
  REQUIRE(flexible.size() >= 3);
  for (std::size_t k = 0; k < 3; ++k) {
    const double omega = 2.0 * std::numbers::pi * flexible[k]->natural_frequency_hz;
    CHECK(flexible[k]->natural_frequency_hz == doctest::Approx(f40[k]).epsilon(1e-9));
    CHECK(flexible[k]->damping_ratio == doctest::Approx(1.8e-4 * omega / 2.0).epsilon(1e-9));
  }
}

TEST_CASE("Field syntax: an energy field in a submodel reads its own port variables") {
  // A 2-port C-field of energy ½ k (q1² + q2²) + ¼ b q1⁴, inside an instance: q1 and q2 are the
  // field's port variables, k and b the instance's parameters.
  const std::string text =
      "bondgraph 1\nsubmodel pair(k, b = 0)\n  1 v1\n  1 v2\n  I m1 = 1\n  I m2 = 1\n"
      "  C field H ports (x, y) : energy = k / 2 * (q1^2 + q2^2) + b / 4 * q1^4\n"
      "  bond v1 -> m1\n  bond v2 -> m2\n  bond v1 -> H.x\n  bond v2 -> H.y\n"
      "  output x = state(H.x)\nend\ninstance p = pair(k = 4, b = 2)\n";
  const test::ParsedModel parsed = test::parse_and_derive(text);
  const EquationSystem& s = parsed.system;
  REQUIRE(s.states().size() == 4);
  // dp_m1/dt = −∂H/∂q1 = −(k q1 + b q1³): at q1 = 0.5, −(2 + 0.25).
  Eigen::VectorXd x = Eigen::VectorXd::Zero(4);
  std::size_t ip = 0, iq = 0;
  for (std::size_t i = 0; i < 4; ++i) {
    if (s.states()[i].name == "p_p_m1") ip = i;
    if (s.states()[i].name == "q_p_H.x") iq = i;
  }
  REQUIRE(s.states()[iq].name == "q_p_H.x");
  x[static_cast<Eigen::Index>(iq)] = 0.5;
  Eigen::VectorXd dx(4);
  s.evaluate(x, Eigen::VectorXd(), 0.0, dx);
  CHECK(dx[static_cast<Eigen::Index>(ip)] == doctest::Approx(-(4.0 * 0.5 + 2.0 * 0.125)).epsilon(1e-14));
  CHECK(parsed.model.outputs.front().name == "p.x");
  CHECK(parsed.model.outputs.front().target == "q_p_H.x");
}

TEST_CASE("Field syntax: mistakes are located") {
  const std::string two = kTwoMasses;
  CHECK(parse_errors(two + "C field K : stifness = [[1, 0], [0, 1]]\n") ==
        "m.bg:17:13: error: C field 'K': unknown form 'stifness'; did you mean 'stiffness'? "
        "(forms: stiffness, compliance, mass, inverse_mass, resistance, conductance, energy)\n"
        "  C field K : stifness = [[1, 0], [0, 1]]\n"
        "              ^\n");
  CHECK(parse_errors(two + "C field K ports (a, b, c) : stiffness = [[1, 0], [0, 1]]\n")
            .starts_with("m.bg:17:1: error: C field 'K' names 3 ports, but its stiffness has 2 "
                         "rows\n"));
  CHECK(parse_errors(two + "C field K : stiffness = [[1, 0], [0, 1]\n")
            .starts_with("m.bg:17:40: error: expected ']'\n"));
  CHECK(parse_errors(two + "C field H : energy = q1^2\n")
            .starts_with("m.bg:17:13: error: C field 'H': a field given by its energy names its "
                         "ports"));
  // The library's checks, located at the field: a stiffness that is not symmetric.
  const std::string asym = parse_errors(two +
                                        "C field K : stiffness = [[k1, 1], [0, k2]]\n"
                                        "bond v1 -> K.p1\nbond v2 -> K.p2\n");
  CHECK(asym.starts_with("m.bg:17:9: error: "));
  CHECK(asym.find("symmetric") != std::string::npos);
  // A port that the field does not have.
  const std::string port = parse_errors(two +
                                        "C field K : stiffness = [[k1, 0], [0, k2]]\n"
                                        "bond v1 -> K.p1\nbond v2 -> K.p2\n"
                                        "output x = state(K.p3)\n");
  CHECK(port.find("state(K.p3): no storage element or state is called 'K.p3'") !=
        std::string::npos);
}

TEST_CASE("Field syntax: an IC-field's ports are momentum or displacement ports, by its energy") {
  // A mass and a spring on one velocity as one IC-field, with the spring's state read, set and
  // printed under its port's name.
  const std::string text =
      "bondgraph 1\nparam m = 2\nparam k = 50\nSe F = 1\n1 v\n"
      "IC field H ports (mass, spring) : energy = p1^2 / (2 * m) + k / 2 * q2^2\n"
      "bond F -> v\nbond v -> H.mass\nbond v -> H.spring\n"
      "init H.spring = 0.1\noutput x = state(H.spring)\noutput v = flow(H.mass)\n";
  const test::ParsedModel parsed = test::parse_and_derive(text);
  const auto id = parsed.model.graph.find_element("H");
  REQUIRE(id);
  const Element& h = parsed.model.graph.element(*id);
  CHECK(h.kind == ElementKind::kICField);
  CHECK(h.field.momentum == std::vector<bool>{true, false});
  const EquationSystem& s = parsed.system;
  REQUIRE(s.is_linear());
  REQUIRE(s.states().size() == 2);
  CHECK(s.states()[0].name == "p_H.mass");
  CHECK(s.states()[1].name == "q_H.spring");
  CHECK(parsed.model.outputs.front().target == "q_H.spring");
  // ṗ = F − k x, ẋ = p/m; ω² = k/m.
  const LinearModel& lin = s.linear();
  CHECK(lin.A(0, 1) == doctest::Approx(-50.0).epsilon(1e-14));
  CHECK(lin.A(1, 0) == doctest::Approx(0.5).epsilon(1e-14));
  CHECK(initial_state(parsed.model, s) == std::vector<double>{0.0, 0.1});
  // The field reads as it is written back by the formatter.
  SourceManager sources;
  CHECK(format_model(text, "m.bg", sources).find("IC field H ports (mass, spring) : energy = ") !=
        std::string::npos);
  // Mistakes are located at the field.
  CHECK(parse_errors("bondgraph 1\nIC field H : energy = p1^2\n")
            .starts_with("m.bg:2:14: error: IC field 'H': a field given by its energy names its "
                         "ports, which the energy reads as p1 or q1, p2 or q2, ...: IC field H "
                         "ports (a, b) : energy = ...\n"));
  const std::string both = parse_errors(
      "bondgraph 1\nI m = 1\nC c = 1\nIC field H ports (a, b) : energy = p1^2 + q1^2 + q2^2\n"
      "bond m -> H.a\nbond c -> H.b\n");
  CHECK(both.starts_with("m.bg:4:10: error: element 'H' (IC-field): its energy reads both p1 "
                         "and q1, but port 1 ('a') is either a momentum port (read as p1) or a "
                         "displacement port (read as q1)\n"));
}

TEST_CASE("Field syntax: a field's entries and energy are checked against its ports' units") {
  // Two masses in kg make both ports mechanical (translation): a stiffness entry is in N/m,
  // the energy in J with q1, q2 in m.
  const std::string masses =
      "bondgraph 1\nparam m1 = 2 [kg]\nparam m2 = 0.5 [kg]\nparam k = 300 [N/m]\n"
      "param c = 3 [N*s/m]\nparam F0 = 5 [N]\n"
      "Se F = F0\n1 v1\n1 v2\nI m1 = m1\nI m2 = m2\n"
      "bond F -> v2\nbond v1 -> m1\nbond v2 -> m2\n";
  const std::string bonds = "bond v1 -> K.a\nbond v2 -> K.b\n";
  CHECK(parse_errors(masses + "C field K ports (a, b) : stiffness = [[2*k, -k], [-k, k]]\n" +
                     bonds) == "");
  CHECK(parse_errors(masses + "C field K ports (a, b) : energy = k/2*(q1^2 + (q1 - q2)^2)\n" +
                     bonds) == "");
  CHECK(parse_errors(masses + "C field K ports (a, b) : stiffness = [[k, 0], [0, c]]\n" + bonds) ==
        "m.bg:15:9: error: element 'K' (C-field): its stiffness entry (2, 2) c is in N*s/m, but on "
        "port b (mechanical translation, bond 'b5' (v2 -> K.b)) a stiffness entry is in N/m\n"
        "  C field K ports (a, b) : stiffness = [[k, 0], [0, c]]\n"
        "          ^\n");
  CHECK(parse_errors(masses + "C field K ports (a, b) : stiffness = [[k, 0], [0, k + c]]\n" +
                     bonds)
            .starts_with("m.bg:15:9: error: element 'K' (C-field): its stiffness entry (2, 2) "
                         "k + c is inconsistent: 'k + c' adds N/m and N*s/m\n"));
  CHECK(parse_errors(masses + "R field D ports (a, b) : resistance = [[c, -c], [-c, k]]\n" +
                     "bond v1 -> D.a\nbond v2 -> D.b\n")
            .starts_with("m.bg:15:9: error: element 'D' (R-field): its resistance entry (2, 2) k "
                         "is in N/m, but on port b (mechanical translation, bond 'b5' (v2 -> "
                         "D.b)) a resistance entry is in N*s/m\n"));
  CHECK(parse_errors(masses + "C field K ports (a, b) : energy = F0*(q1^2 + q2^2)\n" + bonds) ==
        "m.bg:15:9: error: element 'K' (C-field): with q1 in m, q2 in m, its energy "
        "F0*(q1^2 + q2^2) is in kg*m^3/s^2, but the energy at port a (mechanical translation, "
        "bond 'b4' (v1 -> K.a)) is in N*m\n"
        "  C field K ports (a, b) : energy = F0*(q1^2 + q2^2)\n"
        "          ^\n");
  // An I-field's energy reads momenta in N s.
  CHECK(parse_errors(masses + "I field M ports (a, b) : energy = p1^2/(2*m1) + p2^2/(2*m2)\n" +
                     "bond v1 -> M.a\nbond v2 -> M.b\n") == "");
  CHECK(parse_errors(masses + "I field M ports (a, b) : energy = p1^2*m1 + p2^2/(2*m2)\n" +
                     "bond v1 -> M.a\nbond v2 -> M.b\n")
            .starts_with("m.bg:15:9: error: element 'M' (I-field): with p1 in N*s, p2 in N*s, "
                         "its energy p1^2*m1 + 0.5*p2^2/m2 is in kg^3*m^2/s^2, but the energy at "
                         "port a (mechanical translation, bond 'b4' (v1 -> M.a)) is in N*m\n"));
}
