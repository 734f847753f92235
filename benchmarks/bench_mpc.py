"""Benchmark: the MPC's QP back ends on the same QPs, side by side (issue 10, item 4).

For n_c = n_r = 10 and 28 (preset thesis_simulation), the QP parameters of
every control step of three closed loops on the nonlinear plant (the figure of
eight, the vy = 2 m/s disturbance and the y step; dual mode off, so every step
is a QP) are recorded, then every back end solves that same sequence in order
(so the warm and hot starts see what they would in the loop).  Printed per
back end: the solve time median / p99 / max (CPU time, ``time.process_time``,
around `MpcQp.solve`: the bound update included; the machine is shared),
failures, and the largest deviation from the reference
(Clarabel through MathematicalProgram, today's path) in the applied torque
u_0, in the plan (c, c_inf) and in the cost, and whether the back end may run
in the loop (`cmd_drake.control.qp_solvers.LOOP_SOLVERS`: those within 1e-6;
the others are benchmark-only).  Never asserted.  The preset's QP is solved
hard first (`PreviewMpcSettings.hard_first`), so a softened step is two solves.

    python benchmarks/bench_mpc.py [--nc 10 28] [--solvers clarabel daqp proxsuite osqp_direct osqp]
"""

import argparse
import time

import numpy as np

from cmd_drake.control.qp_solvers import LOOP_SOLVERS, SOLVERS, solver_available
from cmd_drake.diagram import build, simulate
from cmd_drake.scenario import load_scenario
from cmd_drake.systems.mpc import MpcQp

SCENARIOS = ("mpc_figure8", "mpc_vy_disturbance", "mpc_y_step")


def parameters(name, nc):
    """The QP parameters theta_k of every control step of a closed loop."""
    from pathlib import Path
    sc = load_scenario(Path(__file__).resolve().parents[1] / "diagrams" / f"{name}.yaml",
                       overrides=[f"controller.nc={nc}", f"controller.nr={nc}",
                                  "controller.dual_mode=false", "controller.solver=daqp"])
    built = build(sc)
    r = simulate(built)
    ctrl = built.controller
    out = []
    for t in r.torque_times:  # the state logged at each control update
        i = int(np.argmin(np.abs(r.times - t)))
        if abs(r.times[i] - t) < 1e-9:
            out.append(ctrl.parameter(r.states[i], r.references[i], t))
    return out, ctrl.design


def measure(design, thetas, name, reference):
    qp = MpcQp(design, name)
    times, fails, du, dz, dJ = [], 0, 0.0, 0.0, 0.0
    nplan = design.slices["s"].start
    for th, ref in zip(thetas, reference):
        t0 = time.process_time()
        ok, z, J, _, _ = qp.solve(th)
        times.append(time.process_time() - t0)
        if not ok:
            fails += 1
            continue
        if ref is not None:
            z0, J0 = ref
            du = max(du, float(np.abs(design.first_input(z, th) - design.first_input(z0, th)).max()))
            dz = max(dz, float(np.abs(z[:nplan] - z0[:nplan]).max()))
            dJ = max(dJ, abs(J - J0) / max(1.0, abs(J0)))
    ms = 1e3 * np.array(times)
    return dict(median=np.median(ms), p99=np.percentile(ms, 99), max=ms.max(), fails=fails,
                du=du, dz=dz, dJ=dJ)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nc", type=int, nargs="+", default=[10, 28])
    ap.add_argument("--solvers", nargs="+", default=list(SOLVERS))
    args = ap.parse_args(argv)
    for nc in args.nc:
        thetas, design = [], None
        t0 = time.perf_counter()
        for name in SCENARIOS:
            th, design = parameters(name, nc)
            thetas += th
        print(f"\nn_c = n_r = {nc}: {len(thetas)} QPs ({design.n_z} variables, "
              f"{design.qp.A.shape[0]} rows; MAS {design.mas.G.shape[0]} rows), "
              f"recorded in {time.perf_counter() - t0:.1f} s")
        ref_qp = MpcQp(design, "clarabel")
        reference = []
        for th in thetas:
            ok, z, J, _, _ = ref_qp.solve(th)
            reference.append((z, J) if ok else None)
        print("| solver | in the loop | median (ms) | p99 (ms) | max (ms) | failed "
              "| max dev. u_0 (N m) | max dev. c, c_inf | max rel. dev. J |")
        print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
        for name in args.solvers:
            if not solver_available(name):
                print(f"| {name} | | not installed | | | | | | |")
                continue
            m = measure(design, thetas, name, reference)
            where = "yes" if name in LOOP_SOLVERS else "benchmark-only"
            print(f"| {name} | {where} | {m['median']:.3f} | {m['p99']:.3f} | {m['max']:.3f} | "
                  f"{m['fails']} | {m['du']:.1e} | {m['dz']:.1e} | {m['dJ']:.1e} |", flush=True)


if __name__ == "__main__":
    main()
