"""The backstepping controllers of thesis ch. 5 as Drake systems, their scenarios and figures.

One closed-loop run per figure (Figs 5.7, 5.10, 5.13: the diagrams/ scenarios, a
few simulated seconds each) is shared by the tests of that figure.
"""

import unittest
from pathlib import Path

import numpy as np

from cmd_drake import CmdParameters, DomainError, ParameterError, ScenarioError
from cmd_drake.config import CONTROLLERS, REFERENCES
from cmd_drake.control import (
    PartialFeedbackLinearization,
    backstepping_laws as bl,
    inertial_velocity_law as iv,
    steady_state as ss,
)
from cmd_drake.control.backstepping_law import DIAGNOSTICS, LAW_STATE, BacksteppingLaw
from cmd_drake.diagram import build, simulate as simulate_built
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.backstepping import BacksteppingController

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
CONVERGED = 3e-3  # |theta_p - theta_pr| (rad) below which the inner loop counts as converged


class simulate:
    """A backstepping scenario's run through the wiring layer, its logs row by row
    at the control updates (`RunResult.per_update`): ``t``, ``x`` (the state at
    ``t_k``), ``law_state`` (the controller state the update at ``t_k`` reads),
    ``diagnostics`` and ``tau`` (what it computed), ``reference``."""

    def __init__(self, scenario, duration):
        s = scenario.replace(duration=duration, log_rate_hz=scenario.controller.rate_hz)
        built = build(s)
        result = simulate_built(built)
        u = result.per_update()
        self.t, self.x, self.reference, self.tau = u["t"], u["x"], u["reference"], u["tau"]
        self.law_state, self.diagnostics = u["law_state_before"], u["diagnostics"]
        self.controller, self.wall_s = built.controller, result.wall_s

    def diag(self, name):
        return self.diagnostics[:, DIAGNOSTICS.index(name)]

    def law(self, name):
        return self.law_state[:, LAW_STATE.index(name)]


def inertial_velocity(x):
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    return np.column_stack([c * x[:, 4] - s * x[:, 5], s * x[:, 4] + c * x[:, 5]])


class SteadyStateModelTest(unittest.TestCase):
    """The precomputed f_ss equals the reference functions of steady_state / the PFL."""

    @classmethod
    def setUpClass(cls):
        cls.pfl = PartialFeedbackLinearization()
        cls.m = bl.SteadyStateModel(cls.pfl)

    def test_a_model_it_cannot_represent_is_a_parameter_error(self):
        # lean coefficients cubic in the velocity: one clear line, not an assertion
        class Cubic:
            max_lean = self.pfl.max_lean

            def lean_coefficients(self, x, w):
                c_n, c_d = PartialFeedbackLinearization().lean_coefficients(x, w)
                return c_n + x[4] ** 3, c_d
        with self.assertRaisesRegex(ParameterError, r"^pfl: .* not quadratic .*off by [^\n]*$"):
            bl.SteadyStateModel(Cubic())

    def states(self, n=6, seed=0):
        rng = np.random.default_rng(seed)
        for _ in range(n):
            yield np.concatenate([rng.uniform(-2, 2, 3), [rng.uniform(-0.3, 0.3)],
                                  rng.uniform(-1, 1, 2), [rng.uniform(-3, 3)], [0.0]])

    def test_values_match_the_reference_functions(self):
        zero = np.zeros(3)
        for x in self.states():
            with self.subTest(x=x.tolist()):
                self.assertAlmostEqual(self.m.f(x, x[3]), self.pfl.dvy_ss(x), delta=1e-12)
                self.assertAlmostEqual(self.m.df_dtheta(x, x[3]), self.pfl.dvy_dtheta(x, zero),
                                       delta=1e-11)
                target = -x[4] * x[6]
                th = ss.steady_lean(self.pfl, x, target)
                self.assertAlmostEqual(self.m.lean(x, target), th, delta=1e-13)
                self.assertAlmostEqual(self.m.lean(x, target, guess=th + 0.05), th, delta=1e-12)
                w = np.array([0.4, -1.3, 0.0])
                self.assertAlmostEqual(self.m.lean_rate(x, w, th, dvy_rate=0.7),
                                       ss.steady_lean_rate(self.pfl, x, w, theta_ss=th,
                                                           dvy_rate=0.7), delta=1e-10)

    def test_lean_refuses_like_steady_lean(self):
        far = np.array([0, 0, 0, 0, 6.0, 0, 25.0, 0])
        with self.assertRaisesRegex(DomainError, r"^dvy: "):
            self.m.lean(far)
        with self.assertRaisesRegex(DomainError, r"^dvy: "):
            self.m.lean(far, guess=0.1)

    def test_body_law_fast_path_is_the_same_law(self):
        g = bl.BodyVelocityGains(theta_p_max=0.6, w1_max=2, w2_max=4)
        for x in self.states(seed=1):
            th = ss.steady_lean(self.pfl, x)
            for d in (0.05, 0.0):
                a = bl.body_velocity_law(self.pfl, x, [0.3, -1, 0], th + d, (1, 1, 4), g,
                                         check=False)
                b = bl.body_velocity_law(self.pfl, x, [0.3, -1, 0], th + d, (1, 1, 4), g,
                                         check=False, ss_model=self.m)
                np.testing.assert_allclose([b.dw1, b.dw2, b.dtheta_pr],
                                           [a.dw1, a.dw2, a.dtheta_pr], rtol=1e-10, atol=1e-12)


