"""Maps, free-space regions, GCS planning and navigation runs (issue 13).

The regions of the maps in diagrams/maps/ are read from their cache
(diagrams/maps/cache/, written by `load_or_compute_regions`; regenerate with
``python -m cmd_drake.navigation.regions diagrams/maps/*.yaml``); the test that
the cache is current fails when a map, the robot or the settings change.
"""

import json
import math
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.model.geometry import footprint_size
from cmd_drake.navigation.maps import grid_to_boxes, load_map
from cmd_drake.navigation.regions import RegionSettings, cache_path, components
from cmd_drake.params import CmdParameters
from cmd_drake.planning.trajectory import clearance

ROOT = Path(__file__).resolve().parents[1]
MAPS = ROOT / "diagrams" / "maps"
SCENARIOS = ROOT / "diagrams" / "navigation"
NAMES = ("corridor_door", "shelf_aisle", "cluttered_room")


def _scenario(name):
    from cmd_drake.scenario import load_scenario
    return load_scenario(SCENARIOS / f"{name}.yaml")   # its map relative to the file


class MapFileTest(unittest.TestCase):

    def _write(self, d, text, name="m.yaml"):
        p = Path(d) / name
        p.write_text(text)
        return p

    def test_map_server_map(self):
        m = load_map(MAPS / "corridor_door.yaml")
        self.assertEqual(m.bounds, (0.0, 0.0, 5.0, 1.2))
        self.assertEqual(m.resolution, 0.02)
        self.assertEqual(len(m.obstacles), 2)   # the wall on either side of the door
        (c0, s0), (c1, s1) = sorted(m.obstacles, key=lambda b: b[0][1])
        door = (c1[1] - 0.5 * s1[1]) - (c0[1] + 0.5 * s0[1])
        self.assertAlmostEqual(door, 0.22, places=9)
        self.assertEqual(len(m.boxes), 6)       # plus four border walls
        self.assertEqual(len(m.digest), 64)

    def test_box_map(self):
        m = load_map(MAPS / "shelf_aisle.yaml")
        self.assertEqual(m.bounds, (0.0, 0.0, 6.0, 6.1))
        self.assertEqual(len(m.obstacles), 4)

    def test_grid_to_boxes_covers_exactly_the_occupied_cells(self):
        rng = np.random.default_rng(3)
        occ = rng.random((30, 40)) < 0.3
        boxes = grid_to_boxes(occ, 0.1, (1.0, -2.0))
        cover = np.zeros_like(occ, dtype=int)
        for (cx, cy), (sx, sy) in boxes:
            c0, r0 = int(round((cx - 0.5 * sx - 1.0) / 0.1)), int(round((cy - 0.5 * sy + 2.0) / 0.1))
            cover[r0:r0 + int(round(sy / 0.1)), c0:c0 + int(round(sx / 0.1))] += 1
        np.testing.assert_array_equal(cover, occ.astype(int))

    def test_negate_and_thresholds(self):
        from PIL import Image
        with tempfile.TemporaryDirectory() as d:
            img = np.full((10, 20), 254, np.uint8)
            img[0:2, :] = 0          # top rows black
            img[5, 5] = 150          # unknown: counts as occupied
            Image.fromarray(img, mode="L").save(Path(d) / "a.png")
            base = "image: a.png\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n" \
                   "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
            m = load_map(self._write(d, base + "negate: 0\n"))
            self.assertEqual(m.bounds, (1.0, 2.0, 3.0, 3.0))
            self.assertEqual(int(m.occupied.sum()), 41)
            self.assertTrue(m.occupied[-1].all())   # image row 0 is the top: y = ymax
            n = load_map(self._write(d, base + "negate: 1\n"))
            self.assertEqual(int(n.occupied.sum()), 200 - 40)

    def test_bad_maps_name_the_field(self):
        cases = [
            ("resolution: 0.1\n", "image"),
            ("image: a.png\nresolution: -1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
             "free_thresh: 0.2\nnegate: 0\n", "resolution: must be positive"),
            ("image: a.png\nresolution: 0.1\norigin: [0, 0]\noccupied_thresh: 0.65\n"
             "free_thresh: 0.2\nnegate: 0\n", "origin: must be a list of 3 numbers"),
            ("image: a.png\nresolution: 0.1\norigin: [0, 0, 0.5]\noccupied_thresh: 0.65\n"
             "free_thresh: 0.2\nnegate: 0\n", "origin: a rotated map"),
            ("image: a.png\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
             "free_thresh: 0.7\nnegate: 0\n", "free_thresh: must be below occupied_thresh"),
            ("image: a.png\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
             "free_thresh: 0.2\nnegate: 2\n", "negate: must be 0 or 1"),
            ("image: a.png\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
             "free_thresh: 0.2\n", "negate: missing"),
            ("image: nothere.png\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
             "free_thresh: 0.2\nnegate: 0\n", "image: no such file"),
            ("image: a.png\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
             "free_thresh: 0.2\nnegate: 0\ncolour: 1\n", "colour: unknown key"),
            ("bounds: [0, 0, 1]\nboxes: []\n", "bounds: must be a list of 4 numbers"),
            ("bounds: [0, 0, 1, 1]\nboxes: [{center: [0, 0], size: [0, 1]}]\n",
             r"boxes\[0\].size: must be positive"),
            ("bounds: [0, 0, 1, 1]\nboxes: [{centre: [0, 0]}]\n", r"boxes\[0\]: must be"),
            ("[1, 2]\n", "a map must be a mapping"),
            (": : :\n", "not valid YAML"),
        ]
        with tempfile.TemporaryDirectory() as d:
            (Path(d) / "a.png").write_bytes(b"not an image")
            for text, message in cases:
                with self.subTest(message=message):
                    with self.assertRaisesRegex(ScenarioError, message) as cm:
                        load_map(self._write(d, text))
                    self.assertNotIn("\n", str(cm.exception))
            with self.assertRaisesRegex(ScenarioError, "image: cannot read"):
                load_map(self._write(d, "image: a.png\nresolution: 0.1\norigin: [0, 0, 0]\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.2\nnegate: 0\n"))
        with self.assertRaisesRegex(ScenarioError, "no such map file"):
            load_map("/nonexistent/map.yaml")

    def test_maps_are_what_the_script_writes(self):
        with tempfile.TemporaryDirectory() as d:
            script = (MAPS / "make_maps.py").read_text()
            tmp = Path(d) / "make_maps.py"
            tmp.write_text(script)
            subprocess.run([sys.executable, str(tmp)], check=True)
            for f in sorted(Path(d).iterdir()):
                if f.name != "make_maps.py":
                    with self.subTest(file=f.name):
                        self.assertEqual((MAPS / f.name).read_bytes(), f.read_bytes(),
                                         f"{f.name}: run python diagrams/maps/make_maps.py")


