// bgsim study: the paper's truck study (see docs/truck-study.md).

#include "study.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <mutex>
#include <numbers>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "bondgraph/analysis.hpp"
#include "bondgraph/causality.hpp"
#include "bondgraph/comfort.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/suggest.hpp"
#include "bondgraph/sweep.hpp"
#include "common.hpp"
#include "interrupt.hpp"
#include "json_config.hpp"
#include "linear_commands.hpp"
#include "plot.hpp"
#include "sweep_checkpoint.hpp"

namespace bgsim {

namespace {

using Json = nlohmann::json;
using bondgraph::Error;

// ---------------------------------------------------------------------------------------------
// The study file

// "FILE: random.seed" for a key of an object, "FILE: name" for one at the top (`where` is then
// "FILE:").
std::string key_at(const std::string& where, const std::string& key) {
  return where + (!where.empty() && where.back() == ':' ? " " : ".") + key;
}

double number(const Json& j, const std::string& key, const std::string& where, double fallback,
              bool positive = true) {
  if (!j.contains(key)) return fallback;
  const Json& v = j.at(key);
  if (!v.is_number() || (positive && !(v.get<double>() > 0.0)) ||
      (!positive && !(v.get<double>() >= 0.0))) {
    throw Error(key_at(where, key) + ": expected a " + (positive ? "positive" : "non-negative") +
                " number, got " + v.dump());
  }
  return v.get<double>();
}

std::vector<std::string> strings(const Json& j, const std::string& key, const std::string& where,
                                 std::vector<std::string> fallback) {
  if (!j.contains(key)) return fallback;
  const Json& v = j.at(key);
  if (!v.is_array() || v.empty())
    throw Error(key_at(where, key) + ": expected a non-empty array of strings");
  std::vector<std::string> out;
  for (const Json& e : v) {
    if (!e.is_string()) throw Error(key_at(where, key) + ": expected strings, got " + e.dump());
    out.push_back(e.get<std::string>());
  }
  return out;
}

bool flag(const Json& j, const std::string& key, const std::string& where, bool fallback) {
  if (!j.contains(key)) return fallback;
  const Json& v = j.at(key);
  if (!v.is_boolean()) throw Error(key_at(where, key) + ": expected true or false, got " + v.dump());
  return v.get<bool>();
}

std::string text(const Json& j, const std::string& key, const std::string& where,
                 std::string fallback) {
  if (!j.contains(key)) return fallback;
  const Json& v = j.at(key);
  if (!v.is_string()) throw Error(key_at(where, key) + ": expected a string, got " + v.dump());
  return v.get<std::string>();
}

// A count in [1, most], as the whole number the file gives.
int whole(const Json& j, const std::string& key, const std::string& where, int fallback,
          int most) {
  const double v = number(j, key, where, fallback);
  if (v != std::floor(v) || v > most) {
    throw Error(key_at(where, key) + ": expected a whole number from 1 to " + std::to_string(most) +
                ", got " + j.at(key).dump());
  }
  return static_cast<int>(v);
}

bool same_file(const std::filesystem::path& a, const std::filesystem::path& b) {
  std::error_code ea, eb;
  const auto ca = std::filesystem::weakly_canonical(a, ea);
  const auto cb = std::filesystem::weakly_canonical(b, eb);
  return !ea && !eb && ca == cb;
}

bool same_damping(const bondgraph::TruckSpec::Damping& a, const bondgraph::TruckSpec::Damping& b) {
  return a.given == b.given && a.eta == b.eta && a.mu_I == b.mu_I && a.E == b.E &&
         a.zeta1 == b.zeta1;
}

// A study sweep's "damping" axis, [the spec's own, a damping] labelled undamped and damped: the
// damping.
bondgraph::TruckSpec::Damping damping_pair(const SweepConfig& s, const bondgraph::SweepFactor& f,
                                           const std::string& where) {
  const auto it = s.damping_axes.find("damping");
  if (f.kind != bondgraph::SweepFactor::Kind::kAxis || f.axis.name != "damping" ||
      f.axis.labels != std::vector<std::string>{"undamped", "damped"} ||
      it == s.damping_axes.end() || it->second.size() != 2 || it->second[0] || !it->second[1]) {
    throw Error(where +
                ": expected the axis {\"damping\": [{\"label\": \"undamped\"}, "
                "{\"label\": \"damped\", ...the damping}]}, the spec's own first");
  }
  return *it->second[1];
}

const SweepConfig::Time* named_time(const SweepConfig& s, const std::string& name) {
  for (const SweepConfig::Time& t : s.time) {
    if (t.name == name) return &t;
  }
  return nullptr;
}

// The study read from its sweep files: what the report says of the grids (classes, speeds,
// road, run lengths, bands, the damping) is what the files say.
void load_study_sweeps(StudyConfig& c, const Json& sweeps, const std::filesystem::path& path) {
  using bondgraph::AxisRole;
  using Kind = bondgraph::SweepFactor::Kind;
  const std::string file = path.string();
  if (!sweeps.is_object() || !sweeps.contains("random"))
    throw Error(file +
                ".sweeps: expected {\"random\": FILE, \"sine\": FILE, \"damping\": FILE} "
                "(sweep files, relative to the study file; random required)");
  check_keys(sweeps, file + ".sweeps", {"random", "sine", "damping"});
  auto load = [&](const char* key) {
    const Json& v = sweeps.at(key);
    if (!v.is_string()) throw Error(file + ".sweeps." + key + ": expected a sweep file's path");
    SweepConfig s = load_sweep(path.parent_path() / v.get<std::string>());
    const std::string f = s.file.string();
    if (!s.spec) throw Error(f + ": a study's sweep is a spec sweep ('spec', not 'model')");
    if (!same_file(s.spec_path, c.spec_path))
      throw Error(f + ".spec: the study '" + file + "' is of the spec '" + c.spec_path.string() +
                  "'; its sweeps must be of it too");
    return s;
  };

  // The random grid: class × speed [km/h] × damping.
  c.random_sweep = load("random");
  const SweepConfig& r = c.random_sweep;
  const std::string rf = r.file.string();
  if (r.spec->road.kind != bondgraph::TruckSpec::Road::Kind::kIso8608)
    throw Error(rf + ".road: the random grid's road is an iso8608 road");
  c.random.road = r.spec->road.iso;
  if (r.factors.size() != 3 || r.factors[0].kind != Kind::kAxis ||
      r.factors[0].axis.role != AxisRole::kRoadClass || r.factors[1].kind != Kind::kAxis ||
      r.factors[1].axis.name != "speed" || r.factors[1].axis.unit != "km/h")
    throw Error(rf +
                ".axes: a study's random grid has the axes road_class, speed [km/h] and "
                "damping, in this order");
  c.random.classes.clear();
  for (const std::string& l : r.factors[0].axis.labels) c.random.classes.push_back(l[0]);
  c.random.speeds_kmh = r.factors[1].axis.values;
  c.random.speeds.clear();
  for (double v : c.random.speeds_kmh) {
    if (!(v > 0.0)) throw Error(rf + ".axes[1].values: expected positive speeds");
    c.random.speeds.push_back(v / 3.6);
  }
  c.damped = damping_pair(r, r.factors[2], rf + ".axes[2]");
  const SweepConfig::Time* paper = named_time(r, "paper");
  if (paper == nullptr)
    throw Error(rf +
                ".results.time: the study reads the run named 'paper' (from rest, as the "
                "paper's)");
  c.random.t_end = paper->t_end.value_or(r.spec->simulation.t_end);
  c.random.dt = paper->dt.value_or(r.spec->simulation.dt);
  c.random.long_t_end = 0.0;
  if (const SweepConfig::Time* longer = named_time(r, "long")) {
    c.random.long_t_end = longer->t_end.value_or(r.spec->simulation.t_end);
    c.random.long_dt = longer->dt.value_or(r.spec->simulation.dt);
    c.random.long_settle = longer->from;
  }
  bool band = false;
  for (const SweepConfig::Spectral& sp : r.spectral) {
    if (sp.name == "iso_band" && sp.weighting == bondgraph::Weighting::kNone && sp.band) {
      c.random.wide_n_min = sp.band->first;
      c.random.wide_n_max = sp.band->second;
      band = true;
    }
  }
  if (!band)
    throw Error(rf +
                ".results.spectral: the study reads the spectral RMS named 'iso_band', with "
                "its band");

  // The sine test: undamped and damped.
  c.sine.enabled = sweeps.contains("sine");
  if (c.sine.enabled) {
    c.sine_sweep = load("sine");
    const SweepConfig& s = *c.sine_sweep;
    const std::string sf = s.file.string();
    if (s.spec->road.kind != bondgraph::TruckSpec::Road::Kind::kSine)
      throw Error(sf + ".road: the sine test's road is a sine (\"type\": \"sine\")");
    if (s.factors.size() != 1) throw Error(sf + ".axes: the sine test has the damping axis only");
    if (!same_damping(damping_pair(s, s.factors[0], sf + ".axes[0]"), c.damped))
      throw Error(sf + ".axes[0]: the damped case is not the random grid's");
    const SweepConfig::Time* steady = named_time(s, "steady");
    if (steady == nullptr)
      throw Error(sf + ".results.time: the study reads the run named 'steady'");
    c.sine.amplitude = s.spec->road.amplitude;
    c.sine.frequency_hz = s.spec->road.frequency_hz;
    c.sine.speed = s.spec->road.speed;
    c.sine.speed_kmh = c.sine.speed * 3.6;
    c.sine.t_end = steady->t_end.value_or(s.spec->simulation.t_end);
    c.sine.dt = steady->dt.value_or(s.spec->simulation.dt);
    if (steady->from != c.sine.t_end / 2.0 || steady->to.value_or(c.sine.t_end) != c.sine.t_end)
      throw Error(sf +
                  ".results.time: the report gives the second half of the run, the window "
                  "[t_end / 2, t_end]");
  }

  // The damping sweep: zeta1 × class, at the grid's top speed.
  c.damping_sweep_zeta1.clear();
  if (sweeps.contains("damping")) {
    c.damping_sweep = load("damping");
    const SweepConfig& d = *c.damping_sweep;
    const std::string df = d.file.string();
    if (d.factors.size() != 2 || d.factors[0].kind != Kind::kAxis ||
        d.factors[0].axis.name != "zeta1" || d.factors[1].kind != Kind::kAxis ||
        d.factors[1].axis.role != AxisRole::kRoadClass ||
        d.factors[1].axis.labels != r.factors[0].axis.labels)
      throw Error(df +
                  ".axes: the damping sweep has the axes zeta1 and road_class (the random "
                  "grid's classes), in this order");
    if (d.spec->road.speed != c.random.speeds.back())
      throw Error(df + ".road.speed_kmh: the damping sweep is at the random grid's top speed");
    c.damping_sweep_zeta1 = d.factors[0].axis.values;
  }
}

}  // namespace

StudyConfig load_study(const std::filesystem::path& path) {
  const Json j = read_json_file(path);
  const std::string file = path.string();
  StudyConfig c;
  check_keys(j, file,
             {"name", "spec", "damped", "damping_sweep_zeta1", "sine", "random", "sweeps",
              "outputs", "comfort_outputs", "plots", "plot_format", "description"});
  if (!j.contains("spec") || !j.at("spec").is_string())
    throw Error(file + ": missing required key 'spec' (the truck spec JSON)");
  c.name = text(j, "name", file + ":", path.stem().string());
  c.spec_path = path.parent_path() / j.at("spec").get<std::string>();
  c.spec = bondgraph::load_truck_spec(c.spec_path.string());
  const bool from_files = j.contains("sweeps");
  for (const char* key : {"damped", "damping_sweep_zeta1", "sine", "random"}) {
    if (from_files && j.contains(key))
      throw Error(key_at(file + ":", key) +
                  ": the study's grids are in the sweep files 'sweeps' names; give it there");
  }
  if (!from_files) {
    if (!j.contains("damped"))
      throw Error(file + ": missing required key 'damped' (the damping of the damped case)");
    c.damped = bondgraph::parse_truck_damping(j.at("damped").dump(), file + ": damped");
    (void)bondgraph::with_damping(c.spec, c.damped);  // zeta1 needs a flexible mode: say so now
    if (j.contains("damping_sweep_zeta1")) {
      const Json& v = j.at("damping_sweep_zeta1");
      if (!v.is_array())
        throw Error(file + ".damping_sweep_zeta1: expected an array of damping ratios");
      c.damping_sweep_zeta1.clear();
      for (const Json& e : v) {
        if (!e.is_number() || !(e.get<double>() >= 0.0))
          throw Error(file + ".damping_sweep_zeta1: expected non-negative numbers");
        c.damping_sweep_zeta1.push_back(e.get<double>());
      }
    }
    if (j.contains("sine")) {
      const Json& s = j.at("sine");
      const std::string w = file + ": sine";
      check_keys(s, w, {"enabled", "amplitude", "frequency_hz", "speed_kmh", "t_end", "dt"});
      c.sine.enabled = flag(s, "enabled", w, true);
      c.sine.amplitude = number(s, "amplitude", w, c.sine.amplitude);
      c.sine.frequency_hz = number(s, "frequency_hz", w, c.sine.frequency_hz);
      c.sine.speed_kmh = number(s, "speed_kmh", w, c.sine.speed_kmh);
      c.sine.speed = c.sine.speed_kmh / 3.6;
      c.sine.t_end = number(s, "t_end", w, c.sine.t_end);
      c.sine.dt = number(s, "dt", w, c.sine.dt);
    }
    c.random.road = c.spec.road.iso;
    if (j.contains("random")) {
      const Json& r = j.at("random");
      const std::string w = file + ": random";
      check_keys(r, w,
                 {"classes", "speeds_kmh", "convention", "length", "harmonics", "seed", "t_end",
                  "dt", "long_t_end", "long_settle", "long_dt", "wide_band"});
      if (r.contains("classes")) {
        c.random.classes.clear();
        for (const std::string& cls : strings(r, "classes", w, {})) {
          if (cls.size() != 1 || cls[0] < 'A' || cls[0] > 'H')
            throw Error(w + ".classes: '" + cls + "' is not a class A to H");
          c.random.classes.push_back(cls[0]);
        }
      }
      if (r.contains("speeds_kmh")) {
        c.random.speeds.clear();
        c.random.speeds_kmh.clear();
        const Json& v = r.at("speeds_kmh");
        if (!v.is_array() || v.empty()) throw Error(w + ".speeds_kmh: expected a non-empty array");
        for (const Json& e : v) {
          if (!e.is_number() || !(e.get<double>() > 0.0))
            throw Error(w + ".speeds_kmh: expected positive numbers");
          c.random.speeds_kmh.push_back(e.get<double>());
          c.random.speeds.push_back(e.get<double>() / 3.6);
        }
      }
      if (r.contains("convention")) {
        const std::string conv =
            r.at("convention").is_string() ? r.at("convention").get<std::string>() : "";
        if (conv != "paper" && conv != "mean")
          throw Error(w + ".convention: expected 'paper' or 'mean'");
        c.random.road.convention = conv == "paper" ? bondgraph::RoadSpec::Convention::kPaper
                                                   : bondgraph::RoadSpec::Convention::kMean;
      }
      c.random.road.length_m = number(r, "length", w, c.random.road.length_m);
      c.random.road.harmonics = whole(r, "harmonics", w, c.random.road.harmonics, 100000);
      const double seed = number(r, "seed", w, static_cast<double>(c.random.road.seed), false);
      if (seed != std::floor(seed) || !(seed < 0x1p64))
        throw Error(w + ".seed: expected a whole number from 0 to 2^64 - 1, got " +
                    r.at("seed").dump());
      c.random.road.seed = static_cast<std::uint64_t>(seed);
      c.random.t_end = number(r, "t_end", w, c.random.t_end);
      c.random.dt = number(r, "dt", w, c.random.dt);
      c.random.long_t_end = number(r, "long_t_end", w, c.random.long_t_end, false);
      c.random.long_settle = number(r, "long_settle", w, c.random.long_settle, false);
      c.random.long_dt = number(r, "long_dt", w, c.random.long_dt);
      if (c.random.long_t_end > 0.0 && c.random.long_t_end <= c.random.long_settle) {
        throw Error(w + ".long_t_end: must exceed long_settle");
      }
      if (r.contains("wide_band")) {
        const Json& b = r.at("wide_band");
        if (!b.is_array() || b.size() != 2 || !b[0].is_number() || !b[1].is_number() ||
            !(b[0].get<double>() > 0.0) || !(b[1].get<double>() > b[0].get<double>())) {
          throw Error(w + ".wide_band: expected [n_min, n_max] in cycles/m with 0 < n_min < n_max");
        }
        c.random.wide_n_min = b[0].get<double>();
        c.random.wide_n_max = b[1].get<double>();
      }
    }
  }  // the inline grids
  c.outputs = strings(j, "outputs", file + ":", c.outputs);
  c.comfort_outputs = strings(j, "comfort_outputs", file + ":", c.comfort_outputs);
  c.plots = flag(j, "plots", file + ":", true);
  c.plot_format = text(j, "plot_format", file + ":", "svg");
  if (c.plot_format != "svg" && c.plot_format != "png" && c.plot_format != "pdf") {
    throw Error(file + ".plot_format: expected 'svg', 'png' or 'pdf'");
  }
  c.file = path;
  c.sweeps_from_files = from_files;
  if (from_files) {
    load_study_sweeps(c, j.at("sweeps"), path);
  } else {
    make_study_sweeps(c, path);
  }
  return c;
}

namespace {

bondgraph::SweepFactor label_factor(std::string name, bondgraph::AxisRole role,
                                    std::vector<std::string> labels) {
  bondgraph::SweepFactor f;
  f.axis.name = std::move(name);
  f.axis.role = role;
  f.axis.labels = std::move(labels);
  return f;
}

bondgraph::SweepFactor value_factor(std::string name, std::string unit,
                                    std::vector<double> values) {
  bondgraph::SweepFactor f;
  f.axis.name = std::move(name);
  f.axis.role = bondgraph::AxisRole::kParameter;
  f.axis.unit = std::move(unit);
  f.axis.values = std::move(values);
  return f;
}

// A spec sweep of the study's spec, with this road.
SweepConfig spec_sweep(const StudyConfig& c, const std::filesystem::path& study_file,
                       const std::string& name, const bondgraph::TruckSpec::Road& road) {
  SweepConfig s;
  s.name = c.name + "-" + name;
  s.file = study_file;
  s.spec_path = c.spec_path;
  s.spec_text = read_text_file(c.spec_path, study_file.string() + ": spec");
  s.spec = c.spec;
  s.spec->road = road;
  s.model_path = c.spec_path;
  s.inputs.emplace_back(c.spec_path, s.spec_text);
  return s;
}

std::vector<std::string> class_labels(const StudyConfig& c) {
  std::vector<std::string> labels;
  for (char cls : c.random.classes) labels.emplace_back(1, cls);
  return labels;
}

}  // namespace

void make_study_sweeps(StudyConfig& c, const std::filesystem::path& study_file) {
  using bondgraph::AxisRole;
  // The random-road grid: class × speed × damping, the first slowest (the order of the tables).
  // A case is the 10 s run from rest, the long run and the spectral RMS of one model.
  bondgraph::TruckSpec::Road road = c.spec.road;
  road.kind = bondgraph::TruckSpec::Road::Kind::kIso8608;
  road.iso = c.random.road;
  SweepConfig r = spec_sweep(c, study_file, "random", road);
  r.factors = {label_factor("road_class", AxisRole::kRoadClass, class_labels(c)),
               value_factor("speed", "km/h", c.random.speeds_kmh),
               label_factor("damping", AxisRole::kParameter, {"undamped", "damped"})};
  r.damping_axes["damping"] = {std::nullopt, c.damped};
  SweepConfig::Time paper;
  paper.name = "paper";
  paper.outputs = c.outputs;
  paper.statistics = {"rms", "peak"};
  paper.t_end = c.random.t_end;
  paper.dt = c.random.dt;
  r.time.push_back(paper);
  if (c.random.long_t_end > 0.0) {
    SweepConfig::Time longer;
    longer.name = "long";
    longer.outputs = c.outputs;
    longer.statistics = {"rms"};
    longer.from = c.random.long_settle;
    longer.to = c.random.long_t_end;
    longer.t_end = c.random.long_t_end;
    longer.dt = c.random.long_dt;
    r.time.push_back(longer);
  }
  const std::pair<double, double> iso_band{c.random.wide_n_min, c.random.wide_n_max};
  auto spectral = [](std::string name, std::vector<std::string> outputs, bool harmonics,
                     std::optional<std::pair<double, double>> band, bondgraph::Weighting w) {
    SweepConfig::Spectral sp;
    sp.name = std::move(name);
    sp.outputs = std::move(outputs);
    sp.harmonics = harmonics;
    sp.band = band;
    sp.weighting = w;
    return sp;
  };
  const auto none = bondgraph::Weighting::kNone;
  r.spectral = {spectral("", c.outputs, false, {}, none),
                spectral("harmonic", c.outputs, true, {}, none),
                spectral("iso_band", c.outputs, false, iso_band, none)};
  if (!c.comfort_outputs.empty()) {
    r.spectral.push_back(spectral("", c.comfort_outputs, false, {}, bondgraph::Weighting::kWk));
    r.spectral.push_back(
        spectral("iso_band", c.comfort_outputs, false, iso_band, bondgraph::Weighting::kWk));
  }
  c.random_sweep = std::move(r);

  // The sine test, undamped and damped.
  if (c.sine.enabled) {
    road = c.spec.road;
    road.kind = bondgraph::TruckSpec::Road::Kind::kSine;
    road.amplitude = c.sine.amplitude;
    road.frequency_hz = c.sine.frequency_hz;
    road.speed = c.sine.speed;
    SweepConfig sine = spec_sweep(c, study_file, "sine", road);
    sine.factors = {label_factor("damping", AxisRole::kParameter, {"undamped", "damped"})};
    sine.damping_axes["damping"] = {std::nullopt, c.damped};
    SweepConfig::Time steady;
    steady.name = "steady";
    steady.outputs = c.outputs;
    steady.statistics = {"rms", "peak"};
    steady.from = c.sine.t_end / 2.0;
    steady.to = c.sine.t_end;
    steady.t_end = c.sine.t_end;
    steady.dt = c.sine.dt;
    sine.time.push_back(steady);
    c.sine_sweep = std::move(sine);
  }

  // The damping sweep (spectral, the headline output at the top speed, the paper's band and the
  // ISO band), beyond the paper: ζ₁ × class.
  if (!c.damping_sweep_zeta1.empty()) {
    road = c.spec.road;
    road.kind = bondgraph::TruckSpec::Road::Kind::kIso8608;
    road.iso = c.random.road;
    road.speed = c.random.speeds.back();
    SweepConfig d = spec_sweep(c, study_file, "damping", road);
    d.factors = {value_factor("zeta1", "", c.damping_sweep_zeta1),
                 label_factor("road_class", AxisRole::kRoadClass, class_labels(c))};
    d.spectral = {spectral("", {c.outputs.front()}, false, {}, none),
                  spectral("iso_band", {c.outputs.front()}, false, iso_band, none)};
    c.damping_sweep = std::move(d);
  }
}

namespace {

// ---------------------------------------------------------------------------------------------
// One model, generated, parsed and derived

struct Built {
  std::string text;
  bondgraph::Model model;
  std::shared_ptr<const bondgraph::EquationSystem> derived;
  [[nodiscard]] const bondgraph::EquationSystem& system() const { return *derived; }
};

// Parses the generated model; derives it unless `same_as` derives the same equations
// (bondgraph::same_equations: the cases differ in their road, which only the inputs read), in
// which case the system is shared, read-only, between the threads.
Built build(const bondgraph::TruckSpec& spec, const std::string& label,
            const Built* same_as = nullptr) {
  std::string text = bondgraph::generate_truck_model(spec);
  bondgraph::SourceManager sources;
  auto model = [&]() {
    try {
      return bondgraph::parse_model(text, label + ".bg", sources);
    } catch (const bondgraph::ModelError& e) {
      throw Error("error: the generated model '" + label + "' does not parse (a generator bug):\n" +
                  sources.render(e.diagnostics()));
    }
  }();
  if (same_as != nullptr && bondgraph::same_equations(model, same_as->model))
    return Built{std::move(text), std::move(model), same_as->derived};
  bondgraph::DerivationOptions d;
  d.outputs = model.outputs;
  const bondgraph::CausalityResult r = bondgraph::assign_causality(model.graph);
  if (r.has_conflicts())
    throw Error("error: the generated model '" + label + "' has causality conflicts");
  auto system = std::make_shared<const bondgraph::EquationSystem>(
      bondgraph::derive_equations(model.graph, r, d));
  return Built{std::move(text), std::move(model), std::move(system)};
}

bondgraph::ModalAnalysis modal_analysis_weighted(const bondgraph::EquationSystem& s) {
  bondgraph::ModalOptions o;
  o.state_weights = bondgraph::storage_weights(s);
  return bondgraph::modal_analysis(s.linear(), o);
}

std::size_t output_index(const bondgraph::EquationSystem& s, const std::string& name) {
  for (std::size_t k = 0; k < s.outputs().size(); ++k) {
    if (s.outputs()[k].name == name) return k;
  }
  std::vector<std::string> names;
  for (const auto& o : s.outputs()) names.push_back(o.name);
  std::string msg =
      "error: the study asks for output '" + name + "', which the model does not have";
  if (auto m = bondgraph::closest_match(name, names)) msg += "; did you mean '" + *m + "'?";
  throw Error(msg);
}

struct TimeRun {
  bool ok = true;
  std::string message;
  std::vector<double> rms;   // per study output
  std::vector<double> peak;  // max |y|
  std::vector<double> time;
  std::vector<std::vector<double>> series;  // per study output (kept only when asked)
  long steps = 0;
};

// ---------------------------------------------------------------------------------------------
// The cases

struct RandomCase {
  char road_class = 'A';
  double speed = 0.0;
  bool damped = false;
  TimeRun paper;                      // 10 s from rest, as the paper
  TimeRun longer;                     // long run, RMS after the settling time
  std::vector<double> spectral;       // integral over the road's band
  std::vector<double> harmonic;       // exact steady state of the same harmonic road
  std::vector<double> wide;           // integral over the ISO classification band
  std::vector<double> weighted;       // Wk, integral over the road's band (comfort outputs)
  std::vector<double> weighted_wide;  // Wk, ISO band
};

struct SineCase {
  bool damped = false;
  TimeRun run;
};

std::string fmt(double x, int digits = 4) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*g", digits, x);
  return buf;
}

std::string fixed(double x, int decimals) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, x);
  return buf;
}

