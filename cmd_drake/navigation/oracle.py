"""An independent passability oracle: can the footprint go from a start pose to a goal pose?

The question is the planner's (`cmd_drake.navigation.regions`: the collision
box ``footprint_box(params, margin, lean_max)``, ``w`` along the wheel axis
(body x) by ``d`` across it, centred on (x, y) and turned by phi, among the
map's boxes and the four border walls), answered without the planner, by
search over a lattice of (x, y, phi): positions ``h`` apart (the lattice's
cells, ``h`` dividing the map's cells) and ``n`` heading bins ``2 pi / n``
wide centred on ``-pi + k 2 pi / n``.  Obstacles are the occupied lattice
cells (closed squares; a map_server grid's cells exactly, a box map's cells
that a box overlaps or, for the optimistic graph below, covers).

Two graphs bound the truth from both sides:

* **Certified free** (``passable`` when start and goal are joined): a node
  (p, k) is free when the footprint swept through the whole heading bin k,
  placed at the lattice point p, misses every occupied cell.  Neighbours differ
  by one step along x or y (same heading) or by one heading bin (same
  position).  Each step is collision-free for every intermediate pose: a
  rotation stays inside the two bins; a translation by one cell ``h`` along an
  axis cannot cross an obstacle of the form cell + swept footprint (its section
  by any axis-parallel line is a union of intervals at least ``h`` long) without
  one of its ends inside.  The start and the goal join the lattice inside the
  cell-by-bin box of their node, which is checked free as a whole.  So the
  returned path, the polyline through the nodes, is collision-free for the
  footprint (to the swept bin's sampling, below).
* **Possibly free** (``impassable`` when start and goal are apart): a node is
  the box "cell around p times bin k", blocked only when an occupied cell's
  centre lies inside the footprint for every heading of the bin, which
  proves every pose in the box in collision.  A collision-free path from
  start to goal passes through a chain of touching boxes none of which is
  blocked (26-neighbours), so if there is none, there is no path at all.

Between the two lies ``undecided``: passages within about a lattice cell plus
the bin's sweep (``w sin(pi / n)``) of the footprint's size (e.g. a door
whose width is within a few centimetres of the footprint's depth ``d``);
a finer lattice (``resolution``, ``heading_step``) narrows that band.  The
swept footprint is bounded by ``samples`` headings per bin, each footprint
grown (or, for the possibly-free test, shrunk) by ``rho pi / (n samples)``
(``rho`` the half-diagonal), the most a point of it moves between samples.

Where start and goal are apart, the **bottleneck** is where the free space of
the map (for a point) joins the positions the footprint reaches from the start
to those it reaches from the goal: the narrowest place (least clearance) on
the widest way between them, e.g. the door that blocks; its ``gap_m`` is the
free width there, next to ``needed_m`` (the footprint's depth ``d``).
Vectorised numpy and scipy: the configuration-space obstacle of each heading
bin is one FFT convolution of the occupancy with the bin's footprint kernel;
the graphs are searched with `scipy.ndimage.label` and a level-synchronous
breadth-first search.  No Drake (except `check_path`, which replays a path
through the planner's `SceneGraphCollisionChecker`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from cmd_drake.errors import ScenarioError

__all__ = ["Bottleneck", "Lattice", "Passability", "check_path", "passability"]

#: Lattice positions a default lattice aims at (its cell is at least 1 cm).
_TARGET_CELLS = 250_000


@dataclass
class Bottleneck:
    """The narrowest place between two sets of positions.

    Attributes
    ----------
    x, y : float
        Where (m).
    gap_m : float
        The free width there (m): twice the distance to the nearest occupied
        cell less a cell (a door's width, to a cell).
    needed_m : float
        The footprint's least extent, its depth ``d`` (m).
    """

    x: float
    y: float
    gap_m: float
    needed_m: float


@dataclass
class Passability:
    """The oracle's answer (`passability`).

    Attributes
    ----------
    verdict : str
        ``"passable"`` (a collision-free path is in ``path``),
        ``"impassable"`` (there is none) or ``"undecided"`` (within the
        lattice's tolerance).
    reason : str
        One line saying why.
    path : (k, 3) array or None
        ``passable``: the poses (x, y, phi; phi unwrapped) from the start to
        the goal; the straight segments between them are collision-free.
    bottleneck : Bottleneck or None
        ``impassable`` / ``undecided``: where the two sides come closest.
    narrowest : Bottleneck or None
        ``passable``: the narrowest place on the path.
    resolution : float
        The lattice's cell ``h`` (m).
    n_headings : int
        Its heading bins.
    shape : (n_headings, rows, cols)
    footprint : (w, d)
        The footprint box (m).
    seconds : float
        CPU time (s).
    """

    verdict: str
    reason: str
    path: np.ndarray | None
    bottleneck: Bottleneck | None
    narrowest: Bottleneck | None
    resolution: float
    n_headings: int
    shape: tuple
    footprint: tuple
    seconds: float

    @property
    def passable(self) -> bool | None:
        """True, False or None (undecided)."""
        return {"passable": True, "impassable": False}.get(self.verdict)


# -- the lattice -----------------------------------------------------------------------

def _lattice_step(omap, resolution):
    x0, y0, x1, y1 = omap.bounds
    if resolution is not None:
        h = float(resolution)
        if not (math.isfinite(h) and h > 0):
            raise ScenarioError(f"resolution: must be a positive number, got {resolution!r}")
    else:
        h = max(0.01, math.sqrt((x1 - x0) * (y1 - y0) / _TARGET_CELLS))
    if omap.resolution is not None:   # a whole number of lattice cells per map cell
        h = omap.resolution / max(1, math.floor(omap.resolution / h + 1e-9))
    return h


def _raster(omap, h, pad):
    """``(conservative, optimistic, origin, rows, cols)``: occupancy of the
    lattice cells of the map padded by ``pad`` cells (row 0 at the bottom)."""
    x0, y0, x1, y1 = omap.bounds
    cols = int(math.ceil((x1 - x0) / h - 1e-9))
    rows = int(math.ceil((y1 - y0) / h - 1e-9))
    R, C = rows + 2 * pad, cols + 2 * pad
    X0, Y0 = x0 - pad * h, y0 - pad * h
    cons = np.zeros((R, C), bool)
    opt = np.zeros((R, C), bool)
    boxes = omap.border()
    if omap.occupied is not None:
        m = int(round(omap.resolution / h))
        grid = np.repeat(np.repeat(omap.occupied, m, axis=0), m, axis=1)
        cons[pad:pad + grid.shape[0], pad:pad + grid.shape[1]] |= grid
        opt[pad:pad + grid.shape[0], pad:pad + grid.shape[1]] |= grid
    else:
        boxes = omap.boxes
    edges_x = X0 + h * np.arange(C + 1)
    edges_y = Y0 + h * np.arange(R + 1)
    eps = 1e-9
    for (cx, cy), (sx, sy) in boxes:
        bx0, bx1, by0, by1 = cx - 0.5 * sx, cx + 0.5 * sx, cy - 0.5 * sy, cy + 0.5 * sy
        ox = (bx0 < edges_x[1:] - eps) & (bx1 > edges_x[:-1] + eps)
        oy = (by0 < edges_y[1:] - eps) & (by1 > edges_y[:-1] + eps)
        cons[np.ix_(oy, ox)] = True
        ix = (bx0 <= edges_x[:-1] + eps) & (bx1 >= edges_x[1:] - eps)
        iy = (by0 <= edges_y[:-1] + eps) & (by1 >= edges_y[1:] - eps)
        opt[np.ix_(iy, ix)] = True
    return cons, opt, (X0, Y0), rows, cols


def _sample_headings(k, n, samples):
    dphi = 2 * math.pi / n
    centre = -math.pi + k * dphi
    return centre + dphi * ((np.arange(samples) + 0.5) / samples - 0.5)


def _touches(dx, dy, phis, a, b, c):
    """Whether the square of half-size ``c`` at offset (dx, dy) meets the
    rectangle of half-sizes (a, b) turned by one of ``phis`` (separating axes)."""
    hit = np.zeros(np.shape(dx), bool)
    for phi in phis:
        cs, sn = abs(math.cos(phi)), abs(math.sin(phi))
        u = dx * math.cos(phi) + dy * math.sin(phi)
        v = -dx * math.sin(phi) + dy * math.cos(phi)
        hit |= ((np.abs(u) <= a + c * (cs + sn)) & (np.abs(v) <= b + c * (cs + sn))
                & (np.abs(dx) <= c + a * cs + b * sn) & (np.abs(dy) <= c + a * sn + b * cs))
    return hit


def _inside_all(dx, dy, phis, a, b):
    """Whether offset (dx, dy) lies in the rectangle (a, b) at every one of ``phis``."""
    ok = np.ones(np.shape(dx), bool)
    for phi in phis:
        u = dx * math.cos(phi) + dy * math.sin(phi)
        v = -dx * math.sin(phi) + dy * math.cos(phi)
        ok &= (np.abs(u) <= a) & (np.abs(v) <= b)
    return ok


class Lattice:
    """The two graphs' nodes over one map (see the module docstring).

    Parameters
    ----------
    omap : OccupancyMap
    footprint : (w, d)
        The footprint box (m), ``w`` along body x.
    h : float
        The lattice's cell (m); it divides a grid map's cells.
    n : int
        Heading bins (bin ``k`` centred on ``-pi + 2 pi k / n``).
    samples : int
        Headings per bin bounding the swept footprint.

    Attributes
    ----------
    free_cons : (n, rows, cols) bool array
        Certified-free nodes: the footprint swept through bin ``k`` at the
        lattice point ``(xy(i, j))`` misses every occupied cell.
    free_opt : (n, rows, cols) bool array
        Possibly-free nodes: False proves every pose in the node's cell
        (``h`` square about the lattice point) times its bin in collision.
    free2d : (rows, cols) bool array
        The lattice cells no obstacle overlaps.
    """

    def __init__(self, omap, footprint, h, n, samples):
        from scipy import fft
        self.omap, self.h, self.n = omap, h, n
        self.a, self.b = 0.5 * footprint[0], 0.5 * footprint[1]
        rho = math.hypot(self.a, self.b)
        self.eps = rho * math.pi / (n * samples) + 1e-9   # a point's move between samples
        self.samples = samples
        K = int(math.ceil((rho + 2 * h + self.eps) / h)) + 1
        self.K = K
        self.pad = pad = K + 2
        cons, opt, (X0, Y0), rows, cols = _raster(omap, h, pad)
        self.cons_occ, self.origin, self.rows, self.cols = cons, (X0, Y0), rows, cols
        self.free2d = ~cons[pad:pad + rows, pad:pad + cols]
        j = np.arange(-K, K + 1) * h
        self.dx, self.dy = np.meshgrid(j, j)
        R, C = cons.shape
        shape = (R + 2 * K, C + 2 * K)
        shape = (fft.next_fast_len(shape[0], real=True), fft.next_fast_len(shape[1], real=True))
        F_cons = fft.rfft2(cons.astype(np.float32), s=shape)
        F_opt = fft.rfft2(opt.astype(np.float32), s=shape)
        x0, y0, x1, y1 = omap.bounds
        xs = X0 + (np.arange(pad, pad + cols) + 0.5) * h
        ys = Y0 + (np.arange(pad, pad + rows) + 0.5) * h
        inside = (ys[:, None] <= y1) & (xs[None, :] <= x1)   # a last partial cell's centre
        self.free_cons = np.zeros((n, rows, cols), bool)
        self.free_opt = np.zeros((n, rows, cols), bool)
        for k in range(n):
            phis = _sample_headings(k, n, samples)
            kc = _touches(self.dx, self.dy, phis, self.a, self.b, 0.5 * h + self.eps)
            ko = _inside_all(self.dx, self.dy, phis, self.a - self.eps, self.b - self.eps)
            for F, kernel, out in ((F_cons, kc, self.free_cons), (F_opt, ko, self.free_opt)):
                hit = fft.irfft2(F * fft.rfft2(kernel.astype(np.float32), s=shape), s=shape)
                hit = hit[K + pad:K + pad + rows, K + pad:K + pad + cols]
                out[k] = (hit < 0.5) & inside

    @classmethod
    def for_map(cls, omap, *, params=None, margin: float = 0.01, lean_max: float = 0.03,
                resolution: float | None = None, heading_step: float = math.radians(3.0),
                samples: int = 4) -> "Lattice":
        """The lattice of `passability` (same parameters)."""
        from cmd_drake.model_file import footprint_box
        from cmd_drake.params import CmdParameters
        params = params if params is not None else CmdParameters.prototype()
        fw, fd, _ = footprint_box(params, margin, lean_max)
        if not (math.isfinite(heading_step) and 0 < heading_step <= math.pi / 4):
            raise ScenarioError(f"heading_step: must be in (0, pi/4] rad, got {heading_step!r}")
        if int(samples) < 1:
            raise ScenarioError(f"samples: must be at least 1, got {samples!r}")
        return cls(omap, (fw, fd), _lattice_step(omap, resolution),
                   int(round(2 * math.pi / heading_step)), int(samples))

    # -- coordinates ----------------------------------------------------------------------
    def phi(self, k):
        """The centre (rad) of heading bin ``k``."""
        return -math.pi + np.asarray(k) * (2 * math.pi / self.n)

    def node(self, pose):
        """``(k, i, j)``: the node whose cell and bin hold ``pose`` (x, y, phi)."""
        x0, y0, _, _ = self.omap.bounds
        j = int(math.floor((pose[0] - x0) / self.h))
        i = int(math.floor((pose[1] - y0) / self.h))
        k = int(round((pose[2] + math.pi) / (2 * math.pi / self.n))) % self.n
        return k, min(max(i, 0), self.rows - 1), min(max(j, 0), self.cols - 1)

    def xy(self, i, j):
        """The position (m) of lattice point (row ``i``, column ``j``)."""
        x0, y0, _, _ = self.omap.bounds
        return x0 + (np.asarray(j) + 0.5) * self.h, y0 + (np.asarray(i) + 0.5) * self.h

    def box_free(self, k, i, j):
        """Whether every pose in the cell-by-bin box of node (k, i, j) is free."""
        pad, K = self.pad, self.K
        window = self.cons_occ[pad + i - K:pad + i + K + 1, pad + j - K:pad + j + K + 1]
        # occupied cell o at offset -d from p: p - o = d; the box adds h / 2 to the cell's
        # half-size h / 2
        hit = _touches(-self.dx, -self.dy, _sample_headings(k, self.n, self.samples),
                       self.a, self.b, self.h + self.eps)
        return not bool(np.any(window & hit))


def _components(free, full):
    """Connected components of a (n, rows, cols) node set with the heading axis
    periodic: an int array (0 outside ``free``), 26-neighbours when ``full``,
    else 6."""
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    structure = np.ones((3, 3, 3), bool) if full else ndimage.generate_binary_structure(3, 1)
    labels, count = ndimage.label(free, structure=structure)
    if count == 0:
        return labels
    first, last = labels[0], labels[-1]
    pairs = []
    shifts = [(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)] if full else [(0, 0)]
    rows, cols = first.shape
    for di, dj in shifts:
        a = first[max(di, 0):rows + min(di, 0), max(dj, 0):cols + min(dj, 0)]
        b = last[max(-di, 0):rows + min(-di, 0), max(-dj, 0):cols + min(-dj, 0)]
        both = (a > 0) & (b > 0)
        pairs.append(np.column_stack([a[both], b[both]]))
    pairs = np.vstack(pairs)   # repeated pairs are summed by the sparse matrix
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                   shape=(count + 1, count + 1))
    _, merged = connected_components(g, directed=False)
    merged = merged + 1
    merged[0] = 0
    return merged[labels]


def _bfs_path(free, s, g):
    """Shortest 6-neighbour node path (heading periodic) from node ``s`` to
    ``g`` in ``free`` (n, rows, cols), or ``(None, visited)``."""
    n, rows, cols = free.shape
    W = cols + 2
    S = (rows + 2) * W
    padded = np.zeros((n, rows + 2, cols + 2), bool)
    padded[:, 1:-1, 1:-1] = free
    flat = padded.ravel()
    dist = np.full(flat.size, -1, np.int32)
    owner = np.zeros(flat.size, np.int32)   # which candidate of a level claimed a node

    def index(k, i, j):
        return k * S + (i + 1) * W + (j + 1)

    src, dst = index(*s), index(*g)
    dist[src] = 0
    frontier = np.array([src], np.int64)
    level = 0
    while len(frontier) and dist[dst] < 0:
        level += 1
        k = frontier // S
        rem = frontier - k * S
        cand = np.concatenate([frontier + 1, frontier - 1, frontier + W, frontier - W,
                               ((k + 1) % n) * S + rem, ((k - 1) % n) * S + rem])
        cand = cand[flat[cand]]
        cand = cand[dist[cand] < 0]
        order = np.arange(len(cand), dtype=np.int32)
        owner[cand] = order           # the last write of a repeated node wins ...
        cand = cand[owner[cand] == order]   # ... and only that copy is kept
        dist[cand] = level
        frontier = cand
    if dist[dst] < 0:
        visited = (dist >= 0).reshape(n, rows + 2, cols + 2)[:, 1:-1, 1:-1]
        return None, visited
    path = [dst]
    f = dst
    for lv in range(int(dist[dst]) - 1, -1, -1):
        k, rem = divmod(f, S)
        for c in (f + 1, f - 1, f + W, f - W, ((k + 1) % n) * S + rem, ((k - 1) % n) * S + rem):
            if dist[c] == lv:
                f = c
                break
        path.append(f)
    path = np.array(path[::-1])
    k, rem = np.divmod(path, S)
    i, j = np.divmod(rem, W)
    return np.column_stack([k, i - 1, j - 1]), None


def _clearance(free2d, h):
    """Distance (m) of each lattice cell's centre to the nearest occupied cell's centre."""
    from scipy.ndimage import distance_transform_edt
    return distance_transform_edt(np.pad(free2d, 1, constant_values=False))[1:-1, 1:-1] * h


def _gaps(free2d, i, j, h, step=0.25):
    """The free width (m) through cells (i, j): the shortest free chord through
    each, face to face, along x, y and the two diagonals (0 in an occupied cell)."""
    i, j = np.atleast_1d(np.asarray(i, float)), np.atleast_1d(np.asarray(j, float))
    rows, cols = free2d.shape
    best = np.full(len(i), np.inf)
    for u in ((1.0, 0.0), (0.0, 1.0), (math.sqrt(0.5), math.sqrt(0.5)),
              (math.sqrt(0.5), -math.sqrt(0.5))):
        length = np.zeros(len(i))
        for sgn in (1.0, -1.0):
            t = np.zeros(len(i))
            going = free2d[i.astype(int), j.astype(int)].copy()
            while going.any():
                t[going] += step
                r = np.floor(i + sgn * t * u[0] + 0.5).astype(int)
                c = np.floor(j + sgn * t * u[1] + 0.5).astype(int)
                inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
                ok = np.zeros(len(i), bool)
                ok[inside] = free2d[r[inside], c[inside]]
                going &= ok
            length += t - 0.5 * step   # the face lies within the last step
        best = np.minimum(best, length * h)
    return np.where(free2d[i.astype(int), j.astype(int)], best, 0.0)


def _grid_graph(mask, h):
    """The 8-neighbour graph of the cells of ``mask`` (csr, edge lengths in m)."""
    from scipy.sparse import coo_matrix
    rows, cols = mask.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    src, dst, w = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = mask[:rows - di, max(-dj, 0):cols - max(dj, 0)]
        b = mask[di:, max(dj, 0):cols - max(-dj, 0)]
        both = a & b
        ia = idx[:rows - di, max(-dj, 0):cols - max(dj, 0)][both]
        ib = idx[di:, max(dj, 0):cols - max(-dj, 0)][both]
        src.append(ia)
        dst.append(ib)
        w.append(np.full(len(ia), h * math.hypot(di, dj)))
    src, dst, w = np.concatenate(src), np.concatenate(dst), np.concatenate(w)
    return coo_matrix((w, (src, dst)), shape=(rows * cols, rows * cols)).tocsr()


def _bottleneck(lat, reach_s, reach_g, depth):
    """The narrowest place on the widest way from ``reach_s`` to ``reach_g``
    (position masks) through the map's free space (see the module docstring)."""
    from scipy import ndimage
    from scipy.sparse.csgraph import dijkstra
    free = lat.free2d
    clear = _clearance(free, lat.h)
    both = reach_s & reach_g
    if both.any():   # the same positions, at headings it cannot turn between there
        i, j = np.nonzero(both)
        k = int(np.argmin((i - i.mean()) ** 2 + (j - j.mean()) ** 2))
        x, y = lat.xy(i[k], j[k])
        return Bottleneck(float(x), float(y), float(_gaps(free, i[k], j[k], lat.h)[0]), depth)

    def joined(tau):
        mask = (free & (clear >= tau)) | reach_s | reach_g
        labels, _ = ndimage.label(mask, structure=np.ones((3, 3), bool))
        common = np.intersect1d(np.unique(labels[reach_s]), np.unique(labels[reach_g]))
        return common[common > 0], mask

    if not len(joined(0.0)[0]):   # no opening at all: where the two sides come closest
        _, (ii, jj) = ndimage.distance_transform_edt(~reach_g, return_indices=True)
        d = np.where(reach_s, np.hypot(ii - np.arange(lat.rows)[:, None],
                                       jj - np.arange(lat.cols)[None, :]), np.inf)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        i2, j2 = ii[i, j], jj[i, j]
        x, y = lat.xy(0.5 * (i + i2), 0.5 * (j + j2))
        return Bottleneck(float(x), float(y), 0.0, depth)
    values = np.unique(clear[free])
    lo, hi = 0, len(values) - 1   # joined at values[lo]; find the largest such
    if len(joined(values[hi])[0]):
        lo = hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if len(joined(values[mid])[0]):
            lo = mid
        else:
            hi = mid
    tau = values[lo]
    common, mask = joined(tau)
    graph = _grid_graph(mask, lat.h)
    src = np.flatnonzero(reach_s.ravel())
    dst = np.flatnonzero(reach_g.ravel())
    ds = dijkstra(graph, directed=False, indices=src, min_only=True)
    dg = dijkstra(graph, directed=False, indices=dst, min_only=True)
    total = (ds + dg).reshape(free.shape)
    best = float(np.min(total))
    narrow = (total <= best + 2 * lat.h) & free & (clear < tau + 0.5 * lat.h) & ~reach_s & ~reach_g
    if not narrow.any():
        narrow = (total <= best + 2 * lat.h)
    i, j = np.nonzero(narrow)
    k = int(np.argmin((i - i.mean()) ** 2 + (j - j.mean()) ** 2))   # the middle one
    x, y = lat.xy(i[k], j[k])
    return Bottleneck(float(x), float(y), float(_gaps(free, i[k], j[k], lat.h)[0]), depth)


def passability(omap, start, goal, *, params=None, margin: float = 0.01, lean_max: float = 0.03,
                resolution: float | None = None, heading_step: float = math.radians(3.0),
                samples: int = 4) -> Passability:
    """Whether the footprint can go from ``start`` to ``goal`` on ``omap``.

    Parameters
    ----------
    omap : OccupancyMap
    start, goal : (x, y, phi)
    params : CmdParameters, optional
        The robot (default: the prototype).
    margin, lean_max : float
        The footprint's growth (`cmd_drake.model_file.footprint_box`; the
        planner's defaults).
    resolution : float, optional
        The lattice's cell (m); rounded down to divide the map's cells
        (default: 1 cm, coarser on maps of more than 250 000 such cells).
    heading_step : float
        Width (rad) of a heading bin (rounded to divide 2 pi).
    samples : int
        Headings per bin that bound the swept footprint.

    Returns
    -------
    Passability

    Raises
    ------
    ScenarioError
        A start or goal outside the map, a bad resolution or step.
    """
    t0 = time.process_time()
    for name, pose in (("start", start), ("goal", goal)):
        if len(pose) != 3 or not all(math.isfinite(float(v)) for v in pose):
            raise ScenarioError(f"{name}: must be 3 finite numbers (x, y, phi), got {pose!r}")
        if not omap.contains(float(pose[0]), float(pose[1])):
            raise ScenarioError(f"{name}: ({pose[0]:g}, {pose[1]:g}) is outside the map "
                                f"{omap.bounds}")
    lat = Lattice.for_map(omap, params=params, margin=margin, lean_max=lean_max,
                          resolution=resolution, heading_step=heading_step, samples=samples)
    h, n = lat.h, lat.n
    fw, fd = 2 * lat.a, 2 * lat.b
    start, goal = tuple(map(float, start)), tuple(map(float, goal))
    s, g = lat.node(start), lat.node(goal)

    def answer(verdict, reason, path=None, bottleneck=None, narrowest=None):
        return Passability(verdict, reason, path, bottleneck, narrowest, h, n,
                           lat.free_cons.shape, (fw, fd), time.process_time() - t0)

    for name, node, pose in (("start", s, start), ("goal", g, goal)):
        if not lat.free_opt[node]:
            return answer("impassable", f"the {name} pose ({pose[0]:.3f}, {pose[1]:.3f}, "
                                        f"{pose[2]:.3f}) is in collision")
    opt = _components(lat.free_opt, full=True)
    if opt[s] != opt[g]:
        b = _bottleneck(lat, np.any(opt == opt[s], axis=0), np.any(opt == opt[g], axis=0), fd)
        return answer("impassable", f"no collision-free path: the start's and the goal's free "
                                    f"poses are apart; the narrowest place between them is at "
                                    f"({b.x:.2f}, {b.y:.2f}), {b.gap_m:.3f} m wide (the "
                                    f"footprint is {fd:.3f} m deep)", bottleneck=b)
    ends_free = lat.free_cons[s] and lat.free_cons[g] and lat.box_free(*s) and lat.box_free(*g)
    nodes, _ = _bfs_path(lat.free_cons, s, g) if ends_free else (None, None)
    if nodes is None:
        cons = _components(lat.free_cons, full=False)
        if ends_free and cons[s] > 0 and cons[g] > 0:
            b = _bottleneck(lat, np.any(cons == cons[s], axis=0),
                            np.any(cons == cons[g], axis=0), fd)
            where = (f"; the narrowest place is at ({b.x:.2f}, {b.y:.2f}), {b.gap_m:.3f} m wide "
                     f"(the footprint is {fd:.3f} m deep)")
        else:
            b, where = None, "; the start or the goal lies within a cell of an obstacle"
        return answer("undecided", f"no path certified on the {h * 100:.2f} cm, "
                                   f"{360 / n:.1f} deg lattice and none excluded{where}",
                      bottleneck=b)
    x, y = lat.xy(nodes[:, 1], nodes[:, 2])
    phi = lat.phi(nodes[:, 0])
    poses = np.column_stack([np.r_[start[0], x, goal[0]], np.r_[start[1], y, goal[1]],
                             np.unwrap(np.r_[start[2], phi, goal[2]])])
    step = np.diff(poses[1:-1], axis=0)
    keep = np.ones(len(poses), bool)   # drop the interior nodes of straight runs
    if len(step) > 1:
        same = np.all(np.abs(step[1:] - step[:-1]) < 1e-12, axis=1)
        keep[2:-2] = ~same
    poses = poses[keep]
    gaps = _gaps(lat.free2d, nodes[:, 1], nodes[:, 2], h)
    m = int(np.argmin(gaps))
    narrowest = Bottleneck(float(x[m]), float(y[m]), float(gaps[m]), fd)
    return answer("passable", f"a collision-free lattice path of {len(nodes)} nodes", path=poses,
                  narrowest=narrowest)


def check_path(omap, path, *, params=None, margin: float = 0.01, lean_max: float = 0.03,
               step: float = 0.005, dphi: float = 0.01, checker=None) -> int:
    """How many poses along ``path`` the planner's collision checker finds in collision.

    The straight segments between consecutive poses are sampled every
    ``step`` m and ``dphi`` rad (ends included) and checked by
    `cmd_drake.navigation.regions.make_checker` (Drake's
    `SceneGraphCollisionChecker` on the model file's footprint box).

    Returns
    -------
    int
        The number of samples in collision (0: the path is clear).
    """
    from cmd_drake.navigation.regions import RegionSettings, make_checker
    from cmd_drake.params import CmdParameters
    if checker is None:
        params = params if params is not None else CmdParameters.prototype()
        checker = make_checker(omap, params, RegionSettings(margin=margin, lean_max=lean_max))
    P = np.asarray(path, float)
    samples = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        k = max(1, int(math.ceil(max(np.hypot(*(b[:2] - a[:2])) / step, abs(b[2] - a[2]) / dphi))))
        t = np.linspace(0.0, 1.0, k + 1)[1:, None]
        samples.append(a + t * (b - a))
    Q = np.vstack(samples)
    Q[:, 2] = np.angle(np.exp(1j * Q[:, 2]))   # the checker's phi in [-pi, pi]
    free = np.asarray(checker.CheckConfigsCollisionFree(Q), bool)
    return int(np.count_nonzero(~free))
