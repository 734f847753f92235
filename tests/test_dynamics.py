"""Tests of `cmd_drake.model.dynamics`:  M(p) dv + C(p,v) v + G(p) = F v + B tau  (3.2.34).

What is shown:

* the n_w = 4 mass matrix equals the printed entries of Appendix A.3 (written
  out again here, independently of the model code);
* M is symmetric positive definite and dM/dt - 2C is skew-symmetric;
* agreement with the thesis author's generated model (``oracle_dynamics.json``)
  and with an independent Lagrangian derivation for other layouts
  (``lagrange_general_nw.json``), 1e-10 relative (oracle README);
* energy: conserved without friction and torque; with both,
  dE/dt = v^T F v + v^T B tau along a trajectory;
* the scalar-generic path, the inverse dynamics and the torque allocation;
* the text variants (oracle README items 1 and 5) and the sign of the
  friction power.
"""

import math
import unittest

import numpy as np
from scipy.integrate import solve_ivp

from cmd_drake.errors import ParameterError
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters
from tests._shared import load_oracle, rel_err

LAYOUTS = {
    3: dict(alpha=[0.6, -0.9, 0.45], l=[-0.09, 0.01, 0.12]),
    4: dict(),  # the prototype
    5: dict(alpha=[0.5, -0.7, 0.8, -0.4, 1.0], l=[-0.15, -0.06, 0.02, 0.07, 0.16]),
}


def _model(n_w=4, **changes):
    return CmdModel(CmdParameters.prototype(**LAYOUTS[n_w], **changes))


def _random_state(rng, lean=1.2):
    p = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi), rng.uniform(-lean, lean)]
    v = rng.uniform(-2, 2, 4)
    return p, v


def _random_four_wheel_params(rng):
    """A random (valid) four-wheel robot, to test the symbolic A.3 entries
    away from the prototype's symmetric values."""
    alpha = rng.uniform(0.2, 1.3, 4) * rng.choice([-1.0, 1.0], 4)
    l = np.sort(rng.uniform(-0.2, 0.2, 4))
    r_w = rng.uniform(0.02, 0.05)
    return CmdParameters.prototype(
        alpha=list(alpha), l=list(l), r_w=r_w, r_r=rng.uniform(0.1, 0.3) * r_w,
        m_p=rng.uniform(1, 5), m_w=rng.uniform(0.05, 0.5), h_p=rng.uniform(0.02, 0.3),
        I_pbx=rng.uniform(0.01, 0.1), I_pby=rng.uniform(0.01, 0.1), I_pbz=rng.uniform(0.01, 0.1),
        I_wx=rng.uniform(1e-5, 1e-4), I_wyz=rng.uniform(1e-5, 2e-4))


def _appendix_a3_mass_matrix(P, theta_p):
    """M of Appendix A.3 (n_w = 4), transcribed from the printed entries."""
    mp, mw, rw, Iwx, Iwyz = P.m_p, P.m_w, P.r_w, P.I_wx, P.I_wyz
    Ipbx, Ipby, Ipbz, hp = P.I_pbx, P.I_pby, P.I_pbz, P.h_p
    a, l = P.alpha, P.l
    cot = [1.0 / math.tan(x) for x in a]
    s, c = math.sin(theta_p), math.cos(theta_p)
    m11 = mp + 4 * mw - (4 * Iwx) / rw**2 + sum(Iwx / (rw**2 * math.sin(x)**2) for x in a)
    m12 = Iwx * sum(cot) / rw**2
    m13 = Iwx * sum(li * ci for li, ci in zip(l, cot)) / rw**2 + hp * mp * s
    m22 = mp + 4 * mw + (4 * Iwx) / rw**2
    m23 = ((mw * rw**2 + Iwx) * sum(l)) / rw**2
    m24 = -hp * mp * c
    m33 = (4 * Iwyz + (Iwx * sum(li**2 for li in l)) / rw**2 + Ipby * s**2
           + mw * sum(li**2 for li in l) - Ipbz * (s**2 - 1) + hp**2 * mp * s**2)
    m44 = mp * hp**2 + Ipbx
    return np.array([[m11, m12, m13, 0.0],
                     [m12, m22, m23, m24],
                     [m13, m23, m33, 0.0],
                     [0.0, m24, 0.0, m44]])


