"""Tests of the optimally smooth piecewise polynomials (thesis 7.3) and the
segment timing (7.3.5, 7.3.16)."""

import itertools
import unittest

import numpy as np
from numpy.polynomial import polynomial as npoly
from pydrake.trajectories import PiecewisePolynomial

from cmd_drake import ScenarioError
from cmd_drake.planning import (
    Derivative,
    PolynomialOptimization,
    Vertex,
    optimize_segment_times,
    solve_closed_form,
    solve_qp,
)
from tests._shared import rel_err


def random_vertices(rng, n_segments, dim, boundary_derivatives=False):
    """Seeded random vertices: boundary at both ends, position-only inside."""
    times = np.concatenate([[rng.uniform(-1, 1)], rng.uniform(0.4, 2.0, n_segments)]).cumsum()
    pos = rng.normal(size=(n_segments + 1, dim))
    first = Vertex.start_or_end(times[0], pos[0])
    last = Vertex.start_or_end(times[-1], pos[-1])
    if boundary_derivatives:
        first.add_constraint(1, rng.normal(size=dim))
        last.add_constraint(2, rng.normal(size=dim))
    return [first] + [Vertex.waypoint(t, p) for t, p in zip(times[1:-1], pos[1:-1])] + [last]


def segment_coefficients(pp, seg, row):
    """Ascending coefficients of one segment, read back from Drake."""
    return np.asarray(pp.getPolynomial(seg, row, 0).GetCoefficients(), dtype=float)


def left_right_derivatives(pp, seg, row, order):
    """order-th derivative of segment seg at its end and of seg + 1 at its start."""
    T = pp.end_time(seg) - pp.start_time(seg)
    cl = npoly.polyder(segment_coefficients(pp, seg, row), order) if order else \
        segment_coefficients(pp, seg, row)
    cr = npoly.polyder(segment_coefficients(pp, seg + 1, row), order) if order else \
        segment_coefficients(pp, seg + 1, row)
    return npoly.polyval(T, cl), npoly.polyval(0.0, cr)


