#include "common.hpp"

#include <algorithm>
#include <cctype>
#include <cstdlib>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/suggest.hpp"

namespace bgsim {

std::optional<std::string> Arguments::value(const std::string& name) const {
  std::optional<std::string> v;
  for (const auto& [key, text] : values) {
    if (key == name) v = text;  // the last one wins, as with --set
  }
  return v;
}

bool Arguments::flag(const std::string& name) const {
  return std::find(flags.begin(), flags.end(), name) != flags.end();
}

std::optional<double> Arguments::number(const std::string& name) const {
  const auto text = value(name);
  if (!text) return std::nullopt;
  // A number with an optional unit: "100", "100km/h", "100 [km/h]". The unit is read by the model
  // language's own unit grammar, so the command line and .bg files agree on every unit.
  const char* begin = text->c_str();
  char* end = nullptr;
  const double x = std::strtod(begin, &end);
  if (end == begin) throw UsageError{"--" + name + " needs a number, got '" + *text + "'"};
  std::string unit(end);
  unit.erase(std::remove_if(unit.begin(), unit.end(), [](unsigned char c) { return std::isspace(c) != 0; }), unit.end());
  if (unit.empty()) return x;
  if (unit.front() != '[') unit = "[" + unit + "]";
  bondgraph::SourceManager sources;
  try {
    const std::string model = "bondgraph 1\nparam value = " + std::string(begin, static_cast<std::size_t>(end - begin)) + " " + unit + "\n";
    const bondgraph::Model m = bondgraph::parse_model(model, "--" + name, sources);
    return m.graph.parameters().front().value;
  } catch (const bondgraph::Error&) {
    throw UsageError{"--" + name + ": cannot read '" + *text + "' as a number with a unit (like 100km/h or 2.5 [m])"};
  }
}

Arguments parse_arguments(const std::vector<std::string>& args, const std::vector<std::string>& value_options,
                          const std::vector<std::string>& flag_options) {
  Arguments a;
  std::vector<std::string> known;
  for (const auto& v : value_options) known.push_back("--" + v);
  for (const auto& f : flag_options) known.push_back("--" + f);
  known.emplace_back("--set");
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg.size() < 2 || arg[0] != '-' || (arg[1] != '-' && arg != "-o")) {
      a.positional.push_back(arg);
      continue;
    }
    std::string name = arg == "-o" ? "output-file" : arg.substr(2);
    std::optional<std::string> inline_value;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      inline_value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    auto take = [&]() {
      if (inline_value) return *inline_value;
      if (i + 1 == args.size()) throw UsageError{arg + " needs a value"};
      return args[++i];
    };
    if (name == "set") {
      const std::string kv = take();
      const auto eq = kv.find('=');
      if (eq == std::string::npos || eq == 0) throw UsageError{"--set needs NAME=VALUE, got '" + kv + "'"};
      a.parse.overrides.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
    } else if (std::find(value_options.begin(), value_options.end(), name) != value_options.end()) {
      a.values.emplace_back(name, take());
    } else if (std::find(flag_options.begin(), flag_options.end(), name) != flag_options.end() && !inline_value) {
      a.flags.push_back(name);
    } else {
      std::string msg = "unknown option '" + arg + "'";
      if (auto m = bondgraph::closest_match("--" + name, known)) msg += "; did you mean '" + *m + "'?";
      throw UsageError{msg};
    }
  }
  return a;
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    if (comma > start) out.push_back(text.substr(start, comma - start));
    start = comma + 1;
  }
  return out;
}

}  // namespace bgsim
