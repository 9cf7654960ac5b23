#pragma once
// The coefficients that product() multiplies by a symbol without grouping (a number, a symbol,
// a symbol's power): the rule product()'s fast case and the JSON export's compact steps share,
// so that the export writes what program_step() builds.

#include "bondgraph/expression.hpp"

namespace bondgraph::detail {

// The symbol a coefficient is or is a power of (to a number other than 0 and 1: pow() folds
// those), or nullptr for anything else, a number included.
inline const Expr* symbol_or_power_base(const Expr& c) {
  const Expr* base = &c;
  if (c.kind() == Expr::Kind::kPow) {
    const Expr& exponent = c.operands()[1];
    if (!exponent.is_number() || exponent.is_number(0.0) || exponent.is_number(1.0))
      return nullptr;
    base = &c.operands()[0];
  }
  return base->is_symbol() ? base : nullptr;
}

}  // namespace bondgraph::detail
