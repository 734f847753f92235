"""Benchmark of the polynomial planners (thesis 7.3-7.4), printed side by side.

1. Unconstrained closed form (7.3.12-15) vs the `MathematicalProgram` QP
   (Clarabel) over 2, 5, 10, 20, 50 seeded standard-normal waypoints in three
   flat outputs (rest to rest, position-only inside, seeded durations in
   [0.5, 1.5] s): each closed-form method (``banded``, the default;
   ``reduced``; ``qr``, the thesis' QR-nullspace form) timed as the solve on a
   built `PolynomialOptimization` and as build + solve, next to the QP (whose
   time includes building its program), medians, and the QP / closed-form
   ratios.  (Thesis: sub-millisecond; issue 3's target: < 1 ms at 10
   waypoints and >= 10x faster than the QP.)
2. Velocity-constrained planners at 5, 10, 20 waypoints in (x, y),
   |dx/dt|, |dy/dt| <= 1, every segment split into three equal subsegments,
   durations ``--slack`` (1.25) x the trapezoidal minimum time (v = a = 1; the
   minimum itself leaves a full-degree polynomial little room): closed form,
   QP, recursive QP (7.4.4-7; DAQP, the default, and Clarabel) and SOS SDP
   (7.4.8-21; the thesis' single program and certificates where needed),
   each next to the code before the speed work (commit 66f949a, kept in this
   script), in one run.
3. The Monte Carlo of Fig 7.12: SOS SDP (``certify="all"``, the thesis' single
   program) vs recursive QP (``solver="clarabel"``, the thesis' QP through
   `MathematicalProgram`) over 2..10 waypoints
   drawn from a standard normal (seeded), ``--sets`` sets per count (default
   20; the thesis used 1000), the problem of 2 but with the thesis' durations,
   the trapezoidal minimum itself (``--mc-slack 1``); a set where either
   solver fails is counted under "failed" and left out.  Medians per count, the mean
   of the per-set ratio t_SOS / t_rec and the mean reduction
   1 - mean(t_SOS) / mean(t_rec) (the thesis reports a 40% mean reduction).
4. The trapezoidal minimum-time NLP (7.4.22-30; SNOPT) vs the gradient-descent
   timing of 7.3.16 (`optimize_segment_times`, equal total duration) on the
   same waypoints; gradient descent over the default (banded) closed form and
   over the QR form.  (Thesis: trapezoidal 100 to 1000 times faster.)
5. Total durations planned for the waypoints of the author's .trj files
   (../shared/data/README.md; limits (1, 0.75, 4, 2)) next to the files'
   lengths (1 kHz samples).
6. Map plans on the shipped maps with their region cache warm, and
   replanning to a new goal on the same regions (`MapPlanReference.replan`),
   CPU and wall time, next to the code before the speed work.

BLAS threads are pinned to one (OPENBLAS_NUM_THREADS=1, set below before
numpy is imported) so that the numbers do not depend on the machine's load
from other processes.  No asserts: this only prints.  Measured figures:
benchmarks/BENCHMARKS_planning.md.

Run:  /tmp/venv/bin/python benchmarks/bench_planning.py [--repeats 5] [--sets 20]
      [--sections 1,2,3,4,5,6]   (``--sets 1000`` for the thesis' size: hours)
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

from cmd_drake.errors import ScenarioError  # noqa: E402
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


def _median_cpu(fn, repeats):
    """Like `_median_time` with CPU time (``time.process_time``): on a machine
    shared with other work, wall time mostly measures the others."""
    out, ts = None, []
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        ts.append(time.process_time() - t0)
    return float(np.median(ts)), out


def waypoint_problem(n, seed, slack=1.25):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, 2))
    lim = TrapezoidalLimits(1.0, 1.0)
    tt = trapezoidal_timing(np.hstack([P, np.zeros((n, 1))]), lim)
    times = np.concatenate([[0.0], np.cumsum(slack * tt.durations)])
    V = ([Vertex.start_or_end(times[0], P[0])]
         + [Vertex.waypoint(times[i], P[i]) for i in range(1, n - 1)]
         + [Vertex.start_or_end(times[-1], P[-1])])
    return P, V


def unconstrained_problem(n, seed, dim=3):
    """Seeded standard-normal waypoints, rest to rest, durations in [0.5, 1.5]."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, dim))
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, n - 1))])
    return ([Vertex.start_or_end(t[0], P[0])]
            + [Vertex.waypoint(t[i], P[i]) for i in range(1, n - 1)]
            + [Vertex.start_or_end(t[-1], P[-1])])


