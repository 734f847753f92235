"""Collision-free regions for one query: grown until a start and a goal are joined.

Seeding for a query (`grow_for_query`, what ``cmd-drake navigate`` uses):
regions at the start and the goal, then along the passability oracle's
lattice path (`cmd_drake.navigation.oracle`), each required to overlap the
start's regions and to reach ahead along the path, until start and goal are
connected; the rest of the map gets no regions.  Each region is IRIS-ZO's
(`cmd_drake.navigation.regions`: the same checker and options as the
whole-map decomposition) certified by cuts
(`cmd_drake.navigation.certify.certify_by_cuts`), so that it keeps the poses
it was grown to contain.

The query's side of the region graph: which regions a pose's component holds
(`query_component`), the goal's equivalent ``goal + 2 pi k`` that the
start's regions reach (`goal_equivalent`, the regions' headings are not
wrapped), where the regions stop along a path (`where_regions_stop`) and
the one line that says why a pose lies in no region (`outside_message`).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from cmd_drake.navigation.certify import certify_by_cuts
from cmd_drake.navigation.regions import (
    RegionSettings,
    components,
    contains,
    domain_of,
    grow_region,
    inward,
    iris_setup,
    make_checker,
    nearest_points,
    occupancy_raster,
    quiet_drake,
)
from cmd_drake.params import CmdParameters

__all__ = [
    "goal_equivalent",
    "grow_for_query",
    "outside_message",
    "query_component",
    "where_regions_stop",
]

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

#: A region grown for a query whose largest inscribed ball is smaller than
#: this (m and rad) is dropped as a refused seed: a sliver holds no path GCS
#: can use, and GCS's bounds of it fail (seen on a generated 5 m x 4 m map:
#: a region of radius 6e-6 next to a door's frame).
MIN_INRADIUS = 1e-4


def _grow_one(checker, domain, options, settings, seed, index, contain=None):
    """One certified IRIS-ZO region grown from ``seed`` (asked to contain the
    points ``contain``, columns, which certification may shrink away), or
    None (IRIS-ZO refused the seed)."""
    from pydrake.geometry.optimization import Hyperellipsoid
    seed = np.asarray(seed, dtype=float)
    if contain is not None:
        options.sampled_iris_options.containment_points = np.asarray(contain, dtype=float)
    try:
        region = grow_region(checker, Hyperellipsoid.MakeHypersphere(1e-3, seed), domain,
                             options)
    except RuntimeError as e:
        logging.getLogger("cmd_drake").debug("IRIS-ZO refused the seed %s: %s", seed, e)
        return None
    finally:
        options.sampled_iris_options.containment_points = None
    region = certify_by_cuts(region.ReduceInequalities(), seed, checker, settings, index,
                             keep=None if contain is None else np.asarray(contain).T)
    if region is None or not region.PointInSet(seed, 1e-7) or inradius(region) < MIN_INRADIUS:
        return None
    return region


def inradius(region) -> float:
    """The radius of the largest ball inside the HPolyhedron ``region`` (in
    its own units, m and rad mixed; 0 for an empty one)."""
    try:
        c = region.ChebyshevCenter()
    except RuntimeError:   # empty
        return 0.0
    A, b = region.A(), region.b()
    return float(max(0.0, np.min((b - A @ c) / np.linalg.norm(A, axis=1))))


def _covered(regions, points, tol=1e-7):
    """Which rows of ``points`` lie in at least one of ``regions``."""
    hit = np.zeros(len(points), dtype=bool)
    for r in regions:
        hit |= contains(r, points, tol)
    return hit


def query_component(regions, start, goal, comps=None):
    """``(start_comp, goal_comp)``: the indices of the regions connected to a
    region containing ``start`` (to one containing ``goal``); empty when no
    region contains it.  ``comps``: the regions'
    `cmd_drake.navigation.regions.components`, when known."""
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
                   settings: RegionSettings | None = None, progress=None,
                   oracle=None) -> dict:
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

    ``oracle``: the `Passability` of this query when known (a caller growing
    the regions again for the same map, start, goal and settings), spared
    recomputing it (2.7-4 s of CPU on a 5 m x 4 m map at 2 cm).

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
    checker, domain, options = iris_setup(omap, params, settings)

    def add(region):
        regions.append(region)
        if progress is not None:
            progress(len(regions), 0)

    def connected():
        return goal_equivalent(regions, start, goal) is not None

    with quiet_drake():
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
        if oracle is None:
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
        occ, xs, ys = occupancy_raster(omap, settings.raster)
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
    ``[-pi, pi]``.  ``comps``: the regions'
    `cmd_drake.navigation.regions.components`, when known."""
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
            return inward(r, point)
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
