#pragma once
/// @file
/// "Did you mean …" suggestions for misspelt names.

#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace bondgraph {

/// Edit distance (insertions, deletions, substitutions, adjacent transpositions) between a and b.
[[nodiscard]] std::size_t edit_distance(std::string_view a, std::string_view b);

/// The candidate closest to `name`, if one is close enough to be a plausible misspelling
/// (distance at most max(1, |name|/3)); ties go to the first candidate.
[[nodiscard]] std::optional<std::string> closest_match(std::string_view name,
                                                       std::span<const std::string> candidates);

}  // namespace bondgraph
