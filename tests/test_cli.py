"""The ``cmd-drake`` command line: run, graph, params show, analyze, and its errors."""

import contextlib
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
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
           "run.mcap", "metadata.yaml", "summary.json")


#: The progress lines a piped run prints on stderr (cmd_drake.progress).
PROGRESS = re.compile(r"cmd-drake: (simulating |compiling |first run on this machine)")


def subprocess_env() -> dict:
    """The environment of a child ``python -m cmd_drake``: headless, and
    importing this checkout's cmd_drake whatever the child's working folder
    (not another checkout that happens to be installed)."""
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)
    return dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=path)


def read_only_dir(parent: Path) -> Path:
    """A folder that refuses new files, for root too: a 0o555 folder for a
    normal user; for root, whom mode bits do not stop, /sys (the kernel
    refuses new files there).  The caller checks that it really refuses."""
    if os.geteuid() != 0:
        d = parent / "read_only"
        d.mkdir()
        d.chmod(0o555)
        return d
    return Path("/sys")


def assert_refuses_new_files(test, directory: Path):
    with test.assertRaises(OSError, msg=f"{directory} accepts new files"):
        with open(directory / "cmd_drake_probe", "x"):
            pass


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


class FileOptionsTest(unittest.TestCase):
    """``--no-plots``, ``--no-replay`` and ``--no-mcap`` leave out just those files;
    a rerun into the same folder with them removes the earlier run's."""

    def test_lean_run_writes_the_logs_and_the_summary(self):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "o"
            code, _, err = run_cli("run", BALANCE, "--duration", "0.2", "--out", out,
                                   "--no-plots", "--no-mcap", "-q")
            self.assertEqual(code, 0, err)
            self.assertEqual(sorted(p.name for p in out.iterdir()),
                             ["log.csv", "log.npz", "replay.html", "summary.json"])
            code, _, err = run_cli("run", BALANCE, "--duration", "0.2", "--out", out,
                                   "--no-plots", "--no-replay", "--no-mcap", "-q")
            self.assertEqual(code, 0, err)
            names = sorted(p.name for p in out.iterdir())
            self.assertEqual(names, ["log.csv", "log.npz", "summary.json"])
            self.assertEqual(json.loads((out / "summary.json").read_text())["files"], names)

    def test_track_and_navigate_take_them(self):
        from cmd_drake.cli import build_parser
        for argv in (["track", "a.trj"], ["navigate", "m.yaml", "--start", "0,0,0",
                                          "--goal", "1,0,0"]):
            with self.subTest(command=argv[0]):
                args = build_parser().parse_args(argv + ["--no-plots", "--no-replay",
                                                         "--no-mcap"])
                self.assertEqual((args.plots, args.replay, args.mcap), (False, False, False))
                args = build_parser().parse_args(argv)
                self.assertEqual((args.plots, args.replay, args.mcap), (True, True, True))


class SeedAndOverrideTest(unittest.TestCase):
    """``--seed`` picks the run's randomness (the same seed: the same summary bit
    for bit; another: a different one); ``--set`` / ``--scenario-text`` override
    scenario fields, checked like the file."""

    EKF = REPO / "diagrams" / "balance_ekf.yaml"
    VOLATILE = ("wall_s", "realtime_factor", "files")

    def summary(self, *args):
        with tempfile.TemporaryDirectory() as d:
            # only the summary is compared
            code, out, err = run_cli("run", self.EKF, "--duration", "0.3", "--out", d,
                                     "--no-plots", "--no-replay", "--no-mcap", *args)
            self.assertEqual(code, 0, err)
            s = json.loads((Path(d) / "summary.json").read_text())
        return {k: v for k, v in s.items() if k not in self.VOLATILE}

    def test_seed(self):
        # c: no --seed, the scenario's seed (0): another seed than a's
        a, b, c = self.summary("--seed", "3"), self.summary("--seed", "3"), self.summary()
        self.assertEqual(a, b)
        self.assertEqual(a["random_seed"], 3)
        self.assertNotEqual(a["final_state"], c["final_state"])
        self.assertNotEqual(a["sensor_errors"], c["sensor_errors"])
        self.assertEqual(c["random_seed"], 0)        # the scenario's

    def test_set_and_scenario_text(self):
        s = self.summary("--set", "controller.R=10", "--scenario-text",
                         "{reference: {target: [0, 0.5, 0]}}")
        self.assertEqual(s["controller_info"]["R"], 10.0)
        self.assertEqual(s["reference"], "setpoint")

    def test_bad_values_are_one_line_errors(self):
        for args, regex in ((["--set", 'controller.R="5"'], r"controller.R: must be a number"),
                            (["--set", "controller.nope=1"], r"controller.nope: unknown field"),
                            (["--seed", "-1"], r"--seed: .*must be in"),
                            (["--scenario-text", "[1, 2]"], r"--scenario-text: must be a mapping")):
            with self.subTest(args=args), tempfile.TemporaryDirectory() as d:
                code, out, err = run_cli("run", self.EKF, "--out", Path(d) / "o", *args)
                self.assertEqual(code, 2, err)
                self.assertRegex(err.strip(), regex)
                self.assertEqual(err.strip().count("\n"), 0, err)
                self.assertFalse((Path(d) / "o").exists())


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

    def test_parameter_file_errors_name_the_file(self):
        p = self.dir / "p.yaml"
        cases = [("h_p: -0.1\n", r"p.yaml: h_p: the CoM height must be >= 0, got -0.1$"),
                 ("m_p: 0\n", r"p.yaml: m_p: "),
                 ("bogus: 1\n", r"p.yaml: bogus: "),
                 ("h_p: abc\n", r"p.yaml: h_p: "),
                 ("h_p: [1\n", r"p.yaml: "),
                 ("", r"p.yaml: ")]
        for text, regex in cases:
            p.write_text(text)
            for argv in (["params", "show", "--yaml", p], ["analyze", "controllability",
                                                             "--params", p]):
                with self.subTest(text=text, command=argv[0]):
                    self.assertCliError(argv, rf"^cmd-drake: error: {self.dir}/{regex}")
        p.unlink()
        p.mkdir()
        self.assertCliError(["params", "show", "--yaml", p],
                            rf"^cmd-drake: error: {p}: is a directory, not a parameter file$")

    def test_usage_errors(self):
        self.assertCliError(["fly"], r"invalid choice")
        self.assertCliError(["run", BALANCE, "--duration", "-3"], r"--duration")
        self.assertCliError(["params"], r"required")


