"""The MPC scenarios of thesis 6.2 (diagrams/mpc_*.yaml) on the nonlinear plant.

Every run: 0 wheel-torque limit violations at every control step, no fallback;
the numbers the thesis prints are compared where we have them (stated
tolerances), our own are pinned so that a change shows.  Short runs, one
design (the preset's, n_c = n_r = 10, cached) for all but the ramp's n_r = 3.
"""

import unittest
from pathlib import Path

import numpy as np

from cmd_drake.control.qp_solvers import solver_available
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.mpc import DIAGNOSTICS, MODE_LQR

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
TAU = 0.1
TS = 0.035


def run(name, *overrides, duration=None):
    sc = load_scenario(DIAGRAMS / f"{name}.yaml", overrides=list(overrides)
                       + ([] if solver_available("daqp") else ["controller.solver=clarabel"]))
    return run_scenario(sc, duration=duration)


class Runs:
    """One run per scenario for the whole module."""

    cache = {}

    @classmethod
    def get(cls, name, *overrides, duration=None):
        key = (name, overrides, duration)
        if key not in cls.cache:
            cls.cache[key] = run(name, *overrides, duration=duration)
        return cls.cache[key]


class CommonTest(unittest.TestCase):

    def assert_within_limits(self, r):
        s = r.summary
        self.assertTrue(s["upright"])
        self.assertEqual(int(np.sum(np.abs(r.torques) > TAU * (1 + 1e-12))), 0)
        self.assertEqual(s["mpc_fallback_steps"], 0)
        for key in ("terminal_set_rows", "qp_variables", "qp_constraints"):
            self.assertIsNotNone(s[key], key)
        for key in ("mpc_solve_ms_median", "mpc_solve_ms_p99", "mpc_solve_ms_max"):
            self.assertIn(key, s)   # null when no step needed a QP

    def test_fig_6_5_y_step(self):
        r = Runs.get("mpc_y_step")
        self.assert_within_limits(r)
        t, x = r.times, r.states
        n = r.torques.shape[1]
        D = r.held("diagnostics")
        # The preview sees the step n_r steps ahead: the robot leans before t = 2 s.
        before = (t > 2.0 - 10 * TS) & (t < 2.0)
        self.assertGreater(np.max(np.abs(x[before, 3])), 0.02)
        self.assertLess(abs(x[-1, 1] - 1.0), 1e-4)
        self.assertLess(x[:, 1].max() - 1.0, 0.02)                         # 12.8 mm
        self.assertGreaterEqual(int(np.sum(np.any(np.abs(r.torques) >= TAU * (1 - 1e-9),
                                                  axis=1))), 3)
        c_inf = D[:, len(DIAGNOSTICS) + n:len(DIAGNOSTICS) + 2 * n]
        self.assertGreater(np.abs(c_inf).max(), 1e-3)                      # at the step
        self.assertLess(np.abs(c_inf[-20:]).max(), 1e-9)                   # and back to 0
        # Soft limits: exceeded by a little while braking (theta_p 0.307 rad, vy 1.046
        # m/s), then re-established.
        self.assertLess(np.max(np.abs(x[:, 3])), 0.3 * 1.03)
        self.assertLess(np.max(np.abs(x[:, 5])), 1.0 * 1.06)
        late = t > 4.0
        self.assertTrue(np.all(np.abs(x[late, 3]) <= 0.3) and np.all(np.abs(x[late, 5]) <= 1.0))

    def test_fig_6_7_x_step_close_to_bang_bang_without_violation(self):
        r = Runs.get("mpc_x_step")
        self.assert_within_limits(r)
        x = r.states
        self.assertLess(abs(x[-1, 0] - 1.0), 1e-4)
        self.assertLess(np.max(np.abs(x[:, 4])), 1.0 * 1.001)               # vx <= 1 m/s
        n_sat = np.sum(np.abs(r.torques) >= TAU * (1 - 1e-9), axis=1)
        self.assertGreaterEqual(int(np.sum(n_sat >= 2)), 8)

    def test_stopping_distance_from_vy_1(self):
        # Thesis 6.2: from vy = vy_max = 1 m/s "a stopping distance of 0.53 m, taking
        # 0.56 s for the system to enter S_MAS".  Ours: 0.377 m (not reproduced:
        # 29 % shorter), entering the MAS (the unconstrained optimum feasible for good)
        # at 0.595 s, one 35 ms step after the thesis' 0.56 s.
        r = Runs.get("mpc_vy_disturbance", "initial_state=[0,0,0,0,0,1.0,0,0]", duration=2.0)
        self.assert_within_limits(r)
        self.assertAlmostEqual(float(np.max(np.abs(r.states[:, 1]))), 0.377, delta=0.01)
        modes = r.held("diagnostics")[:, 2]
        last_qp = np.nonzero(modes != MODE_LQR)[0][-1]
        entered = r.torque_times[last_qp + 1]
        self.assertAlmostEqual(entered, 0.56, delta=TS + 1e-9)

    def test_vy_2_disturbance_is_recovered(self):
        r = Runs.get("mpc_vy_disturbance")
        self.assert_within_limits(r)
        x = r.states
        self.assertLess(np.abs(x[-1, :2]).max(), 5e-3)
        late = r.times > 2.5
        self.assertTrue(np.all(np.abs(x[late, 5]) <= 1.0))

    def test_figure_of_eight_n_c_10(self):
        # Figs 6.12-6.13, n_c = 10: a lag in y; the thesis prints no number.  Ours:
        # peak theta_p 0.160 rad, RMS error over the lap 0.119 m (n_c = 28: 0.216 rad,
        # 0.034 m; README).
        r = Runs.get("mpc_figure8")
        self.assert_within_limits(r)
        ref = load_scenario(DIAGRAMS / "mpc_figure8.yaml").reference
        lap = r.times <= ref.period_s
        err = np.linalg.norm(r.states[:, :2] - ref.poses(r.times)[:, :2], axis=1)
        self.assertAlmostEqual(float(np.max(np.abs(r.states[:, 3]))), 0.160, delta=0.005)
        self.assertAlmostEqual(float(np.sqrt(np.mean(err[lap] ** 2))), 0.119, delta=0.005)
        self.assertLess(err[-1], 1e-3)
        # The source and the preview hook are the same function.
        np.testing.assert_allclose(r.references[:, :3], ref.poses(r.times), atol=1e-12)

    def test_infeasible_start_stays_feasible(self):
        r = Runs.get("mpc_infeasible_start")
        self.assert_within_limits(r)
        self.assertLess(r.summary["final_position_error_m"], 1e-3)
        self.assertLess(np.max(np.abs(r.states[:, 4:6])), 1.0 * 1.01)

    def test_ramp_lag_shrinks_with_the_preview(self):
        # Fig 6.11: a steady lag that shrinks as n_r (= n_c) grows.
        errs = []
        for n in (3, 10):
            r = Runs.get("mpc_ramp", f"controller.nc={n}", f"controller.nr={n}")
            self.assert_within_limits(r)
            last = r.times >= r.times[-1] - 1.0
            errs.append(float(np.mean(r.references[last, 1] - r.states[last, 1])))
        self.assertGreater(errs[0], errs[1])
        self.assertGreater(errs[1], 0.05)

    def test_closed_on_the_ekf(self):
        r = Runs.get("mpc_y_step", "estimator=ekf", duration=4.0)
        self.assert_within_limits(r)
        self.assertIn("rms_theta_p_estimate_error_rad", r.summary)


if __name__ == "__main__":
    unittest.main()
