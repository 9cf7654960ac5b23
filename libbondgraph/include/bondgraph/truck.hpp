#pragma once
/// @file
/// The flexible-chassis truck: a JSON spec of a beam on suspensions, and the generator that turns
/// it into a readable `.bg` model (modal bond graph: rigid bounce and pitch, flexible modes, a
/// 0-junction per attachment point tied to every mode by a TF whose modulus is the mode shape
/// there). See docs/truck-study.md for the physics and the spec's keys.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bondgraph/beam.hpp"
#include "bondgraph/road.hpp"

namespace bondgraph {

struct TruckSpec {
  std::string name = "truck";
  std::string source;  ///< the spec file's name, for messages and the generated header

  BeamProperties beam;
  double pitch_inertia = 24000.0;  ///< [kg m²] J of the rigid pitch mode, an input of its own
  double cg = 0.0;                 ///< [m] xG from the front end; the spec's default is L/2
  /// The spec gives no cg: the generated model writes xG = L / 2, so that `--set L` moves it as a
  /// spec with that length would (when cg is still L/2; a cg set in code is written as a number).
  bool cg_at_midspan = false;
  int modes = 3;                   ///< flexible modes kept
  ShapeNormalization normalization = ShapeNormalization::kLength;

  /// Kelvin–Voigt damping as a retardation time η = μ_I/E [s]: R_n = η k_n, ζ_n = η ω_n / 2.
  struct Damping {
    enum class Given : std::uint8_t { kEta, kMuIWithE, kZeta1 } given = Given::kEta;
    double eta = 0.0;    ///< [s] the value used, whichever way it was given
    double mu_I = 0.0;   ///< [Pa s] when given with E
    double E = 0.0;      ///< [Pa]
    double zeta1 = 0.0;  ///< damping ratio of the first flexible mode, when given so
  } damping;

  struct Suspension {
    std::string name;
    double x = 0.0;  ///< [m] from the front end
    double k = 0.0;  ///< [N/m]
    double c = 0.0;  ///< [N s/m]
    std::optional<double>
        unsprung_mass;  ///< [kg]; with tyre_k: wheel and tyre, else the paper's Eqs. 31–32
    std::optional<double> tyre_k;  ///< [N/m]
    std::optional<double> tyre_c;  ///< [N s/m]
  };
  std::vector<Suspension> suspensions;

  struct Load {
    std::string name;
    double x = 0.0;
    double force = 0.0;  ///< [N], positive upward
  };
  std::vector<Load> loads;

  struct Point {
    std::string name;
    double x = 0.0;
  };
  std::vector<Point> outputs;

  /// The road the generated model drives the axles with (the study replaces it per case).
  struct Road {
    enum class Kind : std::uint8_t { kIso8608, kSine } kind = Kind::kIso8608;
    RoadSpec iso;               ///< class, convention, length, harmonics, waviness, band, seed
    double speed = 60.0 / 3.6;  ///< [m/s]
    double amplitude =
        0.01;  ///< [m] sine: road height A (1 − cos ωt), so the velocity is A ω sin ωt
    double frequency_hz = 50.0;  ///< [Hz] sine: the paper's "50 Hz", read as ω = 2π·50 rad/s
  } road;

  struct Simulation {
    double t_end = 10.0;  ///< [s] the paper's run length
    double dt = 1e-3;     ///< [s]
    std::string solver = "cvode-bdf";
    double rtol = 1e-6;
    double atol = 1e-9;
  } simulation;
};

/// Parses a spec; `file_name` names it in messages. Unknown keys, missing required keys, values of
/// the wrong type or out of range are Errors naming the key ("paper.json: beam.EI: expected a
/// positive number"); JSON syntax errors give line and column.
[[nodiscard]] TruckSpec parse_truck_spec(std::string_view json, const std::string& file_name);
/// Reads and parses a spec file.
[[nodiscard]] TruckSpec load_truck_spec(const std::string& path);

/// A damping object on its own (`{"zeta1": 0.05}`), by the spec's rules; `where` names it in
/// messages. Its η is resolved by with_damping.
[[nodiscard]] TruckSpec::Damping parse_truck_damping(std::string_view json,
                                                     const std::string& where);
/// `spec` with this damping, η resolved: μ_I/E, or 2ζ₁/ω₁ on the spec's own beam. Throws Error
/// for zeta1 on a beam without flexible modes.
[[nodiscard]] TruckSpec with_damping(TruckSpec spec, const TruckSpec::Damping& damping);

/// The beam's modes for this spec.
[[nodiscard]] FreeFreeBeam truck_beam(const TruckSpec& spec);

/// The `.bg` text of the spec's modal bond graph: deterministic (the same spec gives the same
/// bytes), commented with each mode's frequency, modal mass, stiffness, damping and shape values.
[[nodiscard]] std::string generate_truck_model(const TruckSpec& spec);

}  // namespace bondgraph
