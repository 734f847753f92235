"""The thesis' extended Kalman filter (4.6) as a discrete Drake LeafSystem.

Filter (`EkfCore`, pure numpy; `CmdEkf`, the LeafSystem; `SensorEkf`, the
sensors and the filter in one system)
---------------------------------------------------------------------------
State ``x = (theta_p, vx, vy, b_p, b_q)``, input the gyro rates
``u = (p, q, r)``, measurements the ``n_w`` encoder angles, the gravity
direction ``(a_y, a_z) / ||(a_y, a_z)||`` of the accelerometer and the
pseudo-measurement "no rotation about b_y" (4.6.7) -- the process and
measurement models ``f, F, h, H`` of `cmd_drake.estimation.ekf_model` (which
match the author's generated functions), evaluated inline here for speed and
checked against that module by the tests.  One step, at each new sensor
sample (time ``t``, ``dt = t - t_prev``):

1. correct the readings with the calibration the filter is given:
   ``u = T_g m_g`` (gyro, bias left to the filter), ``a = T_a (m_a - b_a)``
   (4.5.2-4.5.3); identity by default; with ``acceleration_compensation =
   "model"`` (default; not in the thesis) subtract from ``a`` the specific
   force of the body's own motion predicted by the dynamics;
2. predict ``x- = f(x, u)``, ``P- = F P F^T + Q dt / T`` (``Q`` is per step
   at the nominal period ``T = 1 / rate_hz``; a longer gap scales it).  With
   ``velocity_model = "body"`` this is the author's ``f``; the default
   ``"inertial"`` (not in the thesis) also rotates ``(vx, vy)`` by
   ``-dt dphi`` (see `EkfParameters`);
3. update with ``z = (theta_e, a_y / n, a_z / n, 0)``: ``S = H P- H^T + R``,
   ``K = P- H^T S^-1``, ``x = x- + K (z - h(x-))``, ``P = (I - K H) P-``
   (symmetrised), the accelerometer rows of ``R`` scaled by
   ``1 + exp(K_a | ||a|| - g |)`` (4.6: "the accelerometer is trusted less
   when acceleration other than that due to gravity is measured");
4. the pose by dead reckoning (4.6): ``phi`` integrated from the gyro's yaw
   rate ``dphi = sin(theta_p)(q - b_q) + cos(theta_p)(r - b_r)`` (4.6.7), and
   ``(x, y)`` by the inertial-frame inverse kinematics evaluated at the
   time-varying ``phi``: over the step the body velocity ``(vx, vy)`` (the
   updated estimate) is held and ``phi`` moves linearly by
   ``delta = dphi dt``, which integrates exactly to

       (x, y) += dt R(phi_prev) [[s(delta), -c(delta)], [c(delta), s(delta)]] (vx, vy),
       s(delta) = sin(delta) / delta,  c(delta) = (1 - cos(delta)) / delta.

``b_r`` is unobservable (4.6) and fixed: "set to a constant value measured
while the system is stationary" (`EkfParameters.b_r`).  The encoders alone do
not separate ``vy`` from ``b_p`` (their columns of H are both constant across
the wheels), so ``b_p`` is learnt through the accelerometer's pitch.

Faulty readings (`cmd_drake.systems.faults` injects them; `EkfCore.step`
documents each rule; every rule is counted in the ``diagnostics`` output and
the run's summary, and none fires on the nominal scenarios):

* a non-finite reading is rejected, never used: a non-finite gyro reading
  skips the whole step (it is the filter's input; the next good step spans
  the gap, ``dt`` from the time stamps), a non-finite encoder or
  accelerometer reading only that sensor's rows;
* encoder angles whose time stamp (the sensors' ``reading_times``) is not
  newer than the last ones are no new data (a dropout): the encoder rows are
  skipped instead of reading a zero increment as "the wheels stopped", and
  the first new angles after a gap only re-synchronise;
* an encoder row whose residual is more than ``encoder_gate_sigmas`` (6)
  standard deviations of its innovation off is gated out (a stuck encoder,
  and its jump when it comes free; nominal residuals stay below 2.1 sigma on
  every scenario in diagrams/);
* an accelerometer reading that repeats the previous one bit for bit is
  stale (a stuck sensor: a MEMS reading has noise), its rows skipped
  (``reject_repeated_accelerometer``; switch off for noise-free sensors);
* a gyro bias step is detected from a persistent pitch (or zero-rate)
  residual and the bias covariance re-opened (`EkfCore._detect_bias_fault`).

A sample with the same time stamp as the previous one is ignored.

Noise (`EkfParameters`; rows of Q and R in the units of the state and of z)
---------------------------------------------------------------------------
The author's values (`AUTHOR_Q`, `AUTHOR_R_*`, issue 4): ``Q = diag(1e-11, 5,
5, 1e-15, 1e-15)`` per step, ``R = 100`` per encoder, 10 per accelerometer row
and 10 for the pseudo-measurement.  They are not physical variances (an
encoder increment's quantisation variance is ``step^2 / 6 = 1e-7 rad^2``);
only ratios within a group matter and the author tuned them "by trial and
error".  The defaults here (`DEFAULT_Q` etc.) are tuned in simulation
against the sensor models of `cmd_drake.systems.sensors`; how, and what each
choice costs, is in the docstring of `EkfParameters`.

Timing
------
`CmdEkf` updates periodically at ``rate_hz`` and processes the held readings
of its inputs (`cmd_drake.systems.sensor_suite.SensorSuite` samples at the
same instants, so the filter works on the sample taken one period earlier:
the pipeline latency of a real sample-then-compute loop).  `SensorEkf` does
both in one event, in that order (filter the held sample, then take the
next), which is why it gives the same estimate as the pair.  Its
``estimated_state`` output is the posterior propagated from the sample time
to the current time with the last rates (``theta_p += tau dtheta_p``,
``phi += tau dphi``, ``(x, y) += tau R(phi) (vx, vy)``, ``tau = t - t_sample``
<= 2 periods), so a consumer (the controller) and a logger see an estimate of
*now*, not of one or two samples ago.

Cost (CPU time, this machine, 2 shared cores, so +-30 %; run
``benchmarks/bench_estimation.py``).  One `EkfCore.step` in the loop's
configuration ~32 us standalone (was ~53 us): small numpy work on
preallocated arrays (F P F^T, H P, H P H^T, LAPACK ``dposv`` for S^-1, the
P update), everything of size 3 or 4 in Python scalars, the model's
acceleration compensation a scalar function (`specific_force_function`,
4.5 us instead of 15 us), Q and R as full matrices so that each is one
addition, the bookkeeping in two slice reads and writes.  The balance
scenario closed on the estimate runs at ~6.3x real time (was ~4.5x; on the
true state ~27x): per simulated millisecond the plant's three RK3
evaluations between the 1 kHz events (~40 us), the filter step (~40 us in
the loop), the sensors' sample (~18 us) and the event's port evaluations
(~20 us).  The results are those of the slower code to rounding (10 s of
balance.yaml: largest state difference 3e-16, estimate 2e-17).
"""


import dataclasses
import math
from dataclasses import dataclass, field
from typing import List, Optional, Union

import numpy as np
from pydrake.systems.framework import LeafSystem
from scipy.linalg.lapack import dposv as _dposv

from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.faults import SensorFault, validate_faults
from cmd_drake.systems.sensor_suite import specific_force_function
from cmd_drake.systems.sensors import (AccelerometerParameters, EncoderParameters,
                                       GyroscopeParameters)

N_X = 5

#: The author's process noise (issue 4), per 1 kHz step.
AUTHOR_Q = (1e-11, 5.0, 5.0, 1e-15, 1e-15)
#: The author's measurement noise: per encoder, per accelerometer row, pseudo-measurement.
AUTHOR_R_ENCODER, AUTHOR_R_ACCELEROMETER, AUTHOR_R_PSEUDO = 100.0, 10.0, 10.0

#: Tuned defaults (see `EkfParameters`).
DEFAULT_Q = (1e-10, 1e-5, 1e-5, 1e-13, 1e-13)
DEFAULT_R_ENCODER = 1e-6
DEFAULT_R_ACCELEROMETER = 1e-2
DEFAULT_R_PSEUDO = 1e-4
DEFAULT_ACCELEROMETER_GAIN = 1.0
#: ``EkfParameters.acceleration_compensation`` choices.
ACCELERATION_COMPENSATION = ("none", "model")
#: ``EkfParameters.velocity_model`` choices.
VELOCITY_MODELS = ("body", "inertial")
#: ``EkfEstimatorConfig.calibrated`` choices (``true`` is ``"ideal"``, ``false`` ``"none"``).
CALIBRATION_MODES = ("ideal", "fitted", "none")


def _number(where, value, *, positive=False, nonnegative=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{where}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{where}: must be finite, got {value!r}")
    if positive and value <= 0:
        raise ParameterError(f"{where}: must be positive, got {value!r}")
    if nonnegative and value < 0:
        raise ParameterError(f"{where}: must be >= 0, got {value!r}")
    return value


def _array(where, value, shape):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: must hold numbers, got {value!r}") from None
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{where}: must be {' x '.join(map(str, shape))} finite numbers, "
                             f"got {value!r}")
    return arr


