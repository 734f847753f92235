"""Time-varying LQR tracking of a planned trajectory (thesis 7.2), pure math.

The controller system that applies the gains is
`cmd_drake.systems.tvlqr.TvlqrController`.

Error state (7.2.1)
-------------------
With ``R = R(phi)`` the robot's yaw rotation and the world-frame integrals
``I(t) = int_0^t (x_r - x, y_r - y, phi_r - phi) dt`` (7.2.5)::

    e1, e2  = R^T (I_x, I_y)           integral of the position error, body frame
    e3      = I_phi
    e4, e5  = R^T (x_r - x, y_r - y)   position error, body frame
    e6      = phi_r - phi
    e7      = theta_pr - theta_p
    e8..e11 = v_r - v                  (vx, vy, dphi, dtheta_p), body frame

(11 error states).  Differentiating (7.2.2), with ``dphi`` the robot's yaw
rate and the dynamics ``dv = f(p, v, tau)`` of (3.2.34)::

    de1 = dphi e2 + e4                de2 = -dphi e1 + e5          de3 = e6
    de4 = dphi e5 + [R(e6) v_r]_x - vx
    de5 = -dphi e4 + [R(e6) v_r]_y - vy
    de6 = dphi_r - dphi               de7 = dtheta_pr - dtheta_p
    de8..11 = dv_r - f(p, v, tau_ff + du)

This is (7.2.2) exactly: the thesis prints ``vxr - vx`` for the first-order
``R(e6) v_r - v`` (``R(phi)^T R(phi_r) = R(e6)``); the ``-vyr e6`` and
``vxr e6`` terms it implies matter in the linearisation while the robot
moves.  (The author's code mixes world- and body-frame errors here, oracle
README item 6; this module follows the text.)  `error_dynamics` evaluates
the right-hand side for any Drake scalar, and `linearize_error_dynamics`
differentiates it with AutoDiffXd at ``e = 0, du = 0`` along the reference:
``de ~= A(t) e + B(t) du`` (7.2.4).

Gains
-----
The control law is ``tau = sat(tau_ff(t) + K(t) e)`` (the thesis' ``u = K e +
u_r``).  The linearisation is evaluated on a ``design_rate_hz`` grid (100 Hz,
AutoDiffXd) and interpolated linearly.  Three designs
(`design_tvlqr`), all precomputed on the control grid before the simulation:

* ``finite_horizon`` (default): the TVLQR of the sampled-data loop.  At every
  control step ``(A, B)`` (at the middle of the step) are discretised for the
  zero-order hold (`zoh_discretize_batch`) and the finite-horizon discrete
  Riccati recursion (`riccati_recursion`) runs backwards from ``S_N``, the
  discrete algebraic Riccati solution at the final (resting) point, so the
  last gain is the steady LQR that keeps the robot balancing after the end.
  This is what Drake's ``FiniteHorizonLinearQuadraticRegulator`` computes for
  a discrete-time system (tests/test_tvlqr.py compares them to 1e-12 on a
  ``TrajectoryLinearSystem``); it is done here in numpy because Drake's
  version would need the error dynamics as an AutoDiff-convertible system
  and re-linearise it at every step.  The recursion keeps S positive
  semi-definite by construction.
* ``continuous``: the Riccati ODE ``-dS/dt = Q + A'S + SA - S B R^-1 B'S``
  integrated backwards with scipy's RK45 from the continuous algebraic
  solution (`solve_riccati_backward`).  Kept for comparison: on the author's
  gap1.trj with the author's weights the explicit integration loses positive
  definiteness in a weakly weighted direction near t = 2.6 s and diverges
  (S ~ 1e13), while the discrete recursion stays bounded (max |S| = 49).
  Where both work they agree (gap_navigation.yaml: rms error 2.15 vs 2.17 mm).
* ``frozen``: the thesis' "time-varying infinite-horizon LQR": the continuous
  algebraic Riccati equation of the frozen ``(A(t), B(t))`` at every design
  time, interpolated (the slowest design: one algebraic Riccati solution per
  design point).

Weights (over the 11 error states): the author's ``Q = blkdiag(I2, 0.01, I2,
0.01, 0_5)`` and ``R = 1000 I`` are the defaults (`AUTHOR_Q_DIAG`,
`AUTHOR_R`).  Since ``Q`` weighs ``(e1, e2)`` and ``(e4, e5)`` with identity
blocks and the body-frame rotation is orthogonal, ``e'Qe`` equals the same
cost on world-frame errors: to first order the finite-horizon design is
frame-independent, the frozen one is not.
"""

