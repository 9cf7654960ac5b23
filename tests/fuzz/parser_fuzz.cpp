// libFuzzer target: any bytes through the parser, causality and derivation. Nothing may crash,
// hang or grow without bound; errors are fine. Built with clang in the asan preset and run by
// ctest for a bounded time on the project's own models as seeds (tools/fuzz.sh for longer).
#include <cstddef>
#include <cstdint>
#include <string>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"
#include "fuzz_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  bondgraph::SourceManager sources;
  try {
    const bondgraph::Model model = bondgraph::parse_model(
        text, bondgraph::fuzz::kModelFile, sources, bondgraph::fuzz::parse_options());
    (void)sources.render(model.warnings);
    const bondgraph::CausalityResult causality = bondgraph::assign_causality(model.graph);
    (void)sources.render(causality.diagnostics(model.graph));
    if (!causality.has_conflicts()) {
      (void)bondgraph::derive_equations(model.graph, causality,
                                        bondgraph::fuzz::derivation_options(model));
    }
  } catch (const bondgraph::ModelError& e) {
    bondgraph::fuzz::refused(sources.render(e.diagnostics()));
  } catch (const bondgraph::Error& e) {
    // A clear refusal (unsupported construct, evaluation error) is a valid outcome.
    bondgraph::fuzz::refused(e.what());
  }
  return 0;
}
