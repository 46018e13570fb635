# Height sensors off: each of the four biased by up to +-3 mm and the noise up to 5x the
# prototype's 0.1 mm, drawn at random, on the paper's closed-loop drive.  30 samples x 2 seeds.
name: sensor_bias_noise
description: paper_closed_loop with random per-sensor bias (+-3 mm) and noise (0-0.5 mm)
scenario: paper_closed_loop
seeds: 2
vary:
  random:
    samples: 30
    seed: 21
    params:
      fault.sensor_bias_m[0]: {uniform: [-0.003, 0.003]}
      fault.sensor_bias_m[1]: {uniform: [-0.003, 0.003]}
      fault.sensor_bias_m[2]: {uniform: [-0.003, 0.003]}
      fault.sensor_bias_m[3]: {uniform: [-0.003, 0.003]}
      sensor.noise_std_m: {uniform: [0.0, 0.0005]}
pass:
  touchdown_sink_m_s: {le: 0.1}
  touchdown_speed_m_s: {abs_le: 0.1}
  overshoot_pct: {le: 5.0}
  time_to_speed_s: {le: 5.0}
  faults_reported: {le: 0}
  completed: {ge: 1}
