"""The CMD's state as the model file's positions, for drawing on SceneGraph.

`CmdModelPositions` maps the plant's ``state`` ``[p, v]`` (8) and, when
connected, its ``wheel_angles`` (n_w) to the position vector ``q`` of the
`cmd_drake.model_file.cmd_sdf` model in a `MultibodyPlant` (the planar joint's
``(x, y, phi)``, the ``lean`` joint's ``theta_p`` and each ``spin_i`` joint's
wheel angle, relative to the yaw frame as in `CmdPlant`).  Drake's
``MultibodyPositionToGeometryPose`` turns ``q`` into SceneGraph poses and
``MeshcatVisualizer`` draws them; that MultibodyPlant is never stepped (the
dynamics stay in `CmdPlant`).

Without a ``wheel_angles`` input the wheel angles are integrated here: a
discrete state, updated every ``period`` by forward Euler on the no-slip
wheel rates ``dtheta_i = (3.1.5)`` of `CmdKinematics.wheel_rates` (drawing
only; the error is invisible at 30 Hz).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

__all__ = ["CmdModelPositions"]


class CmdModelPositions(LeafSystem):
    """Outputs ``positions`` (nq) of the model file from ``state`` (8).

    Parameters
    ----------
    params : CmdParameters
        The robot (its wheel layout gives the wheel rates).
    nq : int
        Size of the model plant's position vector.
    index : dict
        Position indices in ``q``: ``x``, ``y``, ``phi``, ``lean`` (ints) and
        ``wheels`` (n_w ints), from the joints' ``position_start()``.
    period : float
        Update period (s) of the integrated wheel angles (used only when the
        ``wheel_angles`` input is not connected).

    Ports
    -----
    input ``state`` (8), input ``wheel_angles`` (n_w, optional),
    output ``positions`` (nq).
    """

    def __init__(self, params, nq: int, index: dict, period: float = 1 / 30):
        LeafSystem.__init__(self)
        from cmd_drake.model.kinematics import CmdKinematics
        self._kin = CmdKinematics(params)
        n = params.n_w
        self._nq = int(nq)
        self._pose_idx = np.array([index["x"], index["y"], index["phi"], index["lean"]], int)
        self._wheel_idx = np.array(index["wheels"], int)
        self._period = float(period)
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        self._angles = self.DeclareDiscreteState(n)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._integrate)
        self.DeclareVectorOutputPort("positions", self._nq, self._calc)

    def get_state_input_port(self):
        """Input ``state`` (8)."""
        return self._state_port

    def get_wheel_angles_input_port(self):
        """Input ``wheel_angles`` (n_w); may be left unconnected."""
        return self._wheel_port

    def _integrate(self, context, discrete_state):
        if self._wheel_port.HasValue(context):
            return
        x = self._state_port.Eval(context)
        th = context.get_discrete_state(self._angles).get_value()
        discrete_state.get_mutable_vector(self._angles).SetFromVector(
            th + self._period * np.asarray(self._kin.wheel_rates(x[4:]), float))

    def _calc(self, context, output):
        x = self._state_port.Eval(context)
        q = np.zeros(self._nq)
        q[self._pose_idx] = x[:4]
        if self._wheel_port.HasValue(context):
            q[self._wheel_idx] = self._wheel_port.Eval(context)
        else:
            q[self._wheel_idx] = context.get_discrete_state(self._angles).get_value()
        output.SetFromVector(q)