double reduction_percent(double undamped, double damped) {
  return undamped > 0.0 ? 100.0 * (undamped - damped) / undamped : 0.0;
}

std::string kmh(double speed) {
  return fmt(speed * 3.6, 4);
}

// The study's cases run on the sweep module (bondgraph/sweep.hpp), as `bgsim sweep` runs its
// own: each set of cases is a SweepPlan, each case an evaluation of a SweepEvaluator, and
// run_sweep the one thread pool. The numbers of a case come back as the columns of its row;
// what is not a number (a run's solver message, the series the plots draw) is left by the
// evaluator in the case's own slot of `extras`, which only the thread running the case writes.
struct RunExtras {
  bool ok = true;
  std::string message;
  std::vector<double> time;
  std::vector<std::vector<double>> series;
};

// The bar of run_parallel before it: cases done over all the study's plans, on a terminal.
class StudyProgress {
 public:
  StudyProgress(bool shown, std::size_t total)
      : shown_(shown && ::isatty(STDERR_FILENO) != 0), total_(total) {}
  StudyProgress(const StudyProgress&) = delete;
  StudyProgress& operator=(const StudyProgress&) = delete;
  // The callback of one plan's run (called under run_sweep's lock): its cases after the ones
  // of the plans run before it.
  std::function<void(std::size_t, std::size_t)> callback() {
    if (!shown_) return {};
    const std::size_t offset = done_;
    return [this, offset](std::size_t done, std::size_t) {
      done_ = offset + done;
      const int width = 40;
      const auto filled = static_cast<int>(width * done_ / total_);
      std::fprintf(
          stderr, "\r  [%s%s] %zu/%zu", std::string(static_cast<std::size_t>(filled), '#').c_str(),
          std::string(static_cast<std::size_t>(width - filled), ' ').c_str(), done_, total_);
      std::fflush(stderr);
    };
  }
  ~StudyProgress() {
    if (shown_ && done_ > 0) std::fprintf(stderr, "\n");
  }

