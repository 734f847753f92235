"""The robot's uncertain parameters from a recorded run (pure math, no Simulator).

The signals (`IdentificationData`, uniformly sampled): the lean ``theta_p``,
the rates ``dtheta_p`` and ``dphi`` (the gyro's), the encoder angles
``theta_i - theta_p`` (the wheels relative to the body) and the torque in
effect.  They are smoothed and differentiated with a Savitzky-Golay filter
(`scipy.signal.savgol_filter`, cubic, ``window_s`` wide; the torque is
smoothed by the same filter, so both sides of the dynamics see one
filter).  For a trial parameter vector the body velocities follow from the
no-slip kinematics (thesis 3.1.5): per sample,

    r_w (de_i + dtheta_p) = -(cot alpha_i vx + vy) - l_i dphi

is solved for ``(vx, vy)`` in least squares over the ``n_w >= 3`` wheels; the
residual of that fit (the wheels' disagreement, which vanishes only at the
true ``r_w`` when the robot turns: the gyro's yaw against the wheel angles)
is one block of residuals.  The other is the dynamics (3.2.34) of
`cmd_drake.model.dynamics.CmdModel`,

    M(p) dv + C(p, v) v + G(p) - F v - B tau = 0,

row by row, each row scaled by its residual's RMS (iteratively reweighted
least squares, three passes).  The dynamics are linear in the base parameters
``m_p h_p`` (gravity and the lean's coupling to the acceleration across the
axis), ``m_p + n_w m_w + I_wx sum cot^2 / r_w^2`` (translation),
``I_pbx + m_p h_p^2`` (pitch), ``I_pby - I_pbz + m_p h_p^2`` and
``n_w I_wyz + m_w sum l^2 + I_pbz`` (yaw) and the friction coefficients;
``r_w`` enters the input map and the kinematics nonlinearly.  The fit is
done in the physical parameters `PARAMETERS` directly
(`scipy.optimize.least_squares`, in ``log(value / nominal)`` within
``+-BOUND``, with a weak
prior of `PRIOR_STD` towards the nominal model so that an unexcited
direction stays where it was), holding the wheels' mass and inertias
``m_w, I_wx, I_wyz``, the geometry ``alpha, l, r_r`` and ``g`` at the
nominal model's values.  With those held, ``m_p`` follows from the
translational mass and ``h_p`` from ``m_p h_p``; the three inertias from the
pitch and yaw base parameters.

The linearity makes the fit cheap: at a fixed ``r_w`` the windows' dynamics
residuals are an affine function of ``(m_p, m_p h_p, m_p h_p^2, I_pbx,
I_pby, I_pbz, k_vw, k_vr, k_rw)``, which ten evaluations of the model at
every sample determine exactly; two such maps ``1e-3`` apart in ``log r_w``,
interpolated, carry the fit in ``r_w`` (resampled when the fit leaves
them).  The kinematic residuals are affine in ``1 / r_w``: their sum of
squares is a quadratic in it, computed once, which also gives the starting
``r_w`` in closed form.  Each trial of the fit is then a small matrix
product, not the model at every sample.

Confidence intervals come from the data-only Fisher information ``J^T J``
of the weighted residuals at the solution, inflated by the residuals'
correlation length (the smoothing window in samples: neighbouring
residuals share most of their data); a parameter whose relative 1-sigma
exceeds `UNEXCITED_REL_STD` is reported as not excited by the run and
keeps its nominal value.  The singular values of the scaled Jacobian say how
many directions the run excites (`Identification.singular_values`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cmd_drake.calibration import CalibrationError
from cmd_drake.params import CmdParameters

__all__ = ["PARAMETERS", "PRIOR_STD", "UNEXCITED_REL_STD", "Identification",
           "IdentificationData", "identify", "regressor_signals", "sensor_data"]

#: The parameters fitted, in this order.
PARAMETERS = ("m_p", "h_p", "I_pbx", "I_pby", "I_pbz", "k_vw", "k_vr", "k_rw", "r_w")
#: Std of the prior towards the nominal model, in log(value / nominal) (0.5: ~50 %).
PRIOR_STD = 0.5
#: A parameter whose relative 1-sigma (data only) exceeds this is not excited.
UNEXCITED_REL_STD = 0.05
#: The fit searches each parameter within nominal x exp(+-BOUND).
BOUND = 1.0
#: Samples a fit needs after the smoothing window's edges are dropped.
MIN_SAMPLES = 50


@dataclass
class IdentificationData:
    """A recorded run's signals, uniformly sampled (SI units).

    Attributes
    ----------
    t : array (N)
        Sample times (s), uniformly spaced.
    theta_p, dtheta_p, dphi : arrays (N)
        The lean (rad) and the pitch and yaw rates (rad/s).
    encoders : array (N x n_w)
        Wheel angles relative to the body (rad).
    tau : array (N x n_w)
        The wheel torques in effect (N m).
    source : str
        What the signals were read from (for messages).
    tau_steps : (times (M), torques (M x n_w)) or None
        The torque commands at the control rate, each held until the next:
        where given, the dynamics integrate these exactly (a log sampled
        slower than the control); else ``tau`` held from each sample.
    """

    t: np.ndarray
    theta_p: np.ndarray
    dtheta_p: np.ndarray
    dphi: np.ndarray
    encoders: np.ndarray
    tau: np.ndarray
    source: str = "log"
    tau_steps: tuple = None

    def check(self, n_w: int) -> None:
        """Raise `CalibrationError` (one line) unless the arrays are finite, of
        matching lengths, ``n_w`` wheels wide and uniformly sampled."""
        t = np.asarray(self.t, dtype=float)
        n = len(t)
        for name in ("theta_p", "dtheta_p", "dphi", "encoders", "tau"):
            a = np.asarray(getattr(self, name), dtype=float)
            if len(a) != n:
                raise CalibrationError(f"{self.source}: {name}: {len(a)} samples, t has {n}")
            if not np.all(np.isfinite(a)):
                raise CalibrationError(f"{self.source}: {name}: not every sample is finite")
        for name in ("encoders", "tau"):
            a = np.asarray(getattr(self, name))
            if a.ndim != 2 or a.shape[1] != n_w:
                raise CalibrationError(f"{self.source}: {name}: {a.shape[-1] if a.ndim == 2 else 1} "
                                       f"columns, the robot has {n_w} wheels")
        if n < 3:
            raise CalibrationError(f"{self.source}: t: {n} samples, at least {MIN_SAMPLES} needed")
        if self.tau_steps is not None:
            tc, values = (np.asarray(a, dtype=float) for a in self.tau_steps)
            if values.ndim != 2 or values.shape != (len(tc), n_w) or not np.all(np.diff(tc) > 0) \
                    or not np.all(np.isfinite(values)) or tc[0] > t[0] + 1e-9:
                raise CalibrationError(f"{self.source}: tau_steps: must be increasing times from "
                                       f"the first sample on and {n_w} finite torques each")
        dt = np.diff(t)
        if not (np.all(dt > 0) and np.ptp(dt) <= 1e-6 * max(float(np.mean(dt)), 1e-12) + 1e-9):
            raise CalibrationError(f"{self.source}: t: the samples must be uniformly spaced")


@dataclass
class Identification:
    """The result of `identify`.

    Attributes
    ----------
    params : CmdParameters
        The nominal model with every excited parameter replaced by its fit.
    estimates, std : dict
        Each `PARAMETERS` name's fitted value and its 1-sigma (data only;
        ``inf`` where the run carries no information on it).
    excited : dict
        Each name: True where its relative 1-sigma is below `UNEXCITED_REL_STD`.
    nominal : dict
        The nominal model's values.
    base : dict
        The base parameters (module docstring) with their 1-sigma, as
        ``{name: (value, std)}``.
    singular_values : list
        Of the scaled (relative) data Jacobian, largest first.
    weakest_direction : dict
        The right singular vector of the smallest singular value (relative
        parameter changes the run cannot tell apart).
    rms_residual : dict
        RMS of each residual row at the solution (the dynamics rows in
        their units, the kinematics in rad/s m).
    samples : int
        Samples used.
    notes : list
        Remarks for the reader (which parameters kept their nominal value).
    """

    params: CmdParameters
    estimates: dict
    std: dict
    excited: dict
    nominal: dict
    base: dict
    singular_values: list
    weakest_direction: dict
    rms_residual: dict
    samples: int
    notes: list = field(default_factory=list)

    def unexcited(self) -> list:
        """The names of the parameters the run does not excite."""
        return [k for k in PARAMETERS if not self.excited[k]]

    def summary(self) -> dict:
        """A JSON-able summary."""
        def ci(k):
            s = self.std[k]
            return None if not math.isfinite(s) else [self.estimates[k] - 1.96 * s,
                                                      self.estimates[k] + 1.96 * s]
        return {
            "parameters": {k: {"estimate": self.estimates[k], "std": _finite(self.std[k]),
                               "ci95": ci(k), "nominal": self.nominal[k],
                               "excited": bool(self.excited[k])} for k in PARAMETERS},
            "not_excited": self.unexcited(),
            "base_parameters": {k: {"estimate": v, "std": _finite(s)}
                                for k, (v, s) in self.base.items()},
            "singular_values": self.singular_values,
            "weakest_direction": self.weakest_direction,
            "rms_residual": self.rms_residual,
            "samples": self.samples,
            "held_at_nominal": ["m_w", "I_wx", "I_wyz", "alpha", "l", "r_r", "g"],
            "notes": self.notes,
        }


def _finite(x):
    return float(x) if math.isfinite(x) else None


def regressor_signals(data: IdentificationData, window_s: float = 0.01):
    """Smoothed signals of ``data`` (module docstring), the smoothing
    window's half width trimmed from both ends: a dict of ``theta``,
    ``dtheta``, ``dphi``, ``de`` (N x n_w encoder rates), ``tau`` (as
    logged: the torque held from each sample), ``dt`` and ``window``
    (samples)."""
    from scipy.signal import savgol_filter
    t = np.asarray(data.t, dtype=float)
    dt = float(np.mean(np.diff(t)))
    w = max(5, int(round(window_s / dt)) | 1)
    if len(t) < w + MIN_SAMPLES:
        raise CalibrationError(f"{data.source}: t: {len(t)} samples, at least "
                               f"{w + MIN_SAMPLES} needed for a {window_s:g} s smoothing window")

    def sg(x, d=0):
        return savgol_filter(np.asarray(x, dtype=float), w, 3, deriv=d, delta=dt, axis=0,
                             mode="interp")
    half = w // 2
    keep = slice(half, len(t) - half)
    out = {"theta": sg(data.theta_p), "dtheta": sg(data.dtheta_p), "dphi": sg(data.dphi),
           "de": sg(data.encoders, 1), "tau": np.asarray(data.tau, dtype=float)}
    out = {k: v[keep] for k, v in out.items()}
    out["window"] = w
    out["dt"] = dt
    out["tau_integral"] = _held_integral(t[keep], data)
    return out


def sensor_data(measurements, n_w: int, estimate_t, estimate, command_t, commands,
                source: str = "log") -> IdentificationData:
    """The `IdentificationData` of a run on the EKF from its sensors: the
    filter's inputs ``measurements`` (M x (n_w + 10), one row per update, the
    layout of `cmd_drake.estimation.ekf.EkfCore`'s measurement vector: the
    encoders first, the sample time in column ``n_w + 6``), its estimates
    ``estimate`` (K x >= 8 at ``estimate_t``, s) and the torque
    commands ``commands`` (C x n_w, each held from ``command_t`` on).

    The encoders are taken at their sample times; the lean and the
    bias-corrected pitch and yaw rates are the filter's, interpolated to
    those times, the rates shifted back by the whole samples (0-5) they lag
    the raw gyro (the filter's rates come from an update a few samples
    after the gyro sample they were read from; the lag is found by
    matching them to the raw pitch rate of the measurements, column
    ``n_w``).  Raises `CalibrationError` (one line, naming ``source``) when
    the estimate is logged slower than the sensors or the three do not
    overlap."""
    meas = np.asarray(measurements, dtype=float)
    n = int(n_w)
    te, est = np.asarray(estimate_t, dtype=float), np.asarray(estimate, dtype=float)
    tc, cmd = np.asarray(command_t, dtype=float), np.asarray(commands, dtype=float)
    if cmd.ndim != 2 or cmd.shape[1] != n:
        raise CalibrationError(f"{source}: /cmd_torque: {cmd.shape[-1]} numbers a message, "
                               f"the robot has {n} wheels")
    if meas.ndim != 2 or meas.shape[1] < n + 7 or len(te) < 2 or len(tc) < 1:
        raise CalibrationError(f"{source}: too few sensor samples, estimates or torque "
                               f"commands to identify from")
    enc = meas[:, :n]
    ts = meas[:, n + 6]       # the encoders of each update were sampled at its sample time
    inside = (ts >= te[0]) & (ts <= te[-1]) & (ts >= tc[0])
    if np.count_nonzero(inside) < 2:
        raise CalibrationError(f"{source}: /ekf/estimate, /cmd_torque: do not overlap the "
                               f"encoder samples")
    ts, enc = ts[inside], enc[inside]
    if len(te) > 1 and float(np.median(np.diff(te))) > 1.5 * float(np.median(np.diff(ts))):
        raise CalibrationError(
            f"{source}: /ekf/estimate: logged at {1 / float(np.median(np.diff(te))):.4g} Hz, the "
            f"sensors at {1 / float(np.median(np.diff(ts))):.4g} Hz: the fit needs the "
            f"filter's rates at the sensor rate (the scenario's log_rate_hz equal to "
            f"the filter's rate_hz, as in diagrams/identify_excitation.yaml)")
    last = np.append(np.diff(ts) > 0, True)      # an update that repeats a sample: keep one
    ts, enc = ts[last], enc[last]
    held = np.searchsorted(tc, ts + 1e-9, side="right") - 1     # the command in effect
    tau = cmd[held]
    first = max(int(held[0]), 0)

    def at(col):
        return np.interp(ts, te, est[:, col])
    lean = at(3)
    raw = meas[inside][last][:, n]
    dth, dphi = at(7), at(6)
    lag = max(range(6), key=lambda k: _correlation(dth[k:], raw[:len(raw) - k]))
    if lag:
        dth, dphi = dth[lag:], dphi[lag:]
        ts, lean, enc, tau = ts[:-lag], lean[:-lag], enc[:-lag], tau[:-lag]
    steps = (np.concatenate([[ts[0]], tc[first + 1:]]), np.vstack([cmd[first], cmd[first + 1:]]))
    return IdentificationData(t=ts, theta_p=lean, dtheta_p=dth, dphi=dphi, encoders=enc,
                              tau=tau, source=source, tau_steps=steps)


def _correlation(a, b) -> float:
    a, b = a - np.mean(a), b - np.mean(b)
    d = float(np.sqrt(np.sum(a * a) * np.sum(b * b)))
    return float(np.sum(a * b)) / d if d > 0 else 0.0


def _held_integral(ts, data):
    """The integral of the held torque from ``ts[0]`` to each of ``ts``
    (N x n_w): of ``data.tau_steps`` where given, else of ``data.tau``
    held from each sample."""
    if data.tau_steps is not None:
        tc, values = (np.asarray(a, dtype=float) for a in data.tau_steps)
    else:
        tc, values = np.asarray(data.t, dtype=float), np.asarray(data.tau, dtype=float)
    steps = np.diff(tc)[:, None] * values[:-1]
    at_knots = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(steps, axis=0)])
    j = np.clip(np.searchsorted(tc, ts, side="right") - 1, 0, len(tc) - 1)
    cum = at_knots[j] + values[j] * (ts - tc[j])[:, None]
    return cum - cum[0]


def _params_of(nominal: CmdParameters, z) -> CmdParameters:
    return nominal.replace(**{k: float(getattr(nominal, k) * math.exp(zi))
                              for k, zi in zip(PARAMETERS, z)})


class _Problem:
    """The residuals of a trial parameter vector ``z`` (log(value / nominal)):
    the dynamics integrated over consecutive windows of ``span`` samples
    (module docstring) and the kinematics at every sample."""

    def __init__(self, nominal: CmdParameters, sig, span: int):
        self.nominal = nominal
        self.sig = sig
        alpha = np.asarray(nominal.alpha, dtype=float)
        self.l = np.asarray(nominal.l, dtype=float)
        K = np.column_stack([1.0 / np.tan(alpha), np.ones(len(alpha))])
        self.K_pinv = np.linalg.pinv(K)
        self.K_perp = np.eye(len(alpha)) - K @ self.K_pinv
        th = sig["theta"]
        n = len(th)
        self.p = np.column_stack([np.zeros((n, 3)), th])
        self.edges = np.arange(0, n, span)
        if self.edges[-1] != n - 1:
            self.edges = self.edges[:-1] if len(self.edges) > 1 else self.edges
        self.weights = np.ones(5)

    def velocities(self, r_w):
        s = self.sig
        rhs = -r_w * (s["de"] + s["dtheta"][:, None]) - self.l[None, :] * s["dphi"][:, None]
        vxy = rhs @ self.K_pinv.T
        v = np.column_stack([vxy, s["dphi"], s["dtheta"]])
        # the wheels' disagreement in encoder rates (rad/s), where their noise is
        return v, (rhs @ self.K_perp.T) / r_w

    def raw(self, z):
        """The windows' integrated dynamics residuals (W x 4) and the
        kinematic residuals (N x n_w) of ``z``."""
        from cmd_drake.model.dynamics import CmdModel
        params = _params_of(self.nominal, z)
        model = CmdModel(params)
        v, kin = self.velocities(params.r_w)
        p, zero = self.p, np.zeros_like(v)
        res = model.generalized_force_residuals
        g0 = res(p, zero, zero)                   # G
        Mv = res(p, zero, v) - g0                 # M(theta) v
        eps = 1e-6
        dp = np.zeros_like(p)
        dp[:, 3] = eps
        dMv = (res(p + dp, zero, v) - res(p - dp, zero, v)
               - res(p + dp, zero, zero) + res(p - dp, zero, zero)) / (2 * eps)
        # d/dt(M v) - dM/dt v + C v + G - F v - B tau = 0, integrated
        smooth = -dMv * v[:, 3:4] + res(p, v, zero)
        dt = self.sig["dt"]
        cum = np.concatenate([np.zeros((1, 4)),
                              np.cumsum(0.5 * (smooth[1:] + smooth[:-1]) * dt, axis=0)])
        cum_tau = self.sig["tau_integral"] @ model.B.T
        e = self.edges
        h = (Mv[e[1:]] - Mv[e[:-1]] + cum[e[1:]] - cum[e[:-1]]
             - (cum_tau[e[1:]] - cum_tau[e[:-1]]))
        return h, kin

    @property
    def kinematic_moments(self):
        """``(sum a.a, sum a.b, sum b.b, count)`` of the kinematic residuals
        ``-(a + b / r_w)`` (`velocities`), computed once."""
        if getattr(self, "_moments", None) is None:
            s = self.sig
            a = (s["de"] + s["dtheta"][:, None]) @ self.K_perp.T
            b = (self.l[None, :] * s["dphi"][:, None]) @ self.K_perp.T
            self._moments = (float(np.sum(a * a)), float(np.sum(a * b)), float(np.sum(b * b)),
                             a.size)
        return self._moments

    def kinematic_log_radius(self) -> float:
        """``log(r_w / nominal)`` that minimises the kinematic residuals alone
        (closed form: they are affine in ``1 / r_w``), within ``+-BOUND``; 0
        when the run does not turn (the wheels then agree at any ``r_w``)."""
        aa, ab, bb, _ = self.kinematic_moments
        if not bb > 1e-12 * max(aa, 1e-300):
            return 0.0
        u = -ab / bb          # 1 / r_w: kin = -(a + b / r_w)
        if not u > 0:
            return 0.0
        return float(np.clip(math.log(1.0 / (u * self.nominal.r_w)), -BOUND, BOUND))

    def residuals(self, z, prior=True, raw=None):
        h, kin = (raw or self.raw)(z)
        w = self.weights
        parts = [(h / w[:4]).ravel(order="F"), kin.ravel(order="F") / w[4]]
        if prior:
            parts.append(np.asarray(z) / PRIOR_STD)
        return np.concatenate(parts)


class _Linear:
    """The windows' dynamics residuals of `_Problem.raw` as an exact affine
    function of the linear parameters (module docstring) at a fixed wheel
    radius, and linearly interpolated in ``log r_w`` between two radii
    ``delta`` apart; the kinematic residuals exactly (they depend on ``r_w``
    only).  A trial ``z`` then costs a matrix product instead of the model's
    evaluation at every sample."""

    #: Relative changes of the physical parameters at which the affine map is sampled.
    STEP = 0.1

    def __init__(self, prob: "_Problem", z_r: float, delta: float = 1e-3):
        self.prob, self.z_r, self.delta = prob, float(z_r), float(delta)
        self.maps = [self._affine(self.z_r), self._affine(self.z_r + self.delta)]

    @staticmethod
    def theta(params) -> np.ndarray:
        m, h = params.m_p, params.h_p
        return np.array([m, m * h, m * h * h, params.I_pbx, params.I_pby, params.I_pbz,
                         params.k_vw, params.k_vr, params.k_rw, 1.0])

    def _affine(self, z_r):
        n = len(PARAMETERS)
        ir = PARAMETERS.index("r_w")
        points = [np.zeros(n)]
        for i, k in enumerate(PARAMETERS):
            if k == "r_w":
                continue
            for sign in ((1.0, -1.0) if k == "h_p" else (1.0,)):
                z = np.zeros(n)
                z[i] = sign * math.log1p(self.STEP)
                points.append(z)
        rows, values = [], []
        for z in points:
            z = z.copy()
            z[ir] = z_r
            params = _params_of(self.prob.nominal, z)
            rows.append(self.theta(params))
            h = self.prob.raw(z)[0]
            values.append(h.ravel())
        # theta -> residuals; least squares: a parameter whose nominal value is 0
        # (a friction coefficient, h_p) stays 0 in log space, its column with it
        X = np.linalg.lstsq(np.array(rows), np.array(values), rcond=None)[0]
        return X, h.shape

    def dynamics(self, z) -> np.ndarray:
        """The windows' dynamics residuals of ``z`` (W x 4) from the affine maps."""
        ir = PARAMETERS.index("r_w")
        theta = self.theta(_params_of(self.prob.nominal, z))
        (X0, shape), (X1, _) = self.maps
        w = (z[ir] - self.z_r) / self.delta
        return (theta @ X0 + w * (theta @ (X1 - X0))).reshape(shape)

    def rms(self, z) -> np.ndarray:
        """The RMS of the four dynamics rows and of the kinematic residuals at ``z``."""
        h = self.dynamics(z)
        u = 1.0 / (self.prob.nominal.r_w * math.exp(z[PARAMETERS.index("r_w")]))
        aa, ab, bb, n = self.prob.kinematic_moments
        kin_ms = max(aa + 2 * u * ab + u * u * bb, 0.0) / max(n, 1)
        return np.append(np.sqrt(np.mean(h ** 2, axis=0)), math.sqrt(kin_ms))

    def residuals(self, z, prior=True):
        """`_Problem.residuals` with the kinematic block condensed into one row
        of the same sum of squares up to a constant (it is affine in
        ``1 / r_w``: the same minimiser and the same Gauss-Newton matrix)."""
        ir = PARAMETERS.index("r_w")
        w = self.prob.weights
        u = 1.0 / (self.prob.nominal.r_w * math.exp(z[ir]))
        aa, ab, bb, n = self.prob.kinematic_moments
        kin = math.sqrt(bb) * (u + ab / bb) if bb > 0 else 0.0
        parts = [(self.dynamics(z) / w[:4]).ravel(order="F"), [kin / w[4]]]
        if prior:
            parts.append(np.asarray(z) / PRIOR_STD)
        return np.concatenate(parts)


