# Swing-up (eqs. 22, 23) with the paper's Fig. 6 weights: 0 -> 180 deg in 5 s, ending at rest,
# motor limited to 10 N m, the PAM usable only below theta_max = 90 deg.
name: paper-swing-up
task: swing_up
description: "Fig. 6: 0 -> pi in 5 s, w_p = 1e5, w_v = 1e3, w_pn = 10, w_m = 300"
duration: 5.0             # [s]
motor_limit: 10.0         # [N m]
weights:
  w_p: 1.0e5              # terminal angle error [1/rad^2]
  w_v: 1.0e3              # terminal velocity error [s^2/rad^2]
  w_pn: 10.0
  w_m: 300.0
  w_u: 1.0e-6             # not in the paper: keeps Quu positive definite
  w_d: 1.0e3              # penalty on theta < 0 (not given in the paper)
swing_up:
  target_angle: 3.141592653589793   # pi [rad]
  target_velocity: 0.0
