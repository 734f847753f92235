"""The dual-mode MPC of thesis chapter 6 as a discrete Drake controller.

`MpcController` runs at the design's rate and serves both designs: the
pseudo-reference MPC of `cmd_drake.control.mpc` (parameter: the error ``e``)
and the thesis' reference-previewing MPC with ``c_inf`` of
`cmd_drake.control.mpc_preview` (parameter: ``[x; r_1..r_nr]`` in the body
frame, the previewed poses read from the reference config's ``preview``
hook).  At every update it forms the parameter and

* **mode 0** (``MODE_LQR``): when the design knows the QP's answer without
  solving it (``design.dual_mode_solution``: the error inside the terminal set
  of the pseudo-reference design, where the optimum is the LQR; the
  unconstrained optimum feasible for the previewing design), that answer is
  applied;
* **mode 1** (``MODE_QP``): otherwise the condensed QP is solved by the chosen
  back end (`cmd_drake.control.qp_solvers.LOOP_SOLVERS`: ``clarabel``, the
  reference MathematicalProgram path, or ``daqp`` hot-started from the previous
  working set; the back ends that agree with the reference to 1e-6) and its
  first move applied.  ``osqp``, ``proxsuite`` and ``osqp_direct`` are
  benchmark-only (`benchmarks/bench_mpc.py`) and refused in the loop.

If the solver fails (``mode = 2``, ``MODE_SHIFTED``) the shifted previous plan
is applied; with no plan yet (``mode = 3``) the saturated underlying law.
Every fallback is counted (``stats["fallback_steps"]``, and the diagnostics'
``fallbacks``).  The applied torques are always clipped to the limit (the QP's
own ``u_0`` differs from it only by solver tolerance; its largest magnitude
is recorded).

Ports: inputs ``state`` (8), ``reference`` (8); outputs ``wheel_torques``
(n_w, held) and ``diagnostics`` (`DIAGNOSTICS`, then ``c_0`` (n_w), ``c_inf``
(n_w) and `EXTRA_DIAGNOSTICS`, held from the last update).  Two timings,
both ``time.perf_counter`` wall times (s): ``solve_times`` holds the back
end's solve call alone, one entry per step that called it (the QP steps and
the failed solves; ``stats`` has their total and max), and ``update_wall_s``
(`DiscreteTorqueController`) the whole update of every control step:
forming the parameter, the dual-mode check, updating and solving the QP or
applying the known answer (the LQR-mode steps), the diagnostics.
"""

import math

import numpy as np

from cmd_drake.control.qp_solvers import SOLVERS, make_solver
from cmd_drake.errors import ParameterError
from cmd_drake.systems.discrete_controller import DiscreteTorqueController, saturate

#: Leading entries of the ``diagnostics`` output (then c_0 (n_w), c_inf (n_w)
#: and `EXTRA_DIAGNOSTICS`).
DIAGNOSTICS = ("cost", "solve_time_s", "mode", "iterations", "qp_max_abs_u0",
               "terminal_margin")
#: Entries after c_0 and c_inf: constraints active at the QP's solution, the
#: running count of fallback steps, the largest slack of the plan.
EXTRA_DIAGNOSTICS = ("active_set", "fallbacks", "max_slack")
#: Modes: no QP needed (the LQR in the terminal set, or the unconstrained
#: optimum feasible), QP, shifted previous plan, saturated LQR.
MODE_LQR, MODE_QP, MODE_SHIFTED, MODE_SATURATED_LQR = 0, 1, 2, 3


class MpcQp:
    """The design's condensed QP with one back end (`cmd_drake.control.qp_solvers`).

    ``solve(theta, guess)`` updates the linear cost and the bounds for the
    parameter ``theta`` (the error ``e`` of the pseudo-reference design, ``[x;
    r]`` of the previewing one) and solves; returns ``(ok, z, cost, wall_s,
    iterations)``, ``cost`` the full objective (constant included); ``last``
    keeps the back end's `QpResult`.  ``tolerance``: OSQP's ``eps_abs`` /
    ``eps_rel``; Clarabel's gap and feasibility tolerances are its square.
    """

    def __init__(self, design, solver: str = "clarabel", tolerance: float = 1e-6):
        if solver not in SOLVERS:
            raise ParameterError(f"solver: must be one of {', '.join(SOLVERS)}, got {solver!r}")
        self.design = design
        self.solver_name = solver
        self.backend = make_solver(solver, design.qp, tolerance)
        self.last = None
        self._G_true = None
        if getattr(design.qp, "priced_H", None) is not None:
            from cmd_drake.control.mpc_constraints import output_rows
            self._G_true, _ = output_rows(*design.settings.output_limits,
                                          facets=design.settings.facets)

    def solve(self, theta, guess=None):
        g, lb, ub, const = self.design.qp.update(theta)
        if self._G_true is not None:
            inside = bool(np.all(self._G_true @ np.asarray(theta, float)[:8] <= 1.0 + 1e-12))
            r = self.backend.solve(g, lb, ub, guess, inside=inside)
        else:
            r = self.backend.solve(g, lb, ub, guess)
        self.last = r
        return r.ok, r.z, (r.objective + const) if r.ok else math.nan, r.wall_s, r.iterations


