# Quick campaign (well under a minute on 2 cores): the thesis scenario shortened to
# 12 s at 250 Hz, mass and 50 N-class step drawn, 100 draws x (adaptation on, off).
#   campaign config/campaigns/01_quick.yaml --out /tmp/quick
base:
  duration: 12.0
  rate_hz: 250.0
  setpoint: [[0.0, 1.0]]
  mass: [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]]
  disturbance: [[0.0, 0.0], [9.0, 0.0], [9.0, -50.0]]
  reference_model: thesis
runs: 100
seed: 1
tolerance: 0.02          # m
metrics_start: 3.0       # s
batch_size: 50
distributions:
  mass[2][1]: {uniform: [1.2, 2.2]}
  disturbance[2][1]: {uniform: [-60.0, 0.0]}
