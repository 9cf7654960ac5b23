// The Python module bondgraph._core: the library and the parser through pybind11, calling them
// the way tools/bgsim does (load → causality → equations → simulate, modes, response, rms).
// The data classes the results come in, and the exceptions, are defined in Python
// (bondgraph/__init__.py); this file fills them.

#include <pybind11/complex.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bondgraph/analysis.hpp"
#include "bondgraph/causality.hpp"
#include "bondgraph/comfort.hpp"
#include "bondgraph/diagnostic.hpp"
#include "bondgraph/equations.hpp"
#include "bondgraph/export.hpp"
#include "bondgraph/linearize.hpp"
#include "bondgraph/parser.hpp"
#include "bondgraph/road.hpp"
#include "bondgraph/simulation.hpp"
#include "bondgraph/suggest.hpp"
#include "bondgraph/version.hpp"
#include "common.hpp"
#include "equations_text.hpp"
#include "linear_commands.hpp"

namespace py = pybind11;

namespace {

// The package's Python side: exceptions and result classes.
py::object package_attr(const char* name) {
  return py::module_::import("bondgraph").attr(name);
}

std::string number_text(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

const char* severity_name(bondgraph::Severity s) {
  return bondgraph::to_string(s);
}

py::object diagnostic_object(const bondgraph::Diagnostic& d,
                             const bondgraph::SourceManager& sources) {
  py::list notes;
  for (const bondgraph::Diagnostic& n : d.notes) notes.append(diagnostic_object(n, sources));
  return package_attr("Diagnostic")(
      py::arg("severity") = severity_name(d.severity), py::arg("message") = d.message,
      py::arg("file") = d.location.file.str(), py::arg("line") = d.location.line,
      py::arg("column") = d.location.column, py::arg("notes") = py::tuple(notes),
      py::arg("text") = sources.render(d));
}

py::list diagnostic_list(const std::vector<bondgraph::Diagnostic>& ds,
                         const bondgraph::SourceManager& sources) {
  py::list out;
  for (const bondgraph::Diagnostic& d : ds) out.append(diagnostic_object(d, sources));
  return out;
}

// Raises bondgraph.ModelError carrying the diagnostics (with their source lines) as Python sees
// them; thrown through pybind11 as an already-set Python error.
[[noreturn]] void raise_model_error(const std::vector<bondgraph::Diagnostic>& ds,
                                    const bondgraph::SourceManager& sources) {
  py::object error = package_attr("ModelError")(diagnostic_list(ds, sources));
  PyErr_SetObject(reinterpret_cast<PyObject*>(Py_TYPE(error.ptr())), error.ptr());
  throw py::error_already_set();
}

[[noreturn]] void raise_error(const char* kind, const std::string& message) {
  py::object error = package_attr(kind)(message);
  PyErr_SetObject(reinterpret_cast<PyObject*>(Py_TYPE(error.ptr())), error.ptr());
  throw py::error_already_set();
}

// Runs `f`, turning the library's exceptions into the package's: ModelError with its located
// diagnostics, Error, and the command line's UsageError (a bad argument) as ValueError.
template <typename F>
auto guarded(const bondgraph::SourceManager& sources, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const bondgraph::ModelError& e) {
    raise_model_error(e.diagnostics(), sources);
  } catch (const bondgraph::Error& e) {
    std::string message = e.what();
    if (message.rfind("error: ", 0) == 0) message.erase(0, 7);  // bgsim's prefix for stderr
    raise_error("Error", message);
  } catch (const bgsim::UsageError& e) {
    throw py::value_error(e.message);
  }
}

// A parameter value from Python: text as the command line's --set takes it ("2.5 [kN]"), or a
// number in SI units.
std::string override_text(const py::handle& value) {
  if (py::isinstance<py::str>(value)) return value.cast<std::string>();
  if (py::isinstance<py::bool_>(value))
    throw py::type_error("a parameter value is a number or a text like '2.5 [kN]', not a bool");
  if (py::isinstance<py::int_>(value) || py::isinstance<py::float_>(value))
    return number_text(value.cast<double>());
  throw py::type_error("a parameter value is a number or a text like '2.5 [kN]', got " +
                       py::repr(value).cast<std::string>());
}

// A quantity from Python: a number (SI) or a text with a unit, read as the command line reads it.
double quantity(const py::handle& value, const std::string& what) {
  if (py::isinstance<py::str>(value)) {
    try {
      return bgsim::parse_quantity(value.cast<std::string>(), what);
    } catch (const bgsim::UsageError& e) {
      throw py::value_error(e.message);
    }
  }
  if (py::isinstance<py::bool_>(value) ||
      !(py::isinstance<py::int_>(value) || py::isinstance<py::float_>(value)))
    throw py::type_error(what + " is a number or a text like '2.5 [m]', got " +
                         py::repr(value).cast<std::string>());
  return value.cast<double>();
}

std::vector<std::string> string_list(const py::handle& value, const char* what) {
  if (py::isinstance<py::str>(value)) return bgsim::split_list(value.cast<std::string>());
  try {
    return value.cast<std::vector<std::string>>();
  } catch (const py::cast_error&) {
    throw py::type_error(std::string(what) +
                         " is a name, a comma-separated text or a list of names");
  }
}

std::string did_you_mean(const std::string& name, const std::vector<std::string>& names) {
  std::string out;
  if (auto m = bondgraph::closest_match(name, names)) {
    out += "; did you mean '";
    out += *m;
    out += "'?";
  }
  return out;
}

std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) {
    if (!out.empty()) out += ", ";
    out += n;
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// A loaded model: its text (or file), the overrides it was read with, and the parse.

struct Loaded {
  std::string name;                 // the file name diagnostics use
  std::optional<std::string> text;  // loaded from text; else from the file `name`
  bondgraph::ParseOptions options;
  bondgraph::SourceManager sources;
  std::optional<bondgraph::Model> model;  // set once parsed (a BondGraph comes only from a build)
};

struct Derived {
  std::shared_ptr<const Loaded> loaded;
  bondgraph::CausalityResult causality;
  bondgraph::EquationSystem system;
};

std::shared_ptr<const Loaded> parse(std::string name, std::optional<std::string> text,
                                    bondgraph::ParseOptions options) {
  auto l = std::make_shared<Loaded>();
  l->name = std::move(name);
  l->text = std::move(text);
  l->options = std::move(options);
  l->model.emplace(guarded(l->sources, [&] {
    return l->text ? bondgraph::parse_model(*l->text, l->name, l->sources, l->options)
                   : bondgraph::load_model(l->name, l->sources, l->options);
  }));
  return l;
}

bondgraph::ParseOptions options_with(bondgraph::ParseOptions options,
                                     const py::object& parameters,
                                     const py::object& inputs = py::none()) {
  if (!inputs.is_none()) {  // name -> expression text, as bgsim --input NAME=EXPRESSION
    if (!py::isinstance<py::dict>(inputs))
      throw py::type_error("inputs is a dict of name -> expression (a text like '5 * step(t) [N]')");
    for (const auto& [key, value] : inputs.cast<py::dict>())
      options.inputs.emplace_back(py::str(key).cast<std::string>(), override_text(value));
  }
  if (parameters.is_none()) return options;
  if (!py::isinstance<py::dict>(parameters))
    throw py::type_error("parameters is a dict of name -> value (a number or a text with a unit)");
  for (const auto& [key, value] : parameters.cast<py::dict>()) {
    options.overrides.emplace_back(py::str(key).cast<std::string>(), override_text(value));
  }
  return options;
}

struct LinearForm {
  std::shared_ptr<const Derived> d;
  bondgraph::LinearModel lin;
  py::object point;  // None for a linear model: {"states": {...}, "inputs": {...}, ...}
};

class Model {
 public:
  explicit Model(std::shared_ptr<const Loaded> l) : loaded_(std::move(l)) {}

  static Model load(const std::string& path, const py::object& parameters,
                    const py::object& inputs) {
    return Model(parse(path, std::nullopt, options_with({}, parameters, inputs)));
  }
  static Model loads(const std::string& text, const std::string& name,
                     const py::object& parameters, const py::object& inputs) {
    return Model(parse(name, text, options_with({}, parameters, inputs)));
  }
  [[nodiscard]] Model with_parameters(const py::object& parameters) const {
    return Model(parse(loaded_->name, loaded_->text, options_with(loaded_->options, parameters)));
  }

  [[nodiscard]] const std::string& name() const { return loaded_->name; }
  [[nodiscard]] const bondgraph::Model& model() const { return *loaded_->model; }
  [[nodiscard]] const bondgraph::SourceManager& sources() const { return loaded_->sources; }

  [[nodiscard]] py::dict parameters() const {
    py::dict out;
    for (const bondgraph::Parameter& p : model().graph.parameters()) out[py::str(p.name)] = p.value;
    return out;
  }
  [[nodiscard]] py::dict overrides() const {
    py::dict out;
    for (const auto& [k, v] : loaded_->options.overrides) out[py::str(k)] = v;
    return out;
  }
  [[nodiscard]] py::dict settings() const {
    const bondgraph::SimulationSettings& s = model().simulation;
    py::dict out;
    out["t_end"] = s.t_end;
    out["dt"] = s.dt;
    out["solver"] = s.solver;
    out["rtol"] = s.rtol;
    out["atol"] = s.atol;
    return out;
  }
  [[nodiscard]] std::vector<std::string> outputs() const {
    std::vector<std::string> out;
    for (const auto& o : model().outputs) out.push_back(o.name);
    return out;
  }
  [[nodiscard]] std::vector<std::string> signals() const {
    std::vector<std::string> out;
    for (const auto& s : model().signals) out.push_back(s.name);
    return out;
  }
  [[nodiscard]] py::list warnings() const { return diagnostic_list(model().warnings, sources()); }
  [[nodiscard]] std::optional<std::string> unit(const std::string& quantity) const {
    const auto d = bondgraph::quantity_dimension(model(), quantity);
    if (!d) return std::nullopt;
    return d->to_string();
  }

  [[nodiscard]] py::object causality() const {
    const bondgraph::BondGraph& g = model().graph;
    const bondgraph::CausalityResult r = bondgraph::assign_causality(g);
    std::vector<std::string> derivative, loops, conflicts;
    for (const auto& d : r.derivative_storage) derivative.push_back(d.message);
    for (const auto& l : r.algebraic_loops) loops.push_back(l.message);
    for (const auto& c : r.conflicts) conflicts.push_back(c.message);
    std::vector<std::string> storage;
    for (const bondgraph::ElementId id : r.integral_storage) storage.push_back(g.element(id).name);
    return package_attr("Causality")(
        py::arg("classification") = bondgraph::to_string(r.classification),
        py::arg("num_states") = r.num_states(), py::arg("integral_storage") = storage,
        py::arg("derivative_storage") = derivative, py::arg("algebraic_loops") = loops,
        py::arg("conflicts") = conflicts,
        py::arg("diagnostics") = diagnostic_list(r.diagnostics(g), sources()),
        py::arg("text") = bondgraph::format_causality(g, r));
  }

  // Causality and the state equations, once per model; ModelError for conflicts (with the
  // conflicts' diagnostics) and for outputs the equations cannot give.
  [[nodiscard]] std::shared_ptr<const Derived> derived() const {
    if (derived_) return derived_;
    const bondgraph::BondGraph& g = model().graph;
    bondgraph::CausalityResult r = bondgraph::assign_causality(g);
    if (r.has_conflicts()) {
      std::vector<bondgraph::Diagnostic> errors;
      for (const auto& d : r.diagnostics(g)) {
        if (d.severity == bondgraph::Severity::kError) errors.push_back(d);
      }
      raise_model_error(errors, sources());
    }
    bondgraph::DerivationOptions options;
    options.outputs = model().outputs;  // else the system would have no outputs
    auto system = guarded(sources(), [&] { return bondgraph::derive_equations(g, r, options); });
    derived_ = std::make_shared<const Derived>(Derived{loaded_, std::move(r), std::move(system)});
    return derived_;
  }

  // The model's linear form: its own A…G when linear; else linearised about the initial state,
  // with the states in `at` (state or element name → value, units allowed) replaced, and the
  // inputs at t = 0 (as bgsim's modes, response and rms do).
  [[nodiscard]] LinearForm linear_form(const py::object& at) const {
    auto d = derived();
    const bondgraph::EquationSystem& s = d->system;
    if (s.is_linear()) return LinearForm{d, s.linear(), py::none()};
    return guarded(sources(), [&] {
      const std::vector<double> initial = bondgraph::initial_state(model(), s);
      bondgraph::OperatingPoint point;
      point.x = Eigen::Map<const Eigen::VectorXd>(initial.data(),
                                                  static_cast<Eigen::Index>(initial.size()));
      std::vector<std::string> names;
      for (const auto& st : s.states()) names.push_back(st.name);
      bool any_given = false;
      if (!at.is_none()) {
        for (const auto& [key, value] : at.cast<py::dict>()) {
          const std::string name = py::str(key).cast<std::string>();
          const std::size_t k = state_index(s, name, "at");
          point.x[static_cast<Eigen::Index>(k)] = quantity(value, "at " + name);
          any_given = true;
        }
      }
      point.u = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(s.inputs().size()));
      if (!s.inputs().empty()) {
        const bondgraph::InputFunction inputs = bondgraph::signal_inputs(model(), s);
        inputs(0.0, {point.u.data(), static_cast<std::size_t>(point.u.size())});
      }
      Eigen::VectorXd rate;
      bondgraph::LinearModel lin = bondgraph::linearize(s, point, &rate);
      py::dict states, inputs, rates;
      for (std::size_t k = 0; k < names.size(); ++k) {
        states[py::str(names[k])] = point.x[static_cast<Eigen::Index>(k)];
        rates[py::str(names[k])] = rate[static_cast<Eigen::Index>(k)];
      }
      for (std::size_t k = 0; k < s.inputs().size(); ++k)
        inputs[py::str(s.inputs()[k].name)] = point.u[static_cast<Eigen::Index>(k)];
      py::dict p;
      p["states"] = states;
      p["inputs"] = inputs;
      p["rates"] = rates;
      p["source"] = any_given ? "at over the initial state" : "the initial state";
      return LinearForm{d, std::move(lin), p};
    });
  }

  // A state by its name (p_mass, q_spring) or its element's (mass, spring).
  static std::size_t state_index(const bondgraph::EquationSystem& s, const std::string& name,
                                 const char* what) {
    std::vector<std::string> names, candidates;
    for (std::size_t i = 0; i < s.states().size(); ++i) {
      const std::string& n = s.states()[i].name;
      if (n == name || n == "p_" + name || n == "q_" + name) return i;
      names.push_back(n);
      candidates.push_back(n);
      candidates.push_back(n.substr(2));  // the element's name: spring for q_spring
    }
    std::string message = std::string(what) + ": no state '" + name + "'";
    message += did_you_mean(name, candidates);
    message += " (states: ";
    message += joined(names);
    message += ")";
    throw bgsim::UsageError{message};
  }

  [[nodiscard]] py::object simulate(const py::object& t_end, const py::object& dt,
                                    const py::object& solver, const py::object& rtol,
                                    const py::object& atol, const py::object& init,
                                    const py::object& state_atol, const py::object& outputs,
                                    bool states, const py::object& max_step,
                                    const py::object& initial_step, const py::object& max_rows,
                                    bool check) const;

  [[nodiscard]] py::object modes(const py::object& at) const;
  [[nodiscard]] py::object response(const std::string& input, const py::object& outputs,
                                    const py::object& frequencies, double f_min, double f_max,
                                    std::size_t points, const py::object& at) const;
  [[nodiscard]] py::object rms(const py::object& road_class, const py::object& speed,
                               const py::object& convention, const py::object& band,
                               const std::string& method, const std::string& weighting,
                               const py::object& outputs, const py::object& psd_frequencies,
                               const py::object& at) const;

 private:
  std::shared_ptr<const Loaded> loaded_;
  mutable std::shared_ptr<const Derived> derived_;
};

