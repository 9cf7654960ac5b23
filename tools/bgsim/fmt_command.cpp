// bgsim fmt: .bg files rewritten in their canonical form (bondgraph/format.hpp).

#include <algorithm>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bondgraph/format.hpp"
#include "bondgraph/parser.hpp"
#include "common.hpp"

namespace bgsim {

namespace {

std::vector<std::string_view> lines_of(std::string_view text) {
  std::vector<std::string_view> lines;
  std::size_t begin = 0;
  while (begin < text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string_view::npos) end = text.size();
    lines.push_back(text.substr(begin, end - begin));
    begin = end + 1;
  }
  return lines;
}

// A line as a terminal cannot show it otherwise: tabs and carriage returns spelled out.
std::string visible(std::string_view line) {
  std::string out;
  for (const char c : line) {
    if (c == '\t') {
      out += "\\t";
    } else if (c == '\r') {
      out += "\\r";
    } else {
      out += c;
    }
  }
  return out;
}

// The first line where `before` and `after` differ, unified-diff style: "@@ line N @@", then the
// line as it is ("-") and as it would be ("+"). Lines that differ only in trailing blanks end in
// '$' to show where they end.
std::string first_difference(std::string_view before, std::string_view after) {
  const auto a = lines_of(before);
  const auto b = lines_of(after);
  std::size_t i = 0;
  while (i < a.size() && i < b.size() && a[i] == b[i]) ++i;
  std::string old_line = i < a.size() ? visible(a[i]) : "";
  std::string new_line = i < b.size() ? visible(b[i]) : "";
  if (old_line == new_line) {
    old_line += "$";
    new_line += "$";
  }
  std::string out = "  @@ line " + std::to_string(i + 1) + " @@\n";
  if (i < a.size()) out += "  -" + old_line + "\n";
  if (i < b.size()) out += "  +" + new_line + "\n";
  if (i >= a.size() && i >= b.size()) out += "  (the line ending of the last line)\n";
  return out;
}

}  // namespace

int fmt_command(const std::vector<std::string>& args) {
  const Arguments a = parse_command_line("fmt", args);
  if (a.positional.empty()) throw UsageError{"fmt: expected one or more .bg files"};
  const auto out = a.value("output-file");
  const bool check = a.flag("check");
  if (out && a.positional.size() != 1)
    throw UsageError{"fmt: -o takes the canonical form of one file; give exactly one FILE"};
  if (out && check) throw UsageError{"fmt: --check writes nothing; drop -o"};
  int rc = 0;
  std::vector<std::string> changed;
  for (const std::string& file : a.positional) {
    std::string text;
    const bool from_stdin = file == "-";  // `fmt -`: stdin to stdout, as a filter
    try {
      text = from_stdin ? standard_input(bondgraph::ParseLimits{}.max_file_bytes)
                        : bondgraph::read_input_file(file, bondgraph::ParseLimits{}.max_file_bytes,
                                                     "model");
    } catch (const bondgraph::ModelError& e) {
      std::cerr << "bgsim: error: " << e.diagnostics().front().message << "\n";
      rc = std::max(rc, 1);
      continue;
    }
    bondgraph::SourceManager sources;
    std::string canonical;
    try {
      canonical = bondgraph::format_model(text, from_stdin ? "<stdin>" : file, sources);
    } catch (const bondgraph::ModelError& e) {
      std::cerr << sources.render(e.diagnostics());
      rc = std::max(rc, 1);
      continue;
    } catch (const bondgraph::Error& e) {
      std::cerr << "bgsim: error: " << bondgraph::printable(e.what(), true) << "\n";
      rc = std::max(rc, 1);
      continue;
    }
    if (out || (from_stdin && !check)) {
      std::optional<std::string> target = out;
      if (from_stdin && !out) target.reset();  // stdout
      rc = std::max(rc, emit(canonical, target));
      continue;
    }
    if (canonical == text) continue;
    if (check) {
      std::cout << (from_stdin ? "<stdin>" : file) << ": not in canonical form\n"
                << first_difference(text, canonical);
      changed.push_back(file);
      rc = std::max(rc, 1);
      continue;
    }
    if (!write_atomically(file, canonical)) {
      std::cerr << "bgsim: error: cannot write '" << file << "'\n";
      rc = std::max(rc, 4);
    }
  }
  if (!changed.empty()) {
    std::cout << changed.size()
              << (changed.size() == 1 ? " file is not in canonical form; bgsim fmt FILE rewrites it"
                                      : " files are not in canonical form; bgsim fmt FILE... "
                                        "rewrites them")
              << " in place\n";
  }
  return rc;
}

}  // namespace bgsim
