"""The approximately differentially flat model of the CMD (thesis 7.1).

Flat outputs (7.1.2)::

    S1 = x - lam theta_p sin(phi),   S2 = y + lam theta_p cos(phi),   S3 = phi

i.e. ``(x, y) = (S1, S2) + lam theta_p R(phi) (0, -1)``.  In the body frame
(``sigma = R(phi)^T S'``, ``rho = R(phi)^T S''``, ``S = (S1, S2)``)::

    vx = sigma_x + lam theta_p dphi,     vy = sigma_y - lam dtheta_p
    dvx = rho_x + dphi sigma_y + lam (dtheta_p dphi + theta_p ddphi)
    dvy = rho_y - dphi sigma_x - lam ddtheta_p                       (7.1.3-4)

The unactuated row of (7.1.1) is ``E = h_4 - r_w h_2 = 0`` with
``h = M dv + C v + G - F v`` (the row the wheel torques cannot reach, since
``B = B_hat Lambda``; `CmdModel.inverse_dynamics` returns it as the residual).
Its first-order expansion in ``(theta_p, dtheta_p, ddtheta_p)`` about zero is
(7.1.5)::

    E ~= c0 + c1 theta_p + b_theta dtheta_p + d_theta ddtheta_p

``lam`` is chosen so that ``d_theta = 0`` (7.1.5-6: ``lam = -g/d`` in the
thesis' letters; here, 0-based, ``lam = (M[3,3] - r_w M[1,3]) / (M[3,1] - r_w
M[1,1])`` at ``theta_p = 0``: -0.175110332882681 m for the prototype, the
oracle's value).  As in the thesis the ``dtheta_p`` terms (``-b lam dtheta_p``,
which vanishes without rolling friction, and for asymmetric layouts
``lam dtheta_p dphi`` terms) and the centripetal ``theta_p dtheta_p^2`` term are
dropped, which leaves the algebraic (7.1.6)::

    theta_p = -c0 / c1

with, for a general layout (0-based indices; ``m h = m_p h_p = -M[1,3]``,
``m_t`` the total mass, ``J_s = dM[2,2] / d(sin^2 theta_p)``,
``f = r_w F[1] - F[3]`` (rows of F), ``d = m h + r_w M[1,1]``, every M at
``theta_p = 0``)::

    c0 = -d (rho_y - dphi sigma_x) - r_w M[1,0] (rho_x + dphi sigma_y) - r_w M[1,2] ddphi
         - (m h + r_w m_t) sigma_x dphi + f[0] sigma_x + f[1] sigma_y + f[2] dphi
    c1 = -m g h - (J_s + r_w m h + lam (m h + r_w m_t)) dphi^2
         + f[0] lam dphi - r_w M[1,0] lam ddphi

``c0`` is exactly the full model's unactuated residual at ``theta_p = 0`` and
``c1`` its ``theta_p``-derivative (tested against `CmdModel` for n_w = 3, 4, 5).
For the symmetric prototype (``M[1,0] = M[1,2] = f[0] = f[2] = 0``) this is the
thesis' (7.1.6) with ``a = m g h``, ``b = -f[1] = n_w k_rw / r_w``,
``d = m h + r_w M[1,1]``, ``e = J_s + r_w m h``, ``f = m h + r_w m_t``,
``g = M[3,3] + r_w m h``, ``h = r_w (M[1,1] - m_t)``.  ``c1`` vanishes at the
singular yaw rate ``|dphi| = sqrt(-a / (e - f g / d))``: 23.53 rad/s with the
code's parameters (the thesis prints 23.8; 23.87 with ``h_cm = 0.072`` m).
For asymmetric layouts the two roots differ in magnitude (`singular_yaw_rates`).
(Equation numbers 7.1.2-5 are reconstructed: the extracted text lost them.)

Derivatives of ``theta_p`` (needed for ``v`` and ``dv``) are computed exactly by
truncated Taylor-series arithmetic on the flat outputs' derivatives, which is
why S1, S2 must be C^4 and S3 C^3.  The torques are least-norm on the full
model ``h = M dv + C v + G - F v``: ``B^+ h`` by default (the author's code and
the oracle), or ``Lambda^+ h[:3]`` as `CmdModel.inverse_dynamics`
(``torques="lambda"``).
"""

