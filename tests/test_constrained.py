"""Tests of the velocity-constrained trajectories (thesis 7.4.1-21): subsegments,
the recursively constrained QP, SOS interval constraints and the M-gon circular
limit.  Feasibility is checked exactly, at the real roots of the derivative of
the constrained quantity on every Drake segment (not by sampling)."""

import math
import unittest

import numpy as np
from numpy.polynomial import polynomial as npoly
from pydrake.trajectories import PiecewisePolynomial

from cmd_drake import ScenarioError
from cmd_drake.planning.constrained import (
    LinearBound,
    VelocityConstrainedProblem,
    polygon_bounds,
    polynomial_maximum,
    solve_recursive,
    solve_sos,
    subdivide,
    velocity_bounds,
)
from cmd_drake.planning.polynomials import PolynomialOptimization, Vertex
from cmd_drake.planning.reduced_qp import interval_maxima


def random_vertices(rng, n, dim=2, speed=0.5):
    """Seeded standard-normal waypoints, rest at both ends, times so that the
    mean speed is ``speed`` (plus 0.3 s per segment)."""
    P = rng.normal(size=(n, dim))
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1) / speed
                                         + 0.3)])
    return ([Vertex.start_or_end(t[0], P[0])]
            + [Vertex.waypoint(t[i], P[i]) for i in range(1, n - 1)]
            + [Vertex.start_or_end(t[-1], P[-1])])


def coefficients(pp, seg, row):
    return np.asarray(pp.getPolynomial(seg, row, 0).GetCoefficients(), dtype=float)


def exact_max(c, T):
    """Maximum of the polynomial c (ascending, local time) on [0, T], at the
    real roots of c' in [0, T] and the ends (independent of the module's
    `polynomial_maximum`: numpy's roots in local time, not normalised)."""
    dc = npoly.polyder(c)
    cand = [0.0, T]
    if len(dc) > 1 and np.any(dc[1:] != 0):
        r = np.roots(dc[::-1])
        cand += [x.real for x in r if abs(x.imag) < 1e-6 and 0 <= x.real <= T]
    return max(npoly.polyval(t, c) for t in cand)


def max_abs_velocity(pp, row):
    out = 0.0
    for i in range(pp.get_number_of_segments()):
        T = pp.end_time(i) - pp.start_time(i)
        dc = npoly.polyder(coefficients(pp, i, row))
        out = max(out, exact_max(dc, T), exact_max(-dc, T))
    return out


def max_speed(pp, a=0, b=1):
    """Exact max of sqrt(dS_a^2 + dS_b^2): max of the polynomial speed^2."""
    out = 0.0
    for i in range(pp.get_number_of_segments()):
        T = pp.end_time(i) - pp.start_time(i)
        dx = npoly.polyder(coefficients(pp, i, a))
        dy = npoly.polyder(coefficients(pp, i, b))
        out = max(out, exact_max(npoly.polyadd(npoly.polymul(dx, dx), npoly.polymul(dy, dy)), T))
    return math.sqrt(out)


