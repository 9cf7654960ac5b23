#pragma once
/// @file
/// A loaded model simulated as its file says, in one call: causality, the state equations with
/// the model's own outputs, its signals as the inputs, the `simulate` block's settings and the
/// `init` statements as the options, and the solver it names — or the exact discretisation of a
/// linear model on harmonic inputs when nothing names the integrator — exactly as
/// `bgsim simulate MODEL` runs it. docs/embedding.md walks through it.
///
///     bondgraph::SourceManager sources;
///     const bondgraph::Model model = bondgraph::load_model("quarter_car.bg", sources);
///     const bondgraph::SimulationResult r = bondgraph::simulate_model(model);
///     const std::vector<double>& acc = r.column("body_acc");
///
/// Or, to change what the file says first:
///
///     bondgraph::ModelSimulation sim(model);
///     sim.options().t_end = 20.0;
///     sim.set_solver("cvode-adams");
///     const bondgraph::SimulationResult r = sim.run();

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"

namespace bondgraph {

/// Whether a run of `system` (derived from `model`) is solved exactly (simulate_exact_linear),
/// and on what inputs.
struct ExactRun {
  /// The inputs as harmonic signals when the run is exact; empty when a SUNDIALS solver runs.
  std::optional<std::vector<HarmonicSignal>> inputs;
  bool chosen = false;  ///< exact without being asked: linear, harmonic inputs, no integrator named
  std::string refused;  ///< why a run asked to be exact cannot be (then `inputs` is empty)
};
/// The most states a run is chosen exact for without being asked whatever the exact step's
/// method: the dense step costs about n² an output time, CVODE's sparse steps about n; on the
/// chain of tests/bench/chain.bg with 10 outputs the two cost the same near 160 states (0.05 s
/// at 140 states exact against 0.10 s CVODE, 1.44 s against 0.25 s at 399). Above it a run is
/// chosen exact only where the step is sparse (ExactMethod::kSparse: 0.085 s at 399 states).
inline constexpr std::size_t kMostChosenExactStates = 128;

/// A run is exact when `asked` (the model's `solver = exact`, or a program's choice), or when
/// nothing names the integrator (`integrator_named` false: no solver, rtol, atol, step or state
/// tolerance in the model or its overrides) and the model is linear time-invariant on constant,
/// harmonic or piecewise such inputs (harmonic_inputs) with at most kMostChosenExactStates
/// states, or more where exact_method_for(system) at output step `dt` is ExactMethod::kSparse
/// (decided by a bound on the exponential's band where that settles it, else by forming it
/// once). `refused` says why a run asked to be exact
/// cannot be.
[[nodiscard]] ExactRun choose_exact_run(const Model& model, const EquationSystem& system,
                                        bool integrator_named, bool asked, double dt);
/// The same at the model's own output step (its `simulation` dt, with any override applied).
[[nodiscard]] ExactRun choose_exact_run(const Model& model, const EquationSystem& system,
                                        bool integrator_named, bool asked);
/// The same with `asked` from the model's own `solver = exact`.
[[nodiscard]] ExactRun choose_exact_run(const Model& model, const EquationSystem& system,
                                        bool integrator_named);

/// A loaded model made ready to simulate as its file says, every part open to change before
/// run(). Holds a reference to `model`, which must outlive it.
class ModelSimulation {
 public:
  /// Assigns causality and derives the state equations with the model's outputs
  /// (`derivation.outputs` is replaced by them); reads its signals and `init` statements. Throws
  /// ModelError, located, for a causality conflict, an output the equations cannot give, a signal
  /// that no `input` defines, an `init` of an element without a state.
  explicit ModelSimulation(const Model& model, DerivationOptions derivation = {});

  [[nodiscard]] const Model& model() const { return model_; }
  [[nodiscard]] const EquationSystem& system() const { return system_; }

  /// t_end, dt, rtol and atol of the file's `simulate` block (or its defaults), x0 from its
  /// `init` statements; `columns` the model's outputs (empty, which records every state and
  /// algebraic variable, when it has none), as bgsim simulate writes them.
  /// Changing rtol, atol, max_step, initial_step or state_atol names the integrator, as the same
  /// options do on bgsim's command line: the run is then not exact unless asked.
  [[nodiscard]] SimulationOptions& options() { return options_; }
  [[nodiscard]] const SimulationOptions& options() const { return options_; }

  /// The solver by name, one of kSolverNames ("exact" included). Throws Error naming the solvers
  /// for any other.
  void set_solver(std::string_view name);
  /// A SUNDIALS solver.
  void set_solver(Solver solver);
  /// The solver run() will use: "exact" or a SUNDIALS solver's name (to_string).
  [[nodiscard]] std::string solver() const;

  /// Simulates. A solver failure is a result with ok false and the rows up to it, as simulate()
  /// gives it. Throws Error when the run was asked to be exact and cannot be, saying why, and for
  /// options simulate() refuses.
  [[nodiscard]] SimulationResult run() const;

 private:
  [[nodiscard]] bool integrator_named() const;
  [[nodiscard]] ExactRun exact_run() const;

  const Model& model_;
  EquationSystem system_;
  InputFunction inputs_;
  SimulationOptions options_;
  SimulationOptions file_;  // as the file gave them, to tell what a program changed
  bool exact_asked_ = false;
  bool solver_named_ = false;  // by set_solver
};

/// ModelSimulation(model).run(): a loaded model simulated as its file says.
[[nodiscard]] SimulationResult simulate_model(const Model& model);

}  // namespace bondgraph
