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
    Simulated time (s), > 0.
``controller`` (required)
    A mapping with a ``type``; one of `CONTROLLER_TYPES` (``lqr``: see
    `LqrControllerConfig`).  Later controllers (tvlqr, backstepping, mpc) are
    added as further types.
``description``
    Free text.
``plant``
    `CmdParameters` fields (default: the thesis prototype).
``initial_state``
    8 numbers ``[x, y, phi, theta_p, vx, vy, dphi, dtheta_p]`` (default zeros).
``reference``
    A mapping with a ``type``; one of `REFERENCE_TYPES` (``setpoint``: see
    `SetpointReference`; ``waypoints``, ``trajectory``: planned trajectories
    for ``controller.type: tvlqr``, see `cmd_drake.systems.trajectory_source`).
    Absent: hold the upright origin.
``upright_limit_rad``
    |theta_p| past which the robot counts as fallen (default pi/2: the body
    horizontal, where it would hit the ground).  The run stops there.
``estimator``
    ``none`` (default: the controller sees the true state) or ``ekf``: plant
    -> sensors -> EKF -> controller, the controller's ``state`` input the
    filter's estimate (thesis 4.5-4.6, `cmd_drake.systems.ekf`).  Either the
    word ``ekf`` (default sensors and filter) or a mapping
    ``{type: ekf, seed: ..., filter: {...}, encoders: {...}, gyroscope: {...},
    accelerometer: {...}, ...}`` with the fields of
    `cmd_drake.systems.ekf.EkfEstimatorConfig` (kept in ``Scenario.ekf``).
``actuators``
    Absent or null (default): the controller's torques drive the plant
    directly.  A mapping (`ActuatorsConfig`): the wheel-motor effects of 4.3
    (saturation, cogging, kinetic friction, each switchable) between
    controller and plant, optionally with the thesis' compensation:
    controller -> (compensation) -> motors -> plant.
``log_rate_hz``
    Sample rate of the state log (default 100 Hz); the torques are logged at
    every control step.
``realtime_rate``
    0 (default): as fast as possible; 1: paced at real time.
``integrator``
    See `IntegratorConfig` (default: fixed-step RK3 at the control period).

Every error (unknown key, missing required field, bad value, unknown
controller or reference type, invalid robot parameter) is a `ScenarioError`
with a one-line message ``<source>: <field>: <reason>``.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Union

import numpy as np

from cmd_drake.validation import finite_number as _finite, finite_vector as _vector
from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.actuators import (PROTOTYPE_KINETIC_FRICTION, CoggingParameters,
                                         WheelMotorParameters)
from cmd_drake.config.ekf import EkfEstimatorConfig
from cmd_drake.systems.lqr import (DEFAULT_Q_DIAG, DEFAULT_R, DEFAULT_RATE_HZ,
                                   DEFAULT_TORQUE_LIMIT)

STATE_NAMES = ("x", "y", "phi", "theta_p", "vx", "vy", "dphi", "dtheta_p")


# ----------------------------------------------------------------------------
# Controllers
# ----------------------------------------------------------------------------
@dataclass
class LqrControllerConfig:
    """``type: lqr``: the discrete LQR of `cmd_drake.systems.lqr`.

    ``Q`` is the diagonal of the state weight (8, order of the state),
    ``R`` the input weight (``R I``), ``rate_hz`` the update rate and
    ``torque_limit`` the per-wheel saturation (N m).  Defaults: the gentle
    weights of `cmd_drake.systems.lqr.DEFAULT_Q_DIAG` / `DEFAULT_R`, 500 Hz,
    0.1 N m.
    """

    type: str = "lqr"
    Q: List[float] = field(default_factory=lambda: list(DEFAULT_Q_DIAG))
    R: float = DEFAULT_R
    rate_hz: float = DEFAULT_RATE_HZ
    torque_limit: float = DEFAULT_TORQUE_LIMIT

    def validate(self, where="controller"):
        _vector(f"{where}.Q", self.Q, 8)
        if any(q < 0 for q in self.Q):
            raise ScenarioError(f"{where}.Q: the diagonal must be >= 0, got {list(self.Q)}")
        _finite(f"{where}.R", self.R, positive=True)
        _finite(f"{where}.rate_hz", self.rate_hz, positive=True)
        _finite(f"{where}.torque_limit", self.torque_limit, positive=True)

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def make_controller(self, params: CmdParameters):
        """Design the gain and build the system; returns ``(system, info)``.

        The system has input ports ``state`` and ``reference`` (8 each) and
        the output port ``wheel_torques`` (the contract of every controller
        type, see `cmd_drake.runner`).
        """
        from cmd_drake.systems.lqr import make_lqr_controller
        system, design = make_lqr_controller(params, np.asarray(self.Q), self.R,
                                             rate_hz=self.rate_hz,
                                             torque_limit=self.torque_limit)
        info = {"type": self.type, "rate_hz": self.rate_hz, "torque_limit_Nm": self.torque_limit,
                "Q_diag": list(self.Q), "R": self.R,
                "closed_loop_max_abs_eigenvalue":
                    float(np.max(np.abs(design.closed_loop_eigenvalues)))}
        return system, info


