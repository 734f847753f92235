"""Velocity-reference LQR: balance while driving at a commanded body velocity.

The pose ``(x, y, phi)`` does not enter the dynamics (3.2.34), so for a
velocity objective the upright linearisation reduces to the five states
``z = (theta_p, vx, vy, dphi, dtheta_p)`` (indices 3..7 of the state).  For a
commanded body velocity ``v_r = (vx_r, vy_r, dphi_r)`` the linear model's
steady state ``0 = A_z z_ss + B_z u_ss`` with ``z_ss = (theta_ss, v_r, 0)``
gives the lean and torques that hold it against friction (least-norm in
``(theta_ss, u_ss)`` when more wheels than needed), both linear in ``v_r``:
``z_ss = S_z v_r``, ``u_ss = S_u v_r``.  The linear steady state misses
what the linearisation drops (the Coriolis coupling of ``vx, vy`` with
``dphi``, friction mismatch), so the state is augmented with the integral of
the velocity error ``q = int (v - v_r) dt`` (LQI): the discrete LQR of the
zero-order-hold model ``z+ = A_d z + B_d u``, ``q+ = q + dt (v - v_r)`` about
the steady state gives::

    tau = sat(u_ss - K_z (z - z_ss) - K_q q) = sat(N v_r - K_z z - K_q q),
    N = S_u + K_z S_z,

the integral frozen while a torque saturates (anti-windup).
"""

from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ParameterError

#: The reduced state: indices into the 8-state ``[p, v]``.
VELOCITY_STATES = (3, 4, 5, 6, 7)
DEFAULT_Q_DIAG = (1.0, 1.0, 1.0, 0.1, 0.1)   # theta_p, vx, vy, dphi, dtheta_p
DEFAULT_R = 5.0
DEFAULT_Q_INTEGRAL = 1.0                      # weight of each velocity-error integral


@dataclass
class VelocityLqrDesign:
    """``K`` (n_w x 5) and ``K_q`` (n_w x 3, on the integrals), ``N`` (n_w x 3),
    ``S_z`` (5 x 3), ``S_u`` (n_w x 3), the reduced discrete model ``Ad``,
    ``Bd`` and the augmented closed loop's eigenvalues."""

    K: np.ndarray
    K_q: np.ndarray
    N: np.ndarray
    S_z: np.ndarray
    S_u: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    dt: float

    def steady_state(self, v_r):
        """``(z_ss, u_ss)`` for the commanded body velocity ``v_r`` (3)."""
        v_r = np.asarray(v_r, dtype=float)
        return self.S_z @ v_r, self.S_u @ v_r


def _scipy_lqr(A, B, Q, R):
    """``(K, S)`` of the discrete LQR from scipy's ``solve_discrete_are``."""
    from scipy.linalg import solve_discrete_are
    S = solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A), S


def design_velocity_lqr(A, B, Q=None, R=None, dt: float = 0.002,
                        Q_integral: float = DEFAULT_Q_INTEGRAL) -> VelocityLqrDesign:
    """Design the law from the continuous upright linearisation ``(A, B)``
    (8 x 8, 8 x n_w) at the sample time ``dt``; ``Q`` weighs ``z`` (5),
    ``Q_integral`` each velocity-error integral (0: no integral action)."""
    from cmd_drake.control.lqr import stabilising_lqr, zoh_discretize
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n_w = B.shape[1]
    idx = list(VELOCITY_STATES)
    Az, Bz = A[np.ix_(idx, idx)], B[idx, :]
    if np.max(np.abs(A[np.ix_(idx, [0, 1, 2])])) > 1e-9:
        raise ParameterError("A: the pose enters the velocity dynamics; the reduction "
                             "to (theta_p, v) does not hold")
    Q = np.diag(np.asarray(DEFAULT_Q_DIAG if Q is None else Q, dtype=float))
    if Q.shape != (5, 5) or np.any(np.diag(Q) < 0):
        raise ParameterError(f"Q: needs 5 non-negative numbers, got {np.diag(Q).tolist()}")
    R = float(DEFAULT_R if R is None else R)
    if not R > 0:
        raise ParameterError(f"R: must be positive, got {R!r}")
    Ad, Bd = zoh_discretize(Az, Bz, dt)
    if not (np.isfinite(Q_integral) and Q_integral >= 0):
        raise ParameterError(f"Q_integral: must be >= 0, got {Q_integral!r}")
    Rm = R * np.eye(n_w)
    if Q_integral > 0:   # augmented with q+ = q + dt (v - v_r)
        Aa = np.zeros((8, 8))
        Aa[:5, :5] = Ad
        Aa[5:, 5:] = np.eye(3)
        Aa[5:, 1:4] = dt * np.eye(3)
        Ba = np.vstack([Bd, np.zeros((3, n_w))])
        Qa = np.zeros((8, 8))
        Qa[:5, :5] = Q
        Qa[5:, 5:] = Q_integral * np.eye(3)
        Ka, S, eig = stabilising_lqr(Aa, Ba, Qa, Rm, dt, solve=_scipy_lqr)
        K, K_q = Ka[:, :5], Ka[:, 5:]
    else:
        K, S, eig = stabilising_lqr(Ad, Bd, Q, Rm, dt, solve=_scipy_lqr)
        K_q = np.zeros((n_w, 3))
    # steady state: rows 1..4 (the accelerations) of A_z z + B_z u = 0 with
    # z = (theta, v_r, 0): unknowns (theta, u), right-hand side -A_z[:, v] v_r
    lhs = np.column_stack([Az[1:, 0], Bz[1:, :]])
    rhs = -Az[1:, 1:4]
    sol = np.linalg.pinv(lhs) @ rhs                   # (1 + n_w) x 3
    if np.max(np.abs(lhs @ sol - rhs)) > 1e-9 * max(1.0, np.max(np.abs(rhs))):
        raise ParameterError("plant: no steady lean and torques hold a constant velocity "
                             "in the linear model")
    S_z = np.zeros((5, 3))
    S_z[0] = sol[0]
    S_z[1:4] = np.eye(3)
    S_u = sol[1:]
    return VelocityLqrDesign(K=K, K_q=K_q, N=S_u + K @ S_z, S_z=S_z, S_u=S_u, Ad=Ad, Bd=Bd,
                             closed_loop_eigenvalues=eig, dt=float(dt))
