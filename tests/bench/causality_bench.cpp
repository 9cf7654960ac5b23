// Causality assignment on a chain of N mass-spring-damper cells (about 6N bonds).
//
//   build/release/tests/bench/causality_bench
//
// The time per bond should stay flat from N = 10^3 to 10^6: the assignment is linear in bonds.
// At 10^6 cells (6·10^6 elements and bonds, about 2.5 GB) a single iteration runs; run that size
// alone, e.g. --benchmark_filter=/1000000.

#include <benchmark/benchmark.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/examples.hpp"

namespace {

void BM_AssignCausality(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  const bondgraph::BondGraph graph = bondgraph::examples::mass_spring_damper_chain(cells);
  for (auto _ : state) {
    bondgraph::CausalityResult r = bondgraph::assign_causality(graph);
    benchmark::DoNotOptimize(r.effort_setter.data());
  }
  state.counters["bonds"] = static_cast<double>(graph.num_bonds());
  state.counters["ns_per_bond"] = benchmark::Counter(
      static_cast<double>(graph.num_bonds()),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.SetComplexityN(static_cast<benchmark::IterationCount>(graph.num_bonds()));
}
BENCHMARK(BM_AssignCausality)
    ->RangeMultiplier(10)
    ->Range(1000, 1000000)
    ->Unit(benchmark::kMillisecond)
    ->Complexity();

// The builder's calls and BondGraphBuilder::build (name index, checks, topology), and the
// graph's destruction.
void BM_BuildGraph(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  std::size_t bonds = 0;
  for (auto _ : state) {
    bondgraph::BondGraph graph = bondgraph::examples::mass_spring_damper_chain(cells);
    bonds = graph.num_bonds();
    benchmark::DoNotOptimize(bonds);
  }
  state.counters["ns_per_bond"] =
      benchmark::Counter(static_cast<double>(bonds), benchmark::Counter::kIsIterationInvariantRate |
                                                         benchmark::Counter::kInvert);
}
BENCHMARK(BM_BuildGraph)->RangeMultiplier(10)->Range(1000, 1000000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
