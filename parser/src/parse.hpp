#pragma once
// Stage 1 of the front end, parse: the text of one file into its syntax tree (syntax.hpp). The
// only stage that reads source text. Each line is parsed on its own by the PEGTL grammar
// (grammar.hpp), so that every syntax error of a file is found in one run; block lines
// (`submodel`, `for`, `end`) gather the statements between into the block's body.

#include <cstddef>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "syntax.hpp"

namespace bondgraph {

/// The statements of one file's text, read in order a top-level statement at a time (a block
/// whole, with its body), so that the syntax tree of a large file is never held at once: the
/// elaborator takes each as it comes and keeps only the blocks. Never throws for bad input: a
/// line that does not parse is a `syntax::Broken` statement in its place, with its diagnostic.
class LineTree;

class StatementReader {
 public:
  /// Reads `text` (which must outlive the reader) as the file `file`.
  StatementReader(std::string_view text, std::string file);
  ~StatementReader();
  StatementReader(const StatementReader&) = delete;
  StatementReader& operator=(const StatementReader&) = delete;

  /// The next top-level statement, or nullopt at the end of the file; also nullopt from the
  /// start when the file is not a model (not_a_model() says why).
  [[nodiscard]] std::optional<syntax::Statement> next();
  /// Once next() has returned nullopt: why the file is not read, when its first statement is
  /// not `bondgraph N` or it has none.
  [[nodiscard]] const std::optional<Diagnostic>& not_a_model() const { return not_a_model_; }
  [[nodiscard]] const std::string& name() const { return name_; }

 private:
  class Blocks;
  void read_line();
  void finish();

  std::string_view text_;
  SourceFile source_;
  std::string name_;
  std::deque<syntax::Statement> pending_;  // read, not yet taken; an open block last
  std::unique_ptr<Blocks> blocks_;
  std::unique_ptr<LineTree> tree_;  // the parse of a line, its storage reused for the next
  std::size_t begin_ = 0;  // of the next line
  int line_ = 1;
  bool first_statement_ = true;
  bool done_ = false;
  std::optional<Diagnostic> not_a_model_;
};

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
