// libFuzzer target: any bytes through the parser, causality and derivation. Nothing may crash,
// hang or grow without bound; errors are fine. Built with clang in the asan preset and run by
// ctest for a bounded time on the project's own models as seeds.
#include <cstddef>
#include <cstdint>
#include <string>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  bondgraph::SourceManager sources;
  // Budgets small enough that no input expands for long: the real limits are tested on their
  // own (tests/parser/fail/loop_budget.bg, the instance budget's doctest).
  bondgraph::ParseOptions parse;
  parse.limits.max_statements = 20'000;
  parse.limits.max_instances = 1'000;
  try {
    const bondgraph::Model model = bondgraph::parse_model(text, "fuzz.bg", sources, parse);
    (void)sources.render(model.warnings);
    const bondgraph::CausalityResult causality = bondgraph::assign_causality(model.graph);
    (void)sources.render(causality.diagnostics(model.graph));
    if (!causality.has_conflicts()) {
      bondgraph::DerivationOptions options;
      options.outputs = model.outputs;
      (void)bondgraph::derive_equations(model.graph, causality, options);
    }
  } catch (const bondgraph::ModelError& e) {
    (void)sources.render(e.diagnostics());
  } catch (const bondgraph::Error&) {
    // A clear refusal (unsupported construct, evaluation error) is a valid outcome.
  }
  return 0;
}
