"""Seeded maps (`cmd_drake.navigation.generate`) and the passability oracle
(`cmd_drake.navigation.oracle`), the latter checked against the planner's own
collision checker (Drake's `SceneGraphCollisionChecker` on the model file's
footprint box) and against maps whose answer is known: one wall with one door,
along x and along y, wider or narrower than the footprint's depth."""

import math
import tempfile
import unittest
from collections import Counter
from pathlib import Path

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.model_file import footprint_box
from cmd_drake.navigation.generate import Door, Wall, build_map, generate_map
from cmd_drake.navigation.maps import load_map
from cmd_drake.navigation.oracle import Lattice, check_path, passability
from cmd_drake.params import CmdParameters

#: The planner's footprint box (w along the wheel axis, d across it), margin and lean included.
W_BOX, D_BOX, _ = footprint_box(CmdParameters.prototype(), 0.01, 0.03)


def door_map(width, along):
    """A 2 m x 1.6 m map (1.6 m x 2 m for a wall along x) cut in two by a 0.1 m
    wall with one door ``width`` wide in its middle; start and goal on either
    side, their wheel axis along the wall (the way that does not fit)."""
    if along == "y":   # the wall x = 1 from y = 0 to 1.6, the door crossed in x
        wall = Wall((1.0, 0.0), (1.0, 1.6), 0.1, [Door(0.8, width)])
        return (build_map(2.0, 1.6, 0.02, [wall], name="door_y"), (0.45, 0.8, math.pi / 2),
                (1.55, 0.8, -math.pi / 2), (1.0, 0.8))
    wall = Wall((0.0, 1.0), (1.6, 1.0), 0.1, [Door(0.8, width)])
    return (build_map(1.6, 2.0, 0.02, [wall], name="door_x"), (0.8, 0.45, 0.0),
            (0.8, 1.55, math.pi), (0.8, 1.0))


def densify(path, step=0.005):
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        k = max(1, int(math.ceil(np.hypot(*(b[:2] - a[:2])) / step)))
        out.append(a + np.linspace(0, 1, k + 1)[1:, None] * (b - a))
    return np.vstack(out)


class GenerateTest(unittest.TestCase):

    def test_one_seed_one_map(self):
        a, b = generate_map(7), generate_map(7)
        np.testing.assert_array_equal(a.omap.occupied, b.omap.occupied)
        self.assertEqual(a.layout(), b.layout())
        self.assertEqual(a.omap.digest, b.omap.digest)
        c = generate_map(8)
        self.assertNotEqual(a.omap.digest, c.omap.digest)
        self.assertNotEqual(a.start, c.start)

    def test_doors_widths_orientations_and_places_over_many_seeds(self):
        kinds, widths, offsets = Counter(), [], []
        for seed in range(60):
            g = generate_map(seed)
            occ, r = g.omap.occupied, g.omap.resolution
            self.assertGreaterEqual(len(g.walls), 1)
            for wall, door in g.doors:
                kinds[wall.orientation] += 1
                widths.append(door.width)
                offsets.append(door.offset / wall.length)
                self.assertTrue(0.12 - 1e-9 <= door.width <= 0.40 + 1e-9, (seed, door))
                if wall.orientation == "oblique":
                    continue
                # the drawn opening: exactly the door's cells free on the wall's centre
                # line, occupied cells (the jambs) on either side
                cx, cy = wall.door_centers()[0]
                along = 0 if wall.orientation == "x" else 1
                n = int(round(door.width / r))
                self.assertAlmostEqual(door.width, n * r, places=9)
                lower = int(round(((cx, cy)[along] - 0.5 * n * r) / r))   # the first door cell
                cells = np.arange(lower - 2, lower + n + 2)
                fixed = int(math.floor((cy if along == 0 else cx) / r))
                line = occ[fixed, cells] if along == 0 else occ[cells, fixed]
                self.assertEqual(int(np.count_nonzero(~line)), n, (seed, wall.orientation))
                self.assertTrue(line[0] and line[-1], (seed, "jambs"))
            # start and goal: free, with room to turn on the spot
            for pose in (g.start, g.goal):
                i, j = int(pose[1] / r), int(pose[0] / r)
                k = int(math.ceil(0.5 * math.hypot(W_BOX, D_BOX) / r))
                window = occ[max(i - k, 0):i + k + 1, max(j - k, 0):j + k + 1]
                self.assertFalse(window.any(), (seed, pose))
                self.assertTrue(g.omap.contains(pose[0], pose[1]))
        self.assertEqual(set(kinds), {"x", "y", "oblique"})
        total = sum(kinds.values())
        self.assertGreater(kinds["oblique"] / total, 0.08)    # 0.2 by default
        self.assertLess(kinds["oblique"] / total, 0.4)
        self.assertLess(abs(kinds["x"] - kinds["y"]) / total, 0.25)
        self.assertLess(min(widths), 0.16)
        self.assertGreater(max(widths), 0.36)
        self.assertGreater(np.std(offsets), 0.1)   # not always in the middle of the wall

    def test_written_files_read_back(self):
        g = generate_map(3)
        with tempfile.TemporaryDirectory() as d:
            path = g.write(d)
            self.assertEqual(path.name, "gen_3.yaml")
            m = load_map(path)
            np.testing.assert_array_equal(m.occupied, g.omap.occupied)
            self.assertEqual(m.digest, g.omap.digest)   # the same region cache key
            self.assertEqual(m.bounds, g.omap.bounds)
            import json
            layout = json.loads((Path(d) / "gen_3.json").read_text())
            self.assertEqual(layout["start"], list(g.start))
            self.assertEqual(len(layout["walls"]), len(g.walls))
        args = g.navigate_args()
        self.assertEqual(args[0::2], ["--start", "--goal"])

    def test_bad_arguments_are_one_line(self):
        for kwargs, message in [(dict(resolution=0.03), "resolution: 0.03 m must divide"),
                                (dict(width=-1.0), "width: must be a positive number"),
                                (dict(door_width=(0.3, 0.2)), "door_width: must be a range"),
                                (dict(oblique=2.0), "oblique: must be a probability")]:
            with self.subTest(kwargs=kwargs):
                with self.assertRaisesRegex(ScenarioError, message) as cm:
                    generate_map(0, **kwargs)
                self.assertNotIn("\n", str(cm.exception))


