#include "bondgraph/dimensions.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <set>
#include <span>
#include <tuple>
#include <utility>
#include <vector>

namespace bondgraph {

// --- Dimension ---------------------------------------------------------------------------------

Dimension Dimension::of(int mass, int length, int time, int current, int temperature) {
  Dimension d;
  const int e[kBases] = {mass, length, time, current, temperature};
  for (std::size_t i = 0; i < kBases; ++i)
    d.twice_[i] = static_cast<std::int16_t>(std::clamp(2 * e[i], -kLimit, kLimit));
  return d;
}

double Dimension::exponent(Base base) const {
  return twice_[static_cast<std::size_t>(base)] / 2.0;
}

bool Dimension::dimensionless() const {
  return std::all_of(twice_.begin(), twice_.end(), [](std::int16_t v) { return v == 0; });
}

Dimension Dimension::operator*(const Dimension& other) const {
  Dimension d;
  for (std::size_t i = 0; i < kBases; ++i)
    d.twice_[i] =
        static_cast<std::int16_t>(std::clamp(twice_[i] + other.twice_[i], -kLimit, kLimit));
  return d;
}

Dimension Dimension::operator/(const Dimension& other) const {
  Dimension d;
  for (std::size_t i = 0; i < kBases; ++i)
    d.twice_[i] =
        static_cast<std::int16_t>(std::clamp(twice_[i] - other.twice_[i], -kLimit, kLimit));
  return d;
}

std::optional<Dimension> Dimension::pow(double exponent) const {
  if (!std::isfinite(exponent)) return std::nullopt;
  Dimension d;
  for (std::size_t i = 0; i < kBases; ++i) {
    const double v = twice_[i] * exponent;  // twice the new exponent
    if (std::abs(v) > kLimit) return std::nullopt;
    // Whole or half exponents only: twice the exponent is a whole number.
    const double r = std::round(v);
    if (std::abs(v - r) > 1e-9 * std::max(1.0, std::abs(v))) return std::nullopt;
    d.twice_[i] = static_cast<std::int16_t>(r);
  }
  return d;
}

namespace {

struct NamedUnit {
  const char* text;
  Dimension dimension;
};

// The names to_string prefers, in the order tried: SI's named units, then the usual
// combinations of bond-graph quantities (momenta, displacements, the coefficients of I, C, R).
const std::vector<NamedUnit>& named_units() {
  static const std::vector<NamedUnit> units = {
      {"1", Dimension()},
      {"kg", Dimension::of(1, 0, 0)},
      {"m", Dimension::of(0, 1, 0)},
      {"s", Dimension::of(0, 0, 1)},
      {"A", Dimension::of(0, 0, 0, 1)},
      {"K", Dimension::of(0, 0, 0, 0, 1)},
      {"N", Dimension::of(1, 1, -2)},
      {"N*m", Dimension::of(1, 2, -2)},
      {"W", Dimension::of(1, 2, -3)},
      {"Pa", Dimension::of(1, -1, -2)},
      {"V", Dimension::of(1, 2, -3, -1)},
      {"Ohm", Dimension::of(1, 2, -3, -2)},
      {"F", Dimension::of(-1, -2, 4, 2)},
      {"H", Dimension::of(1, 2, -2, -2)},
      {"C", Dimension::of(0, 0, 1, 1)},
      {"m/s", Dimension::of(0, 1, -1)},
      {"m/s^2", Dimension::of(0, 1, -2)},
      {"1/s", Dimension::of(0, 0, -1)},
      {"1/s^2", Dimension::of(0, 0, -2)},
      {"m^2", Dimension::of(0, 2, 0)},
      {"m^3", Dimension::of(0, 3, 0)},
      {"m^3/s", Dimension::of(0, 3, -1)},
      {"N*s", Dimension::of(1, 1, -1)},
      {"N*m*s", Dimension::of(1, 2, -1)},
      {"V*s", Dimension::of(1, 2, -2, -1)},
      {"Pa*s", Dimension::of(1, -1, -1)},
      {"N/m", Dimension::of(1, 0, -2)},
      {"N*s/m", Dimension::of(1, 0, -1)},
      {"m/N", Dimension::of(-1, 0, 2)},
      {"kg*m^2", Dimension::of(1, 2, 0)},
      {"1/N/m", Dimension::of(-1, -2, 2)},
      {"Pa*s/m^3", Dimension::of(1, -4, -1)},
      {"Pa*s^2/m^3", Dimension::of(1, -4, 0)},
      {"m^3/Pa", Dimension::of(-1, 4, 2)},
      {"W/K", Dimension::of(1, 2, -3, 0, -1)},
      {"N*m/K", Dimension::of(1, 2, -2, 0, -1)},
      {"K*s", Dimension::of(0, 0, 1, 0, 1)},
      {"K^2/W", Dimension::of(-1, -2, 3, 0, 2)},
      {"J/K^2", Dimension::of(1, 2, -2, 0, -2)},
  };
  return units;
}

std::string power_text(const char* base, double exponent) {
  std::string out = base;
  if (exponent == 1.0) return out;
  char buf[32];
  if (exponent == std::round(exponent)) {
    std::snprintf(buf, sizeof buf, "^%d", static_cast<int>(exponent));
  } else {
    std::snprintf(buf, sizeof buf, "^%g", exponent);
  }
  return out + buf;
}

}  // namespace

std::string Dimension::to_string() const {
  for (const NamedUnit& u : named_units()) {
    if (u.dimension == *this) return u.text;
  }
  static constexpr const char* kNames[kBases] = {"kg", "m", "s", "A", "K"};
  std::string top;
  std::string bottom;
  for (std::size_t i = 0; i < kBases; ++i) {
    const double e = twice_[i] / 2.0;
    if (e > 0) top += (top.empty() ? "" : "*") + power_text(kNames[i], e);
    if (e < 0) bottom += "/" + power_text(kNames[i], -e);
  }
  return (top.empty() ? "1" : top) + bottom;
}

// --- inference ---------------------------------------------------------------------------------

namespace {

void note(std::string& error, std::string message) {
  if (error.empty()) error = std::move(message);
}

// The quantities of a sum's terms (or of min/max's arguments) combined: every known one must have
// the same dimension; soft ones agree with anything.
Quantity combine(std::span<const Quantity> terms, const Expr& e, std::string& error) {
  const Quantity* known = nullptr;
  const Quantity* soft = nullptr;
  bool unknown = false;
  for (const Quantity& q : terms) {
    if (q.kind == Quantity::Kind::kUnknown) unknown = true;
    if (q.kind == Quantity::Kind::kSoft && soft == nullptr) soft = &q;
    if (!q.is_known()) continue;
    if (known == nullptr) {
      known = &q;
    } else if (!(q.dimension == known->dimension)) {
      std::string message = "'";
      message += e.to_string();
      message += "' adds " + known->dimension.to_string() + " and " + q.dimension.to_string();
      note(error, std::move(message));
    }
  }
  if (known != nullptr) return *known;
  if (unknown) return Quantity::unknown();
  return soft != nullptr ? *soft : Quantity::number();
}

// The quantity of `e` from those of its operands, `args` (one per operand, in order).
Quantity node_quantity(const Expr& e, std::span<const Quantity> args, const QuantityLookup& lookup,
                       std::string& error) {
  switch (e.kind()) {
    case Expr::Kind::kNumber: return Quantity::number();
    case Expr::Kind::kSymbol: {
      if (auto q = lookup(e.name())) return *q;
      if (e.name() == "t") return Quantity::soft(Dimension::of(0, 0, 1));
      return Quantity::unknown();
    }
    case Expr::Kind::kAdd: {
      return combine(args, e, error);
    }
    case Expr::Kind::kMul: {
      Dimension d;
      bool dimensional = false;
      bool soft = false;
      bool unknown = false;
      const std::span<const Expr> factors = e.operands();
      for (std::size_t i = 0; i < factors.size(); ++i) {
        if (factors[i].is_number()) {
          soft = soft || std::abs(factors[i].value()) != 1.0;  // a sign is not a unit
          continue;
        }
        const Quantity& q = args[i];
        if (q.kind == Quantity::Kind::kUnknown) unknown = true;
        if (q.has_dimension()) {
          dimensional = true;
          soft = soft || q.kind == Quantity::Kind::kSoft;
          d = d * q.dimension;
        }
      }
      if (unknown) return Quantity::unknown();
      if (!dimensional) return Quantity::number();
      return soft ? Quantity::soft(d) : Quantity::known(d);
    }
    case Expr::Kind::kPow: {
      const Expr& exponent = e.operands()[1];
      const Quantity& b = args[0];
      const Quantity& x = args[1];
      if (x.is_known() && !x.dimension.dimensionless()) {
        note(error, "the exponent of '" + e.to_string() + "' has unit " + x.dimension.to_string() +
                        "; an exponent is a number");
      }
      if (!b.has_dimension() || b.dimension.dimensionless()) return b;
      const std::optional<Dimension> d =
          exponent.is_number() ? b.dimension.pow(exponent.value()) : std::nullopt;
      if (d) return {b.kind, *d};
      if (b.is_known()) {
        note(error, "'" + e.to_string() + "' raises a quantity in " + b.dimension.to_string() +
                        (exponent.is_number()
                             ? " to a power that gives no unit (only whole and half powers do)"
                             : " to a power that is not a plain number"));
      }
      return Quantity::unknown();
    }
    case Expr::Kind::kCall: {
      const Quantity& a = args[0];
      switch (e.function()) {
        case Function::kAbs: return a;
        case Function::kSqrt: {
          if (!a.has_dimension()) return a;
          if (auto d = a.dimension.pow(0.5)) return {a.kind, *d};
          if (a.is_known()) {
            note(error, "'" + e.to_string() + "' takes the square root of a quantity in " +
                            a.dimension.to_string() + ", which gives no unit");
          }
          return Quantity::unknown();
        }
        case Function::kSign:
        case Function::kStep: return Quantity::number();
        case Function::kMin:
        case Function::kMax: return combine(args, e, error);
        case Function::kAtan2: (void)combine(args, e, error); return Quantity::number();
        default:  // sin, cos, exp, log, ...: of a pure number
          if (a.is_known() && !a.dimension.dimensionless()) {
            note(error, "'" + e.to_string() + "' takes " +
                            std::string(function_name(e.function())) + " of a quantity in " +
                            a.dimension.to_string() + "; its argument must be a pure number");
          }
          return Quantity::number();
      }
    }
  }
  return Quantity::unknown();
}

// Post-order over an explicit stack: an expression as deep as the parser allows must not take a
// call frame per level (sanitizer builds give each frame kilobytes).
Quantity infer(const Expr& root, const QuantityLookup& lookup, std::string& error) {
  struct Pending {
    const Expr* expr;
    std::size_t next = 0;  // the next operand to infer
  };
  std::vector<Pending> stack{{&root}};
  std::vector<Quantity> values;  // of the operands inferred so far, innermost last
  while (!stack.empty()) {
    const Expr& e = *stack.back().expr;
    const std::span<const Expr> operands = e.operands();
    if (stack.back().next < operands.size()) {
      const Expr* operand = &operands[stack.back().next++];
      stack.push_back({operand});
      continue;
    }
    const std::size_t n = operands.size();
    const Quantity q = node_quantity(e, std::span<const Quantity>(values).last(n), lookup, error);
    values.erase(values.end() - static_cast<std::ptrdiff_t>(n), values.end());
    values.push_back(q);
    stack.pop_back();
  }
  return values.back();
}

}  // namespace

Quantity infer_quantity(const Expr& e, const QuantityLookup& lookup, std::string& error) {
  return infer(e, lookup, error);
}

// --- domains -----------------------------------------------------------------------------------

std::span<const DomainInfo> domains() {
  static const std::array<DomainInfo, kNumDomains> table = {{
      {Domain::kTranslation, "mechanical translation", Dimension::of(1, 1, -2),
       Dimension::of(0, 1, -1)},
      {Domain::kRotation, "mechanical rotation", Dimension::of(1, 2, -2), Dimension::of(0, 0, -1)},
      {Domain::kElectrical, "electrical", Dimension::of(1, 2, -3, -1), Dimension::of(0, 0, 0, 1)},
      {Domain::kHydraulic, "hydraulic", Dimension::of(1, -1, -2), Dimension::of(0, 3, -1)},
      {Domain::kThermal, "thermal", Dimension::of(0, 0, 0, 0, 1), Dimension::of(1, 2, -3, 0, -1)},
  }};
  return table;
}

const DomainInfo& domain_info(Domain domain) {
  return domains()[static_cast<std::size_t>(domain)];
}

namespace {

const Dimension kSecond = Dimension::of(0, 0, 1);

// What a one-port element's value or law must give on a bond of a domain.
struct Expectation {
  const char* what;        // "inertia", "effort", "law"
  Dimension needed;        // of the value, or of the law's result
  const char* variable;    // the law's port variable ("p"), or nullptr for a value
  Dimension variable_dim;  // its dimension
  const char* result;      // what a law gives: "flow", "effort"
};

Expectation expectation(const Element& el, const DomainInfo& d) {
  const Dimension e = d.effort;
  const Dimension f = d.flow;
  using Form = ConstitutiveLaw::Form;
  switch (el.kind) {
    case ElementKind::kSe:
    case ElementKind::kMSe: return {"effort", e, nullptr, {}, nullptr};
    case ElementKind::kSf:
    case ElementKind::kMSf: return {"flow", f, nullptr, {}, nullptr};
    case ElementKind::kI:
      if (el.law.form == Form::kLinear) return {"inertia", e * kSecond / f, nullptr, {}, nullptr};
      return {"law", f, "p", e * kSecond, "flow"};
    case ElementKind::kC:
      if (el.law.form == Form::kLinear)
        return {"compliance", f * kSecond / e, nullptr, {}, nullptr};
      return {"law", e, "q", f * kSecond, "effort"};
    case ElementKind::kR:
      if (el.law.form == Form::kLinear) return {"resistance", e / f, nullptr, {}, nullptr};
      if (el.law.form == Form::kEffortOf) return {"law", e, "f", f, "effort"};
      return {"law", f, "e", e, "flow"};
    default: return {"value", {}, nullptr, {}, nullptr};
  }
}

enum class Fit : std::uint8_t { kMatch, kMismatch, kUndetermined };

struct Verdict {
  Fit fit = Fit::kUndetermined;
  std::string message;  // for a mismatch: why, without the element's name
  std::string why;      // for a match: "its inertia in kg"
};

const Expr& value_of(const Element& el) {
  return is_storage(el.kind) || el.kind == ElementKind::kR ? el.law.expression : el.parameter;
}

std::string article_domain(const DomainInfo& d) {
  return (d.name[0] == 'e' ? "an " : "a ") + std::string(d.name);
}

// How the element's value or law fits domain `d`; with `explain`, in words. `value` is the
// quantity of a value (not a law), when the caller has it already.
Verdict one_port_verdict(const Element& el, const DomainInfo& d, const QuantityLookup& symbols,
                         const Dimension* declared, const BondGraph& graph, BondId bond,
                         bool explain, const Quantity* value = nullptr) {
  const Expectation x = expectation(el, d);
  Verdict v;
  Quantity q;
  std::string error;
  if (x.variable == nullptr) {
    if (value != nullptr) {
      q = *value;
    } else {
      q = declared != nullptr ? Quantity::known(*declared) : infer(value_of(el), symbols, error);
    }
    if (!q.has_dimension()) return v;
    if (q.dimension == x.needed) {
      v.fit = Fit::kMatch;
      if (explain) v.why = std::string("its ") + x.what + " in " + q.dimension.to_string();
      return v;
    }
    if (!q.is_known()) return v;  // soft: its numbers may carry the difference
    v.fit = Fit::kMismatch;
    if (explain) {
      v.message = std::string("its ") + x.what + " is in " + q.dimension.to_string() +
                  ", but the " + x.what + " on " + article_domain(d) + " bond (" +
                  graph.describe_bond(bond) + ") is in " + x.needed.to_string();
    }
    return v;
  }
  const std::string var = x.variable;
  const Dimension var_dim = x.variable_dim;
  const QuantityLookup with_port = [&](const std::string& s) -> std::optional<Quantity> {
    if (s == var) return Quantity::known(var_dim);
    return symbols(s);
  };
  // A law is checked when it uses a quantity with a unit besides its port variable: `e = f^2`
  // leaves its coefficient's unit unwritten, `e = c*f^2` with c in kg/m does not.
  const std::set<std::string> used = el.law.expression.symbols();
  if (std::none_of(used.begin(), used.end(), [&](const std::string& s) {
        if (s == var) return false;
        const auto found = symbols(s);
        return found && found->has_dimension();
      }))
    return v;
  q = infer(el.law.expression, with_port, error);
  const std::string law =
      explain ? std::string(x.result)[0] + std::string(" = ") + el.law.expression.to_string() : "";
  if (!error.empty()) {
    v.fit = Fit::kMismatch;
    if (explain)
      v.message = "with " + var + " in " + var_dim.to_string() + " (" + article_domain(d) +
                  " bond), its law " + law + " is inconsistent: " + error;
    return v;
  }
  if (!q.has_dimension()) return v;
  if (q.dimension == x.needed) {
    v.fit = Fit::kMatch;
    if (explain) v.why = "its law " + law + " with " + var + " in " + var_dim.to_string();
    return v;
  }
  if (!q.is_known()) return v;
  v.fit = Fit::kMismatch;
  if (explain)
    v.message = "its law " + law + " gives " + q.dimension.to_string() + " with " + var + " in " +
                var_dim.to_string() + ", but the " + x.result + " of " + article_domain(d) +
                " bond (" + graph.describe_bond(bond) + ") is in " + x.needed.to_string();
  return v;
}

// The modulus of a two-port relates its ports' domains: TF e1 = m e2, GY e1 = r f2.
bool two_port_fits(ElementKind kind, const Dimension& modulus, Domain d1, Domain d2) {
  const DomainInfo& a = domain_info(d1);
  const DomainInfo& b = domain_info(d2);
  return is_transformer(kind) ? a.effort / b.effort == modulus : a.effort / b.flow == modulus;
}

class UnionFind {
 public:
  explicit UnionFind(std::size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0U); }
  std::uint32_t find(std::uint32_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];
      x = parent_[x];
    }
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }

 private:
  std::vector<std::uint32_t> parent_;
};

}  // namespace

