# The fault campaign's flight: lift off, hover, drive at 0.5 m/s for 12 s, stop, land.  It
# flies on through a FAULT (abort_on: []): the supervisor's own controlled landing is what a
# fault case judges, then `land` clears the FAULT (retried until the landing is done).
name: fault_drive
description: lift off, 0.5 m/s for 12 s, stop, land; flies on through a FAULT
abort_on: []
steps:
  - wait_until: {mode: IDLE}
    timeout: 30
    label: supervisor ready
  - levitate: true
    retry_for: 15
  - wait_until: {mode: [HOVER, FAULT]}
    timeout: 25
  - wait: 2.0
    label: hover
  - twist: {linear_x: 0.5, angular_z: 0.0}
    duration: 12.0
    label: drive 0.5 m/s
  - twist: {linear_x: 0.0, angular_z: 0.0}
    until: {abs_speed_le: 0.03}
    timeout: 20
    label: stop
  - wait: 2.0
    label: settle
  - land: true
    retry_for: 20
  - wait_until: {mode: IDLE}
    timeout: 30
    label: landed
