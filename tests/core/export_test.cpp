#include "bondgraph/export.hpp"
#include "bondgraph/linearize.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <sstream>

#include <doctest/doctest.h>
#include <nlohmann/json.hpp>

#include "bondgraph/examples.hpp"
#include "test_util.hpp"

using namespace bondgraph;
using namespace bondgraph::test;
using K = ElementKind;

namespace {

// A nonlinear model with every feature the C export must carry: nonlinear laws, a modulated
// transformer, parameters with dotted names, an output.
BondGraph nonlinear_model() {
  BondGraphBuilder g;
  const Expr q = sym("q"), f = sym("f");
  g.add_parameter("m", 1.5)
      .add_parameter("k", 4.0)
      .add_parameter("k3", 2.0)
      .add_parameter("c", 0.2)
      .add_parameter("c2", 0.1)
      .add_parameter("front.ratio", 0.8);
  g.add_element("F", K::kSe, sym("force"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m", K::kI, lin("m"))
      .add_element("lever", K::kMTF, sym("front.ratio") * (1.0 + 0.5 * sym("theta")))
      .add_junction("tip", K::kOne)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::effort(sym("k") * q + sym("k3") * pow(q, 3.0)))
      .add_storage_or_r("d", K::kR, ConstitutiveLaw::effort(sym("c") * f + sym("c2") * f * abs(f)))
      .add_bond("F", "v")
      .add_bond("v", "m")
      .add_bond("v", "lever")
      .add_bond("lever", "tip")
      .add_bond("tip", "k")
      .add_bond("tip", "d");
  return g.build();
}

std::filesystem::path temp_dir(const std::string& name) {
  auto dir = std::filesystem::temp_directory_path() /
             ("bondgraph_export_test_" + name + "_" + std::to_string(std::random_device{}()));
  std::filesystem::create_directories(dir);
  return dir;
}

void write(const std::filesystem::path& p, const std::string& text) {
  std::ofstream(p) << text;
}

std::string run(const std::string& command) {
  std::string out;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  REQUIRE(pipe != nullptr);
  char buf[4096];
  while (std::fgets(buf, sizeof buf, pipe) != nullptr) out += buf;
  const int status = pclose(pipe);
  INFO(command, "\n", out);
  REQUIRE(status == 0);
  return out;
}

// Compiles the exported C with a small driver that reads x and u from argv and prints ẋ, y and
// the Jacobian; returns the numbers printed.
std::vector<double> run_exported_c(const EquationSystem& s, const Eigen::VectorXd& x,
                                   const Eigen::VectorXd& u, const std::string& name) {
  const auto dir = temp_dir(name);
  const CExport c = export_c(s, "model");
  write(dir / "model.h", c.header);
  write(dir / "model.c", c.source);
  // The issue's own acceptance line: the pair compiles with nothing but a C99 compiler.
  run(std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Wextra -Werror -pedantic -c " +
      (dir / "model.c").string() + " -o " + (dir / "model.o").string());
  write(dir / "driver.c", R"(#include <stdio.h>
#include <stdlib.h>
#include "model.h"
int main(int argc, char** argv) {
  double x[MODEL_NUM_STATES + 1], u[MODEL_NUM_INPUTS + 1], xdot[MODEL_NUM_STATES + 1];
  double y[MODEL_NUM_OUTPUTS + 1], jac[MODEL_NUM_STATES * MODEL_NUM_STATES + 1];
  int a = 1;
  for (int i = 0; i < MODEL_NUM_STATES; ++i) x[i] = atof(argv[a++]);
  for (int j = 0; j < MODEL_NUM_INPUTS; ++j) u[j] = atof(argv[a++]);
  (void)argc;
  model_rhs(0.0, x, u, NULL, &model_default_params, xdot, y);
  model_jacobian(0.0, x, u, NULL, &model_default_params, jac);
  for (int i = 0; i < MODEL_NUM_STATES; ++i) printf("%.17g\n", xdot[i]);
  for (int k = 0; k < MODEL_NUM_OUTPUTS; ++k) printf("%.17g\n", y[k]);
  for (int k = 0; k < MODEL_NUM_STATES * MODEL_NUM_STATES; ++k) printf("%.17g\n", jac[k]);
  return 0;
}
)");
  run(std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Werror -O1 " + (dir / "driver.c").string() +
      " " + (dir / "model.o").string() + " -lm -o " + (dir / "driver").string());
  std::string args;
  char buf[40];
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    std::snprintf(buf, sizeof buf, " %.17g", x[i]);
    args += buf;
  }
  for (Eigen::Index j = 0; j < u.size(); ++j) {
    std::snprintf(buf, sizeof buf, " %.17g", u[j]);
    args += buf;
  }
  std::istringstream in(run((dir / "driver").string() + args));
  std::vector<double> values;
  for (double v; in >> v;) values.push_back(v);
  std::filesystem::remove_all(dir);
  return values;
}

// The exported ẋ and y equal the library's; the exported Jacobian equals central differences
// of the library's f.
void check_c_export(const EquationSystem& s, const std::string& name) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> d(-1.5, 1.5);
  const auto n = static_cast<Eigen::Index>(s.states().size());
  const auto m = static_cast<Eigen::Index>(s.inputs().size());
  const auto p = static_cast<Eigen::Index>(s.outputs().size());
  Eigen::VectorXd x(n), u(m);
  for (Eigen::Index i = 0; i < n; ++i) x[i] = d(rng);
  for (Eigen::Index j = 0; j < m; ++j) u[j] = d(rng);
  const std::vector<double> c = run_exported_c(s, x, u, name);
  REQUIRE(c.size() == static_cast<std::size_t>(n + p + n * n));
  Eigen::VectorXd xdot, y;
  s.evaluate(x, u, 0.0, xdot, &y);
  for (Eigen::Index i = 0; i < n; ++i)
    CHECK(c[static_cast<std::size_t>(i)] == doctest::Approx(xdot[i]).epsilon(1e-13));
  for (Eigen::Index k = 0; k < p; ++k)
    CHECK(c[static_cast<std::size_t>(n + k)] == doctest::Approx(y[k]).epsilon(1e-13));
  for (Eigen::Index j = 0; j < n; ++j) {
    const double h = 1e-6 * std::max(1.0, std::abs(x[j]));
    Eigen::VectorXd xp = x, xm = x, fp, fm;
    xp[j] += h;
    xm[j] -= h;
    s.evaluate(xp, u, 0.0, fp);
    s.evaluate(xm, u, 0.0, fm);
    for (Eigen::Index i = 0; i < n; ++i) {
      const double fd = (fp[i] - fm[i]) / (2 * h);
      INFO("d f", i, " / d x", j);
      CHECK(c[static_cast<std::size_t>(n + p + i * n + j)] ==
            doctest::Approx(fd).epsilon(1e-6).scale(1.0));
    }
  }
}

