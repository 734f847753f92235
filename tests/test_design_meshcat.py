"""The acceleration sets of thesis 3.3.5 as a meshcat scene
(cmd_drake/design/meshcat_sets.py): the standalone HTML holds one closed,
outward-wound triangle mesh per set whose volume is the set's, and it renders
in headless chromium."""

import math
import tempfile
import unittest
from pathlib import Path

import numpy as np

from cmd_drake.design import meshcat_sets as MS, sets as S


def _mesh_volume(V, F):
    """Signed volume of a closed triangle mesh (divergence theorem): positive
    when every face is wound outward."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


class AccelSetsHtmlTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.html = Path(cls.tmp.name) / "accel_sets.html"
        cls.record = MS.write_accel_sets_html(cls.html)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_hull_mesh_is_closed_and_outward(self):
        V = S.maximal_set_vertices(np.random.default_rng(0).normal(size=(3, 5)), 0.2)
        Vm, Fm = MS.hull_mesh(V)
        self.assertEqual(Vm.shape[0], 3)
        self.assertEqual(Fm.shape[1], 2 * Vm.shape[1] - 4)   # a closed triangulated sphere
        self.assertAlmostEqual(_mesh_volume(Vm.T, Fm.T), S.hull_volume(V), delta=1e-9 * S.hull_volume(V))

    def test_html_holds_each_set_as_a_mesh_of_its_volume(self):
        from tests.test_visualization import html_commands
        self.assertEqual(sorted(p.name for p in self.html.parent.iterdir()), ["accel_sets.html"])
        cmds = html_commands(self.html.read_text())
        objects = {c["path"]: c["object"] for c in cmds
                   if isinstance(c, dict) and c.get("type") == "set_object"}
        scale = np.array(self.record["scale"])
        to_volume = np.prod(scale / MS.HALF_SIZE)
        for label in MS.PANELS:
            name = "/drake/accel_sets/" + label.replace(": ", "_").replace(",", "_")
            self.assertIn(f"{name}/ddphi_0_plane", objects)
            for kind in ("maximal", "least_squares"):
                with self.subTest(label=label, kind=kind):
                    geo = objects[f"{name}/{kind}"]["geometries"][0]
                    self.assertEqual(geo["type"], "BufferGeometry")
                    pos = geo["data"]["attributes"]["position"]["array"][2]
                    idx = geo["data"]["index"]["array"][2]
                    V = np.frombuffer(pos, dtype="<f4").reshape(-1, 3).astype(float)
                    F = np.frombuffer(idx, dtype="<u4").reshape(-1, 3)
                    vol = _mesh_volume(V, F) * to_volume
                    want = self.record["panels"][label]["volumes"][kind]
                    self.assertAlmostEqual(vol, want, delta=1e-5 * want)
        # the prototype's sets (README: maximal 10214, least-squares 6809)
        v = self.record["panels"]["4: a,-a,a,-a"]["volumes"]
        self.assertAlmostEqual(v["maximal"], 10214, delta=1)
        self.assertAlmostEqual(v["least_squares"], 6809, delta=1)
        self.assertTrue(all(math.isfinite(s) and s > 0 for s in scale))

    def test_renders_in_headless_chromium(self):
        from tests.test_visualization import _chromium, screenshot
        chromium = _chromium()
        if chromium is None:
            self.skipTest("chromium is not installed (apt-get install chromium); the CI installs it")
        img = screenshot(self.html, Path(self.tmp.name) / "shot.png", 2000, chromium)
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        blue = int(np.count_nonzero((b - r > 0.2) & (b - g > 0.15)))
        self.assertGreater(blue, 3000)   # the four panels' sets are on screen


if __name__ == "__main__":
    unittest.main()
