"""Randomness in the Context: one seed, one reproducible run (Drake's idiom).

Every random element of an EKF diagram (the sensors' per-run errors and
per-sample noise, the fitted calibration's noise) is drawn by Drake
``RandomSource`` systems, so ``Diagram.SetRandomContext(context,
RandomGenerator(seed))`` (the runner does it with ``estimator.seed``) gives
a different, reproducible run per seed, and Drake's ``MonteCarloSimulation``
works on a diagram built once.

(a) the same seed gives a bit-identical summary, another seed another one;
(b) the runs' statistics over seeds 0-4 stay within the seed-to-seed spread
    measured before the draws moved into the Context (`OLD_RANGES`);
(c) ``MonteCarloSimulation`` over the balance_ekf diagram: distinct outcomes
    per sample, the same list for the same generator seed, and each sample
    reproduced by ``RandomSimulation`` from its generator snapshot.
"""

import dataclasses
import unittest

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import MonteCarloSimulation, RandomSimulation

from cmd_drake.diagram import build as build_diagram, make_simulator
from cmd_drake.runner import DIAGRAMS, run_scenario
from cmd_drake.scenario import load_scenario

BALANCE_EKF = DIAGRAMS / "balance_ekf.yaml"
GAP = DIAGRAMS / "gap_navigation.yaml"
#: Summary entries that measure the machine, not the run.
TIMING = ("wall_s", "realtime_factor")

#: Seed-to-seed spread of the earlier code (the sensors' draws from numpy
#: generators seeded by ``estimator.seed``), ekf seeds 0-7: (min, max).
#: balance_ekf.yaml (10 s) and gap_navigation.yaml, measured with
#: ``run_scenario(scenario, plots=False, replay=False)``.
OLD_RANGES = {
    ("balance_ekf", "rms_theta_p_estimate_error_rad"): (3.035e-4, 9.206e-4),
    ("balance_ekf", "final_position_error_m"): (5.62e-5, 9.070e-3),
    ("balance_ekf", "rms_position_error_m"): (0.49830, 0.50496),
    ("gap_navigation", "rms_position_error_m"): (5.618e-3, 8.512e-3),
    ("gap_navigation", "min_clearance_m"): (0.041541, 0.042395),
}
#: Each new run may lie this fraction of the old range's width beyond it (5
#: new draws against 8 old ones: the extremes need not nest); the mean over
#: the new seeds must lie inside the old range.  Measured with the Context's
#: draws, seeds 0-4 (0-7 in brackets): balance theta_p RMS 3.1-6.8e-4
#: (-7.7e-4) rad, final error 0.7-3.4 (-7.1) mm, RMS position 0.4999-0.5078 m
#: (the largest excess: 0.43 of the old width); gap RMS 5.2-8.6 (-10.3) mm,
#: min clearance 41.5-42.1 (-42.3) mm.
TOLERANCE = 0.5
SEEDS = range(5)


def _summary(scenario, seed):
    s = scenario.replace(random_seed=seed)
    return run_scenario(s, plots=False, replay=False).summary


def _as_measured(scenario):
    """``scenario`` with the filter and calibration `OLD_RANGES` were measured
    with (before issue 11 item 6 the scenarios ran ``calibrated: true``, the
    filter ``P_0 = 1e2 I`` and velocity ``Q`` 1e-5; the accelerometer rows
    trusted whatever the compensation's size and no persistent-innovation
    gate), so (b) still compares the draws alone."""
    ekf = scenario.estimator
    filt = ekf.filter.replace(initial_bias_std=None, Q=[1e-10, 1e-5, 1e-5, 1e-13, 1e-13],
                              compensation_tilt_scale=0.0, accelerometer_persistent_gate=0.0)
    return scenario.replace(estimator=dataclasses.replace(ekf, calibrated="ideal", filter=filt))


def _without_timing(summary):
    return {k: v for k, v in summary.items() if k not in TIMING}


class TestSeedInTheContext(unittest.TestCase):

    def test_same_seed_same_summary_other_seed_other_summary(self):
        scenario = load_scenario(BALANCE_EKF).replace(duration=2.0)
        ekf = dataclasses.replace(scenario.estimator, calibrated="ideal")
        scenario = scenario.replace(estimator=ekf)
        a, b, c = (_without_timing(_summary(scenario, seed)) for seed in (3, 3, 4))
        self.assertEqual(a, b)                                   # bit-identical
        for key in ("rms_theta_p_estimate_error_rad", "final_state", "sensor_errors",
                    "filter_calibration"):
            self.assertNotEqual(a[key], c[key], key)
        # the filter's ideal calibration is the inverse of this run's errors
        S = np.array(a["sensor_errors"]["gyro_scale"])
        M = np.array(a["sensor_errors"]["gyro_misalignment"])
        np.testing.assert_allclose(a["filter_calibration"]["gyro_correction"],
                                   M @ np.diag(1.0 / S), rtol=0, atol=1e-14)
        self.assertEqual(a["estimator_info"]["random_sources"], ["sensor_errors",
                                                                 "sensor_noise"])


