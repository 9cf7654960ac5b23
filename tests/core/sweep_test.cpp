// The library's sweep: the cases a plan makes, Latin hypercube and random samples, seeds,
// determinism over thread counts, failing cases as rows, Student's t and the groups' intervals.

#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <numbers>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/sweep.hpp"

using namespace bondgraph;

namespace {

SweepFactor values_factor(const std::string& name, std::vector<double> values) {
  SweepFactor f;
  f.axis.name = name;
  f.axis.values = std::move(values);
  return f;
}

SweepFactor sample_factor(SweepFactor::Kind kind, std::size_t n, std::vector<SampledRange> r) {
  SweepFactor f;
  f.kind = kind;
  f.samples = n;
  f.ranges = std::move(r);
  return f;
}

SweepFactor seeds_factor(std::size_t n) {
  SweepFactor f;
  f.kind = SweepFactor::Kind::kReplicates;
  f.samples = n;
  return f;
}

bool same_bits(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

// A Monte Carlo estimate that uses the case's seed: the mean of 2000 uniforms drawn from it,
// plus the axis values, so that a row depends on everything a case carries.
SweepEvaluator monte_carlo_evaluator() {
  SweepEvaluator e;
  e.columns = {{"estimate", ""}, {"sum_of_axes", ""}};
  e.evaluate = [](const SweepCase& c) {
    double s = 0.0;
    for (std::uint64_t k = 0; k < 2000; ++k)
      s += static_cast<double>(mix_seed(c.seed, k) >> 11) * 0x1p-53;
    double axes = 0.0;
    for (const double v : c.values) axes += v;
    return std::vector<double>{s / 2000.0, axes};
  };
  return e;
}

}  // namespace

TEST_CASE("Sweep: a grid keeps its ends exactly and spaces its points evenly") {
  const std::vector<double> g = grid_values(0.1, 0.7, 4, false);
  REQUIRE(g.size() == 4);
  CHECK(g.front() == 0.1);
  CHECK(g.back() == 0.7);
  CHECK(g[1] == doctest::Approx(0.3).epsilon(1e-15));
  const std::vector<double> lg = grid_values(1e6, 1e9, 4, true);
  CHECK(lg.front() == 1e6);
  CHECK(lg.back() == 1e9);
  CHECK(lg[1] == 1e7);  // to 15 digits: not the 1.0000000000000002e7 of exp(log(...))
  CHECK(lg[2] == 1e8);
  CHECK(grid_values(5.25e7, 2.1e8, 3, true)[1] == 1.05e8);
  CHECK_THROWS_WITH_AS((void)grid_values(0.0, 1.0, 3, true),
                       "a logarithmic grid's bounds must be above zero", Error);
  CHECK_THROWS_AS((void)grid_values(0.0, 1.0, 0, false), Error);
}

TEST_CASE("Sweep: the cases are the product of the factors, the first varying slowest") {
  SweepFactor cls;
  cls.axis.name = "road_class";
  cls.axis.role = AxisRole::kRoadClass;
  cls.axis.labels = {"A", "B", "C"};
  const SweepPlan plan({values_factor("k", {1.0, 2.0}), cls, seeds_factor(4)}, 7);
  REQUIRE(plan.size() == 2 * 3 * 4);
  REQUIRE(plan.axes().size() == 3);
  CHECK(plan.axes()[1].role == AxisRole::kRoadClass);
  CHECK(plan.axes()[2].role == AxisRole::kSeed);
  for (std::size_t i = 0; i < plan.size(); ++i) {
    const std::vector<double> p = plan.point(i);
    CHECK(p[0] == (i / 12 == 0 ? 1.0 : 2.0));
    CHECK(p[1] == static_cast<double>((i / 4) % 3));
    CHECK(p[2] == plan.point(i % 4)[2]);  // the same seeds at every design point
  }
  SweepCase c;
  c.plan = &plan;
  c.values = plan.point(5);
  CHECK(c.label(1) == "B");
  CHECK_THROWS_AS((void)plan.point(24), Error);
}

TEST_CASE("Sweep: seeds are whole numbers below 2^32 that differ and depend on the sweep's seed") {
  const SweepPlan a({seeds_factor(50)}, 1);
  const SweepPlan b({seeds_factor(50)}, 2);
  std::set<double> seen;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double s = a.point(i)[0];
    CHECK(s == std::floor(s));
    CHECK(s >= 0.0);
    CHECK(s < 0x1p32);
    seen.insert(s);
    CHECK(s != b.point(i)[0]);
  }
  CHECK(seen.size() == 50);
  // A case's own seed is a function of the sweep's seed and its index only.
  CHECK(a.case_seed(3) == SweepPlan({seeds_factor(50)}, 1).case_seed(3));
  CHECK(a.case_seed(3) != a.case_seed(4));
  CHECK(a.case_seed(3) != b.case_seed(3));
}

