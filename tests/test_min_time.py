"""Tests of the trapezoidal minimum-time timing and the two-stage planner
(thesis 7.4.22-30)."""

import math
import unittest

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from cmd_drake import ScenarioError
from cmd_drake.planning.min_time import (
    TrapezoidalLimits,
    naive_timing,
    plan_min_time,
    solve_min_time,
    trapezoidal_timing,
)
from tests.test_constrained import max_abs_velocity, max_speed

S = 0.25
PI = math.pi
# Waypoints (x, y, phi) of two of the author's planned .trj files
# (../shared/data/README.md); times are decided by the planner.
# figure8_2 has seven interior waypoints: figure8_1's six plus the crossing at
# the origin (where the file's phi reaches -7 pi / 4, at t = 4.25 s).
FIGURE8_2 = [(0, 0, 0), (-S / 2, -S / 2, -PI / 2), (-S, 0, -PI), (-S / 2, S / 2, -3 * PI / 2),
             (0, 0, -7 * PI / 4), (S / 2, -S / 2, -3 * PI / 2), (S, 0, -PI),
             (S / 2, S / 2, -PI / 2), (0, 0, 0)]
GAP1 = [(0, 0, 0), (0, -S, 0), (0, -S / 2, PI / 2), (0, 0, PI / 2), (0, S / 2, PI / 2),
        (0, S, 0), (0, 0, 0)]
LIMITS = TrapezoidalLimits(1.0, 0.75, 4.0, 2.0)


def _stack(trajs):
    """x and y of a plan as one 2-row PiecewisePolynomial (exact speed check);
    per-output plans have different breaks, so resample on the union of
    breaks by re-cutting each polynomial (exact: same polynomials)."""
    from pydrake.polynomial import Polynomial
    breaks = np.unique(np.concatenate([np.asarray(p.get_segment_times()) for p in trajs]))
    mats = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        rows = []
        for p in trajs:
            i = p.get_segment_index(0.5 * (a + b))
            c = np.asarray(p.getPolynomial(i, 0, 0).GetCoefficients(), dtype=float)
            shift = a - p.start_time(i)          # re-expand about the new start
            c_new = np.polynomial.polynomial.Polynomial(c)(
                np.polynomial.polynomial.Polynomial([shift, 1.0])).coef
            rows.append([Polynomial(np.ascontiguousarray(c_new))])
        mats.append(np.array(rows))
    return PiecewisePolynomial(mats, breaks.tolist())


def fig_7_14_waypoints():
    """Stand-in for the nine waypoints of Fig 7.14 (not printed in the text):
    seeded standard-normal x, y (as the thesis' Monte Carlo of Fig 7.12), S3
    at rest."""
    rng = np.random.default_rng(714)
    return np.hstack([rng.normal(size=(9, 2)), np.zeros((9, 1))])


def check_profile(test, timing, circular_exact=True):
    """Limits of a trapezoidal profile: exactly at its knots (velocity is
    piecewise linear, so its extrema are knots) and densely (speed)."""
    lim = timing.limits
    V, A = lim.velocity(), lim.acceleration()
    tol = 1e-7
    for i in range(3):
        knots = np.concatenate([timing.cruise[i], timing.waypoint_velocity[i]])
        test.assertLessEqual(np.abs(knots).max(), V[i] * (1 + tol))
        u0, u1, c = timing.waypoint_velocity[i, :-1], timing.waypoint_velocity[i, 1:], \
            timing.cruise[i]
        tau = timing.tau[i]
        test.assertTrue(np.all(tau >= 0))
        if math.isfinite(A[i]):
            test.assertTrue(np.all(np.abs(c - u0) <= A[i] * tau[:, 0] * (1 + tol) + 1e-9))
            test.assertTrue(np.all(np.abs(u1 - c) <= A[i] * tau[:, 2] * (1 + tol) + 1e-9))
    np.testing.assert_allclose(timing.tau.sum(axis=2), np.tile(timing.durations, (3, 1)),
                               atol=1e-9)
    np.testing.assert_allclose(timing.positions(), timing.waypoints, atol=1e-6)
    t = np.linspace(0, timing.total_duration, 20001)
    vel = np.array([timing.profile(i, t)[0] for i in range(3)])
    acc = np.array([timing.profile(i, t)[1] for i in range(3)])
    test.assertLessEqual(np.abs(acc[:2]).max(), lim.a_max * (1 + tol) + 1e-9)
    if math.isfinite(lim.ddphi_max):
        test.assertLessEqual(np.abs(acc[2]).max(), lim.ddphi_max * (1 + tol) + 1e-9)
    if circular_exact:
        test.assertLessEqual(np.hypot(vel[0], vel[1]).max(), lim.v_max * (1 + tol))
    return vel


