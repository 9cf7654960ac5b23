// Output costs (issue 14, item 1): a number as text, the old snprintf("%.10g") against
// std::to_chars (shortest round-trip, and %.10g-like), and the streamed JSON export of chains.
//
//   build/release/tests/bench/output_bench

#include <cstdio>
#include <ostream>
#include <random>
#include <streambuf>
#include <vector>

#include <benchmark/benchmark.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/examples.hpp"
#include "bondgraph/export.hpp"
#include "common.hpp"

namespace {

// Values like a simulation's: a few orders of magnitude either side of 1, both signs.
std::vector<double> sample_values() {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> d(0.0, 1.0);
  std::vector<double> v(4096);
  for (double& x : v) x = d(rng) * std::pow(10.0, std::round(d(rng) * 2.0));
  return v;
}

void BM_Snprintf10g(benchmark::State& state) {
  const std::vector<double> v = sample_values();
  char buf[32];
  std::size_t k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(std::snprintf(buf, sizeof buf, "%.10g", v[k++ % v.size()]));
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Snprintf10g);

// Argument: 0 for shortest round-trip (the default), 10 for --precision 10.
void BM_ToChars(benchmark::State& state) {
  const std::vector<double> v = sample_values();
  const auto precision = static_cast<int>(state.range(0));
  char buf[32];
  std::size_t k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(bgsim::write_number(buf, buf + sizeof buf, v[k++ % v.size()], precision));
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ToChars)->Arg(0)->Arg(10);

// An ostream that counts and drops what it is given.
class Discard : public std::streambuf {
 public:
  std::size_t bytes = 0;

 protected:
  int_type overflow(int_type c) override {
    ++bytes;
    return traits_type::not_eof(c);
  }
  std::streamsize xsputn(const char*, std::streamsize n) override {
    bytes += static_cast<std::size_t>(n);
    return n;
  }
};

// The export alone (derivation done once), streamed: its memory is the system's, not the text's.
void BM_JsonExportChain(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  const bondgraph::BondGraph g = bondgraph::examples::mass_spring_damper_chain(cells);
  bondgraph::DerivationOptions d;
  d.symbolic_limit = 0;
  const bondgraph::EquationSystem s =
      bondgraph::derive_equations(g, bondgraph::assign_causality(g), d);
  std::size_t bytes = 0;
  for (auto _ : state) {
    Discard sink;
    std::ostream out(&sink);
    bondgraph::export_json(s, out);
    bytes = sink.bytes;
  }
  state.counters["MB"] = static_cast<double>(bytes) / 1e6;
}
BENCHMARK(BM_JsonExportChain)->Arg(1000)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
