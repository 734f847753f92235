"""``actuators:``: the wheel motors of thesis 4.3 between controller and plant
(`cmd_drake.systems.actuators`)."""

from dataclasses import dataclass, field
from typing import Optional

from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.systems.actuators import (PROTOTYPE_KINETIC_FRICTION, CoggingParameters,
                                         WheelMotorParameters)
from cmd_drake.validation import finite_number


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
            finite_number(f"{where}.torque_limit", self.torque_limit, positive=True)
        finite_number(f"{where}.kinetic_friction", self.kinetic_friction, nonnegative=True)
        finite_number(f"{where}.friction_rate_width", self.friction_rate_width, positive=True)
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
