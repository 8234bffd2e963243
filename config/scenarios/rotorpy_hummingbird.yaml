# RotorPy's AscTec Hummingbird (0.5 kg, rotors 0 .. 50.1 N) with a design made for it:
# K1 = m_nom [40, 14] (the thesis's reference model as accelerations) and the robust law
# told the rotors' range and a 10 N largest disturbance.  Mass ramp 0.5 -> 0.65 kg at
# 5-7 s, a 2 N downward push from 10 s.  docs/ROTORPY.md has the results.
duration: 20.0
rate_hz: 250.0
setpoint: [[0.0, 1.0]]
mass: [[0.0, 0.5], [5.0, 0.5], [7.0, 0.65]]
disturbance: [[0.0, 0.0], [10.0, 0.0], [10.0, -2.0]]
model: rotorpy
rotorpy:
  airframe: hummingbird
  start: ground
reference_model: thesis   # the thesis's Ar as accelerations (K1 below)
design:
  nominal_mass: 0.5
  k1: [20.0, 7.0]
  max_disturbance: 10.0
