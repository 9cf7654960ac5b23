#pragma once
/// @file
/// The bond graph as a Graphviz diagram.

#include <string>

#include "bondgraph/bond_graph.hpp"
#include "bondgraph/causality.hpp"

namespace bondgraph {

/// A Graphviz `digraph`: elements and junctions as nodes, each bond an edge with a half-arrow
/// at its head (the power direction) and, when `causality` is given, the causal stroke at the
/// end that receives the effort; bonds in a conflict are red, bonds that force derivative
/// causality orange. Lay it out with `dot` (bgsim draw does).
[[nodiscard]] std::string to_dot(const BondGraph& graph,
                                 const CausalityResult* causality = nullptr);

}  // namespace bondgraph
