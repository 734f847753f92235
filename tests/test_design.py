"""Design analysis of thesis 3.3 (cmd_drake.design): per-wheel accelerations,
acceleration sets, power, CoM height.  Pure math, no Simulator.

Thesis numbers are checked with a stated tolerance where we reproduce them;
where we do not, the test pins our number and the docstring gives the reason
(docs/api/guide/design.md)."""

import math
import unittest
import warnings

import numpy as np

from cmd_drake.design import acceleration as A, power as W, sets as S
from cmd_drake.params import CmdParameters

EX, EY = [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]
S3A, S3B = A.ORDERINGS["3: a,-a,a"], A.ORDERINGS["3: a,a,-a"]
S4A, S4B = A.ORDERINGS["4: a,-a,a,-a"], A.ORDERINGS["4: a,-a,-a,a"]


class AccelerationPerWheelTest(unittest.TestCase):
    """3.3.1-3.3.4, Figs 3.2-3.4."""

    def test_best_roller_angle_three_wheels_is_14_deg(self):
        # thesis +-14 deg for both orderings; ours 13.3 and 13.1 deg (tolerance 1 deg)
        for s in (S3A, S3B):
            self.assertAlmostEqual(math.degrees(A.best_accel_angle(s)), 14.0, delta=1.0)

    def test_best_roller_angle_four_wheels_is_15_5_deg(self):
        # thesis +-15.5 deg; ours 15.0 deg (tolerance 1 deg)
        for s in (S4A, S4B):
            self.assertAlmostEqual(math.degrees(A.best_accel_angle(s)), 15.5, delta=1.0)
        # and it lies above the three-wheel angle, as the thesis says
        self.assertGreater(A.best_accel_angle(S4B), A.best_accel_angle(S3A))

    def test_closed_form_3_3_4(self):
        P = CmdParameters.prototype()
        for a in (0.1, 0.3, 0.7, 1.2):
            row = A.contributions(S4B, [a])[0, 0]
            np.testing.assert_allclose(np.abs(row), A.dvx_closed_form_4(a, P), rtol=1e-12)
        # its maximum: tan a* = sqrt(4 I_wx / (m_t r_w^2))
        m_t = P.m_p + 4 * P.m_w
        a_star = math.atan(math.sqrt(4 * P.I_wx / (m_t * P.r_w ** 2)))
        self.assertAlmostEqual(A.best_accel_angle(S4B), a_star, delta=1e-6)

    def test_equal_contributions_only_for_a_minus_a_minus_a_a(self):
        for a in np.radians([10, 15, 30, 45, 70]):
            self.assertLess(A.equal_dvx_spread(S4B, a), 1e-12)
            for s in (S4A, S3A, S3B):
                self.assertGreater(A.equal_dvx_spread(s, a), 0.01)

    def test_central_wheel_gain_is_6_3_percent(self):
        # thesis 6.3 %; ours 6.0 % (tolerance 0.5 percentage points); the outer
        # wheels of [a, -a, a] contribute equally (3.3.2)
        self.assertAlmostEqual(A.central_wheel_gain_percent(), 6.3, delta=0.5)
        row = A.contributions(S3A, [0.4])[0, 0]
        self.assertAlmostEqual(row[0], row[2], places=12)
        # independent of a in this model (both terms of 3.3.2 scale alike)
        self.assertAlmostEqual(A.central_wheel_gain_percent(a=0.3),
                               A.central_wheel_gain_percent(a=1.1), places=9)

    def test_ordering_gain_differs_from_thesis(self):
        """Thesis: [a, -a, a] gives 3.7 % more dvx than [a, a, -a].  Ours: 1.38 %
        with l = (-0.105, 0, 0.105); the gain grows with the spacing d (only
        [a, a, -a] couples dvx to yaw through the wheels' spin inertia) and the
        thesis does not state d; 3.7 % needs d ~ 0.2 m.  Reported, not tuned."""
        g = A.ordering_dvx_gain_percent()
        self.assertAlmostEqual(g, 1.375, delta=0.01)
        self.assertGreater(A.ordering_dvx_gain_percent(d=0.2), 3.5)
        self.assertLess(A.ordering_dvx_gain_percent(d=0.063), g)

    def test_dvy_row_independent_of_roller_angle_four_wheels(self):
        for s in (S4A, S4B):
            C = A.contributions(s, np.radians([10, 30, 60]))[:, 1, :]
            np.testing.assert_allclose(C, np.broadcast_to(C[0], C.shape), rtol=1e-12)


