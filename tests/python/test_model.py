"""Loading models, parameters, diagnostics as exceptions, causality and the equation exports."""

import os
import unittest

import bondgraph
from support import TempDir, bgsim, model_path

QUARTER_CAR_ROAD = model_path("tutorial", "quarter_car_road.bg")
QUARTER_CAR = model_path("examples", "quarter_car.bg")

# A model with two mistakes: an element kind that does not exist (line 4) and a bond to an
# element nobody declared (line 6).
BROKEN = """bondgraph 1
param m = 1 [kg]
I mass = m
Q spring = 1
1 v
bond v -> mass
bond v -> sprung
"""

# Two flow sources on one 0-junction... no: two flow sources on one 1-junction, which takes its
# flow from exactly one bond: a causality conflict at line 4.
CONFLICT = """bondgraph 1
Sf a = 1
Sf b = 2
1 j
I mass = 1
bond a -> j
bond b -> j
bond j -> mass
"""


class LoadTest(unittest.TestCase):
    def test_load_reads_the_parameters_in_si_units(self):
        car = bondgraph.load(QUARTER_CAR_ROAD)
        p = car.parameters
        self.assertEqual(p["ms"], 250.0)
        self.assertEqual(p["ks"], 16000.0)   # 16 [kN/m]
        self.assertAlmostEqual(p["v"], 20.0, places=12)  # 72 [km/h]
        self.assertEqual(car.outputs, ["body_acc", "tyre_force", "road_rate"])
        self.assertEqual(car.settings["t_end"], 2.0)
        self.assertEqual(car.settings["solver"], "cvode-bdf")
        self.assertEqual(car.name, QUARTER_CAR_ROAD)
        self.assertEqual(car.unit("body_acc"), "m/s^2")
        self.assertEqual(car.unit("ks"), "N/m")

    def test_a_path_like_object_is_accepted(self):
        import pathlib
        self.assertEqual(bondgraph.load(pathlib.Path(QUARTER_CAR)).outputs,
                         bondgraph.load(QUARTER_CAR).outputs)

    def test_parameters_are_set_like_bgsim_set(self):
        car = bondgraph.load(QUARTER_CAR_ROAD, parameters={"ks": "20 [kN/m]", "ms": 300, "t_end": "3 [s]"})
        self.assertEqual(car.parameters["ks"], 20000.0)
        self.assertEqual(car.parameters["ms"], 300.0)
        self.assertEqual(car.settings["t_end"], 3.0)
        stiffer = car.with_parameters(kt="200 [kN/m]")
        self.assertEqual(stiffer.parameters["kt"], 200000.0)
        self.assertEqual(stiffer.parameters["ks"], 20000.0)  # the earlier overrides stay
        self.assertEqual(car.parameters["kt"], 160000.0)     # and the first model is unchanged
        self.assertEqual(stiffer.overrides, {"ks": "20 [kN/m]", "ms": "300", "t_end": "3 [s]",
                                             "kt": "200 [kN/m]"})

    def test_a_wrong_override_is_a_located_model_error(self):
        with self.assertRaises(bondgraph.ModelError) as cm:
            bondgraph.load(QUARTER_CAR_ROAD, parameters={"kss": "1"})
        self.assertIn("no parameter or setting is called 'kss'", cm.exception.message)
        self.assertIn("did you mean 'ks'", cm.exception.message)
        with self.assertRaises(bondgraph.ModelError) as cm:
            bondgraph.load(QUARTER_CAR_ROAD, parameters={"ks": "16 [kg]"})
        self.assertTrue(cm.exception.diagnostics)

    def test_parameter_values_of_other_types_are_refused(self):
        with self.assertRaises(TypeError):
            bondgraph.load(QUARTER_CAR_ROAD, parameters={"ks": True})
        with self.assertRaises(TypeError):
            bondgraph.load(QUARTER_CAR_ROAD, parameters={"ks": [1, 2]})
        with self.assertRaises(TypeError):
            bondgraph.load(QUARTER_CAR_ROAD, parameters=["ks"])

    def test_a_missing_file_raises_a_model_error_naming_it(self):
        with self.assertRaises(bondgraph.ModelError) as cm:
            bondgraph.load("no/such/model.bg")
        self.assertIn("no/such/model.bg", str(cm.exception))


