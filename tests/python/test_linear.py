"""A B C D, modes, frequency response and RMS against closed forms and against bgsim."""

import cmath
import json
import math
import unittest

import numpy as np

import bondgraph
from support import bgsim, model_path

QUARTER_CAR_ROAD = model_path("tutorial", "quarter_car_road.bg")
DRIVEN_MSD = model_path("tutorial", "driven_msd.bg")
M, K, C = 1.0, 100.0, 2.0  # models/examples/mass_spring_damper.bg: kg, N/m, N s/m


class MassSpringDamperTest(unittest.TestCase):
    def setUp(self):
        self.model = bondgraph.load(DRIVEN_MSD)
        self.eq = self.model.equations()

    def test_a_b_c_d_are_the_textbook_matrices(self):
        # States p (momentum of the mass) and q (spring deflection): p' = -c/m p - k q + F, q' = p/m.
        self.assertEqual(self.eq.states, ["p_mass", "q_spring"])
        self.assertEqual(self.eq.inputs, ["F"])
        np.testing.assert_allclose(self.eq.A, [[-C / M, -K], [1 / M, 0.0]], rtol=1e-15, atol=0)
        np.testing.assert_allclose(self.eq.B, [[1.0], [0.0]], rtol=1e-15, atol=0)
        # Outputs x = q and acceleration = p'/m.
        self.assertEqual(self.eq.outputs, ["x", "acceleration"])
        np.testing.assert_allclose(self.eq.C, [[0.0, 1.0], [-C / M**2, -K / M]], rtol=1e-15, atol=0)
        np.testing.assert_allclose(self.eq.D, [[0.0], [1 / M]], rtol=1e-15, atol=0)
        self.assertIsInstance(self.eq.A, np.ndarray)
        lin = self.model.linearize()
        np.testing.assert_array_equal(lin.A, self.eq.A)
        self.assertIsNone(lin.operating_point)

    def test_the_eigenvalues_are_the_closed_form(self):
        wn = math.sqrt(K / M)
        zeta = C / (2 * math.sqrt(K * M))
        expected = complex(-zeta * wn, wn * math.sqrt(1 - zeta**2))
        modes = self.model.modes()
        self.assertEqual(len(modes), 1)
        self.assertEqual(modes.zero_modes, [])
        mode = modes[0]
        self.assertTrue(mode.oscillatory)
        self.assertLess(abs(mode.eigenvalue - expected), 1e-13 * abs(expected))
        self.assertAlmostEqual(mode.frequency_hz, wn / (2 * math.pi), delta=1e-14)
        self.assertAlmostEqual(mode.damping_ratio, zeta, delta=1e-14)
        self.assertAlmostEqual(mode.damped_frequency_hz, expected.imag / (2 * math.pi), delta=1e-13)
        # The eigenvector: A v = lambda v.
        A = self.eq.A
        np.testing.assert_allclose(A @ mode.vector, mode.eigenvalue * mode.vector, atol=1e-12)

    def test_the_frequency_response_is_the_closed_form(self):
        f = np.array([0.1, 1.0, 1.5, 1.59, 3.0, 30.0])
        r = self.model.response("F", ["x", "acceleration"], frequencies=f)
        w = 2 * np.pi * f
        x_over_f = 1.0 / (K - M * w**2 + 1j * C * w)
        np.testing.assert_allclose(r.H["x"], x_over_f, rtol=1e-12)
        np.testing.assert_allclose(r.H["acceleration"], -(w**2) * x_over_f, rtol=1e-12)
        np.testing.assert_allclose(r.magnitude["x"], np.abs(x_over_f), rtol=1e-12)
        np.testing.assert_allclose(r.phase_deg["x"], np.degrees(np.unwrap(np.angle(x_over_f))), atol=1e-9)
        with self.assertRaises(bondgraph.Error) as cm:
            self.model.response("G", "x")
        self.assertIn("no input named 'G'", str(cm.exception))
        with self.assertRaises(bondgraph.Error) as cm:
            self.model.response("F", "xx")
        self.assertIn("did you mean 'x'", str(cm.exception))


class PendulumTest(unittest.TestCase):
    """A nonlinear model, linearised exactly about the operating point asked for."""

    def test_small_swings_about_the_bottom_have_the_closed_form_frequency(self):
        pendulum = bondgraph.load(model_path("examples", "pendulum.bg"))
        modes = pendulum.modes(at={"angle": 0.0})
        g, l = 9.81, 1.0
        self.assertEqual(len(modes), 1)
        self.assertAlmostEqual(modes[0].frequency_hz, math.sqrt(g / l) / (2 * math.pi), delta=1e-13)
        self.assertAlmostEqual(modes[0].damping_ratio, 0.0, delta=1e-15)
        self.assertEqual(modes.operating_point["states"]["q_angle"], 0.0)
        # Upside down the same pendulum is unstable: eigenvalues +-sqrt(g/l), real.
        up = pendulum.linearize(at={"angle": "180 [deg]"})
        np.testing.assert_allclose(sorted(np.linalg.eigvals(up.A).real), [-math.sqrt(g / l), math.sqrt(g / l)],
                                   rtol=1e-12)
        with self.assertRaises(ValueError) as cm:
            pendulum.modes(at={"angel": 0})
        self.assertIn("no state 'angel'; did you mean 'angle'?", str(cm.exception))


