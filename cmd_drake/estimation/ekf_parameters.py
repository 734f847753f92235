"""Parameters of the thesis' EKF (4.6): noise, initial covariance, sensor
corrections and the additions to the thesis, with their tuned defaults.

`EkfParameters` is what `cmd_drake.estimation.ekf.EkfCore` runs with (and a
scenario's ``estimator.filter`` section); the constants are the author's
values and the tuned defaults.  What each parameter does is in the
attribute documentation; the measurements behind the defaults are in
docs/api/guide/estimation.md ("Why the defaults").
"""

import dataclasses
from dataclasses import dataclass, field
from functools import partial
from typing import List, Optional

import numpy as np

from cmd_drake.errors import ParameterError
from cmd_drake.validation import check_rate, finite_array, finite_number, real_number

#: Size of the filtered state ``(theta_p, vx, vy, b_p, b_q)``.
N_X = 5

#: The author's process noise, per 1 kHz step.
AUTHOR_Q = (1e-11, 5.0, 5.0, 1e-15, 1e-15)
#: The author's measurement noise: per encoder, per accelerometer row, pseudo-measurement.
AUTHOR_R_ENCODER, AUTHOR_R_ACCELEROMETER, AUTHOR_R_PSEUDO = 100.0, 10.0, 10.0

#: Tuned defaults (see `EkfParameters`).
DEFAULT_Q = (1e-10, 1e-4, 1e-4, 1e-13, 1e-13)
DEFAULT_R_ENCODER = 1e-6
DEFAULT_R_ACCELEROMETER = 1e-2
DEFAULT_R_PSEUDO = 1e-4
DEFAULT_ACCELEROMETER_GAIN = 1.0
DEFAULT_INITIAL_BIAS_STD = 0.03
#: ``EkfParameters.acceleration_compensation`` choices.
ACCELERATION_COMPENSATION = ("none", "model")
#: ``EkfParameters.velocity_model`` choices.
VELOCITY_MODELS = ("body", "inertial")


