"""The inertial-frame velocity backstepping law of thesis 5.4 (pure math).

The printed laws (5.4.13-5.4.15) are lost to text extraction; they are rebuilt
here from the Lyapunov function (5.4.7), the constraint on ``w1 - vy dphi``,
the derivative (5.4.16) and the slow-down factor (5.4.17), by the same steps
that turn (5.3.11) into (5.3.14-5.3.16) (see `backstepping_laws`).

Derivation
----------
References: the inertial velocity ``(dxr, dyr, dphir)``, constant.  Their
body-frame image (5.4.9) is ``(vxr, vyr) = R(phi)^T (dxr, dyr)``.  Write

    u1 = w1 - vy dphi        (the forced body-x acceleration, |u1| < a = vxf)

because ``R^T d/dt (dx, dy) = (dvx - vy dphi, dvy + vx dphi)`` (5.4.11) and
``dvx = w1`` under the PFL.  A steady inertial velocity needs ``u1 = 0`` and
``dvy = -vx dphi``, i.e. the lean ``th_ss = f^-1_dvy,ss(-vx dphi)``.  The
Lyapunov function (5.4.7) is

    V = (theta_pr - th_ss)^2 / (2 Q) + Kv/2 ((dxr - dx)^2 + (dyr - dy)^2)
        + Kdphi/2 (dphir - dphi)^2 + u1^2 / (2 a^2 (a^2 - u1^2))
        + w2^2 / (2 w2_max^2 (w2_max^2 - w2^2))

with ``T = theta_p_max^2``, ``Q = T - theta_pr^2``, ``B = T - th_ss theta_pr``
as in 5.3.  Along the flow (inner loop converged: ``theta_p = theta_pr``,
``w3 = 0``, ``dtheta_p = 0``, so ``dvy = f_ss(theta_pr)``):

* d/dt of the velocity term is ``-Kv [(vxr - vx) u1 + (vyr - vy)(dvy + vx dphi)]``
  (the error has the same length in either frame);
* d/dt of the u1 barrier is ``u1 du1 / (a^2 - u1^2)^2``;
* d/dt of the first term is ``(d B / Q^2) dtheta_pr - (d / Q) dth_ss``,
  ``d = theta_pr - th_ss``.

Choosing::

    du1 = -Kw1 u1 + Kv (vxr - vx) (a^2 - u1^2)^2
    dw1 = du1 + dvy dphi + vy w2                                      (5.4.13)
    dw2 = -Kw2 w2 + Kdphi (dphir - dphi) (w2_max^2 - w2^2)^2          (5.4.14)
    dtheta_pr = Q/B dth_ss
                + s [ -Kr d B + Q^2 (f_ss(theta_pr) + vx dphi) Kv (vyr - vy) / (B d) ]  (5.4.15)

with ``s = 1`` gives

    dV = -Kr d^2 B^2 / Q^2 - Kw1 u1^2 / (a^2 - u1^2)^2 - Kw2 w2^2 / (w2_max^2 - w2^2)^2

which is (5.4.16).  The lateral term is the body law's with ``f_ss`` replaced
by ``f_ss + vx dphi`` (Appendix B line 657 has exactly
``(subs(dvy_ss, theta_p, theta_pr) + vx*dphi) * Kv * (vyr - vy)``, with the
author's ``Kr_code = -Kr`` sign as in 5.3).  The slow-down factor (5.4.17)
``s = exp(-K_slow_theta_p |theta_pr - theta_p| - K_slow_dtheta_p |dtheta_p|)``
multiplies only the second and third terms: the feedforward ``Q/B dth_ss``
must follow the rotation of the inertial reference into the body frame.

``dth_ss`` is the time derivative of ``f^-1_dvy,ss(-vx dphi)``: from
``d/dt [f_ss(th_ss, v) + vx dphi] = 0`` with ``dvx = w1``, ``ddphi = w2``,

    dth_ss = -(df/dvx w1 + df/dvy dvy + df/ddphi w2 + w1 dphi + vx w2) / (df/dtheta_p)

Unlike the body law (which follows Appendix B line 627 and drops ``df/dvy dvy``)
the ``dvy`` term is kept, with ``dvy`` the actual lateral acceleration under
the current ``w`` (the PFL's (5.3.2)); it is evaluated at ``theta_pr`` by
default (the author's choice in 5.3, ``rate_at="theta_ss"`` for the text's).
``dvy`` also enters ``dw1`` through ``du1 = dw1 - dvy dphi - vy w2``.

Choices the text leaves open (documented, configurable where it matters):

* The barrier on u1 is scaled like (5.3.11), ``u1^2 / (2 a^2 (a^2 - u1^2))``, so
  with ``dphi = 0`` the law reduces to the body law (5.3.15).  (5.4.16) prints
  an extra factor ``a^2`` in the w1 term, which corresponds to the barrier
  ``u1^2 / (2 (a^2 - u1^2))`` and the coupling ``Kv (vxr - vx)(a^2 - u1^2)^2 / a^2``:
  the same law with ``Kv / a^2`` in the u1 equation only.
* The figures' caption plots ``w1 - vx dphi``; the text (and physics, 5.4.11)
  constrain ``w1 - vy dphi``, used here.
* Remark 5: for ``dphir != 0`` a constant inertial velocity is not an
  equilibrium (the required ``w3`` is periodic), so V decreases only up to a
  small limit cycle (Fig 5.10).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from cmd_drake.control.backstepping_laws import (
    LIMIT_TOL,
    SteadyStateModel,
    VelocityLawGains,
    check_w2_and_leans,
    lean_rate_at,
)
from cmd_drake.errors import DomainError


@dataclass
class InertialVelocityGains(VelocityLawGains):
    """Gains and bounds of the inertial-frame velocity controller (5.4).

    ``Kv, Kdphi, Kr, Kw1, Kw2, theta_p_max`` (first, from
    `backstepping_laws._VelocityLawGains`: the body law's Simulink values),
    then ``vxf_max``, which bounds the forced acceleration
    ``|w1 - vy dphi|`` (the thesis' ``v̇xf``), ``w2_max`` the yaw acceleration,
    and the slow-down gains.  ``theta_p_max`` bounds the lean reference;
    ``Kr > 0`` is stabilising.
    """
    vxf_max: float = field(default=2.0, metadata={"unit": "m/s^2"})
    w2_max: float = field(default=4.0, metadata={"unit": "rad/s^2"})
    K_slow_theta_p: float = field(default=20.0, metadata={"unit": "1/rad"})
    K_slow_dtheta_p: float = field(default=0.0, metadata={"unit": "s/rad"})


@dataclass(frozen=True)
class InertialVelocityRates:
    """Outputs of `inertial_velocity_law`: d/dt of the controller states, and
    the steady lean ``th_ss = f^-1_dvy,ss(-vx dphi)`` it used."""
    dw1: float
    dw2: float
    dtheta_pr: float
    theta_ss: float


def body_reference(phi, reference):
    """(vxr, vyr) = R(phi)^T (dxr, dyr) (5.4.9)."""
    c, s = math.cos(phi), math.sin(phi)
    return c * reference[0] + s * reference[1], -s * reference[0] + c * reference[1]


def check_inertial_velocity_state(x, w, theta_pr, theta_ss, gains: InertialVelocityGains):
    """Raise DomainError unless |w1 - vy dphi| < vxf_max, |w2| < w2_max,
    |theta_pr| < theta_p_max and |th_ss| < theta_p_max (the barriers of (5.4.7))."""
    u1 = w[0] - x[5] * x[6]
    if not abs(u1) < gains.vxf_max:
        raise DomainError(f"w1: |w1 - vy dphi| = {abs(u1):.6g} is not below vxf_max = "
                          f"{gains.vxf_max:.6g}")
    check_w2_and_leans(w, theta_pr, theta_ss, gains, "f^-1(-vx dphi)")


def inertial_velocity_law(pfl, x, w, theta_pr, reference, gains: InertialVelocityGains,
                          theta_ss=None, *, rate_at: str = "theta_pr", check: bool = True,
                          ss_model: SteadyStateModel | None = None) -> InertialVelocityRates:
    """The outer laws (5.4.13-15, rebuilt: module notes) of the inertial velocity controller.

    Parameters
    ----------
    pfl : PartialFeedbackLinearization
    x : (8,) state; w : (3,) the current PFL input (w3 enters through dvy).
    theta_pr : float, the internal lean reference (controller state).
    reference : (dxr, dyr, dphir), the inertial-frame velocity reference.
    gains : InertialVelocityGains
    theta_ss : float, optional
        ``f^-1_dvy,ss(-vx dphi)`` at the velocities of x (default: computed).
    rate_at : "theta_pr" (default, as the author's body law) or "theta_ss"
        Where the drift of the steady lean is evaluated.
    check : bool
        Refuse states outside the constraint set (`check_inertial_velocity_state`).
    ss_model : SteadyStateModel, optional
        Default: ``SteadyStateModel.for_pfl(pfl)``.
    """
    x = pfl.check_state(x)
    w = pfl.check_input(w)
    m = ss_model if ss_model is not None else SteadyStateModel.for_pfl(pfl)
    g = gains
    vx, vy, dphi, dtheta_p = x[4], x[5], x[6], x[7]
    target = -vx * dphi
    if theta_ss is None:
        theta_ss = m.lean(x, target)
    theta_ss = float(theta_ss)
    theta_pr = float(theta_pr)
    if check:
        check_inertial_velocity_state(x, w, theta_pr, theta_ss, g)
    vxr, vyr = body_reference(x[2], reference)
    dphir = float(reference[2])
    dvy = pfl.lateral_acceleration(x, w)

    u1 = w[0] - vy * dphi
    du1 = -g.Kw1 * u1 + g.Kv * (vxr - vx) * (g.vxf_max ** 2 - u1 ** 2) ** 2
    dw1 = du1 + dvy * dphi + vy * w[1]
    dw2 = -g.Kw2 * w[1] + g.Kdphi * (dphir - dphi) * (g.w2_max ** 2 - w[1] ** 2) ** 2

    T = g.theta_p_max ** 2
    Q = T - theta_pr ** 2
    B = T - theta_ss * theta_pr
    th_rate = lean_rate_at(rate_at, theta_pr, theta_ss)
    dtheta_ss = m.lean_rate(x, w, th_rate, dvy_rate=dvy, target_rate=-(w[0] * dphi + vx * w[1]))
    d = theta_pr - theta_ss
    if abs(d) > LIMIT_TOL:
        ratio = (m.f(x, theta_pr) - target) / d
    else:  # removable singularity (5.3.22)
        ratio = m.df_dtheta(x, theta_pr)
    slow = math.exp(-g.K_slow_theta_p * abs(x[3] - theta_pr) - g.K_slow_dtheta_p * abs(dtheta_p))
    law = Q / B * dtheta_ss + slow * (-g.Kr * d * B + Q ** 2 * ratio * g.Kv * (vyr - vy) / B)
    return InertialVelocityRates(float(dw1), float(dw2), float(law), theta_ss)


def inertial_velocity_lyapunov(x, w, theta_pr, theta_ss, reference,
                               gains: InertialVelocityGains) -> float:
    """V_Sigma of (5.4.7) (module notes); +inf outside the constraint set.

    ``theta_ss`` is ``f^-1_dvy,ss(-vx dphi)``; ``reference`` the inertial
    ``(dxr, dyr, dphir)``.
    """
    g = gains
    T = g.theta_p_max ** 2
    Q = T - theta_pr ** 2
    u1 = w[0] - x[5] * x[6]
    q1 = g.vxf_max ** 2 - u1 ** 2
    q2 = g.w2_max ** 2 - w[1] ** 2
    if Q <= 0 or q1 <= 0 or q2 <= 0:
        return math.inf
    c, s = math.cos(x[2]), math.sin(x[2])
    dx = c * x[4] - s * x[5]
    dy = s * x[4] + c * x[5]
    return float((theta_pr - theta_ss) ** 2 / (2 * Q)
                 + 0.5 * g.Kv * ((reference[0] - dx) ** 2 + (reference[1] - dy) ** 2)
                 + 0.5 * g.Kdphi * (reference[2] - x[6]) ** 2
                 + u1 ** 2 / (2 * g.vxf_max ** 2 * q1)
                 + w[1] ** 2 / (2 * g.w2_max ** 2 * q2))


def inertial_velocity_lyapunov_rate(theta_pr, theta_ss, u1, w2, gains) -> float:
    """dV of (5.4.16): ``-Kr d^2 B^2/Q^2 - Kw1 u1^2/(a^2-u1^2)^2 - Kw2 w2^2/(w2_max^2-w2^2)^2``."""
    g = gains
    T = g.theta_p_max ** 2
    Q, B = T - theta_pr ** 2, T - theta_ss * theta_pr
    return float(-g.Kr * (theta_pr - theta_ss) ** 2 * B ** 2 / Q ** 2
                 - g.Kw1 * u1 ** 2 / (g.vxf_max ** 2 - u1 ** 2) ** 2
                 - g.Kw2 * w2 ** 2 / (g.w2_max ** 2 - w2 ** 2) ** 2)


def steady_inertial_leans(pfl, reference, headings=None, ss_model=None) -> np.ndarray:
    """th_ss = f^-1_dvy,ss(-vx dphi) of the inertial reference at every heading.

    A constant inertial velocity ``(dxr, dyr)`` appears in the body frame as
    ``R(phi)^T (dxr, dyr)``, so the reference is in the (inertial) A_ss when the
    steady lean exists at each heading phi.  Raises the steady-lean DomainError
    at the first heading where it does not.

    Returns
    -------
    (len(headings),) ndarray of leans (default: 72 headings over [0, 2 pi)).
    """
    m = ss_model if ss_model is not None else SteadyStateModel.for_pfl(pfl)
    if headings is None:
        headings = np.linspace(0.0, 2.0 * math.pi, 72, endpoint=False)
    out = np.empty(len(headings))
    for k, phi in enumerate(headings):
        vx, vy = body_reference(phi, reference)
        x = np.array([0.0, 0.0, 0.0, 0.0, vx, vy, float(reference[2]), 0.0])
        out[k] = m.lean(x, -vx * float(reference[2]))
    return out
