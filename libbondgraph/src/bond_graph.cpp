#include "bondgraph/bond_graph.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <unordered_set>

#include <Eigen/Eigenvalues>

#include "bondgraph/name_index.hpp"
#include "bondgraph/suggest.hpp"
#include "topology.hpp"

namespace bondgraph {

std::string_view port_name(Port port) {
  switch (port) {
    case Port::kP1: return "p1";
    case Port::kP2: return "p2";
    case Port::kNoPort: break;
  }
  return {};
}

BondId BondGraph::bond_at(ElementId element, Port port) const {
  for (BondId b : bonds_of(element)) {
    const Bond& bond = bonds_[b];
    if ((bond.tail == element && bond.tail_port == port) ||
        (bond.head == element && bond.head_port == port)) {
      return b;
    }
  }
  return kInvalidId;
}

Port BondGraph::port_of(BondId bond, ElementId element) const {
  const Bond& b = bonds_.at(bond);
  return b.tail == element ? b.tail_port : b.head_port;
}

std::string BondGraph::port_label(ElementId element, Port port) const {
  const Element& el = elements_.at(element);
  if (is_field(el.kind) && port != Port::kNoPort) return el.field.port_name(field_port_index(port));
  return std::string(port_name(port));
}

std::vector<BondId> BondGraph::field_bonds(ElementId element) const {
  const Element& el = elements_.at(element);
  std::vector<BondId> out(el.field.size(), kInvalidId);
  for (BondId b : bonds_of(element)) {
    const std::size_t i = field_port_index(port_of(b, element));
    if (i < out.size()) out[i] = b;
  }
  return out;
}

namespace {

// The name index's primitives (bondgraph/name_index.hpp); kInvalidId is its kNone.
static_assert(kInvalidId == name_index::kNone);
using name_index::kEmptySlot;
using name_index::slot_count;
template <class NameOf>
std::uint32_t find_name(const std::vector<std::uint64_t>& slots, std::string_view name,
                        const NameOf& name_of) {
  return name_index::find(slots, name, name_index::hash(name), name_of);
}

// The graph's parameters by name (BondGraph::find_parameter, once the builder has indexed them):
// whether a name is one, an expression's value, and (for a suggestion, which is rare) the list of
// their names, gathered on first use.
class ParameterTable {
 public:
  explicit ParameterTable(const BondGraph& g) : g_(g) {}
  [[nodiscard]] bool contains(std::string_view name) const {
    return g_.find_parameter(name).has_value();
  }
  [[nodiscard]] double evaluate(const Expr& e) const {
    return e.evaluate([this](const std::string& name) {
      const auto value = g_.parameter_value(name);
      if (!value) throw EvaluationError("unknown symbol '" + name + "'");
      return *value;
    });
  }
  // For Reporter::with_suggestion.
  [[nodiscard]] auto names() const {
    return [this]() -> std::span<const std::string> {
      if (names_.size() != g_.parameters().size()) {
        names_.clear();
        for (const Parameter& p : g_.parameters()) names_.push_back(p.name);
      }
      return names_;
    };
  }

 private:
  const BondGraph& g_;
  mutable std::vector<std::string> names_;
};

// Hashes of the names a loop over 0 .. count − 1 reads, each made kAhead iterations before it is
// needed and its slot prefetched then (see name_index::prefetch): at(k) is the hash of name_of(k).
template <std::size_t kWidth>
class HashesAhead {
 public:
  static constexpr std::size_t kAhead = 16;
  static constexpr std::size_t kRing = 2 * kAhead;  // iterations k .. k + kAhead held at once
  template <class NamesOf>
  HashesAhead(std::size_t count, const NamesOf& names_of,
              const std::array<const std::vector<std::uint64_t>*, kWidth>& slots)
      : count_(count), slots_(slots) {
    for (std::size_t k = 0; k < kAhead && k < count; ++k) make(k, names_of);
  }
  // Call at iteration k, before at(k): hashes the names of iteration k + kAhead.
  template <class NamesOf>
  void advance(std::size_t k, const NamesOf& names_of) {
    if (k + kAhead < count_) make(k + kAhead, names_of);
  }
  [[nodiscard]] std::size_t at(std::size_t k, std::size_t which) const {
    return ring_[k % kRing][which];
  }

