# Thesis 6.1.8 / Figs 6.9-6.10: regulation from an initial vy = 2 m/s (twice its soft
# limit) under the thesis' simulation MPC.  The controller first lets vy rise
# briefly (theta_p < 0, the non-minimum phase response), then brakes at the torque
# limit, re-establishes |vy| <= 1 m/s and returns to the origin.  summary.json has
# the stopping distance (max |y|) and the time to enter S_MAS (the first step from
# which the unconstrained optimum stays feasible); thesis 6.2: 0.53 m in 0.56 s
# for an initial vy = 1 m/s (run with --set "initial_state=[0,0,0,0,0,1,0,0]").
#
#   cmd-drake run diagrams/mpc_vy_disturbance.yaml
name: mpc_vy_disturbance
description: >-
  Regulation from vy = 2 m/s (the soft limit is 1 m/s) with the thesis' MPC; stopping
  distance and time next to the thesis' 0.53 m / 0.56 s.
duration: 4.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0]
controller:
  type: mpc
  preset: thesis_simulation
  solver: daqp
reference:
  type: setpoint
  target: [0.0, 0.0, 0.0]
log_rate_hz: 28.571428571428573
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.0035
