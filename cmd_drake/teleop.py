"""Live teleoperation in the Meshcat browser viewer: ``cmd-drake teleop``.

`teleop_scenario` is the closed loop as data: the CMD under the thesis' MPC
(``preset: thesis_simulation``, DAQP) or the body-velocity backstepping
controller (5.3, saturated at the motor controllers' 0.1845 N m), the
reference a `cmd_drake.config.teleop.TeleopReference` (the sliders).
`run_teleop` builds it with the one wiring layer (`cmd_drake.diagram.build`,
the Meshcat visualiser included), then advances the simulator in short
chunks at real time until the Stop button (or a ``duration``), and returns
the run's logs and summary (`cmd_drake.results.collect`).  Meshcat serves on
localhost only.
"""

import time

from cmd_drake.config.teleop import TeleopReference
from cmd_drake.scenario import Scenario, default_simulator_config

CONTROLLERS = ("mpc", "backstepping")


def teleop_scenario(controller: str = "mpc") -> Scenario:
    """The teleoperation closed loop (module docstring)."""
    if controller == "mpc":
        from cmd_drake.config.mpc import MpcControllerConfig
        ctrl = MpcControllerConfig(preset="thesis_simulation", solver="daqp")
        ref = TeleopReference(mode="position")
        step = 0.0035
    elif controller == "backstepping":
        from cmd_drake.config.backstepping import BodyVelocityControllerConfig
        ctrl = BodyVelocityControllerConfig(torque_limit=0.1845)
        ref = TeleopReference(mode="velocity", limits=[0.5, 0.5, 1.5])
        step = 0.002
    else:
        raise ValueError(f"controller: must be one of {', '.join(CONTROLLERS)}, "
                         f"got {controller!r}")
    return Scenario(name=f"teleop_{controller}", duration=1e6, controller=ctrl, reference=ref,
                    log_rate_hz=50.0, simulator=default_simulator_config(step))


def run_teleop(meshcat, controller: str = "mpc", duration=None, realtime_rate: float = 1.0,
               chunk: float = 0.05, on_chunk=None):
    """Teleoperate until the Stop button, ``duration`` (s) or a fall.

    ``on_chunk(simulator, source)`` is called after every ``chunk`` s of
    simulated time (a test sets slider values there).  Returns the `RunResult`.
    """
    from cmd_drake.diagram import build, make_simulator
    from cmd_drake.results import collect
    scenario = teleop_scenario(controller)
    scenario.reference.attach(meshcat)
    built = build(scenario, meshcat=meshcat)
    from cmd_drake.visualization.meshcat_viz import frame_camera
    frame_camera(meshcat, [scenario.initial_state[:2]])   # the robot at the start, large
    source = built.reference_source
    simulator = make_simulator(built, realtime_rate=realtime_rate)
    simulator.Initialize()
    wall0 = time.perf_counter()
    fell = False
    t = 0.0
    while not source.stop_requested():
        if duration is not None and t >= duration - 1e-12:
            break
        t = t + chunk if duration is None else min(t + chunk, duration)
        status = simulator.AdvanceTo(t)
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            fell = True
            break
        if on_chunk is not None:
            on_chunk(simulator, source)
    return collect(built, simulator.get_context(), time.perf_counter() - wall0, fell)
