"""Simulation to numpy against analytic responses and against bgsim simulate."""

import math
import os
import unittest

import numpy as np

import bondgraph
from support import TempDir, bgsim, model_path, read_csv, SOURCE_DIR

QUARTER_CAR_ROAD = model_path("tutorial", "quarter_car_road.bg")
DRIVEN_MSD = model_path("tutorial", "driven_msd.bg")
M, K, C, F0, T0 = 1.0, 100.0, 2.0, 10.0, 0.5  # mass_spring_damper.bg; driven_msd.bg's step


def step_response(t):
    """x(t) of m x'' + c x' + k x = F0 step(t - T0) from rest (underdamped)."""
    wn = math.sqrt(K / M)
    zeta = C / (2 * math.sqrt(K * M))
    wd = wn * math.sqrt(1 - zeta**2)
    tau = np.maximum(t - T0, 0.0)
    x = F0 / K * (1 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tau)))
    return np.where(t >= T0, x, 0.0)


class AnalyticTest(unittest.TestCase):
    def test_the_step_response_of_the_mass_spring_damper(self):
        msd = bondgraph.load(DRIVEN_MSD)
        # The step at t = 0.5 s lies on the output grid; tight tolerances and a step limit below
        # it make the solver meet it within 1e-8 of F0/k.
        run = msd.simulate(rtol=1e-10, atol=1e-13, max_step=0.01)
        self.assertTrue(run.ok)
        self.assertEqual(run.names, ["x", "acceleration"])
        self.assertEqual(run.units, {"t": "s", "x": "m", "acceleration": "m/s^2"})
        t = run.time
        self.assertEqual(len(t), 501)  # t_end = 5 s, dt = 10 ms, as the model file says
        self.assertAlmostEqual(t[-1], 5.0, delta=1e-12)
        np.testing.assert_allclose(run["x"], step_response(t), rtol=0, atol=1e-8 * F0 / K)
        # Newton: m a = F - c v - k x, with v the derivative of the closed form.
        wn = math.sqrt(K / M)
        zeta = C / (2 * math.sqrt(K * M))
        tau = t - T0
        v = F0 / K * wn / math.sqrt(1 - zeta**2) * np.exp(-zeta * wn * tau) * np.sin(wn * math.sqrt(1 - zeta**2) * tau)
        after = tau > 1e-9  # the step itself, at t = T0, is left out
        a = (F0 - C * v[after] - K * step_response(t)[after]) / M
        np.testing.assert_allclose(run["acceleration"][after], a, rtol=0, atol=1e-6 * F0 / M)

    def test_free_vibration_from_an_initial_deflection_given_with_a_unit(self):
        # The shipped force replaced by none, as bgsim --input force="0 [N]" does.
        msd = bondgraph.load(model_path("examples", "mass_spring_damper.bg"),
                             inputs={"force": "0 [N]"})
        run = msd.simulate(t_end=2.0, dt=0.01, init={"spring": "1 [cm]"}, rtol=1e-10, atol=1e-14, states=True)
        self.assertEqual(run.names, ["x", "acceleration", "p_mass", "q_spring"])
        wn = math.sqrt(K / M)
        zeta = C / (2 * math.sqrt(K * M))
        wd = wn * math.sqrt(1 - zeta**2)
        t = run.time
        x = 0.01 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
        np.testing.assert_allclose(run["x"], x, rtol=0, atol=1e-8 * 0.01)  # rtol 1e-10 over 3 periods
        np.testing.assert_array_equal(run["x"], run["q_spring"])
        v = -0.01 * wn / math.sqrt(1 - zeta**2) * np.exp(-zeta * wn * t) * np.sin(wd * t)
        np.testing.assert_allclose(run["p_mass"], M * v, rtol=0, atol=1e-8 * 0.01 * wn * M)


