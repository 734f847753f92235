"""Loops closed on the EKF's estimate (thesis 4.6; issue 4 "What must be shown").

Every run here is plant -> sensors (1 kHz, default MPU9250-class noise) ->
EKF -> controller, through `cmd_drake.runner.run_scenario` with
``estimator: ekf``:

* balance.yaml (a 0.3 rad lean, step to y = 1 m, estimate initialised at the
  origin): stays upright, meets its bound, pitch RMS error < 0.005 rad after
  the first second, gyro biases within 10 %;
* a wrong initial pitch estimate (0.5 rad off either way) converges within 2 s;
* a 60 s seeded random drive back to its start: the dead-reckoning position
  error stays below 0.03 m (the thesis' prototype drifted 0.073 m over 68 s);
* the thesis' filter without the model's acceleration compensation loses the
  balance scenario's catch (why the default compensates);
* the wheel motors' cogging and friction in the loop (``actuators:``) with the
  thesis' compensation: still upright and within the bound;
* the sensors feed the filter (one pipeline; the old ``fused:`` is refused);
* another controller type on the estimate, the ground-truth summary, and the
  CLI's ``--estimator``.

Runtime: about 115 simulated seconds at ~6x real time on this machine, i.e.
~20 s (the 60 s drive is ~10 s of it).
"""

import dataclasses
import io
import json
import tempfile
import unittest
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

from cmd_drake.config.ekf import EkfEstimatorConfig
from cmd_drake.config.random_drive import RandomDriveReference
from cmd_drake.diagram import build as build_diagram
from cmd_drake.estimation.ekf_parameters import EkfParameters
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
BALANCE = REPO / "diagrams" / "balance.yaml"


def _on_estimate(path=BALANCE, **changes):
    s = load_scenario(path)
    return s.replace(estimator=EkfEstimatorConfig(), **changes)


def _with_ekf(scenario, **ekf_changes):
    return scenario.replace(estimator=dataclasses.replace(scenario.estimator, **ekf_changes))


