"""Seeded maps for navigation benchmarks: rooms, walls with doors, boxes, a start and a goal.

`generate_map` splits the map's rectangle into rooms by walls (a binary space
partition: each wall crosses one room from side to side, along x, along y or
oblique), cuts one door into each wall, scatters boxes and picks a start and
a goal in the two rooms the most doors apart.  Everything is drawn from
``numpy.random.default_rng(seed)``: one seed, one map.  `build_map`
rasterises an explicit layout (the walls, their doors and the boxes) the same
way, for hand-made test maps.  The result is an occupancy grid
(`cmd_drake.navigation.maps.grid_map`, the ``map_server`` convention), and
`GeneratedMap.write` writes it as the YAML + PGM pair that ``cmd-drake
navigate`` reads, with a JSON file of the layout, the start and the goal.

Conventions: a wall "along x" is a horizontal wall (its door is crossed in
y), "along y" a vertical one.  An axis-aligned wall's band and its door's
jambs lie on cell edges, so a door is exactly ``n`` cells wide (its
``width``); an oblique wall's cells are those whose centres lie in its band,
so its door's opening is its ``width`` to about a cell.  Pure numpy: no Drake.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from cmd_drake.errors import ScenarioError

__all__ = ["Door", "GeneratedMap", "Wall", "build_map", "generate_map"]

#: Least length (m) of wall kept on either side of a door.
JAMB = 0.2


@dataclass
class Door:
    """An opening in a wall.

    Attributes
    ----------
    offset : float
        Position (m) of the door's centre along its wall, from the wall's
        first end ``p0``.
    width : float
        Opening (m) along the wall.
    """

    offset: float
    width: float


@dataclass
class Wall:
    """A straight wall from ``p0`` to ``p1`` (its centre line) with doors.

    Attributes
    ----------
    p0, p1 : (x, y)
        Ends of the centre line (m); the band is clipped to ``clip``.
    thickness : float
        Thickness (m) of the band around the centre line.
    doors : list of Door
    clip : (k, 2) list or None
        A convex polygon (counter-clockwise) the band is clipped to (the room
        the wall splits, whose edges are earlier walls' centre lines or the
        map's rectangle); None: the segment's own ends, extended by half the
        thickness.
    """

    p0: tuple
    p1: tuple
    thickness: float
    doors: list = field(default_factory=list)
    clip: list | None = None

    @property
    def length(self) -> float:
        """Length (m) of the centre line."""
        return float(math.hypot(self.p1[0] - self.p0[0], self.p1[1] - self.p0[1]))

    @property
    def angle(self) -> float:
        """Direction (rad) of the centre line, in [0, pi)."""
        return float(math.atan2(self.p1[1] - self.p0[1], self.p1[0] - self.p0[0]) % math.pi)

    @property
    def orientation(self) -> str:
        """``"x"`` (along x), ``"y"`` (along y) or ``"oblique"``."""
        a = self.angle
        if min(a, math.pi - a) < 1e-9:
            return "x"
        if abs(a - math.pi / 2) < 1e-9:
            return "y"
        return "oblique"

    def door_centers(self) -> list:
        """The centre (x, y) of each door (m)."""
        u = (np.asarray(self.p1, float) - np.asarray(self.p0, float)) / max(self.length, 1e-12)
        return [tuple(map(float, np.asarray(self.p0, float) + d.offset * u)) for d in self.doors]


@dataclass
class GeneratedMap:
    """A map of `generate_map` or `build_map`.

    Attributes
    ----------
    omap : OccupancyMap
        The occupancy grid (as `load_map` reads it back from `write`'s files).
    walls : list of Wall
    boxes : list of ((cx, cy), (sx, sy))
        Axis-aligned boxes (m).
    start, goal : (x, y, phi) or None
        Poses in free space with room to turn on the spot (`generate_map`).
    seed : int or None
        The seed of `generate_map`.
    """

    omap: object
    walls: list
    boxes: list
    start: tuple | None = None
    goal: tuple | None = None
    seed: int | None = None

    @property
    def doors(self) -> list:
        """``(wall, door)`` of every door."""
        return [(w, d) for w in self.walls for d in w.doors]

    def yaml_text(self) -> str:
        """The ``map_server`` YAML of this map (image ``<name>.pgm``)."""
        return _yaml_text(self.omap.name, self.omap.resolution, self.omap.bounds[:2])

    def layout(self) -> dict:
        """The layout, start and goal as plain data (the JSON of `write`)."""
        walls = []
        for w in self.walls:
            d = asdict(w)
            d.update(orientation=w.orientation, angle=w.angle, length=w.length,
                     door_centers=w.door_centers())
            walls.append(d)
        out = {"name": self.omap.name, "seed": self.seed, "bounds": list(self.omap.bounds),
               "resolution": self.omap.resolution, "walls": walls,
               "boxes": [[list(c), list(s)] for c, s in self.boxes],
               "start": None if self.start is None else list(self.start),
               "goal": None if self.goal is None else list(self.goal)}
        return json.loads(json.dumps(out))   # tuples -> lists

    def write(self, directory) -> Path:
        """Write ``<name>.yaml``, ``<name>.pgm`` and ``<name>.json`` into
        ``directory``; returns the YAML's path (``cmd-drake navigate`` reads
        it; `load_map` gives back ``omap``, digest included)."""
        from PIL import Image
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        name = self.omap.name
        image = np.where(self.omap.occupied[::-1], 0, 254).astype(np.uint8)   # row 0 at the top
        Image.fromarray(image, mode="L").save(d / f"{name}.pgm")
        (d / f"{name}.yaml").write_text(self.yaml_text())
        (d / f"{name}.json").write_text(json.dumps(self.layout(), indent=1) + "\n")
        return d / f"{name}.yaml"

    def navigate_args(self) -> list:
        """``["--start", "X,Y,PHI", "--goal", "X,Y,PHI"]`` for ``cmd-drake navigate``."""
        return ["--start", ",".join(f"{v:.4f}" for v in self.start),
                "--goal", ",".join(f"{v:.4f}" for v in self.goal)]


def _yaml_text(name, resolution, origin) -> str:
    return (f"# {name}: written by cmd_drake.navigation.generate (ROS map_server convention)\n"
            f"image: {name}.pgm\nresolution: {resolution!r}\n"
            f"origin: [{float(origin[0])!r}, {float(origin[1])!r}, 0.0]\n"
            f"occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n")


def _check_size(width, height, resolution):
    for name, v in (("width", width), ("height", height), ("resolution", resolution)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v <= 0:
            raise ScenarioError(f"{name}: must be a positive number, got {v!r}")
    cols, rows = width / resolution, height / resolution
    if abs(cols - round(cols)) > 1e-6 or abs(rows - round(rows)) > 1e-6:
        raise ScenarioError(f"resolution: {resolution:g} m must divide the width {width:g} m "
                            f"and the height {height:g} m")
    if round(cols) * round(rows) > 25_000_000:
        raise ScenarioError(f"resolution: {resolution:g} m gives more than 25e6 cells")
    return int(round(cols)), int(round(rows))


def _inside_convex(poly, px, py, tol=1e-9):
    """Which points (px, py) lie in the counter-clockwise convex polygon ``poly``."""
    P = np.asarray(poly, float)
    inside = np.ones(np.shape(px), bool)
    for a, b in zip(P, np.roll(P, -1, axis=0)):
        inside &= (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= -tol
    return inside


def build_map(width: float, height: float, resolution: float, walls=(), boxes=(),
              origin=(0.0, 0.0), name: str = "map", start=None, goal=None,
              seed=None) -> GeneratedMap:
    """Rasterise walls with doors and boxes into an occupancy grid.

    Parameters
    ----------
    width, height, resolution : float
        The map's extent and cell size (m); ``resolution`` divides both.
    walls : list of Wall
        A cell is a wall's when its centre lies in the wall's band (within
        half the thickness of the centre line, within ``clip`` or the
        extended segment) and outside its doors (along the wall, within half
        a door's width of its centre).
    boxes : list of ((cx, cy), (sx, sy))
        Axis-aligned boxes; a cell is a box's when its centre lies inside.
    origin : (x, y)
        The map's lower-left corner.
    name : str
        The map's name (its files' stem).
    start, goal : (x, y, phi), optional
    seed : int, optional
        Recorded in the result.

    Returns
    -------
    GeneratedMap
    """
    from cmd_drake.navigation.maps import grid_map
    cols, rows = _check_size(width, height, resolution)
    x0, y0 = float(origin[0]), float(origin[1])
    xs = x0 + (np.arange(cols) + 0.5) * resolution
    ys = y0 + (np.arange(rows) + 0.5) * resolution
    X, Y = np.meshgrid(xs, ys)
    occ = np.zeros((rows, cols), bool)
    for w in walls:
        p0 = np.asarray(w.p0, float)
        L = w.length
        if not L > 0 or not w.thickness > 0:
            raise ScenarioError(f"wall {w.p0} -> {w.p1}: needs a positive length and thickness")
        u = (np.asarray(w.p1, float) - p0) / L
        n = np.array([-u[1], u[0]])
        s = (X - p0[0]) * u[0] + (Y - p0[1]) * u[1]
        t = (X - p0[0]) * n[0] + (Y - p0[1]) * n[1]
        band = np.abs(t) <= 0.5 * w.thickness
        if w.clip is not None:
            band &= _inside_convex(w.clip, X, Y)
        else:
            band &= (s >= -0.5 * w.thickness) & (s <= L + 0.5 * w.thickness)
        for d in w.doors:
            band &= ~(np.abs(s - d.offset) < 0.5 * d.width)
        occ |= band
    for (cx, cy), (sx, sy) in boxes:
        occ |= (np.abs(X - cx) <= 0.5 * sx) & (np.abs(Y - cy) <= 0.5 * sy)
    text = _yaml_text(name, resolution, (x0, y0))
    omap = grid_map(occ, resolution, (x0, y0), name=name, source=f"{name}.yaml", text=text)
    return GeneratedMap(omap, list(walls), [(tuple(c), tuple(s)) for c, s in boxes],
                        start=None if start is None else tuple(map(float, start)),
                        goal=None if goal is None else tuple(map(float, goal)), seed=seed)


# -- the random layout ----------------------------------------------------------------

def _split(poly, normal, c):
    """The two halves ``normal . x <= c`` and ``>= c`` of a convex polygon, and
    the chord between them (its two ends), or None."""
    P = np.asarray(poly, float)
    d = P @ normal - c
    lo, hi, chord = [], [], []
    for i in range(len(P)):
        a, b, da, db = P[i], P[(i + 1) % len(P)], d[i], d[(i + 1) % len(P)]
        if da <= 0:
            lo.append(a)
        if da >= 0:
            hi.append(a)
        if da * db < 0:
            q = a + (b - a) * (da / (da - db))
            lo.append(q)
            hi.append(q)
            chord.append(q)
        elif da == 0:
            chord.append(a)
    if len(chord) != 2 or len(lo) < 3 or len(hi) < 3:
        return None
    return np.array(lo), np.array(hi), (chord[0], chord[1])


def _min_width(poly):
    """The least width of a convex polygon (its extent across each edge's normal)."""
    P = np.asarray(poly, float)
    best = math.inf
    for a, b in zip(P, np.roll(P, -1, axis=0)):
        e = b - a
        nrm = np.hypot(*e)
        if nrm < 1e-12:
            continue
        proj = P @ (np.array([-e[1], e[0]]) / nrm)
        best = min(best, float(proj.max() - proj.min()))
    return best


def _area(poly):
    P = np.asarray(poly, float)
    x, y = P[:, 0], P[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _segment_distance(p, a, b):
    p, a, b = (np.asarray(v, float) for v in (p, a, b))
    e = b - a
    t = np.clip(np.dot(p - a, e) / max(np.dot(e, e), 1e-18), 0.0, 1.0)
    return float(np.hypot(*(p - a - t * e)))


def _draw_wall(rng, rooms, walls, kind, r, door_width, wall_thickness, min_room):
    """One wall of ``kind`` (``"x"``, ``"y"`` or ``"oblique"``) with its door,
    splitting one of ``rooms`` (in place) clear of the doors of ``walls``; None
    when 200 draws find no room for it."""
    for _attempt in range(200):
        areas = np.array([_area(p) for p in rooms])
        k = int(rng.choice(len(rooms), p=areas / areas.sum()))
        room = rooms[k]
        n_t = max(1, int(round(rng.uniform(*wall_thickness) / r)))
        lo, hi = room.min(axis=0), room.max(axis=0)
        if kind in ("x", "y"):   # y = c (x = c), the band on cell edges, inside the room
            across = 1 if kind == "x" else 0
            normal = np.eye(2)[across]
            first = math.ceil((lo[across] + min_room) / r - 1e-9)
            last = math.floor((hi[across] - min_room) / r + 1e-9) - n_t
            if last < first:
                continue
            c = (rng.integers(first, last + 1) + 0.5 * n_t) * r
        else:
            a = math.radians(rng.uniform(15.0, 75.0)) + (math.pi / 2 if rng.random() < 0.5
                                                         else 0.0)
            normal = np.array([-math.sin(a), math.cos(a)])
            c = float(np.dot(normal, rng.uniform(lo, hi)))
        cut = _split(room, normal, c)
        if cut is None:
            continue
        a_half, b_half, (q0, q1) = cut
        if min(_min_width(a_half), _min_width(b_half)) < min_room:
            continue
        if any(_segment_distance(dc, q0, q1) < 0.5 for w in walls for dc in w.door_centers()):
            continue   # keep clear of the doors cut so far
        L = float(np.hypot(*(q1 - q0)))
        u = (q1 - q0) / L
        dw = float(rng.uniform(*door_width))
        room_for_door = L - 2 * JAMB - dw
        if room_for_door < 0:
            continue
        off = JAMB + 0.5 * dw + float(rng.uniform(0.0, room_for_door))
        if kind != "oblique":   # the jambs on cell edges, the width whole cells
            axis = 0 if kind == "x" else 1
            n_lo = math.ceil(door_width[0] / r - 1e-9)
            n_hi = math.floor(door_width[1] / r + 1e-9)
            n_w = int(min(max(round(dw / r), n_lo), n_hi))
            if n_w < n_lo:
                raise ScenarioError(f"door_width: {door_width} holds no whole number of "
                                    f"{r:g} m cells")
            dw = n_w * r
            lower = round((q0[axis] + u[axis] * off - 0.5 * dw) / r) * r   # a cell edge
            off = (lower + 0.5 * dw - q0[axis]) / u[axis]
            if not (JAMB <= off - 0.5 * dw and off + 0.5 * dw <= L - JAMB):
                continue
        wall = Wall(tuple(map(float, q0)), tuple(map(float, q1)), n_t * r if kind != "oblique"
                    else float(rng.uniform(*wall_thickness)), [Door(float(off), float(dw))],
                    clip=room.tolist())
        rooms[k:k + 1] = [a_half, b_half]
        return wall
    return None


def _room_hops(rooms, walls):
    """``(graph, hops)``: which rooms a door joins (room index -> set of
    indices) and the fewest doors ``hops[(i, j)]`` between two connected
    rooms."""
    graph = {i: set() for i in range(len(rooms))}
    for w in walls:
        u = (np.asarray(w.p1) - np.asarray(w.p0)) / w.length
        n = np.array([-u[1], u[0]])
        for dc in w.door_centers():
            sides = []
            for sgn in (-1.0, 1.0):
                q = np.asarray(dc) + sgn * (0.5 * w.thickness + 0.05) * n
                sides.append(next((i for i, p in enumerate(rooms)
                                   if _inside_convex(p, q[0], q[1])), None))
            if None not in sides and sides[0] != sides[1]:
                graph[sides[0]].add(sides[1])
                graph[sides[1]].add(sides[0])
    hops = {}
    for i in graph:
        seen, frontier, h = {i: 0}, [i], 0
        while frontier:
            h += 1
            frontier = [j for f in frontier for j in graph[f] if j not in seen]
            for j in frontier:
                seen[j] = h
        for j, hj in seen.items():
            hops[(i, j)] = hj
    return graph, hops


def generate_map(seed: int, width: float = 5.0, height: float = 4.0, resolution: float = 0.02,
                 *, n_walls: int | None = None, door_width=(0.12, 0.40), oblique: float = 0.2,
                 wall_thickness=(0.06, 0.12), n_boxes: int | None = None,
                 box_size=(0.15, 0.6), min_room: float = 0.8, clearance: float | None = None,
                 name: str | None = None) -> GeneratedMap:
    """A random map of rooms, walls with one door each, and boxes; deterministic per seed.

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``.
    width, height, resolution : float
        Extent and cell size (m); ``resolution`` divides both.
    n_walls : int, optional
        Number of walls (default: 1 to 3, drawn).
    door_width : (lo, hi)
        Range (m) of the doors' widths, drawn uniformly (an axis-aligned
        door's is rounded to whole cells inside the range).
    oblique : float
        Probability that a wall is oblique (15 to 75 deg off the axes);
        otherwise it is along x or along y with equal probability.
    wall_thickness : (lo, hi)
        Range (m) of the walls' thickness.
    n_boxes : int, optional
        Number of boxes (default: 0 to 5, drawn); none within 0.5 m of a door.
    box_size : (lo, hi)
        Range (m) of a box's sides.
    min_room : float
        Least width (m) of a room.
    clearance : float, optional
        Least distance (m) from the start and the goal to an obstacle
        (default: the prototype's footprint half-diagonal, margin and lean
        included, plus 3 cm, so it can turn on the spot there).
    name : str, optional
        The map's name (default ``gen_<seed>``).

    Returns
    -------
    GeneratedMap
        With ``start`` and ``goal`` in the two rooms the most doors apart
        (their headings drawn in [-pi, pi)).

    Raises
    ------
    ScenarioError
        A bad size or range, or no free place for the start and the goal.
    """
    from scipy.ndimage import distance_transform_edt
    cols, rows = _check_size(width, height, resolution)
    for key, (lo, hi) in (("door_width", door_width), ("wall_thickness", wall_thickness),
                          ("box_size", box_size)):
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ScenarioError(f"{key}: must be a range 0 < lo <= hi, got {(lo, hi)!r}")
    if not 0.0 <= oblique <= 1.0:
        raise ScenarioError(f"oblique: must be a probability in [0, 1], got {oblique!r}")
    if clearance is None:
        from cmd_drake.model_file import footprint_box
        from cmd_drake.params import CmdParameters
        fw, fd, _ = footprint_box(CmdParameters.prototype(), 0.01, 0.03)
        clearance = 0.5 * math.hypot(fw, fd) + 0.03
    rng = np.random.default_rng(seed)
    r = resolution
    rooms = [np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])]
    walls: list[Wall] = []
    n_walls = int(rng.integers(1, 4)) if n_walls is None else int(n_walls)
    for _ in range(n_walls):
        kind = "oblique" if rng.random() < oblique else ("x" if rng.random() < 0.5 else "y")
        wall = _draw_wall(rng, rooms, walls, kind, r, door_width, wall_thickness, min_room)
        if wall is not None:   # else no room left for a wall of this kind
            walls.append(wall)
    # boxes, clear of the doors
    boxes = []
    n_boxes = int(rng.integers(0, 6)) if n_boxes is None else int(n_boxes)
    doors = [dc for w in walls for dc in w.door_centers()]
    for _ in range(n_boxes):
        for _attempt in range(100):
            sx, sy = (round(v / r) * r for v in rng.uniform(*box_size, size=2))
            sx, sy = max(sx, r), max(sy, r)
            cx = (rng.integers(0, cols - round(sx / r) + 1)) * r + 0.5 * sx
            cy = (rng.integers(0, rows - round(sy / r) + 1)) * r + 0.5 * sy
            near = any(max(abs(dx - cx) - 0.5 * sx, 0.0) ** 2
                       + max(abs(dy - cy) - 0.5 * sy, 0.0) ** 2 < 0.5 ** 2 for dx, dy in doors)
            if not near:
                boxes.append(((float(cx), float(cy)), (float(sx), float(sy))))
                break
    name = f"gen_{seed}" if name is None else name
    built = build_map(width, height, r, walls, boxes, name=name, seed=seed)
    # the start and the goal: the two rooms the most doors apart
    occ = built.omap.occupied
    dist = distance_transform_edt(~np.pad(occ, 1, constant_values=True)) * r
    dist = dist[1:-1, 1:-1] - 0.5 * r   # to the nearest occupied cell's edge (or the border)
    xs, ys = (np.arange(cols) + 0.5) * r, (np.arange(rows) + 0.5) * r
    X, Y = np.meshgrid(xs, ys)
    ok = dist >= clearance
    room_of = [ok & _inside_convex(p, X, Y, tol=-1e-9) for p in rooms]
    graph, hops = _room_hops(rooms, walls)
    pairs = sorted(hops, key=lambda ij: (-hops[ij], ij))
    pairs += [(i, j) for i in graph for j in graph if (i, j) not in hops]   # not connected
    for i, j in pairs:
        if not (room_of[i].any() and room_of[j].any()):
            continue
        if i == j and np.count_nonzero(room_of[i]) < 2:
            continue
        a = rng.choice(np.flatnonzero(room_of[i]))
        far = room_of[j].ravel().copy()
        if i == j:   # one room: the goal in the farther half from the start
            d2 = (X.ravel() - X.ravel()[a]) ** 2 + (Y.ravel() - Y.ravel()[a]) ** 2
            far &= d2 >= np.quantile(d2[far], 0.5)
        b = rng.choice(np.flatnonzero(far))
        phis = rng.uniform(-math.pi, math.pi, size=2)
        built.start = (float(X.ravel()[a]), float(Y.ravel()[a]), float(phis[0]))
        built.goal = (float(X.ravel()[b]), float(Y.ravel()[b]), float(phis[1]))
        return built
    raise ScenarioError(f"seed {seed}: no free place {clearance:.2f} m from the obstacles for "
                        f"the start and the goal")
