#pragma once
// The CSV files of table signals: read into columns of numbers, with every mistake located in
// the CSV file itself (its own lines and columns).

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

struct CsvData {
  std::vector<std::string> header;           // column names; empty when the file has none
  std::vector<std::vector<double>> columns;  // columns[0] is the first column (the time)
  std::size_t rows = 0;                      // data rows
};

// Comma-separated rows; blank lines and lines starting with '#' are skipped. The first row is a
// header when its first cell is not a number (names may be quoted). Every row has as many cells
// as the first; every cell of a data row is a number; the first column increases strictly.
// nullopt, with the errors (at most 10) appended to `errors`, when the text breaks a rule.
std::optional<CsvData> read_csv(std::string_view text, const std::string& file,
                                std::vector<Diagnostic>& errors);

}  // namespace bondgraph
