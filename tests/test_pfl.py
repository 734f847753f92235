"""Partial feedback linearisation (thesis 5.1) and the steady-state lean (5.3.2-5.3.13)."""

import math
import unittest

import numpy as np

from cmd_drake import CmdModel, CmdParameters, DomainError
from cmd_drake.control import PartialFeedbackLinearization, steady_state as ss
from cmd_drake.control.pfl import trig_basis
from tests._shared import load_oracle, rel_err

TOL = 1e-10  # oracle README: max|diff| / max|ref|

LAYOUTS = {
    3: dict(alpha=[0.6, -0.9, 0.45], l=[-0.09, 0.01, 0.12]),   # asymmetric: g~16, g~26 != 0
    4: dict(),                                                  # the prototype
    5: dict(alpha=[0.5, -0.7, 0.8, -0.4, 1.0], l=[-0.15, -0.06, 0.02, 0.07, 0.16]),
}


def make(n_w):
    return PartialFeedbackLinearization(CmdParameters.prototype(**LAYOUTS[n_w]))


def random_state(rng, lean=0.6):
    x = np.concatenate([rng.uniform(-1, 1, 3), [rng.uniform(-lean, lean)],
                        rng.uniform(-1, 1, 4)])
    return x


class TestOracle(unittest.TestCase):
    """The author's generated PFL functions (oracle_pfl.json, 51 states)."""

    @classmethod
    def setUpClass(cls):
        cls.d = load_oracle("oracle_pfl.json")
        cls.pfl = PartialFeedbackLinearization()
        cls.X = np.array(cls.d["state"])
        cls.W = np.array(cls.d["w"])

    def check(self, key, values):
        err = rel_err(values, self.d[key])
        self.assertLess(err, TOL, f"{key}: relative error {err:.3g}")

    def test_state_transform(self):
        self.check("z", [self.pfl.to_z(x) for x in self.X])

    def test_feedback(self):
        self.check("uFB_w0", [self.pfl.feedback(x, np.zeros(3)) for x in self.X])
        self.check("uFB_w", [self.pfl.feedback(x, w) for x, w in zip(self.X, self.W)])

    def test_input_transform(self):
        self.check("u_from_vin", [self.pfl.input_from_vin(x, v)
                                  for x, v in zip(self.X, self.d["vin"])])

    def test_steady_state_acceleration(self):
        self.check("dvy_ss", [self.pfl.dvy_ss(x) for x in self.X])

    def test_lean_function_and_derivative(self):
        self.check("fsolve_fun", [self.pfl.dvy(x, w) - t
                                  for x, w, t in zip(self.X, self.W, self.d["dvy_target"])])
        self.check("fsolve_dfun", [self.pfl.dvy_dtheta(x, w) for x, w in zip(self.X, self.W)])

    def test_lean_for_solves_the_author_function(self):
        # fsolve_fun(theta_p) = dvy(state(theta_p), w) - dvy_target = 0 at the lean we return
        for x, w, t in zip(self.X, self.W, self.d["dvy_target"]):
            theta = self.pfl.lean_for(x, w[2], t)
            xs = x.copy()
            xs[3] = theta
            self.assertAlmostEqual(self.pfl.dvy(xs, w), t, delta=1e-10 * (1 + abs(t)))


