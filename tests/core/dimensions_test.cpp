// The dimensional check: dimensions and their names, the inference rules over expressions, and
// the domains of bonds worked out from elements, junctions and two-ports.

#include "bondgraph/dimensions.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <map>
#include <string>

#include "bondgraph/bond_graph.hpp"

using namespace bondgraph;

namespace {

const Dimension kKg = Dimension::of(1, 0, 0);
const Dimension kM = Dimension::of(0, 1, 0);
const Dimension kS = Dimension::of(0, 0, 1);
const Dimension kN = Dimension::of(1, 1, -2);

// Lookup from a fixed table of symbols: hard (known) quantities, plus soft ones marked '~'.
QuantityLookup table(std::map<std::string, Quantity> symbols) {
  return [symbols](const std::string& name) -> std::optional<Quantity> {
    const auto it = symbols.find(name);
    if (it == symbols.end()) return std::nullopt;
    return it->second;
  };
}

Quantity infer(const Expr& e, const QuantityLookup& lookup, std::string* error = nullptr) {
  std::string local;
  const Quantity q = infer_quantity(e, lookup, local);
  if (error != nullptr) *error = local;
  return q;
}

}  // namespace

TEST_CASE("Dimensions: products, quotients, powers and their SI names") {
  CHECK(kKg * kM / (kS * kS) == kN);
  CHECK(kN.to_string() == "N");
  CHECK((kN * kM).to_string() == "N*m");
  CHECK((kN / kM).to_string() == "N/m");
  CHECK((kN * kS / kM).to_string() == "N*s/m");
  CHECK((kM / (kS * kS)).to_string() == "m/s^2");
  CHECK(Dimension::of(1, 2, -3, -2).to_string() == "Ohm");
  CHECK(Dimension().to_string() == "1");
  CHECK(Dimension().dimensionless());
  // No name: base units, numerator then each denominator, as the unit grammar reads them.
  CHECK(Dimension::of(1, 3, -3, -1).to_string() == "kg*m^3/s^3/A");
  CHECK(Dimension::of(0, -2, -1).to_string() == "1/m^2/s");
  // Whole and half powers only.
  CHECK(*(kM * kM).pow(0.5) == kM);
  CHECK(kM.pow(0.5)->exponent(Dimension::Base::kLength) == 0.5);
  CHECK(kM.pow(0.5)->to_string() == "m^0.5");
  CHECK_FALSE(kM.pow(1.0 / 3.0).has_value());
  CHECK(*kN.pow(-2) == Dimension::of(-2, -2, 4));
  // Huge exponents are refused, never wrapped around.
  CHECK_FALSE(kM.pow(1e6).has_value());
  Dimension big = kM;
  for (int i = 0; i < 20; ++i) big = big * big;  // saturates instead of overflowing
  CHECK(big.exponent(Dimension::Base::kLength) > 100.0);
}

