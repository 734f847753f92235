"""2D maps for navigation: ROS ``map_server`` occupancy grids and box lists.

Two YAML formats are read by `load_map`:

Occupancy grid (the ROS ``map_server`` convention)::

    image: corridor.pgm        # PGM/PNG, relative to the YAML file (read with Pillow)
    resolution: 0.05           # m per pixel
    origin: [0.0, 0.0, 0.0]    # pose (x, y, yaw) of the lower-left pixel; yaw must be 0
    occupied_thresh: 0.65      # occupancy probability above which a pixel is occupied
    free_thresh: 0.196         # ... below which it is free (in between: unknown)
    negate: 0                  # 0: white is free, black occupied; 1: the reverse
    mode: trinary              # optional; only trinary is read

A pixel of value v (0..255, the image converted to grey) has occupancy
``p = (255 - v) / 255`` (``negate: 1``: ``p = v / 255``), as in
``map_server``; unknown pixels count as occupied (the planner never enters
space it does not know).  Occupied pixels are merged into axis-aligned boxes
(`grid_to_boxes`: runs along a row, stacked over rows).

Box list::

    bounds: [0.0, 0.0, 4.0, 3.0]          # xmin, ymin, xmax, ymax (m)
    boxes:
      - {center: [2.0, 1.5], size: [0.1, 3.0]}

In both, the map's rectangle is closed by four walls just outside it
(`OccupancyMap.boxes` includes them), so a robot inside the map stays inside.
Every error is one line naming the file and the field.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cmd_drake.errors import ScenarioError

__all__ = ["BORDER_THICKNESS", "OccupancyMap", "grid_map", "grid_to_boxes", "load_map"]

#: Thickness (m) of the walls that close the map's rectangle.
BORDER_THICKNESS = 0.1

_GRID_KEYS = {"image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate", "mode"}
_BOX_KEYS = {"bounds", "boxes"}


@dataclass
class OccupancyMap:
    """A 2D map: its rectangle and its obstacles as axis-aligned boxes.

    Attributes
    ----------
    bounds : (xmin, ymin, xmax, ymax)
        The map's rectangle (m).
    obstacles : list of (center_xy, size_xy)
        The obstacles inside it (m).
    name : str
        The file's stem.
    source : str
        The file it was read from.
    occupied : (rows, cols) bool array or None
        The occupancy grid (row 0 at ``ymin``), for a ``map_server`` map.
    resolution : float or None
        m per cell of ``occupied``.
    digest : str
        SHA-256 of the map's content (the region cache's key).
    """

    bounds: tuple[float, float, float, float]
    obstacles: list[tuple[tuple[float, float], tuple[float, float]]] = field(default_factory=list)
    name: str = "map"
    source: str = ""
    occupied: np.ndarray | None = None
    resolution: float | None = None
    digest: str = ""

    @property
    def size(self) -> tuple[float, float]:
        """Extent ``(width, height)`` of the map (m)."""
        x0, y0, x1, y1 = self.bounds
        return x1 - x0, y1 - y0

    def border(self) -> list:
        """Four walls of `BORDER_THICKNESS` just outside the map's rectangle."""
        x0, y0, x1, y1 = self.bounds
        t = BORDER_THICKNESS
        w, h = x1 - x0 + 2 * t, y1 - y0
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        return [((cx, y0 - 0.5 * t), (w, t)), ((cx, y1 + 0.5 * t), (w, t)),
                ((x0 - 0.5 * t, cy), (t, h)), ((x1 + 0.5 * t, cy), (t, h))]

    @property
    def boxes(self) -> list:
        """Obstacles and border walls, ``[(center_xy, size_xy), ...]``."""
        return [(tuple(map(float, c)), tuple(map(float, s))) for c, s in self.obstacles] \
            + self.border()

    def contains(self, x, y) -> bool:
        """Whether ``(x, y)`` lies inside the map's rectangle."""
        x0, y0, x1, y1 = self.bounds
        return x0 <= x <= x1 and y0 <= y <= y1


