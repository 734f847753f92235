"""Feasible acceleration sets under wheel-torque limits (thesis 3.3.5, Figs 3.5-3.6).

At the upright equilibrium the wheel torques map linearly to the body
accelerations ``a = (dvx, dvy, ddphi) = T tau`` with ``T`` the first three rows
of ``M(0)^-1 B`` (``ddtheta_p`` follows from them).  Under ``|tau_i| <= tau_max``:

* the **maximal set** ``{T tau : |tau|_inf <= tau_max}`` is a zonotope, the sum
  of the segments ``[-tau_max t_i, tau_max t_i]`` of T's columns; its volume is
  ``(2 tau_max)^3 sum_{i<j<k} |det(t_i, t_j, t_k)|``;
* the **least-squares set** (3.3.5) ``{a : |T^+ a|_inf <= tau_max}`` holds the
  accelerations whose least-norm torques (the inverse dynamics' least-squares
  solution, `CmdModel.inverse_dynamics`) respect the limit; it is a polytope
  inside the maximal set, equal to it for ``n_w = 3`` (T invertible).
"""

from __future__ import annotations

import itertools

import numpy as np

from cmd_drake.design.acceleration import acceleration_matrix


def torque_map(params) -> np.ndarray:
    """T (3 x n_w): wheel torques -> (dvx, dvy, ddphi) at upright."""
    return acceleration_matrix(params)[:3]


def maximal_set_volume(T, tau_max: float) -> float:
    """Volume of the zonotope ``{T tau : |tau|_inf <= tau_max}`` (exact)."""
    T = np.asarray(T, dtype=float)
    n = T.shape[1]
    total = sum(abs(np.linalg.det(T[:, list(c)])) for c in itertools.combinations(range(n), 3))
    return float((2.0 * tau_max) ** 3 * total)


def maximal_set_vertices(T, tau_max: float) -> np.ndarray:
    """Images of the torque cube's corners (their convex hull is the maximal set)."""
    T = np.asarray(T, dtype=float)
    n = T.shape[1]
    corners = np.array(list(itertools.product((-tau_max, tau_max), repeat=n)))
    return corners @ T.T


def least_squares_set_vertices(T, tau_max: float) -> np.ndarray:
    """Vertices of ``{a : |T^+ a|_inf <= tau_max}`` (each is where three of
    the 2 n_w faces meet and no face is violated)."""
    T = np.asarray(T, dtype=float)
    H = np.linalg.pinv(T)  # n_w x 3
    A = np.vstack([H, -H])
    b = np.full(A.shape[0], tau_max)
    verts = []
    for c in itertools.combinations(range(A.shape[0]), 3):
        Ac = A[list(c)]
        if abs(np.linalg.det(Ac)) < 1e-12 * np.abs(Ac).max() ** 3:
            continue
        x = np.linalg.solve(Ac, b[list(c)])
        if np.all(A @ x <= b * (1 + 1e-9) + 1e-12):
            verts.append(x)
    V = np.array(verts)
    # merge duplicates
    keep = []
    for v in V:
        if not any(np.linalg.norm(v - w) <= 1e-9 * max(1.0, np.linalg.norm(v)) for w in keep):
            keep.append(v)
    return np.array(keep)


def hull_volume(vertices) -> float:
    """Volume of the convex hull of 3D points (scipy's Qhull)."""
    from scipy.spatial import ConvexHull
    return float(ConvexHull(np.asarray(vertices, dtype=float)).volume)


def least_squares_set_volume(T, tau_max: float) -> float:
    """Volume of the least-squares set (3.3.5)."""
    return hull_volume(least_squares_set_vertices(T, tau_max))


def set_volumes(params, tau_max: float) -> dict:
    """``{"least_squares": ..., "maximal": ...}`` in (m/s^2)^2 rad/s^2."""
    T = torque_map(params)
    return {"least_squares": least_squares_set_volume(T, tau_max),
            "maximal": maximal_set_volume(T, tau_max)}


def max_along(T, tau_max: float, direction) -> float:
    """Largest ``s`` with ``s * direction`` in the maximal set (support of the
    zonotope along a unit axis is ``tau_max sum |d . t_i|`` only for the
    support function; this is the ray length), by a small LP."""
    from scipy.optimize import linprog
    T = np.asarray(T, dtype=float)
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    n = T.shape[1]
    # variables (tau, s): max s s.t. T tau = s d, |tau| <= tau_max
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_eq = np.hstack([T, -d[:, None]])
    res = linprog(c, A_eq=A_eq, b_eq=np.zeros(3),
                  bounds=[(-tau_max, tau_max)] * n + [(0, None)], method="highs")
    return float(res.x[-1]) if res.status == 0 else 0.0


def plane_slice_area(T, tau_max: float, kind: str = "maximal", n: int = 360) -> float:
    """Area of a set's slice by the plane ``ddphi = 0`` (the red plane of
    Fig 3.6), in (m/s^2)^2: ``1/2 sum r(theta)^2 dtheta`` over ``n`` rays in
    (dvx, dvy) (both sets are convex and contain the origin)."""
    T = np.asarray(T, dtype=float)
    th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    H = np.linalg.pinv(T)
    r = []
    for t in th:
        d = np.array([np.cos(t), np.sin(t), 0.0])
        if kind == "maximal":
            r.append(max_along(T, tau_max, d))
        elif kind == "least_squares":
            r.append(tau_max / np.abs(H @ d).max())
        else:
            raise ValueError(f"kind: must be 'maximal' or 'least_squares', got {kind!r}")
    return float(0.5 * np.sum(np.square(r)) * (2.0 * np.pi / n))
