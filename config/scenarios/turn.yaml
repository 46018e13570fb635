# A turn at 0.5 m/s with 0.5 rad/s, then a turn on the spot, through the supervisor.
name: turn
description: turn at 0.5 m/s and 0.5 rad/s, then a turn on the spot at 0.5 rad/s
steps:
  - wait_until: {mode: IDLE}
    timeout: 30
    label: supervisor ready
  - levitate: true
    retry_for: 15             # refused until the gap estimate and odometry are fresh
  - wait_until: {mode: HOVER}
    timeout: 25
  - twist: {linear_x: 0.5, angular_z: 0.0}
    until: {speed_ge: 0.45}
    timeout: 15
    label: speed up to 0.5 m/s
  - twist: {linear_x: 0.5, angular_z: 0.5}
    duration: 8.0
    label: turn at 0.5 m/s, 0.5 rad/s
  - twist: {linear_x: 0.0, angular_z: 0.0}
    until: {abs_speed_le: 0.03}
    timeout: 15
    label: brake
  - twist: {linear_x: 0.0, angular_z: 0.5}
    duration: 6.0
    label: turn on the spot
  - twist: {linear_x: 0.0, angular_z: 0.0}
    duration: 3.0
    label: stop turning
  - land: true
    retry_for: 5
  - wait_until: {mode: IDLE}
    timeout: 30
    label: landed
