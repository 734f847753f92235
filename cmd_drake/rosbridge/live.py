"""A run's ROS 2 topics served live on a Foxglove WebSocket: `LiveView`.

``cmd-drake run --foxglove`` starts a Foxglove WebSocket server on
127.0.0.1 (`foxglove-sdk`) before the run, which then paces at real time;
the topics of `cmd_drake.rosbridge.topics` are advertised when it starts,
`LiveView.start` (after the simulator's initialization) sends the latched
ones (the robot's URDF, the plan, the map; again to each client that
subscribes later), and every `LiveView.update` (the run's progress reports, every
1/200 of the run) reads the rows the run's loggers took since the last
update and sends them as the same messages ``run.mcap`` holds, with the
simulated time as the log time.  Open it in Foxglove: Open connection,
Foxglove WebSocket, the printed ``ws://`` URL.
"""

from __future__ import annotations

import numpy as np

from cmd_drake.rosbridge.mcap_file import in_time_order
from cmd_drake.rosbridge.topics import LATCHED, Recording, latched_topics, topics

__all__ = ["LiveView"]

#: The topic types (`cmd_drake.rosbridge.topics`), advertised at the start.
TOPIC_TYPES = {"/tf": "tf2_msgs/msg/TFMessage", "/joint_states": "sensor_msgs/msg/JointState",
               "/ground_truth/odom": "nav_msgs/msg/Odometry", "/odom": "nav_msgs/msg/Odometry",
               "/ekf/estimate": "std_msgs/msg/Float64MultiArray",
               "/cmd_torque": "std_msgs/msg/Float64MultiArray",
               "/imu/data": "sensor_msgs/msg/Imu", "/ekf/input": "std_msgs/msg/Float64MultiArray",
               "/robot_description": "std_msgs/msg/String", "/plan": "nav_msgs/msg/Path",
               "/map": "nav_msgs/msg/OccupancyGrid"}


#: Messages the server queues per client before it drops the oldest: a few seconds of
#: the run's topics (a slow client then loses messages rather than slowing the run).
BACKLOG = 65536


