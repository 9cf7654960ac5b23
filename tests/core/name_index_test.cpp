// The name index (bondgraph/name_index.hpp) that the graph and the checker look names up with:
// ids found by name as they were added, the first id of a name kept, collisions of whole hashes
// told apart by the names, and the table growing without losing any.

#include "bondgraph/name_index.hpp"

#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "bondgraph/bond_graph.hpp"

using namespace bondgraph;

TEST_CASE("NameIndex: every name found as added while the table grows, the first id of a name kept") {
  std::vector<std::string> names;
  name_index::NameIndex index;
  auto name_of = [&names](std::uint32_t k) -> std::string_view { return names[k]; };
  constexpr std::uint32_t kCount = 100'000;
  for (std::uint32_t k = 0; k < kCount; ++k) {
    names.push_back("n" + std::to_string(k));
    CHECK(index.insert(k, name_of) == k);
  }
  CHECK(index.size() == kCount);
  std::size_t wrong = 0;
  for (std::uint32_t k = 0; k < kCount; ++k) wrong += index.find(names[k], name_of) != k;
  CHECK(wrong == 0);
  CHECK(index.find("n100000", name_of) == name_index::kNone);
  CHECK(index.find("", name_of) == name_index::kNone);
  CHECK(index.find("n", name_of) == name_index::kNone);

  // A name given again: the id that has it, and nothing added.
  names.push_back("n77");
  CHECK(index.insert(kCount, name_of) == 77);
  CHECK(index.size() == kCount);
  CHECK(index.find("n77", name_of) == 77);

  // Reserving room for more moves nothing.
  index.reserve(4 * kCount, name_of);
  wrong = 0;
  for (std::uint32_t k = 0; k < kCount; ++k) wrong += index.find(names[k], name_of) != k;
  CHECK(wrong == 0);
}

TEST_CASE("name_index: names of the same hash are told apart by the names themselves") {
  // Every name placed under one hash: the probes run through all of them, and only the name
  // comparison separates them.
  const std::vector<std::string> names = {"alpha", "beta", "gamma", "delta", "alpha"};
  auto name_of = [&names](std::uint32_t k) -> std::string_view { return names[k]; };
  std::vector<std::uint64_t> slots(name_index::slot_count(names.size()), name_index::kEmptySlot);
  REQUIRE(slots.size() == 16);
  constexpr std::size_t kHash = 0x12345678'0000000fULL;  // the last slot first: the probe wraps
  CHECK(name_index::insert(slots, 0, kHash, name_of) == 0);
  CHECK(name_index::insert(slots, 1, kHash, name_of) == 1);
  CHECK(name_index::insert(slots, 2, kHash, name_of) == 2);
  CHECK(name_index::insert(slots, 3, kHash, name_of) == 3);
  CHECK(name_index::insert(slots, 4, kHash, name_of) == 0);  // "alpha" again
  for (std::uint32_t k = 0; k < 4; ++k) CHECK(name_index::find(slots, names[k], kHash, name_of) == k);
  CHECK(name_index::find(slots, "epsilon", kHash, name_of) == name_index::kNone);
  // The same low bits and another tag: compared by tag, never by name.
  std::size_t compared = 0;
  auto counting = [&](std::uint32_t k) -> std::string_view {
    ++compared;
    return names[k];
  };
  CHECK(name_index::find(slots, "alpha", kHash ^ (std::size_t{1} << 40), counting) ==
        name_index::kNone);
  CHECK(compared == 0);
}

TEST_CASE("BondGraph::parameter_value finds each of many parameters by name") {
  BondGraphBuilder b;
  for (int k = 0; k < 5000; ++k) b.add_parameter("p" + std::to_string(k), 0.5 * k);
  b.add_storage_or_r("m", ElementKind::kI, ConstitutiveLaw::linear(Expr::symbol("p3")));
  b.add_element("F", ElementKind::kSe, Expr(1.0));
  b.add_bond("F", "m");
  const BondGraph g = std::move(b).build();
  CHECK(g.parameters().size() == 5000);
  CHECK(g.element(*g.find_element("m")).law.expression.evaluate([&](const std::string& n) {
    return *g.parameter_value(n);
  }) == 1.5);
  std::size_t wrong = 0;
  for (int k = 0; k < 5000; ++k)
    wrong += g.parameter_value("p" + std::to_string(k)) != std::optional<double>(0.5 * k);
  CHECK(wrong == 0);
  CHECK_FALSE(g.parameter_value("p5000").has_value());
  CHECK_FALSE(g.parameter_value("m").has_value());
}
