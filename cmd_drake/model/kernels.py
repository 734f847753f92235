"""Compiled (numba) kernels of the float dynamics: the Simulator's hot path.

`CmdModel` keeps the readable, scalar-generic equations; these kernels are
the float arithmetic it runs per call, compiled once with ``@njit(cache=True)``
(the machine code is cached next to this file in ``__pycache__``, so only the
first use on a machine compiles: docs/api/guide/simulation.md).  They take the model's
constants packed into one float array (`CmdModel.kernel_constants`) and plain
float arrays, and perform the same floating-point operations in the same order
as the readable Python code (a test compares the bits of `dv_scalar`).  The
Simulator calls the derivative 1,500 times per simulated second under
fixed-step RK3 at 2 ms; the costs are in benchmarks/BENCHMARKS.md ("Speed of
the ground-truth and controller loops").
"""

import math

import numpy as np
from numba import njit

from cmd_drake.model.disturbance import generalized_push, is_zero
from cmd_drake.model.motors import compensated_command, motor_torques

#: The disturbance of a plant without a push (`cmd_drake.model.disturbance`).
NO_PUSH = np.zeros(4)

#: Indices into the constant array of `CmdModel.kernel_constants`.
MPHP, M_T, MW_SUM_L, J_S2, MGH, MA, MB, MC, MD, ME, MK, MJ0 = range(12)
N_CONSTANTS = 12


@njit(cache=True)
def dv_scalar(k, s, c, vx, vy, w, dth, r0, r1, r2, r3):
    """dv from ``r = F v + B tau`` for ``s, c = sin, cos(theta_p)``
    (`CmdModel._dv_scalar` documents the block elimination)."""
    mphp = k[MPHP]
    hs, hc = mphp * s, mphp * c
    m_t, mw_sum_l, J_s2 = k[M_T], k[MW_SUM_L], k[J_S2]
    # mu = M_b v; the theta-dependence M_b' dth v - 1/2 e4 v^T M_b' v
    mu_x = m_t * vx + hs * w
    mu_y = m_t * vy + mw_sum_l * w - hc * dth
    ds = 2.0 * J_s2 * s * c
    r0 = r0 - (hc * w * dth - w * mu_y)
    r1 = r1 - (hs * dth * dth + w * mu_x)
    r2 = r2 - ((hc * vx + ds * w) * dth + vx * mu_y - vy * mu_x)
    r3 = r3 - (-(hc * vx * w + 0.5 * ds * w * w) - k[MGH] * s)
    a, b, c0, d, e, kk, J0 = k[MA], k[MB], k[MC], k[MD], k[ME], k[MK], k[MJ0]
    cc = c0 + hs
    ff = -hc
    J = J0 + J_s2 * s * s
    d2 = d - ff * ff / kk
    r1b = r1 - ff * r3 / kk
    A00 = d2 * J - e * e
    A01 = cc * e - b * J
    A02 = b * e - cc * d2
    A11 = a * J - cc * cc
    A12 = b * cc - a * e
    A22 = a * d2 - b * b
    det = a * A00 + b * A01 + cc * A02
    dvx = (A00 * r0 + A01 * r1b + A02 * r2) / det
    dvy = (A01 * r0 + A11 * r1b + A12 * r2) / det
    ddphi = (A02 * r0 + A12 * r1b + A22 * r2) / det
    return dvx, dvy, ddphi, (r3 - ff * dvy) / kk


def pack(constants, F, B, A):
    """One float array ``[constants (12), F (4x4), B (4 x n), A (n x 4)]``, row-major:
    the argument of `plant_derivative` (one array converts faster than four)."""
    return np.ascontiguousarray(np.concatenate(
        [constants, np.ravel(F), np.ravel(B), np.ravel(A)]), dtype=float)


@njit(cache=True)
def plant_derivative(state, tau, packed, wheel_angles, out):
    """d/dt of ``state = [p, v(, theta_1..n)]`` under the torques ``tau``
    (`CmdModel.plant_derivative`), written into ``out``: the kinematics,
    `dv_scalar` of ``F v + B tau`` and, with ``wheel_angles``, the wheel rates
    ``A v``.  ``packed`` is `pack` of the model's arrays.  Writing into a
    caller's buffer saves the boxing of a returned array."""
    plant_derivative_pushed(state, tau, NO_PUSH, packed, wheel_angles, out)


@njit(cache=True)
def forward_rhs(packed, tau, d, th, vx, vy, w, dth):
    """The right-hand side ``F v + B tau + Q(theta_p, d)`` of the forward
    dynamics (3.2.34 with the push of `cmd_drake.model.disturbance`), from the
    model's `CmdModel.kernel_pack` ``packed``: what the plant's derivative and
    the accelerometer's specific force both solve ``M dv = r - C v - G`` with
    (a zero ``d`` adds nothing: bit for bit the unpushed sum)."""
    n = tau.shape[0]
    F = packed[N_CONSTANTS:N_CONSTANTS + 16]
    B = packed[N_CONSTANTS + 16:N_CONSTANTS + 16 + 4 * n]
    r = np.empty(4)
    for i in range(4):
        acc = F[4 * i] * vx + F[4 * i + 1] * vy + F[4 * i + 2] * w + F[4 * i + 3] * dth
        bt = 0.0
        for j in range(n):
            bt += B[n * i + j] * tau[j]
        r[i] = acc + bt
    if not is_zero(d):
        q = np.empty(4)
        generalized_push(th, d, q)
        for i in range(4):
            r[i] = r[i] + q[i]
    return r