class TestMassMatrix(unittest.TestCase):

    def test_appendix_a3_entries(self):
        rng = np.random.default_rng(10)
        params = [CmdParameters.prototype()] + [_random_four_wheel_params(rng) for _ in range(10)]
        for P in params:
            model = CmdModel(P)
            for _ in range(10):
                p, _ = _random_state(rng, lean=math.pi)
                M = model.mass_matrix(p)
                ref = _appendix_a3_mass_matrix(P, p[3])
                with self.subTest(alpha=P.alpha, theta_p=p[3]):
                    self.assertLess(rel_err(M, ref), 1e-12)
                    # the structural zeros are exact
                    self.assertEqual(M[0, 3], 0.0)
                    self.assertEqual(M[2, 3], 0.0)
                    self.assertLess(np.max(np.abs(M - M.T)), 1e-15 * np.max(np.abs(M)))

    def test_depends_only_on_theta_p(self):
        model = _model(5)
        M = model.mass_matrix([0.0, 0.0, 0.0, 0.4])
        np.testing.assert_array_equal(model.mass_matrix([3.0, -2.0, 1.7, 0.4]), M)

    def test_symmetric_positive_definite(self):
        rng = np.random.default_rng(11)
        for n_w in (3, 4, 5):
            for option in ("com", "text"):
                model = _model(n_w, pendulum_inertia=option)
                for _ in range(50):
                    p, _ = _random_state(rng, lean=math.pi)
                    M = model.mass_matrix(p)
                    self.assertLess(np.max(np.abs(M - M.T)), 1e-15 * np.max(np.abs(M)))
                    self.assertGreater(np.linalg.eigvalsh(M)[0], 0.0)
                    np.linalg.cholesky(M)

    def test_text_pendulum_inertia(self):
        """Oracle README item 5: the text counts m_p h_p^2 twice."""
        rng = np.random.default_rng(12)
        P = CmdParameters.prototype()
        com, text = CmdModel(P), CmdModel(P.replace(pendulum_inertia="text"))
        for _ in range(10):
            p, _ = _random_state(rng, lean=math.pi)
            Mt, Mc = text.mass_matrix(p), com.mass_matrix(p)
            self.assertAlmostEqual(Mt[3, 3], P.I_pbx + 2 * P.m_p * P.h_p**2, places=15)
            self.assertAlmostEqual(Mc[3, 3], P.I_pbx + P.m_p * P.h_p**2, places=15)
            D = Mt - Mc
            self.assertAlmostEqual(D[2, 2], P.m_p * P.h_p**2 * math.sin(p[3])**2, places=15)
            D[2, 2] = D[3, 3] = 0.0
            self.assertEqual(np.max(np.abs(D)), 0.0)


class TestCoriolisAndGravity(unittest.TestCase):

    def test_dM_minus_2C_skew_symmetric(self):
        """N = dM/dt - 2C with dM/dt = (dM/dtheta_p) dtheta_p by central differences."""
        rng = np.random.default_rng(13)
        h = 1e-6
        for n_w in (3, 4, 5):
            model = _model(n_w)
            for _ in range(30):
                p, v = _random_state(rng)
                dp = np.array([0, 0, 0, h])
                dM = (model.mass_matrix(p + dp) - model.mass_matrix(p - dp)) / (2 * h) * v[3]
                C = model.coriolis(p, v)
                N = dM - 2 * C
                scale = np.max(np.abs(C))
                with self.subTest(n_w=n_w):
                    self.assertLess(np.max(np.abs(N + N.T)) / scale, 1e-7)
                    # not trivially zero: C has a non-zero skew part
                    self.assertGreater(np.max(np.abs(N)) / scale, 1e-2)
                    np.testing.assert_allclose(model.coriolis_vector(p, v), C @ v, rtol=1e-14,
                                               atol=1e-14 * scale)

    def test_coriolis_vector_quadratic_and_power_free(self):
        """C(p, v) v is quadratic in v and does no work against v except
        through dM/dt:  v^T C v = 1/2 v^T dM/dt v."""
        rng = np.random.default_rng(14)
        model = _model(5)
        for _ in range(10):
            p, v = _random_state(rng)
            np.testing.assert_allclose(model.coriolis_vector(p, 3 * v),
                                       9 * model.coriolis_vector(p, v),
                                       rtol=1e-12, atol=1e-12)
            h = 1e-6
            dp = np.array([0, 0, 0, h])
            dM = (model.mass_matrix(p + dp) - model.mass_matrix(p - dp)) / (2 * h) * v[3]
            self.assertAlmostEqual(v @ model.coriolis_vector(p, v), 0.5 * v @ dM @ v, places=7)

    def test_gravity(self):
        """G = (0, 0, 0, -g h_p m_p sin theta_p)  (A.3.3)."""
        P = CmdParameters.prototype()
        model = CmdModel(P)
        for theta in (0.0, 0.3, -1.0, 2.5):
            np.testing.assert_allclose(
                model.gravity([0.4, 0.1, 1.0, theta]),
                [0, 0, 0, -P.g * P.h_p * P.m_p * math.sin(theta)], rtol=1e-15, atol=0)


