#pragma once
// Helpers shared by the test files.

#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"

namespace doctest {
// Lists of messages print one per line when a check fails.
template <>
struct StringMaker<std::vector<std::string>> {
  static String convert(const std::vector<std::string>& v) {
    std::string out = "{";
    for (const std::string& s : v) out += "\n  \"" + s + "\"";
    out += v.empty() ? "}" : "\n}";
    return out.c_str();
  }
};
}  // namespace doctest

namespace bondgraph::test {

inline Expr sym(const std::string& s) {
  return Expr::symbol(s);
}
/// A linear law whose coefficient is a parameter, or a number.
inline ConstitutiveLaw lin(const std::string& parameter) {
  return ConstitutiveLaw::linear(Expr::symbol(parameter));
}
inline ConstitutiveLaw lin(double value) {
  return ConstitutiveLaw::linear(value);
}
/// Causality and state equations in one call.
inline EquationSystem derive(const BondGraph& g, DerivationOptions o = {}) {
  return derive_equations(g, assign_causality(g), o);
}

/// A .bg text parsed (a failed parse fails the test with the rendered diagnostics) and derived
/// with the model's outputs.
struct ParsedModel {
  Model model;
  EquationSystem system;
};
inline ParsedModel parse_and_derive(const std::string& text, DerivationOptions d = {},
                                    const ParseOptions& po = {}) {
  SourceManager sources;
  Model m = [&] {
    try {
      return parse_model(text, "m.bg", sources, po);
    } catch (const ModelError& e) {
      FAIL(sources.render(e.diagnostics()));
      throw;
    }
  }();
  d.outputs = m.outputs;
  EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
  return {std::move(m), std::move(s)};
}

/// A model text parsed, derived and simulated with its own inputs.
struct SimulatedModel {
  Model model;
  EquationSystem system;
  SimulationResult result;
};
inline SimulatedModel parse_and_simulate(const std::string& text, const SimulationOptions& o = {}) {
  ParsedModel p = parse_and_derive(text);
  SimulationResult r = simulate(p.system, signal_inputs(p.model, p.system), o);
  return {std::move(p.model), std::move(p.system), std::move(r)};
}

/// The result column called `name`; fails the test if there is none.
inline const std::vector<double>& column(const SimulationResult& r, const std::string& name) {
  for (std::size_t k = 0; k < r.names.size(); ++k) {
    if (r.names[k] == name) return r.columns[k];
  }
  FAIL("no column " << name);
  throw;
}

/// Series RLC on a voltage source V: R = 2, L = 1, C = 0.25 as parameters R, L, C.
inline BondGraph series_rlc() {
  using K = ElementKind;
  BondGraphBuilder b;
  b.add_parameter("R", 2.0).add_parameter("L", 1.0).add_parameter("C", 0.25);
  b.add_element("V", K::kSe, sym("V"))
      .add_junction("loop", K::kOne)
      .add_storage_or_r("R", K::kR, lin("R"))
      .add_storage_or_r("L", K::kI, lin("L"))
      .add_storage_or_r("C", K::kC, lin("C"))
      .add_bond("V", "loop")
      .add_bond("loop", "R")
      .add_bond("loop", "L")
      .add_bond("loop", "C");
  return b.build();
}

}  // namespace bondgraph::test
