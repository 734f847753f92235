"""`TvlqrController`: time-varying LQR tracking of a planned trajectory (7.2) as a LeafSystem.

The error state (7.2.1), its linearisation and the gains (`design_tvlqr`, three
methods) are pure math in `cmd_drake.control.tvlqr`.

Controller
----------
`TvlqrController` is a discrete LeafSystem (default 500 Hz).  Its discrete
state holds the held torques and the three world-frame integrals ``I``
(forward Euler, updated after the torque is computed).  Per step it reads
three ports and makes one call of the compiled
`cmd_drake.control.kernels.tvlqr_update`: the gain looked up by index (``k =
round((t - t_0) / T)``, clamped to the grid; after ``t_f`` the last gain),
the error, gain product, saturation and the integrals' Euler step.
"""


import numpy as np

from cmd_drake.control import kernels
from cmd_drake.control.tvlqr import DEFAULT_TORQUE_LIMIT, TvlqrDesign, tracking_error
from cmd_drake.systems.discrete_controller import DiscreteTorqueController
from cmd_drake.validation import check_number

__all__ = ["TvlqrController"]


class TvlqrController(DiscreteTorqueController):
    """Discrete TVLQR ``tau = sat(tau_ff + K(t) e)`` with the error of (7.2.1).

    Ports
    -----
    input ``state`` (8):  the plant state.
    input ``reference`` (8):  ``x_r(t)`` (e.g. `cmd_drake.systems.trajectory_reference.TrajectoryReference`).
    input ``feedforward`` (n_w, optional):  ``tau_ff(t)``; unconnected means zero.
    output ``wheel_torques`` (n_w):  held between updates (no feedthrough).

    Parameters
    ----------
    design : TvlqrDesign
    torque_limit : float
        Per-wheel saturation (N m); ``inf`` for none.

    Attributes
    ----------
    period, torque_limit, n_w, design.
    """

    required_inputs = ("state", "reference")

    def __init__(self, design: TvlqrDesign, torque_limit: float = DEFAULT_TORQUE_LIMIT):
        check_number("torque_limit", torque_limit, positive=True, allow_inf=True)
        DiscreteTorqueController.__init__(self, design.K.shape[1], design.period)
        self.design = design
        self.torque_limit = float(torque_limit)
        self._K = np.ascontiguousarray(design.K, dtype=float)
        self._zero_ff = np.zeros(self.n_w)
        self._t0 = float(design.times[0])
        self._last = len(design.times) - 1
        self._ff_port = self.DeclareVectorInputPort("feedforward", self.n_w)
        self._int_index = self.DeclareDiscreteState(3)
        self._step = self._bind_update()

    def get_feedforward_input_port(self):
        return self._ff_port

    def control(self, t, x, x_r, tau_ff, integral):
        """``(tau, e)`` at time t (pure function of its arguments)."""
        e = tracking_error(x, x_r, integral)
        return kernels.saturated_affine(np.asarray(tau_ff, dtype=float), 1.0,
                                        self._K[self._gain_index(t)], e, self.torque_limit), e

    def _gain_index(self, t):
        return kernels.gain_index(float(t), self._t0, self.period, self._last)

    def _bind_update(self):
        """The update callback, its arrays and constants bound once (one
        compiled call per update, no attribute look-ups); ``inputs`` as
        `DiscreteTorqueController._update` gives them (state, reference,
        feedforward)."""
        zero_ff = self._zero_ff
        i_tau, i_int = self._tau_index, self._int_index
        K, t0, period, limit = self._K, self._t0, self.period, self.torque_limit
        update = kernels.tvlqr_update

        def on_update(context, discrete_state, inputs):
            # discrete_state holds a copy of the current state: read the
            # integral from it and write both groups through their views
            integral = discrete_state.get_mutable_value(i_int)
            ff = inputs[2]
            update(inputs[0], inputs[1], zero_ff if ff is None else ff, integral, K,
                   context.get_time(), t0, period, limit,
                   discrete_state.get_mutable_value(i_tau), integral)
        return on_update

    def _update(self, context, discrete_state, inputs):
        self._step(context, discrete_state, inputs)
