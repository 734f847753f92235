# Move diagonally and turn a quarter: from upright at the origin to
# (x, y, phi) = (0.5, 0.5 m, pi/2).  The LQR's position error is taken in the
# body frame, so the gain designed at phi = 0 stays valid while the robot turns.
name: turn
description: Step to (0.5 m, 0.5 m) while turning by pi/2, starting upright.
duration: 12.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
controller:
  type: lqr
reference:
  type: setpoint
  target: [0.5, 0.5, 1.5707963267948966]
