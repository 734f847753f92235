"""Accelerometer bias, scale and misalignment by an ellipsoid fit (thesis 4.5.3, Fig 4.19).

Sensor model (4.5.3): a measured specific force ``a_m`` maps to the true one as

    a = M S^-1 (a_m - b)                                              (4.5.3)

with ``b`` the bias, ``S = diag(S_x, S_y, S_z)`` the scale factors and ``M``
the cross-axis misalignment matrix with a unit diagonal.  Conversely the
sensor reports ``a_m = S M^-1 a + b`` (`AccelerometerCalibration.distort`).

Procedure.  While the robot is rotated slowly through many orientations the
true specific force is gravity alone, ``||a|| = 1 g``, so the readings lie on
the ellipsoid ``||T (a_m - b)|| = 1`` with ``T = M S^-1``.  The fit has two
stages:

1. an algebraic least-squares fit of the quadric
   ``a_m^T Q a_m + 2 q^T a_m = 1`` (linear in the 9 coefficients) gives the
   centre ``b = -Q^-1 q`` and the shape ``Q / (1 + b^T Q b) = T^T T``;
2. a Gauss-Newton refinement (`gauss_newton`, with step halving) of the
   geometric residuals ``||T (a_m - b)|| - 1`` over ``b`` and ``T``, to
   convergence (a step that no longer lowers the cost).

A norm fit fixes only ``T^T T`` (6 numbers) and ``b`` (3): a rotation of the
sensor frame is unobservable.  The rotation is fixed by taking ``T`` upper
triangular with a positive diagonal (the Cholesky factor): the sensor's x axis
keeps its direction and its y axis stays in the true x-y plane, so
``M_yx = M_zx = M_zy = 0``.  Then ``S_j = 1 / T_jj`` and ``M_ij = T_ij / T_jj``.
The residual ambiguity (a small rotation between sensor and body frames) is
absorbed by the estimator's alignment, not by this calibration.

Result on the prototype's log (``accelerometer_calibration_data.csv``,
97,981 readings in g): the raw norm's mean and standard deviation
1.0138 g / 0.0530 g become 0.9994 g / 0.0239 g after calibration; the bias is
(0.028, -0.083, 0.011) g, the scales (1.002, 1.003, 1.018) and the
misalignments below 0.5 %.  What remains of the spread is vibration and
handling acceleration (the thesis' Fig 4.19 is smoothed; its calibrated norm
is flat at 1 g).
"""

import math
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.calibration import CalibrationError, read_csv_columns
from cmd_drake.params import TypedYaml

_MIN_ROWS = 100