def bench_closed_form(repeats):
    methods = ("banded", "reduced", "qr")
    print("1. Unconstrained closed form vs MathematicalProgram QP (Clarabel), 3 flat outputs, "
          f"snap (k = 4), median of {max(repeats, 50)} (closed form) / {repeats} (QP) runs; ms")
    print(f"{'n_wp':>5} " + " ".join(f"{m:>8}" for m in methods)
          + f" {'banded+build':>13} {'QP':>8} {'QP/banded':>10} {'QP/reduced':>11} "
          f"{'QP/(banded+build)':>18} {'QP/qr':>6}")
    for n in (2, 5, 10, 20, 50):
        V = unconstrained_problem(n, seed=n)
        opt = PolynomialOptimization(V)
        t = {}
        for m in methods:
            opt.solve_closed_form(method=m)                     # build the cached structure
            t[m], _ = _median_time(lambda: opt.solve_closed_form(method=m), max(repeats, 50))
        t_build, _ = _median_time(lambda: PolynomialOptimization(V).solve_closed_form(),
                                  max(repeats, 50))
        t_qp, _ = _median_time(opt.solve_qp, repeats)
        print(f"{n:>5} " + " ".join(f"{1e3 * t[m]:>8.3f}" for m in methods)
              + f" {1e3 * t_build:>13.3f} {1e3 * t_qp:>8.2f} {t_qp / t['banded']:>10.0f} "
              f"{t_qp / t['reduced']:>11.0f} {t_qp / t_build:>18.0f} {t_qp / t['qr']:>6.1f}")


# --- The implementations before the speed work (commit 66f949a), kept here so that one run
# prints the baseline next to the current code: the recursion through a MathematicalProgram
# built anew from dense (D n)^2 arrays each iteration, its maxima found one polynomial at a
# time, and the SOS program with a certificate on every subsegment and bound.

def _baseline_solve_qp(opt, T, tolerance, augment):
    from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions
    A, b, _ = opt._constraints(T)
    H = opt._cost_matrix(T)
    n, D = A.shape[1], opt.dimension
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(n * D, "c")
    prog.AddQuadraticCost(2.0 * np.kron(np.eye(D), H), np.zeros(n * D), X, is_convex=True)
    prog.AddLinearEqualityConstraint(np.kron(np.eye(D), A), b.T.reshape(-1), X)
    augment(prog, X.reshape(D, n), T)
    options = SolverOptions()
    s = ClarabelSolver()
    for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
        options.SetOption(s.id(), name, tolerance)
    result = s.Solve(prog, None, options)
    if not result.is_success():
        raise ScenarioError(f"solver: clarabel failed ({result.get_solution_result()})")
    x = result.GetSolution(X).reshape(D, n).T
    return opt._solution(x, T, np.einsum("id,ij,jd->d", x, H, x), "qp:clarabel")


def _baseline_maxima(prob, sol):
    from cmd_drake.planning.constrained import polynomial_maximum
    out = []
    for i, seg in enumerate(sol.segments):
        for j, b in enumerate(prob.bounds):
            t, g = polynomial_maximum(b.coefficients(seg), seg.duration)
            out.append((i, j, t, g - b.limit))
    return out


