# Thesis 6.2 (the figure of eight with an infeasible start): the robot starts at
# (-1, -1), 1.4 m off the reference, far outside the set from which the plain
# dual-mode MPC is feasible; c_inf keeps the QP feasible, the robot closes the gap
# within its limits and then tracks the lemniscate.
#
#   cmd-drake run diagrams/mpc_infeasible_start.yaml
name: mpc_infeasible_start
description: >-
  The figure of eight from (-1, -1): c_inf keeps every QP feasible while the thesis'
  MPC closes a 1.4 m initial error, then tracks.
duration: 12.0
initial_state: [-1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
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