#: Controller ``type`` -> config dataclass.  Add later controllers here.
CONTROLLER_TYPES = {"lqr": LqrControllerConfig}
# Backstepping controllers of thesis ch. 5 (cmd_drake.systems.backstepping).
from cmd_drake.systems.backstepping import (BodyVelocityControllerConfig,  # noqa: E402
                                            InertialVelocityControllerConfig,
                                            PositionControllerConfig, VelocityReference)
CONTROLLER_TYPES.update({"body_velocity": BodyVelocityControllerConfig,
                         "inertial_velocity": InertialVelocityControllerConfig,
                         "backstepping_position": PositionControllerConfig})
ControllerConfig = Union[LqrControllerConfig, BodyVelocityControllerConfig,
                         InertialVelocityControllerConfig, PositionControllerConfig]
# TVLQR trajectory tracking of thesis ch. 7 (cmd_drake.systems.tvlqr).
from cmd_drake.systems.tvlqr import TvlqrControllerConfig  # noqa: E402
CONTROLLER_TYPES["tvlqr"] = TvlqrControllerConfig
ControllerConfig = Union[ControllerConfig, TvlqrControllerConfig]
# Dual-mode model predictive control of thesis ch. 6 (cmd_drake.systems.mpc).
from cmd_drake.systems.mpc import MpcControllerConfig  # noqa: E402
CONTROLLER_TYPES["mpc"] = MpcControllerConfig
ControllerConfig = Union[ControllerConfig, MpcControllerConfig]


# ----------------------------------------------------------------------------
# References
# ----------------------------------------------------------------------------
@dataclass
class SetpointReference:
    """``type: setpoint``: a step to the pose ``target = [x, y, phi]``.

    The reference state is ``[x, y, phi, 0, 0, 0, 0, 0]`` (upright, at rest)
    from ``time_s`` on (default 0) and the upright origin before.
    """

    type: str = "setpoint"
    target: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    time_s: float = 0.0

    def validate(self, where="reference"):
        _vector(f"{where}.target", self.target, 3)
        _finite(f"{where}.time_s", self.time_s, nonnegative=True)

    def state(self, t: float = math.inf) -> np.ndarray:
        """Reference state (8) at time t."""
        x = np.zeros(8)
        if t >= self.time_s:
            x[:3] = self.target
        return x

    def position(self, t):
        """Reference (x, y) at the times ``t`` (array), shape (len(t), 2)."""
        t = np.asarray(t, dtype=float)
        on = (t >= self.time_s)[:, None]
        return np.where(on, np.asarray(self.target[:2], dtype=float)[None, :], 0.0)

    def make_source(self):
        """A Drake source system with an 8-vector output: the reference state."""
        from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
        from pydrake.trajectories import PiecewisePolynomial
        if self.time_s == 0:
            return ConstantVectorSource(self.state())
        values = np.column_stack([np.zeros(8), self.state(), self.state()])
        pp = PiecewisePolynomial.ZeroOrderHold([0.0, self.time_s, self.time_s + 1.0], values)
        return TrajectorySource(pp)


