// bgsim simulate: a model through SUNDIALS, results as CSV or JSON, plots, a progress bar.

#include <unistd.h>

#include <sys/types.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/suggest.hpp"
#include "common.hpp"
#include "interrupt.hpp"
#include "linear_commands.hpp"
#include "plot.hpp"

namespace bgsim {

namespace {

// The SI unit of each result column, as far as the model's units determine it ("" otherwise).
std::vector<std::string> column_units(const std::vector<std::string>& names,
                                      const bondgraph::Model& model) {
  std::vector<std::string> units;
  for (const std::string& name : names) {
    const auto d = bondgraph::quantity_dimension(model, name);
    units.push_back(d ? d->to_string() : "");
  }
  return units;
}

// The time column: the grid time t_start + k dt to `digits` significant digits, as %.<digits>g
// writes it. When t_start and dt are decimals of at most 9 places (0, 1e-3), the text is made
// from the whole numbers t_start·10^d + k·dt·10^d instead, which is the same text at a fraction
// of to_chars' cost, for times of 1e-4 to 1e14 with at most 14 significant digits (there the
// double t, a few ulps off the decimal, rounds to it at 15 digits).
class TimeFormat {
 public:
  TimeFormat(double t_start, double dt, int digits) : t_start_(t_start), dt_(dt), digits_(digits) {
    if (digits < 15 || t_start < 0.0) return;
    for (int d = 0; d <= 9; ++d) {
      const double scale = std::pow(10.0, d);
      const double step = std::round(dt * scale), start = std::round(t_start * scale);
      if (std::abs(step - dt * scale) <= 1e-9 * step && std::abs(start - t_start * scale) <= 1e-9 &&
          step >= 1.0 && step < 0x1p52 && start < 0x1p52) {
        places_ = d;
        step_ = static_cast<std::int64_t>(step);
        start_ = static_cast<std::int64_t>(start);
        return;
      }
    }
  }
  char* write(char* first, char* last, double t) const {
    if (places_ >= 0) {
      const double k = std::round((t - t_start_) / dt_);
      if (k >= 0.0 && k < 0x1p52) {
        const auto ticks = static_cast<std::int64_t>(k);
        if (ticks <= (std::int64_t{1} << 52) / step_) {
          if (char* end = write_decimal(first, start_ + ticks * step_); end != nullptr) return end;
        }
      }
    }
    return write_number(first, last, t, digits_);
  }

 private:
  // value / 10^places_ in fixed notation without trailing zeros; nullptr outside the range where
  // that is what %.15g writes.
  char* write_decimal(char* first, std::int64_t value) const {
    if (value == 0) {
      *first = '0';
      return first + 1;
    }
    char digits[24];
    const auto [end, ec] = std::to_chars(digits, digits + sizeof digits, value);
    const auto count = static_cast<int>(end - digits);
    int significant = count;
    while (significant > 0 && digits[significant - 1] == '0') --significant;
    // Digits before the point (≤ 0: a fraction with -integer zeros after the point); %.15g
    // writes fixed notation for 1e-4 ≤ t < 1e15, and this text for at most 14 digits.
    const int integer = count - places_;
    if (significant > 14 || integer > 14 || integer < -3) return nullptr;
    char* out = first;
    if (integer <= 0) {
      *out++ = '0';
      *out++ = '.';
      for (int z = 0; z < -integer; ++z) *out++ = '0';
      for (int k = 0; k < significant; ++k) *out++ = digits[k];
      return out;
    }
    for (int k = 0; k < integer; ++k) *out++ = digits[k];
    if (significant > integer) {
      *out++ = '.';
      for (int k = integer; k < significant; ++k) *out++ = digits[k];
    }
    return out;
  }
  double t_start_, dt_;
  int digits_;
  int places_ = -1;
  std::int64_t step_ = 0, start_ = 0;
};

// Rows as CSV text into a stdio stream, through one buffer: the time as TimeFormat writes it,
// the values shortest round-trip or to `precision` digits.
class CsvWriter {
 public:
  CsvWriter(std::FILE* out, int precision, const TimeFormat& time)
      : out_(out), precision_(precision), time_(time), buffer_(kSize) {}
  ~CsvWriter() { flush(); }
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;
  // A header row of names, then a comment row of their units ("# units: s,m/s^2,,N"; empty
  // where the model gives none).
  void header(const std::vector<std::string>& names, const std::vector<std::string>& units) {
    std::string text = "t";
    for (const std::string& name : names) text.append(",").append(name);
    text += "\n# units: s";
    for (const std::string& unit : units) text.append(",").append(unit);
    text += "\n";
    flush();
    if (std::fwrite(text.data(), 1, text.size(), out_) != text.size()) failed_ = true;
  }
  void row(double t, std::span<const double> values) {
    // A row needs at most 32 characters a number; flush first when that might not fit.
    if (kSize - used_ < 32 * (values.size() + 1)) flush();
    if (kSize - used_ < 32 * (values.size() + 1)) {  // a row wider than the buffer
      std::vector<char> wide(32 * (values.size() + 1));
      write(wide.data(), t, values);
      return;
    }
    used_ = static_cast<std::size_t>(write(buffer_.data() + used_, t, values) - buffer_.data());
  }
  void flush() {
    if (used_ > 0 && std::fwrite(buffer_.data(), 1, used_, out_) != used_) failed_ = true;
    used_ = 0;
  }
  [[nodiscard]] bool failed() const { return failed_; }

