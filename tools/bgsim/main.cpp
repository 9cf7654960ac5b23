// bgsim: the command-line front end. Thin by design: arguments → library calls → exit code.
//
// Exit codes: 0 success, 1 the model has errors (diagnostics printed), 2 bad command line,
// 4 an output file could not be written.

#include <cstdio>
#include <cstdlib>
#include <unistd.h>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bondgraph/causality.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/examples.hpp"
#include "bondgraph/export.hpp"

namespace {

constexpr std::string_view kUsage = R"(usage: bgsim <command> [arguments]

commands:
  demo [quarter-car | chain N] [--format F] [-o FILE]
        build a built-in model, assign causality and derive its state equations;
        F is one of: text (default: causality table and equations), json, latex, c, octave.
        With -o the result is written to FILE (for c: FILE.c and FILE.h), atomically.
  help                           show this text
  version                        print the version

exit codes: 0 success, 1 model errors or causality conflicts, 2 bad command line,
            4 an output file could not be written
)";

struct UsageError {
  std::string message;
};

// Writes `text` to `path` through a temporary file in the same folder and a rename, so that a
// failure never leaves a half-written file where a good one was expected.
bool write_atomically(const std::filesystem::path& path, const std::string& text) {
  const std::filesystem::path tmp = path.string() + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
    out.flush();
    if (!out) {
      std::error_code ignored;
      std::filesystem::remove(tmp, ignored);
      return false;
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) std::filesystem::remove(tmp, ec);
  return !ec;
}

int emit(const std::string& text, const std::optional<std::string>& file) {
  if (!file) {
    std::cout << text;
    return 0;
  }
  if (!write_atomically(*file, text)) {
    std::cerr << "bgsim: error: cannot write '" << *file << "'\n";
    return 4;
  }
  return 0;
}

std::string text_report(const bondgraph::BondGraph& graph, const bondgraph::CausalityResult& causality,
                        const std::optional<bondgraph::EquationSystem>& system) {
  std::string out = bondgraph::format_causality(graph, causality);
  if (!system) return out;
  out += "\nstate equations:\n";
  const auto& s = *system;
  for (std::size_t i = 0; i < s.states().size(); ++i) {
    const bondgraph::Expr& f = s.has_explicit_form() ? s.explicit_state_equations()[i] : s.state_derivatives()[i];
    out += "  d" + s.states()[i].name + "/dt = " + f.to_string() + "\n";
  }
  for (const auto& e : s.eliminated_storage()) out += "  note: " + e.message + "\n";
  for (const auto& l : s.solved_loops()) out += "  note: " + l.message + "\n";
  return out;
}

int demo(const std::vector<std::string>& args) {
  std::vector<std::string> positional;
  std::string format = "text";
  std::optional<std::string> file;
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--format" || args[i] == "-o") {
      if (i + 1 == args.size()) throw UsageError{args[i] + " needs a value"};
      if (args[i] == "-o") {
        file = args[i + 1];
      } else {
        format = args[i + 1];
      }
      ++i;
    } else if (args[i].rfind("--format=", 0) == 0) {
      format = args[i].substr(9);
    } else if (!args[i].empty() && args[i][0] == '-') {
      throw UsageError{"unknown option '" + args[i] + "'"};
    } else {
      positional.push_back(args[i]);
    }
  }
  if (format != "text" && format != "json" && format != "latex" && format != "c" && format != "octave") {
    throw UsageError{"unknown format '" + format + "'; formats are: text, json, latex, c, octave"};
  }
  const std::string which = positional.empty() ? "quarter-car" : positional[0];
  std::optional<bondgraph::BondGraph> graph;
  std::string title;
  if (which == "quarter-car") {
    if (positional.size() > 1) throw UsageError{"demo quarter-car takes no further arguments"};
    graph = bondgraph::examples::quarter_car();
    title = "quarter car";
  } else if (which == "chain") {
    if (positional.size() != 2) throw UsageError{"demo chain needs the number of cells"};
    std::size_t pos = 0;
    unsigned long cells = 0;
    try {
      cells = std::stoul(positional[1], &pos);
    } catch (const std::exception&) {
      pos = 0;
    }
    if (pos != positional[1].size() || cells == 0 || cells > 10'000'000UL) {
      throw UsageError{"demo chain: '" + positional[1] + "' is not a cell count from 1 to 10000000"};
    }
    graph = bondgraph::examples::mass_spring_damper_chain(cells);
    title = "chain of " + positional[1] + " mass-spring-damper cells";
  } else {
    throw UsageError{"unknown demo '" + which + "'; demos are: quarter-car, chain"};
  }

  for (const bondgraph::Diagnostic& d : graph->warnings()) std::cerr << d.to_string() << '\n';
  const bondgraph::CausalityResult causality = bondgraph::assign_causality(*graph);
  if (causality.has_conflicts()) {
    for (const bondgraph::Diagnostic& d : causality.diagnostics(*graph)) std::cerr << d.to_string() << '\n';
    if (format == "text") std::cout << bondgraph::format_causality(*graph, causality);
    return 1;
  }
  const bondgraph::EquationSystem system = bondgraph::derive_equations(*graph, causality);
  if (format == "text") {
    const std::string header = title + ": " + std::to_string(graph->num_elements()) + " elements, " +
                               std::to_string(graph->num_bonds()) + " bonds\n\n";
    return emit(header + text_report(*graph, causality, system), file);
  }
  if (format == "json") return emit(bondgraph::export_json(system), file);
  if (format == "latex") return emit(bondgraph::export_latex(system), file);
  if (format == "octave") return emit(bondgraph::export_octave(system, file ? std::filesystem::path(*file).stem().string() : "model_rhs"), file);
  // C: a header and a source file.
  const std::string stem = file ? std::filesystem::path(*file).stem().string() : "model";
  const bondgraph::CExport c = bondgraph::export_c(system, stem);
  if (!file) {
    std::cout << c.header << '\n' << c.source;
    return 0;
  }
  const std::filesystem::path base = std::filesystem::path(*file).replace_extension();
  const int rc = emit(c.header, base.string() + ".h");
  return rc != 0 ? rc : emit(c.source, base.string() + ".c");
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  try {
    if (args.empty()) throw UsageError{"no command given"};
    const std::string& command = args[0];
    const std::vector<std::string> rest(args.begin() + 1, args.end());
    if (command == "demo") return demo(rest);
    if (command == "help" || command == "--help" || command == "-h") {
      std::cout << kUsage;
      return 0;
    }
    if (command == "version" || command == "--version") {
      std::cout << "bgsim " BGSIM_VERSION "\n";
      return 0;
    }
    throw UsageError{"unknown command '" + command + "'"};
  } catch (const UsageError& e) {
    std::cerr << "bgsim: error: " << e.message << "\n\n" << kUsage;
    return 2;
  } catch (const bondgraph::Error& e) {
    std::cerr << e.what() << '\n';
    return 1;
  }
}
