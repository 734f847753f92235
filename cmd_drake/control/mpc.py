"""Dual-mode model predictive position control of the CMD (thesis chapter 6), pure math.

Everything here is numpy/scipy and Drake's Riccati solver; no Simulator.  The
controller system that solves the QP online is `cmd_drake.systems.mpc`.

Prediction model (6.1.1)
------------------------
The plant (3.2.34) is linearised at the upright origin
(`cmd_drake.control.lqr.linearize_upright`) and discretised exactly for a
zero-order hold at ``Ts`` (`cmd_drake.control.lqr.zoh_discretize`), giving
``x[k+1] = A x[k] + B tau[k]`` (8 states, n_w wheel torques).  The error is
formed as for the LQR (`tracking_error`): the position error in the body frame
(the model is invariant under planar translation and rotation, so the design
at ``phi = 0`` holds at any yaw), the yaw error wrapped.

Ts = 20 ms (50 Hz) is not printed in the extracted text; it follows from 6.2:
the regulation response "taking 0.56 s ... to enter S_MAS" is matched by
"n_r = n_c = 28" steps, 0.56 / 28 = 0.02 s.

Dual-mode law (6.1.2-6.1.5) and the pseudo-reference
-----------------------------------------------------
``K`` and ``P`` are the discrete LQR gain and DARE solution of ``(A, B, Q, R)``
(Drake ``DiscreteTimeLinearQuadraticRegulator``).  Around an artificial
steady state ``x_s = x_r + E delta`` (``E = [I3; 0]``: a pose offset
``delta`` from the reference, at rest and upright; every such pose is an
equilibrium of the linear model with zero torque) the predicted inputs are

    u_i = -K e_i + c_i     (i < n_c),      u_i = -K e_i     (i >= n_c),
    e_i = x_i - x_s,       e_{i+1} = Phi e_i + B c_i,   Phi = A - B K.

The ``c_i`` are the thesis' perturbations from the unconstrained optimum
(``c_k`` of (6.1.2)); ``delta`` is the pseudo-reference of Simon [120], which
the thesis shows equivalent to its constant tail perturbation ``c_inf``
(Dughman [121]; ``r~ = C (I - Phi)^-1 B c_inf + r``): here ``c_inf = K E delta``
is what the tail adds to the LQR about the true reference.  It keeps the QP
feasible for any reference distance (without it the thesis finds steps
limited to about 0.1 m at n_c = 10).

Cost (6.1.13-6.1.20, the closed-loop paradigm)
----------------------------------------------
Because ``K`` is the LQR gain of ``(Q, R)``, the infinite-horizon cost of the
predicted loop about ``x_s`` collapses to (Rossiter's closed-loop paradigm;
the cross terms vanish)

    sum_{i>=0} e_i' Q e_i + u_i' R u_i = e_0' P e_0 + sum_{i<n_c} c_i' (R + B' P B) c_i,

``P`` the terminal cost.  To it are added the offset cost of the
pseudo-reference ``delta' W delta + lambda |delta|_1`` and the slack penalties
(below).  The L1 term is an exact penalty: with ``lambda`` at least
``lambda_min = max over the terminal set of |2 E' P e|_inf`` (one LP per
sign and pose coordinate, `MpcDesign.lambda_min`), the QP's optimum is
``delta = 0, c = 0`` for every state in the terminal set, i.e. the MPC's first
move *is* the LQR's there (test_mpc checks it to solver tolerance).

Constraints (6.1.29-6.1.31)
---------------------------
* Hard wheel torques ``|u_i| <= tau_max`` (0.1 N m) for ``i < n_c``;
* softened outputs ``|y_i| <= y_max + s_h`` for ``1 <= i <= n_c``, ``y =
  (theta_p, vx, vy, dphi)``, one slack per output shared over the horizon
  (the thesis' option 3 of 6.1.6);
* the terminal set: ``e_{n_c}`` in the maximal admissible set ``O_inf`` of the
  tail ``e+ = Phi e`` under ``|K e| <= tau_max`` (hard) and ``|C_y e| <=
  y_max`` (its output rows softened by one shared slack ``s_inf`` per output,
  heavily weighted, the thesis' ``s_inf``).

``O_inf`` is the polytope of Gilbert and Tan (6.1.31,
`cmd_drake.control.terminal_set.maximal_admissible_set`); inside it the
dual-mode controller switches to the LQR (mode 2) without solving the QP.

Condensed QP
------------
Decision vector ``z = [c_0 .. c_{n_c-1} (n_c n_w), delta (3), t (3), s_h (4),
s_inf (4)]`` (``t >= |delta|`` the L1 epigraph).  With ``e_hat`` the error
against the true reference (so ``e_0 = e_hat - E delta``)::

    min 0.5 z' H z + (g0 + G_e e_hat)' z      s.t.  lb0 + L_e e_hat <= A z <= ub0 + U_e e_hat,
                                                      z_lb <= z <= z_ub.

``H``, ``A`` and the bounds' matrices are constant: each control step only
the linear cost and the constraint bounds change (`CondensedQp.update`),
which is what `cmd_drake.systems.mpc` pushes into its MathematicalProgram.

The thesis' own construction (reference preview over ``n_r`` samples, ``c_inf``,
the maximal admissible set of the autonomous model, the slack schemes) is
`cmd_drake.control.mpc_preview`; this one stays as the ``pseudo_reference``
formulation (``diagrams/mpc_balance.yaml``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np

from cmd_drake.control.regulation import regulation_error
from cmd_drake.control.terminal_set import AdmissibleSet, maximal_admissible_set
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_number, check_rate

#: Control rate (Hz): Ts = 20 ms, inferred from 6.2 (0.56 s = 28 steps).
DEFAULT_RATE_HZ = 50.0
#: Control horizon n_c (thesis 6.1.9, Figs 6.5-6.10).
DEFAULT_NC = 10
#: Wheel torque limit (N m), 6.1.6.
DEFAULT_TORQUE_LIMIT = 0.1
#: The aggressive weights of diagrams/balance_aggressive.yaml (x, y, phi, theta_p, vx, vy, dphi, dtheta_p).
AGGRESSIVE_Q_DIAG = (10.0, 10.0, 10.0, 1.0, 0.1, 0.1, 0.1, 0.1)
AGGRESSIVE_R = 0.01
#: Softened output constraints: names, state indices and default limits.  The
#: thesis' values are not in the extracted text; these are our choices
#: (the planner's 1 m/s and 4 rad/s of ../shared/data, a 0.3 rad lean).
OUTPUT_NAMES = ("theta_p", "vx", "vy", "dphi")
OUTPUT_INDICES = (3, 4, 5, 6)
DEFAULT_OUTPUT_LIMITS = (0.3, 1.0, 1.0, 4.0)
#: Slack penalties (linear, quadratic).  The thesis (6.1.6) weights per-step
#: slacks near zero and shared ones very large; our horizon slack is shared over
#: all n_c steps, so it is weighted firmly (with (1, 10) the x step of Fig 6.7
#: overshot vx = 1 m/s by 39 %; with these it stays within 0.1 %), the
#: terminal-set slack heavier still.
DEFAULT_SLACK_WEIGHTS = (1.0e2, 1.0e3)
DEFAULT_TERMINAL_SLACK_WEIGHTS = (1.0e4, 1.0e4)
#: Quadratic offset weight of the pseudo-reference (W, times I3).
DEFAULT_OFFSET_WEIGHT = 100.0
#: lambda = this factor times lambda_min (exact L1 penalty, module docstring).
DEFAULT_LAMBDA_MARGIN = 1.5

#: The regulation error the LQR and the MPC share.
tracking_error = regulation_error


# ----------------------------------------------------------------------------
# Settings
# ----------------------------------------------------------------------------
def _pair(where, value):
    value = tuple(float(v) for v in value)
    if len(value) != 2 or not all(math.isfinite(v) and v >= 0 for v in value):
        raise ParameterError(f"{where}: must be two finite numbers >= 0 (linear, quadratic), "
                             f"got {value!r}")
    if value[1] <= 0:
        raise ParameterError(f"{where}: the quadratic weight must be positive, got {value[1]!r}")
    return value


@dataclass
class MpcSettings:
    """Tuning of the dual-mode MPC (see the module docstring).

    Attributes
    ----------
    Q : 8 numbers, the state weight's diagonal (x, y, phi, theta_p, vx, vy, dphi, dtheta_p).
    R : input weight ``R I``.
    rate_hz : control rate 1/Ts (Hz).
    nc : control horizon n_c (number of free perturbations c_i).
    torque_limit : hard wheel torque limit (N m).
    output_limits : limits of (theta_p, vx, vy, dphi) (rad, m/s, m/s, rad/s);
        ``inf`` drops a constraint.
    slack_weights, terminal_slack_weights : (linear, quadratic) penalties of the
        horizon and terminal-set slacks.
    offset_weight : quadratic weight W of the pseudo-reference offset.
    lambda_margin : L1 offset weight as a multiple (>= 1) of `MpcDesign.lambda_min`.
    mas_max_steps : cap on the Gilbert-Tan recursion.
    """

    Q: Tuple[float, ...] = AGGRESSIVE_Q_DIAG
    R: float = AGGRESSIVE_R
    rate_hz: float = DEFAULT_RATE_HZ
    nc: int = DEFAULT_NC
    torque_limit: float = DEFAULT_TORQUE_LIMIT
    output_limits: Tuple[float, ...] = DEFAULT_OUTPUT_LIMITS
    slack_weights: Tuple[float, float] = DEFAULT_SLACK_WEIGHTS
    terminal_slack_weights: Tuple[float, float] = DEFAULT_TERMINAL_SLACK_WEIGHTS
    offset_weight: float = DEFAULT_OFFSET_WEIGHT
    lambda_margin: float = DEFAULT_LAMBDA_MARGIN
    mas_max_steps: int = 200

    def validate(self):
        q = np.asarray(self.Q, dtype=float).ravel()
        if q.shape != (8,) or not np.all(np.isfinite(q)) or np.any(q < 0):
            raise ParameterError(f"Q: must be 8 finite numbers >= 0, got {list(self.Q)!r}")
        for name in ("R", "torque_limit", "offset_weight"):
            check_number(name, getattr(self, name), positive=True)
        check_rate("rate_hz", self.rate_hz, error=ParameterError)
        if isinstance(self.nc, bool) or not isinstance(self.nc, int) or self.nc < 1:
            raise ParameterError(f"nc: must be an integer >= 1, got {self.nc!r}")
        if isinstance(self.mas_max_steps, bool) or not isinstance(self.mas_max_steps, int) \
                or self.mas_max_steps < 1:
            raise ParameterError(f"mas_max_steps: must be an integer >= 1, "
                                 f"got {self.mas_max_steps!r}")
        lim = tuple(float(v) for v in self.output_limits)
        if len(lim) != len(OUTPUT_NAMES) or any(math.isnan(v) or not v > 0 for v in lim):
            raise ParameterError(f"output_limits: must be {len(OUTPUT_NAMES)} positive numbers "
                                 f"({', '.join(OUTPUT_NAMES)}; inf for none), got {lim!r}")
        _pair("slack_weights", self.slack_weights)
        _pair("terminal_slack_weights", self.terminal_slack_weights)
        if not (math.isfinite(self.lambda_margin) and self.lambda_margin >= 1.0):
            raise ParameterError(f"lambda_margin: must be a finite number >= 1, "
                                 f"got {self.lambda_margin!r}")

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz


# ----------------------------------------------------------------------------
# Design
# ----------------------------------------------------------------------------
@dataclass
class CondensedQp:
    """``min 0.5 z'Hz + g'z + const`` s.t. ``lb <= A z <= ub``, ``z_lb <= z <= z_ub``
    with ``g = g0 + G_e e``, ``const = e' P e``, ``lb = lb0 + L_e e``, ``ub = ub0 + U_e e``
    (``e`` the error against the true reference; module docstring).
    ``hard_first``: mask of the slack variables that a back end first holds at
    zero, solving the softened QP only when that one is infeasible (None: off;
    `cmd_drake.control.qp_solvers.HardFirstQp`).  ``priced_H``: the Hessian of
    the softened QP solved instead when the state is within the true output
    limits (not a recovery; None: the softened QP always)."""

    H: np.ndarray
    g0: np.ndarray
    G_e: np.ndarray
    A: np.ndarray
    lb0: np.ndarray
    ub0: np.ndarray
    L_e: np.ndarray
    U_e: np.ndarray
    z_lb: np.ndarray
    z_ub: np.ndarray
    P: np.ndarray
    hard_first: Optional[np.ndarray] = None
    priced_H: Optional[np.ndarray] = None

    def update(self, e):
        """``(g, lb, ub, const)`` for the error ``e`` (8)."""
        e = np.asarray(e, dtype=float)
        return (self.g0 + self.G_e @ e, self.lb0 + self.L_e @ e, self.ub0 + self.U_e @ e,
                float(e @ self.P @ e))

    def cost(self, z, e) -> float:
        """The full cost ``0.5 z'Hz + g'z + const`` at ``z`` for the error ``e``."""
        g, _, _, const = self.update(e)
        return float(0.5 * z @ self.H @ z + g @ z + const)

    def violation(self, z, e) -> float:
        """Largest violation of the constraints at ``z`` (0 if feasible)."""
        _, lb, ub, _ = self.update(e)
        Az = self.A @ z
        return float(max(0.0, np.max(lb - Az), np.max(Az - ub), np.max(self.z_lb - z),
                         np.max(z - self.z_ub)))


@dataclass
class MpcDesign:
    """The dual-mode MPC of `design_mpc` (module docstring).

    Attributes
    ----------
    settings : MpcSettings
    A, B : (8, 8), (8, n_w) the ZOH prediction model at ``Ts``.
    K, P : the LQR gain (``u = -K e``) and the DARE solution (terminal cost).
    Phi : ``A - B K``.
    terminal_set : AdmissibleSet of the tail (torque and output rows).
    lambda_min : smallest exact L1 offset weight; ``lam`` the one used.
    qp : CondensedQp.
    n_w, nc : sizes; the slices of z: ``c``, ``delta``, ``t``, ``s_h``, ``s_inf``.
    """

    settings: MpcSettings
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    P: np.ndarray
    Phi: np.ndarray
    terminal_set: AdmissibleSet
    lambda_min: float
    lam: float
    qp: CondensedQp
    n_w: int
    nc: int
    slices: dict = field(default_factory=dict)

    @property
    def n_z(self) -> int:
        return self.qp.H.shape[0]

    @property
    def dt(self) -> float:
        return self.settings.dt

    # -- mode 2 ----------------------------------------------------------
    def in_terminal_set(self, e, tol: float = 1e-9) -> bool:
        """Whether the error ``e`` lies in the terminal set (the LQR is then optimal)."""
        return self.terminal_set.contains(np.asarray(e, dtype=float), tol)

    def lqr_input(self, e) -> np.ndarray:
        """``-K e``: the mode-2 law."""
        return -self.K @ np.asarray(e, dtype=float)

    # -- the controller's interface (shared with PreviewMpcDesign) ------------
    formulation = "pseudo_reference"

    def parameter(self, x, x_ref=None, preview=None) -> np.ndarray:
        """The QP's parameter: the error ``e`` (`tracking_error`); no preview."""
        return tracking_error(x, x_ref)

    def dual_mode_solution(self, e, tol: float = 1e-9):
        """``(z, margin)``: the plan ``c = 0, delta = 0`` (the LQR) when ``e`` lies
        in the terminal set (it is the QP's optimum there), else None; ``margin``
        the terminal set's (<= 0 inside)."""
        margin = self.terminal_set.margin(np.asarray(e, dtype=float))
        return (np.zeros(self.n_z) if margin <= tol else None), margin

    # -- decoding ----------------------------------------------------------
    def split(self, z) -> dict:
        """The parts of a solution ``z``: ``c`` (nc x n_w), ``delta``, ``t``,
        ``s_h``, ``s_inf`` and ``c_inf = K E delta`` (the thesis' tail perturbation)."""
        z = np.asarray(z, dtype=float)
        out = {k: z[s] for k, s in self.slices.items()}
        out["c"] = out["c"].reshape(self.nc, self.n_w)
        out["c_inf"] = self.K[:, :3] @ out["delta"]
        return out

    def first_input(self, z, e) -> np.ndarray:
        """``u_0 = -K (e - E delta) + c_0`` of the solution ``z`` at error ``e``."""
        parts = self.split(z)
        e0 = np.asarray(e, dtype=float).copy()
        e0[:3] -= parts["delta"]
        return -self.K @ e0 + parts["c"][0]

    def predict(self, z, e, steps: int | None = None):
        """Predicted errors about the *true* reference and inputs of plan ``z``
        from error ``e``: ``(E (steps+1, 8), U (steps, n_w))`` (default n_c + 40 steps)."""
        parts = self.split(z)
        steps = self.nc + 40 if steps is None else steps
        shift = np.zeros(8)
        shift[:3] = parts["delta"]
        x = np.asarray(e, dtype=float) - shift
        E, U = [x + shift], []
        for i in range(steps):
            u = -self.K @ x + (parts["c"][i] if i < self.nc else 0.0)
            x = self.A @ x + self.B @ u
            E.append(x + shift)
            U.append(u)
        return np.array(E), np.array(U)

    def without_pseudo_reference(self) -> "MpcDesign":
        """A copy with ``delta = 0`` fixed (no pseudo-reference / ``c_inf``): the
        plain dual-mode MPC whose feasible set is bounded in position (6.1.5)."""
        import dataclasses
        z_lb, z_ub = self.qp.z_lb.copy(), self.qp.z_ub.copy()
        for key in ("delta", "t"):
            z_lb[self.slices[key]] = 0.0
            z_ub[self.slices[key]] = 0.0
        return dataclasses.replace(self, qp=dataclasses.replace(self.qp, z_lb=z_lb, z_ub=z_ub))

    def shifted(self, z) -> np.ndarray:
        """The shifted plan ``(c_1, ..., c_{nc-1}, 0)`` with the same ``delta``
        and slacks: feasible at the next step for the nominal model."""
        z = np.asarray(z, dtype=float).copy()
        c = z[self.slices["c"]].reshape(self.nc, self.n_w)
        c = np.vstack([c[1:], np.zeros((1, self.n_w))])
        z[self.slices["c"]] = c.ravel()
        return z


