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

The formula is written once, in scalars, compiled (`specific_force_scalars`):
`specific_force` and the kernels of the sensors and the filter
(`cmd_drake.estimation.kernels.specific_force_pushed`, the forward dynamics
(3.2.36) fused in) call it.
"""

import math

import numpy as np
from numba import njit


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
    f = specific_force_scalars(*(float(x[i]) for i in range(3, 8)),
                               *(float(v) for v in dv[:4]),
                               *(float(v) for v in position[:3]), float(g))
    return np.array(f)


@njit(cache=True)
def specific_force_scalars(th, vx, vy, dphi, dth, dvx, dvy, ddphi, ddth, rx, ry, rz, g):
    """`specific_force` in scalars: ``(fx, fy, fz)`` for ``theta_p``, the
    velocity ``(vx, vy, dphi, dtheta_p)``, its derivative ``dv`` and the
    mounting point ``r``."""
    s, c = math.sin(th), math.cos(th)
    # origin acceleration in b, rotated into p, plus gravity's specific force
    ax_b = dvx - dphi * vy
    ay_b = dvy + dphi * vx
    fx, fy, fz = ax_b, c * ay_b + s * g, -s * ay_b + c * g
    w1, w2 = s * dphi, c * dphi                  # omega = (dth, w1, w2)
    al1, al2 = c * dth * dphi + s * ddphi, -s * dth * dphi + c * ddphi
    # alpha x r, alpha = (ddth, al1, al2)
    fx += al1 * rz - al2 * ry
    fy += al2 * rx - ddth * rz
    fz += ddth * ry - al1 * rx
    # omega x (omega x r) = omega (omega . r) - r |omega|^2
    wr = dth * rx + w1 * ry + w2 * rz
    ww = dth * dth + w1 * w1 + w2 * w2
    fx += dth * wr - rx * ww
    fy += w1 * wr - ry * ww
    fz += w2 * wr - rz * ww
    return fx, fy, fz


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
