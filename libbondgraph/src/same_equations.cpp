// Whether two graphs derive the same equations (same_equations, bondgraph/equations.hpp).

#include <cstring>
#include <set>
#include <string>

#include "bondgraph/equations.hpp"

namespace bondgraph {

namespace {

bool same_hint(const CausalityHint& a, const CausalityHint& b) {
  return a.strength == b.strength && (!a.active() || a.sets_effort == b.sets_effort);
}

// Compares expressions as trees and collects the symbols they read, whose parameter values are
// compared afterwards.
class Comparison {
 public:
  Comparison(const BondGraph& a, const BondGraph& b) : a_(a), b_(b) {}

  bool expr(const Expr& x, const Expr& y) {
    if (!x.identical(y)) return false;
    if (!x.is_number()) read_.merge(x.symbols());
    return true;
  }

  // Every symbol read is a parameter of both graphs with one value (the same bits), or of
  // neither (an input, a state, a bond variable, t).
  [[nodiscard]] bool parameters_agree() const {
    for (const std::string& s : read_) {
      const std::optional<double> va = a_.parameter_value(s), vb = b_.parameter_value(s);
      if (va.has_value() != vb.has_value()) return false;
      if (va && std::memcmp(&*va, &*vb, sizeof(double)) != 0) return false;
    }
    return true;
  }

 private:
  const BondGraph& a_;
  const BondGraph& b_;
  std::set<std::string> read_;
};

bool same_field(const FieldLaw& x, const FieldLaw& y, Comparison& c) {
  if (x.form != y.form || x.ports != y.ports || x.energy_ports != y.energy_ports ||
      x.momentum != y.momentum || x.matrix.size() != y.matrix.size() || !c.expr(x.energy, y.energy))
    return false;
  for (std::size_t i = 0; i < x.matrix.size(); ++i) {
    if (x.matrix[i].size() != y.matrix[i].size()) return false;
    for (std::size_t j = 0; j < x.matrix[i].size(); ++j) {
      if (!c.expr(x.matrix[i][j], y.matrix[i][j])) return false;
    }
  }
  return true;
}

bool same_output(const OutputRequest& x, const OutputRequest& y, Comparison& c) {
  return x.name == y.name && x.kind == y.kind && x.target == y.target &&
         c.expr(x.expression, y.expression);
}

}  // namespace

bool same_equations(const BondGraph& a, const DerivationOptions& a_options, const BondGraph& b,
                    const DerivationOptions& b_options) {
  if (a.num_elements() != b.num_elements() || a.num_bonds() != b.num_bonds() ||
      a_options.outputs.size() != b_options.outputs.size() ||
      a_options.symbolic_limit != b_options.symbolic_limit ||
      a_options.dense_limit != b_options.dense_limit) {
    return false;
  }
  Comparison c(a, b);
  for (std::size_t i = 0; i < a.num_elements(); ++i) {
    const Element& x = a.elements()[i];
    const Element& y = b.elements()[i];
    if (x.name != y.name || x.kind != y.kind || !same_hint(x.hint, y.hint) ||
        !c.expr(x.parameter, y.parameter) || x.law.form != y.law.form ||
        !c.expr(x.law.expression, y.law.expression) || !same_field(x.field, y.field, c)) {
      return false;
    }
  }
  for (std::size_t i = 0; i < a.num_bonds(); ++i) {
    const Bond& x = a.bonds()[i];
    const Bond& y = b.bonds()[i];
    if (x.name != y.name || x.tail != y.tail || x.head != y.head || x.tail_port != y.tail_port ||
        x.head_port != y.head_port || !same_hint(x.hint, y.hint)) {
      return false;
    }
  }
  for (std::size_t i = 0; i < a_options.outputs.size(); ++i) {
    if (!same_output(a_options.outputs[i], b_options.outputs[i], c)) return false;
  }
  return c.parameters_agree();
}

}  // namespace bondgraph
