# Thesis Fig 5.7: the body-frame velocity backstepping controller (5.3) from rest
# at the origin to (vx, vy, dphi) = (1 m/s, 1 m/s, 4 rad/s), bounds theta_p 0.6 rad,
# w1 2 m/s^2, w2 4 rad/s^2.  No torque saturation (the laws bound accelerations).
# Gains: the thesis' are unpublished; from the author's Simulink set (Kv 4, Kdphi 0.1,
# Kr 60, Kw1 5, Kw2 150) Kv 4 left a sustained 1.8 Hz lean/vy oscillation (the
# linearised lateral loop s^2 + Kr B s + Kv Q^2 f'^2 / B has damping 0.4 at the steady
# lean, and the inner-loop lag undamps it); Kv 2 gives damping ~0.9.  Kdphi 0.1 /
# Kw2 150 needed ~6 s for the yaw rate; Kdphi 0.15 / Kw2 20 (rate Kdphi w2_max^4 / Kw2
# ~ 2 /s) converges in ~3 s.  Max |tau| 0.157 N m.
name: body_velocity
description: Body-frame velocity backstepping (thesis Fig 5.7), reference (1, 1, 4).
duration: 5.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
controller:
  type: body_velocity
  gains: {Kv: 2.0, Kdphi: 0.15, Kr: 60.0, Kw1: 5.0, Kw2: 20.0,
          theta_p_max: 0.6, w1_max: 2.0, w2_max: 4.0,
          K_slow_theta_p: 20.0, K_slow_dtheta_p: 0.0}
  inner: {K_theta_p: 1000.0, K_dtheta_p: 60.0}
  rate_hz: 500
reference:
  type: velocity
  frame: body
  velocity: [1.0, 1.0, 4.0]
