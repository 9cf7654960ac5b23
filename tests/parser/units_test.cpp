// The units of a model as the language reads them: the dimension of every named quantity, the
// domains of the bonds of the project's own models, and --set overrides with units.

#include <doctest/doctest.h>

#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "bondgraph/export.hpp"
#include "bondgraph/parser.hpp"
#include "test_util.hpp"

using namespace bondgraph;
namespace fs = std::filesystem;

namespace {

using bondgraph::test::kSource;

std::string unit_of(const Model& m, const std::string& name) {
  const auto d = quantity_dimension(m, name);
  return d ? d->to_string() : "?";
}

std::string parse_error(const std::string& text, ParseOptions options = {}) {
  SourceManager sources;
  try {
    (void)parse_model(text, "m.bg", sources, options);
  } catch (const ModelError& e) {
    return sources.render(e.diagnostics());
  }
  return "";
}

}  // namespace

TEST_CASE("Units: every quantity of the quarter car has its unit, derived from the parameters'") {
  SourceManager sources;
  const Model m = load_model(kSource / "models" / "examples" / "quarter_car.bg", sources);
  for (const auto& d : m.bond_domains) CHECK(d == Domain::kTranslation);
  // By hand: ṗ/m is an acceleration, the tyre force an effort, p a momentum, q a length.
  CHECK(unit_of(m, "body_acc") == "m/s^2");
  CHECK(unit_of(m, "p_body_mass") == "N*s");
  CHECK(unit_of(m, "q_spring") == "m");
  CHECK(unit_of(m, "der_q_spring") == "m/s");
  CHECK(unit_of(m, "ks") == "N/m");  // [kN/m]: a scale of N/m
  CHECK(unit_of(m, "t") == "s");
  CHECK(unit_of(m, "zdot") == "?");  // an input written without units
}

TEST_CASE("Units: the exports carry them: JSON unit fields, C and Octave comments") {
  const test::ParsedModel q = test::parse_and_derive(
      test::read_file(kSource / "models" / "examples" / "quarter_car.bg"));
  const UnitOf units = quantity_units(q.model, q.system);
  const nlohmann::json j = nlohmann::json::parse(export_json(q.system, units));
  auto unit_in = [&](const char* list, const std::string& name) -> std::string {
    for (const nlohmann::json& x : j[list]) {
      if (x["name"] == name) return x.contains("unit") ? x["unit"].get<std::string>() : "-";
    }
    return "missing";
  };
  // By hand, as above: momenta N*s, displacements m, the parameters as declared (in SI), the
  // road a velocity (the flow of a translational bond: the source's zdot has no unit itself).
  CHECK(unit_in("states", "p_body_mass") == "N*s");
  CHECK(unit_in("states", "q_spring") == "m");
  CHECK(unit_in("parameters", "ms") == "kg");
  CHECK(unit_in("parameters", "ks") == "N/m");
  CHECK(unit_in("parameters", "cs") == "N*s/m");
  CHECK(unit_in("inputs", "road") == "m/s");
  CHECK(unit_in("outputs", "body_acc") == "m/s^2");
  CHECK(unit_in("outputs", "tyre_force") == "N");
  CHECK(unit_in("outputs", "deflection_rate") == "m/s");
  // The library alone knows no units: none written.
  CHECK(export_json(q.system).find("\"unit\"") == std::string::npos);
  // The same units in the comments of the C header and the Octave function.
  const CExport c = export_c(q.system, "qc", {}, units);
  CHECK(c.header.find(" * x[0] q_kt_spring [m]\n") != std::string::npos);
  CHECK(c.header.find(" * u[0] road [m/s] (signal: zdot)\n") != std::string::npos);
  CHECK(c.header.find(" * y[0] body_acc [m/s^2]\n") != std::string::npos);
  CHECK(c.header.find("  double ks; /* ks [N/m] */\n") != std::string::npos);
  CHECK(export_c(q.system, "qc").header.find("[N/m]") == std::string::npos);
  const std::string m = export_octave(q.system, "qc_rhs", units);
  CHECK(m.find("    p.ks = 16000;  % [N/m]\n") != std::string::npos);
  CHECK(m.find("x(2) p_wheel_mass [N*s]") != std::string::npos);
}

TEST_CASE("Units: the DC motor's gyrator joins its electrical and rotational halves") {
  SourceManager sources;
  const Model m = load_model(kSource / "models" / "examples" / "dc_motor.bg", sources);
  CHECK(unit_of(m, "speed") == "1/s");  // rad/s: angles are pure numbers
  CHECK(unit_of(m, "current") == "A");
  CHECK(unit_of(m, "p_rotor") == "N*m*s");
  CHECK(unit_of(m, "p_armature_inductance") == "V*s");
}

