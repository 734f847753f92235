"""Scenario files: a YAML description of one closed-loop run, loaded into typed dataclasses.

A scenario names the robot (``plant``, any `CmdParameters` field; missing
fields keep the prototype's values), where it starts, the controller, the
reference and how long and how to simulate.  Example (``diagrams/balance.yaml``)::

    name: balance
    duration: 10.0
    initial_state: [0, 0, 0, 0.3, 0, 0, 0, 0]   # x, y, phi, theta_p, vx, vy, dphi, dtheta_p
    controller:
      type: lqr
      Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]
      R: 5.0
      rate_hz: 500
      torque_limit: 0.1
    reference:
      type: setpoint
      target: [0.0, 1.0, 0.0]                     # x (m), y (m), phi (rad)

Fields
------
``name`` (required)
    Identifier; the CLI's default output folder is ``out/<name>``.
``duration`` (required)
    Simulated time (s), > 0.  Bounded by what a run can finish and hold:
    ``duration`` times the run's fastest rate (`Scenario.update_rates`: the
    logs, the controller, the estimator, ``1 / simulator.max_step_size``) is
    at most `cmd_drake.validation.MAX_UPDATES` (1e9 updates: e.g. 1e6 s at
    1 kHz), and before it starts a run checks that its logs fit in the memory
    available (`cmd_drake.signal_logs.LogBook.check_memory`).  Every rate of a
    scenario (``*rate_hz``, ``frequency_hz``) is at most
    `cmd_drake.validation.MAX_RATE_HZ` (1 MHz), ``simulator.max_step_size``
    at least its inverse.
``controller`` (required)
    A mapping with a ``type``: one of the registered controller configs
    (`cmd_drake.config.CONTROLLERS`: ``lqr``, ``velocity_lqr``,
    ``body_velocity``, ``inertial_velocity``, ``backstepping_position``,
    ``tvlqr``, ``mpc``, ``pfl``).
``description``
    Free text.
``plant``
    `CmdParameters` fields (default: the thesis prototype): the physics of
    the simulated robot (plant, sensors, motors).
``model``
    `CmdParameters` fields over ``plant``'s: what the model-based parts
    (controller, planner, EKF, motor compensation) assume, for parameter
    mismatch; absent: they know the plant exactly.
``initial_state``
    8 numbers ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]`` (default zeros).
``reference``
    A mapping with a ``type``: one of the registered reference configs
    (`cmd_drake.config.REFERENCES`: ``setpoint``, ``velocity``,
    ``waypoints``, ``trajectory``, ``random_drive``, ``square_wave``).
    Absent: hold the upright origin.
``upright_limit_rad``
    |theta_p| past which the robot counts as fallen (default pi/2: the body
    horizontal, where it would hit the ground).  The run stops there.
``estimator``
    ``none`` (default: the controller sees the true state), or a mapping with
    a ``type``: one of the registered estimator configs
    (`cmd_drake.config.ESTIMATORS`: ``ekf``, plant -> sensors -> EKF ->
    controller, the controller's ``state`` input the filter's estimate, thesis
    4.5-4.6, `cmd_drake.systems.ekf`), e.g. ``{type: ekf, calibrated: ...,
    filter: {...}, encoders: {...}, gyroscope: {...}, accelerometer: {...}}``
    with the fields of `cmd_drake.config.ekf.EkfEstimatorConfig`.  The bare
    type name (``estimator: ekf``) is that type with its defaults.
``actuators``
    Absent or null (default): the controller's torques drive the plant
    directly.  A mapping (`ActuatorsConfig`): the wheel-motor effects of 4.3
    (saturation, cogging, kinetic friction, each switchable) between
    controller and plant, optionally with the thesis' compensation:
    controller -> (compensation) -> motors -> plant.
``plant_mode``
    ``continuous`` (default: `CmdPlant`, integrated by the Simulator with
    the ``simulator`` settings; the reference) or ``discrete``
    (`cmd_drake.systems.discrete_plant.DiscreteCmdPlant`: one compiled
    fixed-step RK3 integration per tick of the loop, the same scheme and
    steps, so no continuous steps and no derivative callbacks: the same states
    to rounding, several times faster).  ``discrete`` needs a discrete-time
    controller and ``simulator`` fixed-step ``runge_kutta3``.
``log_rate_hz``
    Sample rate of the state log (default 100 Hz); the torques are logged at
    every control step.
``simulator``
    Drake's own ``SimulatorConfig`` (``integration_scheme``,
    ``max_step_size``, ``accuracy``, ``use_error_control``,
    ``target_realtime_rate``, ``publish_every_time_step``), applied with
    ``ApplySimulatorConfig``.  Fields left out take the scenario defaults
    (`default_simulator_config`): fixed-step RK3 with the step equal to the
    control period, as fast as possible.
``pushes``
    A list of pushes on the body (`cmd_drake.systems.push.Push`), each
    ``{time_s, duration_s, force_n: [f_x, f_y], height_m, torque_nm}``: a
    rectangular impulse of a horizontal yaw-frame force (N) at ``height_m``
    on the pendulum (default null: its CoM) and a yaw torque (N m), held
    over whole plant ticks; they may not overlap.  Default none.
``random_seed``
    The seed of the run's randomness (sensor errors and noise live in the
    Context: ``diagram.SetRandomContext(context, RandomGenerator(seed))``).

Any field can be overridden when loading (`load_scenario`'s ``overrides``:
``["controller.R=10", "duration=3"]``, each value YAML; or ``scenario_text``,
YAML merged over the file), typed and validated like the file.

Each section is loaded with one call of Drake's ``yaml_load_typed`` on its
dataclass (the controller, reference and estimator on the one their ``type``
names); every error (unknown key, missing required field, bad value, unknown
type, invalid robot parameter, a key scenario files no longer take such as
``ekf:``) is a `ScenarioError` with a one-line message
``<source>: <field>: <reason>``.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence, get_args, get_origin, get_type_hints

from pydrake.systems.analysis import SimulatorConfig

from cmd_drake.config import (
    CONTROLLERS,
    ESTIMATORS,
    REFERENCES,
    ControllerConfig,
    EstimatorConfig,
    ReferenceConfig,
    load_registry,
)
from cmd_drake.config.actuators import ActuatorsConfig
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.fileio import load_yaml
from cmd_drake.overrides import apply_overrides
from cmd_drake.params import CmdParameters
from cmd_drake.validation import MAX_RATE_HZ, MAX_UPDATES, check_rate, finite_number, finite_vector

load_registry()

from cmd_drake.systems.push import Push, validate_pushes  # noqa: E402

#: ``Scenario.plant_mode`` choices.
PLANT_MODES = ("continuous", "discrete")
#: The fields whose mapping's ``type`` picks a registered config.
VARIANTS = {"controller": CONTROLLERS, "reference": REFERENCES, "estimator": ESTIMATORS}


def default_simulator_config(period: float) -> SimulatorConfig:
    """The scenario's default ``SimulatorConfig``: fixed-step RK3 with the step
    equal to the control ``period`` (every step inside one zero-order-hold
    interval; BENCHMARKS.md has the accuracy of the alternatives), accuracy
    1e-6 (used only with error control), as fast as possible."""
    return SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=float(period),
                           accuracy=1e-6, use_error_control=False, target_realtime_rate=0.0)


@dataclass
class Scenario:
    """One closed-loop run (see the module docstring for the fields)."""

    name: str
    duration: float
    controller: ControllerConfig
    description: str = ""
    plant: CmdParameters = field(default_factory=CmdParameters.prototype)
    model: Optional[CmdParameters] = None
    initial_state: List[float] = field(default_factory=lambda: [0.0] * 8)
    reference: Optional[ReferenceConfig] = None
    upright_limit_rad: float = math.pi / 2
    estimator: Optional[EstimatorConfig] = None
    actuators: Optional[ActuatorsConfig] = None
    log_rate_hz: float = 100.0
    simulator: Optional[SimulatorConfig] = None
    random_seed: int = field(default=0, metadata={"unit": "— (seed)"})
    plant_mode: str = "continuous"
    pushes: List[Push] = field(default_factory=list)

    def __post_init__(self):
        self.validate()

    def validate(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ScenarioError(f"name: must be a non-empty string, got {self.name!r}")
        if any(c in self.name for c in "/\\") or self.name in (".", ".."):
            raise ScenarioError(f"name: must not contain path separators, got {self.name!r}")
        finite_number("duration", self.duration, positive=True)
        for key, registry in VARIANTS.items():
            config = getattr(self, key)
            if config is None and key != "controller":
                continue
            if not isinstance(config, tuple(registry.values())):
                raise ScenarioError(f"{key}: must be one of the {key} configs "
                                    f"({', '.join(registry)}), got {type(config).__name__}")
            try:
                config.validate(key)
            except ParameterError as e:
                raise ScenarioError(str(e)) from None
        for key in ("plant", "model"):
            params = getattr(self, key)
            if params is None and key == "model":
                continue
            if not isinstance(params, CmdParameters):
                raise ScenarioError(f"{key}: must be CmdParameters, got {type(params).__name__}")
            try:
                params.validate()
            except ParameterError as e:
                raise ScenarioError(f"{key}.{e}") from None
        if self.model is not None and self.model.n_w != self.plant.n_w:
            raise ScenarioError(f"model: has {self.model.n_w} wheels, the plant {self.plant.n_w}")
        finite_vector("initial_state", self.initial_state, 8)
        finite_number("upright_limit_rad", self.upright_limit_rad, positive=True)
        if abs(self.initial_state[3]) >= self.upright_limit_rad:
            raise ScenarioError(f"initial_state[3]: theta_p = {self.initial_state[3]!r} is "
                                f"already past upright_limit_rad = {self.upright_limit_rad!r}")
        if self.actuators is not None:
            if not isinstance(self.actuators, ActuatorsConfig):
                raise ScenarioError(f"actuators: must be an ActuatorsConfig, "
                                    f"got {type(self.actuators).__name__}")
            self.actuators.validate("actuators")
        check_rate("log_rate_hz", self.log_rate_hz)
        if self.simulator is not None:
            _validate_simulator(self.simulator)
        if isinstance(self.random_seed, bool) or not isinstance(self.random_seed, int) \
                or not 0 <= self.random_seed < 2 ** 32:
            raise ScenarioError(f"random_seed: must be an integer in [0, 2^32), "
                                f"got {self.random_seed!r}")
        if self.plant_mode not in PLANT_MODES:
            raise ScenarioError(f"plant_mode: must be one of {', '.join(PLANT_MODES)}, "
                                f"got {self.plant_mode!r}")
        if self.plant_mode == "discrete":
            if not self.controller.period > 0:
                raise ScenarioError(f"plant_mode: discrete needs a discrete-time controller "
                                    f"(the {self.controller.type} controller is continuous)")
            sim = self.simulator_config()
            if sim.integration_scheme != "runge_kutta3" or sim.use_error_control:
                raise ScenarioError("plant_mode: discrete integrates with fixed-step "
                                    "runge_kutta3 (set simulator.integration_scheme: "
                                    "runge_kutta3 and use_error_control: false)")
        validate_pushes(self.pushes)
        self._check_run_length()
        self.controller.check_scenario(self)  # cross-checks of controller, reference, start

    def update_rates(self) -> dict:
        """The run's rates (Hz) by the field that sets them: the logs, the
        controller (a discrete one), the estimator (if any) and the
        integrator's steps (``1 / simulator.max_step_size``)."""
        rates = {"log_rate_hz": float(self.log_rate_hz)}
        if self.controller.period > 0:
            rates["controller.rate_hz"] = 1.0 / self.controller.period
        if self.estimator is not None:
            rates["estimator.rate_hz"] = float(self.estimator.rate_hz)
        rates["simulator.max_step_size"] = 1.0 / self.simulator_config().max_step_size
        return rates

    def _check_run_length(self):
        """``duration`` times the fastest of `update_rates` at most `MAX_UPDATES`."""
        name, rate = max(self.update_rates().items(), key=lambda item: item[1])
        updates = self.duration * rate
        if updates > MAX_UPDATES:
            given = (f"{name} = {1.0 / rate:g} s" if name == "simulator.max_step_size"
                     else f"{name} = {rate:g} Hz")
            raise ScenarioError(
                f"duration: {self.duration:g} s is {updates:.3g} updates at the run's fastest "
                f"rate ({given}), more than the {MAX_UPDATES:g} a run may take (duration x "
                f"fastest rate <= {MAX_UPDATES:g}: here at most {MAX_UPDATES / rate:g} s)")

    @property
    def torque_limit(self) -> float:
        return float(self.controller.torque_limit)

    @property
    def model_params(self) -> CmdParameters:
        """The parameters the model-based parts assume (``model``, else ``plant``)."""
        return self.plant if self.model is None else self.model

    @property
    def estimator_name(self) -> str:
        """The estimator's ``type``, or ``"none"`` when the controller sees the true state."""
        return "none" if self.estimator is None else self.estimator.type

    def simulator_config(self) -> SimulatorConfig:
        """The ``SimulatorConfig`` this scenario runs with (`default_simulator_config`
        when the file gives none)."""
        if self.simulator is not None:
            return self.simulator
        period = self.controller.period
        return default_simulator_config(period if period > 0 else 1.0 / self.log_rate_hz)

    def replace(self, **changes) -> "Scenario":
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def _validate_simulator(config):
    from pydrake.systems.analysis import GetIntegrationSchemes
    if not isinstance(config, SimulatorConfig):
        raise ScenarioError(f"simulator: must be a SimulatorConfig, got {type(config).__name__}")
    schemes = GetIntegrationSchemes()
    if config.integration_scheme not in schemes:
        raise ScenarioError(f"simulator.integration_scheme: unknown integrator "
                            f"{config.integration_scheme!r} (known: {', '.join(schemes)})")
    finite_number("simulator.max_step_size", config.max_step_size, positive=True)
    if config.max_step_size < 1.0 / MAX_RATE_HZ:
        raise ScenarioError(f"simulator.max_step_size: must be at least {1.0 / MAX_RATE_HZ:g} s "
                            f"(the fastest step a run takes), got {config.max_step_size!r}")
    finite_number("simulator.accuracy", config.accuracy, positive=True)
    finite_number("simulator.target_realtime_rate", config.target_realtime_rate, nonnegative=True)