def _fail(source, key, reason) -> ScenarioError:
    return ScenarioError(f"{source}: {key}: {reason}")


def _number(source, raw, key, lo=-math.inf, hi=math.inf, positive=False):
    v = raw.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _fail(source, key, f"must be a number, got {v!r}")
    v = float(v)
    if positive and not v > 0:
        raise _fail(source, key, f"must be positive, got {v:g}")
    if not lo <= v <= hi:
        raise _fail(source, key, f"must be in [{lo:g}, {hi:g}], got {v:g}")
    return v


def _vector(source, value, key, n):
    if not isinstance(value, (list, tuple)) or len(value) != n or not all(
            isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a)
            for a in value):
        raise _fail(source, key, f"must be a list of {n} numbers, got {value!r}")
    return [float(a) for a in value]


def load_map(filename) -> OccupancyMap:
    """Read a map YAML file (see the module docstring).

    Raises
    ------
    ScenarioError
        One line naming the file and the field: a missing or unreadable
        file or image, an unknown key, a bad value.
    """
    import yaml
    path = Path(filename).expanduser()
    source = str(filename)
    from cmd_drake.fileio import read_text
    if not path.is_file() and not path.is_dir():
        raise ScenarioError(f"{source}: no such map file")
    text = read_text(path, "map file", "YAML", ScenarioError)
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML: {' '.join(str(e).split())}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: a map must be a mapping with 'image' (map_server) or "
                            f"'boxes'")
    keys = set(raw)
    if "image" in raw:
        unknown = sorted(keys - _GRID_KEYS)
        if unknown:
            raise _fail(source, unknown[0], "unknown key of a map_server map")
        return _load_grid(path, source, raw, text)
    if "boxes" in raw or "bounds" in raw:
        unknown = sorted(keys - _BOX_KEYS)
        if unknown:
            raise _fail(source, unknown[0], "unknown key of a box map")
        return _load_boxes(path, source, raw, text)
    raise ScenarioError(f"{source}: a map needs 'image' (map_server) or 'bounds' and 'boxes'")


def _load_boxes(path, source, raw, text) -> OccupancyMap:
    if "bounds" not in raw:
        raise _fail(source, "bounds", "missing (xmin, ymin, xmax, ymax)")
    x0, y0, x1, y1 = _vector(source, raw["bounds"], "bounds", 4)
    if not (x1 > x0 and y1 > y0):
        raise _fail(source, "bounds", "need xmax > xmin and ymax > ymin")
    boxes = raw.get("boxes") or []
    if not isinstance(boxes, list):
        raise _fail(source, "boxes", "must be a list of {center, size}")
    obstacles = []
    for k, b in enumerate(boxes):
        where = f"boxes[{k}]"
        if not isinstance(b, dict) or set(b) - {"center", "size"} or "center" not in b \
                or "size" not in b:
            raise _fail(source, where, "must be a mapping of center [x, y] and size [sx, sy]")
        c = _vector(source, b["center"], f"{where}.center", 2)
        s = _vector(source, b["size"], f"{where}.size", 2)
        if min(s) <= 0:
            raise _fail(source, f"{where}.size", f"must be positive, got {s}")
        obstacles.append((tuple(c), tuple(s)))
    return OccupancyMap((x0, y0, x1, y1), obstacles, name=path.stem, source=source,
                        digest=hashlib.sha256(text.encode()).hexdigest())


