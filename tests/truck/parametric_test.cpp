// Generated truck models are parametric (issue 15, item 3): `--set P=value` on the model that
// `bgsim beam` writes gives the model that the spec edited to that value generates (the same A,
// B, C, D, road delays and modes), and both agree with truth: the free–free beam's closed forms
// and the second-order system built from the library's beam shapes (FreeFreeBeam), not from the
// generated text.

#include <algorithm>
#include <cmath>
#include <complex>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <doctest/doctest.h>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include "bondgraph/analysis.hpp"
#include "bondgraph/format.hpp"
#include "bondgraph/truck.hpp"
#include "common.hpp"
#include "test_util.hpp"

// Not an anonymous namespace, and the tests inside it: the suite is built in unity batches, and
// other files' helpers have the same short names.
namespace truck_parametric {

using namespace bondgraph;
using Overrides = std::vector<std::pair<std::string, std::string>>;

struct Derived {
  Model model;
  EquationSystem system;
};

Derived derive(const std::string& text, const Overrides& overrides = {}) {
  ParseOptions po;
  po.overrides = overrides;
  test::ParsedModel p = test::parse_and_derive(text, {}, po);
  return {std::move(p.model), std::move(p.system)};
}

TruckSpec paper() {
  return load_truck_spec(BONDGRAPH_SOURCE_DIR "/models/truck/paper.json");
}

// The largest |a − b| over the matrix, each entry relative to the largest entry of its row in
// either (rows mix stiffnesses of 1e9 N/m with reciprocal masses of 1e-4 /kg; an entry that is
// rounding noise beside its row, W2 at the node x_cg, counts at its row's scale).
double worst_relative(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  REQUIRE(a.rows() == b.rows());
  REQUIRE(a.cols() == b.cols());
  double worst = 0.0;
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    const double scale = std::max(a.row(i).cwiseAbs().maxCoeff(), b.row(i).cwiseAbs().maxCoeff());
    if (scale == 0.0) continue;
    worst = std::max(worst, (a.row(i) - b.row(i)).cwiseAbs().maxCoeff() / scale);
  }
  return worst;
}

std::vector<std::complex<double>> eigenvalues(const EquationSystem& s, std::size_t* zeros) {
  ModalOptions o;
  o.state_weights = storage_weights(s);
  const ModalAnalysis m = modal_analysis(s.linear(), o);
  if (zeros != nullptr) *zeros = m.zero_modes.size();
  std::vector<std::complex<double>> out;
  for (const Mode& mode : m.modes) out.push_back(mode.eigenvalue);
  return out;
}

// The worst relative difference between two models' A, B, C, D, road delays and eigenvalues;
// every name (states, inputs, outputs) must agree, in order.
double difference(const Derived& a, const Derived& b) {
  auto names = [](const auto& list) {
    std::vector<std::string> out;
    for (const auto& x : list) out.push_back(x.name);
    return out;
  };
  CHECK(names(a.system.states()) == names(b.system.states()));
  CHECK(names(a.system.inputs()) == names(b.system.inputs()));
  CHECK(names(a.system.outputs()) == names(b.system.outputs()));
  const LinearModel& la = a.system.linear();
  const LinearModel& lb = b.system.linear();
  double worst = std::max({worst_relative(la.A, lb.A), worst_relative(la.B, lb.B),
                           worst_relative(la.C, lb.C), worst_relative(la.D, lb.D)});
  if (!a.system.inputs().empty() && !a.model.signals.empty()) {
    const RoadExcitation ea = road_excitation(a.model, a.system);
    const RoadExcitation eb = road_excitation(b.model, b.system);
    REQUIRE(ea.channels.size() == eb.channels.size());
    for (std::size_t k = 0; k < ea.channels.size(); ++k) {
      const double d = std::abs(ea.channels[k].delay - eb.channels[k].delay);
      worst = std::max(worst, d / std::max(std::abs(eb.channels[k].delay), 1e-300));
    }
  }
  std::size_t za = 0, zb = 0;
  const auto ma = eigenvalues(a.system, &za), mb = eigenvalues(b.system, &zb);
  CHECK(za == zb);
  REQUIRE(ma.size() == mb.size());
  for (std::size_t k = 0; k < ma.size(); ++k)
    worst = std::max(worst, std::abs(ma[k] - mb[k]) / std::abs(mb[k]));
  return worst;
}

