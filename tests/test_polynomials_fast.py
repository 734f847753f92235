"""Tests of the fast closed forms of the optimally smooth polynomials (thesis
7.3.12-15): the banded KKT solve (default) and the reduced free/fixed-derivative
form, against the thesis' QR-nullspace form, the `MathematicalProgram` QP and
an extended-precision reference.

The reference solves the same (float64) KKT system ``[2H A^T; A 0] z = [0; b]``
by iterative refinement with residuals in numpy's long double (80-bit on x86):
it is the exact solution of the problem as posed, to about 1e-13 here, so each
method's own rounding error can be measured instead of only their mutual
agreement.
"""

import unittest

import numpy as np
import scipy.linalg

from cmd_drake import ScenarioError
from cmd_drake.planning.closed_form import _hermite_structure, _kkt_structure
from cmd_drake.planning.polynomials import PolynomialOptimization, Vertex
from tests._shared import rel_err

WAYPOINTS = (2, 3, 5, 10, 20, 50)
ORDERS = (2, 3, 4, 5)


def random_vertices(rng, n_waypoints, dim, boundary_derivatives=False):
    """Seeded random vertices, rest-to-rest (or with random boundary
    derivatives), position-only inside; durations in [0.4, 2]."""
    times = np.concatenate([[rng.uniform(-1, 1)], rng.uniform(0.4, 2.0, n_waypoints - 1)]).cumsum()
    pos = rng.normal(size=(n_waypoints, dim))
    first = Vertex.start_or_end(times[0], pos[0])
    last = Vertex.start_or_end(times[-1], pos[-1])
    if boundary_derivatives:
        first.add_constraint(1, rng.normal(size=dim))
        last.add_constraint(2, rng.normal(size=dim))
    return [first] + [Vertex.waypoint(t, p) for t, p in zip(times[1:-1], pos[1:-1])] + [last]


def reference(opt, T=None, iterations=12):
    """Scaled coefficients x (n, D) and multipliers nu (m, D) of the raw
    constraints, by long-double iterative refinement of the dense KKT solve."""
    T = opt._check_durations(T)
    A, b, scale = opt._constraints(T)
    H = opt._cost_matrix(T)
    m, n = A.shape
    K = np.block([[2.0 * H, A.T], [A, np.zeros((m, m))]])
    rhs = np.vstack([np.zeros((n, b.shape[1])), b])
    lu = scipy.linalg.lu_factor(K)
    z = scipy.linalg.lu_solve(lu, rhs).astype(np.longdouble)
    KL, rL = K.astype(np.longdouble), rhs.astype(np.longdouble)
    for _ in range(iterations):
        z += scipy.linalg.lu_solve(lu, np.asarray(rL - KL @ z, dtype=float))
    z = np.asarray(z, dtype=float)
    return z[:n], z[n:] * scale[:, None]


def scaled_coefficients(sol):
    """(n, D) scaled coefficients ``a_m = c_m T^m``, segment-major."""
    return np.concatenate([s.coefficients.T * s.duration ** np.arange(s.coefficients.shape[1])
                           [:, None] for s in sol.segments])


