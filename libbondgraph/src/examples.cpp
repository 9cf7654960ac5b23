#include "bondgraph/examples.hpp"

#include <string>

namespace bondgraph::examples {

BondGraph quarter_car() {
  using K = ElementKind;
  const Expr ms = Expr::symbol("ms"), mu = Expr::symbol("mu"), ks = Expr::symbol("ks");
  const Expr cs = Expr::symbol("cs"), kt = Expr::symbol("kt");
  BondGraphBuilder b;
  b.add_parameter("ms", 250.0)     // sprung mass [kg]
      .add_parameter("mu", 35.0)   // unsprung mass [kg]
      .add_parameter("ks", 16e3)   // suspension stiffness [N/m]
      .add_parameter("cs", 1e3)    // suspension damping [N s/m]
      .add_parameter("kt", 160e3)  // tyre stiffness [N/m]
      .add_element("road", K::kSf, Expr::symbol("road"))
      .add_junction("tyre", K::kZero)
      .add_storage_or_r("kt", K::kC, ConstitutiveLaw::linear(1.0 / kt))
      .add_junction("wheel", K::kOne)
      .add_storage_or_r("mu", K::kI, ConstitutiveLaw::linear(mu))
      .add_junction("strut", K::kZero)
      .add_junction("deflection", K::kOne)
      .add_storage_or_r("ks", K::kC, ConstitutiveLaw::linear(1.0 / ks))
      .add_storage_or_r("cs", K::kR, ConstitutiveLaw::linear(cs))
      .add_junction("body", K::kOne)
      .add_storage_or_r("ms", K::kI, ConstitutiveLaw::linear(ms));
  b.add_bond("road", "tyre")
      .add_bond("tyre", "kt")
      .add_bond("tyre", "wheel")
      .add_bond("wheel", "mu")
      .add_bond("wheel", "strut")
      .add_bond("strut", "deflection")
      .add_bond("deflection", "ks")
      .add_bond("deflection", "cs")
      .add_bond("strut", "body")
      .add_bond("body", "ms");
  return std::move(b).build();
}

namespace {

// A chain of `cells` masses on 1-junctions, neighbours joined by a spring and a damper on a
// 1-junction of their velocity difference, the first mass driven by the force F.
BondGraph chain(std::size_t cells, BondGraphBuilder b, const ConstitutiveLaw& mass,
                const ConstitutiveLaw& spring, const ConstitutiveLaw& damper) {
  using K = ElementKind;
  b.reserve(6 * cells, 6 * cells);  // six elements and six bonds per cell, a few fewer in all
  b.add_element("F", K::kSe, Expr::symbol("F"));
  std::string previous = "F";
  for (std::size_t i = 1; i <= cells; ++i) {
    const std::string n = std::to_string(i);
    b.add_junction("v" + n, K::kOne).add_storage_or_r("m" + n, K::kI, mass);
    b.add_bond(previous, "v" + n).add_bond("v" + n, "m" + n);
    if (i == cells) break;
    b.add_junction("F" + n, K::kZero)
        .add_junction("dv" + n, K::kOne)
        .add_storage_or_r("k" + n, K::kC, spring)
        .add_storage_or_r("c" + n, K::kR, damper);
    b.add_bond("v" + n, "F" + n).add_bond("F" + n, "dv" + n).add_bond("dv" + n, "k" + n);
    b.add_bond("dv" + n, "c" + n);
    previous = "F" + n;
  }
  return std::move(b).build();
}

}  // namespace

BondGraph mass_spring_damper_chain(std::size_t cells) {
  BondGraphBuilder b;
  b.add_parameter("m", 1.0).add_parameter("k", 1e4).add_parameter("c", 10.0);
  return chain(cells, std::move(b), ConstitutiveLaw::linear(Expr::symbol("m")),
               ConstitutiveLaw::linear(1.0 / Expr::symbol("k")),
               ConstitutiveLaw::linear(Expr::symbol("c")));
}

BondGraph nonlinear_chain(std::size_t cells) {
  BondGraphBuilder b;
  b.add_parameter("m", 1.0)         // [kg]
      .add_parameter("k", 1e4)      // [N/m]
      .add_parameter("k3", 1e10)    // [N/m³]
      .add_parameter("c", 10.0)     // [N s/m]
      .add_parameter("c2", 100.0);  // [N s²/m²]
  const Expr q = Expr::symbol("q"), f = Expr::symbol("f");
  const Expr k = Expr::symbol("k"), k3 = Expr::symbol("k3");
  const Expr c = Expr::symbol("c"), c2 = Expr::symbol("c2");
  return chain(cells, std::move(b), ConstitutiveLaw::linear(Expr::symbol("m")),
               ConstitutiveLaw::effort(k * q + k3 * pow(q, 3.0)),
               ConstitutiveLaw::effort(c * f + c2 * f * abs(f)));
}

}  // namespace bondgraph::examples
