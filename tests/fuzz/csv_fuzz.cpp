// libFuzzer target: bytes as the CSV file of a table signal. The reader is called on the text
// directly (parser/src/csv.hpp, internal), which costs a fraction of a model that reads a temporary
// file through `input u = table("f.csv")`, and reaches the same code. Errors are rendered against
// the file's text; a table that reads must keep its promises (every column as long as the rows,
// strictly increasing times, finite values), and each value column must then make a TimeTable
// that interpolates through its rows in every mode.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/table.hpp"
#include "csv.hpp"
#include "fuzz_support.hpp"

namespace {

using bondgraph::TimeTable;
using bondgraph::fuzz::bug;

void check_table(const std::vector<double>& times, const std::vector<double>& values) {
  using I = TimeTable::Interpolation;
  using E = TimeTable::Extrapolation;
  for (const auto& [interpolation, extrapolation] : {std::pair{I::kLinear, E::kError},
                                                     {I::kLinear, E::kHold},
                                                     {I::kLinear, E::kLinear},
                                                     {I::kHold, E::kError},
                                                     {I::kHold, E::kHold}}) {
    const TimeTable table(times, values, interpolation, extrapolation);
    // Each row's own value at its time, read backwards then forwards (the interval hint moves
    // both ways). Past the last row a linear extrapolation continues the last interval's line,
    // which meets the last row only to rounding.
    const std::size_t exact = extrapolation == E::kLinear ? times.size() - 1 : times.size();
    for (std::size_t i = exact; i-- > 0;) {
      if (table.value(times[i]) != values[i]) bug("a table misses its own row");
    }
    for (std::size_t i = 0; i + 1 < times.size(); ++i) {
      const double mid = times[i] + (times[i + 1] - times[i]) / 2;
      (void)table.value(mid);
      (void)table.rate(mid);
    }
    const double span = times.back() - times.front();
    (void)table.value(times.front() - span);
    (void)table.value(times.back() + span);
    (void)table.rate(times.front() - span);
    (void)table.rate(times.back());
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::vector<bondgraph::Diagnostic> errors;
  const std::optional<bondgraph::CsvData> csv = bondgraph::read_csv(text, "fuzz.csv", errors);
  if (!csv) {
    if (errors.empty()) bug("a table was refused without an error");
    bondgraph::SourceManager sources;
    sources.add("fuzz.csv", text);
    (void)sources.render(errors);
    return 0;
  }
  if (!errors.empty()) bug("a table read with errors");
  for (const std::vector<double>& column : csv->columns) {
    if (column.size() != csv->rows) bug("a column is not as long as the table");
    for (const double v : column) {
      if (!std::isfinite(v)) bug("a table holds a number that is not finite");
    }
  }
  if (csv->columns.empty() || csv->rows < 2) return 0;  // the model refuses these itself
  const std::vector<double>& times = csv->columns.front();
  for (std::size_t i = 1; i < times.size(); ++i) {
    if (!(times[i] > times[i - 1])) bug("the times of a table do not increase");
  }
  // A few value columns: a wide table would check the same code once per column.
  for (std::size_t k = 1; k < csv->columns.size() && k <= 4; ++k)
    check_table(times, csv->columns[k]);
  return 0;
}
