"""Collision-free convex regions in (x, y, phi) by Drake's IRIS-ZO, cached per map.

The robot is the 3-dof model of `cmd_drake.model_file.cmd_sdf` (``joints:
fixed``): its ``footprint`` collision box (the bounding cuboid grown by a
``margin`` and by the lean's ground projection, `footprint_box`) moves on the
planar joint; the map's boxes (`OccupancyMap.boxes`, border walls included)
are welded to the world (`obstacles_sdf`).  A `SceneGraphCollisionChecker`
on that model answers collision queries, and `IrisZo` (Werner et al. 2024)
grows probabilistically collision-free polytopes in configuration space;
each is then certified by samples (`cmd_drake.navigation.certify`).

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
The components of the region graph (`components`) are then joined by
regions grown between their nearest points (`nearest_points`).

Regions for one start and goal instead of the whole map are grown by
`cmd_drake.navigation.query` (what ``cmd-drake navigate`` uses), on the
checker, the IRIS-ZO options (`iris_setup`) and the raster of this module.

The regions are saved with `SaveIrisRegionsYamlFile` in
``MAP_DIR/cache/<map stem>.<key>.regions.yaml``; ``key`` hashes the map's
content, the footprint box and the settings, so a changed map or robot never
reads stale regions (`cache_path`, `load_or_compute_regions`).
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
from cmd_drake.navigation.certify import certify
from cmd_drake.params import CmdParameters

__all__ = [
    "SEED_HEADINGS",
    "FreeSpace",
    "RegionSettings",
    "cache_path",
    "collision_model",
    "components",
    "compute_regions",
    "load_or_compute_regions",
]

#: Headings (rad) tried at each candidate seed position.
SEED_HEADINGS = (0.0, math.pi / 2, -math.pi / 2)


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
    iris : {"zo", "np2"}
        The region-growing algorithm (Werner et al. 2024): ``zo`` Drake's
        `IrisZo` (zero order: collision checks only; the default), ``np2``
        its `IrisNp2` (the counterexamples found by nonlinear programming on
        the same checker, with the same ``epsilon``, ``delta``, particles and
        iterations).  Measured on generated maps: IRIS-NP2 grows a region in
        about half the time, with fewer faces, but a whole cold plan took
        longer (median 21 s of CPU against 15 s on ten maps: BENCHMARKS.md,
        "IRIS-ZO and IRIS-NP2"), so it is not the default.
    certify_samples : int
        After IRIS-ZO, each region is sampled uniformly this many times
        (hit-and-run, seeded) and shrunk about its seed by ``shrink`` until
        every sample is collision-free
        (`cmd_drake.navigation.certify.certify`).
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
    iris: str = "zo"
    certify_samples: int = 200
    shrink: float = 0.9
    seed: int = 0

    def key(self, digest: str, box) -> str:
        """Cache key of these settings for a map ``digest`` and footprint ``box``."""
        settings = asdict(self)
        if settings["iris"] == "zo":   # the regions of before this setting keep their key
            del settings["iris"]
        text = json.dumps({"map": digest, "box": [round(b, 9) for b in box],
                           "settings": settings, "version": 2}, sort_keys=True)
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
        What `cmd_drake.navigation.query.grow_for_query` reported when the
        regions were grown for a start and goal (None: no growth was needed,
        or none was asked).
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
    one, `cmd_drake.navigation.query.grow_for_query`)."""
    from pydrake.geometry.optimization import HPolyhedron
    x0, y0, x1, y1 = omap.bounds
    return HPolyhedron.MakeBox([x0, y0, float(phi_range[0])], [x1, y1, float(phi_range[1])])


def occupancy_raster(omap, cell):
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
    occ, xs, ys = occupancy_raster(omap, settings.raster)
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


def contains(region, points, tol=1e-9):
    """Which rows of ``points`` lie in the HPolyhedron ``region``."""
    return np.all(points @ region.A().T <= region.b() + tol, axis=1)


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
    checker, domain, options = iris_setup(omap, params, settings)
    pending = []
    for cands in seed_candidates(omap, settings, 0.5 * box[1]):
        configs = np.array([[x, y, h] for x, y, _ in cands for h in SEED_HEADINGS]).reshape(-1, 3)
        free = np.array(checker.CheckConfigsCollisionFree(configs), dtype=bool) \
            if len(configs) else np.zeros(0, bool)
        pending.append(configs[free])
    regions = [] if regions is None else regions
    with quiet_drake():
        _grow(checker, domain, options, pending, regions, settings, progress)
        _connect(checker, domain, options, regions, settings, progress)
    return FreeSpace(regions, domain, box, seconds=time.process_time() - t0)