TEST_CASE("Dimensions: inference over expressions, known, soft, plain and unknown") {
  const Expr m = Expr::symbol("m"), k = Expr::symbol("k"), x = Expr::symbol("x");
  const Expr c = Expr::symbol("c"), t = Expr::symbol("t"), w = Expr::symbol("w");
  const QuantityLookup q = table({{"m", Quantity::known(kKg)},
                                  {"k", Quantity::known(kN / kM)},
                                  {"x", Quantity::known(kM)},
                                  {"c", Quantity::known(kN * kS / kM)}});
  std::string error;
  // sqrt(k/m) is a frequency; k*x a force; a plain number beside a unit takes it.
  CHECK(infer(sqrt(k / m), q).dimension == Dimension::of(0, 0, -1));
  CHECK(infer(sqrt(k / m), q).is_known());
  CHECK(infer(k * x, q).dimension == kN);
  CHECK(infer(x + 0.1, q, &error).dimension == kM);
  CHECK(error.empty());
  CHECK(infer(Expr(2.0) * Expr(3.0), q).kind == Quantity::Kind::kNumber);
  // A sign is not a unit: x - m is an error; a coefficient may carry one: soft.
  (void)infer(x - m, q, &error);
  CHECK(error == "'x - m' adds m and kg");
  CHECK(infer(2.0 * x, q).kind == Quantity::Kind::kSoft);
  CHECK(infer(-x, q).kind == Quantity::Kind::kKnown);
  // Soft quantities agree with any unit in a sum; the known one decides.
  CHECK(infer(c * x + 0.5 * x * x, q, &error).dimension == kN * kS);
  CHECK(error.empty());
  // t is soft: sin(2*pi*t) and exp(-t) are as people write them; sin(x) is not.
  CHECK(infer(t, q).kind == Quantity::Kind::kSoft);
  CHECK(infer(sin(2.0 * M_PI * t), q, &error).kind == Quantity::Kind::kNumber);
  CHECK(error.empty());
  (void)infer(sin(x), q, &error);
  CHECK(error == "'sin(x)' takes sin of a quantity in m; its argument must be a pure number");
  // Unknown (no unit written) spreads through products and is never an error.
  CHECK(infer(w * x, q).kind == Quantity::Kind::kUnknown);
  CHECK(infer(w + x, q).dimension == kM);  // the known term decides the sum
  // Powers: a number exponent of a known base; not a quantity's, not a unit's.
  CHECK(infer(pow(x, 3.0), q).dimension == kM * kM * kM);
  error.clear();
  (void)infer(pow(x, m), q, &error);
  CHECK(error == "the exponent of 'x^m' has unit kg; an exponent is a number");
  error.clear();
  (void)infer(pow(x, w), q, &error);
  CHECK(error == "'x^w' raises a quantity in m to a power that is not a plain number");
  // min/max compare like quantities; abs keeps the unit; step and sign give numbers.
  error.clear();
  (void)infer(Expr::call(Function::kMax, {x, m}), q, &error);
  CHECK(error == "'max(x, m)' adds m and kg");
  CHECK(infer(abs(x), q).dimension == kM);
  CHECK(infer(Expr::call(Function::kStep, {x}), q).kind == Quantity::Kind::kNumber);
}

TEST_CASE("Dimensions: inference walks a deep expression without a call frame per level") {
  // 1000 levels of abs(... + x): five times the parser's nesting limit of 200, deeper than a
  // recursive walk survived in a Debug + ASan build's 8 MiB stack. (Not far deeper: destroying
  // the expression recurses.)
  const Expr x = Expr::symbol("x");
  const QuantityLookup q = table({{"x", Quantity::known(kM)}});
  Expr deep = sin(x);  // the error is at the bottom, reported once
  for (int level = 0; level < 1000; ++level) deep = abs(deep + x);
  std::string error;
  const Quantity got = infer(deep, q, &error);
  CHECK(got.dimension == kM);
  CHECK(error == "'sin(x)' takes sin of a quantity in m; its argument must be a pure number");
  deep = x;
  for (int level = 0; level < 1000; ++level) deep = sqrt(deep * deep);
  CHECK(infer(deep, q).dimension == kM);
}

using K = ElementKind;  // at file scope, as the other test files have it (they share unity TUs)

namespace {

// A DC motor: armature R, L in series, a gyrator to a rotor with friction, with units on the
// electrical side and on the motor constant only.
BondGraph dc_motor() {
  BondGraphBuilder b;
  b.add_parameter("Ra", 1.2).add_parameter("La", 5e-4).add_parameter("Km", 0.05);
  b.add_parameter("J", 1e-4).add_parameter("b", 1e-5);
  b.add_element("V", K::kSe, Expr(12.0))
      .add_junction("i", K::kOne)
      .add_storage_or_r("Ra", K::kR, ConstitutiveLaw::linear(Expr::symbol("Ra")))
      .add_storage_or_r("La", K::kI, ConstitutiveLaw::linear(Expr::symbol("La")))
      .add_element("K", K::kGY, Expr::symbol("Km"))
      .add_junction("w", K::kOne)
      .add_storage_or_r("rotor", K::kI, ConstitutiveLaw::linear(Expr::symbol("J")))
      .add_storage_or_r("friction", K::kR, ConstitutiveLaw::linear(Expr::symbol("b")));
  b.add_bond("V", "i").add_bond("i", "Ra").add_bond("i", "La");
  b.add_bond("i", "K").add_bond("K", "w").add_bond("w", "rotor").add_bond("w", "friction");
  return std::move(b).build();
}

}  // namespace

