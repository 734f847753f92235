"""The thesis' MPC (6.1, preset thesis_simulation) against the numbers of 6.2.

Runs the scenarios of diagrams/mpc_*.yaml on the nonlinear plant and prints
(and writes to ``--out``: ``mpc_thesis.json``, ``ramp_sweep.png``, one
``<case>/`` folder of run outputs each) what the thesis reports:

* ``stopping``: regulation from vy = 1 m/s (the thesis' case: 0.53 m, 0.56 s to
  enter S_MAS) and from vy = 2 m/s (diagrams/mpc_vy_disturbance.yaml): the
  stopping distance (largest |y|) and the time from which the unconstrained
  optimum stays feasible (the state has entered the MAS; mode 0 for good);
* ``ramp_sweep``: the y ramp of Fig 6.11 (0.03 m per step) for n_c = n_r in
  {1, 2, 3, 5, 8, 12, 18, 25, 35}: the tracking error over the last second of 5 s
  (the thesis: it vanishes near n_r = 18);
* ``figure8``: the lemniscate of Figs 6.12-6.13 with n_c = n_r = 10 and 28: peak
  theta_p, RMS and largest position error over the lap;
* ``steps``: Figs 6.5 and 6.7 (y and x steps) and the infeasible start;
* ``ekf``: every MPC scenario closed on the EKF's estimate (``estimator=ekf``).

    python examples/mpc_thesis.py [--case all|stopping|ramp_sweep|figure8|steps|ekf] [--out DIR]
    python examples/mpc_thesis.py --smoke            # one short run (tests)

The designs of long horizons take up to a minute of LPs the first time (then
cached on disk; `cmd_drake.config.mpc.cached_design`).
"""

import argparse
import json
from pathlib import Path

import numpy as np

from cmd_drake.control.mpc_constraints import output_rows
from cmd_drake.runner import run_scenario
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.mpc import MODE_LQR

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
RAMP_NR = (1, 2, 3, 5, 8, 12, 18, 25, 35)
#: The output constraints at the thesis preset's limits (not the tightened ones).
G_OUT, _ = output_rows(0.3, 1.0, 1.0, 4.0, facets=8)


def run(name, out, overrides=(), duration=None, plots=True):
    sc = load_scenario(DIAGRAMS / f"{name}.yaml", overrides=list(overrides))
    folder = None if out is None else out / (name + "".join(
        "_" + o.split("=")[0].split(".")[-1] + o.split("=")[1] for o in overrides
        if not o.startswith("initial_state")))
    return run_scenario(sc, out_dir=folder, duration=duration, replay=False, plots=plots)


def entered_mas_at(result):
    """First control time from which every update is mode 0 (no QP needed)."""
    modes = result.held("diagnostics")[:, 2]
    t = result.torque_times[:len(modes)]
    bad = np.nonzero(modes != MODE_LQR)[0]
    if bad.size == 0:
        return 0.0
    return float(t[bad[-1] + 1]) if bad[-1] + 1 < len(t) else None


def checks(result):
    """Torque limit, fallbacks and solve times; the output constraints at their
    un-tightened limits: the largest violation (relative, <= 0: none), the
    first and last logged time it was violated, and the steps whose hard QP was
    infeasible (the softened one answered: a slack > 1e-9)."""
    s = result.summary
    lim = s["torque_limit_Nm"]
    viol = (result.states @ G_OUT.T - 1.0).max(axis=1)
    bad = result.times[viol > 1e-9]
    slack = result.held("diagnostics")[:, -1]
    return {"upright": s["upright"], "max_abs_tau_Nm": s["max_abs_tau_Nm"],
            "torque_violations": int(np.sum(np.abs(result.torques) > lim * (1 + 1e-9))),
            "fallbacks": s["mpc_fallback_steps"], "qp_steps": s["mpc_qp_steps"],
            "qp_solve_ms_median": s["mpc_qp_solve_ms_median"],
            "qp_solve_ms_p99": s["mpc_qp_solve_ms_p99"], "qp_solve_ms_max": s["mpc_qp_solve_ms_max"],
            "update_ms_median": s["controller_update_ms_median"],
            "update_ms_p99": s["controller_update_ms_p99"],
            "update_ms_max": s["controller_update_ms_max"],
            "max_output_violation": float(viol.max()),
            "output_violated_s": [float(bad[0]), float(bad[-1])] if bad.size else None,
            "softened_steps": int(np.sum(slack > 1e-9))}