class RegionCacheTest(unittest.TestCase):

    def test_every_map_has_current_connected_regions(self):
        from cmd_drake.navigation.regions import load_or_compute_regions
        p = CmdParameters.prototype()
        for name in NAMES:
            with self.subTest(map=name):
                m = load_map(MAPS / f"{name}.yaml")
                path = cache_path(m, p, RegionSettings())
                self.assertTrue(path.is_file(), f"{path.name} missing: the regions are stale; "
                                f"regenerate with python -m cmd_drake.navigation.regions")
                space = load_or_compute_regions(m, p, RegionSettings(), write=False)
                self.assertTrue(space.cached)
                self.assertEqual(len(components(space.regions)), 1)

    def test_regions_are_collision_free(self):
        """Every region of every map is certified (`certify`: 0 of 200 seeded
        samples in collision for the grown footprint, i.e. under 1.5 % at 95 %
        confidence); 400 fresh samples per region (another seed) find at most
        1 (0.25 %) in collision."""
        from pydrake.common import RandomGenerator

        from cmd_drake.navigation.regions import load_or_compute_regions, make_checker
        settings = RegionSettings()
        self.assertEqual(settings.certify_samples, 200)
        for name in NAMES:
            m = load_map(MAPS / f"{name}.yaml")
            space = load_or_compute_regions(m, settings=settings, write=False)
            checker = make_checker(m, CmdParameters.prototype(), settings)
            gen = RandomGenerator(987)
            for k, r in enumerate(space.regions):
                x = r.ChebyshevCenter()
                samples = []
                for _ in range(400):
                    x = r.UniformSample(gen, x, 5)
                    samples.append(x)
                free = np.array(checker.CheckConfigsCollisionFree(np.array(samples)), bool)
                self.assertLessEqual(int(np.sum(~free)), 1, f"{name} region {k}")

    def test_interrupted_regions_are_kept_and_resumed(self):
        """Ctrl-C while the regions grow keeps the certified ones in a partial
        cache; the next call starts from them (they are not recomputed)."""
        from cmd_drake.navigation.regions import load_or_compute_regions
        with tempfile.TemporaryDirectory() as d:
            mp = Path(d) / "tiny.yaml"
            mp.write_text("bounds: [0.0, 0.0, 3.0, 1.5]\nboxes:\n"
                          "  - {center: [1.5, 0.3], size: [0.4, 0.6]}\n")
            m = load_map(mp)
            cheap = RegionSettings(num_particles=100, max_iterations=1, certify_samples=50)
            seen = []

            def stop_at(n_stop):
                def progress(n, left):
                    seen.append(n)
                    if n >= n_stop:
                        raise KeyboardInterrupt
                return progress

            with self.assertRaises(KeyboardInterrupt):
                load_or_compute_regions(m, settings=cheap, directory=d, progress=stop_at(1))
            partial = list(Path(d).glob("*.partial.yaml"))
            self.assertEqual(len(partial), 1)
            from pydrake.geometry.optimization import LoadIrisRegionsYamlFile
            first = LoadIrisRegionsYamlFile(str(partial[0]))
            self.assertEqual(len(first), 1)
            self.assertFalse(list(Path(d).glob("*.regions.yaml")))
            seen.clear()
            with self.assertRaises(KeyboardInterrupt):
                load_or_compute_regions(m, settings=cheap, directory=d, progress=stop_at(2))
            self.assertEqual(seen, [2])   # resumed at the second region
            again = LoadIrisRegionsYamlFile(str(partial[0]))
            self.assertEqual(len(again), 2)
            for k in first:   # kept as they were
                np.testing.assert_array_equal(again[k].A(), first[k].A())
                np.testing.assert_array_equal(again[k].b(), first[k].b())


