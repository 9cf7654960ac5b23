#pragma once
// The .bg grammar (PEGTL). One statement per line; each line is parsed on its own, so that a
// file with several syntax errors reports all of them. Error messages live in one table below,
// keyed by rule: a rule with a message raises it when it fails (PEGTL must_if). Blocks
// (`submodel` ... `end`, `for` ... `end`) are a statement each for their opening and closing
// lines; parse.cpp gathers the lines between into the block's body.

#include <type_traits>

#include <tao/pegtl.hpp>

namespace bondgraph::bg {

namespace pegtl = tao::pegtl;
using namespace pegtl;  // NOLINT(google-build-using-namespace): grammar vocabulary

// --- lexical ---------------------------------------------------------------------------------
// Rules named expect_* carry an error message and raise it when they fail: they stand where the
// grammar has committed (after a keyword or an operator). Every other rule fails quietly.
struct comment : seq<one<'#'>, until<eolf>> {};
struct sp : star<blank> {};
struct sp1 : plus<blank> {};
// A keyword's space, where nothing else may follow it (raises its message).
struct expect_space : sp1 {};

// A word of the language, a function, a setting's key: letters, digits and '_'.
struct plain_identifier
    : seq<ranges<'a', 'z', 'A', 'Z', '_'>, star<ranges<'a', 'z', 'A', 'Z', '0', '9', '_'>>> {};
// A name, which may hold `{EXPR}` parts that a loop fills in: m{n}, c{i}_{j + 1}.
struct expression;
struct expect_expression;
struct brace_close : one<'}'> {};
struct name_expression : if_must<one<'{'>, star<blank>, expect_expression, star<blank>, brace_close> {};
struct identifier : seq<ranges<'a', 'z', 'A', 'Z', '_'>,
                        star<sor<ranges<'a', 'z', 'A', 'Z', '0', '9', '_'>, name_expression>>> {};
template <typename Key>
struct keyword : seq<Key, not_at<ranges<'a', 'z', 'A', 'Z', '0', '9', '_'>>> {};

struct digits : plus<digit> {};
struct expect_digits : digits {};
struct exponent : seq<one<'e', 'E'>, opt<one<'+', '-'>>, expect_digits> {};
struct number
    : seq<sor<seq<digits, opt<not_at<TAO_PEGTL_STRING("..")>, one<'.'>, star<digit>>>,
              seq<one<'.'>, digits>>,
          opt<exponent>> {};

// --- units: [kg], [N/m], [N*s/m], [m/s^2], [km/h] -------------------------------------------
struct unit_name : plus<ranges<'a', 'z', 'A', 'Z'>> {};
struct unit_power : seq<one<'^'>, opt<one<'-'>>, expect_digits> {};
struct unit_factor : sor<seq<unit_name, opt<unit_power>>, one<'1'>> {};
struct unit_operator : one<'*', '/'> {};
struct unit_body : seq<sp, unit_factor, star<sp, unit_operator, sp, unit_factor>, sp> {};
struct unit_close : one<']'> {};
struct unit : if_must<one<'['>, unit_body, unit_close> {};

// --- expressions -----------------------------------------------------------------------------
struct open_paren : one<'('> {};
struct close_paren : one<')'> {};
struct argument_list : opt<expression, star<sp, one<','>, sp, expect_expression>> {};
struct function_name : plain_identifier {};
struct call : seq<function_name, sp, open_paren, sp, argument_list, sp, must<close_paren>> {};
// A name, or a field's port: `K.a` (state(K.a), effort(K.a)).
// (Its parts are not nodes of their own: a symbol is the commonest node of a model.)
struct symbol_part : seq<ranges<'a', 'z', 'A', 'Z', '_'>,
                         star<sor<ranges<'a', 'z', 'A', 'Z', '0', '9', '_'>, name_expression>>> {};
struct symbol : seq<symbol_part, opt<one<'.'>, symbol_part>> {};
struct parenthesised : if_must<open_paren, sp, expect_expression, sp, close_paren> {};
struct operand : sor<number, call, symbol, parenthesised> {};
struct unary;
struct expect_operand;
struct power_operator : one<'^'> {};
struct power : seq<operand, opt<sp, power_operator, sp, expect_operand>> {};
struct negate : one<'-'> {};
struct unary : sor<seq<negate, sp, expect_operand>, seq<one<'+'>, sp, expect_operand>, power> {};
struct expect_operand : unary {};
struct product_operator : one<'*', '/'> {};
struct product : seq<unary, star<sp, product_operator, sp, expect_operand>> {};
struct sum_operator : one<'+', '-'> {};
struct expect_product : product {};
struct sum : seq<product, star<sp, sum_operator, sp, expect_product>> {};
// A wrapper, not a synonym: deriving from sum would make the node an "expression" and let the
// parse tree drop the sum node that the lowering reads.
struct expression : seq<sum> {};
struct expect_expression : expression {};
struct value : seq<expression, opt<sp, unit>> {};
struct expect_value : value {};

// --- statements ------------------------------------------------------------------------------
struct version : digits {};
struct expect_version : version {};
struct header : seq<keyword<TAO_PEGTL_STRING("bondgraph")>, sp1, expect_version> {};

struct string_literal : seq<one<'"'>, star<not_one<'"', '\n'>>, one<'"'>> {};
struct include_path : string_literal {};
struct include_stmt : if_must<keyword<TAO_PEGTL_STRING("include")>, sp, include_path> {};
// `import` reads a file once however often it is imported or included: shared definitions.
struct import_stmt : if_must<keyword<TAO_PEGTL_STRING("import")>, sp, include_path> {};

struct name : identifier {};
struct expect_name : name {};
struct assign : one<'='> {};
struct expect_equals : assign {};
// `in LOW .. HIGH` after a parameter's value: the values it may take (either bound may be left
// out, not both).
struct range_low : value {};
struct range_high : value {};
struct range_dots : TAO_PEGTL_STRING("..") {};
struct expect_range_dots : range_dots {};
struct param_range : if_must<keyword<TAO_PEGTL_STRING("in")>, sp, opt<range_low>, sp,
                             expect_range_dots, sp, opt<range_high>> {};
struct param_stmt : if_must<keyword<TAO_PEGTL_STRING("param")>, expect_space, expect_name, sp, expect_equals,
                            sp, expect_value, opt<sp, param_range>> {};

struct kind : sor<TAO_PEGTL_STRING("MSe"), TAO_PEGTL_STRING("MSf"), TAO_PEGTL_STRING("MTF"),
                  TAO_PEGTL_STRING("MGY"), TAO_PEGTL_STRING("Se"), TAO_PEGTL_STRING("Sf"),
                  TAO_PEGTL_STRING("TF"), TAO_PEGTL_STRING("GY"), one<'I', 'C', 'R', '0', '1'>> {};
struct law_variable : one<'e', 'f'> {};
struct law : seq<law_variable, sp, expect_equals, sp, expect_expression> {};
struct expect_law : law {};
struct colon : one<':'> {};
struct expect_colon : colon {};
struct element_value : sor<seq<assign, sp, expect_value>, seq<colon, sp, expect_law>> {};
struct element_stmt : seq<kind, sp1, expect_name, sp, opt<element_value>> {};

struct port : identifier {};
struct expect_port : port {};
struct endpoint : seq<identifier, opt<one<'.'>, expect_port>> {};
struct expect_endpoint : endpoint {};
struct link_stroke_head : TAO_PEGTL_STRING("->|") {};
struct link_stroke_tail : TAO_PEGTL_STRING("|->") {};
struct link_plain : TAO_PEGTL_STRING("->") {};
struct link : sor<link_stroke_head, link_stroke_tail, link_plain> {};
struct bond_name : seq<identifier, sp, colon> {};
struct fixed : keyword<TAO_PEGTL_STRING("fixed")> {};
struct bond_chain : seq<expect_endpoint, plus<sp, link, sp, expect_endpoint>> {};
struct expect_bond_chain : bond_chain {};
struct bond_stmt : if_must<keyword<TAO_PEGTL_STRING("bond")>, expect_space, opt<bond_name, sp>,
                           expect_bond_chain, opt<sp1, fixed>> {};

struct hint_causality
    : sor<keyword<TAO_PEGTL_STRING("integral")>, keyword<TAO_PEGTL_STRING("derivative")>,
          keyword<TAO_PEGTL_STRING("resistance")>, keyword<TAO_PEGTL_STRING("conductance")>> {};
struct expect_hint_causality : hint_causality {};
struct hint_strength
    : sor<keyword<TAO_PEGTL_STRING("fixed")>, keyword<TAO_PEGTL_STRING("preferred")>,
          keyword<TAO_PEGTL_STRING("indifferent")>> {};
struct hint_stmt : if_must<keyword<TAO_PEGTL_STRING("hint")>, expect_space, expect_name, sp1,
                           expect_hint_causality, opt<sp1, hint_strength>> {};

// `init K.a = ...`: a field's port is named with its field.
struct init_name : seq<identifier, opt<one<'.'>, identifier>> {};
struct expect_init_name : init_name {};
struct init_stmt : if_must<keyword<TAO_PEGTL_STRING("init")>, expect_space, expect_init_name, sp, expect_equals,
                           sp, expect_value> {};

// Output names may be dotted ("cab.acc"): generated models group outputs by point.
struct output_name : seq<identifier, star<one<'.'>, identifier>> {};
struct expect_output_name : output_name {};
struct output_stmt : if_must<keyword<TAO_PEGTL_STRING("output")>, expect_space, expect_output_name, sp,
                             expect_equals, sp, expect_expression> {};

struct setting_value : value {};
struct expect_setting_value : setting_value {};
struct setting_key : plain_identifier {};
struct expect_setting_key : setting_key {};
struct setting : seq<expect_setting_key, sp, expect_equals, sp, expect_setting_value> {};
struct road_call : seq<keyword<TAO_PEGTL_STRING("iso8608")>, sp, open_paren, sp,
                       opt<setting, star<sp, one<','>, sp, setting>>, sp, must<close_paren>> {};
// table("file.csv", column = "force", interpolation = hold, extrapolate = error)
struct table_file : string_literal {};
struct setting_text : string_literal {};
struct table_setting
    : seq<expect_setting_key, sp, expect_equals, sp, sor<setting_text, expect_setting_value>> {};
struct table_call : seq<keyword<TAO_PEGTL_STRING("table")>, sp, open_paren, sp, table_file,
                        star<sp, one<','>, sp, table_setting>, sp, must<close_paren>> {};
// An expression or a table may carry a unit: `input F = table("f.csv") [kN]`.
struct input_stmt : if_must<keyword<TAO_PEGTL_STRING("input")>, expect_space, expect_name, sp, expect_equals,
                            sp, sor<road_call, table_call, expect_expression>, opt<sp, unit>> {};

struct simulate_stmt : if_must<keyword<TAO_PEGTL_STRING("simulate")>, expect_space, setting,
                               star<sp, one<','>, sp, setting>> {};

// C field K ports (a, b) : stiffness = [[k1 + k2, -k2], [-k2, k2]]
// I field M : mass = [[m, 0], [0, m]]      R field D : resistance = [[...]]
// C field H ports (a, b) : energy = k / 2 * (q1^2 + q2^2)     (q1.., p1.. by port position)
struct field_kind : sor<TAO_PEGTL_STRING("IC"), one<'C', 'I', 'R'>> {};
struct field_port : plain_identifier {};
struct expect_field_port : field_port {};
struct field_ports : if_must<keyword<TAO_PEGTL_STRING("ports")>, sp, open_paren, sp,
                             expect_field_port, star<sp, one<','>, sp, expect_field_port>, sp,
                             close_paren> {};
struct field_form : plain_identifier {};
struct expect_field_form : field_form {};
struct bracket_close : one<']'> {};
struct matrix_row : if_must<one<'['>, sp, expect_expression,
                            star<sp, one<','>, sp, expect_expression>, sp, bracket_close> {};
struct expect_matrix_row : matrix_row {};
struct matrix : seq<one<'['>, sp, expect_matrix_row, star<sp, one<','>, sp, expect_matrix_row>, sp,
                    must<bracket_close>> {};
struct field_law : sor<matrix, expect_expression> {};
struct field_stmt
    : seq<field_kind, sp1, keyword<TAO_PEGTL_STRING("field")>, sp1, name,
          must<sp, opt<field_ports, sp>, expect_colon, sp, expect_field_form, sp, expect_equals,
               sp, field_law>> {};

// submodel NAME(P, Q = DEFAULT) ... end
struct submodel_name : plain_identifier {};
struct expect_submodel_name : submodel_name {};
struct submodel_param : seq<name, opt<sp, assign, sp, expect_value>> {};
struct expect_submodel_param : submodel_param {};
struct submodel_params : seq<open_paren, sp,
                             opt<submodel_param, star<sp, one<','>, sp, expect_submodel_param>>,
                             sp, must<close_paren>> {};
struct expect_submodel_params : sor<submodel_params, at<sp, sor<comment, eolf>>> {};
struct submodel_stmt
    : if_must<keyword<TAO_PEGTL_STRING("submodel")>, sp, expect_submodel_name, sp,
              expect_submodel_params> {};
// for VAR = FIRST .. LAST ... end
struct loop_variable : plain_identifier {};
struct loop_first : expression {};
struct loop_last : expression {};
struct for_header : seq<loop_variable, sp, one<'='>, sp, loop_first, sp, TAO_PEGTL_STRING(".."), sp,
                        loop_last> {};
struct expect_for_header : for_header {};
struct for_stmt : if_must<keyword<TAO_PEGTL_STRING("for")>, sp, expect_for_header> {};
struct end_stmt : keyword<TAO_PEGTL_STRING("end")> {};
// instance X = SUBMODEL(P = VALUE, ...)
struct submodel_ref : plain_identifier {};
struct expect_submodel_ref : submodel_ref {};
struct argument : seq<name, sp, assign, sp, expect_value> {};
struct expect_argument : argument {};
struct arguments
    : if_must<open_paren, sp, opt<argument, star<sp, one<','>, sp, expect_argument>>, sp,
              close_paren> {};
struct instance_stmt : if_must<keyword<TAO_PEGTL_STRING("instance")>, expect_space, expect_name, sp,
                               expect_equals, sp, expect_submodel_ref, sp, opt<arguments>> {};
// port A, B: the elements of a submodel that bonds outside it may reach
struct port_stmt : if_must<keyword<TAO_PEGTL_STRING("port")>, expect_space, expect_name,
                           star<sp, one<','>, sp, expect_name>> {};

struct statement_body
    : sor<header, include_stmt, import_stmt, param_stmt, bond_stmt, hint_stmt, output_stmt,
          input_stmt, init_stmt, simulate_stmt, submodel_stmt, for_stmt, end_stmt, instance_stmt,
          port_stmt, field_stmt, element_stmt> {};
struct statement_end : seq<sp, sor<comment, eolf>> {};
struct expect_statement_end : statement_end {};
struct statement : seq<sp, opt<statement_body>, expect_statement_end> {};

// --- error messages, one table ---------------------------------------------------------------
template <typename>
inline constexpr const char* error_message = nullptr;
template <>
inline constexpr auto error_message<expect_version> =
    "expected the format version after 'bondgraph' (e.g. 'bondgraph 1')";
template <>
inline constexpr auto error_message<include_path> = "expected a quoted file name after 'include'";
template <>
inline constexpr auto error_message<table_file> =
    "expected the quoted name of a CSV file: table(\"file.csv\", column = \"name\")";
template <>
inline constexpr auto error_message<expect_name> = "expected a name";
template <>
inline constexpr auto error_message<expect_range_dots> =
    "expected '..' in the parameter's range: in LOW .. HIGH";
template <>
inline constexpr auto error_message<expect_setting_key> = "expected a name";
template <>
inline constexpr auto error_message<expect_init_name> = "expected a name";
template <>
inline constexpr auto error_message<brace_close> = "'{' in a name needs its '}'";
template <>
inline constexpr auto error_message<expect_submodel_name> =
    "expected a submodel name: submodel NAME(PARAM, PARAM = DEFAULT)";
template <>
inline constexpr auto error_message<expect_submodel_param> =
    "expected a parameter: NAME or NAME = DEFAULT";
template <>
inline constexpr auto error_message<expect_submodel_params> =
    "expected the parameters in parentheses after the submodel name";
template <>
inline constexpr auto error_message<expect_for_header> = "expected 'for NAME = FIRST .. LAST'";
template <>
inline constexpr auto error_message<expect_submodel_ref> =
    "expected the submodel: instance NAME = SUBMODEL(PARAM = VALUE, ...)";
template <>
inline constexpr auto error_message<expect_argument> = "arguments are named: PARAM = VALUE";
template <>
inline constexpr auto error_message<expect_field_port> = "expected a port name";
template <>
inline constexpr auto error_message<expect_colon> =
    "expected ': FORM = ...' after the field's name (or its ports)";
template <>
inline constexpr auto error_message<expect_field_form> =
    "expected the field's form: stiffness, compliance, mass, inverse_mass, resistance, "
    "conductance or energy";
template <>
inline constexpr auto error_message<bracket_close> = "expected ']'";
template <>
inline constexpr auto error_message<expect_matrix_row> =
    "expected a row of the matrix in brackets: [a, b]";
template <>
inline constexpr auto error_message<expect_output_name> =
    "expected an output name (letters, digits, '_', parts joined by '.')";
template <>
inline constexpr auto error_message<expect_equals> = "expected '='";
template <>
inline constexpr auto error_message<expect_value> = "expected an expression";
template <>
inline constexpr auto error_message<expect_expression> = "expected an expression";
template <>
inline constexpr auto error_message<expect_operand> =
    "expected an operand: a number, a name, a call or '('";
template <>
inline constexpr auto error_message<expect_product> =
    "expected an operand: a number, a name, a call or '('";
template <>
inline constexpr auto error_message<close_paren> = "expected ')'";
template <>
inline constexpr auto error_message<unit_body> = "expected a unit, e.g. [kg], [N/m], [m/s^2]";
template <>
inline constexpr auto error_message<unit_close> =
    "expected ']' to close the unit (powers are written m^2, products N*s)";
template <>
inline constexpr auto error_message<expect_digits> = "expected digits";
template <>
inline constexpr auto error_message<expect_law> = "expected a law 'e = ...' or 'f = ...'";
template <>
inline constexpr auto error_message<expect_port> = "expected a port name after '.'";
template <>
inline constexpr auto error_message<expect_endpoint> = "expected an element name";
template <>
inline constexpr auto error_message<expect_bond_chain> =
    "expected a bond 'a -> b', optionally chained 'a -> b -> c'";
template <>
inline constexpr auto error_message<expect_hint_causality> =
    "expected integral, derivative, resistance or conductance";
template <>
inline constexpr auto error_message<expect_setting_value> = "expected a value";
template <>
inline constexpr auto error_message<expect_space> = "expected a space after the keyword";
template <>
inline constexpr auto error_message<expect_statement_end> =
    "unexpected text; a statement is one of: bondgraph, include, import, param, an element (Se "
    "Sf MSe MSf I C R TF MTF GY MGY 0 1), bond, hint, input, init, output, simulate, submodel, "
    "instance, for";

struct errors {
  template <typename Rule>
  static constexpr auto message = error_message<Rule>;
};
// Nesting depth of expressions, bounded so that no input can exhaust the stack: every level of
// parentheses, unary sign or power costs a few recursive calls of the parser.
struct nesting {
  int depth = 0;
  static constexpr int kLimit = 200;
};

template <typename T, typename First, typename... Rest>
T* find_state(First& first, Rest&... rest) {
  if constexpr (std::is_same_v<std::decay_t<First>, T>) {
    return &first;
  } else if constexpr (sizeof...(Rest) > 0) {
    return find_state<T>(rest...);
  } else {
    return nullptr;
  }
}

// Rules without a message fail quietly instead of raising (the third argument to must_if).
template <typename Rule>
struct control : must_if<errors, normal, false>::control<Rule> {
  using base = must_if<errors, normal, false>::control<Rule>;
  static constexpr bool counted =
      std::is_same_v<Rule, unary> || std::is_same_v<Rule, expect_operand>;

