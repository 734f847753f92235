"""The prototype's sensors (thesis 4.5): their parameters and error models.

One parameter set per sensor, each a scenario section
(``estimator: {encoders: ..., gyroscope: ..., accelerometer: ...}``):

`EncoderParameters` (4.5.1)
    ``theta_ei = theta_i - theta_p + omega_i``, the wheel angle relative to
    the pendulum body, quantised to the nearest count of ``2 pi /
    counts_per_rev`` (2048 lines x 4 = 8192 counts/rev): the count's edges
    lie half a count either side of the power-up angle, so a robot at rest
    there reads 0 whatever rounding-sized motion it makes.
`GyroscopeParameters` (4.5.2)
    The pendulum's angular velocity in the pendulum frame with scale,
    cross-axis misalignment, a random-walk bias and white noise.
`AccelerometerParameters` (4.5.3)
    The specific force at the sensor's mounting point in the pendulum frame
    with scale, misalignment, bias and vibration noise.

The Drake system that samples all three is
`cmd_drake.systems.sensor_suite.SensorSuite`; what each sensor measures
(frames, signs, kinematics) are the pure functions of
`cmd_drake.estimation.sensor_kinematics`.

Error models
------------
Gyro (4.5.2) and accelerometer (4.5.3) use the thesis' linear model, which
maps a measurement ``m`` to the true value ``y`` as ``y = M S^-1 (m - b)``
with ``S = diag(S_x, S_y, S_z)`` (scale) and ``M`` the cross-axis
misalignment matrix (unit diagonal).  The sensors therefore report

    m = S M^-1 y + b + n,      n ~ N(0, noise_std^2 I) each sample,

the same direction as `cmd_drake.calibration.accelerometer`'s ``distort``, so a
calibration fitted to this sensor recovers ``b``, ``S`` and ``M``.  Scale,
misalignment and bias are given explicitly or drawn per run: ``S_j - 1``
uniform in ``+-scale_error_max`` (MPU9250: +-3 %), each off-diagonal of ``M``
uniform in ``+-cross_axis_max`` (MPU9250: +-2 %), the bias ``N(0,
bias_std^2)`` per axis (`draw_sensor_errors`; `SensorErrors` holds a run's
errors).  The gyro bias follows a
random walk (4.5.2: "largely follow a random walk about zero"),
``b_{k+1} = b_k + bias_random_walk sqrt(dt) w_k``, so ``Var(b_k - b_0) =
bias_random_walk^2 k dt``; the accelerometer bias is constant (4.5.3: "relatively
time and temperature invariant").  `GyroscopeParameters.ideal()` and
`AccelerometerParameters.ideal()` give noise- and error-free sensors.

Randomness lives in the Drake Context
-------------------------------------
Nothing here holds a random generator.  A run's errors are the transform
`draw_sensor_errors` of `N_ERROR_DRAWS` uniform numbers, and the per-sample
noise is standard normal numbers, both read by `SensorSuite` from input ports
that `cmd_drake.config.ekf.add_ekf_sensors` connects to Drake
``RandomSource`` systems; ``Diagram.SetRandomContext(context,
RandomGenerator(seed))`` draws them, so every seed gives its own
reproducible run and Drake's ``RandomSimulation`` / ``MonteCarloSimulation``
work.
"""


from dataclasses import dataclass, field
from functools import partial
from statistics import NormalDist
from typing import List, Optional

import numpy as np