def stopping(out):
    rows = {}
    for vy in (1.0, 2.0):
        r = run("mpc_vy_disturbance", out, [f"initial_state=[0,0,0,0,0,{vy},0,0]"])
        y = r.states[:, 1]
        rows[f"vy0={vy}"] = dict(checks(r), stopping_distance_m=float(np.max(np.abs(y))),
                                 time_to_stop_s=float(r.times[np.argmax(np.abs(y))]),
                                 entered_mas_at_s=entered_mas_at(r),
                                 max_abs_vy=float(np.max(np.abs(r.states[:, 5]))),
                                 max_abs_theta_p=float(np.max(np.abs(r.states[:, 3]))))
    return rows


def ramp_sweep(out, nrs=RAMP_NR):
    rows, curves = {}, {}
    for n in nrs:
        r = run("mpc_ramp", out, [f"controller.nc={n}", f"controller.nr={n}"], plots=False)
        err = r.references[:, 1] - r.states[:, 1]
        last = r.times >= r.times[-1] - 1.0
        rows[n] = dict(checks(r), error_last_second_m=float(np.mean(err[last])),
                       max_error_m=float(np.max(np.abs(err))))
        curves[n] = (r.times, err)
    if out is not None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4))
        for n, (t, e) in curves.items():
            ax.plot(t, e, label=f"n_r = {n}")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("r_y - y (m)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        ax.set_title("Fig 6.11: ramp tracking error over n_c = n_r")
        fig.savefig(out / "ramp_sweep.png", dpi=110)
    return rows


def figure8(out, ncs=(10, 28)):
    rows, paths = {}, {}
    ref = load_scenario(DIAGRAMS / "mpc_figure8.yaml").reference
    for n in ncs:
        r = run("mpc_figure8", out, [f"controller.nc={n}", f"controller.nr={n}"])
        lap = r.times <= ref.period_s
        err = np.linalg.norm(r.states[:, :2] - ref.poses(r.times)[:, :2], axis=1)
        rows[n] = dict(checks(r), peak_theta_p_rad=float(np.max(np.abs(r.states[:, 3]))),
                       rms_error_lap_m=float(np.sqrt(np.mean(err[lap] ** 2))),
                       max_error_lap_m=float(np.max(err[lap])))
        paths[n] = r.states[:, :2]
    if out is not None:  # Fig 6.12: the paths against the lemniscate
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4))
        for n, xy in paths.items():
            ax.plot(xy[:, 0], xy[:, 1], label=f"n_c = n_r = {n}")
        rp = ref.planned_path()
        ax.plot(rp[:, 0], rp[:, 1], "k--", label="r")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        ax.set_title("Fig 6.12: the figure of eight")
        fig.savefig(out / "figure8_paths.png", dpi=110)
    return rows


def steps(out):
    rows = {}
    for name in ("mpc_y_step", "mpc_x_step", "mpc_infeasible_start"):
        r = run(name, out)
        x = r.states
        rows[name] = dict(checks(r), final_position_error_m=r.summary["final_position_error_m"],
                          max_abs_theta_p=float(np.max(np.abs(x[:, 3]))),
                          max_abs_vx=float(np.max(np.abs(x[:, 4]))),
                          max_abs_vy=float(np.max(np.abs(x[:, 5]))),
                          overshoot_m=float(max(np.max(x[:, 0]) - 1.0, np.max(x[:, 1]) - 1.0)))
    return rows


def ekf(out):
    rows = {}
    for name in ("mpc_y_step", "mpc_x_step", "mpc_vy_disturbance", "mpc_ramp", "mpc_figure8",
                 "mpc_infeasible_start"):
        r = run(name, out, ["estimator=ekf"], plots=False)
        est = r.estimation["estimated_state"][:, 3:7] - r.states[:, 3:7]
        after = r.times >= 0.2
        rows[name] = dict(checks(r), final_position_error_m=r.summary["final_position_error_m"],
                          max_abs_estimate_error_after_0p2s=[
                              float(v) for v in np.abs(est[after]).max(axis=0)],
                          rms_theta_p_estimate_error_rad=r.summary.get(
                              "rms_theta_p_estimate_error_rad"))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="all",
                    choices=("all", "stopping", "ramp_sweep", "figure8", "steps", "ekf"))
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--smoke", action="store_true", help="one short run (for the tests)")
    args = ap.parse_args(argv)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    if args.smoke:
        r = run("mpc_y_step", args.out, duration=0.5)
        results = {"smoke": checks(r)}
    else:
        cases = {"stopping": stopping, "ramp_sweep": ramp_sweep, "figure8": figure8,
                 "steps": steps, "ekf": ekf}
        chosen = cases if args.case == "all" else {args.case: cases[args.case]}
        results = {name: fn(args.out) for name, fn in chosen.items()}
    text = json.dumps(results, indent=2, default=str)
    print(text)
    if args.out is not None:
        (args.out / "mpc_thesis.json").write_text(text + "\n")


if __name__ == "__main__":
    main()