class AccelerationSetsTest(unittest.TestCase):
    """3.3.5, Figs 3.5-3.6."""

    def test_zonotope_volume_matches_hull(self):
        for s in (S3A, S4A, S4B):
            T = S.torque_map(A.layout(s, 0.6))
            self.assertAlmostEqual(S.maximal_set_volume(T, 0.18) /
                                   S.hull_volume(S.maximal_set_vertices(T, 0.18)), 1.0, places=9)

    def test_least_squares_equals_maximal_for_three_wheels(self):
        T = S.torque_map(A.layout(S3A, math.pi / 4))
        v = S.set_volumes(A.layout(S3A, math.pi / 4), 0.1845)
        self.assertAlmostEqual(v["least_squares"] / v["maximal"], 1.0, places=9)
        self.assertEqual(len(S.least_squares_set_vertices(T, 0.1)), 8)

    def test_least_squares_set_inside_maximal_for_four_wheels(self):
        for s in (S4A, S4B):
            T = S.torque_map(A.layout(s, math.pi / 4))
            Vl = S.least_squares_set_vertices(T, 0.1845)
            tau = Vl @ np.linalg.pinv(T).T
            self.assertLessEqual(np.abs(tau).max(), 0.1845 * (1 + 1e-9))
            np.testing.assert_allclose(tau @ T.T, Vl, atol=1e-9)  # realised exactly
            Vm = S.maximal_set_vertices(T, 0.1845)
            self.assertAlmostEqual(S.hull_volume(np.vstack([Vm, Vl])),
                                   S.maximal_set_volume(T, 0.1845), delta=1e-6)
            self.assertLess(S.least_squares_set_volume(T, 0.1845),
                            0.75 * S.maximal_set_volume(T, 0.1845))

    def test_prototype_volumes(self):
        # the numbers design.json reports (prototype, 0.1845 N m)
        v = S.set_volumes(CmdParameters.prototype(), 0.1845)
        self.assertAlmostEqual(v["maximal"], 10213.5, delta=0.5)
        self.assertAlmostEqual(v["least_squares"], 6809.0, delta=0.5)

    def test_a_minus_a_minus_a_a_has_larger_planar_sets(self):
        """Thesis (Fig 3.6): [pi/4, -pi/4, -pi/4, pi/4] gives greater (dvx, dvy)
        sets at ddphi = 0 than [a, -a, a, -a].  Ours: maximal 164.8 vs 158.9,
        least-squares 164.8 vs 133.6 (m/s^2)^2."""
        Ta = S.torque_map(A.layout(S4A, math.pi / 4))
        Tb = S.torque_map(A.layout(S4B, math.pi / 4))
        for kind in ("maximal", "least_squares"):
            self.assertGreater(S.plane_slice_area(Tb, 0.1845, kind, 120),
                               1.02 * S.plane_slice_area(Ta, 0.1845, kind, 120))

    def test_ray_along_yaw(self):
        T = S.torque_map(CmdParameters.prototype())
        r = S.max_along(T, 0.1, [0, 0, 1])
        self.assertGreater(r, 0)
        self.assertLessEqual(r, 0.1 * np.abs(T[2]).sum() + 1e-9)  # below the support


