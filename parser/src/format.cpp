// The canonical printer of .bg files (bgsim fmt).
//
// Design: a small tokenizer of its own, mirroring the lexical rules of grammar.hpp (names,
// numbers, strings, units, punctuation, comments), and spacing rules decided per pair of
// adjacent tokens. The PEGTL grammar is used only to check each statement's syntax, so that a
// broken file is reported exactly as the parser reports it. Printing from the parse tree instead
// was rejected for three reasons: the tree does not hold what a printer must keep (comments,
// blank lines, the spelling of numbers); the block statements (submodel, instance, port, end) are
// read as text by parser.cpp, outside the grammar; and statements the grammar does not know yet
// (`for n = 1 .. N` ... `end`, names with `{expr}` interpolations) would stop the printer, while a
// token stream formats them with the generic rules: known punctuation spaced as operators,
// braces and unknown characters keeping whether the source had a blank beside them, `end`
// closing any block.
//
// What the model is made of (names, numbers, units, strings, comment text) is copied; only the
// blanks between tokens change, and the printer checks that: the formatted text must give the
// same token sequence as the source, or it throws rather than write a different model.

#include "bondgraph/format.hpp"

#include <array>
#include <cstdint>
#include <optional>
#include <set>
#include <utility>
#include <vector>

#include <tao/pegtl.hpp>

#include "grammar.hpp"

namespace bondgraph {

namespace {

namespace g = bg;

enum class Kind : std::uint8_t { kName, kNumber, kString, kUnit, kPunct };

struct Token {
  Kind kind = Kind::kPunct;
  std::string text;
  bool space_before = false;  // the source has blanks between this token and the previous one
  std::uint32_t column = 0;   // 1-based
};

struct Line {
  std::uint32_t number = 0;
  std::vector<Token> tokens;
  std::string comment;  // from '#' on, trailing blanks dropped; empty without a comment
  std::optional<std::pair<std::uint32_t, std::string>> error;  // a lexical error: column, message

