# Thesis Fig 5.1: the partially feedback linearised CMD (5.1.4) driven by a
# 0.25 Hz unit square wave in each of w = (dvx, ddphi, ddtheta_p): vx, dphi and
# dtheta_p become triangles; vy, which the PFL does not control, grows without bound.
name: pfl_square_wave
description: the PFL feedback with a square wave in each of w (Fig 5.1)
duration: 10.0
controller:
  type: pfl            # continuous: evaluated at every integrator stage
reference:
  type: square_wave    # w_i = amplitude * sign(cos(2 pi f t)) in slots 0-2
  frequency_hz: 0.25
  amplitude: 1.0
log_rate_hz: 500.0
simulator:
  integration_scheme: runge_kutta3
  use_error_control: false
  max_step_size: 0.002   # the switching times are multiples of the step
