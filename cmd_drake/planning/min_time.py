"""Trapezoidal minimum-time timing and the two-stage planner (thesis 7.4.22-30).

Stage 1, the nonlinear program (7.4.22-30).  Every segment of every flat
output i (x, y, phi) is reduced to a piecewise constant-acceleration
(trapezoidal) profile of three subsegments: quadratic, linear (cruise),
quadratic.  In velocity terms, with waypoint velocities ``u_{i,s}`` and cruise
velocity ``c_{i,s}``, subsegment durations ``tau_{i,s,1..3} >= 0``::

    min   sum_s T_s,     T_s = sum_k tau_{i,s,k}  for every i        (7.4.22-23)
    s.t.  (u_s + c) tau_1 / 2 + c tau_2 + (c + u_{s+1}) tau_3 / 2
              = w_{i,s+1} - w_{i,s}                                  (7.4.24-26)
          |c - u_s| <= a_i tau_1,  |u_{s+1} - c| <= a_i tau_3       (7.4.29-30)
          |c|, |u| <= v_i  (yaw: dphi_max)                          (7.4.28)
          u = 0 at the first and last waypoint (rest)                (7.4.25)

(the thesis' variables are the polynomial coefficients; these are the same
profiles written through their velocities, which makes every constraint
except the displacement bilinear-free).  The objective is the thesis' sum
over the three outputs divided by three (the segment durations are equal
across outputs).  The circular limit ``dx^2 + dy^2 <= v^2`` (7.4.27) is
enforced exactly on the quadratic, with three variants:

* ``"bound"`` (default): per segment, ``m_x^2 + m_y^2 <= v^2`` with
  ``m_i >= |u_{i,s}|, |c_{i,s}|, |u_{i,s+1}|``.  The trapezoidal x and y
  profiles of a segment have their own break times, so this is what
  guarantees the speed of the stage-1 profile never exceeds v (its largest
  |dx| and |dy| may coincide in time);
* ``"cruise"``: the thesis' (7.4.27) as printed, ``c_x^2 + c_y^2 <= v^2`` on
  the cruise velocities only (plus ``|u_i| <= v``): shorter, but the
  stage-1 speed can exceed v while x and y change phase at different times;
* ``None``: per-output limits only.

Solved with SNOPT (default) or IPOPT through `MathematicalProgram`, started
from the naive feasible timing (`naive_timing`: rest at every waypoint).

Stage 2: the full-degree optimally smooth polynomial of each flat output on
its own subsegment durations (`VelocityConstrainedProblem`; closed form by
default, or with the velocity limits enforced exactly by the recursive QP or
SOS).  Subsegments shorter than ``min_fraction`` of the output's longest
subsegment (a triangle profile has no cruise; a segment without speed change
has no ramps) are merged into their neighbours, so the full-degree problem
stays well conditioned (its cost scales as T^(1 - 2k) per subsegment: a
44:1 duration ratio already made the snap problem's Cholesky factor fail).
With ``sides``, x and y are solved jointly on the union of their breaks
under the inscribed M-gon (the circular limit, exact).  The result is one
`PiecewisePolynomial` per flat output: the segment (waypoint) times agree,
the subsegment breaks differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.planning.constrained import LinearBound, VelocityConstrainedProblem, axis_bounds
from cmd_drake.planning.polynomials import Vertex

__all__ = ["TrapezoidalLimits", "TrapezoidalTiming", "MinTimePlan", "naive_timing",
           "trapezoidal_timing", "solve_min_time", "plan_min_time"]


@dataclass(frozen=True)
class TrapezoidalLimits:
    """Limits of the trapezoidal timing (SI units).

    Attributes
    ----------
    v_max : float, speed limit of the flat outputs x, y (m/s); circular
    a_max : float, acceleration limit of x and y, per output (m/s^2)
    dphi_max : float, yaw-rate limit (rad/s)
    ddphi_max : float, yaw-acceleration limit (rad/s^2)
    """

    v_max: float
    a_max: float
    dphi_max: float = math.inf
    ddphi_max: float = math.inf

    def validate(self, where: str = "limits") -> "TrapezoidalLimits":
        for name in ("v_max", "a_max", "dphi_max", "ddphi_max"):
            value = getattr(self, name)
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ScenarioError(f"{where}.{name}: must be a positive number, "
                                    f"got {value!r}") from None
            if math.isnan(v) or v <= 0 or v == -math.inf:
                raise ScenarioError(f"{where}.{name}: must be positive, got {value!r}")
            if name in ("v_max", "a_max") and math.isinf(v):
                raise ScenarioError(f"{where}.{name}: must be finite, got {value!r}")
        return self

    def velocity(self) -> np.ndarray:
        return np.array([self.v_max, self.v_max, self.dphi_max], dtype=float)

    def acceleration(self) -> np.ndarray:
        return np.array([self.a_max, self.a_max, self.ddphi_max], dtype=float)


def _as_limits(limits) -> TrapezoidalLimits:
    if isinstance(limits, TrapezoidalLimits):
        return limits.validate()
    try:
        values = [float(x) for x in limits]
    except (TypeError, ValueError):
        raise ScenarioError(f"limits: must be TrapezoidalLimits or (v_max, a_max, dphi_max, "
                            f"ddphi_max), got {limits!r}") from None
    if len(values) not in (2, 4):
        raise ScenarioError(f"limits: need (v_max, a_max[, dphi_max, ddphi_max]), "
                            f"got {len(values)} values")
    return TrapezoidalLimits(*values).validate()


def _as_waypoints(waypoints) -> np.ndarray:
    try:
        W = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"waypoints: must be an (n, 3) array of (x, y, phi), "
                            f"got {waypoints!r}") from None
    if W.ndim != 2 or W.shape[1] not in (2, 3):
        raise ScenarioError(f"waypoints: must have shape (n, 3) (x, y, phi), got {W.shape}")
    if W.shape[0] < 2:
        raise ScenarioError(f"waypoints: need at least 2 waypoints, got {W.shape[0]}")
    if not np.all(np.isfinite(W)):
        bad = int(np.argmax(~np.all(np.isfinite(W), axis=1)))
        raise ScenarioError(f"waypoints[{bad}]: contains NaN or inf ({W[bad].tolist()})")
    if W.shape[1] == 2:
        W = np.hstack([W, np.zeros((W.shape[0], 1))])
    return W


@dataclass
class TrapezoidalTiming:
    """Stage-1 result: trapezoidal profiles of every flat output.

    Attributes
    ----------
    durations : (S,) segment durations T_s
    tau : (3, S, 3) subsegment durations (output, segment, subsegment)
    cruise : (3, S) cruise velocities
    waypoint_velocity : (3, S + 1)
    waypoints : (S + 1, 3)
    limits : TrapezoidalLimits
    solver : str
    """

    durations: np.ndarray
    tau: np.ndarray
    cruise: np.ndarray
    waypoint_velocity: np.ndarray
    waypoints: np.ndarray
    limits: TrapezoidalLimits
    solver: str = ""

    @property
    def total_duration(self) -> float:
        return float(np.sum(self.durations))

    def profile(self, output: int, t):
        """Velocity and acceleration of one output's trapezoidal profile at
        times t (from 0): two arrays like t (acceleration at a break: the
        value of the subsegment starting there)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        S = len(self.durations)
        starts = np.concatenate([[0.0], np.cumsum(self.durations)])
        vel, acc = np.zeros_like(t), np.zeros_like(t)
        for s in range(S):
            u0, c, u1 = (self.waypoint_velocity[output, s], self.cruise[output, s],
                         self.waypoint_velocity[output, s + 1])
            edges = starts[s] + np.concatenate([[0.0], np.cumsum(self.tau[output, s])])
            knots_v = [u0, c, c, u1]
            for k in range(3):
                a, b = edges[k], edges[k + 1]
                last = s == S - 1 and k == 2
                sel = (t >= a) & ((t <= b) if last else (t < b))
                if not np.any(sel) or b <= a:
                    continue
                slope = (knots_v[k + 1] - knots_v[k]) / (b - a)
                vel[sel] = knots_v[k] + slope * (t[sel] - a)
                acc[sel] = slope
        return vel, acc

    def positions(self) -> np.ndarray:
        """Positions reached at the end of every segment, (S + 1, 3), from the
        profile (equal to the waypoints at the solution)."""
        u0, c, u1 = self.waypoint_velocity[:, :-1], self.cruise, self.waypoint_velocity[:, 1:]
        tau = self.tau
        d = (u0 + c) / 2 * tau[:, :, 0] + c * tau[:, :, 1] + (c + u1) / 2 * tau[:, :, 2]
        return self.waypoints[0] + np.vstack([np.zeros(3), np.cumsum(d.T, axis=0)])


