#pragma once
// The text form of derived equations (`bgsim equations --format text`), shared with the Python
// module (tools/python), which offers the same formats as the command line.

#include <string>

#include "bondgraph/equations.hpp"

namespace bgsim {

/// The state equations (explicit where the system has the explicit form, else over the program's
/// variables), the outputs, a DAE's algebraic equations, and notes on eliminated storage and
/// solved loops, one per line.
std::string equations_text(const bondgraph::EquationSystem& s);

}  // namespace bgsim
