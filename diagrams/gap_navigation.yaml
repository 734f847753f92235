# Gap navigation (thesis Fig 7.16-7.18): 2 m in 3 s through four waypoints, with
# phi = 90 deg at the middle two, so the CMD drives along its wheel axis through a
# gap (0.2 m) narrower than its width (0.334 m, the bounding box of the inertia
# model 4.4.8) but wider than its depth (0.109 m).  Flat outputs: optimally
# smooth nonics (snap, 7.3, closed form) with segment durations optimised by
# (7.3.16) at the same 3 s total (1.295, 0.411, 1.295 s); the yaw is held at
# 90 deg between the middle two waypoints.  States and feed-forward torques from
# the flat map (7.1); tracked by the TVLQR of 7.2 with the author's weights.
#
#   cmd-drake run diagrams/gap_navigation.yaml --out out/gap_navigation   # on the estimate
#
# summary.json reports rms_position_error_m (against the planned path),
# min_clearance_m (footprint to the walls, leaning box included) and the torques.
name: gap_navigation
description: >-
  Pass a 0.2 m gap narrower than the robot's width by turning 90 deg and driving
  along the wheel axis; 2 m in 3 s, TVLQR tracking of a flat-output plan.
duration: 3.5
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
# the plant integrated once per 1 ms tick by compiled fixed-step RK3 (the steps the
# Simulator takes on the continuous plant: the same states bit for bit here,
# several times faster); plant_mode: continuous is the reference
plant_mode: discrete
controller:
  type: tvlqr
  # the author's Q over the 11 error states of (7.2.1):
  # integral (x, y, phi), position (x, y, phi), theta_p, vx, vy, dphi, dtheta_p
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  # R = 100 instead of the author's 1000: on the EKF's estimate, sensor seeds 0-4
  # gave RMS errors 5.6-8.5 mm (1000: 6.6-12.0 mm, two seeds over 1 cm; measured
  # with the sensors' earlier seeded draws; now, drawn in the Context: 5.2-8.6 mm) for the
  # same peak torque (0.128 N m); on the true state 1.5 mm (1000: 2.2 mm).
  R: 100.0
  method: finite_horizon
  rate_hz: 500.0
  torque_limit: 0.1845   # N m: the prototype's 5 A motor controllers
reference:
  type: waypoints
  timing: optimize       # segment durations by (7.3.16), total kept at 3 s
  waypoints:
    - {t: 0.0, x: 0.0, y: 0.0, phi: 0.0, kind: rest}
    - {t: 1.0, x: 0.0, y: 0.6666666666666666, phi: 1.5707963267948966, kind: yaw_rest}
    - {t: 2.0, x: 0.0, y: 1.3333333333333333, phi: 1.5707963267948966, kind: yaw_rest}
    - {t: 3.0, x: 0.0, y: 2.0, phi: 0.0, kind: rest}
  walls:                 # a 0.1 m thick wall across the path at y = 1 m, 0.2 m gap
    - {center: [-0.35, 1.0], size: [0.5, 0.1], height: 0.3}
    - {center: [0.35, 1.0], size: [0.5, 0.1], height: 0.3}
# Closed on the estimate (thesis 4.5-4.6): encoders, gyroscope and accelerometer
# at 1 kHz with the default noise, and the EKF; `--estimator none` feeds the
# controller the true state instead.
estimator:
  type: ekf
  # the filter corrects the sensors with the 4.5 procedures simulated on this run's
  # sensor errors (balance_ekf.yaml); over 100 sensor seeds (diagrams/campaigns/
  # gap_seeds.yaml) the RMS tracking error is under 1 cm on every one
  calibrated: fitted
random_seed: 0   # the run's seed: every random draw (sensor errors, noise) is made in the Context
