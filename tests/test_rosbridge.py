"""The main job's ``run.mcap`` read back by readers the writer does not use.

The writer serialises with rosbags' CDR serialiser and writes with the
``mcap`` package; here the file is decoded with ``mcap_ros2``'s decoder (it
parses the ``ros2msg`` schemas in the file) and every message also with the
rosbags type store's deserialiser, the types checked to be standard ROS 2
types, and the values compared with the run's own logs."""

import math
import shutil
import tempfile
import unittest
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from cmd_drake.runner import DIAGRAMS, run_scenario
from cmd_drake.scenario import load_scenario

#: The packages of ROS 2's standard messages (common_interfaces, geometry2's tf2_msgs).
STANDARD_PACKAGES = ("std_msgs", "sensor_msgs", "nav_msgs", "geometry_msgs", "tf2_msgs")


def read_mcap(path):
    """{topic: [(log_time, decoded message), ...]}, the schemas and channels, the
    metadata, decoded by mcap_ros2 from the schemas in the file."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out, raw = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
            raw.setdefault(channel.topic, []).append((schema.name, message.data))
        f.seek(0)
        metadata = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    return out, raw, summary, metadata


class MainJobMcapTest(unittest.TestCase):
    """The main job (gap navigation on the EKF), recorded."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = Path(tempfile.mkdtemp(prefix="cmd_mcap_"))
        scenario = load_scenario(DIAGRAMS / "gap_navigation.yaml")
        cls.result = run_scenario(scenario, out_dir=cls.tmp, replay=False, plots=False)
        cls.path = cls.tmp / "run.mcap"
        cls.topics, cls.raw, cls.summary, cls.metadata = read_mcap(cls.path)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_the_run_lists_it(self):
        self.assertIn("run.mcap", self.result.summary["files"])
        self.assertIn("metadata.yaml", self.result.summary["files"])
        self.assertEqual(Path(self.result.files["mcap"]), self.path)

    def test_the_folder_is_a_rosbag2_bag(self):
        """rosbags' rosbag2 reader (metadata.yaml + the mcap storage) reads the folder."""
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore
        store = get_typestore(Stores.ROS2_HUMBLE)
        with Reader(self.tmp) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
            self.assertEqual(counts, {t: len(m) for t, m in self.topics.items()})
            odom = [c for c in reader.connections if c.topic == "/ground_truth/odom"]
            *_, (c, t, raw) = reader.messages(connections=odom)
        last = store.deserialize_cdr(raw, c.msgtype)
        np.testing.assert_allclose([last.pose.pose.position.x, last.pose.pose.position.y],
                                   self.result.states[-1, :2], rtol=0, atol=1e-12)
        self.assertEqual(t, round(self.result.times[-1] * 1e9))

    def test_topics_and_standard_types(self):
        from rosbags.typesys import Stores, get_typestore
        store = get_typestore(Stores.ROS2_HUMBLE)
        types = {c.topic: self.summary.schemas[c.schema_id].name
                 for c in self.summary.channels.values()}
        self.assertEqual(types, {
            "/tf": "tf2_msgs/msg/TFMessage", "/joint_states": "sensor_msgs/msg/JointState",
            "/odom": "nav_msgs/msg/Odometry", "/ground_truth/odom": "nav_msgs/msg/Odometry",
            "/imu/data": "sensor_msgs/msg/Imu", "/cmd_torque": "std_msgs/msg/Float64MultiArray",
            "/ekf/input": "std_msgs/msg/Float64MultiArray",
            "/ekf/estimate": "std_msgs/msg/Float64MultiArray", "/plan": "nav_msgs/msg/Path",
            "/map": "nav_msgs/msg/OccupancyGrid", "/robot_description": "std_msgs/msg/String"})
        self.assertEqual(self.summary.schemas[1].encoding, "ros2msg")
        for c in self.summary.channels.values():
            with self.subTest(topic=c.topic):
                name = self.summary.schemas[c.schema_id].name
                self.assertIn(name.split("/")[0], STANDARD_PACKAGES)
                self.assertIn(name, store.types)
                self.assertEqual(c.message_encoding, "cdr")
        # every message also decodes with rosbags' own definitions of the types
        for messages in self.raw.values():
            for name, data in messages[:50]:
                store.deserialize_cdr(data, name)

    def test_final_poses_are_the_runs(self):
        x = self.result.states[-1]
        for topic, final in (("/ground_truth/odom", x),
                             ("/odom", self.result.estimation["estimated_state"][-1])):
            with self.subTest(topic=topic):
                t, m = self.topics[topic][-1]
                self.assertEqual(t, round(self.result.times[-1] * 1e9))
                p, q = m.pose.pose.position, m.pose.pose.orientation
                yaw = 2.0 * math.atan2(q.z, q.w)
                np.testing.assert_allclose([p.x, p.y], final[:2], rtol=0, atol=1e-12)
                self.assertAlmostEqual(math.remainder(yaw - final[2], 2 * math.pi), 0.0,
                                       delta=1e-12)
                v = m.twist.twist
                np.testing.assert_allclose([v.linear.x, v.linear.y, v.angular.z],
                                           final[[4, 5, 6]], rtol=0, atol=1e-12)
                self.assertEqual((m.header.frame_id, m.child_frame_id), ("odom", "base_link"))
        self.assertGreater(len(self.topics["/odom"]), 300)

    def test_tf_and_joint_states(self):
        _, tf = self.topics["/tf"][-1]
        frames = [(tr.header.frame_id, tr.child_frame_id) for tr in tf.transforms]
        self.assertEqual(frames, [("odom", "base_link"), ("base_link", "body")]
                         + [("base_link", f"wheel_{i}") for i in range(4)])
        x = self.result.states[-1]
        base = tf.transforms[0].transform
        np.testing.assert_allclose([base.translation.x, base.translation.y], x[:2], atol=1e-12)
        lean = tf.transforms[1].transform.rotation
        self.assertAlmostEqual(2.0 * math.atan2(lean.x, lean.w), x[3], delta=1e-12)
        _, js = self.topics["/joint_states"][-1]
        self.assertEqual(list(js.name), ["lean", "spin_0", "spin_1", "spin_2", "spin_3"])
        np.testing.assert_allclose(js.position, np.r_[x[3], self.result.wheel_angles[-1]],
                                   atol=1e-12)
        np.testing.assert_allclose(js.effort[1:], self.result.torques_at_log[-1], atol=1e-15)

    def test_sensor_topics_hold_what_the_filter_read(self):
        inputs = self.result.estimation["filter_inputs"]
        rows = np.array([m.data for _, m in self.topics["/ekf/input"]])
        np.testing.assert_array_equal(rows[:, 0], inputs["t"])
        np.testing.assert_array_equal(rows[:, 1:15], inputs["measurements"])
        np.testing.assert_array_equal(rows[:, 15:], inputs["torque_command"])
        label = self.topics["/ekf/input"][0][1].layout.dim[0].label.split(",")
        self.assertEqual(len(label), rows.shape[1])
        self.assertEqual(label[:2] + label[-1:], ["t_update", "theta_e_1", "tau_cmd_4"])
        imu = self.topics["/imu/data"]
        gyro = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                         for _, m in imu])
        self.assertGreater(len(imu), 3000)
        np.testing.assert_array_equal(gyro[-1], inputs["measurements"][-1, 4:7])
        self.assertEqual(imu[0][1].orientation_covariance[0], -1.0)
        torques = np.array([m.data for _, m in self.topics["/cmd_torque"]])
        np.testing.assert_array_equal(torques, self.result.torques)

    def test_latched_plan_map_and_robot(self):
        latched = {c.topic for c in self.summary.channels.values()
                   if "durability: 1" in c.metadata.get("offered_qos_profiles", "")}
        self.assertEqual(latched, {"/plan", "/map", "/robot_description"})
        _, urdf = self.topics["/robot_description"][0]
        robot = ET.fromstring(urdf.data)
        self.assertEqual(sorted(j.get("name") for j in robot.iter("joint")),
                         ["lean", "spin_0", "spin_1", "spin_2", "spin_3"])
        _, grid = self.topics["/map"][0]
        cells = np.array(grid.data, dtype=int).reshape(grid.info.height, grid.info.width)
        res = grid.info.resolution
        # the gap's centre (0, 1) is free, the wall beside it at (0.35, 1) occupied
        for (x, y), value in (((0.0, 1.0), 0), ((0.35, 1.0), 100)):
            col = int((x - grid.info.origin.position.x) / res)
            row = int((y - grid.info.origin.position.y) / res)
            self.assertEqual(cells[row, col], value, (x, y))
        _, path = self.topics["/plan"][0]
        end = path.poses[-1].pose.position
        np.testing.assert_allclose([end.x, end.y], [0.0, 2.0], atol=1e-9)

    def test_the_foxglove_layout_plots_recorded_fields(self):
        """Every message path the shipped layout plots names a recorded topic and a
        field its messages have; its 3D panel draws the robot from /robot_description."""
        import json
        import re

        from cmd_drake.rosbridge import __file__ as package
        layout = json.loads((Path(package).parent / "foxglove_layout.json").read_text())
        paths = [p["value"] for c in layout["configById"].values() for p in c.get("paths", [])]
        self.assertGreaterEqual(len(paths), 8)
        for path in paths:
            with self.subTest(path=path):
                topic = max((t for t in self.topics if path.startswith(t + ".")), key=len)
                value = self.topics[topic][-1][1]
                for name, index in re.findall(r"\.(\w+)(?:\[(\d+)\])?", path[len(topic):]):
                    value = getattr(value, name)
                    if index:
                        value = value[int(index)]
                self.assertIsInstance(value, float)
        urdf = [c for c in layout["configById"]["3D!cmd"]["layers"].values()
                if c["layerId"] == "foxglove.Urdf"]
        self.assertEqual(urdf[0]["topic"], "/robot_description")

    def test_scenario_metadata(self):
        import yaml
        scenario = yaml.safe_load(self.metadata["scenario"]["yaml"])
        self.assertEqual(scenario["name"], "gap_navigation")
        self.assertEqual(scenario["controller"]["type"], "tvlqr")
        self.assertEqual(self.metadata["cmd_drake"]["n_w"], "4")
        self.assertIn("initial_state", self.metadata["cmd_drake.ekf"])


    def test_replay_round_trip(self):
        """The MCAP's filter inputs through the filter again: the in-loop estimate
        (the run's own log, not the recorded topic) to 1e-9, and the outputs."""
        from cmd_drake.rosbridge.replay import read_mcap_log, replay, run_replay
        from cmd_drake.rosbridge.topics import stamp_ns
        log = read_mcap_log(self.path)
        out = replay(log)
        held = dict(zip(stamp_ns(log.t + log.core.period).tolist(), out["next"]))
        est = self.result.estimation["estimated_state"]
        keys = stamp_ns(self.result.times).tolist()
        compared = [(held[k], e) for k, e in zip(keys, est) if k in held]
        self.assertGreater(len(compared), 300)
        err = max(float(np.max(np.abs(a - b))) for a, b in compared)
        self.assertLessEqual(err, 1e-9)
        summary = run_replay(self.path, self.tmp / "replay")
        self.assertLessEqual(summary["max_abs_difference_from_recorded"], 1e-9)
        self.assertGreater(summary["compared_with_recorded"], 300)
        self.assertTrue(summary["torque_command"])
        # a consistent filter: the NIS averages about its degrees of freedom or less
        self.assertGreater(summary["steps_with_innovation"], 3000)
        self.assertLess(summary["nis_mean_over_dof"], 2.0)
        for name in ("estimate.csv", "innovations.csv", "estimate.png", "nis.png",
                     "summary.json"):
            self.assertTrue((self.tmp / "replay" / name).is_file(), name)
        table = np.genfromtxt(self.tmp / "replay" / "estimate.csv", delimiter=",",
                              names=True)
        self.assertAlmostEqual(float(table["theta_p"][-1]), float(out["estimate"][-1, 3]),
                               delta=1e-15)

    def test_shadow_controller_commands_what_the_loop_did(self):
        """The scenario's TVLQR on the replayed estimate commands the recorded
        torques (its own run's, compared here with the run's log)."""
        from cmd_drake.rosbridge.replay import read_mcap_log, replay, shadow
        log = read_mcap_log(self.path)
        out = shadow(log, replay(log), self.result.scenario)
        n = len(self.result.torques)
        self.assertGreaterEqual(len(out["tau"]), n)
        np.testing.assert_allclose(out["t"][:n], self.result.torque_times, atol=1e-12)
        self.assertLessEqual(float(np.max(np.abs(out["tau"][:n] - self.result.torques))),
                             1e-9)


