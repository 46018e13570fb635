# Air gaps and chassis attitude estimated from the height sensors.
# Air gap = distance from a wheel's lowest magnet surface to the plate, metres.
std_msgs/Header header
float64 left_front
float64 right_front
float64 left_rear
float64 right_rear
# Chassis: heave is the gap at the centre of base_link (m); angles REP-103 (rad, rad/s).
float64 heave
float64 heave_rate
float64 pitch
float64 pitch_rate
float64 roll
float64 roll_rate
# False when the estimate cannot be trusted (two or more sensors lost, or not yet converged).
bool valid
# Number of height sensors that contributed to this estimate (0-4).
uint8 sensors_used
