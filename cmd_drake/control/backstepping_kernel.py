"""The backstepping controllers' per-update arithmetic, compiled (numba).

One control update of `cmd_drake.control.backstepping_law.BacksteppingLaw` is the
PFL torques (5.1.4), the velocity laws (5.3.14-16 or the rebuilt 5.4.13-15)
and the position law (5.5.3-7), their Lyapunov functions and the Euler
substeps over the period with step halving at the barriers.  The readable
definitions are the functions of `cmd_drake.control.backstepping_laws`,
`cmd_drake.control.inertial_velocity_law` and `cmd_drake.control.pfl` (with
`SteadyStateModel` for f_ss); this module evaluates the same formulas in
scalars, in the same order, so that one update is one compiled call instead
of many small numpy operations (its cost: benchmarks/BENCHMARKS.md, "Speed of
the ground-truth and controller loops").  tests/test_backstepping_kernel.py
compares it with those functions (1e-12).  Only the small linear solves and dot
products round differently (Gaussian elimination with partial pivoting here,
LAPACK / BLAS there).

Errors are returned as status codes (`OK`, `LEFT_CONSTRAINTS`); the caller
raises the documented DomainError.  The exact steady-lean search (bracketing,
uniqueness check) stays in Python (`SteadyStateModel.lean`); `newton_lean` is
its Newton fast path.
"""

import math

import numpy as np
from numba import njit

#: Below this |theta_pr - theta_ss| the lean ratio uses its limit f_ss' (5.3.22).
LIMIT_TOL = 1e-7

BODY, INERTIAL, POSITION = 0, 1, 2
OK, LEFT_CONSTRAINTS = 0, 1

# Layout of the parameter vector `pack_parameters` builds (`law_parameters`).
# Velocity-law gains, in the dataclasses' field order (body: w1_max at A_MAX,
# inertial: vxf_max there):
KV, KDPHI, KR, KW1, KW2, TH_MAX, A_MAX, W2_MAX, KS_TH, KS_DTH = range(10)
# position gains:
K_VR, K_P, K_DPHIR, K_PHI, V_MAX, DPHI_MAX, K_SLOW = range(10, 17)
# inner loop, mode and the rest:
K_THETA, K_DTHETA, MODE, RATE_AT_SS, PERIOD, TORQUE_LIMIT, MAX_SUBSTEPS, R_W = range(17, 25)
N_PARAMETERS = 25


def law_parameters(mode, gains, position_gains, inner, rate_at, period, torque_limit,
                   max_substeps, r_w):
    """The float parameter vector of the kernels (layout above)."""
    from dataclasses import fields
    p = np.zeros(N_PARAMETERS)
    p[KV:KS_DTH + 1] = [float(getattr(gains, f.name)) for f in fields(gains)]
    if position_gains is not None:
        p[K_VR:K_SLOW + 1] = [float(getattr(position_gains, f.name))
                              for f in fields(position_gains)]
    p[K_THETA], p[K_DTHETA] = inner.K_theta_p, inner.K_dtheta_p
    p[MODE] = {"body_velocity": BODY, "inertial_velocity": INERTIAL, "position": POSITION}[mode]
    p[RATE_AT_SS] = 1.0 if rate_at == "theta_ss" else 0.0
    p[PERIOD], p[TORQUE_LIMIT], p[MAX_SUBSTEPS], p[R_W] = period, torque_limit, max_substeps, r_w
    return p


# ---------------------------------------------------------------------- small helpers
@njit(cache=True)
def _basis(theta):
    s, c = math.sin(theta), math.cos(theta)
    b = np.array([1.0, c, s, s * s, s * c])
    db = np.array([0.0, -s, c, 2 * s * c, c * c - s * s])
    return b, db


@njit(cache=True)
def _dot(a, b):
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@njit(cache=True)
def _solve(A, B):
    """A^-1 B by Gaussian elimination with partial pivoting (A, B copied)."""
    n = A.shape[0]
    m = B.shape[1]
    a = A.copy()
    b = B.copy()
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
            for j in range(m):
                b[k, j], b[p, j] = b[p, j], b[k, j]
        for i in range(k + 1, n):
            f = a[i, k] / a[k, k]
            for j in range(k + 1, n):
                a[i, j] -= f * a[k, j]
            for j in range(m):
                b[i, j] -= f * b[k, j]
    for k in range(n - 1, -1, -1):
        for j in range(m):
            acc = b[k, j]
            for i in range(k + 1, n):
                acc -= a[k, i] * b[i, j]
            b[k, j] = acc / a[k, k]
    return b