@dataclass
class EkfParameters:
    """Noise, initial covariance and sensor corrections of the EKF (4.6).

    Attributes
    ----------
    rate_hz : float
        Update rate (Hz); 1 kHz as on the prototype.
    Q : list of 5 float
        Process-noise diagonal per step at ``rate_hz`` for
        ``(theta_p, vx, vy, b_p, b_q)`` (rad^2, (m/s)^2, (m/s)^2, (rad/s)^2,
        (rad/s)^2).  Default ``(1e-10, 1e-5, 1e-5, 1e-13, 1e-13)``:
        ``theta_p``: 3e-12 is the integrated gyro noise (1.75e-3 rad/s for
        1 ms); 1e-10 also covers the gyro's residual scale error.  Velocity:
        a random walk of 3.2 mm/s per ms, i.e. accelerations of ~3 m/s^2.
        Biases: the gyro's random walk (2e-5 rad/s/sqrt(s) gives 4e-13 per
        ms) rounded down, so the bias estimates settle.
    r_encoder : float
        Variance of each encoder row (rad^2).  Default 1e-6: 10x the
        quantisation variance of an increment (``step^2 / 6``, step =
        2 pi / 8192) to cover the velocity's change within a step.
    r_accelerometer : float
        Variance of each of the two gravity-direction rows at ``|a| = g``
        (before the factor ``1 + exp(...)``, which is 2 there).  Default 1e-2.
        The sensor's own noise (0.1 m/s^2) is 1e-4 in these rows, but the
        reading is dominated by the body's acceleration (``dvy / g`` and the
        lever arm's ``r ddtheta_p / g``: up to 0.5 rad of apparent tilt while
        the LQR catches a 0.3 rad lean).  With ``acceleration_compensation =
        "model"`` most of that is removed; 1e-2 leaves a factor 100 for model
        error (friction, cogging, the estimate's own error).  Measured on
        balance.yaml (6 seeds) and a 30 s random drive: 0.1 / 1e-2 / 1e-3
        give a worst final |y - 1| of 14 / 9 / 7 mm and a drive RMS pitch
        error of 6.2e-4 / 2.2e-4 / 1.9e-4 rad; ``Q[0]`` 1e-10 or 1e-9 makes
        no measurable difference.
    r_pseudo : float
        Variance of the zero-rate pseudo-measurement ((rad/s)^2); sets the
        rate of ``b_q -> b_q`` (4.6).  Default 1e-4 (the gyro's noise is
        3e-6; a CMD pitched on rough ground would need more).
    accelerometer_gain : float
        ``K`` of ``1 + exp(K | ||a|| - g |)`` in s^2/m (the thesis' "K >> 1"
        with ``|a|`` in g would be ``K / g`` here).  Default 1.
    initial_covariance : float
        ``P_0 = initial_covariance I`` (thesis Fig 4.20: 1e2, "unknown
        initial conditions").
    initial_bias : list of 2 float
        Initial ``(b_p, b_q)`` estimate (rad/s).
    b_r : float
        The fixed gyro bias about p_z (rad/s), measured at rest (4.6).
    gyro_correction : 3 x 3 or None
        ``T_g = M S^-1`` of the gyro (4.5.2); the filter estimates the biases
        of the corrected rates.  None: identity.
    accelerometer_correction : 3 x 3 or None, accelerometer_bias : 3 or None
        ``T_a = M S^-1`` and ``b`` (m/s^2) of the accelerometer (4.5.3),
        e.g. from `with_accelerometer_calibration`.  None: identity / zero.
    g : float or None
        Gravity (m/s^2) for the noise scale; None: the robot's ``g``.
    acceleration_compensation : {"model", "none"}
        ``"none"`` is the thesis' filter: the accelerometer's reading is
        taken as gravity plus noise.  ``"model"`` (default, an addition to
        the thesis) first subtracts the specific force the body's own motion
        produces at the sensor, predicted by the dynamics (3.2.36) at the
        estimate with the torque command (`EkfCore._dynamic_acceleration`).
        It assumes the robot is free on its wheels: held by hand or lying on
        the ground, use ``"none"``.  Without it the balance scenario (a
        0.3 rad lean, unknown initial state) falls: the catch accelerates the
        base at ~5 m/s^2 and tilts the apparent vertical by up to 0.5 rad
        (see the module docstring of `tests/test_estimation_loop.py`).
    accelerometer_position : list of 3 float
        The accelerometer's mounting point in the pendulum frame (m), for the
        compensation's lever-arm terms (the scenario passes the sensor's).
    velocity_model : {"inertial", "body"}
        ``"body"`` is the author's process model: the body-frame velocity
        ``(vx, vy)`` is a random walk (``f`` leaves it unchanged).  A robot
        driving straight while it turns then has a body-frame velocity that
        rotates, which the random walk tracks with a lag (~7 ms with the
        default noise); in the world frame that lag is a constant velocity
        error, and the dead reckoning drifts: 0.19 m in 6 s on
        inertial_velocity.yaml (1.4 m/s at 6 rad/s).  ``"inertial"``
        (default, an addition to the thesis) makes the *inertial* velocity the
        random walk: the prediction rotates ``(vx, vy)`` by ``-dt dphi`` with
        the gyro's yaw rate, ``F`` gaining the rotation and its derivatives
        in ``theta_p`` and ``b_q``.  Final dead-reckoning error body ->
        inertial: inertial_velocity.yaml 0.188 -> 0.020 m, pirouette.yaml
        0.055 -> 0.006 m, square.yaml 0.038 -> 0.004 m, balance.yaml 1.4 mm
        either way.
    bias_fault_detection : bool
        Detect gyro bias steps and re-open the bias covariance
        (`EkfCore._detect_bias_fault`; an addition to the thesis).  Without
        it a 0.05 rad/s step about p_x during balance.yaml leaves the pitch
        estimate 0.03 rad off for the rest of the run and the robot 0.39 m
        off its target; with it the error peaks at 0.013 rad and is below
        0.01 rad 0.4 s after the step.
    pitch_residual_threshold : float
        Threshold of the low-passed accelerometer pitch residual (rad).
        Default 0.006; a 0.05 rad/s step reaches it in ~0.2 s.
    rate_residual_threshold : float
        Threshold of the low-passed zero-rate residual (rad/s).
    residual_time_constant_s : float
        Time constant of both low-pass filters (s).
    bias_reset_std : float
        Std the bias covariance is re-opened with (rad/s).
    reject_repeated_accelerometer : bool
        Skip an accelerometer reading equal, bit for bit, to the previous
        one (a stuck sensor; noise makes a repeat impossible otherwise).
        Switch off for noise-free simulated accelerometers.
    encoder_gate_sigmas : float
        Innovation gate of each encoder row, in standard deviations of its
        innovation (0: off).  Default 6; nominal residuals stay below 2.1.
    """

    rate_hz: float = 1000.0
    Q: List[float] = field(default_factory=lambda: list(DEFAULT_Q))
    r_encoder: float = DEFAULT_R_ENCODER
    r_accelerometer: float = DEFAULT_R_ACCELEROMETER
    r_pseudo: float = DEFAULT_R_PSEUDO
    accelerometer_gain: float = DEFAULT_ACCELEROMETER_GAIN
    initial_covariance: float = 100.0
    initial_bias: List[float] = field(default_factory=lambda: [0.0, 0.0])
    b_r: float = 0.0
    gyro_correction: Optional[List[List[float]]] = None
    accelerometer_correction: Optional[List[List[float]]] = None
    accelerometer_bias: Optional[List[float]] = None
    g: Optional[float] = None
    acceleration_compensation: str = "model"
    velocity_model: str = "inertial"
    accelerometer_position: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.1])
    bias_fault_detection: bool = True
    pitch_residual_threshold: float = 0.006
    rate_residual_threshold: float = 0.01
    residual_time_constant_s: float = 0.1
    bias_reset_std: float = 0.1
    reject_repeated_accelerometer: bool = True
    encoder_gate_sigmas: float = 6.0

    def __post_init__(self):
        self.validate()

    def validate(self, where: str = "ekf") -> None:
        _number(f"{where}.rate_hz", self.rate_hz, positive=True)
        q = _array(f"{where}.Q", self.Q, (N_X,))
        if np.any(q < 0):
            raise ParameterError(f"{where}.Q: the diagonal must be >= 0, got {list(self.Q)}")
        for name in ("r_encoder", "r_accelerometer", "r_pseudo", "initial_covariance"):
            _number(f"{where}.{name}", getattr(self, name), positive=True)
        _number(f"{where}.accelerometer_gain", self.accelerometer_gain, nonnegative=True)
        _array(f"{where}.initial_bias", self.initial_bias, (2,))
        _number(f"{where}.b_r", self.b_r)
        for name in ("gyro_correction", "accelerometer_correction"):
            value = getattr(self, name)
            if value is not None:
                T = _array(f"{where}.{name}", value, (3, 3))
                if abs(np.linalg.det(T)) < 1e-6:
                    raise ParameterError(f"{where}.{name}: is singular")
        if self.accelerometer_bias is not None:
            _array(f"{where}.accelerometer_bias", self.accelerometer_bias, (3,))
        if self.g is not None:
            _number(f"{where}.g", self.g, positive=True)
        if self.acceleration_compensation not in ACCELERATION_COMPENSATION:
            raise ParameterError(
                f"{where}.acceleration_compensation: must be one of "
                f"{', '.join(ACCELERATION_COMPENSATION)}, got {self.acceleration_compensation!r}")
        _array(f"{where}.accelerometer_position", self.accelerometer_position, (3,))
        if self.velocity_model not in VELOCITY_MODELS:
            raise ParameterError(f"{where}.velocity_model: must be one of "
                                 f"{', '.join(VELOCITY_MODELS)}, got {self.velocity_model!r}")
        for name in ("bias_fault_detection", "reject_repeated_accelerometer"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{where}.{name}: must be true or false, "
                                     f"got {getattr(self, name)!r}")
        _number(f"{where}.encoder_gate_sigmas", self.encoder_gate_sigmas, nonnegative=True)
        for name in ("pitch_residual_threshold", "rate_residual_threshold",
                     "residual_time_constant_s", "bias_reset_std"):
            _number(f"{where}.{name}", getattr(self, name), positive=True)

    @classmethod
    def author(cls, **overrides) -> "EkfParameters":
        """The author's Q and R (issue 4), otherwise the defaults."""
        kw = dict(Q=list(AUTHOR_Q), r_encoder=AUTHOR_R_ENCODER,
                  r_accelerometer=AUTHOR_R_ACCELEROMETER, r_pseudo=AUTHOR_R_PSEUDO)
        kw.update(overrides)
        return cls(**kw)

    def replace(self, **changes) -> "EkfParameters":
        import dataclasses
        return dataclasses.replace(self, **changes)

    def with_accelerometer_calibration(self, calibration, g: float = 9.81) -> "EkfParameters":
        """A copy correcting the accelerometer with a calibration of
        `cmd_drake.calibration.accelerometer` (``a = M S^-1 (a_m - b)``; its
        bias is in g, converted with ``g``)."""
        k = g if getattr(calibration, "units", "g") == "g" else 1.0
        return self.replace(
            accelerometer_correction=np.asarray(calibration.matrix, dtype=float).tolist(),
            accelerometer_bias=(k * np.asarray(calibration.bias, dtype=float)).tolist())

    def with_pendulum_calibration(self, calibration) -> "EkfParameters":
        """A copy dividing the gyro's p axis by the scale identified on the
        free swing (`cmd_drake.calibration.pendulum`, ``gyro_scale`` =
        measured / true about the wheel axis), composed with any existing
        ``gyro_correction``."""
        T = np.eye(3) if self.gyro_correction is None else np.asarray(self.gyro_correction)
        D = np.diag([1.0 / float(calibration.gyro_scale), 1.0, 1.0])
        return self.replace(gyro_correction=(D @ T).tolist())


