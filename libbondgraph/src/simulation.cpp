#include "bondgraph/simulation.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>

#include <arkode/arkode_arkstep.h>
#include <arkode/arkode_butcher.h>
#include <arkode/arkode_erkstep.h>
#include <cvode/cvode.h>
#include <ida/ida.h>
#include <kinsol/kinsol.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunlinsol/sunlinsol_klu.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunmatrix/sunmatrix_sparse.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>
#include <Eigen/LU>

#include "bondgraph/compiled.hpp"
#include "bondgraph/suggest.hpp"
#include "simulation_detail.hpp"

namespace bondgraph {

std::optional<Solver> solver_from_name(std::string_view name) {
  for (Solver s : {Solver::kCvodeBdf, Solver::kCvodeAdams, Solver::kArkodeErk, Solver::kRk4,
                   Solver::kIda}) {
    if (name == to_string(s)) return s;
  }
  return std::nullopt;
}

std::string solver_names() {
  std::string out;
  for (std::string_view n : kSolverNames) {
    if (!out.empty()) out += ", ";
    out += n;
  }
  return out;
}

const std::vector<double>& SimulationResult::column(std::string_view name) const {
  for (std::size_t k = 0; k < names.size() && k < columns.size(); ++k) {
    if (names[k] == name) return columns[k];
  }
  std::string text = "the results have no column '" + printable(name) + "'";
  if (auto m = closest_match(name, names)) text += "; did you mean '" + *m + "'?";
  std::string all;
  for (const std::string& n : names) all += (all.empty() ? "" : ", ") + n;
  throw Error(text + " (columns: " + (all.empty() ? "none" : all) + ")");
}

const char* to_string(Solver s) {
  switch (s) {
    case Solver::kCvodeBdf: return "cvode-bdf";
    case Solver::kCvodeAdams: return "cvode-adams";
    case Solver::kArkodeErk: return "arkode-erk";
    case Solver::kRk4: return "rk4";
    case Solver::kIda: return "ida";
  }
  return "cvode-bdf";
}

const char* to_string(JacobianMethod m) {
  switch (m) {
    case JacobianMethod::kNone: return "none";
    case JacobianMethod::kDenseDifferenceQuotients: return "dense difference quotients";
    case JacobianMethod::kDense: return "dense analytic";
    case JacobianMethod::kSparse: return "sparse analytic (KLU)";
  }
  return "none";
}

namespace {

// One move-only owner per SUNDIALS handle.
struct Context {
  SUNContext ctx = nullptr;
  Context() {
    if (SUNContext_Create(nullptr, &ctx) != 0) throw Error("SUNContext_Create failed");
  }
  ~Context() { SUNContext_Free(&ctx); }
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;
};
struct Vector {
  N_Vector v = nullptr;
  Vector(sunindextype n, SUNContext ctx) : v(N_VNew_Serial(n, ctx)) {
    if (v == nullptr) throw Error("N_VNew_Serial failed");
  }
  ~Vector() { N_VDestroy(v); }
  Vector(const Vector&) = delete;
  Vector& operator=(const Vector&) = delete;
  double* data() const { return N_VGetArrayPointer(v); }
};
// The memory block of a CVODE, IDA or KINSOL solver, freed by `Free`.
template <auto Free>
struct Memory {
  void* mem = nullptr;
  Memory() = default;
  Memory(void* m, const char* create) { reset(m, create); }
  void reset(void* m, const char* create) {
    if (m == nullptr) throw Error(std::string(create) + " failed");
    mem = m;
  }
  ~Memory() {
    if (mem != nullptr) Free(&mem);
  }
  Memory(const Memory&) = delete;
  Memory& operator=(const Memory&) = delete;
};
struct ExplicitIntegrator {
  void* mem = nullptr;
  bool ark = false;  // ARKStep (explicit table) rather than ERKStep
  ExplicitIntegrator(void* m, bool arkstep) : mem(m), ark(arkstep) {
    if (mem == nullptr) throw Error(ark ? "ARKStepCreate failed" : "ERKStepCreate failed");
  }
  ~ExplicitIntegrator() {
    if (ark) {
      ARKStepFree(&mem);
    } else {
      ERKStepFree(&mem);
    }
  }
  ExplicitIntegrator(const ExplicitIntegrator&) = delete;
  ExplicitIntegrator& operator=(const ExplicitIntegrator&) = delete;
};
// A SUNDIALS handle that `Free` releases, if it was ever set.
template <typename Handle, auto Free>
struct Owned {
  Handle h = nullptr;
  Owned() = default;
  ~Owned() {
    if (h != nullptr) Free(h);
  }
  Owned(const Owned&) = delete;
  Owned& operator=(const Owned&) = delete;
};
using ButcherTable = Owned<ARKodeButcherTable, ARKodeButcherTable_Free>;
using Matrix = Owned<SUNMatrix, SUNMatDestroy>;
using LinearSolver = Owned<SUNLinearSolver, SUNLinSolFree>;
using NonlinearSolver = Owned<SUNNonlinearSolver, SUNNonlinSolFree>;

using FlagName = char* (*)(long int);

// The name SUNDIALS gives a return flag; its functions allocate the string with malloc.
std::string flag_text(int flag, FlagName names) {
  char* name = names(flag);
  std::string text = name != nullptr ? name : std::to_string(flag);
  std::free(name);  // NOLINT: allocated by SUNDIALS with malloc
  return text;
}

// Every SUNDIALS setup call goes through here: a failure names the call and the flag, in the
// vocabulary of the package the call belongs to.
void check(int flag, const char* call, FlagName names = CVodeGetReturnFlagName) {
  if (flag >= 0) return;
  throw Error(std::string(call) + " failed: " + flag_text(flag, names));
}

struct Problem {
  const EquationSystem* system = nullptr;
  const CompiledSystem* compiled = nullptr;
  mutable EvaluationWorkspace workspace;
  const InputFunction* inputs = nullptr;
  std::vector<double> u, du;
  std::vector<double> up, um;  // scratch for the input rates, kept to avoid allocating per call
  bool needs_rates = false;
  const Eigen::MatrixXd* dense_a = nullptr;
  // A sparse Jacobian in compressed sparse rows: of a linear model (A, with its values) or of a
  // nonlinear one (the compiled tape's pattern; the values computed on each call). The pattern
  // goes to SUNDIALS on every evaluation because SUNMatZero clears the index arrays too.
  struct Sparse {
    std::vector<sunindextype> rows, columns;
    std::vector<sunindextype> diagonal;  // where each row's diagonal entry is
    std::vector<double> values;          // linear: A's entries; nonlinear: scratch
    bool linear = false;
  } sparse;
  std::string last_error;
  // The last right-hand side that was not finite: its time, state and inputs, for diagnose().
  bool rhs_failed = false;
  double failed_t = 0.0;
  std::vector<double> failed_x, failed_u;

  // DAEs. z holds the algebraic values: the last solution, and the next KINSOL solve's guess.
  std::vector<double> z, residual, xdot;
  void* kinsol = nullptr;  // set when an ODE solver runs a DAE
  N_Vector z_vector = nullptr, z_scale = nullptr, f_scale = nullptr;  // f_scale: all ones
  double t_now = 0.0;
  const double* x_now = nullptr;
  long algebraic_solves = 0, algebraic_iterations = 0;
  std::string algebraic_error;  // why the last failed KINSOL solve failed

  // The inputs at t, and their rates when the equations read them and `rates` asks for them.
  void eval_inputs(double t, bool rates = true) {
    (*inputs)(t, u);
    if (!needs_rates || !rates) return;
    // Input rates by a central difference of the input functions: exact for the linear and
    // polynomial signals of the language to rounding, and only used by derivative causality.
    const double h = 1e-6 * std::max(1.0, std::abs(t));
    up.resize(u.size());
    um.resize(u.size());
    (*inputs)(t + h, up);
    (*inputs)(t - h, um);
    for (std::size_t j = 0; j < u.size(); ++j) du[j] = (up[j] - um[j]) / (2 * h);
  }

