# Co-design with the prototype's motor (maxon EC 45 flat, Table 4.1) inside the
# prototype's bounds (wheel span 0.21 m, total mass 3.22 kg): roller angles,
# wheel positions and wheel radius for acceleration-set volume and the power to
# cruise at 0.5 m/s along the wheel axis, equally weighted (log-normalised by
# the prototype's values), and the Pareto front of the two.
#
#   cmd-drake design optimize diagrams/design/prototype_motor.yaml --out out/design_prototype_motor
signs: [1, -1, -1, 1]
weights: {accel_volume: 1.0, cruise_power: 1.0, yaw_authority: 0.0}
cruise_velocity: [0.5, 0.0, 0.0, 0.0]
bounds:
  roller_angle_deg: [5.0, 85.0]
  r_w: [0.025, 0.04]
  max_wheel_span: 0.21
  min_wheel_gap: 0.04
  total_mass: 3.22
current_limit: 5.0
motors: ["maxon EC 45 flat 50 W 24 V (397172)"]
starts: 4
seed: 0
solver: snopt
pareto: {objectives: [accel_volume, cruise_power], points: 7}
