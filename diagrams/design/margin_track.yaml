# Base tracking scenario of the co-design's closed-loop torque margin
# (cmd_drake/design/margin.py, README "Design analysis"): a 2 s flat-output
# plan (snap-optimal, 7.3) from rest to rest, 0.6 m along x and 0.3 m along y
# while turning by 90 deg, tracked by the TVLQR of 7.2 on the true state.  The
# margin evaluation replaces the plant with each candidate design and lifts
# the controller's torque_limit so the logged torques are the closed loop's
# unsaturated demand.
#
#   cmd-drake run diagrams/design/margin_track.yaml
name: margin_track
description: >-
  A 2 s rest-to-rest move of (0.6, 0.3) m while turning 90 deg; TVLQR tracking
  of optimally smooth flat outputs (the torque-margin base scenario).
duration: 2.2
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
plant_mode: discrete
controller:
  type: tvlqr
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  R: 100.0
  method: finite_horizon
  rate_hz: 500.0
  torque_limit: 0.1845   # the prototype's 5 A motor controllers
reference:
  type: waypoints
  waypoints:
    - {t: 0.0, x: 0.0, y: 0.0, phi: 0.0, kind: rest}
    - {t: 2.0, x: 0.6, y: 0.3, phi: 1.5707963267948966, kind: rest}
random_seed: 0
