"""cmd_drake.systems: the CMD as Drake systems.

- `CmdPlant` (`cmd_drake.systems.plant`): the dynamics (3.2.34) as a LeafSystem.
- `LqrBalanceController`, `make_lqr_controller` (`cmd_drake.systems.lqr`): the
  discrete LQR balance-and-position controller (its design, `design_lqr`, is
  pure math in `cmd_drake.control.lqr`).
- `SensorSuite` (encoders, gyroscope and accelerometer in one 1 kHz event,
  `cmd_drake.systems.sensor_suite`) with the parameters of
  `cmd_drake.systems.sensors`: the sensors of 4.5, their randomness drawn in
  the Context (`add_random_sources`, `SensorErrors`); `WheelMotors`, `MotorCompensation`
  (`cmd_drake.systems.actuators`): the motor effects of 4.3.
- `CmdEkf` (`cmd_drake.systems.ekf`): the EKF of 4.6, fed by the sensors'
  ``measurements`` (its math: `cmd_drake.estimation.ekf`; its scenario wiring:
  `cmd_drake.config.ekf`); `SensorFault`, `FaultSchedule`
  (`cmd_drake.systems.faults`): scheduled sensor faults.
- `TvlqrController` (`cmd_drake.systems.tvlqr`; its gains, `design_tvlqr`, are
  pure math in `cmd_drake.control.tvlqr`): TVLQR tracking of planned
  trajectories (7.2), fed by `cmd_drake.systems.trajectory_reference.TrajectoryReference` (Drake's
  ``TrajectorySource`` s).
- `BacksteppingController` (`cmd_drake.systems.backstepping`): the controllers of
  5.3-5.5; `MpcController` (`cmd_drake.systems.mpc`): dual-mode MPC (ch. 6),
  `PoseFunctionSource` (`cmd_drake.systems.pose_source`): a reference pose
  from a function of time (the ramp and the figure of eight of 6.2).

Imported lazily, so ``import cmd_drake.systems`` stays cheap.
"""

from cmd_drake._lazy import lazy_getattr

_LAZY = {
    "CmdPlant": "cmd_drake.systems.plant",
    "CmdPlant_": "cmd_drake.systems.plant",
    "LqrBalanceController": "cmd_drake.systems.lqr",
    "make_lqr_controller": "cmd_drake.systems.lqr",
    # sensors (4.5), actuator effects (4.3), the EKF (4.6)
    "EncoderParameters": "cmd_drake.systems.sensors",
    "GyroscopeParameters": "cmd_drake.systems.sensors",
    "AccelerometerParameters": "cmd_drake.systems.sensors",
    "SensorSuite": "cmd_drake.systems.sensor_suite",
    "add_random_sources": "cmd_drake.systems.sensor_suite",
    "SensorErrors": "cmd_drake.systems.sensors",
    "WheelMotors": "cmd_drake.systems.actuators",
    "MotorCompensation": "cmd_drake.systems.actuators",
    "CmdEkf": "cmd_drake.systems.ekf",
    "SensorModels": "cmd_drake.systems.sensor_suite",
    "SensorFault": "cmd_drake.systems.faults",
    "FaultSchedule": "cmd_drake.systems.faults",
    # controllers
    "TvlqrController": "cmd_drake.systems.tvlqr",
    "BacksteppingController": "cmd_drake.systems.backstepping",
    "MpcController": "cmd_drake.systems.mpc",
    "PoseFunctionSource": "cmd_drake.systems.pose_source",
}


__getattr__ = lazy_getattr(__name__, _LAZY)


__all__ = list(_LAZY)
