"""Wheel-motor effects and their compensation (thesis 4.3) as Drake LeafSystems.

`WheelMotors` sits between the controller (or `MotorCompensation`) and
`CmdPlant`:

    wheel_torques = sat(torque_command) + tau_c(theta_e) + tau_k(dtheta_e)

with, per wheel i and the wheel's angle and rate relative to the pendulum body
(the stator is fixed to the body, so both effects act between wheel and body
exactly like the motor torque: positive accelerates the wheel about +x and
reacts on the pendulum, see `CmdModel`):

``theta_e,i = theta_i - theta_p``, ``dtheta_e,i = dtheta_i - dtheta_p`` (4.5.1)
    with ``dtheta = W (vx, vy, dphi)`` the no-slip wheel rates (3.1.5).
Saturation
    ``sat`` clips each command to ``[-torque_limit, torque_limit]``
    (default ``params.motor.controller_torque_limit`` = 0.1845 N m, the ESCON
    controllers' 5 A).  The motor's own effects are not clipped: they are
    physics, not current.
Cogging (Fig 4.9)
    ``tau_c(theta_e) = sum_k A_k sin(n_k (theta_e + offset_i) + phase_k)``, a
    Fourier series in the wheel angle relative to the body.  Default: the
    dominant 48 cycles/rev component (6 cogging steps per electrical revolution
    x 8 pole pairs) with ``A = 2.5e-3`` N m.  This amplitude is read off
    Fig 4.9a (raw cogging torque of wheel 1 within a few mN m, axis
    ``x 10^-3``); the figure's other, motor-specific components ("at factors of
    this frequency with varying amplitudes") are not recoverable from the text,
    so they are left to the ``harmonics`` / ``amplitudes`` / ``phases`` lists.
    ``wheel_offsets`` (n_w or empty) shifts each motor's cogging pattern.
Kinetic friction (4.3.1)
    ``tau_k = -sgn(dtheta_e) F_N mu_k``, 3.5 mN m on the prototype, with the sign
    smoothed to ``tanh(dtheta_e / friction_rate_width)``.  The width
    (0.1 rad/s by default, 0.3 % of the 30 rad/s a wheel turns at 0.9 m/s)
    keeps the right-hand side Lipschitz (slope 0.035 N m s/rad at zero), so the
    error-controlled integrator does not chatter at a velocity reversal and
    no hybrid stick/slip logic is needed; for ``|dtheta_e| > 3 width`` it
    equals the discontinuous law within 0.5 %.  ``F_N`` is taken constant (the
    thesis measured it with a mass of m_p / 4 on the motor), so the torque does
    not vary with load.

`MotorCompensation` is the thesis' compensation as a switchable block between
the controller and `WheelMotors`: the cogging feed-forward ``-tau_c`` from the
cogging model in the wheel angle and the friction offset
``+tau_k0 tanh(dtheta_e / width)`` ("once cogging torque can be assumed to be
eliminated, it is possible to compensate for kinetic friction").  With its
model equal to the motors' (and no saturation) the two cancel exactly.

Algebraic loops.  Both blocks' outputs depend directly on every input:
``torque_command`` (from the controller) and ``state`` / ``wheel_angles``
(from the plant, whose outputs are functions of its continuous state only).
The output is declared with exactly those input tickets as prerequisites
(not time, state or parameters), so the loop plant -> motors -> plant has no
algebraic part; a controller with direct feedthrough from the plant state
is also fine.  A loop through `MotorCompensation` fed by an estimator is
loop-free as long as the estimator's output is held in discrete state.

Both blocks are float-only (not scalar-convertible); linearise the plant
without them.

The arithmetic (and the parameter dataclasses) are pure math in
`cmd_drake.model.motors`; the blocks evaluate its compiled kernels
(`motor_torques`, `compensated_command`), one call per output evaluation.
Both outputs are evaluated at every integrator stage (they depend on the
plant's continuous state).  They are not held per control tick: cogging
changes with the wheel angle within a tick (48 cycles/rev at 33 rad/s is a
250 Hz ripple against the 500 Hz control rate) and the friction with the
wheel rate, so holding them would change the physics, not only the rounding.
The costs, and how much the 48 cycles/rev cogging shortens the
error-controlled steps, are in benchmarks/BENCHMARKS.md ("Speed of the
ground-truth and controller loops").
"""


import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.model.motors import (
    COGGING_CYCLES_PER_REV,
    DEFAULT_COGGING_AMPLITUDE,
    PROTOTYPE_KINETIC_FRICTION,
    CoggingModel,
    CoggingParameters,
    MotorCompensationParameters,
    WheelMotorParameters,
    compensated_command,
    kinetic_friction,
    motor_torques,
    pack_motor_model,
)
from cmd_drake.params import CmdParameters

# The parameters and the vectorised models live in cmd_drake.model.motors and are
# imported from here too (cmd_drake.config.actuators, the tests).
__all__ = ["WheelMotors", "MotorCompensation", "CoggingModel", "CoggingParameters",
           "WheelMotorParameters", "MotorCompensationParameters", "kinetic_friction",
           "PROTOTYPE_KINETIC_FRICTION", "COGGING_CYCLES_PER_REV", "DEFAULT_COGGING_AMPLITUDE"]

