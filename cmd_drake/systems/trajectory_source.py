"""A trajectory reference as a Drake source.

`TrajectoryReferenceSource` is a LeafSystem without inputs and with two
output ports, ``reference`` (8: the state ``x_r(t)``) and ``feedforward``
(n_w: ``tau_ff(t)``), evaluated from a `ReferenceTrajectory`'s first-order
holds (`PiecewisePolynomial.value`, which clamps: before the start and after
the end the source holds the first and last sample).  Both depend only on
time (``prerequisites_of_calc = time``).  `get_output_port()` without an index
is the ``reference`` port (the wiring layer's contract for every reference
source).  The scenario configs that make it are in
`cmd_drake.config.trajectories`.
"""


from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem


__all__ = ["TrajectoryReferenceSource", "plot_tracking", "plot_top_view"]

REPO = Path(__file__).resolve().parents[2]


class TrajectoryReferenceSource(LeafSystem):
    """Outputs ``reference`` (8) = ``x_r(t)`` and ``feedforward`` (n_w) = ``tau_ff(t)``.

    Parameters
    ----------
    trajectory : ReferenceTrajectory
    """

    def __init__(self, trajectory):
        LeafSystem.__init__(self)
        self.trajectory = trajectory
        self.n_w = trajectory.n_w
        self._x = trajectory.state_trajectory
        self._tau = trajectory.tau_trajectory
        t = {self.time_ticket()}
        self._ref_port = self.DeclareVectorOutputPort("reference", 8, self._calc_reference,
                                                      prerequisites_of_calc=t)
        self._ff_port = self.DeclareVectorOutputPort("feedforward", self.n_w, self._calc_ff,
                                                     prerequisites_of_calc=t)

    def get_output_port(self, port_index=0):
        """Port ``port_index`` (default 0: ``reference``)."""
        return LeafSystem.get_output_port(self, port_index)

    def get_reference_output_port(self):
        return self._ref_port

    def get_feedforward_output_port(self):
        return self._ff_port

    def _calc_reference(self, context, output):
        output.SetFromVector(self._x.value(context.get_time())[:, 0])

    def _calc_ff(self, context, output):
        output.SetFromVector(self._tau.value(context.get_time())[:, 0])


# ----------------------------------------------------------------------------
# thesis-style figures
# ----------------------------------------------------------------------------
_LABELS = (("x", "x_r"), ("y", "y_r"), (r"\phi", r"\phi_r"), (r"\theta_p", r"\theta_{p,r}"),
           ("v_x", "v_{x,r}"), ("v_y", "v_{y,r}"), (r"\dot\phi", r"\dot\phi_r"),
           (r"\dot\theta_p", r"\dot\theta_{p,r}"))


def plot_tracking(result, reference, path):
    """State and torque tracking in the layout of the thesis' Figs 7.18-7.19:
    four rows of (position, velocity) with their references, and the wheel
    torques ``tau_i`` with the feed-forward ``tau_ff,i`` below."""
    from matplotlib.figure import Figure

    from cmd_drake.visualization.plots import _save
    t, x = result.times, result.states
    t_r = reference.times
    step = max(1, len(t_r) // 3000)
    tr, xr = t_r[::step], reference.states[::step]
    fig = Figure(figsize=(10, 11))
    gs = fig.add_gridspec(5, 2, height_ratios=[1, 1, 1, 1, 1.2])
    for row in range(4):
        for col, k in enumerate((row, row + 4)):
            name, ref_name = _LABELS[k]
            ax = fig.add_subplot(gs[row, col])
            ax.plot(t, x[:, k], color="C0", lw=1.4, label=f"${name}$")
            ax.plot(tr, xr[:, k], color="C3", lw=1.1, ls="--", label=f"${ref_name}$")
            ax.legend(loc="best", fontsize="small")
            ax.grid(True, alpha=0.3)
    ax = fig.add_subplot(gs[4, :])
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
    fig.tight_layout()
    return _save(fig, path)


def plot_top_view(result, reference, walls, path, n_footprints: int = 12):
    """Top view (Fig 7.16): planned and travelled paths, waypoints, the walls
    and the robot's footprint at ``n_footprints`` instants."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon, Rectangle

    from cmd_drake.planning.trajectory import footprint_polygon, footprint_size
    from cmd_drake.visualization.plots import _save
    fig = Figure(figsize=(7, 7))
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
    ax.legend(loc="best", fontsize="small")
    ax.set_title(f"{result.scenario.name}: top view")
    fig.tight_layout()
    return _save(fig, path)