  [[nodiscard]] bool blank() const { return tokens.empty() && comment.empty(); }
  [[nodiscard]] bool starts_with(std::string_view word) const {
    return !tokens.empty() && tokens.front().kind == Kind::kName && tokens.front().text == word;
  }
  // `end` alone closes a block, as in parser.cpp (`end x` is a statement, and an error).
  [[nodiscard]] bool closes_block() const { return tokens.size() == 1 && starts_with("end"); }
  // The statements with a body up to `end`: submodels, and loops once the language has them.
  [[nodiscard]] bool opens_block() const { return starts_with("submodel") || starts_with("for"); }
};

// Blocks nest at most this deep, so that the indentation of any input stays bounded.
constexpr std::size_t kMaxBlockDepth = 64;

bool is_blank(char c) {
  // A carriage return inside a line is a blank too: printed at a line's end it would be read
  // back as the end of a CRLF line, a token lost (found by the fuzzer: "instance\r ").
  return c == ' ' || c == '\t' || c == '\r';
}
bool is_digit(char c) {
  return c >= '0' && c <= '9';
}
bool is_name_start(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_';
}
bool is_name_char(char c) {
  return is_name_start(c) || is_digit(c);
}

// Punctuation of more than one character, longest first: "->|" is not "->" then "|".
constexpr std::array<std::string_view, 4> kLongPunctuation = {"->|", "|->", "->", ".."};
// The punctuation the spacing rules know; any other character keeps the blanks it had.
const std::set<std::string, std::less<>> kKnownPunctuation = {
    "->|", "|->", "->", "..", "+", "-", "*", "/", "^", "=", ",", ":", "(", ")", ".", "{", "}",
    "[", "]"};  // brackets of a field's matrix (a unit is a token of its own)

// A unit's text without blanks ("[ N * s / m ]" is "[N*s/m]"), except one between two letters
// or digits, where removing it would join two words into another.
std::string unit_text(std::string_view inside) {
  std::string out = "[";
  bool gap = false;
  for (const char c : inside) {
    if (is_blank(c)) {
      gap = true;
      continue;
    }
    if (gap && is_name_char(out.back()) && is_name_char(c)) out += ' ';
    gap = false;
    out += c;
  }
  return out + "]";
}

// One line of source, without its line break (and without the '\r' of a CRLF ending).
Line lex(std::string_view s, std::uint32_t number) {
  Line line;
  line.number = number;
  std::size_t i = 0;
  bool gap = false;
  auto push = [&](Kind kind, std::size_t begin, std::string text) {
    line.tokens.push_back({kind, std::move(text), gap, static_cast<std::uint32_t>(begin + 1)});
    gap = false;
  };
  while (i < s.size()) {
    const char c = s[i];
    const std::size_t begin = i;
    if (is_blank(c)) {
      gap = true;
      ++i;
    } else if (c == '#') {
      std::string_view comment = s.substr(i);
      // Trailing '\r's go with the blanks: printed, the last one would read as a CRLF ending
      // (a fuzz find: "# x\r\r \n" did not format to itself).
      while (!comment.empty() && (is_blank(comment.back()) || comment.back() == '\r'))
        comment.remove_suffix(1);
      line.comment = std::string(comment);
      break;
    } else if (is_name_start(c)) {
      while (i < s.size() && is_name_char(s[i])) ++i;
      push(Kind::kName, begin, std::string(s.substr(begin, i - begin)));
    } else if (is_digit(c) || (c == '.' && i + 1 < s.size() && is_digit(s[i + 1]))) {
      // digits [. digits*] | . digits, then [e [+-] digits], as the grammar's `number`; a second
      // '.' is not part of it, so that a range "1..N" is 1, "..", N.
      if (c == '.') ++i;
      while (i < s.size() && is_digit(s[i])) ++i;
      if (c != '.' && i < s.size() && s[i] == '.' && !(i + 1 < s.size() && s[i + 1] == '.')) {
        ++i;
        while (i < s.size() && is_digit(s[i])) ++i;
      }
      if (i < s.size() && (s[i] == 'e' || s[i] == 'E')) {
        std::size_t k = i + 1;
        if (k < s.size() && (s[k] == '+' || s[k] == '-')) ++k;
        if (k < s.size() && is_digit(s[k])) {
          i = k;
          while (i < s.size() && is_digit(s[i])) ++i;
        }
      }
      push(Kind::kNumber, begin, std::string(s.substr(begin, i - begin)));
    } else if (c == '"') {
      const std::size_t close = s.find('"', i + 1);
      if (close == std::string_view::npos) {
        line.error = {static_cast<std::uint32_t>(begin + 1), "missing the closing '\"'"};
        return line;
      }
      i = close + 1;
      push(Kind::kString, begin, std::string(s.substr(begin, i - begin)));
    } else if (c == '[' && !line.tokens.empty() && line.tokens.back().kind == Kind::kPunct &&
               (line.tokens.back().text == "=" || line.tokens.back().text == "[" ||
                line.tokens.back().text == ",")) {
      // A field's matrix, [[a, b], [c, d]]: a unit never follows '=', '[' or ','.
      ++i;
      push(Kind::kPunct, begin, "[");
    } else if (c == '[') {
      const std::size_t close = s.find(']', i + 1);
      if (close == std::string_view::npos) {
        line.error = {static_cast<std::uint32_t>(begin + 1), "expected ']' to close the unit"};
        return line;
      }
      i = close + 1;
      push(Kind::kUnit, begin, unit_text(s.substr(begin + 1, close - begin - 1)));
    } else {
      std::size_t length = 1;
      for (const std::string_view p : kLongPunctuation) {
        if (s.substr(i, p.size()) == p) {
          length = p.size();
          break;
        }
      }
      i += length;
      push(Kind::kPunct, begin, std::string(s.substr(begin, length)));
    }
  }
  return line;
}

bool is(const Token& t, std::string_view punctuation) {
  return t.kind == Kind::kPunct && t.text == punctuation;
}
bool known(const Token& t) {
  return t.kind != Kind::kPunct || kKnownPunctuation.count(t.text) != 0;
}
bool word(const Token& t) {
  return t.kind == Kind::kName || t.kind == Kind::kNumber;
}

// A sign is unary at the start and after an operator or an opening bracket: `= -3`, `(-x`,
// `a * -b`, `2^-1`; binary after an operand: `a - b`, `f(x) - 1`, `m{n} - 1`.
bool unary_sign(const std::vector<Token>& t, std::size_t i) {
  if (!is(t[i], "-") && !is(t[i], "+")) return false;
  if (i == 0) return true;
  const Token& p = t[i - 1];
  return p.kind == Kind::kPunct && p.text != ")" && p.text != "}";
}

// A '.' between two names (or after a `{expr}` name): a port or a dotted name.
bool member_dot(const std::vector<Token>& t, std::size_t i) {
  return i > 0 && i + 1 < t.size() && (t[i - 1].kind == Kind::kName || is(t[i - 1], "}")) &&
         t[i + 1].kind == Kind::kName;
}

// The tokens of a solver name, written tight: `solver = cvode-bdf` is one word to the parser
// (it reads the setting's text), not the difference cvode − bdf.
std::vector<bool> tight_tokens(const Line& line) {
  const auto& t = line.tokens;
  std::vector<bool> tight(t.size(), false);
  if (!line.starts_with("simulate")) return tight;
  int depth = 0;
  for (std::size_t i = 1; i + 1 < t.size(); ++i) {
    if (is(t[i], "(")) ++depth;
    if (is(t[i], ")")) --depth;
    const bool key = i == 1 || is(t[i - 1], ",");
    if (depth != 0 || !key || t[i].kind != Kind::kName || t[i].text != "solver" ||
        !is(t[i + 1], "="))
      continue;
    for (std::size_t k = i + 3; k < t.size() && !is(t[k], ","); ++k) tight[k] = true;
  }
  return tight;
}

// Whether one space separates t[i - 1] and t[i].
bool space_before(const Line& line, std::size_t i, const std::vector<bool>& tight) {
  const std::vector<Token>& t = line.tokens;
  const Token& p = t[i - 1];
  const Token& c = t[i];
  if (!known(p) || !known(c)) return c.space_before;
  // Two words stay apart even there: `b 1` glued would be the one word `b1`.
  if (tight[i]) return word(p) && word(c) ? c.space_before : false;
  if (is(c, ",") || is(c, ")") || is(p, "(") || is(c, "]") || is(p, "[")) return false;
  if (is(p, ",")) return true;
  // Ports and dotted names, lever.p2 and cab.acc, tight; any other '.' keeps its blanks, lest
  // "1 . 5" become the number 1.5.
  if (is(c, ".")) return member_dot(t, i) ? false : c.space_before;
  if (is(p, ".")) return member_dot(t, i - 1) ? false : c.space_before;
  // `{expr}` in a name: the braces are glued to the name around them exactly as written.
  if (is(c, "{") && (word(p) || is(p, "}"))) return c.space_before;
  if (is(p, "}") && (word(c) || is(c, "{"))) return c.space_before;
  if (is(p, "{") || is(c, "}")) return false;
  if (is(c, "^") || is(p, "^")) return false;  // powers tight, as in units: x^2, [m/s^2]
  if (unary_sign(t, i - 1)) return false;
  // calls: f(x), iso8608(...), submodel s(k); a field's `ports (a, b)` is not a call
  if (is(c, "(")) return p.kind != Kind::kName || p.text == "ports";
  if (is(c, ":") && line.starts_with("bond")) return false;  // a bond's name: bond b5: a -> b
  return true;
}

std::string code_text(const Line& line) {
  std::string out;
  const std::vector<bool> tight = tight_tokens(line);
  for (std::size_t i = 0; i < line.tokens.size(); ++i) {
    if (i > 0 && space_before(line, i, tight)) out += ' ';
    out += line.tokens[i].text;
  }
  return out;
}

// The text of every line, without its line break and a CRLF's '\r'.
std::vector<std::string_view> split_lines(std::string_view text) {
  std::vector<std::string_view> lines;
  std::size_t begin = 0;
  while (begin <= text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string_view::npos) end = text.size();
    std::string_view l = text.substr(begin, end - begin);
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    lines.push_back(l);
    if (end == text.size()) break;
    begin = end + 1;
  }
  if (!lines.empty() && lines.back().empty()) lines.pop_back();  // after the final line break
  return lines;
}

class GrammarChecker {
 public:
  explicit GrammarChecker(const std::string& file) : file_(file) {}

