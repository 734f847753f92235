"""The regulation error of the LQR and MPC controllers (pure math).

The position error is taken in the body frame so that a gain designed at
phi = 0 stays valid at any yaw; the yaw error is wrapped.
"""

import numpy as np

from cmd_drake.control import kernels as _kernels


def regulation_error(x, x_ref=None) -> np.ndarray:
    """Error (8) of state ``x`` against ``x_ref``, as the LQR and MPC form it.

    Position error rotated into the body frame, ``R(phi)^T ([x, y] - [x_r,
    y_r])``; yaw error wrapped into ``[-pi, pi)``; lean, yaw rate and pitch
    rate differences; ``(vx, vy) - R(phi - phi_r)^T (vx, vy)_r``.  Used by
    `cmd_drake.systems.lqr.LqrBalanceController.error` and the MPC; the arithmetic is
    the compiled `cmd_drake.control.kernels.regulation_error` (no reference: the origin).
    """
    x = np.asarray(x, dtype=float)
    x_ref = _ORIGIN if x_ref is None else np.asarray(x_ref, dtype=float)
    return _kernels.regulation_error(x, x_ref)


_ORIGIN = np.zeros(8)
