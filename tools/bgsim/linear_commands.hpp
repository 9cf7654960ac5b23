#pragma once
// Pieces of the linear-analysis commands that the study reuses.

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bondgraph/analysis.hpp"
#include "bondgraph/comfort.hpp"
#include "bondgraph/parser.hpp"
#include "common.hpp"

namespace bgsim {

/// A mode's shape at the model's displacement outputs (names ending in ".disp"), phase-aligned
/// and scaled so that the largest is 1.
struct ModeShape {
  std::string output;
  double value = 0.0;
};
std::vector<ModeShape> mode_shapes(const bondgraph::EquationSystem& system,
                                   const bondgraph::Mode& mode);
/// The same for the modes of `lin`, the system's linearisation.
std::vector<ModeShape> mode_shapes(const bondgraph::EquationSystem& system,
                                   const bondgraph::LinearModel& lin, const bondgraph::Mode& mode);

/// What `bgsim rms` was asked for; unset members keep the model's own road.
struct RoadCase {
  std::optional<char> road_class;
  std::optional<bondgraph::RoadSpec::Convention> convention;
  std::optional<std::pair<double, double>> band;  ///< [cycles/m]
  bool harmonics = false;  ///< sum over the road's harmonics, not the integral
  bondgraph::Weighting weighting = bondgraph::Weighting::kNone;
};
RoadCase road_case_from(const Arguments& a);

struct RandomRoadResult {
  std::vector<double> rms;               ///< per model output
  std::vector<std::vector<double>> psd;  ///< per model output, at the requested frequencies
  bondgraph::RoadSpec road;
  double speed = 0.0;              ///< [m/s]
  std::pair<double, double> band;  ///< [cycles/m]
  bondgraph::RoadExcitation excitation;
};
/// The rows `outputs` of a linear model's output equations (C, D, G; A, B, F as they are): the
/// spectral integral refines its intervals until every output has converged, so outputs nobody
/// asked for (a rigid-body displacement, slow to converge at low frequency) would only cost time.
bondgraph::LinearModel select_outputs(const bondgraph::LinearModel& lin,
                                      const std::vector<std::size_t>& outputs);

/// The stationary RMS of every output of a linear model on its ISO 8608 road, exactly in the
/// frequency domain (the axles' delays and cross-spectra included). `linear`: the linear form to
/// use (a nonlinear model's linearisation); null: the system's own.
RandomRoadResult random_road_rms(const bondgraph::Model& model,
                                 const bondgraph::EquationSystem& system, const RoadCase& c,
                                 const std::vector<double>& psd_frequencies = {},
                                 const bondgraph::LinearModel* linear = nullptr);

/// Warns (on stderr, located at the road) when an ISO 8608 road of the model stops below an
/// oscillatory mode of `lin` that the road drives and an output sees: its harmonics end at
/// n_top cycles/m, n_top·V Hz at its speed V, so a run or a spectral RMS on it leaves that mode
/// unexcited. Names the modes (frequency, damping ratio, the outputs that see them), the road's
/// upper frequency and the setting that would reach them. `n_top`: the band's upper end in use
/// (rms --band), else the road's own. Does nothing for a model without a road; notes that it
/// could not check a model of more than 400 states or without a dense A.
void warn_road_band(const Derived& d, const bondgraph::LinearModel& lin,
                    std::optional<double> n_top = std::nullopt);
/// The same for `bgsim simulate`: with the model's own A for a linear model, else its
/// linearisation about the initial state (inputs at t = 0); a model that cannot be linearised
/// (a law that reads t, a DAE) gets a note that the band was not checked.
void warn_road_band(const Derived& d);

}  // namespace bgsim
