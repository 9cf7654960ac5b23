#pragma once
/// @file
/// Causality assignment by the sequential causality assignment procedure (SCAP).

#include <cstdint>
#include <string>
#include <vector>

#include "bondgraph/bond_graph.hpp"
#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

/// The overall verdict, from best to worst. A model may show several of these at once; the
/// result lists each and `classification` names the worst.
enum class CausalityClass : std::uint8_t {
  kIntegral,       ///< every storage element in integral causality: one state per storage
  kDerivative,     ///< some storage forced into derivative causality (dependent states)
  kAlgebraicLoop,  ///< some R elements (or junction structure) left undetermined: implicit
                   ///< equations
  kConflict,       ///< a causal rule cannot be met: no state equations exist
};

[[nodiscard]] const char* to_string(CausalityClass c);

/// Why a bond got its causality.
enum class CauseKind : std::uint8_t {
  kSource,         ///< a source's own causality
  kFixedHint,      ///< a fixed hint on the element or the bond
  kPreferredHint,  ///< a preferred hint on the element or the bond
  kStorage,        ///< integral causality chosen for a storage element
  kResistor,       ///< an arbitrary choice for an R element (starts an algebraic loop)
  kArbitrary,      ///< an arbitrary choice for a bond nothing else decided
  kPropagated,     ///< forced by a junction, TF or GY rule from another bond
};

struct BondCause {
  CauseKind kind = CauseKind::kArbitrary;
  /// kPropagated: the junction or two-port that forced it; otherwise the element whose choice it
  /// was (kInvalidId for a bond hint or an arbitrary bond choice).
  ElementId via = kInvalidId;
  BondId from = kInvalidId;  ///< kPropagated: the bond whose causality forced this one
};

/// A storage element (or one port of a C- or I-field) in derivative causality and the chain of
/// bonds that forced it.
struct DerivativeStorage {
  ElementId element = kInvalidId;
  Port port = Port::kNoPort;      ///< the field's port; kNoPort for a one-port
  ElementId origin = kInvalidId;  ///< the element whose choice started the chain
  std::vector<BondId> chain;      ///< from the origin's bond to the element's own bond
  std::string message;
};

/// A set of R elements (and bonds) whose causality only an arbitrary choice could fix.
struct AlgebraicLoop {
  std::vector<ElementId> resistors;  ///< empty for an undetermined junction structure
  std::vector<BondId> bonds;
  std::string message;
};

/// A causal rule that cannot be met.
struct CausalityConflict {
  ElementId where = kInvalidId;    ///< junction, TF/GY or source at which the rule broke
  std::vector<BondId> bonds;       ///< the bonds in conflict
  std::vector<ElementId> origins;  ///< the elements (sources, hinted storage) whose demands collide
  std::string rule;  ///< the rule broken, e.g. "a 1-junction takes its flow from exactly one bond"
  std::string suggestion;  ///< what usually fixes it
  std::string message;     ///< one line naming the place, the elements and the bonds
};

/// The outcome of causality assignment. Complete even with conflicts: every bond gets a causality.
struct CausalityResult {
  /// Per bond: the element at the end of the bond that sets the effort. The causal stroke is
  /// drawn at the other end.
  std::vector<ElementId> effort_setter;
  std::vector<BondCause> cause;  ///< per bond
  CausalityClass classification = CausalityClass::kIntegral;
  /// In element order: these are the states. A C- or I-field appears once for each of its
  /// ports in integral causality, in port order; integral_ports says which.
  std::vector<ElementId> integral_storage;
  /// Per entry of integral_storage: the field's port, or kNoPort for a one-port.
  std::vector<Port> integral_ports;
  std::vector<DerivativeStorage> derivative_storage;
  std::vector<AlgebraicLoop> algebraic_loops;
  std::vector<CausalityConflict> conflicts;

  [[nodiscard]] std::size_t num_states() const { return integral_storage.size(); }
  [[nodiscard]] bool has_conflicts() const { return !conflicts.empty(); }
  /// Whether `element` sets the effort on `bond` (it must be one of the bond's ends).
  [[nodiscard]] bool sets_effort(BondId bond, ElementId element) const {
    return effort_setter.at(bond) == element;
  }
  /// Conflicts as errors; derivative causality and algebraic loops as warnings.
  [[nodiscard]] std::vector<Diagnostic> diagnostics(const BondGraph& graph) const;
};

/// Assigns causality to every bond. Cost is linear in the number of bonds.
///
/// Order of choices: sources, then fixed hints; preferred hints; integral causality on each
/// remaining storage element and each open port of a C- or I-field; the remaining R elements and
/// R-field ports (resistance causality unless the law or a
/// hint says conductance); then indifferent elements and any bond still open. Each choice is
/// propagated through the junction (exactly one strong bond), TF and GY rules before the next.
[[nodiscard]] CausalityResult assign_causality(const BondGraph& graph);

/// A table of bonds (effort setter, stroke end) and the classification, for people to read.
[[nodiscard]] std::string format_causality(const BondGraph& graph, const CausalityResult& result);

}  // namespace bondgraph
