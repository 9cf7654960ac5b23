// Causality + derivation + A/B assembly on a chain of N mass-spring-damper cells (about 6N bonds).
//
//   build/release/tests/bench/equations_bench
//
// Issue target: under 1 s at N = 10^5, memory linear in N.

#include <benchmark/benchmark.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/examples.hpp"

namespace {

void BM_DeriveChain(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  const bondgraph::BondGraph graph = bondgraph::examples::mass_spring_damper_chain(cells);
  std::size_t nonzeros = 0;
  for (auto _ : state) {
    const bondgraph::CausalityResult causality = bondgraph::assign_causality(graph);
    const bondgraph::EquationSystem system = bondgraph::derive_equations(graph, causality);
    nonzeros = static_cast<std::size_t>(system.linear().A_sparse.nonZeros());
    benchmark::DoNotOptimize(nonzeros);
  }
  state.counters["bonds"] = static_cast<double>(graph.num_bonds());
  state.counters["A_nonzeros"] = static_cast<double>(nonzeros);
  state.counters["ns_per_bond"] = benchmark::Counter(
      static_cast<double>(graph.num_bonds()),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_DeriveChain)->RangeMultiplier(10)->Range(1000, 100000)->Unit(benchmark::kMillisecond);

// Small models take the symbolic path as well (explicit equations, symbolic A and B).
void BM_DeriveQuarterCar(benchmark::State& state) {
  const bondgraph::BondGraph graph = bondgraph::examples::quarter_car();
  for (auto _ : state) {
    const bondgraph::EquationSystem system =
        bondgraph::derive_equations(graph, bondgraph::assign_causality(graph));
    benchmark::DoNotOptimize(system.explicit_state_equations().data());
  }
}
BENCHMARK(BM_DeriveQuarterCar)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
