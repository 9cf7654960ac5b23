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

namespace {
// A diagnostic and its notes; the instantiation stack of the diagnostic itself only (a note's
// place is shown, not how it was made).
std::string render(const Diagnostic& d, bool with_context) {
  std::string out = d.location.to_string();
  if (!out.empty()) out += ": ";
  out += to_string(d.severity);
  out += ": ";
  out += d.message;
  if (with_context) {
    for (const Diagnostic& note : Diagnostic::context_notes(d.location)) {
      out += '\n';
      out += render(note, false);
    }
  }
  for (const Diagnostic& note : d.notes) {
    out += '\n';
    out += render(note, false);
  }
  return out;
}
}  // namespace

std::string Diagnostic::to_string() const { return render(*this, true); }

std::vector<Diagnostic> Diagnostic::context_notes(const SourceLocation& location) {
  std::vector<Diagnostic> out;
  // Bounded: instances nest at most 16 deep and loops 16, so a chain is short; the bound only
  // guards against a cycle that cannot be built through the public API anyway.
  const Instantiation* c = location.context.get();
  for (int depth = 0; c != nullptr && depth < 64; ++depth) {
    SourceLocation at = c->location;
    at.context.reset();
    out.push_back({Severity::kNote, c->description, std::move(at), {}});
    c = c->location.context.get();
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
