// libFuzzer target: bytes as a truck spec (JSON) through the beam generator (bgsim beam). A spec
// may be refused (bondgraph::Error); one that is accepted must generate, deterministically, a
// model that parses and has no causality conflict: anything else is a generator bug and traps.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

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

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using bondgraph::fuzz::bug;
  const std::string_view json(reinterpret_cast<const char*>(data), size);
  bondgraph::TruckSpec spec;
  std::string text;
  try {
    spec = bondgraph::parse_truck_spec(json, "fuzz.json");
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