DomainAnalysis analyse_domains(const BondGraph& graph, const QuantityLookup& symbols,
                               const std::unordered_map<std::string, Dimension>& declared) {
  const std::size_t n_bonds = graph.num_bonds();
  const std::size_t n_elements = graph.num_elements();
  DomainAnalysis out;
  out.bond_domains.assign(n_bonds, std::nullopt);
  if (n_bonds == 0) return out;

  // Bonds joined by junctions share a domain: one class per connected junction structure.
  UnionFind classes(n_bonds);
  for (ElementId id = 0; id < n_elements; ++id) {
    if (!is_junction(graph.element(id).kind)) continue;
    const auto bonds = graph.bonds_of(id);
    for (std::size_t k = 1; k < bonds.size(); ++k) classes.unite(bonds[0], bonds[k]);
  }
  struct ClassDomain {
    std::optional<Domain> domain;
    ElementId by = kInvalidId;  // the element whose unit decided it
  };
  std::vector<ClassDomain> cls(n_bonds);
  std::vector<bool> reported(n_elements, false);
  auto fail = [&](ElementId id, std::string message, std::vector<Diagnostic> notes = {}) {
    reported[id] = true;
    out.errors.push_back({Severity::kError,
                          "element " + graph.describe_element(id) + ": " + message,
                          graph.element(id).location, std::move(notes)});
  };
  const auto declared_of = [&](const Element& el) -> const Dimension* {
    const auto it = declared.find(el.name);
    return it == declared.end() ? nullptr : &it->second;
  };
  std::vector<BondId> queue;  // classes whose domain became known, to carry over two-ports
  std::vector<std::optional<Dimension>> modulus(n_elements);  // of two-ports, when known
  // Why element `by` makes its bond (or a two-port its port) domain `d`, in words: worked out
  // again only for a message.
  auto why = [&](ElementId by, Domain d) -> std::string {
    const Element& el = graph.element(by);
    if (is_two_port(el.kind)) return "its modulus in " + modulus[by]->to_string();
    return one_port_verdict(el, domain_info(d), symbols, declared_of(el), graph,
                            graph.bonds_of(by)[0], true)
        .why;
  };
  // Gives class `c` domain `d`, or reports that it already has another.
  auto assign = [&](std::uint32_t c, Domain d, ElementId by, BondId bond) {
    ClassDomain& k = cls[c];
    if (!k.domain) {
      k = {d, by};
      queue.push_back(c);
      return;
    }
    if (*k.domain == d) return;
    const std::string other = graph.describe_element(k.by);
    fail(by,
         why(by, d) + " makes " + graph.describe_bond(bond) + " " +
             std::string(domain_info(d).name) + ", but element " + other + " makes it " +
             std::string(domain_info(*k.domain).name) + " (" + why(k.by, *k.domain) +
             "); they are joined through junctions or two-ports",
         {{Severity::kNote,
           "element " + other + " is " + std::string(domain_info(*k.domain).name) + " here",
           graph.element(k.by).location,
           {}}});
  };

  // One-port elements: the domains their value or law fits.
  std::vector<std::optional<Domain>> fits_alone(n_elements);
  std::vector<bool> no_fit(n_elements, false);
  for (ElementId id = 0; id < n_elements; ++id) {
    const Element& el = graph.element(id);
    if (!is_one_port(el.kind) || graph.bonds_of(id).size() != 1) continue;
    const BondId bond = graph.bonds_of(id)[0];
    const Dimension* decl = declared_of(el);
    const bool is_law = expectation(el, domains()[0]).variable != nullptr;
    Quantity value;  // of a value (not a law), the same for every domain
    if (!is_law) {
      std::string error;
      value = decl != nullptr ? Quantity::known(*decl) : infer(value_of(el), symbols, error);
      if (!error.empty()) {
        fail(id, "its " + std::string(expectation(el, domains()[0]).what) + " " +
                     value_of(el).to_string() + " is inconsistent: " + error);
        continue;
      }
      if (!value.has_dimension()) continue;  // fits every domain
    }
    std::array<Fit, kNumDomains> fits{};
    int matches = 0;
    int undetermined = 0;
    for (std::size_t k = 0; k < kNumDomains; ++k) {
      fits[k] = one_port_verdict(el, domains()[k], symbols, decl, graph, bond, false,
                                 is_law ? nullptr : &value)
                    .fit;
      matches += fits[k] == Fit::kMatch ? 1 : 0;
      undetermined += fits[k] == Fit::kUndetermined ? 1 : 0;
    }
    if (matches == 1) {
      for (std::size_t k = 0; k < kNumDomains; ++k) {
        if (fits[k] != Fit::kMatch) continue;
        fits_alone[id] = domains()[k].domain;
        assign(classes.find(bond), domains()[k].domain, id, bond);
      }
    } else if (matches == 0 && undetermined == 0) {
      no_fit[id] = true;  // reported at the end, against its bond's domain when that is known
    }
  }
  auto report_no_fit = [&](ElementId id) {
    const Element& el = graph.element(id);
    const Dimension* decl = declared_of(el);
    const Expectation x = expectation(el, domains()[0]);
    std::string list;
    for (const DomainInfo& d : domains())
      list += (list.empty() ? "" : ", ") + std::string(d.name) + " " +
              expectation(el, d).needed.to_string();
    if (x.variable != nullptr) {
      const Verdict v =
          one_port_verdict(el, domains()[0], symbols, decl, graph, graph.bonds_of(id)[0], true);
      fail(id, "its law fits no domain: " + v.message + "; the " + x.result +
                   " of each domain: " + list);
      return;
    }
    std::string ignored;
    const Quantity q =
        decl != nullptr ? Quantity::known(*decl) : infer(value_of(el), symbols, ignored);
    std::string hint;
    for (const DomainInfo& d : domains()) {
      if (is_source(el.kind) && q.dimension == expectation(el, d).needed * kSecond)
        hint = "; it is the integral of " + article_domain(d).substr(0, 2) + x.what + " of " +
               article_domain(d) + " bond: drive the source with its rate, rate(SIGNAL)";
    }
    fail(id, "its " + std::string(x.what) + " is in " + q.dimension.to_string() +
                 ", which is not the " + x.what + " of any domain (" + list + ")" + hint);
  };

  // Two-ports whose modulus has a unit carry a domain from one port to the other.
  std::vector<std::vector<ElementId>> two_ports_at(n_bonds);  // by class
  for (ElementId id = 0; id < n_elements; ++id) {
    const Element& el = graph.element(id);
    if (!is_two_port(el.kind) || graph.bonds_of(id).size() != 2) continue;
    Quantity q;
    if (const Dimension* decl = declared_of(el)) {
      q = Quantity::known(*decl);
    } else {
      std::string error;
      q = infer(el.parameter, symbols, error);
      if (!error.empty()) {
        fail(id, "its modulus " + el.parameter.to_string() + " is inconsistent: " + error);
        continue;
      }
    }
    if (!q.is_known()) continue;
    modulus[id] = q.dimension;
    for (const Port port : {Port::kP1, Port::kP2})
      two_ports_at[classes.find(graph.bond_at(id, port))].push_back(id);
  }
  std::vector<bool> two_port_done(n_elements, false);
  for (std::size_t next = 0; next < queue.size(); ++next) {
    for (const ElementId id : two_ports_at[queue[next]]) {
      if (two_port_done[id] || reported[id]) continue;
      const Element& el = graph.element(id);
      const BondId b1 = graph.bond_at(id, Port::kP1);
      const BondId b2 = graph.bond_at(id, Port::kP2);
      const std::uint32_t c1 = classes.find(b1);
      const std::uint32_t c2 = classes.find(b2);
      if (cls[c1].domain && cls[c2].domain) {
        two_port_done[id] = true;
        const Domain d1 = *cls[c1].domain;
        const Domain d2 = *cls[c2].domain;
        if (!two_port_fits(el.kind, *modulus[id], d1, d2)) {
          const Dimension need = is_transformer(el.kind)
                                     ? domain_info(d1).effort / domain_info(d2).effort
                                     : domain_info(d1).effort / domain_info(d2).flow;
          fail(id, "its modulus is in " + modulus[id]->to_string() + ", but it joins " +
                       std::string(domain_info(d1).name) + " at p1 (" + graph.describe_bond(b1) +
                       ") to " + std::string(domain_info(d2).name) + " at p2 (" +
                       graph.describe_bond(b2) + "), which needs a modulus " +
                       (need.dimensionless() ? std::string("that is a pure number")
                                             : "in " + need.to_string()));
        }
        continue;
      }
      const bool forward = cls[c1].domain.has_value();
      const Domain known = forward ? *cls[c1].domain : *cls[c2].domain;
      std::vector<Domain> candidates;
      for (const DomainInfo& d : domains()) {
        if (forward ? two_port_fits(el.kind, *modulus[id], known, d.domain)
                    : two_port_fits(el.kind, *modulus[id], d.domain, known))
          candidates.push_back(d.domain);
      }
      two_port_done[id] = true;
      if (candidates.empty()) {
        fail(id, "its modulus is in " + modulus[id]->to_string() + ", which joins " +
                     std::string(domain_info(known).name) + " at " + (forward ? "p1" : "p2") +
                     " to no domain at " + (forward ? "p2" : "p1"));
        continue;
      }
      if (candidates.size() == 1) {
        assign(forward ? c2 : c1, candidates[0], id, forward ? b2 : b1);
      }
    }
  }

  for (BondId b = 0; b < n_bonds; ++b) out.bond_domains[b] = cls[classes.find(b)].domain;

  // Every one-port on a bond of known domain fits it.
  for (ElementId id = 0; id < n_elements; ++id) {
    const Element& el = graph.element(id);
    if (reported[id] || !is_one_port(el.kind) || graph.bonds_of(id).size() != 1) continue;
    const BondId bond = graph.bonds_of(id)[0];
    const auto d = out.bond_domains[bond];
    if (!d && no_fit[id]) report_no_fit(id);
    if (!d || fits_alone[id] == d) continue;
    const Dimension* decl = declared_of(el);
    if (one_port_verdict(el, domain_info(*d), symbols, decl, graph, bond, false).fit ==
        Fit::kMismatch)
      fail(id, one_port_verdict(el, domain_info(*d), symbols, decl, graph, bond, true).message);
  }
  // Fields: an entry of a matrix law relates its row's port to its column's (a stiffness entry
  // K_ij is e_i per q_j), an energy is in the energy unit of every port, with each port's
  // variable in its port's unit. Ports of unknown domain are not checked; nor are entries
  // written as bare numbers, as for one-ports.
  for (ElementId id = 0; id < n_elements; ++id) {
    const Element& el = graph.element(id);
    if (!is_field(el.kind) || reported[id]) continue;
    const FieldLaw& law = el.field;
    const std::vector<BondId> bonds = graph.field_bonds(id);
    if (bonds.size() != law.size()) continue;  // the build reported it
    std::vector<const DomainInfo*> port(bonds.size(), nullptr);
    for (std::size_t i = 0; i < bonds.size(); ++i) {
      if (const auto d = out.bond_domains[bonds[i]]) port[i] = &domain_info(*d);
    }
    auto describe_port = [&](std::size_t i) {
      return "port " + law.port_name(i) + " (" + std::string(port[i]->name) + ", " +
             graph.describe_bond(bonds[i]) + ")";
    };
    // The unit of port i's variable in the energy: a momentum in e·s, a displacement in f·s.
    auto variable_dim = [&](std::size_t i) {
      return law.momentum_port(el.kind, i) ? port[i]->effort * kSecond : port[i]->flow * kSecond;
    };
    using Form = FieldLaw::Form;
    if (law.form != Form::kEnergy) {
      auto needed = [&](std::size_t i, std::size_t j) {
        const DomainInfo& r = *port[i];
        const DomainInfo& c = *port[j];
        switch (law.form) {
          case Form::kStiffness: return r.effort / (c.flow * kSecond);
          case Form::kCompliance: return r.flow * kSecond / c.effort;
          case Form::kInverseMass: return r.flow / (c.effort * kSecond);
          case Form::kMass: return r.effort * kSecond / c.flow;
          case Form::kResistance: return r.effort / c.flow;
          case Form::kConductance: return r.flow / c.effort;
          case Form::kEnergy: break;
        }
        return Dimension();
      };
      const std::string form(field_form_name(law.form));
      for (std::size_t i = 0; i < law.matrix.size() && !reported[id]; ++i) {
        for (std::size_t j = 0; j < law.matrix[i].size() && !reported[id]; ++j) {
          const Expr& entry = law.matrix[i][j];
          std::string error;
          const Quantity q = infer(entry, symbols, error);
          const std::string which = "its " + form + " entry (" + std::to_string(i + 1) + ", " +
                                    std::to_string(j + 1) + ") " + entry.to_string();
          if (!error.empty()) {
            fail(id, which + " is inconsistent: " + error);
          } else if (port[i] != nullptr && port[j] != nullptr && q.is_known() &&
                     !(q.dimension == needed(i, j))) {
            fail(id, which + " is in " + q.dimension.to_string() + ", but " +
                         (i == j ? "on " + describe_port(i)
                                 : "between " + describe_port(i) + " and " + describe_port(j)) +
                         " a " + form + " entry is in " + needed(i, j).to_string());
          }
        }
      }
      continue;
    }
    // An energy is checked when it reads a quantity with a unit besides its port variables.
    std::vector<std::string> variables(bonds.size());
    for (std::size_t i = 0; i < bonds.size(); ++i) variables[i] = law.port_variable(el.kind, i);
    auto port_of_variable = [&](const std::string& name) -> std::optional<std::size_t> {
      const auto it = std::find(variables.begin(), variables.end(), name);
      if (it == variables.end()) return std::nullopt;
      return static_cast<std::size_t>(it - variables.begin());
    };
    const std::set<std::string> used = law.energy.symbols();
    if (std::none_of(used.begin(), used.end(), [&](const std::string& name) {
          if (port_of_variable(name)) return false;
          const auto found = symbols(name);
          return found && found->has_dimension();
        }))
      continue;
    const QuantityLookup with_ports = [&](const std::string& name) -> std::optional<Quantity> {
      if (const auto i = port_of_variable(name)) {
        if (port[*i] == nullptr) return Quantity::unknown();
        return Quantity::known(variable_dim(*i));
      }
      return symbols(name);
    };
    std::string error;
    const Quantity q = infer(law.energy, with_ports, error);
    std::string units;
    for (std::size_t i = 0; i < bonds.size(); ++i) {
      if (port[i] == nullptr) continue;
      units += (units.empty() ? "" : ", ") + variables[i] + " in " + variable_dim(i).to_string();
    }
    if (!error.empty()) {
      fail(id, "with " + units + ", its energy " + law.energy.to_string() +
                   " is inconsistent: " + error);
      continue;
    }
    if (!q.is_known()) continue;
    for (std::size_t i = 0; i < bonds.size(); ++i) {
      if (port[i] == nullptr) continue;
      const Dimension energy = port[i]->effort * port[i]->flow * kSecond;
      if (q.dimension == energy) continue;
      fail(id, "with " + units + ", its energy " + law.energy.to_string() + " is in " +
                   q.dimension.to_string() + ", but the energy at " + describe_port(i) +
                   " is in " + energy.to_string());
      break;
    }
  }

  std::stable_sort(out.errors.begin(), out.errors.end(),
                   [](const Diagnostic& a, const Diagnostic& b) {
                     return std::tie(a.location.file, a.location.line, a.location.column) <
                            std::tie(b.location.file, b.location.line, b.location.column);
                   });
  return out;
}

