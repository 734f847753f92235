"""Scenario configs of the backstepping controllers of thesis ch. 5 and their
velocity reference (`cmd_drake.systems.backstepping`)."""

import dataclasses
import math
from dataclasses import dataclass, field
from typing import List

import numpy as np

from cmd_drake.config.references import step_source
from cmd_drake.config.registry import (
    ControllerConfigBase,
    ReferenceConfigBase,
    register_controller,
    register_reference,
)
from cmd_drake.control.backstepping_law import DEFAULT_RATE_HZ, BacksteppingLaw, InnerLoopGains
from cmd_drake.control.backstepping_laws import BodyVelocityGains, PositionGains
from cmd_drake.control.inertial_velocity_law import InertialVelocityGains
from cmd_drake.errors import DomainError, ParameterError, ScenarioError
from cmd_drake.params import CmdParameters
from cmd_drake.systems.backstepping import BacksteppingController
from cmd_drake.validation import check_rate, real_number


def _validate_dataclass(obj, where):
    try:
        obj.validate()
    except ParameterError as e:
        raise ScenarioError(f"{where}.{e}") from None


@dataclass
class _BacksteppingConfigBase(ControllerConfigBase):
    """Validation, construction and scenario checks shared by the three controller
    configs.  Each subclass declares the fields (``gains``, ``inner``, ``rate_hz``,
    ``torque_limit``, ``rate_at``, in its own YAML order) and the class attributes
    ``_mode`` and ``_reference_kind``."""

    def validate(self, where="controller"):
        self._validate_common(where)

    def make_controller(self, params: CmdParameters, reference=None):
        return self._build(params, self._mode)

    def logged_outputs(self):
        """The law's internal state and diagnostics, logged at every update."""
        return ("law_state", "diagnostics")

    def _validate_common(self, where):
        _validate_dataclass(self.gains, f"{where}.gains")
        _validate_dataclass(self.inner, f"{where}.inner")
        check_rate(f"{where}.rate_hz", self.rate_hz)
        real_number(f"{where}.torque_limit", self.torque_limit, positive=True)
        if self.rate_at not in ("theta_pr", "theta_ss"):
            raise ScenarioError(f"{where}.rate_at: must be 'theta_pr' or 'theta_ss', "
                                f"got {self.rate_at!r}")

    def _build(self, params, mode, position_gains=None):
        system = BacksteppingController(params, mode, self.gains, position_gains=position_gains,
                                        inner=self.inner, rate_hz=self.rate_hz,
                                        torque_limit=self.torque_limit, rate_at=self.rate_at)
        info = {"type": self.type, "rate_hz": self.rate_hz,
                "torque_limit_Nm": self.torque_limit if math.isfinite(self.torque_limit)
                else None,
                "gains": dataclasses.asdict(self.gains),
                "inner": dataclasses.asdict(self.inner), "rate_at": self.rate_at}
        if position_gains is not None:
            info["position_gains"] = dataclasses.asdict(position_gains)
        return system, info

    def check_scenario(self, scenario):
        """Cross-checks against the rest of the scenario (called by Scenario.validate):
        the reference type and A_ss, the start inside the constraint set."""
        where = "controller"
        ref = scenario.reference
        want = self._reference_kind
        kind = None if ref is None else getattr(ref, "type", None)
        frame = getattr(ref, "frame", None)
        ok = (kind == "setpoint") if want == "setpoint" else (
            kind in ("velocity", "teleop") and frame == want)  # teleop: sliders, body frame
        if not ok:
            need = "type: setpoint" if want == "setpoint" else f"type: velocity, frame: {want}"
            got = "none" if ref is None else f"{kind}" + (f" ({frame})" if frame else "")
            raise ScenarioError(f"reference: the {self.type} controller needs a reference with "
                                f"{need}, got {got}")
        key = (repr(scenario.plant), repr(self), repr(ref), repr(list(scenario.initial_state)))
        if key in _CHECKED:
            return
        try:
            system = BacksteppingLaw(
                scenario.plant, self._mode, self.gains,
                position_gains=getattr(self, "position_gains", None), inner=self.inner,
                rate_hz=self.rate_hz, torque_limit=self.torque_limit, rate_at=self.rate_at)
        except ParameterError as e:
            raise ScenarioError(f"{where}.{e}") from None
        try:
            if want == "setpoint":
                system.check_position_bounds()
            else:
                system.check_reference(np.asarray(ref.velocity, dtype=float))
        except DomainError as e:
            # check_reference's messages already start with "reference: "
            raise ScenarioError(f"controller: {e}" if want == "setpoint" else str(e)) from None
        try:
            system.initial_law_state(np.asarray(scenario.initial_state, dtype=float))
        except DomainError as e:
            raise ScenarioError(str(e)) from None
        if len(_CHECKED) > 64:
            _CHECKED.clear()
        _CHECKED.add(key)


