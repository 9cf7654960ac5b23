// libFuzzer target: a model's derived equations through what the other targets leave out, the
// exports and the linear methods. Parse, causality and derivation under the parser target's
// budgets; then every export (JSON as a string and streamed, LaTeX, C, Octave) into memory; then,
// for a linear time-invariant model of at most kMaxStates states, its modes, its frequency
// response at a few frequencies, its stationary response to a random and to a harmonic
// excitation, and, when its inputs are harmonic, the exact discretisation over a few output steps
// by the dense and by the sparse matrix exponential, which must agree. Bounded work (the caps
// below): under ASan about 30 ms for a model the size of the quarter car, 100 ms for the largest
// let through, and most mutated inputs end in the parser far sooner (100-130 executions a
// second in all). A refusal (Error, ModelError) is a valid outcome; a crash, another exception
// or a result that breaks its own promise is not.
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <cstdint>
#include <span>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "bondgraph/analysis.hpp"
#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/export.hpp"
#include "bondgraph/model_simulation.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "fuzz_support.hpp"

namespace {

using bondgraph::fuzz::bug;
using Complex = std::complex<double>;

// The linear methods are O(n³) a frequency (and the exact run's exponential O(n³) with a
// squaring per doubling of ‖A dt‖): the derivation's dense limit, so that A is there densely.
constexpr std::size_t kMaxStates = bondgraph::fuzz::kDenseStates;  // [states]
// The adaptive quadrature of random_response solves the model at 15 frequencies an interval,
// over some 10-100 intervals before it refines: only small models, a narrow band, a loose
// tolerance and few refinements. [states], [intervals]
constexpr std::size_t kMaxSpectralStates = 16;
constexpr std::size_t kMaxIntervals = 32;
// Responses asked for one input at a time (FrequencyResponse::matrix is one solve an input).
constexpr std::size_t kMaxMatrixInputs = 8;
// An exact run: output steps (past one block of 64, so that the blocks' phasors are carried
// from one to the next). It forms a particular solution per harmonic and piece of a piecewise
// input, a complex solve each (a sparse LU in the sparse method: 0.1 ms under ASan), so the
// inputs are cut to their first harmonics and switches (a road has 708: 0.2 s), and run while
// harmonics × (n + 1)² stays within a budget. [steps], [harmonics], [switches], [-]
constexpr long kExactSteps = 80;
constexpr std::size_t kHarmonicsKept = 8;  // of each input and piece
constexpr std::size_t kSwitchesKept = 4;   // of each input
constexpr std::size_t kMaxHarmonics = 32;  // in all
constexpr double kHarmonicBudget = 4.0e4;
// The exports write every expression out as a tree (JSON twice: as text and as nodes), and the C
// export derives the Jacobian: about 1 MB of JSON and 0.3 s under ASan for the planar arm of
// models/examples, whose 42 program steps expand to 470 distinct nodes in the explicit form.
// Exported only up to this size (program steps and distinct nodes of the equations and their
// explicit form: 115 for the quarter car, 205 for the slider-crank); JSON up to 32 kB is also
// made as a string and parsed. [-], [bytes]
constexpr std::size_t kMaxExportSize = 250;
constexpr std::size_t kCheckedJsonBytes = 32 * 1024;

// A choice made from the input itself (FNV-1a), so that a reproducer makes the same choices.
std::uint64_t fingerprint(std::string_view text) {
  std::uint64_t h = 14695981039346656037ULL;
  for (const char c : text) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ULL;
  }
  return h;
}

bool finite(const Complex& z) { return std::isfinite(z.real()) && std::isfinite(z.imag()); }

// c_identifier() promises a C (and Octave) identifier for any name.
void check_identifier(const std::string& name) {
  const std::string id = bondgraph::c_identifier(name);
  const auto word = [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
  };
  if (id.empty() || (id[0] >= '0' && id[0] <= '9') || !std::all_of(id.begin(), id.end(), word))
    bug("c_identifier gave no identifier", name + " -> " + id);
}

