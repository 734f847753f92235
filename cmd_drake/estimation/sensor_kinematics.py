"""What the prototype's sensors measure (thesis 4.5), as pure functions.

The kinematics behind the simulated gyroscope and accelerometer
(`cmd_drake.systems.sensor_suite`) and the filter's model of the
accelerometer (`cmd_drake.estimation.ekf`):

Frames and signs
----------------
World W; yaw frame b = W rotated by ``phi`` about z (origin on the wheel axis
at (x, y)); pendulum frame p = b rotated by ``theta_p`` about ``b_x = p_x``:
``R_bp = Rx(theta_p)``, so ``p_z = (0, -sin theta_p, cos theta_p)`` in b
(positive ``theta_p`` leans the CoM toward -y, as in `CmdModel`).  The same
frame and signs are used by `cmd_drake.estimation.ekf_model`.

Gyroscope kinematics.  The pendulum's angular velocity is ``(dtheta_p, 0, dphi)``
in b; in p it is (4.6.6)

    Omega = R_bp^T (dtheta_p, 0, dphi) = (dtheta_p, sin(theta_p) dphi, cos(theta_p) dphi).

Accelerometer kinematics (`specific_force`).  With ``r`` the mounting point in
p relative to the b origin, ``omega = Omega`` above and the body-frame velocity
``v = (vx, vy, dphi, dtheta_p)``, the point's inertial acceleration in p is::

    a_O = R_bp^T (dvx - dphi vy, dvy + dphi vx, 0)     (origin; d/dt(R v) = R(dv + w x v))
    alpha = d/dt Omega = (ddtheta_p, cos(theta_p) dtheta_p dphi + sin(theta_p) ddphi,
                          -sin(theta_p) dtheta_p dphi + cos(theta_p) ddphi)
    a_r = a_O + alpha x r + omega x (omega x r)        (Euler + centripetal terms)

(``alpha`` is the inertial angular acceleration in p: differentiating the
p-components of omega adds ``omega x omega = 0``.)  The accelerometer measures
the specific force ``f = a_r - g_W`` with ``g_W = (0, 0, -g)``:

    f = a_r + g (0, sin theta_p, cos theta_p)        [m/s^2]

so **at rest upright it reads +g along p_z** (the convention of the EKF's
gravity rows).  ``dv`` comes from the plant state and the wheel torques
applied (`CmdModel.forward_dynamics`).

`specific_force_function` is the same computation with the forward dynamics
(3.2.36) fused in, written in scalars: the hot path of the sensors and the
filter, bit-identical to `specific_force` after `CmdModel.forward_dynamics`.
"""

import math

import numpy as np

from cmd_drake.model.disturbance import generalized_force
from cmd_drake.model.dynamics import CmdModel


def pendulum_rates(x) -> np.ndarray:
    """True angular velocity of the pendulum in the pendulum frame (4.6.6):
    ``(dtheta_p, sin(theta_p) dphi, cos(theta_p) dphi)`` from ``x = [p, v]``."""
    th, dphi, dth = x[3], x[6], x[7]
    return np.array([dth, math.sin(th) * dphi, math.cos(th) * dphi])


def specific_force(x, dv, position, g: float) -> np.ndarray:
    """Specific force at ``position`` (pendulum frame, m) in the pendulum frame.

    Parameters
    ----------
    x : array_like (8,)
        State ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
    dv : array_like (4,)
        ``(dvx, dvy, ddphi, ddtheta_p)`` (e.g. `CmdModel.forward_dynamics`).
    position : array_like (3,)
        Mounting point in p relative to the yaw frame's origin (m).
    g : float
        Gravitational acceleration (m/s^2).

    Returns
    -------
    ndarray (3,)
        ``f = a - g_W`` in p (module docstring); ``(0, 0, g)`` at rest upright.
    """
    th = x[3]
    vx, vy, dphi, dth = x[4], x[5], x[6], x[7]
    dvx, dvy, ddphi, ddth = dv[0], dv[1], dv[2], dv[3]
    s, c = math.sin(th), math.cos(th)
    rx, ry, rz = position[0], position[1], position[2]
    # origin acceleration in b, rotated into p, plus gravity's specific force
    ax_b = dvx - dphi * vy
    ay_b = dvy + dphi * vx
    fx, fy, fz = ax_b, c * ay_b + s * g, -s * ay_b + c * g
    w = (dth, s * dphi, c * dphi)
    al = (ddth, c * dth * dphi + s * ddphi, -s * dth * dphi + c * ddphi)
    # alpha x r
    fx += al[1] * rz - al[2] * ry
    fy += al[2] * rx - al[0] * rz
    fz += al[0] * ry - al[1] * rx
    # omega x (omega x r) = omega (omega . r) - r |omega|^2
    wr = w[0] * rx + w[1] * ry + w[2] * rz
    ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    fx += w[0] * wr - rx * ww
    fy += w[1] * wr - ry * ww
    fz += w[2] * wr - rz * ww
    return np.array([fx, fy, fz])