class TestTrapezoidalTiming(unittest.TestCase):

    def test_rest_to_rest_analytic(self):
        """One segment: the known minimum times of a trapezoid and a triangle,
        and of a diagonal move under the circular limit."""
        lim = TrapezoidalLimits(1.0, 0.5)
        for d, T in ((4.0, 4.0 / 1.0 + 1.0 / 0.5), (1.0, 2 * math.sqrt(1.0 / 0.5))):
            with self.subTest(d=d):
                tt = trapezoidal_timing([(0, 0, 0), (d, 0, 0)], lim)
                self.assertAlmostEqual(tt.total_duration, T, delta=1e-6)
                check_profile(self, tt)
        # diagonal, circular limit: each axis cruises at v / sqrt(2)
        L = 4.0
        tt = trapezoidal_timing([(0, 0, 0), (L / math.sqrt(2), L / math.sqrt(2), 0)], lim)
        self.assertAlmostEqual(tt.total_duration, L / 1.0 + (1.0 / math.sqrt(2)) / 0.5, delta=1e-6)
        tt = trapezoidal_timing([(0, 0, 0), (L / math.sqrt(2), L / math.sqrt(2), 0)], lim,
                                circular=None)
        self.assertAlmostEqual(tt.total_duration, L / math.sqrt(2) + 1.0 / 0.5, delta=1e-6)

    def test_limits_hold_and_beat_naive(self):
        for name, W in (("figure8_2", FIGURE8_2), ("gap1", GAP1),
                        ("fig7.14 stand-in", fig_7_14_waypoints())):
            lim = LIMITS if name != "fig7.14 stand-in" else TrapezoidalLimits(1.0, 1.0)
            with self.subTest(case=name):
                tt = trapezoidal_timing(W, lim)
                check_profile(self, tt)
                naive = naive_timing(W, lim)
                check_profile(self, naive)
                self.assertLess(tt.total_duration, 0.9 * naive.total_duration)
                # the yaw-rate limit binds somewhere in figure8_2 (the others
                # are limited by v, a)
                if name == "figure8_2":
                    self.assertGreater(np.abs(tt.cruise[2]).max(), 0.5)

    def test_solvers_agree(self):
        a = trapezoidal_timing(GAP1, LIMITS, solver="snopt")
        b = trapezoidal_timing(GAP1, LIMITS, solver="ipopt")
        self.assertAlmostEqual(a.total_duration, b.total_duration, delta=1e-6)

    def test_thesis_cruise_variant(self):
        """(7.4.27) as printed (cruise speeds only) is never slower than the
        exact bound; it can exceed v on the profile, which the bound cannot."""
        W = fig_7_14_waypoints()
        lim = TrapezoidalLimits(1.0, 1.0)
        exact = trapezoidal_timing(W, lim, circular="bound")
        cruise = trapezoidal_timing(W, lim, circular="cruise")
        self.assertLessEqual(cruise.total_duration, exact.total_duration + 1e-6)
        vel = check_profile(self, cruise, circular_exact=False)
        self.assertLessEqual(np.hypot(vel[0], vel[1]).max(), math.sqrt(2) * (1 + 1e-7))


