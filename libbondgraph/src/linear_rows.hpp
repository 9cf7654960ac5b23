#pragma once
// Sparse linear forms ("rows") over the leaves of a derivation: states, inputs and their time
// derivatives. Rows are immutable once committed and live in one arena, so that a model of 10^5
// bonds costs a handful of allocations, not one per variable.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <optional>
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

/// The entries of a row, read as RowEntry values.
class RowEntries {
 public:
  class Iterator {
   public:
    Iterator(const std::uint32_t* leaf, const double* value) : leaf_(leaf), value_(value) {}
    RowEntry operator*() const { return {*leaf_, *value_}; }
    Iterator& operator++() {
      ++leaf_;
      ++value_;
      return *this;
    }
    bool operator==(const Iterator& other) const { return leaf_ == other.leaf_; }

   private:
    const std::uint32_t* leaf_;
    const double* value_;
  };
  RowEntries(const std::uint32_t* leaf, const double* value, std::size_t size)
      : leaf_(leaf), value_(value), size_(size) {}
  [[nodiscard]] Iterator begin() const { return {leaf_, value_}; }
  [[nodiscard]] Iterator end() const { return {leaf_ + size_, value_ + size_}; }

 private:
  const std::uint32_t* leaf_;
  const double* value_;
  std::size_t size_;
};

class RowStore {
 public:
  explicit RowStore(std::size_t leaves = 0) : acc_(leaves, 0.0), mark_(leaves, 0) {}

  /// Room for `entries` entries in all, so that a large derivation grows the arena once.
  void reserve(std::size_t entries) {
    leaves_.reserve(entries);
    values_.reserve(entries);
  }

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
    for (std::uint32_t k = r.begin; k < r.end; ++k) accumulate(leaves_[k], c * values_[k]);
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
    Row r{static_cast<std::uint32_t>(leaves_.size()), 0};
    for (std::uint32_t leaf : touched_) {
      if (acc_[leaf] != 0.0) {
        leaves_.push_back(leaf);
        values_.push_back(acc_[leaf]);
      }
      acc_[leaf] = 0.0;
      mark_[leaf] = 0;
    }
    touched_.clear();
    r.end = static_cast<std::uint32_t>(leaves_.size());
    return r;
  }
  [[nodiscard]] RowEntries entries(Row r) const {
    return {leaves_.data() + r.begin, values_.data() + r.begin, r.end - r.begin};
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
    for (std::uint32_t k = r.begin; k < r.end; ++k) accumulate(leaves_[k], values_[k]);
  }

  // The entries of all rows, as two arrays: 12 bytes an entry where a struct would pad to 16.
  std::vector<std::uint32_t> leaves_;
  std::vector<double> values_;
  std::vector<double> acc_;
  std::vector<char> mark_;
  std::vector<std::uint32_t> touched_;
  std::optional<Row> pending_;
};

}  // namespace bondgraph::detail
