# Thesis Fig 5.10: the inertial-frame velocity backstepping controller (5.4) from rest
# at the origin to (dx, dy, dphi) = (1 m/s, 1 m/s, 6 rad/s), bounds theta_p 0.4 rad,
# |w1 - vy dphi| 2 m/s^2, w2 4 rad/s^2.  A constant inertial velocity while turning is
# not an equilibrium (thesis Remark 5): the run ends in a small limit cycle.
# Gains: those of body_velocity.yaml.  RMS velocity error over the last third 2.0 %
# (thesis 4.1 % with unpublished gains); Kr 30 gives 29 %, Kr 100 1.4 %.  Max |tau| 0.112 N m.
name: inertial_velocity
description: Inertial-frame velocity backstepping (thesis Fig 5.10), reference (1, 1, 6).
duration: 6.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
controller:
  type: inertial_velocity
  gains: {Kv: 2.0, Kdphi: 0.15, Kr: 60.0, Kw1: 5.0, Kw2: 20.0,
          theta_p_max: 0.4, vxf_max: 2.0, w2_max: 4.0,
          K_slow_theta_p: 20.0, K_slow_dtheta_p: 0.0}
  inner: {K_theta_p: 1000.0, K_dtheta_p: 60.0}
  rate_hz: 500
reference:
  type: velocity
  frame: inertial
  velocity: [1.0, 1.0, 6.0]
