"""The one wiring layer: a `Scenario` (data) -> a Drake diagram -> a simulated run.

As Drake's ``examples/hardware_sim`` does it, `build` is a short list of
``apply_*_config(config, builder, ...)`` calls, each adding what its config
describes::

    reference (source) --reference--> controller --wheel_torques--> [actuators] --> plant
                                         ^                                           |
                                         +--- state (truth, or the estimator's) -----+

plus logs of the plant state and wheel angles and of the reference at
``log_rate_hz``, of the wheel torques (and the controller outputs its config
lists in ``logged_outputs``) at every control step (one ``VectorLogSink`` per
period, `cmd_drake.signal_logs`; each signal's `SignalLog` is read like
Drake's logger), and,
with a Meshcat only, the drawing on SceneGraph (`cmd_drake.visualization.scene.add_scene_visualizer`: the
model file's MultibodyPlant, never stepped, and Drake's ``MeshcatVisualizer``).
Every system is named.  Nothing else in
the package builds a closed loop.

`simulate` owns the rest of a run: the simulator (the scenario's Drake
``SimulatorConfig``, `ApplySimulatorConfig`), the run's randomness
(``diagram.SetRandomContext(context, RandomGenerator(seed))``; the plant's
default state is the scenario's initial state, so a randomised context starts
there too), the fall monitor, the logs and their alignment (`held_samples`),
and the summary.  `make_simulator` gives the same simulator for Drake's
``RandomSimulation`` / ``MonteCarloSimulation``.

Logged torques: Drake handles the periodic discrete update at ``t_k`` at the
start of the step that leaves ``t_k`` and the loggers' publish at the end of
the step that reaches it, so the sample logged at ``t_k+1`` is the one held
on ``[t_k, t_k+1)`` (`held_samples`): ``RunResult.torques[k]`` is the torque
held from ``torque_times[k] = k T``.

The run stops early when ``|theta_p|`` passes ``upright_limit_rad`` (a Simulator
monitor); the summary then says ``upright: false`` and ``fell_at_s``.

The plant is the continuous `CmdPlant` or, with the scenario's ``plant_mode:
discrete``, `cmd_drake.systems.discrete_plant.DiscreteCmdPlant`: the same ports, the
wheel motors then inside it (`apply_actuators_config`).
"""

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional

import numpy as np
from pydrake.systems.framework import Diagram, System

from cmd_drake.errors import ScenarioError
from cmd_drake.results import RunResult, collect
from cmd_drake.scenario import Scenario
from cmd_drake.systems.discrete_plant import DiscreteCmdPlant
from cmd_drake.visualization.scene import add_scene_visualizer, scene_boxes

if TYPE_CHECKING:   # for the annotations only
    from pydrake.geometry import MeshcatVisualizer

    from cmd_drake.config.ekf import EkfEstimator
    from cmd_drake.signal_logs import LogBook, SignalLog


@dataclass
class BuiltDiagram:
    """The pieces of a built closed loop (``diagram`` is an ordinary Drake
    ``Diagram``: use it with ``Simulator``, ``RandomSimulation`` and
    ``MonteCarloSimulation``)."""

    scenario: Scenario
    diagram: Diagram
    plant: System                 # CmdPlant or DiscreteCmdPlant
    controller: System
    reference_source: System
    state_logger: "SignalLog"
    wheel_angle_logger: "SignalLog"
    torque_logger: "SignalLog"
    reference_logger: "SignalLog"
    controller_info: dict
    controller_loggers: "dict[str, SignalLog]" = field(default_factory=dict)
    visualizer: "Optional[MeshcatVisualizer]" = None
    #: the estimator's wiring (what its config's ``add_filter`` returned) when there is one
    estimation: "Optional[EkfEstimator]" = None
    #: ``{"motors": WheelMotors, "compensation": ...}`` with actuators
    actuators: Optional[dict] = None
    logs: "Optional[LogBook]" = None   # the run's loggers

    @property
    def period(self) -> float:
        """The controller's update period (s; 0 for a continuous law)."""
        return float(self.controller.period)


