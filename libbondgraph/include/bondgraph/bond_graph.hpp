#pragma once
/// @file
/// The bond graph itself: an immutable graph of elements joined by power bonds, and its builder.

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/element.hpp"

namespace bondgraph {

using ElementId = std::uint32_t;
using BondId = std::uint32_t;
inline constexpr std::uint32_t kInvalidId = std::numeric_limits<std::uint32_t>::max();

/// Port numbers of two-ports (p1, p2) and fields (port i, 0-based, is Port(i + 1): field_port()).
/// One-port elements and junctions have kNoPort.
enum class Port : std::uint16_t { kNoPort = 0, kP1 = 1, kP2 = 2 };

/// The most ports a field may have.
inline constexpr std::size_t kMaxFieldPorts = 65535;

/// "p1", "p2", or "" for kNoPort and ports above p2 (a field's ports have names of their own:
/// BondGraph::port_label() gives them).
[[nodiscard]] std::string_view port_name(Port port);
/// Port i (0-based) of a field.
[[nodiscard]] constexpr Port field_port(std::size_t i) { return static_cast<Port>(i + 1); }
/// The 0-based index of a field's port.
[[nodiscard]] constexpr std::size_t field_port_index(Port port) {
  return static_cast<std::size_t>(port) - 1;
}

/// A power bond. Power is positive from `tail` to `head` (the half-arrow is at the head).
struct Bond {
  std::string name;  ///< unique; the builder names unnamed bonds "b1", "b2", ... in order added
  ElementId tail = kInvalidId;
  ElementId head = kInvalidId;
  Port tail_port = Port::kNoPort;
  Port head_port = Port::kNoPort;
  CausalityHint hint;  ///< `sets_effort` refers to the tail
  SourceLocation location;

  /// The element at the other end from `element`.
  [[nodiscard]] ElementId other(ElementId element) const { return element == tail ? head : tail; }
};

/// A named parameter and its value, as used in element laws and moduli.
struct Parameter {
  std::string name;
  double value = 0.0;
  SourceLocation location;
};

namespace detail {
struct Topology;  // the Boost.Graph representation, private to the library
}

/// An immutable, validated bond graph. Build one with BondGraphBuilder.
class BondGraph {
 public:
  [[nodiscard]] std::size_t num_elements() const { return elements_.size(); }
  [[nodiscard]] std::size_t num_bonds() const { return bonds_.size(); }
  [[nodiscard]] const Element& element(ElementId id) const { return elements_.at(id); }
  [[nodiscard]] const Bond& bond(BondId id) const { return bonds_.at(id); }
  [[nodiscard]] std::span<const Element> elements() const { return elements_; }
  [[nodiscard]] std::span<const Bond> bonds() const { return bonds_; }
  [[nodiscard]] std::span<const Parameter> parameters() const { return parameters_; }

  /// Bonds attached to `element`, in the order they were added.
  [[nodiscard]] std::span<const BondId> bonds_of(ElementId element) const {
    return {incidence_.data() + offsets_.at(element), incidence_.data() + offsets_.at(element + 1)};
  }
  /// The bond on `port` of a two-port element (p1 or p2) or a field; kInvalidId if none.
  [[nodiscard]] BondId bond_at(ElementId element, Port port) const;
  /// The port of `element` that `bond` is attached to (kNoPort for one-ports and junctions).
  [[nodiscard]] Port port_of(BondId bond, ElementId element) const;
  /// The name of `port` of `element`: a field's own port name, "p1"/"p2" for a two-port.
  [[nodiscard]] std::string port_label(ElementId element, Port port) const;
  /// The bonds of a field in port order (port i's bond at index i).
  [[nodiscard]] std::vector<BondId> field_bonds(ElementId element) const;

  [[nodiscard]] std::optional<ElementId> find_element(std::string_view name) const;
  [[nodiscard]] std::optional<BondId> find_bond(std::string_view name) const;
  /// The place of the parameter `name` in parameters().
  [[nodiscard]] std::optional<std::size_t> find_parameter(std::string_view name) const;
  [[nodiscard]] std::optional<double> parameter_value(std::string_view name) const;

  /// Warnings found while building (disconnected parts, negative resistance, ...).
  [[nodiscard]] const std::vector<Diagnostic>& warnings() const { return warnings_; }

  /// "'m' (I)": how messages name an element.
  [[nodiscard]] std::string describe_element(ElementId id) const;
  /// "bond 'b3' (J1 -> m)": how messages name a bond.
  [[nodiscard]] std::string describe_bond(BondId id) const;

  /// The graph as Boost.Graph sees it (compressed sparse row, bidirectional). Library-internal.
  [[nodiscard]] const detail::Topology& topology() const { return *topology_; }

 private:
  friend class BondGraphBuilder;
  BondGraph() = default;

