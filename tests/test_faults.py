"""Sensor faults (issue 4, "Faults"): the typed, seeded, scheduled faults of
`cmd_drake.systems.faults`, and the EKF's response in closed loop.

Closed loop: diagrams/balance.yaml (0.3 rad lean, step to y = 1 m) on the
estimate, with the faults switched on from the scenario's estimator section,
10 s each (about 1.5 s of CPU per run).  Recovery metric, for every fault:

* stays upright (the run is not stopped by the fall monitor);
* bounded: ``|theta_p estimate error| < 0.05 rad`` throughout the run;
* recovers: ``|theta_p estimate error| < 0.01 rad`` from 2 s after the fault
  ended (after its start for the permanent bias step) to the end of the run;
* position drift bounded: ``|(x, y) estimate - (x, y)| < 0.01 m`` throughout
  (the fault-free run: 1.4 mm), so the dead reckoning did not integrate the
  fault;
* non-finite readings: every one rejected and counted, the estimate finite;
* and the scenario still meets its bound: ``|x|, |y - 1| < 0.02 m`` at 10 s.
"""

import dataclasses
import math
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.config.ekf import EkfEstimatorConfig
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.estimation.ekf import EkfCore
from cmd_drake.estimation.ekf_parameters import EkfParameters
from cmd_drake.params import CmdParameters
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.ekf import CmdEkf
from cmd_drake.systems.faults import FaultSchedule, SensorFault, validate_faults

REPO = Path(__file__).resolve().parents[1]
BALANCE = REPO / "diagrams" / "balance.yaml"
P = CmdParameters.prototype()
DURATION = 10.0


def _run(faults, duration=DURATION, **ekf_changes):
    s = load_scenario(BALANCE).replace(estimator=EkfEstimatorConfig(), duration=duration)
    return run_scenario(s.replace(estimator=dataclasses.replace(s.estimator, faults=faults, **ekf_changes)),
                        plots=False)