// The C export of a DAE, compiled with a driver that reads points (x, z, u) from a file and
// prints, for each, ẋ, y, the residual g and the Jacobian of [f; g] with respect to [x; z].
std::vector<double> run_exported_dae(const EquationSystem& s,
                                     const std::vector<Eigen::VectorXd>& points,
                                     const std::string& name) {
  const auto dir = temp_dir(name);
  const CExport c = export_c(s, "model");
  write(dir / "model.h", c.header);
  write(dir / "model.c", c.source);
  run(std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Wextra -Werror -pedantic -c " +
      (dir / "model.c").string() + " -o " + (dir / "model.o").string());
  write(dir / "driver.c", R"(#include <stdio.h>
#include "model.h"
#define N MODEL_NUM_STATES
#define NZ MODEL_NUM_ALGEBRAIC
#define M MODEL_NUM_INPUTS
int main(void) {
  double in[N + NZ + M + 1], xdot[N + 1], y[MODEL_NUM_OUTPUTS + 1], res[NZ + 1];
  double jac[(N + NZ) * (N + NZ)];
  for (;;) {
    for (int k = 0; k < N + NZ + M; ++k) {
      if (scanf("%lf", &in[k]) != 1) return 0;
    }
    model_rhs(0.0, in, in + N, in + N + NZ, NULL, &model_default_params, xdot, y);
    model_residual(0.0, in, in + N, in + N + NZ, NULL, &model_default_params, res);
    model_jacobian(0.0, in, in + N, in + N + NZ, NULL, &model_default_params, jac);
    for (int i = 0; i < N; ++i) printf("%.17g\n", xdot[i]);
    for (int k = 0; k < MODEL_NUM_OUTPUTS; ++k) printf("%.17g\n", y[k]);
    for (int k = 0; k < NZ; ++k) printf("%.17g\n", res[k]);
    for (int k = 0; k < (N + NZ) * (N + NZ); ++k) printf("%.17g\n", jac[k]);
  }
}
)");
  run(std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Werror -O1 " + (dir / "driver.c").string() +
      " " + (dir / "model.o").string() + " -lm -o " + (dir / "driver").string());
  std::string input;
  char buf[40];
  for (const Eigen::VectorXd& w : points) {
    for (Eigen::Index i = 0; i < w.size(); ++i) {
      std::snprintf(buf, sizeof buf, "%.17g ", w[i]);
      input += buf;
    }
    input += '\n';
  }
  write(dir / "points.txt", input);
  std::istringstream in(run((dir / "driver").string() + " < " + (dir / "points.txt").string()));
  std::vector<double> values;
  for (double v; in >> v;) values.push_back(v);
  std::filesystem::remove_all(dir);
  return values;
}

// At random (x, z, u) the exported ẋ, y and g equal the library's evaluate() to 1e-12 relative;
// the exported Jacobian of [f; g] equals central differences of the library's [f; g], step
// h = 1e-6 max(1, |w_j|), to 1e-6 relative (the differences' own error is O(h²) here). Errors
// are relative to max(1, |reference|); the largest are reported (doctest -s shows them).
void check_dae_export(const EquationSystem& s, const std::string& name, unsigned seed) {
  REQUIRE(s.is_dae());
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> d(-1.5, 1.5);
  const auto n = static_cast<Eigen::Index>(s.states().size());
  const auto nz = static_cast<Eigen::Index>(s.algebraic().size());
  const auto m = static_cast<Eigen::Index>(s.inputs().size());
  const auto p = static_cast<Eigen::Index>(s.outputs().size());
  const Eigen::Index nw = n + nz;
  std::vector<Eigen::VectorXd> points(4, Eigen::VectorXd(nw + m));
  for (Eigen::VectorXd& w : points) {
    for (Eigen::Index i = 0; i < w.size(); ++i) w[i] = d(rng);
  }
  const std::vector<double> c = run_exported_dae(s, points, name);
  const auto per_point = static_cast<std::size_t>(n + p + nz + nw * nw);
  REQUIRE(c.size() == points.size() * per_point);
  // [f; g] of the library at w = [x; z].
  auto library = [&](const Eigen::VectorXd& w, const Eigen::VectorXd& u, Eigen::VectorXd* y) {
    Eigen::VectorXd xdot, residual;
    s.evaluate(w.head(n), w.segment(n, nz), u, 0.0, xdot, residual, y);
    Eigen::VectorXd fg(nw);
    fg << xdot, residual;
    return fg;
  };
  struct {
    double values = 0.0, jacobian = 0.0;
  } worst;
  for (std::size_t k = 0; k < points.size(); ++k) {
    CAPTURE(k);
    const Eigen::VectorXd w = points[k].head(nw), u = points[k].tail(m);
    const double* out = c.data() + k * per_point;
    Eigen::VectorXd y;
    const Eigen::VectorXd fg = library(w, u, &y);
    Eigen::VectorXd expected(n + p + nz);
    expected << fg.head(n), y, fg.tail(nz);
    for (Eigen::Index i = 0; i < expected.size(); ++i) {
      INFO("value ", i, " of xdot, y, g");
      const double err = std::abs(out[i] - expected[i]) / std::max(1.0, std::abs(expected[i]));
      worst.values = std::max(worst.values, err);
      CHECK(err < 1e-12);
    }
    const double* jac = out + n + p + nz;
    for (Eigen::Index j = 0; j < nw; ++j) {
      const double h = 1e-6 * std::max(1.0, std::abs(w[j]));
      Eigen::VectorXd wp = w, wm = w;
      wp[j] += h;
      wm[j] -= h;
      const Eigen::VectorXd fd = (library(wp, u, nullptr) - library(wm, u, nullptr)) / (2 * h);
      for (Eigen::Index i = 0; i < nw; ++i) {
        INFO("d F", i, " / d w", j);
        const double err = std::abs(jac[i * nw + j] - fd[i]) / std::max(1.0, std::abs(fd[i]));
        worst.jacobian = std::max(worst.jacobian, err);
        CHECK(err < 1e-6);
      }
    }
  }
  MESSAGE(name << ": max relative error of xdot, y, g " << worst.values << ", of the Jacobian "
               << worst.jacobian);
}

std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path);
  REQUIRE(in);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The DAE examples of tests/core/dae_test.cpp.
std::string loop_model(const std::string& r2_law) {
  return "bondgraph 1\n"
         "param R1 = 1\nparam k = 2\nparam R3 = 3\nparam L = 0.5\n"
         "input E = 1\n"
         "Se source = E\n1 a\nR r1 = R1\n0 b\nR r2 : " +
         r2_law +
         "\n1 c\nR r3 = R3\nI coil = L\n"
         "bond source -> a -> r1\nbond a -> b -> r2\nbond b -> c -> r3\nbond c -> coil\n"
         "output i = flow(coil)\n";
}
const char* const kDiodeModel =
    "bondgraph 1\n"
    "param C0 = 0.5\nparam V0 = 0.2\nparam I0 = 0.1\n"
    "C cap = C0\n0 node\nR diode : e = V0*sinh(f/I0)\n"
    "bond node -> cap\nbond node -> diode\n"
    "init cap = 1\n"
    "output v = effort(cap)\n";
const char* const kNonlinearCapacitorModel =
    "bondgraph 1\n"
    "param I = 2\nparam C1 = 0.5\nparam E0 = 1\nparam Q0 = 0.25\n"
    "Sf source = I\n0 node\nC c1 = C1\nC c2 : e = E0*sinh(q/Q0)\n"
    "bond source -> node -> c1\nbond node -> c2\n"
    "output e = effort(c1)\n";
const char* const kNonlinearInertiaModel =
    "bondgraph 1\n"
    "param F = 3\nparam m1 = 2\nparam v0 = 0.5\nparam P0 = 1\n"
    "Se force = F\n1 body\nI m1 = m1\nI m2 : f = v0*sinh(p/P0)\n"
    "bond force -> body -> m1\nbond body -> m2\n"
    "output v = flow(m1)\n";
// A nonlinear inertia whose flow a source sets: its other port variable reads the input's rate
// (the driver passes du = NULL, zero rates, as evaluate() takes them).
const char* const kDrivenInertiaModel =
    "bondgraph 1\n"
    "param v0 = 0.5\nparam P0 = 1\ninput vin = sin(t)\n"
    "Sf drive = vin\n1 body\nI m : f = v0*sinh(p/P0)\nC k = 2\n"
    "bond drive -> body -> m\nbond body -> k\n"
    "output force = effort(m)\n";
// No state at all: a source sets the effort of an R whose law gives the effort, e = f².
const char* const kNoStateModel =
    "bondgraph 1\ninput u = 1 - 2*step(t - 0.55)\n"
    "Se source = u\nR r : e = f*f\n"
    "bond source -> r\n"
    "output i = flow(r)\n";

}  // namespace

TEST_CASE("Export: C identifiers") {
  CHECK(c_identifier("front.spring") == "front_spring");
  CHECK(c_identifier("1a") == "_1a");
  CHECK(c_identifier("p_m") == "p_m");
  CHECK(c_identifier("") == "_");
  // keywords of C, C++ and Octave, and macros of the headers, are kept out
  CHECK(c_identifier("long") == "long_");
  CHECK(c_identifier("class") == "class_");
  CHECK(c_identifier("end") == "end_");
  CHECK(c_identifier("NAN") == "NAN_");
  CHECK(c_identifier("longer") == "longer");
}

