"""The measured controller comparison (`cmd_drake.campaign.compare`, issue 11 item 5):
its metrics, its spec checks, and a tiny comparison (2 controllers x 2 tasks x 2
runs) run, checked and resumed."""

import csv
import io
import math
import tempfile
import unittest
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from unittest import mock

import numpy as np

from cmd_drake import metrics
from cmd_drake.campaign.compare_report import rank_values
from cmd_drake.campaign.spec import CampaignError

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "diagrams" / "campaigns" / "comparison"

TINY = f"""
name: tiny
runs: 2
seed: 5
controllers:
  lqr: {{label: LQR}}
  mpc: {{label: MPC, thesis: MPC}}
tasks:
  step:
    label: short step
    scenario: {SCENARIOS}/{{controller}}_point_to_point.yaml
    campaign:
      overrides: ["duration=1.5"]
      success: {{upright: true, max: {{final_position_error_m: 0.5}}}}
  lean:
    label: random lean
    scenario: {SCENARIOS}/{{controller}}_point_to_point.yaml
    campaign:
      overrides: ["duration=1.5"]
      initial_state: {{theta_p: [-0.1, 0.1]}}
      success: {{upright: true, max: {{final_position_error_m: 0.02}}}}
  gap:
    label: gap
    scenario: {SCENARIOS}/{{controller}}_gap.yaml
    not_applicable: {{lqr: no path, mpc: not in the tiny test}}
  push:
    label: push
    pending: no disturbance input yet
table:
  - {{criterion: Aggressiveness, metric: time_to_goal_1cm_s, task: step, better: lower,
     thesis: {{mpc: 1}}}}
  - {{criterion: Power, metric: energy_tau2_Nm2s, task: step, better: lower}}
  - {{criterion: Safety, metric: success_rate, task: [step, lean, push], better: higher}}
  - {{criterion: Map Navigation, metric: success_rate, task: [gap], better: higher}}
"""


class TestLogMetrics(unittest.TestCase):
    def test_time_to_goal_and_overshoot(self):
        t = np.linspace(0.0, 4.0, 401)
        y = 1.0 - np.exp(-2.0 * t) * np.cos(3.0 * t)       # overshoots, then settles
        p = np.column_stack([np.zeros_like(t), y])
        t_in = metrics.time_to_goal(t, p, [0.0, 1.0])
        err = np.abs(y - 1.0)
        self.assertTrue(np.all(err[t >= t_in] <= 0.01))
        self.assertGreater(err[np.searchsorted(t, t_in) - 1], 0.01)
        self.assertAlmostEqual(metrics.overshoot(p, p[0], [0.0, 1.0]), float(np.max(y) - 1.0))
        self.assertIsNone(metrics.time_to_goal(t, p, [0.0, 2.0]))
        self.assertEqual(metrics.overshoot(p, [0.0, 1.0], [0.0, 1.0]), 0.0)

    def test_energy_of_held_torques(self):
        tt = np.array([0.0, 0.5, 1.0])
        tau = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
        # 1 * 0.5 + 4 * 0.5 + 9 * (2 - 1)
        self.assertAlmostEqual(metrics.energy(tt, tau, 2.0), 11.5)

    def test_rms_jerk_of_a_cubic(self):
        t = np.linspace(0.0, 1.0, 101)
        x = np.zeros((t.size, 8))
        x[:, 2] = 0.7                       # any yaw: the jerk is of the world-frame motion
        vw = 3.0 * t ** 2                   # y = t^3 in the world frame: jerk 6
        x[:, 4] = np.sin(0.7) * vw          # body (vx, vy) = R(phi)^T (0, vw)
        x[:, 5] = np.cos(0.7) * vw
        self.assertAlmostEqual(metrics.rms_jerk(t, x), 6.0, places=6)
        self.assertIsNone(metrics.rms_jerk(t[:2], x[:2]))

    def test_constraint_violation_time(self):
        t = np.arange(0.0, 1.01, 0.1)
        x = np.zeros((t.size, 8))
        x[3:5, 3] = 0.31                    # two samples over the lean limit: 0.2 s
        x[7, 5] = -1.5                      # one over the speed limit: 0.1 s
        self.assertAlmostEqual(metrics.constraint_violation_time(t, x), 0.3)

    def test_update_times(self):
        s = metrics.update_time_summary([1.0, 2.0, 3.0])
        self.assertEqual(s["control_update_median_s"], 2.0)
        self.assertAlmostEqual(s["control_update_p99_s"], 2.98)
        self.assertEqual(metrics.update_time_summary([]), {})

    def test_ranks(self):
        self.assertEqual(rank_values({"a": 2.0, "b": 1.0, "c": 2.0, "d": None}, "lower"),
                         {"a": 2, "b": 1, "c": 2})
        self.assertEqual(rank_values({"a": math.inf, "b": 3.0}, "lower"), {"a": 2, "b": 1})
        self.assertEqual(rank_values({"a": 0.5, "b": 1.0}, "higher"), {"a": 2, "b": 1})


