"""A run as ROS 2 topics of standard messages: `Recording` (arrays) -> `topics`.

Pure of Drake: a `Recording` holds a run's logs as numpy arrays, and
`topics` turns them into `Topic` s, each a ROS 2 topic name, its standard
message type and its messages as CDR bytes with their times
(`cmd_drake.rosbridge.cdr`).  `cmd_drake.rosbridge.mcap_file` writes them
into an MCAP file, `cmd_drake.rosbridge.live` sends them to Foxglove while a
run goes, `cmd_drake.rosbridge.replay` reads them back.

Topics (frames: ``odom`` the world, ``base_link`` the yaw frame (x, y, phi),
``body`` the pendulum leaning by ``theta_p`` about base_link's x (the wheel
axis) at the wheel axis' height ``r_w``, ``wheel_i`` wheel i at ``(l_i, 0,
r_w)`` turned by its angle about x, i = 0 .. n_w - 1; SI units):

======================  ==============================  =====================================
topic                   type                            what (rate)
======================  ==============================  =====================================
``/tf``                 tf2_msgs/msg/TFMessage          odom->base_link, base_link->body,
                                                        base_link->wheel_i (log rate)
``/joint_states``       sensor_msgs/msg/JointState      ``lean``, ``spin_i``: angles, rates,
                                                        effort (log rate)
``/ground_truth/odom``  nav_msgs/msg/Odometry           the true pose and body velocity
``/odom``               nav_msgs/msg/Odometry           the EKF's estimate (with one)
``/ekf/estimate``       std_msgs/msg/Float64MultiArray  the whole estimate and P's diagonal
``/imu/data``           sensor_msgs/msg/Imu             the IMU's readings (sensor rate)
``/cmd_torque``         std_msgs/msg/Float64MultiArray  commanded wheel torques (control rate)
``/ekf/input``          std_msgs/msg/Float64MultiArray  what the EKF read at each update
``/plan``               nav_msgs/msg/Path               the planned path (latched)
``/map``                nav_msgs/msg/OccupancyGrid      the walls (latched)
``/robot_description``  std_msgs/msg/String             the robot's URDF (latched)
======================  ==============================  =====================================

``/joint_states``: the wheel angles are relative to base_link (the yaw
frame), as drawn; their rates the no-slip rates of the body velocity; the
wheels' effort the torque in effect, the lean's the motors' reaction
``-sum(tau)``.  ``/odom``'s twist covariance holds the filter's variances of
``vx`` and ``vy``.  ``/imu/data`` has no orientation (covariance[0] = -1, the
ROS convention), its angular velocity the gyro's ``(p, q, r)`` and its
linear acceleration the accelerometer's specific force, frame ``body``.
``/ekf/estimate`` (`ESTIMATE_COLUMNS`, log rate): the filter's 8-state
estimate as the loop read it and the diagonal of its P.
``/ekf/input`` (`EKF_INPUT_COLUMNS`, named in the message's layout label):
per filter update the update time, the measurement vector the filter read
(`cmd_drake.systems.sensor_suite.measurement_layout`: encoder angles, gyro
rates, specific force, the sample's time and each sensor's reading time)
and the torque command it read, the exact float64 values: the replay's
input.  Message times (the MCAP log time and each header stamp) are the
simulated time in ns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cmd_drake.rosbridge.cdr import MessageBatch, encode, message

__all__ = ["EKF_INPUT_COLUMNS", "ESTIMATE_COLUMNS", "LATCHED", "Recording", "Topic", "ekf_input_columns",
           "occupancy_grid", "stamp_ns", "topics"]

#: The topics a subscriber joining late still receives (transient local QoS).
LATCHED = ("/plan", "/map", "/robot_description")


def ekf_input_columns(n_w: int) -> list:
    """The column names of an ``/ekf/input`` message's data (module docstring)."""
    return (["t_update"] + [f"theta_e_{i + 1}" for i in range(n_w)]
            + ["gyro_p", "gyro_q", "gyro_r", "acc_x", "acc_y", "acc_z", "sample_time",
               "t_encoders", "t_gyro", "t_accelerometer"]
            + [f"tau_cmd_{i + 1}" for i in range(n_w)])


#: The columns of an ``/ekf/estimate`` message's data: the estimate and the diagonal of P.
ESTIMATE_COLUMNS = ("x", "y", "phi", "theta_p", "vx", "vy", "dphi", "dtheta_p", "P_theta_p",
                    "P_vx", "P_vy", "P_b_p", "P_b_q")