 private:
  static constexpr std::size_t kSize = std::size_t{1} << 16;
  // Writes the row at `p` and returns its end; a row into `wide` storage goes out at once.
  char* write(char* p, double t, std::span<const double> values) {
    char* const begin = p;
    p = time_.write(p, p + 32, t);
    for (const double v : values) {
      *p++ = ',';
      p = write_number(p, p + 31, v, precision_);
    }
    *p++ = '\n';
    if (begin != buffer_.data() + used_) {
      const auto size = static_cast<std::size_t>(p - begin);
      if (std::fwrite(begin, 1, size, out_) != size) failed_ = true;
    }
    return p;
  }
  std::FILE* out_;
  int precision_;
  TimeFormat time_;
  std::vector<char> buffer_;
  std::size_t used_ = 0;
  bool failed_ = false;
};

// The rows of a JSON result, whose arrays run column by column, kept in memory of a fixed size
// whatever the run's length: rows are gathered into blocks of about 8 MB, and each full block
// goes to an unnamed temporary file column by column; each column is then read back block by
// block, in row order. A run that fits one block never touches the file.
class ColumnSpill {
 public:
  explicit ColumnSpill(std::size_t width)
      : width_(width), block_rows_(std::max<std::size_t>(64, (std::size_t{1} << 20) / width)) {
    block_.reserve(block_rows_ * width_);
  }
  ~ColumnSpill() {
    if (file_ != nullptr) std::fclose(file_);
  }
  ColumnSpill(const ColumnSpill&) = delete;
  ColumnSpill& operator=(const ColumnSpill&) = delete;
  void add(double t, std::span<const double> values) {
    block_.push_back(t);
    block_.insert(block_.end(), values.begin(), values.end());
    if (block_.size() == block_rows_ * width_) spill();
  }
  [[nodiscard]] bool failed() const { return failed_; }
  // Calls f(value) for column c (0 is the time) in row order.
  template <typename F>
  void for_each(std::size_t c, const F& f) {
    std::vector<double> run(block_rows_);
    for (std::size_t b = 0; b < spilled_blocks_ && !failed_; ++b) {
      const auto offset = static_cast<off_t>((b * width_ + c) * block_rows_ * sizeof(double));
      if (::fseeko(file_, offset, SEEK_SET) != 0 ||
          std::fread(run.data(), sizeof(double), block_rows_, file_) != block_rows_) {
        failed_ = true;
        return;
      }
      for (const double v : run) f(v);
    }
    const std::size_t rows = block_.size() / width_;
    for (std::size_t i = 0; i < rows; ++i) f(block_[i * width_ + c]);
  }

