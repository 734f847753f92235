"""Planned-trajectory references of thesis ch. 7: ``reference: {type: waypoints}``
(optimally smooth flat outputs through waypoints, 7.3-7.4, optionally with walls)
and ``reference: {type: trajectory}`` (a ``.trj`` file); their source is
`cmd_drake.systems.trajectory_reference.TrajectoryReference` (two Drake ``TrajectorySource`` s).

Both provide ``trajectory(params)`` (the `ReferenceTrajectory`, planned once
and cached) and the wiring-layer hooks of `cmd_drake.config.ReferenceConfig`:
``make_source``, ``planned``, ``draw`` (waypoints, planned path and walls in
Meshcat), ``summary_extras`` (clearance), ``write_outputs`` (thesis-style
tracking figures, Figs 7.16-7.19) and ``wall_boxes``.
"""

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import List

import numpy as np

from cmd_drake.config.registry import ReferenceConfigBase, register_reference
from cmd_drake.errors import ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.validation import check_rate, finite_number, finite_vector

__all__ = ["WaypointConfig", "WallConfig", "WaypointsReference", "TrajectoryFileReference"]

@dataclass
class WaypointConfig:
    """One waypoint of a ``waypoints`` reference: flat-output pose at time t.

    ``kind``: ``rest`` (all derivatives zero: the thesis' boundary waypoint),
    ``position`` (position only), ``yaw_rest`` (position only for x, y; the
    yaw held: its derivatives zero), or ``auto`` (default: ``rest`` for the
    first and last waypoint, ``position`` otherwise).
    """

    t: float = 0.0
    x: float = 0.0
    y: float = 0.0
    phi: float = 0.0
    kind: str = "auto"


WAYPOINT_KINDS = ("auto", "rest", "position", "yaw_rest")


def _validate_walls(where, walls):
    for i, w in enumerate(walls):
        if not isinstance(w, WallConfig):
            raise ScenarioError(f"{where}.walls[{i}]: must be a mapping of center, size")
        finite_vector(f"{where}.walls[{i}].center", w.center, 2)
        finite_vector(f"{where}.walls[{i}].size", w.size, 2)
        if min(w.size) <= 0:
            raise ScenarioError(f"{where}.walls[{i}].size: must be positive, got "
                                f"{list(w.size)}")
        finite_number(f"{where}.walls[{i}].height", w.height, positive=True)


@dataclass
class WallConfig:
    """An axis-aligned wall: ``center`` (x, y) and ``size`` (x, y extents) in m,
    drawn ``height`` m tall."""

    center: List[float] = field(default_factory=lambda: [0.0, 0.0])
    size: List[float] = field(default_factory=lambda: [0.1, 0.1])
    height: float = 0.3


TIMINGS = ("fixed", "optimize", "min_time")
SMOOTHING = ("closed_form", "recursive", "sos")


