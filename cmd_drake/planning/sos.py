"""Sum-of-squares interval constraints for polynomial trajectories (thesis 7.4.8-21).

A univariate polynomial is non-negative on [a, b] if and only if (7.4.8,
Lukacs / Markov)::

    p(t) = s(t) + (t - a)(b - t) q(t)      deg p = 2d   (deg s <= 2d, deg q <= 2d - 2)
    p(t) = (t - a) s(t) + (b - t) q(t)     deg p = 2d+1 (deg s, deg q <= 2d)

with s, q sums of squares (Gram matrices PSD).  So a bound
``g(t) <= L`` on a whole subsegment becomes one linear equality between
coefficients and two PSD blocks: no sampling and no iteration, and the same
solution set as the recursive QP (the certificate is exact for univariate
polynomials).

Each bound is posed in the subsegment's normalised time ``s = t / T`` on
[0, 1] (an affine change of variable, so the certificate is unchanged, and
the Gram entries stay O(1)), multiplied by ``T^j`` for a derivative of order
j::

    T^j L - sum_d w_d sum_m m!/(m-j)! a_{d,m} s^(m-j) >= 0   on [0, 1]

with the scaled coefficients ``a`` of `PolynomialOptimization.solve_qp`.
The program (quadratic cost, linear equalities, PSD cones) is solved by
Clarabel; the Gram matrices come from `MathematicalProgram.NewSosPolynomial`.
"""

from __future__ import annotations

import numpy as np

from cmd_drake.errors import ScenarioError

__all__ = ["add_interval_nonnegativity", "solve_sos_problem"]


def add_interval_nonnegativity(prog, coefficients, s, a: float = 0.0, b: float = 1.0):
    """Constrain ``p(s) = sum_q coefficients[q] s^q >= 0`` for s in [a, b] (7.4.8).

    Parameters
    ----------
    prog : MathematicalProgram
        ``s`` must already be one of its indeterminates.
    coefficients : sequence of float or affine `Expression`
        Ascending coefficients of p (affine in prog's decision variables).
    s : pydrake.symbolic.Variable
        The indeterminate.
    a, b : float
        The interval, a < b.

    Returns
    -------
    list of (m x m) Gram matrices of the SOS multipliers.
    """
    from pydrake.symbolic import Expression, Polynomial, Variables
    ind = Variables([s])
    deg = len(coefficients) - 1
    p_expr = Expression(0)
    for q, c in enumerate(coefficients):
        p_expr = p_expr + c * s ** q
    p = Polynomial(p_expr, ind)
    lo = Polynomial(s - a, ind)
    hi = Polynomial(b - s, ind)
    grams = []
    if deg % 2 == 0:
        d = deg // 2
        sig0, Q0 = prog.NewSosPolynomial(ind, 2 * d) if d else _nonneg_constant(prog, ind)
        rhs = sig0
        grams.append(Q0)
        if d:
            if d > 1:
                sig1, Q1 = prog.NewSosPolynomial(ind, 2 * d - 2)
            else:
                sig1, Q1 = _nonneg_constant(prog, ind)
            rhs = rhs + lo * hi * sig1
            grams.append(Q1)
    else:
        d = (deg - 1) // 2
        if d:
            sig0, Q0 = prog.NewSosPolynomial(ind, 2 * d)
            sig1, Q1 = prog.NewSosPolynomial(ind, 2 * d)
        else:
            (sig0, Q0), (sig1, Q1) = _nonneg_constant(prog, ind), _nonneg_constant(prog, ind)
        rhs = lo * sig0 + hi * sig1
        grams += [Q0, Q1]
    prog.AddEqualityConstraintBetweenPolynomials(p, rhs)
    return grams


def _nonneg_constant(prog, ind):
    from pydrake.symbolic import Polynomial
    c = prog.NewContinuousVariables(1, 1, "c")
    prog.AddBoundingBoxConstraint(0.0, np.inf, c[0, 0])
    return Polynomial(c[0, 0], ind), c


