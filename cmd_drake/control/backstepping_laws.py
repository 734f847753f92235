"""Backstepping control laws of thesis 5.3 and 5.5 as pure functions.

Body-frame velocity (5.3).  The inner loop ``w3 = K_theta_p (theta_pr - theta_p)
- K_dtheta_p dtheta_p`` (not here) drives theta_p to the internal reference
theta_pr; the outer laws integrate ``(w1, w2, theta_pr)``::

    dw1 = -Kw1 w1 + Kv (vxr - vx) (w1_max^2 - w1^2)^2                       (5.3.15)
    dw2 = -Kw2 w2 + Kdphi (dphir - dphi) (w2_max^2 - w2^2)^2                 (5.3.16)
    dtheta_pr = s [ Q / B dtheta_ss - Kr (theta_pr - th_ss) B
                    + Q^2 f_ss(theta_pr) Kv (vyr - vy) / (B (theta_pr - th_ss)) ]   (5.3.14)

with ``T = theta_p_max^2``, ``Q = T - theta_pr^2``, ``B = T - th_ss theta_pr``,
``th_ss = f^-1_dvy,ss(0)``, ``f_ss = f_dvy,ss`` at ``theta_p = theta_pr``, ``dtheta_ss`` its drift (5.3.13)
and the slow-down factor (5.3.25)
``s = exp(-K_slow_theta_p |theta_p - theta_pr| - K_slow_dtheta_p |dtheta_p|)``.
They make the Lyapunov function (`body_velocity_lyapunov`)

    V = (theta_pr - th_ss)^2 / (2 Q) + Kv/2 ((vxr - vx)^2 + (vyr - vy)^2)
        + Kdphi/2 (dphir - dphi)^2 + w1^2 / (2 w1_max^2 (w1_max^2 - w1^2))
        + w2^2 / (2 w2_max^2 (w2_max^2 - w2^2))

decrease as (5.3.17) while theta_p = theta_pr.

Where these follow the author's code rather than the text (checked against
``oracle_controllers.json``):

* Sign of Kr.  The author's code writes ``- Kr (theta_pr - th_ss)(th_ss theta_pr - T)``
  and needs a negative Kr to be stable (his Simulink Kr is 60 with that sign
  flipped).  Here ``Kr > 0`` is stabilising, as in (5.3.17); the author's
  ``Kr_code`` equals ``-Kr``.
* The feedforward ``dtheta_ss`` (5.3.13) is evaluated at ``theta_p = theta_pr``
  (the code), not at ``th_ss`` (the text): ``rate_at="theta_ss"`` gives the text's.
  Its ``dvy`` term is dropped (Appendix B line 627 substitutes only w1, w2).
* The slow-down factor multiplies the whole theta_pr law, with an extra
  ``K_slow_dtheta_p |dtheta_p|`` in the exponent; dw1, dw2 are not slowed.

Position (5.5), over a velocity controller with references ``(dxr, dyr, dphir)``:

    ddxr = s_x (-K_vr dxr + (v_max^2 - dxr^2 - dyr^2)^2 K_p (xr - x))      (5.5.3)
    ddyr = s_y (-K_vr dyr + (v_max^2 - dxr^2 - dyr^2)^2 K_p (yr - y))      (5.5.4)
    ddphir = s_phi (-K_dphir dphir + (dphi_max^2 - dphir^2)^2 K_phi (phir - phi))  (5.5.5)

with ``s_x = exp(-K_slow |dxr - dx|)`` (5.5.7), etc. (dx, dy inertial).

The inertial-frame velocity law (5.4) is in
`cmd_drake.control.inertial_velocity_law`.  `SteadyStateModel` evaluates
``f_dvy,ss``, its derivatives and the steady lean from precomputed
coefficients (the same values as `cmd_drake.control.steady_state`, at a
fraction of the cost); pass it as ``ss_model`` to `body_velocity_law` in control
loops.
"""

import math
import weakref
from dataclasses import dataclass, field, fields

import numpy as np

from cmd_drake.control.backstepping_kernel import LIMIT_TOL as _LIMIT_TOL
from cmd_drake.errors import DomainError, ParameterError
from cmd_drake.validation import check_number

#: |theta_pr - theta_ss| below which the removable singularity of (5.3.14) is
#: replaced by its limit (5.3.22); one constant with the compiled update's.
LIMIT_TOL = _LIMIT_TOL


