# The PAM as the arm measures it (plant bridge, every control period).
std_msgs/Header header
float64 pressure            # measured PAM pressure [MPa]
float64 pressure_command    # the pressure being applied, after the regulator's range [MPa]
float64 force               # wire force from the load cell [N]
float64 torque              # PAM torque at the joint [N m]
float64 contraction         # geometric contraction alpha [-]