# ---------------------------------------------------------------------- f_ss (SteadyStateModel)
@njit(cache=True)
def numerator(C, x):
    """c_n (5) at the velocities of x: ``monomials(vx, vy, dphi) @ C``."""
    vx, vy, r = x[4], x[5], x[6]
    m = np.array([1.0, vx, vy, r, vx * vx, vy * vy, r * r, vx * vy, vx * r, vy * r])
    out = np.zeros(C.shape[1])
    for j in range(C.shape[1]):
        acc = 0.0
        for i in range(10):
            acc += m[i] * C[i, j]
        out[j] = acc
    return out


@njit(cache=True)
def f_ss(c_n, c_d, theta):
    """The steady-state lean ratio ``f_ss(theta)`` from its coefficients ``c_n``, ``c_d``."""
    b, _ = _basis(theta)
    return _dot(c_n, b) / _dot(c_d, b)


@njit(cache=True)
def df_dtheta(c_n, c_d, theta):
    """``d f_ss / d theta`` (the quotient rule on `f_ss`)."""
    b, db = _basis(theta)
    n, d = _dot(c_n, b), _dot(c_d, b)
    return (_dot(c_n, db) * d - n * _dot(c_d, db)) / (d * d)


@njit(cache=True)
def lean_rate(C, c_n, c_d, x, w0, w1, theta, dvy_rate, target_rate):
    """`SteadyStateModel.lean_rate`: d theta_ss / dt at ``theta``."""
    b, _ = _basis(theta)
    vx, vy, r = x[4], x[5], x[6]
    Cb = np.zeros(10)
    for i in range(10):
        Cb[i] = _dot(C[i], b)
    den = _dot(c_d, b)
    # d monomials / d (vx, vy, dphi), the rows of `_monomial_gradient`
    g0 = (Cb[1] + 2 * vx * Cb[4] + vy * Cb[7] + r * Cb[8]) / den
    g1 = (Cb[2] + 2 * vy * Cb[5] + vx * Cb[7] + r * Cb[9]) / den
    g2 = (Cb[3] + 2 * r * Cb[6] + vx * Cb[8] + vy * Cb[9]) / den
    return (target_rate - (g0 * w0 + g1 * dvy_rate + g2 * w1)) / df_dtheta(c_n, c_d, theta)


@njit(cache=True)
def newton_lean(C, c_d, x, dvy, guess, bound):
    """Newton's method on ``G = N - dvy D`` from ``guess`` (`SteadyStateModel.lean`):
    ``(converged, theta)``."""
    G = numerator(C, x) - dvy * c_d
    t = guess
    for _ in range(8):
        b, db = _basis(t)
        dG = _dot(G, db)
        if dG == 0.0:
            break
        step = _dot(G, b) / dG
        t -= step
        if abs(t) > bound:
            break
        if abs(step) < 1e-13:
            return True, t
    return False, t


