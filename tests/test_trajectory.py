"""Planned references (cmd_drake.planning.trajectory): waypoints -> flat outputs ->
states and torques, the .trj format, the footprint and the gap clearance."""

import math
import os
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.errors import DomainError, ScenarioError
from cmd_drake.model.geometry import footprint_polygon, footprint_size
from cmd_drake.params import CmdParameters
from cmd_drake.planning.trajectory import (
    ReferenceTrajectory,
    Waypoint,
    clearance,
    load_trj,
    plan_flat_outputs,
    plan_waypoints,
    polygon_distance,
    rectangle_polygon,
)
from tests._shared import DATA, REPO, require

H = math.pi / 2
GAP_WAYPOINTS = [Waypoint(0, 0, 0, 0, at_rest=True), Waypoint(1, 0, 2 / 3, H, yaw_at_rest=True),
                 Waypoint(2, 0, 4 / 3, H, yaw_at_rest=True), Waypoint(3, 0, 2, 0, at_rest=True)]
TRJ_DIR = DATA / "trajectories"


class PlanningTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.S, cls.info = plan_waypoints(GAP_WAYPOINTS, timing="optimize")
        cls.ref = ReferenceTrajectory.from_flat(cls.S, waypoints=cls.info["waypoints"], name="gap")

    def test_flat_outputs_pass_the_waypoints_and_hold_the_yaw(self):
        S, sol = plan_flat_outputs(GAP_WAYPOINTS)
        for w in GAP_WAYPOINTS:
            np.testing.assert_allclose(S.value(w.t)[:, 0], w.pose, atol=1e-9)
        dS = S.derivative(1)
        for w in GAP_WAYPOINTS[1:3]:                     # yaw_rest: dphi = 0 there
            self.assertLess(abs(dS.value(w.t)[2, 0]), 1e-9)
        self.assertGreater(np.linalg.norm(dS.value(1.0)[:2, 0]), 0.1)  # x, y keep moving
        t = np.linspace(1.0, 2.0, 51)                    # phi held at 90 deg in between
        np.testing.assert_allclose(S.vector_values(t)[2], H, atol=1e-9)

    def test_optimised_timing_keeps_the_total_and_lowers_the_cost(self):
        T = self.info["durations"]
        self.assertAlmostEqual(float(np.sum(T)), 3.0, places=9)
        # J of the timing problem (7.3.16 at fixed total): thesis Fig 7.7 style
        # (measured 19793 -> 7197 here).
        self.assertLess(self.info["timing_cost"], 0.5 * self.info["initial_cost"])
        self.assertAlmostEqual(T[0], T[2], places=4)     # the problem is symmetric
        self.assertEqual([w.t for w in self.info["waypoints"]][0], 0.0)

    def test_reference_is_nearly_feasible(self):
        ref = self.ref
        self.assertEqual(ref.states.shape, (3001, 8))
        self.assertEqual(ref.tau.shape, (3001, 4))
        np.testing.assert_allclose(ref.initial_state, 0.0, atol=1e-12)
        np.testing.assert_allclose(ref.final_state[:3], [0, 2, 0], atol=1e-9)
        # Body velocities integrate to the positions (trapezoid at 1 kHz).
        self.assertLess(ref.kinematic_mismatch(), 1e-5)
        # The flat model's simplification leaves a small unactuated residual:
        # measured 3.7e-3 N m on this plan (m_p g h_p = 2.2 N m for scale).
        self.assertLess(np.max(np.abs(ref.unactuated_residual())), 1e-2)
        # Peak lean and torque of the plan (measured 0.162 rad, 0.127 N m).
        self.assertLess(np.max(np.abs(ref.states[:, 3])), 0.2)
        self.assertLess(np.max(np.abs(ref.tau)), 0.1845)

    def test_sample_and_piecewise_polynomials_agree_and_clamp(self):
        t = np.array([-1.0, 0.3337, 1.5, 2.9995, 10.0])
        x, dv, tau = self.ref.sample(t)
        for k, tk in enumerate(t):
            np.testing.assert_allclose(self.ref.state_trajectory.value(tk)[:, 0], x[k],
                                       atol=1e-12)
            np.testing.assert_allclose(self.ref.tau_trajectory.value(tk)[:, 0], tau[k],
                                       atol=1e-12)
        np.testing.assert_allclose(x[-1], self.ref.final_state)
        np.testing.assert_allclose(x[0], self.ref.initial_state)

    def test_settle_appends_rest(self):
        ref = ReferenceTrajectory.from_flat(self.S, rate_hz=200.0, settle_s=0.5)
        self.assertAlmostEqual(ref.end_time, 3.5)
        np.testing.assert_allclose(ref.states[-1], ref.states[-101])

    def test_bad_waypoints_are_one_line_errors(self):
        with self.assertRaisesRegex(ScenarioError, "at least 2"):
            plan_waypoints([Waypoint(0, 0, 0, 0, True)])
        with self.assertRaisesRegex(ScenarioError, r"waypoints\[1\]\.t: must be greater"):
            plan_waypoints([Waypoint(0, 0, 0, 0, True), Waypoint(0, 1, 0, 0, True)])
        with self.assertRaisesRegex(ScenarioError, r"waypoints\[1\]\.y: must be a finite"):
            plan_waypoints([Waypoint(0, 0, 0, 0, True), Waypoint(1, 0, float("nan"), 0, True)])
        with self.assertRaisesRegex(ScenarioError, "timing"):
            plan_waypoints(GAP_WAYPOINTS, timing="fast")

    def test_trajectory_near_the_yaw_singularity_is_refused(self):
        # 20 turns in 4 s: the nonic's peak yaw rate is 77 rad/s > 23.5 rad/s.
        wps = [Waypoint(0, 0, 0, 0, True), Waypoint(4, 0, 0, 40 * math.pi, True)]
        with self.assertRaisesRegex(DomainError, "singular yaw rate"):
            ReferenceTrajectory.from_waypoints(wps)


