# Swing (eq. 21) with the paper's Fig. 3 weights as printed, the angle in radians. With these
# weights the motor is too expensive and the optimizer gives up tracking at 2 and 4 Hz
# (docs/model.md §7).
name: paper-rad
task: swing
description: "Fig. 3 weights as printed, angle error in radians (w_p = 1e5 per rad^2)"
duration: 10.0            # [s]
motor_limit: 300.0        # [N m] (assumed; 4 Hz tracking needs about 230 N m)
weights:
  w_p: 1.0e5               # as printed, per rad^2
  w_v: 0.0
  w_pn: 1.0e-7
  w_m: 200.0
  w_u: 1.0e-6             # not in the paper: keeps Quu positive definite
swing:
  frequency: 2.0          # [Hz]; the paper runs 0.5, 2 and 4
  amplitude: 0.25         # [rad]
  offset: 0.644           # [rad]