import math
import time
from dataclasses import dataclass

import numpy as np

from cmd_drake.control import kernels as _kernels
from cmd_drake.control.lqr import weight_matrices
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_rate

__all__ = ["AUTHOR_Q_DIAG", "AUTHOR_R", "DEFAULT_RATE_HZ", "DEFAULT_DESIGN_RATE_HZ",
           "DEFAULT_TORQUE_LIMIT", "ERROR_NAMES", "METHODS", "tracking_error",
           "error_dynamics", "linearize_error_dynamics", "zoh_discretize_batch",
           "riccati_recursion", "solve_riccati_backward", "TvlqrDesign", "design_tvlqr"]

#: The author's TVLQR state weight: blkdiag(I2, 0.01, I2, 0.01, 0_5) over (7.2.1).
AUTHOR_Q_DIAG = (1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0)
#: The author's TVLQR input weight: R = 1000 I.
AUTHOR_R = 1000.0
DEFAULT_RATE_HZ = 500.0
#: Default design (linearisation) grid (Hz).
DEFAULT_DESIGN_RATE_HZ = 100.0
#: Default saturation: the prototype's motor-controller limit (5 A x 0.0369 N m/A).
DEFAULT_TORQUE_LIMIT = 0.1845

ERROR_NAMES = ("int_ex", "int_ey", "int_ephi", "ex", "ey", "ephi", "etheta_p", "evx", "evy",
               "edphi", "edtheta_p")
METHODS = ("finite_horizon", "continuous", "frozen")


def tracking_error(x, x_r, integral) -> np.ndarray:
    """The error state ``e`` (11) of (7.2.1).

    Parameters
    ----------
    x, x_r : (8,) arrays
        State and reference ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
    integral : (3,) array
        World-frame integrals ``int (x_r - x, y_r - y, phi_r - phi) dt`` (7.2.5).

    The arithmetic is the compiled `cmd_drake.control.kernels.tracking_error`.
    """
    return _kernels.tracking_error(np.asarray(x, dtype=float), np.asarray(x_r, dtype=float),
                                   np.asarray(integral, dtype=float))


def error_dynamics(model, e, du, x_r, dv_r, tau_r):
    """Right-hand side ``de/dt`` of (7.2.2) for any Drake scalar (module docstring).

    Parameters
    ----------
    model : CmdModel
    e : (11,) error state;  du : (n_w,) torque deviation from ``tau_r``
    x_r, dv_r, tau_r : the reference state (8), acceleration (4), torques (n_w)

    Returns
    -------
    (11,) array (dtype of ``e``/``du``)
    """
    from pydrake.math import cos, sin
    e = np.asarray(e)
    x_r = np.asarray(x_r, dtype=float)
    phi = x_r[2] - e[5]
    c, s = cos(phi), sin(phi)
    p = np.array([x_r[0] - (c * e[3] - s * e[4]), x_r[1] - (s * e[3] + c * e[4]), phi,
                  x_r[3] - e[6]], dtype=object)
    v = np.array([x_r[4 + i] - e[7 + i] for i in range(4)], dtype=object)
    tau = np.array([tau_r[i] + du[i] for i in range(len(tau_r))], dtype=object)
    dv = model.forward_dynamics_generic(p, v, tau)
    dphi = v[2]
    c6, s6 = cos(e[5]), sin(e[5])
    out = np.empty(11, dtype=object)
    out[0] = dphi * e[1] + e[3]
    out[1] = -dphi * e[0] + e[4]
    out[2] = e[5]
    out[3] = dphi * e[4] + (c6 * x_r[4] - s6 * x_r[5]) - v[0]
    out[4] = -dphi * e[3] + (s6 * x_r[4] + c6 * x_r[5]) - v[1]
    out[5] = x_r[6] - v[2]
    out[6] = x_r[7] - v[3]
    for i in range(4):
        out[7 + i] = dv_r[i] - dv[i]
    return out


