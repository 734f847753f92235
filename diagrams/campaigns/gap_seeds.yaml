# Gap navigation over sensor seeds (issue 11 item 6): the TVLQR gap run of
# gap_navigation.yaml closed on the EKF, from the same start, with 100 different
# sensor seeds (each run its own gyro / accelerometer / encoder errors and noise,
# and its own calibration noise when the filter is `calibrated: fitted`).  The
# question: does the filter's estimate hold the 1 cm tracking of the thesis on
# (nearly) every robot, not just on the default seed?  Goal: >= 95% of the runs
# under 1 cm RMS tracking error.
#
#   cmd-drake campaign diagrams/campaigns/gap_seeds.yaml --out out/gap_seeds
#   cmd-drake campaign diagrams/campaigns/gap_seeds.yaml --out out/gap_seeds --only 17
name: gap_seeds
description: >-
  Gap navigation (TVLQR on a flat-output plan through a 0.2 m gap) on the EKF,
  100 sensor seeds; success = RMS tracking error under 1 cm.
base: ../gap_navigation.yaml
runs: 100
seed: 6
random_seed: per_run          # every run its own sensor errors and noise
success:
  upright: true
  max:
    rms_position_error_m: 0.01  # 1 cm RMS against the planned path
report:
  plane: [theta_p, vy]
  worst: 10
  worst_by: rms_position_error_m
