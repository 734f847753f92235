# Thesis Fig 6.5: the thesis' simulation MPC (preset thesis_simulation: Ts = 35 ms,
# n_c = n_r = 10, |tau| <= 0.1 N m hard, theta_p <= 0.3 rad, |v| <= 1 m/s and
# dphi <= 4 rad/s soft) steps y from 0 to 1 m at t = 2 s.  The reference preview
# sees the step n_r steps ahead, so the robot starts leaning before it; c_0 and
# c_inf jump at the step and return to zero.
#
#   cmd-drake run diagrams/mpc_y_step.yaml                     # writes out/mpc_y_step/
#   cmd-drake run diagrams/mpc_y_step.yaml --estimator ekf     # closed on the EKF
name: mpc_y_step
description: >-
  Fig 6.5: the thesis' reference-previewing MPC (c_inf, n_c = n_r = 10) steps y by
  1 m at t = 2 s within |tau| <= 0.1 N m.
duration: 6.0
controller:
  type: mpc
  preset: thesis_simulation
  solver: daqp          # the measured-fastest back end (BENCHMARKS.md); clarabel is the reference
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]
  time_s: 2.0
log_rate_hz: 28.571428571428573   # the control rate: one log row per update
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.0035             # 10 RK3 steps per 35 ms control period
