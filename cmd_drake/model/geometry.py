"""The robot's geometry derived from its parameters (pure math): the inertia
cuboid, the planner's footprint, and the drawn body, wheels and rollers that
the model file (`cmd_drake.model_file`) and the meshcat drawing
(`cmd_drake.visualization.meshcat_viz`) share.

The thesis estimates the pendulum's inertias by modelling it as a solid
cuboid of width w (along the wheel axis, body x), depth d (body y) and height
h (4.4.8): ``I_px = m_p (d^2 + h^2) / 12``, ``I_py = m_p (w^2 + h^2) / 12``,
``I_pz = m_p (w^2 + d^2) / 12``.  `inertia_cuboid` inverts these, e.g.
``h^2 = 6 (I_pbx + I_pby - I_pbz) / m_p``: 0.334 x 0.109 x 0.362 m for the
prototype.  The planner's footprint (`footprint_size`, `footprint_polygon`)
is built on it.

The drawn body (`body_dimensions`) uses ``height = max(h, 2 h_p)`` and
``depth = clip(d, 2 r_w, 3.4 r_w)`` (0.06-0.10 m for the prototype), and its
width spans the wheels, ``max(l) - min(l) + t_w``, with the wheel width
``t_w = min(r_w, 0.8 min_i(l_{i+1} - l_i))`` (`wheel_width`).  The body box
sits just above the wheels (from ``1.15 r_w`` above the axis).  Each wheel
carries `N_ROLLERS` rollers (`roller_poses`) whose axes are tangent to the rim
at ``alpha_i`` from the wheel axis (`roller_axes`).  These sizes are for
drawing and collision only: the dynamics never use them.
"""

import math

import numpy as np

from cmd_drake.errors import ScenarioError
from cmd_drake.params import CmdParameters

__all__ = ["inertia_cuboid", "footprint_size", "footprint_polygon", "footprint_polygons",
           "wheel_width", "body_dimensions", "roller_axes", "cylinder_pose", "roller_poses",
           "N_ROLLERS"]

#: Rollers drawn (and modelled as visual geometry) on each wheel.
N_ROLLERS = 9


def inertia_cuboid(params: CmdParameters):
    """``(w, d, h)`` (m) of the solid cuboid with the pendulum's mass and
    inertias ``I_pbx, I_pby, I_pbz`` (4.4.8); an entry is None where a
    triangle inequality of the inertias fails (its square would be <= 0)."""
    m, ix, iy, iz = params.m_p, params.I_pbx, params.I_pby, params.I_pbz

    def side(s):
        return math.sqrt(6.0 * s / m) if s > 0 else None

    return side(iy + iz - ix), side(ix + iz - iy), side(ix + iy - iz)


def physical_inertias(params: CmdParameters) -> CmdParameters:
    """``params`` with pendulum inertias that a rigid body can have: where
    one of ``I_pbx, I_pby, I_pbz`` exceeds the sum of the other two (a
    campaign's robot drawn within +-20 % of the prototype's can: its margin
    is 10 %), that one is lowered to 0.98 of the sum; otherwise ``params``
    itself.  For drawing (the replay's model): the simulation keeps the
    inertias it is given."""
    import dataclasses
    names = ("I_pbx", "I_pby", "I_pbz")
    values = [float(getattr(params, n)) for n in names]
    k = int(np.argmax(values))
    rest = sum(values) - values[k]
    if values[k] < rest:
        return params
    return dataclasses.replace(params, **{names[k]: 0.98 * rest})


def footprint_size(params: CmdParameters | None = None):
    """``(width, depth, height)`` (m) of the pendulum's bounding cuboid.

    The cuboid that reproduces ``I_pbx, I_pby, I_pbz`` under the thesis'
    cuboid inertia model (4.4.8, `cmd_drake.model.geometry.inertia_cuboid`):
    0.334 x 0.109 x 0.362 m for the prototype, widened to span the wheels.
    The width lies along the wheel axis (body x).
    """
    params = params if params is not None else CmdParameters.prototype()
    w, d, h = inertia_cuboid(params)
    if w is None or d is None or h is None:
        raise ScenarioError("plant: the inertias admit no bounding cuboid (4.4.8)")
    l = np.asarray(params.l, dtype=float)
    w = max(w, float(l.max() - l.min()) + params.r_w)   # the wheels never stick out
    d = max(d, 2.0 * params.r_w)
    return float(w), float(d), float(h)