def _rest_to_rest(d, V, A):
    """Minimum time of a rest-to-rest trapezoid over |d| with limits V, A."""
    d = abs(d)
    if not math.isfinite(V):
        return 2.0 * math.sqrt(d / A) if math.isfinite(A) else 0.0
    if not math.isfinite(A):
        return d / V
    return d / V + V / A if d >= V * V / A else 2.0 * math.sqrt(d / A)


def _slow_trapezoid(d, T, A):
    """Rest-to-rest trapezoid covering d in exactly T (>= the minimum time):
    (cruise velocity, (tau1, tau2, tau3))."""
    if d == 0.0:
        return 0.0, (0.0, T, 0.0)
    ad = abs(d)
    if not math.isfinite(A):
        return d / T, (0.0, T, 0.0)
    disc = max(A * A * T * T - 4.0 * A * ad, 0.0)
    c = (A * T - math.sqrt(disc)) / 2.0
    r = c / A
    return math.copysign(c, d), (r, max(T - 2.0 * r, 0.0), r)


def naive_timing(waypoints, limits) -> TrapezoidalTiming:
    """A feasible timing that stops at every waypoint: each segment takes the
    slowest output's rest-to-rest minimum time, with x and y each limited to
    ``v_max / sqrt(2)`` so that the circular limit holds whatever their
    phases; the other outputs follow slower trapezoids of the same duration.
    Used as the initial guess of `trapezoidal_timing` and as its baseline."""
    W = _as_waypoints(waypoints)
    lim = _as_limits(limits)
    V = lim.velocity() * np.array([1 / math.sqrt(2), 1 / math.sqrt(2), 1.0])
    A = lim.acceleration()
    S = W.shape[0] - 1
    dW = np.diff(W, axis=0)
    T = np.array([max([_rest_to_rest(dW[s, i], V[i], A[i]) for i in range(3)] + [1e-3])
                  for s in range(S)])
    tau = np.zeros((3, S, 3))
    cruise = np.zeros((3, S))
    for s in range(S):
        for i in range(3):
            cruise[i, s], tau[i, s] = _slow_trapezoid(dW[s, i], T[s], A[i])
    return TrapezoidalTiming(T, tau, cruise, np.zeros((3, S + 1)), W, lim, "naive")


