"""The thesis' MPC with reference preview and c_inf (6.1): model, cost, MAS, slacks, QP, solvers."""

import math
import unittest

import numpy as np

from cmd_drake import CmdParameters
from cmd_drake.config.mpc import ESTIMATE_MARGINS, PRESETS, MpcControllerConfig, cached_design
from cmd_drake.control.mpc_constraints import SLACK_SCHEMES, output_rows
from cmd_drake.control.mpc_preview import (
    CONSTANT_MODE_EPS,
    PreviewMpcSettings,
    design_preview_mpc,
    discrete_lyapunov,
)
from cmd_drake.control.qp_solvers import solver_available
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.mpc import MODE_LQR, MODE_SATURATED_LQR, MODE_SHIFTED, MpcController, MpcQp

PARAMS = CmdParameters.prototype()
SMALL = PreviewMpcSettings(nc=4, nr=6)          # the thesis preset with short horizons (~2 s)


def small_design():
    return cached_design(PARAMS, SMALL)


def preset_design():
    return cached_design(PARAMS, MpcControllerConfig(preset="thesis_simulation").settings())


def nominal_thetas(d, target=(0.0, 1.0, 0.0), steps=40, x0=None):
    """Parameters of a nominal (linear-model) closed loop of a pose step, solved by Clarabel."""
    qp = MpcQp(d, "clarabel")
    x = np.zeros(8) if x0 is None else np.asarray(x0, float)
    world = np.zeros(3)
    out = []
    for _ in range(steps):
        xw = x.copy()
        xw[:3] = world
        th = d.parameter(xw, None, np.tile(target, (d.nr, 1)))
        out.append(th)
        ok, z, *_ = qp.solve(th)
        assert ok
        x = d.A @ xw + d.B @ d.first_input(z, th)
        world = x[:3].copy()
    return out


class ModelAndCostTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.d = small_design()

    def test_autonomous_model_is_the_law_on_the_zoh_model(self):
        d, rng = self.d, np.random.default_rng(0)
        s = d.zslices
        Z = rng.standard_normal(d.Psi.shape[0]) * 0.1
        for _ in range(12):
            x, c, cinf, r = Z[s["x"]], Z[s["c"]], Z[s["c_inf"]], Z[s["r"]]
            u = -d.K @ (x - d.Mx @ r[:3]) + d.Mu @ r[:3] + c[:d.n_w]
            Zn = d.Psi @ Z
            np.testing.assert_allclose(Zn[s["x"]], d.A @ x + d.B @ u, atol=1e-14)
            np.testing.assert_allclose(Zn[s["c"]], np.concatenate([c[d.n_w:], cinf]), atol=0)
            np.testing.assert_allclose(Zn[s["r"]], np.concatenate([r[3:], r[-3:]]), atol=0)
            Z = Zn
        self.assertEqual(np.abs(d.Mu).max(), 0.0)   # every pose is an equilibrium

    def _stage_sum(self, Z, steps):
        d, s = self.d, self.d.zslices
        Q, R = np.diag(d.settings.Q), d.settings.R * np.eye(d.n_w)
        J = 0.0
        for _ in range(steps):
            r1 = Z[s["r"]][:3]
            u = d._input_of(Z)
            Z = d.Psi @ Z
            ex, eu = Z[s["x"]] - d.Mx @ r1, u - d.Mu @ r1
            J += ex @ Q @ ex + eu @ R @ eu
        return J

    def test_lyapunov_cost_is_the_infinite_sum(self):
        # (6.1.20): J = Z'SZ, checked against 3000 steps of the prediction (c_inf = 0).
        d, rng = self.d, np.random.default_rng(1)
        Z = rng.standard_normal(d.Psi.shape[0]) * 0.1
        Z[d.zslices["c_inf"]] = 0.0
        xi = d.T @ Z
        self.assertAlmostEqual(xi @ d.S_xi @ xi, self._stage_sum(Z, 3000),
                               delta=1e-12 * self._stage_sum(Z, 3000))
        th = np.concatenate([Z[d.zslices["x"]], Z[d.zslices["r"]]])
        z = np.zeros(d.n_z)
        z[d.slices["c"]] = Z[d.zslices["c"]]
        self.assertAlmostEqual(d.cost(z, th), xi @ d.S_xi @ xi, delta=1e-12)

    def test_constant_perturbation_cost_diverges_as_the_split_says(self):
        # With c_inf != 0 every step past the transient costs c_inf' M'WM c_inf, M =
        # [G; I - K G], G = (I - Phi)^-1 B: the steady offset of the constant
        # perturbation.  S_cinf is that over 1 - rho^2, rho = 1 - 1e-15 (the author's fix).
        d, rng = self.d, np.random.default_rng(2)
        Z = rng.standard_normal(d.Psi.shape[0]) * 0.05
        per_step = (self._stage_sum(Z, 4000) - self._stage_sum(Z, 2000)) / 2000
        G = np.linalg.solve(np.eye(8) - d.Phi, d.B)
        M = np.vstack([G, np.eye(d.n_w) - d.K @ G])
        W = np.diag(np.concatenate([d.settings.Q, [d.settings.R] * d.n_w]))
        cinf = Z[d.zslices["c_inf"]]
        self.assertAlmostEqual(per_step, cinf @ M.T @ W @ M @ cinf, delta=1e-9 * per_step)
        rho2 = CONSTANT_MODE_EPS * (2 - CONSTANT_MODE_EPS)
        np.testing.assert_allclose(d.S_cinf * rho2, M.T @ W @ M, rtol=1e-9)
        np.testing.assert_allclose(d.pseudo_reference_offset(cinf), (G @ cinf)[:3], rtol=1e-12)

    def test_cross_terms_vanish_and_a_held_reference_needs_no_perturbation(self):
        # The closed-loop paradigm: K is the LQR of (Q, R), so S_xc = 0; at rest the
        # unconstrained optimum towards a held reference is c = 0 for any distance.
        d = self.d
        nc = d.nc * d.n_w
        self.assertLess(np.abs(d.S_xi[:8, 8:8 + nc]).max(), 1e-12 * np.abs(d.S_xi).max())
        for target in ((0.5, -0.2, 0.1), (30.0, 20.0, 2.0)):
            th = d.parameter(np.zeros(8), None, np.tile(target, (d.nr, 1)))
            self.assertLess(np.abs(d.K_free @ th).max(), 1e-12 * max(1, np.abs(th).max()))

    def test_doubling_solves_the_discrete_lyapunov_equation(self):
        rng = np.random.default_rng(3)
        F = rng.standard_normal((6, 6))
        F *= 0.95 / np.max(np.abs(np.linalg.eigvals(F)))
        W = np.eye(6)
        S = discrete_lyapunov(F, W)
        np.testing.assert_allclose(F.T @ S @ F + W, S, atol=1e-12 * np.abs(S).max())
        with self.assertRaisesRegex(ParameterError, "not stable"):
            discrete_lyapunov(1.01 * np.eye(2), np.eye(2))

    def test_parameter_is_the_body_frame_preview(self):
        d = self.d
        x = np.array([1.0, 2.0, math.pi / 2, 0.1, 0.2, 0.3, 0.4, 0.5])
        prev = np.tile([1.0, 3.0, math.pi / 2 + 2 * math.pi], (d.nr, 1))
        th = d.parameter(x, None, prev)
        np.testing.assert_allclose(th[:3], 0.0)
        np.testing.assert_allclose(th[3:8], x[3:])
        np.testing.assert_allclose(th[8:11], [1.0, 0.0, 0.0], atol=1e-12)  # 1 m ahead: body +x