TEST_CASE("Export: LaTeX of the series RLC") {
  CHECK(export_latex(derive(series_rlc())) ==
        "\\begin{align}\n"
        "  \\dot{p}_{L} &= V - \\frac{R \\, p_{L}}{L} - \\frac{q_{C}}{C} \\\\\n"
        "  \\dot{q}_{C} &= \\frac{p_{L}}{L}\n"
        "\\end{align}\n");
}

// The export is streamed element by element; its text must stay what nlohmann's dump(2) of the
// whole document writes (the format before streaming), for every shipped model, a DAE among them.
TEST_CASE("Export: streamed JSON is byte for byte the document's dump(2)") {
  const std::vector<std::filesystem::path> files =
      test::shipped_models({"models/examples", "models/truck"});
  REQUIRE(files.size() >= 10);
  for (const auto& file : files) {
    CAPTURE(file.string());
    SourceManager sources;
    const Model m = load_model(file, sources);
    DerivationOptions d;
    d.outputs = m.outputs;
    const EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
    std::ostringstream streamed;
    export_json(s, streamed);
    CHECK(streamed.str() == export_json(s));
    CHECK(nlohmann::json::parse(streamed.str()).dump(2) + "\n" == streamed.str());
  }
}

// The program's steps and the energy sums are written from the system's compact form, without
// building their expressions, where their shape allows; the text and trees must be what
// program_step(k) and the power sums give. Among the models: nonlinear laws (steps with a general
// part, written the general way), a junction whose sum holds -1, 1 and other coefficients, and a
// bond between a flow source and an effort source, whose two supplied-power terms are of one
// bond (sum() groups them: the general way again).
TEST_CASE("Export: JSON program steps and energy sums are what program_step() prints") {
  std::function<nlohmann::json(const Expr&)> tree = [&](const Expr& e) -> nlohmann::json {
    if (e.is_number()) return {{"num", e.value()}};
    if (e.is_symbol()) return {{"sym", e.name()}};
    nlohmann::json args = nlohmann::json::array();
    for (const Expr& a : e.operands()) args.push_back(tree(a));
    nlohmann::json t = {{"args", args}};
    switch (e.kind()) {
      case Expr::Kind::kAdd: t["op"] = "add"; break;
      case Expr::Kind::kMul: t["op"] = "mul"; break;
      case Expr::Kind::kPow: t["op"] = "pow"; break;
      default: t["fn"] = std::string(function_name(e.function())); t["op"] = "call";
    }
    return t;
  };
  std::vector<EquationSystem> systems;
  for (const auto& file : test::shipped_models({"models/examples", "models/truck"})) {
    SourceManager sources;
    const Model m = load_model(file, sources);
    systems.push_back(derive_equations(m.graph, assign_causality(m.graph)));
  }
  systems.push_back(derive(examples::mass_spring_damper_chain(5)));
  SourceManager sources;
  const Model scaled = parse_model(
      "bondgraph 1\nparam k = 3\nSe F = 2\n1 v\nI m = 0.5\nR r = 1 / k\nR s = 4\n"
      "C c = k^2\nbond F -> v -> m\nbond v -> r\nbond v -> s\nbond v -> c\n",
      "scaled.bg", sources);
  systems.push_back(derive_equations(scaled.graph, assign_causality(scaled.graph)));
  const Model sources_only =
      parse_model("bondgraph 1\nSe e = 2\nSf f = 3\nbond e -> f\n", "sources.bg", sources);
  systems.push_back(derive_equations(sources_only.graph, assign_causality(sources_only.graph)));
  CHECK(systems.back().supplied_power().to_string() == "0");
  for (const EquationSystem& s : systems) {
    const nlohmann::json j = nlohmann::json::parse(export_json(s));
    REQUIRE(j["program"].size() == s.program_size());
    for (std::size_t k = 0; k < s.program_size(); ++k) {
      const Assignment a = s.program_step(k);
      CAPTURE(a.name);
      CHECK(j["program"][k]["name"] == a.name);
      CHECK(j["program"][k]["value"] == a.value.to_string());
      CHECK(j["program"][k]["tree"] == tree(a.value));
    }
    CHECK(j["energy"]["storage_power"] == s.storage_power().to_string());
    CHECK(j["energy"]["dissipated_power"] == s.dissipated_power().to_string());
    CHECK(j["energy"]["supplied_power"] == s.supplied_power().to_string());
  }
}

// Strings the writer copies as they are (plain printable ASCII) and those it leaves to nlohmann
// (quotes, backslashes, UTF-8, control characters), short and longer than its 64 kB buffer.
TEST_CASE("Export: streamed JSON strings are escaped as dump() escapes them") {
  const EquationSystem s = derive(examples::quarter_car());
  for (const std::string& unit : {std::string("N*s/m"), std::string("\xce\xa9 \"q\" \\ \t"),
                                  std::string(70000, 'x'), std::string(70000, 'x') + "\""}) {
    CAPTURE(unit.size());
    std::ostringstream out;
    export_json(s, out, [&](const std::string&) { return unit; });
    const nlohmann::json j = nlohmann::json::parse(out.str());
    CHECK(j.dump(2) + "\n" == out.str());
    CHECK(j["states"][0]["unit"] == unit);
  }
}

TEST_CASE("Export: JSON writes dense matrices up to 100 states, sparse ones always") {
  DerivationOptions d;
  d.symbolic_limit = 0;
  for (const std::size_t cells : {50U, 51U}) {  // 99 and 101 states
    CAPTURE(cells);
    const EquationSystem s = derive(examples::mass_spring_damper_chain(cells), d);
    const std::string text = export_json(s);
    const nlohmann::json j = nlohmann::json::parse(text);
    CHECK(j.dump(2) + "\n" == text);
    const auto n = s.states().size();
    CHECK(j["linear"]["sparse"]["A"]["rows"] == n);
    CHECK(j["linear"]["sparse"]["A"]["entries"].size() ==
          static_cast<std::size_t>(s.linear().A_sparse.nonZeros()));
    CHECK(j["linear"].contains("A") == (n <= 100));
    CHECK(j["linear"].contains("D") == (n <= 100));
    if (n <= 100) {
      CHECK(j["linear"]["A"].size() == n);
      CHECK(j["linear"]["A"][0].size() == n);
    }
  }
}

TEST_CASE("Export: JSON carries names, equations, trees and matrices") {
  const EquationSystem s = derive(examples::quarter_car());
  const nlohmann::json j = nlohmann::json::parse(export_json(s));
  CHECK(j["format"] == "bondgraph-equations");
  CHECK(j["version"] == 1);
  REQUIRE(j["states"].size() == 4);
  CHECK(j["states"][0]["name"] == "q_kt");
  CHECK(j["states"][0]["element"] == "kt");
  CHECK(j["states"][0]["kind"] == "displacement");
  CHECK(j["states"][1]["kind"] == "momentum");
  CHECK(j["inputs"][0]["name"] == "road");
  CHECK(j["program"].size() == s.program_size());
  CHECK(j["state_equations"][1]["explicit"] == "kt*q_kt - ks*q_ks - cs*(p_mu/mu - p_ms/ms)");
  for (Eigen::Index r = 0; r < 4; ++r) {
    for (Eigen::Index c = 0; c < 4; ++c) {
      CHECK(j["linear"]["A"][static_cast<std::size_t>(r)][static_cast<std::size_t>(c)]
                .get<double>() == s.linear().A(r, c));
    }
  }
  CHECK(j["linear"]["symbolic"]["A"][1][1] == "-cs/mu");
  // The expression tree evaluates to the same value as the string it stands beside.
  std::function<double(const nlohmann::json&)> eval = [&](const nlohmann::json& t) -> double {
    if (t.contains("num")) return t["num"].get<double>();
    if (t.contains("sym")) {
      const std::string name = t["sym"];
      return s.parameter_values().count(name) ? s.parameter_values().at(name) : 0.5;
    }
    double acc = t["op"] == "mul" ? 1.0 : 0.0;
    if (t["op"] == "pow") return std::pow(eval(t["args"][0]), eval(t["args"][1]));
    for (const auto& a : t["args"]) acc = t["op"] == "mul" ? acc * eval(a) : acc + eval(a);
    return acc;
  };
  auto values = s.parameter_values();
  for (const auto& st : s.states()) values[st.name] = 0.5;
  values["road"] = 0.5;
  CHECK(eval(j["state_equations"][1]["explicit_tree"]) ==
        doctest::Approx(s.explicit_state_equations()[1].evaluate(values)));
}

