# Signed speed of each of the four electrodynamic wheels, rpm.
# Positive by the right-hand rule about base_link +y: positive rpm moves the wheel's bottom
# surface backward and pushes the car forward. In hover the front wheels are negative and the
# rear positive. Wheel order everywhere: left_front, right_front, left_rear, right_rear.
std_msgs/Header header
float64 left_front
float64 right_front
float64 left_rear
float64 right_rear
