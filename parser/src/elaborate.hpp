#pragma once
// Stage 2 of the front end, elaborate: includes, submodels and loops on the syntax tree, into
// the flat list of statements check() reads (elaborated.hpp).
//
// An instance is a scope: the names its submodel's body declares (and the submodel's
// parameters) are the instance's, `front_spring` in the model, and every other name is the
// model's own. A loop's iteration binds its variable to a number, which `{EXPR}` parts of names
// and the body's expressions read. Nothing is rewritten as text: each statement of a body is
// built once per instance or iteration, located at its line in the body, with the instance or
// iteration as the location's context.

#include "bondgraph/parser.hpp"
#include "elaborated.hpp"
#include "parse.hpp"
#include "syntax.hpp"

namespace bondgraph {

/// The model `root` (the statements of the file `root.name()`, whose text `sources` holds) with
/// its includes read (and added to `sources`), its instances and loops expanded. Never throws
/// for bad input: diagnostics are statements of the result.
[[nodiscard]] elaborated::Model elaborate(StatementReader& root, SourceManager& sources,
                                          const ParseOptions& options);

}  // namespace bondgraph
