// bgsim sweep: SWEEP.json and the evaluation of one case of a .bg model (docs/sweeps.md).

#include "sweep_model.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include <nlohmann/json.hpp>

#include "bondgraph/analysis.hpp"
#include "bondgraph/causality.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/suggest.hpp"
#include "common.hpp"
#include "json_config.hpp"
#include "linear_commands.hpp"

namespace bgsim {

namespace {

using Json = nlohmann::json;
using bondgraph::AxisRole;
using bondgraph::Error;
using bondgraph::SweepFactor;

double number_at(const Json& j, const std::string& key, const std::string& where) {
  if (!j.contains(key)) throw Error(where + ": missing key '" + key + "'");
  const Json& v = j.at(key);
  if (!v.is_number() || !std::isfinite(v.get<double>()))
    throw Error(where + "." + key + ": expected a finite number, got " + v.dump());
  return v.get<double>();
}

std::size_t count_at(const Json& v, const std::string& where) {
  if (!v.is_number_integer() || v.get<long long>() < 1 || v.get<long long>() > (1LL << 40))
    throw Error(where + ": expected a whole number of at least 1, got " + v.dump());
  return static_cast<std::size_t>(v.get<long long>());
}

std::vector<std::string> strings_at(const Json& v, const std::string& where) {
  if (!v.is_array() || v.empty()) throw Error(where + ": expected a non-empty array of strings");
  std::vector<std::string> out;
  for (const Json& e : v) {
    if (!e.is_string()) throw Error(where + ": expected strings, got " + e.dump());
    out.push_back(e.get<std::string>());
  }
  return out;
}

bool log_scale_at(const Json& j, const std::string& where) {
  if (!j.contains("scale")) return false;
  const Json& s = j.at("scale");
  if (s == "linear") return false;
  if (s == "log") return true;
  throw Error(where + ".scale: expected 'linear' or 'log', got " + s.dump());
}

// {"parameter": NAME} or {"setting": NAME}: the name and its role.
std::pair<std::string, AxisRole> target_at(const Json& j, const std::string& where) {
  const bool p = j.contains("parameter");
  const bool s = j.contains("setting");
  if (p == s) throw Error(where + ": give one of 'parameter' or 'setting'");
  const Json& n = j.at(p ? "parameter" : "setting");
  if (!n.is_string() || n.get<std::string>().empty())
    throw Error(where + ": the name must be a non-empty string");
  return {n.get<std::string>(), p ? AxisRole::kParameter : AxisRole::kSetting};
}

std::string unit_at(const Json& j, const std::string& where) {
  if (!j.contains("unit")) return "";
  if (!j.at("unit").is_string()) throw Error(where + ".unit: expected a string such as \"km/h\"");
  return j.at("unit").get<std::string>();
}

SweepFactor axis_factor(const Json& j, const std::string& where) {
  SweepFactor f;
  if (j.contains("road_class")) {
    check_keys(j, where, {"road_class"});
    f.axis.name = "road_class";
    f.axis.role = AxisRole::kRoadClass;
    f.axis.labels = strings_at(j.at("road_class"), where + ".road_class");
    for (const std::string& c : f.axis.labels) {
      if (c.size() != 1 || c[0] < 'A' || c[0] > 'H')
        throw Error(where + ".road_class: '" + c + "' is not an ISO 8608 class A to H");
    }
    return f;
  }
  if (j.contains("seeds")) {
    check_keys(j, where, {"seeds"});
    f.kind = SweepFactor::Kind::kReplicates;
    f.samples = count_at(j.at("seeds"), where + ".seeds");
    return f;
  }
  if (j.contains("latin_hypercube") || j.contains("random")) {
    const bool lhs = j.contains("latin_hypercube");
    check_keys(j, where, {lhs ? "latin_hypercube" : "random", "ranges"});
    f.kind = lhs ? SweepFactor::Kind::kLatinHypercube : SweepFactor::Kind::kRandom;
    f.samples = count_at(j.at(lhs ? "latin_hypercube" : "random"),
                         where + (lhs ? ".latin_hypercube" : ".random"));
    if (!j.contains("ranges") || !j.at("ranges").is_array() || j.at("ranges").empty())
      throw Error(where + ": a sample needs 'ranges', a non-empty array");
    for (std::size_t k = 0; k < j.at("ranges").size(); ++k) {
      const Json& r = j.at("ranges")[k];
      const std::string w = where + ".ranges[" + std::to_string(k) + "]";
      check_keys(r, w, {"parameter", "setting", "from", "to", "unit", "scale"});
      bondgraph::SampledRange range;
      std::tie(range.name, range.role) = target_at(r, w);
      range.low = number_at(r, "from", w);
      range.high = number_at(r, "to", w);
      range.unit = unit_at(r, w);
      range.log_scale = log_scale_at(r, w);
      f.ranges.push_back(range);
    }
    return f;
  }
  check_keys(j, where, {"parameter", "setting", "values", "from", "to", "count", "unit", "scale"});
  std::tie(f.axis.name, f.axis.role) = target_at(j, where);
  f.axis.unit = unit_at(j, where);
  if (j.contains("values")) {
    if (j.contains("from") || j.contains("to") || j.contains("count"))
      throw Error(where + ": give either 'values' or 'from', 'to' and 'count'");
    const Json& v = j.at("values");
    if (!v.is_array() || v.empty()) throw Error(where + ".values: expected a non-empty array");
    for (const Json& e : v) {
      if (!e.is_number() || !std::isfinite(e.get<double>()))
        throw Error(where + ".values: expected finite numbers, got " + e.dump());
      f.axis.values.push_back(e.get<double>());
    }
  } else {
    if (!j.contains("count")) throw Error(where + ": give 'values', or 'from', 'to' and 'count'");
    try {
      f.axis.values = bondgraph::grid_values(number_at(j, "from", where), number_at(j, "to", where),
                                             count_at(j.at("count"), where + ".count"),
                                             log_scale_at(j, where));
    } catch (const Error& e) {
      if (std::string(e.what()).rfind(where, 0) == 0) throw;
      throw Error(where + ": " + e.what());
    }
  }
  return f;
}

// The text of an override: the value to 17 digits (it reads back exactly), in the axis's unit.
std::string override_text(double value, const std::string& unit) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", value);
  std::string text = buf;
  if (!unit.empty()) {
    text += " [";
    text += unit;
    text += "]";
  }
  return text;
}


// A model parsed and derived with one set of overrides, kept by each thread for the next case:
// consecutive cases that differ only in the road class or the seed (the fastest axes, typically)
// share it, and a case whose overrides change only what the inputs read (a speed) shares its
// equations (bondgraph::same_equations).
struct Prepared {
  std::vector<std::pair<std::string, std::string>> overrides;
  bondgraph::SourceManager sources;
  std::unique_ptr<bondgraph::Model> model;
  std::shared_ptr<const bondgraph::EquationSystem> system;
  std::vector<std::pair<char, std::uint64_t>> roads;  // each road's own class and seed
};

// What the evaluator computes for each case, resolved against the model once.
struct Plan {
  const SweepConfig* config = nullptr;
  std::vector<bondgraph::SweepAxis> axes;
  std::vector<std::size_t> spectral_outputs, comfort_outputs;  // indices into outputs()
  std::vector<std::string> time_outputs;                       // simulation columns
  bool needs_linear = false;
  // Each thread's prepared model (below), found under the lock, then used by its thread alone.
  std::mutex cache_mutex;
  std::map<std::thread::id, std::unique_ptr<Prepared>> cache;
};

std::string rendered(const bondgraph::ModelError& e, const bondgraph::SourceManager& sources) {
  std::string text = sources.render(e.diagnostics());
  while (!text.empty() && text.back() == '\n') text.pop_back();
  return text.empty() ? std::string(e.what()) : text;
}

std::unique_ptr<Prepared> prepare(const SweepConfig& c,
                                  std::vector<std::pair<std::string, std::string>> overrides,
                                  const Prepared* previous = nullptr) {
  auto p = std::make_unique<Prepared>();
  p->overrides = std::move(overrides);
  bondgraph::ParseOptions po;
  po.overrides = p->overrides;
  try {
    p->model = std::make_unique<bondgraph::Model>(
        bondgraph::parse_model(c.model_text, c.model_path.string(), p->sources, po));
    for (const bondgraph::Signal& s : p->model->signals) {
      if (s.kind == bondgraph::Signal::Kind::kRoad)
        p->roads.emplace_back(s.road.road_class, s.road.seed);
    }
    if (previous != nullptr && bondgraph::same_equations(*previous->model, *p->model)) {
      p->system = previous->system;
      return p;
    }
    const bondgraph::CausalityResult r = bondgraph::assign_causality(p->model->graph);
    if (r.has_conflicts()) {
      std::string text = p->sources.render(r.diagnostics(p->model->graph));
      while (!text.empty() && text.back() == '\n') text.pop_back();
      throw Error(text);
    }
    bondgraph::DerivationOptions d;
    d.outputs = p->model->outputs;
    p->system = std::make_shared<const bondgraph::EquationSystem>(
        bondgraph::derive_equations(p->model->graph, r, d));
  } catch (const bondgraph::ModelError& e) {
    throw Error(rendered(e, p->sources));
  }
  return p;
}

std::vector<std::pair<std::string, std::string>> case_overrides(const Plan& plan,
                                                                const std::vector<double>& point) {
  std::vector<std::pair<std::string, std::string>> o = plan.config->set;
  for (std::size_t k = 0; k < plan.axes.size(); ++k) {
    const bondgraph::SweepAxis& a = plan.axes[k];
    if (a.role == AxisRole::kParameter || a.role == AxisRole::kSetting)
      o.emplace_back(a.name, override_text(point[k], a.unit));
  }
  return o;
}

// The road of every case: the class and seed of its axes, else the model's own.
void set_roads(const Plan& plan, const bondgraph::SweepCase& c, Prepared& p) {
  std::size_t r = 0;
  for (bondgraph::Signal& s : p.model->signals) {
    if (s.kind != bondgraph::Signal::Kind::kRoad) continue;
    s.road.road_class = p.roads[r].first;
    s.road.seed = p.roads[r].second;
    ++r;
    for (std::size_t k = 0; k < plan.axes.size(); ++k) {
      if (plan.axes[k].role == AxisRole::kRoadClass) s.road.road_class = c.label(k)[0];
      if (plan.axes[k].role == AxisRole::kSeed)
        s.road.seed = static_cast<std::uint64_t>(c.values[k]);
    }
  }
}

struct WindowStats {
  std::size_t n = 0;
  double sum = 0.0, sum_sq = 0.0;
  double min = std::numeric_limits<double>::infinity();
  double max = -std::numeric_limits<double>::infinity();
  void add(double y) {
    ++n;
    sum += y;
    sum_sq += y * y;
    min = std::min(min, y);
    max = std::max(max, y);
  }
  [[nodiscard]] double value(const std::string& stat) const {
    const double count = static_cast<double>(n);
    if (stat == "rms") return std::sqrt(sum_sq / count);
    if (stat == "mean") return sum / count;
    if (stat == "min") return min;
    if (stat == "max") return max;
    return std::max(std::abs(min), std::abs(max));  // peak
  }
};

std::vector<double> evaluate(Plan& plan, const bondgraph::SweepCase& c) {
  const SweepConfig& config = *plan.config;
  std::unique_ptr<Prepared>* slot = nullptr;
  {
    const std::lock_guard<std::mutex> lock(plan.cache_mutex);
    slot = &plan.cache[std::this_thread::get_id()];  // a map's nodes stay where they are
  }
  std::unique_ptr<Prepared>& cached = *slot;
  std::vector<std::pair<std::string, std::string>> overrides = case_overrides(plan, c.values);
  if (!cached || cached->overrides != overrides) {
    std::unique_ptr<Prepared> next = prepare(config, std::move(overrides), cached.get());
    cached = std::move(next);
  }
  Prepared& p = *cached;
  set_roads(plan, c, p);
  const bondgraph::Model& model = *p.model;
  const bondgraph::EquationSystem& system = *p.system;
  std::vector<double> out;

  if (plan.needs_linear) {
    if (!system.is_linear()) {
      throw Error(
          "the model is not linear with constant coefficients: modes and spectral results need "
          "it (linearise it first)");
    }
    const bondgraph::LinearModel& lin = system.linear();
    bondgraph::ModalOptions mo;
    mo.state_weights = bondgraph::storage_weights(system);
    const bondgraph::ModalAnalysis m = bondgraph::modal_analysis(lin, mo);
    for (const bondgraph::Mode& mode : m.modes) {
      const double re = mode.eigenvalue.real();
      if (re > 1e-9 * std::max(1.0, std::abs(mode.eigenvalue))) {
        char buf[96];
        std::snprintf(buf, sizeof buf, "the model is unstable (a pole at %.6g%+.6gi 1/s)", re,
                      mode.eigenvalue.imag());
        throw Error(buf);
      }
    }
    if (config.modes > 0) {
      if (m.modes.size() < config.modes) {
        throw Error("the model has " + std::to_string(m.modes.size()) + " modes; the sweep asks for " +
                    std::to_string(config.modes));
      }
      for (std::size_t k = 0; k < config.modes; ++k) {
        out.push_back(m.modes[k].natural_frequency_hz);
        out.push_back(m.modes[k].damping_ratio);
      }
    }
    if (config.spectral) {
      RoadCase rc;
      rc.band = config.spectral->band;
      rc.harmonics = config.spectral->harmonics;
      rc.weighting = config.spectral->weighting;
      const bondgraph::LinearModel selected = select_outputs(lin, plan.spectral_outputs);
      const RandomRoadResult r = random_road_rms(model, system, rc, {}, &selected);
      out.insert(out.end(), r.rms.begin(), r.rms.end());
    }
    if (!config.comfort.empty()) {
      RoadCase rc;
      rc.weighting = bondgraph::Weighting::kWk;
      if (config.spectral) {
        rc.band = config.spectral->band;
        rc.harmonics = config.spectral->harmonics;
      }
      const bondgraph::LinearModel selected = select_outputs(lin, plan.comfort_outputs);
      const RandomRoadResult r = random_road_rms(model, system, rc, {}, &selected);
      out.insert(out.end(), r.rms.begin(), r.rms.end());
    }
  }

  if (config.time) {
    const SweepConfig::Time& t = *config.time;
    bondgraph::SimulationOptions so;
    so.t_end = t.t_end.value_or(model.simulation.t_end);
    so.dt = t.dt.value_or(model.simulation.dt);
    so.rtol = model.simulation.rtol;
    so.atol = model.simulation.atol;
    // As bgsim simulate: exact for a linear model on harmonic inputs unless the integrator is
    // named.
    const ExactRun exact_run = choose_exact_run(model, system, model.simulation.integrator_given);
    if (!exact_run.refused.empty()) throw Error(exact_run.refused);
    if (!exact_run.inputs) {
      const auto solver = solver_from_name(model.simulation.solver);
      if (!solver) throw Error("the solver '" + model.simulation.solver + "' is unknown");
      so.solver = *solver;
    }
    so.check_tolerances = false;
    so.columns = plan.time_outputs;
    const double from = t.from;
    const double to = t.to.value_or(so.t_end);
    const double slack = 1e-9 * so.dt;
    std::vector<WindowStats> stats(plan.time_outputs.size());
    so.sink = [&](double time, std::span<const double> values) {
      if (time < from - slack || time > to + slack) return;
      for (std::size_t k = 0; k < values.size(); ++k) stats[k].add(values[k]);
    };
    try {
      so.x0 = bondgraph::initial_state(model, system);
      const bondgraph::SimulationResult r =
          exact_run.inputs
              ? bondgraph::simulate_exact_linear(system, *exact_run.inputs, so)
              : bondgraph::simulate(system, bondgraph::signal_inputs(model, system), so);
      if (!r.ok) throw Error(r.message);
    } catch (const bondgraph::ModelError& e) {
      throw Error(rendered(e, p.sources));
    }
    for (std::size_t k = 0; k < stats.size(); ++k) {
      if (stats[k].n == 0) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "the window [%g, %g] s holds no output time of the run to %g s",
                      from, to, so.t_end);
        throw Error(buf);
      }
      for (const std::string& s : t.statistics) out.push_back(stats[k].value(s));
    }
  }
  return out;
}

}  // namespace

