#include "bondgraph/table.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <string>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/expression.hpp"
#include "csv.hpp"

namespace bondgraph {

// ---------------------------------------------------------------------------------------------
// TimeTable

TimeTable::TimeTable(std::vector<double> times, std::vector<double> values,
                     Interpolation interpolation, Extrapolation extrapolation)
    : times_(std::move(times)),
      values_(std::move(values)),
      interpolation_(interpolation),
      extrapolation_(extrapolation) {
  if (times_.size() < 2 || times_.size() != values_.size())
    throw Error("table: needs at least two rows, each a time and a value");
  for (std::size_t i = 0; i < times_.size(); ++i) {
    if (!std::isfinite(times_[i]) || !std::isfinite(values_[i]))
      throw Error("table: row " + std::to_string(i + 1) + " is not finite");
    if (i > 0 && !(times_[i] > times_[i - 1]))
      throw Error("table: the times must increase strictly, row " + std::to_string(i + 1) +
                  " does not");
  }
  if (interpolation_ == Interpolation::kHold && extrapolation_ == Extrapolation::kLinear)
    throw Error("table: linear extrapolation needs linear interpolation");
}

std::size_t TimeTable::interval(double t) const {
  const std::size_t last = times_.size() - 2;
  std::size_t i = std::min(last_.load(std::memory_order_relaxed), last);
  // The previous interval, or the next few: the solver's steps are short against the rows.
  for (int step = 0; step < 4; ++step) {
    if (t < times_[i]) break;
    if (i == last || t < times_[i + 1]) {
      last_.store(i, std::memory_order_relaxed);
      return i;
    }
    ++i;
  }
  if (t < times_[0]) return 0;
  const auto after = std::upper_bound(times_.begin(), times_.end(), t);  // first time > t
  i = std::min(static_cast<std::size_t>(after - times_.begin()) - 1, last);
  last_.store(i, std::memory_order_relaxed);
  return i;
}

double TimeTable::value(double t) const {
  const bool linear_outside = extrapolation_ == Extrapolation::kLinear;
  if (t <= times_.front() && !linear_outside) return values_.front();
  if (t >= times_.back() && !linear_outside) return values_.back();
  const std::size_t i = interval(t);
  if (interpolation_ == Interpolation::kHold) return values_[i];
  if (t == times_[i]) return values_[i];
  const double slope = (values_[i + 1] - values_[i]) / (times_[i + 1] - times_[i]);
  return values_[i] + slope * (t - times_[i]);
}

double TimeTable::rate(double t) const {
  if (interpolation_ == Interpolation::kHold) return 0.0;
  if (extrapolation_ != Extrapolation::kLinear) {
    // Past the ends nothing changes; at the last row the last interval's slope, unless the
    // table goes on held from there.
    if (t < times_.front() || t > times_.back()) return 0.0;
    if (t == times_.back() && extrapolation_ == Extrapolation::kHold) return 0.0;
  }
  const std::size_t i = interval(t);
  return (values_[i + 1] - values_[i]) / (times_[i + 1] - times_[i]);
}

// ---------------------------------------------------------------------------------------------
// CSV

namespace {

struct Cell {
  std::string_view text;  // trimmed
  std::uint32_t column;   // 1-based, of the first character (of the end of line when empty)
};

std::vector<Cell> split_cells(std::string_view line) {
  std::vector<Cell> cells;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = std::min(line.find(',', start), line.size());
    std::size_t b = start;
    std::size_t e = comma;
    while (b < e && (line[b] == ' ' || line[b] == '\t')) ++b;
    while (e > b && (line[e - 1] == ' ' || line[e - 1] == '\t' || line[e - 1] == '\r')) --e;
    cells.push_back({line.substr(b, e - b), static_cast<std::uint32_t>(b + 1)});
    if (comma == line.size()) break;
    start = comma + 1;
  }
  return cells;
}

std::optional<double> parse_number(std::string_view s) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty() || s.front() == '+') return std::nullopt;
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