std::optional<Dimension> variable_dimension(const BondGraph& graph,
                                            std::span<const std::optional<Domain>> bond_domains,
                                            std::string_view name) {
  bool derivative = false;
  if (name.rfind("der_", 0) == 0) {
    derivative = true;
    name.remove_prefix(4);
  }
  if (name.size() < 3 || name[1] != '_') return std::nullopt;
  const char kind = name[0];
  const std::string_view rest = name.substr(2);
  auto domain_of = [&](BondId b) -> const DomainInfo* {
    if (b >= bond_domains.size() || !bond_domains[b]) return nullptr;
    return &domain_info(*bond_domains[b]);
  };
  if ((kind == 'e' || kind == 'f') && !derivative) {
    const auto b = graph.find_bond(rest);
    if (!b) return std::nullopt;
    const DomainInfo* d = domain_of(*b);
    if (d == nullptr) return std::nullopt;
    return kind == 'e' ? d->effort : d->flow;
  }
  if (kind == 'p' || kind == 'q') {
    const auto el = graph.find_element(rest);
    if (!el || graph.bonds_of(*el).size() != 1) return std::nullopt;
    const ElementKind k = graph.element(*el).kind;
    if ((kind == 'p') != (k == ElementKind::kI) || !is_storage(k)) return std::nullopt;
    const DomainInfo* d = domain_of(graph.bonds_of(*el)[0]);
    if (d == nullptr) return std::nullopt;
    const Dimension rate = kind == 'p' ? d->effort : d->flow;  // ṗ = e, q̇ = f
    return derivative ? rate : rate * kSecond;
  }
  return std::nullopt;
}

}  // namespace bondgraph
