// bgsim beam: a truck spec (JSON) to its modal bond graph (.bg).

#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/truck.hpp"
#include "common.hpp"

namespace bgsim {

int beam_command(const std::vector<std::string>& args) {
  const Arguments a = parse_command_line("beam", args);
  if (a.positional.size() != 1) throw UsageError{"beam: expected exactly one SPEC.json"};
  const bondgraph::TruckSpec spec = bondgraph::load_truck_spec(a.positional[0]);
  const std::string text = bondgraph::generate_truck_model(spec);
  if (!a.flag("quiet")) {
    const bondgraph::FreeFreeBeam beam = bondgraph::truck_beam(spec);
    std::fprintf(stderr, "%s: %zu flexible modes (%s), eta = %g s\n", spec.name.c_str(),
                 beam.modes().size(), bondgraph::to_string(spec.beam.theory), spec.damping.eta);
    for (const auto& m : beam.modes()) {
      std::fprintf(stderr, "  mode %d: %.4f Hz, zeta %.6g\n", m.index, m.frequency_hz(),
                   spec.damping.eta * m.omega / 2.0);
    }
  }
  const auto file = a.value("output-file");
  if (a.flag("check")) {
    if (!file) throw UsageError{"beam --check needs -o MODEL.bg, the file to compare with"};
    std::ifstream in(*file, std::ios::binary);
    std::stringstream existing;
    existing << in.rdbuf();
    if (!in || existing.str() != text) {
      std::cerr << "bgsim: error: '" << *file << "' is stale: it is not what '" << a.positional[0]
                << "' generates; regenerate with: bgsim beam " << a.positional[0] << " -o " << *file
                << "\n";
      return 1;
    }
    return 0;
  }
  return emit(text, file);
}

}  // namespace bgsim
