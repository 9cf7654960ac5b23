// Multiport fields (C-, I- and R-fields) through the C++ builder API. Each model is checked
// against a truth set up here, independently of the library's derivation: the same system
// written with one-port elements (related by a coordinate change derived by hand), state
// equations written by hand, a block inversion done by hand, an energy function and its gradient
// coded here, and the Euler–Bernoulli closed forms for the finite-element beam.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <fstream>
#include <map>
#include <numbers>
#include <random>
#include <sstream>

#include <Eigen/Eigenvalues>
#include <nlohmann/json.hpp>

#include "bondgraph/analysis.hpp"
#include "bondgraph/beam.hpp"
#include "bondgraph/export.hpp"
#include "bondgraph/fe_beam.hpp"
#include "bondgraph/linearize.hpp"
#include "test_util.hpp"

using namespace bondgraph;
using bondgraph::test::derive;
using bondgraph::test::sym;

namespace {

using Matrix = std::vector<std::vector<Expr>>;

// "m" and 2 → "m2" (not "m" + std::to_string(2): g++ 12 warns falsely, -Wrestrict, on that).
std::string numbered(std::string prefix, int k) {
  prefix += std::to_string(k);
  return prefix;
}
using Form = FieldLaw::Form;

// max |a − b| relative to max(1, max |a|, max |b|).
double relative_difference(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  REQUIRE(a.rows() == b.rows());
  REQUIRE(a.cols() == b.cols());
  if (a.size() == 0) return 0.0;
  const double scale = std::max({1.0, a.cwiseAbs().maxCoeff(), b.cwiseAbs().maxCoeff()});
  return (a - b).cwiseAbs().maxCoeff() / scale;
}

// The realisations f and p are one system in the coordinates x_f = T x_p: A, B, C, D to 1e-12.
void check_same_system(const LinearModel& f, const LinearModel& p, const Eigen::MatrixXd& t) {
  CHECK(relative_difference(f.A * t, t * p.A) <= 1e-12);
  CHECK(relative_difference(f.B, t * p.B) <= 1e-12);
  CHECK(relative_difference(f.C * t, p.C) <= 1e-12);
  CHECK(relative_difference(f.D, p.D) <= 1e-12);
}

using test::state_index;

// The largest relative change of `energy` along a simulation of the unforced system `s` from
// `x0` (Adams, rtol 1e-12); `visit` sees the state at every output time.
double energy_drift(const EquationSystem& s, const Eigen::VectorXd& x0, double t_end, double dt,
                    double atol, const std::function<double(const Eigen::VectorXd&)>& energy,
                    const std::function<void(const Eigen::VectorXd&)>& visit = {}) {
  SimulationOptions opt;
  opt.t_end = t_end;
  opt.dt = dt;
  opt.rtol = 1e-12;
  opt.atol = atol;
  opt.solver = Solver::kCvodeAdams;
  opt.max_steps = 1000000;
  opt.x0.assign(x0.data(), x0.data() + x0.size());
  const SimulationResult r = simulate(s, [](double, std::span<double>) {}, opt);
  REQUIRE(r.ok);
  const double h0 = energy(x0);
  double drift = 0.0;
  Eigen::VectorXd x(x0.size());
  for (std::size_t t = 0; t < r.time.size(); ++t) {
    for (Eigen::Index i = 0; i < x.size(); ++i) x[i] = r.columns[static_cast<std::size_t>(i)][t];
    drift = std::max(drift, std::abs(energy(x) - h0) / h0);
    if (visit) visit(x);
  }
  return drift;
}

// The error messages of a build that must fail.
std::vector<std::string> build_errors(const BondGraphBuilder& b) {
  std::vector<std::string> out;
  for (const Diagnostic& d : b.check()) {
    if (d.severity == Severity::kError) out.push_back(d.message);
  }
  return out;
}
std::vector<std::string> build_warnings(const BondGraphBuilder& b) {
  std::vector<std::string> out;
  for (const Diagnostic& d : b.check()) {
    if (d.severity == Severity::kWarning) out.push_back(d.message);
  }
  return out;
}

// Two masses, a damper on the first, a force on the second; springs k1 (ground to mass 1) and
// k2 (mass 1 to mass 2). `field`: the springs as one 2-port C-field, else as two C's.
BondGraph two_masses(bool field) {
  BondGraphBuilder b;
  b.add_parameter("m1", 2.0).add_parameter("m2", 0.5).add_parameter("k1", 300.0);
  b.add_parameter("k2", 120.0).add_parameter("c", 3.0);
  b.add_element("F", ElementKind::kSe, sym("F"));
  b.add_junction("v1", ElementKind::kOne).add_junction("v2", ElementKind::kOne);
  b.add_storage_or_r("m1", ElementKind::kI, test::lin("m1"));
  b.add_storage_or_r("m2", ElementKind::kI, test::lin("m2"));
  b.add_storage_or_r("c", ElementKind::kR, test::lin("c"));
  b.add_bond("F", "v2").add_bond("v1", "m1").add_bond("v2", "m2").add_bond("v1", "c");
  if (field) {
    // ½ k1 x1² + ½ k2 (x1 − x2)² = ½ xᵀ K x.
    const Matrix k{{sym("k1") + sym("k2"), -sym("k2")}, {-sym("k2"), sym("k2")}};
    b.add_field("K", ElementKind::kCField, FieldLaw::linear(Form::kStiffness, k));
    b.add_bond("v1", Endpoint{"K", "p1"}).add_bond("v2", Endpoint{"K", "p2"});
  } else {
    b.add_storage_or_r("k1", ElementKind::kC, ConstitutiveLaw::linear(1.0 / sym("k1")));
    b.add_storage_or_r("k2", ElementKind::kC, ConstitutiveLaw::linear(1.0 / sym("k2")));
    b.add_junction("s", ElementKind::kZero);
    b.add_bond("v1", "k1").add_bond("v1", "s").add_bond("s", "v2").add_bond("s", "k2");
  }
  return b.build();
}

DerivationOptions two_mass_outputs() {
  DerivationOptions o;
  o.outputs.push_back({"v1", OutputRequest::Kind::kFlow, "m1", {}, {}});
  o.outputs.push_back({"fc", OutputRequest::Kind::kEffort, "c", {}, {}});
  o.outputs.push_back({"a2", OutputRequest::Kind::kStateDerivative, "p_m2", {}, {}});
  return o;
}

}  // namespace

TEST_CASE("Fields: a 2-port C-field of two springs equals the same system of one-port C's") {
  const EquationSystem plain = derive(two_masses(false), two_mass_outputs());
  const EquationSystem field = derive(two_masses(true), two_mass_outputs());
  REQUIRE(plain.is_linear());
  REQUIRE(field.is_linear());
  REQUIRE(field.states().size() == 4);
  CHECK(field.states()[state_index(field, "q_K.p1")].port == "p1");
  // x_field = T x_plain: q_K.p1 = x1 = q_k1; q_K.p2 = x2 = x1 − (x1 − x2) = q_k1 − q_k2 (the
  // 0-junction gives q̇_k2 = v1 − v2); the momenta are the same.
  Eigen::MatrixXd t = Eigen::MatrixXd::Zero(4, 4);
  t(state_index(field, "p_m1"), state_index(plain, "p_m1")) = 1.0;
  t(state_index(field, "p_m2"), state_index(plain, "p_m2")) = 1.0;
  t(state_index(field, "q_K.p1"), state_index(plain, "q_k1")) = 1.0;
  t(state_index(field, "q_K.p2"), state_index(plain, "q_k1")) = 1.0;
  t(state_index(field, "q_K.p2"), state_index(plain, "q_k2")) = -1.0;
  const LinearModel& p = plain.linear();
  const LinearModel& f = field.linear();
  check_same_system(f, p, t);
  // The same eigenvalues, sorted.
  auto sorted = [](const Eigen::MatrixXd& a) {
    Eigen::VectorXcd v = Eigen::EigenSolver<Eigen::MatrixXd>(a).eigenvalues();
    std::vector<std::complex<double>> out(v.data(), v.data() + v.size());
    std::sort(out.begin(), out.end(), [](auto x, auto y) {
      return x.imag() != y.imag() ? x.imag() < y.imag() : x.real() < y.real();
    });
    return out;
  };
  const auto ep = sorted(p.A), ef = sorted(f.A);
  for (std::size_t i = 0; i < ep.size(); ++i) CHECK(std::abs(ep[i] - ef[i]) <= 1e-12 * std::abs(ep[i]));
  // Energy: ½ xᵀ K x of the field equals ½ k1 q_k1² + ½ k2 q_k2² of the springs at the same
  // configuration, and the power balance holds.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd xp(4);
    for (int i = 0; i < 4; ++i) xp[i] = d(rng);
    const Eigen::VectorXd xf = t * xp;
    CHECK(field.stored_energy(xf) == doctest::Approx(plain.stored_energy(xp)).epsilon(1e-13));
    Eigen::VectorXd u(1);
    u[0] = d(rng);
    Eigen::VectorXd xdot;
    field.evaluate(xf, u, 0.0, xdot);
    const auto v = field.evaluate_all(xf, u, 0.0);
    const double h = 1e-6;
    const double dh = (field.stored_energy(xf + h * xdot) - field.stored_energy(xf - h * xdot)) / (2 * h);
    CHECK(dh == doctest::Approx(field.storage_power().evaluate(v)).epsilon(1e-7));
    CHECK(field.supplied_power().evaluate(v) ==
          doctest::Approx(field.storage_power().evaluate(v) + field.dissipated_power().evaluate(v))
              .epsilon(1e-12));
  }
}

