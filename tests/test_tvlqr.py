"""TVLQR tracking (thesis 7.2): error model, linearisation, Riccati recursion,
the controller system, the scenarios and ``cmd-drake track``.

Measured with the author's weights (Q = blkdiag(I2, 0.01, I2, 0.01, 0_5),
R = 1000 I, 500 Hz, finite horizon) on the full plant (RK3 at 2 ms):

==============  ==========  =========  ============  ==========
run             rms error   max th_p   max |tau|     other
==============  ==========  =========  ============  ==========
gap_navigation  2.17 mm     0.163 rad  0.127 N m     clearance 44.2 mm
pirouette.yaml  3.48 mm     0.170 rad  0.106 N m     final 2.8 mm
gap1.trj        0.75 mm     0.071 rad  0.030 N m
circle.trj      4.75 mm     0.156 rad  0.066 N m     (largest of the 7 files)
==============  ==========  =========  ============  ==========

The bounds below are about twice these (RMS < 5 mm, the issue asks < 1 cm).
"""

import contextlib
import io
import json
import math
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.control.tvlqr import (
    design_tvlqr,
    error_dynamics,
    linearize_error_dynamics,
    riccati_recursion,
    tracking_error,
    zoh_discretize_batch,
)
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters
from cmd_drake.planning.trajectory import ReferenceTrajectory
from cmd_drake.systems.tvlqr import TvlqrController
from tests._shared import DATA, require

REPO = Path(__file__).resolve().parents[1]
DIAGRAMS = REPO / "diagrams"
TRJ_DIR = DATA / "trajectories"


def _rest_reference(T=1.0, n_w=4):
    t = np.linspace(0.0, T, 11)
    return ReferenceTrajectory(t, np.zeros((11, 8)), np.zeros((11, 4)), np.zeros((11, n_w)))


