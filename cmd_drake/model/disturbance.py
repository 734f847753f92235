"""An external push on the CMD's pendulum body as generalised forces (pure math).

The disturbance is the vector ``d = (f_x, f_y, h, tau_z)``: a force
``(f_x, f_y)`` (N), horizontal, in the yaw frame (the frame of ``vx, vy``:
x along the wheel axis, y forward), applied at the point of the pendulum's
axis at height ``h`` (m) above the wheel axis (``h = h_p``: its CoM), and a
torque ``tau_z`` (N m) about the vertical axis.  ``d = 0`` is no push.

Derivation.  The pendulum leans about the wheel axis (body x) by
``theta_p``; in the yaw frame the point of application is
``r = (0, -h sin theta_p, h cos theta_p)`` (the CoM at ``h = h_p``: the
kinetic energy's ``M[0, 2] = m_p h_p sin theta_p`` and ``M[1, 3] = -m_p h_p
cos theta_p`` of (3.2.34) are those of this point, and the potential
``m_p g h_p cos theta_p`` its height).  Its velocity in the yaw frame is

    v_P = (vx, vy, 0) + dphi e_z x r + dtheta_p dr/dtheta_p
        = (vx + h sin(theta_p) dphi,  vy - h cos(theta_p) dtheta_p,  -h sin(theta_p) dtheta_p)

so ``v_P = J(theta_p) v`` with the point Jacobian

    J = [[1, 0, h sin theta_p, 0],
         [0, 1, 0, -h cos theta_p],
         [0, 0, 0, -h sin theta_p]].

The velocities ``v = (vx, vy, dphi, dtheta_p)`` are the quasi-velocities of
(3.2.34) (the right-hand side ``F v + B tau`` is dual to them by power: the
motor power is ``v^T B tau``), so the push enters as ``Q = J^T f + e_3 tau_z``
with ``f = (f_x, f_y, 0)``:

    Q = (f_x,  f_y,  tau_z + f_x h sin theta_p,  -f_y h cos theta_p)

and ``M dv + C v + G = F v + B tau + Q``.  Its power ``Q . v = f . v_P +
tau_z dphi`` is the push's (tests/test_push.py checks it against the point
velocity by finite differences).  A forward push (``f_y > 0``) at a height
leans the pendulum towards ``-theta_p``, which is the direction of ``+y``
(the lean moves the CoM by ``-h_p sin theta_p`` in y).
"""

import math

import numpy as np
from numba import njit

#: The disturbance vector's size and entries.
DISTURBANCE_SIZE = 4
DISTURBANCE_NAMES = ("f_x", "f_y", "h", "tau_z")


@njit(cache=True)
def generalized_push(theta_p, d, out):
    """``Q`` of the module docstring for lean ``theta_p`` and the disturbance
    ``d = (f_x, f_y, h, tau_z)``, written into ``out`` (4)."""
    fx, fy, h, tz = d[0], d[1], d[2], d[3]
    out[0] = fx
    out[1] = fy
    out[2] = tz + fx * h * math.sin(theta_p)
    out[3] = -fy * h * math.cos(theta_p)


@njit(cache=True)
def is_zero(d):
    """True when ``d`` exerts nothing (zero force and torque; any height)."""
    return d[0] == 0.0 and d[1] == 0.0 and d[3] == 0.0


def generalized_force(theta_p, d) -> np.ndarray:
    """``Q`` (4) of the module docstring (float)."""
    out = np.empty(4)
    generalized_push(float(theta_p), np.asarray(d, dtype=float), out)
    return out


def generalized_force_generic(theta_p, d):
    """``Q`` for any Drake scalar type (float, AutoDiffXd, Expression)."""
    from pydrake.math import cos, sin
    fx, fy, h, tz = d[0], d[1], d[2], d[3]
    return np.array([fx, fy, tz + fx * h * sin(theta_p), -fy * h * cos(theta_p)],
                    dtype=object)


def point_jacobian(theta_p, h) -> np.ndarray:
    """``J`` (3 x 4) of the module docstring: the yaw-frame velocity of the
    pendulum point at height ``h`` is ``J v``."""
    s, c = math.sin(theta_p), math.cos(theta_p)
    return np.array([[1.0, 0.0, h * s, 0.0],
                     [0.0, 1.0, 0.0, -h * c],
                     [0.0, 0.0, 0.0, -h * s]])


def point_position(p, h) -> np.ndarray:
    """World position (3) of the pendulum point at height ``h`` for the pose
    ``p = (x, y, phi, theta_p)`` (wheel-axis midpoint at ``(x, y, 0)``)."""
    x, y, phi, th = p[0], p[1], p[2], p[3]
    ry, rz = -h * math.sin(th), h * math.cos(th)
    c, s = math.cos(phi), math.sin(phi)
    return np.array([x - s * ry, y + c * ry, rz])
