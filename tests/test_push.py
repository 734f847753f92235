"""Pushes (issue 11): the disturbance's generalised force against the
point's velocity (power) and the energy balance, both plants under a push,
a zero push changing nothing, and the scenario's ``pushes:`` errors."""

import math
import unittest

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import DiagramBuilder

from cmd_drake.diagram import build, simulate
from cmd_drake.errors import ScenarioError
from cmd_drake.model.disturbance import generalized_force, point_jacobian, point_position
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters
from cmd_drake.runner import DIAGRAMS
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.discrete_plant import DiscreteCmdPlant
from cmd_drake.systems.plant import CmdPlant, CmdPlant_
from cmd_drake.systems.push import Push, push_trajectory

RNG = np.random.default_rng(11)


def _random_case():
    x = np.concatenate([RNG.uniform(-1, 1, 3), RNG.uniform(-0.6, 0.6, 1), RNG.uniform(-1, 1, 4)])
    d = np.array([RNG.uniform(-20, 20), RNG.uniform(-20, 20), RNG.uniform(0, 0.4),
                  RNG.uniform(-2, 2)])
    return x, d


class GeneralizedForceTest(unittest.TestCase):
    """Q = J^T f + e_3 tau_z (cmd_drake.model.disturbance) from first principles."""

    def test_jacobian_is_the_point_velocity_by_finite_differences(self):
        model = CmdModel()
        for _ in range(20):
            x, d = _random_case()
            h = d[2]
            eps = 1e-6
            xdot = model.state_derivative(x, np.zeros(4))
            v_world = (point_position(x[:4] + eps * xdot[:4], h)
                       - point_position(x[:4] - eps * xdot[:4], h)) / (2 * eps)
            c, s = math.cos(x[2]), math.sin(x[2])
            v_yaw = np.array([c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1],
                              v_world[2]])
            np.testing.assert_allclose(point_jacobian(x[3], h) @ x[4:], v_yaw, atol=1e-8)

    def test_power_of_the_push_is_force_dot_point_velocity(self):
        for _ in range(20):
            x, d = _random_case()
            v = x[4:]
            power = np.array([d[0], d[1], 0.0]) @ point_jacobian(x[3], d[2]) @ v + d[3] * v[2]
            self.assertAlmostEqual(float(generalized_force(x[3], d) @ v), power, places=12)

    def test_energy_rate_of_the_pushed_plant(self):
        """dE/dt along the plant's flow = friction + motor + push power."""
        model = CmdModel()
        plant = CmdPlant(wheel_angles=False)
        context = plant.CreateDefaultContext()
        for _ in range(10):
            x, d = _random_case()
            tau = RNG.uniform(-0.1, 0.1, 4)
            plant.get_wheel_torques_input_port().FixValue(context, tau)
            plant.get_disturbance_input_port().FixValue(context, d)
            context.SetContinuousState(x)
            xdot = plant.EvalTimeDerivatives(context).CopyToVector()
            eps = 1e-6
            rate = (model.energy(x + eps * xdot) - model.energy(x - eps * xdot)) / (2 * eps)
            v = x[4:]
            expected = model.friction_power(v) + model.motor_power(v, tau) + \
                float(generalized_force(x[3], d) @ v)
            self.assertAlmostEqual(rate, expected, delta=1e-6 * (1 + abs(expected)))

    def test_scalar_types_agree_and_zero_push_is_bit_identical(self):
        plant = CmdPlant()
        ad = CmdPlant_[AutoDiffXd](CmdParameters.prototype())
        x, d = _random_case()
        tau = RNG.uniform(-0.1, 0.1, 4)
        s = np.concatenate([x, RNG.uniform(-3, 3, 4)])
        ctx, actx = plant.CreateDefaultContext(), ad.CreateDefaultContext()
        for c, p in ((ctx, plant), (actx, ad)):
            p.get_wheel_torques_input_port().FixValue(c, tau)
            c.SetContinuousState(s)
        free = plant.EvalTimeDerivatives(ctx).CopyToVector().copy()
        plant.get_disturbance_input_port().FixValue(ctx, np.array([0.0, 0.0, 0.3, 0.0]))
        np.testing.assert_array_equal(plant.EvalTimeDerivatives(ctx).CopyToVector(), free)
        plant.get_disturbance_input_port().FixValue(ctx, d)
        ad.get_disturbance_input_port().FixValue(actx, [AutoDiffXd(v) for v in d])
        pushed = plant.EvalTimeDerivatives(ctx).CopyToVector()
        generic = [v.value() for v in ad.EvalTimeDerivatives(actx).CopyToVector()]
        np.testing.assert_allclose(pushed, generic, rtol=1e-10, atol=1e-12)
        # dv changes by exactly M^-1 Q
        model = CmdModel()
        dq = np.linalg.solve(model.mass_matrix(x[:4]), generalized_force(x[3], d))
        np.testing.assert_allclose(pushed[4:8] - free[4:8], dq, rtol=1e-9, atol=1e-12)

    def test_discrete_plant_takes_the_push(self):
        """The stepper integrates the held push as the continuous plant does."""
        from pydrake.systems.analysis import Simulator
        x0 = np.array([0.0, 0.0, 0.1, 0.05, 0.1, -0.2, 0.3, 0.0])
        d = np.array([3.0, -5.0, 0.2, 0.4])
        finals = []
        for plant in (CmdPlant(initial_state=x0), DiscreteCmdPlant(period=0.002, initial_state=x0)):
            builder = DiagramBuilder()
            builder.AddSystem(plant)
            diagram = builder.Build()
            sim = Simulator(diagram)
            context = sim.get_mutable_context()
            pc = plant.GetMyContextFromRoot(context)
            plant.get_wheel_torques_input_port().FixValue(pc, np.zeros(4))
            plant.get_disturbance_input_port().FixValue(pc, d)
            from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig
            ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3",
                                                 max_step_size=0.002, use_error_control=False),
                                 sim)
            sim.AdvanceTo(0.2)
            finals.append(plant.get_state_output_port().Eval(pc).copy())
        np.testing.assert_allclose(finals[0], finals[1], atol=1e-12)
        self.assertGreater(np.abs(finals[0] - x0).max(), 1e-3)


