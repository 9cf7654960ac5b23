#pragma once
// The truck study: the paper's sine test and random-road grid, in the time domain (SUNDIALS) and
// exactly in the frequency domain, with ISO 2631-1 comfort. See docs/truck-study.md.

#include <filesystem>
#include <string>
#include <vector>

#include "bondgraph/truck.hpp"
#include "sweep_model.hpp"

namespace bgsim {

struct StudyConfig {
  std::string name = "study";
  std::filesystem::path spec_path;  ///< the truck spec, relative to the study file
  bondgraph::TruckSpec spec;
  bondgraph::TruckSpec::Damping damped;  ///< the "with internal damping" case
  std::vector<double> damping_sweep_zeta1 = {0.01, 0.02, 0.05,
                                             0.1};  ///< spectral only, beyond the paper

  struct Sine {
    bool enabled = true;
    double amplitude = 0.01;     ///< [m]
    double frequency_hz = 50.0;  ///< [Hz]
    double speed_kmh = 60.0;     ///< [km/h] for the rear axle's delay
    double speed = 60.0 / 3.6;   ///< [m/s] speed_kmh / 3.6
    double t_end = 20.0;         ///< [s] the paper's run
    double dt = 1e-3;            ///< [s]
  } sine;

  struct Random {
    std::vector<char> classes = {'A', 'B', 'C', 'D'};
    std::vector<double> speeds_kmh = {40, 60, 80, 90, 100};                            ///< [km/h]
    std::vector<double> speeds = {40 / 3.6, 60 / 3.6, 80 / 3.6, 90 / 3.6, 100 / 3.6};  ///< [m/s]
    bondgraph::RoadSpec road;   ///< convention, length, harmonics, seed (class set per case)
    double t_end = 10.0;        ///< [s] the paper's run, from zero initial conditions
    double dt = 1e-3;           ///< [s]
    double long_t_end = 100.0;  ///< [s] a longer run; 0 skips it
    double long_settle = 10.0;  ///< [s] the start of the long run left out of its RMS
    double long_dt = 2e-3;      ///< [s]
    double wide_n_min = 0.011;  ///< [cycles/m] the ISO classification band, beyond the paper's
    double wide_n_max = 2.83;
  } random;

  /// Outputs reported (model output names); the first is the headline (the paper's CG
  /// acceleration).
  std::vector<std::string> outputs = {"cg.acc",    "pitch.acc", "cab.acc",
                                      "mode1.acc", "mode2.acc", "mode3.acc"};
  /// Outputs given an ISO 2631-1 Wk weighted RMS and comfort reaction.
  std::vector<std::string> comfort_outputs = {"cg.acc", "cab.acc"};
  bool plots = true;
  std::string plot_format = "svg";  ///< "svg", "png" or "pdf"

  /// The study's grids as sweeps (docs/sweeps.md), run as `bgsim sweep` runs a sweep file: the
  /// files the study file's "sweeps" names, or made from its inline "random", "sine",
  /// "damped" and "damping_sweep_zeta1" (study_sweeps). The report is made from their tables.
  std::filesystem::path file;      ///< the study file
  bool sweeps_from_files = false;  ///< "sweeps": the grids are the files', not the inline keys'
  SweepConfig random_sweep;
  std::optional<SweepConfig> sine_sweep;     ///< unless the sine test is disabled
  std::optional<SweepConfig> damping_sweep;  ///< unless damping_sweep_zeta1 is empty
};

/// The sweeps the inline keys of a study say (the random grid, the sine test, the damping
/// sweep), as the sweep files of docs/sweeps.md would say them.
void make_study_sweeps(StudyConfig& config, const std::filesystem::path& study_file);

/// Reads a study file. Throws bondgraph::Error naming the file and key for anything wrong.
StudyConfig load_study(const std::filesystem::path& path);

struct StudyOptions {
  std::filesystem::path output_dir;
  unsigned jobs = 0;     ///< 0: every core
  bool progress = true;  ///< a progress bar, only when stderr is a terminal
};

/// Runs the study and writes its folder atomically (built beside it, renamed into place).
/// Returns the process exit code (0, or 3 when a simulation failed, 4 when files could not be
/// written); prints a summary to stdout.
int run_study(const StudyConfig& config, const StudyOptions& options);

}  // namespace bgsim
