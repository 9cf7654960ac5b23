// bgsim simulate: a model through SUNDIALS, results as CSV or JSON, plots, a progress bar.

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/suggest.hpp"
#include "common.hpp"
#include "plot.hpp"

namespace bgsim {

namespace {

// The SI unit of each result column, as far as the model's units determine it ("" otherwise).
std::vector<std::string> column_units(const bondgraph::SimulationResult& r,
                                      const bondgraph::Model& model) {
  std::vector<std::string> units;
  for (const std::string& name : r.names) {
    const auto d = bondgraph::quantity_dimension(model, name);
    units.push_back(d ? d->to_string() : "");
  }
  return units;
}

// A header row of names, then a comment row of their units ("# units: s,m/s^2,,N"; empty where
// the model gives none), then the data.
std::string csv(const bondgraph::SimulationResult& r, const std::vector<std::size_t>& columns,
                const std::vector<std::string>& units) {
  std::string out = "t";
  for (std::size_t k : columns) out.append(",").append(r.names[k]);
  out += "\n# units: s";
  for (std::size_t k : columns) out.append(",").append(units[k]);
  out += "\n";
  char buf[32];
  for (std::size_t i = 0; i < r.time.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%.10g", r.time[i]);
    out += buf;
    for (std::size_t k : columns) {
      std::snprintf(buf, sizeof buf, ",%.10g", r.columns[k][i]);
      out += buf;
    }
    out += "\n";
  }
  return out;
}

std::string json(const bondgraph::SimulationResult& r, const std::vector<std::size_t>& columns,
                 const std::vector<std::string>& units, const Derived& d,
                 const bondgraph::SimulationOptions& so, const std::string& model_file) {
  nlohmann::ordered_json j;
  j["format"] = "bondgraph-results";
  j["version"] = 1;
  j["model"] = model_file;
  j["status"] = r.ok ? "ok" : "failed";
  if (!r.ok) j["message"] = r.message;
  j["t_reached"] = r.t_reached;
  j["solver"] = {{"name", bondgraph::to_string(so.solver)},
                 {"rtol", so.rtol},
                 {"atol", so.atol},
                 {"t_start", so.t_start},
                 {"t_end", so.t_end},
                 {"dt", so.dt},
                 {"max_step", so.max_step},
                 {"initial_step", so.initial_step}};
  const auto& st = r.statistics;
  j["statistics"] = {{"steps", st.steps},
                     {"rhs_evaluations", st.rhs_evaluations},
                     {"jacobian_evaluations", st.jacobian_evaluations},
                     {"error_test_failures", st.error_test_failures},
                     {"nonlinear_failures", st.nonlinear_failures}};
  j["warnings"] = nlohmann::ordered_json::array();
  for (const bondgraph::StateWarning& w : r.warnings) {
    j["warnings"].push_back({{"state", d.system.states()[w.state].name},
                             {"scale", w.scale},
                             {"suggested_atol", w.suggested_atol},
                             {"message", w.diagnostic.message}});
  }
  j["parameters"] = nlohmann::ordered_json::object();
  for (const auto& p : d.system.parameters()) j["parameters"][p.name] = p.value;
  j["roads"] = nlohmann::ordered_json::array();
  for (const bondgraph::Signal& s : d.model.signals) {
    if (s.kind != bondgraph::Signal::Kind::kRoad) continue;
    j["roads"].push_back(
        {{"signal", s.name},
         {"class", std::string(1, s.road.road_class)},
         {"convention",
          s.road.convention == bondgraph::RoadSpec::Convention::kPaper ? "paper" : "mean"},
         {"speed_m_s", s.speed},
         {"seed", s.road.seed},
         {"length_m", s.road.length_m},
         {"harmonics", s.road.harmonics}});
  }
  j["tables"] = nlohmann::ordered_json::array();
  for (const bondgraph::Signal& s : d.model.signals) {
    if (s.kind != bondgraph::Signal::Kind::kTable || !s.table) continue;
    using T = bondgraph::TimeTable;
    const T& t = *s.table;
    j["tables"].push_back(
        {{"signal", s.name},
         {"file", s.table_file},
         {"rows", t.size()},
         {"t_first", t.t_first()},
         {"t_last", t.t_last()},
         {"interpolation", t.interpolation() == T::Interpolation::kLinear ? "linear" : "hold"},
         {"extrapolate", t.extrapolation() == T::Extrapolation::kError  ? "error"
                         : t.extrapolation() == T::Extrapolation::kHold ? "hold"
                                                                        : "linear"}});
  }
  j["initial_state"] = nlohmann::ordered_json::object();
  for (std::size_t i = 0; i < d.system.states().size(); ++i) {
    j["initial_state"][d.system.states()[i].name] = so.x0.empty() ? 0.0 : so.x0[i];
  }
  j["time"] = r.time;
  j["columns"] = nlohmann::ordered_json::object();
  for (std::size_t k : columns) j["columns"][r.names[k]] = r.columns[k];
  j["units"] = nlohmann::ordered_json::object();
  j["units"]["t"] = "s";
  for (std::size_t k : columns) {
    if (!units[k].empty()) j["units"][r.names[k]] = units[k];
  }
  return j.dump() + "\n";
}

// A progress bar on stderr for runs that last more than about a second, only on a terminal.
class Progress {
 public:
  Progress(double t_start, double t_end)
      : t0_(t_start), t1_(t_end), active_(::isatty(STDERR_FILENO) != 0) {}
  ~Progress() {
    if (shown_) std::fprintf(stderr, "\r%60s\r", "");
  }
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  void operator()(double t) {
    if (!active_) return;
    const auto now = Clock::now();
    if (now - start_ < std::chrono::seconds(1) || now - last_ < std::chrono::milliseconds(100))
      return;
    last_ = now;
    shown_ = true;
    const double f = std::clamp((t - t0_) / (t1_ - t0_), 0.0, 1.0);
    const int width = 40;
    const int filled = static_cast<int>(f * width);
    std::fprintf(stderr, "\r  [%s%s] t = %.4g s (%3.0f %%)",
                 std::string(static_cast<std::size_t>(filled), '#').c_str(),
                 std::string(static_cast<std::size_t>(width - filled), ' ').c_str(), t, 100.0 * f);
    std::fflush(stderr);
  }

