#pragma once
// Helpers shared by the test files.

#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"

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

inline Expr sym(const std::string& s) { return Expr::symbol(s); }
/// A linear law whose coefficient is a parameter, or a number.
inline ConstitutiveLaw lin(const std::string& parameter) { return ConstitutiveLaw::linear(Expr::symbol(parameter)); }
inline ConstitutiveLaw lin(double value) { return ConstitutiveLaw::linear(value); }
/// Causality and state equations in one call.
inline EquationSystem derive(const BondGraph& g, DerivationOptions o = {}) {
  return derive_equations(g, assign_causality(g), o);
}

}  // namespace bondgraph::test
