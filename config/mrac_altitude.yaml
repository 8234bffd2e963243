# Parameters of the three loop nodes, reproducing the thesis's design.
# '/**/NAME' matches the node in any namespace (e.g. under __ns:=/uav1).
# All values SI and REP-103 ENU (altitude and forces positive up).
/**/plant:
  ros__parameters:
    # scenario: ''           # default: the shipped config/scenarios/thesis.yaml
    rate_hz: 250.0           # used only without a scenario (the scenario's rate wins)
    mass: 1.51               # kg, used only without a scenario
    initial_altitude: 0.0
    substeps: 4
    altitude_noise_std: 0.0
    vertical_speed_noise_std: 0.0
    noise_seed: 0
    thrust_min: 0.0
    thrust_max: 1000.0
    lockstep: false
    lockstep_wait_adaptive: true
    wait_subscribers: 2
    wait_for_recorder: false
    start_delay: 0.0
    clock_period: 0.01
    lockstep_retry: 0.2
    command_timeout: 0.05
    publish_setpoint: true
    exit_at_end: false

/**/baseline:
  ros__parameters:
    controller: thesis       # 'thesis' or 'cascade' (gains cascade.*, see README)
    nominal_mass: 1.51
    k1: [60.4, 21.14]
    baseline_design: poles   # 'poles' or 'gains'
    poles: [-5.0, -10.0, -20.0]
    gains: [468.1, 31.71, 1510.0]
    setpoint: 1.0
    thrust_limits_enabled: true   # false: the thesis's unlimited baseline
    thrust_min: 0.0
    thrust_max: 1000.0
    state_timeout: 0.1
    max_future: 0.5
    state_frame: odom

/**/augmenter:
  ros__parameters:
    adaptation_enabled: true
    on_disable: freeze       # 'freeze' or 'reset'
    gamma: [17000.0, 17000.0, 17000.0, 17000.0, 17000.0]
    initial_weights: [0.0, 0.0, 0.0, 0.0, 0.0]
    nominal_mass: 1.51
    reference_model: thesis  # 'nominal' (with k1: [0.0, 0.0]) on the cascade
    k1: [60.4, 21.14]
    observer_design: gain    # 'gain' (observer_gain) or 'poles' (observer_poles)
    observer_gain: [40.0, -40.0, 1.0, 146.0]
    observer_poles: [-40.0, -160.0]
    lyapunov_q: [1.0, 0.0, 0.0, 1.0]
    state_timeout: 0.1
    max_future: 0.5
    state_frame: odom
    publish_command: false

# The state estimator (bringup --estimator): for a scenario with a state_filter, give it
# the plant's scenario; its rate_hz and state_filter noise then take precedence.
/**/estimator:
  ros__parameters:
    # scenario: ''           # the plant's scenario (its state_filter section)
    rate_hz: 250.0
    altitude_std: 0.005      # m (R)
    acceleration_std: 0.1    # m/s^2 (Q)
    imu_max_age: 0.05
    max_gap: 0.1
    state_frame: odom
