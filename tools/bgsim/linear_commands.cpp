// bgsim modes, response, rms: linear analysis of a model's A, B, C, D.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <numbers>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include "bondgraph/analysis.hpp"
#include "bondgraph/comfort.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/linearize.hpp"
#include "bondgraph/road.hpp"
#include "bondgraph/suggest.hpp"
#include "common.hpp"
#include "linear_commands.hpp"
#include "plot.hpp"

namespace bgsim {

namespace {

std::string g(double x, int digits = 6);

// A model's linear form: its own A, B, C, D when it is linear; otherwise its linearisation about
// an operating point, `--at NAME=VALUE,...` (states by state or element name, units allowed) over
// the initial state, with the inputs at t = 0. The point is said on stderr and kept for JSON.
struct LinearDerived {
  Derived d;
  bondgraph::LinearModel lin;
  nlohmann::ordered_json point;  // null for a linear model
};

// The point a nonlinear model is linearised about by default: its initial state (the model's
// init statements), its inputs at t = 0.
bondgraph::OperatingPoint start_point(const Derived& d) {
  const bondgraph::EquationSystem& s = d.system;
  const std::vector<double> initial = bondgraph::initial_state(d.model, s);
  bondgraph::OperatingPoint point;
  point.x =
      Eigen::Map<const Eigen::VectorXd>(initial.data(), static_cast<Eigen::Index>(initial.size()));
  point.u = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(s.inputs().size()));
  if (!s.inputs().empty()) {
    const bondgraph::InputFunction inputs = bondgraph::signal_inputs(d.model, s);
    inputs(0.0, {point.u.data(), static_cast<std::size_t>(point.u.size())});
  }
  return point;
}

std::optional<LinearDerived> derive_linear(const Arguments& a, const char* command) {
  if (a.positional.size() != 1)
    throw UsageError{std::string(command) + ": expected exactly one MODEL file"};
  Options o;
  o.positional = a.positional;
  o.parse = a.parse;
  auto d = derive(o);
  if (!d) return std::nullopt;
  const bondgraph::EquationSystem& s = d->system;
  if (s.is_linear()) {
    if (a.value("at")) {
      std::cerr << "note: " << a.positional[0]
                << " is linear with constant coefficients; --at changes nothing\n";
    }
    bondgraph::LinearModel lin = s.linear();
    return LinearDerived{std::move(*d), std::move(lin), nullptr};
  }
  bondgraph::OperatingPoint point = start_point(*d);
  std::vector<std::string> states;
  for (const auto& st : s.states()) states.push_back(st.name);
  std::vector<bool> given(states.size(), false);
  if (const auto at = a.value("at")) {
    for (const std::string& item : split_list(*at)) {
      const auto eq = item.find('=');
      if (eq == std::string::npos || eq == 0)
        throw UsageError{"--at takes NAME=VALUE[,NAME=VALUE...], got '" + item + "'"};
      std::string name = item.substr(0, eq);
      name.erase(std::remove(name.begin(), name.end(), ' '), name.end());
      auto it = std::find(states.begin(), states.end(), name);
      if (it == states.end()) it = std::find(states.begin(), states.end(), "p_" + name);
      if (it == states.end()) it = std::find(states.begin(), states.end(), "q_" + name);
      if (it == states.end()) {
        std::string msg = "--at: no state is called '" + name + "'";
        // Against the state names, and against the elements they belong to (p_X, q_X: X).
        auto m = bondgraph::closest_match(name, states);
        if (!m) {
          std::vector<std::string> elements;
          for (const auto& n : states) elements.push_back(n.size() > 2 ? n.substr(2) : n);
          if (auto e = bondgraph::closest_match(name, elements))
            m = states[static_cast<std::size_t>(
                std::find(elements.begin(), elements.end(), *e) - elements.begin())];
        }
        if (m) msg += "; did you mean '" + *m + "'?";
        std::string all;
        for (const auto& n : states) all += (all.empty() ? "" : ", ") + n;
        throw UsageError{msg + " (states: " + all + ")"};
      }
      const auto k = static_cast<std::size_t>(it - states.begin());
      if (given[k]) throw UsageError{"--at gives " + states[k] + " twice"};
      point.x[static_cast<Eigen::Index>(k)] = parse_quantity(item.substr(eq + 1), "--at " + name);
      given[k] = true;
    }
  }
  Eigen::VectorXd rate;
  bondgraph::LinearModel lin = bondgraph::linearize(s, point, &rate);
  nlohmann::ordered_json j;
  std::string text;
  for (std::size_t k = 0; k < states.size(); ++k) {
    const double v = point.x[static_cast<Eigen::Index>(k)];
    j["states"][states[k]] = v;
    text += (text.empty() ? "" : ", ") + states[k] + " = " + g(v, 10);
  }
  std::string inputs_text;
  for (std::size_t k = 0; k < s.inputs().size(); ++k) {
    const double v = point.u[static_cast<Eigen::Index>(k)];
    j["inputs"][s.inputs()[k].name] = v;
    inputs_text += (inputs_text.empty() ? "" : ", ") + s.inputs()[k].name + " = " + g(v, 10);
  }
  const bool any_given = std::find(given.begin(), given.end(), true) != given.end();
  j["source"] = any_given ? "--at over the initial state" : "the initial state";
  // An equilibrium up to rounding: each rate small beside the terms that make it up (to first
  // order, the magnitudes of A x and B u in its row).
  const Eigen::VectorXd scale =
      (lin.A.cwiseAbs() * point.x.cwiseAbs() + lin.B.cwiseAbs() * point.u.cwiseAbs()).eval();
  double largest = 0.0;
  Eigen::Index worst = 0;
  for (Eigen::Index i = 0; i < rate.size(); ++i) {
    if (std::abs(rate[i]) <= 1e-9 * scale[i]) continue;
    if (std::abs(rate[i]) > largest) {
      largest = std::abs(rate[i]);
      worst = i;
    }
  }
  j["equilibrium"] = largest == 0.0;
  j["largest_rate"] = largest;
  std::cerr << "note: " << a.positional[0]
            << " is nonlinear; linearised about the operating point ("
            << (any_given ? "--at over the initial state" : "the initial state; --at to change it")
            << "): " << text;
  if (!inputs_text.empty()) std::cerr << "; inputs at t = 0: " << inputs_text;
  std::cerr << "\n";
  if (largest != 0.0) {
    std::cerr << "note: the point is not an equilibrium: d"
              << states[static_cast<std::size_t>(worst)] << "/dt = " << g(rate[worst])
              << " there\n";
  }
  return LinearDerived{std::move(*d), std::move(lin), std::move(j)};
}

// The poles of `lin` in the right half-plane, as text ("" when none); for models up to 400
// states (an eigen-solve above that costs more than the analysis). `checked` says whether it ran.
std::string unstable_poles(const bondgraph::LinearModel& lin, bool& checked) {
  checked = lin.A.rows() == lin.A_sparse.rows() && lin.A.rows() <= 400;
  if (!checked || lin.A.rows() == 0) return {};
  const bondgraph::ModalAnalysis m = bondgraph::modal_analysis(lin);
  std::string out;
  for (const bondgraph::Mode& mode : m.modes) {
    const double re = mode.eigenvalue.real();
    if (re > 1e-9 * std::max(1.0, std::abs(mode.eigenvalue))) {
      out += (out.empty() ? "" : ", ") + g(re) +
             (mode.eigenvalue.imag() != 0.0 ? " ± " + g(mode.eigenvalue.imag()) + "i" : "");
    }
  }
  return out;
}

// The SI unit of a model quantity (an output, an input) as far as its units say; "" otherwise.
std::string unit_of(const bondgraph::Model& model, const std::string& name) {
  const auto d = bondgraph::quantity_dimension(model, name);
  return d ? d->to_string() : std::string();
}
// The unit of a response from `input` to `output`: theirs divided; "" when either is open. A
// source's input has the unit of the signal it reads.
std::string ratio_unit(const bondgraph::Model& model, const std::string& output,
                       const bondgraph::InputVariable& input) {
  const auto o = bondgraph::quantity_dimension(model, output);
  auto i = bondgraph::quantity_dimension(model, input.name);
  if (!i && input.signal.is_symbol()) i = bondgraph::quantity_dimension(model, input.signal.name());
  return o && i ? (*o / *i).to_string() : std::string();
}

// Σ_j |a_j b_j| against |Σ_j a_j b_j|: whether a product is zero by cancellation (a mode shape
// with a node at an output point, a mode the inputs cannot reach) rather than small. Relative,
// so that the states' mixed units do not matter.
bool not_cancelled(const Eigen::VectorXcd& a, const Eigen::VectorXcd& b) {
  const double whole = (a.cwiseAbs().array() * b.cwiseAbs().array()).sum();
  return whole > 0.0 && std::abs((a.array() * b.array()).sum()) > 1e-9 * whole;
}

std::size_t find_name(const std::vector<std::string>& names, const std::string& name,
                      const char* what) {
  const auto it = std::find(names.begin(), names.end(), name);
  if (it != names.end()) return static_cast<std::size_t>(it - names.begin());
  std::string msg = std::string("error: no ") + what + " named '" + name + "'";
  if (auto m = bondgraph::closest_match(name, names)) msg += "; did you mean '" + *m + "'?";
  std::string all;
  for (const auto& n : names) all += (all.empty() ? "" : ", ") + n;
  throw bondgraph::Error(msg + " (" + what + "s: " + all + ")");
}

std::vector<std::string> output_names(const bondgraph::EquationSystem& s) {
  std::vector<std::string> names;
  for (const auto& o : s.outputs()) names.push_back(o.name);
  return names;
}

std::vector<std::string> input_names(const bondgraph::EquationSystem& s) {
  std::vector<std::string> names;
  for (const auto& i : s.inputs()) names.push_back(i.name);
  return names;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string g(double x, int digits) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*g", digits, x);
  return buf;
}

}  // namespace

