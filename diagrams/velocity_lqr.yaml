# Balance while driving at a commanded body velocity (the velocity-reference LQR:
# cmd_drake.control.velocity_lqr).  From rest, the command steps at t = 0.5 s to
# 0.3 m/s along the wheel axis, 0.5 m/s across it and 0.5 rad/s of yaw.
name: velocity_lqr
description: velocity-reference LQR, drive at (vx, vy, dphi) = (0.3, 0.5, 0.5)
duration: 8.0
controller:
  type: velocity_lqr
  Q: [1.0, 1.0, 1.0, 0.1, 0.1]   # theta_p, vx, vy, dphi, dtheta_p
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.1
reference:
  type: velocity
  frame: body
  velocity: [0.3, 0.5, 0.5]
  time_s: 0.5
