#pragma once
// Helpers shared by the test files.

#include <doctest/doctest.h>

#include <string>
#include <vector>

namespace doctest {
// Lists of messages print one per line when a check fails.
template <>
struct StringMaker<std::vector<std::string>> {
  static String convert(const std::vector<std::string>& v) {
    std::string out = "{";
    for (const std::string& s : v) out += "\n  \"" + s + "\"";
    out += v.empty() ? "}" : "\n}";
    return out.c_str();
  }
};
}  // namespace doctest
