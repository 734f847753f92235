"""The co-designed layout (diagrams/design/beat_prototype_params.yaml) beats the
prototype on its stated objective and balances on the EKF in the scenario
diagrams/design/optimized_balance_ekf.yaml (a short run)."""

import math
import unittest
from pathlib import Path

from cmd_drake.design import optimize as O
from cmd_drake.design.motors import load_motors
from cmd_drake.params import CmdParameters

DESIGN = Path(__file__).resolve().parents[1] / "diagrams" / "design"


class BeatPrototypeTest(unittest.TestCase):

    def test_stated_margins(self):
        """+8.1 % acceleration-set volume, +8.2 % yaw authority, cruise power no
        higher than the prototype's (0.5 m/s along b_x): docs/api/guide/design.md."""
        spec = O.DesignSpec.load(DESIGN / "beat_prototype.yaml")
        P = CmdParameters.load(DESIGN / "beat_prototype_params.yaml")
        tau = load_motors()[0].torque_limit(spec.current_limit)
        v = O.objectives(P, spec.cruise_velocity, tau)
        ref = O.prototype_objectives(spec)
        self.assertAlmostEqual(100 * (v["accel_volume"] / ref["accel_volume"] - 1), 8.09, delta=0.05)
        self.assertAlmostEqual(100 * (v["yaw_authority"] / ref["yaw_authority"] - 1), 8.20, delta=0.05)
        self.assertLessEqual(v["cruise_power"], ref["cruise_power"] * (1 + 1e-6))
        self.assertLessEqual(O.total_mass(P), spec.bounds.total_mass)
        self.assertLessEqual(P.l[-1] - P.l[0], spec.bounds.max_wheel_span + 1e-9)


class OptimizedScenarioTest(unittest.TestCase):

    def test_balances_on_the_ekf(self):
        from cmd_drake.runner import run_scenario
        from cmd_drake.scenario import load_scenario
        scenario = load_scenario(DESIGN / "optimized_balance_ekf.yaml").replace(duration=2.0)
        P = CmdParameters.load(DESIGN / "beat_prototype_params.yaml")
        self.assertEqual(scenario.plant.alpha, P.alpha)
        self.assertEqual(scenario.estimator.type, "ekf")
        s = run_scenario(scenario).summary
        self.assertTrue(s["upright"])
        self.assertLess(s["rms_theta_p_estimate_error_rad"], 0.005)
        self.assertLessEqual(s["max_abs_tau_Nm"], 0.1 + 1e-12)
        self.assertTrue(math.isfinite(s["final_position_error_m"]))


if __name__ == "__main__":
    unittest.main()
