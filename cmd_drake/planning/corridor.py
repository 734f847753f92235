"""Flat outputs kept inside convex regions by construction (a safe-corridor QP).

The plan is a piecewise polynomial of degree ``d`` (9: minimum snap, thesis
7.3 with k = 4), one piece per segment of a path through convex regions (the
GCS path of `cmd_drake.planning.gcs`), each piece written as a Bezier curve:

    S_k(t) = sum_i P_{k,i} B_i^d(t / T_k),     t in [0, T_k],

with control points ``P_{k,i}`` in (x, y, phi).  A Bezier curve lies in the
convex hull of its control points, so requiring every ``P_{k,i}`` to satisfy
the region's ``A q <= b`` keeps the whole piece, every instant of it, in its
region: containment by construction, nothing sampled or refined afterwards.

The quadratic program over the control points:

- cost: the integral of the squared ``k``-th derivative of each output (7.3.2),
  ``sum_k T_k^(1-2k) sum_ij Q_{k,i} . Q_{k,j} G_ij`` with ``Q`` the
  ``k``-th differences of the control points and ``G_ij = int B_i^n B_j^n``
  (``n = d - k``), the Gram matrix of the Bernstein basis;
- the first piece starts at the start pose, the last ends at the goal, both
  at rest (derivatives 1 to ``c`` zero); the junctions between pieces are
  free, each in both regions it joins, with derivatives 1 to ``c``
  continuous (C^4 by default: what the flat map 7.1 needs of x, y and phi);
- every control point of piece ``k`` in region ``k``;
- optionally (``accel_max``), every control point of each piece's second
  derivative, ``D_2 P_k / T_k^2``, within ``+-accel_max`` per output: the
  whole curve's acceleration is then bounded (the hull property again), and
  with it the lean of the flat map, which follows the acceleration.

Without ``accel_max`` it is always feasible when consecutive regions
intersect at the path's vertices: stopping at each vertex, with a straight
piece between, satisfies every constraint (with it, only when the durations
leave time enough for that).  The durations ``T_k`` are given (the minimum-time timing
of 7.4 on the path's vertices, `cmd_drake.planning.gcs.plan_through_regions`).
"""

from __future__ import annotations

import math

import numpy as np

from cmd_drake.errors import ScenarioError

#: How far (in (x, y, phi), m and rad) inside every face of its region each
#: control point is kept.
MARGIN = 1e-6

#: Clarabel's options for its second try where the first stopped on a numerical
#: error (its default static regularisation is 1e-8).
CLARABEL_RETRY = {"static_regularization_constant": 1e-7}

__all__ = ["CLARABEL_RETRY", "MARGIN", "bernstein_gram", "bernstein_to_monomial", "corridor_flat_outputs",
           "end_derivative_rows"]


def bernstein_gram(n: int) -> np.ndarray:
    """``G_ij = int_0^1 B_i^n(s) B_j^n(s) ds`` for the degree-``n`` Bernstein basis."""
    i = np.arange(n + 1)
    Ci = np.array([math.comb(n, k) for k in i], dtype=float)
    C2 = np.array([[math.comb(2 * n, a + b) for b in i] for a in i], dtype=float)
    return np.outer(Ci, Ci) / (C2 * (2 * n + 1))


def bernstein_to_monomial(d: int) -> np.ndarray:
    """``M`` with ``coefficients = P @ M``: the power-basis coefficients (ascending
    powers of ``s``) of the Bezier curve of degree ``d`` with control points ``P``
    (columns)."""
    M = np.zeros((d + 1, d + 1))
    for i in range(d + 1):
        for m in range(i, d + 1):
            M[i, m] = math.comb(d, i) * math.comb(d - i, m - i) * (-1) ** (m - i)
    return M


def end_derivative_rows(d: int, m: int) -> tuple:
    """Weights ``(w0, w1)`` over the ``d + 1`` control points of the ``m``-th
    derivative in ``s`` at ``s = 0`` and at ``s = 1`` (divide by ``T^m`` for time)."""
    scale = math.factorial(d) / math.factorial(d - m)
    w0, w1 = np.zeros(d + 1), np.zeros(d + 1)
    for i in range(m + 1):
        c = scale * math.comb(m, i) * (-1) ** (m - i)
        w0[i] += c
        w1[d - m + i] += c
    return w0, w1