#: Reference ``type`` -> config dataclass.
REFERENCE_TYPES = {"setpoint": SetpointReference, "velocity": VelocityReference}
ReferenceConfig = Union[SetpointReference, VelocityReference]
# Planned trajectories of thesis ch. 7 (cmd_drake.systems.trajectory_source).
from cmd_drake.systems.trajectory_source import (TrajectoryFileReference,  # noqa: E402
                                                 WaypointsReference)
REFERENCE_TYPES.update({"waypoints": WaypointsReference, "trajectory": TrajectoryFileReference})
ReferenceConfig = Union[ReferenceConfig, WaypointsReference, TrajectoryFileReference]
# A seeded random drive back to the start, for dead-reckoning drift (4.6, Fig 4.20).
from cmd_drake.config.random_drive import RandomDriveReference  # noqa: E402
REFERENCE_TYPES["random_drive"] = RandomDriveReference
ReferenceConfig = Union[ReferenceConfig, RandomDriveReference]


# ----------------------------------------------------------------------------
# Simulation settings
# ----------------------------------------------------------------------------
_SCHEMES = ("runge_kutta2", "runge_kutta3", "runge_kutta5", "bogacki_shampine3", "radau3")


@dataclass
class IntegratorConfig:
    """How Drake's Simulator integrates the plant between control steps.

    Default: ``runge_kutta3`` in fixed-step mode with the step equal to the
    control period (``max_step_s: null``), so every step lies inside one
    zero-order-hold interval.  On balance.yaml this is within 6e-8 m and
    2e-7 m/s of RK5 at accuracy 1e-12 with 3 derivative evaluations per 2 ms;
    RK3 with error control at 1e-6 is only slightly more accurate (3e-8 m) and
    about 1.2x slower, fixed-step RK2 about 1.3x faster but 300x less accurate
    (2e-5 m).  ``fixed_step: false`` uses error control at ``accuracy``.
    """

    scheme: str = "runge_kutta3"
    fixed_step: bool = True
    max_step_s: Optional[float] = None
    accuracy: float = 1e-6

    def validate(self, where="integrator"):
        if self.scheme not in _SCHEMES:
            raise ScenarioError(f"{where}.scheme: unknown integrator {self.scheme!r} "
                                f"(known: {', '.join(_SCHEMES)})")
        if self.max_step_s is not None:
            _finite(f"{where}.max_step_s", self.max_step_s, positive=True)
        _finite(f"{where}.accuracy", self.accuracy, positive=True)


ESTIMATORS = ("none", "ekf")


@dataclass
class ActuatorsConfig:
    """``actuators:``: the wheel motors of 4.3 in the loop
    (`cmd_drake.systems.actuators`), wired by `cmd_drake.runner`::

        controller -> [MotorCompensation] -> WheelMotors -> plant

    ``saturation``, ``torque_limit`` (N m; null: the motor controllers'
    ``params.motor.controller_torque_limit``), ``cogging``, ``cogging_model``
    (a Fourier series, default 2.5 mN m at 48 cycles/rev), ``friction``,
    ``kinetic_friction`` (N m, 3.5e-3 on the prototype),
    ``friction_rate_width`` (rad/s): the fields of
    `cmd_drake.systems.actuators.WheelMotorParameters` (every effect on by
    default).  ``compensation: true`` adds the thesis' cogging feed-forward
    and friction offset (with the motors' own model), fed the true state and
    wheel angles, or with ``estimator: ekf`` the estimate and the encoder
    angles.  The sensors see the applied torques (physics); the EKF's
    acceleration compensation sees ``filter_torques``: ``command`` (default,
    the controller's command: what the robot means to apply, it cannot
    measure cogging or friction) or ``applied`` (the motors' output, an
    oracle).  Measured on balance.yaml on the estimate: with compensation
    both give a pitch-estimate RMS error of 4.3e-4 / 4.1e-4 rad; without,
    the command's unmodelled cogging and friction raise it to 1.2e-2 rad
    (applied: 4.1e-4).
    """

    saturation: bool = True
    torque_limit: Optional[float] = None
    cogging: bool = True
    cogging_model: CoggingParameters = field(default_factory=CoggingParameters)
    friction: bool = True
    kinetic_friction: float = PROTOTYPE_KINETIC_FRICTION
    friction_rate_width: float = 0.1
    compensation: bool = False
    filter_torques: str = "command"

    def validate(self, where="actuators"):
        for name in ("saturation", "cogging", "friction", "compensation"):
            if not isinstance(getattr(self, name), bool):
                raise ScenarioError(f"{where}.{name}: must be true or false, "
                                    f"got {getattr(self, name)!r}")
        if self.torque_limit is not None:
            _finite(f"{where}.torque_limit", self.torque_limit, positive=True)
        _finite(f"{where}.kinetic_friction", self.kinetic_friction, nonnegative=True)
        _finite(f"{where}.friction_rate_width", self.friction_rate_width, positive=True)
        if self.filter_torques not in ("command", "applied"):
            raise ScenarioError(f"{where}.filter_torques: must be command or applied, "
                                f"got {self.filter_torques!r}")
        try:
            self.cogging_model.validate()
        except ParameterError as e:
            raise ScenarioError(f"{where}.cogging_model: {e}") from None

    def motors(self) -> WheelMotorParameters:
        """The `WheelMotorParameters` of this section."""
        return WheelMotorParameters(
            saturation=self.saturation, torque_limit=self.torque_limit, cogging=self.cogging,
            cogging_model=self.cogging_model, friction=self.friction,
            kinetic_friction=self.kinetic_friction,
            friction_rate_width=self.friction_rate_width)


