// Table inputs: `input u = table("file.csv", ...)`, the TimeTable behind them, and a simulation
// driven by one. The rendered errors of whole files are in tests/parser/fail/table_*.bg.
#include "bondgraph/table.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <doctest/doctest.h>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "test_util.hpp"

using namespace bondgraph;
namespace fs = std::filesystem;

namespace {

using Interp = TimeTable::Interpolation;
using Extrap = TimeTable::Extrapolation;

// A folder of its own for each test, with the given files, removed at the end.
class Folder {
 public:
  explicit Folder(const std::string& name) : dir_(fs::temp_directory_path() / name) {
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  ~Folder() { fs::remove_all(dir_); }
  Folder(const Folder&) = delete;
  Folder& operator=(const Folder&) = delete;
  const Folder& write(const std::string& file, const std::string& text) const {
    std::ofstream(dir_ / file, std::ios::binary) << text;
    return *this;
  }
  [[nodiscard]] fs::path path(const std::string& file) const { return dir_ / file; }

 private:
  fs::path dir_;
};

// The diagnostics of a model file, rendered, with the folder left out of the file names.
std::string errors_of(const Folder& folder, const std::string& file, const ParseOptions& o = {}) {
  const fs::path saved = fs::current_path();
  fs::current_path(folder.path(""));
  std::string out;
  SourceManager sources;
  try {
    (void)load_model(file, sources, o);
  } catch (const ModelError& e) {
    out = sources.render(e.diagnostics());
  }
  fs::current_path(saved);
  return out;
}

const char* kRamp =
    "# time [s], force [N]: a ramp to 4 N over 2 s, then 4 N\n"
    "time, force\n"
    "0, 0\n"
    "2, 4\n"
    "4, 4\n";

}  // namespace

TEST_SUITE("tables") {
  TEST_CASE("linear interpolation is exact at and between the rows") {
    const TimeTable t({0, 1, 3, 4}, {0, 2, 8, 6});
    CHECK(t.value(0.0) == 0.0);
    CHECK(t.value(0.5) == 1.0);
    CHECK(t.value(1.0) == 2.0);
    CHECK(t.value(2.0) == 5.0);
    CHECK(t.value(3.0) == 8.0);
    CHECK(t.value(3.5) == 7.0);
    CHECK(t.value(4.0) == 6.0);
    // The slope of the interval that holds t, the right one at a row.
    CHECK(t.rate(0.5) == 2.0);
    CHECK(t.rate(1.0) == 3.0);
    CHECK(t.rate(3.5) == -2.0);
  }

  TEST_CASE("hold keeps each row's value until the next row") {
    const TimeTable t({0, 1, 3, 4}, {0, 2, 8, 6}, Interp::kHold);
    CHECK(t.value(0.0) == 0.0);
    CHECK(t.value(0.999) == 0.0);
    CHECK(t.value(1.0) == 2.0);
    CHECK(t.value(2.9) == 2.0);
    CHECK(t.value(3.0) == 8.0);
    CHECK(t.value(4.0) == 6.0);
    CHECK(t.rate(2.0) == 0.0);
  }

  TEST_CASE("outside the rows: held, continued, or the end value when extrapolation is an error") {
    const TimeTable hold({0, 1, 3, 4}, {0, 2, 8, 6}, Interp::kLinear, Extrap::kHold);
    CHECK(hold.value(-1.0) == 0.0);
    CHECK(hold.value(5.0) == 6.0);
    CHECK(hold.rate(5.0) == 0.0);
    const TimeTable linear({0, 1, 3, 4}, {0, 2, 8, 6}, Interp::kLinear, Extrap::kLinear);
    CHECK(linear.value(-1.0) == -2.0);
    CHECK(linear.value(5.0) == 4.0);
    CHECK(linear.rate(-1.0) == 2.0);
    CHECK(linear.rate(5.0) == -2.0);
    // The default: the span is checked before a simulation, a solver's probe past the end gets
    // the end value.
    const TimeTable strict({0, 1, 3, 4}, {0, 2, 8, 6});
    CHECK(strict.value(4.001) == 6.0);
    CHECK(strict.rate(4.001) == 0.0);
  }

  TEST_CASE("a table that is not a table is refused") {
    CHECK_THROWS_AS(TimeTable({0}, {1}), Error);
    CHECK_THROWS_AS(TimeTable({0, 0}, {1, 2}), Error);
    CHECK_THROWS_AS(TimeTable({1, 0}, {1, 2}), Error);
    CHECK_THROWS_AS(TimeTable({0, 1}, {1, NAN}), Error);
    CHECK_THROWS_AS(TimeTable({0, 1}, {1, 2}, Interp::kHold, Extrap::kLinear), Error);
  }

  TEST_CASE("lookups forward, backward and at random agree with a linear search") {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> step(0.001, 0.01);
    std::vector<double> times{0.0}, values{0.0};
    for (int i = 1; i < 10000; ++i) {
      times.push_back(times.back() + step(rng));
      values.push_back(std::sin(static_cast<double>(i)));
    }
    const TimeTable table(times, values, Interp::kHold, Extrap::kHold);
    auto expected = [&](double t) {
      std::size_t i = 0;
      while (i + 1 < times.size() && times[i + 1] <= t) ++i;
      return values[i];
    };
    std::uniform_real_distribution<double> anywhere(0.0, times.back());
    int mismatches = 0;
    double t = 0.0;
    for (int k = 0; k < 3000; ++k) {
      // Mostly small steps forward, as a solver asks; sometimes back, sometimes anywhere.
      t = k % 10 == 9 ? anywhere(rng) : k % 10 == 8 ? std::max(0.0, t - 0.02) : t + step(rng) / 3;
      t = std::min(t, times.back());
      mismatches += table.value(t) != expected(t);
      mismatches += table.value(times[static_cast<std::size_t>(k) * 3]) !=
                    values[static_cast<std::size_t>(k) * 3];
    }
    CHECK(mismatches == 0);
  }

  TEST_CASE("a model's table input: the column by name or by number, hold, relative path") {
    const Folder folder("bondgraph_table_model");
    folder.write("forces.csv",
                 "time,front,rear\n"
                 "0,0,10\n"
                 "1,2,20\n"
                 "3,8,40\n");
    std::filesystem::create_directories(folder.path("models"));
    folder.write("models/m.bg",
                 "bondgraph 1\n"
                 "param which = 3\n"
                 "input a = table(\"../forces.csv\", column = \"front\")\n"
                 "input b = table(\"../forces.csv\", column = which, interpolation = hold)\n"
                 "input c = rate(a)\n"
                 "input d = 2 * a + b\n"
                 "Sf A = a\nSf B = b\nSf C = c\nSf D = d\n"
                 "0 j\nC k = 1\nbond A -> j\nbond B -> j\nbond C -> j\nbond D -> j\nbond j -> k\n"
                 "simulate t_end = 3\n");
    SourceManager sources;
    const Model m = load_model(folder.path("models/m.bg"), sources);
    const EquationSystem s = test::derive(m.graph);
    const InputFunction u = signal_inputs(m, s);
    std::vector<double> v(4);
    std::vector<std::string> names;
    for (const InputVariable& in : s.inputs()) names.push_back(in.name);
    CHECK(names == std::vector<std::string>{"A", "B", "C", "D"});
    u(0.5, v);
    CHECK(v == std::vector<double>{1.0, 10.0, 2.0, 12.0});
    u(2.0, v);
    CHECK(v == std::vector<double>{5.0, 20.0, 3.0, 30.0});
    u(3.0, v);
    CHECK(v == std::vector<double>{8.0, 40.0, 3.0, 56.0});
  }

  TEST_CASE("a unit after a table or an expression converts it to SI and is the input's unit") {
    const Folder folder("bondgraph_table_units");
    folder.write("forces.csv", "time,front\n0,0\n1,2\n3,8\n");
    folder.write("m.bg",
                 "bondgraph 1\n"
                 "input push = table(\"forces.csv\", column = \"front\") [kN]\n"
                 "input kick = 3 * step(t - 1) [kN]\n"
                 "input slope = rate(push)\n"
                 "input lift = 5 * sin(t) [mm]\n"
                 "input speed = rate(lift)\n"
                 "param tau = 1 [s]\n"
                 "Se A = push\nSe B = kick\nSe C = slope * tau\nSf D = speed\n"
                 "1 v\nI mass = 2 [kg]\n0 w\nC k = 1 [m/N]\n"
                 "bond A -> v\nbond B -> v\nbond C -> v\nbond v -> mass\nbond D -> w -> k\n"
                 "simulate t_end = 3 [s]\n");
    SourceManager sources;
    const Model m = load_model(folder.path("m.bg"), sources);
    const Dimension newton = Dimension::of(1, 1, -2);
    CHECK(quantity_dimension(m, "push") == newton);
    CHECK(quantity_dimension(m, "kick") == newton);
    CHECK(quantity_dimension(m, "slope") == newton / Dimension::of(0, 0, 1));
    CHECK(quantity_dimension(m, "lift") == Dimension::of(0, 1, 0));
    CHECK(quantity_dimension(m, "speed") == Dimension::of(0, 1, -1));
    // every bond's domain follows, the flow source's from rate(lift) in m/s
    for (const auto& d : m.bond_domains) CHECK(d == Domain::kTranslation);
    const EquationSystem s = test::derive(m.graph);
    std::vector<double> v(4);
    signal_inputs(m, s)(2.0, v);
    // 5 kN at t = 2 (front is 5 there), 3 kN after t = 1, 3 kN/s of slope, 5 mm/s * cos(2)
    CHECK(v[0] == doctest::Approx(5000.0));
    CHECK(v[1] == doctest::Approx(3000.0));
    CHECK(v[2] == doctest::Approx(3000.0));
    CHECK(v[3] == doctest::Approx(5e-3 * std::cos(2.0)));
  }

  TEST_CASE("a loop reads one file per iteration: {n} in the file's name and the column's") {
    const Folder folder("bondgraph_table_loop");
    folder.write("axle1.csv", "time,load1\n0,1\n10,1\n");
    folder.write("axle2.csv", "time,load2\n0,2\n10,4\n");
    folder.write("m.bg",
                 "bondgraph 1\n"
                 "0 j\nC k = 1\nbond j -> k\n"
                 "for n = 1 .. 2\n"
                 "  input f{n} = table(\"axle{n}.csv\", column = \"load{n}\")\n"
                 "  Sf F{n} = f{n}\n"
                 "  bond F{n} -> j\n"
                 "end\n");
    SourceManager sources;
    const Model m = load_model(folder.path("m.bg"), sources);
    const EquationSystem s = test::derive(m.graph);
    std::vector<double> v(2);
    signal_inputs(m, s)(5.0, v);
    CHECK(v == std::vector<double>{1.0, 3.0});
  }

  TEST_CASE("a mass driven by a tabulated force follows the closed form") {
    const Folder folder("bondgraph_table_mass");
    folder.write("ramp.csv", kRamp);
    folder.write("mass.bg",
                 "bondgraph 1\n"
                 "param m = 2 [kg]\n"
                 "Se F = force\n"
                 "I mass = m\n"
                 "bond F -> mass\n"
                 "input force = table(\"ramp.csv\", column = \"force\")\n"
                 "output v = flow(mass)\n"
                 "simulate t_end = 4 [s], dt = 10 [ms]\n");
    SourceManager sources;
    const Model m = load_model(folder.path("mass.bg"), sources);
    const SimulationResult r = test::simulate_loaded(m, 1e-10, 1e-12);
    REQUIRE(r.ok);
    REQUIRE(r.names.front() == "v");
    // p = ∫F dt: t² up to 2 s, then 4 + 4 (t − 2); v = p / m.
    double worst = 0.0;
    for (std::size_t i = 0; i < r.time.size(); ++i) {
      const double t = r.time[i];
      const double p = t <= 2.0 ? t * t : 4.0 + 4.0 * (t - 2.0);
      worst = std::max(worst, std::abs(r.columns[0][i] - p / 2.0));
    }
    CHECK(r.time.back() == doctest::Approx(4.0));
    CHECK(worst < 1e-6);
  }

  TEST_CASE("a simulation longer than the table is an error before it starts, naming the range") {
    const Folder folder("bondgraph_table_span");
    folder.write("ramp.csv", kRamp);
    folder.write("m.bg",
                 "bondgraph 1\n"
                 "Se F = force\nI mass = 1\nbond F -> mass\n"
                 "input force = table(\"ramp.csv\", column = 2)\n"
                 "simulate t_end = 4\n");
    CHECK(errors_of(folder, "m.bg").empty());
    ParseOptions longer;
    longer.overrides = {{"t_end", "6"}};
    CHECK(errors_of(folder, "m.bg", longer) ==
          "m.bg:5:7: error: input 'force': the table 'ramp.csv' covers t = 0 .. 4 s, but the "
          "simulation runs over t = 0 .. 6 s; extend the table, shorten the simulation, or choose "
          "extrapolate = hold or linear\n"
          "  input force = table(\"ramp.csv\", column = 2)\n"
          "        ^\n");
    // For another span, the same check as a call.
    SourceManager sources;
    const fs::path saved = fs::current_path();
    fs::current_path(folder.path(""));
    const Model m = load_model("m.bg", sources);
    fs::current_path(saved);
    CHECK_NOTHROW(check_table_spans(m, 0.5, 3.0));
    CHECK_THROWS_WITH_AS(
        check_table_spans(m, -1.0, 3.0),
        "m.bg:5:7: error: input 'force': the table 'ramp.csv' covers t = 0 .. 4 s, but the "
        "simulation runs over t = -1 .. 3 s; extend the table, shorten the simulation, or choose "
        "extrapolate = hold or linear",
        ModelError);
    // Extrapolating as asked: no error.
    folder.write("hold.bg",
                 "bondgraph 1\n"
                 "Se F = force\nI mass = 1\nbond F -> mass\n"
                 "input force = table(\"ramp.csv\", column = 2, extrapolate = hold)\n"
                 "simulate t_end = 40\n");
    CHECK(errors_of(folder, "hold.bg").empty());
  }

  TEST_CASE("road_excitation counts a table input among the other inputs") {
    const Folder folder("bondgraph_table_road");
    folder.write("load.csv", "t,load\n0,100\n20,100\n");
    folder.write("m.bg",
                 "bondgraph 1\n"
                 "param v = 20\n"
                 "input z = iso8608(class = A, speed = v, seed = 1)\n"
                 "input zdot = rate(z)\n"
                 "input load = table(\"load.csv\")\n"
                 "input load_rate = rate(load)\n"
                 "Sf road = zdot\nSe weight = load\nSe weight_rate = load_rate\n"
                 "0 tyre\nC kt = 1e-5\n1 body\nI m = 100\n"
                 "bond road -> tyre -> kt\nbond tyre -> body -> m\nbond weight -> body\n"
                 "bond weight_rate -> body\n");
    SourceManager sources;
    const Model m = load_model(folder.path("m.bg"), sources);
    const EquationSystem s = test::derive(m.graph);
    const RoadExcitation ex = road_excitation(m, s);
    REQUIRE(ex.channels.size() == 1);
    CHECK(ex.channels[0].derivative == 1);
    CHECK(ex.other_inputs == std::vector<std::string>{"weight", "weight_rate"});
  }
}