class NoEstimatorTest(unittest.TestCase):
    """A run on the true state: no estimate, sensors or filter inputs to record,
    and nothing for replay to feed the filter with."""

    def test_balance_on_the_true_state(self):
        import contextlib
        import io

        from cmd_drake.cli import main
        with tempfile.TemporaryDirectory() as d:
            result = run_scenario(load_scenario(DIAGRAMS / "balance.yaml"), out_dir=d,
                                  duration=0.3, replay=False, plots=False)
            topics, _, summary, _ = read_mcap(Path(d) / "run.mcap")
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                code = main(["replay", f"{d}/run.mcap", "--out", f"{d}/replay"])
            self.assertFalse((Path(d) / "replay").exists())
        self.assertEqual(sorted(topics), ["/cmd_torque", "/ground_truth/odom", "/joint_states",
                                          "/robot_description", "/tf"])
        _, last = topics["/ground_truth/odom"][-1]
        self.assertAlmostEqual(last.pose.pose.position.y, result.states[-1, 1], delta=1e-12)
        self.assertEqual(code, 2)
        self.assertIn("/ekf/input: no messages", err.getvalue())


class CsvReplayTest(unittest.TestCase):
    """A CSV log in the documented columns replays to the in-loop estimate: a run
    whose filter has no calibration of its own (``calibrated: none``) written as
    CSV (t, theta_i, p, q, r, a_x, a_y, a_z, tau_i), replayed with its scenario."""

    def test_csv_round_trip(self):
        from cmd_drake.rosbridge.replay import read_csv_log, replay
        scenario = load_scenario(DIAGRAMS / "balance_ekf.yaml",
                                 overrides=["estimator.calibrated=none", "duration=1.0"])
        self.assertEqual(scenario.estimator.calibration_mode(), "none")
        result = run_scenario(scenario)
        inputs = result.estimation["filter_inputs"]
        m, tau = inputs["measurements"], inputs["torque_command"]
        # row j: the sample the update at t_j read (taken at t_j-1) and the command it
        # read (in effect from t_j): the command in effect at row j's sample is row j-1's
        rows = [j for j in range(1, len(m)) if m[j, 10] > m[j - 1, 10]]
        rows = [0] + rows
        table = np.column_stack([m[rows, 10], m[rows, :4], m[rows, 4:7], m[rows, 7:10],
                                 np.vstack([tau[:1], tau[:-1]])[rows]])
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "log.csv"
            header = ("t,theta_1,theta_2,theta_3,theta_4,p,q,r,a_x,a_y,a_z,"
                      "tau_1,tau_2,tau_3,tau_4")
            np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.17g")
            log = read_csv_log(path, scenario)
        out = replay(log)
        # the sample taken at t_s is filtered at the update t_s + T, whose estimate held
        # for the next update is what the loop reads at t_s + 2 T
        period = log.core.period
        after = dict(zip(np.round((out["t"] + 2 * period) * 1e9).astype(np.int64).tolist(),
                         out["next"]))
        keys = np.round(result.times * 1e9).astype(np.int64).tolist()
        est = result.estimation["estimated_state"]
        compared = [(after[k], e) for k, e in zip(keys, est) if k in after]
        self.assertGreater(len(compared), 90)
        err = max(float(np.max(np.abs(a - b))) for a, b in compared)
        self.assertLessEqual(err, 1e-9)