class ErrorModelTest(unittest.TestCase):

    def test_error_state_is_body_frame(self):
        x = np.array([1.0, 2.0, H, 0.1, 0.2, 0.3, 0.4, 0.5])
        x_r = x + np.array([1.0, 0.0, 0.05, 0.01, 0.02, 0.03, 0.04, 0.05])
        e = tracking_error(x, x_r, np.array([0.5, 0.0, 0.2]))
        # world error (1, 0) seen from a body turned by 90 deg is (0, -1)
        np.testing.assert_allclose(e[3:5], [0.0, -1.0], atol=1e-12)
        np.testing.assert_allclose(e[0:2], [0.0, -0.5], atol=1e-12)
        self.assertAlmostEqual(e[2], 0.2)
        np.testing.assert_allclose(e[5:], [0.05, 0.01, 0.02, 0.03, 0.04, 0.05], atol=1e-12)
        np.testing.assert_allclose(tracking_error(x, x, np.zeros(3)), 0.0)

    def test_error_dynamics_match_finite_differences_of_the_plant(self):
        """de/dt of (7.2.2) equals the time derivative of e(x(t), x_r(t), I(t))
        with x, x_r moving by the full dynamics (central differences)."""
        model = CmdModel(CmdParameters.prototype())
        rng = np.random.default_rng(3)
        x_r = np.array([0.3, -0.2, 0.7, 0.05, 0.4, -0.3, 1.2, 0.2])
        tau_r = 0.02 * rng.standard_normal(4)
        dv_r = model.forward_dynamics(x_r[:4], x_r[4:], tau_r) + 0.01
        x = x_r + 0.02 * rng.standard_normal(8)
        du = 0.01 * rng.standard_normal(4)
        integral = np.array([0.01, -0.02, 0.005])

        def flow(state, dv, h):               # one explicit step of the kinematics
            c, s = math.cos(state[2]), math.sin(state[2])
            v = state[4:]
            pd = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2], v[3]])
            return state + h * np.concatenate([pd, dv])

        e0 = tracking_error(x, x_r, integral)
        dv = model.forward_dynamics(x[:4], x[4:], tau_r + du)
        h = 1e-6
        es = []
        for sgn in (1, -1):
            xs, xrs = flow(x, dv, sgn * h), flow(x_r, dv_r, sgn * h)
            d = np.array([x_r[0] - x[0], x_r[1] - x[1], x_r[2] - x[2]])
            es.append(tracking_error(xs, xrs, integral + sgn * h * d))
        fd = (es[0] - es[1]) / (2 * h)
        rhs = np.array(error_dynamics(model, e0, du, x_r, dv_r, tau_r), dtype=float)
        np.testing.assert_allclose(rhs, fd, atol=1e-6)

    def test_linearisation_at_rest_matches_drakes_plant_linearisation(self):
        from pydrake.systems.primitives import Linearize

        from cmd_drake.systems.plant import CmdPlant
        params = CmdParameters.prototype()
        A, B, c = linearize_error_dynamics(CmdModel(params), np.zeros(8), np.zeros(4),
                                           np.zeros(4))
        plant = CmdPlant(params, wheel_angles=False)
        ctx = plant.CreateDefaultContext()
        plant.get_input_port(0).FixValue(ctx, np.zeros(params.n_w))
        lin = Linearize(plant, ctx)                  # Drake Linearize on CmdPlant
        Ap, Bp = lin.A(), lin.B()
        np.testing.assert_allclose(c, 0.0, atol=1e-15)
        # e = x_r - x: the velocity rows see -dx; B_e = -B
        np.testing.assert_allclose(A[7:, 6:], Ap[4:, 3:], atol=1e-12)
        np.testing.assert_allclose(B[7:], -Bp[4:], atol=1e-12)
        np.testing.assert_allclose(A[3:7, 7:11], np.eye(4), atol=1e-15)
        np.testing.assert_allclose(A[0:3, 3:6], np.eye(3), atol=1e-15)

    def test_moving_linearisation_has_the_rotation_terms(self):
        x_r = np.array([0, 0, 0.3, 0, 0.5, -0.2, 1.5, 0])
        A, _, _ = linearize_error_dynamics(CmdModel(), x_r, np.zeros(4), np.zeros(4))
        self.assertAlmostEqual(A[0, 1], 1.5)            # de1 = dphi e2 + e4
        self.assertAlmostEqual(A[1, 0], -1.5)
        self.assertAlmostEqual(A[3, 4], 1.5)            # de4 = dphi e5 - vyr e6 + e8
        self.assertAlmostEqual(A[3, 5], 0.2)
        self.assertAlmostEqual(A[4, 5], 0.5)            # de5 = -dphi e4 + vxr e6 + e9
        self.assertAlmostEqual(A[3, 7], 1.0)
        self.assertAlmostEqual(A[3, 9], 0.0)            # dphi e5 is second order at e = 0
        self.assertAlmostEqual(A[5, 9], 1.0)


