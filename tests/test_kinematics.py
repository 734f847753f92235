"""Tests of `cmd_drake.model.kinematics` (thesis 3.1, the rows of Phi in 3.2.18).

The constraints are checked twice: with `CmdKinematics.constraint_residuals`
and with an independent 3-D computation of each contact point's velocity
(wheel centre at body ``(l_i, 0, 0)``, contact point at ``(l_i, 0, -r_w)``,
wheel spin ``dtheta_i`` about the body x axis, roller axis
``(cos alpha_i, sin alpha_i, 0)``).
"""

import math
import unittest

import numpy as np

from cmd_drake.model.kinematics import CmdKinematics, rotation
from cmd_drake.params import CmdParameters

LAYOUTS = {
    3: dict(alpha=[0.6, -0.9, 0.45], l=[-0.09, 0.01, 0.12]),
    4: dict(),  # the prototype
    5: dict(alpha=[0.5, -0.7, 0.8, -0.4, 1.0], l=[-0.15, -0.06, 0.02, 0.07, 0.16]),
}


def _kinematics(n_w):
    return CmdKinematics(CmdParameters.prototype(**LAYOUTS[n_w]))


def _contact_residuals_3d(params, v, dtheta, dOmega):
    """No-slip and rolling residuals from first principles (3.1.5, 3.1.7).

    Velocity of the ground contact point of wheel i, as a point of the wheel:
    ``v_b + omega_b x r_i + dtheta_i e_x x (-r_w e_z)``.  No slip along the
    roller axis ``u_p``; the roller (radius r_r, spinning at dOmega_i about
    u_p) rolls without slip across it: ``v_C . u_t + r_r dOmega_i = 0`` with
    ``u_t = e_z x u_p``.
    """
    vx, vy, dphi = v[:3]
    e_x, e_z = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    v_b = np.array([vx, vy, 0.0])
    omega_b = dphi * e_z
    no_slip, rolling = [], []
    for a, l, dth, dom in zip(params.alpha, params.l, dtheta, dOmega):
        r_centre = np.array([l, 0.0, 0.0])
        v_C = v_b + np.cross(omega_b, r_centre) + np.cross(dth * e_x, -params.r_w * e_z)
        u_p = np.array([math.cos(a), math.sin(a), 0.0])
        u_t = np.cross(e_z, u_p)
        no_slip.append(v_C @ u_p)
        rolling.append(v_C @ u_t + params.r_r * dom)
    return np.array(no_slip), np.array(rolling)


class TestConstraints(unittest.TestCase):

    def test_rates_satisfy_no_slip_and_rolling(self):
        rng = np.random.default_rng(1)
        for n_w in (3, 4, 5):
            k = _kinematics(n_w)
            for _ in range(50):
                v = rng.uniform(-2, 2, 4)
                dtheta = k.wheel_rates(v)
                dOmega = k.roller_rates(v)
                scale = np.max(np.abs(v))  # residuals are velocities (m/s)
                with self.subTest(n_w=n_w, v=v):
                    self.assertEqual(dtheta.shape, (n_w,))
                    ns, ro = k.constraint_residuals(v, dtheta, dOmega)
                    # measured: below 1.1e-15 |v| for 1000 samples of each layout
                    self.assertLess(np.max(np.abs(ns)), 4e-15 * scale)
                    self.assertLess(np.max(np.abs(ro)), 4e-15 * scale)
                    ns3, ro3 = _contact_residuals_3d(k.params, v, dtheta, dOmega)
                    self.assertLess(np.max(np.abs(ns3)), 4e-15 * scale)
                    self.assertLess(np.max(np.abs(ro3)), 4e-15 * scale)

    def test_residuals_detect_violations(self):
        k = _kinematics(4)
        v = np.array([0.3, -0.2, 0.5, 0.1])
        dtheta = k.wheel_rates(v)
        dOmega = k.roller_rates(v)
        ns, ro = k.constraint_residuals(v, dtheta + np.array([0, 1.0, 0, 0]), dOmega)
        self.assertGreater(abs(ns[1]), 1e-3)
        ns, ro = k.constraint_residuals(v, dtheta, dOmega + 1.0)
        np.testing.assert_allclose(ro, k.params.r_r, rtol=1e-12)
        # the module's residuals agree with the independent 3-D ones off the constraint too
        rng = np.random.default_rng(2)
        for _ in range(10):
            d1, d2 = rng.normal(size=4), rng.normal(size=4)
            a = k.constraint_residuals(v, d1, d2)
            b = _contact_residuals_3d(k.params, v, d1, d2)
            np.testing.assert_allclose(a[0], b[0], atol=1e-15)
            np.testing.assert_allclose(a[1], b[1], atol=1e-15)

    def test_closed_forms(self):
        """dtheta_i = -(cot a_i vx + vy + l_i dphi)/r_w (3.1.5); dOmega_i = vx/(r_r sin a_i)."""
        k = _kinematics(5)
        P = k.params
        v = np.array([0.4, -0.7, 1.3, 2.0])
        for i, (a, l) in enumerate(zip(P.alpha, P.l)):
            self.assertAlmostEqual(k.wheel_rates(v)[i],
                                   -(v[0] / math.tan(a) + v[1] + l * v[2]) / P.r_w, places=12)
            self.assertAlmostEqual(k.roller_rates(v)[i], v[0] / (P.r_r * math.sin(a)), places=10)
        # the pitch rate does not enter the wheel rates relative to the yaw frame
        np.testing.assert_array_equal(k.wheel_rates(v), k.wheel_rates(np.r_[v[:3], -5.0]))
        # batch evaluation, one row per sample
        V = np.array([v, 2 * v])
        np.testing.assert_allclose(k.wheel_rates(V).T[1], k.wheel_rates(2 * v), rtol=1e-15)

    def test_text_roller_rows_violate_rolling(self):
        """(3.2.18)'s printed roller rows 2cos(phi)cos(alpha_i)/r_r do not satisfy
        the rolling constraint (oracle README item 4), which is why the code's
        ``cos(phi)/(r_r sin alpha_i)`` is the default."""
        rng = np.random.default_rng(3)
        for n_w in (3, 4, 5):
            k = _kinematics(n_w)
            v = np.r_[rng.uniform(0.2, 1.0), rng.uniform(-1, 1, 3)]
            dtheta = k.wheel_rates(v)
            ns, ro = k.constraint_residuals(v, dtheta, k.roller_rates(v, variant="text"))
            self.assertLess(np.max(np.abs(ns)), 1e-15)
            # a residual of the order of vx (m/s), not rounding
            self.assertGreater(np.max(np.abs(ro)), 0.1 * v[0])
            ns3, ro3 = _contact_residuals_3d(k.params, v, dtheta, k.roller_rates(v, "text"))
            self.assertGreater(np.max(np.abs(ro3)), 0.1 * v[0])
        with self.assertRaisesRegex(ValueError, "variant"):
            k.roller_rates(v, variant="paper")


