"""Acceleration per wheel torque (thesis 3.3.1-3.3.4) and CoM height (Fig 3.10).

At the upright equilibrium (``p = 0``, ``v = 0``) the dynamics (3.2.34) give
``dv = M(0)^-1 B tau``; row 0 of ``M^-1 B`` is the contribution of each wheel
torque to ``dvx``, row 1 to ``dvy`` (3.3.1).  The thesis' layouts: three wheels
evenly spaced with the middle one under the CoM, ``l = (-d, 0, d)``, and the
prototype's four positions; roller angles ``alpha = a * signs``.

Definitions (the thesis does not state them; docs/api/guide/design.md):

* the *total* acceleration of a layout along ``b_x`` is ``sum_i |(M^-1 B)_0i|``,
  the ``dvx`` reached when every wheel applies a unit torque of the sign that
  adds to it (the 1-norm of the row, "appropriately signed wheel torques of equal
  magnitude");
* the roller angle of maximum acceleration maximises that sum over ``a``;
* the ordering gain compares the two three-wheel orderings, each at its own
  best ``a``; the central-wheel gain is ``|row_0[1]| / |row_0[0]| - 1`` for
  ``[a, -a, a]`` at its best ``a`` (independent of ``a`` in this model).
"""

from __future__ import annotations

import math

import numpy as np

from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters

#: The thesis' orderings (3.3.1-3.3.4): label -> roller-angle signs.
ORDERINGS = {
    "3: a,-a,a": (1, -1, 1),
    "3: a,a,-a": (1, 1, -1),
    "4: a,-a,a,-a": (1, -1, 1, -1),
    "4: a,-a,-a,a": (1, -1, -1, 1),
}

#: Half spacing of the three-wheel layout l = (-d, 0, d): the prototype's outer wheel (m).
THREE_WHEEL_D = 0.105


def layout(signs, a: float, base: CmdParameters | None = None, l=None, **changes) -> CmdParameters:
    """Parameters with roller angles ``a * signs`` (and wheel positions ``l``).

    Parameters
    ----------
    signs : sequence of +-1
        Roller handedness of each wheel.
    a : float
        Roller angle magnitude (rad), in (0, pi/2).
    base : CmdParameters, optional
        Everything else (default: the prototype).
    l : sequence of float, optional
        Wheel positions; default: the prototype's for four wheels, ``(-d, 0, d)``
        with ``d = THREE_WHEEL_D`` for three, evenly spaced over the prototype's
        width otherwise.
    **changes
        Any other `CmdParameters` field.
    """
    base = base if base is not None else CmdParameters.prototype()
    n = len(signs)
    if l is None:
        if n == base.n_w:
            l = list(base.l)
        elif n == 3:
            l = [-THREE_WHEEL_D, 0.0, THREE_WHEEL_D]
        else:
            l = list(np.linspace(-THREE_WHEEL_D, THREE_WHEEL_D, n))
    return base.replace(alpha=[s * a for s in signs], l=list(l), **changes)


def acceleration_matrix(params: CmdParameters, theta_p: float = 0.0) -> np.ndarray:
    """``M(p)^-1 B`` (4 x n_w) at pose ``(0, 0, 0, theta_p)`` (3.3.1)."""
    m = CmdModel(params)
    p = np.array([0.0, 0.0, 0.0, theta_p])
    return np.linalg.solve(m.mass_matrix(p), m.B)


def contributions(signs, angles, base=None, l=None, **changes) -> np.ndarray:
    """Rows of ``M^-1 B`` over roller angles: shape (len(angles), 4, n_w).

    ``[k, 0, i]`` is wheel i's contribution to ``dvx`` per N m at ``angles[k]``
    (Figs 3.2, 3.4), ``[k, 1, i]`` to ``dvy`` (Fig 3.3).
    """
    return np.array([acceleration_matrix(layout(signs, a, base, l, **changes))
                     for a in np.asarray(angles, dtype=float)])


