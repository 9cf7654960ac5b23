// The truck study's cost: the paper's grid (classes A-D x 40-100 km/h x undamped/damped = 40
// time-domain runs of 10 s, plus the spectral RMS, harmonic sum, ISO band and Wk weighting for
// each), and its parts: one 10 s simulation, one spectral RMS.
//
//   build/release/tests/bench/truck_bench
//
// Issue target: the grid under 2 s on the 2-core machine.

#include <benchmark/benchmark.h>

#include <filesystem>
#include <thread>

#include "bondgraph/causality.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/truck.hpp"
#include "linear_commands.hpp"
#include "study.hpp"

namespace {

const std::filesystem::path kStudy = BONDGRAPH_SOURCE_DIR "/models/truck/paper-study.json";

// Runs the study `c` on range(0) threads into a temporary folder.
void run_study_bench(benchmark::State& state, const bgsim::StudyConfig& c, const char* folder) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / folder;
  bgsim::StudyOptions o;
  o.output_dir = dir;
  o.jobs = static_cast<unsigned>(state.range(0));
  o.progress = false;
  for (auto _ : state) {
    benchmark::DoNotOptimize(bgsim::run_study(c, o));
  }
  std::filesystem::remove_all(dir);
}

void BM_PaperGrid(benchmark::State& state) {
  bgsim::StudyConfig c = bgsim::load_study(kStudy);
  c.random.long_t_end = 0.0;  // the paper's grid only: 10 s runs
  c.sine.enabled = false;
  c.damping_sweep_zeta1.clear();
  c.plots = false;
  run_study_bench(state, c, "bondgraph-truck-bench");
}
BENCHMARK(BM_PaperGrid)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(3);

// The main job as it is run: every case of models/truck/paper-study.json, plots included.
void BM_Study(benchmark::State& state) {
  run_study_bench(state, bgsim::load_study(kStudy), "bondgraph-truck-bench-study");
}
BENCHMARK(BM_Study)->Arg(1)->Unit(benchmark::kMillisecond)->Iterations(3);

struct Truck {
  bondgraph::Model model;
  bondgraph::EquationSystem system;
};

Truck paper_truck() {
  bondgraph::TruckSpec spec =
      bondgraph::load_truck_spec(BONDGRAPH_SOURCE_DIR "/models/truck/paper.json");
  bondgraph::SourceManager sources;
  bondgraph::Model m =
      bondgraph::parse_model(bondgraph::generate_truck_model(spec), "paper.bg", sources);
  bondgraph::DerivationOptions d;
  d.outputs = m.outputs;
  bondgraph::EquationSystem s =
      bondgraph::derive_equations(m.graph, bondgraph::assign_causality(m.graph), d);
  return {std::move(m), std::move(s)};
}

void BM_Simulate10s(benchmark::State& state) {
  const Truck t = paper_truck();
  const bondgraph::InputFunction inputs = bondgraph::signal_inputs(t.model, t.system);
  bondgraph::SimulationOptions o;
  o.t_end = 10.0;
  o.dt = 1e-3;
  long steps = 0;
  for (auto _ : state) {
    const bondgraph::SimulationResult r = bondgraph::simulate(t.system, inputs, o);
    steps = r.statistics.steps;
    benchmark::DoNotOptimize(r.columns.data());
  }
  state.counters["steps"] = static_cast<double>(steps);
}
BENCHMARK(BM_Simulate10s)->Unit(benchmark::kMillisecond);

// The study's time-domain runs, solved exactly: range(0) seconds at range(1) microseconds, the
// two outputs the study records.
void BM_SimulateExact(benchmark::State& state) {
  const Truck t = paper_truck();
  const std::optional<std::vector<bondgraph::HarmonicSignal>> inputs =
      bondgraph::harmonic_inputs(t.model, t.system);
  if (!inputs) {
    state.SkipWithError("the truck's road is not harmonic");
    return;
  }
  bondgraph::SimulationOptions o;
  o.t_end = static_cast<double>(state.range(0));
  o.dt = static_cast<double>(state.range(1)) * 1e-6;
  o.columns = {"cg.acc", "cab.acc"};
  for (auto _ : state) {
    const bondgraph::SimulationResult r = bondgraph::simulate_exact_linear(t.system, *inputs, o);
    benchmark::DoNotOptimize(r.columns.data());
  }
  state.counters["ns_per_step"] = benchmark::Counter(
      o.t_end / o.dt, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_SimulateExact)->Args({10, 1000})->Args({100, 2000})->Unit(benchmark::kMillisecond);

void BM_SpectralRms(benchmark::State& state) {
  const Truck t = paper_truck();
  bgsim::RoadCase c;
  if (state.range(0) == 1) c.band = std::pair{0.011, 2.83};
  for (auto _ : state)
    benchmark::DoNotOptimize(bgsim::random_road_rms(t.model, t.system, c).rms.data());
}
BENCHMARK(BM_SpectralRms)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
