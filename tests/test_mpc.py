"""Dual-mode MPC (thesis chapter 6): prediction model, terminal set, QP, closed loops."""

import math
import unittest
from pathlib import Path

import numpy as np

from cmd_drake import CmdParameters
from cmd_drake.config.lqr import LqrControllerConfig
from cmd_drake.config.mpc import MpcControllerConfig, cached_design
from cmd_drake.config.references import SetpointReference
from cmd_drake.control.lqr import linearize_upright, zoh_discretize
from cmd_drake.control.mpc import MpcSettings, design_mpc, tracking_error
from cmd_drake.control.terminal_set import maximal_admissible_set
from cmd_drake.diagram import build, simulate
from cmd_drake.errors import DomainError, ParameterError, ScenarioError
from cmd_drake.scenario import Scenario, default_simulator_config, load_scenario
from cmd_drake.systems.lqr import LqrBalanceController
from cmd_drake.systems.mpc import MODE_LQR, MODE_QP, MpcQp

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
LEAN_STEP_X0 = [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]   # diagrams/balance.yaml's case
STEP_Y = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
TAU = 0.1


def simulate_closed_loop(config, x0, x_ref, duration):
    """``plant <- controller <- set point`` through the wiring layer (fixed-step RK3
    at 2 ms), logged at the control updates: ``x`` (the state at ``t_k``),
    ``tau`` (held from ``t_k``), ``diagnostics`` (of the update at ``t_k``),
    ``fell``, ``t_end`` and the ``controller`` system."""
    s = Scenario(name="mpc_loop", duration=duration, controller=config,
                 reference=SetpointReference(target=list(x_ref[:3])), initial_state=list(x0),
                 log_rate_hz=config.rate_hz, simulator=default_simulator_config(0.002))
    built = build(s)
    r = simulate(built)
    out = {"fell": r.fell, "t_end": r.summary["duration_s"], "controller": built.controller}
    if not r.fell:
        u = r.per_update()
        out.update(x=u["x"], tau=u["tau"], diagnostics=u.get("diagnostics"))
    return out


def _points_in_set(tset, n, rng, scale):
    """``n`` random directions scaled to ``scale`` times the set's boundary."""
    pts = []
    for _ in range(n):
        d = rng.standard_normal(8)
        gd = tset.G @ d
        s = np.min(tset.h[gd > 0] / gd[gd > 0])  # boundary along d
        pts.append(scale * s * d)
    return pts


class DesignTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.params = CmdParameters.prototype()
        cls.settings = MpcSettings()
        cls.d = cached_design(cls.params, cls.settings)
        cls.qp = MpcQp(cls.d)

    def test_prediction_model_is_the_zoh_linearisation(self):
        Ac, Bc = linearize_upright(self.params)
        A, B = zoh_discretize(Ac, Bc, 0.02)
        np.testing.assert_allclose(self.d.A, A, atol=1e-14)
        np.testing.assert_allclose(self.d.B, B, atol=1e-14)
        self.assertEqual(self.d.dt, 0.02)

    def test_terminal_cost_solves_the_dare(self):
        A, B, K, P = self.d.A, self.d.B, self.d.K, self.d.P
        Q = np.diag(self.settings.Q)
        R = self.settings.R * np.eye(4)
        res = A.T @ P @ A - P - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A) + Q
        self.assertLess(np.abs(res).max() / np.abs(P).max(), 1e-9)
        np.testing.assert_allclose(K, np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A),
                                   atol=1e-9 * np.abs(K).max())
        self.assertLess(np.max(np.abs(np.linalg.eigvals(self.d.Phi))), 1.0)

    def test_condensed_cost_equals_the_infinite_sum(self):
        # Closed-loop paradigm: e0'Pe0 + sum c'(R + B'PB)c is the infinite-horizon
        # cost of the predicted loop; checked against a 3000-step simulation.
        d, rng = self.d, np.random.default_rng(1)
        Q, R = np.diag(self.settings.Q), self.settings.R * np.eye(4)
        e = np.array([0.1, -0.4, 0.2, 0.1, 0.2, -0.3, 0.5, 0.3])
        z = np.zeros(d.n_z)
        z[d.slices["c"]] = 0.05 * rng.standard_normal(d.nc * 4)
        delta = np.array([0.02, -0.3, 0.1])
        z[d.slices["delta"]] = delta
        z[d.slices["t"]] = np.abs(delta)
        E, U = d.predict(z, e, steps=3000)
        shift = np.concatenate([delta, np.zeros(5)])
        total = sum((x - shift) @ Q @ (x - shift) for x in E[:-1]) + sum(u @ R @ u for u in U)
        offset = self.settings.offset_weight * delta @ delta + d.lam * np.abs(delta).sum()
        self.assertAlmostEqual(d.qp.cost(z, e), total + offset, delta=1e-9 * total)

    def test_terminal_set_is_invariant_admissible_and_maximal(self):
        d, tset, rng = self.d, self.d.terminal_set, np.random.default_rng(2)
        self.assertGreater(tset.steps, 0)
        self.assertLessEqual(tset.G.shape[0], tset.rows_before_pruning)
        ylim = np.array(self.settings.output_limits)
        for e in _points_in_set(tset, 40, rng, 0.999):
            x = e.copy()
            for _ in range(200):  # the LQR from inside never violates a constraint
                self.assertTrue(tset.contains(x, 1e-7))
                self.assertLessEqual(np.abs(d.K @ x).max(), TAU * (1 + 1e-7))
                self.assertTrue(np.all(np.abs(x[[3, 4, 5, 6]]) <= ylim * (1 + 1e-7)))
                x = d.Phi @ x
        for e in _points_in_set(tset, 40, rng, 1.01):  # just outside: a violation follows
            x, violated = e.copy(), False
            for _ in range(tset.steps + 1):
                violated |= np.abs(d.K @ x).max() > TAU or np.any(np.abs(x[[3, 4, 5, 6]]) > ylim)
                x = d.Phi @ x
            self.assertTrue(violated)

    def test_inside_the_terminal_set_the_qp_returns_the_lqr_input(self):
        d, rng = self.d, np.random.default_rng(3)
        for scale in (0.3, 0.9, 0.999):
            for e in _points_in_set(d.terminal_set, 8, rng, scale):
                ok, z, cost, _, _ = self.qp.solve(e)
                self.assertTrue(ok)
                # Solver tolerance: Clarabel's interior point, 1e-4 of the limit.
                np.testing.assert_allclose(d.first_input(z, e), -d.K @ e, atol=1e-5)
                self.assertLess(np.abs(d.split(z)["delta"]).max(), 1e-7)
                self.assertAlmostEqual(cost, e @ d.P @ e, delta=1e-6 * max(1.0, e @ d.P @ e))

    def test_without_the_exact_l1_weight_the_qp_leaves_the_lqr(self):
        # The exactness margin matters: at the point of the terminal set where
        # |2 E'P e| is largest, a lambda below lambda_min moves the pseudo-reference.
        from scipy.optimize import linprog
        d = self.d
        best = None
        for j in range(3):
            for sgn in (1.0, -1.0):
                r = linprog(-sgn * 2 * d.P[j], A_ub=d.terminal_set.G, b_ub=d.terminal_set.h,
                            bounds=[(None, None)] * 8, method="highs")
                if best is None or -r.fun > best[0]:
                    best = (-r.fun, r.x)
        self.assertAlmostEqual(best[0], d.lambda_min, delta=1e-6 * d.lambda_min)
        e = 0.999 * best[1]
        weak = MpcQp(d)
        g0 = d.qp.g0.copy()
        g0[d.slices["t"]] = 0.5 * d.lambda_min
        import dataclasses
        weak.design = dataclasses.replace(d, qp=dataclasses.replace(d.qp, g0=g0))
        ok, z, _, _, _ = weak.solve(e)
        self.assertTrue(ok)
        self.assertGreater(np.abs(weak.design.split(z)["delta"]).max(), 1e-4)

    def test_settings_and_sets_are_checked(self):
        with self.assertRaisesRegex(ParameterError, r"^nc: "):
            design_mpc(self.params, MpcSettings(nc=0))
        with self.assertRaisesRegex(ParameterError, r"^output_limits: "):
            design_mpc(self.params, MpcSettings(output_limits=(0.3, 1.0)))
        with self.assertRaisesRegex(DomainError, r"^Phi: .*Schur"):
            maximal_admissible_set(np.eye(2) * 1.1, np.eye(2), np.ones(2))
        with self.assertRaisesRegex(ParameterError, r"^solver: "):
            MpcQp(self.d, "qpoases")

    def test_tracking_error_matches_the_lqr(self):
        rng = np.random.default_rng(4)
        lqr = LqrBalanceController(self.d.K, rate_hz=50.0)
        for _ in range(5):
            x, r = rng.standard_normal(8), rng.standard_normal(8)
            np.testing.assert_allclose(tracking_error(x, r), lqr.error(x, r), atol=1e-15)


