"""The recursively constrained QP of thesis 7.4.4-7 in the free vertex derivatives.

With degree ``2c + 1`` (the default ``2k + 1``) every segment is fixed by the
derivatives ``0..c`` at its two ends (two-point Hermite interpolation), so the
optimally smooth program of `cmd_drake.planning.polynomials` becomes, per flat
output ``d``, an unconstrained quadratic in the free vertex derivatives
``w_P`` (Richter et al.; the continuity rows hold by construction)::

    J_d = w_d^T Q w_d,    w_d = (w_P,d, w_F,d),   w_F fixed by the vertices

and the point constraints ``g(t*) <= L`` of the recursion are linear in
``w_P``.  `ReducedProblem` builds ``Q`` and the map from the vertex
derivatives to the scaled coefficients once per problem; each recursion then
solves the small dense strictly convex QP

    min  sum_d (w_P,d^T Q_PP w_P,d + 2 w_P,d^T Q_PF w_F,d)   s.t.  G w_P <= h

with DAQP's dual active-set method (exact up to round-off: no interior-point
tolerance), warm-started from the previous recursion's active set.
`interval_maxima` gives the exact maxima of many polynomials on ``[0, 1]`` at
once (the real roots of their derivatives, by batched companion matrices).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.linalg

from cmd_drake.errors import ScenarioError
from cmd_drake.planning.closed_form import hermite_structure

__all__ = ["ReducedProblem", "interval_maxima"]


def interval_maxima(C: np.ndarray, known_below=None):
    """Exact maxima on ``s in [0, 1]`` of the polynomials with ascending
    coefficients ``C`` (B, n): at the real roots of each derivative inside the
    interval or at an end.

    Parameters
    ----------
    C : (B, n) array
    known_below : (B,) array, optional
        Rows whose Bernstein coefficients (an upper bound of the polynomial
        on [0, 1]: the convex hull property) are all at most this are not
        solved for their roots: their value is that upper bound instead of the
        maximum, at the largest coefficient's abscissa ``i / (n - 1)``.

    Returns
    -------
    (s_max, value) : two (B,) arrays
    """
    C = np.asarray(C, dtype=float)
    B, n = C.shape
    s_out, v_out = np.zeros(B), np.zeros(B)
    todo = np.arange(B)
    if known_below is not None and B:
        Bz = C @ _bernstein_matrix(n - 1)
        k = np.argmax(Bz, axis=1)
        top = Bz[np.arange(B), k]
        skip = top <= known_below
        s_out[skip] = k[skip] / max(n - 1, 1)
        v_out[skip] = top[skip]
        todo = np.flatnonzero(~skip)
    if not todo.size:
        return s_out, v_out
    C = C[todo]
    B = len(todo)
    cand = [np.zeros((B, 1)), np.ones((B, 1))]
    if n >= 3:
        dC = C[:, 1:] * np.arange(1, n)
        lead = dC[:, -1]
        full = np.abs(lead) > 1e-300
        roots = np.zeros((B, n - 2))
        if np.any(full):
            roots[full] = _real_roots_in_unit(dC[full])
        for b in np.flatnonzero(~full):        # a lower degree: trimmed, one by one
            roots[b] = _trimmed_roots(dC[b], n - 2)
        cand.append(roots)
    S = np.concatenate(cand, axis=1)
    V = np.zeros_like(S)
    for m in range(n - 1, -1, -1):
        V = V * S + C[:, m:m + 1]
    k = np.argmax(V, axis=1)
    rows = np.arange(B)
    s_out[todo], v_out[todo] = S[rows, k], V[rows, k]
    return s_out, v_out


@functools.lru_cache(maxsize=32)
def _bernstein_matrix(d):
    """``E`` with Bernstein coefficients ``b = a @ E`` of the degree-d polynomial
    with ascending power coefficients ``a`` on [0, 1]: ``E[j, i] = C(i, j) /
    C(d, j)`` for ``j <= i``."""
    E = np.zeros((d + 1, d + 1))
    for i in range(d + 1):
        for j in range(i + 1):
            E[j, i] = math.comb(i, j) / math.comb(d, j)
    E.setflags(write=False)
    return E


def _real_roots_in_unit(dC):
    """Real roots in [0, 1] of the polynomials dC (B, m + 1) with nonzero
    leading coefficients, as (B, m) (0 where a root is complex or outside:
    the end 0 is a candidate anyway)."""
    B, m1 = dC.shape
    m = m1 - 1
    if m == 0:
        return np.zeros((B, 0))
    comp = np.zeros((B, m, m))
    if m > 1:
        comp[:, np.arange(1, m), np.arange(m - 1)] = 1.0
    comp[:, :, -1] -= dC[:, :-1] / dC[:, -1:]
    r = np.linalg.eigvals(comp[:, ::-1, ::-1])
    scale = np.maximum(1.0, np.max(np.abs(r), axis=1, keepdims=True))
    ok = (np.abs(r.imag) <= 1e-7 * scale) & (r.real >= -1e-12) & (r.real <= 1 + 1e-12)
    return np.where(ok, np.clip(r.real, 0.0, 1.0), 0.0)


def _trimmed_roots(dc, width):
    nz = np.nonzero(np.abs(dc) > 1e-300)[0]
    out = np.zeros(width)
    if len(nz) and nz[-1] >= 1:
        r = _real_roots_in_unit(dc[None, :nz[-1] + 1])[0]
        out[:len(r)] = r
    return out


class ReducedProblem:
    """`PolynomialOptimization` ``problem`` (degree = 2 continuity + 1) for its
    durations, in its free vertex derivatives (module notes).

    Raises
    ------
    ValueError
        The degree is not ``2 continuity + 1`` or the reduced Hessian is not
        numerically positive definite (the caller then uses the
        `MathematicalProgram` QP).
    """

    def __init__(self, problem):
        if problem.degree != 2 * problem.continuity + 1:
            raise ValueError("the reduced form needs degree = 2 continuity + 1")
        self.problem = p = problem
        M, D, k = p.n_segments, p.dimension, p.k
        st = hermite_structure(p)
        self.T = T = np.asarray(p.durations, dtype=float)
        N1 = p.degree + 1
        n_w = (M + 1) * st.nv
        # Segment i's scaled coefficients a_i = Bseg[i] @ w[block[i]].
        self.Bseg = st.Binv[None, :, :] * (T[:, None] ** st.orders)[:, None, :]   # (M, N1, N1)
        Qseg = np.einsum("iam,ab,ibn->imn", self.Bseg, p._H_unit, self.Bseg) \
            * (T ** (1 - 2 * k))[:, None, None]
        Q = np.zeros((n_w, n_w))
        blk = st.block
        np.add.at(Q, (blk[:, :, None], blk[:, None, :]), Qseg)
        W = np.zeros((n_w, D))
        W[st.fixed_w] = p._row_values[st.fixed_rows]
        self.st, self.W0, self.N1, self.D = st, W, N1, D
        free = st.free
        fixed = np.setdiff1d(np.arange(n_w), free)
        self.fixed = fixed
        QPP = Q[np.ix_(free, free)]
        d = np.diag(QPP).copy()
        if free.size and not d.min() > 0:
            raise ValueError("the reduced Hessian is singular")
        # Jacobi scaling w_P = js * y: unit diagonal (the derivatives' units differ).
        self.js = js = 1.0 / np.sqrt(d) if free.size else d
        Hy = QPP * js[:, None] * js[None, :]
        try:
            self.chol = scipy.linalg.cho_factor(Hy, check_finite=False)
        except np.linalg.LinAlgError:
            raise ValueError("the reduced Hessian is not positive definite") from None
        if free.size and np.min(np.diag(self.chol[0])) ** 2 <= 1e-12:
            raise ValueError("the reduced Hessian is nearly singular")
        self.Hy = Hy
        self.fy = (2.0 * (Q[np.ix_(free, fixed)] @ W[fixed])) * js[:, None]   # (nP, D)
        self.cidx = np.full(n_w, -1)
        self.cidx[free] = np.arange(free.size)
        self.n_free = free.size
        self._fu = None
        self._eye = None

    # ------------------------------------------------------------------ maps
    def coefficients(self, Y) -> np.ndarray:
        """Scaled coefficients (M, N1, D) of the scaled free derivatives Y (nP, D)."""
        W = self.W0.copy()
        W[self.st.free] = Y * self.js[:, None]
        return np.einsum("imn,ind->imd", self.Bseg, W[self.st.block])

    def unconstrained(self) -> np.ndarray:
        """Y (nP, D) of the optimum without inequality rows."""
        if not self.n_free:
            return np.zeros((0, self.D))
        return scipy.linalg.cho_solve(self.chol, -0.5 * self.fy, check_finite=False)

    def point_rows(self, points, bounds):
        """G (r, D nP) and h (r,) of the point constraints ``(segment, bound
        index, local time)``, on the whitened variables ``u`` of `solve`."""
        nP, D = self.n_free, self.D
        G = np.zeros((len(points), D * nP))
        h = np.zeros(len(points))
        blk = self.st.block
        for r, (i, j, t) in enumerate(points):
            b = bounds[j]
            row = self.problem.derivative_rows(self.T, i, b.order, t)[0] @ self.Bseg[i]   # on w[block[i]]
            cols = self.cidx[blk[i]]
            f = cols >= 0
            const = 0.0
            for d in np.nonzero(b.weights)[0]:
                wd = float(b.weights[d])
                G[r, d * nP + cols[f]] = wd * row[f] * self.js[cols[f]]
                const += wd * float(row[~f] @ self.W0[blk[i][~f], d])
            h[r] = b.limit - const
        return self._whiten(G), h

    def _whiten(self, G):
        """Rows on y -> rows on u = sqrt(2) U y per output (Hy = U^T U)."""
        nP, D = self.n_free, self.D
        out = np.empty_like(G)
        for d in range(D):
            blk = G[:, d * nP:(d + 1) * nP]
            out[:, d * nP:(d + 1) * nP] = scipy.linalg.solve_triangular(
                self.chol[0], blk.T, trans="T", lower=self.chol[1], check_finite=False).T
        return out / np.sqrt(2.0)

    def solve(self, G, h, dual_start=None, tolerance: float = 1e-12):
        """``(Y, lam)``: the QP with the rows ``G u <= h`` (from `point_rows`)
        by DAQP, in the whitened variables ``u = sqrt(2) U y`` (so that its
        Hessian is the identity: nothing to factorise), started from the
        active set of ``dual_start`` (the previous multipliers, shorter than
        h: the new rows start inactive).

        Raises
        ------
        ScenarioError
            Infeasible rows, or DAQP failed.
        """
        import daqp
        nP, D = self.n_free, self.D
        kwargs = dict(primal_tol=tolerance, iter_limit=10000)
        if dual_start is not None:
            lam0 = np.zeros(len(h))
            lam0[:len(dual_start)] = dual_start
            kwargs["dual_start"] = lam0
        if self._eye is None:
            self._eye = np.eye(D * nP)
        u, _, flag, info = daqp.solve(self._eye, self.linear_cost(), G, h,
                                      np.full(len(h), -1e30),
                                      np.zeros(len(h), dtype=np.intc), **kwargs)
        if flag == -1:
            raise ScenarioError("infeasible")
        if flag not in (1, 2):
            raise ScenarioError(f"daqp failed (exit flag {flag})")
        return self.from_whitened(u), np.asarray(info["lam"], dtype=float)

    def linear_cost(self) -> np.ndarray:
        """``f`` of the whitened program: ``J = 0.5 |u|^2 + f . u + const``."""
        if self._fu is None:
            self._fu = self._whiten(self.fy.T.reshape(1, -1))[0]
        return self._fu

    def from_whitened(self, u) -> np.ndarray:
        """Y (nP, D) of the whitened variables u (D nP,)."""
        U = np.asarray(u, dtype=float).reshape(self.D, self.n_free).T / np.sqrt(2.0)
        return scipy.linalg.solve_triangular(self.chol[0], U, lower=self.chol[1],
                                             check_finite=False)

    def cost(self, X) -> np.ndarray:
        """J per flat output of the scaled coefficients X (M, N1, D)."""
        H = self.problem._H_unit
        return np.einsum("imd,mn,ind,i->d", X, H, X, self.T ** (1 - 2 * self.problem.k))