# ----------------------------------------------------------------------------
# The filter, pure numpy
# ----------------------------------------------------------------------------
#: The bias-step detector's margin over the residual mean's noise (`EkfCore`).
DETECTION_SIGMAS = 5.0
#: Entries of the ``diagnostics`` output of `CmdEkf` / `SensorEkf`.
DIAGNOSTICS = ("steps", "rejected_readings", "encoder_updates_skipped",
               "accelerometer_updates_skipped", "bias_resets", "encoder_rows_gated")


def _all_finite(values) -> bool:
    """True when every float of the list ``values`` is finite (a sum first:
    one call in the common case)."""
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


class EkfCore:
    """One EKF (module docstring) operating on a flat state vector ``s``.

    Layout of ``s`` (`size` = 25 + 2 n_w + 25 numbers, ``I_*`` attributes):

    ``s[0:5]`` x = (theta_p, vx, vy, b_p, b_q); ``s[5:8]`` pose (x, y, phi);
    ``s[8:10]`` the last bias-corrected rates (dtheta_p, dphi); ``s[10]`` the
    time of the last processed sample; ``s[11]`` 1 once a first sample is
    held; ``s[12]`` steps done; ``s[13]`` readings rejected (non-finite);
    ``s[14:14+n_w]`` the previous encoder angles; ``s[14+n_w:14+2n_w]`` the
    wheel torques held when that sample was taken; ``I_T_ENC`` the time
    stamp of the previous encoder angles; ``I_SKIP_ENC``, ``I_SKIP_ACC``
    encoder and accelerometer updates skipped (no new data, or a
    non-finite or unusable reading); ``I_M_TH``, ``I_M_Q``, ``I_V_TH`` the
    bias-fault detector's low-passed residuals and variance, ``I_RESETS``
    its resets; ``I_ACC_PREV`` (3) the previous accelerometer reading;
    ``I_GATED`` encoder rows gated out; then P (5 x 5, row-major).

    Parameters
    ----------
    params : CmdParameters
        Wheel layout (W of (3.1.8)) and ``g``.
    ekf : EkfParameters
    """

    I_X, I_POSE, I_RATES, I_T, I_INIT, I_STEPS, I_REJECTED, I_THETA = 0, 5, 8, 10, 11, 12, 13, 14

    def __init__(self, params: CmdParameters, ekf: EkfParameters):
        from cmd_drake.model.kinematics import CmdKinematics
        ekf.validate()
        self.params, self.ekf = params, ekf
        n = params.n_w
        self.n_w = n
        self.n_z = n + 3
        self.W = np.ascontiguousarray(CmdKinematics(params).wheel_matrix)
        self.I_TAU = self.I_THETA + n
        self.I_T_ENC = self.I_TAU + n
        self.I_SKIP_ENC = self.I_T_ENC + 1
        self.I_SKIP_ACC = self.I_T_ENC + 2
        # bias-fault detector: low-passed pitch and rate residuals, the pitch
        # residual's low-passed square deviation, resets done
        self.I_M_TH, self.I_M_Q, self.I_V_TH, self.I_RESETS = range(self.I_T_ENC + 3,
                                                                     self.I_T_ENC + 7)
        self.I_ACC_PREV = self.I_T_ENC + 7        # the previous accelerometer reading (3)
        self.I_GATED = self.I_T_ENC + 10          # encoder rows gated out
        self.I_P = self.I_T_ENC + 11
        self.size = self.I_P + N_X * N_X
        self.period = 1.0 / ekf.rate_hz
        self.Q = np.asarray(ekf.Q, dtype=float)
        self.g = float(ekf.g if ekf.g is not None else params.g)
        self.K_a = float(ekf.accelerometer_gain)
        self.b_r = float(ekf.b_r)
        self.Tg = None if ekf.gyro_correction is None else np.asarray(ekf.gyro_correction, float)
        self.Ta = (None if ekf.accelerometer_correction is None
                   else np.asarray(ekf.accelerometer_correction, float))
        self.ba = None if ekf.accelerometer_bias is None else np.asarray(ekf.accelerometer_bias,
                                                                         float)
        # preallocated work arrays
        self._H = np.zeros((self.n_z, N_X))
        self._y = np.zeros(self.n_z)
        self._R = np.zeros(self.n_z)
        self._R[:n] = ekf.r_encoder
        self._R[n + 2] = ekf.r_pseudo
        self._r_acc = float(ekf.r_accelerometer)
        self._v3 = np.zeros(3)
        self._F = np.eye(N_X)
        self._FT = self._F.T                     # a view: follows F
        self._ye = self._y[:n]                   # views into the work arrays
        self._H0 = self._H[:n, 0]
        self._H4 = self._H[:n, 4]
        self._Hn = self._H[:n]
        self._Rm = np.diag(self._R)              # R as a matrix: S = H P H^T + R_m
        self._Qm = np.zeros((N_X, N_X))
        self.inertial_velocity = ekf.velocity_model == "inertial"
        self._dt = None
        self._set_step(self.period)
        self.compensate = ekf.acceleration_compensation == "model"
        self.r_acc_mount = np.asarray(ekf.accelerometer_position, dtype=float)
        self._r_mount = [float(v) for v in ekf.accelerometer_position]
        self._x8 = [0.0] * 8
        self.detect = ekf.bias_fault_detection
        self.reject_repeated = ekf.reject_repeated_accelerometer
        self.gate2 = float(ekf.encoder_gate_sigmas) ** 2
        self._gate_floor = self.gate2 * float(ekf.r_encoder)
        self._alpha = self.period / float(ekf.residual_time_constant_s)
        # variance of a white residual's low-passed mean: var(e) alpha / 2;
        # a reset needs |mean| > DETECTION_SIGMAS of its standard deviation
        self._k2 = DETECTION_SIGMAS ** 2 * 0.5 * self._alpha
        self._thr_th = float(ekf.pitch_residual_threshold)
        self._thr_q = float(ekf.rate_residual_threshold)
        self._reset_var = float(ekf.bias_reset_std) ** 2
        self._armed_var = 1e-2 * self._reset_var
        if self.compensate:
            from cmd_drake.model.dynamics import CmdModel
            self.model = CmdModel(params)
            self._body_force = specific_force_function(self.model, self._r_mount, 0.0)

    def _set_step(self, dt):
        """Cache the parts of F, Q and H that depend on dt only."""
        n = self.n_w
        self._dt = dt
        self._F[0, 3] = -dt
        self._Q_step = self.Q * (dt / self.period)
        self._Qm[np.diag_indices(N_X)] = self._Q_step
        self._W_dt = dt * self.W
        self._W_dt_rows = [tuple(row) for row in self._W_dt.tolist()]
        self._Wphi_dt = dt * self.W[:, 2]
        H = self._H
        H[:n, 1] = dt * self.W[:, 0]
        H[:n, 2] = dt * self.W[:, 1]
        H[:n, 3] = dt
        self._HT = H.T                           # a view: follows H

    # -- state ---------------------------------------------------------------
    def initial_state(self, initial_state=None) -> np.ndarray:
        """``s`` for an initial estimate ``[x, y, phi, theta_p, vx, vy, dphi,
        dtheta_p]`` (8; default zeros) and ``P_0``, no sample held yet."""
        x8 = np.zeros(8) if initial_state is None else _array("initial_state", initial_state, (8,))
        s = np.zeros(self.size)
        s[0:3] = x8[3:6]
        s[3:5] = self.ekf.initial_bias
        s[5:8] = x8[0:3]
        s[8] = x8[7]
        s[9] = x8[6]
        s[self.I_T] = -math.inf
        s[self.I_T_ENC] = -math.inf
        s[self.I_P:] = (self.ekf.initial_covariance * np.eye(N_X)).ravel()
        return s

    def forget_sample(self, s) -> None:
        """Keep the estimate in ``s`` but forget any held sample (the next
        one is taken as the first)."""
        s[self.I_INIT] = 0
        s[self.I_T] = -math.inf
        s[self.I_T_ENC] = -math.inf

    def diagnostics(self, s) -> list:
        """The `DIAGNOSTICS` counters of ``s``."""
        return [s[self.I_STEPS], s[self.I_REJECTED], s[self.I_SKIP_ENC], s[self.I_SKIP_ACC],
                s[self.I_RESETS], s[self.I_GATED]]

    def estimate(self, s, t=None) -> np.ndarray:
        """The full state estimate ``[p, v]`` (8) from ``s``, propagated from
        the sample time to ``t`` (module docstring) when ``t`` is given."""
        th, vx, vy = s[0], s[1], s[2]
        x, y, phi = s[5], s[6], s[7]
        dth, dphi = s[8], s[9]
        if t is not None and s[self.I_INIT] > 0:
            tau = t - s[self.I_T]
            if tau > 0:
                c, sn = math.cos(phi), math.sin(phi)
                x += tau * (c * vx - sn * vy)
                y += tau * (sn * vx + c * vy)
                phi += tau * dphi
                th += tau * dth
        return np.array([x, y, phi, th, vx, vy, dphi, dth])

    def _dynamic_acceleration(self, s, dt, u, tau) -> np.ndarray:
        """The specific force the accelerometer senses besides gravity,
        predicted by the model (3.2.36) at the estimate with the commanded
        torques: ``specific_force(x, dv, r, g=0)`` (`cmd_drake.systems.sensors`),
        ``dv = forward_dynamics(p, v, tau)``, with ``theta_p`` propagated to
        the sample and the gyro's bias-corrected rates."""
        th = s[0] + dt * (u[0] - s[3])
        sn, cs = math.sin(th), math.cos(th)
        dphi = sn * (u[1] - s[4]) + cs * (u[2] - self.b_r)
        x8 = [0.0, 0.0, 0.0, th, s[1], s[2], dphi, u[0] - s[3]]
        return np.array(self._body_force(x8, tau))

    def covariance(self, s) -> np.ndarray:
        return s[self.I_P:].reshape(N_X, N_X)

    def _detect_bias_fault(self, P, m_th, m_q, v_th, resets, e_th, weight, e_q):
        """Bias-step detection and covariance reset (an addition to the thesis).

        With the default Q the bias estimates are nearly frozen (``Q_b`` is
        the gyro's slow random walk) and the pitch follows the gyro (the
        accelerometer's gain is ~1e-4 per step), so a gyro bias *step* would
        be learnt over tens of seconds while the pitch estimate drifts with
        it.  A step shows as a persistent residual: the pitch residual of
        the (compensated) accelerometer ``sin(theta_a - theta_p-)`` and the
        zero-rate pseudo-measurement's ``-omega_by``, each low-passed with
        ``residual_time_constant_s`` (the accelerometer's weighted by its
        trust ``2 / (1 + exp(K | ||a|| - g |))``, so vibration and hard
        accelerations count less).  The pitch residual must also stand out
        of its own noise: its low-passed mean must exceed `DETECTION_SIGMAS`
        standard deviations of such a mean, estimated from the residual's
        running variance (vibration raises the variance, a bias step only the
        mean).  When one passes its threshold while its
        bias is "known" (variance below 1 % of ``bias_reset_std^2``: not
        during the initial convergence from P_0, nor right after a reset),
        the filter re-opens ``P`` for that bias (``bias_reset_std^2``) and,
        for b_p, the pitch (twice the residual, squared): the bias is re-learnt
        as from an unknown start.  Nominal runs never reach the thresholds
        (the tests check that no reset happens there), so they are unaffected.
        """
        a = self._alpha
        if e_th is not None:
            d = weight * (e_th - m_th)
            m_th += a * d
            v_th += a * (d * (e_th - m_th) - v_th)
        m_q += a * (e_q - m_q)
        if abs(m_th) > self._thr_th and m_th * m_th > self._k2 * v_th \
                and P[3, 3] < self._armed_var:
            P[3, 3] += self._reset_var
            P[0, 0] += 4.0 * m_th * m_th
            resets += 1
            m_th = 0.0
        if abs(m_q) > self._thr_q and P[4, 4] < self._armed_var:
            P[4, 4] += self._reset_var
            resets += 1
            m_q = 0.0
        return m_th, m_q, v_th, resets

    # -- one step --------------------------------------------------------------
    def step(self, s, t, theta_e, gyro, accel, tau=None, t_encoder=None) -> int:
        """Process one sample taken at time ``t``, updating ``s`` in place.

        Parameters
        ----------
        s : ndarray (`size`)
        t : float
            Time the readings were taken.
        theta_e, gyro, accel : ndarray (n_w), (3), (3)
            Encoder angles, gyro rates, specific force.
        tau : ndarray (n_w), optional
            The wheel-torque command in effect when the sample was taken
            (for ``acceleration_compensation = "model"``; None: no
            compensation this step).
        t_encoder : float, optional
            Time stamp of the encoder angles (default ``t``).  Angles no
            newer than the previous ones are not new data (a dropout): the
            encoder rows are skipped, not read as a zero increment; the first
            new angles after a gap only re-synchronise the previous angles.

        Returns
        -------
        int
            1 filtered, 0 ignored (first sample or a repeated time stamp),
            -1 rejected (a non-finite gyro reading or time: the step is
            skipped; the next one spans the gap).  A non-finite encoder or
            accelerometer reading only skips its own rows.  Every non-finite
            reading counts in ``s[I_REJECTED]``; skipped encoder and
            accelerometer updates in ``s[I_SKIP_ENC]`` / ``s[I_SKIP_ACC]``.
        """
        n = self.n_w
        p_, q_, r_ = (gyro if self.Tg is None else self.Tg @ gyro).tolist()
        isfinite = math.isfinite
        if not (isfinite(t) and (isfinite(p_ + q_ + r_) or _all_finite([p_, q_, r_]))):
            s[self.I_REJECTED] += 1
            return -1
        te = theta_e if isinstance(theta_e, list) else theta_e.tolist()
        enc_ok = isfinite(sum(te)) or _all_finite(te)
        t_enc = t if t_encoder is None else float(t_encoder)
        I_THETA, I_T_ENC, I_P = self.I_THETA, self.I_T_ENC, self.I_P
        (th, vx, vy, b_p, b_q, xp, yp, phi, _, _, t_prev, init, steps,
         rejected) = s[0:14].tolist()
        if init == 0:
            if enc_ok:
                s[I_THETA:I_THETA + n] = te
                s[I_T_ENC] = t_enc
            else:
                s[self.I_REJECTED] += 1
            s[self.I_T] = t
            s[self.I_INIT] = 1
            return 0
        dt = t - t_prev
        if not dt > 0:
            return 0
        # the bookkeeping scalars after the angles and torques (layout above)
        (t_enc_prev, skip_enc, skip_acc, m_th, m_q, v_th, resets, ap0, ap1, ap2,
         gated) = s[I_T_ENC:I_P].tolist()
        # which measurement groups this step uses
        use_enc = False
        if not enc_ok:
            rejected += 1
            skip_enc += 1
        elif t_enc > t_enc_prev:                # new encoder data
            if t_enc_prev == t_prev:
                use_enc = True
            else:                               # after a gap: re-synchronise
                s[I_THETA:I_THETA + n] = te
                t_enc_prev = t_enc
                skip_enc += 1
        else:                                   # no new data (a dropout)
            skip_enc += 1
        a_x, a_y, a_z = accel.tolist() if isinstance(accel, np.ndarray) else accel
        use_acc = isfinite(a_x + a_y + a_z) or _all_finite([a_x, a_y, a_z])
        if use_acc and (self.ba is not None or self.Ta is not None):
            a = accel if self.ba is None else accel - self.ba
            if self.Ta is not None:
                a = self.Ta @ a
            a_x, a_y, a_z = a.tolist()
        if not use_acc:
            rejected += 1
        elif self.reject_repeated:
            if ap0 == a_x and ap1 == a_y and ap2 == a_z:
                use_acc = False                 # a stuck sensor: no new data
            else:
                ap0, ap1, ap2 = a_x, a_y, a_z
        if abs(dt - self._dt) > 1e-9 * self._dt:   # a gap (or a new rate)
            self._set_step(dt)
        b_r = self.b_r
        if use_acc and tau is not None and self.compensate:
            # subtract the specific force of the body's own motion (3.2.36)
            tp = th + dt * (p_ - b_p)
            sn, cs = math.sin(tp), math.cos(tp)
            x8 = self._x8
            x8[3], x8[4], x8[5] = tp, vx, vy
            x8[6] = sn * (q_ - b_q) + cs * (r_ - b_r)
            x8[7] = p_ - b_p
            fx, fy, fz = self._body_force(x8, tau)
            a_x, a_y, a_z = a_x - fx, a_y - fy, a_z - fz
        P = s[I_P:].reshape(N_X, N_X)          # P, row-major (a view)

        # -- predict: x- = f(x, u), P- = F P F^T + Q
        if self.inertial_velocity:
            # (vx, vy) rotated by -delta, delta = dt dphi (module docstring)
            sn, cs = math.sin(th), math.cos(th)
            qq, rr = q_ - b_q, r_ - b_r
            d = dt * (sn * qq + cs * rr)
            sd, cd = math.sin(d), math.cos(d)
            dvx_dd = -sd * vx + cd * vy
            dvy_dd = -cd * vx - sd * vy
            vx, vy = cd * vx + sd * vy, -sd * vx + cd * vy
            F = self._F
            F[1, 1] = F[2, 2] = cd
            F[1, 2], F[2, 1] = sd, -sd
            dd_dth, dd_dbq = dt * (cs * qq - sn * rr), -dt * sn
            F[1, 0], F[1, 4] = dvx_dd * dd_dth, dvx_dd * dd_dbq
            F[2, 0], F[2, 4] = dvy_dd * dd_dth, dvy_dd * dd_dbq
            np.add(F @ P @ self._FT, self._Qm, out=P)
        else:   # the author's f: F = I with F[0, 3] = -dt
            P[0, :] -= dt * P[3, :]
            P[:, 0] -= dt * P[:, 3]
            P += self._Qm
        th += dt * (p_ - b_p)

        # -- measurement model at x- (cmd_drake.estimation.ekf_model.h, H)
        sn, cs = math.sin(th), math.cos(th)
        qq, rr = q_ - b_q, r_ - b_r
        dphi = sn * qq + cs * rr
        omega_by = cs * qq - sn * rr
        dthp = p_ - b_p
        y = self._y
        H = self._H
        if use_enc:
            # h_i = theta_prev_i + dt (W_i (vx, vy, dphi) - dtheta_p), in scalars
            c0 = dt * dthp
            ye = [(e_ - p0) - (w0 * vx + w1 * vy + w2 * dphi) + c0 for e_, p0, (w0, w1, w2)
                  in zip(te, s[I_THETA:I_THETA + n].tolist(), self._W_dt_rows)]
            y[:n] = ye
            np.multiply(self._Wphi_dt, omega_by, out=self._H0)
            np.multiply(self._Wphi_dt, -sn, out=self._H4)
        else:   # no encoder rows this step: zero rows leave P and x untouched
            self._ye[:] = 0.0
            self._Hn[:] = 0.0
        ayz = math.hypot(a_y, a_z) if use_acc else 0.0
        if ayz > 0:
            y[n] = a_y / ayz - sn
            y[n + 1] = a_z / ayz - cs
            dev = abs(math.sqrt(a_x * a_x + ayz * ayz) - self.g)
            trust = 1.0 + math.exp(min(self.K_a * dev, 700.0))
            r_acc = self._r_acc * trust
            H[n, 0] = cs
            H[n + 1, 0] = -sn
        else:   # no (usable) pitch information in this reading: drop the rows
            y[n] = y[n + 1] = 0.0
            H[n, 0] = H[n + 1, 0] = 0.0
            r_acc = self._r_acc
            skip_acc += 1
        if self.detect:
            m_th, m_q, v_th, resets = self._detect_bias_fault(
                P, m_th, m_q, v_th, resets, (a_y * cs - a_z * sn) / ayz if ayz > 0 else None,
                2.0 / trust if ayz > 0 else 0.0, -omega_by)
        Rm = self._Rm
        Rm[n, n] = Rm[n + 1, n + 1] = r_acc
        y[n + 2] = -omega_by
        H[n + 2, 0] = -sn * qq - cs * rr
        H[n + 2, 4] = -cs

        # -- update: S = H P H^T + R, K^T = S^-1 H P, x += K y, P -= K H P
        HP = H @ P                              # nz x 5
        S = HP @ self._HT
        S += Rm
        if use_enc and self.gate2 > 0 and max(map(abs, ye)) ** 2 > self._gate_floor:
            # innovation gate: an encoder row whose residual is more than
            # encoder_gate_sigmas standard deviations off is an outlier (a
            # stuck encoder, or its jump when it comes free): skip that row.
            # (S_ii >= r_encoder, so below gate * sqrt(r_encoder) no row can be.)
            d = S.diagonal().tolist()
            out = [i for i in range(n) if ye[i] * ye[i] > self.gate2 * d[i]]
            for i in out:
                HP[i, :] = 0.0
                S[i, :] = 0.0
                S[:, i] = 0.0
                S[i, i] = Rm[i, i]
                y[i] = 0.0
            gated += len(out)
        _, Kt, info = _dposv(S, HP)
        if not use_enc:                         # restore the cached encoder columns
            self._set_step(dt)
        s[I_T_ENC:I_P] = (t_enc_prev, skip_enc, skip_acc, m_th, m_q, v_th, resets, ap0, ap1,
                          ap2, gated)
        if info != 0:                           # not positive definite: skip the update
            s[self.I_REJECTED] = rejected + 1
            return -1
        dx0, dx1, dx2, dx3, dx4 = (y @ Kt).tolist()
        P -= HP.T @ Kt
        P += P.T
        P *= 0.5
        th += dx0
        vx += dx1
        vy += dx2
        b_p += dx3
        b_q += dx4

        # -- dead reckoning of the pose with the posterior (4.6)
        sn, cs = math.sin(th), math.cos(th)
        dphi = sn * (q_ - b_q) + cs * rr
        d = dphi * dt
        if abs(d) > 1e-4:
            sd, cd = math.sin(d) / d, (1.0 - math.cos(d)) / d
        else:
            d2 = d * d
            sd, cd = 1.0 - d2 / 6.0, d * (0.5 - d2 / 24.0)
        bx = dt * (sd * vx - cd * vy)
        by = dt * (cd * vx + sd * vy)
        cp, sp = math.cos(phi), math.sin(phi)
        s[0:14] = (th, vx, vy, b_p, b_q, xp + (cp * bx - sp * by), yp + (sp * bx + cp * by),
                   phi + d, p_ - b_p, dphi, t, 1.0, steps + 1, rejected)
        if use_enc:
            s[I_THETA:I_THETA + n] = te
            s[I_T_ENC] = t_enc
        return 1


