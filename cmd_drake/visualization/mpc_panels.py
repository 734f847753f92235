"""The MPC's thesis-style panels (Figs 6.5-6.13): torques, c_k, c_inf, J, x / y
against their references, theta_p, vx and vy against their limits, t_exec.

`plot_mpc_panels` reads a `cmd_drake.diagram.RunResult` of an MPC run: the
held wheel torques and the controller's ``diagnostics`` (one row per control
update, `cmd_drake.systems.mpc.DIAGNOSTICS`), the states and references at
the log rate.  Written off-screen (Agg), atomically, like `plots`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from cmd_drake.fileio import SAVE_DPI, save_figure
from cmd_drake.visualization.plots import floor_ylim

__all__ = ["plot_mpc_panels"]


def plot_mpc_panels(result, path, torque_limit, output_limits, title=None):
    """Ten panels of an MPC run (module docstring); returns the path.

    ``output_limits``: (theta_p, vx, vy, dphi) limits drawn dashed."""
    from cmd_drake.systems.mpc import DIAGNOSTICS
    tk = result.torque_times
    tau = result.torques
    n = tau.shape[1]
    D = result.held("diagnostics")[:len(tk)]
    k0 = len(DIAGNOSTICS)
    t, x, r = result.times, result.states, result.references
    fig = Figure(figsize=(10, 12), dpi=SAVE_DPI)
    ax = fig.subplots(5, 2, sharex=True).ravel()
    ax[0].step(tk, tau, where="post")
    for s in (1, -1):
        ax[0].axhline(s * torque_limit, ls="--", c="k", lw=0.8)
    ax[0].set_ylabel(r"$\tau$ (N m)")
    ax[1].step(tk, D[:, k0:k0 + n], where="post")
    ax[1].set_ylabel(r"$c_{k}$ (N m)")
    ax[2].step(tk, D[:, k0 + n:k0 + 2 * n], where="post")
    ax[2].set_ylabel(r"$c_\infty$ (N m)")
    ax[3].plot(tk, D[:, 0])
    ax[3].set_ylabel(r"$J$")
    ax[4].plot(t, x[:, 0], label="x")
    ax[4].plot(t, r[:, 0], "--", label=r"$r_x$")
    ax[4].set_ylabel("x (m)")
    floor_ylim(ax[4], x[:, 0], r[:, 0], floor=1e-3)
    ax[4].legend(fontsize=7)
    ax[5].plot(t, x[:, 1], label="y")
    ax[5].plot(t, r[:, 1], "--", label=r"$r_y$")
    ax[5].set_ylabel("y (m)")
    floor_ylim(ax[5], x[:, 1], r[:, 1], floor=1e-3)
    ax[5].legend(fontsize=7)
    for i, (j, label) in enumerate(((3, r"$\theta_p$ (rad)"), (4, r"$v_x$ (m/s)"),
                                    (5, r"$v_y$ (m/s)"))):
        a = ax[6 + i]
        a.plot(t, x[:, j])
        lim = output_limits[j - 3]
        if np.isfinite(lim):
            for s in (1, -1):
                a.axhline(s * lim, ls="--", c="k", lw=0.8)
        a.set_ylabel(label)
        floor_ylim(a, x[:, j], np.array([-lim, lim]) if np.isfinite(lim) else None, floor=1e-3)
    qp = D[:, 2] == 1
    ax[9].plot(tk[qp], 1e3 * D[qp, 1], ".", ms=3)
    ax[9].set_ylabel(r"$t_{exec}$ (ms)")
    ax[8].set_xlabel("t (s)")
    ax[9].set_xlabel("t (s)")
    for a in ax:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)