def numeric_cost(pp, k, nodes=30):
    """int (d^k p / dt^k)^2 dt per row by Gauss-Legendre on each segment."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    d = pp.derivative(k)
    total = np.zeros(pp.rows())
    for i in range(pp.get_number_of_segments()):
        a, b = pp.start_time(i), pp.end_time(i)
        t = 0.5 * (b - a) * x + 0.5 * (a + b)
        # evaluate strictly inside the segment
        vals = d.vector_values(t)
        total += 0.5 * (b - a) * (vals ** 2) @ w
    return total


CASES = list(itertools.product([1, 2, 4, 7], [2, 3, 4, 5]))   # segments x derivative order


class TestClosedFormAndQP(unittest.TestCase):

    def test_agreement_continuity_cost_waypoints(self):
        rng = np.random.default_rng(20240601)
        for M, k in CASES:
            for dim in (1, 3):
                with self.subTest(segments=M, k=k, dim=dim):
                    V = random_vertices(rng, M, dim, boundary_derivatives=(M % 2 == 0))
                    opt = PolynomialOptimization(V, k)
                    cf = opt.solve_closed_form()
                    qp = opt.solve_qp()
                    pc, pq = cf.trajectory(), qp.trajectory()
                    self.assertIsInstance(pc, PiecewisePolynomial)
                    self.assertEqual((pc.rows(), pc.get_number_of_segments()), (dim, M))
                    np.testing.assert_allclose(pc.get_segment_times(), [v.time for v in V],
                                               rtol=0, atol=1e-12)
                    # both methods agree
                    t = np.linspace(pc.start_time(), pc.end_time(), 400)
                    self.assertLess(rel_err(pq.vector_values(t), pc.vector_values(t)), 1e-6)
                    self.assertLess(rel_err(qp.cost, cf.cost), 1e-7)
                    # analytic cost x^T H x = numeric integral.  x^T H x loses
                    # digits to the Hilbert-like H (measured <= 1.5e-9 at k = 5,
                    # <= 3e-11 at k = 4, against exact rational integration).
                    self.assertLess(rel_err(numeric_cost(pc, k), cf.cost),
                                    1e-8 if k == 5 else 1e-9)
                    # waypoints, fixed derivatives and junction continuity, each
                    # derivative relative to its size along the trajectory
                    scale = [np.max(np.abs((pc.derivative(j) if j else pc).vector_values(t)),
                                    axis=1) for j in range(opt.continuity + 1)]
                    for i, v in enumerate(V):
                        orders = range(opt.continuity + 1) if v.boundary else v.constraints
                        for j in orders:
                            want = v.constraints.get(j, np.zeros(dim))
                            got = (pc.derivative(j) if j else pc).value(v.time).ravel()
                            self.assertLess(np.max(np.abs(got - want) / scale[j]), 1e-9,
                                            f"vertex {i} derivative {j}")
                    for seg in range(M - 1):
                        for r in range(dim):
                            for j in range(opt.continuity + 1):
                                a, b = left_right_derivatives(pc, seg, r, j)
                                self.assertLess(abs(a - b) / scale[j][r], 1e-9,
                                                f"junction {seg}, row {r}, derivative {j}")
                    # the optimised derivative is not continuous further up
                    if M > 1:
                        jumps = [abs(np.subtract(*left_right_derivatives(
                            pc, s, 0, opt.continuity + 1))) for s in range(M - 1)]
                        self.assertGreater(max(jumps), 1e-6)

    def test_osqp(self):
        V = random_vertices(np.random.default_rng(5), 3, 2)
        opt = PolynomialOptimization(V)
        cf, qp = opt.solve_closed_form(), opt.solve_qp(solver="osqp")
        self.assertEqual(qp.method, "qp:osqp")
        self.assertLess(rel_err(qp.cost, cf.cost), 1e-5)

    def test_module_functions(self):
        V = random_vertices(np.random.default_rng(6), 3, 2)
        a, b = solve_closed_form(V), solve_qp(V)
        t = np.linspace(a.start_time(), a.end_time(), 100)
        self.assertLess(rel_err(b.vector_values(t), a.vector_values(t)), 1e-6)

    def test_optimality(self):
        """Feasible perturbations (other continuous piecewise polynomials through
        the same vertices) never lower the cost."""
        rng = np.random.default_rng(7)
        V = random_vertices(rng, 4, 1)
        opt = PolynomialOptimization(V, Derivative.SNAP)
        T = opt.durations
        A, b, _ = opt._constraints(T)
        H = opt._cost_matrix(T)
        sol = opt.solve_closed_form()
        x = np.concatenate([s.coefficients[0] * T[i] ** np.arange(10)
                            for i, s in enumerate(sol.segments)])
        self.assertLess(np.max(np.abs(A @ x - b[:, 0])), 1e-9)
        N = np.linalg.svd(A)[2][A.shape[0]:].T
        J = x @ H @ x
        for _ in range(20):
            dx = N @ rng.normal(size=N.shape[1]) * 1e-3
            self.assertGreater((x + dx) @ H @ (x + dx), J)

    def test_single_nonic(self):
        """One segment between rest-to-rest boundary vertices is the unique nonic
        with derivatives 0..4 fixed: 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9."""
        T = 2.0
        pp = solve_closed_form([Vertex.start_or_end(0.0, 0.0), Vertex.start_or_end(T, 1.0)])
        c = segment_coefficients(pp, 0, 0) * T ** np.arange(10)
        ref = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)
        np.testing.assert_allclose(c, ref, atol=1e-9)

    def test_minimum_acceleration_is_the_clamped_cubic_spline(self):
        """k = 2 with C^1 junctions and clamped end velocities: the optimum over
        piecewise quintics is the clamped cubic spline (classic result)."""
        from scipy.interpolate import CubicSpline
        rng = np.random.default_rng(8)
        t = np.cumsum(rng.uniform(0.5, 1.5, 6))
        y = rng.normal(size=6)
        V = [Vertex.waypoint(ti, yi) for ti, yi in zip(t, y)]
        V[0].add_constraint(1, 0.3)
        V[-1].add_constraint(1, -0.2)
        pp = PolynomialOptimization(V, 2, degree=5, continuity=1).solve_closed_form().trajectory()
        cs = CubicSpline(t, y, bc_type=((1, 0.3), (1, -0.2)))
        s = np.linspace(t[0], t[-1], 500)
        self.assertLess(rel_err(pp.vector_values(s)[0], cs(s)), 1e-9)


class TestBadInput(unittest.TestCase):

    def assertOneLine(self, ctx, pattern):
        msg = str(ctx.exception)
        self.assertNotIn("\n", msg)
        self.assertRegex(msg, pattern)

    def test_errors(self):
        ok = [Vertex.start_or_end(0, [0, 0]), Vertex.waypoint(1, [1, 0]),
              Vertex.start_or_end(2, [1, 1])]
        cases = [
            (lambda: PolynomialOptimization(ok[:1]), r"^vertices: need at least 2"),
            (lambda: PolynomialOptimization([ok[0], ok[2], Vertex.start_or_end(1.5, [0, 0])]),
             r"^vertices\[2\]\.time: must be greater than vertices\[1\]\.time"),
            (lambda: PolynomialOptimization([ok[0], Vertex.waypoint(0, [1, 0]), ok[2]]),
             r"^vertices\[1\]\.time: must be greater"),
            (lambda: Vertex.waypoint(1, [0, float("nan")]), r"^vertex\.position: contains NaN"),
            (lambda: Vertex.waypoint(float("nan"), [0, 0]), r"^vertex\.time: must be finite"),
            (lambda: Vertex.waypoint(1, [[0, 1]]), r"^vertex\.position: must be a number or a 1-D"),
            (lambda: Vertex.waypoint("a", 0), r"^vertex\.time: must be a number"),
            (lambda: Vertex.waypoint(1, [0, 0]).add_constraint(1, [0]),
             r"^vertex\.derivative\[1\]: has 1 dimensions, expected 2"),
            (lambda: PolynomialOptimization([ok[0], Vertex.waypoint(1, [1, 0, 0]), ok[2]]),
             r"^vertices\[1\]\.position: has 3 dimensions, vertices\[0\] has 2"),
            (lambda: PolynomialOptimization([ok[0], "x"]), r"^vertices\[1\]: must be a Vertex"),
            (lambda: PolynomialOptimization(ok, 0), r"^derivative_to_optimize"),
            (lambda: PolynomialOptimization(ok, 4, degree=3), r"^degree"),
            (lambda: PolynomialOptimization(ok, 4, continuity=12), r"^continuity"),
            (lambda: PolynomialOptimization(ok, 4, degree=5), r"^degree: 5 is too low"),
            (lambda: PolynomialOptimization(
                [ok[0], Vertex.waypoint(1, [0, 0]).add_constraint(6, [0, 0]), ok[2]]),
             r"^vertices\[1\]: derivative 6 is fixed"),
            (lambda: PolynomialOptimization([Vertex.waypoint(0, 0), Vertex.waypoint(1, 1)])
             .solve_closed_form(), r"^vertices: the problem is under-constrained"),
            (lambda: PolynomialOptimization(ok).solve_closed_form([1.0, -1.0]), r"^durations"),
            (lambda: PolynomialOptimization(ok).solve_closed_form([1.0]), r"^durations"),
            (lambda: PolynomialOptimization(ok).solve_qp(solver="mosek9"), r"^solver"),
        ]
        for i, (fn, pattern) in enumerate(cases):
            with self.subTest(case=i, pattern=pattern):
                with self.assertRaises(ScenarioError) as ctx:
                    fn()
                self.assertOneLine(ctx, pattern)


class TestTiming(unittest.TestCase):

    @staticmethod
    def five_waypoints():
        """Stand-in for Fig 7.7 (the thesis does not list its waypoints): five
        seeded uniform points in the unit square, rest to rest, 1 s segments."""
        P = np.random.default_rng(0).uniform(0.0, 1.0, size=(5, 2))
        return ([Vertex.start_or_end(0.0, P[0])]
                + [Vertex.waypoint(t, p) for t, p in zip([1.0, 2.0, 3.0], P[1:-1])]
                + [Vertex.start_or_end(4.0, P[-1])])

    def test_gradient_matches_finite_differences(self):
        rng = np.random.default_rng(11)
        for M, k in [(2, 3), (4, 4), (5, 5)]:
            with self.subTest(segments=M, k=k):
                opt = PolynomialOptimization(random_vertices(rng, M, 2, True), k)
                T = opt.durations
                g = opt.cost_gradient(opt.solve_closed_form())
                fd = np.zeros(M)
                for i in range(M):
                    e = np.zeros(M)
                    e[i] = 1e-4 * T[i]
                    fd[i] = (opt.solve_closed_form(T + e).total_cost
                             - opt.solve_closed_form(T - e).total_cost) / (2 * e[i])
                self.assertLess(rel_err(g, fd), 1e-6)

    def test_fig_7_7_equal_total_duration(self):
        opt = PolynomialOptimization(self.five_waypoints())
        res = optimize_segment_times(opt, total_time=4.0)
        self.assertTrue(res.converged)
        self.assertAlmostEqual(res.durations.sum(), 4.0, delta=1e-12)
        self.assertLess(res.cost, res.initial_cost)
        # stationarity: dJ/dT_j equal for all j (= -K_t)
        g = opt.cost_gradient(res.solution)
        self.assertLess(np.max(np.abs(g + res.K_t)) / res.K_t, 1e-4)
        # the unconstrained (7.3.16) with that K_t gives the same durations
        res2 = optimize_segment_times(opt, K_t=res.K_t)
        self.assertTrue(res2.converged)
        self.assertLess(rel_err(res2.durations, res.durations), 1e-4)
        print(f"\n  Fig 7.7 stand-in (seeded waypoints, not the thesis'): J = "
              f"{res.initial_cost:.0f} with 1 s segments -> {res.cost:.0f} with durations "
              f"{np.round(res.durations, 3).tolist()} (K_t = {res.K_t:.0f}, "
              f"{res.iterations} iterations; thesis: 6507 -> 629 on its own waypoints)")

    def test_larger_K_t_gives_shorter_trajectory(self):
        opt = PolynomialOptimization(self.five_waypoints())
        a = optimize_segment_times(opt, K_t=100.0)
        b = optimize_segment_times(opt, K_t=10000.0)
        self.assertTrue(a.converged and b.converged)
        self.assertLess(b.durations.sum(), a.durations.sum())
        # for rest-to-rest vertices J scales as T^-(2k-1): at the optimum
        # (2k - 1) J = K_t sum(T)
        for r in (a, b):
            self.assertAlmostEqual(7 * r.cost / (r.K_t * r.durations.sum()), 1.0, delta=1e-4)

    def test_polished_durations_are_the_optimum_from_any_start(self):
        # The descent stops where rounding takes it; the Newton polish goes on
        # to the stationary point itself: the same durations to ~1e-12 from
        # other starts and descent tolerances, with dJ/dT_j equal for every j
        # far below the descent's 1e-5 (the descent alone: 1e-4, above).
        opt = PolynomialOptimization(self.five_waypoints())
        rng = np.random.default_rng(3)
        runs = [optimize_segment_times(opt, total_time=4.0)]
        for tol in (1e-3, 1e-4):
            start = rng.uniform(0.5, 1.5, len(opt.durations))
            runs.append(optimize_segment_times(opt, total_time=4.0, durations=start,
                                               tolerance=tol))
        for r in runs:
            self.assertTrue(r.converged)
            g = opt.cost_gradient(r.solution)
            self.assertLess(np.max(np.abs(g + r.K_t)) / r.K_t, 1e-9)
            self.assertLess(rel_err(r.durations, runs[0].durations), 1e-11)
        unpolished = optimize_segment_times(opt, total_time=4.0, polish=False)
        self.assertGreater(rel_err(unpolished.durations, runs[0].durations), 1e-9)
        free = optimize_segment_times(opt, K_t=runs[0].K_t)        # (7.3.16) itself
        self.assertLess(rel_err(free.durations, runs[0].durations), 1e-9)

    def test_bad_timing_input(self):
        opt = PolynomialOptimization(self.five_waypoints())
        for kw, pattern in [({}, "exactly one"), (dict(K_t=1.0, total_time=4.0), "exactly one"),
                            (dict(K_t=-1.0), "^K_t"), (dict(total_time=0.0), "^total_time")]:
            with self.subTest(**kw):
                with self.assertRaisesRegex(ScenarioError, pattern):
                    optimize_segment_times(opt, **kw)


if __name__ == "__main__":
    unittest.main()
