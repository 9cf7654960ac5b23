#pragma once
/// @file
/// Physical dimensions, the physical domain of each bond, and the dimensional check of a bond
/// graph: that every value and law has the dimension its element and its bond's domain need.
///
/// The check uses what the model says and nothing more. A value written without a unit is not
/// checked; a plain number fits beside any unit in a sum (`t - 1`), and multiplies as a pure
/// number. The domain of a bond (mechanical translation, rotation, electrical, hydraulic, thermal)
/// follows from the units of the elements on it, through the junctions (all bonds of a junction
/// share a domain) and the transformers and gyrators (whose modulus' unit maps one domain to
/// another).

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "bondgraph/bond_graph.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/expression.hpp"

namespace bondgraph {

/// A physical dimension: the exponents of the SI base units kg, m, s, A, K. Exponents are whole
/// or half numbers (a square root halves them). Angles are pure numbers, as in SI.
class Dimension {
 public:
  enum class Base : std::uint8_t { kMass, kLength, kTime, kCurrent, kTemperature };
  static constexpr std::size_t kBases = 5;

  /// Dimensionless.
  constexpr Dimension() = default;
  /// kg^mass m^length s^time A^current K^temperature.
  [[nodiscard]] static Dimension of(int mass, int length, int time, int current = 0,
                                    int temperature = 0);

  [[nodiscard]] double exponent(Base base) const;
  [[nodiscard]] bool dimensionless() const;
  [[nodiscard]] Dimension operator*(const Dimension& other) const;
  [[nodiscard]] Dimension operator/(const Dimension& other) const;
  /// This dimension to the power `exponent`; nullopt unless every exponent comes out a whole or
  /// half number of moderate size.
  [[nodiscard]] std::optional<Dimension> pow(double exponent) const;
  bool operator==(const Dimension& other) const = default;

  /// A unit of this dimension that the .bg language reads back: a named SI unit or a usual
  /// combination where there is one ("N", "m/s^2", "N*s/m", "Ohm"), else base units
  /// ("kg*m^2/s^3/A"); "1" when dimensionless.
  [[nodiscard]] std::string to_string() const;

 private:
  static constexpr int kLimit = 4000;  // twice the largest exponent kept; beyond, saturated
  std::array<std::int16_t, kBases> twice_{};
};

/// What the dimensional check knows of a value.
struct Quantity {
  enum class Kind : std::uint8_t {
    kNumber,   ///< a plain number (literals, `pi`, the results of sin, exp, step, ...): fits
               ///< beside any unit in a sum (`x + 0.1`)
    kKnown,    ///< of `dimension`, from units written in the model
    kSoft,     ///< of `dimension` if its plain numbers are pure; but a number in it may carry a
               ///< unit people leave unwritten (0.5 in `c*f + 0.5*f*abs(f)`, 2π in
               ///< `sin(2*pi*t)`): agrees with any unit, and is used only where it agrees
    kUnknown,  ///< written without units: not checked
  };
  Kind kind = Kind::kUnknown;
  Dimension dimension;

  [[nodiscard]] static Quantity number() { return {Kind::kNumber, {}}; }
  [[nodiscard]] static Quantity known(Dimension d) { return {Kind::kKnown, d}; }
  [[nodiscard]] static Quantity soft(Dimension d) { return {Kind::kSoft, d}; }
  [[nodiscard]] static Quantity unknown() { return {Kind::kUnknown, {}}; }
  [[nodiscard]] bool is_known() const { return kind == Kind::kKnown; }
  [[nodiscard]] bool has_dimension() const { return kind == Kind::kKnown || kind == Kind::kSoft; }
};

/// The quantity of a symbol, or nullopt for a symbol the caller does not know (unknown).
using QuantityLookup = std::function<std::optional<Quantity>(const std::string& symbol)>;

/// The quantity `e` gives with its symbols' quantities from `lookup`; `t` is time [s] (soft:
/// `Se F = t` is a ramp of 1 N/s as people write it) unless `lookup` says otherwise. A product
/// with a number coefficient other than ±1 is soft. The first inconsistency found between known
/// quantities (a sum of different units, a unit inside sin or exp, a power of a unit that is not
/// a number) is described in `error`, which is left alone when there is none; the result is then
/// the best guess, for further checks.
[[nodiscard]] Quantity infer_quantity(const Expr& e, const QuantityLookup& lookup,
                                      std::string& error);

/// The physical domains of bonds: each gives the dimensions of effort and flow.
enum class Domain : std::uint8_t {
  kTranslation,  ///< force [N], velocity [m/s]
  kRotation,     ///< torque [N*m], angular velocity [rad/s]
  kElectrical,   ///< voltage [V], current [A]
  kHydraulic,    ///< pressure [Pa], volume flow [m^3/s]
  kThermal,      ///< temperature [K], entropy flow [W/K]
};
inline constexpr std::size_t kNumDomains = 5;

struct DomainInfo {
  Domain domain;
  std::string_view name;  ///< "mechanical translation", "electrical", ...
  Dimension effort;
  Dimension flow;
};
/// Every domain, in the order of the enum.
[[nodiscard]] std::span<const DomainInfo> domains();
[[nodiscard]] const DomainInfo& domain_info(Domain domain);

/// The result of the dimensional check of a graph.
struct DomainAnalysis {
  /// The domain of each bond (by BondId) where the units of the model determine it.
  std::vector<std::optional<Domain>> bond_domains;
  /// Each located at the element concerned, naming its bond and the unit expected.
  std::vector<Diagnostic> errors;
};

/// Checks every element's value or law against the domain of its bonds, and works those domains
/// out. `symbols` gives the quantities of parameters and inputs. `declared` gives, by element
/// name, the dimension of a value written with a unit (`R damper = 1000 [N*s/m]`): it stands for
/// the value's own. Linear in the number of elements and bonds.
[[nodiscard]] DomainAnalysis analyse_domains(
    const BondGraph& graph, const QuantityLookup& symbols,
    const std::unordered_map<std::string, Dimension>& declared = {});

/// The dimension of a variable of the state equations, when its bond's domain is known: `e_B`,
/// `f_B` (bond B), `p_X`, `q_X` (storage element X), `der_p_X`, `der_q_X`.
[[nodiscard]] std::optional<Dimension> variable_dimension(
    const BondGraph& graph, std::span<const std::optional<Domain>> bond_domains,
    std::string_view name);

}  // namespace bondgraph