class TrjFormatTest(unittest.TestCase):

    def test_every_author_file_loads_and_is_consistent(self):
        require(TRJ_DIR)
        files = sorted(TRJ_DIR.glob("*.trj"))
        self.assertEqual(len(files), 7)
        for f in files:
            with self.subTest(file=f.name):
                ref = load_trj(f, n_w=4)
                self.assertEqual(ref.states.shape[1], 8)
                self.assertEqual(ref.n_w, 4)
                self.assertAlmostEqual(ref.times[1], 1e-3)
                # data README: "the body-frame velocities integrate to the
                # positions within 0.3 mm".
                self.assertLess(ref.kinematic_mismatch(), 3e-4)
                np.testing.assert_allclose(ref.initial_state, 0.0, atol=1e-9)
                # the author's planner and our model agree on feasibility:
                # measured max unactuated residual <= 6e-3 N m.
                self.assertLess(np.max(np.abs(ref.unactuated_residual())), 1e-2)

    def test_round_trip(self):
        S, _ = plan_flat_outputs(GAP_WAYPOINTS)
        ref = ReferenceTrajectory.from_flat(S)
        with tempfile.TemporaryDirectory() as d:
            back = load_trj(ref.to_trj(Path(d) / "gap.trj"))
        self.assertEqual(back.name, "gap")
        np.testing.assert_allclose(back.times, ref.times, atol=1e-12)
        np.testing.assert_allclose(back.states, ref.states, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(back.tau, ref.tau, rtol=1e-9, atol=1e-12)
        # dv from the velocities' finite differences: second order at 1 kHz
        # (measured 1.3e-3 m/s^2 at the jerkiest sample).
        self.assertLess(np.max(np.abs(back.dv - ref.dv)), 5e-3)

    def test_malformed_files(self):
        cases = {
            "short_rows.trj": ("1,2,3\n", r"line 1: 3 columns"),
            "ragged.trj": ("0," * 11 + "0\n" + "0," * 10 + "0\n", r"line 2: 11 columns, expected 12"),
            "text.trj": ("0," * 11 + "0\n" + "0," * 5 + "abc," + "0," * 5 + "0\n",
                         r"line 2: not a number: 'abc'"),
            "nan.trj": ("0," * 11 + "0\n" + "nan," + "0," * 10 + "0\n", r"line 2: contains NaN"),
            "one_row.trj": ("0," * 11 + "0\n", r"at least 2 rows"),
            "wheels.trj": (("0," * 9 + "0\n") * 2, r"3 wheel torques"),
        }
        with tempfile.TemporaryDirectory() as d:
            for name, (text, pattern) in cases.items():
                with self.subTest(case=name):
                    p = Path(d) / name
                    p.write_text(text)
                    with self.assertRaisesRegex(ScenarioError, pattern) as cm:
                        load_trj(p)
                    self.assertNotIn("\n", str(cm.exception))
                    self.assertIn(name, str(cm.exception))
            p = Path(d) / "five.trj"
            p.write_text(("0," * 12 + "0\n") * 3)
            with self.assertRaisesRegex(ScenarioError, "expected 12 for n_w = 4"):
                load_trj(p, n_w=4)
        with self.assertRaisesRegex(ScenarioError, "no such file"):
            load_trj("/nonexistent/x.trj")


class FootprintTest(unittest.TestCase):

    def test_footprint_is_the_inertia_cuboid(self):
        w, d, h = footprint_size(CmdParameters.prototype())
        P = CmdParameters.prototype()
        # (4.4.8): I_py = m (w^2 + h^2)/12, I_pz = m (w^2 + d^2)/12, I_px = m (d^2 + h^2)/12
        self.assertAlmostEqual(P.m_p * (w * w + h * h) / 12, P.I_pby, places=12)
        self.assertAlmostEqual(P.m_p * (w * w + d * d) / 12, P.I_pbz, places=12)
        self.assertAlmostEqual(w, 0.3337, places=4)
        self.assertAlmostEqual(d, 0.1087, places=4)

    def test_inertia_cuboid_is_the_drawn_cuboid(self):
        from cmd_drake.model.geometry import body_dimensions, inertia_cuboid
        for p in (CmdParameters.prototype(), CmdParameters.prototype(I_pbz=0.09)):
            with self.subTest(I_pbz=p.I_pbz):
                self.assertEqual(inertia_cuboid(p), body_dimensions(p)["cuboid"])
        self.assertIsNone(inertia_cuboid(CmdParameters.prototype(I_pbz=0.09))[2])

    def test_polygon_distance(self):
        sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
        self.assertAlmostEqual(polygon_distance(sq, sq + [2, 0]), 1.0)
        self.assertAlmostEqual(polygon_distance(sq, sq + [2, 2]), math.sqrt(2))
        self.assertAlmostEqual(polygon_distance(sq, sq + [0.75, 0.1]), -0.25)
        diamond = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], dtype=float) * 0.5 + [2.0, 0.5]
        self.assertAlmostEqual(polygon_distance(sq, diamond), 0.5)

    def test_clearance_is_polygon_distance_at_every_state(self):
        # the array computation against the one-polygon definition, on random
        # poses (apart, touching the walls and overlapping them)
        rng = np.random.default_rng(3)
        size = footprint_size()
        walls = [((-0.35, 1.0), (0.5, 0.1)), ((0.35, 1.0), (0.5, 0.1)), ((0.0, 2.0), (0.05, 0.05))]
        X = np.zeros((400, 8))
        X[:, 0], X[:, 1] = rng.uniform(-1, 1, 400), rng.uniform(0, 2.5, 400)
        X[:, 2], X[:, 3] = rng.uniform(-4, 4, 400), rng.uniform(-0.3, 0.3, 400)
        expected = [min(polygon_distance(footprint_polygon(x, size), rectangle_polygon(c, s))
                        for c, s in walls) for x in X]
        got = clearance(X, walls, size)
        self.assertLess(np.max(np.abs(got - expected)), 1e-12)
        self.assertTrue(np.any(got < 0) and np.any(got > 0))

    def test_gap_clearance_needs_the_turn(self):
        size = footprint_size()
        walls = [((-0.35, 1.0), (0.5, 0.1)), ((0.35, 1.0), (0.5, 0.1))]
        across = np.array([0, 1.0, 0, 0, 0, 0, 0, 0])            # width across the gap
        along = np.array([0, 1.0, H, 0, 0, 0, 0, 0])             # depth across the gap
        self.assertLess(clearance(across, walls, size)[0], 0)
        self.assertAlmostEqual(clearance(along, walls, size)[0], (0.2 - size[1]) / 2, places=12)
        leaning = along.copy()
        leaning[3] = 0.05                                        # lean widens the footprint
        self.assertAlmostEqual(clearance(leaning, walls, size)[0],
                               0.1 - 0.5 * size[1] * math.cos(0.05) - size[2] * math.sin(0.05),
                               places=12)
        far = np.array([0, 3.0, 0, 0, 0, 0, 0, 0])
        self.assertGreater(clearance(far, walls, size)[0], 1.5)
        poly = footprint_polygon(along, size)
        self.assertAlmostEqual(np.ptp(poly[:, 0]), size[1])
        self.assertAlmostEqual(np.ptp(poly[:, 1]), size[0])



