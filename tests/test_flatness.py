"""Tests of the flat model (thesis 7.1): oracle values, singularity, and
dynamic feasibility of states derived from a smooth flat trajectory."""

import math
import unittest

import numpy as np

from cmd_drake import CmdParameters, DomainError
from cmd_drake.planning import FlatModel, PolynomialOptimization, Vertex
from tests._shared import load_oracle, rel_err

# Layouts for n_w = 3, 4, 5 (3 and 5 asymmetric: sum cot(alpha) and sum l non-zero).
LAYOUTS = {
    3: dict(alpha=[0.6, -0.9, 0.45], l=[-0.09, 0.01, 0.12]),
    4: dict(),
    5: dict(alpha=[math.pi / 4, -math.pi / 4, 0.5, -0.7, math.pi / 4],
            l=[-0.12, -0.06, 0.0, 0.05, 0.11]),
}
TOL = 1e-10


def _oracle_inputs(d):
    return tuple(np.asarray(d[k]).T for k in ("S1", "S2", "S3"))


def _planned_trajectory():
    """A smooth (x, y, phi) trajectory: closed-form snap-optimal nonics."""
    W = np.array([[0, 0, 0], [0.5, 0.3, 1.0], [1.0, -0.2, 2.0], [1.2, 0.4, 1.0], [1.5, 0.5, 0.0]])
    ts = [0.0, 1.5, 3.0, 4.5, 6.0]
    V = ([Vertex.start_or_end(ts[0], W[0])] + [Vertex.waypoint(t, w) for t, w in
                                              zip(ts[1:-1], W[1:-1])]
         + [Vertex.start_or_end(ts[-1], W[-1])])
    return PolynomialOptimization(V).solve_closed_form().trajectory()


class TestDerivativeValues(unittest.TestCase):
    """`derivative_values` (Horner on the coefficients) against Drake's own
    evaluation of the trajectory and its derivatives."""

    def test_matches_drake_inside_at_breaks_and_clamped(self):
        from cmd_drake.planning.flatness import derivative_values
        rng = np.random.default_rng(5)
        P = rng.normal(size=(8, 3))
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 1.0, 7))])
        V = ([Vertex.start_or_end(t[0], P[0])] + [Vertex.waypoint(t[i], P[i]) for i in range(1, 7)]
             + [Vertex.start_or_end(t[-1], P[-1])])
        pp = PolynomialOptimization(V).solve_closed_form().trajectory()
        times = np.concatenate([[-1.0], np.linspace(t[0], t[-1], 777), t, [t[-1] + 2.0]])
        got = derivative_values(pp, times, 4)
        want = [pp.vector_values(times)] + [pp.derivative(k).vector_values(times)
                                            for k in range(1, 5)]
        self.assertEqual(len(got), 5)
        for k, (a, b) in enumerate(zip(got, want)):
            with self.subTest(order=k):
                self.assertEqual(a.shape, (3, times.size))
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * max(1.0, np.abs(b).max()))

    def test_other_trajectories_through_drake(self):
        from pydrake.trajectories import BezierCurve

        from cmd_drake.planning.flatness import derivative_values
        curve = BezierCurve(0.0, 2.0, np.array([[0.0, 1.0, 3.0, 2.0]]))
        times = np.linspace(0.0, 2.0, 11)
        got = derivative_values(curve, times, 2)
        np.testing.assert_allclose(got[1], curve.MakeDerivative(1).vector_values(times))
        np.testing.assert_allclose(got[0], curve.vector_values(times))