TEST_CASE("Export: the C pair compiles with cc -std=c99 -Wall -Werror and matches the library") {
  SUBCASE("quarter car") {
    check_c_export(derive(examples::quarter_car()), "quarter_car");
  }
  SUBCASE("nonlinear laws and a modulated transformer") {
    DerivationOptions o;
    o.outputs = {{"spring_force", OutputRequest::Kind::kEffort, "k", {}}};
    check_c_export(derive(nonlinear_model(), o), "nonlinear");
  }
  SUBCASE("two rigidly joined inertias (derivative causality)") {
    BondGraphBuilder g;
    g.add_parameter("m1", 1.5).add_parameter("m2", 3.5).add_parameter("k", 10.0);
    g.add_element("F", K::kSe, sym("F"))
        .add_junction("v", K::kOne)
        .add_storage_or_r("m1", K::kI, lin("m1"))
        .add_storage_or_r("m2", K::kI, lin("m2"))
        .add_junction("s", K::kZero)
        .add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(0.1))
        .add_element("ground", K::kSf, 0.0)
        .add_bond("F", "v")
        .add_bond("v", "m1")
        .add_bond("v", "m2")
        .add_bond("v", "s")
        .add_bond("s", "k")
        .add_bond("ground", "s");
    check_c_export(derive(g.build()), "inertias");
  }
  SUBCASE("parameters named like C and C++ keywords") {
    BondGraphBuilder g;
    g.add_parameter("long", 2.0).add_parameter("double", 3.0).add_parameter("class", 40.0);
    g.add_element("F", K::kSe, sym("class"))
        .add_junction("v", K::kOne)
        .add_storage_or_r("mass", K::kI, ConstitutiveLaw::linear(sym("long") * sym("double")))
        .add_storage_or_r("damper", K::kR, lin("double"))
        .add_bond("F", "v")
        .add_bond("v", "mass")
        .add_bond("v", "damper");
    const EquationSystem s = derive(g.build());
    CHECK(export_c(s, "model").header.find("double long_;") != std::string::npos);
    check_c_export(s, "keywords");
  }
  SUBCASE("a large model on the program path") {
    DerivationOptions o;
    o.symbolic_limit = 0;
    check_c_export(derive(examples::mass_spring_damper_chain(12), o), "chain");
  }
}

TEST_CASE("Export: Octave function file") {
  const std::string m = export_octave(derive(series_rlc()), "rlc_rhs");
  CHECK(m.rfind("function [xdot, y] = rlc_rhs(t, x, u, p)\n", 0) == 0);
  CHECK(m.find("    p.R = 2;\n") != std::string::npos);
  CHECK(m.find("  xdot(1) = e_b3;\n") != std::string::npos);
  CHECK(m.find("  e_b1 = u(1);\n") != std::string::npos);
  CHECK(m.find("  %   x(1) p_L\n") != std::string::npos);
  CHECK(m.substr(m.size() - 4) == "end\n");
}

TEST_CASE("Export: the C pair of a DAE takes z, gives the residual and the full Jacobian") {
  using test::parse_and_derive;
  const std::string loop_file =
      read_text(std::filesystem::path(BONDGRAPH_SOURCE_DIR) / "models/examples/nonlinear_loop.bg");
  SUBCASE("nonlinear resistor loop, torn (models/examples/nonlinear_loop.bg)") {
    const EquationSystem s = parse_and_derive(loop_file).system;
    REQUIRE(s.algebraic().at(0).kind == AlgebraicVariable::Kind::kLoop);
    check_dae_export(s, "loop_torn", 11);
  }
  SUBCASE("the same loop on the program path (no explicit forms)") {
    DerivationOptions o;
    o.symbolic_limit = 0;
    const EquationSystem s = parse_and_derive(loop_file, o).system;
    REQUIRE_FALSE(s.has_explicit_form());
    check_dae_export(s, "loop_program", 12);
  }
  SUBCASE("the loop's R law written for the other causality") {
    const EquationSystem s = parse_and_derive(loop_model("e = k*f*abs(f)")).system;
    REQUIRE(s.algebraic().at(0).kind == AlgebraicVariable::Kind::kInvertedLaw);
    check_dae_export(s, "loop_inverted", 13);
  }
  SUBCASE("a capacitor discharging through a sinh diode (inverted R law)") {
    const EquationSystem s = parse_and_derive(kDiodeModel).system;
    REQUIRE(s.algebraic().at(0).kind == AlgebraicVariable::Kind::kInvertedLaw);
    check_dae_export(s, "diode", 14);
  }
  SUBCASE("a nonlinear capacitor in derivative causality") {
    const EquationSystem s = parse_and_derive(kNonlinearCapacitorModel).system;
    REQUIRE(s.algebraic().at(0).kind == AlgebraicVariable::Kind::kStorageState);
    check_dae_export(s, "nonlinear_capacitor", 15);
  }
  SUBCASE("a nonlinear inertia rigidly joined to a linear one") {
    const EquationSystem s = parse_and_derive(kNonlinearInertiaModel).system;
    REQUIRE(s.algebraic().at(0).kind == AlgebraicVariable::Kind::kStorageState);
    check_dae_export(s, "nonlinear_inertia", 16);
  }
  SUBCASE("a nonlinear inertia driven by a flow source (reads the input rate)") {
    const EquationSystem s = parse_and_derive(kDrivenInertiaModel).system;
    REQUIRE(s.algebraic().at(0).kind == AlgebraicVariable::Kind::kStorageState);
    REQUIRE(s.uses_input_rates());
    check_dae_export(s, "driven_inertia", 18);
  }
  SUBCASE("no states, one algebraic variable") {
    const EquationSystem s = parse_and_derive(kNoStateModel).system;
    REQUIRE(s.states().empty());
    check_dae_export(s, "no_state", 17);
  }
}

TEST_CASE("Export: the C header of a DAE names z and keeps the ODE signatures apart") {
  const EquationSystem s = test::parse_and_derive(loop_model("f = sign(e)*sqrt(abs(e)/k)")).system;
  const CExport c = export_c(s, "loop");
  CHECK(c.header.find("#define LOOP_NUM_STATES 1\n#define LOOP_NUM_ALGEBRAIC 1\n") !=
        std::string::npos);
  CHECK(c.header.find(" * x[0] p_coil\n * z[0] f_b4 (algebraic, nonlinear loop torn at 'r2')\n") !=
        std::string::npos);
  CHECK(c.header.find("void loop_rhs(double t, const double* x, const double* z, const double* "
                      "u,\n    const double* du, const loop_params* p, double* xdot, double* "
                      "y);\n") != std::string::npos);
  CHECK(c.header.find("void loop_residual(") != std::string::npos);
  CHECK(c.header.find("jac[i*(n + nz) + j] = d F_i / d w_j") != std::string::npos);
  // The algebraic variable is read from z, never computed as a local.
  CHECK(c.source.find("const double f_b4 ") == std::string::npos);
  CHECK(c.source.find("z[0]") != std::string::npos);
  // An ODE keeps its signatures and has no algebraic count.
  const CExport ode = export_c(derive(series_rlc()), "rlc");
  CHECK(ode.header.find("NUM_ALGEBRAIC") == std::string::npos);
  CHECK(ode.header.find("rlc_residual") == std::string::npos);
  CHECK(ode.header.find("void rlc_rhs(double t, const double* x, const double* u, const double* "
                        "du,\n") != std::string::npos);
}

