"""Teleoperation (issue 10, item 5): sliders set through the Meshcat API drive the
CMD where commanded, upright and within the torque limits, under the MPC and
under the body-velocity backstepping controller."""

import unittest

import numpy as np

from cmd_drake.control.qp_solvers import solver_available
from cmd_drake.runner import _recording_meshcat
from cmd_drake.systems.teleop import SLIDERS, STOP_BUTTON, ZERO_BUTTON
from cmd_drake.teleop import run_teleop, teleop_scenario


class TeleopTest(unittest.TestCase):

    def setUp(self):
        self.meshcat = _recording_meshcat()  # the process's one Meshcat (localhost)

    def tearDown(self):
        for name, _, _ in SLIDERS:
            if name in self.meshcat.GetSliderNames():
                self.meshcat.DeleteSlider(name)
        for name in (STOP_BUTTON, ZERO_BUTTON):
            if name in self.meshcat.GetButtonNames():
                self.meshcat.DeleteButton(name)
        self.meshcat.Delete()

    def _drive(self, controller, values, start, duration):
        def on_chunk(simulator, source):
            if simulator.get_context().get_time() >= start - 1e-9:
                for name, v in values.items():
                    self.meshcat.SetSliderValue(name, v)
        return run_teleop(self.meshcat, controller, duration=duration, realtime_rate=0.0,
                          on_chunk=on_chunk)

    @unittest.skipUnless(solver_available("daqp"), "daqp is not installed")
    def test_mpc_follows_the_sliders(self):
        r = self._drive("mpc", {"vy": 0.3, "vx": 0.2}, start=0.5, duration=5.0)
        s = r.summary
        self.assertTrue(s["upright"])
        self.assertLessEqual(s["max_abs_tau_Nm"], 0.1)
        ref = r.references[-1]
        # The pose the sliders moved: 0.3 m/s in y and 0.2 in x for ~4.5 s.
        self.assertAlmostEqual(ref[1], 0.3 * 4.5, delta=0.05)
        self.assertAlmostEqual(ref[0], 0.2 * 4.5, delta=0.05)
        # The robot follows it (the MPC holds the pose: a lag of well under a metre).
        self.assertGreater(r.states[-1, 1], 0.6 * ref[1])
        self.assertLess(np.linalg.norm(r.states[-1, :2] - ref[:2]), 0.5)

    def test_backstepping_follows_the_velocity(self):
        r = self._drive("backstepping", {"vx": 0.3}, start=0.2, duration=3.0)
        s = r.summary
        self.assertTrue(s["upright"])
        self.assertLessEqual(s["max_abs_tau_Nm"], 0.1845 + 1e-12)
        self.assertAlmostEqual(r.states[-1, 4], 0.3, delta=0.03)

    def test_stop_button_and_scenario(self):
        sc = teleop_scenario("mpc")
        self.assertEqual(sc.reference.type, "teleop")
        with self.assertRaises(ValueError):
            teleop_scenario("lqr")

        class FakeMeshcat:
            """Counts a Stop click after the first reading."""

            def __init__(self):
                self.sliders, self.buttons, self.reads = {}, {}, 0

            def GetSliderNames(self):
                return list(self.sliders)

            def GetButtonNames(self):
                return list(self.buttons)

            def AddSlider(self, name, lo, hi, step, value, dec, inc):
                self.sliders[name] = value

            def AddButton(self, name, key):
                self.buttons[name] = 0

            def GetSliderValue(self, name):
                self.reads += 1
                if self.reads > 3:
                    self.buttons[STOP_BUTTON] = 1
                return self.sliders[name]

            def SetSliderValue(self, name, v):
                self.sliders[name] = v

            def GetButtonClicks(self, name):
                return self.buttons.get(name, 0)

        from cmd_drake.systems.teleop import MeshcatTeleop
        from pydrake.systems.analysis import Simulator
        fake = FakeMeshcat()
        src = MeshcatTeleop(fake)
        self.assertFalse(src.stop_requested())
        Simulator(src).AdvanceTo(0.1)
        self.assertTrue(src.stop_requested())


if __name__ == "__main__":
    unittest.main()
