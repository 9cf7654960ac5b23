// bgsim sweep SWEEP.json -o DIR: the cases of a sweep file on threads (or MPI ranks), the table
// as CSV and JSON, statistics per group over the seeds, plots (docs/sweeps.md).

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <thread>

#include <nlohmann/json.hpp>

#include "bondgraph/comfort.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/sweep.hpp"
#include "common.hpp"
#include "interrupt.hpp"
#include "json_config.hpp"
#include "plot.hpp"
#include "sweep_checkpoint.hpp"
#include "sweep_command.hpp"
#include "sweep_model.hpp"
#include "sweep_ranks.hpp"

namespace bgsim {

namespace {

using bondgraph::AxisRole;
using bondgraph::Error;
using bondgraph::SweepTable;
using OrderedJson = nlohmann::ordered_json;

std::string number_text(double x) {
  char buf[40];
  char* end = write_number(buf, buf + sizeof buf, x, 0);
  return std::string(buf, end);
}

std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\n\r") == std::string::npos) return text;
  std::string out = "\"";
  for (const char c : text) {
    out += c;
    if (c == '"') out += '"';
  }
  out += '"';
  return out;
}

std::string axis_value_text(const bondgraph::SweepAxis& axis, double v) {
  if (!axis.labels.empty()) return axis.labels.at(static_cast<std::size_t>(v));
  return number_text(v);
}

const char* sampling_name(const bondgraph::SweepPlan& plan, std::size_t axis) {
  std::size_t first = 0;
  for (const bondgraph::SweepFactor& f : plan.factors()) {
    const std::size_t n = f.kind == bondgraph::SweepFactor::Kind::kLatinHypercube ||
                                  f.kind == bondgraph::SweepFactor::Kind::kRandom
                              ? f.ranges.size()
                              : 1;
    if (axis < first + n) {
      switch (f.kind) {
        case bondgraph::SweepFactor::Kind::kAxis:
          return f.axis.labels.empty() ? "values" : "labels";
        case bondgraph::SweepFactor::Kind::kLatinHypercube:
          return "latin_hypercube";
        case bondgraph::SweepFactor::Kind::kRandom:
          return "random";
        case bondgraph::SweepFactor::Kind::kReplicates:
          return "seeds";
      }
    }
    first += n;
  }
  return "?";
}

}  // namespace

std::string sweep_csv_header(const SweepTable& table, const std::vector<bool>& comfort_column) {
  std::string out = "case";
  std::string units = "# units: ";
  for (const auto& a : table.axes) {
    out += ",";
    out += csv_field(a.name);
    units += ",";
    units += csv_field(a.unit);
  }
  out += ",status";
  units += ",";
  for (std::size_t c = 0; c < table.columns.size(); ++c) {
    out += ",";
    out += csv_field(table.columns[c].name);
    units += ",";
    units += csv_field(table.columns[c].unit);
    if (c < comfort_column.size() && comfort_column[c]) {
      out += ",";
      out += csv_field(table.columns[c].name + ".comfort");
      units += ",";
    }
  }
  out += ",error\n";
  units += ",\n";
  out += units;
  return out;
}

std::string sweep_csv_row(const SweepTable& table, const std::vector<bool>& comfort_column,
                          const bondgraph::SweepRow& row) {
  std::string out = std::to_string(row.index);
  for (std::size_t k = 0; k < table.axes.size(); ++k) {
    out += ",";
    out += csv_field(axis_value_text(table.axes[k], row.point[k]));
  }
  out += row.ok ? ",ok" : ",failed";
  for (std::size_t c = 0; c < table.columns.size(); ++c) {
    out += ",";
    if (row.ok) out += number_text(row.values[c]);
    if (c < comfort_column.size() && comfort_column[c]) {
      out += ",";
      if (row.ok) out += csv_field(bondgraph::comfort_reaction(row.values[c]));
    }
  }
  out += ",";
  out += csv_field(row.error);
  out += "\n";
  return out;
}

std::string sweep_csv(const SweepTable& table, const std::vector<bool>& comfort_column) {
  std::string out = sweep_csv_header(table, comfort_column);
  for (const bondgraph::SweepRow& row : table.rows)
    out += sweep_csv_row(table, comfort_column, row);
  return out;
}

