// bgsim simulate's files: numbers that read back exactly (or as %.Ng with --precision), only the
// columns asked for, JSON through its spill, partial results on a failure, atomic writing.

#include <doctest/doctest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "bondgraph/causality.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "common.hpp"
#include "linear_commands.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

const std::string kExamples = std::string(BONDGRAPH_SOURCE_DIR) + "/models/examples/";

using bondgraph::test::ScratchDir;

struct Csv {
  std::vector<std::string> names;                  // after "t"
  std::vector<std::vector<std::string>> fields;    // per row, "t" first
};

Csv read_csv(const std::filesystem::path& file) {
  std::ifstream in(file);
  Csv csv;
  std::string line;
  auto split = [](const std::string& text) {
    std::vector<std::string> out;
    std::stringstream ss(text);
    for (std::string f; std::getline(ss, f, ',');) out.push_back(f);
    return out;
  };
  std::getline(in, line);
  csv.names = split(line);
  csv.names.erase(csv.names.begin());
  while (std::getline(in, line)) {
    if (line.rfind('#', 0) == 0) continue;
    csv.fields.push_back(split(line));
  }
  return csv;
}

// The library's own run of a shipped example at the model's settings, with a shorter t_end.
SimulationResult library_run(const std::string& file, double t_end) {
  SourceManager sources;
  const Model m = load_model(file, sources);
  DerivationOptions d;
  d.outputs = m.outputs;
  const EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
  SimulationOptions o;
  o.t_end = t_end;
  o.dt = m.simulation.dt;
  o.x0 = initial_state(m, s);
  return simulate(s, signal_inputs(m, s), o);
}

bool no_temporaries(const std::filesystem::path& dir) {
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().string().find(".tmp") != std::string::npos) return false;
  }
  return true;
}

}  // namespace

TEST_CASE("bgsim simulate: CSV numbers read back as exactly the values computed") {
  const ScratchDir dir("exact");
  const std::string model = kExamples + "quarter_car.bg";
  REQUIRE(bgsim::simulate_command({model, "--t-end", "1", "--no-progress", "--states", "-o",
                                   (dir / "all.csv").string()}) == 0);
  const SimulationResult r = library_run(model, 1.0);
  const Csv csv = read_csv(dir / "all.csv");
  REQUIRE(csv.names == r.names);
  REQUIRE(csv.fields.size() == r.time.size());
  std::size_t exact = 0, total = 0;
  for (std::size_t i = 0; i < r.time.size(); ++i) {
    // The grid time to 15 digits: 0.009 for 9 × 0.001.
    char t[32];
    std::snprintf(t, sizeof t, "%.15g", r.time[i]);
    CHECK(csv.fields[i][0] == t);
    for (std::size_t k = 0; k < r.names.size(); ++k) {
      ++total;
      exact += std::strtod(csv.fields[i][k + 1].c_str(), nullptr) == r.columns[k][i] ? 1 : 0;
    }
  }
  CHECK(exact == total);
  CHECK(no_temporaries(dir));
}

TEST_CASE("bgsim simulate: the time column is the grid time as %.15g writes it") {
  const ScratchDir dir("time");
  const std::string model = kExamples + "series_rlc.bg";
  for (const auto& grid : std::vector<std::pair<std::string, std::string>>{
           {"0.001", "3"}, {"0.0007", "2"}, {"0.25", "100"}, {"1e-05", "0.01"},
           {"0.1", "1000"}, {"0.3", "3e4"}, {"0.123456789", "50"}}) {
    const std::string& dt = grid.first;  // not a structured binding: CAPTURE is a lambda
    const std::string& t_end = grid.second;
    CAPTURE(dt);
    REQUIRE(bgsim::simulate_command({model, "--dt", dt, "--t-end", t_end, "--solver", "rk4",
                                     "--no-progress", "--output", "v_C", "-o",
                                     (dir / "t.csv").string()}) == 0);
    const Csv csv = read_csv(dir / "t.csv");
    const double step = std::strtod(dt.c_str(), nullptr);
    std::size_t same = 0;
    for (std::size_t k = 0; k < csv.fields.size(); ++k) {
      char want[32];
      std::snprintf(want, sizeof want, "%.15g", static_cast<double>(k) * step);
      same += csv.fields[k][0] == want ? 1 : 0;
      if (csv.fields[k][0] != want) CHECK(csv.fields[k][0] == want);
    }
    CHECK(same == csv.fields.size());
    CHECK(csv.fields.size() > 100);
  }
}

