"""The calibration procedures of 4.5 run on the simulated sensors (``calibrated: fitted``).

The EKF can be given three calibrations of the sensors it reads
(`cmd_drake.systems.ekf.EkfEstimatorConfig.calibrated`): ``ideal`` (the exact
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
    order of the cross-axis misalignment (+-2 % for the MPU9250 class) stays,
    and its part about ``p_x`` is a pitch offset the filter cannot tell from
    a lean (`FittedCalibration.residual_rotation`).
(b) gyroscope scale about p_x, 4.5.2 (`simulate_gyro_swing`): wheels held,
    the body swings freely (a damped oscillation with the prototype's
    frequency and decay, `cmd_drake.calibration.pendulum`'s findings) while
    the quantised encoders give the swing angle ``theta_p = -mean(theta_e) +
    const``; the integral of the gyro's ``p`` is regressed on it
    (`cmd_drake.calibration.pendulum._gyro_scale`, the real log's code).  The
    filter divides ``p`` by the fitted scale (``q``, ``r`` keep their scale
    and cross-axis errors: the swing calibrates only its own axis).
(c) gyro bias about p_z (4.6: ``b_r`` "set to a constant value measured
    while the system is stationary", `simulate_gyro_standstill`): the mean of
    ``standstill_s`` seconds of readings at rest just before the run, the
    bias following its random walk backwards from its value at ``t = 0``.

The procedures' noise comes from its own stream, ``SeedSequence([seed, 3])``
(the sensors' fixed errors use ``[seed, 1]``, their run-time noise
``[seed, 2]``), so a scenario stays reproducible and the run's readings are
unchanged by the calibration.

What it recovers (default sensors, seeds 0-9, `tests/test_calibration_simulated.py`
checks seeds 0-4): the accelerometer bias within 5e-3 m/s^2 (drawn std 0.05),
``T^T T`` within 1.7e-3, the gyro's scale about p within 4e-5 (drawn error
up to 3 %), the standstill ``b_r`` within 2e-4 rad/s (drawn std 1e-2).  What
it cannot recover: the residual rotation of the accelerometer frame,
0.6-2.0 % per axis (seed 0: 0.0158 rad about p_x, a pitch offset).

Effect on the estimate (seed 0; ideal / fitted / none):

=====================================  ==========  =========  =========
balance_ekf.yaml  theta_p RMS (rad)     4.1e-4      2.16e-2    3.05e-2
                  final |y - 1| (m)     0.0007      0.277      0.401
                  dead reckoning (m)    0.0014      0.0023     0.027
gap_navigation    theta_p RMS (rad)     8.6e-4      1.96e-2    2.21e-2
                  tracking RMS (m)      0.0071      0.088      0.113
                  min clearance (m)     0.040       -0.039     -0.058
                  dead reckoning (m)    0.00016     0.0025     0.025
60 s random drive theta_p RMS (rad)     2.7e-4      4.5e-2     3.7e-2
                  final |(x, y)| (m)    0.0031      0.242      0.365
                  dead reckoning (m)    0.00018     0.027      0.023
=====================================  ==========  =========  =========

The fitted calibration removes the bias and scale errors (dead reckoning on
the balance and gap scenarios 10x better than none) but not the tilt, so the
pitch estimate keeps an offset of the order of the residual rotation about
p_x, the LQR balances the robot leaning by it and holds a position offset
(``-K_theta / K_y`` times the offset), and issue 4's 0.005 rad is missed by
a factor 4-9.  ``fitted`` is therefore not the default (``ideal`` is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_drake.calibration import CalibrationError
from cmd_drake.calibration.accelerometer import AccelerometerCalibration, fit_accelerometer
from cmd_drake.calibration.pendulum import _gyro_scale

#: Defaults of the simulated procedures.
N_ORIENTATIONS = 200
SAMPLES_PER_ORIENTATION = 50
SWING_S = 8.0
SWING_AMPLITUDE_RAD = 0.19          # the prototype's log: 0.19 rad decaying to 0.02 rad
SWING_OMEGA_N = 8.624               # rad/s, identified on the prototype's log
SWING_DAMPING_RATIO = 0.0125        # c / (2 I omega_n) with c = 6.4e-3, I = 0.0297
STANDSTILL_S = 2.0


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
        ``diag(1 / gyro_scale_p, 1, 1)``.
    gyro_standstill_bias : ndarray (3)
        Mean of the standstill readings (rad/s), in the sensor's frame.
    b_r : float
        The filter's fixed bias about p_z: ``(gyro_correction b)[2]``.
    residual_rotation : ndarray (3)
        Rotation vector (rad) of ``T_fit T^-1`` against the true correction
        (set by `fit_sensor_calibration` when the truth is known): what the
        ellipsoid fit cannot see; its x component is a pitch offset.
    """

    accelerometer: AccelerometerCalibration
    accelerometer_correction: np.ndarray
    accelerometer_bias: np.ndarray
    gyro_scale_p: float
    gyro_correction: np.ndarray
    gyro_standstill_bias: np.ndarray
    b_r: float
    residual_rotation: np.ndarray

    def summary(self) -> dict:
        """JSON-friendly entries for the run's info."""
        return {"accelerometer_bias_m_s2": [float(v) for v in self.accelerometer_bias],
                "accelerometer_correction": np.asarray(self.accelerometer_correction).tolist(),
                "gyro_scale_p": float(self.gyro_scale_p),
                "gyro_standstill_bias_rad_s": [float(v) for v in self.gyro_standstill_bias],
                "b_r": float(self.b_r),
                "accelerometer_residual_rotation_rad": [float(v) for v in
                                                        self.residual_rotation]}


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
    ``theta_i - theta_p`` quantised to ``encoder_step`` (the wheels' held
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
    enc = encoder_step * np.floor((held[None, :] - theta_p[:, None]) / encoder_step)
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


def _rotation_vector(R) -> np.ndarray:
    """Rotation vector of the orthogonal polar factor of ``R`` (rad)."""
    U, _, Vt = np.linalg.svd(R)
    Q = U @ Vt
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(Q).as_rotvec()


def fit_sensor_calibration(sensors, seed: int = 0, *,
                           n_orientations: int = N_ORIENTATIONS,
                           samples_per_orientation: int = SAMPLES_PER_ORIENTATION,
                           swing_s: float = SWING_S,
                           standstill_s: float = STANDSTILL_S) -> FittedCalibration:
    """Run the procedures (a)-(c) on ``sensors`` and fit them.

    Parameters
    ----------
    sensors : cmd_drake.systems.sensor_suite.SensorModels
        The scenario's sensors (their fixed errors, noise levels, rate and
        encoder resolution are used; their run-time noise streams are not
        touched).
    seed : int
        Seed of the procedures' noise (``SeedSequence([seed, 3])``).

    Returns
    -------
    FittedCalibration
    """
    rng = _rng(seed)
    g = float(sensors.params.g)
    rate = float(sensors.rate_hz)
    # (a) accelerometer: ellipsoid fit of readings at rest (4.5.3)
    Ta_true, ba_true = sensors.accelerometer_correction()
    Da = np.linalg.inv(Ta_true)
    m = simulate_accelerometer_calibration(Da, ba_true, float(sensors.accelerometer.noise_std), g,
                                           rng, n_orientations, samples_per_orientation)
    acc = fit_accelerometer(m / g)
    Ta = acc.matrix
    ba = g * np.asarray(acc.bias)
    # (b) gyro scale about p from the swing against the encoders (4.5.2)
    Dg = np.linalg.inv(sensors.gyro_correction())
    b0 = np.asarray(sensors.gyro_initial_bias, dtype=float)
    gyro, enc = simulate_gyro_swing(Dg, b0, float(sensors.gyroscope.noise_std),
                                    float(sensors.encoder_step), int(sensors.n_w), rng,
                                    rate_hz=rate, duration_s=swing_s)
    scale_p, _ = _gyro_scale(gyro[:, 0], -enc.mean(axis=1), 1.0 / rate)
    if not (math.isfinite(scale_p) and scale_p > 0):
        raise CalibrationError(f"gyro swing: the fitted scale {scale_p!r} is not positive")
    Tg = np.diag([1.0 / scale_p, 1.0, 1.0])
    # (c) standstill average of the gyro just before the run (4.6)
    rest = simulate_gyro_standstill(b0, float(sensors.gyroscope.noise_std),
                                    float(sensors.gyroscope.bias_random_walk), rng,
                                    rate_hz=rate, duration_s=standstill_s)
    b_rest = rest.mean(axis=0)
    return FittedCalibration(
        accelerometer=acc, accelerometer_correction=Ta, accelerometer_bias=ba,
        gyro_scale_p=float(scale_p), gyro_correction=Tg, gyro_standstill_bias=b_rest,
        b_r=float((Tg @ b_rest)[2]),
        residual_rotation=_rotation_vector(Ta @ np.linalg.inv(Ta_true)))
