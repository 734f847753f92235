"""Matplotlib plots of a CMD run, labelled in the thesis' notation.

Every function renders off-screen (the Agg canvas; no window ever opens),
writes a PNG atomically (a temporary file in the same directory, then
``os.replace``), creates missing parent directories and returns the path.

State order (docs/api/guide/conventions.md): ``x = [x, y, phi, theta_p, vx, vy, dphi,
dtheta_p]`` with ``(vx, vy)`` in the body (yaw) frame (3.2.34).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from cmd_drake.errors import ScenarioError
from cmd_drake.fileio import SAVE_DPI, save_figure

STATE_LABELS = (
    r"$x$ (m)", r"$y$ (m)", r"$\phi$ (rad)", r"$\theta_p$ (rad)",
    r"$v_x$ (m/s)", r"$v_y$ (m/s)", r"$\dot\phi$ (rad/s)", r"$\dot\theta_p$ (rad/s)",
)


#: The four corners a legend goes in, in the order ties are broken.
CORNERS = ("upper right", "upper left", "lower left", "lower right")


def quiet_corner(ax, width: float = 0.3, height: float = 0.3) -> str:
    """The corner of ``ax`` (one of `CORNERS`) whose ``width`` x ``height``
    box, in axes fractions, holds the fewest samples of the axes' lines: where
    a legend hides the least data.  Counted on the data with the limits the
    axes will draw, so it is cheap where matplotlib's ``loc="best"`` tests
    every vertex against every candidate box at draw time."""
    ax.autoscale_view()
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    if not (x1 > x0 and y1 > y0):
        return CORNERS[0]
    counts = np.zeros(4)
    with np.errstate(invalid="ignore"):
        for line in ax.get_lines():
            xy = np.asarray(line.get_xydata(), dtype=float)
            if xy.ndim != 2 or xy.shape[0] == 0:
                continue
            u = (xy[:, 0] - x0) / (x1 - x0)
            v = (xy[:, 1] - y0) / (y1 - y0)
            right, left = u >= 1 - width, u <= width
            top, bottom = v >= 1 - height, v <= height
            for k, inside in enumerate((right & top, left & top, left & bottom,
                                        right & bottom)):
                counts[k] += np.count_nonzero(inside)
    return CORNERS[int(np.argmin(counts))]


def _series(t, values, name, rows=None):
    """``t`` (N,) and ``values`` as (N, k); accepts (k, N) too when N != k."""
    t = np.asarray(t, dtype=float).reshape(-1)
    v = np.asarray(values, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2:
        raise ScenarioError(f"{name}: must be a 2-D array, got shape {v.shape}")
    if v.shape[0] != t.size and v.shape[1] == t.size:
        v = v.T
    if v.shape[0] != t.size:
        raise ScenarioError(f"{name}: {v.shape} does not match {t.size} time samples")
    if rows is not None and v.shape[1] != rows:
        raise ScenarioError(f"{name}: must have {rows} columns, got {v.shape[1]}")
    return t, v


def floor_ylim(ax, values, ref=None, floor=1e-4):
    """Give an axis at least ``+-floor`` of span, so that round-off (1e-17)
    draws as a flat line rather than as magnified noise."""
    v = values[np.isfinite(values)]
    if ref is not None:
        v = np.concatenate([v, ref[np.isfinite(ref)]])
    if v.size == 0:
        return
    lo, hi = float(v.min()), float(v.max())
    if hi - lo < 2 * floor:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 1.1 * floor, mid + 1.1 * floor)


def plot_states(t, x, path, reference=None, title=None) -> Path:
    """The eight states over time in a 4 x 2 grid (3.2.34 notation).

    Parameters
    ----------
    t : (N,) array
        Time (s).
    x : (N, 8) array (or (8, N))
        ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
    path : path-like
        Output PNG.
    reference : (N, 8) or (M, 8) array, or ``(t_ref, x_ref)``, optional
        Overlaid dashed; NaN entries (unreferenced states) are not drawn.
    title : str, optional
    """
    t, x = _series(t, x, "x", rows=8)
    ref = None
    if reference is not None:
        if isinstance(reference, tuple) and len(reference) == 2:
            ref = _series(reference[0], reference[1], "reference", rows=8)
        else:
            ref = _series(t, reference, "reference", rows=8)
    fig = Figure(figsize=(10, 9), dpi=SAVE_DPI)
    axes = fig.subplots(4, 2, sharex=True).T.reshape(-1)  # positions left, velocities right
    for k, ax in enumerate(axes):
        ax.plot(t, x[:, k], color="C0", lw=1.4, label="state")
        if ref is not None and np.any(np.isfinite(ref[1][:, k])):
            ax.plot(ref[0], ref[1][:, k], color="C3", lw=1.2, ls="--", label="reference")
        ax.set_ylabel(STATE_LABELS[k])
        ax.grid(True, alpha=0.3)
        floor_ylim(ax, x[:, k], None if ref is None else ref[1][:, k])
    for ax in (axes[3], axes[7]):
        ax.set_xlabel(r"$t$ (s)")
    if ref is not None:
        axes[0].legend(loc=quiet_corner(axes[0]), fontsize="small")
    if title:
        fig.suptitle(title)
    # Fixed margins: the grid and its labels are the same on every run, and
    # tight_layout would draw the whole figure once more to measure them.
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.06, top=0.94 if title else 0.97,
                        wspace=0.3, hspace=0.12)
    return save_figure(fig, path)


def plot_torques(t, tau, path, limit=None, title=None) -> Path:
    """Wheel torques ``tau_i`` over time, with ``+-limit`` lines.

    Parameters
    ----------
    t : (N,) array
        Time (s).
    tau : (N, n_w) array (or (n_w, N))
        Wheel torques (N m).
    path : path-like
        Output PNG.
    limit : float, optional
        Torque limit (N m), drawn as dotted lines at ``+-limit``.
    """
    t, tau = _series(t, tau, "tau")
    if limit is not None and not (np.isfinite(limit) and limit > 0):
        raise ScenarioError(f"limit: must be a positive number, got {limit!r}")
    fig = Figure(figsize=(9, 5), dpi=SAVE_DPI)
    ax = fig.subplots()
    for i in range(tau.shape[1]):
        ax.plot(t, tau[:, i], lw=1.2, label=rf"$\tau_{{{i + 1}}}$")
    if limit is not None:
        for s in (1, -1):
            ax.axhline(s * limit, color="k", ls=":", lw=1.0,
                       label=r"$\pm\tau_{\max}$" if s == 1 else None)
    ax.set_xlabel(r"$t$ (s)")
    ax.set_ylabel(r"$\tau_i$ (N m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), fontsize="small",
              ncol=min(tau.shape[1] + 1, 8), frameon=False)
    if title:
        ax.set_title(title)
    # Fixed margins, the legend's row under the time axis included (tight_layout
    # would lay the figure out once more to measure it: 0.07 s of a 0.2 s figure).
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.2, top=0.93 if title else 0.97)
    return save_figure(fig, path)


def _wall_rectangles(walls):
    """``walls`` as ``(corner_x, corner_y, width, height)`` tuples, checked."""
    out = []
    for i, wall in enumerate(walls):
        try:
            center, size = wall
            cx, cy = (float(v) for v in center)
            sx, sy = (float(v) for v in size)
        except (TypeError, ValueError):
            raise ScenarioError(f"walls[{i}]: must be (center (x, y), size (x, y)), "
                                f"got {wall!r}") from None
        if not (np.isfinite([cx, cy, sx, sy]).all() and sx > 0 and sy > 0):
            raise ScenarioError(f"walls[{i}]: need a finite center and a positive size, "
                                f"got {wall!r}")
        out.append((cx - sx / 2, cy - sy / 2, sx, sy))
    return out


def plot_path(x, y, path, reference_xy=None, waypoints=None, title=None, walls=None) -> Path:
    """Top view of the travelled path ``(x, y)`` with equal axes.

    Parameters
    ----------
    x, y : (N,) arrays
        Position (m) in the inertial frame.
    path : path-like
        Output PNG.
    reference_xy : (M, 2) array, optional
        Reference path, dashed (a single point is drawn as a star).
    waypoints : (K, 2) array, optional
        Marked with crosses.
    walls : sequence of (center, size), optional
        Axis-aligned walls as the references' ``wall_boxes()`` give them
        (``center`` and ``size`` as (x, y) in m), drawn as grey rectangles.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if x.size != y.size or x.size == 0:
        raise ScenarioError(f"x, y: need equal non-zero lengths, got {x.size} and {y.size}")
    rectangles = _wall_rectangles(walls or [])
    fig = Figure(figsize=(6, 6), dpi=SAVE_DPI)
    ax = fig.subplots()
    ax.plot(x, y, color="C0", lw=1.6, label="path")
    ax.plot(x[0], y[0], "o", color="C0", ms=6, label="start")
    ax.plot(x[-1], y[-1], "s", color="C0", ms=6, label="end")
    if reference_xy is not None:
        r = np.asarray(reference_xy, dtype=float).reshape(-1, 2)
        if r.shape[0] == 1:  # a set point
            ax.plot(r[:, 0], r[:, 1], "*", color="C3", mfc="none", ms=14, mew=1.5,
                    label="reference", zorder=4)
        else:
            ax.plot(r[:, 0], r[:, 1], color="C3", ls="--", lw=1.2, label="reference")
    if waypoints is not None:
        w = np.asarray(waypoints, dtype=float)
        w = w.reshape(-1, w.shape[-1])[:, :2]
        ax.plot(w[:, 0], w[:, 1], "x", color="C2", ms=8, mew=2, label="waypoints")
    if rectangles:
        from matplotlib.patches import Rectangle
        for k, (x0, y0, w, h) in enumerate(rectangles):
            ax.add_patch(Rectangle((x0, y0), w, h, color="0.45", zorder=1,
                                   label="walls" if k == 0 else None))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(r"$x$ (m)")
    ax.set_ylabel(r"$y$ (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc=quiet_corner(ax), fontsize="small")
    if title:
        ax.set_title(title)
    # Fixed margins: the equal-aspect axes fill the box between them (tight_layout
    # would lay the figure out once more to measure it).
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.09, top=0.93 if title else 0.97)
    return save_figure(fig, path)
