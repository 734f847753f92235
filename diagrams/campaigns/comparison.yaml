# The measured controller comparison (issue 11 item 5; thesis ch. 8, Table 8.1): four
# controllers, each closed on the EKF, on the same tasks, every cell a campaign of the
# campaign layer (cmd_drake/campaign/): per-run records, resumable, run k seeded from
# (seed, k) so every controller meets the same draws on a task.
#
#   cmd-drake compare diagrams/campaigns/comparison.yaml --out out/comparison
#   cmd-drake compare diagrams/campaigns/comparison.yaml --out out/comparison --runs 10
#
# Writes out/comparison/comparison.md, comparison.csv (one row per controller and task)
# and out/comparison/<task>/<controller>/ (the cell's generated campaign spec spec.yaml,
# results.jsonl, report.md; `cmd-drake campaign <that spec.yaml> --out <that folder>
# --only k` replays run k).
name: comparison
description: >-
  The LQR, the position backstepping controller, the dual-mode MPC and flatness
  planning + TVLQR on the EKF, on a 1 m point to point, the lemniscate, the 0.2 m
  gap, random initial states with +-20% parameter mismatch and sensor faults.
runs: 100                     # per cell (--runs N overrides; docs/comparison has 100; --runs 10 for a quick look)
seed: 81                      # every cell's campaign seed: the same draws for every controller
controllers:                  # the columns, in this order
  lqr:
    label: LQR
  backstepping:
    label: position backstepping (ch. 5)
    thesis: Feedback Linearised Nonlinear Control
  mpc:
    label: dual-mode MPC (ch. 6)
    thesis: MPC
  tvlqr:
    label: flatness planning + TVLQR (ch. 7)
    thesis: Differential Flatness Based Planning
tasks:
  # Every task names its base scenario per controller ({controller} is replaced; paths
  # relative to this file) and the campaign sections of diagrams/campaigns/*.yaml
  # (random_seed, initial_state, mismatch, vary, faults, pushes, success, overrides).
  point_to_point:
    label: 1 m point to point
    scenario: comparison/{controller}_point_to_point.yaml
    campaign:
      random_seed: per_run
      success:
        upright: true
        max: {final_position_error_m: 0.02}
  lemniscate:
    label: lemniscate, one 10 s lap
    scenario: comparison/{controller}_lemniscate.yaml
    not_applicable:
      backstepping: the position law regulates to a fixed set point (it needs reference type setpoint; no moving reference or preview)
    campaign:
      random_seed: per_run
      success:
        upright: true
        max: {final_position_error_m: 0.05, rms_position_error_m: 0.15}
  gap:
    label: 0.2 m gap
    scenario: comparison/{controller}_gap.yaml
    not_applicable:
      backstepping: the position law regulates to one set point with no notion of a path or of heading through the gap
    campaign:
      random_seed: per_run
      success:
        upright: true
        min: {min_clearance_m: 0.0}           # no wall contact
        max: {final_position_error_m: 0.05}
  push_recovery:
    label: push recovery
    scenario: comparison/{controller}_point_to_point.yaml
    campaign:
      random_seed: per_run
      pushes:                                # cmd_drake.systems.push: a force on the body
        - probability: 1.0
          time_s: [3.0, 5.0]                 # during or after the arrival at the goal
          duration_s: 0.1
          magnitude_n: [10.0, 30.0]          # 1-3 N s, in any direction of the yaw frame
          direction_rad: [-3.1416, 3.1416]
          height_m: null                     # at the pendulum's CoM
      success:
        upright: true
        max: {final_position_error_m: 0.05}  # back within 5 cm of the goal by t = 8 s
  mismatch:
    label: random initial state, +-20% mismatch
    scenario: comparison/{controller}_point_to_point.yaml
    campaign:
      random_seed: per_run
      initial_state:
        theta_p: [-0.2, 0.2]                 # rad
        vx: [-0.5, 0.5]                      # m/s
        vy: [-0.5, 0.5]
      mismatch:
        apply_to: plant                      # the robot differs; every model-based part assumes the nominal
        relative: {m_p: 0.2, h_p: 0.2, I_pbx: 0.2, I_pby: 0.2, I_pbz: 0.2,
                   k_vw: 0.2, k_vr: 0.2, k_rw: 0.2, r_w: 0.2}
      success:
        upright: true
        # the EKF's odometry uses the nominal wheel radius: up to 20 cm off on 1 m, 5 cm on top
        max: {final_position_error_m: 0.25, final_abs_theta_p_rad: 0.01}
  sensor_faults:
    label: sensor faults
    scenario: comparison/{controller}_point_to_point.yaml
    campaign:
      random_seed: per_run
      faults:
        - fault: {type: encoder_dropout}
          probability: 0.5
          start_s: [0.5, 4.0]
          duration_s: [0.02, 0.2]
        - fault: {type: gyro_bias_step, axis: 0}
          probability: 0.5
          start_s: [0.5, 4.0]
          magnitude: [-0.05, 0.05]           # rad/s
        - fault: {type: accelerometer_vibration}
          probability: 0.5
          start_s: [0.5, 4.0]
          duration_s: [0.2, 1.0]
      success:
        upright: true
        max: {final_position_error_m: 0.05}
table:
  # Table 8.1 rebuilt: each criterion ranked by one measured statistic on one task (or the
  # success rate pooled over several); 1 = the most suitable.  thesis: the thesis' own
  # qualitative ranks (Table 8.1; the LQR is not in it).
  - criterion: Aggressiveness
    metric: time_to_goal_1cm_s
    task: point_to_point
    better: lower
    thesis: {backstepping: 3, mpc: 1, tvlqr: 2}
  - criterion: Computational Complexity
    metric: control_update_median_s
    task: point_to_point
    better: lower
    thesis: {backstepping: 1, mpc: 2, tvlqr: 3}
    note: >-
      per control step only; what is computed before the run is not in it (the MPC's
      design and terminal set, the flat-output plan and the TVLQR's gains along it; see
      the README for those times)
  - criterion: Power requirements
    metric: energy_tau2_Nm2s
    task: point_to_point
    better: lower
    thesis: {backstepping: 3, mpc: 1, tvlqr: 2}
  - criterion: Safety
    metric: success_rate
    task: [mismatch, sensor_faults, push_recovery]
    better: higher
    thesis: {backstepping: 1, mpc: 2, tvlqr: 3}
  - criterion: Smoothness of Motion
    metric: rms_jerk_mps3
    task: point_to_point
    better: lower
    thesis: {backstepping: 2, mpc: 3, tvlqr: 1}
  - criterion: Map Navigation
    metric: success_rate
    task: [gap]
    better: higher
    thesis: {backstepping: 3, mpc: 2, tvlqr: 1}