class IrisAlgorithmTest(unittest.TestCase):
    """``iris: np2`` grows the regions with IRIS-NP2 instead of IRIS-ZO; the
    default keeps the caches' keys of before the setting."""

    def test_np2_regions_are_certified_and_keyed_apart(self):
        from pydrake.common import RandomGenerator
        from pydrake.planning import IrisNp2Options, IrisZoOptions

        from cmd_drake.navigation.regions import compute_regions, iris_setup, make_checker
        with tempfile.TemporaryDirectory() as d:
            (Path(d) / "m.yaml").write_text("bounds: [0.0, 0.0, 2.0, 1.0]\nboxes:\n"
                                            "  - {center: [1.0, 0.2], size: [0.3, 0.4]}\n")
            m = load_map(Path(d) / "m.yaml")
        zo = RegionSettings(num_particles=100, max_iterations=1)
        np2 = RegionSettings(num_particles=100, max_iterations=1, iris="np2")
        self.assertIsInstance(iris_setup(m, CmdParameters.prototype(), zo)[2], IrisZoOptions)
        self.assertIsInstance(iris_setup(m, CmdParameters.prototype(), np2)[2], IrisNp2Options)
        self.assertNotEqual(zo.key("d", (1, 2, 3)), np2.key("d", (1, 2, 3)))
        # (the default's key leaves the setting out: the shipped caches, whose keys
        # are of before it, stay current, RegionCacheTest)
        space = compute_regions(m, settings=np2)
        self.assertGreaterEqual(len(space.regions), 1)
        checker = make_checker(m, CmdParameters.prototype(), np2)
        gen = RandomGenerator(3)
        for r in space.regions:
            x, samples = r.ChebyshevCenter(), []
            for _ in range(200):
                x = r.UniformSample(gen, x, 5)
                samples.append(x)
            free = np.asarray(checker.CheckConfigsCollisionFree(np.array(samples)), bool)
            self.assertLessEqual(int(np.sum(~free)), 2)
        with self.assertRaisesRegex(ScenarioError, r"iris: must be one of zo, np2"):
            iris_setup(m, CmdParameters.prototype(), RegionSettings(iris="rrt"))

    def test_a_map_plan_names_a_bad_algorithm(self):
        from cmd_drake.config.map_plan import MapPlanReference
        ref = MapPlanReference(map=str(MAPS / "corridor_door.yaml"), start=[0.8, 0.6, 0.0],
                               goal=[4.2, 0.6, 0.0], iris="rrt")
        with self.assertRaisesRegex(ScenarioError, r"^reference\.iris: must be one of zo, np2"):
            ref.validate()