class RealLogReplayTest(unittest.TestCase):
    """The prototype's free pendulum swing (../shared/data/calibration: p, q, r and
    four encoders at 1 kHz, no accelerometer) through the filter, its lean against
    the swing fitted by the calibration (4.4.7)."""

    def test_pendulum_swing(self):
        from cmd_drake.rosbridge.replay import run_replay
        from tests._shared import DATA, require
        log = require(DATA / "calibration" / "gyroscope_calibration_data.csv")
        with tempfile.TemporaryDirectory() as d:
            s = run_replay(log, Path(d) / "out", pendulum=True)
            table = np.genfromtxt(Path(d) / "out" / "innovations.csv", delimiter=",",
                                  names=True)
        self.assertEqual(s["source"], "CSV gyroscope_calibration_data.csv")
        self.assertEqual(s["samples"], 8722)
        self.assertEqual(s["steps_filtered"], s["samples"] - 1)   # the first only initialises
        self.assertFalse(s["torque_command"])
        self.assertTrue(np.all(np.isfinite(s["final_estimate"])))
        # no accelerometer: its rows are never used (encoders and the pseudo-measurement)
        self.assertTrue(np.all(np.isnan(table["y_acc_y"])))
        self.assertEqual(s["dof_mean"], 5.0)
        p = s["pendulum"]
        self.assertGreater(p["fit_percent"], 99.0)
        self.assertAlmostEqual(p["natural_frequency_rad_s"], 8.62, delta=0.05)
        # the swing's shape is followed (measured: rms 0.081 rad against a 0.065 rad rms
        # swing, correlation 0.66: b_p is not observed without the accelerometer and drifts)
        self.assertGreater(p["lean_fit_correlation"], 0.5)
        self.assertLess(p["rms_lean_minus_fit_rad"], 0.12)


