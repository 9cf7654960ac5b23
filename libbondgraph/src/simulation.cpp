#include "bondgraph/simulation.hpp"

#include <cmath>
#include <cstdlib>
#include <memory>
#include <utility>

#include <arkode/arkode_arkstep.h>
#include <arkode/arkode_butcher.h>
#include <arkode/arkode_erkstep.h>
#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunlinsol/sunlinsol_klu.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunmatrix/sunmatrix_sparse.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include "bondgraph/compiled.hpp"

namespace bondgraph {

const char* to_string(Solver s) {
  switch (s) {
    case Solver::kCvodeBdf: return "cvode-bdf";
    case Solver::kCvodeAdams: return "cvode-adams";
    case Solver::kArkodeErk: return "arkode-erk";
    case Solver::kRk4: return "rk4";
  }
  return "cvode-bdf";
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
struct Integrator {
  void* mem = nullptr;
  explicit Integrator(void* m) : mem(m) {
    if (mem == nullptr) throw Error("CVodeCreate failed");
  }
  ~Integrator() { CVodeFree(&mem); }
  Integrator(const Integrator&) = delete;
  Integrator& operator=(const Integrator&) = delete;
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
  const Eigen::SparseMatrix<double, Eigen::RowMajor>* sparse_a = nullptr;
  std::string last_error;

  void eval_inputs(double t) {
    (*inputs)(t, u);
    if (!needs_rates) return;
    // Input rates by a central difference of the input functions: exact for the linear and
    // polynomial signals of the language to rounding, and only used by derivative causality.
    const double h = 1e-6 * std::max(1.0, std::abs(t));
    up.resize(u.size());
    um.resize(u.size());
    (*inputs)(t + h, up);
    (*inputs)(t - h, um);
    for (std::size_t j = 0; j < u.size(); ++j) du[j] = (up[j] - um[j]) / (2 * h);
  }
};

int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* data) {
  auto* p = static_cast<Problem*>(data);
  const auto n = static_cast<std::size_t>(N_VGetLength(y));
  p->eval_inputs(t);
  p->compiled->rhs(t, {N_VGetArrayPointer(y), n}, p->u, p->du, {N_VGetArrayPointer(ydot), n},
                   p->workspace);
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(N_VGetArrayPointer(ydot)[i]))
      return 1;  // recoverable: the step is retried smaller
  }
  return 0;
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

int sparse_jacobian(sunrealtype, N_Vector, N_Vector, SUNMatrix jac, void* data, N_Vector, N_Vector,
                    N_Vector) {
  const auto* p = static_cast<Problem*>(data);
  const auto& a = *p->sparse_a;  // row-major: CSR, as the SUNDIALS matrix
  sunindextype* row_ptr = SUNSparseMatrix_IndexPointers(jac);
  sunindextype* cols = SUNSparseMatrix_IndexValues(jac);
  sunrealtype* values = SUNSparseMatrix_Data(jac);
  for (Eigen::Index i = 0; i <= a.rows(); ++i) row_ptr[i] = a.outerIndexPtr()[i];
  for (Eigen::Index k = 0; k < a.nonZeros(); ++k) {
    cols[k] = a.innerIndexPtr()[k];
    values[k] = a.valuePtr()[k];
  }
  return 0;
}

void error_handler(int, const char* module, const char* function, char* msg, void* data) {
  auto* p = static_cast<Problem*>(data);
  p->last_error = std::string(module) + "/" + function + ": " + msg;
}

}  // namespace