@njit(cache=True)
def state_ok(x, max_lean):
    """x finite and |theta_p| below the PFL's ``max_lean`` (`check_state`)."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
    return abs(x[3]) < max_lean


# ---------------------------------------------------------------------- PFL (5.1)
@njit(cache=True)
def _mass(Mc, theta):
    b, _ = _basis(theta)
    M = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(5):
                acc += b[k] * Mc[k, i, j]
            M[i, j] = acc
    return M


@njit(cache=True)
def _bias_minus_friction(kc, F, x):
    """``C v + G - F v`` (the terms `cmd_drake.model.kernels.dv_scalar` subtracts)."""
    th, vx, vy, w, dth = x[3], x[4], x[5], x[6], x[7]
    s, c = math.sin(th), math.cos(th)
    mphp, m_t, mw_sum_l, J_s2, mgh = kc[0], kc[1], kc[2], kc[3], kc[4]
    hs, hc = mphp * s, mphp * c
    mu_x = m_t * vx + hs * w
    mu_y = m_t * vy + mw_sum_l * w - hc * dth
    ds = 2.0 * J_s2 * s * c
    h = np.empty(4)
    h[0] = hc * w * dth - w * mu_y
    h[1] = hs * dth * dth + w * mu_x
    h[2] = (hc * vx + ds * w) * dth + vx * mu_y - vy * mu_x
    h[3] = -(hc * vx * w + 0.5 * ds * w * w) - mgh * s
    for i in range(4):
        h[i] -= F[i, 0] * vx + F[i, 1] * vy + F[i, 2] * w + F[i, 3] * dth
    return h


@njit(cache=True)
def pfl_torques(x, w0, w1, w2, Mc, kc, F, B_hat, L_pinv):
    """`PartialFeedbackLinearization.torques`: w -> vin -> u = P^-1 vin -> Lambda^+ u."""
    M = _mass(Mc, x[3])
    h = _bias_minus_friction(kc, F, x)
    rhs = np.empty((4, 4))
    for i in range(4):
        rhs[i, 0] = -h[i]
        for j in range(3):
            rhs[i, 1 + j] = B_hat[i, j]
    X = _solve(M, rhs)  # [f(4:8) | g(4:8)]
    P = np.empty((3, 3))
    vin = np.empty((3, 1))
    rows = (0, 2, 3)
    wv = (w0, w1, w2)
    for a in range(3):
        r = rows[a]
        for j in range(3):
            P[a, j] = X[r, 1 + j]
        vin[a, 0] = wv[a] - X[r, 0]
    u = _solve(P, vin)
    n = L_pinv.shape[0]
    tau = np.empty(n)
    for i in range(n):
        tau[i] = L_pinv[i, 0] * u[0, 0] + L_pinv[i, 1] * u[1, 0] + L_pinv[i, 2] * u[2, 0]
    return tau


@njit(cache=True)
def lateral_acceleration(x, w0, w1, w2, Mc, kc, F, r_w):
    """`PartialFeedbackLinearization.lateral_acceleration` (5.3.2 by the unactuated row)."""
    M = _mass(Mc, x[3])
    h = _bias_minus_friction(kc, F, x)
    for i in range(4):
        h[i] += M[i, 0] * w0 + M[i, 2] * w1 + M[i, 3] * w2
    return -(-r_w * h[1] + h[3]) / (-r_w * M[1, 1] + M[3, 1])


# ---------------------------------------------------------------------- the laws
@njit(cache=True)
def _inner(p, x, theta_pr):
    return p[K_THETA] * (theta_pr - x[3]) - p[K_DTHETA] * x[7]


@njit(cache=True)
def rates(p, x, z, ref3, theta_ss, C, c_d, Mc, kc, F):
    """d/dt of the law state z (6) at the held x (`BacksteppingLaw.rates`)."""
    mode = int(p[MODE])
    out = np.zeros(6)
    w0, w1 = z[0], z[1]
    theta_pr = z[2]
    w2 = _inner(p, x, theta_pr)
    vx, vy, dphi, dtheta_p = x[4], x[5], x[6], x[7]
    c_n = numerator(C, x)
    T = p[TH_MAX] ** 2
    Q = T - theta_pr ** 2
    B = T - theta_ss * theta_pr
    th_rate = theta_ss if p[RATE_AT_SS] != 0.0 else theta_pr
    d = theta_pr - theta_ss
    slow = math.exp(-p[KS_TH] * abs(x[3] - theta_pr) - p[KS_DTH] * abs(dtheta_p))
    if mode == BODY:
        vxr, vyr, dphir = ref3[0], ref3[1], ref3[2]
        out[0] = -p[KW1] * w0 + p[KV] * (vxr - vx) * (p[A_MAX] ** 2 - w0 ** 2) ** 2
        out[1] = -p[KW2] * w1 + p[KDPHI] * (dphir - dphi) * (p[W2_MAX] ** 2 - w1 ** 2) ** 2
        dtheta_ss = lean_rate(C, c_n, c_d, x, w0, w1, th_rate, 0.0, 0.0)
        if abs(d) > LIMIT_TOL:
            ratio = f_ss(c_n, c_d, theta_pr) / d
        else:
            ratio = df_dtheta(c_n, c_d, theta_pr)
        law = (Q / B * dtheta_ss
               - p[KR] * d * B
               + Q ** 2 * ratio * p[KV] * (vyr - vy) / B)
        out[2] = slow * law
        return out
    if mode == POSITION:
        r0, r1, r2 = z[3], z[4], z[5]
    else:
        r0, r1, r2 = ref3[0], ref3[1], ref3[2]
    target = -vx * dphi
    cp, sp = math.cos(x[2]), math.sin(x[2])
    vxr, vyr = cp * r0 + sp * r1, -sp * r0 + cp * r1
    dphir = r2
    dvy = lateral_acceleration(x, w0, w1, w2, Mc, kc, F, p[R_W])
    u1 = w0 - vy * dphi
    du1 = -p[KW1] * u1 + p[KV] * (vxr - vx) * (p[A_MAX] ** 2 - u1 ** 2) ** 2
    out[0] = du1 + dvy * dphi + vy * w1
    out[1] = -p[KW2] * w1 + p[KDPHI] * (dphir - dphi) * (p[W2_MAX] ** 2 - w1 ** 2) ** 2
    dtheta_ss = lean_rate(C, c_n, c_d, x, w0, w1, th_rate, dvy, -(w0 * dphi + vx * w1))
    if abs(d) > LIMIT_TOL:
        ratio = (f_ss(c_n, c_d, theta_pr) - target) / d
    else:
        ratio = df_dtheta(c_n, c_d, theta_pr)
    out[2] = Q / B * dtheta_ss + slow * (-p[KR] * d * B + Q ** 2 * ratio * p[KV] * (vyr - vy) / B)
    if mode == POSITION:
        a, b_, c_ = position_law(p, x, z[3], z[4], z[5], ref3)
        out[3], out[4], out[5] = a, b_, c_
    return out


@njit(cache=True)
def position_law(p, x, dxr, dyr, dphir, pos_ref):
    """`backstepping_laws.position_law` (5.5.3-5.5.7) without the checks."""
    xr, yr, phir = pos_ref[0], pos_ref[1], pos_ref[2]
    sp2 = dxr ** 2 + dyr ** 2
    c, s = math.cos(x[2]), math.sin(x[2])
    dx = c * x[4] - s * x[5]
    dy = s * x[4] + c * x[5]
    bv = (p[V_MAX] ** 2 - sp2) ** 2
    ddxr = -p[K_VR] * dxr + bv * p[K_P] * (xr - x[0])
    ddyr = -p[K_VR] * dyr + bv * p[K_P] * (yr - x[1])
    ddphir = (-p[K_DPHIR] * dphir
              + (p[DPHI_MAX] ** 2 - dphir ** 2) ** 2 * p[K_PHI] * (phir - x[2]))
    return (ddxr * math.exp(-p[K_SLOW] * abs(dxr - dx)),
            ddyr * math.exp(-p[K_SLOW] * abs(dyr - dy)),
            ddphir * math.exp(-p[K_SLOW] * abs(dphir - x[6])))


@njit(cache=True)
def constrained(p, x, z):
    """`BacksteppingLaw.constrained`: the smallest barrier argument (> 0 inside)."""
    mode = int(p[MODE])
    if mode == BODY:
        m = p[A_MAX] - abs(z[0])
    else:
        m = p[A_MAX] - abs(z[0] - x[5] * x[6])
    m = min(m, p[W2_MAX] - abs(z[1]))
    m = min(m, p[TH_MAX] - abs(z[2]))
    if mode == POSITION:
        m = min(m, p[V_MAX] - math.hypot(z[3], z[4]))
        m = min(m, p[DPHI_MAX] - abs(z[5]))
    return m


@njit(cache=True)
def lyapunov(p, x, s, ref3, theta_ss):
    """(V, V_position) of `BacksteppingLaw.lyapunov` (5.3.11 / 5.4.7, 5.5.1)."""
    mode = int(p[MODE])
    w0, w1, theta_pr = s[0], s[1], s[2]
    T = p[TH_MAX] ** 2
    Q = T - theta_pr ** 2
    q2 = p[W2_MAX] ** 2 - w1 ** 2
    if mode == BODY:
        q1 = p[A_MAX] ** 2 - w0 ** 2
        if Q <= 0 or q1 <= 0 or q2 <= 0:
            return math.inf, 0.0
        V = ((theta_pr - theta_ss) ** 2 / (2 * Q)
             + 0.5 * p[KV] * ((ref3[0] - x[4]) ** 2 + (ref3[1] - x[5]) ** 2)
             + 0.5 * p[KDPHI] * (ref3[2] - x[6]) ** 2
             + w0 ** 2 / (2 * p[A_MAX] ** 2 * q1)
             + w1 ** 2 / (2 * p[W2_MAX] ** 2 * q2))
        return V, 0.0
    if mode == POSITION:
        r0, r1, r2 = s[3], s[4], s[5]
    else:
        r0, r1, r2 = ref3[0], ref3[1], ref3[2]
    u1 = w0 - x[5] * x[6]
    q1 = p[A_MAX] ** 2 - u1 ** 2
    if Q <= 0 or q1 <= 0 or q2 <= 0:
        V = math.inf
    else:
        c, sn = math.cos(x[2]), math.sin(x[2])
        dx = c * x[4] - sn * x[5]
        dy = sn * x[4] + c * x[5]
        V = ((theta_pr - theta_ss) ** 2 / (2 * Q)
             + 0.5 * p[KV] * ((r0 - dx) ** 2 + (r1 - dy) ** 2)
             + 0.5 * p[KDPHI] * (r2 - x[6]) ** 2
             + u1 ** 2 / (2 * p[A_MAX] ** 2 * q1)
             + w1 ** 2 / (2 * p[W2_MAX] ** 2 * q2))
    if mode != POSITION:
        return V, 0.0
    sp = r0 ** 2 + r1 ** 2
    qv, qp = p[V_MAX] ** 2 - sp, p[DPHI_MAX] ** 2 - r2 ** 2
    if qv <= 0 or qp <= 0:
        return V, math.inf
    Vp = (0.5 * p[K_P] * ((ref3[0] - x[0]) ** 2 + (ref3[1] - x[1]) ** 2)
          + 0.5 * p[K_PHI] * (ref3[2] - x[2]) ** 2
          + sp / (2 * p[V_MAX] ** 2 * qv) + r2 ** 2 / (2 * p[DPHI_MAX] ** 2 * qp))
    return V, Vp


@njit(cache=True)
def advance(p, x, s, ref3, theta_ss, dt, C, c_d, Mc, kc, F):
    """Euler over dt with step halving at the barriers (`BacksteppingLaw.advance`):
    ``(s_new, substeps, status)``."""
    n = 1
    max_substeps = int(p[MAX_SUBSTEPS])
    while n <= max_substeps:
        h = dt / n
        z = s.copy()
        ok = True
        for _ in range(n):
            z = z + h * rates(p, x, z, ref3, theta_ss, C, c_d, Mc, kc, F)
            if not constrained(p, x, z) > 0.0:
                ok = False
                break
        if ok:
            return z, n, OK
        n *= 2
    return s.copy(), n, LEFT_CONSTRAINTS


@njit(cache=True)
def step(p, x, s, ref3, theta_ss, C, c_d, Mc, kc, F, B_hat, L_pinv):
    """One control update (`BacksteppingLaw.step` after the checks and the steady
    lean): ``(tau, s_next, diagnostics, status)``."""
    w2 = _inner(p, x, s[2])
    tau = pfl_torques(x, s[0], s[1], w2, Mc, kc, F, B_hat, L_pinv)
    limit = p[TORQUE_LIMIT]
    for i in range(tau.shape[0]):
        if tau[i] > limit:
            tau[i] = limit
        elif tau[i] < -limit:
            tau[i] = -limit
    V, Vp = lyapunov(p, x, s, ref3, theta_ss)
    slow = math.exp(-p[KS_TH] * abs(x[3] - s[2]) - p[KS_DTH] * abs(x[7]))
    u1 = s[0] if int(p[MODE]) == BODY else s[0] - x[5] * x[6]
    s_next, n, status = advance(p, x, s, ref3, theta_ss, p[PERIOD], C, c_d, Mc, kc, F)
    diag = np.array([w2, theta_ss, V, Vp, slow, u1, float(n)])
    return tau, s_next, diag, status
