// The front end from .bg text to a checked Model, stage by stage (docs/architecture.md):
// parse (parse.hpp) → elaborate (elaborate.hpp) → check and lower (checker.hpp).

#include <filesystem>
#include <fstream>

#include "bondgraph/parser.hpp"
#include "checker.hpp"
#include "elaborate.hpp"
#include "parse.hpp"

namespace bondgraph {

Model parse_model(std::string_view text, const std::string& file_name, SourceManager& sources,
                  const ParseOptions& options) {
  sources.add(file_name, std::string(text));
  elaborated::Model flat;
  {  // the syntax tree is done with once elaborated: freed before the checks
    const syntax::File tree = parse_text(text, file_name);
    flat = elaborate(tree, sources, options);
  }
  return Checker(sources).run(std::move(flat));
}

std::string read_input_file(const std::filesystem::path& path, std::uintmax_t max_bytes,
                            std::string_view what) {
  auto refuse = [&](const std::string& why) {
    return ModelError({{Severity::kError,
                        "cannot read the " + std::string(what) + " '" + path.string() + "': " + why,
                        {},
                        {}}});
  };
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(status)) throw refuse("no such file");
  if (std::filesystem::is_directory(status)) throw refuse("it is a directory");
  if (!std::filesystem::is_regular_file(status))
    throw refuse("not a regular file (a device, a FIFO or a socket)");
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw refuse(ec.message());
  if (size > max_bytes) {
    throw refuse(std::to_string(size) + " bytes, more than the " + std::to_string(max_bytes) +
                 " read at most (ParseLimits::max_file_bytes; docs/language.md, Limits)");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw refuse("cannot open it");
  std::string text(static_cast<std::size_t>(size), '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  if (static_cast<std::uintmax_t>(in.gcount()) != size) throw refuse("read failed");
  return text;
}

Model load_model(const std::filesystem::path& path, SourceManager& sources,
                 const ParseOptions& options) {
  return parse_model(read_input_file(path, options.limits.max_file_bytes, "model"),
                     path.string(), sources, options);
}

}  // namespace bondgraph