def _validate_positive(obj, allow_zero=()):
    for f in fields(obj):
        v = getattr(obj, f.name)
        check_number(f.name, v)
        if f.name in allow_zero:
            if v < 0:
                raise ParameterError(f"{f.name}: must be >= 0, got {v!r}")
        elif v <= 0:
            raise ParameterError(f"{f.name}: must be > 0, got {v!r}")


@dataclass
class VelocityLawGains:
    """The gains both velocity controllers (5.3, 5.4) have, with the author's
    Simulink defaults; each subclass appends its bounds and
    slow-down gains.

    Units: the laws are evaluated in SI units, and they are not dimensionally
    homogeneous: ``Kv`` is in s^6/m^4 where it multiplies the x velocity error
    in dw1 (5.3.15, 5.4.13: the barrier factor ``(w1_max^2 - w1^2)^2`` carries
    m^4/s^8) and in s^2/m^2 where it multiplies the y velocity error in
    dtheta_pr (5.3.14, 5.4.15), so a tuning holds for SI values only.
    """
    Kv: float = field(default=4.0, metadata={"unit": "s^6/m^4 in dw1, s^2/m^2 in dtheta_pr"})
    Kdphi: float = field(default=0.1, metadata={"unit": "s^6/rad^4"})
    Kr: float = field(default=60.0, metadata={"unit": "1/(rad^2 s)"})
    Kw1: float = field(default=5.0, metadata={"unit": "1/s"})
    Kw2: float = field(default=150.0, metadata={"unit": "1/s"})
    theta_p_max: float = field(default=0.4, metadata={"unit": "rad"})

    def validate(self):
        """Raise ParameterError unless every gain and bound is > 0 (slow-downs >= 0)."""
        _validate_positive(self, allow_zero=("K_slow_theta_p", "K_slow_dtheta_p"))
        if self.theta_p_max >= 0.5 * math.pi:
            raise ParameterError(
                f"theta_p_max: must be < pi/2 (the steady-lean interval), got {self.theta_p_max!r}")


@dataclass
class BodyVelocityGains(VelocityLawGains):
    """Gains and bounds of the body-frame velocity controller (5.3).

    ``Kv, Kdphi, Kr, Kw1, Kw2, theta_p_max`` (first, from `VelocityLawGains`),
    then ``w1_max, w2_max, K_slow_theta_p, K_slow_dtheta_p``.  Defaults: the
    author's Simulink values for the prototype; the gains behind the
    thesis' figures are not published.  ``Kr > 0`` is stabilising (the
    author's code uses ``-Kr``).
    """
    w1_max: float = field(default=3.0, metadata={"unit": "m/s^2"})
    w2_max: float = field(default=15.0, metadata={"unit": "rad/s^2"})
    K_slow_theta_p: float = field(default=20.0, metadata={"unit": "1/rad"})
    K_slow_dtheta_p: float = field(default=0.0, metadata={"unit": "s/rad"})


@dataclass
class PositionGains:
    """Gains and bounds of the position controller (5.5); defaults: the author's Simulink values."""
    K_vr: float = field(default=80.0, metadata={"unit": "1/s"})
    K_p: float = field(default=100.0, metadata={"unit": "s^2/m^4"})
    K_dphir: float = field(default=200.0, metadata={"unit": "1/s"})
    K_phi: float = field(default=1.0, metadata={"unit": "s^2/rad^4"})
    v_max: float = field(default=1.0, metadata={"unit": "m/s"})
    dphi_max: float = field(default=6.0, metadata={"unit": "rad/s"})
    K_slow: float = field(default=0.0, metadata={"unit": "s/m (x, y), s/rad (phi)"})

    def validate(self):
        """Raise ParameterError unless every gain and bound is > 0 (K_slow >= 0)."""
        _validate_positive(self, allow_zero=("K_slow",))


@dataclass(frozen=True)
class BodyVelocityRates:
    """Outputs of `body_velocity_law`: d/dt of the controller states."""
    dw1: float
    dw2: float
    dtheta_pr: float


# ---------------------------------------------------------------------- 5.3
def check_body_velocity_state(w, theta_pr, theta_ss, gains: BodyVelocityGains):
    """Raise DomainError unless |w1| < w1_max, |w2| < w2_max, |theta_pr|, |theta_ss| < theta_p_max.

    The barrier functions of (5.3.11) are only defined inside; the controller
    cannot recover from a violation (thesis, after 5.3.12).
    """
    if not abs(w[0]) < gains.w1_max:
        raise DomainError(f"w1: |w1| = {abs(w[0]):.6g} is not below w1_max = {gains.w1_max:.6g}")
    check_w2_and_leans(w, theta_pr, theta_ss, gains, "f^-1(0)")