 private:
  void spill() {
    if (file_ == nullptr) file_ = std::tmpfile();
    if (file_ == nullptr) {
      failed_ = true;
    } else {
      std::vector<double> column(block_rows_);
      for (std::size_t c = 0; c < width_ && !failed_; ++c) {
        for (std::size_t i = 0; i < block_rows_; ++i) column[i] = block_[i * width_ + c];
        if (std::fwrite(column.data(), sizeof(double), block_rows_, file_) != block_rows_)
          failed_ = true;
      }
      ++spilled_blocks_;
    }
    block_.clear();
  }
  std::size_t width_, block_rows_;
  std::vector<double> block_;
  std::FILE* file_ = nullptr;
  std::size_t spilled_blocks_ = 0;
  bool failed_ = false;
};

// The JSON result: the run's metadata, then "time", "columns" and "units", written to `out`.
// Numbers in the arrays as in CSV (non-finite ones as null); the rest by nlohmann::json.
bool write_json(AtomicFile& out, const bondgraph::SimulationResult& r,
                const std::vector<std::string>& units, const Derived& d,
                const bondgraph::SimulationOptions& so, bool exact, const std::string& model_file,
                ColumnSpill& spill, int precision, const TimeFormat& time_format) {
  nlohmann::ordered_json j;
  j["format"] = "bondgraph-results";
  j["version"] = 1;
  j["model"] = model_file;
  j["status"] = r.ok ? "ok" : "failed";
  if (!r.ok) j["message"] = r.message;
  j["t_reached"] = r.t_reached;
  j["solver"] = {{"name", exact ? "exact" : bondgraph::to_string(so.solver)},
                 {"rtol", so.rtol},
                 {"atol", so.atol},
                 {"t_start", so.t_start},
                 {"t_end", so.t_end},
                 {"dt", so.dt},
                 {"max_step", so.max_step},
                 {"initial_step", so.initial_step}};
  const auto& st = r.statistics;
  if (exact) {  // the step's method, and for the sparse one what it keeps and drops
    j["solver"]["method"] = bondgraph::to_string(st.exact_method);
    if (st.exact_method == bondgraph::ExactMethod::kSparse) {
      j["solver"]["stored"] = st.exact_stored;
      j["solver"]["dropped_bound"] = st.exact_dropped;
    }
  }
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
         {"harmonics", bondgraph::road_harmonics(s.road)}});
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
  std::string head = j.dump();
  head.pop_back();  // the closing brace: the arrays follow
  out.write(head);
  std::string text;
  auto array = [&](std::size_t c) {
    text = "[";
    bool first = true;
    spill.for_each(c, [&](double v) {
      if (!first) text += ',';
      first = false;
      char buf[32];
      if (std::isfinite(v)) {
        text.append(buf, c == 0 ? time_format.write(buf, buf + sizeof buf, v)
                                : write_number(buf, buf + sizeof buf, v, precision));
      } else {
        text += "null";
      }
      if (text.size() >= (std::size_t{1} << 16)) {
        out.write(text);
        text.clear();
      }
    });
    text += ']';
    out.write(text);
  };
  out.write(",\"time\":");
  array(0);
  out.write(",\"columns\":{");
  for (std::size_t k = 0; k < r.names.size(); ++k) {
    // A column named twice in --output is one key of the object.
    if (std::find(r.names.begin(), r.names.begin() + static_cast<std::ptrdiff_t>(k), r.names[k]) !=
        r.names.begin() + static_cast<std::ptrdiff_t>(k))
      continue;
    out.write((k == 0 ? "" : ",") + nlohmann::json(r.names[k]).dump() + ":");
    array(k + 1);
  }
  nlohmann::ordered_json u = nlohmann::ordered_json::object();
  u["t"] = "s";
  for (std::size_t k = 0; k < r.names.size(); ++k) {
    if (!units[k].empty()) u[r.names[k]] = units[k];
  }
  out.write("},\"units\":" + u.dump() + "}\n");
  return !spill.failed();
}

