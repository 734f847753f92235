# Thesis Fig 6.7: the thesis' simulation MPC (preset thesis_simulation) steps x,
# along the wheel axis, from 0 to 1 m at t = 2 s: close to bang-bang torques, the
# wheels held at the 0.1 N m limit for many steps without harm to stability, and
# vx brought to its 1 m/s limit without overshoot.
#
#   cmd-drake run diagrams/mpc_x_step.yaml                     # writes out/mpc_x_step/
#   cmd-drake run diagrams/mpc_x_step.yaml --estimator ekf     # closed on the EKF
name: mpc_x_step
description: >-
  Fig 6.7: the thesis' reference-previewing MPC (c_inf, n_c = n_r = 10) steps x by
  1 m at t = 2 s within |tau| <= 0.1 N m.
duration: 6.0
controller:
  type: mpc
  preset: thesis_simulation
  solver: daqp          # the measured-fastest back end (BENCHMARKS.md); clarabel is the reference
reference:
  type: setpoint
  target: [1.0, 0.0, 0.0]
  time_s: 2.0
log_rate_hz: 28.571428571428573   # the control rate: one log row per update
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.0035             # 10 RK3 steps per 35 ms control period