std::string sweep_summary_csv(const SweepTable& table,
                              const std::vector<bondgraph::GroupSummary>& groups) {
  std::string out = "group";
  for (const auto& a : table.axes) {
    if (a.role == AxisRole::kSeed) continue;
    out += ",";
    out += csv_field(a.name);
  }
  out += ",rows";
  for (const auto& c : table.columns) {
    for (const char* s : {".n", ".mean", ".ci95_low", ".ci95_high"}) {
      out += ",";
      out += csv_field(c.name + s);
    }
  }
  out += "\n";
  auto num = [](double x) { return std::isnan(x) ? std::string() : number_text(x); };
  for (std::size_t g = 0; g < groups.size(); ++g) {
    out += std::to_string(g);
    for (std::size_t k = 0; k < table.axes.size(); ++k) {
      if (table.axes[k].role == AxisRole::kSeed) continue;
      out += ",";
      out += csv_field(axis_value_text(table.axes[k], groups[g].point[k]));
    }
    out += ",";
    out += std::to_string(groups[g].rows);
    for (const bondgraph::ColumnSummary& s : groups[g].columns) {
      out += ",";
      out += std::to_string(s.count);
      out += ",";
      out += num(s.mean);
      out += ",";
      out += num(s.ci95_low);
      out += ",";
      out += num(s.ci95_high);
    }
    out += "\n";
  }
  return out;
}

namespace {

OrderedJson json_number(double x) {
  return std::isfinite(x) ? OrderedJson(x) : OrderedJson(nullptr);
}

// A point of the sweep as {axis: value}: numbers as numbers, labels as their text; the seed axes
// only when `with_seeds`.
OrderedJson point_json(const SweepTable& table, const std::vector<double>& point, bool with_seeds) {
  OrderedJson out = OrderedJson::object();
  for (std::size_t k = 0; k < table.axes.size(); ++k) {
    const bondgraph::SweepAxis& axis = table.axes[k];
    if (!with_seeds && axis.role == AxisRole::kSeed) continue;
    if (axis.labels.empty()) {
      out[axis.name] = point[k];
    } else {
      out[axis.name] = axis_value_text(axis, point[k]);
    }
  }
  return out;
}

// table.json is written in pieces, as the rows come, and is byte for byte what one document
// dumped with an indent of 1 would be: the head (the keys before "rows"), each row and each
// group dumped alone and indented to its depth (2: in the "rows" array of the top object), and
// the two arrays' brackets. The head holds the number of failed cases, known only at the end, so
// the rows go to a part file first, copied behind the head when it is known.
std::string indented(const OrderedJson& element, std::size_t depth) {
  const std::string text = element.dump(1);
  const std::string pad(depth, ' ');
  std::string out = pad;
  for (const char c : text) {
    out += c;
    if (c == '\n') out += pad;
  }
  return out;
}

// The document up to the "rows" array, opened.
std::string sweep_json_head(const SweepConfig& config, const bondgraph::SweepPlan& plan,
                            const SweepTable& table, std::size_t cases, std::size_t failed) {
  OrderedJson j;
  j["format"] = "bondgraph-sweep";
  j["version"] = 1;
  j["name"] = config.name;
  j["model"] = config.model_path.string();
  j["seed"] = config.seed;
  j["cases"] = cases;
  j["failed"] = failed;
  OrderedJson set = OrderedJson::object();
  for (const auto& [k, v] : config.set) set[k] = v;
  j["set"] = set;
  j["axes"] = OrderedJson::array();
  for (std::size_t k = 0; k < table.axes.size(); ++k) {
    const auto& a = table.axes[k];
    OrderedJson e;
    e["name"] = a.name;
    e["role"] = bondgraph::to_string(a.role);
    e["unit"] = a.unit;
    e["sampling"] = sampling_name(plan, k);
    if (!a.labels.empty()) e["labels"] = a.labels;
    j["axes"].push_back(e);
  }
  j["columns"] = OrderedJson::array();
  for (const auto& c : table.columns) j["columns"].push_back({{"name", c.name}, {"unit", c.unit}});
  std::string text = j.dump(1);  // "{\n ...\n}": reopened after its last key
  text.resize(text.size() - 2);
  return text + ",\n \"rows\": [";
}

OrderedJson sweep_json_row(const SweepTable& table, const std::vector<bool>& comfort_column,
                           const bondgraph::SweepRow& row) {
  OrderedJson r;
  r["case"] = row.index;
  r["point"] = point_json(table, row.point, true);
  r["ok"] = row.ok;
  if (row.ok) {
    OrderedJson values = OrderedJson::object();
    for (std::size_t c = 0; c < table.columns.size(); ++c)
      values[table.columns[c].name] = json_number(row.values[c]);
    r["values"] = values;
    OrderedJson comfort = OrderedJson::object();
    for (std::size_t c = 0; c < table.columns.size(); ++c) {
      if (c < comfort_column.size() && comfort_column[c])
        comfort[table.columns[c].name] = bondgraph::comfort_reaction(row.values[c]);
    }
    if (!comfort.empty()) r["comfort"] = comfort;
  } else {
    r["error"] = row.error;
  }
  return r;
}

// After the rows: the groups and the end of the document, given to `write` a group at a time
// (a sweep without seeds has as many groups as rows).
void sweep_json_tail(const SweepTable& table, bool any_rows,
                     const std::vector<bondgraph::GroupSummary>& groups,
                     const std::function<void(const std::string&)>& write) {
  write(any_rows ? "\n ],\n \"groups\": [" : "],\n \"groups\": [");
  for (std::size_t gi = 0; gi < groups.size(); ++gi) {
    const bondgraph::GroupSummary& g = groups[gi];
    OrderedJson e;
    e["point"] = point_json(table, g.point, false);
    e["rows"] = g.rows;
    OrderedJson stats = OrderedJson::object();
    for (std::size_t c = 0; c < table.columns.size(); ++c) {
      const bondgraph::ColumnSummary& s = g.columns[c];
      stats[table.columns[c].name] = {
          {"n", s.count},
          {"mean", json_number(s.mean)},
          {"ci95", {json_number(s.ci95_low), json_number(s.ci95_high)}}};
    }
    e["statistics"] = stats;
    write((gi == 0 ? "\n" : ",\n") + indented(e, 2));
  }
  write(groups.empty() ? "]\n}\n" : "\n ]\n}\n");
}

// The table's files, written as the rows come: table.csv straight (through its AtomicFile's
// temporary), table.json's rows to a part file; rows that come before the ones ahead of them
// (threads and ranks finish out of order) wait in `pending_` until those are written, so the
// files are in case order and memory holds only the rows in flight, and the values the summary
// needs (SweepSummarizer: 8 bytes a column a row).
class TableWriter {
 public:
  TableWriter(const SweepConfig& config, const bondgraph::SweepPlan& plan, SweepTable shape,
              std::vector<bool> comfort_column, const std::filesystem::path& dir)
      : config_(config),
        plan_(plan),
        shape_(std::move(shape)),
        comfort_column_(std::move(comfort_column)),
        dir_(dir),
        csv_(dir / "table.csv"),
        rows_path_(dir / "table.json.rows"),
        summary_(shape_.axes, shape_.columns.size()) {
    rows_ = std::fopen(rows_path_.c_str(), "wb");
    csv_.write(sweep_csv_header(shape_, comfort_column_));
  }
  ~TableWriter() {
    if (rows_ != nullptr) std::fclose(rows_);
  }
  TableWriter(const TableWriter&) = delete;
  TableWriter& operator=(const TableWriter&) = delete;