std::vector<ModeShape> mode_shapes(const bondgraph::EquationSystem& system,
                                   const bondgraph::Mode& mode) {
  return mode_shapes(system, system.linear(), mode);
}

std::vector<ModeShape> mode_shapes(const bondgraph::EquationSystem& system,
                                   const bondgraph::LinearModel& lin, const bondgraph::Mode& mode) {
  std::vector<ModeShape> shape;
  const Eigen::VectorXcd y = lin.C_sparse.cast<std::complex<double>>() * mode.vector;
  double largest = 0.0;
  std::complex<double> reference = 1.0;
  for (std::size_t k = 0; k < system.outputs().size(); ++k) {
    if (!ends_with(system.outputs()[k].name, ".disp")) continue;
    const auto v = y(static_cast<Eigen::Index>(k));
    if (std::abs(v) > largest) {
      largest = std::abs(v);
      reference = v;
    }
  }
  for (std::size_t k = 0; k < system.outputs().size(); ++k) {
    if (!ends_with(system.outputs()[k].name, ".disp")) continue;
    const auto v = y(static_cast<Eigen::Index>(k));
    // Phase-aligned to the largest point and scaled to it: a real shape for a lightly damped mode.
    shape.push_back({system.outputs()[k].name, largest > 0.0 ? (v / reference).real() : 0.0});
  }
  return shape;
}

