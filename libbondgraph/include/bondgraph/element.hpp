#pragma once
/// @file
/// Element kinds, constitutive laws and causality hints.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/expression.hpp"

namespace bondgraph {

enum class ElementKind : std::uint8_t {
  kSe,    ///< effort source
  kSf,    ///< flow source
  kMSe,   ///< modulated effort source
  kMSf,   ///< modulated flow source
  kI,     ///< inertia (momentum store)
  kC,     ///< capacitance / compliance (displacement store)
  kR,     ///< resistance
  kTF,    ///< transformer: e1 = m e2, f2 = m f1
  kMTF,   ///< modulated transformer
  kGY,    ///< gyrator: e1 = r f2, e2 = r f1
  kMGY,   ///< modulated gyrator
  kZero,  ///< 0-junction: common effort, flows sum to zero
  kOne,   ///< 1-junction: common flow, efforts sum to zero
};

/// "Se", "MTF", "0", "1", ...
[[nodiscard]] std::string_view kind_name(ElementKind kind);
/// The kind written `name` ("Se", "0", ...), if any.
[[nodiscard]] std::optional<ElementKind> kind_from_name(std::string_view name);

[[nodiscard]] constexpr bool is_source(ElementKind k) {
  return k == ElementKind::kSe || k == ElementKind::kSf || k == ElementKind::kMSe ||
         k == ElementKind::kMSf;
}
[[nodiscard]] constexpr bool is_effort_source(ElementKind k) {
  return k == ElementKind::kSe || k == ElementKind::kMSe;
}
[[nodiscard]] constexpr bool is_storage(ElementKind k) {
  return k == ElementKind::kI || k == ElementKind::kC;
}
[[nodiscard]] constexpr bool is_junction(ElementKind k) {
  return k == ElementKind::kZero || k == ElementKind::kOne;
}
[[nodiscard]] constexpr bool is_transformer(ElementKind k) {
  return k == ElementKind::kTF || k == ElementKind::kMTF;
}
[[nodiscard]] constexpr bool is_gyrator(ElementKind k) {
  return k == ElementKind::kGY || k == ElementKind::kMGY;
}
[[nodiscard]] constexpr bool is_two_port(ElementKind k) {
  return is_transformer(k) || is_gyrator(k);
}
[[nodiscard]] constexpr bool is_modulated(ElementKind k) {
  return k == ElementKind::kMSe || k == ElementKind::kMSf || k == ElementKind::kMTF ||
         k == ElementKind::kMGY;
}
/// One-port elements take exactly one bond: sources, storage and R.
[[nodiscard]] constexpr bool is_one_port(ElementKind k) {
  return is_source(k) || is_storage(k) || k == ElementKind::kR;
}

/// The constitutive law of an I, C or R element.
///
/// Linear laws take one coefficient: inertia I in f = p/I, compliance C in e = q/C, resistance R
/// in e = R f. Nonlinear laws are expressions in the element's port variable, whose symbol is
/// given by port_variable(): I `f = φ(p)`, C `e = φ(q)`, R `e = φ(f)` (resistance form) or
/// `f = φ(e)` (conductance form). Besides parameters, a coefficient or law may read `t`, the
/// signals declared with BondGraphBuilder::add_signal() and the system's own variables
/// (state_of(), effort_of(), flow_of()): a resistance that depends on a valve's opening, an
/// inductance that depends on an armature's position.
struct ConstitutiveLaw {
  enum class Form : std::uint8_t {
    kLinear,    ///< `expression` is the coefficient (inertia, compliance, resistance)
    kEffortOf,  ///< `expression` gives the effort: C in q, R in f
    kFlowOf,    ///< `expression` gives the flow: I in p, R in e
  };
  Form form = Form::kLinear;
  Expr expression;  ///< coefficient or law; may mention parameter names

  [[nodiscard]] static ConstitutiveLaw linear(Expr coefficient) {
    return {Form::kLinear, std::move(coefficient)};
  }
  [[nodiscard]] static ConstitutiveLaw effort(Expr law) {
    return {Form::kEffortOf, std::move(law)};
  }
  [[nodiscard]] static ConstitutiveLaw flow(Expr law) { return {Form::kFlowOf, std::move(law)}; }
};

/// The symbol that stands for the element's own port variable in a nonlinear law:
/// "p" for I, "q" for C, "f" for an R in effort form and "e" for an R in flow form; "" otherwise.
[[nodiscard]] std::string_view port_variable(ElementKind kind, ConstitutiveLaw::Form form);

/// How strongly a causality hint binds. The ranking follows 20-sim's: a fixed hint is obeyed or
/// reported as a conflict, a preferred one is honoured before the default rules apply, and an
/// indifferent element is decided last, by whatever the rest of the graph implies.
enum class HintStrength : std::uint8_t { kNone, kIndifferent, kPreferred, kFixed };

/// A causality hint on an element (its own bond) or on a bond.
struct CausalityHint {
  HintStrength strength = HintStrength::kNone;
  /// For an element hint: whether the element sets the effort on its bond. For a bond hint: whether
  /// the bond's tail (the element power flows from) sets the effort.
  bool sets_effort = false;

  /// Integral causality for a storage element: C sets the effort, I sets the flow.
  [[nodiscard]] static CausalityHint integral(ElementKind storage, HintStrength strength) {
    return {strength, storage == ElementKind::kC};
  }
  /// Derivative causality for a storage element: I sets the effort, C sets the flow.
  [[nodiscard]] static CausalityHint derivative(ElementKind storage, HintStrength strength) {
    return {strength, storage == ElementKind::kI};
  }
  [[nodiscard]] bool active() const { return strength != HintStrength::kNone; }
};

/// The system's own variables, as an element's value, modulus or law reads them:
/// `state_of("angle")` is the state (momentum or displacement) of the storage element `angle`,
/// `effort_of(X)` and `flow_of(X)` the effort and flow of bond X, or of the one bond of element X.
/// They are symbols named as written ("state(angle)", "effort(b3)"); BondGraphBuilder::build()
/// replaces them by the names the derivation uses: `p_X` / `q_X` for a state, `e_B` / `f_B` for
/// bond B's variables (which an expression may also name directly). An element that reads them is
/// *state-modulated*: its modulus or law is evaluated on the state at every instant, and the
/// equations are nonlinear.
[[nodiscard]] Expr state_of(std::string_view element);
[[nodiscard]] Expr effort_of(std::string_view target);
[[nodiscard]] Expr flow_of(std::string_view target);

/// One node of a bond graph.
struct Element {
  std::string name;
  ElementKind kind = ElementKind::kOne;
  /// Sources: their effort or flow (a number, a parameter or an input name); TF/GY: the modulus;
  /// modulated elements: the modulating expression, which may read inputs, `t` and the system's
  /// own variables (state_of(), effort_of(), flow_of()). Unused for I, C, R and junctions.
  Expr parameter;
  /// I, C and R only.
  ConstitutiveLaw law;
  CausalityHint hint;
  SourceLocation location;
};

}  // namespace bondgraph
