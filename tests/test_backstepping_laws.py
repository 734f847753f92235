"""Backstepping laws of 5.3 (body velocity) and 5.5 (position) as pure functions."""

import math
import unittest

import numpy as np

from cmd_drake import DomainError, ParameterError
from cmd_drake.control import PartialFeedbackLinearization, backstepping_laws as bl, steady_state as ss
from tests._shared import load_oracle, rel_err

TOL = 1e-10


class TestBodyVelocityOracle(unittest.TestCase):
    """oracle_controllers.json ``body_velocity``: the author's law at 50 random inputs."""

    @classmethod
    def setUpClass(cls):
        d = load_oracle("oracle_controllers.json")["body_velocity"]
        cls.out = d
        cls.I = {k: np.array(v) for k, v in d["inputs"].items()}
        cls.pfl = PartialFeedbackLinearization()

    def rates(self, **options):
        I = self.I
        res = []
        for k in range(len(I["theta_pr"])):
            g = bl.BodyVelocityGains(
                Kv=I["Kv"][k], Kdphi=I["Kdphi"][k], Kr=-I["Kr"][k],  # author: Kr_code = -Kr
                Kw1=I["Kw1"][k], Kw2=I["Kw2"][k], theta_p_max=I["theta_p_max"][k],
                w1_max=I["w1_max"][k], w2_max=I["w2_max"][k],
                K_slow_theta_p=I["K_slow_theta_p"][k], K_slow_dtheta_p=I["K_slow_dtheta_p"][k])
            ref = (I["vxr"][k], I["vyr"][k], I["dphir"][k])
            r = bl.body_velocity_law(self.pfl, I["state"][k], I["w"][k], I["theta_pr"][k], ref, g,
                                     theta_ss=I["fss_minus1_dvy0"][k], **options)
            res.append((r.dw1, r.dw2, r.dtheta_pr))
        return np.array(res)

    def test_dw1_dw2_dtheta_pr(self):
        r = self.rates()
        for j, key in enumerate(("dw1", "dw2", "dtheta_pr")):
            err = rel_err(r[:, j], self.out[key])
            self.assertLess(err, TOL, f"{key}: relative error {err:.3g}")

    def test_text_variant_differs(self):
        """rate_at='theta_ss' (5.3.13 as printed) is a different law off convergence."""
        r = self.rates(rate_at="theta_ss")
        self.assertGreater(rel_err(r[:, 2], self.out["dtheta_pr"]), 1e-5)
        np.testing.assert_allclose(r[:, :2], self.rates()[:, :2], rtol=0, atol=0)


class TestPositionOracle(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        d = load_oracle("oracle_controllers.json")["position"]
        cls.out = np.array(d["out"])
        cls.I = {k: np.array(v) for k, v in d["inputs"].items()}

    def gains(self, k):
        I = self.I
        return bl.PositionGains(K_vr=I["K_vr"][k], K_p=I["K_p"][k], K_dphir=I["K_dphir"][k],
                                K_phi=I["K_phi"][k], v_max=I["v_max"][k],
                                dphi_max=I["dphi_max"][k], K_slow=I["K_slow"][k])

    def test_ddxr_ddyr_ddphir(self):
        I = self.I
        res = [bl.position_law(I["state"][k], (I["dxr"][k], I["dyr"][k], I["dphir"][k]),
                               (I["xr"][k], I["yr"][k], I["phir"][k]), self.gains(k), check=False)
               for k in range(len(I["xr"]))]
        err = rel_err(res, self.out)
        self.assertLess(err, TOL, f"position law: relative error {err:.3g}")

    def test_samples_outside_the_speed_bound_are_refused(self):
        I = self.I
        outside = np.nonzero(I["dxr"] ** 2 + I["dyr"] ** 2 >= I["v_max"] ** 2)[0]
        self.assertGreater(len(outside), 0)
        k = int(outside[0])
        with self.assertRaisesRegex(DomainError, r"^velocity_reference: speed"):
            bl.position_law(I["state"][k], (I["dxr"][k], I["dyr"][k], I["dphir"][k]),
                            (I["xr"][k], I["yr"][k], I["phir"][k]), self.gains(k))


class TestLyapunov(unittest.TestCase):
    """V_Sigma decreases as (5.3.17) / (5.5.6) along the idealised closed loop."""

    def test_body_velocity(self):
        """Inner loop converged (theta_p = theta_pr, dvy = f_ss(theta_pr)); V' by central
        difference along the flow equals (5.3.17) plus the vy-drift of theta_ss that the
        law's feedforward (5.3.13, Appendix B line 627) leaves out."""
        pfl = PartialFeedbackLinearization()
        g = bl.BodyVelocityGains(Kv=4, Kdphi=0.1, Kr=60, Kw1=5, Kw2=150, theta_p_max=0.6,
                                 w1_max=2, w2_max=4)
        ref = (1.0, 1.0, 4.0)

        def state(s):
            return np.array([0, 0, 0, s[5], s[0], s[1], s[2], 0.0])

        def flow(s):
            x = state(s)
            r = bl.body_velocity_law(pfl, x, [s[3], s[4], 0], s[5], ref, g, rate_at="theta_ss")
            return np.array([s[3], pfl.dvy_ss(x), s[4], r.dw1, r.dw2, r.dtheta_pr])

        def V(s):
            x = state(s)
            return bl.body_velocity_lyapunov(x, [s[3], s[4], 0], s[5], pfl.steady_lean(x), ref, g)

        rng = np.random.default_rng(0)
        for _ in range(6):
            s = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3),
                          rng.uniform(-1.5, 1.5), rng.uniform(-3, 3), rng.uniform(-0.3, 0.3)])
            F, h = flow(s), 1e-6
            dV = (V(s + h * F) - V(s - h * F)) / (2 * h)
            x = state(s)
            th = pfl.steady_lean(x)
            T = g.theta_p_max ** 2
            Q, B = T - s[5] ** 2, T - th * s[5]
            v517 = (-g.Kr * (s[5] - th) ** 2 * B ** 2 / Q ** 2
                    - g.Kw1 * s[3] ** 2 / (g.w1_max ** 2 - s[3] ** 2) ** 2
                    - g.Kw2 * s[4] ** 2 / (g.w2_max ** 2 - s[4] ** 2) ** 2)
            vy_drift = ss.steady_lean_rate(pfl, x, np.zeros(3), theta_ss=th, dvy_rate=F[1])
            self.assertLess(v517, 0.0)
            self.assertAlmostEqual(dV, v517 - (s[5] - th) / Q * vy_drift, delta=1e-6 * abs(dV))

    def test_position(self):
        g = bl.PositionGains(K_vr=3, K_p=2, K_dphir=4, K_phi=1.5, v_max=1.0, dphi_max=2.0)
        pref = (2.0, 2.0, 2 * math.pi)

        def state(s):  # s = (x, y, phi, dxr, dyr, dphir); velocity loop converged
            c, sn = math.cos(s[2]), math.sin(s[2])
            return np.array([s[0], s[1], s[2], 0, c * s[3] + sn * s[4], -sn * s[3] + c * s[4],
                             s[5], 0])

        def flow(s):
            return np.concatenate([s[3:], bl.position_law(state(s), s[3:], pref, g)])

        rng = np.random.default_rng(1)
        for _ in range(6):
            s = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-0.5, 0.5, 2),
                                [rng.uniform(-1.5, 1.5)]])
            F, h = flow(s), 1e-6
            V = lambda q: bl.position_lyapunov(state(q), q[3:], pref, g)  # noqa: E731
            dV = (V(s + h * F) - V(s - h * F)) / (2 * h)
            sp = s[3] ** 2 + s[4] ** 2
            expect = (-g.K_vr * sp / (g.v_max ** 2 - sp) ** 2
                      - g.K_dphir * s[5] ** 2 / (g.dphi_max ** 2 - s[5] ** 2) ** 2)
            self.assertAlmostEqual(dV, expect, delta=1e-6 * abs(expect))


