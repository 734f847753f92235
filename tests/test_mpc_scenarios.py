"""The MPC scenarios of thesis 6.2 (diagrams/mpc_*.yaml) on the nonlinear plant.

Every run: 0 wheel-torque limit violations at every control step, no fallback,
and the output constraints (theta_p, the (vx, vy) octagon, dphi, at their
un-tightened limits) satisfied at every logged step outside a recovery window:
none at all where nothing disturbs the robot, and after a disturbance only
until the state is first back within the limits, and never again after.  The
loop's QP back ends agree with the reference on the QPs of these runs to 1e-6.
The numbers the thesis prints are compared where we have them (stated
tolerances), our own are pinned so that a change shows.  Short runs, one
design (the preset's, n_c = n_r = 10, cached) for all but the ramp's n_r = 3
and n_r = 25 (about 20 s of LPs on a clean cache, then on disk),
and one more for every scenario closed on the EKF (the planned limits also
tightened by the estimator's measured error, `ESTIMATE_MARGINS`).
"""

import math
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.config.mpc import ESTIMATE_MARGINS
from cmd_drake.control.mpc_constraints import output_rows
from cmd_drake.control.qp_solvers import LOOP_SOLVERS, solver_available
from cmd_drake.diagram import build, simulate
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.mpc import DIAGNOSTICS, MODE_LQR, MpcQp

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
TAU = 0.1
TS = 0.035
#: The output constraints at the preset's limits (theta_p 0.3 rad, |v| 1 m/s on
#: the 8-facet polygon, dphi 4 rad/s), not the tightened ones the QP plans with.
G_OUT, _ = output_rows(0.3, 1.0, 1.0, 4.0, facets=8)


def run(name, *overrides, duration=None):
    sc = load_scenario(DIAGRAMS / f"{name}.yaml", overrides=list(overrides)
                       + ([] if solver_available("daqp") else ["controller.solver=clarabel"]))
    if duration is not None:
        sc = sc.replace(duration=duration)
    built = build(sc)
    r = simulate(built)
    r.mpc = built.controller
    return r