class RiccatiTest(unittest.TestCase):

    def test_zoh_matches_scipy_expm(self):
        from scipy.linalg import expm
        rng = np.random.default_rng(1)
        A = 30 * rng.standard_normal((3, 5, 5))
        B = rng.standard_normal((3, 5, 2))
        Ad, Bd = zoh_discretize_batch(A, B, 0.002)
        for k in range(3):
            M = np.zeros((7, 7))
            M[:5, :5], M[:5, 5:] = A[k], B[k]
            E = expm(M * 0.002)
            np.testing.assert_allclose(Ad[k], E[:5, :5], atol=1e-13)
            np.testing.assert_allclose(Bd[k], E[:5, 5:], atol=1e-13)

    def test_recursion_matches_drakes_finite_horizon_lqr(self):
        """Drake's FiniteHorizonLinearQuadraticRegulator on a discrete-time
        TrajectoryLinearSystem gives the same gains (measured 5e-16)."""
        from pydrake.systems.controllers import (
            FiniteHorizonLinearQuadraticRegulator,
            FiniteHorizonLinearQuadraticRegulatorOptions,
        )
        from pydrake.systems.primitives import TrajectoryLinearSystem
        from pydrake.trajectories import PiecewisePolynomial
        rng = np.random.default_rng(0)
        n, m, N, dt = 4, 2, 25, 0.1
        Ad = np.array([np.eye(n) + 0.1 * rng.standard_normal((n, n)) for _ in range(N)])
        Bd = np.array([0.1 * rng.standard_normal((n, m)) for _ in range(N)])
        t = dt * np.arange(N + 1)
        A = PiecewisePolynomial.ZeroOrderHold(t, list(np.concatenate([Ad, Ad[-1:]])))
        B = PiecewisePolynomial.ZeroOrderHold(t, list(np.concatenate([Bd, Bd[-1:]])))
        system = TrajectoryLinearSystem(A, B, PiecewisePolynomial(np.zeros((1, n))),
                                        PiecewisePolynomial(np.zeros((1, m))), dt)
        context = system.CreateDefaultContext()
        system.get_input_port().FixValue(context, np.zeros(m))
        Q, R, Qf = np.diag([1.0, 2.0, 0.0, 3.0]), 0.5 * np.eye(m), 4 * np.eye(n)
        options = FiniteHorizonLinearQuadraticRegulatorOptions()
        options.Qf = Qf
        drake = FiniteHorizonLinearQuadraticRegulator(system, context, 0.0, N * dt, Q, R, options)
        K, S = riccati_recursion(Ad, Bd, Q, R, Qf)
        for k in (0, 7, N - 1):
            np.testing.assert_allclose(K[k], drake.K.value(k * dt), atol=1e-12)
            np.testing.assert_allclose(S[k], drake.S.value(k * dt), atol=1e-11)

    def test_design_at_rest_is_the_steady_lqr(self):
        """Holding the upright origin for 3 s: the gains equal the discrete
        algebraic Riccati gain at the end and converge to it at the start."""
        design = design_tvlqr(_rest_reference(3.0))
        np.testing.assert_allclose(design.K[-1], design.K_final, atol=1e-12)
        np.testing.assert_allclose(design.K[0], design.K_final, atol=1e-6)
        self.assertLess(design.final_closed_loop_max_real, 0.0)
        self.assertEqual(design.K.shape, (1501, 4, 11))
        self.assertEqual(design.gain_trajectory().rows(), 4)
        np.testing.assert_allclose(design.gain(100.0), design.K[-1])

    def test_three_methods_agree_at_rest(self):
        """Finite-horizon discrete (default), continuous Riccati ODE and the
        thesis' frozen algebraic Riccati give the same steady gain at rest, up to
        the O(dt) difference of a 500 Hz discrete design (measured 0.9 %)."""
        ref = _rest_reference(0.5)
        K = {m: design_tvlqr(ref, method=m, design_rate_hz=20.0).K for m in
             ("finite_horizon", "continuous", "frozen")}
        np.testing.assert_allclose(K["continuous"], K["frozen"], atol=1e-9)
        scale = np.max(np.abs(K["frozen"]))
        self.assertLess(np.max(np.abs(K["finite_horizon"] - K["frozen"])), 0.02 * scale)

    def test_bad_weights(self):
        ref = _rest_reference()
        with self.assertRaisesRegex(ParameterError, "11 entries"):
            design_tvlqr(ref, Q=np.ones(8))
        with self.assertRaisesRegex(ParameterError, "R: "):
            design_tvlqr(ref, R=-1.0)
        with self.assertRaisesRegex(ParameterError, "method"):
            design_tvlqr(ref, method="magic")
        with self.assertRaisesRegex(ParameterError, "n_w = 3"):
            design_tvlqr(ref, CmdParameters.prototype(
                alpha=[math.pi / 4, -math.pi / 4, math.pi / 4], l=[-0.1, 0.0, 0.1]))


