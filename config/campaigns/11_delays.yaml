# Answer delays (the `faults` keys) on the thesis scenario: u_a and u_b late by up
# to 12 ms, with the spreads of 10_thesis_spread.yaml.  100 draws (from when faults
# ran in the scalar simulator; core.batch runs them now).
base:
  duration: 20.0
  rate_hz: 250.0
  setpoint: [[0.0, 1.0]]
  mass: [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]]
  disturbance: [[0.0, 0.0], [10.0, 0.0], [10.0, -50.0]]
  noise: {altitude_std: 0.005, vertical_speed_std: 0.02}
  faults: {adaptive_delay: 0.0, baseline_delay: 0.0}
runs: 100
seed: 2027
tolerance: 0.05
metrics_start: 3.0
batch_size: 10
distributions:
  mass[0][1],mass[1][1]: {uniform: [1.2, 2.2]}
  mass[2][1]: {uniform: [1.2, 2.2]}
  disturbance[2][1]: {uniform: [-60.0, 0.0]}
  noise.altitude_std: {uniform: [0.0, 0.02]}
  faults.adaptive_delay: {uniform: [0.0, 0.012]}
  faults.baseline_delay: {uniform: [0.0, 0.012]}
  baseline: {choice: [thesis, cascade]}
