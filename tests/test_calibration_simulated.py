"""The simulated calibration procedures (``calibrated: fitted``, `cmd_drake.calibration.simulated`).

* the fit recovers, over seeds 0-4 of the default (MPU9250-class) sensors,
  the accelerometer bias within 6e-3 m/s^2 (0.6 mg; the drawn bias has std
  0.05 m/s^2), ``T^T T`` (scale and non-orthogonality, what a norm fit can
  see) within 3e-3, the gyro's scale about p within 2e-4 (the drawn error
  is up to 3 %) and the standstill ``b_r`` within 5e-4 rad/s (the drawn bias
  has std 1e-2 rad/s);
* what it cannot see: a rotation of the sensor frame, i.e. the true
  ``T`` differs from the fitted one by a rotation, which is reported;
* ``calibrated: fitted`` closes balance_ekf.yaml on the estimate upright, its
  theta_p estimate error between the ideal calibration's and the
  uncalibrated one's, and the robot within 0.6 m of its target: the residual
  tilt (0.016 rad about p_x for seed 0) is a pitch offset, so the robot
  does *not* meet the scenario's 2 cm bound -- why ``fitted`` is not the
  default (the table in the report; `EkfEstimatorConfig.calibrated`).
"""

import dataclasses
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.calibration.simulated import fit_sensor_calibration
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.ekf import EkfEstimatorConfig
from cmd_drake.systems.sensor_suite import SensorModels

REPO = Path(__file__).resolve().parents[1]


def _sensors(seed):
    p = CmdParameters.prototype()
    enc, gyro, acc = EkfEstimatorConfig(seed=seed).sensor_parameters(p.g)
    return SensorModels(p, enc, gyro, acc)


class TestFittedCalibration(unittest.TestCase):

    def test_recovers_bias_scale_and_b_r(self):
        for seed in range(5):
            with self.subTest(seed=seed):
                s = _sensors(seed)
                f = fit_sensor_calibration(s, seed)
                Ta, ba = s.accelerometer_correction()
                np.testing.assert_allclose(f.accelerometer_bias, ba, rtol=0, atol=6e-3)
                self.assertGreater(np.abs(ba).max(), 0.02)      # there was a bias to find
                T = f.accelerometer_correction
                np.testing.assert_allclose(T.T @ T, Ta.T @ Ta, rtol=0, atol=3e-3)
                Tg = s.gyro_correction()
                true_scale = np.linalg.inv(Tg)[0, 0]
                self.assertAlmostEqual(f.gyro_scale_p, true_scale, delta=2e-4)
                self.assertGreater(abs(true_scale - 1.0), 2e-4)
                true_b_r = (Tg @ s.gyro_initial_bias)[2]
                self.assertAlmostEqual(f.b_r, true_b_r, delta=5e-4)

    def test_rotation_of_the_sensor_frame_is_unseen(self):
        s = _sensors(0)
        f = fit_sensor_calibration(s, 0)
        Ta, _ = s.accelerometer_correction()
        R = f.accelerometer_correction @ np.linalg.inv(Ta)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=3e-3)     # a rotation ...
        self.assertGreater(np.linalg.norm(f.residual_rotation), 5e-3)  # ... that is not I
        np.testing.assert_allclose(np.tril(f.accelerometer_correction, -1), 0.0, atol=1e-15)

    def test_reproducible_and_seeded(self):
        a = fit_sensor_calibration(_sensors(1), 1)
        b = fit_sensor_calibration(_sensors(1), 1)
        c = fit_sensor_calibration(_sensors(1), 2)
        np.testing.assert_array_equal(a.accelerometer_bias, b.accelerometer_bias)
        self.assertNotEqual(a.b_r, c.b_r)

    def test_modes_validate(self):
        for ok in (True, False, "ideal", "fitted", "none"):
            EkfEstimatorConfig(calibrated=ok).validate()
        with self.assertRaisesRegex(ParameterError, "estimator.calibrated"):
            EkfEstimatorConfig(calibrated="perfect").validate()
        self.assertEqual(EkfEstimatorConfig(calibrated=True).calibration_mode(), "ideal")
        self.assertEqual(EkfEstimatorConfig(calibrated=False).calibration_mode(), "none")


class TestBalanceWithFittedCalibration(unittest.TestCase):

    def test_balance_ekf_fitted(self):
        s = load_scenario(REPO / "diagrams" / "balance_ekf.yaml")
        self.assertEqual(s.ekf.calibration_mode(), "ideal")     # the documented default
        s = s.replace(ekf=dataclasses.replace(s.ekf, calibrated="fitted"))
        r = run_scenario(s, plots=False)
        m = r.summary
        self.assertTrue(m["upright"])
        rms = m["rms_theta_p_estimate_error_rad"]
        # between the ideal calibration (4e-4 rad) and none (3.0e-2 rad)
        self.assertGreater(rms, 0.005)       # misses issue 4's bound: the unseen tilt
        self.assertLess(rms, 0.03)
        self.assertLess(abs(r.states[-1, 1] - 1.0), 0.6)
        self.assertLess(m["final_position_estimate_error_m"], 0.01)


if __name__ == "__main__":
    unittest.main()
