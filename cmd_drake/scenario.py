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
    ``none`` (default: the controller sees the true state) or ``ekf``: plant
    -> sensors -> EKF -> controller, the controller's ``state`` input the
    filter's estimate (thesis 4.5-4.6, `cmd_drake.systems.ekf`).  Either the
    word ``ekf`` (default sensors and filter) or a mapping
    ``{type: ekf, calibrated: ..., filter: {...}, encoders: {...}, gyroscope: {...},
    accelerometer: {...}, ...}`` with the fields of
    `cmd_drake.config.ekf.EkfEstimatorConfig` (kept in ``Scenario.ekf``).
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
    control period, as fast as possible.  (Renamed from ``integrator`` /
    ``realtime_rate``: old files get a one-line error saying what to write.)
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

Every error (unknown key, missing required field, bad value, unknown
controller or reference type, invalid robot parameter) is a `ScenarioError`
with a one-line message ``<source>: <field>: <reason>``.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence, get_args, get_origin, get_type_hints

from cmd_drake.config import (
    CONTROLLERS,
    ESTIMATORS,
    REFERENCES,
    ControllerConfig,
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

from cmd_drake.config.ekf import EkfEstimatorConfig  # noqa: E402
from cmd_drake.systems.push import Push, validate_pushes  # noqa: E402

ESTIMATOR_NAMES = ("none",) + tuple(ESTIMATORS)
#: ``Scenario.plant_mode`` choices.
PLANT_MODES = ("continuous", "discrete")


def default_simulator_config(period: float):
    """The scenario's default ``SimulatorConfig``: fixed-step RK3 with the step
    equal to the control ``period`` (every step inside one zero-order-hold
    interval; BENCHMARKS.md has the accuracy of the alternatives), accuracy
    1e-6 (used only with error control), as fast as possible."""
    from pydrake.systems.analysis import SimulatorConfig
    return SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=float(period),
                           accuracy=1e-6, use_error_control=False, target_realtime_rate=0.0)


def simulator_config_schema():
    """The schema of a scenario's ``simulator`` field: Drake's ``SimulatorConfig``
    (imported on first use)."""
    from pydrake.systems.analysis import SimulatorConfig
    return SimulatorConfig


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
    estimator: str = "none"
    ekf: EkfEstimatorConfig = field(default_factory=EkfEstimatorConfig)
    actuators: Optional[ActuatorsConfig] = None
    log_rate_hz: float = 100.0
    simulator: Optional[object] = None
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
        if not isinstance(self.controller, tuple(CONTROLLERS.values())):
            raise ScenarioError(f"controller: must be one of the controller configs, "
                                f"got {type(self.controller).__name__}")
        self.controller.validate("controller")
        if self.reference is not None:
            if not isinstance(self.reference, tuple(REFERENCES.values())):
                raise ScenarioError(f"reference: must be one of the reference configs, "
                                    f"got {type(self.reference).__name__}")
            self.reference.validate("reference")
        if not isinstance(self.plant, CmdParameters):
            raise ScenarioError(f"plant: must be CmdParameters, got {type(self.plant).__name__}")
        try:
            self.plant.validate()
        except ParameterError as e:
            raise ScenarioError(f"plant.{e}") from None
        if self.model is not None:
            if not isinstance(self.model, CmdParameters):
                raise ScenarioError(f"model: must be CmdParameters, got "
                                    f"{type(self.model).__name__}")
            try:
                self.model.validate()
            except ParameterError as e:
                raise ScenarioError(f"model.{e}") from None
            if self.model.n_w != self.plant.n_w:
                raise ScenarioError(f"model: has {self.model.n_w} wheels, the plant "
                                    f"{self.plant.n_w}")
        finite_vector("initial_state", self.initial_state, 8)
        finite_number("upright_limit_rad", self.upright_limit_rad, positive=True)
        if abs(self.initial_state[3]) >= self.upright_limit_rad:
            raise ScenarioError(f"initial_state[3]: theta_p = {self.initial_state[3]!r} is "
                                f"already past upright_limit_rad = {self.upright_limit_rad!r}")
        if self.estimator not in ESTIMATOR_NAMES:
            raise ScenarioError(f"estimator: unknown estimator {self.estimator!r} "
                                f"(known: {', '.join(ESTIMATOR_NAMES)})")
        if not isinstance(self.ekf, EkfEstimatorConfig):
            raise ScenarioError(f"estimator: the EKF's configuration must be an "
                                f"EkfEstimatorConfig, got {type(self.ekf).__name__}")
        try:
            self.ekf.validate("estimator")
        except ParameterError as e:
            raise ScenarioError(str(e)) from None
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
        controller (a discrete one), the estimator (with ``estimator: ekf``)
        and the integrator's steps (``1 / simulator.max_step_size``)."""
        rates = {"log_rate_hz": float(self.log_rate_hz)}
        if self.controller.period > 0:
            rates["controller.rate_hz"] = 1.0 / self.controller.period
        if self.estimator != "none":
            rates["estimator.rate_hz"] = float(self.ekf.rate_hz)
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
    def estimator_config(self):
        """The estimator's config, or None when the controller sees the true state."""
        return None if self.estimator == "none" else self.ekf

    def simulator_config(self):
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
    if not isinstance(config, simulator_config_schema()):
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