def check_w2_and_leans(w, theta_pr, theta_ss, gains, lean_name):
    """The barriers both velocity laws share (5.3.11, 5.4.7): DomainError unless
    |w2| < w2_max, |theta_pr| < theta_p_max and |theta_ss| < theta_p_max;
    ``lean_name`` names the steady lean in the message."""
    T = gains.theta_p_max
    if not abs(w[1]) < gains.w2_max:
        raise DomainError(f"w2: |w2| = {abs(w[1]):.6g} is not below w2_max = {gains.w2_max:.6g}")
    if not abs(theta_pr) < T:
        raise DomainError(
            f"theta_pr: |theta_pr| = {abs(theta_pr):.6g} rad is not below theta_p_max = {T:.6g}")
    if not abs(theta_ss) < T:
        raise DomainError(
            f"theta_ss: the steady lean {lean_name} = {theta_ss:.6g} rad of this velocity is not "
            f"below theta_p_max = {T:.6g} (reference or state outside the constraint set)")


def lean_rate_at(rate_at, theta_pr, theta_ss):
    """The lean where the steady-lean drift (5.3.13) is evaluated: ``theta_pr``
    (the author's code) or ``theta_ss`` (the text)."""
    if rate_at == "theta_pr":
        return theta_pr
    if rate_at == "theta_ss":
        return theta_ss
    raise DomainError(f"rate_at: must be 'theta_pr' or 'theta_ss', got {rate_at!r}")


def body_velocity_law(pfl, x, w, theta_pr, reference, gains: BodyVelocityGains,
                      theta_ss=None, *, rate_at: str = "theta_pr",
                      check: bool = True, ss_model=None) -> BodyVelocityRates:
    """The outer laws (5.3.14-16) of the body-frame velocity controller.

    Parameters
    ----------
    pfl : PartialFeedbackLinearization
    x : (8,) state; w : (3,) the current PFL input (only w1, w2 enter).
    theta_pr : float, the internal lean reference (controller state).
    reference : (vxr, vyr, dphir)
    gains : BodyVelocityGains
    theta_ss : float, optional
        f^-1_dvy,ss(0) at the velocities of x (default: computed by `steady_lean`).
    rate_at : "theta_pr" (author's code) or "theta_ss" (text, 5.3.13)
        Where the drift of the steady lean is evaluated.
    check : bool
        Refuse states outside the constraint set (`check_body_velocity_state`).
    ss_model : SteadyStateModel, optional
        Evaluate f_ss, its derivatives and the steady lean with the precomputed
        `SteadyStateModel` (the same values to rounding, several times faster:
        benchmarks/BENCHMARKS.md);
        default: the reference functions of `cmd_drake.control.steady_state`.
    """
    from cmd_drake.control.steady_state import steady_lean, steady_lean_rate
    x = pfl.check_state(x)
    w = pfl.check_input(w)
    vxr, vyr, dphir = (float(r) for r in reference)
    theta_pr = float(theta_pr)
    if theta_ss is None:
        theta_ss = steady_lean(pfl, x, 0.0) if ss_model is None else ss_model.lean(x, 0.0)
    theta_ss = float(theta_ss)
    if check:
        check_body_velocity_state(w, theta_pr, theta_ss, gains)
    g = gains
    vx, vy, dphi, dtheta_p = x[4], x[5], x[6], x[7]
    dw1 = -g.Kw1 * w[0] + g.Kv * (vxr - vx) * (g.w1_max ** 2 - w[0] ** 2) ** 2
    dw2 = -g.Kw2 * w[1] + g.Kdphi * (dphir - dphi) * (g.w2_max ** 2 - w[1] ** 2) ** 2

    T = g.theta_p_max ** 2
    Q = T - theta_pr ** 2
    B = T - theta_ss * theta_pr
    x_r = x.copy()
    x_r[3] = theta_pr
    x_r[7] = 0.0  # f_ss: dtheta_p = 0, w = 0
    th_rate = lean_rate_at(rate_at, theta_pr, theta_ss)
    d = theta_pr - theta_ss
    if ss_model is not None:
        dtheta_ss = ss_model.lean_rate(x, w, th_rate)
        ratio = (ss_model.f(x, theta_pr) / d if abs(d) > LIMIT_TOL
                 else ss_model.df_dtheta(x, theta_pr))
    else:
        dtheta_ss = steady_lean_rate(pfl, x, w, theta_ss=th_rate)
        if abs(d) > LIMIT_TOL:
            ratio = pfl.lateral_acceleration(x_r, np.zeros(3)) / d
        else:  # removable singularity: f_ss(theta_pr) / (theta_pr - theta_ss) -> f_ss' (5.3.22)
            ratio = pfl.dvy_dtheta(x_r, np.zeros(3))
    law = (Q / B * dtheta_ss
           - g.Kr * d * B
           + Q ** 2 * ratio * g.Kv * (vyr - vy) / B)
    slow = math.exp(-g.K_slow_theta_p * abs(x[3] - theta_pr) - g.K_slow_dtheta_p * abs(dtheta_p))
    return BodyVelocityRates(float(dw1), float(dw2), float(slow * law))


