// The exact linear runs on tests/bench/chain.bg (the chain of mass–spring–damper cells pushed by
// a unit force step, ten velocity outputs), 10 s at 1 ms as the whole-process benchmark: the
// dense method, the sparse one, and CVODE BDF at the default tolerances for comparison; the
// equations derived once (docs/performance.md, "Exact linear runs above 128 states").
//
//   build/release/tests/bench/exact_bench --benchmark_repetitions=5
//       --benchmark_report_aggregates_only=true   (one command line)
//
// range(0) is the number of cells (2 × cells − 1 states); the dense method refuses past 400
// states.

#include <fstream>
#include <sstream>
#include <string>

#include <benchmark/benchmark.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"

namespace {

struct Chain {
  bondgraph::Model model;
  bondgraph::EquationSystem system;
};

Chain chain(long cells) {
  std::ifstream in(std::string(BONDGRAPH_SOURCE_DIR) + "/tests/bench/chain.bg");
  std::stringstream text;
  text << in.rdbuf();
  bondgraph::SourceManager sources;
  bondgraph::ParseOptions po;
  po.overrides = {{"cells", std::to_string(cells)}};
  Chain c{bondgraph::parse_model(text.str(), "chain.bg", sources, po), {}};
  bondgraph::DerivationOptions d;
  d.outputs = c.model.outputs;
  c.system =
      bondgraph::derive_equations(c.model.graph, bondgraph::assign_causality(c.model.graph), d);
  return c;
}

void run(benchmark::State& state, bool exact, bondgraph::ExactMethod method) {
  const Chain c = chain(state.range(0));
  bondgraph::SimulationOptions o;
  o.t_end = 10.0;
  o.dt = 1e-3;
  o.exact_method = method;
  o.check_tolerances = false;
  // Each row to a sink, as bgsim simulate streams its file: nothing kept.
  double last = 0.0;
  o.sink = [&](double, std::span<const double> row) { last = row[0]; };
  const std::optional<std::vector<bondgraph::HarmonicSignal>> inputs =
      bondgraph::harmonic_inputs(c.model, c.system);
  if (!inputs) {
    state.SkipWithError("the chain's input is not harmonic");
    return;
  }
  const bondgraph::InputFunction signals = bondgraph::signal_inputs(c.model, c.system);
  bondgraph::SimulationResult r;
  for (auto _ : state) {
    try {
      r = exact ? bondgraph::simulate_exact_linear(c.system, *inputs, o)
                : bondgraph::simulate(c.system, signals, o);
    } catch (const bondgraph::Error& e) {
      state.SkipWithError(e.what());
      return;
    }
    benchmark::DoNotOptimize(last);
  }
  state.counters["states"] = static_cast<double>(c.system.states().size());
  if (exact) state.counters["stored"] = static_cast<double>(r.statistics.exact_stored);
  if (!exact) state.counters["steps"] = static_cast<double>(r.statistics.steps);
}

void BM_ChainExactDense(benchmark::State& state) {
  run(state, true, bondgraph::ExactMethod::kDense);
}
void BM_ChainExactSparse(benchmark::State& state) {
  run(state, true, bondgraph::ExactMethod::kSparse);
}
void BM_ChainCvode(benchmark::State& state) {
  run(state, false, bondgraph::ExactMethod::kAuto);
}
BENCHMARK(BM_ChainExactDense)
    ->Arg(10)
    ->Arg(20)
    ->Arg(40)
    ->Arg(60)
    ->Arg(70)
    ->Arg(100)
    ->Arg(200)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ChainExactSparse)
    ->Arg(10)
    ->Arg(20)
    ->Arg(40)
    ->Arg(60)
    ->Arg(70)
    ->Arg(100)
    ->Arg(200)
    ->Arg(400)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ChainCvode)
    ->Arg(60)
    ->Arg(70)
    ->Arg(100)
    ->Arg(200)
    ->Arg(400)
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