TEST_CASE("Domains: a gyrator's modulus carries the electrical domain over to the rotation") {
  const BondGraph g = dc_motor();
  const Dimension volt = Dimension::of(1, 2, -3, -1), amp = Dimension::of(0, 0, 0, 1);
  // Units only on Ra [Ohm] and Km [N*m/A]: J and b are unknown, yet their bonds get a domain.
  const QuantityLookup lookup =
      table({{"Ra", Quantity::known(volt / amp)}, {"Km", Quantity::known(kN * kM / amp)}});
  const DomainAnalysis a = analyse_domains(g, lookup);
  CHECK(a.errors.empty());
  for (const char* bond : {"b1", "b2", "b3", "b4"}) {
    CAPTURE(std::string(bond));
    CHECK(a.bond_domains[*g.find_bond(bond)] == Domain::kElectrical);
  }
  for (const char* bond : {"b5", "b6", "b7"}) {
    CAPTURE(std::string(bond));
    CHECK(a.bond_domains[*g.find_bond(bond)] == Domain::kRotation);
  }
  // The variables of the equations take their units from the domains.
  CHECK(*variable_dimension(g, a.bond_domains, "e_b1") == volt);
  CHECK(*variable_dimension(g, a.bond_domains, "f_b6") == Dimension::of(0, 0, -1));
  CHECK(*variable_dimension(g, a.bond_domains, "p_La") == volt * kS);  // flux linkage V*s
  CHECK(*variable_dimension(g, a.bond_domains, "p_rotor") == kN * kM * kS);
  CHECK(*variable_dimension(g, a.bond_domains, "der_p_rotor") == kN * kM);
  CHECK_FALSE(variable_dimension(g, a.bond_domains, "q_rotor").has_value());  // an I has no q
  CHECK_FALSE(variable_dimension(g, a.bond_domains, "e_nowhere").has_value());
  // Without units, nothing is determined and nothing is wrong.
  const DomainAnalysis none = analyse_domains(g, table({}));
  CHECK(none.errors.empty());
  for (const auto& d : none.bond_domains) CHECK_FALSE(d.has_value());
}

TEST_CASE("Domains: elements that disagree are reported with their bond and the unit expected") {
  // One junction: a mass [kg] and an inductance [H] cannot share it.
  BondGraphBuilder b;
  b.add_parameter("m", 2.0).add_parameter("L", 0.1).add_parameter("r", 0.2);
  b.add_element("F", K::kSe, Expr(1.0))
      .add_junction("v", K::kOne)
      .add_storage_or_r("mass", K::kI, ConstitutiveLaw::linear(Expr::symbol("m")))
      .add_storage_or_r("coil", K::kI, ConstitutiveLaw::linear(Expr::symbol("L")))
      .add_element("lever", K::kTF, Expr::symbol("r"))
      .add_junction("tip", K::kOne)
      .add_storage_or_r("tip_mass", K::kI, ConstitutiveLaw::linear(Expr::symbol("m")));
  b.add_bond("F", "v").add_bond("v", "mass").add_bond("v", "coil");
  b.add_bond("v", "lever").add_bond("lever", "tip").add_bond("tip", "tip_mass");
  const BondGraph g = std::move(b).build();
  const QuantityLookup lookup = table({{"m", Quantity::known(kKg)},
                                       {"L", Quantity::known(Dimension::of(1, 2, -2, -2))},
                                       {"r", Quantity::known(kM)}});
  const DomainAnalysis a = analyse_domains(g, lookup);
  REQUIRE(a.errors.size() == 2);
  CHECK(a.errors[0].message ==
        "element 'coil' (I): its inertia in H makes bond 'b3' (v -> coil) electrical, but element "
        "'mass' (I) makes it mechanical translation (its inertia in kg); they are joined through "
        "junctions or two-ports");
  REQUIRE(a.errors[0].notes.size() == 1);
  CHECK(a.errors[0].notes[0].message == "element 'mass' (I) is mechanical translation here");
  // A lever between two masses: its modulus must be a pure number, not a length.
  CHECK(a.errors[1].message ==
        "element 'lever' (TF): its modulus is in m, but it joins mechanical translation at p1 "
        "(bond 'b4' (v -> lever.p1)) to mechanical translation at p2 (bond 'b5' (lever.p2 -> "
        "tip)), which needs a modulus that is a pure number");
  // The first evidence stands: the junction is mechanical translation.
  CHECK(a.bond_domains[*g.find_bond("b3")] == Domain::kTranslation);
}