def body_velocity_lyapunov(x, w, theta_pr, theta_ss, reference, gains: BodyVelocityGains):
    """V_Sigma of (5.3.11) (module notes); +inf outside the constraint set."""
    g = gains
    vxr, vyr, dphir = (float(r) for r in reference)
    T = g.theta_p_max ** 2
    Q = T - theta_pr ** 2
    q1 = g.w1_max ** 2 - w[0] ** 2
    q2 = g.w2_max ** 2 - w[1] ** 2
    if Q <= 0 or q1 <= 0 or q2 <= 0:
        return math.inf
    return float((theta_pr - theta_ss) ** 2 / (2 * Q)
                 + 0.5 * g.Kv * ((vxr - x[4]) ** 2 + (vyr - x[5]) ** 2)
                 + 0.5 * g.Kdphi * (dphir - x[6]) ** 2
                 + w[0] ** 2 / (2 * g.w1_max ** 2 * q1)
                 + w[1] ** 2 / (2 * g.w2_max ** 2 * q2))


# ---------------------------------------------------------------------- 5.5
def position_law(x, velocity_reference, position_reference, gains: PositionGains,
                 *, check: bool = True) -> np.ndarray:
    """(ddxr, ddyr, ddphir) of the position controller (5.5.3-5.5.5, 5.5.7).

    Parameters
    ----------
    x : (8,) state [x, y, phi, theta_p, vx, vy, dphi, dtheta_p]
    velocity_reference : (dxr, dyr, dphir), the controller's state: the inertial
        velocity reference it feeds to the velocity controller.
    position_reference : (xr, yr, phir)
    gains : PositionGains
    check : bool
        Refuse ``dxr^2 + dyr^2 >= v_max^2`` or ``|dphir| >= dphi_max``.
    """
    x = np.asarray(x, dtype=float)
    if x.shape != (8,) or not np.all(np.isfinite(x)):
        raise DomainError(f"x: expected a finite 8-vector state, got {x!r}")
    g = gains
    dxr, dyr, dphir = (float(r) for r in velocity_reference)
    xr, yr, phir = (float(r) for r in position_reference)
    sp2 = dxr ** 2 + dyr ** 2
    if check:
        if not sp2 < g.v_max ** 2:
            raise DomainError(f"velocity_reference: speed {math.sqrt(sp2):.6g} m/s is not below "
                              f"v_max = {g.v_max:.6g}")
        if not abs(dphir) < g.dphi_max:
            raise DomainError(f"velocity_reference: |dphir| = {abs(dphir):.6g} rad/s is not below "
                              f"dphi_max = {g.dphi_max:.6g}")
    c, s = math.cos(x[2]), math.sin(x[2])
    dx = c * x[4] - s * x[5]
    dy = s * x[4] + c * x[5]
    bv = (g.v_max ** 2 - sp2) ** 2
    ddxr = -g.K_vr * dxr + bv * g.K_p * (xr - x[0])
    ddyr = -g.K_vr * dyr + bv * g.K_p * (yr - x[1])
    ddphir = -g.K_dphir * dphir + (g.dphi_max ** 2 - dphir ** 2) ** 2 * g.K_phi * (phir - x[2])
    return np.array([ddxr * math.exp(-g.K_slow * abs(dxr - dx)),
                     ddyr * math.exp(-g.K_slow * abs(dyr - dy)),
                     ddphir * math.exp(-g.K_slow * abs(dphir - x[6]))])


