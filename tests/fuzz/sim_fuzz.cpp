// libFuzzer target: a model all the way to numbers. Parse, causality and derivation under the
// parser target's budgets, then the compiled evaluator (right-hand side, Jacobians, outputs) at
// the initial state, and a simulation of a short span with the model's solver and tolerances.
// Bounded work: a span of at most 10 ms in 10 output steps, few internal steps each. A solver
// failure, an evaluation error or a refusal is a valid outcome; a crash, a hang or a result
// that breaks its own promises is not.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "bondgraph/causality.hpp"
#include "bondgraph/compiled.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "fuzz_support.hpp"

namespace {

using bondgraph::fuzz::bug;

constexpr double kMaxSpan = 0.01;  // [s] of simulated time
constexpr int kOutputSteps = 10;
constexpr long kMaxInternalSteps = 200;  // between two output times
// Integrating a stiff model of 80 states (a finite-element beam) takes a second under ASan; a
// larger model is compiled and evaluated, not integrated. [states and algebraic variables]
constexpr std::size_t kMaxIntegrated = 40;

std::optional<bondgraph::Solver> solver_named(const std::string& name) {
  using bondgraph::Solver;
  for (const Solver s :
       {Solver::kCvodeBdf, Solver::kCvodeAdams, Solver::kArkodeErk, Solver::kRk4, Solver::kIda}) {
    if (name == bondgraph::to_string(s)) return s;
  }
  return std::nullopt;
}

// The compiled evaluator on its own, at (0, x0, u(0)), every entry point the system offers.
void evaluate(const bondgraph::EquationSystem& system, const bondgraph::InputFunction& inputs,
              const std::vector<double>& x0) {
  const bondgraph::CompiledSystem compiled(system);
  bondgraph::EvaluationWorkspace w = compiled.workspace();
  const std::size_t n = compiled.num_states();
  std::vector<double> u(compiled.num_inputs()), xdot(n), y(compiled.num_outputs());
  inputs(0.0, u);
  if (compiled.num_algebraic() == 0) {
    compiled.rhs(0.0, x0, u, {}, xdot, w);
    compiled.outputs(y, w);
    if (compiled.has_jacobian()) {
      std::vector<double> jac(n * n);
      compiled.jacobian(0.0, x0, u, {}, jac, w);
    }
    if (compiled.has_sparse_jacobian()) {
      std::vector<double> values(compiled.jacobian_columns().size());
      compiled.sparse_jacobian(0.0, x0, u, {}, values, w);
    }
    std::vector<std::size_t> all(compiled.num_outputs());
    for (std::size_t i = 0; i < all.size(); ++i) all[i] = i;
    const bondgraph::OutputSelection selection = compiled.select_outputs(all);
    std::vector<double> selected(all.size());
    compiled.outputs(selection, 0.0, x0, u, {}, selected, w);
  } else {
    const std::vector<double> z(compiled.num_algebraic());
    std::vector<double> residual(compiled.num_algebraic());
    compiled.rhs(0.0, x0, z, u, {}, xdot, residual, w);
    compiled.outputs(y, w);
    if (compiled.has_sparse_jacobian()) {
      std::vector<double> values(compiled.jacobian_columns().size());
      compiled.sparse_jacobian(0.0, x0, z, u, {}, values, w);
    }
  }
}

void check_result(const bondgraph::SimulationResult& r, const bondgraph::SimulationOptions& o) {
  if (!r.ok && r.message.empty()) bug("a failed simulation says nothing");
  if (!std::is_sorted(r.time.begin(), r.time.end())) bug("the output times go backwards");
  for (const std::vector<double>& column : r.columns) {
    if (column.size() != r.time.size()) bug("a result column is not as long as the times");
  }
  if (r.columns.size() != r.names.size()) bug("result columns and names differ in number");
  if (r.ok && r.time.size() != bondgraph::output_rows(o))
    bug("a run that succeeded has rows missing");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // A refusal, an evaluation error, a loop singular at the parameters' values: fine.
  return bondgraph::fuzz::on_derived_model(data, size, [](const bondgraph::Model& model,
                                                          const bondgraph::EquationSystem& system,
                                                          std::string_view) {
    const bondgraph::InputFunction inputs = bondgraph::signal_inputs(model, system);
    const std::vector<double> x0 = bondgraph::initial_state(model, system);
    evaluate(system, inputs, x0);
    if (system.states().size() + system.algebraic().size() > kMaxIntegrated) return;

    bondgraph::SimulationOptions o;
    o.t_end = std::min(model.simulation.t_end, kMaxSpan);
    o.dt = o.t_end / kOutputSteps;
    o.rtol = model.simulation.rtol;
    o.atol = model.simulation.atol;
    o.max_steps = kMaxInternalSteps;
    o.max_output_rows = kOutputSteps + 1;
    o.x0 = x0;
    if (model.simulation.solver == "exact") {
      const auto harmonics = bondgraph::harmonic_inputs(model, system);
      if (!harmonics) return;
      check_result(bondgraph::simulate_exact_linear(system, *harmonics, o), o);
      return;
    }
    const auto solver = solver_named(model.simulation.solver);
    if (!solver) return;  // the parser refuses other names; bgsim would say so
    o.solver = *solver;
    check_result(bondgraph::simulate(system, inputs, o), o);
  });
}
