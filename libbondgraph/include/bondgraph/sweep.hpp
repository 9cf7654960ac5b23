#pragma once
/// @file
/// Sweeps: a set of axes (lists, grids, Latin hypercube and random samples, seed replicates)
/// whose Cartesian product makes the cases, a case evaluator that turns one case into a row of
/// numbers, and a thread pool that runs every case and returns the table. See docs/sweeps.md.
///
/// The library knows nothing of how a case is evaluated: the evaluator is a callback. bgsim's
/// `sweep` command supplies one that loads a `.bg` model with the case's `--set` overrides
/// (the parser is a layer above this library, which must not depend on it).
///
/// Determinism: a case's axis values and its seed depend on the sweep's seed and the case's
/// index only, never on the thread or process that evaluates it, so the table is bit for bit the
/// same whatever the number of threads (or MPI ranks) as long as the evaluator is a pure function
/// of the case.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace bondgraph {

/// What an axis sets in the case it is part of; the evaluator decides what that means.
enum class AxisRole : std::uint8_t {
  kParameter,  ///< a model parameter (a `--set NAME=VALUE` override)
  kSetting,    ///< a simulation setting (t_end, dt, rtol, ...), also an override
  kRoadClass,  ///< the ISO 8608 class of the model's road: a label axis, 'A' … 'H'
  kSeed,       ///< a replicate: the value is a seed derived from the sweep's seed (below)
};

/// "parameter", "setting", "road_class", "seed".
[[nodiscard]] const char* to_string(AxisRole role);

/// One axis of the sweep. A value axis has `values`; a label axis (road class) has `labels`
/// and its cases' numeric value is the label's index.
struct SweepAxis {
  std::string name;  ///< the parameter or setting name; "road_class"; "seed"
  AxisRole role = AxisRole::kParameter;
  std::string unit;  ///< the unit `values` are in ("km/h", "N*m^2"); empty: SI or none
  std::vector<double> values;
  std::vector<std::string> labels;
};

/// A range sampled by a Latin hypercube or at random.
struct SampledRange {
  std::string name;
  AxisRole role = AxisRole::kParameter;
  std::string unit;
  double low = 0.0;   ///< in `unit`
  double high = 1.0;  ///< in `unit`; high > low (both > 0 on a log scale)
  bool log_scale = false;
};

/// One factor of the product that makes the cases: a single axis of listed values, or a joint
/// sample of several ranges (each sample is one point in all of them at once).
struct SweepFactor {
  enum class Kind : std::uint8_t {
    kAxis,            ///< `axis`: each of its values (or labels)
    kLatinHypercube,  ///< `ranges` × `samples`: one sample in each of `samples` equal strata
                      ///< of every range, the strata paired by random permutations
    kRandom,          ///< `ranges` × `samples`: independent uniform samples
    kReplicates,      ///< `samples` seeds, an axis named "seed" of role kSeed
  };
  Kind kind = Kind::kAxis;
  SweepAxis axis;                    ///< kAxis
  std::vector<SampledRange> ranges;  ///< kLatinHypercube, kRandom
  std::size_t samples = 0;           ///< kLatinHypercube, kRandom, kReplicates
};

/// Axis values of `count` points from `low` to `high` inclusive, evenly spaced (or evenly in
/// the logarithm, each point rounded to 14 significant digits). Throws Error for count 0, a non-finite bound, or a log grid not above zero.
[[nodiscard]] std::vector<double> grid_values(double low, double high, std::size_t count,
                                              bool log_scale);

/// A 64-bit mix of two words (SplitMix64's finaliser over a ⊕ golden-ratio-spread b): the one
/// way every seed of a sweep is derived, so that it is the same on every machine.
[[nodiscard]] std::uint64_t mix_seed(std::uint64_t a, std::uint64_t b);

/// The expanded sweep: its axes (one per listed axis, per sampled range, per replicate
/// factor), in factor order, and every sample drawn. Cases are the Cartesian product of the
/// factors, the first factor varying slowest.
class SweepPlan {
 public:
  /// Throws Error for an empty factor, a range with high ≤ low, a log range not above zero, or
  /// more than 2⁵³ cases.
  SweepPlan(std::vector<SweepFactor> factors, std::uint64_t seed);

  [[nodiscard]] std::size_t size() const { return cases_; }
  [[nodiscard]] std::uint64_t seed() const { return seed_; }
  [[nodiscard]] const std::vector<SweepAxis>& axes() const { return axes_; }
  [[nodiscard]] const std::vector<SweepFactor>& factors() const { return factors_; }
  /// The value of every axis in case `index` (in the axis's unit; a label axis: the label's
  /// index). Throws Error for an index out of range.
  [[nodiscard]] std::vector<double> point(std::size_t index) const;
  /// The case's own seed, mix_seed(sweep seed, index): for any randomness of its evaluation.
  [[nodiscard]] std::uint64_t case_seed(std::size_t index) const;

 private:
  std::vector<SweepFactor> factors_;
  std::uint64_t seed_;
  std::size_t cases_ = 1;
  std::vector<SweepAxis> axes_;
  std::vector<std::size_t> first_axis_;  // per factor: its first axis
  std::vector<std::size_t> stride_;      // per factor: cases per step of it
  std::vector<std::size_t> extent_;      // per factor: its number of points
  // per factor, per axis of it: the values of its points (sampled factors hold their samples)
  std::vector<std::vector<std::vector<double>>> columns_;
};

