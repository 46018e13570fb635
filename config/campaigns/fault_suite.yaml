# The fault suite's motor and sensor faults (test/faults, docs/faults.md), each set at a
# random instant of a 0.5 m/s drive (config/scenarios/fault_drive.yaml flies on through the
# FAULT): does the car always land gently and stop?  9 cases x 5 seeds = 45 flights.
name: fault_suite
description: fault_drive with motor and sensor faults at random instants of lift-off, hover or drive
scenario: fault_drive
seeds: 5
faults:
  - name: none
  - name: motor LF coasting
    events: [{at: {uniform: [8, 22]}, set: {fault.motor_failed: [left_front]}}]
  - name: motor LR coasting
    events: [{at: {uniform: [8, 22]}, set: {fault.motor_failed: [left_rear]}}]
  - name: motor RR capped at half speed
    events: [{at: {uniform: [8, 22]}, set: {fault.motor_cap_rpm: [0.0, 0.0, 0.0, 1750.0]}}]
  - name: sensor LF dead
    events: [{at: {uniform: [2, 22]}, set: {fault.sensor_dead: [left_front]}}]
  - name: sensor RF stuck
    events: [{at: {uniform: [2, 22]}, set: {fault.sensor_stuck: [right_front]}}]
  - name: sensor LR 2 mm bias
    events: [{at: {uniform: [2, 22]}, set: {fault.sensor_bias_m: [0.0, 0.0, 0.002, 0.0]}}]
  - name: two sensors dead
    events: [{at: {uniform: [2, 22]}, set: {fault.sensor_dead: [left_front, right_rear]}}]
  - name: noise x10
    events: [{at: {uniform: [2, 22]}, set: {fault.sensor_noise_factor: [10.0, 10.0, 10.0, 10.0]}}]
pass:
  touchdown_sink_m_s: {le: 0.1}        # docs/faults.md: a controlled landing
  touchdown_speed_m_s: {abs_le: 0.1}
  max_speed_m_s: {le: 0.8}             # no runaway after a motor fault
  completed: {ge: 1}                   # landed and cleared to IDLE
