# Map navigation (issue 13) on diagrams/maps/cluttered_room.yaml: IRIS-ZO regions in
# (x, y, phi) on the model file's collision geometry (cached in
# diagrams/maps/cache/), a GCS path through them, optimally smooth flat outputs
# with minimum-time timing kept in the regions, TVLQR (gap navigation's weights)
# on the EKF's estimate.  The map's path is relative to this file; run it by
# name from any folder (or by its path):
#
#   cmd-drake run navigation/cluttered_room --out out/cluttered_room
#
# (the same as: cmd-drake navigate diagrams/maps/cluttered_room.yaml --start ... --goal ...)
# initial_state must be the start pose at rest; duration covers the plan
# (cmd-drake navigate sets both from the plan).
name: cluttered_room
description: >-
  A 10 m x 10 m room (5 cm cells) with tables, a partition, pillars and a sofa.
duration: 13.4
initial_state: [1.0, 3.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
plant_mode: discrete
controller:
  type: tvlqr
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  R: 100.0
  method: finite_horizon
  rate_hz: 500.0
  torque_limit: 0.1845
reference:
  type: map_plan
  map: ../maps/cluttered_room.yaml
  start: [1.0, 3.5, 0.0]
  goal: [6.5, 5.0, 1.5707963267948966]
estimator:
  type: ekf
random_seed: 0