# ----------------------------------------------------------------------------
# apply_*_config: each adds what its config describes
# ----------------------------------------------------------------------------
def apply_plant_config(params, builder, initial_state, scenario=None, model=None):
    """The CMD plant, its default state the run's initial state: `CmdPlant`
    with wheel angles, or with the ``scenario``'s ``plant_mode: discrete`` a
    `DiscreteCmdPlant` ticking at `plant_period` with steps of at most the
    simulator's ``max_step_size``; the scenario's wheel motors (and their
    compensation when it is fed the true state) are then inside it, its input
    their command (`apply_actuators_config`).  ``model``: what the
    compensation assumes (default ``params``)."""
    if scenario is None or scenario.plant_mode == "continuous":
        from cmd_drake.systems.plant import CmdPlant
        return builder.AddNamedSystem("cmd_plant", CmdPlant(params, wheel_angles=True,
                                                            initial_state=initial_state))
    from cmd_drake.systems.discrete_plant import plant_period
    motors = compensation = None
    if scenario.actuators is not None:
        from cmd_drake.model.motors import MotorCompensationParameters
        from cmd_drake.systems.actuators import compensation_model, wheel_motor_model
        motors = wheel_motor_model(params, scenario.actuators.motors())
        if scenario.actuators.compensation and scenario.estimator is None:
            compensation = compensation_model(params if model is None else model,
                                              MotorCompensationParameters(
                                                  model=scenario.actuators.motors()))
    return builder.AddNamedSystem("cmd_plant", DiscreteCmdPlant(
        params, plant_period(scenario), scenario.simulator_config().max_step_size,
        initial_state, motors=motors, compensation=compensation))


def apply_pushes_config(pushes, builder, plant, params, period):
    """The scenario's ``pushes`` (`cmd_drake.systems.push`): a Drake
    ``TrajectorySource`` of `push_trajectory` (named ``push_source``) and a
    ``ZeroOrderHold`` at the plant tick ``period`` (named
    ``push_hold``) into the plant's ``disturbance`` input (so both plant modes
    hold the push over whole ticks).  No pushes: nothing is added and the
    input stays unconnected (zero).  Returns the hold (its output is the push
    the plant integrates; `connect_pushes_to_sensors`) or None."""
    if not pushes:
        return None
    from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold

    from cmd_drake.model.disturbance import DISTURBANCE_SIZE
    from cmd_drake.systems.push import push_trajectory
    source = builder.AddNamedSystem("push_source", TrajectorySource(
        push_trajectory(pushes, params.h_p)))
    hold = builder.AddNamedSystem("push_hold", ZeroOrderHold(period, DISTURBANCE_SIZE))
    builder.Connect(source.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), plant.get_disturbance_input_port())
    return hold


def connect_pushes_to_sensors(builder, push_hold, sensors):
    """The plant's held push (``push_hold``, `apply_pushes_config`) into the
    sensor suite's ``disturbance`` (`cmd_drake.systems.sensor_suite`), so the
    accelerometer measures the pushed plant's acceleration, in both plant
    modes.  Nothing without pushes or sensors (their input stays zero)."""
    suite = getattr(sensors, "suite", None)
    if push_hold is None or suite is None:
        return
    builder.Connect(push_hold.get_output_port(), suite.get_disturbance_input_port())


def apply_reference_config(config, builder, params):
    """The reference source (named ``reference``): output port 0 the reference
    state (8); a constant upright origin when ``config`` is None."""
    if config is None:
        from pydrake.systems.primitives import ConstantVectorSource
        source = builder.AddSystem(ConstantVectorSource(np.zeros(8)))
    else:
        source = config.add_source(builder, params)
    source.set_name("reference")
    return source


def apply_controller_config(config, builder, params, reference=None):
    """The controller (named ``<type>_controller``); returns ``(system, info)``."""
    controller, info = config.make_controller(params, reference)
    controller.set_name(f"{config.type}_controller")
    builder.AddSystem(controller)
    return controller, info


def apply_actuators_config(config, builder, plant, command_port, params, model=None):
    """Wheel motors (and the thesis' compensation) between the command and the
    plant (4.3): controller -> [motor_compensation] -> wheel_motors -> plant.
    Returns ``(port that drives the plant, parts or None)``; the compensation's
    state inputs are wired by `connect_compensation`.  The motors are physics
    (``params``, the plant's); the compensation assumes ``model`` (what the
    robot's software believes, default ``params``)."""
    if config is None:
        return command_port, None
    from cmd_drake.systems.actuators import WheelMotors
    if getattr(plant, "has_motors", False):
        # a discrete plant with the motors (and a compensation on the truth)
        # inside: the command drives it, it gives the applied torques
        parts = {"motors": plant}
        if config.compensation and not plant.has_compensation:
            command_port = _add_compensation(builder, config, command_port, params, model, parts)
        builder.Connect(command_port, plant.get_wheel_torques_input_port())
        return plant.get_applied_torques_output_port(), parts
    motors = builder.AddNamedSystem("wheel_motors", WheelMotors(params, config.motors()))
    builder.Connect(plant.get_state_output_port(), motors.get_state_input_port())
    builder.Connect(plant.get_wheel_angles_output_port(), motors.get_wheel_angles_input_port())
    parts = {"motors": motors}
    if config.compensation:
        command_port = _add_compensation(builder, config, command_port, params, model, parts)
    builder.Connect(command_port, motors.get_torque_command_input_port())
    return motors.get_wheel_torques_output_port(), parts


