"""Campaign specs, per-run draws, the ledger and the report's statistics
(pure: no simulation), and the command line's one-line errors."""

import contextlib
import io
import json
import math
import tempfile
import unittest
from pathlib import Path

from cmd_drake.campaign.draws import draw_run, judge, scenario_for_run
from cmd_drake.campaign.report import wilson_interval
from cmd_drake.campaign.spec import CampaignError, load_campaign
from cmd_drake.campaign.store import Ledger, dumps_record, flatten
from cmd_drake.cli import main

REPO = Path(__file__).resolve().parents[1]
ROBUSTNESS = REPO / "diagrams" / "campaigns" / "balance_robustness.yaml"
BALANCE = REPO / "diagrams" / "balance.yaml"
BALANCE_EKF = REPO / "diagrams" / "balance_ekf.yaml"


def write_spec(folder: Path, text: str, name="spec.yaml") -> Path:
    path = Path(folder) / name
    path.write_text(text)
    return path


def run_cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


class SpecTest(unittest.TestCase):

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def spec(self, body: str, base=BALANCE):
        return write_spec(self.dir, f"name: t\nbase: {base}\n{body}")

    def error(self, body: str, base=BALANCE) -> str:
        with self.assertRaises(CampaignError) as cm:
            load_campaign(self.spec(body, base))
        message = str(cm.exception)
        self.assertNotIn("\n", message)
        return message

    def test_the_balance_robustness_campaign_loads(self):
        spec = load_campaign(ROBUSTNESS)
        self.assertEqual(spec.runs, 1000)
        self.assertEqual(spec.mismatch.apply_to, "plant")
        self.assertEqual(set(spec.mismatch.relative), {"m_p", "h_p", "I_pbx", "I_pby", "I_pbz",
                                                       "k_vw", "k_vr", "k_rw", "r_w"})
        self.assertTrue(all(v == 0.2 for v in spec.mismatch.relative.values()))
        self.assertEqual(spec.initial_state["theta_p"].to_json(), [-0.4, 0.4])
        self.assertEqual(spec.base_scenario().estimator.type, "ekf")
        self.assertEqual(load_campaign(ROBUSTNESS, runs=5).runs, 5)
        # The run count, the report options and the description are not part of
        # what decides a record: a larger --runs extends the same campaign.
        self.assertEqual(load_campaign(ROBUSTNESS, runs=5).identity(), spec.identity())

    def test_identity_follows_what_decides_the_records(self):
        a = load_campaign(self.spec("seed: 1\n"))
        b = load_campaign(self.spec("seed: 2\n"))
        c = load_campaign(self.spec("seed: 1\nruns: 7\nreport: {worst: 3}\n"))
        self.assertNotEqual(a.identity(), b.identity())
        self.assertEqual(a.identity(), c.identity())

    def test_bad_push_fields_give_one_line_errors(self):
        cases = {
            "pushes:\n  - {time_s: 1, force_n: [1, 2, 3]}\n": "pushes[0].force_n: must be 2 ranges",
            "pushes:\n  - {probability: 1}\n": "pushes[0].time_s: missing",
            "pushes:\n  - {time_s: 1, speed: 2}\n": "pushes[0].speed: unknown field",
            "pushes:\n  - {time_s: 1, duration_s: 0}\n": "pushes[0].duration_s: must be > 0",
            "pushes:\n  - {time_s: [-1, 1]}\n": "pushes[0].time_s[0]: must be >= 0",
            "pushes:\n  - {time_s: 1, force_n: [0, 1], magnitude_n: 3}\n": "not both",
            "pushes:\n  - {time_s: 1, direction_rad: 1}\n": "direction_rad: needs magnitude_n",
            "pushes:\n  - {time_s: 1, magnitude_n: [-1, 2]}\n": "magnitude_n[0]: must be >= 0",
            "pushes:\n  - {time_s: 1, height_m: [0.2, 0.1]}\n": "height_m: low must be <= high",
            "pushes:\n  - {time_s: 1, probability: 2}\n": "probability: must be <= 1",
            "pushes:\n  - {time_s: 99}\n": "pushes[0].time_s: starts at or after the base's "
                                             "duration",
            "pushes:\n  - {time_s: [1, 2]}\n  - {time_s: [2, 3]}\n":
                "pushes[1]: its window [2, 3.1) s can overlap pushes[0]'s",
            "pushes: {time_s: 1}\n": "pushes: must be a list",
        }
        for text, expected in cases.items():
            with self.subTest(text=text):
                message = self.error(text)
                self.assertIn(expected, message)
                self.assertEqual(len(message.splitlines()), 1)
        load_campaign(self.spec("pushes: []\n"))        # empty: fine
        spec = load_campaign(self.spec("pushes:\n  - {time_s: [1, 2], magnitude_n: [5, 10]}\n"))
        self.assertEqual(spec.pushes[0].magnitude_n.to_json(), [5.0, 10.0])

    def test_bad_fields_name_the_field_and_the_reason(self):
        cases = {
            "runs: 0\n": "runs: must be in [1, inf), got 0",
            "colour: red\n": ".colour: unknown field",
            "initial_state: {lean: [0, 1]}\n": "initial_state.lean: unknown field",
            "initial_state: {theta_p: [0.3, 0.1]}\n": "initial_state.theta_p: low must be <= high",
            "initial_state: {theta_p: [-2, 2]}\n": "initial_state.theta_p: the range reaches "
                                                   "the base's upright_limit_rad",
            "initial_state: {vy: [0, '1']}\n": "initial_state.vy[1]: must be a finite number",
            "mismatch: {relative: {m_p: 1.0}}\n": "mismatch.relative.m_p: must be < 1",
            "mismatch: {relative: {mass: 0.1}}\n": "mismatch.relative.mass: unknown field",
            "mismatch: {apply_to: both}\n": "mismatch.apply_to: must be plant or model",
            "vary: {controller.Rx: [1, 2]}\n": "vary.controller.Rx: controller.Rx: unknown field",
            "vary: {initial_state: [1, 2]}\n": "vary.initial_state: set it in the "
                                               "initial_state section",
            "success: {max: {speed: 1}}\n": "success.max.speed: unknown field",
            "success: {upright: 1}\n": "success.upright: must be true or false",
            "success: {settle_s: -1}\n": "success.settle_s: must be >= 0",
            "overrides: [estimator=ekf]\n"
            "success: {settle_s: 10, max: {rms_theta_p_estimate_error_settled_rad: 1}}\n":
                "success.settle_s: must be below the base's duration (10 s) to judge "
                "rms_theta_p_estimate_error_settled_rad",
            "random_seed: often\n": "random_seed: must be per_run or an integer",
            "report: {plane: [theta_p, theta_p]}\n": "report.plane: must be two different",
            "overrides: [duration=-1]\n": "base: scenario: duration: must be positive",
            "faults:\n  - fault: {type: encoder_dropout}\n    start_s: [1, 2]\n":
                "faults: the base scenario has no estimator",
        }
        for body, expected in cases.items():
            with self.subTest(body=body):
                message = self.error(body)
                self.assertIn(expected, message)
                self.assertTrue(message.startswith(str(self.dir / "spec.yaml") + ": "), message)

    def test_fault_templates_are_checked_as_sensor_faults(self):
        self.assertIn("faults[0].fault.type: must be one of",
                      self.error("faults:\n  - fault: {type: melt}\n    start_s: 1\n",
                                 base=BALANCE_EKF))
        self.assertIn("faults[0].start_s: missing",
                      self.error("faults:\n  - fault: {type: stuck, sensor: gyroscope}\n",
                                 base=BALANCE_EKF))
        self.assertIn("faults[0].fault.channels: index 7 out of range for encoders",
                      self.error("faults:\n  - fault: {type: encoder_dropout, channels: [7]}\n"
                                 "    start_s: 1\n", base=BALANCE_EKF))

    def test_missing_files_and_bad_yaml(self):
        self.assertIn("no such file", str(self._raises(self.dir / "nope.yaml")))
        bad = write_spec(self.dir, "name: [unclosed\n", "bad.yaml")
        self.assertIn("not valid YAML", str(self._raises(bad)))
        nobase = write_spec(self.dir, "name: t\nbase: missing.yaml\n", "nobase.yaml")
        self.assertIn("base: ", str(self._raises(nobase)))
        self.assertIn("no such file", str(self._raises(nobase)))

    def _raises(self, path):
        with self.assertRaises(CampaignError) as cm:
            load_campaign(path)
        return cm.exception


class DrawTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        d = Path(cls.tmp.name)
        cls.spec = load_campaign(write_spec(d, f"""
name: draws
base: {BALANCE_EKF}
seed: 7
initial_state: {{theta_p: [-0.4, 0.4], vy: [-1, 1], dphi: 0.25}}
mismatch: {{apply_to: plant, relative: {{m_p: 0.2, r_w: 0.1}}}}
faults:
  - fault: {{type: gyro_bias_step}}
    probability: 0.5
    start_s: [1, 3]
    magnitude: [-0.05, 0.05]
"""))
        cls.more = load_campaign(write_spec(d, f"""
name: draws
base: {BALANCE_EKF}
seed: 7
initial_state: {{theta_p: [-0.4, 0.4], vy: [-1, 1], dphi: 0.25, vx: [-1, 1]}}
mismatch: {{apply_to: model, relative: {{m_p: 0.2, r_w: 0.1, h_p: 0.2}}}}
vary: {{controller.R: [2, 8]}}
""", "more.yaml"))

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_run_k_depends_on_the_seed_and_k_only(self):
        a, b = draw_run(self.spec, 12), draw_run(self.spec, 12)
        self.assertEqual(a, b)
        self.assertNotEqual(draw_run(self.spec, 13).initial_state, a.initial_state)
        # Varying more quantities leaves the common ones as they were.
        c = draw_run(self.more, 12)
        self.assertEqual(c.initial_state["theta_p"], a.initial_state["theta_p"])
        self.assertEqual(c.mismatch["m_p"], a.mismatch["m_p"])
        self.assertEqual(c.random_seed, a.random_seed)
        self.assertEqual(a.initial_state["dphi"], 0.25)

    def test_draws_stay_in_their_ranges(self):
        seeds = set()
        faults = 0
        for k in range(300):
            d = draw_run(self.spec, k)
            self.assertLessEqual(abs(d.initial_state["theta_p"]), 0.4)
            self.assertLessEqual(abs(d.initial_state["vy"]), 1.0)
            self.assertLessEqual(abs(d.mismatch["m_p"] - 1), 0.2)
            self.assertLessEqual(abs(d.mismatch["r_w"] - 1), 0.1)
            for f in d.faults:
                self.assertTrue(1 <= f["start_s"] <= 3 and abs(f["magnitude"]) <= 0.05)
            faults += len(d.faults)
            seeds.add(d.random_seed)
        self.assertEqual(len(seeds), 300)
        self.assertTrue(110 < faults < 190, faults)      # probability 0.5 of 300

    def test_the_scenario_of_a_run(self):
        base = self.spec.base_scenario()
        d = draw_run(self.spec, 3)
        d.faults = d.faults or [{"type": "gyro_bias_step", "start_s": 2.0}]
        s = scenario_for_run(self.spec, d, base)
        self.assertEqual(s.initial_state[3], d.initial_state["theta_p"])
        self.assertEqual(s.initial_state[5], d.initial_state["vy"])
        self.assertEqual(s.initial_state[6], 0.25)
        # apply_to plant: the physics scaled, the model-based parts at the nominal.
        self.assertAlmostEqual(s.plant.m_p, base.plant.m_p * d.mismatch["m_p"], places=15)
        self.assertAlmostEqual(s.plant.r_w, base.plant.r_w * d.mismatch["r_w"], places=15)
        self.assertEqual(s.model_params.m_p, base.plant.m_p)
        self.assertEqual(s.plant.h_p, base.plant.h_p)
        self.assertEqual(s.random_seed, d.random_seed)
        self.assertEqual([f.start_s for f in s.estimator.faults], [f["start_s"] for f in d.faults])
        # apply_to model: the other way round.
        m = scenario_for_run(self.more, draw_run(self.more, 3), base)
        dm = draw_run(self.more, 3)
        self.assertEqual(m.plant.m_p, base.plant.m_p)
        self.assertAlmostEqual(m.model_params.h_p, base.plant.h_p * dm.mismatch["h_p"],
                               places=15)
        self.assertEqual(m.controller.R, dm.vary["controller.R"])

    def test_status_from_the_metrics(self):
        spec = load_campaign(ROBUSTNESS)
        ok = {"upright": True, "final_position_error_m": 0.01, "final_abs_theta_p_rad": 0.001,
              "max_abs_theta_p_rad": 0.3, "rms_theta_p_estimate_error_rad": 0.001,
              "rms_theta_p_estimate_error_settled_rad": 0.001}
        self.assertEqual(judge(spec, ok), ("ok", []))
        # the lean estimate is judged after the transient (settle_s), not from 1 s
        self.assertEqual(judge(spec, dict(ok, rms_theta_p_estimate_error_rad=0.02)), ("ok", []))
        self.assertEqual(judge(spec, dict(ok, rms_theta_p_estimate_error_settled_rad=0.006))[0],
                         "limit_violated")
        self.assertEqual(judge(spec, dict(ok, upright=False, fell_at_s=1.25)),
                         ("fell", ["fell at 1.250 s"]))
        status, why = judge(spec, dict(ok, final_position_error_m=3.0))
        self.assertEqual(status, "limit_violated")
        self.assertEqual(len(why), 1)
        self.assertIn("final_position_error_m = 3 > 0.25", why[0])
        self.assertEqual(judge(spec, dict(ok, final_position_error_m=None))[0], "limit_violated")