class TestBodyVelocityLaw(unittest.TestCase):

    def setUp(self):
        self.pfl = PartialFeedbackLinearization()
        self.g = bl.BodyVelocityGains(theta_p_max=0.6, w1_max=2, w2_max=4)

    def test_removable_singularity(self):
        """theta_pr -> theta_ss: the law is continuous through its 0/0 (5.3.22)."""
        x = np.array([0, 0, 0, 0.05, 0.5, -0.2, 1.0, 0.0])
        th = self.pfl.steady_lean(x)
        vals = [bl.body_velocity_law(self.pfl, x, [0.3, 0.2, 0], th + d, (1, 1, 4), self.g,
                                     theta_ss=th).dtheta_pr for d in (-1e-5, 0.0, 1e-5)]
        self.assertAlmostEqual(vals[1], 0.5 * (vals[0] + vals[2]), delta=1e-4 * abs(vals[1]))

    def test_constraint_violations(self):
        x = np.zeros(8)
        ref = (1, 1, 4)
        with self.assertRaisesRegex(DomainError, r"^w1:"):
            bl.body_velocity_law(self.pfl, x, [2.0, 0, 0], 0.0, ref, self.g)
        with self.assertRaisesRegex(DomainError, r"^w2:"):
            bl.body_velocity_law(self.pfl, x, [0, -4.5, 0], 0.0, ref, self.g)
        with self.assertRaisesRegex(DomainError, r"^theta_pr:"):
            bl.body_velocity_law(self.pfl, x, [0, 0, 0], 0.6, ref, self.g)
        fast = np.array([0, 0, 0, 0, 2.5, 0, 8.0, 0])  # steady lean -1.236 rad, beyond 0.6
        with self.assertRaisesRegex(DomainError, r"^theta_ss:"):
            bl.body_velocity_law(self.pfl, fast, [0, 0, 0], 0.0, ref, self.g)

    def test_gain_validation(self):
        bl.BodyVelocityGains().validate()
        bl.PositionGains().validate()
        with self.assertRaisesRegex(ParameterError, r"^Kr: must be > 0"):
            bl.BodyVelocityGains(Kr=-60).validate()
        with self.assertRaisesRegex(ParameterError, r"^theta_p_max: must be < pi/2"):
            bl.BodyVelocityGains(theta_p_max=1.6).validate()
        with self.assertRaisesRegex(ParameterError, r"^K_slow: must be >= 0"):
            bl.PositionGains(K_slow=-1).validate()
        with self.assertRaisesRegex(ParameterError, r"^v_max: must be > 0"):
            bl.PositionGains(v_max=0).validate()


if __name__ == "__main__":
    unittest.main()
