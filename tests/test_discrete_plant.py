"""The discrete-time plant (``plant_mode: discrete``,
`cmd_drake.systems.discrete_plant.DiscreteCmdPlant`) against the continuous
`CmdPlant`, the reference, on every scenario in diagrams/.

The discrete plant integrates each tick with the step of Drake's
``RungeKutta3Integrator`` (same stages, same order of additions) over the steps
the Simulator takes on the continuous plant, so with the controller's torques
held over the tick the two give the same states to rounding: bit for bit on
most scenarios, differences of the Simulator's time arithmetic elsewhere
(measured: balance_ekf 3.5e-11, mpc_balance 1.2e-11, nine_waypoints 2.5e-8 over
23 s; `TOLERANCE`).  The full loop (actuators with the compensation fed the
estimate) differs by more, for a reason of the model, not of rounding: the
continuous plant evaluates the compensation at every integrator stage with
the estimate propagated to that stage, the discrete one once per tick
(`FULL_LOOP`).
"""

import math
import unittest

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import MonteCarloSimulation, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cmd_drake.config.actuators import ActuatorsConfig
from cmd_drake.diagram import build, make_simulator
from cmd_drake.errors import ScenarioError
from cmd_drake.runner import DIAGRAMS, run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.discrete_plant import DiscreteCmdPlant, plant_period
from cmd_drake.systems.plant import CmdPlant

#: Largest difference of any logged state, estimate or summary number between
#: the two modes (m, rad, m/s, rad/s, N m).
TOLERANCE = 1e-7
#: The wheel angles, integrals of the wheel rates (up to 136 rad on
#: nine_waypoints, where they differ by 7e-7 rad at the end).
WHEEL_ANGLES = 1e-5
#: The full loop (`balance_full.yaml`): largest state difference (the stick-slip
#: of cogging and friction at rest amplifies the per-tick compensation;
#: measured 2.2e-3 in the velocities, 5.4e-5 m in the position) and summary
#: difference (measured: final position error 0.587 / 0.638 mm): about twice
#: the measured values.  With the fitted wheel radius (the filter given
#: r_w 7.5e-5 off the truth, this seed's fit) the position differs by 1.5e-4 m
#: and the final position error is 1.906 / 1.758 mm; a change of 1e-5 in the
#: wheel radius the filter is given moves that end error by 0.7 mm.
FULL_LOOP = {"states": 5e-3, "position": 3e-4, "summary": 3e-4}
NUMBERS = ("max_abs_theta_p_rad", "max_abs_tau_Nm", "final_position_error_m",
           "rms_position_error_m", "min_clearance_m", "rms_theta_p_estimate_error_rad",
           "final_position_estimate_error_m", "rms_velocity_error_rel")
COUNTS = ("saturated_steps", "control_steps", "upright", "ekf_steps")


def _both(scenario):
    return [run_scenario(scenario.replace(plant_mode=mode), plots=False, replay=False)
            for mode in ("continuous", "discrete")]


def _shared_reference_missing(scenario):
    planned = scenario.reference is not None and scenario.reference.type == "trajectory"
    return planned and not scenario.reference.path().is_file()


