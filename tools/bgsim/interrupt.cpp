#include "interrupt.hpp"

#include <pthread.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <mutex>
#include <set>
#include <string>
#include <system_error>
#include <thread>

namespace bgsim {

namespace {

std::atomic<int> received{0};
std::atomic<int> scopes{0};
std::mutex temporaries_mutex;
std::set<std::filesystem::path>& temporaries() {
  static std::set<std::filesystem::path> paths;  // NOLINT: process-wide by nature
  return paths;
}

std::string& interrupt_note() {
  static std::string note;  // NOLINT: process-wide by nature
  return note;
}

[[noreturn]] void remove_temporaries_and_exit(int signal) {
  {
    const std::lock_guard<std::mutex> lock(temporaries_mutex);
    for (const std::filesystem::path& p : temporaries()) {
      std::error_code ignored;
      std::filesystem::remove_all(p, ignored);
    }
  }
  const char* name = signal == SIGINT ? "SIGINT" : "SIGTERM";
  std::string kept;
  {
    const std::lock_guard<std::mutex> lock(temporaries_mutex);
    kept = interrupt_note();
  }
  std::fprintf(stderr, "bgsim: interrupted by %s: temporary files removed, %s\n", name,
               kept.empty() ? "nothing written" : kept.c_str());
  std::fflush(stderr);
  ::_exit(interrupted_exit_code(signal));
}

void wait_for_signals(sigset_t set) {
  for (;;) {
    int signal = 0;
    if (::sigwait(&set, &signal) != 0) continue;
    const int before = received.exchange(signal);
    // A first signal inside a scope: the run stops at its next output time and writes what it
    // has. A second one, or one outside any scope: now.
    if (before != 0 || scopes.load() == 0) remove_temporaries_and_exit(signal);
  }
}

}  // namespace

void handle_interrupts() {
  static std::once_flag once;
  std::call_once(once, [] {
    sigset_t set;
    sigemptyset(&set);
    for (const int signal : {SIGINT, SIGTERM}) {
      // A signal the parent chose to ignore (a shell's background job and SIGINT) stays ignored.
      struct sigaction current {};
      if (::sigaction(signal, nullptr, &current) == 0 && current.sa_handler == SIG_IGN) continue;
      sigaddset(&set, signal);
    }
    if (::pthread_sigmask(SIG_BLOCK, &set, nullptr) != 0) return;  // default handling stays
    std::thread(wait_for_signals, set).detach();
  });
}

int interrupted() { return received.load(); }

int interrupted_exit_code(int signal) { return 128 + signal; }

InterruptScope::InterruptScope() { ++scopes; }
InterruptScope::~InterruptScope() { --scopes; }

void register_temporary(const std::filesystem::path& path) {
  const std::lock_guard<std::mutex> lock(temporaries_mutex);
  temporaries().insert(path);
}

void set_interrupt_note(const std::string& note) {
  const std::lock_guard<std::mutex> lock(temporaries_mutex);
  interrupt_note() = note;
}

void unregister_temporary(const std::filesystem::path& path) {
  const std::lock_guard<std::mutex> lock(temporaries_mutex);
  temporaries().erase(path);
}

}  // namespace bgsim
