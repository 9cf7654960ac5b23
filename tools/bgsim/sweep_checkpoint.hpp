#pragma once
// The checkpoint of `bgsim sweep -o DIR`: DIR.checkpoint, beside the folder (which appears only
// whole, at the end), one line a finished case, flushed as each finishes, so that a sweep that is
// interrupted, killed or crashes can be resumed with --resume and run only the cases it lacks.
// Its first line holds the sweep's identity, a hash of the texts of every file the sweep reads
// (the sweep file, the model or spec, the model's includes and tables): a checkpoint of another
// sweep, or of this one since one of them was edited, is refused, naming it (docs/sweeps.md).

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "bondgraph/sweep.hpp"

namespace bgsim {

/// The sweep's identity: 16 hex digits of a 64-bit FNV-1a hash of the texts of every file it
/// reads — the sweep file, the model (or the spec), and the files the model reads (includes,
/// imports, tables) — in that order, and each file's own hash, to name the one that changed.
struct SweepIdentity {
  std::string hash;
  std::vector<std::pair<std::string, std::string>> files;  ///< name, its own hash
};
/// `files`: name and text, the sweep file first. The identity of a sweep file and a model
/// that reads nothing else is the one earlier versions wrote.
[[nodiscard]] SweepIdentity sweep_identity(
    const std::vector<std::pair<std::string, std::string>>& files);

/// The finished cases of a checkpoint of the sweep whose identity is `identity` and plan `plan`,
/// with `columns` result columns, read a line at a time and checked (every line), holding only
/// where each finished case's line is (8 bytes a case of the plan): the rows are read again,
/// one at a time, by row(), as the table is written in case order. A last line cut short (the
/// process ended while writing it) is left out, and complete_bytes() is the length of the lines
/// read, which a resumed run keeps. Throws bondgraph::Error naming the file for a checkpoint of
/// another sweep (its identity, naming the files that changed, case or column count differ) or
/// a line that does not read.
class CheckpointRows {
 public:
  CheckpointRows(std::filesystem::path path, const SweepIdentity& identity,
                 const bondgraph::SweepPlan& plan, std::size_t columns);
  ~CheckpointRows();
  CheckpointRows(const CheckpointRows&) = delete;
  CheckpointRows& operator=(const CheckpointRows&) = delete;
  [[nodiscard]] std::uintmax_t complete_bytes() const { return complete_bytes_; }
  [[nodiscard]] std::size_t count() const { return count_; }
  [[nodiscard]] bool has(std::size_t index) const;
  /// The row of a finished case, read again from the file. Throws bondgraph::Error when the
  /// line no longer reads (the file changed under the run).
  [[nodiscard]] bondgraph::SweepRow row(std::size_t index) const;

 private:
  std::filesystem::path path_;
  const bondgraph::SweepPlan& plan_;
  std::size_t columns_;
  std::vector<std::uint64_t> offset_;  // per case: its line's first byte, or kNone
  std::size_t count_ = 0;
  std::uintmax_t complete_bytes_ = 0;
  mutable std::FILE* file_ = nullptr;                   // for row(), opened by its first call
  mutable std::uint64_t position_ = ~std::uint64_t{0};  // file_'s position after its last line
  mutable char* line_ = nullptr;                        // getline's buffer
  mutable std::size_t capacity_ = 0;
};

/// Writes a checkpoint: a new one (the header first), or one read by read_checkpoint continued
/// after its `complete_bytes`. Each row is one line, flushed. A write that fails is remembered
/// (ok()), not thrown: the sweep goes on without a checkpoint rather than stop.
class CheckpointWriter {
 public:
  /// `resume_at`: 0 for a new checkpoint, else the bytes of the one to continue.
  CheckpointWriter(std::filesystem::path path, const SweepIdentity& identity,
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

/// Removes the folders `TARGET.tmpPID` beside `target` that a process killed before it could
/// clean up left (bgsim sweep and bgsim study build their folder there): those whose PID is not
/// a running process, never one of a live process nor this one's. Says so on stderr, a line a
/// folder.
void remove_stale_temporaries(const std::filesystem::path& target);

}  // namespace bgsim