def wheel_motor_model(params: CmdParameters, motors: WheelMotorParameters) -> np.ndarray:
    """`WheelMotors`' model as its kernel (`motor_torques`) takes it: also the
    motors inside a discrete plant (`cmd_drake.systems.discrete_plant`)."""
    limit = (motors.torque_limit if motors.torque_limit is not None
             else params.motor.controller_torque_limit)
    return pack_motor_model(
        CmdKinematics(params).wheel_matrix, CoggingModel(motors.cogging_model, params.n_w),
        motors.kinetic_friction, motors.friction_rate_width, saturation=motors.saturation,
        torque_limit=limit, use_cogging=motors.cogging, use_friction=motors.friction)


def compensation_model(params: CmdParameters,
                       compensation: MotorCompensationParameters) -> np.ndarray:
    """`MotorCompensation`'s model as its kernel (`compensated_command`) takes it."""
    model = compensation.model
    return pack_motor_model(
        CmdKinematics(params).wheel_matrix, CoggingModel(model.cogging_model, params.n_w),
        model.kinetic_friction, model.friction_rate_width, use_cogging=compensation.cogging,
        use_friction=compensation.friction)


class _WheelTorqueBlock(LeafSystem):
    """Inputs ``torque_command`` (n_w), ``state`` (8), ``wheel_angles`` (n_w);
    output ``wheel_torques`` (n_w) depending on exactly those inputs."""

    def __init__(self, params: CmdParameters, out_name: str, kernel, packed):
        LeafSystem.__init__(self)
        n = params.n_w
        self.n_w = n
        self._W = CmdKinematics(params).wheel_matrix
        self._kernel, self._packed = kernel, packed
        self._command_port = self.DeclareVectorInputPort("torque_command", n)
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        tickets = {self.input_port_ticket(p.get_index())
                   for p in (self._command_port, self._state_port, self._wheel_port)}
        self._output_port = self.DeclareVectorOutputPort(
            out_name, n, self._bind_calc(), prerequisites_of_calc=tickets)

    def relative_motion(self, x, wheel_angles):
        """``(theta_e, dtheta_e)``: wheel angles and rates relative to the body."""
        theta_e = np.asarray(wheel_angles, dtype=float) - x[3]
        dtheta_e = self._W @ x[4:7] - x[7]
        return theta_e, dtheta_e

    def torques(self, command, x, wheel_angles) -> np.ndarray:
        """The output for these inputs (pure; the compiled kernel)."""
        out = np.empty(self.n_w)
        self._kernel(np.asarray(command, dtype=float), np.asarray(x, dtype=float),
                     np.asarray(wheel_angles, dtype=float), self._packed, out)
        return out

    def _bind_calc(self):
        """The output callback, its ports and the packed model bound once: one
        compiled call writing the output's own storage, no attribute look-ups."""
        command, state, wheel = (p.Eval for p in (self._command_port, self._state_port,
                                                  self._wheel_port))
        kernel, packed = self._kernel, self._packed

        def calc(context, output):
            kernel(command(context), state(context), wheel(context), packed,
                   output.get_mutable_value())
        return calc

    def get_torque_command_input_port(self):
        return self._command_port

    def get_state_input_port(self):
        return self._state_port

    def get_wheel_angles_input_port(self):
        return self._wheel_port


class WheelMotors(_WheelTorqueBlock):
    """Saturation, cogging and kinetic friction of the wheel motors (4.3).

    Ports: inputs ``torque_command`` (n_w), ``state`` (8), ``wheel_angles``
    (n_w, relative to the yaw frame, from `CmdPlant`); output
    ``wheel_torques`` (n_w), to the plant's ``wheel_torques``.

    Parameters
    ----------
    params : CmdParameters
    motors : WheelMotorParameters, optional
    """

    def __init__(self, params: CmdParameters | None = None,
                 motors: WheelMotorParameters | None = None):
        params = params if params is not None else CmdParameters.prototype()
        motors = motors if motors is not None else WheelMotorParameters()
        motors.validate()
        self.params, self.motors = params, motors
        self.torque_limit = (motors.torque_limit if motors.torque_limit is not None
                             else params.motor.controller_torque_limit)
        self.cogging_model = CoggingModel(motors.cogging_model, params.n_w)
        super().__init__(params, "wheel_torques", motor_torques, wheel_motor_model(params, motors))

    def get_wheel_torques_output_port(self):
        return self._output_port


class MotorCompensation(_WheelTorqueBlock):
    """The thesis' cogging feed-forward and friction offset (4.3).

    Ports: inputs ``torque_command`` (n_w, from the controller), ``state``
    (8) and ``wheel_angles`` (n_w, relative to the yaw frame); output
    ``compensated_command`` (n_w), to `WheelMotors`' ``torque_command``:

        command - tau_c(theta_e) + tau_k0 tanh(dtheta_e / width)

    The state and angles may be the truth or estimates (e.g. the EKF's state
    and ``encoder_angles + theta_p``).

    Parameters
    ----------
    params : CmdParameters
    compensation : MotorCompensationParameters, optional
    """

    def __init__(self, params: CmdParameters | None = None,
                 compensation: MotorCompensationParameters | None = None):
        params = params if params is not None else CmdParameters.prototype()
        compensation = compensation if compensation is not None else MotorCompensationParameters()
        compensation.validate()
        self.params, self.compensation = params, compensation
        self.cogging_model = CoggingModel(compensation.model.cogging_model, params.n_w)
        super().__init__(params, "compensated_command", compensated_command,
                         compensation_model(params, compensation))

    def get_compensated_command_output_port(self):
        return self._output_port
