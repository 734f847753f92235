"""Build and run a scenario's closed loop as a Drake diagram.

`build_diagram` wires::

    reference (source) --reference--> controller --wheel_torques--> plant
                                         ^                            |
                                         +-----------state------------+

plus vector loggers (`LogVectorOutput` with a ``publish_period``) of the plant
state and wheel angles and of the reference at ``log_rate_hz``, and of the
wheel torques at every control step; with a Meshcat, the CMD visualiser of
`cmd_drake.visualization.meshcat_viz`.  Every system is named.

With an ``actuators:`` section the torques pass through the wheel motors
(and, with ``compensation: true``, the thesis' compensation) on their way to
the plant: controller -> motor_compensation -> wheel_motors -> plant
(`_add_actuators`); the sensors are fed the motors' applied torques, the EKF
the controller's command (``actuators.filter_torques``).

Controller contract (every ``controller.type``): a system with input ports
``state`` (8) and ``reference`` (8) and output ``wheel_torques`` (n_w), its
output held between updates (no direct feedthrough), attributes ``period`` (s)
and ``torque_limit`` (N m).

Optional hooks (used by the trajectory references of
`cmd_drake.systems.trajectory_source`): a controller config with
``needs_reference = True`` gets the reference config in ``make_controller(params,
reference)``; a reference with ``trajectory`` gets ``make_source(params)``; a
controller input ``feedforward`` is wired to a source output of that name; and a
reference's ``draw(meshcat, params)``, ``summary_extras(times, states, params)``
(extra summary.json entries) and ``write_outputs(result, folder)`` (extra files)
are called when present.

`run_scenario` simulates it with Drake's Simulator.  Integrator (scenario
``integrator``, default): fixed-step RK3 with the step equal to the control
period, so no step straddles a torque change.  Measured on balance.yaml against
RK5 at accuracy 1e-12 (max state error over 10 s; wall time on a shared core):

=================================  ==========  ============  =========
integrator                          pos. error  vel. error    wall (s)
=================================  ==========  ============  =========
RK2 fixed 2 ms                      1.6e-5 m    7.2e-5 m/s    0.30
RK3 fixed 2 ms (default)            5.7e-8 m    1.7e-7 m/s    0.39
RK3 error control, accuracy 1e-6    3.0e-8 m    6.0e-8 m/s    0.47
RK5 fixed 2 ms                      7e-14 m     3e-13 m/s     0.86
=================================  ==========  ============  =========

Error-controlled RK3 takes about as many steps (the 2 ms control events cap
the step anyway) plus error estimation, for no useful gain in accuracy.

Logged torques: Drake handles the periodic discrete update at ``t_k`` at the
start of the step that leaves ``t_k`` and the loggers' publish at the end of
the step that reaches it, so the torque sample logged at ``t_k+1`` is the one
applied on ``[t_k, t_k+1)``.  `RunResult.torque_times` / `torques` are shifted
accordingly: ``torques[k]`` is the torque held from ``torque_times[k] = k T``.

The run stops early when ``|theta_p|`` passes ``upright_limit_rad`` (a Simulator
monitor); the summary then says ``upright: false`` and ``fell_at_s``.

Outputs (``out_dir``): ``log.npz``, ``log.csv``, ``states.png``,
``torques.png``, ``path.png``, ``replay.html`` and ``summary.json``.  Nothing is
written until the simulation has finished; the files are first written into a
temporary folder next to ``out_dir`` and then moved in one by one with
``os.replace``, so a failure leaves ``out_dir`` as it was; files of an earlier
run in ``out_dir`` that the new run does not write are then removed (only this
tool's files: `KNOWN_OUTPUTS` and what the old ``summary.json`` lists).

Run ``python -m cmd_drake.runner --render-graphs`` to regenerate the diagram
graphs ``diagrams/<scenario>.svg`` (needs graphviz ``dot``).
"""

import json
import math
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cmd_drake.errors import CmdError, ScenarioError
from cmd_drake.scenario import STATE_NAMES, Scenario, load_scenario

REPO = Path(__file__).resolve().parents[1]
DIAGRAMS = REPO / "diagrams"