int modes_command(const std::vector<std::string>& args) {
  const Arguments a = parse_command_line("modes", args);
  const auto ld = derive_linear(a, "modes");
  if (!ld) return 1;
  const Derived* d = &ld->d;
  const bondgraph::EquationSystem& s = d->system;
  bondgraph::ModalOptions mo;
  if (s.is_linear()) {
    mo.state_weights = bondgraph::storage_weights(s);  // dominance by energy, not by raw units
  } else {
    // By energy at the operating point where the stored energy is defined there.
    try {
      mo.state_weights = bondgraph::storage_weights(s);
      if (!mo.state_weights.allFinite() || (mo.state_weights.array() <= 0.0).any())
        mo.state_weights = {};
    } catch (const bondgraph::Error&) {
      mo.state_weights = {};
    }
  }
  const bondgraph::ModalAnalysis m = bondgraph::modal_analysis(ld->lin, mo);
  if (a.flag("json")) {
    nlohmann::ordered_json j;
    j["model"] = a.positional[0];
    j["states"] = s.states().size();
    if (!ld->point.is_null()) j["operating_point"] = ld->point;
    j["modes"] = nlohmann::ordered_json::array();
    for (const auto& mode : m.modes) {
      nlohmann::ordered_json e;
      e["frequency_hz"] = mode.natural_frequency_hz;
      e["damped_frequency_hz"] = mode.damped_frequency_hz;
      e["damping_ratio"] = mode.damping_ratio;
      e["oscillatory"] = mode.oscillatory;
      e["eigenvalue"] = {mode.eigenvalue.real(), mode.eigenvalue.imag()};
      e["dominant_state"] = s.states()[mode.dominant_state].name;
      const auto shape = mode_shapes(s, ld->lin, mode);
      if (!shape.empty()) {
        nlohmann::ordered_json sh;
        for (const auto& p : shape) sh[p.output] = p.value;
        e["shape"] = sh;
      }
      j["modes"].push_back(e);
    }
    j["zero_modes"] = nlohmann::ordered_json::array();
    for (const auto& mode : m.zero_modes)
      j["zero_modes"].push_back({{"dominant_state", s.states()[mode.dominant_state].name}});
    return emit(j.dump(2) + "\n", a.value("output-file"));
  }
  std::string out = a.positional[0] + ": " + std::to_string(s.states().size()) + " states, " +
                    std::to_string(m.modes.size()) + " modes, " +
                    std::to_string(m.zero_modes.size()) + " zero eigenvalues\n";
  char line[256];
  std::snprintf(line, sizeof line, "%4s %14s %14s %12s  %s\n", "#", "f_n [Hz]", "f_d [Hz]", "zeta",
                "dominant state");
  out += line;
  for (std::size_t i = 0; i < m.modes.size(); ++i) {
    const auto& mode = m.modes[i];
    std::snprintf(line, sizeof line, "%4zu %14.6g %14s %12.6g  %s\n", i + 1,
                  mode.natural_frequency_hz,
                  mode.oscillatory ? g(mode.damped_frequency_hz).c_str() : "(real)",
                  mode.damping_ratio, s.states()[mode.dominant_state].name.c_str());
    out += line;
  }
  if (!m.zero_modes.empty()) {
    out += "zero eigenvalues (rigid-body motion or pure integrators):";
    for (const auto& mode : m.zero_modes) out += " " + s.states()[mode.dominant_state].name;
    out += "\n";
  }
  bool header = false;
  for (std::size_t i = 0; i < m.modes.size(); ++i) {
    if (!m.modes[i].oscillatory) continue;
    const auto shape = mode_shapes(s, ld->lin, m.modes[i]);
    if (shape.empty()) break;
    if (!header) {
      out += "mode shapes at the displacement outputs (largest = 1):\n    #";
      for (const auto& p : shape) {
        std::snprintf(line, sizeof line, " %12s", p.output.c_str());
        out += line;
      }
      out += "\n";
      header = true;
    }
    std::snprintf(line, sizeof line, "%5zu", i + 1);
    out += line;
    for (const auto& p : shape) {
      std::snprintf(line, sizeof line, " %12.4f", p.value);
      out += line;
    }
    out += "\n";
  }
  return emit(out, a.value("output-file"));
}

