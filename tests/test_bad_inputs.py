"""Inputs that used to crash, hang or mislead: each is refused with one line
``cmd-drake: error: <field>: <reason>`` on stderr naming the field, exit
status 2, no traceback and nothing written.

Rates of 0, negative, NaN, infinite or beyond `MAX_RATE_HZ`; a duration a run
cannot finish or hold in memory; weights and robot parameters whose design
overflows or does not stabilise; a navigation goal at the start; spec and
parameter files with unknown fields or binary data; ``campaign --only k``
beyond the spec's runs.
"""

import subprocess
import sys
import tempfile
import unittest
from pathlib import Path
from unittest import mock

import numpy as np

from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.validation import MAX_RATE_HZ, MAX_UPDATES
from tests.test_cli import run_cli, subprocess_env

REPO = Path(__file__).resolve().parents[1]
DIAGRAMS = REPO / "diagrams"


class _Refused(unittest.TestCase):
    """``assertRefused(argv, field)``: run the CLI in this process with
    ``--out`` in a fresh folder and check the one-line refusal."""

    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self._tmp.name)
        self.addCleanup(self._tmp.cleanup)

    def assertRefused(self, argv, field, reason=None, out_flag=True):
        out = self.dir / "out"
        argv = [str(a) for a in argv] + (["--out", str(out)] if out_flag else [])
        code, stdout, stderr = run_cli(*argv)
        lines = stderr.strip().splitlines()
        self.assertEqual(code, 2, f"{argv}: exit {code}\n{stderr}")
        self.assertEqual(len(lines), 1, f"{argv}: not one line:\n{stderr}")
        self.assertTrue(lines[0].startswith("cmd-drake: error: "), lines[0])
        self.assertIn(f"{field}:", lines[0])
        if reason is not None:
            self.assertRegex(lines[0], reason)
        self.assertNotIn("Traceback", stderr + stdout)
        self.assertFalse(out.exists(), f"{argv}: wrote {out}")
        self.assertEqual(sorted(p.name for p in self.dir.iterdir()),
                         sorted(p.name for p in self._inputs()), f"{argv}: stray files")
        return lines[0]

    def _inputs(self):
        return [p for p in self.dir.iterdir() if p.name != "out" and p.name in self.inputs]

    inputs = ()


def run(scenario, *sets):
    argv = ["run", DIAGRAMS / f"{scenario}.yaml"]
    for s in sets:
        argv += ["--set", s]
    return argv


class RatesTest(_Refused):
    """Every controller and estimator rate: 0, negative, NaN, inf, too fast."""

    CONTROLLERS = ("balance", "velocity_lqr", "body_velocity", "inertial_velocity", "position",
                   "gap_navigation", "mpc_balance", "mpc_figure8", "pfl_square_wave",
                   "balance_ekf")

    def test_a_zero_control_rate_of_every_controller(self):
        for scenario in self.CONTROLLERS:
            with self.subTest(scenario=scenario):
                self.assertRefused(run(scenario, "controller.rate_hz=0"), "controller.rate_hz",
                                   "must be positive")

    def test_negative_and_non_finite_rates(self):
        for value, reason in (("-5", "must be positive"), (".nan", "must be a"),
                              (".inf", "finite"), ("1e300", "must be at most")):
            for scenario in ("balance", "mpc_balance", "gap_navigation"):
                with self.subTest(scenario=scenario, value=value):
                    self.assertRefused(run(scenario, f"controller.rate_hz={value}"),
                                       "controller.rate_hz", reason)

    def test_estimator_filter_sensor_and_log_rates(self):
        for field in ("estimator.rate_hz", "estimator.filter.rate_hz",
                      "estimator.encoders.rate_hz", "estimator.gyroscope.rate_hz",
                      "estimator.accelerometer.rate_hz"):
            for value in ("0", "-1", ".inf", f"{10 * MAX_RATE_HZ:g}"):
                with self.subTest(field=field, value=value):
                    self.assertRefused(run("balance_ekf", f"{field}={value}"), field)
        for value in ("0", "1e300"):
            self.assertRefused(run("balance", f"log_rate_hz={value}"), "log_rate_hz")
        self.assertRefused(run("balance", "simulator.max_step_size=1e-300"),
                           "simulator.max_step_size", "at least")
        self.assertRefused(run("pfl_square_wave", "reference.frequency_hz=1e300"),
                           "reference.frequency_hz")

    def test_a_control_period_that_overflows_the_sampled_model(self):
        line = self.assertRefused(run("balance", "controller.rate_hz=1e-300"),
                                  "controller.rate_hz", "overflows")
        self.assertIn("1e+300 s", line)