@dataclass
class BuiltDiagram:
    """The pieces of a built closed loop."""

    diagram: object
    plant: object
    controller: object
    reference_source: object
    state_logger: object
    wheel_angle_logger: object
    torque_logger: object
    reference_logger: object
    controller_info: dict
    visualizer: object = None
    estimation: object = None  # cmd_drake.systems.ekf.EkfEstimator with estimator: ekf
    actuators: dict = None  # {"motors": WheelMotors, "compensation": ...} with actuators:


@dataclass
class RunResult:
    """Logs and summary of one run.

    ``times`` (N) and ``states`` (N x 8), ``wheel_angles`` (N x n_w),
    ``references`` (N x 8) at the log rate; ``torques`` (M x n_w) the torque
    held from ``torque_times`` (M) on, one row per control step;
    ``torques_at_log`` (N x n_w) the torque in effect at each ``times`` sample.
    """

    scenario: Scenario
    times: np.ndarray
    states: np.ndarray
    wheel_angles: np.ndarray
    references: np.ndarray
    torque_times: np.ndarray
    torques: np.ndarray
    torques_at_log: np.ndarray
    summary: dict
    files: dict = field(default_factory=dict)
    estimation: dict = None  # estimator: ekf: EkfEstimator.collect() logs at `times`


# ----------------------------------------------------------------------------
def build_diagram(scenario: Scenario, meshcat=None) -> BuiltDiagram:
    """Wire plant, controller, reference and loggers (and a visualiser when a
    ``meshcat`` is given).  Raises `ScenarioError` / `ParameterError`."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from cmd_drake.systems.plant import CmdPlant

    scenario.validate()
    params = scenario.plant
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("cmd_plant", CmdPlant(params, wheel_angles=True))
    if getattr(scenario.controller, "needs_reference", False):  # e.g. tvlqr: gains along it
        controller, info = scenario.controller.make_controller(params, scenario.reference)
    else:
        controller, info = scenario.controller.make_controller(params)
    controller.set_name(f"{scenario.controller.type}_controller")
    builder.AddSystem(controller)
    reference = scenario.reference
    if reference is None:
        from pydrake.systems.primitives import ConstantVectorSource
        source = ConstantVectorSource(np.zeros(8))
    elif hasattr(reference, "trajectory"):  # planned trajectories: sampled for this plant
        source = reference.make_source(params)
    else:
        source = reference.make_source()
    source.set_name("reference")
    builder.AddSystem(source)
    estimation = None
    state_port = plant.get_state_output_port()
    command_port = controller.GetOutputPort("wheel_torques")
    # actuators: controller -> (compensation) -> motors -> plant (4.3)
    applied_port, actuators = _add_actuators(builder, scenario, plant, command_port)
    if scenario.estimator == "ekf":  # plant -> sensors -> EKF -> controller (4.5-4.6)
        from cmd_drake.config.ekf import add_ekf_estimator
        applied = scenario.actuators is not None and \
            scenario.actuators.filter_torques == "applied"
        estimation = add_ekf_estimator(builder, plant, applied_port, params, scenario.ekf,
                                       scenario.initial_state,
                                       commanded_torques=applied_port if applied else command_port)
        state_port = estimation.ekf.get_estimated_state_output_port()
    if actuators is not None and "compensation" in actuators:
        _connect_compensation(builder, actuators["compensation"], plant, estimation, params)
    builder.Connect(state_port, controller.GetInputPort("state"))
    builder.Connect(source.get_output_port(), controller.GetInputPort("reference"))
    if controller.HasInputPort("feedforward") and source.HasOutputPort("feedforward"):
        builder.Connect(source.GetOutputPort("feedforward"), controller.GetInputPort("feedforward"))
    builder.Connect(applied_port, plant.get_wheel_torques_input_port())

    log_period = 1.0 / scenario.log_rate_hz
    state_logger = LogVectorOutput(plant.get_state_output_port(), builder, log_period)
    state_logger.set_name("state_logger")
    wheel_logger = LogVectorOutput(plant.get_wheel_angles_output_port(), builder, log_period)
    wheel_logger.set_name("wheel_angle_logger")
    reference_logger = LogVectorOutput(source.get_output_port(), builder, log_period)
    reference_logger.set_name("reference_logger")
    torque_logger = LogVectorOutput(controller.GetOutputPort("wheel_torques"), builder,
                                    controller.period)
    torque_logger.set_name("torque_logger")
    if estimation is not None:
        estimation.add_loggers(builder, log_period)
    visualizer = None
    if meshcat is not None:
        from cmd_drake.visualization.meshcat_viz import add_cmd_visualizer
        visualizer = add_cmd_visualizer(builder, plant, meshcat, params)
    diagram = builder.Build()
    diagram.set_name(f"cmd_{scenario.name}")
    return BuiltDiagram(diagram=diagram, plant=plant, controller=controller,
                        reference_source=source, state_logger=state_logger,
                        wheel_angle_logger=wheel_logger, torque_logger=torque_logger,
                        reference_logger=reference_logger, controller_info=info,
                        visualizer=visualizer, estimation=estimation, actuators=actuators)


def _add_actuators(builder, scenario, plant, command_port):
    """Add `WheelMotors` (and `MotorCompensation`) for ``scenario.actuators``;
    returns ``(port that drives the plant, {"motors": ..., "compensation":
    ...} or None)``.  The compensation's state inputs are wired later
    (`_connect_compensation`)."""
    config = scenario.actuators
    if config is None:
        return command_port, None
    from cmd_drake.systems.actuators import (MotorCompensation, MotorCompensationParameters,
                                             WheelMotors)
    motors = builder.AddNamedSystem("wheel_motors", WheelMotors(scenario.plant, config.motors()))
    builder.Connect(plant.get_state_output_port(), motors.get_state_input_port())
    builder.Connect(plant.get_wheel_angles_output_port(), motors.get_wheel_angles_input_port())
    parts = {"motors": motors}
    if config.compensation:
        comp = builder.AddNamedSystem("motor_compensation", MotorCompensation(
            scenario.plant, MotorCompensationParameters(model=config.motors())))
        builder.Connect(command_port, comp.get_torque_command_input_port())
        command_port = comp.get_compensated_command_output_port()
        parts["compensation"] = comp
    builder.Connect(command_port, motors.get_torque_command_input_port())
    return motors.get_wheel_torques_output_port(), parts


def _connect_compensation(builder, comp, plant, estimation, params):
    """The compensation's state and wheel angles: the truth, or with the EKF
    the estimate and ``encoder_angles + theta_p_hat`` (the encoders read the
    wheel angle relative to the body, which is what cogging depends on)."""
    if estimation is None:
        builder.Connect(plant.get_state_output_port(), comp.get_state_input_port())
        builder.Connect(plant.get_wheel_angles_output_port(), comp.get_wheel_angles_input_port())
        return
    from pydrake.systems.primitives import MatrixGain, Multiplexer
    n = params.n_w
    est = estimation.ekf.get_estimated_state_output_port()
    mux = builder.AddNamedSystem("estimated_wheel_angles_mux", Multiplexer([8, n]))
    D = np.zeros((n, 8 + n))
    D[:, 3] = 1.0                      # + theta_p_hat
    D[:, 8:] = np.eye(n)               # encoder angles
    gain = builder.AddNamedSystem("estimated_wheel_angles", MatrixGain(D))
    builder.Connect(est, mux.get_input_port(0))
    builder.Connect(estimation.sensors.get_encoder_angles_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(0), gain.get_input_port())
    builder.Connect(est, comp.get_state_input_port())
    builder.Connect(gain.get_output_port(), comp.get_wheel_angles_input_port())


def _make_simulator(scenario, built, realtime_rate):
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import EventStatus

    integ = scenario.integrator
    max_step = integ.max_step_s if integ.max_step_s is not None else built.controller.period
    simulator = Simulator(built.diagram)
    config = SimulatorConfig(integration_scheme=integ.scheme, max_step_size=max_step,
                             accuracy=integ.accuracy, use_error_control=not integ.fixed_step,
                             target_realtime_rate=realtime_rate)
    try:
        ApplySimulatorConfig(config, simulator)
    except Exception as e:
        raise ScenarioError(f"integrator: {' '.join(str(e).split())}") from None
    context = simulator.get_mutable_context()
    # every random element (the sensors' errors and noise) is drawn in the
    # Context: one seed, one reproducible run (before the plant's state,
    # which SetRandomContext resets to its default)
    from pydrake.common import RandomGenerator
    built.diagram.SetRandomContext(context, RandomGenerator(int(scenario.ekf.seed)))
    plant = built.plant
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetState(plant_context, np.asarray(scenario.initial_state, dtype=float),
                   np.zeros(plant.n_w))
    limit = scenario.upright_limit_rad
    state_vector = plant_context.get_continuous_state_vector()

    def monitor(root_context):
        if abs(state_vector.GetAtIndex(3)) > limit:
            return EventStatus.ReachedTermination(plant, "fell: |theta_p| > upright_limit_rad")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    return simulator, max_step


def _recording_meshcat():
    """One Meshcat per process for the HTML replays (no browser needed)."""
    global _MESHCAT
    if _MESHCAT is None:
        import logging

        from pydrake.geometry import Meshcat, MeshcatParams
        logger = logging.getLogger("drake")
        level = logger.level
        logger.setLevel(logging.WARNING)  # its URL is of no use: it only records
        try:
            _MESHCAT = Meshcat(MeshcatParams(host="localhost", port=None))
        finally:
            logger.setLevel(level)
    return _MESHCAT


_MESHCAT = None


def run_scenario(scenario: Scenario, out_dir=None, meshcat=None, duration=None,
                 realtime_rate=None, replay: bool = True, plots: bool = True) -> RunResult:
    """Simulate a scenario; optionally write its outputs into ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path, optional
        Where to write logs, plots, the HTML replay and ``summary.json``.
    meshcat : pydrake.geometry.Meshcat, optional
        A live Meshcat to draw into (and record from).  Without one, and with
        ``out_dir`` and ``replay``, a process-wide recording Meshcat is used.
    duration : float, optional
        Overrides ``scenario.duration``.
    realtime_rate : float, optional
        Overrides ``scenario.realtime_rate`` (0: as fast as possible).
    replay, plots : bool
        Write the HTML replay / the PNG plots (with ``out_dir``).

    Returns
    -------
    RunResult
    """
    changes = {}
    if duration is not None:
        changes["duration"] = duration
    if realtime_rate is not None:
        changes["realtime_rate"] = realtime_rate
    if changes:
        scenario = scenario.replace(**changes)
    scenario.validate()
    if meshcat is None and out_dir is not None and replay:
        meshcat = _recording_meshcat()
        meshcat.Delete()
    built = build_diagram(scenario, meshcat=meshcat)
    simulator, max_step = _make_simulator(scenario, built, scenario.realtime_rate)
    recording = meshcat is not None and (out_dir is not None and replay)
    if meshcat is not None:
        from cmd_drake.visualization import meshcat_viz as viz
        draw = getattr(scenario.reference, "draw", None)  # waypoints, planned path, walls
        if draw is not None:
            draw(meshcat, scenario.plant)
    if recording:
        viz.start_recording(meshcat, fps=30)

    simulator.Initialize()
    wall0 = time.perf_counter()
    status = simulator.AdvanceTo(scenario.duration)
    wall = time.perf_counter() - wall0
    if recording:
        viz.finish_recording(meshcat)
    fell = status.reason() == status.ReturnReason.kReachedTerminationCondition

    result = _collect(scenario, built, simulator, wall, fell, max_step)
    if out_dir is not None:
        result.files = _write_outputs(result, Path(out_dir), meshcat if recording else None,
                                      plots)
    return result


def _log(logger, context):
    log = logger.FindLog(context)
    return log.sample_times().copy(), log.data().T.copy()


def _collect(scenario, built, simulator, wall, fell, max_step):
    context = simulator.get_context()
    t_end = float(context.get_time())
    times, states = _log(built.state_logger, context)
    _, wheel = _log(built.wheel_angle_logger, context)
    _, refs = _log(built.reference_logger, context)
    tt, tau_logged = _log(built.torque_logger, context)
    period = built.controller.period
    # Shift (module docstring): the sample logged at t_k+1 was applied from t_k.
    torque_times = tt[1:] - period
    torques = tau_logged[1:]
    # The last sample times may miss the end state: append it.
    x_end = built.plant.GetOutputPort("state").Eval(built.plant.GetMyContextFromRoot(context))
    if times.size == 0 or times[-1] < t_end - 1e-12:
        times = np.append(times, t_end)
        states = np.vstack([states, x_end])
        wheel = np.vstack([wheel, built.plant.GetOutputPort("wheel_angles").Eval(
            built.plant.GetMyContextFromRoot(context))])
        refs = np.vstack([refs, built.reference_source.get_output_port().Eval(
            built.reference_source.GetMyContextFromRoot(context))])
    if torques.shape[0] == 0:
        torque_times = np.zeros(1)
        torques = np.asarray(
            built.controller.GetOutputPort("wheel_torques").Eval(
                built.controller.GetMyContextFromRoot(context)))[None, :]
    idx = np.clip(np.searchsorted(torque_times, times + 1e-9 * period, side="right") - 1,
                  0, len(torque_times) - 1)
    tau_at_log = torques[idx]
    summary = _summary(scenario, built, times, states, refs, torques, t_end, wall, fell,
                       max_step)
    summary["estimator"] = scenario.estimator
    if scenario.actuators is not None:
        import dataclasses
        summary["actuators"] = dataclasses.asdict(scenario.actuators)
    estimation = None
    if built.estimation is not None:
        from cmd_drake.config.ekf import estimation_summary
        estimation = built.estimation.collect(context, times)
        summary.update(estimation_summary(times, states, estimation))
        summary["estimator_info"] = built.estimation.info
    return RunResult(scenario=scenario, times=times, states=states, wheel_angles=wheel,
                     references=refs, torque_times=torque_times, torques=torques,
                     torques_at_log=tau_at_log, summary=summary, estimation=estimation)


def _json_safe(obj):
    """Strict JSON: non-finite floats become null (JSON has no inf or NaN)."""
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _summary(scenario, built, times, states, refs, torques, t_end, wall, fell, max_step):
    """The run's ``summary.json`` entries.

    ``final_position_error_m`` / ``rms_position_error_m``: ``|(x, y) - (x_r,
    y_r)|`` at the last sample / RMS over every logged sample, the transient
    included.  For a set-point step that RMS therefore mostly measures how far
    and how fast the step goes, not a steady tracking error (the final error is
    the steady one).  References whose 8-vector carries no position
    (``has_position = False``, e.g. ``type: velocity``: slots 0-2 are zero) get
    ``null`` for both and for ``final_yaw_error_rad``; their own errors come
    from ``summary_extras``.
    """
    limit = scenario.torque_limit
    has_position = scenario.reference is None or getattr(scenario.reference, "has_position", True)
    pos_err = np.linalg.norm(states[:, :2] - refs[:, :2], axis=1)
    yaw_err = (states[:, 2] - refs[:, 2] + math.pi) % (2 * math.pi) - math.pi
    abs_theta = np.abs(states[:, 3])
    fell_at = None
    if fell:
        fell_at = t_end
    max_tau = float(np.max(np.abs(torques)))
    saturated = np.any(np.abs(torques) >= limit * (1 - 1e-12), axis=1)
    s = {
        "scenario": scenario.name,
        "controller": scenario.controller.type,
        "controller_info": built.controller_info,
        "n_w": scenario.plant.n_w,
        "duration_s": t_end,
        "requested_duration_s": float(scenario.duration),
        "wall_s": wall,
        "realtime_factor": t_end / wall if wall > 0 else math.inf,
        "target_realtime_rate": float(scenario.realtime_rate),
        "final_state": [float(v) for v in states[-1]],
        "final_position_error_m": float(pos_err[-1]) if has_position else None,
        "final_yaw_error_rad": float(abs(yaw_err[-1])) if has_position else None,
        "max_abs_theta_p_rad": float(np.max(abs_theta)),
        "final_abs_theta_p_rad": float(abs_theta[-1]),
        "max_abs_tau_Nm": max_tau,
        "torque_limit_Nm": limit if math.isfinite(limit) else None,  # null: unsaturated
        "saturated_steps": int(np.sum(saturated)),
        "control_steps": int(len(torques)),
        "upright": (not fell) and bool(np.all(abs_theta <= scenario.upright_limit_rad)),
        "upright_limit_rad": scenario.upright_limit_rad,
        "fell_at_s": fell_at,
        "control_rate_hz": 1.0 / built.controller.period,
        "log_rate_hz": scenario.log_rate_hz,
        "integrator": {"scheme": scenario.integrator.scheme,
                       "fixed_step": scenario.integrator.fixed_step,
                       "max_step_s": max_step,
                       "accuracy": None if scenario.integrator.fixed_step
                       else scenario.integrator.accuracy},
    }
    if scenario.reference is not None:
        s["reference"] = scenario.reference.type
        s["rms_position_error_m"] = float(np.sqrt(np.mean(pos_err ** 2))) if has_position \
            else None
        extras = getattr(scenario.reference, "summary_extras", None)  # e.g. min_clearance_m
        if extras is not None:
            s.update(extras(times, states, scenario.plant))
    return s


# ----------------------------------------------------------------------------
# Output files
# ----------------------------------------------------------------------------
def csv_header(n_w: int):
    """Column names of ``log.csv`` (thesis notation, SI units)."""
    return (["t"] + list(STATE_NAMES) + [f"theta_{i + 1}" for i in range(n_w)]
            + [f"tau_{i + 1}" for i in range(n_w)] + ["x_r", "y_r", "phi_r"])


#: Files every run may write (the optional ones included); see `_previous_outputs`.
KNOWN_OUTPUTS = ("log.npz", "log.csv", "states.png", "torques.png", "path.png",
                 "tracking.png", "top_view.png", "replay.html", "summary.json")


def _previous_outputs(out_dir):
    """Names of the files an earlier run wrote into ``out_dir``: the
    `KNOWN_OUTPUTS` present plus those its ``summary.json`` lists under
    ``files`` (plain names only).  Nothing else in the folder is touched."""
    names = {n for n in KNOWN_OUTPUTS if (out_dir / n).is_file()}
    try:
        listed = json.loads((out_dir / "summary.json").read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        listed = []
    for n in listed if isinstance(listed, list) else []:
        if isinstance(n, str) and n and n == Path(n).name and not n.startswith(".") \
                and (out_dir / n).is_file():
            names.add(n)
    return names


def _write_outputs(result, out_dir, meshcat, plots):
    """Write every output into a temp folder, then move each file into ``out_dir``;
    files of an earlier run there that this run does not write (e.g. a
    ``top_view.png`` or a ``replay.html`` written with other options) are then
    removed, so the folder holds one run's outputs only."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    try:
        names = _write_all(result, tmp, meshcat, plots)
        out_dir.mkdir(parents=True, exist_ok=True)
        stale = _previous_outputs(out_dir) - set(names.values())
        umask = os.umask(0)
        os.umask(umask)
        files = {}
        for key, name in names.items():
            os.chmod(tmp / name, 0o666 & ~umask)
            os.replace(tmp / name, out_dir / name)
            files[key] = str(out_dir / name)
        for name in sorted(stale):
            (out_dir / name).unlink(missing_ok=True)
        return files
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _write_all(result, d, meshcat, plots):
    s = result.scenario
    n = s.plant.n_w
    names = {}
    np.savez(d / "log.npz", t=result.times, x=result.states, wheel_angles=result.wheel_angles,
             x_ref=result.references, tau=result.torques_at_log,
             tau_t=result.torque_times, tau_control=result.torques,
             state_names=np.array(STATE_NAMES),
             **({} if result.estimation is None else  # estimator: ekf
                {"x_hat": result.estimation["estimated_state"],
                 "bias_hat": result.estimation["bias_estimates"],
                 "bias_true": result.estimation["true_gyro_bias_filter_frame"],
                 "P_diag": result.estimation["covariance"]}))
    names["npz"] = "log.npz"
    table = np.column_stack([result.times, result.states, result.wheel_angles,
                             result.torques_at_log, result.references[:, :3]])
    np.savetxt(d / "log.csv", table, delimiter=",", header=",".join(csv_header(n)),
               comments="", fmt="%.10g")
    names["csv"] = "log.csv"
    if plots:
        from cmd_drake.visualization import plots as P
        title = f"{s.name}: {s.controller.type}"
        P.plot_states(result.times, result.states, d / "states.png",
                      reference=result.references, title=title)
        P.plot_torques(result.torque_times, result.torques, d / "torques.png",
                       limit=s.torque_limit if math.isfinite(s.torque_limit) else None,
                       title=title)
        ref_xy = None if s.reference is None else result.references[-1, :2]
        waypoints = None
        if hasattr(s.reference, "trajectory"):  # a planned path, not a set point
            planned = s.reference.trajectory(s.plant)
            ref_xy = planned.path_xy()
            waypoints = None if not planned.waypoints else \
                [[w.x, w.y] for w in planned.waypoints]
        P.plot_path(result.states[:, 0], result.states[:, 1], d / "path.png",
                    reference_xy=ref_xy, waypoints=waypoints, title=title)
        names.update(states_png="states.png", torques_png="torques.png", path_png="path.png")
        write = getattr(s.reference, "write_outputs", None)  # thesis-style figures
        if write is not None:
            names.update(write(result, d))
    if meshcat is not None:
        from cmd_drake.visualization.meshcat_viz import save_replay_html
        save_replay_html(meshcat, d / "replay.html")
        names["replay"] = "replay.html"
    summary = dict(result.summary)
    summary["files"] = sorted(names.values()) + ["summary.json"]
    with open(d / "summary.json", "w") as f:
        json.dump(_json_safe(summary), f, indent=2, allow_nan=False)
    result.summary = summary
    names["summary"] = "summary.json"
    return names


