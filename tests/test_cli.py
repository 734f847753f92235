"""The ``cmd-drake`` command line: run, graph, params show, analyze, and its errors."""

import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake import CmdParameters
from cmd_drake.cli import main

REPO = Path(__file__).resolve().parents[1]
BALANCE = REPO / "diagrams" / "balance.yaml"
PY = sys.executable

SUMMARY_KEYS = ("scenario", "controller", "duration_s", "wall_s", "realtime_factor",
                "final_state", "final_position_error_m", "rms_position_error_m",
                "max_abs_theta_p_rad", "max_abs_tau_Nm", "torque_limit_Nm", "upright")
OUTPUTS = ("log.npz", "log.csv", "states.png", "torques.png", "path.png", "replay.html",
           "summary.json")


def run_cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


class RunTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.out = Path(cls.tmp.name) / "balance"
        cls.code, cls.stdout, cls.stderr = run_cli("run", BALANCE, "--out", cls.out,
                                                   "--duration", "2")

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_exit_code_and_printed_summary(self):
        self.assertEqual(self.code, 0, self.stderr)
        self.assertIn("upright", self.stdout)
        self.assertIn("real time", self.stdout)
        self.assertIn("max |tau|", self.stdout)

    def test_writes_all_outputs(self):
        for name in OUTPUTS:
            with self.subTest(file=name):
                p = self.out / name
                self.assertTrue(p.is_file(), name)
                self.assertGreater(p.stat().st_size, 100)
        leftovers = [p.name for p in self.out.parent.iterdir() if p.name != "balance"]
        self.assertEqual(leftovers, [])  # no temp folders left behind
        self.assertEqual(sorted(p.name for p in self.out.iterdir()), sorted(OUTPUTS))
        self.assertIn("<html", (self.out / "replay.html").read_text()[:2000].lower())
        self.assertEqual((self.out / "states.png").read_bytes()[:8], b"\x89PNG\r\n\x1a\n")

    def test_summary_consistent_with_the_log(self):
        s = json.loads((self.out / "summary.json").read_text())
        for key in SUMMARY_KEYS:
            self.assertIn(key, s)
        log = np.load(self.out / "log.npz")
        t, x, tau = log["t"], log["x"], log["tau_control"]
        self.assertEqual(s["scenario"], "balance")
        self.assertEqual(s["controller"], "lqr")
        self.assertAlmostEqual(s["duration_s"], 2.0, places=12)
        self.assertAlmostEqual(t[-1], s["duration_s"], places=12)
        np.testing.assert_allclose(s["final_state"], x[-1], rtol=0, atol=1e-15)
        self.assertAlmostEqual(s["max_abs_theta_p_rad"], np.max(np.abs(x[:, 3])), places=15)
        self.assertAlmostEqual(s["max_abs_tau_Nm"], np.max(np.abs(tau)), places=15)
        self.assertLessEqual(s["max_abs_tau_Nm"], s["torque_limit_Nm"])
        self.assertEqual(s["torque_limit_Nm"], 0.1)
        self.assertEqual(tau.shape, (1000, 4))  # 2 s at 500 Hz
        err = np.linalg.norm(x[:, :2] - log["x_ref"][:, :2], axis=1)
        self.assertAlmostEqual(s["final_position_error_m"], err[-1], places=12)
        self.assertAlmostEqual(s["rms_position_error_m"], np.sqrt(np.mean(err ** 2)), places=12)
        self.assertEqual(s["upright"], bool(np.all(np.abs(x[:, 3]) < np.pi / 2)))
        self.assertAlmostEqual(s["realtime_factor"], s["duration_s"] / s["wall_s"], places=9)
        self.assertEqual(s["target_realtime_rate"], 0.0)  # as fast as possible

    def test_csv_matches_npz(self):
        with open(self.out / "log.csv") as f:
            header = f.readline().strip().split(",")
        self.assertEqual(header[:9], ["t", "x", "y", "phi", "theta_p", "vx", "vy", "dphi",
                                      "dtheta_p"])
        self.assertIn("tau_4", header)
        self.assertIn("theta_1", header)
        table = np.loadtxt(self.out / "log.csv", delimiter=",", skiprows=1)
        log = np.load(self.out / "log.npz")
        np.testing.assert_allclose(table[:, 0], log["t"], atol=1e-9)
        np.testing.assert_allclose(table[:, 1:9], log["x"], rtol=1e-9, atol=1e-12)
        i = header.index("tau_1")
        np.testing.assert_allclose(table[:, i:i + 4], log["tau"], rtol=1e-9, atol=1e-12)


