"""Teleoperation (issue 10, item 5): sliders set through the Meshcat API drive the
CMD where commanded, upright and within the torque limits, under the MPC and
under the body-velocity backstepping controller; the Stop button, pressed the
way the browser presses it (the message the meshcat page sends over its
websocket, read from the control Drake's real Meshcat sends the page), ends
teleoperation cleanly."""

import base64
import os
import re
import socket
import struct
import unittest

import numpy as np

from cmd_drake.control.qp_solvers import solver_available
from cmd_drake.runner import _recording_meshcat
from cmd_drake.systems.teleop import SLIDERS, STOP_BUTTON, ZERO_BUTTON
from cmd_drake.teleop import run_teleop, teleop_scenario


class BrowserSocket:
    """A websocket client in the meshcat page's place (RFC 6455, stdlib only):
    it connects to Drake's Meshcat, receives what the page receives, and sends
    what the page sends."""

    def __init__(self, port):
        self.sock = socket.create_connection(("localhost", port), timeout=5.0)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: localhost:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                           f"Sec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(4096)
        head, _, self.buf = head.partition(b"\r\n\r\n")
        assert head.split(b"\r\n")[0].split()[1] == b"101", head

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("meshcat closed the websocket")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def frame(self):
        """The next message's payload (server frames are not masked)."""
        b0, b1 = self._read(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", self._read(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", self._read(8))[0]
        return self._read(n)

    def button_message(self, name, max_frames=200):
        """The (type, name) the page's callback for control ``name`` sends: the
        ``set_control`` message Drake sends carries it as JavaScript."""
        for _ in range(max_frames):
            payload = self.frame()
            if b"set_control" in payload and name.encode() in payload:
                m = re.search(rb"msgpack\.encode\(\{\s*'type': '(\w+)',\s*'name': '([^']+)'",
                              payload)
                if m and m.group(2).decode() == name:
                    return m.group(1).decode(), m.group(2).decode()
        raise AssertionError(f"no set_control for {name!r}")

    def send(self, payload: bytes):
        """One masked binary frame, as a browser sends it."""
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x82]) + (bytes([0x80 | n]) if n < 126 else
                                bytes([0x80 | 126]) + struct.pack(">H", n))
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def close(self):
        self.sock.close()


def msgpack_map(entries):
    """msgpack of a small map of short strings (what ``msgpack.encode`` gives)."""
    out = bytes([0x80 | len(entries)])
    for k, v in entries.items():
        for text in (k, v):
            b = text.encode()
            out += bytes([0xA0 | len(b)]) + b
    return out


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

    @unittest.skipUnless(solver_available("daqp"), "daqp is not installed")
    def test_stop_pressed_in_the_browser_ends_teleoperation(self):
        browser = {}
        stop_at = 2.0

        def on_chunk(simulator, source):
            t = simulator.get_context().get_time()
            if "socket" not in browser:   # the page connects once the controls exist
                browser["socket"] = BrowserSocket(self.meshcat.port())
                browser["message"] = browser["socket"].button_message(STOP_BUTTON)
            if t >= 0.5 - 1e-9:
                self.meshcat.SetSliderValue("vy", 0.3)
            if t >= stop_at - 1e-9 and "sent" not in browser:
                kind, name = browser["message"]
                browser["socket"].send(msgpack_map({"type": kind, "name": name}))
                browser["sent"] = t
                import time
                deadline = time.time() + 5.0   # the click arrives on Meshcat's thread
                while not source.stop_requested() and time.time() < deadline:
                    time.sleep(0.01)

        try:
            r = run_teleop(self.meshcat, "mpc", duration=10.0, realtime_rate=0.0,
                           on_chunk=on_chunk)
        finally:
            if "socket" in browser:
                browser["socket"].close()
        self.assertEqual(browser["message"], ("button", STOP_BUTTON))
        self.assertEqual(self.meshcat.GetButtonClicks(STOP_BUTTON), 1)
        # Ended by the click, within one chunk of it, not by the 10 s duration.
        self.assertLessEqual(r.times[-1], browser["sent"] + 0.05 + 1e-9)
        self.assertGreaterEqual(r.times[-1], stop_at - 1e-9)
        s = r.summary
        self.assertTrue(s["upright"])
        self.assertLessEqual(s["max_abs_tau_Nm"], 0.1)
        # It went where the slider sent it: +y at 0.3 m/s from t = 0.5 s.
        ref = r.references[-1]
        self.assertAlmostEqual(ref[1], 0.3 * 1.5, delta=0.05)
        self.assertGreater(r.states[-1, 1], 0.1)
        self.assertLess(abs(r.states[-1, 0]), 0.02)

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

        from pydrake.systems.analysis import Simulator

        from cmd_drake.systems.teleop import MeshcatTeleop
        fake = FakeMeshcat()
        src = MeshcatTeleop(fake)
        self.assertFalse(src.stop_requested())
        Simulator(src).AdvanceTo(0.1)
        self.assertTrue(src.stop_requested())


if __name__ == "__main__":
    unittest.main()