# ----------------------------------------------------------------------------
# The LeafSystems
# ----------------------------------------------------------------------------
def _declare_estimate_outputs(system, index, offset=0):
    """The filter's outputs, computed from ``s = xd[index][offset:offset +
    core.size]`` (and, for the estimate, the time)."""
    core = system.core
    end = offset + core.size

    def s_of(context):
        return context.get_discrete_state(index).value()[offset:end]

    def calc_estimate(context, output):
        output.SetFromVector(core.estimate(s_of(context), context.get_time()))

    def calc_bias(context, output):
        s = s_of(context)
        output.SetFromVector([s[3], s[4], core.b_r])

    def calc_covariance(context, output):
        output.SetFromVector(np.diag(core.covariance(s_of(context))))

    def calc_diagnostics(context, output):
        output.SetFromVector(core.diagnostics(s_of(context)))

    xd = {system.xd_ticket()}
    system._est_port = system.DeclareVectorOutputPort(
        "estimated_state", 8, calc_estimate,
        prerequisites_of_calc={system.time_ticket(), system.xd_ticket()})
    system._bias_port = system.DeclareVectorOutputPort(
        "bias_estimates", 3, calc_bias, prerequisites_of_calc=xd)
    system._cov_port = system.DeclareVectorOutputPort(
        "covariance", N_X, calc_covariance, prerequisites_of_calc=xd)
    system._diag_port = system.DeclareVectorOutputPort(
        "diagnostics", len(DIAGNOSTICS), calc_diagnostics, prerequisites_of_calc=xd)


