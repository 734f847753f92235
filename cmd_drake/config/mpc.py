"""``controller: {type: mpc}``: the dual-mode MPC of thesis ch. 6
(`cmd_drake.control.mpc`, `cmd_drake.systems.mpc`)."""

import math
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.config.registry import ControllerConfigBase, register_controller
from cmd_drake.control.mpc import (AGGRESSIVE_Q_DIAG, AGGRESSIVE_R, DEFAULT_LAMBDA_MARGIN,
                                   DEFAULT_NC, DEFAULT_OFFSET_WEIGHT, DEFAULT_OUTPUT_LIMITS,
                                   DEFAULT_RATE_HZ, DEFAULT_SLACK_WEIGHTS,
                                   DEFAULT_TERMINAL_SLACK_WEIGHTS, DEFAULT_TORQUE_LIMIT,
                                   MpcDesign, MpcSettings, design_mpc)
from cmd_drake.errors import DomainError, ParameterError, ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.mpc import SOLVERS, MpcController
from cmd_drake.validation import real_number

_DESIGN_CACHE: dict = {}


def cached_design(params: CmdParameters, settings: MpcSettings) -> MpcDesign:
    """`design_mpc`, cached on (params, settings): the terminal set takes ~1 s of LPs."""
    key = (params.to_yaml(), repr(settings))
    design = _DESIGN_CACHE.get(key)
    if design is None:
        design = design_mpc(params, settings)
        if len(_DESIGN_CACHE) >= 4:
            _DESIGN_CACHE.pop(next(iter(_DESIGN_CACHE)))
        _DESIGN_CACHE[key] = design
    return design


