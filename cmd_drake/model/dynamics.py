"""The CMD dynamics in positions and body-frame velocities (thesis 3.2, Appendix A.3).

    M(p) dv + C(p, v) v + G(p) = F v + B tau                      (3.2.34)

with ``p = (x, y, phi, theta_p)`` and ``v = (vx, vy, dphi, dtheta_p)``.

Derivation (general n_w; it reproduces Appendix A.3 and the author's model).
The generalised coordinates are ``q = (x, y, phi, theta_p, theta_1..n, Omega_1..n)``;
the no-slip and rolling constraints (3.1.5, 3.1.7) give every wheel and roller
rate as a *constant* linear function of ``v``: ``dtheta_i = a_i . v`` with
``a_i = -(cot alpha_i, 1, l_i, 0) / r_w`` and ``dOmega_i = b_i . v`` with
``b_i = (1 / (r_r sin alpha_i), 0, 0, 0)``.  The rollers are massless.  The
kinetic energy splits into the part of the bodies that move with the base,

    T_b = 1/2 v^T M_b(theta_p) v          (pendulum, wheel centres, wheel yaw)

and the wheel spin ``T_s = 1/2 I_wx sum_i (a_i . v)^2``.  Projecting the
Lagrange-d'Alembert equations onto the admissible velocities (the nullspace
Phi of the constraints, 3.2.18-3.2.35) gives, because ``(vx, vy, dphi)`` are the
body velocities of SE(2), the Hamel equations of ``T_b`` plus the constant
spin inertia ``M_s = I_wx sum_i a_i a_i^T``:

    M = M_b(theta_p) + M_s
    C(p, v) = 1/2 (M_b' dtheta_p + (M_b' v) e_4^T - e_4 (M_b' v)^T) + S(M_b v)

where ``M_b' = dM_b/dtheta_p`` and ``S(mu)`` is the skew-symmetric SE(2)
coadjoint term (rows ``-dphi mu_y``, ``dphi mu_x``, ``vx mu_y - vy mu_x``).  With
this choice ``dM/dt - 2C`` is skew-symmetric.  ``C`` is not unique; only
``C v`` is fixed by the physics (the author's Christoffel-based C of A.3
differs entrywise but gives the same ``C v``).

Friction (3.2.14, Appendix B ``Q_fric``): wheel joint ``k_vw (dtheta_i - dtheta_p)``,
rolling ``-k_rw dtheta_i``, the roller joint's reaction ``k_vr cos(alpha_i) dOmega_i``
on each wheel and the axial load ``k_vr sin(alpha_i) dOmega_i / (r_r - r_w)``
along the body x axis.  The roller's own term ``-k_vr dOmega_i`` is included
only with ``params.roller_self_friction`` (the text's variant).  The result is
the constant matrix F with ``Q_friction = F v``.  F is not symmetric (the
roller-joint reactions), but it is dissipative for the prototype.
"""

from __future__ import annotations

import math

import numpy as np

from cmd_drake.model import kernels as _kernels
from cmd_drake.model.kinematics import CmdKinematics
from cmd_drake.params import CmdParameters


