#pragma once
/// @file
/// SIGINT and SIGTERM (Ctrl-C, `kill`): temporaries removed, results so far kept, exit 130/143.
///
/// A thread of its own waits for the two signals (they are blocked in every other thread), so
/// that what it does on one is ordinary code, not a signal handler's few safe calls:
/// - inside an InterruptScope (a run that can stop at its next output time and write what it
///   has) it only records the signal; the run asks interrupted() and stops;
/// - anywhere else, or on a second signal, it removes every registered temporary file or folder
///   and ends the process with 128 + the signal's number.

#include <filesystem>
#include <string>
#include <utility>

namespace bgsim {

/// Starts the waiting thread. Call first in main(), before any other thread exists (threads
/// inherit the blocked signals). Idempotent.
void handle_interrupts();

/// The signal received (SIGINT or SIGTERM), 0 when none has come.
[[nodiscard]] int interrupted();

/// The exit code of a process ended by `signal`: 128 + its number (130 for SIGINT, 143 for
/// SIGTERM).
[[nodiscard]] int interrupted_exit_code(int signal);

/// While one exists, a first signal only sets interrupted().
class InterruptScope {
 public:
  InterruptScope();
  ~InterruptScope();
  InterruptScope(const InterruptScope&) = delete;
  InterruptScope& operator=(const InterruptScope&) = delete;
};

/// A temporary file or folder that an interrupt removes (a folder with what it holds). One that
/// was renamed into place before the interrupt is gone from its temporary name: removing that
/// name does nothing, so a commit renames first and unregisters after.
void register_temporary(const std::filesystem::path& path);
void unregister_temporary(const std::filesystem::path& path);

/// What an interrupt leaves on purpose, said in its message instead of "nothing written" (a
/// sweep's checkpoint: "the checkpoint 'X' is kept: --resume continues the sweep"); "" for none.
void set_interrupt_note(const std::string& note);

/// Registers `path` for its lifetime.
class Temporary {
 public:
  explicit Temporary(std::filesystem::path path) : path_(std::move(path)) {
    register_temporary(path_);
  }
  ~Temporary() { unregister_temporary(path_); }
  Temporary(const Temporary&) = delete;
  Temporary& operator=(const Temporary&) = delete;

 private:
  std::filesystem::path path_;
};

}  // namespace bgsim