class TestInputAndFriction(unittest.TestCase):

    def test_input_matrix(self):
        for n_w in (3, 4, 5):
            model = _model(n_w)
            P = model.params
            B = model.input_matrix()
            self.assertEqual(B.shape, (4, n_w))
            for i, (a, l) in enumerate(zip(P.alpha, P.l)):
                np.testing.assert_allclose(
                    B[:, i], [-1 / (math.tan(a) * P.r_w), -1 / P.r_w, -l / P.r_w, -1], rtol=1e-15)
            np.testing.assert_allclose(model.B_hat @ model.input_map(), B, rtol=1e-15)
            np.testing.assert_allclose(model.input_map() @ model.Lambda_pinv, np.eye(3), atol=1e-12)

    def test_rank_deficient_layout_rejected(self):
        # cot(alpha_i) affine in l_i: Lambda has rank 2
        with self.assertRaisesRegex(ParameterError, r"^alpha: .*affine function of l_i.*rank < 3"):
            CmdModel(CmdParameters.prototype(alpha=[0.4, 0.4, 0.4], l=[-0.1, 0.1, 0.2]))

    def test_roller_self_friction_variant(self):
        """Oracle README item 1: F[0,0] = -6.4937 (code) vs -33.2045 (text) N s/m."""
        P = CmdParameters.prototype()
        self.assertAlmostEqual(CmdModel(P).friction()[0, 0], -6.4937, delta=5e-5)
        F_text = CmdModel(P.replace(roller_self_friction=True)).friction()
        self.assertAlmostEqual(F_text[0, 0], -33.2045, delta=5e-5)
        # the term  -k_vr b b^T  touches only F[0,0] (b_i = e_1 / (r_r sin alpha_i))
        D = F_text - CmdModel(P).friction()
        expected = -P.k_vr * sum(1 / (P.r_r * math.sin(a))**2 for a in P.alpha)
        self.assertAlmostEqual(D[0, 0], expected, places=10)
        D[0, 0] = 0.0
        self.assertEqual(np.max(np.abs(D)), 0.0)

    def test_friction_dissipative(self):
        """v^T F v <= 0 for the prototype and the oracle's layouts (both
        variants), checked on random v and via the symmetric part of F."""
        rng = np.random.default_rng(15)
        layouts = [LAYOUTS[3], LAYOUTS[4], LAYOUTS[5],
                   dict(alpha=[math.pi / 4, -math.pi / 4, math.pi / 4], l=[-0.1, 0.0, 0.1])]
        for layout in layouts:
            for rsf in (False, True):
                model = CmdModel(CmdParameters.prototype(roller_self_friction=rsf, **layout))
                V = rng.normal(size=(1000, 4)) * [1, 1, 5, 5]
                powers = np.array([model.friction_power(v) for v in V])
                with self.subTest(layout=layout, roller_self_friction=rsf):
                    self.assertLess(np.max(powers), 0.0)
                    F = model.friction()
                    self.assertLess(np.max(np.linalg.eigvalsh(F + F.T)), 0.0)

    def test_friction_with_roller_self_term_dissipative_for_random_layouts(self):
        rng = np.random.default_rng(16)
        for _ in range(300):
            n = int(rng.integers(3, 7))
            alpha = rng.uniform(0.05, 1.5, n) * rng.choice([-1.0, 1.0], n)
            l = np.sort(rng.uniform(-0.3, 0.3, n))
            try:
                model = CmdModel(CmdParameters.prototype(alpha=list(alpha), l=list(l),
                                                         roller_self_friction=True))
            except ParameterError:
                continue
            F = model.friction()
            self.assertLessEqual(np.max(np.linalg.eigvalsh(F + F.T)), 0.0)

    def test_code_friction_not_passive_for_some_layouts(self):
        """Documented limitation of the code's friction model (the default):
        without the roller's own term -k_vr dOmega_i, only its reactions on the
        wheel and body remain, and F is not dissipative for every layout.  For
        alpha = (0.2, 0.3, 0.2), l = (-0.1, 0, 0.1) a mainly sideways motion
        gains energy from friction.  (With roller_self_friction=True it does not.)"""
        layout = dict(alpha=[0.2, 0.3, 0.2], l=[-0.1, 0.0, 0.1])
        v = np.array([-0.135, 0.991, 0.0, -0.004])
        code = CmdModel(CmdParameters.prototype(**layout))
        text = CmdModel(CmdParameters.prototype(roller_self_friction=True, **layout))
        self.assertGreater(code.friction_power(v), 0.1)
        self.assertLess(text.friction_power(v), 0.0)

    def test_power_helpers(self):
        model = _model(5)
        v = np.array([0.3, -0.4, 1.2, -0.7])
        tau = np.array([0.1, -0.05, 0.02, 0.08, -0.03])
        # motor power = sum tau_i (dtheta_i - dtheta_p): torque times relative wheel rate
        rel = model.wheel_rates(v) - v[3]
        self.assertAlmostEqual(model.motor_power(v, tau), float(tau @ rel), places=12)
        self.assertAlmostEqual(model.friction_power(v), float(v @ model.friction() @ v), places=14)


