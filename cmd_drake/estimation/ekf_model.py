"""Process and measurement model of the thesis' EKF (4.6), as pure functions.

State, input and measurement (``n_w`` wheels; the prototype has 4):

====================  ======================================================
``x`` (5)             ``(theta_p, vx, vy, b_p, b_q)``: pitch, body-frame
                      velocity, gyro biases about p_x and p_y
``u`` (3)             gyro rates ``(p, q, r)`` in the pendulum frame (rad/s)
``theta_prev`` (n_w)  the encoder angles measured at the previous step
``z`` (n_w + 3)       encoder angles now, ``a_y / |a|``, ``a_z / |a|`` of
                      the accelerometer, and 0 (zero rate about b_y)
====================  ======================================================

Gyro kinematics (4.6.6-4.6.7).  The pendulum frame p is the yaw frame b
rotated by ``theta_p`` about b_x = p_x, so a body rate ``(dtheta_p, 0, dphi)``
in b reads ``Omega = (dtheta_p, sin(theta_p) dphi, cos(theta_p) dphi)`` in p.
Inverting with the biases removed:

    dtheta_p   = p - b_p
    dphi       = sin(theta_p) (q - b_q) + cos(theta_p) (r - b_r)
    omega_by   = cos(theta_p) (q - b_q) - sin(theta_p) (r - b_r)   (= 0)   (4.6.7)

``b_r`` is unobservable (4.6: no measurement of phi) and is a constant
measured at rest; the author's filter (and the oracle) use ``b_r = 0``.

Process model (random walk for the velocities and biases, the gyro
integrated for the pitch; the author's Q = diag(1e-11, 5, 5, 1e-15, 1e-15)):

    f(x, u) = (theta_p + dt (p - b_p), vx, vy, b_p, b_q)
    F = df/dx = I_5 with F[0, 3] = -dt

Measurement model, evaluated at the state it is given (in the filter: the
predicted state) with the same ``u`` and ``dt``.  The encoders (4.5.1) read
``theta_ei = theta_i - theta_p``; the inverse kinematics (3.1.8)
``dtheta = W (vx, vy, dphi)``, ``W_i = -(cot alpha_i, 1, l_i) / r_w``, integrated
over the step from the previous *measured* angles gives the prediction:

    h_i(x) = theta_prev_i + dt (W_i (vx, vy, dphi) - dtheta_p),  i = 1..n_w
    h_{n_w+1}(x) = sin(theta_p),  h_{n_w+2}(x) = cos(theta_p)       (gravity, 4.5.3)
    h_{n_w+3}(x) = omega_by                                       (pseudo-measurement)

The accelerometer rows: at rest the specific force is ``+g`` along the
inertial vertical, i.e. ``g (0, sin theta_p, cos theta_p)`` in the pendulum
frame (positive theta_p leans the CoM toward -y; see `CmdModel`), so the
normalised ``(a_y, a_z)`` measures ``(sin theta_p, cos theta_p)``.

Jacobian ``H = dh/dx`` (closed form here; the oracle's is a finite
difference, agreement 1e-6):

    dh_i/dtheta_p = dt W_i[2] (cos(theta_p) (q - b_q) - sin(theta_p) (r - b_r))
    dh_i/dvx = dt W_i[0],  dh_i/dvy = dt W_i[1],  dh_i/db_p = dt,
    dh_i/db_q = -dt W_i[2] sin(theta_p)
    d sin / dtheta_p = cos(theta_p),  d cos / dtheta_p = -sin(theta_p)
    domega_by/dtheta_p = -sin(theta_p) (q - b_q) - cos(theta_p) (r - b_r),
    domega_by/db_q = -cos(theta_p)

These reproduce ``oracle_ekf.json`` (the author's generated functions for
n_w = 4, 51 samples with random ``dt``); every row generalises to any
``n_w >= 3`` through ``W``.  Measurement noise: `measurement_noise` builds
the diagonal R with the accelerometer rows scaled by
``1 + exp(K | |a| - g |)`` (4.6).
"""

import math

import numpy as np

from cmd_drake.errors import DomainError

N_X = 5
STATE_NAMES = ("theta_p", "vx", "vy", "b_p", "b_q")


def _vector(value, n, name):
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise DomainError(f"{name}: must hold {n} numbers, got shape {arr.shape}")
    return arr


def _dt(dt):
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise DomainError(f"dt: must be a finite positive time step, got {dt!r}")
    return dt


def body_rates(x, u, b_r: float = 0.0):
    """``(dtheta_p, dphi, omega_by)`` from the gyro rates and the state (4.6.7).

    Parameters
    ----------
    x : array_like (5,)
        ``(theta_p, vx, vy, b_p, b_q)``.
    u : array_like (3,)
        Gyro rates ``(p, q, r)`` (rad/s).
    b_r : float
        The (unobservable, fixed) bias about p_z.

    Returns
    -------
    tuple of float
        Pitch rate, yaw rate and the rate about b_y (zero for a CMD).
    """
    theta_p, _, _, b_p, b_q = x
    p, q, r = u
    s, c = math.sin(theta_p), math.cos(theta_p)
    qq, rr = q - b_q, r - b_r
    return p - b_p, s * qq + c * rr, c * qq - s * rr


def f(x, u, dt):
    """State transition ``x_k = f(x_{k-1}, u_k)``: the gyro's bias-corrected
    pitch rate integrated, velocities and biases as random walks."""
    x = _vector(x, N_X, "x")
    u = _vector(u, 3, "u")
    dt = _dt(dt)
    out = x.copy()
    out[0] = x[0] + dt * (u[0] - x[3])
    return out