namespace {

// Every e_/f_/der_ variable an Octave line reads was assigned on an earlier line, and every
// x(i), z(k), y(i), yp(i) index is in range: the file runs top to bottom without an undefined
// name. (Octave is not installed on the build machine, so the file is checked as text; its
// expressions come from the same printer as the C export, which is checked numerically.)
void check_octave_structure(const std::string& m, std::size_t n, std::size_t nz) {
  std::set<std::string> assigned;
  std::istringstream lines(m);
  std::size_t res_lines = 0;
  for (std::string line; std::getline(lines, line);) {
    const auto first = line.find_first_not_of(' ');
    if (first == std::string::npos || line[first] == '%') continue;
    const auto eq = line.find(" = ");
    if (line.rfind("function", 0) == 0 || eq == std::string::npos) continue;
    const std::string lhs = line.substr(first, eq - first);
    const std::string rhs = line.substr(eq + 3);
    if (lhs.rfind("res(", 0) == 0) ++res_lines;
    for (std::size_t i = 0; i < rhs.size();) {
      if (!(std::isalpha(static_cast<unsigned char>(rhs[i])) || rhs[i] == '_') ||
          (i > 0 && (std::isalnum(static_cast<unsigned char>(rhs[i - 1])) || rhs[i - 1] == '.' ||
                     rhs[i - 1] == '_'))) {
        ++i;
        continue;
      }
      std::size_t e = i;
      while (e < rhs.size() && (std::isalnum(static_cast<unsigned char>(rhs[e])) || rhs[e] == '_'))
        ++e;
      const std::string word = rhs.substr(i, e - i);
      INFO(line);
      if (word.rfind("e_", 0) == 0 || word.rfind("f_", 0) == 0 || word.rfind("der_", 0) == 0) {
        CHECK(assigned.count(word) == 1);
      }
      if ((word == "x" || word == "z" || word == "y" || word == "yp") && e < rhs.size() &&
          rhs[e] == '(') {
        const std::size_t limit = word == "x" ? n : word == "z" ? nz : n + nz;
        const auto close = rhs.find_first_of(":)", e);
        const int index = std::stoi(rhs.substr(e + 1, close - e - 1));
        CHECK(index >= 1);
        CHECK(static_cast<std::size_t>(index) <= limit);
      }
      i = e;
    }
    assigned.insert(lhs);
  }
  CHECK(res_lines == (nz > 0 ? nz + (n > 0 ? 1 : 0) : 0));  // an ODE has none
}

}  // namespace

TEST_CASE("Export: the Octave file of a DAE is an ode15i residual with a decic recipe") {
  SUBCASE("nonlinear loop") {
    const EquationSystem s =
        test::parse_and_derive(loop_model("f = sign(e)*sqrt(abs(e)/k)")).system;
    const std::string m = export_octave(s, "loop_res");
    CHECK(m.rfind("function [res, out] = loop_res(t, y, yp, u, p)\n", 0) == 0);
    CHECK(m.find("  %   y(1) p_coil (state x(1))\n"
                 "  %   y(2) f_b4 (algebraic z(1), nonlinear loop torn at 'r2')\n"
                 "  %   u(1) source (signal: E)\n"
                 "  %   out(1) i\n") != std::string::npos);
    CHECK(m.find("  %   [y0, yp0] = decic(@loop_res, 0, y0, [ones(1, 1); zeros(1, 1)], yp0, "
                 "zeros(2, 1));\n") != std::string::npos);
    CHECK(m.find("  %   [t, y] = ode15i(@loop_res, [0, t_end], y0, yp0);\n") != std::string::npos);
    CHECK(m.find("  if nargin < 4 || isempty(u)\n") != std::string::npos);
    CHECK(m.find("  x = y(1:1);\n  z = y(2:2);\n") != std::string::npos);
    CHECK(m.find("  res(1:1) = yp(1:1) - xdot;\n") != std::string::npos);
    // The residual line is the library's residual in Octave syntax, reading z(1).
    const auto at = m.find("  res(2) = ");
    REQUIRE(at != std::string::npos);
    CHECK(m.find("z(1)", at) < m.find('\n', at));
    const auto listed = m.find("f_b4 (algebraic");
    CHECK(m.find("f_b4", listed + 1) == std::string::npos);  // read as z(1), only listed
    CHECK(m.substr(m.size() - 4) == "end\n");
    check_octave_structure(m, 1, 1);
  }
  SUBCASE("nonlinear capacitor in derivative causality") {
    const EquationSystem s = test::parse_and_derive(kNonlinearCapacitorModel).system;
    const std::string m = export_octave(s, "caps");
    CHECK(m.find("decic(@caps, 0, y0, [ones(1, 1); zeros(1, 1)], yp0, zeros(2, 1))") !=
          std::string::npos);
    check_octave_structure(m, s.states().size(), s.algebraic().size());
  }
  SUBCASE("no states") {
    const EquationSystem s = test::parse_and_derive(kNoStateModel).system;
    const std::string m = export_octave(s, "direct");
    CHECK(m.find("decic(@direct, 0, y0, [ones(0, 1); zeros(1, 1)], yp0, zeros(1, 1))") !=
          std::string::npos);
    CHECK(m.find("res(1:0)") == std::string::npos);
    check_octave_structure(m, 0, 1);
  }
}