class TestOracle(unittest.TestCase):
    """The author's generated model and an independent derivation, 1e-10 relative."""

    TOL = 1e-10

    def test_oracle_dynamics(self):
        data = load_oracle("oracle_dynamics.json")
        model = CmdModel(CmdParameters.prototype())
        X, T = np.array(data["state"]), np.array(data["tau"])
        dv = np.array([model.forward_dynamics(x[:4], x[4:], t) for x, t in zip(X, T)])
        drift = np.array([model.forward_dynamics(x[:4], x[4:], np.zeros(4)) for x in X])
        minv_b = np.array([np.linalg.solve(model.mass_matrix(x[:4]), model.input_matrix())
                           for x in X])
        sd = np.array([model.state_derivative(x, t) for x, t in zip(X, T)])
        self.assertEqual(len(X), 51)
        self.assertLess(rel_err(dv, data["dv"]), self.TOL)
        self.assertLess(rel_err(dv[:, 1], data["dvy_tau"]), self.TOL)
        self.assertLess(rel_err(drift[:, [0, 2, 3]], data["drift_dvx_ddphi_ddthetap"]), self.TOL)
        self.assertLess(rel_err(minv_b, data["Minv_B"]), self.TOL)
        self.assertLess(rel_err(sd[:, 4:], data["dv"]), self.TOL)
        # row 0 is the upright equilibrium with zero input
        np.testing.assert_allclose(dv[0], 0.0, atol=1e-15)

    def test_lagrange_general_nw(self):
        data = load_oracle("lagrange_general_nw.json")
        self.assertEqual(len(data["configs"]), 4)
        for cfg in data["configs"]:
            P = CmdParameters.prototype(alpha=cfg["alpha"], l=cfg["l"],
                                        roller_self_friction=bool(cfg["roller_self_friction"]))
            model = CmdModel(P)
            with self.subTest(alpha=cfg["alpha"]):
                self.assertLess(rel_err(model.friction(), cfg["F"]), self.TOL)
                self.assertLess(rel_err(model.input_matrix(), cfg["B"]), self.TOL)
                S = cfg["samples"]
                M = [model.mass_matrix(s["p"]) for s in S]
                Cv = [model.coriolis_vector(s["p"], s["v"]) for s in S]
                G = [model.gravity(s["p"]) for s in S]
                dv = [model.forward_dynamics(s["p"], s["v"], s["tau"]) for s in S]
                self.assertLess(rel_err(M, [s["M"] for s in S]), self.TOL)
                self.assertLess(rel_err(Cv, [s["Cv"] for s in S]), self.TOL)
                self.assertLess(rel_err(G, [s["G"] for s in S]), self.TOL)
                self.assertLess(rel_err(dv, [s["dv"] for s in S]), self.TOL)


