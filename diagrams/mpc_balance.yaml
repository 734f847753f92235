# The balance scenario (0.3 rad lean, 1 m step in y) under the dual-mode MPC of
# thesis chapter 6 with the *aggressive* weights of balance_aggressive.yaml
# (Q position 10, R = 0.01 I), which as a saturated LQR falls after ~0.4 s.
# The MPC plans the torques within |tau| <= 0.1 N m (hard), keeps the lean and
# velocities near their soft limits and switches to that same LQR once the
# state is inside the LQR's maximal admissible set (the terminal set).
#
#   cmd-drake run diagrams/mpc_balance.yaml      # writes out/mpc_balance/
name: mpc_balance
description: >-
  Recover from a 0.3 rad lean and step to y = 1 m with the dual-mode MPC
  (50 Hz, n_c = 10, |tau| <= 0.1 N m) around the aggressive LQR.
duration: 6.0
initial_state: [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
controller:
  type: mpc
  Q: [10.0, 10.0, 10.0, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 0.01
  rate_hz: 50.0        # Ts = 20 ms (thesis 6.2: 0.56 s = 28 steps)
  nc: 10               # control horizon (thesis 6.1.9)
  torque_limit: 0.1    # N m, hard
  output_limits: [0.3, 1.0, 1.0, 4.0]   # theta_p (rad), vx, vy (m/s), dphi (rad/s): soft
  solver: clarabel     # OSQP (solver: osqp) needs thousands of ADMM iterations here
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.002    # 10 RK3 steps per 20 ms control period