// ---------------------------------------------------------------------------------------------
// Equations: the derived system, its matrices and its exports.

class Equations {
 public:
  explicit Equations(std::shared_ptr<const Derived> d) : d_(std::move(d)) {}
  [[nodiscard]] const bondgraph::EquationSystem& system() const { return d_->system; }

  [[nodiscard]] std::vector<std::string> states() const {
    std::vector<std::string> out;
    for (const auto& s : system().states()) out.push_back(s.name);
    return out;
  }
  [[nodiscard]] std::vector<std::string> inputs() const {
    std::vector<std::string> out;
    for (const auto& s : system().inputs()) out.push_back(s.name);
    return out;
  }
  [[nodiscard]] std::vector<std::string> outputs() const {
    std::vector<std::string> out;
    for (const auto& s : system().outputs()) out.push_back(s.name);
    return out;
  }
  [[nodiscard]] std::vector<std::string> algebraic() const {
    std::vector<std::string> out;
    for (const auto& s : system().algebraic()) out.push_back(s.name);
    return out;
  }
  [[nodiscard]] py::dict parameters() const {
    py::dict out;
    for (const auto& p : system().parameters()) out[py::str(p.name)] = p.value;
    return out;
  }
  [[nodiscard]] const bondgraph::LinearModel& linear() const {
    return guarded(d_->loaded->sources,
                   [&]() -> const bondgraph::LinearModel& { return system().linear(); });
  }
  [[nodiscard]] std::vector<std::string> notes() const {
    std::vector<std::string> out;
    for (const auto& e : system().eliminated_storage()) out.push_back(e.message);
    for (const auto& l : system().solved_loops()) out.push_back(l.message);
    for (const auto& z : system().algebraic()) out.push_back(z.message);
    return out;
  }

