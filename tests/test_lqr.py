"""The discrete LQR balance controller: design, control law, closed-loop runs."""

import math
import unittest
from pathlib import Path

import numpy as np

from cmd_drake import CmdParameters
from cmd_drake.config.references import SetpointReference
from cmd_drake.control.lqr import design_lqr, linearize_upright
from cmd_drake.errors import ParameterError
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.lqr import LqrBalanceController, make_lqr_controller

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
ALT = [math.pi / 4, -math.pi / 4]


def params_n(n_w):
    """Alternating +-45 deg rollers, evenly spaced wheels over 0.21-0.24 m."""
    span = {3: 0.105, 4: 0.105, 5: 0.12}[n_w]
    return CmdParameters.prototype(alpha=[ALT[i % 2] for i in range(n_w)],
                                   l=list(np.linspace(-span, span, n_w)))


class DesignTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.params = CmdParameters.prototype()
        cls.design = design_lqr(cls.params)

    def test_gain_shape_and_stability(self):
        d = self.design
        self.assertEqual(d.K.shape, (4, 8))
        self.assertEqual(d.dt, 0.002)
        self.assertTrue(d.stable)
        self.assertLess(np.max(np.abs(d.closed_loop_eigenvalues)), 1.0)
        # The cost-to-go is symmetric positive definite.
        np.testing.assert_allclose(d.S, d.S.T, atol=1e-9 * np.abs(d.S).max())
        self.assertGreater(np.min(np.linalg.eigvalsh(d.S)), 0.0)

    def test_upright_is_unstable_open_loop(self):
        # One eigenvalue with Re > 0 (about +7.8 1/s): the reason for the controller.
        ev = np.linalg.eigvals(self.design.A)
        self.assertEqual(int(np.sum(ev.real > 1e-6)), 1)

    def test_zoh_matches_scipy_cont2discrete(self):
        from scipy.signal import cont2discrete
        A, B = self.design.A, self.design.B
        Ad, Bd, *_ = cont2discrete((A, B, np.eye(8), np.zeros((8, 4))), 0.002, method="zoh")
        np.testing.assert_allclose(self.design.Ad, Ad, rtol=0, atol=1e-12)
        np.testing.assert_allclose(self.design.Bd, Bd, rtol=0, atol=1e-12)

    def test_discrete_gain_tends_to_continuous_gain(self):
        # Cross-validation of the two Riccati solutions: K_d(dt) -> K_c as dt -> 0.
        Kc = design_lqr(self.params, dt=0.0).K
        err_2ms = np.abs(self.design.K - Kc).max() / np.abs(Kc).max()
        err_fine = np.abs(design_lqr(self.params, dt=1e-5).K - Kc).max() / np.abs(Kc).max()
        self.assertLess(err_fine, 1e-3)
        self.assertLess(err_fine, err_2ms)

    def test_weights_are_checked(self):
        with self.assertRaisesRegex(ParameterError, r"^Q: .*8 entries"):
            design_lqr(self.params, Q=[1, 2, 3])
        with self.assertRaisesRegex(ParameterError, r"^R: .*positive definite"):
            design_lqr(self.params, R=-1.0)
        with self.assertRaisesRegex(ParameterError, r"^dt: "):
            design_lqr(self.params, dt=-0.1)

    def test_linearisation_is_drakes_linearize_of_the_plant(self):
        from pydrake.systems.primitives import Linearize

        from cmd_drake.systems.plant import CmdPlant
        for n in (3, 4, 5):
            with self.subTest(n_w=n):
                params = params_n(n)
                plant = CmdPlant(params, wheel_angles=False)
                ctx = plant.CreateDefaultContext()
                plant.get_input_port(0).FixValue(ctx, np.zeros(n))
                lin = Linearize(plant, ctx)
                A, B = linearize_upright(params)
                np.testing.assert_allclose(A, lin.A(), rtol=1e-12, atol=1e-12)
                np.testing.assert_allclose(B, lin.B(), rtol=1e-12, atol=1e-12)

    def test_linearisation_of_n3_and_n5(self):
        for n in (3, 5):
            with self.subTest(n_w=n):
                A, B = linearize_upright(params_n(n))
                self.assertEqual(B.shape, (8, n))
                d = design_lqr(params_n(n))
                self.assertEqual(d.K.shape, (n, 8))
                self.assertTrue(d.stable)


class ControlLawTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.controller, cls.design = make_lqr_controller(CmdParameters.prototype())

    def test_ports_and_no_direct_feedthrough(self):
        c = self.controller
        self.assertEqual(c.GetInputPort("state").size(), 8)
        self.assertEqual(c.GetInputPort("reference").size(), 8)
        self.assertEqual(c.GetOutputPort("wheel_torques").size(), 4)
        self.assertFalse(c.HasAnyDirectFeedthrough())
        self.assertEqual(c.period, 0.002)

    def test_an_unconnected_state_is_a_clear_error_and_the_reference_optional(self):
        from pydrake.systems.analysis import Simulator
        c, _ = make_lqr_controller(CmdParameters.prototype())
        c.set_name("lqr")
        with self.assertRaisesRegex(RuntimeError, "lqr: the input port 'state' is not connected"):
            Simulator(c).AdvanceTo(0.01)
        c, _ = make_lqr_controller(CmdParameters.prototype())
        sim = Simulator(c)
        x = np.array([0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0])
        c.GetInputPort("state").FixValue(sim.get_mutable_context(), x)
        sim.AdvanceTo(0.01)       # no reference: the upright origin
        np.testing.assert_array_equal(c.GetOutputPort("wheel_torques").Eval(sim.get_context()),
                                      c.control(x))

    def test_unconnected_reference_is_the_origin(self):
        c = self.controller
        ctx = c.CreateDefaultContext()
        x = np.array([0.1, -0.2, 0.3, 0.02, 0.1, 0.0, -0.1, 0.05])
        c.GetInputPort("state").FixValue(ctx, x)
        from pydrake.systems.analysis import Simulator
        simulator = Simulator(c, ctx)
        simulator.AdvanceTo(0.001)  # the periodic update at t = 0 has run
        tau = c.GetOutputPort("wheel_torques").Eval(ctx)
        np.testing.assert_allclose(tau, c.control(x, np.zeros(8)), rtol=0, atol=1e-15)
        np.testing.assert_allclose(tau, -self.design.K @ c.error(x), rtol=1e-12, atol=1e-15)
        self.assertTrue(np.all(np.abs(tau) < c.torque_limit))  # not saturated here

    def test_yaw_invariance_of_the_law(self):
        # Rotating robot and reference about the origin by the same yaw leaves the
        # body-frame error, and so the torques, unchanged.
        c = self.controller
        rng = np.random.default_rng(3)
        for _ in range(5):
            x = np.concatenate([rng.normal(0, 0.5, 3), rng.normal(0, 0.02, 1),
                                rng.normal(0, 0.1, 4)])
            r = np.zeros(8)
            r[:3] = rng.normal(0, 1.0, 3)
            r[4:6] = rng.normal(0, 0.1, 2)
            psi = rng.uniform(-math.pi, math.pi)
            Rz = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
            x2, r2 = x.copy(), r.copy()
            x2[:2], r2[:2] = Rz @ x[:2], Rz @ r[:2]
            x2[2] += psi + 2 * math.pi  # the yaw error is wrapped
            r2[2] += psi
            np.testing.assert_allclose(c.error(x2, r2), c.error(x, r), rtol=0, atol=1e-12)

    def test_far_reference_in_the_body_frame(self):
        # Facing +y (phi = pi/2), a target 1 m ahead in the world's +y is 1 m along
        # the body's +x.
        e = self.controller.error([0, 0, math.pi / 2, 0, 0, 0, 0, 0], [0, 1, math.pi / 2, 0, 0, 0, 0, 0])
        np.testing.assert_allclose(e, [-1, 0, 0, 0, 0, 0, 0, 0], atol=1e-15)

    def test_saturation(self):
        c = self.controller
        tau = c.control([0, 0, 0, 0.3, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0, 0, 0])
        unsat = -self.design.K @ c.error([0, 0, 0, 0.3, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0, 0, 0])
        self.assertTrue(np.all(np.abs(unsat) > 0.1))
        np.testing.assert_array_equal(np.abs(tau), 0.1)
        np.testing.assert_array_equal(np.sign(tau), np.sign(unsat))

    def test_bad_arguments(self):
        with self.assertRaisesRegex(ParameterError, r"^K: "):
            LqrBalanceController(np.zeros((4, 7)))
        with self.assertRaisesRegex(ParameterError, r"^torque_limit: "):
            LqrBalanceController(np.zeros((4, 8)), torque_limit=0.0)
        with self.assertRaisesRegex(ParameterError, r"^rate_hz: "):
            make_lqr_controller(rate_hz=-1.0)