TEST_CASE("Fields: an I-field mass matrix in physical coordinates against the hand ODE") {
  // Two points joined by a mass matrix M (a rigid bar's translation and rotation written at its
  // ends), springs k1, k2 to ground, a damper c on point 1 and a force F on point 2:
  //   ṗ = F e2 − K q − c e1 e1ᵀ v,  q̇ = v,  v = M⁻¹ p.
  const double m11 = 3.0, m12 = 1.2, m22 = 2.0, k1 = 50.0, k2 = 80.0, c = 0.7;
  BondGraphBuilder b;
  b.add_parameter("m11", m11).add_parameter("m12", m12).add_parameter("m22", m22);
  b.add_element("F", ElementKind::kSe, sym("F"));
  b.add_junction("v1", ElementKind::kOne).add_junction("v2", ElementKind::kOne);
  b.add_field("M", ElementKind::kIField,
              FieldLaw::linear(Form::kMass, {{sym("m11"), sym("m12")}, {sym("m12"), sym("m22")}},
                               {"a", "b"}));
  b.add_storage_or_r("k1", ElementKind::kC, test::lin(1.0 / k1));
  b.add_storage_or_r("k2", ElementKind::kC, test::lin(1.0 / k2));
  b.add_storage_or_r("c", ElementKind::kR, test::lin(c));
  // The field's bonds point out of the junctions, except port b's, drawn the other way round:
  // a reversed bond flips signs, not physics.
  b.add_bond("F", "v2").add_bond("v1", Endpoint{"M", "a"}).add_bond(Endpoint{"M", "b"}, "v2");
  b.add_bond("v1", "k1").add_bond("v2", "k2").add_bond("v1", "c");
  const BondGraph g = b.build();
  const EquationSystem s = derive(g);
  REQUIRE(s.is_linear());
  const std::size_t ia = state_index(s, "p_M.a"), ib = state_index(s, "p_M.b");
  const std::size_t i1 = state_index(s, "q_k1"), i2 = state_index(s, "q_k2");
  Eigen::Matrix2d mass;
  mass << m11, m12, m12, m22;
  const Eigen::Matrix2d minv = mass.inverse();
  // The momentum of port b is that of the field's port, whatever the bond's direction: p_b is
  // defined by ṗ_b = port effort, the bond effort.
  auto hand = [&](const Eigen::VectorXd& x, double force) {
    const Eigen::Vector2d p(x[ia], x[ib]);
    const Eigen::Vector2d v = minv * p;
    Eigen::VectorXd f(4);
    f[ia] = -k1 * x[i1] - c * v[0];
    // Port b's bond points from the field into v2: the field's port flow is −v2 and its effort
    // the bond's, which the junction makes k2 q2 − F. (p_b is minus the "physical" momentum of
    // the drawing: the port's own sign convention.)
    f[ib] = k2 * x[i2] - force;
    f[i1] = v[0];
    f[i2] = -v[1];
    return f;
  };
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd x(4), u(1), xdot;
    for (int i = 0; i < 4; ++i) x[i] = d(rng);
    u[0] = d(rng);
    s.evaluate(x, u, 0.0, xdot);
    CHECK(relative_difference(xdot, hand(x, u[0])) <= 1e-13);
    // H = ½ pᵀ M⁻¹ p + ½ k q².
    const Eigen::Vector2d p(x[ia], x[ib]);
    CHECK(s.stored_energy(x) == doctest::Approx(0.5 * p.dot(minv * p) + 0.5 * k1 * x[i1] * x[i1] +
                                                0.5 * k2 * x[i2] * x[i2])
                                    .epsilon(1e-13));
  }
  // The compiled form with an override of the coupling equals the hand ODE at that value.
  const double m12b = -0.4;
  CompiledSystem compiled(s, {{"m12", m12b}});
  mass << m11, m12b, m12b, m22;
  const Eigen::Matrix2d minv_b = mass.inverse();
  Eigen::VectorXd x(4);
  x << 0.3, -0.2, 0.1, 0.4;
  std::vector<double> xd(4);
  const double force = 0.25;
  EvaluationWorkspace ws = compiled.workspace();
  compiled.rhs(0.0, std::span<const double>(x.data(), 4), std::span<const double>(&force, 1), {},
               xd, ws);
  const Eigen::Vector2d v = minv_b * Eigen::Vector2d(x[ia], x[ib]);
  CHECK(xd[ia] == doctest::Approx(-k1 * x[i1] - c * v[0]).epsilon(1e-13));
  CHECK(xd[i2] == doctest::Approx(-v[1]).epsilon(1e-13));
  // The mass matrix is symbolic in the equations: the explicit form reads its parameters.
  CHECK(s.explicit_state_equations()[i1].depends_on("m12"));
}

TEST_CASE("Fields: an R-field against the hand ODE, and its dissipation") {
  // Two masses on springs to ground, coupled by a resistance matrix R (a viscous coupling):
  //   ṗ = −K q − R v,  q̇ = v.
  const double m1 = 1.5, m2 = 0.8, k1 = 40.0, k2 = 25.0;
  const double r11 = 2.0, r12 = -0.6, r22 = 1.1;
  BondGraphBuilder b;
  b.add_parameter("r11", r11).add_parameter("r12", r12).add_parameter("r22", r22);
  b.add_junction("v1", ElementKind::kOne).add_junction("v2", ElementKind::kOne);
  b.add_storage_or_r("m1", ElementKind::kI, test::lin(m1));
  b.add_storage_or_r("m2", ElementKind::kI, test::lin(m2));
  b.add_storage_or_r("k1", ElementKind::kC, test::lin(1.0 / k1));
  b.add_storage_or_r("k2", ElementKind::kC, test::lin(1.0 / k2));
  b.add_field("R", ElementKind::kRField,
              FieldLaw::linear(Form::kResistance,
                               {{sym("r11"), sym("r12")}, {sym("r12"), sym("r22")}}));
  b.add_bond("v1", "m1").add_bond("v2", "m2").add_bond("v1", "k1").add_bond("v2", "k2");
  b.add_bond("v1", "R").add_bond("v2", "R");  // unnamed ports: p1, then p2
  const BondGraph g = b.build();
  CHECK(g.bond(4).head_port == field_port(0));
  CHECK(g.bond(5).head_port == field_port(1));
  const CausalityResult causality = assign_causality(g);
  CHECK(causality.classification == CausalityClass::kIntegral);
  const EquationSystem s = derive_equations(g, causality);
  REQUIRE(s.is_linear());
  Eigen::MatrixXd a_hand = Eigen::MatrixXd::Zero(4, 4);  // states p_m1, p_m2, q_k1, q_k2
  Eigen::Matrix2d r;
  r << r11, r12, r12, r22;
  const Eigen::Vector2d inv_m(1.0 / m1, 1.0 / m2);
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) a_hand(i, j) = -r(i, j) * inv_m[j];
    a_hand(i, 2 + i) = -(i == 0 ? k1 : k2);
    a_hand(2 + i, i) = inv_m[i];
  }
  Eigen::MatrixXd a_lib(4, 4);
  const std::vector<std::string> order{"p_m1", "p_m2", "q_k1", "q_k2"};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      a_lib(i, j) = s.linear().A(state_index(s, order[i]), state_index(s, order[j]));
  CHECK(relative_difference(a_lib, a_hand) <= 1e-14);
  // Dissipated power vᵀ R v.
  Eigen::VectorXd x(4), u(0);
  x << 0.7, -0.3, 0.2, 0.1;
  const auto v = s.evaluate_all(x, u, 0.0);
  const Eigen::Vector2d vel(x[state_index(s, "p_m1")] / m1, x[state_index(s, "p_m2")] / m2);
  CHECK(s.dissipated_power().evaluate(v) == doctest::Approx(vel.dot(r * vel)).epsilon(1e-13));
}

TEST_CASE("Fields: a C-field in mixed causality by block inversion, against the hand derivation") {
  // Port p1 on a mass m, port p2 held at the effort E of a source: p2 is in derivative
  // causality. From e = K q with e2 = E: q2 = (E − k12 q1)/k22, so
  //   e1 = (k11 − k12²/k22) q1 + (k12/k22) E,  ṗ = −e1,  q̇1 = p/m,
  // and the source's flow is q̇2 = (Ė − k12 q̇1)/k22.
  const double k11 = 500.0, k12 = -150.0, k22 = 200.0, m = 2.0;
  BondGraphBuilder b;
  b.add_parameter("k11", k11).add_parameter("k12", k12).add_parameter("k22", k22);
  b.add_element("E", ElementKind::kSe, sym("E"));
  b.add_junction("v", ElementKind::kOne);
  b.add_storage_or_r("m", ElementKind::kI, test::lin(m));
  b.add_field("K", ElementKind::kCField,
              FieldLaw::linear(Form::kStiffness,
                               {{sym("k11"), sym("k12")}, {sym("k12"), sym("k22")}}));
  b.add_bond("v", "m").add_bond("v", Endpoint{"K", "p1"}).add_bond("E", Endpoint{"K", "p2"});
  const BondGraph g = b.build();
  const CausalityResult causality = assign_causality(g);
  REQUIRE(causality.derivative_storage.size() == 1);
  CHECK(causality.derivative_storage[0].port == field_port(1));
  CHECK(causality.derivative_storage[0].message ==
        "port p2 of storage field 'K' (C-field) is in derivative causality: its effort is set by "
        "'E' (Se) (bonds b3)");
  DerivationOptions o;
  o.outputs.push_back({"fE", OutputRequest::Kind::kFlow, "E", {}, {}});
  const EquationSystem s = derive_equations(g, causality, o);
  REQUIRE(s.is_linear());
  REQUIRE(s.states().size() == 2);
  REQUIRE(s.eliminated_storage().size() == 1);
  CHECK(s.eliminated_storage()[0].port == "p2");
  const std::size_t ip = state_index(s, "p_m"), iq = state_index(s, "q_K.p1");
  const double schur = k11 - k12 * k12 / k22;
  const LinearModel& lm = s.linear();
  CHECK(lm.A(ip, iq) == doctest::Approx(-schur).epsilon(1e-14));
  CHECK(lm.A(iq, ip) == doctest::Approx(1.0 / m).epsilon(1e-14));
  CHECK(lm.A(ip, ip) == 0.0);
  CHECK(lm.A(iq, iq) == 0.0);
  CHECK(lm.B(ip, 0) == doctest::Approx(-k12 / k22).epsilon(1e-14));
  CHECK(lm.B(iq, 0) == 0.0);
  // Outputs: the source's flow; the bond points from E into the field, so it is the port flow.
  REQUIRE(s.outputs().size() == 2);
  CHECK(s.outputs()[1].name == "q_K.p2");
  CHECK(lm.C(0, ip) == doctest::Approx(-k12 / k22 / m).epsilon(1e-14));
  CHECK(lm.G(0, 0) == doctest::Approx(1.0 / k22).epsilon(1e-14));
  CHECK(lm.C(1, iq) == doctest::Approx(-k12 / k22).epsilon(1e-14));
  CHECK(lm.D(1, 0) == doctest::Approx(1.0 / k22).epsilon(1e-14));
  // The same derivation symbolically: the explicit ṗ.
  Eigen::VectorXd x(2), u(1), xdot;
  x << 0.4, 0.01;
  u << 3.0;
  s.evaluate(x, u, 0.0, xdot);
  CHECK(xdot[ip] == doctest::Approx(-schur * x[iq] - k12 / k22 * u[0]).epsilon(1e-14));
  // The energy of the states: ½ S q1² (the imposed effort at zero).
  CHECK(s.stored_energy(x) == doctest::Approx(0.5 * x[ip] * x[ip] / m + 0.5 * schur * x[iq] * x[iq])
                                  .epsilon(1e-14));
}