int response_command(const std::vector<std::string>& args) {
  Arguments a = parse_command_line("response", args);
  if (const auto v = a.value("speed"); v && a.positional.size() == 1 &&
                                       !apply_speed_option(a.positional[0], *v, a.parse))
    return 1;
  const auto ld = derive_linear(a, "response");
  if (!ld) return 1;
  const Derived* d = &ld->d;
  const bondgraph::EquationSystem& s = d->system;
  const std::size_t input = find_name(input_names(s), *a.value("input"), "input");
  std::vector<std::size_t> outputs;
  for (const auto& name : split_list(*a.value("output")))
    outputs.push_back(find_name(output_names(s), name, "output"));
  const double f_min = *a.number("f-min");  // the defaults are the declarations' (cli.cpp)
  const double f_max = *a.number("f-max");
  const double points_value = *a.number("points");
  if (!(f_min > 0.0) || !(f_max > f_min)) throw UsageError{"response needs 0 < --f-min < --f-max"};
  if (!(points_value >= 2 && points_value <= 1e6)) throw UsageError{"--points must be 2 to 10^6"};
  const auto points = static_cast<std::size_t>(points_value);
  bool checked = false;
  if (const std::string poles = unstable_poles(ld->lin, checked); !poles.empty()) {
    std::cerr << "warning: " << a.positional[0] << " is unstable (poles " << poles
              << " 1/s): its frequency response describes no steady state that a test would "
                 "measure\n";
  }
  warn_road_band(*d, ld->lin);
  const bondgraph::FrequencyResponse fr(ld->lin);
  const Eigen::VectorXcd unit = Eigen::VectorXcd::Unit(static_cast<Eigen::Index>(fr.inputs()),
                                                       static_cast<Eigen::Index>(input));
  std::vector<double> f(points);
  std::vector<std::vector<double>> magnitude(outputs.size(), std::vector<double>(points));
  std::vector<std::vector<double>> phase(outputs.size(), std::vector<double>(points));
  for (std::size_t k = 0; k < points; ++k) {
    f[k] =
        f_min * std::pow(f_max / f_min, static_cast<double>(k) / static_cast<double>(points - 1));
    const Eigen::VectorXcd y = fr.response(f[k], unit);
    for (std::size_t j = 0; j < outputs.size(); ++j) {
      const auto h = y(static_cast<Eigen::Index>(outputs[j]));
      magnitude[j][k] = std::abs(h);
      phase[j][k] = std::arg(h) * 180.0 / std::numbers::pi;
    }
  }
  // Unwrap the phase so that the Bode plot is continuous.
  for (auto& p : phase) {
    for (std::size_t k = 1; k < p.size(); ++k) {
      while (p[k] - p[k - 1] > 180.0) p[k] -= 360.0;
      while (p[k] - p[k - 1] < -180.0) p[k] += 360.0;
    }
  }
  const std::string input_name = s.inputs()[input].name;
  std::vector<std::string> units;  // of each magnitude: the output's over the input's
  for (std::size_t idx : outputs)
    units.push_back(ratio_unit(d->model, s.outputs()[idx].name, s.inputs()[input]));
  const bool one_unit =
      !units.empty() && std::all_of(units.begin(), units.end(),
                                    [&](const std::string& u) { return u == units.front(); });
  if (const auto plot_file = a.value("plot")) {
    Figure fig;
    fig.title = "Frequency response from " + input_name;
    Panel mag{"magnitude", "frequency [Hz]",
              one_unit && !units.front().empty() ? "|H| [" + units.front() + "]" : "|H|",
              true, true, {}};
    Panel ph{"phase", "frequency [Hz]", "phase [deg]", true, false, {}};
    for (std::size_t j = 0; j < outputs.size(); ++j) {
      mag.series.push_back({s.outputs()[outputs[j]].name, f, magnitude[j]});
      ph.series.push_back({s.outputs()[outputs[j]].name, f, phase[j]});
    }
    fig.panels = {mag, ph};
    if (const int rc = plot_or_report(fig, *plot_file); rc != 0) return rc;
  }
  std::string out;
  if (a.flag("json")) {
    nlohmann::ordered_json j;
    j["input"] = input_name;
    if (!ld->point.is_null()) j["operating_point"] = ld->point;
    j["frequency_hz"] = f;
    for (std::size_t k = 0; k < outputs.size(); ++k) {
      j["outputs"][s.outputs()[outputs[k]].name] = {
          {"magnitude", magnitude[k]}, {"magnitude_unit", units[k]}, {"phase_deg", phase[k]}};
    }
    out = j.dump(1) + "\n";
  } else {
    out = "frequency_hz";
    for (std::size_t idx : outputs)
      out += "," + s.outputs()[idx].name + ".magnitude," + s.outputs()[idx].name + ".phase_deg";
    out += "\n# units: Hz";  // a comment line to CSV readers, as simulate's
    for (const std::string& u : units) out += "," + u + ",deg";
    out += "\n";
    for (std::size_t k = 0; k < points; ++k) {
      out += g(f[k], 10);
      for (std::size_t j = 0; j < outputs.size(); ++j) {
        out.append(",").append(g(magnitude[j][k], 10)).append(",").append(g(phase[j][k], 8));
      }
      out += "\n";
    }
  }
  return emit(out, a.value("output-file"));
}