def output_violation(r):
    """Per logged step, the largest output-constraint violation (<= 0: satisfied)."""
    return (r.states @ G_OUT.T - 1.0).max(axis=1)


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

    def assert_within_limits(self, r, recovery_s=0.0):
        """Torques at every step; outputs at every step after the first
        ``recovery_s`` seconds (0: every step), never again violated after."""
        s = r.summary
        self.assertTrue(s["upright"])
        self.assertEqual(int(np.sum(np.abs(r.torques) > TAU * (1 + 1e-12))), 0)
        v = output_violation(r)
        after = r.times > recovery_s + 1e-9 if recovery_s > 0 else np.ones(v.size, bool)
        self.assertLessEqual(float(v[after].max()), 1e-9,
                             f"output constraint violated at t = {r.times[after][v[after] > 1e-9]}")
        self.assertEqual(s["mpc_fallback_steps"], 0)
        for key in ("terminal_set_rows", "qp_variables", "qp_constraints"):
            self.assertIsNotNone(s[key], key)
        for key in ("mpc_qp_solve_ms_median", "mpc_qp_solve_ms_p99", "mpc_qp_solve_ms_max"):
            self.assertIn(key, s)   # null when no step needed a QP
        for key in ("controller_update_ms_median", "controller_update_ms_p99",
                    "controller_update_ms_max"):
            self.assertGreater(s[key], 0.0)   # every control step has an update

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
        self.assertLess(x[:, 1].max() - 1.0, 0.02)                         # 16.0 mm
        self.assertGreaterEqual(int(np.sum(np.any(np.abs(r.torques) >= TAU * (1 - 1e-9),
                                                  axis=1))), 3)
        c_inf = D[:, len(DIAGNOSTICS) + n:len(DIAGNOSTICS) + 2 * n]
        self.assertGreater(np.abs(c_inf).max(), 1e-3)                      # at the step
        self.assertLess(np.abs(c_inf[-20:]).max(), 1e-9)                   # and back to 0
        # The limits are reached (theta_p 0.294 rad against its 0.29 rad planning
        # limit, vy 0.99 m/s) and never exceeded (assert_within_limits): the
        # author's controller (hard_first off, no margins) exceeded them by 2.4 % and
        # 4.6 % here (docs/api/guide/results.md).
        self.assertGreater(np.max(np.abs(x[:, 3])), 0.28)
        self.assertGreater(np.max(np.abs(x[:, 5])), 0.98)

    def test_fig_6_7_x_step_close_to_bang_bang_without_violation(self):
        r = Runs.get("mpc_x_step")
        self.assert_within_limits(r)
        x = r.states
        self.assertLess(abs(x[-1, 0] - 1.0), 1e-4)
        n_sat = np.sum(np.abs(r.torques) >= TAU * (1 - 1e-9), axis=1)
        self.assertGreaterEqual(int(np.sum(n_sat >= 2)), 8)

    def test_stopping_distance_from_vy_1(self):
        # Thesis 6.2: from vy = vy_max = 1 m/s "a stopping distance of 0.53 m, taking
        # 0.56 s for the system to enter S_MAS".  Ours: 0.579 m (9 % longer; 0.556 m
        # with the vy margin 0.01 before the ramp at n_r = 25 needed 0.02), entering
        # the MAS (the unconstrained optimum feasible for good) at 0.945 s, not 0.56 s
        # (README: the author's controller gives 0.377 m and 0.595 s).  vy = 1 m/s is
        # past the 0.98 m/s planning limit: the hard QP is infeasible, and the softened
        # one first raises vy (to 1.2 m/s at 35 ms, the non-minimum phase start of 6.1.8).
        r = Runs.get("mpc_vy_disturbance", "initial_state=[0,0,0,0,0,1.0,0,0]", duration=2.0)
        self.assert_within_limits(r, recovery_s=0.1)
        self.assertAlmostEqual(float(np.max(np.abs(r.states[:, 1]))), 0.579, delta=0.01)
        modes = r.held("diagnostics")[:, 2]
        last_qp = np.nonzero(modes != MODE_LQR)[0][-1]
        entered = r.torque_times[last_qp + 1]
        self.assertAlmostEqual(entered, 0.945, delta=TS + 1e-9)

    def test_vy_2_disturbance_is_recovered(self):
        r = Runs.get("mpc_vy_disturbance")
        self.assert_within_limits(r, recovery_s=0.55)     # the last violation at 0.49 s
        x = r.states
        self.assertGreater(output_violation(r)[0], 0.5)   # it did start outside
        self.assertLess(np.abs(x[-1, :2]).max(), 5e-3)

    def test_figure_of_eight_n_c_10(self):
        # Figs 6.12-6.13, n_c = 10: a lag in y; the thesis prints no number.  Ours:
        # peak theta_p 0.160 rad, RMS error over the lap 0.119 m (n_c = 28: 0.216 rad,
        # 0.034 m; docs/api/guide/results.md).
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

    def test_solve_and_update_times_cover_what_their_names_say(self):
        # The figure of eight solves a QP on a minority of its control steps: the QP
        # statistics cover those steps (the back-end call), the update statistics
        # every control step (the whole update, the LQR-mode steps included).
        r = Runs.get("mpc_figure8")
        s, mpc, stats = r.summary, r.mpc, r.mpc.stats
        # 12 s at 35 ms: updates at k Ts for k = 0..342; the torques logged: 342.
        duration = load_scenario(DIAGRAMS / "mpc_figure8.yaml").duration
        self.assertEqual(s["controller_updates"], len(mpc.update_wall_s))
        self.assertEqual(s["controller_updates"], math.ceil(duration / TS))
        self.assertEqual(s["control_steps"], s["controller_updates"] - 1)
        self.assertEqual(s["mpc_qp_steps"], len(mpc.solve_times))
        self.assertEqual(s["mpc_qp_steps"], stats["qp_steps"] + stats["fallback_steps"])
        self.assertEqual(s["mpc_qp_steps"] + stats["lqr_steps"], s["controller_updates"])
        self.assertLess(0, s["mpc_qp_steps"])
        self.assertLess(s["mpc_qp_steps"], s["controller_updates"] // 2)   # 61 of 343
        solves, updates = np.asarray(mpc.solve_times) * 1e3, np.asarray(mpc.update_wall_s) * 1e3
        self.assertEqual(s["mpc_qp_solve_ms_max"], float(np.max(solves)))
        self.assertEqual(s["mpc_qp_solve_ms_median"], float(np.median(solves)))
        self.assertEqual(s["controller_update_ms_max"], float(np.max(updates)))
        self.assertEqual(s["controller_update_ms_median"], float(np.median(updates)))
        # Each QP step's update contains its solve call (the logged steps' modes).
        modes = r.held("diagnostics")[:, DIAGNOSTICS.index("mode")]
        qp = modes != MODE_LQR
        qp_updates = updates[:modes.size][qp]
        self.assertTrue(np.all(qp_updates >= solves[:qp_updates.size]),
                        (qp_updates - solves[:qp_updates.size]).min())
        # Wall times stay out of the campaign's metrics.
        from cmd_drake.campaign.draws import metrics_from_summary
        from cmd_drake.metrics import split_timing
        metrics = metrics_from_summary(s)
        timing = split_timing(metrics)
        self.assertEqual(sorted(k for k in metrics if k.endswith("_ms_median")), [])
        self.assertIn("controller_update_ms_p99", timing)
        self.assertIn("mpc_qp_solve_ms_p99", timing)
        self.assertEqual(metrics["mpc_qp_steps"], s["mpc_qp_steps"])   # a count: a metric

    def test_infeasible_start_stays_feasible(self):
        r = Runs.get("mpc_infeasible_start")
        self.assert_within_limits(r)
        self.assertLess(r.summary["final_position_error_m"], 1e-3)

    def test_ramp_lag_shrinks_with_the_preview(self):
        # Fig 6.11: a steady lag that shrinks as n_r (= n_c) grows (n_r = 25 below).
        errs = []
        for n in (3, 10):
            r = Runs.get("mpc_ramp", f"controller.nc={n}", f"controller.nr={n}")
            self.assert_within_limits(r)
            last = r.times >= r.times[-1] - 1.0
            errs.append(float(np.mean(r.references[last, 1] - r.states[last, 1])))
        self.assertGreater(errs[0], errs[1])
        self.assertGreater(errs[1], 0.05)

    def test_ramp_long_preview_keeps_the_output_limits(self):
        # At n_r = n_c = 25 the hard QP turns infeasible from model error, and the
        # thesis' softened QP (near-free vy slacks) rode vy 1.5 % over the limit
        # (0.56-1.155 s; n_r = 35: 3.5 %).  Not a recovery: the state is within
        # the limits, so the softened QP prices its slacks (PRICED_SLACK_SCALE)
        # and the vy margin covers the 3-step model error (docs/api/guide/control.md, "The ramp at
        # n_c = n_r = 25").  The first 2 s hold every step where it went over.
        r = Runs.get("mpc_ramp", "controller.nc=25", "controller.nr=25", duration=2.0)
        self.assert_within_limits(r)

    def test_loop_solvers_agree_with_the_reference_on_closed_loop_qps(self):
        # The QPs of two real closed loops (the y step; the vy = 2 m/s disturbance,
        # whose first steps need the softened QP): every QP step's parameter from
        # the logged state, solved in order by each loop back end and by the
        # reference (Clarabel through MathematicalProgram).
        for name in ("mpc_y_step", "mpc_vy_disturbance"):
            r = Runs.get(name)
            ctrl, d = r.mpc, r.mpc.design
            modes = r.held("diagnostics")[:, 2]
            thetas = []
            for t in r.torque_times:
                i = int(np.argmin(np.abs(r.times - t)))
                if modes[i] != MODE_LQR and abs(r.times[i] - t) < 1e-9:
                    thetas.append(ctrl.parameter(r.states[i], r.references[i], t))
            self.assertGreater(len(thetas), 10)
            ref = MpcQp(d, "clarabel")
            refs = [ref.solve(th) for th in thetas]
            nplan = d.slices["s"].start
            for solver in LOOP_SOLVERS:
                if solver == "clarabel" or not solver_available(solver):
                    continue
                with self.subTest(scenario=name, solver=solver):
                    q = MpcQp(d, solver)
                    for th, (ok0, z0, J0, _, _) in zip(thetas, refs):
                        ok, z, J, _, _ = q.solve(th)
                        self.assertTrue(ok0 and ok)
                        np.testing.assert_allclose(d.first_input(z, th),
                                                   d.first_input(z0, th), atol=1e-6)
                        np.testing.assert_allclose(z[:nplan], z0[:nplan], atol=1e-6)
                        self.assertAlmostEqual(J, J0, delta=1e-6 * max(1.0, abs(J0)))

    def test_closed_on_the_ekf(self):
        # Every scenario closed on the EKF (seed 0): 0 torque violations, no fallback,
        # the outputs within their limits outside the recovery windows of the true
        # state's runs (the vy = 2 m/s start: the filter also starts at rest, 2 m/s
        # off, so the window is the first 0.6 s; the last violation is at 0.56 s).
        # The planned limits are tightened by the model's and the estimator's
        # measured errors (`ESTIMATE_MARGINS`); the estimate's error stays within
        # the latter after the filter's first 0.2 s (outside the recovery window):
        # without them, the y step exceeded vy by 4.6 %, the x step by 0.7 %, the
        # infeasible start by 0.3 % (docs/api/guide/results.md).
        margins = np.asarray(ESTIMATE_MARGINS["ekf"])
        # The stop from vy = 1 m/s (2 s): outputs violated at 0.07 and 0.14 s only.
        vy1 = ("initial_state=[0,0,0,0,0,1.0,0,0]",)
        cases = {("mpc_y_step", ()): 0.0, ("mpc_x_step", ()): 0.0,
                 ("mpc_vy_disturbance", ()): 0.6, ("mpc_vy_disturbance", vy1): 0.2,
                 ("mpc_ramp", ()): 0.0, ("mpc_figure8", ()): 0.0,
                 ("mpc_infeasible_start", ()): 0.0}
        for (name, extra), recovery_s in cases.items():
            with self.subTest(scenario=name, overrides=extra):
                r = Runs.get(name, "estimator=ekf", *extra, duration=2.0 if extra else None)
                np.testing.assert_allclose(r.mpc.design.settings.output_margins,
                                           [0.015, 0.04, 0.07, 0.07], atol=1e-12)
                self.assert_within_limits(r, recovery_s=recovery_s)
                err = np.abs(r.estimation["estimated_state"] - r.states)[:, 3:7]
                after = r.times >= max(0.2, recovery_s)
                self.assertTrue(np.all(err[after].max(axis=0) <= margins),
                                f"estimate error {err[after].max(axis=0)} over {margins}")
                self.assertIn("rms_theta_p_estimate_error_rad", r.summary)

if __name__ == "__main__":
    unittest.main()
