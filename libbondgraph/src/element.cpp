#include "bondgraph/element.hpp"

#include <array>
#include <utility>

namespace bondgraph {

namespace {
constexpr std::array<std::pair<ElementKind, std::string_view>, 13> kKindNames = {{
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