TEST_CASE("Sweep: a Latin hypercube puts one sample in each stratum of every range") {
  for (const std::size_t n : {1, 2, 7, 50, 333}) {
    std::vector<SampledRange> ranges(3);
    ranges[0] = {"a", AxisRole::kParameter, "", -1.0, 3.0, false};
    ranges[1] = {"b", AxisRole::kParameter, "N/m", 1e3, 1e6, true};
    ranges[2] = {"c", AxisRole::kSetting, "", 0.0, 1.0, false};
    const SweepPlan plan({sample_factor(SweepFactor::Kind::kLatinHypercube, n, ranges)}, 42);
    REQUIRE(plan.size() == n);
    for (std::size_t j = 0; j < ranges.size(); ++j) {
      std::vector<int> hits(n, 0);
      for (std::size_t i = 0; i < n; ++i) {
        const double v = plan.point(i)[j];
        const SampledRange& r = ranges[j];
        const double u = r.log_scale ? (std::log(v) - std::log(r.low)) / (std::log(r.high) - std::log(r.low))
                                     : (v - r.low) / (r.high - r.low);
        REQUIRE(u >= 0.0);
        REQUIRE(u < 1.0 + 1e-12);
        const auto stratum = std::min(n - 1, static_cast<std::size_t>(u * static_cast<double>(n)));
        ++hits[stratum];
      }
      for (std::size_t s = 0; s < n; ++s) {
        CAPTURE(n);
        CAPTURE(j);
        CAPTURE(s);
        CHECK(hits[s] == 1);
      }
    }
    // Reproducible from the seed; another seed pairs the strata otherwise.
    const SweepPlan again({sample_factor(SweepFactor::Kind::kLatinHypercube, n, ranges)}, 42);
    const SweepPlan other({sample_factor(SweepFactor::Kind::kLatinHypercube, n, ranges)}, 43);
    bool differs = false;
    for (std::size_t i = 0; i < n; ++i) {
      CHECK(plan.point(i) == again.point(i));
      differs = differs || plan.point(i) != other.point(i);
    }
    CHECK(differs);
  }
}

TEST_CASE("Sweep: random samples are uniform in their ranges") {
  std::vector<SampledRange> ranges = {{"x", AxisRole::kParameter, "", 2.0, 4.0, false}};
  const std::size_t n = 20000;
  const SweepPlan plan({sample_factor(SweepFactor::Kind::kRandom, n, ranges)}, 9);
  double sum = 0.0, sum_sq = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double v = plan.point(i)[0];
    REQUIRE(v >= 2.0);
    REQUIRE(v < 4.0);
    sum += v;
    sum_sq += v * v;
  }
  const double mean = sum / static_cast<double>(n);
  const double var = sum_sq / static_cast<double>(n) - mean * mean;
  // Uniform on [2, 4): mean 3, variance 1/3; the standard error of the mean is 0.0041.
  CHECK(mean == doctest::Approx(3.0).epsilon(0.005));
  CHECK(var == doctest::Approx(1.0 / 3.0).epsilon(0.03));
}

TEST_CASE("Sweep: a bad plan is refused with the axis named") {
  std::vector<SampledRange> bad = {{"eta", AxisRole::kParameter, "", 2.0, 1.0, false}};
  CHECK_THROWS_WITH_AS(SweepPlan({sample_factor(SweepFactor::Kind::kLatinHypercube, 3, bad)}, 1),
                       "range 'eta' needs finite bounds with low < high", Error);
  CHECK_THROWS_WITH_AS(SweepPlan({values_factor("k", {})}, 1), "axis 'k' has no values", Error);
  CHECK_THROWS_WITH_AS(SweepPlan({seeds_factor(2), seeds_factor(3)}, 1),
                       "a sweep has at most one set of seed replicates", Error);
}