class TestLinearisation(unittest.TestCase):

    def test_commanded_accelerations_realised(self):
        """tau = torques(x, w) into CmdModel.forward_dynamics gives (dvx, ddphi, ddtheta_p) = w."""
        for n_w in LAYOUTS:
            with self.subTest(n_w=n_w):
                pfl = make(n_w)
                model = CmdModel(pfl.params)
                rng = np.random.default_rng(100 + n_w)
                for _ in range(30):
                    x = random_state(rng, lean=1.2)
                    w = rng.uniform(-5, 5, 3)
                    tau = pfl.torques(x, w)
                    self.assertEqual(tau.shape, (n_w,))
                    dv = model.forward_dynamics(x[:4], x[4:], tau)
                    np.testing.assert_allclose(dv[[0, 2, 3]], w, rtol=0, atol=1e-9)
                    self.assertAlmostEqual(dv[1], pfl.dvy(x, w), delta=1e-9 * (1 + abs(dv[1])))
                    self.assertAlmostEqual(pfl.lateral_acceleration(x, w), pfl.dvy(x, w),
                                           delta=1e-11 * (1 + abs(dv[1])))
                    # zero input leaves the drift
                    dv0 = model.forward_dynamics(x[:4], x[4:], np.zeros(n_w))
                    np.testing.assert_allclose(pfl.drift(x), dv0[[0, 2, 3]], rtol=0, atol=1e-10)

    def test_input_fields(self):
        """g P^-1 is the identity in rows (5, 7, 8); row 6 is g~ (5.1.2-5.1.3)."""
        pfl = make(3)
        for theta in (-1.0, 0.0, 0.7):
            x = np.zeros(8)
            x[3] = theta
            _, g = pfl.vector_fields(x)
            gh = g[4:] @ np.linalg.inv(pfl.input_matrix(theta))
            np.testing.assert_allclose(gh[[0, 2, 3]], np.eye(3), atol=1e-12)
            np.testing.assert_allclose(gh[1], pfl.g_tilde(theta), rtol=1e-12)
        self.assertGreater(np.max(np.abs(pfl.g_tilde(0.3)[:2])), 1e-4)  # a layout with g~16 != 0

    def test_transform_inverts(self):
        for n_w in LAYOUTS:
            pfl = make(n_w)
            rng = np.random.default_rng(n_w)
            for _ in range(20):
                x = random_state(rng, lean=1.5)
                np.testing.assert_allclose(pfl.from_z(pfl.to_z(x)), x, rtol=0, atol=1e-14)
                np.testing.assert_allclose(pfl.to_z(pfl.from_z(x)), x, rtol=0, atol=1e-14)

    def test_transformed_dynamics(self):
        """dz of (5.1.14-21) equals dT/dx dx along the closed loop (finite-difference Jacobian)."""
        for n_w in (3, 4):
            pfl = make(n_w)
            model = CmdModel(pfl.params)
            rng = np.random.default_rng(7 + n_w)
            for _ in range(5):
                x = random_state(rng)
                w = rng.uniform(-2, 2, 3)
                dx = model.state_derivative(x, pfl.torques(x, w))
                h = 1e-6
                dz_fd = (pfl.to_z(x + h * dx) - pfl.to_z(x - h * dx)) / (2 * h)
                np.testing.assert_allclose(pfl.z_dynamics(pfl.to_z(x), w), dz_fd,
                                           rtol=0, atol=1e-7 * (1 + np.max(np.abs(dz_fd))))

    def test_g_tilde_derivative(self):
        pfl = make(3)
        for theta in (-0.8, 0.1, 1.3):
            h = 1e-6
            fd = (pfl.g_tilde(theta + h) - pfl.g_tilde(theta - h)) / (2 * h)
            np.testing.assert_allclose(pfl.g_tilde_derivative(theta), fd, rtol=1e-7, atol=1e-10)