  // Solves the algebraic equations g(t, x, z) = 0 for z with KINSOL, from the last z; the
  // inputs at t must be current. False when KINSOL fails (last_error says why).
  bool solve_algebraic(double t, const double* x);
};

// KINSOL's system function: the residuals at z for the Problem's current t and x.
int algebraic_system(N_Vector zz, N_Vector ff, void* data) {
  auto* p = static_cast<Problem*>(data);
  const std::size_t nz = p->z.size();
  const std::span<double> f(N_VGetArrayPointer(ff), nz);
  p->compiled->rhs(p->t_now, {p->x_now, p->xdot.size()}, {N_VGetArrayPointer(zz), nz}, p->u, p->du,
                   p->xdot, f, p->workspace);
  for (double v : f) {
    if (!std::isfinite(v)) return 1;  // recoverable: KINSOL's line search steps back
  }
  return 0;
}

bool Problem::solve_algebraic(double t, const double* x) {
  t_now = t;
  x_now = x;
  double* zv = N_VGetArrayPointer(z_vector);
  double* scale = N_VGetArrayPointer(z_scale);
  for (std::size_t k = 0; k < z.size(); ++k) {
    zv[k] = z[k];
    scale[k] = 1.0 / std::max(1.0, std::abs(z[k]));  // steps measured relative to the values
  }
  const int flag = KINSol(kinsol, z_vector, KIN_LINESEARCH, z_scale, f_scale);
  long iterations = 0;
  KINGetNumNonlinSolvIters(kinsol, &iterations);
  ++algebraic_solves;
  algebraic_iterations += iterations;
  // KIN_SUCCESS, KIN_INITIAL_GUESS_OK, or KIN_STEP_LT_STPTOL: the step fell below the relative
  // step tolerance, i.e. the iteration is at rounding level.
  if (flag < 0) {
    algebraic_error =
        "the algebraic equations have no solution near the last one at t = " + format_number(t) +
        " s: " + flag_text(flag, KINGetReturnFlagName) +
        (last_error.empty() ? "" : " (" + last_error + ")");
    last_error.clear();
    return false;
  }
  std::copy(zv, zv + z.size(), z.begin());
  return true;
}

// The right-hand side for CVODE and ARKODE; a DAE first solves its algebraic equations.
int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* data) {
  auto* p = static_cast<Problem*>(data);
  const auto n = static_cast<std::size_t>(N_VGetLength(y));
  p->eval_inputs(t);
  const std::span<double> out(N_VGetArrayPointer(ydot), n);
  if (p->kinsol != nullptr) {
    if (!p->solve_algebraic(t, N_VGetArrayPointer(y))) return 1;
    p->compiled->rhs(t, {N_VGetArrayPointer(y), n}, p->z, p->u, p->du, out, p->residual,
                     p->workspace);
  } else {
    p->compiled->rhs(t, {N_VGetArrayPointer(y), n}, p->u, p->du, out, p->workspace);
  }
  for (double v : out) {
    if (!std::isfinite(v)) {
      p->rhs_failed = true;
      p->failed_t = t;
      p->failed_x.assign(N_VGetArrayPointer(y), N_VGetArrayPointer(y) + n);
      p->failed_u = p->u;
      return 1;  // recoverable: the step is retried smaller
    }
  }
  return 0;
}

// The first equation, in evaluation order, that is not finite while all it reads is: the
// reference evaluator (EquationSystem::evaluate_all) on the state and inputs of the failed call,
// once, after the run has failed.
std::optional<EvaluationFailure> diagnose(const EquationSystem& system, double t,
                                          const std::vector<double>& x,
                                          const std::vector<double>& u) {
  if (system.is_dae() || x.size() != system.states().size() || u.size() != system.inputs().size())
    return std::nullopt;
  std::unordered_map<std::string, double> values;
  try {
    values = system.evaluate_all(Eigen::Map<const Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size())),
                                 Eigen::Map<const Eigen::VectorXd>(u.data(), static_cast<Eigen::Index>(u.size())), t);
  } catch (const Error&) {
    return std::nullopt;
  }
  const auto finite_reads = [&](const Expr& e) {
    std::vector<std::pair<std::string, double>> reads;
    for (const std::string& name : e.symbols()) {
      const auto it = values.find(name);
      if (it == values.end() || !std::isfinite(it->second)) return std::optional<decltype(reads)>{};
      reads.emplace_back(name, it->second);
    }
    return std::optional<decltype(reads)>(std::move(reads));
  };
  const auto failure = [&](std::string variable, const Expr& e,
                           std::optional<std::vector<std::pair<std::string, double>>> reads,
                           double value) -> std::optional<EvaluationFailure> {
    if (std::isfinite(value) || !reads) return std::nullopt;
    return EvaluationFailure{t, std::move(variable), e.to_string(), value, std::move(*reads)};
  };
  for (const Assignment& a : system.program()) {
    const auto it = values.find(a.name);
    if (it == values.end()) continue;
    if (auto f = failure(a.name, a.value, finite_reads(a.value), it->second)) return f;
  }
  for (std::size_t i = 0; i < system.states().size(); ++i) {
    const Expr& e = system.state_derivatives()[i];
    if (auto f = failure("der(" + system.states()[i].name + ")", e, finite_reads(e),
                         e.evaluate(values))) {
      return f;
    }
  }
  return std::nullopt;
}

// IDA's residual F(t, y, ẏ) with y = (x, z): ẋ − f(t, x, z) for the states, g(t, x, z) for the
// algebraic variables.
int ida_residual(sunrealtype t, N_Vector yy, N_Vector yp, N_Vector rr, void* data) {
  auto* p = static_cast<Problem*>(data);
  const std::size_t n = p->xdot.size(), nz = p->z.size();
  const double* y = N_VGetArrayPointer(yy);
  const double* dy = N_VGetArrayPointer(yp);
  double* r = N_VGetArrayPointer(rr);
  p->eval_inputs(t);
  if (nz > 0) {
    p->compiled->rhs(t, {y, n}, {y + n, nz}, p->u, p->du, p->xdot, {r + n, nz}, p->workspace);
  } else {
    p->compiled->rhs(t, {y, n}, p->u, p->du, p->xdot, p->workspace);
  }
  for (std::size_t i = 0; i < n; ++i) r[i] = dy[i] - p->xdot[i];
  for (std::size_t i = 0; i < n + nz; ++i) {
    if (!std::isfinite(r[i])) return 1;
  }
  return 0;
}

// The algebraic variables' rates at a consistent point (t, x, z) with ẋ = xdot: g(t, x, z) = 0
// along the solution gives ∂g/∂z ż = −(∂g/∂x ẋ + ∂g/∂t), the last term through the inputs and t.
// Both sides by central differences (a directional one for the right, one column per algebraic
// variable for ∂g/∂z). Writes ż to `zdot` and returns true; false, leaving it, when there are
// too many algebraic variables for a dense solve or ∂g/∂z is singular there.
bool consistent_algebraic_rates(const CompiledSystem& compiled, Problem& p, double t,
                                const std::vector<double>& x, const double* xdot, double* zdot) {
  const std::size_t n = x.size(), nz = p.z.size();
  constexpr std::size_t kMostDense = 400;
  if (nz == 0 || nz > kMostDense) return false;
  std::vector<double> xs(n), zs = p.z, gp(nz), gm(nz), scratch(n);
  auto residual = [&](double ts, const std::vector<double>& xv, const std::vector<double>& zv,
                      std::vector<double>& g) {
    p.eval_inputs(ts);
    compiled.rhs(ts, xv, zv, p.u, p.du, scratch, g, p.workspace);
  };
  // The time step of the directional difference: the inputs' (a millionth of max(1, |t|)),
  // shorter where a state would move by more than a millionth of max(1, |x|) in it.
  double rate = 0.0;
  for (std::size_t i = 0; i < n; ++i)
    rate = std::max(rate, std::abs(xdot[i]) / std::max(std::abs(x[i]), 1.0));
  const double h = 1e-6 * std::max(std::abs(t), 1.0) / std::max(1.0, rate);
  for (std::size_t i = 0; i < n; ++i) xs[i] = x[i] + h * xdot[i];
  residual(t + h, xs, p.z, gp);
  for (std::size_t i = 0; i < n; ++i) xs[i] = x[i] - h * xdot[i];
  residual(t - h, xs, p.z, gm);
  Eigen::VectorXd b(static_cast<Eigen::Index>(nz));
  for (std::size_t k = 0; k < nz; ++k) b[static_cast<Eigen::Index>(k)] = -(gp[k] - gm[k]) / (2 * h);
  Eigen::MatrixXd gz(static_cast<Eigen::Index>(nz), static_cast<Eigen::Index>(nz));
  for (std::size_t j = 0; j < nz; ++j) {
    const double step = 1e-7 * std::max(1.0, std::abs(p.z[j]));
    zs[j] = p.z[j] + step;
    residual(t, x, zs, gp);
    zs[j] = p.z[j] - step;
    residual(t, x, zs, gm);
    zs[j] = p.z[j];
    for (std::size_t k = 0; k < nz; ++k)
      gz(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j)) = (gp[k] - gm[k]) / (2 * step);
  }
  p.eval_inputs(t);
  if (!gz.allFinite() || !b.allFinite()) return false;
  // A singular ∂g/∂z leaves a pivot zero, and the solution not finite.
  const Eigen::VectorXd sol = Eigen::PartialPivLU<Eigen::MatrixXd>(gz).solve(b);
  if (!sol.allFinite()) return false;
  for (std::size_t k = 0; k < nz; ++k) zdot[k] = sol[static_cast<Eigen::Index>(k)];
  return true;
}

