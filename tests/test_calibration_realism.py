"""Calibration realism (issue 11 item 6): the EKF scenarios run on the
simulated calibration procedures (``calibrated: fitted``) and still track.

* the turn rig's tilt (procedure (f) of `cmd_drake.calibration.simulated`):
  one turn per axis leaves the rig's axis error in the gyro matrix; the same
  turn repeated with the robot reversed on the rig cancels it, and the half
  difference of the two turns recovers it (pure math, known errors);
* the second gravity-fixed pose (procedure (g)): hanging upright as well
  as from the wheel axis gives the accelerometer's bias free of the tilt,
  so an ellipsoid fit's bias error no longer shows as a lean;
* the filter's initial bias covariance comes from the bias prior
  (`EkfParameters.initial_bias_std`), the thesis' ``P_0 = 1e2 I`` stays the
  author's;
* a 10-run version of ``diagrams/campaigns/gap_seeds.yaml`` (gap navigation
  on the EKF with the fitted calibration, each run its own sensor seed)
  keeps the RMS tracking error under 1 cm.  The 100-run campaign measured
  100 of 100 under 1 cm (median 4.29 mm, p95 5.72,
  max 7.59; runs 0-9, the runs here, 2.7-5.0 mm).  Tolerance: at least 9 of 10 under 1 cm (the goal
  is >= 95 %; 9 of 10 is what a 95 % population gives with probability
  0.91, 10 of 10 only 0.60), and every run under 1.5 cm.
"""

import math
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.calibration.simulated import fit_sensor_calibration
from cmd_drake.errors import ParameterError
from cmd_drake.estimation.ekf_parameters import EkfParameters
from cmd_drake.systems.sensor_suite import SensorModels
from cmd_drake.systems.sensors import AccelerometerParameters, SensorErrors

REPO = Path(__file__).resolve().parents[1]


def _errors():
    """Known gyro and accelerometer errors (3 % scale, 2 % cross-axis class)."""
    M = np.array([[1.0, 0.012, -0.015], [0.018, 1.0, 0.011], [-0.009, 0.016, 1.0]])
    return SensorErrors(gyro_scale=np.array([1.021, 0.975, 1.028]), gyro_misalignment=M,
                        gyro_initial_bias=np.array([0.006, -0.011, 0.008]),
                        accel_scale=np.array([0.99, 1.02, 1.01]),
                        accel_misalignment=M.T.copy(),
                        accel_bias=np.array([0.04, -0.03, 0.05]))


class TestTurnReversal(unittest.TestCase):
    """The rig's tilt against the body axis, with a rig tilted by 5 mrad."""

    @classmethod
    def setUpClass(cls):
        cls.sensors, cls.errors = SensorModels(), _errors()
        kw = {"turn_axis_error_rad": 5e-3, "turn_mount_error_rad": 0.0}
        cls.one = fit_sensor_calibration(cls.sensors, cls.errors, 7, turn_reversal=False, **kw)
        cls.two = fit_sensor_calibration(cls.sensors, cls.errors, 7, turn_reversal=True, **kw)
        cls.T_true = cls.errors.gyro_correction()

    def test_reversal_cancels_the_rig_tilt(self):
        err_one = np.abs(self.one.gyro_correction - self.T_true).max()
        err_two = np.abs(self.two.gyro_correction - self.T_true).max()
        # one turn: the 5 mrad tilt itself (measured 5.1e-3); reversed: noise
        # and second order (measured 7.2e-5)
        self.assertGreater(err_one, 2e-3)
        self.assertLess(err_two, 5e-4)
        self.assertIsNone(self.one.turn_rig_tilt)

    def test_the_rig_tilt_is_estimated_from_the_data(self):
        # the first rig draw (about p_y) is the same in both fits (same seed);
        # its tilt is the error the one-turn fit's column has
        D_true = np.linalg.inv(self.T_true)
        D_one = np.linalg.inv(self.one.gyro_correction)
        expected = (D_one - D_true)[:, 1]
        expected[1] = 0.0
        tilt = self.two.turn_rig_tilt[0]
        self.assertEqual(tilt[1], 0.0)
        self.assertGreater(np.linalg.norm(expected), 1e-3)
        np.testing.assert_allclose(tilt, expected, atol=2e-4)   # measured 4.9e-5
        self.assertEqual(self.two.summary()["turn_rig_tilt_rad"][1][2], 0.0)

    def test_placement_error_is_not_cancelled(self):
        # each placement on the rig adds its own error (std 1 mrad here:
        # measured 1.7e-3 in T_g)
        f = fit_sensor_calibration(self.sensors, self.errors, 7, turn_axis_error_rad=0.0,
                                   turn_mount_error_rad=1e-3)
        err = np.abs(f.gyro_correction - self.T_true).max()
        self.assertGreater(err, 1e-4)
        self.assertLess(err, 5e-3)