  // The rows of a checkpoint (a resumed run): each is read from it when its turn comes, so
  // that they are not held. Writes those that come first.
  void resume_from(const CheckpointRows* resumed) {
    resumed_ = resumed;
    drain();
  }

  // Any order; each case once (and none the checkpoint has).
  void add(bondgraph::SweepRow&& row) {
    const std::size_t index = row.index;
    pending_.emplace(index, std::move(row));
    drain();
  }

  [[nodiscard]] std::size_t written() const { return next_; }
  [[nodiscard]] std::size_t failed() const { return failed_; }
  // The first failed cases, in case order: (index, error).
  [[nodiscard]] const std::vector<std::pair<std::size_t, std::string>>& first_failures() const {
    return failures_;
  }

  // Writes table.csv, table.json and summary.csv into place in the folder; the groups. Throws
  // Error when a file cannot be written.
  std::vector<bondgraph::GroupSummary> finish() {
    if (!resume_error_.empty()) throw Error(resume_error_);
    if (next_ != plan_.size() || !pending_.empty())
      throw Error("internal: the sweep ended with " + std::to_string(next_) + " of " +
                  std::to_string(plan_.size()) + " rows written");
    auto cannot = [&](const std::filesystem::path& p) {
      return Error("bgsim: error: cannot write '" + p.string() + "'");
    };
    if (!csv_.commit()) throw cannot(dir_ / "table.csv");
    const std::vector<bondgraph::GroupSummary> groups = summary_.groups();
    if (rows_ == nullptr || rows_failed_ || std::fclose(rows_) != 0) {
      rows_ = nullptr;
      throw cannot(rows_path_);
    }
    rows_ = nullptr;
    {
      AtomicFile json(dir_ / "table.json");
      json.write(sweep_json_head(config_, plan_, shape_, plan_.size(), failed_));
      std::FILE* in = std::fopen(rows_path_.c_str(), "rb");
      if (in == nullptr) throw cannot(dir_ / "table.json");
      std::vector<char> block(1 << 20);
      for (;;) {
        const std::size_t n = std::fread(block.data(), 1, block.size(), in);
        if (n == 0) break;
        json.write(std::string_view(block.data(), n));
      }
      const bool read_ok = std::ferror(in) == 0;
      std::fclose(in);
      sweep_json_tail(shape_, next_ > 0, groups,
                      [&json](const std::string& text) { json.write(text); });
      if (!read_ok || !json.commit()) throw cannot(dir_ / "table.json");
    }
    std::error_code ec;
    std::filesystem::remove(rows_path_, ec);
    if (!write_atomically(dir_ / "summary.csv", sweep_summary_csv(shape_, groups)))
      throw cannot(dir_ / "summary.csv");
    return groups;
  }

