"""QP back ends for the MPC's condensed QP (`cmd_drake.control.mpc.CondensedQp`), pure math.

Every back end solves ``min 0.5 z'Hz + g'z  s.t.  lb <= A z <= ub, z_lb <= z <= z_ub``
where only ``g``, ``lb`` and ``ub`` change from call to call (``H``, ``A`` and
the box are the design's constants), and returns a `QpResult`.

``clarabel`` (`MathProgQp`)
    The reference path: Drake's `MathematicalProgram` built once (quadratic
    cost, linear cost, one linear constraint, a bounding box), its
    coefficients and bounds updated each call, solved by Drake's Clarabel
    (interior point; gap and feasibility tolerances 1e-12).
``osqp``
    The same program solved by Drake's OSQP (``eps 1e-6``; Drake 1.51 ignores
    the initial guess, so it is not warm-started).
``daqp``
    DAQP's dual active-set method (`daqp.Model`): set up (and ``H`` factorised)
    once; each call updates the linear term and bounds, and the solver starts
    from the working set of the previous call (hot start).
``proxsuite``
    ProxQP dense, initialised once, warm-started from the previous primal and
    dual solution.
``osqp_direct``
    The ``osqp`` package itself, set up once (sparse ``H`` and ``A``),
    ``update(q, l, u)`` each call, ``warm_starting`` on, polished.

The back ends beyond Clarabel and Drake's OSQP are optional packages: asking
for one that is not installed raises `ParameterError` naming the package.

Which back ends the loop may use
--------------------------------
Only those that agree with the reference to 1e-6 (applied torque u_0 and plan
c, c_inf) on the QPs the closed loop generates: `LOOP_SOLVERS` (``clarabel``,
``daqp``; `tests.test_mpc_scenarios` checks it on QPs of real closed-loop
runs).  The others are `BENCHMARK_ONLY`: `benchmarks/bench_mpc.py` measures
and prints their disagreement.  At the settings tried they miss 1e-6: on the
thesis preset's QP (slack weights 1e-5 .. 1e5) ADMM (OSQP, eps 1e-6 and 1e-9,
polished, up to 20000 iterations) and the proximal method (ProxQP, eps 1e-9,
4000 iterations) stop short of their tolerance on the hard steps, and OSQP's
polishing (an active-set refinement, which reaches 1e-7 where it succeeds)
fails on those same steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ParameterError

__all__ = ["QpResult", "HardFirstQp", "SOLVERS", "LOOP_SOLVERS", "BENCHMARK_ONLY",
           "check_loop_solver", "make_solver", "MathProgQp", "solver_available"]

#: Back-end names (module docstring) and the package each needs.
SOLVERS = {"clarabel": "drake", "osqp": "drake", "daqp": "daqp", "proxsuite": "proxsuite",
           "osqp_direct": "osqp"}
#: Back ends the closed loop may use: they agree with the reference to 1e-6.
LOOP_SOLVERS = ("clarabel", "daqp")
#: The others, benchmark-only, with why (measured by benchmarks/bench_mpc.py on
#: 627 closed-loop QPs, n_c = 10; BENCHMARKS.md; proxsuite and osqp_direct in an
#: earlier run, before hard_first: their packages are not in this venv).
BENCHMARK_ONLY = {
    "osqp": "ADMM at eps 1e-6 is up to 1.5e-2 N m off the reference in u_0",
    "proxsuite": "1.4e-3 N m off in u_0; 8 of 627 QPs did not converge in 4000 iterations",
    "osqp_direct": "polished to 1e-7 where it converges, but 20 of 627 QPs stopped inaccurate",
}
_BIG = 1e20  # "infinite" bound for back ends that want finite numbers
#: Iteration cap of the first-order / proximal back ends (proxsuite, osqp_direct):
#: on the thesis preset's QP (slack weights 1e-5 .. 1e5) they otherwise ran for
#: seconds to minutes on a hard step (measured: 421 s for one ProxQP solve).
MAX_ITER = 4000


@dataclass
class QpResult:
    """``ok``; the solution ``z`` (None when not ok); ``objective`` (0.5 z'Hz +
    g'z); ``wall_s`` (around the back end's solve call); ``iterations``;
    ``active`` (constraints active at the solution, box included)."""

    ok: bool
    z: np.ndarray | None
    objective: float
    wall_s: float
    iterations: int
    active: int


def solver_available(name: str) -> bool:
    """Whether back end ``name``'s package imports."""
    pkg = SOLVERS.get(name)
    if pkg is None:
        return False
    if pkg == "drake":
        return True
    try:
        __import__("proxsuite" if pkg == "proxsuite" else pkg)
    except ImportError:
        return False
    return True


