# Wheel motors the co-design chooses from (cmd_drake.design.motors).
#
# K_t: torque constant (N m/A); R: terminal resistance, phase to phase (Ohm);
# stall_torque (N m) at the rated voltage; mass (kg); source: where the numbers
# come from.  Only the first row is the thesis' own data (Table 4.1); the others
# are datasheet values as remembered, NOT re-checked against the current
# catalogues: marked "approximate" -- verify them before building a robot.
# The last row is the thesis' hypothetical "smaller motor" of 3.3.7.
motors:
  - name: maxon EC 45 flat 50 W 24 V (397172)
    K_t: 0.0369
    R: 0.608
    stall_torque: 1.46
    mass: 0.110
    source: "thesis Table 4.1 (K_t, R, stall torque); mass approximate (maxon datasheet, 110 g)"
  - name: maxon EC 45 flat 30 W 24 V (200142)
    K_t: 0.0335
    R: 1.03
    stall_torque: 0.78
    mass: 0.075
    source: "approximate, maxon EC 45 flat datasheet values as remembered"
  - name: maxon EC 32 flat 15 W 24 V (267121)
    K_t: 0.0296
    R: 3.13
    stall_torque: 0.23
    mass: 0.038
    source: "approximate, maxon EC 32 flat datasheet values as remembered"
  - name: maxon EC 60 flat 100 W 24 V (614949)
    K_t: 0.0563
    R: 0.307
    stall_torque: 4.4
    mass: 0.470
    source: "approximate, maxon EC 60 flat datasheet values as remembered"
  - name: maxon EC 90 flat 90 W 24 V (323772)
    K_t: 0.0705
    R: 0.386
    stall_torque: 4.67
    mass: 0.600
    source: "approximate, maxon EC 90 flat datasheet values as remembered"
  - name: iPower GM3506 gimbal motor (hollow shaft)
    K_t: 0.085
    R: 5.6
    stall_torque: 0.36
    mass: 0.068
    source: "approximate, vendor page values as remembered (K_t estimated from K_v)"
  - name: thesis 3.3.7 smaller motor (hypothetical)
    K_t: 0.01
    R: 1.2
    stall_torque: 0.2
    mass: 0.040
    source: "thesis 3.3.7 (K_t, R); stall torque = K_t 24 V / R; mass assumed"