class PlanningTest(unittest.TestCase):

    def test_each_map_planned_clear_of_the_obstacles(self):
        p = CmdParameters.prototype()
        size = footprint_size(p)
        for name in NAMES:
            with self.subTest(map=name):
                ref_cfg = _scenario(name).reference
                ref = ref_cfg.trajectory(p)
                info = ref.planning
                self.assertLess(info["plan_time_s"], 15.0)   # CPU s, cached regions
                c = clearance(ref.states[::20], ref_cfg.wall_boxes(), size)
                self.assertGreater(float(c.min()), 0.0)
                np.testing.assert_allclose(ref.states[0, :3], ref_cfg.start, atol=1e-9)
                np.testing.assert_allclose(ref.states[-1, :3], ref_cfg.goal, atol=1e-9)

    def test_the_door_is_passed_with_the_heading_turned(self):
        ref_cfg = _scenario("corridor_door").reference
        ref = ref_cfg.trajectory()
        x, phi = ref.states[:, 0], ref.states[:, 2]
        at_door = np.abs(x - 2.5) < 0.06
        self.assertTrue(at_door.any())
        # the wheel axis (body x, 0.334 m) along the door's axis: phi near 0 (mod pi)
        turned = np.abs(np.angle(np.exp(2j * phi[at_door]))) / 2
        self.assertLess(float(turned.max()), 0.15)
        self.assertAlmostEqual(ref_cfg.start[2], math.pi / 2)   # it starts and ends across

    def test_no_path_is_one_line(self):
        from cmd_drake.planning.gcs import NoPathError
        ref_cfg = _scenario("corridor_door").reference
        ref_cfg.goal = [2.5, 0.1, 0.0]   # inside the wall
        with self.assertRaisesRegex(NoPathError, r"goal: \(2.5, 0.1, 0\) is not in the free "
                                                 r"space"):
            ref_cfg.trajectory()


class ReplanTest(unittest.TestCase):
    """`MapPlanReference.replan` keeps the map, the regions and the region graph
    in memory: a new goal is planned without reading or intersecting anything
    again, and gives the plan a fresh reference gives."""

    @classmethod
    def setUpClass(cls):
        cls.ref_cfg = _scenario("corridor_door").reference
        cls.first = cls.ref_cfg.trajectory()
        cls.goal = [float(v) for v in cls.first.states[int(0.6 * len(cls.first.states)), :3]]

    def test_new_goal_on_the_same_regions(self):
        from unittest import mock

        from cmd_drake.config.map_plan import MapPlanReference
        from cmd_drake.navigation import regions as regions_module
        from cmd_drake.planning import gcs
        new = self.ref_cfg.replan(goal=self.goal)
        self.assertEqual(new.goal, self.goal)
        self.assertEqual(self.ref_cfg.goal, _scenario("corridor_door").reference.goal)
        with mock.patch.object(gcs, "region_graph", side_effect=AssertionError("recomputed")), \
                mock.patch.object(regions_module, "load_or_compute_regions",
                                  side_effect=AssertionError("read again")):
            ref = new.trajectory()
        self.assertIs(new.free_space(), self.ref_cfg.free_space())
        np.testing.assert_allclose(ref.states[-1, :3], self.goal, atol=1e-9)
        np.testing.assert_allclose(ref.states[0, :3], self.ref_cfg.start, atol=1e-9)
        fresh = MapPlanReference(map=new.map, start=new.start, goal=new.goal)
        want = fresh.trajectory()
        np.testing.assert_allclose(ref.planning["gcs"].vertices, want.planning["gcs"].vertices,
                                   atol=1e-6)
        self.assertAlmostEqual(ref.duration, want.duration, delta=1e-6)
        np.testing.assert_allclose(ref.states[::50], want.states[::50], atol=1e-6)

    def test_new_start_and_goal_swapped(self):
        back = self.ref_cfg.replan(start=self.ref_cfg.goal, goal=self.ref_cfg.start)
        ref = back.trajectory()
        np.testing.assert_allclose(ref.states[0, :3], self.ref_cfg.goal, atol=1e-9)
        np.testing.assert_allclose(ref.states[-1, :3], self.ref_cfg.start, atol=1e-9)
        size = footprint_size(CmdParameters.prototype())
        self.assertGreater(float(clearance(ref.states[::20], back.wall_boxes(), size).min()), 0)

    def test_bad_goals_are_one_line(self):
        from cmd_drake.planning.gcs import NoPathError
        with self.assertRaisesRegex(ScenarioError, r"^reference\.goal: phi 4 is outside"):
            self.ref_cfg.replan(goal=[3.0, 0.6, 4.0])
        with self.assertRaisesRegex(NoPathError, r"^goal: \(2.5, 0.1, 0\) is not in the free "
                                                 r"space"):
            self.ref_cfg.replan(goal=[2.5, 0.1, 0.0]).trajectory()


