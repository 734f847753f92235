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
                           max_iterations: int = 5000, tolerance: float = 1e-5) -> TimingResult:
    """Gradient descent on (7.3.16) over the closed form.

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
        Stop when the largest relative gradient ``|T_j dF/dT_j| / F`` falls
        below this.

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
    if total_time is not None:
        K_t_out = float(-np.dot(g, T) / total_time)
        objective = sol.total_cost + K_t_out * T.sum()
    else:
        K_t_out, objective = float(K_t), F
    return TimingResult(T, sol, sol.total_cost, initial.total_cost, K_t_out, float(objective),
                        it, converged)