int dense_jacobian(sunrealtype, N_Vector, N_Vector, SUNMatrix jac, void* data, N_Vector, N_Vector,
                   N_Vector) {
  const auto* p = static_cast<Problem*>(data);
  const Eigen::MatrixXd& a = *p->dense_a;
  for (Eigen::Index j = 0; j < a.cols(); ++j) {
    sunrealtype* col = SUNDenseMatrix_Column(jac, j);
    for (Eigen::Index i = 0; i < a.rows(); ++i) col[i] = a(i, j);
  }
  return 0;
}

// ∂f/∂x of a nonlinear ODE from its compiled symbolic derivatives.
int nonlinear_jacobian(sunrealtype t, N_Vector y, N_Vector, SUNMatrix jac, void* data, N_Vector,
                       N_Vector, N_Vector) {
  auto* p = static_cast<Problem*>(data);
  const auto n = static_cast<std::size_t>(N_VGetLength(y));
  p->eval_inputs(t);
  // A dense SUNDIALS matrix is column-major and contiguous, as jacobian() writes.
  p->compiled->jacobian(t, {N_VGetArrayPointer(y), n}, p->u, p->du,
                        {SUNDenseMatrix_Data(jac), n * n}, p->workspace);
  for (std::size_t k = 0; k < n * n; ++k) {
    if (!std::isfinite(SUNDenseMatrix_Data(jac)[k])) return 1;
  }
  return 0;
}

// IDA's iteration matrix cj I − ∂f/∂x for a nonlinear ODE.
int ida_nonlinear_jacobian(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector, N_Vector,
                           SUNMatrix jac, void* data, N_Vector, N_Vector, N_Vector) {
  auto* p = static_cast<Problem*>(data);
  const auto n = static_cast<std::size_t>(N_VGetLength(yy));
  p->eval_inputs(t);
  double* j = SUNDenseMatrix_Data(jac);
  p->compiled->jacobian(t, {N_VGetArrayPointer(yy), n}, p->u, p->du, {j, n * n}, p->workspace);
  for (std::size_t k = 0; k < n * n; ++k) j[k] = -j[k];
  for (std::size_t i = 0; i < n; ++i) j[i * n + i] += cj;
  return 0;
}

// IDA's iteration matrix ∂F/∂y + cj ∂F/∂ẏ = cj I − A for a linear ODE.
int ida_dense_jacobian(sunrealtype, sunrealtype cj, N_Vector, N_Vector, N_Vector, SUNMatrix jac,
                       void* data, N_Vector, N_Vector, N_Vector) {
  const auto* p = static_cast<Problem*>(data);
  const Eigen::MatrixXd& a = *p->dense_a;
  for (Eigen::Index j = 0; j < a.cols(); ++j) {
    sunrealtype* col = SUNDenseMatrix_Column(jac, j);
    for (Eigen::Index i = 0; i < a.rows(); ++i) col[i] = (i == j ? cj : 0.0) - a(i, j);
  }
  return 0;
}

// Hands the pattern to a SUNDIALS CSR matrix of exactly that many entries.
void write_pattern(const Problem::Sparse& sp, SUNMatrix jac) {
  std::copy(sp.rows.begin(), sp.rows.end(), SUNSparseMatrix_IndexPointers(jac));
  std::copy(sp.columns.begin(), sp.columns.end(), SUNSparseMatrix_IndexValues(jac));
}

// The values of the sparse ∂(f, g)/∂(x, z) into `values`; false when one is not finite.
bool sparse_values(Problem& p, double t, const double* y, double* values) {
  const Problem::Sparse& sp = p.sparse;
  const std::size_t count = sp.columns.size();
  if (sp.linear) {
    std::copy(sp.values.begin(), sp.values.end(), values);
    return true;
  }
  const std::size_t n = p.xdot.size(), nz = p.z.size();
  p.eval_inputs(t);
  if (nz > 0) {
    p.compiled->sparse_jacobian(t, {y, n}, {y + n, nz}, p.u, p.du, {values, count}, p.workspace);
  } else {
    p.compiled->sparse_jacobian(t, {y, n}, p.u, p.du, {values, count}, p.workspace);
  }
  return std::all_of(values, values + count, [](double v) { return std::isfinite(v); });
}

// CVODE's sparse ∂f/∂x, for KLU.
int sparse_jacobian(sunrealtype t, N_Vector y, N_Vector, SUNMatrix jac, void* data, N_Vector,
                    N_Vector, N_Vector) {
  auto* p = static_cast<Problem*>(data);
  write_pattern(p->sparse, jac);
  return sparse_values(*p, t, N_VGetArrayPointer(y), SUNSparseMatrix_Data(jac)) ? 0 : 1;
}

// IDA's sparse iteration matrix ∂F/∂y + cj ∂F/∂ẏ: cj I − ∂f/∂(x, z) in the rows of the states,
// ∂g/∂(x, z) in those of the algebraic variables.
int ida_sparse_jacobian(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector, N_Vector,
                        SUNMatrix jac, void* data, N_Vector, N_Vector, N_Vector) {
  auto* p = static_cast<Problem*>(data);
  const Problem::Sparse& sp = p->sparse;
  write_pattern(sp, jac);
  double* values = SUNSparseMatrix_Data(jac);
  if (!sparse_values(*p, t, N_VGetArrayPointer(yy), values)) return 1;
  const std::size_t n = p->xdot.size();
  for (std::size_t i = 0; i < n; ++i) {
    const auto row = static_cast<std::size_t>(sp.rows[i]),
               next = static_cast<std::size_t>(sp.rows[i + 1]);
    for (std::size_t k = row; k < next; ++k) values[k] = -values[k];
    values[sp.diagonal[i]] += cj;
  }
  return 0;
}

// The same iteration matrix dense, for a small DAE.
int ida_dae_dense_jacobian(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector, N_Vector,
                           SUNMatrix jac, void* data, N_Vector, N_Vector, N_Vector) {
  auto* p = static_cast<Problem*>(data);
  const Problem::Sparse& sp = p->sparse;
  if (!sparse_values(*p, t, N_VGetArrayPointer(yy), p->sparse.values.data())) return 1;
  SUNMatZero(jac);
  const std::size_t n = p->xdot.size(), ny = sp.rows.size() - 1;
  for (std::size_t i = 0; i < ny; ++i) {
    const double sign = i < n ? -1.0 : 1.0;
    for (auto k = static_cast<std::size_t>(sp.rows[i]);
         k < static_cast<std::size_t>(sp.rows[i + 1]); ++k)
      SUNDenseMatrix_Column(jac, sp.columns[k])[i] = sign * sp.values[k];
    if (i < n) SUNDenseMatrix_Column(jac, static_cast<sunindextype>(i))[i] += cj;
  }
  return 0;
}

void error_handler(int, const char* module, const char* function, char* msg, void* data) {
  auto* p = static_cast<Problem*>(data);
  p->last_error = std::string(module) + "/" + function + ": " + msg;
}

// Sparse LU (KLU) pays once a matrix is large and sparse: dense LU costs n³/3 a factorisation,
// 2.7 GFLOP at 2000 states, where the chain benchmark spent 4.4 s of a 1 s run in it.
bool worth_klu(std::size_t dimension, std::size_t nonzeros) {
  return dimension > 100 && nonzeros <= dimension * dimension / 10;
}

// The pattern of a linear model's A with every diagonal entry, explicit zeros included: CVODE
// forms I − γJ in place, and SUNDIALS 6.4's SUNMatScaleAddI_Sparse rebuilds the whole matrix for
// each missing diagonal (92 % of a 10⁴-cell chain's run before this, quadratic in N).
void linear_pattern(const Eigen::SparseMatrix<double, Eigen::RowMajor>& a, Problem::Sparse& sp) {
  sp = {};
  sp.linear = true;
  sp.rows.push_back(0);
  for (Eigen::Index i = 0; i < a.outerSize(); ++i) {
    bool diagonal = false;
    auto add = [&](Eigen::Index column, double value) {
      if (column == i) sp.diagonal.push_back(static_cast<sunindextype>(sp.columns.size()));
      sp.columns.push_back(column);
      sp.values.push_back(value);
    };
    for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator it(a, i); it; ++it) {
      if (!diagonal && it.col() >= i) {
        if (it.col() > i) add(i, 0.0);
        diagonal = true;
      }
      add(it.col(), it.value());
    }
    if (!diagonal) add(i, 0.0);
    sp.rows.push_back(static_cast<sunindextype>(sp.columns.size()));
  }
}