class CmdModel:
    """Dynamics of a CMD with ``n_w >= 3`` wheels (pure math, no Simulator).

    Every method takes plain numpy arrays.  ``p`` is the pose (4,), ``v`` the
    body velocity (4,), ``tau`` the wheel torques (n_w,).  The float methods are
    optimised for speed; `forward_dynamics_generic` evaluates the same
    equations for any Drake scalar type (AutoDiffXd, Expression).
    """

    def __init__(self, params: CmdParameters | None = None):
        params = params if params is not None else CmdParameters.prototype()
        params.validate()
        self.params = params
        self.kinematics = CmdKinematics(params)
        P = params
        n = P.n_w
        self.n_w = n
        k = self.kinematics
        l = k.l

        # Wheel-rate rows a_i (n x 4) and the spin inertia M_s.
        A = np.zeros((n, 4))
        A[:, :3] = k.wheel_matrix
        self._A = A
        M_spin = P.I_wx * A.T @ A
        self.M_spin = 0.5 * (M_spin + M_spin.T)  # exactly symmetric

        # Constant parts of M_b.
        self._m_t = P.m_p + n * P.m_w
        self._mw_sum_l = P.m_w * float(np.sum(l))
        self._J0 = n * P.I_wyz + P.m_w * float(np.sum(l ** 2))
        self._mphp = P.m_p * P.h_p
        k_text = 2.0 if P.pendulum_inertia == "text" else 1.0
        self._k_text = k_text
        # J(theta) = J0 + I_pbz + (I_pby - I_pbz + k m_p h_p^2) sin^2
        self._J_s2 = P.I_pby - P.I_pbz + k_text * P.m_p * P.h_p ** 2
        self._M44 = P.I_pbx + k_text * P.m_p * P.h_p ** 2
        self._mgh = P.m_p * P.g * P.h_p
        Ms = self.M_spin
        self._mass_consts = (Ms[0, 0] + self._m_t, Ms[0, 1], Ms[0, 2], Ms[1, 1] + self._m_t,
                             Ms[1, 2] + self._mw_sum_l, self._M44,
                             Ms[2, 2] + self._J0 + P.I_pbz)

        # Input map (3.2.28): u = Lambda tau; B = [Lambda; -1^T] = B_hat Lambda.
        self.Lambda = k.wheel_matrix.T.copy()  # (3 x n) = -(1/r_w)[cot; 1; l]
        self.B = np.vstack([self.Lambda, -np.ones((1, n))])
        self.B_hat = np.vstack([np.eye(3), [[0.0, P.r_w, 0.0]]])
        # rank(Lambda) = 3 is checked by CmdParameters.validate().
        self.Lambda_pinv = np.linalg.pinv(self.Lambda)

        # Friction F (constant).
        e4 = np.array([0.0, 0.0, 0.0, 1.0])
        sin_a, cos_a = k.sin_alpha, k.cos_alpha
        Bq = np.zeros((n, 4))
        Bq[:, 0] = 1.0 / (P.r_r * sin_a)  # roller rates b_i
        F = np.zeros((4, 4))
        for i in range(n):
            a, b = A[i], Bq[i]
            # generalised force on theta_i, as a row acting on v
            q_theta = -P.k_rw * a + P.k_vw * (e4 - a) + P.k_vr * cos_a[i] * b
            F += np.outer(a, q_theta)
            F += np.outer(e4, P.k_vw * (a - e4))
            F[0, :] += P.k_vr * sin_a[i] / (P.r_r - P.r_w) * b
            if P.roller_self_friction:
                F += np.outer(b, -P.k_vr * b)
        self.F = F
        self._rows_wheel = A
        self._rows_roller = Bq
        self._kernel_constants = self.kernel_constants()
        #: The model as `cmd_drake.model.kernels.plant_derivative` takes it.
        self.kernel_pack = _kernels.pack(self._kernel_constants, F, self.B, A)

    def kernel_constants(self) -> np.ndarray:
        """The model's constants as the compiled kernels take them
        (`cmd_drake.model.kernels`, indices ``MPHP ... MJ0``)."""
        return np.array([self._mphp, self._m_t, self._mw_sum_l, self._J_s2, self._mgh,
                         *self._mass_consts], dtype=float)

    # ------------------------------------------------------------------ M, C, G
    def mass_matrix(self, p) -> np.ndarray:
        """M(p) of (3.2.34), symmetric positive definite (Appendix A.3)."""
        return self._mass_matrix_theta(float(p[3]))

    def _mass_matrix_theta(self, theta_p):
        s, c = math.sin(theta_p), math.cos(theta_p)
        M = self.M_spin.copy()
        hs, hc = self._mphp * s, self._mphp * c
        M[0, 0] += self._m_t
        M[1, 1] += self._m_t
        M[0, 2] += hs
        M[2, 0] += hs
        M[1, 2] += self._mw_sum_l
        M[2, 1] += self._mw_sum_l
        M[1, 3] -= hc
        M[3, 1] -= hc
        M[2, 2] += self._J0 + self.params.I_pbz + self._J_s2 * s * s
        M[3, 3] += self._M44
        return M

    def _dMb_dtheta(self, theta_p):
        s, c = math.sin(theta_p), math.cos(theta_p)
        D = np.zeros((4, 4))
        D[0, 2] = D[2, 0] = self._mphp * c
        D[1, 3] = D[3, 1] = self._mphp * s
        D[2, 2] = 2.0 * self._J_s2 * s * c
        return D

    def coriolis(self, p, v) -> np.ndarray:
        """C(p, v), chosen so that dM/dt - 2C is skew-symmetric (see module doc)."""
        theta_p = float(p[3])
        v = np.asarray(v, dtype=float)
        D = self._dMb_dtheta(theta_p)
        Dv = D @ v
        C = 0.5 * D * v[3]
        C[:, 3] += 0.5 * Dv
        C[3, :] -= 0.5 * Dv
        mu = (self._mass_matrix_theta(theta_p) - self.M_spin) @ v
        C[0, 2] -= mu[1]
        C[1, 2] += mu[0]
        C[2, 0] += mu[1]
        C[2, 1] -= mu[0]
        return C

    def coriolis_vector(self, p, v) -> np.ndarray:
        """C(p, v) v."""
        return self.coriolis(p, v) @ np.asarray(v, dtype=float)

    def gravity(self, p) -> np.ndarray:
        """G(p) = (0, 0, 0, -g h_p m_p sin(theta_p))  (A.3.3)."""
        return np.array([0.0, 0.0, 0.0, -self._mgh * math.sin(float(p[3]))])

    def friction(self) -> np.ndarray:
        """F of (3.2.34), constant: the friction generalised force is ``F v``."""
        return self.F.copy()

    def input_matrix(self) -> np.ndarray:
        """B (4 x n_w), column i = (-cot alpha_i / r_w, -1/r_w, -l_i/r_w, -1)."""
        return self.B.copy()

    def input_map(self) -> np.ndarray:
        """Lambda (3 x n_w) of (3.2.28): u = Lambda tau = (x force, y force, yaw
        torque) on the body; B = B_hat Lambda with B_hat = [I_3; 0 r_w 0]."""
        return self.Lambda.copy()

    # ------------------------------------------------------------------ dynamics
    def generalized_force_residual(self, p, v, dv):
        """h = M dv + C v + G - F v (what B tau must equal)."""
        v = np.asarray(v, dtype=float)
        return (self.mass_matrix(p) @ np.asarray(dv, dtype=float) + self.coriolis_vector(p, v)
                + self.gravity(p) - self.F @ v)

    def generalized_force_residuals(self, p, v, dv) -> np.ndarray:
        """`generalized_force_residual` of N samples at once: ``p``, ``v``,
        ``dv`` are (N, 4) arrays (one sample a row), the result (N, 4); the
        same terms as `mass_matrix`, `coriolis` and `gravity`, batched."""
        p, v, dv = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (p, v, dv))
        th = p[:, 3]
        s, c = np.sin(th), np.cos(th)
        n = len(th)
        hs, hc = self._mphp * s, self._mphp * c
        Mb = np.zeros((n, 4, 4))                 # M - M_spin (`_mass_matrix_theta`)
        Mb[:, 0, 0] = Mb[:, 1, 1] = self._m_t
        Mb[:, 0, 2] = Mb[:, 2, 0] = hs
        Mb[:, 1, 2] = Mb[:, 2, 1] = self._mw_sum_l
        Mb[:, 1, 3] = Mb[:, 3, 1] = -hc
        Mb[:, 2, 2] = self._J0 + self.params.I_pbz + self._J_s2 * s * s
        Mb[:, 3, 3] = self._M44
        D = np.zeros((n, 4, 4))                  # dM/dtheta_p (`_dMb_dtheta`)
        D[:, 0, 2] = D[:, 2, 0] = hc
        D[:, 1, 3] = D[:, 3, 1] = hs
        D[:, 2, 2] = 2.0 * self._J_s2 * s * c
        Dv = np.einsum("nij,nj->ni", D, v)
        C = 0.5 * D * v[:, 3, None, None]        # `coriolis`
        C[:, :, 3] += 0.5 * Dv
        C[:, 3, :] -= 0.5 * Dv
        mu = np.einsum("nij,nj->ni", Mb, v)
        C[:, 0, 2] -= mu[:, 1]
        C[:, 1, 2] += mu[:, 0]
        C[:, 2, 0] += mu[:, 1]
        C[:, 2, 1] -= mu[:, 0]
        h = np.einsum("nij,nj->ni", Mb + self.M_spin, dv) + np.einsum("nij,nj->ni", C, v)
        h[:, 3] -= self._mgh * s
        return h - v @ self.F.T

    def forward_dynamics(self, p, v, tau) -> np.ndarray:
        """dv = M^-1 (F v + B tau - C v - G)  (3.2.36)."""
        theta_p = float(p[3])
        v = np.asarray(v, dtype=float)
        r = (self.F @ v + self.B @ np.asarray(tau, dtype=float)).tolist()
        return np.array(self._dv_scalar(math.sin(theta_p), math.cos(theta_p), *v.tolist(), *r))

    def _dv_scalar(self, s, c, vx, vy, w, dth, r0, r1, r2, r3):
        """dv from ``r = F v + B tau`` in scalars, for ``s, c = sin, cos(theta_p)``:
        subtract C v + G (written out), then solve with M(theta_p) by block
        elimination, exploiting its sparsity

            M = [[a, b, c, 0], [b, d, e, f], [c, e, J, 0], [0, f, 0, k]]

        (c, J, f depend on theta_p): eliminate the pitch row, then solve the
        symmetric 3x3 system by cofactors (cheaper than a LAPACK call here).
        The one implementation of the float dynamics: `forward_dynamics`,
        `plant_derivative` and the sensors' specific force all call it.  The
        arithmetic is the compiled `cmd_drake.model.kernels.dv_scalar`.
        """
        return _kernels.dv_scalar(self._kernel_constants, s, c, vx, vy, w, dth, r0, r1, r2, r3)

    def plant_derivative(self, s, tau, wheel_angles: bool = True) -> np.ndarray:
        """d/dt of the plant state ``s = [p, v(, theta_1..n)]`` in one compiled
        float evaluation (the Simulator's hot path, `cmd_drake.model.kernels`;
        equal to `state_derivative` plus the wheel rates ``a_i . v``).  ``s``
        and ``tau`` are float arrays."""
        s = np.asarray(s, dtype=float)
        out = np.empty(8 + self.n_w if wheel_angles else 8)
        _kernels.plant_derivative(s, np.asarray(tau, dtype=float), self.kernel_pack,
                                  bool(wheel_angles), out)
        return out

    def state_derivative(self, x, tau) -> np.ndarray:
        """d/dt [p, v] (8,) for the state x = [p, v]."""
        x = np.asarray(x, dtype=float)
        phi = x[2]
        c, s = math.cos(phi), math.sin(phi)
        vx, vy = x[4], x[5]
        out = np.empty(8)
        out[0] = c * vx - s * vy
        out[1] = s * vx + c * vy
        out[2] = x[6]
        out[3] = x[7]
        out[4:] = self.forward_dynamics(x[:4], x[4:], tau)
        return out

    def forward_dynamics_generic(self, p, v, tau, q=None):
        """`forward_dynamics` for any scalar type (float, AutoDiffXd, Expression):
        uses only ``pydrake.math`` functions, so derivatives propagate.  ``q``
        (4), optional: an external generalised force added to the right-hand
        side (a push, `cmd_drake.model.disturbance`)."""
        from pydrake.math import cos, inv, sin
        theta_p = p[3]
        s, c = sin(theta_p), cos(theta_p)
        vx, vy, w, dth = v[0], v[1], v[2], v[3]
        hs, hc = self._mphp * s, self._mphp * c
        M = np.array(self.M_spin, dtype=object)
        M[0, 0] += self._m_t
        M[1, 1] += self._m_t
        M[0, 2] = M[0, 2] + hs
        M[2, 0] = M[2, 0] + hs
        M[1, 2] += self._mw_sum_l
        M[2, 1] += self._mw_sum_l
        M[1, 3] = M[1, 3] - hc
        M[3, 1] = M[3, 1] - hc
        M[2, 2] = M[2, 2] + self._J0 + self.params.I_pbz + self._J_s2 * s * s
        M[3, 3] += self._M44
        mu_x = self._m_t * vx + hs * w
        mu_y = self._m_t * vy + self._mw_sum_l * w - hc * dth
        ds = 2.0 * self._J_s2 * s * c
        bias = np.array([
            hc * w * dth - w * mu_y,
            hs * dth * dth + w * mu_x,
            (hc * vx + ds * w) * dth + vx * mu_y - vy * mu_x,
            -(hc * vx * w + 0.5 * ds * w * w) - self._mgh * s,
        ], dtype=object)
        rhs = self.F @ np.asarray(v, dtype=object) + self.B @ np.asarray(tau, dtype=object) - bias
        if q is not None:
            rhs = rhs + np.asarray(q, dtype=object)
        return inv(M) @ rhs

    # ------------------------------------------------------------------ energy
    def energy(self, x) -> float:
        """Total mechanical energy 1/2 v^T M v + m_p g h_p cos(theta_p)."""
        x = np.asarray(x, dtype=float)
        v = x[4:8]
        return 0.5 * v @ self.mass_matrix(x[:4]) @ v + self._mgh * math.cos(x[3])

    def friction_power(self, v) -> float:
        """Power of the friction forces, v^T F v (negative: dissipated)."""
        v = np.asarray(v, dtype=float)
        return float(v @ self.F @ v)

    def motor_power(self, v, tau) -> float:
        """Mechanical motor power v^T B tau = sum tau_i (dtheta_i - dtheta_p)."""
        v = np.asarray(v, dtype=float)
        return float(v @ self.B @ np.asarray(tau, dtype=float))

    # ------------------------------------------------------------------ inverse
    def inverse_dynamics(self, p, v, dv):
        """Least-norm wheel torques realising dv, and the unactuated residual.

        The generalised force ``h = M dv + C v + G - F v`` must equal
        ``B tau = B_hat u`` with ``u = Lambda tau`` (3.2.28-29).  Its first three
        rows fix ``u``; ``tau = Lambda^+ u`` is the least-norm choice.  The fourth
        row is not independently actuated: ``residual = h_4 - r_w h_2`` is zero
        exactly when dv is dynamically feasible.

        Returns
        -------
        tau : (n_w,) ndarray
        residual : float
        """
        h = self.generalized_force_residual(p, v, dv)
        u = h[:3]
        return self.Lambda_pinv @ u, float(h[3] - self.params.r_w * h[1])

    def allocate(self, u, tau_max=None, ridge=1e-9):
        """Wheel torques for the body input ``u = (F_x, F_y, T_z)`` (3.2.28-30).

        Without a limit, the least-norm ``Lambda^+ u``.  With ``tau_max``, the
        torque-limited least squares ``min |Lambda tau - u|^2`` subject to
        ``|tau_i| <= tau_max`` (with a tiny ridge on ``|tau|^2`` to pick the
        least-norm solution among ties), solved by scipy's bounded least squares.
        """
        u = np.asarray(u, dtype=float)
        tau = self.Lambda_pinv @ u
        if tau_max is None or np.all(np.abs(tau) <= tau_max):
            return tau
        from scipy.optimize import lsq_linear
        n = self.n_w
        A = np.vstack([self.Lambda, math.sqrt(ridge) * np.eye(n)])
        b = np.concatenate([u, np.zeros(n)])
        res = lsq_linear(A, b, bounds=(-tau_max, tau_max), method="bvls")
        return res.x

    def wheel_rates(self, v):
        """dtheta_i (relative to the yaw frame) for body velocity v."""
        return self._A @ np.asarray(v, dtype=float)
