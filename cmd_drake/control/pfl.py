"""Partial feedback linearisation of the CMD (thesis 5.1, Appendix B ``out.pv``).

In the state ``x = [p, v] = (x, y, phi, theta_p, vx, vy, dphi, dtheta_p)`` the
model (3.2.36) with the reduced input ``u = Lambda tau`` (body x force, body y
force, yaw torque; 3.2.28) is the control-affine system

    dx = f(x) + g(theta_p) u,      g = [0_{4x3}; M^-1 B_hat]              (5.1.1)

with ``f = [kinematics; M^-1 (F v - C v - G)]``.  The rows of the vx, dphi and
dtheta_p equations, ``P(theta_p) = g([5 7 8], :)`` (Appendix B line 518), form a
3 x 3 matrix that is invertible for ``|theta_p|`` below `singular_lean`.  The
input transform ``u = P^-1 vin`` gives the input vector fields
``g_hat = g P^-1`` (5.1.2), identity in rows 5, 7, 8 and
``(g~16, g~26, g~36)(theta_p)`` in row 6 (5.1.3), and the feedback

    vin = w - (f5, f7, f8)(x)                                               (5.1.4)

makes ``dvx = w1``, ``ddphi = w2``, ``ddtheta_p = w3``.  Wheel torques follow
from ``w -> vin -> u = P^-1 vin -> tau = Lambda^+ u`` (least-norm).

The state transform T (5.1.7-5.1.13) keeps every coordinate except

    z6 = vy - g~16 vx - g~26 dphi - g~36 dtheta_p,

whose gradient annihilates the three input fields, and the transformed
dynamics are (5.1.14-5.1.21).  For the symmetric prototype ``g~16 = g~26 = 0``;
the code here is general in ``n_w`` and the layout.

Where the transform is defined
------------------------------
``P`` is singular exactly where the unactuated combination of the vy and
theta_p rows loses vy: with ``e = (0, -r_w, 0, 1)`` the left null vector of
``B_hat`` (``e^T B_hat = 0``), the dynamics give ``e^T (M dv + C v + G - F v) = 0``
and ``det P = 0`` iff ``e^T M(theta_p) e_vy = M_31 - r_w M_11 = 0``, i.e.
``cos(theta_p) = -i`` with ``i = (r_w M_11 + M^s_31) / (m_p h_p)`` (the thesis'
``cos^-1(-i)``).  With the code's parameters this is 2.0438 rad (the thesis
prints 2.39 and 2.14); `singular_lean` computes it from the model.
"""

from __future__ import annotations

import math

import numpy as np

from cmd_drake.errors import DomainError
from cmd_drake.model.dynamics import CmdModel
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_number

#: Rows of (vx, dphi, dtheta_p) inside v (the thesis' x5, x7, x8).
ROWS_W = (0, 2, 3)

# Every theta_p-dependence of the model (M, C v, G) is a combination of these
# five functions (sin^2 from the yaw inertia, sin cos from its derivative).
_BASIS_ANGLES = np.array([0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi, 0.25 * math.pi])
_CHECK_ANGLES = (0.37, -1.1, 2.5)


def trig_basis(theta):
    """(1, cos, sin, sin^2, sin cos) of theta (any shape; basis on the last axis)."""
    theta = np.asarray(theta, dtype=float)
    s, c = np.sin(theta), np.cos(theta)
    return np.stack([np.ones_like(theta), c, s, s * s, s * c], axis=-1)


def trig_basis_derivative(theta):
    """d/dtheta of `trig_basis`: (0, -sin, cos, 2 sin cos, cos 2theta)."""
    theta = np.asarray(theta, dtype=float)
    s, c = np.sin(theta), np.cos(theta)
    return np.stack([np.zeros_like(theta), -s, c, 2.0 * s * c, c * c - s * s], axis=-1)


_BASIS_INV = np.linalg.inv(trig_basis(_BASIS_ANGLES))


