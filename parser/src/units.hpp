#pragma once
// Units a model may write in brackets, with their scale to SI. A unit expression multiplies and
// divides these ([N*s/m], [km/h], [m/s^2]); its value is the product of the scales, its
// dimension the product of the dimensions.

#include <cmath>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "bondgraph/dimensions.hpp"

namespace bondgraph::units {

struct Unit {
  double scale;         // value in SI of one of this unit
  Dimension dimension;  // its SI dimension
};

// Built once: every unit a model writes is looked up here.
inline const std::vector<std::pair<std::string, Unit>>& table() {
  static const std::vector<std::pair<std::string, Unit>> t = [] {
    const Dimension none;
    const Dimension kg = Dimension::of(1, 0, 0);
    const Dimension m = Dimension::of(0, 1, 0);
    const Dimension s = Dimension::of(0, 0, 1);
    const Dimension N = Dimension::of(1, 1, -2);
    const Dimension Pa = Dimension::of(1, -1, -2);
    const Dimension J = Dimension::of(1, 2, -2);
    const Dimension W = Dimension::of(1, 2, -3);
    const Dimension per_s = Dimension::of(0, 0, -1);
    const Dimension V = Dimension::of(1, 2, -3, -1);
    const Dimension A = Dimension::of(0, 0, 0, 1);
    const Dimension Ohm = Dimension::of(1, 2, -3, -2);
    const Dimension F = Dimension::of(-1, -2, 4, 2);
    const Dimension H = Dimension::of(1, 2, -2, -2);
    const Dimension C = Dimension::of(0, 0, 1, 1);
    const Dimension K = Dimension::of(0, 0, 0, 0, 1);
    const Dimension m3 = Dimension::of(0, 3, 0);
    return std::vector<std::pair<std::string, Unit>>{
        // length, mass, time
        {"m", {1.0, m}},
        {"mm", {1e-3, m}},
        {"cm", {1e-2, m}},
        {"km", {1e3, m}},
        {"kg", {1.0, kg}},
        {"g", {1e-3, kg}},
        {"t", {1e3, kg}},
        {"s", {1.0, s}},
        {"ms", {1e-3, s}},
        {"min", {60.0, s}},
        {"h", {3600.0, s}},
        // mechanics
        {"N", {1.0, N}},
        {"kN", {1e3, N}},
        {"MN", {1e6, N}},
        {"Pa", {1.0, Pa}},
        {"kPa", {1e3, Pa}},
        {"MPa", {1e6, Pa}},
        {"GPa", {1e9, Pa}},
        {"bar", {1e5, Pa}},
        {"J", {1.0, J}},
        {"kJ", {1e3, J}},
        {"W", {1.0, W}},
        {"kW", {1e3, W}},
        // rotation and frequency: angles are pure numbers, as in SI
        {"rad", {1.0, none}},
        {"deg", {M_PI / 180.0, none}},
        {"Hz", {1.0, per_s}},
        {"rpm", {2.0 * M_PI / 60.0, per_s}},
        // electrical
        {"V", {1.0, V}},
        {"mV", {1e-3, V}},
        {"kV", {1e3, V}},
        {"A", {1.0, A}},
        {"mA", {1e-3, A}},
        {"Ohm", {1.0, Ohm}},
        {"kOhm", {1e3, Ohm}},
        {"F", {1.0, F}},
        {"uF", {1e-6, F}},
        {"nF", {1e-9, F}},
        {"H", {1.0, H}},
        {"mH", {1e-3, H}},
        {"C", {1.0, C}},
        // hydraulics, thermal
        {"L", {1e-3, m3}},
        {"K", {1.0, K}},
    };
  }();
  return t;
}

inline std::optional<Unit> find(std::string_view name) {
  for (const auto& [n, u] : table()) {
    if (n == name) return u;
  }
  return std::nullopt;
}

inline std::vector<std::string> names() {
  std::vector<std::string> out;
  for (const auto& [n, u] : table()) out.push_back(n);
  return out;
}

}  // namespace bondgraph::units