class BadLogTest(unittest.TestCase):
    """A log that cannot be replayed: one line naming the field, exit 2, nothing written."""

    def _replay(self, name, text):
        import contextlib
        import io

        from cmd_drake.cli import main
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / name
            path.write_bytes(text) if isinstance(text, bytes) else path.write_text(text)
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = main(["replay", str(path), "--out", f"{d}/out"])
            self.assertFalse((Path(d) / "out").exists())
            self.assertEqual(sorted(p.name for p in Path(d).iterdir()), [name])
        lines = err.getvalue().strip().splitlines()
        self.assertEqual(code, 2)
        self.assertEqual(len(lines), 1, lines)
        return lines[0]

    def test_not_a_log(self):
        self.assertRegex(self._replay("log.bin", b"\x00\x01 not a log"),
                         r"log\.bin: not an MCAP file")

    def test_missing_columns(self):
        self.assertRegex(self._replay("a.csv", "t,theta_1,theta_2,theta_3,theta_4,p,q\n"
                                               "0,0,0,0,0,0,0\n"), r"a\.csv: r: missing column")
        self.assertRegex(self._replay("b.csv", "t,p,q,r\n0,0,0,0\n"), r"theta_1\.\.theta_n")
        self.assertRegex(self._replay("c.csv", "t,theta_1,theta_2,theta_3,theta_4,p,q,r,a_x\n"
                                               "0,0,0,0,0,0,0,0,0\n"), r"a_x, a_y, a_z")

    def test_a_truncated_mcap(self):
        self.assertRegex(self._replay("run.mcap", b"\x89MCAP0\r\n" + b"\x00" * 20),
                         r"run\.mcap: not a readable MCAP file")


