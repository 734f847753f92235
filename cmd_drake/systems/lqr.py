"""A discrete LQR balance-and-position controller for the CMD.

Design (`design_lqr`)
---------------------
The plant (3.2.34) is linearised at the upright equilibrium ``x* = 0``,
``tau* = 0`` with Drake's ``Linearize`` on `CmdPlant` (AutoDiffXd, the plant
without the wheel angles: those are uncontrollable integrators), giving

    dx/dt = A x + B tau,       x = [x, y, phi, theta_p, vx, vy, dphi, dtheta_p].

With ``dt > 0`` (the default, 2 ms = 500 Hz) the pair is discretised exactly
for a zero-order hold (the matrix exponential of ``[[A, B], [0, 0]] dt``) and
the gain is Drake's ``DiscreteTimeLinearQuadraticRegulator`` for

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
balance scenario's summary.json).

Control law (`LqrBalanceController`)
------------------------------------
``tau = sat(tau_ff - K e)`` with the error ``e`` of the state against the
reference ``x_ref`` (8):

* position error in the *body* frame: ``R(phi)^T ([x, y] - [x_ref, y_ref])``,
  so the gain designed at ``phi = 0`` stays valid at any yaw (the dynamics are
  invariant under planar translation and rotation);
* yaw error wrapped into ``[-pi, pi)``;
* lean and body velocities: ``theta_p - theta_p,ref``, ``dphi - dphi_ref``,
  ``dtheta_p - dtheta_p,ref``, and ``(vx, vy) - R(phi - phi_ref)^T (vx, vy)_ref``
  (the reference's body velocity expressed in the robot's body frame);
* ``sat`` clips each wheel torque to ``[-torque_limit, torque_limit]``
  independently, as the motor controllers do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.control.regulation import regulation_error
from cmd_drake.systems.discrete_controller import DiscreteTorqueController, saturate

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

    Uses Drake's ``Linearize`` on `CmdPlant` without wheel angles (AutoDiffXd).
    """
    from pydrake.systems.primitives import Linearize

    from cmd_drake.systems.plant import CmdPlant

    plant = CmdPlant(params, wheel_angles=False)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(np.zeros(8))
    plant.get_input_port(0).FixValue(context, np.zeros(params.n_w))
    lin = Linearize(plant, context, input_port_index=plant.get_input_port(0).get_index(),
                    output_port_index=plant.get_state_output_port().get_index())
    return np.array(lin.A()), np.array(lin.B())


def zoh_discretize(A, B, dt):
    """Exact zero-order-hold discretisation: ``expm([[A, B], [0, 0]] dt)``."""
    from scipy.linalg import expm
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def _weights(n_w, Q, R):
    if Q is None:
        Q = DEFAULT_Q_DIAG
    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 1:
        if Q.shape != (8,):
            raise ParameterError(f"Q: the diagonal needs 8 entries, got {Q.shape[0]}")
        Q = np.diag(Q)
    if Q.shape != (8, 8):
        raise ParameterError(f"Q: must be 8 x 8 or a diagonal of 8, got shape {Q.shape}")
    if not np.all(np.isfinite(Q)) or np.any(np.linalg.eigvalsh(0.5 * (Q + Q.T)) < -1e-12):
        raise ParameterError("Q: must be finite and positive semi-definite")
    if R is None:
        R = DEFAULT_R
    R = np.asarray(R, dtype=float)
    if R.ndim == 0:
        R = float(R) * np.eye(n_w)
    elif R.ndim == 1:
        if R.shape != (n_w,):
            raise ParameterError(f"R: the diagonal needs n_w = {n_w} entries, got {R.shape[0]}")
        R = np.diag(R)
    if R.shape != (n_w, n_w):
        raise ParameterError(f"R: must be a scalar, a diagonal of n_w or n_w x n_w, got {R.shape}")
    if not np.all(np.isfinite(R)) or np.any(np.linalg.eigvalsh(0.5 * (R + R.T)) <= 0):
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
    from pydrake.systems.controllers import (DiscreteTimeLinearQuadraticRegulator,
                                             LinearQuadraticRegulator)
    params = params if params is not None else CmdParameters.prototype()
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt >= 0):
        raise ParameterError(f"dt: must be a finite number >= 0, got {dt!r}")
    Q, R = _weights(params.n_w, Q, R)
    A, B = linearize_upright(params)
    _check_stabilizable_detectable(A, B, Q, params)
    try:
        if dt > 0:
            Ad, Bd = zoh_discretize(A, B, dt)
            K, S = DiscreteTimeLinearQuadraticRegulator(Ad, Bd, Q, R)
            ev = np.linalg.eigvals(Ad - Bd @ K)
        else:
            Ad = Bd = None
            K, S = LinearQuadraticRegulator(A, B, Q, R)
            ev = np.linalg.eigvals(A - B @ K)
    except RuntimeError as e:
        raise ParameterError(f"Q, R: the Riccati equation has no stabilising solution "
                             f"({' '.join(str(e).split())})") from None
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