def linearize_error_dynamics(model, x_r, dv_r, tau_r):
    """``(A, B, c)`` of ``de/dt ~= c + A e + B du`` at ``e = 0, du = 0`` (7.2.4).

    ``c`` is the drift of the error at zero error: ``dv_r - f(x_r, tau_r)`` in
    rows 8..11 (zero for an exactly feasible reference).  AutoDiffXd.
    """
    from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
    n = len(tau_r)
    z = InitializeAutoDiff(np.zeros(11 + n)).reshape(-1)
    out = error_dynamics(model, z[:11], z[11:], x_r, dv_r, tau_r)
    J = ExtractGradient(out)
    return J[:, :11], J[:, 11:], ExtractValue(out).reshape(-1)


def _interp_factory(times, arrays):
    """Linear interpolation of a stack of matrices (N, ...) in time."""
    times = np.asarray(times)

    def at(t):
        k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        w = (t - times[k]) / (times[k + 1] - times[k])
        w = min(max(w, 0.0), 1.0)
        return [(1.0 - w) * a[k] + w * a[k + 1] for a in arrays]

    return at


def _interp_stack(times, stack, t):
    """Linear interpolation of ``stack`` (N, ...) sampled at ``times`` onto ``t`` (M,)."""
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    w = np.clip((t - times[k]) / (times[k + 1] - times[k]), 0.0, 1.0)
    w = w.reshape((-1,) + (1,) * (stack.ndim - 1))
    return (1.0 - w) * stack[k] + w * stack[k + 1]


def zoh_discretize_batch(A, B, dt):
    """Zero-order-hold discretisation of a stack of ``(A, B)`` (N, n, n), (N, n, m):
    ``expm([[A, B], [0, 0]] dt)`` by scaling and squaring a degree-12 Taylor
    series (batched numpy; within 1e-13 of `scipy.linalg.expm` here)."""
    N, n, _ = A.shape
    m = B.shape[2]
    M = np.zeros((N, n + m, n + m))
    M[:, :n, :n] = A * dt
    M[:, :n, n:] = B * dt
    norm = float(np.max(np.sum(np.abs(M), axis=1))) if N else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    M /= 2.0 ** s
    E = np.broadcast_to(np.eye(n + m), M.shape).copy()
    term = E.copy()
    for j in range(1, 13):
        term = term @ M / j
        E += term
    for _ in range(s):
        E = E @ E
    return E[:, :n, :n], E[:, :n, n:]


def riccati_recursion(Ad, Bd, Q, R, S_final):
    """The finite-horizon discrete Riccati recursion, backwards from ``S_N = S_final``::

        K_k = (R + B_k' S_k+1 B_k)^-1 B_k' S_k+1 A_k
        S_k = Q + A_k' S_k+1 A_k - A_k' S_k+1 B_k K_k

    for ``x_k+1 = A_k x_k + B_k u_k``, ``u_k = -K_k x_k`` minimising
    ``x_N' S_final x_N + sum_k (x_k' Q x_k + u_k' R u_k)`` (as Drake's
    `FiniteHorizonLinearQuadraticRegulator` for a discrete-time system).

    Returns
    -------
    K : (N, m, n), S : (N + 1, n, n)
    """
    N, n, _ = Ad.shape
    m = Bd.shape[2]
    K = np.empty((N, m, n))
    S = np.empty((N + 1, n, n))
    S[N] = Sk = 0.5 * (S_final + S_final.T)
    for k in range(N - 1, -1, -1):
        a, b = Ad[k], Bd[k]
        SB = Sk @ b
        H = SB.T @ a
        Kk = np.linalg.solve(R + b.T @ SB, H)
        Sk = Q + a.T @ Sk @ a - H.T @ Kk
        Sk = 0.5 * (Sk + Sk.T)
        K[k], S[k] = Kk, Sk
    return K, S