// One parameter of the generated model, the value given to --set, and the same edit of the spec.
struct Edit {
  std::string name;
  std::string value;
  std::function<void(TruckSpec&)> apply;
};

TruckSpec::Suspension& axle(TruckSpec& s, const std::string& name) {
  for (auto& a : s.suspensions) {
    if (a.name == name) return a;
  }
  FAIL("no suspension " << name);
  return s.suspensions.front();
}

std::vector<Edit> edits(bool ritz) {
  std::vector<Edit> e = {
      {"EI", "2.1e8", [](TruckSpec& s) { s.beam.EI = 2.1e8; }},
      {"M", "5200", [](TruckSpec& s) { s.beam.mass = 5200.0; }},
      {"eta", "3e-4",
       [](TruckSpec& s) { s.damping = {.given = TruckSpec::Damping::Given::kEta, .eta = 3e-4}; }},
      {"J", "30000", [](TruckSpec& s) { s.pitch_inertia = 30000.0; }},
      {"front_k", "420000", [](TruckSpec& s) { axle(s, "front").k = 420000.0; }},
      {"rear_c", "28000", [](TruckSpec& s) { axle(s, "rear").c = 28000.0; }},
      {"x_front", "3.4", [](TruckSpec& s) { axle(s, "front").x = 3.4; }},
      {"x_rear", "6.3", [](TruckSpec& s) { axle(s, "rear").x = 6.3; }},
      {"x_dead", "8.25", [](TruckSpec& s) { s.loads.front().x = 8.25; }},
      {"x_cab", "1.5", [](TruckSpec& s) { s.outputs.back().x = 1.5; }},
  };
  if (!ritz) {
    // xG stays at mid-length (the spec gives no cg), as the generated xG = L / 2 does.
    e.push_back({"L", "11.5", [](TruckSpec& s) {
                   s.beam.length = 11.5;
                   s.cg = 11.5 / 2.0;
                 }});
  }
  return e;
}

// The paper's truck as a second-order system M ü + C u̇ + K u = 0 in (bounce, pitch, modes),
// from the spec and the library's beam alone: the truth the models' eigenvalues must match.
std::vector<std::complex<double>> second_order_eigenvalues(const TruckSpec& spec) {
  const FreeFreeBeam beam = truck_beam(spec);
  const auto n = static_cast<Eigen::Index>(2 + beam.modes().size());
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n, n), C = M, K = M;
  M(0, 0) = spec.beam.mass;
  M(1, 1) = spec.pitch_inertia;
  for (const FlexibleMode& m : beam.modes()) {
    const Eigen::Index i = 1 + m.index;
    M(i, i) = m.modal_mass;
    K(i, i) = m.modal_stiffness;
    C(i, i) = spec.damping.eta * m.modal_stiffness;
  }
  for (const TruckSpec::Suspension& s : spec.suspensions) {
    Eigen::VectorXd w(n);
    w(0) = 1.0;
    w(1) = s.x - spec.cg;
    for (const FlexibleMode& m : beam.modes()) w(1 + m.index) = beam.shape(m.index, s.x);
    K += s.k * w * w.transpose();
    C += s.c * w * w.transpose();
  }
  Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  const Eigen::MatrixXd Minv = M.inverse();
  companion.topRightCorner(n, n) = Eigen::MatrixXd::Identity(n, n);
  companion.bottomLeftCorner(n, n) = -Minv * K;
  companion.bottomRightCorner(n, n) = -Minv * C;
  const Eigen::EigenSolver<Eigen::MatrixXd> solver(companion);
  std::vector<std::complex<double>> out(solver.eigenvalues().begin(), solver.eigenvalues().end());
  return out;
}

