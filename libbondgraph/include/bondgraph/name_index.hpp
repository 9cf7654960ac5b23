#pragma once
// An index from names to ids for names that live elsewhere (in a vector of elements, of
// parameters, ...), used by the graph and the model language's checker. Open addressing with
// linear probing over a power-of-two table at most half full; a slot is 8 bytes: the id in its
// low 32 bits and the high 32 bits of the name's hash in its high ones (all ones: empty), so that
// a probe reads a name only where the hashes agree. The index holds no strings: find() and
// insert() are given name_of(id), so a name costs 16 bytes or so and no allocation, where a
// std::unordered_map<std::string, …> costs a node, a copy of the name and 70–100 bytes.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string_view>
#include <vector>

namespace bondgraph::name_index {

inline constexpr std::uint32_t kNone = ~std::uint32_t{0};
inline constexpr std::uint64_t kEmptySlot = ~std::uint64_t{0};

/// The hash find() and insert() place a name by.
[[nodiscard]] inline std::size_t hash(std::string_view name) {
  return std::hash<std::string_view>{}(name);
}

/// The number of slots for `names` names: a power of two, at least twice the names.
[[nodiscard]] inline std::size_t slot_count(std::size_t names) {
  std::size_t n = 8;
  while (n < 2 * names) n *= 2;
  return n;
}

/// Asks for the slot where a name of hash `h` is looked for first, ahead of its use: in a large
/// index nearly every first probe misses the cache.
inline void prefetch(const std::vector<std::uint64_t>& slots, std::size_t h) {
  if (!slots.empty()) __builtin_prefetch(&slots[h & (slots.size() - 1)]);
}

/// The id called `name` (of hash `h`) in `slots`, or kNone; name_of(id) is the name of an id.
template <class NameOf>
[[nodiscard]] std::uint32_t find(const std::vector<std::uint64_t>& slots, std::string_view name,
                                 std::size_t h, const NameOf& name_of) {
  if (slots.empty()) return kNone;
  const std::size_t mask = slots.size() - 1;
  const auto tag = static_cast<std::uint32_t>(static_cast<std::uint64_t>(h) >> 32);
  for (std::size_t i = h & mask;; i = (i + 1) & mask) {
    const std::uint64_t slot = slots[i];
    if (slot == kEmptySlot) return kNone;
    const auto id = static_cast<std::uint32_t>(slot);
    if (static_cast<std::uint32_t>(slot >> 32) == tag && name_of(id) == name) return id;
  }
}

/// Adds `id` under name_of(id) (of hash `h`) unless an id has that name already; returns the id
/// that has it (`id` when it was added). `slots` must have an empty slot.
template <class NameOf>
std::uint32_t insert(std::vector<std::uint64_t>& slots, std::uint32_t id, std::size_t h,
                     const NameOf& name_of) {
  const std::string_view name = name_of(id);
  const std::size_t mask = slots.size() - 1;
  const std::uint64_t high = static_cast<std::uint64_t>(h) & 0xffffffff00000000ULL;
  for (std::size_t i = h & mask;; i = (i + 1) & mask) {
    const std::uint64_t slot = slots[i];
    if (slot == kEmptySlot) {
      slots[i] = high | id;
      return id;
    }
    const auto other = static_cast<std::uint32_t>(slot);
    if ((slot & 0xffffffff00000000ULL) == high && name_of(other) == name) return other;
  }
}

/// A growing index: ids are added one at a time, in any order, and the table doubles as it
/// fills (each name hashed again then, from name_of).
class NameIndex {
 public:
  /// Room for `names` names without growing.
  template <class NameOf>
  void reserve(std::size_t names, const NameOf& name_of) {
    if (slot_count(names) > slots_.size()) rebuild(slot_count(names), name_of);
  }
  template <class NameOf>
  [[nodiscard]] std::uint32_t find(std::string_view name, const NameOf& name_of) const {
    return name_index::find(slots_, name, hash(name), name_of);
  }
  /// Adds `id` under name_of(id) unless an id has that name already: the id that has it.
  template <class NameOf>
  std::uint32_t insert(std::uint32_t id, const NameOf& name_of) {
    if (2 * (size_ + 1) > slots_.size()) rebuild(slot_count(size_ + 1), name_of);
    const std::uint32_t at = name_index::insert(slots_, id, hash(name_of(id)), name_of);
    if (at == id) ++size_;
    return at;
  }
  [[nodiscard]] std::size_t size() const { return size_; }
  [[nodiscard]] bool empty() const { return size_ == 0; }

 private:
  template <class NameOf>
  void rebuild(std::size_t slots, const NameOf& name_of) {
    std::vector<std::uint64_t> old(slots, kEmptySlot);
    old.swap(slots_);
    for (const std::uint64_t slot : old) {
      if (slot == kEmptySlot) continue;
      const auto id = static_cast<std::uint32_t>(slot);
      (void)name_index::insert(slots_, id, hash(name_of(id)), name_of);
    }
  }
  std::vector<std::uint64_t> slots_;
  std::size_t size_ = 0;
};

}  // namespace bondgraph::name_index