class OutputLocationTest(unittest.TestCase):
    """An --out that cannot be written is one line on stderr (exit 2), found
    before any work is done, and leaves nothing behind."""

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name)
        self.file = self.dir / "somefile"
        self.file.write_text("not a folder\n")
        self.existing = self.dir / "existing"
        self.existing.mkdir()

    def tearDown(self):
        for p in self.dir.iterdir():
            if p.is_dir():
                p.chmod(0o755)
        self.tmp.cleanup()

    def listing(self):
        return sorted(str(p.relative_to(self.dir)) for p in self.dir.rglob("*"))

    def assertOneLineError(self, argv, regex):
        before = self.listing()
        code, stdout, stderr = run_cli(*argv)
        self.assertEqual(code, 2, stderr)
        self.assertNotIn("Traceback", stderr)
        lines = stderr.strip().splitlines()
        self.assertEqual(len(lines), 1, stderr)
        self.assertRegex(lines[0], r"^cmd-drake: error: " + regex)
        self.assertEqual(self.listing(), before)  # no .tmp, no folder, nothing
        self.assertEqual(stdout, "")
        return lines[0]

    def test_graph_into_an_existing_directory(self):
        self.assertOneLineError(["graph", BALANCE, "--out", self.existing],
                                rf"--out: {self.existing} is a directory; give a file name$")

    def test_render_graph_into_a_directory_leaves_no_temporary_file(self):
        from cmd_drake.errors import CmdError
        from cmd_drake.runner import render_graph
        from cmd_drake.scenario import load_scenario
        scenario = load_scenario(BALANCE)
        with self.assertRaisesRegex(CmdError, "is a directory"):  # one line, not OSError's
            render_graph(scenario, self.existing)
        self.assertEqual(self.listing(), ["existing", "somefile"])

    def test_graph_under_a_regular_file(self):
        out = self.file / "out.svg"
        self.assertOneLineError(["graph", BALANCE, "--out", out],
                                rf"--out: cannot create {out}: {self.file} is not a directory$")

    def test_graph_into_a_read_only_directory(self):
        ro = read_only_dir(self.dir)
        assert_refuses_new_files(self, ro)
        self.assertOneLineError(["graph", BALANCE, "--out", ro / "out.svg"],
                                rf"--out: cannot write into {ro}: Permission denied$")
        self.assertFalse((ro / "out.svg").exists())

    def test_run_under_a_regular_file_fails_before_simulating(self):
        from unittest import mock
        out = self.file / "sub"
        never = mock.Mock(side_effect=AssertionError("simulated before checking --out"))
        with mock.patch("cmd_drake.runner.run_scenario", never), \
                mock.patch("cmd_drake.diagram.build", never):
            self.assertOneLineError(["run", BALANCE, "--out", out],
                                    rf"--out: cannot create {out}: {self.file} is not a "
                                    rf"directory$")
            self.assertOneLineError(["run", BALANCE, "--out", out / "deeper"],
                                    rf"--out: cannot create {out / 'deeper'}: {self.file} is "
                                    rf"not a directory$")
            self.assertOneLineError(["run", BALANCE, "--out", self.file],
                                    rf"--out: {self.file} exists and is not a directory$")
        never.assert_not_called()

    def test_run_into_a_read_only_directory_fails_before_simulating(self):
        from unittest import mock
        ro = read_only_dir(self.dir)
        assert_refuses_new_files(self, ro)
        never = mock.Mock(side_effect=AssertionError("simulated before checking --out"))
        with mock.patch("cmd_drake.runner.run_scenario", never):
            self.assertOneLineError(["run", BALANCE, "--out", ro / "run"],
                                    rf"--out: cannot write into {ro}: Permission denied$")
        never.assert_not_called()
        self.assertFalse((ro / "run").exists())


