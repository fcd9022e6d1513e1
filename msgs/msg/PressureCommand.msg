# The pressure converter's command to the PAM regulator (/pe_arm/pam/pressure_command).
std_msgs/Header header      # stamp = the joint state this command answers
uint64 plan_id              # the plan being executed; 0 = none (safe command: vented)
float64 pressure            # commanded pressure [MPa], inside the regulator range
float64 feedforward         # eq. (6) part [MPa]
float64 correction          # PI part [MPa]
float64 desired_torque      # the planned PAM torque [N m]
bool saturated              # the sum was clamped to the regulator range
