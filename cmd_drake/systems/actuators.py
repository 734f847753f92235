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

Cost: `WheelMotors.torques` ~8 us, the output port ~21 us per evaluation
(three input evaluations); it is evaluated at every integrator stage.  The
48 cycles/rev cogging also shortens the error-controlled steps: plant alone
~120 simulated s per wall s, plant + motors ~17 (measured, Drake 1.51.1).
"""


from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.errors import ParameterError
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.params import CmdParameters, check_number

#: Kinetic friction torque of the prototype's motors, F_N mu_k (N m), 4.3.
PROTOTYPE_KINETIC_FRICTION = 3.5e-3
#: Dominant cogging frequency (cycles per revolution), Fig 4.9b.
COGGING_CYCLES_PER_REV = 48
#: Default amplitude of the 48 cycles/rev component (N m), read off Fig 4.9a.
DEFAULT_COGGING_AMPLITUDE = 2.5e-3


def _bool(name, value):
    if not isinstance(value, bool):
        raise ParameterError(f"{name}: must be true or false, got {value!r}")


@dataclass
class CoggingParameters:
    """Cogging torque as a Fourier series in the wheel angle relative to the body.

    Attributes
    ----------
    harmonics : list of int
        Frequencies ``n_k`` in cycles per revolution (default ``[48]``).
    amplitudes : list of float
        ``A_k`` (N m), one per harmonic.
    phases : list of float
        ``phase_k`` (rad), one per harmonic.
    wheel_offsets : list of float
        Angle offset of each motor's pattern (rad), n_w entries or empty (zeros).
    """

    harmonics: List[int] = field(default_factory=lambda: [COGGING_CYCLES_PER_REV])
    amplitudes: List[float] = field(default_factory=lambda: [DEFAULT_COGGING_AMPLITUDE])
    phases: List[float] = field(default_factory=lambda: [0.0])
    wheel_offsets: List[float] = field(default_factory=list)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        k = len(self.harmonics)
        if len(self.amplitudes) != k or len(self.phases) != k:
            raise ParameterError(
                f"cogging: harmonics, amplitudes and phases must have equal lengths, got "
                f"{k}, {len(self.amplitudes)}, {len(self.phases)}")
        for i, n in enumerate(self.harmonics):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
                raise ParameterError(
                    f"cogging.harmonics[{i}]: must be a positive integer (cycles/rev), got {n!r}")
        for i, a in enumerate(self.amplitudes):
            check_number(f"cogging.amplitudes[{i}]", a)
        for i, a in enumerate(self.phases):
            check_number(f"cogging.phases[{i}]", a)
        for i, a in enumerate(self.wheel_offsets):
            check_number(f"cogging.wheel_offsets[{i}]", a)


@dataclass
class WheelMotorParameters:
    """Switches and constants of `WheelMotors` (module docstring).

    Attributes
    ----------
    saturation : bool
        Clip the command to ``+-torque_limit``.
    torque_limit : float or None
        N m; None takes ``params.motor.controller_torque_limit``.
    cogging : bool
        Add the cogging torque.
    cogging_model : CoggingParameters
    friction : bool
        Add the kinetic friction.
    kinetic_friction : float
        ``F_N mu_k`` (N m), 3.5e-3 on the prototype.
    friction_rate_width : float
        Width of the tanh sign (rad/s).
    """

    saturation: bool = True
    torque_limit: Optional[float] = None
    cogging: bool = True
    cogging_model: CoggingParameters = field(default_factory=CoggingParameters)
    friction: bool = True
    kinetic_friction: float = PROTOTYPE_KINETIC_FRICTION
    friction_rate_width: float = 0.1

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        _bool("motors.saturation", self.saturation)
        _bool("motors.cogging", self.cogging)
        _bool("motors.friction", self.friction)
        if self.torque_limit is not None:
            check_number("motors.torque_limit", self.torque_limit, positive=True)
        self.cogging_model.validate()
        check_number("motors.kinetic_friction", self.kinetic_friction, nonnegative=True)
        check_number("motors.friction_rate_width", self.friction_rate_width, positive=True)

    @classmethod
    def ideal(cls, **overrides) -> "WheelMotorParameters":
        """Motors without saturation, cogging or friction (a pass-through)."""
        kw = dict(saturation=False, cogging=False, friction=False)
        kw.update(overrides)
        return cls(**kw)


@dataclass
class MotorCompensationParameters:
    """Switches of `MotorCompensation` and the motor model it assumes.

    Attributes
    ----------
    cogging : bool
        Add the cogging feed-forward ``-tau_c(theta_e)``.
    friction : bool
        Add the friction offset ``+tau_k0 tanh(dtheta_e / width)``.
    model : WheelMotorParameters
        The motor model (its ``cogging_model``, ``kinetic_friction`` and
        ``friction_rate_width``; its switches and saturation are ignored).
    """

    cogging: bool = True
    friction: bool = True
    model: WheelMotorParameters = field(default_factory=WheelMotorParameters)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        _bool("compensation.cogging", self.cogging)
        _bool("compensation.friction", self.friction)
        self.model.validate()


class CoggingModel:
    """Vectorised ``tau_c(theta_e)`` for n_w wheels (pure math)."""

    def __init__(self, cogging: CoggingParameters, n_w: int):
        cogging.validate()
        self.n = np.asarray(cogging.harmonics, dtype=float)
        self.A = np.asarray(cogging.amplitudes, dtype=float)
        self.phase = np.asarray(cogging.phases, dtype=float)
        offsets = np.asarray(cogging.wheel_offsets, dtype=float)
        if offsets.size not in (0, n_w):
            raise ParameterError(
                f"cogging.wheel_offsets: must hold 0 or n_w = {n_w} angles, got {offsets.size}")
        self.offsets = offsets if offsets.size else np.zeros(n_w)
        # Fast path for the common one-harmonic model (a few us per call).
        self._single = len(self.n) == 1
        if self._single:
            self._n0, self._A0 = float(self.n[0]), float(self.A[0])
            self._phase_i = self._n0 * self.offsets + float(self.phase[0])

    def __call__(self, theta_e) -> np.ndarray:
        """Cogging torque on each wheel (N m) at the relative angles ``theta_e``
        (shape (..., n_w))."""
        theta_e = np.asarray(theta_e, dtype=float)
        if self._single:
            return self._A0 * np.sin(self._n0 * theta_e + self._phase_i)
        arg = np.multiply.outer(theta_e + self.offsets, self.n)
        return np.sin(arg + self.phase) @ self.A


def kinetic_friction(dtheta_e, tau_k0: float, width: float) -> np.ndarray:
    """Smoothed (4.3.1): ``-tau_k0 tanh(dtheta_e / width)`` (N m)."""
    return -tau_k0 * np.tanh(np.asarray(dtheta_e, dtype=float) / width)


class _WheelTorqueBlock(LeafSystem):
    """Inputs ``torque_command`` (n_w), ``state`` (8), ``wheel_angles`` (n_w);
    output ``wheel_torques`` (n_w) depending on exactly those inputs."""

    def __init__(self, params: CmdParameters, out_name: str):
        LeafSystem.__init__(self)
        n = params.n_w
        self.n_w = n
        self._W = CmdKinematics(params).wheel_matrix
        self._command_port = self.DeclareVectorInputPort("torque_command", n)
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        tickets = {self.input_port_ticket(p.get_index())
                   for p in (self._command_port, self._state_port, self._wheel_port)}
        self._output_port = self.DeclareVectorOutputPort(
            out_name, n, self._calc, prerequisites_of_calc=tickets)

    def relative_motion(self, x, wheel_angles):
        """``(theta_e, dtheta_e)``: wheel angles and rates relative to the body."""
        theta_e = np.asarray(wheel_angles, dtype=float) - x[3]
        dtheta_e = self._W @ x[4:7] - x[7]
        return theta_e, dtheta_e

    def _calc(self, context, output):
        cmd = self._command_port.Eval(context)
        x = self._state_port.Eval(context)
        theta = self._wheel_port.Eval(context)
        output.SetFromVector(self.torques(cmd, x, theta))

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
        super().__init__(params, "wheel_torques")

    def torques(self, command, x, wheel_angles) -> np.ndarray:
        """Wheel torques for a command at state ``x`` and wheel angles (pure)."""
        m = self.motors
        tau = np.asarray(command, dtype=float)
        x = np.asarray(x, dtype=float)
        if m.saturation:
            tau = np.minimum(np.maximum(tau, -self.torque_limit), self.torque_limit)
        if m.cogging:
            tau = tau + self.cogging_model(np.asarray(wheel_angles, dtype=float) - x[3])
        if m.friction:
            dtheta_e = self._W @ x[4:7] - x[7]
            tau = tau - m.kinetic_friction * np.tanh(dtheta_e * (1.0 / m.friction_rate_width))
        return tau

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
        super().__init__(params, "compensated_command")

    def torques(self, command, x, wheel_angles) -> np.ndarray:
        """Compensated command (pure)."""
        c = self.compensation
        tau = np.asarray(command, dtype=float)
        if c.cogging or c.friction:
            theta_e, dtheta_e = self.relative_motion(x, wheel_angles)
            if c.cogging:
                tau = tau - self.cogging_model(theta_e)
            if c.friction:
                tau = tau - kinetic_friction(dtheta_e, c.model.kinetic_friction,
                                             c.model.friction_rate_width)
        return tau

    def get_compensated_command_output_port(self):
        return self._output_port
