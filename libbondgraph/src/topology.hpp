#pragma once
// The Boost.Graph view of a bond graph. Private to the library: public headers stay free of Boost.

#include <boost/graph/adjacency_list.hpp>

#include "bondgraph/bond_graph.hpp"

namespace bondgraph::detail {

// Undirected, because connectivity questions (parts, incidence) ignore power direction; the
// direction lives in Bond::tail/head. Vertex i is element i; each edge carries its BondId.
using UndirectedGraph = boost::adjacency_list<boost::vecS, boost::vecS, boost::undirectedS,
                                              boost::no_property, BondId, boost::no_property,
                                              boost::vecS>;

struct Topology {
  explicit Topology(std::size_t num_elements) : graph(num_elements) {}
  UndirectedGraph graph;
};

}  // namespace bondgraph::detail