def baseline_recursive(prob, tolerance=1e-7, qp_tolerance=1e-9, max_iterations=100):
    """The recursion before the speed work: (cost, iterations)."""
    T = prob.durations
    sol = prob.unconstrained()
    points = []
    for it in range(max_iterations + 1):
        new = [(i, j, t) for i, j, t, v in _baseline_maxima(prob, sol)
               if v > tolerance * prob.bounds[j].limit]
        if not new:
            return sol.total_cost, it
        points += new
        G, h = prob._rows(points, T)

        def augment(prog, X, T, G=G, h=h):
            prog.AddLinearConstraint(G, np.full(len(h), -np.inf), h, X.reshape(-1))
        try:
            sol = _baseline_solve_qp(prob.problem, T, qp_tolerance, augment)
        except ScenarioError:
            sol = _baseline_solve_qp(prob.problem, T, 10 * qp_tolerance, augment)
    raise ScenarioError("baseline recursion: not converged")


def baseline_sos(prob, tolerance=1e-9):
    """The SOS program before the speed work (every subsegment and bound): its cost."""
    from cmd_drake.planning.sos import add_interval_nonnegativity
    opt = prob.problem
    N1, fall = opt.degree + 1, opt._fall

    def augment(prog, X, T):
        s = prog.NewIndeterminates(1, "s")[0]
        for i, Ti in enumerate(T):
            block = X[:, i * N1:(i + 1) * N1]
            for bnd in prob.bounds:
                j = bnd.order
                dims = np.nonzero(bnd.weights)[0]
                coeffs = []
                for q in range(N1 - j):
                    e = sum(-bnd.weights[d] * fall[j, q + j] * block[d, q + j] for d in dims)
                    if q == 0:
                        e = e + Ti ** j * bnd.limit
                    coeffs.append(e)
                add_interval_nonnegativity(prog, coeffs, s)
    return _baseline_solve_qp(opt, opt.durations, tolerance, augment).total_cost


def bench_solvers(repeats, slack=1.25):
    print("\n2. Velocity-constrained planners, 2-D, |dS/dt| <= 1, 3 subsegments per segment "
          f"(median of {repeats}; CPU ms).  'before': the code before the speed work (commit "
          "66f949a, in this script); 'rec': the recursive QP (DAQP on the free vertex "
          "derivatives, the default), 'rec clarabel' its MathematicalProgram option; 'SOS all': "
          "the thesis' single SDP, 'SOS needed' (default) certificates only where a bound is "
          "exceeded")
    print(f"{'n_wp':>5} {'closed form':>12} {'QP':>7} {'rec before':>11} {'rec':>7} "
          f"{'rec clarabel':>13} {'SOS before':>11} {'SOS all':>8} {'SOS needed':>11}  "
          f"{'rec iters':>9} {'certs':>6} {'J free':>9} {'J rec':>10} {'dJ rec/before':>14} "
          f"{'dJ SOS/rec':>11}")
    for n in (5, 10, 20):
        _, V = waypoint_problem(n, seed=n, slack=slack)
        prob = VelocityConstrainedProblem(V, velocity_bounds(2, 1.0))
        t_cf, cf = _median_cpu(prob.problem.solve_closed_form, max(repeats, 20))
        t_qp, _ = _median_cpu(prob.problem.solve_qp, repeats)
        t_b, (j_b, _) = _median_cpu(lambda: baseline_recursive(prob), repeats)
        t_rec, rec = _median_cpu(prob.solve_recursive, max(repeats, 20))
        t_rc, _ = _median_cpu(lambda: prob.solve_recursive(solver="clarabel"), repeats)
        t_sb, j_sb = _median_cpu(lambda: baseline_sos(prob), repeats)
        t_sa, sa = _median_cpu(lambda: prob.solve_sos(certify="all"), repeats)
        t_sos, sos = _median_cpu(prob.solve_sos, max(repeats, 10))
        print(f"{n:>5} {1e3 * t_cf:>12.3f} {1e3 * t_qp:>7.1f} {1e3 * t_b:>11.1f} "
              f"{1e3 * t_rec:>7.1f} {1e3 * t_rc:>13.1f} {1e3 * t_sb:>11.1f} {1e3 * t_sa:>8.1f} "
              f"{1e3 * t_sos:>11.1f}  {rec.iterations:>9d} {sos.n_constraints:>6d} "
              f"{cf.total_cost:>9.4g} {rec.cost:>10.6g} {(rec.cost - j_b) / j_b:>14.1e} "
              f"{(sos.cost - rec.cost) / rec.cost:>11.1e}")