 private:
  template <class NamesOf>
  void make(std::size_t k, const NamesOf& names_of) {
    const std::array<std::string_view, kWidth> names = names_of(k);
    for (std::size_t w = 0; w < kWidth; ++w) {
      const std::size_t h = name_index::hash(names[w]);
      ring_[k % kRing][w] = h;
      name_index::prefetch(*slots_[w], h);
    }
  }
  std::size_t count_;
  std::array<const std::vector<std::uint64_t>*, kWidth> slots_;
  std::array<std::array<std::size_t, kWidth>, kRing> ring_{};
};

}  // namespace

std::optional<ElementId> BondGraph::find_element(std::string_view name) const {
  const ElementId id = find_name(
      element_slots_, name, [this](ElementId e) -> std::string_view { return elements_[e].name; });
  if (id == kInvalidId) return std::nullopt;
  return id;
}

std::optional<BondId> BondGraph::find_bond(std::string_view name) const {
  const BondId id =
      find_name(bond_slots_, name, [this](BondId b) -> std::string_view { return bonds_[b].name; });
  if (id == kInvalidId) return std::nullopt;
  return id;
}

std::optional<std::size_t> BondGraph::find_parameter(std::string_view name) const {
  const std::uint32_t k =
      find_name(parameter_slots_, name,
                [this](std::uint32_t i) -> std::string_view { return parameters_[i].name; });
  if (k == kInvalidId) return std::nullopt;
  return k;
}

std::optional<double> BondGraph::parameter_value(std::string_view name) const {
  const auto k = find_parameter(name);
  if (!k) return std::nullopt;
  return parameters_[*k].value;
}

std::string BondGraph::describe_element(ElementId id) const {
  const Element& e = elements_.at(id);
  return "'" + e.name + "' (" + std::string(kind_name(e.kind)) + ")";
}

std::string BondGraph::describe_bond(BondId id) const {
  const Bond& b = bonds_.at(id);
  auto end = [this](ElementId e, Port p) {
    std::string s = elements_[e].name;
    if (p != Port::kNoPort) {
      s += '.';
      s += port_label(e, p);
    }
    return s;
  };
  return "bond '" + b.name + "' (" + end(b.tail, b.tail_port) + " -> " + end(b.head, b.head_port) +
         ")";
}

BondGraphBuilder& BondGraphBuilder::reserve(std::size_t elements, std::size_t bonds,
                                            std::size_t parameters) {
  elements_.reserve(elements);
  bonds_.reserve(bonds);
  parameters_.reserve(parameters);
  return *this;
}

BondGraphBuilder& BondGraphBuilder::add_parameter(std::string name, double value,
                                                  SourceLocation location) {
  parameters_.push_back({std::move(name), value, std::move(location)});
  return *this;
}

BondGraphBuilder& BondGraphBuilder::add_signal(std::string name) {
  signals_.push_back(std::move(name));
  return *this;
}

BondGraphBuilder& BondGraphBuilder::add_element(Element element) {
  elements_.push_back(std::move(element));
  return *this;
}

BondGraphBuilder& BondGraphBuilder::add_element(std::string name, ElementKind kind, Expr parameter,
                                                SourceLocation location) {
  Element e;
  e.name = std::move(name);
  e.kind = kind;
  e.parameter = std::move(parameter);
  e.location = std::move(location);
  return add_element(std::move(e));
}

BondGraphBuilder& BondGraphBuilder::add_storage_or_r(std::string name, ElementKind kind,
                                                     ConstitutiveLaw law, SourceLocation location) {
  Element e;
  e.name = std::move(name);
  e.kind = kind;
  e.law = std::move(law);
  e.location = std::move(location);
  return add_element(std::move(e));
}

BondGraphBuilder& BondGraphBuilder::add_field(std::string name, ElementKind kind, FieldLaw law,
                                              SourceLocation location) {
  Element e;
  e.name = std::move(name);
  e.kind = kind;
  e.field = std::move(law);
  e.location = std::move(location);
  if (kind == ElementKind::kICField && e.field.momentum.empty() &&
      e.field.form == FieldLaw::Form::kEnergy) {
    // The ports' kinds from the energy's variables (p<i> or q<i>); check_field refuses a port
    // read as both or as neither.
    const std::set<std::string> read = e.field.energy.symbols();
    for (std::size_t i = 0; i < e.field.size(); ++i)
      e.field.momentum.push_back(read.count(field_port_variable(ElementKind::kIField, i)) != 0);
  }
  return add_element(std::move(e));
}

BondGraphBuilder& BondGraphBuilder::add_junction(std::string name, ElementKind kind,
                                                 SourceLocation location) {
  return add_element(std::move(name), kind, {}, std::move(location));
}

BondGraphBuilder& BondGraphBuilder::add_bond(Endpoint tail, Endpoint head, BondOptions options) {
  bonds_.push_back({std::move(tail), std::move(head), std::move(options)});
  return *this;
}

BondGraphBuilder& BondGraphBuilder::set_hint(std::string element, CausalityHint hint) {
  hints_.push_back({std::move(element), hint});
  return *this;
}

namespace {

// Collects diagnostics with the element or bond they concern.
class Reporter {
 public:
  void error(std::string message, SourceLocation location, std::vector<Diagnostic> notes = {}) {
    out.push_back({Severity::kError, std::move(message), std::move(location), std::move(notes)});
  }
  void warning(std::string message, SourceLocation location) {
    out.push_back({Severity::kWarning, std::move(message), std::move(location), {}});
  }
  static Diagnostic note(std::string message, SourceLocation location) {
    return {Severity::kNote, std::move(message), std::move(location), {}};
  }
  // `message` with "; did you mean 'x'?" for the first kSuggestions misses of a build. Each
  // costs a scan of the names (`candidates()` makes them), so that a model with thousands of
  // unknown names stays linear in their number; past these, errors go without.
  template <typename Candidates>
  std::string with_suggestion(std::string message, std::string_view name,
                              const Candidates& candidates) {
    if (suggestions_ == kSuggestions) return message;
    ++suggestions_;
    if (auto m = closest_match(name, candidates())) message += "; did you mean '" + *m + "'?";
    return message;
  }
  std::vector<Diagnostic> out;

