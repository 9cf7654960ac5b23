// Uses the installed package as an outside project would: parses a series RLC circuit written in
// the .bg language, checks its causality and derives its state equations. Built twice by run.cmake:
// with find_package(bondgraph CONFIG) and with pkg-config's bondgraph.pc.
#include <bondgraph/causality.hpp>
#include <bondgraph/equations.hpp>
#include <bondgraph/model_simulation.hpp>
#include <bondgraph/parser.hpp>
#include <bondgraph/version.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iostream>

static_assert(BONDGRAPH_VERSION == BONDGRAPH_VERSION_MAJOR * 10000 + BONDGRAPH_VERSION_MINOR * 100 +
                                       BONDGRAPH_VERSION_PATCH);

int main() {
#ifdef EXPECTED_VERSION
  // The header's version is the package's (find_package's bondgraph_VERSION, pkg-config's
  // --modversion).
  if (std::strcmp(BONDGRAPH_VERSION_STRING, EXPECTED_VERSION) != 0) {
    std::cerr << "bondgraph/version.hpp says " << BONDGRAPH_VERSION_STRING << ", the package "
              << EXPECTED_VERSION << "\n";
    return 1;
  }
#endif
  std::cout << "libbondgraph " << BONDGRAPH_VERSION_STRING << "\n";
  const char* text =
      "bondgraph 1\n"
      "Se V = u\n"
      "1 loop\n"
      "R R = 2 [Ohm]\n"
      "I L = 1 [H]\n"
      "C C = 0.25 [F]\n"
      "bond V -> loop -> R\n"
      "bond loop -> L\n"
      "bond loop -> C\n";
  bondgraph::SourceManager sources;
  try {
    const bondgraph::Model model = bondgraph::parse_model(text, "rlc.bg", sources);
    const bondgraph::CausalityResult result = bondgraph::assign_causality(model.graph);
    std::cout << bondgraph::format_causality(model.graph, result);
    const bondgraph::EquationSystem eq = bondgraph::derive_equations(model.graph, result);
    // ẋ = A x + B u with A = [[-R/L, -1/C], [1/L, 0]] = [[-2, -4], [1, 0]].
    const auto& a = eq.linear().A;
    const bool ok = result.classification == bondgraph::CausalityClass::kIntegral &&
                    result.num_states() == 2 && a(0, 0) == -2.0 && a(0, 1) == -4.0 &&
                    a(1, 0) == 1.0 && a(1, 1) == 0.0;
    if (!ok) return 1;
    // The one-call path: the same circuit on a 1 V source, its current output, simulated as
    // the file says (exactly: linear, a constant input). From rest, the current is
    // e^(-t) sin(√3 t) / √3.
    const bondgraph::Model driven = bondgraph::parse_model(
        std::string(text) + "input u = 1 [V]\noutput current = flow(L)\n"
                            "simulate t_end = 2 [s], dt = 0.5 [s]\n",
        "rlc_driven.bg", sources);
    const bondgraph::SimulationResult run = bondgraph::simulate_model(driven);
    const std::vector<double>& current = run.column("current");
    double worst = 0.0;
    for (std::size_t k = 0; k < run.time.size(); ++k) {
      const double t = run.time[k];
      worst = std::max(worst, std::abs(current[k] - std::exp(-t) * std::sin(std::sqrt(3.0) * t) /
                                                        std::sqrt(3.0)));
    }
    std::cout << "current at t = 2 s: " << current.back() << " A (error " << worst << ")\n";
    return run.ok && run.time.size() == 5 && worst < 1e-12 ? 0 : 1;
  } catch (const bondgraph::ModelError& e) {
    std::cerr << sources.render(e.diagnostics());
    return 1;
  }
}
