#include "parse.hpp"

#include <algorithm>
#include <cstddef>
#include <deque>
#include <memory>
#include <utility>
#include <vector>

#include <tao/pegtl.hpp>

#include "bondgraph/suggest.hpp"
#include "grammar.hpp"
#include "line_tree.hpp"

namespace bondgraph {

namespace {

namespace g = bg;

using line_tree::Children;
using line_tree::is;
using line_tree::Node;
using line_tree::parse_into;

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

// The line's first word, for the block structure of lines that do not parse.
std::string_view first_word(std::string_view line) {
  line = trim(line);
  std::size_t i = 0;
  while (i < line.size() && ((line[i] >= 'a' && line[i] <= 'z') ||
                             (line[i] >= 'A' && line[i] <= 'Z') || line[i] == '_'))
    ++i;
  return line.substr(0, i);
}

// A mistake inside a string's `{...}`, found while converting a statement that parsed.
struct StringError {
  Diagnostic diagnostic;
};

// Converts the parse tree of one statement into its syntax node.
class Converter {
 public:
  Converter(const SourceFile& file, bool in_loop) : file_(file), in_loop_(in_loop) {}

  SourceLocation at(const Node n) const { return {file_, n.line(), n.column()}; }

  // A name: the node's text, with the `{EXPR}` parts below it.
  syntax::Template name(const Node n) const {
    syntax::Template t;
    t.text = n.string();
    t.location = at(n);
    std::vector<Node> braces;
    collect_braces(n, braces);
    std::size_t pos = 0;
    for (const Node b : braces) {
      const auto start = static_cast<std::size_t>(b.begin() - n.begin());
      const auto end = static_cast<std::size_t>(b.end() - n.begin());
      if (start > pos) t.parts.push_back({t.text.substr(pos, start - pos), nullptr, {}});
      t.parts.push_back({t.text.substr(start + 1, end - start - 2),
                         std::make_shared<const syntax::Expr>(expression(b.children().front())),
                         at(b)});
      pos = end;
    }
    if (!t.parts.empty() && pos < t.text.size())
      t.parts.push_back({t.text.substr(pos), nullptr, {}});
    return t;  // a plain name has no parts: its text is all
  }

  // A quoted string, without its quotes; inside a loop its `{EXPR}` parts are read.
  syntax::Template quoted(const Node n) const {
    const std::string s = n.string();
    syntax::Template t;
    t.text = s.substr(1, s.size() - 2);
    t.location = at(n);
    std::size_t pos = 0;
    while (in_loop_ && pos < t.text.size()) {
      const std::size_t open = t.text.find('{', pos);
      if (open == std::string::npos) break;
      const SourceLocation where{file_, t.location.line,
                                 t.location.column + static_cast<std::uint32_t>(open + 1)};
      const std::size_t close = t.text.find_first_of("{}", open + 1);
      if (close == std::string::npos || t.text[close] != '}')
        throw StringError{{Severity::kError, "'{' in a string needs its '}'", where, {}}};
      const std::string inside = t.text.substr(open + 1, close - open - 1);
      tao::pegtl::memory_input<> in(inside.data(), inside.data() + inside.size(), file_.str(), 0,
                                    where.line, where.column + 1);
      LineTree tree;  // its own: the line's tree is being read
      if (!parse_into<tao::pegtl::seq<g::sp, g::expect_expression, g::sp, tao::pegtl::eof>>(in,
                                                                                            tree) ||
          Node(tree, 0).children().empty())
        throw StringError{{Severity::kError, "expected an expression in '{...}'", where, {}}};
      const Node root(tree, 0);
      if (open > pos) t.parts.push_back({t.text.substr(pos, open - pos), nullptr, {}});
      t.parts.push_back({inside,
                         std::make_shared<const syntax::Expr>(expression(root.children().front())),
                         where});
      pos = close + 1;
    }
    if (!t.parts.empty() && pos < t.text.size())
      t.parts.push_back({t.text.substr(pos), nullptr, {}});
    return t;
  }

