# The paper's drive (Section 4.2-4.3) flown closed loop through the supervisor by Twist:
# lift off, hover, accelerate to 1.1 m/s, cruise, brake to rest, hover, land (~35 s sim time).
name: paper_closed_loop
description: lift off, hover, 1.1 m/s, cruise, brake, hover, land (through the supervisor)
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
    until: {speed_ge: 1.05}
    timeout: 20
    label: accelerate to 1.1 m/s
  - twist: {linear_x: 1.1, angular_z: 0.0}
    duration: 5.0
    label: cruise
  - twist: {linear_x: 0.0, angular_z: 0.0}
    until: {abs_speed_le: 0.03}
    timeout: 20
    label: brake
  - wait: 3.0
    label: hover
  - land: true
    retry_for: 5
  - wait_until: {mode: IDLE}
    timeout: 30
    label: landed
