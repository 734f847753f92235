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
from tests.test_cli import assert_refuses_new_files, read_only_dir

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
        from cmd_drake.estimation.ekf_parameters import EkfParameters
        from cmd_drake.params import CmdParameters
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

    @staticmethod
    def _accelerometer_csv(path, n=200):
        """A valid log: n unit vectors (g), as a level, ideal sensor would read."""
        rng = np.random.default_rng(1)
        a = rng.normal(size=(n, 3))
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        path.write_text("x,y,z\n" + "".join(f"{r[0]:.6f},{r[1]:.6f},{r[2]:.6f}\n" for r in a))
        return path

    def _assert_output_refused(self, d, out, regex):
        csv = self._accelerometer_csv(d / "in.csv")
        before = sorted(p.name for p in d.iterdir())
        code, text, err = _cli("calibrate", "accelerometer", str(csv), "--out", str(out))
        self.assertEqual(code, 2, err)
        self.assertNotIn("Traceback", err)
        self.assertEqual(len(err.strip().splitlines()), 1, err)
        self.assertRegex(err.strip(), r"^cmd-drake: error: " + regex)
        self.assertEqual(text, "")  # refused before fitting: no report
        self.assertEqual(sorted(p.name for p in d.iterdir()), before)
        self.assertFalse(out.exists())

    def test_output_under_a_regular_file(self):
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            (d / "somefile").write_text("not a folder\n")
            out = d / "somefile" / "cal.yaml"
            self._assert_output_refused(
                d, out, rf"--out: cannot create {out}: {d / 'somefile'} is not a directory$")
            self.assertEqual((d / "somefile").read_text(), "not a folder\n")

    def test_output_into_a_read_only_directory(self):
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            ro = read_only_dir(d)
            try:
                assert_refuses_new_files(self, ro)
                self._assert_output_refused(
                    d, ro / "cal.yaml", rf"--out: cannot write into {ro}: Permission denied$")
            finally:
                if ro.parent == d:
                    ro.chmod(0o755)

    def test_usage_errors(self):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "x.yaml"
            self._assert_fails_cleanly(["calibrate", "magnetometer", "a.csv", "--out", str(out)],
                                       out)
            self._assert_fails_cleanly(["calibrate", "accelerometer", "a.csv"], out)
            code, _, err = _cli("calibrate", "accelerometer", str(ACC_CSV), "--out", d)
            self.assertEqual(code, 2)
            self.assertIn("is a directory", err)


class TestCalibrationInAScenario(unittest.TestCase):
    """The recipe of docs/api/guide/estimation.md: a YAML written by 'calibrate' named in a scenario's
    estimator section is what the simulated sensor and the filter use."""

    def test_scenario_with_the_written_accelerometer_calibration(self):
        import json
        repo = Path(__file__).resolve().parents[1]
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            csv = TestErrors._accelerometer_csv(d / "in.csv")
            lines = (d / "in.csv").read_text().splitlines()
            # a sensor with a bias: shift every reading by (0.02, -0.03, 0.01) g
            rows = [np.array(l.split(","), float) + [0.02, -0.03, 0.01] for l in lines[1:]]
            csv.write_text("x,y,z\n" + "".join(",".join(f"{v:.6f}" for v in r) + "\n"
                                               for r in rows))
            cal = d / "cal" / "accelerometer.yaml"
            code, _, err = _cli("calibrate", "accelerometer", str(csv), "--out", str(cal))
            self.assertEqual(code, 0, err)
            text = (repo / "diagrams" / "balance_ekf.yaml").read_text()
            self.assertIn("  calibrated: fitted\n", text)
            scenario = d / "s.yaml"
            scenario.write_text(text.replace(
                "  calibrated: fitted\n",
                f"  calibrated: false\n  accelerometer_calibration: {cal}\n"))
            code, _, err = _cli("run", str(scenario), "--duration", "0.2", "--out", str(d / "out"),
                                "--no-plots", "--no-replay", "--no-mcap")
            self.assertEqual(code, 0, err)
            s = json.loads((d / "out" / "summary.json").read_text())
            self.assertEqual(s["estimator_info"]["accelerometer_calibration"], str(cal))
            self.assertEqual(s["estimator_info"]["calibrated"], "none")
            from cmd_drake.calibration import AccelerometerCalibration
            from cmd_drake.scenario import load_scenario
            fitted = AccelerometerCalibration.load(cal)
            np.testing.assert_allclose(fitted.bias, [0.02, -0.03, 0.01], atol=2e-3)
            loaded = load_scenario(scenario)
            g = loaded.plant.g
            _, _, sensor = loaded.estimator.sensor_parameters(g)  # the simulated accelerometer's errors
            np.testing.assert_allclose(sensor.bias, g * np.asarray(fitted.bias))


