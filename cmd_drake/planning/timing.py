"""Segment timing of optimally smooth polynomials (thesis 7.3.5, 7.3.16).

Minimise over the segment durations T_j (7.3.16)::

    J(T) + K_t * sum_j T_j

where ``J(T)`` is the optimal smoothness cost of the closed form (7.3.12-15)
summed over the flat outputs.  The gradient ``dJ/dT_j`` is exact (the envelope
theorem on the closed form, `PolynomialOptimization.cost_gradient`), and the
descent runs on ``s = log T`` so that the durations stay positive.

Two ways to fix the time scale:

* ``K_t`` given: the unconstrained problem (7.3.16);
* ``total_time`` given: ``sum T_j = total_time`` (``T = total * softmax(s)``),
  which is how the thesis compares timings (Fig 7.7: "K_t is chosen to yield
  equal total duration").  The K_t that yields this total is the constraint's
  multiplier, ``-dJ/dT_j`` (equal for every j at the optimum); it is returned
  as ``K_t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.planning.polynomials import PolynomialOptimization, PolynomialSolution

__all__ = ["TimingResult", "optimize_segment_times"]


@dataclass
class TimingResult:
    """Result of `optimize_segment_times`.

    Attributes
    ----------
    durations : (M,) array
    solution : PolynomialSolution at the optimised durations
    cost : float, J at the optimum (first term of 7.3.16)
    initial_cost : float, J at the initial durations
    K_t : float, the time weight (given, or implied by ``total_time``)
    objective : float, J + K_t sum(T)
    iterations : int
    converged : bool
    """

    durations: np.ndarray
    solution: PolynomialSolution
    cost: float
    initial_cost: float
    K_t: float
    objective: float
    iterations: int
    converged: bool


def optimize_segment_times(problem: PolynomialOptimization, K_t: float | None = None,
                           total_time: float | None = None, durations=None,
                           max_iterations: int = 5000, tolerance: float = 1e-5,
                           polish: bool = True) -> TimingResult:
    """Gradient descent on (7.3.16) over the closed form, then Newton steps.

    The descent stops at ``tolerance``; where it stops depends on rounding
    (another BLAS kernel takes another path to the same optimum).  With
    ``polish`` (default), Newton steps on the exact gradient (a
    central-difference Hessian of it, the ``total_time`` constraint kept by
    a Lagrange row) then take the durations to the optimum itself, to
    rounding: the result is the same on any machine to ~1e-12 relative,
    not only to ``tolerance``.

    Parameters
    ----------
    problem : PolynomialOptimization
    K_t : float, optional
        Weight of the total duration (> 0).  Exactly one of ``K_t`` and
        ``total_time`` must be given.
    total_time : float, optional
        Keep ``sum T`` fixed at this value (> 0).
    durations : (M,) array, optional
        Initial durations (default: from the vertex times, rescaled to
        ``total_time`` if given).
    max_iterations : int
    tolerance : float
        Stop the descent when the largest relative gradient
        ``|T_j dF/dT_j| / F`` falls below this.
    polish : bool
        Newton steps from where the descent stopped (`_newton_polish`);
        ``converged`` then also requires them to converge.

    Returns
    -------
    TimingResult
    """
    if (K_t is None) == (total_time is None):
        raise ScenarioError("timing: give exactly one of K_t and total_time")
    if K_t is not None and not (np.isfinite(K_t) and K_t > 0):
        raise ScenarioError(f"K_t: must be positive and finite, got {K_t!r}")
    if total_time is not None and not (np.isfinite(total_time) and total_time > 0):
        raise ScenarioError(f"total_time: must be positive and finite, got {total_time!r}")
    T0 = problem._check_durations(durations)
    if total_time is not None:
        T0 = T0 * (total_time / T0.sum())
    initial = problem.solve_closed_form(T0)

    def durations_of(s):
        if total_time is None:
            return np.exp(s)
        e = np.exp(s - s.max())
        return total_time * e / e.sum()

    def evaluate(s):
        T = durations_of(s)
        sol = problem.solve_closed_form(T)
        g = problem.cost_gradient(sol)                 # dJ/dT
        J = sol.total_cost
        if total_time is None:
            F = J + K_t * T.sum()
            grad = T * (g + K_t)
        else:
            F = J
            grad = T * (g - np.dot(g, T) / total_time)
        return F, grad, sol, g

    s = np.log(T0)
    F, grad, sol, g = evaluate(s)
    step, converged, it = 1e-2, False, 0
    for it in range(1, max_iterations + 1):  # noqa: B007  (the count is returned)
        if np.max(np.abs(grad)) <= tolerance * abs(F):
            converged = True
            break
        d = -grad / abs(F)                             # scale-free direction
        while True:
            s_new = s + step * d
            F_new, grad_new, sol_new, g_new = evaluate(s_new)
            if F_new <= F + 1e-4 * step * np.dot(grad, d):
                break
            step *= 0.5
            if step < 1e-16:
                break
        if step < 1e-16:
            break
        s, F, grad, sol, g = s_new, F_new, grad_new, sol_new, g_new
        step = min(step * 2.0, 1e3)
    T = durations_of(s)
    if polish:
        T, sol, g, polished = _newton_polish(problem, T, K_t, total_time)
        converged = converged and polished
    if total_time is not None:
        K_t_out = float(-np.dot(g, T) / total_time)
        objective = sol.total_cost + K_t_out * T.sum()
    else:
        K_t_out, objective = float(K_t), F
    return TimingResult(T, sol, sol.total_cost, initial.total_cost, K_t_out, float(objective),
                        it, converged)


def _newton_polish(problem: PolynomialOptimization, T: np.ndarray, K_t: float | None,
                   total_time: float | None, max_steps: int = 12, step_tol: float = 1e-13):
    """Newton's method on the stationarity of (7.3.16) from ``T``.

    Solves ``H dT + g + K_t = 0`` (``K_t`` given) or the KKT system of
    ``min J(T) s.t. sum T = total_time``, with ``g = dJ/dT`` exact
    (`PolynomialOptimization.cost_gradient`) and ``H`` its central
    difference (relative step 1e-5).  A step that would make a duration
    non-positive is halved; the iteration ends when the largest step is
    below ``step_tol`` relative to the durations (it then moves them by
    rounding only).  Returns ``(T, solution, g, converged)``; on a singular
    or non-descending Hessian the input durations are returned unchanged
    (with ``converged = False``).
    """
    M = len(T)

    def grad(T):
        sol = problem.solve_closed_form(T)
        return sol, problem.cost_gradient(sol)

    sol, g = grad(T)
    start = (T, sol, g)
    for _ in range(max_steps):
        H = np.empty((M, M))
        for j in range(M):
            h = 1e-5 * T[j]
            up, down = T.copy(), T.copy()
            up[j] += h
            down[j] -= h
            H[:, j] = (grad(up)[1] - grad(down)[1]) / (2.0 * h)
        H = 0.5 * (H + H.T)
        if total_time is None:
            A, rhs = H, -(g + K_t)
        else:
            A = np.zeros((M + 1, M + 1))
            A[:M, :M], A[:M, M], A[M, :M] = H, 1.0, 1.0
            rhs = np.concatenate([-g, [total_time - T.sum()]])
        try:
            dT = np.linalg.solve(A, rhs)[:M]
        except np.linalg.LinAlgError:
            return (*start, False)
        if not np.all(np.isfinite(dT)):
            return (*start, False)
        scale = 1.0
        while np.any(T + scale * dT <= 0.0) and scale > 1e-8:
            scale *= 0.5
        T = T + scale * dT
        if total_time is not None:
            T = T * (total_time / T.sum())
        sol, g = grad(T)
        if np.max(np.abs(scale * dT) / T) <= step_tol:
            return T, sol, g, True
    return T, sol, g, False