std::size_t export_size(const bondgraph::EquationSystem& system) {
  std::size_t size = system.program_size();
  const auto add = [&size](const std::vector<bondgraph::Expr>& list) {
    for (const bondgraph::Expr& e : list) size += e.node_count();
  };
  add(system.state_derivatives());
  add(system.output_values());
  if (system.has_explicit_form()) {
    add(system.explicit_state_equations());
    add(system.explicit_outputs());
  }
  return size;
}

// Every export, in memory. The JSON must parse and the streamed text be the string's, checked
// when it is short (each is a second pass over it).
void exports(const bondgraph::Model& model, const bondgraph::EquationSystem& system) {
  if (export_size(system) > kMaxExportSize) return;
  const bondgraph::UnitOf units = bondgraph::quantity_units(model, system);
  std::ostringstream streamed;
  bondgraph::export_json(system, streamed, units);
  if (streamed.view().size() <= kCheckedJsonBytes) {
    if (bondgraph::export_json(system, units) != streamed.view())
      bug("export_json streamed differs from its string");
    if (!nlohmann::json::accept(streamed.view()))
      bug("export_json is not JSON", streamed.str().substr(0, 2000));
  }
  (void)bondgraph::export_latex(system);
  const bondgraph::CExport c = bondgraph::export_c(system, "fuzz-model", "fuzz-model.h", units);
  if (c.header.empty() || c.source.empty()) bug("export_c left a file empty");
  (void)bondgraph::export_octave(system, "fuzz_rhs", units);
  for (const auto& s : system.states()) check_identifier(s.name);
  for (const auto& i : system.inputs()) check_identifier(i.name);
  for (const auto& o : system.outputs()) check_identifier(o.name);
  for (const auto& p : system.parameters()) check_identifier(p.name);
}

// Modes: finite, every eigenvalue counted once (a pair by its upper member), sorted, each
// vector finite with its largest component 1 (modal_analysis's promises).
std::vector<double> modes(const bondgraph::EquationSystem& system,
                          const bondgraph::LinearModel& lm) {
  const std::size_t n = system.states().size();
  bondgraph::ModalOptions options;
  options.state_weights = bondgraph::storage_weights(system);
  const bondgraph::ModalAnalysis analysis = bondgraph::modal_analysis(lm, options);
  std::size_t counted = analysis.zero_modes.size();
  std::vector<double> frequencies;  // [Hz] where the response is worth asking for
  for (const bondgraph::Mode& m : analysis.modes) {
    counted += m.oscillatory ? 2 : 1;
    if (!finite(m.eigenvalue) || !std::isfinite(m.natural_frequency_hz) ||
        !std::isfinite(m.damping_ratio) || !(m.natural_frequency_hz > 0.0))
      bug("a mode is not finite or has no frequency");
    if (m.oscillatory != (m.eigenvalue.imag() > 0.0)) bug("a pair is not kept by its upper member");
    if (std::abs(m.damping_ratio) > 1.0 + 1e-12) bug("a damping ratio beyond ±1");
    frequencies.push_back(m.oscillatory ? m.damped_frequency_hz : m.natural_frequency_hz);
  }
  for (const std::vector<bondgraph::Mode>* list : {&analysis.modes, &analysis.zero_modes}) {
    for (const bondgraph::Mode& m : *list) {
      if (m.dominant_state >= n) bug("a mode's dominant state is not a state");
      if (static_cast<std::size_t>(m.vector.size()) != n || !m.vector.allFinite())
        bug("a mode's vector is not finite or not over the states");
      if (std::abs(m.vector.cwiseAbs().maxCoeff() - 1.0) > 1e-9)
        bug("a mode's vector's largest component is not 1");
    }
  }
  if (counted != n) {
    bug("modal_analysis counts " + std::to_string(counted) + " eigenvalues of " +
        std::to_string(n) + " states");
  }
  if (!std::is_sorted(analysis.modes.begin(), analysis.modes.end(),
                      [](const bondgraph::Mode& a, const bondgraph::Mode& b) {
                        return a.natural_frequency_hz < b.natural_frequency_hz;
                      }))
    bug("modes are not sorted by natural frequency");
  return frequencies;
}

