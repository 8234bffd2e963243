# The thesis's simulation scenario (section 4.1), in REP-103 ENU (altitude and
# forces positive up).  1 m altitude setpoint from t = 0; a 50 N step
# disturbance pushing down at t = 10 s.  The thesis shows its uncertain mass only
# as a figure (Fig. 4.1) without numbers, so the ramp from 1.51 kg to 1.90 kg
# between t = 5 s and 7 s is ours.
duration: 20.0          # s
rate_hz: 250.0          # controller sample rate
setpoint: [[0.0, 1.0]]  # [t in s, altitude in m]
mass: [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]]           # [t, kg]
disturbance: [[0.0, 0.0], [10.0, 0.0], [10.0, -50.0]]   # [t, N, + up]
adaptation: true        # optional, default true
reference_model: thesis # the thesis's Ar (a spring towards z = 0); default: nominal