class TestSpreadOverSeeds(unittest.TestCase):

    def test_statistics_stay_within_the_old_spread(self):
        runs = {"balance_ekf": _as_measured(load_scenario(BALANCE_EKF).replace(duration=10.0)),
                "gap_navigation": _as_measured(load_scenario(GAP))}
        values = {}
        for name, scenario in runs.items():
            for seed in SEEDS:
                summary = _summary(scenario, seed)
                self.assertTrue(summary["upright"], (name, seed))
                for (n, key) in OLD_RANGES:
                    if n == name:
                        values.setdefault((n, key), []).append(summary[key])
        for (name, key), (lo, hi) in OLD_RANGES.items():
            got = values[(name, key)]
            with self.subTest(scenario=name, quantity=key, values=got):
                w = TOLERANCE * (hi - lo)
                self.assertTrue(all(lo - w <= v <= hi + w for v in got))
                self.assertTrue(lo <= float(np.mean(got)) <= hi)
                self.assertGreater(np.ptp(got), 0)              # the seeds differ


class TestMonteCarlo(unittest.TestCase):
    """Drake's Monte Carlo over the balance_ekf diagram, built once.

    ``RandomSimulation`` re-draws the whole Context, which resets every
    state to its default: the plant's default state is the scenario's
    initial state (the 0.3 rad lean), so each sample starts there and steps
    to y = 1 m on the estimate.  The outcome is the final y after 2 s.
    """

    FINAL_TIME = 2.0

    @classmethod
    def setUpClass(cls):
        cls.scenario = load_scenario(BALANCE_EKF).replace(duration=cls.FINAL_TIME)
        cls.built = build_diagram(cls.scenario)

    def make_simulator(self, generator):
        return make_simulator(self.built)

    def final_y(self, system, context):
        # the plant's state output: the continuous or the discrete plant
        # (balance_ekf.yaml ships with plant_mode: discrete)
        plant = self.built.plant
        return float(plant.get_state_output_port().Eval(plant.GetMyContextFromRoot(context))[1])

    def test_distinct_reproducible_outcomes(self):
        def campaign(seed):
            return MonteCarloSimulation(make_simulator=self.make_simulator, output=self.final_y,
                                        final_time=self.FINAL_TIME, num_samples=3,
                                        generator=RandomGenerator(seed))
        first, again = campaign(11), campaign(11)
        outputs = [r.output for r in first]
        self.assertEqual(outputs, [r.output for r in again])     # identical list
        self.assertEqual(len(set(outputs)), 3)                  # distinct samples
        for y in outputs:
            self.assertGreater(y, 0.2)                          # it balanced and moved
        # it started from the scenario's lean: the same as simulate() with that seed
        self.assertGreater(self.scenario.initial_state[3], 0.2)
        # a sample is reproduced from its generator snapshot alone
        one = RandomSimulation(make_simulator=self.make_simulator, output=self.final_y,
                               final_time=self.FINAL_TIME, generator=first[1].generator_snapshot)
        self.assertEqual(one, outputs[1])


class TestMonteCarloGapNavigation(unittest.TestCase):
    """The issue's check: Drake's ``MonteCarloSimulation`` over 20 seeds of the
    gap-navigation diagram (the README's main job: TVLQR on the EKF's
    estimate) gives 20 distinct outcomes, the same list again for the same
    generator, each one a successful pass through the gap."""

    def test_twenty_distinct_reproducible_outcomes(self):
        scenario = load_scenario(DIAGRAMS / "gap_navigation.yaml")
        built = build_diagram(scenario)
        plant = built.plant
        last = scenario.reference.waypoints[-1]
        goal = (last.x, last.y)

        def final_error(system, context):
            x = plant.get_state_output_port().Eval(plant.GetMyContextFromRoot(context))
            return float(np.hypot(x[0] - goal[0], x[1] - goal[1]))

        def campaign():
            return [r.output for r in MonteCarloSimulation(
                make_simulator=lambda g: make_simulator(built), output=final_error,
                final_time=scenario.duration, num_samples=20, generator=RandomGenerator(5))]

        first = campaign()
        self.assertEqual(len(set(first)), 20)                   # 20 distinct outcomes
        self.assertEqual(first, campaign())                     # reproducible
        self.assertLess(max(first), 0.02)                       # each reaches the goal


if __name__ == "__main__":
    unittest.main()