  syntax::Unit unit(const Node n) const {
    syntax::Unit u;
    u.location = at(n);
    bool divide = false;
    for (std::size_t k = 0; k < n.children().size(); ++k) {
      const Node f = n.children()[k];
      if (is<g::unit_operator>(f)) {
        divide = f.string() == "/";
        continue;
      }
      if (!is<g::unit_name>(f)) continue;
      syntax::Unit::Factor factor{f.string(), "", divide, at(f), {}};
      if (k + 1 < n.children().size() && is<g::unit_power>(n.children()[k + 1])) {
        factor.power = n.children()[k + 1].string();
        factor.power_location = at(n.children()[k + 1]);
      }
      u.factors.push_back(std::move(factor));
    }
    return u;
  }

  // value: expression [unit]; `text`: keep it as written (a setting's value may be a word)
  syntax::Value value(const Node n, bool text = false) const {
    syntax::Value v;
    v.expression = expression(n.children()[0]);
    if (n.children().size() > 1) v.unit = unit(n.children()[1]);
    if (text) v.text = n.string();
    v.location = at(n);
    return v;
  }

  // sum: product (sum_operator product)*
  syntax::Expr expression(const Node n) const {
    if (!is<g::sum>(n)) return operand(n);
    syntax::Expr out = product(n.children()[0]);
    for (std::size_t k = 1; k + 1 < n.children().size(); k += 2) {
      syntax::Expr rhs = product(n.children()[k + 1]);
      out = binary(n.children()[k].string() == "+" ? syntax::Expr::Kind::kAdd
                                                   : syntax::Expr::Kind::kSubtract,
                   std::move(out), std::move(rhs), at(n.children()[k]));
    }
    return out;
  }

  syntax::Setting setting(const Node s) const {
    syntax::Setting out;
    out.key = s.children()[0].string();
    out.key_location = at(s.children()[0]);
    out.location = at(s);
    const Node v = s.children()[1];
    if (is<g::setting_text>(v)) {
      out.quoted = quoted(v);
    } else {
      out.value = value(v, true);
    }
    return out;
  }

  syntax::Statement statement(const Node st) const;

 private:
  static void collect_braces(const Node n, std::vector<Node>& out) {
    for (const Node c : n.children()) {
      if (is<g::name_expression>(c)) {
        out.push_back(c);
      } else if (is<g::identifier>(c)) {
        collect_braces(c, out);
      }
    }
  }
  // A sum or a product is a chain, grouped as written ((a + b) + c): a chain of 10⁵ terms
  // would be a tree 10⁵ deep, and the stages after the parser (and the tree's own destructor)
  // recurse over expressions. Parentheses, signs and powers nest at most nesting::kLimit deep
  // in the grammar; this bounds the whole.
  static constexpr std::uint32_t kMaxExpressionDepth = 1000;
  static void check_depth(const syntax::Expr& e) {
    if (e.depth <= kMaxExpressionDepth) return;
    throw StringError{{Severity::kError,
                       "expression too deep: more than " + std::to_string(kMaxExpressionDepth) +
                           " operations in a chain (split a long sum or product with "
                           "parameters)",
                       e.location,
                       {}}};
  }
  static syntax::Expr binary(syntax::Expr::Kind kind, syntax::Expr a, syntax::Expr b,
                             SourceLocation where) {
    syntax::Expr e;
    e.kind = kind;
    e.depth = std::max(a.depth, b.depth) + 1;
    e.location = std::move(where);
    e.operands.push_back(std::move(a));
    e.operands.push_back(std::move(b));
    check_depth(e);
    return e;
  }
  static syntax::Expr negate(syntax::Expr a) {
    syntax::Expr e;
    e.kind = syntax::Expr::Kind::kNegate;
    e.depth = a.depth + 1;
    e.location = a.location;
    e.operands.push_back(std::move(a));
    check_depth(e);
    return e;
  }