// The pattern of a nonlinear model's compiled Jacobian (which holds the diagonal already).
void tape_pattern(const CompiledSystem& c, Problem::Sparse& sp) {
  sp = {};
  const auto& rows = c.jacobian_row_begin();
  const auto& columns = c.jacobian_columns();
  sp.rows.assign(rows.begin(), rows.end());
  sp.columns.assign(columns.begin(), columns.end());
  sp.values.assign(columns.size(), 0.0);
  for (std::size_t i = 0; i + 1 < rows.size(); ++i) {
    const auto* first = columns.data() + rows[i];
    const auto* last = columns.data() + rows[i + 1];
    const auto* d = std::lower_bound(first, last, static_cast<std::uint32_t>(i));
    assert(d != last && *d == i);
    sp.diagonal.push_back(static_cast<sunindextype>(d - columns.data()));
  }
}

}  // namespace

std::vector<std::string> result_names(const EquationSystem& system) {
  std::vector<std::string> names;
  for (const OutputRequest& out : system.outputs()) names.push_back(out.name);
  for (const StateVariable& st : system.states()) names.push_back(st.name);
  const std::size_t named = names.size();  // an algebraic variable may be an output already
  for (const AlgebraicVariable& z : system.algebraic()) {
    const auto end = names.begin() + static_cast<std::ptrdiff_t>(named);
    if (std::find(names.begin(), end, z.name) == end) names.push_back(z.name);
  }
  return names;
}

std::uint64_t output_rows(const SimulationOptions& o) {
  auto seconds = [](double t) { return format_number(t) + " s"; };
  for (const auto& [name, value] :
       {std::pair{"t_start", o.t_start}, std::pair{"t_end", o.t_end}, std::pair{"dt", o.dt}}) {
    if (!std::isfinite(value))
      throw Error(std::string("simulate: ") + name + " = " + format_number(value) +
                  " is not a finite time");
  }
  if (!(o.dt > 0.0)) throw Error("simulate: dt = " + seconds(o.dt) + "; it must be positive");
  if (!(o.t_end > o.t_start)) {
    throw Error("simulate: t_end = " + seconds(o.t_end) +
                " is not after t_start = " + seconds(o.t_start));
  }
  const double intervals = (o.t_end - o.t_start) / o.dt;
  char count[32];
  std::snprintf(count, sizeof count, "%.3g", std::floor(intervals + 1e-9) + 1.0);
  const std::string grid = "the output grid from t = " + seconds(o.t_start) + " to " +
                           seconds(o.t_end) + " in steps of dt = " + seconds(o.dt) + " (" + count +
                           " rows)";
  // Consecutive times must differ in floating point, and by enough for the solvers, which need a
  // step of a few units in the last place: at least 8 ulps of the grid's largest |t|. That also
  // bounds the steps below 2^51, so k and k·dt are exact enough in a double.
  const double largest = std::max(std::abs(o.t_start), std::abs(o.t_end));
  const double ulp = std::nextafter(largest, INFINITY) - largest;
  if (o.dt < 8.0 * ulp) {
    // Four significant digits, the least step rounded up so that it is enough.
    auto digits = [](double x, bool up) {
      const double unit = std::pow(10.0, std::floor(std::log10(x)) - 3.0);
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.4g s", up ? std::ceil(x / unit) * unit : x);
      return std::string(buf);
    };
    throw Error("simulate: " + grid + " cannot be represented: at t = " + seconds(largest) +
                " consecutive doubles are " + digits(ulp, false) +
                " apart, so t + dt is t or nearly; make dt at least " + digits(8.0 * ulp, true) +
                " (or t_end smaller, or start the run nearer t = 0)");
  }
  const auto steps = static_cast<std::uint64_t>(std::floor(intervals + 1e-9));
  if (steps == 0) {
    throw Error("simulate: dt = " + seconds(o.dt) +
                " is longer than the run, t_end - t_start = " + seconds(o.t_end - o.t_start) +
                ", so the only output would be the initial row; make dt at most " +
                seconds(o.t_end - o.t_start));
  }
  if (steps >= o.max_output_rows) {  // steps + 1 rows
    char cap[32];
    std::snprintf(cap, sizeof cap, "%.3g", static_cast<double>(o.max_output_rows));
    throw Error("simulate: " + grid + " has more rows than max_output_rows = " + cap +
                " (each row is held in memory or written out); make dt larger or t_end "
                "smaller, or raise the cap (bgsim simulate --max-rows N)");
  }
  return steps + 1;
}

std::vector<std::size_t> detail::selected_columns(const std::vector<std::string>& all,
                                                  const std::vector<std::string>& columns) {
  std::vector<std::size_t> selected;
  if (columns.empty()) {
    for (std::size_t k = 0; k < all.size(); ++k) selected.push_back(k);
    return selected;
  }
  std::unordered_map<std::string_view, std::size_t> index;
  for (std::size_t k = 0; k < all.size(); ++k) index.emplace(all[k], k);
  std::vector<bool> taken(all.size(), false);
  for (const std::string& name : columns) {
    const auto it = index.find(name);
    if (it == index.end()) {
      std::string message = "simulate: columns names '" + name +
                            "', which is not an output, a state or an algebraic variable";
      if (const auto close = closest_match(name, all)) message += "; did you mean '" + *close + "'?";
      throw Error(message);
    }
    if (taken[it->second]) throw Error("simulate: columns names '" + name + "' twice");
    taken[it->second] = true;
    selected.push_back(it->second);
  }
  return selected;
}

