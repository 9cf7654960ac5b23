// libFuzzer target: bytes as a truck spec (JSON) through the beam generator (bgsim beam). A spec
// may be refused (bondgraph::Error); one that is accepted must generate, deterministically, a
// model that parses and has no causality conflict: anything else is a generator bug and traps.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "bondgraph/causality.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/truck.hpp"
#include "fuzz_support.hpp"

namespace {

// The generated model has a TF per mode and attachment point: beyond this many, parsing it under
// ASan takes longer than the few milliseconds an input may cost. Larger specs are generated (the
// generator's own cost is linear) but not parsed. [TF bonds]
constexpr std::size_t kMaxModalBonds = 120;
// The road's own bound on its harmonics (libbondgraph/src/road.cpp). Up to it, a road of many
// harmonics is built in full when the model is parsed, seconds under ASan; above it the model is
// refused at once, which costs nothing and is a bug to find if the spec let it through.
constexpr int kRoadHarmonics = 1'000'000;
// A Rayleigh beam's Rayleigh-Ritz problem costs (its basis + 2)³ quadrature products, 0.2 µs each
// under ASan, and is solved up to four times an input (two normalisations, and the generator run
// twice): the target keeps at most this many extra shapes (the spec's default is 12) and
// generates no larger basis. [Euler-Bernoulli shapes]
constexpr int kMaxExtraRitzShapes = 2;
constexpr int kMaxRitzBasis = 8;

// The spec with the target's Rayleigh-Ritz budget applied: its extra shapes lowered to the
// budget (the spec written again), or nothing when its basis is over it even so. Specs that are
// not Rayleigh, or do not parse, are the library's to judge and pass as they are.
std::optional<std::string> within_budget(std::string_view json) {
  using Json = nlohmann::json;
  Json spec = Json::parse(json, nullptr, /*allow_exceptions=*/false);
  if (!spec.is_object()) return std::string(json);
  const auto beam = spec.find("beam");
  if (beam == spec.end() || !beam->is_object()) return std::string(json);
  const auto theory = beam->find("theory");
  if (theory == beam->end() || *theory != "rayleigh") return std::string(json);
  const auto integer = [&](const char* key, int fallback) {
    const auto v = beam->find(key);
    return v != beam->end() && v->is_number_integer() ? v->get<long long>() : fallback;
  };
  const auto given = beam->find("extra_ritz_shapes");
  if (given != beam->end() && !given->is_number_integer()) return std::string(json);  // refused
  const long long extra =
      std::min<long long>(integer("extra_ritz_shapes", 12), kMaxExtraRitzShapes);
  if (integer("modes", 3) + std::max(0LL, extra) > kMaxRitzBasis) return std::nullopt;
  if (given != beam->end() && given->get<long long>() <= extra) return std::string(json);
  (*beam)["extra_ritz_shapes"] = extra;
  return spec.dump();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using bondgraph::fuzz::bug;
  const std::optional<std::string> json =
      within_budget(std::string_view(reinterpret_cast<const char*>(data), size));
  if (!json) {
    bondgraph::fuzz::refused("a Rayleigh-Ritz basis over the target's budget");
    return 0;
  }
  bondgraph::TruckSpec spec;
  std::string text;
  try {
    spec = bondgraph::parse_truck_spec(*json, "fuzz.json");
    text = bondgraph::generate_truck_model(spec);
  } catch (const bondgraph::Error& e) {
    bondgraph::fuzz::refused(e.what());  // a refusal with a message: fine
    return 0;
  }
  if (bondgraph::generate_truck_model(spec) != text) bug("the generator is not deterministic");
  const std::size_t points = spec.suspensions.size() + spec.loads.size() + spec.outputs.size();
  const int harmonics = bondgraph::road_harmonics(spec.road.iso);
  if ((static_cast<std::size_t>(spec.modes) + 2) * points > kMaxModalBonds ||
      (harmonics > bondgraph::fuzz::kMaxHarmonics && harmonics <= kRoadHarmonics)) {
    bondgraph::fuzz::refused("over the target's budget: generated, not parsed");
    return 0;
  }
  // The generated model is parsed with the library's own limits: a spec this small must fit.
  bondgraph::SourceManager sources;
  try {
    const bondgraph::Model model = bondgraph::parse_model(text, "generated.bg", sources);
    const bondgraph::CausalityResult causality = bondgraph::assign_causality(model.graph);
    if (causality.has_conflicts()) {
      bug("an accepted spec generated a model with a causality conflict",
          sources.render(causality.diagnostics(model.graph)));
    }
  } catch (const bondgraph::ModelError& e) {
    bug("an accepted spec generated a model that does not parse", sources.render(e.diagnostics()));
  }
  return 0;
}
