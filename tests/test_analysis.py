"""Tests of cmd_drake.analysis: linearisation, controllability, accessibility (thesis 3.2.2)."""

import json
import math
import unittest
import warnings

import numpy as np

from cmd_drake import CmdModel, CmdParameters, DomainError
from cmd_drake.analysis import (
    ACCESSIBILITY_RTOL,
    KALMAN_RTOL,
    THESIS_SET,
    LieBracketEvaluator,
    accessibility_rank,
    bracket_levels,
    bracket_name,
    controllability_rank,
    controllability_report,
    equilibrium_state,
    format_controllability_report,
    linearize,
    linearize_at,
    numerical_rank,
    parse_bracket,
    stability,
    uncontrollable_modes,
)
from cmd_drake.analysis.accessibility import random_states
from tests._shared import rel_err

N = 8


def _h_p_zero():
    """The prototype with the CoM on the wheel axis (warns, as it should)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        params = CmdParameters.prototype().replace(h_p=0.0)
    assert any("h_p = 0" in str(w.message) for w in caught)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = CmdModel(params)
    return model


LAYOUTS = {
    "n_w=3": dict(alpha=[math.pi / 4, -math.pi / 4, math.pi / 4], l=[-0.1, 0.0, 0.1]),
    "n_w=5": dict(alpha=[math.pi / 4, -math.pi / 4, math.pi / 4, -math.pi / 4, math.pi / 4],
                  l=[-0.14, -0.07, 0.0, 0.07, 0.14]),
    "n_w=5 irregular": dict(alpha=[0.5, -0.7, 0.9, -0.6, 0.4],
                            l=[-0.15, -0.08, 0.01, 0.07, 0.13]),
}


class LinearizationTest(unittest.TestCase):
    def setUp(self):
        self.model = CmdModel(CmdParameters.prototype())

    def test_autodiff_jacobian_matches_central_differences(self):
        rng = np.random.default_rng(7)
        for _ in range(3):
            x = rng.uniform(-1, 1, 8)
            tau = rng.uniform(-0.2, 0.2, 4)
            lin = linearize_at(self.model, x, tau)
            J_fd = np.zeros((8, 12))
            z = np.concatenate([x, tau])
            for k in range(12):
                h = 1e-6 * max(1.0, abs(z[k]))
                zp, zm = z.copy(), z.copy()
                zp[k] += h
                zm[k] -= h
                J_fd[:, k] = (self.model.state_derivative(zp[:8], zp[8:])
                              - self.model.state_derivative(zm[:8], zm[8:])) / (2 * h)
            self.assertLess(rel_err(lin.A, J_fd[:, :8]), 1e-6)
            self.assertLess(rel_err(lin.B, J_fd[:, 8:]), 1e-6)

    def test_reduced_input_matrix(self):
        # B = B_u Lambda, and B_u = [0; M^-1 B_hat] (3.2.28-29).
        lin = linearize(self.model, 0.0)
        self.assertLess(rel_err(lin.B_u @ self.model.Lambda, lin.B), 1e-12)
        M = self.model.mass_matrix(lin.x0[:4])
        self.assertLess(rel_err(lin.B_u[4:], np.linalg.solve(M, self.model.B_hat)), 1e-12)
        np.testing.assert_array_equal(lin.B_u[:4], 0.0)

    def test_equilibrium_is_a_fixed_point(self):
        for theta_p in (0.0, math.pi, -math.pi, 2 * math.pi):
            x = equilibrium_state(theta_p, x=0.3, y=-1.2, phi=2.0)
            np.testing.assert_allclose(self.model.state_derivative(x, np.zeros(4)), 0.0,
                                       atol=1e-12)

    def test_non_equilibrium_pitch_is_rejected(self):
        with self.assertRaisesRegex(DomainError, "theta_p"):
            linearize(self.model, 0.3)
        with self.assertRaisesRegex(DomainError, "x0"):
            linearize_at(self.model, np.zeros(7))
        with self.assertRaisesRegex(DomainError, "tau0"):
            linearize_at(self.model, np.zeros(8), np.zeros(3))


class ControllabilityTest(unittest.TestCase):
    def test_prototype_rank_8(self):
        model = CmdModel(CmdParameters.prototype())
        for theta_p, phi in ((0.0, 0.0), (0.0, 1.1), (math.pi, -2.0)):
            lin = linearize(model, theta_p, x=0.5, y=-0.2, phi=phi)
            for B in (lin.B, lin.B_u):
                r = controllability_rank(lin.A, B)
                self.assertEqual(r.rank, N, (theta_p, phi, r.singular_values))
            self.assertEqual(uncontrollable_modes(lin.A, lin.B), [])

    def test_h_p_zero_rank_7(self):
        model = _h_p_zero()
        for theta_p in (0.0, math.pi):
            lin = linearize(model, theta_p)
            r = controllability_rank(lin.A, lin.B)
            self.assertEqual(r.rank, N - 1, r.singular_values)
            # the tolerance separates the lost direction by many decades
            self.assertLess(r.largest_dropped, 1e-3 * KALMAN_RTOL)
            self.assertGreater(r.smallest_kept, 1e3 * KALMAN_RTOL)
            modes = uncontrollable_modes(lin.A, lin.B)
            self.assertEqual(len(modes), 1)
            self.assertAlmostEqual(abs(modes[0]), 0.0, places=9)

    def test_other_layouts_rank_8(self):
        for name, layout in LAYOUTS.items():
            with self.subTest(name):
                model = CmdModel(CmdParameters.prototype(**layout))
                for theta_p in (0.0, math.pi):
                    lin = linearize(model, theta_p)
                    self.assertEqual(controllability_rank(lin.A, lin.B).rank, N)
                    self.assertEqual(controllability_rank(lin.A, lin.B_u).rank, N)

    def test_upright_unstable_hanging_stable(self):
        for params in (CmdParameters.prototype(), CmdParameters.prototype(**LAYOUTS["n_w=3"])):
            model = CmdModel(params)
            up = stability(linearize(model, 0.0).A)
            self.assertTrue(up.unstable)
            self.assertEqual(up.label, "unstable")
            lam = up.eigenvalues[0]  # sorted by decreasing real part
            self.assertGreater(lam.real, 1.0)
            self.assertEqual(lam.imag, 0.0)
            down = stability(linearize(model, math.pi).A)
            self.assertFalse(down.unstable)
            self.assertLessEqual(down.max_real, down.tol)
            # the hanging pendulum swings: a lightly damped complex pair
            self.assertTrue(np.any(np.abs(down.eigenvalues.imag) > 1.0))

    def test_numerical_rank_is_scale_aware(self):
        rng = np.random.default_rng(3)
        base = rng.standard_normal((6, 9))
        deficient = base.copy()
        deficient[5] = deficient[:5].T @ rng.standard_normal(5)  # a dependent row
        # unit changes of up to 1e6 (the documented range, well inside 1 / rtol)
        rows = np.diag(10.0 ** rng.uniform(-3, 3, 6))
        cols = np.diag(10.0 ** rng.uniform(-3, 3, 9))
        self.assertEqual(numerical_rank(rows @ base @ cols).rank, 6)
        self.assertEqual(numerical_rank(rows @ deficient @ cols).rank, 5)
        # plain eps-relative SVD rank is fooled by the units
        self.assertLess(np.linalg.matrix_rank(np.diag([1.0, 1e-17])), 2)
        self.assertEqual(numerical_rank(np.diag([1.0, 1e-17])).rank, 2)


class AccessibilityTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.model = CmdModel(CmdParameters.prototype())
        cls.ev = LieBracketEvaluator(cls.model)

    def test_bracket_names(self):
        for name in THESIS_SET:
            self.assertEqual(bracket_name(parse_bracket(name)), name)
        self.assertEqual(parse_bracket("[g1, [f, g1]]"), ("g1", ("f", "g1")))
        with self.assertRaisesRegex(DomainError, "bracket"):
            parse_bracket("[f,h]")
        levels = bracket_levels(2)
        names = [bracket_name(n) for lev in levels for n in lev]
        self.assertEqual(len(names), len(set(names)))
        self.assertTrue(set(THESIS_SET) <= set(names))

    def test_control_affine_form(self):
        from cmd_drake.analysis import ControlAffineForm
        form = ControlAffineForm(self.model)
        rng = np.random.default_rng(2)
        for x in random_states(3, seed=9):
            u = rng.uniform(-2, 2, 3)
            G = form.input_matrix(x)
            xdot = np.asarray(form.drift(x), dtype=float) + G @ u
            ref = self.model.state_derivative(x, self.model.Lambda_pinv @ u)
            self.assertLess(rel_err(xdot, ref), 1e-12)
            # (3.2.46) for the prototype's symmetric layout: v-rows
            # [[g51, 0, g53], [0, g62, 0], [g71, 0, g73], [0, g82, 0]], p-rows zero
            zero = np.array([[1, 1, 1], [1, 1, 1], [1, 1, 1], [1, 1, 1],
                             [0, 1, 0], [1, 0, 1], [0, 1, 0], [1, 0, 1]], dtype=bool)
            self.assertLess(np.max(np.abs(G[zero])), 1e-12 * np.max(np.abs(G)))
            self.assertGreater(np.min(np.abs(G[~zero])), 1e-3 * np.max(np.abs(G)))

    def test_brackets_at_equilibrium_are_kalman_columns(self):
        # f(x_e) = 0, so [f, g] = -A g and [f, [f, g]] = A^2 g there.
        for theta_p in (0.0, math.pi):
            x = equilibrium_state(theta_p, phi=0.7)
            lin = linearize(self.model, theta_p, phi=0.7)
            for j in (1, 2, 3):
                g = lin.B_u[:, j - 1]
                self.assertLess(rel_err(self.ev.value(f"g{j}", x), g), 1e-12)
                self.assertLess(rel_err(self.ev.value(f"[f,g{j}]", x), -lin.A @ g), 1e-12)
                self.assertLess(rel_err(self.ev.value(f"[f,[f,g{j}]]", x), lin.A @ lin.A @ g),
                                1e-8)

    def test_autodiff_matches_symbolic(self):
        sym = LieBracketEvaluator(self.model, method="symbolic")
        x = random_states(1, seed=11)[0]
        for name, tol in (("[f,g2]", 1e-12), ("[g1,[f,g1]]", 1e-8), ("[[f,g1],[f,g3]]", 1e-8)):
            with self.subTest(name):
                self.assertLess(rel_err(self.ev.value(name, x), sym.value(name, x)), tol)

    def test_rank_8_stla(self):
        states = [equilibrium_state(0.0), equilibrium_state(math.pi, phi=1.0)]
        states += list(random_states(2, seed=5))
        for x in states:
            r = accessibility_rank(self.ev, x)
            self.assertEqual(r.level_ranks[:2], [3, 6])
            self.assertEqual(r.rank, N)
            self.assertEqual(r.thesis_set_rank, N)
            self.assertEqual(len(r.basis), N)
            self.assertGreater(r.smallest_kept, 1e3 * ACCESSIBILITY_RTOL)
            # the greedy basis really spans R^8
            self.assertEqual(numerical_rank(self.ev.matrix(r.basis, x)).rank, N)

    def test_other_layouts_and_h_p_zero(self):
        models = [CmdModel(CmdParameters.prototype(**LAYOUTS["n_w=3"])),
                  CmdModel(CmdParameters.prototype(**LAYOUTS["n_w=5"])), _h_p_zero()]
        for model in models:
            r = accessibility_rank(model, equilibrium_state(0.0))
            self.assertEqual(r.rank, N)
        # h_p = 0: rank 7 linearly, yet accessible through [g1, [f, g3]] (module notes)
        lin = linearize(models[-1], 0.0)
        Co_plus = np.hstack([np.hstack([np.linalg.matrix_power(lin.A, k) @ lin.B_u
                                        for k in range(N)]),
                             LieBracketEvaluator(models[-1]).value("[g1,[f,g3]]",
                                                                   lin.x0)[:, None]])
        self.assertEqual(numerical_rank(Co_plus).rank, N)

    def test_bad_method(self):
        with self.assertRaisesRegex(DomainError, "method"):
            LieBracketEvaluator(self.model, method="finite")


class ReportTest(unittest.TestCase):
    def test_report_and_format(self):
        rep = controllability_report(CmdParameters.prototype(), n_random=2)
        json.dumps(rep)
        self.assertEqual(rep["upright"]["kalman_rank"], N)
        self.assertEqual(rep["hanging"]["kalman_rank_u"], N)
        self.assertTrue(rep["controllable"])
        self.assertEqual(rep["upright"]["stability"], "unstable")
        self.assertNotEqual(rep["hanging"]["stability"], "unstable")
        self.assertEqual(rep["accessibility"]["rank"], N)
        self.assertEqual(len(rep["accessibility"]["states"]), 4)
        self.assertEqual(rep["rank_tolerance"]["kalman_rtol"], KALMAN_RTOL)
        text = format_controllability_report(rep)
        self.assertIn("8/8", text)
        self.assertIn("full: STLA", text)
        self.assertIn("[g1,[f,g1]]", text)
        self.assertIn("rtol = 1.0e-09", text)

    def test_report_h_p_zero(self):
        rep = controllability_report(_h_p_zero(), accessibility=False)
        self.assertEqual(rep["upright"]["kalman_rank"], N - 1)
        self.assertFalse(rep["controllable"])
        self.assertIsNone(rep["accessibility"])
        text = format_controllability_report(rep)
        self.assertIn("7/8", text)
        self.assertIn("uncontrollable modes (PBH)", text)


if __name__ == "__main__":
    unittest.main()