  // product: unary (product_operator unary)*, where a unary is negate* power
  syntax::Expr product(const Node n) const {
    std::size_t i = 0;
    syntax::Expr out = unary(n.children(), i);
    while (i < n.children().size()) {
      const bool divide = n.children()[i].string() == "/";
      const SourceLocation where = at(n.children()[i]);
      ++i;
      syntax::Expr rhs = unary(n.children(), i);
      out = binary(divide ? syntax::Expr::Kind::kDivide : syntax::Expr::Kind::kMultiply,
                   std::move(out), std::move(rhs), where);
    }
    return out;
  }

  syntax::Expr unary(const Children children, std::size_t& i) const {
    bool negative = false;
    while (i < children.size() && is<g::negate>(children[i])) {
      negative = !negative;
      ++i;
    }
    const Node p = children[i++];
    syntax::Expr base;
    if (is<g::unary, g::expect_operand>(p)) {  // a signed operand kept as a node
      std::size_t j = 0;
      base = unary(p.children(), j);
    } else {  // power: operand [exponent, itself a unary]
      base = operand(p.children()[0]);
      if (p.children().size() > 1) {
        std::size_t j = 1;
        base = binary(syntax::Expr::Kind::kPower, std::move(base), unary(p.children(), j), at(p));
      }
    }
    return negative ? negate(std::move(base)) : base;
  }

  syntax::Expr operand(const Node n) const {
    syntax::Expr e;
    e.location = at(n);
    if (is<g::number>(n)) {
      e.kind = syntax::Expr::Kind::kNumber;
      e.text = n.string();
      return e;
    }
    if (is<g::symbol>(n)) {
      e.kind = syntax::Expr::Kind::kName;
      e.name = name(n);
      return e;
    }
    if (is<g::sum>(n)) return expression(n);
    if (is<g::product, g::expect_product>(n)) return product(n);
    if (is<g::power>(n)) {
      syntax::Expr base = operand(n.children()[0]);
      if (n.children().size() > 1) {
        std::size_t j = 1;
        base = binary(syntax::Expr::Kind::kPower, std::move(base), unary(n.children(), j), at(n));
      }
      return base;
    }
    if (is<g::call>(n)) {
      e.kind = syntax::Expr::Kind::kCall;
      e.text = n.children()[0].string();
      for (std::size_t k = 1; k < n.children().size(); ++k) {
        e.operands.push_back(expression(n.children()[k]));
        e.depth = std::max(e.depth, e.operands.back().depth + 1);
      }
      check_depth(e);
      return e;
    }
    // Not reached: the grammar's expressions are the nodes above.
    e.kind = syntax::Expr::Kind::kNumber;
    e.text = "0";
    return e;
  }

