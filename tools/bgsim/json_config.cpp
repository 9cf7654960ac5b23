#include "json_config.hpp"

#include <algorithm>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/suggest.hpp"

namespace bgsim {

namespace {
using bondgraph::Error;
using Json = nlohmann::json;
}  // namespace

std::string read_text_file(const std::filesystem::path& path, const std::string& where) {
  try {
    return bondgraph::read_input_file(path, bondgraph::ParseLimits{}.max_file_bytes, "file");
  } catch (const bondgraph::ModelError& e) {
    throw Error(where + ": " + e.diagnostics().front().message);
  }
}

Json read_json_file(const std::filesystem::path& path) {
  const std::string text = read_text_file(path, "error");
  if (std::string deep = bondgraph::json_depth_error(text, path.string()); !deep.empty())
    throw Error(deep);
  try {
    return Json::parse(text);
  } catch (const Json::parse_error& e) {
    throw Error(bondgraph::json_error(text, path.string(), e.what(), e.byte));
  } catch (const Json::exception& e) {  // a number out of range
    throw Error(bondgraph::json_error(text, path.string(), e.what(), 0));
  }
}

void check_keys(const Json& j, const std::string& where, const std::vector<std::string>& keys) {
  if (!j.is_object()) throw Error(where + ": expected an object, got " + j.dump());
  for (const auto& item : j.items()) {
    if (std::find(keys.begin(), keys.end(), item.key()) != keys.end()) continue;
    std::string msg = where + ": unknown key '" + item.key() + "'";
    if (auto m = bondgraph::closest_match(item.key(), keys)) {
      msg += "; did you mean '" + *m + "'?";
    } else {
      std::string all;
      for (const std::string& k : keys) {
        if (!all.empty()) all += ", ";
        all += k;
      }
      msg += " (keys: " + all + ")";
    }
    throw Error(msg);
  }
}

}  // namespace bgsim
