# State of the supervisor: mode, targets and active faults.
uint8 IDLE=0
uint8 LIFTOFF=1
uint8 HOVER=2
uint8 DRIVE=3
uint8 LANDING=4
uint8 FAULT=5
uint8 ESTOP=6

std_msgs/Header header
uint8 mode
string mode_name
# Target forward speed after rate limiting (m/s) and measured forward speed (m/s).
float64 target_speed
float64 measured_speed
# Target yaw rate after rate limiting (rad/s, positive turns left).
float64 target_yaw_rate
string[] faults
# Targets the car cannot reach and the supervisor does not chase (not faults), e.g.
# "speed limited by thrust while turning".
string[] limits