class InertialLawTest(unittest.TestCase):
    """The rebuilt 5.4 law makes (5.4.7) decrease as (5.4.16) along the idealised flow."""

    def test_lyapunov_derivative_is_5_4_16(self):
        pfl = PartialFeedbackLinearization()
        m = bl.SteadyStateModel.for_pfl(pfl)
        g = iv.InertialVelocityGains(theta_p_max=0.6)
        ref = (1.0, 1.0, 6.0)

        def state(s):  # s = (phi, vx, vy, dphi, w1, w2, theta_pr); theta_p = theta_pr
            return np.array([0, 0, s[0], s[6], s[1], s[2], s[3], 0.0])

        def flow(s):
            x, w = state(s), [s[4], s[5], 0.0]
            r = iv.inertial_velocity_law(pfl, x, w, s[6], ref, g, rate_at="theta_ss")
            return np.array([s[3], s[4], pfl.lateral_acceleration(x, w), s[5], r.dw1, r.dw2,
                             r.dtheta_pr])

        def V(s):
            x = state(s)
            return iv.inertial_velocity_lyapunov(x, [s[4], s[5], 0], s[6],
                                                 m.lean(x, -x[4] * x[6]), ref, g)

        rng = np.random.default_rng(3)
        for _ in range(6):
            s = np.array([rng.uniform(-3, 3), rng.uniform(-1, 1), rng.uniform(-1, 1),
                          rng.uniform(-3, 3), 0.0, rng.uniform(-3, 3), rng.uniform(-0.2, 0.2)])
            s[4] = s[2] * s[3] + rng.uniform(-1.5, 1.5)  # u1 = w1 - vy dphi inside (-2, 2)
            F, h = flow(s), 1e-6
            dV = (V(s + h * F) - V(s - h * F)) / (2 * h)
            x = state(s)
            expect = iv.inertial_velocity_lyapunov_rate(s[6], m.lean(x, -x[4] * x[6]),
                                                        s[4] - s[2] * s[3], s[5], g)
            self.assertLess(expect, 0.0)
            self.assertAlmostEqual(dV, expect, delta=1e-6 * abs(expect))

    def test_constraint_violations(self):
        pfl = PartialFeedbackLinearization()
        g = iv.InertialVelocityGains()
        x = np.array([0, 0, 0, 0, 0.5, 1.0, 3.0, 0])
        iv.inertial_velocity_law(pfl, x, [3.5, 0, 0], 0.0, (1, 1, 6), g)  # u1 = 0.5: inside
        with self.assertRaisesRegex(DomainError, r"^w1: \|w1 - vy dphi\|"):
            iv.inertial_velocity_law(pfl, x, [0.5, 0, 0], 0.0, (1, 1, 6), g)  # u1 = -2.5
        with self.assertRaisesRegex(DomainError, r"^theta_pr:"):
            iv.inertial_velocity_law(pfl, x, [3.0, 0, 0], 0.45, (1, 1, 6), g)
        with self.assertRaisesRegex(Exception, r"^Kv: must be > 0"):
            iv.InertialVelocityGains(Kv=0).validate()


