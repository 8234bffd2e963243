"""The estimator's ROS-free runtime: pairing, rejections, and the plant -> estimator loop."""

import math

from mrac_altitude.core.answers import AnswerRule
from mrac_altitude.core.augmenter import DEFAULT_GAMMA, MracObaAugmenter
from mrac_altitude.core.design import GRAVITY
from mrac_altitude.core.frames import (acceleration_ned_to_specific_force_up,
                                       altitude_to_ned_z, force_up_to_ned, ned_to_force_up,
                                       ned_w_to_vertical_speed, ned_z_to_altitude,
                                       state_enu_to_ned)
from mrac_altitude.core.models import (baseline_limits, make_baseline, ModelOptions,
                                       scenario_robust, SensorChain)
from mrac_altitude.core.plant import SensorNoise
from mrac_altitude.core.runtime.estimator import (config_from_scenario, EstimatorConfig,
                                                  EstimatorRuntime)
from mrac_altitude.core.runtime.plant import (Interval, PlantRuntime, Sample,
                                              scenario_key_notes, scenario_plant, StartWait)
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import LoopConfig, simulate
from mrac_altitude.core.state_filter import StateFilter, StateFilterParams
from mrac_altitude.core.units import NS_PER_S
import numpy as np
import pytest

MS = 1_000_000
CONFIG = EstimatorConfig(0.005, 0.1, 250.0)
FILTERED = {'duration': 1.0, 'rate_hz': 250.0, 'reference_model': 'thesis',
            'setpoint': [[0.0, 1.0]],
            'mass': [[0.0, 1.51], [0.3, 1.51], [0.6, 1.8]],
            'disturbance': [[0.0, 0.0], [0.5, 0.0], [0.5, -5.0]],
            'noise': {'altitude_std': 0.002, 'seed': 3},
            'state_filter': {'acceleration_std': 0.2, 'seed': 5}}


class Log:
    """A logger that keeps its warnings."""

    def __init__(self):
        self.lines = []

    def info(self, text, **kwargs):
        pass

    def warn(self, text, **kwargs):
        self.lines.append(text)


def test_the_specific_force_convention_is_plus_g_at_rest_and_zero_in_free_fall():
    assert acceleration_ned_to_specific_force_up(0.0) == GRAVITY
    assert acceleration_ned_to_specific_force_up(GRAVITY) == 0.0      # falling at g (NED down)


def test_each_altitude_sample_is_filtered_with_its_imu_sample_as_the_state_filter():
    runtime = EstimatorRuntime(CONFIG)
    reference = StateFilter(StateFilterParams(0.005, 0.1), 0.004)
    rng = np.random.default_rng(1)
    for k in range(50):
        t_ns = NS_PER_S + 4 * MS * k
        altitude, accel_up = float(rng.normal(1.0, 0.01)), float(rng.normal(0.0, 0.5))
        assert runtime.offer_altitude(t_ns, altitude) == []          # waits for its IMU
        (est,) = runtime.offer_imu(t_ns, accel_up + GRAVITY)
        z, w = reference.step(altitude_to_ned_z(altitude), -accel_up)
        assert est.t_ns == t_ns and not est.repeat
        assert est.altitude == pytest.approx(ned_z_to_altitude(z), abs=1e-12)
        assert est.vertical_speed == pytest.approx(ned_w_to_vertical_speed(w), abs=1e-12)
    assert runtime.tally.counters['estimates'] == 50
    var_z, var_w = est.variances
    assert 0.0 < var_z < 0.005 ** 2 and var_w > 0.0


def test_the_imu_may_come_first_and_faster_the_newest_at_or_before_the_altitude_is_used():
    runtime = EstimatorRuntime(CONFIG)
    assert runtime.offer_imu(NS_PER_S, GRAVITY) == []
    (first,) = runtime.offer_altitude(NS_PER_S, 2.0)
    assert (first.altitude, first.vertical_speed) == (2.0, 0.0)    # the filter starts at z_m
    for t in (1, 2, 3):
        runtime.offer_imu(NS_PER_S + t * MS, GRAVITY + 1.0)        # 1 kHz, 1 m/s^2 up
    assert runtime.offer_altitude(NS_PER_S + 4 * MS, 2.0) == []    # its IMU sample not in yet
    (est,) = runtime.offer_imu(NS_PER_S + 5 * MS, GRAVITY + 1.0)
    assert est.t_ns == NS_PER_S + 4 * MS and est.vertical_speed > 0.0