class TestAccuracy(unittest.TestCase):
    """Each method against the extended-precision reference, 2..50 waypoints,
    k = 2..5 (measured worst cases in the comments)."""

    def test_banded_and_reduced_match_the_reference(self):
        rng = np.random.default_rng(314)
        for n in WAYPOINTS:
            for k in ORDERS:
                with self.subTest(waypoints=n, k=k):
                    opt = PolynomialOptimization(random_vertices(rng, n, 2, n % 2 == 0), k)
                    x_ref, nu_ref = reference(opt)
                    for method in ("banded", "reduced"):
                        sol = opt.solve_closed_form(method=method)
                        self.assertEqual(sol.method, "closed_form")    # no QR fallback
                        # measured <= 2e-9 (k = 5), <= 2e-10 (k = 4)
                        self.assertLess(rel_err(scaled_coefficients(sol), x_ref), 1e-8, method)
                        self.assertLess(rel_err(sol.multipliers, nu_ref), 1e-8, method)
                        J_ref = np.einsum("id,ij,jd->d", x_ref, opt._cost_matrix(opt.durations),
                                          x_ref)
                        self.assertLess(rel_err(sol.cost, J_ref), 1e-9, method)

    def test_agreement_with_qr(self):
        """The closed forms agree with the thesis' QR form to 1e-8 where the QR
        form is itself accurate (k <= 4); at k = 5 the QR form's own error
        reaches 1e-5 with many segments, and the banded solve is never farther
        from the reference than it."""
        rng = np.random.default_rng(2718)
        for n in WAYPOINTS:
            for k in ORDERS:
                with self.subTest(waypoints=n, k=k):
                    opt = PolynomialOptimization(random_vertices(rng, n, 3, n % 2 == 1), k)
                    qr = opt.solve_closed_form(method="qr")
                    self.assertEqual(qr.method, "closed_form:qr")
                    band = opt.solve_closed_form()
                    red = opt.solve_closed_form(method="reduced")
                    pq, pb, pr = qr.trajectory(), band.trajectory(), red.trajectory()
                    t = np.linspace(pq.start_time(), pq.end_time(), 300)
                    if k <= 4:
                        self.assertLess(rel_err(pb.vector_values(t), pq.vector_values(t)), 1e-8)
                        self.assertLess(rel_err(pr.vector_values(t), pq.vector_values(t)), 1e-8)
                        self.assertLess(rel_err(band.multipliers, qr.multipliers), 1e-8)
                    self.assertLess(rel_err(band.cost, qr.cost), 1e-8)
                    x_ref, _ = reference(opt)
                    e_band = rel_err(scaled_coefficients(band), x_ref)
                    e_qr = rel_err(scaled_coefficients(qr), x_ref)
                    # (one segment: the QR form is exact to ~1e-12, banded ~3e-11)
                    self.assertLessEqual(e_band, max(e_qr, 1e-10))

    def test_uneven_durations(self):
        """Neighbouring durations differing by up to e^4: the banded solve stays
        accurate (measured <= 3e-9) where the QR form loses digits or reports
        the well-posed problem as rank-deficient."""
        rng = np.random.default_rng(99)
        qr_failures = 0
        for n, k in [(10, 4), (20, 4), (40, 4), (12, 5), (30, 5)]:
            with self.subTest(waypoints=n, k=k):
                opt = PolynomialOptimization(random_vertices(rng, n, 1), k)
                T = opt.durations * np.exp(rng.uniform(-2, 2, n - 1))
                x_ref, _ = reference(opt, T)
                band = opt.solve_closed_form(T)
                self.assertEqual(band.method, "closed_form")
                self.assertLess(rel_err(scaled_coefficients(band), x_ref), 1e-8)
                try:
                    qr = opt.solve_closed_form(T, method="qr")
                    qr_failures += rel_err(scaled_coefficients(qr), x_ref) > 1e-8
                except ScenarioError:
                    qr_failures += 1
        print(f"\n  uneven durations: the QR form failed or lost accuracy (> 1e-8) in "
              f"{qr_failures} of 5 problems; the banded solve in none")

    def test_other_degrees_use_the_banded_solve(self):
        """degree != 2 continuity + 1 (no reduced form): banded vs reference.
        Degree 11 monomials lose digits in any method (measured: banded 1.5e-8,
        QR 1.1e-6)."""
        rng = np.random.default_rng(5)
        for k, degree, continuity, tol in [(4, 11, 4, 1e-7), (3, 9, 2, 1e-8), (2, 5, 1, 1e-8)]:
            with self.subTest(k=k, degree=degree, continuity=continuity):
                opt = PolynomialOptimization(random_vertices(rng, 8, 2), k, degree, continuity)
                x_ref, nu_ref = reference(opt)
                sol = opt.solve_closed_form()
                self.assertEqual(sol.method, "closed_form")
                e = rel_err(scaled_coefficients(sol), x_ref)
                self.assertLess(e, tol)
                self.assertLess(e, rel_err(scaled_coefficients(
                    opt.solve_closed_form(method="qr")), x_ref))
                self.assertLess(rel_err(sol.multipliers, nu_ref), 1e-8)
                with self.assertRaisesRegex(ScenarioError, r"^method: 'reduced' needs degree"):
                    opt.solve_closed_form(method="reduced")

    def test_against_the_qp(self):
        """Clarabel at its default 1e-10 tolerance (measured agreement <= 3e-9
        in positions)."""
        rng = np.random.default_rng(17)
        for n in (2, 10, 50):
            with self.subTest(waypoints=n):
                opt = PolynomialOptimization(random_vertices(rng, n, 2))
                cf, qp = opt.solve_closed_form(), opt.solve_qp()
                a, b = cf.trajectory(), qp.trajectory()
                t = np.linspace(a.start_time(), a.end_time(), 500)
                self.assertLess(rel_err(b.vector_values(t), a.vector_values(t)), 1e-7)
                self.assertLess(rel_err(qp.cost, cf.cost), 1e-7)

    def test_cost_gradient_from_each_method(self):
        """The envelope-theorem gradient (7.3.16) from the banded and reduced
        multipliers equals the one from the QR multipliers and central
        differences."""
        rng = np.random.default_rng(23)
        opt = PolynomialOptimization(random_vertices(rng, 6, 2, True), 4)
        T = opt.durations
        g = {m: opt.cost_gradient(opt.solve_closed_form(method=m))
             for m in ("banded", "reduced", "qr")}
        fd = np.zeros(T.size)
        for i in range(T.size):
            e = np.zeros(T.size)
            e[i] = 1e-4 * T[i]
            fd[i] = (opt.solve_closed_form(T + e).total_cost
                     - opt.solve_closed_form(T - e).total_cost) / (2 * e[i])
        for m in ("banded", "reduced"):
            self.assertLess(rel_err(g[m], g["qr"]), 1e-9, m)
            self.assertLess(rel_err(g[m], fd), 1e-6, m)


