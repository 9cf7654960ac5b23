#include "bondgraph/sweep.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <mutex>
#include <thread>

#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A counter-based stream of 64-bit words: word k is mix_seed(key, k). Its own uniform doubles
// and bounded integers (not <random>'s distributions, whose algorithms the standard leaves to
// the implementation), so that a sweep draws the same samples with any standard library.
class Stream {
 public:
  explicit Stream(std::uint64_t key) : key_(key) {}
  std::uint64_t next() { return mix_seed(key_, counter_++); }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1p-53; }  // [0, 1)
  std::uint64_t below(std::uint64_t n) {  // uniform in [0, n), n > 0, without bias
    const std::uint64_t limit = std::numeric_limits<std::uint64_t>::max() -
                                std::numeric_limits<std::uint64_t>::max() % n;
    for (;;) {
      const std::uint64_t x = next();
      if (x < limit) return x % n;
    }
  }

 private:
  std::uint64_t key_;
  std::uint64_t counter_ = 0;
};

std::uint64_t name_key(const std::string& name) {  // FNV-1a: a stream named, not numbered
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (const char c : name) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ULL;
  }
  return h;
}

double from_unit(const SampledRange& r, double u) {
  if (r.log_scale) return std::exp(std::log(r.low) + u * (std::log(r.high) - std::log(r.low)));
  return r.low + u * (r.high - r.low);
}

// The regularised incomplete beta function I_x(a, b), by its continued fraction (modified
// Lentz), through the symmetry I_x(a, b) = 1 − I_{1−x}(b, a) where the fraction converges slowly.
double incomplete_beta(double x, double a, double b) {
  if (x <= 0.0) return 0.0;
  if (x >= 1.0) return 1.0;
  if (x > (a + 1.0) / (a + b + 2.0)) return 1.0 - incomplete_beta(1.0 - x, b, a);
  const double log_prefactor = a * std::log(x) + b * std::log1p(-x) -
                               (std::lgamma(a) + std::lgamma(b) - std::lgamma(a + b)) -
                               std::log(a);
  const double tiny = 1e-300;
  double c = 1.0;
  double d = 1.0 - (a + b) * x / (a + 1.0);
  if (std::abs(d) < tiny) d = tiny;
  d = 1.0 / d;
  double f = d;
  for (int m = 1; m <= 1000; ++m) {
    const double dm = m;
    // even step: d_2m = m (b − m) x / ((a + 2m − 1)(a + 2m))
    double coefficient = dm * (b - dm) * x / ((a + 2.0 * dm - 1.0) * (a + 2.0 * dm));
    d = 1.0 + coefficient * d;
    c = 1.0 + coefficient / c;
    d = 1.0 / (std::abs(d) < tiny ? tiny : d);
    c = std::abs(c) < tiny ? tiny : c;
    f *= d * c;
    // odd step: d_2m+1 = −(a + m)(a + b + m) x / ((a + 2m)(a + 2m + 1))
    coefficient = -(a + dm) * (a + b + dm) * x / ((a + 2.0 * dm) * (a + 2.0 * dm + 1.0));
    d = 1.0 + coefficient * d;
    c = 1.0 + coefficient / c;
    d = 1.0 / (std::abs(d) < tiny ? tiny : d);
    c = std::abs(c) < tiny ? tiny : c;
    const double delta = d * c;
    f *= delta;
    if (std::abs(delta - 1.0) < 1e-15) break;
  }
  return std::exp(log_prefactor) * f;
}

}  // namespace

const char* to_string(AxisRole role) {
  switch (role) {
    case AxisRole::kParameter:
      return "parameter";
    case AxisRole::kSetting:
      return "setting";
    case AxisRole::kRoadClass:
      return "road_class";
    case AxisRole::kSeed:
      return "seed";
  }
  return "?";
}

