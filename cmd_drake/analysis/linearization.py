"""Exact linearisation of the CMD about its equilibria (thesis 3.2.2, (3.2.42-43)).

The state is ``x = [p, v]`` with ``p = (x, y, phi, theta_p)`` and the body
velocity ``v = (vx, vy, dphi, dtheta_p)``; its derivative is the kinematics
(3.2.45, first four rows)

    p_dot = (R(phi) (vx, vy), dphi, dtheta_p)

and the forward dynamics (3.2.36) ``v_dot = M^-1 (F v + B tau - C v - G)``.
The Jacobians ``A = d x_dot / d x`` and ``B = d x_dot / d tau`` are computed
exactly (to rounding) by forward-mode automatic differentiation, pushing
`pydrake.autodiffutils.AutoDiffXd` through `CmdModel.forward_dynamics_generic`;
no finite differences are involved.

The equilibria with zero input (3.2.42) are ``x4 = theta_p = k pi``, all
velocities zero, ``(x, y, phi)`` arbitrary: ``k`` even is the upright
(unstable) pendulum, ``k`` odd the hanging (stable) one.

Besides the wheel torques ``tau`` (n_w inputs) the linearisation is also given
in the reduced input ``u = Lambda tau`` (3.2.28): the body x force, body y
force and yaw torque.  Because ``B = B_hat Lambda`` and ``Lambda`` has full row
rank, ``B_tau = B_u Lambda`` and both have the same column space, so their
controllability ranks agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import DomainError
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_number

#: |sin(theta_p)| below this counts as an equilibrium pitch (theta_p = k pi).
EQUILIBRIUM_TOL = 1e-9


def as_model(params_or_model=None) -> CmdModel:
    """A `CmdModel` from a `CmdParameters`, a `CmdModel` or None (prototype)."""
    if isinstance(params_or_model, CmdModel):
        return params_or_model
    if params_or_model is None or isinstance(params_or_model, CmdParameters):
        return CmdModel(params_or_model)
    raise TypeError(
        f"params: expected CmdParameters or CmdModel, got {type(params_or_model).__name__}")


def state_derivative_generic(model: CmdModel, x, tau) -> np.ndarray:
    """``x_dot`` (8,) for any Drake scalar type (float, AutoDiffXd, Expression).

    The first four rows are the kinematics of (3.2.45),
    ``(vx cos phi - vy sin phi, vx sin phi + vy cos phi, dphi, dtheta_p)``; the
    last four are `CmdModel.forward_dynamics_generic` (3.2.36).  Only
    ``pydrake.math`` functions are used, so derivatives propagate.

    Parameters
    ----------
    model : CmdModel
    x : (8,) array of any scalar type
    tau : (n_w,) array of any scalar type
    """
    from pydrake.math import cos, sin
    x = np.asarray(x)
    phi = x[2]
    c, s = cos(phi), sin(phi)
    kin = np.array([c * x[4] - s * x[5], s * x[4] + c * x[5], x[6], x[7]], dtype=object)
    dv = model.forward_dynamics_generic(x[:4], x[4:8], tau)
    return np.concatenate([kin, np.asarray(dv, dtype=object)])


def autodiff_jacobian(fun, z) -> tuple[np.ndarray, np.ndarray]:
    """Value and exact Jacobian of ``fun`` at the float vector ``z``.

    ``fun`` maps an object array of AutoDiffXd (seeded with the identity, so
    derivative k is d/dz_k) to an array of AutoDiffXd or floats; float entries
    (constants) get a zero Jacobian row.

    Returns
    -------
    value : (m,) ndarray
    jacobian : (m, len(z)) ndarray
    """
    from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
    z = np.asarray(z, dtype=float).ravel()
    n = z.size
    out = np.asarray(fun(InitializeAutoDiff(z).ravel()), dtype=object).ravel()
    value = np.empty(out.size)
    jac = np.zeros((out.size, n))
    for i, e in enumerate(out):
        if isinstance(e, AutoDiffXd):
            value[i] = e.value()
            d = e.derivatives()
            if d.size:  # an empty derivative vector is a constant
                jac[i] = d
        else:
            value[i] = float(e)
    return value, jac


def equilibrium_state(theta_p: float = 0.0, x: float = 0.0, y: float = 0.0,
                      phi: float = 0.0) -> np.ndarray:
    """An equilibrium of (3.2.42): ``[x, y, phi, theta_p, 0, 0, 0, 0]``.

    Raises
    ------
    DomainError
        If ``theta_p`` is not a multiple of pi (the pendulum would fall).
    """
    for name, value in dict(theta_p=theta_p, x=x, y=y, phi=phi).items():
        check_number(name, value, error=DomainError)
    if abs(math.sin(theta_p)) > EQUILIBRIUM_TOL:
        raise DomainError(
            f"theta_p: {theta_p!r} rad is not an equilibrium; the equilibria (3.2.42) have "
            f"theta_p = k pi (0 upright, pi hanging)")
    return np.array([x, y, phi, theta_p, 0.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Linearization:
    """``delta x_dot = A delta x + B delta tau = A delta x + B_u delta u``  (3.2.43).

    Attributes
    ----------
    A : (8, 8) ndarray
        ``d x_dot / d x``.
    B : (8, n_w) ndarray
        ``d x_dot / d tau`` (wheel torques).
    B_u : (8, 3) ndarray
        ``d x_dot / d u`` for the reduced input ``u = Lambda tau`` (3.2.28),
        i.e. ``[0; M^-1 B_hat]``.
    x0 : (8,) ndarray
        The linearisation state.
    tau0 : (n_w,) ndarray
        The linearisation torques.
    """

    A: np.ndarray
    B: np.ndarray
    B_u: np.ndarray
    x0: np.ndarray
    tau0: np.ndarray

    @property
    def theta_p(self) -> float:
        return float(self.x0[3])


def linearize_at(params_or_model, x0, tau0=None) -> Linearization:
    """Exact Jacobians of ``x_dot = f(x, tau)`` at any state and input.

    Parameters
    ----------
    params_or_model : CmdParameters, CmdModel or None (prototype)
    x0 : (8,) array_like
        State ``[p, v]``.
    tau0 : (n_w,) array_like, optional
        Wheel torques (default zero).

    Returns
    -------
    Linearization
        ``A`` and ``B`` from one AutoDiff pass over ``(x, tau)``; ``B_u`` from a
        pass over ``u`` with ``tau = tau0 + Lambda^+ (u - Lambda tau0)``.
    """
    model = as_model(params_or_model)
    n_w = model.n_w
    x0 = np.asarray(x0, dtype=float).ravel()
    if x0.shape != (8,) or not np.all(np.isfinite(x0)):
        raise DomainError(f"x0: must be 8 finite numbers [p, v], got shape {x0.shape}")
    tau0 = np.zeros(n_w) if tau0 is None else np.asarray(tau0, dtype=float).ravel()
    if tau0.shape != (n_w,) or not np.all(np.isfinite(tau0)):
        raise DomainError(f"tau0: must be {n_w} finite wheel torques, got shape {tau0.shape}")

    def f_xtau(z):
        return state_derivative_generic(model, z[:8], z[8:])

    _, J = autodiff_jacobian(f_xtau, np.concatenate([x0, tau0]))
    A, B = J[:, :8], J[:, 8:]

    Lp = model.Lambda_pinv
    u0 = model.Lambda @ tau0
    tau_base = tau0 - Lp @ u0

    def f_u(u):
        return state_derivative_generic(model, x0, tau_base + Lp @ u)

    _, B_u = autodiff_jacobian(f_u, u0)
    return Linearization(A=A, B=B, B_u=B_u, x0=x0.copy(), tau0=tau0.copy())


def linearize(params_or_model=None, theta_p: float = 0.0, *, x: float = 0.0, y: float = 0.0,
              phi: float = 0.0) -> Linearization:
    """Linearise about the equilibrium (3.2.42) with pitch ``theta_p``.

    Parameters
    ----------
    params_or_model : CmdParameters, CmdModel or None (prototype)
    theta_p : float
        0 (upright, the default) or pi (hanging); any multiple of pi.
    x, y, phi : float
        The (arbitrary) planar pose of the equilibrium.

    Raises
    ------
    DomainError
        If ``theta_p`` is not a multiple of pi.
    """
    return linearize_at(params_or_model, equilibrium_state(theta_p, x, y, phi))