def _add_compensation(builder, config, command_port, params, model, parts):
    """The thesis' cogging and friction compensation on ``command_port`` (it
    assumes ``model``, default ``params``); returns the compensated port."""
    from cmd_drake.model.motors import MotorCompensationParameters
    from cmd_drake.systems.actuators import MotorCompensation
    comp = builder.AddNamedSystem("motor_compensation", MotorCompensation(
        params if model is None else model, MotorCompensationParameters(model=config.motors())))
    builder.Connect(command_port, comp.get_torque_command_input_port())
    parts["compensation"] = comp
    return comp.get_compensated_command_output_port()


def apply_sensor_config(config, builder, plant, applied_port, params):
    """The sensors the estimator ``config`` reads, wired to the plant (their
    errors and noise drawn in the Context); None without an estimator."""
    if config is None:
        return None
    return config.add_sensors(builder, plant, applied_port, params)


def apply_estimator_config(config, builder, sensors, command_port, params, initial_state):
    """The state estimator on ``sensors``; returns its wiring (with
    ``ekf.get_estimated_state_output_port()``), or None when ``config`` is
    None (the controller sees the true state).  ``command_port`` is the torque
    command its model uses."""
    if config is None:
        return None
    return config.add_filter(builder, sensors, command_port, params, initial_state)


def connect_compensation(builder, comp, plant, estimation, params, estimate=None):
    """The compensation's state and wheel angles: the truth, or with an
    estimator the estimate (``estimate``, default the filter's
    ``estimated_state``) and ``encoder_angles + theta_p_hat`` (the encoders
    read the wheel angle relative to the body, which is what cogging depends on)."""
    if estimation is None:
        builder.Connect(plant.get_state_output_port(), comp.get_state_input_port())
        builder.Connect(plant.get_wheel_angles_output_port(), comp.get_wheel_angles_input_port())
        return
    from pydrake.systems.primitives import MatrixGain, Multiplexer
    n = params.n_w
    est = estimate if estimate is not None else estimation.ekf.get_estimated_state_output_port()
    # the encoder angles from the sensors' measurements vector (a state output:
    # no Python callback per tick), fields `measurement_layout`
    meas = estimation.sensors.get_measurements_output_port()
    angles = estimation.sensors.measurement_layout.encoder_angles
    mux = builder.AddNamedSystem("estimated_wheel_angles_mux", Multiplexer([8, meas.size()]))
    D = np.zeros((n, 8 + meas.size()))
    D[:, 3] = 1.0                                        # + theta_p_hat
    D[:, 8 + angles.start:8 + angles.stop] = np.eye(n)   # encoder angles
    gain = builder.AddNamedSystem("estimated_wheel_angles", MatrixGain(D))
    builder.Connect(est, mux.get_input_port(0))
    builder.Connect(meas, mux.get_input_port(1))
    builder.Connect(mux.get_output_port(0), gain.get_input_port())
    builder.Connect(est, comp.get_state_input_port())
    builder.Connect(gain.get_output_port(), comp.get_wheel_angles_input_port())