class TestTwoStagePlan(unittest.TestCase):

    def test_fig_7_14_stand_in(self):
        W = fig_7_14_waypoints()
        plan = solve_min_time(W, TrapezoidalLimits(1.0, 1.0))
        self.assertEqual(len(plan.trajectories), 3)
        times = np.concatenate([[0.0], np.cumsum(plan.durations)])
        for i, pp in enumerate(plan.trajectories):
            with self.subTest(output=i):
                self.assertIsInstance(pp, PiecewisePolynomial)
                self.assertAlmostEqual(pp.end_time(), plan.total_duration, delta=1e-9)
                np.testing.assert_allclose([pp.value(t)[0, 0] for t in times], W[:, i],
                                           atol=1e-8)
                for t in (0.0, plan.total_duration):
                    self.assertAlmostEqual(pp.derivative(1).value(t)[0, 0], 0.0, delta=1e-9)
        # S3 is left at rest
        phi = plan.trajectories[2].vector_values(np.linspace(0, plan.total_duration, 200))
        self.assertLess(np.abs(phi).max(), 1e-12)

    def test_velocity_enforced_in_stage_two(self):
        for smooth in ("recursive", "sos"):
            with self.subTest(smooth=smooth):
                trajs = plan_min_time(GAP1, LIMITS, smooth=smooth)
                V = LIMITS.velocity()
                for i, pp in enumerate(trajs):
                    self.assertLessEqual(max_abs_velocity(pp, 0), V[i] * (1 + 1e-7))

    def test_circular_limit_in_stage_two(self):
        """x and y solved jointly on their merged breaks with the inscribed
        16-gon: the exact speed stays below v_max, which the per-output
        stage 2 of the Fig 7.14 stand-in exceeds."""
        W, lim = fig_7_14_waypoints(), TrapezoidalLimits(1.0, 1.0)
        per_axis = solve_min_time(W, lim, smooth="recursive")
        self.assertGreater(max_speed(_stack(per_axis.trajectories[:2])), 1.1)
        joint = solve_min_time(W, lim, smooth="recursive", sides=16)
        self.assertEqual(joint.subsegment_durations[0].shape[1], 5)
        self.assertLessEqual(max_speed(_stack(joint.trajectories[:2])), 1.0 + 1e-7)
        times = np.concatenate([[0.0], np.cumsum(joint.durations)])
        for i in (0, 1):
            np.testing.assert_allclose([joint.trajectories[i].value(t)[0, 0] for t in times],
                                       W[:, i], atol=1e-8)
        with self.assertRaisesRegex(ScenarioError, "sides"):
            solve_min_time(W, lim, sides=16)

    def test_unconstrained_stage_two_exceeds_slightly(self):
        """The closed-form stage 2 only approximately keeps the limits
        (the thesis' 'approximately enforce'); the recursive stage 2 costs more."""
        plan = solve_min_time(GAP1, LIMITS)
        vmax = max_abs_velocity(plan.trajectories[1], 0)
        self.assertGreater(vmax, 0.2)
        self.assertLess(vmax, 2 * LIMITS.v_max)
        rec = solve_min_time(GAP1, LIMITS, smooth="recursive")
        self.assertGreaterEqual(rec.solutions[1].cost, plan.solutions[1].total_cost * (1 - 1e-9))


class TestErrors(unittest.TestCase):

    def test_bad_limits(self):
        W = [(0, 0, 0), (1, 0, 0)]
        for field, bad in (("v_max", 0.0), ("v_max", -1.0), ("v_max", float("nan")),
                           ("a_max", float("nan")), ("a_max", float("inf")), ("dphi_max", 0.0),
                           ("ddphi_max", -2.0), ("v_max", "fast")):
            with self.subTest(field=field, value=bad):
                values = dict(v_max=1.0, a_max=1.0, dphi_max=4.0, ddphi_max=2.0)
                values[field] = bad
                with self.assertRaises(ScenarioError) as cm:
                    plan_min_time(W, TrapezoidalLimits(**values))
                msg = str(cm.exception)
                self.assertTrue(msg.startswith(f"limits.{field}: must be"), msg)
                self.assertNotIn("\n", msg)
        with self.assertRaisesRegex(ScenarioError, r"^limits: need"):
            plan_min_time(W, (1.0,))

    def test_bad_waypoints(self):
        with self.assertRaisesRegex(ScenarioError, "at least 2"):
            plan_min_time([(0, 0, 0)], LIMITS)
        with self.assertRaisesRegex(ScenarioError, r"waypoints\[1\]: contains NaN"):
            plan_min_time([(0, 0, 0), (np.nan, 0, 0)], LIMITS)
        with self.assertRaisesRegex(ScenarioError, "shape"):
            plan_min_time([0, 1, 2], LIMITS)
        with self.assertRaisesRegex(ScenarioError, "smooth"):
            plan_min_time([(0, 0, 0), (1, 0, 0)], LIMITS, smooth="spline")
        with self.assertRaisesRegex(ScenarioError, "circular"):
            trapezoidal_timing([(0, 0, 0), (1, 0, 0)], LIMITS, circular="square")


if __name__ == "__main__":
    unittest.main()