class ControllerSystemTest(unittest.TestCase):

    def test_ports_saturation_and_no_feedthrough(self):
        design = design_tvlqr(_rest_reference(0.2))
        c = TvlqrController(design, torque_limit=0.05)
        self.assertEqual([c.get_input_port(i).get_name() for i in range(3)],
                         ["state", "reference", "feedforward"])
        self.assertEqual(c.get_output_port(0).get_name(), "wheel_torques")
        self.assertFalse(c.HasAnyDirectFeedthrough())
        self.assertAlmostEqual(c.period, 0.002)
        tau, e = c.control(0.0, np.array([0, 1.0, 0, 0.3, 0, 0, 0, 0]), np.zeros(8),
                           np.zeros(4), np.zeros(3))
        self.assertEqual(float(np.max(np.abs(tau))), 0.05)
        ctx = c.CreateDefaultContext()
        c.get_input_port(0).FixValue(ctx, np.array([0, 0, 0, 0.01, 0, 0, 0, 0]))
        c.get_input_port(1).FixValue(ctx, np.zeros(8))
        update = c.EvalUniquePeriodicDiscreteUpdate(ctx)   # feedforward unconnected: zero
        tau = update.get_vector(0).get_value()
        np.testing.assert_allclose(update.get_vector(1).get_value(), [0, 0, 0])
        np.testing.assert_allclose(tau, design.K[0] @ tracking_error(
            np.array([0, 0, 0, 0.01, 0, 0, 0, 0]), np.zeros(8), np.zeros(3)))


class ClosedLoopTest(unittest.TestCase):
    """The scenarios on the full plant through the runner (no output files)."""

    def _run(self, name, **changes):
        from cmd_drake.runner import run_scenario
        from cmd_drake.scenario import load_scenario
        scenario = load_scenario(DIAGRAMS / f"{name}.yaml")
        if changes:
            scenario = scenario.replace(**changes)
        return run_scenario(scenario).summary

    def test_gap_navigation_on_the_estimate(self):
        """The README's main job: closed on the EKF's estimate (issue 3: RMS
        position error below 1 cm, no overlap with the walls)."""
        s = self._run("gap_navigation")
        self.assertEqual(s["estimator"], "ekf")
        self.assertTrue(s["upright"])
        self.assertLess(s["rms_position_error_m"], 0.01)           # measured 5.8 mm
        self.assertGreater(s["min_clearance_m"], 0.02)             # measured 41.5 mm
        self.assertTrue(s["collision_free"])
        self.assertLess(s["rms_theta_p_estimate_error_rad"], 0.005)  # measured 8.6e-4 rad

    def test_gap_navigation(self):
        s = self._run("gap_navigation", estimator=None)
        self.assertTrue(s["upright"])
        self.assertLess(s["rms_position_error_m"], 0.005)          # measured 1.5 mm
        self.assertLess(s["max_abs_theta_p_rad"], 0.2)             # measured 0.163
        self.assertGreater(s["min_clearance_m"], 0.02)             # measured 44.9 mm
        self.assertTrue(s["collision_free"])
        self.assertLess(s["max_abs_tau_Nm"], CmdParameters.prototype().motor
                        .controller_torque_limit)                  # measured 0.127 N m
        self.assertEqual(s["saturated_steps"], 0)
        self.assertAlmostEqual(s["footprint_m"]["width"], 0.3337, places=4)
        self.assertEqual(len(s["waypoints"]), 4)

    def test_pirouette_reaches_its_goal(self):
        s = self._run("pirouette")
        x = s["final_state"]
        self.assertLess(math.hypot(x[0], x[1] - 2.0), 0.02)        # measured 2.8 mm
        self.assertLess(abs(x[2] - 4 * math.pi), 0.02)             # measured 4.7e-3 rad
        self.assertLess(s["rms_position_error_m"], 0.01)           # measured 3.5 mm

    def test_tvlqr_needs_a_trajectory_reference(self):
        from cmd_drake.diagram import build as build_diagram
        from cmd_drake.scenario import load_scenario
        text = ("name: t\nduration: 1\ncontroller: {type: tvlqr}\n"
                "reference: {type: setpoint, target: [0, 1, 0]}\n")
        with self.assertRaisesRegex(ScenarioError, "tvlqr needs a reference of type waypoints"):
            build_diagram(load_scenario(text=text))
        with self.assertRaisesRegex(ScenarioError, r"controller\.Q: needs 11"):
            load_scenario(text="name: t\nduration: 1\ncontroller: {type: tvlqr, Q: [1, 1]}\n")
        with self.assertRaisesRegex(ScenarioError, r"reference\.waypoints\[1\]\.t"):
            load_scenario(text="name: t\nduration: 1\ncontroller: {type: tvlqr}\n"
                               "reference: {type: waypoints, waypoints: "
                               "[{t: 1, x: 0, y: 0, phi: 0}, {t: 1, x: 1, y: 0, phi: 0}]}\n")


