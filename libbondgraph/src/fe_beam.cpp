#include "bondgraph/fe_beam.hpp"

#include "bondgraph/diagnostic.hpp"

namespace bondgraph {

std::vector<std::vector<Expr>> beam_element_stiffness(const Expr& EI, const Expr& length) {
  const Expr& l = length;
  const Expr k = EI / pow(l, Expr(3.0));
  const Expr l2 = pow(l, Expr(2.0));
  return {{12.0 * k, 6.0 * l * k, -12.0 * k, 6.0 * l * k},
          {6.0 * l * k, 4.0 * l2 * k, -6.0 * l * k, 2.0 * l2 * k},
          {-12.0 * k, -6.0 * l * k, 12.0 * k, -6.0 * l * k},
          {6.0 * l * k, 2.0 * l2 * k, -6.0 * l * k, 4.0 * l2 * k}};
}

std::vector<std::vector<Expr>> beam_element_mass(const Expr& mass_per_length, const Expr& length,
                                                 BeamMassMatrix kind) {
  const Expr& l = length;
  const Expr l2 = pow(l, Expr(2.0));
  if (kind == BeamMassMatrix::kLumped) {
    // HRZ: the consistent diagonal (156, 4l², 156, 4l²)·m'l/420 scaled so that the translational
    // entries sum to the element's mass m'l: m'l/2 and m'l·l²/78.
    const Expr m = mass_per_length * l;
    const Expr zero(0.0);
    return {{0.5 * m, zero, zero, zero},
            {zero, m * l2 / 78.0, zero, zero},
            {zero, zero, 0.5 * m, zero},
            {zero, zero, zero, m * l2 / 78.0}};
  }
  const Expr m = mass_per_length * l / 420.0;
  return {{156.0 * m, 22.0 * l * m, 54.0 * m, -13.0 * l * m},
          {22.0 * l * m, 4.0 * l2 * m, 13.0 * l * m, -3.0 * l2 * m},
          {54.0 * m, 13.0 * l * m, 156.0 * m, -22.0 * l * m},
          {-13.0 * l * m, -3.0 * l2 * m, -22.0 * l * m, 4.0 * l2 * m}};
}

std::vector<std::string> fe_beam_node_junctions(const FeBeamOptions& options, int node) {
  return {options.prefix + "_w" + std::to_string(node),
          options.prefix + "_th" + std::to_string(node)};
}

void add_fe_beam(BondGraphBuilder& builder, const FeBeamOptions& options) {
  const int n = options.elements;
  if (n < 1) throw Error("add_fe_beam: a beam needs at least one element, got " + std::to_string(n));
  const bool element_fields = options.assembly == BeamMassAssembly::kElementFields;
  const Expr l = options.length / static_cast<double>(n);
  const std::vector<std::string> ports{"w1", "th1", "w2", "th2"};
  const auto stiffness = beam_element_stiffness(options.EI, l);
  const auto mass = beam_element_mass(options.mass_per_length, l, options.mass);
  const std::string& p = options.prefix;
  for (int i = 0; i <= n; ++i) {
    for (const std::string& j : fe_beam_node_junctions(options, i))
      builder.add_junction(j, ElementKind::kOne);
  }
  for (int e = 1; e <= n; ++e) {
    const std::string k = p + "_K" + std::to_string(e);
    const std::string m = p + "_M" + std::to_string(e);  // element fields only
    builder.add_field(k, ElementKind::kCField,
                      FieldLaw::linear(FieldLaw::Form::kStiffness, stiffness, ports));
    const auto left = fe_beam_node_junctions(options, e - 1);
    const auto right = fe_beam_node_junctions(options, e);
    const std::vector<std::string> node_of_port{left[0], left[1], right[0], right[1]};
    if (element_fields) {
      builder.add_field(m, ElementKind::kIField,
                        FieldLaw::linear(FieldLaw::Form::kMass, mass, ports));
      for (std::size_t i = 0; i < 4; ++i) builder.add_bond(node_of_port[i], Endpoint{m, ports[i]});
    }
    for (std::size_t i = 0; i < 4; ++i) builder.add_bond(node_of_port[i], Endpoint{k, ports[i]});
  }
  if (!element_fields) {
    // The assembled mass: element e adds its matrix on degrees of freedom 2(e − 1) .. 2e + 1.
    const auto dofs = static_cast<std::size_t>(2 * (n + 1));
    std::vector<std::vector<std::vector<Expr>>> parts(dofs, std::vector<std::vector<Expr>>(dofs));
    for (int e = 1; e <= n; ++e) {
      const auto first = static_cast<std::size_t>(2 * (e - 1));
      for (std::size_t i = 0; i < 4; ++i)
        for (std::size_t j = 0; j < 4; ++j) parts[first + i][first + j].push_back(mass[i][j]);
    }
    std::vector<std::vector<Expr>> global(dofs, std::vector<Expr>(dofs));
    std::vector<std::string> names;
    for (std::size_t i = 0; i < dofs; ++i) {
      for (std::size_t j = 0; j < dofs; ++j) global[i][j] = sum(std::move(parts[i][j]));
      const auto node = static_cast<int>(i / 2);
      names.push_back(fe_beam_node_junctions(options, node)[i % 2].substr(p.size() + 1));
    }
    const std::string m = p + "_M";
    builder.add_field(m, ElementKind::kIField,
                      FieldLaw::linear(FieldLaw::Form::kMass, std::move(global), names));
    for (std::size_t i = 0; i < dofs; ++i) {
      builder.add_bond(fe_beam_node_junctions(options, static_cast<int>(i / 2))[i % 2],
                       Endpoint{m, names[i]});
    }
  }
  auto hold = [&](const std::string& junction) {
    const std::string name = p + "_fix_" + junction.substr(p.size() + 1);
    builder.add_element(name, ElementKind::kSf, Expr(0.0));
    builder.add_bond(name, junction);
  };
  switch (options.support) {
    case BeamSupport::kFree: break;
    case BeamSupport::kSimplySupported:
      hold(fe_beam_node_junctions(options, 0)[0]);
      hold(fe_beam_node_junctions(options, n)[0]);
      break;
    case BeamSupport::kCantilever:
      for (const std::string& j : fe_beam_node_junctions(options, 0)) hold(j);
      break;
  }
}

}  // namespace bondgraph