#: `ekf_input_columns` of the four-wheel prototype.
EKF_INPUT_COLUMNS = tuple(ekf_input_columns(4))


@dataclass
class Recording:
    """A run's logs as arrays (SI units; N log samples, M control steps, K
    filter updates).

    Attributes
    ----------
    n_w : int
        Wheels.
    wheel_positions : array (n_w)
        ``l_i``: each wheel's place along the wheel axis (m).
    wheel_radius : float
        ``r_w`` (m): the height of the wheel axis.
    t, state : arrays (N), (N x 8)
        The true state ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]``.
    wheel_angles, wheel_rates, torque : arrays (N x n_w)
        Wheel angles and rates relative to the yaw frame, the torque in effect.
    torque_t, torque_command : arrays (M), (M x n_w)
        The commanded torques, each held from its time.
    estimate, estimate_variance : arrays (N x 8), (N x 5) or None
        The EKF's estimate and the diagonal of its P (theta_p, vx, vy, b_p, b_q).
    ekf_t, ekf_measurements, ekf_torque_command : arrays (K), (K x (n_w + 10)), (K x n_w) or None
        What the filter read at each update (``/ekf/input``).
    plan : array (P x 3) or None
        The planned path ``(x, y, phi)``.
    walls : list of (center_xy, size_xy)
        Boxes for ``/map`` (none: no map).
    robot_description : str
        The robot's URDF.
    metadata : dict
        MCAP metadata records: name -> {key: text}.
    """

    n_w: int
    wheel_positions: np.ndarray
    wheel_radius: float
    t: np.ndarray
    state: np.ndarray
    wheel_angles: np.ndarray
    wheel_rates: np.ndarray
    torque: np.ndarray
    torque_t: np.ndarray
    torque_command: np.ndarray
    estimate: np.ndarray = None
    estimate_variance: np.ndarray = None
    ekf_t: np.ndarray = None
    ekf_measurements: np.ndarray = None
    ekf_torque_command: np.ndarray = None
    plan: np.ndarray = None
    walls: list = field(default_factory=list)
    robot_description: str = ""
    metadata: dict = field(default_factory=dict)


@dataclass
class Topic:
    """One topic: its ``name``, message ``type`` (``pkg/msg/Type``), the
    messages' ``times`` (ns, int64) and ``messages`` (CDR bytes), and whether
    it is ``latched`` (transient local)."""

    name: str
    type: str
    times: np.ndarray
    messages: list
    latched: bool = False


