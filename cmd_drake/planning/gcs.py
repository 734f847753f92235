"""Obstacle-aware planning in (x, y, phi): GCS through convex regions, then flat outputs.

Stage 1 (`gcs_path`): Drake's `GcsTrajectoryOptimization` (Marcucci et al.)
over the collision-free regions (`cmd_drake.navigation.regions`): a
piecewise-linear path (Bezier order 1, one segment per visited region, so
every segment lies in its region and every junction in the intersection of
two) from the start pose to the goal pose, minimising time plus the path
length ``||diag(1, 1, w_phi) dq||`` (``w_phi`` m per rad: a turn of 1 rad
sweeps the footprint's corners about that far), under the velocity bounds
``|dx|, |dy| <= v_max``, ``|dphi| <= dphi_max`` (the flat model's limits).
GCS sees only the regions near a shortest chain of intersecting regions from
start to goal (`corridor_of_regions`: the chain and its neighbours), which
keeps the convex relaxation small on maps of many regions (regions in
(x, y, phi) overlap a lot: one hop of neighbours is already most of a map).

Stage 2 (`plan_through_regions`): the path's vertices become waypoints of the
optimally smooth flat outputs of thesis 7.3 (rest at start and goal, position
only in between: C^4 in x, y and phi, what the flat map 7.1 needs), timed by
the two-stage minimum-time scheme of 7.4.  Where that curve leaves the
regions between the vertices, the corridor plan replaces it: the smoothest
curve through the same vertices at the same times with every piece a Bezier
curve whose control points lie in the region of its GCS segment
(`cmd_drake.planning.corridor`), inside the regions by construction.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from cmd_drake.errors import ScenarioError

__all__ = ["GRAPHS", "GcsPath", "MERGE_TOLERANCE", "MIN_SEPARATION", "NoPathError", "check_separation",
           "corridor_of_regions", "gcs_path", "in_regions", "path_length", "plan_through_regions",
           "flat_samples", "region_graph", "segment_regions", "split_pieces"]

#: Path vertices closer than this in (x, y, phi) (m, m, rad: the Euclidean
#: norm of the difference) are one vertex.
MERGE_TOLERANCE = 1e-3
#: The least distance of the goal from the start in (x, y, phi) that leaves
#: something to plan (`check_separation`): twice `MERGE_TOLERANCE`, so that the
#: solver's rounding of the path's end cannot merge the goal into the start.
MIN_SEPARATION = 2 * MERGE_TOLERANCE


class NoPathError(ScenarioError):
    """No collision-free path between the start and the goal (one line)."""


def check_separation(start, goal, start_name: str = "start", goal_name: str = "goal") -> None:
    """A one-line `ScenarioError` naming ``goal_name`` unless the goal pose
    lies at least `MIN_SEPARATION` from the start pose in (x, y, phi)."""
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    d = float(np.linalg.norm(goal - start))
    if not d >= MIN_SEPARATION:
        raise ScenarioError(
            f"{goal_name}: ({', '.join(f'{v:g}' for v in goal)}) is {d:.3g} from {start_name} "
            f"in (x, y, phi): nothing to plan (a plan needs them at least {MIN_SEPARATION:g} "
            f"apart, m and rad)")


@dataclass
class GcsPath:
    """The GCS stage's result.

    Attributes
    ----------
    vertices : (n, 3) array
        The path's vertices (x, y, phi), start and goal included.
    durations : (n - 1,) array
        GCS's time in each segment (s).
    regions : list of int
        Index of the region of each segment.
    seconds : float
        CPU time of the solve (s).
    graph_regions : int
        How many regions the GCS graph had.
    cost, relaxed_cost : float
        The rounded path's cost and the convex relaxation's optimum (a lower
        bound on every path's cost); NaN when not computed.
    """

    vertices: np.ndarray
    durations: np.ndarray
    regions: list = field(default_factory=list)
    seconds: float = 0.0
    graph_regions: int = 0
    cost: float = math.nan
    relaxed_cost: float = math.nan

    @property
    def relaxation_gap(self) -> float:
        """``(cost - relaxed_cost) / relaxed_cost``: how far the rounded path
        may be from the best through these regions (0: optimal)."""
        if not (math.isfinite(self.cost) and math.isfinite(self.relaxed_cost)
                and self.relaxed_cost > 0):
            return math.nan
        return (self.cost - self.relaxed_cost) / self.relaxed_cost

    @property
    def length(self) -> float:
        """Length (m) of the path in (x, y)."""
        return float(np.sum(np.linalg.norm(np.diff(self.vertices[:, :2], axis=0), axis=1)))


def in_regions(regions, points, tol: float = 1e-7) -> np.ndarray:
    """Which rows of ``points`` (N, 3) lie in at least one of the HPolyhedra."""
    points = np.atleast_2d(points)
    hit = np.zeros(len(points), dtype=bool)
    for r in regions:
        hit |= np.all(points @ r.A().T <= r.b() + tol, axis=1)
    return hit


def _check_pose(name, q, regions):
    q = np.asarray(q, dtype=float)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        raise ScenarioError(f"{name}: must be x, y, phi (3 finite numbers), got {q.tolist()}")
    if not in_regions(regions, q[None])[0]:
        raise NoPathError(f"{name}: ({q[0]:g}, {q[1]:g}, {q[2]:g}) is not in the free space "
                          f"(in collision or outside the map)")
    return q


def region_graph(regions) -> list:
    """Directed edges ``(i, j)`` between every two intersecting regions."""
    n = len(regions)
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            if regions[i].IntersectsWith(regions[j]):
                out += [(i, j), (j, i)]
    return out


def corridor_of_regions(regions, start, goal, w_phi: float = 0.2, hops: int = 0,
                        edges=None, centres=None):
    """The regions GCS needs: a shortest chain of intersecting regions from a
    region of ``start`` to one of ``goal`` (Dijkstra between Chebyshev centres,
    yaw weighted by ``w_phi``) and every region within ``hops`` of it.
    ``edges`` (`region_graph`) and ``centres`` (the regions' Chebyshev
    centres), when given, are those of ``regions``, computed once by the
    caller (a planner replanning on the same regions).

    Returns
    -------
    (keep, edges)
        Indices of the kept regions (empty: no chain) and the edges among them
        (indices into ``keep``).
    """
    import heapq
    n = len(regions)
    W = np.array([1.0, 1.0, w_phi])
    if centres is None:
        centres = [np.asarray(r.ChebyshevCenter()) for r in regions]
    if edges is None:
        edges = region_graph(regions)
    adj = {i: [] for i in range(n)}
    for i, j in edges:
        adj[i].append(j)
    sources = np.flatnonzero([in_regions([r], start[None])[0] for r in regions])
    targets = set(np.flatnonzero([in_regions([r], goal[None])[0] for r in regions]).tolist())
    dist = {int(i): float(np.linalg.norm(W * (centres[i] - start))) for i in sources}
    prev = {}
    heap = [(d, i) for i, d in dist.items()]
    heapq.heapify(heap)
    end = None
    while heap:
        d, i = heapq.heappop(heap)
        if d > dist.get(i, math.inf):
            continue
        if i in targets:
            end = i
            break
        for j in adj[i]:
            nd = d + float(np.linalg.norm(W * (centres[j] - centres[i])))
            if nd < dist.get(j, math.inf):
                dist[j], prev[j] = nd, i
                heapq.heappush(heap, (nd, j))
    if end is None:
        return [], []
    chain = [end]
    while chain[-1] in prev:
        chain.append(prev[chain[-1]])
    keep = set(chain)
    for _ in range(hops):
        keep |= {j for i in list(keep) for j in adj[i]}
    keep = sorted(keep)
    index = {k: m for m, k in enumerate(keep)}
    return keep, [(index[i], index[j]) for i, j in edges if i in index and j in index]


#: The region graphs `gcs_path` can solve on.
GRAPHS = ("corridor", "all")


def gcs_path(regions, start, goal, v_max: float = 0.5, dphi_max: float = 1.5,
             w_phi: float = 0.2, time_weight: float = 1.0, graph: str = "corridor",
             relaxation_gap: bool = True, edges=None, centres=None) -> GcsPath:
    """A shortest collision-free polyline through the regions by GCS.

    Parameters
    ----------
    regions : list of HPolyhedron in (x, y, phi)
    start, goal : (3,) poses
        Each must lie in a region.
    v_max, dphi_max : float
        Velocity bounds (m/s, rad/s).
    w_phi : float
        Weight (m/rad) of the yaw in the path length.
    time_weight : float
        Weight of the total time.
    graph : {"corridor", "all"}
        The regions GCS sees: ``corridor`` the shortest chain of intersecting
        regions and its neighbours (`corridor_of_regions`), ``all`` every
        region (the whole graph; convex relaxation and rounding over it).
    relaxation_gap : bool
        Also solve the convex relaxation alone, for `GcsPath.relaxation_gap`.
    edges, centres : optional
        The regions' `region_graph` and Chebyshev centres, computed once by a
        caller that plans on the same regions again (`corridor_of_regions`).

    Raises
    ------
    NoPathError
        Start or goal outside the regions, or no path in the graph.
    """
    from pydrake.geometry.optimization import GraphOfConvexSetsOptions, Point
    from pydrake.planning import GcsTrajectoryOptimization
    if not regions:
        raise NoPathError("no free-space regions: the map leaves no room for the robot")
    start = _check_pose("start", start, regions)
    goal = _check_pose("goal", goal, regions)
    check_separation(start, goal)
    if graph not in GRAPHS:
        raise ScenarioError(f"graph: must be one of {', '.join(GRAPHS)}, got {graph!r}")
    t0 = time.process_time()
    all_edges = edges
    keep, edges = corridor_of_regions(regions, start, goal, w_phi, edges=all_edges,
                                      centres=centres)
    if keep and graph == "all":
        keep = list(range(len(regions)))
        edges = region_graph(regions) if all_edges is None else list(all_edges)
    if not keep:
        raise NoPathError(f"no collision-free path from ({start[0]:g}, {start[1]:g}, "
                          f"{start[2]:g}) to ({goal[0]:g}, {goal[1]:g}, {goal[2]:g}): the "
                          f"free-space regions around them are not connected")
    regions = [regions[k] for k in keep]
    gcs = GcsTrajectoryOptimization(3)
    main = gcs.AddRegions(regions, edges, order=1, h_min=1e-3, h_max=60.0, name="free")
    src = gcs.AddRegions([Point(start)], order=0, name="start")
    dst = gcs.AddRegions([Point(goal)], order=0, name="goal")
    gcs.AddEdges(src, main)
    gcs.AddEdges(main, dst)
    gcs.AddTimeCost(time_weight)
    gcs.AddPathLengthCost(np.diag([1.0, 1.0, w_phi]))
    main.AddVelocityBounds(-np.array([v_max, v_max, dphi_max]),
                           np.array([v_max, v_max, dphi_max]))
    options = GraphOfConvexSetsOptions()
    options.convex_relaxation = True
    options.max_rounded_paths = 10
    options.preprocessing = True
    traj, result = gcs.SolvePath(src, dst, options)
    relaxed = math.nan
    if relaxation_gap and result.is_success():
        options.max_rounded_paths = 0
        _, relaxation = gcs.SolvePath(src, dst, options)
        if relaxation.is_success():
            relaxed = float(relaxation.get_optimal_cost())
    seconds = time.process_time() - t0
    if not result.is_success():
        raise NoPathError(f"no collision-free path from ({start[0]:g}, {start[1]:g}, "
                          f"{start[2]:g}) to ({goal[0]:g}, {goal[1]:g}, {goal[2]:g}) through "
                          f"the {len(regions)} free-space regions")
    verts, durs = [start], []
    for i in range(traj.get_number_of_segments()):
        seg = traj.segment(i)
        cps = np.asarray(seg.control_points()) if hasattr(seg, "control_points") else None
        end = np.asarray(seg.value(seg.end_time())).reshape(-1) if cps is None \
            else cps[:, -1]
        d = seg.end_time() - seg.start_time()
        if d <= 1e-9 or np.linalg.norm(end - verts[-1]) < MERGE_TOLERANCE:   # passed in no time
            continue
        verts.append(end)
        durs.append(d)
    if np.linalg.norm(verts[-1] - goal) > 1e-9:   # the goal itself (it may have been merged)
        verts[-1] = goal
    V = np.array(verts)
    owners = [int(np.argmax(in_regions([r], 0.5 * (V[k] + V[k + 1])[None])[0]
                            for r in regions)) for k in range(len(V) - 1)]
    return GcsPath(V, np.array(durs), owners, seconds, graph_regions=len(regions),
                   cost=float(result.get_optimal_cost()), relaxed_cost=relaxed)


def segment_regions(regions, vertices, tol: float = 1e-6) -> list:
    """For each segment of the polyline ``vertices`` (n, 3), the index of a
    region of ``regions`` that holds both its ends (the one with the most
    slack at the segment's midpoint).  A GCS path of order 1 has one: each
    segment is in the region it was planned in.

    Raises
    ------
    NoPathError
        A segment no region holds whole."""
    V = np.asarray(vertices, dtype=float)
    owners = []
    for k in range(len(V) - 1):
        best, slack = None, -np.inf
        for i, r in enumerate(regions):
            A, b = np.asarray(r.A()), np.asarray(r.b())
            if np.all(A @ V[k] <= b + tol) and np.all(A @ V[k + 1] <= b + tol):
                s = float(np.min(b - A @ (0.5 * (V[k] + V[k + 1]))))
                if s > slack:
                    best, slack = i, s
        if best is None:
            raise NoPathError(f"the path's segment {k} from ({V[k][0]:.3f}, {V[k][1]:.3f}, "
                              f"{V[k][2]:.3f}) to ({V[k + 1][0]:.3f}, {V[k + 1][1]:.3f}, "
                              f"{V[k + 1][2]:.3f}) lies in no single free-space region")
        owners.append(best)
    return owners


#: The shortest piece of the corridor plan (s): shorter segments of the
#: minimum-time timing are slowed to it.
MIN_PIECE_S = 0.1
#: Pieces of the corridor plan are at most this many times longer than the shortest.
PIECE_RATIO = 2.0
#: At most this many pieces (longer ones then, where the plan is long).
MAX_PIECES = 240
def split_pieces(durations, min_piece: float = MIN_PIECE_S, ratio: float = PIECE_RATIO,
                 max_pieces: int = MAX_PIECES):
    """The corridor plan's pieces for segments of ``durations``: each segment
    (at least ``min_piece`` long) cut into equal pieces at most ``ratio`` times
    the shortest segment, so that the pieces' durations, and with them the
    weights ``T^-7`` of the snap cost and ``T^-m`` of the continuity rows, stay
    within a small range (the quadratic program is then well conditioned).
    Returns ``(segment of each piece, the pieces' durations)``."""
    T = np.maximum(np.asarray(durations, dtype=float), min_piece)
    longest = max(ratio * float(T.min()), float(T.sum()) / max_pieces)
    counts = np.maximum(np.ceil(T / longest - 1e-9).astype(int), 1)
    pieces = np.repeat(np.arange(len(T)), counts)
    return [int(k) for k in pieces], np.repeat(T / counts, counts)


def plan_through_regions(regions, path: GcsPath, limits=(0.5, 0.5, 1.5, 1.5),
                         check_rate_hz: float = 100.0, corridor_accel=None):
    """Flat outputs (7.3, minimum-time timing 7.4) through the GCS path, inside the regions.

    First the thesis' plan: the optimally smooth flat outputs through the
    path's vertices (rest at start and goal, position only in between),
    timed by the two-stage minimum-time scheme (`plan_waypoints` with
    ``timing: min_time``), taken when every sample of it at
    ``check_rate_hz`` lies in a region.  Otherwise the corridor plan, inside
    the regions by construction: the smoothest (minimum snap) piecewise
    Bezier curve through the same vertices at the same times whose piece
    ``k`` has every control point in the region of the path's segment ``k``
    (`cmd_drake.planning.corridor`; long segments cut into several pieces in
    their region, `split_pieces`).

    Parameters
    ----------
    regions : list of HPolyhedron
    path : GcsPath
    limits : (v_max, a_max, dphi_max, ddphi_max)
        Of the minimum-time timing (7.4.22-30).
    check_rate_hz : float
        Rate at which the thesis' plan is checked against the regions.
    corridor_accel : (3,) array, optional
        Bounds on the corridor plan's acceleration in x, y and phi (its
        ``accel_max``); None: unbounded.

    Returns
    -------
    (S, info)
        As `cmd_drake.planning.trajectory.plan_waypoints` gives them, with
        ``method`` ("min_time" or "corridor"), ``vertices`` and
        ``outside_fraction`` (of the thesis plan's samples outside every
        region; 0 when it was taken); for the corridor plan also
        ``segment_regions`` (the region of each path segment),
        ``piece_segments`` (the segment of each piece) and ``control_points``.

    Raises
    ------
    NoPathError
        For the corridor plan: a segment of the path lies in no single
        region, or the corridor program has no solution.
    """
    from cmd_drake.planning.corridor import corridor_flat_outputs
    from cmd_drake.planning.trajectory import Waypoint, plan_waypoints
    V = np.array(path.vertices, dtype=float)
    wps = [Waypoint(float(k), *map(float, q), at_rest=k in (0, len(V) - 1))
           for k, q in enumerate(V)]
    S, info = plan_waypoints(wps, 4, timing="min_time", limits=tuple(limits))
    ts, Q = flat_samples(S, check_rate_hz)
    outside = float(np.mean(~in_regions(regions, Q)))
    info.update(vertices=V, outside_fraction=outside)
    if outside == 0.0:
        info.update(method="min_time")
        return S, info
    owners = segment_regions(regions, V)   # only the corridor plan needs them
    pieces, T = split_pieces(np.asarray(info["durations"], dtype=float))
    through = {j: V[pieces[j] + 1] for j in range(len(pieces) - 1)
               if pieces[j + 1] != pieces[j]}
    try:
        S, cinfo = corridor_flat_outputs([regions[owners[k]] for k in pieces], V[0], V[-1], T,
                                         start_time=float(ts[0]), through=through,
                                         accel_max=corridor_accel)
    except ScenarioError as e:
        raise NoPathError(str(e)) from None
    info.update(method="corridor", durations=T, cost=cinfo["cost"], segment_regions=owners,
                piece_segments=pieces, control_points=cinfo["control_points"])
    return S, info


def flat_samples(S, rate_hz: float):
    """``(ts, Q)``: the flat outputs ``S`` (a 3-row `PiecewisePolynomial` or a
    tuple of three 1-row ones) sampled at ``rate_hz`` over the time they share,
    ``Q`` (N, 3) the poses (x, y, phi)."""
    parts = list(S) if isinstance(S, (list, tuple)) else [S]
    t0 = max(p.start_time() for p in parts)
    t1 = min(p.end_time() for p in parts)
    ts = np.linspace(t0, t1, max(int((t1 - t0) * rate_hz), 2))
    if len(parts) == 1:
        return ts, np.asarray(parts[0].vector_values(ts)).T
    return ts, np.column_stack([np.asarray(p.vector_values(ts)).reshape(-1) for p in parts])


def path_length(S, rate_hz: float = 200.0) -> float:
    """Length (m) of the flat outputs' (x, y) curve."""
    _, Q = flat_samples(S, rate_hz)
    return float(np.sum(np.linalg.norm(np.diff(Q[:, :2], axis=0), axis=1)))