class OracleDoorTest(unittest.TestCase):
    """A door wider than the footprint's depth d (0.150 m) is passable, one
    narrower is not, whichever way the wall runs; near d the oracle may be
    undecided, never wrong."""

    def test_wider_door_passable_on_a_clear_path(self):
        for along in ("y", "x"):
            with self.subTest(wall_along=along):
                g, start, goal, door = door_map(0.20, along)
                r = passability(g.omap, start, goal)
                self.assertEqual(r.verdict, "passable", r.reason)
                self.assertTrue(r.passable)
                np.testing.assert_allclose(r.path[0], start, atol=1e-12)
                np.testing.assert_allclose(r.path[-1][:2], goal[:2], atol=1e-12)
                self.assertAlmostEqual(math.remainder(r.path[-1][2] - goal[2], 2 * math.pi), 0.0)
                self.assertEqual(check_path(g.omap, r.path), 0)   # the planner's checker
                # through the door turned by about 90 deg: the wheel axis (body x) along
                # the crossing direction (x for a wall along y), within the ~0.37 rad a
                # 0.15 m deep box has in a 0.2 m door of a 0.1 m wall
                P = densify(r.path)
                across = 0 if along == "y" else 1
                inside = np.abs(P[:, across] - (door[across])) < 0.02
                self.assertTrue(inside.any())
                turned = np.abs(np.sin(P[inside, 2] - (0.0 if along == "y" else math.pi / 2)))
                self.assertLess(float(turned.max()), math.sin(0.4))
                self.assertLess(math.dist((r.narrowest.x, r.narrowest.y), door), 0.08)   # in it
                self.assertAlmostEqual(r.narrowest.gap_m, 0.20, delta=0.011)

    def test_narrower_door_impassable_at_its_bottleneck(self):
        for along in ("y", "x"):
            with self.subTest(wall_along=along):
                g, start, goal, door = door_map(0.12, along)
                r = passability(g.omap, start, goal)
                self.assertEqual(r.verdict, "impassable", r.reason)
                self.assertIs(r.passable, False)
                self.assertIsNone(r.path)
                b = r.bottleneck
                self.assertLess(math.dist((b.x, b.y), door), 0.05, b)
                self.assertAlmostEqual(b.gap_m, 0.12, delta=0.011)
                self.assertAlmostEqual(b.needed_m, D_BOX)
                self.assertIn("narrowest place", r.reason)

    def test_never_wrong_near_the_footprint_depth(self):
        self.assertTrue(0.14 < D_BOX < 0.16)
        for along in ("y", "x"):
            for width in (0.14, 0.16):
                with self.subTest(wall_along=along, width=width):
                    g, start, goal, _ = door_map(width, along)
                    verdict = passability(g.omap, start, goal).verdict
                    self.assertNotEqual(verdict, "passable" if width < D_BOX else "impassable")

    def test_start_or_goal_in_collision(self):
        g, start, _, door = door_map(0.2, "y")
        r = passability(g.omap, start, (1.0, 0.2, 0.0))   # inside the wall
        self.assertEqual(r.verdict, "impassable")
        self.assertIn("goal pose", r.reason)
        with self.assertRaisesRegex(ScenarioError, "start: .* is outside the map"):
            passability(g.omap, (5.0, 0.5, 0.0), start)


