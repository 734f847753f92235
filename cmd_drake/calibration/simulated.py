"""The calibration procedures of 4.5 run on the simulated sensors (``calibrated: fitted``).

The EKF can be given three calibrations of the sensors it reads
(`cmd_drake.config.ekf.EkfEstimatorConfig.calibrated`): ``ideal`` (the exact
inverse of the simulated errors, which no procedure delivers), ``none`` (no
correction) and ``fitted``: the result of the thesis' procedures carried out
on the *same seeded sensor models* the scenario then runs with, noise
included.  This module simulates those procedures and fits them with the
code that calibrates the real logs:

(a) accelerometer, 4.5.3 / Fig 4.19 (`simulate_accelerometer_calibration`):
    the robot is held at rest in ``n_orientations`` uniformly random
    orientations, ``samples_per_orientation`` readings each, so the true
    specific force is gravity alone, ``f = g u`` (``u`` a unit vector in the
    pendulum frame); the sensor reports ``m = S M^-1 f + b + n`` with its
    white noise / vibration ``n``.  The readings (in g) go to the ellipsoid
    fit `cmd_drake.calibration.accelerometer.fit_accelerometer`.  A norm fit
    cannot see a rotation of the sensor frame: it returns
    ``T_fit = R T`` with ``T = M S^-1`` the true correction and ``R`` the
    rotation that makes ``T_fit`` upper triangular.  The corrected reading is
    ``R f``: scale, non-orthogonality and bias are removed, a tilt of the
    order of the cross-axis misalignment (+-2 % for the MPU9250 class) stays
    (seed 0: 0.0158 rad about p_x, a pitch offset the filter cannot tell
    from a lean) until (d) removes it.
(b) gyroscope scale about p_x, 4.5.2 (`simulate_gyro_swing`): wheels held,
    the body swings freely (a damped oscillation with the prototype's
    frequency and decay, `cmd_drake.calibration.pendulum`'s findings) while
    the quantised encoders give the swing angle ``theta_p = -mean(theta_e) +
    const``; the integral of the gyro's ``p`` is regressed on it
    (`cmd_drake.calibration.pendulum.gyro_scale`, the real log's code).  The
    filter divides ``p`` by the fitted scale (``q``, ``r`` keep their scale
    and cross-axis errors: the swing calibrates only its own axis).
(c) gyro bias about p_z (4.6: ``b_r`` "set to a constant value measured
    while the system is stationary", `simulate_gyro_standstill`): the mean of
    ``standstill_s`` seconds of readings at rest just before the run, the
    bias following its random walk backwards from its value at ``t = 0``.
    Its mean, corrected by ``T_g``, also seeds the filter's ``(b_p, b_q)``.
(d) accelerometer tilt, hanging from the wheel axis after the swing
    (`simulate_accelerometer_hanging`, `hanging_alignment`): at rest the CoM
    hangs straight below the axis, ``theta_p = pi`` exactly (gravity fixes
    it, not the encoders' zero), so the true specific force is ``(0, 0, -g)``
    in p.  The mean corrected reading of ``hang_s`` seconds is rotated onto
    it by the smallest rotation ``R_h`` (axis in the p_x-p_y plane) and the
    correction becomes ``R_h T_fit``.  That pins the tilts about p_x and p_y;
    the rotation about p_z (the gravity axis of the pose) is unobservable
    from it and stays the ellipsoid fit's (up to 0.019 rad, seeds 2-3).  It
    mixes the accelerometer's x and y axes, i.e. adds ``eps f_x`` to the
    y row (``g sin theta_p``): an apparent pitch of ``eps a_x / g`` only
    while the body accelerates along p_x, which does not show in the runs
    (gap_navigation, seeds 2 and 3 with 0.019 rad about p_z: tracking RMS
    10.4 / 8.7 mm, against 12.0 / 6.8 mm with the ideal calibration).  The
    bias error of (a) is not separated from the tilt in one pose: it enters
    the upright reading twice, ``2 db / g`` (seed 0: ~6e-4 rad about p_x),
    until (g) separates them.
(e) gyro matrix, 4.5.2 / Fig 4.18 ("rotated exactly about its body axes",
    integrated, compared with the known angle; `simulate_gyro_turn`): the
    column for p_x from the swing of (b) (all three channels regressed on
    the encoders' angle), the columns for p_y and p_z from one full turn
    each (``turn_s`` seconds), the standstill bias of (c) removed; ``T_g`` is
    the inverse.  Each turn's axis is off the body axis by a drawn angle of
    std ``turn_axis_error_rad`` (2 mrad assumed, a jig levelled to ~0.1 deg),
    which sets the remaining cross-axis error (<= 4.9e-3, seeds 0-4).
    Without (e) the gyro's yaw-into-pitch coupling (seed 0: ``T_g[0, 2] =
    0.012``) is a pitch-rate error of ~1 % of the yaw rate: on
    gap_navigation (90 deg turns) it alone gives 0.020 rad RMS pitch error
    and 0.10 m tracking RMS even with (d).
(f) turn reversal (`simulate_gyro_turn` twice per axis):
    the turn rig's axis is off the body axis by a tilt ``delta`` that is the
    rig's (drawn once per axis, std ``turn_axis_error_rad``), so one turn
    measures ``D (e_k + delta)`` and leaves ``D delta`` (up to 5e-3) in the
    gyro matrix: a yaw-into-pitch coupling the lean estimate feels in every
    turn.  Each turn is repeated with the robot set on the rig rotated by
    180 deg about ``e_k``: in the body frame the tilt changes sign, the mean
    of the two turns is ``D e_k`` and half their difference is the rig's
    tilt, estimated from the data (``turn_rig_tilt``).  What stays is the
    error of each placement on the rig (std ``turn_mount_error_rad``, 0.3
    mrad assumed: a robot set against the rig's stops) and the noise: the
    gyro matrix within 4.4e-4 (seeds 0-4 of the test's sensors; without
    the reversal 5.3e-3).
(g) the second gravity-fixed pose: after (d) the robot
    hangs upright from a pivot on its body axis above the CoM (``theta_p =
    0``, ``f = (0, 0, g)``) for another ``hang_s`` seconds.  The two poses'
    readings are ``D (0, 0, +-g) + b``: their mean is the bias ``b``, free of
    the tilt, and replaces the ellipsoid fit's (whose error (d) would take
    for a tilt, and which then entered the upright lean twice); (d)'s
    alignment uses it.
(h) the wheel radius, on the floor (`simulate_floor_turn`,
    `fit_wheel_radius`): after (e) the robot balances and turns on the spot
    through one full turn each way (``FLOOR_TURN_S`` seconds each) while it
    sways (``FLOOR_LEAN_RAD``) and drifts (``FLOOR_DRIFT_M_S``) as a
    balancing robot does.  The no-slip kinematics ``dtheta_i = -(cot(alpha_i)
    vx + vy + l_i dphi) / r_w`` give each wheel's increment over a turn; the
    increments regressed on ``(cot(alpha_i), 1, l_i)`` (the drift along and
    across the axis and the change of lean take the first two columns) leave
    ``-dphi / r_w``, and the calibrated gyro's yaw gives ``dphi``: a turn
    measures ``r_w / l_i``, so with the wheel positions ``l_i`` known from
    the drawing (the filter's model) it gives the wheel radius.  The
    readings come from the *true* robot (the sensors' ``params``, its r_w, l
    and alpha), the gyro with the run's errors and noise, the encoders
    quantised; the two turns' difference cancels the standstill bias's
    error.  It recovers r_w within 1.3e-4 (relative; seeds 0-3, true r_w
    20 % above and below the model's); the filter then reads the encoders
    with ``k_w W``, ``k_w = r_w(model) / r_w(fitted)``
    (`cmd_drake.estimation.ekf.EkfCore.set_calibration`).  What it assumes:
    the wheels roll without slip and the effective radius is that of the
    floor the robot then drives on; an error of the drawing's ``l_i`` enters
    the radius one to one.

The procedures run on the run's drawn errors (`SensorErrors`), at the
filter's initialization (`cmd_drake.systems.ekf.CmdEkf`); their own noise
comes from a local generator, ``SeedSequence([seed, 3])`` with ``seed`` a
number drawn in the Context, used only inside that one computation, so a
run stays reproducible from its Context and its readings are unchanged by
the calibration.

What it recovers (default sensors, `tests/test_calibration_simulated.py`
checks seeds 0-4): the accelerometer bias within 4.0e-3 m/s^2 with (g)
(3.4e-3 from the ellipsoid fit; drawn std 0.05) and the lean an upright
reading shows within 3.2e-4 rad (without (g): 9.9e-4), ``T^T T`` within
1.6e-3, the tilt about p_x and p_y within 8e-4 rad (the ellipsoid fit
alone: up to 0.02 rad), the gyro's scale about p within 4e-5 (drawn error
up to 3 %), the gyro matrix within 4.4e-4 with (f) (one turn each: 5.5e-3),
the standstill ``b_r`` within 8e-5 rad/s (drawn std 1e-2), the wheel
radius within 1.3e-4 (relative).  What it cannot
recover: the
rotation about p_z (up to 0.019 rad) and the rig placements' error.

``fitted`` is the calibration the EKF scenarios (balance_ekf.yaml,
balance_full.yaml, gap_navigation.yaml) run with; what it does to the
estimate, procedure by procedure, is in benchmarks/BENCHMARKS.md
("Simulated calibration: effect on the estimate").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_drake.calibration import CalibrationError
from cmd_drake.calibration.accelerometer import AccelerometerCalibration, fit_accelerometer
from cmd_drake.calibration.pendulum import gyro_scale

#: Defaults of the simulated procedures.
N_ORIENTATIONS = 200
SAMPLES_PER_ORIENTATION = 50
SWING_S = 8.0
SWING_AMPLITUDE_RAD = 0.19          # the prototype's log: 0.19 rad decaying to 0.02 rad
SWING_OMEGA_N = 8.624               # rad/s, identified on the prototype's log
SWING_DAMPING_RATIO = 0.0125        # c / (2 I omega_n) with c = 6.4e-3, I = 0.0297
STANDSTILL_S = 2.0
HANG_S = 2.0                        # at rest hanging from the wheel axis after the swing
TURN_S = 10.0                       # one full turn about p_y / p_z (4.5.2, Fig 4.18)
TURN_AXIS_ERROR_RAD = 2.0e-3        # std of the rig's axis against the body axis
TURN_MOUNT_ERROR_RAD = 3.0e-4       # std of one placement of the robot on the rig
FLOOR_TURN_S = 10.0                 # one full turn on the spot on the floor, each way
FLOOR_LEAN_RAD = 0.01               # amplitude of the balancing sway during it
FLOOR_DRIFT_M_S = 0.02              # amplitude of its drift along and across the axis


@dataclass
class FittedCalibration:
    """What the simulated procedures deliver, in the form the EKF takes.

    Attributes
    ----------
    accelerometer : AccelerometerCalibration
        The ellipsoid fit (readings in g; ``bias`` in g).
    accelerometer_correction : ndarray (3, 3)
        ``T_fit = M S^-1`` as fitted (4.5.3).
    accelerometer_bias : ndarray (3)
        ``b`` as fitted (m/s^2).
    gyro_scale_p : float
        Fitted scale of the gyro's p axis (measured / true, 4.5.2).
    gyro_correction : ndarray (3, 3)
        ``T_g``: the inverse of the sensitivity matrix of (e), or
        ``diag(1 / gyro_scale_p, 1, 1)`` without the turns.
    gyro_standstill_bias : ndarray (3)
        Mean of the standstill readings (rad/s), in the sensor's frame.
    b_r : float
        The filter's fixed bias about p_z: ``(gyro_correction b)[2]``.
    residual_rotation : ndarray (3)
        Rotation vector (rad) of ``T_fit T^-1`` against the true correction
        (set by `fit_sensor_calibration` when the truth is known): what the
        calibration cannot see.  With the hanging alignment (d) its x and y
        components are the alignment's error (~1e-3 rad), its z component
        (about the gravity axis of the hanging pose) is the ellipsoid fit's.
    ellipsoid_correction : ndarray (3, 3)
        ``T`` of the ellipsoid fit alone (upper triangular), before (d).
    ellipsoid_residual_rotation : ndarray (3)
        Rotation vector of ``T_ellipsoid T^-1`` (the tilt (d) removes).
    hanging_alignment : ndarray (3)
        Rotation vector (rad) of the alignment ``R_h`` of (d)
        (``accelerometer_correction = R_h T_ellipsoid``); its z component is 0.
    initial_bias : ndarray (2)
        ``(b_p, b_q)`` of the corrected standstill average, the filter's
        initial bias estimate.
    turn_rig_tilt : ndarray (2, 3) or None
        The turn rig's axis error estimated from the data of (f): for the
        turns about p_y (row 0) and p_z (row 1), half the difference of the
        two turns' integrated rates (rad; the component along the turn axis
        is 0).  None without the reversal.
    wheel_radius : float or None
        The wheel radius (m) fitted by the turns on the floor of (h); None
        without them.
    """

    accelerometer: AccelerometerCalibration
    accelerometer_correction: np.ndarray
    accelerometer_bias: np.ndarray
    gyro_scale_p: float
    gyro_correction: np.ndarray
    gyro_standstill_bias: np.ndarray
    b_r: float
    residual_rotation: np.ndarray
    ellipsoid_correction: np.ndarray = None
    ellipsoid_residual_rotation: np.ndarray = None
    hanging_alignment: np.ndarray = None
    initial_bias: np.ndarray = None
    turn_rig_tilt: np.ndarray = None
    wheel_radius: float = None

    def summary(self) -> dict:
        """JSON-friendly entries for the run's info."""
        return {"accelerometer_bias_m_s2": [float(v) for v in self.accelerometer_bias],
                "accelerometer_correction": np.asarray(self.accelerometer_correction).tolist(),
                "gyro_scale_p": float(self.gyro_scale_p),
                "gyro_standstill_bias_rad_s": [float(v) for v in self.gyro_standstill_bias],
                "b_r": float(self.b_r),
                "accelerometer_residual_rotation_rad": [float(v) for v in
                                                        self.residual_rotation],
                "accelerometer_ellipsoid_residual_rotation_rad":
                    None if self.ellipsoid_residual_rotation is None
                    else [float(v) for v in self.ellipsoid_residual_rotation],
                "accelerometer_hanging_alignment_rad":
                    None if self.hanging_alignment is None
                    else [float(v) for v in self.hanging_alignment],
                "initial_bias_rad_s": None if self.initial_bias is None
                else [float(v) for v in self.initial_bias],
                "turn_rig_tilt_rad": None if self.turn_rig_tilt is None
                else np.asarray(self.turn_rig_tilt).tolist(),
                "wheel_radius_m": None if self.wheel_radius is None
                else float(self.wheel_radius)}