class TestSingularLean(unittest.TestCase):

    def test_prototype_value(self):
        """Oracle README: 2.0438 rad with the code's parameters (the thesis prints 2.39)."""
        self.assertAlmostEqual(PartialFeedbackLinearization().singular_lean(), 2.0438, delta=5e-5)

    def test_det_P_vanishes_there(self):
        for n_w in LAYOUTS:
            with self.subTest(n_w=n_w):
                pfl = make(n_w)
                ts = pfl.singular_lean()
                self.assertTrue(0.5 * math.pi < ts < math.pi)
                d0 = abs(np.linalg.det(pfl.input_matrix(0.0)))
                self.assertLess(abs(np.linalg.det(pfl.input_matrix(ts))), 1e-12 * d0)
                for sign in (1, -1):
                    below = np.linalg.det(pfl.input_matrix(sign * (ts - 1e-3)))
                    above = np.linalg.det(pfl.input_matrix(sign * (ts + 1e-3)))
                    self.assertLess(below * above, 0.0)  # det P changes sign: a simple zero
                # the only zero in [0, pi): det P keeps its sign on [0, ts)
                grid = np.linspace(0, ts - 1e-3, 400)
                dets = np.array([np.linalg.det(pfl.input_matrix(t)) for t in grid])
                self.assertTrue(np.all(np.sign(dets) == np.sign(dets[0])))

    def test_states_beyond_are_refused(self):
        pfl = PartialFeedbackLinearization()
        x = np.zeros(8)
        x[3] = -2.05
        for call in (pfl.to_z, pfl.from_z, pfl.drift, lambda x: pfl.torques(x, np.zeros(3)),
                     lambda x: pfl.dvy(x, np.zeros(3)), pfl.dvy_ss):
            with self.assertRaisesRegex(DomainError, r"theta_p = -2\.05 rad is outside"):
                call(x)
        x[3] = 2.0
        pfl.torques(x, np.zeros(3))  # inside: fine


class TestBadInput(unittest.TestCase):

    def setUp(self):
        self.pfl = PartialFeedbackLinearization()

    def test_shapes_and_values(self):
        with self.assertRaisesRegex(DomainError, r"^x: expected the 8-vector"):
            self.pfl.to_z(np.zeros(7))
        with self.assertRaisesRegex(DomainError, r"^x: has non-finite"):
            self.pfl.to_z([0, 0, 0, np.nan, 0, 0, 0, 0])
        with self.assertRaisesRegex(DomainError, r"^w: expected"):
            self.pfl.torques(np.zeros(8), np.zeros(4))
        with self.assertRaisesRegex(DomainError, r"^w: has non-finite"):
            self.pfl.torques(np.zeros(8), [0, np.inf, 0])
        with self.assertRaisesRegex(DomainError, r"^lean_margin"):
            PartialFeedbackLinearization(lean_margin=-1.0)

    def test_unreachable_acceleration(self):
        x = np.zeros(8)
        with self.assertRaisesRegex(DomainError, r"existence condition 5\.3\.6 fails"):
            self.pfl.lean_for(x, 0.0, 50.0)
        holds, f_lo, f_hi = ss.existence_condition(self.pfl, x, 0.0, 50.0)
        self.assertFalse(holds)
        self.assertGreater(f_lo * f_hi, 0)

    def test_bad_bound(self):
        with self.assertRaisesRegex(DomainError, r"^bound"):
            self.pfl.lean_for(np.zeros(8), 0.0, 0.0, bound=2.1)
        with self.assertRaisesRegex(DomainError, r"^bound"):
            self.pfl.lean_for(np.zeros(8), 0.0, 0.0, bound=0.0)

    def test_non_unique_lean(self):
        """At high yaw rate dvy_ss is not monotone on |theta_p| <= pi/2: two leans."""
        x = np.array([0, 0, 0, 0, 3.0, 0, 20.0, 0])
        roots = ss.lean_roots(self.pfl, x, 0.0, 0.0)
        self.assertEqual(len(roots), 2)
        with self.assertRaisesRegex(DomainError, r"not unique"):
            self.pfl.steady_lean(x)


