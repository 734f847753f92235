"""The thesis-style tracking figures (`cmd_drake.visualization.tracking`) take a run's
result and the planned reference as arguments and write PNGs."""

import math
import tempfile
import unittest
from pathlib import Path
from types import SimpleNamespace

from cmd_drake.params import CmdParameters
from cmd_drake.planning.trajectory import ReferenceTrajectory, Waypoint
from cmd_drake.visualization.tracking import plot_top_view, plot_tracking


class TrackingFiguresTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        wps = [Waypoint(0, 0, 0, 0, at_rest=True), Waypoint(1, 0, 0.5, math.pi / 2, at_rest=True)]
        cls.ref = ReferenceTrajectory.from_waypoints(wps, rate_hz=200.0)
        t = cls.ref.times
        states = cls.ref.states + 0.001
        cls.result = SimpleNamespace(
            times=t, states=states, torque_times=t, torques=cls.ref.tau,
            scenario=SimpleNamespace(name="unit", plant=CmdParameters.prototype()))

    def test_both_figures_are_written(self):
        with tempfile.TemporaryDirectory() as d:
            p1 = plot_tracking(self.result, self.ref, Path(d) / "tracking.png")
            p2 = plot_top_view(self.result, self.ref, [((0.4, 0.25), (0.1, 0.5))],
                               Path(d) / "sub" / "top_view.png", n_footprints=3)
            for p in (p1, p2):
                with self.subTest(figure=p.name):
                    self.assertTrue(p.is_file())
                    self.assertEqual(p.read_bytes()[:8], b"\x89PNG\r\n\x1a\n")


if __name__ == "__main__":
    unittest.main()
