"""Velocity-constrained optimally smooth trajectories (thesis 7.4.1-21).

Each segment between two waypoints is split into three *subsegments*
(7.4.1-3) joined by free vertices (`Vertex.free`: continuity only, no fixed
position), so that a velocity-limited segment can accelerate, cruise and
decelerate.  All subsegments keep the degree of the unconstrained problem
(the thesis chooses equal degrees, so closely spaced waypoints that never
reach the limit stay as smooth as before).

Constraints are linear bounds on a derivative (`LinearBound`)::

    g(t) = sum_d w_d p_d^(j)(t) <= L        for all t of every subsegment

* per flat output (`axis_bounds`): w = +-e_d, L = v_max,d, i.e.
  ``|dS_d/dt| <= v_max,d``;
* the circular limit ``dx^2 + dy^2 <= v^2`` through an M-gon of such bounds
  (`polygon_bounds`, Fig 7.10, M = 4, 8, 16).  Two polygons are offered:

  - ``"inscribed"`` (default): vertices on the circle at angles 2 pi k / M,
    facets ``n_k . (dx, dy) <= v cos(pi / M)`` with ``n_k`` at
    ``pi (2k + 1) / M``.  Conservative: the circle holds exactly, and the
    polygons are nested (4 inside 8 inside 16), so M = 4 is the strictest.
  - ``"circumscribed"``: facets tangent to the circle at 2 pi k / M,
    ``n_k . (dx, dy) <= v``.  Allows a speed up to ``v / cos(pi / M)`` (the
    "potential constraint violation" the thesis mentions); M = 4 is then the
    per-axis limit ``|dx|, |dy| <= v``.

Two exact ways to impose a bound on the whole interval:

* `VelocityConstrainedProblem.solve_recursive` (the recursively constrained
  QP, 7.4.4-7): solve, find the maximum of every ``g`` on every subsegment
  exactly (at the real roots of ``g'`` in the interval and at its ends, as
  mav_trajectory_generation checks feasibility), add a point constraint
  ``g(t*) <= L`` at each violated maximum, and repeat until no maximum exceeds
  ``L + tolerance``; by default each QP in the free vertex derivatives by DAQP
  (`cmd_drake.planning.reduced_qp`), else through `MathematicalProgram`;
* `VelocityConstrainedProblem.solve_sos` (7.4.8-21, in `cmd_drake.planning.sos`):
  ``L - g >= 0`` on an interval by a sum-of-squares certificate: on every
  interval in one SDP (``certify="all"``, the thesis' program), or only on
  those where the exact maximum exceeds the limit, added until none does
  (``certify="needed"``, the default; the same optimum).

Both return a `ConstrainedSolution` whose ``trajectory()`` is a Drake
`PiecewisePolynomial`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import List, Sequence

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.planning.polynomials import (
    Derivative,
    PolynomialOptimization,
    PolynomialSolution,
    Segment,
    Vertex,
)

__all__ = ["LinearBound", "axis_bounds", "polygon_bounds", "velocity_bounds", "subdivide",
           "VelocityConstrainedProblem", "ConstrainedSolution", "polynomial_maximum",
           "solve_recursive", "solve_sos"]


def _positive(value, name):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name}: must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ScenarioError(f"{name}: must be positive and finite, got {value!r}")
    return v


@dataclass(frozen=True)
class LinearBound:
    """``sum_d weights[d] * p_d^(order)(t) <= limit`` on every subsegment.

    Attributes
    ----------
    order : int, derivative order (1: velocity)
    weights : (D,) array
    limit : float
    label : str
    """

    order: int
    weights: np.ndarray
    limit: float
    label: str = ""

    def coefficients(self, segment: Segment) -> np.ndarray:
        """Ascending coefficients of g(t) on one segment (local time)."""
        c = segment.coefficients
        for _ in range(self.order):
            c = c[:, 1:] * np.arange(1, c.shape[1])
        return np.asarray(self.weights, dtype=float) @ c


def axis_bounds(dimension: int, limits, order: int = Derivative.VELOCITY,
                name: str = "v_max") -> List[LinearBound]:
    """``|p_d^(order)| <= limits[d]`` for each flat output d with a finite limit.

    Parameters
    ----------
    dimension : int, D
    limits : float or (D,) sequence; None or inf entries leave that output free.
    """
    lim = list(np.atleast_1d(np.asarray(limits, dtype=object)).ravel())
    if len(lim) == 1:
        lim = lim * dimension
    if len(lim) != dimension:
        raise ScenarioError(f"{name}: need 1 or {dimension} values, got {len(lim)}")
    out = []
    for d, L in enumerate(lim):
        try:
            free = L is None or float(L) == math.inf
        except (TypeError, ValueError):
            free = False
        if free:
            continue
        L = _positive(L, f"{name}[{d}]")
        for sign in (1.0, -1.0):
            w = np.zeros(dimension)
            w[d] = sign
            out.append(LinearBound(int(order), w, L, f"{'+' if sign > 0 else '-'}d{order}S{d + 1}"))
    return out


def polygon_bounds(dimension: int, radius: float, sides: int, dims=(0, 1),
                   polygon: str = "inscribed",
                   order: int = Derivative.VELOCITY) -> List[LinearBound]:
    """The circular limit ``|(p_a^(order), p_b^(order))| <= radius`` through an
    M-gon of linear bounds (Fig 7.10); see the module notes for the two
    polygons."""
    radius = _positive(radius, "v_max")
    if isinstance(sides, bool) or int(sides) != sides or sides < 3:
        raise ScenarioError(f"polygon sides: must be an integer >= 3, got {sides!r}")
    sides = int(sides)
    a, b = dims
    if not (0 <= a < dimension and 0 <= b < dimension and a != b):
        raise ScenarioError(f"circular dims: must be two different outputs < {dimension}, "
                            f"got {dims}")
    if polygon == "inscribed":
        angles = np.pi * (2 * np.arange(sides) + 1) / sides
        L = radius * math.cos(math.pi / sides)
    elif polygon == "circumscribed":
        angles = 2 * np.pi * np.arange(sides) / sides
        L = radius
    else:
        raise ScenarioError(f"polygon: must be 'inscribed' or 'circumscribed', got {polygon!r}")
    out = []
    for k, th in enumerate(angles):
        w = np.zeros(dimension)
        w[a], w[b] = math.cos(th), math.sin(th)
        w[np.abs(w) < 1e-15] = 0.0
        out.append(LinearBound(int(order), w, L, f"{polygon}{sides}[{k}]"))
    return out


def velocity_bounds(dimension: int, v_max, circular=None, sides: int | None = None,
                    polygon: str = "inscribed") -> List[LinearBound]:
    """The velocity limits of 7.4.2.

    Parameters
    ----------
    dimension : int
    v_max : float or (D,) sequence
        Per-output speed limits ``|dS_d/dt| <= v_max[d]`` (None/inf: free).
    circular : (a, b), optional
        Replace the limits of outputs a and b by the circular limit
        ``dS_a^2 + dS_b^2 <= v_max[a]^2`` through an M-gon of ``sides``.
    """
    lim = list(np.atleast_1d(np.asarray(v_max, dtype=object)).ravel())
    if len(lim) == 1:
        lim = lim * dimension
    if len(lim) != dimension:
        raise ScenarioError(f"v_max: need 1 or {dimension} values, got {len(lim)}")
    lim = [np.inf if x is None else x for x in lim]
    if circular is None:
        return axis_bounds(dimension, lim)
    if sides is None:
        raise ScenarioError("sides: the circular limit needs the polygon's number of sides M")
    a, b = circular
    radius = lim[a]
    rest = [np.inf if d in (a, b) else lim[d] for d in range(dimension)]
    return axis_bounds(dimension, rest) + polygon_bounds(dimension, radius, sides, (a, b), polygon)


def subdivide(vertices: Sequence[Vertex], subsegment_durations=None, parts: int = 3):
    """Split every segment into ``parts`` subsegments (7.4.1-3).

    Parameters
    ----------
    vertices : sequence of Vertex (strictly increasing times)
    subsegment_durations : (M, P) array, optional
        Durations of the P subsegments of each segment; default: ``parts``
        equal parts of the segment.  A row is rescaled to its segment's duration; a zero
        entry drops that subsegment (it is merged with its neighbours).

    Returns
    -------
    list of Vertex : the original vertices with `Vertex.free` between them.
    """
    vertices = list(vertices)
    if len(vertices) < 2:
        raise ScenarioError(f"vertices: need at least 2 waypoints, got {len(vertices)}")
    times = np.array([v.time for v in vertices])
    if np.any(np.diff(times) <= 0):
        i = int(np.argmax(np.diff(times) <= 0)) + 1
        raise ScenarioError(f"vertices[{i}].time: must be greater than vertices[{i - 1}].time "
                            f"({times[i - 1]:g}), got {times[i]:g}")
    M = len(vertices) - 1
    if subsegment_durations is None:
        frac = np.full((M, parts), 1.0 / parts)
    else:
        tau = np.asarray(subsegment_durations, dtype=float)
        if tau.ndim != 2 or tau.shape[0] != M:
            raise ScenarioError(f"subsegment_durations: need shape ({M}, parts), got {tau.shape}")
        if not np.all(np.isfinite(tau)) or np.any(tau < 0) or np.any(tau.sum(axis=1) <= 0):
            raise ScenarioError(f"subsegment_durations: must be non-negative and finite with "
                                f"a positive sum per segment, got {tau.tolist()}")
        frac = tau / tau.sum(axis=1, keepdims=True)
    out = [vertices[0]]
    D = vertices[0].dimension
    for i in range(M):
        T = times[i + 1] - times[i]
        cum = np.cumsum(frac[i][frac[i] > 0])[:-1]
        out += [Vertex.free(times[i] + T * f, D) for f in cum]
        out.append(vertices[i + 1])
    return out


def polynomial_maximum(coefficients, T: float):
    """Exact maximum of a polynomial on [0, T]: at the real roots of its
    derivative inside the interval or at an end.

    Parameters
    ----------
    coefficients : ascending coefficients in local time t
    T : interval length

    Returns
    -------
    (t_max, value)
    """
    c = np.asarray(coefficients, dtype=float) * T ** np.arange(len(coefficients))  # in s = t/T
    nz = np.nonzero(np.abs(c) > 1e-300)[0]
    cand = [0.0, 1.0]
    if len(nz) and nz[-1] >= 2:
        c = c[:nz[-1] + 1]
        dc = c[1:] * np.arange(1, len(c))
        r = np.polynomial.polynomial.polyroots(dc)
        scale = max(1.0, np.max(np.abs(r))) if len(r) else 1.0
        real = r[np.abs(r.imag) <= 1e-7 * scale].real
        cand += [float(x) for x in real if -1e-12 <= x <= 1 + 1e-12]
    s = np.clip(np.array(cand), 0.0, 1.0)
    vals = np.polynomial.polynomial.polyval(s, c)
    k = int(np.argmax(vals))
    return float(s[k] * T), float(vals[k])


@dataclass
class ConstrainedSolution:
    """Result of a velocity-constrained solve.

    Attributes
    ----------
    solution : PolynomialSolution over the subsegments
    method : str, "recursive:<solver>" or "sos:<solver>"
    iterations : int, QP solves (recursive) or 1 (SOS)
    n_constraints : int, point constraints added (recursive) or SOS certificates
    max_violation : float, max over bounds and subsegments of (max g - L), exact
    """

    solution: PolynomialSolution
    method: str
    iterations: int
    n_constraints: int
    max_violation: float
    constraint_points: list = field(default_factory=list, repr=False)

    @property
    def cost(self) -> float:
        return self.solution.total_cost

    def trajectory(self):
        """The result as a Drake `PiecewisePolynomial` (D rows; its breaks are
        the subsegment boundaries)."""
        return self.solution.trajectory()


class VelocityConstrainedProblem:
    """Optimally smooth polynomials through waypoints under derivative bounds
    (7.4).

    Parameters
    ----------
    vertices : sequence of Vertex
        The waypoints (as for `PolynomialOptimization`).
    bounds : sequence of LinearBound
        E.g. from `velocity_bounds`.
    subsegment_durations : (M, 3) array, optional
        Default: each segment in three equal parts.
    derivative_to_optimize, degree, continuity :
        As for `PolynomialOptimization` (degree 2k + 1 in every subsegment).
    """

    def __init__(self, vertices: Sequence[Vertex], bounds: Sequence[LinearBound],
                 subsegment_durations=None, derivative_to_optimize: int = Derivative.SNAP,
                 degree: int | None = None, continuity: int | None = None):
        self.vertices = list(vertices)
        self.problem = PolynomialOptimization(subdivide(self.vertices, subsegment_durations),
                                              derivative_to_optimize, degree, continuity)
        D = self.problem.dimension
        self.bounds = list(bounds)
        for i, b in enumerate(self.bounds):
            if not isinstance(b, LinearBound):
                raise ScenarioError(f"bounds[{i}]: must be a LinearBound, got {type(b).__name__}")
            if np.shape(b.weights) != (D,):
                raise ScenarioError(f"bounds[{i}].weights: need {D} values, "
                                    f"got {np.shape(b.weights)}")
            if not 1 <= b.order <= self.problem.degree:
                raise ScenarioError(f"bounds[{i}].order: must be in [1, {self.problem.degree}], "
                                    f"got {b.order}")
        self.durations = self.problem.durations

    # ----------------------------------------------------------- checking
    def unconstrained(self) -> PolynomialSolution:
        """The optimum without the bounds (closed form, same subsegments)."""
        return self.problem.solve_closed_form()

    def maxima(self, solution: PolynomialSolution):
        """Exact maximum of every bound on every subsegment.

        Returns
        -------
        list of (segment, bound index, t_max, g_max - limit)
        """
        if not self.bounds:
            return []
        T = np.array([seg.duration for seg in solution.segments])
        C = np.stack([seg.coefficients for seg in solution.segments])   # (M, D, N1)
        X = (C * T[:, None, None] ** np.arange(C.shape[2])).transpose(0, 2, 1)
        t_max, excess = self._coefficient_maxima(X, T)
        return [(i, j, float(t_max[i, j]), float(excess[i, j]))
                for i in range(len(T)) for j in range(len(self.bounds))]

    def max_violation(self, solution: PolynomialSolution) -> float:
        """max over subsegments and bounds of (max g - L); <= 0 when feasible."""
        return max(m[3] for m in self.maxima(solution))

    def _rows(self, points, T):
        """G (r, D n) on the flattened scaled coefficients and h (r,)."""
        N1 = self.problem.degree + 1
        n, D = self.problem.n_segments * N1, self.problem.dimension
        G = np.zeros((len(points), D * n))
        h = np.zeros(len(points))
        for r, (i, j, t) in enumerate(points):
            b = self.bounds[j]
            row = self.problem.derivative_rows(T, i, b.order, t)[0]
            for d in np.nonzero(b.weights)[0]:
                G[r, d * n + i * N1:d * n + (i + 1) * N1] = b.weights[d] * row
            h[r] = b.limit
        return G, h

    def _coefficient_maxima(self, X, T, known_below=None):
        """Exact maxima of every bound on every subsegment of the scaled
        coefficients X (M, N1, D): ``(t_max, g_max - limit)`` as two (M, nb)
        arrays.  With ``known_below`` (relative to each limit), a maximum
        whose Bernstein bound shows it at most ``limit (1 + known_below)`` is
        replaced by that bound (`interval_maxima`)."""
        from cmd_drake.planning.reduced_qp import interval_maxima
        M, N1, _ = X.shape
        fall = self.problem._fall
        t_max = np.zeros((M, len(self.bounds)))
        excess = np.zeros_like(t_max)
        orders = sorted({b.order for b in self.bounds})
        for o in orders:
            js = [j for j, b in enumerate(self.bounds) if b.order == o]
            Wb = np.array([self.bounds[j].weights for j in js], dtype=float)   # (nb, D)
            # g(s) = T^-o sum_m fall[o, m] (w . a_m) s^(m - o), s = t / T in [0, 1]
            G = np.einsum("imd,bd->ibm", X[:, o:, :], Wb) * fall[o, o:] \
                * (T ** -float(o))[:, None, None]
            lim = np.array([self.bounds[j].limit for j in js])
            below = None if known_below is None else \
                np.tile(lim * (1.0 + known_below), M)
            s, g = interval_maxima(G.reshape(-1, N1 - o), below)
            t_max[:, js] = s.reshape(M, len(js)) * T[:, None]
            excess[:, js] = g.reshape(M, len(js)) - lim
        return t_max, excess

    # ----------------------------------------------------------- solvers
    def solve_recursive(self, solver: str = "daqp", tolerance: float | None = None,
                        max_iterations: int = 100,
                        qp_tolerance: float | None = None) -> ConstrainedSolution:
        """The recursively constrained QP (7.4.4-7).

        Starting from the unconstrained optimum, add at every subsegment and
        bound whose exact maximum exceeds ``L + tolerance * L`` a point
        constraint ``g(t*) <= L`` at that maximum, re-solve the QP with all
        constraints so far, and repeat until no bound is violated (the active
        set is invariant).

        Parameters
        ----------
        solver : {"daqp", "clarabel", "osqp"}
            ``"daqp"`` (default): the QP in the free vertex derivatives
            (`cmd_drake.planning.reduced_qp`, built once per problem; degree =
            2 continuity + 1, else it falls back to Clarabel), solved exactly
            by DAQP's dual active set, warm-started from the previous
            recursion.  ``"clarabel"``, ``"osqp"``: the full program through
            `MathematicalProgram` (`PolynomialOptimization.solve_qp`), built
            anew every recursion.
        tolerance : float, optional
            Accepted violation, relative to each bound's limit (default 1e-7
            with DAQP and Clarabel, 1e-5 with OSQP, whose own tolerance is 1e-6).
        max_iterations : int
            QP solves before giving up (ScenarioError).
        qp_tolerance : float, optional
            The QP solver's tolerance (DAQP: primal feasibility, default
            1e-12; Clarabel: default 1e-9, whose 1e-10 of the unconstrained
            QP sometimes stalls with many inequality rows; a failed solve is
            retried once at 10x the tolerance; OSQP: its default of
            `PolynomialOptimization.solve_qp`).
        """
        if solver == "daqp":
            from cmd_drake.planning.reduced_qp import ReducedProblem
            try:
                reduced = ReducedProblem(self.problem)
            except ValueError:
                solver = "clarabel"
            else:
                return self._solve_reduced(reduced, 1e-7 if tolerance is None else tolerance,
                                           max_iterations,
                                           1e-12 if qp_tolerance is None else qp_tolerance)
        if solver not in ("clarabel", "osqp"):
            raise ScenarioError(f"solver: must be 'daqp', 'clarabel' or 'osqp', got {solver!r}")
        if tolerance is None:
            tolerance = 1e-5 if solver == "osqp" else 1e-7
        if qp_tolerance is None and solver == "clarabel":
            qp_tolerance = 1e-9
        T = self.durations
        sol = self.unconstrained()
        points: list = []
        for it in range(max_iterations + 1):
            new = [(i, j, t) for i, j, t, v in self.maxima(sol)
                   if v > tolerance * self.bounds[j].limit]
            if not new:
                return ConstrainedSolution(sol, f"recursive:{solver}", it, len(points),
                                           self.max_violation(sol), points)
            if it == max_iterations:
                break
            points += new
            G, h = self._rows(points, T)

            def augment(prog, X, T, G=G, h=h):
                prog.AddLinearConstraint(G, np.full(len(h), -np.inf), h, X.reshape(-1))

            try:
                try:
                    sol = self.problem.solve_qp(T, solver=solver, tolerance=qp_tolerance,
                                                augment=augment)
                except ScenarioError:
                    if qp_tolerance is None:
                        raise
                    sol = self.problem.solve_qp(T, solver=solver, tolerance=10 * qp_tolerance,
                                                augment=augment)
            except ScenarioError as e:
                raise ScenarioError(f"velocity limits: the constrained QP is infeasible or failed "
                                    f"after {len(points)} point constraints ({e})") from None
        raise ScenarioError(f"velocity limits: still violated after {max_iterations} recursive "
                            f"QP iterations (max violation {self.max_violation(sol):.3g})")

    def _solve_reduced(self, reduced, tolerance, max_iterations, qp_tolerance):
        """`solve_recursive` on the `ReducedProblem` ``reduced`` with DAQP."""
        T = reduced.T
        limits = np.array([b.limit for b in self.bounds])
        Y = reduced.unconstrained()
        X = reduced.coefficients(Y)
        points: list = []
        G = np.zeros((0, reduced.D * reduced.n_free))
        h = np.zeros(0)
        lam = None
        for it in range(max_iterations + 1):
            t_max, excess = self._coefficient_maxima(X, T, known_below=tolerance)
            hit = np.argwhere(excess > tolerance * limits[None, :])
            if not len(hit):
                _, excess = self._coefficient_maxima(X, T)       # exact, for max_violation
                sol = self.problem._solution(X.reshape(-1, reduced.D), T, reduced.cost(X),
                                             "qp:daqp")
                return ConstrainedSolution(sol, "recursive:daqp", it, len(points),
                                           float(excess.max()) if excess.size else -np.inf,
                                           points)
            if it == max_iterations:
                break
            new = [(int(i), int(j), float(t_max[i, j])) for i, j in hit]
            points += new
            Gn, hn = reduced.point_rows(new, self.bounds)
            G, h = np.vstack([G, Gn]), np.concatenate([h, hn])
            try:
                Y, lam = reduced.solve(G, h, lam, qp_tolerance)
            except ScenarioError as e:
                raise ScenarioError(f"velocity limits: the constrained QP is infeasible or failed "
                                    f"after {len(points)} point constraints ({e})") from None
            X = reduced.coefficients(Y)
        raise ScenarioError(f"velocity limits: still violated after {max_iterations} recursive "
                            f"QP iterations (max violation {float(excess.max()):.3g})")

    def solve_sos(self, solver: str = "clarabel", tolerance: float = 1e-9,
                  certify: str = "needed") -> ConstrainedSolution:
        """The SOS-constrained SDP (7.4.8-21): ``certify="all"`` the thesis'
        single program, ``"needed"`` (default) certificates only where an
        exact check finds a bound exceeded; see
        `cmd_drake.planning.sos.solve_sos_problem`."""
        from cmd_drake.planning.sos import solve_sos_problem
        return solve_sos_problem(self, solver=solver, tolerance=tolerance, certify=certify)


def _velocity_problem(vertices, v_max, circular, sides, polygon, subsegment_durations):
    """The `VelocityConstrainedProblem` of `solve_recursive` and `solve_sos`."""
    D = list(vertices)[0].dimension
    return VelocityConstrainedProblem(vertices, velocity_bounds(D, v_max, circular, sides, polygon),
                                      subsegment_durations)


def solve_recursive(vertices, v_max, circular=None, sides=None, polygon="inscribed",
                    subsegment_durations=None, **kwargs):
    """Velocity-constrained trajectory by the recursive QP, as a Drake
    `PiecewisePolynomial` (see `velocity_bounds` for the arguments)."""
    prob = _velocity_problem(vertices, v_max, circular, sides, polygon, subsegment_durations)
    return prob.solve_recursive(**kwargs).trajectory()


def solve_sos(vertices, v_max, circular=None, sides=None, polygon="inscribed",
              subsegment_durations=None, **kwargs):
    """Velocity-constrained trajectory by the SOS SDP, as a Drake
    `PiecewisePolynomial` (see `velocity_bounds` for the arguments)."""
    prob = _velocity_problem(vertices, v_max, circular, sides, polygon, subsegment_durations)
    return prob.solve_sos(**kwargs).trajectory()