TEST_CASE("Sweep: results are bit for bit the same on 1, 2 and 5 threads") {
  std::vector<SampledRange> ranges = {{"x", AxisRole::kParameter, "", 0.0, 1.0, false},
                                      {"y", AxisRole::kParameter, "", 1.0, 100.0, true}};
  const SweepPlan plan({sample_factor(SweepFactor::Kind::kLatinHypercube, 40, ranges),
                        seeds_factor(5)},
                       2026);
  const SweepEvaluator e = monte_carlo_evaluator();
  SweepRunOptions one;
  one.threads = 1;
  const SweepTable reference = run_sweep(plan, e, one);
  REQUIRE(reference.rows.size() == 200);
  for (const unsigned threads : {2U, 5U}) {
    SweepRunOptions o;
    o.threads = threads;
    std::size_t calls = 0;
    o.progress = [&calls](std::size_t done, std::size_t total) {
      ++calls;
      CHECK(done <= total);
    };
    const SweepTable t = run_sweep(plan, e, o);
    CHECK(calls == 200);
    REQUIRE(t.rows.size() == reference.rows.size());
    for (std::size_t i = 0; i < t.rows.size(); ++i) {
      CHECK(t.rows[i].index == i);
      CHECK(t.rows[i].ok);
      for (std::size_t c = 0; c < 2; ++c) CHECK(same_bits(t.rows[i].values[c], reference.rows[i].values[c]));
      for (std::size_t k = 0; k < 3; ++k) CHECK(same_bits(t.rows[i].point[k], reference.rows[i].point[k]));
    }
  }
  // The cases' seeds are independent streams: the estimates scatter like means of 2000 uniforms
  // (standard deviation sqrt(1/12/2000) = 0.00645).
  double sum = 0.0, sum_sq = 0.0;
  for (const SweepRow& r : reference.rows) {
    sum += r.values[0];
    sum_sq += r.values[0] * r.values[0];
  }
  const double mean = sum / 200.0;
  const double sd = std::sqrt((sum_sq - 200.0 * mean * mean) / 199.0);
  CHECK(mean == doctest::Approx(0.5).epsilon(0.003));
  CHECK(sd == doctest::Approx(std::sqrt(1.0 / 12.0 / 2000.0)).epsilon(0.2));
}

TEST_CASE(
    "Sweep: a list of cases, handed over row by row as they finish, gives the whole run's rows") {
  const SweepPlan plan({values_factor("x", {0.1, 0.2, 0.3, 0.4, 0.5}), seeds_factor(6)}, 77);
  const SweepEvaluator e = monte_carlo_evaluator();
  SweepRunOptions all;
  all.threads = 1;
  const SweepTable reference = run_sweep(plan, e, all);
  REQUIRE(reference.rows.size() == 30);
  // A resumed sweep's cases: some of them, in any order; the rows go to on_row, not the table.
  std::vector<std::size_t> cases;
  for (std::size_t i = 30; i-- > 0;) {
    if (i % 3 != 1) cases.push_back(i);
  }
  SweepRunOptions o;
  o.threads = 2;
  o.cases = cases;
  std::vector<SweepRow> got;
  std::size_t last_done = 0;
  o.on_row = [&got](SweepRow&& row) { got.push_back(std::move(row)); };
  o.progress = [&](std::size_t done, std::size_t total) {
    CHECK(total == cases.size());
    CHECK(done == got.size());  // on_row comes first, under the same lock
    last_done = done;
  };
  const SweepTable t = run_sweep(plan, e, o);
  CHECK(t.rows.empty());
  CHECK(last_done == cases.size());
  REQUIRE(got.size() == cases.size());
  std::set<std::size_t> seen;
  for (const SweepRow& row : got) {
    CHECK(row.index % 3 != 1);
    CHECK(seen.insert(row.index).second);
    const SweepRow& ref = reference.rows[row.index];
    REQUIRE(row.values.size() == ref.values.size());
    for (std::size_t c = 0; c < row.values.size(); ++c)
      CHECK(same_bits(row.values[c], ref.values[c]));
    for (std::size_t k = 0; k < row.point.size(); ++k) CHECK(same_bits(row.point[k], ref.point[k]));
  }
  // Kept in the table, the listed cases' rows are in case order.
  SweepRunOptions kept;
  kept.threads = 2;
  kept.cases = cases;
  const SweepTable k = run_sweep(plan, e, kept);
  REQUIRE(k.rows.size() == cases.size());
  for (std::size_t i = 1; i < k.rows.size(); ++i) CHECK(k.rows[i - 1].index < k.rows[i].index);
  SweepRunOptions bad;
  bad.cases = std::vector<std::size_t>{3, 30};
  CHECK_THROWS_WITH_AS((void)run_sweep(plan, e, bad), "case 30 is out of range (the sweep has 30)",
                       Error);
}