class GcsOnBoxesTest(unittest.TestCase):
    """GCS and the smooth plan on hand-made box regions (no map, no IRIS)."""

    def setUp(self):
        from pydrake.geometry.optimization import HPolyhedron
        box = HPolyhedron.MakeBox
        self.regions = [box([0, 0, -1], [2, 1, 1]), box([1.5, 0, -1], [2.5, 3, 1]),
                        box([5, 5, -1], [6, 6, 1])]   # the third one is apart

    def test_path_turns_the_corner_inside_the_regions(self):
        from cmd_drake.planning.gcs import gcs_path, in_regions, plan_through_regions
        path = gcs_path(self.regions, [0.5, 0.5, 0.0], [2.0, 2.5, 0.5])
        self.assertTrue(in_regions(self.regions, path.vertices).all())
        self.assertGreater(len(path.vertices), 2)           # a corner
        self.assertLess(path.length, 0.5 + 1.5 + 2.0 + 1e-6)
        S, info = plan_through_regions(self.regions, path)
        self.assertIn(info["method"], ("min_time", "corridor"))
        parts = list(S) if isinstance(S, tuple) else [S]
        end = np.concatenate([np.asarray(p.value(p.end_time())).reshape(-1) for p in parts])
        np.testing.assert_allclose(end, [2.0, 2.5, 0.5], atol=1e-9)
        ts = np.linspace(parts[0].start_time(), parts[0].end_time(), 2000)
        Q = np.column_stack([np.asarray(p.vector_values(ts)).T for p in parts])
        self.assertTrue(in_regions(self.regions, Q).all())

    def test_whole_graph_and_the_relaxation_gap(self):
        from cmd_drake.errors import ScenarioError
        from cmd_drake.planning.gcs import gcs_path
        corridor = gcs_path(self.regions, [0.5, 0.5, 0.0], [2.0, 2.5, 0.5])
        whole = gcs_path(self.regions, [0.5, 0.5, 0.0], [2.0, 2.5, 0.5], graph="all")
        self.assertEqual(whole.graph_regions, 3)
        self.assertLessEqual(corridor.graph_regions, 2)
        for p in (corridor, whole):   # the relaxation bounds the rounded path from below
            self.assertGreaterEqual(p.cost, p.relaxed_cost - 1e-6 * abs(p.cost))
            self.assertGreaterEqual(p.relaxation_gap, -1e-6)
        self.assertLessEqual(whole.relaxed_cost, corridor.relaxed_cost + 1e-6)
        with self.assertRaisesRegex(ScenarioError, "graph: must be one of corridor, all"):
            gcs_path(self.regions, [0.5, 0.5, 0.0], [2.0, 2.5, 0.5], graph="every")

    def test_disconnected_goal_is_no_path(self):
        from cmd_drake.planning.gcs import NoPathError, gcs_path
        with self.assertRaisesRegex(NoPathError, "no collision-free path .* not connected"):
            gcs_path(self.regions, [0.5, 0.5, 0.0], [5.5, 5.5, 0.0])
        with self.assertRaisesRegex(NoPathError, "start: .* is not in the free space"):
            gcs_path(self.regions, [3.5, 0.5, 0.0], [5.5, 5.5, 0.0])


