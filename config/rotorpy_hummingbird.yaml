# Parameters of the baseline and augmenter nodes for config/scenarios/rotorpy_hummingbird.yaml
# (the plant reads the scenario): its design (m_nom 0.5 kg, K1 = m_nom [40, 14] with the
# thesis's reference model) and RotorPy's rotor range, as the plant logs them.  ENU, SI.
#   ros2 run mrac_altitude bringup --params-file config/rotorpy_hummingbird.yaml \
#       --scenario config/scenarios/rotorpy_hummingbird.yaml --exit-at-end
/**/baseline:
  ros__parameters:
    nominal_mass: 0.5
    k1: [20.0, 7.0]
    thrust_limits_enabled: true
    thrust_min: 0.0
    thrust_max: 50.13
/**/augmenter:
  ros__parameters:
    nominal_mass: 0.5
    k1: [20.0, 7.0]
    reference_model: thesis
    max_disturbance: 10.0
    thrust_min: 0.0
    thrust_max: 50.13
