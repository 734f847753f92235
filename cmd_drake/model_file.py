"""The CMD as a model file: SDFormat generated from `CmdParameters` (pure text).

`cmd_sdf` returns an SDFormat 1.9 description of the robot that Drake's
`pydrake.multibody.parsing.Parser` loads into a `MultibodyPlant`:

``yaw`` (link)
    The yaw frame b on the ground, moved by the ``planar`` joint (Drake's
    ``drake:joint type="planar"``: positions ``(x, y, phi)``, the pose of the
    model's first three state entries).  It carries the collision box
    ``footprint``: the pendulum's bounding cuboid of `cmd_drake.model.geometry.footprint_size`
    (0.334 x 0.109 m for the prototype), grown by ``margin`` on every side and
    by ``h sin(lean_max)`` across the wheel axis (the ground projection of a
    box leaning by up to ``lean_max``, `cmd_drake.model.geometry.footprint_polygon`).  This box is what
    a `SceneGraphCollisionChecker` tests against the obstacles.
``body`` (link)
    The pendulum, on the revolute joint ``lean`` about the wheel axis (body
    x) at height ``r_w``: visual box, axle and CoM marker of `cmd_drake.model.geometry.body_dimensions`
    (4.4.8), collision box of the drawn size, mass ``m_p`` at height ``h_p``
    with ``I_pbx, I_pby, I_pbz``.
``wheel_i`` (links)
    Wheel i at ``(l_i, 0, r_w)`` on the revolute joint ``spin_i`` (axis body
    x): hub and the rollers of `cmd_drake.model.geometry.roller_poses` as visual geometry (their axes at
    ``alpha_i`` from the wheel axis), a cylinder of radius ``r_w`` as
    collision geometry, mass ``m_w`` with ``I_wx, I_wyz``.

``joints="fixed"`` welds the lean and the wheels (a 3-dof model for planning
in ``(x, y, phi)``); ``joints="revolute"`` (default) leaves them movable for
drawing.  `obstacles_sdf` describes axis-aligned boxes welded to the world (one height,
for the collision checker), `boxes_sdf` boxes of their own heights (the walls
drawn by `cmd_drake.visualization.scene.add_scene_visualizer`).
The dynamics never use this file: they stay in `cmd_drake.model` and `CmdPlant`.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import escape

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.params import CmdParameters

__all__ = ["MODEL_NAME", "add_cmd_model", "boxes_sdf", "cmd_sdf", "footprint_box", "obstacles_sdf"]

MODEL_NAME = "cmd"

_RGBA = {"body": "0.20 0.40 0.85 1", "axle": "0.35 0.35 0.38 1", "hub": "0.18 0.18 0.20 1",
         "roller_pos": "0.95 0.55 0.10 1", "roller_neg": "0.10 0.65 0.70 1",
         "marker": "0.90 0.10 0.10 1", "com": "1.00 0.85 0.10 1",
         "footprint": "0.9 0.2 0.2 0.15", "wall": "0.55 0.50 0.45 1"}


def _f(v) -> str:
    return " ".join(f"{float(a):.9g}" for a in np.atleast_1d(v))


def _pose(X=None, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> str:
    if X is not None:
        from pydrake.math import RollPitchYaw
        xyz = X.translation()
        rpy = RollPitchYaw(X.rotation()).vector()
    return f"<pose>{_f(xyz)} {_f(rpy)}</pose>"


def _material(rgba: str) -> str:
    return f"<material><diffuse>{rgba}</diffuse><ambient>{rgba}</ambient></material>"


def _box(size) -> str:
    return f"<geometry><box><size>{_f(size)}</size></box></geometry>"


def _cylinder(radius, length) -> str:
    return (f"<geometry><cylinder><radius>{float(radius):.9g}</radius>"
            f"<length>{float(length):.9g}</length></cylinder></geometry>")


def _visual(name, geometry, pose, rgba) -> str:
    return f'<visual name="{name}">{pose}{geometry}{_material(rgba)}</visual>'


def _collision(name, geometry, pose) -> str:
    return f'<collision name="{name}">{pose}{geometry}</collision>'


def _inertial(mass, ixx, iyy, izz, xyz=(0.0, 0.0, 0.0)) -> str:
    return (f"<inertial>{_pose(xyz=xyz)}<mass>{float(mass):.9g}</mass><inertia>"
            f"<ixx>{ixx:.9g}</ixx><ixy>0</ixy><ixz>0</ixz><iyy>{iyy:.9g}</iyy><iyz>0</iyz>"
            f"<izz>{izz:.9g}</izz></inertia></inertial>")


_Y_AXIS = (0.0, 1.0, 0.0)
_ALONG_X = (0.0, math.pi / 2, 0.0)  # rpy turning a cylinder's z axis onto x
_ALONG_Y = (math.pi / 2, 0.0, 0.0)  # ... onto y


def footprint_box(params: CmdParameters, margin: float = 0.0, lean_max: float = 0.0):
    """``(width, depth, height)`` (m) of the collision box ``footprint``.

    The bounding cuboid of `cmd_drake.model.geometry.footprint_size`
    (width along the wheel axis), grown by ``margin`` on each side and, across
    the wheel axis, by ``h sin(lean_max)`` on each side (a lean of up to
    ``lean_max`` moves the top of the box that far, `footprint_polygon`).
    """
    from cmd_drake.model.geometry import footprint_size
    if not (math.isfinite(margin) and margin >= 0):
        raise ScenarioError(f"margin: must be a non-negative number, got {margin!r}")
    if not (math.isfinite(lean_max) and 0 <= lean_max < math.pi / 2):
        raise ScenarioError(f"lean_max: must be in [0, pi/2) rad, got {lean_max!r}")
    w, d, h = footprint_size(params)
    grow = h * math.sin(lean_max)
    return w + 2 * margin, d + 2 * (margin + grow), h


def cmd_sdf(params: CmdParameters | None = None, *, joints: str = "revolute",
            margin: float = 0.0, lean_max: float = 0.0, name: str = MODEL_NAME,
            footprint_only: bool = False) -> str:
    """SDFormat text of the CMD (see the module docstring).

    Parameters
    ----------
    params : CmdParameters, optional
        The robot (default: the prototype).
    joints : {"revolute", "fixed"}
        The lean and wheel joints movable (drawing) or welded (planning).
    margin, lean_max : float
        Growth of the ``footprint`` collision box (`footprint_box`).
    name : str
        The model's name.
    footprint_only : bool
        Leave out the body's and the wheels' collision shapes wherever the
        ``footprint`` box covers their ground projection (`_covered`): among
        obstacles that stand on the ground (prisms from the floor up,
        `obstacles_sdf`), such a shape can only touch an obstacle where the
        footprint does, so a collision check answers the same with fewer
        geometries (about half the time of a check on a generated map).

    Returns
    -------
    str
        The SDFormat document.
    """
    from cmd_drake.model.geometry import body_dimensions, roller_poses
    params = params if params is not None else CmdParameters.prototype()
    if joints not in ("revolute", "fixed"):
        raise ScenarioError(f"joints: must be revolute or fixed, got {joints!r}")
    dims = body_dimensions(params)
    r_w, r_r, t_w = params.r_w, params.r_r, dims["wheel_width"]
    W, D, H, z0 = dims["width"], dims["depth"], dims["height"], dims["bottom"]
    fw, fd, fh = footprint_box(params, margin, lean_max)
    out = [f'<?xml version="1.0"?>\n<sdf version="1.9">\n<model name="{escape(name)}">']
    # the yaw frame: no mass of its own (a tiny one keeps the tree well defined)
    out.append('<link name="yaw">' + _inertial(1e-6, 1e-9, 1e-9, 1e-9)
               + _collision("footprint", _box((fw, fd, fh)), _pose(xyz=(0, 0, 0.5 * fh + 1e-3)))
               + _visual("footprint", _box((fw, fd, 2e-3)), _pose(xyz=(0, 0, 1e-3)),
                         _RGBA["footprint"]) + "</link>")
    # the planar joint needs a parent inside the model: ``ground``, welded to the world
    out.append('<link name="ground"/><joint name="ground_weld" type="fixed"><parent>world'
               '</parent><child>ground</child></joint>')
    out.append('<drake:joint name="planar" type="planar"><drake:parent>ground</drake:parent>'
               '<drake:child>yaw</drake:child><drake:damping>0 0 0</drake:damping>'
               '</drake:joint>')
    # the pendulum
    ixx, iyy, izz = params.I_pbx, params.I_pby, params.I_pbz
    body = ['<link name="body">', _pose(xyz=(0, 0, r_w)),
            _inertial(params.m_p, ixx, iyy, izz, xyz=(0, 0, params.h_p)),
            _visual("box", _box((W, D, H)), _pose(xyz=(0, 0, z0 + 0.5 * H)), _RGBA["body"]),
            "" if footprint_only and _covered((fw, fd), 0.0, (W, D))
            else _collision("box", _box((W, D, H)), _pose(xyz=(0, 0, z0 + 0.5 * H))),
            _visual("axle", _cylinder(0.3 * r_w, W), _pose(rpy=_ALONG_X), _RGBA["axle"]),
            _visual("com", _cylinder(0.35 * r_w, 1.04 * D), _pose(xyz=(0, 0, params.h_p),
                                                                   rpy=_ALONG_Y), _RGBA["com"]),
            "</link>"]
    out.append("".join(body))
    out.append(_joint("lean", joints, "yaw", "body"))
    hub_r = r_w - 1.6 * r_r
    for i in range(params.n_w):
        alpha = float(params.alpha[i])
        rgba = _RGBA["roller_pos"] if alpha > 0 else _RGBA["roller_neg"]
        length = min(0.95 * t_w / abs(math.cos(alpha)), 2.5 * t_w)
        parts = [f'<link name="wheel_{i}">', _pose(xyz=(float(params.l[i]), 0, r_w)),
                 _inertial(params.m_w, params.I_wx, params.I_wyz, params.I_wyz),
                 _visual("hub", _cylinder(hub_r, 0.85 * t_w), _pose(rpy=_ALONG_X), _RGBA["hub"]),
                 "" if footprint_only and _covered((fw, fd), float(params.l[i]), (t_w, 2 * r_w))
                 else _collision("rim", _cylinder(r_w, t_w), _pose(rpy=_ALONG_X))]
        for j, X in enumerate(roller_poses(params, i)):
            parts.append(_visual(f"roller_{j}", _cylinder(r_r, length), _pose(X),
                                 _RGBA["marker"] if j == 0 else rgba))
        parts.append("</link>")
        out.append("".join(parts))
        out.append(_joint(f"spin_{i}", joints, "yaw", f"wheel_{i}"))
    out.append("</model>\n</sdf>\n")
    return "\n".join(out)


def _covered(footprint, x, size) -> bool:
    """Whether the rectangle ``size`` (along, across the wheel axis) centred at
    ``x`` on the wheel axis lies inside the ``footprint`` rectangle (w, d)
    centred at the origin of the yaw frame."""
    (fw, fd), (sw, sd) = footprint, size
    return abs(x) + 0.5 * sw <= 0.5 * fw and 0.5 * sd <= 0.5 * fd


def _joint(name, kind, parent, child) -> str:
    axis = "<axis><xyz>1 0 0</xyz></axis>" if kind == "revolute" else ""
    return (f'<joint name="{name}" type="{kind}"><parent>{parent}</parent>'
            f"<child>{child}</child>{axis}</joint>")


def obstacles_sdf(boxes, height: float = 0.5, name: str = "obstacles") -> str:
    """SDFormat text of axis-aligned boxes welded to the world.

    Parameters
    ----------
    boxes : list of (center_xy, size_xy)
        The obstacles on the ground (m).
    height : float
        Their height (m).
    """
    out = [f'<?xml version="1.0"?>\n<sdf version="1.9">\n<model name="{escape(name)}">'
           '<static>true</static><link name="obstacles">']
    for k, (c, s) in enumerate(boxes):
        pose = _pose(xyz=(c[0], c[1], 0.5 * height))
        geometry = _box((s[0], s[1], height))
        out.append(_visual(f"box_{k}", geometry, pose, _RGBA["wall"])
                   + _collision(f"box_{k}", geometry, pose))
    out.append("</link></model>\n</sdf>\n")
    return "\n".join(out)


def boxes_sdf(boxes, name: str = "walls") -> str:
    """SDFormat text of boxes ``(center_xyz, size_xyz)`` (m) welded to the world
    (walls and map obstacles drawn on SceneGraph, with their own heights)."""
    out = [f'<?xml version="1.0"?>\n<sdf version="1.9">\n<model name="{escape(name)}">'
           '<static>true</static><link name="walls">']
    for k, (c, s) in enumerate(boxes):
        c, s = np.asarray(c, float).reshape(3), np.asarray(s, float).reshape(3)
        if not (np.all(np.isfinite(c)) and np.all(s > 0)):
            raise ScenarioError(f"walls[{k}]: center must be finite and size positive")
        pose, geometry = _pose(xyz=c), _box(s)
        out.append(_visual(f"box_{k}", geometry, pose, _RGBA["wall"])
                   + _collision(f"box_{k}", geometry, pose))
    out.append("</link></model>\n</sdf>\n")
    return "\n".join(out)


def add_cmd_model(plant, params: CmdParameters | None = None, **kwargs):
    """Parse `cmd_sdf` (``kwargs`` passed on) into ``plant``; returns its
    model instance."""
    from pydrake.multibody.parsing import Parser
    parser = Parser(plant)
    (instance,) = parser.AddModelsFromString(cmd_sdf(params, **kwargs), "sdf")
    return instance