std::uint64_t mix_seed(std::uint64_t a, std::uint64_t b) {
  std::uint64_t z = a + 0x9e3779b97f4a7c15ULL * (b + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

std::vector<double> grid_values(double low, double high, std::size_t count, bool log_scale) {
  if (count == 0) throw Error("a grid needs at least one point");
  if (!std::isfinite(low) || !std::isfinite(high))
    throw Error("a grid's bounds must be finite numbers");
  if (log_scale && !(low > 0.0 && high > 0.0))
    throw Error("a logarithmic grid's bounds must be above zero");
  std::vector<double> v(count);
  for (std::size_t i = 0; i < count; ++i) {
    if (count == 1) {
      v[i] = low;
      continue;
    }
    const double u = static_cast<double>(i) / static_cast<double>(count - 1);
    // The ends exactly as written, whatever the rounding of the steps between them.
    if (i == 0) {
      v[i] = low;
    } else if (i == count - 1) {
      v[i] = high;
    } else if (log_scale) {
      // In powers of ten, to 14 significant digits: a decade grid is 1e7, not the
      // 1.0000000000000002e7 or 9.9999999999999985e7 that the logarithms round to (these are
      // the grid's own points, not measurements: nothing is lost).
      const double x =
          std::pow(10.0, std::log10(low) + u * (std::log10(high) - std::log10(low)));
      char text[32];
      std::snprintf(text, sizeof text, "%.14g", x);
      v[i] = std::strtod(text, nullptr);
    } else {
      v[i] = low + u * (high - low);
    }
  }
  return v;
}

SweepPlan::SweepPlan(std::vector<SweepFactor> factors, std::uint64_t seed)
    : factors_(std::move(factors)), seed_(seed) {
  constexpr double kMaxCases = 0x1p53;
  double cases = 1.0;
  std::size_t replicate_factors = 0;
  for (std::size_t f = 0; f < factors_.size(); ++f) {
    SweepFactor& factor = factors_[f];
    first_axis_.push_back(axes_.size());
    std::vector<std::vector<double>> columns;
    switch (factor.kind) {
      case SweepFactor::Kind::kAxis: {
        SweepAxis& axis = factor.axis;
        if (axis.role == AxisRole::kRoadClass || !axis.labels.empty()) {
          if (axis.labels.empty()) throw Error("axis '" + axis.name + "' has no labels");
          axis.values.clear();
          for (std::size_t i = 0; i < axis.labels.size(); ++i)
            axis.values.push_back(static_cast<double>(i));
        }
        if (axis.values.empty()) throw Error("axis '" + axis.name + "' has no values");
        for (const double v : axis.values) {
          if (!std::isfinite(v)) throw Error("axis '" + axis.name + "' has a value that is not finite");
        }
        columns.push_back(axis.values);
        axes_.push_back(axis);
        extent_.push_back(axis.values.size());
        break;
      }
      case SweepFactor::Kind::kLatinHypercube:
      case SweepFactor::Kind::kRandom: {
        const bool lhs = factor.kind == SweepFactor::Kind::kLatinHypercube;
        if (factor.samples == 0) throw Error("a sample needs at least one point");
        if (factor.ranges.empty()) throw Error("a sample needs at least one range");
        const std::size_t n = factor.samples;
        for (std::size_t j = 0; j < factor.ranges.size(); ++j) {
          const SampledRange& r = factor.ranges[j];
          if (!std::isfinite(r.low) || !std::isfinite(r.high) || !(r.high > r.low))
            throw Error("range '" + r.name + "' needs finite bounds with low < high");
          if (r.log_scale && !(r.low > 0.0))
            throw Error("range '" + r.name + "' is logarithmic: its bounds must be above zero");
          // One stream per factor and range: a sample is the same whatever else is swept.
          Stream stream(mix_seed(mix_seed(seed, name_key(lhs ? "latin" : "random") + f), j));
          std::vector<double> values(n);
          if (lhs) {
            std::vector<std::size_t> stratum(n);
            for (std::size_t i = 0; i < n; ++i) stratum[i] = i;
            for (std::size_t i = n; i > 1; --i)  // Fisher–Yates
              std::swap(stratum[i - 1], stratum[stream.below(i)]);
            for (std::size_t i = 0; i < n; ++i) {
              const double u =
                  (static_cast<double>(stratum[i]) + stream.uniform()) / static_cast<double>(n);
              values[i] = from_unit(r, u);
            }
          } else {
            for (std::size_t i = 0; i < n; ++i) values[i] = from_unit(r, stream.uniform());
          }
          columns.push_back(std::move(values));
          SweepAxis axis;
          axis.name = r.name;
          axis.role = r.role;
          axis.unit = r.unit;
          axes_.push_back(std::move(axis));
        }
        extent_.push_back(n);
        break;
      }
      case SweepFactor::Kind::kReplicates: {
        if (factor.samples == 0) throw Error("replicates: at least one seed is needed");
        if (++replicate_factors > 1) throw Error("a sweep has at most one set of seed replicates");
        // Named, not numbered: replicate r has the same seed whatever axes come before it, so
        // that every design point sees the same roads (common random numbers).
        std::vector<double> values(factor.samples);
        for (std::size_t r = 0; r < factor.samples; ++r) {
          // 32 bits: exact as a double, in the table and in the model's seed alike.
          values[r] = static_cast<double>(mix_seed(mix_seed(seed, name_key("seed")), r) >> 32);
        }
        SweepAxis axis;
        axis.name = "seed";
        axis.role = AxisRole::kSeed;
        axis.values = values;
        columns.push_back(std::move(values));
        axes_.push_back(std::move(axis));
        extent_.push_back(factor.samples);
        break;
      }
    }
    cases *= static_cast<double>(extent_.back());
    if (cases > kMaxCases) throw Error("the sweep has more than 2^53 cases");
    columns_.push_back(std::move(columns));
  }
  cases_ = static_cast<std::size_t>(cases);
  stride_.assign(factors_.size(), 1);
  for (std::size_t f = factors_.size(); f-- > 1;) stride_[f - 1] = stride_[f] * extent_[f];
}

std::vector<double> SweepPlan::point(std::size_t index) const {
  if (index >= cases_) {
    throw Error("case " + std::to_string(index) + " is out of range (the sweep has " +
                std::to_string(cases_) + ")");
  }
  std::vector<double> p(axes_.size());
  for (std::size_t f = 0; f < factors_.size(); ++f) {
    const std::size_t k = (index / stride_[f]) % extent_[f];
    for (std::size_t j = 0; j < columns_[f].size(); ++j) p[first_axis_[f] + j] = columns_[f][j][k];
  }
  return p;
}

std::uint64_t SweepPlan::case_seed(std::size_t index) const {
  return mix_seed(seed_, index);
}

const std::string& SweepCase::label(std::size_t axis) const {
  if (plan == nullptr || axis >= plan->axes().size() || plan->axes()[axis].labels.empty())
    throw Error("internal: axis " + std::to_string(axis) + " has no labels");
  const auto& labels = plan->axes()[axis].labels;
  return labels.at(static_cast<std::size_t>(values.at(axis)));
}

std::size_t SweepTable::failed() const {
  return static_cast<std::size_t>(
      std::count_if(rows.begin(), rows.end(), [](const SweepRow& r) { return !r.ok; }));
}

SweepRow evaluate_case(const SweepPlan& plan, const SweepEvaluator& evaluator, std::size_t index) {
  SweepRow row;
  row.index = index;
  row.point = plan.point(index);
  const std::size_t n = evaluator.columns.size();
  try {
    SweepCase c;
    c.index = index;
    c.seed = plan.case_seed(index);
    c.values = row.point;
    c.plan = &plan;
    std::vector<double> values = evaluator.evaluate(c);
    if (values.size() != n) {
      row.error = "internal: the evaluator returned " + std::to_string(values.size()) +
                  " values for " + std::to_string(n) + " columns";
    } else {
      row.values = std::move(values);
      row.ok = true;
    }
  } catch (const std::exception& e) {
    row.error = e.what();
    if (row.error.empty()) row.error = "failed (no message)";
  } catch (...) {
    row.error = "failed: an exception that is not a std::exception";
  }
  if (!row.ok) row.values.assign(n, kNaN);
  return row;
}

SweepTable run_sweep(const SweepPlan& plan, const SweepEvaluator& evaluator,
                     const SweepRunOptions& options) {
  SweepTable table;
  table.axes = plan.axes();
  table.columns = evaluator.columns;
  const std::vector<std::size_t>* cases = options.cases ? &*options.cases : nullptr;
  const std::size_t total = cases != nullptr ? cases->size() : plan.size();
  if (cases != nullptr) {
    for (const std::size_t i : *cases) {
      if (i >= plan.size()) {
        throw Error("case " + std::to_string(i) + " is out of range (the sweep has " +
                    std::to_string(plan.size()) + ")");
      }
    }
  }
  const bool keep = !options.on_row;
  if (keep) table.rows.resize(total);
  std::atomic<std::size_t> next{0};
  std::size_t done = 0;
  std::mutex progress_mutex;
  auto worker = [&]() {
    for (;;) {
      const std::size_t k = next.fetch_add(1);
      if (k >= total) return;
      SweepRow row = evaluate_case(plan, evaluator, cases != nullptr ? (*cases)[k] : k);
      if (keep) table.rows[k] = std::move(row);  // each slot written by one thread
      if (!keep || options.progress) {
        const std::lock_guard<std::mutex> lock(progress_mutex);
        if (!keep) options.on_row(std::move(row));
        ++done;
        if (options.progress) options.progress(done, total);
      }
    }
  };
  unsigned threads = options.threads != 0 ? options.threads : std::thread::hardware_concurrency();
  threads = std::max(1U, threads);
  if (static_cast<std::size_t>(threads) > total)
    threads = static_cast<unsigned>(std::max<std::size_t>(total, 1));
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  if (keep && cases != nullptr) {
    // In case order, whatever order the cases were given in.
    std::sort(table.rows.begin(), table.rows.end(),
              [](const SweepRow& x, const SweepRow& y) { return x.index < y.index; });
  }
  return table;
}

double student_t_975(std::size_t dof) {
  if (dof == 0) throw Error("Student's t needs at least one degree of freedom");
  const double nu = static_cast<double>(dof);
  if (dof > 200) {
    // The Cornish–Fisher expansion in 1/ν about the normal quantile z: its next term is below
    // 1e-10 here, while the incomplete beta function below loses digits to the cancellation of
    // lgamma's of order ν log ν.
    const double z = 1.959963984540054;  // Φ⁻¹(0.975)
    const double z2 = z * z;
    const double g1 = (z2 + 1.0) * z / 4.0;
    const double g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0;
    const double g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0;
    const double g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0;
    return z + (g1 + (g2 + (g3 + g4 / nu) / nu) / nu) / nu;
  }
  // P(T > t) = ½ I_{ν/(ν+t²)}(ν/2, ½) = 0.025; the left side falls with t: bisect.
  auto tail = [nu](double t) { return 0.5 * incomplete_beta(nu / (nu + t * t), 0.5 * nu, 0.5); };
  double lo = 0.0;
  double hi = 20.0;  // t₀.₉₇₅(1) = 12.71, the largest
  for (int i = 0; i < 200 && hi - lo > 1e-14 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (tail(mid) > 0.025 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

SweepSummarizer::SweepSummarizer(const std::vector<SweepAxis>& axes, std::size_t columns)
    : columns_(columns) {
  for (const SweepAxis& a : axes) seed_axis_.push_back(a.role == AxisRole::kSeed);
}

void SweepSummarizer::add(const SweepRow& row) {
  if (row.point.size() != seed_axis_.size() || row.values.size() != columns_)
    throw Error("internal: a row does not fit the table's axes and columns");
  std::vector<double> key = row.point;
  std::vector<double> map_key;  // NaN does not order: leave the seed axes out of the key
  for (std::size_t k = 0; k < key.size(); ++k) {
    if (seed_axis_[k]) {
      key[k] = kNaN;
    } else {
      map_key.push_back(key[k]);
    }
  }
  const auto [it, inserted] = index_.emplace(std::move(map_key), groups_.size());
  if (inserted) {
    GroupSummary g;
    g.point = std::move(key);
    groups_.push_back(std::move(g));
  }
  ++groups_[it->second].rows;
  group_of_.push_back(it->second);
  ok_.push_back(row.ok);
  values_.insert(values_.end(), row.values.begin(), row.values.end());
}

std::vector<GroupSummary> SweepSummarizer::groups() const {
  std::vector<GroupSummary> groups = groups_;
  const std::size_t nc = columns_;
  // Each group's sums over its rows in the order they came, then the squares about its mean:
  // two passes, no cancellation.
  std::vector<double> sum(groups.size() * nc, 0.0), sq(groups.size() * nc, 0.0);
  std::vector<std::size_t> count(groups.size() * nc, 0);
  for (std::size_t r = 0; r < group_of_.size(); ++r) {
    if (!ok_[r]) continue;
    for (std::size_t c = 0; c < nc; ++c) {
      sum[group_of_[r] * nc + c] += values_[r * nc + c];
      ++count[group_of_[r] * nc + c];
    }
  }
  std::vector<double> mean(groups.size() * nc);
  for (std::size_t k = 0; k < mean.size(); ++k)
    mean[k] = count[k] > 0 ? sum[k] / static_cast<double>(count[k]) : kNaN;
  for (std::size_t r = 0; r < group_of_.size(); ++r) {
    if (!ok_[r]) continue;
    for (std::size_t c = 0; c < nc; ++c) {
      const std::size_t k = group_of_[r] * nc + c;
      sq[k] += (values_[r * nc + c] - mean[k]) * (values_[r * nc + c] - mean[k]);
    }
  }
  for (std::size_t gi = 0; gi < groups.size(); ++gi) {
    for (std::size_t c = 0; c < nc; ++c) {
      const std::size_t k = gi * nc + c;
      ColumnSummary s;
      s.count = count[k];
      s.mean = mean[k];
      s.stddev = s.ci95_low = s.ci95_high = kNaN;
      if (s.count >= 2) {
        const double n = static_cast<double>(s.count);
        s.stddev = std::sqrt(sq[k] / (n - 1.0));
        const double half = student_t_975(s.count - 1) * s.stddev / std::sqrt(n);
        s.ci95_low = s.mean - half;
        s.ci95_high = s.mean + half;
      }
      groups[gi].columns.push_back(s);
    }
  }
  return groups;
}

std::vector<GroupSummary> summarize(const SweepTable& table) {
  SweepSummarizer s(table.axes, table.columns.size());
  for (const SweepRow& row : table.rows) s.add(row);
  return s.groups();
}

}  // namespace bondgraph