class DurationTest(_Refused):

    def test_a_duration_no_run_can_finish(self):
        for argv in (run("balance", "duration=1e300"),
                     ["run", DIAGRAMS / "balance.yaml", "--duration", "1e300"],
                     run("balance_ekf", "duration=1e300"),
                     run("mpc_figure8", "duration=1e300")):
            with self.subTest(argv=argv[-1]):
                line = self.assertRefused(argv, "duration", "updates at the run's fastest rate")
                self.assertIn(f"{MAX_UPDATES:g}", line)

    def test_the_bound_is_duration_times_the_fastest_rate(self):
        # balance: the 500 Hz controller is the fastest: 2e6 s is the most.
        limit = MAX_UPDATES / 500.0
        self.assertRefused(run("balance", f"duration={limit * 1.001:g}"), "duration",
                           r"controller.rate_hz = 500 Hz.*at most 2e\+06 s")
        from cmd_drake.scenario import load_scenario
        s = load_scenario(DIAGRAMS / "balance.yaml", overrides=[f"duration={limit}"])
        self.assertEqual(s.duration, limit)

    def test_logs_that_do_not_fit_in_the_memory_available(self):
        from cmd_drake.diagram import build, simulate
        from cmd_drake.scenario import load_scenario
        built = build(load_scenario(DIAGRAMS / "balance.yaml", overrides=["duration=0.02"]))
        need = built.logs.nbytes(1000.0)
        # 100 Hz: 1e5 samples (and the first and the initialisation sample) of the state
        # (8), wheels (4), reference (8) and time; 500 Hz: 5e5 of the torques (4) and time.
        self.assertEqual(need, 8.0 * ((100000 + 2) * (8 + 4 + 8 + 1) + (500000 + 2) * (4 + 1)))
        with mock.patch("cmd_drake.signal_logs.available_memory", return_value=need):
            with self.assertRaisesRegex(ScenarioError, r"^duration: 1000 s needs .* GiB for "
                                                       r"its logs .* more than the"):
                simulate(built, duration=1000.0)
            result = simulate(built, duration=0.02)          # a short run fits
        self.assertEqual(result.summary["duration_s"], 0.02)
        with mock.patch("cmd_drake.signal_logs.available_memory", return_value=None):
            built.logs.check_memory(1000.0)                  # unknown memory: no check


class DesignTest(_Refused):
    """Weights and robot parameters whose design overflows or fails."""

    def test_extreme_weights_name_the_weights(self):
        for scenario in ("balance", "mpc_balance", "velocity_lqr", "gap_navigation"):
            for value in ("1e308", "1e-308"):
                if scenario in ("velocity_lqr", "gap_navigation") and value == "1e-308":
                    continue
                with self.subTest(scenario=scenario, R=value):
                    self.assertRefused(run(scenario, f"controller.R={value}"),
                                       "controller.Q, R")
        self.assertRefused(run("balance", "controller.Q=[1e308,1e308,1e308,1e308,1e308,1e308,"
                                          "1e308,1e308]"), "controller.Q, R")

    def test_robot_parameters_out_of_range(self):
        for field, value, reason in (("m_p", "1e300", "at most"), ("h_p", "1e300", "at most"),
                                     ("I_pbx", "1e300", "at most"),
                                     ("m_p", "1e-300", "at least"), ("r_w", "1e-300", "at least"),
                                     ("l", "[-1e300, -0.063, 0.063, 0.105]", "at most")):
            for scenario in ("balance", "body_velocity", "mpc_balance"):
                with self.subTest(field=field, value=value, scenario=scenario):
                    self.assertRefused(run(scenario, f"plant.{field}={value}"),
                                       f"plant.{field}" if field != "l" else "plant.l[0]", reason)

    def test_a_pair_that_drake_would_abort_on_is_refused(self):
        from cmd_drake.control.lqr import stabilising_lqr
        # Not stabilisable: Drake's Riccati solver ends the process on this pair.
        with self.assertRaisesRegex(ParameterError, r"^rate_hz: .* not stabilisable"):
            stabilising_lqr(2.0 * np.eye(2), np.zeros((2, 1)), np.eye(2), np.eye(1), 1e-3)
        with self.assertRaisesRegex(ParameterError, r"^rate_hz: .* not finite"):
            stabilising_lqr(np.full((2, 2), np.inf), np.ones((2, 1)), np.eye(2), np.eye(1), 1.0)
        with self.assertRaisesRegex(ParameterError, r"^Q: .*\(not detectable\)"):
            stabilising_lqr(2.0 * np.eye(2), np.eye(2), np.zeros((2, 2)), np.eye(2), 1e-3)
        K, S, ev = stabilising_lqr(2.0 * np.eye(2), np.eye(2), np.eye(2), np.eye(2), 1e-3)
        self.assertLess(np.max(np.abs(ev)), 1.0)



