"""The navigation figure: the regions' (x, y) shadows over the map, the GCS
path, the plan and the driven path (matplotlib, PNG)."""

import numpy as np

__all__ = ["plot_no_path", "plot_regions"]


def _map_figure(omap, outlines):
    """A figure sized to the map with its occupied cells, boxes and the
    regions' (x, y) shadows drawn; ``(fig, ax)``."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon, Rectangle

    from cmd_drake.fileio import SAVE_DPI
    fig = Figure(figsize=(8, 8 * max(0.3, min(2.0, omap.size[1] / omap.size[0]))), dpi=SAVE_DPI)
    ax = fig.subplots()
    x0, y0, x1, y1 = omap.bounds
    if omap.occupied is not None:
        ax.imshow(omap.occupied, origin="lower", extent=(x0, x1, y0, y1), cmap="Greys",
                  vmin=0, vmax=1.4, interpolation="nearest")
    for k, (c, s) in enumerate(omap.boxes):
        ax.add_patch(Rectangle((c[0] - s[0] / 2, c[1] - s[1] / 2), s[0], s[1], color="0.35",
                               label="obstacles" if k == 0 else None))
    for k, hull in enumerate(outlines):
        ax.add_patch(Polygon(hull, closed=True, fc=(0.2, 0.7, 0.3, 0.12), ec=(0.1, 0.5, 0.2, 0.7),
                             lw=0.6, label=f"regions ({len(outlines)})" if k == 0 else None))
    return fig, ax


def _finish_map_axes(ax, omap):
    """The map's extent with a margin, equal axes, labels and the legend."""
    x0, y0, x1, y1 = omap.bounds
    ax.set_xlim(x0 - 0.15, x1 + 0.15)
    ax.set_ylim(y0 - 0.15, y1 + 0.15)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x$ (m)")
    ax.set_ylabel(r"$y$ (m)")
    ax.legend(loc="upper right", fontsize="x-small")


def plot_regions(omap, outlines, gcs_vertices, plan_states, result, path):
    """``regions.png``: occupied cells (or the map's boxes), each region's
    shadow (its vertices' hull in (x, y)), the GCS polyline, the planned and
    the driven (x, y) paths and the footprint at a few instants."""
    from matplotlib.patches import Polygon

    from cmd_drake.fileio import save_figure
    from cmd_drake.model.geometry import footprint_polygon, footprint_size
    fig, ax = _map_figure(omap, outlines)
    V = np.asarray(gcs_vertices)
    ax.plot(V[:, 0], V[:, 1], "o-", color="C2", ms=3, lw=1.0, label="GCS path")
    ax.plot(plan_states[:, 0], plan_states[:, 1], color="C3", ls="--", lw=1.2, label="planned")
    ax.plot(result.states[:, 0], result.states[:, 1], color="C0", lw=1.4, label="driven (EKF)")
    size = footprint_size(result.scenario.plant)
    for n, i in enumerate(np.linspace(0, len(result.times) - 1, 16).astype(int)):
        ax.add_patch(Polygon(footprint_polygon(result.states[i], size), closed=True, fill=False,
                             ec="C1", lw=0.8, label="footprint" if n == 0 else None))
    _finish_map_axes(ax, omap)
    ax.set_title(f"{omap.name}: free-space regions (x, y shadows) and the plan")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_no_path(omap, outlines, start, goal, bottleneck, message, path):
    """``regions.png`` of a query with no path: the map, the regions' (x, y)
    shadows, the start and goal poses and, when the passability oracle found
    one, the bottleneck (a red ring, its free width against the width the
    footprint needs), with the one-line ``message`` as the title."""
    import textwrap

    from matplotlib.patches import Circle

    from cmd_drake.fileio import save_figure
    fig, ax = _map_figure(omap, outlines)
    for pose, name, color in ((start, "start", "C0"), (goal, "goal", "C2")):
        x, y, phi = (float(v) for v in pose)
        ax.plot([x], [y], "o", color=color, ms=7, label=name)
        ax.annotate("", xy=(x + 0.2 * np.cos(phi), y + 0.2 * np.sin(phi)), xytext=(x, y),
                    arrowprops=dict(arrowstyle="->", color=color))
    if bottleneck is not None:
        r = max(0.08, 0.6 * float(bottleneck.needed_m))
        ax.add_patch(Circle((bottleneck.x, bottleneck.y), r, fill=False, ec="red", lw=2.0,
                            label=f"bottleneck: {bottleneck.gap_m:.3f} m free, "
                                  f"{bottleneck.needed_m:.3f} m needed"))
        ax.plot([bottleneck.x], [bottleneck.y], "+", color="red", ms=10, mew=2)
    _finish_map_axes(ax, omap)
    ax.set_title("\n".join(textwrap.wrap(f"{omap.name}: {message}", 90)), fontsize="small")
    fig.tight_layout()
    return save_figure(fig, path)
