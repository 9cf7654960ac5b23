// bgsim sweep: a .bg model swept, against closed forms (a mass–spring–damper's white-noise RMS,
// natural frequency and damping ratio, the steady-state sine amplitude); the same table on 1 and
// 2 threads; a failing case as a row; the files of the command; the sweep file's errors.

#include <doctest/doctest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/road.hpp"
#include "bondgraph/sweep.hpp"
#include "common.hpp"
#include "sweep_command.hpp"
#include "sweep_model.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

using bondgraph::test::read_file;

const std::string kModels = std::string(BONDGRAPH_SOURCE_DIR) + "/tests/bgsim/sweep/";
using bondgraph::test::kPi;

using bondgraph::test::scratch;

std::filesystem::path write_sweep(const std::filesystem::path& dir, const nlohmann::json& j) {
  const auto path = dir / "sweep.json";
  std::ofstream(path) << j.dump(2);
  return path;
}

struct Run {
  bgsim::SweepConfig config;
  std::optional<SweepPlan> plan;
  bgsim::ModelEvaluator evaluator;
  SweepTable table;
};

// Runs the sweep file on `threads` threads. The config must outlive the evaluator: both in Run.
std::unique_ptr<Run> run(const std::filesystem::path& file, unsigned threads) {
  auto r = std::make_unique<Run>();
  r->config = bgsim::load_sweep(file);
  r->plan.emplace(r->config.factors, r->config.seed);
  r->evaluator = bgsim::make_model_evaluator(r->config, *r->plan);
  SweepRunOptions o;
  o.threads = threads;
  r->table = run_sweep(*r->plan, r->evaluator.evaluator, o);
  return r;
}

std::size_t column(const SweepTable& t, const std::string& name) {
  for (std::size_t c = 0; c < t.columns.size(); ++c) {
    if (t.columns[c].name == name) return c;
  }
  FAIL("no column " << name);
  return 0;
}


}  // namespace

TEST_CASE("bgsim sweep: white-noise RMS, natural frequency and damping of a mass-spring-damper") {
  // The road's velocity is white (w = 2): one-sided PSD S0 = (2π n0)² Gd(n0) V. Through
  // H_q = m s / (m s² + c s + k) and H_v = (c s + k) / (m s² + c s + k) the variances over all
  // frequencies are S0 m / (4c) and S0 (c² + k m) / (4 c m) (the standard integral
  // ∫|(b1 s + b0)/(a2 s² + a1 s + a0)|² dω/2π = (b1² a0 + b0² a2) / (2 a0 a1 a2), halved for a
  // one-sided PSD). The band stops at f2 = 2000 Hz: the tails above it, 1/(4π² f2) and
  // c²/(4π² m² f2) to leading order, are taken off; below f1 = 10⁻³ Hz they are below 10⁻¹⁵.
  const auto dir = scratch("white");
  nlohmann::json j = {
      {"model", kModels + "base_msd.bg"},
      {"axes", {{{"parameter", "c"}, {"values", {6.283185307179586, 12.566370614359172, 31.41592653589793}}}}},
      {"results", {{"spectral", {{"outputs", {"q", "vel"}}, {"band", {0.001, 2000.0}}}}, {"modes", 1}}}};
  const auto r = run(write_sweep(dir, j), 2);
  const SweepTable& t = r->table;
  REQUIRE(t.rows.size() == 3);
  CHECK(t.failed() == 0);
  const double m = 1.0, k = 3947.8417604357433, V = 1.0, f2 = 2000.0;
  const double n0 = 0.1;
  const double s0 = std::pow(2.0 * kPi * n0, 2) * iso8608_gd('A', RoadSpec::Convention::kPaper) * V;
  for (const SweepRow& row : t.rows) {
    const double c = row.point[0];
    CAPTURE(c);
    const double var_q = s0 * (m / (4.0 * c) - 1.0 / (4.0 * kPi * kPi * f2));
    const double var_v = s0 * ((c * c + k * m) / (4.0 * c * m) - c * c / (4.0 * kPi * kPi * m * m * f2));
    CHECK(row.values[column(t, "q.spectral_rms")] == doctest::Approx(std::sqrt(var_q)).epsilon(2e-6));
    CHECK(row.values[column(t, "vel.spectral_rms")] == doctest::Approx(std::sqrt(var_v)).epsilon(2e-6));
    // |λ| = sqrt(k/m) whatever the damping; ζ = c / (2 sqrt(k m)).
    CHECK(row.values[column(t, "mode1.f_n")] == doctest::Approx(std::sqrt(k / m) / (2.0 * kPi)).epsilon(1e-12));
    CHECK(row.values[column(t, "mode1.zeta")] == doctest::Approx(c / (2.0 * std::sqrt(k * m))).epsilon(1e-12));
  }
  CHECK(t.columns[column(t, "q.spectral_rms")].unit == "m");
  CHECK(t.columns[column(t, "mode1.f_n")].unit == "Hz");
  std::filesystem::remove_all(dir);
}