class EveryScenarioTest(unittest.TestCase):

    def test_enough_scenarios_compared(self):
        self.assertGreaterEqual(len(_COMPARED), 15)

    def check_scenario(self, path):
        scenario = load_scenario(path)
        if scenario.controller.period <= 0:      # pfl: a continuous law
            with self.assertRaisesRegex(ScenarioError, "plant_mode: discrete needs a "
                                        "discrete-time controller"):
                scenario.replace(plant_mode="discrete")
            return
        if _shared_reference_missing(scenario):
            self.skipTest(f"{scenario.reference.path()} is absent (../shared)")
        a, b = _both(scenario)
        self.assertEqual(a.states.shape, b.states.shape)
        np.testing.assert_allclose(b.states, a.states, rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(b.wheel_angles, a.wheel_angles, rtol=0, atol=WHEEL_ANGLES)
        np.testing.assert_allclose(b.torques, a.torques, rtol=0, atol=TOLERANCE)
        if a.estimation is not None:
            np.testing.assert_allclose(b.estimation["estimated_state"],
                                       a.estimation["estimated_state"], rtol=0,
                                       atol=TOLERANCE)
        for key in NUMBERS:
            if a.summary.get(key) is not None:
                self.assertAlmostEqual(b.summary[key], a.summary[key], delta=TOLERANCE,
                                       msg=key)
        for key in COUNTS:
            if key in a.summary:
                self.assertEqual(b.summary[key], a.summary[key], key)
        self.assertEqual((b.summary["plant_mode"], a.summary["plant_mode"]),
                         ("discrete", "continuous"))

    def test_ground_truth_with_the_motors_inside(self):
        # motors and a compensation fed the true state: evaluated at every
        # stage inside the discrete plant, as the continuous blocks are
        scenario = load_scenario(DIAGRAMS / "balance.yaml").replace(
            actuators=ActuatorsConfig(compensation=True), duration=5.0)
        a, b = _both(scenario)
        np.testing.assert_allclose(b.states, a.states, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.torques, a.torques, rtol=0, atol=1e-12)
        built = build(scenario.replace(plant_mode="discrete"))
        self.assertEqual(set(built.actuators), {"motors"})      # both inside the plant
        self.assertTrue(built.plant.has_motors and built.plant.has_compensation)

    def test_the_full_loop(self):
        scenario = load_scenario(DIAGRAMS / "balance_full.yaml")
        self.assertEqual(scenario.plant_mode, "discrete")
        a, b = _both(scenario)
        self.assertEqual(a.states.shape, b.states.shape)
        self.assertLess(np.max(np.abs(b.states - a.states)), FULL_LOOP["states"])
        self.assertLess(np.max(np.abs(b.states[:, :3] - a.states[:, :3])),
                        FULL_LOOP["position"])
        for key in NUMBERS:
            if a.summary.get(key) is not None:
                self.assertAlmostEqual(b.summary[key], a.summary[key],
                                       delta=FULL_LOOP["summary"], msg=key)
        for key in ("upright", "ekf_steps", "control_steps"):
            self.assertEqual(b.summary[key], a.summary[key], key)
        built = build(scenario)
        self.assertEqual(set(built.actuators), {"motors", "compensation"})
        self.assertFalse(built.plant.has_compensation)         # fed the estimate: a block


def _compared(path):
    """Whether `EveryScenarioTest` compares the two plants on ``path`` (every
    scenario but the full loop, which `EveryScenarioTest.test_the_full_loop`
    compares with its own tolerance)."""
    scenario = load_scenario(path)
    return not (scenario.actuators is not None and scenario.estimator is not None)


#: The scenarios compared, one test each (test_<name>), so that a parallel
#: runner spreads them over its workers.
_COMPARED = [p for p in sorted(DIAGRAMS.glob("*.yaml")) if _compared(p)]
for _path in _COMPARED:
    setattr(EveryScenarioTest, f"test_{_path.stem}",
            lambda self, path=_path: self.check_scenario(path))


class DiscretePlantSystemTest(unittest.TestCase):

    def _falling(self, plant, duration=0.3):
        b = DiagramBuilder()
        b.AddSystem(plant)
        src = b.AddSystem(ConstantVectorSource([0.01, -0.02, 0.015, 0.0]))
        b.Connect(src.get_output_port(), plant.get_wheel_torques_input_port())
        diagram = b.Build()
        sim = Simulator(diagram)
        from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig
        ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3",
                                             max_step_size=1e-3, use_error_control=False), sim)
        out = []
        ctx = plant.GetMyContextFromRoot(sim.get_mutable_context())
        sim.Initialize()
        for k in range(1, int(round(duration / 1e-3)) + 1):
            sim.AdvanceTo(k * 1e-3)
            out.append(np.concatenate([plant.get_state_output_port().Eval(ctx),
                                       plant.get_wheel_angles_output_port().Eval(ctx)]))
        return np.array(out)

    def test_a_free_fall_against_the_continuous_plant(self):
        x0 = [0.0, 0.0, 0.0, 0.3, 0.1, 0.0, 0.2, 0.0]
        a = self._falling(CmdPlant(initial_state=x0))
        b = self._falling(DiscreteCmdPlant(period=1e-3, max_step=1e-3, initial_state=x0))
        # no events: the Simulator steps by max_step (h = 1 ms exactly), the
        # discrete plant by t - t_k: rounding of h only
        np.testing.assert_array_equal(b[0], a[0])
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
        self.assertGreater(abs(a[-1, 3] - 0.3), 0.1)            # it did fall

    def test_substeps_and_set_state(self):
        plant = DiscreteCmdPlant(period=4e-3, max_step=1e-3, initial_state=np.zeros(8))
        ctx = plant.CreateDefaultContext()
        plant.get_wheel_torques_input_port().FixValue(ctx, np.zeros(4))
        np.testing.assert_array_equal(plant.get_state_output_port().Eval(ctx), np.zeros(8))
        x = np.array([0.1, 0.2, 0.3, 0.05, 0.0, 0.0, 0.0, 0.0])
        plant.SetState(ctx, x, [1.0, 2.0, 3.0, 4.0])
        np.testing.assert_array_equal(plant.get_state_output_port().Eval(ctx), x)
        np.testing.assert_array_equal(plant.get_wheel_angles_output_port().Eval(ctx),
                                      [1.0, 2.0, 3.0, 4.0])
        ctx.SetTime(4e-3)    # four 1 ms RK3 steps from the held state
        y = plant.get_state_output_port().Eval(ctx)
        self.assertGreater(y[3], 0.05)                          # it leans further
        self.assertGreater(y[7], 0.0)
        self.assertEqual(plant.stepper.max_step, 1e-3)

    def test_the_tick(self):
        self.assertEqual(plant_period(load_scenario(DIAGRAMS / "balance.yaml")), 0.002)
        self.assertEqual(plant_period(load_scenario(DIAGRAMS / "balance_ekf.yaml")), 0.001)
        self.assertEqual(plant_period(load_scenario(DIAGRAMS / "mpc_balance.yaml")), 0.002)

    def test_refused_settings(self):
        s = load_scenario(DIAGRAMS / "balance.yaml")
        with self.assertRaisesRegex(ScenarioError, "plant_mode: must be one of"):
            s.replace(plant_mode="hybrid")
        with self.assertRaisesRegex(ScenarioError, "fixed-step runge_kutta3"):
            load_scenario(DIAGRAMS / "balance.yaml", overrides=[
                "plant_mode=discrete", "simulator.integration_scheme=runge_kutta5"])
        with self.assertRaisesRegex(ScenarioError, "fixed-step runge_kutta3"):
            load_scenario(DIAGRAMS / "balance.yaml", overrides=[
                "plant_mode=discrete", "simulator.use_error_control=true"])


class RandomnessTest(unittest.TestCase):
    """Randomness in the Context with the discrete plant: the same seed gives
    the same run, Monte Carlo works (the hold's default state is the start)."""

    def test_same_seed_and_monte_carlo(self):
        scenario = load_scenario(DIAGRAMS / "balance_ekf.yaml").replace(duration=0.5)
        self.assertEqual(scenario.plant_mode, "discrete")
        a, b, c = (run_scenario(scenario, plots=False, replay=False, seed=k).summary
                   for k in (5, 5, 6))
        self.assertEqual(a["final_state"], b["final_state"])
        self.assertNotEqual(a["final_state"], c["final_state"])
        built = build(scenario)

        def output(system, root_context):
            x = built.plant.get_state_output_port().Eval(
                built.plant.GetMyContextFromRoot(root_context))
            return float(x[3])

        results = MonteCarloSimulation(lambda generator: make_simulator(built, generator),
                                       output, 0.2, 3, RandomGenerator(11))
        outs = [r.output for r in results]
        self.assertEqual(len(set(outs)), 3)
        self.assertTrue(all(math.isfinite(v) for v in outs))


if __name__ == "__main__":
    unittest.main()
