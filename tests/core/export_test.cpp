#include "bondgraph/export.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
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
  g.add_parameter("m", 1.5).add_parameter("k", 4.0).add_parameter("k3", 2.0)
      .add_parameter("c", 0.2).add_parameter("c2", 0.1).add_parameter("front.ratio", 0.8);
  g.add_element("F", K::kSe, sym("force"))
      .add_junction("v", K::kOne)
      .add_storage_or_r("m", K::kI, lin("m"))
      .add_element("lever", K::kMTF, sym("front.ratio") * (1.0 + 0.5 * sym("theta")))
      .add_junction("tip", K::kOne)
      .add_storage_or_r("k", K::kC, ConstitutiveLaw::effort(sym("k") * q + sym("k3") * pow(q, 3.0)))
      .add_storage_or_r("d", K::kR, ConstitutiveLaw::effort(sym("c") * f + sym("c2") * f * abs(f)))
      .add_bond("F", "v").add_bond("v", "m").add_bond("v", "lever").add_bond("lever", "tip")
      .add_bond("tip", "k").add_bond("tip", "d");
  return g.build();
}

std::filesystem::path temp_dir(const std::string& name) {
  auto dir = std::filesystem::temp_directory_path() / ("bondgraph_export_test_" + name + "_" +
                                                       std::to_string(std::random_device{}()));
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
std::vector<double> run_exported_c(const EquationSystem& s, const Eigen::VectorXd& x, const Eigen::VectorXd& u,
                                   const std::string& name) {
  const auto dir = temp_dir(name);
  const CExport c = export_c(s, "model");
  write(dir / "model.h", c.header);
  write(dir / "model.c", c.source);
  // The issue's own acceptance line: the pair compiles with nothing but a C99 compiler.
  run(std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Wextra -Werror -pedantic -c " + (dir / "model.c").string() +
      " -o " + (dir / "model.o").string());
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
  run(std::string(BONDGRAPH_CC) + " -std=c99 -Wall -Werror -O1 " + (dir / "driver.c").string() + " " +
      (dir / "model.o").string() + " -lm -o " + (dir / "driver").string());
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
  for (Eigen::Index i = 0; i < n; ++i) CHECK(c[static_cast<std::size_t>(i)] == doctest::Approx(xdot[i]).epsilon(1e-13));
  for (Eigen::Index k = 0; k < p; ++k) CHECK(c[static_cast<std::size_t>(n + k)] == doctest::Approx(y[k]).epsilon(1e-13));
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
      CHECK(c[static_cast<std::size_t>(n + p + i * n + j)] == doctest::Approx(fd).epsilon(1e-6).scale(1.0));
    }
  }
}

}  // namespace

TEST_CASE("Export: C identifiers") {
  CHECK(c_identifier("front.spring") == "front_spring");
  CHECK(c_identifier("1a") == "_1a");
  CHECK(c_identifier("p_m") == "p_m");
  CHECK(c_identifier("") == "_");
}

TEST_CASE("Export: LaTeX of the series RLC") {
  CHECK(export_latex(derive(series_rlc())) ==
        "\\begin{align}\n"
        "  \\dot{p}_{L} &= V - \\frac{R \\, p_{L}}{L} - \\frac{q_{C}}{C} \\\\\n"
        "  \\dot{q}_{C} &= \\frac{p_{L}}{L}\n"
        "\\end{align}\n");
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
      CHECK(j["linear"]["A"][static_cast<std::size_t>(r)][static_cast<std::size_t>(c)].get<double>() ==
            s.linear().A(r, c));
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
  SUBCASE("quarter car") { check_c_export(derive(examples::quarter_car()), "quarter_car"); }
  SUBCASE("nonlinear laws and a modulated transformer") {
    DerivationOptions o;
    o.outputs = {{"spring_force", OutputRequest::Kind::kEffort, "k", {}}};
    check_c_export(derive(nonlinear_model(), o), "nonlinear");
  }
  SUBCASE("two rigidly joined inertias (derivative causality)") {
    BondGraphBuilder g;
    g.add_parameter("m1", 1.5).add_parameter("m2", 3.5).add_parameter("k", 10.0);
    g.add_element("F", K::kSe, sym("F")).add_junction("v", K::kOne)
        .add_storage_or_r("m1", K::kI, lin("m1")).add_storage_or_r("m2", K::kI, lin("m2"))
        .add_junction("s", K::kZero).add_storage_or_r("k", K::kC, ConstitutiveLaw::linear(0.1))
        .add_element("ground", K::kSf, 0.0)
        .add_bond("F", "v").add_bond("v", "m1").add_bond("v", "m2").add_bond("v", "s")
        .add_bond("s", "k").add_bond("ground", "s");
    check_c_export(derive(g.build()), "inertias");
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