namespace {

// A model read from a file, or from text, with `--set` overrides.
struct ModelSource {
  std::string name;
  std::filesystem::path file;  // empty: `text`
  std::string text;
};
Model read_model(const ModelSource& src, const ParseOptions& po = {}) {
  SourceManager sources;
  try {
    return src.file.empty() ? parse_model(src.text, src.name + ".bg", sources, po)
                            : load_model(src.file, sources, po);
  } catch (const ModelError& e) {
    FAIL(sources.render(e.diagnostics()));
    throw;
  }
}
// Why `po` makes `src` another model rather than the same one at other values: a loop bound or
// a name's {EXPR} that stops being a whole number. Empty when it does not.
std::string structural(const ModelSource& src, const ParseOptions& po) {
  SourceManager sources;
  try {
    (void)(src.file.empty() ? parse_model(src.text, src.name + ".bg", sources, po)
                            : load_model(src.file, sources, po));
  } catch (const ModelError& e) {
    for (const Diagnostic& d : e.diagnostics()) {
      if (d.message.find("is not a whole number") != std::string::npos ||
          d.message.find("a name takes whole numbers") != std::string::npos)
        return d.message;
    }
  }
  return {};
}
EquationSystem derive_model(const Model& m, DerivationOptions d) {
  d.outputs = m.outputs;
  return derive_equations(m.graph, assign_causality(m.graph), d);
}

// A resistor ladder with no storage between its rungs: one algebraic loop of 8·rungs − 2
// unknowns (the junctions' copies among them), every resistance a parameter of its own.
std::string ladder_model(int rungs) {
  std::string t = "bondgraph 1\nparam L = 0.5 [H]\nparam Rc = 0.75 [Ohm]\ninput source = 1\n";
  t += "Se E = source\n";
  std::string previous = "E";
  for (int i = 1; i <= rungs; ++i) {
    const std::string k = std::to_string(i);
    t += "param R" + k + " = " + std::to_string(i) + ".5 [Ohm]\nparam G" + k + " = " +
         std::to_string(2 * i) + ".25 [Ohm]\n";
    t += "1 a" + k + "\nR r" + k + " = R" + k + "\n0 b" + k + "\nR g" + k + " = G" + k + "\n";
    t += "bond " + previous + " -> a" + k + " -> r" + k + "\nbond a" + k + " -> b" + k + " -> g" +
         k + "\n";
    previous = "b" + k;
  }
  t += "1 c\nR rc = Rc\nI coil = L\nbond " + previous + " -> c -> rc\nbond c -> coil\n";
  t += "output i = flow(coil)\noutput v = effort(g1)\n";
  return t;
}

// The C pair of `s` compiled with a driver that reads records "count (index value)... x z u"
// from a file, sets those parameters of a copy of the defaults, and prints ẋ, y, the residuals
// of a DAE and the Jacobian. Returns the numbers printed, NaN as NaN.
std::vector<double> run_exported_with_params(const EquationSystem& s, const std::string& records,
                                             const std::string& name) {
  const auto dir = temp_dir(name);
  const CExport c = export_c(s, "model");
  write(dir / "model.h", c.header);
  write(dir / "model.c", c.source);
  run(std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Wextra -Werror -pedantic -c " +
      (dir / "model.c").string() + " -o " + (dir / "model.o").string());
  const bool dae = s.is_dae();
  std::string set;
  for (std::size_t k = 0; k < s.parameters().size(); ++k) {
    set += "    case " + std::to_string(k) + ": p->" + c_identifier(s.parameters()[k].name) +
           " = v; break;\n";
  }
  // The sizes' macros are not parameter names (the truck has a parameter M).
  std::string driver = "#include <stdio.h>\n#include \"model.h\"\n#define BG_N MODEL_NUM_STATES\n";
  driver += dae ? "#define BG_NZ MODEL_NUM_ALGEBRAIC\n" : "#define BG_NZ 0\n";
  driver += "#define BG_M MODEL_NUM_INPUTS\n#define BG_P MODEL_NUM_OUTPUTS\n";
  driver +=
      "static void set(model_params* p, int k, double v) {\n  (void)p;\n  (void)v;\n"
      "  switch (k) {\n" +
      set + "    default: break;\n  }\n}\n";
  driver += R"(int main(void) {
  double in[BG_N + BG_NZ + BG_M + 1], xdot[BG_N + 1], y[BG_P + 1], res[BG_NZ + 1], jac[(BG_N + BG_NZ) * (BG_N + BG_NZ) + 1];
  (void)res;
  for (;;) {
    int count;
    if (scanf("%d", &count) != 1) return 0;
    model_params p = model_default_params;
    for (int c = 0; c < count; ++c) {
      int k;
      double v;
      if (scanf("%d %lf", &k, &v) != 2) return 1;
      set(&p, k, v);
    }
    for (int k = 0; k < BG_N + BG_NZ + BG_M; ++k) {
      if (scanf("%lf", &in[k]) != 1) return 1;
    }
)";
  driver += dae ? "    model_rhs(0.0, in, in + BG_N, in + BG_N + BG_NZ, NULL, &p, xdot, y);\n"
                  "    model_residual(0.0, in, in + BG_N, in + BG_N + BG_NZ, NULL, &p, res);\n"
                  "    model_jacobian(0.0, in, in + BG_N, in + BG_N + BG_NZ, NULL, &p, jac);\n"
                : "    model_rhs(0.0, in, in + BG_N, NULL, &p, xdot, y);\n"
                  "    model_jacobian(0.0, in, in + BG_N, NULL, &p, jac);\n";
  driver += R"(    for (int i = 0; i < BG_N; ++i) printf("%.17g\n", xdot[i]);
    for (int k = 0; k < BG_P; ++k) printf("%.17g\n", y[k]);
    for (int k = 0; k < BG_NZ; ++k) printf("%.17g\n", res[k]);
    for (int k = 0; k < (BG_N + BG_NZ) * (BG_N + BG_NZ); ++k) printf("%.17g\n", jac[k]);
  }
}
)";
  write(dir / "driver.c", driver);
  run(std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Werror -O1 " + (dir / "driver.c").string() +
      " " + (dir / "model.o").string() + " -lm -o " + (dir / "driver").string());
  write(dir / "records.txt", records);
  std::istringstream in(run((dir / "driver").string() + " < " + (dir / "records.txt").string()));
  std::vector<double> values;
  for (std::string word; in >> word;) values.push_back(std::strtod(word.c_str(), nullptr));
  std::filesystem::remove_all(dir);
  return values;
}

// ẋ, y and the residuals of `s` at w = [x; z], inputs u.
Eigen::VectorXd library_values(const EquationSystem& s, const Eigen::VectorXd& w,
                               const Eigen::VectorXd& u) {
  const auto n = static_cast<Eigen::Index>(s.states().size());
  const auto nz = static_cast<Eigen::Index>(s.algebraic().size());
  Eigen::VectorXd xdot, y, residual;
  if (s.is_dae()) {
    s.evaluate(w.head(n), w.segment(n, nz), u, 0.0, xdot, residual, &y);
  } else {
    s.evaluate(w.head(n), u, 0.0, xdot, &y);
  }
  Eigen::VectorXd out(xdot.size() + y.size() + residual.size());
  out << xdot, y, residual;
  return out;
}

// [f; g] of `s` and its Jacobian in w = [x; z]: A itself for a linear model, else central
// differences with steps 1e-6 max(1, |w_j|). Row-major.
std::vector<double> library_jacobian(const EquationSystem& s, const Eigen::VectorXd& w,
                                     const Eigen::VectorXd& u) {
  const auto n = static_cast<Eigen::Index>(s.states().size());
  const auto nz = static_cast<Eigen::Index>(s.algebraic().size());
  const Eigen::Index nw = n + nz, p = static_cast<Eigen::Index>(s.outputs().size());
  std::vector<double> jac(static_cast<std::size_t>(nw * nw));
  if (s.is_linear()) {
    const Eigen::MatrixXd a(s.linear().A_sparse);
    for (Eigen::Index i = 0; i < n; ++i) {
      for (Eigen::Index j = 0; j < n; ++j) jac[static_cast<std::size_t>(i * n + j)] = a(i, j);
    }
    return jac;
  }
  if (s.has_explicit_form() && nz == 0) {
    // The symbolic derivatives of the explicit form: independent of the program's forward mode,
    // and exact where difference quotients are not (a law with a pole near the point).
    OperatingPoint point{w, u, 0.0};
    const Eigen::MatrixXd a = linearize(s, point).A;
    for (Eigen::Index i = 0; i < n; ++i) {
      for (Eigen::Index j = 0; j < n; ++j) jac[static_cast<std::size_t>(i * n + j)] = a(i, j);
    }
    return jac;
  }
  auto fg = [&](const Eigen::VectorXd& at) {
    const Eigen::VectorXd v = library_values(s, at, u);
    Eigen::VectorXd out(nw);
    out << v.head(n), v.tail(nz);
    (void)p;
    return out;
  };
  for (Eigen::Index j = 0; j < nw; ++j) {
    const double h = 1e-6 * std::max(1.0, std::abs(w[j]));
    Eigen::VectorXd wp = w, wm = w;
    wp[j] += h;
    wm[j] -= h;
    const Eigen::VectorXd d = (fg(wp) - fg(wm)) / (2 * h);
    for (Eigen::Index i = 0; i < nw; ++i) jac[static_cast<std::size_t>(i * nw + j)] = d[i];
  }
  return jac;
}