TEST_CASE("Domains: a pulley's radius maps torque to force, and laws are checked in their domain") {
  // Torque source on an axle with a wheel, a pulley of radius r, a rope spring and a damper
  // with a quadratic law whose coefficient has a unit.
  BondGraphBuilder b;
  b.add_parameter("r", 0.1).add_parameter("k", 400.0).add_parameter("c2", 3.0);
  b.add_element("T", K::kSe, Expr::symbol("T0"))
      .add_junction("axle", K::kOne)
      .add_element("pulley", K::kTF, Expr::symbol("r"))
      .add_junction("rim", K::kOne)
      .add_storage_or_r("rope", K::kC, ConstitutiveLaw::linear(1.0 / Expr::symbol("k")))
      .add_storage_or_r(
          "drag", K::kR,
          ConstitutiveLaw::effort(Expr::symbol("c2") * Expr::symbol("f") * abs(Expr::symbol("f"))));
  b.add_bond("T", "axle").add_bond("axle", "pulley").add_bond("pulley", "rim");
  b.add_bond("rim", "rope").add_bond("rim", "drag");
  const BondGraph g = std::move(b).build();
  const Dimension torque = kN * kM;
  std::map<std::string, Quantity> symbols = {{"T0", Quantity::known(torque)},
                                             {"r", Quantity::known(kM)},
                                             {"k", Quantity::known(kN / kM)},
                                             {"c2", Quantity::known(kN * kS * kS / (kM * kM))}};
  DomainAnalysis a = analyse_domains(g, table(symbols));
  CHECK(a.errors.empty());
  CHECK(a.bond_domains[*g.find_bond("b1")] == Domain::kRotation);
  CHECK(a.bond_domains[*g.find_bond("b3")] == Domain::kTranslation);
  CHECK(a.bond_domains[*g.find_bond("b5")] == Domain::kTranslation);
  // The same damper with a coefficient in N*s/m gives N*m/s, not a force.
  symbols["c2"] = Quantity::known(kN * kS / kM);
  a = analyse_domains(g, table(symbols));
  REQUIRE(a.errors.size() == 1);
  CHECK(a.errors[0].message ==
        "element 'drag' (R): its law e = c2*f*abs(f) gives W with f in m/s, but the effort of a "
        "mechanical translation bond (bond 'b5' (rim -> drag)) is in N");
  // A declared unit on the element stands for its value's: here a compliance in kg is wrong.
  symbols["c2"] = Quantity::known(kN * kS * kS / (kM * kM));
  a = analyse_domains(g, table(symbols), {{"rope", kKg}});
  REQUIRE(a.errors.size() == 1);
  CHECK(a.errors[0].message ==
        "element 'rope' (C): its compliance is in kg, but the compliance on a mechanical "
        "translation bond (bond 'b4' (rim -> rope)) is in m/N");
}

TEST_CASE("Domains: linear in size, and domains travel along a long chain of transformers") {
  // 20 000 cells of junction, TF (dimensionless modulus with a unit: m/m), junction, mass:
  // one mass's unit decides every bond through the chain, with one pass of the queue.
  BondGraphBuilder b;
  const int n = 20000;
  b.add_parameter("m", 1.0).add_parameter("ratio", 1.0);
  b.add_element("F", K::kSe, Expr(1.0)).add_junction("j0", K::kOne);
  b.add_bond("F", "j0");
  const auto name = [](const char* prefix, int i) {
    std::string s = prefix;
    s += std::to_string(i);  // not "j" + to_string(i): g++ 12 warns falsely (-Wrestrict)
    return s;
  };
  for (int i = 1; i <= n; ++i) {
    b.add_element(name("tf", i), K::kTF, Expr::symbol("ratio")).add_junction(name("j", i), K::kOne);
    b.add_bond(name("j", i - 1), name("tf", i)).add_bond(name("tf", i), name("j", i));
  }
  b.add_storage_or_r("mass", K::kI, ConstitutiveLaw::linear(Expr::symbol("m")));
  b.add_bond(name("j", n), "mass");
  const BondGraph g = std::move(b).build();
  const DomainAnalysis a = analyse_domains(
      g, table({{"m", Quantity::known(kKg)}, {"ratio", Quantity::known(Dimension())}}));
  CHECK(a.errors.empty());
  std::size_t determined = 0;
  for (const auto& d : a.bond_domains) determined += d == Domain::kTranslation ? 1 : 0;
  CHECK(determined == g.num_bonds());
}
