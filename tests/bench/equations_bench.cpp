// Causality + derivation + A/B assembly on a chain of N mass-spring-damper cells (about 6N bonds).
//
//   build/release/tests/bench/equations_bench
//
// Issue target: under 1 s at N = 10^5, memory linear in N.
//
// BM_DeriveChain's memory counters (Linux; absent elsewhere), in MiB:
//   graph_rss_MiB     resident set with the graph built, before the first iteration
//   peak_rss_MiB      peak resident set during the iterations (the kernel's high-water mark,
//                     reset to the current resident set just before them)
//   peak_growth_MiB   peak_rss_MiB − graph_rss_MiB: what causality + derivation add at most,
//                     working memory and results together; 0 when they fit in memory the
//                     process already holds (the smaller N, after the first trial run)
// Meant for a run of one size, e.g. --benchmark_filter=BM_DeriveChain/100000 (10^6 cells hold
// about 3.5 GB). From 10^5 cells a single iteration runs, so its time includes the first touch
// of all the memory it uses and moves with whatever memory earlier work left for malloc to reuse.

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <optional>
#include <string>

#include "bondgraph/causality.hpp"
#include "bondgraph/compiled.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/examples.hpp"

namespace {

// A line "VmRSS:   1234 kB" of /proc/self/status, in MiB; nothing where there is no such file.
std::optional<double> status_mib(const char* key) {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind(key, 0) == 0) return std::atof(line.c_str() + std::strlen(key)) / 1024.0;
  }
  return std::nullopt;
}

// Resets the peak resident set (VmHWM) to the current one (Linux 4.0 and later).
bool reset_peak_rss() {
  std::ofstream clear_refs("/proc/self/clear_refs");
  clear_refs << "5";
  return static_cast<bool>(clear_refs.flush());
}

void BM_DeriveChain(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  const bondgraph::BondGraph graph = bondgraph::examples::mass_spring_damper_chain(cells);
  std::size_t nonzeros = 0;
  const std::optional<double> graph_rss = status_mib("VmRSS:");
  const bool measured = graph_rss && reset_peak_rss();
  for (auto _ : state) {
    const bondgraph::CausalityResult causality = bondgraph::assign_causality(graph);
    const bondgraph::EquationSystem system = bondgraph::derive_equations(graph, causality);
    nonzeros = static_cast<std::size_t>(system.linear().A_sparse.nonZeros());
    benchmark::DoNotOptimize(nonzeros);
  }
  if (const std::optional<double> peak = status_mib("VmHWM:"); measured && peak) {
    state.counters["graph_rss_MiB"] = *graph_rss;
    state.counters["peak_rss_MiB"] = *peak;
    state.counters["peak_growth_MiB"] = *peak - *graph_rss;
  }
  state.counters["bonds"] = static_cast<double>(graph.num_bonds());
  state.counters["A_nonzeros"] = static_cast<double>(nonzeros);
  state.counters["ns_per_bond"] = benchmark::Counter(
      static_cast<double>(graph.num_bonds()),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_DeriveChain)->RangeMultiplier(10)->Range(1000, 1000000)->Unit(benchmark::kMillisecond);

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
BENCHMARK(BM_EigenSparseRhs)
    ->RangeMultiplier(10)
    ->Range(1000, 100000)
    ->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
