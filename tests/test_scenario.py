"""Scenario YAML -> typed dataclasses, and the one-line errors of bad files."""

import dataclasses
import math
import tempfile
import textwrap
import unittest
from pathlib import Path

import numpy as np

from cmd_drake import CmdParameters
from cmd_drake.config import CONTROLLERS
from cmd_drake.config.lqr import LqrControllerConfig
from cmd_drake.config.references import SetpointReference
from cmd_drake.errors import ScenarioError
from cmd_drake.scenario import (
    Scenario,
    default_simulator_config,
    load_scenario,
    override_scenario,
)

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"

MINIMAL = "name: t\nduration: 1.0\ncontroller: {type: lqr}\n"


class BalanceYamlTest(unittest.TestCase):

    def test_balance_yaml(self):
        s = load_scenario(DIAGRAMS / "balance.yaml")
        self.assertEqual(s.name, "balance")
        self.assertEqual(s.duration, 10.0)
        self.assertEqual(s.initial_state, [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0])
        self.assertIsInstance(s.controller, LqrControllerConfig)
        self.assertEqual(s.controller.Q, [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1])
        self.assertEqual(s.controller.R, 5.0)
        self.assertEqual(s.controller.rate_hz, 500.0)
        self.assertEqual(s.torque_limit, 0.1)
        self.assertIsInstance(s.reference, SetpointReference)
        self.assertEqual(s.reference.target, [0.0, 1.0, 0.0])
        self.assertEqual(s.upright_limit_rad, math.pi / 2)
        self.assertIsNone(s.estimator)
        self.assertEqual(s.plant, CmdParameters.prototype())

    def test_every_yaml_in_diagrams_loads(self):
        files = sorted(DIAGRAMS.glob("*.yaml"))
        self.assertGreaterEqual(len(files), 2)
        for f in files:
            with self.subTest(file=f.name):
                self.assertEqual(load_scenario(f).name, f.stem)

    def test_defaults(self):
        s = load_scenario(text=MINIMAL)
        self.assertEqual(s.plant, CmdParameters.prototype())
        self.assertEqual(s.initial_state, [0.0] * 8)
        self.assertIsNone(s.reference)
        self.assertEqual(s.upright_limit_rad, math.pi / 2)
        self.assertEqual(s.controller, LqrControllerConfig())
        self.assertIsNone(s.simulator)
        config = s.simulator_config()   # fixed-step RK3 at the control period
        self.assertEqual(config.integration_scheme, "runge_kutta3")
        self.assertFalse(config.use_error_control)
        self.assertEqual(config.max_step_size, 1.0 / s.controller.rate_hz)
        self.assertEqual(config.target_realtime_rate, 0.0)
        self.assertEqual(s.random_seed, 0)

    def test_simulator_section_is_drakes_config(self):
        from pydrake.systems.analysis import SimulatorConfig
        s = load_scenario(text=MINIMAL + "simulator: {accuracy: 1e-8, use_error_control: true}\n")
        self.assertIsInstance(s.simulator, SimulatorConfig)
        self.assertEqual(s.simulator.accuracy, 1e-8)
        self.assertTrue(s.simulator.use_error_control)
        # the fields not given keep the scenario defaults (not Drake's 0.01 s step)
        self.assertEqual(s.simulator.max_step_size, default_simulator_config(0.002).max_step_size)

    def test_plant_fields_override_the_prototype(self):
        s = load_scenario(text=MINIMAL + "plant: {m_p: 3.0, motor: {controller_current_limit: 4.0}}\n")
        self.assertEqual(s.plant.m_p, 3.0)
        self.assertEqual(s.plant.motor.controller_current_limit, 4.0)
        self.assertEqual(s.plant.r_w, CmdParameters.prototype().r_w)

    def test_delayed_step_reference_source(self):
        s = load_scenario(text=MINIMAL + "reference: {type: setpoint, target: [1, 2, 0.5], time_s: 0.5}\n")
        src = s.reference.make_source()
        ctx = src.CreateDefaultContext()
        for t, expected in [(0.0, np.zeros(8)), (0.49, np.zeros(8)),
                            (0.5, [1, 2, 0.5, 0, 0, 0, 0, 0]), (3.0, [1, 2, 0.5, 0, 0, 0, 0, 0])]:
            ctx.SetTime(t)
            np.testing.assert_array_equal(src.get_output_port().Eval(ctx), expected)

    def test_python_construction_validates(self):
        with self.assertRaisesRegex(ScenarioError, r"^duration: must be positive"):
            Scenario(name="a", duration=-1.0, controller=LqrControllerConfig())
        s = Scenario(name="a", duration=1.0, controller=LqrControllerConfig())
        with self.assertRaisesRegex(ScenarioError, r"^initial_state: needs 8"):
            s.replace(initial_state=[0.0])

    def test_registry_has_lqr(self):
        self.assertIs(CONTROLLERS["lqr"], LqrControllerConfig)