@njit(cache=True)
def plant_derivative_pushed(state, tau, d, packed, wheel_angles, out):
    """`plant_derivative` with the push ``d = (f_x, f_y, h, tau_z)`` on the
    body: ``F v + B tau + Q(theta_p, d)`` (`cmd_drake.model.disturbance`;
    a zero ``d`` adds nothing, so the result is bit for bit the unpushed one)."""
    n = tau.shape[0]
    k = packed[:N_CONSTANTS]
    A = packed[N_CONSTANTS + 16 + 4 * n:N_CONSTANTS + 16 + 8 * n]
    phi, th = state[2], state[3]
    vx, vy, w, dth = state[4], state[5], state[6], state[7]
    r = forward_rhs(packed, tau, d, th, vx, vy, w, dth)
    dvx, dvy, ddphi, ddth = dv_scalar(k, math.sin(th), math.cos(th), vx, vy, w, dth,
                                      r[0], r[1], r[2], r[3])
    cp, sp = math.cos(phi), math.sin(phi)
    out[0] = cp * vx - sp * vy
    out[1] = sp * vx + cp * vy
    out[2] = w
    out[3] = dth
    out[4] = dvx
    out[5] = dvy
    out[6] = ddphi
    out[7] = ddth
    if wheel_angles:
        for i in range(n):
            out[8 + i] = (A[4 * i] * vx + A[4 * i + 1] * vy + A[4 * i + 2] * w
                          + A[4 * i + 3] * dth)


# ----------------------------------------------------------------------------
# the discrete-time plant (`cmd_drake.systems.discrete_plant`)
# ----------------------------------------------------------------------------
@njit(cache=True)
def _stage_torques(y, u, mode, motors, comp, tau, cmd):
    """The torques on the plant at the stage state ``y``: ``u`` (mode 0), the
    wheel motors of the command ``u`` (1), or of its compensation (2)."""
    n = u.shape[0]
    if mode == 0:
        for i in range(n):
            tau[i] = u[i]
    elif mode == 1:
        motor_torques(u, y[:8], y[8:8 + n], motors, tau)
    else:
        compensated_command(u, y[:8], y[8:8 + n], comp, cmd)
        motor_torques(cmd, y[:8], y[8:8 + n], motors, tau)


@njit(cache=True)
def plant_step(held, t, u, d, x0, packed, max_step, mode, motors, comp, out):
    """The discrete plant's state at ``t`` into ``out``
    (`cmd_drake.systems.discrete_plant`): from ``held = [x (8), theta (n),
    (applied torques (n),) t_k, started]`` (``started`` 0: the default
    ``x0 = [x, theta]`` at ``t``), integrated over ``t - t_k`` by Drake's
    ``RungeKutta3Integrator`` step (stages ``x0 + h/2 k0``, ``x0 + (-h k0 + 2h
    k_a)``; ``x1 = x0 + ((h/6 k0 + 4 h/6 k_a) + h/6 k_b)``, summed in that order
    as a diagram's continuous state does, ``VectorBase::DoPlusEqScaled``) in
    equal steps of at most ``max_step``, the torques of ``_stage_torques`` at
    every stage, and the push ``d`` (`plant_derivative_pushed`, held over
    the tick).  ``out``: ``[x, theta, (applied torques at t,) t, 1]``."""
    n = u.shape[0]
    m = 8 + n
    y = np.empty(m)
    if held[held.shape[0] - 1] == 0.0:
        for i in range(m):
            y[i] = x0[i]
        total = 0.0
    else:
        for i in range(m):
            y[i] = held[i]
        total = t - held[held.shape[0] - 2]
    tau = np.empty(n)
    cmd = np.empty(n)
    if total > 0.0:
        steps = int(math.ceil(total / max_step * (1.0 - 1e-12)))
        if steps < 1:
            steps = 1
        h = total / steps
        k0 = np.empty(m)
        ka = np.empty(m)
        kb = np.empty(m)
        ys = np.empty(m)
        for _ in range(steps):
            _stage_torques(y, u, mode, motors, comp, tau, cmd)
            plant_derivative_pushed(y, tau, d, packed, True, k0)
            h2 = h / 2
            for i in range(m):
                ys[i] = y[i] + h2 * k0[i]
            _stage_torques(ys, u, mode, motors, comp, tau, cmd)
            plant_derivative_pushed(ys, tau, d, packed, True, ka)
            for i in range(m):
                ys[i] = y[i] + (k0[i] * -h + ka[i] * (2 * h))
            _stage_torques(ys, u, mode, motors, comp, tau, cmd)
            plant_derivative_pushed(ys, tau, d, packed, True, kb)
            h6 = h / 6.0
            for i in range(m):
                y[i] = y[i] + ((k0[i] * h6 + ka[i] * (4 * h6)) + kb[i] * h6)
    for i in range(m):
        out[i] = y[i]
    j = m
    if mode != 0:
        _stage_torques(y, u, mode, motors, comp, tau, cmd)
        for i in range(n):
            out[m + i] = tau[i]
        j = m + n
    out[j] = t
    out[j + 1] = 1.0