class TestEnergy(unittest.TestCase):

    X0 = np.array([0.1, -0.2, 0.5, 0.3, 0.4, -0.3, 1.0, -0.5])  # lean 0.3 rad, moving

    def test_conserved_without_friction_and_torque(self):
        model = CmdModel(CmdParameters.prototype(k_vw=0.0, k_vr=0.0, k_rw=0.0))
        np.testing.assert_array_equal(model.friction(), 0.0)
        tau = np.zeros(4)
        sol = solve_ivp(lambda t, x: model.state_derivative(x, tau), (0.0, 5.0), self.X0,
                        method="DOP853", rtol=1e-12, atol=1e-12, t_eval=np.linspace(0, 5, 501))
        self.assertTrue(sol.success, sol.message)
        E = np.array([model.energy(x) for x in sol.y.T])
        drift = np.max(np.abs(E - E[0])) / abs(E[0])
        self.assertLess(drift, 1e-7)
        # a non-trivial motion: the pendulum swings through a large angle
        self.assertGreater(np.ptp(sol.y[3]), 1.0)
        # energy(x) = 1/2 v^T M v + m_p g h_p cos(theta_p)
        P = model.params
        x = self.X0
        self.assertAlmostEqual(
            model.energy(x),
            0.5 * x[4:] @ model.mass_matrix(x[:4]) @ x[4:] + P.m_p * P.g * P.h_p * math.cos(x[3]),
            places=14)

    def test_balance_with_friction_and_torque(self):
        """E(T) - E(0) = int (v^T F v + v^T B tau) dt  along a 5 s trajectory."""
        model = CmdModel(CmdParameters.prototype())
        amp = np.array([0.08, -0.06, 0.07, -0.05])
        freq = np.array([1.1, 0.7, 1.9, 1.3])
        phase = np.array([0.0, 0.5, 1.0, 1.5])

        def tau(t):
            return amp * np.sin(2 * math.pi * freq * t + phase)

        def rhs(t, z):
            x = z[:8]
            u = tau(t)
            v = x[4:]
            return np.r_[model.state_derivative(x, u), model.friction_power(v),
                         model.motor_power(v, u)]

        sol = solve_ivp(rhs, (0.0, 5.0), np.r_[self.X0, 0.0, 0.0], method="DOP853",
                        rtol=1e-12, atol=1e-12, t_eval=np.linspace(0, 5, 101))
        self.assertTrue(sol.success, sol.message)
        E = np.array([model.energy(z[:8]) for z in sol.y.T])
        W_fric, W_motor = sol.y[8], sol.y[9]
        # both kinds of work matter on this trajectory
        self.assertLess(W_fric[-1], -0.1)
        self.assertGreater(np.max(np.abs(W_motor)), 0.01)
        dE = E - E[0]
        W = W_fric + W_motor
        self.assertLess(np.max(np.abs(dE - W)) / np.max(np.abs(W)), 1e-6)
        # friction alone removes energy monotonically (the prototype's F is dissipative)
        self.assertTrue(np.all(np.diff(W_fric) < 0))


