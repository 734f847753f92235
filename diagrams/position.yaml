# Thesis Fig 5.13: the global position backstepping controller (5.5) over the
# inertial-frame velocity controller (5.4), from rest at the origin to
# (x, y, phi) = (2 m, 2 m, 2 pi), bounds theta_p 0.6 rad, speed 1 m/s,
# |w1 - vy dphi| 2 m/s^2, w2 4 rad/s^2, yaw rate 6 rad/s.
# Gains: the author's position loop (K_vr 80, K_p 100, K_dphir 200, speed 1, yaw rate 6)
# but K_phi 0.2 instead of 1: with K_phi 1 the yaw-rate reference (~6.5 /s) outruns
# the velocity loop (w2 <= 4) and phi overshoots by 2.1 rad.  Velocity loop: Kdphi 0.5
# (faster yaw), Kr 30 (Kr 60 overdamps the lateral loop at theta_p_max 0.6, y then
# overshoots 5.6 cm).  Overshoot <= 1.4 mm and 1e-4 rad; max |tau| 0.102 N m.
name: position
description: Global position backstepping (thesis Fig 5.13), reference (2, 2, 2 pi).
duration: 10.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
controller:
  type: backstepping_position
  gains: {Kv: 2.0, Kdphi: 0.5, Kr: 30.0, Kw1: 5.0, Kw2: 20.0,
          theta_p_max: 0.6, vxf_max: 2.0, w2_max: 4.0,
          K_slow_theta_p: 20.0, K_slow_dtheta_p: 0.0}
  position_gains: {K_vr: 80.0, K_p: 100.0, K_dphir: 200.0, K_phi: 0.2,
                   v_max: 1.0, dphi_max: 6.0, K_slow: 0.0}
  inner: {K_theta_p: 1000.0, K_dtheta_p: 60.0}
  rate_hz: 500
reference:
  type: setpoint
  target: [2.0, 2.0, 6.283185307179586]
