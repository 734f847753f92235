"""The regulation error of the LQR and MPC controllers (pure math).

The position error is taken in the body frame so that a gain designed at
phi = 0 stays valid at any yaw; the yaw error is wrapped.
"""

import math

import numpy as np


def regulation_error(x, x_ref=None) -> np.ndarray:
    """Error (8) of state ``x`` against ``x_ref``, as the LQR and MPC form it.

    Position error rotated into the body frame, ``R(phi)^T ([x, y] - [x_r,
    y_r])``; yaw error wrapped into ``[-pi, pi)``; lean, yaw rate and pitch
    rate differences; ``(vx, vy) - R(phi - phi_r)^T (vx, vy)_r``.  Used by
    `cmd_drake.systems.lqr.LqrBalanceController.error` and the MPC.
    """
    X, Y, phi, th, vx, vy, dphi, dth = np.asarray(x, dtype=float).tolist()
    if x_ref is None:
        dx, dy, d = X, Y, phi
        vxe, vye, the, dphie, dthe = vx, vy, th, dphi, dth
    else:
        xr, yr, phir, thr, vxr, vyr, dphir, dthr = np.asarray(x_ref, dtype=float).tolist()
        dx, dy, d = X - xr, Y - yr, phi - phir
        cd, sd = math.cos(d), math.sin(d)
        vxe = vx - (cd * vxr + sd * vyr)
        vye = vy - (-sd * vxr + cd * vyr)
        the, dphie, dthe = th - thr, dphi - dphir, dth - dthr
    c, s = math.cos(phi), math.sin(phi)
    return np.array([c * dx + s * dy, -s * dx + c * dy,
                     (d + math.pi) % (2.0 * math.pi) - math.pi,
                     the, vxe, vye, dphie, dthe])