class TestGenericAndInverse(unittest.TestCase):

    def test_autodiff_matches_float_and_finite_differences(self):
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
        rng = np.random.default_rng(17)
        for n_w in (3, 4, 5):
            model = _model(n_w, roller_self_friction=(n_w == 5))
            for _ in range(5):
                p, v = _random_state(rng)
                tau = rng.uniform(-0.2, 0.2, n_w)
                z = np.r_[p, v, tau]
                zad = InitializeAutoDiff(z).ravel()
                out = model.forward_dynamics_generic(zad[:4], zad[4:8], zad[8:])
                dv = model.forward_dynamics(p, v, tau)
                value = ExtractValue(out).ravel()
                self.assertLess(rel_err(value, dv), 1e-12)
                J = ExtractGradient(out)
                self.assertEqual(J.shape, (4, 8 + n_w))
                h = 1e-6
                J_fd = np.column_stack([
                    (model.forward_dynamics((z + h * e)[:4], (z + h * e)[4:8], (z + h * e)[8:])
                     - model.forward_dynamics((z - h * e)[:4], (z - h * e)[4:8], (z - h * e)[8:]))
                    / (2 * h) for e in np.eye(len(z))])
                self.assertLess(rel_err(J, J_fd), 1e-7)
                # exact structure: dv does not depend on x, y, phi; d dv / d tau = M^-1 B
                np.testing.assert_array_equal(J[:, :3], 0.0)
                M = model.mass_matrix(p)
                self.assertLess(rel_err(J[:, 8:], np.linalg.solve(M, model.input_matrix())), 1e-12)

    def test_symbolic_matches_float(self):
        from pydrake.symbolic import Expression, Variable
        model = _model(3)
        z_vars = [Variable(f"z{i}") for i in range(11)]
        ze = np.array([Expression(zi) for zi in z_vars])
        out = model.forward_dynamics_generic(ze[:4], ze[4:8], ze[8:])
        rng = np.random.default_rng(18)
        p, v = _random_state(rng)
        tau = rng.uniform(-0.2, 0.2, 3)
        env = dict(zip(z_vars, np.r_[p, v, tau]))
        value = np.array([e.Evaluate(env) for e in out])
        self.assertLess(rel_err(value, model.forward_dynamics(p, v, tau)), 1e-12)

    def test_state_derivative(self):
        rng = np.random.default_rng(19)
        model = _model(5)
        p, v = _random_state(rng)
        tau = rng.uniform(-0.2, 0.2, 5)
        dx = model.state_derivative(np.r_[p, v], tau)
        c, s = math.cos(p[2]), math.sin(p[2])
        np.testing.assert_allclose(dx[:4], [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2], v[3]],
                                   rtol=1e-15)
        np.testing.assert_allclose(dx[4:], model.forward_dynamics(p, v, tau), rtol=1e-15)

    def test_inverse_of_forward(self):
        """inverse_dynamics(forward_dynamics(tau)) = Lambda^+ Lambda tau, residual 0."""
        rng = np.random.default_rng(20)
        for n_w in (3, 4, 5):
            model = _model(n_w)
            projector = model.Lambda_pinv @ model.input_map()
            for _ in range(20):
                p, v = _random_state(rng)
                tau = rng.uniform(-0.2, 0.2, n_w)
                dv = model.forward_dynamics(p, v, tau)
                tau_ls, residual = model.inverse_dynamics(p, v, dv)
                with self.subTest(n_w=n_w):
                    np.testing.assert_allclose(tau_ls, projector @ tau, rtol=0, atol=1e-11)
                    self.assertLess(abs(residual), 1e-11)
                    # it reproduces the same motion
                    self.assertLess(rel_err(model.forward_dynamics(p, v, tau_ls), dv), 1e-11)
                    if n_w == 3:
                        np.testing.assert_allclose(tau_ls, tau, atol=1e-11)

    def test_infeasible_acceleration_has_residual(self):
        """dv + M^-1 e_4 changes the generalised force by e_4, which no torque
        produces: residual = h_4 - r_w h_2 grows by exactly 1."""
        rng = np.random.default_rng(21)
        for n_w in (3, 4, 5):
            model = _model(n_w)
            p, v = _random_state(rng)
            tau = rng.uniform(-0.2, 0.2, n_w)
            dv = model.forward_dynamics(p, v, tau)
            bad = dv + np.linalg.solve(model.mass_matrix(p), [0, 0, 0, 1.0])
            _, residual = model.inverse_dynamics(p, v, bad)
            self.assertAlmostEqual(residual, 1.0, places=10)
            # changing dv within the actuated directions keeps it feasible
            ok = dv + np.linalg.solve(model.mass_matrix(p), model.input_matrix() @ np.ones(n_w))
            self.assertLess(abs(model.inverse_dynamics(p, v, ok)[1]), 1e-11)

    def test_allocate_within_limits(self):
        rng = np.random.default_rng(22)
        for n_w in (3, 4, 5):
            model = _model(n_w)
            for _ in range(10):
                u = rng.uniform(-1, 1, 3) * [1.0, 1.0, 0.1]
                tau = model.Lambda_pinv @ u
                np.testing.assert_allclose(model.allocate(u), tau, rtol=1e-15)
                limit = 1.01 * np.max(np.abs(tau))
                np.testing.assert_allclose(model.allocate(u, tau_max=limit), tau, rtol=1e-15)
                np.testing.assert_allclose(model.input_map() @ tau, u, atol=1e-12)

    def test_allocate_saturated_is_bounded_least_squares(self):
        """With tau_max active: |tau_i| <= tau_max and the KKT conditions of
        min |Lambda tau - u|^2 + ridge |tau|^2 hold."""
        rng = np.random.default_rng(23)
        tau_max = 0.18
        ridge = 1e-9
        for n_w in (3, 4, 5):
            model = _model(n_w)
            L = model.input_map()
            for _ in range(10):
                u = rng.uniform(-1, 1, 3) * [30.0, 30.0, 3.0]
                if np.max(np.abs(model.Lambda_pinv @ u)) <= tau_max:
                    continue
                tau = model.allocate(u, tau_max=tau_max, ridge=ridge)
                self.assertLessEqual(np.max(np.abs(tau)), tau_max * (1 + 1e-12))
                grad = L.T @ (L @ tau - u) + ridge * tau
                gscale = np.max(np.abs(L.T @ u))
                for g, t in zip(grad, tau):
                    if t >= tau_max * (1 - 1e-9):
                        self.assertLessEqual(g, 1e-8 * gscale)
                    elif t <= -tau_max * (1 - 1e-9):
                        self.assertGreaterEqual(g, -1e-8 * gscale)
                    else:
                        self.assertLess(abs(g), 1e-8 * gscale)
                # no worse than clipping or scaling the unconstrained solution
                t0 = model.Lambda_pinv @ u
                cost = np.linalg.norm(L @ tau - u)
                self.assertLessEqual(cost, np.linalg.norm(L @ np.clip(t0, -tau_max, tau_max) - u))
                scaled = t0 * tau_max / np.max(np.abs(t0))
                self.assertLessEqual(cost, np.linalg.norm(L @ scaled - u))


