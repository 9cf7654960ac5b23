#pragma once
/// @file
/// Exports of derived state equations: JSON, LaTeX, C and Octave/MATLAB.
///
/// Every export carries the same names: states, inputs, outputs and parameters keep their
/// names; where a target language needs identifiers, the name is mapped by c_identifier() and
/// the original is kept beside it (JSON field "c_name", comments in C and Octave).

#include <functional>
#include <iosfwd>
#include <string>
#include <string_view>

#include "bondgraph/equations.hpp"

namespace bondgraph {

/// A valid C (and Octave) identifier for `name`: characters outside [A-Za-z0-9_] become '_',
/// a leading digit gets a leading '_', and a keyword of C, C++ or Octave (or a macro of the
/// headers the C includes) gets a trailing '_'. "front.spring" → "front_spring", "1a" → "_1a",
/// "long" → "long_", "end" → "end_".
[[nodiscard]] std::string c_identifier(std::string_view name);

/// The SI unit of a quantity of the system by name (a state, algebraic variable, input, output
/// or parameter) as text, "kg*m/s" or "N/m"; "" when it is not known. The library does not know
/// units (the model file does): bgsim passes the parser's quantity_dimension(). Given to an
/// export, the units are written beside the names: a "unit" field in JSON, "[unit]" in the C
/// and Octave comments.
using UnitOf = std::function<std::string(const std::string& name)>;

/// JSON with the schema of docs/equations-json.md.
[[nodiscard]] std::string export_json(const EquationSystem& system, const UnitOf& unit_of = {});
/// The same text written to `out` as it is made, element by element, without holding the
/// document (for large models: `bgsim equations --format json -o FILE` streams to the file).
void export_json(const EquationSystem& system, std::ostream& out, const UnitOf& unit_of = {});

/// A LaTeX `align` environment: the explicit state equations and outputs when they exist,
/// otherwise the assignment program followed by the state equations.
[[nodiscard]] std::string export_latex(const EquationSystem& system);

/// A self-contained C99 pair: `<prefix>_rhs` computes ẋ and y, `<prefix>_jacobian` computes
/// ∂f/∂x (row-major, n × n) derived symbolically through the assignment program; parameters are
/// a struct with defaults `<prefix>_default_params`. Compiles with `cc -std=c99 -Wall -Werror -c`.
///
/// For a DAE (system.is_dae()) every function also takes the algebraic values z (in algebraic()
/// order, after x): `<prefix>_rhs` computes ẋ = f(t, x, z, u) and y, `<prefix>_residual` computes
/// g(t, x, z, u), and `<prefix>_jacobian` the (n + nz) × (n + nz) row-major Jacobian of [f; g]
/// with respect to [x; z]; `<PREFIX>_NUM_ALGEBRAIC` gives nz. The header says how to drive IDA
/// or a Newton solve for z with them (docs/equations.md, "Exports").
struct CExport {
  std::string header;  ///< contents of <prefix>.h
  std::string source;  ///< contents of <prefix>.c, which includes the header
};
/// `prefix` names the functions and types (made a C identifier: `my-model` gives `my_model_rhs`);
/// the source includes `header_file`, or `<prefix>.h` when that is empty, so that a pair written
/// as `my-model.c`/`my-model.h` finds its header.
[[nodiscard]] CExport export_c(const EquationSystem& system, std::string_view prefix = "model",
                               std::string_view header_file = {}, const UnitOf& unit_of = {});

/// An Octave/MATLAB function file `<name>.m`: `xdot = name(t, x, u, p)`, with `u` and `p`
/// optional (zero inputs, default parameters), so that `ode45(@(t, x) name(t, x), ...)` works;
/// a second return value gives y. For a DAE, the implicit form of `ode15i` instead:
/// `[res, out] = name(t, y, yp, u, p)` with y = [x; z] and res = [yp(1:n) − f; g]; its comment
/// shows the `decic` call that makes initial values consistent.
[[nodiscard]] std::string export_octave(const EquationSystem& system,
                                        std::string_view function_name = "model_rhs",
                                        const UnitOf& unit_of = {});

}  // namespace bondgraph