RoadCase road_case_from(const Arguments& a) {
  RoadCase c;
  if (const auto road = a.value("road"); road && *road != "iso8608") {
    throw UsageError{"--road: only 'iso8608' is implemented, got '" + *road + "'"};
  }
  if (const auto cls = a.value("class")) {
    if (cls->size() != 1 || (*cls)[0] < 'A' || (*cls)[0] > 'H')
      throw UsageError{"--class must be a letter A to H"};
    c.road_class = (*cls)[0];
  }
  if (const auto conv = a.value("convention")) {
    if (*conv != "paper" && *conv != "mean") throw UsageError{"--convention is 'paper' or 'mean'"};
    c.convention = *conv == "paper" ? bondgraph::RoadSpec::Convention::kPaper
                                    : bondgraph::RoadSpec::Convention::kMean;
  }
  if (const auto band = a.value("band")) {
    const auto parts = split_list(*band);
    if (parts.size() != 2) throw UsageError{"--band needs n_min,n_max in cycles/m"};
    // Each a number in cycles/m, or with the unit written: 0.011 [1/m].
    auto wavenumber = [](const std::string& text) {
      const Quantity q = read_quantity(text, "--band");
      if (q.unit && !(*q.unit == bondgraph::Dimension::of(0, -1, 0)))
        throw UsageError{"--band: '" + text + "' is in " + q.unit->to_string() + ", not 1/m"};
      return q.value;
    };
    const double lo = wavenumber(parts[0]);
    const double hi = wavenumber(parts[1]);
    if (!(lo >= 0.0) || !(hi > lo)) throw UsageError{"--band needs 0 <= n_min < n_max [cycles/m]"};
    c.band = {lo, hi};
  }
  if (const auto method = a.value("method")) {
    if (*method != "integral" && *method != "harmonics")
      throw UsageError{"--method is 'integral' or 'harmonics'"};
    c.harmonics = *method == "harmonics";
  }
  if (const auto w = a.value("weighting")) c.weighting = bondgraph::parse_weighting(*w);
  return c;
}

bondgraph::LinearModel select_outputs(const bondgraph::LinearModel& lin,
                                      const std::vector<std::size_t>& outputs) {
  bondgraph::LinearModel out;
  out.A = lin.A;
  out.B = lin.B;
  out.F = lin.F;
  out.A_sparse = lin.A_sparse;
  out.B_sparse = lin.B_sparse;
  out.F_sparse = lin.F_sparse;
  const auto k = static_cast<Eigen::Index>(outputs.size());
  Eigen::SparseMatrix<double, Eigen::RowMajor> pick(k, lin.C_sparse.rows());
  for (Eigen::Index i = 0; i < k; ++i) pick.insert(i, static_cast<Eigen::Index>(outputs[static_cast<std::size_t>(i)])) = 1.0;
  out.C_sparse = pick * lin.C_sparse;
  out.D_sparse = pick * lin.D_sparse;
  out.G_sparse = pick * lin.G_sparse;
  auto rows = [&](const Eigen::MatrixXd& m) {
    if (m.size() == 0) return Eigen::MatrixXd();
    Eigen::MatrixXd r(k, m.cols());
    for (Eigen::Index i = 0; i < k; ++i) r.row(i) = m.row(static_cast<Eigen::Index>(outputs[static_cast<std::size_t>(i)]));
    return r;
  };
  out.C = rows(lin.C);
  out.D = rows(lin.D);
  out.G = rows(lin.G);
  return out;
}

