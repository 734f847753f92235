# Balance and reposition: the CMD starts leaning at theta_p = 0.3 rad and the
# discrete LQR (500 Hz, wheel torques saturated at 0.1 N m) brings it upright
# and steps it 1 m sideways (along the body y axis, across the wheel axis).
#
#   cmd-drake run diagrams/balance.yaml          # writes out/balance/
name: balance
description: >-
  Recover from a 0.3 rad lean and step to y = 1 m with the gentle discrete LQR
  (thesis prototype, n_w = 4).
duration: 10.0
# state: x, y (m), phi, theta_p (rad), vx, vy (m/s, body frame), dphi, dtheta_p (rad/s)
initial_state: [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
plant: {}            # the thesis prototype; any CmdParameters field can be overridden here
controller:
  type: lqr
  # Gentle weights, diagonal in the state order above.  Position 0.05, lean 1,
  # velocities 0.1 and R = 5 I keep the step within the 0.1 N m limit apart from
  # a few control steps right at the start (|tau| = 0.1 while theta_p ~ 0.3);
  # aggressive weights (diagrams/balance_aggressive.yaml) saturate for long and fall.
  Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.1  # N m: the thesis' MPC limit (the 5 A motor controllers allow 0.18)
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]   # x (m), y (m), phi (rad), reached as a step at t = 0
upright_limit_rad: 1.5707963267948966  # pi/2: |theta_p| past this counts as fallen
estimator: none
log_rate_hz: 100.0
simulator:          # Drake's SimulatorConfig
  integration_scheme: runge_kutta3
  use_error_control: false   # fixed step: one RK3 step per 2 ms control period
  max_step_size: 0.002
  target_realtime_rate: 0.0  # as fast as possible; the CLI's --meshcat paces at 1
