#pragma once
/// @file
/// Built-in example models, for demonstrations and benchmarks.

#include <cstddef>

#include "bondgraph/bond_graph.hpp"

namespace bondgraph::examples {

/// Quarter car: road velocity (Sf) → tyre spring (C) → unsprung mass (I) → suspension spring (C)
/// in parallel with a damper (R) → sprung mass (I). Parameters of a passenger car corner:
/// ms = 250 kg, mu = 35 kg, ks = 16 kN/m, cs = 1 kN s/m, kt = 160 kN/m.
[[nodiscard]] BondGraph quarter_car();

/// A chain of `cells` masses, each tied to the next by a spring and a damper in parallel, the
/// first driven by a force source: 4·cells + 1 elements... ~5·cells bonds. For benchmarks.
[[nodiscard]] BondGraph mass_spring_damper_chain(std::size_t cells);

/// The same chain with a hardening spring e = k q + k3 q³ and a quadratic damper
/// e = c f + c2 f |f| in every cell: m = 1 kg, k = 10 kN/m, k3 = 10¹⁰ N/m³ (the cubic term equals
/// the linear one at 1 mm), c = 10 N s/m, c2 = 100 N s²/m². A nonlinear model of any size.
[[nodiscard]] BondGraph nonlinear_chain(std::size_t cells);

}  // namespace bondgraph::examples
