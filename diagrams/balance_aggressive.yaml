# The balance scenario with an aggressive LQR (Q position 10, R = 0.01 I).
# Unsaturated, its first command would be about 12 N m per wheel; clipped at
# 0.1 N m it saturates on every control step, cannot catch the lean and falls
# (|theta_p| > pi/2) after about 0.4 s.  The same gain recovers from the
# 0.3 rad lean alone and handles a 0.1 m step: it is the 1 m step that kills
# it -- the reason for the constrained controllers of thesis chapters 5 and 6.
name: balance_aggressive
description: The balance scenario with aggressive LQR weights; it saturates and falls.
duration: 10.0
initial_state: [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
controller:
  type: lqr
  Q: [10.0, 10.0, 10.0, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 0.01
  rate_hz: 500.0
  torque_limit: 0.1
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]
