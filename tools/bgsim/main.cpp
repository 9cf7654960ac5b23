// bgsim: the command-line front end. Thin by design: arguments → library calls → exit code.
//
// Exit codes: 0 success, 1 the model has errors (diagnostics printed), 2 bad command line.

#include <cstdlib>
#include <exception>
#include <iostream>
#include <string>
#include <string_view>
#include <vector>

#include "bondgraph/causality.hpp"
#include "bondgraph/examples.hpp"

namespace {

constexpr std::string_view kUsage = R"(usage: bgsim <command> [arguments]

commands:
  demo [quarter-car | chain N]   build a built-in model, assign causality, print the result
  help                           show this text
  version                        print the version

exit codes: 0 success, 1 model errors or causality conflicts, 2 bad command line
)";

int usage_error(const std::string& message) {
  std::cerr << "bgsim: error: " << message << "\n\n" << kUsage;
  return 2;
}

int report(const bondgraph::BondGraph& graph, std::string_view title) {
  const bondgraph::CausalityResult result = bondgraph::assign_causality(graph);
  std::cout << title << ": " << graph.num_elements() << " elements, " << graph.num_bonds()
            << " bonds\n\n"
            << bondgraph::format_causality(graph, result);
  for (const bondgraph::Diagnostic& d : graph.warnings()) std::cerr << d.to_string() << '\n';
  return result.has_conflicts() ? 1 : 0;
}

int demo(const std::vector<std::string>& args) {
  const std::string which = args.empty() ? "quarter-car" : args[0];
  if (which == "quarter-car") {
    if (args.size() > 1) return usage_error("demo quarter-car takes no further arguments");
    return report(bondgraph::examples::quarter_car(), "quarter car");
  }
  if (which == "chain") {
    if (args.size() != 2) return usage_error("demo chain needs the number of cells");
    std::size_t pos = 0;
    unsigned long cells = 0;
    try {
      cells = std::stoul(args[1], &pos);
    } catch (const std::exception&) {
      pos = 0;
    }
    if (pos != args[1].size() || cells == 0 || cells > 10'000'000UL) {
      return usage_error("demo chain: '" + args[1] + "' is not a cell count from 1 to 10000000");
    }
    return report(bondgraph::examples::mass_spring_damper_chain(cells),
                  "chain of " + args[1] + " mass-spring-damper cells");
  }
  return usage_error("unknown demo '" + which + "'; demos are: quarter-car, chain");
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty()) return usage_error("no command given");
  const std::string& command = args[0];
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  try {
    if (command == "demo") return demo(rest);
    if (command == "help" || command == "--help" || command == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (command == "version" || command == "--version") {
      std::cout << "bgsim " BGSIM_VERSION "\n";
      return 0;
    }
    return usage_error("unknown command '" + command + "'");
  } catch (const bondgraph::Error& e) {
    std::cerr << e.what() << '\n';
    return 1;
  }
}