TEST_CASE("bgsim simulate: the model's outputs by default, its states with --states") {
  const ScratchDir dir("default-columns");
  const auto out = (dir / "r.csv").string();
  REQUIRE(bgsim::simulate_command({kExamples + "quarter_car.bg", "--t-end", "0.1", "-o", out}) ==
          0);
  CHECK(read_csv(out).names ==
        std::vector<std::string>{"body_acc", "deflection_rate", "tyre_force"});
  REQUIRE(bgsim::simulate_command(
              {kExamples + "quarter_car.bg", "--t-end", "0.1", "--states", "-o", out}) == 0);
  CHECK(read_csv(out).names ==
        std::vector<std::string>{"body_acc", "deflection_rate", "tyre_force", "q_kt_spring",
                                 "p_wheel_mass", "q_spring", "p_body_mass"});
  REQUIRE(bgsim::simulate_command({kExamples + "quarter_car.bg", "--t-end", "0.1", "--output",
                                   "q_spring,tyre_force", "--states", "-o", out}) == 0);
  CHECK(read_csv(out).names ==
        std::vector<std::string>{"q_spring", "tyre_force", "q_kt_spring", "p_wheel_mass",
                                 "p_body_mass"});
  // A model without outputs writes its states; a DAE's algebraic variable comes with them.
  REQUIRE(bgsim::simulate_command({kExamples + "two_inertias.bg", "-o", out}) == 0);
  CHECK(!read_csv(out).names.empty());
  CHECK(read_csv(out).names.front().rfind("p_", 0) == 0);
  REQUIRE(bgsim::simulate_command({kExamples + "nonlinear_loop.bg", "--states", "-o", out}) == 0);
  CHECK(read_csv(out).names == std::vector<std::string>{"i", "p_coil", "f_b4"});
}

TEST_CASE("bgsim simulate: --precision N writes %.Ng, and --output only its columns") {
  const ScratchDir dir("precision");
  const std::string model = kExamples + "quarter_car.bg";
  REQUIRE(bgsim::simulate_command({model, "--t-end", "1", "--no-progress", "--precision", "10",
                                   "--output", "q_spring,body_acc", "-o",
                                   (dir / "p10.csv").string()}) == 0);
  const SimulationResult r = library_run(model, 1.0);
  const Csv csv = read_csv(dir / "p10.csv");
  REQUIRE(csv.names == std::vector<std::string>{"q_spring", "body_acc"});
  REQUIRE(csv.fields.size() == r.time.size());
  const std::vector<std::size_t> columns = {5, 0};  // q_spring, body_acc in the whole run
  std::size_t same = 0;
  for (std::size_t i = 0; i < r.time.size(); ++i) {
    for (std::size_t c = 0; c < columns.size(); ++c) {
      char want[32];
      std::snprintf(want, sizeof want, "%.10g", r.columns[columns[c]][i]);
      same += csv.fields[i][c + 1] == want ? 1 : 0;
    }
  }
  CHECK(same == 2 * r.time.size());
  for (const char* bad : {"0", "18", "x", "3.5"}) {
    CAPTURE(bad);
    CHECK_THROWS_AS(bgsim::simulate_command({model, "--precision", bad, "-o",
                                             (dir / "bad.csv").string()}),
                    bgsim::UsageError);
  }
  CHECK(!std::filesystem::exists(dir / "bad.csv"));
  // A misspelt column is refused before the run, with the name meant.
  try {
    (void)bgsim::simulate_command({model, "--output", "tyre_forc", "-o", (dir / "x.csv").string()});
    FAIL("no usage error");
  } catch (const bgsim::UsageError& e) {
    CHECK(e.message == "--output: no output or state 'tyre_forc'; did you mean 'tyre_force'?");
  }
  CHECK(!std::filesystem::exists(dir / "x.csv"));
}