def bench_monte_carlo(n_sets, slack=1.25, seed=712):
    print(f"\n3. Fig 7.12 Monte Carlo: the thesis' SOS SDP (certify='all') vs the recursive QP "
          f"through MathematicalProgram (solver='clarabel'), {n_sets} sets of "
          f"standard-normal waypoints per count (seed {seed}), 2-D, |dS/dt| <= 1, durations "
          f"{slack} x trapezoidal minimum; ms")
    print(f"{'n_wp':>5} {'median rec':>11} {'median SOS':>11} {'mean rec':>9} {'mean SOS':>9} "
          f"{'mean t_SOS/t_rec':>17} {'reduction':>10} {'SOS faster':>11} {'max |dJ|/J':>11} "
          f"{'failed':>7}")
    all_rec, all_sos = [], []
    for n in range(2, 11):
        rng = np.random.default_rng([seed, n])
        t_rec, t_sos, dj, failed = [], [], [], 0
        for _ in range(n_sets):
            _, V = waypoint_problem(n, seed=int(rng.integers(2 ** 31)), slack=slack)
            prob = VelocityConstrainedProblem(V, velocity_bounds(2, 1.0))
            try:
                t0 = time.perf_counter()
                rec = prob.solve_recursive(solver="clarabel")
                t1 = time.perf_counter()
                sos = prob.solve_sos(certify="all")
                t2 = time.perf_counter()
            except ScenarioError:
                failed += 1
                continue
            t_rec.append(t1 - t0)
            t_sos.append(t2 - t1)
            dj.append(abs(sos.cost - rec.cost) / rec.cost)
        t_rec, t_sos = np.array(t_rec), np.array(t_sos)
        all_rec.append(t_rec)
        all_sos.append(t_sos)
        print(f"{n:>5} {1e3 * np.median(t_rec):>11.1f} {1e3 * np.median(t_sos):>11.1f} "
              f"{1e3 * t_rec.mean():>9.1f} {1e3 * t_sos.mean():>9.1f} "
              f"{np.mean(t_sos / t_rec):>17.2f} {1 - t_sos.mean() / t_rec.mean():>10.0%} "
              f"{np.mean(t_sos < t_rec):>11.0%} {max(dj):>11.1e} {failed:>7d}")
    r, q = np.concatenate(all_rec), np.concatenate(all_sos)
    print(f"  all counts: mean reduction 1 - mean(t_SOS)/mean(t_rec) = "
          f"{1 - q.mean() / r.mean():.0%}, mean per-set t_SOS/t_rec = {np.mean(q / r):.2f} "
          f"(thesis: 40% mean reduction)")


class _QRProblem(PolynomialOptimization):
    """The same program with the thesis' QR-nullspace closed form."""

    def solve_closed_form(self, durations=None, method="qr"):
        return super().solve_closed_form(durations, method=method)


