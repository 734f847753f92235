"""A simulated run as a `Recording`: `recording_from_result`, `write_run_mcap`.

Reads a `cmd_drake.results.RunResult` (the run's logs, its scenario) into
the arrays of `cmd_drake.rosbridge.topics.Recording`, with the MCAP metadata
records:

``scenario``
    ``name`` and ``yaml``: the scenario as run (its dataclasses as YAML).
``cmd_drake``
    ``version``, ``n_w``, ``frames`` and ``ekf_input_columns``.
``cmd_drake.ekf`` (runs with the EKF)
    What a replay needs to start the filter where the run's started
    (`cmd_drake.rosbridge.replay`): ``params`` (the filter's robot model,
    `CmdParameters` YAML), ``filter`` (its `EkfParameters` as YAML),
    ``initial_state`` (the filter's state vector after its initialization,
    JSON: the calibration the run fitted and the initial bias included, with
    ``-inf`` as the string ``"-inf"``).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from cmd_drake.rosbridge.topics import Recording, ekf_input_columns

__all__ = ["filter_initial_state", "recording_from_result", "scenario_yaml", "warm_up",
           "write_run_mcap"]


def _plain(obj):
    """Plain YAML data of dataclass fields (numpy as lists, other objects as text)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return str(obj)


def scenario_yaml(scenario) -> str:
    """The scenario as run, its fields as YAML."""
    import yaml
    return yaml.safe_dump(_plain(dataclasses.asdict(scenario)), sort_keys=False)


def filter_initial_state(result) -> np.ndarray:
    """The run's filter state after its initialization (`EkfCore.layout`): the
    initial estimate, the run's calibration and initial gyro bias, no sample held."""
    from cmd_drake.estimation.ekf import EkfCore
    est = result.estimation
    scenario = result.scenario
    core = EkfCore(scenario.model_params, _filter_parameters(result))
    s = core.initial_state(result.summary["estimator_info"]["initial_estimate"])
    cal = est["filter_calibration"]
    core.set_calibration(s, cal["gyro_correction"], cal["accelerometer_correction"],
                         cal["accelerometer_bias"], cal["b_r"], cal["wheel_scale"])
    L = core.layout
    s[L.b_p], s[L.b_q] = est["bias_estimates"][0, :2]
    core.forget_sample(s)
    return s


def _filter_parameters(result):
    from cmd_drake.config.ekf import filter_parameters
    s = result.scenario
    return filter_parameters(s.estimator, s.model_params)


def _json_floats(values) -> list:
    return [v if math.isfinite(v) else repr(v) for v in map(float, values)]


def recording_from_result(result) -> Recording:
    """The run's `Recording` (module docstring)."""
    from cmd_drake import __version__
    from cmd_drake.model.geometry import body_dimensions
    from cmd_drake.model.kinematics import CmdKinematics
    from cmd_drake.rosbridge.urdf import cmd_urdf
    s = result.scenario
    params = s.plant
    n = params.n_w
    states = np.asarray(result.states, dtype=float)
    rates = states[:, 4:7] @ CmdKinematics(params).wheel_matrix.T
    rec = Recording(n_w=n, wheel_positions=np.asarray(params.l, dtype=float),
                    wheel_radius=float(params.r_w), t=np.asarray(result.times, dtype=float),
                    state=states, wheel_angles=np.asarray(result.wheel_angles, dtype=float),
                    wheel_rates=rates, torque=np.asarray(result.torques_at_log, dtype=float),
                    torque_t=np.asarray(result.torque_times, dtype=float),
                    torque_command=np.asarray(result.torques, dtype=float),
                    robot_description=cmd_urdf(params, body_dimensions(params)))
    rec.metadata["scenario"] = {"name": s.name, "yaml": scenario_yaml(s)}
    rec.metadata["cmd_drake"] = {
        "version": __version__, "n_w": str(n),
        "frames": "odom -> base_link (yaw frame) -> body (lean), wheel_0..",
        "ekf_input_columns": ",".join(ekf_input_columns(n))}
    est = result.estimation
    if est is not None:
        from pydrake.common.yaml import yaml_dump_typed
        rec.estimate = np.asarray(est["estimated_state"], dtype=float)
        rec.estimate_variance = np.asarray(est["covariance"], dtype=float)
        inputs = est.get("filter_inputs")
        if inputs is not None:
            rec.ekf_t = inputs["t"]
            rec.ekf_measurements = inputs["measurements"]
            rec.ekf_torque_command = inputs.get("torque_command")
            rec.metadata["cmd_drake.ekf"] = {
                "params": s.model_params.to_yaml(),
                "filter": yaml_dump_typed(_filter_parameters(result)),
                "initial_state": json.dumps(_json_floats(filter_initial_state(result)))}
    if s.reference is not None and s.reference.planned(s.model_params) is not None:
        rec.plan = np.asarray(result.references, dtype=float)[:, :3]
    rec.walls = [(list(c), list(z)) for c, z in s.reference.wall_boxes()] \
        if s.reference is not None else []
    return rec


def write_run_mcap(result, path, bag_metadata=None) -> dict:
    """Write the run's MCAP (`recording_from_result`, `cmd_drake.rosbridge.topics.topics`,
    `cmd_drake.rosbridge.mcap_file.write_mcap`) to ``path``, and with
    ``bag_metadata`` (a path) the rosbag2 ``metadata.yaml`` that makes its
    folder a ROS 2 bag (`cmd_drake.rosbridge.mcap_file.bag_metadata`); returns
    the messages per topic."""
    from pathlib import Path

    from cmd_drake.rosbridge import mcap_file
    from cmd_drake.rosbridge.topics import topics
    rec = recording_from_result(result)
    listed = topics(rec)
    with open(path, "wb") as f:
        counts = mcap_file.write_mcap(f, listed, rec.metadata)
    if bag_metadata is not None:
        Path(bag_metadata).write_text(mcap_file.bag_metadata(listed, Path(path).name))
    return counts


def warm_up(scenario=None) -> None:
    """Do ahead what the first `write_run_mcap` of a process costs besides its
    data (0.3 s of a 0.4 s first recording): the imports, rosbags' type store
    and its serializers, the schemas, the compressor, and with ``scenario``
    its YAML and URDF.  Writes a two-sample recording with every topic to
    memory (the run's MCAP child does this while the simulation runs,
    `cmd_drake.runner`)."""
    import io

    from cmd_drake.rosbridge import mcap_file
    from cmd_drake.rosbridge.topics import topics
    n, t = 4, np.array([0.0, 0.01])
    z = np.zeros((2, n))
    rec = Recording(n_w=n, wheel_positions=np.zeros(n), wheel_radius=0.05, t=t,
                    state=np.zeros((2, 8)), wheel_angles=z, wheel_rates=z, torque=z,
                    torque_t=t, torque_command=z, estimate=np.zeros((2, 8)),
                    estimate_variance=np.zeros((2, 5)), ekf_t=t,
                    ekf_measurements=np.zeros((2, n + 10)), ekf_torque_command=z,
                    plan=np.zeros((2, 3)), walls=[([0.0, 0.0], [0.1, 0.1])],
                    robot_description="<robot/>")
    mcap_file.write_mcap(io.BytesIO(), topics(rec), {"warm": {"up": "1"}})
    if scenario is not None:
        from cmd_drake.model.geometry import body_dimensions
        from cmd_drake.rosbridge.urdf import cmd_urdf
        scenario_yaml(scenario)
        cmd_urdf(scenario.plant, body_dimensions(scenario.plant))
