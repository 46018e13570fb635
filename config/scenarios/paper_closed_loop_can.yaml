# The paper's closed-loop drive (paper_closed_loop) flown with CAN in the loop: the supervisor's
# commands go through motor_driver to four emulated VESCs on a virtual bus (the firmware's speed
# PID behind its set-point ramp, pmeds_ros/vesc_firmware.py), and physics_sim turns each wheel
# at the speed their STATUS reports.  Real time only (docs/lockstep.md, "CAN in the loop"):
# fly it with --real-time-factor 1.  The controllers' ramp is the car's
# vesc.s_pid_ramp_erpms_s (under /** in the prototype's config), which the supervisor plans
# within too; for another ramp, e.g.
#   scenario paper_closed_loop_can --bringup-arg config:=my_ramp.yaml
name: paper_closed_loop_can
description: paper_closed_loop through motor_driver, CAN and emulated VESCs (real time)
bringup: {can_in_the_loop: true, interface: virtual, channel: pmeds_loop,
          emulate_controllers: true}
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