 private:
  bool shown_;
  std::size_t total_;
  std::size_t done_ = 0;
};

// Runs every case of `plan`; a case that failed (a model that does not build: a generator bug)
// fails the study with its error, the first in case order.
bondgraph::SweepTable run_cases(const bondgraph::SweepPlan& plan,
                                const bondgraph::SweepEvaluator& evaluator, unsigned jobs,
                                StudyProgress& progress, bool failure_is_error) {
  bondgraph::SweepRunOptions o;
  o.threads = jobs;
  o.progress = progress.callback();
  bondgraph::SweepTable table = bondgraph::run_sweep(plan, evaluator, o);
  for (const bondgraph::SweepRow& row : table.rows) {
    if (!row.ok && failure_is_error)
      throw Error("error: case " + std::to_string(row.index) + ": " + row.error);
  }
  return table;
}

// The columns of a study sweep's table by name: the report reads OUT + SUFFIX for its outputs.
class TableColumns {
 public:
  TableColumns(const std::vector<bondgraph::ResultColumn>& columns, const SweepConfig& sweep)
      : columns_(columns), sweep_(sweep) {}
  // Throws, naming the sweep file, unless the table has OUT + SUFFIX for every output.
  void check(const std::vector<std::string>& outputs, const std::string& suffix) const {
    for (const std::string& o : outputs) (void)column(o + suffix);
  }
  [[nodiscard]] std::vector<double> values(const bondgraph::SweepRow& row,
                                           const std::vector<std::string>& outputs,
                                           const std::string& suffix) const {
    std::vector<double> out;
    for (const std::string& o : outputs) out.push_back(row.values.at(column(o + suffix)));
    return out;
  }

