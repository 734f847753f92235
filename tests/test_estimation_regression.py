"""The estimation loops give the results they gave before their speed-up
(issue 9), seed for seed.

`tests/data/pre_issue9_estimation.json` holds, for the cases in `CASES`, the
summaries and every 10th logged sample of the true state and the estimate
recorded with commit c459466 (before the sensors' and the filter's arithmetic
was compiled; ``python -m tests.test_estimation_regression --record``
rewrites it with the code on the path).  Same seed, same draws: every random
number comes from the Context's ``RandomSource`` s, so the runs differ only
by floating-point rounding (compiled arithmetic instead of numpy and Python
scalars: other operation orders, no BLAS), which the closed loop carries
along but does not grow.  `TOLERANCE` states how far they may differ.

Re-recorded deliberately for issue 11 item 6 (branch helper-d, on 0da2c84
plus the calibration commit): the filter's defaults changed (``P_0`` of the
gyro biases from ``initial_bias_std``, velocity ``Q`` 1e-4) and the EKF
scenarios run ``calibrated: fitted`` with the reversed rig turns and the
upright pose, so every
case's numbers moved (e.g. gap_navigation seed 0 RMS tracking 5.18 ->
3.69 mm, balance_ekf seed 0 final error 3.4 -> 0.57 mm);
the record checks the compiled loops against themselves from there on.

Re-recorded deliberately for issue 11's pushes (branch helper-j), the case
``balance_ekf_faults_seed0`` only: the filter's accelerometer chi-square gate
and the bias-step detector's persistence (`EkfParameters`) change the fault
run (18 vibrating accelerometer readings gated, the bias-step reset 0.15 s
later): final position error 72.3 -> 15.9 mm, RMS lean estimate error
5.67e-3 -> 4.09e-3 rad (max 0.0200 -> 0.0161), final dead-reckoning error
0.6 -> 3.5 mm; every other case unchanged (the gate never fires there).
"""

import dataclasses
import json
import math
import sys
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.config.actuators import ActuatorsConfig
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.faults import SensorFault

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"
RECORD_FILE = ROOT / "tests" / "data" / "pre_issue9_estimation.json"
#: Largest absolute difference allowed in any logged state, estimate or
#: summary number (m, rad, m/s, rad/s, N m), the same loop before and after:
#: rounding (measured after the change: 2.0e-10 on the full loop, whose
#: cogging and friction at rest amplify it, 4e-13 elsewhere).
TOLERANCE = 1e-9
#: The full loop as `diagrams/balance_full.yaml` runs it (``plant_mode:
#: discrete``) against the record of the continuous loop: more than rounding,
#: since the compensation then reads the estimate once per tick instead of at
#: every integrator stage (tests/test_discrete_plant.py, `FULL_LOOP` there):
#: largest state difference, and summary numbers.  Estimates 6e-3: since
#: issue 11 item 6 the velocity estimate follows the encoders more closely
#: (velocity Q 1e-4), and with the fitted calibration the two loops' vy
#: estimates differ by up to 4.2e-3 m/s (vx 2.7e-3; the positions 1e-5).
FULL_DISCRETE = {"states": 3e-3, "estimates": 6e-3, "numbers": 5e-5}
#: Counts (steps, skipped updates, saturated steps) must be equal.
COUNTS = ("ekf_steps", "ekf_rejected_readings", "ekf_encoder_updates_skipped",
          "ekf_accelerometer_updates_skipped", "ekf_bias_resets", "ekf_encoder_rows_gated",
          "saturated_steps", "control_steps", "upright")
NUMBERS = ("max_abs_theta_p_rad", "max_abs_tau_Nm", "final_position_error_m",
           "rms_position_error_m", "min_clearance_m", "rms_theta_p_estimate_error_rad",
           "max_abs_theta_p_estimate_error_rad", "final_position_estimate_error_m",
           "final_yaw_estimate_error_rad")

FAULTS = [SensorFault(type="encoder_dropout", start_s=1.5, duration_s=0.1),
          SensorFault(type="stuck", sensor="accelerometer", start_s=2.0, duration_s=0.5),
          SensorFault(type="non_finite", sensor="gyroscope", start_s=2.6, duration_s=0.01),
          SensorFault(type="non_finite", sensor="accelerometer", value="inf", start_s=2.7,
                      duration_s=0.02),
          SensorFault(type="non_finite", sensor="encoders", channels=[1], start_s=2.8,
                      duration_s=0.03),
          SensorFault(type="gyro_bias_step", start_s=3.0, magnitude=0.05, axis=0),
          SensorFault(type="accelerometer_vibration", start_s=3.5, duration_s=1.0,
                      magnitude=5.0),
          SensorFault(type="stuck", sensor="encoders", channels=[0], start_s=4.8,
                      duration_s=0.1)]