class NominalLoopTest(unittest.TestCase):
    """On its own (linear) prediction model the MPC is recursively feasible and its
    optimal cost is a Lyapunov function: J(k+1) <= J(k) - l(e_k, u_k)."""

    def test_cost_decreases_by_the_stage_cost(self):
        d = cached_design(CmdParameters.prototype(), MpcSettings())
        qp = MpcQp(d)
        Q, R = np.diag(d.settings.Q), d.settings.R * np.eye(4)
        e = tracking_error(LEAN_STEP_X0, STEP_Y)
        J_prev, stage_prev, modes = None, None, []
        for _ in range(120):
            e0 = e.copy()  # the error about the pseudo-steady state x_s = x_r + E delta
            if d.in_terminal_set(e):
                u, J = -d.K @ e, e @ d.P @ e
                modes.append(MODE_LQR)
            else:
                ok, z, J, _, _ = qp.solve(e)
                self.assertTrue(ok)
                u = d.first_input(z, e)
                e0[:3] -= d.split(z)["delta"]
                modes.append(MODE_QP)
            self.assertLessEqual(np.abs(u).max(), TAU + 1e-6)
            if J_prev is not None:
                self.assertLessEqual(J, J_prev - stage_prev + 1e-6 * J_prev)
            J_prev, stage_prev = J, e0 @ Q @ e0 + u @ R @ u
            e = d.A @ e + d.B @ u
        self.assertEqual(modes[0], MODE_QP)
        self.assertEqual(modes[-1], MODE_LQR)