// H(j2πf) at a few frequencies: a finite answer or the Error of a frequency on a pole.
void frequency_response(const bondgraph::LinearModel& lm, const std::vector<double>& frequencies,
                        std::uint64_t choice) {
  const bondgraph::FrequencyResponse fr(lm);
  const auto m = static_cast<Eigen::Index>(fr.inputs());
  if (m == 0) return;
  const Eigen::Index input = static_cast<Eigen::Index>(choice % static_cast<std::uint64_t>(m));
  for (const double f : frequencies) {
    try {
      const Eigen::VectorXcd y = fr.response(f, Eigen::VectorXcd::Unit(m, input));
      if (static_cast<std::size_t>(y.size()) != fr.outputs()) bug("a response misses outputs");
      if (!y.allFinite())
        bug("a frequency response is not finite without an Error", std::to_string(f) + " Hz");
    } catch (const bondgraph::Error& e) {
      bondgraph::fuzz::refused(e.what());
    }
  }
  if (fr.inputs() <= kMaxMatrixInputs) {
    try {
      const Eigen::MatrixXcd h = fr.matrix(frequencies.back());
      if (!h.allFinite()) bug("a frequency response matrix is not finite without an Error");
    } catch (const bondgraph::Error& e) {
      bondgraph::fuzz::refused(e.what());
    }
  }
}

// The stationary response to one excitation shared by two channels (the second delayed and
// differentiated as the input says), as a spectrum and as two harmonics.
void spectral(const bondgraph::LinearModel& lm, double centre_hz, std::uint64_t choice) {
  const auto m = static_cast<std::size_t>(lm.B_sparse.cols());
  if (m == 0) return;
  std::vector<bondgraph::ExcitationChannel> channels(1);
  channels[0].input = choice % m;
  channels.push_back({(choice >> 8) % m, 0.01 * static_cast<double>((choice >> 16) % 8),
                      static_cast<int>((choice >> 24) % 3), -0.5});
  bondgraph::SpectralOptions so;
  so.f_min = centre_hz / 2.0;
  so.f_max = centre_hz * 2.0;
  so.relative_tolerance = 1e-3;
  so.max_intervals = kMaxIntervals;
  so.psd_frequencies = {0.0, 1.1 * centre_hz, so.f_max * 2.0};
  if ((choice >> 32) % 2 != 0) so.weighting_squared = [](double f) { return f * f / (1.0 + f * f); };
  const auto psd = [](double f) { return 1.0 / (1.0 + f * f); };
  try {
    const bondgraph::SpectralResult r = bondgraph::random_response(lm, channels, psd, so);
    if (r.rms.size() != static_cast<std::size_t>(lm.C_sparse.rows()))
      bug("random_response misses outputs");
    if (r.intervals > so.max_intervals) bug("random_response used more intervals than allowed");
    for (const double v : r.rms) {
      if (!(v >= 0.0) || !std::isfinite(v)) bug("an RMS is negative or not finite");
    }
    for (const std::vector<double>& row : r.psd) {
      if (row.size() != so.psd_frequencies.size()) bug("a PSD misses frequencies");
      if (row[0] != 0.0 || row[2] != 0.0) bug("a PSD outside the band is not zero");
      if (!(row[1] >= 0.0)) bug("a PSD is negative");
    }
  } catch (const bondgraph::Error& e) {
    bondgraph::fuzz::refused(e.what());
  }
  try {
    const std::vector<double> rms = bondgraph::harmonic_response_rms(
        lm, channels, {centre_hz, 3.0 * centre_hz}, {1.0, 0.25}, so.weighting_squared);
    for (const double v : rms) {
      if (!(v >= 0.0)) bug("a harmonic RMS is negative or not a number");
    }
  } catch (const bondgraph::Error& e) {
    bondgraph::fuzz::refused(e.what());
  }
}

