# Map navigation (issue 13) on diagrams/maps/shelf_aisle.yaml: IRIS-ZO regions in
# (x, y, phi) on the model file's collision geometry (cached in
# diagrams/maps/cache/), a GCS path through them, optimally smooth flat outputs
# with minimum-time timing kept in the regions, TVLQR (gap navigation's weights)
# on the EKF's estimate.  The map's path is relative to this file; run it by
# name from any folder (or by its path):
#
#   cmd-drake run navigation/shelf_aisle --out out/shelf_aisle
#
# (the same as: cmd-drake navigate diagrams/maps/shelf_aisle.yaml --start ... --goal ...)
# initial_state must be the start pose at rest; duration covers the plan
# (cmd-drake navigate sets both from the plan).
name: shelf_aisle
description: >-
  A store's 0.7 m shelf aisle with a 90 deg turn.
duration: 17.1
initial_state: [3.85, 0.6, 1.5707963267948966, 0.0, 0.0, 0.0, 0.0, 0.0]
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
  map: ../maps/shelf_aisle.yaml
  start: [3.85, 0.6, 1.5707963267948966]
  goal: [1.0, 5.3, 0.0]
estimator:
  type: ekf
random_seed: 0