class TestSchedule(unittest.TestCase):

    def test_windows_and_defaults(self):
        f = SensorFault(type="encoder_dropout", start_s=1.0)
        self.assertEqual(f.duration, 0.1)                        # the 100 ms
        self.assertTrue(f.active(1.0) and f.active(1.0999) and not f.active(1.1))
        self.assertFalse(f.active(0.9999))
        b = SensorFault(type="gyro_bias_step", start_s=2.0)
        self.assertEqual((b.duration, b.amount, b.sensor_index), (math.inf, 0.05, 1))
        self.assertTrue(b.active(1e6))
        sched = FaultSchedule([b, SensorFault(type="gyro_bias_step", start_s=3.0, axis=2,
                                              magnitude=-0.01, duration_s=1.0)], 4)
        self.assertIsNone(sched.bias_step(1.9))
        np.testing.assert_array_equal(sched.bias_step(3.5), [0.05, 0.0, -0.01])
        np.testing.assert_array_equal(sched.bias_step(4.0), [0.05, 0.0, 0.0])

    def test_apply_dropout_stuck_non_finite(self):
        sched = FaultSchedule([
            SensorFault(type="encoder_dropout", start_s=0.0, duration_s=1.0),
            SensorFault(type="stuck", sensor="accelerometer", channels=[2], start_s=2.0),
            SensorFault(type="non_finite", sensor="gyroscope", channels=[1], value="-inf",
                        start_s=3.0)], 4)
        prev = (np.full(4, 7.0), np.full(3, 8.0), np.full(3, 9.0))

        def new():
            return np.zeros(4), np.zeros(3), np.zeros(3)

        r = new()
        self.assertFalse(sched.apply(0.5, r, prev))              # no new encoder data
        np.testing.assert_array_equal(r[0], prev[0])
        r = new()
        self.assertTrue(sched.apply(2.05, r, prev))
        np.testing.assert_array_equal(r[2], [0.0, 0.0, 9.0])      # channel 2 repeats
        np.testing.assert_array_equal(r[0], np.zeros(4))
        r = new()
        sched.apply(3.01, r, prev)
        self.assertEqual(r[1][1], -math.inf)
        self.assertTrue(np.isfinite(r[1][[0, 2]]).all())
        r = new()
        self.assertTrue(sched.apply(5.0, r, prev))              # all over
        for a in r:
            np.testing.assert_array_equal(a, 0.0)

    def test_vibration_bursts_are_scheduled(self):
        # the bursts scale the sensors' "vibration" noise channels (standard
        # normals drawn in the Context; here from a local generator)
        f = SensorFault(type="accelerometer_vibration", start_s=1.0, duration_s=1.0,
                        magnitude=3.0, burst_s=0.05, burst_period_s=0.2)
        prev = (np.zeros(4), np.zeros(3), np.zeros(3))
        noise = np.random.default_rng(4).standard_normal((2500, 3))

        def record(sched):
            out = []
            for k in range(2500):
                r = (np.zeros(4), np.zeros(3), np.zeros(3))
                sched.apply(k * 1e-3, r, prev, noise[k])
                out.append(r[2].copy())
            return np.array(out)

        a = record(FaultSchedule([f], 4))
        b = record(FaultSchedule([dataclasses.replace(f, channels=[1])], 4))
        np.testing.assert_array_equal(b[:, [0, 2]], 0.0)
        np.testing.assert_array_equal(b[:, 1], a[:, 1])
        t = np.arange(2500) * 1e-3
        on = (t >= 1.0) & (t < 2.0) & (((t - 1.0) % 0.2) < 0.05)
        self.assertTrue(np.all(a[~on] == 0.0))
        self.assertTrue(np.all(a[on] != 0.0))
        self.assertAlmostEqual(float(np.std(a[on])), 3.0, delta=0.3)

    def test_bad_faults_name_the_field(self):
        for kw, field_name in ((dict(type="gremlin"), "fault.type"),
                               (dict(type="stuck"), "fault.sensor"),
                               (dict(type="non_finite", sensor="gyroscope", value="huge"),
                                "fault.value"),
                               (dict(start_s=-1.0), "fault.start_s"),
                               (dict(duration_s=0.0), "fault.duration_s"),
                               (dict(type="gyro_bias_step", axis=3), "fault.axis"),
                               (dict(burst_s=0.5, burst_period_s=0.2), "fault.burst_s")):
            with self.subTest(field=field_name):
                with self.assertRaisesRegex(ParameterError, "^" + field_name.replace(".", r"\.")):
                    SensorFault(**kw)
        with self.assertRaisesRegex(ParameterError, r"^estimator\.faults\[0\]\.channels"):
            validate_faults([SensorFault(type="stuck", sensor="encoders", channels=[4])], 4)

    def test_faults_load_from_the_scenario_yaml(self):
        text = BALANCE.read_text().replace("estimator: none", (
            "estimator:\n  type: ekf\n  faults:\n"
            "    - {type: encoder_dropout, start_s: 3.0, duration_s: 0.1}\n"
            "    - {type: gyro_bias_step, start_s: 4.0, magnitude: 0.05, duration_s: .inf}\n"
            "    - {type: stuck, sensor: accelerometer, start_s: 5.0, channels: [1, 2]}\n"))
        s = load_scenario(text=text)
        kinds = [f.type for f in s.estimator.faults]
        self.assertEqual(kinds, ["encoder_dropout", "gyro_bias_step", "stuck"])
        self.assertEqual(s.estimator.faults[1].duration, math.inf)
        self.assertEqual(s.estimator.faults[2].channels, [1, 2])
        bad = text.replace("sensor: accelerometer", "sensor: magnetometer")
        with self.assertRaisesRegex(ScenarioError, r"estimator\.faults\[2\]\.sensor"):
            load_scenario(text=bad)