_number = partial(finite_number, error=ParameterError)
_array = partial(finite_array, error=ParameterError)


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
        (rad/s)^2).  Default ``(1e-10, 1e-4, 1e-4, 1e-13, 1e-13)``:
        ``theta_p``: 3e-12 is the integrated gyro noise (1.75e-3 rad/s for
        1 ms); 1e-10 also covers the gyro's residual scale error.  Velocity:
        a random walk of 10 mm/s per ms, i.e. accelerations of ~10 m/s^2.
        (why: docs/api/guide/estimation.md, "Why the defaults".)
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
        error (friction, cogging, the estimate's own error).
        (why: docs/api/guide/estimation.md, "Why the defaults".)
    r_pseudo : float
        Variance of the zero-rate pseudo-measurement ((rad/s)^2); sets the
        rate of ``b_q -> b_q`` (4.6).  Default 1e-4 (the gyro's noise is
        3e-6; a CMD pitched on rough ground would need more).
    accelerometer_gain : float
        ``K`` of ``1 + exp(K | ||a|| - g |)`` in s^2/m (the thesis' "K >> 1"
        with ``|a|`` in g would be ``K / g`` here).  Default 1.
    initial_covariance : float
        ``P_0`` of ``(theta_p, vx, vy)`` (thesis Fig 4.20: 1e2, "unknown
        initial conditions"); also of the biases when ``initial_bias_std``
        is None.
    initial_bias_std : float or None
        Std (rad/s) of the initial ``(b_p, b_q)`` estimate: ``P_0`` of the
        bias states is its square (`initial_covariance_diagonal`).  None:
        ``initial_covariance`` (the thesis' ``P_0 = 1e2 I``).  Default 0.03,
        three times the gyro's drawn bias std (`GyroscopeParameters.bias_std`,
        0.01): the error of the zero the filter starts from with
        ``calibrated: ideal`` (the standstill average of ``fitted`` is far
        better, and 0.01 or 0.03 made no measurable difference there).
        (why: docs/api/guide/estimation.md, "Why the defaults".)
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
        estimate with the torque command
        (`cmd_drake.estimation.kernels.body_specific_force`).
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
        rotates, which the random walk tracks with a lag; in the world frame that
        lag is a constant velocity error, and the dead reckoning drifts.  ``"inertial"``
        (default, an addition to the thesis) makes the *inertial* velocity the
        random walk: the prediction rotates ``(vx, vy)`` by ``-dt dphi`` with
        the gyro's yaw rate, ``F`` gaining the rotation and its derivatives
        in ``theta_p`` and ``b_q``.  (why: docs/api/guide/estimation.md, "Why the defaults".)
    bias_fault_detection : bool
        Detect gyro bias steps and re-open the bias covariance
        (`cmd_drake.estimation.kernels.detect_bias_step`; an addition to the thesis).
        (why: docs/api/guide/estimation.md, "Why the defaults".)
    pitch_residual_threshold : float
        Threshold of the low-passed accelerometer pitch residual (rad).
        Default 0.004 (0.006 before 2026-12-25: chosen with
        `compensation_trust_cap` on a training seed of the mismatch campaign,
        why: docs/api/guide/campaigns.md, "A cap on the compensation's
        distrust"): a gyro bias step is reset sooner; the detector resets more
        often in all (547 against 410 resets over the 1000 runs of its judge seed).
    rate_residual_threshold : float
        Threshold of the low-passed zero-rate residual (rad/s).
    residual_time_constant_s : float
        Time constant of both low-pass filters (s).
    bias_reset_std : float
        Std the bias covariance is re-opened with (rad/s).
    bias_reset_pitch_factor : float
        With a b_p reset the pitch variance grows by this times the
        low-passed pitch residual squared (1).  Default 64 (4 before
        2026-12-25, twice the residual as a standard deviation): after a
        reset the pitch follows the accelerometer at once; chosen on a
        training seed of the mismatch campaign (0 / 1 / 4 / 16 / 64 / 256),
        judged on its own seed (why: docs/api/guide/campaigns.md, "Opening
        the pitch at a reset").
    reject_repeated_accelerometer : bool
        Skip an accelerometer reading equal, bit for bit, to the previous
        one (a stuck sensor; noise makes a repeat impossible otherwise).
        Switch off for noise-free simulated accelerometers.
    encoder_gate_sigmas : float
        Innovation gate of each encoder row, in standard deviations of its
        innovation (0: off).  Default 6; nominal residuals stay below 2.1.
    accelerometer_gate_probability : float
        Chi-square innovation gate of the two accelerometer rows (0: off):
        a reading whose normalised innovation ``y_a^T S_a^-1 y_a`` (``S_a``
        their 2 x 2 block of ``S``, with the trust factor) exceeds the
        quantile of chi-square with 2 degrees of freedom at this probability,
        ``-2 ln(1 - p)``, is an outlier (a push's unexplained specific force,
        a knock): its rows are skipped, it is counted
        (``accelerometer_rows_gated``) and it holds the bias-step detector
        off for ``accelerometer_gate_holdoff_s`` (`cmd_drake.estimation.kernels.detect_bias_step`).
        Default 0.999 (a threshold of 13.8).  It never fires on the nominal
        scenarios (tests/test_estimation_regression.py: every nominal case
        unchanged bit for bit); it rarely fires on a push itself: the trust
        factor already inflates the rows' variance by ``exp(K | ||a|| - g |)``
        (why: docs/api/guide/estimation.md, "Why the defaults").
    accelerometer_gate_holdoff_s : float
        How long a gated accelerometer reading holds the pitch-residual
        bias-step detector (s): the residual of a transient is not a bias
        step.  Default 0.05 (0.5 before 2026-12-25): accelerometer vibration
        is gated reading after reading, so each hold ran on for 0.5 s after
        the vibration and a bias step under it was reset that much later;
        chosen with ``bias_step_persistence_s`` on a training seed of the
        mismatch campaign, judged on its own seed (why:
        docs/api/guide/campaigns.md, "The detector after vibration").
    bias_step_persistence_s : float
        How long the pitch-residual test must hold without a break before the
        detector resets the bias (s; 0: at once).
        A bias step is persistent; a push's residual is not.  Default 0.1
        (0.15 before 2026-12-25, with the 0.5 s hold-off above; a gated
        reading holds the detector during a push).  The count restarts only when the
        residual's mean falls below half the threshold (hysteresis: noise
        around the threshold is no break).  Longer delays the reaction to a
        real step (why: docs/api/guide/estimation.md, "Why the defaults").
    accelerometer_persistent_gate : float
        Threshold of the low-passed normalised innovation of the two
        accelerometer rows (0: off): a reading is skipped as by
        ``accelerometer_gate_probability`` (counted, holding the detector off)
        while the innovation's low pass (time constant
        ``accelerometer_persistent_gate_time_s``, fed every reading's value)
        exceeds it.  The rows' noise is sized for model error that varies from
        step to step; a specific force the model does not explain that
        persists over many steps (a push at the CoM: ~0.3 rad of apparent tilt
        for 0.1 s, a normalised innovation of ~3 that the per-reading gate
        passes) would otherwise pull the pitch and ``b_p`` with it.  Default
        0.5; the low pass stays below 0.4 on the campaign's runs outside
        the pushes (why: docs/api/guide/campaigns.md, "The EKF on a
        mismatched robot").
    accelerometer_persistent_gate_time_s : float
        Time constant of that low pass (s, default 0.01).
    compensation_tilt_scale : float
        How far the acceleration compensation is trusted (rad; 0: fully).
        With ``acceleration_compensation = "model"`` the accelerometer rows'
        variance is multiplied by ``1 + (c / compensation_tilt_scale)^2``,
        ``c`` the compensation's apparent tilt (its specific force across
        gravity, over g): the nominal model's prediction is wrong by a part
        of its size on a robot that differs from the model, and that error is
        persistent, so the reading counts less while the model predicts hard
        accelerations (the detector's weight ``2 / trust`` with it), up to
        `compensation_trust_cap`.  Default 0.02: a base acceleration of 0.2
        m/s^2 doubles the variance.  Uncapped, 0.02 took the accelerometer
        from the dual-mode MPC's saturated start of a 1 m step so far that 14
        of 100 such runs fell (0.05 was the default then); with the cap all of
        them stay up (why: docs/api/guide/campaigns.md, "The EKF on a
        mismatched robot" and "A cap on the compensation's distrust").
    compensation_trust_cap : float
        The largest factor ``1 + (c / compensation_tilt_scale)^2`` may reach
        (>= 1; inf: no cap).  Default 25 (an apparent tilt of 0.1 rad and
        more): the model's compensation is distrusted in proportion to its
        size, but never so far that the accelerometer stops counting.
    """

    rate_hz: float = 1000.0
    Q: List[float] = field(default_factory=lambda: list(DEFAULT_Q), metadata={
        "unit": "rad^2, (m/s)^2, (m/s)^2, (rad/s)^2, (rad/s)^2"})
    r_encoder: float = DEFAULT_R_ENCODER
    r_accelerometer: float = field(default=DEFAULT_R_ACCELEROMETER, metadata={
        "unit": "1 (rows of a unit vector)"})
    r_pseudo: float = DEFAULT_R_PSEUDO
    accelerometer_gain: float = field(default=DEFAULT_ACCELEROMETER_GAIN, metadata={
        "unit": "s^2/m"})
    initial_covariance: float = field(default=100.0, metadata={
        "unit": "rad^2 (theta_p), (m/s)^2 (vx, vy), (rad/s)^2 (biases, if initial_bias_std is "
                "null)"})
    initial_bias_std: Optional[float] = DEFAULT_INITIAL_BIAS_STD
    initial_bias: List[float] = field(default_factory=lambda: [0.0, 0.0])
    b_r: float = 0.0
    gyro_correction: Optional[List[List[float]]] = field(default=None, metadata={"unit": "1"})
    accelerometer_correction: Optional[List[List[float]]] = field(default=None, metadata={
        "unit": "1"})
    accelerometer_bias: Optional[List[float]] = field(default=None, metadata={"unit": "m/s^2"})
    g: Optional[float] = None
    acceleration_compensation: str = "model"
    velocity_model: str = "inertial"
    accelerometer_position: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.1])
    bias_fault_detection: bool = True
    pitch_residual_threshold: float = 0.004
    rate_residual_threshold: float = 0.01
    residual_time_constant_s: float = 0.1
    bias_reset_std: float = 0.1
    bias_reset_pitch_factor: float = field(default=64.0, metadata={"unit": "1"})
    reject_repeated_accelerometer: bool = True
    encoder_gate_sigmas: float = field(default=6.0, metadata={"unit": "1 (standard deviations)"})
    accelerometer_gate_probability: float = field(default=0.999, metadata={
        "unit": "1 (probability)"})
    accelerometer_gate_holdoff_s: float = 0.05
    bias_step_persistence_s: float = 0.1
    accelerometer_persistent_gate: float = field(default=0.5, metadata={
        "unit": "1 (normalised innovation)"})
    accelerometer_persistent_gate_time_s: float = 0.01
    compensation_tilt_scale: float = field(default=0.02, metadata={"unit": "rad"})
    compensation_trust_cap: float = field(default=25.0, metadata={"unit": "1"})

    def __post_init__(self):
        self.validate()

    def validate(self, where: str = "ekf") -> None:
        check_rate(f"{where}.rate_hz", self.rate_hz, error=ParameterError)
        q = _array(f"{where}.Q", self.Q, (N_X,))
        if np.any(q < 0):
            raise ParameterError(f"{where}.Q: the diagonal must be >= 0, got {list(self.Q)}")
        for name in ("r_encoder", "r_accelerometer", "r_pseudo", "initial_covariance"):
            _number(f"{where}.{name}", getattr(self, name), positive=True)
        _number(f"{where}.accelerometer_gain", self.accelerometer_gain, nonnegative=True)
        if self.initial_bias_std is not None:
            _number(f"{where}.initial_bias_std", self.initial_bias_std, positive=True)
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
        p = _number(f"{where}.accelerometer_gate_probability",
                    self.accelerometer_gate_probability, nonnegative=True)
        if not p < 1.0:
            raise ParameterError(f"{where}.accelerometer_gate_probability: must be in "
                                 f"[0, 1) (0: off), got {self.accelerometer_gate_probability!r}")
        for name in ("accelerometer_gate_holdoff_s", "bias_step_persistence_s",
                     "accelerometer_persistent_gate", "compensation_tilt_scale",
                     "bias_reset_pitch_factor"):
            _number(f"{where}.{name}", getattr(self, name), nonnegative=True)
        for name in ("pitch_residual_threshold", "rate_residual_threshold",
                     "residual_time_constant_s", "bias_reset_std",
                     "accelerometer_persistent_gate_time_s"):
            _number(f"{where}.{name}", getattr(self, name), positive=True)
        if not real_number(f"{where}.compensation_trust_cap", self.compensation_trust_cap,
                           error=ParameterError) >= 1.0:
            raise ParameterError(f"{where}.compensation_trust_cap: must be >= 1 (inf: no cap), "
                                 f"got {self.compensation_trust_cap!r}")

    @classmethod
    def author(cls, **overrides) -> "EkfParameters":
        """The author's Q, R and P_0 (Fig 4.20), otherwise the defaults."""
        kw = dict(Q=list(AUTHOR_Q), r_encoder=AUTHOR_R_ENCODER,
                  r_accelerometer=AUTHOR_R_ACCELEROMETER, r_pseudo=AUTHOR_R_PSEUDO,
                  initial_bias_std=None)
        kw.update(overrides)
        return cls(**kw)

    def initial_covariance_diagonal(self) -> np.ndarray:
        """The diagonal of ``P_0`` over ``(theta_p, vx, vy, b_p, b_q)``:
        ``initial_covariance`` for the first three, ``initial_bias_std^2``
        (or ``initial_covariance`` when it is None) for the biases."""
        d = np.full(N_X, float(self.initial_covariance))
        if self.initial_bias_std is not None:
            d[3:] = float(self.initial_bias_std) ** 2
        return d

    def replace(self, **changes) -> "EkfParameters":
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