class _EstimateOutputs:
    """Getters of the filter's output ports (`_declare_estimate_outputs`)."""

    def get_estimated_state_output_port(self):
        return self._est_port

    def get_bias_estimates_output_port(self):
        return self._bias_port

    def get_covariance_output_port(self):
        return self._cov_port

    def get_diagnostics_output_port(self):
        return self._diag_port


class CmdEkf(_EstimateOutputs, LeafSystem):
    """The EKF of 4.6 as a discrete system (module docstring).

    Input ports
        ``encoder_angles`` (n_w, rad), ``gyro_rates`` (3, rad/s),
        ``specific_force`` (3, m/s^2), each held by the sensor between
        samples; ``sample_time`` (1, s), the time the held readings were
        taken -- optional: unconnected, a reading is taken to be one period
        old; ``reading_times`` (3, s), optional: the time stamp of each
        sensor's reading (`SensorSuite`), of which the filter uses the
        encoders' to notice a dropout; ``wheel_torques`` (n_w, N m),
        optional: the torque command (for the acceleration compensation).
    Output ports
        ``estimated_state`` (8): ``[x, y, phi, theta_p, vx, vy, dphi,
        dtheta_p]`` propagated to the current time; ``bias_estimates`` (3):
        ``(b_p, b_q, b_r)`` (rad/s; ``b_r`` fixed); ``covariance`` (5): the
        diagonal of P; ``diagnostics`` (len `DIAGNOSTICS`): steps filtered,
        readings rejected (non-finite), encoder and accelerometer updates
        skipped.  None depends on an input (no feedthrough).

    Parameters
    ----------
    params : CmdParameters
    ekf : EkfParameters, optional
    initial_state : array_like (8), optional
        The initial estimate (default zeros: "all states initialised at the
        origin", Fig 4.20).
    """

    def __init__(self, params: CmdParameters | None = None, ekf: EkfParameters | None = None,
                 initial_state=None):
        LeafSystem.__init__(self)
        params = params if params is not None else CmdParameters.prototype()
        ekf = ekf if ekf is not None else EkfParameters()
        self.params, self.ekf = params, ekf
        self.core = EkfCore(params, ekf)
        self.n_w = params.n_w
        self.period = self.core.period
        self._s0 = self.core.initial_state(initial_state)
        self._enc_port = self.DeclareVectorInputPort("encoder_angles", self.n_w)
        self._gyro_port = self.DeclareVectorInputPort("gyro_rates", 3)
        self._acc_port = self.DeclareVectorInputPort("specific_force", 3)
        self._time_port = self.DeclareVectorInputPort("sample_time", 1)
        self._stamps_port = self.DeclareVectorInputPort("reading_times", 3)
        self._torque_port = self.DeclareVectorInputPort("wheel_torques", self.n_w)
        self._index = self.DeclareDiscreteState(self._s0)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._on_update)
        _declare_estimate_outputs(self, self._index)

    def set_initial_estimate(self, context, initial_state) -> None:
        """Reset the filter in ``context`` to an initial estimate (8) and P_0."""
        context.get_mutable_discrete_state(self._index).SetFromVector(
            self.core.initial_state(initial_state))

    def _on_initialize(self, context, discrete_state):
        # Keep whatever estimate the context was given (set_initial_estimate)
        # but forget any held sample.
        self.core.forget_sample(discrete_state.get_mutable_vector(self._index).get_mutable_value())

    def _on_update(self, context, discrete_state):
        # discrete_state holds a copy of the current state: update it in place
        s = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        if self._time_port.HasValue(context):
            t = float(self._time_port.Eval(context)[0])
        else:
            t = context.get_time() - self.period
        t_enc = None
        if self._stamps_port.HasValue(context):
            t_enc = float(self._stamps_port.Eval(context)[0])
        core = self.core
        i = core.I_TAU
        tau = None
        if self._torque_port.HasValue(context):
            # the command in effect when the held sample was taken is the one
            # read at the previous update (module docstring)
            tau = s[i:i + self.n_w].copy()
        core.step(s, t, self._enc_port.Eval(context), self._gyro_port.Eval(context),
                  self._acc_port.Eval(context), tau, t_enc)
        if tau is not None:
            s[i:i + self.n_w] = self._torque_port.Eval(context)

    # -- ports ---------------------------------------------------------------
    def get_encoder_angles_input_port(self):
        return self._enc_port

    def get_gyro_rates_input_port(self):
        return self._gyro_port

    def get_specific_force_input_port(self):
        return self._acc_port

    def get_sample_time_input_port(self):
        return self._time_port

    def get_reading_times_input_port(self):
        return self._stamps_port

    def get_wheel_torques_input_port(self):
        return self._torque_port