class MpcController(DiscreteTorqueController):
    """Dual-mode MPC wheel-torque controller (module docstring).

    Parameters
    ----------
    design : MpcDesign or PreviewMpcDesign
        From `cmd_drake.control.mpc.design_mpc` (pseudo-reference) or
        `cmd_drake.control.mpc_preview.design_preview_mpc` (the thesis' c_inf
        and reference preview).
    solver : one of `cmd_drake.control.qp_solvers.SOLVERS`.
    dual_mode : bool
        Skip the QP when its answer is known (default): inside the terminal set
        (pseudo-reference design), or when the unconstrained optimum is
        feasible (previewing design).  False solves the QP at every step.
    preview : callable, optional
        ``preview(times) -> (len(times), 3)`` world poses (x, y, phi) of the
        reference at future times (a reference config's ``preview`` hook);
        the previewing design reads it at ``t + j Ts``, j = 1..n_r.  None
        holds the ``reference`` input's pose over the preview.
    """

    def __init__(self, design, solver: str = "clarabel", dual_mode: bool = True,
                 preview=None):
        DiscreteTorqueController.__init__(self, design.n_w, design.dt)
        self.design = design
        self.torque_limit = float(design.settings.torque_limit)
        self.dual_mode = bool(dual_mode)
        self.qp = MpcQp(design, solver)
        self.preview = preview
        self._preview_offsets = design.dt * np.arange(1, getattr(design, "nr", 0) + 1)
        n, nz = design.n_w, design.n_z
        self.n_diagnostics = len(DIAGNOSTICS) + 2 * n + len(EXTRA_DIAGNOSTICS)
        self._diag_index = self.DeclareDiscreteState(self.n_diagnostics)
        self._plan_index = self.DeclareDiscreteState(nz + 1)  # [z, have_plan]
        self._diag_port = self.DeclareStateOutputPort("diagnostics", self._diag_index)
        self.stats = {"qp_steps": 0, "lqr_steps": 0, "fallback_steps": 0,
                      "solve_time_total_s": 0.0, "solve_time_max_s": 0.0,
                      "qp_max_abs_u0_Nm": 0.0}
        self.solve_times = []  # wall time of every QP solve (s), for the summary

    def get_diagnostics_output_port(self):
        return self._diag_port

    def parameter(self, x, x_ref=None, t: float = 0.0):
        """The QP's parameter at time ``t`` for state ``x`` and reference ``x_ref``."""
        preview = None
        if self.preview is not None and self._preview_offsets.size:
            preview = self.preview(t + self._preview_offsets)
        return self.design.parameter(x, x_ref, preview)

    def control(self, theta, plan=None):
        """One update from the parameter ``theta``; ``plan`` the previous solution or None.

        Returns ``(tau, z, diagnostics)``.
        """
        d = self.design
        n, k0 = d.n_w, len(DIAGNOSTICS)
        diag = np.zeros(self.n_diagnostics)
        z_free, margin = d.dual_mode_solution(theta)
        diag[5] = margin
        extra = k0 + 2 * n
        diag[extra + 1] = self.stats["fallback_steps"]
        if self.dual_mode and z_free is not None:
            diag[0] = d.qp.cost(z_free, theta)
            diag[2] = MODE_LQR
            diag[k0 + n:k0 + 2 * n] = d.split(z_free)["c_inf"]
            diag[k0:k0 + n] = d.split(z_free)["c"][0]
            self.stats["lqr_steps"] += 1
            return saturate(d.first_input(z_free, theta), self.torque_limit), z_free, diag
        guess = d.shifted(plan) if plan is not None else None
        ok, z, cost, wall, it = self.qp.solve(theta, guess)
        diag[1], diag[3] = wall, it
        self.stats["solve_time_total_s"] += wall
        self.stats["solve_time_max_s"] = max(self.stats["solve_time_max_s"], wall)
        self.solve_times.append(wall)
        if ok:
            u0 = d.first_input(z, theta)
            parts = d.split(z)
            diag[0], diag[2], diag[4] = cost, MODE_QP, float(np.max(np.abs(u0)))
            diag[k0:k0 + n], diag[k0 + n:k0 + 2 * n] = parts["c"][0], parts["c_inf"]
            diag[extra] = self.qp.last.active
            slack = parts.get("s", parts.get("s_h"))
            diag[extra + 2] = float(np.max(slack)) if slack is not None and slack.size else 0.0
            self.stats["qp_steps"] += 1
            self.stats["qp_max_abs_u0_Nm"] = max(self.stats["qp_max_abs_u0_Nm"], diag[4])
            return saturate(u0, self.torque_limit), z, diag
        self.stats["fallback_steps"] += 1
        diag[extra + 1] = self.stats["fallback_steps"]
        if guess is not None:
            diag[0], diag[2] = d.qp.cost(guess, theta), MODE_SHIFTED
            return saturate(d.first_input(guess, theta), self.torque_limit), guess, diag
        diag[0], diag[2] = math.nan, MODE_SATURATED_LQR
        return saturate(d.lqr_input(theta), self.torque_limit), None, diag

    def _update(self, context, discrete_state, inputs):
        x, x_ref = inputs[0], inputs[1]   # ports state, reference (optional)
        theta = self.parameter(x, x_ref, context.get_time())
        stored = context.get_discrete_state(self._plan_index).get_value()
        plan = stored[:-1] if stored[-1] > 0.5 else None
        tau, z, diag = self.control(theta, plan)
        discrete_state.set_value(self._tau_index, tau)
        discrete_state.set_value(self._diag_index, diag)
        new = np.zeros_like(stored)
        if z is not None:
            new[:-1], new[-1] = z, 1.0
        discrete_state.set_value(self._plan_index, new)
