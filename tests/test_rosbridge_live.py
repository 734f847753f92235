"""``cmd-drake run --foxglove``: a WebSocket client on 127.0.0.1 speaking the
Foxglove WebSocket protocol subscribes to every advertised channel of a short
run and receives their messages (decoded with mcap_ros2 from the advertised
schemas)."""

import asyncio
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import time
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


async def _listen(url: str, proc, seconds: float):
    """(advertised channels by id, {channel id: [payload, ...]}, the server's
    status messages): subscribe to every channel as it is advertised, collect
    message data until the run ends (and ``seconds`` at most)."""
    import websockets
    channels, received, status = {}, {}, []
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.5)
            except asyncio.TimeoutError:
                if proc.poll() is not None:
                    break
                continue
            except websockets.ConnectionClosed:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "status":
                    status.append(msg)
                if msg.get("op") == "advertise":
                    new = [c for c in msg["channels"] if c["id"] not in channels]
                    channels.update({c["id"]: c for c in new})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"], "channelId": c["id"]} for c in new]}))
            elif frame and frame[0] == 1:    # message data: op, subscription, time, payload
                sub, _ = struct.unpack_from("<IQ", frame, 1)
                received.setdefault(sub, []).append(bytes(frame[13:]))
    return channels, received, status


class FoxgloveLiveTest(unittest.TestCase):

    def test_a_client_receives_the_advertised_topics(self):
        from mcap_ros2._dynamic import generate_dynamic
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, PYTHONPATH=str(ROOT))
            proc = subprocess.Popen(
                [sys.executable, "-m", "cmd_drake", "run", "diagrams/gap_navigation.yaml",
                 "--duration", "1.5", "--foxglove", "--foxglove-port", "0", "--out",
                 f"{tmp}/out", "-q"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                stderr=subprocess.PIPE, text=True)
            try:
                line = proc.stdout.readline()
                m = re.search(r"ws://127\.0\.0\.1:(\d+)", line)
                self.assertIsNotNone(m, line + proc.stderr.read() if proc.poll() else line)
                channels, received, status = asyncio.run(_listen(m.group(0), proc, 120.0))
                out, err = proc.communicate(timeout=120)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
            self.assertEqual(proc.returncode, 0, err)
            self.assertTrue((Path(tmp) / "out" / "run.mcap").is_file())
        topics = {c["topic"]: c for c in channels.values()}
        for topic, typename in (("/tf", "tf2_msgs/msg/TFMessage"),
                                ("/joint_states", "sensor_msgs/msg/JointState"),
                                ("/ground_truth/odom", "nav_msgs/msg/Odometry"),
                                ("/odom", "nav_msgs/msg/Odometry"),
                                ("/imu/data", "sensor_msgs/msg/Imu"),
                                ("/cmd_torque", "std_msgs/msg/Float64MultiArray"),
                                ("/robot_description", "std_msgs/msg/String")):
            with self.subTest(topic=topic):
                c = topics[topic]
                self.assertEqual((c["schemaName"], c["encoding"], c["schemaEncoding"]),
                                 (typename, "cdr", "ros2msg"))
                payloads = received.get(c["id"], [])
                self.assertTrue(payloads, f"no message on {topic}")
                decode = generate_dynamic(typename, c["schema"])[typename]
                decoded = [decode(p) for p in payloads]
                if topic == "/ground_truth/odom":
                    stamps = [d.header.stamp.sec + 1e-9 * d.header.stamp.nanosec
                              for d in decoded]
                    self.assertEqual(stamps, sorted(stamps))
                    self.assertGreater(stamps[-1], 1.0)       # the run's last second too
                if topic == "/robot_description":
                    self.assertIn("<robot", decoded[0].data)
        # every log sample of the 1.5 s at 100 Hz, none refused or dropped
        self.assertEqual(len(received[topics["/tf"]["id"]]), 151)
        self.assertEqual([m for m in status if m.get("level", 0) >= 2], [])


if __name__ == "__main__":
    unittest.main()
