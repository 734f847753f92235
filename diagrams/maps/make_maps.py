"""Write the navigation maps of this folder (run from the repository root):

    python diagrams/maps/make_maps.py

``corridor_door``: a 5 m x 1.2 m corridor (map_server PGM, 2 cm cells) cut by
a 0.1 m wall at x = 2.5 m with a door 0.22 m wide, narrower than the robot's
0.334 m width; ``cluttered_room``: a 10 m x 10 m room (map_server PNG, 5 cm
cells) with tables, a sofa and pillars; ``shelf_aisle``: a box list, a 6 m x
6 m store whose shelves leave a 0.7 m aisle with a 90 deg turn.
``tests/test_navigation.py`` checks that the files are what this script writes.
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _grid(width, height, res):
    return np.zeros((int(round(height / res)), int(round(width / res))), dtype=bool)


def _fill(occ, res, x0, y0, x1, y1):
    """Occupy the cells whose centres lie in [x0, x1] x [y0, y1] (row 0 at y = 0)."""
    rows, cols = occ.shape
    xs = (np.arange(cols) + 0.5) * res
    ys = (np.arange(rows) + 0.5) * res
    occ[np.ix_((ys >= y0) & (ys <= y1), (xs >= x0) & (xs <= x1))] = True


def _write_grid(name, occ, res, ext):
    from PIL import Image
    image = np.where(occ[::-1], 0, 254).astype(np.uint8)   # image row 0 at the top
    Image.fromarray(image, mode="L").save(HERE / f"{name}.{ext}")
    (HERE / f"{name}.yaml").write_text(
        f"# {name}: written by make_maps.py (ROS map_server convention)\n"
        f"image: {name}.{ext}\nresolution: {res}\norigin: [0.0, 0.0, 0.0]\n"
        f"occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n")


def corridor_door():
    res = 0.02
    occ = _grid(5.0, 1.2, res)
    _fill(occ, res, 2.445, 0.0, 2.555, 0.475)     # the door spans y in [0.48, 0.70]: 0.22 m
    _fill(occ, res, 2.445, 0.705, 2.555, 1.2)
    _write_grid("corridor_door", occ, res, "pgm")


def cluttered_room():
    res = 0.05
    occ = _grid(10.0, 10.0, res)
    for x0, y0, x1, y1 in [(2.0, 2.0, 3.2, 2.8),     # table
                           (5.0, 1.0, 5.4, 4.0),     # partition
                           (7.0, 2.5, 8.5, 3.5),     # desk
                           (1.5, 5.0, 2.0, 5.5),     # pillars
                           (4.0, 6.0, 4.5, 6.5),
                           (3.0, 8.0, 6.0, 8.8),     # sofa
                           (7.5, 6.0, 8.2, 7.8),     # shelf
                           (0.0, 4.0, 1.0, 4.4)]:    # cupboard on the wall
        _fill(occ, res, x0, y0, x1, y1)
    _write_grid("cluttered_room", occ, res, "png")


def shelf_aisle():
    shelves = [((1.75, 2.6), (3.5, 4.4)),    # left block: aisle x in [3.5, 4.2] up to y = 5.2
               ((5.1, 2.0), (1.8, 4.0)),     # right block
               ((2.9, 5.95), (5.8, 0.3)),    # back shelf: the aisle turns left at y in [4.8, 5.8]
               ((0.25, 5.2), (0.5, 0.8))]
    lines = ["# shelf_aisle: written by make_maps.py (box list)",
             "bounds: [0.0, 0.0, 6.0, 6.1]", "boxes:"]
    lines += [f"  - {{center: [{c[0]}, {c[1]}], size: [{s[0]}, {s[1]}]}}" for c, s in shelves]
    (HERE / "shelf_aisle.yaml").write_text("\n".join(lines) + "\n")


def main():
    corridor_door()
    cluttered_room()
    shelf_aisle()


if __name__ == "__main__":
    main()
