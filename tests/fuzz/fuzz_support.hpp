#pragma once
// What the fuzz targets share: the budgets the model targets run under, and how a target says
// it found a bug that is not a crash (a broken promise of the library).
//
// A fuzzer finds things by running many inputs a second, so no one input may cost more than a
// few milliseconds under ASan: the budgets keep expansion and derivation to the size of what an
// input of -max_len (4 kB) can write out anyway. The real limits (ParseLimits, the
// DerivationOptions defaults) are tested on their own (tests/parser/fail/loop_budget.bg, the
// instance budget's doctest).
#include <cstddef>
#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"

namespace bondgraph::fuzz {

// A 4 kB input writes out about 200 statements; loops and instances may expand it to twice that.
inline constexpr std::size_t kMaxStatements = 400;
inline constexpr std::size_t kMaxInstances = 40;
// Above these the derivation keeps only the assignment program and sparse matrices, a path of its
// own that the fuzzer then reaches with small inputs too.
inline constexpr std::size_t kSymbolicBonds = 50;  // [bonds]
inline constexpr std::size_t kDenseStates = 40;    // [states]
// An iso8608 road is built with its harmonics at parse time and sums them at every evaluation;
// the language allows 10^6 a road, half a second to parse under ASan and far more to simulate.
// beam_fuzz does not parse the model of a spec with more than kMaxHarmonics; the model targets
// parse with at most kMaxRoadHarmonics in all (ParseLimits::max_road_harmonics), room for the
// default road's 708 (ISO 8608's band over 250 m) on each of a few axles. [harmonics]
inline constexpr int kMaxHarmonics = 1000;
inline constexpr std::size_t kMaxRoadHarmonics = 4000;

// The name a model input is parsed under: a file beside the parser's failure cases, so that the
// includes and tables those name (parts/front.bg, tables/forces.csv) are found as they are there.
inline const char* const kModelFile = BONDGRAPH_FUZZ_MODEL_DIR "/fuzz.bg";

inline ParseOptions parse_options() {
  ParseOptions options;
  options.limits.max_statements = kMaxStatements;
  options.limits.max_instances = kMaxInstances;
  options.limits.max_road_harmonics = kMaxRoadHarmonics;
  return options;
}

inline DerivationOptions derivation_options(const Model& model) {
  DerivationOptions options;
  options.outputs = model.outputs;
  options.symbolic_limit = kSymbolicBonds;
  options.dense_limit = kDenseStates;
  return options;
}

// A refusal is a valid outcome, kept quiet; BONDGRAPH_FUZZ_VERBOSE=1 prints each one, to see
// why a seed or a reproducer goes no further than it does.
inline void refused(std::string_view message) {
  static const bool verbose = std::getenv("BONDGRAPH_FUZZ_VERBOSE") != nullptr;
  if (verbose) {
    std::fprintf(stderr, "refused: %.*s\n", static_cast<int>(message.size()), message.data());
  }
}

// A bug that raises no signal of its own: say what, then trap, so that libFuzzer saves the input
// as a crash with the message above its stack.
[[noreturn]] inline void bug(std::string_view what, std::string_view detail = {}) {
  std::fprintf(stderr, "fuzz target: %.*s\n%.*s\n", static_cast<int>(what.size()), what.data(),
               static_cast<int>(detail.size()), detail.data());
  __builtin_trap();
}

// The body of a target that works on derived models: the input parsed as a model with
// parse_options() and derived (a causality conflict ends the run quietly), then `work` on it;
// the library's refusals (ModelError, Error) from any of them are valid outcomes.
template <typename Work>
int on_derived_model(const std::uint8_t* data, std::size_t size, Work&& work) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  SourceManager sources;
  try {
    const Model model = parse_model(text, kModelFile, sources, parse_options());
    const CausalityResult causality = assign_causality(model.graph);
    if (causality.has_conflicts()) return 0;
    const EquationSystem system =
        derive_equations(model.graph, causality, derivation_options(model));
    work(model, system, std::string_view(text));
  } catch (const ModelError& e) {
    refused(sources.render(e.diagnostics()));
  } catch (const Error& e) {
    refused(e.what());
  }
  return 0;
}

}  // namespace bondgraph::fuzz