  const SourceFile& file_;
  bool in_loop_;
};

syntax::Statement Converter::statement(const Node st) const {
  const Children c = st.children();
  syntax::Statement out;
  out.location = at(st);
  if (is<g::header>(st)) {
    out.node = syntax::Header{c[0].string(), at(c[0])};
  } else if (is<g::include_stmt, g::import_stmt>(st)) {
    out.node = syntax::Include{is<g::import_stmt>(st), quoted(c[0]), at(c[0])};
  } else if (is<g::param_stmt>(st)) {
    syntax::Param param{name(c[0]), std::make_unique<syntax::Value>(value(c[1])), nullptr};
    if (c.size() > 2) {
      const Node r = c[2];
      param.range = std::make_unique<syntax::Range>();
      param.range->location = at(r);
      for (const Node bound : r.children()) {
        (is<g::range_low>(bound) ? param.range->low : param.range->high) = value(bound);
      }
    }
    out.node = std::move(param);
  } else if (is<g::element_stmt>(st)) {
    syntax::Element e;
    e.kind = c[0].string();
    e.name = name(c[1]);
    if (c.size() > 2) {
      if (is<g::assign>(c[2])) {
        e.value = std::make_unique<syntax::Value>(value(c[3]));
      } else {  // colon, law
        const Node law = c[3];
        e.law_variable = law.children()[0].string()[0];
        e.law = std::make_unique<syntax::Expr>(expression(law.children()[1]));
      }
    }
    out.node = std::move(e);
  } else if (is<g::field_stmt>(st)) {
    syntax::Field f;
    f.kind = c[0].string();
    f.name = name(c[1]);
    for (std::size_t k = 2; k < c.size(); ++k) {
      const Node n = c[k];
      if (is<g::field_port, g::expect_field_port>(n)) {
        f.ports.push_back(n.string());
      } else if (is<g::field_form, g::expect_field_form>(n)) {
        f.form = n.string();
        f.form_location = at(n);
      } else if (is<g::matrix>(n)) {
        for (const Node row : n.children()) {
          std::vector<syntax::Expr> entries;
          for (const Node entry : row.children()) entries.push_back(expression(entry));
          f.matrix.push_back(std::move(entries));
        }
      } else {
        f.energy = std::make_unique<syntax::Expr>(expression(n));
      }
    }
    out.node = std::move(f);
  } else if (is<g::bond_stmt>(st)) {
    syntax::Bond b;
    std::size_t i = 0;
    if (is<g::bond_name>(c[0])) {
      b.name = name(c[0].children()[0]);
      b.name_location = at(c[0]);
      i = 1;
    }
    b.fixed = is<g::fixed>(c.back());
    if (b.fixed) b.fixed_location = at(c.back());
    const std::size_t last = b.fixed ? c.size() - 1 : c.size();
    for (std::size_t k = i; k < last; ++k) {
      const Node n = c[k];
      if (is<g::endpoint, g::expect_endpoint>(n)) {
        syntax::Endpoint ep{name(n.children()[0]), std::nullopt, at(n)};
        if (n.children().size() > 1) ep.port = name(n.children()[1]);
        b.ends.push_back(std::move(ep));
      } else {
        b.links.push_back(n.string());
      }
    }
    out.node = std::move(b);
  } else if (is<g::hint_stmt>(st)) {
    out.node = syntax::Hint{name(c[0]), c[1].string(), c.size() > 2 ? c[2].string() : ""};
  } else if (is<g::output_stmt>(st)) {
    out.node = syntax::Output{name(c[0]), std::make_unique<syntax::Expr>(expression(c[1]))};
  } else if (is<g::init_stmt>(st)) {
    out.node = syntax::Init{name(c[0]), std::make_unique<syntax::Value>(value(c[1]))};
  } else if (is<g::input_stmt>(st)) {
    syntax::Input in;
    in.name = name(c[0]);
    const Node v = c[1];
    if (is<g::road_call>(v) || is<g::table_call>(v)) {
      in.form = is<g::road_call>(v) ? syntax::Input::Form::kRoad : syntax::Input::Form::kTable;
      in.call_location = at(v);
      for (const Node child : v.children()) {
        if (is<g::setting, g::table_setting>(child)) {
          in.settings.push_back(setting(child));
        } else if (is<g::table_file>(child)) {
          in.table_file = quoted(child);
        }
      }
    } else {
      in.expression = std::make_unique<syntax::Expr>(expression(v));
    }
    if (c.size() > 2) in.unit = unit(c[2]);
    out.node = std::move(in);
  } else if (is<g::simulate_stmt>(st)) {
    syntax::Simulate s;
    for (const Node child : c) s.settings.push_back(setting(child));
    out.node = std::move(s);
  } else if (is<g::submodel_stmt>(st)) {
    syntax::Submodel s;
    s.name = c[0].string();
    for (std::size_t k = 1; k < c.size(); ++k) {
      const Node p = c[k];
      syntax::Submodel::Parameter param{p.children()[0].string(), std::nullopt, at(p)};
      if (p.children().size() > 2) param.fallback = value(p.children()[2]);
      s.parameters.push_back(std::move(param));
    }
    out.node = std::move(s);
  } else if (is<g::for_stmt>(st)) {
    syntax::For f;
    f.variable = c[0].string();
    f.variable_location = at(c[0]);
    f.first = std::make_unique<syntax::Expr>(expression(c[1].children()[0]));
    f.last = std::make_unique<syntax::Expr>(expression(c[2].children()[0]));
    out.node = std::move(f);
  } else if (is<g::instance_stmt>(st)) {
    syntax::Instance inst;
    inst.name = name(c[0]);
    inst.submodel = c[1].string();
    inst.submodel_location = at(c[1]);
    for (std::size_t k = 2; k < c.size(); ++k) {
      const Node a = c[k];
      inst.arguments.push_back({a.children()[0].string(), value(a.children()[2]), at(a)});
    }
    out.node = std::move(inst);
  } else if (is<g::port_stmt>(st)) {
    syntax::Port p;
    for (const Node child : c) p.names.push_back(name(child));
    out.node = std::move(p);
  }
  return out;
}

// What one line says: nothing (blank, a comment), a statement, or a syntax error.
struct LineResult {
  std::optional<syntax::Statement> statement;
  bool end = false;  // a lone `end`
  bool blank = true;
};

// `tree`: scratch space, reused from line to line.
LineResult parse_line(std::string_view text, const SourceFile& file, std::size_t byte, int line,
                      bool in_loop, LineTree& tree) {
  LineResult out;
  tao::pegtl::memory_input<> in(text.data(), text.data() + text.size(), file.str(), byte,
                                static_cast<std::size_t>(line), 1);
  const Converter convert(file, in_loop);
  try {
    if (!parse_into<g::statement>(in, tree)) return out;
    const Node root(tree, 0);
    if (root.children().empty()) return out;
    out.blank = false;
    const Node st = root.children().front();
    if (is<g::end_stmt>(st)) {
      out.end = true;
      out.statement = syntax::Statement{syntax::Broken{}, convert.at(st)};
      return out;
    }
    out.statement = convert.statement(st);
  } catch (StringError& e) {
    out.blank = false;
    out.statement = syntax::Statement{syntax::Broken{std::move(e.diagnostic)},
                                      {file, static_cast<std::uint32_t>(line), 1}};
  } catch (const tao::pegtl::parse_error& pe) {
    out.blank = false;
    const auto& pos = pe.positions().front();
    std::string message(pe.message());
    std::size_t first = 0;
    while (first < text.size() && (text[first] == ' ' || text[first] == '\t')) ++first;
    // A misspelt statement word at the start of the line: name the statement meant.
    if (pos.byte == byte + first && message.starts_with("unexpected text; a statement is one of")) {
      static const std::vector<std::string> kWords = {
          "bondgraph", "include",  "import",   "param",    "bond", "hint", "input", "init",
          "output",    "simulate", "submodel", "instance", "for",  "port", "end"};
      const std::string_view word = first_word(text);
      if (auto m = closest_match(word, kWords))
        message = "unknown statement '" + std::string(word) + "'; did you mean '" + *m + "'?";
    }
    syntax::Broken broken{{Severity::kError,
                           std::move(message),
                           {file, static_cast<std::uint32_t>(pos.line),
                            static_cast<std::uint32_t>(pos.column)},
                           {}}};
    out.statement = syntax::Statement{
        std::move(broken),
        {file, static_cast<std::uint32_t>(line), static_cast<std::uint32_t>(first + 1)}};
  }
  return out;
}

Diagnostic missing_format(const SourceFile& file, int line, std::string_view text) {
  Diagnostic d{Severity::kError,
               "missing format line: a bgsim model starts with 'bondgraph 1'",
               {file, static_cast<std::uint32_t>(line), 1},
               {}};
  // Another bond-graph tool writes YAML into files named .bg: recognise it and say so.
  const bool yaml = text.rfind("---", 0) == 0 || text.find(": ") != std::string_view::npos ||
                    (!text.empty() && text.back() == ':');
  if (yaml) {
    d.notes.push_back(
        {Severity::kNote,
         "this looks like YAML, as another bond-graph tool writes into .bg files; bgsim "
         "reads only its own format",
         {},
         {}});
  }
  return d;
}

}  // namespace

// The blocks open while a file is read: each gathers the statements up to its `end`.
class StatementReader::Blocks {
 public:
  explicit Blocks(std::deque<syntax::Statement>& top) : top_(top) {}