def _rng(seed: int):
    return np.random.default_rng(np.random.SeedSequence([int(seed), 3]))


def _check_count(name, value, minimum=1):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise CalibrationError(f"{name}: must be an integer >= {minimum}, got {value!r}")
    return int(value)


def simulate_accelerometer_calibration(distortion, bias, noise_std: float, g: float, rng,
                                       n_orientations: int = N_ORIENTATIONS,
                                       samples_per_orientation: int = SAMPLES_PER_ORIENTATION):
    """Readings (N, 3) in m/s^2 of an accelerometer held at rest in random
    orientations (procedure (a) of the module docstring).

    Parameters
    ----------
    distortion : array_like (3, 3)
        ``S M^-1`` of the sensor (4.5.3).
    bias : array_like (3)
        Its bias (m/s^2).
    noise_std : float
        White noise / vibration per reading (m/s^2).
    g : float
    rng : numpy.random.Generator
    n_orientations, samples_per_orientation : int
    """
    n = _check_count("n_orientations", n_orientations, 10)
    k = _check_count("samples_per_orientation", samples_per_orientation)
    u = rng.standard_normal((n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]                   # uniform on the sphere
    f = g * np.repeat(u, k, axis=0)
    D = np.asarray(distortion, dtype=float)
    return f @ D.T + np.asarray(bias, dtype=float) + noise_std * rng.standard_normal(f.shape)


def simulate_gyro_swing(distortion, bias, noise_std: float, encoder_step: float, n_w: int, rng,
                        rate_hz: float = 1000.0, duration_s: float = SWING_S,
                        amplitude_rad: float = SWING_AMPLITUDE_RAD,
                        omega_n: float = SWING_OMEGA_N,
                        damping_ratio: float = SWING_DAMPING_RATIO):
    """Gyro readings (N, 3) and encoder angles (N, n_w) of a free swing with
    the wheels held (procedure (b)): ``theta_p = pi + A e^(-z w t) cos(w_d t)``
    about the hanging equilibrium, ``Omega = (dtheta_p, 0, 0)``, encoders
    ``theta_i - theta_p`` to the nearest count of ``encoder_step`` (the wheels' held
    angles ``theta_i`` drawn at random)."""
    dt = 1.0 / float(rate_hz)
    t = np.arange(int(round(duration_s * rate_hz))) * dt
    wd = omega_n * math.sqrt(1.0 - damping_ratio ** 2)
    decay = np.exp(-damping_ratio * omega_n * t)
    swing = amplitude_rad * decay * np.cos(wd * t)
    dswing = amplitude_rad * decay * (-damping_ratio * omega_n * np.cos(wd * t)
                                      - wd * np.sin(wd * t))
    theta_p = math.pi + swing
    omega = np.zeros((len(t), 3))
    omega[:, 0] = dswing
    D = np.asarray(distortion, dtype=float)
    gyro = omega @ D.T + np.asarray(bias, dtype=float) \
        + noise_std * rng.standard_normal(omega.shape)
    held = rng.uniform(-math.pi, math.pi, n_w)
    enc = encoder_step * np.floor((held[None, :] - theta_p[:, None]) / encoder_step + 0.5)
    return gyro, enc


def simulate_gyro_standstill(bias_at_start, noise_std: float, random_walk: float, rng,
                             rate_hz: float = 1000.0, duration_s: float = STANDSTILL_S):
    """Gyro readings (N, 3) at rest during the ``duration_s`` before ``t = 0``
    (procedure (c)): the bias walks backwards from ``bias_at_start``."""
    dt = 1.0 / float(rate_hz)
    n = max(1, int(round(duration_s * rate_hz)))
    steps = random_walk * math.sqrt(dt) * rng.standard_normal((n, 3))
    walk = np.cumsum(steps[::-1], axis=0)[::-1]               # zero offset at the last sample
    walk -= walk[-1]
    b = np.asarray(bias_at_start, dtype=float) + walk
    return b + noise_std * rng.standard_normal((n, 3))


def simulate_accelerometer_hanging(distortion, bias, noise_std: float, g: float, rng,
                                   rate_hz: float = 1000.0, duration_s: float = HANG_S,
                                   upright: bool = False):
    """Accelerometer readings (N, 3) in m/s^2 while the robot hangs at rest
    from its wheel axis (procedure (d)): ``theta_p = pi`` exactly (the CoM
    straight below the axis), so ``f = (0, 0, -g)`` in the pendulum frame
    (`cmd_drake.estimation.sensor_kinematics.specific_force` at rest).
    ``upright``: hanging instead from a pivot on the body's axis above the
    CoM (procedure (g)), ``theta_p = 0``, ``f = (0, 0, g)``."""
    n = max(1, int(round(duration_s * rate_hz)))
    f = np.tile([0.0, 0.0, float(g) if upright else -float(g)], (n, 1))
    D = np.asarray(distortion, dtype=float)
    return f @ D.T + np.asarray(bias, dtype=float) + noise_std * rng.standard_normal(f.shape)


def simulate_gyro_turn(distortion, bias, noise_std: float, axis, rng, rate_hz: float = 1000.0,
                       duration_s: float = TURN_S, angle_rad: float = 2.0 * math.pi):
    """Gyro readings (N, 3) of one turn through ``angle_rad`` about the unit
    vector ``axis`` (pendulum frame), procedure (e): the angle follows
    ``angle (t/T - sin(2 pi t/T) / (2 pi))``, at rest at both ends."""
    dt = 1.0 / float(rate_hz)
    T = float(duration_s)
    t = np.arange(int(round(T * rate_hz))) * dt
    rate = angle_rad / T * (1.0 - np.cos(2.0 * math.pi * t / T))
    omega = rate[:, None] * np.asarray(axis, dtype=float)[None, :]
    D = np.asarray(distortion, dtype=float)
    return omega @ D.T + np.asarray(bias, dtype=float) \
        + noise_std * rng.standard_normal(omega.shape)


def _tilted_axis(k: int, error_std: float, rng) -> np.ndarray:
    """Body axis ``e_k`` tilted by a random small angle (std ``error_std`` per
    perpendicular direction)."""
    a = np.zeros(3)
    a[k] = 1.0
    a[[i for i in range(3) if i != k]] = error_std * rng.standard_normal(2)
    return a / np.linalg.norm(a)


def _reversed(axis, k: int) -> np.ndarray:
    """The rig's axis ``axis`` (body frame) after the robot is set on the
    rig rotated by 180 deg about its body axis ``e_k``: the components
    perpendicular to ``e_k`` change sign (procedure (f))."""
    a = -np.asarray(axis, dtype=float)
    a[k] = -a[k]
    return a


def _placed(axis, error_std: float, rng) -> np.ndarray:
    """``axis`` after one placement of the robot on the rig: a small random
    rotation (std ``error_std`` about each body axis), the placement's own
    error, which the reversal of (f) does not cancel."""
    if error_std == 0.0:
        return np.asarray(axis, dtype=float)
    return rotation_from_vector(error_std * rng.standard_normal(3)) @ np.asarray(axis, dtype=float)


# The rotations below are Drake's (loaded with the simulation) rather than
# scipy.spatial.transform's, whose import cost every run with a fitted
# calibration 0.18 s for a handful of 3 x 3 matrices.
def rotation_from_vector(rotvec) -> np.ndarray:
    """The 3 x 3 rotation matrix of the rotation vector ``rotvec`` (rad)."""
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RotationMatrix
    v = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle == 0.0:
        return np.eye(3)
    return RotationMatrix(AngleAxis(angle, v / angle)).matrix()


def rotation_vector(R) -> np.ndarray:
    """The rotation vector (rad) of the rotation matrix ``R`` (orthonormal)."""
    from pydrake.math import RotationMatrix
    aa = RotationMatrix(np.asarray(R, dtype=float)).ToAngleAxis()
    return aa.angle() * np.asarray(aa.axis())


def simulate_floor_turn(plant, distortion, bias, noise_std: float, encoder_step: float, rng,
                        rate_hz: float = 1000.0, duration_s: float = FLOOR_TURN_S,
                        angle_rad: float = 2.0 * math.pi, lean_rad: float = FLOOR_LEAN_RAD,
                        drift_m_s: float = FLOOR_DRIFT_M_S):
    """Gyro readings (N, 3) and encoder angles (N, n_w) of one turn on the
    spot on the floor through ``angle_rad`` (procedure (h)), balancing.

    The yaw follows the profile of `simulate_gyro_turn`; the robot sways
    ``theta_p = lean sin(.)`` and drifts along and across its axis
    (``vx``, ``vy`` up to ``drift_m_s``, random phases), as a balancing
    robot does.  The wheels roll without slip on the floor, ``dtheta_i =
    -(cot(alpha_i) vx + vy + l_i dphi) / r_w`` with the *true* robot's
    ``plant`` (r_w, l, alpha); the encoders read ``theta_i - theta_p`` to the
    nearest count; the gyro ``D (dtheta_p, sin(theta_p) dphi, cos(theta_p)
    dphi) + b + n`` (no rotation about b_y)."""
    dt = 1.0 / float(rate_hz)
    T = float(duration_s)
    t = np.arange(int(round(T * rate_hz)) + 1) * dt
    w = 2.0 * math.pi / T
    dphi = angle_rad / T * (1.0 - np.cos(w * t))
    ph = rng.uniform(0.0, 2.0 * math.pi, 3)
    theta_p = lean_rad * np.sin(3.0 * w * t + ph[0])
    dtheta_p = lean_rad * 3.0 * w * np.cos(3.0 * w * t + ph[0])
    vx = drift_m_s * np.sin(w * t + ph[1])
    vy = drift_m_s * np.sin(2.0 * w * t + ph[2])
    from cmd_drake.model.kinematics import CmdKinematics
    W = CmdKinematics(plant).wheel_matrix                       # (n_w, 3), the true r_w
    rates = np.column_stack([vx, vy, dphi]) @ W.T
    # the wheel angles: trapezoidal integral of their rates from random start angles
    theta = np.vstack([np.zeros((1, W.shape[0])),
                       np.cumsum(0.5 * (rates[1:] + rates[:-1]) * dt, axis=0)])
    theta += rng.uniform(-math.pi, math.pi, W.shape[0])[None, :]
    enc = encoder_step * np.floor((theta - theta_p[:, None]) / encoder_step + 0.5)
    omega = np.column_stack([dtheta_p, np.sin(theta_p) * dphi, np.cos(theta_p) * dphi])
    D = np.asarray(distortion, dtype=float)
    gyro = omega @ D.T + np.asarray(bias, dtype=float) \
        + noise_std * rng.standard_normal(omega.shape)
    return gyro, enc


def fit_wheel_radius(turns, gyro_correction, bias, drawing, rate_hz: float) -> float:
    """The wheel radius (m) from turns on the spot on the floor (procedure (h)).

    Each turn's encoder increments (end minus start) are regressed on the
    columns ``(cot(alpha_i), 1, l_i)`` of the ``drawing``'s wheel layout
    (the no-slip kinematics, its displacements along and across the axis and
    the lean's change absorbed by the first two): the ``l_i`` coefficient is
    ``-dphi / r_w``.  The yaw ``dphi`` is the corrected gyro's ``r``
    (``gyro_correction (m - bias)``) integrated (the lean is small: its
    cosine is 1 to 5e-5).  With turns both ways the fit uses their
    difference, ``r_w = -(dphi_1 - dphi_2) / (c_1 - c_2)``, which cancels a
    constant error of ``bias``.

    Parameters
    ----------
    turns : sequence of (gyro (N, 3), encoders (N, n_w))
    gyro_correction : array_like (3, 3)
    bias : array_like (3)
        The gyro's bias removed before integrating (rad/s, sensor frame).
    drawing : CmdParameters
        The wheel layout ``alpha``, ``l`` as built (its ``r_w`` is not used).
    rate_hz : float
    """
    alpha = np.asarray(drawing.alpha, dtype=float)
    A = np.column_stack([1.0 / np.tan(alpha), np.ones(len(alpha)),
                         np.asarray(drawing.l, dtype=float)])
    Tg = np.asarray(gyro_correction, dtype=float)
    b = np.asarray(bias, dtype=float)
    yaw, coef = [], []
    for gyro, enc in turns:
        r = (np.asarray(gyro, dtype=float) - b) @ Tg[2]
        yaw.append(float(np.sum(0.5 * (r[1:] + r[:-1]))) / float(rate_hz))
        d = np.asarray(enc[-1], dtype=float) - np.asarray(enc[0], dtype=float)
        coef.append(float(np.linalg.lstsq(A, d, rcond=None)[0][2]))
    if len(turns) >= 2:
        r_w = -(yaw[0] - yaw[1]) / (coef[0] - coef[1])
    else:
        r_w = -yaw[0] / coef[0]
    if not (math.isfinite(r_w) and r_w > 0):
        raise CalibrationError(f"floor turn: the fitted wheel radius {r_w!r} is not positive")
    return float(r_w)


def hanging_alignment(correction, bias, readings, g: float):
    """Tilt alignment from the hanging pose (procedure (d)).

    Parameters
    ----------
    correction : array_like (3, 3)
        ``T`` of the ellipsoid fit (4.5.3).
    bias : array_like (3)
        Its bias (m/s^2).
    readings : array_like (N, 3)
        Raw readings (m/s^2) hanging at rest, ``theta_p = pi``.
    g : float

    Returns
    -------
    R_h : ndarray (3, 3)
        The smallest rotation taking the mean corrected reading
        ``c = T (mean(m) - b)`` onto the expected ``(0, 0, -g)``; its axis
        is ``c x (-e_z)``, in the p_x-p_y plane, so it fixes the tilts about
        p_x and p_y and leaves the rotation about p_z (the gravity axis of
        the pose, unobservable from it) as the ellipsoid fit's convention.
    """
    c = np.asarray(correction, dtype=float) @ (np.mean(np.asarray(readings, dtype=float), axis=0)
                                               - np.asarray(bias, dtype=float))
    nc = float(np.linalg.norm(c))
    if not (math.isfinite(nc) and abs(nc - g) < 0.2 * g):
        raise CalibrationError(f"hanging readings: corrected |a| = {nc!r} m/s^2 is not g = {g}")
    u = c / nc
    e = np.array([0.0, 0.0, -1.0])
    axis = np.cross(u, e)
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, float(u @ e))
    return np.eye(3) if s == 0.0 else rotation_from_vector(axis / s * angle)