TEST_CASE("Fields: an I-field in mixed causality, given as a mass matrix, against the hand derivation") {
  // Port a on a spring k to ground; port b driven by a flow source V: b is in derivative
  // causality. p = M f with f_b = V: f_a = (p_a − m12 V)/m11, and the effort on b is
  //   e_b = ṗ_b = (m12/m11) ṗ_a + (m22 − m12²/m11) V̇,  ṗ_a = −k q.
  const double m11 = 4.0, m12 = 1.0, m22 = 3.0, k = 60.0;
  BondGraphBuilder b;
  b.add_element("V", ElementKind::kSf, sym("V"));
  b.add_junction("v", ElementKind::kOne);
  b.add_storage_or_r("k", ElementKind::kC, test::lin(1.0 / k));
  b.add_field("M", ElementKind::kIField,
              FieldLaw::linear(Form::kMass, {{Expr(m11), Expr(m12)}, {Expr(m12), Expr(m22)}},
                               {"a", "b"}));
  b.add_bond("v", Endpoint{"M", "a"}).add_bond("v", "k").add_bond("V", Endpoint{"M", "b"});
  const BondGraph g = b.build();
  DerivationOptions o;
  o.outputs.push_back({"eV", OutputRequest::Kind::kEffort, "V", {}, {}});
  const EquationSystem s = derive(g, o);
  REQUIRE(s.is_linear());
  REQUIRE(s.states().size() == 2);
  const std::size_t ip = state_index(s, "p_M.a"), iq = state_index(s, "q_k");
  const LinearModel& lm = s.linear();
  CHECK(lm.A(ip, iq) == doctest::Approx(-k).epsilon(1e-14));
  CHECK(lm.A(iq, ip) == doctest::Approx(1.0 / m11).epsilon(1e-14));
  CHECK(lm.B(iq, 0) == doctest::Approx(-m12 / m11).epsilon(1e-14));
  CHECK(lm.B(ip, 0) == 0.0);
  CHECK(lm.C(0, iq) == doctest::Approx(-k * m12 / m11).epsilon(1e-14));
  CHECK(lm.G(0, 0) == doctest::Approx(m22 - m12 * m12 / m11).epsilon(1e-14));
  // p_b = m12 f_a + m22 V = (m12/m11) p_a + (m22 − m12²/m11) V, an output.
  CHECK(s.outputs()[1].name == "p_M.b");
  CHECK(lm.C(1, ip) == doctest::Approx(m12 / m11).epsilon(1e-14));
  CHECK(lm.D(1, 0) == doctest::Approx(m22 - m12 * m12 / m11).epsilon(1e-14));
}

TEST_CASE("Fields: a nonlinear 3-port C-field given by an energy conserves energy along a simulation") {
  // H = ½ k Σ qᵢ² + ¼ β (q1 + q2 − q3)⁴ + γ q1 q2 q3²/2 (small), a mass on each port.
  const double k = 40.0, beta = 300.0, gamma = 5.0, m[3] = {1.0, 0.7, 1.3};
  BondGraphBuilder b;
  b.add_parameter("k", k).add_parameter("beta", beta).add_parameter("gamma", gamma);
  const Expr q1 = sym("q1"), q2 = sym("q2"), q3 = sym("q3");
  const Expr h = 0.5 * sym("k") * (q1 * q1 + q2 * q2 + q3 * q3) +
                 0.25 * sym("beta") * pow(q1 + q2 - q3, Expr(4.0)) +
                 0.5 * sym("gamma") * q1 * q2 * q3 * q3;
  b.add_field("H", ElementKind::kCField, FieldLaw::from_energy(h, 3));
  for (int i = 0; i < 3; ++i) {
    const std::string j = numbered("v", i + 1), mass = numbered("m", i + 1);
    b.add_junction(j, ElementKind::kOne);
    b.add_storage_or_r(mass, ElementKind::kI, test::lin(m[i]));
    b.add_bond(j, mass).add_bond(j, Endpoint{"H", numbered("p", i + 1)});
  }
  const EquationSystem s = derive(b.build());
  REQUIRE(!s.is_linear());
  REQUIRE(s.states().size() == 6);
  std::size_t iq[3], ip[3];
  for (int i = 0; i < 3; ++i) {
    iq[i] = state_index(s, numbered("q_H.p", i + 1));
    ip[i] = state_index(s, numbered("p_m", i + 1));
  }
  // The energy and its gradient, coded here.
  auto energy = [&](const Eigen::VectorXd& x) {
    const double a = x[iq[0]], bb = x[iq[1]], c = x[iq[2]];
    double e = 0.5 * k * (a * a + bb * bb + c * c) + 0.25 * beta * std::pow(a + bb - c, 4) +
               0.5 * gamma * a * bb * c * c;
    for (int i = 0; i < 3; ++i) e += 0.5 * x[ip[i]] * x[ip[i]] / m[i];
    return e;
  };
  auto gradient = [&](const Eigen::VectorXd& x) {
    const double a = x[iq[0]], bb = x[iq[1]], c = x[iq[2]], w = std::pow(a + bb - c, 3);
    return Eigen::Vector3d(k * a + beta * w + 0.5 * gamma * bb * c * c,
                           k * bb + beta * w + 0.5 * gamma * a * c * c,
                           k * c - beta * w + gamma * a * bb * c);
  };
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(6);
  x0[iq[0]] = 0.3;
  x0[iq[1]] = -0.1;
  x0[iq[2]] = 0.2;
  x0[ip[1]] = 0.5;
  Eigen::VectorXd xdot;
  s.evaluate(x0, Eigen::VectorXd(0), 0.0, xdot);
  const Eigen::Vector3d grad = gradient(x0);
  for (int i = 0; i < 3; ++i) {
    CHECK(xdot[ip[i]] == doctest::Approx(-grad[i]).epsilon(1e-13));  // ṗ_i = −e_i
    CHECK(xdot[iq[i]] == doctest::Approx(x0[ip[i]] / m[i]).epsilon(1e-13));
  }
  CHECK(s.stored_energy(x0) == doctest::Approx(energy(x0)).epsilon(1e-13));
  const double drift = energy_drift(s, x0, 5.0, 0.01, 1e-14, energy);
  MESSAGE("3-port energy field: largest relative energy change over 5 s: " << drift);
  CHECK(drift <= 1e-8);
  // The linearisation at a point is the Hessian, coded here: ∂e/∂q at x0.
  const LinearModel lin = linearize(s, {x0, Eigen::VectorXd(0), 0.0});
  const double a = x0[iq[0]], bb = x0[iq[1]], c = x0[iq[2]], w2 = 3.0 * beta * std::pow(a + bb - c, 2);
  Eigen::Matrix3d hess;
  hess << k + w2, w2 + 0.5 * gamma * c * c, -w2 + gamma * bb * c,  //
      w2 + 0.5 * gamma * c * c, k + w2, -w2 + gamma * a * c,       //
      -w2 + gamma * bb * c, -w2 + gamma * a * c, k + w2 + gamma * a * bb;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) CHECK(lin.A(ip[i], iq[j]) == doctest::Approx(-hess(i, j)).epsilon(1e-12));
}

