# Square circuit (thesis Figs 7.20-7.21): one lap through the four corners of a
# 1.5 m square in 10 s while the yaw turns by 6 pi (1.5 pi per side).  Position-only
# corners make the snap-optimal path nearly circular, as in the long-exposure
# photograph of Fig 7.20.  Tracked by the TVLQR of 7.2 with the author's weights.
#
#   cmd-drake run diagrams/square.yaml
name: square
description: >-
  A lap through the corners of a 1.5 m square in 10 s while rotating 6 pi; TVLQR
  tracking of optimally smooth flat outputs.
duration: 10.5
controller:
  type: tvlqr
  Q: [1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]
  R: 1000.0
reference:
  type: waypoints
  waypoints:
    - {t: 0.0, x: 0.0, y: 0.0, phi: 0.0, kind: rest}
    - {t: 2.5, x: 1.5, y: 0.0, phi: 4.71238898038469}
    - {t: 5.0, x: 1.5, y: 1.5, phi: 9.42477796076938}
    - {t: 7.5, x: 0.0, y: 1.5, phi: 14.137166941154069}
    - {t: 10.0, x: 0.0, y: 0.0, phi: 18.84955592153876, kind: rest}
