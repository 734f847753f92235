"""The simulated calibration procedures (``calibrated: fitted``, `cmd_drake.calibration.simulated`).

* the fit recovers, over seeds 0-4 of the default (MPU9250-class) sensors,
  the accelerometer bias within 6e-3 m/s^2 (0.6 mg; the drawn bias has std
  0.05 m/s^2), ``T^T T`` (scale and non-orthogonality, what a norm fit can
  see) within 3e-3, the gyro's scale about p within 2e-4 (the drawn error
  is up to 3 %) and the standstill ``b_r`` within 5e-4 rad/s (the drawn bias
  has std 1e-2 rad/s);
* the ellipsoid fit alone cannot see a rotation of the sensor frame (seed
  0: 0.0197 rad about p_x); the alignment hanging from the wheel axis
  (theta_p = pi) removes its tilt about p_x and p_y to below 1e-3 rad
  (measured <= 8.1e-4 over seeds 0-4) and leaves the part about p_z (the
  gravity axis of that pose) unchanged;
* the gyro matrix from the swing and the turns about p_y and p_z, each
  repeated with the robot reversed on the rig, is within 1e-3 of the true
  one (measured <= 4.4e-4 with the 2 mrad rig tilt and 0.3 mrad placement
  error assumed; one turn each: <= 5.5e-3);
* the seeds are the scenario's: a run's errors are drawn in the Context
  (``Diagram.SetRandomContext(context, RandomGenerator(seed))`` on the
  balance_ekf diagram, read from the sensors' ``sensor_errors`` output; the
  numbers above were re-measured when the draws moved there);
* ``calibrated: fitted``, the calibration balance_ekf.yaml runs with, on
  seed 0 meets issue 4's 0.005 rad (measured 3.0e-4) and the scenario's
  2 cm (measured 0.6 mm).
"""

import unittest
from pathlib import Path

import numpy as np
from pydrake.common import RandomGenerator

from cmd_drake.calibration.simulated import fit_sensor_calibration
from cmd_drake.config.ekf import EkfEstimatorConfig
from cmd_drake.diagram import build as build_diagram
from cmd_drake.errors import ParameterError
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.sensors import SensorErrors

REPO = Path(__file__).resolve().parents[1]
_BUILT = []


def _sensors(seed):
    """(the balance_ekf scenario's sensors, the errors its run with ``seed``
    draws); the diagram is built once (pitfall: systems with input ports are
    never garbage-collected)."""
    if not _BUILT:
        _BUILT.append(build_diagram(load_scenario(REPO / "diagrams" / "balance_ekf.yaml")))
    built = _BUILT[0]
    ctx = built.diagram.CreateDefaultContext()
    built.diagram.SetRandomContext(ctx, RandomGenerator(seed))
    suite = built.estimation.sensors
    port = suite.get_sensor_errors_output_port()
    return suite, SensorErrors.from_vector(port.Eval(suite.GetMyContextFromRoot(ctx)))