def _interrupt_inside_a_callback(*args, **kwargs):
    """Stands in for run_scenario: Ctrl-C arrives while Drake runs a Python
    callback, and pybind11 turns the KeyboardInterrupt into the TypeError that
    RigidTransform's constructor reports (seen in meshcat_viz.robot_poses)."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(10)  # the handler interrupts this
    except KeyboardInterrupt:
        raise TypeError("__init__(): incompatible constructor arguments. The following "
                        "argument types are supported: ...") from None
    raise AssertionError("SIGINT was not delivered")


class InterruptTest(unittest.TestCase):
    """Ctrl-C during run or track: exit 130, the one line 'cmd-drake: interrupted'
    on stderr, no traceback, nothing written."""

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def assertInterrupted(self, code, stderr):
        self.assertEqual(code, 130, stderr)
        self.assertNotIn("Traceback", stderr)
        lines = [l for l in stderr.strip().splitlines()
                 if not l.startswith("INFO:drake:Meshcat listening")  # Drake's log, --meshcat
                 and not PROGRESS.match(l)]
        self.assertEqual(lines, ["cmd-drake: interrupted"], stderr)
        self.assertEqual(list(self.dir.iterdir()), [], "something was written")

    def test_interrupt_turned_into_another_exception_by_a_callback(self):
        from unittest import mock
        before = signal.getsignal(signal.SIGINT)
        with mock.patch("cmd_drake.runner.run_scenario", _interrupt_inside_a_callback):
            code, _, stderr = run_cli("run", BALANCE, "--out", self.dir / "out")
        self.assertInterrupted(code, stderr)
        self.assertIs(signal.getsignal(signal.SIGINT), before)  # handler restored

    def test_track_interrupted(self):
        from unittest import mock
        trj = self.dir.parent / f"{self.dir.name}_rest.trj"  # outside the folder checked
        self.addCleanup(trj.unlink, missing_ok=True)
        trj.write_text("".join(",".join(["0"] * 12) + "\n" for _ in range(500)))
        with mock.patch("cmd_drake.runner.run_scenario", _interrupt_inside_a_callback):
            code, _, stderr = run_cli("track", trj, "--out", self.dir / "out")
        self.assertInterrupted(code, stderr)

    def _interrupt_child(self, argv, started, delay, stream="stdout"):
        """Start ``python -m cmd_drake ARGV``, wait for the line ``started`` on
        ``stream`` (or none), then ``delay`` s, then send SIGINT (the lines read
        from stderr are part of the returned stderr)."""
        p = subprocess.Popen([PY, "-m", "cmd_drake", *map(str, argv)], cwd=self.dir,
                             env=subprocess_env(), stdin=subprocess.DEVNULL,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        head = ""
        try:
            if started is not None:
                line = getattr(p, stream).readline()
                if stream == "stderr":
                    head = line
                self.assertRegex(line, started)
            time.sleep(delay)
            self.assertIsNone(p.poll(), "the run ended before it was interrupted")
            p.send_signal(signal.SIGINT)
            stdout, stderr = p.communicate(timeout=120)
        finally:
            if p.poll() is None:
                p.kill()
                p.communicate()
        return p.returncode, head + stderr

    def test_sigint_while_simulating_with_meshcat(self):
        # --meshcat paces at real time: 60 s of simulation, interrupted 2 s in;
        # the URL is printed just before the simulation starts.
        code, stderr = self._interrupt_child(
            ["run", BALANCE, "--duration", "60", "--meshcat", "--out", self.dir / "out"],
            started=r"^Meshcat: http://localhost:\d+", delay=2.0)
        self.assertInterrupted(code, stderr)

    def test_sigint_during_a_long_run(self):
        # Gap navigation on the EKF, 600 s simulated (20 s of wall time or more on
        # the 2-core machine, at under 30x real time), interrupted at its first
        # progress line, which it prints from Simulator.AdvanceTo a second in.
        code, stderr = self._interrupt_child(
            ["run", REPO / "diagrams" / "gap_navigation.yaml", "--duration", "600",
             "--out", self.dir / "out"], started=r"^cmd-drake: simulating gap_navigation: ",
            delay=0.0, stream="stderr")
        self.assertInterrupted(code, stderr)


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
        from cmd_drake.analysis.controllability import controllability_report, format_controllability_report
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
        for name in ("cmd_plant", "lqr_controller", "reference", "logs", "logs_500hz"):
            self.assertIn(name, text)

    # The committed diagrams/*.svg are checked against fresh renders in tests/test_graphs.py.


class SubprocessTest(unittest.TestCase):
    """The real entry points: exit status and streams of a separate process."""

    def _run(self, *args, timeout=120):
        env = subprocess_env()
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
