"""
model: rotorpy: RotorPy's multirotor behind the package's plant interface.

The weight follows the mass profile and the external force acts (hover
balances), the delivered thrust lags the command, the designed Hummingbird
and Crazyflie cancel the mass ramp and the push in ``simulate`` (short,
time-compressed versions of the shipped scenarios), wind and sensors are
seeded, campaigns fly it through the scalar path, and bad input is refused
naming the key.
"""

import copy
import dataclasses
from pathlib import Path

from mrac_altitude.core.campaign import run_task
from mrac_altitude.core.design import GRAVITY
from mrac_altitude.core.frames import force_up_to_ned
from mrac_altitude.core.models import make_scenario_plant, plant_step
from mrac_altitude.core.scenario import parse_scenario, ScenarioError
from mrac_altitude.core.simulation import simulate
from mrac_altitude.core.yamlload import read_yaml
from mrac_altitude.tools import simulate as simulate_tool
import numpy as np
import pytest

SCENARIOS = Path(__file__).resolve().parents[2] / 'config' / 'scenarios'


def short(name: str, **changes) -> dict:
    """Return a shipped scenario compressed in time: ramp at 4-5 s, push at 7 s, 9 s long."""
    data = read_yaml(SCENARIOS / name)
    m0, m1 = data['mass'][0][1], data['mass'][-1][1]
    push = data['disturbance'][-1][1]
    data.update(duration=9.0, mass=[[0.0, m0], [4.0, m0], [5.0, m1]],
                disturbance=[[0.0, 0.0], [7.0, 0.0], [7.0, push]])
    data.update(changes)
    return data


def peaks(result, setpoint: float) -> tuple:
    """Largest |altitude - setpoint| (m) over the ramp (4-7 s) and after the push (7 s on)."""
    error = np.abs(-result.x[:, 0] - setpoint)
    return (error[(result.t >= 4.0) & (result.t < 7.0)].max(), error[result.t >= 7.0].max())


def hover(airframe: str, mass: float, force_up: float = 0.0, **rotorpy) -> dict:
    return {'duration': 1.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
            'mass': [[0.0, mass]], 'disturbance': [[0.0, force_up]], 'model': 'rotorpy',
            'rotorpy': {'airframe': airframe, 'start': 'hover', **rotorpy}}


@pytest.mark.parametrize('force_up', [0.0, 1.5, -1.5])
def test_weight_follows_the_mass_and_the_external_force_acts(force_up):
    # 0.8 kg on the 0.5 kg Hummingbird (RotorPy caches 0.5 kg x g in __init__): the
    # thrust m g - d holds it still only if the weight and the force are the scenario's.
    sc = parse_scenario(hover('hummingbird', 0.8, force_up))
    plant = make_scenario_plant(sc.models, sc.mass, sc.disturbance)
    assert plant.x[0] == pytest.approx(-1.0) and plant.x[1] == 0.0
    hold = force_up_to_ned(0.8 * GRAVITY - force_up)
    for _ in range(100):
        plant_step(plant, hold, 0.0, 0.004)
    assert abs(plant.x[1]) < 1e-6 and abs(plant.x[0] + 1.0) < 1e-6
    # 0.1 N less: it sinks at 0.1 / 0.8 m/s^2 (the rotors take tau_m = 5 ms to follow),
    # a little slower through RotorPy's rotor drag (k_z omega v, 0.6 N s/m at hover).
    for _ in range(50):
        plant_step(plant, hold + 0.1, 0.0, 0.004)
    free = 0.1 / 0.8 * (0.2 - 0.005)
    assert 0.9 * free < plant.x[1] < free


def test_delivered_thrust_lags_the_command_and_settles_on_it():
    sc = parse_scenario(hover('crazyflie', 0.03))           # tau_m = 72 ms
    plant = make_scenario_plant(sc.models, sc.mass, sc.disturbance)
    weight = 0.03 * GRAVITY
    delivered = -plant_step(plant, force_up_to_ned(weight + 0.1), 0.0, 0.004)
    assert weight < delivered < weight + 0.1 * 0.004 / 0.072      # lagging
    for _ in range(200):
        delivered = -plant_step(plant, force_up_to_ned(weight + 0.1), 0.0, 0.004)
    assert delivered == pytest.approx(weight + 0.1, rel=1e-3)


def test_hover_start_rotor_speed_must_be_within_the_rotors_range():
    # the Crazyflie (0.575 N at most) cannot hover 0.07 kg
    with pytest.raises(ScenarioError, match=r'rotorpy\.start: hover at 0\.07 kg needs'):
        parse_scenario(hover('crazyflie', 0.07))


@pytest.mark.parametrize('name, setpoint', [('rotorpy_hummingbird.yaml', 1.0),
                                            ('rotorpy_crazyflie.yaml', 0.3)])
def test_designed_airframes_cancel_the_mass_ramp_and_the_push(name, setpoint):
    on = simulate(parse_scenario(short(name)))
    off = simulate(parse_scenario(short(name, adaptation=False)))
    ramp_on, push_on = peaks(on, setpoint)
    ramp_off, push_off = peaks(off, setpoint)
    assert ramp_on <= 0.2 * ramp_off
    # The Crazyflie's rotors lag by tau_m = 72 ms: a step push moves it by about
    # a tau^2 / 2 before any thrust answers (2.6 mm at 1 m/s^2), which bounds its ratio.
    assert push_on <= (0.2 if 'hummingbird' in name else 0.3) * push_off
    lo, hi = parse_scenario(short(name)).models.rotorpy.thrust_min_up, \
        parse_scenario(short(name)).models.rotorpy.thrust_max_up
    assert lo <= (-on.thrust_applied).min() and (-on.thrust_applied).max() <= hi
    assert abs(-on.x[-1, 0] - setpoint) < 1e-3