class PushScenarioTest(unittest.TestCase):
    """``pushes:`` in a scenario, wired by the diagram layer."""

    BASE = DIAGRAMS / "balance.yaml"

    def _run(self, *overrides):
        return simulate(build(load_scenario(self.BASE, overrides=["duration=2.0", *overrides])))

    def test_both_plants_agree_under_a_push_and_a_zero_push_changes_nothing(self):
        push = "pushes=[{time_s: 0.5, duration_s: 0.1, force_n: [2, 6], height_m: 0.15, " \
               "torque_nm: 0.05}]"
        cont = self._run(push)
        disc = self._run(push, "plant_mode=discrete")
        np.testing.assert_allclose(cont.states, disc.states, atol=1e-9)
        plain = self._run()
        self.assertGreater(np.abs(cont.states - plain.states).max(), 1e-3)
        zero = self._run("pushes=[{time_s: 0.5, duration_s: 0.1, force_n: [0, 0]}]")
        np.testing.assert_array_equal(zero.states, plain.states)

    def test_the_push_is_held_over_whole_ticks(self):
        pp = push_trajectory([Push(time_s=0.5, duration_s=0.1, force_n=[1.0, 2.0])], h_p=0.1)
        self.assertEqual(list(pp.value(0.5 - 1e-12)[:, 0]), [1.0, 2.0, 0.1, 0.0])
        self.assertEqual(list(pp.value(0.6 - 1e-12)[:, 0]), [0.0] * 4)
        self.assertEqual(list(pp.value(0.4999)[:, 0]), [0.0] * 4)
        self.assertEqual(list(pp.value(-1.0)[:, 0]) + list(pp.value(1e6)[:, 0]), [0.0] * 8)
        # pushes back to back, in any order, a torque and a height: the windows
        # [t0 - 1e-9, t1 - 1e-9) of each, zero elsewhere, at every 1 ms tick
        pushes = [Push(time_s=1.2, duration_s=0.3, force_n=[0.0, -3.0], torque_nm=0.2),
                  Push(time_s=0.7, duration_s=0.5, force_n=[4.0, 0.0], height_m=0.2)]
        pp = push_trajectory(pushes, h_p=0.1)
        for t in np.arange(2001) * 1e-3:
            want = np.zeros(4)
            for p in pushes:
                if p.time_s - 1e-9 <= t < p.end_s - 1e-9:
                    want = p.disturbance(0.1)
            np.testing.assert_array_equal(pp.value(t)[:, 0], want, err_msg=f"t = {t}")
        built = build(load_scenario(self.BASE, overrides=[
            "pushes=[{time_s: 0.5, duration_s: 0.1, force_n: [1, 2]}]"]))
        hold = built.diagram.GetSubsystemByName("push_hold")
        self.assertAlmostEqual(hold.period(), 0.002)

    def test_bad_push_fields_give_one_line_errors(self):
        cases = {
            "{time_s: -1}": "pushes[0].time_s: must be a finite number >= 0",
            "{time_s: 1, duration_s: 0}": "pushes[0].duration_s: must be a finite number > 0",
            "{time_s: 1, force_n: [1]}": "pushes[0].force_n: must be 2 finite numbers",
            "{time_s: 1, force_n: [1, .nan]}": "pushes[0].force_n: must be 2 finite numbers",
            "{time_s: 1, height_m: -0.1}": "pushes[0].height_m: must be a finite number >= 0",
            "{time_s: 1, torque_nm: x}": "pushes[0].torque_nm: must be a number",
            "{time_s: 1, speed: 2}": "pushes[0].speed: unknown field",
            "{time_s: 1}, {time_s: 1.05}": "pushes[1]: overlaps pushes[0]",
        }
        for item, expected in cases.items():
            with self.subTest(item=item):
                with self.assertRaises(ScenarioError) as e:
                    load_scenario(self.BASE, overrides=[f"pushes=[{item}]"])
                self.assertIn(expected, str(e.exception))
                self.assertEqual(len(str(e.exception).splitlines()), 1)
        with self.assertRaises(ScenarioError) as e:
            load_scenario(self.BASE, overrides=["pushes={time_s: 1}"])
        self.assertIn("pushes: must be a list", str(e.exception))


