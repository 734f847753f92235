"""The wheel motors' effects of thesis 4.3 as pure math: saturation, cogging,
kinetic friction and the thesis' compensation (`cmd_drake.systems.actuators`
documents the physics and holds the LeafSystems).

`CoggingModel` and `kinetic_friction` are the vectorised (numpy) definitions;
`motor_torques` and `compensated_command` are the per-sample kernels the
systems evaluate at every integrator stage, compiled with numba
(``@njit(cache=True)``): the same formulas, one call instead of a dozen small
numpy operations (their cost: benchmarks/BENCHMARKS.md, "Speed of the
ground-truth and controller loops").  tests/test_actuators.py pins them to each other.
"""

import math
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
from numba import njit

from cmd_drake.errors import ParameterError
from cmd_drake.validation import check_number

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

    harmonics: List[int] = field(default_factory=lambda: [COGGING_CYCLES_PER_REV], metadata={
        "unit": "1/rev (cycles per revolution)"})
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


# ---------------------------------------------------------------------- compiled kernels
def pack_motor_model(W, cogging: "CoggingModel", tau_k0: float, width: float,
                     saturation: bool = False, torque_limit: float = math.inf,
                     use_cogging: bool = True, use_friction: bool = True) -> np.ndarray:
    """The float array the kernels take: ``[sat, limit, cog, fric, tau_k0, 1/width, K,
    n_1..K, A_1..K, phase_1..K, offsets (n_w), W (n_w x 3)]``."""
    k = len(cogging.n)
    head = [1.0 if saturation else 0.0, float(torque_limit), 1.0 if use_cogging else 0.0,
            1.0 if use_friction else 0.0, float(tau_k0), 1.0 / float(width), float(k)]
    return np.ascontiguousarray(np.concatenate([
        head, cogging.n, cogging.A, cogging.phase, cogging.offsets,
        np.asarray(W, dtype=float).ravel()]), dtype=float)


@njit(cache=True)
def _effects(x, wheel_angles, m, sign, out):
    """``out += sign (tau_c(theta_e) + tau_k(dtheta_e))`` for the switched-on effects."""
    n = out.shape[0]
    k = int(m[6])
    base = 7
    offsets = base + 3 * k
    W = offsets + n
    cog, fric = m[2] != 0.0, m[3] != 0.0
    for i in range(n):
        if cog:
            te = wheel_angles[i] - x[3]
            if k == 1:  # CoggingModel's one-harmonic form: A sin(n theta_e + (n offset + phase))
                c = m[base + k] * math.sin(m[base] * te + (m[base] * m[offsets + i]
                                                          + m[base + 2 * k]))
            else:
                c = 0.0
                for j in range(k):
                    c += math.sin((te + m[offsets + i]) * m[base + j] + m[base + 2 * k + j]) \
                        * m[base + k + j]
            out[i] += sign * c
        if fric:
            rate = (m[W + 3 * i] * x[4] + m[W + 3 * i + 1] * x[5] + m[W + 3 * i + 2] * x[6]
                    - x[7])
            out[i] -= sign * (m[4] * math.tanh(rate * m[5]))


@njit(cache=True)
def motor_torques(command, x, wheel_angles, m, out):
    """`WheelMotors`: ``sat(command) + tau_c(theta_e) + tau_k(dtheta_e)`` into ``out``."""
    lim = m[1]
    for i in range(out.shape[0]):
        t = command[i]
        if m[0] != 0.0:
            if t > lim:
                t = lim
            elif t < -lim:
                t = -lim
        out[i] = t
    _effects(x, wheel_angles, m, 1.0, out)


@njit(cache=True)
def compensated_command(command, x, wheel_angles, m, out):
    """`MotorCompensation`: ``command - tau_c(theta_e) - tau_k(dtheta_e)`` into ``out``."""
    for i in range(out.shape[0]):
        out[i] = command[i]
    _effects(x, wheel_angles, m, -1.0, out)
