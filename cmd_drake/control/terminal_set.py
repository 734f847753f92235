"""Maximal admissible sets of a linear loop under linear constraints (thesis 6.1.31), pure math.

The dual-mode MPC (`cmd_drake.control.mpc`) uses it as its terminal set: the
set ``O_inf`` of errors from which the tail ``e+ = Phi e`` (``Phi = A - B K``,
the LQR loop) satisfies the stage constraints ``F e <= f`` for ever.

`maximal_admissible_set` computes ``O_inf``, the polytope of Gilbert and Tan
[122, 123] as the thesis describes it (6.1.31): starting from the stage
constraints ``F e <= f``, the rows ``F Phi^(t+1)`` are maximised by linear
programming (scipy HiGHS) over the set built so far; the rows that can exceed
their bound are appended, and the recursion stops when none can.  Redundant
rows are then pruned (each row maximised subject to the others).  It is
invariant under ``Phi`` and the LQR satisfies every constraint inside it for
ever, so inside it the dual-mode controller switches to the LQR (mode 2)
without solving the QP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import DomainError

__all__ = ["AdmissibleSet", "maximal_admissible_set"]

_LP_TOL = 1e-9


@dataclass
class AdmissibleSet:
    """Polytope ``{e : G e <= h}``; row ``k`` is constraint ``kind[k]`` (0 torque,
    1 output) number ``index[k]`` (wheel or output) at tail step ``step[k]``.

    ``steps`` is the Gilbert-Tan determinedness index t*: the constraints on
    ``Phi^i e`` for ``i <= t*`` imply those for every i.
    """

    G: np.ndarray
    h: np.ndarray
    kind: np.ndarray
    index: np.ndarray
    step: np.ndarray
    steps: int
    rows_before_pruning: int

    def contains(self, e, tol: float = 1e-9) -> bool:
        """Whether ``e`` lies in the set (each row within ``tol`` times its bound)."""
        return bool(np.all(self.G @ e <= self.h * (1.0 + tol) + tol))

    def support(self, row) -> float:
        """``max row' e`` over the set (a linear program); +inf when unbounded."""
        return _lp_max(np.asarray(row, dtype=float), self.G, self.h)

    def margin(self, e) -> float:
        """``max_k (G e - h)_k / h_k``: <= 0 inside."""
        return float(np.max((self.G @ e - self.h) / self.h))


def _lp_max(row, G, h):
    """``max row' e`` s.t. ``G e <= h``; +inf when unbounded."""
    from scipy.optimize import linprog
    res = linprog(-row, A_ub=G, b_ub=h, bounds=[(None, None)] * row.size, method="highs")
    if res.status == 3:
        return math.inf
    if res.status != 0:
        raise DomainError(f"terminal set: linear program failed ({res.message})")
    return -float(res.fun)


class _IncrementalLp:
    """``max c' e`` over ``{e : G e <= h}`` for many objectives and a growing or
    masked row set, in one HiGHS model warm-started from the last basis (scipy's
    bundled HiGHS binding; much faster than one `linprog` per row).  Falls back
    to `_lp_max` when that binding is missing."""

    def __init__(self, n):
        self.n = n
        self.rows, self.bounds, self.active = [], [], []
        try:
            from scipy.optimize._highspy import _core
        except ImportError:  # pragma: no cover - another scipy
            self.h = None
            return
        self.core = _core
        h = _core._Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", 'off')
        h.setOptionValue("simplex_strategy", 4)
        self.inf = _core.kHighsInf
        h.addVars(n, np.full(n, -self.inf), np.full(n, self.inf))
        h.changeObjectiveSense(_core.ObjSense.kMaximize)
        self.h = h
        self.cols = np.arange(n, dtype=np.int32)

    def add(self, G, h):
        for row, b in zip(np.atleast_2d(G), np.atleast_1d(h)):
            self.rows.append(np.asarray(row, float))
            self.bounds.append(float(b))
            self.active.append(True)
            if self.h is not None:
                idx = np.nonzero(row)[0].astype(np.int32)
                self.h.addRow(-self.inf, float(b), len(idx), idx, np.asarray(row, float)[idx])

    def set_active(self, k, on: bool):
        self.active[k] = on
        if self.h is not None:
            self.h.changeRowBounds(k, -self.inf, self.bounds[k] if on else self.inf)

    def maximize(self, c):
        c = np.asarray(c, float)
        if self.h is None:
            keep = np.array(self.active)
            return _lp_max(c, np.array(self.rows)[keep], np.array(self.bounds)[keep])
        self.h.changeColsCost(self.n, self.cols, c)
        self.h.run()
        status = self.h.getModelStatus()
        S = self.core.HighsModelStatus
        if status == S.kOptimal:
            return float(self.h.getInfo().objective_function_value)
        if status in (S.kUnbounded, S.kUnboundedOrInfeasible):
            return math.inf
        keep = np.array(self.active)  # an unusual status: solve it afresh
        return _lp_max(c, np.array(self.rows)[keep], np.array(self.bounds)[keep])