std::string number_text(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

// Every parameter of the model reaches the exported C, the compiled form and the Octave file:
// each is set alone to 1.1·value + 0.01 (and the parameters that depend on it follow, as they do
// when the model is read with --set), and at random (x, z, u) the exported C with that value in
// its parameter struct, and CompiledSystem with that override, agree to 1e-12 (relative to
// max(1, |value|)) with the library's derivation of the model read with --set. A model whose
// parameters are fixed (EquationSystem::parameters_fixed()) gives NaN instead, and
// CompiledSystem refuses the override.
void check_every_parameter(const ModelSource& src, const DerivationOptions& d,
                           const std::string& label) {
  CAPTURE(label);
  const Model base = read_model(src);
  std::optional<EquationSystem> derived;
  try {
    derived = derive_model(base, d);
  } catch (const Error& e) {
    // Derivative causality through state-modulated elements needs the symbolic form: refused
    // (with this message) on the program path, which is what is checked here.
    REQUIRE(std::string(e.what()).find("small enough to derive symbolically") != std::string::npos);
    MESSAGE(label << ": not derived on this path: " << e.what());
    return;
  }
  const EquationSystem& s = *derived;
  const std::vector<Parameter>& params = s.parameters();
  const auto n = static_cast<Eigen::Index>(s.states().size());
  const auto nz = static_cast<Eigen::Index>(s.algebraic().size());
  const auto m = static_cast<Eigen::Index>(s.inputs().size());
  const auto p = static_cast<Eigen::Index>(s.outputs().size());
  const Eigen::Index nw = n + nz, per_record = n + p + nz + nw * nw;
  const bool fixed = !params.empty() && s.parameters_fixed().has_value();
  constexpr int kPoints = 2;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(-1.5, 1.5);

  // One case per parameter, and the defaults first; each with the parameters it changes.
  struct Case {
    std::vector<std::pair<std::size_t, double>> changed;
    EquationSystem system;
    std::vector<Eigen::VectorXd> w, u;
    // On the program path, the same model derived with its symbolic form: the Jacobian's
    // reference (symbolic, where difference quotients would be inexact near a law's pole).
    std::optional<EquationSystem> symbolic;
  };
  auto symbolic_of = [&](const Model& model) -> std::optional<EquationSystem> {
    if (d.symbolic_limit >= model.graph.num_bonds()) return std::nullopt;
    EquationSystem full = derive_model(model, {});
    if (!full.has_explicit_form() || full.is_dae()) return std::nullopt;
    return full;
  };
  std::vector<Case> cases;
  cases.push_back({{}, s, {}, {}, symbolic_of(base)});
  for (std::size_t k = 0; k < params.size(); ++k) {
    ParseOptions po;
    po.overrides = {{params[k].name, number_text(1.1 * params[k].value + 0.01)}};
    // A loop's bound (the FE beam's element count) shapes the model instead of valuing it: not
    // a parameter this test can move.
    if (std::string problem = structural(src, po); !problem.empty()) {
      MESSAGE(src.name, ": '", params[k].name, "' is structural: ", problem);
      continue;
    }
    const Model changed = read_model(src, po);
    Case c{{}, derive_model(changed, d), {}, {}, symbolic_of(changed)};
    REQUIRE(c.system.parameters().size() == params.size());
    for (std::size_t j = 0; j < params.size(); ++j) {
      REQUIRE(c.system.parameters()[j].name == params[j].name);
      if (c.system.parameters()[j].value != params[j].value)
        c.changed.emplace_back(j, c.system.parameters()[j].value);
    }
    REQUIRE(!c.changed.empty());
    cases.push_back(std::move(c));
  }
  std::string records;
  for (Case& c : cases) {
    REQUIRE(c.system.states().size() == s.states().size());
    REQUIRE(c.system.algebraic().size() == s.algebraic().size());
    REQUIRE(c.system.outputs().size() == s.outputs().size());
    for (int k = 0; k < kPoints; ++k) {
      Eigen::VectorXd w(nw), u(m);
      for (Eigen::Index i = 0; i < nw; ++i) w[i] = uniform(rng);
      for (Eigen::Index j = 0; j < m; ++j) u[j] = uniform(rng);
      // (appended piecewise: GCC 12 warns falsely of `" " + std::string` here, -Wrestrict)
      records.append(std::to_string(c.changed.size()));
      for (const auto& [j, v] : c.changed)
        records.append(" ").append(std::to_string(j)).append(" ").append(number_text(v));
      for (Eigen::Index i = 0; i < nw; ++i) records.append(" ").append(number_text(w[i]));
      for (Eigen::Index j = 0; j < m; ++j) records.append(" ").append(number_text(u[j]));
      records.append("\n");
      c.w.push_back(w);
      c.u.push_back(u);
    }
  }
  const std::vector<double> out = run_exported_with_params(s, records, label);
  REQUIRE(out.size() == cases.size() * kPoints * static_cast<std::size_t>(per_record));

  struct {
    double c = 0.0, compiled = 0.0, jacobian = 0.0;
  } worst;
  std::size_t reaching = 0;  // parameters whose value changes ẋ, y or g
  const std::string octave = export_octave(s, "model_rhs");
  // Parameters the equations read. Others only value a source (an input, which the caller of
  // the export supplies) or an initial state, and so need not appear in the exported code.
  std::set<std::string> read_by_equations;
  auto note_symbols = [&](const Expr& e) {
    for (const std::string& name : e.symbols()) read_by_equations.insert(name);
  };
  for (const Assignment& a : s.program()) note_symbols(a.value);
  for (const Expr& e : s.state_derivatives()) note_symbols(e);
  for (const Expr& e : s.output_values()) note_symbols(e);
  for (const AlgebraicVariable& z : s.algebraic()) note_symbols(z.residual);
  for (const SolvedLoop& l : s.solved_loops()) {
    for (const SolvedLoop::Entry& en : l.matrix) note_symbols(en.value);
  }
  for (std::size_t ci = 0; ci < cases.size(); ++ci) {
    const Case& c = cases[ci];
    CAPTURE(ci);
    const bool refused = fixed && !c.changed.empty();
    std::unordered_map<std::string, double> overrides;
    for (const auto& [j, v] : c.changed) overrides.emplace(params[j].name, v);
    std::optional<CompiledSystem> compiled;
    if (refused) {
      CHECK_THROWS_WITH_AS(CompiledSystem(s, overrides),
                           doctest::Contains("cannot override parameter"), Error);
    } else {
      compiled.emplace(s, overrides);
    }
    bool changes = false;
    for (int k = 0; k < kPoints; ++k) {
      const double* got = out.data() + (ci * kPoints + static_cast<std::size_t>(k)) *
                                           static_cast<std::size_t>(per_record);
      const Eigen::VectorXd expected = library_values(c.system, c.w[k], c.u[k]);
      const Eigen::VectorXd at_defaults = library_values(s, c.w[k], c.u[k]);
      changes = changes || !(expected - at_defaults).isZero(0.0);
      if (refused) {
        for (Eigen::Index i = 0; i < per_record; ++i) CHECK(std::isnan(got[i]));
        continue;
      }
      for (Eigen::Index i = 0; i < expected.size(); ++i) {
        INFO("value ", i, " of xdot, y, g");
        const double err = std::abs(got[i] - expected[i]) / std::max(1.0, std::abs(expected[i]));
        worst.c = std::max(worst.c, err);
        CHECK(err < 1e-12);
      }
      const std::vector<double> jac =
          library_jacobian(c.symbolic ? *c.symbolic : c.system, c.w[k], c.u[k]);
      const double jac_tolerance = c.system.is_linear() ? 1e-12 : 1e-6;
      for (std::size_t e = 0; e < jac.size(); ++e) {
        INFO("Jacobian entry ", e);
        const double err = std::abs(got[static_cast<std::size_t>(n + p + nz) + e] - jac[e]) /
                           std::max(1.0, std::abs(jac[e]));
        worst.jacobian = std::max(worst.jacobian, err);
        CHECK(err < jac_tolerance);
      }
      // The compiled form with the same values as overrides.
      EvaluationWorkspace ws = compiled->workspace();
      std::vector<double> xdot(static_cast<std::size_t>(n)), y(static_cast<std::size_t>(p)),
          res(static_cast<std::size_t>(nz));
      const std::vector<double> x(c.w[k].data(), c.w[k].data() + n),
          z(c.w[k].data() + n, c.w[k].data() + nw), u(c.u[k].data(), c.u[k].data() + m);
      if (nz > 0) {
        compiled->rhs(0.0, x, z, u, {}, xdot, res, ws);
      } else {
        compiled->rhs(0.0, x, u, {}, xdot, ws);
      }
      compiled->outputs(y, ws);
      std::vector<double> mine(xdot);
      mine.insert(mine.end(), y.begin(), y.end());
      mine.insert(mine.end(), res.begin(), res.end());
      for (Eigen::Index i = 0; i < expected.size(); ++i) {
        INFO("compiled value ", i, " of xdot, y, g");
        const double err = std::abs(mine[static_cast<std::size_t>(i)] - expected[i]) /
                           std::max(1.0, std::abs(expected[i]));
        worst.compiled = std::max(worst.compiled, err);
        CHECK(err < 1e-12);
      }
      // A linear model compiled with overrides has the Jacobian of its values, not the system's A.
      if (s.is_linear() && !overrides.empty() && n > 0) {
        REQUIRE(compiled->has_sparse_jacobian());
        std::vector<double> values(compiled->jacobian_columns().size());
        compiled->sparse_jacobian(0.0, x, u, {}, values, ws);
        Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
        for (Eigen::Index i = 0; i < n; ++i) {
          const auto row = static_cast<std::size_t>(i);
          for (std::size_t e = compiled->jacobian_row_begin()[row];
               e < compiled->jacobian_row_begin()[row + 1]; ++e)
            a(i, compiled->jacobian_columns()[e]) = values[e];
        }
        const Eigen::MatrixXd exact(c.system.linear().A_sparse);
        for (Eigen::Index i = 0; i < n; ++i) {
          for (Eigen::Index j = 0; j < n; ++j) {
            const double err =
                std::abs(a(i, j) - exact(i, j)) / std::max(1.0, std::abs(exact(i, j)));
            worst.compiled = std::max(worst.compiled, err);
            CHECK(err < 1e-12);
          }
        }
      }
    }
    if (ci == 0 || !changes) continue;
    ++reaching;
    // The Octave file reads every parameter that matters where the program runs, not only
    // where the defaults are filled in.
    for (const auto& change : c.changed) {
      const std::size_t j = change.first;  // not a structured binding: INFO captures it
      if (read_by_equations.count(params[j].name) == 0) continue;
      const std::string field = "p." + c_identifier(params[j].name);
      bool read = false;
      std::istringstream lines(octave);
      for (std::string line; std::getline(lines, line);) {
        if (line.rfind("    " + field + " = ", 0) == 0) continue;  // the default
        read = read || line.find(field) != std::string::npos;
      }
      INFO("parameter ", params[j].name);
      CHECK(read);
    }
  }
  // The Octave file: the structure checks, and each numerically solved loop assembled from p.
  check_octave_structure(octave, s.states().size(), s.algebraic().size());
  std::size_t numeric_loops = 0;
  for (const SolvedLoop& l : s.solved_loops()) {
    if (l.symbolic) continue;
    ++numeric_loops;
    for (const SolvedLoop::Entry& en : l.matrix) {
      const std::string line =
          "  bg_M(" + std::to_string(en.row + 1) + ", " + std::to_string(en.column + 1) + ") = ";
      const auto at = octave.find(line);
      REQUIRE(at != std::string::npos);
      for (const std::string& name : en.value.symbols()) {
        CHECK(octave.substr(at, octave.find('\n', at) - at).find("p." + c_identifier(name)) !=
              std::string::npos);
      }
    }
  }
  CHECK(octave.find("bg_M \\ bg_r") ==
        (numeric_loops > 0 ? octave.find("bg_M \\ bg_r") : std::string::npos));
  if (fixed) CHECK(octave.find("error('model_rhs: the parameters are fixed") != std::string::npos);
  MESSAGE(label << ": " << params.size() << " parameters, " << reaching << " change f, y or g; "
                << numeric_loops << " numeric loops"
                << std::string(fixed ? ", parameters fixed" : "") << "; max relative error C "
                << worst.c << ", compiled " << worst.compiled << ", Jacobian " << worst.jacobian);
}

}  // namespace