#: The region-growing algorithms of `RegionSettings.iris`.
IRIS_ALGORITHMS = ("zo", "np2")


def iris_setup(omap, params, settings):
    """``(checker, domain, options)`` of a region computation (options of
    `IrisZo` or of `IrisNp2`, by ``settings.iris``; `grow_region` calls the
    one they belong to)."""
    from pydrake.planning import IrisNp2Options, IrisZoOptions
    if settings.iris not in IRIS_ALGORITHMS:
        raise ScenarioError(f"iris: must be one of {', '.join(IRIS_ALGORITHMS)}, "
                            f"got {settings.iris!r}")
    checker = make_checker(omap, params, settings)
    options = IrisZoOptions() if settings.iris == "zo" else IrisNp2Options()
    so = options.sampled_iris_options
    so.epsilon, so.delta, so.random_seed = settings.epsilon, settings.delta, settings.seed
    so.num_particles = settings.num_particles
    so.max_iterations = int(settings.max_iterations)
    return checker, domain_of(omap), options


def grow_region(checker, ellipsoid, domain, options):
    """One region grown from ``ellipsoid`` in ``domain``: `IrisZo`, or
    `IrisNp2` for its options (`iris_setup`).  Raises RuntimeError where the
    algorithm refuses the seed; IRIS-NP2's internal assertion that fails on
    some seeds (``ComputeFaceTangentToDistCvxh``, which pydrake raises as
    SystemExit) is such a refusal too."""
    from pydrake.planning import IrisNp2, IrisNp2Options, IrisZo
    if not isinstance(options, IrisNp2Options):
        return IrisZo(checker, ellipsoid, domain, options)
    try:
        return IrisNp2(checker, ellipsoid, domain, options)
    except SystemExit as e:   # a failed DRAKE_DEMAND inside IRIS-NP2, not an exit
        raise RuntimeError(f"IRIS-NP2 failed: {e}") from None


def quiet_drake():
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


def inward(region, point, step=2e-3):
    """``point`` moved ``step`` of the way toward the region's Chebyshev centre."""
    c = region.ChebyshevCenter()
    return point + step * (c - point) / max(np.linalg.norm(c - point), 1e-12)


def _connect(checker, domain, options, regions, settings, progress):
    """Join the components of the region graph: grow a region between the
    closest regions of two components, required to contain a point of each
    (IRIS-ZO's ``containment_points``), while the segment between those points
    is collision-free."""
    from pydrake.geometry.optimization import Hyperellipsoid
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
        p, q = inward(regions[i], p), inward(regions[j], q)
        if not checker.CheckEdgeCollisionFree(p, q):
            continue
        options.sampled_iris_options.containment_points = np.column_stack([p, q])
        try:
            region = grow_region(checker, Hyperellipsoid.MakeHypersphere(1e-3, 0.5 * (p + q)),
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
    ridge, grid = pending
    n_grid = len(grid)
    for region in regions:   # resumed: what the regions so far cover is done
        ridge, grid = ridge[~contains(region, ridge)], grid[~contains(region, grid)]

    def done():
        return not len(ridge) and len(grid) <= (1.0 - settings.coverage) * n_grid

    while not done() and len(regions) < settings.max_regions:
        src = 0 if len(ridge) else 1
        points = (ridge, grid)[src]
        pick = 0 if not regions else int(np.argmin(_distance(regions, points)))
        q = points[pick]
        try:
            region = grow_region(checker, Hyperellipsoid.MakeHypersphere(1e-3, q), domain,
                                 options)
            region = certify(region.ReduceInequalities(), q, checker, settings, len(regions))
        except RuntimeError:   # a seed IRIS-ZO rejects: dropped
            region = None
        if region is not None:
            regions.append(region)
        left = []
        for k, points in enumerate((ridge, grid)):
            inside = contains(region, points) if region is not None \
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
    `cmd_drake.navigation.query.grow_for_query` (and rewritten; ``cached`` is then false), and a map
    without a cache gets only its regions, not the whole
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
    from cmd_drake.navigation.query import goal_equivalent, grow_for_query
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
