"""Meshcat rendering of a CMD: body, wheels with rollers, lean, yaw and path.

The runs (`cmd_drake.runner`, ``--meshcat``, the replays) draw the robot and
the walls on SceneGraph with Drake's ``MeshcatVisualizer`` from the model file
(`cmd_drake.visualization.scene.add_scene_visualizer`); there this module's visualizer
draws the trail only (``robot=False``), and `frame_camera` points the camera.
The hand-written robot below stays for standalone use and its tests.

`CmdMeshcatVisualizer` is a Drake LeafSystem that reads the plant's ``state``
(8) and ``wheel_angles`` (n_w) and draws the robot with Drake's own
`pydrake.geometry.Meshcat` API (``SetObject`` once, ``SetTransform`` of
``n_w + 2`` frames and one short ``SetLine`` per publish).

Scene tree (under ``prefix``, default ``"cmd"``)
------------------------------------------------
``yaw``
    The yaw frame b: translation ``(x, y, 0)``, rotation ``R_z(phi)``.
``yaw/body``
    The pendulum: origin on the wheel axis (height ``r_w``), rotation
    ``R_x(theta_p)``.  A point ``(0, 0, h)`` of the body is then at
    ``(0, -h sin theta_p, h cos theta_p)`` in b, so a positive ``theta_p``
    moves the CoM toward body -y, as in the model (`CmdModel`,
    docs/api/guide/conventions.md).  Children: the body box, the axle, a strut and a CoM
    marker (a disk through the box at height ``h_p``).
``yaw/wheel_i``
    Wheel i at ``(l_i, 0, r_w)`` in b, rotated by its wheel angle
    ``R_x(theta_i)`` (theta_i is relative to the yaw frame, not the body).
    Children: a hub, ``N_ROLLERS`` rollers of radius ``r_r`` whose axes are
    tangent to the rim at ``alpha_i`` from the wheel axis (so at the contact
    point the roller axis is ``(cos alpha_i, sin alpha_i, 0)`` in b, the
    no-slip direction of (3.1.5)), one red roller, and a white bar across the
    hub faces so that spinning is visible.  Rollers of wheels with
    ``alpha_i > 0`` are orange, with ``alpha_i < 0`` teal.
``trail/seg_k``
    The travelled path ``(x, y)`` on the ground, as consecutive line chunks
    of at most `TRAIL_CHUNK` points.

Dimensions
----------
The drawn sizes are those of `cmd_drake.model.geometry.body_dimensions` (the
inertia cuboid of 4.4.8 widened to span the wheels, which the model file uses
too).  The body box sits just above the wheels, joined to the axle by a strut
in the widest gap between wheels, so no wheel is hidden.  This is an
illustration only: the dynamics never use these sizes.

Recording
---------
Transforms are sent with ``time_in_recording = t``, so a Meshcat recording
(`start_recording` ... `finish_recording`) captures the motion, and
`save_replay_html` writes ``Meshcat.StaticHtml()``, which embeds the scene
tree *and* the published animation (drake#16142), as a standalone replay.
Meshcat animations cannot record ``SetObject``/``SetLine``, so the trail is
replayed by key-framing each chunk's ``visible`` property directly in the
animation (hidden at frame 0, shown from the frame of its newest point), so
in the replay the trail lags the robot by at most ``TRAIL_CHUNK - 1``
publishes (0.17 s at 30 Hz); the live view is never delayed.  The runner's
sequence is ``start_recording`` -> simulate -> ``finish_recording`` ->
``save_replay_html``.  A publish's cost is in benchmarks/BENCHMARKS.md
("Costs once quoted in docstrings").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem

from cmd_drake.errors import ScenarioError
from cmd_drake.fileio import write_atomically
from cmd_drake.model.geometry import body_dimensions, cylinder_pose, roller_poses
from cmd_drake.params import CmdParameters

TRAIL_CHUNK = 6  # points per trail line object (consecutive chunks share one point)
TRAIL_MIN_SPACING = 1e-3  # m; samples closer than this to the last one are skipped
TRAIL_HEIGHT = 1e-3  # m above the ground, to avoid z-fighting with the grid

BODY_RGBA = Rgba(0.20, 0.40, 0.85, 1.0)
AXLE_RGBA = Rgba(0.35, 0.35, 0.38, 1.0)
HUB_RGBA = Rgba(0.18, 0.18, 0.20, 1.0)
ROLLER_POS_RGBA = Rgba(0.95, 0.55, 0.10, 1.0)  # alpha_i > 0
ROLLER_NEG_RGBA = Rgba(0.10, 0.65, 0.70, 1.0)  # alpha_i < 0
MARKER_RGBA = Rgba(0.90, 0.10, 0.10, 1.0)
STRIPE_RGBA = Rgba(0.97, 0.97, 0.97, 1.0)
COM_RGBA = Rgba(1.00, 0.85, 0.10, 1.0)
TRAIL_RGBA = Rgba(0.85, 0.10, 0.10, 1.0)
PLAN_RGBA = Rgba(0.10, 0.35, 0.95, 1.0)
WAYPOINT_RGBA = Rgba(0.10, 0.75, 0.25, 1.0)
WALL_RGBA = Rgba(0.55, 0.50, 0.45, 1.0)


# ---------------------------------------------------------------------------
# geometry (pure functions of the parameters and the state)
# ---------------------------------------------------------------------------
def robot_poses(params: CmdParameters, x, wheel_angles=None):
    """World poses of the drawn frames for state ``x`` (8) and wheel angles.

    ``wheel_angles=None`` draws every wheel at angle 0.

    Returns
    -------
    (X_WB, X_BP, [X_BW_i])
        The yaw frame in world, the pendulum (origin on the wheel axis) in
        the yaw frame, and each wheel in the yaw frame.
    """
    r_w = params.r_w
    X_WB = RigidTransform(RotationMatrix.MakeZRotation(float(x[2])), [float(x[0]), float(x[1]), 0.0])
    X_BP = RigidTransform(RotationMatrix.MakeXRotation(float(x[3])), [0.0, 0.0, r_w])
    if wheel_angles is None:
        X_BW = [RigidTransform([float(l_i), 0.0, r_w]) for l_i in params.l]
    else:
        X_BW = [RigidTransform(RotationMatrix.MakeXRotation(float(a)), [float(l_i), 0.0, r_w])
                for l_i, a in zip(params.l, wheel_angles)]
    return X_WB, X_BP, X_BW


def _draw_robot_geometry(meshcat: Meshcat, params: CmdParameters, prefix: str) -> None:
    """``SetObject`` every static piece of the robot once (see module docstring)."""
    dims = body_dimensions(params)
    r_w, r_r, t_w = params.r_w, params.r_r, dims["wheel_width"]
    W, D, H, z0 = dims["width"], dims["depth"], dims["height"], dims["bottom"]
    l = np.asarray(params.l, dtype=float)
    body = f"{prefix}/yaw/body"
    # Pendulum body: a box above the wheels, an axle and a strut.
    meshcat.SetObject(f"{body}/box", Box(W, D, H), BODY_RGBA)
    meshcat.SetTransform(f"{body}/box", RigidTransform([0.0, 0.0, z0 + 0.5 * H]))
    meshcat.SetObject(f"{body}/axle", Cylinder(0.3 * r_w, W), AXLE_RGBA)
    meshcat.SetTransform(f"{body}/axle", cylinder_pose([1, 0, 0], [0, 0, 0]))
    ls = np.sort(l)
    gaps = np.diff(ls)
    k = int(np.argmax(gaps))
    strut_w = max(0.6 * (gaps[k] - t_w), 0.1 * t_w)
    strut_x = 0.5 * (ls[k] + ls[k + 1])
    meshcat.SetObject(f"{body}/strut", Box(strut_w, 0.5 * D, z0 + 0.01), AXLE_RGBA)
    meshcat.SetTransform(f"{body}/strut", RigidTransform([strut_x, 0.0, 0.5 * (z0 + 0.01)]))
    # CoM marker: a disk through the body at (0, 0, h_p), visible on both faces.
    meshcat.SetObject(f"{body}/com", Cylinder(0.35 * r_w, D * 1.04), COM_RGBA)
    meshcat.SetTransform(f"{body}/com", cylinder_pose([0, 1, 0], [0, 0, params.h_p]))
    # Wheels: hub, rollers (tangent to the rim at alpha_i), marker roller, bar.
    hub_r = r_w - 1.6 * r_r
    for i in range(params.n_w):
        wheel = f"{prefix}/yaw/wheel_{i}"
        meshcat.SetObject(f"{wheel}/hub", Cylinder(hub_r, 0.85 * t_w), HUB_RGBA)
        meshcat.SetTransform(f"{wheel}/hub", cylinder_pose([1, 0, 0], [0, 0, 0]))
        meshcat.SetObject(f"{wheel}/bar", Box(0.9 * t_w, 0.25 * hub_r, 1.9 * hub_r), STRIPE_RGBA)
        alpha = float(params.alpha[i])
        rgba = ROLLER_POS_RGBA if alpha > 0 else ROLLER_NEG_RGBA
        length = min(0.95 * t_w / abs(math.cos(alpha)), 2.5 * t_w)
        for j, X in enumerate(roller_poses(params, i)):
            path = f"{wheel}/roller_{j}"
            meshcat.SetObject(path, Cylinder(r_r, length), MARKER_RGBA if j == 0 else rgba)
            meshcat.SetTransform(path, X)


# ---------------------------------------------------------------------------
# the visualizer system
# ---------------------------------------------------------------------------
class CmdMeshcatVisualizer(LeafSystem):
    """Draws a CMD in Meshcat from the plant's ``state`` and ``wheel_angles``.

    Parameters
    ----------
    meshcat : pydrake.geometry.Meshcat
        The (one per process) Meshcat instance.
    params : CmdParameters
        Robot parameters (sizes, wheel layout, roller angles).
    publish_period : float
        Period of the drawing publish event (s).
    path_points : int
        Most trail points kept; older trail chunks are hidden (live and in
        the recording) once more than this many points have been drawn.
    prefix : str
        Meshcat path of the robot.
    camera : bool
        At the first initialization, point Meshcat's camera at the robot's
        initial position with `look_at` (later runs keep the camera).
    robot : bool
        Draw the robot (hand-written transforms, used by the standalone
        tests); ``False`` draws the trail only: the runs draw the robot on
        SceneGraph (`cmd_drake.visualization.scene.add_scene_visualizer`).

    Ports
    -----
    input ``state`` (8)
        ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
    input ``wheel_angles`` (n_w)
        Wheel angles relative to the yaw frame; may be left unconnected (the
        wheels are then drawn at angle 0).

    Drawing happens in a periodic publish event, a forced publish event and
    an initialization publish event (which also clears the trail, so a
    visualizer can be reused for several simulations).  Per publish the work
    is ``n_w + 2`` ``SetTransform`` calls and at most one ``SetLine`` of at
    most `TRAIL_CHUNK` points.
    """

    def __init__(self, meshcat: Meshcat, params: CmdParameters, publish_period: float = 1 / 30,
                 path_points: int = 2000, prefix: str = "cmd", camera: bool = True,
                 robot: bool = True):
        LeafSystem.__init__(self)
        if not (publish_period > 0 and math.isfinite(publish_period)):
            raise ScenarioError(f"publish_period: must be positive and finite, got {publish_period!r}")
        if int(path_points) < 2:
            raise ScenarioError(f"path_points: must be at least 2, got {path_points!r}")
        self._meshcat = meshcat
        self.params = params
        self.prefix = prefix.rstrip("/")
        self.publish_period = float(publish_period)
        self.path_points = int(path_points)
        n = params.n_w
        self._state_port = self.DeclareVectorInputPort("state", 8)
        self._wheel_port = self.DeclareVectorInputPort("wheel_angles", n)
        self.DeclarePeriodicPublishEvent(self.publish_period, 0.0, self._on_publish)
        self.DeclareForcedPublishEvent(self._on_publish)
        self.DeclareInitializationPublishEvent(self._on_initialize)
        # Precomputed paths and constant parts of the poses.
        self._yaw_path = f"{self.prefix}/yaw"
        self._body_path = f"{self.prefix}/yaw/body"
        self._wheel_paths = [f"{self.prefix}/yaw/wheel_{i}" for i in range(n)]
        self._trail_path = f"{self.prefix}/trail"
        self._aim_camera = bool(camera)
        self._robot = bool(robot)
        if self._robot:
            _draw_robot_geometry(meshcat, params, self.prefix)
        self._reset_trail()

    # -- ports -------------------------------------------------------------
    def get_state_input_port(self):
        return self._state_port

    def get_wheel_angles_input_port(self):
        return self._wheel_port

    # -- trail bookkeeping (plain Python state: a visualizer has side effects only)
    def _reset_trail(self):
        self._chunk = []  # [x, y] of the open chunk
        self._chunk_index = 0
        self._chunk_frame = None  # animation frame of the open chunk's newest key
        self._chunk_sizes = []  # (path, n_points) of chunks still visible
        self._n_points = 0
        self._last_t = -math.inf

    def _chunk_path(self, k):
        return f"{self._trail_path}/seg_{k:05d}"

    def _on_initialize(self, context):
        self._meshcat.Delete(self._trail_path)
        if self._robot and not self._meshcat.HasPath(f"{self._body_path}/box"):
            _draw_robot_geometry(self._meshcat, self.params, self.prefix)
        self._reset_trail()
        if self._aim_camera:
            x = self._state_port.Eval(context)
            look_at(self._meshcat, (float(x[0]), float(x[1]), 0.15))
            self._aim_camera = False
        return self._on_publish(context)

    def _on_publish(self, context):
        t = context.get_time()
        x = self._state_port.Eval(context)
        meshcat = self._meshcat
        if t < self._last_t:  # a new simulation reusing this context's system
            meshcat.Delete(self._trail_path)
            self._reset_trail()
        self._last_t = t
        if self._robot:
            th = self._wheel_port.Eval(context) if self._wheel_port.HasValue(context) else None
            X_WB, X_BP, X_BW = robot_poses(self.params, x, th)
            meshcat.SetTransform(self._yaw_path, X_WB, t)
            meshcat.SetTransform(self._body_path, X_BP, t)
            for path, X in zip(self._wheel_paths, X_BW):
                meshcat.SetTransform(path, X, t)
        self._extend_trail(float(x[0]), float(x[1]), t)
        meshcat.SetSimulationTime(t)
        return EventStatus.Succeeded()

    def _extend_trail(self, px, py, t):
        chunk = self._chunk
        if chunk and math.hypot(px - chunk[-1][0], py - chunk[-1][1]) < TRAIL_MIN_SPACING:
            return
        meshcat = self._meshcat
        if len(chunk) >= TRAIL_CHUNK:  # close the chunk; the next one starts at its end
            self._chunk_sizes.append((self._chunk_path(self._chunk_index), len(chunk)))
            self._chunk_index += 1
            self._chunk = chunk = [chunk[-1]]
            self._chunk_frame = None
        chunk.append((px, py))
        self._n_points += 1
        path = self._chunk_path(self._chunk_index)
        if len(chunk) >= 2:
            pts = np.empty((3, len(chunk)))
            pts[:2] = np.asarray(chunk).T
            pts[2] = TRAIL_HEIGHT
            meshcat.SetLine(path, pts, 3.0, TRAIL_RGBA)
            # Replay: hidden until the frame of its newest point.  Written into
            # the animation only, so the live view is never toggled.
            anim = meshcat.get_mutable_recording()
            if t >= anim.start_time():
                frame = anim.frame(t)
                if self._chunk_frame is None:
                    anim.SetProperty(0, path, "visible", False)
                elif self._chunk_frame != frame:
                    anim.SetProperty(self._chunk_frame, path, "visible", False)
                anim.SetProperty(frame, path, "visible", True)
                self._chunk_frame = frame
        # Keep at most path_points points: hide the oldest chunks.
        while self._chunk_sizes and self._n_points > self.path_points:
            old, n_old = self._chunk_sizes.pop(0)
            meshcat.SetProperty(old, "visible", False, t)
            self._n_points -= n_old - 1


def add_cmd_visualizer(builder, plant, meshcat: Meshcat, params: CmdParameters | None = None,
                       publish_period: float = 1 / 30, **kwargs) -> CmdMeshcatVisualizer:
    """Add a `CmdMeshcatVisualizer` to ``builder`` and wire it to ``plant``.

    Connects the plant's ``state`` output and, when the plant has one, its
    ``wheel_angles`` output.  ``params`` defaults to ``plant.params``; extra
    keyword arguments (``path_points``, ``prefix``) go to the visualizer.
    """
    params = params if params is not None else plant.params
    viz = builder.AddSystem(CmdMeshcatVisualizer(meshcat, params, publish_period, **kwargs))
    viz.set_name("cmd_meshcat_visualizer")
    builder.Connect(plant.GetOutputPort("state"), viz.get_state_input_port())
    if plant.HasOutputPort("wheel_angles"):
        builder.Connect(plant.GetOutputPort("wheel_angles"), viz.get_wheel_angles_input_port())
    return viz


# ---------------------------------------------------------------------------
# static extras
# ---------------------------------------------------------------------------
def _points(points, name, min_cols=2) -> np.ndarray:
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name}: must be a list of (x, y) or (x, y, z) points") from None
    if p.ndim == 1 and p.size in (2, 3):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] not in (2, 3) or p.shape[0] < 1:
        raise ScenarioError(f"{name}: must be an (N, 2) or (N, 3) array of points, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ScenarioError(f"{name}: points must be finite")
    return p


def draw_waypoints(meshcat: Meshcat, points_xyz_or_xy, prefix: str = "cmd/waypoints",
                   rgba: Rgba | None = None, radius: float = 0.02) -> None:
    """Draw waypoints as spheres (xy points rest on the ground, z = radius).

    Replaces whatever was drawn at ``prefix`` before.
    """
    p = _points(points_xyz_or_xy, "waypoints")
    if not radius > 0:
        raise ScenarioError(f"radius: must be positive, got {radius!r}")
    meshcat.Delete(prefix)
    rgba = rgba or WAYPOINT_RGBA
    for k, q in enumerate(p):
        z = q[2] if q.size == 3 else radius
        path = f"{prefix}/wp_{k:04d}"
        meshcat.SetObject(path, Sphere(radius), rgba)
        meshcat.SetTransform(path, RigidTransform([q[0], q[1], z]))


def draw_planned_path(meshcat: Meshcat, xy_points, prefix: str = "cmd/plan",
                      rgba: Rgba | None = None, line_width: float = 2.0) -> None:
    """Draw a planned (x, y) path as a line just above the ground."""
    p = _points(xy_points, "xy_points")
    if p.shape[0] < 2:
        raise ScenarioError("xy_points: a path needs at least 2 points")
    pts = np.empty((3, p.shape[0]))
    pts[:2] = p[:, :2].T
    pts[2] = 2.0 * TRAIL_HEIGHT
    meshcat.SetLine(prefix, pts, line_width, rgba or PLAN_RGBA)


def draw_walls(meshcat: Meshcat, boxes, prefix: str = "cmd/walls", rgba: Rgba | None = None) -> None:
    """Draw axis-aligned boxes, each ``(center_xyz, size_xyz)`` (m)."""
    meshcat.Delete(prefix)
    for k, box in enumerate(boxes):
        try:
            center, size = (np.asarray(v, dtype=float).reshape(3) for v in box)
        except (TypeError, ValueError):
            raise ScenarioError(f"walls[{k}]: must be (center_xyz, size_xyz)") from None
        if not (np.all(np.isfinite(center)) and np.all(size > 0)):
            raise ScenarioError(f"walls[{k}]: center must be finite and size positive")
        path = f"{prefix}/wall_{k:03d}"
        meshcat.SetObject(path, Box(*size), rgba or WALL_RGBA)
        meshcat.SetTransform(path, RigidTransform(center))


def look_at(meshcat: Meshcat, target_xyz=(0.0, 0.0, 0.15), offset_xyz=(1.1, -1.3, 0.75)) -> None:
    """Place the camera at ``target + offset`` looking at ``target`` (world, z up)."""
    target = np.asarray(target_xyz, dtype=float)
    meshcat.SetCameraPose(target + np.asarray(offset_xyz, dtype=float), target)


def frame_camera(meshcat: Meshcat, xy_points, height: float = 0.12,
                 direction=(0.55, -0.75, 0.5), min_span: float = 0.5) -> tuple:
    """Point the camera so the whole run is in view, the robot large.

    The target is the centre of the bounding box of ``xy_points`` (the run's
    or the plan's path, at ``height``); the camera looks at it from
    ``direction`` at distance ``0.9 s + 0.45`` m, with ``s`` the box's larger
    side (at least ``min_span``): Meshcat's default camera has a 75 degree
    vertical field of view, so a span ``s`` fills at most ``s / (2 D tan 37.5)``
    of the picture (about 0.75 for large runs, and the 0.33 m robot about a
    quarter of it for a run in place).

    Returns
    -------
    (camera_xyz, target_xyz)
    """
    p = _points(xy_points, "xy_points")[:, :2]
    lo, hi = p.min(axis=0), p.max(axis=0)
    span = max(float(np.max(hi - lo)), float(min_span))
    target = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), float(height)])
    d = np.asarray(direction, dtype=float)
    camera = target + (0.9 * span + 0.45) * d / np.linalg.norm(d)
    meshcat.SetCameraPose(camera, target)
    return camera, target


# ---------------------------------------------------------------------------
# recording and the standalone replay
# ---------------------------------------------------------------------------
def start_recording(meshcat: Meshcat, fps: float = 30, set_visualizations_while_recording: bool = True):
    """Start a fresh Meshcat recording (any earlier recording is deleted).

    Call before simulating; then `finish_recording` and `save_replay_html`.
    """
    if not (fps > 0 and math.isfinite(fps)):
        raise ScenarioError(f"fps: must be positive and finite, got {fps!r}")
    meshcat.DeleteRecording()
    meshcat.StartRecording(frames_per_second=float(fps),
                           set_visualizations_while_recording=set_visualizations_while_recording)


def finish_recording(meshcat: Meshcat, loop: bool = False) -> None:
    """Stop recording and publish it as the scene's animation (autoplay).

    With ``loop=False`` the replay plays once and holds its last frame.
    """
    meshcat.StopRecording()
    anim = meshcat.get_mutable_recording()
    anim.set_autoplay(True)
    if loop:
        anim.set_loop_mode(anim.LoopMode.kLoopRepeat)
    else:
        anim.set_loop_mode(anim.LoopMode.kLoopOnce)
        anim.set_clamp_when_finished(True)
    meshcat.PublishRecording()


def save_replay_html(meshcat: Meshcat, path) -> Path:
    """Write ``meshcat.StaticHtml()`` (scene and published animation) to ``path``.

    The file is written atomically (a temporary file in the same directory,
    then ``os.replace``); missing parent directories are created.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomically(path, meshcat.StaticHtml(), encoding="utf-8")
