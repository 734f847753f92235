"""``cmd-drake identify``: the parameters of a mismatched simulated robot from
its log, confidence intervals, unexcited parameters, and bad logs
(`cmd_drake.calibration.identify`, `cmd_drake.identify`)."""

import contextlib
import io
import json
import shutil
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.calibration.identify import PARAMETERS, IdentificationData, identify
from cmd_drake.cli import main
from cmd_drake.params import CmdParameters

ROOT = Path(__file__).resolve().parents[1]
#: The simulated robot: every fitted parameter off the prototype by up to 20 %.
SCALE = {"m_p": 1.18, "h_p": 0.85, "I_pbx": 1.15, "I_pby": 0.9, "I_pbz": 1.1,
         "k_vw": 1.2, "k_vr": 0.82, "k_rw": 1.15, "r_w": 1.2}


def _cli(*args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


class MismatchedRobotTest(unittest.TestCase):
    """A 6 s excitation run of a robot 15-20 % off the prototype (the
    controller and the EKF keep the prototype), identified from its
    run.mcap (the sensors), its log.npz and its log.csv (the logged state)."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = Path(tempfile.mkdtemp())
        nominal = CmdParameters.prototype()
        cls.truth = {k: getattr(nominal, k) * s for k, s in SCALE.items()}
        sets = [f"--set=plant.{k}={v!r}" for k, v in cls.truth.items()]
        sets += [f"--set=model.{k}={getattr(nominal, k)!r}" for k in SCALE]
        code, _, err = _cli("run", str(ROOT / "diagrams/identify_excitation.yaml"), *sets,
                            "--set=duration=6.0", "--set=reference.duration_s=6.0",
                            "--out", str(cls.tmp / "run"), "-q", "--no-plots", "--no-replay")
        assert code == 0, err
        cls.results = {}
        for kind, log in (("mcap", "run.mcap"), ("npz", "log.npz"), ("csv", "log.csv")):
            code, out, err = _cli("identify", str(cls.tmp / "run" / log), "--out",
                                  str(cls.tmp / kind))
            assert code == 0, err
            cls.results[kind] = (json.loads((cls.tmp / kind / "identification.json").read_text()),
                                 out)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def _check(self, kind, names, tol):
        res = self.results[kind][0]["parameters"]
        for k in names:
            with self.subTest(kind=kind, parameter=k):
                self.assertTrue(res[k]["excited"], f"{k} reported not excited")
                err = res[k]["estimate"] / self.truth[k] - 1
                self.assertLess(abs(err), tol, f"{k}: {100 * err:+.2f} %")

    def test_the_sensors_give_each_excited_parameter_within_3_percent(self):
        # k_vw (wheel-joint viscous friction, ~1e-3 N m here) is below what quantized
        # encoders resolve; k_rw may be: both are excluded from the 3 % claim
        self._check("mcap", ("m_p", "h_p", "I_pbx", "I_pby", "I_pbz", "k_vr", "r_w"), 0.03)

    def test_the_logged_state_gives_every_parameter_within_1_percent(self):
        self._check("npz", PARAMETERS, 0.01)

    def test_the_csv_log_gives_what_the_npz_gives(self):
        # log.csv: the same samples at 10 significant digits, torques only at the log rate
        # (here the control rate's multiple, so held exactly as in log.npz)
        self._check("csv", PARAMETERS, 0.01)

    def test_intervals_contain_the_truth_on_the_logged_state(self):
        res = self.results["npz"][0]["parameters"]
        for k in ("m_p", "h_p", "I_pbx", "r_w"):
            lo, hi = res[k]["ci95"]
            self.assertLess(lo, hi)
            self.assertTrue(lo - 1e-3 * abs(lo) <= self.truth[k] <= hi + 1e-3 * abs(hi),
                            f"{k}: {self.truth[k]} outside [{lo}, {hi}]")

    def test_the_fit_s_affine_map_is_the_model(self):
        # the fit's residuals at a fixed r_w from ten model evaluations, and between two
        # radii by interpolation: against the model itself at trial points
        from cmd_drake.calibration.identify import _Linear, _Problem, regressor_signals
        from cmd_drake.identify import read_log
        data, _ = read_log(self.tmp / "run" / "log.npz")
        prob = _Problem(CmdParameters.prototype(), regressor_signals(data), 50)
        lin = _Linear(prob, 0.1)
        rng = np.random.default_rng(0)
        for z_r in (0.1, 0.1005):
            z = rng.uniform(-0.3, 0.3, len(PARAMETERS))
            z[PARAMETERS.index("r_w")] = z_r
            exact = prob.raw(z)[0]
            scale = float(np.max(np.abs(exact)))
            self.assertLess(float(np.max(np.abs(lin.dynamics(z) - exact))),
                            (1e-9 if z_r == 0.1 else 1e-5) * scale)
        h_kin = prob.raw(z)[1]
        self.assertAlmostEqual(lin.rms(z)[4], float(np.sqrt(np.mean(h_kin ** 2))), places=12)

    def test_model_yaml_is_a_model_section(self):
        fitted = CmdParameters.load(self.tmp / "npz" / "model.yaml")
        self.assertAlmostEqual(fitted.m_p / self.truth["m_p"], 1.0, delta=0.01)
        self.assertEqual(fitted.m_w, CmdParameters.prototype().m_w)   # held
        lines = (self.tmp / "npz" / "set_model.txt").read_text().split()
        self.assertEqual(len(lines), 2 * len(PARAMETERS))
        self.assertIn(f"model.r_w={fitted.r_w!r}", lines)
        self.assertIn("r_w", self.results["npz"][1])        # the printed table


class AtRestTest(unittest.TestCase):
    """A log of the robot standing upright and still excites nothing."""

    def test_everything_unexcited_and_the_model_kept(self):
        rng = np.random.default_rng(0)
        n = 2000
        t = np.arange(n) * 1e-3
        data = IdentificationData(t=t, theta_p=1e-5 * rng.standard_normal(n),
                                  dtheta_p=1e-4 * rng.standard_normal(n),
                                  dphi=1e-4 * rng.standard_normal(n),
                                  encoders=1e-5 * rng.standard_normal((n, 4)),
                                  tau=1e-5 * rng.standard_normal((n, 4)))
        res = identify(data)
        self.assertEqual(res.unexcited(), list(PARAMETERS))
        nominal = CmdParameters.prototype()
        for k in PARAMETERS:
            self.assertEqual(res.estimates[k], getattr(nominal, k))
            self.assertFalse(res.summary()["parameters"][k]["excited"])

    def test_cli_reports_them(self):
        with tempfile.TemporaryDirectory() as d:
            n = 1000
            np.savez(f"{d}/log.npz", t=np.arange(n) * 1e-3, x=np.zeros((n, 8)),
                     wheel_angles=np.zeros((n, 4)), tau=np.zeros((n, 4)))
            code, out, err = _cli("identify", f"{d}/log.npz", "--out", f"{d}/id")
            self.assertEqual(code, 0, err)
            self.assertIn("not excited by this run", out)
            for k in PARAMETERS:
                self.assertIn(k, out.splitlines()[-2])
            summary = json.loads(Path(f"{d}/id/identification.json").read_text())
            self.assertEqual(summary["not_excited"], list(PARAMETERS))
            self.assertTrue(all(v["ci95"] is None for v in summary["parameters"].values()))


class BadLogTest(unittest.TestCase):
    """A log without what the fit needs: one line naming it, exit 2, nothing written."""

    def _bad(self, write, expect):
        with tempfile.TemporaryDirectory() as d:
            path = write(Path(d))
            code, out, err = _cli("identify", str(path), "--out", f"{d}/id")
            self.assertEqual(code, 2)
            self.assertEqual(len(err.strip().splitlines()), 1, err)
            self.assertIn(expect, err)
            self.assertNotIn("Traceback", err)
            self.assertFalse(Path(f"{d}/id").exists())
            return err

    def test_csv_without_torques(self):
        def write(d):
            rows = ["t,theta_p,dphi,dtheta_p,theta_1,theta_2,theta_3,theta_4"]
            rows += [f"{i * 1e-3},0,0,0,0,0,0,0" for i in range(100)]
            (d / "log.csv").write_text("\n".join(rows) + "\n")
            return d / "log.csv"
        self._bad(write, "tau_1: missing column")

    def test_csv_without_the_lean(self):
        def write(d):
            (d / "log.csv").write_text("t,theta_1,theta_2,theta_3,p,q,r\n0,0,0,0,0,0,0\n")
            return d / "log.csv"
        self._bad(write, "theta_p: missing column")

    def test_npz_without_wheel_angles(self):
        def write(d):
            np.savez(d / "log.npz", t=np.arange(10.0), x=np.zeros((10, 8)), tau=np.zeros((10, 4)))
            return d / "log.npz"
        self._bad(write, "wheel_angles: missing")

    def test_mcap_without_the_filter(self):
        def write(d):
            code, _, err = _cli("run", str(ROOT / "diagrams/balance.yaml"), "--set=duration=0.2",
                                "--out", str(d / "run"), "-q", "--no-plots", "--no-replay")
            assert code == 0, err
            return d / "run" / "run.mcap"
        self._bad(write, "/ekf/input")

    def test_mcap_estimate_slower_than_the_sensors(self):
        def write(d):
            code, _, err = _cli("run", str(ROOT / "diagrams/balance_ekf.yaml"), "--set=duration=0.3",
                                "--out", str(d / "run"), "-q", "--no-plots", "--no-replay")
            assert code == 0, err
            return d / "run" / "run.mcap"
        self._bad(write, "/ekf/estimate: logged at 100 Hz, the sensors at 1000 Hz")

    def test_not_a_log(self):
        def write(d):
            (d / "x.txt").write_text("hello\n")
            return d / "x.txt"
        self._bad(write, "not a log.npz, log.csv or run.mcap")

    def test_bad_model_and_window(self):
        def bad_model(d):
            (d / "m.yaml").write_text("m_p: -1.0\n")
            (d / "log.npz").write_bytes(b"")
            return d / "log.npz"
        with tempfile.TemporaryDirectory() as d:
            bad_model(Path(d))
            code, _, err = _cli("identify", f"{d}/log.npz", "--out", f"{d}/id", "--model",
                                f"{d}/m.yaml")
            self.assertEqual(code, 2)
            self.assertIn("--model: m_p: must be positive", err)
            code, _, err = _cli("identify", f"{d}/log.npz", "--out", f"{d}/id", "--window", "-1")
            self.assertEqual(code, 2)
            self.assertIn("--window: must be a positive number", err)
            self.assertFalse(Path(f"{d}/id").exists())

    def test_too_short(self):
        def write(d):
            np.savez(d / "log.npz", t=np.arange(20) * 1e-3, x=np.zeros((20, 8)),
                     wheel_angles=np.zeros((20, 4)), tau=np.zeros((20, 4)))
            return d / "log.npz"
        self._bad(write, "samples, at least")


if __name__ == "__main__":
    unittest.main()
