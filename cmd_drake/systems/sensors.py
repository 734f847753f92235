"""The prototype's sensors (thesis 4.5) as sampled Drake LeafSystems.

Three systems, each sampled by a periodic discrete update (1 kHz by default,
the prototype's rate) and holding its last sample in discrete state, so no
output depends directly on an input (no algebraic loops):

`WheelEncoders` (4.5.1)
    ``encoder_angles`` (n_w): ``theta_ei = theta_i - theta_p + omega_i``, the
    wheel angle relative to the pendulum body, quantised to
    ``2 pi / counts_per_rev`` (2048 lines x 4 = 8192 counts/rev).
`Gyroscope` (4.5.2)
    ``rates`` (3): the pendulum's angular velocity in the pendulum frame with
    scale, cross-axis misalignment, a random-walk bias and white noise.
`Accelerometer` (4.5.3)
    ``specific_force`` (3): the specific force at the sensor's mounting point
    in the pendulum frame with scale, misalignment, bias and vibration noise.

The kinematics (frames, signs, what each sensor measures) are the pure
functions of `cmd_drake.estimation.sensor_kinematics`.

Error models
------------
Gyro (4.5.2) and accelerometer (4.5.3) use the thesis' linear model, which
maps a measurement ``m`` to the true value ``y`` as ``y = M S^-1 (m - b)``
with ``S = diag(S_x, S_y, S_z)`` (scale) and ``M`` the cross-axis
misalignment matrix (unit diagonal).  The sensors therefore report

    m = S M^-1 y + b + n,      n ~ N(0, noise_std^2 I) each sample,

the same direction as `cmd_drake.calibration.accelerometer`'s ``distort``, so a
calibration fitted to this sensor recovers ``b``, ``S`` and ``M``.  Scale and
misalignment are given explicitly or drawn from the seed: ``S_j - 1`` uniform
in ``+-scale_error_max`` (MPU9250: +-3 %) and each off-diagonal of ``M``
uniform in ``+-cross_axis_max`` (MPU9250: +-2 %).  The gyro bias follows a
random walk (4.5.2: "largely follow a random walk about zero"),
``b_{k+1} = b_k + bias_random_walk sqrt(dt) w_k``, so ``Var(b_k - b_0) =
bias_random_walk^2 k dt``; the accelerometer bias is constant (4.5.3: "relatively
time and temperature invariant").  `GyroscopeParameters.ideal()` and
`AccelerometerParameters.ideal()` give noise- and error-free sensors.

Randomness and reproducibility
------------------------------
Each system owns a ``numpy.random.Generator``.  The fixed errors (scale,
misalignment, initial bias) are drawn once at construction from
``SeedSequence([seed, 1])``; the per-sample noise stream is re-created from
``SeedSequence([seed, 2])`` by an initialization event, so every simulation
that starts with ``Simulator.Initialize()`` is reproducible: same seed,
identical outputs.  (Drake's own idiom, `RandomSource` with the seed in the
context, would also survive cloned contexts; here the stream lives on the
system, so one system must not drive two simulations at the same time.)

Timing.  The initialization event stores a first sample; the periodic events
then sample at ``t_k = k / rate_hz`` (including t = 0).  As for any Drake
discrete update, a value sampled at ``t_k`` is visible from just after ``t_k``
on; a logger publishing at ``t_k`` sees the sample of ``t_{k-1}``.
"""


import math
from dataclasses import dataclass, field
from functools import partial
from typing import List, Optional

import numpy as np
from pydrake.systems.framework import LeafSystem

from cmd_drake.errors import ParameterError
from cmd_drake.estimation.sensor_kinematics import specific_force
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters
from cmd_drake.validation import count, finite_array, finite_number

#: Default sample rate of every sensor (Hz): the prototype's 1 kHz loop.
DEFAULT_RATE_HZ = 1000.0


# ---------------------------------------------------------------------------
# Validation helpers
# ---------------------------------------------------------------------------
_number = partial(finite_number, error=ParameterError)


def _vec3(name, value):
    return finite_array(name, value, (3,), error=ParameterError)