def test_bad_messages_are_rejected_never_filtered_and_a_republished_sample_repeats():
    log = Log()
    runtime = EstimatorRuntime(CONFIG, log=log)
    runtime.offer_imu(NS_PER_S, GRAVITY)
    (first,) = runtime.offer_altitude(NS_PER_S, 1.0)
    assert runtime.offer_imu(NS_PER_S + 4 * MS, math.nan) == []
    assert runtime.offer_altitude(NS_PER_S + 4 * MS, math.inf) == []
    assert runtime.offer_altitude(0, 1.0) == []
    assert runtime.offer_imu(NS_PER_S - MS, GRAVITY) == []                  # out of order
    assert runtime.offer_altitude(NS_PER_S - 4 * MS, 1.0) == []             # out of order
    (again,) = runtime.offer_altitude(NS_PER_S, 1.0)                         # republished
    assert again.repeat and again._replace(repeat=False) == first
    counts = runtime.tally.counters
    assert (counts['rejected_imu'], counts['rejected_altitude'], counts['repeats']) == (2, 3, 1)
    assert 'out of order' in runtime.tally.values['last_rejection']
    assert any('non-finite specific force' in line for line in log.lines)
    assert runtime.tally.counters['estimates'] == 1 and runtime.last == first


def test_a_stale_imu_rejects_the_altitude_and_a_gap_restarts_the_filter():
    runtime = EstimatorRuntime(CONFIG._replace(imu_max_age=0.01, max_gap=0.1))
    runtime.offer_imu(NS_PER_S, GRAVITY)
    runtime.offer_altitude(NS_PER_S, 1.0)
    runtime.offer_altitude(NS_PER_S + 40 * MS, 1.1)
    assert runtime.offer_imu(NS_PER_S + 41 * MS, GRAVITY) == []   # newest before: 40 ms old
    assert 'no IMU sample within imu_max_age' in runtime.tally.values['last_rejection']
    runtime.offer_imu(NS_PER_S + 300 * MS, GRAVITY)
    (est,) = runtime.offer_altitude(NS_PER_S + 300 * MS, 1.5)
    assert (est.altitude, est.vertical_speed) == (1.5, 0.0)      # restarted at z_m
    assert runtime.tally.counters['restarts'] == 1


def test_a_live_noise_change_redesigns_the_gain_and_keeps_the_estimate():
    runtime = EstimatorRuntime(CONFIG)
    runtime.offer_imu(NS_PER_S, GRAVITY)
    runtime.offer_altitude(NS_PER_S, 1.0)
    gain = runtime.filter.gain.copy()
    runtime.set_noise(0.05, 0.1)
    assert runtime.filter.gain[0] < gain[0] and runtime.filter.started
    assert runtime.filter.x[0] == -1.0


def test_a_scenarios_state_filter_and_rate_take_precedence():
    sc = parse_scenario(dict(FILTERED, rate_hz=100.0))
    config = config_from_scenario(CONFIG, sc)
    assert (config.altitude_std, config.acceleration_std, config.rate_hz) == (0.005, 0.2, 100.0)
    plain = parse_scenario({k: v for k, v in FILTERED.items() if k != 'state_filter'})
    assert config_from_scenario(CONFIG._replace(rate_hz=50.0), plain) == CONFIG
    refusals, notes = scenario_key_notes(sc)
    assert refusals == [] and any('estimator' in n for n in notes)


def test_the_sensor_half_of_the_chain_plus_the_estimator_is_the_whole_chain():
    options = ModelOptions(state_filter=StateFilterParams(seed=2))
    whole, half = SensorChain(options, 0.004, 10), SensorChain(options, 0.004, 10)
    runtime = EstimatorRuntime(CONFIG)
    rng = np.random.default_rng(0)
    for k in range(25):                         # past num_samples: a longer draw
        x = rng.normal(size=2)
        y = whole.observe(x, x + 0.01)
        t_ns = NS_PER_S + 4 * MS * k
        runtime.offer_altitude(t_ns, ned_z_to_altitude(x[0] + 0.01))
        (est,) = runtime.offer_imu(t_ns, acceleration_ned_to_specific_force_up(half.sense(x)))
        assert state_enu_to_ned(est.altitude, est.vertical_speed) == pytest.approx(y,
                                                                                   abs=1e-12)