class DoorRunTest(unittest.TestCase):
    """The corridor driven on the EKF (TVLQR): collision free and upright; its
    replay shows the map, the regions and the robot (headless chromium)."""

    @classmethod
    def setUpClass(cls):
        from cmd_drake.runner import run_scenario
        cls.tmp = tempfile.TemporaryDirectory()
        cls.out = Path(cls.tmp.name) / "corridor"
        cls.result = run_scenario(_scenario("corridor_door"), out_dir=cls.out)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_corridor_door_on_the_ekf(self):
        summary = self.result.summary
        self.assertTrue(summary["upright"])
        self.assertTrue(summary["collision_free"])
        self.assertGreater(summary["min_clearance_m"], 0.01)
        self.assertLess(summary["rms_position_error_m"], 0.02)
        self.assertTrue(summary["success"])
        self.assertGreater(summary["max_abs_phi_change_rad"], 1.3)   # turned by ~90 deg
        written = json.loads((self.out / "summary.json").read_text())
        for key in ("success", "path_length_m", "plan_time_s", "duration_s", "min_clearance_m",
                    "collision_free", "rms_position_error_m"):
            self.assertIn(key, written)
        for name in ("regions.png", "plan.json", "plan.trj", "replay.html"):
            self.assertTrue((self.out / name).is_file(), name)

    def test_replay_shows_map_regions_and_robot(self):
        from tests.test_visualization import _chromium, blue_body_pixels, screenshot
        chromium = _chromium()
        if chromium is None:
            self.skipTest("chromium is not installed (apt-get install chromium)")
        img = screenshot(self.out / "replay.html", self.out / "shot.png", 300, chromium)
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        green = int(np.count_nonzero((g > 0.5) & (g - r > 0.25) & (g - b > 0.2)))
        wall = int(np.count_nonzero((np.abs(r - 0.55) < 0.12) & (np.abs(g - 0.50) < 0.12)
                                    & (np.abs(b - 0.45) < 0.12) & (r > b + 0.03)))
        self.assertGreater(blue_body_pixels(img), 300, "robot")
        self.assertGreater(green, 100, "region outlines")
        self.assertGreater(wall, 1000, "walls")


class MapRunsTest(unittest.TestCase):
    """The shelf aisle and the cluttered room driven on the EKF: collision free
    (the true footprint, lean included), upright, at the goal."""

    def test_every_other_map_on_the_ekf(self):
        from cmd_drake.runner import run_scenario
        for name in ("shelf_aisle", "cluttered_room"):
            with self.subTest(map=name):
                s = run_scenario(_scenario(name)).summary
                self.assertTrue(s["upright"])
                self.assertTrue(s["collision_free"])
                self.assertGreater(s["min_clearance_m"], 0.01)
                self.assertLess(s["rms_position_error_m"], 0.02)
                self.assertTrue(s["success"])