def trapezoidal_timing(waypoints, limits, circular: str | None = "bound",
                       solver: str = "snopt") -> TrapezoidalTiming:
    """Stage 1: the minimum-time trapezoidal program (7.4.22-30).

    Parameters
    ----------
    waypoints : (n, 3) array of (x, y, phi)
        The first and last are at rest; the others are position-only.
    limits : TrapezoidalLimits or (v_max, a_max, dphi_max, ddphi_max)
    circular : {"bound", "cruise", None}
        How the circular limit ``dx^2 + dy^2 <= v_max^2`` is enforced (module
        notes).
    solver : {"snopt", "ipopt"}
        SNOPT (default; ships with the Drake wheel) or IPOPT (tol 1e-10),
        which finds the same optimum more slowly (benchmarks/BENCHMARKS.md,
        "Planning").

    Returns
    -------
    TrapezoidalTiming
    """
    from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver
    W = _as_waypoints(waypoints)
    lim = _as_limits(limits)
    if circular not in ("bound", "cruise", None):
        raise ScenarioError(f"circular: must be 'bound', 'cruise' or None, got {circular!r}")
    init = naive_timing(W, lim)
    V, A = lim.velocity(), lim.acceleration()
    S = W.shape[0] - 1
    dW = np.diff(W, axis=0)
    prog = MathematicalProgram()
    tau = prog.NewContinuousVariables(3, S * 3, "tau").reshape(3, S, 3)
    c = prog.NewContinuousVariables(3, S, "c")
    u = prog.NewContinuousVariables(3, S - 1, "u") if S > 1 else None
    scale = max(float(np.max(init.durations)), 1e-3)
    prog.AddBoundingBoxConstraint(0.0, np.inf, tau.reshape(-1))

    def U(i, k):
        return 0.0 if (k == 0 or k == S or u is None) else u[i, k - 1]

    prog.AddLinearCost(np.full(3 * S, 1.0 / scale), 0.0, tau[0].reshape(-1))
    for s in range(S):
        for i in range(3):
            if i:                                                     # (7.4.23)
                prog.AddLinearEqualityConstraint(np.array([[1.0, 1, 1, -1, -1, -1]]), [0.0],
                                                 np.concatenate([tau[i, s], tau[0, s]]))
            u0, u1 = U(i, s), U(i, s + 1)
            disp = (u0 + c[i, s]) * tau[i, s, 0] / 2 + c[i, s] * tau[i, s, 1] \
                + (c[i, s] + u1) * tau[i, s, 2] / 2
            prog.AddConstraint(disp - dW[s, i] == 0)                 # (7.4.24-26)
            if math.isfinite(A[i]):                                   # (7.4.29-30)
                prog.AddLinearConstraint(c[i, s] - u0 - A[i] * tau[i, s, 0] <= 0)
                prog.AddLinearConstraint(u0 - c[i, s] - A[i] * tau[i, s, 0] <= 0)
                prog.AddLinearConstraint(u1 - c[i, s] - A[i] * tau[i, s, 2] <= 0)
                prog.AddLinearConstraint(c[i, s] - u1 - A[i] * tau[i, s, 2] <= 0)
            if math.isfinite(V[i]):                                   # (7.4.27-28)
                prog.AddBoundingBoxConstraint(-V[i], V[i], c[i, s])
    if u is not None:
        for i in range(3):
            if math.isfinite(V[i]):
                prog.AddBoundingBoxConstraint(-V[i], V[i], u[i])
    v2 = lim.v_max ** 2
    if circular == "cruise":
        for s in range(S):                                            # (7.4.27)
            prog.AddConstraint(c[0, s] ** 2 + c[1, s] ** 2 <= v2)
    elif circular == "bound":
        m = prog.NewContinuousVariables(2, S, "m")
        for s in range(S):
            for i in range(2):
                for e in (U(i, s), c[i, s], U(i, s + 1)):
                    if isinstance(e, float):
                        continue
                    prog.AddLinearConstraint(e - m[i, s] <= 0)
                    prog.AddLinearConstraint(-e - m[i, s] <= 0)
            prog.AddConstraint(m[0, s] ** 2 + m[1, s] ** 2 <= v2)
            prog.SetInitialGuess(m[:, s], np.full(2, lim.v_max / math.sqrt(2)) * 0.99)
    prog.SetInitialGuess(tau.reshape(-1), init.tau.reshape(-1))
    prog.SetInitialGuess(c.reshape(-1), init.cruise.reshape(-1))
    if u is not None:
        prog.SetInitialGuess(u.reshape(-1), np.zeros(3 * (S - 1)))
    if solver == "ipopt":
        s_obj = IpoptSolver()
    elif solver == "snopt":
        s_obj = SnoptSolver()
    else:
        raise ScenarioError(f"solver: must be 'ipopt' or 'snopt', got {solver!r}")
    from pydrake.solvers import SolverOptions
    options = SolverOptions()
    if solver == "snopt":
        options.SetOption(s_obj.id(), "Major feasibility tolerance", 1e-10)
        options.SetOption(s_obj.id(), "Major optimality tolerance", 1e-8)
    if solver == "ipopt":
        options.SetOption(s_obj.id(), "tol", 1e-10)
        options.SetOption(s_obj.id(), "constr_viol_tol", 1e-10)
        options.SetOption(s_obj.id(), "print_level", 0)
    result = s_obj.Solve(prog, None, options)
    if not result.is_success() and solver == "snopt":     # rare: retry from the same guess
        solver = "ipopt(after snopt failed)"
        s_obj, options = IpoptSolver(), SolverOptions()
        options.SetOption(s_obj.id(), "tol", 1e-10)
        options.SetOption(s_obj.id(), "constr_viol_tol", 1e-10)
        options.SetOption(s_obj.id(), "print_level", 0)
        result = s_obj.Solve(prog, None, options)
    if not result.is_success():
        raise ScenarioError(f"trapezoidal timing: {solver} failed ({result.get_solution_result()})")
    tau_v = np.maximum(result.GetSolution(tau.reshape(-1)).reshape(3, S, 3), 0.0)
    c_v = result.GetSolution(c.reshape(-1)).reshape(3, S)
    u_v = np.zeros((3, S + 1))
    if u is not None:
        u_v[:, 1:S] = result.GetSolution(u.reshape(-1)).reshape(3, S - 1)
    T = tau_v[0].sum(axis=1)
    return TrapezoidalTiming(T, tau_v, c_v, u_v, W, lim, solver)


