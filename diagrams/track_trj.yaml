# Track one of the thesis author's planned trajectories (../shared/data/
# trajectories/*.trj: CSV at 1 kHz, x, y, phi, theta_p, vx, vy, dphi, dtheta_p,
# tau_1..tau_4) with the TVLQR of 7.2; its torques are the feed-forward.
# gap1 is the lab version of the gap manoeuvre (7 waypoints, 7.7 s).
#
#   cmd-drake run diagrams/track_trj.yaml
#   cmd-drake track ../shared/data/trajectories/pirouette.trj     # any file
name: track_trj
description: TVLQR tracking of the author's gap1.trj (thesis planner, 1 kHz).
duration: 8.2
controller:
  type: tvlqr
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  R: 1000.0
reference:
  type: trajectory
  file: ../../shared/data/trajectories/gap1.trj   # relative to this file (diagrams/)