def _active(qp, z, lb, ub, tol=1e-7):
    Az = qp.A @ z
    n = np.sum((np.abs(Az - ub) <= tol * (1 + np.abs(ub))) | (np.abs(Az - lb) <= tol * (1 + np.abs(lb))))
    n += np.sum((np.abs(z - qp.z_lb) <= tol) | (np.abs(z - qp.z_ub) <= tol))
    return int(n)


class MathProgQp:
    """The reference path: a `MathematicalProgram` built once (module docstring)."""

    def __init__(self, qp, solver: str = "clarabel", tolerance: float = 1e-6):
        from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions
        if solver not in ("clarabel", "osqp"):
            raise ParameterError(f"solver: MathProgQp takes clarabel or osqp, got {solver!r}")
        self.qp = qp
        n = qp.H.shape[0]
        prog = MathematicalProgram()
        self.z = prog.NewContinuousVariables(n, "z")
        prog.AddQuadraticCost(qp.H, np.zeros(n), 0.0, self.z, is_convex=True)
        self._linear_cost = prog.AddLinearCost(np.zeros(n), 0.0, self.z).evaluator()
        self._constraint = prog.AddLinearConstraint(qp.A, qp.lb0, qp.ub0, self.z).evaluator()
        prog.AddBoundingBoxConstraint(qp.z_lb, qp.z_ub, self.z)
        self.prog = prog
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

    def solve(self, g, lb, ub, guess=None) -> QpResult:
        self._linear_cost.UpdateCoefficients(g, 0.0)
        self._constraint.set_bounds(lb, ub)
        t0 = time.perf_counter()
        result = self.solver.Solve(self.prog, guess, self.options)
        wall = time.perf_counter() - t0
        ok = result.is_success()
        details = result.get_solver_details()
        it = int(getattr(details, "iter", getattr(details, "iterations", -1)))
        if not ok:
            return QpResult(False, None, math.nan, wall, it, 0)
        z = result.GetSolution(self.z)
        return QpResult(True, z, float(result.get_optimal_cost()), wall, it,
                        _active(self.qp, z, lb, ub))


def _finite(v):
    return np.clip(np.asarray(v, float), -_BIG, _BIG)


class DaqpQp:
    """DAQP hot-started from the previous working set (module docstring)."""

    def __init__(self, qp, tolerance: float = 1e-6):
        import daqp
        self.qp = qp
        self.n = qp.H.shape[0]
        self.box = np.nonzero(np.isfinite(qp.z_lb) | np.isfinite(qp.z_ub))[0]
        # DAQP's simple bounds are the first n entries of the bound vectors; keep
        # them for every variable (infinite ones are +-1e20).
        self.model = daqp.Model()
        self._lb_box, self._ub_box = _finite(qp.z_lb), _finite(qp.z_ub)
        self._ready = False
        self._daqp = daqp
        self.tolerance = tolerance
        # Set up (H factorised) here, at the parameter theta = 0, rather than in
        # the loop's first solve: that first setup took 24-31 ms of one control
        # step (measured in the y step and the figure of eight).
        self._setup(np.zeros(self.n), *self._bounds(qp.lb0, qp.ub0))

    def _bounds(self, lb, ub):
        return (np.concatenate([self._ub_box, _finite(ub)]),
                np.concatenate([self._lb_box, _finite(lb)]))

    def _setup(self, g, bu, bl):
        self.model.setup(self.qp.H, g, self.qp.A, bu, bl)
        s = self.model.settings
        # 1e-9 left one closed-loop QP of the vy disturbance 2e-6 off the
        # reference in the plan (a flat direction of the cost); 1e-12 agrees.
        s["primal_tol"] = 1e-12
        self.model.settings = s
        self._ready = True

    def solve(self, g, lb, ub, guess=None) -> QpResult:
        bu, bl = self._bounds(lb, ub)
        t0 = time.perf_counter()
        if not self._ready:
            self._setup(np.asarray(g, float), bu, bl)
        else:
            self.model.update(f=np.asarray(g, float), bupper=bu, blower=bl)
        z, fval, flag, info = self.model.solve()
        wall = time.perf_counter() - t0
        ok = flag >= 1
        it = int(info.get("iterations", -1))
        if not ok:
            # Start afresh next time, except after a proven infeasibility (flag
            # -1, the hard-first QP's usual answer while recovering): the
            # setup and factorisation of H stay valid.
            self._ready = flag == -1
            return QpResult(False, None, math.nan, wall, it, 0)
        lam = np.asarray(info.get("lam", []))
        return QpResult(True, np.array(z, dtype=float), float(fval), wall, it,
                        int(np.sum(np.abs(lam) > 0)))