namespace {

// The run itself, options checked; simulate() adds the tolerance warnings around it. `peaks`
// receives each state's largest |value| at the output times (for the warnings after the run),
// whichever columns are recorded.
SimulationResult integrate(const EquationSystem& system, const InputFunction& inputs,
                           const SimulationOptions& o, std::vector<double>& peaks) {
  const std::size_t n = system.states().size();
  const std::size_t m = system.inputs().size();
  const std::size_t nz = system.algebraic().size();
  // The output grid first: an impossible or runaway one is refused before any work.
  const auto steps = static_cast<long>(output_rows(o) - 1);
  if (!(o.rtol > 0.0) || !(o.atol > 0.0)) {
    throw Error("simulate: need rtol > 0 and atol > 0");
  }
  for (const auto& [name, value] : {std::pair{"max_step", o.max_step},
                                    std::pair{"initial_step", o.initial_step}}) {
    if (!(value >= 0.0) || !std::isfinite(value)) {
      throw Error(std::string("simulate: ") + name + " = " + format_number(value) +
                  " s; it must be 0 (the solver's choice) or a positive time");
    }
  }
  if (!o.x0.empty() && o.x0.size() != n) {
    throw Error("simulate: " + std::to_string(o.x0.size()) + " initial values for " +
                std::to_string(n) + " states");
  }
  if (!o.z0.empty() && o.z0.size() != nz) {
    throw Error("simulate: " + std::to_string(o.z0.size()) + " initial guesses for " +
                std::to_string(nz) + " algebraic variables");
  }
  // Absolute tolerances per state, in state order; empty when one atol serves every state.
  std::vector<double> abstol;
  if (!o.state_atol.empty()) {
    abstol.assign(n, o.atol);
    std::unordered_map<std::string_view, std::size_t> index;
    for (std::size_t i = 0; i < n; ++i) index.emplace(system.states()[i].name, i);
    for (const auto& [name, value] : o.state_atol) {
      const auto it = index.find(name);
      if (it == index.end()) {
        std::vector<std::string> names;
        for (const StateVariable& st : system.states()) names.push_back(st.name);
        std::string message = "simulate: state_atol names '" + name + "', which is not a state";
        if (const auto close = closest_match(name, names)) {
          message += "; did you mean '" + *close + "'?";
        } else if (names.empty()) {
          message += "; the model has no states";
        } else if (names.size() <= 10) {
          message += "; the states are: ";
          for (std::size_t i = 0; i < names.size(); ++i) message += (i > 0 ? ", " : "") + names[i];
        }
        throw Error(message);
      }
      if (!(value > 0.0) || !std::isfinite(value)) {
        throw Error("simulate: state_atol of '" + name + "' is " + format_number(value) +
                    "; it must be positive and finite");
      }
      abstol[it->second] = value;
    }
  }
  const CompiledSystem compiled(system);
  Problem p;
  p.system = &system;
  p.compiled = &compiled;
  p.workspace = compiled.workspace();
  p.inputs = &inputs;
  p.u.assign(m, 0.0);
  p.du.assign(m, 0.0);
  p.needs_rates =
      system.uses_input_rates() || (system.is_linear() && system.linear().has_input_derivatives());
  p.z = o.z0.empty() ? std::vector<double>(nz, 0.0) : o.z0;
  p.residual.assign(nz, 0.0);
  p.xdot.assign(n, 0.0);

  SimulationResult r;
  // The recorded columns, each an output, a state or an algebraic variable (its index among
  // those), in the order asked for.
  const std::size_t n_out = system.outputs().size();
  const std::vector<std::string> all = result_names(system);
  std::vector<std::size_t> z_columns;  // the algebraic variables among them, in order
  for (std::size_t k = 0; k < nz; ++k) {
    const auto first = all.begin() + static_cast<std::ptrdiff_t>(n_out + n);
    if (std::find(first, all.end(), system.algebraic()[k].name) != all.end()) z_columns.push_back(k);
  }
  const std::vector<std::size_t> selected = detail::selected_columns(all, o.columns);  // into `all`
  for (const std::size_t k : selected) r.names.push_back(all[k]);
  std::vector<std::size_t> selected_outputs;  // the recorded outputs, in `selected` order
  for (const std::size_t k : selected) {
    if (k < n_out) selected_outputs.push_back(k);
  }
  // An explicit ODE evaluates only what its recorded outputs read; a DAE solves for z and runs
  // the whole program, as every output may read z.
  std::optional<OutputSelection> output_plan;
  if (nz == 0 && !selected_outputs.empty()) output_plan = compiled.select_outputs(selected_outputs);
  if (!o.sink) r.columns.assign(r.names.size(), {});
  std::vector<double> x = o.x0.empty() ? std::vector<double>(n, 0.0) : o.x0;
  std::vector<double> y(n_out), y_selected(selected_outputs.size()), xdot(n), row(selected.size());
  peaks.assign(n, 0.0);
  std::size_t rows = 0;  // recorded so far
  double t_recorded = o.t_start;
  Context ctx;
  // With an ODE solver (or no states), KINSOL solves a DAE's algebraic equations wherever the
  // right-hand side or the outputs are evaluated.
  const bool use_ida = o.solver == Solver::kIda && n > 0;
  Memory<KINFree> kinsol;
  std::optional<Vector> z_vector, z_scale, f_scale;
  Matrix kinsol_matrix;
  LinearSolver kinsol_solver;
  if (nz > 0 && !use_ida) {
    kinsol.reset(KINCreate(ctx.ctx), "KINCreate");
    z_vector.emplace(static_cast<sunindextype>(nz), ctx.ctx);
    z_scale.emplace(static_cast<sunindextype>(nz), ctx.ctx);
    f_scale.emplace(static_cast<sunindextype>(nz), ctx.ctx);
    N_VConst(1.0, f_scale->v);
    std::copy(p.z.begin(), p.z.end(), z_vector->data());
    check(KINInit(kinsol.mem, algebraic_system, z_vector->v), "KINInit", KINGetReturnFlagName);
    check(KINSetUserData(kinsol.mem, &p), "KINSetUserData", KINGetReturnFlagName);
    check(KINSetErrHandlerFn(kinsol.mem, error_handler, &p), "KINSetErrHandlerFn",
          KINGetReturnFlagName);
    kinsol_matrix.h =
        SUNDenseMatrix(static_cast<sunindextype>(nz), static_cast<sunindextype>(nz), ctx.ctx);
    kinsol_solver.h = SUNLinSol_Dense(z_vector->v, kinsol_matrix.h, ctx.ctx);
    if (kinsol_matrix.h == nullptr || kinsol_solver.h == nullptr) {
      throw Error("SUNDIALS dense linear solver setup failed");
    }
    check(KINSetLinearSolver(kinsol.mem, kinsol_solver.h, kinsol_matrix.h), "KINSetLinearSolver",
          KINGetReturnFlagName);
    // Full Newton (a fresh difference-quotient Jacobian every iteration): the systems are small
    // and the solve runs from a close guess, so two or three iterations are the norm.
    check(KINSetMaxSetupCalls(kinsol.mem, 1), "KINSetMaxSetupCalls", KINGetReturnFlagName);
    check(KINSetNumMaxIters(kinsol.mem, 100), "KINSetNumMaxIters", KINGetReturnFlagName);
    check(KINSetFuncNormTol(kinsol.mem, 1e-10), "KINSetFuncNormTol", KINGetReturnFlagName);
    check(KINSetScaledStepTol(kinsol.mem, 1e-13), "KINSetScaledStepTol", KINGetReturnFlagName);
    p.kinsol = kinsol.mem;
    p.z_vector = z_vector->v;
    p.z_scale = z_scale->v;
    p.f_scale = f_scale->v;
  }
  auto fail = [&](const char* package, const char* function, double t, const std::string& why) {
    r.ok = false;
    r.t_reached = t;
    r.message = std::string(package) + " failed at t = " + format_number(t) + " s in " + function +
                ": " + why;
    if (p.rhs_failed) {
      r.evaluation_failure = diagnose(system, p.failed_t, p.failed_x, p.failed_u);
      if (r.evaluation_failure) r.message += "; " + r.evaluation_failure->to_string();
    }
    if (!p.algebraic_error.empty() && std::string_view(package) != "KINSOL") {
      r.message += "; KINSOL: " + p.algebraic_error;
    }
  };
  // A failed algebraic solve where the outputs are recorded: the solution is known up to the
  // last recorded time.
  auto fail_algebraic = [&](double t) {
    fail("KINSOL", "KINSol", t, p.algebraic_error);
    r.t_reached = rows == 0 ? o.t_start : t_recorded;
  };
  // Records the row at time t from x (and z); false if a DAE's algebraic solve fails there.
  // The outputs come from the selected part of the program (nothing for states alone), with the
  // inputs only when they read them; a DAE solves for z and runs the whole program.
  auto record = [&](double t) {
    if (nz > 0) {
      p.eval_inputs(t);
      if (p.kinsol != nullptr && !p.solve_algebraic(t, x.data())) return false;
      compiled.rhs(t, x, p.z, p.u, p.du, xdot, p.residual, p.workspace);
      compiled.outputs(y, p.workspace);
      for (std::size_t k = 0; k < selected_outputs.size(); ++k)
        y_selected[k] = y[selected_outputs[k]];
    } else if (output_plan) {
      if (output_plan->reads_inputs()) p.eval_inputs(t, output_plan->reads_input_rates());
      compiled.outputs(*output_plan, t, x, p.u, p.du, y_selected, p.workspace);
    }
    std::size_t next_output = 0;
    for (std::size_t c = 0; c < selected.size(); ++c) {
      const std::size_t k = selected[c];
      row[c] = k < n_out       ? y_selected[next_output++]
               : k < n_out + n ? x[k - n_out]
                            : p.z[z_columns[k - n_out - n]];
    }
    if (o.check_tolerances) {
      for (std::size_t i = 0; i < n; ++i) peaks[i] = std::max(peaks[i], std::abs(x[i]));
    }
    ++rows;
    t_recorded = t;
    if (o.sink) {
      o.sink(t, row);
    } else {
      r.time.push_back(t);
      for (std::size_t c = 0; c < row.size(); ++c) r.columns[c].push_back(row[c]);
    }
    return true;
  };
  auto finish_statistics = [&] {
    r.statistics.algebraic_solves = p.algebraic_solves;
    r.statistics.algebraic_iterations = p.algebraic_iterations;
  };
  // Output times t_start + k dt (k up to `steps`), computed by multiplication so that they do not
  // drift.
  r.t_reached = o.t_start;
  if (!use_ida && !record(o.t_start)) {
    fail_algebraic(o.t_start);
    return r;
  }
  if (n == 0) {  // nothing to integrate: outputs of the inputs alone
    for (long k = 1; k <= steps; ++k) {
      const double t = o.t_start + static_cast<double>(k) * o.dt;
      if (!record(t)) {
        fail_algebraic(t);
        break;
      }
      r.t_reached = t;
    }
    finish_statistics();
    return r;
  }

  Vector state(static_cast<sunindextype>(n), ctx.ctx);
  std::copy(x.begin(), x.end(), state.data());
  // Steps output time by output time with `evolve`; a failure ends the run with its time and
  // reason, keeping every output time already reached. `sync` copies the solver's state to x
  // (and z).
  auto advance = [&](const char* package, const char* function, FlagName names, const auto& evolve,
                     const auto& sync) {
    for (long k = 1; k <= steps; ++k) {
      const double tout = o.t_start + static_cast<double>(k) * o.dt;
      sunrealtype treturn = o.t_start;
      const int flag = evolve(tout, &treturn);
      if (flag < 0) {
        fail(package, function, treturn,
             flag_text(flag, names) + (p.last_error.empty() ? "" : " (" + p.last_error + ")"));
        return;
      }
      sync();
      if (!record(tout)) {
        fail_algebraic(tout);
        return;
      }
      r.t_reached = tout;
      if (o.progress) o.progress(tout);
      if (o.stop && k < steps && o.stop()) {
        r.ok = false;
        r.message = "stopped at t = " + format_number(tout) + " s";
        return;
      }
    }
  };
  auto sync_state = [&] { std::copy(state.data(), state.data() + n, x.begin()); };
  if (use_ida) {
    // y = (x, z), ẏ = (ẋ, ż); the algebraic components are marked 0 in the id vector.
    const auto ny = static_cast<sunindextype>(n + nz);
    Vector yy(ny, ctx.ctx), yp(ny, ctx.ctx), id(ny, ctx.ctx);
    std::copy(x.begin(), x.end(), yy.data());
    std::copy(p.z.begin(), p.z.end(), yy.data() + n);
    p.eval_inputs(o.t_start);
    if (nz > 0) {
      compiled.rhs(o.t_start, x, p.z, p.u, p.du, p.xdot, p.residual, p.workspace);
    } else {
      compiled.rhs(o.t_start, x, p.u, p.du, p.xdot, p.workspace);
    }
    for (std::size_t i = 0; i < n + nz; ++i) {
      yp.data()[i] = i < n ? p.xdot[i] : 0.0;
      id.data()[i] = i < n ? 1.0 : 0.0;
    }
    Memory<IDAFree> ida(IDACreate(ctx.ctx), "IDACreate");
    check(IDAInit(ida.mem, ida_residual, o.t_start, yy.v, yp.v), "IDAInit", IDAGetReturnFlagName);
    check(IDASetUserData(ida.mem, &p), "IDASetUserData", IDAGetReturnFlagName);
    check(IDASetErrHandlerFn(ida.mem, error_handler, &p), "IDASetErrHandlerFn",
          IDAGetReturnFlagName);
    if (abstol.empty()) {
      check(IDASStolerances(ida.mem, o.rtol, o.atol), "IDASStolerances", IDAGetReturnFlagName);
    } else {
      Vector tolerances(ny, ctx.ctx);  // IDA keeps a copy
      std::copy(abstol.begin(), abstol.end(), tolerances.data());
      std::fill(tolerances.data() + n, tolerances.data() + n + nz, o.atol);
      check(IDASVtolerances(ida.mem, o.rtol, tolerances.v), "IDASVtolerances",
            IDAGetReturnFlagName);
    }
    check(IDASetMaxNumSteps(ida.mem, o.max_steps), "IDASetMaxNumSteps", IDAGetReturnFlagName);
    check(IDASetStopTime(ida.mem, o.t_end), "IDASetStopTime", IDAGetReturnFlagName);
    check(IDASetId(ida.mem, id.v), "IDASetId", IDAGetReturnFlagName);
    if (o.max_step > 0.0)
      check(IDASetMaxStep(ida.mem, o.max_step), "IDASetMaxStep", IDAGetReturnFlagName);
    if (o.initial_step > 0.0)
      check(IDASetInitStep(ida.mem, o.initial_step), "IDASetInitStep", IDAGetReturnFlagName);
    // The iteration matrix: from A (linear) or the compiled Jacobian (nonlinear, DAEs too),
    // sparse KLU when large and sparse, dense otherwise; IDA's difference quotients when asked
    // for or when neither exists.
    Matrix jac;
    LinearSolver ls;
    const auto dimension = static_cast<std::size_t>(ny);
    const bool linear = nz == 0 && system.is_linear();
    const bool tape = !linear && !o.difference_quotients && compiled.has_sparse_jacobian();
    const bool sparse =
        (linear &&
         worth_klu(dimension, static_cast<std::size_t>(system.linear().A_sparse.nonZeros()))) ||
        (tape && worth_klu(dimension, compiled.jacobian_columns().size()));
    if (sparse) {
      if (linear) {
        linear_pattern(system.linear().A_sparse, p.sparse);
      } else {
        tape_pattern(compiled, p.sparse);
      }
      jac.h = SUNSparseMatrix(ny, ny, static_cast<sunindextype>(p.sparse.columns.size()), CSR_MAT,
                              ctx.ctx);
      ls.h = SUNLinSol_KLU(yy.v, jac.h, ctx.ctx);
      if (jac.h == nullptr || ls.h == nullptr) throw Error("SUNDIALS KLU setup failed");
      check(IDASetLinearSolver(ida.mem, ls.h, jac.h), "IDASetLinearSolver", IDAGetReturnFlagName);
      check(IDASetJacFn(ida.mem, ida_sparse_jacobian), "IDASetJacFn", IDAGetReturnFlagName);
      r.statistics.jacobian = JacobianMethod::kSparse;
    } else {
      jac.h = SUNDenseMatrix(ny, ny, ctx.ctx);
      ls.h = SUNLinSol_Dense(yy.v, jac.h, ctx.ctx);
      if (jac.h == nullptr || ls.h == nullptr)
        throw Error("SUNDIALS dense linear solver setup failed");
      check(IDASetLinearSolver(ida.mem, ls.h, jac.h), "IDASetLinearSolver", IDAGetReturnFlagName);
      r.statistics.jacobian = JacobianMethod::kDense;
      if (linear && system.linear().A.size() > 0) {
        p.dense_a = &system.linear().A;
        check(IDASetJacFn(ida.mem, ida_dense_jacobian), "IDASetJacFn", IDAGetReturnFlagName);
      } else if (!linear && !o.difference_quotients && nz == 0 && compiled.has_jacobian()) {
        check(IDASetJacFn(ida.mem, ida_nonlinear_jacobian), "IDASetJacFn", IDAGetReturnFlagName);
      } else if (tape) {
        tape_pattern(compiled, p.sparse);
        check(IDASetJacFn(ida.mem, ida_dae_dense_jacobian), "IDASetJacFn", IDAGetReturnFlagName);
      } else {
        r.statistics.jacobian = JacobianMethod::kDenseDifferenceQuotients;
      }
    }
    auto sync_ida = [&] {
      std::copy(yy.data(), yy.data() + n, x.begin());
      std::copy(yy.data() + n, yy.data() + n + nz, p.z.begin());
    };
    if (nz > 0) {
      // Consistent initial values: the algebraic variables and ẋ from the given states.
      const int flag = IDACalcIC(ida.mem, IDA_YA_YDP_INIT, o.t_start + o.dt);
      if (flag < 0) {
        fail("IDA", "IDACalcIC", o.t_start,
             flag_text(flag, IDAGetReturnFlagName) +
                 (p.last_error.empty() ? "" : " (" + p.last_error + ")"));
        return r;
      }
      check(IDAGetConsistentIC(ida.mem, yy.v, yp.v), "IDAGetConsistentIC", IDAGetReturnFlagName);
      sync_ida();
      // IDACalcIC leaves ż at its guess, 0. Where g moves with time (an input, t) or with the
      // states, that guess makes the first step's error estimate O(h) in z, and IDA cuts h to
      // nothing under tight tolerances: ż from the time derivative of g = 0 instead.
      if (consistent_algebraic_rates(compiled, p, o.t_start, x, yp.data(), yp.data() + n)) {
        check(IDAReInit(ida.mem, o.t_start, yy.v, yp.v), "IDAReInit", IDAGetReturnFlagName);
      }
    }
    record(o.t_start);
    advance(
        "IDA", "IDASolve", IDAGetReturnFlagName,
        [&](double tout, sunrealtype* treturn) {
          return IDASolve(ida.mem, tout, treturn, yy.v, yp.v, IDA_NORMAL);
        },
        sync_ida);
    long value = 0;
    IDAGetNumSteps(ida.mem, &value);
    r.statistics.steps = value;
    IDAGetNumResEvals(ida.mem, &value);
    r.statistics.rhs_evaluations = value;
    IDAGetNumJacEvals(ida.mem, &value);
    r.statistics.jacobian_evaluations = value;
    IDAGetNumErrTestFails(ida.mem, &value);
    r.statistics.error_test_failures = value;
    IDAGetNumNonlinSolvConvFails(ida.mem, &value);
    r.statistics.nonlinear_failures = value;
    finish_statistics();
    return r;
  }
  if (o.solver == Solver::kArkodeErk || o.solver == Solver::kRk4) {
    // Adaptive explicit RK through ERKStep (Dormand–Prince 5(4), FSAL). The classical RK4 goes
    // through ARKStep with an explicit table only: SUNDIALS 6.4's ERKStep reuses the last stage of
    // this non-FSAL table as the next first stage (3 evaluations a step) and the method drops to
    // third order (measured: error ratio 7.5 per halving of h); ARKStep gives the fourth order.
    const bool rk4 = o.solver == Solver::kRk4;
    ExplicitIntegrator erk(rk4 ? ARKStepCreate(rhs, nullptr, o.t_start, state.v, ctx.ctx)
                               : ERKStepCreate(rhs, o.t_start, state.v, ctx.ctx),
                           rk4);
    ButcherTable table;
    if (rk4) {
      sunrealtype c[4] = {0.0, 0.5, 0.5, 1.0};
      sunrealtype a[16] = {0, 0, 0, 0, 0.5, 0, 0, 0, 0, 0.5, 0, 0, 0, 0, 1.0, 0};
      sunrealtype b[4] = {1.0 / 6, 1.0 / 3, 1.0 / 3, 1.0 / 6};
      table.h = ARKodeButcherTable_Create(4, 4, 0, c, a, b, nullptr);
      if (table.h == nullptr) throw Error("ARKodeButcherTable_Create failed");
      check(ARKStepSetUserData(erk.mem, &p), "ARKStepSetUserData", ARKStepGetReturnFlagName);
      check(ARKStepSetErrHandlerFn(erk.mem, error_handler, &p), "ARKStepSetErrHandlerFn",
            ARKStepGetReturnFlagName);
      check(ARKStepSetMaxNumSteps(erk.mem, o.max_steps), "ARKStepSetMaxNumSteps",
            ARKStepGetReturnFlagName);
      check(ARKStepSetTables(erk.mem, 4, 0, nullptr, table.h), "ARKStepSetTables",
            ARKStepGetReturnFlagName);
      // A fixed step: the output step, or max_step when that is smaller.
      check(ARKStepSetFixedStep(erk.mem, o.max_step > 0.0 ? std::min(o.max_step, o.dt) : o.dt),
            "ARKStepSetFixedStep", ARKStepGetReturnFlagName);
    } else {
      check(ERKStepSetUserData(erk.mem, &p), "ERKStepSetUserData", ERKStepGetReturnFlagName);
      check(ERKStepSetErrHandlerFn(erk.mem, error_handler, &p), "ERKStepSetErrHandlerFn",
            ERKStepGetReturnFlagName);
      check(ERKStepSetMaxNumSteps(erk.mem, o.max_steps), "ERKStepSetMaxNumSteps",
            ERKStepGetReturnFlagName);
      check(ERKStepSetStopTime(erk.mem, o.t_end), "ERKStepSetStopTime", ERKStepGetReturnFlagName);
      if (abstol.empty()) {
        check(ERKStepSStolerances(erk.mem, o.rtol, o.atol), "ERKStepSStolerances",
              ERKStepGetReturnFlagName);
      } else {
        Vector tolerances(static_cast<sunindextype>(n), ctx.ctx);  // ERKStep keeps a copy
        std::copy(abstol.begin(), abstol.end(), tolerances.data());
        check(ERKStepSVtolerances(erk.mem, o.rtol, tolerances.v), "ERKStepSVtolerances",
              ERKStepGetReturnFlagName);
      }
      if (o.max_step > 0.0)
        check(ERKStepSetMaxStep(erk.mem, o.max_step), "ERKStepSetMaxStep",
              ERKStepGetReturnFlagName);
      if (o.initial_step > 0.0)
        check(ERKStepSetInitStep(erk.mem, o.initial_step), "ERKStepSetInitStep",
              ERKStepGetReturnFlagName);
    }
    if (rk4) {
      advance(
          "ARKODE", "ARKStepEvolve", ARKStepGetReturnFlagName,
          [&](double tout, sunrealtype* treturn) {
            // Fixed steps land on the output times: no interpolation between them.
            check(ARKStepSetStopTime(erk.mem, tout), "ARKStepSetStopTime",
                  ARKStepGetReturnFlagName);
            return ARKStepEvolve(erk.mem, tout, state.v, treturn, ARK_NORMAL);
          },
          sync_state);
    } else {
      advance(
          "ARKODE", "ERKStepEvolve", ERKStepGetReturnFlagName,
          [&](double tout, sunrealtype* treturn) {
            return ERKStepEvolve(erk.mem, tout, state.v, treturn, ARK_NORMAL);
          },
          sync_state);
    }
    long value = 0, implicit_evaluations = 0;
    if (rk4) {
      ARKStepGetNumSteps(erk.mem, &value);
      r.statistics.steps = value;
      ARKStepGetNumRhsEvals(erk.mem, &value, &implicit_evaluations);
      r.statistics.rhs_evaluations = value;
    } else {
      ERKStepGetNumSteps(erk.mem, &value);
      r.statistics.steps = value;
      ERKStepGetNumRhsEvals(erk.mem, &value);
      r.statistics.rhs_evaluations = value;
      ERKStepGetNumErrTestFails(erk.mem, &value);
      r.statistics.error_test_failures = value;
    }
    finish_statistics();
    return r;
  }
  Memory<CVodeFree> cvode(CVodeCreate(o.solver == Solver::kCvodeBdf ? CV_BDF : CV_ADAMS, ctx.ctx),
                          "CVodeCreate");
  check(CVodeInit(cvode.mem, rhs, o.t_start, state.v), "CVodeInit");
  check(CVodeSetUserData(cvode.mem, &p), "CVodeSetUserData");
  check(CVodeSetErrHandlerFn(cvode.mem, error_handler, &p), "CVodeSetErrHandlerFn");
  if (abstol.empty()) {
    check(CVodeSStolerances(cvode.mem, o.rtol, o.atol), "CVodeSStolerances");
  } else {
    Vector tolerances(static_cast<sunindextype>(n), ctx.ctx);  // CVODE keeps a copy
    std::copy(abstol.begin(), abstol.end(), tolerances.data());
    check(CVodeSVtolerances(cvode.mem, o.rtol, tolerances.v), "CVodeSVtolerances");
  }
  check(CVodeSetMaxNumSteps(cvode.mem, o.max_steps), "CVodeSetMaxNumSteps");
  check(CVodeSetStopTime(cvode.mem, o.t_end), "CVodeSetStopTime");
  if (o.max_step > 0.0) check(CVodeSetMaxStep(cvode.mem, o.max_step), "CVodeSetMaxStep");
  if (o.initial_step > 0.0) check(CVodeSetInitStep(cvode.mem, o.initial_step), "CVodeSetInitStep");
  Matrix jac;
  LinearSolver ls;
  NonlinearSolver nls;
  if (o.solver == Solver::kCvodeBdf) {
    // Newton iteration needs a Jacobian: the analytic A of linear models, the compiled ∂f/∂x of
    // nonlinear explicit ODEs (the symbolic derivatives of the explicit equations for small
    // models, the sparse one chained through the program otherwise), each sparse with KLU when
    // large and sparse, dense otherwise; CVODE's difference quotients for DAEs (the algebraic
    // solve sits inside f) and when asked for.
    const bool linear = system.is_linear();
    const bool tape =
        !linear && nz == 0 && !o.difference_quotients && compiled.has_sparse_jacobian();
    const bool sparse =
        (linear && worth_klu(n, static_cast<std::size_t>(system.linear().A_sparse.nonZeros()))) ||
        (tape && worth_klu(n, compiled.jacobian_columns().size()));
    if (sparse) {
      if (linear) {
        linear_pattern(system.linear().A_sparse, p.sparse);
      } else {
        tape_pattern(compiled, p.sparse);
      }
      jac.h = SUNSparseMatrix(static_cast<sunindextype>(n), static_cast<sunindextype>(n),
                              static_cast<sunindextype>(p.sparse.columns.size()), CSR_MAT, ctx.ctx);
      ls.h = SUNLinSol_KLU(state.v, jac.h, ctx.ctx);
      if (jac.h == nullptr || ls.h == nullptr) throw Error("SUNDIALS KLU setup failed");
      check(CVodeSetLinearSolver(cvode.mem, ls.h, jac.h), "CVodeSetLinearSolver");
      check(CVodeSetJacFn(cvode.mem, sparse_jacobian), "CVodeSetJacFn");
      r.statistics.jacobian = JacobianMethod::kSparse;
    } else {
      jac.h = SUNDenseMatrix(static_cast<sunindextype>(n), static_cast<sunindextype>(n), ctx.ctx);
      ls.h = SUNLinSol_Dense(state.v, jac.h, ctx.ctx);
      if (jac.h == nullptr || ls.h == nullptr)
        throw Error("SUNDIALS dense linear solver setup failed");
      check(CVodeSetLinearSolver(cvode.mem, ls.h, jac.h), "CVodeSetLinearSolver");
      r.statistics.jacobian = JacobianMethod::kDense;
      if (linear && system.linear().A.size() > 0) {
        p.dense_a = &system.linear().A;
        check(CVodeSetJacFn(cvode.mem, dense_jacobian), "CVodeSetJacFn");
      } else if (!linear && nz == 0 && compiled.has_jacobian() && !o.difference_quotients) {
        check(CVodeSetJacFn(cvode.mem, nonlinear_jacobian), "CVodeSetJacFn");
      } else {
        r.statistics.jacobian = JacobianMethod::kDenseDifferenceQuotients;
      }
    }
  } else {
    nls.h = SUNNonlinSol_FixedPoint(state.v, 0, ctx.ctx);
    if (nls.h == nullptr) throw Error("SUNNonlinSol_FixedPoint failed");
    check(CVodeSetNonlinearSolver(cvode.mem, nls.h), "CVodeSetNonlinearSolver");
  }

  advance(
      "CVODE", "CVode", CVodeGetReturnFlagName,
      [&](double tout, sunrealtype* treturn) {
        return CVode(cvode.mem, tout, state.v, treturn, CV_NORMAL);
      },
      sync_state);
  long value = 0;
  CVodeGetNumSteps(cvode.mem, &value);
  r.statistics.steps = value;
  CVodeGetNumRhsEvals(cvode.mem, &value);
  r.statistics.rhs_evaluations = value;
  CVodeGetNumErrTestFails(cvode.mem, &value);
  r.statistics.error_test_failures = value;
  CVodeGetNumNonlinSolvConvFails(cvode.mem, &value);
  r.statistics.nonlinear_failures = value;
  if (o.solver == Solver::kCvodeBdf) {
    CVodeGetNumJacEvals(cvode.mem, &value);
    r.statistics.jacobian_evaluations = value;
  }
  finish_statistics();
  return r;
}

// A tolerance is "far above" a state's scale when it exceeds this fraction of it: the error test
// then lets the state be wrong by more than 1 % of its size, whatever rtol says.
constexpr double kScaleFraction = 1e-2;

std::string short_number(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", x);
  return buf;
}

// The tolerance to suggest for a state of size `size`: rtol × size, down to a power of ten.
double suggested_atol(double size, double rtol) {
  return std::pow(10.0, std::floor(std::log10(size * rtol) + 1e-9));
}

double state_tolerance(const SimulationOptions& o, const std::string& name) {
  const auto it = o.state_atol.find(name);
  return it == o.state_atol.end() ? o.atol : it->second;
}

}  // namespace