#: Fields of earlier scenario files and what to write instead.
_RENAMED = {
    "integrator": "write simulator: {integration_scheme: ..., use_error_control: ..., "
                  "max_step_size: ..., accuracy: ...} (Drake's SimulatorConfig) instead of "
                  "integrator: {scheme, fixed_step, max_step_s, accuracy}",
    "realtime_rate": "write simulator: {target_realtime_rate: ...} instead",
}


def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _check_types(schema, key, value, name):
    """Reject a string where the schema wants a number (``R: "5"``): Drake's
    loader would convert it silently."""
    try:
        hints = get_type_hints(schema)
    except Exception:
        return
    want = hints.get(key)
    if want is None:
        return
    origin, args = get_origin(want), get_args(want)
    if origin is not None and type(None) in args:       # Optional[X]
        rest = [a for a in args if a is not type(None)]
        if value is None or len(rest) != 1:
            return
        want = rest[0]
        origin, args = get_origin(want), get_args(want)
    if want in (float, int):
        if isinstance(value, str) or isinstance(value, bool):
            raise ScenarioError(f"{name}: must be a number, got {value!r}")
    elif origin in (list, List) and args and args[0] in (float, int) \
            and isinstance(value, list):
        for i, v in enumerate(value):
            if isinstance(v, (str, bool)):
                raise ScenarioError(f"{name}[{i}]: must be a number, got {v!r}")
    elif dataclasses.is_dataclass(want) and isinstance(value, dict):
        for k, v in value.items():
            _check_types(want, k, v, f"{name}.{k}")


def load_section(schema, raw, where, source, defaults=None):
    """The mapping ``raw`` loaded into the dataclass (or bound Drake config)
    ``schema`` over ``defaults`` (default: ``schema()``), key by key with Drake's
    ``yaml_load_typed``, so that every error is a one-line `ScenarioError`
    ``<source>: <where>.<key>: <reason>``; a string where a number is wanted is
    rejected."""
    import yaml
    from pydrake.common.yaml import yaml_load_typed
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: {where}: must be a mapping, got {raw!r}")
    obj = defaults if defaults is not None else schema()
    if dataclasses.is_dataclass(schema):
        known = [f.name for f in dataclasses.fields(schema)]
    else:  # a bound Drake config (SimulatorConfig): its fields are in __fields__
        types = {f.name: f.type for f in schema.__fields__}
        known = list(types)
    for key, value in raw.items():
        name = f"{where}.{key}" if where else str(key)
        if key not in known:
            raise ScenarioError(f"{source}: {name}: unknown field (known: {', '.join(known)})")
        if dataclasses.is_dataclass(schema):
            try:
                _check_types(schema, key, value, name)
            except ScenarioError as e:
                raise ScenarioError(f"{source}: {e}") from None
        elif types[key] in (float, int) and isinstance(value, (str, bool)):
            raise ScenarioError(f"{source}: {name}: must be a number, got {value!r}")
        try:
            obj = yaml_load_typed(schema=schema, data=yaml.safe_dump({key: value}),
                                  defaults=obj)
        except Exception as e:
            raise ScenarioError(f"{source}: {name}: {_one_line(e)}") from None
    return obj


