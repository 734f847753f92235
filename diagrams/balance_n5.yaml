# The balance scenario on a five-wheel CMD: alternating +-45 deg rollers,
# wheels 0.06 m apart; the rest of the prototype's parameters are kept.
name: balance_n5
description: Recover from a 0.3 rad lean and step to y = 1 m with five wheels.
duration: 10.0
initial_state: [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
plant:
  alpha: [0.7853981633974483, -0.7853981633974483, 0.7853981633974483, -0.7853981633974483, 0.7853981633974483]
  l: [-0.12, -0.06, 0.0, 0.06, 0.12]
controller:
  type: lqr
  Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.1
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]
