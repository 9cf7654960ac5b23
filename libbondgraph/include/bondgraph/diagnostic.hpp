#pragma once
/// @file
/// Source locations, diagnostics and the library's error hierarchy.

#include <compare>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace bondgraph {

/// The name of a source file, shared: the locations of one file point at one copy of its name,
/// so copying a location costs no allocation. Reads as the `std::string` it holds.
class SourceFile {
 public:
  SourceFile() = default;
  SourceFile(std::string name);  // NOLINT(google-explicit-constructor): a name is a file
  SourceFile(const char* name)
      : SourceFile(std::string(name)) {}  // NOLINT(google-explicit-constructor)

  [[nodiscard]] const std::string& str() const { return name_ ? *name_ : empty_name(); }
  operator const std::string&() const { return str(); }  // NOLINT(google-explicit-constructor)
  [[nodiscard]] bool empty() const { return str().empty(); }

  friend bool operator==(const SourceFile& a, const SourceFile& b) {
    return a.name_ == b.name_ || a.str() == b.str();
  }
  friend bool operator==(const SourceFile& a, std::string_view b) { return a.str() == b; }
  friend std::strong_ordering operator<=>(const SourceFile& a, const SourceFile& b) {
    return a.str() <=> b.str();
  }

 private:
  static const std::string& empty_name();
  std::shared_ptr<const std::string> name_;  // null for no name
};

struct Instantiation;

/// Where a model element came from. A default-constructed location means "built in code".
struct SourceLocation {
  SourceLocation() = default;
  SourceLocation(SourceFile file_, std::uint32_t line_ = 0, std::uint32_t column_ = 0,
                 std::shared_ptr<const Instantiation> context_ = {})
      : file(std::move(file_)), line(line_), column(column_), context(std::move(context_)) {}

  SourceFile file;           ///< path as the user gave it; empty when built in code
  std::uint32_t line = 0;    ///< 1-based; 0 when unknown
  std::uint32_t column = 0;  ///< 1-based; 0 when unknown
  /// Inside a submodel's body or a loop: the instance or iteration the statement was made for
  /// (the body's own line is `line`); null at the top level of a file.
  std::shared_ptr<const Instantiation> context;

  [[nodiscard]] bool known() const { return line != 0; }
  /// "file:line:col", "file", or "" when nothing is known.
  [[nodiscard]] std::string to_string() const;
};

/// An instance of a submodel or an iteration of a loop, as diagnostics inside it name it: the
/// stack of these (innermost first) follows a diagnostic as notes.
struct Instantiation {
  std::string description;  ///< "in instance 'front' of submodel 'corner'", "in iteration n = 2"
  SourceLocation location;  ///< the `instance` or `for` statement, with the context around it
};

enum class Severity : std::uint8_t { kNote, kWarning, kError };

/// One message about a model, in the format of a compiler's diagnostic.
struct Diagnostic {
  Severity severity = Severity::kError;
  std::string message;            ///< one line, no trailing period, no location
  SourceLocation location;        ///< of the element or bond concerned
  std::vector<Diagnostic> notes;  ///< follow-up notes ("note: first declared here")

  /// "file:line:col: error: message", followed by the notes on their own lines (the location's
  /// instantiation stack first). The source line and caret are added by whoever holds the source
  /// text (the parser's renderer).
  [[nodiscard]] std::string to_string() const;

  /// The notes that name the instances and iterations `location` lies in, innermost first.
  [[nodiscard]] static std::vector<Diagnostic> context_notes(const SourceLocation& location);
};

[[nodiscard]] const char* to_string(Severity severity);

/// `text` safe to print on a terminal: control characters (C0, DEL and the C1 range, which
/// terminals read as escape sequences) written as C escapes ("\n", "\x1b", "\u009b"); with
/// `keep_line_breaks`, '\n' is kept as a line break. Other bytes, UTF-8 included, are unchanged.
[[nodiscard]] std::string printable(std::string_view text, bool keep_line_breaks = false);

/// The message for JSON text that could not be read, located as a compiler would:
/// "file:line:col: error: invalid JSON: <what>". `what` is the JSON library's message (its
/// "[json.exception...]" tag is dropped); `byte` is the 1-based count of the byte where the reader
/// stopped, or 0 when it does not say, as for a number out of range, whose literal quoted in `what`
/// is then looked up in `text`. Without either, the message names the file alone.
[[nodiscard]] std::string json_error(std::string_view text, const std::string& file,
                                     std::string_view what, std::size_t byte);

/// JSON input (beam specs, studies, sweeps, checkpoints) nests at most this deep: the readers,
/// and the messages that quote a value, recurse over it.
inline constexpr std::size_t kMaxJsonDepth = 100;
/// json_error's message at the first '[' or '{' that opens a level past kMaxJsonDepth, or ""
/// when the text nests no deeper. Strings are skipped; the text need not be valid JSON
/// otherwise (its parser says what else is wrong). Call it before parsing.
[[nodiscard]] std::string json_depth_error(std::string_view text, const std::string& file);

/// Base of everything the library throws for bad input. Internal invariants are asserts, not this.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A model that cannot be built: carries every error found, not just the first.
class ModelError : public Error {
 public:
  explicit ModelError(std::vector<Diagnostic> diagnostics);
  [[nodiscard]] const std::vector<Diagnostic>& diagnostics() const { return diagnostics_; }

 private:
  std::vector<Diagnostic> diagnostics_;
};

/// An expression that cannot be evaluated (unknown symbol, wrong number of arguments).
class EvaluationError : public Error {
 public:
  using Error::Error;
};

}  // namespace bondgraph