TEST_CASE("Export: every parameter reaches the exported C, the compiled form and the Octave file") {
  const std::filesystem::path root(BONDGRAPH_SOURCE_DIR);
  std::vector<ModelSource> models;
  for (const auto& entry : std::filesystem::directory_iterator(root / "models/examples")) {
    if (entry.path().extension() != ".bg") continue;
    const std::string name = entry.path().stem().string();
    if (name == "fe_beam_consistent") {
      // 40 elements (242 states) export 20 MB of C, which takes a compiler minutes and GB: the
      // same model on 4 elements carries every parameter the same way.
      std::string text = read_text(entry.path());
      const std::string mesh = "param n = 40";
      REQUIRE(text.find(mesh) != std::string::npos);
      text.replace(text.find(mesh), mesh.size(), "param n = 4");
      models.push_back({name + "_4", {}, std::move(text)});
      continue;
    }
    models.push_back({name, entry.path(), {}});
  }
  std::sort(models.begin(), models.end(),
            [](const ModelSource& a, const ModelSource& b) { return a.name < b.name; });
  models.push_back({"tutorial_driven_msd", root / "models/tutorial/driven_msd.bg", {}});
  models.push_back({"tutorial_quarter_car_road", root / "models/tutorial/quarter_car_road.bg", {}});
  models.push_back({"truck_paper", root / "models/truck/paper.bg", {}});
  models.push_back({"ladder", {}, ladder_model(3)});
  {
    // More than 8 unknowns: solved numerically in a small model too.
    const EquationSystem ladder = derive_model(read_model(models.back()), {});
    REQUIRE(ladder.solved_loops().size() == 1);
    CHECK(ladder.solved_loops()[0].unknowns.size() == 22);
    CHECK_FALSE(ladder.solved_loops()[0].symbolic);
    CHECK(ladder.has_explicit_form());
  }
  DerivationOptions program_path;
  program_path.symbolic_limit = 0;  // as above 2000 bonds: the program only, loops numerically
  for (std::size_t i = 0; i < models.size(); ++i) {
    if (!test::in_sample(i, 3)) continue;
    const ModelSource& src = models[i];
    SUBCASE(src.name.c_str()) {
      check_every_parameter(src, {}, src.name);
      check_every_parameter(src, program_path, src.name + "_program");
    }
  }
}

TEST_CASE(
    "Export: a numerically solved loop singular at the parameters given is NaN, not a number") {
  // The resistor loop's currents are (E − R1 i)/(R1 + R2): singular at R2 = −R1.
  const std::filesystem::path file =
      std::filesystem::path(BONDGRAPH_SOURCE_DIR) / "models/examples/resistor_loop.bg";
  DerivationOptions o;
  o.symbolic_limit = 0;
  const EquationSystem s = derive_model(read_model({"resistor_loop", file, {}}), o);
  REQUIRE(s.solved_loops().size() == 1);
  REQUIRE_FALSE(s.solved_loops()[0].symbolic);
  std::size_t r2 = 0;
  while (s.parameters()[r2].name != "R2") ++r2;
  const double r1 = s.parameter_values().at("R1");
  // The defaults, then R2 = −R1: the driver prints ẋ and the Jacobian for each.
  const std::vector<double> out = run_exported_with_params(
      s, "0 0.25 1\n1 " + std::to_string(r2) + " " + number_text(-r1) + " 0.25 1\n", "singular");
  REQUIRE(out.size() == 4);
  Eigen::VectorXd xdot;
  s.evaluate(Eigen::VectorXd::Constant(1, 0.25), Eigen::VectorXd::Constant(1, 1.0), 0.0, xdot);
  CHECK(out[0] == doctest::Approx(xdot[0]).epsilon(1e-13));
  CHECK(std::isnan(out[2]));
  CHECK(std::isnan(out[3]));
  CHECK_THROWS_WITH_AS(
      CompiledSystem(s, {{"R2", -r1}}),
      "the algebraic loop in e_b2, f_b2, e_b3, f_b3, e_b4, f_b4 is singular at the "
      "parameter values given",
      Error);
}

TEST_CASE("Export: JSON carries a numerically solved loop's M and r, and fixed parameters") {
  const std::filesystem::path dir = std::filesystem::path(BONDGRAPH_SOURCE_DIR) / "models/examples";
  DerivationOptions o;
  o.symbolic_limit = 0;
  const EquationSystem loop =
      derive_model(read_model({"resistor_loop", dir / "resistor_loop.bg", {}}), o);
  const nlohmann::json j = nlohmann::json::parse(export_json(loop));
  REQUIRE(j["algebraic_loops"].size() == 1);
  const nlohmann::json& l = j["algebraic_loops"][0];
  CHECK(l["symbolic"] == false);
  CHECK(l["rhs"].size() == l["unknowns"].size());
  CHECK(l["matrix"].size() == loop.solved_loops()[0].matrix.size());
  CHECK(l["matrix"][1] == nlohmann::json::array({0, 1, "-R1"}));
  CHECK_FALSE(j.contains("parameters_fixed"));
  // Symbolic loops keep the short form.
  const nlohmann::json small = nlohmann::json::parse(
      export_json(derive_model(read_model({"resistor_loop", dir / "resistor_loop.bg", {}}), {})));
  CHECK_FALSE(small["algebraic_loops"][0].contains("matrix"));
  const EquationSystem fixed =
      derive_model(read_model({"two_inertias", dir / "two_inertias.bg", {}}), o);
  REQUIRE(fixed.parameters_fixed());
  CHECK(nlohmann::json::parse(export_json(fixed))["parameters_fixed"] == *fixed.parameters_fixed());
}
