"""State estimation (thesis 4.6): the EKF's process and measurement model.

`ekf_model` holds the pure math (f, F, h, H, measurement noise); the
discrete-time LeafSystem that runs the filter is built on top of it.
"""

from cmd_drake.estimation.ekf_model import (  # noqa: F401
    EkfMeasurementModel, F, H, N_X, PROCESS_NOISE, STATE_NAMES, accelerometer_measurement,
    accelerometer_noise_scale, body_rates, f, h, measurement_noise)
