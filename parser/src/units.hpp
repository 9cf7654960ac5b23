#pragma once
// Units a model may write in brackets, with their scale to SI. A unit expression multiplies and
// divides these ([N*s/m], [km/h], [m/s^2]); its value is the product of the scales.

#include <cmath>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace bondgraph::units {

struct Unit {
  double scale;  // value in SI of one of this unit
};

inline const std::vector<std::pair<std::string, double>>& table() {
  static const std::vector<std::pair<std::string, double>> t = {
      // length, mass, time
      {"m", 1.0}, {"mm", 1e-3}, {"cm", 1e-2}, {"km", 1e3},
      {"kg", 1.0}, {"g", 1e-3}, {"t", 1e3},
      {"s", 1.0}, {"ms", 1e-3}, {"min", 60.0}, {"h", 3600.0},
      // mechanics
      {"N", 1.0}, {"kN", 1e3}, {"MN", 1e6}, {"Pa", 1.0}, {"kPa", 1e3}, {"MPa", 1e6}, {"GPa", 1e9},
      {"bar", 1e5}, {"J", 1.0}, {"kJ", 1e3}, {"W", 1.0}, {"kW", 1e3},
      // rotation and frequency
      {"rad", 1.0}, {"deg", M_PI / 180.0}, {"Hz", 1.0}, {"rpm", 2.0 * M_PI / 60.0},
      // electrical
      {"V", 1.0}, {"mV", 1e-3}, {"kV", 1e3}, {"A", 1.0}, {"mA", 1e-3}, {"Ohm", 1.0}, {"kOhm", 1e3},
      {"F", 1.0}, {"uF", 1e-6}, {"nF", 1e-9}, {"H", 1.0}, {"mH", 1e-3}, {"C", 1.0},
      // hydraulics
      {"L", 1e-3},
  };
  return t;
}

inline std::optional<Unit> find(std::string_view name) {
  for (const auto& [n, s] : table()) {
    if (n == name) return Unit{s};
  }
  return std::nullopt;
}

inline std::vector<std::string> names() {
  std::vector<std::string> out;
  for (const auto& [n, s] : table()) out.push_back(n);
  return out;
}

}  // namespace bondgraph::units