  template <typename ParseInput, typename... States>
  static void start(const ParseInput& in, States&... st) {
    base::start(in, st...);
    if constexpr (counted) {
      if (nesting* n = find_state<nesting>(st...); n != nullptr && ++n->depth > nesting::kLimit) {
        n->depth = 0;
        throw parse_error("expression nested too deeply (more than 200 levels)", in);
      }
    }
  }
  template <typename ParseInput, typename... States>
  static void success(const ParseInput& in, States&... st) {
    if constexpr (counted) leave(st...);
    base::success(in, st...);
  }
  template <typename ParseInput, typename... States>
  static void failure(const ParseInput& in, States&... st) {
    if constexpr (counted) leave(st...);
    base::failure(in, st...);
  }

 private:
  template <typename... States>
  static void leave(States&... st) {
    if (nesting* n = find_state<nesting>(st...); n != nullptr && n->depth > 0) --n->depth;
  }
};

// The nodes the syntax tree keeps (parse.cpp), each rule by its place in one list; all other
// rules are transparent. A `folded` rule is kept only when it has more than one child, and is
// otherwise replaced by its child: these two are kept so that the nesting counter in `control`
// sees them, and folded so that the tree keeps its shape.
template <typename... Rules>
struct rule_list {
  static constexpr int size = sizeof...(Rules);
};
using kept_rules = rule_list<
    version, expect_version, include_path, name, expect_name, expect_output_name, kind,
    law_variable, value, expect_value, setting_value, expect_setting_value, unit, unit_name,
    unit_power, unit_operator, number, symbol, call, identifier, negate, power, product,
    expect_product, sum, product_operator, sum_operator, endpoint, expect_endpoint, port,
    expect_port, expect_hint_causality, link_stroke_head, link_stroke_tail, link_plain, bond_name,
    fixed, hint_causality, hint_strength, setting, header, include_stmt, import_stmt, param_stmt,
    param_range, range_low, range_high, element_stmt, bond_stmt, hint_stmt, output_stmt,
    input_stmt, init_stmt, road_call, simulate_stmt, law, table_call, table_file, table_setting,
    setting_text, expect_law, assign, colon, name_expression, function_name, setting_key,
    expect_setting_key, submodel_stmt, submodel_name, expect_submodel_name, submodel_param,
    expect_submodel_param, for_stmt, loop_variable, loop_first, loop_last, end_stmt, instance_stmt,
    submodel_ref, expect_submodel_ref, argument, expect_argument, port_stmt, field_stmt, field_kind,
    field_port, expect_field_port, field_form, expect_field_form, matrix, matrix_row,
    expect_matrix_row, expect_init_name>;
using folded_rules = rule_list<unary, expect_operand>;

template <typename Rule, typename... Rules>
constexpr int position_in(rule_list<Rules...> /*list*/) {
  int i = 0;
  int found = -1;
  ((std::is_same_v<Rule, Rules> && found < 0 ? (found = i) : 0, ++i), ...);
  return found;
}
/// The node type of `Rule` in the syntax tree: its place among the kept rules, then the folded
/// ones; −1 for a transparent rule.
template <typename Rule>
inline constexpr int node_type =
    position_in<Rule>(kept_rules{}) >= 0
        ? position_in<Rule>(kept_rules{})
        : (position_in<Rule>(folded_rules{}) >= 0
               ? kept_rules::size + position_in<Rule>(folded_rules{})
               : -1);
template <typename Rule>
inline constexpr bool folded = position_in<Rule>(folded_rules{}) >= 0;

}  // namespace bondgraph::bg