class ClosedLoopTest(unittest.TestCase):
    """The nonlinear plant in a Drake diagram under the MPC."""

    @classmethod
    def setUpClass(cls):
        cls.params = CmdParameters.prototype()
        cls.d = cached_design(cls.params, MpcSettings())
        cls.loop = simulate_closed_loop(MpcControllerConfig(), LEAN_STEP_X0, STEP_Y, 5.0)
        cls.ctrl = cls.loop["controller"]

    def test_lean_and_step_is_recovered_within_the_torque_limit(self):
        r = self.loop
        self.assertFalse(r["fell"])
        self.assertLess(np.abs(r["x"][-1] - STEP_Y).max(), 1e-3)
        self.assertLessEqual(np.abs(r["tau"]).max(), TAU)
        D = r["diagnostics"]
        qp = D[:, 2] == MODE_QP
        self.assertGreater(qp.sum(), 10)
        # The QP's own first move (before any clipping) respects the limit.
        self.assertLessEqual(D[qp, 4].max(), TAU * (1 + 1e-6))
        self.assertEqual(self.ctrl.stats["fallback_steps"], 0)
        # It uses the limit: saturated at the start, as in thesis Fig 6.5.
        self.assertGreater(np.sum(np.any(np.abs(r["tau"]) >= TAU * (1 - 1e-6), axis=1)), 3)
        # And ends in mode 2 (the LQR inside the terminal set).
        self.assertTrue(np.all(D[-50:, 2] == MODE_LQR))

    def test_cost_decreases_along_the_run(self):
        J = self.loop["diagnostics"][:, 0]
        self.assertTrue(np.all(np.isfinite(J)))
        # Model mismatch at 0.3 rad lets J rise by < 0.1 % of J(0) once (first step).
        self.assertLess(np.max(np.diff(J)), 2e-3 * J[0])
        self.assertLess(J[-1], 1e-6 * J[0])

    def test_the_same_gain_saturated_falls(self):
        # The MPC's terminal law itself (the aggressive LQR at 50 Hz), clipped at 0.1 N m.
        config = MpcControllerConfig()
        lqr = LqrControllerConfig(Q=config.Q, R=config.R, rate_hz=50.0, torque_limit=TAU)
        r = simulate_closed_loop(lqr, LEAN_STEP_X0, STEP_Y, 2.0)
        np.testing.assert_allclose(r["controller"].K, self.d.K, rtol=1e-6, atol=1e-9)
        self.assertTrue(r["fell"])
        self.assertLess(r["t_end"], 1.0)


class ThesisFiguresTest(unittest.TestCase):
    """The qualitative claims of thesis 6.1.5 and 6.2 (its Q, R and output limits are not
    in the extracted text, so the shapes are checked, not its numbers)."""

    @classmethod
    def setUpClass(cls):
        cls.params = CmdParameters.prototype()
        cls.settings = MpcSettings()
        cls.d = cached_design(cls.params, cls.settings)

    def _run(self, x0, ref, duration=4.0):
        r = simulate_closed_loop(MpcControllerConfig(), x0, ref, duration)
        self.assertFalse(r["fell"])
        return r

    def test_fig_6_5_y_step(self):
        # "asymptotic convergence, minimal overshoot ... saturating the input for a
        # number of samples"; c_0 and c_inf jump at the step and tend to zero.
        r = self._run([0.0] * 8, STEP_Y)
        x, tau, D = r["x"], r["tau"], r["diagnostics"]
        self.assertLess(abs(x[-1, 1] - 1.0), 1e-3)
        self.assertLess(x[:, 1].max() - 1.0, 0.02)          # overshoot < 2 cm (1.1 cm)
        sat = np.any(np.abs(tau) >= TAU * (1 - 1e-6), axis=1)
        self.assertGreaterEqual(sat.sum(), 5)               # 12 steps
        self.assertLessEqual(np.abs(x[:, 5]).max(), 1.0 * 1.01)   # vy within its limit
        n = self.d.n_w
        c_inf = D[:, 6 + n:6 + 2 * n]
        self.assertGreater(np.abs(c_inf[0]).max(), 1e-2)
        self.assertLess(np.abs(c_inf[-1]).max(), 1e-9)

    def test_fig_6_7_x_step_is_close_to_bang_bang(self):
        # "close to bang-bang control without any constraint violation ... saturate
        # all four inputs for a large number of timesteps".
        r = self._run([0.0] * 8, [1.0, 0, 0, 0, 0, 0, 0, 0])
        x, tau = r["x"], r["tau"]
        self.assertLess(abs(x[-1, 0] - 1.0), 1e-3)
        n_sat = np.sum(np.abs(tau) >= TAU * (1 - 1e-6), axis=1)
        # Three of the four wheels sit at the limit for most of the acceleration
        # (the fourth balances the yaw torque: the l_i are asymmetric); all four only
        # for a couple of steps, unlike the thesis' figure.
        self.assertGreaterEqual(np.sum(n_sat >= 3), 15)
        self.assertLessEqual(np.abs(x[:, 4]).max(), 1.0 * 1.01)   # vx within its limit

    def test_pseudo_reference_makes_every_step_feasible(self):
        # 6.1.5: without c_inf the QP is infeasible beyond a short step
        # (thesis: ~0.1 m at n_c = 10; here 0.13 m in x, 0.50 m in y).
        plain = MpcQp(self.d.without_pseudo_reference())
        full = MpcQp(self.d)
        for axis, small in ((0, 0.1), (1, 0.4)):
            e_small, e_big = np.zeros(8), np.zeros(8)
            e_small[axis], e_big[axis] = -small, -1.0
            self.assertTrue(plain.solve(e_small)[0])
            self.assertFalse(plain.solve(e_big)[0])
            self.assertTrue(full.solve(e_big)[0])
            self.assertTrue(full.solve(100 * e_big)[0])