class PushCampaignTest(unittest.TestCase):
    """A campaign's ``pushes:`` drawn per run, recorded, and run."""

    @classmethod
    def setUpClass(cls):
        import tempfile
        from pathlib import Path

        from cmd_drake.campaign.spec import load_campaign
        cls.tmp = tempfile.TemporaryDirectory()
        text = """
name: pushed
base: {base}
overrides: ["duration=1.0", "initial_state=[0, 0, 0, 0, 0, 0, 0, 0]"]
seed: 5
initial_state: {{vy: [-0.2, 0.2]}}
pushes:
  - {{time_s: [0.2, 0.4], duration_s: [0.05, 0.1], magnitude_n: [10, 20],
     direction_rad: [0.5, 1.0], height_m: [0.05, 0.1], torque_nm: [-0.1, 0.1]}}
  - {{probability: 0.5, time_s: [0.6, 0.7], force_n: [[-5, 5], [1, 2]]}}
success: {{max: {{final_abs_theta_p_rad: 0.3}}}}
"""
        folder = Path(cls.tmp.name)
        (folder / "pushed.yaml").write_text(text.format(base=PushScenarioTest.BASE))
        (folder / "plain.yaml").write_text(text.format(base=PushScenarioTest.BASE)
                                           .split("pushes:")[0] + "success: {max: {}}\n")
        cls.spec = load_campaign(folder / "pushed.yaml")
        cls.plain = load_campaign(folder / "plain.yaml")

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_pushes_are_drawn_in_their_ranges_per_run(self):
        from cmd_drake.campaign.draws import draw_run
        seconds = 0
        for k in range(200):
            d = draw_run(self.spec, k)
            self.assertEqual(d, draw_run(self.spec, k))
            first = d.pushes[0]
            self.assertTrue(0.2 <= first["time_s"] <= 0.4 and 0.05 <= first["duration_s"] <= 0.1)
            fx, fy = first["force_n"]
            self.assertTrue(10 - 1e-9 <= math.hypot(fx, fy) <= 20 + 1e-9)
            self.assertTrue(0.5 <= math.atan2(fy, fx) <= 1.0)
            self.assertTrue(0.05 <= first["height_m"] <= 0.1 and abs(first["torque_nm"]) <= 0.1)
            if len(d.pushes) == 2:
                seconds += 1
                second = d.pushes[1]
                self.assertIsNone(second["height_m"])
                self.assertTrue(abs(second["force_n"][0]) <= 5 and 1 <= second["force_n"][1] <= 2)
            # the pushes' draws leave the others as they were
            self.assertEqual(d.initial_state, draw_run(self.plain, k).initial_state)
        self.assertTrue(70 < seconds < 130, seconds)     # probability 0.5 of 200

    def test_a_push_campaign_runs_and_records_the_draw(self):
        from cmd_drake.campaign.draws import draw_run
        from cmd_drake.campaign.execute import execute_run
        record = execute_run(self.spec, 1)
        self.assertIn(record["status"], ("ok", "limit_violated"), record.get("message"))
        self.assertEqual(record["params"]["pushes"], draw_run(self.spec, 1).to_json()["pushes"])
        plain = execute_run(self.plain, 1)
        self.assertEqual(plain["params"]["pushes"], [])
        self.assertNotEqual(record["metrics"]["max_abs_theta_p_rad"],
                            plain["metrics"]["max_abs_theta_p_rad"])

    def test_settled_metrics_start_at_settle_s(self):
        from types import SimpleNamespace

        from cmd_drake.campaign.draws import settled_metrics
        t = np.arange(0, 4.0, 0.5)
        states = np.zeros((t.size, 8))
        est = np.zeros((t.size, 8))
        est[:, 3] = np.where(t < 3.0, 1.0, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.003, -0.004])
        result = SimpleNamespace(times=t, states=states, estimation={"estimated_state": est})
        m = settled_metrics(result, 3.0)
        self.assertAlmostEqual(m["rms_theta_p_estimate_error_settled_rad"], 0.0035355339059327)
        self.assertAlmostEqual(m["max_abs_theta_p_estimate_error_settled_rad"], 0.004)
        self.assertIsNone(settled_metrics(result, 9.0)["rms_theta_p_estimate_error_settled_rad"])
        self.assertEqual(settled_metrics(SimpleNamespace(estimation=None), 3.0), {})


if __name__ == "__main__":
    unittest.main()
