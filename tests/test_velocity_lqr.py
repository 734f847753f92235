"""The velocity-reference LQR: a new controller added as one LeafSystem
(`systems/velocity_lqr.py`), its pure-math design (`control/velocity_lqr.py`)
and one registered config (`config/velocity_lqr.py`)."""

import unittest
from pathlib import Path

import numpy as np

from cmd_drake import CmdParameters
from cmd_drake.analysis.linearization import linearize
from cmd_drake.config import CONTROLLERS
from cmd_drake.config.velocity_lqr import VelocityLqrControllerConfig
from cmd_drake.control.velocity_lqr import VELOCITY_STATES, design_velocity_lqr
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"


class DesignTest(unittest.TestCase):

    def setUp(self):
        lin = linearize(CmdParameters.prototype())
        self.A, self.B = lin.A, lin.B

    def test_steady_state_holds_the_velocity_in_the_linear_model(self):
        d = design_velocity_lqr(self.A, self.B)
        idx = list(VELOCITY_STATES)
        Az, Bz = self.A[np.ix_(idx, idx)], self.B[idx]
        for v_r in ([0.3, 0.5, 0.5], [1.0, 0.0, 0.0], [0.0, -0.4, 2.0]):
            z, u = d.steady_state(v_r)
            np.testing.assert_allclose(Az @ z + Bz @ u, 0.0, atol=1e-10)
            np.testing.assert_allclose(z[1:4], v_r)
            self.assertEqual(z[4], 0.0)

    def test_closed_loop_is_stable_with_and_without_integral(self):
        for qi in (0.0, 1.0, 10.0):
            d = design_velocity_lqr(self.A, self.B, Q_integral=qi)
            self.assertLess(np.max(np.abs(d.closed_loop_eigenvalues)), 1.0)
            self.assertEqual(d.K_q.shape, (4, 3))
            self.assertEqual(np.any(d.K_q != 0), qi > 0)

    def test_bad_weights(self):
        with self.assertRaisesRegex(ParameterError, r"^Q: needs 5"):
            design_velocity_lqr(self.A, self.B, Q=[1, 1])
        with self.assertRaisesRegex(ParameterError, r"^R: must be positive"):
            design_velocity_lqr(self.A, self.B, R=0.0)


class ScenarioTest(unittest.TestCase):

    def test_registered(self):
        self.assertIs(CONTROLLERS["velocity_lqr"], VelocityLqrControllerConfig)

    def test_drives_at_the_commanded_velocity(self):
        s = run_scenario(load_scenario(DIAGRAMS / "velocity_lqr.yaml")).summary
        self.assertTrue(s["upright"])
        self.assertLessEqual(s["max_abs_tau_Nm"], 0.1)
        np.testing.assert_allclose(s["final_state"][4:7], [0.3, 0.5, 0.5], atol=1e-3)
        self.assertLess(s["final_velocity_error_mps"], 1e-3)       # measured 1.8e-4
        self.assertLess(s["final_yaw_rate_error_radps"], 1e-3)
        self.assertIsNone(s["final_position_error_m"])              # a velocity reference

    def test_integral_action_removes_the_turning_error(self):
        """Without the integral the linear steady state misses the Coriolis coupling of
        (vx, vy) with dphi: measured 0.079 m/s off (1.8e-4 with it)."""
        s = run_scenario(load_scenario(DIAGRAMS / "velocity_lqr.yaml",
                                       overrides=["controller.Q_integral=0"])).summary
        self.assertTrue(s["upright"])
        self.assertGreater(s["final_velocity_error_mps"], 0.02)

    def test_three_wheels(self):
        s = run_scenario(load_scenario(DIAGRAMS / "velocity_lqr.yaml", overrides=[
            "plant.alpha=[0.7853981633974483, -0.7853981633974483, 0.7853981633974483]",
            "plant.l=[-0.105, 0.0, 0.105]", "duration=6"])).summary
        self.assertTrue(s["upright"])
        self.assertLess(s["final_velocity_error_mps"], 1e-2)

    def test_needs_a_body_velocity_reference(self):
        text = "name: v\nduration: 1\ncontroller: {type: velocity_lqr}\n"
        for ref, got in (("", "none"), ("reference: {type: setpoint}\n", "setpoint"),
                         ("reference: {type: velocity, frame: inertial}\n", "velocity")):
            with self.subTest(reference=ref):
                with self.assertRaisesRegex(ScenarioError, rf"reference: the velocity_lqr "
                                                           rf"controller needs .* got {got}"):
                    load_scenario(text=text + ref)
        with self.assertRaisesRegex(ScenarioError, r"controller.Q: needs 5 numbers"):
            load_scenario(text="name: v\nduration: 1\ncontroller: {type: velocity_lqr, "
                               "Q: [1, 1]}\nreference: {type: velocity}\n")


if __name__ == "__main__":
    unittest.main()