class PartialFeedbackLinearization:
    """The partially feedback linearised CMD of thesis 5.1 (pure math).

    Parameters
    ----------
    params : CmdParameters, optional
        Robot parameters (default: the prototype).  Any ``n_w >= 3``.
    model : CmdModel, optional
        An existing model to share (then ``params`` is ignored).
    lean_margin : float
        States are refused when ``|theta_p| >= singular_lean() - lean_margin``
        (rad), where ``P(theta_p)`` is singular or nearly so.

    Notes
    -----
    All methods take plain float arrays: ``x`` (8,) the state, ``w`` (3,) the
    new input ``(dvx, ddphi, ddtheta_p)``, ``z`` (8,) the transformed state.
    """

    def __init__(self, params: CmdParameters | None = None, *, model: CmdModel | None = None,
                 lean_margin: float = 1e-6):
        self.model = model if model is not None else CmdModel(params)
        self.params = self.model.params
        check_number("lean_margin", lean_margin, nonnegative=True, error=DomainError)
        m = self.model
        r_w = self.params.r_w
        self.B_hat = m.B_hat.copy()
        # Left null vector of B_hat: the unactuated combination (vy row, theta_p row).
        self.e_unact = np.array([0.0, -r_w, 0.0, 1.0])
        if np.max(np.abs(self.e_unact @ self.B_hat)) > 1e-12:
            raise AssertionError("B_hat no longer has (0, -r_w, 0, 1) as left null vector")
        # M(theta) = sum_k basis_k(theta) M_k, exact (checked at other angles).
        Ms = np.array([m.mass_matrix([0.0, 0.0, 0.0, t]) for t in _BASIS_ANGLES])
        self._M_coef = np.einsum("kb,bij->kij", _BASIS_INV, Ms)
        for t in _CHECK_ANGLES:
            err = np.max(np.abs(self._mass(t) - m.mass_matrix([0.0, 0.0, 0.0, t])))
            if err > 1e-12 * (1.0 + np.max(np.abs(Ms))):
                raise AssertionError("M(theta_p) is not a combination of 1, cos, sin, sin^2, "
                                     "sin cos; the PFL needs updating for this model")
        self._theta_sing = self._compute_singular_lean()
        self.lean_margin = float(lean_margin)
        self.max_lean = self._theta_sing - self.lean_margin

    # ------------------------------------------------------------------ helpers
    def _mass(self, theta_p):
        return np.einsum("k,kij->ij", trig_basis(theta_p), self._M_coef)

    def _mass_derivative(self, theta_p):
        return np.einsum("k,kij->ij", trig_basis_derivative(theta_p), self._M_coef)

    def _compute_singular_lean(self):
        # det P = 0  <=>  e^T M(theta) e_vy = 0; this row is a0 + a1 cos + (a2 sin ...).
        d = np.einsum("i,kij->kj", self.e_unact, self._M_coef)[:, 1]
        a0, a1 = d[0], d[1]
        if np.max(np.abs(d[2:])) > 1e-12 * (abs(a0) + abs(a1)):
            raise AssertionError("e^T M e_vy depends on sin(theta_p); update singular_lean")
        if a1 == 0.0 or abs(a0 / a1) >= 1.0:
            return math.inf
        return math.acos(-a0 / a1)

    def check_state(self, x, name: str = "x") -> np.ndarray:
        """Return ``x`` as a float (8,) array, or raise DomainError.

        Refuses non-finite entries and lean angles ``|theta_p| >= max_lean``
        (``singular_lean() - lean_margin``), where P(theta_p) of (5.1.2) is not
        invertible.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (8,):
            raise DomainError(f"{name}: expected the 8-vector [x, y, phi, theta_p, vx, vy, dphi, "
                              f"dtheta_p], got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise DomainError(f"{name}: has non-finite entries {x.tolist()}")
        if abs(x[3]) >= self.max_lean:
            raise DomainError(
                f"{name}: theta_p = {x[3]:.6g} rad is outside |theta_p| < {self.max_lean:.6g} rad, "
                f"where the PFL input matrix P(theta_p) (5.1.2) is invertible "
                f"(singular at {self._theta_sing:.6g} rad)")
        return x

    @staticmethod
    def check_input(w, name: str = "w") -> np.ndarray:
        """Return ``w`` as a float (3,) array, or raise DomainError."""
        w = np.asarray(w, dtype=float)
        if w.shape != (3,):
            raise DomainError(f"{name}: expected (dvx, ddphi, ddtheta_p), got shape {w.shape}")
        if not np.all(np.isfinite(w)):
            raise DomainError(f"{name}: has non-finite entries {w.tolist()}")
        return w

    # ------------------------------------------------------------------ (5.1.1-3)
    def singular_lean(self) -> float:
        """|theta_p| (rad) at which P(theta_p) becomes singular (``inf`` if never).

        Computed from the model as ``acos(-i)``, ``i = -(e^T M_0 e_vy)/(e^T M_c e_vy)``
        (module notes).  Thesis: 2.39 rad (text), 2.14 rad (5.3); code's parameters:
        2.0438 rad.
        """
        return self._theta_sing

    def vector_fields(self, x):
        """f(x) (8,) and g(theta_p) (8 x 3) of (5.1.1), ``dx = f + g u``."""
        x = self.check_state(x)
        return self._fields(x)

    def _fields(self, x):
        m = self.model
        p, v = x[:4], x[4:]
        M = self._mass(x[3])
        c, s = math.cos(x[2]), math.sin(x[2])
        f = np.empty(8)
        f[0] = c * v[0] - s * v[1]
        f[1] = s * v[0] + c * v[1]
        f[2] = v[2]
        f[3] = v[3]
        f[4:] = np.linalg.solve(M, m.F @ v - m.coriolis_vector(p, v) - m.gravity(p))
        g = np.zeros((8, 3))
        g[4:] = np.linalg.solve(M, self.B_hat)
        return f, g

    def input_matrix(self, theta_p) -> np.ndarray:
        """P(theta_p) = g([5 7 8], :) (3 x 3), Appendix B line 518."""
        g = np.linalg.solve(self._mass(float(theta_p)), self.B_hat)
        return g[list(ROWS_W)]

    def g_tilde(self, theta_p) -> np.ndarray:
        """(g~16, g~26, g~36)(theta_p) of (5.1.3): row 6 of g P^-1."""
        g = np.linalg.solve(self._mass(float(theta_p)), self.B_hat)
        return np.linalg.solve(g[list(ROWS_W)].T, g[1])

    def g_tilde_derivative(self, theta_p) -> np.ndarray:
        """d/dtheta_p of `g_tilde` (exact: dM^-1 = -M^-1 M' M^-1)."""
        theta_p = float(theta_p)
        M = self._mass(theta_p)
        g = np.linalg.solve(M, self.B_hat)
        dg = -np.linalg.solve(M, self._mass_derivative(theta_p) @ g)
        P, dP = g[list(ROWS_W)], dg[list(ROWS_W)]
        gt = np.linalg.solve(P.T, g[1])
        # row = g6 P^-1  =>  d row = (dg6 - row dP) P^-1
        return np.linalg.solve(P.T, dg[1] - gt @ dP)

    # ------------------------------------------------------------------ (5.1.4)
    def drift(self, x) -> np.ndarray:
        """The zero-input (dvx, ddphi, ddtheta_p) = (f5, f7, f8)(x)."""
        f, _ = self.vector_fields(x)
        return f[[4 + r for r in ROWS_W]]

    def feedback(self, x, w) -> np.ndarray:
        """vin = w - (f5, f7, f8)(x)  (5.1.4; the author's ``uFB``)."""
        return self.check_input(w) - self.drift(x)

    def input_from_vin(self, x, vin) -> np.ndarray:
        """u = P(theta_p)^-1 vin, the body input (F_x, F_y, T_z) (5.1.2)."""
        x = self.check_state(x)
        return np.linalg.solve(self.input_matrix(x[3]), self.check_input(vin, "vin"))

    def body_input(self, x, w) -> np.ndarray:
        """u = P^-1 (w - f578(x)): the body input that realises w."""
        x = self.check_state(x)
        w = self.check_input(w)
        f, g = self._fields(x)
        P = g[[4 + r for r in ROWS_W]]
        return np.linalg.solve(P, w - f[[4 + r for r in ROWS_W]])

    def torques(self, x, w) -> np.ndarray:
        """Wheel torques (n_w,) realising w: w -> vin -> u = P^-1 vin -> tau = Lambda^+ u."""
        return self.model.Lambda_pinv @ self.body_input(x, w)

    # ------------------------------------------------------------------ T (5.1.7-13)
    def to_z(self, x) -> np.ndarray:
        """z = T(x): identity except z6 = vy - g~16 vx - g~26 dphi - g~36 dtheta_p."""
        x = self.check_state(x)
        z = x.copy()
        z[5] = x[5] - self.g_tilde(x[3]) @ x[[4, 6, 7]]
        return z

    def from_z(self, z) -> np.ndarray:
        """x = T^-1(z): vy = z6 + g~16 z5 + g~26 z7 + g~36 z8 (z4 = theta_p)."""
        z = self.check_state(z, "z")
        x = z.copy()
        x[5] = z[5] + self.g_tilde(z[3]) @ z[[4, 6, 7]]
        return x

    def z_dynamics(self, z, w) -> np.ndarray:
        """dz of (5.1.14-5.1.21) under the feedback (5.1.4).

        ``dz6 = f6 - g~.(f5, f7, f8) - (z5 g~16' + z7 g~26' + z8 g~36') z8`` with
        ``' = d/dtheta_p`` (Appendix B line 577: ``z(5) diff(gHat(6,1), t)``, and
        ``d theta_p/dt = z8``).
        """
        w = self.check_input(w)
        x = self.from_z(z)
        f, _ = self._fields(x)
        gt = self.g_tilde(x[3])
        dgt = self.g_tilde_derivative(x[3])
        zw = x[[4, 6, 7]]
        dz = np.empty(8)
        dz[:4] = f[:4]  # (5.1.14-17): cos(z3) z5 - sin(z3) x6, ... with x6 from T^-1
        dz[4], dz[6], dz[7] = w
        dz[5] = f[5] - gt @ f[[4, 6, 7]] - (dgt @ zw) * x[7]
        return dz

    # ------------------------------------------------------------------ (5.3.2)
    def dvy(self, x, w) -> np.ndarray:
        """dvy = f6 - g~.(f5, f7, f8) + g~.w  (5.3.2), the lateral acceleration under w."""
        x = self.check_state(x)
        w = self.check_input(w)
        f, g = self._fields(x)
        gt = self.g_tilde(x[3])
        return float(f[5] + gt @ (w - f[[4, 6, 7]]))

    def lateral_acceleration(self, x, w) -> float:
        """dvy under w from the unactuated row ``e^T (M dv + C v + G - F v) = 0``.

        The same value as `dvy` (5.3.2) by another route (one bias evaluation, no
        3 x 3 inverse): ``dvy = -e^T (M dv0 + C v + G - F v) / (e^T M e_vy)``,
        ``dv0 = (w1, 0, w2, w3)``.  No validation (hot path); see `dvy`.
        """
        x = np.asarray(x, dtype=float)
        m = self.model
        p, v = x[:4], x[4:]
        M = self._mass(x[3])
        dv0 = np.array([w[0], 0.0, w[1], w[2]])
        h = M @ dv0 + m.coriolis_vector(p, v) + m.gravity(p) - m.F @ v
        return float(-(self.e_unact @ h) / (self.e_unact @ M[:, 1]))

    def dvy_ss(self, x, w=None) -> float:
        """Steady-state lateral acceleration f_dvy,ss: (5.3.2) with dtheta_p = 0, w3 = 0.

        ``w1, w2`` are taken from ``w`` (default 0; the equilibria of 5.3 have
        w = 0).  They do not enter for layouts with ``g~16 = g~26 = 0``.
        """
        x = np.array(self.check_state(x))
        w = np.zeros(3) if w is None else np.array(self.check_input(w))
        x[7] = 0.0
        w[2] = 0.0
        return self.dvy(x, w)

    def lean_coefficients(self, x, w):
        """Trig coefficients of dvy as a function of theta_p (rest of x fixed).

        ``dvy(theta_p) = (c_n . b(theta_p)) / (c_d . b(theta_p))`` with
        ``b = (1, cos, sin, sin^2, sin cos)`` (`trig_basis`): from the
        unactuated row ``e^T (M dv + C v + G - F v) = 0`` (module notes),
        ``c_n . b = -e^T (M dv0 + C v + G - F v)`` with ``dv0 = (w1, 0, w2, w3)``
        and ``c_d . b = e^T M e_vy``.  Exact: the model depends on theta_p only
        through these functions.

        Returns
        -------
        c_n, c_d : (5,) ndarrays
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (8,) or not np.all(np.isfinite(x)):
            raise DomainError(f"x: expected a finite 8-vector state, got {x.tolist()}")
        w = self.check_input(w)
        m = self.model
        v = x[4:]
        dv0 = np.array([w[0], 0.0, w[1], w[2]])
        Fv = m.F @ v
        num = np.empty(len(_BASIS_ANGLES))
        for k, t in enumerate(_BASIS_ANGLES):
            p = np.array([x[0], x[1], x[2], t])
            h = self._mass(t) @ dv0 + m.coriolis_vector(p, v) + m.gravity(p) - Fv
            num[k] = -self.e_unact @ h
        c_n = _BASIS_INV @ num
        c_d = np.einsum("i,kij->kj", self.e_unact, self._M_coef)[:, 1]
        return c_n, c_d

    def dvy_dtheta(self, x, w) -> float:
        """d dvy / d theta_p at fixed (x without theta_p, w) (the author's ``fsolve_dfun``)."""
        x = self.check_state(x)
        c_n, c_d = self.lean_coefficients(x, w)
        b, db = trig_basis(x[3]), trig_basis_derivative(x[3])
        n, d = c_n @ b, c_d @ b
        return float((c_n @ db * d - n * (c_d @ db)) / (d * d))

    # ------------------------------------------------------------------ 5.3 lean
    def lean_for(self, x, w3, dvy, bound: float | None = None) -> float:
        """theta_p = f^-1(x, w3, dvy): the lean giving lateral acceleration dvy.

        See `cmd_drake.control.steady_state.lean_for` (bracketed root find over
        ``|theta_p| <= bound``, default pi/2, with the existence condition (5.3.6)
        checked).
        """
        from cmd_drake.control.steady_state import lean_for
        return lean_for(self, x, w3, dvy, bound=bound)

    def steady_lean(self, x, dvy: float = 0.0, bound: float | None = None) -> float:
        """theta_p,ss = f^-1_dvy,ss(dvy) at the velocities of x (5.3.12); see
        `cmd_drake.control.steady_state.steady_lean`."""
        from cmd_drake.control.steady_state import steady_lean
        return steady_lean(self, x, dvy, bound=bound)