class DiagnosticTest(unittest.TestCase):
    def test_errors_in_text_raise_with_their_lines_and_columns(self):
        with self.assertRaises(bondgraph.ModelError) as cm:
            bondgraph.loads(BROKEN, name="broken.bg")
        e = cm.exception
        self.assertIsInstance(e, bondgraph.Error)
        self.assertEqual((e.file, e.line, e.column), ("broken.bg", 4, 1))
        self.assertEqual(e.diagnostics[0].severity, "error")
        for d in e.diagnostics:
            self.assertEqual(d.file, "broken.bg")
            self.assertGreater(d.line, 0)
            self.assertGreater(d.column, 0)
        # str() is what bgsim prints: location, message, the source line and a caret under it.
        first = str(e.diagnostics[0]).splitlines()
        self.assertTrue(first[0].startswith("broken.bg:4:1: error: "), first[0])
        self.assertEqual(first[1].strip(), "Q spring = 1")
        self.assertEqual(first[2].strip(), "^")

    def test_the_diagnostics_are_those_bgsim_prints(self):
        with TempDir() as d:
            path = os.path.join(d, "broken.bg")
            with open(path, "w") as f:
                f.write(BROKEN)
            rc, _, err = bgsim("check", path, check=False)
            self.assertEqual(rc, 1)
            with self.assertRaises(bondgraph.ModelError) as cm:
                bondgraph.load(path)
            self.assertEqual(str(cm.exception) + "\n", err)
            with self.assertRaises(bondgraph.ModelError) as cm2:
                bondgraph.loads(BROKEN, name=path)
            self.assertEqual(str(cm2.exception), str(cm.exception))

    def test_a_bond_to_an_undeclared_element_is_located_at_the_name(self):
        text = "bondgraph 1\nI mass = 1\n1 v\nbond v -> mas\n"
        with self.assertRaises(bondgraph.ModelError) as cm:
            bondgraph.loads(text, name="typo.bg")
        e = cm.exception
        self.assertEqual((e.line, e.column), (4, 6))  # the bond, as bgsim check reports it
        self.assertIn("'mas'", e.message)
        self.assertIn("did you mean 'mass'", e.message)

    def test_a_causality_conflict_raises_from_equations_located_at_the_junction(self):
        m = bondgraph.loads(CONFLICT, name="conflict.bg")
        c = m.causality()
        self.assertEqual(c.classification, "conflict")
        self.assertFalse(c.ok)
        self.assertEqual(len(c.conflicts), 1)
        with self.assertRaises(bondgraph.ModelError) as cm:
            m.equations()
        e = cm.exception
        self.assertEqual((e.file, e.line), ("conflict.bg", 4))
        self.assertIn("1-junction", e.message)


class CausalityAndEquationsTest(unittest.TestCase):
    def test_causality_of_the_quarter_car(self):
        c = bondgraph.load(QUARTER_CAR).causality()
        self.assertEqual(c.classification, "integral")
        self.assertTrue(c.ok)
        self.assertEqual(c.num_states, 4)
        self.assertEqual(sorted(c.integral_storage), ["body_mass", "kt_spring", "spring", "wheel_mass"])
        self.assertIn("body_mass", c.text)

    def test_every_export_is_what_bgsim_equations_writes(self):
        eq = bondgraph.load(QUARTER_CAR).equations()
        for fmt in ("text", "json", "latex", "octave"):
            _, out, _ = bgsim("equations", QUARTER_CAR, "--format", fmt)
            self.assertEqual(eq.export(fmt), out, fmt)
        _, out, _ = bgsim("equations", QUARTER_CAR, "--format", "c")
        c = eq.export("c")
        self.assertEqual(c["header"] + "\n" + c["source"], out)
        self.assertEqual(str(eq), eq.export("text"))
        with self.assertRaises(ValueError) as cm:
            eq.export("pdf")
        self.assertIn("formats are: text, json, latex, c, octave", str(cm.exception))

    def test_exports_with_overrides_match_bgsim_set(self):
        eq = bondgraph.load(model_path("examples", "series_rlc.bg"), parameters={"R": "4 [Ohm]"}).equations()
        _, out, _ = bgsim("equations", model_path("examples", "series_rlc.bg"), "--set", "R=4 [Ohm]")
        self.assertEqual(eq.export("text"), out)

    def test_a_dae_names_its_algebraic_variables(self):
        eq = bondgraph.load(model_path("examples", "nonlinear_loop.bg")).equations()
        self.assertTrue(eq.is_dae)
        self.assertFalse(eq.is_linear)
        self.assertEqual(eq.algebraic, ["f_b4"])
        with self.assertRaises(bondgraph.Error) as cm:
            eq.A
        self.assertIn("not linear", str(cm.exception))


class VersionTest(unittest.TestCase):
    def test_the_version_is_bgsims(self):
        _, out, _ = bgsim("--version")
        self.assertEqual(out.strip(), "bgsim " + bondgraph.__version__)
        self.assertEqual(".".join(map(str, bondgraph.version_info)), bondgraph.__version__)


if __name__ == "__main__":
    unittest.main()