class ConstraintsTest(unittest.TestCase):

    def test_the_velocity_polygon(self):
        G, groups = output_rows(0.3, 1.0, 1.0, 4.0, facets=8)
        poly = G[groups != 0][:, 4:6]
        poly = poly[np.abs(poly).sum(axis=1) > 0]
        self.assertEqual(len(poly), 8)
        ang = 2 * math.pi * np.arange(8) / 8
        for v in np.column_stack([np.cos(ang), np.sin(ang)]):  # vertices on the circle
            self.assertAlmostEqual((poly @ v).max(), 1.0, places=12)
        self.assertLessEqual(np.max(poly @ np.array([0.0, 0.0])), 1.0)
        self.assertEqual(sorted(set(groups)), [0, 1, 2, 3])
        self.assertEqual(int(np.sum(groups == 1)), 4)   # facets nearer the vx axis
        self.assertEqual(int(np.sum(groups == 2)), 4)

    def test_maximal_admissible_set_is_invariant_and_admissible(self):
        d, rng = small_design(), np.random.default_rng(4)
        G, h = d.mas.G, d.mas.h
        found = 0
        for _ in range(400):
            v = rng.standard_normal(G.shape[1])
            gv = G @ v
            if not np.any(gv > 0):
                continue
            Z = 0.999 * np.min(h[gv > 0] / gv[gv > 0]) * v
            found += 1
            for _ in range(120):  # from inside, the autonomous model never leaves it
                self.assertTrue(np.all(d.G_stage @ Z <= 1 + 1e-7))
                self.assertTrue(np.all(G @ Z <= h + 1e-7))
                Z = d.Psi @ Z
            if found >= 25:
                break
        self.assertGreaterEqual(found, 25)

    def test_every_pruned_row_is_needed(self):
        from scipy.optimize import linprog
        d, rng = small_design(), np.random.default_rng(5)
        G, h = d.mas.G, d.mas.h
        for k in rng.choice(G.shape[0], 12, replace=False):
            others = np.delete(np.arange(G.shape[0]), k)
            r = linprog(-G[k], A_ub=G[others], b_ub=h[others],
                        bounds=[(None, None)] * G.shape[1], method="highs")
            self.assertTrue(r.status == 3 or -r.fun > h[k] + 1e-9)

    def test_every_slack_scheme_is_selectable_and_feasible(self):
        th = nominal_thetas(small_design(), steps=1)[0]
        counts = {}
        for scheme in SLACK_SCHEMES:
            with self.subTest(scheme=scheme):
                d = design_preview_mpc(PARAMS, PreviewMpcSettings(nc=4, nr=6, slack_scheme=scheme),
                                       mas=small_design().mas)
                ok, z, *_ = MpcQp(d, "clarabel").solve(th)
                self.assertTrue(ok)
                counts[scheme] = d.slacks.n
        base = small_design()
        out = (base.mas.kind == 1) & (base.mas.step > 0)
        self.assertEqual(counts["none"], 0)
        self.assertEqual(counts["individual"], int(out.sum()))
        self.assertEqual(counts["shared"], 4)
        # theta_p and vy: their own at d = 1, 2 (n_i = 3 counts d = 0, the current
        # state, whose rows are dropped); vx and dphi shared from d = 1; 4 shared.
        self.assertEqual(counts["individual_to_ni_for_theta_p_and_vy_then_shared"], 8)
        self.assertEqual(counts["individual_to_nc_then_shared"], 4 * 3 + 4)
        with self.assertRaisesRegex(ParameterError, "^slack_scheme: unknown"):
            design_preview_mpc(PARAMS, PreviewMpcSettings(slack_scheme="some"))


class ThesisNumbersTest(unittest.TestCase):
    """The thesis preset's sizes (6.1.9: "S_MAS can be defined using 65 individual
    output constraints ... increasing the QP DoF from 44 to 109")."""

    def test_qp_dimensions_of_the_thesis_preset(self):
        d = preset_design()
        self.assertEqual(d.nc * d.n_w + d.n_w, 44)          # c and c_inf: the thesis' 44
        # Not reproduced: our MAS of the preset has 210 output rows (12 per depth 0..10,
        # then 10, 6 and 4 to depth 23) and 288 torque rows, 498 in all (504 before
        # pruning, determined at t* = 35 at tolerance 1e-9).  Every output row up to
        # depth n_c is needed: c_{i-1} moves x_i, so no other row bounds it.  The
        # thesis' 65 could not be matched by any variant tried (docs/api/guide/control.md).
        self.assertEqual(d.mas_output_rows, 210)
        self.assertEqual(d.mas.G.shape[0], 498)
        individual = int(np.sum((d.mas.kind == 1) & (d.mas.step > 0)))
        self.assertEqual(44 + individual, 242)              # thesis: 109
        self.assertEqual(d.n_z, 44 + 8)                     # the preset's scheme: 8 slacks


    def test_c_inf_makes_every_step_feasible(self):
        # 6.1.5: without c_inf "this limits step translations to approximately 0.1 m for
        # n_c = 10"; with it S_MCAS spans every (x, y, phi).  Not reproduced: with the
        # preset (soft outputs, hard torques) steps from rest stay feasible without
        # c_inf up to 0.43 m in x and 0.86 m in y (bisection), not 0.1 m.
        import dataclasses
        d = preset_design()
        zl, zu = d.qp.z_lb.copy(), d.qp.z_ub.copy()
        zl[d.slices["c_inf"]] = zu[d.slices["c_inf"]] = 0.0
        plain = MpcQp(dataclasses.replace(d, qp=dataclasses.replace(d.qp, z_lb=zl, z_ub=zu)),
                      "clarabel")
        full = MpcQp(d, "clarabel")

        def th(axis, size):
            target = np.zeros(3)
            target[axis] = size
            return d.parameter(np.zeros(8), None, np.tile(target, (d.nr, 1)))

        for axis, ok, bad in ((0, 0.40, 0.45), (1, 0.83, 0.89)):
            self.assertTrue(plain.solve(th(axis, ok))[0])
            self.assertFalse(plain.solve(th(axis, bad))[0])
            self.assertTrue(full.solve(th(axis, 100.0))[0])


