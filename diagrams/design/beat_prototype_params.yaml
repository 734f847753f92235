# The design of diagrams/design/beat_prototype.yaml (cmd-drake design optimize ... writes it
# as params.yaml): CmdParameters, usable by --params and as a scenario's plant.
alpha: [0.8691167416815554, -0.8691167421401105, -0.8691167420487024, 0.8691167418578877]
l: [-0.105, -0.065, 0.065, 0.105]
r_w: 0.02829477445295733
r_r: 0.00523096670558875
m_p: 2.64
m_w: 0.13116154835939878
h_p: 0.08537878787878789
I_pbx: 0.0315
I_pby: 0.0534
I_pbz: 0.0271
I_wx: 4.1893536766867404e-05
I_wyz: 9.00056453975667e-05
k_vw: 2.33e-05
k_vr: 0.000101
k_rw: 0.000197
g: 9.81
motor:
  torque_constant: 0.0369
  terminal_resistance: 0.608
  nominal_torque: 0.128
  stall_torque: 1.46
  nominal_current: 3.21
  controller_current_limit: 5.0
  encoder_lines: 2048
  encoder_counts_per_rev: 8192
roller_self_friction: false
pendulum_inertia: com
