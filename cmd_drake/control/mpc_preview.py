"""The thesis' dual-mode MPC with reference preview and c_inf (6.1.1-6.1.31), pure math.

The first MPC increment (`cmd_drake.control.mpc`) keeps the QP feasible with
a pseudo-reference (Simon [120]).  This module is the thesis' own
construction, the one the author's code calls ``Derive_MPC_Reference_Previewing``:

Autonomous prediction model (6.1.9-6.1.11, 6.1.27)
--------------------------------------------------
With ``C = [I3 0]`` (the outputs x, y, phi), ``M_x = pinv(C) = [I3; 0]`` and
``M_u`` from ``(A - I) M_x = B M_u`` (zero for the CMD: every pose is an
equilibrium), the law over the prediction is

    u_i = -K (x_i - M_x r_{i+1}) + M_u r_{i+1} + c_i,      c_i = c_inf for i >= n_c,

``K`` the discrete LQR gain of ``(A, B, Q, R)``.  The state of the autonomous
model ``Z_{k+1} = Psi Z_k`` is ``Z = [x; c_0..c_{nc-1}; c_inf; r_1..r_{nr}]``
(``r_j`` the reference pose previewed ``j`` steps ahead, the last one held for
ever)::

    x+     = Phi x + B c_0 + (I - Phi) M_x r_1          Phi = A - B K
    c+     = D_c c + E_c c_inf                          (shift, c_inf enters last)
    c_inf+ = c_inf
    r+     = D_r r                                      (shift, the last sample held)

Infinite-horizon cost by the Lyapunov equation (6.1.13-6.1.20)
--------------------------------------------------------------
``J = sum_{i>=0} |x_{i+1} - M_x r_{i+1}|_Q^2 + |u_i - M_u r_{i+1}|_R^2``.  ``Psi``
has unit eigenvalues (``c_inf`` and the held reference), so the Lyapunov
equation of ``Psi`` itself is singular; the author's code moves them to
``1 - 1e-15``.  Here the sum is split exactly: about the final steady state
``x_s = M_x r_nr + G c_inf`` (``G = (I - Phi)^-1 B``) the deviations
``xi = [x - x_s; c - c_inf; r - r_nr]`` follow a Schur-stable ``xi+ = Psi~ xi``,
the stage error is ``L xi + M c_inf``, and

    J = xi' S_xi xi + 2 xi' N c_inf + c_inf' (M'WM / (1 - rho^2)) c_inf,

``S_xi = Psi~' S_xi Psi~ + L'WL`` (the discrete Lyapunov equation, well
conditioned), ``N = (I - rho Psi~')^-1 L'WM``, ``rho = 1 - 1e-15`` only where the
constant perturbation's cost diverges (``M'WM / (1 - rho^2)``, the author's
regularisation in closed form).  The QP keeps the thesis' structure (6.1.28):

    min  c' S_c c + 2 c' (S_cx x + S_cr r) + W c_inf' S_cinf c_inf + s' S_s s,

i.e. ``blkdiag(S_c, W S_cinf, S_s)`` with the linear term of the unconstrained
optimum ``c = -S_c^-1 (S_cx x + S_cr r)`` (the thesis' ``hat c`` shifted back), and
no linear term in ``c_inf``: ``c_inf`` is zero whenever that is feasible and
otherwise as small as ``W`` (1e-12 in the thesis' presets) allows.
``C (I - Phi)^-1 B c_inf`` is the equivalent pseudo-reference offset (6.1.26).

Differences from the author's code (``Derive_MPC_Reference_Previewing``), on purpose:
its input error is ``K_uss Z = -K x + c - M_u r`` (thesis 6.1.15 prints the
same) where the law gives ``u - u_ss = -K (x - M_x r) + c``; that omission is why
its reference block needed the ``1 - 1e-15`` fix too (the sum diverges in r).
Its state error is ``x_{i+1} - M_x r_{i+2}``; here the state is compared with
the sample its own step aims at, ``r_{i+1}``.

Constraints (6.1.29-6.1.31)
---------------------------
Stage constraints ``G Z <= 1`` (every row normalised): hard torques ``|u| <=
tau_max`` and the softened outputs of `cmd_drake.control.mpc_constraints`
(theta_p, the (vx, vy) polygon, dphi).  The maximal admissible set of ``Psi``
under them is computed by the LP algorithm with redundancy removal
(`cmd_drake.control.terminal_set.maximal_admissible_set`: rows ``G Psi^t`` are
added while some can exceed their bound on the set so far, then every row
implied by the others is dropped), with the slack columns left out of the LPs as
the author's ``construct_mas`` does.  Its rows are the QP's constraints; the
output rows at depth 0 (the current state, which no decision can change) are
dropped (the thesis' footnote to 6.1.31), and the others get their slacks from
the chosen sharing scheme.

Condensed QP
------------
Decision ``z = [c (n_c n_w), c_inf (n_w), s (n_s)]``, parameter ``theta = [x;
r_1..r_nr]`` in the body frame of the current step (the robot's position and
yaw are the origin: `PreviewMpcDesign.parameter`)::

    min 0.5 z'Hz + (G_th theta)' z + theta' P_th theta   s.t.  lb0 + L theta <= A z <= ub0 + U theta,
                                                              s >= 0.

Only ``g`` and the bounds change from step to step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Tuple

import numpy as np

from cmd_drake.control.mpc import CondensedQp
from cmd_drake.control.mpc_constraints import (
    SLACK_GROUPS,
    SLACK_SCHEMES,
    SlackLayout,
    output_rows,
    slack_layout,
)
from cmd_drake.control.terminal_set import AdmissibleSet, maximal_admissible_set
from cmd_drake.errors import ParameterError
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_number, check_rate

__all__ = ["PreviewMpcSettings", "PreviewMpcDesign", "design_preview_mpc"]

#: The constant modes' decay in the author's Lyapunov fix (c_inf): rho = 1 - this.
CONSTANT_MODE_EPS = 1e-15
NY = 3  # outputs x, y, phi


def _positive_int(where, value, minimum=1):
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(f"{where}: must be an integer >= {minimum}, got {value!r}")


@dataclass
class PreviewMpcSettings:
    """Tuning of the reference-previewing dual-mode MPC (module docstring).

    Attributes
    ----------
    Q : 8 numbers, the diagonal of the state weight; ``R``: input weight ``R I``.
    rate_hz : 1/Ts.  ``nc``, ``nr``: control and reference-preview horizons.
    torque_limit : hard ``|tau_i|`` limit (N m).
    output_limits : (theta_p, vx, vy, dphi) limits (rad, m/s, m/s, rad/s); inf: none.
    facets : sides of the (vx, vy) polygon.
    slack_scheme : one of `cmd_drake.control.mpc_constraints.SLACK_SCHEMES`;
        ``ni``, ``n_block`` its horizons.
    slack_weights, shared_slack_weights : 4 quadratic weights each (theta_p, vx, vy, dphi).
    cinf_weight : ``W`` of (6.1.28).
    mas_tolerance, mas_max_steps : of the maximal admissible set's recursion.
    hard_first : solve the QP with every slack held at zero first, and the
        softened QP (the thesis' weights) only when that is infeasible (not in
        the thesis; False is the author's controller).  The output
        constraints are then violated only when they must be (a disturbance,
        an infeasible start), and recovery keeps the thesis' near-free
        short-horizon slacks (6.1.8, "to allow the controller to worsen
        constraint violation over a short horizon").  An exact L1 penalty
        would also give "hard whenever feasible", but it also prices the
        recovery.  So the thesis' softened QP answers only while the state is
        outside the true output limits (a recovery); when the hard QP is
        infeasible from a state within them (model error), the softened QP
        with every slack weight times `PRICED_SLACK_SCALE` answers (why, with
        the measurements: docs/api/guide/control.md, "Output constraints").
    output_margins : 4 numbers (theta_p, vx, vy, dphi) by which the predicted
        outputs' limits are tightened (not in the thesis; 0 is the author's):
        the linear prediction model's error on the nonlinear plant, measured,
        so that the plant stays within ``output_limits`` (docs/api/guide/control.md,
        "Output constraints").
    """

    Q: Tuple[float, ...] = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01)
    R: float = 0.2
    rate_hz: float = 1.0 / 0.035
    nc: int = 10
    nr: int = 10
    torque_limit: float = 0.1
    output_limits: Tuple[float, ...] = (0.3, 1.0, 1.0, 4.0)
    facets: int = 8
    slack_scheme: str = "individual_to_ni_for_theta_p_and_vy_then_shared"
    ni: int = 3
    n_block: int = 5
    slack_weights: Tuple[float, ...] = (1e4, 1e-5, 1e-5, 1e-5)
    shared_slack_weights: Tuple[float, ...] = (1e5, 1e5, 1e2, 1e2)
    cinf_weight: float = 1e-12
    mas_tolerance: float = 1e-9
    mas_max_steps: int = 400
    hard_first: bool = False
    output_margins: Tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)

    def validate(self):
        q = np.asarray(self.Q, dtype=float).ravel()
        if q.shape != (8,) or not np.all(np.isfinite(q)) or np.any(q < 0):
            raise ParameterError(f"Q: must be 8 finite numbers >= 0, got {list(self.Q)!r}")
        for name in ("R", "torque_limit", "cinf_weight", "mas_tolerance"):
            check_number(name, getattr(self, name), positive=True)
        check_rate("rate_hz", self.rate_hz, error=ParameterError)
        for name in ("nc", "nr", "ni", "n_block", "mas_max_steps"):
            _positive_int(name, getattr(self, name))
        _positive_int("facets", self.facets, 3)
        if not isinstance(self.hard_first, bool):
            raise ParameterError(f"hard_first: must be true or false, got {self.hard_first!r}")
        marg = tuple(float(v) for v in self.output_margins)
        if len(marg) != 4 or any(not (math.isfinite(v) and v >= 0) for v in marg) or \
                any(m >= lim for m, lim in zip(marg, self.output_limits)):
            raise ParameterError(f"output_margins: must be 4 finite numbers >= 0 and below "
                                 f"output_limits, got {marg!r}")
        lim = tuple(float(v) for v in self.output_limits)
        if len(lim) != 4 or any(math.isnan(v) or not v > 0 for v in lim):
            raise ParameterError(f"output_limits: must be 4 positive numbers (theta_p, vx, vy, "
                                 f"dphi; inf for none), got {lim!r}")
        if math.isfinite(lim[1]) != math.isfinite(lim[2]):
            raise ParameterError("output_limits: vx and vy bound one polygon: give both or "
                                 "neither")
        if self.slack_scheme not in SLACK_SCHEMES:
            raise ParameterError(f"slack_scheme: unknown scheme {self.slack_scheme!r} (known: "
                                 f"{', '.join(SLACK_SCHEMES)})")
        for name in ("slack_weights", "shared_slack_weights"):
            w = tuple(float(v) for v in getattr(self, name))
            if len(w) != len(SLACK_GROUPS) or not all(math.isfinite(v) and v > 0 for v in w):
                raise ParameterError(f"{name}: must be {len(SLACK_GROUPS)} positive numbers "
                                     f"({', '.join(SLACK_GROUPS)}), got {w!r}")

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def tightened_limits(self) -> tuple:
        """The output limits the prediction is held to: ``output_limits - output_margins``."""
        return tuple(float(v) - float(m) for v, m in zip(self.output_limits, self.output_margins))


@dataclass
class PreviewMpcDesign:
    """The reference-previewing MPC of `design_preview_mpc` (module docstring).

    Attributes
    ----------
    settings; A, B (ZOH model); K, P (LQR gain and DARE solution); Phi; Mx, Mu;
    Psi : (nZ, nZ) the autonomous model; ``G_stage``, ``stage_kind``,
    ``stage_index``: its stage constraints ``G_stage Z <= 1``;
    mas : AdmissibleSet of ``Psi`` (all its rows, depth 0 included);
    rows : indices into ``mas`` of the QP's rows (before merging ± torque pairs);
    slacks : SlackLayout of those rows; qp : CondensedQp (parameter ``theta``);
    S_xi, T : the Lyapunov solution and ``xi = T Z``; S_c, S_cinf : cost blocks;
    K_free : (nc n_w, n_theta) the unconstrained optimum ``c* = K_free theta``.
    """

    settings: PreviewMpcSettings
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    P: np.ndarray
    Phi: np.ndarray
    Mx: np.ndarray
    Mu: np.ndarray
    Psi: np.ndarray
    G_stage: np.ndarray
    stage_kind: np.ndarray
    stage_index: np.ndarray
    mas: AdmissibleSet
    rows: np.ndarray
    slacks: SlackLayout
    qp: CondensedQp
    S_xi: np.ndarray
    T: np.ndarray
    S_c: np.ndarray
    S_cinf: np.ndarray
    K_free: np.ndarray
    n_w: int
    nc: int
    nr: int
    slices: dict = field(default_factory=dict)
    zslices: dict = field(default_factory=dict)

    formulation = "c_inf"

    @property
    def n_z(self) -> int:
        return self.qp.H.shape[0]

    @property
    def n_theta(self) -> int:
        return 8 + NY * self.nr

    @property
    def dt(self) -> float:
        return self.settings.dt

    @property
    def mas_output_rows(self) -> int:
        """Output rows of the maximal admissible set (depth 0 included): the thesis' 65."""
        return int(np.sum(self.mas.kind == 1))

    # -- parameter -----------------------------------------------------------
    def parameter(self, x, x_ref=None, preview=None) -> np.ndarray:
        """``theta = [x_body; r_1..r_nr]``: the state with the robot at the origin
        of its own frame, and the previewed poses ``preview`` ((nr, 3) world
        x, y, phi at ``t + j Ts``, j = 1..nr; default: ``x_ref``'s pose held)
        rotated into the body frame, the yaw unwrapped along the preview."""
        x = np.asarray(x, dtype=float)
        if preview is None:
            pose = np.zeros(3) if x_ref is None else np.asarray(x_ref, dtype=float)[:3]
            preview = np.tile(pose, (self.nr, 1))
        preview = np.asarray(preview, dtype=float).reshape(self.nr, NY)
        c, s = math.cos(x[2]), math.sin(x[2])
        dx, dy = preview[:, 0] - x[0], preview[:, 1] - x[1]
        dphi = np.unwrap(preview[:, 2]) - x[2]
        dphi -= 2.0 * math.pi * np.round(dphi[0] / (2.0 * math.pi))
        r = np.column_stack([c * dx + s * dy, -s * dx + c * dy, dphi])
        xb = x.copy()
        xb[:3] = 0.0
        return np.concatenate([xb, r.ravel()])

    # -- decoding --------------------------------------------------------------
    def split(self, z) -> dict:
        """``c`` (nc x n_w), ``c_inf`` (n_w), ``s`` of a solution ``z``."""
        z = np.asarray(z, dtype=float)
        return {"c": z[self.slices["c"]].reshape(self.nc, self.n_w),
                "c_inf": z[self.slices["c_inf"]], "s": z[self.slices["s"]]}

    def first_input(self, z, theta) -> np.ndarray:
        """``u_0 = -K x + (K M_x + M_u) r_1 + c_0``."""
        theta = np.asarray(theta, dtype=float)
        x, r1 = theta[:8], theta[8:8 + NY]
        return -self.K @ x + (self.K @ self.Mx + self.Mu) @ r1 + \
            np.asarray(z, dtype=float)[:self.n_w]

    def lqr_input(self, theta) -> np.ndarray:
        """The underlying law with ``c = 0``: ``-K (x - M_x r_1) + M_u r_1``."""
        return self.first_input(np.zeros(self.n_z), theta)

    def unconstrained(self, theta) -> np.ndarray:
        """The QP's unconstrained optimum (``c = K_free theta``, ``c_inf = 0``, ``s = 0``)."""
        z = np.zeros(self.n_z)
        z[self.slices["c"]] = self.K_free @ np.asarray(theta, dtype=float)
        return z

    def dual_mode_solution(self, theta, tol: float = 1e-9):
        """``(z, margin)``: the unconstrained optimum when it satisfies every
        constraint (it is then the QP's optimum), else None; ``margin`` its
        largest constraint violation."""
        z = self.unconstrained(theta)
        margin = self.qp.violation(z, theta)
        return (z if margin <= tol else None), margin

    def shifted(self, z) -> np.ndarray:
        """``(c_1, .., c_{nc-1}, c_inf)`` with the same ``c_inf`` and slacks."""
        z = np.asarray(z, dtype=float).copy()
        c = z[self.slices["c"]].reshape(self.nc, self.n_w)
        c = np.vstack([c[1:], z[self.slices["c_inf"]][None, :]])
        z[self.slices["c"]] = c.ravel()
        return z

    def autonomous_state(self, z, theta) -> np.ndarray:
        """``Z = [x; c; c_inf; r]`` of plan ``z`` at parameter ``theta``."""
        theta = np.asarray(theta, dtype=float)
        parts = self.split(z)
        return np.concatenate([theta[:8], parts["c"].ravel(), parts["c_inf"], theta[8:]])

    def predict(self, z, theta, steps: int | None = None):
        """Predicted states and inputs of plan ``z``: ``(X (steps+1, 8), U (steps, n_w))``."""
        steps = self.nc + 40 if steps is None else steps
        Z = self.autonomous_state(z, theta)
        X, U = [Z[:8].copy()], []
        for _ in range(steps):
            U.append(self._input_of(Z))
            Z = self.Psi @ Z
            X.append(Z[:8].copy())
        return np.array(X), np.array(U)

    def _input_of(self, Z):
        n, s = self.n_w, self.zslices
        r1 = Z[s["r"]][:NY]
        return -self.K @ Z[s["x"]] + (self.K @ self.Mx + self.Mu) @ r1 + Z[s["c"]][:n]

    def pseudo_reference_offset(self, c_inf) -> np.ndarray:
        """``C (I - Phi)^-1 B c_inf``: the pose offset ``c_inf`` is equivalent to (6.1.26)."""
        G = np.linalg.solve(np.eye(8) - self.Phi, self.B)
        return (G @ np.asarray(c_inf, dtype=float))[:NY]

    def cost(self, z, theta) -> float:
        """``J`` of (6.1.28) at plan ``z`` (the QP objective plus its constant)."""
        return self.qp.cost(z, theta)


#: ``hard_first``: the factor on every slack weight of the softened QP solved
#: when the hard one is infeasible but the state is within the true output
#: limits (no recovery to make; docs/api/guide/control.md, "The ramp at n_c = n_r = 25"): the
#: violation is then priced near-hard instead of near-free.
PRICED_SLACK_SCALE = 1e4


def discrete_lyapunov(F, W, tol: float = 1e-15, max_doublings: int = 60) -> np.ndarray:
    """``S = F' S F + W`` for a Schur-stable ``F`` by the doubling algorithm
    (``S = sum_k F'^k W F^k``, two terms per doubling; quadratic convergence,
    and exact for the nilpotent shift blocks of the autonomous model)."""
    S, A = np.array(W, dtype=float), np.array(F, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(max_doublings):
            step = A.T @ S @ A
            S = S + step
            A = A @ A
            if not np.all(np.isfinite(S)):
                break
            if np.abs(step).max() <= tol * max(np.abs(S).max(), 1e-300):
                return 0.5 * (S + S.T)
    raise ParameterError("Lyapunov equation: the predicted loop is not stable")


def _blocks(nc, nr, nu):
    """Shift matrices of the autonomous model."""
    Dc = np.zeros((nc * nu, nc * nu))
    Dc[:-nu, nu:] = np.eye((nc - 1) * nu)
    Ec = np.zeros((nc * nu, nu))
    Ec[-nu:] = np.eye(nu)
    Dr = np.zeros((nr * NY, nr * NY))
    Dr[:-NY, NY:] = np.eye((nr - 1) * NY)
    Dr[-NY:, -NY:] = np.eye(NY)
    return Dc, Ec, Dr


def _merge_pairs(A, lb, ub, L, U, hard):
    """Merge hard rows ``a z <= 1 - f th`` / ``-a z <= 1 + f th`` into one two-sided row."""
    n = A.shape[0]
    used = np.zeros(n, bool)
    keep = []
    M = np.hstack([A, U])
    scale = np.maximum(np.abs(M).max(axis=1), 1e-300)
    for i in range(n):
        if used[i]:
            continue
        used[i] = True
        if hard[i]:
            cand = np.nonzero(~used & hard)[0]
            if cand.size:
                err = np.abs(M[cand] + M[i]).max(axis=1) / scale[i]
                j = cand[np.argmin(err)] if err.min() < 1e-12 and \
                    abs(ub[cand[np.argmin(err)]] - ub[i]) < 1e-12 else None
                if j is not None:
                    used[j] = True
                    lb[i] = -ub[j]
                    L[i] = -U[j]
        keep.append(i)
    keep = np.array(keep, int)
    return A[keep], lb[keep], ub[keep], L[keep], U[keep], keep


def design_preview_mpc(params: CmdParameters | None = None,
                       settings: PreviewMpcSettings | None = None,
                       mas: AdmissibleSet | None = None,
                       admissible_set=maximal_admissible_set) -> PreviewMpcDesign:
    """Autonomous model, Lyapunov cost, maximal admissible set and condensed QP
    of the thesis' MPC (module docstring).  Any n_w >= 3.  ``mas``: the maximal
    admissible set of a design that differs only in its slacks (the set does not
    depend on them), to skip its LPs.  ``admissible_set``: the function that
    computes the set, with `maximal_admissible_set`'s arguments (e.g. one that
    keeps it on disk, `cmd_drake.config.mpc.stored_admissible_set`)."""
    from cmd_drake.control.lqr import linearize_upright, stabilising_lqr, zoh_discretize

    params = params if params is not None else CmdParameters.prototype()
    settings = settings if settings is not None else PreviewMpcSettings()
    settings.validate()
    nu, nc, nr, nx = params.n_w, settings.nc, settings.nr, 8
    Ac, Bc = linearize_upright(params)
    A, B = zoh_discretize(Ac, Bc, settings.dt)
    Q = np.diag(np.asarray(settings.Q, dtype=float))
    R = settings.R * np.eye(nu)
    K, P, _ = stabilising_lqr(A, B, Q, R, settings.dt)
    K, P = np.asarray(K), 0.5 * (np.asarray(P) + np.asarray(P).T)
    Phi = A - B @ K
    C = np.hstack([np.eye(NY), np.zeros((NY, nx - NY))])
    Mx = np.linalg.pinv(C)
    Mu = np.linalg.lstsq(B, (A - np.eye(nx)) @ Mx, rcond=None)[0]
    if np.abs(B @ Mu - (A - np.eye(nx)) @ Mx).max() > 1e-9:
        raise ParameterError("plant: the output poses are not steady states of the model")

    # Autonomous model Z = [x, c, c_inf, r].
    ncu, nrr = nc * nu, nr * NY
    sx, sc = slice(0, nx), slice(nx, nx + ncu)
    sci, sr = slice(nx + ncu, nx + ncu + nu), slice(nx + ncu + nu, nx + ncu + nu + nrr)
    nZ = nx + ncu + nu + nrr
    Dc, Ec, Dr = _blocks(nc, nr, nu)
    E0 = np.zeros((nu, ncu))
    E0[:, :nu] = np.eye(nu)
    E1 = np.zeros((NY, nrr))
    E1[:, :NY] = np.eye(NY)
    Psi = np.zeros((nZ, nZ))
    Psi[sx, sx], Psi[sx, sc], Psi[sx, sr] = Phi, B @ E0, (np.eye(nx) - Phi) @ Mx @ E1
    Psi[sc, sc], Psi[sc, sci] = Dc, Ec
    Psi[sci, sci] = np.eye(nu)
    Psi[sr, sr] = Dr

    # Cost: deviations xi = T Z about the final steady state (module docstring).
    G = np.linalg.solve(np.eye(nx) - Phi, B)
    nxi = nx + ncu + nrr
    tx, tc, tr = slice(0, nx), slice(nx, nx + ncu), slice(nx + ncu, nxi)
    Elast = np.zeros((NY, nrr))
    Elast[:, -NY:] = np.eye(NY)
    T = np.zeros((nxi, nZ))
    T[tx, sx], T[tx, sr], T[tx, sci] = np.eye(nx), -Mx @ Elast, -G
    T[tc, sc], T[tc, sci] = np.eye(ncu), -np.tile(np.eye(nu), (nc, 1))
    T[tr, sr] = np.eye(nrr) - np.tile(Elast, (nr, 1))
    Psi_t = np.zeros((nxi, nxi))
    Psi_t[tx, tx], Psi_t[tx, tc], Psi_t[tx, tr] = Phi, B @ E0, (np.eye(nx) - Phi) @ Mx @ E1
    Psi_t[tc, tc] = Dc
    Psi_t[tr, tr] = Dr
    Psi_t[-NY:, -NY:] = 0.0  # r~_nr = r_nr - r_nr = 0: the shift fills with zeros (nilpotent)
    L = np.zeros((nx + nu, nxi))
    L[:nx, tx], L[:nx, tc], L[:nx, tr] = Phi, B @ E0, -Phi @ Mx @ E1
    L[nx:, tx], L[nx:, tc], L[nx:, tr] = -K, E0, K @ Mx @ E1
    Mc = np.vstack([G, np.eye(nu) - K @ G])
    W = np.zeros((nx + nu, nx + nu))
    W[:nx, :nx], W[nx:, nx:] = Q, R
    S_xi = discrete_lyapunov(Psi_t, L.T @ W @ L)
    rho = 1.0 - CONSTANT_MODE_EPS
    N = np.linalg.solve(np.eye(nxi) - rho * Psi_t.T, L.T @ W @ Mc)
    D = T[:, sci]
    S_cinf = D.T @ S_xi @ D + D.T @ N + N.T @ D + \
        (Mc.T @ W @ Mc) / (CONSTANT_MODE_EPS * (2.0 - CONSTANT_MODE_EPS))
    S_cinf = 0.5 * (S_cinf + S_cinf.T)
    S_c = S_xi[tc, tc]
    Tth = np.hstack([T[:, sx], T[:, sr]])        # xi of theta = [x; r] with c = c_inf = 0
    lin = S_xi[tc, :] @ Tth                      # (ncu, n_theta)
    K_free = -np.linalg.solve(S_c, lin)

    # Stage constraints G Z <= 1: torques (kind 0, wheel), outputs (kind 1, slack group).
    Gy, groups = output_rows(*settings.tightened_limits, facets=settings.facets)
    tau = settings.torque_limit
    U_row = np.zeros((nu, nZ))
    U_row[:, sx], U_row[:, sc], U_row[:, sr] = -K, E0, (K @ Mx + Mu) @ E1
    Y_row = np.zeros((Gy.shape[0], nZ))
    Y_row[:, sx] = Gy
    G_stage = np.vstack([U_row / tau, -U_row / tau, Y_row])
    kind = np.concatenate([np.zeros(2 * nu, int), np.ones(Gy.shape[0], int)])
    index = np.concatenate([np.arange(nu), np.arange(nu), groups])
    if mas is None or mas.G.shape[1] != nZ:
        mas = admissible_set(Psi, G_stage, np.ones(G_stage.shape[0]), kind, index,
                             max_steps=settings.mas_max_steps, tol=settings.mas_tolerance,
                             marginal=True)

    # QP rows: the MAS without the depth-0 output rows, slacks by the scheme.
    rows = np.nonzero(~((mas.kind == 1) & (mas.step == 0)))[0]
    F = mas.G[rows]
    soft = mas.kind[rows] == 1
    lay = slack_layout(settings.slack_scheme, np.where(soft, mas.index[rows], 0),
                       mas.step[rows], soft, nc, settings.ni, settings.n_block,
                       settings.slack_weights, settings.shared_slack_weights)
    ns = lay.n
    nz = ncu + nu + ns
    zc, zci, zs = slice(0, ncu), slice(ncu, ncu + nu), slice(ncu + nu, nz)
    Aq = np.zeros((len(rows), nz))
    Aq[:, zc], Aq[:, zci] = F[:, sc], F[:, sci]
    has = lay.row_slack >= 0
    Aq[np.nonzero(has)[0], ncu + nu + lay.row_slack[has]] = -1.0
    Uq = -np.hstack([F[:, sx], F[:, sr]])
    ub0 = mas.h[rows].astype(float).copy()
    lb0 = np.full(len(rows), -np.inf)
    Lq = np.zeros_like(Uq)
    Aq, lb0, ub0, Lq, Uq, kept = _merge_pairs(Aq, lb0, ub0, Lq, Uq, ~has)

    H = np.zeros((nz, nz))
    H[zc, zc] = S_c
    H[zci, zci] = settings.cinf_weight * S_cinf
    H[zs, zs] = np.diag(lay.weights)
    H = 2.0 * H
    ntheta = nx + nrr
    G_th = np.zeros((nz, ntheta))
    G_th[zc] = 2.0 * lin
    z_lb = np.full(nz, -np.inf)
    z_lb[zs] = 0.0
    hard, priced = None, None
    if settings.hard_first and ns:
        hard = np.zeros(nz, bool)
        hard[zs] = True
        priced = H.copy()
        priced[zs, zs] *= PRICED_SLACK_SCALE
    qp = CondensedQp(H=H, g0=np.zeros(nz), G_e=G_th, A=Aq, lb0=lb0, ub0=ub0, L_e=Lq, U_e=Uq,
                     z_lb=z_lb, z_ub=np.full(nz, np.inf), P=Tth.T @ S_xi @ Tth, hard_first=hard,
                     priced_H=priced)
    return PreviewMpcDesign(
        settings=settings, A=A, B=B, K=K, P=P, Phi=Phi, Mx=Mx, Mu=Mu, Psi=Psi,
        G_stage=G_stage, stage_kind=kind, stage_index=index, mas=mas, rows=rows[kept],
        slacks=lay, qp=qp, S_xi=S_xi, T=T, S_c=S_c, S_cinf=S_cinf, K_free=K_free,
        n_w=nu, nc=nc, nr=nr, slices={"c": zc, "c_inf": zci, "s": zs},
        zslices={"x": sx, "c": sc, "c_inf": sci, "r": sr})