TEST_CASE("Fields: a quadratic energy is a linear field") {
  BondGraphBuilder b;
  b.add_parameter("k", 10.0);
  b.add_field("H", ElementKind::kCField,
              FieldLaw::from_energy(0.5 * sym("k") * pow(sym("q1") - 2.0 * sym("q2"), Expr(2.0)) +
                                        sym("q2") * sym("q2"),
                                    2));
  b.add_storage_or_r("m1", ElementKind::kI, test::lin(1.0));
  b.add_storage_or_r("m2", ElementKind::kI, test::lin(1.0));
  b.add_bond("m1", Endpoint{"H", "p1"});
  b.add_bond("m2", Endpoint{"H", "p2"});
  const EquationSystem s = derive(b.build());
  REQUIRE(s.is_linear());
  // Each bond points from the mass into the field: the field's port flow is the bond flow, the
  // mass's port flow its negative (q̇_i = −p_i/m_i), and both see the bond effort, which the
  // field sets to the Hessian [[k, −2k], [−2k, 4k + 2]] times q (ṗ_i = e_i).
  const std::size_t q1 = state_index(s, "q_H.p1"), q2 = state_index(s, "q_H.p2");
  const std::size_t p1 = state_index(s, "p_m1"), p2 = state_index(s, "p_m2");
  CHECK(s.linear().A(p1, q1) == doctest::Approx(10.0).epsilon(1e-14));
  CHECK(s.linear().A(p1, q2) == doctest::Approx(-20.0).epsilon(1e-14));
  CHECK(s.linear().A(p2, q1) == doctest::Approx(-20.0).epsilon(1e-14));
  CHECK(s.linear().A(p2, q2) == doctest::Approx(42.0).epsilon(1e-14));
  CHECK(s.linear().A(q1, p1) == doctest::Approx(-1.0).epsilon(1e-14));
}

TEST_CASE("Fields: exports, the compiled form and JSON carry the field's states") {
  const EquationSystem s = derive(two_masses(true), two_mass_outputs());
  const auto j = nlohmann::json::parse(export_json(s));
  bool found = false;
  for (const auto& st : j["states"]) {
    if (st["name"] == "q_K.p2") {
      found = true;
      CHECK(st["element"] == "K");
      CHECK(st["port"] == "p2");
      CHECK(st["c_name"] == "q_K_p2");
    }
  }
  CHECK(found);
  const std::string latex = export_latex(s);
  CHECK(latex.find("q_{\\mathrm{K.p2}}") != std::string::npos);
  CHECK(latex.find("\\mathrm{k2}") != std::string::npos);
  const std::string octave = export_octave(s, "two");
  CHECK(octave.find("p.k2") != std::string::npos);
  // The C export, compiled and run, equals the library at a random state.
  const CExport c = export_c(s, "model");
  const auto dir = std::filesystem::temp_directory_path() / "bg_field_export";
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "model.h") << c.header;
  std::ofstream(dir / "model.c") << c.source;
  std::ofstream(dir / "driver.c") << R"(#include <stdio.h>
#include "model.h"
int main(void) {
  double x[4] = {0.3, -0.7, 0.2, 0.05}, u[1] = {1.5}, xdot[4], y[MODEL_NUM_OUTPUTS];
  model_rhs(0.0, x, u, NULL, &model_default_params, xdot, y);
  for (int i = 0; i < 4; ++i) printf("%.17g\n", xdot[i]);
  return 0;
}
)";
  const std::string out = (dir / "out.txt").string();
  const std::string cmd = std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Werror -I" + dir.string() +
                          " " + (dir / "driver.c").string() + " " + (dir / "model.c").string() +
                          " -lm -o " + (dir / "driver").string() + " && " +
                          (dir / "driver").string() + " > " + out;
  REQUIRE(std::system(cmd.c_str()) == 0);
  std::ifstream in(out);
  Eigen::VectorXd x(4), u(1), xdot;
  x << 0.3, -0.7, 0.2, 0.05;
  u << 1.5;
  s.evaluate(x, u, 0.0, xdot);
  for (int i = 0; i < 4; ++i) {
    double v = 0.0;
    in >> v;
    CHECK(v == doctest::Approx(xdot[i]).epsilon(1e-13));
  }
  std::filesystem::remove_all(dir);
  // CompiledSystem with an override of a stiffness entry equals the model built at that value.
  CompiledSystem compiled(s, {{"k2", 60.0}});
  EvaluationWorkspace ws = compiled.workspace();
  std::vector<double> xd(4);
  compiled.rhs(0.0, std::span<const double>(x.data(), 4), std::span<const double>(u.data(), 1), {},
               xd, ws);
  BondGraphBuilder again;  // two_masses(true) with k2 = 60
  const BondGraph g = two_masses(true);
  for (const Parameter& p : g.parameters()) again.add_parameter(p.name, p.name == "k2" ? 60.0 : p.value);
  for (const Element& e : g.elements()) again.add_element(e);
  for (const Bond& bd : g.bonds()) {
    again.add_bond(Endpoint{g.element(bd.tail).name, g.port_label(bd.tail, bd.tail_port)},
                   Endpoint{g.element(bd.head).name, g.port_label(bd.head, bd.head_port)});
  }
  const EquationSystem s60 = derive(again.build(), two_mass_outputs());
  s60.evaluate(x, u, 0.0, xdot);
  for (int i = 0; i < 4; ++i) CHECK(xd[static_cast<std::size_t>(i)] == doctest::Approx(xdot[i]).epsilon(1e-13));
}

// ---------------------------------------------------------------------------------------------
// The finite-element beam.

namespace {

constexpr double kLength = 10.0, kEI = 1.05e8, kMassPerLength = 4350.0 / 10.0;  // the paper's

struct FeBeam {
  BondGraph graph;
  EquationSystem system;
};

FeBeam fe_beam(int elements, BeamSupport support, BeamMassMatrix mass,
                BeamMassAssembly assembly = BeamMassAssembly::kAssembled) {
  FeBeamOptions o;
  o.assembly = assembly;
  o.elements = elements;
  o.length = kLength;
  o.EI = kEI;
  o.mass_per_length = kMassPerLength;
  o.support = support;
  o.mass = mass;
  BondGraphBuilder b;
  add_fe_beam(b, o);
  BondGraph g = b.build();
  EquationSystem s = derive(g);
  return {std::move(g), std::move(s)};
}

std::vector<double> fe_frequencies(const EquationSystem& s, std::size_t count) {
  return test::flexible_frequencies(s, count);
}

// Euler–Bernoulli closed forms: ω = (βL)² / L² · √(EI/m').
double closed_form_hz(double beta_l) {
  return beta_l * beta_l / (kLength * kLength) * std::sqrt(kEI / kMassPerLength) /
         (2.0 * std::numbers::pi);
}

}  // namespace

TEST_CASE("Fields: a finite-element beam of C- and I-fields converges to Euler-Bernoulli") {
  struct Case {
    BeamSupport support;
    const char* name;
    std::array<double, 3> beta_l;
  };
  const double pi = std::numbers::pi;
  const std::vector<Case> cases{
      {BeamSupport::kSimplySupported, "simply supported", {pi, 2 * pi, 3 * pi}},
      {BeamSupport::kCantilever, "cantilever", {1.8751040687119611, 4.6940911329741746, 7.8547574382376126}},
      {BeamSupport::kFree, "free-free", {free_free_root(1), free_free_root(2), free_free_root(3)}},
  };
  std::size_t index = 0;  // sanitized: every third of the 12 combinations, all 4 of the masses
  for (const Case& c : cases) {
    for (BeamMassAssembly assembly : {BeamMassAssembly::kAssembled, BeamMassAssembly::kElementFields}) {
    for (BeamMassMatrix mass : {BeamMassMatrix::kConsistent, BeamMassMatrix::kLumped}) {
      if (!test::in_sample(index++, 3)) continue;
      const bool consistent = mass == BeamMassMatrix::kConsistent;
      const std::string what = std::string(c.name) + (consistent ? ", consistent" : ", lumped") +
                               (assembly == BeamMassAssembly::kAssembled ? " assembled mass"
                                                                         : " element mass fields");
      std::vector<std::array<double, 3>> errors;
      std::vector<std::vector<double>> frequencies;
      for (int n : {4, 8, 16}) {
        const FeBeam beam = fe_beam(n, c.support, mass, assembly);
        REQUIRE(beam.system.is_linear());
        const std::vector<double> f = fe_frequencies(beam.system, 3);
        std::array<double, 3> e{};
        for (int k = 0; k < 3; ++k) {
          const double exact = closed_form_hz(c.beta_l[static_cast<std::size_t>(k)]);
          e[static_cast<std::size_t>(k)] = std::abs(f[static_cast<std::size_t>(k)] - exact) / exact;
        }
        MESSAGE(what << ", " << n << " elements: relative errors " << e[0] << ", " << e[1]
                     << ", " << e[2]);
        errors.push_back(e);
        frequencies.push_back(f);
      }
      // Observed order of the first mode from 8 to 16 elements: h⁴ for the consistent mass
      // (Hermite cubics), h² for the lumped one.
      const double order = std::log2(errors[1][0] / errors[2][0]);
      MESSAGE(what << ": observed order " << order);
      if (consistent) {
        CHECK(order == doctest::Approx(4.0).epsilon(0.05));
        for (int k = 0; k < 3; ++k) CHECK(errors[2][static_cast<std::size_t>(k)] <= 2e-4);
      } else {
        CHECK(order == doctest::Approx(2.0).epsilon(0.05));
        CHECK(errors[2][0] <= 1.5e-2);
      }
      // Both assemblies are the same discretisation: the first run's frequencies are kept.
      static std::map<std::string, std::vector<std::vector<double>>> first;
      const std::string key = std::string(c.name) + (consistent ? "c" : "l");
      if (auto it = first.find(key); it != first.end()) {
        for (std::size_t r = 0; r < frequencies.size(); ++r)
          for (std::size_t k = 0; k < 3; ++k)
            CHECK(frequencies[r][k] == doctest::Approx(it->second[r][k]).epsilon(1e-9));
      } else {
        first.emplace(key, frequencies);
      }
    }
    }
  }
  // 40 consistent elements on the paper's free-free beam: 17.4944, 48.2241, 94.5385 Hz within
  // 1e-5 of the closed form.
  // The same with one consistent-mass I-field per element: causality gives every other field
  // integral causality on all its ports (the fields between take derivative causality), so no
  // mixed field passes its neighbour's velocities on and rounding does not grow along the beam.
  const FeBeam assembled = fe_beam(40, BeamSupport::kFree, BeamMassMatrix::kConsistent);
  const FeBeam element_fields = fe_beam(40, BeamSupport::kFree, BeamMassMatrix::kConsistent,
                                        BeamMassAssembly::kElementFields);
  const std::vector<double> fa = fe_frequencies(assembled.system, 3);
  const std::vector<double> fe = fe_frequencies(element_fields.system, 3);
  for (int k = 0; k < 3; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const double exact = closed_form_hz(free_free_root(k + 1));
    MESSAGE("free-free, 40 consistent elements: mode " << k + 1 << " " << fa[i]
                                                       << " Hz (element fields " << fe[i]
                                                       << " Hz), closed form " << exact << " Hz");
    CHECK(std::abs(fa[i] - exact) / exact <= 1e-5);
    CHECK(std::abs(fe[i] - fa[i]) / fa[i] <= 1e-11);
  }
  CHECK(closed_form_hz(free_free_root(1)) == doctest::Approx(17.4944).epsilon(1e-5));
}

