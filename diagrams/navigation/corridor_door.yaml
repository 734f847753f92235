# Map navigation (issue 13) on diagrams/maps/corridor_door.yaml: IRIS-ZO regions in
# (x, y, phi) on the model file's collision geometry (cached in
# diagrams/maps/cache/), a GCS path through them, optimally smooth flat outputs
# with minimum-time timing kept in the regions, TVLQR (gap navigation's weights)
# on the EKF's estimate.  The map's path is relative to this file; run it by
# name from any folder (or by its path):
#
#   cmd-drake run navigation/corridor_door --out out/corridor_door
#
# (the same as: cmd-drake navigate diagrams/maps/corridor_door.yaml --start ... --goal ...)
# initial_state must be the start pose at rest; duration covers the plan
# (cmd-drake navigate sets both from the plan).
name: corridor_door
description: >-
  A 5 m corridor cut by a wall with a door 0.22 m wide, narrower than the robot's 0.334 m: the planner turns the wheel axis into the door (phi near 0) and back.
duration: 8.9
initial_state: [0.8, 0.6, 1.5707963267948966, 0.0, 0.0, 0.0, 0.0, 0.0]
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
  map: ../maps/corridor_door.yaml
  start: [0.8, 0.6, 1.5707963267948966]
  goal: [4.2, 0.6, 1.5707963267948966]
estimator:
  type: ekf
random_seed: 0
