#pragma once
// bgsim sweep: the table's files (the command itself is declared in common.hpp).

#include <string>
#include <vector>

#include "bondgraph/sweep.hpp"

namespace bgsim {

/// The table as CSV: case, the axes, status, the columns (a comfort label after each a_w), the
/// error; a second line "# units: ..."; numbers as the shortest text that reads back exactly;
/// a failed case's values empty.
std::string sweep_csv(const bondgraph::SweepTable& table, const std::vector<bool>& comfort_column);
/// sweep_csv in pieces, for a table written as its rows come: the two header lines, and a row.
std::string sweep_csv_header(const bondgraph::SweepTable& table,
                             const std::vector<bool>& comfort_column);
std::string sweep_csv_row(const bondgraph::SweepTable& table,
                          const std::vector<bool>& comfort_column, const bondgraph::SweepRow& row);
/// Per group (every axis but the seeds): rows, and per column n, mean, 95 % interval.
std::string sweep_summary_csv(const bondgraph::SweepTable& table,
                              const std::vector<bondgraph::GroupSummary>& groups);

}  // namespace bgsim
