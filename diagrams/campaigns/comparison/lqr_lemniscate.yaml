# cmd-drake compare (issue 11 item 5): controller lqr, task lemniscate, on the EKF.
name: lqr_lemniscate
duration: 12.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
plant_mode: discrete
controller:            # the gentle discrete LQR of balance_ekf.yaml
  type: lqr
  Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.1845   # N m: the prototype's 5 A motor controllers (every controller)
reference:               # Figs 6.12-6.13: one 10 s lap, a = 1 m
  type: lemniscate
  a: 1.0
  period_s: 10.0
estimator:
  type: ekf          # every controller closes on the EKF's estimate (cmd_drake.config.ekf)
  calibrated: fitted # the 4.5 procedures simulated on each run's sensor errors (as the shipped EKF scenarios)
log_rate_hz: 100.0   # the same for every controller: the jerk is differenced at this rate
random_seed: 0       # the campaign draws one per run