class SolverTest(unittest.TestCase):
    """Every back end on the same QPs as the MathematicalProgram (Clarabel) reference."""

    @classmethod
    def setUpClass(cls):
        cls.d = small_design()
        cls.thetas = nominal_thetas(cls.d, steps=40)

    def test_back_ends_agree_with_the_reference(self):
        d = self.d
        ref = MpcQp(d, "clarabel")
        refs = [ref.solve(th) for th in self.thetas]
        # The loop's back end, DAQP.  The first-order and proximal ones (osqp,
        # osqp_direct, proxsuite) miss 1e-6 on these QPs (slack weights 1e-5 .. 1e5):
        # BENCHMARKS.md reports by how much.
        for name in ("daqp",):
            if not solver_available(name):
                self.skipTest(f"{name} is not installed (pip install {name})")
            with self.subTest(solver=name):
                q = MpcQp(d, name)
                for th, (_ok0, z0, J0, _, _) in zip(self.thetas, refs):
                    ok, z, J, _, _ = q.solve(th)
                    self.assertTrue(ok)
                    # The applied torque, the plan (c, c_inf) and the cost to 1e-6;
                    # the slacks weighted 1e-5 are left out: a slack of 1e-5 moves the
                    # cost by 1e-15, and the interior point leaves unused ones there.
                    tol = 1e-6
                    np.testing.assert_allclose(d.first_input(z, th), d.first_input(z0, th),
                                               atol=tol)
                    np.testing.assert_allclose(z[:d.slices["s"].start],
                                               z0[:d.slices["s"].start], atol=tol)
                    self.assertAlmostEqual(J, J0, delta=tol * max(1.0, abs(J0)))

    def test_daqp_is_hot_started_from_the_previous_working_set(self):
        if not solver_available("daqp"):
            self.skipTest("daqp is not installed")
        from cmd_drake.control.qp_solvers import DaqpQp
        d = self.d
        hot, it_hot, it_cold = DaqpQp(d.qp), 0, 0
        for th in self.thetas[:25]:
            g, lb, ub, _ = d.qp.update(th)
            it_hot += hot.solve(g, lb, ub).iterations
            it_cold += DaqpQp(d.qp).solve(g, lb, ub).iterations
        self.assertLess(it_hot, 0.7 * it_cold)

    def test_hard_first_is_hard_whenever_that_is_feasible(self):
        # The thesis' weights let the softened QP use its near-free short-horizon
        # slacks although every constraint could hold; hard_first does not, and
        # softens only where the hard QP is infeasible (vy = 2 m/s).
        import dataclasses
        d = self.d
        dh = cached_design(PARAMS, dataclasses.replace(SMALL, hard_first=True))
        self.assertIsNone(d.qp.hard_first)
        soft, hard = MpcQp(d, "clarabel"), MpcQp(dh, "clarabel")
        s = d.slices["s"]
        used = 0
        for th in self.thetas:
            ok0, z0, J0, _, _ = soft.solve(th)
            ok, z, J, _, _ = hard.solve(th)
            self.assertTrue(ok0 and ok)
            self.assertFalse(hard.backend.softened)
            self.assertLessEqual(np.abs(z[s]).max(), 1e-7)
            self.assertGreaterEqual(J, J0 - 1e-6 * max(1.0, abs(J0)))
            used += bool(z0[s].max() > 1e-4)
        self.assertGreater(used, 0)
        x = np.zeros(8)
        x[5] = 2.0
        ok, z, *_ = hard.solve(dh.parameter(x))
        self.assertTrue(ok)
        self.assertTrue(hard.backend.softened)
        self.assertGreater(z[s].max(), 1e-3)

    def test_output_margins_tighten_the_planned_limits(self):
        import dataclasses
        st = dataclasses.replace(SMALL, output_margins=(0.01, 0.01, 0.01, 0.0))
        self.assertEqual(st.tightened_limits, (0.29, 0.99, 0.99, 4.0))
        with self.assertRaisesRegex(ParameterError, "^output_margins: "):
            dataclasses.replace(SMALL, output_margins=(0.3, 0.0, 0.0, 0.0)).validate()

    def test_unknown_and_missing_back_ends_are_one_line_errors(self):
        with self.assertRaisesRegex(ParameterError, "^solver: must be one of"):
            MpcQp(self.d, "qpoases")

    def test_failures_fall_back_within_the_torque_limit_and_are_counted(self):
        d = self.d
        ctrl = MpcController(d, "clarabel")

        class Failing:
            def solve(self, g, lb, ub, guess=None):
                from cmd_drake.control.qp_solvers import QpResult
                return QpResult(False, None, math.nan, 0.0, 0, 0)

        th = self.thetas[0]
        tau, z, diag = ctrl.control(th)  # a real plan first
        ctrl.qp.backend = Failing()
        tau, z2, diag = ctrl.control(self.thetas[1], z)
        self.assertEqual(diag[2], MODE_SHIFTED)
        self.assertLessEqual(np.abs(tau).max(), d.settings.torque_limit)
        tau, _, diag = ctrl.control(100 * self.thetas[1], None)
        self.assertEqual(diag[2], MODE_SATURATED_LQR)
        self.assertLessEqual(np.abs(tau).max(), d.settings.torque_limit)
        self.assertEqual(ctrl.stats["fallback_steps"], 2)

    def test_dual_mode_is_the_qp_optimum_where_it_skips_the_qp(self):
        d = self.d
        ctrl = MpcController(d, "clarabel")
        qp = MpcQp(d, "clarabel")
        hits = 0
        for th in self.thetas[-12:]:
            tau, z, diag = ctrl.control(th)
            if diag[2] == MODE_LQR:
                hits += 1
                ok, zq, *_ = qp.solve(th)
                np.testing.assert_allclose(d.first_input(zq, th), tau, atol=1e-6)
        self.assertGreater(hits, 0)


