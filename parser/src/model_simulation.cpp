#include "bondgraph/model_simulation.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include "bondgraph/causality.hpp"
#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

namespace {

// Whether every coefficient of the linear form is finite: a parameter that overflows one (a mass
// of 1e-320 divides by it) leaves the exponential nothing to work with, while the integrating
// solvers evaluate the equations and name the element whose law gives the non-finite value.
bool finite_coefficients(const LinearModel& lm) {
  for (const auto* m : {&lm.A_sparse, &lm.B_sparse, &lm.C_sparse, &lm.D_sparse, &lm.F_sparse,
                        &lm.G_sparse}) {
    const Eigen::Map<const Eigen::VectorXd> values(m->valuePtr(), m->nonZeros());
    if (!values.allFinite()) return false;
  }
  return true;
}

}  // namespace

ExactRun choose_exact_run(const Model& model, const EquationSystem& system, bool integrator_named,
                          bool asked, double dt) {
  ExactRun run;
  if (!asked && integrator_named) return run;
  const bool linear = system.is_linear() && system.algebraic().empty();
  const bool finite = linear && finite_coefficients(system.linear());
  if (finite) run.inputs = harmonic_inputs(model, system);
  // Above kMostChosenExactStates states only a sparse step beats CVODE's; an output step that is
  // not positive is left to the run to refuse.
  if (!asked && run.inputs && system.states().size() > kMostChosenExactStates) {
    SimulationOptions step;
    step.dt = dt;
    if (!(dt > 0.0) || !std::isfinite(dt) ||
        exact_method_for(system, step) != ExactMethod::kSparse)
      run.inputs.reset();
  }
  run.chosen = !asked && run.inputs.has_value();
  if (asked && !run.inputs) {
    run.refused = std::string("the exact solver needs a linear model on constant and harmonic "
                              "inputs, and ") +
                  (!linear   ? "the model is not linear time-invariant"
                   : finite ? "an input is not a constant or a sum of harmonics (sin, cos of a*t "
                               "+ b, an iso8608 road, their sums, multiples, delays and rates), "
                               "nor such a signal switched by steps whose rate nothing reads"
                             : "a coefficient of its linear form is not finite (a parameter's "
                               "value overflows it; cvode-bdf names the element)") +
                  "; use a SUNDIALS solver (cvode-bdf, ...)";
  }
  return run;
}

ExactRun choose_exact_run(const Model& model, const EquationSystem& system, bool integrator_named,
                          bool asked) {
  return choose_exact_run(model, system, integrator_named, asked, model.simulation.dt);
}

ExactRun choose_exact_run(const Model& model, const EquationSystem& system,
                          bool integrator_named) {
  return choose_exact_run(model, system, integrator_named, model.simulation.solver == "exact");
}

namespace {

EquationSystem derive_with_outputs(const Model& model, DerivationOptions derivation) {
  const CausalityResult causality = assign_causality(model.graph);
  if (causality.has_conflicts()) {
    std::vector<Diagnostic> errors;
    for (Diagnostic& d : causality.diagnostics(model.graph))
      if (d.severity == Severity::kError) errors.push_back(std::move(d));
    throw ModelError(std::move(errors));
  }
  derivation.outputs = model.outputs;
  return derive_equations(model.graph, causality, derivation);
}

}  // namespace

ModelSimulation::ModelSimulation(const Model& model, DerivationOptions derivation)
    : model_(model), system_(derive_with_outputs(model, std::move(derivation))) {
  inputs_ = signal_inputs(model_, system_);
  options_.t_end = model_.simulation.t_end;
  options_.dt = model_.simulation.dt;
  options_.rtol = model_.simulation.rtol;
  options_.atol = model_.simulation.atol;
  options_.x0 = initial_state(model_, system_);
  for (const OutputRequest& o : system_.outputs()) options_.columns.push_back(o.name);
  exact_asked_ = model_.simulation.solver == "exact";
  if (const auto s = solver_from_name(model_.simulation.solver)) options_.solver = *s;
  file_ = options_;
}

void ModelSimulation::set_solver(std::string_view name) {
  if (name == "exact") {
    exact_asked_ = true;
    return;
  }
  const auto s = solver_from_name(name);
  if (!s) {
    throw Error("unknown solver '" + printable(name) + "'; solvers are: " + solver_names());
  }
  set_solver(*s);
}

void ModelSimulation::set_solver(Solver solver) {
  options_.solver = solver;
  exact_asked_ = false;
  solver_named_ = true;
}

bool ModelSimulation::integrator_named() const {
  return model_.simulation.integrator_given || solver_named_ ||
         options_.solver != file_.solver || options_.rtol != file_.rtol ||
         options_.atol != file_.atol || options_.max_step != 0.0 || options_.initial_step != 0.0 ||
         !options_.state_atol.empty();
}

ExactRun ModelSimulation::exact_run() const {
  return choose_exact_run(model_, system_, integrator_named(), exact_asked_, options_.dt);
}

std::string ModelSimulation::solver() const {
  return exact_run().inputs ? "exact" : to_string(options_.solver);
}

SimulationResult ModelSimulation::run() const {
  const ExactRun exact = exact_run();
  if (!exact.refused.empty()) throw Error(exact.refused);
  if (exact.inputs) return simulate_exact_linear(system_, *exact.inputs, options_);
  return simulate(system_, inputs_, options_);
}

SimulationResult simulate_model(const Model& model) { return ModelSimulation(model).run(); }

}  // namespace bondgraph
