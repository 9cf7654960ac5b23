#pragma once
// Shared by simulate() and simulate_exact_linear().

#include <cstddef>
#include <string>
#include <vector>

namespace bondgraph::detail {

/// The indices into `all` (result_names()) of SimulationOptions::columns, in their order; every
/// index when `columns` is empty. Throws Error for a name that is not in `all` (with the closest
/// one) and for a name given twice.
[[nodiscard]] std::vector<std::size_t> selected_columns(const std::vector<std::string>& all,
                                                        const std::vector<std::string>& columns);

}  // namespace bondgraph::detail
