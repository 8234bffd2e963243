"""Scenario schema: the shipped thesis scenario, profiles and every error path."""

from pathlib import Path

from mrac_altitude.core.scenario import load_scenario, parse_scenario, Profile, ScenarioError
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