// An input cut to its first harmonics and switches, still a signal simulate_exact_linear takes;
// the harmonics it keeps.
std::size_t cut(bondgraph::HarmonicSignal& s) {
  const std::size_t kept = std::min(s.omega.size(), kHarmonicsKept);
  s.omega.resize(kept);
  s.phasor.resize(std::min(s.phasor.size(), kept));
  const std::size_t pieces = std::min(s.switch_times.size(), kSwitchesKept);
  s.switch_times.resize(pieces);
  s.after.resize(std::min(s.after.size(), pieces));
  std::size_t count = kept;
  for (bondgraph::HarmonicSignal& piece : s.after) count += cut(piece);
  return count;
}

void check_run(const bondgraph::SimulationResult& r, std::uint64_t rows,
               bondgraph::ExactMethod method) {
  if (!r.ok) bug("an exact run failed without an Error", r.message);
  if (r.statistics.exact_method != method) bug("an exact run says it ran another method");
  if (r.statistics.steps != static_cast<long>(rows) - 1) bug("an exact run's steps are miscounted");
  if (r.columns.size() != r.names.size()) bug("result columns and names differ in number");
  if (r.time.size() != rows) bug("an exact run has rows missing");
  if (!std::is_sorted(r.time.begin(), r.time.end())) bug("the output times go backwards");
  for (const std::vector<double>& column : r.columns) {
    if (column.size() != rows) bug("a result column is not as long as the times");
  }
}