std::vector<double> state_scales(const EquationSystem& system, const InputFunction& inputs,
                                 const SimulationOptions& o) {
  const std::size_t n = system.states().size();
  const std::size_t m = system.inputs().size();
  if (n == 0 || n > kStateScaleLimit || !system.is_linear() || system.is_dae()) return {};
  const LinearModel& lin = system.linear();
  if (static_cast<std::size_t>(lin.A.rows()) != n) return {};
  const auto rows = static_cast<Eigen::Index>(n);
  // The inputs' sizes: their largest magnitudes at 1001 times of the run, the ends and a
  // golden-ratio sequence between (no aliasing with periodic inputs).
  Eigen::VectorXd size = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(m));
  std::vector<double> u(m, 0.0);
  const double span = o.t_end - o.t_start;
  constexpr int kSamples = 1000;
  const double golden = (std::sqrt(5.0) - 1.0) / 2.0;
  for (int k = 0; k <= kSamples && m > 0; ++k) {
    const double fraction = k == kSamples ? 1.0 : std::fmod(k * golden, 1.0);
    inputs(o.t_start + fraction * span, u);
    for (std::size_t j = 0; j < m; ++j) {
      const double v = std::isnan(u[j]) ? INFINITY : std::abs(u[j]);
      size(static_cast<Eigen::Index>(j)) = std::max(size(static_cast<Eigen::Index>(j)), v);
    }
  }
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(rows);
  if (o.x0.size() == n) {
    for (std::size_t i = 0; i < n; ++i) x0(static_cast<Eigen::Index>(i)) = std::abs(o.x0[i]);
  }
  std::vector<double> scale(x0.data(), x0.data() + n);
  if (size.isZero() && x0.isZero()) return scale;  // at rest, and left at rest
  std::vector<Eigen::Index> excited;               // the states with an initial value
  for (Eigen::Index k = 0; k < rows; ++k) {
    if (x0(k) != 0.0) excited.push_back(k);
  }
  const Eigen::MatrixXcd a = lin.A.cast<std::complex<double>>();
  const Eigen::MatrixXcd b = Eigen::MatrixXd(lin.B_sparse).cast<std::complex<double>>();
  const Eigen::MatrixXcd f = Eigen::MatrixXd(lin.F_sparse).cast<std::complex<double>>();
  const auto columns = static_cast<Eigen::Index>(m + excited.size());
  const double w_low = 1.0 / span;
  const double w_high = std::max(w_low, lin.A.cwiseAbs().colwise().sum().maxCoeff());
  const int points =
      1 + static_cast<int>(std::min(120.0, std::ceil(2.0 * std::log10(w_high / w_low))));
  const std::complex<double> direction = std::polar(1.0, std::numbers::pi / 4.0);
  for (int p = 0; p < points; ++p) {
    const std::complex<double> s = w_low * std::pow(10.0, p / 2.0) * direction;
    Eigen::MatrixXcd shifted = -a;
    shifted.diagonal().array() += s;
    Eigen::MatrixXcd rhs = Eigen::MatrixXcd::Zero(rows, columns);
    if (m > 0) rhs.leftCols(static_cast<Eigen::Index>(m)) = b + s * f;
    for (std::size_t c = 0; c < excited.size(); ++c)
      rhs(excited[c], static_cast<Eigen::Index>(m + c)) = s;
    const Eigen::MatrixXcd x = Eigen::PartialPivLU<Eigen::MatrixXcd>(shifted).solve(rhs);
    for (Eigen::Index i = 0; i < rows; ++i) {
      double value = 0.0;
      for (Eigen::Index j = 0; j < static_cast<Eigen::Index>(m); ++j) {
        if (size(j) != 0.0) value += std::abs(x(i, j)) * size(j);
      }
      for (std::size_t c = 0; c < excited.size(); ++c)
        value += std::abs(x(i, static_cast<Eigen::Index>(m + c))) * x0(excited[c]);
      // A pole on s (an unstable model): no estimate, and so no warning.
      if (!std::isfinite(value)) value = INFINITY;
      scale[static_cast<std::size_t>(i)] = std::max(scale[static_cast<std::size_t>(i)], value);
    }
  }
  return scale;
}

