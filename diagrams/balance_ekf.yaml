# Balance and reposition closed on the EKF's estimate (thesis 4.5-4.6): the
# scenario of balance.yaml, but the controller sees plant -> sensors (encoders,
# gyroscope, accelerometer at 1 kHz, MPU9250-class noise) -> EKF, not the true
# state.  The filter starts at the origin with P_0 = 1e2 I ("unknown initial
# conditions", Fig 4.20): it must find the 0.3 rad lean while the LQR catches it.
#
#   cmd-drake run diagrams/balance_ekf.yaml          # writes out/balance_ekf/
#   cmd-drake run diagrams/balance.yaml --estimator ekf   # the same loop
name: balance_ekf
description: >-
  Recover from a 0.3 rad lean and step to y = 1 m with the gentle discrete LQR,
  closed on the EKF's estimate (thesis prototype, n_w = 4).
duration: 10.0
initial_state: [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
plant: {}
# the plant integrated once per 1 ms tick by compiled fixed-step RK3 (the steps the
# Simulator takes on the continuous plant: the same states to rounding, several
# times faster); plant_mode: continuous is the reference (tests/test_discrete_plant.py)
plant_mode: discrete
controller:
  type: lqr
  Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.1
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]
estimator:
  type: ekf
  rate_hz: 1000.0    # sensors and filter, as on the prototype
  # fitted (the default of the EKF scenarios): the 4.5 procedures simulated on this
  # run's sensor errors (ellipsoid fit, tilt aligned hanging from the wheel axis,
  # bias from that pose and hanging upright, gyro swing + turns on a rig, each
  # turn repeated with the robot reversed,
  # standstill biases).  true / ideal: the filter knows the sensors' exact errors
  # (no procedure delivers that); false / none: no correction.
  calibrated: fitted
  initial_estimate: null   # null: the true start pose, theta_p and velocities 0
  filter:
    # Tuned defaults (cmd_drake.estimation.ekf_parameters.EkfParameters documents each);
    # the author's were Q = [1e-11, 5, 5, 1e-15, 1e-15], R = 100 / 10 / 10.
    Q: [1.0e-10, 1.0e-4, 1.0e-4, 1.0e-13, 1.0e-13]
    r_encoder: 1.0e-6
    r_accelerometer: 1.0e-2
    r_pseudo: 1.0e-4
    accelerometer_gain: 1.0         # K of 1 + exp(K | |a| - g |), s^2/m
    initial_covariance: 100.0       # P_0 of theta_p, vx, vy: 1e2 (Fig 4.20)
    initial_bias_std: 0.03          # rad/s: P_0 of b_p, b_q (3x the drawn bias std)
    acceleration_compensation: model  # none: the thesis' filter (loses this catch)
    velocity_model: inertial          # body: the author's random walk of (vx, vy)
log_rate_hz: 100.0
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.002
random_seed: 0   # the run's seed: every random draw (sensor errors, noise) is made in the Context
