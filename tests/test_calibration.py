"""Accelerometer ellipsoid fit and physical-pendulum identification (thesis 4.4.7, 4.5),
on the prototype's real logs and on synthetic data with known parameters."""

import math
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.calibration import (
    AccelerometerCalibration,
    CalibrationError,
    PendulumCalibration,
    calibrate_accelerometer,
    calibrate_pendulum,
    fit_accelerometer,
)
from cmd_drake.errors import CmdError
from cmd_drake.params import CmdParameters
from tests._shared import DATA, require

ACC_CSV = DATA / "calibration" / "accelerometer_calibration_data.csv"
GYRO_CSV = DATA / "calibration" / "gyroscope_calibration_data.csv"


def unit_vectors(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


class TestAccelerometerRealLog(unittest.TestCase):
    """Fig 4.19: the calibrated norm's spread is clearly smaller than the raw one."""

    @classmethod
    def setUpClass(cls):
        cls.cal = calibrate_accelerometer(require(ACC_CSV))
        cls.raw = np.loadtxt(ACC_CSV, delimiter=",", skiprows=1)

    def test_raw_statistics_match_the_data_readme(self):
        # data/README.md: "raw norm about 1.01 g with a spread of about 0.05 g"
        self.assertEqual(self.cal.samples, 97981)
        self.assertAlmostEqual(self.cal.raw_norm_mean, 1.01, delta=0.01)
        self.assertAlmostEqual(self.cal.raw_norm_std, 0.05, delta=0.005)

    def test_calibration_shrinks_the_spread(self):
        self.assertLess(self.cal.calibrated_norm_std, 0.6 * self.cal.raw_norm_std)
        self.assertLess(abs(self.cal.calibrated_norm_mean - 1.0), 0.005)
        self.assertLess(abs(self.cal.calibrated_norm_mean - 1.0),
                        abs(self.cal.raw_norm_mean - 1.0))

    def test_stored_statistics_are_those_of_apply(self):
        n = np.linalg.norm(self.cal.apply(self.raw), axis=1)
        self.assertAlmostEqual(n.mean(), self.cal.calibrated_norm_mean, places=12)
        self.assertAlmostEqual(n.std(), self.cal.calibrated_norm_std, places=12)

    def test_parameters_are_plausible(self):
        # a MEMS accelerometer: scales within a few %, misalignment below 5 %
        np.testing.assert_array_less(np.abs(np.asarray(self.cal.scale) - 1), 0.05)
        M = self.cal.misalignment
        np.testing.assert_array_equal(np.diag(M), 1.0)
        self.assertEqual(M[1, 0], 0.0)
        self.assertLess(np.max(np.abs(M - np.eye(3))), 0.05)

    def test_yaml_round_trip(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "acc.yaml"
            self.cal.save(path)
            text = path.read_text()
            for key in ("bias", "scale", "misalignment", "raw_norm_mean", "raw_norm_std",
                        "calibrated_norm_mean", "calibrated_norm_std"):
                self.assertIn(key + ":", text)
            back = AccelerometerCalibration.load(path)
        self.assertEqual(back.bias, self.cal.bias)
        self.assertEqual(back.scale, self.cal.scale)
        np.testing.assert_array_equal(back.misalignment, self.cal.misalignment)
        self.assertEqual(back.calibrated_norm_std, self.cal.calibrated_norm_std)


class TestAccelerometerSynthetic(unittest.TestCase):
    def test_known_errors_are_recovered(self):
        rng = np.random.default_rng(19)
        truth = AccelerometerCalibration(
            bias=[0.03, -0.05, 0.02], scale=[1.02, 0.97, 1.04],
            misalignment=np.array([[1.0, 0.015, -0.02], [0.0, 1.0, 0.01], [0.0, 0.0, 1.0]]))
        a_true = unit_vectors(rng, 4000)
        a_m = truth.distort(a_true) + rng.normal(scale=0.003, size=a_true.shape)
        np.testing.assert_allclose(truth.apply(truth.distort(a_true)), a_true, atol=1e-14)
        fit = fit_accelerometer(a_m)
        np.testing.assert_allclose(fit.bias, truth.bias, atol=1e-3)
        np.testing.assert_allclose(fit.scale, truth.scale, atol=1e-3)
        np.testing.assert_allclose(fit.misalignment, truth.misalignment, atol=1e-3)
        self.assertLess(fit.calibrated_norm_std, 0.004)
        self.assertGreater(fit.raw_norm_std, 0.01)

    def test_too_few_orientations(self):
        rng = np.random.default_rng(2)
        flat = unit_vectors(rng, 500)
        flat[:, 2] = 0.0  # all readings in one plane: no ellipsoid
        with self.assertRaises(CalibrationError):
            fit_accelerometer(flat)


class TestPendulumRealLog(unittest.TestCase):
    """4.4.7 / Fig 4.15 on the free-swing log."""

    @classmethod
    def setUpClass(cls):
        cls.params = CmdParameters()
        cls.cal = calibrate_pendulum(require(GYRO_CSV), cls.params)
        data = np.loadtxt(GYRO_CSV, delimiter=",", skiprows=1)
        cls.p = data[:, 0]
        cls.theta_p = -data[:, 3:].mean(axis=1)

    def test_fit_explains_the_swing(self):
        # issue 4: at least 99 % of the variance; the thesis reports a 99.1 % fit
        self.assertGreater(self.cal.fit_percent, 99.0)
        self.assertLessEqual(self.cal.fit_percent, 100.0)

    def test_period_matches_the_data_readme(self):
        # data/README.md: "period about 0.73 s"
        period = 2 * math.pi / self.cal.natural_frequency_rad_s
        self.assertAlmostEqual(period, 0.73, delta=0.01)
        self.assertGreater(self.cal.damping, 0.0)
        self.assertLess(self.cal.damping_ratio, 0.1)

    def test_inertia_against_the_model(self):
        c = self.cal
        # I = m_p g h_p / omega_n^2 with the parameters given
        self.assertAlmostEqual(
            c.inertia_kgm2 * c.natural_frequency_rad_s ** 2,
            self.params.m_p * self.params.g * self.params.h_p, places=10)
        self.assertAlmostEqual(c.model_pitch_inertia_kgm2,
                               self.params.I_pbx + self.params.m_p * self.params.h_p ** 2)
        # finding: within 10 % of the author's I_pbx = 0.0315 ("measured in the
        # pendulum experiment"), far below the model's I_pbx + m_p h_p^2
        self.assertLess(abs(c.inertia_kgm2 - 0.0315) / 0.0315, 0.10)
        self.assertLess(c.inertia_kgm2, 0.7 * c.model_pitch_inertia_kgm2)

    def test_gyro_scale_makes_the_gyro_agree_with_the_encoders(self):
        dt = 1e-3

        def rms_mismatch(scale, bias):
            rate = (self.p - bias) / scale
            angle = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
            e = angle - self.theta_p
            return float(np.std(e - e.mean()))

        raw = rms_mismatch(1.0, self.cal.gyro_bias_rad_s)
        calibrated = rms_mismatch(self.cal.gyro_scale, self.cal.gyro_bias_rad_s)
        self.assertLess(calibrated, 0.5 * raw)
        self.assertGreater(self.cal.gyro_scale, 0.9)
        self.assertLess(self.cal.gyro_scale, 1.1)
        self.assertEqual(len(self.cal.gyro_scale_per_encoder), 4)
        self.assertLess(np.ptp(self.cal.gyro_scale_per_encoder), 0.05)

    def test_yaml_round_trip(self):
        text = self.cal.to_yaml()
        for key in ("inertia_kgm2", "damping", "natural_frequency_rad_s", "fit_percent",
                    "gyro_scale"):
            self.assertIn(key + ":", text)
        back = PendulumCalibration.from_yaml(text)
        self.assertEqual(back, self.cal)

    def test_viscous_only_model(self):
        visc = calibrate_pendulum(GYRO_CSV, self.params, friction="viscous")
        self.assertEqual(visc.coulomb_torque_nm, 0.0)
        self.assertGreater(visc.fit_percent, 99.0)
        self.assertLess(visc.fit_percent, self.cal.fit_percent)
        self.assertAlmostEqual(visc.inertia_kgm2, self.cal.inertia_kgm2,
                               delta=0.01 * self.cal.inertia_kgm2)


def write_swing_csv(path, inertia, damping, coulomb, params, *, duration=4.0, seed=0,
                    gyro_scale=1.03, gyro_bias=0.01):
    """A free-swing log from an independent integrator (scipy DOP853): encoder
    angles quantised at 8192 counts/rev, gyro with scale, bias, noise and
    cross-axis coupling."""
    from scipy.integrate import solve_ivp
    rng = np.random.default_rng(seed)
    mgh = params.m_p * params.g * params.h_p

    def rhs(_, s):
        return [s[1], (-mgh * math.sin(s[0]) - damping * s[1]
                       - coulomb * math.tanh(s[1] / 1e-2)) / inertia]

    t = np.arange(int(duration * 1000)) * 1e-3
    sol = solve_ivp(rhs, (0.0, t[-1]), [0.2, 0.3], t_eval=t, method="DOP853",
                    rtol=1e-11, atol=1e-12)
    theta, dtheta = sol.y
    count = 2 * math.pi / 8192
    enc = [np.round((-theta + off) / count) * count for off in (0.38, -0.01, 0.25, 0.17)]
    p = gyro_scale * dtheta + gyro_bias + rng.normal(scale=0.002, size=t.size)
    q = 0.004 * p + rng.normal(scale=0.002, size=t.size)
    r = -0.005 * p + rng.normal(scale=0.002, size=t.size)
    table = np.column_stack([p, q, r] + enc)
    np.savetxt(path, table, delimiter=",", header="p,q,r,theta_1,theta_2,theta_3,theta_4",
               comments="", fmt="%.9g")


class TestPendulumSynthetic(unittest.TestCase):
    """A swing generated with known inertia and damping is recovered."""

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.addCleanup(self.tmp.cleanup)
        self.params = CmdParameters()

    def test_viscous(self):
        path = Path(self.tmp.name) / "swing.csv"
        write_swing_csv(path, 0.035, 0.012, 0.0, self.params)
        cal = calibrate_pendulum(path, self.params, friction="viscous")
        self.assertAlmostEqual(cal.inertia_kgm2, 0.035, delta=0.002 * 0.035)
        self.assertAlmostEqual(cal.damping, 0.012, delta=0.02 * 0.012)
        self.assertAlmostEqual(cal.gyro_scale, 1.03, delta=0.003)
        self.assertAlmostEqual(cal.gyro_bias_rad_s, 0.01, delta=1e-3)
        np.testing.assert_allclose(cal.gyro_cross_axis, [0.004, -0.005], atol=1e-3)
        self.assertGreater(cal.fit_percent, 99.9)

    def test_viscous_and_coulomb(self):
        path = Path(self.tmp.name) / "swing.csv"
        write_swing_csv(path, 0.03, 0.006, 0.004, self.params, seed=1, gyro_scale=0.98)
        cal = calibrate_pendulum(path, self.params)
        self.assertAlmostEqual(cal.inertia_kgm2, 0.03, delta=0.002 * 0.03)
        self.assertAlmostEqual(cal.damping, 0.006, delta=0.05 * 0.006)
        self.assertAlmostEqual(cal.coulomb_torque_nm, 0.004, delta=0.05 * 0.004)
        self.assertAlmostEqual(cal.gyro_scale, 0.98, delta=0.003)


class TestBadFiles(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.addCleanup(self.tmp.cleanup)

    def write(self, name, text):
        path = Path(self.tmp.name) / name
        path.write_text(text)
        return path

    def assert_clear_error(self, fun, *fragments):
        with self.assertRaises(CalibrationError) as cm:
            fun()
        msg = str(cm.exception)
        self.assertIsInstance(cm.exception, CmdError)
        self.assertNotIn("\n", msg)
        for fragment in fragments:
            self.assertIn(fragment, msg)

    def good_accel(self, n=200):
        rng = np.random.default_rng(0)
        rows = "\n".join(",".join(f"{v:.6f}" for v in row) for row in unit_vectors(rng, n))
        return "x,y,z\n" + rows + "\n"

    def good_swing(self, n=600):
        t = np.arange(n) * 1e-3
        th = 0.2 * np.cos(8.6 * t)
        p = -0.2 * 8.6 * np.sin(8.6 * t)
        rows = [f"{a:.6f},0.0001,0.0002,{-b:.6f},{-b:.6f},{-b:.6f},{-b:.6f}" for a, b in zip(p, th)]
        return "p,q,r,theta_1,theta_2,theta_3,theta_4\n" + "\n".join(rows) + "\n"

    def test_good_files_are_accepted(self):
        calibrate_accelerometer(self.write("a.csv", self.good_accel()))

    def test_missing_file(self):
        self.assert_clear_error(lambda: calibrate_accelerometer(Path(self.tmp.name) / "no.csv"),
                                "no such file")
        self.assert_clear_error(lambda: calibrate_pendulum(Path(self.tmp.name) / "no.csv"),
                                "no such file")

    def test_missing_columns(self):
        text = self.good_accel().replace("x,y,z", "x,y,w", 1)
        self.assert_clear_error(lambda: calibrate_accelerometer(self.write("a.csv", text)),
                                "missing column", "z")
        text = self.good_swing().replace("p,q,r,", "p,q,s,", 1)
        self.assert_clear_error(lambda: calibrate_pendulum(self.write("g.csv", text)),
                                "missing column", "r")
        text = self.good_swing().replace("theta_", "enc_")
        self.assert_clear_error(lambda: calibrate_pendulum(self.write("g.csv", text)),
                                "encoder columns")
        self.assert_clear_error(lambda: calibrate_accelerometer(self.write("e.csv", "")),
                                "missing column")

    def test_non_numeric(self):
        lines = self.good_accel().splitlines()
        lines[5] = "0.1,abc,0.9"
        self.assert_clear_error(
            lambda: calibrate_accelerometer(self.write("a.csv", "\n".join(lines))),
            "not a numeric table")
        lines = self.good_swing().splitlines()
        lines[7] = "0.1,0.2"
        self.assert_clear_error(
            lambda: calibrate_pendulum(self.write("g.csv", "\n".join(lines))),
            "not a numeric table")

    def test_non_finite(self):
        lines = self.good_accel().splitlines()
        lines[9] = "0.1,nan,0.9"
        self.assert_clear_error(
            lambda: calibrate_accelerometer(self.write("a.csv", "\n".join(lines))),
            "line 10", "non-finite")

    def test_too_few_rows(self):
        self.assert_clear_error(
            lambda: calibrate_accelerometer(self.write("a.csv", self.good_accel(20))),
            "20 data rows")
        self.assert_clear_error(
            lambda: calibrate_pendulum(self.write("g.csv", self.good_swing(100))),
            "100 data rows")

    def test_swing_not_on_p(self):
        lines = self.good_swing().splitlines()
        header = "q,p,r,theta_1,theta_2,theta_3,theta_4"  # p and q swapped
        self.assert_clear_error(
            lambda: calibrate_pendulum(self.write("g.csv", "\n".join([header] + lines[1:]))),
            "does not show on p")

    def test_bad_yaml(self):
        self.assert_clear_error(lambda: AccelerometerCalibration.from_yaml("scale: [1.0, 2.0]"),
                                "scale")
        self.assert_clear_error(lambda: PendulumCalibration.from_yaml("friction: quadratic"),
                                "friction")
        self.assert_clear_error(lambda: PendulumCalibration.from_yaml("inertia: 0.03"),
                                "inertia")


if __name__ == "__main__":
    unittest.main()