# ----------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------
_REQUIRED = ("name", "duration", "controller")

#: Keys scenario files no longer take, and what to write instead.
_RETIRED = {
    "ekf": "write the EKF's fields in estimator: {type: ekf, ...}",
    "integrator": "write simulator: {integration_scheme: ..., use_error_control: ..., "
                  "max_step_size: ..., accuracy: ...} (Drake's SimulatorConfig)",
    "realtime_rate": "write simulator: {target_realtime_rate: ...}",
}


def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _field_types(schema) -> dict:
    """``{field: type}`` of a dataclass or of a bound Drake config (``__fields__``)."""
    if dataclasses.is_dataclass(schema):
        hints = get_type_hints(schema)
        return {f.name: hints.get(f.name, f.type) for f in dataclasses.fields(schema)}
    return {f.name: f.type for f in schema.__fields__}


def _is_schema(tp) -> bool:
    return isinstance(tp, type) and (dataclasses.is_dataclass(tp) or hasattr(tp, "__fields__"))


def _check_fields(schema, raw, where):
    """Name the field of what ``yaml_load_typed`` would reject without naming it
    (an unknown key, a list where a number goes) or take silently (``R: "5"``)."""
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where or 'scenario'}: must be a mapping, got {raw!r}")
    types = _field_types(schema)
    for key, value in raw.items():
        name = f"{where}.{key}" if where else str(key)
        if key not in types:
            raise ScenarioError(f"{name}: unknown field (known: {', '.join(types)})")
        _check_value(types[key], value, name)


