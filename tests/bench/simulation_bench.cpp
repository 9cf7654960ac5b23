// Simulation speed, in process (no start-up, no file output): the targets are the
// quarter car over 10 s with 1 ms output under 5 ms a run, and chains of N mass–spring–damper
// cells over 1 s whose cost grows close to linearly with N (the sparse KLU path above 2000
// states).
//
//   build/release/tests/bench/simulation_bench
//
// For comparison, the issue quotes a Python bond-graph tool at about 0.05 s for the quarter car
// and 10 s for a 100-cell chain.

#include <cmath>
#include <numbers>
#include <span>

#include <benchmark/benchmark.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/examples.hpp"
#include "bondgraph/simulation.hpp"

namespace {

// A 1.5 Hz road (or force) oscillation on every input, started smoothly.
void harmonic_inputs(double t, std::span<double> u) {
  for (double& v : u) v = 0.1 * std::sin(2 * std::numbers::pi * 1.5 * t);
}

void report(benchmark::State& state, const bondgraph::SimulationResult& r) {
  state.counters["steps"] = static_cast<double>(r.statistics.steps);
  state.counters["rhs"] = static_cast<double>(r.statistics.rhs_evaluations);
  if (!r.ok) state.SkipWithError(r.message.c_str());
}

// Simulation only: the equations derived once, as a parameter study would reuse them.
void BM_QuarterCar10s(benchmark::State& state) {
  const bondgraph::BondGraph g = bondgraph::examples::quarter_car();
  const bondgraph::EquationSystem s =
      bondgraph::derive_equations(g, bondgraph::assign_causality(g));
  bondgraph::SimulationOptions o;
  o.t_end = 10.0;
  o.dt = 1e-3;
  bondgraph::SimulationResult r;
  for (auto _ : state) {
    r = bondgraph::simulate(s, harmonic_inputs, o);
    benchmark::DoNotOptimize(r.columns.data());
  }
  report(state, r);
}
BENCHMARK(BM_QuarterCar10s)->Unit(benchmark::kMillisecond);

// As bgsim simulate runs it: the model's three outputs only, each row handed to a sink as it
// comes (nothing kept), so no right-hand side per output time (issue 14).
void BM_QuarterCar10sOutputsStreamed(benchmark::State& state) {
  bondgraph::DerivationOptions d;
  d.outputs = {{"body_acc", bondgraph::OutputRequest::Kind::kStateDerivative, "p_ms", {}},
               {"deflection_rate", bondgraph::OutputRequest::Kind::kFlow, "ks", {}},
               {"tyre_force", bondgraph::OutputRequest::Kind::kEffort, "kt", {}}};
  const bondgraph::BondGraph g = bondgraph::examples::quarter_car();
  const bondgraph::EquationSystem s =
      bondgraph::derive_equations(g, bondgraph::assign_causality(g), d);
  bondgraph::SimulationOptions o;
  o.t_end = 10.0;
  o.dt = 1e-3;
  o.columns = bondgraph::result_names(s);
  o.columns.resize(s.outputs().size());
  double checksum = 0.0;
  o.sink = [&](double, std::span<const double> v) { checksum += v[0]; };
  bondgraph::SimulationResult r;
  for (auto _ : state) {
    r = bondgraph::simulate(s, harmonic_inputs, o);
    benchmark::DoNotOptimize(checksum);
  }
  report(state, r);
}
BENCHMARK(BM_QuarterCar10sOutputsStreamed)->Unit(benchmark::kMillisecond);

// End to end after parsing: causality, derivation, compilation and the run.
void BM_QuarterCar10sWithDerivation(benchmark::State& state) {
  const bondgraph::BondGraph g = bondgraph::examples::quarter_car();
  bondgraph::SimulationOptions o;
  o.t_end = 10.0;
  o.dt = 1e-3;
  bondgraph::SimulationResult r;
  for (auto _ : state) {
    const bondgraph::EquationSystem s =
        bondgraph::derive_equations(g, bondgraph::assign_causality(g));
    r = bondgraph::simulate(s, harmonic_inputs, o);
    benchmark::DoNotOptimize(r.columns.data());
  }
  report(state, r);
}
BENCHMARK(BM_QuarterCar10sWithDerivation)->Unit(benchmark::kMillisecond);

// Chains: 1 s simulated, outputs every 10 ms, BDF (dense Jacobian up to 2000 states, KLU above).
void BM_Chain1s(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  const bondgraph::BondGraph g = bondgraph::examples::mass_spring_damper_chain(cells);
  bondgraph::DerivationOptions d;
  d.symbolic_limit = 0;
  const bondgraph::EquationSystem s =
      bondgraph::derive_equations(g, bondgraph::assign_causality(g), d);
  bondgraph::SimulationOptions o;
  o.t_end = 1.0;
  o.dt = 1e-2;
  bondgraph::SimulationResult r;
  for (auto _ : state) {
    r = bondgraph::simulate(s, harmonic_inputs, o);
    benchmark::DoNotOptimize(r.columns.data());
  }
  report(state, r);
  state.counters["states"] = static_cast<double>(s.states().size());
  state.counters["us_per_state"] = benchmark::Counter(
      static_cast<double>(s.states().size()) * 1e-6,
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_Chain1s)
    ->Arg(100)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

// The nonlinear chain (cubic springs, quadratic dampers; examples::nonlinear_chain) driven at
// 30 N, 2 Hz into the nonlinear range, 1 s, outputs every 10 ms, BDF: the sparse analytic
// Jacobian with KLU (second argument 0) against CVODE's dense difference quotients (1), which
// cost n right-hand sides and an n³/3 LU each: about a minute at 1000 cells, so not run at 10⁴.
void BM_NonlinearChain1s(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  const bool dq = state.range(1) != 0;
  const bondgraph::BondGraph g = bondgraph::examples::nonlinear_chain(cells);
  bondgraph::DerivationOptions d;
  d.symbolic_limit = 0;
  const bondgraph::EquationSystem s =
      bondgraph::derive_equations(g, bondgraph::assign_causality(g), d);
  bondgraph::SimulationOptions o;
  o.t_end = 1.0;
  o.dt = 1e-2;
  o.difference_quotients = dq;
  const bondgraph::InputFunction force = [](double t, std::span<double> u) {
    u[0] = 30.0 * std::sin(2 * std::numbers::pi * 2.0 * t);
  };
  bondgraph::SimulationResult r;
  for (auto _ : state) {
    r = bondgraph::simulate(s, force, o);
    benchmark::DoNotOptimize(r.columns.data());
  }
  report(state, r);
  state.counters["states"] = static_cast<double>(s.states().size());
  state.counters["jac"] = static_cast<double>(r.statistics.jacobian_evaluations);
  state.SetLabel(bondgraph::to_string(r.statistics.jacobian));
}
BENCHMARK(BM_NonlinearChain1s)
    ->Args({100, 0})
    ->Args({100, 1})
    ->Args({1000, 0})
    ->Args({1000, 1})
    ->Args({10000, 0})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
