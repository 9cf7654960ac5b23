// Tests of the truck generator (bondgraph/truck.hpp): JSON spec → .bg text → parsed, derived
// model, checked against closed forms (free–free beam frequencies, the 2-DOF bounce–pitch
// system, Kelvin–Voigt damping ratios) and against independent sums over the beam's mode shapes.
#include "bondgraph/truck.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <unordered_map>
#include <vector>

#include <doctest/doctest.h>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include "bondgraph/analysis.hpp"
#include "bondgraph/beam.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/fe_beam.hpp"
#include "bondgraph/parser.hpp"
#include "common.hpp"
#include "test_util.hpp"

using namespace bondgraph;

namespace {

using Json = nlohmann::json;
using bondgraph::test::kPi;

// β_n L of the free–free Euler–Bernoulli beam, the roots of cos x cosh x = 1 (physics brief §2).
constexpr std::array<double, 5> kBetaL = {4.730040744862704, 7.853204624095838, 10.995607838001671,
                                          14.137165491257464, 17.278759657399480};

double relative(double got, double expected) {
  return std::abs(got - expected) / std::abs(expected);
}

// A spec taken all the way to equations: the spec, the generated text, the model and its system.
struct Built {
  TruckSpec spec;
  std::string text;
  Model model;
  EquationSystem system;
};

Built build(const std::string& json) {
  TruckSpec spec = parse_truck_spec(json, "spec.json");
  std::string text = generate_truck_model(spec);
  SourceManager sources;
  Model m = [&] {
    try {
      return parse_model(text, "truck.bg", sources);
    } catch (const ModelError& e) {
      FAIL(sources.render(e.diagnostics()) << "\n--- generated text ---\n" << text);
      throw;
    }
  }();
  DerivationOptions d;
  d.outputs = m.outputs;
  EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
  return {std::move(spec), std::move(text), std::move(m), std::move(s)};
}

Built build(const Json& json) {
  return build(json.dump());
}

// The truck-study beam alone: L = 10 m, 4350 kg, EI = 1.05e8 N m², no suspensions, undamped.
Json bare_beam(int modes = 5) {
  Json j;
  j["name"] = "bare";
  j["beam"] = {{"length", 10.0},
               {"mass", 4350.0},
               {"pitch_inertia", 24000.0},
               {"EI", 1.05e8},
               {"modes", modes}};
  j["damping"] = {{"eta", 0.0}};
  j["suspensions"] = Json::array();
  return j;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE_MESSAGE(in.good(), "cannot open " << path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

const std::string kPaperJson = std::string(BONDGRAPH_SOURCE_DIR) + "/models/truck/paper.json";
const std::string kPaperBg = std::string(BONDGRAPH_SOURCE_DIR) + "/models/truck/paper.bg";

Json paper_spec() {
  return Json::parse(read_file(kPaperJson));
}

std::size_t index_of_output(const EquationSystem& s, const std::string& name) {
  for (std::size_t k = 0; k < s.outputs().size(); ++k) {
    if (s.outputs()[k].name == name) return k;
  }
  FAIL("no output " << name);
  return 0;
}

std::size_t index_of_input(const EquationSystem& s, const std::string& name) {
  for (std::size_t k = 0; k < s.inputs().size(); ++k) {
    if (s.inputs()[k].name == name) return k;
  }
  FAIL("no input " << name);
  return 0;
}


std::set<std::string> state_names(const EquationSystem& s) {
  std::set<std::string> out;
  for (const auto& v : s.states()) out.insert(v.name);
  return out;
}

// Eigenvalues of A with |λ| ≤ 1e-9 max(1, max |λ|), counted with multiplicity (both members of
// a pair that rounding made complex).
std::size_t zero_eigenvalues(const LinearModel& lin) {
  const Eigen::EigenSolver<Eigen::MatrixXd> solver(lin.A, false);
  const Eigen::VectorXcd lambda = solver.eigenvalues();
  const double scale = std::max(1.0, lambda.cwiseAbs().maxCoeff());
  std::size_t count = 0;
  for (Eigen::Index i = 0; i < lambda.size(); ++i)
    count += std::abs(lambda(i)) <= 1e-9 * scale ? 1 : 0;
  return count;
}

// The parameter values of the built graph, for evaluating element laws.
std::unordered_map<std::string, double> graph_parameters(const Model& m) {
  std::unordered_map<std::string, double> out;
  for (const Parameter& p : m.graph.parameters()) out[p.name] = p.value;
  return out;
}

// The message parse_truck_spec throws for `json`; fails the test if it does not throw.
std::string spec_error(const std::string& json) {
  try {
    (void)generate_truck_model(parse_truck_spec(json, "spec.json"));
  } catch (const Error& e) {
    return e.what();
  }
  FAIL("no error for the spec " << json);
  return {};
}
std::string spec_error(const Json& json) {
  return spec_error(json.dump());
}

// ---- Independent truth for the modal accuracy tests ---------------------------------------------

// β_n L, the n-th positive root of cos x cosh x = 1, solved here in long double as
// cos x = 1/cosh x by Newton from (n + 1/2)π (independent of free_free_root).
long double beta_l(int n) {
  long double x = (static_cast<long double>(n) + 0.5L) * std::numbers::pi_v<long double>;
  for (int it = 0; it < 100; ++it) {
    const long double g = std::cos(x) - 1.0L / std::cosh(x);
    const long double dg = -std::sin(x) + std::tanh(x) / std::cosh(x);
    const long double step = g / dg;
    x -= step;
    if (std::abs(step) <= 1e-18L * x) break;
  }
  return x;
}

// ω_n of the free-free Euler-Bernoulli beam: (β_n L)² √(EI / (m' L⁴)).
long double beam_omega(int n, long double L, long double mass, long double EI) {
  const long double b = beta_l(n);
  return b * b * std::sqrt(EI / (mass / L * L * L * L * L));
}

using WideComplex = std::complex<long double>;
using WideMatrix = Eigen::Matrix<WideComplex, Eigen::Dynamic, Eigen::Dynamic>;

// The truck as the second-order system Q(λ) q = 0 in its own coordinates q = (bounce, pitch,
// U_1 .. U_N), Q(λ) = λ² M + λ C + K with M = diag(M, J, m_n), K = diag(0, 0, k_n) + Σ_s k_s w_s
// w_sᵀ, C = η diag(0, 0, k_n) + Σ_s c_s w_s w_sᵀ and w_s = (1, arm_s, W_n(x_s)): the physics of
// docs/truck-study.md built from the model's own parameter values, not from A. det Q(λ) = 0 is
// the exact frequency equation (its roots are A's eigenvalues but for the two zeros of the
// displacement integrators).
struct SecondOrder {
  WideMatrix mass, damping, stiffness;
  [[nodiscard]] WideMatrix q(WideComplex lambda) const {
    return lambda * lambda * mass + lambda * damping + stiffness;
  }
  // The root of det Q nearest `start`, by Newton: d/dλ log det Q = tr(Q⁻¹ Q').
  [[nodiscard]] WideComplex root(WideComplex lambda) const {
    for (int it = 0; it < 60; ++it) {
      const WideMatrix dq = 2.0L * lambda * mass + damping;
      const WideComplex trace = Eigen::PartialPivLU<WideMatrix>(q(lambda)).solve(dq).trace();
      const WideComplex step = 1.0L / trace;
      lambda -= step;
      if (std::abs(step) <= 1e-17L * std::abs(lambda)) break;
    }
    return lambda;
  }
};

SecondOrder second_order(const Built& b) {
  const auto p = b.system.parameter_values();
  auto value = [&](const std::string& name) -> long double {
    const auto it = p.find(name);
    REQUIRE_MESSAGE(it != p.end(), "no parameter " << name);
    return it->second;
  };
  const int modes = b.spec.modes;
  const auto n = static_cast<Eigen::Index>(2 + modes);
  SecondOrder s{WideMatrix::Zero(n, n), WideMatrix::Zero(n, n), WideMatrix::Zero(n, n)};
  s.mass(0, 0) = value("M");
  s.mass(1, 1) = value("J");
  for (int m = 1; m <= modes; ++m) {
    const std::string k = std::to_string(m);
    s.mass(1 + m, 1 + m) = value("m" + k);
    s.stiffness(1 + m, 1 + m) = value("k" + k);
    s.damping(1 + m, 1 + m) = value("eta") * value("k" + k);
  }
  for (const TruckSpec::Suspension& susp : b.spec.suspensions) {
    REQUIRE(!susp.unsprung_mass);
    Eigen::Matrix<long double, Eigen::Dynamic, 1> w(n);
    w(0) = 1.0L;
    w(1) = value(susp.name + "_arm");
    for (int m = 1; m <= modes; ++m) {
      std::string shape = "W";  // appended, not "W" + ...: GCC 12's -Wrestrict misfires on that
      shape += std::to_string(m);
      shape += '_';
      shape += susp.name;
      w(1 + m) = value(shape);
    }
    const Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic> ww = w * w.transpose();
    s.stiffness += value(susp.name + "_k") * ww.cast<WideComplex>();
    s.damping += value(susp.name + "_c") * ww.cast<WideComplex>();
  }
  return s;
}
}  // namespace

TEST_SUITE("truck") {
  // ---- 1. Bare beam: the free–free Euler–Bernoulli frequencies
  // -------------------------------------

  TEST_CASE(
      "bare Euler-Bernoulli beam: eigenvalues of A are ±i ω_n of the free-free beam (rel 1e-9)") {
    const Built b = build(bare_beam(5));
    const ModalAnalysis ma = modal_analysis(b.system.linear());
    // Bounce and pitch momenta (no force on a free beam) and their displacement integrators.
    CHECK(ma.zero_modes.size() == 4);
    REQUIRE(ma.modes.size() == 5);
    const double L = 10.0, m_per_length = 4350.0 / L, EI = 1.05e8;
    for (std::size_t n = 0; n < 5; ++n) {
      const double omega = kBetaL[n] * kBetaL[n] * std::sqrt(EI / (m_per_length * std::pow(L, 4)));
      const std::complex<double> lambda = ma.modes[n].eigenvalue;
      INFO("mode ", n + 1, ": lambda = ", lambda.real(), " + ", lambda.imag(),
           "i, omega_n = ", omega);
      CHECK(ma.modes[n].oscillatory);
      CHECK(std::abs(lambda.real()) <= 1e-9 * omega);  // undamped: imaginary
      CHECK(relative(lambda.imag(), omega) < 1e-9);
      CHECK(relative(ma.modes[n].natural_frequency_hz, omega / (2.0 * kPi)) < 1e-9);
    }
    // 17.494 Hz for the first mode (physics brief §3).
    CHECK(ma.modes[0].natural_frequency_hz == doctest::Approx(17.4944).epsilon(1e-5));
  }

  // ---- 2. Rayleigh beam -------------------------------------------------------------------------

  TEST_CASE(
      "bare Rayleigh beam: the model's frequencies are FreeFreeBeam's (rel 1e-9), below "
      "Euler-Bernoulli") {
    Json j = bare_beam(5);
    j["beam"]["theory"] = "rayleigh";
    j["beam"]["radius_of_gyration"] = 0.5;
    const Built b = build(j);
    const FreeFreeBeam beam = truck_beam(b.spec);
    REQUIRE(beam.modes().size() == 5);
    const ModalAnalysis ma = modal_analysis(b.system.linear());
    CHECK(ma.zero_modes.size() == 4);
    REQUIRE(ma.modes.size() == 5);
    const double L = 10.0, m_per_length = 4350.0 / L, EI = 1.05e8;
    for (std::size_t n = 0; n < 5; ++n) {
      const double omega = beam.modes()[n].omega;
      const double omega_eb =
          kBetaL[n] * kBetaL[n] * std::sqrt(EI / (m_per_length * std::pow(L, 4)));
      const std::complex<double> lambda = ma.modes[n].eigenvalue;
      INFO("mode ", n + 1, ": model ", lambda.imag(), ", FreeFreeBeam ", omega,
           ", Euler-Bernoulli ", omega_eb);
      CHECK(std::abs(lambda.real()) <= 1e-9 * omega);
      CHECK(relative(lambda.imag(), omega) < 1e-9);
      CHECK(lambda.imag() < omega_eb);
    }
  }

  // ---- 3. The shapes' normalisation does not change the physics ---------------------------------

  TEST_CASE(
      "paper spec: normalisations 'length', 'mass', 'end' give the same eigenvalues and "
      "responses") {
    std::vector<Built> built;
    for (const char* normalization : {"length", "mass", "end"}) {
      Json j = paper_spec();
      j["beam"]["normalization"] = normalization;
      built.push_back(build(j));
    }
    // The modal masses differ (4350 kg, 1 kg, ...): the models really are different.
    CHECK(built[1].model.graph.parameter_value("m1").value() ==
          doctest::Approx(1.0).epsilon(1e-12));
    CHECK(built[0].model.graph.parameter_value("m1").value() ==
          doctest::Approx(4350.0).epsilon(1e-12));

    const ModalAnalysis reference = modal_analysis(built[0].system.linear());
    CHECK(zero_eigenvalues(built[0].system.linear()) == 2);
    REQUIRE(reference.modes.size() == 5);  // bounce, pitch and three flexible modes
    const std::vector<std::string> outputs = {"cg.acc", "cab.acc", "cab.disp"};
    const LinearModel& lin0 = built[0].system.linear();
    const FrequencyResponse fr0(lin0);
    for (std::size_t k = 1; k < built.size(); ++k) {
      INFO("normalisation ", to_string(built[k].spec.normalization));
      const ModalAnalysis ma = modal_analysis(built[k].system.linear());
      // Two zero eigenvalues each (the displacement integrators), counted with multiplicity.
      CHECK(zero_eigenvalues(built[k].system.linear()) == 2);
      CHECK(ma.zero_modes.size() == 2);
      REQUIRE(ma.modes.size() == reference.modes.size());
      for (std::size_t i = 0; i < ma.modes.size(); ++i) {
        const std::complex<double> a = reference.modes[i].eigenvalue, e = ma.modes[i].eigenvalue;
        INFO("eigenvalue ", i, ": ", a.real(), " + ", a.imag(), "i vs ", e.real(), " + ", e.imag(),
             "i");
        CHECK(std::abs(a - e) <= 1e-9 * std::abs(a));
      }
      const FrequencyResponse fr(built[k].system.linear());
      const std::size_t in0 = index_of_input(built[0].system, "front_road");
      const std::size_t in = index_of_input(built[k].system, "front_road");
      for (const double f : {0.5, 5.0, 20.0, 50.0}) {
        const Eigen::MatrixXcd h0 = fr0.matrix(f), h = fr.matrix(f);
        for (const std::string& name : outputs) {
          const std::complex<double> a =
              h0(static_cast<Eigen::Index>(index_of_output(built[0].system, name)),
                 static_cast<Eigen::Index>(in0));
          const std::complex<double> e =
              h(static_cast<Eigen::Index>(index_of_output(built[k].system, name)),
                static_cast<Eigen::Index>(in));
          INFO(name, " at ", f, " Hz: ", std::abs(a), " vs ", std::abs(e));
          CHECK(std::abs(a) > 0.0);
          CHECK(std::abs(a - e) <= 1e-8 * std::abs(a));
        }
      }
    }
  }

  // A double zero eigenvalue that rounding returns as a tiny complex pair (±5.8e-14 i here) must
  // still count twice: zeros are recognised before pairs are halved.
  TEST_CASE("modal_analysis lists both zero eigenvalues of the paper model, 'mass' normalisation") {
    Json j = paper_spec();
    j["beam"]["normalization"] = "mass";
    const Built b = build(j);
    REQUIRE(zero_eigenvalues(b.system.linear()) == 2);
    const ModalAnalysis ma = modal_analysis(b.system.linear());
    CHECK(ma.modes.size() == 5);
    CHECK(ma.zero_modes.size() == 2);
  }

  // ---- 4. Kelvin–Voigt damping ------------------------------------------------------------------

  TEST_CASE("damping 'eta': ζ_n/ω_n = η/2 on every mode (rel 1e-9), R_n = η k_n (rel 1e-14)") {
    const double eta = 1e-4;  // [s]: ζ_1 ≈ 0.0055 ... ζ_5 ≈ 0.073
    Json j = bare_beam(5);
    j["damping"] = {{"eta", eta}};
    const Built b = build(j);
    const FreeFreeBeam beam = truck_beam(b.spec);
    const ModalAnalysis ma = modal_analysis(b.system.linear());
    CHECK(ma.zero_modes.size() == 4);
    REQUIRE(ma.modes.size() == 5);
    const double L = 10.0, m_per_length = 4350.0 / L, EI = 1.05e8;
    const auto params = graph_parameters(b.model);
    for (std::size_t n = 0; n < 5; ++n) {
      const Mode& mode = ma.modes[n];
      const double omega = 2.0 * kPi * mode.natural_frequency_hz;  // |λ| = ω_n, damped or not
      const double omega_eb =
          kBetaL[n] * kBetaL[n] * std::sqrt(EI / (m_per_length * std::pow(L, 4)));
      INFO("mode ", n + 1, ": zeta ", mode.damping_ratio, ", omega ", omega);
      CHECK(relative(omega, omega_eb) < 1e-9);
      CHECK(relative(mode.damping_ratio / omega, eta / 2.0) < 1e-9);

      const std::string r_name = "mode" + std::to_string(n + 1) + "_r";
      const auto id = b.model.graph.find_element(r_name);
      REQUIRE(id.has_value());
      const Element& r = b.model.graph.element(*id);
      CHECK(r.kind == ElementKind::kR);
      const double resistance = r.law.expression.evaluate(params);
      const double k_n = beam.modes()[n].modal_stiffness;
      INFO("R = ", resistance, ", eta k_n = ", eta * k_n);
      // η times k_n, which the .bg writes as the expression EI betanL^4 / L^3 (not a number).
      CHECK(relative(resistance, eta * k_n) <= 1e-14);
    }
  }

  TEST_CASE("damping 'zeta1' gives ζ_1 as asked, 'mu_I' with 'E' gives η = μ_I/E") {
    SUBCASE("zeta1") {
      const double zeta1 = 0.02;
      Json j = bare_beam(5);
      j["damping"] = {{"zeta1", zeta1}};
      const Built b = build(j);
      const ModalAnalysis ma = modal_analysis(b.system.linear());
      REQUIRE(ma.modes.size() == 5);
      CHECK(relative(ma.modes[0].damping_ratio, zeta1) < 1e-9);
      // Stiffness-proportional: the higher modes are damped in proportion to ω_n.
      const double w1 = ma.modes[0].natural_frequency_hz;
      for (std::size_t n = 1; n < 5; ++n) {
        CHECK(relative(ma.modes[n].damping_ratio, zeta1 * ma.modes[n].natural_frequency_hz / w1) <
              1e-9);
      }
    }
    SUBCASE("mu_I with E") {
      const double mu_I = 2.1e7, E = 2.1e11;  // [Pa s], [Pa]: η = 1e-4 s
      Json j = bare_beam(5);
      j["damping"] = {{"mu_I", mu_I}, {"E", E}};
      const Built b = build(j);
      CHECK(b.spec.damping.given == TruckSpec::Damping::Given::kMuIWithE);
      CHECK(relative(b.spec.damping.eta, mu_I / E) < 1e-15);
      CHECK(relative(b.model.graph.parameter_value("eta").value(), mu_I / E) < 1e-12);
      const ModalAnalysis ma = modal_analysis(b.system.linear());
      REQUIRE(ma.modes.size() == 5);
      for (const Mode& mode : ma.modes) {
        CHECK(relative(mode.damping_ratio / (2.0 * kPi * mode.natural_frequency_hz),
                       mu_I / E / 2.0) < 1e-9);
      }
    }
  }

  // ---- 5. Rigid frame on two springs: the 2-DOF bounce–pitch closed form ------------------------

  TEST_CASE("rigid frame on two undamped springs: bounce-pitch frequencies of M^-1 K (rel 1e-9)") {
    Json j = paper_spec();
    j["beam"]["modes"] = 0;
    j["beam"]["cg"] = 5.0;
    j["suspensions"][0]["c"] = 0.0;
    j["suspensions"][1]["c"] = 0.0;
    j.erase("loads");
    const Built b = build(j);
    // Bounce, pitch, two springs and the two displacement integrators.
    CHECK(b.system.states().size() == 6);
    const ModalAnalysis ma = modal_analysis(b.system.linear());
    CHECK(ma.zero_modes.size() == 2);  // the integrators bounce_disp, pitch_disp
    REQUIRE(ma.modes.size() == 2);

    // M ẍ + K x = 0 with x = (heave at cg, pitch), a_j = x_j − cg; det(K − ω² M) = 0 gives
    // M J ω⁴ − (K11 J + K22 M) ω² + det K = 0.
    const double mass = 4350.0, J = 24000.0, cg = 5.0;
    const double k1 = 375e3, k2 = 870e3, a1 = 2.95 - cg, a2 = 5.75 - cg;
    const double K11 = k1 + k2, K12 = k1 * a1 + k2 * a2, K22 = k1 * a1 * a1 + k2 * a2 * a2;
    const double p = (K11 * J + K22 * mass) / (mass * J);
    const double q = (K11 * K22 - K12 * K12) / (mass * J);
    const double root = std::sqrt(p * p - 4.0 * q);
    const double w2_high = (p + root) / 2.0;
    const double w2_low = q / w2_high;  // the product of the roots is q: no cancellation
    const std::array<double, 2> omega = {std::sqrt(w2_low), std::sqrt(w2_high)};
    MESSAGE("2-DOF bounce-pitch: ", omega[0] / (2 * kPi), " Hz and ", omega[1] / (2 * kPi), " Hz");
    for (std::size_t i = 0; i < 2; ++i) {
      const std::complex<double> lambda = ma.modes[i].eigenvalue;
      INFO("mode ", i, ": lambda = ", lambda.real(), " + ", lambda.imag(), "i, omega = ", omega[i]);
      CHECK(ma.modes[i].oscillatory);
      CHECK(std::abs(lambda.real()) <= 1e-9 * omega[i]);
      CHECK(relative(lambda.imag(), omega[i]) < 1e-9);
    }
  }

  // ---- 6. The generator
  // ---------------------------------------------------------------------------

  TEST_CASE(
      "generator: deterministic, models/truck/paper.bg is current, the expected inputs and "
      "outputs") {
    const std::string paper = read_file(kPaperJson);
    const std::string once = generate_truck_model(parse_truck_spec(paper, kPaperJson));
    const std::string twice = generate_truck_model(parse_truck_spec(paper, kPaperJson));
    CHECK(once == twice);

    const std::string generated = generate_truck_model(load_truck_spec(kPaperJson));
    const std::string committed = read_file(kPaperBg);
    CHECK_MESSAGE(
        generated == committed,
        "models/truck/paper.bg is stale (it differs from what models/truck/paper.json generates); "
        "regenerate it with `bgsim beam models/truck/paper.json -o models/truck/paper.bg`");

    CHECK(generated.find("\ninput front = rate(road)\n") != std::string::npos);
    CHECK(generated.find("\ninput rear = delay(front, rear_lag / speed)\n") != std::string::npos);
    CHECK(generated.find("\nparam rear_lag = x_rear - x_front [m]") != std::string::npos);

    const Built b = build(paper);
    std::set<std::string> outputs;
    for (const auto& o : b.model.outputs) outputs.insert(o.name);
    for (const char* name : {"cg.acc", "cg.vel", "cg.disp", "cab.acc", "cab.vel", "cab.disp",
                             "pitch.acc", "bounce.acc", "mode1.acc", "mode2.acc", "mode3.acc"}) {
      INFO("output ", name);
      CHECK(outputs.count(name) == 1);
      (void)index_of_output(b.system, name);  // and the derived system has it
    }
    CHECK(outputs.size() == 11);
    std::set<std::string> inputs;
    for (const auto& in : b.system.inputs()) inputs.insert(in.name);
    CHECK(inputs == std::set<std::string>{"front_road", "rear_road", "dead"});
    // 4 rigid (bounce, pitch and their integrators), 2 per flexible mode, one spring per
    // suspension.
    CHECK(b.system.states().size() == 4 + 2 * 3 + 2);
  }

  TEST_CASE("generator: unsprung_mass with tyre_k adds a wheel mass and a tyre spring per axle") {
    Json j = paper_spec();
    j["suspensions"][0]["unsprung_mass"] = 50.0;
    j["suspensions"][0]["tyre_k"] = 1.2e6;
    j["suspensions"][1]["unsprung_mass"] = 50.0;
    j["suspensions"][1]["tyre_k"] = 1.2e6;
    j["suspensions"][1]["tyre_c"] = 500.0;
    const Built b = build(j);
    const std::set<std::string> states = state_names(b.system);
    for (const char* name :
         {"p_front_wheel_mass", "q_front_tyre_spring", "p_rear_wheel_mass", "q_rear_tyre_spring",
          "q_front_spring", "q_rear_spring", "p_bounce", "p_pitch", "p_mode1", "q_mode3_k"}) {
      INFO("state ", name);
      CHECK(states.count(name) == 1);
    }
    CHECK(b.system.states().size() == 4 + 2 * 3 + 2 + 4);
    // Both axles come from one wheel_suspension submodel; without tyre_c the tyre damper is 0.
    CHECK(b.model.graph.find_element("rear_tyre_damper").has_value());
    CHECK(b.system.parameter_values().at("front_ct") == 0.0);
    CHECK(b.system.parameter_values().at("rear_ct") > 0.0);
    // On springs and dampers every nonzero eigenvalue is damped.
    const ModalAnalysis ma = modal_analysis(b.system.linear());
    CHECK(ma.zero_modes.size() == 2);
    for (const Mode& m : ma.modes) CHECK(m.eigenvalue.real() < 0.0);
  }

  // ---- 7. Spec errors
  // -----------------------------------------------------------------------------

  TEST_CASE("spec errors name the key") {
    SUBCASE("unknown key, with a suggestion") {
      Json j = bare_beam();
      j["beam"]["lenght"] = 10.0;
      const std::string e = spec_error(j);
      CHECK_MESSAGE(
          e.find("beam: unknown key 'lenght'; did you mean 'length'?") != std::string::npos, e);
    }
    SUBCASE("missing required key") {
      Json j = bare_beam();
      j["beam"].erase("EI");
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("beam: missing required key 'EI'") != std::string::npos, e);
    }
    SUBCASE("wrong type") {
      Json j = bare_beam();
      j["beam"]["EI"] = "stiff";
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("spec.json: beam.EI: expected a number") != std::string::npos, e);
      j = bare_beam();
      j["suspensions"] = Json::object();
      const std::string e2 = spec_error(j);
      CHECK_MESSAGE(e2.find("suspensions: expected an array") != std::string::npos, e2);
      j = bare_beam();
      j["beam"]["modes"] = 2.5;
      const std::string e3 = spec_error(j);
      CHECK_MESSAGE(e3.find("beam.modes: expected an integer") != std::string::npos, e3);
      // A value quoted in a message is cut to a line's worth (a megabyte of it was quoted whole).
      j = bare_beam();
      j["beam"]["EI"] = std::string(1 << 20, 'x');
      const std::string e4 = spec_error(j);
      CHECK_MESSAGE(e4 == "spec.json: beam.EI: expected a number, got \"" + std::string(56, 'x') +
                             "...",
                    e4);
    }
    SUBCASE("nesting past kMaxJsonDepth is refused at the bracket, before parsing") {
      // 10⁵ levels overflowed the stack (SIGSEGV) when a message quoted the value.
      const std::string deep = "{\"name\": " + std::string(100000, '[') + std::string(100000, ']') + "}";
      CHECK(spec_error(deep) == "spec.json:1:109: error: invalid JSON: nested more than 100 levels deep");
      // Brackets inside strings are text, not nesting.
      const std::string quoted = "{\"name\": \"" + std::string(500, '[') + "\"}";
      CHECK(spec_error(quoted).find("nested") == std::string::npos);
      CHECK(json_depth_error(std::string(100, '[') + std::string(100, ']'), "f").empty());
    }
    SUBCASE("extra_ritz_shapes: Rayleigh only, an integer 0 to 100, the size of the basis") {
      Json j = bare_beam();
      j["beam"]["extra_ritz_shapes"] = 4;
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("beam.extra_ritz_shapes: sets the Rayleigh-Ritz basis: only with "
                           "theory 'rayleigh'") != std::string::npos,
                    e);
      j["beam"]["theory"] = "rayleigh";
      j["beam"]["radius_of_gyration"] = 0.5;
      j["beam"]["extra_ritz_shapes"] = 101;
      const std::string e2 = spec_error(j);
      CHECK_MESSAGE(
          e2.find("beam.extra_ritz_shapes: expected an integer from 0 to 100") != std::string::npos,
          e2);
      j["beam"]["extra_ritz_shapes"] = 4;
      const TruckSpec spec = parse_truck_spec(j.dump(), "spec.json");
      CHECK(spec.beam.extra_ritz_shapes == 4);
      CHECK(truck_beam(spec).coefficients().rows() == 2 + 5 + 4);  // rigid, kept, extra
      j["outputs"] = Json::array({{{"name", "cab"}, {"x", 1.0}}});
      CHECK(generate_truck_model(parse_truck_spec(j.dump(), "spec.json"))
                .find("the Euler-Bernoulli shapes phi_1 .. phi_9 (below)") != std::string::npos);
    }
    SUBCASE("two ways of giving the damping at once") {
      Json j = bare_beam();
      j["damping"] = {{"eta", 1e-4}, {"zeta1", 0.02}};
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("damping: give exactly one of") != std::string::npos, e);
    }
    SUBCASE("unsprung_mass without tyre_k") {
      Json j = paper_spec();
      j["suspensions"][1]["unsprung_mass"] = 50.0;
      const std::string e = spec_error(j);
      CHECK_MESSAGE(
          e.find("suspensions[1]: 'unsprung_mass' and 'tyre_k' go together") != std::string::npos,
          e);
    }
    SUBCASE("a point off the beam") {
      Json j = paper_spec();
      j["outputs"][1]["x"] = 10.5;
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("outputs[1].x: must lie on the beam") != std::string::npos, e);
      j = paper_spec();
      j["suspensions"][0]["x"] = -0.1;
      const std::string e2 = spec_error(j);
      CHECK_MESSAGE(e2.find("suspensions[0].x: must lie on the beam") != std::string::npos, e2);
    }
    SUBCASE("duplicate names") {
      Json j = paper_spec();
      j["outputs"][1]["name"] = "front";
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("outputs[1].name: the name 'front' is used twice") != std::string::npos,
                    e);
    }
    SUBCASE("reserved names") {
      // f_b1, e_b3, q_x: the names of the system's own variables (fuzz: beam_fuzz-name-bond-variable)
      for (const char* name : {"pitch", "mode2", "speed", "f_b1", "e_b3", "q_x", "der_p"}) {
        Json j = paper_spec();
        j["outputs"][0]["name"] = name;
        const std::string e = spec_error(j);
        CHECK_MESSAGE(
            e.find(std::string("outputs[0].name: '") + name + "' is reserved") != std::string::npos,
            e);
      }
    }
    SUBCASE("invalid JSON gives file:line:col") {
      // The stray '@' is on line 3, column 3.
      const std::string e = spec_error(std::string("{\n  \"name\": \"t\",\n  @\n}\n"));
      CHECK_MESSAGE(e.find("spec.json:3:3: error: invalid JSON") != std::string::npos, e);
    }
    SUBCASE("a number past double's range is located, not an uncaught exception") {
      const std::string e =
          spec_error(std::string("{\n  \"name\": \"t\",\n  \"beam\": {\"EI\": 1e400}\n}\n"));
      CHECK_MESSAGE(
          e.find("spec.json:3:18: error: invalid JSON: number overflow parsing '1e400'") !=
              std::string::npos,
          e);
    }
    SUBCASE("parameters whose modes overflow are refused, not written as nan") {
      Json j = paper_spec();
      j["beam"]["EI"] = 1e308;
      j["beam"]["mass"] = 1e-308;
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("flexible mode 1 of the beam") != std::string::npos, e);
      CHECK_MESSAGE(e.find("not finite positive numbers") != std::string::npos, e);
      j = paper_spec();
      j["damping"] = {{"eta", 1e300}};
      const std::string e2 = spec_error(j);
      CHECK_MESSAGE(e2.find("the spec's numbers overflow") != std::string::npos, e2);
    }
    SUBCASE("what the generated model would refuse is refused in the spec (found by the fuzzer)") {
      Json j = paper_spec();
      j["simulation"]["solver"] = "cvkde-bdf";
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("simulation.solver: unknown solver 'cvkde-bdf'") != std::string::npos,
                    e);
      j = paper_spec();
      j["road"]["harmonics"] = 1500000;
      const std::string e2 = spec_error(j);
      CHECK_MESSAGE(e2.find("road.harmonics") != std::string::npos, e2);
      j = paper_spec();
      j["road"]["n_min"] = 2;
      j["road"]["n_max"] = 1;
      const std::string e3 = spec_error(j);
      CHECK_MESSAGE(e3.find("n_min") != std::string::npos, e3);
      j = paper_spec();
      j["road"]["waviness"] = 0;
      const std::string e4 = spec_error(j);
      CHECK_MESSAGE(e4.find("waviness") != std::string::npos, e4);
    }
    SUBCASE("a line break in the name cannot end the comment it is written in") {
      Json j = paper_spec();
      j["name"] = "paper\nparam evil = 1 [kg]\n#";
      const std::string e = spec_error(j);
      CHECK_MESSAGE(e.find("name: a control character") != std::string::npos, e);
    }
  }

  // ---- 8. Output point velocity -----------------------------------------------------------------

  TEST_CASE("cab.vel is bounce + arm pitch + Σ W_n(x_cab) U̇_n at random states (rel 1e-14)") {
    std::mt19937_64 rng(20240611);
    std::uniform_real_distribution<double> uniform(-1.0, 1.0);
    for (const std::string normalization : {"length", "mass", "end"}) {
      for (const std::string theory : {"euler-bernoulli", "rayleigh"}) {
        Json j = paper_spec();
        j["beam"]["normalization"] = normalization;
        j["beam"]["theory"] = theory;
        j["beam"]["radius_of_gyration"] = 0.3;
        const Built b = build(j);
        const FreeFreeBeam beam = truck_beam(b.spec);
        const EquationSystem& s = b.system;
        const auto out = static_cast<Eigen::Index>(index_of_output(s, "cab.vel"));
        const LinearModel& lin = s.linear();
        const double x_cab = 3.0, cg = 5.0, mass = 4350.0, J = 24000.0;
        for (int trial = 0; trial < 5; ++trial) {
          Eigen::VectorXd x(static_cast<Eigen::Index>(s.states().size()));
          Eigen::VectorXd u(static_cast<Eigen::Index>(s.inputs().size()));
          for (Eigen::Index i = 0; i < x.size(); ++i) x(i) = 1e3 * uniform(rng);
          for (Eigen::Index i = 0; i < u.size(); ++i) u(i) = uniform(rng);
          auto state = [&](const std::string& name) {
            return x(static_cast<Eigen::Index>(test::state_index(s, name)));
          };
          // Velocities are momentum over inertia: bounce, pitch about the cg, each flexible mode,
          // with the shapes and modal masses of FreeFreeBeam (the .bg writes them as expressions).
          double exact = state("p_bounce") / mass + (x_cab - cg) * state("p_pitch") / J;
          double scale =
              std::abs(state("p_bounce") / mass) + std::abs((x_cab - cg) * state("p_pitch") / J);
          for (const FlexibleMode& m : beam.modes()) {
            const double p = state("p_mode" + std::to_string(m.index));
            const double w = beam.shape(m.index, x_cab);
            exact += w * p / m.modal_mass;
            scale += std::abs(w * p / m.modal_mass);
          }
          Eigen::VectorXd xdot, y;
          s.evaluate(x, u, 0.0, xdot, &y);
          const double linear = lin.C.row(out).dot(x) + lin.D.row(out).dot(u);
          INFO(normalization, " ", theory, " trial ", trial, ": evaluate ", y(out), ", C x + D u ",
               linear, ", expected ", exact, ", error ", (y(out) - exact) / scale,
               " of the sum of |terms|");
          CHECK(std::abs(y(out) - exact) <= 1e-14 * scale);
          CHECK(std::abs(linear - exact) <= 1e-14 * scale);
        }
      }
    }
  }

  // ---- 9. Modal accuracy with many modes (issue 13) ---------------------------------------------
  // A's rows mix stiffnesses up to 10¹³ N/m with reciprocal masses of 10⁻⁴/kg; unbalanced, the
  // eigen-solve lost the small eigenvalues (relative error 2e-2 on 20 modes). Balanced and
  // refined, every frequency and damping ratio is within 1e-9 of the closed form.

  TEST_CASE("20 and 40 flexible modes, bare beam: f_n and ζ_n = η ω_n / 2 (rel 1e-9)") {
    for (const int count : {20, 40}) {
      for (const double eta : {0.0, 1e-5}) {  // 1e-5 s: ζ_1 = 5.5e-4 ... ζ_40 = 0.40
        Json j = bare_beam(count);
        j["damping"] = {{"eta", eta}};
        const Built b = build(j);
        const ModalAnalysis ma = modal_analysis(b.system.linear());
        CHECK(ma.zero_modes.size() == 4);
        REQUIRE(ma.modes.size() == static_cast<std::size_t>(count));
        double worst_f = 0.0, worst_zeta = 0.0;
        for (int n = 1; n <= count; ++n) {
          const Mode& mode = ma.modes[static_cast<std::size_t>(n - 1)];
          const auto omega = static_cast<double>(beam_omega(n, 10.0L, 4350.0L, 1.05e8L));
          const double zeta = eta * omega / 2.0;
          INFO(count, " modes, eta ", eta, ", mode ", n, ": f ", mode.natural_frequency_hz, " vs ",
               omega / (2 * kPi), ", zeta ", mode.damping_ratio, " vs ", zeta);
          CHECK(mode.oscillatory);
          const double ef = relative(mode.natural_frequency_hz, omega / (2.0 * kPi));
          CHECK(ef < 1e-9);
          worst_f = std::max(worst_f, ef);
          if (eta == 0.0) {
            CHECK(std::abs(mode.damping_ratio) < 1e-12);
            worst_zeta = std::max(worst_zeta, std::abs(mode.damping_ratio));
          } else {
            const double ez = relative(mode.damping_ratio, zeta);
            CHECK(ez < 1e-9);
            worst_zeta = std::max(worst_zeta, ez);
          }
        }
        MESSAGE(count, " modes, eta = ", eta, ": worst relative error of f_n ", worst_f,
                ", of zeta_n ", worst_zeta, std::string(eta == 0.0 ? " (absolute)" : ""));
      }
    }
  }

  TEST_CASE("20 and 40 flexible modes on the paper's suspensions: f and ζ are roots of det Q(λ)") {
    std::size_t index = 0;
    for (const int count : {6, 10, 20, 40}) {
      if (!test::in_sample(index++, 2)) continue;  // sanitized: 6 and 20 modes
      for (const double eta : {0.0, 1e-5}) {
        Json j = paper_spec();
        j["beam"]["modes"] = count;
        j["damping"] = {{"eta", eta}};
        const Built b = build(j);
        const SecondOrder q = second_order(b);
        const ModalAnalysis ma = modal_analysis(b.system.linear());
        CHECK(ma.zero_modes.size() == 2);  // the displacement integrators
        REQUIRE(ma.modes.size() == static_cast<std::size_t>(count + 2));
        std::vector<WideComplex> roots;
        double worst_f = 0.0, worst_zeta = 0.0;
        for (const Mode& mode : ma.modes) {
          REQUIRE(mode.oscillatory);
          const WideComplex root = q.root(WideComplex(mode.eigenvalue));
          for (const WideComplex& other : roots) {
            // Every computed eigenvalue leads to its own root: none is missing.
            CHECK(std::abs(root - other) > 1e-6L * std::abs(root));
          }
          roots.push_back(root);
          const double f = static_cast<double>(std::abs(root)) / (2.0 * kPi);
          const double zeta = static_cast<double>(-root.real() / std::abs(root));
          INFO(count, " modes, eta ", eta, ": f ", mode.natural_frequency_hz, " vs ", f, ", zeta ",
               mode.damping_ratio, " vs ", zeta);
          const double ef = relative(mode.natural_frequency_hz, f);
          const double ez = relative(mode.damping_ratio, zeta);
          CHECK(ef < 1e-9);
          CHECK(ez < 1e-9);
          worst_f = std::max(worst_f, ef);
          worst_zeta = std::max(worst_zeta, ez);
        }
        MESSAGE(count, " modes on suspensions, eta = ", eta, ": worst relative error of f ",
                worst_f, ", of zeta ", worst_zeta);
      }
    }
  }

  // The response path shares the balancing: the dense LU of (sI − A) had an error of 2.6e-10 of
  // |H| at 5 kHz (3 to 40 modes) unbalanced; balanced, 4e-14.
  TEST_CASE(
      "FrequencyResponse, 3 to 40 modes: cab.disp / front_road is c_cabᵀ Q(jω)⁻¹ w_front "
      "(k + jω c)/(jω) (rel 1e-12)") {
    for (const int count : {3, 20, 40}) {
      const Built b = build([&] {
        Json j = paper_spec();
        j["beam"]["modes"] = count;
        return j;
      }());
      const SecondOrder q = second_order(b);
      const auto p = b.system.parameter_values();
      const auto n = static_cast<Eigen::Index>(2 + count);
      // The front axle's and the cab's coordinates: (1, arm, W_n(x)).
      WideMatrix w(n, 1), c(n, 1);
      w(0) = c(0) = 1.0L;
      w(1) = p.at("front_arm");
      c(1) = p.at("cab_arm");
      for (int m = 1; m <= count; ++m) {
        std::string shape = "W";
        shape += std::to_string(m);
        w(1 + m) = p.at(shape + "_front");
        c(1 + m) = p.at(shape + "_cab");
      }
      const FrequencyResponse fr(b.system.linear());
      const auto in = static_cast<Eigen::Index>(index_of_input(b.system, "front_road"));
      const auto out = static_cast<Eigen::Index>(index_of_output(b.system, "cab.disp"));
      double worst = 0.0;
      for (const double f : {0.3, 1.0, 3.0, 17.5, 48.2, 100.0, 1000.0, 5000.0}) {
        // The road velocity V drives the axle through its spring and damper: the force on the
        // frame is (k/s + c) V along w_front.
        const WideComplex s(0.0L, 2.0L * std::numbers::pi_v<long double> * f);
        const WideComplex gain = static_cast<long double>(p.at("front_k")) / s +
                                 static_cast<long double>(p.at("front_c"));
        const WideMatrix x = Eigen::PartialPivLU<WideMatrix>(q.q(s)).solve(w * gain);
        const WideComplex exact = (c.transpose() * x)(0, 0);
        const WideComplex got(fr.matrix(f)(out, in));
        const auto e = static_cast<double>(std::abs(got - exact) / std::abs(exact));
        INFO(count, " modes at ", f, " Hz: |H| ", static_cast<double>(std::abs(got)), " vs ",
             static_cast<double>(std::abs(exact)));
        CHECK(e < 1e-12);
        worst = std::max(worst, e);
      }
      MESSAGE(count, " modes: worst relative error of H(cab.disp, front_road) ", worst);
    }
  }

  // The issue's "done when": the command itself, on models it generated, to 1e-9.
  TEST_CASE("bgsim beam + bgsim modes --json, 40 modes: the closed form and det Q(λ) = 0 (1e-9)") {
    const std::filesystem::path dir =
        std::filesystem::temp_directory_path() /
        ("bondgraph_truck_modes_" + std::to_string(std::random_device{}()));
    std::filesystem::create_directories(dir);
    // Runs `bgsim beam` on the spec, then `bgsim modes --json` on the model it wrote.
    auto modes = [&](const Json& spec, const std::string& name) {
      const std::string json = (dir / (name + ".json")).string();
      const std::string bg = (dir / (name + ".bg")).string();
      const std::string result = (dir / (name + ".modes.json")).string();
      std::ofstream(json) << spec.dump();
      REQUIRE(bgsim::beam_command({json, "-o", bg, "--quiet"}) == 0);
      REQUIRE(bgsim::modes_command({bg, "--json", "-o", result}) == 0);
      return Json::parse(read_file(result));
    };

    SUBCASE("bare beam, eta = 1e-5 s: f_n and zeta_n = eta omega_n / 2") {
      Json spec = bare_beam(40);
      spec["damping"] = {{"eta", 1e-5}};
      const Json m = modes(spec, "bare40");
      REQUIRE(m["modes"].size() == 40);
      CHECK(m["zero_modes"].size() == 4);
      for (int n = 1; n <= 40; ++n) {
        const Json& mode = m["modes"][static_cast<std::size_t>(n - 1)];
        const auto omega = static_cast<double>(beam_omega(n, 10.0L, 4350.0L, 1.05e8L));
        INFO("mode ", n, ": ", mode.dump());
        CHECK(relative(mode["frequency_hz"].get<double>(), omega / (2.0 * kPi)) < 1e-9);
        CHECK(relative(mode["damping_ratio"].get<double>(), 1e-5 * omega / 2.0) < 1e-9);
      }
    }
    SUBCASE("the paper's truck with 40 modes: every (f, zeta) a root of det Q") {
      Json spec = paper_spec();
      spec["beam"]["modes"] = 40;
      const Json m = modes(spec, "paper40");
      const SecondOrder q = second_order(build(spec));
      REQUIRE(m["modes"].size() == 42);
      CHECK(m["zero_modes"].size() == 2);
      std::vector<WideComplex> roots;
      for (const Json& mode : m["modes"]) {
        const WideComplex lambda(mode["eigenvalue"][0].get<double>(),
                                 mode["eigenvalue"][1].get<double>());
        const WideComplex root = q.root(lambda);
        for (const WideComplex& other : roots)
          CHECK(std::abs(root - other) > 1e-6L * std::abs(root));
        roots.push_back(root);
        INFO(mode.dump());
        CHECK(relative(mode["frequency_hz"].get<double>(),
                       static_cast<double>(std::abs(root)) / (2.0 * kPi)) < 1e-9);
        CHECK(relative(mode["damping_ratio"].get<double>(),
                       static_cast<double>(-root.real() / std::abs(root))) < 1e-9);
      }
    }
    std::filesystem::remove_all(dir);
  }

}  // TEST_SUITE("truck")

