# Push recovery (issue 11): the EKF balance loop of balance_ekf.yaml holding the
# origin, pushed twice: a forward shove at the CoM (the direction it balances in) and
# a sideways one high on the body with a twist.  A push is a rectangular impulse of a
# horizontal force (yaw frame: x along the wheel axis, y forward) at a height on the
# pendulum (null: its CoM, h_p = 8.5 cm) and a yaw torque, held over whole 1 ms plant
# ticks; the plant takes it as the generalised force Q = J(theta_p)^T f
# (cmd_drake.model.disturbance); the accelerometer feels the same push.  Measured on
# this loop (0.1 s forward pushes at the CoM from rest, seed 0): 30 N (3 N s) leans it
# 0.19 rad (lean estimate error up to 0.017 rad); it survives up to 70 N (0.51 rad,
# saturating the 0.1 N m wheels), and the loop on the true state falls at 80 N.
#
#   cmd-drake run diagrams/balance_push.yaml          # writes out/balance_push/
name: balance_push
description: >-
  Hold the origin on the EKF's estimate and recover from a 30 N, 0.1 s forward push
  at the CoM (t = 1 s) and a 15 N sideways push 15 cm up with a 0.1 N m twist (t = 4 s).
duration: 7.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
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
  target: [0.0, 0.0, 0.0]
estimator:
  type: ekf
  rate_hz: 1000.0
  calibrated: fitted   # the 4.5 procedures on this run's sensors, as a built robot
pushes:
  - {time_s: 1.0, duration_s: 0.1, force_n: [0.0, 30.0]}          # forward, at the CoM
  - {time_s: 4.0, duration_s: 0.1, force_n: [15.0, 0.0], height_m: 0.15, torque_nm: 0.1}
log_rate_hz: 100.0
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.002
random_seed: 0
