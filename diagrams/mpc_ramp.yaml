# Thesis Fig 6.11: a ramp in y of 0.03 m per 35 ms step (0.857 m/s, within the 1 m/s
# limit).  With a short preview the dual-mode MPC plans to come to rest at r_{k+nr}
# and lags behind; the thesis finds the lag vanishing near n_r = 18 (there with
# n_c = n_r).  This file runs the preset's n_c = n_r = 10; the sweep:
#
#   cmd-drake run diagrams/mpc_ramp.yaml --set controller.nc=18 --set controller.nr=18
#   python examples/mpc_thesis.py --case ramp_sweep              # n_r in {1, 2, ..., 35}
name: mpc_ramp
description: >-
  Fig 6.11: a y ramp of 0.03 m per step tracked by the thesis' MPC (n_c = n_r = 10: a
  steady lag; it vanishes near n_r = 18).
duration: 5.0
controller:
  type: mpc
  preset: thesis_simulation
  solver: daqp
reference:
  type: ramp
  velocity: [0.0, 0.8571428571428571, 0.0]    # 0.03 m per 35 ms step
log_rate_hz: 28.571428571428573
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.0035