 private:
  [[nodiscard]] std::size_t column(const std::string& name) const {
    for (std::size_t k = 0; k < columns_.size(); ++k) {
      if (columns_[k].name == name) return k;
    }
    throw Error("error: " + sweep_.file.string() + ": the study reads the column '" + name +
                "', which the sweep '" + sweep_.name + "' does not give");
  }
  const std::vector<bondgraph::ResultColumn>& columns_;
  const SweepConfig& sweep_;
};

// Writes every file of the results folder into `dir`.
class Folder {
 public:
  explicit Folder(std::filesystem::path dir) : dir_(std::move(dir)) {}
  void write(const std::string& name, const std::string& text) {
    if (!write_atomically(dir_ / name, text))
      throw Error("error: cannot write '" + (dir_ / name).string() + "'");
    files_.push_back(name);
  }
  // Figures are queued and drawn together by finish(), in one gnuplot process.
  void draw(const std::string& name, const Figure& figure) {
    const std::string err = plots_.add(figure, dir_ / name);
    if (!err.empty()) throw Error("error: " + err);
    files_.push_back(name);
  }
  void finish() {
    const std::string err = plots_.draw();
    if (!err.empty()) throw Error("error: " + err);
  }
  [[nodiscard]] const std::filesystem::path& dir() const { return dir_; }

 private:
  std::filesystem::path dir_;
  std::vector<std::string> files_;
  PlotBatch plots_;
};

}  // namespace

