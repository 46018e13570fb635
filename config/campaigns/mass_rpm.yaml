# Does the supervisor still fly the paper's closed-loop drive (lift off, hover, 1.1 m/s,
# cruise, brake, land) with the car 20 % lighter or heavier and a working rpm of 3000-4000?
# 25 flights: `campaign mass_rpm` (about half a minute on two cores).
name: mass_rpm
description: paper_closed_loop at car mass 7.36-11.04 kg (+-20 %) x working rpm 3000-4000
scenario: paper_closed_loop
config: prototype.yaml
seeds: [0]
vary:
  grid:
    car.mass_kg: {from: 7.36, to: 11.04, num: 5}
    working_rpm: {from: 3000, to: 4000, num: 5}
pass:
  touchdown_sink_m_s: {le: 0.1}        # a gentle landing (the fault suite's bound)
  touchdown_speed_m_s: {abs_le: 0.1}   # landed standing, not sliding
  overshoot_pct: {le: 5.0}             # the supervisor issue's step-response goals
  time_to_speed_s: {le: 5.0}
  faults_reported: {le: 0}
  completed: {ge: 1}
