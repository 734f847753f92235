# The co-designed layout of diagrams/design/beat_prototype.yaml (README "Design
# analysis"): rollers at +-49.8 deg in the order [a, -a, -a, a], wheels at
# (-0.105, -0.065, 0.065, 0.105) m, r_w = 28.3 mm, the prototype's motor --
# 8.1 % more acceleration-set volume and 8.2 % more yaw authority than the
# prototype for the same cruise power.  The balance_ekf scenario on it: recover
# from a 0.3 rad lean and step to y = 1 m, closed on the EKF's estimate.
#
#   cmd-drake run diagrams/design/optimized_balance_ekf.yaml
name: optimized_balance_ekf
description: >-
  Recover from a 0.3 rad lean and step to y = 1 m with the gentle discrete LQR,
  closed on the EKF's estimate, on the co-designed layout (n_w = 4).
duration: 10.0
initial_state: [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
plant:   # the optimised layout (diagrams/design/beat_prototype_params.yaml); the rest is the prototype
  alpha: [0.8691167416815554, -0.8691167421401105, -0.8691167420487024, 0.8691167418578877]
  l: [-0.105, -0.065, 0.065, 0.105]
  r_w: 0.02829477445295733
  r_r: 0.00523096670558875
  m_w: 0.13116154835939878
  I_wx: 4.1893536766867404e-05
  I_wyz: 9.00056453975667e-05
# the plant integrated once per 1 ms tick by compiled fixed-step RK3 (the steps the
# Simulator takes on the continuous plant: the same states to rounding, several
# times faster); plant_mode: continuous is the reference (tests/test_discrete_plant.py)
plant_mode: discrete
controller:
  type: lqr
  Q: [0.05, 0.05, 0.05, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.1
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]
estimator:
  type: ekf
  rate_hz: 1000.0    # sensors and filter, as on the prototype
  # fitted: the 4.5 procedures simulated on this run's sensor errors (ellipsoid
  # fit, tilt aligned hanging from the wheel axis, gyro swing + turns, standstill
  # biases), as a built robot calibrates.  (true / ideal, the filter knowing the
  # sensors' exact errors, is an idealised comparison only.)
  calibrated: fitted
  initial_estimate: null   # null: the true start pose, theta_p and velocities 0
  filter:
    # Tuned defaults (cmd_drake.estimation.ekf_parameters.EkfParameters documents each);
    # the author's were Q = [1e-11, 5, 5, 1e-15, 1e-15], R = 100 / 10 / 10.
    Q: [1.0e-10, 1.0e-5, 1.0e-5, 1.0e-13, 1.0e-13]
    r_encoder: 1.0e-6
    r_accelerometer: 1.0e-2
    r_pseudo: 1.0e-4
    accelerometer_gain: 1.0         # K of 1 + exp(K | |a| - g |), s^2/m
    initial_covariance: 100.0       # P_0 = 1e2 I (Fig 4.20)
    acceleration_compensation: model  # none: the thesis' filter (loses this catch)
    velocity_model: inertial          # body: the author's random walk of (vx, vy)
log_rate_hz: 100.0
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.002
random_seed: 0   # the run's seed: every random draw (sensor errors, noise) is made in the Context
