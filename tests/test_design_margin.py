"""The co-design's closed-loop torque margin (cmd_drake/design/margin.py,
margin_runs.py): the
margin comes from real closed-loop runs of diagrams/design/margin_track.yaml
(2.2 s, TVLQR on flat outputs), a weaker motor leaves less of it, a fallen or
off-track run is infeasible, and `apply_torque_margin` drops and re-ranks."""

import copy
import math
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.design import margin as M, margin_runs as MR, optimize as O
from cmd_drake.design.motors import load_motors
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters

DESIGN = Path(__file__).resolve().parents[1] / "diagrams" / "design"
PROTO = "maxon EC 45 flat 50 W 24 V (397172)"
WEAK = "maxon EC 45 flat 30 W 24 V (200142)"
TINY = "thesis 3.3.7 smaller motor (hypothetical)"


def _motor(name):
    return next(m for m in load_motors() if m.name == name)


def _layout(motor):
    P = CmdParameters.prototype()
    return O.design_params([1, -1, 1, -1], [math.pi / 4] * 4, P.l, P.r_w, motor)


class MarginTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.spec = M.TorqueMarginSpec()
        cls.scenarios = MR.load_margin_scenarios(cls.spec, DESIGN)

    def test_margin_of_real_runs_and_weaker_motors(self):
        from cmd_drake.runner import run_scenario
        margins = {}
        for name in (PROTO, WEAK, TINY):
            motor = _motor(name)
            params = _layout(motor)
            rec = MR.run_margin(params, motor.torque_limit(5.0), self.scenarios, self.spec)
            margins[name] = rec["torque_margin"]
            self.assertFalse(rec["failed"])
            # the same closed loop run directly: its peak demand defines the margin
            r = run_scenario(MR.margin_scenario(self.scenarios[0], params), replay=False,
                             plots=False)
            peak = float(np.abs(r.torques).max())
            self.assertAlmostEqual(rec["peak_tau_Nm"], peak, places=12)
            self.assertAlmostEqual(rec["torque_margin"], 1 - peak / motor.torque_limit(5.0),
                                   places=12)
            self.assertGreater(peak, 0.05)   # the plan needs real torque
            self.assertLess(rec["runs"][0]["rms_position_error_m"], 0.01)
        # the prototype keeps 47 % of its 0.1845 N m (docs/api/guide/design.md)
        self.assertAlmostEqual(margins[PROTO], 0.468, delta=0.01)
        self.assertLess(margins[WEAK], margins[PROTO])
        self.assertLess(margins[TINY], 0.0)  # 0.05 N m cannot deliver the plan's ~0.09 N m

    def test_the_controller_is_not_saturated(self):
        s = MR.margin_scenario(self.scenarios[0], CmdParameters.prototype())
        self.assertEqual(s.controller.torque_limit, M.UNSATURATED)
        self.assertIsNone(s.model)

    def test_fallen_and_off_track_runs_are_infeasible(self):
        P = CmdParameters.prototype()
        falling = self.scenarios[0].replace(initial_state=[0, 0, 0, 0.3, 0, 0, 0, 3.0],
                                            upright_limit_rad=0.35)
        rec = MR.run_margin(P, 0.1845, [falling], M.TorqueMarginSpec(max_rms_position_error_m=10))
        self.assertFalse(rec["runs"][0]["upright"])
        self.assertTrue(rec["failed"])
        self.assertEqual(rec["torque_margin"], -math.inf)
        self.assertIsNone(M.json_margin(rec["torque_margin"]))
        # a run that cannot be built for the design fails too (the error is kept)
        broken = copy.copy(self.scenarios[0])
        broken.duration = -1.0
        rec = MR.run_margin(P, 0.1845, [broken], self.spec)
        self.assertEqual(rec["torque_margin"], -math.inf)
        self.assertIn("duration", rec["runs"][0]["error"])
        self.assertIsNone(rec["peak_tau_Nm"])
        strict = M.TorqueMarginSpec(max_rms_position_error_m=1e-6)
        rec = MR.run_margin(P, 0.1845, self.scenarios, strict)
        self.assertTrue(rec["runs"][0]["upright"])
        self.assertEqual(rec["torque_margin"], -math.inf)

    def test_filter_and_rerank(self):
        spec = O.DesignSpec.from_yaml(
            f"weights: {{accel_volume: 1.0, torque_margin: 1.0}}\nmotors: ['{PROTO}', '{TINY}']\n"
            "torque_margin: {min_margin: 0.25}")
        results = []
        for name, cost in ((TINY, -5.0), (PROTO, 0.0)):   # the tiny motor "wins" on cost
            P = _layout(_motor(name))
            results.append(O.DesignResult(name, [1, -1, 1, -1], [math.pi / 4] * 4, list(P.l),
                                          P.r_w, {}, cost, True, P))
        ref = MR.apply_torque_margin(spec, results, DESIGN)
        self.assertAlmostEqual(ref["torque_margin"], 0.468, delta=0.01)
        self.assertEqual([r.motor for r in results], [PROTO, TINY])
        self.assertTrue(results[0].margin["feasible"])
        self.assertFalse(results[1].margin["feasible"])
        # same layout and motor as the prototype: no re-ranking term
        self.assertAlmostEqual(results[0].margin["cost"], 0.0, places=9)
        row = results[1].row()
        self.assertLess(row["torque_margin"], 0)
        self.assertFalse(row["margin_feasible"])