class ScenariosTravelTest(unittest.TestCase):
    """The navigation scenarios run from any folder, by path and by bundled
    name, and summary.json says how the regions were obtained."""

    def test_run_by_path_and_by_name_from_another_folder(self):
        from cmd_drake.scenarios_index import resolve_scenario
        from tests.test_packaging import cwd, run_cli
        with tempfile.TemporaryDirectory() as d, cwd(d):
            # a bare stem names the same file as its navigation/ name (run below)
            self.assertEqual(resolve_scenario("corridor_door"),
                             resolve_scenario("navigation/corridor_door"))
            for k, arg in enumerate((str(SCENARIOS / "corridor_door.yaml"),
                                     "navigation/corridor_door")):
                with self.subTest(scenario=arg):
                    status, _, err = run_cli("run", arg, "--duration", "0.2", "--out", f"o{k}",
                                             "--no-plots", "--no-replay", "--no-mcap")
                    self.assertEqual(status, 0, err)
                    s = json.loads((Path(d) / f"o{k}" / "summary.json").read_text())
                    self.assertEqual(Path(s["map"]), (MAPS / "corridor_door.yaml").resolve())
                    self.assertTrue(s["regions_cached"])   # the shipped cache, not recomputed
                    self.assertLess(s["regions_time_s"], 1.0)

    def test_map_and_regions_dir_relative_to_the_scenario_file(self):
        from cmd_drake.scenario import load_scenario
        from tests.test_packaging import cwd
        with tempfile.TemporaryDirectory() as d:
            d = Path(d).resolve()
            (d / "scen").mkdir()
            (d / "scen" / "s.yaml").write_text(
                (SCENARIOS / "corridor_door.yaml").read_text().replace(
                    "map: ../maps/corridor_door.yaml",
                    f"map: {MAPS / 'corridor_door.yaml'}\n  regions_dir: cache"))
            with cwd(d):
                s = load_scenario(Path("scen") / "s.yaml")
            self.assertEqual(s.reference.map, str(MAPS / "corridor_door.yaml"))   # absolute: kept
            self.assertEqual(s.reference.regions_dir, str(d / "scen" / "cache"))

    def test_scenarios_lists_them(self):
        from tests.test_packaging import run_cli
        status, out, _ = run_cli("scenarios")
        self.assertEqual(status, 0)
        for name in NAMES:
            with self.subTest(scenario=name):
                row = [line for line in out.splitlines()
                       if line.split()[:1] == [f"navigation/{name}"]]
                self.assertEqual(len(row), 1, out)

    def test_regions_cached_and_time_say_what_happened(self):
        """A first ``cmd-drake navigate`` on a fresh map computes the regions
        (``regions_cached`` false, their CPU time); the second reads them."""
        from tests.test_packaging import run_cli
        with tempfile.TemporaryDirectory() as d:
            mp = Path(d) / "tiny.yaml"
            mp.write_text("bounds: [0.0, 0.0, 1.6, 0.8]\nboxes: []\n")
            runs = []
            for k in range(2):
                out = Path(d) / f"out{k}"
                status, _, err = run_cli("navigate", str(mp), "--start", "0.4,0.4,0",
                                         "--goal", "1.2,0.4,0", "--out", str(out),
                                         "--estimator", "none",   # the regions are the point
                                         "--no-plots", "--no-replay", "--no-mcap")
                self.assertEqual(status, 0, err)
                runs.append(json.loads((out / "summary.json").read_text()))
            cold, warm = runs
            self.assertFalse(cold["regions_cached"])
            self.assertGreater(cold["regions_time_s"], 0.5)   # IRIS-ZO: seconds of CPU
            self.assertEqual(len(list((Path(d) / "cache").glob("tiny.*.regions.yaml"))), 1)
            self.assertTrue(warm["regions_cached"])
            self.assertGreater(warm["regions_time_s"], 0.0)   # reading the file
            self.assertLess(warm["regions_time_s"], 0.2 * cold["regions_time_s"])
            self.assertEqual(warm["n_regions"], cold["n_regions"])


class NavigateCommandTest(unittest.TestCase):

    def _run(self, *argv):
        import contextlib
        import io

        from cmd_drake.cli import main
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(list(argv))
        return code, err.getvalue()

    def test_bad_input_is_one_line(self):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "out"
            code, err = self._run("navigate", str(MAPS / "corridor_door.yaml"), "--start",
                                  "0.8,0.6", "--goal", "4.2,0.6,0", "--out", str(out))
            self.assertEqual(code, 2)
            self.assertIn("--start", err)
            code, err = self._run("navigate", str(MAPS / "corridor_door.yaml"), "--start",
                                  "0.8,0.6,0", "--goal", "2.5,0.1,0", "--out", str(out))
            self.assertEqual(code, 2)
            self.assertEqual(err.count("\n"), 1)
            self.assertIn("not in the free space", err)
            self.assertFalse(out.exists())
            code, err = self._run("navigate", str(Path(d) / "none.yaml"), "--start", "0,0,0",
                                  "--goal", "1,1,0", "--out", str(out))
            self.assertEqual(code, 2)
            self.assertIn("no such map file", err)


