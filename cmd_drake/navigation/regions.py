"""Collision-free convex regions in (x, y, phi) by Drake's IRIS-ZO, cached per map.

The robot is the 3-dof model of `cmd_drake.model_file.cmd_sdf` (``joints:
fixed``): its ``footprint`` collision box (the bounding cuboid grown by a
``margin`` and by the lean's ground projection, `footprint_box`) moves on the
planar joint; the map's boxes (`OccupancyMap.boxes`, border walls included)
are welded to the world (`obstacles_sdf`).  A `SceneGraphCollisionChecker`
on that model answers collision queries, and `IrisZo` (Werner et al. 2024)
grows probabilistically collision-free polytopes in configuration space.

Seeding (automatic, `compute_regions`): candidate configurations are the
cells of the free space's ridge (where the distance to the nearest obstacle,
`scipy.ndimage.distance_transform_edt` of the rasterised map, is locally
maximal along a row or a column: the middle of corridors and doors) and a
coarse grid of free cells, each at the headings of `SEED_HEADINGS`.
Collision-free candidates that no region contains yet seed new regions
(first the widest-clearance ridge cell, then always the uncovered candidate
nearest to the regions so far, so that the regions grow outward from one
another and overlap, which GCS needs), until every ridge candidate and the
``coverage`` fraction of the grid candidates is covered, or ``max_regions``
is reached.  A door narrower than the robot is a
ridge cell where only the headings that turn the wheel axis into the door
are collision-free: its region is found by this rule, nobody places it.

Seeding for a query (`grow_for_query`, what ``cmd-drake navigate`` uses):
regions at the start and the goal, then along the passability oracle's
lattice path (`cmd_drake.navigation.oracle`), each required to overlap the
start's regions and to reach ahead along the path, until start and goal are
connected; the rest of the map gets no regions.

The regions are saved with `SaveIrisRegionsYamlFile` in
``MAP_DIR/cache/<map stem>.<key>.regions.yaml``; ``key`` hashes the map's
content, the footprint box and the settings, so a changed map or robot never
reads stale regions.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.params import CmdParameters

__all__ = [
    "SEED_HEADINGS",
    "FreeSpace",
    "RegionSettings",
    "cache_path",
    "collision_model",
    "components",
    "compute_regions",
    "goal_equivalent",
    "grow_for_query",
    "load_or_compute_regions",
    "outside_message",
    "query_component",
    "where_regions_stop",
]

#: Headings (rad) tried at each candidate seed position.
SEED_HEADINGS = (0.0, math.pi / 2, -math.pi / 2)

#: How far ahead (poses of 2 cm along the oracle's path) a region grown for a
#: query is asked to reach past the last pose the start's regions cover,
#: farthest first.
LOOKAHEAD = (48, 24, 12, 6, 0)

#: How far (rad) the regions of a query whose path turns through +-pi may
#: reach past the path's headings (`grow_for_query`).
PHI_PAD = 0.5

#: Raster cells a query's seed climbs up the clearance (toward the middle of
#: the free space around the oracle's path).
CLIMB_STEPS = 15


@dataclass
class RegionSettings:
    """Settings of the free-space decomposition (all enter the cache key).

    Attributes
    ----------
    margin : float
        Clearance (m) added around the footprint on every side.
    lean_max : float
        Largest lean (rad) whose footprint growth is kept clear.
    raster : float
        Cell size (m) of the distance transform used for seeding.
    grid_spacing : float
        Spacing (m) of the coarse grid of candidate seeds.
    ridge_spacing : float
        Least spacing (m) of the ridge's candidate seeds.
    coverage : float
        Fraction of the grid's candidates that must be covered (every ridge
        candidate must be).
    max_regions : int
        Upper bound on the number of regions.
    num_particles : int
        IRIS-ZO's samples per iteration.
    epsilon, delta : float
        IRIS-ZO's admissible fraction in collision and its confidence.
    max_iterations : int
        IRIS-ZO's iteration cap (it stops earlier once its test of
        ``epsilon`` at confidence ``1 - delta`` passes).
    certify_samples : int
        After IRIS-ZO, each region is sampled uniformly this many times
        (hit-and-run, seeded) and shrunk about its seed by ``shrink`` until
        every sample is collision-free (`certify`).
    shrink : float
        Scale factor of one shrinking step.
    seed : int
        IRIS-ZO's random seed (and, plus the region's index, the seed of its
        certification samples).
    """

    margin: float = 0.01
    lean_max: float = 0.03
    raster: float = 0.02
    grid_spacing: float = 1.0
    ridge_spacing: float = 0.3
    coverage: float = 0.9
    max_regions: int = 60
    num_particles: int = 250
    epsilon: float = 0.01
    delta: float = 0.05
    max_iterations: int = 4
    certify_samples: int = 200
    shrink: float = 0.9
    seed: int = 0

    def key(self, digest: str, box) -> str:
        """Cache key of these settings for a map ``digest`` and footprint ``box``."""
        text = json.dumps({"map": digest, "box": [round(b, 9) for b in box],
                           "settings": asdict(self), "version": 2}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class FreeSpace:
    """Regions of a map and how they were obtained.

    Attributes
    ----------
    regions : list of pydrake.geometry.optimization.HPolyhedron
        Convex collision-free sets in (x, y, phi).
    domain : HPolyhedron
        The box of the map's rectangle times ``[-pi, pi]``.
    footprint : (w, d, h)
        The collision box (m).
    seconds : float
        CPU time (s) to compute them, or to read them from the cache.
    cached : bool
        Read from the cache.
    path : Path or None
        The cache file.
    query : dict or None
        What `grow_for_query` reported when the regions were grown for a
        start and goal (None: no growth was needed, or none was asked).
    """

    regions: list
    domain: object
    footprint: tuple
    seconds: float = 0.0
    cached: bool = False
    path: Path | None = None
    query: dict | None = None


def collision_model(omap, params: CmdParameters, settings: RegionSettings):
    """``(diagram, plant, robot_instance)``: the 3-dof robot among the map's boxes.

    The robot's collision shape is its ``footprint`` box alone (with
    `cmd_drake.model_file.cmd_sdf`'s ``footprint_only``: the body and wheels
    inside it are left out; the checks answer the same in about half the
    time, so the regions are the same as with the full model)."""
    from pydrake.planning import RobotDiagramBuilder

    from cmd_drake.model_file import cmd_sdf, obstacles_sdf
    rdb = RobotDiagramBuilder(time_step=0.0)
    parser = rdb.parser()
    (robot,) = parser.AddModelsFromString(cmd_sdf(params, joints="fixed", margin=settings.margin,
                                                  lean_max=settings.lean_max,
                                                  footprint_only=True), "sdf")
    parser.AddModelsFromString(obstacles_sdf(omap.boxes), "sdf")
    rdb.plant().Finalize()
    diagram = rdb.Build()
    return diagram, diagram.plant(), robot


def make_checker(omap, params: CmdParameters, settings: RegionSettings):
    """A `SceneGraphCollisionChecker` of `collision_model` (q = (x, y, phi))."""
    from pydrake.planning import SceneGraphCollisionChecker
    diagram, plant, robot = collision_model(omap, params, settings)
    if plant.num_positions() != 3:
        raise ScenarioError(f"collision model: expected 3 positions, got {plant.num_positions()}")
    return SceneGraphCollisionChecker(model=diagram, robot_model_instances=[robot],
                                      edge_step_size=0.01, env_collision_padding=0.0,
                                      self_collision_padding=0.0)


def domain_of(omap, phi_range=(-math.pi, math.pi)):
    """The configuration box: the map's rectangle times ``phi_range`` (by
    default ``[-pi, pi]``; a query whose path turns through +-pi gets a wider
    one, `grow_for_query`)."""
    from pydrake.geometry.optimization import HPolyhedron
    x0, y0, x1, y1 = omap.bounds
    return HPolyhedron.MakeBox([x0, y0, float(phi_range[0])], [x1, y1, float(phi_range[1])])


def _raster(omap, cell):
    """Occupancy of the map's boxes on a grid of ``cell`` m: (rows, cols), row 0 at ymin."""
    x0, y0, x1, y1 = omap.bounds
    cols, rows = int(math.ceil((x1 - x0) / cell)), int(math.ceil((y1 - y0) / cell))
    xs = x0 + (np.arange(cols) + 0.5) * cell
    ys = y0 + (np.arange(rows) + 0.5) * cell
    occ = np.zeros((rows, cols), dtype=bool)
    for (cx, cy), (sx, sy) in omap.boxes:
        ix = (xs >= cx - 0.5 * sx) & (xs <= cx + 0.5 * sx)
        iy = (ys >= cy - 0.5 * sy) & (ys <= cy + 0.5 * sy)
        occ[np.ix_(iy, ix)] = True
    return occ, xs, ys