class ProxsuiteQp:
    """ProxQP dense, warm-started from the previous solution (module docstring)."""

    def __init__(self, qp, tolerance: float = 1e-6):
        from proxsuite import proxqp
        self.qp = qp
        n, m = qp.H.shape[0], qp.A.shape[0]
        self._proxqp = proxqp
        self.solver = proxqp.dense.QP(n, 0, m, True)
        self.solver.settings.eps_abs = 1e-9
        self.solver.settings.eps_rel = 0.0
        self.solver.settings.max_iter = MAX_ITER
        self.solver.settings.max_iter_in = 100  # inner (semi-smooth Newton) iterations
        self.solver.settings.verbose = False
        self._ready = False

    def solve(self, g, lb, ub, guess=None) -> QpResult:
        qp, s = self.qp, self.solver
        t0 = time.perf_counter()
        if not self._ready:
            s.settings.initial_guess = self._proxqp.InitialGuess.NO_INITIAL_GUESS
            s.init(qp.H, np.asarray(g, float), None, None, qp.A, _finite(lb), _finite(ub),
                   _finite(qp.z_lb), _finite(qp.z_ub))
            self._ready = True
        else:
            s.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            s.update(g=np.asarray(g, float), l=_finite(lb), u=_finite(ub))
        s.solve()
        wall = time.perf_counter() - t0
        info = s.results.info
        ok = info.status == self._proxqp.PROXQP_SOLVED
        it = int(info.iter)
        if not ok:
            self._ready = False
            return QpResult(False, None, math.nan, wall, it, 0)
        z = np.array(s.results.x, dtype=float)
        return QpResult(True, z, float(0.5 * z @ qp.H @ z + np.dot(g, z)), wall, it,
                        _active(qp, z, lb, ub))


class OsqpDirectQp:
    """The ``osqp`` package, set up once, warm-started (module docstring)."""

    def __init__(self, qp, tolerance: float = 1e-6):
        import osqp
        from scipy import sparse
        self.qp = qp
        n = qp.H.shape[0]
        box = np.nonzero(np.isfinite(qp.z_lb) | np.isfinite(qp.z_ub))[0]
        S = np.zeros((box.size, n))
        S[np.arange(box.size), box] = 1.0
        self.box = box
        self.Afull = sparse.csc_matrix(np.vstack([qp.A, S]))
        self.P = sparse.csc_matrix(np.triu(qp.H))
        self.solver = osqp.OSQP()
        self._osqp = osqp
        self._ready = False
        self.tol = 1e-9

    def _bounds(self, lb, ub):
        return (np.concatenate([_finite(lb), _finite(self.qp.z_lb[self.box])]),
                np.concatenate([_finite(ub), _finite(self.qp.z_ub[self.box])]))

    def solve(self, g, lb, ub, guess=None) -> QpResult:
        l, u = self._bounds(lb, ub)
        t0 = time.perf_counter()
        if not self._ready:
            self.solver = self._osqp.OSQP()
            self.solver.setup(P=self.P, q=np.asarray(g, float), A=self.Afull, l=l, u=u,
                              verbose=False, warm_starting=True, polishing=True,
                              eps_abs=self.tol, eps_rel=self.tol, max_iter=MAX_ITER)
            self._ready = True
        else:
            self.solver.update(q=np.asarray(g, float), l=l, u=u)
        res = self.solver.solve()
        wall = time.perf_counter() - t0
        status = str(res.info.status).lower()
        ok = status.startswith("solved") and "inaccurate" not in status
        it = int(res.info.iter)
        if not ok:
            self._ready = False
            return QpResult(False, None, math.nan, wall, it, 0)
        z = np.array(res.x, dtype=float)
        return QpResult(True, z, float(res.info.obj_val), wall, it, _active(self.qp, z, lb, ub))


