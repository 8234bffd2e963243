"""The plant node's parameters, declared with their descriptors."""

from rclpy.parameter import Parameter

from .params import declare, default_scenario_path
from ..core.answers import DEFAULT_ANSWER_LIMIT, DEFAULT_COMMAND_TIMEOUT
from ..core.plant import DEFAULT_THRUST_LIMITS, SensorNoise
from ..core.scenario import MAX_THRUST_N


def declare_plant(node) -> None:
    """Declare every parameter of the plant node (descriptions, ranges, read-only)."""
    declare(node, 'scenario', default_scenario_path(),
            "Scenario YAML (mass, disturbance, setpoint, rate); '' flies without one "
            '(constant mass, no disturbance, setpoint from the topic)', read_only=True)
    declare(node, 'rate_hz', 250.0, 'Sample rate (Hz) when no scenario is given; a '
            "scenario's rate_hz takes precedence", read_only=True,
            float_range=(1.0, 5000.0))
    declare(node, 'mass', 1.51, 'Vehicle mass (kg) when no scenario is given',
            read_only=True, float_range=(0.01, 1000.0))
    declare(node, 'initial_altitude', 0.0, 'Altitude (m, up) at t = 0; model: nonlinear '
            'starts landed at 0 and refuses another value', read_only=True,
            float_range=(-1.0e4, 1.0e4))
    declare(node, 'substeps', 4, 'RK4 substeps per sample', read_only=True,
            int_range=(1, 1000))
    declare(node, 'altitude_noise_std', 0.0, "Altitude sensor noise std (m); a scenario's "
            'noise takes precedence (and is shown here)', float_range=(0.0, 10.0))
    declare(node, 'vertical_speed_noise_std', 0.0, 'Vertical speed noise std (m/s); a '
            "scenario's noise takes precedence (and is shown here)",
            float_range=(0.0, 10.0))
    declare(node, 'noise_seed', 0, "Seed of the sensor noise; a scenario's noise.seed "
            'takes precedence', read_only=True, int_range=(0, 2 ** 31 - 1))
    declare(node, 'thrust_min', DEFAULT_THRUST_LIMITS[0], 'Lowest total thrust the '
            "vehicle makes (N, up); a scenario's thrust_limits take precedence; "
            "model: nonlinear: the rotors' range instead",
            read_only=True, float_range=(0.0, MAX_THRUST_N))
    declare(node, 'thrust_max', DEFAULT_THRUST_LIMITS[1], 'Highest total thrust the '
            "vehicle makes (N, up); a scenario's thrust_limits take precedence; "
            "model: nonlinear: the rotors' range instead",
            read_only=True, float_range=(0.0, MAX_THRUST_N))
    declare(node, 'thrust_answer_limit', DEFAULT_ANSWER_LIMIT, 'Thrust answers with '
            '|force| beyond this (N) are rejected and counted, like NaN',
            float_range=(1.0, 1.0e9))
    declare(node, 'lockstep', False, "Publish /clock and wait for each sample's thrust "
            'answers before stepping', read_only=True)
    declare(node, 'lockstep_wait_adaptive', True,
            'Wait for thrust/adaptive too (in lockstep every sample, in real time the '
            'first one); false: fly the baseline alone',
            read_only=True)
    declare(node, 'wait_subscribers', 2, 'Start flying once state has this many '
            'subscribers (2: baseline and augmenter; 3 with a recorder; 0: at once)',
            read_only=True, int_range=(0, 100))
    declare(node, 'wait_for_recorder', False, 'Also wait until a recorder reports on '
            'recorder/ready that every topic it records has a publisher', read_only=True)
    declare(node, 'recorder_timeout', 10.0, 'Wait at most this long (s, wall time) for '
            'a recorder found on the graph to report recorder/ready before the first '
            'sample (wait_for_recorder: wait without limit)', read_only=True,
            float_range=(0.0, 3600.0))
    declare(node, 'start_delay', 0.0, 'Wait this long (s, wall time) after the '
            'subscribers are there before the first sample, e.g. for a recorder to '
            'discover every publisher', read_only=True, float_range=(0.0, 60.0))
    declare(node, 'clock_period', 0.01, 'In lockstep, publish /clock at most this often '
            "(s of simulated time; 0: every sample), like a simulator's clock rate",
            read_only=True, float_range=(0.0, 1.0))
    declare(node, 'lockstep_retry', 0.2, 'In lockstep, republish a sample whose answers '
            'have not come after this long (s, wall time)', float_range=(0.01, 10.0))
    declare(node, 'command_timeout', DEFAULT_COMMAND_TIMEOUT, 'If the newest applicable '
            'pair of answers is for a sample older than this (s), the newest u_b is held '
            "and the last pair's u_a held, whole over 2.5 s of newer u_b, then faded "
            'out over 1 s (core/answers.py); both are reported', float_range=(0.0, 10.0))
    declare(node, 'publish_setpoint', True,
            "Publish the scenario's setpoint on altitude_setpoint (at the first sample "
            'and whenever it changes)')
    declare(node, 'exit_at_end', False,
            'Shut the node down after the last sample of the scenario', read_only=True)
    declare(node, 'diagnostics_period', 1.0, 'Period of /diagnostics (s)',
            read_only=True, float_range=(0.05, 60.0))


def plant_sensor_noise(node, scenario) -> SensorNoise:
    """
    Return the state's measurement noise: the scenario's ``noise``, else the parameters.

    The scenario's values are shown on the (live) noise parameters.
    """
    noise = scenario.noise if scenario is not None else None
    if noise is None:
        p = node.get_parameter
        return SensorNoise(p('altitude_noise_std').value, p('vertical_speed_noise_std').value,
                           p('noise_seed').value)
    node.set_parameters([Parameter('altitude_noise_std', value=noise.altitude_std),
                         Parameter('vertical_speed_noise_std', value=noise.vertical_speed_std)])
    return SensorNoise(noise.altitude_std, noise.vertical_speed_std, noise.seed)