def _load_variant(registry, raw, where, source, what):
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: {where}: must be a mapping with a 'type', got {raw!r}")
    if "type" not in raw:
        raise ScenarioError(f"{source}: {where}.type: missing (known: {', '.join(registry)})")
    kind = raw["type"]
    if kind not in registry:
        raise ScenarioError(f"{source}: {where}.type: unknown {what} {kind!r} "
                            f"(known: {', '.join(registry)})")
    config = load_section(registry[kind], raw, where, source)
    try:   # checked here: the loader reads the controller's period before Scenario does
        config.validate(where)
    except (ScenarioError, ParameterError) as e:
        raise ScenarioError(f"{source}: {e}") from None
    return config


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


def scenario_from_dict(raw: dict, source: str = "scenario") -> Scenario:
    """A validated `Scenario` from a mapping of its YAML fields."""
    known = [f.name for f in dataclasses.fields(Scenario)]
    for key in raw:
        if key in _RENAMED:
            raise ScenarioError(f"{source}: {key}: renamed: {_RENAMED[key]}")
        if key not in known:
            raise ScenarioError(f"{source}: {key}: unknown field (known: {', '.join(known)})")
    for key in _REQUIRED:
        if key not in raw or raw[key] is None:
            raise ScenarioError(f"{source}: {key}: missing required field")

    kwargs = {}
    kwargs["controller"] = _load_variant(CONTROLLERS, raw["controller"], "controller",
                                         source, "controller")
    kwargs["reference"] = _load_variant(REFERENCES, raw.get("reference"), "reference",
                                        source, "reference")
    if "plant" in raw:
        try:
            kwargs["plant"] = load_section(CmdParameters, raw["plant"], "plant", source,
                                            defaults=CmdParameters.prototype())
        except ParameterError as e:
            raise ScenarioError(f"{source}: plant.{e}") from None
    if raw.get("model") is not None:
        try:
            kwargs["model"] = load_section(CmdParameters, raw["model"], "model", source,
                                            defaults=kwargs.get("plant",
                                                                CmdParameters.prototype()))
        except ParameterError as e:
            raise ScenarioError(f"{source}: model.{e}") from None
    if raw.get("actuators") is not None:
        kwargs["actuators"] = load_section(ActuatorsConfig, raw["actuators"], "actuators",
                                            source)
    if raw.get("simulator") is not None:
        period = kwargs["controller"].period
        rate = raw.get("log_rate_hz", 100.0)
        default = default_simulator_config(
            period if period > 0 else 1.0 / (rate if isinstance(rate, (int, float))
                                             and rate > 0 else 100.0))
        kwargs["simulator"] = load_section(simulator_config_schema(), raw["simulator"], "simulator",
                                            source, defaults=default)
    if raw.get("pushes") is not None:
        kwargs["pushes"] = _load_pushes(raw["pushes"], source)
    raw = _load_estimator(raw, kwargs, source)
    scalars = {k: v for k, v in raw.items() if k in _SCALAR_NAMES}
    for k, v in scalars.items():
        try:
            _check_types(_ScalarFields, k, v, k)
        except ScenarioError as e:
            raise ScenarioError(f"{source}: {e}") from None
    loaded = load_section(_ScalarFields, scalars, "", source)
    for name in _SCALAR_NAMES:
        kwargs[name] = getattr(loaded, name)
    try:
        return Scenario(**kwargs)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None


def _load_pushes(raw, source) -> list:
    """``pushes:``, a list of `Push` mappings, each checked (one line)."""
    if not isinstance(raw, list):
        raise ScenarioError(f"{source}: pushes: must be a list of pushes "
                            f"({{time_s, duration_s, force_n, height_m, torque_nm}}), got {raw!r}")
    pushes = [load_section(Push, item, f"pushes[{i}]", source) for i, item in enumerate(raw)]
    try:
        validate_pushes(pushes)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None
    return pushes


