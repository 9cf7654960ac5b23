#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

SourceFile::SourceFile(std::string name)
    : name_(name.empty() ? nullptr : std::make_shared<const std::string>(std::move(name))) {}

const std::string& SourceFile::empty_name() {
  static const std::string kEmpty;
  return kEmpty;
}

std::string SourceLocation::to_string() const {
  if (file.empty() && line == 0) return {};
  std::string out = file.empty() ? "<input>" : file.str();
  if (line != 0) {
    out += ':' + std::to_string(line);
    if (column != 0) out += ':' + std::to_string(column);
  }
  return out;
}

const char* to_string(Severity severity) {
  switch (severity) {
    case Severity::kNote: return "note";
    case Severity::kWarning: return "warning";
    case Severity::kError: return "error";
  }
  return "error";
}

std::string Diagnostic::to_string() const {
  std::string out = location.to_string();
  if (!out.empty()) out += ": ";
  out += bondgraph::to_string(severity);
  out += ": ";
  out += message;
  for (const Diagnostic& note : notes) {
    out += '\n';
    out += note.to_string();
  }
  return out;
}

namespace {
std::string join(const std::vector<Diagnostic>& diagnostics) {
  std::string out;
  for (const Diagnostic& d : diagnostics) {
    if (!out.empty()) out += '\n';
    out += d.to_string();
  }
  return out.empty() ? std::string("invalid model") : out;
}
}  // namespace

ModelError::ModelError(std::vector<Diagnostic> diagnostics)
    : Error(join(diagnostics)), diagnostics_(std::move(diagnostics)) {}

}  // namespace bondgraph