def footprint_polygon(x, size, lean: bool = True) -> np.ndarray:
    """Ground projection of the robot's bounding box at state ``x``: (4, 2) corners.

    The box spans ``[-w/2, w/2]`` along the wheel axis (body x) and ``d``
    across it (body y), from the wheel axis up to height ``h``.  With
    ``lean`` its projection widens towards the lean: a body point ``(y0, z)``
    projects to ``y0 cos(theta_p) - z sin(theta_p)`` (positive ``theta_p``
    leans towards body -y, `CmdModel`).
    """
    w, d, h = size
    th = float(x[3]) if lean else 0.0
    c, s = math.cos(th), math.sin(th)
    y_lo = -0.5 * d * c + min(0.0, -h * s)
    y_hi = 0.5 * d * c + max(0.0, -h * s)
    body = np.array([[-0.5 * w, y_lo], [0.5 * w, y_lo], [0.5 * w, y_hi], [-0.5 * w, y_hi]])
    cp, sp = math.cos(x[2]), math.sin(x[2])
    Rm = np.array([[cp, -sp], [sp, cp]])
    return body @ Rm.T + np.asarray(x[:2], dtype=float)


def footprint_polygons(states, size, lean: bool = True) -> np.ndarray:
    """`footprint_polygon` of every row of ``states`` at once: (N, 4, 2) corners."""
    states = np.atleast_2d(np.asarray(states, dtype=float))
    w, d, h = size
    th = states[:, 3] if lean else np.zeros(states.shape[0])
    c, s = np.cos(th), np.sin(th)
    y_lo = -0.5 * d * c + np.minimum(0.0, -h * s)
    y_hi = 0.5 * d * c + np.maximum(0.0, -h * s)
    bx = np.broadcast_to(np.array([-0.5 * w, 0.5 * w, 0.5 * w, -0.5 * w]), (len(th), 4))
    by = np.column_stack([y_lo, y_lo, y_hi, y_hi])
    cp, sp = np.cos(states[:, 2])[:, None], np.sin(states[:, 2])[:, None]
    return np.stack([bx * cp - by * sp + states[:, :1], bx * sp + by * cp + states[:, 1:2]],
                    axis=-1)


def wheel_width(params: CmdParameters) -> float:
    """Drawn wheel width ``t_w = min(r_w, 0.8 min gap between wheel centres)`` (m)."""
    l = np.sort(np.asarray(params.l, dtype=float))
    gap = float(np.min(np.diff(l))) if l.size > 1 else params.r_w
    return min(params.r_w, 0.8 * gap)


def body_dimensions(params: CmdParameters) -> dict:
    """Drawn body size from the cuboid inertia model (4.4.8; module docstring).

    Returns
    -------
    dict
        ``width``, ``depth``, ``height`` of the drawn box, ``bottom`` (its lower
        face above the wheel axis), ``wheel_width``, and ``cuboid`` = the
        (w, d, h) that reproduce ``I_pbx, I_pby, I_pbz`` exactly (None where a
        triangle inequality fails and the square would be negative).
    """
    w_c, d_c, h_c = inertia_cuboid(params)
    r_w = params.r_w
    t_w = wheel_width(params)
    l = np.asarray(params.l, dtype=float)
    height = max(h_c or 0.0, 2.0 * params.h_p, 2.0 * r_w)
    depth = float(np.clip(d_c if d_c else 2.5 * r_w, 2.0 * r_w, 3.4 * r_w))
    width = float(l.max() - l.min() + t_w)
    return dict(width=width, depth=depth, height=height, bottom=1.15 * r_w,
                wheel_width=t_w, cuboid=(w_c, d_c, h_c))


def roller_axes(params: CmdParameters) -> np.ndarray:
    """Roller axis at each wheel's contact point in the yaw frame, (n_w, 3).

    ``(cos alpha_i, sin alpha_i, 0)``: the direction of the no-slip
    constraint (3.1.5) in `CmdKinematics.constraint_residuals`.
    """
    a = np.asarray(params.alpha, dtype=float)
    return np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])


def cylinder_pose(axis, center):
    """The pose (a ``RigidTransform``) of a Drake ``Cylinder`` (its axis along its z)
    with the given axis and centre."""
    from pydrake.math import RigidTransform, RotationMatrix
    return RigidTransform(RotationMatrix.MakeFromOneVector(np.asarray(axis, float), 2),
                          np.asarray(center, float))


def roller_poses(params: CmdParameters, i: int) -> list:
    """Poses of wheel i's drawn rollers in the wheel frame (Cylinder z = roller axis).

    Roller j sits at rim angle ``psi_j = 2 pi j / N_ROLLERS`` from the
    bottom, centre ``R_x(psi_j) (0, 0, -(r_w - r_r))``, axis
    ``R_x(psi_j) (cos alpha_i, sin alpha_i, 0)``: tangent to the rim, at
    ``alpha_i`` from the wheel axis.  Roller 0 (drawn red) touches the ground
    at wheel angle 0, along the no-slip direction of (3.1.5).
    """
    from pydrake.math import RotationMatrix
    alpha = float(params.alpha[i])
    a0 = np.array([math.cos(alpha), math.sin(alpha), 0.0])
    c0 = np.array([0.0, 0.0, -(params.r_w - params.r_r)])
    poses = []
    for j in range(N_ROLLERS):
        R = RotationMatrix.MakeXRotation(2.0 * math.pi * j / N_ROLLERS)
        poses.append(cylinder_pose(R.multiply(a0), R.multiply(c0)))
    return poses
