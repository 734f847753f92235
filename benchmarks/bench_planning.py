"""Benchmark of the polynomial planners (thesis 7.3-7.4), printed side by side.

1. Solve time of the unconstrained closed form (7.3.12-15), the unconstrained
   `MathematicalProgram` QP (Clarabel), the recursively constrained QP
   (7.4.4-7, Clarabel) and the SOS-constrained SDP (7.4.8-21, Clarabel) for
   5, 10 and 20 seeded standard-normal waypoints in (x, y), |dx/dt|, |dy/dt|
   <= 1, every segment split into three equal subsegments, segment durations
   1.25 x the trapezoidal minimum time (v = a = 1; the minimum itself leaves
   a full-degree polynomial almost no room).  Median of ``--repeats`` runs.
2. The trapezoidal minimum-time NLP (7.4.22-30; SNOPT) vs the gradient-descent
   timing of 7.3.16 (`optimize_segment_times`, equal total duration) on the
   same waypoints.
3. Total durations planned for the waypoints of the author's .trj files
   (../shared/data/README.md; limits (1, 0.75, 4, 2)) next to the files'
   lengths (1 kHz samples).

BLAS threads are pinned to one (OPENBLAS_NUM_THREADS=1, set below before
numpy is imported) so that the numbers do not depend on the machine's load
from other processes.  No asserts: this only prints.

Run:  /tmp/venv/bin/python benchmarks/bench_planning.py [--repeats 3]
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"   # before numpy: single-threaded BLAS
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from cmd_drake.planning.constrained import VelocityConstrainedProblem, velocity_bounds  # noqa
from cmd_drake.planning.min_time import TrapezoidalLimits, trapezoidal_timing  # noqa: E402
from cmd_drake.planning.polynomials import PolynomialOptimization, Vertex  # noqa: E402
from cmd_drake.planning.timing import optimize_segment_times  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "trajectories"


def _median_time(fn, repeats):
    out, ts = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def waypoint_problem(n, seed):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, 2))
    lim = TrapezoidalLimits(1.0, 1.0)
    tt = trapezoidal_timing(np.hstack([P, np.zeros((n, 1))]), lim)
    times = np.concatenate([[0.0], np.cumsum(1.25 * tt.durations)])
    V = ([Vertex.start_or_end(times[0], P[0])]
         + [Vertex.waypoint(times[i], P[i]) for i in range(1, n - 1)]
         + [Vertex.start_or_end(times[-1], P[-1])])
    return P, V


def bench_solvers(repeats):
    print("1. Velocity-constrained planners, 2-D, |dS/dt| <= 1, 3 subsegments per segment "
          f"(median of {repeats}; ms)")
    print(f"{'n_wp':>5} {'closed form':>12} {'QP':>9} {'recursive':>10} {'SOS':>9}  "
          f"{'rec iters':>9} {'J free':>10} {'J rec':>10} {'J sos':>10} {'rel diff':>9}")
    for n in (5, 10, 20):
        _, V = waypoint_problem(n, seed=n)
        prob = VelocityConstrainedProblem(V, velocity_bounds(2, 1.0))
        t_cf, cf = _median_time(prob.problem.solve_closed_form, max(repeats, 20))
        t_qp, _ = _median_time(prob.problem.solve_qp, repeats)
        t_rec, rec = _median_time(prob.solve_recursive, repeats)
        t_sos, sos = _median_time(prob.solve_sos, repeats)
        print(f"{n:>5} {1e3 * t_cf:>12.3f} {1e3 * t_qp:>9.1f} {1e3 * t_rec:>10.1f} "
              f"{1e3 * t_sos:>9.1f}  {rec.iterations:>9d} {cf.total_cost:>10.4g} "
              f"{rec.cost:>10.6g} {sos.cost:>10.6g} {abs(sos.cost - rec.cost) / rec.cost:>9.1e}")


def bench_timing(repeats):
    print("\n2. Segment timing: trapezoidal NLP (SNOPT) vs gradient descent on (7.3.16) "
          "(equal total duration; ms)")
    print(f"{'n_wp':>5} {'trapezoid':>10} {'gradient':>10} {'ratio':>7} {'GD iters':>9}")
    lim = TrapezoidalLimits(1.0, 1.0)
    for n in (5, 10, 20):
        P, V = waypoint_problem(n, seed=n)
        W = np.hstack([P, np.zeros((n, 1))])
        t_tr, tt = _median_time(lambda: trapezoidal_timing(W, lim), repeats)
        opt = PolynomialOptimization(V)
        t_gd, gd = _median_time(lambda: optimize_segment_times(
            opt, total_time=tt.total_duration), 1)
        print(f"{n:>5} {1e3 * t_tr:>10.1f} {1e3 * t_gd:>10.1f} {t_gd / t_tr:>7.0f} "
              f"{gd.iterations:>9d}")


def trj_waypoints():
    s, pi = 0.25, math.pi
    corners = [(-0.75 * s, 0.75 * s), (0.75 * s, 0.75 * s), (0.75 * s, -0.75 * s),
               (-0.75 * s, -0.75 * s)]
    f8 = [(0, 0, 0), (-s / 2, -s / 2, 0), (-s, 0, 0), (-s / 2, s / 2, 0), (s / 2, -s / 2, 0),
          (s, 0, 0), (s / 2, s / 2, 0), (0, 0, 0)]
    ph = [-pi / 2, -pi, -3 * pi / 2, -7 * pi / 4, -3 * pi / 2, -pi, -pi / 2]
    return {
        "forward_back": [(0, 0, 0), (0, -s, 0), (0, s, 0), (0, 0, 0)],
        "sideways": [(0, 0, 0), (-s, 0, 0), (s, 0, 0), (0, 0, 0)],
        "figure8_1": f8,
        # seven interior waypoints: figure8_1's six plus the crossing of the
        # origin (the file is at (0, 0) when phi = -7 pi / 4, t = 4.25 s)
        "figure8_2": [f8[0]] + [(x, y, p) for (x, y, _), p in
                                zip(f8[1:4] + [(0, 0, 0)] + f8[4:7], ph)] + [f8[-1]],
        "pirouette": [(0, 0, 0), (0, -s, -pi), (0, s, pi), (0, 0, 0)],
        "gap1": [(0, 0, 0), (0, -s, 0), (0, -s / 2, pi / 2), (0, 0, pi / 2), (0, s / 2, pi / 2),
                 (0, s, 0), (0, 0, 0)],
        # README: corners "twice round" at t = 1..7 with phi + 0.75 pi each, then
        # (0, 0, 6 pi): read as seven corners (7 x 0.75 pi + 0.75 pi = 6 pi).
        "circle": [(0, 0, 0)] + [corners[k % 4] + (0.75 * pi * (k + 1),) for k in range(7)]
        + [(0, 0, 6 * pi)],
    }


def _trj_peaks(f):
    """Duration and peak speed, |dphi| of a .trj file (body-frame velocity
    rotated to the plane)."""
    d = np.loadtxt(f, delimiter=",")
    phi = d[:, 2]
    vx = d[:, 4] * np.cos(phi) - d[:, 5] * np.sin(phi)
    vy = d[:, 4] * np.sin(phi) + d[:, 5] * np.cos(phi)
    return (len(d) - 1) / 1000, np.hypot(vx, vy).max(), np.abs(d[:, 6]).max()


def _plan_peaks(plan):
    t = np.linspace(0, plan.total_duration, 5001)
    dx, dy, dphi = (pp.derivative(1).vector_values(t)[0] for pp in plan.trajectories)
    return np.hypot(dx, dy).max(), np.abs(dphi).max()


def bench_trj():
    print("\n3. Minimum-time plans for the author's .trj waypoints, limits (v, a, dphi, ddphi) "
          "= (1, 0.75, 4, 2); durations (s), peaks of the smooth stage 2 (closed form) "
          "vs the file")
    print(f"{'file':>13} {'.trj T':>7} {'ours T':>7} {'naive T':>8} {'README T':>9} "
          f"{'speed trj':>10} {'ours':>6} {'|dphi| trj':>11} {'ours':>6}")
    from cmd_drake.planning.min_time import naive_timing, solve_min_time
    lim = TrapezoidalLimits(1.0, 0.75, 4.0, 2.0)
    readme_T = {"forward_back": 5, "sideways": 5, "figure8_1": 5, "figure8_2": 5,
                "pirouette": 6, "gap1": 6, "circle": 8}
    for name, W in trj_waypoints().items():
        f = DATA / f"{name}.trj"
        length, v_f, w_f = _trj_peaks(f) if f.exists() else (float("nan"),) * 3
        plan = solve_min_time(W, lim)
        v_o, w_o = _plan_peaks(plan)
        nv = naive_timing(W, lim)
        print(f"{name:>13} {length:>7.3f} {plan.total_duration:>7.3f} {nv.total_duration:>8.3f} "
              f"{readme_T[name]:>9.0f} {v_f:>10.3f} {v_o:>6.3f} {w_f:>11.3f} {w_o:>6.3f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    logging.getLogger("drake").setLevel(logging.WARNING)
    print("OPENBLAS_NUM_THREADS =", os.environ["OPENBLAS_NUM_THREADS"])
    bench_solvers(args.repeats)
    bench_timing(args.repeats)
    bench_trj()


if __name__ == "__main__":
    main()