def _load_estimator(raw, kwargs, source):
    """``estimator: none | ekf | {type: ekf, ...}`` (and an ``ekf:`` section):
    sets ``kwargs["ekf"]``; returns ``raw`` with a mapping ``estimator``
    replaced by its type."""
    est, section = raw.get("estimator"), raw.get("ekf")
    if isinstance(est, dict):
        if "type" not in est:
            raise ScenarioError(f"{source}: estimator.type: missing (known: ekf)")
        if est["type"] not in ESTIMATORS:
            raise ScenarioError(f"{source}: estimator.type: unknown estimator {est['type']!r} "
                                f"(known: {', '.join(ESTIMATORS)}; or write estimator: none)")
        if section is not None:
            raise ScenarioError(f"{source}: ekf: give the EKF's fields either in "
                                f"estimator: {{type: ekf, ...}} or in ekf:, not both")
        section = {k: v for k, v in est.items()}
        raw = dict(raw, estimator=est["type"])
    if section is not None:
        try:
            kwargs["ekf"] = load_section(EkfEstimatorConfig, section,
                                          "estimator" if isinstance(est, dict) else "ekf",
                                          source)
        except ParameterError as e:
            raise ScenarioError(f"{source}: {e}") from None
    return raw


@dataclass
class _ScalarFields:
    """The plain fields of `Scenario`, for typed loading."""

    name: str = ""
    duration: float = 0.0
    description: str = ""
    initial_state: List[float] = field(default_factory=lambda: [0.0] * 8)
    upright_limit_rad: float = math.pi / 2
    estimator: str = "none"
    log_rate_hz: float = 100.0
    random_seed: int = 0
    plant_mode: str = "continuous"


_SCALAR_NAMES = [f.name for f in dataclasses.fields(_ScalarFields)]


def override_scenario(scenario, overrides: Sequence[str] = (),
                      scenario_text: str = None, source: str = "scenario"):
    """``scenario`` with ``KEY=VALUE`` overrides and ``scenario_text`` (YAML)
    loaded over its current values, typed and checked as in a file (a section
    without a ``type`` is loaded over the scenario's own section)."""
    raw = apply_overrides({}, overrides, scenario_text, source)
    if not raw:
        return scenario
    known = [f.name for f in dataclasses.fields(Scenario)]
    changes = {}
    for key, value in raw.items():
        if key in _RENAMED:
            raise ScenarioError(f"{source}: {key}: renamed: {_RENAMED[key]}")
        if key not in known:
            raise ScenarioError(f"{source}: {key}: unknown field (known: {', '.join(known)})")
        current = getattr(scenario, key)
        registry = {"controller": CONTROLLERS, "reference": REFERENCES}.get(key)
        if registry is not None:
            if isinstance(value, dict) and "type" not in value and current is not None:
                changes[key] = load_section(type(current), value, key, source, defaults=current)
            else:
                changes[key] = _load_variant(registry, value, key, source, key)
        elif key == "estimator":
            if isinstance(value, dict):
                kind = value.get("type", scenario.estimator if scenario.estimator != "none"
                                 else "ekf")
                body = {k: v for k, v in value.items() if k != "type"}
                changes["ekf"] = load_section(EkfEstimatorConfig, body, key, source,
                                               defaults=scenario.ekf)
                value = kind
            changes["estimator"] = value
        elif key == "simulator":
            changes[key] = load_section(simulator_config_schema(), value, key, source,
                                         defaults=scenario.simulator_config())
        elif key == "model":
            changes[key] = None if value is None else load_section(
                CmdParameters, value, key, source,
                defaults=current if current is not None else scenario.plant)
        elif key in ("plant", "actuators", "ekf"):
            schema = {"plant": CmdParameters, "actuators": ActuatorsConfig,
                      "ekf": EkfEstimatorConfig}[key]
            changes[key] = None if value is None and key == "actuators" else load_section(
                schema, value, key, source, defaults=current if current is not None else schema())
        else:
            scalars = _ScalarFields(**{n: getattr(scenario, n) for n in _SCALAR_NAMES})
            try:
                _check_types(_ScalarFields, key, value, key)
            except ScenarioError as e:
                raise ScenarioError(f"{source}: {e}") from None
            changes[key] = getattr(load_section(_ScalarFields, {key: value}, "", source,
                                                 defaults=scalars), key)
    try:
        return scenario.replace(**changes)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None
