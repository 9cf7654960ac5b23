#pragma once
// The checkpoint of `bgsim sweep -o DIR`: DIR.checkpoint, beside the folder (which appears only
// whole, at the end), one line a finished case, flushed as each finishes, so that a sweep that is
// interrupted, killed or crashes can be resumed with --resume and run only the cases it lacks.
// Its first line holds the sweep's identity, a hash of the sweep file's text and the model's: a
// checkpoint of another sweep, or of this one since edited, is refused (docs/sweeps.md).

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "bondgraph/sweep.hpp"

namespace bgsim {

/// The sweep's identity: 16 hex digits of a 64-bit FNV-1a hash of the sweep file's text and the
/// model's.
[[nodiscard]] std::string sweep_identity(const std::string& sweep_text,
                                         const std::string& model_text);

/// The rows of a checkpoint of the sweep whose identity is `identity` and plan `plan`, with
/// `columns` result columns, in case order. A last line cut short (the process ended while
/// writing it) is left out, and `complete_bytes` is set to the length of the lines read, which
/// a resumed run keeps. Throws bondgraph::Error naming the file for a checkpoint of another
/// sweep (its identity, case or column count differ) or a line that does not read.
[[nodiscard]] std::vector<bondgraph::SweepRow> read_checkpoint(const std::filesystem::path& path,
                                                               const std::string& identity,
                                                               const bondgraph::SweepPlan& plan,
                                                               std::size_t columns,
                                                               std::uintmax_t& complete_bytes);

/// Writes a checkpoint: a new one (the header first), or one read by read_checkpoint continued
/// after its `complete_bytes`. Each row is one line, flushed. A write that fails is remembered
/// (ok()), not thrown: the sweep goes on without a checkpoint rather than stop.
class CheckpointWriter {
 public:
  /// `resume_at`: 0 for a new checkpoint, else the bytes of the one to continue.
  CheckpointWriter(std::filesystem::path path, const std::string& identity,
                   const bondgraph::SweepPlan& plan, std::size_t columns, std::uintmax_t resume_at);
  ~CheckpointWriter();
  CheckpointWriter(const CheckpointWriter&) = delete;
  CheckpointWriter& operator=(const CheckpointWriter&) = delete;
  void add(const bondgraph::SweepRow& row);
  [[nodiscard]] bool ok() const { return file_ != nullptr && !failed_; }
  /// Closes and deletes the file: the sweep's results are in place.
  void remove();

 private:
  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
  bool failed_ = false;
};

}  // namespace bgsim