// A number that from_chars reads but that is no finite double: "1e400", "inf", "nan".
bool out_of_range(std::string_view s) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return !s.empty() && ptr == s.data() + s.size() &&
         (ec == std::errc::result_out_of_range || (ec == std::errc() && !std::isfinite(v)));
}

std::string unquote(std::string_view s) {
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') s = s.substr(1, s.size() - 2);
  return std::string(s);
}

}  // namespace

std::optional<CsvData> read_csv(std::string_view text, const std::string& file,
                                std::vector<Diagnostic>& errors) {
  constexpr std::size_t kMaxErrors = 10;  // per file: the first few say what is wrong
  const std::size_t errors_before = errors.size();
  auto fail = [&](std::string message, std::uint32_t line, std::uint32_t column,
                  std::vector<Diagnostic> notes = {}) {
    if (errors.size() - errors_before < kMaxErrors)
      errors.push_back(
          {Severity::kError, std::move(message), {file, line, column}, std::move(notes)});
  };
  CsvData data;
  std::size_t width = 0;  // cells in a row: of the header, or of the first data row
  bool width_from_header = false;
  bool first_row = true;
  std::uint32_t previous_line = 0;
  bool previous_time_known = false;
  double previous_time = 0.0;
  std::size_t begin = 0;
  std::uint32_t line = 1;
  while (begin < text.size() && errors.size() - errors_before < kMaxErrors) {
    std::size_t end = std::min(text.find('\n', begin), text.size());
    const std::string_view row = text.substr(begin, end - begin);
    begin = end + 1;
    const std::uint32_t this_line = line++;
    const std::size_t first = row.find_first_not_of(" \t\r");
    if (first == std::string_view::npos || row[first] == '#') continue;  // blank, comment
    const std::vector<Cell> cells = split_cells(row);
    if (first_row) {
      first_row = false;
      width = cells.size();
      // A header row: its first cell is not a number.
      if (!parse_number(cells[0].text)) {
        width_from_header = true;
        for (const Cell& c : cells) data.header.push_back(unquote(c.text));
        continue;
      }
      data.columns.resize(width);
    }
    if (data.columns.empty()) data.columns.resize(width);
    if (cells.size() != width) {
      const std::string what = width_from_header ? "the header has " : "the first row has ";
      const std::uint32_t column =
          cells.size() > width ? cells[width].column : static_cast<std::uint32_t>(row.size() + 1);
      std::string message = "row has " + std::to_string(cells.size()) +
                            (cells.size() == 1 ? " cell" : " cells") + ", but " + what +
                            std::to_string(width);
      if (row.find(';') != std::string_view::npos) message += " (cells are separated by commas)";
      fail(message, this_line, column);
      continue;
    }
    bool row_ok = true;
    for (std::size_t k = 0; k < cells.size(); ++k) {
      const Cell& c = cells[k];
      const auto v = parse_number(c.text);
      if (!v) {
        std::string message =
            c.text.empty()         ? std::string("empty cell; every cell of a row is a number")
            : out_of_range(c.text) ? "not a finite number: '" + std::string(c.text) + "'"
                                   : "expected a number, got '" + std::string(c.text) + "'";
        if (c.text.find_first_of(";\t") != std::string_view::npos)
          message += " (cells are separated by commas)";
        fail(message, this_line, c.column);
        row_ok = false;
        continue;
      }
      data.columns[k].push_back(*v);
    }
    if (!row_ok) {
      // Keep the columns aligned: drop what this row added.
      for (auto& col : data.columns) col.resize(data.rows);
      continue;
    }
    const double t = data.columns[0].back();
    if (previous_time_known && !(t > previous_time)) {
      fail("time " + format_number(t) + " does not come after the previous row's " +
               format_number(previous_time) + "; rows are sorted by time, each time once",
           this_line, cells[0].column,
           {{Severity::kNote, "the previous row", {file, previous_line, 1}, {}}});
    }
    previous_time_known = true;
    previous_time = t;
    previous_line = this_line;
    ++data.rows;
  }
  if (errors.size() != errors_before) return std::nullopt;
  if (data.columns.empty()) data.columns.resize(width);
  return data;
}

}  // namespace bondgraph