 private:
  using Clock = std::chrono::steady_clock;
  double t0_, t1_;
  bool active_;
  bool shown_ = false;
  Clock::time_point start_ = Clock::now();
  Clock::time_point last_ = start_;
};

}  // namespace

int simulate_command(const std::vector<std::string>& args) {
  Arguments a = parse_arguments(
      args,
      {"output-file", "t-end", "dt", "solver", "rtol", "atol", "max-step", "initial-step", "init",
       "state-atol", "output", "plot", "settle", "max-rows"},
      {"stats", "summary", "overlay", "no-progress"});
  // Simulation settings are --set overrides under their own names: t_end, dt, ...
  for (const auto& [key, value] : a.values) {
    if (key == "t-end" || key == "dt" || key == "solver" || key == "rtol" || key == "atol") {
      std::string setting = key;
      std::replace(setting.begin(), setting.end(), '-', '_');
      a.parse.overrides.emplace_back(setting, value);
    }
  }
  if (a.positional.size() != 1) throw UsageError{"simulate: expected exactly one MODEL file"};
  Options o;
  o.positional = a.positional;
  o.parse = a.parse;
  const auto derived = derive(o);
  if (!derived) return 1;
  const bondgraph::Model& model = derived->model;
  const bondgraph::EquationSystem& system = derived->system;
  bondgraph::InputFunction inputs;
  std::vector<double> x0;
  try {  // model errors that only simulation meets: undefined signals, init without a state
    inputs = bondgraph::signal_inputs(model, system);
    x0 = bondgraph::initial_state(model, system);
  } catch (const bondgraph::ModelError& e) {
    std::cerr << derived->sources.render(e.diagnostics());
    return 1;
  }
  bondgraph::SimulationOptions so;
  so.t_end = model.simulation.t_end;
  so.dt = model.simulation.dt;
  so.rtol = model.simulation.rtol;
  so.atol = model.simulation.atol;
  so.max_step = a.number("max-step").value_or(0.0);
  so.initial_step = a.number("initial-step").value_or(0.0);
  if (const auto rows = a.value("max-rows")) {
    // The cap on output rows (SimulationOptions::max_output_rows): a whole number, 1e9 allowed.
    const double v = parse_quantity(*rows, "--max-rows");
    if (!(v >= 1.0) || v != std::floor(v) || !(v <= 0x1p53))
      throw UsageError{"--max-rows takes a whole number of rows, 1 or more, got '" + *rows + "'"};
    so.max_output_rows = static_cast<std::uint64_t>(v);
  }
  so.x0 = std::move(x0);
  // --init NAME=VALUE and --state-atol NAME=VALUE: a state by its name (p_mass, q_spring) or
  // its element's (mass, spring).
  for (const auto& [key, value] : a.values) {
    if (key != "init" && key != "state-atol") continue;
    const auto eq = value.find('=');
    if (eq == std::string::npos || eq == 0)
      throw UsageError{"--" + key + " needs NAME=VALUE, got '" + value + "'"};
    const std::string name = value.substr(0, eq);
    std::vector<std::string> names;
    std::size_t found = system.states().size();
    for (std::size_t i = 0; i < system.states().size(); ++i) {
      const std::string& s = system.states()[i].name;
      names.push_back(s);
      names.push_back(s.substr(2));  // the element's name: spring for q_spring
      if (s == name || s == "p_" + name || s == "q_" + name) found = i;
    }
    if (found == system.states().size()) {
      std::string msg = "--" + key + ": no state '" + name + "'";
      if (auto m = bondgraph::closest_match(name, names)) msg += "; did you mean '" + *m + "'?";
      throw UsageError{msg};
    }
    const double v = parse_quantity(value.substr(eq + 1), "--" + key + " " + name);
    if (key == "init") {
      so.x0[found] = v;
    } else {
      if (!(v > 0.0) || !std::isfinite(v))
        throw UsageError{"--state-atol " + name + ": a tolerance is positive, got '" +
                         value.substr(eq + 1) + "'"};
      so.state_atol[system.states()[found].name] = v;
    }
  }
  if (const auto s = solver_from_name(model.simulation.solver)) {
    so.solver = *s;
  } else {
    std::cerr << "bgsim: error: the solver '" << model.simulation.solver
              << "' is unknown; use cvode-bdf, cvode-adams, arkode-erk, rk4 or ida\n";
    return 2;
  }
  Progress progress(so.t_start, so.t_end);
  if (!a.flag("no-progress")) so.progress = [&progress](double t) { progress(t); };
  bondgraph::SimulationResult result = bondgraph::simulate(system, inputs, so);
  so.progress = nullptr;
  // Tolerance warnings, located at the state's storage element like the model's own warnings;
  // past a few, one line names the rest and the --atol that covers every one.
  constexpr std::size_t kShown = 5;
  double covering = so.atol;
  std::string rest;
  for (std::size_t k = 0; k < result.warnings.size(); ++k) {
    bondgraph::StateWarning& w = result.warnings[k];
    covering = std::min(covering, w.suggested_atol);
    if (k >= kShown) {
      rest += (rest.empty() ? "" : ", ") + system.states()[w.state].name;
      continue;
    }
    const bondgraph::ElementId element = system.states()[w.state].element;
    if (element < model.graph.num_elements())
      w.diagnostic.location = model.graph.element(element).location;
    std::cerr << derived->sources.render(w.diagnostic);
  }
  if (!rest.empty()) {
    char atol[32];
    std::snprintf(atol, sizeof atol, "%.3g", covering);
    std::cerr << "bgsim: warning: " << result.warnings.size() - kShown
              << " more states have an absolute tolerance above 1 % of their size: " << rest
              << "; --atol " << atol << " covers all " << result.warnings.size() << "\n";
  }

  // Columns: --output NAMES (outputs or states), else every output and state.
  std::vector<std::size_t> columns;
  if (const auto list = a.value("output")) {
    for (const std::string& name : split_list(*list)) {
      const auto it = std::find(result.names.begin(), result.names.end(), name);
      if (it == result.names.end()) {
        std::string msg = "--output: no output or state '" + name + "'";
        if (auto m = bondgraph::closest_match(name, result.names))
          msg += "; did you mean '" + *m + "'?";
        throw UsageError{msg};
      }
      columns.push_back(static_cast<std::size_t>(it - result.names.begin()));
    }
  } else {
    for (std::size_t k = 0; k < result.names.size(); ++k) columns.push_back(k);
  }

  if (a.flag("stats")) {
    const auto& st = result.statistics;
    std::cerr << "solver " << bondgraph::to_string(so.solver) << ": " << st.steps << " steps, "
              << st.rhs_evaluations << " right-hand sides, " << st.jacobian_evaluations
              << " Jacobians, " << st.error_test_failures << " error-test failures, "
              << st.nonlinear_failures
              << " nonlinear failures; Jacobian: " << bondgraph::to_string(st.jacobian) << "\n";
    if (st.algebraic_solves > 0) {
      std::cerr << "KINSOL: " << st.algebraic_solves << " solves of the algebraic equations, "
                << st.algebraic_iterations << " Newton iterations\n";
    }
  }
  const double settle = a.number("settle").value_or(so.t_start);
  if (a.flag("summary")) {
    std::printf("%-24s %14s %14s %14s %14s\n", "output", "min", "max", "mean", "rms");
    for (std::size_t k : columns) {
      double lo = INFINITY, hi = -INFINITY, sum = 0.0, sq = 0.0;
      std::size_t count = 0;
      for (std::size_t i = 0; i < result.time.size(); ++i) {
        if (result.time[i] < settle) continue;
        const double x = result.columns[k][i];
        lo = std::min(lo, x);
        hi = std::max(hi, x);
        sum += x;
        sq += x * x;
        ++count;
      }
      if (count == 0) continue;
      const auto c = static_cast<double>(count);
      std::printf("%-24s %14.6g %14.6g %14.6g %14.6g\n", result.names[k].c_str(), lo, hi, sum / c,
                  std::sqrt(sq / c));
    }
    if (settle > so.t_start) std::printf("(statistics from t = %g s)\n", settle);
    std::fflush(stdout);
  }
  const std::vector<std::string> units = column_units(result, model);
  auto label = [&](std::size_t k) {
    return units[k].empty() ? result.names[k] : result.names[k] + " [" + units[k] + "]";
  };
  int rc = 0;
  if (const auto file = a.value("plot")) {
    Figure fig;
    fig.title = o.positional[0];
    if (a.flag("overlay")) {
      // One y axis for every series: labelled with their unit when they share one.
      std::string unit = columns.empty() ? "" : units[columns[0]];
      for (std::size_t k : columns) unit = units[k] == unit ? unit : "";
      Panel p{"", "time [s]", unit.empty() ? "" : "[" + unit + "]", false, false, {}};
      for (std::size_t k : columns) p.series.push_back({label(k), result.time, result.columns[k]});
      fig.panels.push_back(p);
    } else {
      fig.panel_height = columns.size() > 4 ? 180 : 260;
      for (std::size_t k : columns) {
        fig.panels.push_back({"",
                              "time [s]",
                              label(k),
                              false,
                              false,
                              {{result.names[k], result.time, result.columns[k]}}});
      }
    }
    rc = plot_or_report(fig, *file);  // the data are still written below
  }
  const auto file = a.value("output-file");
  const bool wants_file = file && *file != "-";
  if (!a.flag("summary") || file) {
    const bool as_json = wants_file && std::filesystem::path(*file).extension() == ".json";
    const std::string text = as_json ? json(result, columns, units, *derived, so, o.positional[0])
                                     : csv(result, columns, units);
    const int written = emit(text, wants_file ? file : std::nullopt);
    rc = rc != 0 ? rc : written;
  }
  if (!result.ok) {
    std::cerr << "bgsim: error: " << result.message << "; results up to t = " << result.t_reached
              << " s kept\n";
    return 3;
  }
  return rc;
}

}  // namespace bgsim
