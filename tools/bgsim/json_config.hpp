#pragma once
// Reading the JSON configuration files of bgsim (study, sweep): the file, and its keys checked.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace bgsim {

/// The file's text parsed as JSON; bondgraph::Error "cannot open" or "<file>: error: invalid JSON".
nlohmann::json read_json_file(const std::filesystem::path& path);

/// The whole file as text; bondgraph::Error "<where>: cannot open '<path>'".
std::string read_text_file(const std::filesystem::path& path, const std::string& where);

/// Throws bondgraph::Error unless `j` is an object whose keys are all in `keys`; an unknown key
/// is named with the closest known one, or with the list of keys when none is close.
void check_keys(const nlohmann::json& j, const std::string& where,
                const std::vector<std::string>& keys);

}  // namespace bgsim
