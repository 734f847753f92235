"""The CMD as an SDFormat model file (cmd_drake.model_file): parsed by Drake's
Parser into a MultibodyPlant, joints and dimensions as body_dimensions gives."""

import math
import unittest

import numpy as np
from pydrake.geometry import Box, Cylinder, Role, SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from cmd_drake.errors import ScenarioError
from cmd_drake.model.geometry import N_ROLLERS, body_dimensions, footprint_size
from cmd_drake.model_file import cmd_sdf, footprint_box, obstacles_sdf
from cmd_drake.params import CmdParameters


def _plant(text, obstacles=None):
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    (robot,) = Parser(plant).AddModelsFromString(text, "sdf")
    if obstacles is not None:
        Parser(plant).AddModelsFromString(obstacles, "sdf")
    plant.Finalize()
    return plant, scene_graph, robot


def _shapes(plant, scene_graph, body_name, role):
    inspector = scene_graph.model_inspector()
    ids = inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(
        plant.GetBodyByName(body_name).index()), role)
    return {inspector.GetName(g).split("::")[-1]: inspector.GetShape(g) for g in ids}


class ModelFileTest(unittest.TestCase):

    def test_joints_of_the_drawing_model(self):
        for params in (CmdParameters.prototype(),
                       CmdParameters.prototype(alpha=[0.7, -0.7, 0.7], l=[-0.1, 0.0, 0.1])):
            with self.subTest(n_w=params.n_w):
                plant, _, robot = _plant(cmd_sdf(params))
                # planar (x, y, phi) + lean + one per wheel
                self.assertEqual(plant.num_positions(), 4 + params.n_w)
                planar = plant.GetJointByName("planar")
                self.assertEqual(planar.type_name(), "planar")
                self.assertEqual(planar.num_positions(), 3)
                self.assertEqual(plant.GetJointByName("lean").type_name(), "revolute")
                for i in range(params.n_w):
                    self.assertEqual(plant.GetJointByName(f"spin_{i}").type_name(), "revolute")

    def test_planning_model_has_three_positions(self):
        plant, _, _ = _plant(cmd_sdf(joints="fixed"))
        self.assertEqual(plant.num_positions(), 3)
        with self.assertRaisesRegex(ScenarioError, "joints: must be revolute or fixed"):
            cmd_sdf(joints="ball")

    def test_dimensions_match_body_dimensions(self):
        p = CmdParameters.prototype()
        dims = body_dimensions(p)
        plant, sg, _ = _plant(cmd_sdf(p))
        body = _shapes(plant, sg, "body", Role.kIllustration)
        self.assertIsInstance(body["box"], Box)
        np.testing.assert_allclose([body["box"].width(), body["box"].depth(),
                                    body["box"].height()],
                                   [dims["width"], dims["depth"], dims["height"]], rtol=1e-8)
        self.assertEqual(plant.GetBodyByName("body").default_mass(), p.m_p)
        wheel = _shapes(plant, sg, "wheel_0", Role.kIllustration)
        rollers = [k for k in wheel if k.startswith("roller_")]
        self.assertEqual(len(rollers), N_ROLLERS)
        self.assertAlmostEqual(wheel["roller_1"].radius(), p.r_r)
        rim = _shapes(plant, sg, "wheel_0", Role.kProximity)["rim"]
        self.assertIsInstance(rim, Cylinder)
        self.assertAlmostEqual(rim.radius(), p.r_w)
        self.assertAlmostEqual(rim.length(), dims["wheel_width"])
        # the wheels sit at l_i on the wheel axis, r_w above the ground
        context = plant.CreateDefaultContext()
        for i, l_i in enumerate(p.l):
            X = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(f"wheel_{i}"))
            np.testing.assert_allclose(X.translation(), [l_i, 0.0, p.r_w], atol=1e-12)

    def test_footprint_collision_box(self):
        p = CmdParameters.prototype()
        w, d, h = footprint_size(p)
        plant, sg, _ = _plant(cmd_sdf(p, joints="fixed", margin=0.01, lean_max=0.05))
        box = _shapes(plant, sg, "yaw", Role.kProximity)["footprint"]
        np.testing.assert_allclose([box.width(), box.depth(), box.height()],
                                   [w + 0.02, d + 0.02 + 2 * h * math.sin(0.05), h], rtol=1e-8)
        self.assertEqual(footprint_box(p), (w, d, h))
        with self.assertRaisesRegex(ScenarioError, "margin"):
            footprint_box(p, margin=-1.0)

    def test_footprint_only_leaves_out_the_covered_shapes(self):
        p = CmdParameters.prototype()
        text = cmd_sdf(p, joints="fixed", margin=0.01, lean_max=0.03, footprint_only=True)
        plant, sg, _ = _plant(text)
        self.assertEqual(set(_shapes(plant, sg, "yaw", Role.kProximity)), {"footprint"})
        self.assertEqual(_shapes(plant, sg, "body", Role.kProximity), {})
        self.assertEqual(_shapes(plant, sg, "wheel_0", Role.kProximity), {})
        self.assertIn("box", _shapes(plant, sg, "body", Role.kIllustration))
        # no margin: the wheels reach the footprint's ends (the prototype's wheel is
        # as wide as its radius) and the drawn body box lies inside, so both go;
        # a wheel wider than the footprint's end keeps its shape
        wide = CmdParameters.prototype(l=[-0.2, -0.05, 0.05, 0.3])
        plant, sg, _ = _plant(cmd_sdf(wide, joints="fixed", footprint_only=True))
        kept = [i for i in range(4) if _shapes(plant, sg, f"wheel_{i}", Role.kProximity)]
        w = footprint_size(wide)[0]
        t_w = body_dimensions(wide)["wheel_width"]
        expect = [i for i, l_i in enumerate(wide.l) if abs(l_i) + 0.5 * t_w > 0.5 * w]
        self.assertEqual(kept, expect)
        self.assertTrue(expect)

    def test_footprint_only_checker_answers_the_same(self):
        # the planner's checker (footprint only) against the full model's, among
        # a generated map's boxes, on random poses of which about half collide
        import re

        from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

        from cmd_drake.navigation.generate import generate_map
        g = generate_map(17, 2.0, 1.6, 0.02, n_walls=1, door_width=(0.2, 0.3), oblique=0.5)
        p = CmdParameters.prototype()

        def checker(only):
            rdb = RobotDiagramBuilder(time_step=0.0)
            (robot,) = rdb.parser().AddModelsFromString(
                cmd_sdf(p, joints="fixed", margin=0.01, lean_max=0.03, footprint_only=only),
                "sdf")
            rdb.parser().AddModelsFromString(obstacles_sdf(g.omap.boxes), "sdf")
            rdb.plant().Finalize()
            return SceneGraphCollisionChecker(model=rdb.Build(), robot_model_instances=[robot],
                                              edge_step_size=0.01)

        rng = np.random.default_rng(3)
        x0, y0, x1, y1 = g.omap.bounds
        Q = np.column_stack([rng.uniform(x0, x1, 3000), rng.uniform(y0, y1, 3000),
                             rng.uniform(-math.pi, math.pi, 3000)])
        full = np.asarray(checker(False).CheckConfigsCollisionFree(Q), bool)
        only = np.asarray(checker(True).CheckConfigsCollisionFree(Q), bool)
        self.assertTrue(300 < int(full.sum()) < 2700, int(full.sum()))
        self.assertEqual(int(np.count_nonzero(full != only)), 0)
        # the full model's body and rim shapes really are there to be left out
        self.assertEqual(len(re.findall(r'<collision name="rim">', cmd_sdf(p, joints="fixed"))),
                         p.n_w)

    def test_pose_moves_the_robot(self):
        plant, _, _ = _plant(cmd_sdf())
        context = plant.CreateDefaultContext()
        planar = plant.GetJointByName("planar")
        planar.set_translation(context, [1.0, 2.0])
        planar.set_rotation(context, 0.5)
        X = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("yaw"))
        np.testing.assert_allclose(X.translation(), [1.0, 2.0, 0.0], atol=1e-12)
        self.assertAlmostEqual(X.rotation().ToRollPitchYaw().yaw_angle(), 0.5)

    def test_obstacles(self):
        plant, sg, _ = _plant(cmd_sdf(), obstacles_sdf([((1.0, 0.5), (0.2, 0.4))], height=0.3))
        box = _shapes(plant, sg, "obstacles", Role.kProximity)["box_0"]
        np.testing.assert_allclose([box.width(), box.depth(), box.height()], [0.2, 0.4, 0.3])