  void error(std::string message, std::uint32_t line, std::uint32_t column) {
    if (errors_.size() > kMaxErrors) return;
    if (errors_.size() == kMaxErrors) {
      message = "too many errors; the first " + std::to_string(kMaxErrors) + " are shown";
    }
    errors_.push_back({Severity::kError, std::move(message), {file_, line, column}, {}});
  }

  // The grammar's verdict on one statement, as the parser gives it.
  void statement(std::string_view text, std::uint32_t line) {
    tao::pegtl::memory_input<> in(text.data(), text.data() + text.size(), file_, 0, line, 1);
    try {
      g::nesting depth;
      if (!tao::pegtl::parse<g::statement, tao::pegtl::nothing, g::control>(in, depth)) {
        error("unexpected text", line, 1);
      }
    } catch (const tao::pegtl::parse_error& pe) {
      const auto& pos = pe.positions().front();
      error(std::string(pe.message()), line, static_cast<std::uint32_t>(pos.column));
    }
  }

  // Statements outside the grammar (block lines, `{expr}` names): brackets must pair.
  void brackets(const Line& l) {
    std::vector<const Token*> open;
    for (const Token& t : l.tokens) {
      if (is(t, "(") || is(t, "{")) {
        open.push_back(&t);
      } else if (is(t, ")") || is(t, "}")) {
        const char expected = is(t, ")") ? '(' : '{';
        if (open.empty() || open.back()->text[0] != expected) {
          error("unmatched '" + t.text + "'", l.number, t.column);
          return;
        }
        open.pop_back();
      }
    }
    if (!open.empty()) {
      error(std::string("'") + open.back()->text + "' is not closed", l.number,
            open.back()->column);
    }
  }