def _record(k, status="ok", **values):
    timing = {key: values.pop(key) for key in list(values) if key.startswith("control_update")}
    return {"run": k, "status": status, "metrics": {} if status == "error" else values,
            "timing": timing}


class TestPairedTests(unittest.TestCase):
    """compare_report's pairing of two cells' records by run index (no simulation)."""

    def test_success_pairs_pool_the_tasks_by_run_index(self):
        from cmd_drake import significance
        from cmd_drake.campaign.compare_report import paired_test
        first = {"a": [_record(k) for k in range(6)],
                 "b": [_record(k, "fell" if k < 2 else "ok") for k in range(4)]}
        second = {"a": [_record(k, "fell" if k < 3 else "ok") for k in range(6)]
                  + [_record(6, "fell")],                      # run 6 has no partner
                  # listed in another order: paired by run index, not by position
                  "b": [_record(k, "fell" if k == 0 else "ok") for k in reversed(range(4))]}
        t = paired_test("success_rate", ["a", "b"], first, second)
        self.assertEqual((t.test, t.pairs, t.only_first, t.only_second), ("mcnemar", 10, 3, 1))
        self.assertEqual(t.p, significance.mcnemar_exact(3, 1))
        # an error run is a failure, paired like any other
        first["b"][3] = _record(3, "error")
        t = paired_test("success_rate", ["a", "b"], first, second)
        self.assertEqual((t.only_first, t.only_second), (3, 2))

    def test_metric_pairs_where_both_have_a_value(self):
        from cmd_drake import significance
        from cmd_drake.campaign.compare_report import paired_test
        first = {"t": [_record(0, time_to_goal_1cm_s=2.0), _record(1, time_to_goal_1cm_s=2.5),
                       _record(2, "error"), _record(3, "fell", other=1.0),   # never arrived
                       _record(4, time_to_goal_1cm_s=3.0), _record(5, time_to_goal_1cm_s=2.2)]}
        second = {"t": [_record(0, time_to_goal_1cm_s=2.4), _record(1, time_to_goal_1cm_s=2.4),
                        _record(2, time_to_goal_1cm_s=2.0), _record(3, time_to_goal_1cm_s=2.1),
                        _record(5, time_to_goal_1cm_s=2.9)]}             # no run 4
        t = paired_test("time_to_goal_1cm_s", ["t"], first, second)
        ref = significance.wilcoxon_paired([2.0, 2.5, math.inf, 2.2], [2.4, 2.4, 2.1, 2.9])
        self.assertEqual((t.test, t.pairs), ("wilcoxon", 4))
        self.assertEqual(t.p, ref.p)
        self.assertEqual(t.statistic, ref.statistic)
        # a timing is read from the record's timing
        first = {"t": [_record(k, control_update_median_s=1e-6 * (k + 1)) for k in range(8)]}
        second = {"t": [_record(k, control_update_median_s=2e-6 * (k + 1)) for k in range(8)]}
        t = paired_test("control_update_median_s", ["t"], first, second)
        self.assertEqual((t.pairs, t.nonzero, t.statistic), (8, 8, 0.0))
        self.assertAlmostEqual(t.p, 2 / 2 ** 8)

    def test_row_tests_adjust_over_the_row_and_name_the_next(self):
        from cmd_drake import significance
        from cmd_drake.campaign.compare_report import row_tests
        rng = np.random.default_rng(5)
        base = rng.uniform(1.0, 2.0, 30)
        shift = {"x": 0.0, "y": 0.002, "z": 0.5}
        records = {c: {"t": [_record(k, energy_tau2_Nm2s=float(base[k] + s
                                                              + 0.01 * rng.normal()))
                             for k in range(30)]}
                   for c, s in shift.items()}
        values = {"x": 1.5, "y": 1.502, "z": 2.0, "n": None}
        records["n"] = {}
        out = row_tests("energy_tau2_Nm2s", ["t"], "lower", values, records)
        self.assertEqual(set(out["tests"]), {("x", "y"), ("x", "z"), ("y", "z")})
        raw = [out["tests"][p][0].p for p in (("x", "y"), ("x", "z"), ("y", "z"))]
        self.assertEqual([out["tests"][p][1] for p in (("x", "y"), ("x", "z"), ("y", "z"))],
                         significance.holm(raw))
        self.assertEqual(out["order"], ["x", "y", "z"])
        self.assertEqual(out["ranks"], {"x": 1, "y": 1, "z": 3})    # x, y: noise apart
        self.assertEqual(out["next"]["x"][0], "y")
        self.assertGreater(out["next"]["x"][1], 0.05)
        self.assertEqual(out["next"]["y"], ("z", out["tests"][("y", "z")][1]))
        self.assertIsNone(out["next"]["z"])