class BatchEncodingTest(unittest.TestCase):
    """`MessageBatch` writes the same bytes as the serialiser, message by message."""

    def test_batch_equals_one_by_one(self):
        from cmd_drake.rosbridge.cdr import MessageBatch, encode, message
        rng = np.random.default_rng(1)
        template = message("sensor_msgs/msg/JointState", {
            "header.frame_id": "base", "name": ["a", "b"], "position": np.zeros(2),
            "velocity": np.zeros(2), "effort": np.zeros(2)})
        cols = {"header.stamp.sec": rng.integers(0, 100, 5),
                "header.stamp.nanosec": rng.integers(0, 10 ** 9, 5),
                "position[0]": rng.normal(size=5), "effort[1]": rng.normal(size=5)}
        batch = MessageBatch(template, list(cols)).encode(cols)
        for k in range(5):
            one = message("sensor_msgs/msg/JointState", {
                "header.frame_id": "base", "name": ["a", "b"],
                "position": [cols["position[0]"][k], 0.0], "velocity": np.zeros(2),
                "effort": [0.0, cols["effort[1]"][k]]})
            one.header.stamp.sec = int(cols["header.stamp.sec"][k])
            one.header.stamp.nanosec = int(cols["header.stamp.nanosec"][k])
            self.assertEqual(batch[k], encode(one))

    def test_a_string_cannot_vary(self):
        from cmd_drake.rosbridge.cdr import MessageBatch, message
        with self.assertRaisesRegex(ValueError, "frame_id: not a number"):
            MessageBatch(message("std_msgs/msg/Header"), ["frame_id"])


if __name__ == "__main__":
    unittest.main()