def _balance_ekf(**changes):
    return load_scenario(DIAGRAMS / "balance_ekf.yaml").replace(**changes)


def _full():
    """The full loop as recorded: balance_ekf.yaml through the motors with
    compensation, the continuous plant (the pre-change code had no other)."""
    return _balance_ekf(name="balance_full", actuators=ActuatorsConfig(compensation=True),
                        plant_mode="continuous")


def _faults():
    s = _balance_ekf(duration=6.0)
    return s.replace(ekf=dataclasses.replace(s.ekf, faults=list(FAULTS)))


def _fitted():
    s = _balance_ekf(duration=3.0)
    return s.replace(ekf=dataclasses.replace(s.ekf, calibrated="fitted"))


def _gap():
    return load_scenario(DIAGRAMS / "gap_navigation.yaml")


#: name -> (scenario factory, seed, the record to compare with (default: the
#: name), the tolerance (default `TOLERANCE`)).  The scenario files run as they
#: ship (balance_ekf.yaml and gap_navigation.yaml: ``plant_mode: discrete``);
#: ``*_continuous`` the same loops on the continuous plant.
CASES = {
    "balance_ekf_seed0": (_balance_ekf, 0, None, None),
    "balance_ekf_seed1": (_balance_ekf, 1, None, None),
    "balance_ekf_continuous_seed0": (lambda: _balance_ekf(plant_mode="continuous"), 0,
                                     "balance_ekf_seed0", None),
    "gap_navigation_seed0": (_gap, 0, None, None),
    "gap_navigation_seed3": (_gap, 3, None, None),
    "gap_navigation_continuous_seed3": (lambda: _gap().replace(plant_mode="continuous"), 3,
                                        "gap_navigation_seed3", None),
    "balance_full_seed0": (_full, 0, None, None),
    "balance_full_discrete_seed0": (lambda: load_scenario(DIAGRAMS / "balance_full.yaml"), 0,
                                    "balance_full_seed0", FULL_DISCRETE),
    "balance_ekf_faults_seed0": (_faults, 0, None, None),
    "balance_ekf_fitted_seed2": (_fitted, 2, None, None),
}
#: The cases recorded (`record`): those without a record of another name.
RECORDED = [name for name, case in CASES.items() if case[2] is None]


def run_case(name, scenario=None):
    """``(summary, states every 10th, estimates every 10th)`` of a case."""
    factory, seed = CASES[name][:2]
    scenario = factory() if scenario is None else scenario
    r = run_scenario(scenario, plots=False, replay=False, seed=seed)
    return r.summary, r.states[::10], r.estimation["estimated_state"][::10]


def _jsonable(summary):
    return {k: summary.get(k) for k in NUMBERS + COUNTS + ("final_state",)
            if summary.get(k) is not None}


def record(names=None):
    out = {"commit": None, "cases": {}}
    try:
        import subprocess
        out["commit"] = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                                       capture_output=True, text=True).stdout.strip()
    except OSError:
        pass
    for name in names or RECORDED:
        summary, states, est = run_case(name)
        out["cases"][name] = {"summary": _jsonable(summary), "states_every_10": states.tolist(),
                              "estimates_every_10": est.tolist()}
        print(name, "recorded", file=sys.stderr)
    RECORD_FILE.write_text(json.dumps(out, indent=0))


def differences(name, summary, states, est, old):
    """The largest absolute differences against the record ``old``."""
    d = {"states": float(np.max(np.abs(states - np.asarray(old["states_every_10"])))),
         "estimates": float(np.max(np.abs(est - np.asarray(old["estimates_every_10"]))))}
    for key in NUMBERS:
        if key in old["summary"]:
            d[key] = abs(summary[key] - old["summary"][key])
    return d


class SameEstimationResultsAsBeforeTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.record = json.loads(RECORD_FILE.read_text())["cases"]

    def test_every_case(self):
        for name, (_, _, recorded, tolerance) in CASES.items():
            with self.subTest(case=name):
                old = self.record[recorded or name]
                summary, states, est = run_case(name)
                self.assertEqual(states.shape, np.shape(old["states_every_10"]))
                tol = tolerance or {}
                for key, value in differences(name, summary, states, est, old).items():
                    limit = tol.get(key, tol.get("numbers", TOLERANCE))
                    self.assertLessEqual(value, limit, f"{name}: {key}")
                for key in COUNTS:
                    if key in old["summary"]:
                        self.assertEqual(summary[key], old["summary"][key], f"{name}: {key}")
                self.assertTrue(all(math.isfinite(v) for v in summary["final_state"]))


if __name__ == "__main__":
    if "--record" in sys.argv:
        record([a for a in sys.argv[1:] if a != "--record"] or None)
    else:
        unittest.main()