class TestFilterRules(unittest.TestCase):
    """The filter's side, on synthetic readings."""

    def test_a_repeated_accelerometer_reading_is_stale(self):
        # A stuck accelerometer repeats its value bit for bit (a MEMS reading
        # has noise): its rows are skipped; with the rule off they are used.
        rng = np.random.default_rng(0)
        for reject in (True, False):
            core = EkfCore(P, EkfParameters(acceleration_compensation="none",
                                            reject_repeated_accelerometer=reject))
            s = core.initial_state()
            a = np.array([0.0, 0.0, P.g])
            for k in range(50):
                core.step(s, k * 1e-3, np.zeros(4), 1e-3 * rng.standard_normal(3),
                          a if k >= 10 else a + 0.01 * rng.standard_normal(3))
            self.assertEqual(s[core.layout.skip_acc], 39 if reject else 0)

    def test_bias_step_reopens_the_bias_covariance(self):
        # Held still (no torques) at theta_p = 0.1: after convergence a
        # 0.05 rad/s step of the p-axis bias is detected from the
        # accelerometer's pitch residual; P[b_p] is re-opened and the bias
        # re-learnt within 2 s.  Without detection it is not.
        rng = np.random.default_rng(1)
        th, g = 0.1, P.g
        a0 = g * np.array([0.0, math.sin(th), math.cos(th)])
        result = {}
        for detect in (True, False):
            core = EkfCore(P, EkfParameters(bias_fault_detection=detect))
            s = core.initial_state([0, 0, 0, th, 0, 0, 0, 0])
            err = []
            for k in range(7000):
                b = 0.05 if k >= 3000 else 0.0
                core.step(s, k * 1e-3, np.zeros(4), np.array([b, 0, 0]) + 1.75e-3
                          * rng.standard_normal(3), a0 + 0.1 * rng.standard_normal(3))
                err.append(s[0] - th)
            result[detect] = (np.array(err), s.copy(), core)
        err, s, core = result[True]
        self.assertEqual(core.diagnostics(s)[4], 1)
        self.assertLess(np.max(np.abs(err[:3000][-1000:])), 0.005)   # converged before
        self.assertLess(np.max(np.abs(err[5000:])), 0.01)            # recovered in 2 s
        self.assertAlmostEqual(s[3], 0.05, delta=0.005)
        err_off, s_off, core_off = result[False]
        self.assertEqual(core_off.diagnostics(s_off)[4], 0)
        self.assertGreater(np.max(np.abs(err_off[5000:])), 0.01)