class SystemTest(unittest.TestCase):
    """Ports, registration, no direct feedthrough; one step by hand."""

    def test_ports_and_registry(self):
        for kind in ("body_velocity", "inertial_velocity", "backstepping_position"):
            self.assertIn(kind, CONTROLLERS)
        self.assertIn("velocity", REFERENCES)
        s = load_scenario(DIAGRAMS / "position.yaml")
        c, info = s.controller.make_controller(s.plant)
        self.assertIsInstance(c, BacksteppingController)
        self.assertEqual(c.GetInputPort("state").size(), 8)
        self.assertEqual(c.GetInputPort("reference").size(), 8)
        self.assertEqual(c.GetOutputPort("wheel_torques").size(), 4)
        self.assertEqual(c.GetOutputPort("law_state").size(), len(LAW_STATE))
        self.assertEqual(c.GetOutputPort("diagnostics").size(), len(DIAGNOSTICS))
        self.assertAlmostEqual(c.period, 0.002)
        self.assertFalse(any(c.HasDirectFeedthrough(i, o) for i in range(2) for o in range(3)))
        self.assertEqual(info["position_gains"]["v_max"], 1.0)

    def test_step_realises_w_through_the_pfl(self):
        params = CmdParameters.prototype(alpha=[0.9, -0.7, 0.8], l=[-0.09, 0.01, 0.1])  # n_w = 3
        law = BacksteppingLaw(params, "body_velocity",
                              bl.BodyVelocityGains(theta_p_max=0.6, w1_max=2, w2_max=4))
        x = np.array([0.1, 0.2, 0.3, -0.05, 0.2, 0.1, 0.5, 0.02])
        s = np.array([0.5, 1.0, -0.04, 0, 0, 0])
        tau, s_next, diag = law.step(x, s, [0, 0, 0, 0, 1, 1, 4, 0])
        self.assertEqual(tau.shape, (3,))
        w3 = 1000 * (s[2] - x[3]) - 60 * x[7]
        dv = law.pfl.model.forward_dynamics(x[:4], x[4:], tau)
        np.testing.assert_allclose(dv[[0, 2, 3]], [s[0], s[1], w3], rtol=1e-9, atol=1e-9)
        self.assertAlmostEqual(diag[DIAGNOSTICS.index("w3")], w3)
        r = bl.body_velocity_law(law.pfl, x, [s[0], s[1], w3], s[2], (1, 1, 4), law.gains)
        np.testing.assert_allclose(s_next[:3], s[:3] + 0.002 * np.array(
            [r.dw1, r.dw2, r.dtheta_pr]), rtol=1e-10, atol=1e-12)

    def test_runtime_reference_outside_A_ss_is_refused(self):
        law = BacksteppingLaw(CmdParameters.prototype(), "body_velocity",
                              bl.BodyVelocityGains(theta_p_max=0.6, w1_max=2, w2_max=4))
        with self.assertRaisesRegex(DomainError, r"^reference: .*not below theta_p_max"):
            law.step(np.zeros(8), np.zeros(6), [0, 0, 0, 0, 2.5, 0, 8.0, 0])