// Each eigenvalue of the model is one of the second-order system's; the worst relative distance.
double against_second_order(const Derived& d, const TruckSpec& spec) {
  const auto truth = second_order_eigenvalues(spec);
  const auto got = eigenvalues(d.system, nullptr);  // one of each complex pair
  CHECK(got.size() >= truth.size() / 2);
  double worst = 0.0;
  for (const std::complex<double>& lambda : got) {
    double nearest = INFINITY;
    for (const std::complex<double>& t : truth)
      nearest = std::min(nearest, std::abs(lambda - t) / std::abs(t));
    worst = std::max(worst, nearest);
  }
  return worst;
}

// β_n L, the roots of cos x cosh x = 1, from the brief.
constexpr double kBetaL[] = {4.730040744862704, 7.853204624095838, 10.995607838001671};

TEST_SUITE("truck: parametric generated models") {
  TEST_CASE(
      "--set P on the generated truck = the spec edited to P, regenerated: A B C D, delays and "
      "modes (1e-12), and the second-order system from the beam (1e-9)") {
    // Euler–Bernoulli in its three normalisations, damped by eta or zeta1; Rayleigh (r = 0.3 m)
    // for every parameter but L (below).
    struct Variant {
      const char* what;
      BeamTheory theory;
      ShapeNormalization normalization;
      bool zeta1;
    };
    // Sanitized: the first and fourth (both theories, one with zeta1).
    std::size_t index = 0;
    for (const Variant& v :
         {Variant{"E-B, length", BeamTheory::kEulerBernoulli, ShapeNormalization::kLength, false},
          Variant{"E-B, mass, zeta1", BeamTheory::kEulerBernoulli, ShapeNormalization::kUnitMass,
                  true},
          Variant{"E-B, end", BeamTheory::kEulerBernoulli, ShapeNormalization::kUnitEnd, false},
          Variant{"Rayleigh, length, zeta1", BeamTheory::kRayleigh, ShapeNormalization::kLength,
                  true},
          Variant{"Rayleigh, mass", BeamTheory::kRayleigh, ShapeNormalization::kUnitMass, false},
          Variant{"Rayleigh, end", BeamTheory::kRayleigh, ShapeNormalization::kUnitEnd, false}}) {
      if (!test::in_sample(index++, 3)) continue;
      TruckSpec base = paper();
      base.beam.theory = v.theory;
      base.beam.radius_of_gyration = v.theory == BeamTheory::kRayleigh ? 0.3 : 0.0;
      base.normalization = v.normalization;
      base.damping = {.given = TruckSpec::Damping::Given::kEta, .eta = 1e-4};
      if (v.zeta1) {
        base = with_damping(base, {.given = TruckSpec::Damping::Given::kZeta1, .zeta1 = 0.05});
      }
      const std::string text = generate_truck_model(base);
      for (const Edit& e : edits(v.theory == BeamTheory::kRayleigh)) {
        CAPTURE(v.what);
        CAPTURE(e.name);
        TruckSpec edited = base;
        e.apply(edited);
        if (v.zeta1 && e.name != "eta") edited = with_damping(edited, edited.damping);  // ζ1 held
        const Derived set = derive(text, {{e.name, e.value}});
        // Rayleigh: L and r are read by nothing; a --set eta leaves zeta1 unread.
        const std::size_t unread =
            (v.theory == BeamTheory::kRayleigh ? 2 : 0) + (v.zeta1 && e.name == "eta" ? 1 : 0);
        CHECK(set.model.warnings.size() == unread);
        const Derived regenerated = derive(generate_truck_model(edited));
        const double d = difference(set, regenerated);
        MESSAGE(std::string(v.what), ", --set ", e.name, "=", e.value,
                ": worst relative difference ", d);
        CHECK(d <= 1e-12);
        // The parameter did change the model (else the comparison would prove nothing).
        CHECK(difference(derive(text), regenerated) > 1e-6);
        CHECK(against_second_order(set, edited) <= 1e-9);
      }
    }
  }

  TEST_CASE(
      "wheel and tyre (models/truck/full.json): --set of the wheel's parameters = regenerated "
      "(1e-12)") {
    const TruckSpec base = load_truck_spec(BONDGRAPH_SOURCE_DIR "/models/truck/full.json");
    const std::string text = generate_truck_model(base);
    const std::vector<Edit> wheel = {
        {"front_kt", "1.2e6", [](TruckSpec& s) { axle(s, "front").tyre_k = 1.2e6; }},
        {"rear_mu", "65", [](TruckSpec& s) { axle(s, "rear").unsprung_mass = 65.0; }},
        {"rear_ct", "400", [](TruckSpec& s) { axle(s, "rear").tyre_c = 400.0; }},
        {"x_rear", "6.1", [](TruckSpec& s) { axle(s, "rear").x = 6.1; }},
        {"EI", "8e7", [](TruckSpec& s) { s.beam.EI = 8e7; }},
    };
    for (const Edit& e : wheel) {
      CAPTURE(e.name);
      TruckSpec edited = base;
      e.apply(edited);
      const Derived set = derive(text, {{e.name, e.value}});
      CHECK(set.model.warnings.empty());
      const Derived regenerated = derive(generate_truck_model(edited));
      CHECK(difference(set, regenerated) <= 1e-12);
      CHECK(difference(derive(text), regenerated) > 1e-6);
    }
  }

  TEST_CASE(
      "bare Euler-Bernoulli beam: --set EI, M, L, eta against omega_n = (beta_n L)^2 "
      "sqrt(EI / (m' L^4)) and zeta_n = eta omega_n / 2 (1e-10)") {
    TruckSpec bare = paper();
    bare.suspensions.clear();
    bare.loads.clear();
    bare.outputs.clear();
    const std::string text = generate_truck_model(bare);
    struct Case {
      double EI, M, L, eta;
    };
    for (const Case& c : {Case{2.1e8, 4350.0, 10.0, 0.0}, Case{1.05e8, 6000.0, 10.0, 0.0},
                          Case{1.05e8, 4350.0, 12.5, 0.0}, Case{1.05e8, 4350.0, 10.0, 2e-4},
                          Case{3e7, 900.0, 6.0, 1e-3}}) {
      CAPTURE(c.EI);
      CAPTURE(c.M);
      CAPTURE(c.L);
      CAPTURE(c.eta);
      auto text_of = [](double x) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.17g", x);
        return std::string(buf);
      };
      const Derived d = derive(text, {{"EI", text_of(c.EI)},
                                      {"M", text_of(c.M)},
                                      {"L", text_of(c.L)},
                                      {"eta", text_of(c.eta)}});
      for (const Diagnostic& w : d.model.warnings)  // (a bare beam is in disconnected parts)
        CHECK(w.message.find("read by nothing") == std::string::npos);
      std::size_t zeros = 0;
      const auto lambda = eigenvalues(d.system, &zeros);
      CHECK(zeros == 4);  // bounce and pitch, free: their momenta and displacement integrators
      const double m_per_length = c.M / c.L;
      std::size_t k = 0;
      for (std::size_t n = 0; n < 3; ++n) {
        const double omega =
            kBetaL[n] * kBetaL[n] * std::sqrt(c.EI / (m_per_length * std::pow(c.L, 4)));
        const double zeta = c.eta * omega / 2.0;
        // An undamped mode is ±iω; a damped one −ζω ± iω√(1 − ζ²); listed once per pair.
        REQUIRE(k < lambda.size());
        const std::complex<double> expected(-zeta * omega, omega * std::sqrt(1.0 - zeta * zeta));
        INFO("mode ", n + 1, ": ", lambda[k], " against ", expected);
        CHECK(std::abs(std::abs(lambda[k]) - omega) <= 1e-10 * omega);
        CHECK(std::abs(lambda[k].real() - expected.real()) <= 1e-10 * omega);
        CHECK(std::abs(std::abs(lambda[k].imag()) - expected.imag()) <= 1e-10 * omega);
        ++k;
        if (k < lambda.size() && std::abs(lambda[k] - std::conj(lambda[k - 1])) <= 1e-9 * omega)
          ++k;
      }
    }
  }

  TEST_CASE("Rayleigh: L and r are read by nothing, so that a --set of either is warned of") {
    TruckSpec spec = paper();
    spec.beam.theory = BeamTheory::kRayleigh;
    spec.beam.radius_of_gyration = 0.3;
    const std::string text = generate_truck_model(spec);
    const Derived plain = derive(text);
    const Derived set = derive(text, {{"L", "12"}, {"r", "0.5"}});
    REQUIRE(set.model.warnings.size() == 2);
    CHECK(set.model.warnings[0].message ==
          "parameter 'L' is read by nothing (no element, input, output, init, setting or "
          "parameter in use reads it), so its value changes nothing; --set L=12 changes nothing");
    CHECK(set.model.warnings[1].message.find("parameter 'r' is read by nothing") == 0);
    CHECK(set.model.warnings[1].message.find("--set r=0.5 changes nothing") != std::string::npos);
    // The lines they point at say why: the Ritz numbers hold for the spec's L and r only.
    CHECK(text.find("\nparam L = 10 [m]  # read by nothing: the Rayleigh-Ritz numbers below hold "
                    "for this L and r only; regenerate from the spec to change either\n") !=
          std::string::npos);
    CHECK(text.find("\nparam r = 0.3 [m]  # radius of gyration; read by nothing: regenerate from "
                    "the spec to change it\n") != std::string::npos);
    CHECK(difference(set, plain) == 0.0);
    // r = 0: the Euler–Bernoulli shapes, closed form in L; r is still read by nothing.
    spec.beam.radius_of_gyration = 0.0;
    const Derived zero = derive(generate_truck_model(spec));
    REQUIRE(zero.model.warnings.size() == 1);
    CHECK(zero.model.warnings[0].message.find("parameter 'r' is read by nothing") == 0);
  }

  TEST_CASE(
      "the study's cases still share one derivation: same_equations across roads, not "
      "across damping") {
    // bgsim study derives the model once per damping and reuses it for every road class and
    // speed (docs/truck-study.md, "Speed"): the road is read by the inputs only.
    auto parsed = [](char road_class, double speed_kmh, double zeta1) {
      TruckSpec spec = paper();
      spec.road.iso.road_class = road_class;
      spec.road.speed = speed_kmh / 3.6;
      spec = with_damping(spec, {.given = TruckSpec::Damping::Given::kZeta1, .zeta1 = zeta1});
      SourceManager sources;
      return parse_model(generate_truck_model(spec), "truck.bg", sources);
    };
    const Model a = parsed('A', 40.0, 0.0), d = parsed('D', 100.0, 0.0);
    CHECK(same_equations(a, d));
    CHECK(same_equations(parsed('B', 60.0, 0.05), parsed('C', 90.0, 0.05)));
    CHECK_FALSE(same_equations(a, parsed('A', 40.0, 0.05)));
  }

  TEST_CASE("the generated models are canonical (bgsim fmt leaves them as they are)") {
    for (const BeamTheory theory : {BeamTheory::kEulerBernoulli, BeamTheory::kRayleigh}) {
      for (const ShapeNormalization n : {ShapeNormalization::kLength, ShapeNormalization::kUnitMass,
                                         ShapeNormalization::kUnitEnd}) {
        TruckSpec spec = paper();
        spec.beam.theory = theory;
        spec.beam.radius_of_gyration = 0.3;
        spec.normalization = n;
        spec = with_damping(
            spec, {.given = TruckSpec::Damping::Given::kMuIWithE, .mu_I = 2e8, .E = 2e11});
        const std::string text = generate_truck_model(spec);
        SourceManager sources;
        CAPTURE(to_string(theory));
        CAPTURE(to_string(n));
        CHECK(format_model(text, "truck.bg", sources) == text);
        CHECK(derive(text).system.parameter_values().at("eta") ==
              doctest::Approx(1e-3).epsilon(1e-15));
      }
    }
  }

  TEST_CASE("bgsim modes MODEL --set EI=... gives what bgsim beam of the edited spec does") {
    const std::filesystem::path dir = test::scratch("parametric-cli");
    const std::string spec_text = test::read_file(BONDGRAPH_SOURCE_DIR "/models/truck/paper.json");
    nlohmann::json edited = nlohmann::json::parse(spec_text);
    edited["beam"]["EI"] = 2.1e8;
    edited["suspensions"][0]["x"] = 3.2;
    std::ofstream(dir / "edited.json") << edited.dump();
    REQUIRE(bgsim::beam_command({(dir / "edited.json").string(), "-o", (dir / "edited.bg").string(),
                                 "--quiet"}) == 0);
    REQUIRE(bgsim::modes_command({BONDGRAPH_SOURCE_DIR "/models/truck/paper.bg", "--set",
                                  "EI=2.1e8", "--set", "x_front=3.2", "--json", "-o",
                                  (dir / "set.json").string()}) == 0);
    REQUIRE(bgsim::modes_command({(dir / "edited.bg").string(), "--json", "-o",
                                  (dir / "regenerated.json").string()}) == 0);
    const nlohmann::json a = nlohmann::json::parse(test::read_file(dir / "set.json"));
    const nlohmann::json b = nlohmann::json::parse(test::read_file(dir / "regenerated.json"));
    REQUIRE(a["modes"].size() == 5);
    CHECK(a["modes"] == b["modes"]);
    CHECK(a["zero_modes"] == b["zero_modes"]);
    std::filesystem::remove_all(dir);
  }

  TEST_CASE("a point moved off the beam is refused at its parameter: 0 <= x <= L") {
    const std::string text = generate_truck_model(paper());
    REQUIRE(text.find("param x_front = 2.95 [m] in 0 .. L\n") != std::string::npos);
    auto refusal = [&](const Overrides& overrides) {
      SourceManager sources;
      ParseOptions po;
      po.overrides = overrides;
      try {
        (void)parse_model(text, "paper.bg", sources, po);
      } catch (const ModelError& e) {
        return sources.render(e.diagnostics());
      }
      return std::string();
    };
    CHECK(refusal({{"x_front", "0"}}).empty());  // the ends themselves
    CHECK(refusal({{"x_rear", "10"}}).empty());
    const std::string beyond = refusal({{"x_rear", "12"}});
    CHECK(beyond.find("error: parameter 'x_rear' = 12 m is above the high bound of its range, "
                      "10 m\n") != std::string::npos);
    CHECK(beyond.find("note: the value is given by --set x_rear=12\n") != std::string::npos);
    CHECK(refusal({{"x_front", "-0.1"}})
              .find("parameter 'x_front' = -0.1 m is below the low bound of its range, 0 m") !=
          std::string::npos);
    // A shorter beam leaves the rear points off it: each is named.
    const std::string short_beam = refusal({{"L", "5"}});
    CHECK(short_beam.find("parameter 'x_rear' = ") != std::string::npos);
    CHECK(short_beam.find("parameter 'x_front' = ") == std::string::npos);
  }
}

}  // namespace truck_parametric