  // Appends to the innermost open block, or to the top level.
  syntax::Statement& add(syntax::Statement st) {
    if (open_.empty()) return top_.emplace_back(std::move(st));
    auto& node = open_.back()->node;
    auto& body = std::holds_alternative<syntax::Submodel>(node)
                     ? std::get<syntax::Submodel>(node).body
                     : std::get<syntax::For>(node).body;
    return body.emplace_back(std::move(st));
  }
  [[nodiscard]] bool empty() const { return open_.empty(); }
  [[nodiscard]] bool in_loop() const {
    return std::any_of(open_.begin(), open_.end(), [](const syntax::Statement* s) {
      return std::holds_alternative<syntax::For>(s->node);
    });
  }
  // The outermost open block: what the old line-recording read as "the block".
  [[nodiscard]] const syntax::Statement* outermost() const {
    return open_.empty() ? nullptr : open_.front();
  }
  void open(syntax::Statement st) { open_.push_back(&add(std::move(st))); }
  void close() {
    auto& node = open_.back()->node;
    if (auto* s = std::get_if<syntax::Submodel>(&node)) s->closed = true;
    if (auto* f = std::get_if<syntax::For>(&node)) f->closed = true;
    open_.pop_back();
  }
  // At the end of the file: the innermost open block given up, not marked closed.
  void leave_open() { open_.pop_back(); }

