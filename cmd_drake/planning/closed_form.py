"""The closed forms of the optimally smooth polynomial program (thesis 7.3.12-15).

Three linear-algebra routes to the same optimum of
`cmd_drake.planning.polynomials.PolynomialOptimization` (its
``solve_closed_form(method=...)`` chooses one and documents their accuracy):

* `banded_kkt_solve` (``"banded"``): the KKT system ``[2H A^T; A 0] [x; nu] =
  [0; b]`` ordered segment by segment, so that it is banded with a
  half-bandwidth independent of the number of segments; equilibrated per
  segment and solved by LAPACK's banded LU (``dgbsv``), O(M);
* `reduced_solve` (``"reduced"``): the free/fixed end-derivative form of
  Richter et al.: one banded Cholesky (``dpbsv``) over the free vertex
  derivatives, O(M);
* `qr_nullspace_solve` (``"qr"``): the thesis' QR-nullspace form, dense, O(M^3).

The first two return None when their pivots flag a (nearly) singular system
(`_PIVOT_TOLERANCE`), and the caller falls back to the QR form.  Their index
patterns depend only on ``(k, degree, M)`` and on which derivatives are fixed
where, so they are cached (`_kkt_structure`, `_hermite_structure`), as are the
unit-duration matrices (`unit_matrices`, `_hermite_matrices`).  The solvers
read the problem's row structure (``_skeleton``, ``_row_values``, ...) and
return its `PolynomialSolution` (``problem._solution``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

from cmd_drake.errors import ScenarioError

__all__ = ["banded_kkt_solve", "reduced_solve", "qr_nullspace_solve", "hermite_structure"]


def banded_kkt_solve(problem, T):
    """The banded-KKT solve of ``problem`` (a `PolynomialOptimization`) for
    durations ``T``; None when its pivots flag a (near-)singular system, to be
    decided by the QR form."""
    st = problem._kkt
    if st is None:
        st = problem._kkt = _kkt_structure(problem.k, problem.degree, problem.n_segments,
                                           problem._skeleton)
    M, D, N1 = problem.n_segments, problem.dimension, problem.degree + 1
    # Equilibration: x_i = sigma_i y_i with sigma_i = T_i^((2k-1)/2) makes
    # every Hessian block 2 H_unit; dividing each row by sigma of its
    # segment leaves only the second half of the "cont" rows T-dependent.
    sigma = T ** (problem.k - 0.5)
    cs = st.cont_segment
    F = np.empty(1 + cs.shape[0])
    F[0] = 1.0
    F[1:] = (T[cs] / T[cs + 1]) ** (st.cont_order - problem.k + 0.5)
    ab = np.zeros(st.ab_size)
    ab[st.flat_index] = st.base * F[st.factor]
    scale = T[problem._row_segment] ** problem._row_order          # the rows' T^j
    rho = sigma[problem._row_segment]
    rhs = np.zeros((st.size, D))
    rhs[st.row_position] = problem._row_values * (scale / rho)[:, None]
    lub, _, z, info = lapack.dgbsv(st.kl, st.kl, ab.reshape(st.ab_shape), rhs,
                                   overwrite_ab=1, overwrite_b=1)
    if info != 0:
        return None
    u = np.abs(lub[2 * st.kl])                     # diagonal of U
    if not u.min() > _PIVOT_TOLERANCE * u.max() or not np.isfinite(z).all():
        return None
    Y = z[st.x_position].reshape(M, N1, D)  # segment-major
    cost = np.einsum("iad,iad->d", Y, problem._H_unit @ Y)
    x = (Y * sigma[:, None, None]).reshape(M * N1, D)
    nu = z[st.row_position] / rho[:, None]
    return problem._solution(x, T, cost, "closed_form", nu * scale[:, None])


def reduced_solve(problem, T):
    """The reduced free/fixed-derivative solve of ``problem`` (a
    `PolynomialOptimization`; degree = 2 continuity + 1) for durations ``T``;
    None when the reduced Hessian is not numerically positive definite, to
    be decided by the QR form."""
    if problem._hermite is None:
        st = _hermite_structure(problem.k, problem.continuity, problem.n_segments,
                                problem._skeleton)
        W = np.zeros(((problem.n_segments + 1) * st.nv, problem.dimension))
        W[st.fixed_w] = problem._row_values[st.fixed_rows]         # fixed derivatives
        problem._hermite = (st, W)
    st, W0 = problem._hermite
    M, D, k = problem.n_segments, problem.dimension, problem.k
    # Unknowns: the derivatives w_v,j of every vertex, equilibrated as
    # z_v,j = w_v,j tau_v^(j - k + 1/2) with tau_v the geometric mean of the
    # adjacent durations; segment i's cost is then Ehat_i^T G Ehat_i with
    # Ehat_i = rho_i * [z_i; z_i+1], rho = (T_i / tau_v)^(j - k + 1/2) = O(1).
    tau = np.empty(M + 1)
    tau[0], tau[M] = T[0], T[M - 1]
    tau[1:M] = np.sqrt(T[:-1] * T[1:])
    p = st.orders[:st.nv] - (k - 0.5)
    rho = np.concatenate([(T / tau[:M])[:, None] ** p, (T / tau[1:])[:, None] ** p], axis=1)
    Z = W0 * (tau[st.vertex_of] ** (st.order_of - (k - 0.5)))[:, None]
    Qs = st.G * (rho[:, :, None] * rho[:, None, :])           # (M, 2nv, 2nv)
    if st.n_free:
        E0 = Z[st.block]                                       # (M, 2nv, D), free = 0
        g = Qs @ E0
        nv = st.nv
        grad = np.zeros_like(Z)
        grad[:-nv] += g[:, :nv].reshape(-1, D)
        grad[nv:] += g[:, nv:].reshape(-1, D)
        ab = np.bincount(st.band_target, weights=Qs.reshape(-1)[st.band_source],
                         minlength=st.band_size).reshape(st.band_shape)
        # Jacobi scaling (unit diagonal), so that the Cholesky pivots
        # measure the conditioning: a (nearly) flat direction of the cost
        # gives info > 0 or a pivot below the tolerance.
        if not ab[0].min() > 0:
            return None
        js = 1.0 / np.sqrt(ab[0])
        ab *= js[st.band_column] * js
        L, zf, info = lapack.dpbsv(ab, -grad[st.free] * js[:, None], lower=1,
                                   overwrite_ab=1, overwrite_b=1)
        if info != 0 or not (L[0] ** 2).min() > _PIVOT_TOLERANCE or \
                not np.isfinite(zf).all():
            return None
        Z[st.free] = zf * js[:, None]
    Ehat = Z[st.block] * rho[:, :, None]                       # (M, 2nv, D)
    GE = st.G @ Ehat
    cost = np.einsum("iad,iad->d", Ehat, GE)
    sq = T ** (k - 0.5)
    # the T^j-scaled end derivatives are E = T^(k - 1/2) Ehat
    x = (st.Binv @ (Ehat * sq[:, None, None])).reshape(-1, D)  # scaled coefficients
    lam = (-2.0 / sq)[:, None, None] * GE                      # multipliers of (7.3.5)
    scale = T[problem._row_segment] ** problem._row_order
    nu = lam.reshape(-1, D)[st.row_lambda] * scale[:, None]
    return problem._solution(x, T, cost, "closed_form", nu)


def qr_nullspace_solve(problem, T):
    """The QR-nullspace closed form (7.3.12-15) of ``problem`` (a
    `PolynomialOptimization`) for durations ``T``; `ScenarioError` for a
    rank-deficient or under-constrained problem."""
    A, b, scale = problem._constraints(T)
    H = problem._cost_matrix(T)
    m, n = A.shape
    Q, R = np.linalg.qr(A.T, mode="complete")
    R_hat = np.ascontiguousarray(R[:m, :m])  # (a strided view is ~30x slower)
    d = np.abs(np.diag(R_hat))
    if m and d.min() <= 1e-10 * d.max():
        raise ScenarioError("vertices: the constraints are redundant or contradictory "
                            "(rank-deficient A of 7.3.5); check fixed derivatives")
    Q_hat, Q_N = Q[:, :m], Q[:, m:]
    u = np.linalg.solve(R_hat.T, b)  # triangular; LAPACK trtrs was erratically slow here          # (7.3.13)
    x_fixed = Q_hat @ u
    if n > m:
        H_N = Q_N.T @ H @ Q_N
        try:
            cho = scipy.linalg.cho_factor(H_N, check_finite=False)
        except np.linalg.LinAlgError:
            raise ScenarioError(
                "vertices: the problem is under-constrained (the cost has a flat "
                "direction); fix more derivatives at the first and last vertex") from None
        if np.min(np.diag(cho[0])) ** 2 <= 1e-12 * np.max(np.abs(np.diag(H_N))):
            raise ScenarioError(
                "vertices: the problem is under-constrained (the cost has a flat "
                "direction); fix more derivatives at the first and last vertex")
        v = -scipy.linalg.cho_solve(cho, Q_N.T @ H @ x_fixed, check_finite=False)         # (7.3.15)
        x = Q_N @ v + x_fixed                                         # (7.3.14)
    else:
        x = x_fixed
    cost = np.einsum("id,ij,jd->d", x, H, x)
    # Multipliers of the scaled constraints: 2 H x + A^T nu = 0, converted to
    # the raw constraints (nu_raw = scale * nu).
    nu = -2.0 * np.linalg.solve(R_hat, Q_hat.T @ (H @ x))
    return problem._solution(x, T, cost, "closed_form:qr", nu * scale[:, None])


_PIVOT_TOLERANCE = 1e-13
"""Smallest pivot accepted before falling back to the QR form: |U_ii| / max
|U_ii| of the banded LU, L_ii^2 of the Jacobi-scaled reduced Cholesky.
Measured on 400 seeded problems (2..50 waypoints, k = 2..6, durations varied
by e^+-2): healthy problems >= 1e-11 (banded) / 3e-9 (reduced) for k <= 5;
exactly or nearly under-constrained ones <= 4e-14.  At k = 6 (degree 13
monomials) healthy problems reach 1e-13, so some fall back to the QR form,
which then usually raises as it did before."""


@functools.lru_cache(maxsize=64)
def unit_matrices(k, N):
    """``fall[j, m] = m! / (m - j)!`` and the unit-duration cost Hessian
    ``H[a, b] = int_0^1 d^k(s^a) d^k(s^b) ds`` (7.3.2), read-only."""
    m = np.arange(N + 1)
    fall = np.array([[_falling(mm, j) for mm in m] for j in range(N + 1)])  # [j, m]
    fk = fall[k]
    e = m[:, None] + m[None, :] - 2 * k + 1
    with np.errstate(divide="ignore", invalid="ignore"):
        H = np.where((m[:, None] >= k) & (m[None, :] >= k), np.outer(fk, fk) / e, 0.0)
    fall.setflags(write=False)
    H.setflags(write=False)
    return fall, H


@dataclass(frozen=True)
class _KKTStructure:
    """Index pattern of the banded KKT matrix (see `_kkt_structure`)."""

    size: int                  # n + m
    kl: int                    # half-bandwidth
    ab_shape: tuple            # LAPACK band storage (3 kl + 1, size)
    ab_size: int
    flat_index: np.ndarray     # positions of the nonzeros in the flattened band storage
    base: np.ndarray           # their constant parts
    factor: np.ndarray         # index into F = [1, T-dependent factor of each cont row]
    x_position: np.ndarray     # KKT position of coefficient m of segment i (i (N+1) + m)
    row_position: np.ndarray   # KKT position of every constraint row
    cont_segment: np.ndarray   # segment i of every "cont" row
    cont_order: np.ndarray     # its derivative order j


@functools.lru_cache(maxsize=256)
def _kkt_structure(k, N, M, skeleton):
    """The banded KKT pattern for a row skeleton ((kind, segment, order), ...),
    cached: it depends only on (k, degree, M) and which derivatives are fixed
    where, not on durations or values.

    Ordering: the rows of vertex 0, the N + 1 scaled coefficients of segment 0,
    the rows of vertex 1, segment 1, ...  Every nonzero of
    ``[2H A^T; A 0]`` then lies within ``kl`` of the diagonal.
    """
    fall, H = unit_matrices(k, N)
    N1 = N + 1
    # positions: vertex i's rows come before segment i's coefficients
    row_vertex = [i if kind == "start" else i + 1 for kind, i, _ in skeleton]
    row_position = np.empty(len(skeleton), dtype=np.intp)
    x_position = np.empty(M * N1, dtype=np.intp)
    pos, r = 0, 0
    for v in range(M + 1):
        while r < len(skeleton) and row_vertex[r] == v:
            row_position[r] = pos
            pos, r = pos + 1, r + 1
        if v < M:
            x_position[v * N1:(v + 1) * N1] = np.arange(pos, pos + N1)
            pos += N1
    assert r == len(skeleton)
    size = pos
    P, Q, B, Fi = [], [], [], []          # entries (p, q, base, factor index)
    hk = np.arange(k, N1)
    a_idx, b_idx = np.meshgrid(hk, hk, indexing="ij")
    for i in range(M):
        P.append(x_position[i * N1 + a_idx.ravel()])
        Q.append(x_position[i * N1 + b_idx.ravel()])
        B.append(2.0 * H[a_idx.ravel(), b_idx.ravel()])
        Fi.append(np.zeros(a_idx.size, int))
    cont_segment, cont_order = [], []

    def add(p, q, base, fi):              # an A entry and its transpose
        P.extend([p, q])
        Q.extend([q, p])
        B.extend([base, base])
        Fi.extend([fi, fi])

    for r, (kind, i, j) in enumerate(skeleton):
        p = np.full(1, row_position[r])
        if kind == "start":
            add(p, x_position[i * N1 + j:i * N1 + j + 1], fall[j, j:j + 1], np.zeros(1, int))
        else:
            mm = np.arange(j, N1)
            add(np.full(mm.size, row_position[r]), x_position[i * N1 + mm], fall[j, mm],
                np.zeros(mm.size, int))
            if kind == "cont":
                add(p, x_position[(i + 1) * N1 + j:(i + 1) * N1 + j + 1], -fall[j, j:j + 1],
                    np.full(1, 1 + len(cont_segment)))
                cont_segment.append(i)
                cont_order.append(j)
    P, Q = np.concatenate(P), np.concatenate(Q)
    B, Fi = np.concatenate(B), np.concatenate(Fi)
    kl = int(np.max(np.abs(P - Q)))
    ab_shape = (3 * kl + 1, size)
    flat = (2 * kl + P - Q) * size + Q    # LAPACK gb storage: ab[kl + ku + p - q, q]
    for a in (flat, B, Fi):
        a.setflags(write=False)
    return _KKTStructure(size, kl, ab_shape, ab_shape[0] * size, flat, B, Fi, x_position,
                         row_position, np.array(cont_segment, dtype=np.intp),
                         np.array(cont_order, dtype=float))


@functools.lru_cache(maxsize=64)
def _hermite_matrices(k, c):
    """Two-point Hermite matrices of a degree-(2c+1) segment on s in [0, 1],
    computed in exact rational arithmetic.

    ``B`` maps the scaled coefficients a to the end derivatives
    ``e = [p^(j)(0), j = 0..c; p^(j)(1), j = 0..c] = B a`` (invertible);
    returns ``Binv = B^-1`` and ``G = Binv^T H_unit Binv`` (the unit-duration
    cost in end derivatives, cost = e^T G e), as read-only floats.
    """
    from fractions import Fraction
    N1 = 2 * c + 2
    fall = [[Fraction(int(_falling(m, j))) for m in range(N1)] for j in range(N1)]
    B = [[fall[j][m] if m == j else Fraction(0) for m in range(N1)] for j in range(c + 1)] + \
        [[fall[j][m] for m in range(N1)] for j in range(c + 1)]
    # Gauss-Jordan on [B | I]
    aug = [row[:] + [Fraction(int(i == r)) for i in range(N1)] for r, row in enumerate(B)]
    for col in range(N1):
        piv = next(r for r in range(col, N1) if aug[r][col] != 0)
        aug[col], aug[piv] = aug[piv], aug[col]
        p = aug[col][col]
        aug[col] = [v / p for v in aug[col]]
        for r in range(N1):
            if r != col and aug[r][col] != 0:
                f = aug[r][col]
                aug[r] = [a - f * b for a, b in zip(aug[r], aug[col])]
    Binv = [row[N1:] for row in aug]
    H = [[fall[k][a] * fall[k][b] / (a + b - 2 * k + 1) if a >= k and b >= k else Fraction(0)
          for b in range(N1)] for a in range(N1)]
    HB = [[sum(H[a][q] * Binv[q][b] for q in range(N1)) for b in range(N1)] for a in range(N1)]
    G = [[sum(Binv[q][a] * HB[q][b] for q in range(N1)) for b in range(N1)] for a in range(N1)]
    Binv_f = np.array([[float(v) for v in row] for row in Binv])
    G_f = np.array([[float(v) for v in row] for row in G])
    Binv_f.setflags(write=False)
    G_f.setflags(write=False)
    return Binv_f, G_f


@dataclass(frozen=True)
class _HermiteStructure:
    """Index pattern of the reduced free/fixed-derivative form (see
    `_hermite_structure`)."""

    nv: int                    # derivatives per vertex, c + 1
    G: np.ndarray              # (2nv, 2nv) unit cost in end derivatives
    Binv: np.ndarray           # (2nv, 2nv) end derivatives -> scaled coefficients
    orders: np.ndarray         # (2nv,) derivative order of each end-derivative slot
    vertex_of: np.ndarray      # vertex of each unknown w (global index v nv + j)
    order_of: np.ndarray       # its order j
    block: np.ndarray          # (M, 2nv) global unknowns of segment i
    free: np.ndarray           # global indices of the free unknowns
    n_free: int
    band_source: np.ndarray    # flat indices into the (M, 2nv, 2nv) segment blocks ...
    band_target: np.ndarray    # ... summed into the flat lower band storage of R_PP
    band_shape: tuple
    band_size: int
    band_column: np.ndarray    # (kd + 1, n_free): row index i = j + r of band entry (r, j)
    row_lambda: np.ndarray     # per constraint row: flat index into (M, 2nv) multipliers
    fixed_rows: np.ndarray     # the "start" and "end" rows ...
    fixed_w: np.ndarray        # ... and the unknown each fixes


def hermite_structure(problem):
    """The (cached, read-only) pattern of the reduced free/fixed-derivative form
    of ``problem`` (a `PolynomialOptimization` with degree = 2 continuity + 1):
    the Hermite matrices ``Binv`` and ``G``, each segment's vertex-derivative
    unknowns (``block``), the free ones (``free``) and the rows that fix the
    others (``fixed_rows`` -> ``fixed_w``); see `_hermite_structure`."""
    return _hermite_structure(problem.k, problem.continuity, problem.n_segments,
                              problem._skeleton)


@functools.lru_cache(maxsize=256)
def _hermite_structure(k, c, M, skeleton):
    """Cached pattern of the reduced form for a row skeleton (which
    derivatives are fixed at which vertex; see `_kkt_structure`).

    The unknowns are the derivatives ``0..c`` of every vertex; a segment's
    cost couples only its two vertices, so the Hessian over the free
    derivatives is banded (half-bandwidth < 2 (c + 1)) and positive definite
    for a well-posed problem: one banded Cholesky (``dpbsv``) gives
    ``d_P = -R_PP^-1 R_PF d_F`` (Richter et al.), and every segment follows
    from its end derivatives.
    """
    Binv, G = _hermite_matrices(k, c)
    nv, n2 = c + 1, 2 * c + 2
    n_w = (M + 1) * nv
    fixed = np.zeros(n_w, dtype=bool)
    row_lambda = np.empty(len(skeleton), dtype=np.intp)
    fixed_rows, fixed_w = [], []
    for r, (kind, i, j) in enumerate(skeleton):
        if kind == "start":
            fixed_rows.append(r)
            fixed_w.append(i * nv + j)
            row_lambda[r] = i * n2 + j
        else:
            if kind == "end":
                fixed_rows.append(r)
                fixed_w.append((i + 1) * nv + j)
            row_lambda[r] = i * n2 + nv + j
    fixed[fixed_w] = True
    free = np.flatnonzero(~fixed)
    cidx = np.full(n_w, -1)
    cidx[free] = np.arange(free.size)
    block = np.arange(M)[:, None] * nv + np.arange(n2)[None, :]
    # lower band of R_PP: (p, q) free with cp >= cq, from every segment block
    i_, a_, b_ = np.meshgrid(np.arange(M), np.arange(n2), np.arange(n2), indexing="ij")
    cp, cq = cidx[block[i_, a_]], cidx[block[i_, b_]]
    keep = (cp >= 0) & (cq >= 0) & (cp >= cq)
    kd = int(np.max(cp[keep] - cq[keep])) if keep.any() else 0
    band_shape = (kd + 1, free.size)
    source = ((i_ * n2 + a_) * n2 + b_)[keep]
    target = (cp - cq)[keep] * free.size + cq[keep]
    band_column = np.minimum(np.arange(kd + 1)[:, None] + np.arange(free.size)[None, :],
                             max(free.size - 1, 0))
    orders = np.concatenate([np.arange(nv), np.arange(nv)]).astype(float)
    arrays = dict(orders=orders, vertex_of=np.repeat(np.arange(M + 1), nv),
                  order_of=np.tile(np.arange(nv), M + 1).astype(float), block=block, free=free,
                  band_source=source, band_target=target, row_lambda=row_lambda,
                  fixed_rows=np.array(fixed_rows, dtype=np.intp),
                  fixed_w=np.array(fixed_w, dtype=np.intp), band_column=band_column)
    for a in arrays.values():
        a.setflags(write=False)
    return _HermiteStructure(nv=nv, G=G, Binv=Binv, n_free=int(free.size), band_shape=band_shape,
                             band_size=band_shape[0] * band_shape[1], **arrays)


def _falling(m, j):
    """m! / (m - j)! (0 if j > m)."""
    if j > m:
        return 0.0
    out = 1.0
    for q in range(m - j + 1, m + 1):
        out *= q
    return out