def _difference_matrix(d: int, k: int) -> np.ndarray:
    """``D`` ((d-k+1) x (d+1)): the control points of the ``k``-th derivative in
    ``s`` of a degree-``d`` Bezier curve, ``Q = D P`` (per coordinate)."""
    D = np.eye(d + 1)
    for j in range(k):
        n = d - j
        D = n * (D[1:] - D[:-1])
    return D


def corridor_flat_outputs(regions, start, goal, durations, degree: int = 9,
                          derivative_to_optimize: int = 4, continuity: int = 4,
                          start_time: float = 0.0, through=None, accel_max=None):
    """The smoothest piecewise Bezier curve in (x, y, phi) whose piece ``k``
    lies in ``regions[k]`` (module docstring).

    Parameters
    ----------
    regions : sequence of HPolyhedron (3-D)
        One per piece; consecutive ones must intersect where the path passes.
    start, goal : (3,) poses
        Where the curve starts and ends, at rest.
    durations : (K,) array
        The pieces' durations (s), K = len(regions).
    degree, derivative_to_optimize, continuity : int
        ``d``, ``k`` and ``c`` of the module docstring (``c < d / 2``).
    start_time : float
    through : dict, optional
        ``{piece j: pose}``: the curve passes through ``pose`` at the end of
        piece ``j`` (e.g. the path's vertices); other junctions are free.
    accel_max : (3,) array, optional
        Bounds on the second derivative of x, y and phi (m/s^2, rad/s^2),
        kept on its control points (module docstring).

    Returns
    -------
    (PiecewisePolynomial, info)
        The three flat outputs as a 3-row `PiecewisePolynomial` (a piece per
        region) and ``info`` with ``control_points`` (K, 3, d+1), ``breaks``,
        ``cost`` and ``solver``.

    Raises
    ------
    ScenarioError
        Bad arguments, or no curve satisfies the constraints (regions that do
        not meet where the path passes, the start or the goal outside its region).
    """
    from pydrake.solvers import ClarabelSolver, MathematicalProgram, ScsSolver

    from cmd_drake.planning.polynomials import PolynomialSolution, Segment
    K = len(regions)
    T = np.asarray(durations, dtype=float).reshape(-1)
    d, k, c = int(degree), int(derivative_to_optimize), int(continuity)
    if K == 0 or T.shape != (K,) or not np.all(np.isfinite(T) & (T > 0)):
        raise ScenarioError(f"durations: need {K} positive durations, one per region, "
                            f"got {T.tolist()}")
    if not (1 <= k < d and 1 <= c and 2 * c < d + 1):
        raise ScenarioError(f"degree {d}, derivative {k}, continuity {c}: need "
                            f"1 <= k < d and 2 c <= d")
    start, goal = (np.asarray(q, dtype=float).reshape(3) for q in (start, goal))
    prog = MathematicalProgram()
    P = [prog.NewContinuousVariables(3, d + 1, f"P{j}") for j in range(K)]
    # Cost: per piece and coordinate Q^T G Q / T^(2k-1), Q = D p; normalised by
    # the first piece's weight so that short and long pieces stay well scaled.
    D = _difference_matrix(d, k)
    H1 = D.T @ bernstein_gram(d - k) @ D
    weights = T ** (1 - 2 * k)
    norm = float(np.max(weights)) * float(np.max(np.abs(H1)))
    for j in range(K):
        H = 2.0 * H1 * (weights[j] / norm)
        for r in range(3):
            prog.AddQuadraticCost(H, np.zeros(d + 1), P[j][r, :], is_convex=True)
    # Ends at rest, junctions continuous.
    prog.AddLinearEqualityConstraint(np.eye(3), start, P[0][:, 0])
    prog.AddLinearEqualityConstraint(np.eye(3), goal, P[-1][:, d])
    for j, pose in (through or {}).items():
        prog.AddLinearEqualityConstraint(np.eye(3), np.asarray(pose, dtype=float).reshape(3),
                                         P[int(j)][:, d])
    # (every row scaled to entries of order one: the interior-point solver
    # fails on rows of 1e6 next to rows of 1)
    for m in range(1, c + 1):
        w0, w1 = (w / np.max(np.abs(w)) for w in end_derivative_rows(d, m))
        for r in range(3):
            prog.AddLinearEqualityConstraint(w0[None], [0.0], P[0][r, :])
            prog.AddLinearEqualityConstraint(w1[None], [0.0], P[-1][r, :])
    for j in range(K - 1):
        prog.AddLinearEqualityConstraint(np.hstack([np.eye(3), -np.eye(3)]), np.zeros(3),
                                         np.concatenate([P[j][:, d], P[j + 1][:, 0]]))
        for m in range(1, c + 1):
            w0, w1 = end_derivative_rows(d, m)
            row = np.concatenate([w1 / T[j] ** m, -w0 / T[j + 1] ** m])
            row = (row / np.max(np.abs(row)))[None]
            for r in range(3):
                prog.AddLinearEqualityConstraint(row, [0.0],
                                                 np.concatenate([P[j][r, :], P[j + 1][r, :]]))
    # Containment: every control point of piece j in region j, `MARGIN` inside
    # each face (the interior-point solver's answer may sit 1e-9 beyond a bound).
    for j, region in enumerate(regions):
        A, b = np.asarray(region.A()), np.asarray(region.b())
        inner = b - MARGIN * np.linalg.norm(A, axis=1)
        fixed = ([start] if j == 0 else []) + ([goal] if j == K - 1 else []) \
            + [q for i, q in (through or {}).items() if int(i) in (j, j - 1)]
        for q in fixed:   # never tighter than where a fixed pose of the piece is
            inner = np.maximum(inner, A @ np.asarray(q, dtype=float).reshape(3))
        for i in range(d + 1):
            prog.AddLinearConstraint(A, np.full(len(b), -np.inf), inner, P[j][:, i])
    if accel_max is not None:
        amax = np.asarray(accel_max, dtype=float).reshape(3)
        D2 = _difference_matrix(d, 2)   # control points of d2S/ds2; d2S/dt2 = that / T^2
        scale = float(np.max(np.abs(D2)))
        D2 = D2 / scale
        for j in range(K):
            for r in range(3):
                bound = np.full(d - 1, amax[r] * T[j] ** 2 / scale)
                prog.AddLinearConstraint(D2, -bound, bound, P[j][r, :])
    # Clarabel first (interior point, fast); SCS (first order, slower) where
    # Clarabel stops on a numerical error or its iteration limit, not where it
    # proves the program infeasible: SCS then runs to its iteration limit (30 s
    # on a 49-piece program of a 5 m x 4 m map) and returns an "inaccurate"
    # answer that breaks the constraints (there: the acceleration bound, by 2x).
    # Between them Clarabel again with a larger static regularisation
    # (`CLARABEL_RETRY`): the pieces' cost weights T_k^(1-2k) span many decades on
    # long region chains, and the numerical errors seen there (a 59-piece program
    # of a 5 m x 4 m map: default error after 0.2 s, SCS 45 s) solve so in 0.2 s.
    from pydrake.solvers import SolutionResult, SolverOptions
    infeasible = (SolutionResult.kInfeasibleConstraints, SolutionResult.kInfeasibleOrUnbounded)
    retry = SolverOptions()
    for name, value in CLARABEL_RETRY.items():
        retry.SetOption(ClarabelSolver.id(), name, value)
    for solver, options in ((ClarabelSolver(), None), (ClarabelSolver(), retry),
                            (ScsSolver(), None)):
        result = solver.Solve(prog, None, options)
        if result.is_success() or result.get_solution_result() in infeasible:
            break
    if not result.is_success():
        raise ScenarioError(f"no smooth curve inside the {K} regions of the path "
                            f"({result.get_solution_result().name}): consecutive regions "
                            f"do not meet where the path passes"
                            + ("" if accel_max is None else ", or the durations leave too "
                               "little time within the acceleration bound"))
    cps = np.array([result.GetSolution(P[j]) for j in range(K)])
    M = bernstein_to_monomial(d)
    segments = []
    for j in range(K):
        coeff = cps[j] @ M                                  # powers of s = t / T
        coeff = coeff / T[j] ** np.arange(d + 1)            # powers of t
        segments.append(Segment(float(T[j]), coeff))
    breaks = start_time + np.concatenate([[0.0], np.cumsum(T)])
    cost = np.array([sum(cps[j][r] @ H1 @ cps[j][r] * T[j] ** (1 - 2 * k) for j in range(K))
                     for r in range(3)])
    sol = PolynomialSolution(segments, breaks, cost, "corridor")
    return sol.trajectory(), dict(control_points=cps, breaks=breaks, cost=float(cost.sum()),
                                  solver=result.get_solver_id().name())
