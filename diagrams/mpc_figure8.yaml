# Thesis Figs 6.12-6.13: one 10 s lap of the lemniscate figure of eight (a = 1 m)
# from the origin at rest, tracked by the thesis' MPC with n_c = n_r = 10 (a lag
# in y, as Fig 6.11 predicts).  n_c = 28 removes it:
#
#   cmd-drake run diagrams/mpc_figure8.yaml
#   cmd-drake run diagrams/mpc_figure8.yaml --set controller.nc=28 --set controller.nr=28
name: mpc_figure8
description: >-
  Figs 6.12-6.13: a 10 s lap of the lemniscate r_x = a sqrt2 cos(u) / (sin^2 u + 1),
  r_y = r_x sin(u), u = w t + pi/2, with the thesis' MPC (n_c = n_r = 10).
duration: 12.0
controller:
  type: mpc
  preset: thesis_simulation
  solver: daqp
reference:
  type: lemniscate
  a: 1.0
  period_s: 10.0
log_rate_hz: 28.571428571428573
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.0035
