#pragma once
// Sparse linear forms ("rows") over the leaves of a derivation: states, inputs and their time
// derivatives. Rows are immutable once committed and live in one arena, so that a model of 10^5
// bonds costs a handful of allocations, not one per variable.

#include <algorithm>
#include <cstdint>
#include <optional>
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

  /// Room for `entries` entries in all, so that a large derivation grows the arena once.
  void reserve(std::size_t entries) { entries_.reserve(entries); }

  void add_leaf(std::uint32_t leaf, double c) {
    flush();
    accumulate(leaf, c);
  }
  void add(Row r, double c) {
    if (c == 0.0) return;
    if (c == 1.0 && touched_.empty() && !pending_) {
      // Maybe a plain copy (a junction passing its common effort or flow on): held back so that
      // commit() can hand out `r` itself instead of storing its entries again.
      pending_ = r;
      return;
    }
    flush();
    for (std::uint32_t k = r.begin; k < r.end; ++k)
      accumulate(entries_[k].leaf, c * entries_[k].value);
  }
  /// Appends the accumulated row (sorted by leaf, exact zeros dropped) and clears the accumulator.
  /// A row that is exactly one committed row taken once is that row, shared rather than copied.
  Row commit() {
    if (pending_) {
      const Row r = *pending_;
      pending_.reset();
      return r;
    }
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
  void accumulate(std::uint32_t leaf, double c) {
    if (mark_[leaf] == 0) {
      mark_[leaf] = 1;
      touched_.push_back(leaf);
    }
    acc_[leaf] += c;
  }
  // A held-back add(r, 1.0) meets another term: accumulate it first, in the order it came.
  void flush() {
    if (!pending_) return;
    const Row r = *pending_;
    pending_.reset();
    for (std::uint32_t k = r.begin; k < r.end; ++k) accumulate(entries_[k].leaf, entries_[k].value);
  }

  std::vector<RowEntry> entries_;
  std::vector<double> acc_;
  std::vector<char> mark_;
  std::vector<std::uint32_t> touched_;
  std::optional<Row> pending_;
};

}  // namespace bondgraph::detail