  // The formats of `bgsim equations --format`: text, json, latex, octave (a function file named
  // `name`), c (a dict of the header and the source, functions prefixed `name`).
  [[nodiscard]] py::object export_as(const std::string& format, const py::object& name,
                                     const py::object& header_file) const {
    const auto& s = system();
    return guarded(d_->loaded->sources, [&]() -> py::object {
      // The model's units beside the names, as `bgsim equations` writes them.
      const bondgraph::UnitOf units = bondgraph::quantity_units(*d_->loaded->model, s);
      if (format == "text") return py::str(bgsim::equations_text(s));
      if (format == "json") return py::str(bondgraph::export_json(s, units));
      if (format == "latex") return py::str(bondgraph::export_latex(s));
      if (format == "octave") {
        return py::str(bondgraph::export_octave(
            s, name.is_none() ? std::string("model_rhs") : name.cast<std::string>(), units));
      }
      if (format == "c") {
        const std::string prefix = name.is_none() ? std::string("model") : name.cast<std::string>();
        const std::string header =
            header_file.is_none() ? std::string() : header_file.cast<std::string>();
        const bondgraph::CExport c = bondgraph::export_c(s, prefix, header, units);
        py::dict out;
        out["header"] = c.header;
        out["source"] = c.source;
        return out;
      }
      throw py::value_error("unknown format '" + format +
                            "'; formats are: text, json, latex, c, octave");
    });
  }

