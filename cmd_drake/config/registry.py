"""The scenario-config registries and the hooks the wiring layer calls.

A scenario (`cmd_drake.scenario.Scenario`) is data: a controller, a
reference, an estimator and actuators, each a typed dataclass chosen by its
``type`` field.  Each such config class registers itself with a decorator::

    @register_controller("lqr")
    @dataclass
    class LqrControllerConfig(ControllerConfigBase):
        ...

and satisfies the matching `typing.Protocol` below, which names the hooks
`cmd_drake.diagram` calls (no ``getattr`` probing: a class that lacks one is
rejected when it registers).  The base classes give every optional hook a
neutral default, so a config defines only what it needs.

The modules that hold the configs are listed once, in `CONFIG_MODULES`;
`load_registry` imports them.  Adding a controller is one LeafSystem (in
`cmd_drake.systems`), one registered config module and one line in that list.
"""

import importlib
from typing import Any, Callable, Dict, Optional, Protocol, Tuple, runtime_checkable

#: The modules whose import registers the scenario configs (the registry's list).
CONFIG_MODULES = (
    "cmd_drake.config.lqr",
    "cmd_drake.config.velocity_lqr",
    "cmd_drake.config.backstepping",
    "cmd_drake.config.tvlqr",
    "cmd_drake.config.mpc",
    "cmd_drake.config.pfl",
    "cmd_drake.config.references",
    "cmd_drake.config.mpc_references",
    "cmd_drake.config.teleop",
    "cmd_drake.config.trajectories",
    "cmd_drake.config.random_drive",
    "cmd_drake.config.ekf",
    "cmd_drake.config.map_plan",
)


@runtime_checkable
class ControllerConfig(Protocol):
    """What the wiring layer needs of a ``controller:`` config.

    ``make_controller`` returns ``(system, info)``: a LeafSystem with input
    ports ``state`` (8) and ``reference`` (8), optionally ``feedforward``
    (n_w, wired to a reference source output of that name), and the output
    port ``wheel_torques`` (n_w) held between updates; ``info`` is a
    JSON-safe dict for ``summary.json``.  ``period`` is the update period (s;
    0 for a continuous law), ``torque_limit`` the per-wheel saturation (N m,
    ``inf`` for none).  ``logged_outputs`` names further controller output
    ports to log at every update (e.g. ``law_state``, ``diagnostics``);
    ``summary_extras(info)`` adds ``summary.json`` entries from ``info`` after
    the run (e.g. the MPC's solve-time percentiles); ``write_outputs(result,
    directory)`` writes extra files (e.g. the MPC's thesis-style panels).
    """

    type: str
    torque_limit: float

    @property
    def period(self) -> float: ...

    def validate(self, where: str) -> None: ...

    def check_scenario(self, scenario) -> None: ...

    def make_controller(self, params, reference) -> Tuple[Any, dict]: ...

    def logged_outputs(self) -> Tuple[str, ...]: ...

    def summary_extras(self, info: dict) -> dict: ...

    def write_outputs(self, result, directory) -> dict: ...


@runtime_checkable
class ReferenceConfig(Protocol):
    """What the wiring layer needs of a ``reference:`` config.

    ``make_source(params)`` returns a source system whose output port 0 is the
    reference state (8) and which may have a ``feedforward`` output;
    ``add_source(builder, params)`` adds it to a builder (with whatever feeds
    it, e.g. its random draws) and returns it;
    ``has_position`` says whether slots 0-2 of that vector are a pose (else
    the summary reports no position error); ``planned(params)`` the planned
    `ReferenceTrajectory` or None; ``draw`` draws it into a Meshcat;
    ``summary_extras`` adds ``summary.json`` entries; ``write_outputs`` writes
    extra files and returns ``{key: file name}``; ``wall_boxes`` the walls
    ``[(center, size), ...]``; ``preview(params)`` a function ``times ->
    (len(times), 3)`` of the reference pose (x, y, phi) at any time, which a
    previewing controller (the MPC of thesis 6.1.3) reads ahead, or None
    (then the controller holds the current reference over its preview).
    """

    type: str
    has_position: bool

    def validate(self, where: str) -> None: ...

    def make_source(self, params): ...

    def add_source(self, builder, params): ...

    def planned(self, params): ...

    def draw(self, meshcat, params) -> None: ...

    def summary_extras(self, times, states, params) -> dict: ...

    def write_outputs(self, result, directory) -> dict: ...

    def wall_boxes(self) -> list: ...

    def preview(self, params): ...