class ClosedLoopTest(unittest.TestCase):
    """Runs of the balance scenario (10 s simulated each, well under 1 s wall)."""

    @classmethod
    def setUpClass(cls):
        from cmd_drake.runner import run_scenario
        cls.run_scenario = staticmethod(run_scenario)
        cls.scenario = load_scenario(DIAGRAMS / "balance.yaml")
        # State logged at the control rate, so every control instant has a sample.
        cls.result = run_scenario(cls.scenario.replace(log_rate_hz=500.0))

    def test_balance_returns_upright_and_reaches_y_1m(self):
        r, s = self.result, self.result.summary
        self.assertEqual(self.scenario.initial_state[3], 0.3)
        self.assertTrue(s["upright"])
        self.assertEqual(s["duration_s"], 10.0)
        x_end = r.states[-1]
        self.assertLess(abs(x_end[1] - 1.0), 0.02)
        self.assertLess(abs(x_end[0]), 0.02)
        self.assertLess(abs(x_end[3]), 0.01)
        self.assertLess(np.max(np.abs(r.states[-1, 4:])), 0.01)
        self.assertLess(s["final_position_error_m"], 0.02)

    def test_torques_never_above_the_limit(self):
        r = self.result
        self.assertEqual(r.torques.shape, (5000, 4))  # one row per control step
        np.testing.assert_allclose(np.diff(r.torque_times), 0.002, atol=1e-12)
        self.assertLessEqual(np.max(np.abs(r.torques)), 0.1)
        self.assertLessEqual(r.summary["max_abs_tau_Nm"], 0.1)

    def test_logged_torques_are_the_law_at_each_control_step(self):
        # torques[k] was computed from x(t_k) and held on [t_k, t_k+1) (ZOH).
        r = self.result
        controller, _ = self.scenario.controller.make_controller(self.scenario.plant)
        ref = self.scenario.reference.state()
        k_of_t = np.rint(r.times / 0.002).astype(int)
        np.testing.assert_allclose(r.times, k_of_t * 0.002, atol=1e-9)
        for i in range(0, len(r.times) - 1, 37):
            expected = controller.control(r.states[i], ref)
            np.testing.assert_allclose(r.torques[k_of_t[i]], expected, rtol=0, atol=1e-12)

    def test_n3_and_n5_balance(self):
        for n in (3, 5):
            with self.subTest(n_w=n):
                s = load_scenario(DIAGRAMS / f"balance_n{n}.yaml")
                self.assertEqual(s.plant.n_w, n)
                r = self.run_scenario(s)
                self.assertTrue(r.summary["upright"])
                self.assertEqual(r.torques.shape[1], n)
                self.assertLess(abs(r.states[-1, 1] - 1.0), 0.02)
                self.assertLessEqual(np.max(np.abs(r.torques)), 0.1)

    def test_aggressive_lqr_saturates_and_falls(self):
        # Q position 10, R = 0.01 I: the first unsaturated command is ~12 N m per
        # wheel; clipped to 0.1 N m it saturates on (nearly) every step and the
        # robot falls within half a second.
        s = load_scenario(DIAGRAMS / "balance_aggressive.yaml")
        self.assertEqual(s.controller.Q[:3], [10.0, 10.0, 10.0])
        self.assertEqual(s.controller.R, 0.01)
        r = self.run_scenario(s)
        summary = r.summary
        self.assertFalse(summary["upright"])
        self.assertIsNotNone(summary["fell_at_s"])
        self.assertLess(summary["fell_at_s"], 1.0)
        self.assertGreater(summary["max_abs_theta_p_rad"], s.upright_limit_rad)
        self.assertGreater(summary["saturated_steps"], 0.9 * summary["control_steps"])
        self.assertLessEqual(np.max(np.abs(r.torques)), 0.1)
        # The same gain recovers from the lean when there is no step: the 1 m
        # step is what it cannot do within the limit.
        r0 = self.run_scenario(s.replace(reference=SetpointReference(target=[0, 0, 0]),
                                         duration=3.0))
        self.assertTrue(r0.summary["upright"])
        self.assertLess(abs(r0.states[-1, 3]), 0.01)

    def test_turn_with_body_frame_error(self):
        # A step to (0.5, 0.5) m while turning by pi/2: the gain designed at phi = 0
        # still converges because the position error is taken in the body frame.
        s = load_scenario(DIAGRAMS / "turn.yaml")
        r = self.run_scenario(s)
        self.assertTrue(r.summary["upright"])
        np.testing.assert_allclose(r.states[-1, :3], [0.5, 0.5, math.pi / 2], atol=0.02)
        self.assertLessEqual(np.max(np.abs(r.torques)), 0.1)

    def test_gentle_lqr_uses_far_less_saturation(self):
        s = self.result.summary
        self.assertLess(s["saturated_steps"], 0.02 * s["control_steps"])


if __name__ == "__main__":
    unittest.main()