TEST_CASE("Fields: the free finite-element beam conserves energy to 1e-8") {
  const int n = 4;
  for (BeamMassAssembly assembly : {BeamMassAssembly::kElementFields, BeamMassAssembly::kAssembled}) {
  const bool element_fields = assembly == BeamMassAssembly::kElementFields;
  const FeBeam beam = fe_beam(n, BeamSupport::kSimplySupported, BeamMassMatrix::kConsistent, assembly);
  const EquationSystem& s = beam.system;
  const BondGraph& g = beam.graph;
  // Element fields: every port of element 2..n's I-field at its left node is in derivative
  // causality (the node's velocity comes from element 1..n−1); assembled: only the ports held by
  // the supports.
  CHECK(s.eliminated_storage().size() == (element_fields ? 2u * (n - 1) + 2u : 2u));
  // The energy, assembled here: ½ vᵀ M v over the nodal velocities, ½ Σ qₑᵀ Kₑ qₑ over the
  // element fields' states, with the element matrices written out in numbers.
  const double l = kLength / n;
  Eigen::Matrix4d ke, me;
  ke << 12, 6 * l, -12, 6 * l, 6 * l, 4 * l * l, -6 * l, 2 * l * l, -12, -6 * l, 12, -6 * l, 6 * l,
      2 * l * l, -6 * l, 4 * l * l;
  ke *= kEI / (l * l * l);
  me << 156, 22 * l, 54, -13 * l, 22 * l, 4 * l * l, 13 * l, -3 * l * l, 54, 13 * l, 156, -22 * l,
      -13 * l, -3 * l * l, -22 * l, 4 * l * l;
  me *= kMassPerLength * l / 420.0;
  const int dofs = 2 * (n + 1);
  Eigen::MatrixXd mg = Eigen::MatrixXd::Zero(dofs, dofs);
  for (int e = 0; e < n; ++e) mg.block(2 * e, 2 * e, 4, 4) += me;
  // Node velocities from the flows of the bonds to the mass fields (junction → field).
  std::vector<std::array<std::string, 4>> mass_bonds(static_cast<std::size_t>(n));
  std::vector<std::array<std::size_t, 4>> k_states(static_cast<std::size_t>(n));
  const std::array<std::string, 4> ports{"w1", "th1", "w2", "th2"};
  for (int e = 0; e < n; ++e) {
    for (std::size_t i = 0; i < 4; ++i) {
      if (element_fields) {
        const ElementId m = *g.find_element(numbered("beam_M", e + 1));
        mass_bonds[static_cast<std::size_t>(e)][i] = "f_" + g.bond(g.field_bonds(m)[i]).name;
      } else {
        const ElementId m = *g.find_element("beam_M");
        mass_bonds[static_cast<std::size_t>(e)][i] =
            "f_" + g.bond(g.field_bonds(m)[static_cast<std::size_t>(2 * e) + i]).name;
      }
      k_states[static_cast<std::size_t>(e)][i] =
          state_index(s, numbered("q_beam_K", e + 1) + "." + ports[i]);
    }
  }
  auto energy = [&](const Eigen::VectorXd& x) {
    const auto v = s.evaluate_all(x, Eigen::VectorXd::Zero(static_cast<Eigen::Index>(s.inputs().size())), 0.0);
    Eigen::VectorXd vel(dofs);
    double potential = 0.0;
    for (int e = 0; e < n; ++e) {
      Eigen::Vector4d q;
      for (std::size_t i = 0; i < 4; ++i) {
        vel[2 * e + static_cast<Eigen::Index>(i)] = v.at(mass_bonds[static_cast<std::size_t>(e)][i]);
        q[static_cast<Eigen::Index>(i)] = x[static_cast<Eigen::Index>(k_states[static_cast<std::size_t>(e)][i])];
      }
      potential += 0.5 * q.dot(ke * q);
    }
    return 0.5 * vel.dot(mg * vel) + potential;
  };
  // Start from the nodal displacements of the second sine mode, deflecting each element's field
  // consistently (q = the element's nodal displacements), and a momentum on a few states.
  const std::size_t ns = s.states().size();
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(ns));
  for (int e = 0; e < n; ++e) {
    for (int side = 0; side < 2; ++side) {
      const double xn = (e + side) * l;
      const double w = 0.01 * std::sin(2 * std::numbers::pi * xn / kLength);
      const double th = 0.01 * 2 * std::numbers::pi / kLength * std::cos(2 * std::numbers::pi * xn / kLength);
      x0[static_cast<Eigen::Index>(k_states[static_cast<std::size_t>(e)][2 * side])] = w;
      x0[static_cast<Eigen::Index>(k_states[static_cast<std::size_t>(e)][2 * side + 1])] = th;
    }
  }
  for (std::size_t i = 0; i < ns; ++i) {
    if (s.states()[i].name.rfind("p_", 0) == 0) x0[static_cast<Eigen::Index>(i)] = 30.0 * std::cos(1.0 + static_cast<double>(i));
  }
  const double h0 = energy(x0);
  REQUIRE(h0 > 0.0);
  SimulationOptions opt;
  opt.t_end = 0.5;
  opt.dt = 0.005;
  opt.rtol = 1e-12;
  opt.atol = 1e-15;
  opt.solver = Solver::kCvodeAdams;
  opt.max_steps = 10000000;
  opt.x0.assign(x0.data(), x0.data() + x0.size());
  opt.check_tolerances = false;
  const SimulationResult r = simulate(
      s, [](double, std::span<double> u) { std::fill(u.begin(), u.end(), 0.0); }, opt);
  REQUIRE(r.ok);
  const std::size_t first_state = r.names.size() - ns;
  double drift = 0.0;
  for (std::size_t t = 0; t < r.time.size(); ++t) {
    Eigen::VectorXd x(static_cast<Eigen::Index>(ns));
    for (std::size_t i = 0; i < ns; ++i) x[static_cast<Eigen::Index>(i)] = r.columns[first_state + i][t];
    drift = std::max(drift, std::abs(energy(x) - h0) / h0);
  }
  const std::string how = element_fields ? "element mass fields" : "assembled mass";
  MESSAGE("FE beam (4 consistent elements, simply supported, " << how << "): largest relative energy change over 0.5 s (" << r.time.size()
          << " outputs): " << drift);
  CHECK(drift <= 1e-8);
  }
}

// ---------------------------------------------------------------------------------------------
// Bad input.