def identify(data: IdentificationData, nominal: CmdParameters | None = None,
             window_s: float = 0.01, span_s: float = 0.05) -> Identification:
    """Fit `PARAMETERS` to ``data`` from the ``nominal`` model (module docstring).

    Parameters
    ----------
    data : IdentificationData
    nominal : CmdParameters, optional
        The model the fit starts from and whose other fields it keeps
        (default: the prototype).
    window_s : float
        The Savitzky-Golay window (s).
    span_s : float
        The windows the dynamics are integrated over (s).
    """
    from scipy.optimize import least_squares
    nominal = nominal if nominal is not None else CmdParameters.prototype()
    data.check(nominal.n_w)
    sig = regressor_signals(data, window_s)
    span = max(2, int(round(span_s / sig['dt'])))
    prob = _Problem(nominal, sig, span)
    ir = PARAMETERS.index("r_w")
    z = np.zeros(len(PARAMETERS))
    z[ir] = prob.kinematic_log_radius()
    lin = _Linear(prob, z[ir])
    for _ in range(3):   # reweight each row by its residual RMS at the current fit
        rms = lin.rms(z)
        prob.weights = np.maximum(rms, 1e-9 * max(float(np.max(rms)), 1e-12))
        z = least_squares(lin.residuals, z, method="trf", bounds=(-BOUND, BOUND),
                          x_scale=1.0, diff_step=1e-6).x
        if abs(z[ir] - lin.z_r) > 10 * lin.delta:     # outside the interpolation: resample
            lin = _Linear(prob, z[ir])
    # Data-only Fisher information at the solution (forward differences in z),
    # the rows weighted by their residual RMS there; the kinematic rows, one per
    # sample and correlated over the smoothing window, count 1 / window each.
    prob.weights = np.maximum(lin.rms(z), 1e-300)
    r0 = lin.residuals(z, prior=False)
    row_scale = np.ones(len(r0))
    row_scale[-1] = 1.0 / math.sqrt(sig["window"])
    J = np.empty((len(r0), len(z)))
    for j in range(len(z)):
        dz = np.zeros_like(z)
        dz[j] = 1e-6
        J[:, j] = (lin.residuals(z + dz, prior=False) - r0) / 1e-6 * row_scale
    s2 = 1.0
    sv = np.linalg.svd(J, compute_uv=True, full_matrices=False)
    U, S, Vt = sv
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(S > S[0] * 1e-10, 1.0 / S ** 2, np.inf) if S[0] > 0 else np.full_like(S, np.inf)
        cov_z = (Vt.T * np.where(np.isfinite(inv), inv, 0.0)) @ Vt * s2
        var_inf = np.any((~np.isfinite(inv))[None, :] & (np.abs(Vt.T) > 1e-6), axis=1)
    rel_std = np.sqrt(np.maximum(np.diag(cov_z), 0.0))
    rel_std[var_inf] = np.inf
    excited = rel_std < UNEXCITED_REL_STD
    z_final = np.where(excited, z, 0.0)
    fitted = _params_of(nominal, z_final)
    est = {k: float(getattr(fitted, k)) for k in PARAMETERS}
    std = {k: float(est[k] * rel_std[i]) if math.isfinite(rel_std[i]) else math.inf
           for i, k in enumerate(PARAMETERS)}
    base = _base_parameters(fitted, est, std)
    h, kin = prob.raw(z_final)
    rows = ("vx", "vy", "dphi", "dtheta_p")
    rms = {f"dynamics_{r}": float(np.sqrt(np.mean(h[:, i] ** 2))) for i, r in enumerate(rows)}
    rms["kinematics"] = float(np.sqrt(np.mean(kin ** 2))) if kin.size else 0.0
    notes = []
    if not np.all(excited):
        notes.append("not excited (kept at the nominal value): "
                     + ", ".join(k for k, e in zip(PARAMETERS, excited) if not e))
    return Identification(
        params=fitted, estimates=est, std=std, excited=dict(zip(PARAMETERS, map(bool, excited))),
        nominal={k: float(getattr(nominal, k)) for k in PARAMETERS}, base=base,
        singular_values=[float(x) for x in S],
        weakest_direction={k: float(x) for k, x in zip(PARAMETERS, Vt[-1])},
        rms_residual=rms, samples=len(sig["theta"]), notes=notes)


def _base_parameters(p: CmdParameters, est, std):
    """The base parameters (module docstring) with first-order 1-sigma from
    the physical ones' (their correlations ignored: an upper bound where
    they are positively correlated, as ``m_p`` and ``h_p`` are not)."""
    def comb(value, grads):
        s2 = sum((g * std[k]) ** 2 for k, g in grads.items())
        return float(value), (math.sqrt(s2) if math.isfinite(s2) else math.inf)
    m, h = p.m_p, p.h_p
    return {
        "m_p*h_p": comb(m * h, {"m_p": h, "h_p": m}),
        "I_pbx+m_p*h_p^2": comb(p.I_pbx + m * h * h, {"I_pbx": 1.0, "m_p": h * h, "h_p": 2 * m * h}),
        "I_pby-I_pbz+m_p*h_p^2": comb(p.I_pby - p.I_pbz + m * h * h,
                                      {"I_pby": 1.0, "I_pbz": 1.0, "m_p": h * h, "h_p": 2 * m * h}),
    }