class StatisticsAndLedgerTest(unittest.TestCase):

    def test_wilson_interval(self):
        # Reference values (Wilson 1927; e.g. Newcombe 1998, Table I).
        lo, hi = wilson_interval(0, 10)
        self.assertAlmostEqual(lo, 0.0, places=12)
        self.assertAlmostEqual(hi, 0.2775, places=4)
        lo, hi = wilson_interval(5, 10)
        self.assertAlmostEqual(lo, 0.2366, places=4)
        self.assertAlmostEqual(hi, 0.7634, places=4)
        lo, hi = wilson_interval(81, 263)
        self.assertAlmostEqual(lo, 0.2553, places=4)
        self.assertAlmostEqual(hi, 0.3662, places=4)
        self.assertEqual(wilson_interval(0, 0), (0.0, 1.0))

    def test_a_torn_last_line_is_dropped_and_cut_off(self):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "results.jsonl"
            lines = [dumps_record({"run": k, "status": "ok"}) for k in range(3)]
            path.write_text("\n".join(lines) + "\n" + lines[0][:-5].replace('"run": 0',
                                                                           '"run": 9'))
            ledger = Ledger(Path(d))
            self.assertEqual(sorted(ledger.records), [0, 1, 2])
            self.assertTrue(ledger.torn)
            ledger.open().append({"run": 3, "status": "ok"})
            ledger.append({"run": 3, "status": "ok"})     # never twice
            ledger.close()
            self.assertEqual([json.loads(x)["run"] for x in path.read_text().splitlines()],
                             [0, 1, 2, 3])

    def test_a_damaged_line_is_refused(self):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "results.jsonl"
            path.write_text('{"run": 0}\nnot json\n{"run": 1}\n')
            with self.assertRaises(CampaignError) as cm:
                Ledger(Path(d))
            self.assertIn("results.jsonl line 2: not a run record", str(cm.exception))

    def test_records_flatten_to_one_type_per_column(self):
        row = flatten({"run": 1, "params": {"initial_state": {"theta_p": 0.1}, "faults": []},
                       "metrics": {"final_state": [0.0, None], "saturated_steps": 3,
                                   "max_abs_tau_Nm": 1}, "violations": ["a"]})
        self.assertEqual(row["params.initial_state.theta_p"], 0.1)
        self.assertEqual(row["params.faults"], "[]")
        self.assertEqual(row["metrics.final_state"], [0.0, None])
        self.assertEqual(row["metrics.max_abs_tau_Nm"], 1.0)
        self.assertIsInstance(row["metrics.max_abs_tau_Nm"], float)
        self.assertEqual(row["violations"], '["a"]')
        self.assertTrue(math.isnan(json.loads(dumps_record({"run": 0, "x": float("nan")}))
                                   ["x"] or float("nan")))


