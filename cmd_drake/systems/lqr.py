"""`LqrBalanceController`: the discrete LQR balance-and-position controller as a LeafSystem.

The gain comes from `cmd_drake.control.lqr.design_lqr` (the upright
linearisation, its zero-order-hold discretisation and the discrete Riccati
equation; the default weights and their reasons are documented there);
`make_lqr_controller` designs and builds in one call.

Control law (`LqrBalanceController`)
------------------------------------
``tau = sat(tau_ff - K e)`` with the error ``e`` of the state against the
reference ``x_ref`` (8):

* position error in the *body* frame: ``R(phi)^T ([x, y] - [x_ref, y_ref])``,
  so the gain designed at ``phi = 0`` stays valid at any yaw (the dynamics are
  invariant under planar translation and rotation);
* yaw error wrapped into ``[-pi, pi)``;
* lean and body velocities: ``theta_p - theta_p,ref``, ``dphi - dphi_ref``,
  ``dtheta_p - dtheta_p,ref``, and ``(vx, vy) - R(phi - phi_ref)^T (vx, vy)_ref``
  (the reference's body velocity expressed in the robot's body frame);
* ``sat`` clips each wheel torque to ``[-torque_limit, torque_limit]``
  independently, as the motor controllers do.
"""

from __future__ import annotations

import numpy as np

from cmd_drake.control import kernels
from cmd_drake.control.lqr import DEFAULT_RATE_HZ, DEFAULT_TORQUE_LIMIT, design_lqr
from cmd_drake.control.regulation import regulation_error
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.discrete_controller import DiscreteTorqueController
from cmd_drake.validation import check_number, check_rate


class LqrBalanceController(DiscreteTorqueController):
    """Discrete LQR wheel-torque controller ``tau = sat(tau_ff - K e)``.

    Ports
    -----
    input ``state`` (8)
        Plant state ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
    input ``reference`` (8, optional)
        Reference state ``x_ref``; unconnected means the upright origin.
    output ``wheel_torques`` (n_w)
        The saturated torques, held between updates (from the discrete
        state: no direct feedthrough, a zero-order hold).

    Parameters
    ----------
    K : (n_w, 8) array
        The gain (`LqrDesign.K`).
    rate_hz : float
        Update rate (Hz); one periodic discrete update every ``1/rate_hz`` s
        starting at t = 0.
    torque_limit : float
        Saturation of each wheel torque (N m); ``inf`` for none.
    tau_ff : (n_w,) array, optional
        Constant feedforward torque (zero at the upright equilibrium).

    Notes
    -----
    The error is formed as described in the module docstring (body-frame
    position error, wrapped yaw).  The update is one call of the compiled
    `cmd_drake.control.kernels.lqr_torques` (about a microsecond).
    """

    def __init__(self, K, rate_hz: float = DEFAULT_RATE_HZ,
                 torque_limit: float = DEFAULT_TORQUE_LIMIT, tau_ff=None):
        K = np.asarray(K, dtype=float)
        if K.ndim != 2 or K.shape[1] != 8 or K.shape[0] < 3:
            raise ParameterError(f"K: must be n_w x 8 with n_w >= 3, got shape {K.shape}")
        check_rate("rate_hz", rate_hz, error=ParameterError)
        check_number("torque_limit", torque_limit, positive=True, allow_inf=True)
        n = K.shape[0]
        DiscreteTorqueController.__init__(self, n, 1.0 / float(rate_hz))
        self.K = np.ascontiguousarray(K)
        self.rate_hz = float(rate_hz)
        self.torque_limit = float(torque_limit)
        self.tau_ff = np.zeros(n) if tau_ff is None else np.asarray(tau_ff, dtype=float).copy()
        if self.tau_ff.shape != (n,):
            raise ParameterError(f"tau_ff: must have n_w = {n} entries, got {self.tau_ff.shape}")
        self._origin = np.zeros(8)

    # -- control law -----------------------------------------------------
    def error(self, x, x_ref=None) -> np.ndarray:
        """The error ``e`` (8) of state ``x`` against ``x_ref`` (module docstring)."""
        return regulation_error(x, x_ref)

    def control(self, x, x_ref=None) -> np.ndarray:
        """``sat(tau_ff - K e)`` for state ``x`` and reference ``x_ref``."""
        x_ref = self._origin if x_ref is None else np.asarray(x_ref, dtype=float)
        tau = np.empty(self.n_w)
        kernels.lqr_torques(np.asarray(x, dtype=float), x_ref, self.K, self.tau_ff,
                            self.torque_limit, tau)
        return tau

    def _update(self, context, discrete_state, inputs):
        x, x_ref = inputs[0], inputs[1]   # ports state, reference (optional)
        # written into the new state's view (discrete_state holds a copy)
        kernels.lqr_torques(x, self._origin if x_ref is None else x_ref, self.K, self.tau_ff,
                            self.torque_limit, discrete_state.get_mutable_value(self._tau_index))


def make_lqr_controller(params: CmdParameters | None = None, Q=None, R=None,
                        rate_hz: float = DEFAULT_RATE_HZ,
                        torque_limit: float = DEFAULT_TORQUE_LIMIT):
    """Design (`design_lqr` with ``dt = 1/rate_hz``) and build the controller.

    Returns
    -------
    (LqrBalanceController, LqrDesign)
    """
    check_rate("rate_hz", rate_hz, error=ParameterError)
    design = design_lqr(params, Q, R, dt=1.0 / rate_hz)
    return LqrBalanceController(design.K, rate_hz=rate_hz, torque_limit=torque_limit), design