#: Scenario checks already passed (validation runs several times per run).
_CHECKED = set()


@register_controller("body_velocity")
@dataclass
class BodyVelocityControllerConfig(_BacksteppingConfigBase):
    """``type: body_velocity``: the body-frame velocity backstepping controller (5.3).

    ``gains`` (`BodyVelocityGains`: Kv, Kdphi, Kr, Kw1, Kw2, theta_p_max,
    w1_max, w2_max, K_slow_theta_p, K_slow_dtheta_p), ``inner``
    (`InnerLoopGains`), ``rate_hz`` (500), ``torque_limit`` (``.inf``: none),
    ``rate_at`` (``theta_pr``).  Needs ``reference: {type: velocity, frame: body}``.
    """

    type: str = "body_velocity"
    gains: BodyVelocityGains = field(default_factory=BodyVelocityGains)
    inner: InnerLoopGains = field(default_factory=InnerLoopGains)
    rate_hz: float = DEFAULT_RATE_HZ
    torque_limit: float = math.inf
    rate_at: str = "theta_pr"

    _mode = "body_velocity"
    _reference_kind = "body"


@register_controller("inertial_velocity")
@dataclass
class InertialVelocityControllerConfig(_BacksteppingConfigBase):
    """``type: inertial_velocity``: the inertial-frame velocity controller (5.4).

    ``gains`` (`InertialVelocityGains`: ..., ``vxf_max`` bounds ``|w1 - vy dphi|``);
    otherwise as `BodyVelocityControllerConfig`.  Needs
    ``reference: {type: velocity, frame: inertial}``.
    """

    type: str = "inertial_velocity"
    gains: InertialVelocityGains = field(default_factory=InertialVelocityGains)
    inner: InnerLoopGains = field(default_factory=InnerLoopGains)
    rate_hz: float = DEFAULT_RATE_HZ
    torque_limit: float = math.inf
    rate_at: str = "theta_pr"

    _mode = "inertial_velocity"
    _reference_kind = "inertial"


@register_controller("backstepping_position")
@dataclass
class PositionControllerConfig(_BacksteppingConfigBase):
    """``type: backstepping_position``: the global position controller (5.5) over the
    inertial velocity controller.

    ``position_gains`` (`PositionGains`: K_vr, K_p, K_dphir, K_phi, v_max,
    dphi_max, K_slow) and the inner velocity controller's ``gains``
    (`InertialVelocityGains`).  Needs ``reference: {type: setpoint}``.
    """

    type: str = "backstepping_position"
    gains: InertialVelocityGains = field(default_factory=InertialVelocityGains)
    position_gains: PositionGains = field(default_factory=PositionGains)
    inner: InnerLoopGains = field(default_factory=InnerLoopGains)
    rate_hz: float = DEFAULT_RATE_HZ
    torque_limit: float = math.inf
    rate_at: str = "theta_pr"

    _mode = "position"
    _reference_kind = "setpoint"

    def validate(self, where="controller"):
        self._validate_common(where)
        _validate_dataclass(self.position_gains, f"{where}.position_gains")

    def make_controller(self, params: CmdParameters, reference=None):
        return self._build(params, self._mode, self.position_gains)


