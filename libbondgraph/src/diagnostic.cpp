#include "bondgraph/diagnostic.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>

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

std::string printable(std::string_view text, bool keep_line_breaks) {
  std::string out;
  out.reserve(text.size());
  char buf[8];
  for (std::size_t i = 0; i < text.size(); ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c == '\n' && keep_line_breaks) {
      out += '\n';
    } else if (c < 0x20 || c == 0x7f) {
      switch (c) {
        case '\n': out += "\\n"; break;
        case '\r': out += "\\r"; break;
        case '\t': out += "\\t"; break;
        default: std::snprintf(buf, sizeof buf, "\\x%02x", c); out += buf;
      }
    } else if (c == 0xc2 && i + 1 < text.size() &&
               static_cast<unsigned char>(text[i + 1]) >= 0x80 &&
               static_cast<unsigned char>(text[i + 1]) <= 0x9f) {
      // U+0080..U+009F in UTF-8: CSI (U+009B) and its kin start sequences in some terminals.
      std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned char>(text[++i]));
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out;
}

std::string json_error(std::string_view text, const std::string& file, std::string_view what,
                       std::size_t byte) {
  if (what.substr(0, 16) == "[json.exception.") {
    if (const auto close = what.find("] "); close != std::string_view::npos) {
      what.remove_prefix(close + 2);
    }
  }
  std::size_t at = byte == 0 ? std::string_view::npos : std::min(byte - 1, text.size());
  if (at == std::string_view::npos) {
    // "number overflow parsing '1e400'": the number's first occurrence as a token.
    const auto open = what.find("parsing '");
    const auto close = open == std::string_view::npos ? open : what.find('\'', open + 9);
    if (close != std::string_view::npos && close > open + 9) {
      const std::string_view literal = what.substr(open + 9, close - open - 9);
      for (auto p = text.find(literal); p != std::string_view::npos;
           p = text.find(literal, p + 1)) {
        const auto boundary = [](char c) {
          return std::isalnum(static_cast<unsigned char>(c)) == 0 && c != '.' && c != '-' &&
                 c != '+';
        };
        const bool starts = p == 0 || boundary(text[p - 1]);
        const bool ends = p + literal.size() == text.size() || boundary(text[p + literal.size()]);
        if (starts && ends) {
          at = p;
          break;
        }
      }
    }
  }
  std::string where = file;
  if (at != std::string_view::npos) {
    const std::string_view before = text.substr(0, at);
    const auto line = 1 + std::count(before.begin(), before.end(), '\n');
    const auto last_newline = before.rfind('\n');
    const auto col = at - (last_newline == std::string_view::npos ? 0 : last_newline + 1) + 1;
    where += ":" + std::to_string(line) + ":" + std::to_string(col);
  }
  return where + ": error: invalid JSON: " + std::string(what);
}

std::string json_depth_error(std::string_view text, const std::string& file) {
  std::size_t depth = 0;
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') {
        ++i;  // the escaped character, whatever it is
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) {
        return json_error(text, file,
                          "nested more than " + std::to_string(kMaxJsonDepth) + " levels deep",
                          i + 1);
      }
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return "";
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
