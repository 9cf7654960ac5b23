#include <algorithm>
#include <map>

#include "bondgraph/parser.hpp"

namespace bondgraph {

void SourceManager::add(std::string path, std::string text) {
  files_[std::move(path)] = std::move(text);
}

std::vector<std::string> SourceManager::paths() const {
  std::vector<std::string> out;
  out.reserve(files_.size());
  for (const auto& [path, text] : files_) out.push_back(path);
  return out;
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

namespace {

// Bytes of the UTF-8 character that starts at line[i]: 1 for ASCII and for a malformed byte.
std::size_t char_length(std::string_view line, std::size_t i) {
  const auto c = static_cast<unsigned char>(line[i]);
  const std::size_t n = c >= 0xf0 && c <= 0xf7 ? 4 : c >= 0xe0 ? 3 : c >= 0xc0 ? 2 : 1;
  if (c >= 0xf8 || i + n > line.size()) return 1;
  for (std::size_t k = 1; k < n; ++k) {
    if ((static_cast<unsigned char>(line[i + k]) & 0xc0) != 0x80) return 1;
  }
  return n;
}

bool continuation(char c) {
  return (static_cast<unsigned char>(c) & 0xc0) == 0x80;
}

// Lines longer than this are shown as a window of kContextBytes either side of the column.
constexpr std::size_t kLongLine = 200;
constexpr std::size_t kContextBytes = 80;

}  // namespace

std::string SourceManager::render_one(const Diagnostic& d) const {
  std::string out = d.location.to_string();
  if (!out.empty()) out += ": ";
  out += to_string(d.severity);
  out += ": " + d.message;
  out = printable(out, /*keep_line_breaks=*/true) + "\n";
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
  std::string_view line(t.data() + begin, end - begin);
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  const std::size_t column = std::min<std::size_t>(d.location.column - 1, line.size());
  // The line as a terminal can show it: control characters escaped (tabs kept, so that the
  // caret lines up), a long line cut around the column at character boundaries.
  std::size_t from = 0;
  std::size_t to = line.size();
  if (line.size() > kLongLine) {
    from = column > kContextBytes ? column - kContextBytes : 0;
    to = std::min(line.size(), column + kContextBytes);
    while (from > 0 && continuation(line[from])) --from;
    while (to < line.size() && continuation(line[to])) ++to;
  }
  std::string shown = from > 0 ? "..." : "";
  std::string under(shown.size(), ' ');
  for (std::size_t i = from; i < to;) {
    const std::size_t n = line[i] == '\t' ? 1 : char_length(line, i);
    const std::string piece = line[i] == '\t' ? "\t" : printable(line.substr(i, n));
    shown += piece;
    if (i < column) {
      // One column per character: a tab as a tab, an escape by its length.
      if (piece == "\t") {
        under += '\t';
      } else {
        under.append(n > 1 && piece.size() == n ? 1 : piece.size(), ' ');
      }
    }
    i += n;
  }
  if (to < line.size()) shown += "...";
  out += "  " + shown + "\n  " + under + "^\n";
  return out;
}

std::string SourceManager::render(const std::vector<Diagnostic>& ds) const {
  std::string out;
  for (const Diagnostic& d : ds) out += render(d);
  return out;
}

}  // namespace bondgraph