class TestFittedCalibration(unittest.TestCase):

    def test_recovers_bias_scale_and_b_r(self):
        for seed in range(5):
            with self.subTest(seed=seed):
                s, e = _sensors(seed)
                f = fit_sensor_calibration(s, e, seed)
                Ta, ba = e.accelerometer_correction()
                np.testing.assert_allclose(f.accelerometer_bias, ba, rtol=0, atol=6e-3)
                self.assertGreater(np.abs(ba).max(), 0.02)      # there was a bias to find
                T = f.accelerometer_correction
                np.testing.assert_allclose(T.T @ T, Ta.T @ Ta, rtol=0, atol=3e-3)
                Tg = e.gyro_correction()
                true_scale = np.linalg.inv(Tg)[0, 0]
                self.assertAlmostEqual(f.gyro_scale_p, true_scale, delta=2e-4)
                self.assertGreater(abs(true_scale - 1.0), 2e-4)
                true_b_r = (Tg @ e.gyro_initial_bias)[2]
                self.assertAlmostEqual(f.b_r, true_b_r, delta=5e-4)

    def test_hanging_alignment_removes_the_tilt(self):
        for seed in range(5):
            with self.subTest(seed=seed):
                s, e = _sensors(seed)
                f = fit_sensor_calibration(s, e, seed)
                # the ellipsoid fit alone: upper triangular, off by a rotation
                np.testing.assert_allclose(np.tril(f.ellipsoid_correction, -1), 0.0, atol=1e-15)
                Ta, _ = e.accelerometer_correction()
                R = f.accelerometer_correction @ np.linalg.inv(Ta)
                np.testing.assert_allclose(R.T @ R, np.eye(3), atol=3e-3)
                self.assertGreater(np.linalg.norm(f.ellipsoid_residual_rotation[:2]), 5e-3)
                # after the hanging alignment: tilt about p_x, p_y below 1 mrad
                np.testing.assert_array_less(np.abs(f.residual_rotation[:2]), 1e-3)
                self.assertAlmostEqual(f.hanging_alignment[2], 0.0, delta=1e-15)
                # about p_z (gravity when hanging): unobservable, unchanged
                self.assertAlmostEqual(f.residual_rotation[2],
                                       f.ellipsoid_residual_rotation[2], delta=1e-3)
        without = fit_sensor_calibration(*_sensors(0), 0, align_hanging=False)
        np.testing.assert_allclose(without.accelerometer_correction,
                                   without.ellipsoid_correction, atol=0)
        self.assertGreater(abs(without.residual_rotation[0]), 0.01)    # seed 0: 0.0197

    def test_gyro_matrix_from_the_swing_and_two_turns(self):
        for seed in range(5):
            with self.subTest(seed=seed):
                s, e = _sensors(seed)
                f = fit_sensor_calibration(s, e, seed)
                Tg = e.gyro_correction()
                np.testing.assert_allclose(f.gyro_correction, Tg, rtol=0, atol=1e-3)
                self.assertGreater(np.abs(Tg - np.diag(np.diag(Tg))).max(), 1e-2)
                np.testing.assert_allclose(f.initial_bias, (Tg @ e.gyro_initial_bias)[:2],
                                           rtol=0, atol=2e-4)
        one_turn = fit_sensor_calibration(*_sensors(0), 0, turn_reversal=False)
        self.assertGreater(np.abs(one_turn.gyro_correction - _sensors(0)[1].gyro_correction())
                           .max(), 2e-3)                       # measured 4.5e-3
        only_p = fit_sensor_calibration(*_sensors(0), 0, gyro_turns=False)
        np.testing.assert_allclose(only_p.gyro_correction,
                                   np.diag([1.0 / only_p.gyro_scale_p, 1.0, 1.0]))

    def test_reproducible_and_seeded(self):
        a = fit_sensor_calibration(*_sensors(1), 1)
        b = fit_sensor_calibration(*_sensors(1), 1)
        c = fit_sensor_calibration(*_sensors(1), 2)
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
        self.assertEqual(s.ekf.calibration_mode(), "fitted")    # what the scenario says
        r = run_scenario(s, plots=False)
        m = r.summary
        self.assertTrue(m["upright"])
        self.assertEqual(m["estimator_info"]["calibrated"], "fitted")
        # the filter ran with the procedures' result on this run's drawn
        # errors (computed at its initialization), not with their inverse
        cal, drawn = m["filter_calibration"], m["sensor_errors"]
        np.testing.assert_allclose(cal["accelerometer_bias"], drawn["accelerometer_bias_m_s2"],
                                   rtol=0, atol=6e-3)
        self.assertGreater(np.abs(np.subtract(cal["accelerometer_bias"],
                                              drawn["accelerometer_bias_m_s2"])).max(), 0)
        # issue 4's bound (measured 3.0e-4 rad; before the P_0 and velocity Q
        # of issue 11 item 6 1.2e-3; without the hanging alignment 2.16e-2)
        self.assertLess(m["rms_theta_p_estimate_error_rad"], 0.005)
        # the scenario's 2 cm (measured 0.6 mm; before issue 11 item 6 12.7 mm)
        self.assertLess(abs(r.states[-1, 1] - 1.0), 0.02)
        self.assertLess(m["final_position_estimate_error_m"], 0.01)

if __name__ == "__main__":
    unittest.main()
