#pragma once
/// @file
/// Time-domain simulation of derived state equations with SUNDIALS.

#include <array>
#include <complex>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "bondgraph/diagnostic.hpp"
#include "bondgraph/equations.hpp"

namespace bondgraph {

enum class Solver : std::uint8_t {
  kCvodeBdf,    ///< CVODE, variable-order BDF with Newton iteration: stiff problems (the default)
  kCvodeAdams,  ///< CVODE, Adams–Moulton with fixed-point iteration: non-stiff problems
  kArkodeErk,  ///< ARKODE explicit Runge–Kutta, adaptive (Dormand–Prince order 5(4) by default)
  kRk4,        ///< classical fourth-order Runge–Kutta at a fixed step (min(dt, max_step))
  /// IDA, variable-order BDF on the residual form F(t, y, ẏ) = 0: DAEs (the states and the
  /// algebraic variables together, with a consistent-initialisation step), and ODEs too.
  kIda,
};

/// "cvode-bdf", "cvode-adams", "arkode-erk", "rk4", "ida".
[[nodiscard]] const char* to_string(Solver s);

/// Every name a model, a command line or a program may give its solver: the SUNDIALS solvers'
/// (to_string) and "exact", the exact discretisation of a linear model (simulate_exact_linear).
inline constexpr std::array<std::string_view, 6> kSolverNames = {
    "cvode-bdf", "cvode-adams", "arkode-erk", "rk4", "ida", "exact"};
/// The SUNDIALS solver called `name` (to_string's inverse); nothing for "exact" and for a name
/// that is not a solver's.
[[nodiscard]] std::optional<Solver> solver_from_name(std::string_view name);
/// kSolverNames as "cvode-bdf, cvode-adams, arkode-erk, rk4, ida, exact", for messages.
[[nodiscard]] std::string solver_names();

/// How simulate_exact_linear steps the free response from output time to output time
/// (docs/simulation.md, "Exact linear runs").
enum class ExactMethod : std::uint8_t {
  /// Dense up to kMostDenseExactStates states; above, sparse unless e^{A dt} fills more than a
  /// quarter of its entries (then dense, up to 400 states, or Error).
  kAuto,
  /// The dense matrix exponential e^{A dt}: (outputs + n) × n multiply-adds an output step.
  kDense,
  /// e^{A dt} formed sparse (balanced scaling and squaring of the Taylor series on the sparse A,
  /// entries below 2⁻⁶⁰ of the largest dropped, with a bound on what was dropped) and stepped by
  /// each row's stretch from its first to its last nonzero, the states put in reverse
  /// Cuthill–McKee order: about n × (bandwidth of e^{A dt}) a step, any number of states.
  kSparse,
};
/// "auto", "dense", "sparse".
[[nodiscard]] const char* to_string(ExactMethod m);
/// Up to this many states ExactMethod::kAuto steps densely (the results of such runs unchanged).
inline constexpr std::size_t kMostDenseExactStates = 128;

struct SimulationOptions {
  double t_start = 0.0;  ///< [s]
  double t_end = 10.0;   ///< [s]
  double dt = 1e-3;      ///< [s] output step; results are interpolated by the solver there
  Solver solver = Solver::kCvodeBdf;
  double rtol = 1e-6;  ///< relative tolerance
  double atol = 1e-9;  ///< absolute tolerance, every state not in state_atol
  /// Absolute tolerances of single states, by name (EquationSystem::states(): "q_spring",
  /// "p_mass"), in the states' own units; every other state (and a DAE's algebraic variables)
  /// keeps `atol`. For states whose scale differs from the rest by orders of magnitude (a
  /// displacement in metres next to a momentum in kN s). Each value must be positive and finite
  /// and each name a state, or simulate() throws Error. The fixed-step kRk4 ignores tolerances.
  std::map<std::string, double> state_atol;
  double max_step = 0.0;      ///< [s] 0: no limit
  double initial_step = 0.0;  ///< [s] 0: the solver's estimate
  long max_steps = 100000;    ///< internal steps allowed between two output times
  /// The most output rows (times t_start + k·dt) a run may have. Each row is held in memory (8
  /// bytes a recorded column) or, with a `sink`, written out, so a runaway grid would fill one or
  /// the other after running for days: a grid beyond this is refused before integrating, as is
  /// one that cannot be represented at all (output_rows()). The default, 10⁷ rows, is 10⁴ s at
  /// 1 ms; raise it for a longer run (`bgsim simulate --max-rows N`).
  std::uint64_t max_output_rows = 10'000'000;
  /// CVODE BDF or IDA on a nonlinear model: use the solver's difference-quotient Jacobian
  /// (always dense) instead of the analytic one (for comparison; the analytic one is used
  /// whenever it exists: dense up to 100 states, sparse with KLU above when at most a tenth full).
  bool difference_quotients = false;
  std::vector<double> x0;  ///< initial state; empty means zero
  /// Initial guesses of a DAE's algebraic variables (EquationSystem::algebraic() order); empty
  /// means zero. The consistent values are solved from them: by IDACalcIC with kIda, by KINSOL
  /// with the ODE solvers.
  std::vector<double> z0;
  /// Called after each output time with that time (a progress bar); empty: nothing. Must not
  /// throw.
  std::function<void(double t)> progress;
  /// Asked after each output time (every 64 rows in an exact run); true ends the run there, as a
  /// failure whose message is "stopped at t = ...", with the rows reached kept (an interrupted
  /// run: `bgsim simulate` asks whether SIGINT or SIGTERM arrived). Empty: never. Must not throw.
  std::function<bool()> stop;
  /// The result columns to record, by name (result_names(): outputs, states, a DAE's algebraic
  /// variables), in the order wanted; empty: every one. Only these are computed at the output
  /// times: an output not named is not evaluated, and of the program only the steps that the
  /// named outputs read are run (none for states, a few for a bond variable; the right-hand side
  /// itself only for what a der() output reads). A DAE still solves its algebraic equations at
  /// every output time. A name that is not a column, or one named twice, throws Error.
  std::vector<std::string> columns;
  /// Receives each output row as it is produced: its time [s] and the recorded columns' values,
  /// in SimulationResult::names order. When set, SimulationResult::time and columns stay empty,
  /// so that a run's memory does not grow with its length (bgsim simulate streams its CSV this
  /// way). An exception it throws ends the run and leaves simulate().
  std::function<void(double t, std::span<const double> values)> sink;
  /// Warn (SimulationResult::warnings) of states whose absolute tolerance is far above their
  /// scale: before the run from state_scales() (linear models), after it from the values reached.
  bool check_tolerances = true;
  /// simulate_exact_linear only: how the free response is propagated (ExactMethod).
  ExactMethod exact_method = ExactMethod::kAuto;
};

/// How an implicit solver forms the matrix of its Newton iteration.
enum class JacobianMethod : std::uint8_t {
  kNone,                      ///< no Newton iteration: explicit solvers, CVODE Adams
  kDenseDifferenceQuotients,  ///< the solver's difference quotients, dense LU
  kDense,                     ///< analytic (A, or the compiled derivatives), dense LU
  kSparse,                    ///< analytic and sparse, KLU
};

/// "none", "dense difference quotients", "dense analytic", "sparse analytic (KLU)".
[[nodiscard]] const char* to_string(JacobianMethod m);

struct SolverStatistics {
  JacobianMethod jacobian = JacobianMethod::kNone;
  long steps = 0;
  long rhs_evaluations = 0;
  long jacobian_evaluations = 0;
  long error_test_failures = 0;
  long nonlinear_failures = 0;
  /// DAEs under an ODE solver: KINSOL solves of the algebraic equations, and their iterations.
  long algebraic_solves = 0;
  long algebraic_iterations = 0;
  /// An exact run (simulate_exact_linear): the method that ran (kDense or kSparse; kAuto when
  /// the run was not exact), and for kSparse the stored entries of the step's matrix and the
  /// bound on what its dropped entries change a step, relative to the largest |w| (0 otherwise).
  ExactMethod exact_method = ExactMethod::kAuto;
  long exact_stored = 0;
  double exact_dropped = 0.0;
};

/// A warning about one state of a run.
struct StateWarning {
  std::size_t state = 0;        ///< index into EquationSystem::states()
  double scale = 0.0;           ///< its size: state_scales(), or after the run its largest |value|
  double suggested_atol = 0.0;  ///< rtol × scale, down to a power of ten
  bool after_run = false;       ///< found from the values reached rather than state_scales()
  /// Severity kWarning, one line. Its location is empty (simulate() does not see the source): a
  /// caller that has the model sets it to the state's element (`bgsim simulate` does).
  Diagnostic diagnostic;
};

/// Results at the output times: time, then one column per output, per state and per algebraic
/// variable not already an output (or those of SimulationOptions::columns).
/// Where a right-hand side stopped being a number: the first step of the equations, in evaluation
/// order, whose value is not finite while everything it reads is (division by zero, the log of a
/// negative number, an overflow), at the time and state of the last evaluation that failed.
struct EvaluationFailure {
  double t = 0.0;         ///< [s]
  std::string variable;   ///< "e_<bond>" or "f_<bond>", or "der(<state>)" for a state equation
  std::string equation;   ///< its expression, in the variables of the equations
  double value = 0.0;     ///< what it gave: nan or ±inf
  /// The values it read, by name, sorted (parameters, states, inputs, other bond variables).
  std::vector<std::pair<std::string, double>> arguments;
  /// "e_b3 = f_b3/(f_b3 - f_b3) is nan at t = 0 s, with f_b3 = 0"
  [[nodiscard]] std::string to_string() const;
};

struct SimulationResult {
  /// The recorded columns: SimulationOptions::columns, or else result_names(): outputs first,
  /// then states, then algebraic variables.
  std::vector<std::string> names;
  std::vector<double> time;        ///< [s]
  std::vector<std::vector<double>> columns;  ///< columns[k][i] is names[k] at time[i]
  bool ok = true;
  std::string message;     ///< on failure: "CVODE failed at t = 0.4999 s in CVode: ..."
  double t_reached = 0.0;  ///< [s] the last time the solution is known
  SolverStatistics statistics;
  /// States whose absolute tolerance is far above their scale, so that the solver's error test
  /// does not control them and their values may be anything below the tolerance (a stiff spring's
  /// deflection of 1e-12 m under atol = 1e-9); each names the state, its scale and the tolerance
  /// that would fix it (docs/simulation.md, "Tolerances and the states' scales").
  std::vector<StateWarning> warnings;
  /// Set when the run failed because the equations gave a value that is not finite: which one.
  /// (`bgsim simulate` names the element whose law it is, at its line.)
  std::optional<EvaluationFailure> evaluation_failure;