TEST_CASE("Fields: reciprocity, definiteness and the form of the law are checked at build") {
  auto one_field = [](ElementKind kind, FieldLaw law) {
    BondGraphBuilder b;
    b.add_parameter("k", 100.0);
    b.add_field("K", kind, std::move(law));
    for (int i = 0; i < 2; ++i) {
      const std::string m = numbered("m", i + 1);
      b.add_storage_or_r(m, ElementKind::kI, test::lin(1.0));
      b.add_bond(m, "K");
    }
    return b;
  };
  CHECK(build_errors(one_field(ElementKind::kCField,
                               FieldLaw::linear(Form::kStiffness, {{sym("k"), Expr(-30.0)},
                                                                   {Expr(-20.0), sym("k")}}))) ==
        std::vector<std::string>{
            "element 'K' (C-field): its stiffness matrix is not symmetric: entry (1, 2) is -30 but "
            "(2, 1) is -20 (ports p1, p2); a storage field must be reciprocal (Maxwell), or it has "
            "no energy"});
  CHECK(build_errors(one_field(ElementKind::kCField,
                               FieldLaw::linear(Form::kStiffness, {{sym("k"), Expr(200.0)},
                                                                   {Expr(200.0), sym("k")}}))) ==
        std::vector<std::string>{
            "element 'K' (C-field): its stiffness matrix is not positive semidefinite: it has the "
            "eigenvalue -99.99999999999997 (largest 299.99999999999994), so some state would "
            "store negative energy"});
  CHECK(build_errors(one_field(ElementKind::kIField,
                               FieldLaw::linear(Form::kMass, {{Expr(1.0), Expr(1.0)},
                                                              {Expr(1.0), Expr(1.0)}}))) ==
        std::vector<std::string>{
            "element 'K' (I-field): its mass matrix is not positive definite: its smallest "
            "eigenvalue is 0 (largest 1.9999999999999996); a mass matrix must be, or some motion "
            "has no inertia"});
  CHECK(build_errors(one_field(ElementKind::kCField,
                               FieldLaw::linear(Form::kMass, {{Expr(1.0), Expr(0.0)},
                                                              {Expr(0.0), Expr(1.0)}}))) ==
        std::vector<std::string>{
            "element 'K' (C-field): a mass matrix is not the law of a C-field; a C-field takes a "
            "stiffness, a compliance or an energy"});
  CHECK(build_errors(one_field(ElementKind::kRField,
                               FieldLaw::linear(Form::kResistance, {{Expr(1.0), Expr(2.0)},
                                                                    {Expr(0.0), Expr(1.0)}})))
            .front()
            .find("a resistive field must be reciprocal (Onsager): put the skew-symmetric part "
                  "into a GY") != std::string::npos);
  CHECK(build_warnings(one_field(ElementKind::kRField,
                                 FieldLaw::linear(Form::kResistance, {{Expr(1.0), Expr(3.0)},
                                                                      {Expr(3.0), Expr(1.0)}}))) ==
        std::vector<std::string>{"element 'K' (R-field): its resistance matrix has the negative "
                                 "eigenvalue -2: the field generates power instead of dissipating "
                                 "it"});
  // Entries read parameters only; an energy its port variables and parameters.
  CHECK(build_errors(one_field(ElementKind::kCField,
                               FieldLaw::linear(Form::kStiffness, {{sym("kk"), Expr(0.0)},
                                                                   {Expr(0.0), sym("k")}}))) ==
        std::vector<std::string>{"element 'K' (C-field): entry (1, 1) of its stiffness matrix "
                                 "reads 'kk', which is unknown; field entries may read parameters "
                                 "only; did you mean 'k'?"});
  CHECK(build_errors(one_field(ElementKind::kCField,
                               FieldLaw::linear(Form::kStiffness, {{state_of("m1"), Expr(0.0)},
                                                                   {Expr(0.0), sym("k")}}))) ==
        std::vector<std::string>{"element 'K' (C-field): entry (1, 1) of its stiffness matrix "
                                 "reads 'p_m1', which is a variable of the system; field entries "
                                 "may read parameters only"});
  CHECK(build_errors(one_field(ElementKind::kCField,
                               FieldLaw::from_energy(sym("k") * sym("q1") * sym("q3"), 2))) ==
        std::vector<std::string>{"element 'K' (C-field): its energy reads 'q3', which is unknown; "
                                 "an energy may read its port variables (q1, q2) and parameters "
                                 "only"});
  // Ports: names, counts.
  BondGraphBuilder b = one_field(ElementKind::kCField,
                                 FieldLaw::linear(Form::kStiffness, {{sym("k")}}));
  CHECK(build_errors(b) == std::vector<std::string>{
                               "element 'K' (C-field) has 2 bonds (b1, b2); it has 1 port and "
                               "takes one bond on each"});
  BondGraphBuilder c;
  c.add_field("K", ElementKind::kCField,
              FieldLaw::linear(Form::kStiffness, {{Expr(1.0), Expr(0.0)}, {Expr(0.0), Expr(1.0)}},
                               {"left", "right"}));
  c.add_storage_or_r("m", ElementKind::kI, test::lin(1.0));
  c.add_bond("m", Endpoint{"K", "rigth"});
  CHECK(build_errors(c).front() ==
        "bond 'b1': element 'K' (C-field) has no port 'rigth'; ports are: left, right; did you "
        "mean 'right'?");
}

TEST_CASE("Fields: what the derivation refuses is an error naming the field and its ports") {
  // A nonlinear energy in derivative causality that is linear in the imposed port's variable:
  // the effort there cannot fix the displacement (a DAE of higher index).
  {
    BondGraphBuilder b;
    b.add_element("E", ElementKind::kSe, sym("E"));
    b.add_storage_or_r("m", ElementKind::kI, test::lin(1.0));
    b.add_field("H", ElementKind::kCField,
                FieldLaw::from_energy(pow(sym("q1"), Expr(4.0)) + sym("q1") * sym("q2"), 2));
    b.add_bond("m", Endpoint{"H", "p1"}).add_bond("E", Endpoint{"H", "p2"});
    const BondGraph g = b.build();
    CHECK_THROWS_WITH_AS((void)derive(g),
                         "error: 'H' (C-field): port p2 is in derivative causality and its "
                         "energy is not quadratic: its second derivative in q2 is zero whatever "
                         "the state (the energy is linear in q2), so the imposed effort cannot "
                         "fix the port's displacement; give the port integral causality",
                         Error);
  }
  // The same field with a quadratic term in q2 is a DAE, above symbolic_limit an error.
  {
    BondGraphBuilder b;
    b.add_element("E", ElementKind::kSe, sym("E"));
    b.add_storage_or_r("m", ElementKind::kI, test::lin(1.0));
    b.add_field("H", ElementKind::kCField,
                FieldLaw::from_energy(pow(sym("q1"), Expr(4.0)) + sym("q1") * sym("q2") +
                                          sym("q2") * sym("q2"),
                                      2));
    b.add_bond("m", Endpoint{"H", "p1"}).add_bond("E", Endpoint{"H", "p2"});
    const BondGraph g = b.build();
    CHECK(derive(g).algebraic().size() == 1);
    DerivationOptions o;
    o.symbolic_limit = 1;
    CHECK_THROWS_WITH_AS((void)derive(g, o),
                         "error: 'H' (C-field): port p2 is in derivative causality and its "
                         "energy is not quadratic, so the rates there need the symbolic "
                         "derivative of its gradient, which models above symbolic_limit (1 "
                         "bonds) do not get; give the port integral causality or raise the limit",
                         Error);
  }
  // A conductance-causality R-field port whose block of R is singular.
  {
    BondGraphBuilder b;
    b.add_element("E", ElementKind::kSe, sym("E"));
    b.add_storage_or_r("m", ElementKind::kI, test::lin(1.0));
    b.add_field("R", ElementKind::kRField,
                FieldLaw::linear(Form::kResistance, {{Expr(1.0), Expr(0.0)}, {Expr(0.0), Expr(0.0)}}));
    b.add_bond("m", Endpoint{"R", "p1"}).add_bond("E", Endpoint{"R", "p2"});
    const BondGraph g = b.build();
    CHECK_THROWS_WITH_AS((void)derive(g),
                         "error: 'R' (R-field): port p2 is in conductance "
                         "causality, which needs the inverse of the block of its resistance "
                         "matrix on port p2, and that block is singular (rank 0 of 1)",
                         Error);
  }
}

namespace {

// A chain of n 3-port I-fields: field j has ports a and b on the shared nodes v_{j−1} and v_j
// and port c on a node u_j of its own, which a plain inertia holds. No field has all its ports
// open, so each takes its ports one by one and is mixed: port b integral, a and c in derivative
// causality, and the flow of v_j is v_{j−1}'s passed on through T = −M_ba / M_bb = −4·coupling.
// Each node v_i has a spring k to the ground and each u_j a spring k_u.
struct FieldChain {
  BondGraph graph;
  Eigen::MatrixXd mass, stiffness;  // assembled by hand over v_0..v_n, u_1..u_n
};
FieldChain field_chain(int n, double coupling) {
  const double k = 1000.0, ku = 400.0, mu = 2.0;
  BondGraphBuilder b;
  for (int i = 0; i <= n; ++i) {
    b.add_junction(numbered("v", i), ElementKind::kOne);
    b.add_storage_or_r(numbered("k", i), ElementKind::kC, test::lin(1.0 / k));
    b.add_bond(numbered("v", i), numbered("k", i));
  }
  const Matrix m{{Expr(1.0), Expr(coupling), Expr(0.0)},
                 {Expr(coupling), Expr(0.25), Expr(0.0)},
                 {Expr(0.0), Expr(0.0), Expr(0.5)}};
  const auto dofs = static_cast<Eigen::Index>(2 * n + 1);
  Eigen::MatrixXd mass = Eigen::MatrixXd::Zero(dofs, dofs);
  Eigen::MatrixXd stiffness = Eigen::MatrixXd::Zero(dofs, dofs);
  for (Eigen::Index i = 0; i <= n; ++i) stiffness(i, i) = k;
  for (int j = 1; j <= n; ++j) {
    const std::string f = numbered("F", j), u = numbered("u", j);
    b.add_field(f, ElementKind::kIField, FieldLaw::linear(Form::kMass, m, {"a", "b", "c"}));
    b.add_junction(u, ElementKind::kOne);
    b.add_storage_or_r(numbered("mu", j), ElementKind::kI, test::lin(mu));
    b.add_storage_or_r(numbered("ku", j), ElementKind::kC, test::lin(1.0 / ku));
    b.add_bond(u, numbered("mu", j)).add_bond(u, numbered("ku", j));
    b.add_bond(numbered("v", j - 1), Endpoint{f, "a"});
    b.add_bond(numbered("v", j), Endpoint{f, "b"});
    b.add_bond(u, Endpoint{f, "c"});
    const Eigen::Index a = j - 1, bb = j, c = n + j;
    mass(a, a) += 1.0;
    mass(bb, bb) += 0.25;
    mass(a, bb) += coupling;
    mass(bb, a) += coupling;
    mass(c, c) += 0.5 + mu;
    stiffness(c, c) = ku;
  }
  return {b.build(), std::move(mass), std::move(stiffness)};
}

}  // namespace