def test_wind_and_sensors_are_seeded_and_leave_numpy_alone():
    base = hover('hummingbird', 0.5, 0.0, wind={'dryden': {'sigma': [1.0, 1.0, 1.0],
                                                           'seed': 3}},
                 sensors={'seed': 5, 'mocap': {}})
    base.update(duration=0.4)
    np.random.seed(11)
    before = np.random.get_state()[1].copy()
    first = simulate(parse_scenario(base))
    assert np.array_equal(np.random.get_state()[1], before)
    again = simulate(parse_scenario(base))
    np.testing.assert_array_equal(first.x, again.x)
    np.testing.assert_array_equal(first.x_measured, again.x_measured)
    # the controllers see the motion capture, not the true state
    noise = first.x_measured[:, 0] - first.x[:, 0]
    assert 1e-4 < np.std(noise) < 0.05
    other = copy.deepcopy(base)
    other['rotorpy']['wind']['dryden']['seed'] = 4
    assert not np.array_equal(simulate(parse_scenario(other)).x, first.x)


def test_constant_wind_drags_through_rotorpy():
    calm = simulate(parse_scenario(dict(hover('hummingbird', 0.5), duration=0.4)))
    windy = simulate(parse_scenario(dict(hover(
        'hummingbird', 0.5, 0.0, wind={'constant': [0.0, 0.0, -5.0]}), duration=0.4)))
    assert np.max(np.abs(windy.x[:, 0] - calm.x[:, 0])) > 1e-4   # 5 m/s downdraught


def test_campaign_flies_rotorpy_draws_through_the_scalar_path():
    data = dict(hover('hummingbird', 0.5), duration=0.5, design={'nominal_mass': 0.5,
                                                                 'k1': [20.0, 7.0]},
                reference_model='thesis')
    rows = run_task([(0, 1, data)], metrics_start=0.0)
    assert [r['adaptation'] for r in rows] == [1, 0]
    scalar = simulate(parse_scenario(data))
    assert rows[0]['final_error'] == pytest.approx(abs(-scalar.x[-1, 0] - 1.0), abs=1e-12)


@pytest.mark.parametrize('rotorpy, key', [
    ({'airframe': 'blimp'}, 'rotorpy.airframe'),
    ({'propellers': 4}, 'rotorpy.propellers'),
    ({'params': {'k_eta': -1.0}}, 'rotorpy.params.k_eta'),
    ({'params': {'mass': 1.0}}, 'rotorpy.params.mass'),
    ({'params': {'warp': 1.0}}, 'rotorpy.params.warp'),
    ({'params': {'rotor_speed_min': 2000.0}}, 'rotorpy.params.rotor_speed_min'),
    ({'wind': {'constant': [0.0, 0.0, 500.0]}}, r'rotorpy.wind.constant\[2\]'),
    ({'wind': {'dryden': {'sigma': [1.0, -1.0, 1.0]}}}, r'rotorpy.wind.dryden.sigma\[1\]'),
    ({'sensors': {'mocap': {'pos_noise_density': -1.0}}},
     'rotorpy.sensors.mocap.pos_noise_density'),
    ({'integrator': {'method': 'euler'}}, 'rotorpy.integrator.method'),
])
def test_bad_rotorpy_input_exits_2_naming_the_key_and_writes_nothing(tmp_path, capsys,
                                                                     rotorpy, key):
    import yaml
    data = hover('hummingbird', 0.5)
    data['rotorpy'] = {**data['rotorpy'], **rotorpy}
    scenario = tmp_path / 'bad.yaml'
    scenario.write_text(yaml.safe_dump(data))
    out = tmp_path / 'out.csv'
    assert simulate_tool.main([str(scenario), '--csv', str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'Traceback' not in err
    assert __import__('re').search(key, err), err
    assert not out.exists()


def test_rotorpy_key_needs_model_rotorpy():
    data = dict(hover('hummingbird', 0.5), model='nonlinear')
    with pytest.raises(ScenarioError, match='rotorpy: only with model: rotorpy'):
        parse_scenario(data)


def test_scenario_round_trips_through_to_dict():
    sc = parse_scenario(read_yaml(SCENARIOS / 'rotorpy_crazyflie.yaml'))
    data = dict(read_yaml(SCENARIOS / 'rotorpy_crazyflie.yaml'))
    data.update(sc.models.to_dict())
    again = parse_scenario(data)
    assert again.models == sc.models
    assert dataclasses.replace(again.models.rotorpy) == sc.models.rotorpy


def test_imu_and_mocap_through_the_state_filter_keep_hover_thrust_quiet():
    # RotorPy's IMU feeds the state filter's accelerometer, its motion capture the
    # altitude: the controllers see the estimate; adaptation adds little thrust noise.
    data = dict(hover('hummingbird', 0.5, 0.0, sensors={'seed': 1, 'imu': {}, 'mocap': {}}),
                duration=2.0, state_filter={}, design={'nominal_mass': 0.5, 'k1': [20.0, 7.0]},
                reference_model='thesis')
    on = simulate(parse_scenario(data))
    off = simulate(parse_scenario(dict(data, adaptation=False)))
    assert 1e-4 < np.std(on.x_measured[:, 0] - on.x[:, 0]) < 0.003
    hover_on = np.std(on.thrust_applied[on.t >= 1.0])
    hover_off = np.std(off.thrust_applied[off.t >= 1.0])
    assert hover_on <= 1.5 * hover_off
    raw = simulate(parse_scenario({k: v for k, v in data.items() if k != 'state_filter'}))
    assert hover_on < 0.2 * np.std(raw.thrust_applied[raw.t >= 1.0])