def build(scenario: Scenario, meshcat=None) -> BuiltDiagram:
    """Wire the scenario's closed loop (module docstring) and its loggers, and a
    visualiser when a ``meshcat`` is given.  Raises `ScenarioError` /
    `ParameterError` (one line naming the field)."""
    from pydrake.systems.framework import DiagramBuilder

    scenario.validate()
    params = scenario.plant          # the physics: plant, sensors, motors
    model = scenario.model_params    # what controller, planner and filter assume
    builder = DiagramBuilder()
    plant = apply_plant_config(params, builder, scenario.initial_state, scenario, model)
    from cmd_drake.systems.discrete_plant import plant_period
    push_hold = apply_pushes_config(scenario.pushes, builder, plant, params,
                                    plant_period(scenario))
    controller, info = apply_controller_config(scenario.controller, builder, model,
                                               scenario.reference)
    source = apply_reference_config(scenario.reference, builder, model)
    command_port = controller.GetOutputPort("wheel_torques")
    applied_port, actuators = apply_actuators_config(scenario.actuators, builder, plant,
                                                     command_port, params, model)
    filter_torques = command_port
    if scenario.actuators is not None and scenario.actuators.filter_torques == "applied":
        filter_torques = applied_port
    sensors = apply_sensor_config(scenario.estimator, builder, plant, applied_port,
                                  params)
    connect_pushes_to_sensors(builder, push_hold, sensors)
    estimation = apply_estimator_config(scenario.estimator, builder, sensors,
                                        filter_torques, model, scenario.initial_state)
    log_period = 1.0 / scenario.log_rate_hz
    compensation = actuators.get("compensation") if actuators is not None else None
    if estimation is None:
        state_port = plant.get_state_output_port()
    else:   # the readers of the estimate and their periods (0: at any time)
        readers = [controller.period, log_period]
        if scenario.simulator_config().publish_every_time_step:
            readers.append(0.0)                # the loggers then publish at every step
        if compensation is not None:   # read wherever the plant's output is read
            readers.append(plant.period if scenario.plant_mode == "discrete" else 0.0)
            if meshcat is not None:            # the drawing reads the plant at its frames
                readers.append(0.0)
        state_port = estimation.estimate_port(builder, readers, scenario.duration)
    if compensation is not None:
        connect_compensation(builder, compensation, plant, estimation, model, state_port)
    builder.Connect(state_port, controller.GetInputPort("state"))
    builder.Connect(source.get_output_port(), controller.GetInputPort("reference"))
    if controller.HasInputPort("feedforward"):
        if not source.HasOutputPort("feedforward"):
            raise ScenarioError(f"reference: the {scenario.controller.type} controller needs a "
                                f"feed-forward torque, which a {scenario.reference.type!r} "
                                f"reference does not give")
        builder.Connect(source.GetOutputPort("feedforward"), controller.GetInputPort("feedforward"))
    if not getattr(plant, "has_motors", False):   # else connected by apply_actuators_config
        builder.Connect(applied_port, plant.get_wheel_torques_input_port())

    control_period = controller.period if controller.period > 0 else log_period
    from cmd_drake.signal_logs import LogBook
    log = LogBook(log_period)
    state_logger = log(plant.get_state_output_port(), log_period, "state_logger")
    wheel_logger = log(plant.get_wheel_angles_output_port(), log_period, "wheel_angle_logger")
    reference_logger = log(source.get_output_port(), log_period, "reference_logger")
    torque_logger = log(command_port, control_period, "torque_logger")
    controller_loggers = {name: log(controller.GetOutputPort(name), control_period,
                                    f"controller_{name}_logger")
                          for name in scenario.controller.logged_outputs()}
    if estimation is not None:
        estimation.add_loggers(log, log_period)
    log.add_to(builder)
    visualizer = None
    if meshcat is not None:
        visualizer = add_scene_visualizer(builder, plant, meshcat, params,
                                          scene_boxes(scenario.reference))
    diagram = builder.Build()
    diagram.set_name(f"cmd_{scenario.name}")
    return BuiltDiagram(scenario=scenario, diagram=diagram, plant=plant, controller=controller,
                        reference_source=source, state_logger=state_logger,
                        wheel_angle_logger=wheel_logger, torque_logger=torque_logger,
                        reference_logger=reference_logger, controller_info=info,
                        controller_loggers=controller_loggers, visualizer=visualizer,
                        estimation=estimation, actuators=actuators, logs=log)