class TrajectoryFileReferenceTest(unittest.TestCase):
    """``type: trajectory``: a relative ``file`` is relative to the current directory only."""

    def _in(self, directory, fn):
        old = os.getcwd()
        os.chdir(directory)
        try:
            return fn()
        finally:
            os.chdir(old)

    def test_relative_to_the_current_directory(self):
        from cmd_drake.config.trajectories import TrajectoryFileReference
        S, _ = plan_flat_outputs(GAP_WAYPOINTS[:2])
        with tempfile.TemporaryDirectory() as d:
            ReferenceTrajectory.from_flat(S).to_trj(Path(d) / "sub" / "a.trj")
            ref = TrajectoryFileReference(file="sub/a.trj")
            traj = self._in(d, ref.trajectory)
            self.assertEqual(traj.name, "a")
            self.assertEqual(ref.path(), Path("sub/a.trj"))

    def test_not_relative_to_the_source_checkout(self):
        from cmd_drake.config.trajectories import TrajectoryFileReference
        self.assertTrue((REPO / "diagrams" / "track_trj.yaml").is_file())
        ref = TrajectoryFileReference(file="diagrams/track_trj.yaml")
        with tempfile.TemporaryDirectory() as d:
            with self.assertRaisesRegex(ScenarioError, r"^diagrams/track_trj\.yaml: no such file"):
                self._in(d, ref.trajectory)


if __name__ == "__main__":
    unittest.main()