  std::vector<Element> elements_;
  std::vector<Bond> bonds_;
  std::vector<Parameter> parameters_;
  std::vector<std::uint32_t> offsets_;  // CSR offsets into incidence_, one per element plus one
  std::vector<BondId> incidence_;
  // Names to ids (bondgraph/name_index.hpp): open addressing over the ids, the names themselves
  // staying in elements_, bonds_ and parameters_, so that an index costs 16 bytes or so per name.
  std::vector<std::uint64_t> element_slots_;
  std::vector<std::uint64_t> bond_slots_;
  std::vector<std::uint64_t> parameter_slots_;
  std::vector<Diagnostic> warnings_;
  // Shared, not copied: the graph is immutable, so copies of a BondGraph can share it safely.
  std::shared_ptr<const detail::Topology> topology_;
};

/// One end of a bond as the user names it: an element and, for TF/GY, its port ("p1"/"p2"), for
/// a field one of its ports' names.
struct Endpoint {
  std::string element;
  std::string port;  ///< empty: the only port, or for a two-port or a field the next free one
  Endpoint(const char* name) : element(name) {}             // NOLINT(google-explicit-constructor)
  Endpoint(std::string name) : element(std::move(name)) {}  // NOLINT(google-explicit-constructor)
  Endpoint(std::string name, std::string port_name)
      : element(std::move(name)), port(std::move(port_name)) {}
};

/// Collects elements, bonds and parameters in any order; build() checks them all and returns the
/// graph, or throws ModelError listing every error found.
class BondGraphBuilder {
 public:
  /// Optional extras of a bond.
  struct BondOptions {
    std::string name;    ///< empty: "b<n>", n counting bonds from 1 ("b<n>_2" if "b<n>" is given)
    CausalityHint hint;  ///< `sets_effort` refers to the tail
    SourceLocation location;
  };

  /// Room for this many elements, bonds and parameters in all, for callers that know the size in
  /// advance (a vector grown by doubling holds up to twice its size while it moves).
  BondGraphBuilder& reserve(std::size_t elements, std::size_t bonds, std::size_t parameters = 0);
  /// Adds a parameter that laws and moduli may name.
  BondGraphBuilder& add_parameter(std::string name, double value, SourceLocation location = {});
  /// Declares a signal (an input the caller supplies at run time) that laws may read; sources and
  /// moduli may read any name that is not a parameter, and it becomes an input.
  BondGraphBuilder& add_signal(std::string name);
  /// Adds an element; checks happen in build().
  BondGraphBuilder& add_element(Element element);
  BondGraphBuilder& add_element(std::string name, ElementKind kind, Expr parameter = {},
                                SourceLocation location = {});
  /// Adds an I, C or R with a constitutive law.
  BondGraphBuilder& add_storage_or_r(std::string name, ElementKind kind, ConstitutiveLaw law,
                                     SourceLocation location = {});
  /// Adds a multiport field: kind kCField, kIField or kRField with its law (FieldLaw). The
  /// checks happen in build(): the law's form fits the kind, the matrix is square, symmetric and
  /// (for storage) positive definite or semidefinite at the parameters' values as
  /// FieldLaw describes, and every port has exactly one bond.
  BondGraphBuilder& add_field(std::string name, ElementKind kind, FieldLaw law,
                              SourceLocation location = {});
  /// Adds a junction.
  BondGraphBuilder& add_junction(std::string name, ElementKind kind, SourceLocation location = {});
  /// Adds a bond with power flowing from `tail` to `head`.
  BondGraphBuilder& add_bond(Endpoint tail, Endpoint head, BondOptions options = {});
  /// Sets the causality hint of an element added earlier or later (applied in build()).
  BondGraphBuilder& set_hint(std::string element, CausalityHint hint);

  /// Every problem found, errors and warnings, without building.
  [[nodiscard]] std::vector<Diagnostic> check() const;
  /// The validated graph. Throws ModelError with all error diagnostics if there is any.
  [[nodiscard]] BondGraph build() const&;
  /// As build(), moving the collected elements into the graph instead of copying them.
  [[nodiscard]] BondGraph build() &&;

 private:
  struct PendingBond {
    Endpoint tail;
    Endpoint head;
    BondOptions options;
  };
  struct PendingHint {
    std::string element;
    CausalityHint hint;
  };
  // Does all the checking; fills `graph` as far as the input allows. Takes the parameters, the
  // elements and the pending bonds to use up (copies, or the builder's own in build() &&).
  std::vector<Diagnostic> assemble(BondGraph& graph, std::vector<Parameter> parameters,
                                   std::vector<Element> elements,
                                   std::vector<PendingBond> bonds) const;
  static BondGraph finish(BondGraph graph, std::vector<Diagnostic> diagnostics);

  std::vector<Parameter> parameters_;
  std::vector<Element> elements_;
  std::vector<PendingBond> bonds_;
  std::vector<PendingHint> hints_;
  std::vector<std::string> signals_;
};

}  // namespace bondgraph
