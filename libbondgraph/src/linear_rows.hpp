#pragma once
// Sparse linear forms ("rows") over the leaves of a derivation: states, inputs and their time
// derivatives. Rows are immutable once committed and live in one arena, so that a model of 10^5
// bonds costs a handful of allocations, not one per variable.

#include <algorithm>
#include <cstdint>
#include <span>
#include <vector>

namespace bondgraph::detail {

struct RowEntry {
  std::uint32_t leaf;
  double value;
};

struct Row {
  std::uint32_t begin = 0;
  std::uint32_t end = 0;
  [[nodiscard]] bool empty() const { return begin == end; }
};

class RowStore {
 public:
  explicit RowStore(std::size_t leaves = 0) : acc_(leaves, 0.0), mark_(leaves, 0) {}

  void add_leaf(std::uint32_t leaf, double c) {
    if (mark_[leaf] == 0) {
      mark_[leaf] = 1;
      touched_.push_back(leaf);
    }
    acc_[leaf] += c;
  }
  void add(Row r, double c) {
    if (c == 0.0) return;
    for (std::uint32_t k = r.begin; k < r.end; ++k) add_leaf(entries_[k].leaf, c * entries_[k].value);
  }
  /// Appends the accumulated row (sorted by leaf, exact zeros dropped) and clears the accumulator.
  Row commit() {
    std::sort(touched_.begin(), touched_.end());
    Row r{static_cast<std::uint32_t>(entries_.size()), 0};
    for (std::uint32_t leaf : touched_) {
      if (acc_[leaf] != 0.0) entries_.push_back({leaf, acc_[leaf]});
      acc_[leaf] = 0.0;
      mark_[leaf] = 0;
    }
    touched_.clear();
    r.end = static_cast<std::uint32_t>(entries_.size());
    return r;
  }
  [[nodiscard]] std::span<const RowEntry> entries(Row r) const {
    return {entries_.data() + r.begin, entries_.data() + r.end};
  }

 private:
  std::vector<RowEntry> entries_;
  std::vector<double> acc_;
  std::vector<char> mark_;
  std::vector<std::uint32_t> touched_;
};

}  // namespace bondgraph::detail