TEST_CASE("Fields: a chain of mixed I-fields is derived while rounding allows, refused beyond") {
  // |T| = 1.8 per field: 9 mixed fields amplify rounding about 1.8⁹ ≈ 200 times (accepted, and
  // the frequencies agree with the assembled generalised eigenproblem K x = ω² M x).
  const FieldChain short_chain = field_chain(10, 0.45);
  const EquationSystem s = derive(short_chain.graph);
  REQUIRE(s.is_linear());
  const Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> exact(short_chain.stiffness,
                                                                        short_chain.mass);
  const ModalAnalysis modes = modal_analysis(s.linear());
  std::vector<double> derived;
  for (const Mode& md : modes.modes) {
    if (md.oscillatory) derived.push_back(md.natural_frequency_hz);
  }
  std::sort(derived.begin(), derived.end());
  REQUIRE(derived.size() == static_cast<std::size_t>(exact.eigenvalues().size()));
  double worst = 0.0;
  for (std::size_t i = 0; i < derived.size(); ++i) {
    const double f = std::sqrt(exact.eigenvalues()(static_cast<Eigen::Index>(i))) /
                     (2.0 * std::numbers::pi);
    worst = std::max(worst, std::abs(derived[i] - f) / f);
  }
  MESSAGE("9 mixed I-fields in a chain: worst relative frequency error " << worst);
  CHECK(worst <= 1e-10);
  // 29 mixed fields: 1.8²⁹ ≈ 2.5e7, more than six digits: refused, naming the chain.
  const FieldChain long_chain = field_chain(30, 0.45);
  const CausalityResult c = assign_causality(long_chain.graph);
  try {
    (void)derive_equations(long_chain.graph, c, {});
    FAIL("a chain of 29 mixed I-fields was derived");
  } catch (const Error& e) {
    const std::string what = e.what();
    CHECK(what.find("29 storage fields in mixed causality ('F30' … 'F2')") != std::string::npos);
    // 1.8 per field, and a little more from the rounding each field adds itself.
    CHECK(what.find("in all, about 1.85 per field") != std::string::npos);
    CHECK(what.find("or write the assembled matrix as one field") != std::string::npos);
  }
  // With a weak coupling (|T| = 0.4) the same long chain loses nothing and is derived.
  const FieldChain weak = field_chain(30, 0.1);
  CHECK(derive(weak.graph).is_linear());
}

// ---------------------------------------------------------------------------------------------
// IC-fields: one energy over momentum ports (p_i) and displacement ports (q_i).

namespace {

// A force F on a mass m held by a spring k and a damper c, on one 1-junction. `field`: the mass
// and the spring as one IC-field of energy p1²/(2m) + k q2²/2, else as a one-port I and C.
BondGraph oscillator(bool field) {
  BondGraphBuilder b;
  b.add_parameter("m", 3.0).add_parameter("k", 250.0).add_parameter("c", 4.0);
  b.add_element("F", ElementKind::kSe, sym("F"));
  b.add_junction("v", ElementKind::kOne);
  b.add_storage_or_r("c", ElementKind::kR, test::lin("c"));
  b.add_bond("F", "v").add_bond("v", "c");
  if (field) {
    const Expr h = pow(sym("p1"), Expr(2.0)) / (2.0 * sym("m")) +
                   0.5 * sym("k") * pow(sym("q2"), Expr(2.0));
    b.add_field("H", ElementKind::kICField, FieldLaw::from_energy(h, 2, {"mass", "spring"}));
    b.add_bond("v", Endpoint{"H", "mass"}).add_bond("v", Endpoint{"H", "spring"});
  } else {
    b.add_storage_or_r("mass", ElementKind::kI, test::lin("m"));
    b.add_storage_or_r("spring", ElementKind::kC, ConstitutiveLaw::linear(1.0 / sym("k")));
    b.add_bond("v", "mass").add_bond("v", "spring");
  }
  return b.build();
}

}  // namespace

TEST_CASE("IC-fields: a decoupled quadratic energy equals a one-port I and C") {
  DerivationOptions o;
  o.outputs.push_back({"velocity", OutputRequest::Kind::kFlow, "c", {}, {}});
  o.outputs.push_back({"damper", OutputRequest::Kind::kEffort, "c", {}, {}});
  const EquationSystem plain = derive(oscillator(false), o);
  const EquationSystem field = derive(oscillator(true), o);
  REQUIRE(field.is_linear());
  REQUIRE(field.states().size() == 2);
  // The momentum port's state is p_H.mass, the displacement port's q_H.spring.
  Eigen::MatrixXd t = Eigen::MatrixXd::Zero(2, 2);
  t(state_index(field, "p_H.mass"), state_index(plain, "p_mass")) = 1.0;
  t(state_index(field, "q_H.spring"), state_index(plain, "q_spring")) = 1.0;
  const LinearModel& p = plain.linear();
  const LinearModel& f = field.linear();
  check_same_system(f, p, t);
  // The closed form: ω² = k/m, 2ζω = c/m.
  const Eigen::VectorXcd ev = Eigen::EigenSolver<Eigen::MatrixXd>(f.A).eigenvalues();
  CHECK(std::abs(ev[0] * ev[1] - std::complex<double>(250.0 / 3.0)) <= 1e-12 * 250.0 / 3.0);
  CHECK(std::abs(ev[0] + ev[1] + std::complex<double>(4.0 / 3.0)) <= 1e-12);
  Eigen::VectorXd x(2);
  x << 0.4, -0.02;
  CHECK(field.stored_energy(t * x) == doctest::Approx(plain.stored_energy(x)).epsilon(1e-14));
}

TEST_CASE("IC-fields: a momentum port in derivative causality is eliminated exactly") {
  // A mass m1 and the field's momentum port (mass m2) share one velocity: one of them follows
  // the other in derivative causality, and the system is one mass m1 + m2 on the spring k.
  BondGraphBuilder b;
  b.add_parameter("m1", 2.0).add_parameter("m2", 0.5).add_parameter("k", 90.0);
  b.add_junction("v", ElementKind::kOne);
  b.add_storage_or_r("m1", ElementKind::kI, test::lin("m1"));
  const Expr h = pow(sym("p1"), Expr(2.0)) / (2.0 * sym("m2")) +
                 0.5 * sym("k") * pow(sym("q2"), Expr(2.0));
  b.add_field("H", ElementKind::kICField, FieldLaw::from_energy(h, 2, {"mass", "spring"}));
  b.add_bond("v", "m1").add_bond("v", Endpoint{"H", "mass"}).add_bond("v", Endpoint{"H", "spring"});
  const EquationSystem s = derive(b.build());
  REQUIRE(s.is_linear());
  REQUIRE(s.states().size() == 2);
  const Eigen::VectorXcd ev = Eigen::EigenSolver<Eigen::MatrixXd>(s.linear().A).eigenvalues();
  const double omega = std::sqrt(90.0 / 2.5);
  CHECK(std::abs(ev[0].real()) <= 1e-12 * omega);
  CHECK(std::abs(std::abs(ev[0].imag()) - omega) <= 1e-12 * omega);
  CHECK(std::abs(std::abs(ev[1].imag()) - omega) <= 1e-12 * omega);
}

TEST_CASE("IC-fields: an LC circuit that moves a mass conserves the field's energy") {
  // A coil whose inductance depends on an armature's position, H = p1² / (2 L(q2)) with
  // L(x) = L0 (1 + x² / b²), discharging a capacitor C and pushing a mass M held by a spring
  // k: energy H + q_C²/(2C) + p_M²/(2M) + k x²/2 is conserved, and the equations are the hand
  // ones, λ̇ = q_C/C, q̇_C = −i, ṗ = −∂H/∂x − k x, ẋ = p/M with i = λ/L.
  const double l0 = 0.2, bb = 0.05, cap = 1e-3, mass = 0.3, k = 80.0;
  BondGraphBuilder b;
  b.add_parameter("L0", l0).add_parameter("b", bb);
  const Expr ind = sym("L0") * (1.0 + pow(sym("q2"), Expr(2.0)) / pow(sym("b"), Expr(2.0)));
  b.add_field("coil", ElementKind::kICField,
              FieldLaw::from_energy(pow(sym("p1"), Expr(2.0)) / (2.0 * ind), 2, {"flux", "gap"}));
  b.add_junction("loop", ElementKind::kOne).add_junction("arm", ElementKind::kOne);
  b.add_storage_or_r("C", ElementKind::kC, test::lin(cap));
  b.add_storage_or_r("M", ElementKind::kI, test::lin(mass));
  b.add_storage_or_r("k", ElementKind::kC, test::lin(1.0 / k));
  b.add_bond("C", "loop").add_bond("loop", Endpoint{"coil", "flux"});
  b.add_bond("arm", "M").add_bond("arm", "k").add_bond("arm", Endpoint{"coil", "gap"});
  const EquationSystem s = derive(b.build());
  REQUIRE_FALSE(s.is_linear());
  REQUIRE(s.states().size() == 5);
  const std::size_t il = state_index(s, "p_coil.flux"), ix = state_index(s, "q_coil.gap");
  const std::size_t iq = state_index(s, "q_C"), ip = state_index(s, "p_M");
  const std::size_t ik = state_index(s, "q_k");
  auto energy = [&](const Eigen::VectorXd& x) {
    const double lx = l0 * (1.0 + x[ix] * x[ix] / (bb * bb));
    return x[il] * x[il] / (2.0 * lx) + x[iq] * x[iq] / (2.0 * cap) +
           x[ip] * x[ip] / (2.0 * mass) + 0.5 * k * x[ik] * x[ik];
  };
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd x(5);
    for (Eigen::Index i = 0; i < 5; ++i) x[i] = 0.05 * d(rng);
    const double lx = l0 * (1.0 + x[ix] * x[ix] / (bb * bb));
    const double i = x[il] / lx;
    const double dh_dx = -0.5 * i * i * l0 * 2.0 * x[ix] / (bb * bb);  // −½ i² L'(x)
    // The bonds point from the storage into the junctions and from the junctions into the
    // field: the capacitor's voltage drives the coil, the arm's velocity opens the gap.
    Eigen::VectorXd xdot;
    s.evaluate(x, Eigen::VectorXd(0), 0.0, xdot);
    CHECK(xdot[il] == doctest::Approx(x[iq] / cap).epsilon(1e-13));
    CHECK(xdot[iq] == doctest::Approx(-i).epsilon(1e-13));
    CHECK(xdot[ix] == doctest::Approx(x[ip] / mass).epsilon(1e-13));
    CHECK(xdot[ik] == doctest::Approx(x[ip] / mass).epsilon(1e-13));
    CHECK(xdot[ip] == doctest::Approx(-k * x[ik] - dh_dx).epsilon(1e-13));
    CHECK(s.stored_energy(x) == doctest::Approx(energy(x)).epsilon(1e-13));
  }
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(5);
  x0[iq] = 2e-3;  // 2 V on the capacitor
  x0[ix] = 0.01;
  double moved = 0.0;
  const double drift = energy_drift(s, x0, 2.0, 1e-3, 1e-15, energy, [&](const Eigen::VectorXd& x) {
    moved = std::max(moved, std::abs(x[ip]));
  });
  MESSAGE("IC-field LC and armature: largest relative energy change over 2 s: " << drift);
  CHECK(drift <= 1e-8);
  CHECK(moved > 1e-6);  // the field did move the mass
}

