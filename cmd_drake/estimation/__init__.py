"""Sensing and state estimation (thesis 4.5-4.6), pure math (no Drake systems).

- `ekf_model`: the EKF's process and measurement model (f, F, h, H,
  measurement noise), as the author's generated functions.
- `ekf`: the filter, `EkfCore` (one step on a flat state vector);
  `ekf_parameters`: its `EkfParameters`.
- `sensor_kinematics`: what the gyroscope and accelerometer measure.

The Drake systems built on top are in `cmd_drake.systems.ekf` and
`cmd_drake.systems.sensor_suite`.
"""

from cmd_drake.estimation.ekf_model import (  # noqa: F401
    N_X,
    PROCESS_NOISE,
    STATE_NAMES,
    EkfMeasurementModel,
    F,
    H,
    accelerometer_measurement,
    accelerometer_noise_scale,
    body_rates,
    f,
    h,
    measurement_noise,
)
