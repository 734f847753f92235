# The full realistic loop (issue 9): the balance scenario with everything the
# prototype has between the controller and the physics -- wheel motors
# (saturation, 48 cycles/rev cogging, kinetic friction) with the thesis'
# compensation, the encoders, gyroscope and accelerometer at 1 kHz with
# MPU9250-class errors and noise, the EKF at 1 kHz -- and the gentle LQR
# closed on the EKF's estimate.  The campaigns' loop.
#
#   cmd-drake run diagrams/balance_full.yaml        # writes out/balance_full/
#
# plant_mode: discrete -- the plant (with the motors inside) integrated once per
# 1 ms tick by compiled fixed-step RK3, the Simulator's own steps on the
# continuous plant: several times faster.  The compensation reads the estimate
# once per tick instead of at every integrator stage, so this loop differs from
# `--set plant_mode=continuous` by more than rounding (tests/test_discrete_plant.py:
# final position error 2.13 vs 2.12 mm, theta_p estimate RMS 3.41e-4 rad both).
name: balance_full
description: >-
  Recover from a 0.3 rad lean and step to y = 1 m with the gentle discrete LQR on
  the EKF's estimate, through the wheel motors with compensation (thesis
  prototype, n_w = 4).
duration: 10.0
initial_state: [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
plant: {}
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
actuators:
  compensation: true        # cogging feed-forward and friction offset, on the estimate
  filter_torques: command   # the EKF's model sees the command, not the motors' output
estimator:
  type: ekf
  rate_hz: 1000.0
  calibrated: fitted        # the 4.5 procedures on this run's sensors (balance_ekf.yaml)
log_rate_hz: 100.0
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.002
random_seed: 0
