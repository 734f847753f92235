# cmd-drake compare (issue 11 item 5): controller backstepping, task point_to_point, on the EKF.
name: backstepping_point_to_point
duration: 8.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
plant_mode: discrete
controller:            # the global position backstepping of position.yaml (Fig 5.13)
  type: backstepping_position
  gains: {Kv: 2.0, Kdphi: 0.5, Kr: 30.0, Kw1: 5.0, Kw2: 20.0,
          theta_p_max: 0.6, vxf_max: 2.0, w2_max: 4.0,
          K_slow_theta_p: 20.0, K_slow_dtheta_p: 0.0}
  position_gains: {K_vr: 80.0, K_p: 100.0, K_dphir: 200.0, K_phi: 0.2,
                   v_max: 1.0, dphi_max: 6.0, K_slow: 0.0}
  inner: {K_theta_p: 1000.0, K_dtheta_p: 60.0}
  rate_hz: 500
  torque_limit: 0.1845   # N m: the prototype's 5 A motor controllers (every controller)
reference:
  type: setpoint
  target: [0.0, 1.0, 0.0]   # 1 m across the wheel axis (the direction the robot balances in)
estimator:
  type: ekf          # every controller closes on the EKF's estimate (cmd_drake.config.ekf)
  calibrated: fitted # the 4.5 procedures simulated on each run's sensor errors (as the shipped EKF scenarios)
log_rate_hz: 100.0   # the same for every controller: the jerk is differenced at this rate
random_seed: 0       # the campaign draws one per run
