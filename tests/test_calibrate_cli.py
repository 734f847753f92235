"""``cmd-drake calibrate accelerometer|pendulum CSV --out FILE.yaml`` on the
prototype's real logs (../shared/data/calibration), and its errors: a file in
the wrong format exits 2 with one line on stderr and writes nothing.  The
YAML it writes is accepted by the sensor and estimator systems."""

import io
import tempfile
import unittest
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

from cmd_drake.cli import main
from tests._shared import DATA, require

ACC_CSV = DATA / "calibration" / "accelerometer_calibration_data.csv"
GYRO_CSV = DATA / "calibration" / "gyroscope_calibration_data.csv"


def _cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


class TestCalibrateAccelerometer(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        require(ACC_CSV)
        cls.tmp = tempfile.TemporaryDirectory()
        cls.out = Path(cls.tmp.name) / "acc.yaml"
        cls.result = _cli("calibrate", "accelerometer", str(ACC_CSV), "--out", str(cls.out))

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_report_and_yaml(self):
        code, out, err = self.result
        self.assertEqual(code, 0, err)
        self.assertIn("accelerometer calibration", out)
        self.assertIn(f"wrote {self.out}", out)
        text = self.out.read_text()
        for key in ("bias", "scale", "misalignment", "raw_norm_mean", "raw_norm_std",
                    "calibrated_norm_mean", "calibrated_norm_std"):
            self.assertIn(f"{key}:", text)

    def test_spread_shrinks_and_the_systems_accept_it(self):
        from cmd_drake.calibration import AccelerometerCalibration
        from cmd_drake.params import CmdParameters
        from cmd_drake.estimation.ekf_parameters import EkfParameters
        from cmd_drake.systems.sensors import AccelerometerParameters
        cal = AccelerometerCalibration.load(self.out)
        self.assertLess(cal.calibrated_norm_std, 0.6 * cal.raw_norm_std)   # Fig 4.19
        self.assertAlmostEqual(cal.calibrated_norm_mean, 1.0, delta=0.01)
        g = CmdParameters.prototype().g
        sensor = AccelerometerParameters.from_calibration(cal, g=g)
        np.testing.assert_allclose(sensor.bias, g * np.asarray(cal.bias))
        ekf = EkfParameters().with_accelerometer_calibration(cal, g=g)
        # the filter's correction undoes the sensor's distortion
        T = np.asarray(ekf.accelerometer_correction)
        f = np.array([0.3, -1.2, 9.7])
        m = cal.distort(f / g) * g
        np.testing.assert_allclose(T @ (m - np.asarray(ekf.accelerometer_bias)), f, atol=1e-9)


class TestCalibratePendulum(unittest.TestCase):

    def test_report_yaml_and_fit(self):
        require(GYRO_CSV)
        from cmd_drake.calibration import PendulumCalibration
        from cmd_drake.estimation.ekf_parameters import EkfParameters
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "pendulum.yaml"
            code, text, err = _cli("calibrate", "pendulum", str(GYRO_CSV), "--out", str(out))
            self.assertEqual(code, 0, err)
            self.assertIn("physical pendulum fit", text)
            y = out.read_text()
            for key in ("inertia_kgm2", "damping", "natural_frequency_rad_s", "fit_percent",
                        "gyro_scale"):
                self.assertIn(f"{key}:", y)
            cal = PendulumCalibration.load(out)
            self.assertGreaterEqual(cal.fit_percent, 99.0)
            ekf = EkfParameters().with_pendulum_calibration(cal)
            self.assertAlmostEqual(ekf.gyro_correction[0][0], 1.0 / cal.gyro_scale)


class TestErrors(unittest.TestCase):

    def _assert_fails_cleanly(self, argv, out):
        code, text, err = _cli(*argv)
        self.assertEqual(code, 2)
        self.assertTrue(err.startswith("cmd-drake: error: "), err)
        self.assertEqual(len(err.strip().splitlines()), 1, err)
        self.assertNotIn("Traceback", err)
        self.assertFalse(out.exists(), "a file was written on failure")
        self.assertEqual([p.name for p in out.parent.iterdir() if p.name != "in.csv"], [])
        return err

    def test_wrong_format_writes_nothing(self):
        require(ACC_CSV)
        require(GYRO_CSV)
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            out = d / "cal.yaml"
            # each log given to the other calibration
            err = self._assert_fails_cleanly(
                ["calibrate", "pendulum", str(ACC_CSV), "--out", str(out)], out)
            self.assertIn("theta_1", err)
            self._assert_fails_cleanly(
                ["calibrate", "accelerometer", str(GYRO_CSV), "--out", str(out)], out)
            bad = d / "in.csv"
            bad.write_text("x,y,z\n1,2,oops\n")
            self._assert_fails_cleanly(
                ["calibrate", "accelerometer", str(bad), "--out", str(out)], out)
            self._assert_fails_cleanly(
                ["calibrate", "accelerometer", str(d / "missing.csv"), "--out", str(out)], out)

    def test_usage_errors(self):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "x.yaml"
            self._assert_fails_cleanly(["calibrate", "magnetometer", "a.csv", "--out", str(out)],
                                       out)
            self._assert_fails_cleanly(["calibrate", "accelerometer", "a.csv"], out)
            code, _, err = _cli("calibrate", "accelerometer", str(ACC_CSV), "--out", d)
            self.assertEqual(code, 2)
            self.assertIn("is a directory", err)


if __name__ == "__main__":
    unittest.main()