class TrajectoryReferenceBase(ReferenceConfigBase):
    """Shared behaviour of the trajectory references (caching, hooks)."""

    walls: list

    def _cache(self):
        c = self.__dict__.get("_trajectory_cache")
        if c is None:
            c = {}
            self.__dict__["_trajectory_cache"] = c
        return c

    def trajectory(self, params: CmdParameters | None = None):
        """The planned `ReferenceTrajectory` for the robot ``params`` (cached)."""
        params = params if params is not None else CmdParameters.prototype()
        key = params.to_yaml()
        cache = self._cache()
        if key not in cache:
            cache.clear()
            cache[key] = self._plan(params)
        return cache[key]

    def planned(self, params: CmdParameters | None = None):
        """The planned `ReferenceTrajectory` (the `ReferenceConfig` hook)."""
        return self.trajectory(params)

    def make_source(self, params: CmdParameters | None = None):
        """The reference source: `cmd_drake.systems.trajectory_reference.TrajectoryReference`."""
        from cmd_drake.systems.trajectory_reference import TrajectoryReference
        return TrajectoryReference(self.trajectory(params))

    def position(self, t, params: CmdParameters | None = None):
        """The planned position ``(x, y)`` at the times ``t`` (array, s): (len(t), 2)."""
        return self.trajectory(params).position(t)

    def state(self, t: float = math.inf, params: CmdParameters | None = None):
        """The planned state (8) at the time ``t`` (s; clamped: default the end)."""
        return self.trajectory(params).sample(t)[0][0]

    def wall_boxes(self):
        return [(list(w.center), list(w.size)) for w in self.walls]

    # -- wiring-layer hooks --------------------------------------------------------
    def draw(self, meshcat, params: CmdParameters | None = None):
        """Draw the waypoints and the planned path into ``meshcat`` (the walls are
        SceneGraph geometry: `cmd_drake.visualization.scene.scene_boxes`)."""
        from cmd_drake.visualization import meshcat_viz as viz
        ref = self.trajectory(params)
        viz.draw_planned_path(meshcat, ref.path_xy())
        if ref.waypoints:
            viz.draw_waypoints(meshcat, [[w.x, w.y] for w in ref.waypoints])

    def summary_extras(self, times, states, params: CmdParameters | None = None) -> dict:
        """Extra ``summary.json`` entries: the reference's size and feasibility
        and, with walls, the footprint clearance."""
        from cmd_drake.model.geometry import footprint_size
        from cmd_drake.planning.trajectory import clearance
        ref = self.trajectory(params)
        out = {"reference_duration_s": ref.duration,
               "reference_max_abs_tau_ff_Nm": float(np.max(np.abs(ref.tau))),
               "reference_max_abs_theta_p_rad": float(np.max(np.abs(ref.states[:, 3]))),
               "reference_max_abs_unactuated_residual_Nm":
                   float(np.max(np.abs(ref.unactuated_residual(params))))}
        if ref.waypoints:
            out["waypoints"] = [[w.t, w.x, w.y, w.phi] for w in ref.waypoints]
        if self.walls:
            size = footprint_size(params)
            c_run = clearance(states, self.wall_boxes(), size)
            c_plan = clearance(ref.states[::10], self.wall_boxes(), size)
            k = int(np.argmin(c_run))
            out.update({"min_clearance_m": float(c_run[k]),
                        "min_clearance_at_s": float(times[k]),
                        "planned_min_clearance_m": float(np.min(c_plan)),
                        "footprint_m": {"width": size[0], "depth": size[1], "height": size[2]},
                        "walls": [{"center": list(w.center), "size": list(w.size)}
                                  for w in self.walls],
                        "collision_free": bool(c_run[k] > 0)})
        return out

    def write_outputs(self, result, directory) -> dict:
        """Thesis-style figures: ``tracking.png`` (Figs 7.18-7.19) and
        ``top_view.png`` (Fig 7.16: the path, footprints and walls)."""
        from cmd_drake.visualization.tracking import plot_top_view, plot_tracking
        ref = self.trajectory(result.scenario.plant)
        d = Path(directory)
        plot_tracking(result, ref, d / "tracking.png")
        plot_top_view(result, ref, self.wall_boxes(), d / "top_view.png")
        return {"tracking_png": "tracking.png", "top_view_png": "top_view.png"}