def point_position(x, position) -> np.ndarray:
    """World position of a point fixed in the pendulum frame (relative to the
    yaw frame's origin, whose height is taken as 0): ``(x, y, 0) + Rz(phi) Rx(theta_p) r``."""
    phi, th = x[2], x[3]
    r = np.asarray(position, dtype=float)
    cth, sth = math.cos(th), math.sin(th)
    rb = np.array([r[0], cth * r[1] - sth * r[2], sth * r[1] + cth * r[2]])
    cp, sp = math.cos(phi), math.sin(phi)
    return np.array([x[0] + cp * rb[0] - sp * rb[1], x[1] + sp * rb[0] + cp * rb[1], rb[2]])


def world_to_pendulum(phi, theta_p) -> np.ndarray:
    """``R_Wp^T = (Rz(phi) Rx(theta_p))^T``: rotates world vectors into p."""
    cp, sp = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta_p), math.sin(theta_p)
    Rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]])
    return (Rz @ Rx).T



def specific_force_function(model: CmdModel, position, g: float):
    """A fast ``f(x, tau) -> (fx, fy, fz)``: the specific force at
    ``position`` (pendulum frame, m) for the state ``x`` (8, list or array)
    under the wheel torques ``tau`` (n_w) and, optionally, a push ``d =
    (f_x, f_y, h, tau_z)`` on the body (third argument; None or zero: none),
    which adds its generalised force ``Q(theta_p, d)``
    (`cmd_drake.model.disturbance`) to the forward dynamics' right-hand side
    as the plant does.

    Exactly ``specific_force(x, model.forward_dynamics(x[:4], x[4:], tau),
    position, g)`` (3.2.36, 4.5.3) -- the same floating-point operations in
    the same order, so the same bits (a test checks it) -- written out in
    scalars with the model's constants bound once: the sensors' and the
    filter's hot path, about 3x cheaper than the two calls
    (benchmarks/BENCHMARKS.md).
    """
    m = model
    FB_F, FB_B = m.F, m.B
    dv_scalar = m._dv_scalar  # the model's own scalar dynamics (3.2.36)
    matvec = np.ndarray.__matmul__
    asarray = np.asarray
    rx, ry, rz = (float(v) for v in position)
    g = float(g)
    sin, cos = math.sin, math.cos

    def f(x, tau, d=None):
        v = asarray(x[4:8], dtype=float)
        r0, r1, r2, r3 = (matvec(FB_F, v) + matvec(FB_B, asarray(tau, dtype=float))).tolist()
        vx, vy, w, dth = v.tolist()
        th = float(x[3])
        if d is not None and not (d[0] == 0.0 and d[1] == 0.0 and d[3] == 0.0):
            q0, q1, q2, q3 = generalized_force(th, d).tolist()
            r0, r1, r2, r3 = r0 + q0, r1 + q1, r2 + q2, r3 + q3
        s, c = sin(th), cos(th)
        dvx, dvy, ddphi, ddth = dv_scalar(s, c, vx, vy, w, dth, r0, r1, r2, r3)
        # specific force (`specific_force`)
        ax_b = dvx - w * vy
        ay_b = dvy + w * vx
        fx, fy, fz = ax_b, c * ay_b + s * g, -s * ay_b + c * g
        w1, w2 = s * w, c * w
        al1, al2 = c * dth * w + s * ddphi, -s * dth * w + c * ddphi
        fx += al1 * rz - al2 * ry
        fy += al2 * rx - ddth * rz
        fz += ddth * ry - al1 * rx
        wr = dth * rx + w1 * ry + w2 * rz
        ww = dth * dth + w1 * w1 + w2 * w2
        fx += dth * wr - rx * ww
        fy += w1 * wr - ry * ww
        fz += w2 * wr - rz * ww
        return fx, fy, fz

    return f


def dynamic_specific_force(model: CmdModel, x, tau, position, g: float):
    """``specific_force(x, model.forward_dynamics(x[:4], x[4:], tau),
    position, g)`` bit for bit (`specific_force_function`, built per call:
    keep the function for repeated use)."""
    return specific_force_function(model, position, g)(x, tau)
