"""Co-design (cmd_drake.design.optimize) and the ``cmd-drake design`` command."""

import contextlib
import io
import json
import math
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.design import optimize as O
from cmd_drake.design.motors import load_motors
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters

PROTO_MOTOR = "maxon EC 45 flat 50 W 24 V (397172)"


def _run(*argv):
    from cmd_drake.cli import main
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


class MotorTableTest(unittest.TestCase):

    def test_table(self):
        motors = load_motors()
        self.assertGreaterEqual(len(motors), 5)
        m = motors[0]
        P = CmdParameters.prototype()
        self.assertEqual(m.name, PROTO_MOTOR)  # Table 4.1: the prototype's values
        self.assertAlmostEqual(m.K_t, P.motor.torque_constant)
        self.assertAlmostEqual(m.R, P.motor.terminal_resistance)
        self.assertAlmostEqual(m.torque_limit(5.0), P.motor.controller_torque_limit)
        for m in motors:
            self.assertTrue(m.source)  # every row says where its numbers come from

    def test_a_table_read_again_gives_new_motors_and_sees_an_edit(self):
        from cmd_drake.design.motors import DEFAULT_TABLE
        first = load_motors()
        first[0].mass = 99.0                       # the caller's own copy
        self.assertNotEqual(load_motors()[0].mass, 99.0)
        with tempfile.TemporaryDirectory() as d:
            table = Path(d) / "motors.yaml"
            text = DEFAULT_TABLE.read_text()
            table.write_text(text)
            self.assertEqual([m.name for m in load_motors(table)], [m.name for m in first])
            table.write_text(text.replace(PROTO_MOTOR, "renamed", 1) + "\n")   # size changed
            self.assertEqual(load_motors(table)[0].name, "renamed")
            table.write_text("motors: []\n")
            with self.assertRaisesRegex(ParameterError, "empty"):
                load_motors(table)


class DesignParamsTest(unittest.TestCase):

    def test_prototype_round_trip(self):
        P = CmdParameters.prototype()
        Q = O.design_params([1, -1, 1, -1], [math.pi / 4] * 4, P.l, P.r_w, load_motors()[0])
        for f in ("alpha", "l", "r_w", "m_w", "I_wx", "m_p"):
            np.testing.assert_allclose(getattr(Q, f), getattr(P, f), rtol=1e-12)
        self.assertAlmostEqual(O.total_mass(Q), 3.22, places=9)

    def test_scaling(self):
        P = CmdParameters.prototype()
        Q = O.design_params([1, -1, -1, 1], [0.5] * 4, P.l, 2 * P.r_w, load_motors()[0])
        self.assertAlmostEqual(Q.m_w / P.m_w, 4.0)
        self.assertAlmostEqual(Q.I_wx / P.I_wx, 16.0)


class SpecTest(unittest.TestCase):

    def test_bad_specs_name_the_field(self):
        cases = {
            "weights: {torque_margin: 1.0}": "weights.torque_margin",
            "weights: {accel_volume: 0.0}": "weights:",
            "signs: [1, 2, 1]": "signs",
            "bounds: {min_wheel_gap: 0.1, max_wheel_span: 0.2}": "bounds.min_wheel_gap",
            "solver: nlopt": "solver",
            "pareto: {objectives: [accel_volume, accel_volume]}": "pareto.objectives",
            "bounds: {roller_angle_deg: [10, 95]}": "bounds.roller_angle_deg",
        }
        for text, field in cases.items():
            with self.subTest(text=text), self.assertRaises(ParameterError) as cm:
                O.DesignSpec.from_yaml(text)
            self.assertIn(field, str(cm.exception))
        with self.assertRaises(ParameterError) as cm:
            O.DesignSpec.from_yaml("motors: [nope]").motor_list()
        self.assertIn("nope", str(cm.exception))