def _load_grid(path, source, raw, text) -> OccupancyMap:
    for key in ("resolution", "origin", "occupied_thresh", "free_thresh", "negate"):
        if key not in raw:
            raise _fail(source, key, "missing (a map_server map needs image, resolution, "
                                     "origin, occupied_thresh, free_thresh, negate)")
    res = _number(source, raw, "resolution", positive=True)
    origin = _vector(source, raw["origin"], "origin", 3)
    if abs(origin[2]) > 1e-12:
        raise _fail(source, "origin", f"a rotated map (yaw {origin[2]:g}) is not supported")
    occ = _number(source, raw, "occupied_thresh", 0.0, 1.0)
    free = _number(source, raw, "free_thresh", 0.0, 1.0)
    if not free < occ:
        raise _fail(source, "free_thresh", f"must be below occupied_thresh ({occ:g}), "
                                           f"got {free:g}")
    negate = raw["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise _fail(source, "negate", f"must be 0 or 1, got {negate!r}")
    mode = raw.get("mode", "trinary")
    if mode != "trinary":
        raise _fail(source, "mode", f"only trinary maps are read, got {mode!r}")
    image = raw["image"]
    if not isinstance(image, str) or not image:
        raise _fail(source, "image", f"must name an image file, got {image!r}")
    image_path = (path.parent / image).expanduser()
    try:
        from PIL import Image, UnidentifiedImageError
        with Image.open(image_path) as im:
            grey = np.asarray(im.convert("L"), dtype=float)
    except FileNotFoundError:
        raise _fail(source, "image", f"no such file {image_path}") from None
    except (OSError, UnidentifiedImageError) as e:
        raise _fail(source, "image", f"cannot read {image_path}: {e}") from None
    p = grey / 255.0 if negate else (255.0 - grey) / 255.0
    occupied = ~(p < free)           # occupied and unknown
    occupied = occupied[::-1, :]     # row 0 at the bottom (y = origin y)
    return grid_map(occupied, res, (origin[0], origin[1]), name=path.stem, source=source,
                    text=text)


def grid_map(occupied, resolution: float, origin=(0.0, 0.0), name: str = "map",
             source: str = "", text: str = "") -> OccupancyMap:
    """The `OccupancyMap` of an occupancy grid, as `load_map` builds it.

    Parameters
    ----------
    occupied : (rows, cols) bool array
        Row 0 at the bottom (``y = origin[1]``); unknown cells count as occupied.
    resolution : float
        Cell size (m).
    origin : (x, y)
        Lower-left corner of cell (0, 0).
    name, source : str
        The map's name and the file it comes from.
    text : str
        The map's YAML text (with the grid, it makes the ``digest``: a map
        built here and the same map written and read back share their digest,
        so their region cache).
    """
    occupied = np.ascontiguousarray(occupied, dtype=bool)
    rows, cols = occupied.shape
    x0, y0 = float(origin[0]), float(origin[1])
    bounds = (x0, y0, x0 + cols * resolution, y0 + rows * resolution)
    digest = hashlib.sha256(text.encode() + np.packbits(occupied).tobytes()).hexdigest()
    return OccupancyMap(bounds, grid_to_boxes(occupied, resolution, (x0, y0)), name=name,
                        source=source, occupied=occupied, resolution=resolution, digest=digest)


def grid_to_boxes(occupied, resolution: float, origin=(0.0, 0.0)) -> list:
    """Cover the occupied cells of a grid by axis-aligned boxes.

    Runs of occupied cells along each row are stacked with identical runs of
    the rows above into one box, so a wall of any thickness is one box.

    Parameters
    ----------
    occupied : (rows, cols) bool array
        Row 0 at the bottom (``y = origin[1]``).
    resolution : float
        Cell size (m).
    origin : (x, y)
        Lower-left corner of cell (0, 0).

    Returns
    -------
    list of ((cx, cy), (sx, sy))
    """
    occ = np.asarray(occupied, dtype=bool)
    open_runs = {}   # (c0, c1) -> first row
    boxes = []

    def close(run, r0, r1):
        c0, c1 = run
        boxes.append(((origin[0] + 0.5 * (c0 + c1) * resolution,
                       origin[1] + 0.5 * (r0 + r1) * resolution),
                      ((c1 - c0) * resolution, (r1 - r0) * resolution)))

    for r in range(occ.shape[0] + 1):
        runs = set()
        if r < occ.shape[0]:
            row = np.concatenate([[False], occ[r], [False]])
            d = np.diff(row.astype(np.int8))
            runs = set(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))
        for run in list(open_runs):
            if run not in runs:
                close(run, open_runs.pop(run), r)
        for run in runs:
            open_runs.setdefault(run, r)
    return boxes
