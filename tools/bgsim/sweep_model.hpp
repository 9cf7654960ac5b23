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

#include <functional>
#include <map>

#include "bondgraph/comfort.hpp"
#include "bondgraph/sweep.hpp"
#include "bondgraph/truck.hpp"

namespace bgsim {

struct SweepConfig {
  std::string name = "sweep";
  std::filesystem::path file;        ///< the SWEEP.json read
  std::filesystem::path model_path;  ///< the model, relative to the sweep file
  std::string model_text;            ///< read once; each case parses it with its overrides
  /// A spec model ("spec" instead of "model"): a truck/beam spec (`bgsim beam`) whose model is
  /// generated for each case from the spec with the case's values set. Empty for a .bg model.
  std::filesystem::path spec_path;
  std::string spec_text;                     ///< the spec file's text (the checkpoint's identity)
  std::optional<bondgraph::TruckSpec> spec;  ///< as read, with the sweep's "road" applied
  /// A spec sweep's "damping" label axes: per label, the damping given (none: the spec's own).
  std::map<std::string, std::vector<std::optional<bondgraph::TruckSpec::Damping>>> damping_axes;
  /// Every file the model reads besides the sweep file (a .bg model's includes and tables; a
  /// spec): path and text, for the checkpoint's identity.
  std::vector<std::pair<std::filesystem::path, std::string>> inputs;
  std::uint64_t seed = 1;            ///< the sweep's seed: every sample and replicate seed
  std::vector<std::pair<std::string, std::string>> set;  ///< fixed overrides, before the axes'
  std::vector<bondgraph::SweepFactor> factors;

  struct Spectral {  ///< stationary RMS on the model's ISO 8608 road, exactly (no Monte Carlo)
    std::string name;  ///< "": columns OUT.spectral_rms; else OUT.spectral_rms_NAME
    std::vector<std::string> outputs;
    bondgraph::Weighting weighting = bondgraph::Weighting::kNone;
    std::optional<std::pair<double, double>> band;  ///< [cycles/m]; default: the road's own
    bool harmonics = false;  ///< the exact sum over the road's harmonics, not the integral
  };
  std::vector<Spectral> spectral;  ///< "spectral": one object, or an array of named ones
  /// ISO 2631-1 Wk-weighted spectral RMS (a_w) of these outputs, with the comfort reaction.
  std::vector<std::string> comfort;
  std::size_t modes = 0;  ///< the lowest `modes` modes: natural frequency and damping ratio

  struct Time {  ///< a simulation from the model's initial state
    std::string name;  ///< "": columns OUT.STAT; else OUT.STAT_NAME
    std::vector<std::string> outputs;
    std::vector<std::string> statistics = {"rms", "peak", "min", "max"};  ///< also "mean"
    double from = 0.0;                    ///< [s] the window, both ends included
    std::optional<double> to;             ///< [s] default: t_end
    std::optional<double> t_end, dt;      ///< [s] default: the model's (after the overrides)
  };
  std::vector<Time> time;  ///< "time": one object, or an array of named ones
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
  /// Every file the model reads besides the one the sweep names (a .bg model's includes,
  /// imports and tables, as the first case's model has them; a spec sweep's spec), with its
  /// text: for the checkpoint's identity.
  std::vector<std::pair<std::filesystem::path, std::string>> inputs;
};
/// What a caller may take of the time-domain runs beside the statistics (bgsim study's plots):
/// `wanted(case, time result)` says whether to keep the run's samples, which `take` then gets
/// (the times, and per output its values), from the thread that ran the case.
struct SeriesRequest {
  std::function<bool(const bondgraph::SweepCase&, std::size_t time_result)> wanted;
  std::function<void(const bondgraph::SweepCase&, std::size_t time_result,
                     std::vector<double>&& time, std::vector<std::vector<double>>&& values)>
      take;
};
ModelEvaluator make_model_evaluator(const SweepConfig& config, const bondgraph::SweepPlan& plan,
                                    SeriesRequest series = {});

/// The plan of `config`'s cases; throws bondgraph::Error naming the file's axes for a plan that
/// cannot be made (an empty factor, too many cases).
bondgraph::SweepPlan sweep_plan(const SweepConfig& config);

/// The spec of one case of a spec sweep: the sweep's spec with the case's values set (the
/// damping last, so that a zeta1 follows the beam the case has).
bondgraph::TruckSpec case_spec(const SweepConfig& config, const bondgraph::SweepPlan& plan,
                               const bondgraph::SweepCase& c);

}  // namespace bgsim
