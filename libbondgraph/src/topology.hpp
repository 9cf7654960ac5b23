#pragma once
// The Boost.Graph view of a bond graph. Private to the library: public headers stay free of Boost.

#include <cstdint>
#include <utility>
#include <vector>

#include <boost/graph/compressed_sparse_row_graph.hpp>

#include "bondgraph/bond_graph.hpp"

namespace bondgraph::detail {

// Compressed sparse row, bidirectional: vertex i is element i, and bond b is an edge from its
// tail to its head (the power direction) carrying b. Out- and in-edges together are an element's
// bonds, for connectivity questions that ignore the direction. 32-bit indices: about 25 bytes
// per bond, where an adjacency list with its per-vertex vectors takes over 100.
using BondDigraph =
    boost::compressed_sparse_row_graph<boost::bidirectionalS, boost::no_property, BondId,
                                       boost::no_property, std::uint32_t, std::uint32_t>;

struct Topology {
  explicit Topology(const BondGraph& g) : graph(make(g)) {}
  BondDigraph graph;

 private:
  static BondDigraph make(const BondGraph& g) {
    std::vector<std::pair<std::uint32_t, std::uint32_t>> ends;
    std::vector<BondId> ids;
    ends.reserve(g.num_bonds());
    ids.reserve(g.num_bonds());
    for (BondId b = 0; b < g.num_bonds(); ++b) {
      ends.emplace_back(g.bond(b).tail, g.bond(b).head);
      ids.push_back(b);
    }
    return {boost::edges_are_unsorted_multi_pass, ends.begin(), ends.end(), ids.begin(),
            static_cast<std::uint32_t>(g.num_elements())};
  }
};

}  // namespace bondgraph::detail