def solve_sos_problem(problem, solver: str = "clarabel", tolerance: float = 1e-9,
                      certify: str = "needed", violation: float = 1e-7,
                      max_iterations: int = 50):
    """Solve a `VelocityConstrainedProblem` with SOS certificates (7.4.8-21).

    Parameters
    ----------
    problem : VelocityConstrainedProblem
    solver : {"clarabel"}
        Clarabel handles the quadratic cost directly (CSDP does not accept
        quadratic costs).
    tolerance : float
        Clarabel's gap/feasibility tolerance.
    certify : {"needed", "all"}
        ``"all"``: the thesis' program, a certificate on every subsegment and
        bound, one SDP.  ``"needed"`` (default): certificates only where the
        exact maximum (`VelocityConstrainedProblem.maxima`: the real roots of
        the derivative) exceeds the limit: first where the unconstrained
        optimum does, then, after each SDP, where its solution does, until no
        bound is exceeded by more than ``violation`` (relative to its limit).
        Every bound then holds (certified, or checked exactly), and the
        result is the optimum of the full program: its feasible set lies
        inside that of each smaller SDP, and the smaller SDP's optimum is in
        it.  Where Clarabel fails on a smaller SDP, the full program is
        solved instead.
    violation : float
        With ``"needed"``: accepted violation of an uncertified bound,
        relative to its limit.
    max_iterations : int
        With ``"needed"``: SDP solves before giving up (ScenarioError).

    Returns
    -------
    ConstrainedSolution
        ``iterations``: SDP solves; ``n_constraints``: certificates.
    """
    from cmd_drake.planning.constrained import ConstrainedSolution
    if solver != "clarabel":
        raise ScenarioError(f"solver: the SOS program needs 'clarabel' (quadratic cost with PSD "
                            f"cones), got {solver!r}")
    if certify not in ("needed", "all"):
        raise ScenarioError(f"certify: must be 'needed' or 'all', got {certify!r}")
    opt = problem.problem
    M, nb = opt.n_segments, len(problem.bounds)
    if certify == "all":
        sol = _solve_certified(problem, [(i, j) for i in range(M) for j in range(nb)], tolerance)
        return ConstrainedSolution(sol, "sos:clarabel", 1, M * nb, problem.max_violation(sol))
    limits = np.array([b.limit for b in problem.bounds])
    sol = problem.unconstrained()
    pairs: list = []
    for it in range(max_iterations + 1):
        m = problem.maxima(sol)
        new = [(i, j) for i, j, _, v in m if v > violation * limits[j]]
        if not new:
            if not pairs:
                sol.method = "sos:clarabel"
            return ConstrainedSolution(sol, "sos:clarabel", it, len(pairs),
                                       max(v for *_, v in m) if m else -np.inf)
        if it == max_iterations:
            break
        pairs += new
        try:
            sol = _solve_certified(problem, pairs, tolerance)
        except ScenarioError:
            # Clarabel can fail on a smaller program and solve the full one (seen on
            # nearly infeasible limits): the thesis' program decides
            everything = [(i, j) for i in range(M) for j in range(nb)]
            if len(pairs) == len(everything):
                raise
            sol = _solve_certified(problem, everything, tolerance)
            return ConstrainedSolution(sol, "sos:clarabel", it + 2, len(everything),
                                       problem.max_violation(sol))
    raise ScenarioError(f"velocity limits: still violated after {max_iterations} SOS programs "
                        f"(max violation {problem.max_violation(sol):.3g})")


def _solve_certified(problem, pairs, tolerance):
    """The SDP with certificates on the (subsegment, bound index) ``pairs``."""
    opt = problem.problem
    N1 = opt.degree + 1
    fall = opt._fall

    def augment(prog, X, T):
        s = prog.NewIndeterminates(1, "s")[0]
        for i, jb in pairs:
            Ti, bnd = T[i], problem.bounds[jb]
            block = X[:, i * N1:(i + 1) * N1]
            j = bnd.order
            dims = np.nonzero(bnd.weights)[0]
            coeffs = []
            for q in range(N1 - j):
                e = sum(-bnd.weights[d] * fall[j, q + j] * block[d, q + j] for d in dims)
                if q == 0:
                    e = e + Ti ** j * bnd.limit
                coeffs.append(e)
            add_interval_nonnegativity(prog, coeffs, s)

    try:
        sol = opt.solve_qp(opt.durations, solver="clarabel", tolerance=tolerance, augment=augment)
    except ScenarioError as e:
        raise ScenarioError(f"velocity limits: the SOS program is infeasible or failed ({e})") \
            from None
    sol.method = "sos:clarabel"
    return sol
