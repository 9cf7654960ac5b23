#include <algorithm>
#include <map>

#include "bondgraph/parser.hpp"

namespace bondgraph {

void SourceManager::add(std::string path, std::string text) {
  files_[std::move(path)] = std::move(text);
}

const std::string* SourceManager::text(const std::string& path) const {
  auto it = files_.find(path);
  return it == files_.end() ? nullptr : &it->second;
}

std::string SourceManager::render(const Diagnostic& d) const {
  std::string out = render_one(d);
  // Inside an instance or a loop: where it was made, innermost first.
  for (const Diagnostic& n : Diagnostic::context_notes(d.location)) out += render_one(n);
  for (const Diagnostic& n : d.notes) out += render_note(n);
  return out;
}

std::string SourceManager::render_note(const Diagnostic& d) const {
  std::string out = render_one(d);
  for (const Diagnostic& n : d.notes) out += render_note(n);
  return out;
}

std::string SourceManager::render_one(const Diagnostic& d) const {
  std::string out = d.location.to_string();
  if (!out.empty()) out += ": ";
  out += to_string(d.severity);
  out += ": " + d.message + "\n";
  const auto file = files_.find(d.location.file);
  if (!d.location.known() || file == files_.end()) return out;
  const std::string& t = file->second;
  std::size_t begin = 0;
  for (std::uint32_t line = 1; line < d.location.line && begin != std::string::npos; ++line) {
    begin = t.find('\n', begin);
    if (begin != std::string::npos) ++begin;
  }
  if (begin == std::string::npos || begin > t.size()) return out;
  const std::size_t end = std::min(t.find('\n', begin), t.size());
  std::string line = t.substr(begin, end - begin);
  if (!line.empty() && line.back() == '\r') line.pop_back();
  out += "  " + line + "\n  ";
  // Keep tabs so the caret lines up under the column in a terminal.
  for (std::uint32_t c = 1; c < d.location.column && c - 1 < line.size(); ++c) {
    out += line[c - 1] == '\t' ? '\t' : ' ';
  }
  out += "^\n";
  return out;
}

std::string SourceManager::render(const std::vector<Diagnostic>& ds) const {
  std::string out;
  for (const Diagnostic& d : ds) out += render(d);
  return out;
}

}  // namespace bondgraph