class PowerTest(unittest.TestCase):
    """3.3.6-3.3.7, Figs 3.7-3.9 (friction: the author's code's unless stated)."""

    def test_power_terms(self):
        P = CmdParameters.prototype()
        from cmd_drake.model.dynamics import CmdModel
        m = CmdModel(P)
        v = np.array([0.6, 0.8, 0.0, 0.0])
        f, c = W.power_terms(P, v)
        self.assertAlmostEqual(f[0], -v @ m.F @ v, places=12)
        tau = np.linalg.pinv(m.B) @ m.F @ v
        self.assertAlmostEqual(c[0], P.motor.terminal_resistance * tau @ tau
                               / P.motor.torque_constant ** 2, places=12)
        self.assertGreater(f[0], 0)

    def test_code_friction_optima_differ_from_thesis(self):
        """With the code's friction (k_vr = 1.01e-4) the direction-averaged power
        is least at 56.4 deg (prototype motor) and 47.7 deg (small motor), not
        74 / 65 deg; the power along b_y does not depend on a at all (rollers
        do not turn for vy), so no a equalises the directions: the spread is least
        where the b_x power is least.  Reported, not tuned."""
        self.assertAlmostEqual(math.degrees(W.best_power_angle(S4B, 0.037, 0.61)), 56.4, delta=0.3)
        self.assertAlmostEqual(math.degrees(W.best_power_angle(S4B, 0.01, 1.2)), 47.7, delta=0.3)
        py = [W.power_along(S4B, math.radians(a), 0.037, 0.61, EY) for a in (30, 60)]
        self.assertAlmostEqual(py[0], py[1], places=9)

    def test_thesis_optima_with_a_tenth_of_k_vr(self):
        """Hypothesis (docs/api/guide/design.md): the thesis' Figs 3.7 used k_vr ten times smaller
        than the author's code.  One parameter then gives all three numbers:
        74 deg and 65 deg (tolerance 1 deg), equal power at 56 deg (ours 54.7,
        tolerance 2 deg), and Fig 3.7a's ~3 W scale."""
        base = CmdParameters.prototype(k_vr=1.01e-5)
        self.assertAlmostEqual(math.degrees(W.best_power_angle(S4B, 0.037, 0.61, base)), 74,
                               delta=1.0)
        self.assertAlmostEqual(math.degrees(W.best_power_angle(S4B, 0.01, 1.2, base)), 65,
                               delta=1.0)
        self.assertAlmostEqual(math.degrees(W.equal_power_angle(S4B, 0.037, 0.61, base)), 56,
                               delta=2.0)
        self.assertLess(W.power_along(S4B, math.radians(36), 0.037, 0.61, EX, base), 3.5)

    def test_three_wheel_orderings(self):
        """Best b_x angles of the two orderings: thesis ~10 deg apart, ours 9.7
        (tolerance 1.5 deg).  [a, -a, a] needs 31.5 % less power along b_x than
        [a, a, -a] at their best angles; thesis 45 % (reported, not reproduced)."""
        b1 = W.best_power_angle_along(S3A, 0.037, 0.61, EX)
        b2 = W.best_power_angle_along(S3B, 0.037, 0.61, EX)
        self.assertAlmostEqual(abs(math.degrees(b1 - b2)), 10.0, delta=1.5)
        saving = 1 - W.power_along(S3A, b1, 0.037, 0.61, EX) / W.power_along(S3B, b2, 0.037, 0.61, EX)
        self.assertAlmostEqual(100 * saving, 31.5, delta=0.5)
        self.assertGreater(saving, 0)

    def test_friction_invariant_in_ordering_and_spacing(self):
        # Fig 3.9: -v'Fv is the same for both orderings and every d of l = (d, 0, -d)
        V = W.directions(24)
        f0 = W.power_terms(A.layout(S3A, 0.7), V)[0]
        for s, d in ((S3B, 0.105), (S3A, 0.05), (S3B, 0.3)):
            f = W.power_terms(A.layout(s, 0.7, l=[-d, 0, d]), V)[0]
            np.testing.assert_allclose(f, f0, rtol=1e-12)


class ComHeightTest(unittest.TestCase):
    """Fig 3.10."""

    def test_limits_and_shape(self):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.assertEqual(A.dvy_constant_lean(0.3, 0.0), 0.0)
        # h_p -> infinity: the pendulum's own balance, dvy -> -g tan(theta_p)
        self.assertAlmostEqual(A.dvy_constant_lean(0.5, 1e4), -9.81 * math.tan(0.5), delta=1e-2)
        prev = 0.0
        for h in (0.008, 0.07, 0.31, 1.3):
            v = A.dvy_constant_lean(0.4, h)
            self.assertLess(v, prev)  # larger |dvy| for a higher CoM
            self.assertAlmostEqual(A.dvy_constant_lean(-0.4, h), -v, places=12)
            prev = v
        # diminishing returns above ~0.3 m: from 0.31 to 1.3 m gains < 15 %
        self.assertLess(A.dvy_constant_lean(0.4, 1.3) / A.dvy_constant_lean(0.4, 0.31), 1.15)

    def test_holds_the_lean(self):
        # the torques that give this dvy keep ddtheta_p = 0 in the full model
        from cmd_drake.model.dynamics import CmdModel
        P = CmdParameters.prototype()
        m = CmdModel(P)
        th = 0.3
        dvy = A.dvy_constant_lean(th, P.h_p, P.replace(I_pbx=2 / 3 * P.h_p ** 2 * P.m_p))
        mm = CmdModel(P.replace(I_pbx=2 / 3 * P.h_p ** 2 * P.m_p))
        _tau, residual = mm.inverse_dynamics([0, 0, 0, th], np.zeros(4), [0, dvy, 0, 0])
        self.assertAlmostEqual(residual, 0.0, places=9)
        del m


if __name__ == "__main__":
    unittest.main()
