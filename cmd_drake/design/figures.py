"""The figures of thesis 3.3 (Figs 3.2-3.10) and the co-design's Pareto front,
as matplotlib PNGs.  Each function takes the base parameters and an output
path, draws from the pure math of this package and returns the path."""

import math

import numpy as np

from cmd_drake.design import acceleration as _acc, power as _pow, sets as _sets

#: The roller angles of the thesis' polar plots (degrees).
POLAR_ANGLES_4 = list(range(36, 81, 4))
POLAR_ANGLES_3 = list(range(36, 77, 4))
FRICTION_ANGLES = list(range(34, 87, 4)) + [89]  # the thesis ends at 90: cot(90) = 0 is no CMD
#: CoM heights of Fig 3.10 (m).
COM_HEIGHTS = [0.0, 0.008, 0.02, 0.04, 0.07, 0.12, 0.19, 0.31, 0.5, 0.8, 1.3]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path):
    from cmd_drake.fileio import atomic_open
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    _plt().close(fig)
    return path


def contributions_figure(path, labels, row=0, base=None, n=181):
    """Per-wheel contributions to ``dvx`` (row 0) or ``dvy`` (row 1) over
    ``a`` in [0, pi/2] (Figs 3.2-3.4), one panel per ordering label."""
    plt = _plt()
    a = np.linspace(1e-3, math.pi / 2 - 1e-3, n)
    fig, axes = plt.subplots(1, len(labels), figsize=(5 * len(labels), 3.6), squeeze=False)
    for ax, label in zip(axes[0], labels):
        C = _acc.contributions(_acc.ORDERINGS[label], a, base)[:, row, :]
        for i in range(C.shape[1]):
            ax.plot(a, C[:, i], label=f"tau_{i + 1}")
        ax.set_xticks([0, math.pi / 4, math.pi / 2], ["0", "pi/4", "pi/2"])
        ax.set_xlabel("a (rad)")
        ax.set_ylabel(("d vx" if row == 0 else "d vy") + " per N m (m s^-2)")
        ax.set_title("alpha = [" + label.split(": ")[1] + "]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _hull_faces(V):
    from scipy.spatial import ConvexHull
    hull = ConvexHull(V)
    return [V[s] for s in hull.simplices]


def sets_figure(path, labels, a=math.pi / 4, tau_max=0.1845, base=None):
    """Least-squares (dark) and maximal (light) acceleration sets in
    (dvx, dvy, ddphi) (Figs 3.5-3.6), one 3D panel per ordering label."""
    plt = _plt()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    fig = plt.figure(figsize=(5.5 * len(labels), 5))
    for k, label in enumerate(labels):
        ax = fig.add_subplot(1, len(labels), k + 1, projection="3d")
        T = _sets.torque_map(_acc.layout(_acc.ORDERINGS[label], a, base))
        Vm = _sets.maximal_set_vertices(T, tau_max)
        Vl = _sets.least_squares_set_vertices(T, tau_max)
        ax.add_collection3d(Poly3DCollection(_hull_faces(Vm), alpha=0.15, facecolor="tab:blue",
                                             edgecolor="none"))
        ax.add_collection3d(Poly3DCollection(_hull_faces(Vl), alpha=0.6, facecolor="navy",
                                             edgecolor="none"))
        lim = np.abs(Vm).max(axis=0)
        ax.set_xlim(-lim[0], lim[0])
        ax.set_ylim(-lim[1], lim[1])
        ax.set_zlim(-lim[2], lim[2])
        xx, yy = np.meshgrid([-lim[0], lim[0]], [-lim[1], lim[1]])
        ax.plot_surface(xx, yy, 0 * xx, color="red", alpha=0.15)
        ax.set_xlabel("dvx (m s^-2)")
        ax.set_ylabel("dvy (m s^-2)")
        ax.set_zlabel("ddphi (rad s^-2)")
        v = _sets.set_volumes(_acc.layout(_acc.ORDERINGS[label], a, base), tau_max)
        ax.set_title(f"alpha = [{label.split(': ')[1]}], a = {math.degrees(a):.0f} deg\n"
                     f"volume LS {v['least_squares']:.0f}, maximal {v['maximal']:.0f}",
                     fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def polar_power_figure(path, panels, angles_deg, n_dir=180, friction_only=False, base=None):
    """Power for a unit body velocity over direction, one curve per roller angle
    (Figs 3.7-3.9).  ``panels``: list of (ordering label, K_t, R, title)."""
    plt = _plt()
    psi = np.linspace(0, 2 * math.pi, n_dir, endpoint=False)
    V = _pow.directions(n_dir)
    fig = plt.figure(figsize=(6 * len(panels), 5.5))
    for k, (label, K_t, R, title) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1, projection="polar")
        cmap = plt.get_cmap("viridis")
        for j, a in enumerate(angles_deg):
            P = _acc.layout(_acc.ORDERINGS[label], math.radians(a), base)
            f, c = _pow.power_terms(P, V, K_t, R)
            y = f if friction_only else f + c
            ax.plot(np.append(psi, psi[0]), np.append(y, y[0]),
                    color=cmap(j / max(1, len(angles_deg) - 1)), label=f"a = +-{a} deg")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.05, 0.5))
    fig.tight_layout()
    return _save(fig, path)