class LiveView:
    """The Foxglove WebSocket server of one run (module docstring); make it
    with `serve`."""

    def __init__(self, server, context):
        self.server, self.context = server, context
        self.channels, self.latched = {}, {}
        self.built = self.simulator = None
        self.sent = {}          # rows of each log already sent
        self.messages = 0
        self._last_tau = None   # the last command sent (the effort of /joint_states)

    @classmethod
    def serve(cls, host: str = "127.0.0.1", port: int = 8765, scenario=None) -> "LiveView":
        """Start the server on ``host:port`` (0: a free port); `CmdError` (one
        line naming ``--foxglove-port``) when it cannot.  With the ``scenario``
        its topics are advertised at once (`advertise`), before any client
        connects."""
        import foxglove
        context = foxglove.Context()
        view = cls(None, context)
        try:
            view.server = foxglove.start_server(name="cmd_drake", host=host, port=int(port),
                                                context=context, server_listener=_Listener(view),
                                                message_backlog_size=BACKLOG)
        except Exception as e:   # the port is taken or not ours to take
            from cmd_drake.errors import CmdError
            raise CmdError(f"--foxglove-port: cannot serve on {host}:{port}: "
                           f"{' '.join(str(e).split())}") from None
        if scenario is not None:
            view.advertise(scenario.estimator is not None)
        return view

    @property
    def url(self) -> str:
        """The server's ``ws://`` address."""
        return f"ws://127.0.0.1:{self.server.port}"

    # -- the run ----------------------------------------------------------------
    def advertise(self, estimator: bool) -> None:
        """Create (advertise) the topics' channels, those of the estimator with
        ``estimator``; ones already there are kept.  Done before clients connect,
        a client receives them all in one advertisement (a client subscribing
        while a channel is being advertised can be refused it by the server)."""
        import foxglove

        from cmd_drake.rosbridge.cdr import schema_text
        from cmd_drake.rosbridge.mcap_file import LATCHED_QOS
        for name, typename in TOPIC_TYPES.items():
            if name in self.channels or (not estimator and name in (
                    "/odom", "/ekf/estimate", "/imu/data", "/ekf/input")):
                continue
            schema = foxglove.Schema(name=typename, encoding="ros2msg",
                                     data=schema_text(typename).encode())
            meta = {"offered_qos_profiles": LATCHED_QOS} if name in LATCHED else {}
            self.channels[name] = foxglove.Channel(name, schema=schema, message_encoding="cdr",
                                                   context=self.context, metadata=meta)

    def start(self, built, simulator) -> None:
        """Advertise the topics of the run ``built`` (a `BuiltDiagram`; those not
        advertised yet) and send the latched ones; ``simulator`` is read at each
        `update`."""
        self.built, self.simulator = built, simulator
        self.advertise(built.estimation is not None)
        for topic in latched_topics(self._static_recording(), 0):
            self.latched[topic.name] = topic.messages[0]
            self.channels[topic.name].log(topic.messages[0], log_time=0)

    def _static_recording(self) -> Recording:
        """The run's robot, plan and walls (for the latched topics)."""
        from cmd_drake.model.geometry import body_dimensions
        from cmd_drake.rosbridge.urdf import cmd_urdf
        s = self.built.scenario
        params = s.plant
        empty = np.zeros((0, params.n_w))
        rec = Recording(n_w=params.n_w, wheel_positions=np.asarray(params.l, dtype=float),
                        wheel_radius=float(params.r_w), t=np.zeros(1),
                        state=np.asarray([s.initial_state], dtype=float),
                        wheel_angles=empty, wheel_rates=empty, torque=empty,
                        torque_t=np.zeros(0), torque_command=empty,
                        robot_description=cmd_urdf(params, body_dimensions(params)))
        planned = None if s.reference is None else s.reference.planned(s.model_params)
        if planned is not None:
            times = np.linspace(planned.times[0], planned.times[-1], 400)
            rec.plan = planned.sample(times)[0][:, :3]
        rec.walls = [] if s.reference is None else \
            [(list(c), list(z)) for c, z in s.reference.wall_boxes()]
        return rec

    def _new_rows(self, key, log, shift: int = 0):
        """The samples of ``log`` (a logger's `FindLog`) not sent yet: (t, rows)."""
        t, data = log.sample_times(), log.data().T
        start = self.sent.get(key, shift)
        self.sent[key] = len(t)
        return t[start:], data[start:]

    def update(self, t: float = None) -> None:
        """Send what the run's loggers took since the last update."""
        if self.built is None:
            return
        from cmd_drake.model.kinematics import CmdKinematics
        b, ctx = self.built, self.simulator.get_context()
        params = b.scenario.plant
        n = params.n_w
        state_log = b.state_logger.FindLog(ctx)
        count = state_log.num_samples()
        start = self.sent.get("state", 0)
        self.sent["state"] = count
        times = state_log.sample_times()[start:count]
        states = state_log.data().T[start:count]
        wheels = b.wheel_angle_logger.FindLog(ctx).data().T[start:count]
        tt, tau = self._new_rows("torque", b.torque_logger.FindLog(ctx), 1)
        period = b.period if b.period > 0 else 1.0 / b.scenario.log_rate_hz
        tau_t = tt - period if b.period > 0 else tt
        held = tau[-1:] if len(tau) else (self._last_tau if self._last_tau is not None
                                          else np.zeros((1, n)))
        self._last_tau = held
        rec = Recording(n_w=n, wheel_positions=np.asarray(params.l, dtype=float),
                        wheel_radius=float(params.r_w), t=times, state=states,
                        wheel_angles=wheels,
                        wheel_rates=states[:, 4:7] @ CmdKinematics(params).wheel_matrix.T,
                        torque=np.repeat(held, len(times), axis=0),
                        torque_t=tau_t, torque_command=tau)
        est = b.estimation
        if est is not None:
            rec.estimate = est.loggers["estimated_state"][0].FindLog(ctx).data().T[start:count]
            rec.estimate_variance = est.loggers["covariance"][0].FindLog(ctx).data().T[start:count]
            et, meas = self._new_rows("ekf", est.input_loggers["measurements"].FindLog(ctx))
            rec.ekf_t, rec.ekf_measurements = et, meas
            if "torque_command" in est.input_loggers:
                rec.ekf_torque_command = self._new_rows(
                    "ekf_tau", est.input_loggers["torque_command"].FindLog(ctx))[1]
        sent = [t for t in topics(rec) if not t.latched and t.name in self.channels]
        logs = [self.channels[t.name].log for t in sent]
        # in time order across the topics, as a recording plays
        for when, k, j in in_time_order(sent):
            logs[k](sent[k].messages[j], log_time=max(when, 0))
            self.messages += 1

    def resend_latched(self, channel_id: int) -> None:
        """Send a latched topic's message again (a client subscribed to it)."""
        for name, data in self.latched.items():
            channel = self.channels.get(name)
            if channel is not None and channel.id() == channel_id:
                channel.log(data, log_time=0)

    def finish(self, wait: bool = False) -> None:
        """Send what is left; with ``wait`` keep serving until Enter; stop the server."""
        try:
            self.update()
            if wait:
                try:
                    input(f"Foxglove keeps serving at {self.url}; press Enter to quit. ")
                except (EOFError, KeyboardInterrupt):
                    print()
        finally:
            self.stop()

    def stop(self) -> None:
        """Stop the server (once)."""
        if self.server is not None:
            self.server.stop()
            self.server = None


class _Listener:
    """The server's listener: re-sends a latched topic to a client that subscribes."""

    def __init__(self, view: LiveView):
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        """A client subscribed to ``channel``: a latched topic is sent again."""
        self.view.resend_latched(channel.id)