# ----------------------------------------------------------------------------
# Velocity reference
# ----------------------------------------------------------------------------
@register_reference("velocity")
@dataclass
class VelocityReference(ReferenceConfigBase):
    """``type: velocity``: a step to the velocity ``velocity = [v1, v2, dphi]``.

    ``frame: body`` reads ``(vxr, vyr, dphir)`` in the body frame (5.3),
    ``frame: inertial`` ``(dxr, dyr, dphir)`` in the inertial frame (5.4).  The
    reference 8-vector is ``[0, 0, 0, 0, v1, v2, dphi, 0]`` from ``time_s`` on
    (zeros before); with ``frame: inertial`` slots 4, 5 hold the *inertial*
    velocity (the state's slots 4, 5 are body-frame).
    """

    #: The 8-vector carries no position (slots 0-2 are zero): the runner
    #: reports no position error for it (a class attribute, not a YAML field).
    has_position = False

    type: str = "velocity"
    frame: str = "body"
    velocity: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0], metadata={
        "unit": "m/s, m/s, rad/s"})
    time_s: float = 0.0

    def validate(self, where="reference"):
        if self.frame not in ("body", "inertial"):
            raise ScenarioError(f"{where}.frame: must be 'body' or 'inertial', got {self.frame!r}")
        if len(self.velocity) != 3:
            raise ScenarioError(f"{where}.velocity: needs 3 numbers, got {len(self.velocity)}")
        for i, v in enumerate(self.velocity):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"{where}.velocity[{i}]: must be a finite number, got {v!r}")
        if isinstance(self.time_s, bool) or not isinstance(self.time_s, (int, float)) \
                or not (math.isfinite(self.time_s) and self.time_s >= 0):
            raise ScenarioError(f"{where}.time_s: must be a finite number >= 0, "
                                f"got {self.time_s!r}")

    def state(self, t: float = math.inf) -> np.ndarray:
        """Reference 8-vector at time t."""
        r = np.zeros(8)
        if t >= self.time_s:
            r[4:7] = self.velocity
        return r

    def velocity_error(self, times, states):
        """Errors of ``(v1, v2)`` (in this reference's frame) and of dphi, per sample.

        Returns
        -------
        e12 : (N, 2), e_dphi : (N,), active : (N,) bool (t >= time_s)
        """
        x = np.asarray(states, dtype=float)
        v = x[:, 4:6].copy()
        if self.frame == "inertial":
            c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
            v = np.column_stack([c * x[:, 4] - s * x[:, 5], s * x[:, 4] + c * x[:, 5]])
        active = np.asarray(times) >= self.time_s
        ref = np.where(active[:, None], np.asarray(self.velocity, dtype=float)[None, :], 0.0)
        return v - ref[:, :2], x[:, 6] - ref[:, 2], active

    def summary_extras(self, times, states, plant=None):
        """Velocity-tracking numbers for ``summary.json`` (runner hook).

        ``rms_velocity_error_rel``: RMS of |(v1, v2) - reference| over the last
        third of the run divided by |reference| (the thesis' "RMS error" of
        Fig 5.10 is read this way), ``final_*`` at the last sample.
        """
        e12, ed, _ = self.velocity_error(times, states)
        tail = np.asarray(times) >= (2.0 / 3.0) * float(np.asarray(times)[-1])
        speed = math.hypot(self.velocity[0], self.velocity[1])
        rms = float(np.sqrt(np.mean(np.sum(e12[tail] ** 2, axis=1))))
        return {"velocity_frame": self.frame,
                "final_velocity_error_mps": float(np.linalg.norm(e12[-1])),
                "final_yaw_rate_error_radps": float(abs(ed[-1])),
                "rms_velocity_error_last_third_mps": rms,
                "rms_velocity_error_rel": rms / speed if speed > 0 else None}

    def make_source(self, params=None):
        """A Drake source with the reference 8-vector output."""
        return step_source(np.zeros(8), self.state(), self.time_s)
