# The motor/LQR stabilizer's command to the motor driver (/pe_arm/motor/torque_command).
uint8 MODE_SAFE=0           # no plan: zero torque
uint8 MODE_PLAN=1           # planned torque + iLQG feedback
uint8 MODE_LQR=2            # (planned torque +) LQR about the upright

std_msgs/Header header      # stamp = the joint state this command answers
uint64 plan_id              # the plan being executed; 0 = none
float64 torque              # commanded motor torque [N m], inside the motor limit
float64 feedforward         # planned motor torque [N m]
float64 feedback            # feedback part (iLQG gains or LQR) [N m]
uint8 mode
bool saturated              # clamped to the motor limit
