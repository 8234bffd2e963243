# RotorPy's Crazyflie 2.x (30 g, rotors 0 .. 0.575 N, thrust-to-weight 1.95) with a design
# made for it: K1 = m_nom [40, 14] and the robust law told the rotors' range and a 0.1 N
# largest disturbance.  Mass ramp 30 -> 36 g at 5-7 s (a 20 % payload), a 0.03 N downward
# push from 10 s (10 % of the weight).  docs/ROTORPY.md has the results.
duration: 20.0
rate_hz: 250.0
setpoint: [[0.0, 0.3]]
mass: [[0.0, 0.03], [5.0, 0.03], [7.0, 0.036]]
disturbance: [[0.0, 0.0], [10.0, 0.0], [10.0, -0.03]]
model: rotorpy
rotorpy:
  airframe: crazyflie
  start: ground
reference_model: thesis   # the thesis's Ar as accelerations (K1 below)
design:
  nominal_mass: 0.03
  k1: [1.2, 0.42]
  max_disturbance: 0.1
  baseline_poles: [-2.0, -3.0, -30.0]