def seed_candidates(omap, settings: RegionSettings, half_depth: float):
    """Candidate seed positions ``(x, y, clearance)``: ridge cells and a coarse
    grid of free cells with a clearance of at least ``half_depth`` (m),
    widest clearance first."""
    from scipy.ndimage import distance_transform_edt
    occ, xs, ys = _raster(omap, settings.raster)
    dist = distance_transform_edt(~occ) * settings.raster
    ok = dist >= half_depth
    pad = np.pad(dist, 1, mode="constant")
    c = pad[1:-1, 1:-1]
    ridge_x = (c >= pad[1:-1, :-2]) & (c >= pad[1:-1, 2:])
    ridge_y = (c >= pad[:-2, 1:-1]) & (c >= pad[2:, 1:-1])
    ridge = ok & (ridge_x | ridge_y)
    step = max(1, int(round(settings.grid_spacing / settings.raster)))
    grid = np.zeros_like(ok)
    grid[step // 2::step, step // 2::step] = True
    out = []
    for mask in (ridge, grid & ok & ~ridge):   # the ridge thinned to ``ridge_spacing``, the grid
        r, k = np.nonzero(mask)
        order = np.argsort(-dist[r, k], kind="stable")
        pts = np.column_stack([xs[k[order]], ys[r[order]], dist[r[order], k[order]]])
        out.append(_thin(pts, settings.ridge_spacing) if mask is ridge else pts)
    return out[0], out[1]


def _thin(points, spacing):
    """Greedy subset of ``points`` (in order) at least ``spacing`` apart in (x, y)."""
    kept = []
    for p in points:
        if not kept or np.min(np.hypot(*(np.array(kept)[:, :2] - p[:2]).T)) >= spacing:
            kept.append(p)
    return np.array(kept).reshape(-1, 3)


def _distance(regions, points):
    """A lower bound of each point's distance to the union of the regions
    (the largest violated half-space, normalised; <= 0 inside one)."""
    best = np.full(len(points), np.inf)
    for r in regions:
        A, b = r.A(), r.b()
        n = np.linalg.norm(A, axis=1)
        best = np.minimum(best, np.max((points @ A.T - b) / n, axis=1))
    return best


def _contains(region, points, tol=1e-9):
    """Which rows of ``points`` lie in the HPolyhedron ``region``."""
    return np.all(points @ region.A().T <= region.b() + tol, axis=1)


def certify(region, seed_point, checker, settings: RegionSettings, index: int):
    """``region`` shrunk about ``seed_point`` until ``settings.certify_samples``
    uniform samples of it are all collision-free, or None.

    The samples are hit-and-run (``HPolyhedron.UniformSample``, 5 mixing
    steps) from ``RandomGenerator(settings.seed + index)``; one shrinking step
    maps the region to ``{c + s (q - c)}`` (``s = settings.shrink``, ``c`` the
    seed), ``A q <= s b + (1 - s) A c``, so the seed stays inside.  At most 30
    steps (the region then has 0.04 of its size along each axis); a region
    still not clean is dropped (None).  With 0 of N = 200 samples in
    collision, the fraction of the region in collision is below
    ``3 / N = 1.5 %`` at 95 % confidence (the rule of three), on top of
    IRIS-ZO's own test of ``epsilon = 1 %``.
    """
    from pydrake.common import RandomGenerator
    from pydrake.geometry.optimization import HPolyhedron
    n = int(settings.certify_samples)
    if n <= 0:
        return region
    c = np.asarray(seed_point, dtype=float)
    A, b = region.A(), region.b()
    for _ in range(31):
        r = HPolyhedron(A, b)
        gen = RandomGenerator(int(settings.seed) + int(index))
        x = c if r.PointInSet(c, 1e-9) else r.ChebyshevCenter()
        samples = np.empty((n, c.size))
        for k in range(n):
            x = r.UniformSample(gen, x, 5)
            samples[k] = x
        if all(checker.CheckConfigsCollisionFree(samples)):
            return r
        b = settings.shrink * b + (1.0 - settings.shrink) * (A @ c)
    return None


def compute_regions(omap, params: CmdParameters | None = None,
                    settings: RegionSettings | None = None, progress=None,
                    regions: list | None = None) -> FreeSpace:
    """Grow IRIS-ZO regions over the map until every seed candidate is covered.

    Parameters
    ----------
    omap : OccupancyMap
    params : CmdParameters, optional
    settings : RegionSettings, optional
    progress : callable(n_regions, n_left), optional
        Called after each region.
    regions : list, optional
        Regions found so far (a resumed computation: the candidates they
        cover are skipped); the new ones are appended to this list as they
        are certified, so an interrupted caller keeps them.

    Returns
    -------
    FreeSpace
    """
    from cmd_drake.model_file import footprint_box
    params = params if params is not None else CmdParameters.prototype()
    settings = settings if settings is not None else RegionSettings()
    t0 = time.process_time()
    box = footprint_box(params, settings.margin, settings.lean_max)
    checker, domain, options = _iris_setup(omap, params, settings)
    pending = []
    for cands in seed_candidates(omap, settings, 0.5 * box[1]):
        configs = np.array([[x, y, h] for x, y, _ in cands for h in SEED_HEADINGS]).reshape(-1, 3)
        free = np.array(checker.CheckConfigsCollisionFree(configs), dtype=bool) \
            if len(configs) else np.zeros(0, bool)
        pending.append(configs[free])
    regions = [] if regions is None else regions
    with _quiet_drake():
        _grow(checker, domain, options, pending, regions, settings, progress)
        _connect(checker, domain, options, regions, settings, progress)
    return FreeSpace(regions, domain, box, seconds=time.process_time() - t0)


def _iris_setup(omap, params, settings):
    """``(checker, domain, options)`` of a region computation."""
    from pydrake.planning import IrisZoOptions
    checker = make_checker(omap, params, settings)
    options = IrisZoOptions()
    so = options.sampled_iris_options
    so.epsilon, so.delta, so.random_seed = settings.epsilon, settings.delta, settings.seed
    so.num_particles = settings.num_particles
    so.max_iterations = int(settings.max_iterations)
    return checker, domain_of(omap), options


def _quiet_drake():
    """Context manager: Drake's logger at WARNING (IRIS-ZO logs every iteration at INFO)."""
    import contextlib

    @contextlib.contextmanager
    def quiet():
        logger = logging.getLogger("drake")
        level = logger.level
        logger.setLevel(logging.WARNING)
        try:
            yield
        finally:
            logger.setLevel(level)
    return quiet()


def _grow_one(checker, domain, options, settings, seed, index, contain=None):
    """One certified IRIS-ZO region grown from ``seed`` (asked to contain the
    points ``contain``, columns, which certification may shrink away), or
    None (IRIS-ZO refused the seed)."""
    from pydrake.geometry.optimization import Hyperellipsoid
    from pydrake.planning import IrisZo
    seed = np.asarray(seed, dtype=float)
    if contain is not None:
        options.sampled_iris_options.containment_points = np.asarray(contain, dtype=float)
    try:
        region = IrisZo(checker, Hyperellipsoid.MakeHypersphere(1e-3, seed), domain, options)
    except RuntimeError as e:
        logging.getLogger("cmd_drake").debug("IRIS-ZO refused the seed %s: %s", seed, e)
        return None
    finally:
        options.sampled_iris_options.containment_points = None
    region = certify_by_cuts(region.ReduceInequalities(), seed, checker, settings, index,
                             keep=None if contain is None else np.asarray(contain).T)
    if region is None or not region.PointInSet(seed, 1e-7):
        return None
    return region


def certify_by_cuts(region, seed_point, checker, settings: RegionSettings, index: int,
                    keep=None, steps: int = 10):
    """``region`` cut by separating hyperplanes until ``settings.certify_samples``
    uniform samples of it are all collision-free, or None.

    The samples are drawn as in `certify`.  Each colliding sample ``s`` still
    in the region (nearest to the seed first) is cut away by a half-space
    whose normal points from the seed ``c`` to ``s`` and whose plane passes
    through the last collision-free point of the segment from ``c`` to ``s``
    (``steps`` bisections): IRIS-ZO's own counterexample step, with the
    collision boundary found along the ray from the seed.  A plane is moved
    out (toward ``s``) to keep the poses of ``keep`` (rows) inside when that
    still excludes ``s``.  The region only loses what lies beyond the
    colliding samples, not a fraction of its size along every axis as
    `certify`'s shrinking does, so the poses it was grown to contain (a
    door's headings) stay in it.  At most 30 rounds of samples; a region
    still not clean is dropped (None).
    """
    from pydrake.common import RandomGenerator
    from pydrake.geometry.optimization import HPolyhedron
    n = int(settings.certify_samples)
    if n <= 0:
        return region
    c = np.asarray(seed_point, dtype=float)
    if not checker.CheckConfigCollisionFree(c):
        return None
    keep = np.zeros((0, c.size)) if keep is None else np.atleast_2d(np.asarray(keep, float))
    A, b = np.asarray(region.A()), np.asarray(region.b())
    gen = RandomGenerator(int(settings.seed) + int(index))
    for _ in range(30):
        r = HPolyhedron(A, b)
        x = c if r.PointInSet(c, 1e-9) else r.ChebyshevCenter()
        samples = np.empty((n, c.size))
        for k in range(n):
            x = r.UniformSample(gen, x, 5)
            samples[k] = x
        bad = samples[~np.asarray(checker.CheckConfigsCollisionFree(samples), dtype=bool)]
        if not len(bad):
            return r
        for s in bad[np.argsort(np.linalg.norm(bad - c, axis=1))]:
            if np.any(A @ s > b):   # already cut away
                continue
            lo, hi = 0.0, 1.0
            for _ in range(int(steps)):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if checker.CheckConfigCollisionFree(c + mid * (s - c)) \
                    else (lo, mid)
            normal = (s - c) / max(np.linalg.norm(s - c), 1e-12)
            off = float(normal @ (c + lo * (s - c)))
            if len(keep):
                off = max(off, min(float(np.max(keep @ normal)) + 1e-6,
                                   float(normal @ s) - 1e-6))
            A, b = np.vstack([A, normal]), np.r_[b, off]
    return None


def _covered(regions, points, tol=1e-7):
    """Which rows of ``points`` lie in at least one of ``regions``."""
    hit = np.zeros(len(points), dtype=bool)
    for r in regions:
        hit |= _contains(r, points, tol)
    return hit


def query_component(regions, start, goal, comps=None):
    """``(start_comp, goal_comp)``: the indices of the regions connected to a
    region containing ``start`` (to one containing ``goal``); empty when no
    region contains it.  ``comps``: the regions' `components`, when known."""
    comps = components(regions) if comps is None else comps
    out = []
    for pose in (start, goal):
        p = np.asarray(pose, dtype=float)[None]
        comp = set()
        for c in comps:
            if _covered([regions[k] for k in c], p)[0]:
                comp |= set(c)
        out.append(comp)
    return out[0], out[1]


def _densify(path, step=0.02, dphi=0.05):
    """The polyline ``path`` (k, 3) sampled every ``step`` m and ``dphi`` rad
    (its headings as given: the oracle's are unwrapped, so a path that turns
    through +-pi stays continuous)."""
    P = np.asarray(path, dtype=float)
    out = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        k = max(1, int(math.ceil(max(np.hypot(*(b[:2] - a[:2])) / step,
                                     abs(b[2] - a[2]) / dphi))))
        out.append(a + np.linspace(0.0, 1.0, k + 1)[1:, None] * (b - a))
    return np.vstack(out)


def grow_for_query(omap, regions, start, goal, params: CmdParameters | None = None,
                   settings: RegionSettings | None = None, progress=None) -> dict:
    """Add regions to ``regions`` (in place) until ``start`` and ``goal`` are in
    one connected component of the region graph, or ``settings.max_regions``.

    Seeds, in this order: ``start`` and ``goal`` when collision-free and in no
    region; then, along the lattice path of the passability oracle
    (`cmd_drake.navigation.oracle.passability`, densified to 2 cm and 0.05
    rad), the first pose that the start's component does not cover, the region
    required to contain it and the pose before it (so that it overlaps the
    start's component; IRIS-ZO's ``containment_points``), until the goal's
    pose is reached: the farthest pose within `LOOKAHEAD` whose straight
    segment from the covered pose is collision-free, the region seeded midway,
    moved up to `CLIMB_STEPS` raster cells up the clearance (the distance to
    the nearest obstacle) when both ends stay in sight.
    A pose whose region fails is skipped (the next one along the path is
    tried).  The path's headings are unwrapped: where it turns through +-pi
    the regions are grown in a heading range widened past it (by `PHI_PAD`),
    and the path ends at an equivalent of ``goal`` (`goal_equivalent`).

    Returns
    -------
    dict
        ``added`` (regions added), ``connected`` (bool), ``oracle`` (the
        `Passability`, or None when start and goal were connected without it),
        ``blocked`` (a message: why a pose is not usable, or None).
    """
    params = params if params is not None else CmdParameters.prototype()
    settings = settings if settings is not None else RegionSettings()
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    n0 = len(regions)
    info = {"added": 0, "connected": False, "oracle": None, "blocked": None}
    checker, domain, options = _iris_setup(omap, params, settings)

    def add(region):
        regions.append(region)
        if progress is not None:
            progress(len(regions), 0)

    def connected():
        return goal_equivalent(regions, start, goal) is not None

    with _quiet_drake():
        for name, pose in (("start", start), ("goal", goal)):
            if _covered(regions, pose[None])[0] or len(regions) >= settings.max_regions:
                continue
            if not checker.CheckConfigCollisionFree(pose):
                info["blocked"] = f"{name} in collision"
                continue
            region = _grow_one(checker, domain, options, settings, pose, len(regions))
            if region is not None:
                add(region)
        if connected() or info["blocked"]:
            info.update(added=len(regions) - n0, connected=connected())
            return info
        from cmd_drake.navigation.oracle import passability
        oracle = passability(omap, start, goal, params=params, margin=settings.margin,
                             lean_max=settings.lean_max)
        info["oracle"] = oracle
        if oracle.path is None:
            info["added"] = len(regions) - n0
            return info
        path = _densify(oracle.path)   # headings unwrapped: it ends at an equivalent of goal
        lo, hi = float(path[:, 2].min()), float(path[:, 2].max())
        if lo < -math.pi or hi > math.pi:   # it turns through +-pi: regions may cross it
            domain = domain_of(omap, (min(-math.pi, lo - PHI_PAD), max(math.pi, hi + PHI_PAD)))
        free = np.asarray(checker.CheckConfigsCollisionFree(path), dtype=bool)
        skipped = np.zeros(len(path), dtype=bool)
        from scipy.ndimage import distance_transform_edt
        occ, xs, ys = _raster(omap, settings.raster)
        clear = distance_transform_edt(~occ)

        def climb(q, steps=CLIMB_STEPS):
            """``q`` moved up the clearance's gradient, cell by cell (heading kept)."""
            i = int(np.clip(np.searchsorted(ys, q[1]), 0, len(ys) - 1))
            k = int(np.clip(np.searchsorted(xs, q[0]), 0, len(xs) - 1))
            for _ in range(steps):
                r0, r1 = max(i - 1, 0), min(i + 2, len(ys))
                c0, c1 = max(k - 1, 0), min(k + 2, len(xs))
                win = clear[r0:r1, c0:c1]
                a, b = np.unravel_index(int(np.argmax(win)), win.shape)
                if win[a, b] <= clear[i, k]:
                    break
                i, k = r0 + a, c0 + b
            return np.array([xs[k], ys[i], q[2]])

        while len(regions) < settings.max_regions:
            comp_s, comp_g = query_component(regions, start, path[-1])
            if comp_s and comp_s == comp_g:
                break
            mine = [regions[k] for k in sorted(comp_s)]
            ok = _covered(mine, path) | skipped
            ok[0] = True
            todo = np.flatnonzero(~ok)
            if not len(todo):
                break
            i = int(todo[0])
            region = None
            if free[i] and _covered(mine, path[i - 1:i])[0]:
                p = _inward_to(mine, path[i - 1])
                for ahead in LOOKAHEAD:   # the farthest pose ahead the segment from p reaches
                    j = min(i + ahead, len(path) - 1)
                    if ahead > 0 and (j == i or not checker.CheckEdgeCollisionFree(p, path[j])):
                        continue
                    mid = 0.5 * (p + path[j])
                    seed = climb(mid)
                    if not (checker.CheckEdgeCollisionFree(seed, p)
                            and checker.CheckEdgeCollisionFree(seed, path[j])):
                        seed = mid
                    region = _grow_one(checker, domain, options, settings, seed,
                                       len(regions), np.column_stack([p, path[j], seed]))
                    if region is not None and any(region.IntersectsWith(r) for r in mine):
                        if region.PointInSet(p, 1e-7) and region.PointInSet(path[j], 1e-7):
                            skipped[:j + 1] = True   # the path up to j joins the start's
                        break
                    region = None
            if region is None and free[i]:
                region = _grow_one(checker, domain, options, settings, path[i], len(regions))
            if region is None:
                skipped[i] = True
                continue
            add(region)
            if not region.PointInSet(path[i], 1e-7):   # certification shrank it away:
                skipped[i] = True                      # the next pose, not the same region
        info.update(added=len(regions) - n0, connected=connected())
    return info


def goal_equivalent(regions, start, goal, turns: int = 2, comps=None):
    """The pose ``goal + (0, 0, 2 pi k)`` (``|k| <= turns``, the heading
    nearest the start's first) that lies in a region connected to a region
    of ``start``, or None.  The headings of the regions are not wrapped:
    a path that turns through +-pi ends at an equivalent of a goal given in
    ``[-pi, pi]``.  ``comps``: the regions' `components`, when known."""
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    comp_s, _ = query_component(regions, start, start, comps)
    if not comp_s:
        return None
    mine = [regions[k] for k in sorted(comp_s)]
    ks = sorted(range(-turns, turns + 1),
                key=lambda k: (abs(goal[2] + 2.0 * math.pi * k - start[2]), k))
    for k in ks:
        q = goal + np.array([0.0, 0.0, 2.0 * math.pi * k])
        if _covered(mine, q[None])[0]:
            return q
    return None


def where_regions_stop(regions, path):
    """The first pose along the polyline ``path`` (densified as in
    `grow_for_query`) that none of ``regions`` contains (its last pose if
    they contain all)."""
    P = _densify(path)
    out = np.flatnonzero(~_covered(regions, P))
    return P[out[0]] if len(out) else P[-1]


def _inward_to(regions, point):
    """``point`` moved 2 mm toward the Chebyshev centre of a region containing it."""
    for r in regions:
        if r.PointInSet(point, 1e-7):
            return _inward(r, point)
    return point


def outside_message(omap, regions, pose, name, params: CmdParameters | None = None,
                    settings: RegionSettings | None = None, checker=None):
    """None when ``pose`` lies in a region, else the one line that says why
    not: in collision (or outside the map), or collision-free but in none of
    the regions, with the nearest point where the regions stop."""
    from pydrake.geometry.optimization import HPolyhedron
    q = np.asarray(pose, dtype=float)
    if _covered(regions, q[None])[0]:
        return None
    where = f"{name}: ({q[0]:g}, {q[1]:g}, {q[2]:g})"
    if not omap.contains(float(q[0]), float(q[1])):
        return f"{where} is not in the free space (outside the map {omap.bounds})"
    params = params if params is not None else CmdParameters.prototype()
    settings = settings if settings is not None else RegionSettings()
    checker = checker if checker is not None else make_checker(omap, params, settings)
    if not checker.CheckConfigCollisionFree(q):
        return f"{where} is not in the free space (in collision or outside the map)"
    if not regions:
        return f"{where} is collision-free but there are no free-space regions"
    point = HPolyhedron.MakeBox(q, q)
    best = None
    for i, r in enumerate(regions):
        dist, p, _ = nearest_points(r, point)
        if best is None or dist < best[0]:
            best = (dist, i, p)
    d, k, near = best
    return (f"{where} is collision-free but in none of the {len(regions)} free-space regions; "
            f"they stop {d:.2f} m away (region {k} at ({near[0]:.2f}, {near[1]:.2f}, "
            f"{near[2]:.2f}))")


def components(regions) -> list:
    """The connected components of the regions' intersection graph (lists of indices)."""
    n = len(regions)
    adj = [[j for j in range(n) if j != i and regions[i].IntersectsWith(regions[j])]
           for i in range(n)]
    seen, out = set(), []
    for i in range(n):
        if i in seen:
            continue
        comp, stack = [], [i]
        seen.add(i)
        while stack:
            k = stack.pop()
            comp.append(k)
            for j in adj[k]:
                if j not in seen:
                    seen.add(j)
                    stack.append(j)
        out.append(sorted(comp))
    return out


def nearest_points(a, b):
    """``(distance, p, q)``: the closest points ``p`` in HPolyhedron ``a`` and
    ``q`` in ``b`` (a small QP)."""
    from pydrake.solvers import MathematicalProgram, Solve
    prog = MathematicalProgram()
    p = prog.NewContinuousVariables(a.ambient_dimension(), "p")
    q = prog.NewContinuousVariables(b.ambient_dimension(), "q")
    a.AddPointInSetConstraints(prog, p)
    b.AddPointInSetConstraints(prog, q)
    n = a.ambient_dimension()
    prog.AddQuadraticCost(np.block([[np.eye(n), -np.eye(n)], [-np.eye(n), np.eye(n)]]) * 2.0,
                          np.zeros(2 * n), np.concatenate([p, q]), is_convex=True)
    result = Solve(prog)
    if not result.is_success():
        return math.inf, None, None
    P, Q = result.GetSolution(p), result.GetSolution(q)
    return float(np.linalg.norm(P - Q)), P, Q


def _inward(region, point, step=2e-3):
    """``point`` moved ``step`` of the way toward the region's Chebyshev centre."""
    c = region.ChebyshevCenter()
    return point + step * (c - point) / max(np.linalg.norm(c - point), 1e-12)


def _connect(checker, domain, options, regions, settings, progress):
    """Join the components of the region graph: grow a region between the
    closest regions of two components, required to contain a point of each
    (IRIS-ZO's ``containment_points``), while the segment between those points
    is collision-free."""
    from pydrake.geometry.optimization import Hyperellipsoid
    from pydrake.planning import IrisZo
    tried = set()
    while len(regions) < settings.max_regions:
        comps = components(regions)
        if len(comps) < 2:
            return
        best = None
        for ca in range(len(comps)):
            for cb in range(ca + 1, len(comps)):
                for i in comps[ca]:
                    for j in comps[cb]:
                        if (i, j) in tried:
                            continue
                        d, p, q = nearest_points(regions[i], regions[j])
                        if best is None or d < best[0]:
                            best = (d, i, j, p, q)
        if best is None:
            return
        d, i, j, p, q = best
        tried.add((i, j))
        p, q = _inward(regions[i], p), _inward(regions[j], q)
        if not checker.CheckEdgeCollisionFree(p, q):
            continue
        options.sampled_iris_options.containment_points = np.column_stack([p, q])
        try:
            region = IrisZo(checker, Hyperellipsoid.MakeHypersphere(1e-3, 0.5 * (p + q)),
                            domain, options)
        except RuntimeError:
            continue
        finally:
            options.sampled_iris_options.containment_points = None
        if region.PointInSet(p, 1e-7) and region.PointInSet(q, 1e-7):
            region = certify(region.ReduceInequalities(), 0.5 * (p + q), checker, settings,
                             len(regions))
            if region is None or not (region.PointInSet(p, 1e-7) and region.PointInSet(q, 1e-7)):
                continue
            regions.append(region)
            if progress is not None:
                progress(len(regions), 0)


def _grow(checker, domain, options, pending, regions, settings, progress):
    from pydrake.geometry.optimization import Hyperellipsoid
    from pydrake.planning import IrisZo
    ridge, grid = pending
    n_grid = len(grid)
    for region in regions:   # resumed: what the regions so far cover is done
        ridge, grid = ridge[~_contains(region, ridge)], grid[~_contains(region, grid)]

    def done():
        return not len(ridge) and len(grid) <= (1.0 - settings.coverage) * n_grid

    while not done() and len(regions) < settings.max_regions:
        src = 0 if len(ridge) else 1
        points = (ridge, grid)[src]
        pick = 0 if not regions else int(np.argmin(_distance(regions, points)))
        q = points[pick]
        try:
            region = IrisZo(checker, Hyperellipsoid.MakeHypersphere(1e-3, q), domain, options)
            region = certify(region.ReduceInequalities(), q, checker, settings, len(regions))
        except RuntimeError:   # a seed IRIS-ZO rejects: dropped
            region = None
        if region is not None:
            regions.append(region)
        left = []
        for k, points in enumerate((ridge, grid)):
            inside = _contains(region, points) if region is not None \
                else np.zeros(len(points), bool)
            if k == src:
                inside[pick] = True
            left.append(points[~inside])
        ridge, grid = left
        if progress is not None:
            progress(len(regions), len(ridge) + len(grid))


def cache_path(omap, params: CmdParameters | None = None,
               settings: RegionSettings | None = None, directory=None) -> Path:
    """The region cache file of a map: ``<dir>/cache/<stem>.<key>.regions.yaml``,
    ``dir`` the map file's folder unless ``directory`` is given."""
    from cmd_drake.model_file import footprint_box
    params = params if params is not None else CmdParameters.prototype()
    settings = settings if settings is not None else RegionSettings()
    key = settings.key(omap.digest, footprint_box(params, settings.margin, settings.lean_max))
    base = Path(directory) if directory is not None else Path(omap.source).parent / "cache"
    return base / f"{omap.name}.{key}.regions.yaml"


def load_or_compute_regions(omap, params: CmdParameters | None = None,
                            settings: RegionSettings | None = None, directory=None,
                            write: bool = True, progress=None, query=None) -> FreeSpace:
    """The map's regions from the cache (`cache_path`), else `compute_regions`
    (and, with ``write``, saved there atomically).

    With ``query = (start, goal)``, the regions are those the query needs: a
    cache whose regions do not join start and goal is grown by
    `grow_for_query` (and rewritten; ``cached`` is then false), and a map
    without a cache gets only `grow_for_query` 's regions, not the whole
    map's.  The cache then holds the regions of the queries so far.

    Interrupted (Ctrl-C, ``KeyboardInterrupt``) while computing, the regions
    certified so far are saved (with ``write``) beside the cache as
    ``<stem>.<key>.partial.yaml`` and the interrupt is re-raised; the next
    call resumes from them (IRIS-ZO is seeded, so the resumed result is the
    one an uninterrupted run gives) and deletes the partial file.  A cache
    folder that cannot be written (a read-only install) only logs a warning:
    the regions are returned, not cached."""
    from pydrake.geometry.optimization import (
        LoadIrisRegionsYamlFile,
        SaveIrisRegionsYamlFile,
    )

    from cmd_drake.model_file import footprint_box
    params = params if params is not None else CmdParameters.prototype()
    settings = settings if settings is not None else RegionSettings()
    path = cache_path(omap, params, settings, directory)
    box = footprint_box(params, settings.margin, settings.lean_max)

    def save(target, found):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".tmp")
        SaveIrisRegionsYamlFile(str(tmp), {f"r{k:03d}": r for k, r in enumerate(found)})
        tmp.replace(target)

    def save_or_warn(found):
        try:
            save(path, found)
        except OSError as e:   # e.g. a read-only folder (an installed package's maps)
            logging.getLogger("cmd_drake").warning(
                "regions not cached: cannot write %s (%s); set regions_dir to a writable "
                "folder", path, e.strerror or e)
            return False
        return True

    if path.is_file():
        t0 = time.process_time()
        named = LoadIrisRegionsYamlFile(str(path))
        regions = [named[k] for k in sorted(named)]
        space = FreeSpace(regions, domain_of(omap), box, cached=True, path=path)
        if query is not None:
            if goal_equivalent(regions, *query) is None:
                space.query = grow_for_query(omap, regions, query[0], query[1], params,
                                             settings, progress)
                space.cached = not space.query["added"]
                if write and space.query["added"] and not save_or_warn(regions):
                    space.path = None
        space.seconds = time.process_time() - t0
        return space
    partial = path.with_name(path.name.replace(".regions.yaml", ".partial.yaml"))
    regions = []
    if partial.is_file():   # an interrupted computation: resumed from its regions
        named = LoadIrisRegionsYamlFile(str(partial))
        regions = [named[k] for k in sorted(named)]

    try:
        if query is None:
            space = compute_regions(omap, params, settings, progress, regions=regions)
        else:
            t0 = time.process_time()
            info = grow_for_query(omap, regions, query[0], query[1], params, settings, progress)
            space = FreeSpace(regions, domain_of(omap), box,
                              seconds=time.process_time() - t0, query=info)
    except KeyboardInterrupt:
        if write and regions:
            save(partial, regions)
            logging.getLogger("cmd_drake").warning(
                "interrupted: %d regions kept in %s (resumed next time)", len(regions), partial)
        raise
    if write and space.regions:
        if not save_or_warn(space.regions):
            return space
        partial.unlink(missing_ok=True)
        space.path = path
    return space


def main(argv=None) -> int:
    """``python -m cmd_drake.navigation.regions MAP.yaml ...``: compute (or
    read) and cache each map's regions for the prototype; prints the count and
    the CPU time."""
    import sys

    from cmd_drake.navigation.maps import load_map
    for name in (sys.argv[1:] if argv is None else argv):
        space = load_or_compute_regions(
            load_map(name), progress=lambda n, left: print(f"  {n} regions, {left} seeds left",
                                                           flush=True))
        print(f"{name}: {len(space.regions)} regions ({'cached' if space.cached else 'computed'}"
              f" in {space.seconds:.1f} s CPU) -> {space.path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