 private:
  // Writes the rows that are next in case order: run by this process, or in the checkpoint.
  void drain() {
    for (;;) {
      const auto it = pending_.find(next_);
      if (it != pending_.end()) {
        write(it->second);
        pending_.erase(it);
      } else if (resumed_ != nullptr && resumed_->has(next_) && resume_error_.empty()) {
        try {
          write(resumed_->row(next_));
        } catch (const Error& e) {  // the checkpoint changed under the run: finish() says so
          resume_error_ = e.what();
          return;
        }
      } else {
        return;
      }
      ++next_;
    }
  }

  void write(const bondgraph::SweepRow& row) {
    csv_.write(sweep_csv_row(shape_, comfort_column_, row));
    const std::string text =
        (next_ == 0 ? "\n" : ",\n") + indented(sweep_json_row(shape_, comfort_column_, row), 2);
    if (rows_ != nullptr && std::fwrite(text.data(), 1, text.size(), rows_) != text.size())
      rows_failed_ = true;
    summary_.add(row);
    if (!row.ok) {
      ++failed_;
      if (failures_.size() < 5) failures_.emplace_back(row.index, row.error);
    }
  }

  const SweepConfig& config_;
  const bondgraph::SweepPlan& plan_;
  SweepTable shape_;  // the axes and columns; no rows
  std::vector<bool> comfort_column_;
  std::filesystem::path dir_;
  AtomicFile csv_;
  std::filesystem::path rows_path_;
  std::FILE* rows_ = nullptr;
  bool rows_failed_ = false;
  bondgraph::SweepSummarizer summary_;
  std::map<std::size_t, bondgraph::SweepRow> pending_;
  const CheckpointRows* resumed_ = nullptr;
  std::string resume_error_;
  std::size_t next_ = 0;
  std::size_t failed_ = 0;
  std::vector<std::pair<std::size_t, std::string>> failures_;
};

std::string with_unit(const std::string& name, const std::string& unit) {
  return unit.empty() ? name : name + " [" + unit + "]";
}

// A heat map of one column's group means over two grid axes, drawn by gnuplot into `path`
// through a temporary renamed into place. An error message, or "".
std::string heat_map(const SweepTable& table, const std::vector<bondgraph::GroupSummary>& groups,
                     std::size_t ax, std::size_t ay, std::size_t column,
                     const std::filesystem::path& path) {
  const auto& x = table.axes[ax];
  const auto& y = table.axes[ay];
  std::string s = "set title " + gnuplot_quoted(with_unit(table.columns[column].name, table.columns[column].unit) +
                             " (mean over the seeds)") + "\n";
  s += "set xlabel " + gnuplot_quoted(with_unit(x.name, x.unit)) + "\n";
  s += "set ylabel " + gnuplot_quoted(with_unit(y.name, y.unit)) + "\n";
  s += "set view map\nset palette rgbformulae 33,13,10\nset key off\n";
  // Cells indexed by position, so uneven and log grids and label axes all draw as even cells.
  std::map<double, int> xi, yi;
  for (const auto& g : groups) {
    xi.emplace(g.point[ax], 0);
    yi.emplace(g.point[ay], 0);
  }
  int n = 0;
  std::string xt, yt;
  for (auto& [v, i] : xi) {
    i = n++;
    xt += (xt.empty() ? "" : ", ") + gnuplot_quoted(axis_value_text(x, v)) + " " + std::to_string(i);
  }
  n = 0;
  for (auto& [v, i] : yi) {
    i = n++;
    yt += (yt.empty() ? "" : ", ") + gnuplot_quoted(axis_value_text(y, v)) + " " + std::to_string(i);
  }
  s += "set xtics (" + xt + ") rotate by -45\nset ytics (" + yt + ")\n";
  s += "set xrange [-0.5:" + std::to_string(xi.size()) + "-0.5]\n";
  s += "set yrange [-0.5:" + std::to_string(yi.size()) + "-0.5]\n";
  s += "$d << EOD\n";
  std::map<std::pair<int, int>, double> cells;
  for (const auto& g : groups) cells[{xi[g.point[ax]], yi[g.point[ay]]}] = g.columns[column].mean;
  for (int i = 0; i < static_cast<int>(xi.size()); ++i) {
    for (int k = 0; k < static_cast<int>(yi.size()); ++k) {
      const auto it = cells.find({i, k});
      const double v = it == cells.end() ? std::nan("") : it->second;
      s += std::to_string(i) + " " + std::to_string(k) + " " + (std::isnan(v) ? "NaN" : number_text(v)) + "\n";
    }
    s += "\n";
  }
  s += "EOD\nplot $d using 1:2:3 with image\n";
  return draw_with_gnuplot("svg size 800,600 dynamic noenhanced font 'sans,11' background rgb 'white'",
                           s, path);
}

bool have_gnuplot() {
  const char* path = std::getenv("PATH");
  if (path == nullptr) return false;
  std::string p = path;
  std::size_t start = 0;
  while (start <= p.size()) {
    const std::size_t colon = std::min(p.find(':', start), p.size());
    const std::filesystem::path candidate = std::filesystem::path(p.substr(start, colon - start)) / "gnuplot";
    if (::access(candidate.c_str(), X_OK) == 0) return true;
    start = colon + 1;
  }
  return false;
}

// The plots of a sweep of one or two grid axes (seeds aside): lines or heat maps of the group
// means. The names of the files drawn; a note on stderr where nothing is drawn, and why.
std::vector<std::string> draw_plots(const bondgraph::SweepPlan& plan, const SweepTable& table,
                                    const std::vector<bondgraph::GroupSummary>& groups,
                                    const std::filesystem::path& dir) {
  std::vector<std::size_t> design;  // the axes that vary, seeds aside
  for (std::size_t k = 0; k < table.axes.size(); ++k) {
    const auto& a = table.axes[k];
    if (a.role != AxisRole::kSeed && std::max(a.values.size(), a.labels.size()) > 1)
      design.push_back(k);
  }
  for (const bondgraph::SweepFactor& f : plan.factors()) {
    if (f.kind == bondgraph::SweepFactor::Kind::kLatinHypercube ||
        f.kind == bondgraph::SweepFactor::Kind::kRandom) {
      std::cerr << "note: no plots: sampled axes are not a grid (the table has every point)\n";
      return {};
    }
  }
  if (design.empty() || design.size() > 2) {
    if (design.size() > 2)
      std::cerr << "note: no plots: plots are drawn for one or two axes (seeds aside), this sweep has "
                << design.size() << "\n";
    return {};
  }
  if (!have_gnuplot()) {
    std::cerr << "note: no plots: gnuplot is not on PATH (tools/setup.sh installs gnuplot-nox)\n";
    return {};
  }
  std::vector<std::string> files;
  constexpr std::size_t kMaxPlots = 12;
  if (design.size() == 1) {
    const auto& a = table.axes[design[0]];
    Figure fig;
    fig.title = "sweep over " + a.name + (a.labels.empty() ? "" : " (0 = " + a.labels.front() + ", ...)");
    for (std::size_t c = 0; c < table.columns.size() && c < kMaxPlots; ++c) {
      Panel p;
      p.x_label = with_unit(a.name, a.unit);
      p.y_label = with_unit(table.columns[c].name, table.columns[c].unit);
      Series mean{"mean", {}, {}}, low{"95 % interval", {}, {}}, high{"", {}, {}};
      bool interval = false;
      for (const auto& g : groups) {
        if (std::isnan(g.columns[c].mean)) continue;
        mean.x.push_back(g.point[design[0]]);
        mean.y.push_back(g.columns[c].mean);
        if (!std::isnan(g.columns[c].ci95_low)) {
          interval = true;
          low.x.push_back(g.point[design[0]]);
          low.y.push_back(g.columns[c].ci95_low);
          high.x.push_back(g.point[design[0]]);
          high.y.push_back(g.columns[c].ci95_high);
        }
      }
      p.series.push_back(mean);
      if (interval) {
        p.series.push_back(low);
        p.series.push_back(high);
      }
      fig.panels.push_back(p);
    }
    const std::string err = plot(fig, dir / "sweep.svg");
    if (!err.empty()) throw Error("bgsim: error: " + err);
    files.push_back("sweep.svg");
    return files;
  }
  for (std::size_t c = 0; c < table.columns.size() && c < kMaxPlots; ++c) {
    std::string name = "heatmap_" + table.columns[c].name + ".svg";
    for (char& ch : name) {
      if (ch == '/' || ch == ' ') ch = '_';
    }
    const std::string err = heat_map(table, groups, design[0], design[1], c, dir / name);
    if (!err.empty()) throw Error("bgsim: error: " + err);
    files.push_back(name);
  }
  return files;
}

}  // namespace

