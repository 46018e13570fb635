# Acceleration and uniform speed (paper 4.2), open loop: the physics core's schedule
# (pmeds_ros/paper/schedules.py) straight to wheel_rpm/command, without the supervisor;
# then the wheels ramp down to rest so the car lands.
name: paper_4_2
description: "Acceleration and uniform speed (paper 4.2), open loop"
bringup: {supervisor: false}
steps:
  - rpm: {schedule: '4.2'}
  - rpm: {to: [0.0, 0.0, 0.0, 0.0], duration: 8.0}
    label: ramp down and land
  - wait: 2.0
    label: at rest