RandomRoadResult random_road_rms(const bondgraph::Model& model,
                                 const bondgraph::EquationSystem& system, const RoadCase& c,
                                 const std::vector<double>& psd_frequencies,
                                 const bondgraph::LinearModel* linear) {
  const bondgraph::RoadExcitation ex = bondgraph::road_excitation(model, system);
  bondgraph::RoadSpec spec = ex.road->road;
  if (c.road_class) spec.road_class = *c.road_class;
  if (c.convention) spec.convention = *c.convention;
  const double speed = ex.road->speed;  // the caller set `speed` through the model's parameter
  RandomRoadResult r;
  r.road = spec;
  r.speed = speed;
  r.excitation = ex;
  // The band: the caller's, else the one the model's harmonic road realises, [1/L, N/L] within
  // its own n_min/n_max.
  double n_lo = 1.0 / spec.length_m;
  double n_hi = bondgraph::road_harmonics(spec) / spec.length_m;
  if (spec.n_min > 0.0) n_lo = std::max(n_lo, spec.n_min);
  if (spec.n_max > 0.0) n_hi = std::min(n_hi, spec.n_max);
  if (c.band) {
    n_lo = c.band->first;
    n_hi = c.band->second;
  }
  r.band = {n_lo, n_hi};
  std::function<double(double)> weighting;
  if (c.weighting != bondgraph::Weighting::kNone) {
    const auto w = c.weighting;
    weighting = [w](double f) { return std::norm(bondgraph::weighting_response(w, f)); };
  }
  const bondgraph::LinearModel& lin = linear != nullptr ? *linear : system.linear();
  if (c.harmonics) {
    spec.n_min = n_lo;
    spec.n_max = n_hi;
    const bondgraph::RoadProfile profile(spec);
    std::vector<double> f;
    for (double n : profile.frequencies()) f.push_back(n * speed);
    r.rms = bondgraph::harmonic_response_rms(lin, ex.channels, f, profile.amplitudes(), weighting);
  } else {
    // Temporal PSD at speed V: G(f) = Gd(f/V) / V, with the road's own Gd(n).
    const bondgraph::RoadProfile road(spec);
    auto psd = [&road, speed](double f) { return f > 0.0 ? road.psd(f / speed) / speed : 0.0; };
    bondgraph::SpectralOptions so;
    so.f_min = n_lo * speed;
    so.f_max = n_hi * speed;
    so.weighting_squared = weighting;
    so.psd_frequencies = psd_frequencies;
    const bondgraph::SpectralResult sr = bondgraph::random_response(lin, ex.channels, psd, so);
    r.rms = sr.rms;
    r.psd = sr.psd;
  }
  return r;
}

void warn_road_band(const Derived& d, const bondgraph::LinearModel& lin,
                    std::optional<double> n_top) {
  std::vector<const bondgraph::Signal*> roads;
  for (const bondgraph::Signal& s : d.model.signals)
    if (s.kind == bondgraph::Signal::Kind::kRoad) roads.push_back(&s);
  if (roads.empty()) return;
  const bondgraph::EquationSystem& system = d.system;
  const auto n = lin.A.rows();
  if (n == 0) return;
  if (n > 400 || n != lin.A_sparse.rows()) {
    std::cerr << "note: the road's band was not checked against the model's modes ("
              << lin.A_sparse.rows() << " states; the check takes up to 400)\n";
    return;
  }
  const Eigen::EigenSolver<Eigen::MatrixXd> es(lin.A);
  if (es.info() != Eigen::Success) return;
  const Eigen::MatrixXcd v = es.eigenvectors();
  const Eigen::PartialPivLU<Eigen::MatrixXcd> lu(v);
  // The left eigenvectors, rows of V⁻¹; a defective A (V singular) skips the excitation test.
  const Eigen::MatrixXcd w = lu.inverse();
  const bool left = w.allFinite() && (w * v - Eigen::MatrixXcd::Identity(n, n)).norm() < 1e-6;
  // The outputs' rows; a model without outputs shows its states.
  std::vector<std::string> names;
  Eigen::MatrixXd c;
  if (lin.C.rows() > 0 && !system.outputs().empty()) {
    c = lin.C;
    for (const auto& o : system.outputs()) names.push_back(o.name);
  } else {
    c = Eigen::MatrixXd::Identity(n, n);
    for (const auto& s : system.states()) names.push_back(s.name);
  }
  for (const bondgraph::Signal* road : roads) {
    double top = 0.0;
    try {
      top = n_top.value_or(bondgraph::RoadProfile(road->road).highest_frequency());
    } catch (const bondgraph::Error&) {
      continue;  // an invalid road was refused where it was read
    }
    const double f_top = top * road->speed;
    // The inputs the road drives (its rate and delays), for the excitation test.
    std::vector<std::size_t> driven;
    try {
      for (const auto& ch : bondgraph::road_excitation(d.model, system, road->name).channels)
        driven.push_back(ch.input);
    } catch (const bondgraph::Error&) {
      driven.clear();  // used other than by delay and rate: test no inputs, warn on every mode
    }
    struct Missed {
      double f, zeta;
      std::string seen_by;
    };
    std::vector<Missed> missed;
    for (Eigen::Index k = 0; k < n; ++k) {
      const std::complex<double> lambda = es.eigenvalues()[k];
      if (!(lambda.imag() > 1e-9 * std::abs(lambda))) continue;  // one of a pair, oscillatory
      const double f = std::abs(lambda) / (2.0 * std::numbers::pi);
      if (!(f > f_top)) continue;
      if (left && !driven.empty()) {
        bool excited = false;
        const double omega = lambda.imag();
        for (std::size_t in : driven) {
          const auto j = static_cast<Eigen::Index>(in);
          Eigen::VectorXcd b = lin.B.col(j).cast<std::complex<double>>();
          if (lin.F.cols() > j) b += std::complex<double>(0.0, omega) * lin.F.col(j);
          excited = excited || not_cancelled(w.row(k).transpose(), b);
        }
        if (!excited) continue;
      }
      std::string seen;
      int count = 0;
      for (Eigen::Index i = 0; i < c.rows(); ++i) {
        if (!not_cancelled(c.row(i).transpose().cast<std::complex<double>>(), v.col(k))) continue;
        if (++count <= 3) seen += (seen.empty() ? "" : ", ") + names[static_cast<std::size_t>(i)];
      }
      if (count == 0) continue;
      if (count > 3) seen += " and " + std::to_string(count - 3) + " more";
      missed.push_back({f, -lambda.real() / std::abs(lambda), seen});
    }
    if (missed.empty()) continue;
    std::sort(missed.begin(), missed.end(), [](const Missed& a, const Missed& b) { return a.f < b.f; });
    const double v_kmh = road->speed * 3.6;
    std::string msg = "the road '" + road->name + "' stops at " + g(top, 4) + " cycles/m, " +
                      g(f_top, 4) + " Hz at " + g(v_kmh, 4) + " km/h, below " +
                      (missed.size() == 1 ? "the mode" : std::to_string(missed.size()) + " modes") +
                      " that the outputs see: ";
    for (std::size_t i = 0; i < missed.size() && i < 3; ++i) {
      msg += (i == 0 ? "" : "; ") + g(missed[i].f, 4) + " Hz (damping ratio " +
             g(missed[i].zeta, 3) + ", seen by " + missed[i].seen_by + ")";
    }
    if (missed.size() > 3) msg += "; and " + std::to_string(missed.size() - 3) + " more";
    // What reaches the lowest mode missed: the band's top at f / V cycles/m.
    const double n_needed = missed.front().f / road->speed;
    const auto harmonics = static_cast<long long>(std::ceil(n_needed * road->road.length_m));
    msg += "; runs and RMS on this road leave " + std::string(missed.size() == 1 ? "it" : "them") +
           " unexcited";
    if (n_top) {
      msg += ": raise --band's upper end to " + g(n_needed, 4) + " cycles/m or more";
    } else if (road->road.n_max > 0.0 && road->road.n_max < n_needed &&
               bondgraph::road_harmonics(road->road) >= harmonics) {
      msg += ": n_max = " + g(n_needed, 4) + " or more reaches " +
             (missed.size() == 1 ? "it" : "the first");
    } else {
      msg += ": harmonics = " + std::to_string(harmonics) + " or more reaches " +
             (missed.size() == 1 ? "it" : "the first");
      if (road->road.harmonics != 0 && top < bondgraph::kIso8608BandHigh)
        msg += ", and leaving harmonics out gives ISO 8608's band (to 2.83 cycles/m, " +
               g(bondgraph::kIso8608BandHigh * road->speed, 4) + " Hz)";
    }
    bondgraph::Diagnostic diagnostic{bondgraph::Severity::kWarning, msg, road->location, {}};
    std::cerr << d.sources.render(std::vector<bondgraph::Diagnostic>{diagnostic});
  }
}

