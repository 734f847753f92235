# An excitation manoeuvre for `cmd-drake identify`: the balancing LQR tracks a smooth
# multi-sine drive in x, y and yaw (reference type random_drive: three sines per axis at
# 0.25-0.8 Hz under a sin^2 envelope, returning to the start), so the lean, the
# accelerations along and across the wheel axis and the yaw rate all vary independently.
# That excites every parameter the log can identify (docs/api/guide/robot.md,
# "Identifying the robot from a log"); a balance-and-step run alone leaves the yaw
# inertias and the wheel-axis terms unexcited.  The loop runs on the EKF, so run.mcap
# holds the sensors (encoders, the filter's lean and rates, the torque commands); the
# logs are written at 1 kHz (the identification differentiates the encoders).
#
#   cmd-drake run diagrams/identify_excitation.yaml --out out/identify_excitation
#   cmd-drake identify out/identify_excitation/run.mcap --out out/identified
#   cmd-drake run diagrams/identify_excitation.yaml --set plant.m_p=3.0 --out out/exc_mp
name: identify_excitation
description: >-
  Balance while tracking an 8 s multi-sine drive in x, y and yaw (0.25-0.8 Hz), logged at
  1 kHz: the excitation run for cmd-drake identify.
duration: 8.0
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
plant: {}
plant_mode: discrete
controller:
  type: lqr
  Q: [1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1]
  R: 5.0
  rate_hz: 500.0
  torque_limit: 0.15
reference:
  type: random_drive
  duration_s: 8.0
  amplitude_m: 0.15
  yaw_amplitude_rad: 1.0
  harmonics: 3
  min_frequency_hz: 0.25
  max_frequency_hz: 0.8
estimator:
  type: ekf          # the loop of a real robot: run.mcap then holds the sensors (/ekf/input)
  rate_hz: 1000.0
log_rate_hz: 1000.0
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.002
random_seed: 0
