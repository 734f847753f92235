"""A peer planner: OMPL's sampling-based planners in SE(2) with the planner's own footprint checker.

`ompl_plan` plans from a start pose to a goal pose on an `OccupancyMap` with
one of OMPL's geometric planners (`PLANNERS`: RRT-Connect, BIT*, RRT*) in the
state space SE(2) (x, y in the map's rectangle, phi in [-pi, pi)), seeded
(``ompl.util.RNG.setSeed``) so that a plan reproduces on one machine:

* a state is valid when the footprint (`cmd_drake.navigation.regions.make_checker`:
  Drake's `SceneGraphCollisionChecker` on the model file's footprint box,
  margin and lean included) at (x, y, phi) is collision-free among the map's
  boxes, the collision question `cmd_drake.navigation.oracle.check_path` and
  the region growth ask;
* a motion is valid when every pose along it, sampled as `check_path` samples
  a segment (``step`` m and ``dphi`` rad apart, the end included), is valid;
  SE(2) interpolates the heading the short way round, and the returned
  vertices' headings are unwrapped the same way, so that ``check_path`` on
  them replays exactly the motions the planner checked.

The solution is shortcut by OMPL's `PathSimplifier` within what is left of the
time budget.  `smooth_through` turns a peer's vertices into the project's flat
outputs (thesis 7.3, minimum-time timing 7.4, as the GCS path's vertices are
turned, `cmd_drake.planning.gcs.plan_through_regions`), inserting a segment's
midpoint wherever the smooth curve's footprint collides, and `path_clearance`
measures the true footprint's distance to the obstacles along a path.
Pure: OMPL, numpy and Drake's collision checker; no Simulator.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ScenarioError

__all__ = ["PLANNERS", "FootprintValidity", "PeerPlan", "ompl_plan", "path_clearance",
           "smooth_through"]

#: The OMPL planners `ompl_plan` offers, by name: ``rrtconnect`` (bidirectional
#: RRT, returns its first solution), ``bitstar`` (Batch Informed Trees,
#: asymptotically optimal, uses the whole budget), ``rrtstar``.
PLANNERS = ("rrtconnect", "bitstar", "rrtstar")


@dataclass
class PeerPlan:
    """The result of `ompl_plan`.

    Attributes
    ----------
    planner : str
        One of `PLANNERS`.
    solved : bool
        An exact solution was found (an approximate one is not a plan).
    status : str
        OMPL's status (e.g. ``"Exact solution"``, ``"Timeout"``).
    vertices : (k, 3) array or None
        The path's poses (x, y, phi), start and goal included, phi unwrapped
        (consecutive headings differ by at most pi).
    seconds : float
        Wall time of the solve and the shortcutting (s).
    cpu_seconds : float
        CPU time of the same (s).
    length : float
        Length (m) of the path in (x, y) (nan without a plan).
    state_checks : int
        Footprint collision queries made (states and motion samples).
    """

    planner: str
    solved: bool
    status: str
    vertices: np.ndarray | None
    seconds: float
    cpu_seconds: float
    length: float
    state_checks: int


class FootprintValidity:
    """Collision queries of the footprint at (x, y, phi) on one map.

    Parameters
    ----------
    omap : OccupancyMap
    params : CmdParameters, optional
        The robot (default: the prototype).
    margin, lean_max : float
        The footprint's growth (`cmd_drake.model_file.footprint_box`).
    step, dphi : float
        Spacing (m, rad) of the poses checked along a motion (`check_path`'s).
    checker : SceneGraphCollisionChecker, optional
        Reused instead of building `make_checker`'s.
    """

    def __init__(self, omap, params=None, margin: float = 0.01, lean_max: float = 0.03,
                 step: float = 0.005, dphi: float = 0.01, checker=None):
        from cmd_drake.navigation.regions import RegionSettings, make_checker
        from cmd_drake.params import CmdParameters
        for name, v in (("step", step), ("dphi", dphi)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ScenarioError(f"{name}: must be a positive number, got {v!r}")
        params = params if params is not None else CmdParameters.prototype()
        self.omap, self.step, self.dphi = omap, float(step), float(dphi)
        self.checker = checker if checker is not None else make_checker(
            omap, params, RegionSettings(margin=margin, lean_max=lean_max))
        self.checks = 0

    def inside(self, q) -> bool:
        """Whether (x, y) lies in the map's rectangle."""
        x0, y0, x1, y1 = self.omap.bounds
        return x0 <= q[0] <= x1 and y0 <= q[1] <= y1

    def state_free(self, q) -> bool:
        """Whether the footprint at ``q`` = (x, y, phi) is collision-free (and in the map)."""
        if not self.inside(q):
            return False
        self.checks += 1
        phi = math.remainder(float(q[2]), 2 * math.pi)
        return bool(self.checker.CheckConfigCollisionFree(np.array([q[0], q[1], phi])))

    def motion_free(self, a, b) -> bool:
        """Whether every pose on the straight segment from ``a`` to ``b`` (phi
        as given, not wrapped) is free, sampled as `check_path` samples it
        (``a`` itself excluded: it is the end of the motion before).  The
        samples are checked coarse to fine, the end first, so that a blocked
        motion costs a few queries."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        k = max(1, int(math.ceil(max(math.hypot(*(b[:2] - a[:2])) / self.step,
                                     abs(b[2] - a[2]) / self.dphi))))
        Q = a + np.linspace(0.0, 1.0, k + 1)[1:, None] * (b - a)
        x0, y0, x1, y1 = self.omap.bounds
        if not (np.all((Q[:, 0] >= x0) & (Q[:, 0] <= x1) & (Q[:, 1] >= y0) & (Q[:, 1] <= y1))):
            return False
        Q[:, 2] = np.remainder(Q[:, 2] + math.pi, 2 * math.pi) - math.pi
        Q = Q[_spread_order(len(Q))]
        done = 0
        for size in (4, 16, 64):   # coarse to fine: a blocked motion is found early
            if done >= len(Q):
                break
            chunk = Q[done:done + size] if size < 64 else Q[done:]
            done += len(chunk)
            self.checks += len(chunk)
            if not np.all(self.checker.CheckConfigsCollisionFree(chunk)):
                return False
        return True

    def poses_free(self, Q) -> np.ndarray:
        """Which rows (x, y, phi) of ``Q`` are collision-free (one batch)."""
        Q = np.array(Q, dtype=float, ndmin=2)
        Q[:, 2] = np.remainder(Q[:, 2] + math.pi, 2 * math.pi) - math.pi
        self.checks += len(Q)
        return np.asarray(self.checker.CheckConfigsCollisionFree(Q), bool)


def _spread_order(n):
    """A permutation of ``range(n)`` that visits the samples of a segment
    coarse to fine (bit-reversed order: every prefix is spread along it)."""
    if n <= 2:
        return np.arange(n)[::-1]
    bits = int(math.ceil(math.log2(n)))
    k = np.arange(1 << bits)
    r = np.zeros_like(k)
    for b in range(bits):
        r |= ((k >> b) & 1) << (bits - 1 - b)
    return np.r_[n - 1, r[(r < n - 1)]]


def _planner(name, si):
    from ompl import geometric as og
    make = {"rrtconnect": og.RRTConnect, "bitstar": og.BITstar, "rrtstar": og.RRTstar}
    if name not in make:
        raise ScenarioError(f"planner: must be one of {', '.join(PLANNERS)}, got {name!r}")
    return make[name](si)


def ompl_plan(omap, start, goal, planner: str = "rrtconnect", time_limit: float = 5.0,
              seed: int = 0, *, params=None, margin: float = 0.01, lean_max: float = 0.03,
              step: float = 0.005, dphi: float = 0.01, simplify: bool = True,
              validity: FootprintValidity | None = None) -> PeerPlan:
    """Plan from ``start`` to ``goal`` with an OMPL planner in SE(2).

    Parameters
    ----------
    omap : OccupancyMap
    start, goal : (x, y, phi)
    planner : str
        One of `PLANNERS`.
    time_limit : float
        The budget (s of this process's CPU time, so that other work on the
        machine does not shorten it) of the solve and the shortcutting.
    seed : int
        OMPL's random seed, set before the planner is made (OMPL takes 0 as
        1).  OMPL seeds once per process: the plan reproduces when it is the
        process's first OMPL plan (the benchmark plans each in a child).
    params, margin, lean_max, step, dphi
        The footprint and the motion checks (`FootprintValidity`).
    simplify : bool
        Shortcut the solution (`PathSimplifier.simplify`) within the budget left.
    validity : FootprintValidity, optional
        Reused instead of a new one (its checker is the costly part).

    Returns
    -------
    PeerPlan

    Raises
    ------
    ScenarioError
        A bad planner name, time limit or pose (outside the map, not 3 finite numbers).
    """
    from ompl import base as ob, geometric as og, util as ou
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit)
            and time_limit > 0):
        raise ScenarioError(f"time_limit: must be a positive number of seconds, got "
                            f"{time_limit!r}")
    if planner not in PLANNERS:
        raise ScenarioError(f"planner: must be one of {', '.join(PLANNERS)}, got {planner!r}")
    poses = []
    for name, pose in (("start", start), ("goal", goal)):
        q = np.asarray(pose, dtype=float).reshape(-1)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ScenarioError(f"{name}: must be 3 finite numbers (x, y, phi), got {pose!r}")
        if not omap.contains(float(q[0]), float(q[1])):
            raise ScenarioError(f"{name}: ({q[0]:g}, {q[1]:g}) is outside the map {omap.bounds}")
        poses.append(q)
    v = validity if validity is not None else FootprintValidity(
        omap, params, margin, lean_max, step, dphi)
    checks0 = v.checks
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(int(seed))
    space = ob.SE2StateSpace()
    bounds = ob.RealVectorBounds(2)
    x0, y0, x1, y1 = omap.bounds
    bounds.setLow(0, x0)
    bounds.setLow(1, y0)
    bounds.setHigh(0, x1)
    bounds.setHigh(1, y1)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()

    def as_q(s):
        return (s.getX(), s.getY(), s.getYaw())

    ss.setStateValidityChecker(lambda s: v.state_free(as_q(s)))

    class Motion(ob.MotionValidator):
        def checkMotion(self, s1, s2, *rest):
            a, b = as_q(s1), as_q(s2)
            dyaw = math.remainder(b[2] - a[2], 2 * math.pi)   # SE(2): the short way
            return v.motion_free(a, (b[0], b[1], a[2] + dyaw))

    motion = Motion(si)
    si.setMotionValidator(motion)
    ends = []
    for q in poses:
        s = space.allocState()
        s.setX(float(q[0]))
        s.setY(float(q[1]))
        s.setYaw(math.remainder(float(q[2]), 2 * math.pi))
        ends.append(s)
    ss.setStartAndGoalStates(ends[0], ends[1])
    ss.setPlanner(_planner(planner, si))
    ss.setup()
    w0, c0 = time.perf_counter(), time.process_time()
    budget = float(time_limit)
    # evaluated by the planner's own thread, which holds the GIL (a PTC with a period runs
    # in a thread of its own, which waits for the GIL while the solve joins it: a deadlock)
    spent = ob.PlannerTerminationCondition(lambda: time.process_time() - c0 >= budget)
    status = ss.solve(spent)
    solved = bool(ss.haveExactSolutionPath())
    vertices, length = None, math.nan
    if solved:
        path = ss.getSolutionPath()
        if simplify and time.process_time() - c0 < budget - 0.01:
            og.PathSimplifier(si).simplify(path, spent)
        V = np.array([as_q(path.getState(i)) for i in range(path.getStateCount())])
        V[0], V[-1, :2] = poses[0], poses[1][:2]   # the poses as given, the goal's phi below
        V[:, 2] = np.unwrap(np.r_[poses[0][2], V[1:, 2]])
        V[-1, 2] = V[-2, 2] + math.remainder(poses[1][2] - V[-2, 2], 2 * math.pi)
        vertices = V
        length = float(np.sum(np.linalg.norm(np.diff(V[:, :2], axis=0), axis=1)))
    seconds, cpu = time.perf_counter() - w0, time.process_time() - c0
    return PeerPlan(planner, solved, str(status), vertices, seconds, cpu, length,
                    v.checks - checks0)


def path_clearance(omap, path, params=None, step: float = 0.005, dphi: float = 0.01) -> float:
    """Least distance (m) of the true footprint (`footprint_size`, no margin,
    upright) to the map's boxes along the polyline ``path`` (x, y, phi rows),
    sampled every ``step`` m and ``dphi`` rad; negative: overlap."""
    from cmd_drake.model.geometry import footprint_size
    from cmd_drake.planning.trajectory import clearance
    P = np.asarray(path, float)
    samples = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        k = max(1, int(math.ceil(max(math.hypot(*(b[:2] - a[:2])) / step,
                                     abs(b[2] - a[2]) / dphi))))
        samples.append(a + np.linspace(0.0, 1.0, k + 1)[1:, None] * (b - a))
    Q = np.vstack(samples)
    states = np.column_stack([Q, np.zeros(len(Q))])
    return float(np.min(clearance(states, omap.boxes, footprint_size(params), lean=False)))


def smooth_through(vertices, validity: FootprintValidity, limits=(0.5, 0.5, 1.5, 1.5),
                   max_refinements: int = 8, check_rate_hz: float = 100.0):
    """Flat outputs (7.3, min-time timing 7.4) through a path's vertices, kept collision-free.

    The vertices (at rest at the first and the last) become waypoints of
    `cmd_drake.planning.trajectory.plan_waypoints` (``timing: min_time``);
    the curve is sampled at ``check_rate_hz`` and, wherever the footprint of
    a sample collides (``validity``), the midpoint of that segment of the
    path is inserted as another waypoint and the flat outputs are planned
    again, so the curve is pulled onto the polyline.

    Returns
    -------
    (S, info)
        As `plan_waypoints`; ``info`` also has ``vertices`` (the waypoints
        used) and ``refinements``.

    Raises
    ------
    ScenarioError
        The curve still collides after ``max_refinements`` rounds (one line,
        with the fraction of samples in collision).
    """
    from cmd_drake.planning.gcs import flat_samples
    from cmd_drake.planning.trajectory import Waypoint, plan_waypoints
    V = np.array(vertices, dtype=float)
    for rounds in range(max_refinements + 1):
        wps = [Waypoint(float(k), *map(float, q), at_rest=k in (0, len(V) - 1))
               for k, q in enumerate(V)]
        S, info = plan_waypoints(wps, 4, timing="min_time", limits=tuple(limits))
        ts, Q = flat_samples(S, check_rate_hz)
        hit = ~validity.poses_free(Q)
        if not hit.any():
            info.update(vertices=V, refinements=rounds)
            return S, info
        times = np.array([w.t for w in info["waypoints"]])
        bad = np.unique(np.clip(np.searchsorted(times, ts[hit]) - 1, 0, len(V) - 2))
        for k in bad[::-1]:
            V = np.insert(V, k + 1, 0.5 * (V[k] + V[k + 1]), axis=0)
    raise ScenarioError(f"the smooth plan through the peer's path collides on {hit.mean():.1%} "
                        f"of its samples after {max_refinements} refinements")
