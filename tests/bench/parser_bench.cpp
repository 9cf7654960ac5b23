// Parsing and building a generated .bg model: a chain of N mass-spring-damper cells written out
// statement by statement (6N elements, 6N bonds), and the same chain written with a for loop.
//
//   build/release/tests/bench/parser_bench
//
// Issue target: 10^5 elements under 1 s, memory linear. Peak memory of one size:
//   /usr/bin/time -v build/release/tests/bench/parser_bench --benchmark_filter='LoopChain/16667'
//
// Also large inputs of other shapes (issue 18): a file of N `param` lines, and the modal truck
// generated for a beam with N suspensions (each a delayed road input, an instance and a TF per
// mode), generated and read.

#include <benchmark/benchmark.h>

#include <string>

#include "bondgraph/parser.hpp"
#include "bondgraph/truck.hpp"

namespace {

std::string chain_model(std::size_t cells) {
  std::string s =
      "bondgraph 1\nparam m = 1 [kg]\nparam k = 10 [kN/m]\nparam c = 10 [N*s/m]\nSe F = force\n";
  std::string previous = "F";
  for (std::size_t i = 1; i <= cells; ++i) {
    const std::string n = std::to_string(i);
    s += "1 v" + n + "\nI m" + n + " = m\nbond " + previous + " -> v" + n + " -> m" + n + "\n";
    if (i == cells) break;
    s += "0 F" + n + "\n1 dv" + n + "\nC k" + n + " = 1 / k\nR c" + n + " = c\n";
    s += "bond v" + n + " -> F" + n + " -> dv" + n + " -> k" + n + "\nbond dv" + n + " -> c" + n +
         "\n";
    previous = "F" + n;
  }
  s += "input force = step(t)\n";
  return s;
}

// The same chain written with two loops: cells 1 .. N−1 whole, the last one without its spring.
std::string loop_chain_model(std::size_t cells) {
  return "bondgraph 1\nparam cells = " + std::to_string(cells) +
         "\nparam m = 1 [kg]\nparam k = 10 [kN/m]\nparam c = 10 [N*s/m]\nSe F0 = force\n"
         "for n = 1 .. cells - 1\n"
         "  1 v{n}\n"
         "  I m{n} = m\n"
         "  bond F{n-1} -> v{n} -> m{n}\n"
         "  0 F{n}\n"
         "  1 dv{n}\n"
         "  C k{n} = 1 / k\n"
         "  R c{n} = c\n"
         "  bond v{n} -> F{n} -> dv{n} -> k{n}\n"
         "  bond dv{n} -> c{n}\n"
         "end\n"
         "for n = cells .. cells\n"
         "  1 v{n}\n"
         "  I m{n} = m\n"
         "  bond F{n-1} -> v{n} -> m{n}\n"
         "end\n"
         "input force = step(t)\n";
}

void BM_ParseLoopChain(benchmark::State& state) {
  const auto cells = static_cast<std::size_t>(state.range(0));
  const std::string text = loop_chain_model(cells);
  std::size_t elements = 0;
  for (auto _ : state) {
    bondgraph::SourceManager sources;
    const bondgraph::Model m = bondgraph::parse_model(text, "loop_chain.bg", sources);
    elements = m.graph.num_elements();
    benchmark::DoNotOptimize(elements);
  }
  state.counters["elements"] = static_cast<double>(elements);
}
// 10^3, 10^4 and 10^5 elements (six a cell)
BENCHMARK(BM_ParseLoopChain)->Arg(167)->Arg(1667)->Arg(16667)->Unit(benchmark::kMillisecond);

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
BENCHMARK(BM_ParseChain)
    ->Arg(167)
    ->Arg(1667)
    ->Arg(16667)
    ->Unit(benchmark::kMillisecond);  // 10^4 and 10^5 elements

void BM_ParseParameters(benchmark::State& state) {
  const auto count = static_cast<std::size_t>(state.range(0));
  std::string text = "bondgraph 1\n";
  for (std::size_t i = 0; i < count; ++i) {
    text.append("param p").append(std::to_string(i)).append(" = ");
    text.append(std::to_string(i % 97 + 1)).append(".5 * 2 [kg]\n");
  }
  text += "Se s = 1\nR r = 1\nbond s -> r\n";
  for (auto _ : state) {
    bondgraph::SourceManager sources;
    const bondgraph::Model m = bondgraph::parse_model(text, "parameters.bg", sources);
    benchmark::DoNotOptimize(m.graph.parameters().size());
  }
  state.counters["MB"] = static_cast<double>(text.size()) / 1e6;
}
BENCHMARK(BM_ParseParameters)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond);

// The paper's beam (docs/truck.md) with N suspensions spread along it.
void BM_TruckSpecModel(benchmark::State& state) {
  const auto count = static_cast<std::size_t>(state.range(0));
  std::string json = R"({"name": "many", "beam": {"length": 10.0, "mass": 4350.0,
    "pitch_inertia": 24000.0, "EI": 1.05e8, "theory": "euler-bernoulli", "modes": 3},
    "damping": {"eta": 0.0}, "outputs": [{"name": "cab", "x": 3.0}], "suspensions": [)";
  for (std::size_t i = 0; i < count; ++i) {
    const double x = 0.1 + 9.8 * static_cast<double>(i) / static_cast<double>(count);
    json.append(i == 0 ? "" : ",").append(R"({"name": "axle)").append(std::to_string(i));
    json.append(R"(", "x": )").append(std::to_string(x)).append(R"(, "k": 1000, "c": 10})");
  }
  json += "]}";
  std::size_t bytes = 0;
  for (auto _ : state) {
    const bondgraph::TruckSpec spec = bondgraph::parse_truck_spec(json, "many.json");
    const std::string text = bondgraph::generate_truck_model(spec);
    bondgraph::SourceManager sources;
    const bondgraph::Model m = bondgraph::parse_model(text, "many.bg", sources);
    benchmark::DoNotOptimize(m.graph.num_elements());
    bytes = text.size();
  }
  state.counters["MB"] = static_cast<double>(bytes) / 1e6;
}
BENCHMARK(BM_TruckSpecModel)->Arg(1000)->Arg(10000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