class TestCsvLineNumbers(unittest.TestCase):
    """Every error in a line of the CSV names the file and the line as an
    editor numbers it (1-based, the header is line 1), blank lines and
    comments counted, whatever the error."""

    BAD_LINE = 40

    @staticmethod
    def _accelerometer_rows():
        rng = np.random.default_rng(2)
        a = rng.normal(size=(150, 3))
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        return "x,y,z", [f"{r[0]:.6f},{r[1]:.6f},{r[2]:.6f}" for r in a]

    @staticmethod
    def _pendulum_rows():
        t = np.arange(700) * 1e-3
        th = 0.2 * np.cos(8.6 * t)
        p = -0.2 * 8.6 * np.sin(8.6 * t)
        return ("p,q,r,theta_1,theta_2,theta_3,theta_4",
                [f"{a:.6f},0.0001,0.0002,{-b:.6f},{-b:.6f},{-b:.6f},{-b:.6f}"
                 for a, b in zip(p, th)])

    def _write(self, d, header, rows, bad):
        lines = [header] + rows
        lines.insert(4, "")               # line 5: blank
        lines.insert(7, "# a comment")    # line 8: a comment
        lines[self.BAD_LINE - 1] = bad
        path = d / "log.csv"
        path.write_bytes(("\n".join(lines) + "\n").encode(errors="surrogateescape"))
        return path

    def _check(self, sensor, header, rows, bad, reason):
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            csv = self._write(d, header, rows, bad)
            out = d / "cal.yaml"
            code, text, err = _cli("calibrate", sensor, str(csv), "--out", str(out))
            self.assertEqual(code, 2, err)
            self.assertNotIn("Traceback", err)
            self.assertEqual(len(err.strip().splitlines()), 1, err)
            self.assertRegex(err.strip(), rf"^cmd-drake: error: {csv}: line {self.BAD_LINE}: "
                                          rf"{reason}$")
            self.assertEqual(sorted(p.name for p in d.iterdir()), ["log.csv"])

    def test_accelerometer(self):
        header, rows = self._accelerometer_rows()
        cases = [("0.1,oops,0.9", r"not a numeric table: 'oops' in column y is not a number"),
                 ("0.1,,0.9", r"not a numeric table: column y is empty"),
                 ("0.1,0.2", r"not a numeric table: 2 value\(s\), expected 3 \(x,y,z\)"),
                 ("0.1,nan,0.9", r"non-finite value 'nan' in column y"),
                 ("0.1,0.2,-inf", r"non-finite value '-inf' in column z"),
                 ("1_0,0.2,0.3", r"not a numeric table: '1_0' in column x is not a number"),
                 ("0.1,\udcff\udcfe,0.3", r"not text \(UTF-8\)")]
        for bad, reason in cases:
            with self.subTest(line=bad):
                self._check("accelerometer", header, rows, bad, reason)

    def test_pendulum(self):
        header, rows = self._pendulum_rows()
        cases = [("0.1,0,0,0.2,abc,0.2,0.2",
                  r"not a numeric table: 'abc' in column theta_2 is not a number"),
                 ("0.1,0,0,0.2", r"not a numeric table: 4 value\(s\), expected 7 \(p,q,r,"
                                 r"theta_1,theta_2,theta_3,theta_4\)"),
                 ("0.1,0,0,0.2,0.2,0.2,inf", r"non-finite value 'inf' in column theta_4")]
        for bad, reason in cases:
            with self.subTest(line=bad):
                self._check("pendulum", header, rows, bad, reason)


if __name__ == "__main__":
    unittest.main()