def stamp_ns(t) -> np.ndarray:
    """Times (s) as integer ns (the MCAP log times and header stamps)."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def _stamp_columns(prefix: str, ns: np.ndarray) -> dict:
    return {f"{prefix}.sec": ns // 1_000_000_000, f"{prefix}.nanosec": ns % 1_000_000_000}


def _yaw(phi):
    return np.sin(0.5 * phi), np.cos(0.5 * phi)


def _odometry(rec: Recording, x: np.ndarray, ns: np.ndarray, variance=None) -> list:
    template = message("nav_msgs/msg/Odometry", {"header.frame_id": "odom",
                                                 "child_frame_id": "base_link"})
    z, w = _yaw(x[:, 2])
    cols = {**_stamp_columns("header.stamp", ns), "pose.pose.position.x": x[:, 0],
            "pose.pose.position.y": x[:, 1], "pose.pose.orientation.z": z,
            "pose.pose.orientation.w": w, "twist.twist.linear.x": x[:, 4],
            "twist.twist.linear.y": x[:, 5], "twist.twist.angular.z": x[:, 6]}
    if variance is not None:
        cols["twist.covariance[0]"] = variance[:, 1]
        cols["twist.covariance[7]"] = variance[:, 2]
    return MessageBatch.cached(template, list(cols)).encode(cols)


def _tf(rec: Recording, ns: np.ndarray) -> list:
    n = rec.n_w
    frames = [("odom", "base_link"), ("base_link", "body")] + \
        [("base_link", f"wheel_{i}") for i in range(n)]
    template = message("tf2_msgs/msg/TFMessage")
    for k, (parent, child) in enumerate(frames):
        offset = {} if k == 0 else {"transform.translation.z": float(rec.wheel_radius)}
        if k >= 2:   # the wheels' fixed places on the axis
            offset["transform.translation.x"] = float(rec.wheel_positions[k - 2])
        template.transforms.append(message("geometry_msgs/msg/TransformStamped", {
            "header.frame_id": parent, "child_frame_id": child, **offset}))
    x = rec.state
    cols = {}
    z, w = _yaw(x[:, 2])
    angles = [x[:, 3]] + [rec.wheel_angles[:, i] for i in range(n)]
    for k in range(len(frames)):
        cols.update(_stamp_columns(f"transforms[{k}].header.stamp", ns))
        tr = f"transforms[{k}].transform"
        if k == 0:
            cols.update({f"{tr}.translation.x": x[:, 0], f"{tr}.translation.y": x[:, 1],
                         f"{tr}.rotation.z": z, f"{tr}.rotation.w": w})
        else:
            half = 0.5 * angles[k - 1]
            cols.update({f"{tr}.rotation.x": np.sin(half), f"{tr}.rotation.w": np.cos(half)})
    return MessageBatch.cached(template, list(cols)).encode(cols)


def _joint_states(rec: Recording, ns: np.ndarray) -> list:
    n = rec.n_w
    names = ["lean"] + [f"spin_{i}" for i in range(n)]
    template = message("sensor_msgs/msg/JointState", {
        "name": names, "position": np.zeros(n + 1), "velocity": np.zeros(n + 1),
        "effort": np.zeros(n + 1)})
    cols = {**_stamp_columns("header.stamp", ns), "position[0]": rec.state[:, 3],
            "velocity[0]": rec.state[:, 7], "effort[0]": -rec.torque.sum(axis=1)}
    for i in range(n):
        cols[f"position[{i + 1}]"] = rec.wheel_angles[:, i]
        cols[f"velocity[{i + 1}]"] = rec.wheel_rates[:, i]
        cols[f"effort[{i + 1}]"] = rec.torque[:, i]
    return MessageBatch.cached(template, list(cols)).encode(cols)


def _multiarray(label: str, data: np.ndarray) -> list:
    width = data.shape[1]
    template = message("std_msgs/msg/Float64MultiArray", {"data": np.zeros(width)})
    template.layout.dim = [message("std_msgs/msg/MultiArrayDimension",
                                   {"label": label, "size": width, "stride": width})]
    cols = {f"data[{j}]": data[:, j] for j in range(width)}
    return MessageBatch.cached(template, list(cols)).encode(cols)


def _imu(rec: Recording) -> tuple:
    n = rec.n_w
    m = rec.ekf_measurements
    sample_t = m[:, n + 6]
    new = np.ones(len(m), dtype=bool)
    new[1:] = sample_t[1:] != sample_t[:-1]       # the same sample read again: no new reading
    m, sample_t = m[new], sample_t[new]
    ns = stamp_ns(sample_t)
    template = message("sensor_msgs/msg/Imu", {"header.frame_id": "body"})
    template.orientation_covariance[0] = -1.0
    cols = {**_stamp_columns("header.stamp", ns)}
    for j, axis in enumerate("xyz"):
        cols[f"angular_velocity.{axis}"] = m[:, n + j]
        cols[f"linear_acceleration.{axis}"] = m[:, n + 3 + j]
    return ns, MessageBatch.cached(template, list(cols)).encode(cols)


def _path(rec: Recording, ns0: int) -> bytes:
    msg = message("nav_msgs/msg/Path", {"header.frame_id": "odom"})
    poses = []
    for x, y, phi in np.asarray(rec.plan, dtype=float):
        p = message("geometry_msgs/msg/PoseStamped", {"header.frame_id": "odom"})
        p.pose.position.x, p.pose.position.y = float(x), float(y)
        p.pose.orientation.z, p.pose.orientation.w = math.sin(0.5 * phi), math.cos(0.5 * phi)
        poses.append(p)
    msg.poses = poses
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns0), 1_000_000_000)
    return encode(msg)


def occupancy_grid(walls, extent_xy, resolution: float = 0.02, margin: float = 0.5):
    """The walls (``[(center_xy, size_xy), ...]``) rasterised: ``(origin_xy,
    width, height, data)`` with ``data`` (height x width, int8) 100 where a
    cell's centre lies in a wall, else 0, row 0 at the lowest y (ROS's
    OccupancyGrid), over the walls and the points ``extent_xy`` (P x 2) grown
    by ``margin``."""
    pts = [np.asarray(extent_xy, dtype=float).reshape(-1, 2)]
    for c, s in walls:
        c, s = np.asarray(c, dtype=float), np.asarray(s, dtype=float)
        pts.append(np.vstack([c - 0.5 * s, c + 0.5 * s]))
    pts = np.vstack(pts)
    lo = np.floor((pts.min(axis=0) - margin) / resolution) * resolution
    hi = pts.max(axis=0) + margin
    width, height = (int(math.ceil(v)) for v in (hi - lo) / resolution)
    xs = lo[0] + (np.arange(width) + 0.5) * resolution
    ys = lo[1] + (np.arange(height) + 0.5) * resolution
    data = np.zeros((height, width), dtype=np.int8)
    for c, s in walls:
        c, s = np.asarray(c, dtype=float), np.asarray(s, dtype=float)
        inx = np.abs(xs - c[0]) <= 0.5 * s[0]
        iny = np.abs(ys - c[1]) <= 0.5 * s[1]
        data[np.ix_(iny, inx)] = 100
    return lo, width, height, data


def _map(rec: Recording, ns0: int, resolution: float = 0.02) -> bytes:
    extent = rec.state[:, :2] if rec.plan is None else \
        np.vstack([rec.state[:, :2], np.asarray(rec.plan)[:, :2]])
    origin, width, height, data = occupancy_grid(rec.walls, extent, resolution)
    msg = message("nav_msgs/msg/OccupancyGrid", {
        "header.frame_id": "odom", "info.resolution": resolution, "info.width": width,
        "info.height": height, "info.origin.position.x": float(origin[0]),
        "info.origin.position.y": float(origin[1]), "info.origin.orientation.w": 1.0,
        "data": data.ravel()})
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns0), 1_000_000_000)
    msg.info.map_load_time = msg.header.stamp
    return encode(msg)


def latched_topics(rec: Recording, ns0: int = 0) -> list:
    """The latched topics (`LATCHED`) the recording has, each one message at ``ns0``."""
    out = []
    times = np.array([ns0], dtype=np.int64)
    if rec.robot_description:
        out.append(Topic("/robot_description", "std_msgs/msg/String", times,
                         [encode(message("std_msgs/msg/String",
                                         {"data": rec.robot_description}))], True))
    if rec.plan is not None and len(rec.plan):
        out.append(Topic("/plan", "nav_msgs/msg/Path", times, [_path(rec, ns0)], True))
    if rec.walls:
        out.append(Topic("/map", "nav_msgs/msg/OccupancyGrid", times, [_map(rec, ns0)], True))
    return out


def topics(rec: Recording) -> list:
    """Every topic of the recording (module docstring), in a fixed order."""
    ns = stamp_ns(rec.t)
    out = latched_topics(rec, int(ns[0]) if len(ns) else 0)
    out.append(Topic("/tf", "tf2_msgs/msg/TFMessage", ns, _tf(rec, ns)))
    out.append(Topic("/joint_states", "sensor_msgs/msg/JointState", ns, _joint_states(rec, ns)))
    out.append(Topic("/ground_truth/odom", "nav_msgs/msg/Odometry", ns,
                     _odometry(rec, rec.state, ns)))
    if rec.estimate is not None:
        out.append(Topic("/odom", "nav_msgs/msg/Odometry", ns,
                         _odometry(rec, rec.estimate, ns, rec.estimate_variance)))
        var = rec.estimate_variance if rec.estimate_variance is not None else \
            np.full((len(ns), 5), np.nan)
        out.append(Topic("/ekf/estimate", "std_msgs/msg/Float64MultiArray", ns,
                         _multiarray(",".join(ESTIMATE_COLUMNS),
                                     np.column_stack([rec.estimate, var]))))
    tau_ns = stamp_ns(rec.torque_t)
    out.append(Topic("/cmd_torque", "std_msgs/msg/Float64MultiArray", tau_ns,
                     _multiarray(",".join(f"tau_{i + 1}" for i in range(rec.n_w)),
                                 np.asarray(rec.torque_command, dtype=float))))
    if rec.ekf_measurements is not None:
        imu_ns, imu = _imu(rec)
        out.append(Topic("/imu/data", "sensor_msgs/msg/Imu", imu_ns, imu))
        k = len(rec.ekf_t)
        tau = rec.ekf_torque_command if rec.ekf_torque_command is not None else \
            np.full((k, rec.n_w), np.nan)
        data = np.column_stack([rec.ekf_t, rec.ekf_measurements, tau])
        out.append(Topic("/ekf/input", "std_msgs/msg/Float64MultiArray", stamp_ns(rec.ekf_t),
                         _multiarray(",".join(ekf_input_columns(rec.n_w)), data)))
    return out