class TestOracle(unittest.TestCase):
    """The author's flat map (oracle_flatness.json), four-wheel prototype."""

    @classmethod
    def setUpClass(cls):
        cls.d = load_oracle("oracle_flatness.json")
        cls.fm = FlatModel()

    def test_lambda(self):
        # oracle README: lambda = -0.175110332882681 m
        self.assertAlmostEqual(self.fm.lam, -0.175110332882681, delta=1e-14)

    def test_pvdv(self):
        p, v, dv, _ = self.fm.state_from_flat(*_oracle_inputs(self.d))
        self.assertLess(rel_err(np.hstack([p, v, dv]), self.d["pvdv"]), TOL)

    def test_tau(self):
        _, _, _, tau = self.fm.state_from_flat(*_oracle_inputs(self.d))
        self.assertLess(rel_err(tau, self.d["tau"]), TOL)

    def test_tau_lambda_variant(self):
        """Lambda^+ u (CmdModel.inverse_dynamics) is exact in the actuated rows and
        differs from the oracle's B^+ h only by the flat map's small infeasibility."""
        fm = FlatModel(torques="lambda")
        p, v, dv, tau = fm.state_from_flat(*_oracle_inputs(self.d))
        err = rel_err(tau, self.d["tau"])
        self.assertGreater(err, 1e-8)
        self.assertLess(err, 1e-3)
        for i in (1, 17, 42):
            h = fm.model.generalized_force_residual(p[i], v[i], dv[i])
            np.testing.assert_allclose(fm.model.Lambda @ tau[i], h[:3], atol=1e-13)

    def test_pert(self):
        """pert_out = (dx, dy, vx, vy, dvx, dvy, ddvx, ddvy) at S1 = (0, dxr),
        S2 = (0, dyr), S3 = (phir, dphir), higher derivatives zero."""
        pin = np.asarray(self.d["pert_in"])
        j = self.fm.jet([0.0, pin[:, 0]], [0.0, pin[:, 1]], [pin[:, 2], pin[:, 3]], order=2)
        out = np.stack([j["x"][1], j["y"][1], j["vx"][0], j["vy"][0], j["vx"][1], j["vy"][1],
                        j["vx"][2], j["vy"][2]], axis=1)
        self.assertLess(rel_err(out, self.d["pert_out"]), TOL)

    def test_scalar_matches_vector(self):
        S1, S2, S3 = _oracle_inputs(self.d)
        P, V, DV, TAU = self.fm.state_from_flat(S1, S2, S3)
        for i in (0, 7, 50):
            p, v, dv, tau = self.fm.state_from_flat(S1[:, i], S2[:, i], S3[:, i])
            self.assertEqual(p.shape, (4,))
            self.assertEqual(tau.shape, (4,))
            self.assertLess(rel_err(np.concatenate([p, v, dv, tau]),
                                    np.concatenate([P[i], V[i], DV[i], TAU[i]])), 1e-14)


class TestSingularity(unittest.TestCase):

    def test_singular_yaw_rate(self):
        # oracle README item 3: 23.528 rad/s with the code's parameters (thesis
        # prints 23.8), 23.87 with h_cm = 0.072 m.
        w = FlatModel().singular_yaw_rate()
        self.assertAlmostEqual(w, 23.528, delta=5e-4)
        print(f"\n  singular yaw rate (h_cm = 0.07): {w:.4f} rad/s (thesis: 23.8)")
        w72 = FlatModel(CmdParameters.prototype(h_cm=0.072)).singular_yaw_rate()
        self.assertAlmostEqual(w72, 23.87, delta=5e-3)
        print(f"  singular yaw rate (h_cm = 0.072): {w72:.4f} rad/s")

    def test_denominator_vanishes_there(self):
        for kw in LAYOUTS.values():
            fm = FlatModel(CmdParameters.prototype(**kw))
            for r in fm.singular_yaw_rates():
                self.assertAlmostEqual(float(fm.denominator_ratio(r)), 0.0, delta=1e-12)
            self.assertAlmostEqual(float(fm.denominator_ratio(0.0)), 1.0, delta=1e-15)

    def test_refuses_near_singularity(self):
        fm = FlatModel()
        w = fm.singular_yaw_rate()
        ok = fm.state_from_flat([0, 0.1, 0, 0, 0], [0, 0, 0, 0, 0], [0, 0.85 * w, 0, 0])
        self.assertTrue(np.all(np.isfinite(ok[0])))
        for rate in (0.95 * w, -0.95 * w, 1.5 * w):
            with self.assertRaisesRegex(DomainError, r"^S3: yaw rate .* singular yaw rate"):
                fm.state_from_flat([0, 0.1, 0, 0, 0], [0, 0, 0, 0, 0], [0, rate, 0, 0])
        # one bad sample among many is found and named
        rates = np.zeros(100)
        rates[63] = 0.99 * w
        with self.assertRaisesRegex(DomainError, "at sample 63"):
            fm.state_from_flat([0, 0.1], [0, 0], [np.zeros(100), rates])
        # a larger margin refuses earlier
        with self.assertRaises(DomainError):
            FlatModel(singularity_margin=0.3).state_from_flat([0, 0.1], [0, 0], [0, 0.75 * w])

    def test_bad_input(self):
        fm = FlatModel()
        with self.assertRaisesRegex(DomainError, "^S2: contains NaN"):
            fm.state_from_flat([0, 1], [0, float("nan")], [0, 0])
        with self.assertRaisesRegex(DomainError, "^S1: each derivative"):
            fm.state_from_flat([np.zeros((2, 2))], [0], [0])
        with self.assertRaisesRegex(DomainError, "^singularity_margin"):
            FlatModel(singularity_margin=1.5)
        with self.assertRaisesRegex(DomainError, "^torques"):
            FlatModel(torques="text")