def com_height_figure(path, heights=COM_HEIGHTS, base=None, n=121):
    """``dvy`` holding a constant lean over ``theta_p`` for several ``h_p`` (Fig 3.10)."""
    plt = _plt()
    th = np.linspace(-math.pi / 2, math.pi / 2, n)
    fig, ax = plt.subplots(figsize=(6, 4))
    for h in heights:
        ax.plot(th, [_acc.dvy_constant_lean(t, h, base) for t in th], label=f"h_p = {h}")
    ax.set_ylim(-25, 25)
    ax.set_xticks([-math.pi / 2, -math.pi / 4, 0, math.pi / 4, math.pi / 2],
                  ["-pi/2", "-pi/4", "0", "pi/4", "pi/2"])
    ax.set_xlabel("theta_p (rad)")
    ax.set_ylabel("dvy (m s^-2)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def pareto_figure(path, rows, objectives, reference=None):
    """The two objectives of a Pareto sweep (non-dominated points joined)."""
    plt = _plt()
    o1, o2 = objectives
    fig, ax = plt.subplots(figsize=(6, 4.5))
    front = sorted([r for r in rows if not r["dominated"]], key=lambda r: r[o1])
    ax.plot([r[o1] for r in front], [r[o2] for r in front], "o-", label="non-dominated")
    dom = [r for r in rows if r["dominated"]]
    if dom:
        ax.plot([r[o1] for r in dom], [r[o2] for r in dom], "x", color="gray", label="dominated")
    if reference is not None:
        ax.plot([reference[o1]], [reference[o2]], "r*", ms=12, label="prototype")
    ax.set_xlabel(o1)
    ax.set_ylabel(o2)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return _save(fig, path)


def report_figures(out_dir, base=None, fast=False):
    """Every figure of 3.3 into ``out_dir``; returns {name: path}.  ``fast``
    uses coarser grids (smoke tests)."""
    from pathlib import Path
    out = Path(out_dir)
    n_a = 31 if fast else 181
    n_dir = 36 if fast else 180
    tau_max = (base.motor.controller_torque_limit if base is not None else 0.1845)
    polar4 = POLAR_ANGLES_4[::3] if fast else POLAR_ANGLES_4
    polar3 = POLAR_ANGLES_3[::3] if fast else POLAR_ANGLES_3
    figs = {
        "fig3_2_dvx_three_wheels.png": lambda p: contributions_figure(
            p, ["3: a,-a,a", "3: a,a,-a"], 0, base, n_a),
        "fig3_3_dvy_three_wheels.png": lambda p: contributions_figure(
            p, ["3: a,-a,a", "3: a,a,-a"], 1, base, n_a),
        "fig3_4_dvx_four_wheels.png": lambda p: contributions_figure(
            p, ["4: a,-a,a,-a", "4: a,-a,-a,a"], 0, base, n_a),
        "fig3_5_accel_sets_three_wheels.png": lambda p: sets_figure(
            p, ["3: a,-a,a", "3: a,a,-a"], math.pi / 4, tau_max, base),
        "fig3_6_accel_sets_four_wheels.png": lambda p: sets_figure(
            p, ["4: a,-a,a,-a", "4: a,-a,-a,a"], math.pi / 4, tau_max, base),
        "fig3_7_power_four_wheels.png": lambda p: polar_power_figure(
            p, [("4: a,-a,-a,a", 0.037, 0.61, "Kt = 0.037 N m/A, R = 0.61 Ohm"),
                ("4: a,-a,-a,a", 0.01, 1.2, "Kt = 0.01 N m/A, R = 1.2 Ohm")],
            polar4, n_dir, base=base),
        "fig3_8_power_three_wheels.png": lambda p: polar_power_figure(
            p, [("3: a,-a,a", 0.037, 0.61, "alpha = [a, -a, a]"),
                ("3: a,a,-a", 0.037, 0.61, "alpha = [a, a, -a]")], polar3, n_dir, base=base),
        "fig3_9_friction_three_wheels.png": lambda p: polar_power_figure(
            p, [("3: a,-a,a", 0.037, 0.61, "friction -v'Fv, n_w = 3")],
            FRICTION_ANGLES[::3] if fast else FRICTION_ANGLES, n_dir, friction_only=True,
            base=base),
        "fig3_10_com_height.png": lambda p: com_height_figure(p, base=base, n=31 if fast else 121),
    }
    paths = {}
    for name, draw in figs.items():
        paths[name] = draw(out / name)
    return paths