// The exact run on the model's harmonic inputs, dense and sparse: each a complete result, and
// the two the same to rounding (the sparse one drops entries below 2⁻⁶⁰ of the largest).
void exact(const bondgraph::Model& model, const bondgraph::EquationSystem& system,
           const bondgraph::LinearModel& lm) {
  bondgraph::ExactRun run = bondgraph::choose_exact_run(model, system, false, true);
  if (!run.inputs) {
    if (run.refused.empty()) bug("an exact run asked for is refused without a reason");
    return;
  }
  const std::size_t n = system.states().size();
  std::size_t harmonics = 0;
  for (bondgraph::HarmonicSignal& s : *run.inputs) harmonics += cut(s);
  const double size = static_cast<double>(n + 1);
  if (harmonics > kMaxHarmonics || static_cast<double>(harmonics) * size * size > kHarmonicBudget)
    return;

  bondgraph::SimulationOptions o;
  o.dt = model.simulation.dt;
  o.t_end = std::min(model.simulation.t_end, o.dt * kExactSteps);
  o.max_output_rows = kExactSteps + 1;
  o.x0 = bondgraph::initial_state(model, system);
  for (const std::string& name : bondgraph::result_names(system)) {
    if (std::find(lm.nonlinear_outputs.begin(), lm.nonlinear_outputs.end(), name) ==
        lm.nonlinear_outputs.end())
      o.columns.push_back(name);
  }
  if (o.columns.empty()) return;  // empty would ask for every column, the nonlinear ones too
  const std::uint64_t rows = bondgraph::output_rows(o);  // Error for a grid it cannot run
  if (bondgraph::exact_method_for(system, o) != bondgraph::ExactMethod::kDense)
    bug("exact_method_for is not dense below kMostDenseExactStates");

  o.exact_method = bondgraph::ExactMethod::kDense;
  const bondgraph::SimulationResult dense = bondgraph::simulate_exact_linear(system, *run.inputs, o);
  check_run(dense, rows, bondgraph::ExactMethod::kDense);

  // The sparse run streamed, asked whether to stop at every block, its rows set beside the dense.
  o.exact_method = bondgraph::ExactMethod::kSparse;
  std::vector<std::vector<double>> streamed;
  std::vector<double> times;
  o.sink = [&](double t, std::span<const double> values) {
    times.push_back(t);
    streamed.emplace_back(values.begin(), values.end());
  };
  long progressed = 0;
  o.progress = [&progressed](double) { ++progressed; };
  o.stop = [] { return false; };
  const bondgraph::SimulationResult sparse =
      bondgraph::simulate_exact_linear(system, *run.inputs, o);
  if (!sparse.ok) bug("a sparse exact run failed without an Error", sparse.message);
  if (sparse.statistics.exact_method != bondgraph::ExactMethod::kSparse)
    bug("a sparse exact run says it ran another method");
  if (!sparse.time.empty() || !sparse.columns.empty()) bug("a run with a sink kept its rows");
  if (times.size() != rows || progressed != static_cast<long>(rows) - 1)
    bug("a sparse exact run streamed a row count of its own");
  if (sparse.names != dense.names) bug("dense and sparse runs record other columns");

  // Compared where the numbers are finite and far from overflow (an unstable mode may grow past
  // it), column by column against the column's own size and, for a column near zero, the run's
  // largest value (states in other units).
  double largest = 0.0;
  std::vector<double> column_scale(dense.names.size(), 0.0);
  for (std::size_t c = 0; c < dense.columns.size(); ++c) {
    for (const double v : dense.columns[c]) {
      if (!std::isfinite(v)) return;
      column_scale[c] = std::max(column_scale[c], std::abs(v));
    }
    largest = std::max(largest, column_scale[c]);
  }
  if (largest > 1e100) return;
  const double tolerance = 1e-6 + 1e3 * sparse.statistics.exact_dropped;
  for (std::size_t k = 0; k < rows; ++k) {
    if (times[k] != dense.time[k]) bug("dense and sparse runs at other times");
    for (std::size_t c = 0; c < dense.columns.size(); ++c) {
      const double a = dense.columns[c][k], b = streamed[k][c];
      const double scale = std::max(column_scale[c], 1e-6 * largest);
      if (!(std::abs(a - b) <= tolerance * scale)) {
        bug("dense and sparse exact runs differ",
            dense.names[c] + " at t = " + std::to_string(dense.time[k]) + ": " +
                std::to_string(a) + " against " + std::to_string(b));
      }
    }
  }
}

// The linear methods, each on its own: one's refusal does not keep the others from running.
void linear(const bondgraph::Model& model, const bondgraph::EquationSystem& system,
            std::uint64_t choice) {
  const bondgraph::LinearModel& lm = system.linear();
  std::vector<double> frequencies = {0.0, 1.0};
  try {
    const std::vector<double> found = modes(system, lm);
    for (std::size_t i = 0; i < found.size() && i < 3; ++i) frequencies.push_back(found[i]);
  } catch (const bondgraph::Error& e) {
    bondgraph::fuzz::refused(e.what());
  }
  try {
    frequency_response(lm, frequencies, choice);
    if (system.states().size() <= kMaxSpectralStates) {
      const double centre = frequencies.back() > 0.0 ? frequencies.back() : 1.0;
      spectral(lm, centre, choice);
    }
  } catch (const bondgraph::Error& e) {
    bondgraph::fuzz::refused(e.what());
  }
  try {
    exact(model, system, lm);
  } catch (const bondgraph::Error& e) {
    bondgraph::fuzz::refused(e.what());
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return bondgraph::fuzz::on_derived_model(data, size, [](const bondgraph::Model& model,
                                                          const bondgraph::EquationSystem& system,
                                                          std::string_view text) {
    try {
      exports(model, system);
    } catch (const bondgraph::Error& e) {
      bondgraph::fuzz::refused(e.what());
    }
    if (system.is_linear() && !system.is_dae() && system.states().size() <= kMaxStates)
      linear(model, system, fingerprint(text));
  });
}
