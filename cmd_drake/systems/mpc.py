"""The dual-mode MPC of thesis chapter 6 as a discrete Drake controller.

`MpcController` runs at the MPC's rate (default 50 Hz, Ts = 20 ms; see
`cmd_drake.control.mpc`).  At every update it forms the error ``e`` of the
state against the reference (body-frame position error, as the LQR) and

* **mode 2** (``mode = 0`` in the diagnostics): if ``e`` lies in the terminal
  set the LQR ``tau = -K e`` is applied without solving anything (it is the
  QP's optimum there: `cmd_drake.control.mpc`);
* **mode 1** (``mode = 1``): otherwise the condensed QP is solved and its first
  move ``u_0 = -K (e - E delta) + c_0`` applied.

The `MathematicalProgram` is built once (a constant quadratic cost, a linear
cost, one linear constraint block and a bounding box); each update only calls
``LinearCost.UpdateCoefficients`` and ``LinearConstraint.set_bounds`` (Drake's
``updating_costs_and_constraints`` tutorial).  Solver: OSQP (default,
``eps_abs = eps_rel = 1e-6``, polishing on) or Clarabel (default; gap and
feasibility tolerances 1e-12).  The shifted previous
plan is passed as the initial guess, but Drake 1.51's ``OsqpSolver`` ignores
initial guesses (measured: identical iteration counts with and without) and
Clarabel is an interior-point method, so neither is actually warm-started.

If the solver fails (``mode = 2``) the shifted previous plan (feasible for the
nominal model) is applied; with no plan yet (``mode = 3``) the saturated LQR.
The applied torques are always clipped to the limit (the QP's own ``u_0``
differs from it only by solver tolerance; its largest magnitude is recorded).

Ports: inputs ``state`` (8), ``reference`` (8); outputs ``wheel_torques``
(n_w, held) and ``diagnostics`` (`DIAGNOSTICS` then ``c_0`` (n_w) and
``c_inf`` (n_w), held from the last update).  ``stats`` holds the solve-time
totals of the QP steps (wall-clock ``time.perf_counter`` around ``Solve``).
"""

import math
import time
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.validation import real_number as _number
from cmd_drake.control.mpc import (AGGRESSIVE_Q_DIAG, AGGRESSIVE_R, DEFAULT_LAMBDA_MARGIN,
                                   DEFAULT_NC, DEFAULT_OFFSET_WEIGHT, DEFAULT_OUTPUT_LIMITS,
                                   DEFAULT_RATE_HZ, DEFAULT_SLACK_WEIGHTS,
                                   DEFAULT_TERMINAL_SLACK_WEIGHTS, DEFAULT_TORQUE_LIMIT,
                                   MpcDesign, MpcSettings, design_mpc, tracking_error)
from cmd_drake.errors import DomainError, ParameterError, ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.discrete_controller import DiscreteTorqueController, saturate

#: Leading entries of the ``diagnostics`` output (then c_0 and c_inf, n_w each).
DIAGNOSTICS = ("cost", "solve_time_s", "mode", "iterations", "qp_max_abs_u0",
               "terminal_margin")
#: Modes: LQR in the terminal set, QP, shifted previous plan, saturated LQR.
MODE_LQR, MODE_QP, MODE_SHIFTED, MODE_SATURATED_LQR = 0, 1, 2, 3
SOLVERS = ("osqp", "clarabel")


