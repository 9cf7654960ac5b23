#pragma once
// Stage 1 of the front end, parse: the text of one file into its syntax tree (syntax.hpp). The
// only stage that reads source text. Each line is parsed on its own by the PEGTL grammar
// (grammar.hpp), so that every syntax error of a file is found in one run; block lines
// (`submodel`, `for`, `end`) gather the statements between into the block's body.

#include <optional>
#include <string>
#include <string_view>

#include "syntax.hpp"

namespace bondgraph {

/// The syntax tree of `text`, read as the file `file`. Never throws for bad input: a line that
/// does not parse is a `syntax::Broken` statement in its place, with its diagnostic.
[[nodiscard]] syntax::File parse_text(std::string_view text, const std::string& file);

/// A `--set NAME=VALUE` read as the statement `param NAME = VALUE` would be, VALUE being an
/// expression with an optional unit; nullopt with `error` set (its message alone, no location)
/// when it does not parse or is not that statement.
[[nodiscard]] std::optional<syntax::Param> parse_override(const std::string& name,
                                                          const std::string& value,
                                                          std::string& error);

/// A `--input NAME=VALUE` read as the line `input NAME = VALUE` of the file `file` (whose text
/// that line is): the Input statement, or a Broken one with its diagnostic when the line does not
/// parse or is another statement.
[[nodiscard]] syntax::Statement parse_input_override(const std::string& line,
                                                     const std::string& file);

}  // namespace bondgraph
