# A short flight for the in-process/graph agreement test (about 4 s of sim time): lift off,
# a sensor bias set mid-lift-off (a scenario fault), land while still rising, settle.
name: agree
description: lift off, bias a sensor at 2 s, land at 3 s, settle
faults:
  - at: 2.0
    set: {fault.sensor_bias_m: [0.0, 0.002, 0.0, 0.0]}
steps:
  - wait_until: {mode: IDLE}
    timeout: 30
  - levitate: true
    retry_for: 15
  - wait: 3.0
  - land: true
    retry_for: 5
  - wait: 1.0
