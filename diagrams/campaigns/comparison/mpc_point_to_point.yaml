# cmd-drake compare (issue 11 item 5): controller mpc, task point_to_point, on the EKF.
name: mpc_point_to_point
duration: 8.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
controller:            # the thesis' dual-mode MPC (6.2, thesis_simulation preset)
  type: mpc
  preset: thesis_simulation
  solver: daqp
  torque_limit: 0.1845   # N m: the prototype's 5 A motor controllers (every controller)
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.0035  # 10 RK3 steps per 35 ms control period
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]   # 1 m across the wheel axis (the direction the robot balances in)
estimator:
  type: ekf          # every controller closes on the EKF's estimate (cmd_drake.config.ekf)
  calibrated: fitted # the 4.5 procedures simulated on each run's sensor errors (as the shipped EKF scenarios)
log_rate_hz: 100.0   # the same for every controller: the jerk is differenced at this rate
random_seed: 0       # the campaign draws one per run
