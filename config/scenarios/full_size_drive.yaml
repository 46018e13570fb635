# The full-size car (config/full_size.yaml, paper Table 2) through the whole graph: lift off,
# hover, drive at 10 m/s, land (the landing brakes to rest first).  About 40 s of sim time.
#   scenario full_size_drive --bringup-arg config:=full_size.yaml
name: full_size_drive
description: full-size car - lift off, hover, 10 m/s, land
steps:
  - wait_until: {mode: IDLE}
    timeout: 30
    label: supervisor ready
  - levitate: true
    retry_for: 15             # refused until the gap estimate and odometry are fresh
  - wait_until: {mode: HOVER}
    timeout: 25
  - wait: 1.0
    label: hover
  - twist: {linear_x: 10.0, angular_z: 0.0}
    until: {speed_ge: 9.9}
    timeout: 30
    label: accelerate to 10 m/s
  - twist: {linear_x: 10.0, angular_z: 0.0}
    duration: 2.0
    label: cruise
  - land: true
    retry_for: 5
  - wait_until: {mode: IDLE}
    timeout: 45
    label: braked and landed