SweepConfig load_sweep(const std::filesystem::path& path) {
  const Json j = read_json_file(path);
  const std::string file = path.string();
  SweepConfig c;
  c.file = path;
  check_keys(j, file, {"name", "description", "model", "seed", "set", "axes", "results"});
  c.name = path.stem().string();
  if (j.contains("name")) {
    if (!j.at("name").is_string()) throw Error(file + ".name: expected a string");
    c.name = j.at("name").get<std::string>();
  }
  if (!j.contains("model") || !j.at("model").is_string())
    throw Error(file + ": missing key 'model' (the .bg file, relative to the sweep file)");
  c.model_path = path.parent_path() / j.at("model").get<std::string>();
  c.model_text = read_text_file(c.model_path, file + ".model");
  if (j.contains("seed")) {
    const Json& s = j.at("seed");
    if (!s.is_number_unsigned())
      throw Error(file + ".seed: expected a whole number of 0 or more, got " + s.dump());
    c.seed = s.get<std::uint64_t>();
  }
  if (j.contains("set")) {
    const Json& s = j.at("set");
    if (!s.is_object()) throw Error(file + ".set: expected an object of NAME: VALUE");
    for (const auto& item : s.items()) {
      if (item.value().is_string()) {
        c.set.emplace_back(item.key(), item.value().get<std::string>());
      } else if (item.value().is_number()) {
        c.set.emplace_back(item.key(), override_text(item.value().get<double>(), ""));
      } else {
        throw Error(file + ".set." + item.key() + ": expected a number or a string such as \"2 [kN]\"");
      }
    }
  }
  if (!j.contains("axes") || !j.at("axes").is_array() || j.at("axes").empty())
    throw Error(file + ": missing key 'axes' (a non-empty array)");
  for (std::size_t k = 0; k < j.at("axes").size(); ++k)
    c.factors.push_back(axis_factor(j.at("axes")[k], file + ".axes[" + std::to_string(k) + "]"));

  if (!j.contains("results")) throw Error(file + ": missing key 'results'");
  const Json& r = j.at("results");
  const std::string w = file + ".results";
  check_keys(r, w, {"spectral", "comfort", "modes", "time"});
  if (r.contains("spectral")) {
    const Json& s = r.at("spectral");
    const std::string ws = w + ".spectral";
    check_keys(s, ws, {"outputs", "weighting", "band", "method"});
    SweepConfig::Spectral sp;
    if (!s.contains("outputs")) throw Error(ws + ": missing key 'outputs'");
    sp.outputs = strings_at(s.at("outputs"), ws + ".outputs");
    if (s.contains("weighting")) {
      if (!s.at("weighting").is_string()) throw Error(ws + ".weighting: expected none, wk or wd");
      try {
        sp.weighting = bondgraph::parse_weighting(s.at("weighting").get<std::string>());
      } catch (const Error& e) {
        throw Error(ws + ".weighting: " + e.what());
      }
    }
    if (s.contains("band")) {
      const Json& b = s.at("band");
      if (!b.is_array() || b.size() != 2 || !b[0].is_number() || !b[1].is_number() ||
          !(b[0].get<double>() >= 0.0) || !(b[1].get<double>() > b[0].get<double>()))
        throw Error(ws + ".band: expected [n_min, n_max] in cycles/m with 0 <= n_min < n_max");
      sp.band = std::make_pair(b[0].get<double>(), b[1].get<double>());
    }
    if (s.contains("method")) {
      const Json& m = s.at("method");
      if (m != "integral" && m != "harmonics")
        throw Error(ws + ".method: expected 'integral' or 'harmonics', got " + m.dump());
      sp.harmonics = m == "harmonics";
    }
    c.spectral = sp;
  }
  if (r.contains("comfort")) c.comfort = strings_at(r.at("comfort"), w + ".comfort");
  if (r.contains("modes")) c.modes = count_at(r.at("modes"), w + ".modes");
  if (r.contains("time")) {
    const Json& t = r.at("time");
    const std::string wt = w + ".time";
    check_keys(t, wt, {"outputs", "statistics", "window", "t_end", "dt"});
    SweepConfig::Time tm;
    if (!t.contains("outputs")) throw Error(wt + ": missing key 'outputs'");
    tm.outputs = strings_at(t.at("outputs"), wt + ".outputs");
    if (t.contains("statistics")) {
      tm.statistics = strings_at(t.at("statistics"), wt + ".statistics");
      const std::vector<std::string> known = {"rms", "peak", "min", "max", "mean"};
      for (const std::string& s : tm.statistics) {
        if (std::find(known.begin(), known.end(), s) != known.end()) continue;
        std::string msg = wt + ".statistics: unknown statistic '" + s + "'";
        if (auto m = bondgraph::closest_match(s, known)) msg += "; did you mean '" + *m + "'?";
        throw Error(msg + " (rms, peak, min, max, mean)");
      }
    }
    if (t.contains("window")) {
      const Json& b = t.at("window");
      if (!b.is_array() || b.size() != 2 || !b[0].is_number() || !b[1].is_number() ||
          !(b[0].get<double>() >= 0.0) || !(b[1].get<double>() > b[0].get<double>()))
        throw Error(wt + ".window: expected [from, to] in seconds with 0 <= from < to");
      tm.from = b[0].get<double>();
      tm.to = b[1].get<double>();
    }
    if (t.contains("t_end")) tm.t_end = number_at(t, "t_end", wt);
    if (t.contains("dt")) tm.dt = number_at(t, "dt", wt);
    c.time = tm;
  }
  if (!c.spectral && c.comfort.empty() && c.modes == 0 && !c.time)
    throw Error(w + ": asks for nothing; give spectral, comfort, modes or time");
  return c;
}

