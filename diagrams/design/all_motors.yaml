# Co-design over the whole motor table (cmd_drake/design/motors.yaml; all but
# the prototype's motor are approximate datasheet values): roller angles, wheel
# positions, wheel radius and motor for acceleration-set volume, cruise power
# at 0.5 m/s along the wheel axis and yaw authority, inside the prototype's
# wheel span and total mass.
#
#   cmd-drake design optimize diagrams/design/all_motors.yaml --out out/design_all_motors
signs: [1, -1, -1, 1]
weights: {accel_volume: 1.0, cruise_power: 1.0, yaw_authority: 0.5}
cruise_velocity: [0.5, 0.0, 0.0, 0.0]
bounds:
  roller_angle_deg: [5.0, 85.0]
  r_w: [0.025, 0.04]
  max_wheel_span: 0.21
  min_wheel_gap: 0.04
  total_mass: 3.22
current_limit: 5.0
starts: 3
seed: 0
solver: snopt
