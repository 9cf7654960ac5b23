// Causality + derivation + A/B assembly on a chain of N mass-spring-damper cells (about 6N bonds).
//
//   build/release/tests/bench/equations_bench
//
// Issue target: under 1 s at N = 10^5, memory linear in N.

#include <benchmark/benchmark.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/compiled.hpp"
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

// f(x, u) of the chain through the compiled tape, against ẋ = A x + B u as one Eigen sparse
// product each, the hand-written reference the issue names. Target: within 2×.
bondgraph::EquationSystem chain_system(std::size_t cells) {
  const bondgraph::BondGraph graph = bondgraph::examples::mass_spring_damper_chain(cells);
  bondgraph::DerivationOptions o;
  o.symbolic_limit = 0;
  return bondgraph::derive_equations(graph, bondgraph::assign_causality(graph), o);
}

void BM_CompiledRhs(benchmark::State& state) {
  const bondgraph::EquationSystem s = chain_system(static_cast<std::size_t>(state.range(0)));
  const bondgraph::CompiledSystem c(s);
  bondgraph::EvaluationWorkspace w = c.workspace();
  std::vector<double> x(c.num_states(), 0.1), u(c.num_inputs(), 1.0), xdot(c.num_states());
  for (auto _ : state) {
    c.rhs(0.0, x, u, {}, xdot, w);
    benchmark::DoNotOptimize(xdot.data());
  }
  state.counters["tape"] = static_cast<double>(c.tape_size());
}
BENCHMARK(BM_CompiledRhs)->RangeMultiplier(10)->Range(1000, 100000)->Unit(benchmark::kMicrosecond);

void BM_EigenSparseRhs(benchmark::State& state) {
  const bondgraph::EquationSystem s = chain_system(static_cast<std::size_t>(state.range(0)));
  const auto& lm = s.linear();
  const Eigen::VectorXd x = Eigen::VectorXd::Constant(lm.A_sparse.cols(), 0.1);
  const Eigen::VectorXd u = Eigen::VectorXd::Constant(lm.B_sparse.cols(), 1.0);
  Eigen::VectorXd xdot(lm.A_sparse.rows());
  for (auto _ : state) {
    xdot.noalias() = lm.A_sparse * x;
    xdot.noalias() += lm.B_sparse * u;
    benchmark::DoNotOptimize(xdot.data());
  }
  state.counters["nonzeros"] = static_cast<double>(lm.A_sparse.nonZeros() + lm.B_sparse.nonZeros());
}
BENCHMARK(BM_EigenSparseRhs)->RangeMultiplier(10)->Range(1000, 100000)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
