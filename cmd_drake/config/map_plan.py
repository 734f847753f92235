"""``reference: {type: map_plan}``: a trajectory planned on a map from start to goal.

The pipeline: the map (`cmd_drake.navigation.maps.load_map`) ->
collision-free regions in (x, y, phi) by IRIS-ZO on the model file's collision
geometry, cached per map (`cmd_drake.navigation.regions`) -> a GCS path
through them -> optimally smooth flat outputs with minimum-time timing kept in
the regions (`cmd_drake.planning.gcs`) -> the reference of the flat map (7.1),
tracked by whatever controller the scenario names (TVLQR on the EKF in
``cmd-drake navigate``)::

    reference:
      type: map_plan
      map: ../maps/corridor_door.yaml         # relative to the scenario file
      start: [0.8, 0.6, 1.5707963267948966]   # x, y, phi
      goal: [4.2, 0.6, 1.5707963267948966]

The map's boxes are the scenario's walls, so ``summary.json`` reports the true
footprint's ``min_clearance_m`` and ``collision_free`` like any walled
reference, plus ``plan_time_s``, ``path_length_m`` and the regions used;
``write_outputs`` adds ``regions.png`` (the regions' (x, y) shadows over the
map), ``plan.json`` and ``plan.trj``.
"""

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cmd_drake.config.registry import register_reference
from cmd_drake.config.trajectories import TrajectoryReferenceBase, WallConfig
from cmd_drake.errors import ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_rate, finite_number, finite_vector

__all__ = ["ACCEL_CAP", "CERTIFY_RATE_HZ", "CUT_ROUNDS", "REGROW", "SLOWER", "MapPlanReference",
           "certified_plan", "cut_region"]


#: How many times slower the plan is made, in turn, until its leaning
#: footprint stays clear of the obstacles (`MapPlanReference`).
SLOWER = (1.0, 1.5, 2.25, 3.4)


