#pragma once
/// @file
/// Source locations, diagnostics and the library's error hierarchy.

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace bondgraph {

/// Where a model element came from. A default-constructed location means "built in code".
struct SourceLocation {
  std::string file;          ///< path as the user gave it; empty when built in code
  std::uint32_t line = 0;    ///< 1-based; 0 when unknown
  std::uint32_t column = 0;  ///< 1-based; 0 when unknown

  [[nodiscard]] bool known() const { return line != 0; }
  /// "file:line:col", "file", or "" when nothing is known.
  [[nodiscard]] std::string to_string() const;
};

enum class Severity : std::uint8_t { kNote, kWarning, kError };

/// One message about a model, in the format of a compiler's diagnostic.
struct Diagnostic {
  Severity severity = Severity::kError;
  std::string message;            ///< one line, no trailing period, no location
  SourceLocation location;        ///< of the element or bond concerned
  std::vector<Diagnostic> notes;  ///< follow-up notes ("note: first declared here")

  /// "file:line:col: error: message", followed by the notes on their own lines. The source line
  /// and caret are added by whoever holds the source text (the parser's renderer).
  [[nodiscard]] std::string to_string() const;
};

[[nodiscard]] const char* to_string(Severity severity);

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