from __future__ import annotations

import math

import numpy as np

from cmd_drake.errors import DomainError
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters

__all__ = ["FlatModel"]


# ---------------------------------------------------------------- Taylor series
# A series is an array (..., K + 1) of normalised Taylor coefficients
# a_k = f^(k) / k!, so products are Cauchy products.

def _mul(a, b):
    K = a.shape[-1]
    out = np.zeros(np.broadcast_shapes(a.shape, b.shape))
    for k in range(K):
        out[..., k] = np.sum(a[..., :k + 1] * b[..., k::-1], axis=-1)
    return out


def _div(a, b):
    K = a.shape[-1]
    q = np.zeros(np.broadcast_shapes(a.shape, b.shape))
    for k in range(K):
        acc = a[..., k] - (np.sum(b[..., 1:k + 1] * q[..., k - 1::-1], axis=-1) if k else 0.0)
        q[..., k] = acc / b[..., 0]
    return q


def _sincos(u):
    K = u.shape[-1]
    s = np.zeros(u.shape)
    c = np.zeros(u.shape)
    s[..., 0], c[..., 0] = np.sin(u[..., 0]), np.cos(u[..., 0])
    for k in range(1, K):
        j = np.arange(1, k + 1)
        ju = j * u[..., 1:k + 1]
        s[..., k] = np.sum(ju * c[..., k - 1::-1], axis=-1) / k
        c[..., k] = -np.sum(ju * s[..., k - 1::-1], axis=-1) / k
    return s, c


def _deriv(a):
    K = a.shape[-1]
    return a[..., 1:] * np.arange(1, K)


def _to_series(derivs, K):
    """(K, N) derivatives -> (N, K) normalised coefficients."""
    fact = np.array([math.factorial(k) for k in range(K)], dtype=float)
    return np.moveaxis(derivs, 0, -1) / fact


def _to_derivs(series):
    """(N, K) normalised coefficients -> (K, N) derivatives."""
    K = series.shape[-1]
    fact = np.array([math.factorial(k) for k in range(K)], dtype=float)
    return np.moveaxis(series * fact, -1, 0)


