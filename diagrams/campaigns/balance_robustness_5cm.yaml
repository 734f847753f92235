# Balance robustness, the 5 cm variant: balance_robustness.yaml (the same 1000 robots,
# initial states, sensor seeds, faults and pushes, the same other bounds) with the robot
# within 5 cm of the target at the end instead of 25 cm.  The prototype is the model;
# balance_robustness_5cm_calibrated.yaml is the same with every robot identified first.
#
#   cmd-drake campaign diagrams/campaigns/balance_robustness_5cm.yaml --out out/balance_robustness_5cm
name: balance_robustness_5cm
description: >-
  EKF balance and 1 m step from |theta_p| <= 0.4 rad, |vx|, |vy| <= 1 m/s, with +-20%
  mismatch of mass, CoM height, inertias, friction and wheel radius between the
  simulated robot and the controller's and filter's model, random sensor seeds and
  random encoder dropouts, gyro bias steps and accelerometer vibration, and a
  10-20 N, 0.1 s push at the CoM in a random direction at a random time.
base: ../balance_ekf.yaml
overrides: ["duration=8.0"]
runs: 1000
seed: 11
random_seed: per_run          # every run its own sensor errors and noise
initial_state:
  theta_p: [-0.4, 0.4]        # rad
  vx: [-1.0, 1.0]             # m/s, along the wheel axis
  vy: [-1.0, 1.0]             # m/s, across it (the direction the robot balances in)
mismatch:
  # The physics (plant) is drawn; the controller, the EKF and the motor compensation
  # keep the nominal prototype: one design, tested on a population of robots that
  # differ from its datasheet, as a built robot does.
  apply_to: plant
  relative: {m_p: 0.2, h_p: 0.2, I_pbx: 0.2, I_pby: 0.2, I_pbz: 0.2,
             k_vw: 0.2, k_vr: 0.2, k_rw: 0.2, r_w: 0.2}
faults:
  - fault: {type: encoder_dropout}
    probability: 0.2
    start_s: [1.0, 6.0]
    duration_s: [0.02, 0.2]
  - fault: {type: gyro_bias_step, axis: 0}
    probability: 0.2
    start_s: [1.0, 6.0]
    magnitude: [-0.05, 0.05]  # rad/s
  - fault: {type: accelerometer_vibration}
    probability: 0.2
    start_s: [1.0, 6.0]
    duration_s: [0.2, 1.0]
pushes:
  # One shove per run at a random time during or after the catch, in a random
  # horizontal direction, at the pendulum's CoM: 10-20 N for 0.1 s (1-2 N s on the
  # 3.2 kg robot).  Measured on
  # the nominal robot at rest on this loop (diagrams/balance_push.yaml): a 0.1 s forward
  # push of 20 N leans it 0.13 rad; it survives up to 70 N (0.51 rad).
  - probability: 1.0
    time_s: [1.5, 3.0]        # leaves >= 5 s to return to the target (measured: a
                              # push at up to 6 s left up to 0.52 m of final error)
    duration_s: 0.1
    magnitude_n: [10.0, 20.0]
    direction_rad: [-3.141592653589793, 3.141592653589793]
    height_m: null            # the CoM
success:
  upright: true                           # a fall is status "fell"
  max:                                    # a bound broken is "limit_violated"
    # Within 5 cm of the 1 m target after 8 s (balance_robustness.yaml allows 25 cm):
    # what is left there is the controller's transient on a robot its model does not
    # match, still approaching the target at 8 s.
    final_position_error_m: 0.05
    final_abs_theta_p_rad: 0.01           # settled upright at the end
    # The lean estimate within 0.005 rad RMS once the initial transient is over (t >= 3 s,
    # settle_s below): as the thesis judges its estimator (4.6, Fig 4.20: "theta_p is
    # seen to quickly converge"), not during the catch.  Measured on 200 runs of this
    # spec without the push (seed 11): judged from 1 s (the summary's
    # rms_theta_p_estimate_error_rad), 52 fail; the error is the catch of a lean up to
    # 0.4 rad and a velocity up to 1 m/s on a robot whose m_p, h_p, r_w, I_pbx are up to
    # 20% off the EKF's model: its acceleration compensation predicts the accelerometer
    # with the nominal model, and the log of the error correlates r = 0.60 with that
    # prediction's tilt error and r = 0.73 with the false resets of the gyro-bias-step
    # detector that the persistent residual causes.  Without the mismatch 0 of 200 fail
    # (median 0.0006 rad); with the detector off 97 of 200 (the real bias steps go
    # unnoticed).  From 3 s, 13 of 200 fail (12 of them with false resets): 185 of 200
    # succeed instead of 148.  The rest is the EKF's model (README "Campaigns").
    rms_theta_p_estimate_error_settled_rad: 0.005
  settle_s: 3.0                           # the *_settled_* metrics are over t >= 3 s
report:
  plane: [theta_p, vy]
  worst: 12
  worst_by: final_position_error_m