class ProgressTest(unittest.TestCase):

    def _feed(self, enabled):
        from cmd_drake.campaign.execute import Progress
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            bar = Progress(10, "p", enabled=enabled)
            for k in range(10):
                bar.update({"run": k, "status": ("fell" if k == 3 else "error" if k == 5
                                                 else "ok")})
            bar.close()
        return err.getvalue()

    def test_runs_done_failures_and_eta(self):
        log = self._feed(False)          # not a terminal: one line per tenth
        lines = log.strip().splitlines()
        self.assertEqual(len(lines), 10)
        self.assertRegex(lines[-1], r"^p: 10/10 runs, failed 2 \(fell 1, limit 0, error 1\), "
                                    r"\d+ s, ETA 0 s$")
        bar = self._feed(True)           # the tqdm bar
        self.assertIn("10/10", bar)
        self.assertIn("failed 2 (fell 1, limit 0, error 1)", bar)


class CampaignCliErrorTest(unittest.TestCase):
    """Bad input: one line, exit 2, no traceback, nothing written."""

    def test_bad_flags_and_specs(self):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "out"
            pushes = write_spec(Path(d), f"name: t\nbase: {BALANCE}\npushes: [{{time_s: -1}}]\n")
            cases = [
                (["--runs", "0"], "--runs: must be a positive integer"),
                (["--workers", "x"], "--workers: must be a positive integer"),
                (["--only", "-1"], "--only: must be a run index"),
                (["--scheduler", "localhost"], "--scheduler: must be tcp://host:port"),
                (["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
                 "--workers: the cluster's workers run the campaign"),
                (["--only", "3", "--workers", "2"], "--workers: --only k reruns one run"),
                (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler tcp://127.0.0.1:1: cannot "
                                                       "connect"),
            ]
            for extra, expected in cases:
                with self.subTest(extra=extra):
                    code, stdout, err = run_cli("campaign", ROBUSTNESS, "--out", out, *extra)
                    self.assertEqual(code, 2)
                    self.assertEqual(len(err.strip().splitlines()), 1, err)
                    self.assertIn(expected, err)
                    self.assertNotIn("Traceback", err)
                    self.assertFalse(out.exists())
            code, _, err = run_cli("campaign", pushes, "--out", out)
            self.assertEqual(code, 2)
            self.assertIn("pushes[0].time_s[0]: must be >= 0", err)
            self.assertFalse(out.exists())
            code, _, err = run_cli("campaign", ROBUSTNESS, "--out", pushes)
            self.assertEqual(code, 2)
            self.assertIn("--out", err)


if __name__ == "__main__":
    unittest.main()


class ReportPathTest(unittest.TestCase):
    """A report names its base scenario relative to the working directory (a
    committed report then names no machine's folders)."""

    def test_inside_the_working_directory_is_relative(self):
        import os

        from cmd_drake.fileio import shown_path
        inside = Path(os.getcwd()) / "diagrams" / "balance_ekf.yaml"
        self.assertEqual(shown_path(inside), os.path.join("diagrams", "balance_ekf.yaml"))
        outside = Path(os.getcwd()).parent / "elsewhere" / "b.yaml"
        self.assertEqual(shown_path(outside), str(outside))
