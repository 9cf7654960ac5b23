// libFuzzer target: any bytes through the canonical printer. Nothing may crash or hang; a file
// that formats must format to itself again (idempotence), and the printer's own check that it
// kept every token must never fire (that would be a printer bug, not a bad input).
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "bondgraph/format.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  bondgraph::SourceManager sources;
  std::string canonical;
  try {
    canonical = bondgraph::format_model(text, "fuzz.bg", sources);
  } catch (const bondgraph::ModelError& e) {
    (void)sources.render(e.diagnostics());
    return 0;
  } catch (const bondgraph::Error&) {
    std::abort();  // "the canonical form would change the tokens"
  }
  bondgraph::SourceManager again;
  if (bondgraph::format_model(canonical, "fuzz.bg", again) != canonical) std::abort();
  return 0;
}