# ----------------------------------------------------------------------------
# Simulation
# ----------------------------------------------------------------------------
def make_simulator(built: BuiltDiagram, generator=None, realtime_rate: Optional[float] = None,
                   progress=None, progress_step: float = 0.0):
    """A Simulator of ``built.diagram`` with the scenario's ``SimulatorConfig``
    and the fall monitor.  With a ``generator`` (Drake's ``RandomGenerator``)
    the context is randomised from it; this is the ``make_simulator`` that
    Drake's ``RandomSimulation`` / ``MonteCarloSimulation`` take (they then
    randomise the context again from the same generator).  With ``progress``
    the monitor also calls ``progress(t)`` with the simulated time whenever it
    has advanced by ``progress_step`` s since the last call (the steps the
    Simulator takes are the same with or without it)."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import EventStatus

    scenario = built.scenario
    config = scenario.simulator_config()
    if realtime_rate is not None:
        from pydrake.systems.analysis import SimulatorConfig
        config = SimulatorConfig(integration_scheme=config.integration_scheme,
                                 max_step_size=config.max_step_size, accuracy=config.accuracy,
                                 use_error_control=config.use_error_control,
                                 start_time=config.start_time,
                                 target_realtime_rate=float(realtime_rate),
                                 publish_every_time_step=config.publish_every_time_step)
    simulator = Simulator(built.diagram)
    try:
        ApplySimulatorConfig(config, simulator)
    except Exception as e:
        raise ScenarioError(f"simulator: {' '.join(str(e).split())}") from None
    context = simulator.get_mutable_context()
    if generator is not None:
        built.diagram.SetRandomContext(context, generator)
    plant = built.plant
    limit = scenario.upright_limit_rad
    plant_context = plant.GetMyContextFromRoot(context)
    upright = EventStatus.Succeeded()   # returned by value: one object serves every step
    due = [0.0]   # with progress: the simulated time of its next call
    if scenario.plant_mode == "continuous":
        state_vector = plant_context.get_continuous_state_vector()

        def monitor(root_context):
            if abs(state_vector.GetAtIndex(3)) > limit:
                return EventStatus.ReachedTermination(plant, "fell: |theta_p| > upright_limit_rad")
            return upright

        def monitor_with_progress(root_context):
            t = root_context.get_time()
            if t >= due[0]:
                due[0] = t + progress_step
                progress(t)
            if abs(state_vector.GetAtIndex(3)) > limit:
                return EventStatus.ReachedTermination(plant, "fell: |theta_p| > upright_limit_rad")
            return upright
    else:
        # the discrete plant's state now (its output) is read only once the
        # state held at the last tick leans past half the limit: the lean cannot
        # cover the other half within one tick (a port evaluation per step was
        # ~4 % of the full loop), so the stop is the continuous plant's
        held = plant.hold.GetMyContextFromRoot(context).get_discrete_state_vector()
        state_port, half = plant.get_state_output_port(), 0.5 * limit

        def monitor(root_context):
            if abs(held.GetAtIndex(3)) > half and abs(state_port.Eval(plant_context)[3]) > limit:
                return EventStatus.ReachedTermination(plant, "fell: |theta_p| > upright_limit_rad")
            return upright

        def monitor_with_progress(root_context):
            t = root_context.get_time()
            if t >= due[0]:
                due[0] = t + progress_step
                progress(t)
            if abs(held.GetAtIndex(3)) > half and abs(state_port.Eval(plant_context)[3]) > limit:
                return EventStatus.ReachedTermination(plant, "fell: |theta_p| > upright_limit_rad")
            return upright

    simulator.set_monitor(monitor if progress is None else monitor_with_progress)
    return simulator


def simulate(built: BuiltDiagram, *, duration: Optional[float] = None,
             seed: Optional[int] = None, realtime_rate: Optional[float] = None,
             on_initialized=None, progress=None) -> RunResult:
    """Simulate a built closed loop and collect its logs and summary.

    Parameters
    ----------
    built : BuiltDiagram
    duration : float, optional
        Simulated time (default: the scenario's ``duration``).
    seed : int, optional
        The run's random seed (default: the scenario's ``random_seed``): the
        context is randomised with ``RandomGenerator(seed)``, so the same seed
        gives the same run bit for bit.
    realtime_rate : float, optional
        Overrides the ``SimulatorConfig``'s ``target_realtime_rate``.
    on_initialized : callable, optional
        Called with the simulator after ``Initialize`` (e.g. to start a
        Meshcat recording).
    progress : callable, optional
        Called with the simulated time (s) every 1/200 of ``duration`` while
        simulating and once at the end (e.g. `cmd_drake.progress.Progress.update_to`).

    Raises
    ------
    ScenarioError
        Before the simulator starts, naming ``duration``: the logs of a run
        that long would not fit in the memory available
        (`cmd_drake.signal_logs.LogBook.check_memory`).
    """
    from pydrake.common import RandomGenerator

    scenario = built.scenario
    seed = scenario.random_seed if seed is None else int(seed)
    duration = scenario.duration if duration is None else float(duration)
    simulator = make_simulator(built, RandomGenerator(seed), realtime_rate, progress,
                               duration / 200.0)
    if built.estimation is not None:
        built.estimation.check_duration(duration)   # the held estimate's grid (one-line error)
    if built.logs is not None:
        built.logs.check_memory(duration)   # before anything is allocated (one-line error)
    simulator.Initialize()
    if on_initialized is not None:
        on_initialized(simulator)
    wall0 = time.perf_counter()
    status = simulator.AdvanceTo(duration)
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(simulator.get_context().get_time())
    fell = status.reason() == status.ReturnReason.kReachedTerminationCondition
    result = collect(built, simulator.get_context(), wall, fell)
    result.summary["random_seed"] = seed
    if realtime_rate is not None:
        result.summary["target_realtime_rate"] = float(realtime_rate)
    return result
