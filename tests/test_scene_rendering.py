"""The runs draw the robot and the walls on SceneGraph + Drake's MeshcatVisualizer.

`cmd_drake.visualization.scene.add_scene_visualizer` (a never-stepped MultibodyPlant of the
model file, `CmdModelPositions`, ``MultibodyPositionToGeometryPose``,
``SceneGraph``, ``MeshcatVisualizer``), the camera framed from the run
(`frame_camera`), and the replay rendered in headless chromium.
"""

import math
import tempfile
import unittest
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from cmd_drake.diagram import build
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.params import CmdParameters
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.model_positions import CmdModelPositions
from tests.test_visualization import _chromium, blue_body_pixels, html_commands, meshcat, screenshot

ROOT = Path(__file__).resolve().parents[1]


def _tracks(html: str) -> dict:
    anims = [c for c in html_commands(html) if isinstance(c, dict)
             and c.get("type") == "set_animation"]
    return {a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]}
            for a in anims[0]["animations"]}


class ModelPositionsTest(unittest.TestCase):

    def test_state_to_positions_and_integrated_wheels(self):
        p = CmdParameters.prototype()
        index = {"x": 0, "y": 1, "phi": 2, "lean": 3, "wheels": [4, 5, 6, 7]}
        system = CmdModelPositions(p, 8, index, period=0.01)
        context = system.CreateDefaultContext()
        x = np.array([0.3, -0.2, 0.4, 0.05, 0.2, 0.1, 0.3, 0.0])
        system.get_state_input_port().FixValue(context, x)
        q = system.get_output_port().Eval(context)
        np.testing.assert_allclose(q[:4], x[:4])
        np.testing.assert_allclose(q[4:], 0.0)
        sim = Simulator(system, context)    # no wheel_angles input: integrated
        sim.AdvanceTo(1.0)
        q = system.get_output_port().Eval(sim.get_context())
        np.testing.assert_allclose(q[4:], CmdKinematics(p).wheel_rates(x[4:]) * 1.0, rtol=0.02)
        system.get_wheel_angles_input_port().FixValue(context, [1.0, 2.0, 3.0, 4.0])
        np.testing.assert_allclose(system.get_output_port().Eval(context)[4:], [1, 2, 3, 4])


class SceneRenderingTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.scenario = load_scenario(ROOT / "diagrams" / "gap_navigation.yaml")
        cls.tmp = tempfile.TemporaryDirectory()
        cls.out = Path(cls.tmp.name)
        cls.mc = meshcat()
        cls.mc.Delete()
        cls.result = run_scenario(cls.scenario, out_dir=cls.out, meshcat=cls.mc, plots=False)
        cls.html = (cls.out / "replay.html").read_text()

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_no_visualizer_without_meshcat(self):
        names = {s.get_name() for s in build(self.scenario).diagram.GetSystems()}
        self.assertNotIn("scene_graph", names)
        self.assertNotIn("model_positions", names)
        names = {s.get_name() for s in build(self.scenario, meshcat=self.mc).diagram.GetSystems()}
        self.assertTrue({"scene_graph", "model_positions", "model_geometry_pose"} <= names)

    def test_replay_moves_the_model_file_frames(self):
        tracks = _tracks(self.html)
        p = self.scenario.plant
        for link in ["yaw", "body"] + [f"wheel_{i}" for i in range(p.n_w)]:
            self.assertIn(f"/drake/visualizer/cmd/{link}", tracks)
        x_end = self.result.states[-1]
        pos = tracks["/drake/visualizer/cmd/yaw"][".position"]
        self.assertEqual(pos[0]["time"], 0)
        np.testing.assert_allclose(pos[0]["value"], [*self.scenario.initial_state[:2], 0.0],
                                   atol=1e-9)
        np.testing.assert_allclose(pos[-1]["value"], [x_end[0], x_end[1], 0.0], atol=5e-3)
        body = tracks["/drake/visualizer/cmd/body"][".position"][-1]["value"]
        np.testing.assert_allclose(body, [x_end[0], x_end[1], p.r_w], atol=5e-3)
        # the walls are SceneGraph geometry (not hand-drawn), the trail is still drawn
        objects = [c["path"] for c in html_commands(self.html)
                   if isinstance(c, dict) and c.get("type") == "set_object"]
        walls = [o for o in objects if o.startswith("/drake/visualizer/walls/")]
        self.assertEqual(len(walls), len(self.scenario.reference.walls))
        self.assertFalse([o for o in objects if o.startswith("/drake/cmd/walls")])
        self.assertIn("/drake/cmd/trail/seg_00000", objects)

    def test_camera_frames_the_run(self):
        cams = [c for c in html_commands(self.html) if isinstance(c, dict)
                and c.get("path") == "/Cameras/default/rotated/<object>"
                and c.get("property") == "position"]
        self.assertTrue(cams)
        # three.js is y-up: Drake (x, y, z) is (x, z, -y)
        cx, cz, my = cams[-1]["value"]
        camera = np.array([cx, -my, cz])
        xy = np.vstack([np.asarray(self.scenario.initial_state[:2]), self.result.states[:, :2]])
        centre = 0.5 * (xy.min(axis=0) + xy.max(axis=0))
        span = float(np.max(xy.max(axis=0) - xy.min(axis=0)))
        d = np.linalg.norm(camera - np.array([*centre, 0.12]))
        self.assertLess(d, 0.9 * max(span, 0.5) + 0.46)
        self.assertGreater(camera[2], 0.1)

    def test_replay_renders_the_robot_large(self):
        chromium = _chromium()
        if chromium is None:
            self.skipTest("chromium is not installed (apt-get install chromium)")
        img = screenshot(self.out / "replay.html", self.out / "shot.png", 300, chromium)
        # the robot's blue body covers a good part of the 800 x 600 picture
        self.assertGreater(blue_body_pixels(img), 4000)
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        wall = int(np.count_nonzero((np.abs(r - 0.55) < 0.12) & (np.abs(g - 0.50) < 0.12)
                                    & (np.abs(b - 0.45) < 0.12) & (r > b + 0.03)))
        self.assertGreater(wall, 3000, "walls")
        self.assertTrue(math.isfinite(float(img.mean())))


if __name__ == "__main__":
    unittest.main()