// 150 s at 1 ms is 150001 rows: more than one 8 MB block of the quarter car's 8 columns, so the
// JSON arrays are read back from the spill file and the block in memory.
TEST_CASE("bgsim simulate: JSON results stream through the spill, equal to the CSV") {
  const ScratchDir dir("json");
  const std::string model = kExamples + "quarter_car.bg";
  const std::vector<std::string> common = {model, "--t-end", "150", "--no-progress", "--output",
                                           "tyre_force,q_spring,tyre_force"};
  auto with = [&](const std::string& file) {
    std::vector<std::string> args = common;
    args.push_back("-o");
    args.push_back((dir / file).string());
    return args;
  };
  REQUIRE(bgsim::simulate_command(with("r.json")) == 0);
  REQUIRE(bgsim::simulate_command(with("r.csv")) == 0);
  std::ifstream in(dir / "r.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  const Csv csv = read_csv(dir / "r.csv");
  CHECK(j["status"] == "ok");
  REQUIRE(j["time"].size() == 150001);
  REQUIRE(csv.fields.size() == 150001);
  CHECK(j["columns"].size() == 2);  // tyre_force named twice is one key
  CHECK(j["units"] == nlohmann::json::parse(R"({"t":"s","tyre_force":"N","q_spring":"m"})"));
  std::size_t same = 0;
  for (std::size_t i = 0; i < csv.fields.size(); ++i) {
    same += j["time"][i].get<double>() == std::strtod(csv.fields[i][0].c_str(), nullptr) ? 1 : 0;
    same += j["columns"]["tyre_force"][i].get<double>() ==
                    std::strtod(csv.fields[i][1].c_str(), nullptr)
                ? 1
                : 0;
    same += j["columns"]["q_spring"][i].get<double>() ==
                    std::strtod(csv.fields[i][2].c_str(), nullptr)
                ? 1
                : 0;
    same += csv.fields[i][3] == csv.fields[i][1] ? 1 : 0;
  }
  CHECK(same == 4 * csv.fields.size());
  CHECK(no_temporaries(dir));
}

TEST_CASE("bgsim simulate: a solver failure writes the rows so far, and says so") {
  const ScratchDir dir("failure");
  const std::string model = std::string(BONDGRAPH_SOURCE_DIR) + "/tests/parser/blowup.bg";
  CHECK(bgsim::simulate_command({model, "--no-progress", "-o", (dir / "b.csv").string()}) == 3);
  const Csv csv = read_csv(dir / "b.csv");
  REQUIRE(csv.fields.size() > 10);
  const double last = std::strtod(csv.fields.back()[0].c_str(), nullptr);
  CHECK(last > 1.0);  // the run fails near t = 1.21 s of its 2
  CHECK(last < 1.3);
  CHECK(bgsim::simulate_command({model, "--no-progress", "-o", (dir / "b.json").string()}) == 3);
  std::ifstream in(dir / "b.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  CHECK(j["status"] == "failed");
  CHECK(j["time"].size() == csv.fields.size());
  CHECK(j["t_reached"].get<double>() >= last);
  CHECK(no_temporaries(dir));
}

TEST_CASE("bgsim simulate: a file that cannot be written is exit 4, and nothing is left") {
  const ScratchDir dir("unwritable");
  const auto target = dir / "missing" / "r.csv";
  CHECK(bgsim::simulate_command({kExamples + "series_rlc.bg", "--no-progress", "-o",
                                 target.string()}) == 4);
  CHECK(!std::filesystem::exists(dir / "missing"));
  // An existing file keeps its permissions when it is replaced.
  const auto kept = dir / "kept.csv";
  std::ofstream(kept) << "old\n";
  std::filesystem::permissions(kept, std::filesystem::perms::owner_read |
                                         std::filesystem::perms::owner_write);
  CHECK(bgsim::simulate_command({kExamples + "series_rlc.bg", "--no-progress", "-o",
                                 kept.string()}) == 0);
  CHECK(std::filesystem::status(kept).permissions() ==
        (std::filesystem::perms::owner_read | std::filesystem::perms::owner_write));
  CHECK(read_csv(kept).names.size() > 1);
  CHECK(no_temporaries(dir));
}

namespace {

// Two equal masses on equal springs from one moving base, coupled by a spring between them:
// the in-phase mode, sqrt(k/m)/2π = 5.03 Hz, and the anti-phase mode, sqrt((k + 2kc)/m)/2π =
// 7.12 Hz. The base drives only the in-phase mode, and the sum of the velocities sees only it;
// their difference sees only the anti-phase mode, which the base cannot drive. The road stops at
// 10/250 cycles/m, 0.8 Hz at 20 m/s: below both.
std::string two_masses(const std::string& outputs) {
  return "bondgraph 1\n"
         "param m = 1 [kg]\nparam k = 1000 [N/m]\nparam kc = 500 [N/m]\nparam c = 1 [N*s/m]\n"
         "param v = 20 [m/s]\n"
         "input z = iso8608(class = A, speed = v, harmonics = 10)\n"
         "input zd = rate(z)\n"
         "Sf road = zd\n1 base\n"
         "0 s1\n1 d1\nC k1 = 1 / k\nR c1 = c\n1 v1\nI m1 = m\n"
         "0 s2\n1 d2\nC k2 = 1 / k\nR c2 = c\n1 v2\nI m2 = m\n"
         "0 cpl\nC kc_s = 1 / kc\n"
         "bond road -> base\n"
         "bond base -> s1 -> d1 -> k1\nbond d1 -> c1\nbond s1 -> v1 -> m1\n"
         "bond base -> s2 -> d2 -> k2\nbond d2 -> c2\nbond s2 -> v2 -> m2\n"
         "bond v1 -> cpl -> kc_s\nbond cpl -> v2\n" +
         outputs;
}

std::string band_warnings(const std::string& name, const std::string& text) {
  const ScratchDir dir(name);
  const std::filesystem::path file = dir / name;
  std::ofstream(file) << text;
  bgsim::Options o;
  o.positional = {file.string()};
  std::ostringstream captured;
  std::streambuf* old = std::cerr.rdbuf(captured.rdbuf());
  const auto d = bgsim::derive(o);
  if (d) bgsim::warn_road_band(*d);
  std::cerr.rdbuf(old);
  REQUIRE(d);
  return captured.str();
}

}  // namespace

TEST_CASE("road band warning: only modes that the road drives and an output sees") {
  const std::string sum =
      band_warnings("band_sum.bg", two_masses("output sum = flow(m1) + flow(m2)\n"));
  CHECK(sum.find("band_sum.bg:7:7: warning: the road 'z' stops at 0.04 cycles/m, 0.8 Hz at "
                 "72 km/h, below the mode that the outputs see: 5.033 Hz") != std::string::npos);
  CHECK(sum.find("seen by sum)") != std::string::npos);
  CHECK(sum.find("7.1") == std::string::npos);  // the anti-phase mode: not driven, not seen
  // harmonics = ceil(5.033 Hz / 20 m/s · 250 m) = 63 reach the in-phase mode.
  CHECK(sum.find("harmonics = 63 or more reaches it") != std::string::npos);
  // The difference sees only the mode the road cannot drive: nothing to warn of.
  const std::string diff =
      band_warnings("band_diff.bg", two_masses("output diff = flow(m1) - flow(m2)\n"));
  CHECK(diff.find("warning: the road") == std::string::npos);
  // Both outputs: still only the in-phase mode, seen by the sum alone.
  const std::string both = band_warnings(
      "band_both.bg",
      two_masses("output sum = flow(m1) + flow(m2)\noutput diff = flow(m1) - flow(m2)\n"));
  CHECK(both.find("5.033 Hz (damping ratio 0.0") != std::string::npos);
  CHECK(both.find("seen by sum)") != std::string::npos);
  // A band that reaches both modes: no warning.
  std::string wide = two_masses("output sum = flow(m1) + flow(m2)\n");
  wide.replace(wide.find("harmonics = 10"), 14, "harmonics = 100");
  CHECK(band_warnings("band_wide.bg", wide).find("warning: the road") == std::string::npos);
}
