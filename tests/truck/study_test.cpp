// The truck study's numbers against truth: long simulations on the same road, closed forms,
// the frequency response, and the trends the paper reports.

#include <cmath>
#include <complex>
#include <map>
#include <numbers>
#include <set>

#include <doctest/doctest.h>

#include "bondgraph/analysis.hpp"
#include "bondgraph/causality.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/truck.hpp"
#include "linear_commands.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

struct Built {
  Model model;
  EquationSystem system;
};

Built build_text(const std::string& text,
                 const std::vector<std::pair<std::string, std::string>>& overrides = {}) {
  ParseOptions po;
  po.overrides = overrides;
  test::ParsedModel p = test::parse_and_derive(text, {}, po);
  return {std::move(p.model), std::move(p.system)};
}

TruckSpec paper_spec() {
  return load_truck_spec(BONDGRAPH_SOURCE_DIR "/models/truck/paper.json");
}

TruckSpec on_road(TruckSpec spec, char road_class, double speed_kmh) {
  spec.road.kind = TruckSpec::Road::Kind::kIso8608;
  spec.road.iso.road_class = road_class;
  spec.road.speed = speed_kmh / 3.6;
  return spec;
}

Built build_spec(const TruckSpec& spec) {
  return build_text(generate_truck_model(spec));
}

std::size_t output(const EquationSystem& s, const std::string& name) {
  for (std::size_t k = 0; k < s.outputs().size(); ++k) {
    if (s.outputs()[k].name == name) return k;
  }
  FAIL("no output " << name);
  return 0;
}

double rms_after(const SimulationResult& r, std::size_t column, double settle) {
  double sq = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < r.time.size(); ++i) {
    if (r.time[i] < settle) continue;
    sq += r.columns[column][i] * r.columns[column][i];
    ++n;
  }
  return std::sqrt(sq / static_cast<double>(n));
}

}  // namespace