int run_study(const StudyConfig& config, const StudyOptions& options) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  // The sweeps run are what the configuration says now: a program may have changed its fields
  // since load_study (tests/bench/truck_bench.cpp runs the grid alone). Inline grids are made
  // again from the fields; the grids of sweep files lose the parts switched off.
  StudyConfig c = config;
  if (!c.sweeps_from_files) make_study_sweeps(c, c.file);
  if (!c.sine.enabled) c.sine_sweep.reset();
  if (c.damping_sweep_zeta1.empty()) c.damping_sweep.reset();
  if (!(c.random.long_t_end > 0.0)) {
    std::erase_if(c.random_sweep.time, [](const SweepConfig::Time& t) { return t.name == "long"; });
  }
  const unsigned jobs =
      options.jobs != 0 ? options.jobs : std::max(1U, std::thread::hardware_concurrency());

  // The two models: the spec as given (undamped in the paper's spec) and with the study's damping.
  bondgraph::TruckSpec undamped_spec = c.spec;
  const bondgraph::TruckSpec damped_spec = bondgraph::with_damping(c.spec, c.damped);
  const bondgraph::FreeFreeBeam beam = bondgraph::truck_beam(c.spec);

  auto with_road = [&](bondgraph::TruckSpec spec, char cls, double speed) {
    spec.road.kind = bondgraph::TruckSpec::Road::Kind::kIso8608;
    spec.road.iso = c.random.road;
    spec.road.iso.road_class = cls;
    spec.road.speed = speed;
    return spec;
  };

  // Output indices, checked once on a model of the spec.
  const Built probe =
      build(with_road(undamped_spec, 'A', c.random.speeds.front()), c.name + "-probe");
  std::vector<std::size_t> outputs, comfort;
  for (const auto& name : c.outputs) outputs.push_back(output_index(probe.system(), name));
  for (const auto& name : c.comfort_outputs) comfort.push_back(output_index(probe.system(), name));
  const std::size_t headline = outputs.front();

  // Modal analysis of both models.
  const bondgraph::ModalAnalysis modes_undamped = modal_analysis_weighted(probe.system());
  const Built probe_damped =
      build(with_road(damped_spec, 'A', c.random.speeds.front()), c.name + "-probe-damped");
  const bondgraph::ModalAnalysis modes_damped = modal_analysis_weighted(probe_damped.system());

  // The study's sweeps (make_study_sweeps, or the files its "sweeps" names), run as `bgsim sweep`
  // runs a sweep file: its plan (sweep_plan), the model evaluator of its spec (generated per
  // case), run_sweep. The series the plots draw are taken from the runs themselves
  // (SeriesRequest), each into its case's slot.
  const bool long_runs = c.random.long_t_end > 0.0;
  const bondgraph::SweepPlan grid_plan = sweep_plan(c.random_sweep);
  std::vector<RunExtras> grid_extras(grid_plan.size());
  SeriesRequest grid_series;
  grid_series.wanted = [&](const bondgraph::SweepCase& sc, std::size_t time_result) {
    // The showcase: the first class at the top speed, the 10 s run.
    return time_result == 0 && sc.label(0)[0] == c.random.classes.front() &&
           sc.values[1] == c.random.speeds_kmh.back();
  };
  grid_series.take = [&](const bondgraph::SweepCase& sc, std::size_t, std::vector<double>&& t,
                         std::vector<std::vector<double>>&& y) {
    grid_extras[sc.index].time = std::move(t);
    grid_extras[sc.index].series = std::move(y);
  };
  const ModelEvaluator grid_cases = make_model_evaluator(c.random_sweep, grid_plan, grid_series);
  const TableColumns gc(grid_cases.evaluator.columns, c.random_sweep);
  for (const char* suffix : {".rms_paper", ".peak_paper", ".spectral_rms", ".spectral_rms_harmonic",
                             ".spectral_rms_iso_band"})
    gc.check(c.outputs, suffix);
  if (long_runs) gc.check(c.outputs, ".rms_long");
  for (const char* suffix : {".spectral_rms_wk", ".spectral_rms_wk_iso_band"})
    gc.check(c.comfort_outputs, suffix);

  std::optional<bondgraph::SweepPlan> sine_plan;
  std::optional<ModelEvaluator> sine_cases;
  std::vector<RunExtras> sine_extras;
  if (c.sine_sweep) {
    sine_plan.emplace(sweep_plan(*c.sine_sweep));
    sine_extras.resize(sine_plan->size());
    SeriesRequest series;
    series.wanted = [](const bondgraph::SweepCase&, std::size_t) { return true; };
    series.take = [&](const bondgraph::SweepCase& sc, std::size_t, std::vector<double>&& t,
                      std::vector<std::vector<double>>&& y) {
      sine_extras[sc.index].time = std::move(t);
      sine_extras[sc.index].series = std::move(y);
    };
    sine_cases.emplace(make_model_evaluator(*c.sine_sweep, *sine_plan, series));
    const TableColumns sc(sine_cases->evaluator.columns, *c.sine_sweep);
    sc.check(c.outputs, ".rms_steady");
    sc.check(c.outputs, ".peak_steady");
  }

  StudyProgress progress(options.progress, grid_plan.size() + (sine_plan ? sine_plan->size() : 0));
  const bondgraph::SweepTable grid_table =
      run_cases(grid_plan, grid_cases.evaluator, jobs, progress, false);
  std::vector<RandomCase> grid;
  for (const bondgraph::SweepRow& row : grid_table.rows) {
    RandomCase rc;
    rc.road_class = grid_table.axes[0].labels.at(static_cast<std::size_t>(row.point[0]))[0];
    rc.speed = row.point[1] / 3.6;  // the axis is in km/h
    rc.damped = row.point[2] != 0.0;
    rc.paper.ok = row.ok;
    rc.paper.message = row.error;
    rc.paper.rms = gc.values(row, c.outputs, ".rms_paper");
    rc.paper.peak = gc.values(row, c.outputs, ".peak_paper");
    rc.paper.time = std::move(grid_extras[row.index].time);
    rc.paper.series = std::move(grid_extras[row.index].series);
    if (long_runs) rc.longer.rms = gc.values(row, c.outputs, ".rms_long");
    rc.spectral = gc.values(row, c.outputs, ".spectral_rms");
    rc.harmonic = gc.values(row, c.outputs, ".spectral_rms_harmonic");
    rc.wide = gc.values(row, c.outputs, ".spectral_rms_iso_band");
    rc.weighted = gc.values(row, c.comfort_outputs, ".spectral_rms_wk");
    rc.weighted_wide = gc.values(row, c.comfort_outputs, ".spectral_rms_wk_iso_band");
    grid.push_back(std::move(rc));
  }
  std::vector<SineCase> sine;
  if (sine_plan) {
    const bondgraph::SweepTable sine_table =
        run_cases(*sine_plan, sine_cases->evaluator, jobs, progress, false);
    const TableColumns sc(sine_cases->evaluator.columns, *c.sine_sweep);
    for (const bondgraph::SweepRow& row : sine_table.rows) {
      TimeRun run;
      run.ok = row.ok;
      run.message = row.error;
      run.rms = sc.values(row, c.outputs, ".rms_steady");
      run.peak = sc.values(row, c.outputs, ".peak_steady");
      run.time = std::move(sine_extras[row.index].time);
      run.series = std::move(sine_extras[row.index].series);
      sine.push_back({row.point[0] != 0.0, std::move(run)});
    }
  }
  const std::size_t time_runs = grid.size() * (long_runs ? 2 : 1) + sine.size();
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();

  // Damping sweep (spectral, headline output, the paper's band and the ISO band), beyond the
  // paper: ζ₁ × class, each point's model derived once for its classes.
  struct SweepRow {
    double zeta1, eta;
    std::vector<double> rms, wide;  // per class at the top speed
  };
  std::vector<SweepRow> sweep;
  if (c.damping_sweep) {
    const bondgraph::SweepPlan damping_plan = sweep_plan(*c.damping_sweep);
    const ModelEvaluator damping_cases = make_model_evaluator(*c.damping_sweep, damping_plan);
    const TableColumns dc(damping_cases.evaluator.columns, *c.damping_sweep);
    dc.check({c.outputs.front()}, ".spectral_rms");
    dc.check({c.outputs.front()}, ".spectral_rms_iso_band");
    StudyProgress quiet(false, 0);  // seconds of work: not worth a bar
    const bondgraph::SweepTable damping_table =
        run_cases(damping_plan, damping_cases.evaluator, jobs, quiet, true);
    const std::vector<std::string> head = {c.outputs.front()};
    const std::size_t n = c.random.classes.size();
    for (std::size_t i = 0; i * n < damping_table.rows.size(); ++i) {
      bondgraph::TruckSpec::Damping d;
      d.given = bondgraph::TruckSpec::Damping::Given::kZeta1;
      d.zeta1 = damping_table.rows[i * n].point[0];
      SweepRow r{d.zeta1, bondgraph::with_damping(c.spec, d).damping.eta, {}, {}};
      for (std::size_t k = 0; k < n; ++k) {
        const bondgraph::SweepRow& row = damping_table.rows[i * n + k];
        r.rms.push_back(dc.values(row, head, ".spectral_rms").front());
        r.wide.push_back(dc.values(row, head, ".spectral_rms_iso_band").front());
      }
      sweep.push_back(std::move(r));
    }
  }

  bool failed = false;
  for (const RandomCase& rc : grid) failed = failed || !rc.paper.ok || !rc.longer.ok;
  for (const SineCase& sc : sine) failed = failed || !sc.run.ok;

  // ------------------------------------------------------------------------------------------
  // Files, built in a sibling folder and renamed into place at the end.
  const std::filesystem::path target = options.output_dir;
  const std::filesystem::path tmp = target.string() + ".tmp" + std::to_string(::getpid());
  remove_stale_temporaries(target);  // what killed runs of the study left
  std::error_code ec;
  std::filesystem::remove_all(tmp, ec);
  if (!std::filesystem::create_directories(tmp, ec) || ec) {
    std::cerr << "bgsim: error: cannot create '" << tmp.string() << "'\n";
    return 4;
  }
  const Temporary removed_on_interrupt(tmp);  // Ctrl-C leaves no half-built folder
  try {
    Folder out(tmp);
    out.write("model-undamped.bg", probe.text);
    out.write("model-damped.bg", probe_damped.text);

    // Modes.
    {
      std::string csv =
          "model,index,frequency_hz,damped_frequency_hz,damping_ratio,dominant_state\n";
      for (int m = 0; m < 2; ++m) {
        const auto& ma = m == 0 ? modes_undamped : modes_damped;
        const auto& sys = m == 0 ? probe.system() : probe_damped.system();
        for (std::size_t i = 0; i < ma.modes.size(); ++i) {
          const auto& mode = ma.modes[i];
          csv += std::string(m == 0 ? "undamped" : "damped") + "," + std::to_string(i + 1) + "," +
                 fmt(mode.natural_frequency_hz, 8) + "," + fmt(mode.damped_frequency_hz, 8) + "," +
                 fmt(mode.damping_ratio, 6) + "," + sys.states()[mode.dominant_state].name + "\n";
        }
      }
      out.write("modes.csv", csv);
    }

    // Random grid.
    {
      std::string csv =
          "class,speed_kmh,damping,output,rms_time_paper,peak_time_paper,rms_time_long,rms_"
          "spectral,"
          "rms_harmonic,rms_spectral_iso_band\n";
      for (const RandomCase& rc : grid) {
        for (std::size_t k = 0; k < outputs.size(); ++k) {
          csv += std::string(1, rc.road_class) + "," + kmh(rc.speed) + "," +
                 (rc.damped ? "damped" : "undamped") + "," + c.outputs[k] + "," +
                 fmt(rc.paper.rms[k], 8) + "," + fmt(rc.paper.peak[k], 8) + "," +
                 (rc.longer.rms.empty() ? "" : fmt(rc.longer.rms[k], 8)) + "," +
                 fmt(rc.spectral[k], 8) + "," + fmt(rc.harmonic[k], 8) + "," + fmt(rc.wide[k], 8) +
                 "\n";
        }
      }
      out.write("random_grid.csv", csv);
      std::string comfort_csv =
          "class,speed_kmh,damping,output,wk_rms,comfort,wk_rms_iso_band,comfort_iso_band\n";
      for (const RandomCase& rc : grid) {
        for (std::size_t k = 0; k < comfort.size(); ++k) {
          comfort_csv += std::string(1, rc.road_class) + "," + kmh(rc.speed) + "," +
                         (rc.damped ? "damped" : "undamped") + "," + c.comfort_outputs[k] + "," +
                         fmt(rc.weighted[k], 8) + "," +
                         bondgraph::comfort_reaction(rc.weighted[k]) + "," +
                         fmt(rc.weighted_wide[k], 8) + "," +
                         bondgraph::comfort_reaction(rc.weighted_wide[k]) + "\n";
        }
      }
      out.write("comfort.csv", comfort_csv);
    }
    if (!sine.empty()) {
      std::string csv = "damping,output,rms_steady,peak_steady\n";
      for (const SineCase& sc : sine) {
        for (std::size_t k = 0; k < outputs.size(); ++k) {
          csv += std::string(sc.damped ? "damped" : "undamped") + "," + c.outputs[k] + "," +
                 fmt(sc.run.rms[k], 8) + "," + fmt(sc.run.peak[k], 8) + "\n";
        }
      }
      out.write("sine.csv", csv);
    }
    {
      std::string csv = "zeta1,eta_s";
      for (char cls : c.random.classes) csv += std::string(",rms_") + cls + ",rms_iso_band_" + cls;
      csv += "\n";
      for (const SweepRow& r : sweep) {
        csv += fmt(r.zeta1, 6) + "," + fmt(r.eta, 6);
        for (std::size_t i = 0; i < r.rms.size(); ++i)
          csv += "," + fmt(r.rms[i], 8) + "," + fmt(r.wide[i], 8);
        csv += "\n";
      }
      out.write("damping_sweep.csv", csv);
    }

    // Plots.
    std::vector<std::string> figures;
    const std::string ext = "." + c.plot_format;
    if (c.plots) {
      // Road profiles per class, as time signals at each speed (the paper's Figs. 4-7).
      for (char cls : c.random.classes) {
        bondgraph::RoadSpec rs = c.random.road;
        rs.road_class = cls;
        const bondgraph::RoadProfile road(rs);
        Figure fig;
        fig.title = std::string("ISO 8608 class ") + cls + " road under the front axle (seed " +
                    std::to_string(rs.seed) + ")";
        fig.panel_height = 170;
        for (double v : c.random.speeds) {
          Series s{kmh(v) + " km/h", {}, {}};
          for (double t = 0.0; t <= c.random.t_end + 1e-9; t += 0.01) {
            s.x.push_back(t);
            s.y.push_back(road.height(v * t));
          }
          fig.panels.push_back({"", "time [s]", "height [m]", false, false, {s}});
        }
        const std::string name = std::string("road_class_") + cls + ext;
        out.draw(name, fig);
        figures.push_back(name);
      }
      // RMS against speed per class.
      for (int band = 0; band < 2; ++band) {
        Figure fig;
        fig.title = std::string("RMS ") + c.outputs.front() +
                    (band == 0 ? " (the paper's road band)"
                               : " (ISO band " + fmt(c.random.wide_n_min) + "-" +
                                     fmt(c.random.wide_n_max) + " cycles/m, spectral)");
        fig.panel_height = 260;
        for (char cls : c.random.classes) {
          Panel p{std::string("class ") + cls, "speed [km/h]", "RMS [m/s^2]", false, false, {}};
          for (bool damped : {false, true}) {
            Series time_series{
                std::string(damped ? "damped" : "undamped") + ", time domain 10 s", {}, {}};
            Series spec_series{std::string(damped ? "damped" : "undamped") + ", spectral", {}, {}};
            for (const RandomCase& rc : grid) {
              if (rc.road_class != cls || rc.damped != damped) continue;
              time_series.x.push_back(rc.speed * 3.6);
              time_series.y.push_back(rc.paper.rms[0]);
              spec_series.x.push_back(rc.speed * 3.6);
              spec_series.y.push_back(band == 0 ? rc.spectral[0] : rc.wide[0]);
            }
            if (band == 0) p.series.push_back(time_series);
            p.series.push_back(spec_series);
          }
          fig.panels.push_back(p);
        }
        const std::string name =
            std::string(band == 0 ? "rms_vs_speed" : "rms_vs_speed_iso_band") + ext;
        out.draw(name, fig);
        figures.push_back(name);
      }
      // Acceleration over time, showcase case.
      for (const RandomCase& rc : grid) {
        if (rc.paper.series.empty() || rc.damped) continue;
        const RandomCase* damped = nullptr;
        for (const RandomCase& other : grid) {
          if (other.damped && other.road_class == rc.road_class && other.speed == rc.speed)
            damped = &other;
        }
        Figure fig;
        fig.title =
            std::string("Class ") + rc.road_class + " at " + kmh(rc.speed) + " km/h, from rest";
        fig.panel_height = 230;
        for (std::size_t k = 0; k < std::min<std::size_t>(2, outputs.size()); ++k) {
          Panel p{c.outputs[k],
                  "time [s]",
                  c.outputs[k] + (c.outputs[k] == "pitch.acc" ? " [rad/s^2]" : " [m/s^2]"),
                  false,
                  false,
                  {}};
          p.series.push_back({"undamped", rc.paper.time, rc.paper.series[k]});
          if (damped != nullptr && !damped->paper.series.empty())
            p.series.push_back({"damped", damped->paper.time, damped->paper.series[k]});
          fig.panels.push_back(p);
        }
        out.draw("acceleration_random" + ext, fig);
        figures.push_back("acceleration_random" + ext);
      }
      if (!sine.empty()) {
        Figure fig;
        fig.title = "Sine test (" + fmt(c.sine.amplitude) + " m, " + fmt(c.sine.frequency_hz) +
                    " Hz), last 0.2 s";
        fig.panel_height = 230;
        for (std::size_t k = 0; k < std::min<std::size_t>(2, outputs.size()); ++k) {
          Panel p{c.outputs[k], "time [s]", c.outputs[k], false, false, {}};
          for (const SineCase& sc : sine) {
            Series s{sc.damped ? "damped" : "undamped", {}, {}};
            for (std::size_t i = 0; i < sc.run.time.size(); ++i) {
              if (sc.run.time[i] < c.sine.t_end - 0.2) continue;
              s.x.push_back(sc.run.time[i]);
              s.y.push_back(sc.run.series[k][i]);
            }
            p.series.push_back(s);
          }
          fig.panels.push_back(p);
        }
        out.draw("acceleration_sine" + ext, fig);
        figures.push_back("acceleration_sine" + ext);
      }
      // Output PSD of the headline at the top speed, first class.
      {
        const Built und = build(
            with_road(undamped_spec, c.random.classes.front(), c.random.speeds.back()), "psd",
            &probe);
        const Built dam = build(
            with_road(damped_spec, c.random.classes.front(), c.random.speeds.back()), "psd",
            &probe_damped);
        const bondgraph::LinearModel und_head = select_outputs(und.system().linear(), {headline});
        const bondgraph::LinearModel dam_head = select_outputs(dam.system().linear(), {headline});
        std::vector<double> f;
        for (int k = 0; k <= 500; ++k)
          f.push_back(0.1 * std::pow(2000.0, k / 500.0));  // 0.1 to 200 Hz
        RoadCase rcase;
        rcase.band = std::pair{c.random.wide_n_min, c.random.wide_n_max};
        Figure fig;
        fig.title = std::string("PSD of ") + c.outputs.front() + ", class " +
                    c.random.classes.front() + " at " + kmh(c.random.speeds.back()) +
                    " km/h (ISO band)";
        Panel p{"", "frequency [Hz]", "PSD [(m/s^2)^2/Hz]", true, true, {}};
        p.series.push_back(
            {"undamped", f, random_road_rms(und.model, und.system(), rcase, f, &und_head).psd[0]});
        p.series.push_back(
            {"damped", f, random_road_rms(dam.model, dam.system(), rcase, f, &dam_head).psd[0]});
        fig.panels.push_back(p);
        out.draw("psd" + ext, fig);
        figures.push_back("psd" + ext);
      }
    }

    // ----------------------------------------------------------------------------------------
    // The report.
    std::ostringstream r;
    const auto& sim = c.spec.simulation;
    r << "# " << c.name << ": flexible truck chassis on ISO 8608 roads\n\n";
    r << "Generated by `bgsim study` from `" << c.spec_path.filename().string() << "` in "
      << fixed(seconds, 2) << " s on " << jobs << " thread" << (jobs == 1 ? "" : "s")
      << ". The physics, the readings of the paper and the comparison are "
      << "explained in `docs/truck-study.md`; every number below is computed, none is copied.\n\n";
    r << "## Model\n\n";
    r << "- Beam: free-free " << bondgraph::to_string(c.spec.beam.theory)
      << ", L = " << fmt(c.spec.beam.length) << " m, M = " << fmt(c.spec.beam.mass)
      << " kg, J = " << fmt(c.spec.pitch_inertia) << " kg m², EI = " << fmt(c.spec.beam.EI)
      << " N m², " << c.spec.modes << " flexible modes.\n";
    r << "- Suspensions:";
    for (const auto& s : c.spec.suspensions)
      r << " " << s.name << " at " << fmt(s.x) << " m (k " << fmt(s.k) << " N/m, c " << fmt(s.c)
        << " N s/m);";
    r << " road velocity straight into spring and damper (paper Eqs. 31–32) unless the spec adds a "
         "wheel and tyre.\n";
    r << "- Undamped: η = " << fmt(c.spec.damping.eta)
      << " s. Damped: η = " << fmt(damped_spec.damping.eta, 6) << " s";
    if (c.damped.given == bondgraph::TruckSpec::Damping::Given::kZeta1)
      r << " (ζ₁ = " << fmt(c.damped.zeta1) << " on the first flexible mode)";
    r << "; ζ_n = η ω_n / 2.\n";
    if (choose_exact_run(probe.model, probe.system(), false).inputs) {
      r << "- Time domain: exact, the model being linear and its road a sum of harmonics "
           "(the matrix exponential over the output step, each harmonic by its particular "
           "solution; no solver tolerance); the time-domain runs start from rest (zero initial "
           "state), as the paper's.\n";
    } else {
      r << "- Solver " << sim.solver << ", rtol " << fmt(sim.rtol) << ", atol " << fmt(sim.atol)
        << "; the time-domain runs start from rest (zero initial state), as the paper's.\n";
    }
    r << "- Models: [model-undamped.bg](model-undamped.bg), "
         "[model-damped.bg](model-damped.bg).\n\n";

    r << "## Modes\n\n";
    r << "| mode (dominant state) | bare beam f_n [Hz] | on suspensions, undamped: f_n [Hz] (ζ) | "
         "damped: f_n [Hz] (ζ) | paper [Hz] |\n"
         "|---|---|---|---|---|\n";
    const std::vector<std::string> paper_modes = {"34.4", "86.89", "174.8"};
    for (const auto& mu : modes_undamped.modes) {
      const std::string state = probe.system().states()[mu.dominant_state].name;
      // Flexible mode n dominates through its momentum p_mode<n>.
      int n = 0;
      if (state.rfind("p_mode", 0) == 0 || state.rfind("q_mode", 0) == 0)
        n = std::atoi(state.c_str() + 6);
      r << "| " << state << " | "
        << (n >= 1 && static_cast<std::size_t>(n) <= beam.modes().size()
                ? fixed(beam.modes()[static_cast<std::size_t>(n - 1)].frequency_hz(), 3)
                : "—")
        << " | " << fixed(mu.natural_frequency_hz, 3) << " (" << fixed(mu.damping_ratio, 4)
        << ") | ";
      for (const auto& md : modes_damped.modes) {
        if (probe_damped.system().states()[md.dominant_state].name == state) {
          r << fixed(md.natural_frequency_hz, 3) << " (" << fixed(md.damping_ratio, 4) << ")";
          break;
        }
      }
      r << " | "
        << (n >= 1 && static_cast<std::size_t>(n) <= paper_modes.size()
                ? paper_modes[static_cast<std::size_t>(n - 1)]
                : "—")
        << " |\n";
    }
    r << "\nThe dominant state of each mode is in [modes.csv](modes.csv). The paper's frequencies "
         "do not follow from its "
         "Table 1 (see docs/truck-study.md).\n\n";

    if (!sine.empty()) {
      r << "## Sine test (paper Eqs. 39–40)\n\n";
      r << "Road height A(1 − cos ωt) under the front axle, A = " << fmt(c.sine.amplitude)
        << " m, f = " << fmt(c.sine.frequency_hz)
        << " Hz (ω = 2πf = " << fmt(2.0 * std::numbers::pi * c.sine.frequency_hz)
        << " rad/s), so the road velocity is Aω sin ωt; the rear axle delayed by the wheelbase at "
        << kmh(c.sine.speed) << " km/h; " << fmt(c.sine.t_end)
        << " s from rest; RMS and peak over the second half (steady state).\n\n";
      r << "| output | undamped RMS | damped RMS | reduction | undamped peak | damped peak | "
           "reduction |\n|---|---|---|---|---|---|---|\n";
      for (std::size_t k = 0; k < outputs.size(); ++k) {
        const TimeRun& u = sine[0].run;
        const TimeRun& d = sine[1].run;
        r << "| " << c.outputs[k] << " | " << fmt(u.rms[k]) << " | " << fmt(d.rms[k]) << " | "
          << fixed(reduction_percent(u.rms[k], d.rms[k]), 1) << " % | " << fmt(u.peak[k]) << " | "
          << fmt(d.peak[k]) << " | " << fixed(reduction_percent(u.peak[k], d.peak[k]), 1)
          << " % |\n";
      }
      r << "\nThe paper reports 12–15 % lower vertical and up to 20 % lower pitch acceleration "
           "with damping, at 0.8 m/s² undamped.\n\n";
    }

    r << "## Random roads: RMS " << c.outputs.front() << " [m/s²]\n\n";
    r << "ISO 8608 by harmonic superposition (paper Eq. 49), convention '"
      << (c.random.road.convention == bondgraph::RoadSpec::Convention::kPaper
              ? "paper (class upper bound)"
              : "mean")
      << "', road length " << fmt(c.random.road.length_m) << " m, "
      << bondgraph::road_harmonics(c.random.road) << " harmonics (band "
      << fmt(1.0 / c.random.road.length_m) << "–"
      << fmt(bondgraph::road_harmonics(c.random.road) / c.random.road.length_m)
      << " cycles/m), seed "
      << c.random.road.seed << ". Time domain: " << fmt(c.random.t_end)
      << " s from rest (the paper's runs)";
    if (c.random.long_t_end > 0.0)
      r << " and " << fmt(c.random.long_t_end) << " s with the first " << fmt(c.random.long_settle)
        << " s left out";
    r << ". Spectral: the exact stationary RMS over the same band from H(jω), the road PSD and the "
         "axle delay; "
         "harmonic: the exact steady state of this very road (sum over its harmonics).\n\n";
    r << "| class | km/h | undamped 10 s | damped 10 s | reduction | undamped long | undamped "
         "spectral | undamped harmonic | damped spectral | reduction (spectral) |\n"
         "|---|---|---|---|---|---|---|---|---|---|\n";
    auto find_case = [&](char cls, double v, bool damped) -> const RandomCase& {
      for (const RandomCase& rc : grid) {
        if (rc.road_class == cls && rc.speed == v && rc.damped == damped) return rc;
      }
      throw Error("internal: missing case");
    };
    for (char cls : c.random.classes) {
      for (double v : c.random.speeds) {
        const RandomCase& u = find_case(cls, v, false);
        const RandomCase& d = find_case(cls, v, true);
        r << "| " << cls << " | " << kmh(v) << " | " << fixed(u.paper.rms[0], 4) << " | "
          << fixed(d.paper.rms[0], 4) << " | "
          << fixed(reduction_percent(u.paper.rms[0], d.paper.rms[0]), 1) << " % | "
          << (u.longer.rms.empty() ? "—" : fixed(u.longer.rms[0], 4)) << " | "
          << fixed(u.spectral[0], 4) << " | " << fixed(u.harmonic[0], 4) << " | "
          << fixed(d.spectral[0], 4) << " | "
          << fixed(reduction_percent(u.spectral[0], d.spectral[0]), 1) << " % |\n";
      }
    }
    r << "\nPaper (Fig. 11, class A = H1): 0.25 m/s² at 40 km/h and 0.65 at 100 km/h undamped, "
         "0.22 and 0.58 damped; damping lowers the "
         "peak by about 10, 5, 7, 5 % on classes A, B, C, D.\n\n";

    // Trends, computed.
    bool rises_speed = true, rises_class = true;
    for (char cls : c.random.classes) {
      for (std::size_t i = 1; i < c.random.speeds.size(); ++i) {
        rises_speed = rises_speed && find_case(cls, c.random.speeds[i], false).spectral[0] >
                                         find_case(cls, c.random.speeds[i - 1], false).spectral[0];
      }
    }
    for (std::size_t i = 1; i < c.random.classes.size(); ++i) {
      for (double v : c.random.speeds) {
        rises_class = rises_class && find_case(c.random.classes[i], v, false).spectral[0] >
                                         find_case(c.random.classes[i - 1], v, false).spectral[0];
      }
    }
    r << "Trends (spectral, undamped): RMS " << (rises_speed ? "rises" : "does NOT always rise")
      << " with speed in every class; " << (rises_class ? "rises" : "does NOT always rise")
      << " with the class at every speed (by 2× per class: Gd(n0) quadruples).\n\n";

    r << "### Flexible modes and the band\n\n";
    r << "| class | km/h | output | undamped spectral | damped spectral | reduction | undamped, "
         "ISO band | damped, ISO band | reduction |\n|---|---|---|---|---|---|---|---|---|\n";
    for (char cls : {c.random.classes.front()}) {
      for (double v : {c.random.speeds.front(), c.random.speeds.back()}) {
        const RandomCase& u = find_case(cls, v, false);
        const RandomCase& d = find_case(cls, v, true);
        for (std::size_t k = 0; k < outputs.size(); ++k) {
          r << "| " << cls << " | " << kmh(v) << " | " << c.outputs[k] << " | "
            << fmt(u.spectral[k]) << " | " << fmt(d.spectral[k]) << " | "
            << fixed(reduction_percent(u.spectral[k], d.spectral[k]), 1) << " % | "
            << fmt(u.wide[k]) << " | " << fmt(d.wide[k]) << " | "
            << fixed(reduction_percent(u.wide[k], d.wide[k]), 1) << " % |\n";
        }
      }
    }
    const int harmonics = bondgraph::road_harmonics(c.random.road);
    r << "\nThe paper's road (" << harmonics << " harmonics over "
      << fmt(c.random.road.length_m) << " m) stops at "
      << fmt(harmonics / c.random.road.length_m) << " cycles/m, i.e. "
      << fmt(harmonics / c.random.road.length_m * c.random.speeds.back(), 3)
      << " Hz at " << kmh(c.random.speeds.back())
      << " km/h, below the first flexible mode; structural damping can then act only through the "
         "modes' off-resonance response. "
         "The ISO classification band (to "
      << fmt(c.random.wide_n_max) << " cycles/m) reaches the flexible modes.\n\n";

    r << "## Ride comfort (ISO 2631-1, Wk), beyond the paper\n\n";
    r << "| class | km/h | output | undamped a_w | comfort | damped a_w | undamped a_w, ISO band | "
         "comfort (ISO band) |\n|---|---|---|---|---|---|---|---|\n";
    for (char cls : c.random.classes) {
      for (double v : c.random.speeds) {
        const RandomCase& u = find_case(cls, v, false);
        const RandomCase& d = find_case(cls, v, true);
        for (std::size_t k = 0; k < comfort.size(); ++k) {
          r << "| " << cls << " | " << kmh(v) << " | " << c.comfort_outputs[k] << " | "
            << fixed(u.weighted[k], 3) << " | " << bondgraph::comfort_reaction(u.weighted[k])
            << " | " << fixed(d.weighted[k], 3) << " | " << fixed(u.weighted_wide[k], 3) << " | "
            << bondgraph::comfort_reaction(u.weighted_wide[k]) << " |\n";
        }
      }
    }
    r << "\n## Damping sweep (spectral, " << c.outputs.front() << " at "
      << kmh(c.random.speeds.back()) << " km/h), beyond the paper\n\n";
    r << "| ζ₁ | η [s] |";
    for (char cls : c.random.classes) r << " class " << cls << " | class " << cls << ", ISO band |";
    r << "\n|---|---|";
    for (std::size_t i = 0; i < c.random.classes.size(); ++i) r << "---|---|";
    r << "\n";
    for (const SweepRow& s : sweep) {
      r << "| " << fmt(s.zeta1) << " | " << fmt(s.eta, 4) << " |";
      for (std::size_t i = 0; i < s.rms.size(); ++i)
        r << " " << fixed(s.rms[i], 4) << " | " << fixed(s.wide[i], 4) << " |";
      r << "\n";
    }
    r << "\n## Files\n\n";
    r << "- [random_grid.csv](random_grid.csv): every output, class, speed and damping: RMS and "
         "peak of the 10 s run, RMS of the long run, spectral, harmonic and ISO-band RMS\n";
    r << "- [comfort.csv](comfort.csv), [modes.csv](modes.csv), "
         "[damping_sweep.csv](damping_sweep.csv)";
    if (!sine.empty()) r << ", [sine.csv](sine.csv)";
    r << "\n";
    for (const std::string& f : figures) r << "- ![" << f << "](" << f << ")\n";
    if (failed) {
      r << "\n**Some simulations failed:**\n";
      for (const RandomCase& rc : grid) {
        if (!rc.paper.ok)
          r << "- class " << rc.road_class << " " << kmh(rc.speed) << " km/h: " << rc.paper.message
            << "\n";
        if (!rc.longer.ok)
          r << "- class " << rc.road_class << " " << kmh(rc.speed)
            << " km/h (long): " << rc.longer.message << "\n";
      }
    }
    out.write("report.md", r.str());
    out.finish();
  } catch (const Error& e) {
    std::filesystem::remove_all(tmp, ec);
    std::cerr << bondgraph::printable(e.what(), true) << "\n";
    return 4;
  }
  // Into place: the old folder is moved aside first, so that a reader never sees a mixture.
  const std::filesystem::path old = target.string() + ".old" + std::to_string(::getpid());
  if (std::filesystem::exists(target)) std::filesystem::rename(target, old, ec);
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    std::cerr << "bgsim: error: cannot move the results into '" << target.string() << "'\n";
    return 4;
  }
  std::filesystem::remove_all(old, ec);

  // Summary on stdout.
  std::printf(
      "%s: %zu time-domain runs and %zu spectral cases in %.2f s on %u threads -> %s/report.md\n",
      c.name.c_str(), time_runs, grid.size(), seconds, jobs, target.string().c_str());
  std::printf("  RMS %s [m/s^2] undamped/damped: 10 s time domain (spectral)\n",
              c.outputs.front().c_str());
  for (char cls : c.random.classes) {
    std::printf("  class %c:", cls);
    for (double v : c.random.speeds) {
      const RandomCase* u = nullptr;
      const RandomCase* d = nullptr;
      for (const RandomCase& rc : grid) {
        if (rc.road_class == cls && rc.speed == v) (rc.damped ? d : u) = &rc;
      }
      std::printf("  %s km/h %.3f/%.3f (%.3f/%.3f)", kmh(v).c_str(), u->paper.rms[0],
                  d->paper.rms[0], u->spectral[0], d->spectral[0]);
    }
    std::printf("\n");
  }
  return failed ? 3 : 0;
}

int study_command(const std::vector<std::string>& args) {
  const Arguments a = parse_command_line("study", args);
  if (a.positional.size() != 1) throw UsageError{"study: expected exactly one STUDY.json"};
  const StudyConfig config = load_study(a.positional[0]);
  StudyOptions o;
  o.output_dir = a.value("output-file").value_or(config.name + "-results");
  if (const auto jobs = a.number("jobs")) {
    if (!(*jobs >= 1 && *jobs <= 256)) throw UsageError{"--jobs must be 1 to 256"};
    o.jobs = static_cast<unsigned>(*jobs);
  }
  o.progress = !a.flag("no-progress");
  return run_study(config, o);
}

}  // namespace bgsim
