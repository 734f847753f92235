"""Compiled (numba) kernels of the discrete control laws' per-step arithmetic.

The readable definitions stay where they are documented: the regulation error
in `cmd_drake.control.regulation`, the TVLQR error state (7.2.1) in
`cmd_drake.control.tvlqr`.  Those functions call these kernels, so there is
one implementation; the controllers' updates (`cmd_drake.systems.lqr`,
`cmd_drake.systems.tvlqr`) call the fused ``*_torques`` kernels, one call per
control step instead of a dozen small numpy operations (benchmarks/BENCHMARKS.md,
"Speed of the ground-truth and controller loops").  Same floating-point
operations in the same order as the Python they replaced, except the gain
products, which are summed left to right here (BLAS may order them otherwise:
differences of a few ulp).
"""

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def wrap(a):
    """``a`` wrapped into ``[-pi, pi)`` (Python's float ``%``)."""
    return (a + math.pi) % TWO_PI - math.pi


@njit(cache=True)
def regulation_error(x, x_ref):
    """The LQR / MPC error (8) of ``x`` against ``x_ref`` (`regulation.regulation_error`;
    ``x_ref = 0`` is the upright origin, bit for bit)."""
    X, Y, phi, th, vx, vy, dphi, dth = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
    dx, dy, d = X - x_ref[0], Y - x_ref[1], phi - x_ref[2]
    cd, sd = math.cos(d), math.sin(d)
    vxr, vyr = x_ref[4], x_ref[5]
    e = np.empty(8)
    c, s = math.cos(phi), math.sin(phi)
    e[0] = c * dx + s * dy
    e[1] = -s * dx + c * dy
    e[2] = wrap(d)
    e[3] = th - x_ref[3]
    e[4] = vx - (cd * vxr + sd * vyr)
    e[5] = vy - (-sd * vxr + cd * vyr)
    e[6] = dphi - x_ref[6]
    e[7] = dth - x_ref[7]
    return e


@njit(cache=True)
def saturated_affine(tau0, sign, K, e, limit):
    """``clip(tau0 + sign K e, -limit, limit)`` per wheel (``sign = +-1``), the
    products summed left to right; NaN passes through as with ``np.clip``."""
    tau = np.empty(K.shape[0])
    saturated_affine_into(tau0, sign, K, e, limit, tau)
    return tau


@njit(cache=True)
def saturated_affine_into(tau0, sign, K, e, limit, tau):
    """`saturated_affine` written into ``tau``."""
    n, m = K.shape
    for i in range(n):
        acc = 0.0
        for j in range(m):
            acc += K[i, j] * e[j]
        t = tau0[i] + sign * acc
        if t > limit:
            t = limit
        elif t < -limit:
            t = -limit
        tau[i] = t


@njit(cache=True)
def lqr_torques(x, x_ref, K, tau_ff, limit, tau):
    """``sat(tau_ff - K e(x, x_ref))`` of `LqrBalanceController`, written into ``tau``
    (a caller's buffer: no returned array to box)."""
    saturated_affine_into(tau_ff, -1.0, K, regulation_error(x, x_ref), limit, tau)


@njit(cache=True)
def tracking_error(x, x_r, integral):
    """The TVLQR error state (11) of (7.2.1) (`tvlqr.tracking_error`)."""
    c, s = math.cos(x[2]), math.sin(x[2])
    dx, dy = x_r[0] - x[0], x_r[1] - x[1]
    e = np.empty(11)
    e[0] = c * integral[0] + s * integral[1]
    e[1] = -s * integral[0] + c * integral[1]
    e[2] = integral[2]
    e[3] = c * dx + s * dy
    e[4] = -s * dx + c * dy
    e[5] = wrap(x_r[2] - x[2])
    for i in range(5):
        e[6 + i] = x_r[3 + i] - x[3 + i]
    return e


@njit(cache=True)
def tvlqr_step_into(x, x_r, tau_ff, integral, K, limit, period, tau, nxt):
    """`tvlqr_step` written into ``tau`` and ``nxt`` (``nxt`` may be
    ``integral``: read before it is written)."""
    saturated_affine_into(tau_ff, 1.0, K, tracking_error(x, x_r, integral), limit, tau)
    i0 = integral[0] + period * (x_r[0] - x[0])
    i1 = integral[1] + period * (x_r[1] - x[1])
    i2 = integral[2] + period * wrap(x_r[2] - x[2])
    nxt[0], nxt[1], nxt[2] = i0, i1, i2


@njit(cache=True)
def gain_index(t, t0, period, last):
    """The TVLQR gain's index at time ``t``: ``round((t - t0) / period)``
    (half to even, as Python's ``round``) clamped to ``[0, last]``."""
    k = int(round((t - t0) / period))
    return 0 if k < 0 else (last if k > last else k)


@njit(cache=True)
def tvlqr_update(x, x_r, tau_ff, integral, K, t, t0, period, limit, tau, nxt):
    """`TvlqrController`'s update: the gain ``K[gain_index(t)]`` of the gains
    ``K`` (N, n_w, 11) on the grid ``t0 + k period``, then `tvlqr_step_into`."""
    tvlqr_step_into(x, x_r, tau_ff, integral, K[gain_index(t, t0, period, K.shape[0] - 1)],
                    limit, period, tau, nxt)


@njit(cache=True)
def tvlqr_step(x, x_r, tau_ff, integral, K, limit, period):
    """One TVLQR update: ``(sat(tau_ff + K e), integral + period (x_r - x, y_r - y,
    wrap(phi_r - phi)))`` (`TvlqrController`)."""
    tau = saturated_affine(tau_ff, 1.0, K, tracking_error(x, x_r, integral), limit)
    nxt = np.empty(3)
    nxt[0] = integral[0] + period * (x_r[0] - x[0])
    nxt[1] = integral[1] + period * (x_r[1] - x[1])
    nxt[2] = integral[2] + period * wrap(x_r[2] - x[2])
    return tau, nxt
