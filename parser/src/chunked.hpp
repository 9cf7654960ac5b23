#pragma once
// The front end's long sequences (statements, declarations): a deque in blocks of 16 kB,
// whatever the size of its element. std::deque's blocks are 512 bytes, which holds a single
// elaborated statement (296 bytes then) or two parameter declarations: a malloc for each, and
// 40 % of the memory wasted, at 10⁶ statements 230 MB.
//
// Every block of every such deque is one allocation of exactly kBlockBytes: the checker takes
// the statements a block at a time and fills its declarations' blocks as it frees theirs, and a
// freed block is the right size for the next, whichever deque asks (with blocks of 93 parameter
// declarations, 16 368 bytes, in the holes of 102 statements, 16 320 bytes, none fitted, and
// 10⁶ parameters took 644 MB at the peak instead of 512).

#include <cstddef>
#include <new>

#include <boost/container/deque.hpp>
#include <boost/container/options.hpp>

namespace bondgraph {

inline constexpr std::size_t kBlockBytes = 16384;

// Allocates any request below kBlockBytes as kBlockBytes.
template <class T>
struct BlockAllocator {
  using value_type = T;
  BlockAllocator() = default;
  // Implicit, as an allocator's rebinding conversion is.
  template <class U>
  BlockAllocator(const BlockAllocator<U>& /*other*/) noexcept {}  // NOLINT
  T* allocate(std::size_t n) {
    if (n > static_cast<std::size_t>(-1) / sizeof(T)) throw std::bad_array_new_length();
    return static_cast<T*>(::operator new(bytes(n)));
  }
  void deallocate(T* p, std::size_t /*n*/) noexcept { ::operator delete(p); }
  static std::size_t bytes(std::size_t n) {
    return n * sizeof(T) < kBlockBytes ? kBlockBytes : n * sizeof(T);
  }
  friend bool operator==(const BlockAllocator& /*a*/, const BlockAllocator& /*b*/) { return true; }
};

template <class T>
class ChunkedDeque
    : public boost::container::deque<
          T, BlockAllocator<T>,
          boost::container::deque_options_t<boost::container::block_bytes<kBlockBytes>>> {
  using Base = boost::container::deque<
      T, BlockAllocator<T>,
      boost::container::deque_options_t<boost::container::block_bytes<kBlockBytes>>>;

 public:
  using Base::Base;
  ChunkedDeque() = default;
  ~ChunkedDeque() = default;
  ChunkedDeque(ChunkedDeque&& other) noexcept = default;
  ChunkedDeque(const ChunkedDeque& other) = default;
  // Boost 1.74's assignments clear the target first, which in a deque that never held a block
  // offsets a null pointer (UBSan: `elaborated::Model flat; flat = elaborate(...)`); a swap
  // does the same without it.
  ChunkedDeque& operator=(ChunkedDeque&& other) noexcept {
    this->swap(other);
    return *this;
  }
  ChunkedDeque& operator=(const ChunkedDeque& other) {
    ChunkedDeque copy(other);
    this->swap(copy);
    return *this;
  }
};

}  // namespace bondgraph