class QuarterCarTest(unittest.TestCase):
    """The tutorial's quarter car on the ISO 8608 road: the numbers of bgsim modes/response/rms."""

    def setUp(self):
        self.car = bondgraph.load(QUARTER_CAR_ROAD)

    def test_modes_are_bgsims(self):
        _, out, _ = bgsim("modes", QUARTER_CAR_ROAD, "--json")
        cli = json.loads(out)["modes"]
        modes = self.car.modes()
        self.assertEqual(len(modes), len(cli))
        for mine, theirs in zip(modes, cli):
            self.assertEqual(mine.frequency_hz, theirs["frequency_hz"])
            self.assertEqual(mine.damping_ratio, theirs["damping_ratio"])
            self.assertEqual(mine.eigenvalue, complex(*theirs["eigenvalue"]))
            self.assertEqual(mine.dominant_state, theirs["dominant_state"])
        # And against the physics: the body bounce near sqrt(k_eff / ms) with ks, kt in series,
        # the wheel hop near sqrt((ks + kt) / mu); 2-DOF coupling moves each by under 10 %.
        ms, mu, ks, kt = 250.0, 35.0, 16e3, 160e3
        bounce = math.sqrt(ks * kt / (ks + kt) / ms) / (2 * math.pi)
        hop = math.sqrt((ks + kt) / mu) / (2 * math.pi)
        self.assertAlmostEqual(modes[0].frequency_hz / bounce, 1.0, delta=0.1)
        self.assertAlmostEqual(modes[1].frequency_hz / hop, 1.0, delta=0.1)

    def test_response_is_bgsims(self):
        _, out, _ = bgsim("response", QUARTER_CAR_ROAD, "--input", "road", "--output", "body_acc,tyre_force",
                          "--points", "50", "--json")
        cli = json.loads(out)
        r = self.car.response("road", ["body_acc", "tyre_force"], points=50)
        np.testing.assert_array_equal(r.frequency_hz, cli["frequency_hz"])
        for name in ("body_acc", "tyre_force"):
            np.testing.assert_array_equal(r.magnitude[name], cli["outputs"][name]["magnitude"])
            np.testing.assert_array_equal(r.phase_deg[name], cli["outputs"][name]["phase_deg"])

    def test_rms_is_bgsims(self):
        for args, kwargs in [((), {}),
                             (("--class", "B", "--weighting", "wk"), {"road_class": "B", "weighting": "wk"}),
                             (("--method", "harmonics"), {"method": "harmonics"}),
                             (("--band", "0.011,2.83", "--convention", "paper"),
                              {"band": (0.011, 2.83), "convention": "paper"})]:
            _, out, _ = bgsim("rms", QUARTER_CAR_ROAD, "--json", *args)
            cli = json.loads(out)
            r = self.car.rms(**kwargs)
            self.assertEqual(r.rms, cli["rms"], args)
            self.assertEqual(list(r.road["band_cycles_per_m"]), cli["road"]["band_cycles_per_m"])
            self.assertEqual(r.road["speed_m_s"], cli["road"]["speed_m_s"])
            self.assertEqual(r.comfort, cli.get("comfort", {}))

    def test_rms_is_the_integral_of_the_response_over_the_road_spectrum(self):
        # An independent derivation: sigma^2 = integral of |H(f) j 2 pi f|^2 G(f) df with the
        # road velocity zdot = j 2 pi f z as the input, G(f) = Gd(f / V) / V and ISO 8608's
        # Gd(n) = Gd(n0) (n / n0)^-2, n0 = 0.1 cycles/m, over the model road's band.
        r = self.car.rms()
        v = r.road["speed_m_s"]
        n_lo, n_hi = r.road["band_cycles_per_m"]
        f = np.geomspace(n_lo * v, n_hi * v, 200001)
        resp = self.car.response("road", ["body_acc", "tyre_force"], frequencies=f)
        gd = r.road["gd_n0_m3"] * (f / v / 0.1) ** -2.0
        g = gd / v
        for name in ("body_acc", "tyre_force"):
            integrand = np.abs(resp.H[name] * 2j * np.pi * f) ** 2 * g
            sigma = math.sqrt(np.trapz(integrand, f))
            self.assertAlmostEqual(sigma / r.rms[name], 1.0, delta=1e-5, msg=name)

    def test_rms_speed_sets_the_parameter_the_road_names(self):
        # The tutorial's road reads its speed from the parameter v: speed= sets v, and the rear
        # axle's delay (wheelbase / v) with it, exactly as with_parameters(v=...) does.
        fast = self.car.rms(speed="144 [km/h]")
        self.assertAlmostEqual(fast.road["speed_m_s"], 40.0, delta=1e-12)
        same = self.car.with_parameters(v="144 [km/h]").rms()
        self.assertEqual(dict(fast.rms), dict(same.rms))
        # A road whose speed is a number: which delays follow it cannot be known; located.
        fixed = bondgraph.loads(
            "bondgraph 1\ninput z = iso8608(class = A, speed = 20 [m/s])\ninput zd = rate(z)\n"
            "Sf a = zd\nC k = 1\nR r = 1\n0 j\nbond a -> j\nbond j -> k\nbond j -> r\n",
            "fixed.bg")
        with self.assertRaises(bondgraph.ModelError) as cm:
            fixed.rms(speed=10.0)
        self.assertIn("takes its speed from an expression that is not one parameter",
                      str(cm.exception))
        with self.assertRaises(ValueError):
            self.car.rms(road_class="Z")
        with self.assertRaises(bondgraph.Error) as cm:
            self.car.rms(weighting="wx")
        self.assertIn("wk", str(cm.exception))


if __name__ == "__main__":
    unittest.main()