namespace {

// The paper's beam as 40 consistent-mass Euler–Bernoulli elements on its two suspensions (springs
// to a fixed ground, undamped), each attached at its x through the Hermite shape functions of the
// element there: a 0-junction whose flow is Σ N_i v_i over the element's four nodal velocities,
// one TF of modulus N_i per node variable, and the spring on a 1-junction of that flow.
std::vector<double> fe_truck_frequencies(const TruckSpec& spec, int elements, std::size_t count) {
  const double length = spec.beam.length;
  const double l = length / elements;
  BondGraphBuilder b;
  FeBeamOptions o;
  o.elements = elements;
  o.length = Expr(length);
  o.EI = Expr(spec.beam.EI);
  o.mass_per_length = Expr(spec.beam.mass / length);
  o.prefix = "B";
  add_fe_beam(b, o);
  for (const TruckSpec::Suspension& s : spec.suspensions) {
    const int e = std::min(elements - 1, static_cast<int>(std::floor(s.x / l + 1e-12)));
    const double xi = s.x / l - e;
    const std::array<double, 4> shape{1 - 3 * xi * xi + 2 * xi * xi * xi,
                                      l * (xi - 2 * xi * xi + xi * xi * xi),
                                      3 * xi * xi - 2 * xi * xi * xi, l * (xi * xi * xi - xi * xi)};
    const std::vector<std::string> left = fe_beam_node_junctions(o, e);
    const std::vector<std::string> right = fe_beam_node_junctions(o, e + 1);
    const std::array<std::string, 4> node{left[0], left[1], right[0], right[1]};
    const std::string point = s.name + "_point", spring = s.name + "_spring";
    b.add_junction(point, ElementKind::kZero).add_junction(s.name, ElementKind::kOne);
    b.add_storage_or_r(spring, ElementKind::kC, ConstitutiveLaw::linear(Expr(1.0 / s.k)));
    b.add_bond(point, s.name).add_bond(s.name, spring);
    for (std::size_t i = 0; i < 4; ++i) {
      if (std::abs(shape[i]) < 1e-14) continue;  // at a node: the other shapes vanish there
      const std::string tf = s.name + "_N" + std::to_string(i + 1);
      b.add_element(tf, ElementKind::kTF, Expr(shape[i]));
      b.add_bond(node[i], tf).add_bond(tf, point);
    }
  }
  const BondGraph g = b.build();
  const EquationSystem s = derive_equations(g, assign_causality(g), {});
  std::vector<double> out;
  for (const Mode& m : modal_analysis(s.linear()).modes) {
    if (m.oscillatory && m.natural_frequency_hz > 0.1 && out.size() < count)
      out.push_back(m.natural_frequency_hz);
  }
  REQUIRE(out.size() == count);
  return out;
}

std::vector<double> modal_truck_frequencies(const Json& spec, std::size_t count) {
  const Built t = build(spec);
  std::vector<double> out;
  for (const Mode& m : modal_analysis(t.system.linear()).modes) {
    if (m.oscillatory && m.natural_frequency_hz > 0.1 && out.size() < count)
      out.push_back(m.natural_frequency_hz);
  }
  REQUIRE(out.size() == count);
  return out;
}

}  // namespace

