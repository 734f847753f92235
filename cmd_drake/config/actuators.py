"""``actuators:``: the wheel motors of thesis 4.3 between controller and plant
(`cmd_drake.systems.actuators`)."""

import dataclasses
from dataclasses import dataclass

from cmd_drake.errors import ParameterError, ScenarioError
from cmd_drake.model.motors import WheelMotorParameters


@dataclass
class ActuatorsConfig(WheelMotorParameters):
    """``actuators:``: the wheel motors of 4.3 in the loop
    (`cmd_drake.systems.actuators`), wired by `cmd_drake.runner`::

        controller -> [MotorCompensation] -> WheelMotors -> plant

    The fields of `cmd_drake.model.motors.WheelMotorParameters` (it
    extends that class): ``saturation``, ``torque_limit`` (N m; null: the
    motor controllers' ``params.motor.controller_torque_limit``),
    ``cogging``, ``cogging_model`` (a Fourier series, default 2.5 mN m at 48
    cycles/rev), ``friction``, ``kinetic_friction`` (N m, 3.5e-3 on the
    prototype), ``friction_rate_width`` (rad/s), every effect on by default;
    and two of its own.  ``compensation: true`` adds the thesis' cogging feed-forward
    and friction offset (with the motors' own model), fed the true state and
    wheel angles, or with ``estimator: ekf`` the estimate and the encoder
    angles.  The sensors see the applied torques (physics); the EKF's
    acceleration compensation sees ``filter_torques``: ``command`` (default,
    the controller's command: what the robot means to apply, it cannot
    measure cogging or friction) or ``applied`` (the motors' output, an
    oracle); what each costs the estimate: docs/api/guide/estimation.md
    ("Why the defaults").
    """

    compensation: bool = False
    filter_torques: str = "command"

    def validate(self, where="actuators"):
        try:
            WheelMotorParameters.validate(self)
        except ParameterError as e:   # its messages name "motors.<field>"
            msg = str(e).removeprefix("motors.")
            raise ScenarioError(f"{where}.{msg}") from None
        if not isinstance(self.compensation, bool):
            raise ScenarioError(f"{where}.compensation: must be true or false, "
                                f"got {self.compensation!r}")
        if self.filter_torques not in ("command", "applied"):
            raise ScenarioError(f"{where}.filter_torques: must be command or applied, "
                                f"got {self.filter_torques!r}")

    def motors(self) -> WheelMotorParameters:
        """The `WheelMotorParameters` of this section."""
        names = [f.name for f in dataclasses.fields(WheelMotorParameters)]
        return WheelMotorParameters(**{name: getattr(self, name) for name in names})