  /// The recorded column called `name` (an output, a state, an algebraic variable), one value
  /// per time. Throws Error naming the columns, with a close one, when none is called so.
  [[nodiscard]] const std::vector<double>& column(std::string_view name) const;
};

/// The number of output rows of the options' grid, t_start + k·dt for k = 0 … ⌊(t_end −
/// t_start)/dt⌋ (to 10⁻⁹ of a step). Throws Error, saying what to change, for a grid that cannot
/// be represented: t_start, t_end or dt not finite, dt not positive, t_end not after t_start, dt
/// longer than the run (only the initial row), or dt below 8 units in the last place of the
/// grid's largest |t| (consecutive times that floating point cannot tell apart: t_end + dt ==
/// t_end; this also keeps the steps below 2⁵¹); and for a grid of more than max_output_rows
/// rows. simulate() calls it before integrating.
[[nodiscard]] std::uint64_t output_rows(const SimulationOptions& options);

/// The columns a run can record, in the order simulate() records them by default: every output,
/// then every state, then each algebraic variable that is not already an output.
[[nodiscard]] std::vector<std::string> result_names(const EquationSystem& system);

/// An input that is a constant plus a sum of harmonics, u(t) = constant + Re Σ_k phasor_k e^{i ω_k t}
/// (an ISO 8608 road at a constant speed, a sine test, their delays and rates), or piecewise one
/// (steps, a sine switched on or off): from each time of `after` on, another such signal.
struct HarmonicSignal {
  double constant = 0.0;
  std::vector<double> omega;                 ///< [rad/s]
  std::vector<std::complex<double>> phasor;  ///< one per omega
  /// From `switch_times[i]` on (increasing), the signal is `after[i]`, whose own `after` is
  /// empty; right-continuous, as step() is. Empty: the fields above hold for all t.
  std::vector<double> switch_times;
  std::vector<HarmonicSignal> after;
};

/// The exact response of a linear time-invariant model, ẋ = A x + B u + F u̇, to inputs that are
/// constants plus sums of harmonics (one HarmonicSignal per input, EquationSystem::inputs()
/// order), at the output times of `options`. The solution is the particular one of the harmonics,
/// x_p(t) = Re Σ (iω I − A)⁻¹ (B + iω F) P e^{iωt}, plus the free response to the rest, stepped
/// from output time to output time by e^{A dt} (with the constant inputs through the exponential
/// of the augmented matrix [[A, B c], [0, 0]]): no tolerance, no error but rounding. Piecewise
/// inputs run segment by segment: at a switch x is continuous, so the free part takes the jump of
/// the particular solution, and a switch between two output times is stepped to by the
/// exponential of its own fraction of dt. An input that switches must not reach ẋ or the outputs
/// through its rate (F, G: its rate holds a Dirac impulse there); Error if it does. Honours
/// x0, columns (outputs and states), sink, progress and exact_method (ExactMethod: e^{A dt}
/// dense, or sparse in a banded order of the states); rtol, atol and the solver are not used
/// (statistics.steps counts the output steps, statistics.exact_method names the method run).
/// Throws Error when the model is not linear or is a DAE, when a recorded output is not linear,
/// past 400 states for the dense method, and when iω I − A is singular at one of the frequencies
/// (an undamped mode at a forcing frequency: no bounded particular solution).
[[nodiscard]] SimulationResult simulate_exact_linear(const EquationSystem& system,
                                                     std::span<const HarmonicSignal> inputs,
                                                     const SimulationOptions& options);

/// The method simulate_exact_linear runs under ExactMethod::kAuto for this model at options.dt:
/// kDense up to kMostDenseExactStates states, and above them while e^{A dt} formed sparse stores
/// more than a quarter of its n² entries (up to 400 states); kSparse otherwise; kAuto (neither)
/// past 400 states when e^{A dt} is that full, where each exact step costs about n² and a sparse
/// integrator's far less. Above kMostDenseExactStates states it costs A's band and norm (the
/// states' reverse Cuthill–McKee order and balancing) where they bound e^{A dt}'s stored entries
/// by a quarter of n² (a chain's 2·10⁴ states at 1 ms: about 73 a row), else one sparse
/// exponential (9 ms for the 399 states of a 200-cell chain). Error as simulate_exact_linear for
/// a model that is not linear time-invariant.
[[nodiscard]] ExactMethod exact_method_for(const EquationSystem& system,
                                           const SimulationOptions& options);

/// Writes the values of every input at time t into u (in EquationSystem::inputs() order).
using InputFunction = std::function<void(double t, std::span<double> u)>;

/// The natural scale of each state of a linear model (dense A, up to kStateScaleLimit states):
/// how large the state gets for inputs of the sizes they take over the run and for the initial
/// state, estimated without integrating. For each state i,
///   scale_i = max(|x0_i|, max over s of Σ_j |G_ij(s)| ū_j + Σ_k |s R_ik(s)| |x0_k|)
/// with R(s) = (sI − A)⁻¹, G(s) = R(s) (B + sF), ū_j = max |u_j| over 1001 times of the run, and
/// s = ω e^{jπ/4} for ω two per decade from 1/(t_end − t_start) to ‖A‖₁. |G(s) ū| is the response
/// to steps of the inputs' sizes weighted by e^{−st} over a window 1/|s| (at small s the static
/// response −A⁻¹B ū, at s = ω_n e^{jπ/4} a mode's transient: a spring's momentum √(mk) times its
/// deflection), and s stays 45° off the imaginary axis, clear of the poles of a stable model.
/// Empty for nonlinear models, DAEs and larger ones.
[[nodiscard]] std::vector<double> state_scales(const EquationSystem& system,
                                               const InputFunction& inputs,
                                               const SimulationOptions& options);
inline constexpr std::size_t kStateScaleLimit = 100;

/// Simulates from t_start to t_end. A DAE (EquationSystem::is_dae()) runs under IDA, or under an
/// ODE solver with KINSOL solving the algebraic equations at every right-hand-side evaluation
/// (warm-started from the last solution). A solver failure is not thrown: the result says where
/// and why, and keeps every output time reached. Throws Error for invalid options.
[[nodiscard]] SimulationResult simulate(const EquationSystem& system, const InputFunction& inputs,
                                        const SimulationOptions& options);

}  // namespace bondgraph