class FlatModel:
    """The flat map of (7.1.2-6) for a CMD with ``n_w >= 3`` wheels.

    Parameters
    ----------
    params : CmdParameters, optional
        Robot parameters (default: the prototype).
    singularity_margin : float
        Relative margin to the yaw-rate singularity: a sample is refused when
        the denominator ``c1`` of (7.1.6) falls below ``1 - (1 - margin)^2``
        of its value at rest, i.e. (for symmetric layouts) when
        ``|dS3| >= (1 - margin) * singular_yaw_rate()``.  Default 0.1.

    Attributes
    ----------
    lam : float
        The lambda of (7.1.2) that cancels ``ddtheta_p`` (m).
    model : CmdModel
        The full model used for the torques.
    """

    def __init__(self, params: CmdParameters | None = None, singularity_margin: float = 0.1,
                 torques: str = "code"):
        if torques not in ("code", "lambda"):
            raise DomainError(f"torques: must be 'code' or 'lambda', got {torques!r}")
        self.torques = torques
        if not (isinstance(singularity_margin, (int, float)) and 0.0 <= singularity_margin < 1.0):
            raise DomainError(
                f"singularity_margin: must be in [0, 1), got {singularity_margin!r}")
        self.model = CmdModel(params)
        self.params = self.model.params
        self.singularity_margin = float(singularity_margin)
        self._B_pinv = np.linalg.pinv(self.model.B)
        m, P = self.model, self.params
        r_w = P.r_w
        M0 = m.mass_matrix([0.0, 0.0, 0.0, 0.0])
        M90 = m.mass_matrix([0.0, 0.0, 0.0, math.pi / 2])
        self._mh = -M0[1, 3]                                  # m_p h_p
        self._m_t = M0[1, 1] - m.M_spin[1, 1]                 # total mass
        self._J_s = M90[2, 2] - M0[2, 2]                      # yaw inertia ~ sin^2
        self._mgh = -m.gravity([0.0, 0.0, 0.0, math.pi / 2])[3]
        self._M10, self._M11, self._M12 = M0[1, 0], M0[1, 1], M0[1, 2]
        self.lam = float((M0[3, 3] - r_w * M0[1, 3]) / (M0[3, 1] - r_w * M0[1, 1]))
        self._d = self._mh + r_w * self._M11
        self._f = r_w * m.F[1] - m.F[3]                       # friction row of E
        lam = self.lam
        # c1 = q0 + q1 dphi + q2 dphi^2 + q3 ddphi
        self._q0 = -self._mgh
        self._q1 = self._f[0] * lam
        self._q2 = -(self._J_s + r_w * self._mh + lam * (self._mh + r_w * self._m_t))
        self._q3 = -r_w * self._M10 * lam

    # ------------------------------------------------------------ singularity
    def singular_yaw_rates(self):
        """Both roots (negative, positive) of ``c1(dphi) = 0`` at ``ddphi = 0``.

        Returns ``(-inf, inf)`` if there is no real root.
        """
        q0, q1, q2 = self._q0, self._q1, self._q2
        if q2 == 0.0:
            return (-math.inf, math.inf) if q1 == 0.0 else tuple(sorted([-q0 / q1, math.inf]))
        disc = q1 * q1 - 4.0 * q2 * q0
        if disc < 0:
            return (-math.inf, math.inf)
        r = sorted([(-q1 - math.sqrt(disc)) / (2 * q2), (-q1 + math.sqrt(disc)) / (2 * q2)])
        return (r[0], r[1])

    def singular_yaw_rate(self) -> float:
        """The smallest ``|dS3|`` (rad/s) at which (7.1.6) diverges (at zero yaw
        acceleration).  23.53 rad/s for the prototype (thesis: 23.8)."""
        return float(min(abs(r) for r in self.singular_yaw_rates()))

    def denominator_ratio(self, dphi, ddphi=0.0):
        """``c1 / c1(rest)`` of (7.1.6): 1 at rest, 0 at the singularity."""
        dphi = np.asarray(dphi, dtype=float)
        c1 = self._q0 + self._q1 * dphi + self._q2 * dphi ** 2 + self._q3 * np.asarray(ddphi)
        return c1 / self._q0

    # ------------------------------------------------------------ flat outputs
    def flat_outputs(self, p):
        """(S1, S2, S3) of a pose ``p = (x, y, phi, theta_p)`` (7.1.2); ``p`` may be (N, 4)."""
        p = np.asarray(p, dtype=float)
        x, y, phi, th = (p[..., i] for i in range(4))
        return np.stack([x - self.lam * th * np.sin(phi), y + self.lam * th * np.cos(phi), phi],
                        axis=-1)

    # ------------------------------------------------------------ the jet
    @staticmethod
    def _stack(S, n, name):
        S = [np.asarray(s, dtype=float) for s in S]
        if len(S) == 0:
            raise DomainError(f"{name}: needs at least the value (the sequence [S, S', ...])")
        shape = np.broadcast_shapes(*(s.shape for s in S))
        if len(shape) > 1:
            raise DomainError(f"{name}: each derivative must be a scalar or a 1-D array of "
                              f"samples, got shape {shape}")
        out = np.zeros((n,) + shape)
        for k, s in enumerate(S[:n]):
            out[k] = s
        if not np.all(np.isfinite(out)):
            raise DomainError(f"{name}: contains NaN or inf")
        return out

    def _series(self, S1, S2, S3, K):
        """Taylor series (K coefficients) of the quantities of (7.1.3-6)."""
        s1 = self._stack(S1, K + 2, "S1")
        s2 = self._stack(S2, K + 2, "S2")
        s3 = self._stack(S3, K + 2, "S3")
        scalar = s1.ndim == 1 and s2.ndim == 1 and s3.ndim == 1
        N = np.broadcast_shapes(s1.shape[1:], s2.shape[1:], s3.shape[1:])
        s1, s2, s3 = (np.broadcast_to(a.reshape(a.shape + (1,) * (len(N) + 1 - a.ndim)),
                                      (K + 2,) + N) for a in (s1, s2, s3))
        S1s, S2s, phs = _to_series(s1, K + 2), _to_series(s2, K + 2), _to_series(s3, K + 2)
        sn, cs = _sincos(phs[..., :K])
        dS1, dS2 = _deriv(S1s), _deriv(S2s)
        dS1, ddS1 = dS1[..., :K], _deriv(dS1)[..., :K]
        dS2, ddS2 = dS2[..., :K], _deriv(dS2)[..., :K]
        dph = _deriv(phs)[..., :K]
        ddph = _deriv(_deriv(phs))[..., :K]
        sig_x = _mul(cs, dS1) + _mul(sn, dS2)
        sig_y = _mul(cs, dS2) - _mul(sn, dS1)
        rho_x = _mul(cs, ddS1) + _mul(sn, ddS2)
        rho_y = _mul(cs, ddS2) - _mul(sn, ddS1)
        r_w, f = self.params.r_w, self._f
        c0 = (-self._d * (rho_y - _mul(dph, sig_x))
              - r_w * self._M10 * (rho_x + _mul(dph, sig_y)) - r_w * self._M12 * ddph
              - (self._mh + r_w * self._m_t) * _mul(sig_x, dph)
              + f[0] * sig_x + f[1] * sig_y + f[2] * dph)
        c1 = self._q2 * _mul(dph, dph) + self._q1 * dph + self._q3 * ddph
        c1[..., 0] += self._q0
        return dict(c0=c0, c1=c1, scalar=scalar, S1=S1s, S2=S2s, phi=phs, sin=sn, cos=cs,
                    dphi=dph, sig_x=sig_x, sig_y=sig_y, s3=s3)

    def linear_coefficients(self, S1, S2, S3):
        """``(c0, c1)`` of the linearised unactuated row ``E ~= c0 + c1 theta_p``
        (7.1.5) at each sample (N m, N m/rad); ``theta_p = -c0 / c1`` (7.1.6).

        ``c0`` is exactly the full model's unactuated residual at ``theta_p =
        dtheta_p = ddtheta_p = 0`` and ``c1`` its derivative in ``theta_p``.
        """
        z = self._series(S1, S2, S3, 1)
        c0, c1 = z["c0"][..., 0], z["c1"][..., 0]
        return (float(c0), float(c1)) if z["scalar"] else (c0, c1)

    def jet(self, S1, S2, S3, order: int = 1, check: bool = True):
        """Time derivatives of the states along a flat-output jet.

        Parameters
        ----------
        S1, S2, S3 : sequence
            ``[S, S', S'', ...]``; each entry a scalar or an (N,) array of
            samples.  Missing higher derivatives are taken as zero; extra ones are
            ignored.  ``(S1, S2)`` are used to derivative ``order + 3``, S3 to
            ``order + 2`` (``order = 1``: S1, S2 to the 4th, S3 to the 3rd), and
            S3 to ``order + 3`` for asymmetric layouts, where ``ddphi`` enters
            (7.1.6) (``M_21, M_23 != 0``; the symmetric prototype ignores it).
        order : int
            Highest derivative of the body velocity returned.
        check : bool
            Refuse samples near the yaw-rate singularity (`DomainError`).

        Returns
        -------
        dict
            ``x, y, phi, theta_p`` with ``order + 2`` rows (value and derivatives)
            and ``vx, vy, dphi, dtheta_p`` with ``order + 1`` rows; each row (N,)
            (or a scalar for scalar input).  ``vx, vy`` are body-frame.
        """
        if int(order) != order or order < 0:
            raise DomainError(f"order: must be a non-negative integer, got {order!r}")
        K = order + 2                     # degree + 1 of the theta_p series
        z = self._series(S1, S2, S3, K)
        c0, c1, scalar = z["c0"], z["c1"], z["scalar"]
        S1s, S2s, phs, sn, cs, dph = z["S1"], z["S2"], z["phi"], z["sin"], z["cos"], z["dphi"]
        sig_x, sig_y, s3 = z["sig_x"], z["sig_y"], z["s3"]
        lam = self.lam
        if check:
            ratio = c1[..., 0] / self._q0
            limit = 1.0 - (1.0 - self.singularity_margin) ** 2
            bad = ratio <= limit
            if np.any(bad):
                i = int(np.flatnonzero(np.ravel(bad))[0])
                w = float(np.ravel(s3[1])[i])
                raise DomainError(
                    f"S3: yaw rate dS3 = {w:.4g} rad/s at sample {i} is within the margin "
                    f"{self.singularity_margin:g} of the flat model's singular yaw rate "
                    f"{self.singular_yaw_rate():.4g} rad/s (7.1.6)")
        th = -_div(c0, c1)                                      # (7.1.6)
        dth = _deriv(th)
        x = S1s[..., :K] + lam * _mul(th, sn)
        y = S2s[..., :K] - lam * _mul(th, cs)
        vx = sig_x[..., :K - 1] + lam * _mul(th, dph)[..., :K - 1]
        vy = sig_y[..., :K - 1] - lam * dth
        out = dict(x=x, y=y, phi=phs[..., :K], theta_p=th,
                   vx=vx, vy=vy, dphi=dph[..., :K - 1], dtheta_p=dth)
        out = {k: _to_derivs(v) for k, v in out.items()}
        if scalar:
            out = {k: v.reshape(v.shape[0]) for k, v in out.items()}
        return out

    # ------------------------------------------------------------ the state map
    def state_from_flat(self, S1, S2, S3, check: bool = True):
        """States, accelerations and wheel torques from the flat outputs (7.1.2-6).

        Parameters
        ----------
        S1, S2, S3 : sequence
            ``[S, S', S'', ...]`` with S1, S2 to the 4th and S3 to the 3rd
            derivative; each entry a scalar or an (N,) array (one per sample).
        check : bool
            Refuse samples within ``singularity_margin`` of the singular yaw rate.

        Returns
        -------
        p : (4,) or (N, 4) ndarray
            ``(x, y, phi, theta_p)``.
        v : (4,) or (N, 4) ndarray
            ``(vx, vy, dphi, dtheta_p)`` (body frame).
        dv : (4,) or (N, 4) ndarray
            ``(dvx, dvy, ddphi, ddtheta_p)``.
        tau : (n_w,) or (N, n_w) ndarray
            Least-norm wheel torques on the full model, ``h = M dv + C v + G - F v``:
            ``B^+ h`` (``torques="code"``, default) or ``Lambda^+ h_1..3``
            (``torques="lambda"``, as `CmdModel.inverse_dynamics`).

        Raises
        ------
        DomainError
            Non-finite input, or a yaw rate near the singularity.
        """
        j = self.jet(S1, S2, S3, order=1, check=check)
        p = np.stack([j["x"][0], j["y"][0], j["phi"][0], j["theta_p"][0]], axis=-1)
        v = np.stack([j["vx"][0], j["vy"][0], j["dphi"][0], j["dtheta_p"][0]], axis=-1)
        dv = np.stack([j["vx"][1], j["vy"][1], j["dphi"][1], j["dtheta_p"][1]], axis=-1)
        tau, _ = self._inverse(p, v, dv)
        return p, v, dv, tau

    def _inverse(self, p, v, dv):
        """Torques of the chosen allocation and the unactuated residual."""
        m = self.model
        one = p.ndim == 1
        p, v, dv = np.atleast_2d(p), np.atleast_2d(v), np.atleast_2d(dv)
        h = m.generalized_force_residuals(p, v, dv)
        res = h[:, 3] - self.params.r_w * h[:, 1]
        if self.torques == "code":
            tau = h @ self._B_pinv.T
        else:
            tau = h[:, :3] @ m.Lambda_pinv.T
        return (tau[0], float(res[0])) if one else (tau, res)

    def unactuated_residual(self, p, v, dv):
        """The full model's unactuated residual ``h_4 - r_w h_2`` (N m) of (p, v, dv);
        zero when the state trajectory is exactly dynamically feasible."""
        p, v, dv = (np.asarray(a, dtype=float) for a in (p, v, dv))
        return self._inverse(p, v, dv)[1]

    def state_from_trajectory(self, S, times, check: bool = True):
        """`state_from_flat` sampled along a flat-output trajectory.

        Parameters
        ----------
        S : PiecewisePolynomial with 3 rows, or a sequence of three 1-row ones
            ``(S1, S2, S3)`` (e.g. from `cmd_drake.planning.polynomials`).
        times : (N,) array
            Sample times (Drake clamps outside the trajectory's time range).

        Returns
        -------
        p, v, dv, tau : (N, 4), (N, 4), (N, 4), (N, n_w) ndarrays
        """
        times = np.atleast_1d(np.asarray(times, dtype=float))
        parts = [S] if not isinstance(S, (list, tuple)) else list(S)
        rows = []
        for traj in parts:
            vals = derivative_values(traj, times, 4)               # each (rows, N)
            for r in range(traj.rows()):
                rows.append([v[r] for v in vals])
        if len(rows) != 3:
            raise DomainError(f"S: needs 3 flat outputs (S1, S2, S3), got {len(rows)}")
        return self.state_from_flat(rows[0], rows[1], rows[2], check=check)