class TestSteadyLean(unittest.TestCase):

    def test_lean_for_inverts_dvy_ss(self):
        for n_w in LAYOUTS:
            with self.subTest(n_w=n_w):
                pfl = make(n_w)
                rng = np.random.default_rng(30 + n_w)
                for _ in range(25):
                    x = random_state(rng)
                    x[7] = 0.0
                    target = rng.uniform(-3, 3)
                    theta = pfl.steady_lean(x, target)
                    xs = x.copy()
                    xs[3] = theta
                    self.assertAlmostEqual(pfl.dvy_ss(xs), target, delta=1e-11 * (1 + abs(target)))
                    # and dvy_ss -> lean_for is the identity on the lean
                    x2 = xs.copy()
                    x2[3] = 0.0
                    self.assertAlmostEqual(pfl.steady_lean(x2, pfl.dvy_ss(xs)), theta, delta=1e-11)

    def test_exact_root_count_matches_dense_scan(self):
        """trig_roots (critical points of a quartic in tan(theta/2)) against a dense sign scan."""
        pfl = make(3)
        rng = np.random.default_rng(5)
        grid = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 4001)
        counts = []
        for _ in range(60):
            x = random_state(rng) * np.array([1, 1, 1, 1, 4, 4, 25, 3])
            w3, dvy = rng.uniform(-3, 3), rng.uniform(-10, 10)
            c = ss.lean_function_coefficients(pfl, x, w3, dvy)
            vals = trig_basis(grid) @ c
            scan = int(np.sum(np.sign(vals[1:]) != np.sign(vals[:-1])))
            self.assertEqual(len(ss.lean_roots(pfl, x, w3, dvy)), scan)
            counts.append(scan)
        self.assertEqual(set(counts), {0, 1, 2})  # the sample exercises every case

    def test_lean_rate(self):
        """(5.3.13) against a finite difference of steady_lean along (dvx, ddphi) = (w1, w2)."""
        pfl = PartialFeedbackLinearization()
        rng = np.random.default_rng(11)
        for _ in range(8):
            x = random_state(rng)
            x[7] = 0.0
            w = rng.uniform(-2, 2, 3)
            th = pfl.steady_lean(x)
            h = 1e-6
            step = np.zeros(8)
            step[[4, 6]] = w[:2]
            fd = (pfl.steady_lean(x + h * step) - pfl.steady_lean(x - h * step)) / (2 * h)
            self.assertAlmostEqual(ss.steady_lean_rate(pfl, x, w, theta_ss=th), fd,
                                   delta=1e-6 * (1 + abs(fd)))


class TestSteadyVelocitySet(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.pfl = PartialFeedbackLinearization()
        cls.vx = np.linspace(-8, 8, 33)
        cls.dphi = np.linspace(-20, 20, 21)
        cls.A = ss.steady_velocity_set(cls.pfl, cls.vx, cls.dphi)
        cls.lo, cls.hi = ss.steady_velocity_boundary(cls.pfl, cls.dphi)

    def test_origin_and_symmetry(self):
        A = self.A
        self.assertTrue(A.mask[10, 16])  # (vx, dphi) = (0, 0)
        self.assertAlmostEqual(A.theta_ss[10, 16], 0.0, delta=1e-14)
        # the symmetric prototype: (vx, dphi) -> (-vx, dphi) mirrors theta_ss
        np.testing.assert_array_equal(A.n_roots, A.n_roots[:, ::-1])
        np.testing.assert_array_equal(A.n_roots, A.n_roots[::-1, :])
        self.assertTrue(np.isinf(self.lo[10]) and np.isinf(self.hi[10]))  # dphi = 0: any vx
        self.assertFalse(A.mask[0, 0])  # (vx, dphi) = (-8, -20) is not reachable

    def test_boundary_is_the_existence_condition(self):
        inside = (self.vx[None, :] > self.lo[:, None]) & (self.vx[None, :] < self.hi[:, None])
        # inside the (5.3.6) region a steady lean exists (and here it is unique)
        self.assertTrue(np.all(self.A.unique[inside]))
        # outside it, only the non-monotone pairs of roots remain
        self.assertTrue(np.all(self.A.n_roots[~inside] % 2 == 0))
        # the boundary is where the sign test switches
        for j in (3, 7, 13):
            for vx, sgn in ((self.hi[j] - 1e-6, True), (self.hi[j] + 1e-6, False)):
                x = np.array([0, 0, 0, 0, vx, 0, self.dphi[j], 0])
                self.assertEqual(ss.existence_condition(self.pfl, x, 0.0, 0.0)[0], sgn)


if __name__ == "__main__":
    unittest.main()