@dataclass
class MinTimePlan:
    """Result of `solve_min_time`.

    Attributes
    ----------
    timing : TrapezoidalTiming (stage 1)
    trajectories : tuple of 3 PiecewisePolynomial (x, y, phi), stage 2
    solutions : list of PolynomialSolution or ConstrainedSolution, per output
    subsegment_durations : list of 3 (S, P) arrays, as used in stage 2 (P = 5
        for x and y solved jointly on their merged breaks)
    """

    timing: TrapezoidalTiming
    trajectories: Tuple
    solutions: List
    subsegment_durations: np.ndarray

    @property
    def durations(self) -> np.ndarray:
        return self.timing.durations

    @property
    def total_duration(self) -> float:
        return self.timing.total_duration


def _merged_breaks(tau_a, tau_b, T, threshold):
    """Subsegment durations (S, 5) of the union of two outputs' subsegment
    breaks per segment, dropping breaks closer than ``threshold`` to a kept
    break or to the segment ends."""
    S = len(T)
    out = np.zeros((S, 5))
    for s in range(S):
        cand = sorted(set(np.cumsum(tau_a[s])[:-1][tau_a[s][:-1] > 0])
                      | set(np.cumsum(tau_b[s])[:-1][tau_b[s][:-1] > 0]))
        kept, last = [], 0.0
        for b in cand:
            if b - last >= threshold and T[s] - b >= threshold:
                kept.append(b)
                last = b
        edges = np.concatenate([[0.0], kept, [T[s]]])
        out[s, :len(edges) - 1] = np.diff(edges)
    return out