class TestUprightPose(unittest.TestCase):
    """The second gravity-fixed pose (procedure (g)): the bias from the two
    hanging poses, so it no longer tilts the upright lean."""

    @staticmethod
    def _upright_tilt(f, errors, g=9.81):
        """The lean (rad) the corrected reading shows at theta_p = 0."""
        Ta, ba = errors.accelerometer_correction()
        m = np.linalg.solve(Ta, [0.0, 0.0, g]) + ba
        c = f.accelerometer_correction @ (m - f.accelerometer_bias)
        return abs(math.atan2(c[1], c[2]))

    def test_bias_no_longer_tilts_the_upright_lean(self):
        sensors, errors = SensorModels(), _errors()
        # a large bias the ellipsoid fit recovers poorly from few orientations
        errors.accel_bias = np.array([0.2, -0.25, 0.15])
        kw = {"n_orientations": 20, "samples_per_orientation": 20}
        one = [self._upright_tilt(fit_sensor_calibration(sensors, errors, s, upright_pose=False,
                                                         **kw), errors) for s in range(4)]
        two = [self._upright_tilt(fit_sensor_calibration(sensors, errors, s, **kw), errors)
               for s in range(4)]
        # measured: hanging pose only 1.6e-4 - 3.1e-3 rad; both poses <= 3.8e-4
        # (the noise of two 2 s averages, 0.1 m/s^2 / sqrt(2000) / g ~ 2.3e-4)
        self.assertGreater(max(one), 1e-3)
        self.assertLess(max(two), 6e-4)

    def test_noise_free_poses_give_the_bias(self):
        sensors = SensorModels(accelerometer=AccelerometerParameters(noise_std=0.0))
        errors = _errors()
        f = fit_sensor_calibration(sensors, errors, 3)
        np.testing.assert_allclose(f.accelerometer_bias, errors.accel_bias, rtol=0, atol=1e-12)
        self.assertLess(self._upright_tilt(f, errors), 1e-9)


class TestInitialBiasCovariance(unittest.TestCase):

    def test_p0_diagonal(self):
        np.testing.assert_array_equal(EkfParameters().initial_covariance_diagonal(),
                                      [100.0, 100.0, 100.0, 9e-4, 9e-4])
        np.testing.assert_array_equal(EkfParameters.author().initial_covariance_diagonal(),
                                      [100.0] * 5)              # Fig 4.20: 1e2 I
        np.testing.assert_array_equal(
            EkfParameters(initial_bias_std=None, initial_covariance=3.0)
            .initial_covariance_diagonal(), [3.0] * 5)

    def test_p0_is_the_filters(self):
        from cmd_drake.estimation.ekf import EkfCore
        from cmd_drake.params import CmdParameters
        core = EkfCore(CmdParameters.prototype(), EkfParameters(initial_bias_std=0.02))
        s = core.initial_state()
        P = s[core.layout.P].reshape(5, 5)
        np.testing.assert_allclose(np.diag(P), [100.0, 100.0, 100.0, 4e-4, 4e-4])

    def test_bad_value(self):
        for bad in (0.0, -1.0, math.inf, "x"):
            with self.assertRaisesRegex(ParameterError, "initial_bias_std"):
                EkfParameters(initial_bias_std=bad)


class TestGapSeedsCampaign(unittest.TestCase):
    """10 runs of diagrams/campaigns/gap_seeds.yaml, in this process."""

    def test_ten_seeds_under_one_centimetre(self):
        from cmd_drake.campaign.execute import run_record
        from cmd_drake.campaign.spec import load_campaign
        spec = load_campaign(REPO / "diagrams" / "campaigns" / "gap_seeds.yaml", runs=10)
        self.assertEqual(spec.base_scenario().estimator.calibration_mode(), "fitted")
        rms = []
        for k in range(10):
            record, _ = run_record(spec, k)
            self.assertIn(record["status"], ("ok", "limit_violated"), record.get("message"))
            rms.append(record["metrics"]["rms_position_error_m"])
        rms = np.array(rms)
        self.assertGreaterEqual(int(np.sum(rms < 0.01)), 9, rms)
        self.assertLess(rms.max(), 0.015, rms)


if __name__ == "__main__":
    unittest.main()
