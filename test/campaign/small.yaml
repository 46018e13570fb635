# The campaign tests' campaign: 24 short flights (test/e2e/agree.yaml, about 4.5 s of sim each).
name: small
scenario: ../e2e/agree.yaml
seeds: [0, 1]
vary:
  grid:
    car.mass_kg: [8.5, 9.2, 9.9]
    working_rpm: [3300, 3500]
faults:
  - name: none
  - name: front left sensor dead
    events:
      - at: {uniform: [1.0, 2.0]}
        set: {fault.sensor_dead: [left_front]}
pass:
  max_gap_mm: {ge: 7.0}
  faults_reported: {le: 0}
  completed: {ge: 1}