def position_lyapunov(x, velocity_reference, position_reference, gains: PositionGains):
    """V_Sigma of (5.5.1): ``K_p/2 |p_r - p|^2 + K_phi/2 (phir - phi)^2`` plus the
    barriers ``s / (2 v_max^2 (v_max^2 - s))``, ``s = dxr^2 + dyr^2``, and
    ``dphir^2 / (2 dphi_max^2 (dphi_max^2 - dphir^2))``; +inf outside."""
    g = gains
    dxr, dyr, dphir = (float(r) for r in velocity_reference)
    xr, yr, phir = (float(r) for r in position_reference)
    s = dxr ** 2 + dyr ** 2
    qv, qp = g.v_max ** 2 - s, g.dphi_max ** 2 - dphir ** 2
    if qv <= 0 or qp <= 0:
        return math.inf
    return float(0.5 * g.K_p * ((xr - x[0]) ** 2 + (yr - x[1]) ** 2)
                 + 0.5 * g.K_phi * (phir - x[2]) ** 2
                 + s / (2 * g.v_max ** 2 * qv) + dphir ** 2 / (2 * g.dphi_max ** 2 * qp))


# ---------------------------------------------------------------------- fast f_ss
#: Monomials of the steady-state lateral acceleration in v = (vx, vy, dphi).
_MONOMIALS = ((), (0,), (1,), (2,), (0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def _monomials(v):
    vx, vy, r = v
    return np.array([1.0, vx, vy, r, vx * vx, vy * vy, r * r, vx * vy, vx * r, vy * r])


def _monomial_gradient(v):
    """d m / d v, shape (10, 3)."""
    vx, vy, r = v
    return np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1],
                     [2 * vx, 0, 0], [0, 2 * vy, 0], [0, 0, 2 * r],
                     [vy, vx, 0], [r, 0, vx], [0, r, vy]], dtype=float)