TEST_CASE("Sweep: a failing case is a row with its error, the others go on") {
  const SweepPlan plan({values_factor("k", {1.0, 2.0, 3.0, 4.0, 5.0})}, 1);
  SweepEvaluator e;
  e.columns = {{"twice", "N/m"}};
  e.evaluate = [](const SweepCase& c) {
    if (c.values[0] == 3.0) throw Error("k = 3 is not allowed here");
    if (c.values[0] == 5.0) return std::vector<double>{1.0, 2.0};  // an evaluator's bug
    return std::vector<double>{2.0 * c.values[0]};
  };
  SweepRunOptions o;
  o.threads = 2;
  const SweepTable t = run_sweep(plan, e, o);
  REQUIRE(t.rows.size() == 5);
  CHECK(t.failed() == 2);
  CHECK(t.rows[0].ok);
  CHECK(t.rows[0].values[0] == 2.0);
  CHECK(t.rows[3].values[0] == 8.0);
  CHECK_FALSE(t.rows[2].ok);
  CHECK(t.rows[2].error == "k = 3 is not allowed here");
  CHECK(std::isnan(t.rows[2].values[0]));
  CHECK_FALSE(t.rows[4].ok);
  CHECK(t.rows[4].error == "internal: the evaluator returned 2 values for 1 columns");
}

TEST_CASE("Sweep: Student's t quantile against its closed forms and tables") {
  // ν = 1 (Cauchy): tan(0.475 π); ν = 2: F(t) = 1/2 + t / (2 sqrt(2 + t²)).
  CHECK(student_t_975(1) == doctest::Approx(std::tan(0.475 * std::numbers::pi)).epsilon(1e-12));
  CHECK(student_t_975(2) == doctest::Approx(0.95 * std::sqrt(2.0 / (1.0 - 0.95 * 0.95))).epsilon(1e-12));
  CHECK(student_t_975(10) == doctest::Approx(2.228138852).epsilon(1e-9));
  CHECK(student_t_975(19) == doctest::Approx(2.093024054).epsilon(1e-9));
  CHECK(student_t_975(30) == doctest::Approx(2.042272456).epsilon(1e-9));
  // Past 200 degrees of freedom, an asymptotic expansion; it joins the exact values (these from
  // mpmath, betainc to 30 digits).
  CHECK(student_t_975(200) == doctest::Approx(1.971896224).epsilon(1e-9));
  CHECK(student_t_975(201) == doctest::Approx(1.971836507).epsilon(1e-9));
  CHECK(student_t_975(1000) == doctest::Approx(1.962339081).epsilon(1e-9));
  CHECK(student_t_975(100000000) == doctest::Approx(1.959964008).epsilon(1e-9));
  CHECK_THROWS_AS((void)student_t_975(0), Error);
}

TEST_CASE("Sweep: groups gather the seeds of a design point, with mean and 95 % interval") {
  SweepTable t;
  // (Built whole: GCC 12 warns falsely of -Wrestrict for names assigned after a resize.)
  t.axes = {SweepAxis{"k", AxisRole::kParameter, "", {}, {}},
            SweepAxis{"seed", AxisRole::kSeed, "", {}, {}}};
  t.columns = {{"y", ""}};
  const std::vector<std::vector<double>> data = {{1.0, 2.0, 4.0}, {10.0, 10.0, 13.0}};
  for (std::size_t g = 0; g < 2; ++g) {
    for (std::size_t s = 0; s < 3; ++s) {
      SweepRow r;
      r.index = t.rows.size();
      r.point = {static_cast<double>(g), static_cast<double>(100 + s)};
      r.ok = true;
      r.values = {data[g][s]};
      t.rows.push_back(r);
    }
  }
  t.rows[5].ok = false;  // a failed seed is counted in rows, not in the statistics
  t.rows[5].values = {std::nan("")};
  const std::vector<GroupSummary> groups = summarize(t);
  REQUIRE(groups.size() == 2);
  CHECK(groups[0].rows == 3);
  CHECK(std::isnan(groups[0].point[1]));
  const ColumnSummary& a = groups[0].columns[0];
  CHECK(a.count == 3);
  CHECK(a.mean == doctest::Approx(7.0 / 3.0).epsilon(1e-15));
  // s² = ((4/3)² + (1/3)² + (5/3)²) / 2 = 7/3
  CHECK(a.stddev == doctest::Approx(std::sqrt(7.0 / 3.0)).epsilon(1e-14));
  const double half = student_t_975(2) * std::sqrt(7.0 / 3.0) / std::sqrt(3.0);
  CHECK(a.ci95_low == doctest::Approx(7.0 / 3.0 - half).epsilon(1e-14));
  CHECK(a.ci95_high == doctest::Approx(7.0 / 3.0 + half).epsilon(1e-14));
  const ColumnSummary& b = groups[1].columns[0];
  CHECK(groups[1].rows == 3);
  CHECK(b.count == 2);
  CHECK(b.mean == 10.0);
  CHECK(b.stddev == 0.0);
  CHECK(b.ci95_low == 10.0);
}