  [[nodiscard]] bool failed() const { return !errors_.empty(); }
  std::vector<Diagnostic> take() { return std::move(errors_); }

 private:
  static constexpr std::size_t kMaxErrors = 200;
  const std::string& file_;
  std::vector<Diagnostic> errors_;
};

// Formatting changes only blanks: the printed line has the source line's tokens and comment.
bool same_tokens(const Line& a, const Line& b) {
  if (a.tokens.size() != b.tokens.size() || a.comment != b.comment) return false;
  for (std::size_t i = 0; i < a.tokens.size(); ++i) {
    if (a.tokens[i].text != b.tokens[i].text) return false;
  }
  return true;
}

}  // namespace

std::string format_model(std::string_view text, const std::string& file_name,
                         SourceManager& sources) {
  sources.add(file_name, std::string(text));
  // One pass, a line at a time: each line is lexed, checked against the grammar and printed,
  // and only the printed text is kept, so that memory is the file's size, not its tokens'.
  const std::vector<std::string_view> raw = split_lines(text);
  GrammarChecker check(file_name);
  bool header_seen = false;
  struct Open {  // a block still open: where its keyword is
    std::string keyword;
    std::uint32_t line = 0, column = 0;
  };
  std::vector<Open> blocks;  // innermost last
  std::string out;
  out.reserve(text.size() + text.size() / 8);
  bool pending_blank = false;
  bool block_start = true;  // the start of the file, or the line after a block's opening
  for (std::size_t k = 0; k < raw.size(); ++k) {
    const Line l = lex(raw[k], static_cast<std::uint32_t>(k + 1));
    if (l.blank()) {
      // Runs of blank lines become one; none at the start of the file or of a block.
      pending_blank = !block_start;
      continue;
    }
    if (!l.tokens.empty() || l.error) {
      if (!header_seen) {
        // As in the parser: a file that does not start with the format line is not ours, and
        // reformatting it (YAML, say) would only damage it.
        if (!l.starts_with("bondgraph")) {
          check.error("missing format line: a bgsim model starts with 'bondgraph " +
                          std::to_string(kFormatVersion) + "'",
                      l.number, 1);
          break;
        }
        header_seen = true;
      }
      bool braces = false;
      for (const Token& t : l.tokens) braces = braces || is(t, "{") || is(t, "}");
      const bool text_level = l.opens_block() || l.closes_block() || l.starts_with("instance") ||
                              (l.starts_with("port") && !blocks.empty()) || braces;
      if (!text_level) {
        check.statement(raw[k], l.number);
      } else if (l.error) {
        check.error(l.error->second, l.number, l.error->first);
      } else {
        check.brackets(l);
      }
      if (l.opens_block()) {
        if (blocks.size() == kMaxBlockDepth) {
          check.error("blocks nested more than " + std::to_string(kMaxBlockDepth) + " deep",
                      l.number, l.tokens.front().column);
          blocks.clear();
          break;
        }
        blocks.push_back({l.tokens.front().text, l.number, l.tokens.front().column});
      }
      if (l.closes_block()) {
        if (blocks.empty()) {
          check.error("'end' without a block to close (submodel NAME(...) ... end)", l.number,
                      l.tokens.front().column);
        } else {
          blocks.pop_back();
        }
      }
    }
    if (check.failed()) continue;  // nothing will be printed: only the errors are wanted now

    // The line printed, indented by the blocks open around it (its own block's, for the line
    // that opens or closes one), after one blank line if the source had some, except at the
    // end of a block.
    if (pending_blank && !l.closes_block()) out += '\n';
    pending_blank = false;
    const std::size_t indent = l.opens_block() ? blocks.size() - 1 : blocks.size();
    const std::size_t begin = out.size();
    out.append(2 * indent, ' ');
    const std::string code = code_text(l);
    out += code;
    if (!l.comment.empty()) out += (code.empty() ? "" : "  ") + l.comment;
    // The promise that formatting changes only blanks, checked rather than trusted.
    if (!same_tokens(lex(std::string_view(out).substr(begin), l.number), l)) {
      throw Error(file_name +
                  ": internal error: the canonical form would change the tokens; the "
                  "file is left as it is");
    }
    out += '\n';
    block_start = l.opens_block();
  }
  if (!header_seen && !check.failed()) {
    check.error(
        "empty model: a bgsim model starts with 'bondgraph " + std::to_string(kFormatVersion) + "'",
        1, 1);
  }
  for (const Open& open : blocks) {
    check.error("'" + open.keyword + "' has no 'end'", open.line, open.column);
  }
  if (check.failed()) throw ModelError(check.take());
  return out;
}

}  // namespace bondgraph