def _rotation_vector(R) -> np.ndarray:
    """Rotation vector of the orthogonal polar factor of ``R`` (rad)."""
    U, _, Vt = np.linalg.svd(R)
    return rotation_vector(U @ Vt)


def _gyro_sensitivity(sensors, Dg, b0, b_rest, gyro, theta_enc, scale_p, rng, rate, turn_s,
                      turn_axis_error_rad, turn_reversal, turn_mount_error_rad, rig_tilt):
    """Procedure (e): the gyro's sensitivity matrix, column p from the swing
    (q, r regressed on the encoders' angle like p), p_y and p_z from one known
    turn each (two with ``turn_reversal``), integrated after removing the
    standstill bias ``b_rest`` (4.5.2, Fig 4.18); the rig's tilt per axis into
    ``rig_tilt`` (with the reversal)."""
    Dg_fit = np.eye(3)
    Dg_fit[0, 0] = scale_p
    for i in (1, 2):
        Dg_fit[i, 0] = gyro_scale(gyro[:, i], theta_enc, 1.0 / rate)[0]
    for k in (1, 2):
        rig = _tilted_axis(k, float(turn_axis_error_rad), rng)   # the rig's axis, mount 1
        mounts = [rig, _reversed(rig, k)] if turn_reversal else [rig]
        cols = []
        for axis in mounts:
            axis = _placed(axis, float(turn_mount_error_rad), rng)
            w = simulate_gyro_turn(Dg, b0, float(sensors.gyroscope.noise_std), axis, rng,
                                   rate_hz=rate, duration_s=turn_s)
            cols.append((w - b_rest).sum(axis=0) / rate / (2.0 * math.pi))
        Dg_fit[:, k] = np.mean(cols, axis=0)
        if turn_reversal:   # the rig's tilt against the body axis, from the two turns
            tilt = 0.5 * (cols[0] - cols[1])
            tilt[k] = 0.0
            rig_tilt[k] = tilt
    return Dg_fit


