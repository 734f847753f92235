"""`CmdPlant`: the CMD dynamics (3.2.34) as a Drake LeafSystem.

Ports
-----
input ``wheel_torques`` (n_w)
    Motor torques tau (N m); positive accelerates wheel i about +x.
input ``disturbance`` (4), optional
    A push on the body ``d = (f_x, f_y, h, tau_z)``: a horizontal force in
    the yaw frame (N) at height ``h`` (m) on the pendulum axis and a yaw
    torque (N m), entering the dynamics as the generalised force
    ``Q(theta_p, d)`` of `cmd_drake.model.disturbance`.  Unconnected: no push
    (the derivative is then bit for bit the one without the port).
output ``state`` (8)
    ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
output ``wheel_angles`` (n_w)
    Wheel angles theta_i about the wheel axis relative to the yaw frame (rad);
    an encoder on the pendulum reads ``theta_i - theta_p`` (4.5.1).

The continuous state is ``[p (4), v (4), theta_1..n]``.  With
``wheel_angles=False`` it is only ``[p, v]`` and there is no ``wheel_angles``
port: the wheel angles are integrators of the velocity that no input can
steer independently of (x, y, phi) (n_w marginal, uncontrollable modes in the
linearisation), so an LQR is designed on the plant without them.  The plant is a
`TemplateSystem`, so it converts to AutoDiffXd (and symbolic Expression):
Drake's ``Linearize``, ``LinearQuadraticRegulator(system, context, Q, R)`` and
``FiniteHorizonLinearQuadraticRegulator`` work on it directly.  The float
instantiation evaluates `CmdModel.plant_derivative` (compiled, numba); the
others evaluate `CmdModel.forward_dynamics_generic` (pydrake.math).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cmd_drake.model.disturbance import DISTURBANCE_SIZE, generalized_force_generic
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.model.kernels import (
    plant_derivative as _plant_derivative,
    plant_derivative_pushed as _plant_derivative_pushed,
)
from cmd_drake.params import CmdParameters


@TemplateSystem.define("CmdPlant_")
def CmdPlant_(T):
    """The `CmdPlant` template: the plant class for the scalar type ``T``."""

    class Impl(LeafSystem_[T]):
        """The CMD plant for scalar type T (see module docstring)."""

        def _construct(self, params: CmdParameters | None = None, wheel_angles: bool = True,
                       converter=None, initial_state=None):
            LeafSystem_[T].__init__(self, converter)
            params = params if params is not None else CmdParameters.prototype()
            self.params = params
            self.model = CmdModel(params)
            n = params.n_w
            self.n_w = n
            self._is_float = T is float
            if self._is_float:  # the compiled derivative's arguments
                self._pack = self.model.kernel_pack
                self._n_x = 8 + (n if wheel_angles else 0)
            self.has_wheel_angles = bool(wheel_angles)
            self._n_z = n if wheel_angles else 0
            # A plain continuous state [p, v, theta]: no (q, v) split, since
            # dp/dt = (R(phi) (vx, vy), dphi, dtheta_p) is not v.  Its default
            # value is ``initial_state`` (8, wheel angles zero), so that
            # SetDefaultContext / SetRandomContext start the run there.
            self.initial_state = np.zeros(8) if initial_state is None else \
                np.array(initial_state, dtype=float).reshape(8)
            s0 = np.zeros(8 + self._n_z)
            s0[:8] = self.initial_state
            self.DeclareContinuousState(BasicVector_[T](s0.tolist()), 0, 0, 8 + self._n_z)
            self._torque_port = self.DeclareVectorInputPort("wheel_torques", n)
            self._disturbance_port = self.DeclareVectorInputPort("disturbance",
                                                                 DISTURBANCE_SIZE)
            state_ticket = {self.all_state_ticket()}
            self._state_port = self.DeclareVectorOutputPort(
                "state", 8, self._calc_state, prerequisites_of_calc=state_ticket)
            self._wheel_port = None
            if wheel_angles:
                self._wheel_port = self.DeclareVectorOutputPort(
                    "wheel_angles", n, self._calc_wheel_angles,
                    prerequisites_of_calc=state_ticket)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.has_wheel_angles, converter=converter,
                            initial_state=other.initial_state)

        def _calc_state(self, context, output):
            output.SetFromVector(context.get_continuous_state().CopyToVector()[:8])

        def _calc_wheel_angles(self, context, output):
            output.SetFromVector(context.get_continuous_state().CopyToVector()[8:])

        def DoCalcTimeDerivatives(self, context, derivatives):
            if self._is_float:  # the compiled kernel (cmd_drake.model.kernels)
                out = np.empty(self._n_x)  # per call: the system may serve several threads
                if self._disturbance_port.HasValue(context):
                    _plant_derivative_pushed(context.get_continuous_state().CopyToVector(),
                                             self._torque_port.Eval(context),
                                             self._disturbance_port.Eval(context), self._pack,
                                             self.has_wheel_angles, out)
                else:
                    _plant_derivative(context.get_continuous_state().CopyToVector(),
                                      self._torque_port.Eval(context), self._pack,
                                      self.has_wheel_angles, out)
                derivatives.SetFromVector(out)
                return
            s = context.get_continuous_state_vector().CopyToVector()
            tau = self._torque_port.Eval(context)
            model = self.model
            from pydrake.math import cos, sin
            v = s[4:8]
            c, si = cos(s[2]), sin(s[2])
            out = np.empty(8 + self._n_z, dtype=object)
            q = None
            if self._disturbance_port.HasValue(context):
                q = generalized_force_generic(s[3], self._disturbance_port.Eval(context))
            out[4:8] = model.forward_dynamics_generic(s[:4], v, tau, q)
            out[0] = c * v[0] - si * v[1]
            out[1] = si * v[0] + c * v[1]
            out[2] = v[2]
            out[3] = v[3]
            if self._n_z:
                out[8:] = model._A @ v
            derivatives.get_mutable_vector().SetFromVector(out)

        # -- convenience ---------------------------------------------------
        def get_wheel_torques_input_port(self):
            return self._torque_port

        def get_disturbance_input_port(self):
            """The optional push ``(f_x, f_y, h, tau_z)`` (module docstring)."""
            return self._disturbance_port

        def get_state_output_port(self):
            return self._state_port

        def get_wheel_angles_output_port(self):
            return self._wheel_port

        def SetState(self, context, x, wheel_angles=None):
            """Set the plant state from ``x = [p, v]`` (8) and optional wheel angles."""
            context.SetContinuousState(self.state_vector(x, wheel_angles))

        def state_vector(self, x, wheel_angles=None):
            """The full continuous-state vector ``[p, v, theta]`` for ``x = [p, v]``."""
            x = np.asarray(x)
            s = np.zeros(8 + self._n_z, dtype=object if x.dtype == object else float)
            s[:8] = x[:8]
            if self._n_z and wheel_angles is not None:
                s[8:] = wheel_angles
            return s

    return Impl


CmdPlant = CmdPlant_[None]  # the float instantiation
