#include "elaborate.hpp"

#include "elaborator.hpp"

namespace bondgraph {

elaborated::Model elaborate(StatementReader& root, SourceManager& sources,
                            const ParseOptions& options) {
  return detail::Elaborator(sources, options).run(root);
}

}  // namespace bondgraph