class Graph:
    """Every subscriber is there."""

    def state_subscribers(self):
        return 'state', 2

    def unmatched(self):
        return []

    def recorder_on_graph(self):
        return False


ROTORPY_SENSORS = {'duration': 0.6, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
                   'mass': [[0.0, 0.5]], 'disturbance': [[0.0, 0.0], [0.3, 0.0], [0.3, -2.0]],
                   'model': 'rotorpy', 'state_filter': {}, 'reference_model': 'thesis',
                   'rotorpy': {'airframe': 'hummingbird', 'start': 'hover',
                               'sensors': {'imu': {}, 'mocap': {}}},
                   'design': {'nominal_mass': 0.5, 'k1': [20.0, 7.0]}}


@pytest.mark.parametrize('data', [FILTERED, ROTORPY_SENSORS], ids=['modelled', 'rotorpy'])
def test_lockstep_plant_estimator_and_controllers_in_one_process_equal_simulate(data):
    """The DDS loop's arithmetic without DDS: PlantRuntime -> EstimatorRuntime -> controllers."""
    if data is ROTORPY_SENSORS:
        pytest.importorskip('rotorpy')
    sc = parse_scenario(data)
    offline = simulate(sc)
    loop, design, models = LoopConfig(), sc.models.design(), sc.models
    rate, plant, disturbance, _ = scenario_plant(sc, 250.0, 1.51, (0.0, 1000.0), 0.0,
                                                 loop.substeps)
    noise = (SensorNoise() if sc.noise is None else
             SensorNoise(sc.noise.altitude_std, sc.noise.vertical_speed_std, sc.noise.seed))
    runtime = PlantRuntime(plant, noise, AnswerRule(sc.faults, loop.command_timeout), rate,
                           True, StartWait(Graph(), 2, False, 0.0, 0.0), sc, disturbance,
                           exit_at_end=True)
    estimator = EstimatorRuntime(config_from_scenario(CONFIG, sc))
    baseline = make_baseline(models, design, *baseline_limits(models, sc.thrust_limits))
    augmenter = MracObaAugmenter(design, gamma=DEFAULT_GAMMA,
                                 robust=scenario_robust(models, design, sc.thrust_limits))
    seen, applied = [], []
    items = runtime.watchdog()
    last_total = None
    while items:
        sample = items[-1]
        if not isinstance(sample, Sample):
            break
        applied += [i.thrust_up for i in items if isinstance(i, Interval)]
        assert sample.specific_force is not None            # sensors, not the state
        estimator.offer_altitude(sample.t_ns, sample.altitude)
        (est,) = estimator.offer_imu(sample.t_ns, sample.specific_force)
        y = state_enu_to_ned(est.altitude, est.vertical_speed)
        seen.append(y)
        t = (sample.t_ns - runtime.t0_ns) / NS_PER_S
        u_b = baseline.step(y, altitude_to_ned_z(sc.setpoint(t)), runtime.dt)
        out = augmenter.step(y, u_b, runtime.dt, thrust_applied_ned=last_total)
        runtime.published(sample)
        runtime.offer('thrust_baseline', sample.t_ns, ned_to_force_up(u_b))
        items = runtime.offer('thrust_adaptive', sample.t_ns,
                              ned_to_force_up(out.thrust_adaptive))
        if items and isinstance(items[0], Interval):
            last_total = force_up_to_ned(items[0].thrust_up)
    assert len(seen) == len(offline.t)
    assert np.max(np.abs(np.array(seen) - offline.x_measured)) < 1e-9
    assert np.max(np.abs(np.array(seen) - offline.x)) > 1e-4          # filtered, not true
    np.testing.assert_allclose(applied, ned_to_force_up(offline.thrust_applied[:-1]),
                               atol=1e-9)
