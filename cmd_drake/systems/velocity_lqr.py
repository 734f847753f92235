"""The velocity-reference LQR (`cmd_drake.control.velocity_lqr`) as a discrete
controller: balance while driving at the commanded body velocity."""

import numpy as np

from cmd_drake.systems.discrete_controller import DiscreteTorqueController, saturate


class VelocityLqrController(DiscreteTorqueController):
    """``tau = sat(N v_r - K z - K_q q)`` with ``z = x[3:8]``, ``v_r`` the
    reference's slots 4..6 (a body-frame ``type: velocity`` reference) and ``q``
    the integral of ``v - v_r`` (discrete state, frozen while saturated).

    Ports: input ``state`` (8), ``reference`` (8); output ``wheel_torques``
    (n_w), held between updates.

    Parameters
    ----------
    design : VelocityLqrDesign
    torque_limit : float
        Per-wheel saturation (N m).
    """

    required_inputs = ("state", "reference")

    def __init__(self, design, torque_limit: float):
        DiscreteTorqueController.__init__(self, design.K.shape[0], design.dt)
        self.design = design
        self.torque_limit = float(torque_limit)
        self._K, self._Kq, self._N = design.K, design.K_q, design.N
        self._q_index = self.DeclareDiscreteState(3)

    def control(self, x, x_ref, q) -> np.ndarray:
        """The unsaturated torques for state ``x`` (8), reference ``x_ref`` (8)
        and integral ``q`` (3)."""
        return self._N @ x_ref[4:7] - self._K @ x[3:8] - self._Kq @ q

    def _update(self, context, discrete_state, inputs):
        x, x_ref = inputs[0], inputs[1]   # ports state, reference
        q = context.get_discrete_state(self._q_index).get_value()
        tau = self.control(x, x_ref, q)
        held = saturate(tau, self.torque_limit)
        discrete_state.set_value(self._tau_index, held)
        if np.array_equal(held, tau):   # anti-windup: integrate only when unsaturated
            discrete_state.set_value(self._q_index, q + self.period * (x[4:7] - x_ref[4:7]))