class TestSubsegments(unittest.TestCase):

    def test_single_segment_split(self):
        """Three subsegments of one rest-to-rest segment (7.4.1-3: no
        intermediate position) keep the boundary conditions and, having more
        freedom (only C^4 at the junctions), cost less than the unique nonic
        of 7.3; splitting the subsegments again costs less still."""
        V = [Vertex.start_or_end(0.0, [0.0, 1.0]), Vertex.start_or_end(1.7, [1.0, -0.5])]
        one = PolynomialOptimization(V).solve_closed_form()
        three = VelocityConstrainedProblem(V, []).unconstrained()
        six = PolynomialOptimization(subdivide(subdivide(V), parts=2)).solve_closed_form()
        self.assertEqual(len(three.segments), 3)
        np.testing.assert_allclose(three.breaks, [0, 1.7 / 3, 3.4 / 3, 1.7], atol=1e-12)
        self.assertLess(three.total_cost, one.total_cost * (1 - 1e-3))
        self.assertLess(six.total_cost, three.total_cost * (1 - 1e-3))
        pp = three.trajectory()
        for order in range(5):
            d = pp.derivative(order) if order else pp
            np.testing.assert_allclose(d.value(0.0).ravel(), [0, 1] if order == 0 else 0,
                                       atol=1e-9)
            np.testing.assert_allclose(d.value(1.7).ravel(), [1, -0.5] if order == 0 else 0,
                                       atol=1e-9)

    def test_subdivide_durations_and_merging(self):
        V = [Vertex.start_or_end(0.0, [0.0]), Vertex.waypoint(2.0, [1.0]),
             Vertex.start_or_end(3.0, [0.0])]
        out = subdivide(V, [[1, 2, 1], [0, 1, 0]])
        np.testing.assert_allclose([v.time for v in out], [0, 0.5, 1.5, 2.0, 3.0])
        self.assertEqual(len(out[1].constraints), 0)          # free vertex
        with self.assertRaisesRegex(ScenarioError, "subsegment_durations"):
            subdivide(V, [[1, 2, 1]])
        with self.assertRaisesRegex(ScenarioError, "subsegment_durations"):
            subdivide(V, [[1, -1, 1], [1, 1, 1]])

    def test_polynomial_maximum_against_dense_sampling(self):
        rng = np.random.default_rng(7)
        for _ in range(50):
            c = rng.normal(size=rng.integers(1, 10))
            T = rng.uniform(0.1, 3.0)
            t_star, g = polynomial_maximum(c, T)
            dense = npoly.polyval(np.linspace(0, T, 20001), c).max()
            self.assertGreaterEqual(g, dense - 1e-12 * max(1, abs(dense)))
            self.assertLess(g - dense, 1e-6 * max(1, abs(dense)))
            self.assertAlmostEqual(npoly.polyval(t_star, c), g, delta=1e-12 * max(1, abs(g)))


