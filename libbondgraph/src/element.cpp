#include "bondgraph/element.hpp"

#include <array>
#include <utility>

namespace bondgraph {

namespace {
constexpr std::array<std::pair<ElementKind, std::string_view>, 17> kKindNames = {{
    {ElementKind::kSe, "Se"},
    {ElementKind::kSf, "Sf"},
    {ElementKind::kMSe, "MSe"},
    {ElementKind::kMSf, "MSf"},
    {ElementKind::kI, "I"},
    {ElementKind::kC, "C"},
    {ElementKind::kR, "R"},
    {ElementKind::kTF, "TF"},
    {ElementKind::kMTF, "MTF"},
    {ElementKind::kGY, "GY"},
    {ElementKind::kMGY, "MGY"},
    {ElementKind::kZero, "0"},
    {ElementKind::kOne, "1"},
    {ElementKind::kCField, "C-field"},
    {ElementKind::kIField, "I-field"},
    {ElementKind::kRField, "R-field"},
    {ElementKind::kICField, "IC-field"},
}};
}  // namespace

std::string_view kind_name(ElementKind kind) {
  return kKindNames.at(static_cast<std::size_t>(kind)).second;
}

std::optional<ElementKind> kind_from_name(std::string_view name) {
  for (const auto& [kind, text] : kKindNames) {
    if (text == name) return kind;
  }
  return std::nullopt;
}

std::string_view port_variable(ElementKind kind, ConstitutiveLaw::Form form) {
  if (form == ConstitutiveLaw::Form::kLinear) return {};
  switch (kind) {
    case ElementKind::kI: return "p";
    case ElementKind::kC: return "q";
    case ElementKind::kR: return form == ConstitutiveLaw::Form::kEffortOf ? "f" : "e";
    default: return {};
  }
}

std::string FieldLaw::port_name(std::size_t i) const {
  if (i < ports.size()) return ports[i];
  std::string name(1, 'p');  // not "p" + ...: g++ 12 warns falsely (-Wrestrict) on that
  name += std::to_string(i + 1);
  return name;
}

FieldLaw FieldLaw::linear(Form form, std::vector<std::vector<Expr>> matrix,
                          std::vector<std::string> ports) {
  FieldLaw law;
  law.form = form;
  law.matrix = std::move(matrix);
  law.ports = std::move(ports);
  return law;
}

FieldLaw FieldLaw::from_energy(Expr energy, std::size_t ports, std::vector<std::string> port_names) {
  FieldLaw law;
  law.form = Form::kEnergy;
  law.energy = std::move(energy);
  law.energy_ports = ports;
  law.ports = std::move(port_names);
  return law;
}

std::string_view field_form_name(FieldLaw::Form form) {
  switch (form) {
    case FieldLaw::Form::kStiffness: return "stiffness";
    case FieldLaw::Form::kCompliance: return "compliance";
    case FieldLaw::Form::kInverseMass: return "inverse mass";
    case FieldLaw::Form::kMass: return "mass";
    case FieldLaw::Form::kResistance: return "resistance";
    case FieldLaw::Form::kConductance: return "conductance";
    case FieldLaw::Form::kEnergy: return "energy";
  }
  return "energy";
}

ElementKind field_kind_of(FieldLaw::Form form) {
  switch (form) {
    case FieldLaw::Form::kInverseMass:
    case FieldLaw::Form::kMass: return ElementKind::kIField;
    case FieldLaw::Form::kResistance:
    case FieldLaw::Form::kConductance: return ElementKind::kRField;
    default: return ElementKind::kCField;
  }
}

std::string field_port_variable(ElementKind kind, std::size_t i) {
  std::string name(1, kind == ElementKind::kIField ? 'p' : 'q');
  name += std::to_string(i + 1);
  return name;
}

std::string FieldLaw::port_variable(ElementKind kind, std::size_t i) const {
  std::string name(1, momentum_port(kind, i) ? 'p' : 'q');
  name += std::to_string(i + 1);
  return name;
}

Expr state_of(std::string_view element) {
  return Expr::symbol("state(" + std::string(element) + ")");
}
Expr effort_of(std::string_view target) {
  return Expr::symbol("effort(" + std::string(target) + ")");
}
Expr flow_of(std::string_view target) {
  return Expr::symbol("flow(" + std::string(target) + ")");
}

}  // namespace bondgraph