void warn_road_band(const Derived& d) {
  const bool any_road = std::any_of(d.model.signals.begin(), d.model.signals.end(),
                                    [](const bondgraph::Signal& s) {
                                      return s.kind == bondgraph::Signal::Kind::kRoad;
                                    });
  if (!any_road) return;
  const bondgraph::EquationSystem& s = d.system;
  if (s.is_linear()) {
    warn_road_band(d, s.linear());
    return;
  }
  try {
    warn_road_band(d, bondgraph::linearize(s, start_point(d)));
  } catch (const bondgraph::Error& e) {
    std::cerr << "note: the road's band was not checked against the model's modes: " << e.what()
              << "\n";
  }
}

int rms_command(const std::vector<std::string>& args) {
  Arguments a = parse_command_line("rms", args);
  const RoadCase c = road_case_from(a);
  // The speed of every road, through the parameter its `speed =` names: the axle delays follow.
  if (const auto v = a.value("speed"); v && a.positional.size() == 1 &&
                                       !apply_speed_option(a.positional[0], *v, a.parse))
    return 1;
  const auto ld = derive_linear(a, "rms");
  if (!ld) return 1;
  const Derived* d = &ld->d;
  const bondgraph::EquationSystem& s = d->system;
  std::vector<std::size_t> selected;
  if (const auto list = a.value("output")) {
    for (const auto& name : split_list(*list))
      selected.push_back(find_name(output_names(s), name, "output"));
  } else {
    for (std::size_t k = 0; k < s.outputs().size(); ++k) selected.push_back(k);
  }
  std::vector<double> psd_f;
  if (a.value("psd") || a.value("psd-plot")) {
    if (c.harmonics) throw UsageError{"--psd needs --method integral"};
    for (int k = 0; k <= 600; ++k)
      psd_f.push_back(0.1 * std::pow(1000.0, k / 600.0));  // 0.1 to 100 Hz
  }
  bool checked = false;
  if (const std::string poles = unstable_poles(ld->lin, checked); !poles.empty()) {
    throw bondgraph::Error("error: " + a.positional[0] + " is unstable (poles " + poles +
                           " 1/s): a random excitation gives it no stationary RMS");
  }
  if (!checked) {
    std::cerr << "note: stability not checked (more than 400 states): the RMS assumes it\n";
  }
  warn_road_band(*d, ld->lin,
                 c.band ? std::optional<double>(c.band->second) : std::optional<double>());
  const RandomRoadResult r = random_road_rms(d->model, s, c, psd_f, &ld->lin);
  const bool comfort = c.weighting != bondgraph::Weighting::kNone;
  if (!psd_f.empty()) {
    if (const auto file = a.value("psd")) {
      std::string csv = "frequency_hz";
      for (std::size_t k : selected) csv += "," + s.outputs()[k].name;
      csv += "\n# units: Hz";  // one-sided PSDs: the output's unit squared per hertz
      for (std::size_t k : selected) {
        const auto dim = bondgraph::quantity_dimension(d->model, s.outputs()[k].name);
        csv += "," + (dim ? (*dim * *dim * bondgraph::Dimension::of(0, 0, 1)).to_string() : "");
      }
      csv += "\n";
      for (std::size_t i = 0; i < psd_f.size(); ++i) {
        csv += g(psd_f[i], 8);
        for (std::size_t k : selected) csv.append(",").append(g(r.psd[k][i], 8));
        csv += "\n";
      }
      if (const int rc = emit(csv, *file); rc != 0) return rc;
    }
    if (const auto file = a.value("psd-plot")) {
      Figure fig;
      fig.title = std::string("Output PSDs, ISO 8608 class ") + r.road.road_class + " at " +
                  g(r.speed * 3.6, 4) + " km/h";
      Panel p{"", "frequency [Hz]", "one-sided PSD [unit^2/Hz]", true, true, {}};
      for (std::size_t k : selected) p.series.push_back({s.outputs()[k].name, psd_f, r.psd[k]});
      fig.panels = {p};
      if (const int rc = plot_or_report(fig, *file); rc != 0) return rc;
    }
  }
  std::string out;
  if (a.flag("json")) {
    nlohmann::ordered_json j;
    j["model"] = a.positional[0];
    j["road"] = {{"class", std::string(1, r.road.road_class)},
                 {"convention",
                  r.road.convention == bondgraph::RoadSpec::Convention::kPaper ? "paper" : "mean"},
                 {"gd_n0_m3", bondgraph::iso8608_gd(r.road.road_class, r.road.convention)},
                 {"speed_m_s", r.speed},
                 {"band_cycles_per_m", {r.band.first, r.band.second}},
                 {"band_hz", {r.band.first * r.speed, r.band.second * r.speed}}};
    j["method"] = c.harmonics ? "harmonics" : "integral";
    if (!ld->point.is_null()) j["operating_point"] = ld->point;
    j["weighting"] = bondgraph::to_string(c.weighting);
    for (std::size_t k : selected) j["rms"][s.outputs()[k].name] = r.rms[k];
    for (std::size_t k : selected) j["units"][s.outputs()[k].name] = unit_of(d->model, s.outputs()[k].name);
    if (comfort) {
      for (std::size_t k : selected) {
        if (ends_with(s.outputs()[k].name, ".acc"))
          j["comfort"][s.outputs()[k].name] = bondgraph::comfort_reaction(r.rms[k]);
      }
    }
    out = j.dump(2) + "\n";
  } else {
    out = "ISO 8608 class " + std::string(1, r.road.road_class) + " (" +
          (r.road.convention == bondgraph::RoadSpec::Convention::kPaper ? "paper" : "mean") +
          ", Gd(n0) = " + g(bondgraph::iso8608_gd(r.road.road_class, r.road.convention)) +
          " m^3) at " + g(r.speed * 3.6) + " km/h; band " + g(r.band.first) + " to " +
          g(r.band.second) + " cycles/m (" + g(r.band.first * r.speed) + " to " +
          g(r.band.second * r.speed) + " Hz); " +
          (c.harmonics ? "harmonic sum" : "spectral integral") +
          (comfort ? std::string(", weighting ") + bondgraph::to_string(c.weighting) : "") + "\n";
    char line[256];
    for (std::size_t k : selected) {
      std::snprintf(line, sizeof line, "  %-24s %14.6g", s.outputs()[k].name.c_str(), r.rms[k]);
      out += line;
      if (const std::string u = unit_of(d->model, s.outputs()[k].name); !u.empty()) out += " " + u;
      if (comfort && ends_with(s.outputs()[k].name, ".acc"))
        out += "  " + bondgraph::comfort_reaction(r.rms[k]);
      out += "\n";
    }
    if (!r.excitation.other_inputs.empty()) {
      out += "not random (they move the mean, not the RMS about it):";
      for (const auto& n : r.excitation.other_inputs) out += " " + n;
      out += "\n";
    }
  }
  return emit(out, a.value("output-file"));
}

}  // namespace bgsim