class StoredAdmissibleSetTest(unittest.TestCase):
    """The maximal admissible set kept on disk as arrays, named by its inputs."""

    def test_read_back_keyed_on_the_inputs(self):
        import os
        import tempfile
        from pathlib import Path
        from unittest import mock

        from cmd_drake.config import mpc as config
        from cmd_drake.control.terminal_set import maximal_admissible_set
        Phi = np.array([[0.9, 0.2], [0.0, 0.7]])
        F = np.vstack([np.eye(2), -np.eye(2)])
        f = np.ones(4)
        kind, index = np.zeros(4, int), np.arange(4)
        with tempfile.TemporaryDirectory() as d, mock.patch.dict(os.environ,
                                                                  {"CMD_DRAKE_CACHE": d}):
            first = config.stored_admissible_set(Phi, F, f, kind, index, max_steps=50)
            files = sorted(Path(d).iterdir())
            self.assertEqual([p.suffix for p in files], [".npz"])
            with mock.patch.object(config, "maximal_admissible_set",
                                   side_effect=AssertionError("computed again")):
                again = config.stored_admissible_set(Phi, F, f, kind, index, max_steps=50)
            want = maximal_admissible_set(Phi, F, f, kind, index, max_steps=50)
            for got in (first, again):
                for name in ("G", "h", "kind", "index", "step"):
                    np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
                self.assertEqual((got.steps, got.rows_before_pruning),
                                 (want.steps, want.rows_before_pruning))
            # other numbers, or other options: another file
            config.stored_admissible_set(0.5 * Phi, F, f, kind, index, max_steps=50)
            config.stored_admissible_set(Phi, F, f, kind, index, max_steps=60)
            self.assertEqual(len(list(Path(d).iterdir())), 3)
            # an unreadable file is computed afresh
            files[0].write_bytes(b"not an npz file")
            broken = config.stored_admissible_set(Phi, F, f, kind, index, max_steps=50)
            np.testing.assert_array_equal(broken.G, want.G)


