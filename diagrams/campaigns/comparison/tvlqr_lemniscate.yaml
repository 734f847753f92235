# cmd-drake compare (issue 11 item 5): controller tvlqr, task lemniscate, on the EKF.
name: tvlqr_lemniscate
duration: 12.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
plant_mode: discrete
controller:            # TVLQR tracking of the flat-output plan (7.2), gap_navigation.yaml's
  type: tvlqr
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  R: 100.0
  method: finite_horizon
  rate_hz: 500.0
  torque_limit: 0.1845   # N m: the prototype's 5 A motor controllers (every controller)
reference:               # flatness planning (7.3) through 21 samples of the same lemniscate
  type: waypoints          # (a = 1 m, one 10 s lap; rest at both ends)
  settle_s: 2.0
  timing: optimize       # segment durations by (7.3.16), total kept at 10 s (fixed timing: 930 saturated steps, 0.68 rad lean)
  waypoints:
    - {t: 0.0000, x: 0.000000, y: 0.000000, phi: 0.0, kind: rest}
    - {t: 0.5000, x: -0.229464, y: -0.218233, phi: 0.0, kind: position}
    - {t: 1.0000, x: -0.502417, y: -0.406464, phi: 0.0, kind: position}
    - {t: 1.5000, x: -0.850338, y: -0.499816, phi: 0.0, kind: position}
    - {t: 2.0000, x: -1.227757, y: -0.379398, phi: 0.0, kind: position}
    - {t: 2.5000, x: -1.414214, y: -0.000000, phi: 0.0, kind: position}
    - {t: 3.0000, x: -1.227757, y: 0.379398, phi: 0.0, kind: position}
    - {t: 3.5000, x: -0.850338, y: 0.499816, phi: 0.0, kind: position}
    - {t: 4.0000, x: -0.502417, y: 0.406464, phi: 0.0, kind: position}
    - {t: 4.5000, x: -0.229464, y: 0.218233, phi: 0.0, kind: position}
    - {t: 5.0000, x: -0.000000, y: 0.000000, phi: 0.0, kind: position}
    - {t: 5.5000, x: 0.229464, y: -0.218233, phi: 0.0, kind: position}
    - {t: 6.0000, x: 0.502417, y: -0.406464, phi: 0.0, kind: position}
    - {t: 6.5000, x: 0.850338, y: -0.499816, phi: 0.0, kind: position}
    - {t: 7.0000, x: 1.227757, y: -0.379398, phi: 0.0, kind: position}
    - {t: 7.5000, x: 1.414214, y: -0.000000, phi: 0.0, kind: position}
    - {t: 8.0000, x: 1.227757, y: 0.379398, phi: 0.0, kind: position}
    - {t: 8.5000, x: 0.850338, y: 0.499816, phi: 0.0, kind: position}
    - {t: 9.0000, x: 0.502417, y: 0.406464, phi: 0.0, kind: position}
    - {t: 9.5000, x: 0.229464, y: 0.218233, phi: 0.0, kind: position}
    - {t: 10.0000, x: 0.000000, y: 0.000000, phi: 0.0, kind: rest}
estimator:
  type: ekf          # every controller closes on the EKF's estimate (cmd_drake.config.ekf)
  calibrated: fitted # the 4.5 procedures simulated on each run's sensor errors (as the shipped EKF scenarios)
log_rate_hz: 100.0   # the same for every controller: the jerk is differenced at this rate
random_seed: 0       # the campaign draws one per run
