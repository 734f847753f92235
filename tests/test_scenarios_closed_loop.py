"""Every trajectory scenario in diagrams/ in closed loop, on the true state and
on the EKF's estimate (issue 3's tracking bounds; issue 4: "the later scenarios
stay upright and meet their tracking bounds when closed on the estimate").

Bounds are stated with the values measured when they were set; the thesis
gives no numbers for the square and nine-waypoint runs, so those carry the
1 cm bound of the gap scenario on the true state.
"""

import math
import unittest

import numpy as np

from cmd_drake.runner import DIAGRAMS, run_scenario
from cmd_drake.scenario import load_scenario, override_scenario

# scenario -> (RMS bound on the true state, RMS bound on the estimate), m
TRACKING_BOUNDS = {
    "square": (0.01, 0.015),          # measured 3.9 mm / 7.5 mm
    "nine_waypoints": (0.01, 0.015),  # measured 5.2 mm / 9.7 mm
    "pirouette": (0.01, 0.015),       # measured 3.5 mm / 9.3 mm
}


def _run(name, estimator):
    scenario = override_scenario(load_scenario(DIAGRAMS / f"{name}.yaml"), [f"estimator={estimator}"])
    return run_scenario(scenario).summary


class TrajectoryScenariosTest(unittest.TestCase):

    def _check(self, name, estimator, bound):
        s = _run(name, estimator)
        self.assertTrue(s["upright"], name)
        self.assertLess(s["rms_position_error_m"], bound, name)
        self.assertLess(s["final_position_error_m"], 0.02, name)
        return s

    def test_on_the_true_state(self):
        for name, (bound, _) in TRACKING_BOUNDS.items():
            with self.subTest(name):
                self._check(name, "none", bound)

    def test_on_the_estimate(self):
        for name, (_, bound) in TRACKING_BOUNDS.items():
            with self.subTest(name):
                s = self._check(name, "ekf", bound)
                self.assertLess(s["rms_theta_p_estimate_error_rad"], 0.005)
                self.assertLess(s["final_position_estimate_error_m"], 0.03)
                if name == "pirouette":
                    # Fig 7.19: (0, 0, 0) -> (0, 2, 4 pi) within 2 cm.
                    x = np.asarray(s["final_state"])
                    self.assertLess(math.hypot(x[0], x[1] - 2.0), 0.02)
                    self.assertLess(abs(x[2] - 4 * math.pi), 0.05)


class GapNavigationSeedsTest(unittest.TestCase):

    def test_gap_on_the_estimate_over_sensor_seeds(self):
        """The README's main job holds its bounds for other sensor-noise seeds
        too, not only the scenario's seed 0 (measured 5.6-8.5 mm, 41-42 mm)."""
        scenario = load_scenario(DIAGRAMS / "gap_navigation.yaml")
        for seed in range(1, 5):
            with self.subTest(seed=seed):
                s = run_scenario(scenario.replace(random_seed=seed)).summary
                self.assertTrue(s["upright"])
                self.assertLess(s["rms_position_error_m"], 0.01)
                self.assertGreater(s["min_clearance_m"], 0.02)


if __name__ == "__main__":
    unittest.main()