class MpcQp:
    """The design's condensed QP as a `MathematicalProgram`, built once.

    ``solve(e, guess)`` updates the linear cost and the bounds for the error
    ``e`` and solves; returns ``(ok, z, cost, wall_s, iterations)``.
    ``tolerance``: OSQP's ``eps_abs``/``eps_rel``; Clarabel's gap and
    feasibility tolerances are its square (1e-12).
    """

    def __init__(self, design: MpcDesign, solver: str = "clarabel", tolerance: float = 1e-6):
        from pydrake.solvers import (ClarabelSolver, MathematicalProgram, OsqpSolver,
                                     SolverOptions)
        if solver not in SOLVERS:
            raise ParameterError(f"solver: must be one of {', '.join(SOLVERS)}, got {solver!r}")
        self.design = design
        qp = design.qp
        prog = MathematicalProgram()
        self.z = prog.NewContinuousVariables(design.n_z, "z")
        prog.AddQuadraticCost(qp.H, np.zeros(design.n_z), 0.0, self.z, is_convex=True)
        self._linear_cost = prog.AddLinearCost(qp.g0, 0.0, self.z).evaluator()
        lb, ub = qp.lb0, qp.ub0
        self._constraint = prog.AddLinearConstraint(qp.A, lb, ub, self.z).evaluator()
        prog.AddBoundingBoxConstraint(qp.z_lb, qp.z_ub, self.z)
        self.prog = prog
        self.solver_name = solver
        self.solver = OsqpSolver() if solver == "osqp" else ClarabelSolver()
        self.options = SolverOptions()
        sid = self.solver.solver_id()
        if solver == "osqp":
            for k, v in (("eps_abs", tolerance), ("eps_rel", tolerance), ("max_iter", 20000)):
                self.options.SetOption(sid, k, v)
        else:
            # The interior point's argmin is only ~sqrt(gap / H) accurate: near an
            # active constraint a gap of 1e-8 left c_0 1e-4 N m off the LQR's
            # input; 1e-12 costs one or two more iterations (~14).
            for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
                self.options.SetOption(sid, k, tolerance ** 2)

    def solve(self, e, guess=None):
        g, lb, ub, const = self.design.qp.update(e)
        self._linear_cost.UpdateCoefficients(g, const)
        self._constraint.set_bounds(lb, ub)
        t0 = time.perf_counter()
        result = self.solver.Solve(self.prog, guess, self.options)
        wall = time.perf_counter() - t0
        ok = result.is_success()
        z = result.GetSolution(self.z) if ok else None
        cost = result.get_optimal_cost() if ok else math.nan
        details = result.get_solver_details()
        it = getattr(details, "iter", getattr(details, "iterations", -1))
        return ok, z, float(cost), wall, int(it)


class MpcController(DiscreteTorqueController):
    """Dual-mode MPC wheel-torque controller (module docstring).

    Parameters
    ----------
    design : MpcDesign
        From `cmd_drake.control.mpc.design_mpc`.
    solver : ``"osqp"`` or ``"clarabel"``.
    dual_mode : bool
        Apply the LQR without a QP inside the terminal set (default).  False
        solves the QP at every step (for checking that both agree there).
    """

    def __init__(self, design: MpcDesign, solver: str = "clarabel", dual_mode: bool = True):
        DiscreteTorqueController.__init__(self, design.n_w, design.dt)
        self.design = design
        self.torque_limit = float(design.settings.torque_limit)
        self.dual_mode = bool(dual_mode)
        self.qp = MpcQp(design, solver)
        n, nz = design.n_w, design.n_z
        self.n_diagnostics = len(DIAGNOSTICS) + 2 * n
        self._diag_index = self.DeclareDiscreteState(self.n_diagnostics)
        self._plan_index = self.DeclareDiscreteState(nz + 1)  # [z, have_plan]
        self._diag_port = self.DeclareStateOutputPort("diagnostics", self._diag_index)
        self.stats = {"qp_steps": 0, "lqr_steps": 0, "fallback_steps": 0,
                      "solve_time_total_s": 0.0, "solve_time_max_s": 0.0,
                      "qp_max_abs_u0_Nm": 0.0}

    def get_diagnostics_output_port(self):
        return self._diag_port

    def reset_stats(self):
        for k in self.stats:
            self.stats[k] = 0 if k.endswith("steps") else 0.0

    def control(self, e, plan=None):
        """One update from error ``e``; ``plan`` the previous solution or None.

        Returns ``(tau, z, diagnostics)`` (``z`` None in mode 2).
        """
        d = self.design
        n = d.n_w
        margin = d.terminal_set.margin(e)
        diag = np.zeros(self.n_diagnostics)
        diag[5] = margin
        if self.dual_mode and margin <= 1e-9:
            tau = d.lqr_input(e)
            diag[0] = float(e @ d.P @ e)
            diag[2] = MODE_LQR
            self.stats["lqr_steps"] += 1
            return saturate(tau, self.torque_limit), None, diag
        guess = d.shifted(plan) if plan is not None else None
        ok, z, cost, wall, it = self.qp.solve(e, guess)
        diag[1], diag[3] = wall, it
        self.stats["solve_time_total_s"] += wall
        self.stats["solve_time_max_s"] = max(self.stats["solve_time_max_s"], wall)
        if ok:
            u0 = d.first_input(z, e)
            parts = d.split(z)
            diag[0], diag[2], diag[4] = cost, MODE_QP, float(np.max(np.abs(u0)))
            diag[6:6 + n], diag[6 + n:6 + 2 * n] = parts["c"][0], parts["c_inf"]
            self.stats["qp_steps"] += 1
            self.stats["qp_max_abs_u0_Nm"] = max(self.stats["qp_max_abs_u0_Nm"], diag[4])
            return saturate(u0, self.torque_limit), z, diag
        self.stats["fallback_steps"] += 1
        if guess is not None:
            diag[0], diag[2] = d.qp.cost(guess, e), MODE_SHIFTED
            return saturate(d.first_input(guess, e), self.torque_limit), guess, diag
        diag[0], diag[2] = math.nan, MODE_SATURATED_LQR
        return saturate(d.lqr_input(e), self.torque_limit), None, diag

    def _update(self, context, discrete_state):
        x = self._state_port.Eval(context)
        x_ref = self._reference_port.Eval(context) if self._reference_port.HasValue(context) \
            else None
        e = tracking_error(x, x_ref)
        stored = context.get_discrete_state(self._plan_index).get_value()
        plan = stored[:-1] if stored[-1] > 0.5 else None
        tau, z, diag = self.control(e, plan)
        discrete_state.set_value(self._tau_index, tau)
        discrete_state.set_value(self._diag_index, diag)
        new = np.zeros_like(stored)
        if z is not None:
            new[:-1], new[-1] = z, 1.0
        discrete_state.set_value(self._plan_index, new)


