"""Pendulum inertia and damping from a free swing, and the gyro's scale (thesis 4.4.7, 4.5.2).

Experiment (4.4.7, Fig 4.15).  The robot is inverted and its wheels are held,
so that the body swings freely about and beneath the wheel axis.  The body is
then a damped physical pendulum; rebuilt from the text (the printed equation
is lost in extraction), with a Coulomb term for the motors' kinetic friction
(4.3) as an option:

    I theta'' = -m_p g h_p sin(theta) - c theta' - tau_c sgn(theta')      (4.4.7)

``theta`` is the swing angle from the hanging equilibrium, ``I`` the body's
inertia about the wheel axis, ``c`` the viscous damping (N m s/rad) and
``tau_c`` the Coulomb friction torque (N m).  The motion alone fixes only
``omega_n^2 = m_p g h_p / I``, ``c / I`` and ``tau_c / I``; ``m_p`` and ``h_p``
come from `CmdParameters` (h_p from the suspension experiment, 4.4.6), so the
identified inertia scales with ``h_p``.

Signals (``gyroscope_calibration_data.csv``, 1 kHz: gyro ``p, q, r`` in the
pendulum frame, encoders ``theta_1..4``).  The swing is about the wheel axis
b_x = p_x, so it shows on ``p`` (standard deviation 0.63 rad/s against
0.003-0.004 rad/s on q and r; the code checks this).  An encoder reads its
wheel relative to the body, ``theta_ei = theta_i - theta_p`` (4.5.1); with the
wheels held ``theta_i`` is constant, so ``theta_p = -theta_ei + const``.  The
swing angle is taken from the mean of the encoders (their 0.77 mrad
quantisation is far below the swing), ``theta = -mean_i(theta_ei)``; the
equilibrium offset is a fitted parameter.

Fit.  Output error: the model is integrated (RK4 at the sample interval, the
sign function smoothed as ``tanh(theta' / 1e-2 rad/s)``) from a fitted
initial angle and rate, and ``(omega_n^2, c/I, tau_c/I, theta_eq, theta(0),
theta'(0))`` are adjusted by nonlinear least squares on the encoder angle; an
equation-error fit on Savitzky-Golay derivatives provides the start.
``fit_percent`` is the variance explained, ``100 (1 - SSE / SST)``;
``nrmse_fit_percent`` is MATLAB ``compare``'s "fit",
``100 (1 - ||e|| / ||y - mean(y)||)``.

Gyro scale (4.5.2: ``Omega_m,p = S_p Omega_p + b_p``).  The integral of ``p``
(trapezoid) is regressed on the encoder swing angle, a constant and time:
``int p dt = S_p theta_p + const + b_p t``; the slope is the scale, the time
coefficient the bias.  The cross-axis coupling is the slope of ``q`` and ``r``
against ``p``.

Findings on the prototype's log (8.72 s, twelve swings, amplitude 0.19 rad
decaying to 0.02 rad; defaults ``h_cm = 0.07``, ``m_p = 2.64`` kg,
``h_p = 0.08538`` m):

* ``omega_n = 8.624 rad/s`` (period 0.729 s), ``I = 0.0297 kg m^2`` about
  the wheel axis, ``c = 6.4e-3 N m s/rad``, ``tau_c = 4.1e-3 N m`` (all four
  motors together); the variance explained is 99.69 % (99.31 % with viscous
  damping only; MATLAB-style NRMSE fit 94.4 %, so the thesis' 99.1 % is not
  reproduced under that definition).  The residual is largest in the first
  0.3 s (release) and at the swing frequency (amplitude-dependent damping
  the model leaves out); fitting from 0.3 s gives 99.79 % and the same
  inertia to 0.3 %.  With viscous damping only, ``c = 1.3e-2 N m s/rad``.
  Both friction terms are far from the model's: the wheel joints' viscous
  friction ``n_w k_vw = 9.3e-5 N m s/rad`` is 70 times smaller than the
  identified ``c`` (which also holds air drag and the fixture), and the
  Coulomb torque is about 1 mN m per motor against 3.5 mN m in 4.3.
* The model's pitch inertia about the wheel axis, ``M[3,3] = I_pbx + m_p
  h_p^2 = 0.0315 + 0.0192 = 0.0507 kg m^2``, is 70 % larger than the
  identified 0.0297 kg m^2.  The identified value is instead close to
  ``I_pbx = 0.0315`` itself (which the author's code labels "measured in
  pendulum experiment"; with ``h_cm = 0.072`` m the fit gives 0.0306).  This
  strongly suggests that the author's ``I_pbx`` is the inertia *about the
  wheel axis*, and that the model (code and Appendix A.3) adds ``m_p h_p^2``
  a second time (item 5 of docs/api/guide/conventions.md is the same double count); the CoM
  inertia consistent with this log is ``I - m_p h_p^2 = 0.0105 kg m^2``
  (``com_inertia_kgm2``).  No model file is changed here.
* Gyro scale about p: 1.038 against the mean encoder (1.024 to 1.045
  against single encoders: the encoders disagree by 2 %, encoder 1 swinging
  more than 2-4, so the wheels were not perfectly held), i.e. beyond the
  MPU9250's +-3 % scale tolerance, unless the encoders under-read the swing;
  bias 2e-4 rad/s; cross-axis q/p = -0.4 %, r/p = -0.5 %.
"""