class TestVelocityConstrained(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        rng = np.random.default_rng(20240602)
        cls.V = random_vertices(rng, 6, speed=0.7)
        cls.v = 1.0
        cls.prob = VelocityConstrainedProblem(cls.V, velocity_bounds(2, cls.v))
        cls.free = cls.prob.unconstrained()
        cls.rec = cls.prob.solve_recursive()
        cls.sos = cls.prob.solve_sos()

    def test_unconstrained_case_violates(self):
        """The case is meaningful: the unconstrained optimum exceeds v."""
        self.assertGreater(max(max_abs_velocity(self.free.trajectory(), r) for r in (0, 1)),
                           1.2 * self.v)

    def test_limits_hold_exactly(self):
        for name, sol, tol in (("recursive", self.rec, 1e-7), ("sos", self.sos, 1e-7)):
            pp = sol.trajectory()
            self.assertIsInstance(pp, PiecewisePolynomial)
            for row in (0, 1):
                with self.subTest(method=name, row=row):
                    self.assertLessEqual(max_abs_velocity(pp, row), self.v * (1 + tol))

    def test_waypoints_continuity_and_cost(self):
        for name, sol in (("recursive", self.rec), ("sos", self.sos)):
            with self.subTest(method=name):
                pp = sol.trajectory()
                for v in self.V:
                    np.testing.assert_allclose(pp.value(v.time).ravel(), v.constraints[0],
                                               atol=1e-8)
                for order in range(5):
                    d = pp.derivative(order) if order else pp
                    for i in range(pp.get_number_of_segments() - 1):
                        t = pp.end_time(i)
                        left = np.array([npoly.polyval(t - pp.start_time(i),
                                                       npoly.polyder(coefficients(pp, i, r), order))
                                         for r in (0, 1)])
                        np.testing.assert_allclose(left, d.value(t).ravel(),
                                                   atol=1e-7 * max(1, np.abs(left).max()))
                np.testing.assert_allclose(pp.derivative(1).value(pp.end_time()).ravel(), 0,
                                           atol=1e-8)
                # the limits cost smoothness
                self.assertGreater(sol.cost, self.free.total_cost * (1 + 1e-3))

    def test_sos_agrees_with_recursive(self):
        """Both are exact for univariate polynomials: same optimum."""
        self.assertLess(abs(self.sos.cost - self.rec.cost) / self.rec.cost, 1e-5)
        t = np.linspace(self.V[0].time, self.V[-1].time, 500)
        a = self.rec.trajectory().vector_values(t)
        b = self.sos.trajectory().vector_values(t)
        self.assertLess(np.abs(a - b).max(), 1e-3)
        self.assertGreater(self.rec.iterations, 1)
        self.assertEqual(self.sos.method, "sos:clarabel")

    def test_sos_certificates_where_needed_match_the_thesis_program(self):
        """Certificates only where an exact check finds a bound exceeded: the
        same optimum as one on every subsegment and bound, with fewer."""
        full = self.prob.solve_sos(certify="all")
        M = self.prob.problem.n_segments * len(self.prob.bounds)
        self.assertEqual((full.iterations, full.n_constraints), (1, M))
        self.assertLess(self.sos.n_constraints, M // 4)
        self.assertGreaterEqual(self.sos.n_constraints, 1)
        self.assertLess(abs(full.cost - self.sos.cost) / full.cost, 1e-6)
        self.assertLessEqual(self.sos.max_violation, 1e-7)
        self.assertLessEqual(full.max_violation, 1e-7)
        with self.assertRaisesRegex(ScenarioError, "^certify: must be 'needed' or 'all'"):
            self.prob.solve_sos(certify="some")

    def test_sos_falls_back_to_the_full_program(self):
        """Where Clarabel fails on a program with certificates where needed, the
        thesis' program (every subsegment and bound) is solved instead."""
        from unittest import mock

        from cmd_drake.planning import sos as sos_module
        real = sos_module._solve_certified
        M = self.prob.problem.n_segments * len(self.prob.bounds)
        sizes = []

        def failing_when_partial(problem, pairs, tolerance):
            sizes.append(len(pairs))
            if len(pairs) < M:
                raise ScenarioError("velocity limits: the SOS program is infeasible or failed")
            return real(problem, pairs, tolerance)

        with mock.patch.object(sos_module, "_solve_certified", failing_when_partial):
            sol = self.prob.solve_sos()
        self.assertEqual(sizes[-1], M)
        self.assertLess(sizes[0], M)
        self.assertEqual(sol.n_constraints, M)
        self.assertLess(abs(sol.cost - self.sos.cost) / self.sos.cost, 1e-6)

    def test_osqp_recursive(self):
        sol = self.prob.solve_recursive(solver="osqp")
        for row in (0, 1):
            self.assertLessEqual(max_abs_velocity(sol.trajectory(), row), self.v * (1 + 1e-5))
        self.assertLess(abs(sol.cost - self.rec.cost) / self.rec.cost, 1e-4)

    def test_function_api(self):
        pp = solve_recursive(self.V[:3], 1.0)
        self.assertLessEqual(max_abs_velocity(pp, 0), 1 + 1e-7)
        pp = solve_sos(self.V[:3], [1.0, None])
        self.assertLessEqual(max_abs_velocity(pp, 0), 1 + 1e-7)

    def test_higher_order_bound(self):
        """The same machinery bounds an acceleration (order 2)."""
        V = self.V[:3]
        free = VelocityConstrainedProblem(V, []).unconstrained().trajectory()
        a_free = max(max_abs_velocity(free.derivative(1), r) for r in (0, 1))
        a_max = 0.7 * a_free
        bounds = [LinearBound(2, w, a_max) for w in ([1, 0], [-1, 0], [0, 1], [0, -1])]
        sol = VelocityConstrainedProblem(V, bounds).solve_recursive()
        a = max(max_abs_velocity(sol.trajectory().derivative(1), r) for r in (0, 1))
        self.assertLessEqual(a, a_max * (1 + 1e-7))


class TestReducedRecursion(unittest.TestCase):
    """The default recursion (DAQP on the free vertex derivatives) against the
    full `MathematicalProgram` recursion (Clarabel) on the same problems."""

    def test_interval_maxima_batch_against_dense_sampling(self):
        rng = np.random.default_rng(11)
        C = rng.normal(size=(200, 9))
        C[:20, -1] = 0.0                           # lower degrees: the trimmed path
        C[20:25, -3:] = 0.0
        s, v = interval_maxima(C)
        grid = np.linspace(0.0, 1.0, 20001)
        dense = npoly.polyval(grid, C.T).max(axis=1)
        self.assertTrue(np.all(v >= dense - 1e-12 * np.maximum(1, np.abs(dense))))
        self.assertLess(np.max(v - dense), 1e-6)
        np.testing.assert_allclose(npoly.polyval(s, C.T)[np.arange(200), np.arange(200)], v,
                                   atol=1e-12)
        # a Bernstein bound replaces a maximum only where it is below the threshold,
        # and it is an upper bound
        below = np.full(200, np.median(v))
        s2, v2 = interval_maxima(C, below)
        skipped = v2 != v
        self.assertTrue(np.any(skipped))
        self.assertTrue(np.all(v2[skipped] <= below[skipped]))
        self.assertTrue(np.all(v2 >= v - 1e-12))
        np.testing.assert_array_equal(v2[v > below], v[v > below])

    def test_same_constraints_and_cost_as_the_mathematical_program(self):
        rng = np.random.default_rng(20240602)
        for n, bounds in ((6, velocity_bounds(2, 1.0)), (5, velocity_bounds(2, 1.0, (0, 1), 8)),
                          (8, velocity_bounds(2, [0.8, 1.2]))):
            V = random_vertices(rng, n, speed=0.7)
            prob = VelocityConstrainedProblem(V, bounds)
            fast = prob.solve_recursive()
            ref = prob.solve_recursive(solver="clarabel")
            with self.subTest(n=n, bounds=len(bounds)):
                self.assertEqual(fast.method, "recursive:daqp")
                self.assertGreater(fast.iterations, 1)
                self.assertLessEqual(fast.max_violation, 1e-7)
                self.assertAlmostEqual(fast.max_violation, prob.max_violation(fast.solution),
                                       delta=1e-12)
                self.assertLess(fast.cost, ref.cost * (1 + 1e-7))
                self.assertLess(abs(fast.cost - ref.cost) / ref.cost, 1e-6)
                t = np.linspace(V[0].time, V[-1].time, 400)
                self.assertLess(np.abs(fast.trajectory().vector_values(t)
                                       - ref.trajectory().vector_values(t)).max(), 1e-4)

    def test_other_degrees_use_the_mathematical_program(self):
        """Degree 11 with continuity 4 has no Hermite form: Clarabel solves it."""
        rng = np.random.default_rng(3)
        V = random_vertices(rng, 4, speed=0.7)
        prob = VelocityConstrainedProblem(V, velocity_bounds(2, 1.0), degree=11)
        sol = prob.solve_recursive()
        self.assertEqual(sol.method, "recursive:clarabel")
        self.assertLessEqual(sol.max_violation, 1e-7)

    def test_bad_solver(self):
        prob = VelocityConstrainedProblem(random_vertices(np.random.default_rng(1), 3),
                                          velocity_bounds(2, 1.0))
        with self.assertRaisesRegex(ScenarioError, "^solver: must be 'daqp', 'clarabel' or"):
            prob.solve_recursive(solver="mosek")


class TestCircularPolygon(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        rng = np.random.default_rng(99)
        cls.V = random_vertices(rng, 5, speed=0.7)
        cls.v = 1.0
        cls.results = {}
        for kind in ("inscribed", "circumscribed"):
            for M in (4, 8, 16):
                prob = VelocityConstrainedProblem(
                    cls.V, velocity_bounds(2, cls.v, circular=(0, 1), sides=M, polygon=kind))
                cls.results[kind, M] = prob.solve_recursive()
        cls.free = prob.unconstrained()

    def test_inscribed_polygon_keeps_the_circle(self):
        for M in (4, 8, 16):
            with self.subTest(M=M):
                s = max_speed(self.results["inscribed", M].trajectory())
                self.assertLessEqual(s, self.v * (1 + 1e-7))

    def test_circumscribed_polygon_bound(self):
        for M in (4, 8, 16):
            with self.subTest(M=M):
                s = max_speed(self.results["circumscribed", M].trajectory())
                self.assertLessEqual(s, self.v / math.cos(math.pi / M) * (1 + 1e-7))
        self.assertGreater(max_speed(self.free.trajectory()), 1.2 * self.v)

    def test_conservative_ordering(self):
        """Nested polygons: inscribed 4 < 8 < 16 < circle < circumscribed 16 < 8 < 4,
        so the optimal costs are ordered the other way."""
        J = [self.results["inscribed", M].cost for M in (4, 8, 16)] + \
            [self.results["circumscribed", M].cost for M in (16, 8, 4)]
        for a, b in zip(J, J[1:]):
            self.assertGreater(a, b)
        self.assertGreater(J[-1], self.free.total_cost)

    def test_circumscribed_square_is_the_per_axis_limit(self):
        a = self.results["circumscribed", 4].cost
        b = VelocityConstrainedProblem(self.V, velocity_bounds(2, self.v)).solve_recursive().cost
        self.assertLess(abs(a - b) / b, 1e-6)

    def test_sos_polygon(self):
        prob = VelocityConstrainedProblem(self.V, velocity_bounds(2, self.v, (0, 1), 8))
        sos = prob.solve_sos()
        rec = self.results["inscribed", 8]
        self.assertLess(abs(sos.cost - rec.cost) / rec.cost, 1e-5)
        self.assertLessEqual(max_speed(sos.trajectory()), self.v * (1 + 1e-7))


class TestErrors(unittest.TestCase):

    def setUp(self):
        self.V = [Vertex.start_or_end(0, [0.0, 0.0]), Vertex.start_or_end(2, [1.0, 0.0])]

    def test_bad_limits(self):
        for bad in (0.0, -1.0, float("nan"), "fast"):
            with self.subTest(v_max=bad):
                with self.assertRaisesRegex(ScenarioError, r"^v_max\[0\]: must be (a )?positive"):
                    velocity_bounds(2, bad)
        with self.assertRaisesRegex(ScenarioError, r"^v_max: must be positive"):
            velocity_bounds(2, float("nan"), circular=(0, 1), sides=8)
        with self.assertRaisesRegex(ScenarioError, "sides"):
            polygon_bounds(2, 1.0, 2)
        with self.assertRaisesRegex(ScenarioError, "polygon"):
            polygon_bounds(2, 1.0, 8, polygon="hexagonal")
        with self.assertRaisesRegex(ScenarioError, "sides"):
            velocity_bounds(2, 1.0, circular=(0, 1))
        with self.assertRaisesRegex(ScenarioError, "circular dims"):
            velocity_bounds(2, 1.0, circular=(0, 2), sides=8)

    def test_bad_vertices(self):
        with self.assertRaisesRegex(ScenarioError, "at least 2"):
            VelocityConstrainedProblem(self.V[:1], velocity_bounds(2, 1.0))
        with self.assertRaisesRegex(ScenarioError, "must be greater"):
            VelocityConstrainedProblem(self.V[::-1], velocity_bounds(2, 1.0))
        with self.assertRaisesRegex(ScenarioError, "weights"):
            VelocityConstrainedProblem(self.V, [LinearBound(1, np.ones(3), 1.0)])

    def test_infeasible(self):
        """1 m in 2 s at rest-to-rest needs a peak speed above 0.5 m/s."""
        prob = VelocityConstrainedProblem(self.V, velocity_bounds(2, 0.45))
        for method in (prob.solve_recursive, prob.solve_sos):
            with self.subTest(method=method.__name__):
                with self.assertRaisesRegex(ScenarioError, "^velocity limits: .*infeasible"):
                    method()


if __name__ == "__main__":
    unittest.main()
