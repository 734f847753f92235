"""Plans certified pose by pose, regions cut at their colliding poses, headings through +-pi.

The unit tests use a stand-in collision checker (a ball of configurations in
collision) so that they run in milliseconds; the map tests plan cold on small
generated maps nobody tuned the planner for and drive the plan with TVLQR on
the EKF.
"""

import math
import tempfile
import unittest
from pathlib import Path

import numpy as np


class BallChecker:
    """Configurations within ``radius`` of ``centre`` (x, y, phi) collide."""

    def __init__(self, centre, radius):
        self.centre, self.radius = np.asarray(centre, dtype=float), float(radius)

    def CheckConfigCollisionFree(self, q):   # noqa: N802 (Drake's name)
        return bool(np.linalg.norm(np.asarray(q, dtype=float) - self.centre) > self.radius)

    def CheckConfigsCollisionFree(self, qs):   # noqa: N802
        return [self.CheckConfigCollisionFree(q) for q in qs]


def _box(lo, hi):
    from pydrake.geometry.optimization import HPolyhedron
    return HPolyhedron.MakeBox(lo, hi)


def _samples(region, n=400, seed=7):
    from pydrake.common import RandomGenerator
    gen, x, out = RandomGenerator(seed), region.ChebyshevCenter(), []
    for _ in range(n):
        x = region.UniformSample(gen, x, 5)
        out.append(x)
    return np.array(out)


class CutTest(unittest.TestCase):

    def test_cut_region_drops_the_pose_keeps_the_path(self):
        from cmd_drake.config.map_plan import cut_region
        region = _box([0.0, 0.0, -1.0], [2.0, 1.0, 1.0])
        checker = BallChecker([1.0, 0.8, 0.0], 0.15)
        V = np.array([[0.1, 0.3, 0.0], [1.9, 0.3, 0.0]])
        q = np.array([1.0, 0.7, 0.0])
        cut = cut_region(region, q, V, checker, keep=(V[0], V[-1]))
        self.assertIsNotNone(cut)
        self.assertFalse(cut.PointInSet(q, 1e-9))
        for t in np.linspace(0.0, 1.0, 11):
            self.assertTrue(cut.PointInSet(V[0] + t * (V[1] - V[0]), 1e-9))
        # the plane lies at the ball's boundary along the ray (0.65 = 0.8 - 0.15), not at q
        self.assertTrue(cut.PointInSet([1.0, 0.64, 0.0], 1e-9))
        self.assertFalse(cut.PointInSet([1.0, 0.66, 0.0], 1e-9))

    def test_cut_that_would_lose_the_goal_is_refused(self):
        from cmd_drake.config.map_plan import cut_region
        region = _box([0.0, 0.0, -1.0], [2.0, 1.0, 1.0])
        checker = BallChecker([1.0, 0.8, 0.0], 0.15)
        V = np.array([[0.1, 0.3, 0.0], [1.9, 0.3, 0.0]])
        goal = np.array([1.0, 0.9, 0.0])   # beyond the colliding pose, seen from the path
        self.assertIsNone(cut_region(region, [1.0, 0.7, 0.0], V, checker, keep=(V[0], goal)))

    def test_certify_by_cuts_clears_the_region_and_keeps_the_poses(self):
        from cmd_drake.navigation.certify import certify, certify_by_cuts
        from cmd_drake.navigation.regions import RegionSettings
        region = _box([0.0, 0.0, -1.0], [2.0, 1.0, 1.0])
        checker = BallChecker([1.4, 0.5, 0.0], 0.2)
        # poses to keep in sight of the seed, the ball beyond them
        seed = np.array([0.3, 0.5, 0.0])
        keep = np.array([[1.0, 0.95, 0.9], [1.0, 0.05, -0.95], [0.05, 0.5, 0.0]])
        settings = RegionSettings()
        cut = certify_by_cuts(region, seed, checker, settings, 0, keep=keep)
        self.assertIsNotNone(cut)
        fresh = _samples(cut)
        self.assertLessEqual(int(np.sum(~np.array(checker.CheckConfigsCollisionFree(fresh)))), 1)
        for q in np.vstack([seed, keep]):
            self.assertTrue(cut.PointInSet(q, 1e-9))
        # shrinking about the seed loses the far corners instead
        shrunk = certify(region, seed, checker, settings, 0)
        self.assertFalse(all(shrunk.PointInSet(q, 1e-9) for q in keep))

    def test_inradius_of_a_box_and_of_a_sliver(self):
        from cmd_drake.navigation.query import MIN_INRADIUS, inradius
        self.assertAlmostEqual(inradius(_box([0.0, 0.0, -1.0], [2.0, 0.4, 1.0])), 0.2, places=9)
        sliver = _box([0.0, 0.0, -1.0], [2.0, 1e-5, 1.0])   # as GCS's bounds failed on
        self.assertLess(inradius(sliver), MIN_INRADIUS)
        from pydrake.geometry.optimization import HPolyhedron
        empty = HPolyhedron(np.array([[1.0, 0, 0], [-1.0, 0, 0]]), np.array([-1.0, 0.0]))
        self.assertEqual(inradius(empty), 0.0)

    def test_goal_equivalent_follows_the_regions_through_pi(self):
        from cmd_drake.navigation.query import goal_equivalent
        start, goal = np.array([0.2, 0.5, 2.9]), np.array([1.8, 0.5, -2.9])
        across = [_box([0.0, 0.0, 2.5], [1.2, 1.0, 3.5]),
                  _box([1.0, 0.0, 3.0], [2.0, 1.0, 3.6])]   # through pi, not through 0
        np.testing.assert_allclose(goal_equivalent(across, start, goal),
                                   goal + [0.0, 0.0, 2.0 * math.pi])
        direct = [_box([0.0, 0.0, -3.2], [2.0, 1.0, 3.2])]
        np.testing.assert_allclose(goal_equivalent(direct, start, goal), goal)
        self.assertIsNone(goal_equivalent(across[:1], start, goal))

    def test_certified_plan_cuts_until_no_pose_collides(self):
        from cmd_drake.config.map_plan import certified_plan
        from cmd_drake.planning.gcs import flat_samples
        # an L: along x, then up y; a ball of collisions in the inner corner, which the
        # GCS polyline (through the corner) and the smooth curve (cutting it) reach
        regions = [_box([0.0, 0.0, -0.5], [1.0, 0.4, 0.5]), _box([0.6, 0.0, -0.5], [1.0, 2.0, 0.5])]
        checker = BallChecker([0.55, 0.45, 0.0], 0.12)
        start, goal = np.array([0.1, 0.2, 0.0]), np.array([0.8, 1.9, 0.0])
        S, info, path, cut, n = certified_plan(regions, start, goal, checker,
                                               (0.5, 0.5, 1.5, 1.5))
        self.assertGreater(n, 0)
        _, Q = flat_samples(S, 400.0)
        self.assertTrue(all(checker.CheckConfigsCollisionFree(Q)))
        np.testing.assert_allclose(Q[-1], goal, atol=1e-6)
        self.assertEqual(len(cut), 2)
        self.assertEqual(regions[0].A().shape[0], 6)   # the caller's regions are not cut

    def test_regrowing_stops_where_the_same_poses_collide_again(self):
        from cmd_drake.config.map_plan import _repeats
        seen = np.array([[3.8347, 2.8479, -1.5722]])
        self.assertTrue(_repeats(seen + [1e-4, -1e-4, 0.0], seen))   # the same pose cut again
        self.assertFalse(_repeats(np.vstack([seen, [[1.0, 1.0, 0.0]]]), seen))   # a new one too
        self.assertFalse(_repeats(seen, np.zeros((0, 3))))   # nothing seen: regrow