# ----------------------------------------------------------------------------
# Scenario configuration (``controller: {type: mpc, ...}``)
# ----------------------------------------------------------------------------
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


@dataclass
class MpcControllerConfig:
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
            _number(f"{where}.Q[{i}]", q)
            if not (math.isfinite(q) and q >= 0):
                raise ScenarioError(f"{where}.Q[{i}]: must be finite and >= 0, got {q!r}")
        for name in ("R", "rate_hz", "torque_limit", "offset_weight", "lambda_margin"):
            _number(f"{where}.{name}", getattr(self, name), positive=True)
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

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def make_controller(self, params: CmdParameters):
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


# ----------------------------------------------------------------------------
# A small closed loop with the diagnostics logged (tests, examples)
# ----------------------------------------------------------------------------
def simulate_closed_loop(controller, params: CmdParameters, x0, x_ref, duration: float,
                         max_step: float = 0.002, upright_limit: float = math.pi / 2):
    """Simulate ``plant <- controller <- constant reference`` with Drake.

    The plant is `CmdPlant` without wheel angles (fixed-step RK3 at
    ``max_step``); ``controller`` any system with the controller contract of
    `cmd_drake.runner` (``MpcController``, ``LqrBalanceController``).  The run
    stops when ``|theta_p| > upright_limit``.

    Returns
    -------
    dict
        ``t`` (M,) the control instants ``k T``; ``x`` (M, 8) the state there;
        ``tau`` (M, n_w) the torque held from ``t``; ``diagnostics`` (M, ...)
        that update's diagnostics (if the controller has the port); ``fell``
        (bool); ``t_end``; ``wall_s`` (the simulation's wall time).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder, EventStatus
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from cmd_drake.systems.plant import CmdPlant

    period = controller.period
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("cmd_plant", CmdPlant(params, wheel_angles=False))
    builder.AddSystem(controller)
    source = builder.AddNamedSystem("reference", ConstantVectorSource(
        np.asarray(x_ref, dtype=float)))
    builder.Connect(plant.get_state_output_port(), controller.GetInputPort("state"))
    builder.Connect(source.get_output_port(), controller.GetInputPort("reference"))
    builder.Connect(controller.GetOutputPort("wheel_torques"),
                    plant.get_wheel_torques_input_port())
    x_log = LogVectorOutput(plant.get_state_output_port(), builder, period)
    tau_log = LogVectorOutput(controller.GetOutputPort("wheel_torques"), builder, period)
    d_log = None
    if controller.HasOutputPort("diagnostics"):
        d_log = LogVectorOutput(controller.GetOutputPort("diagnostics"), builder, period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3",
                                         max_step_size=max_step, use_error_control=False),
                         simulator)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    plant_context.SetContinuousState(np.asarray(x0, dtype=float))
    state = plant_context.get_continuous_state_vector()

    def monitor(root_context):
        if abs(state.GetAtIndex(3)) > upright_limit:
            return EventStatus.ReachedTermination(plant, "fell")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    t0 = time.perf_counter()
    status = simulator.AdvanceTo(duration)
    wall = time.perf_counter() - t0
    fell = status.reason() == status.ReturnReason.kReachedTerminationCondition

    def logged(logger):
        log = logger.FindLog(context)
        return log.sample_times(), log.data().T

    tx, X = logged(x_log)
    _, TAU = logged(tau_log)
    # Loggers publish at the end of the step reaching t_k, before the update at
    # t_k: the sample at t_{k+1} holds what update k computed (runner docstring).
    out = {"t": tx[:-1], "x": X[:-1], "tau": TAU[1:], "fell": bool(fell),
           "t_end": float(context.get_time()), "wall_s": wall}
    if d_log is not None:
        out["diagnostics"] = logged(d_log)[1][1:]
    return out
