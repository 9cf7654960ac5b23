#include "equations_text.hpp"

namespace bgsim {

std::string equations_text(const bondgraph::EquationSystem& s) {
  std::string out = "state equations:\n";
  for (std::size_t i = 0; i < s.states().size(); ++i) {
    const bondgraph::Expr& f =
        s.has_explicit_form() ? s.explicit_state_equations()[i] : s.state_derivatives()[i];
    out += "  d" + s.states()[i].name + "/dt = " + f.to_string() + "\n";
  }
  if (!s.outputs().empty()) out += "outputs:\n";
  for (std::size_t k = 0; k < s.outputs().size(); ++k) {
    const bondgraph::Expr& y =
        s.has_explicit_form() ? s.explicit_outputs()[k] : s.output_values()[k];
    out += "  " + s.outputs()[k].name + " = " + y.to_string() + "\n";
  }
  if (s.is_dae()) out += "algebraic equations:\n";
  for (const bondgraph::AlgebraicVariable& z : s.algebraic())
    out += "  " + z.name + ": 0 = " + z.residual.to_string() + "\n";
  for (const auto& e : s.eliminated_storage()) out += "note: " + e.message + "\n";
  for (const auto& l : s.solved_loops()) out += "note: " + l.message + "\n";
  return out;
}

}  // namespace bgsim