class TestStructure(unittest.TestCase):

    def test_waypoints_and_continuity_hold(self):
        """Every fixed derivative and every junction's continuity, from the
        segments' own coefficients (not through the solver's algebra)."""
        rng = np.random.default_rng(8)
        for method in ("banded", "reduced"):
            V = random_vertices(rng, 20, 2, True)
            opt = PolynomialOptimization(V)
            sol = opt.solve_closed_form(method=method)
            segs = sol.segments
            for j in range(opt.continuity + 1):
                size = max(np.max(np.abs(s.evaluate(np.linspace(0, s.duration, 50), j)))
                           for s in segs)
                for i, s in enumerate(segs):
                    start = s.evaluate(0.0, j)
                    if i == 0 or j in V[i].constraints or V[i].boundary:
                        want = V[i].constraints.get(j, np.zeros(2))
                        self.assertLess(np.max(np.abs(start - want)) / size, 1e-10)
                    if i:
                        left = segs[i - 1].evaluate(segs[i - 1].duration, j)
                        self.assertLess(np.max(np.abs(left - start)) / size, 1e-10,
                                        f"{method}: junction {i}, derivative {j}")
                end = segs[-1].evaluate(segs[-1].duration, j)
                want = V[-1].constraints.get(j, np.zeros(2))
                self.assertLess(np.max(np.abs(end - want)) / size, 1e-10)

    def test_structure_is_cached_and_read_only(self):
        rng = np.random.default_rng(4)
        a = PolynomialOptimization(random_vertices(rng, 7, 2))
        b = PolynomialOptimization(random_vertices(rng, 7, 3))     # same pattern, other D
        c = PolynomialOptimization(random_vertices(rng, 8, 2))
        for opt in (a, b, c):
            opt.solve_closed_form()
            opt.solve_closed_form(method="reduced")
        self.assertIs(a._kkt, b._kkt)
        self.assertIsNot(a._kkt, c._kkt)
        self.assertIs(a._hermite[0], b._hermite[0])
        self.assertIs(a._kkt, _kkt_structure(a.k, a.degree, a.n_segments, a._skeleton))
        self.assertIs(a._hermite[0], _hermite_structure(a.k, a.continuity, a.n_segments,
                                                        a._skeleton))
        with self.assertRaises(ValueError):
            a._kkt.base[0] = 1.0
        with self.assertRaises(ValueError):
            a._fall[0, 0] = 2.0
        # re-solving at other durations reuses the structure and matches a fresh
        # instance built with those durations
        T = a.durations * np.linspace(0.5, 2.0, a.n_segments)
        s1 = a.solve_closed_form(T)
        V = a.vertices
        times = V[0].time + np.concatenate([[0.0], np.cumsum(T)])
        V2 = [Vertex.start_or_end(times[0], V[0].constraints[0])] + \
             [Vertex.waypoint(t, v.constraints[0]) for t, v in zip(times[1:-1], V[1:-1])] + \
             [Vertex.start_or_end(times[-1], V[-1].constraints[0])]
        s2 = PolynomialOptimization(V2).solve_closed_form()
        # (the fresh instance's durations differ by rounding of the cumsum)
        self.assertLess(rel_err(scaled_coefficients(s1), scaled_coefficients(s2)), 1e-11)

    def test_ill_posed_problems_raise_with_every_method(self):
        cases = [
            [Vertex.waypoint(0, 0), Vertex.waypoint(1, 1)],
            [Vertex.waypoint(0, 0), Vertex.waypoint(1, 1), Vertex.waypoint(2, 0)],
            [Vertex.waypoint(0, 0), Vertex.free(1, 1), Vertex.waypoint(2, 0)],
        ]
        for i, V in enumerate(cases):
            for method in ("banded", "reduced", "qr"):
                with self.subTest(case=i, method=method):
                    with self.assertRaisesRegex(ScenarioError,
                                                r"^vertices: the problem is under-constrained"):
                        PolynomialOptimization(V).solve_closed_form(method=method)
        ok = [Vertex.start_or_end(0, 0), Vertex.start_or_end(1, 1)]
        with self.assertRaisesRegex(ScenarioError, r"^method: must be 'banded', 'reduced' or"):
            PolynomialOptimization(ok).solve_closed_form(method="lu")

    def test_fully_fixed_and_free_boundaries(self):
        """No free unknowns (one segment between boundary vertices: the unique
        nonic) and free end derivatives (only positions at the ends)."""
        T = 2.0
        for method in ("banded", "reduced"):
            sol = PolynomialOptimization([Vertex.start_or_end(0.0, 0.0),
                                          Vertex.start_or_end(T, 1.0)]).solve_closed_form(
                method=method)
            ref = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)
            np.testing.assert_allclose(scaled_coefficients(sol)[:, 0], ref, atol=1e-9)
        V = [Vertex.waypoint(0, 0.0).add_constraint(1, 0.0).add_constraint(2, 0.0)
             .add_constraint(3, 0.0), Vertex.waypoint(1.0, 1.0), Vertex.waypoint(2.5, -1.0)]
        opt = PolynomialOptimization(V)
        x_ref, _ = reference(opt)
        for method in ("banded", "reduced"):
            sol = opt.solve_closed_form(method=method)
            self.assertLess(rel_err(scaled_coefficients(sol), x_ref), 1e-9)


if __name__ == "__main__":
    unittest.main()