TEST_CASE("IC-fields: the maglev coil as an IC-field is the I and force source it replaces") {
  // models/examples/maglev.bg writes the coil as an I whose law reads the gap and a modulated
  // force source; maglev_field.bg as one IC-field. The right-hand sides agree at random states,
  // and both against the hand equations λ̇ = V − R λ/L, ṗ = m g + ½ i² L', ẋ = p/m.
  const test::ParsedModel plain = test::parse_and_derive(
      test::read_file(test::kSource / "models/examples/maglev.bg"));
  const test::ParsedModel field = test::parse_and_derive(
      test::read_file(test::kSource / "models/examples/maglev_field.bg"));
  REQUIRE(field.system.states().size() == 3);
  const Model& m = field.model;
  auto par = [&](const char* n) { return *m.graph.parameter_value(n); };
  const double res = par("R"), l1 = par("L1"), l0 = par("L0"), a = par("a"), mass = par("m");
  const double g = par("g"), v0 = par("V0");
  const std::size_t fl = state_index(field.system, "p_magnet.coil");
  const std::size_t fx = state_index(field.system, "q_magnet.gap");
  const std::size_t fp = state_index(field.system, "p_ball_mass");
  const std::size_t pl = state_index(plain.system, "p_coil");
  const std::size_t px = state_index(plain.system, "q_gap");
  const std::size_t pp = state_index(plain.system, "p_ball_mass");
  Eigen::VectorXd u_field(static_cast<Eigen::Index>(field.system.inputs().size()));
  Eigen::VectorXd u_plain(static_cast<Eigen::Index>(plain.system.inputs().size()));
  signal_inputs(field.model, field.system)(0.0, {u_field.data(), field.system.inputs().size()});
  signal_inputs(plain.model, plain.system)(0.0, {u_plain.data(), plain.system.inputs().size()});
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> d(0.5, 1.5);
  for (int trial = 0; trial < 5; ++trial) {
    const double lam = 0.3 * d(rng), x = 0.01 * d(rng), p = 0.01 * (d(rng) - 1.0);
    Eigen::VectorXd xf(3), xp(plain.system.states().size());
    xf[fl] = lam;
    xf[fx] = x;
    xf[fp] = p;
    xp.setZero();
    xp[pl] = lam;
    xp[px] = x;
    xp[pp] = p;
    Eigen::VectorXd df, dp;
    field.system.evaluate(xf, u_field, 0.0, df);
    plain.system.evaluate(xp, u_plain, 0.0, dp);
    const double u = 1.0 + x / a, ind = l1 + l0 / u, dind = -l0 / (a * u * u), i = lam / ind;
    CHECK(df[fl] == doctest::Approx(v0 - res * i).epsilon(1e-12));
    CHECK(df[fp] == doctest::Approx(mass * g + 0.5 * i * i * dind).epsilon(1e-12));
    CHECK(df[fx] == doctest::Approx(p / mass).epsilon(1e-12));
    CHECK(df[fl] == doctest::Approx(dp[pl]).epsilon(1e-12));
    CHECK(df[fp] == doctest::Approx(dp[pp]).epsilon(1e-12));
    CHECK(df[fx] == doctest::Approx(dp[px]).epsilon(1e-12));
    // The field's stored energy is the coil's magnetic energy λ²/(2L) plus the ball's.
    CHECK(field.system.stored_energy(xf) ==
          doctest::Approx(lam * lam / (2.0 * ind) + p * p / (2.0 * mass)).epsilon(1e-13));
  }
  // Linearised about the shipped equilibrium, the same eigenvalues as the I-and-source model.
  auto eigenvalues = [](const test::ParsedModel& pm) {
    OperatingPoint point;
    const std::vector<double> x = initial_state(pm.model, pm.system);
    point.x = Eigen::Map<const Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
    point.u = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(pm.system.inputs().size()));
    signal_inputs(pm.model, pm.system)(0.0, {point.u.data(), pm.system.inputs().size()});
    Eigen::VectorXcd v = Eigen::EigenSolver<Eigen::MatrixXd>(linearize(pm.system, point).A).eigenvalues();
    std::vector<std::complex<double>> out;
    for (Eigen::Index k = 0; k < v.size(); ++k) {
      if (std::abs(v[k]) > 1e-9) out.push_back(v[k]);  // maglev.bg's gap recorder adds none
    }
    std::sort(out.begin(), out.end(), [](auto p, auto q) {
      return p.real() != q.real() ? p.real() < q.real() : p.imag() < q.imag();
    });
    return out;
  };
  const auto ef = eigenvalues(field), ep = eigenvalues(plain);
  REQUIRE(ef.size() == 3);
  REQUIRE(ep.size() == 3);
  for (std::size_t k = 0; k < 3; ++k) CHECK(std::abs(ef[k] - ep[k]) <= 1e-9 * std::abs(ep[k]));
  CHECK(ef.back().real() > 0.0);  // levitation is unstable
}

TEST_CASE("IC-fields: what cannot be right is an error naming the field and the port") {
  auto errors_of = [](const Expr& h, std::vector<bool> momentum = {}) {
    BondGraphBuilder b;
    FieldLaw law = FieldLaw::from_energy(h, 2, {"coil", "gap"});
    law.momentum = std::move(momentum);
    b.add_field("H", ElementKind::kICField, std::move(law));
    b.add_storage_or_r("m", ElementKind::kI, test::lin(1.0));
    b.add_storage_or_r("c", ElementKind::kC, test::lin(1.0));
    b.add_bond("c", Endpoint{"H", "coil"}).add_bond("m", Endpoint{"H", "gap"});
    return build_errors(b);
  };
  const Expr p1 = sym("p1"), q1 = sym("q1"), p2 = sym("p2"), q2 = sym("q2");
  CHECK(errors_of(p1 * p1 + q1 * q1 + q2 * q2) ==
        std::vector<std::string>{"element 'H' (IC-field): its energy reads both p1 and q1, but "
                                 "port 1 ('coil') is either a momentum port (read as p1) or a "
                                 "displacement port (read as q1)"});
  CHECK(errors_of(p1 * p1) ==
        std::vector<std::string>{"element 'H' (IC-field): its energy reads neither p2 nor q2, so "
                                 "port 2 ('gap') stores nothing; an IC-field's energy reads each "
                                 "port's momentum (p2) or displacement (q2)"});
  CHECK(errors_of(p1 * p1 + q2 * q2, {true, true}) ==
        std::vector<std::string>{"element 'H' (IC-field): its energy reads q2, but port 2 ('gap') "
                                 "is a momentum port (FieldLaw::momentum), read as p2"});
  CHECK(errors_of(p1 * p1 + q2 * q2, {true}) ==
        std::vector<std::string>{"element 'H' (IC-field): 1 port kinds (momentum or displacement) "
                                 "for 2 ports"});
  CHECK(errors_of(p1 * p1 + q2 * q2).empty());
  {
    BondGraphBuilder b;
    b.add_field("H", ElementKind::kICField,
                FieldLaw::linear(Form::kStiffness, {{Expr(1.0), Expr(0.0)}, {Expr(0.0), Expr(1.0)}}));
    b.add_storage_or_r("m", ElementKind::kI, test::lin(1.0));
    b.add_storage_or_r("c", ElementKind::kC, test::lin(1.0));
    b.add_bond("c", Endpoint{"H", "p1"}).add_bond("m", Endpoint{"H", "p2"});
    CHECK(build_errors(b) ==
          std::vector<std::string>{"element 'H' (IC-field): a stiffness matrix is not the law of "
                                   "an IC-field; an IC-field takes an energy"});
  }
  // A nonlinear energy with its displacement port's effort imposed, linear in that
  // displacement: the effort cannot fix it.
  {
    BondGraphBuilder b;
    b.add_element("E", ElementKind::kSe, sym("E"));
    b.add_storage_or_r("c", ElementKind::kC, test::lin(1.0));
    b.add_field("H", ElementKind::kICField,
                FieldLaw::from_energy(p1 * p1 * (1.0 + q2), 2, {"coil", "gap"}));
    b.add_bond("c", Endpoint{"H", "coil"}).add_bond("E", Endpoint{"H", "gap"});
    CHECK_THROWS_WITH_AS((void)derive(b.build()),
                         "error: 'H' (IC-field): port gap is in derivative causality and its "
                         "energy is not quadratic: its second derivative in q2 is zero whatever "
                         "the state (the energy is linear in q2), so the imposed effort cannot "
                         "fix the port's displacement; give the port integral causality",
                         Error);
  }
}