class TestMaps(unittest.TestCase):

    def test_forward_inverts_inverse(self):
        rng = np.random.default_rng(4)
        for n_w in (3, 4, 5):
            k = _kinematics(n_w)
            self.assertEqual(k.forward_rank, 3)
            for _ in range(20):
                v = rng.uniform(-2, 2, 4)
                with self.subTest(n_w=n_w):
                    np.testing.assert_allclose(
                        k.body_velocity_from_wheels(k.wheel_rates(v)), v[:3], rtol=0, atol=1e-13)

    def test_forward_is_least_squares(self):
        """For n_w > 3 inconsistent rates (slip) are projected: the residual is
        orthogonal to the columns of W (normal equations)."""
        rng = np.random.default_rng(5)
        for n_w in (4, 5):
            k = _kinematics(n_w)
            W = k.wheel_matrix
            dtheta = rng.normal(size=n_w) * 30
            v_hat = k.body_velocity_from_wheels(dtheta)
            np.testing.assert_allclose(W.T @ (W @ v_hat - dtheta), 0, atol=1e-9)
            self.assertGreater(np.linalg.norm(W @ v_hat - dtheta), 1e-3)

    def test_wheel_matrix(self):
        k = _kinematics(4)
        P = k.params
        for i, (a, l) in enumerate(zip(P.alpha, P.l)):
            np.testing.assert_allclose(k.wheel_matrix[i],
                                       -np.array([1 / math.tan(a), 1, l]) / P.r_w,
                                       rtol=1e-15)

    def test_inertial_frame_agrees_with_body_frame(self):
        """The printed Phi rows (3.2.18), written out here independently:
        dtheta_i = -(cos(a_i+phi) dx + sin(a_i+phi) dy)/(r_w sin a_i) - l_i dphi / r_w."""
        rng = np.random.default_rng(6)
        for n_w in (3, 4, 5):
            k = _kinematics(n_w)
            P = k.params
            for _ in range(20):
                phi = rng.uniform(-math.pi, math.pi)
                dx, dy, dphi = rng.uniform(-1, 1, 3)
                a, l = np.asarray(P.alpha), np.asarray(P.l)
                expected = (-(np.cos(a + phi) * dx + np.sin(a + phi) * dy) / (P.r_w * np.sin(a))
                            - l * dphi / P.r_w)
                np.testing.assert_allclose(k.wheel_rates_inertial(phi, dx, dy, dphi), expected,
                                           rtol=1e-12, atol=1e-12)
                vb = k.body_velocity(phi, dx, dy, dphi)
                np.testing.assert_allclose(vb[:2], rotation(phi).T @ [dx, dy], atol=1e-15)
                np.testing.assert_allclose(k.wheel_rates(vb), expected, rtol=1e-12, atol=1e-12)
                np.testing.assert_allclose(k.inertial_velocity(phi, *vb), [dx, dy, dphi],
                                           atol=1e-15)

    def test_encoders(self):
        """Encoders read the wheel relative to the pendulum: dtheta_i - dtheta_p (4.5.1)."""
        rng = np.random.default_rng(7)
        for n_w in (3, 4, 5):
            k = _kinematics(n_w)
            v = rng.uniform(-1, 1, 4)
            enc = k.encoder_rates(v)
            np.testing.assert_allclose(enc, k.wheel_rates(v) - v[3], rtol=1e-15)
            self.assertFalse(np.allclose(enc, k.wheel_rates(v)))
            np.testing.assert_allclose(k.body_velocity_from_encoders(enc, v[3]), v[:3], atol=1e-13)


if __name__ == "__main__":
    unittest.main()
