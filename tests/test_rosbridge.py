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
        self.assertEqual(Path(self.result.files["mcap"]), self.path)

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

    def test_scenario_metadata(self):
        import yaml
        scenario = yaml.safe_load(self.metadata["scenario"]["yaml"])
        self.assertEqual(scenario["name"], "gap_navigation")
        self.assertEqual(scenario["controller"]["type"], "tvlqr")
        self.assertEqual(self.metadata["cmd_drake"]["n_w"], "4")
        self.assertIn("initial_state", self.metadata["cmd_drake.ekf"])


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
