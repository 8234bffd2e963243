"""Scenario schema: the shipped thesis scenario, profiles and every error path."""

from pathlib import Path

from hypothesis import given, settings, strategies as st
from mrac_altitude.core.scenario import (Faults, load_scenario, Noise, parse_scenario, Profile,
                                         ScenarioError)
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
GOOD = {'duration': 2.0, 'rate_hz': 100.0, 'setpoint': [[0.0, 1.0]],
        'mass': [[0.0, 1.5]], 'disturbance': [[0.0, 0.0]]}


def test_shipped_thesis_scenario_is_exactly_the_documented_one():
    sc = load_scenario(ROOT / 'config' / 'scenarios' / 'thesis.yaml')
    assert (sc.duration, sc.rate_hz, sc.adaptation, sc.gamma) == (20.0, 250.0, True, None)
    assert sc.setpoint.to_list() == [[0.0, 1.0]]
    assert sc.mass.to_list() == [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]]
    assert sc.disturbance.to_list() == [[0.0, 0.0], [10.0, 0.0], [10.0, -50.0]]
    assert sc.num_samples == 5001


def test_profile_interpolates_holds_and_steps():
    p = Profile([1.0, 3.0, 3.0, 5.0], [0.0, 2.0, 10.0, 10.0])
    assert p(0.0) == 0.0            # held before the first breakpoint
    assert p(2.0) == pytest.approx(1.0)
    assert p(2.999999) == pytest.approx(2.0, abs=1e-5)
    assert p(3.0) == 10.0           # from the step time on, the later value holds
    assert p(9.0) == 10.0           # held after the last
    assert list(p.step_times()) == [3.0]
    np.testing.assert_allclose(p(np.array([0.0, 2.0, 3.0, 9.0])), [0.0, 1.0, 10.0, 10.0])


@pytest.mark.parametrize('change, key', [
    ({'colour': 'red'}, 'colour'),
    ({'duration': 0.0}, 'duration'),
    ({'duration': -1.0}, 'duration'),
    ({'duration': 'long'}, 'duration'),
    ({'rate_hz': 0.0}, 'rate_hz'),
    ({'mass': [[0.0, 0.0]]}, 'mass'),
    ({'mass': [[0.0, -1.5]]}, 'mass'),
    ({'mass': [[1.0, 1.5], [0.5, 1.6]]}, 'mass: times must be sorted'),
    ({'setpoint': [[0.0, 1.0, 2.0]]}, r'setpoint\[0\]'),
    ({'setpoint': [1.0]}, r'setpoint\[0\]'),
    ({'setpoint': []}, 'setpoint'),
    ({'disturbance': [[0.0, float('nan')]]}, 'disturbance'),
    ({'disturbance': [[1.0, 0.0], [1.0, 1.0], [1.0, 2.0]]}, 'disturbance: at most two'),
    ({'adaptation': 'yes'}, 'adaptation'),
    ({'gamma': [1.0, 2.0]}, 'gamma'),
    ({'gamma': [1.0, 2.0, 3.0, 4.0, -5.0]}, 'gamma'),
    ({'noise': 0.01}, 'noise: must be a mapping'),
    ({'noise': None}, 'noise: must be a mapping'),
    ({'noise': {'altitude_sd': 0.01}}, r'noise\.altitude_sd: unknown key'),
    ({'noise': {'altitude_std': -0.01}}, r'noise\.altitude_std'),
    ({'noise': {'vertical_speed_std': 'x'}}, r'noise\.vertical_speed_std'),
    ({'noise': {'seed': 1.5}}, r'noise\.seed'),
    ({'noise': {'seed': -1}}, r'noise\.seed'),
    ({'noise': {'seed': True}}, r'noise\.seed'),
    ({'thrust_limits': [10.0]}, 'thrust_limits'),
    ({'thrust_limits': [-1.0, 10.0]}, r'thrust_limits\[0\]'),
    ({'thrust_limits': [0.0, float('inf')]}, r'thrust_limits\[1\]'),
    ({'thrust_limits': [20.0, 10.0]}, 'thrust_limits: min must be below max'),
    ({'thrust_limits': [0.0, 2.0e5]}, r'thrust_limits\[1\]'),
    ({'faults': []}, 'faults: must be a mapping'),
    ({'faults': {'delay': 0.01}}, r'faults\.delay: unknown key'),
    ({'faults': {'adaptive_delay': -0.004}}, r'faults\.adaptive_delay'),
    ({'faults': {'baseline_delay': 11.0}}, r'faults\.baseline_delay'),
    ({'faults': {'adaptive_drop': 1.5}}, r'faults\.adaptive_drop'),
    ({'faults': {'adaptive_drop': float('nan')}}, r'faults\.adaptive_drop'),
    ({'faults': {'seed': 'seven'}}, r'faults\.seed'),
])
def test_bad_scenarios_name_the_key(change, key):
    with pytest.raises(ScenarioError, match=key):
        parse_scenario(dict(GOOD, **change))


def test_missing_key_and_non_mapping():
    data = dict(GOOD)
    del data['mass']
    with pytest.raises(ScenarioError, match='missing key.*mass'):
        parse_scenario(data)
    with pytest.raises(ScenarioError, match='mapping'):
        parse_scenario([1, 2])


def test_bad_yaml_and_missing_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('duration: [1, 2\n')
    with pytest.raises(ScenarioError, match='not valid YAML'):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match='cannot be read'):
        load_scenario(tmp_path / 'absent.yaml')


def test_noise_thrust_limits_and_faults_parse_with_defaults_for_missing_sub_keys():
    sc = parse_scenario(dict(GOOD, noise={'altitude_std': 0.005, 'seed': 3},
                             thrust_limits=[0, 40.0],
                             faults={'adaptive_delay': 0.008, 'adaptive_drop': 0.1}))
    assert sc.noise == Noise(altitude_std=0.005, vertical_speed_std=0.0, seed=3)
    assert sc.thrust_limits == (0.0, 40.0)
    assert sc.faults == Faults(adaptive_delay=0.008, baseline_delay=0.0, adaptive_drop=0.1)
    assert sc.faults.active
    plain = parse_scenario(GOOD)
    assert (plain.noise, plain.thrust_limits, plain.faults) == (None, None, Faults())
    assert not plain.faults.active


NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 10 ** 12),
                    st.booleans(), st.text(max_size=3), st.none())
SECTION_KEYS = ('altitude_std', 'vertical_speed_std', 'seed', 'adaptive_delay',
                'baseline_delay', 'adaptive_drop', 'delay', 'x')


@settings(max_examples=300, deadline=None)
@given(key=st.sampled_from(('noise', 'faults', 'thrust_limits')),
       value=st.one_of(NUMBERS, st.lists(NUMBERS, max_size=3),
                       st.dictionaries(st.sampled_from(SECTION_KEYS), NUMBERS, max_size=4)))
def test_generated_sections_are_accepted_or_refused_naming_the_key(key, value):
    try:
        sc = parse_scenario(dict(GOOD, **{key: value}))
    except ScenarioError as exc:
        assert str(exc).startswith(key), str(exc)
        return
    section = getattr(sc, key)
    values = (list(section) if key == 'thrust_limits'
              else [getattr(section, f) for f in section.__dataclass_fields__])
    assert all(np.isfinite(v) and v >= 0 for v in values)
