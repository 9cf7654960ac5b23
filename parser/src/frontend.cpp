// The front end from .bg text to a checked Model, stage by stage (docs/architecture.md):
// parse (parse.hpp) → elaborate (elaborate.hpp) → check and lower (checker.hpp).

#include <array>
#include <filesystem>
#include <fstream>

#include "bondgraph/parser.hpp"
#include "checker.hpp"
#include "elaborate.hpp"
#include "files.hpp"
#include "parse.hpp"

namespace bondgraph {

namespace {

// The text is kept by `sources` (for diagnostics) and parsed from there: one copy of a large
// file, not two.
Model parse_kept(std::string text, const std::string& file_name, SourceManager& sources,
                 const ParseOptions& options) {
  sources.add(file_name, std::move(text));
  const std::string& kept = *sources.text(file_name);
  elaborated::Model flat;
  {  // read a statement at a time: only the blocks' syntax is held, and none after this
    StatementReader reader(kept, file_name);
    flat = elaborate(reader, sources, options);
  }
  return Checker(sources, options.limits).run(std::move(flat));
}

}  // namespace

Model parse_model(std::string_view text, const std::string& file_name, SourceManager& sources,
                  const ParseOptions& options) {
  return parse_kept(std::string(text), file_name, sources, options);
}

detail::FileText detail::read_bounded(const std::filesystem::path& path, std::uintmax_t max_bytes) {
  FileText f;
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(status)) {
    f.refusal = "no such file";
  } else if (std::filesystem::is_directory(status)) {
    f.refusal = "it is a directory";
  } else if (!std::filesystem::is_regular_file(status)) {
    f.refusal = "not a regular file (a device, a FIFO or a socket)";
  }
  if (!f.refusal.empty()) return f;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    f.refusal = "it cannot be opened";
    return f;
  }
  std::array<char, 1 << 16> buffer{};
  while (in.read(buffer.data(), buffer.size()) || in.gcount() > 0) {
    f.text.append(buffer.data(), static_cast<std::size_t>(in.gcount()));
    if (f.text.size() > max_bytes) {
      f.text.clear();
      f.too_large = true;
      f.refusal = max_bytes % (1ULL << 20) == 0
                      ? "larger than " + std::to_string(max_bytes >> 20) + " MiB"
                      : "larger than " + std::to_string(max_bytes) + " bytes";
      return f;
    }
  }
  if (in.bad()) {
    f.text.clear();
    f.refusal = "a read error";
  }
  return f;
}

std::string read_input_file(const std::filesystem::path& path, std::uintmax_t max_bytes,
                            std::string_view what) {
  detail::FileText f = detail::read_bounded(path, max_bytes);
  if (f.refusal.empty()) return std::move(f.text);
  if (f.too_large) {
    std::error_code ec;
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    f.refusal = (ec ? std::string("more") : std::to_string(size) + " bytes, more") + " than the " +
                std::to_string(max_bytes) +
                " read at most (ParseLimits::max_file_bytes; docs/limits.md)";
  }
  throw ModelError({{Severity::kError,
                     "cannot read the " + std::string(what) + " '" + path.string() + "': " + f.refusal,
                     {},
                     {}}});
}

bool same_equations(const Model& a, const Model& b) {
  DerivationOptions da, db;
  da.outputs = a.outputs;
  db.outputs = b.outputs;
  return same_equations(a.graph, da, b.graph, db);
}

Model load_model(const std::filesystem::path& path, SourceManager& sources,
                 const ParseOptions& options) {
  return parse_kept(read_input_file(path, options.limits.max_file_bytes, "model"), path.string(),
                    sources, options);
}

}  // namespace bondgraph
