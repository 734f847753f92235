"""Power to hold a body velocity (thesis 3.3.6-3.3.7, Figs 3.7-3.9).

Holding a constant velocity ``v`` upright needs ``B tau = -F v`` (3.2.34 with
``dv = 0``; ``C v = G = 0`` for a pure translation at ``theta_p = 0``), whose
least-squares torques are ``tau = -B^+ F v``.  The power drawn is the friction
dissipation plus the motors' copper losses:

    P(v) = -v^T F v  +  sum_i R (B^+ F v)_i^2 / K_t^2          (3.3.6) + (3.3.7)

``F`` is the model's friction: by default the author's code's (no roller
self-friction, docs/api/guide/conventions.md, "Where the thesis text and the
author's code disagree", item 1); ``roller_self_friction=True`` in the parameters gives the text's.

Definitions used by `design report` (the thesis does not state them):

* the best roller angle minimises the power averaged over all translation
  directions of a unit body velocity ``v = (cos psi, sin psi, 0, 0)``;
* the equal-power angle minimises the spread ``max_psi P / min_psi P``.
"""

from __future__ import annotations

import math

import numpy as np

from cmd_drake.design.acceleration import layout
from cmd_drake.model.dynamics import CmdModel


def directions(n: int = 360) -> np.ndarray:
    """``n`` unit body velocities ``(cos psi, sin psi, 0, 0)``, psi in [0, 2 pi)."""
    psi = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.stack([np.cos(psi), np.sin(psi), 0 * psi, 0 * psi], axis=1)


def power_terms(params, V, K_t: float | None = None, R: float | None = None):
    """Friction and copper power for each row of ``V`` (body velocities, (k, 4)).

    Returns
    -------
    friction, copper : (k,) ndarrays, W
    """
    m = CmdModel(params)
    K_t = params.motor.torque_constant if K_t is None else K_t
    R = params.motor.terminal_resistance if R is None else R
    V = np.atleast_2d(np.asarray(V, dtype=float))
    FV = V @ m.F.T
    friction = -np.einsum("ki,ki->k", V, FV)
    tau = FV @ np.linalg.pinv(m.B).T
    copper = R * np.sum(tau ** 2, axis=1) / K_t ** 2
    return friction, copper


def power(params, V, K_t=None, R=None) -> np.ndarray:
    """Total power (3.3.6) + (3.3.7) for each row of ``V`` (W)."""
    f, c = power_terms(params, V, K_t, R)
    return f + c


def _refine(fun, grid):
    vals = [fun(a) for a in grid]
    k = int(np.argmin(vals))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    g = (math.sqrt(5) - 1) / 2
    for _ in range(50):
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if fun(x1) < fun(x2):
            hi = x2
        else:
            lo = x1
    return 0.5 * (lo + hi)


def best_power_angle(signs, K_t, R, base=None, l=None, n_dir: int = 72,
                     lo_deg=5.0, hi_deg=85.0, **changes) -> float:
    """Roller angle (rad) minimising the direction-averaged power."""
    V = directions(n_dir)
    return _refine(lambda a: float(np.mean(power(layout(signs, a, base, l, **changes), V, K_t, R))),
                   np.radians(np.arange(lo_deg, hi_deg + 1e-9, 1.0)))


def best_power_angle_along(signs, K_t, R, direction, base=None, l=None, **changes) -> float:
    """Roller angle (rad) minimising the power of one unit body velocity."""
    V = np.atleast_2d(np.asarray(direction, dtype=float))
    return _refine(lambda a: float(power(layout(signs, a, base, l, **changes), V, K_t, R)[0]),
                   np.radians(np.arange(5.0, 85.0 + 1e-9, 1.0)))


def equal_power_angle(signs, K_t, R, base=None, l=None, n_dir: int = 72, **changes) -> float:
    """Roller angle (rad) minimising ``max_psi P / min_psi P`` (1 = a circle)."""
    V = directions(n_dir)

    def spread(a):
        """max / min power over directions at roller angle ``a``."""
        P = power(layout(signs, a, base, l, **changes), V, K_t, R)
        return float(P.max() / P.min())
    return _refine(spread, np.radians(np.arange(5.0, 85.0 + 1e-9, 1.0)))


def power_along(signs, a, K_t, R, direction, base=None, l=None, **changes) -> float:
    """Power (W) to hold the unit body velocity ``direction`` (4,)."""
    return float(power(layout(signs, a, base, l, **changes),
                       np.atleast_2d(direction), K_t, R)[0])