def derivative_values(traj, times, n: int) -> list:
    """``[traj^(k)(times) for k = 0..n]``, each (rows, N), with Drake's
    conventions: times clamped to the trajectory's range, a break time
    evaluated in the segment that starts there.  A `PiecewisePolynomial` is
    evaluated from its coefficients by Horner's rule for all times at once;
    any other Drake trajectory through ``MakeDerivative`` and ``vector_values``."""
    from pydrake.trajectories import PiecewisePolynomial
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if not isinstance(traj, PiecewisePolynomial) or traj.cols() != 1:
        ders = [traj] + [traj.MakeDerivative(k) for k in range(1, n + 1)]
        return [np.asarray(d.vector_values(times)) for d in ders]
    breaks = np.asarray(traj.get_segment_times(), dtype=float)
    M, R = traj.get_number_of_segments(), traj.rows()
    polys = [[traj.getPolynomial(i, r, 0).GetCoefficients() for r in range(R)] for i in range(M)]
    width = max(len(c) for row in polys for c in row)
    C = np.zeros((M, R, max(width, 1)))
    for i, row in enumerate(polys):
        for r, c in enumerate(row):
            C[i, r, :len(c)] = c
    t = np.clip(times, breaks[0], breaks[-1])
    seg = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, M - 1)
    tau = (t - breaks[seg])[:, None]
    G = C[seg]                                              # (N, R, d + 1)
    out = []
    for _ in range(n + 1):
        if G.shape[2] == 0:
            out.append(np.zeros((R, len(t))))
            continue
        v = G[:, :, -1].copy()
        for m in range(G.shape[2] - 2, -1, -1):
            v *= tau
            v += G[:, :, m]
        out.append(v.T)
        G = G[:, :, 1:] * np.arange(1, G.shape[2])
    return out