def solve_min_time(waypoints, limits, circular: str | None = "bound", smooth: str = "closed_form",
                   sides: int | None = None, min_fraction: float = 0.15, solver: str = "snopt",
                   start_time: float = 0.0) -> MinTimePlan:
    """The thesis' two-stage scheme: trapezoidal minimum-time durations
    (7.4.22-30), then the full-degree optimally smooth polynomial on them.

    Parameters
    ----------
    waypoints : (n, 3) array of (x, y, phi); first and last at rest
    limits : TrapezoidalLimits or (v_max, a_max, dphi_max, ddphi_max)
    circular : see `trapezoidal_timing`
    smooth : {"closed_form", "recursive", "sos"}
        Stage 2 without velocity limits (the optimally smooth polynomial of
        Fig 7.14), or with the velocity limits enforced exactly (7.4.4-21):
        ``|dS_i/dt| <= v_i`` per output, or, with ``sides``, the circular
        limit for x and y.
    sides : int, optional
        With ``smooth`` "recursive" or "sos": solve x and y jointly on the
        union of their subsegment breaks, with ``dx^2 + dy^2 <= v_max^2``
        through the inscribed M-gon of this many sides (exact, conservative).
    min_fraction : float
        Subsegments shorter than this fraction of the output's longest
        subsegment are merged with their neighbours in stage 2.
    solver : NLP solver of stage 1
    start_time : float

    Returns
    -------
    MinTimePlan
    """
    from cmd_drake.planning.constrained import polygon_bounds
    if smooth not in ("closed_form", "recursive", "sos"):
        raise ScenarioError(f"smooth: must be 'closed_form', 'recursive' or 'sos', got {smooth!r}")
    if not (isinstance(min_fraction, (int, float)) and 0 <= min_fraction < 1):
        raise ScenarioError(f"min_fraction: must be in [0, 1), got {min_fraction!r}")
    if sides is not None and smooth == "closed_form":
        raise ScenarioError("sides: the circular limit needs smooth='recursive' or 'sos'")
    timing = trapezoidal_timing(waypoints, limits, circular, solver)
    W, T = timing.waypoints, timing.durations
    times = start_time + np.concatenate([[0.0], np.cumsum(T)])
    longest = timing.tau.reshape(3, -1).max(axis=1)[:, None, None]
    tau = np.where(timing.tau >= min_fraction * longest, timing.tau, 0.0)
    tau[..., 1] = np.where(tau.sum(axis=2) > 0, tau[..., 1], 1.0)   # all parts short: one piece
    tau *= (T / tau.sum(axis=2))[:, :, None]
    V = timing.limits.velocity()

    def vertices_of(cols):
        return ([Vertex.start_or_end(times[0], W[0, cols])]
                + [Vertex.waypoint(times[k], W[k, cols]) for k in range(1, len(W) - 1)]
                + [Vertex.start_or_end(times[-1], W[-1, cols])])

    def solve(prob):
        if smooth == "closed_form" or not prob.bounds:
            return prob.unconstrained()
        return prob.solve_recursive() if smooth == "recursive" else prob.solve_sos()

    trajs, sols, used = [], [], [tau[i] for i in range(3)]
    if sides is not None:
        thr = min_fraction * float(max(longest[0, 0, 0], longest[1, 0, 0]))
        merged = _merged_breaks(tau[0], tau[1], T, thr)
        prob = VelocityConstrainedProblem(
            vertices_of([0, 1]), polygon_bounds(2, timing.limits.v_max, sides), merged)
        sol = solve(prob)
        pp = sol.trajectory()
        trajs += [pp.Block(0, 0, 1, 1), pp.Block(1, 0, 1, 1)]
        sols += [sol, sol]
        used[0] = used[1] = merged
    for i in range(len(trajs), 3):
        bounds: List[LinearBound] = axis_bounds(1, [V[i]]) if math.isfinite(V[i]) else []
        sol = solve(VelocityConstrainedProblem(vertices_of([i]), bounds, tau[i]))
        sols.append(sol)
        trajs.append(sol.trajectory())
    return MinTimePlan(timing, tuple(trajs), sols, used)


def plan_min_time(waypoints, limits, **kwargs):
    """Two-stage minimum-time plan (7.4.22-30): one Drake `PiecewisePolynomial`
    per flat output (x, y, phi), see `solve_min_time`."""
    return solve_min_time(waypoints, limits, **kwargs).trajectories