class OracleAgainstTheCheckerTest(unittest.TestCase):
    """The lattice's two node sets bound Drake's collision checker on a
    generated map: a collision-free pose never lies in a node proved blocked,
    a pose of a certified node (its lattice point, any heading of its bin)
    is never in collision, and a generated map's path is clear."""

    @classmethod
    def setUpClass(cls):
        from cmd_drake.navigation.regions import RegionSettings, make_checker
        cls.g = generate_map(1, 3.0, 2.4)
        cls.lattice = Lattice.for_map(cls.g.omap)
        cls.checker = make_checker(cls.g.omap, CmdParameters.prototype(), RegionSettings())
        cls.rng = np.random.default_rng(5)

    def free(self, poses):
        poses = np.asarray(poses, float).copy()
        poses[:, 2] = np.angle(np.exp(1j * poses[:, 2]))
        return np.asarray(self.checker.CheckConfigsCollisionFree(poses), bool)

    def test_free_poses_lie_in_possibly_free_nodes(self):
        lat, rng = self.lattice, self.rng
        x0, y0, x1, y1 = self.g.omap.bounds
        Q = np.column_stack([rng.uniform(x0, x1, 4000), rng.uniform(y0, y1, 4000),
                             rng.uniform(-math.pi, math.pi, 4000)])
        free = self.free(Q)
        nodes = np.array([lat.node(q) for q in Q])
        possibly = lat.free_opt[nodes[:, 0], nodes[:, 1], nodes[:, 2]]
        self.assertGreater(int(free.sum()), 1000)
        self.assertEqual(int(np.count_nonzero(free & ~possibly)), 0)
        self.assertGreater(int(np.count_nonzero(~free)), 500)

    def test_certified_nodes_are_free(self):
        lat, rng = self.lattice, self.rng
        edge = np.zeros_like(lat.free_cons)   # certified nodes next to a blocked one
        edge[:, 1:] |= ~lat.free_cons[:, :-1]
        edge[:, :-1] |= ~lat.free_cons[:, 1:]
        edge[:, :, 1:] |= ~lat.free_cons[:, :, :-1]
        edge[:, :, :-1] |= ~lat.free_cons[:, :, 1:]
        k, i, j = np.nonzero(lat.free_cons & edge)
        pick = rng.choice(len(k), 4000, replace=False)
        k, i, j = k[pick], i[pick], j[pick]
        x, y = lat.xy(i, j)
        phi = lat.phi(k) + rng.uniform(-0.5, 0.5, len(k)) * (2 * math.pi / lat.n)
        self.assertTrue(self.free(np.column_stack([x, y, phi])).all())
        # halfway along a step to a certified neighbour in x, at the bin's centre
        ok = (j + 1 < lat.cols) & lat.free_cons[k, i, np.minimum(j + 1, lat.cols - 1)]
        mid = np.column_stack([x + 0.5 * lat.h, y, lat.phi(k)])[ok]
        self.assertGreater(len(mid), 1000)
        self.assertTrue(self.free(mid).all())

    def test_generated_map_path_is_clear(self):
        r = passability(self.g.omap, self.g.start, self.g.goal)
        self.assertEqual(r.verdict, "passable", r.reason)
        self.assertEqual(check_path(self.g.omap, r.path, checker=self.checker), 0)
        self.assertGreater(r.narrowest.gap_m, D_BOX)


if __name__ == "__main__":
    unittest.main()