def best_accel_angle(signs, base=None, l=None, row: int = 0, lo_deg=0.5, hi_deg=89.5,
                     **changes) -> float:
    """Roller angle (rad) maximising ``sum_i |(M^-1 B)_row,i|`` (golden-section
    refinement of a 1-degree grid)."""
    def total(a):
        """The row's 1-norm at roller angle ``a``."""
        return float(np.abs(acceleration_matrix(layout(signs, a, base, l, **changes))[row]).sum())
    grid = np.radians(np.arange(lo_deg, hi_deg + 1e-9, 1.0))
    k = int(np.argmax([total(a) for a in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    g = (math.sqrt(5) - 1) / 2
    for _ in range(60):
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if total(x1) > total(x2):
            hi = x2
        else:
            lo = x1
    return 0.5 * (lo + hi)


def total_dvx(signs, a, base=None, l=None, **changes) -> float:
    """``sum_i |(M^-1 B)_0i|`` (m/s^2 per N m) for roller angle ``a``."""
    return float(np.abs(acceleration_matrix(layout(signs, a, base, l, **changes))[0]).sum())


def ordering_dvx_gain_percent(base=None, d=THREE_WHEEL_D, **changes) -> float:
    """How much more total ``dvx`` ``[a, -a, a]`` gives than ``[a, a, -a]``, each
    at its own best roller angle, with ``l = (-d, 0, d)`` (thesis: 3.7 %)."""
    l = [-d, 0.0, d]
    s1, s2 = ORDERINGS["3: a,-a,a"], ORDERINGS["3: a,a,-a"]
    v1 = total_dvx(s1, best_accel_angle(s1, base, l, **changes), base, l, **changes)
    v2 = total_dvx(s2, best_accel_angle(s2, base, l, **changes), base, l, **changes)
    return 100.0 * (v1 / v2 - 1.0)


def central_wheel_gain_percent(base=None, d=THREE_WHEEL_D, a=None, **changes) -> float:
    """How much more ``dvx`` the central wheel of ``[a, -a, a]`` gives than an
    outer one for the same torque (thesis: 6.3 %), at ``a`` (default: the best)."""
    l = [-d, 0.0, d]
    s = ORDERINGS["3: a,-a,a"]
    a = best_accel_angle(s, base, l, **changes) if a is None else a
    row = acceleration_matrix(layout(s, a, base, l, **changes))[0]
    return 100.0 * (abs(row[1]) / abs(row[0]) - 1.0)


def equal_dvx_spread(signs, a, base=None, l=None, **changes) -> float:
    """Relative spread ``(max - min) / max`` of ``|(M^-1 B)_0i|``: zero when
    every wheel contributes equally to ``dvx`` (3.3.4)."""
    row = np.abs(acceleration_matrix(layout(signs, a, base, l, **changes))[0])
    return float((row.max() - row.min()) / row.max())


def dvx_closed_form_4(a, params: CmdParameters) -> float:
    """(3.3.4): each wheel's ``|dvx|`` per N m for ``[a, -a, -a, a]`` with
    symmetric positions, ``r_w sin 2a / (2 (4 I_wx cos^2 a + m_t r_w^2 sin^2 a))``
    with ``m_t = m_p + 4 m_w``."""
    P = params
    m_t = P.m_p + 4 * P.m_w
    s, c = math.sin(a), math.cos(a)
    return P.r_w * math.sin(2 * a) / (2 * (4 * P.I_wx * c * c + m_t * P.r_w ** 2 * s * s))


def dvy_constant_lean(theta_p, h_p, base: CmdParameters | None = None) -> float:
    """``dvy`` that holds a constant lean (``dtheta_p = ddtheta_p = 0``, ``v = 0``,
    ``dvx = ddphi = 0``) for CoM height ``h_p`` with ``I_pbx = 2/3 h_p^2 m_p``
    (Fig 3.10).

    Rows 1 and 3 of (3.2.34) with ``u = Lambda tau`` and ``B = B_hat Lambda``:
    ``M_11 dvy = u_y`` and ``M_31 dvy + G_3 = r_w u_y``, so
    ``dvy = -G_3 / (M_31 - r_w M_11)``.  ``I_pbx`` multiplies only
    ``ddtheta_p = 0`` here, so it does not change the curve.
    """
    base = base if base is not None else CmdParameters.prototype()
    if h_p <= 0:
        return 0.0
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        P = base.replace(h_p=float(h_p), I_pbx=max(2.0 / 3.0 * h_p ** 2 * base.m_p, 1e-12))
    m = CmdModel(P)
    p = np.array([0.0, 0.0, 0.0, float(theta_p)])
    M = m.mass_matrix(p)
    G = m.gravity(p)
    return float(-G[3] / (M[3, 1] - P.r_w * M[1, 1]))