class ExactRunTest(unittest.TestCase):
    def test_a_linear_model_on_a_sine_is_solved_exactly_as_bgsim_does(self):
        # Parallel RLC on i = 0.1 sin(2 pi 50 t): nothing names the integrator, so the run is the
        # exact discretisation, as bgsim simulate chooses it; the same numbers as the CLI's.
        rlc = bondgraph.load(model_path("examples", "parallel_rlc.bg"))
        exact = rlc.simulate(t_end=0.1, dt=1e-4)
        self.assertEqual(exact.statistics["solver"], "exact")
        with TempDir() as d:
            csv = os.path.join(d, "rlc.csv")
            bgsim("simulate", model_path("examples", "parallel_rlc.bg"), "--t-end", "0.1",
                  "--dt", "1e-4", "-o", csv)
            names, units, rows = read_csv(csv)
        np.testing.assert_array_equal(np.array(rows)[:, 1], exact["v"])
        # Asked for a SUNDIALS solver at tight tolerances: the same response to its tolerance.
        bdf = rlc.simulate(t_end=0.1, dt=1e-4, solver="cvode-bdf", rtol=1e-10, atol=1e-14)
        self.assertEqual(bdf.statistics["solver"], "cvode-bdf")
        np.testing.assert_allclose(bdf["v"], exact["v"], rtol=0, atol=1e-8)
        # A step is exact too (driven_msd.bg's force steps at t = 0.5 s, on the output grid).
        stepped = bondgraph.load(DRIVEN_MSD).simulate(solver="exact")
        np.testing.assert_allclose(stepped["x"], step_response(stepped.time),
                                   rtol=0, atol=1e-12 * F0 / K)
        # Asked for the exact run where it cannot be (a ramp): refused, saying why.
        with self.assertRaises(bondgraph.Error) as cm:
            bondgraph.load(DRIVEN_MSD, inputs={"force": "10 * t [N]"}).simulate(solver="exact")
        self.assertIn("the exact solver needs a linear model on constant and harmonic inputs",
                      str(cm.exception))


class CommandLineTest(unittest.TestCase):
    def test_the_quarter_car_on_the_road_gives_bgsims_numbers(self):
        car = bondgraph.load(QUARTER_CAR_ROAD)
        run = car.simulate()
        with TempDir() as d:
            csv = os.path.join(d, "car.csv")
            bgsim("simulate", QUARTER_CAR_ROAD, "-o", csv)
            names, units, rows = read_csv(csv)
        rows = np.array(rows)
        self.assertEqual(names, ["t"] + run.names)
        self.assertEqual(units, [run.units[n] for n in names])
        self.assertEqual(rows.shape, run.values.shape[:1] + (len(names),))
        # The time column is written to 15 digits; the values round-trip, so they are equal.
        np.testing.assert_allclose(rows[:, 0], run.time, rtol=1e-14, atol=0)
        np.testing.assert_array_equal(rows[:, 1:], run.values)
        columns = run.columns
        self.assertEqual(list(columns), names)
        np.testing.assert_array_equal(columns["tyre_force"], run["tyre_force"])

    def test_options_are_bgsims_options(self):
        car = bondgraph.load(QUARTER_CAR_ROAD)
        run = car.simulate(t_end="0.5 [s]", dt="5 [ms]", solver="rk4", outputs=["body_acc", "q_spring"])
        with TempDir() as d:
            csv = os.path.join(d, "car.csv")
            bgsim("simulate", QUARTER_CAR_ROAD, "--t-end", "0.5", "--dt", "0.005", "--solver", "rk4",
                  "--output", "body_acc,q_spring", "-o", csv)
            names, _, rows = read_csv(csv)
        self.assertEqual(names, ["t", "body_acc", "q_spring"])
        np.testing.assert_array_equal(np.array(rows)[:, 1:], run.values)
        self.assertEqual(run.statistics["solver"], "rk4")

    def test_bad_arguments_are_named(self):
        car = bondgraph.load(QUARTER_CAR_ROAD)
        with self.assertRaises(bondgraph.Error) as cm:
            car.simulate(outputs="body_ac")
        self.assertIn("did you mean 'body_acc'", str(cm.exception))
        with self.assertRaises(ValueError) as cm:
            car.simulate(solver="euler")
        self.assertIn("solvers are: cvode-bdf", str(cm.exception))
        with self.assertRaises(ValueError) as cm:
            car.simulate(init={"sprin": 0.1})
        self.assertIn("no state 'sprin'; did you mean 'spring'?", str(cm.exception))
        with self.assertRaises(bondgraph.Error):
            car.simulate(t_end=1e19, dt=1.0)
        with self.assertRaises(KeyError):
            car.simulate(t_end=0.01)["nothing"]

    def test_a_solver_failure_keeps_the_results_so_far(self):
        blowup = os.path.join(SOURCE_DIR, "tests", "parser", "blowup.bg")
        with self.assertRaises(bondgraph.SolverError) as cm:
            bondgraph.load(blowup).simulate()
        r = cm.exception.result
        self.assertFalse(r.ok)
        self.assertIn("CVODE", cm.exception.message)
        # dp/dt = 1 + p^3 from 0 escapes near t = 1.21 s (bgsim keeps the rows up to there too).
        self.assertGreater(r.t_reached, 1.0)
        self.assertLess(r.t_reached, 1.3)
        self.assertEqual(len(r.time), r.values.shape[0])
        unchecked = bondgraph.load(blowup).simulate(check=False)
        self.assertFalse(unchecked.ok)
        self.assertEqual(unchecked.t_reached, r.t_reached)


if __name__ == "__main__":
    unittest.main()
