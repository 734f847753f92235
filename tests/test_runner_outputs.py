"""`cmd_drake.runner.run_scenario`'s output folder: a rerun into the same
``out_dir`` leaves only its own outputs (no stale files of an earlier run) and
never touches files the tool did not write; summaries of references without a
position carry no position error."""

import json
import tempfile
import unittest
from pathlib import Path

from cmd_drake.runner import DIAGRAMS, run_scenario
from cmd_drake.scenario import load_scenario


class StaleOutputsTest(unittest.TestCase):

    def test_rerun_removes_the_previous_runs_files_only(self):
        scenario = load_scenario(DIAGRAMS / "balance.yaml")
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "run"
            first = run_scenario(scenario, out_dir=out, duration=0.05, replay=False, plots=True)
            self.assertIn("states_png", first.files)
            self.assertIn("mcap", first.files)
            (out / "top_view.png").write_bytes(b"stale figure of a trajectory run")
            (out / "notes.txt").write_text("the user's own file")
            (out / "figure.png").write_bytes(b"a png the tool never wrote")
            second = run_scenario(scenario, out_dir=out, duration=0.05, replay=False,
                                  plots=False, mcap=False)
            names = sorted(p.name for p in out.iterdir())
            summary = json.loads((out / "summary.json").read_text())
            siblings = sorted(p.name for p in Path(d).iterdir())
        written = sorted(Path(f).name for f in second.files.values())
        self.assertEqual(written, ["log.csv", "log.npz", "summary.json"])
        self.assertEqual(summary["files"], written)
        # the earlier run's plots, run.mcap and the stale top_view.png are gone; the rest stays
        self.assertEqual(names, sorted(written + ["figure.png", "notes.txt"]))
        self.assertEqual(siblings, ["run"])  # no temp folders left behind


class NoPositionReferenceTest(unittest.TestCase):

    def test_velocity_reference_has_no_position_error(self):
        from cmd_drake.cli_common import format_summary
        r = run_scenario(load_scenario(DIAGRAMS / "inertial_velocity.yaml"), duration=0.05)
        s = r.summary
        self.assertIsNone(s["final_position_error_m"])
        self.assertIsNone(s["rms_position_error_m"])
        self.assertIsNone(s["final_yaw_error_rad"])
        self.assertGreaterEqual(s["final_velocity_error_mps"], 0.0)  # summary_extras kept
        text = format_summary(s)
        self.assertNotIn("position error", text)
        self.assertIn("velocity error", text)

    def test_setpoint_reference_keeps_its_position_error(self):
        r = run_scenario(load_scenario(DIAGRAMS / "balance.yaml"), duration=0.05)
        self.assertIsInstance(r.summary["final_position_error_m"], float)
        self.assertIsInstance(r.summary["rms_position_error_m"], float)


class ReferenceMessageTest(unittest.TestCase):

    def test_outside_A_ss_message_has_one_prefix_and_plain_numbers(self):
        from cmd_drake.errors import ScenarioError
        text = (DIAGRAMS / "body_velocity.yaml").read_text()
        self.assertIn("velocity: [1.0, 1.0, 4.0]", text)
        with self.assertRaises(ScenarioError) as cm:
            load_scenario(text=text.replace("velocity: [1.0, 1.0, 4.0]",
                                            "velocity: [6.0, 0.0, 25.0]"))
        msg = str(cm.exception)
        self.assertIn("reference: (vxr, vyr, dphir) = (6, 0, 25) is outside A_ss", msg)
        self.assertEqual(msg.count("reference:"), 1, msg)
        self.assertNotIn("np.float64", msg)


if __name__ == "__main__":
    unittest.main()


def _write_marker(result, d) -> dict:
    """A `_Prepared` job: a file, at once."""
    (d / "first.txt").write_text("done")
    return {"first": "first.txt"}


def _wait_for_marker(result, d) -> dict:
    """A `_Prepared` job that waits until the first child's file exists."""
    import time
    for _ in range(2000):
        if (d / "first.txt").exists():
            return {"second": "second.txt"}
        time.sleep(0.005)
    return {}


@unittest.skipUnless(__import__("cmd_drake.runner", fromlist=["_parallel"])._parallel(),
                     "forked children only on Linux with two or more cores")
class PreparedSiblingsTest(unittest.TestCase):
    """Two `_Prepared` children: the one forked later holds a copy of the
    first's pipe, and the first still gets its result and finishes while the
    later one is busy (it once waited for the sibling's exit: here, for ever)."""

    def test_the_first_child_does_not_wait_for_its_sibling(self):
        import numpy as np

        from cmd_drake import runner
        from cmd_drake.results import RunResult
        scenario = load_scenario(DIAGRAMS / "balance.yaml")
        z = np.zeros((2, 8))
        result = RunResult(scenario=scenario, times=np.zeros(2), states=z, wheel_angles=z,
                           references=z, torque_times=np.zeros(2), torques=z,
                           torques_at_log=z, summary={})
        with tempfile.TemporaryDirectory() as d:
            first = runner._Prepared.start(scenario, lambda s: None, _write_marker)
            second = runner._Prepared.start(scenario, lambda s: None, _wait_for_marker)
            try:
                first.TIMEOUT_S = second.TIMEOUT_S = 60.0
                self.assertTrue(runner._Prepared.send([first, second], result, Path(d)))
                self.assertEqual(first.names(), {"first": "first.txt"})
                self.assertEqual(second.names(), {"second": "second.txt"})
            finally:
                first.cancel()
                second.cancel()
