// Parsing and building a generated .bg model: a chain of N mass-spring-damper cells written out
// statement by statement (about 4N elements, 6N bonds).
//
//   build/release/tests/bench/parser_bench
//
// Issue target: 10^5 elements under 1 s, memory linear.

#include <benchmark/benchmark.h>

#include <string>

#include "bondgraph/parser.hpp"

namespace {

std::string chain_model(std::size_t cells) {
  std::string s = "bondgraph 1\nparam m = 1 [kg]\nparam k = 10 [kN/m]\nparam c = 10 [N*s/m]\nSe F = force\n";
  std::string previous = "F";
  for (std::size_t i = 1; i <= cells; ++i) {
    const std::string n = std::to_string(i);
    s += "1 v" + n + "\nI m" + n + " = m\nbond " + previous + " -> v" + n + " -> m" + n + "\n";
    if (i == cells) break;
    s += "0 F" + n + "\n1 dv" + n + "\nC k" + n + " = 1 / k\nR c" + n + " = c\n";
    s += "bond v" + n + " -> F" + n + " -> dv" + n + " -> k" + n + "\nbond dv" + n + " -> c" + n + "\n";
    previous = "F" + n;
  }
  s += "input force = step(t)\n";
  return s;
}

void BM_ParseChain(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  const std::string text = chain_model(cells);
  std::size_t elements = 0;
  for (auto _ : state) {
    bondgraph::SourceManager sources;
    const bondgraph::Model m = bondgraph::parse_model(text, "chain.bg", sources);
    elements = m.graph.num_elements();
    benchmark::DoNotOptimize(elements);
  }
  state.counters["elements"] = static_cast<double>(elements);
  state.counters["MB"] = static_cast<double>(text.size()) / 1e6;
}
BENCHMARK(BM_ParseChain)->Arg(1667)->Arg(16667)->Unit(benchmark::kMillisecond);  // 10^4 and 10^5 elements

}  // namespace

BENCHMARK_MAIN();
