"""From simulation to a robot: runs as ROS 2 recordings, a live Foxglove view, logs replayed.

`topics` (a run's arrays as standard ROS 2 messages: `Recording`, `topics`),
`cdr` (their CDR bytes, many at a time), `mcap_file` (the MCAP file),
`urdf` (the robot's URDF for ``/robot_description``) are pure of Drake;
`from_run` reads a `cmd_drake.results.RunResult` into a `Recording`,
`live` serves the topics on a Foxglove WebSocket while a run goes, and
`replay` feeds a recorded or logged run's sensor readings through the EKF
(``cmd-drake replay``).  The topics and columns: docs/api/guide/robot.md.
"""