def _mat3(name, value):
    arr = finite_array(name, value, (3, 3), error=ParameterError)
    if not np.allclose(np.diag(arr), 1.0):
        raise ParameterError(f"{name}: must have a unit diagonal (4.5.2), got {np.diag(arr)}")
    if abs(np.linalg.det(arr)) < 1e-6:
        raise ParameterError(f"{name}: is singular")
    return arr


def _check_common(prefix, p):
    _number(f"{prefix}.rate_hz", p.rate_hz, positive=True)
    count(f"{prefix}.seed", p.seed, error=ParameterError)
    _number(f"{prefix}.noise_std", p.noise_std, nonnegative=True)


def _check_linear_errors(prefix, p):
    _number(f"{prefix}.bias_std", p.bias_std, nonnegative=True)
    _number(f"{prefix}.scale_error_max", p.scale_error_max, nonnegative=True)
    _number(f"{prefix}.cross_axis_max", p.cross_axis_max, nonnegative=True)
    if p.scale_error_max >= 1:
        raise ParameterError(f"{prefix}.scale_error_max: must be below 1, got {p.scale_error_max}")
    if p.bias is not None:
        _vec3(f"{prefix}.bias", p.bias)
    if p.scale is not None:
        s = _vec3(f"{prefix}.scale", p.scale)
        if np.any(s <= 0):
            raise ParameterError(f"{prefix}.scale: must be positive, got {p.scale!r}")
    if p.misalignment is not None:
        _mat3(f"{prefix}.misalignment", p.misalignment)


def _draw_linear_errors(p, rng):
    """(scale S (3), misalignment M (3 x 3), initial bias b0 (3)) given or drawn."""
    # Always draw all three so an explicit value for one leaves the others unchanged.
    s_draw = 1.0 + rng.uniform(-p.scale_error_max, p.scale_error_max, 3)
    m_draw = np.eye(3)
    off = ~np.eye(3, dtype=bool)
    m_draw[off] = rng.uniform(-p.cross_axis_max, p.cross_axis_max, 6)
    b_draw = p.bias_std * rng.standard_normal(3)
    S = s_draw if p.scale is None else np.asarray(p.scale, dtype=float)
    M = m_draw if p.misalignment is None else np.asarray(p.misalignment, dtype=float)
    b = b_draw if p.bias is None else np.asarray(p.bias, dtype=float)
    return S, M, b


# ---------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------
@dataclass
class EncoderParameters:
    """Wheel encoders (4.5.1).

    Attributes
    ----------
    rate_hz : float
        Sample rate (Hz).
    counts_per_rev : int or None
        Quadrature counts per revolution; None takes
        ``params.motor.encoder_counts_per_rev`` (2048 lines x 4 = 8192).
    noise_std : float
        Std of the white angle noise ``omega_i`` of (4.5.1) added before
        quantisation (rad); 0 by default (the thesis: "no drift, and only a
        small amount of quantization error").
    seed : int
        Seed of the noise stream.
    """

    rate_hz: float = DEFAULT_RATE_HZ
    counts_per_rev: Optional[int] = None
    noise_std: float = 0.0
    seed: int = 0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        _check_common("encoders", self)
        if self.counts_per_rev is not None:
            count("encoders.counts_per_rev", self.counts_per_rev, 1, error=ParameterError)


