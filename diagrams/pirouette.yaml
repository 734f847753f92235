# Pirouette (thesis Figs 7.17, 7.19): rest to rest from (x, y, phi) = (0, 0, 0) to
# (0, 2 m, 4 pi) in 4 s: one nonic per flat output (snap, 7.3), so the CMD turns
# twice while translating and its direction of motion sweeps through the body
# frame (peak yaw rate 7.7 rad/s, a third of the flat model's singular 23.5).
# Tracked by the TVLQR of 7.2 with the author's weights.
#
#   cmd-drake run diagrams/pirouette.yaml
name: pirouette
description: >-
  Translate 2 m while turning 4 pi in 4 s, rest to rest; TVLQR tracking of a
  flat-output nonic.
duration: 5.0
controller:
  type: tvlqr
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  R: 1000.0
reference:
  type: waypoints
  waypoints:
    - {t: 0.0, x: 0.0, y: 0.0, phi: 0.0, kind: rest}
    - {t: 4.0, x: 0.0, y: 2.0, phi: 12.566370614359172, kind: rest}