class Fig51Test(unittest.TestCase):
    """Fig 5.1: with the PFL feedback, a 0.25 Hz unit square wave in each of w."""

    def test_square_wave_response(self):
        s = load_scenario(DIAGRAMS / "pfl_square_wave.yaml").replace(duration=6.0)
        r = simulate_built(build(s))
        t, x, tau = r.times, r.states, r.torques
        np.testing.assert_array_equal(r.references[:, 3:], 0.0)
        np.testing.assert_array_equal(np.abs(r.references[:, :3]), 1.0)   # w = +-1
        tri = np.interp(t % 4.0, [0, 1, 3, 4], [0, 1, -1, 0])  # integral of sign(cos(pi t / 2))
        for j, name in ((4, "vx"), (6, "dphi"), (7, "dtheta_p")):
            err = np.max(np.abs(x[:, j] - tri))
            self.assertLess(err, 1e-9, f"{name} is not the triangle (max error {err:.3g})")
        vy = x[:, 5]
        self.assertLess(vy[-1], -15.0)  # grows without bound (Fig 5.1: ~ -20 at 10 s)
        self.assertLess(vy[t.searchsorted(4.0)], vy[t.searchsorted(2.0)])
        self.assertLess(vy[-1], vy[t.searchsorted(4.0)])
        self.assertTrue(np.all(np.isfinite(tau)))
        self.assertLess(np.max(np.abs(tau)), 2.0)


def _lyapunov_increments(run, key="V"):
    V = run.diag(key)
    converged = np.abs(run.x[:-1, 3] - run.law("theta_pr")[:-1]) < CONVERGED
    return V, np.diff(V), converged