int sweep_command(const std::vector<std::string>& args) {
  const Arguments a = parse_command_line("sweep", args);
  if (a.positional.size() != 1) throw UsageError{"sweep: expected exactly one SWEEP.json"};
  unsigned jobs = 0;
  if (const auto j = a.number("jobs")) {
    if (!(*j >= 1 && *j <= 256 && *j == std::floor(*j))) throw UsageError{"--jobs must be 1 to 256"};
    jobs = static_cast<unsigned>(*j);
  }
  const SweepRanks ranks;  // MPI_Init under mpirun, first of all
  const SweepConfig config = load_sweep(a.positional[0]);
  const std::filesystem::path target = a.value("output-file").value_or(config.name + "-results");
  const bondgraph::SweepPlan plan_made = sweep_plan(config);
  const bondgraph::SweepPlan* plan = &plan_made;
  const ModelEvaluator me = make_model_evaluator(config, *plan);
  if (jobs == 0) jobs = std::max(1U, std::thread::hardware_concurrency());
  if (ranks.rank() != 0) {  // a worker: rank 0 hands out the cases and writes
    (void)ranks.run(*plan, me.evaluator, jobs, {}, {}, {});
    return 0;
  }

  // The checkpoint, beside the folder: rows of an earlier run of this very sweep with --resume
  // (the others are not run again), and this run's rows as they finish. Its identity covers
  // every file the sweep reads: the sweep file, the model or spec, and what the model reads.
  const std::filesystem::path checkpoint = target.string() + ".checkpoint";
  std::vector<std::pair<std::string, std::string>> files = {
      {config.file.string(), read_text_file(config.file, config.file.string())}};
  if (config.spec) {
    for (const auto& [path, text] : me.inputs) files.emplace_back(path.string(), text);
  } else {
    files.emplace_back(config.model_path.string(), config.model_text);
    for (const auto& [path, text] : me.inputs) files.emplace_back(path.string(), text);
  }
  const SweepIdentity identity = sweep_identity(files);
  std::optional<CheckpointRows> resumed;
  std::uintmax_t resume_at = 0;
  if (a.flag("resume")) {
    if (std::filesystem::exists(checkpoint)) {
      resumed.emplace(checkpoint, identity, *plan, me.evaluator.columns.size());
      resume_at = resumed->complete_bytes();
    } else {
      std::cerr << "note: no checkpoint '" << checkpoint.string() << "': every case runs\n";
    }
  } else if (std::filesystem::exists(checkpoint)) {
    std::cerr << "note: '" << checkpoint.string()
              << "' (an unfinished run) is started over: --resume would continue it\n";
  }
  std::vector<std::size_t> todo;
  for (std::size_t i = 0; i < plan->size(); ++i) {
    if (!resumed || !resumed->has(i)) todo.push_back(i);
  }

  // The folder, built beside the target as the rows come, and renamed into place; folders that
  // killed runs of it left beside it go first.
  remove_stale_temporaries(target);
  std::error_code ec;
  const std::filesystem::path tmp = target.string() + ".tmp" + std::to_string(::getpid());
  std::filesystem::remove_all(tmp, ec);
  if (!std::filesystem::create_directories(tmp, ec) || ec) {
    std::cerr << "bgsim: error: cannot create '" << tmp.string() << "'\n";
    return 4;
  }
  const Temporary removed_on_interrupt(tmp);  // Ctrl-C leaves no half-built folder (and the
                                              // checkpoint, which is not registered)
  SweepTable shape;
  shape.axes = plan->axes();
  shape.columns = me.evaluator.columns;
  TableWriter writer(config, *plan, shape, me.comfort_column, tmp);
  if (resumed) writer.resume_from(&*resumed);
  CheckpointWriter saved(checkpoint, identity, *plan, me.evaluator.columns.size(), resume_at);
  if (saved.ok()) {
    set_interrupt_note("the checkpoint '" + checkpoint.string() +
                       "' is kept: the same command with --resume continues the sweep");
  } else {
    std::cerr << "warning: cannot write the checkpoint '" << checkpoint.string()
              << "': the sweep runs without one (it cannot be resumed)\n";
  }

  const bool bar = !a.flag("no-progress") && ::isatty(STDERR_FILENO) != 0;
  std::function<void(std::size_t, std::size_t)> progress;
  if (bar) {
    progress = [](std::size_t done, std::size_t total) {
      const int width = 40;
      const auto filled = static_cast<int>(width * done / total);
      std::fprintf(stderr, "\r  [%s%s] %zu/%zu", std::string(static_cast<std::size_t>(filled), '#').c_str(),
                   std::string(static_cast<std::size_t>(width - filled), ' ').c_str(), done, total);
      std::fflush(stderr);
    };
  }
  const auto start = std::chrono::steady_clock::now();
  (void)ranks.run(
      *plan, me.evaluator, jobs, todo,
      [&](bondgraph::SweepRow&& row) {
        saved.add(row);
        writer.add(std::move(row));
      },
      progress);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (bar) std::fprintf(stderr, "\n");

  std::vector<bondgraph::GroupSummary> groups;
  try {
    groups = writer.finish();
  } catch (const Error& e) {
    std::filesystem::remove_all(tmp, ec);
    std::cerr << bondgraph::printable(e.what(), true) << "\n";
    return 4;
  }
  // A plot that cannot be drawn costs the plot, not the table a long sweep computed: the folder
  // goes into place without it, and the exit code says 4.
  int plot_status = 0;
  if (!a.flag("no-plots")) {
    try {
      (void)draw_plots(*plan, shape, groups, tmp);
    } catch (const Error& e) {
      std::cerr << bondgraph::printable(e.what(), true) << " (the tables are written; the plots are not)\n";
      plot_status = 4;
    }
  }
  const std::filesystem::path old = target.string() + ".old" + std::to_string(::getpid());
  if (std::filesystem::exists(target)) std::filesystem::rename(target, old, ec);
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    std::filesystem::remove_all(tmp, ec);
    std::cerr << "bgsim: error: cannot move the results into '" << target.string() << "'\n";
    return 4;
  }
  std::filesystem::remove_all(old, ec);
  set_interrupt_note("");
  saved.remove();  // the results are in place: nothing to resume

  const std::size_t failed = writer.failed();
  const std::size_t n = plan->size();
  const std::size_t ran = todo.size();
  const std::string from_checkpoint =
      ran == n ? std::string() : "; " + std::to_string(n - ran) + " read from the checkpoint";
  std::printf("%s: %zu cases (%zu failed%s) in %.3f s, %.1f cases/s, on %s -> %s/table.csv\n",
              config.name.c_str(), n, failed, from_checkpoint.c_str(), seconds,
              seconds > 0 ? static_cast<double>(ran) / seconds : 0.0,
              ranks.size() > 1
                  ? (std::to_string(ranks.size()) + " ranks").c_str()
                  : (std::to_string(jobs) + (jobs == 1 ? " thread" : " threads")).c_str(),
              target.string().c_str());
  if (failed > 0) {
    for (const auto& [index, error] : writer.first_failures())
      std::cerr << "case " << index << " failed: " << error << "\n";
    const std::size_t shown = writer.first_failures().size();
    if (failed > shown) std::cerr << "(" << failed - shown << " more failed cases in table.csv)\n";
    return 3;
  }
  return plot_status;
}

}  // namespace bgsim
