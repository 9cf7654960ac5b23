#pragma once
// Helpers shared by the test files.

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <numbers>
#include <sstream>
#include <span>
#include <string>
#include <vector>

#include <unistd.h>

#include "bondgraph/analysis.hpp"
#include "bondgraph/causality.hpp"
#include "bondgraph/compiled.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/simulation.hpp"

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

namespace bondgraph::test {

inline Expr sym(const std::string& s) {
  return Expr::symbol(s);
}
/// A linear law whose coefficient is a parameter, or a number.
inline ConstitutiveLaw lin(const std::string& parameter) {
  return ConstitutiveLaw::linear(Expr::symbol(parameter));
}
inline ConstitutiveLaw lin(double value) {
  return ConstitutiveLaw::linear(value);
}
inline constexpr double kPi = std::numbers::pi;

/// True in the sanitized build (the asan preset), where the libraries under test run 10-20 times
/// slower. There the heaviest loops over every model, parameter or size take a sample: the
/// Release run covers them all, the sanitized run every code path they reach.
#ifdef BONDGRAPH_SANITIZED
inline constexpr bool kSanitized = true;
#else
inline constexpr bool kSanitized = false;
#endif
/// Every index in the Release run; under the sanitizers only every stride-th, from the first.
inline bool in_sample(std::size_t index, std::size_t stride) {
  return !kSanitized || index % stride == 0;
}

/// The whole file as text ("" when it cannot be read).
inline std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// A fresh, empty folder for one test's files, in the system's temporary folder.
inline std::filesystem::path scratch(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("bondgraph-test-" + std::to_string(::getpid()) + "-" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// scratch(name) removed again when it goes out of scope: a test's files do not outlive it.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& name) : path_(scratch(name)) {}
  ~ScratchDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }
  operator const std::filesystem::path&() const { return path_; }  // NOLINT(google-explicit-constructor)
  friend std::filesystem::path operator/(const ScratchDir& dir, const std::filesystem::path& p) {
    return dir.path_ / p;
  }

 private:
  std::filesystem::path path_;
};

#ifdef BONDGRAPH_SOURCE_DIR
/// The source tree.
inline const std::filesystem::path kSource{BONDGRAPH_SOURCE_DIR};

/// The .bg files in these folders of the source tree ("models/examples"), sorted.
inline std::vector<std::filesystem::path> shipped_models(std::initializer_list<const char*> folders) {
  std::vector<std::filesystem::path> files;
  for (const char* folder : folders) {
    for (const auto& entry :
         std::filesystem::directory_iterator(std::filesystem::path(BONDGRAPH_SOURCE_DIR) / folder))
      if (entry.path().extension() == ".bg") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}
#endif

/// Causality and state equations in one call.
inline EquationSystem derive(const BondGraph& g, DerivationOptions o = {}) {
  return derive_equations(g, assign_causality(g), o);
}

/// The lowest `count` oscillating natural frequencies [Hz] above 1 Hz of a linear system: a
/// beam's flexible modes, without its rigid-body modes and the zero eigenvalues of element
/// fields' invariant combinations.
inline std::vector<double> flexible_frequencies(const EquationSystem& s, std::size_t count) {
  const ModalAnalysis modes = modal_analysis(s.linear());
  std::vector<double> out;
  for (const Mode& m : modes.modes) {
    if (m.oscillatory && m.natural_frequency_hz > 1.0 && out.size() < count)
      out.push_back(m.natural_frequency_hz);
  }
  REQUIRE(out.size() == count);
  return out;
}

/// A .bg text parsed (a failed parse fails the test with the rendered diagnostics) and derived
/// with the model's outputs.
struct ParsedModel {
  Model model;
  EquationSystem system;
};
inline ParsedModel parse_and_derive(const std::string& text, DerivationOptions d = {},
                                    const ParseOptions& po = {}) {
  SourceManager sources;
  Model m = [&] {
    try {
      return parse_model(text, "m.bg", sources, po);
    } catch (const ModelError& e) {
      FAIL(sources.render(e.diagnostics()));
      throw;
    }
  }();
  d.outputs = m.outputs;
  EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
  return {std::move(m), std::move(s)};
}

/// A loaded model derived with its outputs and simulated with its own inputs over its simulate
/// block; rtol and atol replace the model's when they are given.
inline SimulationResult simulate_loaded(const Model& m, double rtol = 0.0, double atol = 0.0) {
  DerivationOptions d;
  d.outputs = m.outputs;
  const EquationSystem s = derive_equations(m.graph, assign_causality(m.graph), d);
  SimulationOptions o;
  o.t_end = m.simulation.t_end;
  o.dt = m.simulation.dt;
  o.rtol = rtol > 0.0 ? rtol : m.simulation.rtol;
  o.atol = atol > 0.0 ? atol : m.simulation.atol;
  return simulate(s, signal_inputs(m, s), o);
}

/// A model text parsed, derived and simulated with its own inputs.
struct SimulatedModel {
  Model model;
  EquationSystem system;
  SimulationResult result;
};
inline SimulatedModel parse_and_simulate(const std::string& text, const SimulationOptions& o = {}) {
  ParsedModel p = parse_and_derive(text);
  SimulationResult r = simulate(p.system, signal_inputs(p.model, p.system), o);
  return {std::move(p.model), std::move(p.system), std::move(r)};
}

/// The index of the state called `name`; fails the test if there is none.
inline std::size_t state_index(const EquationSystem& s, const std::string& name) {
  for (std::size_t i = 0; i < s.states().size(); ++i) {
    if (s.states()[i].name == name) return i;
  }
  FAIL("no state " << name);
  return 0;
}

/// The result column called `name`; fails the test if there is none.
inline const std::vector<double>& column(const SimulationResult& r, const std::string& name) {
  for (std::size_t k = 0; k < r.names.size(); ++k) {
    if (r.names[k] == name) return r.columns[k];
  }
  FAIL("no column " << name);
  throw;
}

/// The largest deviation of the compiled sparse Jacobian ∂(f, g)/∂(x, z) at y = (x, z) from
/// central differences of (f, g) with steps h · max(1, |y_j|), over every entry of the full matrix
/// (an entry outside the pattern counts as zero), each relative to 1 + |entry|.
inline double sparse_jacobian_error(const CompiledSystem& c, const std::vector<double>& y,
                                    const std::vector<double>& u, double t, double h = 1e-6) {
  const std::size_t n = c.num_states(), nz = c.num_algebraic(), dim = n + nz;
  REQUIRE(c.has_sparse_jacobian());
  REQUIRE(y.size() == dim);
  EvaluationWorkspace w = c.workspace();
  auto f = [&](const std::vector<double>& at, std::vector<double>& out) {
    out.assign(dim, 0.0);
    const std::span<const double> x(at.data(), n), z(at.data() + n, nz);
    const std::span<double> xdot(out.data(), n), g(out.data() + n, nz);
    if (nz > 0) {
      c.rhs(t, x, z, u, {}, xdot, g, w);
    } else {
      c.rhs(t, x, u, {}, xdot, w);
    }
  };
  std::vector<double> values(c.jacobian_columns().size());
  if (nz > 0) {
    c.sparse_jacobian(t, {y.data(), n}, {y.data() + n, nz}, u, {}, values, w);
  } else {
    c.sparse_jacobian(t, y, u, {}, values, w);
  }
  std::vector<double> jac(dim * dim, 0.0);  // row-major
  for (std::size_t i = 0; i < dim; ++i) {
    for (std::size_t k = c.jacobian_row_begin()[i]; k < c.jacobian_row_begin()[i + 1]; ++k)
      jac[i * dim + c.jacobian_columns()[k]] = values[k];
  }
  double worst = 0.0;
  std::vector<double> fp, fm;
  for (std::size_t j = 0; j < dim; ++j) {
    const double step = h * std::max(1.0, std::abs(y[j]));
    std::vector<double> yp = y, ym = y;
    yp[j] += step;
    ym[j] -= step;
    f(yp, fp);
    f(ym, fm);
    for (std::size_t i = 0; i < dim; ++i) {
      const double exact = jac[i * dim + j], difference = (fp[i] - fm[i]) / (2 * step);
      const double e = std::abs(exact - difference) / (1.0 + std::abs(exact));
      worst = std::max(worst, e);
    }
  }
  return worst;
}

/// Series RLC on a voltage source V: R = 2, L = 1, C = 0.25 as parameters R, L, C.
inline BondGraph series_rlc() {
  using K = ElementKind;
  BondGraphBuilder b;
  b.add_parameter("R", 2.0).add_parameter("L", 1.0).add_parameter("C", 0.25);
  b.add_element("V", K::kSe, sym("V"))
      .add_junction("loop", K::kOne)
      .add_storage_or_r("R", K::kR, lin("R"))
      .add_storage_or_r("L", K::kI, lin("L"))
      .add_storage_or_r("C", K::kC, lin("C"))
      .add_bond("V", "loop")
      .add_bond("loop", "R")
      .add_bond("loop", "L")
      .add_bond("loop", "C");
  return b.build();
}

}  // namespace bondgraph::test
