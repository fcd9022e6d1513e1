# Swing (eq. 21) with the paper's Fig. 3 weights, the angle error weighed in degrees:
# w_p = 1e5 * (180/pi)^2 per rad^2. This is the reading that reproduces the paper's figures
# (docs/model.md §7).
name: paper-deg
task: swing
description: "Fig. 3 weights, angle error in degrees (w_p = 1e5 (180/pi)^2 per rad^2)"
duration: 10.0            # [s]
motor_limit: 300.0        # [N m] (assumed; 4 Hz tracking needs about 230 N m)
weights:
  w_p: 328280635.0011747  # 1e5 * (180/pi)^2 [1/rad^2]
  w_v: 0.0
  w_pn: 1.0e-7
  w_m: 200.0
  w_u: 1.0e-6             # not in the paper: keeps Quu positive definite
swing:
  frequency: 2.0          # [Hz]; the paper runs 0.5, 2 and 4
  amplitude: 0.25         # [rad]
  offset: 0.644           # [rad]
