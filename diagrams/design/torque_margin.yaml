# Co-design over the whole motor table with the closed-loop torque margin
# (cmd_drake/design/margin.py, README "Design analysis"): SNOPT's multistart
# chooses roller angles, wheel positions and wheel radius per motor for
# acceleration-set volume, cruise power and yaw authority (as all_motors.yaml);
# then each motor's design tracks the flat-output plan of margin_track.yaml
# (TVLQR, unsaturated demand) and keeps
#   margin = min over time of (tau_max - max_i |tau_i|) / tau_max;
# designs under min_margin are dropped, the rest re-ranked by
#   cost - torque_margin weight * (margin - the prototype's margin).
#
#   cmd-drake design optimize diagrams/design/torque_margin.yaml --out out/design_torque_margin
signs: [1, -1, -1, 1]
weights: {accel_volume: 1.0, cruise_power: 1.0, yaw_authority: 0.5, torque_margin: 2.0}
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
torque_margin:
  scenarios: [margin_track.yaml]   # relative to this file
  seeds: [0]                       # the true state: the runs are deterministic
  min_margin: 0.25                 # keep a quarter of the motor's torque in reserve
  max_rms_position_error_m: 0.05   # a run tracking worse counts as failed