class MarginSpecTest(unittest.TestCase):

    def test_spec(self):
        spec = O.DesignSpec.load(DESIGN / "torque_margin.yaml")
        self.assertGreater(spec.weights.torque_margin, 0)
        self.assertEqual(len(MR.load_margin_scenarios(spec.torque_margin, DESIGN)), 1)
        for text, field in {
            "weights: {torque_margin: 1.0}": "weights.torque_margin",
            "torque_margin: {scenarios: []}": "torque_margin.scenarios",
            "torque_margin: {min_margin: 2.0}": "torque_margin.min_margin",
            "torque_margin: {seeds: []}": "torque_margin.seeds",
        }.items():
            with self.subTest(text=text), self.assertRaises(ParameterError) as cm:
                O.DesignSpec.from_yaml(text)
            self.assertIn(field, str(cm.exception))

    def test_missing_base_scenario_is_one_line_before_writing(self):
        from tests.test_design_optimize import _run
        with tempfile.TemporaryDirectory() as d:
            spec = Path(d) / "s.yaml"
            spec.write_text("torque_margin: {scenarios: [nope.yaml]}\n")
            code, _out, err = _run("design", "optimize", str(spec), "--out", f"{d}/o")
            self.assertEqual(code, 2)
            self.assertEqual(len(err.strip().splitlines()), 1, err)
            self.assertIn("torque_margin.scenarios", err)
            self.assertFalse((Path(d) / "o").exists())

    def test_cli_reports_the_margin(self):
        import json

        from tests.test_design_optimize import _run
        with tempfile.TemporaryDirectory() as d:
            spec = Path(d) / "s.yaml"
            spec.write_text(f"motors: ['{PROTO}']\nstarts: 1\nweights: {{torque_margin: 1.0}}\n"
                            f"torque_margin: {{scenarios: [{DESIGN / 'margin_track.yaml'}]}}\n"
                            "pareto: {objectives: [accel_volume, cruise_power], points: 2}\n")
            code, out, err = _run("design", "optimize", str(spec), "--out", f"{d}/o")
            self.assertEqual(code, 0, err)
            self.assertIn("torque margin (closed loop, 1 runs)", out)
            # stderr is not a terminal: plain progress lines, one per tenth of each stage
            self.assertRegex(err, r"(?m)^cmd-drake: design optimize: 1/1 motors \(.+\), [\d.]+ s elapsed$")
            self.assertRegex(err, r"(?m)^cmd-drake: torque margin: 1/1 designs ")
            self.assertRegex(err, r"(?m)^cmd-drake: pareto: 2/2 points ")
            self.assertNotIn("\r", err)
            rec = json.loads((Path(d) / "o" / "design.json").read_text())
            tm = rec["torque_margin"]
            self.assertAlmostEqual(tm["prototype"]["torque_margin"], 0.468, delta=0.01)
            self.assertEqual(tm["best"]["torque_margin"], rec["best"]["torque_margin"])
            self.assertTrue(0 < tm["best"]["torque_margin"] < 1)
            self.assertIn("torque_margin", (Path(d) / "o" / "designs.csv").read_text())
            import csv
            with open(Path(d) / "o" / "pareto.csv") as f:
                rows = list(csv.DictReader(f))
            self.assertEqual(len(rows), 2)
            for row in rows:   # every Pareto point's design tracked the plan
                self.assertTrue(0 < float(row["torque_margin"]) < 1, row)


if __name__ == "__main__":
    unittest.main()
