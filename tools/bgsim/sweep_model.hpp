#pragma once
// The model layer of `bgsim sweep`: SWEEP.json read into a plan of cases and an evaluator that
// loads the .bg model with each case's overrides and computes its results (docs/sweeps.md).
//
// Here and not in libbondgraph because it parses models: the library must not depend on the
// parser (parser/ links libbondgraph, not the other way round), so the library's sweep takes the
// evaluation as a callback and this file is the callback for .bg models. A program that embeds
// both libraries can call it the same way bgsim does.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bondgraph/comfort.hpp"
#include "bondgraph/sweep.hpp"

namespace bgsim {

struct SweepConfig {
  std::string name = "sweep";
  std::filesystem::path file;        ///< the SWEEP.json read
  std::filesystem::path model_path;  ///< the model, relative to the sweep file
  std::string model_text;            ///< read once; each case parses it with its overrides
  std::uint64_t seed = 1;            ///< the sweep's seed: every sample and replicate seed
  std::vector<std::pair<std::string, std::string>> set;  ///< fixed overrides, before the axes'
  std::vector<bondgraph::SweepFactor> factors;

  struct Spectral {  ///< stationary RMS on the model's ISO 8608 road, exactly (no Monte Carlo)
    std::vector<std::string> outputs;
    bondgraph::Weighting weighting = bondgraph::Weighting::kNone;
    std::optional<std::pair<double, double>> band;  ///< [cycles/m]; default: the road's own
    bool harmonics = false;  ///< the exact sum over the road's harmonics, not the integral
  };
  std::optional<Spectral> spectral;
  /// ISO 2631-1 Wk-weighted spectral RMS (a_w) of these outputs, with the comfort reaction.
  std::vector<std::string> comfort;
  std::size_t modes = 0;  ///< the lowest `modes` modes: natural frequency and damping ratio

  struct Time {  ///< a simulation from the model's initial state
    std::vector<std::string> outputs;
    std::vector<std::string> statistics = {"rms", "peak", "min", "max"};  ///< also "mean"
    double from = 0.0;                    ///< [s] the window, both ends included
    std::optional<double> to;             ///< [s] default: t_end
    std::optional<double> t_end, dt;      ///< [s] default: the model's (after the overrides)
  };
  std::optional<Time> time;
};

/// Reads a sweep file and the model it names. Throws bondgraph::Error naming the file and the key
/// for anything wrong (unknown keys with the one meant).
SweepConfig load_sweep(const std::filesystem::path& path);

/// The evaluator of `config`'s cases, and what the table needs beside the numbers. It checks
/// the configuration against the model first (parsed with the first value of every axis): the
/// outputs, parameters and settings named, a road where one is needed; those mistakes throw
/// bondgraph::Error before any case runs, while a case's own failure (a solver failure, an
/// unstable design) is its row's error.
struct ModelEvaluator {
  bondgraph::SweepEvaluator evaluator;
  std::vector<bool> comfort_column;  ///< per column: an a_w, given a comfort label in the output
};
ModelEvaluator make_model_evaluator(const SweepConfig& config, const bondgraph::SweepPlan& plan);

}  // namespace bgsim
