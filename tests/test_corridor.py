"""The corridor plan (`cmd_drake.planning.corridor`): a minimum-snap curve whose
pieces stay in their convex regions by construction, and its use by
`plan_through_regions` where the thesis' plan cuts a corner."""

import unittest

import numpy as np

from cmd_drake.errors import ScenarioError


def _boxes():
    from pydrake.geometry.optimization import HPolyhedron
    box = HPolyhedron.MakeBox
    # a thin L: along x, then up along y, 0.1 m wide; phi free in [-1, 1]
    return [box([0.0, 0.0, -1.0], [2.0, 0.1, 1.0]), box([1.9, 0.0, -1.0], [2.0, 2.0, 1.0])]


def _samples(S, n=4000):
    ts = np.linspace(S.start_time(), S.end_time(), n)
    return np.asarray(S.vector_values(ts)).T


class CorridorTest(unittest.TestCase):

    def setUp(self):
        self.regions = _boxes()
        self.start, self.corner, self.goal = [0.05, 0.05, 0.0], [1.95, 0.05, 0.5], [1.95, 1.95, 0.0]

    def test_inside_at_every_instant_and_smooth(self):
        from cmd_drake.planning.corridor import corridor_flat_outputs
        from cmd_drake.planning.gcs import in_regions
        S, info = corridor_flat_outputs(self.regions, self.start, self.goal, [4.0, 4.0],
                                        through={0: self.corner})
        Q = _samples(S)
        self.assertTrue(in_regions(self.regions, Q, tol=1e-9).all())
        for k, region in enumerate(self.regions):   # the hull of each piece in its region
            P = info["control_points"][k]
            self.assertTrue(np.all(region.A() @ P <= region.b()[:, None] + 1e-12))
        np.testing.assert_allclose(S.value(S.start_time()).reshape(-1), self.start, atol=1e-9)
        np.testing.assert_allclose(S.value(4.0).reshape(-1), self.corner, atol=1e-9)
        np.testing.assert_allclose(S.value(S.end_time()).reshape(-1), self.goal, atol=1e-9)
        for m in range(1, 5):
            Sm = S.derivative(m)
            for t in (S.start_time(), S.end_time()):
                np.testing.assert_allclose(Sm.value(t).reshape(-1), 0.0, atol=1e-7)
            a, b = Sm.value(4.0 - 1e-12).reshape(-1), Sm.value(4.0 + 1e-12).reshape(-1)
            np.testing.assert_allclose(a, b, atol=1e-6 * max(1.0, np.abs(a).max()))

    def test_the_thesis_plan_cuts_the_corner_and_the_corridor_does_not(self):
        from cmd_drake.planning.gcs import GcsPath, in_regions, plan_through_regions
        from cmd_drake.planning.trajectory import Waypoint, plan_waypoints
        V = np.array([self.start, self.corner, self.goal])
        wps = [Waypoint(float(k), *q, at_rest=k in (0, 2)) for k, q in enumerate(V)]
        S0, _ = plan_waypoints(wps, 4, timing="min_time", limits=(0.5, 0.5, 1.5, 1.5))
        ts = np.linspace(S0[0].start_time(), S0[0].end_time(), 2000)
        Q0 = np.column_stack([np.asarray(p.vector_values(ts)).reshape(-1) for p in S0])
        self.assertFalse(in_regions(self.regions, Q0).all())   # the corner is cut
        S, info = plan_through_regions(self.regions, GcsPath(V, np.ones(2), [0, 1]))
        self.assertEqual(info["method"], "corridor")
        self.assertGreater(info["outside_fraction"], 0.0)
        self.assertTrue(in_regions(self.regions, _samples(S), tol=1e-9).all())

    def test_regions_that_do_not_meet(self):
        from pydrake.geometry.optimization import HPolyhedron

        from cmd_drake.planning.corridor import corridor_flat_outputs
        apart = [self.regions[0], HPolyhedron.MakeBox([3, 3, -1], [4, 4, 1])]
        with self.assertRaisesRegex(ScenarioError, "no smooth curve inside the 2 regions"):
            corridor_flat_outputs(apart, self.start, [3.5, 3.5, 0.0], [2.0, 2.0])
        with self.assertRaisesRegex(ScenarioError, "durations: need 2 positive"):
            corridor_flat_outputs(self.regions, self.start, self.goal, [2.0, -1.0])

    def test_an_infeasible_acceleration_bound_is_not_handed_to_scs(self):
        # Clarabel proves it infeasible; SCS would run to its iteration limit and
        # return an "inaccurate" answer beyond the bound (a 5 m x 4 m map: 30 s)
        from unittest import mock

        from cmd_drake.planning.corridor import corridor_flat_outputs
        with mock.patch("pydrake.solvers.ScsSolver") as scs:
            with self.assertRaisesRegex(ScenarioError, "kInfeasible.*acceleration bound"):
                corridor_flat_outputs(self.regions, self.start, self.goal, [1.0, 1.0],
                                      through={0: self.corner}, accel_max=[0.1, 0.1, 0.1])
        scs.return_value.Solve.assert_not_called()

    def test_a_numerical_error_is_solved_by_clarabel_again_not_scs(self):
        # The 59-piece program of a generated 5 m x 4 m map (seed 4) at 3.4x
        # slower (tests/data/corridor_numerical_error.npz: its regions, vertices
        # and durations): Clarabel's default stops on a numerical error; SCS then
        # took 45 s.  Clarabel with `CLARABEL_RETRY` solves it in a fraction of a second.
        from pathlib import Path

        from pydrake.geometry.optimization import HPolyhedron
        from pydrake.solvers import ClarabelSolver, SolutionResult

        from cmd_drake.planning import corridor
        z = np.load(Path(__file__).parent / "data" / "corridor_numerical_error.npz")
        edges = np.concatenate([[0], np.cumsum(z["rows"])])
        regions = [HPolyhedron(z["A"][a:e], z["b"][a:e]) for a, e in zip(edges[:-1], edges[1:])]
        through = {int(j): q for j, q in zip(z["through_pieces"], z["through_poses"])}
        first = []
        solve = ClarabelSolver.Solve

        def record(solver, prog, *args):
            result = solve(solver, prog, *args)
            first.append(result.get_solution_result())
            return result
        from unittest import mock
        with mock.patch.object(ClarabelSolver, "Solve", record), \
                mock.patch("pydrake.solvers.ScsSolver") as scs:
            S, info = corridor.corridor_flat_outputs(regions, z["start"], z["goal"],
                                                     z["durations"], through=through,
                                                     accel_max=z["accel_max"])
        self.assertEqual(first[0], SolutionResult.kSolverSpecificError)   # still the case
        self.assertEqual(info["solver"], "Clarabel")
        scs.return_value.Solve.assert_not_called()
        D2 = corridor._difference_matrix(9, 2)
        for k, region in enumerate(regions):   # every control point inside, the bound held
            P = info["control_points"][k]
            self.assertTrue(np.all(region.A() @ P <= region.b()[:, None] + 1e-9))
            acc = np.abs(P @ D2.T) / z["durations"][k] ** 2
            self.assertTrue(np.all(acc <= z["accel_max"][:, None] * (1 + 1e-6) + 1e-9))

    def test_split_pieces_keep_durations_close(self):
        from cmd_drake.planning.gcs import split_pieces
        pieces, T = split_pieces([0.2, 3.4, 0.05, 1.0])
        self.assertAlmostEqual(float(T.sum()), 0.2 + 3.4 + 0.1 + 1.0)
        self.assertLessEqual(T.max() / T.min(), 2.0 + 1e-9)
        self.assertEqual(sorted(set(pieces)), [0, 1, 2, 3])
        self.assertEqual(pieces, sorted(pieces))