// min, max, mean and RMS of one column from t = settle on, accumulated row by row.
struct ColumnSummary {
  double lo = INFINITY, hi = -INFINITY, sum = 0.0, sq = 0.0;
  std::size_t count = 0;
  void add(double x) {
    lo = std::min(lo, x);
    hi = std::max(hi, x);
    sum += x;
    sq += x * x;
    ++count;
  }
};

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

// The equation that stopped being a number, as a located error at the element whose law it is:
// the element at the bond's end that is not a junction (the junction's own sum otherwise), or
// the storage element of a state equation.
void report_evaluation_failure(const bondgraph::EvaluationFailure& f, const Derived& d) {
  const bondgraph::BondGraph& g = d.model.graph;
  bondgraph::ElementId element = bondgraph::kInvalidId;
  if (f.variable.rfind("der(", 0) == 0) {
    const std::string state = f.variable.substr(4, f.variable.size() - 5);
    for (const bondgraph::StateVariable& s : d.system.states()) {
      if (s.name == state) element = s.element;
    }
  } else if (const auto b = g.find_bond(std::string_view(f.variable).substr(2))) {
    const bondgraph::Bond& bond = g.bond(*b);
    element = !bondgraph::is_junction(g.element(bond.head).kind) ? bond.head
              : !bondgraph::is_junction(g.element(bond.tail).kind) ? bond.tail
                                                                    : bond.head;
  }
  if (element >= g.num_elements()) return;
  const bondgraph::Element& e = g.element(element);
  std::string values;
  for (const auto& [name, value] : f.arguments) {
    values += (values.empty() ? "" : ", ") + name + " = " + bondgraph::format_number(value);
  }
  const bondgraph::Diagnostic diagnostic{
      bondgraph::Severity::kError,
      "element '" + e.name + "' (" + std::string(bondgraph::kind_name(e.kind)) +
          "): its equation " + f.variable + " = " + f.equation + " is " +
          bondgraph::format_number(f.value) + " at t = " + bondgraph::format_number(f.t) + " s" +
          (values.empty() ? "" : " (" + values + ")"),
      e.location,
      {}};
  std::cerr << d.sources.render(diagnostic);
}

}  // namespace