SimulationResult simulate(const EquationSystem& system, const InputFunction& inputs,
                          const SimulationOptions& o) {
  const std::size_t n = system.states().size();
  const std::size_t m = system.inputs().size();
  if (!(o.dt > 0.0) || !(o.t_end > o.t_start) || !(o.rtol > 0.0) || !(o.atol > 0.0)) {
    throw Error("simulate: need dt > 0, t_end > t_start, rtol > 0 and atol > 0");
  }
  if (!o.x0.empty() && o.x0.size() != n) {
    throw Error("simulate: " + std::to_string(o.x0.size()) + " initial values for " +
                std::to_string(n) + " states");
  }
  const CompiledSystem compiled(system);
  Problem p;
  p.system = &system;
  p.compiled = &compiled;
  p.workspace = compiled.workspace();
  p.inputs = &inputs;
  p.u.assign(m, 0.0);
  p.du.assign(m, 0.0);
  p.needs_rates = system.is_linear() && system.linear().has_input_derivatives();

  SimulationResult r;
  for (const OutputRequest& out : system.outputs()) r.names.push_back(out.name);
  for (const StateVariable& st : system.states()) r.names.push_back(st.name);
  r.columns.assign(r.names.size(), {});
  std::vector<double> x = o.x0.empty() ? std::vector<double>(n, 0.0) : o.x0;
  std::vector<double> y(system.outputs().size()), xdot(n);
  auto record = [&](double t) {
    p.eval_inputs(t);
    compiled.rhs(t, x, p.u, p.du, xdot, p.workspace);
    compiled.outputs(y, p.workspace);
    r.time.push_back(t);
    for (std::size_t k = 0; k < y.size(); ++k) r.columns[k].push_back(y[k]);
    for (std::size_t i = 0; i < n; ++i) r.columns[y.size() + i].push_back(x[i]);
  };
  // Output times t_start + k dt, computed by multiplication so that they do not drift.
  const auto steps = static_cast<long>(std::floor((o.t_end - o.t_start) / o.dt + 1e-9));
  record(o.t_start);
  r.t_reached = o.t_start;
  if (n == 0) {  // nothing to integrate: outputs of the inputs alone
    for (long k = 1; k <= steps; ++k) record(o.t_start + static_cast<double>(k) * o.dt);
    r.t_reached = r.time.back();
    return r;
  }

  Context ctx;
  Vector state(static_cast<sunindextype>(n), ctx.ctx);
  std::copy(x.begin(), x.end(), state.data());
  // Steps output time by output time with `evolve`; a failure ends the run with its time and
  // reason, keeping every output time already reached.
  auto advance = [&](const char* package, const char* function, FlagName names,
                     const auto& evolve) {
    for (long k = 1; k <= steps; ++k) {
      const double tout = o.t_start + static_cast<double>(k) * o.dt;
      sunrealtype treturn = o.t_start;
      const int flag = evolve(tout, &treturn);
      if (flag < 0) {
        r.ok = false;
        r.t_reached = treturn;
        r.message = std::string(package) + " failed at t = " + format_number(treturn) + " s in " +
                    function + ": " + flag_text(flag, names) +
                    (p.last_error.empty() ? "" : " (" + p.last_error + ")");
        return;
      }
      std::copy(state.data(), state.data() + n, x.begin());
      record(tout);
      r.t_reached = tout;
      if (o.progress) o.progress(tout);
    }
  };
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
      check(ERKStepSStolerances(erk.mem, o.rtol, o.atol), "ERKStepSStolerances",
            ERKStepGetReturnFlagName);
      if (o.max_step > 0.0)
        check(ERKStepSetMaxStep(erk.mem, o.max_step), "ERKStepSetMaxStep",
              ERKStepGetReturnFlagName);
      if (o.initial_step > 0.0)
        check(ERKStepSetInitStep(erk.mem, o.initial_step), "ERKStepSetInitStep",
              ERKStepGetReturnFlagName);
    }
    if (rk4) {
      advance("ARKODE", "ARKStepEvolve", ARKStepGetReturnFlagName,
              [&](double tout, sunrealtype* treturn) {
                // Fixed steps land on the output times: no interpolation between them.
                check(ARKStepSetStopTime(erk.mem, tout), "ARKStepSetStopTime",
                      ARKStepGetReturnFlagName);
                return ARKStepEvolve(erk.mem, tout, state.v, treturn, ARK_NORMAL);
              });
    } else {
      advance("ARKODE", "ERKStepEvolve", ERKStepGetReturnFlagName,
              [&](double tout, sunrealtype* treturn) {
                return ERKStepEvolve(erk.mem, tout, state.v, treturn, ARK_NORMAL);
              });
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
    return r;
  }
  Integrator cvode(CVodeCreate(o.solver == Solver::kCvodeBdf ? CV_BDF : CV_ADAMS, ctx.ctx));
  check(CVodeInit(cvode.mem, rhs, o.t_start, state.v), "CVodeInit");
  check(CVodeSetUserData(cvode.mem, &p), "CVodeSetUserData");
  check(CVodeSetErrHandlerFn(cvode.mem, error_handler, &p), "CVodeSetErrHandlerFn");
  check(CVodeSStolerances(cvode.mem, o.rtol, o.atol), "CVodeSStolerances");
  check(CVodeSetMaxNumSteps(cvode.mem, o.max_steps), "CVodeSetMaxNumSteps");
  check(CVodeSetStopTime(cvode.mem, o.t_end), "CVodeSetStopTime");
  if (o.max_step > 0.0) check(CVodeSetMaxStep(cvode.mem, o.max_step), "CVodeSetMaxStep");
  if (o.initial_step > 0.0) check(CVodeSetInitStep(cvode.mem, o.initial_step), "CVodeSetInitStep");
  Matrix jac;
  LinearSolver ls;
  NonlinearSolver nls;
  if (o.solver == Solver::kCvodeBdf) {
    // Newton iteration needs a Jacobian: the analytic A of linear models (dense when small,
    // sparse KLU when large); nonlinear models use CVODE's difference quotients for now.
    const bool linear = system.is_linear();
    if (linear && n > 2000) {
      p.sparse_a = &system.linear().A_sparse;
      jac.h = SUNSparseMatrix(static_cast<sunindextype>(n), static_cast<sunindextype>(n),
                              std::max<sunindextype>(1, p.sparse_a->nonZeros()), CSR_MAT, ctx.ctx);
      ls.h = SUNLinSol_KLU(state.v, jac.h, ctx.ctx);
      if (jac.h == nullptr || ls.h == nullptr) throw Error("SUNDIALS KLU setup failed");
      check(CVodeSetLinearSolver(cvode.mem, ls.h, jac.h), "CVodeSetLinearSolver");
      check(CVodeSetJacFn(cvode.mem, sparse_jacobian), "CVodeSetJacFn");
    } else {
      jac.h = SUNDenseMatrix(static_cast<sunindextype>(n), static_cast<sunindextype>(n), ctx.ctx);
      ls.h = SUNLinSol_Dense(state.v, jac.h, ctx.ctx);
      if (jac.h == nullptr || ls.h == nullptr)
        throw Error("SUNDIALS dense linear solver setup failed");
      check(CVodeSetLinearSolver(cvode.mem, ls.h, jac.h), "CVodeSetLinearSolver");
      if (linear && system.linear().A.size() > 0) {
        p.dense_a = &system.linear().A;
        check(CVodeSetJacFn(cvode.mem, dense_jacobian), "CVodeSetJacFn");
      }
    }
  } else {
    nls.h = SUNNonlinSol_FixedPoint(state.v, 0, ctx.ctx);
    if (nls.h == nullptr) throw Error("SUNNonlinSol_FixedPoint failed");
    check(CVodeSetNonlinearSolver(cvode.mem, nls.h), "CVodeSetNonlinearSolver");
  }

  advance("CVODE", "CVode", CVodeGetReturnFlagName, [&](double tout, sunrealtype* treturn) {
    return CVode(cvode.mem, tout, state.v, treturn, CV_NORMAL);
  });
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
  return r;
}

}  // namespace bondgraph