/// One case as the evaluator sees it.
struct SweepCase {
  std::size_t index = 0;
  std::uint64_t seed = 0;      ///< SweepPlan::case_seed
  std::vector<double> values;  ///< per axis of the plan, SweepPlan::point
  const SweepPlan* plan = nullptr;
  /// The label of a label axis (road class) in this case.
  [[nodiscard]] const std::string& label(std::size_t axis) const;
};

/// A result column: its name and unit ("cab.acc.rms", "m/s^2").
struct ResultColumn {
  std::string name;
  std::string unit;
};

/// What the sweep computes for each case: the columns it fills and the function that fills
/// them. `evaluate` is called from several threads at once, so it must be safe to call
/// concurrently, and should be a pure function of the case so that results do not depend on
/// the schedule. It returns one value per column; it throws to fail the case (the message
/// becomes the row's error; the other cases go on).
struct SweepEvaluator {
  std::vector<ResultColumn> columns;
  std::function<std::vector<double>(const SweepCase&)> evaluate;
};

struct SweepRow {
  std::size_t index = 0;
  std::vector<double> point;   ///< per axis
  bool ok = false;
  std::string error;           ///< why the case failed; empty when ok
  std::vector<double> values;  ///< per column; NaN everywhere when the case failed
};

/// The results: a row per case, in case order.
struct SweepTable {
  std::vector<SweepAxis> axes;
  std::vector<ResultColumn> columns;
  std::vector<SweepRow> rows;
  [[nodiscard]] std::size_t failed() const;
};

/// Evaluates case `index`: never throws for the evaluator's errors (they make a failed row);
/// throws Error when it returns the wrong number of values (a bug of the evaluator, reported as
/// the row's error too), or for an index out of range.
[[nodiscard]] SweepRow evaluate_case(const SweepPlan& plan, const SweepEvaluator& evaluator,
                                     std::size_t index);

struct SweepRunOptions {
  unsigned threads = 0;  ///< 0: std::thread::hardware_concurrency(); cases are handed out one
                         ///< at a time, so a slow case never holds up a thread's queue
  /// Called after each case with (cases done, cases in all), under a lock, from the thread
  /// that finished it. Must not throw.
  std::function<void(std::size_t done, std::size_t total)> progress;
  /// The indices of the cases to run, in the order they are handed out (a resumed sweep: the
  /// cases it has not finished); unset: every case of the plan. `total` above is their number.
  std::optional<std::vector<std::size_t>> cases;
  /// When set, each row is given here as its case finishes, in the order they finish, under
  /// the lock `progress` is called under (and before it), and the returned table has no rows:
  /// the caller writes them out, so a sweep of any size holds only its running cases in memory.
  /// Must not throw.
  std::function<void(SweepRow&& row)> on_row;
};

/// Runs every case of `plan` (or `options.cases`) on a thread pool and returns the table, its
/// rows in case order (none when `options.on_row` takes them). Throws Error for a case index out
/// of range.
[[nodiscard]] SweepTable run_sweep(const SweepPlan& plan, const SweepEvaluator& evaluator,
                                   const SweepRunOptions& options = {});

/// The two-sided 95 % quantile of Student's t with `dof` degrees of freedom, t₀.₉₇₅(ν): the
/// factor of s/√n in a 95 % confidence interval of a mean of ν + 1 samples. Throws Error for
/// dof 0.
[[nodiscard]] double student_t_975(std::size_t dof);

/// Statistics of one column over the seeds of one group.
struct ColumnSummary {
  std::size_t count = 0;    ///< rows that succeeded
  double mean = 0.0;        ///< NaN when count is 0
  double stddev = 0.0;      ///< sample standard deviation (n − 1); NaN when count < 2
  double ci95_low = 0.0;    ///< mean ∓ t₀.₉₇₅(n − 1) s/√n; NaN when count < 2
  double ci95_high = 0.0;
};

/// A group: the rows that share every axis value but the seed axes'.
struct GroupSummary {
  std::vector<double> point;  ///< per axis; NaN for the seed axes
  std::size_t rows = 0;       ///< rows in the group, failed ones included
  std::vector<ColumnSummary> columns;
};

/// One group per distinct point of the non-seed axes, in order of first appearance.
[[nodiscard]] std::vector<GroupSummary> summarize(const SweepTable& table);

/// summarize() of rows given one at a time, for a table that is written out as it is computed
/// rather than held: it keeps each row's values (8 bytes a column) and its group, not the row.
/// The rows added in case order give summarize()'s groups bit for bit (the same sums in the
/// same order; it is how summarize() is computed).
class SweepSummarizer {
 public:
  SweepSummarizer(const std::vector<SweepAxis>& axes, std::size_t columns);
  /// Throws Error when the row's point or values do not fit the axes and columns.
  void add(const SweepRow& row);
  [[nodiscard]] std::vector<GroupSummary> groups() const;

 private:
  std::vector<bool> seed_axis_;
  std::size_t columns_;
  std::map<std::vector<double>, std::size_t> index_;  // the non-seed point: its group
  std::vector<GroupSummary> groups_;                  // point and rows (statistics: groups())
  std::vector<std::size_t> group_of_;                 // per row added
  std::vector<bool> ok_;                              // per row added
  std::vector<double> values_;                        // per row added, `columns_` each
};

}  // namespace bondgraph