class ConfigTest(unittest.TestCase):

    def test_tuning_fields_read_the_preset_without_an_attribute_hook(self):
        self.assertNotIn("__getattribute__", vars(MpcControllerConfig))
        c = MpcControllerConfig(preset="thesis_experimental", nc=12)
        self.assertEqual((c.torque_limit, c.nr, c.nc, c.period), (0.08, 12, 12, 0.035))
        self.assertEqual((c.given("torque_limit"), c.given("nc")), (None, 12))
        self.assertEqual(MpcControllerConfig().torque_limit, PRESETS[""]["torque_limit"])

    def test_presets(self):
        sim = MpcControllerConfig(preset="thesis_simulation")
        s = sim.settings()
        self.assertEqual((s.nc, s.nr, s.R, s.torque_limit), (10, 10, 0.2, 0.1))
        self.assertAlmostEqual(s.dt, 0.035, places=15)
        self.assertEqual(s.Q, (1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01))
        self.assertEqual(s.slack_scheme, "individual_to_ni_for_theta_p_and_vy_then_shared")
        self.assertEqual((s.ni, s.cinf_weight, s.mas_tolerance), (3, 1e-12, 1e-9))
        self.assertEqual(s.slack_weights, (1e4, 1e-5, 1e-5, 1e-5))
        self.assertEqual(s.shared_slack_weights, (1e5, 1e5, 1e2, 1e2))
        # Ours, not the thesis' (docs/api/guide/control.md, "Output constraints"):
        self.assertEqual((s.hard_first, s.output_margins), (True, (0.01, 0.01, 0.02, 0.0)))
        exp = MpcControllerConfig(preset="thesis_experimental").settings()
        self.assertEqual((exp.torque_limit, exp.nr, exp.R), (0.08, 12, 0.5))
        over = MpcControllerConfig(preset="thesis_simulation", nc=28, nr=28)
        self.assertEqual((over.settings().nc, over.nc, over.torque_limit), (28, 28, 0.1))
        self.assertEqual(MpcControllerConfig().formulation, "pseudo_reference")
        self.assertEqual(set(PRESETS), {"", "thesis_simulation", "thesis_experimental"})

    def test_estimate_margins_follow_the_estimator(self):
        # Left out: ESTIMATE_MARGINS of the scenario's estimator, added to the
        # model's output_margins; given: that value; the pseudo-reference refuses it.
        base = "name: m\nduration: 1\ncontroller:\n  type: mpc\n  preset: thesis_simulation\n"
        truth = load_scenario(text=base).controller.settings()
        self.assertEqual(truth.output_margins, (0.01, 0.01, 0.02, 0.0))
        ekf = load_scenario(text=base, overrides=["estimator=ekf"]).controller.settings()
        np.testing.assert_allclose(ekf.output_margins, np.add((0.01, 0.01, 0.02, 0.0),
                                                              ESTIMATE_MARGINS["ekf"]))
        own = load_scenario(text=base + "  estimate_margins: [0, 0, 0.02, 0]\n",
                            overrides=["estimator=ekf"]).controller.settings()
        np.testing.assert_allclose(own.output_margins, (0.01, 0.01, 0.04, 0.0))
        for extra, pattern in (("  estimate_margins: [0.1]\n", r"controller\.estimate_margins: "),
                               ("  estimate_margins: [0, -1, 0, 0]\n",
                                r"controller\.estimate_margins\[1\]: must be >= 0")):
            with self.subTest(extra=extra):
                with self.assertRaisesRegex(ScenarioError, pattern) as cm:
                    load_scenario(text=base + extra)
                self.assertNotIn("\n", str(cm.exception))
        with self.assertRaisesRegex(ScenarioError, r"controller\.estimate_margins: not a field"):
            load_scenario(text="name: m\nduration: 1\ncontroller:\n  type: mpc\n"
                               "  estimate_margins: [0, 0, 0, 0]\n")

    def test_bad_fields_are_one_line_errors(self):
        base = "name: m\nduration: 1\ncontroller:\n  type: mpc\n  preset: thesis_simulation\n"
        for extra, pattern in (("  slack_scheme: few\n", r"controller\.slack_scheme: "),
                               ("  offset_weight: 3\n", r"controller\.offset_weight: not a "),
                               ("  nr: 0\n", r"controller\.nr: "),
                               ("  formulation: qp\n", r"controller\.formulation: "),
                               ("  solver: proxsuite\n", r"controller\.solver: proxsuite is "
                                                         r"benchmark-only"),
                               ("  hard_first: 2\n", r"controller\.hard_first: "),
                               ("  output_margins: [0.1]\n", r"controller\.output_margins: "),
                               ("  output_margins: [0.5, 0, 0, 0]\n",
                                r"controller\.output_margins: must be")):
            with self.subTest(extra=extra):
                with self.assertRaisesRegex(ScenarioError, pattern) as cm:
                    load_scenario(text=base + extra)
                self.assertNotIn("\n", str(cm.exception))
        with self.assertRaisesRegex(ScenarioError, r"controller\.preset: unknown"):
            load_scenario(text="name: m\nduration: 1\ncontroller:\n  type: mpc\n  preset: x\n")


if __name__ == "__main__":
    unittest.main()