int simulate_command(const std::vector<std::string>& args) {
  Arguments a = parse_command_line("simulate", args);
  // Simulation settings are --set overrides under their own names: t_end, dt, ...
  for (const auto& [key, value] : a.values) {
    if (key == "t-end" || key == "dt" || key == "solver" || key == "rtol" || key == "atol") {
      std::string setting = key;
      std::replace(setting.begin(), setting.end(), '-', '_');
      a.parse.overrides.emplace_back(setting, value);
    }
  }
  if (a.positional.size() != 1) throw UsageError{"simulate: expected exactly one MODEL file"};
  // Arguments checked before any work: a plot it could not draw is refused now, not after the run.
  if (const auto plot = a.value("plot")) {
    const std::string ext = std::filesystem::path(*plot).extension().string();
    if (ext != ".svg" && ext != ".png" && ext != ".pdf")
      throw UsageError{"--plot: unknown plot type '" + ext + "'; use .svg, .png or .pdf"};
  }
  if (const auto v = a.value("speed"); v && !apply_speed_option(a.positional[0], *v, a.parse))
    return 1;
  Options o;
  o.positional = a.positional;
  o.parse = a.parse;
  const auto derived = derive(o);
  if (!derived) return 1;
  const bondgraph::Model& model = derived->model;
  const bondgraph::EquationSystem& system = derived->system;
  warn_road_band(*derived);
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
  // --max-step and --initial-step: a positive time when given; 0 (the solver's choice) when not.
  auto positive_time = [&](const char* option) {
    const double value = a.number(option).value_or(0.0);
    if (a.value(option) && (!(value > 0.0) || !std::isfinite(value))) {
      throw UsageError{std::string("--") + option + " takes a positive time in seconds, got '" +
                       *a.value(option) + "'"};
    }
    return value;
  };
  so.max_step = positive_time("max-step");
  so.initial_step = positive_time("initial-step");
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
    const Quantity q = read_quantity(value.substr(eq + 1), "--" + key + " " + name);
    const double v = q.value;
    // A unit is checked as in the model file: a state's value, and its tolerance, are in the
    // state's unit (a length for q_spring, a momentum for p_mass).
    const std::string& state = system.states()[found].name;
    if (const auto dim = bondgraph::quantity_dimension(model, state); q.unit && dim && !(*q.unit == *dim)) {
      std::cerr << "bgsim: error: --" << key << " " << name << ": '" << value.substr(eq + 1)
                << "' is in " << q.unit->to_string() << ", but " << state << " is in "
                << dim->to_string() << "\n";
      return 1;
    }
    if (key == "init") {
      so.x0[found] = v;
    } else {
      if (!(v > 0.0) || !std::isfinite(v))
        throw UsageError{"--state-atol " + name + ": a tolerance is positive, got '" +
                         value.substr(eq + 1) + "'"};
      so.state_atol[system.states()[found].name] = v;
    }
  }
  // `solver = exact` asks for the exact run (simulate_exact_linear), refused with the reason for
  // a model it cannot solve. With nothing naming the integrator (no solver, rtol, atol,
  // max-step, initial-step or state-atol, in the model or on the command line), a linear model
  // on constant or harmonic inputs, or such inputs switched by steps, is solved exactly too
  // (up to bondgraph::kMostChosenExactStates states, above them where its step is sparse).
  const bool integrator_named = model.simulation.integrator_given || a.value("max-step") ||
                                a.value("initial-step") || !so.state_atol.empty();
  const ExactRun exact_run = choose_exact_run(model, system, integrator_named);
  const std::optional<std::vector<bondgraph::HarmonicSignal>>& harmonic = exact_run.inputs;
  const bool chosen = exact_run.chosen;
  if (!exact_run.refused.empty()) {
    std::cerr << "bgsim: error: " << exact_run.refused << "\n";
    return 2;
  }
  if (!harmonic) {
    if (const auto s = solver_from_name(model.simulation.solver)) {
      so.solver = *s;
    } else {
      std::cerr << "bgsim: error: the solver '" << model.simulation.solver
                << "' is unknown; use cvode-bdf, cvode-adams, arkode-erk, rk4, ida or exact\n";
      return 2;
    }
  }
  // Columns: --output NAMES (outputs or states), else the model's outputs (its states when it
  // has none); --states adds every state and algebraic variable. Only they are computed, and
  // the names are checked before the run, so that a misspelt one costs nothing.
  const std::vector<std::string> all_names = bondgraph::result_names(system);
  const std::size_t num_outputs = system.outputs().size();
  std::vector<std::string> names;
  if (const auto list = a.value("output")) {
    const std::vector<std::string> asked = split_list(*list);
    if (asked.empty())
      throw UsageError{"--output names no column: give outputs or states, comma-separated"};
    for (const std::string& name : asked) {
      if (std::find(all_names.begin(), all_names.end(), name) == all_names.end()) {
        std::string msg = "--output: no output or state '" + name + "'";
        if (auto m = bondgraph::closest_match(name, all_names))
          msg += "; did you mean '" + *m + "'?";
        throw UsageError{msg};
      }
      names.push_back(name);  // a column named twice is written twice; it is computed once
    }
  } else {
    names.assign(all_names.begin(),
                 all_names.begin() + static_cast<std::ptrdiff_t>(num_outputs));
  }
  if (a.flag("states") || (!a.value("output") && num_outputs == 0)) {
    for (std::size_t k = num_outputs; k < all_names.size(); ++k) {
      if (std::find(names.begin(), names.end(), all_names[k]) == names.end())
        names.push_back(all_names[k]);
    }
  }
  for (const std::string& name : names) {
    if (std::find(so.columns.begin(), so.columns.end(), name) == so.columns.end())
      so.columns.push_back(name);
  }
  const std::vector<std::string> units = column_units(names, model);
  // Where each written column's values are in the rows the run produces.
  std::vector<std::size_t> position;
  for (const std::string& name : names) {
    position.push_back(static_cast<std::size_t>(
        std::find(so.columns.begin(), so.columns.end(), name) - so.columns.begin()));
  }
  const int precision = precision_option(a);
  // The time is the grid's, t_start + k dt, whose double can be an ulp off the decimal: written to
  // 15 significant digits it reads as the decimal (0.009, not 0.009000000000000001); 17 when the
  // step is so small against t that 15 digits could not tell consecutive rows apart.
  const double largest_t = std::max(std::abs(so.t_start), std::abs(so.t_end));
  const TimeFormat time_format(so.t_start, so.dt,
                               std::max(precision, so.dt >= 1e-13 * largest_t ? 15 : 17));

  // Where the rows go, as they are produced: CSV to the file (through a temporary renamed into
  // place at the end) or to stdout, JSON through a spill of fixed memory; --summary and --plot
  // take what they need on the way.
  const auto file = a.value("output-file");
  const bool wants_file = file && *file != "-";
  const bool writes_data = !a.flag("summary") || file;
  const bool as_json = wants_file && std::filesystem::path(*file).extension() == ".json";
  std::optional<AtomicFile> target;
  if (writes_data && wants_file) target.emplace(*file);
  // CSV on stdout after a --summary table: gathered in an unnamed temporary file meanwhile.
  std::FILE* deferred = writes_data && !wants_file && a.flag("summary") ? std::tmpfile() : nullptr;
  std::optional<CsvWriter> csv;
  std::optional<ColumnSpill> spill;
  if (writes_data && !as_json) {
    std::FILE* out = wants_file ? (target->ok() ? target->stream() : nullptr)
                                : (deferred != nullptr ? deferred : stdout);
    if (out != nullptr) {
      csv.emplace(out, precision, time_format);
      csv->header(names, units);
    }
  }
  if (as_json) spill.emplace(names.size() + 1);
  const double settle = a.number("settle").value_or(so.t_start);
  std::vector<ColumnSummary> summary(a.flag("summary") ? names.size() : 0);
  const auto plot_file = a.value("plot");
  std::vector<double> plot_time;
  std::vector<std::vector<double>> plot_columns(plot_file ? names.size() : 0);
  std::vector<double> values(names.size());
  so.sink = [&](double t, std::span<const double> recorded) {
    for (std::size_t c = 0; c < names.size(); ++c) values[c] = recorded[position[c]];
    if (csv) csv->row(t, values);
    if (spill) spill->add(t, values);
    if (!summary.empty() && t >= settle) {
      for (std::size_t c = 0; c < names.size(); ++c) summary[c].add(values[c]);
    }
    if (plot_file) {
      plot_time.push_back(t);
      for (std::size_t c = 0; c < names.size(); ++c) plot_columns[c].push_back(values[c]);
    }
  };

  Progress progress(so.t_start, so.t_end);
  if (!a.flag("no-progress")) so.progress = [&progress](double t) { progress(t); };
  // Ctrl-C or SIGTERM while integrating: the run stops at its next output time and what it has
  // is written, as for a solver failure; a second signal ends the process at once.
  so.stop = [] { return interrupted() != 0; };
  bondgraph::SimulationResult result = [&] {
    const InterruptScope scope;
    return harmonic ? bondgraph::simulate_exact_linear(system, *harmonic, so)
                    : bondgraph::simulate(system, inputs, so);
  }();
  so.stop = nullptr;
  so.progress = nullptr;
  so.sink = nullptr;
  if (csv) csv->flush();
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

  if (a.flag("stats") && harmonic) {
    char dropped[32];  // a bound: three digits say it
    std::snprintf(dropped, sizeof dropped, "%.3g", result.statistics.exact_dropped);
    std::size_t switches = 0;
    for (const bondgraph::HarmonicSignal& h : *harmonic) {
      for (const double t : h.switch_times) switches += t > so.t_start && t <= so.t_end ? 1 : 0;
    }
    std::cerr << "solver exact" << (chosen ? " (chosen: the model is linear and its inputs "
                                             "constant or harmonic, or switched by steps; "
                                             "--solver to integrate)"
                                           : "")
              << ": " << result.statistics.steps
              << " output steps by the matrix exponential of dt ("
              << bondgraph::to_string(result.statistics.exact_method)
              << (result.statistics.exact_method == bondgraph::ExactMethod::kSparse
                      ? ", " + std::to_string(result.statistics.exact_stored) +
                            " entries stored, the dropped ones bounded by " + dropped
                      : std::string())
              << "), the inputs' harmonics by their particular solution"
              << (switches == 0 ? std::string()
                                : ", " + std::to_string(switches) + " input switch" +
                                      (switches == 1 ? "" : "es") + " by their jumps")
              << "; no tolerance\n";
  } else if (a.flag("stats")) {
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
  if (a.flag("summary")) {
    std::printf("%-24s %14s %14s %14s %14s  %s\n", "output", "min", "max", "mean", "rms", "unit");
    for (std::size_t c = 0; c < names.size(); ++c) {
      const ColumnSummary& m = summary[c];
      if (m.count == 0) continue;
      const auto n = static_cast<double>(m.count);
      std::printf("%-24s %14.6g %14.6g %14.6g %14.6g  %s\n", names[c].c_str(), m.lo, m.hi,
                  m.sum / n, std::sqrt(m.sq / n), units[c].c_str());
    }
    if (settle > so.t_start) std::printf("(statistics from t = %g s)\n", settle);
    std::fflush(stdout);
  }
  auto label = [&](std::size_t c) {
    return units[c].empty() ? names[c] : names[c] + " [" + units[c] + "]";
  };
  int rc = 0;
  if (plot_file) {
    Figure fig;
    fig.title = o.positional[0];
    if (a.flag("overlay")) {
      // One y axis for every series: labelled with their unit when they share one.
      std::string unit = names.empty() ? "" : units[0];
      for (const std::string& u : units) unit = u == unit ? unit : "";
      Panel p{"", "time [s]", unit.empty() ? "" : "[" + unit + "]", false, false, {}};
      for (std::size_t c = 0; c < names.size(); ++c)
        p.series.push_back({label(c), plot_time, plot_columns[c]});
      fig.panels.push_back(p);
    } else {
      fig.panel_height = names.size() > 4 ? 180 : 260;
      for (std::size_t c = 0; c < names.size(); ++c) {
        fig.panels.push_back(
            {"", "time [s]", label(c), false, false, {{names[c], plot_time, plot_columns[c]}}});
      }
    }
    rc = plot_or_report(fig, *plot_file);  // the data are still written below
  }
  if (deferred != nullptr) {  // the CSV gathered behind the summary
    std::rewind(deferred);
    char buf[1 << 16];
    for (std::size_t got; (got = std::fread(buf, 1, sizeof buf, deferred)) > 0;)
      std::fwrite(buf, 1, got, stdout);
    std::fclose(deferred);
    std::fflush(stdout);
  } else if (writes_data && !wants_file) {
    std::fflush(stdout);
  }
  if (target) {
    // The results so far are written on a solver failure too (the message says up to when).
    bool written = target->ok() && !(csv && csv->failed());
    if (written && as_json) {
      result.names = names;
      written = write_json(*target, result, units, *derived, so, harmonic.has_value(),
                           o.positional[0], *spill,
                           precision, time_format);
    }
    csv.reset();
    if (!written || !target->ok() || !target->commit()) {
      std::cerr << "bgsim: error: cannot write '" << *file << "'\n";
      rc = rc != 0 ? rc : 4;
    }
  }
  if (const int signal = interrupted(); signal != 0) {
    std::cerr << "bgsim: interrupted by " << (signal == SIGINT ? "SIGINT" : "SIGTERM")
              << "; results up to t = " << result.t_reached << " s "
              << (target ? (rc == 0 ? "written to '" + *file + "'" : std::string("not written"))
                         : std::string("written"))
              << "\n";
    return interrupted_exit_code(signal);
  }
  if (!result.ok) {
    if (result.evaluation_failure) report_evaluation_failure(*result.evaluation_failure, *derived);
    std::cerr << "bgsim: error: " << bondgraph::printable(result.message, true)
              << "; results up to t = " << result.t_reached << " s kept\n";
    return 3;
  }
  return rc;
}

}  // namespace bgsim