@register_reference("map_plan")
@dataclass
class MapPlanReference(TrajectoryReferenceBase):
    """``type: map_plan``: plan on ``map`` from ``start`` to ``goal`` (x, y, phi).

    Fields: ``map`` (a map YAML file; in a scenario file, a relative path is
    relative to that file, as ``regions_dir`` is); ``start``, ``goal`` (poses); the
    minimum-time limits ``v_max``, ``a_max``, ``dphi_max``, ``ddphi_max``
    (also GCS's velocity bounds); ``margin`` (m) and ``lean_max`` (rad) of the
    footprint kept clear (`cmd_drake.model_file.footprint_box`); ``iris``
    the region-growing algorithm (`RegionSettings.iris`: ``zo``, ``np2``);
    ``regions_dir``: the region cache's folder (default: ``cache/`` beside the
    map); ``gcs_graph``: the regions GCS sees (``corridor``: the shortest
    chain of regions and its neighbours; ``all``: the whole region graph,
    `cmd_drake.planning.gcs.gcs_path`); ``rate_hz`` of the sampled reference;
    ``settle_s`` at rest after the goal; ``wall_height`` (m) of the drawn
    obstacles.
    """

    type: str = "map_plan"
    map: str = ""
    start: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0], metadata={
        "unit": "m, m, rad"})
    goal: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0], metadata={
        "unit": "m, m, rad"})
    v_max: float = field(default=0.5, metadata={"unit": "m/s"})
    a_max: float = field(default=0.5, metadata={"unit": "m/s^2"})
    dphi_max: float = field(default=1.5, metadata={"unit": "rad/s"})
    ddphi_max: float = field(default=1.5, metadata={"unit": "rad/s^2"})
    margin: float = 0.01
    lean_max: float = 0.03
    iris: str = "zo"
    regions_dir: str = ""
    gcs_graph: str = "corridor"
    rate_hz: float = 1000.0
    settle_s: float = 0.5
    wall_height: float = 0.3

    def validate(self, where="reference"):
        """One-line `ScenarioError` naming the field for a bad value."""
        if not isinstance(self.map, str) or not self.map.strip():
            raise ScenarioError(f"{where}.map: must name a map YAML file, got {self.map!r}")
        finite_vector(f"{where}.start", self.start, 3)
        finite_vector(f"{where}.goal", self.goal, 3)
        for name in ("start", "goal"):
            phi = float(getattr(self, name)[2])
            if not -math.pi <= phi <= math.pi:   # the regions' heading range (domain_of)
                wrapped = math.remainder(phi, 2.0 * math.pi)
                raise ScenarioError(f"{where}.{name}: phi {phi:g} is outside [-pi, pi], the "
                                    f"free-space regions' heading range; give the same heading "
                                    f"as {wrapped:.6g}")
        from cmd_drake.planning.gcs import check_separation
        check_separation(self.start, self.goal, f"{where}.start", f"{where}.goal")
        for name in ("v_max", "a_max", "dphi_max", "ddphi_max", "wall_height"):
            finite_number(f"{where}.{name}", getattr(self, name), positive=True)
        check_rate(f"{where}.rate_hz", self.rate_hz)
        for name in ("margin", "lean_max", "settle_s"):
            finite_number(f"{where}.{name}", getattr(self, name), nonnegative=True)
        if self.lean_max >= math.pi / 2:
            raise ScenarioError(f"{where}.lean_max: must be below pi/2, got {self.lean_max:g}")
        from cmd_drake.navigation.regions import IRIS_ALGORITHMS
        if self.iris not in IRIS_ALGORITHMS:
            raise ScenarioError(f"{where}.iris: must be one of {', '.join(IRIS_ALGORITHMS)}, "
                                f"got {self.iris!r}")
        from cmd_drake.planning.gcs import GRAPHS
        if self.gcs_graph not in GRAPHS:
            raise ScenarioError(f"{where}.gcs_graph: must be one of {', '.join(GRAPHS)}, "
                                f"got {self.gcs_graph!r}")

    # -- the map and its regions ---------------------------------------------------
    def occupancy_map(self):
        """The `OccupancyMap` (read once)."""
        m = self.__dict__.get("_map")
        if m is None:
            from cmd_drake.navigation.maps import load_map
            m = load_map(Path(self.map).expanduser())
            self.__dict__["_map"] = m
        return m

    @property
    def walls(self):
        """The map's boxes as `WallConfig` s (border walls included)."""
        return [WallConfig(center=list(c), size=list(s), height=self.wall_height)
                for c, s in self.occupancy_map().boxes]

    def settings(self):
        """The `RegionSettings` of this reference."""
        from cmd_drake.navigation.regions import RegionSettings
        return RegionSettings(margin=float(self.margin), lean_max=float(self.lean_max),
                              iris=self.iris)

    def free_space(self, params: CmdParameters | None = None, progress=None):
        """The map's regions (`load_or_compute_regions`, cached per map).

        Kept on this reference for the robot ``params``: later calls return
        the same `FreeSpace`, so that its ``cached`` and ``seconds`` say how
        the regions of this run were obtained (computed, or read from the
        region cache), not that a second call found what the first wrote.
        """
        from cmd_drake.navigation.regions import load_or_compute_regions
        params = params if params is not None else CmdParameters.prototype()
        key = (params.to_yaml(), repr(self.settings()), self.regions_dir)
        kept = self.__dict__.get("_free_space")
        if kept is None or kept[0] != key:
            args = (self.occupancy_map(), params, self.settings())
            kwargs = dict(directory=self.regions_dir or None, progress=progress)
            query = (list(self.start), list(self.goal))
            from cmd_drake.navigation.regions import cache_path
            space = None
            if cache_path(*args, self.regions_dir or None).is_file():
                # the cache as it is, its connectivity read off the region graph
                # (computed once here and kept for the plan); grown only when
                # the query needs it
                space = load_or_compute_regions(*args, **kwargs)
                from cmd_drake.navigation.query import query_component
                s, g = query_component(space.regions, *query, comps=self.region_graph(space)[2])
                if not (s and s == g):
                    space = None
            if space is None:
                space = load_or_compute_regions(*args, **kwargs, query=query)
            kept = (key, space)
            self.__dict__["_free_space"] = kept
        return kept[1]

    def computed_free_space(self):
        """The `FreeSpace` `free_space` computed or read for this reference,
        or None when it has not been asked for yet."""
        kept = self.__dict__.get("_free_space")
        return None if kept is None else kept[1]

    def region_graph(self, space):
        """``(edges, centres, components)`` of the regions of ``space``: the
        directed edges between intersecting regions
        (`cmd_drake.planning.gcs.region_graph`), their Chebyshev centres and the
        connected components (sets of indices).  Computed once per `FreeSpace`
        and number of regions, and shared with the references `replan` makes."""
        from cmd_drake.planning.gcs import region_graph
        kept = self.__dict__.get("_graph")
        if kept is None or kept[0] is not space or kept[1] != len(space.regions):
            edges = region_graph(space.regions)
            centres = [np.asarray(r.ChebyshevCenter()) for r in space.regions]
            kept = (space, len(space.regions), edges, centres,
                    _components(len(space.regions), edges))
            self.__dict__["_graph"] = kept
        return kept[2:]

    def replan(self, goal=None, start=None) -> "MapPlanReference":
        """The same reference (map, limits, settings) for a new ``goal`` and/or
        ``start``, sharing this one's map, regions and region graph in memory
        (nothing read again, no intersection recomputed) when the new start
        and goal lie in one connected component of them; otherwise the new
        reference gets its regions as a fresh one does (the cache, grown for
        the new query).  Its ``trajectory`` is planned on first use.

        Raises
        ------
        ScenarioError
            A bad pose (one line naming ``start`` or ``goal``).
        """
        new = dataclasses.replace(self, start=list(self.start if start is None else start),
                                  goal=list(self.goal if goal is None else goal))
        new.validate()
        for name in ("_map", "_free_space", "_graph"):
            if name in self.__dict__:
                new.__dict__[name] = self.__dict__[name]
        kept = self.__dict__.get("_free_space")
        if kept is not None:
            _, _, comps = new.region_graph(kept[1])
            from cmd_drake.navigation.query import query_component
            s, g = query_component(kept[1].regions, new.start, new.goal, comps=comps)
            if not (s and s == g):
                del new.__dict__["_free_space"]   # regions grown for the new query
        return new

    def _plan(self, params):
        from cmd_drake.navigation.query import goal_equivalent
        from cmd_drake.navigation.regions import make_checker
        from cmd_drake.planning.gcs import path_length
        from cmd_drake.planning.trajectory import ReferenceTrajectory
        space = self.free_space(params)
        self.check_query(space, params)
        edges, centres, comps = self.region_graph(space)
        t0 = time.process_time()
        # the goal's heading as the regions reach it (+- 2 pi k where the path turns
        # through +-pi: the same pose)
        goal = goal_equivalent(space.regions, self.start, self.goal, comps=comps)
        checker = make_checker(self.occupancy_map(), params, self.settings())
        regions, cuts = list(space.regions), 0
        # The regions keep clear a footprint grown for |theta_p| <= lean_max only; the
        # flat model's planned lean can be larger (turns, accelerations), so the plan
        # is checked with its own lean against the true footprint (`clearance`, lean
        # included), every 25 samples (25 ms at 1 kHz: the footprint moves at most
        # v_max 25 ms plus dphi_max 25 ms times its half diagonal, 13 + 6 mm, between
        # two checks).  Where it reaches an obstacle the plan is made slower
        # (`SLOWER`: velocity limits / s, accelerations / s^2, so the lean, which
        # follows the accelerations, drops by s^2) and planned again.
        from cmd_drake.model.geometry import footprint_size
        from cmd_drake.planning.trajectory import clearance
        size, walls = footprint_size(params), self.wall_boxes()
        from cmd_drake.planning.gcs import NoPathError, gcs_path, plan_through_regions
        accel = ACCEL_CAP * np.array([self.a_max, self.a_max, self.ddphi_max])
        failed, S, level, regrown, goal0 = None, None, 0, 0, goal
        oracle = (space.query or {}).get("oracle")   # the query's passability, if computed
        seen = np.zeros((0, 3))   # the colliding poses the cuts so far cut away
        while level < len(SLOWER):
            slower = SLOWER[level]
            limits = (self.v_max / slower, self.a_max / slower ** 2,
                      self.dphi_max / slower, self.ddphi_max / slower ** 2)
            try:
                certified = True
                S, info, path, regions, n = certified_plan(
                    regions, self.start, goal, checker, limits,
                    dict(v_max=self.v_max, dphi_max=self.dphi_max, graph=self.gcs_graph),
                    corridor_accel=accel,
                    graph=(edges, centres) if cuts == 0 and not regrown else None)
            except NoPathError as e:   # e.g. no corridor plan within the acceleration cap
                failed, cut = e, getattr(e, "regions", None)
                hit = np.reshape(getattr(e, "colliding", np.zeros((0, 3))), (-1, 3))
                if regrown and len(hit) and _repeats(hit, seen):
                    # the regions grown anew were cut where the plan before them collided:
                    # IRIS-ZO grew the same regions from the same seeds again (seen on a
                    # 5 m x 4 m map: four times the same pose, 8 s of CPU each), so
                    # growing again would not change the answer
                    regrown = REGROW
                seen = np.vstack([seen, hit])
                if (cut is not None and regrown < REGROW
                        and goal_equivalent(cut, self.start, self.goal) is None):
                    # the cuts split the regions where the path went: new regions across
                    # the cut along the oracle's path, then the same timing again
                    from cmd_drake.navigation.query import grow_for_query
                    regrown += 1
                    oracle = grow_for_query(self.occupancy_map(), cut, self.start, self.goal,
                                            params, self.settings(),
                                            oracle=oracle)["oracle"]   # computed once
                    found = goal_equivalent(cut, self.start, self.goal)
                    if found is not None:
                        regions, goal = cut, found
                        continue
                try:   # not certified: the plan through the regions as grown, taken only
                    # when its true leaning footprint stays clear (below)
                    path = gcs_path(space.regions, self.start, goal0, v_max=self.v_max,
                                    dphi_max=self.dphi_max, graph=self.gcs_graph)
                    S, info = plan_through_regions(space.regions, path, limits,
                                                   corridor_accel=accel)
                    n, certified = 0, False
                except NoPathError as e2:
                    failed = e2
                    level += 1
                    continue
            level += 1
            cuts += n
            ref = ReferenceTrajectory.from_flat(S, params, rate_hz=self.rate_hz,
                                                name="map_plan", waypoints=info["waypoints"],
                                                settle_s=self.settle_s)
            lean = float(np.max(np.abs(ref.states[:, 3])))
            c = float(np.min(clearance(ref.states[::25], walls, size)))
            if c > 0.0:
                break
        plan_s = time.process_time() - t0
        if S is None:
            raise failed
        if not c > 0.0:
            raise ScenarioError(f"reference.map: no path: the plan leans up to {lean:.3f} rad "
                                f"(lean_max {self.lean_max:g}) and its footprint then reaches "
                                f"an obstacle ({1e3 * c:.0f} mm), {SLOWER[-1]:g}x slower too; "
                                f"raise lean_max or margin")
        info.update(slowed=slower, region_cuts=cuts, certified=certified)
        info.update(planned_max_abs_lean_rad=lean, planned_min_clearance_m=c)
        info.update(gcs=path, plan_time_s=plan_s, regions_time_s=space.seconds,
                    regions_cached=space.cached, n_regions=len(space.regions),
                    regions_file=str(space.path) if space.path else None,
                    path_length_m=path_length(S), space=space)
        ref.planning = info
        return ref

    def check_query(self, space, params):
        """One-line `NoPathError` unless start and goal are in one connected
        component of the regions: the pose outside every region and why, or
        where the map blocks (the passability oracle's bottleneck), or where
        the regions stop along the oracle's path."""
        from cmd_drake.navigation.query import (
            goal_equivalent,
            outside_message,
            query_component,
        )
        from cmd_drake.planning.gcs import NoPathError
        omap, settings = self.occupancy_map(), self.settings()
        msg = outside_message(omap, space.regions, self.start, "start", params, settings)
        if msg is not None:
            raise NoPathError(msg)
        comps = self.region_graph(space)[2]
        if goal_equivalent(space.regions, self.start, self.goal, comps=comps) is not None:
            return
        msg = outside_message(omap, space.regions, self.goal, "goal", params, settings)
        if msg is not None:
            raise NoPathError(msg)
        s, g = query_component(space.regions, self.start, self.goal, comps=comps)
        oracle = (space.query or {}).get("oracle")
        ends = (f"no collision-free path from ({self.start[0]:g}, {self.start[1]:g}, "
                f"{self.start[2]:g}) to ({self.goal[0]:g}, {self.goal[1]:g}, {self.goal[2]:g})")
        if oracle is not None and oracle.verdict != "passable":
            raise NoPathError(f"{ends}: {oracle.reason.removeprefix('no collision-free path: ')}")
        if oracle is not None:
            from cmd_drake.navigation.query import where_regions_stop
            at = where_regions_stop([space.regions[k] for k in sorted(s)], oracle.path)
            raise NoPathError(f"{ends} through the {len(space.regions)} free-space regions "
                              f"(the limit is {settings.max_regions}), although the map has one: "
                              f"the start's regions stop at ({at[0]:.2f}, {at[1]:.2f}, "
                              f"{at[2]:.2f}) along it")
        raise NoPathError(f"{ends}: the free-space regions around them are not connected")

    # -- wiring-layer hooks ----------------------------------------------------------
    def draw(self, meshcat, params: CmdParameters | None = None):
        """Draw the map's boxes, the regions' outlines, the waypoints and the plan."""
        super().draw(meshcat, params)
        from pydrake.geometry import Rgba
        space = self.trajectory(params).planning["space"]
        for k, hull in enumerate(region_outlines(space.regions)):
            pts = np.vstack([hull, hull[:1]])
            xyz = np.vstack([pts.T, np.full(len(pts), 2e-3)])
            meshcat.SetLine(f"cmd/regions/r{k:03d}", xyz, 2.0, Rgba(0.2, 0.7, 0.3, 0.8))

    def summary_extras(self, times, states, params: CmdParameters | None = None) -> dict:
        """The walled reference's entries plus the plan's (time, length, regions)
        and ``success`` (collision free, upright by the lean limit, at the goal)."""
        out = super().summary_extras(times, states, params)
        info = self.trajectory(params).planning
        final = np.asarray(states[-1], dtype=float)
        goal_err = float(np.hypot(final[0] - self.goal[0], final[1] - self.goal[1]))
        out.update({"map": self.map, "start": [float(v) for v in self.start],
                    "goal": [float(v) for v in self.goal],
                    "plan_time_s": float(info["plan_time_s"]),
                    "regions_time_s": float(info["regions_time_s"]),
                    "regions_cached": bool(info["regions_cached"]),
                    "n_regions": int(info["n_regions"]),
                    "path_length_m": float(info["path_length_m"]),
                    "gcs_path_length_m": float(info["gcs"].length),
                    "gcs_graph": self.gcs_graph,
                    "gcs_graph_regions": int(info["gcs"].graph_regions),
                    "gcs_relaxation_gap": float(info["gcs"].relaxation_gap),
                    "plan_method": str(info["method"]),
                    "plan_slowed": float(info["slowed"]),
                    "plan_certified": bool(info["certified"]),
                    "plan_region_cuts": int(info["region_cuts"]),
                    "planned_max_abs_lean_rad": float(info["planned_max_abs_lean_rad"]),
                    "planned_min_clearance_m": float(info["planned_min_clearance_m"]),
                    "final_goal_error_m": goal_err,
                    "max_abs_phi_change_rad": float(np.ptp(np.asarray(states)[:, 2]))})
        out["success"] = bool(out.get("collision_free", False)) and goal_err < 0.05
        return out

    def write_outputs(self, result, directory) -> dict:
        """The tracking figures plus ``regions.png``, ``plan.json`` and ``plan.trj``."""
        from cmd_drake.fileio import write_atomically
        from cmd_drake.navigation.plots import plot_regions
        files = super().write_outputs(result, directory)
        d = Path(directory)
        ref = self.trajectory(result.scenario.plant)
        info = ref.planning
        plot_regions(self.occupancy_map(), region_outlines(info["space"].regions),
                     info["gcs"].vertices, ref.states, result, d / "regions.png")
        plan = {"map": self.map, "start": list(map(float, self.start)),
                "goal": list(map(float, self.goal)),
                "gcs_vertices": np.asarray(info["gcs"].vertices).tolist(),
                "gcs_durations_s": np.asarray(info["gcs"].durations).tolist(),
                "waypoints": [[w.t, w.x, w.y, w.phi] for w in info["waypoints"]],
                "durations_s": np.asarray(info["durations"]).tolist(),
                "plan_time_s": info["plan_time_s"], "regions_file": info["regions_file"]}
        write_atomically(d / "plan.json", json.dumps(plan, indent=1))
        ref.to_trj(d / "plan.trj")
        files.update(regions_png="regions.png", plan_json="plan.json", plan_trj="plan.trj")
        return files