import math
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.calibration import CalibrationError, read_csv_columns, read_csv_header
from cmd_drake.params import TypedYaml

_COLUMNS = ("p", "q", "r")
_MIN_ROWS = 500
_SIGN_EPS = 1e-2  # rad/s, smoothing of sgn(theta') in the Coulomb term
FRICTION_MODELS = ("viscous", "viscous+coulomb")


@dataclass
class PendulumCalibration(TypedYaml):
    """Result of `calibrate_pendulum` (SI units).

    Attributes
    ----------
    inertia_kgm2 : float
        ``I`` of (4.4.7): the body's inertia about the wheel (swing) axis.
    damping : float
        Viscous damping ``c`` (N m s/rad).
    coulomb_torque_nm : float
        Coulomb friction ``tau_c`` (N m; 0 for ``friction="viscous"``).
    natural_frequency_rad_s : float
        ``omega_n = sqrt(m_p g h_p / I)``.
    damping_ratio : float
        ``c / (2 I omega_n)``.
    fit_percent : float
        Variance of the swing angle explained by the model, %.
    nrmse_fit_percent : float
        ``100 (1 - ||e|| / ||y - mean y||)`` (MATLAB ``compare``), %.
    gyro_scale : float
        Scale ``S_p`` of the gyro about the swing axis against the mean encoder.
    gyro_scale_per_encoder : list of float
        The same against each encoder.
    gyro_bias_rad_s : float
        Bias ``b_p`` over the log.
    gyro_cross_axis : list of 2 float
        Slopes of q and r against p (cross-axis coupling).
    mass_kg, com_height_m : float
        ``m_p`` and ``h_p`` used to turn ``omega_n`` into ``I``.
    model_pitch_inertia_kgm2 : float
        The model's pitch inertia about the wheel axis, ``I_pbx + m_p h_p^2``.
    com_inertia_kgm2 : float
        ``I - m_p h_p^2``: the CoM inertia consistent with the swing.
    equilibrium_encoder_rad : float
        Mean encoder reading at the hanging equilibrium.
    friction : str
        ``"viscous"`` or ``"viscous+coulomb"``.
    sample_rate_hz, fit_start_s : float
        Log rate and the start of the fitted window.
    samples : int
        Samples in the fitted window.
    """

    #: `TypedYaml` raises this for a bad file.
    _yaml_error = CalibrationError

    inertia_kgm2: float = 0.0
    damping: float = 0.0
    coulomb_torque_nm: float = 0.0
    natural_frequency_rad_s: float = 0.0
    damping_ratio: float = 0.0
    fit_percent: float = 0.0
    nrmse_fit_percent: float = 0.0
    gyro_scale: float = 1.0
    gyro_scale_per_encoder: List[float] = field(default_factory=list)
    gyro_bias_rad_s: float = 0.0
    gyro_cross_axis: List[float] = field(default_factory=lambda: [0.0, 0.0])
    mass_kg: float = 0.0
    com_height_m: float = 0.0
    model_pitch_inertia_kgm2: float = 0.0
    com_inertia_kgm2: float = 0.0
    equilibrium_encoder_rad: float = 0.0
    friction: str = "viscous+coulomb"
    sample_rate_hz: float = 1000.0
    fit_start_s: float = 0.0
    samples: int = 0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Check every field; raise `CalibrationError` naming the first bad one."""
        for name in ("inertia_kgm2", "damping", "coulomb_torque_nm", "natural_frequency_rad_s",
                     "damping_ratio", "fit_percent", "nrmse_fit_percent", "gyro_scale",
                     "gyro_bias_rad_s", "mass_kg", "com_height_m", "model_pitch_inertia_kgm2",
                     "com_inertia_kgm2", "equilibrium_encoder_rad", "sample_rate_hz",
                     "fit_start_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise CalibrationError(f"{name}: must be a finite number, got {value!r}")
            setattr(self, name, float(value))
        for name in ("inertia_kgm2", "damping", "coulomb_torque_nm", "natural_frequency_rad_s",
                     "mass_kg", "com_height_m", "model_pitch_inertia_kgm2", "fit_start_s"):
            if getattr(self, name) < 0:
                raise CalibrationError(f"{name}: must be >= 0, got {getattr(self, name)!r}")
        if self.sample_rate_hz <= 0:
            raise CalibrationError(f"sample_rate_hz: must be positive, got {self.sample_rate_hz!r}")
        if self.gyro_scale <= 0:
            raise CalibrationError(f"gyro_scale: must be positive, got {self.gyro_scale!r}")
        if self.friction not in FRICTION_MODELS:
            raise CalibrationError(
                f"friction: must be one of {', '.join(FRICTION_MODELS)}, got {self.friction!r}")
        for name in ("gyro_scale_per_encoder", "gyro_cross_axis"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise CalibrationError(f"{name}: must be a list of finite numbers")
            setattr(self, name, [float(v) for v in arr])
        if len(self.gyro_cross_axis) != 2:
            raise CalibrationError(
                f"gyro_cross_axis: must hold 2 numbers (q/p, r/p), got {self.gyro_cross_axis}")

    def report(self) -> str:
        """A short human-readable summary (what the CLI prints)."""
        per = ", ".join(f"{s:.4f}" for s in self.gyro_scale_per_encoder)
        return (
            f"physical pendulum fit ({self.friction}) over {self.samples} samples\n"
            f"  natural frequency  {self.natural_frequency_rad_s:.4f} rad/s "
            f"(period {2 * math.pi / self.natural_frequency_rad_s:.4f} s), "
            f"damping ratio {self.damping_ratio:.4f}\n"
            f"  inertia about the wheel axis {self.inertia_kgm2:.5f} kg m^2 "
            f"(m_p {self.mass_kg:.3f} kg, h_p {self.com_height_m:.5f} m)\n"
            f"  model I_pbx + m_p h_p^2      {self.model_pitch_inertia_kgm2:.5f} kg m^2 "
            f"(ratio {self.model_pitch_inertia_kgm2 / self.inertia_kgm2:.3f})\n"
            f"  damping {self.damping:.3e} N m s/rad, Coulomb {self.coulomb_torque_nm:.3e} N m\n"
            f"  variance explained {self.fit_percent:.2f} %  (NRMSE fit "
            f"{self.nrmse_fit_percent:.2f} %)\n"
            f"  gyro scale about p {self.gyro_scale:.4f} (per encoder {per}), "
            f"bias {self.gyro_bias_rad_s:.2e} rad/s, cross-axis q/p "
            f"{self.gyro_cross_axis[0]:+.4f} r/p {self.gyro_cross_axis[1]:+.4f}")


# -----------------------------------------------------------------------------
def _simulate(n: int, h: float, w2: float, gamma: float, kappa: float, theta_eq: float,
              theta_0: float, dtheta_0: float) -> np.ndarray:
    """RK4 samples of ``theta'' = -w2 sin(theta - theta_eq) - gamma theta'
    - kappa tanh(theta' / eps)`` at ``k h``, k = 0..n-1 (scalar floats, fast)."""
    sin, tanh = math.sin, math.tanh
    eps = _SIGN_EPS
    out = np.empty(n)
    x, v = float(theta_0), float(dtheta_0)
    hh = 0.5 * h
    h6 = h / 6.0
    for k in range(n):
        out[k] = x
        a1 = -w2 * sin(x - theta_eq) - gamma * v - kappa * tanh(v / eps)
        x2, v2 = x + hh * v, v + hh * a1
        a2 = -w2 * sin(x2 - theta_eq) - gamma * v2 - kappa * tanh(v2 / eps)
        x3, v3 = x + hh * v2, v + hh * a2
        a3 = -w2 * sin(x3 - theta_eq) - gamma * v3 - kappa * tanh(v3 / eps)
        x4, v4 = x + h * v3, v + h * a3
        a4 = -w2 * sin(x4 - theta_eq) - gamma * v4 - kappa * tanh(v4 / eps)
        x += h6 * (v + 2 * v2 + 2 * v3 + v4)
        v += h6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return out


def simulate_pendulum(n: int, dt: float, inertia: float, damping: float, coulomb_torque: float,
                      m_p: float, h_p: float, g: float, theta_0: float,
                      dtheta_0: float = 0.0) -> np.ndarray:
    """Samples of the damped physical pendulum (4.4.7) at ``t = k dt``, k < n.

    ``theta`` is measured from the hanging equilibrium; the sign function of
    the Coulomb term is smoothed as ``tanh(theta' / 1e-2 rad/s)``.
    """
    if not (inertia > 0 and dt > 0 and n >= 1):
        raise CalibrationError(f"simulate_pendulum: need inertia > 0, dt > 0, n >= 1, got "
                               f"{inertia!r}, {dt!r}, {n!r}")
    return _simulate(int(n), float(dt), m_p * g * h_p / inertia, damping / inertia,
                     coulomb_torque / inertia, 0.0, theta_0, dtheta_0)


def _initial_guess(theta: np.ndarray, dt: float, friction: str):
    """Equation-error least squares on Savitzky-Golay derivatives."""
    from scipy.signal import savgol_filter
    window = min(51, (len(theta) // 4) * 2 + 1)
    d1 = savgol_filter(theta, window, 3, deriv=1, delta=dt)
    d2 = savgol_filter(theta, window, 3, deriv=2, delta=dt)
    cols = [-np.sin(theta), np.cos(theta), -d1]
    if friction == "viscous+coulomb":
        cols.append(-np.sign(d1))
    A = np.column_stack(cols)
    k = slice(window, len(theta) - window)
    c, *_ = np.linalg.lstsq(A[k], d2[k], rcond=None)
    # -w2 sin(theta - eq) = -w2 cos(eq) sin(theta) + w2 sin(eq) cos(theta)
    w2 = math.hypot(c[0], c[1])
    theta_eq = math.atan2(c[1], c[0])
    gamma = max(float(c[2]), 0.0)
    kappa = max(float(c[3]), 0.0) if friction == "viscous+coulomb" else 0.0
    return w2, gamma, kappa, theta_eq, float(theta[0]), float(d1[0])


def fit_pendulum(theta, dt: float, *, friction: str = "viscous+coulomb"):
    """Fit (4.4.7) to a sampled swing angle by output-error least squares.

    Parameters
    ----------
    theta : array_like, shape (N,)
        Swing angle (rad) at ``t = k dt``, any constant offset.
    dt : float
        Sample interval (s).
    friction : {"viscous+coulomb", "viscous"}
        Damping terms of the model.

    Returns
    -------
    dict
        ``w2`` (omega_n^2, 1/s^2), ``gamma`` (c / I, 1/s), ``kappa``
        (tau_c / I, 1/s^2), ``theta_eq``, ``theta_0``, ``dtheta_0``,
        ``fitted`` (the model's angle samples), ``fit_percent`` and
        ``nrmse_fit_percent``.
    """
    from scipy.optimize import least_squares

    if friction not in FRICTION_MODELS:
        raise CalibrationError(
            f"friction: must be one of {', '.join(FRICTION_MODELS)}, got {friction!r}")
    y = np.asarray(theta, dtype=float)
    n = len(y)
    if n < _MIN_ROWS:
        raise CalibrationError(f"theta: need at least {_MIN_ROWS} samples, got {n}")
    w2, gamma, kappa, eq, th0, dth0 = _initial_guess(y, dt, friction)
    if not w2 > 0:
        raise CalibrationError("theta: no pendulum oscillation found in the swing angle")
    coulomb = friction == "viscous+coulomb"

    def model(p):
        return _simulate(n, dt, p[0], p[1], p[2] if coulomb else 0.0, p[3], p[4], p[5])

    p0 = [w2, gamma, kappa, eq, th0, dth0]
    scale = [max(w2, 1.0) * 0.01, 0.05, 0.05, 0.01, 0.01, 0.1]
    if not coulomb:
        fun = lambda q: model(np.insert(q, 2, 0.0)) - y  # noqa: E731
        sol = least_squares(fun, np.delete(p0, 2), x_scale=np.delete(scale, 2))
        p = np.insert(sol.x, 2, 0.0)
    else:
        sol = least_squares(lambda q: model(q) - y, p0, x_scale=scale)
        p = sol.x
    fitted = model(p)
    e = y - fitted
    sst = float(np.sum((y - y.mean()) ** 2))
    return dict(w2=float(p[0]), gamma=float(p[1]), kappa=float(p[2]), theta_eq=float(p[3]),
                theta_0=float(p[4]), dtheta_0=float(p[5]), fitted=fitted,
                fit_percent=100.0 * (1.0 - float(e @ e) / sst),
                nrmse_fit_percent=100.0 * (1.0 - math.sqrt(float(e @ e) / sst)))


def gyro_scale(rate: np.ndarray, theta_p: np.ndarray, dt: float):
    """``int rate dt = S theta_p + const + b t`` by least squares -> (S, b)."""
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
    t = np.arange(len(rate)) * dt
    A = np.column_stack([theta_p, np.ones_like(t), t])
    c, *_ = np.linalg.lstsq(A, integral, rcond=None)
    return float(c[0]), float(c[2])


def calibrate_pendulum(csv_path, params=None, *, friction: str = "viscous+coulomb",
                       sample_rate_hz: float = 1000.0,
                       fit_start_s: float = 0.0) -> PendulumCalibration:
    """Identify the pendulum inertia and damping and the gyro's scale about the
    swing axis from a free-swing log (module docstring).

    Parameters
    ----------
    csv_path : str or Path
        CSV with header ``p,q,r,theta_1,...,theta_n`` (rad/s, rad), e.g.
        ``../shared/data/calibration/gyroscope_calibration_data.csv``.
    params : CmdParameters, optional
        Supplies ``m_p``, ``h_p``, ``g`` and ``I_pbx`` (prototype default).
    friction : {"viscous+coulomb", "viscous"}
        Damping terms of (4.4.7).
    sample_rate_hz : float
        Rate of the log (1 kHz on the prototype; the CSV has no time column).
    fit_start_s : float
        Start of the window fitted (e.g. 0.3 s to leave out the release).

    Returns
    -------
    PendulumCalibration

    Raises
    ------
    CalibrationError
        A file in the wrong format (missing columns, non-numeric values, too
        few rows), no encoder columns, or a log whose swing is not about p.
    """
    from cmd_drake.params import CmdParameters
    if params is None:
        params = CmdParameters()
    if not (isinstance(sample_rate_hz, (int, float)) and sample_rate_hz > 0):
        raise CalibrationError(f"sample_rate_hz: must be positive, got {sample_rate_hz!r}")
    dt = 1.0 / float(sample_rate_hz)

    from pathlib import Path
    header = [c.strip() for c in read_csv_header(csv_path).strip().split(",")]
    encoders = sorted((c for c in header if c.startswith("theta_") and c[6:].isdigit()),
                      key=lambda c: int(c[6:]))
    if not encoders:
        raise CalibrationError(
            f"{Path(csv_path)}: missing encoder columns theta_1..theta_n; expected a header "
            f"p,q,r,theta_1,...")
    data = read_csv_columns(csv_path, _COLUMNS + tuple(encoders), _MIN_ROWS)
    k0 = int(round(fit_start_s * sample_rate_hz))
    if not 0 <= k0 <= len(data) - _MIN_ROWS:
        raise CalibrationError(
            f"fit_start_s: {fit_start_s!r} s leaves fewer than {_MIN_ROWS} samples of the "
            f"{len(data)} in {Path(csv_path).name}")
    data = data[k0:]
    p, q, r = data[:, 0], data[:, 1], data[:, 2]
    enc = data[:, 3:]
    sd = data[:, :3].std(axis=0)
    if not sd[0] > 10.0 * max(sd[1], sd[2]):
        raise CalibrationError(
            f"{Path(csv_path)}: the swing does not show on p (rate std p {sd[0]:.3g}, "
            f"q {sd[1]:.3g}, r {sd[2]:.3g} rad/s); expected a swing about the wheel axis")

    # wheels held: theta_ei = theta_i - theta_p with theta_i constant (4.5.1)
    enc_mean = enc.mean(axis=1)
    theta_p = -enc_mean
    fit = fit_pendulum(theta_p, dt, friction=friction)

    m_p, h_p, g = params.m_p, params.h_p, params.g
    if h_p <= 0:
        raise CalibrationError("params.h_p: must be positive to turn the swing into an inertia")
    inertia = m_p * g * h_p / fit["w2"]
    omega_n = math.sqrt(fit["w2"])
    scale, bias = gyro_scale(p, theta_p, dt)
    per_encoder = [gyro_scale(p, -enc[:, i], dt)[0] for i in range(enc.shape[1])]
    cross = [float(np.polyfit(p, q, 1)[0]), float(np.polyfit(p, r, 1)[0])]
    return PendulumCalibration(
        inertia_kgm2=inertia,
        damping=fit["gamma"] * inertia,
        coulomb_torque_nm=fit["kappa"] * inertia,
        natural_frequency_rad_s=omega_n,
        damping_ratio=fit["gamma"] / (2.0 * omega_n),
        fit_percent=fit["fit_percent"],
        nrmse_fit_percent=fit["nrmse_fit_percent"],
        gyro_scale=scale,
        gyro_scale_per_encoder=per_encoder,
        gyro_bias_rad_s=bias,
        gyro_cross_axis=cross,
        mass_kg=m_p,
        com_height_m=h_p,
        model_pitch_inertia_kgm2=params.I_pbx + m_p * h_p ** 2,
        com_inertia_kgm2=inertia - m_p * h_p ** 2,
        equilibrium_encoder_rad=-fit["theta_eq"],
        friction=friction,
        sample_rate_hz=float(sample_rate_hz),
        fit_start_s=k0 * dt,
        samples=int(len(data)))
