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
* the wheel radius from a turn on the spot on the floor each way (the
  calibrated gyro's yaw against the wheels' angles, simulated on the true
  robot, fitted with the drawing's wheel layout) is within 0.5 % of the
  true robot's for r_w 20 % above and below the model's (measured <= 1.3e-4
  over seeds 0-3), and a filter given it ends the 1 m step of
  balance_ekf.yaml within 2 cm of the truth on a robot whose wheels are
  20 % larger than its model's (measured 1.4 mm; with the model's r_w 206 mm);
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


_BUILT_RW = {}


def _sensors(seed, plant_r_w=None):
    """(the balance_ekf scenario's sensors, the errors its run with ``seed``
    draws); the diagram is built once (pitfall: systems with input ports are
    never garbage-collected).  ``plant_r_w``: the true robot's wheel radius
    instead (the model keeps the prototype's)."""
    if plant_r_w is not None:
        if plant_r_w not in _BUILT_RW:
            _BUILT_RW[plant_r_w] = build_diagram(load_scenario(
                REPO / "diagrams" / "balance_ekf.yaml",
                overrides=[f"plant.r_w={plant_r_w}", "model.r_w=0.02975"]))
        built = _BUILT_RW[plant_r_w]
    elif not _BUILT:
        _BUILT.append(build_diagram(load_scenario(REPO / "diagrams" / "balance_ekf.yaml")))
    if plant_r_w is None:
        built = _BUILT[0]
    ctx = built.diagram.CreateDefaultContext()
    built.diagram.SetRandomContext(ctx, RandomGenerator(seed))
    suite = built.estimation.sensors
    port = suite.get_sensor_errors_output_port()
    return suite, SensorErrors.from_vector(port.Eval(suite.GetMyContextFromRoot(ctx)))


class TestRotations(unittest.TestCase):
    """The calibration's rotation helpers agree with scipy's Rotation."""

    def test_against_scipy(self):
        from scipy.spatial.transform import Rotation

        from cmd_drake.calibration.simulated import rotation_from_vector, rotation_vector
        rng = np.random.default_rng(7)
        for scale in (1e-9, 1e-3, 0.3, 2.5):
            v = scale * rng.normal(size=3)
            R = Rotation.from_rotvec(v).as_matrix()
            np.testing.assert_allclose(rotation_from_vector(v), R, rtol=0, atol=1e-15)
            np.testing.assert_allclose(rotation_vector(R), v, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(rotation_from_vector(np.zeros(3)), np.eye(3))
        np.testing.assert_allclose(rotation_vector(np.eye(3)), np.zeros(3), atol=0)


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

    def test_wheel_radius_from_turns_on_the_floor(self):
        from cmd_drake.params import CmdParameters
        drawing = CmdParameters.prototype()           # the wheel layout as built
        for r_w in (0.0357, 0.0238):                  # the model's 0.02975 +-20 %
            for seed in range(3):
                with self.subTest(r_w=r_w, seed=seed):
                    s, e = _sensors(seed, r_w)
                    self.assertEqual(s.params.r_w, r_w)               # the true robot
                    f = fit_sensor_calibration(s, e, seed, drawing=drawing)
                    self.assertAlmostEqual(f.wheel_radius / r_w, 1.0, delta=5e-3)
        # the other procedures' results do not depend on the floor turns
        s, e = _sensors(0)
        a = fit_sensor_calibration(s, e, 0)
        b = fit_sensor_calibration(s, e, 0, floor_turns=False)
        self.assertIsNone(b.wheel_radius)
        np.testing.assert_array_equal(a.gyro_correction, b.gyro_correction)
        np.testing.assert_array_equal(a.accelerometer_correction, b.accelerometer_correction)

    def test_wheel_radius_fit_uses_the_gyro_yaw_and_the_drawing(self):
        from cmd_drake.calibration.simulated import fit_wheel_radius, simulate_floor_turn
        from cmd_drake.params import CmdParameters
        plant = CmdParameters.prototype(r_w=0.0357)
        rng = np.random.default_rng(0)
        turns = [simulate_floor_turn(plant, np.eye(3), np.zeros(3), 0.0, 1e-6, rng,
                                     angle_rad=a) for a in (2 * np.pi, -2 * np.pi)]
        drawing = CmdParameters.prototype()
        self.assertAlmostEqual(fit_wheel_radius(turns, np.eye(3), np.zeros(3), drawing,
                                                1000.0), 0.0357, delta=1e-6)
        # a gyro reading 2 % high about p_z, uncorrected: the radius 2 % high;
        # corrected with its matrix: right again
        D = np.diag([1.0, 1.0, 1.02])
        turns = [simulate_floor_turn(plant, D, np.zeros(3), 0.0, 1e-6, rng, angle_rad=a)
                 for a in (2 * np.pi, -2 * np.pi)]
        self.assertAlmostEqual(fit_wheel_radius(turns, np.eye(3), np.zeros(3), drawing,
                                                1000.0), 0.0357 * 1.02, delta=1e-6)
        self.assertAlmostEqual(fit_wheel_radius(turns, np.linalg.inv(D), np.zeros(3), drawing,
                                                1000.0), 0.0357, delta=1e-6)
        # wheels drawn 10 % further out than built: r_w / l is what a turn measures
        wide = CmdParameters.prototype(l=[1.1 * v for v in drawing.l])
        self.assertAlmostEqual(fit_wheel_radius(turns, np.linalg.inv(D), np.zeros(3), wide,
                                                1000.0), 0.0357 * 1.1, delta=1e-6)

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
        self.assertEqual(s.estimator.calibration_mode(), "fitted")    # what the scenario says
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

    def test_dead_reckoning_learns_the_wheel(self):
        """Wheels 20 % larger than the model's: with the fitted wheel radius
        the estimate ends within 2 cm of the truth (with the model's 206 mm)."""
        s = load_scenario(REPO / "diagrams" / "balance_ekf.yaml",
                          overrides=["plant.r_w=0.0357", "model.r_w=0.02975"])
        self.assertEqual((s.plant.r_w, s.model_params.r_w), (0.0357, 0.02975))
        m = run_scenario(s, plots=False).summary
        self.assertTrue(m["upright"])
        k_w = m["filter_calibration"]["wheel_scale"]
        self.assertAlmostEqual(k_w, 0.02975 / 0.0357, delta=5e-3 * 0.02975 / 0.0357)
        self.assertLess(m["final_position_estimate_error_m"], 0.02)

if __name__ == "__main__":
    unittest.main()