#: The corridor plan's acceleration is kept within this many times ``a_max``
#: (x, y) and ``ddphi_max`` (phi), whatever the plan's slowing: its lean,
#: which follows the acceleration, stays bounded (a corridor program
#: infeasible within it is solved again slower).
ACCEL_CAP = 2.0
#: How many times `MapPlanReference` grows new regions where the cuts of
#: `certified_plan` split the regions, before it says there is no path.
REGROW = 4
#: Rounds of `certified_plan` (each cuts the regions at the colliding poses
#: of the plan and plans again).
CUT_ROUNDS = 40
#: Rate (Hz) at which `certified_plan` checks the flat outputs.
CERTIFY_RATE_HZ = 100.0


def certified_plan(regions, start, goal, checker, limits, gcs_options=None,
                   rounds: int = CUT_ROUNDS, rate_hz: float = CERTIFY_RATE_HZ,
                   corridor_accel=None, graph=None):
    """GCS and the flat plan through ``regions`` (`plan_through_regions`),
    checked pose by pose with the footprint checker the regions were grown
    for, the regions cut where it collides, until no pose collides.

    The flat outputs are sampled at ``rate_hz`` (5 mm and 0.015 rad apart at
    the default velocity limits) and each sample is asked of ``checker``
    (`cmd_drake.navigation.regions.make_checker`).  For each run of colliding
    samples, every region holding its middle sample ``q`` is cut by a
    separating hyperplane (`cut_region`): normal from the path's nearest
    collision-free point ``p`` in that region toward ``q``, through the last
    collision-free point of the segment from ``p`` to ``q`` (bisection), so
    the region keeps ``p`` and loses ``q`` and what lies beyond the plane.
    Then GCS and the flat plan are solved again on the cut regions (the
    counterexample-guided step of IRIS-ZO, here with the plan's own poses as
    the counterexamples: the regions are certified by samples, which miss
    thin colliding parts).

    ``corridor_accel`` bounds the corridor plan's acceleration
    (`plan_through_regions`).  ``graph``, ``(edges, centres)`` of ``regions``
    as given (`MapPlanReference.region_graph`), spares GCS recomputing them
    until a region is cut.

    Returns
    -------
    (S, info, path, regions, cuts)
        The flat outputs and their ``info`` (`plan_through_regions`), the GCS
        path, the regions as cut (a new list; the given one is unchanged) and
        the number of cuts made.

    Raises
    ------
    NoPathError
        GCS or the flat plan fail on the cut regions, a colliding pose cannot
        be cut away, or ``rounds`` rounds leave the plan colliding; its
        ``regions`` are the regions as cut (`MapPlanReference` grows new
        ones where the cuts split them and plans again, up to `REGROW` times).
    """
    from cmd_drake.planning.gcs import NoPathError, flat_samples, gcs_path, plan_through_regions
    regions, cuts, colliding = list(regions), 0, []
    for _ in range(int(rounds) + 1):
        try:
            known = {} if graph is None or cuts else dict(edges=graph[0], centres=graph[1])
            path = gcs_path(regions, start, goal, **(gcs_options or {}), **known)
            S, info = plan_through_regions(regions, path, limits, corridor_accel=corridor_accel)
        except NoPathError as e:
            e.regions = regions   # as cut so far (the caller may grow new ones across a cut)
            e.colliding = np.reshape(colliding, (-1, 3))   # the poses cut away
            raise
        _, Q = flat_samples(S, rate_hz)
        bad = ~np.asarray(checker.CheckConfigsCollisionFree(Q), dtype=bool)
        if not bad.any():
            return S, info, path, regions, cuts
        edges = np.flatnonzero(np.diff(np.r_[0, bad.astype(int), 0]))
        made = 0
        for a, b in zip(edges[::2], edges[1::2]):   # each run of colliding samples
            q = Q[(a + b - 1) // 2]
            colliding.append(q)
            for k, region in enumerate(regions):
                if region.PointInSet(q, 1e-9):
                    cut = cut_region(region, q, path.vertices, checker, (start, goal))
                    if cut is not None:
                        regions[k], made = cut, made + 1
        if not made:
            break
        cuts += made
    e = NoPathError(f"no path: the plan through the free-space regions still collides on "
                    f"{int(bad.sum())} of its {len(Q)} poses after {cuts} cuts of the regions")
    e.regions, e.colliding = regions, np.reshape(colliding, (-1, 3))
    raise e


def cut_region(region, q, vertices, checker, keep=(), steps: int = 12):
    """``region`` intersected with a half-space that excludes the colliding
    pose ``q`` (`certified_plan`), or None when no such cut keeps the poses of
    ``keep`` that the region holds.

    The kept side holds ``p``: the point of the polyline ``vertices`` nearest
    to ``q`` among its segments inside the region, when collision-free, else
    the region's Chebyshev centre.  The plane's normal is ``q - p``; it passes
    through the last collision-free point of the segment from ``p`` to ``q``
    (``steps`` bisections), or through ``p``'s side of ``q`` when ``p`` too
    collides."""
    from pydrake.geometry.optimization import HPolyhedron
    A, b = np.asarray(region.A()), np.asarray(region.b())
    q = np.asarray(q, dtype=float)
    V = np.asarray(vertices, dtype=float)
    best = None
    for u, w in zip(V[:-1], V[1:]):
        if not (region.PointInSet(u, 1e-7) and region.PointInSet(w, 1e-7)):
            continue
        d = w - u
        t = float(np.clip((q - u) @ d / max(d @ d, 1e-18), 0.0, 1.0))
        p = u + t * d
        if best is None or np.linalg.norm(q - p) < np.linalg.norm(q - best):
            best = p
    free = checker.CheckConfigCollisionFree
    if best is None or not free(best) or np.linalg.norm(q - best) < 1e-9:
        best = np.asarray(region.ChebyshevCenter(), dtype=float)
    n = q - best
    if np.linalg.norm(n) < 1e-9:
        return None
    n = n / np.linalg.norm(n)
    lo, hi = 0.0, 1.0
    if free(best):
        for _ in range(int(steps)):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if free(best + mid * (q - best)) else (lo, mid)
    else:
        lo = 0.5
    c = float(n @ (best + lo * (q - best)))
    for pose in keep:   # never cut away the start or the goal
        pose = np.asarray(pose, dtype=float)
        if region.PointInSet(pose, 1e-9):
            c = max(c, float(n @ pose) + 1e-6)
    if not c < float(n @ q):
        return None
    return HPolyhedron(np.vstack([A, n]), np.r_[b, c])


def region_outlines(regions) -> list:
    """The (x, y) shadow of each region: its vertices' convex hull, (k, 2) each."""
    from pydrake.geometry.optimization import VPolytope
    from scipy.spatial import ConvexHull, QhullError
    out = []
    for r in regions:
        V = np.asarray(VPolytope(r).vertices()).T[:, :2]
        try:
            out.append(V[ConvexHull(V).vertices])
        except QhullError:   # a degenerate shadow (a segment): its extreme points
            out.append(V[[np.argmin(V[:, 0]), np.argmax(V[:, 0])]])
    return out


def _repeats(poses, seen, tol: float = 1e-3) -> bool:
    """Whether every row of ``poses`` lies within ``tol`` (the norm in (x, y,
    phi)) of a row of ``seen``."""
    if not len(seen):
        return False
    d = np.linalg.norm(np.asarray(poses)[:, None, :] - np.asarray(seen)[None, :, :], axis=2)
    return bool(np.all(d.min(axis=1) <= tol))


def _components(n: int, edges) -> list:
    """Connected components (sets of indices) of the graph on ``n`` nodes with ``edges``."""
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in edges:
        a, b = root(i), root(j)
        if a != b:
            parent[a] = b
    out = {}
    for i in range(n):
        out.setdefault(root(i), set()).add(i)
    return list(out.values())