# ----------------------------------------------------------------------------
# Diagram graphs
# ----------------------------------------------------------------------------
def graphviz_string(scenario: Scenario) -> str:
    """The closed loop's graph (Graphviz dot source), without a visualiser.

    Drake numbers the nodes by process-wide system ids and emits the edges in
    an unspecified order; both are made canonical here (ids renumbered in
    order of appearance, edges sorted) so that re-rendering gives the same SVG.
    """
    return _canonical_dot(build_diagram(scenario).diagram.GetGraphvizString())


def _canonical_dot(src: str) -> str:
    import re
    ids = {}

    def renumber(m):
        key = (m.group(1), m.group(2))
        if key not in ids:
            ids[key] = len([k for k in ids if k[0] == m.group(1)]) + 1
        return f"{m.group(1)}{ids[key]}"

    src = re.sub(r"\b(s|cluster|_)(\d+)(?=[:\s\[;{]|diagram|subsystems)", renumber, src)
    lines = src.splitlines()
    edge = [i for i, line in enumerate(lines) if " -> " in line]
    if edge:
        block = sorted(lines[i] for i in edge)
        for i, line in zip(edge, block):
            lines[i] = line
    return "\n".join(lines) + "\n"


def render_graph(scenario: Scenario, path) -> Path:
    """Render the diagram graph to SVG with graphviz ``dot`` (written atomically)."""
    dot = shutil.which("dot")
    if dot is None:
        raise CmdError("graphviz 'dot' is not installed (apt-get install graphviz)")
    src = graphviz_string(scenario)
    proc = subprocess.run([dot, "-Tsvg"], input=src.encode(), capture_output=True, check=False)
    if proc.returncode != 0:
        raise CmdError(f"dot failed: {' '.join(proc.stderr.decode().split())}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(proc.stdout)
    os.replace(tmp, path)
    return path


def render_all_graphs(directory=DIAGRAMS):
    """Render ``<directory>/<name>.svg`` for every scenario YAML there."""
    written = []
    for yaml_file in sorted(Path(directory).glob("*.yaml")):
        scenario = load_scenario(yaml_file)
        written.append(render_graph(scenario, yaml_file.with_suffix(".svg")))
    return written


def main(argv=None):
    import argparse
    parser = argparse.ArgumentParser(
        prog="python -m cmd_drake.runner",
        description="Regenerate the diagram graphs (diagrams/*.svg) or run one scenario.")
    parser.add_argument("--render-graphs", action="store_true",
                        help="render diagrams/<scenario>.svg for every diagrams/*.yaml")
    parser.add_argument("scenario", nargs="?", help="a scenario YAML to run (no outputs)")
    args = parser.parse_args(argv)
    if args.render_graphs:
        for p in render_all_graphs():
            print(p)
    if args.scenario:
        r = run_scenario(load_scenario(args.scenario))
        print(json.dumps(r.summary, indent=2))
    if not args.render_graphs and not args.scenario:
        parser.print_help()


if __name__ == "__main__":
    main()