TEST_SUITE("truck study") {
  TEST_CASE("road_excitation finds both axles on one road, the rear delayed by wheelbase / speed") {
    const Built b = build_spec(on_road(paper_spec(), 'A', 72.0));
    const RoadExcitation ex = road_excitation(b.model, b.system);
    REQUIRE(ex.road != nullptr);
    CHECK(ex.road->name == "road");
    REQUIRE(ex.channels.size() == 2);
    std::map<std::string, double> delay;
    for (const ExcitationChannel& c : ex.channels) {
      CHECK(c.derivative == 1);  // the road's velocity drives the axles (paper Eqs. 31-32)
      delay[b.system.inputs()[c.input].name] = c.delay;
    }
    REQUIRE(delay.size() == 2);
    CHECK(delay.at("front_road") == 0.0);
    CHECK(delay.at("rear_road") ==
          doctest::Approx((5.75 - 2.95) / 20.0).epsilon(1e-14));  // 72 km/h
    CHECK(ex.other_inputs == std::vector<std::string>{"dead"});
  }

  TEST_CASE("road_excitation refuses a road used through an expression") {
    const Built b = build_text(
        "bondgraph 1\ninput z = iso8608(class = A, speed = 10)\ninput zdot = rate(z)\n"
        "Sf road = 2 * zdot\n1 body\nI m = 1\nR d = 1\nbond road -> body -> m\nbond body -> d\n");
    CHECK_THROWS_WITH_AS((void)road_excitation(b.model, b.system),
                         doctest::Contains("through an expression"), Error);
  }

  TEST_CASE("spectral RMS equals a long simulation on the same road") {
    // 100 s from rest at 60 km/h (6 passes over the 250 m road), RMS after 10 s, against the
    // exact steady state of the same harmonics (which the long run converges to) and against
    // the spectral integral over the road's band (the ensemble RMS). Tolerance 3 % as the issue
    // asks; the harmonic sum agrees far better (measured: 0.05 %).
    const Built b = build_spec(on_road(paper_spec(), 'B', 60.0));
    SimulationOptions o;
    o.t_end = 100.0;
    o.dt = 2e-3;
    const SimulationResult r = simulate(b.system, signal_inputs(b.model, b.system), o);
    REQUIRE(r.ok);
    bgsim::RoadCase c;
    const bgsim::RandomRoadResult integral = bgsim::random_road_rms(b.model, b.system, c);
    c.harmonics = true;
    const bgsim::RandomRoadResult harmonic = bgsim::random_road_rms(b.model, b.system, c);
    for (const char* name : {"cg.acc", "cab.acc", "pitch.acc", "mode1.acc", "cg.vel"}) {
      CAPTURE(name);
      const std::size_t k = output(b.system, name);
      const double time_rms = rms_after(r, k, 10.0);
      CHECK(harmonic.rms[k] == doctest::Approx(time_rms).epsilon(0.01));
      CHECK(integral.rms[k] == doctest::Approx(time_rms).epsilon(0.03));
    }
  }

  TEST_CASE("quarter car on an ISO road: spectral RMS against the closed forms of the brief") {
    // White road velocity of two-sided intensity q = 2π² n0² Gd(n0) V (waviness 2):
    // σ²(sprung acc) = q (kt cs² + ks² (ms + mu)) / (2 cs ms²), σ²(deflection) = q (ms + mu)/(2
    // cs). The band 1e-5 to 1e3 cycles/m at 20 m/s (2e-4 to 2e4 Hz) leaves out less than 1e-4 of
    // either.
    const char* model =
        "bondgraph 1\n"
        "param ms = 250\nparam mu = 35\nparam ks = 16000\nparam cs = 1000\nparam kt = "
        "160000\nparam speed = 20\n"
        "input z = iso8608(class = C, convention = mean, speed = speed, seed = 3)\n"
        "input zdot = rate(z)\n"
        "Sf road = zdot\n0 tyre\nC kt_spring = 1 / kt\n1 wheel\nI wheel_mass = mu\n0 strut\n1 "
        "deflection\n"
        "C spring = 1 / ks\nR damper = cs\n1 body\nI body_mass = ms\n"
        "bond road -> tyre -> kt_spring\nbond tyre -> wheel -> wheel_mass\n"
        "bond wheel -> strut -> deflection -> spring\nbond deflection -> damper\nbond strut -> "
        "body -> body_mass\n"
        "output acc = der(body_mass) / ms\noutput defl = state(spring)\n";
    const Built b = build_text(model);
    bgsim::RoadCase c;
    c.band = std::pair{1e-5, 1e3};
    const bgsim::RandomRoadResult r = bgsim::random_road_rms(b.model, b.system, c);
    const double ms = 250, mu = 35, ks = 16000, cs = 1000, kt = 160000, v = 20;
    const double q = 2.0 * std::numbers::pi * std::numbers::pi * 0.1 * 0.1 * 256e-6 * v;
    const double acc = std::sqrt(q * (kt * cs * cs + ks * ks * (ms + mu)) / (2.0 * cs * ms * ms));
    const double defl = std::sqrt(q * (ms + mu) / (2.0 * cs));
    CHECK(r.rms[output(b.system, "acc")] == doctest::Approx(acc).epsilon(2e-4));
    CHECK(r.rms[output(b.system, "defl")] == doctest::Approx(defl).epsilon(2e-4));
  }

  TEST_CASE("sine test: the simulated steady state equals the frequency response") {
    // Time domain (CVODE) against frequency domain (complex solve): the amplitude of each output
    // after the transient is |H_front + H_rear e^(−jωτ)| · Aω for the road velocity A ω sin ωt.
    TruckSpec spec = paper_spec();
    spec.road.kind = TruckSpec::Road::Kind::kSine;
    spec.road.amplitude = 0.01;
    spec.road.frequency_hz = 8.0;
    spec.road.speed = 60.0 / 3.6;
    spec.damping.eta = 1e-3;
    const Built b = build_spec(spec);
    SimulationOptions o;
    o.t_end = 14.0;
    o.dt = 5e-4;
    o.rtol = 1e-9;
    o.atol = 1e-12;
    const SimulationResult r = simulate(b.system, signal_inputs(b.model, b.system), o);
    REQUIRE(r.ok);
    const FrequencyResponse fr(b.system.linear());
    const double omega = 2.0 * std::numbers::pi * spec.road.frequency_hz;
    const RoadExcitation ex = road_excitation(b.model, b.system, "road");
    Eigen::VectorXcd u =
        Eigen::VectorXcd::Zero(static_cast<Eigen::Index>(b.system.inputs().size()));
    for (const ExcitationChannel& ch : ex.channels) {
      u(static_cast<Eigen::Index>(ch.input)) =
          std::exp(std::complex<double>(0.0, -omega * ch.delay));
    }
    const Eigen::VectorXcd y = fr.response(spec.road.frequency_hz, u);
    for (const char* name : {"cg.acc", "cab.acc", "pitch.acc", "mode1.acc", "mode2.acc"}) {
      CAPTURE(name);
      const std::size_t k = output(b.system, name);
      double peak = 0.0;
      for (std::size_t i = 0; i < r.time.size(); ++i) {
        if (r.time[i] >= 12.0) peak = std::max(peak, std::abs(r.columns[k][i]));
      }
      CHECK(peak ==
            doctest::Approx(std::abs(y(static_cast<Eigen::Index>(k))) * spec.road.amplitude * omega)
                .epsilon(1e-3));
    }
  }

  TEST_CASE(
      "trends: RMS rises with speed and class, structural damping lowers the flexible modes' "
      "response") {
    const TruckSpec base = paper_spec();
    TruckSpec damped = base;
    damped.damping.eta = 2.0 * 0.05 / truck_beam(base).modes().front().omega;  // ζ1 = 0.05
    double previous_class = 0.0;
    for (char cls : {'A', 'B', 'C', 'D'}) {
      double previous_speed = 0.0;
      for (double v : {40.0, 60.0, 80.0, 90.0, 100.0}) {
        const Built b = build_spec(on_road(base, cls, v));
        const double rms =
            bgsim::random_road_rms(b.model, b.system, {}).rms[output(b.system, "cg.acc")];
        CAPTURE(cls);
        CAPTURE(v);
        CHECK(rms > previous_speed);
        if (v == 100.0) {
          CHECK(rms > 1.9 * previous_class);  // Gd(n0) ×4 per class: RMS ×2
          previous_class = rms;
        }
        previous_speed = rms;
      }
    }
    // Over the ISO band the road reaches the flexible modes; damping lowers each mode's response.
    bgsim::RoadCase wide;
    wide.band = std::pair{0.011, 2.83};
    const Built u = build_spec(on_road(base, 'C', 80.0));
    const Built d = build_spec(on_road(damped, 'C', 80.0));
    const auto ru = bgsim::random_road_rms(u.model, u.system, wide);
    const auto rd = bgsim::random_road_rms(d.model, d.system, wide);
    for (const char* name : {"mode1.acc", "mode2.acc", "mode3.acc", "cg.acc"}) {
      CAPTURE(name);
      CHECK(rd.rms[output(d.system, name)] < ru.rms[output(u.system, name)]);
    }
  }

  TEST_CASE("--set speed reaches the road and the axle delay") {
    const std::string text = generate_truck_model(on_road(paper_spec(), 'A', 100.0));
    const Built b = build_text(text, {{"speed", "40 [km/h]"}});
    for (const Signal& s : b.model.signals) {
      if (s.kind == Signal::Kind::kRoad)
        CHECK(s.speed == doctest::Approx(40.0 / 3.6).epsilon(1e-14));
    }
    const RoadExcitation ex = road_excitation(b.model, b.system);
    double delay = 0.0;
    for (const ExcitationChannel& c : ex.channels) delay = std::max(delay, c.delay);
    CHECK(delay == doctest::Approx(2.8 / (40.0 / 3.6)).epsilon(1e-12));
  }

  TEST_CASE(
      "wheel and tyre: badly scaled but accurate near a lightly damped mode, dominant states by "
      "energy") {
    // With a wheel between tyre and suspension the first flexible mode keeps ζ ≈ 5e-4: its
    // response 0.26 rad/s off the pole must still come out (the matrix mixes momenta and
    // displacements, entries from 1e-4 to 5e7, so condition estimates would refuse it).
    TruckSpec spec = load_truck_spec(BONDGRAPH_SOURCE_DIR "/models/truck/full.json");
    const Built b = build_spec(spec);
    ModalOptions mo;
    mo.state_weights = storage_weights(b.system);
    const ModalAnalysis m = modal_analysis(b.system.linear(), mo);
    const Mode* mode1 = nullptr;
    for (const Mode& mode : m.modes) {
      if (b.system.states()[mode.dominant_state].name == "p_mode1") mode1 = &mode;
    }
    REQUIRE(mode1 != nullptr);
    CHECK(mode1->damping_ratio < 1e-3);
    // Every flexible mode is named after its own momentum, the wheels after theirs.
    std::set<std::string> names;
    for (const Mode& mode : m.modes) names.insert(b.system.states()[mode.dominant_state].name);
    for (const char* n : {"p_mode1", "p_mode2", "p_mode3", "p_front_wheel_mass",
                          "p_rear_wheel_mass", "p_pitch", "p_bounce"}) {
      CHECK(names.count(n) == 1);
    }
    CHECK(m.zero_modes.size() == 2);
    const FrequencyResponse fr(b.system.linear());
    const double f =
        (mode1->damped_frequency_hz * 2.0 * std::numbers::pi - 0.26) / (2.0 * std::numbers::pi);
    const Eigen::VectorXcd u = Eigen::VectorXcd::Unit(static_cast<Eigen::Index>(fr.inputs()), 0);
    const Eigen::VectorXcd y = fr.response(f, u);
    // The same response independently: (jωI − A) x = B u solved by partial pivoting and the
    // residual checked. (Full pivoting with its default rank threshold calls this matrix rank
    // deficient and returns a wrong x: the scaling, not the physics, is extreme.)
    const Eigen::MatrixXd& A = b.system.linear().A;
    Eigen::MatrixXcd M = -A.cast<std::complex<double>>();
    M.diagonal().array() += std::complex<double>(0.0, 2.0 * std::numbers::pi * f);
    const Eigen::VectorXcd rhs = b.system.linear().B.cast<std::complex<double>>() * u;
    const Eigen::VectorXcd x = M.partialPivLu().solve(rhs);
    CHECK((M * x - rhs).norm() <= 1e-9 * (M.norm() * x.norm()));
    const Eigen::VectorXcd y2 = b.system.linear().C.cast<std::complex<double>>() * x +
                                b.system.linear().D.cast<std::complex<double>>() * u;
    CHECK((y - y2).norm() <= 1e-9 * y2.norm());
    CHECK(y.allFinite());
  }

  TEST_CASE("a damping object alone: the spec's rules, η resolved on the spec's own beam") {
    TruckSpec spec = paper_spec();
    spec.beam.theory = BeamTheory::kRayleigh;
    spec.beam.radius_of_gyration = 0.5;  // ω₁ below the Euler–Bernoulli one
    const TruckSpec damped =
        with_damping(spec, parse_truck_damping(R"({"zeta1": 0.05})", "study: damped"));
    const double omega1 = truck_beam(spec).modes().front().omega;
    CHECK(omega1 < 2.0 * std::numbers::pi * 17.49);
    CHECK(damped.damping.eta * omega1 / 2.0 == doctest::Approx(0.05).epsilon(1e-14));
    CHECK(with_damping(spec, parse_truck_damping(R"({"mu_I": 2e8, "E": 2e11})", "d")).damping.eta ==
          doctest::Approx(1e-3).epsilon(1e-15));
    CHECK_THROWS_WITH_AS(
        (void)parse_truck_damping(R"({"eta": 1, "zeta1": 0.1})", "study: damped"),
        "study: damped: give exactly one of 'eta' [s], 'mu_I' with 'E', or 'zeta1'", Error);
    CHECK_THROWS_WITH_AS((void)parse_truck_damping(R"({"zeta_1": 0.1})", "study: damped"),
                         doctest::Contains("unknown key 'zeta_1'; did you mean 'zeta1'?"), Error);
    spec.modes = 0;
    CHECK_THROWS_AS((void)with_damping(spec, parse_truck_damping(R"({"zeta1": 0.05})", "d")),
                    Error);
  }
}