@dataclass
class GyroscopeParameters:
    """Gyroscope error model (4.5.2), MPU9250-class defaults.

    Attributes
    ----------
    rate_hz : float
        Sample rate (Hz).
    noise_std : float
        Std of the white noise per sample (rad/s); 1.75e-3 = 0.1 deg/s, the
        MPU9250's total RMS rate noise at its 92 Hz filter setting.
    bias : list of 3 float or None
        Initial bias ``b_0`` (rad/s) about (p_x, p_y, p_z); None draws
        ``N(0, bias_std^2)`` per axis from the seed.
    bias_std : float
        Std of the drawn initial bias (rad/s); 0.01 rad/s ~ 0.6 deg/s, the
        residual of a start-up calibration (uncalibrated MPU9250: +-5 deg/s).
    bias_random_walk : float
        Rate random walk of the bias (rad/s per sqrt(s)).  2e-5 is a
        placeholder of the MPU9250 class (datasheets give no figure); the
        author's EKF assumes a nearly constant bias (Q_b = 1e-15 per step).
    scale, misalignment : optional
        ``(S_x, S_y, S_z)`` and ``M`` (unit diagonal) of (4.5.2); None draws
        them from the seed within ``scale_error_max`` / ``cross_axis_max``.
    scale_error_max, cross_axis_max : float
        Bounds of the drawn errors: 0.03 and 0.02 (MPU9250).
    seed : int
        Seed of the drawn errors and of the noise.
    """

    rate_hz: float = DEFAULT_RATE_HZ
    noise_std: float = 1.75e-3
    bias: Optional[list[float]] = None
    bias_std: float = 0.01
    bias_random_walk: float = 2e-5
    scale: Optional[list[float]] = None
    misalignment: Optional[list[list[float]]] = None
    scale_error_max: float = 0.03
    cross_axis_max: float = 0.02
    seed: int = 0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        _check_common("gyroscope", self)
        _check_linear_errors("gyroscope", self)
        _number("gyroscope.bias_random_walk", self.bias_random_walk, nonnegative=True)

    @classmethod
    def ideal(cls, **overrides) -> "GyroscopeParameters":
        """A noise-free, unbiased, perfectly aligned gyro (for tests and truth)."""
        kw = dict(noise_std=0.0, bias=[0.0, 0.0, 0.0], bias_random_walk=0.0,
                  scale=[1.0, 1.0, 1.0], misalignment=np.eye(3).tolist())
        kw.update(overrides)
        return cls(**kw)


@dataclass
class AccelerometerParameters:
    """Accelerometer error model and mounting (4.5.3), MPU9250-class defaults.

    Attributes
    ----------
    rate_hz : float
        Sample rate (Hz).
    position : list of 3 float
        Mounting point in the pendulum frame relative to the wheel-axis
        origin of the yaw frame (m): ``(0, 0, h_imu)`` is ``h_imu`` above the
        wheel axis along p_z.  0.1 m is an assumption (the thesis does not
        give the IMU's position).
    noise_std : float
        Std of the white vibration noise per sample (m/s^2); 0.1 m/s^2
        (MPU9250 noise density 300 ug/sqrt(Hz) gives ~0.03 m/s^2; the thesis
        describes vibration in motion as the dominant noise).
    bias : list of 3 float or None
        Constant bias (m/s^2); None draws ``N(0, bias_std^2)`` from the seed.
    bias_std : float
        Std of the drawn bias (m/s^2): 0.05 (~5 mg, a calibrated residual).
    scale, misalignment, scale_error_max, cross_axis_max :
        As for `GyroscopeParameters` (MPU9250: +-3 %, +-2 %).
    seed : int
        Seed of the drawn errors and of the noise.
    """

    rate_hz: float = DEFAULT_RATE_HZ
    position: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.1])
    noise_std: float = 0.1
    bias: Optional[list[float]] = None
    bias_std: float = 0.05
    scale: Optional[list[float]] = None
    misalignment: Optional[list[list[float]]] = None
    scale_error_max: float = 0.03
    cross_axis_max: float = 0.02
    seed: int = 0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        _check_common("accelerometer", self)
        _check_linear_errors("accelerometer", self)
        _vec3("accelerometer.position", self.position)

    @classmethod
    def ideal(cls, **overrides) -> "AccelerometerParameters":
        """A noise-free, unbiased, perfectly aligned accelerometer."""
        kw = dict(noise_std=0.0, bias=[0.0, 0.0, 0.0], scale=[1.0, 1.0, 1.0],
                  misalignment=np.eye(3).tolist())
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def from_calibration(cls, calibration, g: float = 9.81, **overrides):
        """Errors from an accelerometer calibration (bias, scale, misalignment
        as fitted by `cmd_drake.calibration.accelerometer`; bias in g unless
        ``calibration.units == "m/s^2"``)."""
        units = getattr(calibration, "units", "g")
        k = g if units == "g" else 1.0
        kw = dict(bias=(k * np.asarray(calibration.bias, dtype=float)).tolist(),
                  scale=list(map(float, calibration.scale)),
                  misalignment=np.asarray(calibration.misalignment, dtype=float).tolist())
        kw.update(overrides)
        return cls(**kw)


