#pragma once
// What elaborate() gives check(): the model's statements in order, flat, every name its full
// name (`front_spring`), every expression built (loop variables as numbers, units as SI
// scales), each located at its source with the instance and iteration it was made for. The
// diagnostics of elaboration stand in the list where they arose, so that a model's errors are
// reported in the order of its text.

#include <map>
#include <memory>
#include <unordered_set>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "bondgraph/bond_graph.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/dimensions.hpp"
#include "bondgraph/expression.hpp"
#include "chunked.hpp"

namespace bondgraph::elaborated {

/// One bound of a parameter's range, in SI: `L`, `0.5 [m]`.
struct Bound {
  Expr expression;
  std::optional<Dimension> unit;  // as written
  SourceLocation location;
};
/// `in LOW .. HIGH`: the values a parameter may take, bounds included.
struct ParamRange {
  std::optional<Bound> low, high;
  SourceLocation location;
};

struct Param {
  std::string name;
  Expr expression;
  double scale = 1.0;
  SourceLocation location;
  std::optional<Dimension> unit;      // as written: [kg]
  std::shared_ptr<const ParamRange> range;  // null: any value
};

struct Element {
  std::string name;
  ElementKind kind = ElementKind::kZero;
  std::optional<Expr> value;      // "= expr [unit]", in SI
  std::optional<Dimension> unit;  // of the value, when written
  std::optional<char> law_var;    // ": e = ..." or ": f = ..."
  std::optional<Expr> law;
  // A C-, I- or R-field's law; by pointer: most elements are not fields.
  std::unique_ptr<FieldLaw> field;
  SourceLocation location;
};

struct Endpoint {
  std::string element;
  std::string port;
  SourceLocation location;
};

struct Bond {
  Endpoint tail, head;
  std::string name;
  CausalityHint hint;
  SourceLocation location;
};

struct Hint {
  std::string element;
  std::string causality;
  HintStrength strength = HintStrength::kPreferred;
  SourceLocation location;
};

struct Output {
  std::string name;
  Expr expression;
  SourceLocation location;
};

struct Init {
  std::string name;
  Expr value;  // in SI
  SourceLocation location;
  std::optional<Dimension> unit;
};

/// `KEY = VALUE` of `simulate`, `iso8608(...)` or `table(...)`.
struct Setting {
  std::string name;
  Expr expression;  // 0 for a quoted text
  double scale = 1.0;
  std::optional<Dimension> unit;
  std::string text;  // as written, blanks removed; a quoted text with its quotes
  bool quoted = false;
  SourceLocation location;  // of the key (simulate) or of the whole setting (calls)
};

struct Input {
  enum class Form : std::uint8_t { kExpression, kRoad, kTable, kDelay, kRate };
  std::string name;
  SourceLocation location;
  Form form = Form::kExpression;
  Expr expression;  // kExpression, as written (before the unit's scale)
  // The unit after the value, if any: its SI scale and dimension.
  bool has_unit = false;
  double unit_scale = 1.0;
  Dimension unit_dimension;
  SourceLocation unit_location;
  // kDelay, kRate: the call's arguments as written.
  std::vector<Expr> arguments;
  std::vector<SourceLocation> argument_locations;
  SourceLocation call_location;   // of `iso8608(`, `table(`, `delay(`, `rate(`
  std::vector<Setting> settings;  // kRoad, kTable
  std::string table_file;         // kTable: as the model names it
  std::string table_path;         // kTable: relative to the model file that names it
  SourceLocation file_location;   // kTable: of the quoted name
  bool command_line = false;      // from --input NAME=EXPR
};

/// A diagnostic of elaboration, in its place; `stop`: the model is refused here (a budget was
/// spent), and nothing after it is checked.
struct Report {
  Diagnostic diagnostic;
  bool stop = false;
};

/// The settings of one `simulate` statement.
struct Simulate {
  std::vector<Setting> settings;
};

// The rare, large statements are held by pointer, so that a model of a million elements and
// bonds does not pay their size for each; a bond too (288 bytes, its two ends located), which
// would make every statement, a parameter's as well, 296 bytes instead of 160.
using Statement =
    std::variant<Param, Element, std::unique_ptr<Bond>, Hint, Output, Init, std::unique_ptr<Input>,
                 std::unique_ptr<Simulate>, std::unique_ptr<Report>>;
// Every statement costs this whatever its kind: a member added to one kind is paid by all (a
// model of 3.4·10⁶ parameters, 100 MB, holds that many). 64-bit libstdc++'s sizes.
static_assert(sizeof(void*) != 8 || sizeof(Statement) <= 160,
              "a statement kind grew: hold its large part by pointer, as Bond's");

/// A `--set NAME=VALUE`, read as `param NAME = VALUE` is (in the model's top-level scope).
struct Override {
  std::string key, text;
  std::string problem;  // why it does not parse; empty when it does
  Expr expression;
  double scale = 1.0;
  std::optional<Dimension> unit;
  std::string value_text;               // the value as written, for a setting that is a word
  std::vector<Diagnostic> diagnostics;  // of its expression and unit
};

struct Model {
  ChunkedDeque<Statement> statements;  // a model of 10⁷ statements grows without moving any
  std::vector<Override> overrides;  // in the order given
  int version = 1;
  std::map<std::string, std::map<std::string, std::string>> instance_ports;  // instance → port → element
  std::map<std::string, SourceLocation> instances;
  // Parameters read by loop bounds and `{EXPR}` in names: the model's structure depends on them,
  // so they are read, though no statement's expression names them.
  std::unordered_set<std::string> constant_reads;
};

}  // namespace bondgraph::elaborated