if __name__ == "__main__":
    unittest.main()


class NonPhysicalInertiaTest(unittest.TestCase):
    """A robot whose drawn inertias no rigid body can have (a campaign's ±20 %
    draws give 274 of 1000) is simulated as drawn and replayed with the
    nearest physical inertias (`physical_inertias`)."""

    BAD = dict(I_pbx=0.0252, I_pby=0.064)     # I_pby > I_pbx + I_pbz = 0.0523

    def test_the_largest_is_lowered_below_the_sum_of_the_others(self):
        import dataclasses

        from cmd_drake.model.geometry import physical_inertias
        p = CmdParameters.prototype()
        self.assertIs(physical_inertias(p), p)
        bad = dataclasses.replace(p, **self.BAD)
        with self.assertRaisesRegex(ScenarioError, "no bounding cuboid"):
            footprint_size(bad)
        fixed = physical_inertias(bad)
        self.assertAlmostEqual(fixed.I_pby, 0.98 * (0.0252 + p.I_pbz))
        self.assertEqual((fixed.I_pbx, fixed.I_pbz, fixed.m_p), (0.0252, p.I_pbz, p.m_p))
        self.assertTrue(all(v is not None for v in footprint_size(fixed)))

    def test_a_run_of_such_a_robot_writes_its_replay(self):
        import tempfile
        from pathlib import Path

        from cmd_drake.runner import DIAGRAMS, run_scenario
        from cmd_drake.scenario import load_scenario, override_scenario
        s = override_scenario(load_scenario(DIAGRAMS / "balance_ekf.yaml"),
                              [f"plant.{k}={v}" for k, v in self.BAD.items()] + ["duration=0.3"],
                              source="test")
        with tempfile.TemporaryDirectory() as d:
            r = run_scenario(s, out_dir=Path(d), plots=False, mcap=False)
            self.assertTrue((Path(d) / "replay.html").is_file())
        self.assertEqual(r.scenario.plant.I_pby, 0.064)    # simulated as drawn