class ModelMismatchTest(unittest.TestCase):
    """``model:``: what controller, planner and filter assume, over the plant's
    parameters (parameter mismatch); the plant, sensors and motors stay physics."""

    def test_model_fields_over_the_plant(self):
        s = load_scenario(text=MINIMAL + "plant: {m_p: 3.0}\nmodel: {h_p: 0.1}\n")
        self.assertEqual(s.model.m_p, 3.0)          # the plant's value, not the prototype's
        self.assertEqual(s.model.h_p, 0.1)
        self.assertEqual(s.plant.h_p, CmdParameters.prototype().h_p)
        self.assertIsNone(load_scenario(text=MINIMAL).model)
        with self.assertRaisesRegex(ScenarioError, r"model.m_p: must be positive"):
            load_scenario(text=MINIMAL + "model: {m_p: -1}\n")

    def test_the_controller_designs_on_the_model(self):
        from cmd_drake.diagram import build, simulate
        base = load_scenario(DIAGRAMS / "balance.yaml").replace(duration=2.0)
        exact = build(base)
        wrong = build(override_scenario(base, ["model.h_p=0.11", "model.m_p=3.1"]))
        self.assertFalse(np.allclose(exact.controller.K, wrong.controller.K))
        self.assertEqual(wrong.plant.params, base.plant)          # the physics unchanged
        a, b = simulate(exact), simulate(wrong)
        self.assertTrue(b.summary["upright"])                      # robust to this mismatch
        self.assertFalse(np.allclose(a.states, b.states))


class OverrideTest(unittest.TestCase):
    """``--set KEY=VALUE`` / ``--scenario-text``: typed and checked like the file."""

    def test_set_and_scenario_text(self):
        s = load_scenario(DIAGRAMS / "balance.yaml",
                          overrides=["controller.R=10", "duration=3", "simulator.accuracy=1e-8"],
                          scenario_text="{reference: {target: [0, 2, 0]}}")
        self.assertEqual(s.controller.R, 10.0)
        self.assertEqual(s.duration, 3.0)
        self.assertEqual(s.simulator.accuracy, 1e-8)
        self.assertEqual(s.reference.target, [0.0, 2.0, 0.0])
        self.assertEqual(s.controller.Q, [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1])

    def test_override_an_existing_scenario(self):
        s = load_scenario(DIAGRAMS / "balance.yaml")
        t = override_scenario(s, ["controller.R=7", "estimator=ekf", "random_seed=4"])
        self.assertEqual((t.controller.R, t.estimator.type, t.random_seed), (7.0, "ekf", 4))
        u = override_scenario(t, ["estimator.rate_hz=500"])     # over the scenario's own EKF
        self.assertEqual((u.estimator.rate_hz, u.random_seed), (500.0, 4))
        self.assertIsNone(override_scenario(u, ["estimator=none"]).estimator)
        self.assertEqual(s.controller.R, 5.0)            # the original is unchanged
        self.assertEqual(override_scenario(s, []), s)

    def test_one_typed_load_a_section(self):
        """Each section is one ``yaml_load_typed`` call on its dataclass: the
        controller, reference and estimator, the plain fields together (plant,
        actuators among them) and the simulator; an override loads only what it sets."""
        from unittest import mock

        import pydrake.common.yaml as drake_yaml
        calls = []
        real = drake_yaml.yaml_load_typed

        def counted(**kwargs):
            calls.append(kwargs["schema"].__name__)
            return real(**kwargs)

        with mock.patch.object(drake_yaml, "yaml_load_typed", counted):
            s = load_scenario(DIAGRAMS / "balance_full.yaml")
            self.assertEqual(sorted(calls), sorted([
                "LqrControllerConfig", "SetpointReference", "EkfEstimatorConfig",
                "_PlainFields", "SimulatorConfig"]))
            calls.clear()
            override_scenario(s, ["controller.R=7", "estimator.filter.r_encoder=2e-6"])
            self.assertEqual(sorted(calls), ["EkfEstimatorConfig", "LqrControllerConfig"])

    def test_one_estimator_field(self):
        """The estimator is one field holding its registered config: the word
        ``ekf`` keeps a scenario's own EKF, a mapping loads over it."""
        from cmd_drake.config import ESTIMATORS, EstimatorConfig
        s = load_scenario(DIAGRAMS / "balance_ekf.yaml")
        self.assertIsInstance(s.estimator, ESTIMATORS["ekf"])
        self.assertIsInstance(s.estimator, EstimatorConfig)
        self.assertEqual(s.estimator.calibrated, "fitted")
        self.assertIs(override_scenario(s, ["estimator=ekf"]).estimator, s.estimator)
        t = override_scenario(s, ["estimator.filter.r_encoder=2e-6"])
        self.assertEqual((t.estimator.filter.r_encoder, t.estimator.calibrated), (2e-6, "fitted"))
        fresh = load_scenario(DIAGRAMS / "balance_ekf.yaml", overrides=["estimator=ekf"])
        self.assertEqual(fresh.estimator, ESTIMATORS["ekf"]())   # the bare type: its defaults
        self.assertEqual(t.update_rates()["estimator.rate_hz"], 1000.0)
        self.assertNotIn("estimator.rate_hz", t.replace(estimator=None).update_rates())
        with self.assertRaisesRegex(ScenarioError, r"^estimator: must be one of the estimator "
                                                   r"configs \(ekf\), got str$"):
            s.replace(estimator="ekf")
        self.assertNotIn("ekf", {f.name for f in dataclasses.fields(Scenario)})

    def test_bad_overrides(self):
        for overrides, regex in [(['controller.R="5"'], r"controller.R: must be a number"),
                                 (["controller.R=-1"], r"controller.R: must be positive"),
                                 (["nope=1"], r"nope: unknown field"),
                                 (["controller.gain=1"], r"controller.gain: unknown field"),
                                 (["R"], r"--set 'R': expected KEY=VALUE"),
                                 (["duration.x=1"], r"duration is not a mapping")]:
            with self.subTest(overrides=overrides):
                with self.assertRaisesRegex(ScenarioError, regex) as cm:
                    load_scenario(DIAGRAMS / "balance.yaml", overrides=overrides)
                self.assertNotIn("\n", str(cm.exception))


