"""The EKF's process and measurement model (thesis 4.6) against the author's
generated functions (oracle_ekf.json) and against the kinematics."""

import math
import unittest

import numpy as np

from cmd_drake.errors import DomainError
from cmd_drake.estimation import ekf_model as ekf
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.params import CmdParameters
from tests._shared import load_oracle, rel_err

TOL = 1e-10       # oracle README, closed-form values
TOL_H = 1e-6      # the oracle's H is a finite difference


def numeric_jacobian(fun, x, step=1e-7):
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(len(x)):
        e = np.zeros_like(x)
        e[j] = step
        cols.append((fun(x + e) - fun(x - e)) / (2 * step))
    return np.column_stack(cols)


class TestOracle(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.d = load_oracle("oracle_ekf.json")
        cls.model = ekf.EkfMeasurementModel(CmdParameters())

    def _compare(self, key, fun, tol):
        d = self.d
        got = [fun(x, u, tp, dt) for x, u, tp, dt in zip(d["x"], d["u"], d["theta_prev"], d["dt"])]
        err = rel_err(got, d[key])
        self.assertLess(err, tol, f"{key}: relative error {err:.2e}")

    def test_samples(self):
        self.assertEqual(len(self.d["x"]), 51)
        self.assertEqual(len(self.d["h"][0]), 4 + 3)

    def test_f(self):
        self._compare("f", lambda x, u, tp, dt: ekf.f(x, u, dt), TOL)

    def test_F(self):
        self._compare("F", lambda x, u, tp, dt: ekf.F(x, u, dt), TOL)

    def test_h(self):
        self._compare("h", self.model.h, TOL)

    def test_H(self):
        self._compare("H", self.model.H, TOL_H)

    def test_module_functions_match_class(self):
        d = self.d
        p = CmdParameters()
        i = 7
        args = (d["x"][i], d["u"][i], d["theta_prev"][i], d["dt"][i])
        np.testing.assert_array_equal(ekf.h(*args, p), self.model.h(*args))
        np.testing.assert_array_equal(ekf.H(*args, p), self.model.H(*args))


LAYOUTS = {
    "n3": dict(alpha=[0.5, -0.7, 0.9], l=[-0.1, 0.02, 0.12]),
    "n4": dict(),
    "n5": dict(alpha=[0.6, -0.6, 0.4, -0.8, 0.7], l=[-0.2, -0.1, 0.0, 0.1, 0.2]),
}


class TestGeneralLayouts(unittest.TestCase):
    def setUp(self):
        self.rng = np.random.default_rng(4)

    def test_jacobians_match_finite_differences(self):
        for name, kw in LAYOUTS.items():
            params = CmdParameters(**kw)
            m = ekf.EkfMeasurementModel(params, b_r=0.013)
            for _ in range(5):
                x = self.rng.uniform(-1, 1, 5)
                u = self.rng.uniform(-2, 2, 3)
                tp = self.rng.uniform(-5, 5, params.n_w)
                dt = self.rng.uniform(1e-3, 2e-2)
                with self.subTest(layout=name):
                    Hn = numeric_jacobian(lambda y: m.h(y, u, tp, dt), x)
                    self.assertEqual(m.H(x, u, tp, dt).shape, (params.n_w + 3, 5))
                    self.assertLess(rel_err(m.H(x, u, tp, dt), Hn), 1e-7)
                    Fn = numeric_jacobian(lambda y: ekf.f(y, u, dt), x)
                    self.assertLess(rel_err(ekf.F(x, u, dt), Fn), 1e-7)

    def test_consistent_motion_is_predicted_exactly(self):
        """A body moving at (vx, vy, dphi, dtheta_p) with leaning pitch: the gyro
        reads the rates rotated into the pendulum frame plus the biases; the
        predicted encoders equal the kinematic encoder increments (4.5.1,
        3.1.5), the pseudo-measurement is zero and the gravity rows match an
        accelerometer at rest."""
        for name, kw in LAYOUTS.items():
            params = CmdParameters(**kw)
            kin = CmdKinematics(params)
            m = ekf.EkfMeasurementModel(params, b_r=0.02)
            theta_p, vx, vy, dphi, dtheta_p = 0.3, 0.4, -0.25, 1.3, -0.7
            b_p, b_q, b_r = 0.05, -0.03, 0.02
            # body rate (dtheta_p, 0, dphi) in the yaw frame, seen in the pendulum frame
            s, c = math.sin(theta_p), math.cos(theta_p)
            u = np.array([dtheta_p + b_p, s * dphi + b_q, c * dphi + b_r])
            x = np.array([theta_p, vx, vy, b_p, b_q])
            tp = self.rng.uniform(-3, 3, params.n_w)
            dt = 0.004
            z = m.h(x, u, tp, dt)
            expected = tp + dt * kin.encoder_rates([vx, vy, dphi, dtheta_p])
            with self.subTest(layout=name):
                np.testing.assert_allclose(z[:params.n_w], expected, rtol=0, atol=1e-14)
                self.assertAlmostEqual(z[-1], 0.0, places=14)
                g_p = 9.81 * np.array([0.0, s, c]) + np.array([2.0, 0.0, 0.0])  # plus a_x
                np.testing.assert_allclose(z[params.n_w:params.n_w + 2],
                                           ekf.accelerometer_measurement(g_p), atol=1e-14)
                np.testing.assert_allclose(ekf.body_rates(x, u, b_r), [dtheta_p, dphi, 0.0],
                                           atol=1e-14)
                np.testing.assert_allclose(ekf.f(x, u, dt)[0], theta_p + dt * dtheta_p, atol=1e-15)


class TestNoiseAndErrors(unittest.TestCase):
    def test_noise_scale_grows_away_from_g(self):
        self.assertAlmostEqual(ekf.accelerometer_noise_scale(9.81, 9.81, 5.0), 2.0)
        lo = ekf.accelerometer_noise_scale(9.9, 9.81, 5.0)
        hi = ekf.accelerometer_noise_scale(11.0, 9.81, 5.0)
        self.assertGreater(hi, lo)
        self.assertGreater(lo, 2.0)
        self.assertAlmostEqual(ekf.accelerometer_noise_scale(9.7, 9.81, 5.0),
                               ekf.accelerometer_noise_scale(9.92, 9.81, 5.0), places=12)

    def test_measurement_noise_layout(self):
        R = ekf.measurement_noise(3, a_norm=12.0, K=2.0)
        self.assertEqual(R.shape, (6, 6))
        np.testing.assert_array_equal(np.diag(R)[:3], 100.0)
        self.assertAlmostEqual(R[3, 3], 10.0 * (1 + math.exp(2.0 * (12.0 - 9.81))))
        self.assertEqual(R[3, 3], R[4, 4])
        self.assertEqual(R[5, 5], 10.0)
        self.assertEqual(ekf.PROCESS_NOISE.shape, (5, 5))

    def test_bad_inputs(self):
        m = ekf.EkfMeasurementModel(CmdParameters())
        x, u, tp = np.zeros(5), np.zeros(3), np.zeros(4)
        cases = [
            (lambda: ekf.f(np.zeros(4), u, 1e-3), "x"),
            (lambda: ekf.F(x, np.zeros(2), 1e-3), "u"),
            (lambda: ekf.f(x, u, 0.0), "dt"),
            (lambda: ekf.f(x, u, float("nan")), "dt"),
            (lambda: m.h(x, u, np.zeros(3), 1e-3), "theta_prev"),
            (lambda: m.H(x, u, tp, -1e-3), "dt"),
            (lambda: ekf.accelerometer_measurement([1.0, float("nan"), 1.0]), "a"),
            (lambda: ekf.accelerometer_measurement([1.0, 0.0, 0.0]), "a"),
        ]
        for fun, field in cases:
            with self.subTest(field=field), self.assertRaises(DomainError) as cm:
                fun()
            self.assertTrue(str(cm.exception).startswith(field + ":"), str(cm.exception))
            self.assertNotIn("\n", str(cm.exception))


if __name__ == "__main__":
    unittest.main()
