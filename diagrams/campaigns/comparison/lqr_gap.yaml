# cmd-drake compare (issue 11 item 5): controller lqr, task gap, on the EKF.
name: lqr_gap
duration: 5.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
plant_mode: discrete
controller:            # the gentle discrete LQR of balance_ekf.yaml
  type: lqr
  Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.1845   # N m: the prototype's 5 A motor controllers (every controller)
reference:               # gap_navigation.yaml's plan: turn 90 deg, through the gap along the wheel axis
  type: waypoints
  timing: optimize
  settle_s: 2.0
  waypoints:
    - {t: 0.0, x: 0.0, y: 0.0, phi: 0.0, kind: rest}
    - {t: 1.0, x: 0.0, y: 0.6666666666666666, phi: 1.5707963267948966, kind: yaw_rest}
    - {t: 2.0, x: 0.0, y: 1.3333333333333333, phi: 1.5707963267948966, kind: yaw_rest}
    - {t: 3.0, x: 0.0, y: 2.0, phi: 0.0, kind: rest}
  walls:                 # gap_navigation.yaml's wall: 0.1 m thick across the path at y = 1 m, 0.2 m gap
    - {center: [-0.35, 1.0], size: [0.5, 0.1], height: 0.3}
    - {center: [0.35, 1.0], size: [0.5, 0.1], height: 0.3}
estimator:
  type: ekf          # every controller closes on the EKF's estimate (cmd_drake.config.ekf)
  calibrated: fitted # the 4.5 procedures simulated on each run's sensor errors (as the shipped EKF scenarios)
log_rate_hz: 100.0   # the same for every controller: the jerk is differenced at this rate
random_seed: 0       # the campaign draws one per run
