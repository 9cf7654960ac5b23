#pragma once
// Shared pieces of the bgsim commands: options, atomic output, loading and deriving a model.

#include <cstdio>
#include <filesystem>
#include <functional>
#include <iosfwd>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/model_simulation.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"

namespace bgsim {

/// A bad command line: printed with the usage, exit code 2.
struct UsageError {
  std::string message;
};

struct Options {
  std::vector<std::string> positional;
  std::vector<std::pair<std::string, std::string>> simulation;  // --t-end, --dt, ... in order
  bool stats = false;
  bool summary = false;
  std::string format = "text";
  std::optional<std::string> file;
  bondgraph::ParseOptions parse;
};

/// The options of check, equations, draw and demo: MODEL, --format, -o and the model options.
/// UsageError for a bad command line (cli.cpp).
Options parse_options(std::string_view command, const std::vector<std::string>& args);

/// A command line as the command's declarations (cli.cpp) read it: the operands, every value
/// in the order given, the flags, and --set NAME=VALUE, --input NAME=EXPRESSION and
/// --limit NAME=N (the model's ParseLimits, docs/limits.md) already applied to `parse`.
struct Arguments {
  std::vector<std::string> positional;
  std::vector<std::pair<std::string, std::string>> values;  // in order
  std::vector<std::string> flags;
  bondgraph::ParseOptions parse;
  std::vector<std::string> declared;  // the command's options, by long name without "--"
  std::vector<std::pair<std::string, std::string>> defaults;  // declared; value() falls back
  [[nodiscard]] bool declares(const std::string& name) const;
  /// The last value given, else the declared default, else nothing. Reading an option the
  /// command does not declare is a programming error (std::logic_error), so that the
  /// declarations, and with them the help, cannot miss an option that a command reads.
  [[nodiscard]] std::optional<std::string> value(const std::string& name) const;
  [[nodiscard]] bool flag(const std::string& name) const;
  /// The value as a number, with an optional unit suffix ("100km/h", "2 [m]"); UsageError if bad.
  [[nodiscard]] std::optional<double> number(const std::string& name) const;
};
/// Parses `args` (what follows the command's name) by the declarations of `command`. Throws
/// UsageError for an unknown option (naming a close known one), a missing value, a bad --set,
/// --input or --limit; a command that reads no model refuses --set, --input and --limit by name.
Arguments parse_command_line(std::string_view command, const std::vector<std::string>& args);
/// The commands, in the order of the help.
std::vector<std::string> command_names();
/// The overview (`name` empty) or a command's help, made from the declarations; "" for a name
/// that is no command.
std::string help_text(std::string_view name);
/// `bgsim help [COMMAND] [--all|--commands|--options]`.
int help_command(const std::vector<std::string>& args);

/// A number with an optional unit ("100", "100km/h", "2.5 [m]") or an expression of them
/// ("2 * 60 [s]") in SI; UsageError naming `what` when it cannot be read, Error (exit 1) when it
/// reads but is not finite ("0/0"), as the same value in a model file.
double parse_quantity(const std::string& text, const std::string& what);
/// The same with the dimension of the unit written, if any ("2 [cm]": length), so that a value
/// for a quantity of known dimension can be checked as the model file checks it.
struct Quantity {
  double value = 0.0;
  std::optional<bondgraph::Dimension> unit;
};
Quantity read_quantity(const std::string& text, const std::string& what);
/// Splits "a,b,c".
std::vector<std::string> split_list(const std::string& text);

/// A file written through a temporary beside it (`<path>.tmp<pid>`) and renamed into place by
/// commit(), so that a failure never leaves half a file where a good one was expected: destroyed
/// without a commit (an exception, a failed write), it removes the temporary. A symbolic link
/// is written through (its target gets the text, the link stays a link), and a file that exists
/// keeps its permissions. A device, a FIFO or a socket that exists (`-o /dev/null`, a named
/// pipe) is written straight, without a temporary: a rename would replace it with a file.
class AtomicFile {
 public:
  explicit AtomicFile(const std::filesystem::path& path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  /// Whether the temporary is open and every write so far succeeded.
  [[nodiscard]] bool ok() const { return file_ != nullptr && !failed_; }
  /// The temporary's stream (nullptr when it could not be created); buffered by stdio.
  [[nodiscard]] std::FILE* stream() const { return file_; }
  void write(std::string_view text);
  /// Flushes, closes and renames into place; false (and the temporary removed) on any failure.
  [[nodiscard]] bool commit();

 private:
  std::filesystem::path path_, tmp_;
  std::FILE* file_ = nullptr;
  bool failed_ = false;
  bool existed_ = false;
  bool direct_ = false;  // written straight to path_ (tmp_ == path_), not renamed
  std::filesystem::perms permissions_{};
};

/// Writes `text` to `path` through a temporary file in the same folder and a rename.
bool write_atomically(const std::filesystem::path& path, const std::string& text);
/// `text` to stdout, or atomically to `file`; 4 when the file cannot be written.
int emit(const std::string& text, const std::optional<std::string>& file);
/// What `write(out)` writes (it returns false on a failure of its own), streamed to stdout, or
/// atomically to `file`; 4 when the file cannot be written. Nothing is held in memory whole.
int emit_stream(const std::function<bool(std::ostream&)>& write,
                const std::optional<std::string>& file);

/// Writes x at `first` with std::to_chars and returns the end: the shortest text that reads
/// back as exactly x when `precision` is 0, otherwise as printf's %.<precision>g would (same
/// digits and form). "nan", "inf", "-inf" for the non-finite. Needs 32 characters at most.
char* write_number(char* first, char* last, double x, int precision);
/// The `--precision N` option: 0 (shortest round-trip) when absent, else 1 to 17.
int precision_option(const Arguments& a);

/// All of stdin, read once (later calls return the same text); a ModelError past max_bytes.
const std::string& standard_input(std::uintmax_t max_bytes);
/// load_model(path), or for `-` the model on stdin (read once, named "<stdin>", includes relative
/// to the working folder, at most options.limits.max_file_bytes).
bondgraph::Model load_model_argument(const std::string& path, bondgraph::SourceManager& sources,
                                     const bondgraph::ParseOptions& options);
/// Loads o.positional[0] (`-`: stdin); on errors prints them with their source lines and returns
/// nothing.
std::optional<bondgraph::Model> load(const Options& o, bondgraph::SourceManager& sources);
/// Causality with its diagnostics printed; nothing when it has conflicts.
std::optional<bondgraph::CausalityResult> causality(const bondgraph::BondGraph& g,
                                                    const bondgraph::SourceManager& sources);

/// A model file taken as far as its state equations, diagnostics printed on the way.
struct Derived {
  bondgraph::Model model;
  bondgraph::EquationSystem system;
  bondgraph::SourceManager sources;  // the model's text, for diagnostics found later
};
/// Loads o.positional[0] and derives it; nothing (diagnostics printed) on model errors.
std::optional<Derived> derive(const Options& o);

/// `--speed V` ([m/s], or with a unit: "80km/h"): sets the speed of every ISO 8608 road of the
/// model at `path` by appending `--set` overrides to `parse` for the parameters their `speed =`
/// names, so that the delays written with those parameters follow, whatever the model calls
/// them. Reads the model once to find them (its errors are left to the real load). Throws
/// UsageError when the value is not a positive speed or a --set already sets that parameter;
/// prints a located error and returns false when the model has no road, or a road takes its
/// speed from anything but one parameter (its delays could not be known to follow).
bool apply_speed_option(const std::string& path, const std::string& value,
                        bondgraph::ParseOptions& parse);

// The library's (bondgraph/simulation.hpp, bondgraph/model_simulation.hpp), under the names the
// commands use.
using bondgraph::choose_exact_run;
using bondgraph::ExactRun;
using bondgraph::solver_from_name;

// Commands in their own files.
int simulate_command(const std::vector<std::string>& args);  // simulate_command.cpp
int beam_command(const std::vector<std::string>& args);      // beam_command.cpp
int modes_command(const std::vector<std::string>& args);     // linear_commands.cpp
int response_command(const std::vector<std::string>& args);  // linear_commands.cpp
int rms_command(const std::vector<std::string>& args);       // linear_commands.cpp
int study_command(const std::vector<std::string>& args);     // study.cpp
int sweep_command(const std::vector<std::string>& args);     // sweep_command.cpp
int fmt_command(const std::vector<std::string>& args);       // fmt_command.cpp

}  // namespace bgsim