 private:
  // The top level is a deque, which keeps its elements where they are as it grows at the back
  // and shrinks at the front; a block's statement is the last of its parent's list while it is
  // open, and statements are only appended to the innermost block.
  std::deque<syntax::Statement>& top_;
  std::vector<syntax::Statement*> open_;
};

StatementReader::StatementReader(std::string_view text, std::string file)
    : text_(text),
      source_(file),
      name_(std::move(file)),
      blocks_(std::make_unique<Blocks>(pending_)),
      tree_(std::make_unique<LineTree>()) {}

StatementReader::~StatementReader() = default;

std::optional<syntax::Statement> StatementReader::next() {
  // A top-level statement is complete once another follows it, or a block's once it is closed.
  while (pending_.empty() || (pending_.size() == 1 && !blocks_->empty())) {
    if (done_) break;
    read_line();
  }
  if (pending_.empty()) return std::nullopt;
  syntax::Statement st = std::move(pending_.front());
  pending_.pop_front();
  return st;
}

void StatementReader::read_line() {
  if (begin_ > text_.size()) {
    finish();
    return;
  }
  std::size_t end = text_.find('\n', begin_);
  if (end == std::string_view::npos) end = text_.size();
  // CRLF files (written on Windows) read as LF files: the '\r' is not part of the line.
  const std::size_t stop = end > begin_ && text_[end - 1] == '\r' ? end - 1 : end;
  const std::string_view this_line(text_.data() + begin_, stop - begin_);
  const std::size_t byte = begin_;
  const int line = line_;
  begin_ = end + 1;  // past the end after the last line
  ++line_;
  LineResult r = parse_line(this_line, source_, byte, line, blocks_->in_loop(), *tree_);
  if (r.blank) return;
  syntax::Statement& st = *r.statement;
  if (first_statement_) {
    if (!std::holds_alternative<syntax::Header>(st.node)) {
      // The first statement must be the format line; say that rather than what else went
      // wrong, and read no further: it would only produce noise.
      not_a_model_ = missing_format(source_, line, this_line);
      done_ = true;
      return;
    }
    first_statement_ = false;
    blocks_->add(std::move(st));
    return;
  }
  const bool is_block = std::holds_alternative<syntax::Submodel>(st.node) ||
                        std::holds_alternative<syntax::For>(st.node);
  const std::string_view word = first_word(this_line);
  const bool broken_block = std::holds_alternative<syntax::Broken>(st.node) && !r.end &&
                            (word == "for" || word == "submodel");
  if (r.end) {
    if (blocks_->empty()) {
      st.node = syntax::Broken{
          {Severity::kError, "'end' without a submodel or a for loop", st.location, {}}};
      blocks_->add(std::move(st));
    } else {
      blocks_->close();
    }
  } else if (!blocks_->empty() && (word == "submodel" || word == "include")) {
    // Inside a block: a submodel is defined at the top level, and a block reads no files.
    const syntax::Statement* outer = blocks_->outermost();
    const auto* sub = std::get_if<syntax::Submodel>(&outer->node);
    std::string message;
    if (word == "include") {
      message = std::string("'include' inside ") + (sub ? "a submodel" : "a for loop") +
                " is not allowed";
    } else if (sub) {
      message = "a submodel cannot be defined inside another; close '" + sub->name +
                "' with 'end' first";
    } else {
      message = "a submodel cannot be defined inside a for loop";
    }
    blocks_->add(syntax::Statement{
        syntax::Broken{{Severity::kError, std::move(message), st.location, {}}}, st.location});
  } else if (is_block) {
    blocks_->open(std::move(st));
  } else if (broken_block) {
    // A block header that does not parse still opens its block, so that its body is not read
    // as statements of the file: the error, then a block that is never used.
    const SourceLocation where = st.location;
    blocks_->add(std::move(st));
    syntax::Statement placeholder;
    placeholder.location = where;
    if (word == "for") {
      syntax::For f;
      f.variable.clear();  // no variable: elaborate skips the block
      placeholder.node = std::move(f);
    } else {
      placeholder.node = syntax::Submodel{};  // no name: never defined
    }
    blocks_->open(std::move(placeholder));
  } else {
    blocks_->add(std::move(st));
  }
}

void StatementReader::finish() {
  done_ = true;
  if (first_statement_ && !not_a_model_) {
    not_a_model_ = Diagnostic{Severity::kError,
                              "empty model: a bgsim model starts with 'bondgraph 1'",
                              {source_, 1, 1},
                              {}};
  }
  // Blocks left open at the end of the file are complete as they are (elaborate reports them).
  while (!blocks_->empty()) blocks_->leave_open();
}

syntax::File parse_text(std::string_view text, const std::string& file_name) {
  syntax::File file;
  file.name = file_name;
  StatementReader reader(text, file_name);
  while (std::optional<syntax::Statement> st = reader.next())
    file.statements.push_back(std::move(*st));
  file.not_a_model = reader.not_a_model();
  return file;
}

syntax::Statement parse_input_override(const std::string& line, const std::string& file) {
  const SourceFile source(file);
  LineTree tree;
  LineResult r = parse_line(line, source, 0, 1, false, tree);
  if (r.statement && (std::holds_alternative<syntax::Input>(r.statement->node) ||
                      std::holds_alternative<syntax::Broken>(r.statement->node)))
    return std::move(*r.statement);
  return syntax::Statement{
      syntax::Broken{{Severity::kError,
                      "--input takes NAME=EXPRESSION, one input statement's worth",
                      {source, 1, 1},
                      {}}},
      {source, 1, 1}};
}

std::optional<syntax::Param> parse_override(const std::string& name, const std::string& value,
                                            std::string& error) {
  const std::string line = "param " + name + " = " + value;
  const SourceFile source("--set");
  tao::pegtl::memory_input<> in(line, source.str());
  try {
    LineTree tree;
    const bool matched = parse_into<g::statement>(in, tree);
    const Node root(tree, 0);
    if (!matched || root.children().empty() || !is<g::param_stmt>(root.children()[0])) {
      error = "expected name=value";
      return std::nullopt;
    }
    const Converter convert(source, false);
    syntax::Statement st = convert.statement(root.children()[0]);
    auto param = std::get<syntax::Param>(std::move(st.node));
    if (param.range) {
      error = "a value, not a range ('in' belongs to the model's param statement)";
      return std::nullopt;
    }
    param.value->text = root.children()[0].children()[1].string();  // a setting may be a word
    return param;
  } catch (const tao::pegtl::parse_error& pe) {
    error = std::string(pe.message());
    return std::nullopt;
  } catch (const StringError& e) {  // an expression too deep
    error = e.diagnostic.message;
    return std::nullopt;
  }
}

}  // namespace bondgraph
