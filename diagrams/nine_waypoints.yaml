# Nine waypoints with v = 1 m/s, a = 1 m/s^2 (thesis Fig 7.14): the two-stage
# scheme of 7.4 (trapezoidal minimum-time durations 7.4.22-30, then the
# full-degree optimally smooth polynomials on them, here with |dS_i/dt| <= v
# enforced by the sum-of-squares constraints of 7.4.8 (Clarabel); the
# unconstrained stage 2 overshoots to 2.2 m/s on these waypoints).  S3 stays at rest.  The waypoints are
# numpy.random.default_rng(14).standard_normal((9, 2)) rounded to 0.01 m (the
# thesis' Monte Carlo draws waypoints from a standard normal); the times given
# here are only initial values: min_time replaces them.
#
#   cmd-drake run diagrams/nine_waypoints.yaml
name: nine_waypoints
description: >-
  Minimum-time (v = 1, a = 1) smooth trajectory through nine waypoints, tracked by
  the TVLQR.
duration: 24.0
initial_state: [0.7, -0.98, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
controller:
  type: tvlqr
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  R: 1000.0
reference:
  type: waypoints
  timing: min_time
  smooth: sos
  v_max: 1.0
  a_max: 1.0
  dphi_max: 4.0
  ddphi_max: 2.0
  waypoints:
    - {t: 0, x: 0.7, y: -0.98, phi: 0.0}
    - {t: 1, x: -1.57, y: -2.92, phi: 0.0}
    - {t: 2, x: -0.35, y: 1.25, phi: 0.0}
    - {t: 3, x: 0.03, y: 0.51, phi: 0.0}
    - {t: 4, x: 1.02, y: -0.88, phi: 0.0}
    - {t: 5, x: 2.65, y: -0.88, phi: 0.0}
    - {t: 6, x: 0.37, y: 2.74, phi: 0.0}
    - {t: 7, x: -0.11, y: 0.11, phi: 0.0}
    - {t: 8, x: -0.51, y: 0.33, phi: 0.0}