def _check_value(want, value, name):
    args = get_args(want)
    if type(None) in args:       # Optional[X]
        rest = [a for a in args if a is not type(None)]
        if value is None or len(rest) != 1:
            return
        want, args = rest[0], get_args(rest[0])
    if want in (float, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{name}: must be a number, got {value!r}")
        if want is int and not isinstance(value, int):
            raise ScenarioError(f"{name}: must be an integer, got {value!r}")
    elif want is bool and not isinstance(value, bool):
        raise ScenarioError(f"{name}: must be true or false, got {value!r}")
    elif want is str and not isinstance(value, str):
        raise ScenarioError(f"{name}: must be a string, got {value!r}")
    elif get_origin(want) is list:
        if not isinstance(value, list):
            raise ScenarioError(f"{name}: must be a list, got {value!r}")
        for i, item in enumerate(value):
            if args:
                _check_value(args[0], item, f"{name}[{i}]")
    elif _is_schema(want):
        _check_fields(want, value, name)


def load_typed(schema, raw, where, source, defaults=None):
    """The mapping ``raw`` loaded into the dataclass (or bound Drake config)
    ``schema`` over ``defaults`` (default: ``schema()``) by one call of Drake's
    ``yaml_load_typed``; every error is a one-line `ScenarioError`
    ``<source>: <where>.<key>: <reason>`` (`_check_fields` names the field)."""
    import yaml
    from pydrake.common.yaml import yaml_load_typed
    raw = {} if raw is None else raw
    try:
        _check_fields(schema, raw, where)
        return yaml_load_typed(schema=schema, data=yaml.safe_dump(raw),
                               defaults=defaults if defaults is not None else schema())
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None
    except ParameterError as e:
        raise ScenarioError(f"{source}: {where + '.' if where else ''}{_one_line(e)}") from None
    except Exception as e:   # anything Drake's loader refuses that the check let through
        raise ScenarioError(f"{source}: {where or 'scenario'}: {_one_line(e)}") from None


def _load_variant(key, raw, source, current=None):
    """``controller`` / ``reference`` / ``estimator``: the registered config
    that ``raw["type"]`` names, loaded and validated (over ``current``, the
    scenario's own config, when ``raw`` has no ``type``); ``estimator: none``
    (or null) is None and a bare estimator type its defaults."""
    registry = VARIANTS[key]
    if key == "estimator" and isinstance(raw, str):
        if raw == "none":
            return None
        if raw not in registry:
            raise ScenarioError(f"{source}: estimator: unknown estimator {raw!r} "
                                f"(known: none, {', '.join(registry)})")
        if current is not None and current.type == raw:
            return current
        raw = {"type": raw}
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: {key}: must be a mapping with a 'type', got {raw!r}")
    if "type" in raw:
        kind = raw["type"]
        if kind not in registry:
            hint = "; or write estimator: none" if key == "estimator" else ""
            raise ScenarioError(f"{source}: {key}.type: unknown {key} {kind!r} "
                                f"(known: {', '.join(registry)}{hint})")
        if key != "estimator" or current is None or current.type != kind:
            current = None      # a new controller / reference: from its defaults
        config = load_typed(registry[kind], raw, key, source, defaults=current)
    elif current is not None:
        config = load_typed(type(current), raw, key, source, defaults=current)
    else:
        raise ScenarioError(f"{source}: {key}.type: missing (known: {', '.join(registry)})")
    try:   # checked here: the loader reads the controller's period before Scenario does
        config.validate(key)
    except (ScenarioError, ParameterError) as e:
        raise ScenarioError(f"{source}: {e}") from None
    return config


def _check_keys(raw, source):
    known = [f.name for f in dataclasses.fields(Scenario)]
    for key in raw:
        if key in _RETIRED:
            raise ScenarioError(f"{source}: {key}: not a scenario field: {_RETIRED[key]} instead")
        if key not in known:
            raise ScenarioError(f"{source}: {key}: unknown field (known: {', '.join(known)})")


def read_scenario_text(filename) -> str:
    """The text of a scenario file (`ScenarioError` naming the file if unreadable,
    `cmd_drake.fileio.read_text`)."""
    from cmd_drake.fileio import read_text
    return read_text(filename, "scenario file", "YAML", ScenarioError)


def load_scenario(filename=None, *, text=None, overrides: Sequence[str] = (),
                  scenario_text: str = None, base_dir=None) -> Scenario:
    """Load and validate a scenario from a YAML file or text.

    Parameters
    ----------
    filename : path, optional
    text : str, optional
        The YAML itself (give exactly one of ``filename`` and ``text``).
    overrides : sequence of str
        ``KEY=VALUE`` strings applied over the file (``controller.R=10``).
    scenario_text : str, optional
        YAML merged over the file's fields.
    base_dir : path, optional
        What the file's relative paths (``reference.file``, the EKF's
        calibration files: `cmd_drake.scenarios_index.PATH_FIELDS`) are
        relative to (default: the file's folder; with ``text``, the current
        directory).
        Paths given in ``overrides`` and ``scenario_text`` stay relative to
        the current directory.

    Raises
    ------
    ScenarioError
        One line naming the source, the field and the reason.
    """
    import yaml
    if (filename is None) == (text is None):
        raise ScenarioError("load_scenario: give exactly one of filename or text")
    source = str(filename) if filename is not None else "scenario"
    if filename is not None:
        text = read_scenario_text(filename)
    try:
        raw = load_yaml(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML ({_one_line(e)})") from None
    if raw is None:
        raise ScenarioError(f"{source}: empty scenario (needs at least "
                            f"{', '.join(_REQUIRED)})")
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: the document must be a mapping of scenario fields")
    folder = base_dir if base_dir is not None else (
        Path(filename).parent if filename is not None else None)
    if folder is not None:
        from cmd_drake.scenarios_index import resolve_relative_paths
        raw = resolve_relative_paths(raw, Path(folder))
    raw = apply_overrides(raw, overrides, scenario_text, source)
    return scenario_from_dict(raw, source)


@dataclass
class _PlainFields:
    """The fields of `Scenario` that are neither a registered config nor
    defaulted from another field: loaded together, in one call."""

    name: str = ""
    duration: float = 0.0
    description: str = ""
    plant: CmdParameters = field(default_factory=CmdParameters.prototype)
    initial_state: List[float] = field(default_factory=lambda: [0.0] * 8)
    upright_limit_rad: float = math.pi / 2
    actuators: Optional[ActuatorsConfig] = None
    log_rate_hz: float = 100.0
    random_seed: int = 0
    plant_mode: str = "continuous"
    pushes: List[Push] = field(default_factory=list)


_PLAIN_NAMES = [f.name for f in dataclasses.fields(_PlainFields)]


def _load_rest(raw, changes, source, base):
    """``changes`` (the registered configs, already loaded) completed with the
    fields of ``raw`` loaded over ``base``: ``model`` over the plant, the
    ``simulator`` over the scenario's default and the plain fields together."""
    plain = {k: v for k, v in raw.items() if k in _PLAIN_NAMES}
    if plain:
        defaults = _PlainFields(**{n: getattr(base, n) for n in _PLAIN_NAMES}) \
            if base is not None else None
        loaded = load_typed(_PlainFields, plain, "", source, defaults=defaults)
        changes.update({k: getattr(loaded, k) for k in plain})
    plant = changes.get("plant", base.plant if base is not None else CmdParameters.prototype())
    if raw.get("model") is not None:
        current = base.model if base is not None else None
        changes["model"] = load_typed(CmdParameters, raw["model"], "model", source,
                                      defaults=current if current is not None else plant)
    elif "model" in raw:
        changes["model"] = None
    if raw.get("simulator") is not None:
        if base is not None:
            default = base.simulator_config()
        else:
            period = changes["controller"].period
            rate = changes.get("log_rate_hz", 100.0)
            default = default_simulator_config(period if period > 0 else 1.0 / rate)
        changes["simulator"] = load_typed(SimulatorConfig, raw["simulator"], "simulator",
                                          source, defaults=default)
    elif "simulator" in raw:
        changes["simulator"] = None
    if changes.get("pushes"):
        try:
            validate_pushes(changes["pushes"])
        except ScenarioError as e:
            raise ScenarioError(f"{source}: {e}") from None
    return changes


def scenario_from_dict(raw: dict, source: str = "scenario") -> Scenario:
    """A validated `Scenario` from a mapping of its YAML fields."""
    _check_keys(raw, source)
    for key in _REQUIRED:
        if key not in raw or raw[key] is None:
            raise ScenarioError(f"{source}: {key}: missing required field")
    changes = {key: _load_variant(key, raw.get(key), source) for key in VARIANTS}
    changes = _load_rest(raw, changes, source, None)
    try:
        return Scenario(**changes)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None


def override_scenario(scenario, overrides: Sequence[str] = (),
                      scenario_text: str = None, source: str = "scenario"):
    """``scenario`` with ``KEY=VALUE`` overrides and ``scenario_text`` (YAML)
    loaded over its current values, typed and checked as in a file (a section
    without a ``type`` is loaded over the scenario's own section)."""
    raw = apply_overrides({}, overrides, scenario_text, source)
    if not raw:
        return scenario
    _check_keys(raw, source)
    changes = {}
    for key in VARIANTS:
        if key in raw:
            changes[key] = _load_variant(key, raw[key], source, getattr(scenario, key))
    changes = _load_rest(raw, changes, source, scenario)
    try:
        return scenario.replace(**changes)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None
