# The supervisor's step responses, through the whole graph: lift off, hover, a Twist step to
# 1.1 m/s, a step back to 0, 0.5 m/s with 0.5 rad/s of yaw, stop, land.  Fixed durations, so
# that a bag's cmd_vel marks each step (bench/lockstep_runs.py measures the figures).
name: step_and_turn
description: lift off, step to 1.1 m/s, step to 0, 0.5 m/s at 0.5 rad/s, land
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
  - twist: {linear_x: 1.1, angular_z: 0.0}
    duration: 8.0
    label: step to 1.1 m/s
  - twist: {linear_x: 0.0, angular_z: 0.0}
    duration: 8.0
    label: step to 0
  - twist: {linear_x: 0.5, angular_z: 0.5}
    duration: 8.0
    label: 0.5 m/s at 0.5 rad/s
  - twist: {linear_x: 0.0, angular_z: 0.0}
    until: {abs_speed_le: 0.03}
    timeout: 15
    label: stop
  - land: true
    retry_for: 5
  - wait_until: {mode: IDLE}
    timeout: 30
    label: landed
