"""Every scenario in diagrams/ gives the states it gave before the one-spine
refactor (issue 8), recorded in tests/data/pre_spine_summaries.json from
commit 0d72349 (the runner then had its own builder).

Deterministic scenarios: the same integrator, so the logged states (every
100th sample) and the summary numbers must agree to 1e-9.  Scenarios with
random elements (the EKF's sensors: ``estimator: ekf``) draw their noise from
the Context since the refactor, so their draws differ; for them the test
checks the statistics against the seed-to-seed spread of the old code
(tests/test_random_context.py measures it) instead.
"""

import json
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RECORD = json.loads((ROOT / "tests" / "data" / "pre_spine_summaries.json").read_text())
TOL = 1e-9
NUMBERS = ("max_abs_theta_p_rad", "max_abs_tau_Nm", "final_position_error_m",
           "rms_position_error_m", "min_clearance_m", "duration_s", "rms_velocity_error_rel",
           "final_velocity_error_mps")


def random_elements(scenario) -> bool:
    return scenario.estimator is not None


class SameStatesAsBeforeTest(unittest.TestCase):

    def test_every_recorded_scenario_still_exists(self):
        names = {p.stem for p in (ROOT / "diagrams").glob("*.yaml")}
        self.assertLessEqual(set(RECORD["scenarios"]), names)

    def test_enough_deterministic_scenarios(self):
        names = [n for n in RECORD["scenarios"]
                 if not random_elements(load_scenario(ROOT / "diagrams" / f"{n}.yaml"))]
        self.assertGreaterEqual(len(names), 11)

    def check_scenario(self, name):
        old = RECORD["scenarios"][name]
        scenario = load_scenario(ROOT / "diagrams" / f"{name}.yaml")
        planned = scenario.reference is not None and scenario.reference.type == "trajectory"
        if planned and not scenario.reference.path().is_file():
            self.skipTest(f"reference file {scenario.reference.path()} is absent (it "
                          f"ships in ../shared, not in the repository)")
        r = run_scenario(scenario, plots=False, replay=False)
        np.testing.assert_allclose(r.states[::100], old["states_every_100"], rtol=0, atol=TOL)
        np.testing.assert_allclose(r.summary["final_state"], old["final_state"], rtol=0,
                                   atol=TOL)
        for key in NUMBERS:
            if old.get(key) is not None:
                self.assertAlmostEqual(r.summary[key], old[key], delta=TOL, msg=key)
        for key in ("saturated_steps", "control_steps", "upright"):
            self.assertEqual(r.summary[key], old[key], key)


# One test per recorded deterministic scenario (test_<name>), so that a
# parallel runner spreads them over its workers.
for _name in sorted(RECORD["scenarios"]):
    if not random_elements(load_scenario(ROOT / "diagrams" / f"{_name}.yaml")):
        setattr(SameStatesAsBeforeTest, f"test_{_name}",
                lambda self, name=_name: self.check_scenario(name))


if __name__ == "__main__":
    unittest.main()