# ---------------------------------------------------------------------------
# Systems
# ---------------------------------------------------------------------------
class _SampledSensor(LeafSystem):
    """A sensor sampled by a periodic discrete update.

    Discrete state group 0 holds the output (``n_out``), group 1 (optional)
    internal state (``n_internal``).  Subclasses implement
    ``_sample(context, internal, initial) -> (output, internal)``.
    """

    def __init__(self, rate_hz, seed, n_out, out_name, n_internal=0, internal_name=None):
        LeafSystem.__init__(self)
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self.seed = int(seed)
        self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, 2]))
        self._out_index = self.DeclareDiscreteState(n_out)
        self._n_internal = n_internal
        if n_internal:
            self._int_index = self.DeclareDiscreteState(n_internal)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._on_sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self._output_port = self.DeclareStateOutputPort(out_name, self._out_index)
        self._internal_port = None
        if n_internal and internal_name:
            self._internal_port = self.DeclareStateOutputPort(internal_name, self._int_index)

    def _initial_internal(self):
        return np.zeros(self._n_internal)

    def _on_initialize(self, context, discrete_state):
        self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, 2]))
        out, internal = self._sample(context, self._initial_internal(), True)
        discrete_state.get_mutable_vector(self._out_index).SetFromVector(out)
        if self._n_internal:
            discrete_state.get_mutable_vector(self._int_index).SetFromVector(internal)

    def _on_sample(self, context, discrete_state):
        internal = (context.get_discrete_state(self._int_index).value()
                    if self._n_internal else None)
        out, internal = self._sample(context, internal, False)
        discrete_state.get_mutable_vector(self._out_index).SetFromVector(out)
        if self._n_internal:
            discrete_state.get_mutable_vector(self._int_index).SetFromVector(internal)


class WheelEncoders(_SampledSensor):
    """Quadrature wheel encoders (4.5.1).

    Input ports ``state`` (8) and ``wheel_angles`` (n_w, relative to the yaw
    frame, from `CmdPlant`); output ``encoder_angles`` (n_w):
    ``step * floor((theta_i - theta_p + omega_i) / step)``, ``step = 2 pi /
    counts_per_rev``, i.e. the count an incremental encoder accumulates from
    zero angle, times the step (floor: a count changes as a line edge is
    crossed).  Held between samples.

    Parameters
    ----------
    params : CmdParameters
        Wheel count and the default ``motor.encoder_counts_per_rev``.
    sensor : EncoderParameters, optional
    """

    def __init__(self, params: CmdParameters | None = None,
                 sensor: EncoderParameters | None = None):
        params = params if params is not None else CmdParameters.prototype()
        sensor = sensor if sensor is not None else EncoderParameters()
        sensor.validate()
        self.params, self.sensor = params, sensor
        n = params.n_w
        self.n_w = n
        counts = sensor.counts_per_rev or params.motor.encoder_counts_per_rev
        self.counts_per_rev = int(counts)
        self.step = 2.0 * math.pi / self.counts_per_rev
        super().__init__(sensor.rate_hz, sensor.seed, n, "encoder_angles")
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)

    def _sample(self, context, internal, initial):
        theta_p = self._state_port.Eval(context)[3]
        theta_e = self._wheel_port.Eval(context) - theta_p
        if self.sensor.noise_std > 0:
            theta_e = theta_e + self.sensor.noise_std * self._rng.standard_normal(self.n_w)
        return self.step * np.floor(theta_e / self.step), None

    def get_state_input_port(self):
        return self._state_port

    def get_wheel_angles_input_port(self):
        return self._wheel_port

    def get_encoder_angles_output_port(self):
        return self._output_port