class SensorEkf(_EstimateOutputs, LeafSystem):
    """`SensorSuite` and `CmdEkf` fused into one discrete system: one 1 kHz
    event filters the held sample and then takes the next one.

    Exactly the pair ``SensorSuite -> CmdEkf`` wired by `add_ekf_estimator`
    with ``fused: false`` (same readings, same estimate: a test checks they
    agree to 1e-12), at a fraction of the cost: one Python event per period
    instead of two and no port evaluations between sensor and filter (the
    readings stay in this system's state).  The price is modularity: to run
    the filter on other readings (a log, another sensor model) use
    `CmdEkf`.

    Input ports
        ``state`` (8), ``wheel_angles`` (n_w): from `CmdPlant`;
        ``wheel_torques`` (n_w): the torques applied to the plant (the
        accelerometer's physics); ``torque_command`` (n_w), optional: the
        command the filter's acceleration compensation uses.
    Output ports
        The filter's (`CmdEkf`): ``estimated_state``, ``bias_estimates``,
        ``covariance``, ``diagnostics``; the sensors' (`SensorSuite`):
        ``encoder_angles``, ``gyro_rates``, ``specific_force``,
        ``sample_time``, ``reading_times``, ``gyro_bias``, ``sampled_state``.

    Parameters
    ----------
    params : CmdParameters
    sensors : SensorModels
        The sensor models (`cmd_drake.systems.sensor_suite.SensorModels`).
    ekf : EkfParameters
        The filter (its ``rate_hz`` must equal the sensors').
    initial_state : array_like (8), optional
        The initial estimate.
    """

    def __init__(self, params: CmdParameters, sensors, ekf: EkfParameters,
                 initial_state=None):
        LeafSystem.__init__(self)
        self.params, self.ekf, self.sensor_models = params, ekf, sensors
        self.core = core = EkfCore(params, ekf)
        if abs(core.period - sensors.period) > 1e-12 * sensors.period:
            raise ParameterError(f"ekf.rate_hz: must equal the sensors' rate "
                                 f"{sensors.rate_hz}, got {ekf.rate_hz}")
        n = self.n_w = params.n_w
        self.period = sensors.period
        # layout of the one discrete state vector: [filter s | readings]
        o = core.size
        self._sl_enc = slice(o, o + n)
        self._sl_gyro = slice(o + n, o + n + 3)
        self._sl_acc = slice(o + n + 3, o + n + 6)
        self._i_t = o + n + 6
        self._i_stamps = o + n + 7                  # 3 stamps
        self._sl_walk = slice(o + n + 10, o + n + 13)
        self._sl_bias = slice(o + n + 13, o + n + 16)
        self._sl_x = slice(o + n + 16, o + n + 24)
        size = o + n + 24
        v0 = np.zeros(size)
        v0[:o] = core.initial_state(initial_state)
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        self._torque_port = self.DeclareVectorInputPort("wheel_torques", n)
        self._command_port = self.DeclareVectorInputPort("torque_command", n)
        self._index = self.DeclareDiscreteState(v0)
        self.DeclareInitializationDiscreteUpdateEvent(self._on_initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._on_update)
        _declare_estimate_outputs(self, self._index)
        xd = {self.xd_ticket()}
        index = self._index

        def reading(sl):
            def calc(context, output):
                output.SetFromVector(context.get_discrete_state(index).value()[sl])
            return calc

        ports = {}
        for name, sl in (("encoder_angles", self._sl_enc), ("gyro_rates", self._sl_gyro),
                         ("specific_force", self._sl_acc),
                         ("sample_time", slice(self._i_t, self._i_t + 1)),
                         ("reading_times", slice(self._i_stamps, self._i_stamps + 3)),
                         ("gyro_bias", self._sl_bias), ("sampled_state", self._sl_x)):
            ports[name] = self.DeclareVectorOutputPort(name, sl.stop - sl.start, reading(sl),
                                                       prerequisites_of_calc=xd)
        self._reading_ports = ports

    # -- events --------------------------------------------------------------
    def set_initial_estimate(self, context, initial_state) -> None:
        """Reset the filter in ``context`` to an initial estimate (8) and P_0."""
        v = context.get_mutable_discrete_state(self._index).get_mutable_value()
        v[:self.core.size] = self.core.initial_state(initial_state)

    def _sample(self, context, v, first):
        models = self.sensor_models
        t = context.get_time()
        o = self._sl_enc.start
        previous = None
        if not first and not models.faults.empty:
            previous = (v[self._sl_enc].copy(), v[self._sl_gyro].copy(), v[self._sl_acc].copy())
        x = self._state_port.Eval(context)
        enc, gyro, acc, walk, bias, fresh = models.sample(
            t, x, self._wheel_port.Eval(context), self._torque_port.Eval(context),
            None if first else v[self._sl_walk].tolist(), previous)
        t_enc = t if fresh else float(v[self._i_t + 1])
        # one write of the readings block (layout in __init__)
        v[o:self._sl_x.start] = enc + gyro + acc + [t, t_enc, t, t] + walk + bias
        v[self._sl_x] = x

    def _on_initialize(self, context, discrete_state):
        v = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        self.core.forget_sample(v)
        self.sensor_models.reset()
        self._sample(context, v, True)

    def _on_update(self, context, discrete_state):
        v = discrete_state.get_mutable_vector(self._index).get_mutable_value()
        core = self.core
        s = v[:core.size]
        # 1. filter the sample held since the previous period (CmdEkf._on_update)
        i, n = core.I_TAU, self.n_w
        tau = s[i:i + n].tolist() if self._command_port.HasValue(context) else None
        o = self._sl_enc.start
        held = v[o:o + n + 8].tolist()          # enc, gyro, acc, t, t_enc
        core.step(s, held[n + 6], held[:n], v[self._sl_gyro], v[self._sl_acc], tau,
                  held[n + 7])
        if tau is not None:
            s[i:i + n] = self._command_port.Eval(context)
        # 2. take the next sample (SensorSuite._on_sample)
        self._sample(context, v, False)

    # -- calibration the estimator may be given (the sensors') ---------------
    @property
    def gyro_initial_bias(self):
        return self.sensor_models.gyro_initial_bias

    def gyro_correction(self):
        return self.sensor_models.gyro_correction()

    def accelerometer_correction(self):
        return self.sensor_models.accelerometer_correction()

    # -- ports ---------------------------------------------------------------
    def get_state_input_port(self):
        return self._state_port

    def get_wheel_angles_input_port(self):
        return self._wheel_port

    def get_wheel_torques_input_port(self):
        return self._torque_port

    def get_torque_command_input_port(self):
        return self._command_port

    def get_encoder_angles_output_port(self):
        return self._reading_ports["encoder_angles"]

    def get_gyro_rates_output_port(self):
        return self._reading_ports["gyro_rates"]

    def get_specific_force_output_port(self):
        return self._reading_ports["specific_force"]

    def get_sample_time_output_port(self):
        return self._reading_ports["sample_time"]

    def get_reading_times_output_port(self):
        return self._reading_ports["reading_times"]

    def get_gyro_bias_output_port(self):
        return self._reading_ports["gyro_bias"]

    def get_sampled_state_output_port(self):
        return self._reading_ports["sampled_state"]


