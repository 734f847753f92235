# The balance scenario on a three-wheel CMD (n_w = 3, the minimum, Remark 1):
# alternating +-45 deg rollers at l = -0.105, 0, 0.105 m; the rest of the
# prototype's parameters are kept (so the robot is 0.145 kg lighter).
name: balance_n3
description: Recover from a 0.3 rad lean and step to y = 1 m with three wheels.
duration: 10.0
initial_state: [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
plant:
  alpha: [0.7853981633974483, -0.7853981633974483, 0.7853981633974483]
  l: [-0.105, 0.0, 0.105]
controller:
  type: lqr
  Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.1
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]
