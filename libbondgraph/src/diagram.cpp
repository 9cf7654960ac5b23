#include "bondgraph/diagram.hpp"

#include <set>

namespace bondgraph {

namespace {

// A DOT string literal; a newline becomes DOT's centred line break.
std::string quoted(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

}  // namespace

std::string to_dot(const BondGraph& g, const CausalityResult* causality) {
  std::set<BondId> conflicting, forcing;
  if (causality != nullptr) {
    for (const CausalityConflict& c : causality->conflicts)
      conflicting.insert(c.bonds.begin(), c.bonds.end());
    for (const DerivativeStorage& d : causality->derivative_storage)
      forcing.insert(d.chain.begin(), d.chain.end());
  }
  std::string out = "digraph bondgraph {\n";
  out += "  graph [rankdir=LR, nodesep=0.4, ranksep=0.5, fontname=\"Helvetica\"];\n";
  out += "  node [shape=plaintext, fontname=\"Helvetica\", fontsize=14];\n";
  out += "  edge [fontname=\"Helvetica\", fontsize=9, arrowsize=0.9];\n";
  for (ElementId e = 0; e < g.num_elements(); ++e) {
    const Element& el = g.element(e);
    const std::string kind(kind_name(el.kind));
    // Junctions show their symbol, with the name beneath; other elements "KIND:name", as usual.
    const std::string label = is_junction(el.kind) ? kind + "\n" + el.name : kind + ":" + el.name;
    out += "  n" + std::to_string(e) + " [label=" + quoted(label) + ", tooltip=" + quoted(el.name) +
           "];\n";
  }
  for (BondId b = 0; b < g.num_bonds(); ++b) {
    const Bond& bond = g.bond(b);
    std::string head = "lnormal", tail = "none";
    if (causality != nullptr) {
      // The stroke marks the end that receives the effort: opposite the effort setter.
      if (causality->effort_setter[b] == bond.tail) {
        head = "teelnormal";
      } else {
        tail = "tee";
      }
    }
    std::string attributes =
        "dir=both, arrowhead=" + head + ", arrowtail=" + tail + ", label=" + quoted(bond.name);
    if (conflicting.count(b) != 0) {
      attributes += ", color=red, fontcolor=red, penwidth=2";
    } else if (forcing.count(b) != 0) {
      attributes += ", color=darkorange";
    }
    out += "  n" + std::to_string(bond.tail) + " -> n" + std::to_string(bond.head) + " [" +
           attributes + "];\n";
  }
  out += "}\n";
  return out;
}

}  // namespace bondgraph