class ScenarioErrorTest(unittest.TestCase):
    """Each bad input raises ScenarioError with one line naming the field."""

    CASES = [
        # (yaml text, regex the message must match)
        ("duration: 1.0\ncontroller: {type: lqr}\n", r"name: missing required field"),
        ("name: t\ncontroller: {type: lqr}\n", r"duration: missing required field"),
        ("name: t\nduration: 1\n", r"controller: missing required field"),
        (MINIMAL + "colour: red\n", r"colour: unknown field"),
        ("name: t\nduration: 1\ncontroller: {type: pid}\n", r"controller.type: unknown controller 'pid'"),
        ("name: t\nduration: 1\ncontroller: {Q: [1,1,1,1,1,1,1,1]}\n", r"controller.type: missing"),
        ("name: t\nduration: 1\ncontroller: {type: lqr, gain: 3}\n", r"controller.gain: unknown field"),
        ("name: t\nduration: 1\ncontroller: {type: lqr, Q: [1, 2]}\n", r"controller.Q: needs 8 numbers"),
        ("name: t\nduration: 1\ncontroller: {type: lqr, R: -5}\n", r"controller.R: must be positive"),
        ("name: t\nduration: 1\ncontroller: {type: lqr, R: abc}\n", r"controller.R: "),
        ("name: t\nduration: 1\ncontroller: {type: lqr, rate_hz: [1]}\n", r"controller.rate_hz: "),
        ("name: t\nduration: 1\ncontroller: {type: lqr, torque_limit: .nan}\n",
         r"controller.torque_limit: must be a finite number"),
        ("name: t\nduration: 1\ncontroller: lqr\n", r"controller: must be a mapping"),
        ("name: t\nduration: -1\ncontroller: {type: lqr}\n", r"duration: must be positive"),
        ("name: t\nduration: soon\ncontroller: {type: lqr}\n", r"duration: "),
        (MINIMAL + "initial_state: [0, 0, 0]\n", r"initial_state: needs 8 numbers"),
        (MINIMAL + "initial_state: [0, 0, 0, 2.0, 0, 0, 0, 0]\n", r"initial_state\[3\]: .*upright_limit"),
        (MINIMAL + "plant: {m_p: -1.0}\n", r"plant.m_p: must be positive"),
        (MINIMAL + "plant: {wheels: 4}\n", r"plant.wheels: unknown field"),
        (MINIMAL + "plant: {alpha: [0.7, -0.7, 0.7]}\n", r"plant.l: has 4 entries"),
        (MINIMAL + "reference: {type: spline}\n", r"reference.type: unknown reference 'spline'"),
        (MINIMAL + "reference: {type: setpoint, target: [1, 2]}\n", r"reference.target: needs 3"),
        (MINIMAL + "estimator: ukf\n", r"estimator: unknown estimator 'ukf'"),
        (MINIMAL + "log_rate_hz: 0\n", r"log_rate_hz: must be positive"),
        (MINIMAL + "simulator: {integration_scheme: euler}\n",
         r"simulator.integration_scheme: unknown integrator 'euler'"),
        (MINIMAL + "simulator: {step: 1}\n", r"simulator.step: unknown field"),
        (MINIMAL + "integrator: {scheme: runge_kutta3}\n",
         r"integrator: not a scenario field: write simulator: \{integration_scheme"),
        (MINIMAL + "realtime_rate: 1\n", r"realtime_rate: not a scenario field: write "
                                         r"simulator: \{target_realtime_rate"),
        (MINIMAL + "ekf: {rate_hz: 500}\n",
         r"ekf: not a scenario field: write the EKF's fields in estimator: \{type: ekf"),
        (MINIMAL + "estimator: {rate_hz: 500}\n", r"estimator.type: missing \(known: ekf\)"),
        (MINIMAL + "estimator: {type: ekf, filter: 5}\n", r"estimator.filter: must be a mapping"),
        (MINIMAL + "estimator: {type: ekf, filter: {gain: 1}}\n",
         r"estimator.filter.gain: unknown field \(known: "),
        (MINIMAL + "random_seed: 2.5\n", r"random_seed: must be an integer, got 2.5"),
        (MINIMAL + "pushes: [{time_s: 1, force: 3}]\n", r"pushes\[0\].force: unknown field"),
        (MINIMAL + "pushes: 3\n", r"pushes: must be a list"),
        ('name: t\nduration: 1\ncontroller: {type: lqr, R: "5"}\n',
         r"controller.R: must be a number, got '5'"),
        ('name: t\nduration: "1"\ncontroller: {type: lqr}\n', r"duration: must be a number"),
        (MINIMAL + 'initial_state: [0, 0, 0, "0.1", 0, 0, 0, 0]\n',
         r"initial_state\[3\]: must be a number"),
        (MINIMAL + "random_seed: -3\n", r"random_seed: must be an integer"),
        ("", r"empty scenario"),
        ("name: a/b\nduration: 1\ncontroller: {type: lqr}\n", r"name: must not contain path"),
        ("- 1\n- 2\n", r"must be a mapping"),
        ("name: [\n", r"not valid YAML"),
    ]

    def test_each_case(self):
        for text, regex in self.CASES:
            with self.subTest(text=text):
                with self.assertRaises(ScenarioError) as cm:
                    load_scenario(text=text)
                msg = str(cm.exception)
                self.assertRegex(msg, regex)
                self.assertNotIn("\n", msg)
                self.assertTrue(msg.startswith("scenario: "), msg)

    def test_missing_file(self):
        with self.assertRaisesRegex(ScenarioError, r"nope.yaml: no such file"):
            load_scenario("nope.yaml")

    def test_directory_binary_and_empty_files(self):
        with tempfile.TemporaryDirectory() as d:
            with self.assertRaisesRegex(ScenarioError, r"^\S+: is a directory, not a scenario"):
                load_scenario(d)
            binary = Path(d) / "b.yaml"
            binary.write_bytes(bytes(range(256)))
            with self.assertRaisesRegex(ScenarioError, r"b.yaml: not a YAML text file"):
                load_scenario(binary)
            latin = Path(d) / "l.yaml"
            latin.write_bytes(b"name: caf\xe9\n")
            with self.assertRaisesRegex(ScenarioError, r"l.yaml: not a UTF-8 text file"):
                load_scenario(latin)
            empty = Path(d) / "e.yaml"
            empty.write_text("")
            with self.assertRaisesRegex(ScenarioError, r"e.yaml: empty scenario"):
                load_scenario(empty)

    def test_file_name_in_message(self):
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "bad.yaml"
            p.write_text(textwrap.dedent("""\
                name: bad
                duration: 1
                controller: {type: nmpc}
                """))
            with self.assertRaisesRegex(ScenarioError, r"bad.yaml: controller.type: unknown"):
                load_scenario(p)


if __name__ == "__main__":
    unittest.main()