class GeneratedDoorTest(unittest.TestCase):
    """A 3 m x 2 m map nobody tuned the planner for: a wall along x at y = 1
    with one 0.22 m door (the footprint is 0.334 m along its wheel axis, so it
    passes only with that axis across the wall), planned cold from no regions
    (grown for the query: seeded at start and goal, then along the passability
    oracle's path) into a temporary region cache shared by the tests."""

    START, GOAL = [0.8, 0.5, math.pi / 2], [2.2, 1.5, math.pi / 2]

    @classmethod
    def setUpClass(cls):
        from cmd_drake.config.map_plan import MapPlanReference
        from cmd_drake.navigation.generate import Door, Wall, build_map
        cls.tmp = tempfile.TemporaryDirectory()
        d = Path(cls.tmp.name)
        wall = Wall((0.0, 1.0), (3.0, 1.0), 0.1, [Door(1.9, 0.22)])
        cls.map_file = build_map(3.0, 2.0, 0.02, [wall], name="door22").write(d)
        cls.reference = MapPlanReference(map=str(cls.map_file), start=cls.START, goal=cls.GOAL,
                                         regions_dir=str(d / "cache"))
        cls.ref = cls.reference.trajectory()

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_planned_through_the_door_collision_free(self):
        from cmd_drake.navigation.oracle import check_path
        info = self.ref.planning
        self.assertFalse(info["regions_cached"])
        self.assertLessEqual(info["n_regions"], RegionSettings().max_regions)
        omap = self.reference.occupancy_map()
        self.assertEqual(check_path(omap, info["gcs"].vertices), 0)
        self.assertEqual(check_path(omap, self.ref.states[::10, :3]), 0)
        np.testing.assert_allclose(self.ref.states[-1, :3], self.GOAL, atol=1e-9)
        y, phi = self.ref.states[:, 1], self.ref.states[:, 2]
        at_door = np.abs(y - 1.0) < 0.03
        self.assertTrue(at_door.any())
        # the wheel axis (body x, 0.334 m) across the wall, along y: phi near pi/2 (mod pi)
        turned = np.abs(np.angle(np.exp(2j * (phi[at_door] - math.pi / 2)))) / 2
        self.assertLess(float(turned.max()), 0.25)

    def test_cached_regions_serve_the_next_query(self):
        from cmd_drake.config.map_plan import MapPlanReference
        ref = MapPlanReference(map=str(self.map_file), start=[0.5, 0.4, 0.0],
                               goal=[2.5, 1.6, 0.0], regions_dir=self.reference.regions_dir)
        space = ref.free_space()
        self.assertEqual(len(list(Path(ref.regions_dir).glob("door22.*.regions.yaml"))), 1)
        self.assertGreaterEqual(len(space.regions), self.ref.planning["n_regions"])
        ref.trajectory()   # plans (raises otherwise)

    def test_collision_free_pose_outside_the_regions_is_said_so(self):
        from cmd_drake.navigation.query import outside_message
        omap = self.reference.occupancy_map()
        regions = self.ref.planning["space"].regions
        far = [r for r in regions if not r.PointInSet(self.GOAL, 1e-7)]
        msg = outside_message(omap, far[:1], self.GOAL, "goal")
        self.assertRegex(msg, r"^goal: \(2.2, 1.5, 1.5708\) is collision-free but in none of "
                              r"the 1 free-space regions; they stop [0-9.]+ m away")
        self.assertNotIn("\n", msg)
        self.assertIsNone(outside_message(omap, regions, self.GOAL, "goal"))
        self.assertIn("in collision", outside_message(omap, regions, [1.0, 1.0, 0.0], "goal"))

    def test_impassable_door_names_the_bottleneck(self):
        from cmd_drake.config.map_plan import MapPlanReference
        from cmd_drake.navigation.generate import Door, Wall, build_map
        from cmd_drake.planning.gcs import NoPathError
        d = Path(self.tmp.name) / "narrow"
        wall = Wall((0.0, 1.0), (3.0, 1.0), 0.1, [Door(1.9, 0.12)])
        mp = build_map(3.0, 2.0, 0.02, [wall], name="door12").write(d)
        ref = MapPlanReference(map=str(mp), start=self.START, goal=self.GOAL,
                               regions_dir=str(d / "cache"))
        with self.assertRaisesRegex(NoPathError, r"no collision-free path .* narrowest place "
                                                 r"between them is at \(1\.[89]\d, [01]\.\d\d\), "
                                                 r"0\.1[0-9]* m wide") as cm:
            ref.trajectory()
        self.assertNotIn("\n", str(cm.exception))
        # `cmd-drake navigate` says the same in one line and draws it in regions.png
        import contextlib
        import io

        import matplotlib.image as mpimg

        from cmd_drake.cli import main
        out = d / "out"
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["navigate", str(mp), "--start", ",".join(map(str, self.START)),
                         "--goal", ",".join(map(str, self.GOAL)), "--out", str(out)])
        self.assertEqual(code, 2)
        self.assertEqual(err.getvalue().count("\n"), 1)
        self.assertRegex(err.getvalue(), r"narrowest place .* \(drawn in .*regions\.png\)")
        self.assertEqual(sorted(p.name for p in out.iterdir()), ["regions.png"])
        img = mpimg.imread(out / "regions.png")[..., :3]
        red = (img[..., 0] > 0.8) & (img[..., 1] < 0.3) & (img[..., 2] < 0.3)
        self.assertGreater(int(red.sum()), 50)   # the bottleneck's ring


if __name__ == "__main__":
    unittest.main()
