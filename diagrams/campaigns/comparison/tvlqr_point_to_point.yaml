# cmd-drake compare (issue 11 item 5): controller tvlqr, task point_to_point, on the EKF.
name: tvlqr_point_to_point
duration: 8.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
plant_mode: discrete
controller:            # TVLQR tracking of the flat-output plan (7.2), gap_navigation.yaml's
  type: tvlqr
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  R: 100.0
  method: finite_horizon
  rate_hz: 500.0
  torque_limit: 0.1845   # N m: the prototype's 5 A motor controllers (every controller)
reference:               # flatness planning (7.3): rest to rest over 1 m in 2.5 s
  type: waypoints
  waypoints:
    - {t: 0.0, x: 0.0, y: 0.0, phi: 0.0, kind: rest}
    - {t: 2.5, x: 0.0, y: 1.0, phi: 0.0, kind: rest}
  settle_s: 5.5
estimator:
  type: ekf          # every controller closes on the EKF's estimate (cmd_drake.config.ekf)
  calibrated: fitted # the 4.5 procedures simulated on each run's sensor errors (as the shipped EKF scenarios)
log_rate_hz: 100.0   # the same for every controller: the jerk is differenced at this rate
random_seed: 0       # the campaign draws one per run
