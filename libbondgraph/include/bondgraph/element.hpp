#pragma once
/// @file
/// Element kinds, constitutive laws and causality hints.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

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
  kCField,  ///< multiport C-field: coupled displacement stores, one state per port (FieldLaw)
  kIField,  ///< multiport I-field: coupled momentum stores, one state per port (FieldLaw)
  kRField,  ///< multiport R-field: coupled resistances (FieldLaw)
  kICField,  ///< multiport IC-field: one energy over displacement and momentum ports (FieldLaw)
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
/// C-, I-, IC- and R-fields: n ports, a FieldLaw, bonded on named ports like a TF's p1/p2.
[[nodiscard]] constexpr bool is_field(ElementKind k) {
  return k == ElementKind::kCField || k == ElementKind::kIField || k == ElementKind::kRField ||
         k == ElementKind::kICField;
}
/// C-, I- and IC-fields: each port in integral causality is a state.
[[nodiscard]] constexpr bool is_storage_field(ElementKind k) {
  return k == ElementKind::kCField || k == ElementKind::kIField || k == ElementKind::kICField;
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

/// The constitutive law of a multiport field (ElementKind::kCField, kIField, kRField, kICField):
/// a symmetric n × n matrix of expressions over parameters, or (C-, I- and IC-fields) an energy.
///
/// Port i's variables follow the one-port conventions: its flow is the bond flow when the bond
/// points into the field, its effort the bond effort; its state is the displacement q_i (q̇_i =
/// port flow) of a C-field or the momentum p_i (ṗ_i = port effort) of an I-field. The matrix
/// forms relate the port vectors:
///
/// | form | law | field | requirement at the parameters' values |
/// |---|---|---|---|
/// | kStiffness   | e = K q     | C | symmetric, positive semidefinite (an element stiffness with rigid-body modes is) |
/// | kCompliance  | q = C e     | C | symmetric, positive definite |
/// | kInverseMass | f = M⁻¹ p   | I | symmetric, positive semidefinite |
/// | kMass        | p = M f     | I | symmetric, positive definite |
/// | kResistance  | e = R f     | R | symmetric; positive semidefinite for passivity (else a warning) |
/// | kConductance | f = G e     | R | symmetric; positive semidefinite for passivity (else a warning) |
/// | kEnergy      | e_i = ∂H/∂q_i (C), f_i = ∂H/∂p_i (I) | C, I, IC | reads its port variables and parameters only |
///
/// A non-symmetric matrix is refused (Maxwell reciprocity for storage, Onsager for R: put the
/// skew-symmetric part of a resistance into a GY). Entries may read parameters only; moduli that
/// read states are not supported in fields. The energy's port variables are
/// field_port_variable(kind, i): `q1`, `q2`, ... for a C-field, `p1`, `p2`, ... for an I-field.
///
/// An IC-field (an electromagnet's coil and armature, a moving-plate capacitor's charge and gap
/// with a momentum port besides) has both kinds of port, told apart by `momentum`: port i is a
/// momentum port (I-type: ṗ_i = port effort, port flow = ∂H/∂p_i) or a displacement port (C-type:
/// q̇_i = port flow, port effort = ∂H/∂q_i), and its energy reads p_i or q_i accordingly. It takes
/// an energy only.
struct FieldLaw {
  enum class Form : std::uint8_t {
    kStiffness,
    kCompliance,
    kInverseMass,
    kMass,
    kResistance,
    kConductance,
    kEnergy,
  };
  Form form = Form::kStiffness;
  /// n × n, row i for port i; empty for kEnergy.
  std::vector<std::vector<Expr>> matrix;
  /// kEnergy: H over the port variables and parameters [J].
  Expr energy;
  /// Port names, in port order ("p1", "p2", ... when empty). A bond names its port as
  /// Endpoint{field, name}; a bond without a port name takes the next free port in order.
  std::vector<std::string> ports;
  /// kEnergy: the number of ports (the matrix forms take it from the matrix).
  std::size_t energy_ports = 0;
  /// IC-fields: per port, whether it is a momentum (I-type) port. Left empty, the field's check
  /// (BondGraphBuilder::build) fills it from the energy: a port whose variable the energy reads
  /// as `p<i>` is a momentum port, as `q<i>` a displacement port.
  std::vector<bool> momentum;

  /// Number of ports.
  [[nodiscard]] std::size_t size() const {
    return form == Form::kEnergy ? energy_ports : matrix.size();
  }
  /// The name of port i (0-based): ports[i], or "p<i+1>".
  [[nodiscard]] std::string port_name(std::size_t i) const;
  /// Whether port i of a field of kind `kind` is a momentum port: every port of an I-field, the
  /// ports `momentum` marks in an IC-field, none of a C- or R-field.
  [[nodiscard]] bool momentum_port(ElementKind kind, std::size_t i) const {
    return kind == ElementKind::kIField ||
           (kind == ElementKind::kICField && i < momentum.size() && momentum[i]);
  }
  /// The symbol of port i's state in the energy: "p<i+1>" on a momentum port, else "q<i+1>".
  [[nodiscard]] std::string port_variable(ElementKind kind, std::size_t i) const;

  /// A matrix law; `form` must not be kEnergy.
  [[nodiscard]] static FieldLaw linear(Form form, std::vector<std::vector<Expr>> matrix,
                                       std::vector<std::string> ports = {});
  /// An energy H over `ports` port variables (q1.. or p1..).
  [[nodiscard]] static FieldLaw from_energy(Expr energy, std::size_t ports,
                                            std::vector<std::string> port_names = {});
};

/// "stiffness", "compliance", "inverse mass", "mass", "resistance", "conductance", "energy".
[[nodiscard]] std::string_view field_form_name(FieldLaw::Form form);
/// The field kind a form belongs to (kCField for kStiffness, ...); kEnergy gives kCField, though
/// an I-field takes it too.
[[nodiscard]] ElementKind field_kind_of(FieldLaw::Form form);
/// The symbol of port i's (0-based) state in a field's energy: "q<i+1>" for a C-field,
/// "p<i+1>" for an I-field.
[[nodiscard]] std::string field_port_variable(ElementKind kind, std::size_t i);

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
  /// C-, I- and R-fields only.
  FieldLaw field;
  CausalityHint hint;
  SourceLocation location;
};

}  // namespace bondgraph
