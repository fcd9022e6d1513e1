# An arm that is not params/model.yaml (docs/model.md §10): inertia +20 %, friction x2, mass
# +10 %, valve time constant +25 %, a PAM 15 % weaker than its fits, 5 mm of laxity and a
# finite tendon stiffness. The simulated arm of the identification and robustness tests
# (plant_bridge `sim_model_file`, tests/identification.rs).
# SI units: m, kg, s, rad, N, N m; pressures in MPa.
dt: 0.004                # sampling time [s] (Table II, 250 Hz)
arm:
  mass: 4.62             # m [kg]: +10 %
  length: 0.4            # l, joint to centre of mass [m] (Table II)
  friction: 0.338        # mu [N m s/rad]: x2
  inertia: 0.9           # I [kg m^2]: +20 %
  gravity: 9.81          # g [m/s^2]
pam:
  p_lower: 0.2           # P_l [MPa] (Sec. II-A)
  p_upper: 0.7           # P_u [MPa]
  fit_lower: {a: 22142.0, b: -13431.0, c: 2031.0}   # f_l at P_l [N] (Table I)
  fit_upper: {a: 5426.0, b: -32110.0, c: 9839.0}    # f_u at P_u [N] (Table I)
  pulley_radius: 0.025   # r [m]: NOT in the paper, assumed
  rest_length: 0.3       # l_pam [m]: NOT in the paper, assumed
  laxity: 0.005          # sigma [m]: 5 mm
  tendon_stiffness: 400000.0 # k [N per unit contraction]
  alpha_min: 0.0         # the fits hold for alpha_min <= alpha <= alpha_max
  alpha_max: 0.25        #   (FESTO data sheet)
  regulator_min: 0.0     # regulator pressure range [MPa] (Fig. 2)
  regulator_max: 0.6
  force_scale: 0.85      # 15 % weaker than the fits
  pressure_offset: 0.0   # eq. 2 at P - pressure_offset [MPa]: identified, 0 = none
valve:
  time_constant: 0.5     # C [s]: +25 %
  discretization: exact  # beta = 1 - exp(-dt/C); `paper_print` = the printed exp(+dt/C)
limits:
  tau_p_max: 50.0        # [N m] (Fig. 6 conditions)
  tau_p_base: 20.0       # [N m]
  theta_max: 1.5707963267948966   # pi/2 [rad]
conventions:
  gravity: restoring                    # -m g l sin(theta); `paper_print` = +m g l sin(theta)
  pam_torque_timing: after_valve_update # velocity row sees tau_p + beta u1; or before_valve_update
