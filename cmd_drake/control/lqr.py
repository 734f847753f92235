"""The discrete LQR balance-and-position design for the CMD, pure math.

The controller system that applies the gain is
`cmd_drake.systems.lqr.LqrBalanceController`.

Design (`design_lqr`)
---------------------
The plant (3.2.34) is linearised at the upright equilibrium ``x* = 0``,
``tau* = 0`` (`linearize_upright`: the exact AutoDiffXd Jacobians of
`cmd_drake.analysis.linearize`, equal to Drake's ``Linearize`` of `CmdPlant`
without the wheel angles, which are uncontrollable integrators), giving

    dx/dt = A x + B tau,       x = [x, y, phi, theta_p, vx, vy, dphi, dtheta_p].

With ``dt > 0`` (the default, 2 ms = 500 Hz) the pair is discretised exactly
for a zero-order hold (`zoh_discretize`: the matrix exponential of
``[[A, B], [0, 0]] dt``) and the gain is Drake's
``DiscreteTimeLinearQuadraticRegulator`` for

    x[k+1] = A_d x[k] + B_d tau[k],   min sum x' Q x + tau' R tau,

so ``K`` is the optimal gain of the sampled-data loop the simulator runs
(torques computed at ``t_k`` from ``x(t_k)`` and held until ``t_k+1``, no
computational delay).  With ``dt = 0`` it is the continuous
``LinearQuadraticRegulator`` on ``(A, B)``.

Weights
-------
The torques are saturated at 0.1 N m (the limit of the thesis' MPC,
chapter 6, and of its acceleration-set analysis; the ESCON controllers' 5 A
rating, ``params.motor.controller_torque_limit``, would allow 0.18 N m).  An
LQR does not know about the limit: aggressive weights demand far more torque
than 0.1 N m on a 1 m step and the saturated loop loses the lean (see
tests/test_lqr.py and diagrams/balance_aggressive.yaml).  `DEFAULT_Q_DIAG` and
`DEFAULT_R` are gentle weights: position 0.05 (x, y, phi), lean 1, velocities
0.1, ``R = 5 I``.  From ``theta_p = 0.3`` rad and a 1 m step in y they stay
below the limit except for a few control steps at the very start (see the
balance scenario's summary.json).  `weight_matrices` turns the accepted forms
of ``Q`` and ``R`` into checked matrices (also for the TVLQR,
`cmd_drake.control.tvlqr`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_number

__all__ = ["DEFAULT_Q_DIAG", "DEFAULT_R", "DEFAULT_RATE_HZ", "DEFAULT_TORQUE_LIMIT", "LqrDesign",
           "linearize_upright", "zoh_discretize", "stabilising_lqr", "weight_matrices",
           "design_lqr"]

#: Gentle default weights (x, y, phi, theta_p, vx, vy, dphi, dtheta_p): see module docstring.
DEFAULT_Q_DIAG = (0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1)
#: Default input weight: R = DEFAULT_R * I (n_w x n_w).
DEFAULT_R = 5.0
#: Default control rate (Hz): the prototype's typical update rate (thesis 6.2).
DEFAULT_RATE_HZ = 500.0
#: Torque limit of the thesis' MPC and acceleration-set analysis (N m).
DEFAULT_TORQUE_LIMIT = 0.1


@dataclass
class LqrDesign:
    """Result of `design_lqr`.

    Attributes
    ----------
    K : (n_w, 8) gain, ``tau = -K x``.
    S : (8, 8) cost-to-go ``x' S x``.
    A, B : continuous linearisation at upright.
    Ad, Bd : zero-order-hold discretisation (None when ``dt == 0``).
    Q, R : the weights.
    dt : sample period (s); 0 for the continuous design.
    closed_loop_eigenvalues : eigenvalues of ``Ad - Bd K`` (discrete, |z| < 1) or of
        ``A - B K`` (continuous, Re < 0).
    """

    K: np.ndarray
    S: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Ad: np.ndarray | None
    Bd: np.ndarray | None
    Q: np.ndarray
    R: np.ndarray
    dt: float
    closed_loop_eigenvalues: np.ndarray

    @property
    def stable(self) -> bool:
        ev = self.closed_loop_eigenvalues
        if self.dt > 0:
            return bool(np.all(np.abs(ev) < 1.0))
        return bool(np.all(ev.real < 0.0))


def linearize_upright(params: CmdParameters):
    """Continuous linearisation ``(A, B)`` of (3.2.34) at the upright origin.

    The exact AutoDiffXd Jacobians of `cmd_drake.analysis.linearize` (the state
    without wheel angles); Drake's ``Linearize`` of `CmdPlant` gives the same
    matrices (tests/test_plant.py, tests/test_lqr.py).
    """
    from cmd_drake.analysis.linearization import linearize
    lin = linearize(params)
    if not (np.all(np.isfinite(lin.A)) and np.all(np.isfinite(lin.B))):
        raise ParameterError("plant: the upright linearisation is not finite (the parameters "
                             "overflow the model's products)")
    return lin.A, lin.B


def zoh_discretize(A, B, dt):
    """Exact zero-order-hold discretisation: ``expm([[A, B], [0, 0]] dt)``.

    Raises
    ------
    ParameterError
        Naming ``rate_hz`` (the designs sample at ``dt = 1 / rate_hz``) if the
        sampled pair is not finite: a sample period so long that the unstable
        modes' growth ``exp(lambda dt)`` overflows.
    """
    from scipy.linalg import expm
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    with np.errstate(all="ignore"):
        try:
            E = expm(M * dt)
        except (ValueError, OverflowError, np.linalg.LinAlgError):
            E = np.full((n + m, n + m), np.nan)
    if not np.all(np.isfinite(E)):
        with np.errstate(all="ignore"):
            fastest = float(np.max(np.linalg.eigvals(A).real)) if np.all(np.isfinite(A)) \
                else math.inf
        raise ParameterError(f"rate_hz: sampled every 1/rate_hz = {dt:g} s the model "
                             f"overflows: its fastest unstable mode ({fastest:.3g} 1/s) grows "
                             f"beyond double precision within one period (a faster rate, or "
                             f"other plant parameters)")
    return E[:n, :n], E[:n, n:]


def _pbh_rank_deficient(M) -> bool:
    """Whether the PBH matrix ``M`` (``[A - z I, B]`` or ``[A - z I; Q]``) has
    lost rank (relative to its largest singular value)."""
    sv = np.linalg.svd(M, compute_uv=False)
    return not sv[0] > 0 or sv[-1] < 1e-6 * sv[0]


def stabilising_lqr(Ad, Bd, Q, R, dt: float, solve=None):
    """The discrete LQR ``tau = -K x`` of the sampled pair ``(Ad, Bd)`` (period
    ``dt``), checked so that every failure is one line naming its cause.

    ``solve(Ad, Bd, Q, R) -> (K, S)`` is the Riccati solver (default: Drake's
    ``DiscreteTimeLinearQuadraticRegulator``).  Before it runs, the sampled
    pair must be finite, stabilisable and detectable through ``Q`` (PBH tests
    of every mode with ``|z| >= 1``): Drake's solver ends the process rather
    than raise on those.  After it, ``K`` and ``S`` must be finite and the
    closed loop ``Ad - Bd K`` Schur stable (``|z| < 1``): for weights many
    orders of magnitude apart (e.g. ``R = 1e300`` against ``Q ~ 1``) the
    solvers return a gain that does not stabilise the loop, or none.

    Returns
    -------
    (K, S, eigenvalues of Ad - Bd K)

    Raises
    ------
    ParameterError
        ``rate_hz: ...`` when the sampled pair (not the plant: its continuous
        linearisation is checked where it is made) loses stabilisability, or
        ``Q, R: ...`` when no stabilising solution is found.
    """
    n = Ad.shape[0]
    if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(Bd))):
        raise ParameterError(f"rate_hz: sampled every 1/rate_hz = {dt:g} s the model is "
                             f"not finite")
    for z in np.linalg.eigvals(Ad):
        if abs(z) < 1.0 - 1e-12:
            continue
        shifted = Ad - z * np.eye(n)
        if _pbh_rank_deficient(np.hstack([shifted, Bd])):
            raise ParameterError(
                f"rate_hz: sampled every 1/rate_hz = {dt:g} s the model is not stabilisable "
                f"(the torques' effect within one period is lost to rounding or a mode "
                f"aliases): a rate nearer the dynamics' time scales, or other plant "
                f"parameters")
        if _pbh_rank_deficient(np.vstack([shifted, Q])):
            raise ParameterError(
                f"Q: the weights leave the sampled mode at |z| = {abs(z):.6g} unpenalised "
                f"(not detectable)")
    if solve is None:
        from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator as solve
    try:
        with np.errstate(all="ignore"):
            K, S = solve(Ad, Bd, Q, R)
            K, S = np.asarray(K, dtype=float), np.asarray(S, dtype=float)
            ok = np.all(np.isfinite(K)) and np.all(np.isfinite(S))
            ev = np.linalg.eigvals(Ad - Bd @ K) if ok else None
    except (RuntimeError, ValueError, np.linalg.LinAlgError, SystemExit) as e:
        # (pydrake reports a failed internal check as SystemExit)
        raise ParameterError(f"Q, R: the Riccati equation has no stabilising solution "
                             f"({' '.join(str(e).split())})") from None
    if ev is None:
        raise ParameterError("Q, R: the Riccati solution is not finite (weights too far apart "
                             "for double precision)")
    worst = float(np.max(np.abs(ev)))
    if not worst < 1.0:
        raise ParameterError(f"Q, R: the Riccati solution does not stabilise the sampled "
                             f"loop (largest closed-loop |z| = {worst:.6g}, must be < 1): "
                             f"the weights are too far apart for double precision")
    return K, S, ev


def weight_matrices(Q, R, n_x: int, n_u: int):
    """Checked LQR weights ``(Q, R)`` from the forms the designs accept.

    Parameters
    ----------
    Q : array_like
        ``n_x x n_x`` or its diagonal (``n_x`` numbers); finite, positive
        semi-definite.
    R : float or array_like
        A scalar (times I), a diagonal of ``n_u`` or ``n_u x n_u``; finite,
        positive definite.

    Returns
    -------
    (Q, R) as float matrices, as given (not symmetrised).

    Raises
    ------
    ParameterError
        Naming ``Q`` or ``R`` and the reason.
    """
    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 1:
        if Q.shape != (n_x,):
            raise ParameterError(f"Q: the diagonal needs {n_x} entries, got {Q.shape[0]}")
        Q = np.diag(Q)
    if Q.shape != (n_x, n_x):
        raise ParameterError(f"Q: must be {n_x} x {n_x} or a diagonal of {n_x}, "
                             f"got shape {Q.shape}")
    if not np.all(np.isfinite(Q)) or np.any(np.linalg.eigvalsh(0.5 * Q + 0.5 * Q.T) < -1e-12):
        raise ParameterError("Q: must be finite and positive semi-definite")
    R = np.asarray(R, dtype=float)
    if R.ndim == 0:
        R = float(R) * np.eye(n_u)
    elif R.ndim == 1:
        if R.shape != (n_u,):
            raise ParameterError(f"R: the diagonal needs n_w = {n_u} entries, got {R.shape[0]}")
        R = np.diag(R)
    if R.shape != (n_u, n_u):
        raise ParameterError(f"R: must be a scalar, a diagonal of n_w or n_w x n_w, "
                             f"got {R.shape}")
    if not np.all(np.isfinite(R)) or np.any(np.linalg.eigvalsh(0.5 * R + 0.5 * R.T) <= 0):
        raise ParameterError("R: must be finite and positive definite")
    return Q, R


def design_lqr(params: CmdParameters | None = None, Q=None, R=None, dt: float = 0.002) -> LqrDesign:
    """LQR gain for the CMD balancing at upright (see module docstring).

    Parameters
    ----------
    params : CmdParameters, optional
        The robot (default: the thesis prototype).
    Q : array_like, optional
        State weight, 8 x 8 or its diagonal (order ``x, y, phi, theta_p, vx, vy,
        dphi, dtheta_p``).  Default `DEFAULT_Q_DIAG`.
    R : float or array_like, optional
        Input weight: a scalar (times I), a diagonal of n_w, or n_w x n_w.
        Default ``DEFAULT_R * I``.
    dt : float
        Sample period (s).  ``dt > 0``: discrete LQR on the ZOH discretisation
        (Drake ``DiscreteTimeLinearQuadraticRegulator``); ``dt == 0``:
        continuous ``LinearQuadraticRegulator``.

    Returns
    -------
    LqrDesign
    """
    from pydrake.systems.controllers import LinearQuadraticRegulator
    params = params if params is not None else CmdParameters.prototype()
    check_number("dt", dt, nonnegative=True)
    Q, R = weight_matrices(DEFAULT_Q_DIAG if Q is None else Q, DEFAULT_R if R is None else R,
                           8, params.n_w)
    A, B = linearize_upright(params)
    _check_stabilizable_detectable(A, B, Q, params)
    if dt > 0:
        Ad, Bd = zoh_discretize(A, B, dt)
        K, S, ev = stabilising_lqr(Ad, Bd, Q, R, dt)
    else:
        Ad = Bd = None
        try:
            K, S = LinearQuadraticRegulator(A, B, Q, R)
        except (RuntimeError, SystemExit) as e:
            raise ParameterError(f"Q, R: the Riccati equation has no stabilising solution "
                                 f"({' '.join(str(e).split())})") from None
        ev = np.linalg.eigvals(A - B @ K)
    return LqrDesign(K=np.asarray(K), S=np.asarray(S), A=A, B=B, Ad=Ad, Bd=Bd, Q=Q, R=R,
                     dt=float(dt), closed_loop_eigenvalues=ev)


def _check_stabilizable_detectable(A, B, Q, params, rtol=1e-6):
    """PBH tests for every mode with Re(lambda) >= 0 (rank of [A - lambda I, B]
    and of [A - lambda I; Q]).  Drake's Riccati solvers abort the process
    rather than raise when these fail, so check first and say why."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real < -1e-9:
            continue
        shifted = A - lam * np.eye(n)
        name = f"{lam.real:.3g}" + ("" if abs(lam.imag) < 1e-12 else f"{lam.imag:+.3g}j")
        sv = np.linalg.svd(np.hstack([shifted, B]), compute_uv=False)
        if sv[-1] < rtol * sv[0]:
            hint = (" (h_p = 0: the CoM on the wheel axis loses controllability, thesis 3.2.2)"
                    if params.h_p == 0 else "")
            raise ParameterError(f"plant: the upright linearisation has an uncontrollable mode "
                                 f"at eigenvalue {name}, so no LQR can stabilise it{hint}")
        sv = np.linalg.svd(np.vstack([shifted, Q]), compute_uv=False)
        if sv[-1] < rtol * sv[0]:
            raise ParameterError(
                f"controller.Q: the weights leave the mode at eigenvalue {name} unpenalised "
                f"(not detectable); give the position and lean weights positive values")
