"""The OMPL peer (`cmd_drake.navigation.peer`): plans on a small generated map whose poses
and motions the planner's own checker (`oracle.check_path`) finds collision-free, seeded
plans that reproduce, motion checks that agree with `check_path`, one-line bad input."""

import math
import multiprocessing
import unittest

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.navigation.generate import Door, Wall, build_map
from cmd_drake.navigation.oracle import check_path

try:
    import ompl  # noqa: F401
except ImportError:   # the benchmark/test extra: the peer needs it
    ompl = None


def door_map(width=0.30):
    """2 m x 1.6 m, a 0.1 m wall x = 1 with one door ``width`` wide at y = 0.8;
    start and goal on either side with the wheel axis along the wall, the
    way that does not fit through (the footprint is about 0.36 m wide)."""
    wall = Wall((1.0, 0.0), (1.0, 1.6), 0.1, [Door(0.8, width)])
    return (build_map(2.0, 1.6, 0.02, [wall], name="peer_door").omap, (0.45, 0.8, math.pi / 2),
            (1.55, 0.8, -math.pi / 2))


def _plan_in_child(seed, queue):
    try:
        from cmd_drake.navigation.peer import ompl_plan
        omap, start, goal = door_map()
        p = ompl_plan(omap, start, goal, "rrtconnect", 30.0, seed)
        queue.put(None if p.vertices is None else p.vertices.tolist())
    except Exception as e:   # the test says what went wrong instead of waiting
        queue.put(repr(e))


@unittest.skipIf(ompl is None, "the ompl package is not installed (pip install .[test])")
class OmplPeerTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        from cmd_drake.navigation.peer import FootprintValidity
        cls.omap, cls.start, cls.goal = door_map()
        cls.validity = FootprintValidity(cls.omap)

    def test_rrt_connect_turns_through_the_door_collision_free(self):
        from cmd_drake.navigation.peer import ompl_plan, path_clearance
        p = ompl_plan(self.omap, self.start, self.goal, "rrtconnect", 30.0, seed=1,
                      validity=self.validity)
        self.assertTrue(p.solved, p.status)
        V = p.vertices
        np.testing.assert_allclose(V[0], self.start)
        np.testing.assert_allclose(V[-1, :2], self.goal[:2])
        self.assertAlmostEqual(math.remainder(V[-1, 2] - self.goal[2], 2 * math.pi), 0.0)
        self.assertTrue(np.all(np.abs(np.diff(V[:, 2])) <= math.pi + 1e-9))   # unwrapped
        self.assertEqual(check_path(self.omap, V, checker=self.validity.checker), 0)
        self.assertGreater(path_clearance(self.omap, V), 0.0)
        # it crossed the wall with the wheel axis turned into the door (|cos phi| large)
        for a, b in zip(V[:-1], V[1:]):
            if (a[0] - 1.0) * (b[0] - 1.0) < 0:
                t = (1.0 - a[0]) / (b[0] - a[0])
                phi = a[2] + t * (b[2] - a[2])
                self.assertGreater(abs(math.cos(phi)), 0.8, V)
        self.assertAlmostEqual(p.length, float(np.sum(np.hypot(*np.diff(V[:, :2], axis=0).T))))
        self.assertGreater(p.state_checks, 0)

    def test_bit_star_plans_within_its_budget(self):
        from cmd_drake.navigation.peer import ompl_plan
        # BIT* is anytime: it spends its whole budget, which is a few times what its
        # first solution takes on this map (docs/api/guide/testing.md)
        p = ompl_plan(self.omap, self.start, self.goal, "bitstar", 3.0, seed=2,
                      validity=self.validity)
        self.assertTrue(p.solved, p.status)
        self.assertLess(p.cpu_seconds, 3.0 + 2.0)
        self.assertEqual(check_path(self.omap, p.vertices, checker=self.validity.checker), 0)

    def test_closed_door_is_no_plan(self):
        from cmd_drake.navigation.peer import ompl_plan
        omap, start, goal = door_map(0.12)   # narrower than the footprint's depth
        p = ompl_plan(omap, start, goal, "rrtconnect", 2.0, seed=0)
        self.assertFalse(p.solved)
        self.assertIsNone(p.vertices)
        self.assertTrue(math.isnan(p.length))

    def test_a_seed_reproduces_the_plan(self):
        ctx = multiprocessing.get_context("spawn")   # a fresh OMPL random number generator each
        out = []
        for _ in range(2):
            q = ctx.Queue()
            proc = ctx.Process(target=_plan_in_child, args=(5, q))
            proc.start()
            out.append(q.get(timeout=300))
            proc.join(60)
        self.assertIsInstance(out[0], list, out[0])
        np.testing.assert_array_equal(out[0], out[1])

    def test_motion_check_agrees_with_check_path(self):
        v = self.validity
        through_wall = ((0.6, 0.3, 0.0), (1.4, 0.3, 0.0))
        through_door = ((0.6, 0.8, 0.0), (1.4, 0.8, 0.0))   # wheel axis across the door
        along_wall = ((0.6, 0.8, math.pi / 2), (1.4, 0.8, math.pi / 2))
        for a, b in (through_wall, through_door, along_wall):
            with self.subTest(a=a, b=b):
                free = v.motion_free(a, b)
                self.assertEqual(free, check_path(self.omap, np.array([a, b]),
                                                  checker=v.checker) == 0)
        self.assertTrue(v.motion_free(*through_door))
        self.assertFalse(v.motion_free(*through_wall))
        self.assertFalse(v.motion_free(*along_wall))
        self.assertFalse(v.state_free((2.5, 0.8, 0.0)))   # outside the map
        self.assertFalse(v.motion_free((1.8, 0.8, 0.0), (2.2, 0.8, 0.0)))

    def test_smooth_plan_through_the_vertices_is_collision_free(self):
        from cmd_drake.navigation.peer import smooth_through
        V = np.array([self.start, (0.7, 0.8, 0.0), (1.3, 0.8, 0.0), self.goal])
        S, info = smooth_through(V, self.validity)
        parts = list(S)
        ts = np.linspace(parts[0].start_time(), parts[0].end_time(), 400)
        Q = np.column_stack([np.asarray(p.vector_values(ts)).reshape(-1) for p in parts])
        self.assertTrue(np.all(self.validity.poses_free(Q)))
        np.testing.assert_allclose(Q[0], self.start, atol=1e-9)
        self.assertGreaterEqual(len(info["vertices"]), len(V))

    def test_bad_input_is_one_line(self):
        from cmd_drake.navigation.peer import FootprintValidity, ompl_plan
        cases = [(dict(planner="prm"), "planner"), (dict(time_limit=0.0), "time_limit"),
                 (dict(time_limit=math.nan), "time_limit"),
                 (dict(start=(5.0, 0.8, 0.0)), "start"), (dict(goal=(1.0, 1.0)), "goal")]
        for kw, field in cases:
            with self.subTest(kw=kw):
                args = dict(start=self.start, goal=self.goal)
                args.update(kw)
                with self.assertRaises(ScenarioError) as cm:
                    ompl_plan(self.omap, args.pop("start"), args.pop("goal"),
                              validity=self.validity, **args)
                self.assertTrue(str(cm.exception).startswith(field), str(cm.exception))
                self.assertNotIn("\n", str(cm.exception))
        with self.assertRaises(ScenarioError) as cm:
            FootprintValidity(self.omap, step=0.0, checker=self.validity.checker)
        self.assertTrue(str(cm.exception).startswith("step"))


if __name__ == "__main__":
    unittest.main()