class Gyroscope(_SampledSensor):
    """Three-axis rate gyro on the pendulum (4.5.2).

    Input ``state`` (8); outputs ``rates`` (3), the measured
    ``m = S M^-1 Omega + b + n`` in the pendulum frame (rad/s, module
    docstring), and ``bias`` (3), the true current bias ``b`` (for
    evaluating an estimator).  Attributes ``scale`` (S), ``misalignment`` (M),
    ``initial_bias`` hold the errors in use.

    Parameters
    ----------
    params : CmdParameters
        Unused by the kinematics; kept for a uniform signature.
    sensor : GyroscopeParameters, optional
    """

    def __init__(self, params: CmdParameters | None = None,
                 sensor: GyroscopeParameters | None = None):
        sensor = sensor if sensor is not None else GyroscopeParameters()
        sensor.validate()
        self.params, self.sensor = params, sensor
        S, M, b0 = _draw_linear_errors(
            sensor, np.random.default_rng(np.random.SeedSequence([sensor.seed, 1])))
        self.scale, self.misalignment, self.initial_bias = S, M, b0
        self.distortion = np.diag(S) @ np.linalg.inv(M)  # S M^-1
        super().__init__(sensor.rate_hz, sensor.seed, 3, "rates", 3, "bias")
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._walk = sensor.bias_random_walk * math.sqrt(self.period)

    def _initial_internal(self):
        return self.initial_bias.copy()

    def _sample(self, context, bias, initial):
        x = self._state_port.Eval(context)
        w = self._rng.standard_normal(6)
        if not initial:
            bias = bias + self._walk * w[3:]
        th, dphi = x[3], x[6]
        omega = np.array([x[7], math.sin(th) * dphi, math.cos(th) * dphi])
        m = self.distortion @ omega + bias + self.sensor.noise_std * w[:3]
        return m, bias

    def get_state_input_port(self):
        return self._state_port

    def get_rates_output_port(self):
        return self._output_port

    def get_bias_output_port(self):
        return self._internal_port


class Accelerometer(_SampledSensor):
    """Three-axis accelerometer on the pendulum (4.5.3).

    Inputs ``state`` (8) and ``wheel_torques`` (n_w, the torques actually
    applied to the plant, i.e. the plant's input); output
    ``specific_force`` (3) in m/s^2, ``m = S M^-1 f + b + n`` with ``f`` of
    `specific_force` (reads ``+g`` along p_z at rest upright).  ``dv`` is
    evaluated with `CmdModel.forward_dynamics` at each sample.

    Parameters
    ----------
    params : CmdParameters
        The robot (for the dynamics and ``g``).
    sensor : AccelerometerParameters, optional
    """

    def __init__(self, params: CmdParameters | None = None,
                 sensor: AccelerometerParameters | None = None):
        params = params if params is not None else CmdParameters.prototype()
        sensor = sensor if sensor is not None else AccelerometerParameters()
        sensor.validate()
        self.params, self.sensor = params, sensor
        self.model = CmdModel(params)
        self.position = np.asarray(sensor.position, dtype=float)
        S, M, b = _draw_linear_errors(
            sensor, np.random.default_rng(np.random.SeedSequence([sensor.seed, 1])))
        self.scale, self.misalignment, self.bias = S, M, b
        self.distortion = np.diag(S) @ np.linalg.inv(M)
        super().__init__(sensor.rate_hz, sensor.seed, 3, "specific_force")
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._torque_port = self.DeclareVectorInputPort("wheel_torques", params.n_w)

    def _sample(self, context, internal, initial):
        x = self._state_port.Eval(context)
        tau = self._torque_port.Eval(context)
        dv = self.model.forward_dynamics(x[:4], x[4:8], tau)
        f = specific_force(x, dv, self.position, self.params.g)
        m = self.distortion @ f + self.bias
        if self.sensor.noise_std > 0:
            m = m + self.sensor.noise_std * self._rng.standard_normal(3)
        return m, None

    def get_state_input_port(self):
        return self._state_port

    def get_wheel_torques_input_port(self):
        return self._torque_port

    def get_specific_force_output_port(self):
        return self._output_port
