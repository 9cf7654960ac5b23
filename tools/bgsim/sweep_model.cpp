// bgsim sweep: SWEEP.json and the evaluation of one case of a .bg model (docs/sweeps.md).

#include "sweep_model.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>

#include "bondgraph/analysis.hpp"
#include "bondgraph/causality.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/suggest.hpp"
#include "bondgraph/truck.hpp"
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
  if (j.contains("damping")) {  // a spec sweep's damping variants (checked by load_sweep)
    check_keys(j, where, {"damping"});
    f.axis.name = "damping";
    f.axis.role = AxisRole::kParameter;
    const Json& v = j.at("damping");
    if (!v.is_array() || v.empty())
      throw Error(where + ".damping: expected a non-empty array of {\"label\": NAME, ...damping}");
    for (std::size_t k = 0; k < v.size(); ++k) {
      const std::string w = where + ".damping[" + std::to_string(k) + "]";
      if (!v[k].is_object() || !v[k].contains("label") || !v[k].at("label").is_string() ||
          v[k].at("label").get<std::string>().empty())
        throw Error(w + ": expected an object with a non-empty 'label'");
      f.axis.labels.push_back(v[k].at("label").get<std::string>());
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

// ---------------------------------------------------------------------------------------------
// Spec models: the values a spec sweep sets are the spec's, named as the generated model names
// its parameters (docs/truck-study.md, "Parameters of a generated model").

std::vector<std::string> spec_fields(const bondgraph::TruckSpec& spec) {
  std::vector<std::string> names = {"speed", "zeta1", "eta", "EI", "M", "L", "J"};
  for (const auto& s : spec.suspensions) {
    names.push_back(s.name + "_k");
    names.push_back(s.name + "_c");
  }
  return names;
}

const std::vector<std::string>& spec_settings() {
  static const std::vector<std::string> names = {"t_end", "dt", "rtol", "atol"};
  return names;
}

// Checks a spec sweep's parameter or setting name and its unit; `where` names the axis.
void check_spec_target(const bondgraph::TruckSpec& spec, const std::string& name, AxisRole role,
                       const std::string& unit, const std::string& where) {
  const std::vector<std::string> names =
      role == AxisRole::kSetting ? spec_settings() : spec_fields(spec);
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    std::string msg = where + ": the spec has no " +
                      (role == AxisRole::kSetting ? "setting" : "parameter") + " '" + name + "'";
    if (auto m = bondgraph::closest_match(name, names)) msg += "; did you mean '" + *m + "'?";
    std::string list;
    for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
    throw Error(msg + " (a spec sweep sets " + list + ")");
  }
  if (name == "speed") {
    if (unit != "" && unit != "m/s" && unit != "km/h")
      throw Error(where + ".unit: the speed of a spec sweep is in 'km/h' or 'm/s', not '" + unit +
                  "'");
  } else if (!unit.empty()) {
    throw Error(where + ".unit: a spec's '" + name +
                "' is in the spec's own SI unit; only the speed takes a unit ('km/h')");
  }
}

void set_spec_value(bondgraph::TruckSpec& spec, const std::string& name, AxisRole role,
                    const std::string& unit, double v,
                    std::optional<bondgraph::TruckSpec::Damping>& damping) {
  using Damping = bondgraph::TruckSpec::Damping;
  if (role == AxisRole::kSetting) {
    if (name == "t_end") spec.simulation.t_end = v;
    if (name == "dt") spec.simulation.dt = v;
    if (name == "rtol") spec.simulation.rtol = v;
    if (name == "atol") spec.simulation.atol = v;
    return;
  }
  if (name == "speed") {
    spec.road.speed = unit == "km/h" ? v / 3.6 : v;
  } else if (name == "zeta1" || name == "eta") {
    Damping d;
    d.given = name == "zeta1" ? Damping::Given::kZeta1 : Damping::Given::kEta;
    (name == "zeta1" ? d.zeta1 : d.eta) = v;
    damping = d;
  } else if (name == "EI") {
    spec.beam.EI = v;
  } else if (name == "M") {
    spec.beam.mass = v;
  } else if (name == "L") {
    spec.beam.length = v;
  } else if (name == "J") {
    spec.pitch_inertia = v;
  } else {
    for (auto& s : spec.suspensions) {
      if (name == s.name + "_k") s.k = v;
      if (name == s.name + "_c") s.c = v;
    }
  }
}

// A spec sweep's "road": the spec's road with these keys set (its type, class, convention,
// length, harmonics, seed, speed; a sine's amplitude and frequency).
void apply_road(const Json& r, const std::string& where, bondgraph::TruckSpec::Road& road) {
  check_keys(r, where,
             {"type", "class", "convention", "length", "harmonics", "seed", "speed_kmh",
              "amplitude", "frequency_hz"});
  auto positive = [&](const char* key) {
    const Json& v = r.at(key);
    if (!v.is_number() || !(v.get<double>() > 0.0) || !std::isfinite(v.get<double>()))
      throw Error(where + "." + key + ": expected a positive number, got " + v.dump());
    return v.get<double>();
  };
  if (r.contains("type")) {
    const Json& t = r.at("type");
    if (t == "iso8608") {
      road.kind = bondgraph::TruckSpec::Road::Kind::kIso8608;
    } else if (t == "sine") {
      road.kind = bondgraph::TruckSpec::Road::Kind::kSine;
    } else {
      throw Error(where + ".type: expected 'iso8608' or 'sine', got " + t.dump());
    }
  }
  if (r.contains("class")) {
    const Json& c = r.at("class");
    if (!c.is_string() || c.get<std::string>().size() != 1 || c.get<std::string>()[0] < 'A' ||
        c.get<std::string>()[0] > 'H')
      throw Error(where + ".class: expected a class from \"A\" to \"H\", got " + c.dump());
    road.iso.road_class = c.get<std::string>()[0];
  }
  if (r.contains("convention")) {
    const Json& c = r.at("convention");
    if (c != "paper" && c != "mean")
      throw Error(where + ".convention: expected 'paper' or 'mean', got " + c.dump());
    road.iso.convention = c == "paper" ? bondgraph::RoadSpec::Convention::kPaper
                                       : bondgraph::RoadSpec::Convention::kMean;
  }
  if (r.contains("length")) road.iso.length_m = positive("length");
  if (r.contains("harmonics")) {
    const Json& h = r.at("harmonics");
    if (!h.is_number_integer() || h.get<long long>() < 1 || h.get<long long>() > 1000000)
      throw Error(where + ".harmonics: expected a whole number from 1 to 1000000, got " + h.dump());
    road.iso.harmonics = static_cast<int>(h.get<long long>());
  }
  if (r.contains("seed")) {
    const Json& v = r.at("seed");
    if (!v.is_number_integer() || v.get<long long>() < 0 || v.get<long long>() > 2147483647)
      throw Error(where + ".seed: expected a whole number from 0 to 2147483647, got " + v.dump());
    road.iso.seed = static_cast<std::uint64_t>(v.get<long long>());
  }
  if (r.contains("speed_kmh")) road.speed = positive("speed_kmh") / 3.6;
  if (r.contains("amplitude")) road.amplitude = positive("amplitude");
  if (r.contains("frequency_hz")) road.frequency_hz = positive("frequency_hz");
  if (road.kind == bondgraph::TruckSpec::Road::Kind::kIso8608) {
    try {
      const bondgraph::RoadProfile check(road.iso);
      (void)check;
    } catch (const Error& e) {
      throw Error(where + ": " + e.what());
    }
  }
}

// A model parsed and derived with one set of overrides, kept by each thread for the next case:
// consecutive cases that differ only in the road class or the seed (the fastest axes, typically)
// share it, and a case whose overrides change only what the inputs read (a speed) shares its
// equations (bondgraph::same_equations).
struct Prepared {
  std::vector<std::pair<std::string, std::string>> overrides;
  std::string text;  // a spec model: the generated text (the cache's key)
  bondgraph::SourceManager sources;
  std::unique_ptr<bondgraph::Model> model;
  std::shared_ptr<const bondgraph::EquationSystem> system;
  std::vector<std::pair<char, std::uint64_t>> roads;  // each road's own class and seed
};

// What the evaluator computes for each case, resolved against the model once.
struct Plan {
  const SweepConfig* config = nullptr;
  const bondgraph::SweepPlan* plan = nullptr;
  SeriesRequest series;
  std::vector<bondgraph::SweepAxis> axes;
  std::vector<std::vector<std::size_t>> spectral_outputs;  // per spectral result: indices
  std::vector<std::size_t> comfort_outputs;                // into outputs()
  bool needs_linear = false;
  // Each thread's prepared model (below), found under the lock, then used by its thread alone.
  std::mutex cache_mutex;
  // Per thread, its last few models, the latest first: a case reuses one whose overrides (or
  // generated text) are its own, else shares the derived equations of one whose equations are
  // the same (bondgraph::same_equations), so that an axis that alternates between a few
  // designs (a damping pair, fastest) derives each design once.
  static constexpr std::size_t kKept = 4;
  std::map<std::thread::id, std::vector<std::unique_ptr<Prepared>>> cache;
};

std::string rendered(const bondgraph::ModelError& e, const bondgraph::SourceManager& sources) {
  std::string text = sources.render(e.diagnostics());
  while (!text.empty() && text.back() == '\n') text.pop_back();
  return text.empty() ? std::string(e.what()) : text;
}

std::unique_ptr<Prepared> prepare(const SweepConfig& c,
                                  std::vector<std::pair<std::string, std::string>> overrides,
                                  const std::vector<std::unique_ptr<Prepared>>* previous = nullptr,
                                  std::string generated = {}) {
  auto p = std::make_unique<Prepared>();
  p->overrides = std::move(overrides);
  p->text = std::move(generated);
  bondgraph::ParseOptions po;
  po.overrides = p->overrides;
  try {
    const bool spec = c.spec.has_value();
    p->model = std::make_unique<bondgraph::Model>(bondgraph::parse_model(
        spec ? p->text : c.model_text,
        spec ? c.spec_path.stem().string() + ".bg (generated from " + c.spec_path.string() + ")"
             : c.model_path.string(),
        p->sources, po));
    for (const bondgraph::Signal& s : p->model->signals) {
      if (s.kind == bondgraph::Signal::Kind::kRoad)
        p->roads.emplace_back(s.road.road_class, s.road.seed);
    }
    for (std::size_t k = 0; previous != nullptr && k < previous->size(); ++k) {
      const Prepared& earlier = *(*previous)[k];
      if (bondgraph::same_equations(*earlier.model, *p->model)) {
        p->system = earlier.system;
        return p;
      }
    }
    const bondgraph::CausalityResult r = bondgraph::assign_causality(p->model->graph);
    if (r.has_conflicts()) {
      std::string text = p->sources.render(r.diagnostics(p->model->graph));
      if (spec) text = "the generated model has causality conflicts (a generator bug):\n" + text;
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
  if (plan.config->spec) return {};  // a spec model: the values are the spec's (case_spec)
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

// The prepared model of case `c` on this thread: the one it kept when the case's overrides (or a
// spec model's generated text) are the same, else a new one.
Prepared& prepared_for(Plan& plan, const bondgraph::SweepCase& c) {
  const SweepConfig& config = *plan.config;
  std::vector<std::unique_ptr<Prepared>>* slot = nullptr;
  {
    const std::lock_guard<std::mutex> lock(plan.cache_mutex);
    slot = &plan.cache[std::this_thread::get_id()];  // a map's nodes stay where they are
  }
  std::vector<std::unique_ptr<Prepared>>& kept = *slot;
  std::string text;
  std::vector<std::pair<std::string, std::string>> overrides;
  if (config.spec) {
    text = bondgraph::generate_truck_model(case_spec(config, *plan.plan, c));
  } else {
    overrides = case_overrides(plan, c.values);
  }
  for (std::size_t k = 0; k < kept.size(); ++k) {
    if (config.spec ? kept[k]->text == text : kept[k]->overrides == overrides) {
      std::rotate(kept.begin(), kept.begin() + static_cast<std::ptrdiff_t>(k),
                  kept.begin() + static_cast<std::ptrdiff_t>(k) + 1);  // to the front
      return *kept.front();
    }
  }
  std::unique_ptr<Prepared> next = prepare(config, std::move(overrides), &kept, std::move(text));
  if (kept.size() == Plan::kKept) kept.pop_back();
  kept.insert(kept.begin(), std::move(next));
  return *kept.front();
}

std::vector<double> evaluate(Plan& plan, const bondgraph::SweepCase& c) {
  const SweepConfig& config = *plan.config;
  Prepared& p = prepared_for(plan, c);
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
    for (std::size_t k = 0; k < config.spectral.size(); ++k) {
      const SweepConfig::Spectral& sp = config.spectral[k];
      RoadCase rc;
      rc.band = sp.band;
      rc.harmonics = sp.harmonics;
      rc.weighting = sp.weighting;
      const bondgraph::LinearModel selected = select_outputs(lin, plan.spectral_outputs[k]);
      const RandomRoadResult r = random_road_rms(model, system, rc, {}, &selected);
      out.insert(out.end(), r.rms.begin(), r.rms.end());
    }
    if (!config.comfort.empty()) {
      RoadCase rc;
      rc.weighting = bondgraph::Weighting::kWk;
      if (!config.spectral.empty()) {
        rc.band = config.spectral.front().band;
        rc.harmonics = config.spectral.front().harmonics;
      }
      const bondgraph::LinearModel selected = select_outputs(lin, plan.comfort_outputs);
      const RandomRoadResult r = random_road_rms(model, system, rc, {}, &selected);
      out.insert(out.end(), r.rms.begin(), r.rms.end());
    }
  }

  for (std::size_t ti = 0; ti < config.time.size(); ++ti) {
    const SweepConfig::Time& t = config.time[ti];
    bondgraph::SimulationOptions so;
    so.t_end = t.t_end.value_or(model.simulation.t_end);
    so.dt = t.dt.value_or(model.simulation.dt);
    so.rtol = model.simulation.rtol;
    so.atol = model.simulation.atol;
    // As bgsim simulate: exact for a linear model on harmonic inputs unless the integrator is
    // named. A spec model names its spec's solver always, so there (as bgsim study) the exact
    // run is taken whenever it applies, the spec's solver otherwise.
    const ExactRun exact_run =
        choose_exact_run(model, system, !config.spec && model.simulation.integrator_given,
                         model.simulation.solver == "exact", so.dt);
    if (!exact_run.refused.empty()) throw Error(exact_run.refused);
    if (!exact_run.inputs) {
      const auto solver = solver_from_name(model.simulation.solver);
      if (!solver) throw Error("the solver '" + model.simulation.solver + "' is unknown");
      so.solver = *solver;
    }
    so.check_tolerances = false;
    so.columns = t.outputs;
    const double from = t.from;
    const double to = t.to.value_or(so.t_end);
    const double slack = 1e-9 * so.dt;
    std::vector<WindowStats> stats(t.outputs.size());
    const bool keep = plan.series.wanted && plan.series.wanted(c, ti);
    std::vector<double> times;
    std::vector<std::vector<double>> series(keep ? t.outputs.size() : 0);
    so.sink = [&](double time, std::span<const double> values) {
      if (keep) {
        times.push_back(time);
        for (std::size_t k = 0; k < values.size(); ++k) series[k].push_back(values[k]);
      }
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
    if (keep && plan.series.take) plan.series.take(c, ti, std::move(times), std::move(series));
  }
  return out;
}

}  // namespace

SweepConfig load_sweep(const std::filesystem::path& path) {
  const Json j = read_json_file(path);
  const std::string file = path.string();
  SweepConfig c;
  c.file = path;
  check_keys(j, file,
             {"name", "description", "model", "spec", "road", "seed", "set", "axes", "results"});
  c.name = path.stem().string();
  if (j.contains("name")) {
    if (!j.at("name").is_string()) throw Error(file + ".name: expected a string");
    c.name = j.at("name").get<std::string>();
  }
  if (j.contains("model") == j.contains("spec")) {
    throw Error(file +
                ": give one of 'model' (a .bg file) or 'spec' (a truck/beam spec, the "
                "model generated from it per case), relative to the sweep file");
  }
  if (j.contains("model")) {
    if (!j.at("model").is_string()) throw Error(file + ".model: expected the .bg file's path");
    if (j.contains("road"))
      throw Error(file + ".road: only a spec sweep has 'road' (a .bg model writes its own)");
    c.model_path = path.parent_path() / j.at("model").get<std::string>();
    c.model_text = read_text_file(c.model_path, file + ".model");
  } else {
    if (!j.at("spec").is_string()) throw Error(file + ".spec: expected the spec file's path");
    c.spec_path = path.parent_path() / j.at("spec").get<std::string>();
    c.spec_text = read_text_file(c.spec_path, file + ".spec");
    try {
      c.spec = bondgraph::load_truck_spec(c.spec_path.string());
    } catch (const Error& e) {
      throw Error(file + ".spec: " + e.what());
    }
    c.inputs.emplace_back(c.spec_path, c.spec_text);
    if (j.contains("road")) {
      if (!j.at("road").is_object()) throw Error(file + ".road: expected an object");
      apply_road(j.at("road"), file + ".road", c.spec->road);
    }
    c.model_path = c.spec_path;  // what the table's "model" names
  }
  if (j.contains("seed")) {
    const Json& s = j.at("seed");
    if (!s.is_number_unsigned())
      throw Error(file + ".seed: expected a whole number of 0 or more, got " + s.dump());
    c.seed = s.get<std::uint64_t>();
  }
  if (j.contains("set")) {
    const Json& s = j.at("set");
    if (c.spec)
      throw Error(file +
                  ".set: a spec sweep's fixed values are its spec's: edit the spec (or "
                  "give the road in 'road')");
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
  for (std::size_t k = 0; k < j.at("axes").size(); ++k) {
    const std::string where = file + ".axes[" + std::to_string(k) + "]";
    const Json& a = j.at("axes")[k];
    c.factors.push_back(axis_factor(a, where));
    const SweepFactor& f = c.factors.back();
    if (f.axis.name == "damping" && !f.axis.labels.empty() && a.contains("damping")) {
      if (!c.spec) throw Error(where + ": a 'damping' axis is a spec sweep's (give 'spec')");
      if (c.damping_axes.count("damping") != 0) throw Error(where + ": a second 'damping' axis");
      std::vector<std::optional<bondgraph::TruckSpec::Damping>> variants;
      for (std::size_t v = 0; v < a.at("damping").size(); ++v) {
        Json d = a.at("damping")[v];
        d.erase("label");
        const std::string w = where + ".damping[" + std::to_string(v) + "]";
        if (d.empty()) {
          variants.emplace_back();  // the spec's own
          continue;
        }
        variants.emplace_back(bondgraph::parse_truck_damping(d.dump(), w));
        (void)bondgraph::with_damping(*c.spec, *variants.back());  // zeta1 needs a mode
      }
      c.damping_axes["damping"] = std::move(variants);
      continue;
    }
    if (!c.spec) continue;
    if (f.kind == SweepFactor::Kind::kAxis && f.axis.role != AxisRole::kRoadClass) {
      check_spec_target(*c.spec, f.axis.name, f.axis.role, f.axis.unit, where);
    }
    for (std::size_t r = 0; r < f.ranges.size(); ++r) {
      check_spec_target(*c.spec, f.ranges[r].name, f.ranges[r].role, f.ranges[r].unit,
                        where + ".ranges[" + std::to_string(r) + "]");
    }
    if ((f.axis.role == AxisRole::kRoadClass || f.kind == SweepFactor::Kind::kReplicates) &&
        c.spec->road.kind != bondgraph::TruckSpec::Road::Kind::kIso8608)
      throw Error(where + ": the spec's road (with the sweep's 'road') is not an iso8608 road");
  }

  if (!j.contains("results")) throw Error(file + ": missing key 'results'");
  const Json& r = j.at("results");
  const std::string w = file + ".results";
  check_keys(r, w, {"spectral", "comfort", "modes", "time"});
  // "spectral" and "time": one object, or an array of them each with its own "name".
  auto entries = [&](const char* key, const std::string& where) {
    std::vector<std::pair<const Json*, std::string>> out;
    const Json& v = r.at(key);
    if (v.is_object()) {
      out.emplace_back(&v, where);
    } else if (v.is_array() && !v.empty()) {
      for (std::size_t k = 0; k < v.size(); ++k) {
        const std::string wk = where + "[" + std::to_string(k) + "]";
        if (!v[k].is_object()) throw Error(wk + ": expected an object");
        out.emplace_back(&v[k], wk);
      }
    } else {
      throw Error(where + ": expected an object, or a non-empty array of named objects");
    }
    return out;
  };
  auto name_at = [](const Json& e, const std::string& where) {
    if (!e.contains("name")) return std::string();
    const Json& n = e.at("name");
    if (!n.is_string() || n.get<std::string>().empty() ||
        n.get<std::string>().find_first_of(",\"\n\r") != std::string::npos)
      throw Error(where + ".name: expected a non-empty name without commas or quotes");
    return n.get<std::string>();
  };
  if (r.contains("spectral")) {
    for (const auto& [e, ws] : entries("spectral", w + ".spectral")) {
      const Json& s = *e;
      check_keys(s, ws, {"name", "outputs", "weighting", "band", "method"});
      SweepConfig::Spectral sp;
      sp.name = name_at(s, ws);
      if (!s.contains("outputs")) throw Error(ws + ": missing key 'outputs'");
      sp.outputs = strings_at(s.at("outputs"), ws + ".outputs");
      if (s.contains("weighting")) {
        if (!s.at("weighting").is_string()) throw Error(ws + ".weighting: expected none, wk or wd");
        try {
          sp.weighting = bondgraph::parse_weighting(s.at("weighting").get<std::string>());
        } catch (const Error& e2) {
          throw Error(ws + ".weighting: " + e2.what());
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
      c.spectral.push_back(sp);
    }
  }
  if (r.contains("comfort")) c.comfort = strings_at(r.at("comfort"), w + ".comfort");
  if (r.contains("modes")) c.modes = count_at(r.at("modes"), w + ".modes");
  if (r.contains("time")) {
    for (const auto& [e, wt] : entries("time", w + ".time")) {
      const Json& t = *e;
      check_keys(t, wt, {"name", "outputs", "statistics", "window", "t_end", "dt"});
      SweepConfig::Time tm;
      tm.name = name_at(t, wt);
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
      c.time.push_back(tm);
    }
  }
  if (c.spectral.empty() && c.comfort.empty() && c.modes == 0 && c.time.empty())
    throw Error(w + ": asks for nothing; give spectral, comfort, modes or time");
  return c;
}

namespace {

// The files a parsed .bg model was read from besides its own: every file its sources hold (what
// includes and imports brought in, even a file that defines nothing the model keeps, and the CSV
// files of its tables), and the tables again by the name the model gives them.
std::vector<std::pair<std::filesystem::path, std::string>> model_inputs(
    const SweepConfig& config, const bondgraph::Model& model,
    const bondgraph::SourceManager& sources) {
  std::set<std::string> files;
  for (std::string& path : sources.paths()) files.insert(std::move(path));
  for (const auto& s : model.signals) {
    if (s.kind == bondgraph::Signal::Kind::kTable && !s.location.file.empty())
      files.insert((std::filesystem::path(s.location.file.str()).parent_path() / s.table_file)
                       .lexically_normal()
                       .string());
  }
  files.erase(config.model_path.string());
  std::vector<std::pair<std::filesystem::path, std::string>> out;
  for (const std::string& f : files) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(f, ec)) continue;  // not a file (built in code)
    out.emplace_back(f, read_text_file(f, config.file.string() + ": a file the model reads"));
  }
  return out;
}

}  // namespace

bondgraph::SweepPlan sweep_plan(const SweepConfig& config) {
  try {
    return bondgraph::SweepPlan(config.factors, config.seed);
  } catch (const Error& e) {
    throw Error(config.file.string() + ".axes: " + e.what());
  }
}

bondgraph::TruckSpec case_spec(const SweepConfig& config, const bondgraph::SweepPlan& plan,
                               const bondgraph::SweepCase& c) {
  bondgraph::TruckSpec spec = *config.spec;
  std::optional<bondgraph::TruckSpec::Damping> damping;
  for (std::size_t k = 0; k < plan.axes().size(); ++k) {
    const bondgraph::SweepAxis& a = plan.axes()[k];
    if (a.role == AxisRole::kRoadClass) {
      spec.road.iso.road_class = c.label(k)[0];
    } else if (a.role == AxisRole::kSeed) {
      // set on the parsed model's road (set_roads), as a .bg sweep's: the text stays the same
    } else if (!a.labels.empty()) {
      const auto it = config.damping_axes.find(a.name);
      if (it != config.damping_axes.end()) {
        const auto& variant = it->second.at(static_cast<std::size_t>(c.values[k]));
        if (variant) damping = *variant;
      }
    } else {
      set_spec_value(spec, a.name, a.role, a.unit, c.values[k], damping);
    }
  }
  if (damping) spec = bondgraph::with_damping(std::move(spec), *damping);
  return spec;
}

ModelEvaluator make_model_evaluator(const SweepConfig& config, const bondgraph::SweepPlan& plan,
                                    SeriesRequest series) {
  auto resolved = std::make_shared<Plan>();
  resolved->config = &config;
  resolved->plan = &plan;
  resolved->series = std::move(series);
  resolved->axes = plan.axes();
  resolved->needs_linear = !config.spectral.empty() || !config.comfort.empty() || config.modes > 0;
  const std::string file = config.file.string();

  // The model at the first case: every name the sweep uses must be there.
  std::unique_ptr<Prepared> probe;
  try {
    if (config.spec) {
      const bondgraph::SweepCase first{0, plan.case_seed(0), plan.point(0), &plan};
      probe = prepare(config, {}, nullptr,
                      bondgraph::generate_truck_model(case_spec(config, plan, first)));
    } else {
      probe = prepare(config, case_overrides(*resolved, plan.point(0)));
    }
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
  if ((road_axis || !config.spectral.empty() || !config.comfort.empty()) && probe->roads.empty()) {
    throw Error(file +
                ": the sweep sets or analyses the road, but the model has no iso8608 input");
  }
  ModelEvaluator me;
  me.inputs = config.spec ? config.inputs : model_inputs(config, *probe->model, probe->sources);
  auto unit_of = [&](const std::string& name) {
    const auto d = bondgraph::quantity_dimension(*probe->model, name);
    return d ? d->to_string() : std::string();
  };
  for (std::size_t k = 0; k < config.modes; ++k) {
    const std::string m = "mode" + std::to_string(k + 1);
    me.evaluator.columns.push_back({m + ".f_n", "Hz"});
    me.evaluator.columns.push_back({m + ".zeta", ""});
  }
  for (std::size_t k = 0; k < config.spectral.size(); ++k) {
    const SweepConfig::Spectral& sp = config.spectral[k];
    const std::string suffix =
        (sp.weighting == bondgraph::Weighting::kNone
             ? ".spectral_rms"
             : std::string(".spectral_rms_") + bondgraph::to_string(sp.weighting)) +
        (sp.name.empty() ? "" : "_" + sp.name);
    const std::string where =
        config.spectral.size() == 1 ? "spectral" : "spectral[" + std::to_string(k) + "]";
    resolved->spectral_outputs.emplace_back();
    for (const std::string& o : sp.outputs) {
      resolved->spectral_outputs.back().push_back(find_output(o, where + ".outputs", outputs));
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
  for (std::size_t ti = 0; ti < config.time.size(); ++ti) {
    const SweepConfig::Time& tm = config.time[ti];
    const std::string where = config.time.size() == 1 ? "time" : "time[" + std::to_string(ti) + "]";
    // A window past the end of the run would fail every case: say so once, here (unless an
    // axis sets t_end, when each case's own run decides).
    bool t_end_axis = false;
    for (const auto& a : plan.axes()) t_end_axis = t_end_axis || a.name == "t_end";
    const double t_end = tm.t_end.value_or(probe->model->simulation.t_end);
    const double to = tm.to.value_or(t_end);
    if (!t_end_axis && (tm.from > t_end || to > t_end * (1.0 + 1e-12))) {
      char buf[160];
      std::snprintf(buf, sizeof buf, ".window: [%g, %g] s is not within the run, 0 to %g s",
                    tm.from, to, t_end);
      throw Error(file + ".results." + where + buf);
    }
    const std::vector<std::string> columns = bondgraph::result_names(s);
    for (const std::string& o : tm.outputs) {
      (void)find_output(o, where + ".outputs", columns);
      for (const std::string& st : tm.statistics) {
        me.evaluator.columns.push_back(
            {o + "." + st + (tm.name.empty() ? "" : "_" + tm.name), unit_of(o)});
        me.comfort_column.push_back(false);
      }
    }
  }
  // Two results of the same kind and name would give two columns of one name.
  for (std::size_t a = 0; a < me.evaluator.columns.size(); ++a) {
    for (std::size_t b = a + 1; b < me.evaluator.columns.size(); ++b) {
      if (me.evaluator.columns[a].name == me.evaluator.columns[b].name)
        throw Error(file + ".results: two results give the column '" +
                    me.evaluator.columns[a].name + "': give them different names");
    }
  }
  me.evaluator.evaluate = [resolved](const bondgraph::SweepCase& c) { return evaluate(*resolved, c); };
  return me;
}

}  // namespace bgsim
