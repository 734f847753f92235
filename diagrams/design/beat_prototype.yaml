# The largest acceleration set the prototype's motor allows inside the
# prototype's bounds (wheel span 0.21 m, total mass 3.22 kg) while cruising at
# 0.5 m/s along the wheel axis for no more power than the prototype and with at
# least its yaw authority (epsilon constraints, `limits`: ratios to the
# prototype's values).  The result, simulated on the EKF:
# diagrams/design/optimized_balance_ekf.yaml (README "Design analysis").
#
#   cmd-drake design optimize diagrams/design/beat_prototype.yaml --out out/design_beat_prototype
signs: [1, -1, -1, 1]
weights: {accel_volume: 1.0, cruise_power: 0.0, yaw_authority: 0.0}
limits: {cruise_power: 1.0, yaw_authority: 1.0}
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
