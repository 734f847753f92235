"""The feasible acceleration sets of thesis 3.3.5 (Figs 3.5-3.6) as a meshcat
scene: ``cmd-drake design report`` writes it as the standalone HTML
``accel_sets.html`` (`Meshcat.StaticHtml`).

One panel per ordering (``3: a,-a,a``, ``3: a,a,-a``, ``4: a,-a,a,-a``,
``4: a,-a,-a,a`` at ``a`` = 45 deg, the figures' angle), side by side along
the world's x axis (each panel's own frame: x, y, z = dvx, dvy, ddphi): the
maximal set (the zonotope ``{T tau : |tau|_inf <= tau_max}``, light blue,
translucent) around the least-squares set (``{a : |T^+ a|_inf <= tau_max}``,
navy), each the convex hull (scipy's Qhull) of
`sets.maximal_set_vertices` / `sets.least_squares_set_vertices` drawn with
`Meshcat.SetTriangleMesh`, the plane ``ddphi = 0`` in red (Fig 3.6's) and the
axes (red dvx, green dvy, blue ddphi).

The panel's x, y, z are (dvx, dvy, ddphi), each divided by its own scale (the
largest extent of any panel's maximal set along that axis, so every panel
shares the scales and their sizes compare; the scales are returned and go
into ``design.json`` as ``accel_sets_html_scale``): a set that reaches
``dvx = 1`` scale unit reaches 0.25 m in the scene.

The Meshcat it draws into is served on localhost only.
"""

import math

import numpy as np

from cmd_drake.design import acceleration as _acc, sets as _sets

#: The panels of the scene (orderings of `acceleration.ORDERINGS`).
PANELS = ("3: a,-a,a", "3: a,a,-a", "4: a,-a,a,-a", "4: a,-a,-a,a")
#: Half-size of the largest set along each axis in the scene (m).
HALF_SIZE = 0.25
_SPACING = 0.7   # between panel centres (m)


def hull_mesh(points):
    """Vertices (3 x N) and outward-wound faces (3 x M, int32) of the convex
    hull of 3D points (scipy.spatial.ConvexHull)."""
    from scipy.spatial import ConvexHull
    P = np.asarray(points, dtype=float)
    hull = ConvexHull(P)
    used = np.unique(hull.simplices)
    index = {int(v): k for k, v in enumerate(used)}
    V = P[used]
    centre = V.mean(axis=0)
    faces = []
    for tri in hull.simplices:
        a, b, c = (index[int(i)] for i in tri)
        n = np.cross(V[b] - V[a], V[c] - V[a])
        if n @ (V[a] - centre) < 0:
            b, c = c, b
        faces.append((a, b, c))
    return np.asfortranarray(V.T), np.asfortranarray(np.array(faces, dtype=np.int32).T)


def panel_sets(label, a=math.pi / 4, tau_max=0.1845, base=None) -> dict:
    """The two sets' vertices of one ordering (``maximal``, ``least_squares``)
    and their volumes."""
    params = _acc.layout(_acc.ORDERINGS[label], a, base)
    T = _sets.torque_map(params)
    return {"maximal": _sets.maximal_set_vertices(T, tau_max),
            "least_squares": _sets.least_squares_set_vertices(T, tau_max),
            "volumes": _sets.set_volumes(params, tau_max)}


def draw_accel_sets(meshcat, a=math.pi / 4, tau_max=0.1845, base=None, prefix="accel_sets",
                    panels=PANELS) -> dict:
    """Draw every panel into ``meshcat`` under ``prefix``; returns
    ``{"scale": [dvx, dvy, ddphi] per HALF_SIZE metres, "panels": {label:
    {"x_m": panel centre, "volumes": ...}}}``."""
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform
    data = {label: panel_sets(label, a, tau_max, base) for label in panels}
    scale = np.max([np.abs(d["maximal"]).max(axis=0) for d in data.values()], axis=0)
    to_scene = HALF_SIZE / scale
    meshcat.Delete(prefix)
    out = {"scale": [float(s) for s in scale], "units": ["m s^-2", "m s^-2", "rad s^-2"],
           "panels": {}}
    for k, (label, d) in enumerate(data.items()):
        x = (k - 0.5 * (len(data) - 1)) * _SPACING
        name = f"{prefix}/{label.replace(': ', '_').replace(',', '_')}"
        meshcat.SetTransform(name, RigidTransform([x, 0.0, HALF_SIZE * 1.2]))
        for kind, rgba in (("maximal", Rgba(0.35, 0.6, 0.95, 0.35)),
                           ("least_squares", Rgba(0.05, 0.1, 0.45, 0.9))):
            V, F = hull_mesh(d[kind] * to_scene)
            meshcat.SetTriangleMesh(f"{name}/{kind}", V, F, rgba)
            meshcat.SetTriangleMesh(f"{name}/{kind}_edges", V, F, Rgba(0, 0, 0, 0.4),
                                    wireframe=True)
        meshcat.SetObject(f"{name}/ddphi_0_plane", Box(2.4 * HALF_SIZE, 2.4 * HALF_SIZE, 1e-3),
                          Rgba(0.9, 0.1, 0.1, 0.2))
        for axis, rgba in enumerate((Rgba(0.9, 0, 0, 1), Rgba(0, 0.7, 0, 1),
                                     Rgba(0, 0, 0.9, 1))):
            seg = np.zeros((3, 2))
            seg[axis] = (-1.3 * HALF_SIZE, 1.3 * HALF_SIZE)
            meshcat.SetLine(f"{name}/axis_{'xyz'[axis]}", np.asfortranarray(seg), 2.0, rgba)
        out["panels"][label] = {"x_m": float(x), "volumes": d["volumes"]}
    return out


def write_accel_sets_html(path, a=math.pi / 4, tau_max=0.1845, base=None) -> dict:
    """`draw_accel_sets` into a fresh localhost Meshcat and write its
    ``StaticHtml()`` to ``path`` atomically; returns the scene record."""
    import logging

    from pydrake.geometry import Meshcat, MeshcatParams

    from cmd_drake.fileio import write_atomically
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)   # its URL is of no use: the file is the output
    try:
        meshcat = Meshcat(MeshcatParams(host="localhost", port=None))
    finally:
        logger.setLevel(level)
    record = draw_accel_sets(meshcat, a, tau_max, base)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetCameraPose(np.array([0.3, -1.8, 1.0]), np.array([0.0, 0.0, HALF_SIZE * 1.2]))
    write_atomically(path, meshcat.StaticHtml(), encoding="utf-8")
    return record