class ScenarioTest(unittest.TestCase):

    def test_mpc_balance_runs_where_balance_aggressive_falls(self):
        from cmd_drake.runner import run_scenario
        aggressive = run_scenario(load_scenario(DIAGRAMS / "balance_aggressive.yaml"),
                                  duration=2.0)
        self.assertFalse(aggressive.summary["upright"])
        sc = load_scenario(DIAGRAMS / "mpc_balance.yaml")
        self.assertEqual(sc.controller.Q, load_scenario(
            DIAGRAMS / "balance_aggressive.yaml").controller.Q)
        res = run_scenario(sc, duration=3.0)
        s = res.summary
        self.assertTrue(s["upright"])
        self.assertLess(s["final_position_error_m"], 0.02)
        self.assertLessEqual(s["max_abs_tau_Nm"], 0.1)
        stats = s["controller_info"]["solve_stats"]
        self.assertGreater(stats["qp_steps"], 10)
        self.assertGreater(stats["lqr_steps"], 10)
        self.assertEqual(stats["fallback_steps"], 0)
        self.assertGreater(stats["solve_time_total_s"], 0.0)

    def test_bad_fields_are_one_line_errors(self):
        base = "name: m\nduration: 1\ncontroller:\n  type: mpc\n"
        for extra, pattern in (("  nc: 0\n", r"controller\.nc: "),
                               ("  solver: qpoases\n", r"controller\.solver: "),
                               ("  solver: osqp\n", r"controller\.solver: osqp is benchmark-only"),
                               ("  output_limits: [1, 2]\n", r"controller\.output_limits: "),
                               ("  horizon: 3\n", r"controller\.horizon: unknown field")):
            with self.subTest(extra=extra):
                with self.assertRaisesRegex(ScenarioError, pattern) as cm:
                    load_scenario(text=base + extra)
                self.assertNotIn("\n", str(cm.exception))
        sc = load_scenario(text=base + "  mas_max_steps: 2\n")
        with self.assertRaisesRegex(ScenarioError, r"^controller: terminal set: not determined "
                                                   r"within 2 steps"):
            sc.controller.make_controller(sc.plant)


class GeneralWheelsTest(unittest.TestCase):

    def test_three_wheels(self):
        p = CmdParameters.prototype(alpha=[math.pi / 4, -math.pi / 4, math.pi / 4],
                                    l=[-0.105, 0.0, 0.105])
        d = cached_design(p, MpcSettings())
        self.assertEqual(d.K.shape, (3, 8))
        ok, z, _, _, _ = MpcQp(d).solve(tracking_error(LEAN_STEP_X0, STEP_Y))
        self.assertTrue(ok)
        self.assertLessEqual(np.abs(d.first_input(z, tracking_error(LEAN_STEP_X0, STEP_Y))).max(),
                             TAU * (1 + 1e-6))


if __name__ == "__main__":
    unittest.main()