@runtime_checkable
class EstimatorConfig(Protocol):
    """What the wiring layer needs of an ``estimator:`` config and the sensors
    it reads.  ``add_sensors(builder, plant, applied_torques, params)`` adds
    the sensors (and their randomness, in the Context) and returns their
    wiring; ``add_filter(builder, sensors, commanded_torques, params,
    initial_state)`` adds the filter on them and returns an object with
    ``ekf.get_estimated_state_output_port()``, ``estimate_port(builder,
    read_periods, duration)`` (the estimate the loop's readers take),
    ``check_duration(duration)`` (before a run of that length), ``sensors``, ``info``,
    ``add_loggers(log, period)`` (``log(port, period, name)`` gives a logger) and
    ``collect(context, times)``;
    ``summary(times, states, logs)`` turns those logs into ``summary.json``
    entries.  ``type`` is its registered name, ``rate_hz`` the filter's update
    rate (Hz)."""

    type: str
    rate_hz: float

    def validate(self, where: str) -> None: ...

    def add_sensors(self, builder, plant, applied_torques, params): ...

    def add_filter(self, builder, sensors, commanded_torques, params, initial_state): ...

    def summary(self, times, states, logs) -> dict: ...


def design_error(e: Exception, where: str = "controller"):
    """A controller design's one-line error (a `ParameterError` naming the
    design's own argument, ``Q, R: ...``, ``rate_hz: ...``) as the scenario's
    `ScenarioError` naming the config field, ``controller.Q, R: ...``.  A
    message about the plant (``plant...``) or one naming ``where`` already is
    kept as it is."""
    from cmd_drake.errors import ScenarioError
    message = " ".join(str(e).split())
    if not message.startswith(("plant", f"{where}.", f"{where}:")):
        message = f"{where}.{message}"
    return ScenarioError(message)


class ControllerConfigBase:
    """Neutral defaults of the optional `ControllerConfig` hooks."""

    torque_limit = float("inf")

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def check_scenario(self, scenario) -> None:
        """Cross-checks against the rest of the scenario (default: none)."""

    def logged_outputs(self) -> Tuple[str, ...]:
        """Controller outputs logged at every update (default: none)."""
        return ()

    def summary_extras(self, info: dict) -> dict:
        """Extra ``summary.json`` entries from the controller's ``info`` (default: none)."""
        return {}

    def write_outputs(self, result, directory) -> dict:
        """Extra output files of the run, ``{key: file name}`` (default: none)."""
        return {}


class ReferenceConfigBase:
    """Neutral defaults of the optional `ReferenceConfig` hooks."""

    #: Slots 0-2 of the reference vector are a pose (x, y, phi).
    has_position = True

    def add_source(self, builder, params):
        """Add ``make_source(params)`` to ``builder`` and return it."""
        return builder.AddSystem(self.make_source(params))

    def planned(self, params):
        """The planned trajectory, or None (a set point, a velocity)."""
        return None

    def draw(self, meshcat, params) -> None:
        """Draw the reference into Meshcat (default: nothing)."""

    def summary_extras(self, times, states, params) -> dict:
        """Extra ``summary.json`` entries (default: none)."""
        return {}

    def write_outputs(self, result, directory) -> dict:
        """Extra output files (default: none)."""
        return {}

    def wall_boxes(self) -> list:
        """Walls as ``[(center_xy, size_xy), ...]`` (default: none)."""
        return []

    def preview(self, params):
        """The reference pose as a function of time, for previewing controllers
        (default: None, no preview: the controller holds the current reference)."""
        return None


CONTROLLERS: Dict[str, type] = {}
REFERENCES: Dict[str, type] = {}
ESTIMATORS: Dict[str, type] = {}

_HOOKS = {
    "controller": (CONTROLLERS, ControllerConfig,
                   ("validate", "check_scenario", "make_controller", "logged_outputs", "period",
                    "summary_extras", "write_outputs")),
    "reference": (REFERENCES, ReferenceConfig,
                  ("validate", "make_source", "add_source", "planned", "draw", "summary_extras",
                   "write_outputs", "wall_boxes", "has_position", "preview")),
    "estimator": (ESTIMATORS, EstimatorConfig, ("validate", "add_sensors", "add_filter",
                                                  "summary")),
}


def _register(kind: str, name: str) -> Callable[[type], type]:
    registry, _, hooks = _HOOKS[kind]

    def decorate(cls: type) -> type:
        missing = [h for h in hooks if not hasattr(cls, h)]
        if missing:
            raise TypeError(f"{cls.__name__} cannot register as {kind} {name!r}: it lacks "
                            f"{', '.join(missing)}")
        if name in registry and registry[name] is not cls:
            raise TypeError(f"{kind} type {name!r} is already registered "
                            f"({registry[name].__name__})")
        registry[name] = cls
        return cls

    return decorate


def register_controller(name: str) -> Callable[[type], type]:
    """Class decorator: register a `ControllerConfig` as ``controller.type: name``."""
    return _register("controller", name)


def register_reference(name: str) -> Callable[[type], type]:
    """Class decorator: register a `ReferenceConfig` as ``reference.type: name``."""
    return _register("reference", name)


def register_estimator(name: str) -> Callable[[type], type]:
    """Class decorator: register an `EstimatorConfig` as ``estimator.type: name``."""
    return _register("estimator", name)


_LOADED: Optional[bool] = None


def load_registry() -> None:
    """Import every module of `CONFIG_MODULES` (once), registering its configs."""
    global _LOADED
    if _LOADED:
        return
    for module in CONFIG_MODULES:
        importlib.import_module(module)
    _LOADED = True
