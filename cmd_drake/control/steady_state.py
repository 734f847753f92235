"""The steady-state lean of the partially linearised CMD (thesis 5.3.2-5.3.13).

Under the feedback (5.1.4) the lateral acceleration (5.3.2) is, as a function
of the lean angle with the rest of the state and the input fixed,

    dvy(theta_p) = N(theta_p) / D(theta_p)

with ``N = -e^T (M dv0 + C v + G - F v)``, ``D = e^T M e_vy``,
``e = (0, -r_w, 0, 1)`` and ``dv0 = (w1, 0, w2, w3)``
(`PartialFeedbackLinearization.lean_coefficients`).  Both are trigonometric
polynomials in the basis ``(1, cos, sin, sin^2, sin cos)``, and ``D < 0`` (it
does not vanish) for ``|theta_p|`` below the singular lean.  So

    f(theta_p) = dvy(theta_p) - dvy_target = 0   <=>   G(theta_p) = N - dvy_target D = 0

and G is again such a polynomial.  The thesis (5.3.3-5.3.8) argues with the
intermediate value theorem over ``|theta_p| <= pi/2`` (the existence condition
(5.3.6): f changes sign between the ends; beyond pi/2 the CoM would have to
pass through the ground) and with the monotonicity of f (5.3.7).  Here both
are checked exactly, not by sampling: the critical points of G are the real
roots of a quartic in ``t = tan(theta_p / 2)``, G is monotone between them, and
each monotone piece holds at most one root, found by Brent's method.

``f_dvy,ss`` (5.3.2 at ``dtheta_p = 0``, ``w3 = 0``) and its inverse give the
lean ``theta_p,ss = f^-1_dvy,ss(0)`` of a steady velocity, and the set A_ss of
velocities (vx, vy, dphi) that have one (Fig 5.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy.optimize import brentq

from cmd_drake.errors import DomainError

DEFAULT_BOUND = 0.5 * math.pi

# (1 + t^2)^2 d/dtheta of (cos, sin, sin^2, sin cos) as polynomials in t = tan(theta/2),
# ascending powers; the constant basis function has no derivative.
_DERIV_POLYS = np.array([
    [0.0, -2.0, 0.0, -2.0, 0.0],   # -sin           * (1+t^2)^2
    [1.0, 0.0, 0.0, 0.0, -1.0],    # cos            * (1+t^2)^2
    [0.0, 4.0, 0.0, -4.0, 0.0],    # 2 sin cos      * (1+t^2)^2
    [1.0, 0.0, -6.0, 0.0, 1.0],    # cos^2 - sin^2  * (1+t^2)^2
])


def _trig_eval(c, theta):
    s, co = math.sin(theta), math.cos(theta)
    return c[0] + c[1] * co + c[2] * s + c[3] * s * s + c[4] * s * co


def check_lean_bound(pfl, bound):
    """The lean interval's half-width ``bound`` (None: `DEFAULT_BOUND`) as a float;
    `DomainError` unless it lies in ``(0, pfl.max_lean)``."""
    bound = DEFAULT_BOUND if bound is None else float(bound)
    if not (0.0 < bound < pfl.max_lean):
        raise DomainError(
            f"bound: the lean interval half-width must lie in (0, {pfl.max_lean:.6g}) rad "
            f"(below the PFL singularity), got {bound!r}")
    return bound


def _as_w(w3):
    """A scalar w3 means w = (0, 0, w3); a 3-vector is the whole w."""
    w = np.asarray(w3, dtype=float)
    if w.shape == ():
        return np.array([0.0, 0.0, float(w)])
    if w.shape != (3,):
        raise DomainError(f"w3: expected a scalar w3 or the 3-vector w, got shape {w.shape}")
    return w


def _check_x(pfl, x):
    x = np.array(x, dtype=float)
    if x.shape != (8,):
        raise DomainError(f"x: expected the 8-vector state, got shape {x.shape}")
    x_chk = x.copy()
    x_chk[3] = 0.0  # theta_p is the unknown here
    pfl.check_state(x_chk)
    return x


def critical_points(c, bound):
    """Zeros of d/dtheta (c . b(theta)) in (-bound, bound), sorted (bound < pi)."""
    poly = np.einsum("k,kj->j", np.asarray(c[1:], dtype=float), _DERIV_POLYS)
    scale = np.max(np.abs(poly))
    if scale == 0.0:
        return np.zeros(0)
    poly = np.where(np.abs(poly) < 1e-14 * scale, 0.0, poly)
    poly = npoly.polytrim(poly)
    if len(poly) < 2:
        return np.zeros(0)
    t = npoly.polyroots(poly)
    t = t[np.abs(t.imag) <= 1e-9 * (1.0 + np.abs(t))].real
    theta = 2.0 * np.arctan(t)
    return np.sort(theta[np.abs(theta) < bound])


def trig_roots(c, bound):
    """All roots of c . b(theta) in [-bound, bound] (exact bracketing, see module notes)."""
    c = np.asarray(c, dtype=float)
    edges = np.concatenate([[-bound], critical_points(c, bound), [bound]])
    vals = [_trig_eval(c, t) for t in edges]
    roots = []
    for a, b, ga, gb in zip(edges[:-1], edges[1:], vals[:-1], vals[1:]):
        if ga == 0.0:
            roots.append(a)
        elif ga * gb < 0.0:
            roots.append(brentq(lambda t: _trig_eval(c, t), a, b, xtol=1e-15, rtol=1e-15))
    if vals[-1] == 0.0:
        roots.append(edges[-1])
    out = []
    for r in roots:
        if not out or abs(r - out[-1]) > 1e-12:
            out.append(r)
    return np.array(out)


def lean_function_coefficients(pfl, x, w3, dvy):
    """Coefficients of G(theta_p) = N - dvy D (module notes); same roots as f."""
    c_n, c_d = pfl.lean_coefficients(x, _as_w(w3))
    return c_n - float(dvy) * c_d


def existence_condition(pfl, x, w3, dvy, bound=None):
    """The existence condition (5.3.6): f changes sign over ``[-bound, bound]``.

    Returns
    -------
    holds : bool
    f_lo, f_hi : float
        ``f = dvy(theta_p) - dvy_target`` at ``theta_p = -bound`` and ``+bound``.
    """
    bound = check_lean_bound(pfl, bound)
    x = _check_x(pfl, x)
    c_n, c_d = pfl.lean_coefficients(x, _as_w(w3))
    f = [_trig_eval(c_n, t) / _trig_eval(c_d, t) - float(dvy) for t in (-bound, bound)]
    return bool(f[0] * f[1] <= 0.0), f[0], f[1]


def lean_roots(pfl, x, w3, dvy, bound=None):
    """Every theta_p in ``[-bound, bound]`` with dvy(x, w) = dvy (sorted)."""
    bound = check_lean_bound(pfl, bound)
    x = _check_x(pfl, x)
    return trig_roots(lean_function_coefficients(pfl, x, w3, dvy), bound)


def lean_for(pfl, x, w3, dvy, bound=None):
    """theta_p = f^-1_dvy(x, w3, dvy) (5.3.3), the lean that gives lateral acceleration dvy.

    Parameters
    ----------
    pfl : PartialFeedbackLinearization
    x : (8,) state; its theta_p entry is ignored (it is the unknown).
    w3 : float or (3,)
        ``ddtheta_p``; a 3-vector is the whole w (w1, w2 matter only for layouts
        with ``g~16, g~26 != 0``).
    dvy : float
        The desired lateral acceleration (m/s^2).
    bound : float, optional
        Search ``|theta_p| <= bound`` (default pi/2, the thesis' interval).

    Raises
    ------
    DomainError
        When no lean in the interval gives dvy (the existence condition (5.3.6)
        fails), or when several do (f is not monotone there, 5.3.7).
    """
    bound = check_lean_bound(pfl, bound)
    if not math.isfinite(float(dvy)):
        raise DomainError(f"dvy: must be finite, got {dvy!r}")
    roots = lean_roots(pfl, x, w3, dvy, bound)
    if len(roots) == 1:
        return float(roots[0])
    if len(roots) == 0:
        holds, f_lo, f_hi = existence_condition(pfl, x, w3, dvy, bound)
        raise DomainError(
            f"dvy: no lean |theta_p| <= {bound:.4g} rad gives dvy = {float(dvy):.6g} m/s^2 at this "
            f"state (existence condition 5.3.6 fails: dvy - target = {f_lo:.4g} at -{bound:.4g} "
            f"rad and {f_hi:.4g} at +{bound:.4g} rad have the same sign)")
    raise DomainError(
        f"dvy: the lean for dvy = {float(dvy):.6g} m/s^2 is not unique in |theta_p| <= "
        f"{bound:.4g} rad (roots {np.round(roots, 6).tolist()}; dvy is not monotone in theta_p "
        f"there, 5.3.7)")


def steady_lean(pfl, x, dvy=0.0, bound=None):
    """theta_p,ss = f^-1_dvy,ss(dvy): the lean with dvy_ss = dvy at (vx, vy, dphi) of x.

    ``f_dvy,ss`` is (5.3.2) at ``dtheta_p = 0`` and ``w = 0``; dvy = 0 gives the
    lean of a steady body velocity (5.3.12), dvy = -vx dphi the one of a
    steady inertial velocity (5.4).
    """
    x = np.array(x, dtype=float)
    if x.shape == (8,):
        x[7] = 0.0
    return lean_for(pfl, x, np.zeros(3), dvy, bound)


def steady_lean_rate(pfl, x, w, theta_ss=None, dvy_rate=0.0, bound=None):
    """d theta_p,ss / dt (5.3.13): the drift of the steady-state lean.

    From ``d/dt f_dvy,ss(theta_ss, vx, vy, dphi) = 0`` with ``dvx = w1``,
    ``ddphi = w2`` and ``dvy = dvy_rate`` (Appendix B lines 622-627 substitute
    w1, w2 for the velocity derivatives):

        dtheta_ss = -(df/dvx w1 + df/ddphi w2 + df/dvy dvy_rate) / (df/dtheta_p)

    evaluated at ``theta_p = theta_ss`` (default `steady_lean` (x, 0)).
    ``f_dvy,ss`` is a quadratic polynomial in the velocities, so the central
    differences of step 1 used for ``df/dv`` are exact up to rounding.
    """
    x = np.array(x, dtype=float)
    w = pfl.check_input(w)
    if theta_ss is None:
        theta_ss = steady_lean(pfl, x, 0.0, bound)
    xs = x.copy()
    xs[3] = float(theta_ss)
    xs[7] = 0.0
    pfl.check_state(xs)
    zero = np.zeros(3)

    def fss(dx):
        xx = xs.copy()
        xx[4:7] += dx
        return pfl.lateral_acceleration(xx, zero)

    grad = np.array([(fss(e) - fss(-e)) / 2.0 for e in np.eye(3)])  # vx, vy, dphi
    dth = pfl.dvy_dtheta(xs, zero)
    return float(-(grad[0] * w[0] + grad[1] * float(dvy_rate) + grad[2] * w[1]) / dth)


# ---------------------------------------------------------------------- A_ss
def _row_coefficients(pfl, dphi, vy):
    """c(vx) = a + b vx + q vx^2 of G for x = (0,0,0,*, vx, vy, dphi, 0), w = 0, dvy = 0."""
    cs = []
    for vx in (-1.0, 0.0, 1.0):
        x = np.array([0.0, 0.0, 0.0, 0.0, vx, vy, dphi, 0.0])
        cs.append(lean_function_coefficients(pfl, x, np.zeros(3), 0.0))
    cm, c0, cp = cs
    return c0, 0.5 * (cp - cm), 0.5 * (cp + cm) - c0


@dataclass(frozen=True)
class SteadyVelocitySet:
    """A cross-section of A_ss on a (dphi, vx) grid at fixed vy (Fig 5.3).

    ``n_roots[j, k]`` counts the steady leans ``|theta_p| <= bound`` of
    ``(vx[k], vy, dphi[j])``; ``theta_ss`` is the one nearest 0 (NaN if none).
    """
    vx: np.ndarray
    dphi: np.ndarray
    vy: float
    bound: float
    n_roots: np.ndarray
    theta_ss: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """True where (vx, vy, dphi) is in A_ss (a steady lean exists)."""
        return self.n_roots > 0

    @property
    def unique(self) -> np.ndarray:
        """True where the steady lean exists and is unique (f^-1 well defined)."""
        return self.n_roots == 1


def steady_velocity_set(pfl, vx, dphi, vy=0.0, bound=None) -> SteadyVelocitySet:
    """The set A_ss of reachable steady velocities on a grid (Fig 5.3).

    ``(vx, vy, dphi)`` is in A_ss when ``f_dvy,ss = 0`` has a solution
    ``|theta_p| <= bound`` (dtheta_p = 0, w = 0).  Every solution is found
    exactly by `trig_roots`, so points where the sign test (5.3.6) fails but an
    even number of roots exists are included (and flagged non-unique).

    Parameters
    ----------
    vx, dphi : 1-D arrays of grid values (m/s, rad/s)
    vy : float

    Returns
    -------
    SteadyVelocitySet
        ``n_roots`` and ``theta_ss`` shaped (len(dphi), len(vx)).
    """
    bound = check_lean_bound(pfl, bound)
    vx = np.atleast_1d(np.asarray(vx, dtype=float))
    dphi = np.atleast_1d(np.asarray(dphi, dtype=float))
    n_roots = np.zeros((len(dphi), len(vx)), dtype=int)
    theta = np.full(n_roots.shape, np.nan)
    for j, r in enumerate(dphi):
        a, b, q = _row_coefficients(pfl, float(r), float(vy))
        for k, v in enumerate(vx):
            roots = trig_roots(a + b * v + q * v * v, bound)
            n_roots[j, k] = len(roots)
            if len(roots):
                theta[j, k] = roots[np.argmin(np.abs(roots))]
    return SteadyVelocitySet(vx, dphi, float(vy), bound, n_roots, theta)


def steady_velocity_boundary(pfl, dphi, vy=0.0, bound=None):
    """The vx-extent of A_ss by the existence condition (5.3.6), exactly.

    For each dphi, the interval ``vx_lo < vx < vx_hi`` around vx = 0 where
    ``f_dvy,ss`` changes sign over ``[-bound, bound]``: its ends are roots of
    ``G(+-bound; vx)``, a polynomial of degree <= 2 in vx.  ``+-inf`` where the
    condition holds for every vx in that direction, NaN when vx = 0 itself is
    outside.

    Returns
    -------
    vx_lo, vx_hi : ndarrays shaped like dphi
    """
    bound = check_lean_bound(pfl, bound)
    dphi = np.atleast_1d(np.asarray(dphi, dtype=float))
    lo = np.full(dphi.shape, np.nan)
    hi = np.full(dphi.shape, np.nan)
    b_lo = np.array([_trig_basis_scalar(-bound)]).ravel()
    b_hi = np.array([_trig_basis_scalar(bound)]).ravel()
    for j, r in enumerate(dphi):
        a, b, q = _row_coefficients(pfl, float(r), float(vy))
        ends = []
        for basis in (b_lo, b_hi):
            poly = np.array([a @ basis, b @ basis, q @ basis])  # ascending in vx
            ends.append(poly)
        g0 = [npoly.polyval(0.0, p) for p in ends]
        if g0[0] * g0[1] > 0.0:
            continue
        cand = []
        for p in ends:
            s = np.max(np.abs(p))
            p = npoly.polytrim(np.where(np.abs(p) < 1e-13 * s, 0.0, p))
            if len(p) >= 2:
                rts = npoly.polyroots(p)
                cand.extend(rts[np.abs(rts.imag) < 1e-12].real)
        cand = np.array(cand)
        neg, pos = cand[cand < 0.0], cand[cand > 0.0]
        lo[j] = neg.max() if len(neg) else -np.inf
        hi[j] = pos.min() if len(pos) else np.inf
    return lo, hi


def _trig_basis_scalar(theta):
    s, c = math.sin(theta), math.cos(theta)
    return (1.0, c, s, s * s, s * c)