class TrackTrjTest(unittest.TestCase):

    def test_every_author_trajectory_is_tracked(self):
        require(TRJ_DIR)
        from cmd_drake.config.trajectories import TrajectoryFileReference
        from cmd_drake.config.tvlqr import TvlqrControllerConfig
        from cmd_drake.runner import run_scenario
        from cmd_drake.scenario import Scenario
        rms = {}
        for f in sorted(TRJ_DIR.glob("*.trj")):
            with self.subTest(file=f.name):
                ref = TrajectoryFileReference(file=str(f))
                traj = ref.trajectory()
                s = run_scenario(Scenario(
                    name=f.stem, duration=traj.duration + 0.5, controller=TvlqrControllerConfig(),
                    reference=ref, initial_state=list(traj.initial_state))).summary
                self.assertTrue(s["upright"])
                rms[f.stem] = s["rms_position_error_m"]
                self.assertLess(s["rms_position_error_m"], 0.01)   # measured <= 4.8 mm
                self.assertLess(s["max_abs_theta_p_rad"],
                                1.2 * s["reference_max_abs_theta_p_rad"] + 0.01)
        self.assertEqual(len(rms), 7)

    def test_cli_track_writes_the_run_outputs(self):
        require(TRJ_DIR)
        from cmd_drake.cli import main
        with tempfile.TemporaryDirectory() as d:
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["track", str(TRJ_DIR / "sideways.trj"), "--out", d,
                             "--duration", "1.0"])
            self.assertEqual(code, 0, err.getvalue())
            s = json.loads((Path(d) / "summary.json").read_text())
            for name in ("log.npz", "log.csv", "states.png", "torques.png", "path.png",
                         "tracking.png", "replay.html", "summary.json"):
                self.assertTrue((Path(d) / name).is_file(), name)
            self.assertEqual(s["controller"], "tvlqr")
            self.assertEqual(s["reference"], "trajectory")
            self.assertAlmostEqual(s["duration_s"], 1.0)
            self.assertLess(s["rms_position_error_m"], 0.01)
            self.assertIn("rms position error", out.getvalue())

    def test_cli_track_bad_file_is_one_line(self):
        from cmd_drake.cli import main
        with tempfile.TemporaryDirectory() as d:
            bad = Path(d) / "bad.trj"
            bad.write_text("0,0,0\n")
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = main(["track", str(bad), "--out", str(Path(d) / "o")])
            self.assertEqual(code, 2)
            self.assertEqual(len(err.getvalue().strip().splitlines()), 1)
            self.assertIn("line 1: 3 columns", err.getvalue())
            self.assertFalse((Path(d) / "o").exists())


H = math.pi / 2

if __name__ == "__main__":
    unittest.main()
