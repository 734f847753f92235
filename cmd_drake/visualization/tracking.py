"""Thesis-style trajectory-tracking figures (matplotlib, PNG).

`plot_tracking`: states and torques against the reference, the layout of
Figs 7.18-7.19; `plot_top_view`: the planned and travelled paths, the walls
and the robot's footprint (Fig 7.16).  Both take a run's result (``times``,
``states``, ``torque_times``, ``torques``, ``scenario``) and the planned
`cmd_drake.planning.trajectory.ReferenceTrajectory` as arguments.
"""

import numpy as np

from cmd_drake.fileio import SAVE_DPI, save_figure
from cmd_drake.visualization.plots import quiet_corner

__all__ = ["plot_tracking", "plot_top_view"]

_LABELS = (("x", "x_r"), ("y", "y_r"), (r"\phi", r"\phi_r"), (r"\theta_p", r"\theta_{p,r}"),
           ("v_x", "v_{x,r}"), ("v_y", "v_{y,r}"), (r"\dot\phi", r"\dot\phi_r"),
           (r"\dot\theta_p", r"\dot\theta_{p,r}"))


def plot_tracking(result, reference, path):
    """State and torque tracking in the layout of the thesis' Figs 7.18-7.19:
    four rows of (position, velocity) with their references, and the wheel
    torques ``tau_i`` with the feed-forward ``tau_ff,i`` below."""
    from matplotlib.figure import Figure

    t, x = result.times, result.states
    t_r = reference.times
    step = max(1, len(t_r) // 3000)
    tr, xr = t_r[::step], reference.states[::step]
    fig = Figure(figsize=(10, 11), dpi=SAVE_DPI)
    gs = fig.add_gridspec(5, 2, height_ratios=[1, 1, 1, 1, 1.2])
    top = None
    for row in range(4):
        for col, k in enumerate((row, row + 4)):
            name, ref_name = _LABELS[k]
            ax = fig.add_subplot(gs[row, col], sharex=top)
            top = top or ax
            if row < 3:   # one time axis per column, under the grid
                ax.tick_params(labelbottom=False)
            ax.plot(t, x[:, k], color="C0", lw=1.4, label=f"${name}$")
            ax.plot(tr, xr[:, k], color="C3", lw=1.1, ls="--", label=f"${ref_name}$")
            ax.legend(loc=quiet_corner(ax), fontsize="small")
            ax.grid(True, alpha=0.3)
    ax = fig.add_subplot(gs[4, :], sharex=top)
    tt, tau = result.torque_times, result.torques
    for i in range(tau.shape[1]):
        ax.plot(tt, tau[:, i], lw=1.1, color=f"C{i}", label=rf"$\tau_{{{i + 1}}}$")
    for i in range(reference.tau.shape[1]):
        ax.plot(tr, reference.tau[::step, i], lw=1.0, ls="--", color=f"C{i}",
                label=rf"$\tau_{{ff,{i + 1}}}$")
    ax.set_xlabel(r"$t$ (s)")
    ax.set_ylabel(r"$\tau$ (N m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize="small", frameon=False)
    fig.suptitle(f"{result.scenario.name}: TVLQR tracking (SI units)")
    # Fixed margins (the layout is the same on every run; tight_layout would
    # draw the figure once more to measure it); the torque legend sits outside.
    fig.subplots_adjust(left=0.085, right=0.89, bottom=0.05, top=0.955, wspace=0.2, hspace=0.22)
    return save_figure(fig, path)


def plot_top_view(result, reference, walls, path, n_footprints: int = 12):
    """Top view (Fig 7.16): planned and travelled paths, waypoints, the walls
    and the robot's footprint at ``n_footprints`` instants."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon, Rectangle

    from cmd_drake.model.geometry import footprint_polygon, footprint_size
    fig = Figure(figsize=(7, 7), dpi=SAVE_DPI)
    ax = fig.subplots()
    plan = reference.path_xy()
    ax.plot(plan[:, 0], plan[:, 1], color="C3", ls="--", lw=1.2, label="planned")
    ax.plot(result.states[:, 0], result.states[:, 1], color="C0", lw=1.5, label="tracked")
    if reference.waypoints:
        w = np.array([[p.x, p.y] for p in reference.waypoints])
        ax.plot(w[:, 0], w[:, 1], "x", color="C2", ms=9, mew=2, label="waypoints")
    for k, (c, s) in enumerate(walls):
        ax.add_patch(Rectangle((c[0] - s[0] / 2, c[1] - s[1] / 2), s[0], s[1], color="0.45",
                               label="walls" if k == 0 else None))
    size = footprint_size(result.scenario.plant)
    idx = np.linspace(0, len(result.times) - 1, n_footprints).astype(int)
    for n, i in enumerate(idx):
        ax.add_patch(Polygon(footprint_polygon(result.states[i], size), closed=True, fill=False,
                             ec="C1", lw=0.9, label="footprint" if n == 0 else None))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(r"$x$ (m)")
    ax.set_ylabel(r"$y$ (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc=quiet_corner(ax), fontsize="small")
    ax.set_title(f"{result.scenario.name}: top view")
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.08, top=0.94)   # fixed, as `plot_tracking`'s
    return save_figure(fig, path)