def F(x, u, dt):
    """Jacobian of `f` with respect to the state: ``I_5`` with ``F[0, 3] = -dt``."""
    _vector(x, N_X, "x")
    _vector(u, 3, "u")
    J = np.eye(N_X)
    J[0, 3] = -_dt(dt)
    return J


class EkfMeasurementModel:
    """The EKF's measurement model for one wheel layout (module docstring).

    Parameters
    ----------
    params : CmdParameters
        Supplies ``alpha``, ``l`` and ``r_w`` (the matrix W of (3.1.8)).
    b_r : float
        Fixed gyro bias about p_z (rad/s), 0 as in the author's filter.
    """

    def __init__(self, params, b_r: float = 0.0):
        from cmd_drake.model.kinematics import CmdKinematics
        self.params = params
        self.n_w = params.n_w
        self.n_z = self.n_w + 3
        self.W = CmdKinematics(params).wheel_matrix  # (n_w, 3)
        if not math.isfinite(b_r):
            raise DomainError(f"b_r: must be finite, got {b_r!r}")
        self.b_r = float(b_r)

    def _check(self, x, u, theta_prev, dt):
        return (_vector(x, N_X, "x"), _vector(u, 3, "u"),
                _vector(theta_prev, self.n_w, "theta_prev"), _dt(dt))

    def h(self, x, u, theta_prev, dt):
        """Predicted measurement (n_w + 3): encoder angles, sin and cos of the
        pitch, and the rate about b_y."""
        x, u, theta_prev, dt = self._check(x, u, theta_prev, dt)
        dtheta_p, dphi, omega_by = body_rates(x, u, self.b_r)
        z = np.empty(self.n_z)
        z[:self.n_w] = theta_prev + dt * (self.W @ np.array([x[1], x[2], dphi]) - dtheta_p)
        z[self.n_w] = math.sin(x[0])
        z[self.n_w + 1] = math.cos(x[0])
        z[self.n_w + 2] = omega_by
        return z

    def H(self, x, u, theta_prev, dt):
        """Jacobian ``dh/dx`` ((n_w + 3) x 5), in closed form."""
        x, u, theta_prev, dt = self._check(x, u, theta_prev, dt)
        theta_p, _, _, _, b_q = x
        s, c = math.sin(theta_p), math.cos(theta_p)
        qq, rr = u[1] - b_q, u[2] - self.b_r
        n = self.n_w
        J = np.zeros((self.n_z, N_X))
        w_phi = self.W[:, 2]
        J[:n, 0] = dt * w_phi * (c * qq - s * rr)   # d dphi / dtheta_p = omega_by
        J[:n, 1] = dt * self.W[:, 0]
        J[:n, 2] = dt * self.W[:, 1]
        J[:n, 3] = dt                                # -dtheta_p = -(p - b_p)
        J[:n, 4] = -dt * w_phi * s                   # d dphi / db_q = -sin(theta_p)
        J[n, 0] = c
        J[n + 1, 0] = -s
        J[n + 2, 0] = -s * qq - c * rr
        J[n + 2, 4] = -c
        return J


def h(x, u, theta_prev, dt, params, b_r: float = 0.0):
    """`EkfMeasurementModel.h` for the layout of ``params`` (convenience; the
    class caches W)."""
    return EkfMeasurementModel(params, b_r).h(x, u, theta_prev, dt)


def H(x, u, theta_prev, dt, params, b_r: float = 0.0):
    """`EkfMeasurementModel.H` for the layout of ``params``."""
    return EkfMeasurementModel(params, b_r).H(x, u, theta_prev, dt)


def accelerometer_measurement(a):
    """The gravity-direction rows of ``z`` from an accelerometer reading.

    ``(a_y, a_z) / ||(a_y, a_z)||``: normalising by the y-z norm rather than
    ``||a||`` keeps a body-x acceleration (which lies along p_x) out of the
    measurement.  The author's normalisation is not recoverable from the text;
    this is a documented choice.

    Raises
    ------
    DomainError
        A non-finite reading or one with no y-z component.
    """
    a = _vector(a, 3, "a")
    if not np.all(np.isfinite(a)):
        raise DomainError(f"a: accelerometer reading must be finite, got {a.tolist()}")
    n = math.hypot(a[1], a[2])
    if n == 0.0:
        raise DomainError("a: the reading has no y-z component; no pitch information")
    return np.array([a[1] / n, a[2] / n])


def accelerometer_noise_scale(a_norm: float, g: float, K: float) -> float:
    """Scale ``1 + exp(K | ||a|| - g |)`` of the accelerometer rows of R (4.6):
    the accelerometer is trusted less when it senses more than gravity.
    ``a_norm`` and ``g`` in the same unit."""
    return 1.0 + math.exp(K * abs(a_norm - g))


def measurement_noise(n_w: int, r_encoder: float = 100.0, r_accelerometer: float = 10.0,
                      r_pseudo: float = 10.0, a_norm: float = None, g: float = 9.81,
                      K: float = 1.0) -> np.ndarray:
    """Diagonal measurement covariance R ((n_w + 3) x (n_w + 3)).

    Defaults are the author's values: 100 per encoder, 10 for each
    accelerometer row (times `accelerometer_noise_scale` when ``a_norm`` is
    given) and 10 for the zero-rate pseudo-measurement.  ``K`` is the
    thesis' "K >> 1" gain; its value was not published (1 is a placeholder
    the estimator should tune).
    """
    scale = 1.0 if a_norm is None else accelerometer_noise_scale(a_norm, g, K)
    return np.diag([r_encoder] * n_w + [r_accelerometer * scale] * 2 + [r_pseudo])


# The author's process noise.
PROCESS_NOISE = np.diag([1e-11, 5.0, 5.0, 1e-15, 1e-15])