from cmd_drake.errors import ParameterError
from cmd_drake.validation import check_rate, count, finite_array, finite_number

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
    check_rate(f"{prefix}.rate_hz", p.rate_hz, error=ParameterError)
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
    """

    rate_hz: float = DEFAULT_RATE_HZ
    counts_per_rev: Optional[int] = None
    noise_std: float = 0.0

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
        ``N(0, bias_std^2)`` per axis per run.
    bias_std : float
        Std of the drawn initial bias (rad/s); 0.01 rad/s ~ 0.6 deg/s, the
        residual of a start-up calibration (uncalibrated MPU9250: +-5 deg/s).
    bias_random_walk : float
        Rate random walk of the bias (rad/s per sqrt(s)).  2e-5 is a
        placeholder of the MPU9250 class (datasheets give no figure); the
        author's EKF assumes a nearly constant bias (Q_b = 1e-15 per step).
    scale, misalignment : optional
        ``(S_x, S_y, S_z)`` and ``M`` (unit diagonal) of (4.5.2); None draws
        them per run within ``scale_error_max`` / ``cross_axis_max``.
    scale_error_max, cross_axis_max : float
        Bounds of the drawn errors: 0.03 and 0.02 (MPU9250).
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
        Constant bias (m/s^2); None draws ``N(0, bias_std^2)`` per run.
    bias_std : float
        Std of the drawn bias (m/s^2): 0.05 (~5 mg, a calibrated residual).
    scale, misalignment, scale_error_max, cross_axis_max :
        As for `GyroscopeParameters` (MPU9250: +-3 %, +-2 %).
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
# A run's errors
# ---------------------------------------------------------------------------
#: Uniform draws per run (`draw_sensor_errors`): for the gyroscope, then the
#: accelerometer, 3 scale, 6 misalignment and 3 bias draws.
N_ERROR_DRAWS = 24
#: Uniform draws are kept this far from 0 and 1 (the bias's inverse normal).
_U_MARGIN = 1e-15
_OFF_DIAGONAL = ~np.eye(3, dtype=bool)
#: The standard normal's inverse CDF (the standard library's: importing
#: scipy.special for three draws per sensor costs the run ~0.25 s of imports).
_NORMAL = NormalDist()


def _linear_errors(p, u):
    """(scale S (3), misalignment M (3 x 3), bias b (3)) of the parameters
    ``p`` for the 12 uniform draws ``u``: given values win, the others are
    drawn (always from the same draws, so giving one leaves the others)."""
    u = np.clip(np.asarray(u, dtype=float), _U_MARGIN, 1.0 - _U_MARGIN)
    S = 1.0 + p.scale_error_max * (2.0 * u[0:3] - 1.0)
    M = np.eye(3)
    M[_OFF_DIAGONAL] = p.cross_axis_max * (2.0 * u[3:9] - 1.0)
    b = p.bias_std * np.array([_NORMAL.inv_cdf(x) for x in u[9:12]])
    if p.scale is not None:
        S = np.asarray(p.scale, dtype=float)
    if p.misalignment is not None:
        M = np.asarray(p.misalignment, dtype=float)
    if p.bias is not None:
        b = np.asarray(p.bias, dtype=float)
    return S, M, b


@dataclass
class SensorErrors:
    """The errors of one run of the gyroscope (4.5.2) and the accelerometer
    (4.5.3): scale ``S`` (3), misalignment ``M`` (3 x 3, unit diagonal) and
    bias (3) each; the gyro's bias is its value at the start (it then walks)."""

    gyro_scale: np.ndarray
    gyro_misalignment: np.ndarray
    gyro_initial_bias: np.ndarray
    accel_scale: np.ndarray
    accel_misalignment: np.ndarray
    accel_bias: np.ndarray

    #: Length of `to_vector`.
    SIZE = 30

    @classmethod
    def none(cls) -> "SensorErrors":
        """No errors: unit scale, no misalignment, no bias."""
        z, one, eye = np.zeros(3), np.ones(3), np.eye(3)
        return cls(one, eye, z, one.copy(), eye.copy(), z.copy())

    @property
    def gyro_distortion(self) -> np.ndarray:
        """``S M^-1``: the reading of a true rate ``Omega`` is ``S M^-1 Omega + b``."""
        return np.diag(self.gyro_scale) @ np.linalg.inv(self.gyro_misalignment)

    @property
    def accel_distortion(self) -> np.ndarray:
        """``S M^-1`` of the accelerometer."""
        return np.diag(self.accel_scale) @ np.linalg.inv(self.accel_misalignment)

    def gyro_correction(self) -> np.ndarray:
        """``M S^-1`` of the gyro (4.5.2): the matrix a perfect calibration
        applies to the readings, ``Omega = M S^-1 (m - b)``."""
        return np.linalg.inv(self.gyro_distortion)

    def accelerometer_correction(self):
        """``(M S^-1, b)`` of the accelerometer (4.5.3): a perfect calibration,
        ``f = M S^-1 (m - b)``."""
        return np.linalg.inv(self.accel_distortion), np.array(self.accel_bias, dtype=float)

    def to_vector(self) -> list:
        """The 30 numbers ``S_g, M_g (row-major), b_g, S_a, M_a, b_a``."""
        return [float(v) for part in (self.gyro_scale, self.gyro_misalignment,
                                      self.gyro_initial_bias, self.accel_scale,
                                      self.accel_misalignment, self.accel_bias)
                for v in np.ravel(part)]

    @classmethod
    def from_vector(cls, v) -> "SensorErrors":
        """The inverse of `to_vector`."""
        v = np.asarray(v, dtype=float)
        return cls(v[0:3].copy(), v[3:12].reshape(3, 3).copy(), v[12:15].copy(),
                   v[15:18].copy(), v[18:27].reshape(3, 3).copy(), v[27:30].copy())

    def summary(self) -> dict:
        """JSON-friendly entries for a run's summary."""
        return {"gyro_scale": [float(v) for v in self.gyro_scale],
                "gyro_misalignment": np.asarray(self.gyro_misalignment).tolist(),
                "gyro_initial_bias_rad_s": [float(v) for v in self.gyro_initial_bias],
                "accelerometer_scale": [float(v) for v in self.accel_scale],
                "accelerometer_misalignment": np.asarray(self.accel_misalignment).tolist(),
                "accelerometer_bias_m_s2": [float(v) for v in self.accel_bias]}


def draw_sensor_errors(gyroscope: "GyroscopeParameters", accelerometer: "AccelerometerParameters",
                       u) -> SensorErrors:
    """A run's `SensorErrors` from `N_ERROR_DRAWS` uniform numbers in [0, 1)
    (module docstring): ``S_j = 1 + scale_error_max (2 u - 1)``, each
    off-diagonal of ``M`` ``cross_axis_max (2 u - 1)``, the bias ``bias_std
    Phi^-1(u)``; explicit ``scale``, ``misalignment`` or ``bias`` are used as
    given.  ``u = 0.5`` everywhere gives no error."""
    u = np.asarray(u, dtype=float)
    if u.shape != (N_ERROR_DRAWS,):
        raise ParameterError(f"sensor error draws: need {N_ERROR_DRAWS} numbers, got {u.shape}")
    Sg, Mg, bg = _linear_errors(gyroscope, u[:12])
    Sa, Ma, ba = _linear_errors(accelerometer, u[12:])
    return SensorErrors(Sg, Mg, bg, Sa, Ma, ba)
