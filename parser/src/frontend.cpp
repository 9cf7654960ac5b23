// The front end from .bg text to a checked Model, stage by stage (docs/architecture.md):
// parse (parse.hpp) → elaborate (elaborate.hpp) → check and lower (checker.hpp).

#include <fstream>
#include <sstream>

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

Model load_model(const std::filesystem::path& path, SourceManager& sources,
                 const ParseOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw ModelError({{Severity::kError, "cannot open '" + path.string() + "'", {}, {}}});
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  return parse_model(buffer.str(), path.string(), sources, options);
}

}  // namespace bondgraph