def _lambda_min(P, tset: AdmissibleSet) -> float:
    """max over the terminal set (all rows hard) of |2 (E' P e)_j|, j = x, y, phi."""
    best = 0.0
    for j in range(3):
        row = 2.0 * P[j]
        for sgn in (1.0, -1.0):
            best = max(best, tset.support(sgn * row))
    return best


def design_mpc(params: CmdParameters | None = None,
               settings: MpcSettings | None = None) -> MpcDesign:
    """Prediction model, LQR, terminal set and condensed QP of the dual-mode MPC.

    Parameters
    ----------
    params : CmdParameters, optional (default: the thesis prototype); any n_w >= 3.
    settings : MpcSettings, optional (default: aggressive weights, 50 Hz, n_c = 10).

    Returns
    -------
    MpcDesign
    """
    from cmd_drake.control.lqr import linearize_upright, stabilising_lqr, zoh_discretize

    params = params if params is not None else CmdParameters.prototype()
    settings = settings if settings is not None else MpcSettings()
    settings.validate()
    n_w, N = params.n_w, settings.nc
    Ac, Bc = linearize_upright(params)
    A, B = zoh_discretize(Ac, Bc, settings.dt)
    Q = np.diag(np.asarray(settings.Q, dtype=float))
    R = settings.R * np.eye(n_w)
    K, P, _ = stabilising_lqr(A, B, Q, R, settings.dt)
    K, P = np.asarray(K), np.asarray(P)
    P = 0.5 * (P + P.T)
    Phi = A - B @ K

    # Outputs kept (finite limits).
    lim_all = np.asarray(settings.output_limits, dtype=float)
    out_keep = [j for j in range(len(OUTPUT_NAMES)) if math.isfinite(lim_all[j])]
    Cy = np.zeros((len(out_keep), 8))
    for r_, j in enumerate(out_keep):
        Cy[r_, OUTPUT_INDICES[j]] = 1.0
    ylim = lim_all[out_keep]
    ny = len(out_keep)
    tau = settings.torque_limit

    # Terminal set of the tail: |K e| <= tau (kind 0), |C_y e| <= y_max (kind 1).
    F = np.vstack([-K, K, Cy, -Cy])
    f = np.concatenate([np.full(2 * n_w, tau), ylim, ylim])
    kind = np.concatenate([np.zeros(2 * n_w, int), np.ones(2 * ny, int)])
    index = np.concatenate([np.arange(n_w), np.arange(n_w), np.arange(ny), np.arange(ny)])
    tset = maximal_admissible_set(Phi, F, f, kind, index, max_steps=settings.mas_max_steps)
    lam_min = _lambda_min(P, tset)
    lam = settings.lambda_margin * lam_min

    # Decision vector layout.
    nc_ = N * n_w
    sl = {"c": slice(0, nc_), "delta": slice(nc_, nc_ + 3), "t": slice(nc_ + 3, nc_ + 6),
          "s_h": slice(nc_ + 6, nc_ + 6 + ny), "s_inf": slice(nc_ + 6 + ny, nc_ + 6 + 2 * ny)}
    nz = nc_ + 6 + 2 * ny
    E = np.zeros((8, 3))
    E[:3, :3] = np.eye(3)

    # Predictions e_i = Phi^i e_hat - Phi^i E delta + Gamma_i c, i = 0..N.
    Phi_pow = [np.eye(8)]
    for _ in range(N):
        Phi_pow.append(Phi @ Phi_pow[-1])
    Gamma = [np.zeros((8, nc_))]
    for i in range(N):
        Gi = Phi @ Gamma[-1]
        Gi[:, i * n_w:(i + 1) * n_w] += B
        Gamma.append(Gi)

    # Cost.
    H = np.zeros((nz, nz))
    Hc = R + B.T @ P @ B
    for i in range(N):
        H[i * n_w:(i + 1) * n_w, i * n_w:(i + 1) * n_w] = Hc
    dl = sl["delta"]
    H[dl, dl] = E.T @ P @ E + settings.offset_weight * np.eye(3)
    rho_h, rho_inf = settings.slack_weights, settings.terminal_slack_weights
    H[sl["s_h"], sl["s_h"]] = rho_h[1] * np.eye(ny)
    H[sl["s_inf"], sl["s_inf"]] = rho_inf[1] * np.eye(ny)
    H = 2.0 * H  # 0.5 z' H z
    g0 = np.zeros(nz)
    g0[sl["t"]] = lam
    g0[sl["s_h"]] = rho_h[0]
    g0[sl["s_inf"]] = rho_inf[0]
    G_e = np.zeros((nz, 8))
    G_e[dl] = -2.0 * E.T @ P

    rows, lb0, ub0, L_e, U_e = [], [], [], [], []

    def add(row, lo, hi, Lo, Hi):
        rows.append(row)
        lb0.append(lo)
        ub0.append(hi)
        L_e.append(Lo)
        U_e.append(Hi)

    inf = np.inf
    # Inputs u_i = -K Phi^i e + K Phi^i E delta + (-K Gamma_i + S_i) c, i < N.
    for i in range(N):
        M = np.zeros((n_w, nz))
        M[:, :nc_] = -K @ Gamma[i]
        M[:, i * n_w:(i + 1) * n_w] += np.eye(n_w)
        M[:, dl] = K @ Phi_pow[i] @ E
        KPe = K @ Phi_pow[i]
        add(M, np.full(n_w, -tau), np.full(n_w, tau), KPe, KPe)
    # Outputs y_i = Cy (Phi^i e - Phi^i E delta + Gamma_i c), 1 <= i <= N, |y_i| <= y_max + s_h.
    for i in range(1, N + 1):
        base = np.zeros((ny, nz))
        base[:, :nc_] = Cy @ Gamma[i]
        base[:, dl] = -Cy @ Phi_pow[i] @ E
        CPe = -Cy @ Phi_pow[i]
        up = base.copy()
        up[:, sl["s_h"]] = -np.eye(ny)
        add(up, np.full(ny, -inf), ylim.copy(), np.zeros((ny, 8)), CPe)
        lo = base.copy()
        lo[:, sl["s_h"]] = np.eye(ny)
        add(lo, -ylim, np.full(ny, inf), CPe, np.zeros((ny, 8)))
    # Terminal set: G e_N <= h (+ s_inf on output rows).
    Gt, ht = tset.G, tset.h
    nt = Gt.shape[0]
    M = np.zeros((nt, nz))
    M[:, :nc_] = Gt @ Gamma[N]
    M[:, dl] = -Gt @ Phi_pow[N] @ E
    out_rows = np.nonzero(tset.kind == 1)[0]
    s_inf_cols = np.arange(nz)[sl["s_inf"]]
    M[out_rows, s_inf_cols[tset.index[out_rows]]] = -1.0
    add(M, np.full(nt, -inf), ht.copy(), np.zeros((nt, 8)), -Gt @ Phi_pow[N])
    # L1 epigraph: t - delta >= 0, t + delta >= 0.
    for sgn in (-1.0, 1.0):
        M = np.zeros((3, nz))
        M[:, sl["t"]] = np.eye(3)
        M[:, dl] = sgn * np.eye(3)
        add(M, np.zeros(3), np.full(3, inf), np.zeros((3, 8)), np.zeros((3, 8)))

    z_lb = np.full(nz, -inf)
    z_ub = np.full(nz, inf)
    z_lb[sl["s_h"]] = 0.0
    z_lb[sl["s_inf"]] = 0.0
    z_lb[sl["t"]] = 0.0
    qp = CondensedQp(H=H, g0=g0, G_e=G_e, A=np.vstack(rows), lb0=np.concatenate(lb0),
                     ub0=np.concatenate(ub0), L_e=np.vstack(L_e), U_e=np.vstack(U_e),
                     z_lb=z_lb, z_ub=z_ub, P=P)
    return MpcDesign(settings=settings, A=A, B=B, K=K, P=P, Phi=Phi, terminal_set=tset,
                     lambda_min=lam_min, lam=lam, qp=qp, n_w=n_w, nc=N, slices=sl)