// Sanitized runs skip it: the FE beams of 20 and 40 elements run 40 s there, and the field tests
// reach the same code on smaller meshes.
TEST_CASE("Truck: the FE beam on the paper's suspensions against the modal truck of 3 modes" *
          doctest::skip(test::kSanitized)) {
  std::ifstream in(std::filesystem::path(BONDGRAPH_SOURCE_DIR) / "models" / "truck" / "paper.json");
  Json paper = Json::parse(in);
  for (Json& s : paper["suspensions"]) s["c"] = 0.0;  // undamped: Ritz bounds hold
  paper["loads"] = Json::array();
  // The uniform beam's own pitch inertia about its centre, m'L³/12 = 36 250 kg m², for the
  // like-for-like comparison (the paper gives J = 24 000 kg m² on its own).
  const double uniform_j = 4350.0 * 100.0 / 12.0;
  paper["beam"]["pitch_inertia"] = uniform_j;
  const TruckSpec spec = parse_truck_spec(paper.dump(), "paper.json");
  const std::vector<double> fe = fe_truck_frequencies(spec, 40, 5);
  const std::vector<double> fe20 = fe_truck_frequencies(spec, 20, 5);
  Json modal3 = paper, modal8 = paper;
  modal3["beam"]["modes"] = 3;
  modal8["beam"]["modes"] = 8;
  const std::vector<double> m3 = modal_truck_frequencies(modal3, 5);
  const std::vector<double> m8 = modal_truck_frequencies(modal8, 5);
  // The reference: the FE frequencies extrapolated to a zero element size (Richardson, h⁴),
  // f40 − (f20 − f40)/15; the mesh error of f40 itself is 1e-6–4e-6 in the flexible modes,
  // more than the truncation of the modal truck there.
  std::vector<double> ref(5);
  for (std::size_t k = 0; k < 5; ++k) ref[k] = fe[k] - (fe20[k] - fe[k]) / 15.0;
  for (std::size_t k = 0; k < 5; ++k) {
    CAPTURE(k);
    MESSAGE("mode " << k + 1 << ": FE 20/40 elements " << fe20[k] << " / " << fe[k]
                    << " Hz, extrapolated " << ref[k] << " Hz; modal truck 3 modes " << m3[k]
                    << " Hz (" << (m3[k] / ref[k] - 1.0) << "), 8 modes " << m8[k] << " Hz ("
                    << (m8[k] / ref[k] - 1.0) << ")");
    CHECK(std::abs(fe[k] / ref[k] - 1.0) < 5e-6);
    // Both are Ritz approximations of the same beam: the modal truck's truncation can only
    // raise a frequency, and keeping more modes brings it down towards the beam's.
    CHECK(m3[k] >= ref[k] * (1.0 - 2e-7));
    CHECK(m8[k] >= ref[k] * (1.0 - 2e-7));
    CHECK(m8[k] - ref[k] <= m3[k] - ref[k] + 2e-7 * ref[k]);
  }
  // Truncation to 3 flexible modes: within 2e-4 here (the rigid modes, which the flexible ones
  // the truncation drops would soften), and 8 modes within 2e-5.
  for (std::size_t k = 0; k < 5; ++k) {
    CHECK(m3[k] / ref[k] - 1.0 < 2e-4);
    CHECK(m8[k] / ref[k] - 1.0 < 2e-5);
  }
  // With the paper's J the pitch mode of the modal truck moves (J is an input of its own there,
  // not the uniform beam's m'L³/12): the rigid modes differ from the FE beam's by far more than
  // the truncation does.
  Json given = modal3;
  given["beam"]["pitch_inertia"] = 24000.0;
  const std::vector<double> mj = modal_truck_frequencies(given, 5);
  MESSAGE("with the paper's J = 24 000 kg m²: rigid modes " << mj[0] << ", " << mj[1]
                                                           << " Hz against the FE beam's "
                                                           << fe[0] << ", " << fe[1] << " Hz");
  CHECK(std::max(std::abs(mj[0] / fe[0] - 1.0), std::abs(mj[1] / fe[1] - 1.0)) >
        10.0 * std::max(std::abs(m3[0] / fe[0] - 1.0), std::abs(m3[1] / fe[1] - 1.0)));
}
