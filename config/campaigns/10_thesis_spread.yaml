# The campaign behind docs/CAMPAIGNS.md: the thesis scenario (20 s at 250 Hz, 1 m
# setpoint, mass change at 5-7 s, step disturbance) under realistic spreads:
# mass 1.2 to 2.2 kg before and after the change, disturbance steps of 0 to 60 N
# (down) at 8 to 14 s, sensor noise up to 4x the figures used in the README
# (5 mm altitude, 0.02 m/s vertical speed), and both baselines (the thesis's and
# the PX4-style cascade).  Answer delays run in 11_delays.yaml.
#   campaign config/campaigns/10_thesis_spread.yaml --out campaign_out
base:
  duration: 20.0
  rate_hz: 250.0
  setpoint: [[0.0, 1.0]]
  mass: [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]]
  disturbance: [[0.0, 0.0], [10.0, 0.0], [10.0, -50.0]]
  noise: {altitude_std: 0.005, vertical_speed_std: 0.02}
  baseline: thesis
runs: 10000
seed: 2026
tolerance: 0.05          # m
metrics_start: 3.0       # s: after the 1 m take-off step
batch_size: 250
distributions:
  mass[0][1],mass[1][1]: {uniform: [1.2, 2.2]}
  mass[2][1]: {uniform: [1.2, 2.2]}
  disturbance[1][0],disturbance[2][0]: {uniform: [8.0, 14.0]}
  disturbance[2][1]: {uniform: [-60.0, 0.0]}
  noise.altitude_std: {uniform: [0.0, 0.02]}
  noise.vertical_speed_std: {uniform: [0.0, 0.08]}
  baseline: {choice: [thesis, cascade]}