SimulationResult simulate(const EquationSystem& system, const InputFunction& inputs,
                          const SimulationOptions& o) {
  (void)output_rows(o);  // a grid that cannot be run is refused before the checks below
  const std::size_t n = system.states().size();
  std::vector<StateWarning> warnings;
  std::vector<bool> warned(n, false);
  // A warning about state i of size `size`, with the tolerance that would fix it.
  auto warn = [&](std::size_t i, double size, bool after_run, const std::string& what) {
    const std::string& name = system.states()[i].name;
    const double suggested = suggested_atol(size, o.rtol);
    warned[i] = true;
    warnings.push_back({i,
                        size,
                        suggested,
                        after_run,
                        {Severity::kWarning,
                         "state '" + name + "' " + what + "; give it an absolute tolerance of " +
                             short_number(suggested) +
                             " or less (rtol times its size): state_atol, or bgsim simulate "
                             "--state-atol " +
                             name + "=" + short_number(suggested),
                         {},
                         {}}});
  };
  if (o.check_tolerances) {
    const std::vector<double> scales = state_scales(system, inputs, o);
    for (std::size_t i = 0; i < scales.size(); ++i) {
      const double atol = state_tolerance(o, system.states()[i].name);
      if (!(scales[i] > 0.0) || !std::isfinite(scales[i]) || atol <= kScaleFraction * scales[i])
        continue;
      warn(i, scales[i], false,
           "is about " + short_number(scales[i]) +
               " in size (its response to the inputs' sizes and the initial state), " +
               (atol >= scales[i]
                    ? "below its absolute tolerance " + short_number(atol) +
                          ", so the solver's error test does not control it"
                    : "and its absolute tolerance " + short_number(atol) + " is " +
                          short_number(100.0 * atol / scales[i]) +
                          " % of that, so the solver's error test lets it be off by as much"));
    }
  }
  std::vector<double> peaks;
  SimulationResult r = integrate(system, inputs, o, peaks);
  if (o.check_tolerances) {
    // After the run: a state that moved but stayed below its tolerance throughout.
    for (std::size_t i = 0; i < n && i < peaks.size(); ++i) {
      if (warned[i]) continue;
      const double peak = peaks[i];
      const double atol = state_tolerance(o, system.states()[i].name);
      // Below a millionth of its tolerance a state is taken to rest at zero, its values the
      // rounding of forces in balance (a body held at an equilibrium), not a motion lost.
      if (!(peak > 1e-6 * atol) || !(peak < atol)) continue;
      warn(i, peak, true,
           "stayed below its absolute tolerance " + short_number(atol) +
               " for the whole run (largest |value| " + short_number(peak) +
               "), so the solver's error test did not control it");
    }
  }
  r.warnings = std::move(warnings);
  return r;
}

std::string EvaluationFailure::to_string() const {
  std::string out = variable + " = " + equation + " is " + format_number(value) + " at t = " +
                    format_number(t) + " s";
  for (std::size_t k = 0; k < arguments.size(); ++k) {
    out += (k == 0 ? ", with " : ", ") + arguments[k].first + " = " + format_number(arguments[k].second);
  }
  return out;
}

}  // namespace bondgraph