class TestSpecErrors(unittest.TestCase):
    def _error(self, text):
        from cmd_drake.campaign.compare import load_comparison
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "c.yaml"
            path.write_text(text)
            with self.assertRaises(CampaignError) as cm:
                load_comparison(path)
        message = str(cm.exception)
        self.assertNotIn("\n", message)
        self.assertTrue(message.startswith(str(path)), message)
        return message

    def test_bad_fields_name_the_field(self):
        self.assertIn("colour: unknown field", self._error(TINY + "colour: red\n"))
        self.assertIn("table[0].metric", self._error(TINY.replace(
            "metric: time_to_goal_1cm_s", "metric: speed")))
        self.assertIn("tasks.gap.not_applicable.pfl", self._error(TINY.replace(
            "lqr: no path", "pfl: no path")))
        self.assertIn("tasks.step (controller lqr): initial_state.yaw", self._error(TINY.replace(
            'overrides: ["duration=1.5"]\n      success: {upright: true, max: '
            '{final_position_error_m: 0.5}}',
            'overrides: ["duration=1.5"]\n      initial_state: {yaw: 1.0}', 1)))


class TestTinyComparison(unittest.TestCase):
    """2 controllers x 2 tasks x 2 runs in this process, then resumed."""

    @classmethod
    def setUpClass(cls):
        import argparse

        from cmd_drake.campaign.compare_command import add_parser, run
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dir = Path(cls.tmp.name)
        (cls.dir / "tiny.yaml").write_text(TINY)
        parser = argparse.ArgumentParser()
        add_parser(parser.add_subparsers(dest="command"))
        cls.args = parser.parse_args(["compare", str(cls.dir / "tiny.yaml"), "--out",
                                      str(cls.dir / "out"), "--workers", "1"])
        cls.compare = staticmethod(run)
        with redirect_stdout(io.StringIO()) as out, redirect_stderr(io.StringIO()):
            cls.status = run(cls.args)
        cls.stdout = out.getvalue()

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def _rows(self):
        with open(self.dir / "out" / "comparison.csv") as f:
            return list(csv.DictReader(f))

    def test_outputs_have_a_row_per_controller_and_task(self):
        self.assertEqual(self.status, 0)
        rows = self._rows()
        self.assertEqual({(r["controller"], r["task"]) for r in rows},
                         {(c, t) for c in ("lqr", "mpc") for t in ("step", "lean", "gap", "push")})
        for r in rows:
            if r["task"] in ("step", "lean"):
                self.assertEqual(r["status"], "run")
                self.assertEqual(int(r["runs"]), 2)
                self.assertEqual(int(r["ok"]) + int(r["fell"]) + int(r["limit_violated"])
                                 + int(r["error"]), 2)
                self.assertEqual(int(r["error"]), 0, r)
                for col in ("energy_tau2_Nm2s", "peak_torque_Nm", "rms_jerk_mps3",
                            "compute_median_s", "compute_p99_s"):
                    self.assertGreater(float(r[col]), 0.0, col)
                self.assertTrue((self.dir / "out" / r["campaign"]).is_file())
            else:
                self.assertEqual(r["status"], "n/a" if r["task"] == "gap" else "pending")
                self.assertTrue(r["reason"])
        md = (self.dir / "out" / "comparison.md").read_text()
        self.assertIn("## Table 8.1, measured", md)
        self.assertIn("n/a: no path", md)
        self.assertIn("push pending: no disturbance input yet", md)
        self.assertIn("(thesis 1)", md)
        self.assertIn("pending: no disturbance input yet", self.stdout)
        self.assertTrue((self.dir / "out" / "step" / "mpc" / "spec.yaml").is_file())
        self.assertTrue((self.dir / "out" / "step" / "mpc" / "report.md").is_file())

    def test_ranks_follow_the_numbers(self):
        from cmd_drake.campaign.compare import load_comparison
        from cmd_drake.campaign.compare_report import table_8_1
        rows = {(r["controller"], r["task"]): r for r in self._rows()}
        with redirect_stdout(io.StringIO()):
            comparison = load_comparison(self.dir / "tiny.yaml")
        from cmd_drake.campaign.compare_report import cell_stats
        from cmd_drake.campaign.store import Ledger
        stats = {(c.task, c.controller): cell_stats(list(Ledger(c.folder(self.dir / "out"))
                                                         .records.values()))
                 for c in comparison.cells if c.status == "run"}
        table = table_8_1(comparison, stats)
        energy = table[1]["cells"]
        e = {c: float(rows[(c, "step")]["energy_tau2_Nm2s"]) for c in ("lqr", "mpc")}
        best = min(e, key=e.get)
        self.assertEqual(energy[best]["rank"], 1)
        self.assertEqual(energy[max(e, key=e.get)]["rank"], 2 if e["lqr"] != e["mpc"] else 1)
        safety = table[2]["cells"]
        pooled = {c: (int(rows[(c, "step")]["ok"]) + int(rows[(c, "lean")]["ok"])) / 4
                  for c in ("lqr", "mpc")}
        for c in pooled:
            self.assertAlmostEqual(safety[c]["value"], pooled[c])
            other = "mpc" if c == "lqr" else "lqr"
            self.assertEqual(safety[c]["rank"], 1 if pooled[c] >= pooled[other] else 2)
        self.assertIsNone(table[3]["cells"]["lqr"]["rank"])
        self.assertTrue(table[3]["cells"]["lqr"]["text"].startswith("n/a: no path"))

    def test_rerun_resumes_without_recomputing(self):
        before = (self.dir / "out" / "comparison.csv").read_text()
        ledger = self.dir / "out" / "lean" / "lqr" / "results.jsonl"
        lines = ledger.read_text().splitlines()
        ledger.write_text(lines[0] + "\n")                   # as if run 1 had been lost
        from cmd_drake.campaign import execute
        real = execute.execute_run
        with mock.patch.object(execute, "execute_run", side_effect=real) as calls, \
                redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
            self.assertEqual(self.compare(self.args), 0)
        self.assertEqual(calls.call_count, 1)              # only the lost run
        self.assertEqual(calls.call_args.args[1], 1)
        self.assertEqual(len(ledger.read_text().splitlines()), 2)
        after = self._rows()
        old = list(csv.DictReader(io.StringIO(before)))
        keep = ("controller", "task", "runs", "ok", "success_rate", "energy_tau2_Nm2s")
        self.assertEqual([{k: r[k] for k in keep} for r in after],
                         [{k: r[k] for k in keep} for r in old])



