# A planned PE hybrid trajectory and its feedback law, as the pe_hybrid planner publishes it
# on /pe_arm/planner/trajectory (reliable, transient local).
# Step k holds at t_k = header.stamp + k dt; every array has N entries (feedback_gains 6 N).
std_msgs/Header header      # stamp = execution start; zero = not to be executed
uint64 plan_id              # the id the PlanTrajectory reply names
float64 dt                  # sampling time [s]
float64[] t                 # t_k = k dt [s]
float64[] theta             # planned joint angle [rad]
float64[] theta_dot         # planned joint velocity [rad/s]
float64[] tau_pam           # planned PAM torque state tau_p [N m]
float64[] u_pam             # valve step u1 [N m]; the PAM torque target is tau_pam + u_pam
float64[] tau_motor         # planned motor torque [N m]
float64[] theta_ref         # reference angle [rad]
float64[] theta_dot_ref     # reference velocity [rad/s]
float64[] feedback_gains    # L_k, 2x3 row-major per step: [du1; dtau_m] = L_k [dtheta; dtheta_dot; dtau_p]
uint32 tracking_start       # steps [0, tracking_start) are the lead-in
uint32 tracking_end         # steps [tracking_end, N) are the controlled end (N: none)
float64 gentle_motor_limit  # |tau_m| limit in the lead-in and the end [N m]; 0 = none
bool hold_at_end            # after step N-1 the controllers keep holding its state