class Fig57BodyVelocityTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.s = load_scenario(DIAGRAMS / "body_velocity.yaml")
        cls.r = simulate(cls.s, duration=5.0)
        cls.g = cls.s.controller.gains

    def test_logs_are_aligned_with_the_updates(self):
        """Row k of `simulate`'s logs: x(t_k), the law state used at t_k, and what the
        update at t_k computed from them (replayed here by hand)."""
        law, r = self.r.controller.law, self.r
        for k in (0, 1, 137, len(r.t) - 2):
            tau, s_next, diag = law.step(r.x[k], r.law_state[k], r.reference[k])
            np.testing.assert_allclose(tau, r.tau[k], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(s_next, r.law_state[k + 1], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(diag[:-1], r.diagnostics[k, :-1], rtol=1e-9, atol=1e-12)

    def test_converges_to_the_reference(self):
        x = self.r.x[-1]
        np.testing.assert_allclose(x[4:7], [1.0, 1.0, 4.0], atol=2e-3)
        self.assertLess(abs(x[7]), 1e-3)

    def test_theta_p_settles_at_the_steady_lean(self):
        pfl = PartialFeedbackLinearization()
        th_ss = ss.steady_lean(pfl, np.array([0, 0, 0, 0, 1.0, 1.0, 4.0, 0]))
        self.assertAlmostEqual(self.r.x[-1, 3], th_ss, delta=1e-3)
        self.assertAlmostEqual(self.r.law("theta_pr")[-1], th_ss, delta=1e-3)

    def test_bounds_hold_at_every_step(self):
        r, g = self.r, self.g
        self.assertLess(np.max(np.abs(r.law("theta_pr"))), g.theta_p_max)
        self.assertLess(np.max(np.abs(r.x[:, 3])), g.theta_p_max)
        self.assertLess(np.max(np.abs(r.law("w1"))), g.w1_max)
        self.assertLess(np.max(np.abs(r.law("w2"))), g.w2_max)

    def test_lyapunov_does_not_increase_while_the_inner_loop_has_converged(self):
        V, dV, conv = _lyapunov_increments(self.r)
        self.assertGreater(conv.mean(), 0.5)
        self.assertLess(np.max(dV[conv]), 2e-4 * V[0])  # first update: O(dt^2) rounding of Euler
        self.assertLessEqual(np.max(dV[1:][conv[1:]]), 1e-9 * V[0])
        self.assertLess(V[-1], 1e-6 * V[0])


class Fig510InertialVelocityTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.s = load_scenario(DIAGRAMS / "inertial_velocity.yaml")
        cls.r = simulate(cls.s, duration=6.0)
        cls.g = cls.s.controller.gains

    def test_small_limit_cycle_about_the_reference(self):
        """RMS velocity error over the last third: thesis 4.1 % (its gains unpublished);
        ours 2.0 %.  Nonzero: a constant inertial velocity while turning is no equilibrium."""
        rel = self.s.reference.summary_extras(self.r.t, self.r.x)["rms_velocity_error_rel"]
        self.assertLess(rel, 0.041)
        self.assertGreater(rel, 0.002)
        tail = self.r.t > 4.0
        self.assertLess(np.max(np.abs(self.r.x[tail, 6] - 6.0)), 0.05)

    def test_bounds_hold_at_every_step(self):
        r, g = self.r, self.g
        self.assertLess(np.max(np.abs(r.law("theta_pr"))), g.theta_p_max)
        u1 = r.law("w1") - r.x[:, 5] * r.x[:, 6]
        np.testing.assert_allclose(u1, r.diag("u1"), atol=1e-12)
        self.assertLess(np.max(np.abs(u1)), g.vxf_max)
        self.assertLess(np.max(np.abs(r.law("w2"))), g.w2_max)

    def test_lyapunov_decreases_to_the_limit_cycle(self):
        V, dV, conv = _lyapunov_increments(self.r)
        self.assertLess(np.max(dV[conv]), 2e-4 * V[0])
        self.assertLess(np.max(V[self.r.t > 3.0]), 2e-3 * V[0])


class Fig513PositionTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.s = load_scenario(DIAGRAMS / "position.yaml")
        cls.r = simulate(cls.s, duration=8.0)
        cls.pg = cls.s.controller.position_gains

    def test_converges_with_minimal_overshoot(self):
        x, target = self.r.x, np.array(self.s.reference.target)
        np.testing.assert_allclose(x[-1, :3], target, atol=5e-3)
        for k in range(3):
            self.assertLess(np.max(x[:, k]) - target[k], 5e-3)

    def test_speed_and_yaw_rate_bounds_hold(self):
        r, pg = self.r, self.pg
        self.assertLess(np.max(np.hypot(r.law("dxr"), r.law("dyr"))), pg.v_max)
        self.assertLess(np.max(np.abs(r.law("dphir"))), pg.dphi_max)
        self.assertLess(np.max(np.linalg.norm(inertial_velocity(r.x), axis=1)), pg.v_max)
        self.assertLess(np.max(np.abs(r.x[:, 6])), pg.dphi_max)
        g = self.s.controller.gains
        self.assertLess(np.max(np.abs(r.diag("u1"))), g.vxf_max)
        self.assertLess(np.max(np.abs(r.law("theta_pr"))), g.theta_p_max)

    def test_position_lyapunov_does_not_increase(self):
        V, dV, conv = _lyapunov_increments(self.r, "V_position")
        self.assertLess(np.max(dV[conv]), 1e-3 * V[0])  # the first updates: dxr, dphir jump
        late = conv & (self.r.t[:-1] > 0.05)
        self.assertLessEqual(np.max(dV[late]), 0.0)
        self.assertLess(V[-1], 1e-6 * V[0])


class ScenarioErrorTest(unittest.TestCase):
    """Bad input: one-line ScenarioErrors when the scenario is validated."""

    BODY = (DIAGRAMS / "body_velocity.yaml").read_text()

    def load(self, old, new, text=None):
        text = self.BODY if text is None else text
        self.assertIn(old, text)
        return load_scenario(text=text.replace(old, new))

    def test_reference_outside_A_ss(self):
        with self.assertRaisesRegex(ScenarioError, r"reference: .*steady lean -1\.\d+ rad, "
                                                   r"not below theta_p_max = 0\.6"):
            self.load("velocity: [1.0, 1.0, 4.0]", "velocity: [2.5, 0.0, 8.0]")
        with self.assertRaisesRegex(ScenarioError, r"reference: .* is outside A_ss"):
            self.load("velocity: [1.0, 1.0, 4.0]", "velocity: [6.0, 0.0, 25.0]")
        inertial = (DIAGRAMS / "inertial_velocity.yaml").read_text()
        # Inertial steady leans only balance friction and gyroscopic terms (0.017 rad at
        # (1, 1, 6)): the set is large, a lean beyond 0.4 rad takes 40 m/s.
        with self.assertRaisesRegex(ScenarioError, r"reference: \(dxr, dyr, dphir\) = .* needs "
                                                   r"steady leans up to 0\.49\d+ rad"):
            self.load("velocity: [1.0, 1.0, 6.0]", "velocity: [40.0, 0.0, 0.0]", inertial)
        with self.assertRaisesRegex(ScenarioError, r"reference: \(dxr, dyr, dphir\) = .* is "
                                                   r"outside A_ss at some heading"):
            self.load("velocity: [1.0, 1.0, 6.0]", "velocity: [200.0, 0.0, 0.0]", inertial)

    def test_non_positive_gains_and_bounds(self):
        with self.assertRaisesRegex(ScenarioError, r"controller\.gains\.Kv: must be > 0"):
            self.load("Kv: 2.0", "Kv: 0.0")
        with self.assertRaisesRegex(ScenarioError, r"controller\.gains\.w1_max: must be > 0"):
            self.load("w1_max: 2.0", "w1_max: -2.0")
        with self.assertRaisesRegex(ScenarioError, r"controller\.inner\.K_theta_p: must be"):
            self.load("K_theta_p: 1000.0", "K_theta_p: 0.0")
        pos = (DIAGRAMS / "position.yaml").read_text()
        with self.assertRaisesRegex(ScenarioError, r"controller\.position_gains\.v_max: must"):
            self.load("v_max: 1.0", "v_max: 0.0", pos)
        with self.assertRaisesRegex(ScenarioError, r"controller\.rate_hz: must be positive"):
            self.load("rate_hz: 500", "rate_hz: -5")

    def test_start_outside_the_constraint_set(self):
        with self.assertRaisesRegex(ScenarioError, r"^scenario: initial_state: \|theta_p\| = 0\.7"):
            self.load("initial_state: [0.0, 0.0, 0.0, 0.0,", "initial_state: [0.0, 0.0, 0.0, 0.7,")
        with self.assertRaisesRegex(ScenarioError, r"initial_state: the steady lean"):
            self.load("initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
                      "initial_state: [0.0, 0.0, 0.0, 0.0, 2.5, 0.0, 8.0, 0.0]")

    def test_reference_type_must_match(self):
        with self.assertRaisesRegex(ScenarioError, r"reference: the body_velocity controller "
                                                   r"needs a reference with type: velocity, "
                                                   r"frame: body, got velocity \(inertial\)"):
            self.load("frame: body", "frame: inertial")
        with self.assertRaisesRegex(ScenarioError, r"position bounds: .* not below theta_p_max"):
            pos = (DIAGRAMS / "position.yaml").read_text()
            self.load("v_max: 1.0, dphi_max: 6.0", "v_max: 60.0, dphi_max: 1.0", pos)


class RunnerTest(unittest.TestCase):
    """``cmd-drake run`` drives the scenarios (a short run each)."""

    def test_run_scenario_short(self):
        from cmd_drake.runner import run_scenario
        for name in ("body_velocity", "inertial_velocity", "position"):
            with self.subTest(scenario=name):
                r = run_scenario(load_scenario(DIAGRAMS / f"{name}.yaml"), duration=0.1)
                self.assertTrue(r.summary["upright"])
                self.assertEqual(r.summary["saturated_steps"], 0)
                self.assertIsNone(r.summary["torque_limit_Nm"])  # unsaturated: null in JSON
                self.assertGreater(r.summary["max_abs_tau_Nm"], 0.0)
                if name != "position":
                    self.assertIn("rms_velocity_error_rel", r.summary)

    # Their committed graphs (diagrams/*.svg) are checked in tests/test_graphs.py.


if __name__ == "__main__":
    unittest.main()