class TestBalanceOnTheEstimate(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.result = run_scenario(_on_estimate(), plots=False)
        cls.s = cls.result.summary

    def test_upright_and_within_the_bound(self):
        s = self.s
        self.assertTrue(s["upright"])
        self.assertEqual(s["estimator"], "ekf")
        self.assertLess(abs(s["final_state"][1] - 1.0), 0.02, s["final_state"])
        self.assertLess(abs(s["final_state"][0]), 0.02)

    def test_pitch_estimate_rms_after_convergence(self):
        s = self.s
        self.assertEqual(s["estimate_error_window_s"][0], 1.0)
        self.assertLess(s["rms_theta_p_estimate_error_rad"], 0.005)
        # the summary's number is what the logs say
        r = self.result
        e = r.estimation["estimated_state"][:, 3] - r.states[:, 3]
        w = r.times >= 1.0
        self.assertAlmostEqual(np.sqrt(np.mean(e[w] ** 2)), s["rms_theta_p_estimate_error_rad"])

    def test_gyro_biases_within_ten_percent(self):
        est = self.result.estimation
        true = est["true_gyro_bias_filter_frame"][-1, :2]
        got = est["bias_estimates"][-1, :2]
        self.assertTrue(np.all(np.abs(true) > 1e-3), true)   # a bias worth estimating
        np.testing.assert_array_less(np.abs(got - true), 0.1 * np.abs(true))
        self.assertEqual(self.s["ekf_rejected_readings"], 0)
        self.assertGreater(self.s["ekf_steps"], 9990)

    def test_no_fault_rule_fires_on_a_nominal_run(self):
        # the fault handling (tests/test_faults.py) leaves a nominal run alone
        for key in ("ekf_encoder_updates_skipped", "ekf_accelerometer_updates_skipped",
                    "ekf_bias_resets", "ekf_encoder_rows_gated"):
            self.assertEqual(self.s[key], 0, key)

    def test_dead_reckoning_is_reported(self):
        self.assertIn("final_position_estimate_error_m", self.s)
        self.assertLess(self.s["final_position_estimate_error_m"], 0.01)


class TestWrongInitialEstimate(unittest.TestCase):

    def test_pitch_off_by_half_a_radian_converges_within_2_s(self):
        for offset in (0.5, -0.5):
            with self.subTest(offset=offset):
                s = _on_estimate(duration=3.0, initial_state=[0.0] * 8)
                s = _with_ekf(s, initial_estimate=[0, 0, 0, offset, 0, 0, 0, 0])
                r = run_scenario(s, plots=False)
                self.assertTrue(r.summary["upright"])
                e = r.estimation["estimated_state"][:, 3] - r.states[:, 3]
                self.assertAlmostEqual(e[0], offset, places=6)    # it did start wrong
                after = r.times >= 2.0
                self.assertLess(np.max(np.abs(e[after])), 0.01)
                self.assertLess(np.sqrt(np.mean(e[after] ** 2)), 0.005)


class TestRandomDrive(unittest.TestCase):

    def test_sixty_second_drive_back_to_the_start(self):
        # run seed 1: drive and sensors are drawn in the Context from it, and
        # its gyro biases (9e-3, -2.5e-2 rad/s in the filter's frame) are worth
        # estimating (seed 0 draws a p-axis bias of 5e-4 rad/s, so a 10 %
        # bound would ask for 5e-5 rad/s)
        s = _on_estimate(duration=60.0, initial_state=[0.0] * 8,
                         reference=RandomDriveReference(duration_s=60.0)).replace(random_seed=1)
        r = run_scenario(s, plots=False)
        summ = r.summary
        x = r.states
        path = float(np.sum(np.hypot(np.diff(x[:, 0]), np.diff(x[:, 1]))))
        print(f"\n60 s random drive: path {path:.2f} m, yaw range "
              f"{np.ptp(x[:, 2]):.2f} rad, dead-reckoning error "
              f"{summ['final_position_estimate_error_m'] * 1000:.1f} mm (thesis prototype: 73 mm "
              f"over 68 s), pitch RMS error {summ['rms_theta_p_estimate_error_rad']:.2e} rad, "
              f"{summ['realtime_factor']:.1f}x real time")
        self.assertTrue(summ["upright"])
        self.assertGreater(path, 3.0)                  # it did drive
        self.assertGreater(np.ptp(x[:, 2]), 1.0)       # and turn
        self.assertLess(np.hypot(*x[-1, :2]), 0.05)    # back at the start
        self.assertLess(summ["final_position_estimate_error_m"], 0.03)
        self.assertLess(summ["rms_theta_p_estimate_error_rad"], 0.005)
        est = r.estimation
        self.assertTrue(np.all(np.abs(est["true_gyro_bias_filter_frame"][-1, :2]) > 1e-3))
        np.testing.assert_array_less(
            np.abs(est["bias_estimates"][-1, :2] - est["true_gyro_bias_filter_frame"][-1, :2]),
            0.1 * np.abs(est["true_gyro_bias_filter_frame"][-1, :2]))


class TestActuatorsInTheLoop(unittest.TestCase):
    """``actuators:``: controller -> compensation -> wheel motors (saturation,
    cogging 2.5 mN m at 48 cycles/rev, kinetic friction 3.5 mN m) -> plant,
    closed on the EKF's estimate."""

    def test_cogging_and_friction_compensated_on_the_estimate(self):
        text = BALANCE.read_text().replace("estimator: none", (
            "estimator: ekf\nactuators: {saturation: true, cogging: true, friction: true,"
            " compensation: true}\n"))
        s = load_scenario(text=text)
        built = build_diagram(s)
        names = {built.diagram.GetSubsystemByName(n).get_name() for n in
                 ("wheel_motors", "motor_compensation")}
        self.assertEqual(names, {"wheel_motors", "motor_compensation"})
        conn = built.diagram.connection_map()
        plant_in = conn[(built.plant, built.plant.get_wheel_torques_input_port().get_index())]
        self.assertEqual(plant_in[0].get_name(), "wheel_motors")
        sensors = built.estimation.sensors
        src = conn[(sensors, sensors.get_wheel_torques_input_port().get_index())]
        self.assertEqual(src[0].get_name(), "wheel_motors")    # the sensors feel the applied torque
        r = run_scenario(s, plots=False)
        summ = r.summary
        self.assertTrue(summ["upright"])
        self.assertLess(abs(summ["final_state"][1] - 1.0), 0.02, summ["final_state"])
        self.assertLess(abs(summ["final_state"][0]), 0.02)
        self.assertLess(summ["rms_theta_p_estimate_error_rad"], 0.005)
        self.assertTrue(summ["actuators"]["compensation"])

    def test_the_filter_sees_the_command_or_the_applied_torques(self):
        for choice, source in (("command", "lqr_controller"), ("applied", "wheel_motors")):
            with self.subTest(filter_torques=choice):
                text = BALANCE.read_text().replace("estimator: none", (
                    f"estimator: ekf\nactuators: {{filter_torques: {choice}}}\n"))
                built = build_diagram(load_scenario(text=text))
                ekf = built.estimation.ekf
                conn = built.diagram.connection_map()
                port = ekf.get_torque_command_input_port().get_index()
                self.assertEqual(conn[(ekf, port)][0].get_name(), source)
        with self.assertRaisesRegex(Exception, r"actuators\.filter_torques"):
            load_scenario(text=BALANCE.read_text() + "actuators: {filter_torques: oracle}\n")

    def test_default_scenarios_have_no_actuators(self):
        s = load_scenario(BALANCE)
        self.assertIsNone(s.actuators)
        built = build_diagram(s)
        conn = built.diagram.connection_map()
        src = conn[(built.plant, built.plant.get_wheel_torques_input_port().get_index())]
        self.assertIs(src[0], built.controller)
        self.assertIsNone(built.actuators)


class TestOnePipeline(unittest.TestCase):

    def test_sensors_feed_the_filter(self):
        # plant -> SensorSuite ("sensors") -> measurements -> CmdEkf ("ekf")
        built = build_diagram(_on_estimate(duration=0.1))
        sensors, ekf = built.estimation.sensors, built.estimation.ekf
        self.assertEqual((sensors.get_name(), ekf.get_name()), ("sensors", "ekf"))
        conn = built.diagram.connection_map()
        src = conn[(ekf, ekf.get_measurements_input_port().get_index())]
        self.assertEqual((src[0].get_name(), src[1]),
                         ("sensors", sensors.get_measurements_output_port().get_index()))

    def test_the_fused_option_was_removed(self):
        text = BALANCE.read_text().replace("estimator: none",
                                           "estimator: {type: ekf, fused: true}")
        with self.assertRaisesRegex(Exception, r"estimator\.fused: was removed") as cm:
            load_scenario(text=text)
        self.assertNotIn("\n", str(cm.exception))


class TestThesisFilter(unittest.TestCase):

    def test_without_compensation_the_catch_is_lost(self):
        # The thesis' filter (acceleration_compensation: none) trusts the
        # accelerometer's apparent vertical; during the catch of a 0.3 rad lean
        # the base accelerates at ~5 m/s^2 and the loop on the estimate falls.
        s = _with_ekf(_on_estimate(duration=6.0),
                      filter=EkfParameters(acceleration_compensation="none"))
        r = run_scenario(s, plots=False)
        self.assertFalse(r.summary["upright"])


class TestWiring(unittest.TestCase):

    def test_any_controller_type_reads_the_estimate(self):
        s = _on_estimate(REPO / "diagrams" / "body_velocity.yaml", duration=2.0)
        built = build_diagram(s)
        conn = built.diagram.connection_map()
        src = conn[(built.controller, built.controller.GetInputPort("state").get_index())]
        if src[0] is not built.estimation.ekf:   # the held estimate, from the filter's state
            self.assertEqual(src[0].get_name(), "held_estimate")
            src = next(v for (system, i), v in conn.items()
                       if system.get_name() == "held_estimate" and i == 0)
            self.assertEqual(src[1], built.estimation.ekf.get_filter_state_output_port().get_index())
        self.assertIs(src[0], built.estimation.ekf)
        r = run_scenario(s, plots=False)
        self.assertTrue(r.summary["upright"])
        self.assertLess(r.summary["rms_theta_p_estimate_error_rad"], 0.005)

    def test_the_held_estimate_only_where_every_reader_is_on_the_filters_grid(self):
        # `EkfEstimator.estimate_port`: the held entries of the filter's state
        # (a C++ Demultiplexer) when the controller, the logs and a
        # compensation all read at the filter's update times, else the
        # propagated ``estimated_state``
        from cmd_drake.config.ekf import _on_grid

        def source(scenario):
            built = build_diagram(scenario)
            conn = built.diagram.connection_map()
            c = built.controller
            return conn[(c, c.GetInputPort("state").get_index())][0].get_name()

        s = load_scenario(REPO / "diagrams" / "balance_ekf.yaml")
        self.assertEqual(source(s), "held_estimate")
        self.assertEqual(source(s.replace(plant_mode="continuous")), "held_estimate")
        self.assertEqual(source(s.replace(log_rate_hz=300.0)), "ekf")    # logs off the grid
        off = load_scenario(REPO / "diagrams" / "balance_ekf.yaml",
                            overrides=["controller.rate_hz=300"])
        self.assertEqual(source(off), "ekf")
        full = load_scenario(REPO / "diagrams" / "balance_full.yaml")
        self.assertEqual(source(full), "held_estimate")
        # the compensation of a continuous plant reads at the integrator's stages
        self.assertEqual(source(full.replace(plant_mode="continuous")), "ekf")
        # loggers that publish at every step read between the filter's updates
        every_step = load_scenario(REPO / "diagrams" / "balance_ekf.yaml", overrides=[
            "plant_mode=continuous", "simulator.publish_every_time_step=true"])
        self.assertEqual(source(every_step), "ekf")
        self.assertTrue(_on_grid(0.002, 0.001, 10.0) and _on_grid(0.01, 0.001, 100.0))
        self.assertFalse(_on_grid(1 / 300, 0.001, 1.0) or _on_grid(0.0, 0.001, 1.0)
                         or _on_grid(0.0005, 0.001, 1.0))
        self.assertFalse(_on_grid(0.001, 0.001, 1e6))   # beyond MAX_GRID_READS: not checked

    def test_a_longer_simulate_than_the_build_checked_is_refused_off_the_grid(self):
        # 41 ms logs: 25 x 0.041 s is one ulp after the filter's 1025th update,
        # past the 0.9 s the grid was checked for (found by review)
        from cmd_drake.diagram import simulate
        from cmd_drake.errors import ScenarioError
        s = _on_estimate(duration=0.9, log_rate_hz=1.0 / 0.041)
        built = build_diagram(s)
        self.assertIsNotNone(built.estimation.grid)
        with self.assertRaisesRegex(ScenarioError, "^duration: 1.1 s is longer than the 0.9 s"):
            simulate(built, duration=1.1)

    def test_ground_truth_run_has_no_estimate(self):
        s = load_scenario(BALANCE).replace(duration=0.2)
        built = build_diagram(s)
        self.assertIsNone(built.estimation)
        r = run_scenario(s, plots=False)
        self.assertEqual(r.summary["estimator"], "none")
        self.assertNotIn("rms_theta_p_estimate_error_rad", r.summary)
        self.assertIsNone(r.estimation)

    def test_cli_estimator_option(self):
        from cmd_drake.cli import main
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "run"
            buf, err = io.StringIO(), io.StringIO()
            with redirect_stdout(buf), redirect_stderr(err):
                code = main(["run", str(BALANCE), "--estimator", "ekf", "--duration", "0.5",
                             "--out", str(out)])
            self.assertEqual(code, 0, err.getvalue())
            self.assertIn("theta_p estimate error", buf.getvalue())
            summary = json.loads((out / "summary.json").read_text())
            self.assertEqual(summary["estimator"], "ekf")
            self.assertIn("rms_theta_p_estimate_error_rad", summary)
            self.assertIn("final_position_estimate_error_m", summary)
            log = np.load(out / "log.npz")
            self.assertEqual(log["x_hat"].shape, log["x"].shape)
            with redirect_stdout(io.StringIO()), redirect_stderr(err):
                code = main(["run", str(BALANCE), "--estimator", "kalman"])
            self.assertEqual(code, 2)


if __name__ == "__main__":
    unittest.main()