class SteadyStateModel:
    """f_dvy,ss(theta_p; vx, vy, dphi) (5.3.2 at dtheta_p = 0, w = 0) with its
    velocity dependence precomputed: the per-step work of the backstepping laws.

    `PartialFeedbackLinearization.lean_coefficients` writes
    ``f_ss = N(theta_p) / D(theta_p)`` with trigonometric polynomials in
    ``b = (1, cos, sin, sin^2, sin cos)``.  ``D`` does not depend on the
    velocities and the coefficients of ``N`` are a quadratic polynomial in
    ``v = (vx, vy, dphi)`` (Coriolis terms quadratic, friction linear, gravity
    constant) and independent of ``(x, y, phi)``.  They are fitted exactly
    once (10 monomials from 10 evaluations; checked at further points), so
    each control step evaluates ``f_ss``, ``df_ss/dtheta_p``, ``df_ss/dv`` with
    a few dot products instead of five model evaluations per call.  The
    steady lean ``f^-1_dvy,ss(dvy)`` is found exactly by the same bracketing
    as `cmd_drake.control.steady_state.lean_for` (`trig_roots`); failures are
    re-raised by that function, so the messages are the same.

    Parameters
    ----------
    pfl : PartialFeedbackLinearization
    bound : float, optional
        Half-width of the lean interval searched for the steady lean (default
        pi/2, the thesis' interval).
    """

    def __init__(self, pfl, bound=None):
        from cmd_drake.control.steady_state import DEFAULT_BOUND, check_lean_bound
        self.pfl = pfl
        self.bound = check_lean_bound(pfl, DEFAULT_BOUND if bound is None else bound)
        pts = [np.zeros(3)] + [e for e in np.eye(3)] + [-e for e in np.eye(3)] \
            + [np.eye(3)[i] + np.eye(3)[j] for i, j in ((0, 1), (0, 2), (1, 2))]
        A = np.array([_monomials(v) for v in pts])
        Y = np.array([self._exact(v)[0] for v in pts])
        self._C = np.linalg.solve(A, Y)  # (10, 5): c_n(v) = m(v) @ C
        self._c_d = self._exact(np.zeros(3))[1]
        self._key = None
        self._c_n = None
        rng = np.random.default_rng(12345)
        for _ in range(3):
            v = rng.uniform(-3.0, 3.0, 3)
            ref = self._exact(v, position=rng.uniform(-2.0, 2.0, 3))[0]
            err = np.max(np.abs(_monomials(v) @ self._C - ref))
            if err > 1e-9 * (1.0 + np.max(np.abs(ref))):
                raise ParameterError(
                    f"pfl: its steady-lean coefficients are not quadratic in (vx, vy, dphi) or "
                    f"depend on the position (off by {err:.3g}), which SteadyStateModel assumes")

    def _exact(self, v, position=(0.0, 0.0, 0.0)):
        x = np.array([*position, 0.0, v[0], v[1], v[2], 0.0])
        return self.pfl.lean_coefficients(x, np.zeros(3))

    @classmethod
    def for_pfl(cls, pfl):
        """The model of ``pfl`` (built once per PFL instance and reused)."""
        model = _STEADY_MODELS.get(pfl)
        if model is None:
            model = _STEADY_MODELS[pfl] = cls(pfl)
        return model

    # -- evaluation ---------------------------------------------------------
    # Scalar trigonometry (math, not numpy) and the numerator of the last
    # velocities are cached: these run several times per control step.
    def numerator(self, x):
        """The coefficients c_n (5,) of N at the velocities of ``x`` (8,)."""
        key = (float(x[4]), float(x[5]), float(x[6]))
        if key != self._key:
            self._key = key
            self._c_n = _monomials(key) @ self._C
        return self._c_n

    @staticmethod
    def _basis(theta):
        s, c = math.sin(theta), math.cos(theta)
        return np.array([1.0, c, s, s * s, s * c]), np.array([0.0, -s, c, 2 * s * c, c * c - s * s])

    def f(self, x, theta_p) -> float:
        """f_dvy,ss at lean ``theta_p`` and the velocities (vx, vy, dphi) of ``x``."""
        b, _ = self._basis(theta_p)
        return float(self.numerator(x) @ b / (self._c_d @ b))

    def df_dtheta(self, x, theta_p) -> float:
        """d f_dvy,ss / d theta_p (the author's ``fsolve_dfun`` at w = 0, dtheta_p = 0)."""
        b, db = self._basis(theta_p)
        c_n = self.numerator(x)
        n, d = c_n @ b, self._c_d @ b
        return float((c_n @ db * d - n * (self._c_d @ db)) / (d * d))

    def df_dv(self, x, theta_p) -> np.ndarray:
        """d f_dvy,ss / d (vx, vy, dphi) (3,) at lean ``theta_p``."""
        b, _ = self._basis(theta_p)
        grad = _monomial_gradient((x[4], x[5], x[6]))  # (10, 3)
        return (grad.T @ (self._C @ b)) / (self._c_d @ b)

    def lean(self, x, dvy: float = 0.0, guess=None) -> float:
        """theta_p,ss = f^-1_dvy,ss(dvy) at the velocities of ``x`` (unique in the bound).

        Without ``guess``: exact, all roots of ``G = N - dvy D`` in the bound by
        `cmd_drake.control.steady_state.trig_roots`.  With ``guess`` (e.g. the
        previous control step's lean): Newton's method on G from there (a few
        microseconds), accepted when it converges inside the bound within 8
        iterations, else the exact search.  Newton finds *a* root; uniqueness
        is only established by the exact search (run it now and then).

        Raises the DomainError of `cmd_drake.control.steady_state.steady_lean`
        when there is no lean or more than one.
        """
        from cmd_drake.control.steady_state import steady_lean, trig_roots
        G = self.numerator(x) - float(dvy) * self._c_d
        if guess is not None and math.isfinite(guess):
            t = float(guess)
            for _ in range(8):
                b, db = self._basis(t)
                dG = G @ db
                if dG == 0.0:
                    break
                step = (G @ b) / dG
                t -= step
                if abs(t) > self.bound:
                    break
                if abs(step) < 1e-13:
                    return t
        roots = trig_roots(G, self.bound)
        if len(roots) == 1:
            return float(roots[0])
        return steady_lean(self.pfl, x, dvy, self.bound)  # raises the documented error

    def lean_rate(self, x, w, theta_p, dvy_rate: float = 0.0, target_rate: float = 0.0) -> float:
        """d theta_p,ss / dt of the lean solving ``f_ss(theta, v) = target`` (5.3.13).

        ``dtheta = (target_rate - df/dv . (w1, dvy_rate, w2)) / (df/dtheta)`` at
        ``theta_p`` (the author evaluates it at theta_pr, the text at theta_ss);
        ``target_rate = 0`` is `steady_lean_rate`.
        """
        g = self.df_dv(x, theta_p)
        return float((target_rate - (g[0] * w[0] + g[1] * dvy_rate + g[2] * w[1]))
                     / self.df_dtheta(x, theta_p))


_STEADY_MODELS = weakref.WeakKeyDictionary()
