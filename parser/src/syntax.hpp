#pragma once
// The syntax tree of a .bg file: what the text says and where, nothing resolved or evaluated.
// parse() makes it from the text (parse.hpp); elaborate() reads it (elaborate.hpp). Every node
// keeps the location of its first character; no node refers back to the text.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "bondgraph/diagnostic.hpp"

namespace bondgraph::syntax {

struct Expr;

/// A name or a string as written, with the `{EXPR}` parts a loop fills in: `m{n+1}_x`,
/// "force{n}.csv". A plain name has no parts (its text is all).
struct Template {
  struct Part {
    std::string text;                  ///< the literal text, or the braces' expression as written
    std::shared_ptr<const Expr> expr;  ///< null for literal text
    SourceLocation location;           ///< of the part's first character (the '{')
  };
  std::vector<Part> parts;
  std::string text;  ///< the whole, as written (a string without its quotes)
  SourceLocation location;

  [[nodiscard]] bool plain() const { return parts.empty(); }
};

/// An expression as written. Operators keep the source's grouping (`a - b - c` is
/// (a − b) − c); a sign read twice cancels, as it does in the language.
struct Expr {
  enum class Kind : std::uint8_t {
    kNumber,    ///< `text` as written
    kName,      ///< `name`
    kCall,      ///< `text` names the function; `operands` are the arguments
    kNegate,    ///< −operands[0]
    kAdd,       ///< operands[0] + operands[1]
    kSubtract,  ///< operands[0] − operands[1]
    kMultiply,
    kDivide,
    kPower,
  };
  Kind kind = Kind::kNumber;
  /// The longest path from this node to a leaf, in nodes (a number: 1). Bounded by the parser
  /// (kMaxExpressionDepth, parse.cpp), so that every stage may recurse over an expression.
  std::uint32_t depth = 1;
  std::string text;
  Template name;
  std::vector<Expr> operands;
  SourceLocation location;
};

/// A unit in brackets: `[N*s/m]`, `[m/s^2]`.
struct Unit {
  struct Factor {
    std::string name;
    std::string power;  ///< "^2", "^-1", or empty
    bool divide = false;
    SourceLocation location, power_location;
  };
  std::vector<Factor> factors;
  SourceLocation location;
};

/// An expression with an optional unit: `4350 / 2 [kg]`.
struct Value {
  Expr expression;
  std::optional<Unit> unit;
  std::string text;  ///< as written, for the settings that are words (`solver = cvode-bdf`)
  SourceLocation location;
};

/// `KEY = VALUE` in `simulate`, `iso8608(...)` and `table(...)`; a table's setting may be a
/// quoted text instead (`column = "force"`).
struct Setting {
  std::string key;
  SourceLocation key_location;
  SourceLocation location;  ///< of the whole setting
  std::optional<Value> value;
  std::optional<Template> quoted;
};

struct Header {
  std::string version;
  SourceLocation version_location;
};
struct Include {
  bool import = false;  ///< `import`: read once however often
  Template path;        ///< without the quotes
  SourceLocation path_location;
};
/// `in LOW .. HIGH` after a parameter's value; either bound may be absent.
struct Range {
  std::optional<Value> low, high;
  SourceLocation location;  ///< of `in`
};
struct Param {
  Template name;
  std::unique_ptr<Value> value;  // by pointer: the statement's size is its smallest kinds'
  std::unique_ptr<Range> range;  // null: any value
};
struct Element {
  std::string kind;  ///< as written: "C", "MTF", "0"
  Template name;
  // By pointer: most elements have one of the two, and a model is mostly elements.
  std::unique_ptr<Value> value;  ///< `= VALUE`
  char law_variable = 0;         ///< `: e = ...` or `: f = ...`; 0 without a law
  std::unique_ptr<Expr> law;
};
/// `C field K ports (a, b) : stiffness = [[...], [...]]`, or `: energy = EXPR`.
struct Field {
  std::string kind = "C";  ///< "C", "I", "IC" or "R"
  Template name;
  std::vector<std::string> ports;  ///< empty: p1, p2, ...
  std::string form;                ///< "stiffness", "mass", "energy", ...
  SourceLocation form_location;
  std::vector<std::vector<Expr>> matrix;  ///< rows; empty for an energy
  std::unique_ptr<Expr> energy;
};
struct Endpoint {
  Template element;
  std::optional<Template> port;
  SourceLocation location;
};
struct Bond {
  std::optional<Template> name;  ///< `bond NAME: a -> b`
  SourceLocation name_location;
  std::vector<Endpoint> ends;  ///< a chain: ends.size() − 1 bonds
  /// Between ends[k] and ends[k + 1]: "->", "->|" or "|->".
  std::vector<std::string> links;
  bool fixed = false;
  SourceLocation fixed_location;
};
struct Hint {
  Template element;
  std::string causality;
  std::string strength;  ///< empty: preferred
};
struct Output {
  Template name;  ///< may be dotted: `cab.acc`
  std::unique_ptr<Expr> expression;
};
struct Init {
  Template name;
  std::unique_ptr<Value> value;
};
struct Input {
  enum class Form : std::uint8_t { kExpression, kRoad, kTable };
  Template name;
  Form form = Form::kExpression;
  std::unique_ptr<Expr> expression;  ///< kExpression
  std::vector<Setting> settings;  ///< kRoad, kTable
  Template table_file;            ///< kTable, without the quotes
  SourceLocation call_location;   ///< of `iso8608(` or `table(`
  std::optional<Unit> unit;       ///< after the value: `... [kN]`
};
struct Simulate {
  std::vector<Setting> settings;
};
struct Statement;
struct Submodel {
  struct Parameter {
    std::string name;
    std::optional<Value> fallback;  ///< the default
    SourceLocation location;
  };
  std::string name;
  std::vector<Parameter> parameters;
  std::vector<Statement> body;
  bool closed = false;  ///< its `end` was found
};
struct For {
  std::string variable;
  SourceLocation variable_location;
  std::unique_ptr<Expr> first, last;
  std::vector<Statement> body;
  bool closed = false;
};
struct Instance {
  struct Argument {
    std::string name;
    Value value;
    SourceLocation location;
  };
  Template name;
  std::string submodel;
  SourceLocation submodel_location;
  std::vector<Argument> arguments;
};
struct Port {
  std::vector<Template> names;
};
/// A line that does not parse, or a block line out of place: its diagnostic, in the place of
/// the statement.
struct Broken {
  Diagnostic diagnostic;
};

struct Statement {
  std::variant<Header, Include, Param, Element, Field, Bond, Hint, Output, Init, Input, Simulate,
               Submodel, For, Instance, Port, Broken>
      node;  // NOLINT: a model's statements are mostly elements and bonds, of about one size
  SourceLocation location;  ///< of the statement's first word
};

/// One file: its statements in order, blocks holding theirs.
struct File {
  std::string name;
  std::vector<Statement> statements;
  /// The first statement is not `bondgraph N`: the file is not read on (and this says why).
  std::optional<Diagnostic> not_a_model;
};

}  // namespace bondgraph::syntax