class TestCommittedComparison(unittest.TestCase):
    """The committed measurement (docs/comparison/) is what its ledgers say, and the
    Table 8.1 of the comparison page (docs/api/guide/comparison.md) is the one in
    docs/comparison/comparison.md (no simulation)."""

    DOCS = ROOT / "docs" / "comparison"

    def test_spec_names_existing_scenarios(self):
        from cmd_drake.campaign.compare import _from_dict
        from cmd_drake.fileio import load_yaml
        spec = ROOT / "diagrams" / "campaigns" / "comparison.yaml"
        comparison = _from_dict(load_yaml(spec.read_text()), str(spec))
        for task in comparison.tasks.values():
            for c in comparison.controllers:
                if task.pending or c in task.not_applicable:
                    continue
                path = spec.parent / task.scenario.replace("{controller}", c)
                self.assertTrue(path.is_file(), path)

    def test_csv_and_guide_follow_the_ledgers(self):
        import yaml

        from cmd_drake.campaign.compare_report import cell_stats
        from cmd_drake.campaign.store import Ledger
        with open(self.DOCS / "comparison.csv") as f:
            rows = list(csv.DictReader(f))
        self.assertTrue(rows)
        for r in rows:
            if r["status"] != "run":
                self.assertTrue(r["reason"], r)
                continue
            folder = self.DOCS / r["task"] / r["controller"]
            n = yaml.safe_load((folder / "spec.yaml").read_text())["runs"]
            records = [v for k, v in Ledger(folder).records.items() if k < n]
            st = cell_stats(records)
            self.assertEqual(int(r["runs"]), n)
            self.assertEqual(int(r["ok"]), st["ok"], folder)
            for col, key in (("energy_tau2_Nm2s", "energy_tau2_Nm2s"),
                             ("peak_lean_rad", "max_abs_theta_p_rad"),
                             ("compute_median_s", "control_update_median_s")):
                self.assertAlmostEqual(float(r[col]), st[key], delta=1e-12 * abs(st[key]),
                                       msg=f"{folder} {col}")
        md = (self.DOCS / "comparison.md").read_text()
        table = md[md.index("| criterion | ranked by"):].split("\n\n")[0]
        self.assertIn("differs from", table)       # the ranks of the paired tests
        guide = (ROOT / "docs" / "api" / "guide" / "comparison.md").read_text()
        for line in table.splitlines():
            self.assertIn(line, guide)

    def test_ranks_and_paired_tests_follow_the_ledgers(self):
        """The committed Table 8.1 and its paired tests are what the ledgers give now."""
        from cmd_drake.campaign.compare import load_comparison
        from cmd_drake.campaign.compare_report import cell_stats, markdown
        from cmd_drake.campaign.store import Ledger
        with open(self.DOCS / "comparison.csv") as f:
            runs = {int(r["runs"]) for r in csv.DictReader(f) if r["status"] == "run"}
        self.assertEqual(len(runs), 1, runs)
        spec = ROOT / "diagrams" / "campaigns" / "comparison.yaml"
        with redirect_stdout(io.StringIO()):
            comparison = load_comparison(spec, runs=runs.pop())
        results = {}
        for c in comparison.cells:
            if c.status == "run":
                records = Ledger(c.folder(self.DOCS)).records
                results[(c.task, c.controller)] = [r for k, r in sorted(records.items())
                                                   if k < comparison.runs]
        stats = {key: cell_stats(records) for key, records in results.items()}
        fresh = markdown(comparison, stats, "docs/comparison", results)
        committed = (self.DOCS / "comparison.md").read_text()

        def section(text):
            return text[text.index("## Table 8.1"):text.index("## Every cell")]
        self.assertEqual(section(committed), section(fresh))


if __name__ == "__main__":
    unittest.main()


class TestOneWorkerEngine(unittest.TestCase):
    """``--workers 1`` runs in the calling process only while that process stays
    small: more runs than ``recycle_every`` go to one recycled worker process."""

    def _engine(self, runs, recycle_every):
        from types import SimpleNamespace

        from cmd_drake.campaign import compare
        cell = SimpleNamespace(spec=None, task="t", controller="c")
        opened = [SimpleNamespace(cell=cell, todo=list(range(runs)),
                                  ledger=SimpleNamespace(append=lambda r: None))]
        with mock.patch("cmd_drake.campaign.execute.execute_run",
                        return_value={"status": "ok"}) as here, \
                mock.patch.object(compare, "_run_pool") as pool, \
                mock.patch("cmd_drake.campaign.execute.Progress"):
            compare._execute(opened, runs, "n", 1, None, recycle_every, None)
        return here.call_count, pool.call_count

    def test_few_runs_here_many_in_a_recycled_process(self):
        self.assertEqual(self._engine(3, 200), (3, 0))
        self.assertEqual(self._engine(201, 200), (0, 1))