class ErrorTest(unittest.TestCase):
    """Errors exit 2 with one line on stderr and write nothing."""

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def write(self, text):
        p = self.dir / "s.yaml"
        p.write_text(text)
        return p

    def assertCliError(self, argv, regex):
        out_dir = self.dir / "out"
        before = sorted(p.name for p in self.dir.iterdir())
        code, stdout, stderr = run_cli(*argv, *(["--out", out_dir] if argv[0] == "run" else []))
        self.assertEqual(code, 2)
        lines = [l for l in stderr.strip().splitlines()
                 if not l.startswith("cmd-drake: warning: ")]
        self.assertEqual(len(lines), 1, stderr)
        self.assertTrue(lines[0].startswith("cmd-drake: error: "), lines[0])
        self.assertRegex(lines[0], regex)
        self.assertNotIn("Traceback", stderr)
        self.assertFalse(out_dir.exists())
        self.assertEqual(sorted(p.name for p in self.dir.iterdir()), before)

    def test_bad_scenarios(self):
        base = BALANCE.read_text()
        cases = [
            (base.replace("type: lqr", "type: pid"), r"controller.type: unknown controller 'pid'"),
            (base.replace("duration: 10.0\n", ""), r"duration: missing required field"),
            (base.replace("plant: {}", "plant: {m_p: -2.0}"), r"plant.m_p: must be positive"),
            (base.replace("plant: {}", "plant: {r_r: 0.1}"), r"plant.r_r: "),
            (base + "extra: 1\n", r"extra: unknown field"),
            (base.replace("R: 5.0", "R: [1, 2]"), r"controller.R: "),
            # The LQR's Riccati solver would abort the process on these.
            (base.replace("plant: {}", "plant: {h_p: 0.0}"),
             r"plant: the upright linearisation has an uncontrollable mode.*h_p = 0"),
            (base.replace("Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]", "Q: [0, 0, 0, 0, 0, 0, 0, 0]"),
             r"controller.Q: .*not detectable"),
        ]
        for text, regex in cases:
            with self.subTest(regex=regex):
                self.assertCliError(["run", self.write(text)], regex)

    def test_missing_files(self):
        self.assertCliError(["run", self.dir / "none.yaml"], r"none.yaml: no such file")
        self.assertCliError(["params", "show", "--yaml", self.dir / "p.yaml"], r"no such file")
        self.assertCliError(["analyze", "controllability", "--params", self.dir / "p.yaml"],
                            r"no such file")
        self.assertCliError(["graph", self.dir / "none.yaml"], r"no such file")

    def test_invalid_parameter_file(self):
        p = self.dir / "p.yaml"
        p.write_text("h_p: -0.1\n")
        self.assertCliError(["params", "show", "--yaml", p], r"h_p")

    def test_usage_errors(self):
        self.assertCliError(["fly"], r"invalid choice")
        self.assertCliError(["run", BALANCE, "--duration", "-3"], r"--duration")
        self.assertCliError(["params"], r"required")


class OtherCommandsTest(unittest.TestCase):

    def test_params_show_round_trips(self):
        code, out, err = run_cli("params", "show")
        self.assertEqual(code, 0, err)
        self.assertEqual(CmdParameters.from_yaml(out), CmdParameters.prototype())

    def test_params_show_with_file(self):
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "p.yaml"
            p.write_text("m_p: 3.0\n")
            code, out, err = run_cli("params", "show", "--yaml", p)
        self.assertEqual(code, 0, err)
        self.assertEqual(CmdParameters.from_yaml(out), CmdParameters.prototype(m_p=3.0))

    def test_analyze_controllability(self):
        code, out, err = run_cli("analyze", "controllability")
        self.assertEqual(code, 0, err)
        from cmd_drake.analysis.controllability import (controllability_report,
                                                        format_controllability_report)
        expected = format_controllability_report(controllability_report(CmdParameters.prototype()))
        self.assertEqual(out.strip(), expected.strip())
        self.assertIn("8/8", out)

    def test_graph(self):
        if shutil.which("dot") is None:
            self.skipTest("graphviz 'dot' is not installed (apt-get install graphviz)")
        with tempfile.TemporaryDirectory() as d:
            svg = Path(d) / "g.svg"
            code, out, err = run_cli("graph", BALANCE, "--out", svg)
            self.assertEqual(code, 0, err)
            text = svg.read_text()
        self.assertIn("<svg", text)
        for name in ("cmd_plant", "lqr_controller", "reference", "state_logger", "torque_logger"):
            self.assertIn(name, text)

    # The committed diagrams/*.svg are checked against fresh renders in tests/test_graphs.py.


class SubprocessTest(unittest.TestCase):
    """The real entry points: exit status and streams of a separate process."""

    def _run(self, *args, timeout=120):
        env = dict(os.environ, MPLBACKEND="Agg")
        return subprocess.run([PY, "-m", "cmd_drake", *map(str, args)], capture_output=True,
                              text=True, timeout=timeout, env=env, cwd=tempfile.gettempdir())

    def test_help(self):
        p = self._run("--help")
        self.assertEqual(p.returncode, 0)
        for cmd in ("run", "graph", "params", "analyze"):
            self.assertIn(cmd, p.stdout)
        p = self._run("run", "--help")
        self.assertIn("--meshcat", p.stdout)
        self.assertIn("--duration", p.stdout)

    def test_error_exit_status(self):
        with tempfile.TemporaryDirectory() as d:
            bad = Path(d) / "bad.yaml"
            bad.write_text(BALANCE.read_text().replace("type: lqr", "type: nmpc"))
            p = self._run("run", bad, "--out", Path(d) / "out")
            self.assertEqual(p.returncode, 2)
            self.assertEqual(p.stderr.strip().count("\n"), 0, p.stderr)
            self.assertRegex(p.stderr, r"^cmd-drake: error: .*controller.type: unknown")
            self.assertFalse((Path(d) / "out").exists())

    def test_run_with_live_meshcat(self):
        # A 0.1 s run paced at real time, with a live Meshcat on localhost.
        with tempfile.TemporaryDirectory() as d:
            p = self._run("run", BALANCE, "--meshcat", "--duration", "0.1", "--out", d)
            self.assertEqual(p.returncode, 0, p.stderr)
            self.assertRegex(p.stdout, r"Meshcat: http://localhost:\d+")
            s = json.loads((Path(d) / "summary.json").read_text())
            self.assertTrue((Path(d) / "replay.html").is_file())
        self.assertEqual(s["target_realtime_rate"], 1.0)  # paced at real time


if __name__ == "__main__":
    unittest.main()