class ChildProcessTest(unittest.TestCase):
    """The same refusals from ``python -m cmd_drake`` as a child process (what a
    user runs): the exit status and the one line on stderr."""

    def test_the_first_inputs_a_user_meets(self):
        for sets, field in ((["controller.rate_hz=0"], "controller.rate_hz"),
                            (["duration=1e300"], "duration"),
                            (["controller.R=1e308"], "controller.Q, R")):
            with self.subTest(sets=sets), tempfile.TemporaryDirectory() as d:
                out = Path(d) / "out"
                argv = [sys.executable, "-m", "cmd_drake", "run", str(DIAGRAMS / "balance.yaml"),
                        "--out", str(out)]
                for x in sets:
                    argv += ["--set", x]
                proc = subprocess.run(argv, capture_output=True, text=True,
                                      env=subprocess_env(), timeout=600, cwd=d)
                self.assertEqual(proc.returncode, 2, proc.stderr)
                lines = proc.stderr.strip().splitlines()
                self.assertEqual(len(lines), 1, proc.stderr)
                self.assertTrue(lines[0].startswith("cmd-drake: error: "), lines[0])
                self.assertIn(f"{field}: ", lines[0])
                self.assertEqual(proc.stdout, "")
                self.assertEqual(list(Path(d).iterdir()), [])


class NavigateTest(_Refused):

    def test_a_goal_at_the_start(self):
        nav = ["navigate", DIAGRAMS / "maps" / "corridor_door.yaml", "--start", "0.8,0.6,1.5708"]
        self.assertRefused(nav + ["--goal", "0.8,0.6,1.5708"], "--goal", "nothing to plan")
        self.assertRefused(nav + ["--goal", "0.801,0.6,1.5708"], "--goal", "nothing to plan")
        self.assertRefused(run("navigation/corridor_door",
                               "reference.goal=[0.8, 0.6, 1.5707963267948966]"),
                           "reference.goal", "nothing to plan")


class FilesTest(_Refused):
    """Spec and parameter files with unknown fields; binary files."""

    inputs = ("spec.yaml", "params.yaml", "motor.yaml", "binary.dat", "binary.yaml",
              "latin1.trj")

    def setUp(self):
        super().setUp()
        spec = (DIAGRAMS / "design" / "beat_prototype.yaml").read_text()
        (self.dir / "spec.yaml").write_text(spec + "x: 1\n")
        (self.dir / "params.yaml").write_text("m_p: 2.0\nx: 3\n")
        (self.dir / "motor.yaml").write_text("motor: {foo: 1, torque_constant: 0.04, bar: 2}\n")
        (self.dir / "binary.dat").write_bytes(b"m_p: 2\n" + bytes(range(128, 256)))
        (self.dir / "binary.yaml").write_bytes(b"m_p: 2\n\x00\x01")
        self.latin1 = "0,0,0,0,0,0,0,0,0,0,0,0 # caf"
        (self.dir / "latin1.trj").write_bytes((self.latin1 + "\xe9\n").encode("latin-1"))

    def test_unknown_fields_of_a_spec_or_parameter_file(self):
        known = r"unknown field \(known: signs, weights, "
        self.assertRefused(["design", "optimize", self.dir / "spec.yaml"],
                           f"{self.dir / 'spec.yaml'}: x", known)
        for argv in (["design", "report", "--params", self.dir / "params.yaml"],):
            self.assertRefused(argv, f"{self.dir / 'params.yaml'}: x",
                               r"unknown field \(known: alpha, l, ")
        for argv in (["params", "show", "--yaml", self.dir / "params.yaml"],
                     ["analyze", "controllability", "--params", self.dir / "params.yaml"]):
            self.assertRefused(argv, f"{self.dir / 'params.yaml'}: x", "unknown field",
                               out_flag=False)
        self.assertRefused(["params", "show", "--yaml", self.dir / "motor.yaml"],
                           "motor.foo, motor.bar", r"unknown fields \(known: torque_constant",
                           out_flag=False)

    def test_binary_files(self):
        for name, reason in (("binary.dat", r"not a UTF-8 text file \(byte 7\)"),
                             ("binary.yaml", r"not a YAML text file \(binary data\)")):
            path = self.dir / name
            with self.subTest(name=name):
                self.assertRefused(["design", "report", "--params", path], str(path), reason)
                self.assertRefused(["design", "optimize", path], str(path), reason)
                self.assertRefused(["params", "show", "--yaml", path], str(path), reason,
                                   out_flag=False)
        self.assertRefused(["track", self.dir / "binary.dat"], str(self.dir / "binary.dat"),
                           r"not a UTF-8 text file")
        self.assertRefused(["track", self.dir / "binary.yaml"], str(self.dir / "binary.yaml"),
                           r"not a CSV text file \(binary data\)")
        self.assertRefused(["track", self.dir / "latin1.trj"], str(self.dir / "latin1.trj"),
                           rf"not a UTF-8 text file \(byte {len(self.latin1)}\)")


class CampaignOnlyTest(_Refused):

    inputs = ("tiny.yaml",)

    def test_only_beyond_the_specs_runs(self):
        from tests.test_campaign_runs import tiny_spec
        spec = tiny_spec(self.dir, seed=0, runs=3)
        self.assertRefused(["campaign", spec, "--only", "99"], "--only",
                           r"run 99 is beyond the spec's 3 runs \(indices 0 to 2\)")
        self.assertRefused(["campaign", spec, "--only", "3"], "--only", "beyond")


if __name__ == "__main__":
    unittest.main()