@dataclass
class Scenario:
    """One closed-loop run (see the module docstring for the fields)."""

    name: str
    duration: float
    controller: ControllerConfig
    description: str = ""
    plant: CmdParameters = field(default_factory=CmdParameters.prototype)
    initial_state: List[float] = field(default_factory=lambda: [0.0] * 8)
    reference: Optional[ReferenceConfig] = None
    upright_limit_rad: float = math.pi / 2
    estimator: str = "none"
    ekf: EkfEstimatorConfig = field(default_factory=EkfEstimatorConfig)
    actuators: Optional[ActuatorsConfig] = None
    log_rate_hz: float = 100.0
    realtime_rate: float = 0.0
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)

    def __post_init__(self):
        self.validate()

    def validate(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ScenarioError(f"name: must be a non-empty string, got {self.name!r}")
        if any(c in self.name for c in "/\\") or self.name in (".", ".."):
            raise ScenarioError(f"name: must not contain path separators, got {self.name!r}")
        _finite("duration", self.duration, positive=True)
        if not isinstance(self.controller, tuple(CONTROLLER_TYPES.values())):
            raise ScenarioError(f"controller: must be one of the controller configs, "
                                f"got {type(self.controller).__name__}")
        self.controller.validate("controller")
        if self.reference is not None:
            if not isinstance(self.reference, tuple(REFERENCE_TYPES.values())):
                raise ScenarioError(f"reference: must be one of the reference configs, "
                                    f"got {type(self.reference).__name__}")
            self.reference.validate("reference")
        if not isinstance(self.plant, CmdParameters):
            raise ScenarioError(f"plant: must be CmdParameters, got {type(self.plant).__name__}")
        try:
            self.plant.validate()
        except ParameterError as e:
            raise ScenarioError(f"plant.{e}") from None
        _vector("initial_state", self.initial_state, 8)
        _finite("upright_limit_rad", self.upright_limit_rad, positive=True)
        if abs(self.initial_state[3]) >= self.upright_limit_rad:
            raise ScenarioError(f"initial_state[3]: theta_p = {self.initial_state[3]!r} is "
                                f"already past upright_limit_rad = {self.upright_limit_rad!r}")
        if self.estimator not in ESTIMATORS:
            raise ScenarioError(f"estimator: unknown estimator {self.estimator!r} "
                                f"(known: {', '.join(ESTIMATORS)})")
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
        _finite("log_rate_hz", self.log_rate_hz, positive=True)
        _finite("realtime_rate", self.realtime_rate, nonnegative=True)
        self.integrator.validate("integrator")
        check = getattr(self.controller, "check_scenario", None)
        if check is not None:  # cross-checks of controller, reference, plant and start
            check(self)

    @property
    def torque_limit(self) -> float:
        return float(self.controller.torque_limit)

    def replace(self, **changes) -> "Scenario":
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------
_REQUIRED = ("name", "duration", "controller")


def _one_line(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _load_section(schema, raw, where, source, defaults=None):
    """Load the mapping ``raw`` into ``schema`` key by key with Drake's
    ``yaml_load_typed`` so that every error names its field."""
    from pydrake.common.yaml import yaml_load_typed
    import yaml
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: {where}: must be a mapping, got {raw!r}")
    obj = defaults if defaults is not None else schema()
    known = [f.name for f in dataclasses.fields(schema)]
    for key, value in raw.items():
        name = f"{where}.{key}" if where else str(key)
        if key not in known:
            raise ScenarioError(f"{source}: {name}: unknown field (known: {', '.join(known)})")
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
    return _load_section(registry[kind], raw, where, source)


def load_scenario(filename=None, *, text=None) -> Scenario:
    """Load and validate a scenario from a YAML file or text.

    Raises
    ------
    ScenarioError
        One line naming the source, the field and the reason.
    """
    from pydrake.common.yaml import yaml_load
    if (filename is None) == (text is None):
        raise ScenarioError("load_scenario: give exactly one of filename or text")
    source = str(filename) if filename is not None else "scenario"
    if filename is not None:
        path = Path(filename)
        if not path.is_file():
            raise ScenarioError(f"{source}: no such file")
        try:
            text = path.read_text()
        except OSError as e:
            raise ScenarioError(f"{source}: cannot read ({_one_line(e)})") from None
    try:
        raw = yaml_load(data=text)
    except Exception as e:
        raise ScenarioError(f"{source}: not valid YAML ({_one_line(e)})") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: the document must be a mapping of scenario fields")
    known = [f.name for f in dataclasses.fields(Scenario)]
    for key in raw:
        if key not in known:
            raise ScenarioError(f"{source}: {key}: unknown field (known: {', '.join(known)})")
    for key in _REQUIRED:
        if key not in raw or raw[key] is None:
            raise ScenarioError(f"{source}: {key}: missing required field")

    kwargs = {}
    kwargs["controller"] = _load_variant(CONTROLLER_TYPES, raw["controller"], "controller",
                                         source, "controller")
    kwargs["reference"] = _load_variant(REFERENCE_TYPES, raw.get("reference"), "reference",
                                        source, "reference")
    if "plant" in raw:
        try:
            kwargs["plant"] = _load_section(CmdParameters, raw["plant"], "plant", source,
                                            defaults=CmdParameters.prototype())
        except ParameterError as e:
            raise ScenarioError(f"{source}: plant.{e}") from None
    if "integrator" in raw:
        kwargs["integrator"] = _load_section(IntegratorConfig, raw["integrator"], "integrator",
                                             source)
    if raw.get("actuators") is not None:
        kwargs["actuators"] = _load_section(ActuatorsConfig, raw["actuators"], "actuators",
                                            source)
    raw = _load_estimator(raw, kwargs, source)
    scalars = _load_section(_ScalarFields, {k: v for k, v in raw.items()
                                            if k in _SCALAR_NAMES}, "", source)
    for name in _SCALAR_NAMES:
        kwargs[name] = getattr(scalars, name)
    try:
        return Scenario(**kwargs)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None


def _load_estimator(raw, kwargs, source):
    """``estimator: none | ekf | {type: ekf, ...}`` (and an ``ekf:`` section):
    sets ``kwargs["ekf"]``; returns ``raw`` with a mapping ``estimator``
    replaced by its type."""
    est, section = raw.get("estimator"), raw.get("ekf")
    if isinstance(est, dict):
        if "type" not in est:
            raise ScenarioError(f"{source}: estimator.type: missing (known: ekf)")
        if est["type"] != "ekf":
            raise ScenarioError(f"{source}: estimator.type: unknown estimator {est['type']!r} "
                                f"(known: ekf; or write estimator: none)")
        if section is not None:
            raise ScenarioError(f"{source}: ekf: give the EKF's fields either in "
                                f"estimator: {{type: ekf, ...}} or in ekf:, not both")
        section, raw = est, dict(raw, estimator="ekf")
    if section is not None:
        try:
            kwargs["ekf"] = _load_section(EkfEstimatorConfig, section,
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
    realtime_rate: float = 0.0


_SCALAR_NAMES = [f.name for f in dataclasses.fields(_ScalarFields)]