@register_reference("waypoints")
@dataclass
class WaypointsReference(TrajectoryReferenceBase):
    """``type: waypoints``: a trajectory planned through flat-output waypoints.

    Fields: ``waypoints`` (at least 2, `WaypointConfig`, strictly increasing
    ``t``); ``derivative_to_optimize`` (k of 7.3.2, default 4); ``timing``:
    ``fixed`` (the waypoint times), ``optimize`` (segment durations by
    gradient descent on 7.3.16 at the same total time; yaw-held waypoints are
    then re-solved on those durations) or ``min_time`` (the two-stage scheme of
    7.4 with ``v_max``, ``a_max``, ``dphi_max``, ``ddphi_max``; needs
    `cmd_drake.planning.min_time`) with its second stage ``smooth``:
    ``closed_form`` (default), ``recursive`` or ``sos`` (velocity limits
    enforced); ``rate_hz`` of the sampled reference
    (1000); ``settle_s``: time at rest appended after the last waypoint;
    ``walls``: `WallConfig` list.
    """

    type: str = "waypoints"
    waypoints: List[WaypointConfig] = field(default_factory=list)
    derivative_to_optimize: int = field(default=4, metadata={"unit": "1 (derivative order)"})
    timing: str = "fixed"
    v_max: float = field(default=1.0, metadata={"unit": "m/s"})
    a_max: float = field(default=1.0, metadata={"unit": "m/s^2"})
    dphi_max: float = field(default=4.0, metadata={"unit": "rad/s"})
    ddphi_max: float = field(default=2.0, metadata={"unit": "rad/s^2"})
    smooth: str = "closed_form"
    rate_hz: float = 1000.0
    settle_s: float = 0.0
    walls: List[WallConfig] = field(default_factory=list)

    def validate(self, where="reference"):
        if len(self.waypoints) < 2:
            raise ScenarioError(f"{where}.waypoints: need at least 2, got {len(self.waypoints)}")
        for i, w in enumerate(self.waypoints):
            if not isinstance(w, WaypointConfig):
                raise ScenarioError(f"{where}.waypoints[{i}]: must be a mapping of t, x, y, phi, "
                                    f"kind")
            for name in ("t", "x", "y", "phi"):
                finite_number(f"{where}.waypoints[{i}].{name}", getattr(w, name))
            if w.kind not in WAYPOINT_KINDS:
                raise ScenarioError(f"{where}.waypoints[{i}].kind: must be one of "
                                    f"{', '.join(WAYPOINT_KINDS)}, got {w.kind!r}")
            if i and not w.t > self.waypoints[i - 1].t:
                raise ScenarioError(f"{where}.waypoints[{i}].t: must be greater than the "
                                    f"previous waypoint's ({self.waypoints[i - 1].t:g}), "
                                    f"got {w.t:g}")
        k = self.derivative_to_optimize
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= 6:
            raise ScenarioError(f"{where}.derivative_to_optimize: must be an integer in 1..6, "
                                f"got {k!r}")
        if self.timing not in TIMINGS:
            raise ScenarioError(f"{where}.timing: must be one of {', '.join(TIMINGS)}, "
                                f"got {self.timing!r}")
        if self.smooth not in SMOOTHING:
            raise ScenarioError(f"{where}.smooth: must be one of {', '.join(SMOOTHING)}, "
                                f"got {self.smooth!r}")
        for name in ("v_max", "a_max", "dphi_max", "ddphi_max"):
            finite_number(f"{where}.{name}", getattr(self, name), positive=True)
        check_rate(f"{where}.rate_hz", self.rate_hz)
        finite_number(f"{where}.settle_s", self.settle_s, nonnegative=True)
        _validate_walls(where, self.walls)

    def planning_waypoints(self):
        """The waypoints as `cmd_drake.planning.trajectory.Waypoint` s."""
        from cmd_drake.planning.trajectory import Waypoint
        n = len(self.waypoints)
        out = []
        for i, w in enumerate(self.waypoints):
            kind = w.kind if w.kind != "auto" else ("rest" if i in (0, n - 1) else "position")
            out.append(Waypoint(w.t, w.x, w.y, w.phi, at_rest=kind == "rest",
                                yaw_at_rest=kind == "yaw_rest"))
        return out

    def _plan(self, params):
        """The plan, kept on disk (`cmd_drake.disk_cache`): the same waypoints,
        options, robot and planning code give the same plan.  (A ``min_time``
        plan, whose second stage keeps Drake polynomials that do not pickle,
        is computed every time.)"""
        from cmd_drake.disk_cache import memoize, source_digest
        code = source_digest("cmd_drake.planning", "cmd_drake.model", "cmd_drake.params",
                             "cmd_drake.config.trajectories")
        return memoize("plan", (repr(self), params.to_yaml()), lambda: self._plan_now(params),
                       code=code)[0]

    def _plan_now(self, params):
        from cmd_drake.planning.trajectory import ReferenceTrajectory, plan_waypoints
        wps = self.planning_waypoints()
        S, info = plan_waypoints(wps, self.derivative_to_optimize, timing=self.timing,
                                 limits=(self.v_max, self.a_max, self.dphi_max, self.ddphi_max),
                                 smooth=self.smooth)
        ref = ReferenceTrajectory.from_flat(S, params, rate_hz=self.rate_hz, name="waypoints",
                                            waypoints=info["waypoints"], settle_s=self.settle_s)
        ref.planning = info
        return ref


@register_reference("trajectory")
@dataclass
class TrajectoryFileReference(TrajectoryReferenceBase):
    """``type: trajectory``: track a ``.trj`` file (`cmd_drake.planning.trajectory.load_trj`).

    ``file``: the path; a relative path written in a scenario file is taken
    from that file's folder (`cmd_drake.scenario.load_scenario`), otherwise
    (``--set``, a config made in code) from the current directory.
    ``settle_s``: time at rest
    appended after the file's last sample (the reference holds it anyway).
    ``walls``: optional, as for ``waypoints``.
    """

    type: str = "trajectory"
    file: str = ""
    settle_s: float = 0.0
    walls: List[WallConfig] = field(default_factory=list)

    def validate(self, where="reference"):
        if not isinstance(self.file, str) or not self.file.strip():
            raise ScenarioError(f"{where}.file: must name a .trj file, got {self.file!r}")
        finite_number(f"{where}.settle_s", self.settle_s, nonnegative=True)
        _validate_walls(where, self.walls)

    def path(self) -> Path:
        """The file's path (``~`` expanded; a relative path left here is
        relative to the current directory)."""
        return Path(self.file).expanduser()

    def _plan(self, params):
        from cmd_drake.planning.trajectory import load_trj
        return load_trj(self.path(), n_w=params.n_w).with_settle(self.settle_s)
