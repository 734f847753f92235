"""The wiring layer (`cmd_drake.diagram`) and the config registry: one build, one
simulate, a diagram Drake's own Simulator and Monte Carlo tools can drive."""

import math
import unittest
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import RandomSimulation, Simulator

from cmd_drake.config import CONTROLLERS, REFERENCES, ControllerConfig, ReferenceConfig, register_controller
from cmd_drake.config.registry import ControllerConfigBase
from cmd_drake.diagram import build, make_simulator, simulate
from cmd_drake.results import held_samples
from cmd_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"


class RegistryTest(unittest.TestCase):

    def test_every_registered_config_satisfies_its_protocol(self):
        self.assertGreaterEqual(set(CONTROLLERS), {"lqr", "velocity_lqr", "body_velocity",
                                                   "inertial_velocity", "backstepping_position",
                                                   "tvlqr", "mpc", "pfl"})
        self.assertGreaterEqual(set(REFERENCES), {"setpoint", "velocity", "waypoints",
                                                  "trajectory", "random_drive", "square_wave"})
        for name, cls in CONTROLLERS.items():
            with self.subTest(controller=name):
                self.assertIsInstance(cls(), ControllerConfig)
                self.assertEqual(cls().type, name)
        for name, cls in REFERENCES.items():
            with self.subTest(reference=name):
                self.assertIsInstance(cls(), ReferenceConfig)
                self.assertEqual(cls().type, name)

    def test_a_config_without_the_hooks_cannot_register(self):
        with self.assertRaisesRegex(TypeError, r"lacks .*make_controller"):
            @register_controller("broken")
            @dataclass
            class Broken:
                type: str = "broken"

                def validate(self, where):
                    pass
        self.assertNotIn("broken", CONTROLLERS)

    def test_a_type_name_is_registered_once(self):
        with self.assertRaisesRegex(TypeError, r"'lqr' is already registered"):
            @register_controller("lqr")
            @dataclass
            class Other(ControllerConfigBase):
                type: str = "lqr"
                rate_hz: float = 1.0

                def validate(self, where):
                    pass

                def make_controller(self, params, reference):
                    return None, {}


class BuildTest(unittest.TestCase):

    def test_built_diagram_fields_have_their_declared_types(self):
        import dataclasses
        import typing

        from pydrake.geometry import MeshcatVisualizer

        import cmd_drake.diagram as wiring
        from cmd_drake.config.ekf import EkfEstimator
        from cmd_drake.signal_logs import LogBook, SignalLog
        hints = typing.get_type_hints(wiring.BuiltDiagram, dict(
            vars(wiring), EkfEstimator=EkfEstimator, LogBook=LogBook, SignalLog=SignalLog,
            MeshcatVisualizer=MeshcatVisualizer))
        self.assertNotIn(object, hints.values())
        built = build(load_scenario(DIAGRAMS / "balance_ekf.yaml").replace(duration=0.1))
        for f in dataclasses.fields(built):
            value, hint = getattr(built, f.name), hints[f.name]
            with self.subTest(field=f.name):
                if typing.get_origin(hint) is typing.Union:      # Optional[X]
                    hint = typing.get_args(hint)[0]
                    if value is None:
                        continue
                if typing.get_origin(hint) is dict:
                    self.assertTrue(all(isinstance(v, typing.get_args(hint)[1])
                                        for v in value.values()))
                    hint = dict
                self.assertIsInstance(value, hint)
        self.assertIsNotNone(built.estimation)

    def test_build_returns_a_plain_drake_diagram(self):
        s = load_scenario(DIAGRAMS / "balance.yaml").replace(duration=1.0)
        built = build(s)
        names = {built.diagram.GetSubsystemByName(n).get_name()
                 for n in ("cmd_plant", "lqr_controller", "reference", "logs",
                           "logs_500hz")}
        self.assertEqual(len(names), 5)
        # Drake's own Simulator on the default context starts at the scenario's
        # initial state (the plant's default state) and gives simulate()'s run.
        simulator = Simulator(built.diagram)
        simulator.get_mutable_integrator().set_maximum_step_size(0.002)
        simulator.get_mutable_integrator().set_fixed_step_mode(True)
        simulator.AdvanceTo(1.0)
        x_plain = built.plant.get_state_output_port().Eval(
            built.plant.GetMyContextFromRoot(simulator.get_context()))
        r = simulate(build(s))
        np.testing.assert_allclose(x_plain, r.summary["final_state"], rtol=0, atol=1e-12)

    def test_random_simulation_drives_any_scenario(self):
        built = build(load_scenario(DIAGRAMS / "balance.yaml").replace(duration=1.0))

        def final_y(system, context):
            return float(built.plant.get_state_output_port().Eval(
                built.plant.GetMyContextFromRoot(context))[1])

        y = RandomSimulation(lambda g: make_simulator(built, g), final_y, 1.0,
                             RandomGenerator(3))
        self.assertAlmostEqual(y, simulate(built, duration=1.0).states[-1, 1], delta=1e-12)

    def test_held_samples(self):
        logged = np.arange(5.0)[:, None]
        np.testing.assert_array_equal(held_samples(logged), logged[1:])

    def test_same_seed_same_summary(self):
        s = load_scenario(DIAGRAMS / "balance.yaml").replace(duration=0.5)
        a, b = simulate(build(s), seed=7).summary, simulate(build(s), seed=7).summary
        for key in ("final_state", "max_abs_tau_Nm", "rms_position_error_m"):
            self.assertEqual(a[key], b[key])
        self.assertEqual(a["random_seed"], 7)

    def test_fall_monitor_stops_the_run(self):
        s = load_scenario(DIAGRAMS / "balance_aggressive.yaml")
        r = simulate(build(s))
        self.assertTrue(r.fell)
        self.assertFalse(r.summary["upright"])
        self.assertLess(r.summary["fell_at_s"], s.duration)
        self.assertGreater(abs(r.states[-1, 3]), s.upright_limit_rad)
        self.assertTrue(math.isclose(r.times[-1], r.summary["fell_at_s"]))


if __name__ == "__main__":
    unittest.main()