def maximal_admissible_set(Phi, F, f, kind=None, index=None, max_steps: int = 200,
                           prune: bool = True, tol: float = _LP_TOL,
                           marginal: bool = False) -> AdmissibleSet:
    """Maximal admissible set of ``e+ = Phi e`` under ``F e <= f`` (6.1.31).

    Parameters
    ----------
    Phi : (n, n) Schur-stable matrix.
    F, f : (p, n), (p,) stage constraints with ``f > 0`` (the origin inside).
    kind, index : (p,) optional integer tags carried into the result's rows.
    max_steps : cap on t; `DomainError` past it (e.g. an unobservable constraint
        direction: the set is then not finitely determined).
    prune : remove redundant rows at the end.
    tol : a row is added when its maximum over the set exceeds its bound by
        more than ``tol (1 + |f_k|)`` (the author's ``MAS_tolerance``; 1e-9).
    marginal : allow eigenvalues on the unit circle (the autonomous model of the
        reference-previewing MPC holds ``c_inf`` and the last reference sample
        for ever, `cmd_drake.control.mpc_preview`); the recursion then ends
        once the transient has decayed below ``tol``.

    Returns
    -------
    AdmissibleSet
    """
    Phi = np.asarray(Phi, dtype=float)
    F = np.asarray(F, dtype=float)
    f = np.asarray(f, dtype=float)
    rho = np.max(np.abs(np.linalg.eigvals(Phi)))
    if rho >= 1.0 and not (marginal and rho <= 1.0 + 1e-9):
        raise DomainError("Phi: must be Schur stable (|eig| < 1) for a finitely determined set")
    if np.any(f <= 0):
        raise DomainError("f: every bound must be positive (the origin strictly inside)")
    p = F.shape[0]
    kind = np.zeros(p, int) if kind is None else np.asarray(kind, int)
    index = np.arange(p) if index is None else np.asarray(index, int)
    G, h = F.copy(), f.copy()
    lp = _IncrementalLp(F.shape[1])
    lp.add(G, h)
    tags = [np.column_stack([kind, index, np.zeros(p, int)])]
    M = Phi.copy()
    t = 0
    while True:
        rows = F @ M
        add = [k for k in range(p) if lp.maximize(rows[k]) > f[k] + tol * (1 + abs(f[k]))]
        if not add:
            break
        t += 1
        if t > max_steps:
            raise DomainError(f"terminal set: not determined within {max_steps} steps "
                              f"(raise mas_max_steps, or the constraints are not observable)")
        G = np.vstack([G, rows[add]])
        h = np.concatenate([h, f[add]])
        lp.add(rows[add], f[add])
        tags.append(np.column_stack([kind[add], index[add], np.full(len(add), t)]))
        M = Phi @ M
    tags = np.vstack(tags)
    before = G.shape[0]
    if prune:
        keep = np.ones(before, bool)
        for k in range(before - 1, -1, -1):  # later rows first: early ones are the binding ones
            lp.set_active(k, False)
            if lp.maximize(G[k]) <= h[k] + tol * (1 + abs(h[k])):
                keep[k] = False
                continue
            lp.set_active(k, True)
        G, h, tags = G[keep], h[keep], tags[keep]
    return AdmissibleSet(G=G, h=h, kind=tags[:, 0], index=tags[:, 1], step=tags[:, 2],
                         steps=t, rows_before_pruning=before)