def fit_sensor_calibration(sensors, errors, seed: int = 0, *,
                           n_orientations: int = N_ORIENTATIONS,
                           samples_per_orientation: int = SAMPLES_PER_ORIENTATION,
                           swing_s: float = SWING_S,
                           standstill_s: float = STANDSTILL_S,
                           hang_s: float = HANG_S,
                           align_hanging: bool = True,
                           gyro_turns: bool = True,
                           turn_s: float = TURN_S,
                           turn_axis_error_rad: float = TURN_AXIS_ERROR_RAD,
                           turn_reversal: bool = True,
                           turn_mount_error_rad: float = TURN_MOUNT_ERROR_RAD,
                           upright_pose: bool = True,
                           floor_turns: bool = True,
                           floor_turn_s: float = FLOOR_TURN_S,
                           drawing=None) -> FittedCalibration:
    """Run the procedures (a)-(h) on ``sensors`` and fit them.

    Parameters
    ----------
    sensors : cmd_drake.systems.sensor_suite.SensorModels
        The scenario's sensors (their noise levels, bias random walk, rate
        and encoder resolution are used).
    errors : cmd_drake.systems.sensors.SensorErrors
        The run's errors of the gyroscope and the accelerometer (what the
        procedures measure).
    seed : int
        Seed of the procedures' own noise (``SeedSequence([seed, 3])``); in a
        diagram a number drawn in the Context
        (`cmd_drake.systems.ekf.CmdEkf`, ``calibration_seed``).
    n_orientations, samples_per_orientation, swing_s, standstill_s, hang_s :
        Sizes of the procedures (defaults: the module's constants).
    align_hanging : bool
        Apply (d), the tilt alignment from the hanging pose (default; (g)
        needs it).
        False: the ellipsoid fit's ``T`` as it is (its tilt stays).
    gyro_turns : bool
        Apply (e), the full gyro matrix from the swing (column p) and one
        known turn about each of p_y and p_z (default).  False: only the
        scale about p from the swing, ``T_g = diag(1 / S_p, 1, 1)``.
    turn_s, turn_axis_error_rad : float
        Duration of each turn and the std of the rig's axis error against
        the body axis (rad, per perpendicular direction).
    turn_reversal : bool
        Turn about each of p_y and p_z twice, the second time with the robot
        set on the rig rotated by 180 deg about that axis (default, (f) of
        the module docstring): the rig's tilt changes sign in the body frame
        and the mean of the two turns cancels it; their half difference is
        the rig's tilt, estimated from the data (``turn_rig_tilt``).  False:
        one turn each, the rig's error stays in ``T_g``.
    turn_mount_error_rad : float
        Std of the error of each placement of the robot on the rig (rad, per
        perpendicular direction), which the reversal does not cancel.
    upright_pose : bool
        With (d), also hang the robot upright (procedure (g), default): the
        accelerometer's bias is the mean of the two poses' readings instead
        of the ellipsoid fit's, so it no longer enters the tilt.
    floor_turns : bool
        Procedure (h) (default): a turn on the spot on the floor each way,
        ``floor_turn_s`` seconds each, simulated on the true robot
        (``sensors.params``: its r_w, l, alpha) and fitted with the wheel
        layout of the ``drawing`` (`fit_wheel_radius`); sets
        ``wheel_radius``.  Its draws come after the other procedures', which
        it leaves unchanged.
    drawing : CmdParameters, optional
        The wheel layout the fit assumes (the filter's model; default
        ``sensors.params``).

    Returns
    -------
    FittedCalibration
    """
    rng = _rng(seed)
    rig_tilt = {}
    g = float(sensors.params.g)
    rate = float(sensors.rate_hz)
    # (a) accelerometer: ellipsoid fit of readings at rest (4.5.3)
    Ta_true, ba_true = errors.accelerometer_correction()
    Da = np.linalg.inv(Ta_true)
    m = simulate_accelerometer_calibration(Da, ba_true, float(sensors.accelerometer.noise_std), g,
                                           rng, n_orientations, samples_per_orientation)
    acc = fit_accelerometer(m / g)
    Ta = acc.matrix
    ba = g * np.asarray(acc.bias)
    # (b) gyro scale about p from the swing against the encoders (4.5.2)
    Dg = np.linalg.inv(errors.gyro_correction())
    b0 = np.asarray(errors.gyro_initial_bias, dtype=float)
    gyro, enc = simulate_gyro_swing(Dg, b0, float(sensors.gyroscope.noise_std),
                                    float(sensors.encoder_step), int(sensors.n_w), rng,
                                    rate_hz=rate, duration_s=swing_s)
    theta_enc = -enc.mean(axis=1)
    scale_p, _ = gyro_scale(gyro[:, 0], theta_enc, 1.0 / rate)
    if not (math.isfinite(scale_p) and scale_p > 0):
        raise CalibrationError(f"gyro swing: the fitted scale {scale_p!r} is not positive")
    Tg = np.diag([1.0 / scale_p, 1.0, 1.0])
    # (c) standstill average of the gyro just before the run (4.6)
    rest = simulate_gyro_standstill(b0, float(sensors.gyroscope.noise_std),
                                    float(sensors.gyroscope.bias_random_walk), rng,
                                    rate_hz=rate, duration_s=standstill_s)
    b_rest = rest.mean(axis=0)
    if gyro_turns:
        Tg = np.linalg.inv(_gyro_sensitivity(
            sensors, Dg, b0, b_rest, gyro, theta_enc, scale_p, rng, rate, turn_s,
            turn_axis_error_rad, turn_reversal, turn_mount_error_rad, rig_tilt))
    # (d) after the swing: hanging at rest, theta_p = pi, f = (0, 0, -g)
    hang = simulate_accelerometer_hanging(Da, ba_true, float(sensors.accelerometer.noise_std), g,
                                          rng, rate_hz=rate, duration_s=hang_s)
    Ta_ell = Ta
    if align_hanging and upright_pose:
        # (g) the second gravity-fixed pose, upright (theta_p = 0): the mean of
        # the two poses' readings is the bias, free of the tilt
        up = simulate_accelerometer_hanging(Da, ba_true, float(sensors.accelerometer.noise_std),
                                            g, rng, rate_hz=rate, duration_s=hang_s,
                                            upright=True)
        ba = 0.5 * (up.mean(axis=0) + hang.mean(axis=0))
    Rh = hanging_alignment(Ta, ba, hang, g) if align_hanging else np.eye(3)
    Ta = Rh @ Ta_ell
    r_w = None
    if floor_turns:
        # (h) on the floor: a turn on the spot each way, the calibrated gyro's
        # yaw against the wheels' angles (r_w / l_i)
        turns = [simulate_floor_turn(sensors.params, Dg, b0,
                                     float(sensors.gyroscope.noise_std),
                                     float(sensors.encoder_step), rng, rate_hz=rate,
                                     duration_s=floor_turn_s, angle_rad=sign * 2.0 * math.pi)
                 for sign in (1.0, -1.0)]
        r_w = fit_wheel_radius(turns, Tg, b_rest,
                               sensors.params if drawing is None else drawing, rate)
    return FittedCalibration(
        accelerometer=acc, accelerometer_correction=Ta, accelerometer_bias=ba,
        gyro_scale_p=float(scale_p), gyro_correction=Tg, gyro_standstill_bias=b_rest,
        b_r=float((Tg @ b_rest)[2]),
        residual_rotation=_rotation_vector(Ta @ np.linalg.inv(Ta_true)),
        ellipsoid_correction=Ta_ell,
        ellipsoid_residual_rotation=_rotation_vector(Ta_ell @ np.linalg.inv(Ta_true)),
        hanging_alignment=_rotation_vector(Rh),
        initial_bias=(Tg @ b_rest)[:2].copy(),
        turn_rig_tilt=None if not rig_tilt else np.array([rig_tilt[1], rig_tilt[2]]),
        wheel_radius=r_w)