class GcsGraphFieldTest(unittest.TestCase):

    def test_bad_gcs_graph_is_one_line(self):
        from cmd_drake.config.map_plan import MapPlanReference
        ref = MapPlanReference(map="m.yaml", start=[0, 0, 0], goal=[1, 0, 0], gcs_graph="every")
        with self.assertRaisesRegex(ScenarioError,
                                    r"^reference\.gcs_graph: must be one of corridor, all, "
                                    r"got 'every'$"):
            ref.validate()
        MapPlanReference(map="m.yaml", start=[0, 0, 0], goal=[1, 0, 0], gcs_graph="all").validate()

    def test_heading_outside_the_regions_range_is_one_line(self):
        from cmd_drake.config.map_plan import MapPlanReference
        ref = MapPlanReference(map="m.yaml", start=[0, 0, 0], goal=[1, 0, 4.0])
        with self.assertRaisesRegex(ScenarioError,
                                    r"^reference\.goal: phi 4 is outside \[-pi, pi\], the "
                                    r"free-space regions' heading range; give the same heading "
                                    r"as -2\.28319$"):
            ref.validate()
        MapPlanReference(map="m.yaml", start=[0, 0, -3.14159], goal=[1, 0, 3.14159]).validate()


if __name__ == "__main__":
    unittest.main()