class _ColdPlan:
    """Plan cold (no regions) on a map, check the plan with the planner's
    checker, drive it on the EKF."""

    def plan_and_drive(self, gmap, start=None, goal=None):
        from cmd_drake.navigate import navigation_scenario
        from cmd_drake.navigation.oracle import check_path
        from cmd_drake.planning.gcs import flat_samples
        from cmd_drake.runner import run_scenario
        with tempfile.TemporaryDirectory() as d:
            map_file = gmap.write(Path(d))
            start = list(gmap.start if start is None else start)
            goal = list(gmap.goal if goal is None else goal)
            scenario = navigation_scenario(map_file, start, goal,
                                           regions_dir=str(Path(d) / "cache"))
            ref = scenario.reference.trajectory(scenario.plant)
            info = ref.planning
            self.assertGreater(info["planned_min_clearance_m"], 0.0)   # true footprint, lean
            # the certified flat outputs: no pose in collision for the regions' checker
            # (the states, a few mm off them while leaning, may enter its 1 cm margin)
            _, Q = flat_samples(ref.flat, 100.0)
            self.assertEqual(check_path(scenario.reference.occupancy_map(), Q), 0)
            result = run_scenario(scenario, out_dir=None, replay=False, plots=False)
        s = result.summary
        self.assertTrue(s["collision_free"], s["min_clearance_m"])
        self.assertTrue(s["upright"])
        self.assertFalse(result.fell)
        self.assertLess(s["final_goal_error_m"], 0.05)
        return ref, result


class HeadingThroughPiTest(_ColdPlan, unittest.TestCase):
    """A door in a wall along y: the robot passes with its wheel axis along
    the wall, phi near 0 or pi; from phi 2.9 to phi -2.9 the short way is
    through pi, which the regions (in an unwrapped heading) now hold."""

    def test_planned_through_pi_and_driven(self):
        from cmd_drake.navigation.generate import Door, Wall, build_map
        wall = Wall((1.0, 0.0), (1.0, 1.6), 0.1, [Door(0.8, 0.24)])
        g = build_map(2.0, 1.6, 0.02, [wall], name="door_pi")
        start, goal = [0.45, 0.8, 2.9], [1.55, 0.8, -2.9]
        ref, result = self.plan_and_drive(g, start, goal)
        phi = ref.states[:, 2]
        self.assertAlmostEqual(float(phi[-1]), -2.9 + 2.0 * math.pi, places=6)
        self.assertLess(float(np.ptp(phi)), 1.0)   # no turn the long way round
        x = ref.states[:, 0]
        at_door = np.abs(x - 1.0) < 0.03
        self.assertTrue(at_door.any())
        self.assertLess(float(np.max(np.abs(np.sin(phi[at_door])))), 0.25)


class GeneratedMapsTest(_ColdPlan, unittest.TestCase):
    """Small generated maps (one wall, its door at a random place and
    orientation, seeds the planner was not tuned on), planned cold and driven."""

    def _seed(self, seed):
        from cmd_drake.navigation.generate import generate_map
        from cmd_drake.navigation.oracle import passability
        g = generate_map(seed, 2.0, 1.6, 0.02, n_walls=1, door_width=(0.2, 0.3), oblique=0.5)
        self.assertEqual(passability(g.omap, g.start, g.goal).verdict, "passable")
        self.plan_and_drive(g)

    def test_seed_300_door_along_y_four_boxes(self):
        self._seed(300)

    def test_seed_302_door_along_y_through_pi(self):
        self._seed(302)

    def test_seed_329_oblique_door(self):
        self._seed(329)


if __name__ == "__main__":
    unittest.main()