TEST_CASE("bgsim sweep: time-domain RMS, peak, min and max of a sine response over a window") {
  // Steady state after 4 s (the transient is e^(-6.28 t), below 1e-10 of X): x = X sin(ωt + φ),
  // X = F0 / sqrt((k - m ω²)² + (c ω)²). The window [4, 6] s holds whole periods at 3, 5 and
  // 8 Hz and 20001 samples (both ends), so the sampled RMS is X/√2 within 1/20001 of the mean
  // square; the sampled peak is within (ω dt)²/8 < 2e-6 of X.
  const auto dir = scratch("sine");
  nlohmann::json j = {
      {"model", kModels + "sine_msd.bg"},
      {"axes", {{{"parameter", "f"}, {"values", {3.0, 5.0, 8.0}}, {"unit", "Hz"}}}},
      {"results", {{"time", {{"outputs", {"x"}}, {"statistics", {"rms", "peak", "min", "max", "mean"}}, {"window", {4.0, 6.0}}}}}}};
  const auto r = run(write_sweep(dir, j), 2);
  const SweepTable& t = r->table;
  REQUIRE(t.rows.size() == 3);
  for (const SweepRow& row : t.rows) {
    REQUIRE_MESSAGE(row.ok, row.error);
    const double m = 1.0, k = 3947.8417604357433, c = 12.566370614359172, f0 = 1.0;
    const double w = 2.0 * kPi * row.point[0];
    const double x = f0 / std::sqrt(std::pow(k - m * w * w, 2) + std::pow(c * w, 2));
    CAPTURE(row.point[0]);
    CHECK(row.values[column(t, "x.rms")] == doctest::Approx(x / std::sqrt(2.0)).epsilon(5e-5));
    CHECK(row.values[column(t, "x.peak")] == doctest::Approx(x).epsilon(1e-5));
    CHECK(row.values[column(t, "x.max")] == doctest::Approx(x).epsilon(1e-5));
    CHECK(row.values[column(t, "x.min")] == doctest::Approx(-x).epsilon(1e-5));
    CHECK(std::abs(row.values[column(t, "x.mean")]) < 1e-4 * x);
  }
  std::filesystem::remove_all(dir);
}

TEST_CASE("bgsim sweep: the same table on 1 and 2 threads, seeds applied to the road") {
  const auto dir = scratch("threads");
  nlohmann::json j = {
      {"model", kModels + "base_msd.bg"},
      {"seed", 11},
      {"axes", {{{"parameter", "c"}, {"values", {6.0, 12.0}}}, {{"road_class", {"A", "C"}}}, {{"seeds", 4}}}},
      {"results", {{"time", {{"outputs", {"q"}}, {"window", {0.5, 1.0}}}}, {"spectral", {{"outputs", {"q"}}}}}}};
  const auto path = write_sweep(dir, j);
  const auto one = run(path, 1);
  const auto two = run(path, 2);
  REQUIRE(one->table.rows.size() == 16);
  CHECK(one->table.failed() == 0);
  const std::string a = bgsim::sweep_csv(one->table, one->evaluator.comfort_column);
  const std::string b = bgsim::sweep_csv(two->table, two->evaluator.comfort_column);
  CHECK(a == b);
  const SweepTable& t = one->table;
  const std::size_t rms = column(t, "q.rms");
  const std::size_t spectral = column(t, "q.spectral_rms");
  // The seed changes the time-domain RMS (another road), not the spectral one (the same PSD).
  CHECK(t.rows[0].values[rms] != t.rows[1].values[rms]);
  CHECK(t.rows[0].values[spectral] == t.rows[1].values[spectral]);
  // Class C is class A with Gd(n0) 16 times larger: every RMS 4 times (the response is linear,
  // the phases are the seed's).
  CHECK(t.rows[4].values[rms] == doctest::Approx(4.0 * t.rows[0].values[rms]).epsilon(1e-4));
  CHECK(t.rows[4].values[spectral] == doctest::Approx(4.0 * t.rows[0].values[spectral]).epsilon(1e-9));
  std::filesystem::remove_all(dir);
}