class TestBatchedResidual(unittest.TestCase):
    """`generalized_force_residuals` is `generalized_force_residual` row by row."""

    def test_rows_match_the_scalar_residual(self):
        rng = np.random.default_rng(11)
        for n_w in (3, 4, 5):
            params = CmdParameters(l=list(np.linspace(-0.12, 0.12, n_w)),
                                   alpha=[(-1) ** i * math.pi / 4 for i in range(n_w)],
                                   m_p=float(rng.uniform(1.0, 3.0)),
                                   h_p=float(rng.uniform(0.1, 0.3)))
            model = CmdModel(params)
            p, v, dv = (rng.normal(scale=2.0, size=(40, 4)) for _ in range(3))
            batched = model.generalized_force_residuals(p, v, dv)
            rows = np.array([model.generalized_force_residual(p[i], v[i], dv[i])
                             for i in range(len(p))])
            self.assertEqual(batched.shape, (40, 4))
            np.testing.assert_allclose(batched, rows, rtol=1e-13, atol=1e-12 * np.abs(rows).max())
            one = model.generalized_force_residuals(p[0], v[0], dv[0])
            np.testing.assert_allclose(one[0], rows[0], rtol=1e-13, atol=1e-13)


class TestBenchmarkScript(unittest.TestCase):

    def test_bench_dynamics_runs(self):
        """Smoke test of benchmarks/bench_dynamics.py (no timing asserted)."""
        import contextlib
        import io
        import runpy

        from tests._shared import REPO
        module = runpy.run_path(str(REPO / "benchmarks" / "bench_dynamics.py"))
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            results = module["main"](["--seconds", "0.01", "--n_w", "3", "--rounds", "1"])
        self.assertEqual(len(results), 5)
        self.assertTrue(all(rate > 0 for _, rate in results))
        self.assertIn("AutoDiffXd", out.getvalue())


if __name__ == "__main__":
    unittest.main()