@dataclass
class AccelerometerCalibration(TypedYaml):
    """Result of `calibrate_accelerometer`; all accelerations in g.

    Attributes
    ----------
    bias : list of 3 float
        ``b`` of (4.5.3), g.
    scale : list of 3 float
        ``(S_x, S_y, S_z)`` of (4.5.3) (measured / true, dimensionless).
    misalignment : ndarray (3, 3)
        ``M`` of (4.5.3), unit diagonal, upper triangular by the convention
        in the module docstring.
    raw_norm_mean, raw_norm_std : float
        Mean and standard deviation of ``||a_m||`` over the log (g).
    calibrated_norm_mean, calibrated_norm_std : float
        The same for the calibrated readings ``||a||`` (g).
    samples : int
        Number of readings used.
    units : str
        Unit of the readings and of ``bias`` (``"g"``).
    """

    #: `TypedYaml` raises this for a bad file.
    _yaml_error = CalibrationError

    bias: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    scale: List[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    misalignment: np.ndarray = field(default_factory=lambda: np.eye(3))
    raw_norm_mean: float = 1.0
    raw_norm_std: float = 0.0
    calibrated_norm_mean: float = 1.0
    calibrated_norm_std: float = 0.0
    samples: int = 0
    units: str = "g"

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Check every field; raise `CalibrationError` naming the first bad one."""
        for name in ("bias", "scale"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise CalibrationError(f"{name}: must be 3 finite numbers, got {getattr(self, name)!r}")
            setattr(self, name, [float(v) for v in arr])
        if min(self.scale) <= 0:
            raise CalibrationError(f"scale: every factor must be positive, got {self.scale}")
        M = np.asarray(self.misalignment, dtype=float)
        if M.shape != (3, 3) or not np.all(np.isfinite(M)):
            raise CalibrationError(f"misalignment: must be a finite 3 x 3 matrix, got shape {M.shape}")
        if not np.allclose(np.diag(M), 1.0):
            raise CalibrationError(f"misalignment: the diagonal must be 1, got {np.diag(M).tolist()}")
        if abs(np.linalg.det(M)) < 1e-6:
            raise CalibrationError("misalignment: the matrix is singular")
        self.misalignment = M
        for name in ("raw_norm_mean", "raw_norm_std", "calibrated_norm_mean", "calibrated_norm_std"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise CalibrationError(f"{name}: must be a finite number >= 0, got {value!r}")
        if self.units != "g":
            raise CalibrationError(f"units: only 'g' is supported, got {self.units!r}")

    # -- the sensor model (4.5.3) ---------------------------------------------
    @property
    def matrix(self) -> np.ndarray:
        """``T = M S^-1`` of (4.5.3) (3 x 3)."""
        return self.misalignment / np.asarray(self.scale)[None, :]

    def apply(self, a_m) -> np.ndarray:
        """Calibrated readings ``a = M S^-1 (a_m - b)`` (4.5.3); ``a_m`` is (3,) or (N, 3)."""
        a_m = np.asarray(a_m, dtype=float)
        return (a_m - np.asarray(self.bias)) @ self.matrix.T

    def distort(self, a) -> np.ndarray:
        """What the sensor reports for the true specific force ``a``:
        ``a_m = S M^-1 a + b`` (the inverse of `apply`)."""
        a = np.asarray(a, dtype=float)
        return np.linalg.solve(self.matrix, a.T).T + np.asarray(self.bias)

    def report(self) -> str:
        """A short human-readable summary (what the CLI prints)."""
        M = self.misalignment
        off = [M[0, 1], M[0, 2], M[1, 2]]
        return (f"accelerometer calibration from {self.samples} readings\n"
                f"  bias  [g]     {np.array2string(np.asarray(self.bias), precision=4)}\n"
                f"  scale         {np.array2string(np.asarray(self.scale), precision=4)}\n"
                f"  misalignment  M_xy {off[0]:+.4f}  M_xz {off[1]:+.4f}  M_yz {off[2]:+.4f}\n"
                f"  |a| raw       mean {self.raw_norm_mean:.4f} g  std {self.raw_norm_std:.4f} g\n"
                f"  |a| calibrated mean {self.calibrated_norm_mean:.4f} g  "
                f"std {self.calibrated_norm_std:.4f} g")


def _algebraic_ellipsoid(a: np.ndarray):
    """Stage 1: centre and upper-triangular ``T`` from the linear quadric fit."""
    x, y, z = a.T
    D = np.column_stack([x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z])
    coef, *_ = np.linalg.lstsq(D, np.ones(len(a)), rcond=None)
    Q = np.array([[coef[0], coef[3], coef[4]],
                  [coef[3], coef[1], coef[5]],
                  [coef[4], coef[5], coef[2]]])
    q = coef[6:]
    try:
        b = -np.linalg.solve(Q, q)
        k = 1.0 + b @ Q @ b
        T = np.linalg.cholesky(Q / k).T  # upper triangular, T^T T = Q / k
    except np.linalg.LinAlgError:
        raise CalibrationError(
            "readings: do not span enough orientations for an ellipsoid fit "
            "(the quadric is not an ellipsoid)") from None
    return b, T


_TRIU = np.triu_indices(3)


def gauss_newton(residuals, jacobian, p0, xtol: float = 1e-8, max_iterations: int = 100):
    """Minimise ``0.5 ||residuals(p)||^2`` from ``p0`` by Gauss-Newton steps
    (least-squares solves of ``J dp = -r``), each halved until it lowers the
    cost; stops after a step shorter than ``xtol (1 + |p|)``, when no halving
    lowers the cost, or after ``max_iterations``.  Returns the parameters.

    Written here rather than taken from ``scipy.optimize.least_squares``:
    importing ``scipy.optimize`` costs a run more than the fit itself, and the
    nine-parameter problem starts next to its minimum (the algebraic fit)."""
    p = np.asarray(p0, dtype=float).copy()
    r = residuals(p)
    cost = 0.5 * float(r @ r)
    for _ in range(max_iterations):
        step, *_ = np.linalg.lstsq(jacobian(p), -r, rcond=None)
        t = 1.0
        while t >= 2.0 ** -20:
            trial = p + t * step
            r_trial = residuals(trial)
            cost_trial = 0.5 * float(r_trial @ r_trial)
            if cost_trial < cost:
                break
            t *= 0.5
        else:
            return p   # no step lowers the cost: converged to rounding
        p, r, cost = trial, r_trial, cost_trial
        if t * np.linalg.norm(step) <= xtol * (1.0 + np.linalg.norm(p)):
            return p
    return p


def fit_accelerometer(samples) -> AccelerometerCalibration:
    """Ellipsoid fit of accelerometer readings (in g) taken at rest in many
    orientations (module docstring).

    Parameters
    ----------
    samples : array_like, shape (N, 3)
        Readings ``a_m`` in g.

    Returns
    -------
    AccelerometerCalibration

    Raises
    ------
    CalibrationError
        Too few readings, or readings that do not determine an ellipsoid.
    """
    a = np.asarray(samples, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < _MIN_ROWS:
        raise CalibrationError(
            f"samples: need an N x 3 array with N >= {_MIN_ROWS}, got shape {a.shape}")
    b0, T0 = _algebraic_ellipsoid(a)

    def unpack(p):
        T = np.zeros((3, 3))
        T[_TRIU] = p[3:]
        return p[:3], T

    def residuals(p):
        b, T = unpack(p)
        return np.linalg.norm((a - b) @ T.T, axis=1) - 1.0

    def jacobian(p):
        b, T = unpack(p)
        d = a - b                       # (N, 3)
        w = d @ T.T                     # calibrated readings
        n = np.linalg.norm(w, axis=1)
        u = w / n[:, None]              # d||w|| / dw
        J = np.empty((len(a), 9))
        J[:, :3] = -u @ T               # d/db
        rows, cols = _TRIU
        J[:, 3:] = u[:, rows] * d[:, cols]   # d/dT_ij = u_i d_j
        return J

    b, T = unpack(gauss_newton(residuals, jacobian, np.concatenate([b0, T0[_TRIU]])))
    if np.any(np.diag(T) < 0):          # fix the sign convention: positive diagonal
        signs = np.sign(np.diag(T))
        T = signs[:, None] * T
    if not np.all(np.isfinite(T)) or np.min(np.abs(np.diag(T))) < 1e-6:
        raise CalibrationError("readings: the ellipsoid fit did not converge")
    diag = np.diag(T)
    scale = 1.0 / diag
    M = T / diag[None, :]
    raw = np.linalg.norm(a, axis=1)
    cal = np.linalg.norm((a - b) @ T.T, axis=1)
    return AccelerometerCalibration(
        bias=b.tolist(), scale=scale.tolist(), misalignment=M,
        raw_norm_mean=float(raw.mean()), raw_norm_std=float(raw.std()),
        calibrated_norm_mean=float(cal.mean()), calibrated_norm_std=float(cal.std()),
        samples=int(len(a)))


def calibrate_accelerometer(csv_path) -> AccelerometerCalibration:
    """Calibrate the accelerometer from a CSV log with header ``x,y,z`` (g).

    Parameters
    ----------
    csv_path : str or Path
        E.g. ``../shared/data/calibration/accelerometer_calibration_data.csv``.

    Returns
    -------
    AccelerometerCalibration
        Bias, scale, misalignment (4.5.3) and the norm statistics before and
        after calibration (Fig 4.19).

    Raises
    ------
    CalibrationError
        A file in the wrong format (missing columns, non-numeric values,
        fewer than 100 rows) or readings that do not determine an ellipsoid.
    """
    data = read_csv_columns(csv_path, ("x", "y", "z"), _MIN_ROWS)
    try:
        return fit_accelerometer(data)
    except CalibrationError as e:
        raise CalibrationError(f"{csv_path}: {e}") from None