TEST_CASE("bgsim sweep: an unstable case is a row with its error, the others computed") {
  const auto dir = scratch("fail");
  nlohmann::json j = {
      {"model", kModels + "base_msd.bg"},
      {"axes", {{{"parameter", "c"}, {"values", {12.0, -3.0, 6.0}}}}},
      {"results", {{"spectral", {{"outputs", {"q"}}}}}}};
  const auto r = run(write_sweep(dir, j), 2);
  const SweepTable& t = r->table;
  REQUIRE(t.rows.size() == 3);
  CHECK(t.failed() == 1);
  CHECK(t.rows[0].ok);
  CHECK(t.rows[2].ok);
  CHECK_FALSE(t.rows[1].ok);
  CHECK(t.rows[1].error.rfind("the model is unstable (a pole at 1.5", 0) == 0);
  const std::string csv = bgsim::sweep_csv(t, r->evaluator.comfort_column);
  CHECK(csv.find("\n1,-3,failed,,the model is unstable (a pole at 1.5") != std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST_CASE("bgsim sweep: the command writes the table, the summary over seeds, JSON and plots") {
  const auto dir = scratch("command");
  nlohmann::json j = {
      {"name", "msd"},
      {"model", kModels + "base_msd.bg"},
      {"axes", {{{"parameter", "c"}, {"from", 6.0}, {"to", 18.0}, {"count", 3}, {"unit", "N*s/m"}}, {{"seeds", 3}}}},
      {"results", {{"time", {{"outputs", {"vel"}}, {"statistics", {"rms"}}}}}}};
  const auto path = write_sweep(dir, j);
  const auto out = dir / "out";
  const int rc = bgsim::sweep_command({path.string(), "-o", out.string(), "--jobs", "2"});
  CHECK(rc == 0);
  const std::string csv = read_file(out / "table.csv");
  CHECK(csv.rfind("case,c,seed,status,vel.rms,error\n# units: ,N*s/m,,,m/s,\n0,6,", 0) == 0);
  const std::string summary = read_file(out / "summary.csv");
  CHECK(summary.rfind("group,c,rows,vel.rms.n,vel.rms.mean,vel.rms.ci95_low,vel.rms.ci95_high\n0,6,3,3,", 0) == 0);
  const nlohmann::json table = nlohmann::json::parse(read_file(out / "table.json"));
  CHECK(table["format"] == "bondgraph-sweep");
  CHECK(table["cases"] == 9);
  CHECK(table["axes"][0]["unit"] == "N*s/m");
  CHECK(table["columns"][0]["unit"] == "m/s");
  CHECK(table["groups"].size() == 3);
  // The group's mean is the mean of its three rows.
  double sum = 0.0;
  for (int s = 0; s < 3; ++s) sum += table["rows"][s]["values"]["vel.rms"].get<double>();
  CHECK(table["groups"][0]["statistics"]["vel.rms"]["mean"].get<double>() == doctest::Approx(sum / 3.0).epsilon(1e-15));
  CHECK(std::filesystem::exists(out / "sweep.svg"));
  for (const auto& e : std::filesystem::directory_iterator(dir))
    CHECK(e.path().filename().string().find(".tmp") == std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST_CASE(
    "bgsim sweep: table.json written row by row is the document dumped whole, failed rows too") {
  // mpi.json: labels, a Latin hypercube, seeds, failed rows (c = -2 is unstable) and NaN-free
  // values, so every kind of row and group is in the pieces the command writes.
  const auto dir = scratch("streamed");
  const auto out = dir / "out";
  const int rc = bgsim::sweep_command(
      {kModels + "mpi.json", "-o", out.string(), "--jobs", "2", "--no-plots", "--no-progress"});
  CHECK(rc == 3);
  const std::string text = read_file(out / "table.json");
  const nlohmann::ordered_json whole = nlohmann::ordered_json::parse(text);
  CHECK(whole["failed"] == 30);
  CHECK(whole["rows"].size() == 90);
  CHECK(text == whole.dump(1) + "\n");
  // The rows are in case order, the CSV's too, whichever thread finished first.
  for (std::size_t i = 0; i < 90; ++i) CHECK(whole["rows"][i]["case"] == i);
  std::istringstream csv(read_file(out / "table.csv"));
  std::string line;
  std::getline(csv, line);
  std::getline(csv, line);
  for (std::size_t i = 0; i < 90 && std::getline(csv, line); ++i)
    CHECK(line.rfind(std::to_string(i) + ",", 0) == 0);
  // Finished: no checkpoint, no part file, nothing beside the folder.
  CHECK(!std::filesystem::exists(dir / "out.checkpoint"));
  CHECK(!std::filesystem::exists(out / "table.json.rows"));
  for (const auto& e : std::filesystem::directory_iterator(dir))
    CHECK(e.path().filename().string() == "out");
  std::filesystem::remove_all(dir);
}

TEST_CASE("bgsim sweep: mistakes in the sweep file are named with their key") {
  const auto dir = scratch("errors");
  auto fails_with = [&](const nlohmann::json& j, const std::string& expected) {
    const auto path = write_sweep(dir, j);
    std::string message;
    try {
      const bgsim::SweepConfig config = bgsim::load_sweep(path);
      const SweepPlan plan(config.factors, config.seed);
      (void)bgsim::make_model_evaluator(config, plan);
    } catch (const Error& e) {
      message = e.what();
    }
    CHECK(message.find(expected) != std::string::npos);
    if (message.find(expected) == std::string::npos) MESSAGE(message);
  };
  const std::string model = kModels + "base_msd.bg";
  const nlohmann::json results = {{"spectral", {{"outputs", {"q"}}}}};
  fails_with({{"model", model}, {"axis", nlohmann::json::array()}, {"results", results}},
             "sweep.json: unknown key 'axis'; did you mean 'axes'?");
  fails_with({{"model", model}, {"axes", {{{"parameter", "cc"}, {"values", {1}}}}}, {"results", results}},
             "--set: no parameter or setting is called 'cc'; did you mean 'c'?");
  fails_with({{"model", model}, {"axes", {{{"road_class", {"Z"}}}}}, {"results", results}},
             "sweep.json.axes[0].road_class: 'Z' is not an ISO 8608 class A to H");
  fails_with({{"model", model}, {"axes", {{{"seeds", 2}}}}, {"results", {{"spectral", {{"outputs", {"qq"}}}}}}},
             "sweep.json.results.spectral.outputs: the model has no output 'qq'; did you mean 'q'?");
  fails_with({{"model", model}, {"axes", {{{"seeds", 2}}}}, {"results", {{"time", {{"outputs", {"q"}}, {"statistics", {"rsm"}}}}}}},
             "unknown statistic 'rsm'; did you mean 'rms'?");
  fails_with({{"model", model}, {"axes", {{{"latin_hypercube", 4}, {"ranges", {{{"parameter", "c"}, {"from", 2}, {"to", 1}}}}}}}, {"results", results}},
             "range 'c' needs finite bounds with low < high");
  fails_with({{"model", model}, {"axes", {{{"parameter", "c"}, {"values", {1}}}}}, {"results", {{"time", {{"outputs", {"q"}}, {"window", {5, 6}}}}}}},
             "sweep.json.results.time.window: [5, 6] s is not within the run, 0 to 1 s");
  fails_with({{"model", kModels + "sine_msd.bg"}, {"axes", {{{"seeds", 2}}}}, {"results", {{"modes", 1}}}},
             "the sweep sets or analyses the road, but the model has no iso8608 input");
  std::filesystem::remove_all(dir);
}

TEST_CASE("bgsim sweep: a spec model generated per case agrees with its .bg model --set alike") {
  // The same design two ways: paper.json generated for every case with the case's EI and rear
  // damper, and the committed paper.bg (what paper.json generates) with --set EI and rear_c.
  // The generated model writes its stiffnesses as expressions of EI (docs/truck-study.md), so
  // the two agree to rounding (tests/truck/parametric_test.cpp: A, B, C, D to 1e-12).
  const auto dir = scratch("spec-sweep");
  const std::string truck = std::string(BONDGRAPH_SOURCE_DIR) + "/models/truck/";
  const nlohmann::json results = {
      {"modes", 3},
      {"spectral",
       {{{"outputs", {"cg.acc", "cab.acc"}}},
        {{"name", "iso_band"}, {"outputs", {"cab.acc"}}, {"band", {0.011, 2.83}}}}}};
  const nlohmann::json spec_axes = {{{"parameter", "EI"}, {"values", {5.25e7, 2.1e8}}},
                                    {{"parameter", "rear_c"}, {"values", {20000, 50000}}}};
  nlohmann::json spec = {{"spec", truck + "paper.json"},
                         {"road", {{"class", "C"}, {"speed_kmh", 80}}},
                         {"axes", spec_axes},
                         {"results", results}};
  std::filesystem::create_directories(dir / "spec");
  const auto spec_run = run(write_sweep(dir / "spec", spec), 2);
  const auto spec_run_1 = run(write_sweep(dir / "spec", spec), 1);
  nlohmann::json bg = {{"model", truck + "paper.bg"},
                       {"set", {{"speed", "80 [km/h]"}}},
                       {"axes",
                        {{{"parameter", "EI"}, {"values", {5.25e7, 2.1e8}}, {"unit", "N*m^2"}},
                         {{"parameter", "rear_c"}, {"values", {20000, 50000}}, {"unit", "N*s/m"}},
                         {{"road_class", {"C"}}}}},
                       {"results", results}};
  std::filesystem::create_directories(dir / "bg");
  const auto bg_run = run(write_sweep(dir / "bg", bg), 2);
  const SweepTable& s = spec_run->table;
  const SweepTable& b = bg_run->table;
  REQUIRE(s.rows.size() == 4);
  REQUIRE(b.rows.size() == 4);
  REQUIRE(s.columns.size() == 9);  // 3 modes × 2, 2 spectral, 1 named spectral
  CHECK(s.columns.back().name == "cab.acc.spectral_rms_iso_band");
  for (std::size_t i = 0; i < 4; ++i) {
    REQUIRE(s.rows[i].ok);
    REQUIRE(b.rows[i].ok);
    CHECK(s.rows[i].values == spec_run_1->table.rows[i].values);  // bit for bit on 1 thread
    for (const ResultColumn& c : s.columns) {
      const double x = s.rows[i].values[column(s, c.name)];
      const double y = b.rows[i].values[column(b, c.name)];
      CHECK(std::abs(x - y) <= 1e-8 * std::abs(y));
    }
  }
  // The stiffer chassis has the higher first flexible mode (mode 3: pitch and bounce first).
  CHECK(s.rows[2].values[column(s, "mode3.f_n")] > 1.9 * s.rows[0].values[column(s, "mode3.f_n")]);
  std::filesystem::remove_all(dir);
}

TEST_CASE("bgsim sweep: a spec sweep's damping variants are the spec's damping") {
  // zeta1 = 0.05 on the first flexible mode: the mode's damping ratio is 0.05 on the bare beam
  // and near it on the suspensions (0.054 undamped there: docs/truck-study.md).
  const auto dir = scratch("spec-damping");
  const std::string truck = std::string(BONDGRAPH_SOURCE_DIR) + "/models/truck/";
  const nlohmann::json j = {
      {"spec", truck + "paper.json"},
      {"axes",
       {{{"damping", {{{"label", "undamped"}}, {{"label", "damped"}, {"zeta1", 0.05}}}}},
        {{"parameter", "zeta1"}, {"values", {0.1}}}}},
      {"results", {{"modes", 3}}}};
  // Two axes that set the damping: the later one's wins, so both rows are zeta1 = 0.1.
  const auto r = run(write_sweep(dir, j), 1);
  REQUIRE(r->table.rows.size() == 2);
  REQUIRE(r->table.rows[0].ok);
  CHECK(r->table.axes[0].labels == std::vector<std::string>{"undamped", "damped"});
  CHECK(r->table.rows[0].values == r->table.rows[1].values);
  const nlohmann::json k = {
      {"spec", truck + "paper.json"},
      {"axes", {{{"damping", {{{"label", "undamped"}}, {{"label", "damped"}, {"zeta1", 0.05}}}}}}},
      {"results", {{"modes", 3}}}};
  const auto d = run(write_sweep(dir, k), 1);
  CHECK(d->table.rows[1].values[column(d->table, "mode3.zeta")] <
        r->table.rows[0].values[column(r->table, "mode3.zeta")]);  // 0.05 below 0.1
  const double undamped = d->table.rows[0].values[column(d->table, "mode3.zeta")];
  const double damped = d->table.rows[1].values[column(d->table, "mode3.zeta")];
  CHECK(undamped < damped);
  CHECK(damped > 0.09);  // 0.054 from the suspensions plus about 0.05 from the frame
  CHECK(damped < 0.11);
  std::filesystem::remove_all(dir);
}

TEST_CASE("bgsim sweep: mistakes in a spec sweep are named with their key") {
  const auto dir = scratch("spec-errors");
  const std::string spec = std::string(BONDGRAPH_SOURCE_DIR) + "/models/truck/paper.json";
  auto fails_with = [&](const nlohmann::json& j, const std::string& expected) {
    const auto path = write_sweep(dir, j);
    std::string message;
    try {
      const bgsim::SweepConfig config = bgsim::load_sweep(path);
      const SweepPlan plan = bgsim::sweep_plan(config);
      (void)bgsim::make_model_evaluator(config, plan);
    } catch (const Error& e) {
      message = e.what();
    }
    CHECK(message.find(expected) != std::string::npos);
    if (message.find(expected) == std::string::npos) MESSAGE(message);
  };
  const nlohmann::json results = {{"spectral", {{"outputs", {"cg.acc"}}}}};
  const nlohmann::json ei = {{{"parameter", "EI"}, {"values", {1e8}}}};
  fails_with(
      {{"spec", spec}, {"axes", {{{"parameter", "EJ"}, {"values", {1e8}}}}}, {"results", results}},
      "sweep.json.axes[0]: the spec has no parameter 'EJ'; did you mean 'EI'? (a spec sweep "
      "sets speed, zeta1, eta, EI, M, L, J, front_k, front_c, rear_k, rear_c)");
  fails_with({{"spec", spec},
              {"axes", {{{"parameter", "speed"}, {"values", {50}}, {"unit", "mph"}}}},
              {"results", results}},
             "sweep.json.axes[0].unit: the speed of a spec sweep is in 'km/h' or 'm/s', not 'mph'");
  fails_with({{"spec", spec},
              {"axes", {{{"parameter", "EI"}, {"values", {1}}, {"unit", "N*m^2"}}}},
              {"results", results}},
             "sweep.json.axes[0].unit: a spec's 'EI' is in the spec's own SI unit");
  fails_with({{"spec", spec}, {"set", {{"EI", 1e8}}}, {"axes", ei}, {"results", results}},
             "sweep.json.set: a spec sweep's fixed values are its spec's");
  fails_with({{"spec", spec}, {"model", "x.bg"}, {"axes", ei}, {"results", results}},
             "sweep.json: give one of 'model' (a .bg file) or 'spec'");
  fails_with({{"spec", spec}, {"road", {{"type", "sin"}}}, {"axes", ei}, {"results", results}},
             "sweep.json.road.type: expected 'iso8608' or 'sine', got \"sin\"");
  fails_with(
      {{"spec", spec},
       {"road", {{"type", "sine"}}},
       {"axes", {{{"road_class", {"A"}}}}},
       {"results", results}},
      "sweep.json.axes[0]: the spec's road (with the sweep's 'road') is not an iso8608 road");
  fails_with({{"spec", spec},
              {"axes", {{{"damping", {{{"label", "d"}, {"zeta", 0.1}}}}}}},
              {"results", results}},
             "sweep.json.axes[0].damping[0]: unknown key 'zeta'; did you mean 'eta'? (known keys: "
             "eta, mu_I, E, zeta1)");
  fails_with({{"model", kModels + "base_msd.bg"},
              {"axes", {{{"damping", {{{"label", "d"}}}}}}},
              {"results", {{"modes", 1}}}},
             "sweep.json.axes[0]: a 'damping' axis is a spec sweep's (give 'spec')");
  fails_with({{"spec", spec},
              {"axes", ei},
              {"results", {{"spectral", {{{"outputs", {"cg.acc"}}}, {{"outputs", {"cg.acc"}}}}}}}},
             "sweep.json.results: two results give the column 'cg.acc.spectral_rms': give them "
             "different names");
  fails_with({{"spec", spec},
              {"axes", ei},
              {"results", {{"time", {{{"name", "a,b"}, {"outputs", {"cg.acc"}}}}}}}},
             "sweep.json.results.time[0].name: expected a non-empty name without commas or quotes");
  std::filesystem::remove_all(dir);
}