@register_controller("mpc")
@dataclass
class MpcControllerConfig(ControllerConfigBase):
    """``type: mpc``: the dual-mode MPC of thesis chapter 6 (`cmd_drake.control.mpc`).

    ``Q`` (8, diagonal) and ``R`` (``R I``) the weights of the LQR that is the
    terminal law and cost (default: the aggressive ``Q = (10, 10, 10, 1, 0.1,
    ...)``, ``R = 0.01``); ``rate_hz`` (50: Ts = 20 ms), ``nc`` (10),
    ``torque_limit`` (0.1 N m, hard); ``output_limits`` of (theta_p, vx, vy,
    dphi) (0.3 rad, 1 m/s, 1 m/s, 4 rad/s; soft; ``.inf`` for none);
    ``slack_weights`` / ``terminal_slack_weights`` (linear, quadratic);
    ``offset_weight`` (W of the pseudo-reference); ``lambda_margin`` (L1
    offset weight / its exact-penalty minimum); ``solver`` (``osqp`` or
    ``clarabel``); ``dual_mode`` (LQR without a QP inside the terminal set);
    ``mas_max_steps`` (cap of the terminal-set recursion, 200: the aggressive
    weights need 20 steps at 50 Hz, the gentle ones 73; at 500 Hz the
    aggressive set is not determined within 200 steps).
    """

    type: str = "mpc"
    Q: List[float] = field(default_factory=lambda: list(AGGRESSIVE_Q_DIAG))
    R: float = AGGRESSIVE_R
    rate_hz: float = DEFAULT_RATE_HZ
    nc: int = DEFAULT_NC
    torque_limit: float = DEFAULT_TORQUE_LIMIT
    output_limits: List[float] = field(default_factory=lambda: list(DEFAULT_OUTPUT_LIMITS))
    slack_weights: List[float] = field(default_factory=lambda: list(DEFAULT_SLACK_WEIGHTS))
    terminal_slack_weights: List[float] = field(
        default_factory=lambda: list(DEFAULT_TERMINAL_SLACK_WEIGHTS))
    offset_weight: float = DEFAULT_OFFSET_WEIGHT
    lambda_margin: float = DEFAULT_LAMBDA_MARGIN
    solver: str = "clarabel"
    dual_mode: bool = True
    mas_max_steps: int = 200

    def settings(self) -> MpcSettings:
        return MpcSettings(Q=tuple(float(q) for q in self.Q), R=float(self.R),
                           rate_hz=float(self.rate_hz), nc=int(self.nc),
                           torque_limit=float(self.torque_limit),
                           output_limits=tuple(float(v) for v in self.output_limits),
                           slack_weights=tuple(float(v) for v in self.slack_weights),
                           terminal_slack_weights=tuple(float(v)
                                                        for v in self.terminal_slack_weights),
                           offset_weight=float(self.offset_weight),
                           lambda_margin=float(self.lambda_margin),
                           mas_max_steps=self.mas_max_steps)

    def validate(self, where="controller"):
        if len(self.Q) != 8:
            raise ScenarioError(f"{where}.Q: needs 8 numbers, got {len(self.Q)}")
        for i, q in enumerate(self.Q):
            real_number(f"{where}.Q[{i}]", q)
            if not (math.isfinite(q) and q >= 0):
                raise ScenarioError(f"{where}.Q[{i}]: must be finite and >= 0, got {q!r}")
        for name in ("R", "rate_hz", "torque_limit", "offset_weight", "lambda_margin"):
            real_number(f"{where}.{name}", getattr(self, name), positive=True)
        if isinstance(self.nc, bool) or not isinstance(self.nc, int) or self.nc < 1:
            raise ScenarioError(f"{where}.nc: must be an integer >= 1, got {self.nc!r}")
        if isinstance(self.mas_max_steps, bool) or not isinstance(self.mas_max_steps, int) \
                or self.mas_max_steps < 1:
            raise ScenarioError(f"{where}.mas_max_steps: must be an integer >= 1, "
                                f"got {self.mas_max_steps!r}")
        if self.solver not in SOLVERS:
            raise ScenarioError(f"{where}.solver: must be one of {', '.join(SOLVERS)}, "
                                f"got {self.solver!r}")
        if len(self.output_limits) != 4:
            raise ScenarioError(f"{where}.output_limits: needs 4 numbers (theta_p, vx, vy, "
                                f"dphi), got {len(self.output_limits)}")
        for name in ("slack_weights", "terminal_slack_weights"):
            if len(getattr(self, name)) != 2:
                raise ScenarioError(f"{where}.{name}: needs 2 numbers (linear, quadratic), "
                                    f"got {len(getattr(self, name))}")
        try:
            self.settings().validate()
        except ParameterError as e:
            raise ScenarioError(f"{where}.{e}") from None

    def logged_outputs(self):
        """The per-update diagnostics (cost, mode, solve time, ...)."""
        return ("diagnostics",)

    def make_controller(self, params: CmdParameters, reference=None):
        """Design (cached) and build the controller; returns ``(system, info)``.

        ``info["solve_stats"]`` is the system's `MpcController.stats`, updated
        in place during the run (so summary.json reports the solve times).
        """
        try:
            design = cached_design(params, self.settings())
        except ParameterError as e:
            raise ScenarioError(f"controller.{e}") from None
        except DomainError as e:  # e.g. a terminal set not determined (a high rate_hz)
            raise ScenarioError(f"controller: {e}") from None
        system = MpcController(design, solver=self.solver, dual_mode=self.dual_mode)
        tset = design.terminal_set
        info = {"type": self.type, "rate_hz": self.rate_hz, "nc": self.nc,
                "torque_limit_Nm": self.torque_limit, "Q_diag": list(self.Q), "R": self.R,
                "solver": self.solver, "dual_mode": self.dual_mode,
                "qp_variables": design.n_z, "qp_constraints": int(design.qp.A.shape[0]),
                "terminal_set_rows": int(tset.G.shape[0]),
                "terminal_set_steps": int(tset.steps),
                "lambda_min": design.lambda_min, "lambda": design.lam,
                "closed_loop_max_abs_eigenvalue":
                    float(np.max(np.abs(np.linalg.eigvals(design.Phi)))),
                "solve_stats": system.stats}
        return system, info