class TestFeasibility(unittest.TestCase):
    """States from a smooth flat trajectory nearly satisfy the full dynamics."""

    @classmethod
    def setUpClass(cls):
        cls.pp = _planned_trajectory()
        cls.t = np.linspace(cls.pp.start_time(), cls.pp.end_time(), 3001)

    def test_linearisation_is_the_full_models(self):
        """c0 is the full model's unactuated residual at theta_p = 0; c1 its
        theta_p-derivative (central difference); lambda cancels ddtheta_p."""
        pp, t = self.pp, self.t[::150]
        S = [pp.vector_values(t)] + [pp.derivative(k).vector_values(t) for k in range(1, 5)]
        for n, kw in LAYOUTS.items():
            with self.subTest(n_w=n):
                fm = FlatModel(CmdParameters.prototype(**kw))
                m, lam = fm.model, fm.lam
                c0, c1 = fm.linear_coefficients(*([s[r] for s in S] for r in range(3)))
                phi, w, dw = S[0][2], S[1][2], S[2][2]
                c, s = np.cos(phi), np.sin(phi)
                sx, sy = c * S[1][0] + s * S[1][1], -s * S[1][0] + c * S[1][1]
                rx, ry = c * S[2][0] + s * S[2][1], -s * S[2][0] + c * S[2][1]

                def E(i, th, ddth=0.0):
                    p = [0.0, 0.0, phi[i], th]
                    v = [sx[i] + lam * th * w[i], sy[i], w[i], 0.0]
                    dv = [rx[i] + w[i] * sy[i] + lam * th * dw[i], ry[i] - w[i] * sx[i] - lam * ddth,
                          dw[i], ddth]
                    return m.inverse_dynamics(p, v, dv)[1]

                e0 = np.array([E(i, 0.0) for i in range(len(t))])
                self.assertLess(rel_err(c0, e0), 1e-13)
                h = 1e-6
                e1 = np.array([(E(i, h) - E(i, -h)) / (2 * h) for i in range(len(t))])
                self.assertLess(rel_err(c1, e1), 1e-8)
                d_dd = np.array([E(i, 0.0, 1.0) - E(i, 0.0) for i in range(len(t))])
                self.assertLess(np.max(np.abs(d_dd)), 1e-12)

    def test_unactuated_residual_small(self):
        pp, t = self.pp, self.t
        print()
        for n, kw in LAYOUTS.items():
            with self.subTest(n_w=n):
                fm = FlatModel(CmdParameters.prototype(**kw))
                p, v, dv, tau = fm.state_from_trajectory(pp, t)
                res = fm.unactuated_residual(p, v, dv)
                S = [pp.vector_values(t)] + [pp.derivative(k).vector_values(t) for k in range(1, 5)]
                c0, _ = fm.linear_coefficients(*([s[r] for s in S] for r in range(3)))
                gravity = fm.model.params.m_p * fm.params.g * fm.params.h_p * np.max(
                    np.abs(np.sin(p[:, 3])))
                ratio = np.max(np.abs(res)) / gravity
                print(f"  n_w={n}: max|theta_p| = {np.max(np.abs(p[:, 3])):.3f} rad, max "
                      f"unactuated residual {np.max(np.abs(res)):.2e} N m = {100 * ratio:.2f}% "
                      f"of m_p g h_p sin(theta_p) (upright, theta_p = 0: "
                      f"{np.max(np.abs(c0)):.3f} N m)")
                self.assertGreater(np.max(np.abs(p[:, 3])), 0.05)   # it does lean
                self.assertLess(ratio, 0.02)
                self.assertLess(np.max(np.abs(res)), 0.02 * np.max(np.abs(c0)))

    def test_kinematic_consistency(self):
        """v, dv are the derivatives of p (central differences along the
        trajectory), with (vx, vy) in the body frame.  Samples next to a
        junction are left out: S^(5) jumps there, so dv has a kink."""
        fm = FlatModel()
        t = self.t
        p, v, dv, _ = fm.state_from_trajectory(self.pp, t)
        dt = t[1] - t[0]
        keep = np.ones(len(t), bool)
        for b in self.pp.get_segment_times():
            keep &= np.abs(t - b) > 2.5 * dt
        dp = np.gradient(p, dt, axis=0)[keep]
        c, s = np.cos(p[keep, 2]), np.sin(p[keep, 2])
        vk = v[keep]
        world = np.stack([c * vk[:, 0] - s * vk[:, 1], s * vk[:, 0] + c * vk[:, 1],
                          vk[:, 2], vk[:, 3]], axis=1)
        self.assertLess(rel_err(world, dp), 1e-4)
        self.assertLess(rel_err(dv[keep], np.gradient(v, dt, axis=0)[keep]), 1e-4)
        # flat outputs recovered from the pose
        S = fm.flat_outputs(p)
        self.assertLess(rel_err(S, self.pp.vector_values(t).T), 1e-12)


if __name__ == "__main__":
    unittest.main()
