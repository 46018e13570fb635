# Driving at the thrust limit (issue 17), as a teleop user tried it: 0.5 m/s, then 0.5 m/s
# with 1 rad/s of yaw (outside the speed x yaw-rate envelope: the supervisor cuts the speed
# to what the thrust holds and reports "speed limited by thrust while turning"), then stop.
# The stop must never speed the car up and must end within 6.5 s.
name: turn_then_stop
description: lift off, 0.5 m/s, 0.5 m/s at 1 rad/s, stop, land
steps:
  - wait_until: {mode: IDLE}
    timeout: 30
    label: supervisor ready
  - levitate: true
    retry_for: 15             # refused until the gap estimate and odometry are fresh
  - wait_until: {mode: HOVER}
    timeout: 25
  - wait: 2.0
    label: hover
  - twist: {linear_x: 0.5, angular_z: 0.0}
    duration: 5.0
    label: forward 0.5 m/s
  - twist: {linear_x: 0.5, angular_z: 1.0}
    duration: 6.0
    label: forward and left
  - twist: {linear_x: 0.0, angular_z: 0.0}
    duration: 8.0
    label: stop
  - land: true
    retry_for: 5
  - wait_until: {mode: IDLE}
    timeout: 30
    label: landed
