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

import numpy as np

from cmd_drake.control.mpc import (MpcDesign, tracking_error)
from cmd_drake.errors import ParameterError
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
