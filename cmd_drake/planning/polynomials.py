"""Optimally smooth piecewise polynomials through waypoints (thesis 7.3).

Each flat output is a chain of polynomial `Segment` s between `Vertex` es
(vocabulary of ethz-asl/mav_trajectory_generation).  The trajectory minimises
the integral of the squared k-th derivative (7.3.2, default k = 4, snap)::

    J = sum_i int_0^{T_i} (d^k p_i / dt^k)^2 dt

subject to (7.3.1): the fixed derivatives of every vertex, and continuity of
the derivatives ``0 .. continuity`` at every junction.  Two kinds of vertex
(the thesis' waypoint kinds):

* *boundary* (`Vertex.start_or_end`): every derivative ``0 .. continuity`` is
  fixed (the given values, zero otherwise: at rest);
* *position* (`Vertex.waypoint`): only the position (plus any derivatives
  added with `Vertex.add_constraint`).

Conventions
-----------
Coefficients are in ascending powers of the *local* segment time
``t in [0, T_i]`` (as Drake's `PiecewisePolynomial`): ``p_i(t) = sum_m c_m t^m``.
Defaults: degree ``2k + 1`` and continuity ``k`` (for k = 4: nonic
segments, C^4 at the junctions, which the flat map needs for S1, S2, and a
single segment between two boundary vertices is the thesis' unique nonic of
7.3).

Internally each segment uses the normalised time ``s = t / T_i`` and each
constraint of derivative order j is scaled by ``T^j``; this keeps the problem
well conditioned for any durations and leaves the solution unchanged.

Solvers
-------
``closed_form`` (7.3.12-15), three interchangeable linear-algebra routes to
the same optimum (`PolynomialOptimization.solve_closed_form`; the solvers and
their cached structures are in `cmd_drake.planning.closed_form`):

* ``method="qr"``, the thesis' QR-nullspace form: with
  ``A^T = [Q_hat Q_N] [R_hat; 0]``, ``x = Q_N v + Q_hat R_hat^-T b`` and
  ``v = -(Q_N^T H Q_N)^-1 Q_N^T H Q_hat R_hat^-T b`` (dense, O(M^3));
* ``method="banded"`` (default), the KKT system of the same program ordered
  segment by segment, which is banded: one banded LU, O(M);
* ``method="reduced"``, the free/fixed end-derivative form (Richter et al.):
  one banded Cholesky over the free vertex derivatives, O(M).

``qp``: the same program (7.3.5-11) posed with `MathematicalProgram` and
solved by Clarabel (default) or OSQP.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Dict, List, Sequence

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.planning.closed_form import banded_kkt_solve, qr_nullspace_solve, reduced_solve, unit_matrices

__all__ = ["Derivative", "Vertex", "Segment", "PolynomialSolution", "PolynomialOptimization",
           "solve_closed_form", "solve_qp"]


class Derivative(enum.IntEnum):
    """Named derivative orders."""

    POSITION = 0
    VELOCITY = 1
    ACCELERATION = 2
    JERK = 3
    SNAP = 4
    CRACKLE = 5
    POP = 6


def _finite_vector(value, name, dim=None):
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ScenarioError(f"{name}: must be a number or a 1-D array of numbers, "
                            f"got {value!r}") from None
    if a.ndim != 1:
        raise ScenarioError(f"{name}: must be a number or a 1-D array, got shape {a.shape}")
    if dim is not None and a.shape[0] != dim:
        raise ScenarioError(f"{name}: has {a.shape[0]} dimensions, expected {dim}")
    if not np.all(np.isfinite(a)):
        raise ScenarioError(f"{name}: contains NaN or inf ({a.tolist()})")
    return a


class Vertex:
    """A waypoint: a time and fixed values of some derivatives (D dimensions).

    Parameters
    ----------
    time : float
        Absolute time (s) at which the trajectory passes the vertex.
    position : float or (D,) array
        The position (derivative 0), one value per flat output.
    boundary : bool
        If True, every derivative up to the problem's continuity order that is
        not given is fixed to zero (a start or end at rest).
    """

    def __init__(self, time, position, boundary: bool = False):
        try:
            self.time = float(time)
        except (TypeError, ValueError):
            raise ScenarioError(f"vertex.time: must be a number, got {time!r}") from None
        if not math.isfinite(self.time):
            raise ScenarioError(f"vertex.time: must be finite, got {time!r}")
        pos = _finite_vector(position, "vertex.position")
        self.constraints: Dict[int, np.ndarray] = {0: pos}
        self._dimension = pos.shape[0]
        self.boundary = bool(boundary)

    @classmethod
    def start_or_end(cls, time, position, derivatives: Dict[int, object] | None = None):
        """A boundary vertex: all derivatives fixed, zero unless given in
        ``derivatives`` ({order: value})."""
        v = cls(time, position, boundary=True)
        for order, value in (derivatives or {}).items():
            v.add_constraint(order, value)
        return v

    @classmethod
    def waypoint(cls, time, position):
        """A position-only vertex."""
        return cls(time, position)

    @classmethod
    def free(cls, time, dimension: int):
        """A vertex with no fixed derivative (only continuity): a subsegment
        boundary of (7.4.1-3)."""
        v = cls(time, np.zeros(int(dimension)))
        del v.constraints[0]
        return v

    @property
    def dimension(self) -> int:
        return self._dimension

    def add_constraint(self, order, value) -> "Vertex":
        """Fix derivative ``order`` (>= 1) to ``value`` (D,)."""
        if int(order) != order or order < 0:
            raise ScenarioError(f"vertex derivative order: must be a non-negative integer, "
                                f"got {order!r}")
        self.constraints[int(order)] = _finite_vector(
            value, f"vertex.derivative[{int(order)}]", self.dimension)
        return self

    def __repr__(self):
        kind = "boundary" if self.boundary else "waypoint"
        cons = {k: v.tolist() for k, v in sorted(self.constraints.items())}
        return f"Vertex({kind}, t={self.time:g}, {cons})"


@dataclass
class Segment:
    """One polynomial piece: a duration and a (D, degree + 1) coefficient
    array, ascending powers of local time ``t in [0, duration]``."""

    duration: float
    coefficients: np.ndarray

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        """The ``derivative``-th derivative at local times t: (D,) or (D, N)."""
        c = self.coefficients
        for _ in range(derivative):
            c = c[:, 1:] * np.arange(1, c.shape[1])
        t = np.asarray(t, dtype=float)
        out = np.zeros((c.shape[0],) + t.shape)
        for m in range(c.shape[1] - 1, -1, -1):
            out = out * t + c[:, m].reshape((-1,) + (1,) * t.ndim)
        return out


@dataclass
class PolynomialSolution:
    """The optimal piecewise polynomial of one solve.

    Attributes
    ----------
    segments : list of Segment
    breaks : (M + 1,) array of absolute times
    cost : (D,) array, J of (7.3.2) per dimension
    method : str
    multipliers : (m, D) array or None
        Lagrange multipliers of the (raw, unscaled) constraints (closed form).
    """

    segments: List[Segment]
    breaks: np.ndarray
    cost: np.ndarray
    method: str
    multipliers: np.ndarray | None = field(default=None, repr=False)

    @property
    def total_cost(self) -> float:
        """J summed over the dimensions (the first term of 7.3.16)."""
        return float(np.sum(self.cost))

    def trajectory(self):
        """The solution as a Drake `PiecewisePolynomial` (D rows, 1 column)."""
        from pydrake.polynomial import Polynomial
        from pydrake.trajectories import PiecewisePolynomial
        mats = [np.array([[Polynomial(np.ascontiguousarray(row))] for row in s.coefficients])
                for s in self.segments]
        return PiecewisePolynomial(mats, [float(t) for t in self.breaks])


class PolynomialOptimization:
    """The optimally smooth polynomial program of (7.3.1-11) for fixed vertices.

    Parameters
    ----------
    vertices : sequence of Vertex
        At least two, strictly increasing times, equal dimensions.
    derivative_to_optimize : int
        k of (7.3.2) (default 4, snap).
    degree : int, optional
        Polynomial degree of every segment (default ``2k + 1``).
    continuity : int, optional
        Highest derivative continuous at junctions and fixed at boundary
        vertices (default ``k``).

    Raises
    ------
    ScenarioError
        Bad vertices (count, times, shapes, NaN) or an ill-posed problem.
    """

    def __init__(self, vertices: Sequence[Vertex], derivative_to_optimize: int = Derivative.SNAP,
                 degree: int | None = None, continuity: int | None = None):
        k = derivative_to_optimize
        if isinstance(k, bool) or int(k) != k or k < 1:
            raise ScenarioError(f"derivative_to_optimize: must be an integer >= 1, got {k!r}")
        self.k = k = int(k)
        self.degree = N = 2 * k + 1 if degree is None else degree
        self.continuity = c = k if continuity is None else continuity
        if isinstance(N, bool) or int(N) != N or N < k:
            raise ScenarioError(f"degree: must be an integer >= derivative_to_optimize ({k}), "
                                f"got {N!r}")
        if isinstance(c, bool) or int(c) != c or not 0 <= c <= N:
            raise ScenarioError(f"continuity: must be an integer in [0, degree={N}], got {c!r}")
        self.degree, self.continuity = N, c = int(N), int(c)
        vertices = list(vertices)
        if len(vertices) < 2:
            raise ScenarioError(f"vertices: need at least 2 waypoints, got {len(vertices)}")
        for i, v in enumerate(vertices):
            if not isinstance(v, Vertex):
                raise ScenarioError(f"vertices[{i}]: must be a Vertex, got {type(v).__name__}")
        D = vertices[0].dimension
        for i, v in enumerate(vertices):
            if v.dimension != D:
                raise ScenarioError(f"vertices[{i}].position: has {v.dimension} dimensions, "
                                    f"vertices[0] has {D}")
            for order in v.constraints:
                if order > c:
                    raise ScenarioError(
                        f"vertices[{i}]: derivative {order} is fixed but only derivatives up to "
                        f"continuity={c} are constrained")
            if i and not v.time > vertices[i - 1].time:
                raise ScenarioError(
                    f"vertices[{i}].time: must be greater than vertices[{i - 1}].time "
                    f"({vertices[i - 1].time:g}), got {v.time:g}")
        self.vertices = vertices
        self.dimension = D
        self.n_segments = len(vertices) - 1
        self.n_coefficients = N + 1
        self.durations = np.diff([v.time for v in vertices])
        self._build_structure()
        # Constant unit-time matrices (cached per (k, degree), read-only).
        self._fall, self._H_unit = unit_matrices(k, N)
        self._kkt = None                  # banded KKT structure, built on first use
        self._hermite = None              # reduced-form structure and fixed values

    # ------------------------------------------------------------ structure
    def _fixed_orders(self, v: Vertex):
        orders = set(v.constraints)
        if v.boundary:
            orders |= set(range(self.continuity + 1))
        return sorted(orders)

    def _value(self, v: Vertex, order):
        value = v.constraints.get(order)
        return self._zero if value is None else value

    def _build_structure(self):
        """Constraint rows as (kind, segment, order, value) records.

        kind "start": p_seg^(j)(0) = value; "end": p_seg^(j)(T) = value;
        "cont": p_seg^(j)(T) - p_{seg+1}^(j)(0) = 0.
        """
        rows = []
        M, c = self.n_segments, self.continuity
        self._zero = np.zeros(self.dimension)
        self._zero.setflags(write=False)
        for i, v in enumerate(self.vertices):
            fixed = self._fixed_orders(v)
            if i > 0:
                for j in fixed:
                    rows.append(("end", i - 1, j, self._value(v, j)))
            if i < M:
                for j in fixed:
                    rows.append(("start", i, j, self._value(v, j)))
            if 0 < i < M:
                for j in range(c + 1):
                    if j not in fixed:
                        rows.append(("cont", i - 1, j, self._zero))
        self._rows = rows
        # Vectorised views of the rows for the banded solver: the skeleton
        # (hashable: it keys the cached KKT structure), the fixed values and the
        # segment and order of every row (its scale T_seg^order).
        self._skeleton = tuple((kind, i, j) for kind, i, j, _ in rows)
        self._row_values = (np.array([r[3] for r in rows], dtype=float) if rows
                            else np.zeros((0, self.dimension)))
        self._row_segment = np.array([r[1] for r in rows], dtype=np.intp)
        self._row_order = np.array([r[2] for r in rows], dtype=float)
        n_rows, n_var = len(rows), M * (self.degree + 1)
        if n_rows > n_var:
            raise ScenarioError(
                f"degree: {self.degree} is too low for these vertices ({n_rows} constraints on "
                f"{n_var} coefficients); raise it or lower continuity")

    def _constraints(self, T):
        """Scaled A (m x n) and b (m x D) for durations T, and the row scales."""
        N1 = self.degree + 1
        A = np.zeros((len(self._rows), self.n_segments * N1))
        b = np.zeros((len(self._rows), self.dimension))
        scale = np.zeros(len(self._rows))
        for r, (kind, i, j, value) in enumerate(self._rows):
            s = T[i] ** j
            scale[r] = s
            if kind == "start":
                A[r, i * N1 + j] = self._fall[j, j]
            else:
                A[r, i * N1:(i + 1) * N1] = self._fall[j]
                if kind == "cont":
                    A[r, (i + 1) * N1 + j] -= self._fall[j, j] * (T[i] / T[i + 1]) ** j
            b[r] = value * s
        return A, b, scale

    def _cost_matrix(self, T):
        N1 = self.degree + 1
        H = np.zeros((self.n_segments * N1,) * 2)
        for i, Ti in enumerate(T):
            H[i * N1:(i + 1) * N1, i * N1:(i + 1) * N1] = self._H_unit * Ti ** (1 - 2 * self.k)
        return H

    def _to_segments(self, a, T):
        """Segments from the scaled coefficients a (M (N + 1), D), ``c_m = a_m / T^m``."""
        N1 = self.degree + 1
        C = a.reshape(len(T), N1, -1).transpose(0, 2, 1) / (T[:, None] ** np.arange(N1))[:, None, :]
        return [Segment(Ti, Ci) for Ti, Ci in zip(T.tolist(), C)]

    def _check_durations(self, T):
        T = np.asarray(T if T is not None else self.durations, dtype=float)
        if T.shape != (self.n_segments,):
            raise ScenarioError(f"durations: need {self.n_segments} values, got shape {T.shape}")
        if not np.all(np.isfinite(T)) or np.any(T <= 0):
            raise ScenarioError(f"durations: must be positive and finite, got {T.tolist()}")
        return T

    def breaks(self, T):
        return self.vertices[0].time + np.concatenate([[0.0], np.cumsum(T)])

    def _solution(self, x, T, cost, method, multipliers=None) -> PolynomialSolution:
        """The `PolynomialSolution` of the scaled coefficients ``x`` for durations T."""
        return PolynomialSolution(self._to_segments(x, T), self.breaks(T), cost, method,
                                  multipliers=multipliers)

    # ------------------------------------------------------------ solvers
    def solve_closed_form(self, durations=None, method: str = "banded") -> PolynomialSolution:
        """The closed-form optimum of (7.3.5-11): the equality-constrained QP
        solved by linear algebra, no iterations.

        Parameters
        ----------
        durations : (M,) array, optional
            Segment durations; default: from the vertex times.  (The breaks are
            then re-based at the first vertex's time.)
        method : {"banded", "reduced", "qr"}
            ``"banded"`` (default): the KKT system of the program,
            ``[2H A^T; A 0] [x; nu] = [0; b]``, ordered segment by segment (the
            rows of vertex i between the coefficients of segments i - 1 and i)
            so that it is banded with a half-bandwidth independent of the
            number of segments (11 for k = 4), equilibrated per segment and
            solved by LAPACK's banded LU (``dgbsv``): O(M) work.
            ``"reduced"``: the free/fixed end-derivative form of Richter et
            al. (needs degree = 2 continuity + 1): the unknowns are the free
            derivatives of the vertices, ``d_P = -R_PP^-1 R_PF d_F`` by one
            banded Cholesky (``dpbsv``); about twice as fast as ``"banded"``
            at 50 waypoints and as accurate for k <= 4 (<= 1e-9), but not
            when k >= 5 and neighbouring durations differ much (durations
            varied by e^+-2: errors up to 1e-6 at k = 5 and 1e-2 at k = 6,
            undetected): use it for k <= 4 or even durations only.
            ``"qr"``: the thesis' QR-nullspace form (7.3.12-15), dense, O(M^3);
            it loses accuracy with many segments at k = 5 (1e-5) and with
            uneven durations (it then reports well-posed problems as
            rank-deficient).
            ``"banded"`` and ``"reduced"`` fall back to ``"qr"`` when their
            pivots flag a (nearly) singular system; ``"qr"`` then raises its
            error (or returns its solution).  Accuracies measured against an
            extended-precision solve in tests/test_polynomials_fast.py.
        """
        T = self._check_durations(durations)
        if method == "banded":
            sol = banded_kkt_solve(self, T)
            if sol is not None:
                return sol
        elif method == "reduced":
            if self.degree != 2 * self.continuity + 1:
                raise ScenarioError(f"method: 'reduced' needs degree = 2 continuity + 1 "
                                    f"({2 * self.continuity + 1}), got degree {self.degree}")
            sol = reduced_solve(self, T)
            if sol is not None:
                return sol
        elif method != "qr":
            raise ScenarioError(f"method: must be 'banded', 'reduced' or 'qr', got {method!r}")
        return qr_nullspace_solve(self, T)

    def derivative_rows(self, durations, segment: int, order: int, t) -> np.ndarray:
        """Rows r (len(t), degree + 1) with ``p_segment^(order)(t) = r @ a``,
        where ``a`` are the *scaled* coefficients of one dimension of that
        segment (``a_m = c_m T^m``, the decision variables of `solve_qp`) and
        t is local time in [0, T]."""
        T = float(self._check_durations(durations)[segment])
        s = np.atleast_1d(np.asarray(t, dtype=float)) / T
        m = np.arange(self.degree + 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            powers = np.where(m >= order, s[:, None] ** np.maximum(m - order, 0), 0.0)
        return powers * self._fall[order] / T ** order

    def solve_qp(self, durations=None, solver: str = "clarabel",
                 tolerance: float | None = None, augment=None) -> PolynomialSolution:
        """The same program as a QP through `MathematicalProgram` (7.3.5-11).

        Parameters
        ----------
        solver : {"clarabel", "osqp"}
        tolerance : float, optional
            Solver feasibility/optimality tolerance (default 1e-10 for Clarabel;
            1e-6 for OSQP, a first-order method that rarely reaches tighter
            tolerances here; its solution polishing then gives costs within
            about 1e-7 of the closed form).
        augment : callable, optional
            ``augment(prog, X, T)``, called before solving with the program,
            the (D, M * (degree + 1)) array of scaled-coefficient variables
            (segment i of dimension d is ``X[d, i*(degree+1):(i+1)*(degree+1)]``,
            see `derivative_rows`) and the durations, to add constraints (the
            velocity constraints of 7.4).
        """
        from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions
        T = self._check_durations(durations)
        A, b, _ = self._constraints(T)
        H = self._cost_matrix(T)
        n, D = A.shape[1], self.dimension
        prog = MathematicalProgram()
        X = prog.NewContinuousVariables(n * D, "c")
        # The cost block by block (segment, output; only the coefficients of
        # degree >= k enter it) and the constraints as a sparse matrix: the
        # program is then built in O(M), not from dense (D n)^2 arrays.
        N1, k = self.degree + 1, self.k
        Hk = np.asfortranarray(2.0 * self._H_unit[k:, k:])
        zeros = np.zeros(N1 - k)
        for d in range(D):
            for i, Ti in enumerate(T):
                at = d * n + i * N1
                prog.AddQuadraticCost(Hk * Ti ** (1 - 2 * k), zeros, X[at + k:at + N1],
                                      is_convex=True)
        import scipy.sparse
        prog.AddLinearEqualityConstraint(scipy.sparse.kron(scipy.sparse.eye(D),
                                                           scipy.sparse.csr_matrix(A)).tocsc(),
                                         b.T.reshape(-1), X)
        if augment is not None:
            augment(prog, X.reshape(D, n), T)
        options = SolverOptions()
        if solver == "clarabel":
            tolerance = 1e-10 if tolerance is None else tolerance
            s = ClarabelSolver()
            for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
                options.SetOption(s.id(), name, tolerance)
        elif solver == "osqp":
            tolerance = 1e-6 if tolerance is None else tolerance
            s = OsqpSolver()
            options.SetOption(s.id(), "eps_abs", tolerance)
            options.SetOption(s.id(), "eps_rel", tolerance)
            options.SetOption(s.id(), "max_iter", 200000)
            options.SetOption(s.id(), "polishing", 1)
        else:
            raise ScenarioError(f"solver: must be 'clarabel' or 'osqp', got {solver!r}")
        result = s.Solve(prog, None, options)
        if not result.is_success():
            raise ScenarioError(f"solver: {solver} failed ({result.get_solution_result()})")
        x = result.GetSolution(X).reshape(D, n).T
        cost = np.einsum("id,ij,jd->d", x, H, x)
        return self._solution(x, T, cost, "qp:" + solver)

    # ------------------------------------------------------------ cost gradient
    def cost_gradient(self, solution: PolynomialSolution) -> np.ndarray:
        """dJ/dT_i of the optimal cost (summed over dimensions) at a closed-form
        solution, by the envelope theorem::

            dJ*/dT_i = sum_d [ (p_i^(k)(T_i))^2 + sum_r nu_r p_i^(j_r + 1)(T_i) ]

        over the constraints r that evaluate segment i at its end (order j_r),
        with the Lagrange multipliers nu of the closed form.
        """
        if solution.multipliers is None:
            raise ScenarioError("solution: needs the closed-form multipliers")
        segs = solution.segments
        g = np.array([np.sum(s.evaluate(s.duration, self.k) ** 2) for s in segs])
        for r, (kind, i, j, _) in enumerate(self._rows):
            if kind in ("end", "cont"):
                s = segs[i]
                g[i] += float(solution.multipliers[r] @ s.evaluate(s.duration, j + 1))
        return g


def solve_closed_form(vertices, derivative_to_optimize=Derivative.SNAP, degree=None,
                      continuity=None):
    """Optimal piecewise polynomial by the closed form (7.3.12-15), as a Drake
    `PiecewisePolynomial` (one row per dimension)."""
    return PolynomialOptimization(vertices, derivative_to_optimize, degree,
                                  continuity).solve_closed_form().trajectory()


def solve_qp(vertices, derivative_to_optimize=Derivative.SNAP, degree=None, continuity=None,
             solver="clarabel"):
    """Optimal piecewise polynomial by a `MathematicalProgram` QP, as a Drake
    `PiecewisePolynomial` (one row per dimension)."""
    return PolynomialOptimization(vertices, derivative_to_optimize, degree,
                                  continuity).solve_qp(solver=solver).trajectory()