 private:
  std::shared_ptr<const Derived> d_;
};

py::array_t<double> to_array(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

py::object linear_object(const bondgraph::EquationSystem& s, const LinearForm& f) {
  std::vector<std::string> states, inputs, outputs;
  for (const auto& x : s.states()) states.push_back(x.name);
  for (const auto& x : s.inputs()) inputs.push_back(x.name);
  for (const auto& x : s.outputs()) outputs.push_back(x.name);
  const bondgraph::LinearModel& l = f.lin;
  if (l.A.rows() != l.A_sparse.rows())
    raise_error("Error", "the model has more states than the dense limit; A B C D are sparse only");
  return package_attr("LinearModel")(
      py::arg("A") = l.A, py::arg("B") = l.B, py::arg("C") = l.C, py::arg("D") = l.D,
      py::arg("F") = l.F, py::arg("G") = l.G, py::arg("states") = states,
      py::arg("inputs") = inputs, py::arg("outputs") = outputs,
      py::arg("nonlinear_outputs") = l.nonlinear_outputs, py::arg("operating_point") = f.point);
}

// ---------------------------------------------------------------------------------------------
// simulate, as `bgsim simulate` runs it.

py::object Model::simulate(const py::object& t_end, const py::object& dt, const py::object& solver,
                           const py::object& rtol, const py::object& atol, const py::object& init,
                           const py::object& state_atol, const py::object& outputs, bool states,
                           const py::object& max_step, const py::object& initial_step,
                           const py::object& max_rows, bool check) const {
  auto d = derived();
  const bondgraph::Model& m = model();
  const bondgraph::EquationSystem& system = d->system;
  bondgraph::SimulationOptions so;
  so.t_end = t_end.is_none() ? m.simulation.t_end : quantity(t_end, "t_end");
  so.dt = dt.is_none() ? m.simulation.dt : quantity(dt, "dt");
  so.rtol = rtol.is_none() ? m.simulation.rtol : quantity(rtol, "rtol");
  so.atol = atol.is_none() ? m.simulation.atol : quantity(atol, "atol");
  so.max_step = max_step.is_none() ? 0.0 : quantity(max_step, "max_step");
  so.initial_step = initial_step.is_none() ? 0.0 : quantity(initial_step, "initial_step");
  if (!max_rows.is_none()) {
    const double v = quantity(max_rows, "max_rows");
    if (!(v >= 1.0) || v != std::floor(v) || !(v <= 0x1p53))
      throw py::value_error("max_rows is a whole number of rows, 1 or more");
    so.max_output_rows = static_cast<std::uint64_t>(v);
  }
  const std::string solver_name =
      solver.is_none() ? m.simulation.solver : solver.cast<std::string>();
  if (const auto s = bondgraph::solver_from_name(solver_name)) {
    so.solver = *s;
  } else if (solver_name != "exact") {
    throw py::value_error("unknown solver '" + solver_name +
                          "'; solvers are: " + bondgraph::solver_names());
  }
  // Exact as bgsim simulate chooses it: asked for, or nothing names the integrator and the model
  // is linear on constant or harmonic inputs.
  const bool integrator_named = m.simulation.integrator_given || !solver.is_none() ||
                                !rtol.is_none() || !atol.is_none() || !max_step.is_none() ||
                                !initial_step.is_none() || !state_atol.is_none();
  const bondgraph::ExactRun exact =
      bondgraph::choose_exact_run(m, system, integrator_named, solver_name == "exact", so.dt);
  if (!exact.refused.empty()) raise_error("Error", exact.refused);
  bondgraph::InputFunction inputs;
  guarded(sources(), [&] {
    if (!t_end.is_none()) bondgraph::check_table_spans(m, so.t_start, so.t_end);
    inputs = bondgraph::signal_inputs(m, system);
    so.x0 = bondgraph::initial_state(m, system);
    if (!init.is_none()) {
      for (const auto& [key, value] : init.cast<py::dict>()) {
        const std::string name = py::str(key).cast<std::string>();
        so.x0[state_index(system, name, "init")] = quantity(value, "init " + name);
      }
    }
    if (!state_atol.is_none()) {
      for (const auto& [key, value] : state_atol.cast<py::dict>()) {
        const std::string name = py::str(key).cast<std::string>();
        const double v = quantity(value, "state_atol " + name);
        if (!(v > 0.0) || !std::isfinite(v))
          throw bgsim::UsageError{"state_atol " + name + ": a tolerance is positive and finite"};
        so.state_atol[system.states()[state_index(system, name, "state_atol")].name] = v;
      }
    }
  });
  // Columns: `outputs` (outputs or states), else the model's outputs (its states when it has
  // none); `states` adds every state and algebraic variable, as bgsim simulate --states.
  const std::vector<std::string> all = bondgraph::result_names(system);
  const std::size_t num_outputs = system.outputs().size();
  std::vector<std::string> names;
  if (!outputs.is_none()) {
    for (const std::string& name : string_list(outputs, "outputs")) {
      if (std::find(all.begin(), all.end(), name) == all.end()) {
        std::string message = "no output or state '" + name + "'";
        message += did_you_mean(name, all);
        raise_error("Error", message);
      }
      if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
    }
  } else {
    names.assign(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(num_outputs));
  }
  if (states || (outputs.is_none() && num_outputs == 0)) {
    for (std::size_t k = num_outputs; k < all.size(); ++k) {
      if (std::find(names.begin(), names.end(), all[k]) == names.end()) names.push_back(all[k]);
    }
  }
  so.columns = names;
  bondgraph::SimulationResult r = guarded(sources(), [&] {
    py::gil_scoped_release release;
    return exact.inputs ? bondgraph::simulate_exact_linear(system, *exact.inputs, so)
                        : bondgraph::simulate(system, inputs, so);
  });
  // Rows × columns, and the units of each column as far as the model's units give them.
  const auto rows = static_cast<py::ssize_t>(r.time.size());
  const auto cols = static_cast<py::ssize_t>(r.names.size());
  py::array_t<double> values({rows, cols});
  auto v = values.mutable_unchecked<2>();
  for (py::ssize_t j = 0; j < cols; ++j) {
    const auto& column = r.columns[static_cast<std::size_t>(j)];
    for (py::ssize_t i = 0; i < rows; ++i) v(i, j) = column[static_cast<std::size_t>(i)];
  }
  py::dict units;
  units["t"] = "s";
  for (const std::string& name : r.names) {
    const auto dim = bondgraph::quantity_dimension(m, name);
    units[py::str(name)] = dim ? dim->to_string() : std::string();
  }
  py::dict stats;
  const auto& st = r.statistics;
  stats["solver"] = exact.inputs ? "exact" : bondgraph::to_string(so.solver);
  stats["jacobian"] = bondgraph::to_string(st.jacobian);
  stats["steps"] = st.steps;
  stats["rhs_evaluations"] = st.rhs_evaluations;
  stats["jacobian_evaluations"] = st.jacobian_evaluations;
  stats["error_test_failures"] = st.error_test_failures;
  stats["nonlinear_failures"] = st.nonlinear_failures;
  stats["algebraic_solves"] = st.algebraic_solves;
  stats["algebraic_iterations"] = st.algebraic_iterations;
  // Tolerance warnings located at the state's storage element, as bgsim simulate reports them.
  std::vector<bondgraph::Diagnostic> warnings;
  for (bondgraph::StateWarning& w : r.warnings) {
    const bondgraph::ElementId element = system.states()[w.state].element;
    if (element < m.graph.num_elements()) w.diagnostic.location = m.graph.element(element).location;
    warnings.push_back(w.diagnostic);
  }
  py::object result = package_attr("SimulationResult")(
      py::arg("time") = to_array(r.time), py::arg("names") = r.names, py::arg("values") = values,
      py::arg("units") = units, py::arg("ok") = r.ok, py::arg("message") = r.message,
      py::arg("t_reached") = r.t_reached, py::arg("statistics") = stats,
      py::arg("warnings") = diagnostic_list(warnings, sources()));
  if (!r.ok && check) {
    std::string message = r.message;
    message += "; results up to t = ";
    message += number_text(r.t_reached);
    message += " s are in the error's .result";
    py::object error = package_attr("SolverError")(message, result);
    PyErr_SetObject(reinterpret_cast<PyObject*>(Py_TYPE(error.ptr())), error.ptr());
    throw py::error_already_set();
  }
  return result;
}

// ---------------------------------------------------------------------------------------------
// modes, response, rms, as bgsim's linear commands compute them.

py::object Model::modes(const py::object& at) const {
  const LinearForm f = linear_form(at);
  const bondgraph::EquationSystem& s = f.d->system;
  return guarded(sources(), [&] {
    bondgraph::ModalOptions mo;
    // Dominance by stored energy, not by raw units, where the energy's weights are defined.
    try {
      mo.state_weights = bondgraph::storage_weights(s);
      if (!mo.state_weights.allFinite() || (mo.state_weights.array() <= 0.0).any())
        mo.state_weights = {};
    } catch (const bondgraph::Error&) {
      if (s.is_linear()) throw;
      mo.state_weights = {};
    }
    const bondgraph::ModalAnalysis ma = bondgraph::modal_analysis(f.lin, mo);
    auto mode_object = [&](const bondgraph::Mode& mode) {
      py::dict shape;
      for (const auto& p : bgsim::mode_shapes(s, f.lin, mode)) shape[py::str(p.output)] = p.value;
      return package_attr("Mode")(py::arg("eigenvalue") = mode.eigenvalue,
                                  py::arg("frequency_hz") = mode.natural_frequency_hz,
                                  py::arg("damped_frequency_hz") = mode.damped_frequency_hz,
                                  py::arg("damping_ratio") = mode.damping_ratio,
                                  py::arg("oscillatory") = mode.oscillatory,
                                  py::arg("dominant_state") = s.states()[mode.dominant_state].name,
                                  py::arg("vector") = mode.vector, py::arg("shape") = shape);
    };
    py::list modes, zero;
    for (const auto& mode : ma.modes) modes.append(mode_object(mode));
    for (const auto& mode : ma.zero_modes) zero.append(mode_object(mode));
    std::vector<std::string> states;
    for (const auto& st : s.states()) states.push_back(st.name);
    return package_attr("Modes")(py::arg("modes") = modes, py::arg("zero_modes") = zero,
                                 py::arg("states") = states, py::arg("operating_point") = f.point);
  });
}

std::size_t find_name(const std::vector<std::string>& names, const std::string& name,
                      const char* what) {
  const auto it = std::find(names.begin(), names.end(), name);
  if (it != names.end()) return static_cast<std::size_t>(it - names.begin());
  std::string message = std::string("no ") + what + " named '" + name + "'";
  message += did_you_mean(name, names);
  message += " (";
  message += what;
  message += "s: ";
  message += joined(names);
  message += ")";
  throw bondgraph::Error(message);
}

py::object Model::response(const std::string& input, const py::object& outputs,
                           const py::object& frequencies, double f_min, double f_max,
                           std::size_t points, const py::object& at) const {
  const LinearForm f = linear_form(at);
  const bondgraph::EquationSystem& s = f.d->system;
  const Equations eq(f.d);
  return guarded(sources(), [&] {
    const std::size_t in = find_name(eq.inputs(), input, "input");
    std::vector<std::size_t> selected;
    const std::vector<std::string> all_outputs = eq.outputs();
    if (outputs.is_none()) {
      for (std::size_t k = 0; k < all_outputs.size(); ++k) selected.push_back(k);
    } else {
      for (const std::string& name : string_list(outputs, "outputs"))
        selected.push_back(find_name(all_outputs, name, "output"));
    }
    std::vector<double> freq;
    if (!frequencies.is_none()) {
      freq = frequencies.cast<std::vector<double>>();
      for (const double x : freq) {
        if (!(x >= 0.0) || !std::isfinite(x))
          throw py::value_error("frequencies are finite and not negative [Hz]");
      }
    } else {
      // The grid of bgsim response: `points` log-spaced from f_min to f_max.
      if (!(f_min > 0.0) || !(f_max > f_min))
        throw py::value_error("response needs 0 < f_min < f_max");
      if (points < 2 || points > 1'000'000) throw py::value_error("points must be 2 to 10^6");
      for (std::size_t k = 0; k < points; ++k) {
        freq.push_back(f_min * std::pow(f_max / f_min,
                                        static_cast<double>(k) / static_cast<double>(points - 1)));
      }
    }
    const bondgraph::FrequencyResponse fr(f.lin);
    const Eigen::VectorXcd unit = Eigen::VectorXcd::Unit(static_cast<Eigen::Index>(fr.inputs()),
                                                         static_cast<Eigen::Index>(in));
    std::vector<Eigen::VectorXcd> h(selected.size(),
                                    Eigen::VectorXcd(static_cast<Eigen::Index>(freq.size())));
    for (std::size_t k = 0; k < freq.size(); ++k) {
      const Eigen::VectorXcd y = fr.response(freq[k], unit);
      for (std::size_t j = 0; j < selected.size(); ++j)
        h[j][static_cast<Eigen::Index>(k)] = y(static_cast<Eigen::Index>(selected[j]));
    }
    py::dict complex_out, magnitude, phase;
    for (std::size_t j = 0; j < selected.size(); ++j) {
      std::vector<double> mag(freq.size()), ph(freq.size());
      for (std::size_t k = 0; k < freq.size(); ++k) {
        const auto v = h[j][static_cast<Eigen::Index>(k)];
        mag[k] = std::abs(v);
        ph[k] = std::arg(v) * 180.0 / std::numbers::pi;
        // Unwrapped, as bgsim response writes it, so that a Bode plot is continuous.
        if (k > 0) {
          while (ph[k] - ph[k - 1] > 180.0) ph[k] -= 360.0;
          while (ph[k] - ph[k - 1] < -180.0) ph[k] += 360.0;
        }
      }
      const py::str key(all_outputs[selected[j]]);
      complex_out[key] = h[j];
      magnitude[key] = to_array(mag);
      phase[key] = to_array(ph);
    }
    return package_attr("FrequencyResponse")(
        py::arg("input") = s.inputs()[in].name, py::arg("frequency_hz") = to_array(freq),
        py::arg("H") = complex_out, py::arg("magnitude") = magnitude, py::arg("phase_deg") = phase,
        py::arg("operating_point") = f.point);
  });
}

py::object Model::rms(const py::object& road_class, const py::object& speed,
                      const py::object& convention, const py::object& band,
                      const std::string& method, const std::string& weighting,
                      const py::object& outputs, const py::object& psd_frequencies,
                      const py::object& at) const {
  bgsim::RoadCase c;
  if (!road_class.is_none()) {
    const auto cls = road_class.cast<std::string>();
    if (cls.size() != 1 || cls[0] < 'A' || cls[0] > 'H')
      throw py::value_error("road_class is a letter A to H, got '" + cls + "'");
    c.road_class = cls[0];
  }
  if (!convention.is_none()) {
    const auto conv = convention.cast<std::string>();
    if (conv != "paper" && conv != "mean")
      throw py::value_error("convention is 'paper' or 'mean', got '" + conv + "'");
    c.convention = conv == "paper" ? bondgraph::RoadSpec::Convention::kPaper
                                   : bondgraph::RoadSpec::Convention::kMean;
  }
  if (!band.is_none()) {
    const auto b = band.cast<std::pair<double, double>>();
    if (!(b.first >= 0.0) || !(b.second > b.first))
      throw py::value_error("band is (n_min, n_max) with 0 <= n_min < n_max [cycles/m]");
    c.band = b;
  }
  if (method != "integral" && method != "harmonics")
    throw py::value_error("method is 'integral' or 'harmonics', got '" + method + "'");
  c.harmonics = method == "harmonics";
  c.weighting = guarded(sources(), [&] { return bondgraph::parse_weighting(weighting); });
  // The speed of every road, as bgsim rms --speed sets it: through the parameter each road's
  // `speed =` names, whatever it is called, so that the delays written with it follow.
  if (!speed.is_none()) {
    const double v = quantity(speed, "speed");
    if (!(v > 0.0)) throw py::value_error("speed must be positive");
    const auto set = guarded(sources(), [&] { return bondgraph::road_speed_overrides(model(), v); });
    py::dict p;
    for (const auto& [parameter, value] : set) p[py::str(parameter)] = value;
    const Model at_speed = with_parameters(p);
    return at_speed.rms(road_class, py::none(), convention, band, method, weighting, outputs,
                        psd_frequencies, at);
  }
  const LinearForm f = linear_form(at);
  const bondgraph::EquationSystem& s = f.d->system;
  const Equations eq(f.d);
  return guarded(sources(), [&] {
    std::vector<std::size_t> selected;
    const std::vector<std::string> all_outputs = eq.outputs();
    if (outputs.is_none()) {
      for (std::size_t k = 0; k < all_outputs.size(); ++k) selected.push_back(k);
    } else {
      for (const std::string& n : string_list(outputs, "outputs"))
        selected.push_back(find_name(all_outputs, n, "output"));
    }
    std::vector<double> psd_f;
    if (!psd_frequencies.is_none()) {
      if (c.harmonics) throw py::value_error("psd_frequencies needs method='integral'");
      psd_f = psd_frequencies.cast<std::vector<double>>();
    }
    // A random excitation gives an unstable model no stationary RMS (bgsim rms refuses too).
    if (f.lin.A.rows() == f.lin.A_sparse.rows() && f.lin.A.rows() > 0 && f.lin.A.rows() <= 400) {
      const bondgraph::ModalAnalysis ma = bondgraph::modal_analysis(f.lin);
      std::string poles;
      for (const bondgraph::Mode& mode : ma.modes) {
        const double re = mode.eigenvalue.real();
        if (re > 1e-9 * std::max(1.0, std::abs(mode.eigenvalue))) {
          if (!poles.empty()) poles += ", ";
          poles += number_text(re);
        }
      }
      if (!poles.empty()) {
        throw bondgraph::Error(name() + " is unstable (poles with real parts " + poles +
                               " 1/s): a random excitation gives it no stationary RMS");
      }
    }
    bgsim::RandomRoadResult r;
    {
      py::gil_scoped_release release;
      r = bgsim::random_road_rms(model(), s, c, psd_f, &f.lin);
    }
    py::dict rms_out, comfort, psd;
    for (const std::size_t k : selected) {
      const py::str key(all_outputs[k]);
      rms_out[key] = r.rms[k];
      const std::string& n = all_outputs[k];
      if (c.weighting != bondgraph::Weighting::kNone && n.size() >= 4 &&
          n.compare(n.size() - 4, 4, ".acc") == 0)
        comfort[key] = bondgraph::comfort_reaction(r.rms[k]);
      if (!psd_f.empty()) psd[key] = to_array(r.psd[k]);
    }
    py::dict road;
    road["class"] = std::string(1, r.road.road_class);
    road["convention"] =
        r.road.convention == bondgraph::RoadSpec::Convention::kPaper ? "paper" : "mean";
    road["gd_n0_m3"] = bondgraph::iso8608_gd(r.road.road_class, r.road.convention);
    road["speed_m_s"] = r.speed;
    road["band_cycles_per_m"] = py::make_tuple(r.band.first, r.band.second);
    road["band_hz"] = py::make_tuple(r.band.first * r.speed, r.band.second * r.speed);
    road["signal"] = r.excitation.road != nullptr ? r.excitation.road->name : std::string();
    return package_attr("RmsResult")(
        py::arg("rms") = rms_out, py::arg("road") = road,
        py::arg("method") = c.harmonics ? "harmonics" : "integral",
        py::arg("weighting") = bondgraph::to_string(c.weighting), py::arg("comfort") = comfort,
        py::arg("psd_frequencies") = to_array(psd_f), py::arg("psd") = psd,
        py::arg("other_inputs") = r.excitation.other_inputs, py::arg("operating_point") = f.point);
  });
}

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "libbondgraph through pybind11; use the package bondgraph, which wraps this module.";
  m.attr("__version__") = BONDGRAPH_VERSION_STRING;
  m.attr("version_info") =
      py::make_tuple(BONDGRAPH_VERSION_MAJOR, BONDGRAPH_VERSION_MINOR, BONDGRAPH_VERSION_PATCH);
  m.attr("format_version") = bondgraph::kFormatVersion;
  m.def(
      "comfort_reaction",
      [](double weighted_rms) {
        const bondgraph::SourceManager none;
        return guarded(none, [&] { return bondgraph::comfort_reaction(weighted_rms); });
      },
      py::arg("weighted_rms"),
      "ISO 2631-1 Annex C's likely reactions to a weighted RMS acceleration [m/s^2], as bgsim rms "
      "prints them beside outputs named *.acc.");

  py::class_<Equations>(m, "Equations", "The state equations of a model (Model.equations()).")
      .def_property_readonly("states", &Equations::states, "state names, in state order")
      .def_property_readonly("inputs", &Equations::inputs, "input names, in input order")
      .def_property_readonly("outputs", &Equations::outputs, "output names, in output order")
      .def_property_readonly("algebraic", &Equations::algebraic,
                             "a DAE's algebraic variables (empty for an ODE)")
      .def_property_readonly("parameters", &Equations::parameters, "name -> value [SI]")
      .def_property_readonly("is_linear", [](const Equations& e) { return e.system().is_linear(); })
      .def_property_readonly("is_dae", [](const Equations& e) { return e.system().is_dae(); })
      .def_property_readonly("notes", &Equations::notes,
                             "what the derivation eliminated or solved, one sentence each")
      .def_property_readonly("A", [](const Equations& e) { return e.linear().A; })
      .def_property_readonly("B", [](const Equations& e) { return e.linear().B; })
      .def_property_readonly("C", [](const Equations& e) { return e.linear().C; })
      .def_property_readonly("D", [](const Equations& e) { return e.linear().D; })
      .def_property_readonly("F", [](const Equations& e) { return e.linear().F; })
      .def_property_readonly("G", [](const Equations& e) { return e.linear().G; })
      .def("export", &Equations::export_as, py::arg("format") = "text",
           py::arg("name") = py::none(), py::arg("header_file") = py::none(),
           "The equations as `bgsim equations --format FORMAT` writes them: 'text', 'json', "
           "'latex', 'octave' (a str) or 'c' (a dict with 'header' and 'source').")
      .def("__str__", [](const Equations& e) { return bgsim::equations_text(e.system()); })
      .def("__repr__", [](const Equations& e) {
        std::string out = "<bondgraph.Equations: ";
        out += std::to_string(e.system().states().size());
        out += " states, ";
        out += std::to_string(e.system().inputs().size());
        out += " inputs, ";
        out += std::to_string(e.system().outputs().size());
        out += e.system().is_linear() ? " outputs, linear>" : " outputs, nonlinear>";
        return out;
      });

  py::class_<Model>(m, "Model", "A checked .bg model (bondgraph.load, bondgraph.loads).")
      .def_static("_load", &Model::load, py::arg("path"), py::arg("parameters") = py::none(),
                  py::arg("inputs") = py::none())
      .def_static("_loads", &Model::loads, py::arg("text"), py::arg("name"),
                  py::arg("parameters") = py::none(), py::arg("inputs") = py::none())
      .def(
          "with_parameters",
          [](const Model& self, const py::object& parameters, const py::kwargs& more) {
            py::dict all;
            if (!parameters.is_none()) {
              if (!py::isinstance<py::dict>(parameters))
                throw py::type_error("with_parameters takes a dict, or name=value arguments");
              for (const auto& [k, v] : parameters.cast<py::dict>()) all[k] = v;
            }
            for (const auto& [k, v] : more) all[k] = v;
            return self.with_parameters(all);
          },
          py::arg("parameters") = py::none(),
          "The model read again with these overrides added (name -> number [SI] or text with "
          "a unit, as bgsim --set NAME=VALUE; simulation settings too: t_end, dt, solver, ...).")
      .def("__repr__",
           [](const Model& self) {
             std::string out = "<bondgraph.Model '";
             out += self.name();
             out += "': ";
             out += std::to_string(self.model().graph.num_elements());
             out += " elements, ";
             out += std::to_string(self.model().graph.num_bonds());
             out += " bonds>";
             return out;
           })
      .def_property_readonly("name", &Model::name, "the file name that diagnostics use")
      .def_property_readonly("parameters", &Model::parameters, "name -> value [SI]")
      .def_property_readonly("overrides", &Model::overrides, "the overrides read, name -> text")
      .def_property_readonly("settings", &Model::settings, "the simulate block, after overrides")
      .def_property_readonly("outputs", &Model::outputs)
      .def_property_readonly("signals", &Model::signals, "the input signals the model defines")
      .def_property_readonly("warnings", &Model::warnings, "the model's warnings (Diagnostic)")
      .def("unit", &Model::unit, py::arg("quantity"),
           "The SI unit of a parameter, input, output, state or bond variable, or None.")
      .def("causality", &Model::causality)
      .def(
          "equations", [](const Model& self) { return Equations(self.derived()); },
          "Causality and state equations; ModelError for conflicts.")
      .def(
          "linearize",
          [](const Model& self, const py::object& at) {
            const LinearForm f = self.linear_form(at);
            return linear_object(f.d->system, f);
          },
          py::arg("at") = py::none(),
          "A B C D F G: the model's own when it is linear, else about the initial state with `at` "
          "(state -> value) over it and the inputs at t = 0.")
      .def("simulate", &Model::simulate, py::kw_only(), py::arg("t_end") = py::none(),
           py::arg("dt") = py::none(), py::arg("solver") = py::none(), py::arg("rtol") = py::none(),
           py::arg("atol") = py::none(), py::arg("init") = py::none(),
           py::arg("state_atol") = py::none(), py::arg("outputs") = py::none(),
           py::arg("states") = false, py::arg("max_step") = py::none(),
           py::arg("initial_step") = py::none(), py::arg("max_rows") = py::none(),
           py::arg("check") = true)
      .def("modes", &Model::modes, py::kw_only(), py::arg("at") = py::none())
      .def("response", &Model::response, py::arg("input"), py::arg("outputs") = py::none(),
           py::kw_only(), py::arg("frequencies") = py::none(), py::arg("f_min") = 0.1,
           py::arg("f_max") = 100.0, py::arg("points") = 400, py::arg("at") = py::none())
      .def("rms", &Model::rms, py::kw_only(), py::arg("road_class") = py::none(),
           py::arg("speed") = py::none(), py::arg("convention") = py::none(),
           py::arg("band") = py::none(), py::arg("method") = "integral",
           py::arg("weighting") = "none", py::arg("outputs") = py::none(),
           py::arg("psd_frequencies") = py::none(), py::arg("at") = py::none());
}