ModelEvaluator make_model_evaluator(const SweepConfig& config, const bondgraph::SweepPlan& plan) {
  auto resolved = std::make_shared<Plan>();
  resolved->config = &config;
  resolved->axes = plan.axes();
  resolved->needs_linear = config.spectral || !config.comfort.empty() || config.modes > 0;
  const std::string file = config.file.string();

  // The model at the first case: every name the sweep uses must be there.
  std::unique_ptr<Prepared> probe;
  try {
    probe = prepare(config, case_overrides(*resolved, plan.point(0)));
  } catch (const Error& e) {
    throw Error(file + ": the model with the first case's values does not load:\n" + e.what());
  }
  const bondgraph::EquationSystem& s = *probe->system;
  std::vector<std::string> outputs;
  for (const auto& o : s.outputs()) outputs.push_back(o.name);
  auto find_output = [&](const std::string& name, const std::string& where,
                         const std::vector<std::string>& names) {
    const auto it = std::find(names.begin(), names.end(), name);
    if (it != names.end()) return static_cast<std::size_t>(it - names.begin());
    std::string msg = file + ".results." + where + ": the model has no output '" + name + "'";
    if (auto m = bondgraph::closest_match(name, names)) msg += "; did you mean '" + *m + "'?";
    throw Error(msg);
  };
  bool road_axis = false;
  for (const auto& a : plan.axes())
    road_axis = road_axis || a.role == AxisRole::kRoadClass || a.role == AxisRole::kSeed;
  if ((road_axis || config.spectral || !config.comfort.empty()) && probe->roads.empty()) {
    throw Error(file +
                ": the sweep sets or analyses the road, but the model has no iso8608 input");
  }
  ModelEvaluator me;
  auto unit_of = [&](const std::string& name) {
    const auto d = bondgraph::quantity_dimension(*probe->model, name);
    return d ? d->to_string() : std::string();
  };
  for (std::size_t k = 0; k < config.modes; ++k) {
    const std::string m = "mode" + std::to_string(k + 1);
    me.evaluator.columns.push_back({m + ".f_n", "Hz"});
    me.evaluator.columns.push_back({m + ".zeta", ""});
  }
  if (config.spectral) {
    const std::string suffix =
        config.spectral->weighting == bondgraph::Weighting::kNone
            ? ".spectral_rms"
            : std::string(".spectral_rms_") + bondgraph::to_string(config.spectral->weighting);
    for (const std::string& o : config.spectral->outputs) {
      resolved->spectral_outputs.push_back(find_output(o, "spectral.outputs", outputs));
      me.evaluator.columns.push_back({o + suffix, unit_of(o)});
    }
  }
  for (const std::string& o : config.comfort) {
    resolved->comfort_outputs.push_back(find_output(o, "comfort", outputs));
    me.evaluator.columns.push_back({o + ".a_w", unit_of(o)});
  }
  me.comfort_column.assign(me.evaluator.columns.size(), false);
  for (std::size_t k = 0; k < config.comfort.size(); ++k)
    me.comfort_column[me.comfort_column.size() - 1 - k] = true;
  if (config.time) {
    // A window past the end of the run would fail every case: say so once, here (unless an
    // axis sets t_end, when each case's own run decides).
    bool t_end_axis = false;
    for (const auto& a : plan.axes()) t_end_axis = t_end_axis || a.name == "t_end";
    const double t_end = config.time->t_end.value_or(probe->model->simulation.t_end);
    const double to = config.time->to.value_or(t_end);
    if (!t_end_axis && (config.time->from > t_end || to > t_end * (1.0 + 1e-12))) {
      char buf[160];
      std::snprintf(buf, sizeof buf, ".results.time.window: [%g, %g] s is not within the run, 0 to %g s",
                    config.time->from, to, t_end);
      throw Error(file + buf);
    }
    const std::vector<std::string> columns = bondgraph::result_names(s);
    for (const std::string& o : config.time->outputs) {
      (void)find_output(o, "time.outputs", columns);
      resolved->time_outputs.push_back(o);
      for (const std::string& st : config.time->statistics) {
        me.evaluator.columns.push_back({o + "." + st, unit_of(o)});
        me.comfort_column.push_back(false);
      }
    }
  }
  me.evaluator.evaluate = [resolved](const bondgraph::SweepCase& c) { return evaluate(*resolved, c); };
  return me;
}

}  // namespace bgsim
