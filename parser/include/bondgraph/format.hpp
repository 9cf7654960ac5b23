#pragma once
/// @file
/// The canonical printer of the .bg language (`bgsim fmt`). See "Canonical form" in
/// docs/language.md.

#include <string>
#include <string_view>

#include "bondgraph/parser.hpp"

namespace bondgraph {

/// The canonical text of a .bg file: the same statements, comments and order, with the spacing
/// normalised (one space around binary operators, `=` and `->`, after commas, none inside
/// parentheses, `^` and units written tight, a unit one space after its value), block bodies
/// (`submodel` ... `end`, `for` ... `end`) indented two spaces per level, trailing comments two
/// spaces after the code, runs of blank lines collapsed to one, LF line endings and no trailing
/// whitespace. Numbers, names and comment text are kept as written, so the formatted file
/// parses to the identical model, and formatting it again changes nothing.
///
/// Only this file is read: `include` statements stay as they are. Every statement is checked
/// against the grammar (its syntax, not its meaning: unknown names, units or causality are the
/// parser's business); a file that does not parse throws ModelError carrying every syntax error,
/// located in `file_name`, whose text is added to `sources` so that they can be rendered.
[[nodiscard]] std::string format_model(std::string_view text, const std::string& file_name,
                                       SourceManager& sources);

}  // namespace bondgraph