def check_loop_solver(name: str) -> None:
    """Raise `ParameterError` (one line) unless ``name`` is one of `LOOP_SOLVERS`."""
    if name in BENCHMARK_ONLY:
        raise ParameterError(f"solver: {name} is benchmark-only ({BENCHMARK_ONLY[name]}; "
                             f"the loop takes {', '.join(LOOP_SOLVERS)})")
    if name not in LOOP_SOLVERS:
        raise ParameterError(f"solver: must be one of {', '.join(LOOP_SOLVERS)}, got {name!r}")


class HardFirstQp:
    """Back end ``name`` first on the QP with the slacks of ``qp.hard_first``
    held at zero, then, only if that is infeasible (or fails), on the softened
    QP (``qp.priced_H``'s when the caller says the state is ``inside`` the
    true output limits) (`cmd_drake.control.mpc_preview.PreviewMpcSettings.hard_first`).
    Each has its own solver instance, so each keeps its own warm / hot start.
    ``wall_s`` and ``iterations`` of a result count both solves; ``softened``
    tells which QP answered the last call."""

    def __init__(self, name: str, qp, tolerance: float = 1e-6):
        import dataclasses
        z_ub = np.array(qp.z_ub, dtype=float)
        z_ub[np.asarray(qp.hard_first, bool)] = 0.0
        hard = dataclasses.replace(qp, z_ub=z_ub, hard_first=None, priced_H=None)
        soft = dataclasses.replace(qp, hard_first=None, priced_H=None)
        self.qp = qp
        self.hard = _make(name, hard, tolerance)
        self.soft = _make(name, soft, tolerance)
        self.priced = None
        if getattr(qp, "priced_H", None) is not None:
            self.priced = _make(name, dataclasses.replace(qp, H=qp.priced_H, hard_first=None,
                                                          priced_H=None), tolerance)
        self.softened = False

    def solve(self, g, lb, ub, guess=None, inside: bool = False) -> QpResult:
        """Solve with every slack held at zero; only if that is infeasible, solve the
        softened QP (its slacks priced by ``qp.priced_H`` when ``inside``: the
        state within the true output limits). ``softened`` records whether the
        hard QP did not answer."""
        r = self.hard.solve(g, lb, ub, guess)
        self.softened = not r.ok
        if r.ok:
            return r
        soft = self.priced if (inside and self.priced is not None) else self.soft
        r2 = soft.solve(g, lb, ub, guess)
        r2.wall_s += r.wall_s
        r2.iterations += max(r.iterations, 0)
        return r2


def _make(name, qp, tolerance):
    if name in ("clarabel", "osqp"):
        return MathProgQp(qp, name, tolerance)
    return {"daqp": DaqpQp, "proxsuite": ProxsuiteQp, "osqp_direct": OsqpDirectQp}[name](
        qp, tolerance)


def make_solver(name: str, qp, tolerance: float = 1e-6):
    """The back end ``name`` (`SOLVERS`) for the condensed QP ``qp`` (a
    `HardFirstQp` pair when ``qp.hard_first`` marks slacks)."""
    if name not in SOLVERS:
        raise ParameterError(f"solver: must be one of {', '.join(SOLVERS)}, got {name!r}")
    if not solver_available(name):
        raise ParameterError(f"solver: {name} needs the Python package {SOLVERS[name]!r} "
                             f"(pip install {SOLVERS[name]})")
    mask = getattr(qp, "hard_first", None)
    if mask is not None and np.any(mask):
        return HardFirstQp(name, qp, tolerance)
    return _make(name, qp, tolerance)