TEST_CASE("Units: the generated truck model has a domain on every bond") {
  SourceManager sources;
  const Model m = load_model(kSource / "models" / "truck" / "paper.bg", sources);
  std::size_t rotation = 0;
  for (const auto& d : m.bond_domains) {
    REQUIRE(d.has_value());
    rotation += *d == Domain::kRotation ? 1 : 0;
  }
  // Pitch is the one rotation: its inertia, its junction, and the two pitch transformers' and
  // the dead load's pitch-side bonds.
  CHECK(rotation > 0);
  CHECK(rotation < m.bond_domains.size() / 4);
  CHECK(unit_of(m, "cg.acc") == "m/s^2");
  CHECK(unit_of(m, "pitch.acc") == "1/s^2");
}

TEST_CASE("Units: --set keeps a parameter's unit, and says so when another is given") {
  const std::string model =
      "bondgraph 1\nparam m = 2 [kg]\nparam k = 400 [N/m]\nSe F = 1 [N]\n1 v\nI mass = m\n"
      "C spring = 1 / k\nbond F -> v -> mass\nbond v -> spring\n";
  ParseOptions ok;
  ok.overrides = {{"k", "16 [kN/m]"}, {"m", "3"}};
  SourceManager sources;
  const Model m = parse_model(model, "m.bg", sources, ok);
  CHECK(m.graph.parameter_value("k") == doctest::Approx(16e3));
  CHECK(unit_of(m, "k") == "N/m");
  CHECK(unit_of(m, "m") == "kg");  // a plain number is taken in the declared unit's SI
  ParseOptions wrong;
  wrong.overrides = {{"k", "16 [kg]"}};
  CHECK(parse_error(model, wrong) ==
        "error: --set k=16 [kg]: 'k' is in N/m, not kg\n"
        "m.bg:3:7: note: 'k' declared here\n"
        "  param k = 400 [N/m]\n"
        "        ^\n");
}

TEST_CASE("Units: a model written without units is not checked") {
  SourceManager sources;
  const Model m = parse_model(
      "bondgraph 1\nparam m = 2\nparam k = 400\nSe F = 1\n1 v\nI mass = m\nC spring = 1 / k\n"
      "R d : e = 3 * f^2\nbond F -> v -> mass\nbond v -> spring\nbond v -> d\n"
      "output x = state(spring) + der(mass)\n",
      "m.bg", sources);
  for (const auto& d : m.bond_domains) CHECK_FALSE(d.has_value());
  CHECK(unit_of(m, "x") == "?");
}

TEST_CASE("Units: each parameter's dimension, by its place among the graph's parameters") {
  // Parameters with a unit, derived from others, with none, and one that an override changes;
  // an input's and an output's dimensions sit beside them under their names.
  SourceManager sources;
  ParseOptions options;
  options.overrides = {{"c", "3 [N*s/m]"}};
  const Model m = parse_model(
      "bondgraph 1\n"
      "param k = 1 [kN/m]\n"
      "param plain = 2\n"
      "param m = 5 * 1.5 [kg]\n"
      "param w = k / m\n"
      "param c = 1 [kg/s]\n"
      "input F = 2 * step(t - 1) [N]\n"
      "Se src = F\n"
      "I mass = m\n"
      "C spring = 1 / k\n"
      "R damper = c\n"
      "1 J\n"
      "bond src -> J\n"
      "bond J -> mass\n"
      "bond J -> spring\n"
      "bond J -> damper\n"
      "output power = effort(src) * flow(mass)\n",
      "m.bg", sources, options);
  REQUIRE(m.parameter_dimensions.size() == m.graph.parameters().size());
  CHECK(unit_of(m, "k") == "N/m");
  CHECK(unit_of(m, "plain") == "?");
  CHECK(unit_of(m, "m") == "kg");
  CHECK(unit_of(m, "w") == "1/s^2");
  CHECK(unit_of(m, "c") == "N*s/m");
  CHECK(unit_of(m, "F") == "N");
  CHECK(unit_of(m, "power") == "W");
  CHECK(unit_of(m, "nothing") == "?");
  // In the graph's order, which is the model's.
  for (std::size_t k = 0; k < m.graph.parameters().size(); ++k) {
    CHECK(quantity_dimension(m, m.graph.parameters()[k].name) == m.parameter_dimensions[k]);
  }
}