class TestClosedLoop(unittest.TestCase):
    """balance.yaml on the estimate with faults (metric: module docstring)."""

    def check_recovers(self, r, start, end, name):
        t = r.times
        e = r.estimation["estimated_state"] - r.states
        s = r.summary
        self.assertTrue(s["upright"], name)
        self.assertTrue(np.all(np.isfinite(r.estimation["estimated_state"])), name)
        self.assertLess(np.max(np.abs(e[:, 3])[t >= 1.0]), 0.05, name)
        after = t >= end + 2.0
        self.assertTrue(np.any(after))
        self.assertLess(np.max(np.abs(e[after, 3])), 0.01, name)
        pos = np.hypot(e[:, 0], e[:, 1])
        self.assertLess(np.max(pos), 0.01, name)
        self.assertLess(np.max(np.abs(r.states[:, 3])[t >= start]), 0.3, name)
        x_end = s["final_state"]
        self.assertLess(abs(x_end[0]), 0.02, name)
        self.assertLess(abs(x_end[1] - 1.0), 0.02, name)

    def test_encoder_dropout_stuck_accelerometer_and_non_finite_readings(self):
        faults = [SensorFault(type="encoder_dropout", start_s=1.5, duration_s=0.1),
                  SensorFault(type="stuck", sensor="accelerometer", start_s=2.0,
                              duration_s=0.5),
                  SensorFault(type="non_finite", sensor="gyroscope", start_s=2.6,
                              duration_s=0.01),
                  SensorFault(type="non_finite", sensor="accelerometer", value="inf",
                              start_s=2.7, duration_s=0.02),
                  SensorFault(type="non_finite", sensor="encoders", channels=[1],
                              start_s=2.8, duration_s=0.03)]
        r = _run(faults)
        s = r.summary
        self.check_recovers(r, 1.5, 2.83, "dropout, stuck, non-finite")
        # every non-finite reading rejected and counted: 10 gyro + 20 + 30 samples
        self.assertEqual(s["ekf_rejected_readings"], 60)
        # the dropout's 100 stale samples and its re-synchronisation, the 30
        # NaN encoder samples and theirs
        self.assertEqual(s["ekf_encoder_updates_skipped"], 101 + 31)
        # the stuck accelerometer's 500 repeats of a value already used and
        # the 20 infinite readings
        self.assertEqual(s["ekf_accelerometer_updates_skipped"], 500 + 20)
        self.assertEqual(s["ekf_bias_resets"], 0)
        self.assertEqual(s["ekf_encoder_rows_gated"], 0)

    def test_gyro_bias_step(self):
        r = _run([SensorFault(type="gyro_bias_step", start_s=2.0, magnitude=0.05, axis=0)])
        s = r.summary
        self.check_recovers(r, 2.0, 2.0, "gyro bias step")
        self.assertEqual(s["ekf_bias_resets"], 1)
        est = r.estimation
        true = est["true_gyro_bias_filter_frame"][-1, 0]
        self.assertGreater(abs(true), 0.04)                       # the step is in the truth
        self.assertLess(abs(est["bias_estimates"][-1, 0] - true), 0.005)

    def test_accelerometer_vibration_bursts(self):
        r = _run([SensorFault(type="accelerometer_vibration", start_s=1.5, duration_s=2.0,
                              magnitude=5.0)])
        self.check_recovers(r, 1.5, 3.5, "vibration")
        self.assertEqual(r.summary["ekf_bias_resets"], 0)         # no false alarm

    def test_stuck_gyroscope_and_encoder(self):
        # A stuck encoder reads "this wheel stopped" while the others turn,
        # then jumps when it comes free: both are gated out as outliers (the
        # wheels move fast enough here: 500 stuck samples and the jump).
        r = _run([SensorFault(type="stuck", sensor="gyroscope", start_s=1.5, duration_s=0.1),
                  SensorFault(type="stuck", sensor="encoders", channels=[0], start_s=2.5,
                              duration_s=0.5)])
        self.check_recovers(r, 1.5, 3.0, "stuck gyro and encoder")
        self.assertEqual(r.summary["ekf_encoder_rows_gated"], 501)

    def test_without_the_gate_a_stuck_encoder_corrupts_the_dead_reckoning(self):
        # the gate's reason: off, the same stuck wheel drives the velocity
        # estimate off by > 1 m/s at the jump and the position by ~6 cm
        r = _run([SensorFault(type="stuck", sensor="encoders", channels=[0], start_s=2.5,
                              duration_s=0.5)], duration=3.2,
                 filter=EkfEstimatorConfig().filter.replace(encoder_gate_sigmas=0.0))
        e = r.estimation["estimated_state"] - r.states
        self.assertGreater(np.max(np.hypot(e[:, 0], e[:, 1])), 0.02)


class TestSensorsToFilter(unittest.TestCase):

    def test_the_filter_sees_the_faults_through_the_measurements(self):
        # the dropout's stale time stamp and the NaN gyro readings reach the
        # filter through the sensors' measurements vector
        faults = [SensorFault(type="encoder_dropout", start_s=0.5, duration_s=0.1),
                  SensorFault(type="non_finite", sensor="gyroscope", start_s=0.8,
                              duration_s=0.005),
                  SensorFault(type="gyro_bias_step", start_s=1.0, magnitude=0.05)]
        r = _run(faults, duration=1.5)
        self.assertIsInstance(r.estimation, dict)
        self.assertEqual(r.summary["ekf_rejected_readings"], 5)
        self.assertEqual(r.summary["ekf_encoder_updates_skipped"], 101)
        self.assertTrue(np.all(np.isfinite(r.estimation["estimated_state"])))

    def test_the_filter_reads_the_encoder_time_stamps(self):
        ekf = CmdEkf(P)
        M = ekf.measurement_layout
        self.assertEqual(M.reading_times, slice(4 + 7, 4 + 10))
        self.assertEqual(M.t_encoders, M.reading_times.start)


if __name__ == "__main__":
    unittest.main()