class OptimizeTest(unittest.TestCase):

    def test_volume_beats_the_prototype_within_its_bounds(self):
        spec = O.DesignSpec.from_yaml(f"motors: ['{PROTO_MOTOR}']\nstarts: 1\n"
                                      "weights: {accel_volume: 1.0}")
        (best,) = O.optimize(spec)
        ref = O.prototype_objectives(spec)
        self.assertGreater(best.values["accel_volume"], 3.0 * ref["accel_volume"])
        b = spec.bounds
        self.assertLessEqual(best.l[-1] - best.l[0], b.max_wheel_span + 1e-6)
        self.assertTrue(np.all(np.diff(best.l) >= b.min_wheel_gap - 1e-6))
        self.assertLessEqual(O.total_mass(best.params), b.total_mass + 1e-9)
        # the shallow rollers of 3.3.1's maximum acceleration (13-17 deg)
        self.assertTrue(all(10 < math.degrees(a) < 20 for a in best.a), best.a)
        self.assertAlmostEqual(best.r_w, b.r_w[0], places=4)  # smaller wheels accelerate more

    def test_heavy_motors_do_not_fit(self):
        spec = O.DesignSpec.from_yaml("motors: ['maxon EC 90 flat 90 W 24 V (323772)']")
        self.assertEqual(O.optimize(spec), [])


class DesignCliTest(unittest.TestCase):

    def test_report_fast(self):
        with tempfile.TemporaryDirectory() as d:
            code, _out, err = _run("design", "report", "--fast", "--out", d)
            self.assertEqual(code, 0, err)
            rec = json.loads((Path(d) / "design.json").read_text())
            for k in ("best_accel_roller_angle_deg", "best_power_roller_angle_deg",
                      "equal_power_roller_angle_deg", "ordering_dvx_gain_percent",
                      "central_wheel_gain_percent", "accel_set_volume"):
                self.assertIn(k, rec)
            self.assertEqual(set(rec["best_accel_roller_angle_deg"]),
                             {"3: a,-a,a", "3: a,a,-a", "4: a,-a,a,-a", "4: a,-a,-a,a"})
            self.assertEqual(set(rec["accel_set_volume"]), {"least_squares", "maximal"})
            for f in rec["files"]:
                self.assertTrue((Path(d) / f).is_file(), f)
            self.assertEqual(len([f for f in rec["files"] if f.endswith(".png")]), 9)
            self.assertIn("accel_sets.html", rec["files"])  # the meshcat view of Figs 3.5-3.6

    def test_errors_are_one_line(self):
        with tempfile.TemporaryDirectory() as d:
            spec = Path(d) / "bad.yaml"
            spec.write_text("weights: {torque_margin: 2}\n")
            for argv, what in ((("design", "optimize", str(spec), "--out", f"{d}/o"),
                                "weights.torque_margin"),
                               (("design", "optimize", f"{d}/missing.yaml", "--out", f"{d}/o"),
                                "no such file"),
                               (("design", "report", "--params", f"{d}/missing.yaml", "--out",
                                 f"{d}/o"), "no such file"),
                               (("design", "frobnicate"), "invalid choice")):
                with self.subTest(argv=argv):
                    code, _out, err = _run(*argv)
                    self.assertEqual(code, 2)
                    self.assertEqual(len(err.strip().splitlines()), 1, err)
                    self.assertIn(what, err)
            self.assertFalse((Path(d) / "o").exists())


if __name__ == "__main__":
    unittest.main()


class ParetoAndInterruptTest(unittest.TestCase):

    def test_mark_dominated(self):
        rows = [{"accel_volume": 10.0, "cruise_power": 2.0},
                {"accel_volume": 20.0, "cruise_power": 3.0},
                {"accel_volume": 15.0, "cruise_power": 3.5},   # worse than the second
                {"accel_volume": 10.0, "cruise_power": 2.5}]   # worse than the first
        O.mark_dominated(rows, ("accel_volume", "cruise_power"))
        self.assertEqual([r["dominated"] for r in rows], [False, False, True, True])

    def test_interrupt_keeps_what_finished(self):
        spec = O.DesignSpec.from_yaml(f"motors: ['{PROTO_MOTOR}', 'thesis 3.3.7 smaller motor "
                                      "(hypothetical)']\nstarts: 1")
        status = {}
        done = []

        def progress(name):
            done.append(name)
            status["interrupted"] = True  # as the SIGINT handler does
        results = O.optimize(spec, progress=progress, status=status)
        self.assertEqual(done, [PROTO_MOTOR])
        self.assertEqual([r.motor for r in results], [PROTO_MOTOR])