 private:
  static constexpr std::size_t kSuggestions = 50;
  std::size_t suggestions_ = 0;
};

std::string article(std::string_view kind) {
  // "an I", "an R", "an MTF", "an Se", "an Sf", "a C", "a TF", "a GY", "a 0-junction"
  const char c = kind.empty() ? 'x' : kind.front();
  const bool vowel_sound = c == 'I' || c == 'R' || c == 'M' || c == 'S';
  return std::string(vowel_sound ? "an " : "a ") + std::string(kind);
}

std::string kind_phrase(ElementKind kind) {
  if (kind == ElementKind::kZero) return "a 0-junction";
  if (kind == ElementKind::kOne) return "a 1-junction";
  return article(kind_name(kind));
}

std::string list_bonds(const std::vector<BondId>& ids, const std::vector<Bond>& bonds) {
  std::string out;
  for (BondId b : ids) {
    if (!out.empty()) out += ", ";
    out += bonds[b].name;
  }
  return out;
}

// Value of a coefficient over parameters; reports unknown names. A name for which `variable`
// holds (t, a signal, a state or bond variable) is allowed, but then the coefficient has no
// constant value and nothing is returned.
template <class IsVariable>
std::optional<double> evaluate_coefficient(const Expr& e, const Element& element,
                                           const ParameterTable& parameters,
                                           std::string_view port_var, Reporter& report,
                                           const IsVariable& variable) {
  bool ok = true;
  bool constant = port_var.empty();
  for (const std::string& s : e.symbols()) {
    if (s == port_var || parameters.contains(s)) continue;
    if (variable(s)) {
      constant = false;
      continue;
    }
    report.error(report.with_suggestion("element '" + element.name + "' (" +
                                            std::string(kind_name(element.kind)) +
                                            "): unknown parameter '" + s + "'",
                                        s, parameters.names()),
                 element.location);
    ok = false;
  }
  if (!ok || !constant) return std::nullopt;
  return parameters.evaluate(e);
}

// Whether `e` names state(X), effort(X) or flow(X) anywhere; no allocation on the common path.
bool has_accessor(const Expr& e) {
  auto is_accessor = [](const Expr& x) {
    return x.is_symbol() && !x.name().empty() && x.name().back() == ')';
  };
  if (e.is_number() || e.is_symbol()) return is_accessor(e);  // most values: no walk
  std::vector<const Expr*> todo{&e};
  while (!todo.empty()) {
    const Expr* x = todo.back();
    todo.pop_back();
    if (x->is_symbol() && !x->name().empty() && x->name().back() == ')') return true;
    for (const Expr& op : x->operands()) todo.push_back(&op);
  }
  return false;
}

// The checks of a field's law at the parameters' values (see FieldLaw): form against kind, a
// square matrix over parameters, reciprocity (symmetry), and definiteness. A matrix symmetric in
// value but written differently above and below the diagonal is made symmetric from the upper
// triangle, with a warning, so that the derived equations are symmetric by construction.
template <class IsVariable>
void check_field(Element& el, const ParameterTable& parameters, Reporter& report,
                 const IsVariable& variable) {
  FieldLaw& law = el.field;
  const std::string kind(kind_name(el.kind));
  const std::string who = "element '" + el.name + "' (" + kind + ")";
  using Form = FieldLaw::Form;
  const bool energy = law.form == Form::kEnergy;
  const bool ic = el.kind == ElementKind::kICField;
  if (energy ? el.kind == ElementKind::kRField : ic || field_kind_of(law.form) != el.kind) {
    const char* takes = el.kind == ElementKind::kCField   ? "a stiffness, a compliance or an energy"
                        : el.kind == ElementKind::kIField ? "an inverse mass, a mass or an energy"
                        : ic                              ? "an energy"
                                                          : "a resistance or a conductance matrix";
    report.error(who + ": " + (energy ? std::string("an energy") :
                                        "a " + std::string(field_form_name(law.form)) + " matrix") +
                     " is not the law of " + article(kind) + "; " + article(kind) + " takes " +
                     takes,
                 el.location);
    return;
  }
  const std::size_t n = law.size();
  if (n == 0) {
    report.error(who + ": a field needs at least one port", el.location);
    return;
  }
  if (n > kMaxFieldPorts) {
    report.error(who + ": " + std::to_string(n) + " ports; a field takes at most " +
                     std::to_string(kMaxFieldPorts),
                 el.location);
    return;
  }
  if (!law.ports.empty()) {
    if (law.ports.size() != n) {
      report.error(who + ": " + std::to_string(law.ports.size()) + " port names for " +
                       std::to_string(n) + " ports",
                   el.location);
      return;
    }
    std::set<std::string> seen;
    for (const std::string& p : law.ports) {
      if (p.empty() || !seen.insert(p).second) {
        report.error(who + ": " + (p.empty() ? "a port name is empty" : "port '" + p + "' is named twice"),
                     el.location);
        return;
      }
    }
  }
  if (energy) {
    const std::set<std::string> read = law.energy.symbols();
    if (ic) {
      // Each port is a momentum port (its energy reads p<i>) or a displacement port (q<i>).
      if (law.momentum.size() != n) {
        report.error(who + ": " + std::to_string(law.momentum.size()) +
                         " port kinds (momentum or displacement) for " + std::to_string(n) +
                         " ports",
                     el.location);
        return;
      }
      bool ok = true;
      for (std::size_t i = 0; i < n; ++i) {
        const std::string p = field_port_variable(ElementKind::kIField, i);
        const std::string q = field_port_variable(ElementKind::kCField, i);
        const bool reads_p = read.count(p) != 0;
        const bool reads_q = read.count(q) != 0;
        const std::string port = "port " + std::to_string(i + 1) + " ('" + law.port_name(i) + "')";
        if (reads_p && reads_q) {
          report.error(who + ": its energy reads both " + p + " and " + q + ", but " + port +
                           " is either a momentum port (read as " + p +
                           ") or a displacement port (read as " + q + ")",
                       el.location);
          ok = false;
        } else if (!reads_p && !reads_q) {
          report.error(who + ": its energy reads neither " + p + " nor " + q + ", so " + port +
                           " stores nothing; an IC-field's energy reads each port's momentum (" +
                           p + ") or displacement (" + q + ")",
                       el.location);
          ok = false;
        } else if (reads_p != law.momentum[i]) {
          report.error(who + ": its energy reads " + (reads_p ? p : q) + ", but " + port +
                           " is a " + (law.momentum[i] ? "momentum" : "displacement") +
                           " port (FieldLaw::momentum), read as " + (law.momentum[i] ? p : q),
                       el.location);
          ok = false;
        }
      }
      if (!ok) return;
    }
    std::set<std::string> own;
    for (std::size_t i = 0; i < n; ++i) own.insert(law.port_variable(el.kind, i));
    for (const std::string& s : read) {
      if (own.count(s) != 0) {
        if (parameters.contains(s)) {
          report.error(who + ": parameter '" + s + "' has the name of a port variable of its energy; "
                           "give the parameter another name",
                       el.location);
        }
        continue;
      }
      if (parameters.contains(s)) continue;
      std::string vars;
      for (std::size_t i = 0; i < n && i < 8; ++i)
        vars += (i == 0 ? "" : ", ") + law.port_variable(el.kind, i);
      if (n > 8) vars += ", ...";
      report.error(who + ": its energy reads '" + s + "', which is " +
                       (variable(s) ? "a variable of the system" : "unknown") +
                       "; an energy may read its port variables (" + vars +
                       ") and parameters only",
                   el.location);
    }
    return;
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (law.matrix[i].size() != n) {
      report.error(who + ": its " + std::string(field_form_name(law.form)) + " matrix has " +
                       std::to_string(n) + " rows but row " + std::to_string(i + 1) + " has " +
                       std::to_string(law.matrix[i].size()) + " entries; it must be square",
                   el.location);
      return;
    }
  }
  const std::string what = std::string(field_form_name(law.form)) + " matrix";
  Eigen::MatrixXd a(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
  bool ok = true;
  for (std::size_t i = 0; i < n && ok; ++i) {
    for (std::size_t j = 0; j < n && ok; ++j) {
      const Expr& x = law.matrix[i][j];
      for (const std::string& s : x.symbols()) {
        if (parameters.contains(s)) continue;
        report.error(report.with_suggestion(
                         who + ": entry (" + std::to_string(i + 1) + ", " + std::to_string(j + 1) +
                             ") of its " + what + " reads '" + s + "', which is " +
                             (variable(s) ? "a variable of the system" : "unknown") +
                             "; field entries may read parameters only",
                         s, parameters.names()),
                     el.location);
        ok = false;
        break;
      }
      if (!ok) break;
      const double v = parameters.evaluate(x);
      if (!std::isfinite(v)) {
        report.error(who + ": entry (" + std::to_string(i + 1) + ", " + std::to_string(j + 1) +
                         ") of its " + what + " is not finite (" + format_number(v) + ")",
                     el.location);
        ok = false;
      }
      a(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = v;
    }
  }
  if (!ok) return;
  const double scale = a.cwiseAbs().maxCoeff();
  bool rewritten = false;
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i + 1; j < n; ++j) {
      const auto ii = static_cast<Eigen::Index>(i), jj = static_cast<Eigen::Index>(j);
      if (std::abs(a(ii, jj) - a(jj, ii)) > 1e-12 * scale) {
        report.error(who + ": its " + what + " is not symmetric: entry (" + std::to_string(i + 1) +
                         ", " + std::to_string(j + 1) + ") is " + format_number(a(ii, jj)) +
                         " but (" + std::to_string(j + 1) + ", " + std::to_string(i + 1) + ") is " +
                         format_number(a(jj, ii)) + " (ports " + law.port_name(i) + ", " +
                         law.port_name(j) + "); " +
                         (el.kind == ElementKind::kRField
                              ? "a resistive field must be reciprocal (Onsager): put the "
                                "skew-symmetric part into a GY"
                              : "a storage field must be reciprocal (Maxwell), or it has no "
                                "energy"),
                     el.location);
        return;
      }
      if (!law.matrix[i][j].identical(law.matrix[j][i])) {
        law.matrix[j][i] = law.matrix[i][j];
        rewritten = true;
      }
    }
  }
  if (rewritten) {
    report.warning(who + ": its " + what + " is symmetric at the parameters' values but written "
                       "differently above and below the diagonal; the entries above it are used "
                       "for both",
                   el.location);
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(a, Eigen::EigenvaluesOnly);
  const double lo = n == 0 ? 0.0 : eig.eigenvalues()(0);
  const double hi = eig.eigenvalues().cwiseAbs().maxCoeff();
  const double tol = 1e-12 * hi;
  const bool definite = law.form == Form::kCompliance || law.form == Form::kMass;
  if (el.kind == ElementKind::kRField) {
    if (lo < -tol) {
      report.warning(who + ": its " + what + " has the negative eigenvalue " + format_number(lo) +
                         ": the field generates power instead of dissipating it",
                     el.location);
    }
  } else if (definite && !(lo > tol)) {
    report.error(who + ": its " + what + " is not positive definite: its smallest eigenvalue is " +
                     format_number(lo) + " (largest " + format_number(hi) + "); " +
                     (law.form == Form::kMass
                          ? "a mass matrix must be, or some motion has no inertia"
                          : "a compliance matrix must be, or some port is rigid"),
                 el.location);
  } else if (!definite && lo < -tol) {
    report.error(who + ": its " + what + " is not positive semidefinite: it has the eigenvalue " +
                     format_number(lo) + " (largest " + format_number(hi) +
                     "), so some state would store negative energy",
                 el.location);
  }
}

// {"state", "X"} for the symbol "state(X)", likewise effort and flow; nothing for other names.
std::optional<std::pair<std::string, std::string>> split_accessor(const std::string& name) {
  if (name.empty() || name.back() != ')') return std::nullopt;
  const auto open = name.find('(');
  if (open == std::string::npos) return std::nullopt;
  std::string fn = name.substr(0, open);
  if (fn != "state" && fn != "effort" && fn != "flow") return std::nullopt;
  return std::make_pair(std::move(fn), name.substr(open + 1, name.size() - open - 2));
}

}  // namespace

std::vector<Diagnostic> BondGraphBuilder::assemble(BondGraph& g, std::vector<Parameter> parameters,
                                                   std::vector<Element> elements,
                                                   std::vector<PendingBond> bonds) const {
  Reporter report;

  // Parameters, indexed by name in the graph (its parameter_value(), and the laws' checks): the
  // given ones kept in place, in order, without those that are refused.
  g.parameters_ = std::move(parameters);
  const std::size_t count = g.parameters_.size();
  g.parameter_slots_.assign(slot_count(count), kEmptySlot);
  auto parameter_name = [&g](std::uint32_t k) -> std::string_view { return g.parameters_[k].name; };
  // Ahead of the loop, which moves parameter i to its place at or before i.
  auto given_names = [&g](std::size_t k) {
    return std::array<std::string_view, 1>{g.parameters_[k].name};
  };
  HashesAhead<1> parameter_hashes(count, given_names, {&g.parameter_slots_});
  std::uint32_t kept = 0;
  for (std::size_t i = 0; i < count; ++i) {
    parameter_hashes.advance(i, given_names);
    if (g.parameters_[i].name.empty()) {
      report.error("parameter with an empty name", g.parameters_[i].location);
      continue;
    }
    if (kept != i) g.parameters_[kept] = std::move(g.parameters_[i]);
    const Parameter& p = g.parameters_[kept];
    const std::uint32_t first =
        name_index::insert(g.parameter_slots_, kept, parameter_hashes.at(i, 0), parameter_name);
    if (first != kept) {
      report.error(
          "duplicate parameter '" + p.name + "'", p.location,
          {Reporter::note("'" + p.name + "' first defined here", g.parameters_[first].location)});
      continue;
    }
    if (!std::isfinite(p.value)) {
      report.error("parameter '" + p.name + "' is not finite (" + format_number(p.value) + ")",
                   p.location);
    }
    ++kept;
  }
  g.parameters_.erase(g.parameters_.begin() + kept, g.parameters_.end());
  const ParameterTable parameter_table(g);

  // Elements: names must be present and unique.
  g.elements_ = std::move(elements);
  g.element_slots_.assign(slot_count(g.elements_.size()), kEmptySlot);
  auto element_name = [&g](ElementId e) -> std::string_view { return g.elements_[e].name; };
  std::vector<bool> named(g.elements_.size(), false);  // later checks skip badly named elements
  auto element_names = [&g](std::size_t k) {
    return std::array<std::string_view, 1>{g.elements_[k].name};
  };
  HashesAhead<1> element_hashes(g.elements_.size(), element_names, {&g.element_slots_});
  for (ElementId id = 0; id < g.elements_.size(); ++id) {
    element_hashes.advance(id, element_names);
    const Element& e = g.elements_[id];
    if (e.name.empty()) {
      report.error("element #" + std::to_string(id + 1) + " (" + std::string(kind_name(e.kind)) +
                       ") has an empty name",
                   e.location);
      continue;
    }
    if (const ElementId first =
            name_index::insert(g.element_slots_, id, element_hashes.at(id, 0), element_name);
        first != id) {
      report.error(
          "duplicate element name '" + e.name + "'", e.location,
          {Reporter::note("'" + e.name + "' first defined here", g.elements_[first].location)});
      continue;
    }
    named[id] = true;
  }
  // `context()`: the start of the message, made only when there is an error to report.
  auto lookup = [&](const std::string& name, std::size_t hash, const SourceLocation& where,
                    const auto& context) -> std::optional<ElementId> {
    if (const ElementId id = name_index::find(g.element_slots_, name, hash, element_name);
        id != kInvalidId) {
      return id;
    }
    report.error(report.with_suggestion(context() + "unknown element '" + name + "'", name,
                                        [&] {
                                          std::vector<std::string> names;
                                          for (ElementId e = 0; e < g.elements_.size(); ++e) {
                                            if (named[e]) names.push_back(g.elements_[e].name);
                                          }
                                          return names;
                                        }),
                 where);
    return std::nullopt;
  };

  // Hints.
  for (const PendingHint& h : hints_) {
    auto id = lookup(h.element, name_index::hash(h.element), {},
                     [] { return std::string("causality hint: "); });
    if (!id) continue;
    Element& e = g.elements_[*id];
    if (!is_storage(e.kind) && e.kind != ElementKind::kR) {
      report.error("causality hint on '" + e.name + "' (" + std::string(kind_name(e.kind)) +
                       "): only I, C and R elements take element hints; put the hint on a bond",
                   e.location);
      continue;
    }
    e.hint = h.hint;
  }

  // Bonds: resolve endpoints and ports. Flat per-element counters; bond lists are built as one
  // CSR array afterwards, so that large graphs cost a few allocations rather than one per element.
  const std::size_t n_elements = g.elements_.size();
  std::vector<std::array<std::uint32_t, 3>> port_use(n_elements, {0, 0, 0});  // [element][port]
  struct Unported {
    ElementId element;
    BondId bond;
    bool is_head;
  };
  std::vector<Unported> unported;
  // Per field: bonds on each port (fields have more ports than port_use has room for).
  std::unordered_map<ElementId, std::vector<std::uint32_t>> field_use;
  std::vector<bool> attached(bonds.size(), false);  // both ends resolved and ports valid
  g.bonds_.reserve(bonds.size());                   // no reallocation below: `b` stays valid
  g.bond_slots_.assign(slot_count(bonds.size()), kEmptySlot);
  auto bond_name = [&g](BondId b) -> std::string_view { return g.bonds_[b].name; };
  // An unnamed bond is b<position>, unless a bond is given that name: then b<position>_2, ....
  std::unordered_set<std::string> given;
  for (const PendingBond& pending : bonds) {
    const std::string& name = pending.options.name;
    if (name.size() > 1 && name[0] == 'b') given.insert(name);  // only these can clash
  }
  // The names first, so that each bond's name and ends can be hashed ahead (HashesAhead).
  for (std::size_t k = 0; k < bonds.size(); ++k) {
    std::string& name = bonds[k].options.name;
    if (!name.empty()) continue;
    name = std::string("b").append(std::to_string(k + 1));
    for (int n = 2; given.count(name) != 0; ++n) {
      name = std::string("b").append(std::to_string(k + 1)).append("_").append(std::to_string(n));
    }
  }
  auto bond_names = [&bonds](std::size_t k) {
    const PendingBond& p = bonds[k];
    return std::array<std::string_view, 3>{p.options.name, p.tail.element, p.head.element};
  };
  HashesAhead<3> bond_hashes(bonds.size(), bond_names,
                             {&g.bond_slots_, &g.element_slots_, &g.element_slots_});
  for (PendingBond& pending : bonds) {
    const BondId id = static_cast<BondId>(g.bonds_.size());
    bond_hashes.advance(id, bond_names);
    Bond& b = g.bonds_.emplace_back();
    b.name = std::move(pending.options.name);
    b.hint = pending.options.hint;
    b.location = std::move(pending.options.location);
    auto context = [&b] { return "bond '" + b.name + "': "; };
    if (const BondId first =
            name_index::insert(g.bond_slots_, id, bond_hashes.at(id, 0), bond_name);
        first != id) {
      report.error(
          "duplicate bond name '" + b.name + "'", b.location,
          {Reporter::note("'" + b.name + "' first defined here", g.bonds_[first].location)});
    }
    auto tail = lookup(pending.tail.element, bond_hashes.at(id, 1), b.location, context);
    auto head = lookup(pending.head.element, bond_hashes.at(id, 2), b.location, context);
    if (!tail || !head) continue;
    b.tail = *tail;
    b.head = *head;
    if (b.tail == b.head) {
      report.error(context() + "connects " + g.describe_element(b.tail) + " to itself", b.location);
      continue;
    }
    bool ports_ok = true;
    auto resolve_port = [&](ElementId e, const std::string& port, bool is_head) -> Port {
      const Element& el = g.elements_[e];
      if (port.empty()) {
        if (is_two_port(el.kind) || is_field(el.kind)) unported.push_back({e, id, is_head});
        return Port::kNoPort;
      }
      if (is_field(el.kind)) {
        const std::size_t n = std::min(el.field.size(), kMaxFieldPorts);
        for (std::size_t i = 0; i < n; ++i) {
          if (el.field.port_name(i) == port) return field_port(i);
        }
        std::string names;
        for (std::size_t i = 0; i < n && i < 12; ++i)
          names += (i == 0 ? "" : ", ") + el.field.port_name(i);
        if (n > 12) names += ", ...";
        auto all = [&] {
          std::vector<std::string> ports;
          for (std::size_t i = 0; i < n; ++i) ports.push_back(el.field.port_name(i));
          return ports;
        };
        report.error(report.with_suggestion(context() + "element '" + el.name + "' (" +
                                                std::string(kind_name(el.kind)) +
                                                ") has no port '" + port + "'; ports are: " + names,
                                            port, all),
                     b.location);
        ports_ok = false;
        return Port::kNoPort;
      }
      if (!is_two_port(el.kind)) {
        report.error(context() + "element '" + el.name + "' (" + std::string(kind_name(el.kind)) +
                         ") has no port '" + port + "'; it has no named ports",
                     b.location);
        ports_ok = false;
        return Port::kNoPort;
      }
      if (port == "p1") return Port::kP1;
      if (port == "p2") return Port::kP2;
      report.error(context() + "element '" + el.name + "' (" + std::string(kind_name(el.kind)) +
                       ") has no port '" + port + "'; ports are: p1, p2",
                   b.location);
      ports_ok = false;
      return Port::kNoPort;
    };
    const std::size_t unported_before = unported.size();
    b.tail_port = resolve_port(b.tail, pending.tail.port, false);
    b.head_port = resolve_port(b.head, pending.head.port, true);
    if (!ports_ok) {
      unported.resize(unported_before);
      continue;
    }
    attached[id] = true;
    for (const auto& [end, port] : {std::pair{b.tail, b.tail_port}, std::pair{b.head, b.head_port}}) {
      if (is_field(g.elements_[end].kind)) {
        if (port == Port::kNoPort) continue;  // counted when the free port is chosen below
        auto& use = field_use[end];
        use.resize(std::max(use.size(), g.elements_[end].field.size()), 0);
        ++use[field_port_index(port)];
      } else {
        ++port_use[end][static_cast<std::size_t>(port)];
      }
    }
  }

  // All converted: a large graph's pending bonds are freed before its topology is built. (Not
  // `bonds = {}`, which picks the initializer_list assignment and keeps the memory.)
  std::vector<PendingBond>().swap(bonds);

  // Unnamed ports of two-ports: power in goes to p1, power out to p2, else the free one.
  // Unnamed ports of fields: the first free port, in port order.
  for (const Unported& u : unported) {
    const Element& el = g.elements_[u.element];
    if (!is_field(el.kind)) continue;
    auto& use = field_use[u.element];
    use.resize(std::max(use.size(), el.field.size()), 0);
    std::size_t free = 0;
    while (free < use.size() && use[free] != 0) ++free;
    Bond& b = g.bonds_[u.bond];
    if (free == use.size()) {
      // More bonds than ports: reported with the bond count below; not attached to a port.
      (u.is_head ? b.head_port : b.tail_port) = field_port(el.field.size());
      continue;
    }
    ++use[free];
    (u.is_head ? b.head_port : b.tail_port) = field_port(free);
  }
  for (const Unported& u : unported) {
    if (is_field(g.elements_[u.element].kind)) continue;
    auto& use = port_use[u.element];
    Port chosen = u.is_head ? Port::kP1 : Port::kP2;
    const Port alternative = chosen == Port::kP1 ? Port::kP2 : Port::kP1;
    if (use[static_cast<std::size_t>(chosen)] != 0 &&
        use[static_cast<std::size_t>(alternative)] == 0) {
      chosen = alternative;
    }
    --use[0];
    ++use[static_cast<std::size_t>(chosen)];
    Bond& b = g.bonds_[u.bond];
    (u.is_head ? b.head_port : b.tail_port) = chosen;
  }

  // Incidence in bond order, as CSR: offsets_[e] .. offsets_[e + 1] index incidence_.
  g.offsets_.assign(n_elements + 1, 0);
  for (BondId b = 0; b < g.bonds_.size(); ++b) {
    if (!attached[b]) continue;
    ++g.offsets_[g.bonds_[b].tail + 1];
    ++g.offsets_[g.bonds_[b].head + 1];
  }
  for (std::size_t e = 0; e < n_elements; ++e) g.offsets_[e + 1] += g.offsets_[e];
  g.incidence_.resize(g.offsets_.back());
  {
    std::vector<std::uint32_t> fill(g.offsets_.begin(), g.offsets_.end() - 1);
    for (BondId b = 0; b < g.bonds_.size(); ++b) {
      if (!attached[b]) continue;
      g.incidence_[fill[g.bonds_[b].tail]++] = b;
      g.incidence_[fill[g.bonds_[b].head]++] = b;
    }
  }
  auto bonds_on = [&g](ElementId e, std::optional<Port> port) {
    std::vector<BondId> out;
    for (BondId b : g.bonds_of(e)) {
      const Bond& bond = g.bonds_[b];
      if (!port || (bond.tail == e ? bond.tail_port : bond.head_port) == *port) out.push_back(b);
    }
    return out;
  };

  // The system's own variables. A name p_X / q_X is the state of storage element X, e_B / f_B
  // the effort / flow of bond B; a parameter may not take one (expressions would read it).
  // "K.p1": field K's port p1 (the last '.' separates them: submodel elements have dotted names).
  auto field_port_named = [&](std::string_view target) -> std::optional<std::pair<ElementId, Port>> {
    const auto dot = target.rfind('.');
    if (dot == std::string_view::npos) return std::nullopt;
    const ElementId id = find_name(g.element_slots_, target.substr(0, dot), element_name);
    if (id == kInvalidId || !is_field(g.elements_[id].kind)) return std::nullopt;
    const FieldLaw& law = g.elements_[id].field;
    const std::string_view port = target.substr(dot + 1);
    for (std::size_t i = 0; i < law.size() && i < kMaxFieldPorts; ++i) {
      if (law.port_name(i) == port) return std::make_pair(id, field_port(i));
    }
    return std::nullopt;
  };
  auto state_element = [&](std::string_view name) -> std::optional<ElementId> {
    if (name.size() < 3 || name[1] != '_' || (name[0] != 'p' && name[0] != 'q'))
      return std::nullopt;
    const ElementId id = find_name(g.element_slots_, name.substr(2), element_name);
    if (id == kInvalidId) {
      // p_K.port / q_K.port: the state of a storage field's port.
      const auto fp = field_port_named(name.substr(2));
      if (!fp) return std::nullopt;
      const Element& f = g.elements_[fp->first];
      if (!is_storage_field(f.kind) ||
          f.field.momentum_port(f.kind, field_port_index(fp->second)) != (name[0] == 'p'))
        return std::nullopt;
      return fp->first;
    }
    const ElementKind want = name[0] == 'p' ? ElementKind::kI : ElementKind::kC;
    if (g.elements_[id].kind != want) return std::nullopt;
    return id;
  };
  auto variable_bond = [&](std::string_view name) -> std::optional<BondId> {
    if (name.size() < 3 || name[1] != '_' || (name[0] != 'e' && name[0] != 'f'))
      return std::nullopt;
    const BondId id = find_name(g.bond_slots_, name.substr(2), bond_name);
    if (id == kInvalidId) return std::nullopt;
    return id;
  };
  for (const Parameter& p : g.parameters_) {
    if (const auto e = state_element(p.name)) {
      report.error(
          "parameter '" + p.name + "' has the name of the state of " + g.describe_element(*e) +
              "; expressions would read the parameter, so give it another name",
          p.location,
          {Reporter::note(g.describe_element(*e) + " is defined here", g.elements_[*e].location)});
    } else if (const auto b = variable_bond(p.name)) {
      // A bond whose ends did not resolve is named alone (its ends are not elements).
      const std::string bond = attached[*b] ? g.describe_bond(*b)
                                            : "bond '" + g.bonds_[*b].name + "'";
      report.error("parameter '" + p.name + "' has the name of the " +
                       (p.name[0] == 'e' ? "effort" : "flow") + " of " + bond +
                       "; expressions would read the parameter, so give it another name",
                   p.location, {Reporter::note("the bond is defined here", g.bonds_[*b].location)});
    }
  }
  const std::unordered_set<std::string> signal_names(signals_.begin(), signals_.end());
  auto is_variable = [&](const std::string& name) {
    return name == "t" || signal_names.count(name) != 0 || state_element(name) ||
           variable_bond(name);
  };
  // state(X), effort(X) and flow(X) become the names of the variables they read. Each reading
  // is a signal link from the element read to the reader (for the connectivity check below).
  std::vector<std::pair<ElementId, ElementId>> signal_links;
  for (ElementId id = 0; id < g.elements_.size(); ++id) {
    if (!named[id]) continue;
    Element& el = g.elements_[id];
    bool own_state = false;  // a storage law that reads its own state: it is nonlinear in it
    std::vector<Expr*> readers{&el.parameter, &el.law.expression};
    if (is_field(el.kind)) {  // read only to be refused by check_field, by their names
      readers.push_back(&el.field.energy);
      for (auto& row : el.field.matrix)
        for (Expr& x : row) readers.push_back(&x);
    }
    for (Expr* expr : readers) {
      if (!has_accessor(*expr)) continue;
      *expr = expr->substitute([&](const std::string& name) -> std::optional<Expr> {
        const auto accessor = split_accessor(name);
        if (!accessor) return std::nullopt;
        const auto& [fn, target] = *accessor;
        const std::string who = g.describe_element(id) + ": " + name + ": ";
        if (fn == "state") {
          const ElementId x = find_name(g.element_slots_, target, element_name);
          const auto read_state = state_element(target);
          if ((read_state == id || x == id) && is_storage(el.kind) && expr == &el.law.expression) {
            own_state = true;
            return Expr::symbol(el.kind == ElementKind::kI ? "p" : "q");
          }
          if (const auto read = state_element(target)) {
            signal_links.emplace_back(*read, id);
            return Expr::symbol(target);
          }
          if (x != kInvalidId && is_storage(g.elements_[x].kind)) {
            signal_links.emplace_back(x, id);
            return Expr::symbol((g.elements_[x].kind == ElementKind::kI ? "p_" : "q_") + target);
          }
          if (const auto fp = field_port_named(target);
              fp && is_storage_field(g.elements_[fp->first].kind)) {
            signal_links.emplace_back(fp->first, id);
            const Element& f = g.elements_[fp->first];
            return Expr::symbol(
                (f.field.momentum_port(f.kind, field_port_index(fp->second)) ? "p_" : "q_") +
                target);
          }
          auto storage = [&] {
            std::vector<std::string> names;
            for (const Element& other : g.elements_) {
              if (is_storage(other.kind)) names.push_back(other.name);
            }
            return names;
          };
          report.error(
              report.with_suggestion(
                  who + (x != kInvalidId ? g.describe_element(x) + " has no state; "
                                                                   "only I and C do"
                                         : "no storage element is called '" + target + "'"),
                  target, storage),
              el.location);
          return Expr(0.0);
        }
        const std::string prefix = fn == "effort" ? "e_" : "f_";
        // A controlled source that reads what it sets defines nothing (e = φ(e)).
        const ElementId read_element = find_name(g.element_slots_, target, element_name);
        BondId own = kInvalidId;
        if (g.bonds_of(id).size() == 1) own = g.bonds_of(id)[0];
        const BondId reads = read_element != kInvalidId && g.bonds_of(read_element).size() == 1
                                 ? g.bonds_of(read_element)[0]
                                 : find_name(g.bond_slots_, target, bond_name);
        if (is_source(el.kind) && own != kInvalidId && reads == own &&
            (fn == "effort") == is_effort_source(el.kind)) {
          report.error(who + "a source that reads the " + fn +
                           " it sets defines nothing; read another variable",
                       el.location);
          return Expr(0.0);
        }
        if (const BondId b = find_name(g.bond_slots_, target, bond_name); b != kInvalidId) {
          if (g.bonds_[b].tail != kInvalidId) signal_links.emplace_back(g.bonds_[b].tail, id);
          return Expr::symbol(prefix + target);
        }
        const ElementId x = find_name(g.element_slots_, target, element_name);
        if (x != kInvalidId && g.bonds_of(x).size() == 1) {
          signal_links.emplace_back(x, id);
          return Expr::symbol(prefix + g.bonds_[g.bonds_of(x)[0]].name);
        }
        if (const auto fp = field_port_named(target)) {  // K.p1: the bond on a field's port
          if (const BondId b = g.bond_at(fp->first, fp->second); b != kInvalidId) {
            signal_links.emplace_back(fp->first, id);
            return Expr::symbol(prefix + g.bonds_[b].name);
          }
        }
        if (x != kInvalidId) {
          report.error(who + g.describe_element(x) + " has " +
                           std::to_string(g.bonds_of(x).size()) +
                           " bonds: name one of its bonds instead",
                       el.location);
        } else {
          auto names = [&] {
            std::vector<std::string> all;
            for (const Bond& bond : g.bonds_) all.push_back(bond.name);
            for (const Element& other : g.elements_) all.push_back(other.name);
            return all;
          };
          report.error(report.with_suggestion(who + "no bond or element is called '" + target +
                                                  "'",
                                              target, names),
              el.location);
        }
        return Expr(0.0);
      });
    }
    if (own_state && el.law.form == ConstitutiveLaw::Form::kLinear) {
      // A coefficient that reads the element's own state, I(p) or C(q): the law f = p / I(p),
      // e = q / C(q), in the port variable, so that its energy is integrated along it.
      el.law = el.kind == ElementKind::kI
                   ? ConstitutiveLaw::flow(Expr::symbol("p") / el.law.expression)
                   : ConstitutiveLaw::effort(Expr::symbol("q") / el.law.expression);
    }
  }

  // Per-element checks: bond counts, ports, laws.
  for (ElementId id = 0; id < g.elements_.size(); ++id) {
    if (!named[id]) continue;
    const Element& e = g.elements_[id];
    const std::string kind(kind_name(e.kind));
    const std::string who = "element '" + e.name + "' (" + kind + ")";
    const std::size_t n = g.offsets_[id + 1] - g.offsets_[id];
    auto mine = [&] { return bonds_on(id, std::nullopt); };
    if (is_one_port(e.kind) && n != 1) {
      report.error(n == 0 ? who + " has no bond; " + kind_phrase(e.kind) + " takes exactly one"
                          : who + " has " + std::to_string(n) + " bonds (" +
                                list_bonds(mine(), g.bonds_) + "); " + kind_phrase(e.kind) +
                                " takes exactly one",
                   e.location);
    } else if (is_two_port(e.kind)) {
      if (n != 2) {
        report.error(who + " has " +
                         (n == 0 ? std::string("no bond")
                                 : std::to_string(n) + (n == 1 ? " bond (" : " bonds (") +
                                       list_bonds(mine(), g.bonds_) + ")") +
                         "; " + kind_phrase(e.kind) + " takes exactly two, one on p1 and one on p2",
                     e.location);
      } else {
        for (Port p : {Port::kP1, Port::kP2}) {
          if (port_use[id][static_cast<std::size_t>(p)] > 1) {
            const auto on = bonds_on(id, p);
            report.error(who + ": port " + std::string(port_name(p)) + " has " +
                             std::to_string(on.size()) + " bonds (" + list_bonds(on, g.bonds_) +
                             "); each port takes exactly one",
                         e.location);
          }
        }
      }
    } else if (is_field(e.kind)) {
      const std::size_t ports = e.field.size();
      if (n != ports) {
        report.error(who + " has " +
                         (n == 0 ? std::string("no bond")
                                 : std::to_string(n) + (n == 1 ? " bond (" : " bonds (") +
                                       list_bonds(mine(), g.bonds_) + ")") +
                         "; it has " + std::to_string(ports) + (ports == 1 ? " port" : " ports") +
                         " and takes one bond on each",
                     e.location);
      } else if (const auto it = field_use.find(id); it != field_use.end()) {
        for (std::size_t i = 0; i < it->second.size(); ++i) {
          if (it->second[i] <= 1) continue;
          const auto on = bonds_on(id, field_port(i));
          report.error(who + ": port " + e.field.port_name(i) + " has " +
                           std::to_string(on.size()) + " bonds (" + list_bonds(on, g.bonds_) +
                           "); each port takes exactly one",
                       e.location);
        }
      }
      check_field(g.elements_[id], parameter_table, report, is_variable);
      // The state of port P is p_K.P / q_K.P: no element may be called K.P as well.
      for (std::size_t i = 0; is_storage_field(e.kind) && i < ports && i < kMaxFieldPorts; ++i) {
        const std::string dotted = e.name + "." + e.field.port_name(i);
        if (const ElementId other = find_name(g.element_slots_, dotted, element_name);
            other != kInvalidId) {
          report.error(who + ": the state of its port " + e.field.port_name(i) + " would have "
                           "the name of the state of element '" + dotted + "'; rename one",
                       e.location,
                       {Reporter::note("'" + dotted + "' is defined here",
                                       g.elements_[other].location)});
        }
      }
      continue;
    } else if (is_junction(e.kind)) {
      if (n == 0) {
        report.error("junction '" + e.name + "' (" + kind + ") has no bond", e.location);
      } else if (n == 1) {
        report.warning("junction '" + e.name + "' (" + kind + ") has a single bond (" +
                           g.bonds_[g.bonds_of(id)[0]].name + "); it forces that bond's " +
                           (e.kind == ElementKind::kZero ? "flow" : "effort") + " to zero",
                       e.location);
      }
    }

    if (is_storage(e.kind) || e.kind == ElementKind::kR) {
      const ConstitutiveLaw& law = e.law;
      const std::string_view var = port_variable(e.kind, law.form);
      if (law.form == ConstitutiveLaw::Form::kEffortOf && e.kind == ElementKind::kI) {
        report.error(who +
                         ": a nonlinear I law gives the flow as a function of the momentum "
                         "(f = phi(p))",
                     e.location);
        continue;
      }
      if (law.form == ConstitutiveLaw::Form::kFlowOf && e.kind == ElementKind::kC) {
        report.error(who +
                         ": a nonlinear C law gives the effort as a function of the "
                         "displacement (e = phi(q))",
                     e.location);
        continue;
      }
      auto v = evaluate_coefficient(law.expression, e, parameter_table, var, report, is_variable);
      if (!v) continue;
      const char* what = e.kind == ElementKind::kI   ? "inertia"
                         : e.kind == ElementKind::kC ? "compliance"
                                                     : "resistance";
      if (!std::isfinite(*v)) {
        report.error(who + ": " + what + " must be finite, got " + format_number(*v), e.location);
      } else if (is_storage(e.kind) && *v <= 0.0) {
        report.error(who + ": " + what + " must be positive, got " + format_number(*v), e.location);
      } else if (e.kind == ElementKind::kR && *v < 0.0) {
        report.warning(who + ": negative resistance " + format_number(*v) +
                           " generates power instead of dissipating it",
                       e.location);
      }
    } else if (e.kind == ElementKind::kTF || e.kind == ElementKind::kGY) {
      std::string variable;
      auto v = evaluate_coefficient(e.parameter, e, parameter_table, {}, report,
                                    [&](const std::string& name) {
                                      if (!state_element(name) && !variable_bond(name))
                                        return false;
                                      variable = name;
                                      return true;
                                    });
      if (!variable.empty()) {
        report.error(who + ": its modulus reads '" + variable + "', but the modulus of " +
                         article(kind) + " is a constant; " + article("M" + kind) +
                         "'s may read states, bond variables, inputs and t",
                     e.location);
      } else if (v && !std::isfinite(*v)) {
        report.error(who + ": modulus must be finite, got " + format_number(*v), e.location);
      }
    } else if (e.kind == ElementKind::kSe || e.kind == ElementKind::kSf) {
      for (const std::string& name : e.parameter.symbols()) {
        if (!state_element(name) && !variable_bond(name)) continue;
        report.error(who + ": its value reads '" + name + "', a variable of the system; " +
                         article("M" + kind) + " (a modulated source) may, " + article(kind) +
                         " may not",
                     e.location);
        break;
      }
    }
  }

  bool has_error = std::any_of(report.out.begin(), report.out.end(),
                               [](const Diagnostic& d) { return d.severity == Severity::kError; });
  if (has_error) return std::move(report.out);

  // Topology: the Boost.Graph view.
  auto topology = std::make_shared<detail::Topology>(g);
  // Connected parts, numbered in the order of their first element as a depth-first search in
  // element order numbers them, found breadth-first over the incidence lists: the depth-first
  // stack of boost::connected_components grows with the length of a chain (tens of MB at 10^5
  // cells), a queue only with the width of the search.
  std::vector<int> component(g.elements_.size(), -1);
  int parts = 0;
  {
    std::vector<ElementId> queue;
    for (ElementId start = 0; start < g.elements_.size(); ++start) {
      if (component[start] >= 0) continue;
      component[start] = parts;
      queue.assign(1, start);
      for (std::size_t k = 0; k < queue.size(); ++k) {
        for (BondId b : g.bonds_of(queue[k])) {
          const ElementId o = g.bonds_[b].other(queue[k]);
          if (component[o] < 0) {
            component[o] = parts;
            queue.push_back(o);
          }
        }
      }
      ++parts;
    }
  }
  // Parts joined by a state-modulated element's reading are one system (a coil's current
  // modulating a force on a mechanical part): merged into the lower-numbered part.
  if (parts > 1 && !signal_links.empty()) {
    std::vector<int> parent(static_cast<std::size_t>(parts));
    for (int k = 0; k < parts; ++k) parent[static_cast<std::size_t>(k)] = k;
    auto root = [&](int k) {
      while (parent[static_cast<std::size_t>(k)] != k)
        k = parent[static_cast<std::size_t>(k)] =
            parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(k)])];
      return k;
    };
    for (const auto& [from, to] : signal_links) {
      const int a = root(component[from]), b = root(component[to]);
      if (a != b) parent[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
    }
    std::vector<int> renumber(static_cast<std::size_t>(parts), -1);
    int merged = 0;
    for (int k = 0; k < parts; ++k) {
      if (root(k) == k) renumber[static_cast<std::size_t>(k)] = merged++;
    }
    for (int& c : component) c = renumber[static_cast<std::size_t>(root(c))];
    parts = merged;
  }
  if (parts > 1) {
    // Name the members of each part after the first, so the user sees what is cut off.
    std::string detail;
    for (int part = 1; part < parts && part <= 3; ++part) {
      std::string members;
      int shown = 0;
      for (ElementId e = 0; e < g.elements_.size(); ++e) {
        if (component[e] != part) continue;
        if (shown++ == 4) {
          members += ", ...";
          break;
        }
        if (!members.empty()) members += ", ";
        members += g.elements_[e].name;
      }
      detail += "; part " + std::to_string(part + 1) + ": " + members;
    }
    report.warning("the graph has " + std::to_string(parts) + " disconnected parts" + detail, {});
  }
  g.topology_ = std::move(topology);
  return std::move(report.out);
}

std::vector<Diagnostic> BondGraphBuilder::check() const {
  BondGraph g;
  return assemble(g, parameters_, elements_, bonds_);
}

BondGraph BondGraphBuilder::build() const& {
  BondGraph g;
  std::vector<Diagnostic> diagnostics = assemble(g, parameters_, elements_, bonds_);
  return finish(std::move(g), std::move(diagnostics));
}

BondGraph BondGraphBuilder::build() && {
  BondGraph g;
  std::vector<Diagnostic> diagnostics =
      assemble(g, std::move(parameters_), std::move(elements_), std::move(bonds_));
  return finish(std::move(g), std::move(diagnostics));
}

BondGraph BondGraphBuilder::finish(BondGraph g, std::vector<Diagnostic> diagnostics) {
  std::vector<Diagnostic> errors;
  for (Diagnostic& d : diagnostics) {
    if (d.severity == Severity::kError) {
      errors.push_back(std::move(d));
    } else {
      g.warnings_.push_back(std::move(d));
    }
  }
  if (!errors.empty()) throw ModelError(std::move(errors));
  return g;
}

}  // namespace bondgraph