class LqrBalanceController(DiscreteTorqueController):
    """Discrete LQR wheel-torque controller ``tau = sat(tau_ff - K e)``.

    Ports
    -----
    input ``state`` (8)
        Plant state ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
    input ``reference`` (8, optional)
        Reference state ``x_ref``; unconnected means the upright origin.
    output ``wheel_torques`` (n_w)
        The saturated torques, held between updates (from the discrete
        state: no direct feedthrough, a zero-order hold).

    Parameters
    ----------
    K : (n_w, 8) array
        The gain (`LqrDesign.K`).
    rate_hz : float
        Update rate (Hz); one periodic discrete update every ``1/rate_hz`` s
        starting at t = 0.
    torque_limit : float
        Saturation of each wheel torque (N m); ``inf`` for none.
    tau_ff : (n_w,) array, optional
        Constant feedforward torque (zero at the upright equilibrium).

    Notes
    -----
    The error is formed as described in the module docstring (body-frame
    position error, wrapped yaw).  The update is a single vectorised numpy
    expression (a few microseconds).
    """

    def __init__(self, K, rate_hz: float = DEFAULT_RATE_HZ,
                 torque_limit: float = DEFAULT_TORQUE_LIMIT, tau_ff=None):
        K = np.asarray(K, dtype=float)
        if K.ndim != 2 or K.shape[1] != 8 or K.shape[0] < 3:
            raise ParameterError(f"K: must be n_w x 8 with n_w >= 3, got shape {K.shape}")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ParameterError(f"rate_hz: must be a positive number, got {rate_hz!r}")
        if not torque_limit > 0:
            raise ParameterError(f"torque_limit: must be positive, got {torque_limit!r}")
        n = K.shape[0]
        DiscreteTorqueController.__init__(self, n, 1.0 / float(rate_hz))
        self.K = K
        self.rate_hz = float(rate_hz)
        self.torque_limit = float(torque_limit)
        self.tau_ff = np.zeros(n) if tau_ff is None else np.asarray(tau_ff, dtype=float).copy()
        if self.tau_ff.shape != (n,):
            raise ParameterError(f"tau_ff: must have n_w = {n} entries, got {self.tau_ff.shape}")

    # -- control law -----------------------------------------------------
    def error(self, x, x_ref=None) -> np.ndarray:
        """The error ``e`` (8) of state ``x`` against ``x_ref`` (module docstring)."""
        return regulation_error(x, x_ref)

    def control(self, x, x_ref=None) -> np.ndarray:
        """``sat(tau_ff - K e)`` for state ``x`` and reference ``x_ref``."""
        return saturate(self.tau_ff - self.K @ self.error(x, x_ref), self.torque_limit)

    def _update(self, context, discrete_state):
        x = self._state_port.Eval(context)
        x_ref = self._reference_port.Eval(context) if self._reference_port.HasValue(context) \
            else None
        discrete_state.set_value(self._tau_index, self.control(x, x_ref))


def make_lqr_controller(params: CmdParameters | None = None, Q=None, R=None,
                        rate_hz: float = DEFAULT_RATE_HZ,
                        torque_limit: float = DEFAULT_TORQUE_LIMIT):
    """Design (`design_lqr` with ``dt = 1/rate_hz``) and build the controller.

    Returns
    -------
    (LqrBalanceController, LqrDesign)
    """
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ParameterError(f"rate_hz: must be a positive number, got {rate_hz!r}")
    design = design_lqr(params, Q, R, dt=1.0 / rate_hz)
    return LqrBalanceController(design.K, rate_hz=rate_hz, torque_limit=torque_limit), design
