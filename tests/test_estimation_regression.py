"""The estimation loops give the results they were recorded with, seed for
seed, on any machine.

`tests/data/pre_issue9_estimation.json` holds, for the cases in `CASES`, the
summaries and every 10th logged sample of the true state and the estimate
(``python -m tests.test_estimation_regression --record [CASE ...]`` rewrites
the named cases, default all, with the code on the path; CHANGELOG.md says
when and why each re-recording was made).  Same seed, same draws: every
random number comes from the Context's ``RandomSource`` s, so two runs differ
only by floating-point rounding, which the closed loop carries along but does
not grow, and which the BLAS kernel changes (OpenBLAS picks one per CPU; CI
runs these tests under ``OPENBLAS_CORETYPE`` Haswell and Sandybridge).
`TOLERANCE` states how far they may differ; BENCHMARKS.md ("Results on
other BLAS kernels") has the measured spread.

Two computations were made independent of rounding so that this holds:
the ``timing: optimize`` durations are taken to the optimum itself
(`cmd_drake.planning.timing.optimize_segment_times`, Newton polish), not
only to the descent's tolerance, and the encoders quantise to the nearest
count (a robot at rest at zero sits mid-count, not on an edge where a
torque of 1e-16 N m decides the first count).  What stays machine-dependent
is a quantised loop at rest: a nearly still wheel at a count's edge ticks
when rounding says; gap navigation's settled end is held to that measured
spread (`AT_REST`).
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
#: summary number (m, rad, m/s, rad/s, N m): rounding.  Measured across the
#: OpenBLAS kernels Haswell, Sandybridge, SkylakeX and Prescott (the
#: largest pairwise difference of any case): 8e-11 on gap_navigation (its
#: plan's durations), 2e-11 on the full loop (cogging and friction at rest
#: amplify rounding), 3e-14 elsewhere.
TOLERANCE = 1e-9
#: The full loop as `diagrams/balance_full.yaml` runs it (``plant_mode:
#: discrete``) against the record of the continuous loop: more than rounding,
#: since the compensation then reads the estimate once per tick instead of at
#: every integrator stage (tests/test_discrete_plant.py, `FULL_LOOP` there):
#: largest state difference, estimate difference and summary numbers, about
#: twice the measured differences (1.4e-3, 4.2e-3 (vy, m/s), and 5.1e-5 m in
#: the final position error: 0.587 / 0.638 mm; with the fitted wheel radius
#: 2.2e-3, 5.4e-3 and 1.5e-4 m: 1.906 / 1.758 mm -- that end error moves by
#: 0.7 mm when the wheel radius the filter is given moves by 1e-5).
FULL_DISCRETE = {"states": 3e-3, "estimates": 8e-3, "numbers": 3e-4}
#: Gap navigation after its plan (t >= 3 s: the robot balancing at the goal,
#: its wheels all but still): a quantised loop at rest dithers about an encoder
#: count's edge, and when a nearly still wheel crosses it, rounding decides
#: the tick (measured: the Prescott kernel against the three others, seed 0,
#: a count 38 ms after the plan's end: states 7.9e-4 (velocities), estimates
#: 6.9e-3 (velocities), summary numbers 1.0e-6 (the final position estimate);
#: every other pair and case 8e-11).  These samples and the summary numbers
#: are held to about three times that spread; the motion before, to
#: `TOLERANCE`.
AT_REST = {"states": 3e-3, "estimates": 2e-2, "numbers": 5e-6}
GAP_PLAN_END_S = 3.0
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
    return s.replace(estimator=dataclasses.replace(s.estimator, faults=list(FAULTS)))


def _fitted():
    s = _balance_ekf(duration=3.0)
    return s.replace(estimator=dataclasses.replace(s.estimator, calibrated="fitted"))


def _gap():
    return load_scenario(DIAGRAMS / "gap_navigation.yaml")


#: name -> (scenario factory, seed, the record to compare with (default: the
#: name), the tolerances (default `TOLERANCE`; ``at_rest_from``: the time from
#: which `AT_REST` holds)).  The scenario files run as they
#: ship (balance_ekf.yaml and gap_navigation.yaml: ``plant_mode: discrete``);
#: ``*_continuous`` the same loops on the continuous plant.
CASES = {
    "balance_ekf_seed0": (_balance_ekf, 0, None, None),
    "balance_ekf_seed1": (_balance_ekf, 1, None, None),
    "balance_ekf_continuous_seed0": (lambda: _balance_ekf(plant_mode="continuous"), 0,
                                     "balance_ekf_seed0", None),
    "gap_navigation_seed0": (_gap, 0, None, {"at_rest_from": GAP_PLAN_END_S}),
    "gap_navigation_seed3": (_gap, 3, None, {"at_rest_from": GAP_PLAN_END_S}),
    "gap_navigation_continuous_seed3": (lambda: _gap().replace(plant_mode="continuous"), 3,
                                        "gap_navigation_seed3",
                                        {"at_rest_from": GAP_PLAN_END_S}),
    "balance_full_seed0": (_full, 0, None, None),
    "balance_full_discrete_seed0": (lambda: load_scenario(DIAGRAMS / "balance_full.yaml"), 0,
                                    "balance_full_seed0", FULL_DISCRETE),
    "balance_ekf_faults_seed0": (_faults, 0, None, None),
    "balance_ekf_fitted_seed2": (_fitted, 2, None, None),
}
#: The cases recorded (`record`): those without a record of another name.
RECORDED = [name for name, case in CASES.items() if case[2] is None]


def run_case(name, scenario=None, times=False):
    """``(summary, states every 10th, estimates every 10th)`` of a case, and
    their times with ``times``."""
    factory, seed = CASES[name][:2]
    scenario = factory() if scenario is None else scenario
    r = run_scenario(scenario, plots=False, replay=False, seed=seed)
    out = (r.summary, r.states[::10], r.estimation["estimated_state"][::10])
    return out + (r.times[::10],) if times else out


def _jsonable(summary):
    return {k: summary.get(k) for k in NUMBERS + COUNTS + ("final_state",)
            if summary.get(k) is not None}


def record(names=None):
    """Record ``names`` (default: every case in `RECORDED`) into `RECORD_FILE`,
    keeping the record of every other case."""
    out = json.loads(RECORD_FILE.read_text()) if names and RECORD_FILE.is_file() else {}
    out = {"commit": None, "cases": out.get("cases", {})}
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


def differences(name, summary, states, est, old, moving=None):
    """The largest absolute differences against the record ``old``; with
    ``moving`` (a mask of the samples), also ``states_at_rest`` and
    ``estimates_at_rest`` over the other samples, which ``states`` and
    ``estimates`` then leave out."""
    moving = np.ones(len(states), dtype=bool) if moving is None else np.asarray(moving)
    d = {}
    for key, new, rec in (("states", states, old["states_every_10"]),
                          ("estimates", est, old["estimates_every_10"])):
        diff = np.max(np.abs(new - np.asarray(rec)), axis=1)
        d[key] = float(np.max(diff[moving], initial=0.0))
        if not moving.all():
            d[f"{key}_at_rest"] = float(np.max(diff[~moving]))
    for key in NUMBERS:
        if key in old["summary"]:
            d[key] = abs(summary[key] - old["summary"][key])
    return d


class SameEstimationResultsAsBeforeTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.record = json.loads(RECORD_FILE.read_text())["cases"]

    def check_case(self, name):
        _, _, recorded, tolerance = CASES[name]
        old = self.record[recorded or name]
        summary, states, est, times = run_case(name, times=True)
        self.assertEqual(states.shape, np.shape(old["states_every_10"]))
        tol = dict(tolerance or {})
        moving = None
        if "at_rest_from" in tol:
            moving = times < tol.pop("at_rest_from") - 1e-9
            self.assertTrue(moving.any() and not moving.all())
            tol.update({"states_at_rest": AT_REST["states"],
                        "estimates_at_rest": AT_REST["estimates"],
                        "numbers": AT_REST["numbers"]})
        for key, value in differences(name, summary, states, est, old, moving).items():
            limit = tol.get(key, tol.get("numbers", TOLERANCE))
            self.assertLessEqual(value, limit, f"{name}: {key}")
        for key in COUNTS:
            if key in old["summary"]:
                self.assertEqual(summary[key], old["summary"][key], f"{name}: {key}")
        self.assertTrue(all(math.isfinite(v) for v in summary["final_state"]))


# One test per case (test_<case>), so that a parallel runner spreads them.
for _name in CASES:
    setattr(SameEstimationResultsAsBeforeTest, f"test_{_name}",
            lambda self, name=_name: self.check_case(name))


if __name__ == "__main__":
    if "--record" in sys.argv:
        record([a for a in sys.argv[1:] if a != "--record"] or None)
    else:
        unittest.main()