def solve_riccati_backward(times, A, B, Q, R, Qf, eval_times=None, rtol=1e-8, atol=1e-10):
    """Integrate ``-dS/dt = Q + A'S + SA - S B R^-1 B'S`` backwards from ``S(t_f) = Qf``.

    The continuous-time counterpart of `riccati_recursion` (scipy RK45 on the
    full matrix).  Kept for comparison: on some references (the author's
    gap1.trj with the author's weights) the explicit integration loses
    positive definiteness in a weakly weighted direction and diverges, which
    the discrete recursion cannot.

    Parameters
    ----------
    times : (N,) increasing array;  A : (N, n, n);  B : (N, n, m)
        The linearisation sampled at ``times`` (linearly interpolated between).
    Q : (n, n), R : (m, m), Qf : (n, n)
    eval_times : (M,) array, optional
        Where to return S (default ``times``); within ``[times[0], times[-1]]``.

    Returns
    -------
    (M, n, n) array: S at ``eval_times`` (symmetrised).
    """
    from scipy.integrate import solve_ivp
    times = np.asarray(times, dtype=float)
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n = A.shape[1]
    Rinv = np.linalg.inv(R)
    at = _interp_factory(times, [A, B])
    tf = times[-1]
    eval_times = times if eval_times is None else np.asarray(eval_times, dtype=float)

    def rhs(s, y):                                    # s = tf - t
        Ai, Bi = at(tf - s)
        S = y.reshape(n, n)
        SB = S @ Bi
        dS = Q + Ai.T @ S + S @ Ai - SB @ Rinv @ SB.T
        return dS.ravel()

    s_eval = np.clip(tf - eval_times[::-1], 0.0, tf - times[0])
    sol = solve_ivp(rhs, (0.0, tf - times[0]), np.asarray(Qf, dtype=float).ravel(),
                    method="RK45", t_eval=s_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise ParameterError(f"Q, R: the Riccati integration failed ({sol.message})")
    S = sol.y.T[::-1].reshape(-1, n, n)
    return 0.5 * (S + np.transpose(S, (0, 2, 1)))


@dataclass
class TvlqrDesign:
    """Result of `design_tvlqr`.

    Attributes
    ----------
    times : (N,) control-grid times ``t_0 + k T`` covering the reference.
    K : (N, n_w, 11) gains, ``tau = tau_ff + K e`` (the sample at or before t).
    design_times : (M,) linearisation grid;  A, B, c : the linearisation there.
    S_final : (11, 11) the terminal cost-to-go (algebraic Riccati at the end).
    K_final : (n_w, 11) the steady gain after the end.
    Q, R : weights;  method : "finite_horizon" | "frozen";  period : T (s).
    max_abs_drift : largest |c| (m/s^2, rad/s^2): the reference's infeasibility.
    final_closed_loop_max_real : largest real part of the closed-loop
        eigenvalues at the end (for the discrete design ``log|z| / T``).
    wall_s : design time (s).
    """

    times: np.ndarray
    K: np.ndarray
    design_times: np.ndarray
    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    S_final: np.ndarray
    K_final: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    method: str
    period: float
    max_abs_drift: float
    final_closed_loop_max_real: float
    wall_s: float

    def gain(self, t) -> np.ndarray:
        """K at time t (the control-grid sample at or before t; clamped)."""
        k = int(np.clip(round((t - self.times[0]) / self.period), 0, len(self.times) - 1))
        return self.K[k]

    def gain_trajectory(self):
        """K(t) as a Drake `PiecewisePolynomial` (first-order hold, n_w x 11)."""
        from pydrake.trajectories import PiecewisePolynomial
        return PiecewisePolynomial.FirstOrderHold(self.times, [k for k in self.K])


def _are(A, B, Q, R, where, discrete):
    """The symmetrised stabilising solution of the discrete (``discrete=True``)
    or continuous algebraic Riccati equation (scipy); ParameterError naming
    ``where`` if there is none."""
    import scipy.linalg
    solve = scipy.linalg.solve_discrete_are if discrete else scipy.linalg.solve_continuous_are
    try:
        S = solve(A, B, Q, R)
    except (ValueError, np.linalg.LinAlgError) as e:
        raise ParameterError(f"Q, R: no stabilising Riccati solution {where} "
                             f"({' '.join(str(e).split())})") from None
    return 0.5 * (S + S.T)


def design_tvlqr(reference, params: CmdParameters | None = None, Q=None, R=None,
                 rate_hz: float = DEFAULT_RATE_HZ, method: str = "finite_horizon",
                 design_rate_hz: float = DEFAULT_DESIGN_RATE_HZ) -> TvlqrDesign:
    """TVLQR gains along a `ReferenceTrajectory` (module docstring).

    Parameters
    ----------
    reference : ReferenceTrajectory
    params : CmdParameters, optional (default: the prototype)
    Q : (11,) diagonal or (11, 11), optional (default `AUTHOR_Q_DIAG`)
    R : scalar, (n_w,) or (n_w, n_w), optional (default `AUTHOR_R` I)
    rate_hz : float
        Control rate: the gains are stored at ``t_0 + k / rate_hz``.
    method : {"finite_horizon", "continuous", "frozen"}
        See the module docstring.
    design_rate_hz : float
        Rate of the linearisation grid (the reference's own end points are
        always included).

    Returns
    -------
    TvlqrDesign
    """
    from cmd_drake.model.dynamics import CmdModel
    wall0 = time.perf_counter()
    params = params if params is not None else CmdParameters.prototype()
    if method not in METHODS:
        raise ParameterError(f"method: must be one of {', '.join(METHODS)}, got {method!r}")
    check_rate("rate_hz", rate_hz, error=ParameterError)
    check_rate("design_rate_hz", design_rate_hz, error=ParameterError)
    n = params.n_w
    if reference.n_w != n:
        raise ParameterError(f"reference: has {reference.n_w} wheel torques, the plant has "
                             f"n_w = {n}")
    Q, R = weight_matrices(AUTHOR_Q_DIAG if Q is None else Q, AUTHOR_R if R is None else R,
                           11, n)
    Q, R = 0.5 * Q + 0.5 * Q.T, 0.5 * R + 0.5 * R.T   # (Q + Q.T) would overflow at 1e308
    model = CmdModel(params)
    t0, tf = reference.start_time, reference.end_time
    m = max(int(math.ceil((tf - t0) * design_rate_hz)), 1)
    td = np.linspace(t0, tf, m + 1)
    xs, dvs, taus = reference.sample(td)
    A = np.empty((td.size, 11, 11))
    B = np.empty((td.size, 11, n))
    c = np.empty((td.size, 11))
    for k in range(td.size):
        A[k], B[k], c[k] = linearize_error_dynamics(model, xs[k], dvs[k], taus[k])
    period = 1.0 / rate_hz
    nk = int(math.floor((tf - t0) / period + 1e-9)) + 1
    tk = t0 + period * np.arange(nk)
    if method == "finite_horizon":
        # ZOH-discretise at the middle of every control interval, then recurse.
        Ak = _interp_stack(td, A, tk + 0.5 * period)
        Bk = _interp_stack(td, B, tk + 0.5 * period)
        Ad, Bd = zoh_discretize_batch(Ak, Bk, period)
        S_f = _are(Ad[-1], Bd[-1], Q, R, "at the trajectory's end", discrete=True)
        Kpos, _ = riccati_recursion(Ad, Bd, Q, R, S_f)
        K = -Kpos
        K_f = -np.linalg.solve(R + Bd[-1].T @ S_f @ Bd[-1], Bd[-1].T @ S_f @ Ad[-1])
        ev = np.log(np.abs(np.linalg.eigvals(Ad[-1] + Bd[-1] @ K_f))) / period
    else:
        Rinv = np.linalg.inv(R)
        S_f = _are(A[-1], B[-1], Q, R, "at the trajectory's end", discrete=False)
        K_f = -Rinv @ B[-1].T @ S_f
        if method == "continuous":
            S = solve_riccati_backward(td, A, B, Q, R, S_f, eval_times=tk)
        else:
            S_d = np.array([_are(A[k], B[k], Q, R, f"at t = {td[k]:.3f} s", discrete=False)
                            for k in range(td.size)])
            S = _interp_stack(td, S_d, tk)
        Bk = _interp_stack(td, B, tk)
        K = -np.einsum("ij,kaj,kab->kib", Rinv, Bk, S)
        ev = np.linalg.eigvals(A[-1] + B[-1] @ K_f).real
    return TvlqrDesign(times=tk, K=K, design_times=td, A=A, B=B, c=c, S_final=S_f, K_final=K_f,
                       Q=Q, R=R, method=method, period=period,
                       max_abs_drift=float(np.max(np.abs(c))),
                       final_closed_loop_max_real=float(np.max(ev)),
                       wall_s=time.perf_counter() - wall0)
