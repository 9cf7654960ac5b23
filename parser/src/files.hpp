#pragma once
// Reading a file the front end is given or a model names (the model itself, an include, a
// table), with one set of checks: what it is, how large, how it reads.

#include <cstdint>
#include <filesystem>
#include <string>

namespace bondgraph::detail {

struct FileText {
  std::string text;
  /// Empty when read; else why not: "no such file", "it is a directory", "not a regular file (a
  /// device, a FIFO or a socket)", "larger than …", "it cannot be opened", "a read error".
  std::string refusal;
  bool too_large = false;  ///< the refusal is the size bound
};

/// The whole of `path`, read only when it is a regular file (a device such as /dev/zero would
/// never end, a FIFO may never come), in pieces up to `max_bytes` (some files, in /proc, claim a
/// size of zero and never end).
[[nodiscard]] FileText read_bounded(const std::filesystem::path& path, std::uintmax_t max_bytes);

}  // namespace bondgraph::detail