def bench_timing(repeats, slack=1.25):
    print("\n4. Segment timing: trapezoidal NLP (SNOPT) vs gradient descent on (7.3.16) "
          "(equal total duration) over the banded and the QR closed form; ms")
    print(f"{'n_wp':>5} {'trapezoid':>10} {'GD banded':>10} {'ratio':>7} {'GD qr':>9} "
          f"{'ratio':>7} {'GD iters':>9} {'ms/iter':>8}")
    lim = TrapezoidalLimits(1.0, 1.0)
    for n in (5, 10, 20):
        P, V = waypoint_problem(n, seed=n, slack=slack)
        W = np.hstack([P, np.zeros((n, 1))])
        t_tr, tt = _median_time(lambda: trapezoidal_timing(W, lim), repeats)
        opt, opt_qr = PolynomialOptimization(V), _QRProblem(V)
        t_gd, gd = _median_time(lambda: optimize_segment_times(
            opt, total_time=tt.total_duration), 1)
        t_qr, gq = _median_time(lambda: optimize_segment_times(
            opt_qr, total_time=tt.total_duration), 1)
        print(f"{n:>5} {1e3 * t_tr:>10.1f} {1e3 * t_gd:>10.1f} {t_gd / t_tr:>7.1f} "
              f"{1e3 * t_qr:>9.1f} {t_qr / t_tr:>7.1f} {gd.iterations:>9d} "
              f"{1e3 * t_gd / max(gd.iterations, 1):>8.2f}")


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
    print("\n5. Minimum-time plans for the author's .trj waypoints, limits (v, a, dphi, ddphi) "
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


def _baseline_map_plan(map_file, start, goal, params):
    """`MapPlanReference`'s plan before the speed work (commit 66f949a): the regions
    read with the query (their connectivity pair by pair), the region graph and the
    Chebyshev centres recomputed by `gcs_path`, the reference's first-order holds
    built eagerly (here: touched)."""
    from cmd_drake.config.map_plan import SLOWER, MapPlanReference
    from cmd_drake.model.geometry import footprint_size
    from cmd_drake.navigation.query import query_component
    from cmd_drake.navigation.regions import load_or_compute_regions
    from cmd_drake.planning.gcs import gcs_path, plan_through_regions
    from cmd_drake.planning.trajectory import ReferenceTrajectory, clearance
    cfg = MapPlanReference(map=str(map_file), start=list(start), goal=list(goal))
    space = load_or_compute_regions(cfg.occupancy_map(), params, cfg.settings(),
                                    query=(list(start), list(goal)))
    s, g = query_component(space.regions, start, goal)
    assert s and s == g
    path = gcs_path(space.regions, start, goal, v_max=cfg.v_max, dphi_max=cfg.dphi_max)
    size, walls = footprint_size(params), cfg.wall_boxes()
    for slower in SLOWER:
        limits = (cfg.v_max / slower, cfg.a_max / slower ** 2, cfg.dphi_max / slower,
                  cfg.ddphi_max / slower ** 2)
        S, info = plan_through_regions(space.regions, path, limits)
        ref = ReferenceTrajectory(*_flat_arrays(S, params, cfg.rate_hz))
        ref.state_trajectory, ref.dv_trajectory, ref.tau_trajectory   # noqa: B018 (eager)
        ref = ref.with_settle(cfg.settle_s, cfg.rate_hz)
        ref.state_trajectory, ref.dv_trajectory, ref.tau_trajectory   # noqa: B018
        if float(np.min(clearance(ref.states[::25], walls, size))) > 0.0:
            return ref, path


def _flat_arrays(S, params, rate_hz):
    from cmd_drake.planning.flatness import FlatModel
    from cmd_drake.planning.trajectory import _grid
    fm = FlatModel(params)
    parts = list(S) if isinstance(S, (list, tuple)) else [S]
    t = _grid(max(p.start_time() for p in parts), min(p.end_time() for p in parts), rate_hz)
    p, v, dv, tau = fm.state_from_trajectory(S, t)
    return t, np.hstack([p, v]), dv, tau


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - w, time.process_time() - c, out


def bench_map_plan(repeats):
    """Section 6: a plan on each shipped map with its region cache warm, and
    replanning to a new goal on the same regions."""
    import yaml

    from cmd_drake.config.map_plan import MapPlanReference
    from cmd_drake.params import CmdParameters
    root = Path(__file__).resolve().parents[1] / "diagrams"
    params = CmdParameters.prototype()
    print(f"\n6. Map plans with the region cache warm (diagrams/maps/cache), CPU s (wall s), "
          f"median of {repeats}; the process warmed up by one plan first.  'before': the code "
          f"before the speed work (commit 66f949a, in this script); 'plan': a new "
          f"MapPlanReference for the scenario's start and goal (regions read from the cache, "
          f"region graph, GCS, smooth plan, flat map at 1 kHz); 'replan': "
          f"MapPlanReference.replan on the first reference's regions and graph, to a goal 60 % "
          f"along the first plan ('new goal') and back to the start ('back'); 'before' "
          f"replans are full plans")
    print(f"{'map':>15} {'regions':>8} {'plan before':>14} {'plan':>14} "
          f"{'new goal before':>16} {'new goal':>14} {'back':>14}")
    for name in ("corridor_door", "shelf_aisle", "cluttered_room"):
        r = yaml.safe_load((root / "navigation" / f"{name}.yaml").read_text())["reference"]
        mp = root / "maps" / f"{name}.yaml"
        start, goal = r["start"], r["goal"]

        def plan(s=start, g=goal):
            ref = MapPlanReference(map=str(mp), start=list(s), goal=list(g))
            return ref, ref.trajectory(params)

        first_ref, first = plan()                                   # warm-up
        mid = [float(v) for v in first.states[int(0.6 * len(first.states)), :3]]
        rows = {k: [] for k in ("before", "plan", "mid_before", "mid", "back")}
        for _ in range(repeats):
            rows["before"].append(_timed(lambda: _baseline_map_plan(mp, start, goal, params)))
            rows["plan"].append(_timed(plan))
            rows["mid_before"].append(_timed(lambda: _baseline_map_plan(mp, start, mid, params)))
            rows["mid"].append(_timed(lambda: first_ref.replan(goal=mid).trajectory(params)))
            rows["back"].append(_timed(lambda: first_ref.replan(start=goal, goal=start)
                                       .trajectory(params)))

        def cell(k):
            w, c = np.median([x[0] for x in rows[k]]), np.median([x[1] for x in rows[k]])
            return f"{c:.3f} ({w:.3f})"
        n_regions = len(first_ref.free_space(params).regions)
        print(f"{name:>15} {n_regions:>8d} {cell('before'):>14} {cell('plan'):>14} "
              f"{cell('mid_before'):>16} {cell('mid'):>14} {cell('back'):>14}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5,
                        help="runs per median of the slow solvers (closed forms: >= 50)")
    parser.add_argument("--sets", type=int, default=20,
                        help="Monte Carlo sets per waypoint count (thesis: 1000)")
    parser.add_argument("--slack", type=float, default=1.25,
                        help="durations / trapezoidal minimum time in sections 2-4")
    parser.add_argument("--mc-slack", type=float, default=1.0,
                        help="durations / trapezoidal minimum time in the Monte Carlo (thesis: "
                             "the minimum itself, 1.0)")
    parser.add_argument("--sections", default="1,2,3,4,5,6")
    args = parser.parse_args()
    sections = {int(x) for x in args.sections.split(",")}
    logging.getLogger("drake").setLevel(logging.WARNING)
    print("OPENBLAS_NUM_THREADS =", os.environ["OPENBLAS_NUM_THREADS"])
    if 1 in sections:
        bench_closed_form(args.repeats)
    if 2 in sections:
        bench_solvers(args.repeats, args.slack)
    if 3 in sections:
        bench_monte_carlo(args.sets, args.mc_slack)
    if 4 in sections:
        bench_timing(args.repeats, args.slack)
    if 5 in sections:
        bench_trj()
    if 6 in sections:
        bench_map_plan(args.repeats)


if __name__ == "__main__":
    main()