# ----------------------------------------------------------------------------
# Scenario configuration and wiring
# ----------------------------------------------------------------------------
@dataclass
class EkfEstimatorConfig:
    """A scenario's ``estimator: {type: ekf, ...}``: sensors and filter.

    Attributes
    ----------
    type : str
        ``"ekf"``.
    seed : int
        Seeds all three sensors: the encoders get ``3 seed``, the gyroscope
        ``3 seed + 1``, the accelerometer ``3 seed + 2`` (their own ``seed``
        fields are overridden, so one number reproduces a run).
    rate_hz : float
        Rate of the sensors and of the filter (Hz), 1 kHz as on the prototype.
    calibrated : {true, "ideal", "fitted", false, "none"}
        What the filter knows of the sensors' errors (`CALIBRATION_MODES`).
        ``true`` / ``"ideal"`` (default): the exact inverse of the simulated
        sensors' scale and misalignment (gyro and accelerometer), the
        accelerometer's bias and, as ``b_r``, the gyro's bias about p_z at
        the start -- more than any procedure delivers.  ``"fitted"``: the
        result of the thesis' procedures (4.5) run on the same seeded sensors
        (`cmd_drake.calibration.simulated`): an ellipsoid fit of the
        accelerometer at rest in 200 orientations, its tilt about p_x and p_y
        aligned hanging at rest from the wheel axis (theta_p = pi; the
        rotation about p_z stays unobservable), the gyro matrix from a free
        swing against the encoders and one known turn about p_y and p_z,
        ``b_r`` and the initial ``(b_p, b_q)`` from a 2 s standstill average.
        ``false`` / ``"none"``: ``filter``'s corrections as given (identity
        by default) and ``filter.b_r``.  Seed 0, ideal / fitted / none:
        balance_ekf.yaml theta_p RMS estimate error 4.1e-4 / 1.2e-3 /
        3.0e-2 rad, final ``|y - 1|`` 0.7 / 12.7 / 401 mm; gap_navigation
        tracking RMS 7.1 / 9.99 / 113 mm.  ``fitted`` meets the bounds for
        seed 0 but gap's 1 cm only by 8 um, a margin set by the assumed
        turn-axis error (2 mrad), so the default stays ``ideal`` (the full
        table is in `cmd_drake.calibration.simulated`).
    initial_estimate : list of 8 float or None
        The filter's initial estimate.  None: the true initial pose
        ``(x, y, phi)`` (the robot starts where it is told it is) with
        ``theta_p`` and every velocity 0 (unknown, as in Fig 4.20).
    filter : EkfParameters
        Noise, P_0 and corrections.
    encoders, gyroscope, accelerometer :
        The sensor models (`cmd_drake.systems.sensors`).
    accelerometer_calibration : str or None
        A YAML written by ``cmd-drake calibrate accelerometer`` (path relative
        to the working directory): the simulated accelerometer takes its bias,
        scale and misalignment from it (the prototype's measured errors) and
        the filter corrects with it.
    pendulum_calibration : str or None
        A YAML written by ``cmd-drake calibrate pendulum``: the simulated
        gyro's scale about p_x is its ``gyro_scale`` and the filter divides
        by it (the other axes keep the gyroscope section's scale, or 1).
    faults : list of SensorFault
        Faults of the sensors' readings, scheduled in time
        (`cmd_drake.systems.faults`; default none).
    fused : bool
        True (default): sensors and filter as one system (`SensorEkf`, one
        event per period, ~2x faster); False: `SensorSuite` -> `CmdEkf`.
        Same readings and estimate either way.
    """

    type: str = "ekf"
    seed: int = 0
    rate_hz: float = 1000.0
    calibrated: Union[bool, str] = True
    initial_estimate: Optional[List[float]] = None
    filter: EkfParameters = field(default_factory=EkfParameters)
    encoders: EncoderParameters = field(default_factory=EncoderParameters)
    gyroscope: GyroscopeParameters = field(default_factory=GyroscopeParameters)
    accelerometer: AccelerometerParameters = field(default_factory=AccelerometerParameters)
    accelerometer_calibration: Optional[str] = None
    pendulum_calibration: Optional[str] = None
    faults: List[SensorFault] = field(default_factory=list)
    fused: bool = True

    def validate(self, where: str = "estimator") -> None:
        if self.type != "ekf":
            raise ParameterError(f"{where}.type: must be 'ekf', got {self.type!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise ParameterError(f"{where}.seed: must be a non-negative integer, got {self.seed!r}")
        _number(f"{where}.rate_hz", self.rate_hz, positive=True)
        self.calibration_mode(where)
        if self.initial_estimate is not None:
            _array(f"{where}.initial_estimate", self.initial_estimate, (8,))
        self.filter.validate(f"{where}.filter")
        for name in ("encoders", "gyroscope", "accelerometer"):
            try:
                getattr(self, name).validate()
            except ParameterError as e:
                raise ParameterError(f"{where}.{e}") from None
        for name in ("accelerometer_calibration", "pendulum_calibration"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise ParameterError(f"{where}.{name}: must be a file name, got {value!r}")
        if not isinstance(self.fused, bool):
            raise ParameterError(f"{where}.fused: must be true or false, got {self.fused!r}")
        # channel ranges need n_w: checked again when the sensors are built
        validate_faults(self.faults, 1 << 30, f"{where}.faults")

    def calibration_mode(self, where: str = "estimator") -> str:
        """``calibrated`` as one of ``"ideal"``, ``"fitted"``, ``"none"``."""
        c = self.calibrated
        if c is True or c is False:
            return "ideal" if c else "none"
        if isinstance(c, str) and c in CALIBRATION_MODES:
            return c
        raise ParameterError(f"{where}.calibrated: must be true, false or one of "
                             f"{', '.join(CALIBRATION_MODES)}, got {c!r}")

    def calibrations(self):
        """``(AccelerometerCalibration or None, PendulumCalibration or None)``
        loaded from the files (`CalibrationError`, one line, if one is bad)."""
        from cmd_drake.calibration import AccelerometerCalibration, PendulumCalibration
        acc = pend = None
        if self.accelerometer_calibration is not None:
            acc = AccelerometerCalibration.load(self.accelerometer_calibration)
        if self.pendulum_calibration is not None:
            pend = PendulumCalibration.load(self.pendulum_calibration)
        return acc, pend

    def sensor_parameters(self, g: float = 9.81, calibrations=None):
        """(encoders, gyroscope, accelerometer) with the seeds of ``seed`` and
        the errors of the calibration files."""
        import dataclasses
        s = int(self.seed)
        acc_cal, pend_cal = calibrations if calibrations is not None else self.calibrations()
        enc = dataclasses.replace(self.encoders, seed=3 * s)
        gyro = dataclasses.replace(self.gyroscope, seed=3 * s + 1)
        acc = dataclasses.replace(self.accelerometer, seed=3 * s + 2)
        if acc_cal is not None:
            from_cal = AccelerometerParameters.from_calibration(acc_cal, g=g)
            acc = dataclasses.replace(acc, bias=from_cal.bias, scale=from_cal.scale,
                                      misalignment=from_cal.misalignment)
        if pend_cal is not None:
            scale = [1.0, 1.0, 1.0] if gyro.scale is None else list(gyro.scale)
            scale[0] = float(pend_cal.gyro_scale)
            gyro = dataclasses.replace(gyro, scale=scale)
        return enc, gyro, acc


#: Start of the window of the summary's estimate errors (s): the filter's
#: initial convergence from P_0 is left out (`estimation_summary`).
SETTLE_S = 1.0


@dataclass
class EkfEstimator:
    """The pieces `add_ekf_estimator` adds to a diagram (and its loggers)."""

    sensors: object
    ekf: object
    filter: EkfParameters
    info: dict
    loggers: dict = field(default_factory=dict)

    def add_loggers(self, builder, period: float) -> None:
        """Log the estimate, the bias estimates, the true gyro bias, the
        covariance diagonal and the diagnostics every ``period`` (s), named
        ``*_logger``."""
        from pydrake.systems.primitives import LogVectorOutput
        ports = {"estimated_state": self.ekf.get_estimated_state_output_port(),
                 "bias_estimates": self.ekf.get_bias_estimates_output_port(),
                 "covariance": self.ekf.get_covariance_output_port(),
                 "diagnostics": self.ekf.get_diagnostics_output_port(),
                 "true_gyro_bias": self.sensors.get_gyro_bias_output_port()}
        for name, port in ports.items():
            logger = LogVectorOutput(port, builder, period)
            logger.set_name(f"{name}_logger")
            self.loggers[name] = (logger, port)

    def collect(self, root_context, times) -> dict:
        """The logs at ``times`` (the state log's times; a final sample at
        the end time is evaluated from the ports when the loggers miss it)."""
        out = {}
        for name, (logger, port) in self.loggers.items():
            log = logger.FindLog(root_context)
            data = log.data().T.copy()
            if data.shape[0] < len(times):
                sys_ctx = port.get_system().GetMyContextFromRoot(root_context)
                data = np.vstack([data, port.Eval(sys_ctx)[None, :]])
            out[name] = data[:len(times)]
        out["true_gyro_bias_filter_frame"] = self.bias_in_filter_frame(out["true_gyro_bias"])
        diag = self.ekf.get_diagnostics_output_port()
        d = diag.Eval(self.ekf.GetMyContextFromRoot(root_context))
        out["steps"], out["rejected"] = int(d[0]), int(d[1])
        out["encoder_skipped"], out["accelerometer_skipped"] = int(d[2]), int(d[3])
        out["bias_resets"], out["encoder_rows_gated"] = int(d[4]), int(d[5])
        return out

    def bias_in_filter_frame(self, gyro_bias) -> np.ndarray:
        """The gyro bias (rows (N, 3) or (3,)) as the filter estimates it: the
        bias of the corrected rates, ``T_g b``."""
        T = self.ekf.core.Tg
        b = np.asarray(gyro_bias, dtype=float)
        return b if T is None else b @ T.T


def estimation_summary(times, states, logs, settle_s: float = SETTLE_S) -> dict:
    """Summary entries of an EKF run (`cmd_drake.runner`'s summary.json).

    ``rms_theta_p_estimate_error_rad`` and ``max_abs_theta_p_estimate_error_rad``
    over ``t >= min(settle_s, t_end / 2)``; ``final_position_estimate_error_m``
    (dead reckoning: ``|(x, y)_hat - (x, y)|`` at the end),
    ``final_yaw_estimate_error_rad``, ``rms_velocity_estimate_error_m_s``
    (``vx``, ``vy``), ``final_gyro_bias_estimate_error_rad_s`` (``b_p``, ``b_q``
    against the true bias in the filter's frame), ``ekf_steps``,
    ``ekf_rejected_readings`` (non-finite readings, never used),
    ``ekf_encoder_updates_skipped`` and ``ekf_accelerometer_updates_skipped``
    (no new data, a non-finite or an unusable reading: see `EkfCore.step`),
    ``ekf_bias_resets`` (bias-step detections, `EkfCore._detect_bias_fault`).
    """
    times = np.asarray(times)
    est = logs["estimated_state"]
    err = est - states
    window = times >= min(settle_s, times[-1] / 2)
    e_th = err[window, 3]
    b_err = logs["bias_estimates"][-1, :2] - logs["true_gyro_bias_filter_frame"][-1, :2]
    return {
        "estimator": "ekf",
        "estimate_error_window_s": [float(times[window][0]), float(times[-1])],
        "rms_theta_p_estimate_error_rad": float(np.sqrt(np.mean(e_th ** 2))),
        "max_abs_theta_p_estimate_error_rad": float(np.max(np.abs(e_th))),
        "final_position_estimate_error_m": float(np.hypot(err[-1, 0], err[-1, 1])),
        "final_yaw_estimate_error_rad": float(abs(err[-1, 2])),
        "rms_velocity_estimate_error_m_s": [float(v) for v in
                                            np.sqrt(np.mean(err[window, 4:6] ** 2, axis=0))],
        "final_gyro_bias_estimate_error_rad_s": [float(v) for v in b_err],
        "ekf_steps": logs["steps"],
        "ekf_rejected_readings": logs["rejected"],
        "ekf_encoder_updates_skipped": logs.get("encoder_skipped", 0),
        "ekf_accelerometer_updates_skipped": logs.get("accelerometer_skipped", 0),
        "ekf_bias_resets": logs.get("bias_resets", 0),
        "ekf_encoder_rows_gated": logs.get("encoder_rows_gated", 0),
    }


def add_ekf_estimator(builder, plant, applied_torques, params: CmdParameters,
                      config: EkfEstimatorConfig | None = None,
                      initial_state=None, commanded_torques=None) -> EkfEstimator:
    """Add the sensors and the EKF to ``builder``, wired plant -> sensors ->
    EKF: one `SensorEkf` ("sensors_ekf", ``config.fused``, default) or a
    `SensorSuite` ("sensors") and a `CmdEkf` ("ekf").

    Parameters
    ----------
    builder : DiagramBuilder
    plant : CmdPlant (with wheel angles)
    applied_torques : OutputPort
        The port that drives the plant's ``wheel_torques`` (the accelerometer
        needs the applied torque for ``dv``).
    commanded_torques : OutputPort, optional
        The torque command the filter's acceleration compensation uses
        (default: ``applied_torques``).  With wheel-motor effects in the loop
        this is the controller's command, the torque the robot means to apply
        (it cannot measure cogging or friction).
    params : CmdParameters
    config : EkfEstimatorConfig, optional
    initial_state : array_like (8), optional
        The true initial state (only its pose is used, for the default
        initial estimate).

    Returns
    -------
    EkfEstimator
        Connect ``ekf.get_estimated_state_output_port()`` to the controller
        (``sensors`` and ``ekf`` are the same `SensorEkf` when fused).
    """
    from cmd_drake.systems.sensor_suite import SensorModels, SensorSuite
    config = config if config is not None else EkfEstimatorConfig()
    config.validate()
    calibrations = config.calibrations()
    enc, gyro, acc = config.sensor_parameters(params.g, calibrations)
    faults = list(config.faults)
    if config.fused:
        suite = SensorModels(params, enc, gyro, acc, rate_hz=config.rate_hz, faults=faults)
    else:
        suite = SensorSuite(params, enc, gyro, acc, rate_hz=config.rate_hz, faults=faults)
        suite.set_name("sensors")
    filt = config.filter.replace(rate_hz=config.rate_hz,
                                 accelerometer_position=list(map(float, acc.position)))
    mode = config.calibration_mode()
    fitted = None
    if mode == "fitted":
        from cmd_drake.calibration.simulated import fit_sensor_calibration
        fitted = fit_sensor_calibration(suite, int(config.seed))
        filt = filt.replace(gyro_correction=fitted.gyro_correction.tolist(),
                            accelerometer_correction=fitted.accelerometer_correction.tolist(),
                            accelerometer_bias=fitted.accelerometer_bias.tolist(),
                            b_r=fitted.b_r,
                            initial_bias=[float(v) for v in fitted.initial_bias])
    elif mode == "ideal":
        Tg = suite.gyro_correction()
        Ta, ba = suite.accelerometer_correction()
        filt = filt.replace(gyro_correction=Tg.tolist(), accelerometer_correction=Ta.tolist(),
                            accelerometer_bias=ba.tolist(),
                            b_r=float((Tg @ suite.gyro_initial_bias)[2]))
    else:
        if calibrations[0] is not None:
            filt = filt.with_accelerometer_calibration(calibrations[0], params.g)
        if calibrations[1] is not None:
            filt = filt.with_pendulum_calibration(calibrations[1])
    if config.initial_estimate is not None:
        x_hat0 = np.asarray(config.initial_estimate, dtype=float)
    else:
        x_hat0 = np.zeros(8)
        if initial_state is not None:
            x_hat0[:3] = np.asarray(initial_state, dtype=float)[:3]
    command = commanded_torques if commanded_torques is not None else applied_torques
    if config.fused:
        ekf = SensorEkf(params, suite, filt, initial_state=x_hat0)
        ekf.set_name("sensors_ekf")
        builder.AddSystem(ekf)
        builder.Connect(plant.get_state_output_port(), ekf.get_state_input_port())
        builder.Connect(plant.get_wheel_angles_output_port(), ekf.get_wheel_angles_input_port())
        builder.Connect(applied_torques, ekf.get_wheel_torques_input_port())
        builder.Connect(command, ekf.get_torque_command_input_port())
        suite = ekf
    else:
        ekf = CmdEkf(params, filt, initial_state=x_hat0)
        ekf.set_name("ekf")
        builder.AddSystem(suite)
        builder.AddSystem(ekf)
        builder.Connect(plant.get_state_output_port(), suite.get_state_input_port())
        builder.Connect(plant.get_wheel_angles_output_port(),
                        suite.get_wheel_angles_input_port())
        builder.Connect(applied_torques, suite.get_wheel_torques_input_port())
        for out, inp in ((suite.get_encoder_angles_output_port(),
                          ekf.get_encoder_angles_input_port()),
                         (suite.get_gyro_rates_output_port(), ekf.get_gyro_rates_input_port()),
                         (suite.get_specific_force_output_port(),
                          ekf.get_specific_force_input_port()),
                         (suite.get_sample_time_output_port(), ekf.get_sample_time_input_port()),
                         (suite.get_reading_times_output_port(),
                          ekf.get_reading_times_input_port())):
            builder.Connect(out, inp)
        builder.Connect(command, ekf.get_wheel_torques_input_port())
    info = {"type": "ekf", "seed": int(config.seed), "rate_hz": float(config.rate_hz),
            "fused": bool(config.fused),
            "calibrated": mode, "Q": list(map(float, filt.Q)),
            "fitted_calibration": None if fitted is None else fitted.summary(),
            "accelerometer_calibration": config.accelerometer_calibration,
            "pendulum_calibration": config.pendulum_calibration,
            "r_encoder": filt.r_encoder, "r_accelerometer": filt.r_accelerometer,
            "r_pseudo": filt.r_pseudo, "accelerometer_gain": filt.accelerometer_gain,
            "acceleration_compensation": filt.acceleration_compensation,
            "initial_covariance": filt.initial_covariance, "b_r": filt.b_r,
            "initial_estimate": [float(v) for v in x_hat0],
            "true_gyro_initial_bias": [float(v) for v in suite.gyro_initial_bias],
            "faults": [dataclasses.asdict(f) for f in faults]}
    return EkfEstimator(sensors=suite, ekf=ekf, filter=filt, info=info)


# ----------------------------------------------------------------------------
# Evaluation: a random drive that returns to its start (Fig 4.20)
# ----------------------------------------------------------------------------
@dataclass
class RandomDriveReference:
    """``reference: {type: random_drive, ...}``: a smooth, seeded random drive
    that returns to its start, for measuring dead-reckoning drift (the
    thesis' Fig 4.20 experiment: random movements in all states, ending where
    they began).

    Each of ``x``, ``y`` (m) and ``phi`` (rad) is
    ``w(t) sum_k A_k sin(2 pi f_k t + psi_k)`` over ``harmonics`` terms with
    ``A_k`` uniform in ``[0.5, 1] amplitude``, ``f_k`` uniform in
    ``[min_frequency_hz, max_frequency_hz]`` and ``psi_k`` uniform, under the
    envelope ``w(t) = sin^2(pi t / duration_s)``: pose and velocity are zero
    at ``t = 0`` and ``t = duration_s`` (and held at zero after).  The
    reference state is ``[x, y, phi, 0, v_b, dphi, 0]`` with the body-frame
    velocity ``v_b = R(phi)^T (dx, dy)``.
    """

    type: str = "random_drive"
    seed: int = 0
    duration_s: float = 60.0
    amplitude_m: float = 0.3
    yaw_amplitude_rad: float = 0.8
    harmonics: int = 3
    min_frequency_hz: float = 0.02
    max_frequency_hz: float = 0.1

    def validate(self, where: str = "reference") -> None:
        from cmd_drake.errors import ScenarioError
        try:
            if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
                raise ParameterError(f"{where}.seed: must be a non-negative integer, "
                                     f"got {self.seed!r}")
            if isinstance(self.harmonics, bool) or not isinstance(self.harmonics, int) \
                    or self.harmonics < 1:
                raise ParameterError(f"{where}.harmonics: must be a positive integer, "
                                     f"got {self.harmonics!r}")
            _number(f"{where}.duration_s", self.duration_s, positive=True)
            _number(f"{where}.amplitude_m", self.amplitude_m, nonnegative=True)
            _number(f"{where}.yaw_amplitude_rad", self.yaw_amplitude_rad, nonnegative=True)
            lo = _number(f"{where}.min_frequency_hz", self.min_frequency_hz, positive=True)
            hi = _number(f"{where}.max_frequency_hz", self.max_frequency_hz, positive=True)
            if hi < lo:
                raise ParameterError(f"{where}.max_frequency_hz: must be >= min_frequency_hz, "
                                     f"got {hi} < {lo}")
        except ParameterError as e:
            raise ScenarioError(str(e)) from None

    def _terms(self):
        rng = np.random.default_rng(np.random.SeedSequence([int(self.seed), 7]))
        k = int(self.harmonics)
        amp = np.array([self.amplitude_m, self.amplitude_m, self.yaw_amplitude_rad])[:, None]
        A = amp * rng.uniform(0.5, 1.0, (3, k))
        f = rng.uniform(self.min_frequency_hz, self.max_frequency_hz, (3, k))
        psi = rng.uniform(0.0, 2.0 * math.pi, (3, k))
        return A, 2.0 * math.pi * f, psi

    def pose_and_rate(self, t):
        """``(pose (N, 3), d pose / dt (N, 3))`` at the times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        A, w, psi = self._terms()
        T = float(self.duration_s)
        tc = np.clip(t, 0.0, T)[:, None, None]
        arg = w[None] * tc + psi[None]
        g = np.sum(A[None] * np.sin(arg), axis=2)          # (N, 3)
        dg = np.sum(A[None] * w[None] * np.cos(arg), axis=2)
        tt = tc[:, :, 0]
        env = np.sin(math.pi * tt / T) ** 2
        denv = (math.pi / T) * np.sin(2.0 * math.pi * tt / T)
        pose = env * g
        rate = denv * g + env * dg
        off = (t < 0) | (t > T)
        pose[off] = 0.0
        rate[off] = 0.0
        return pose, rate

    def state(self, t: float) -> np.ndarray:
        """Reference state (8) at time ``t``."""
        pose, rate = self.pose_and_rate([t])
        return self._states(pose, rate)[0]

    def _states(self, pose, rate):
        phi = pose[:, 2]
        c, s = np.cos(phi), np.sin(phi)
        x = np.zeros((len(phi), 8))
        x[:, :3] = pose
        x[:, 4] = c * rate[:, 0] + s * rate[:, 1]
        x[:, 5] = -s * rate[:, 0] + c * rate[:, 1]
        x[:, 6] = rate[:, 2]
        return x

    def position(self, t):
        """Reference ``(x, y)`` at the times ``t`` (array), shape (len(t), 2)."""
        return self.pose_and_rate(t)[0][:, :2]

    def make_source(self):
        """A `TrajectorySource` of the reference state (8), linear between
        samples 10 ms apart."""
        from pydrake.systems.primitives import TrajectorySource
        from pydrake.trajectories import PiecewisePolynomial
        T = float(self.duration_s)
        t = np.linspace(0.0, T, int(math.ceil(T / 0.01)) + 1)
        pose, rate = self.pose_and_rate(t)
        X = self._states(pose, rate)
        t = np.append(t, T + 1.0)
        X = np.vstack([X, np.zeros(8)])
        return TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, X.T))
