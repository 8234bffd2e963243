"""Scenario model keys: the cascade + state filter experiment, and no adaptation on the ground."""

import dataclasses

from mrac_altitude.core.scenario import parse_scenario, ScenarioError
from mrac_altitude.core.simulation import simulate as simulate_scenario
import numpy as np
import pytest

THESIS = {'duration': 20.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
          'mass': [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]],
          'disturbance': [[0.0, 0.0], [10.0, 0.0], [10.0, -50.0]]}
TAKEOFF = {'duration': 8.0, 'rate_hz': 250.0, 'model': 'nonlinear',
           'setpoint': [[0.0, -0.5], [5.0, -0.5], [5.0, 1.0]],
           'mass': [[0.0, 1.7]], 'disturbance': [[0.0, 0.0]]}


def simulate(scenario, adaptation=None):
    """Simulate with the scenario's adaptation overridden."""
    if adaptation is not None:
        scenario = dataclasses.replace(scenario, adaptation=adaptation)
    return simulate_scenario(scenario)


def deviation(r, t0, t1=np.inf):
    sel = (r.t >= t0) & (r.t < t1)
    return np.max(np.abs(r.x[sel, 0] - r.setpoint_z[sel]))


def test_mrac_cancels_mass_change_and_step_on_the_cascade_with_state_filter():
    sc = parse_scenario(dict(THESIS, baseline='cascade', state_filter={}))
    assert sc.models.reference_model == 'nominal'
    off = simulate(sc, adaptation=False)
    on = simulate(sc, adaptation=True)
    # Mass ramp 1.51 -> 1.90 kg at 5-7 s: 335 mm sag with the PX4 gains alone, 15 mm with MRAC.
    assert deviation(off, 5.0, 10.0) > 0.3
    assert deviation(on, 5.0, 10.0) < 0.02
    # 50 N step: beyond the cascade's integrator (|I| <= g), it falls away (35 m);
    # with MRAC the peak is 242 mm and it is back within 1 cm at the end.
    assert deviation(off, 10.0) > 5.0
    assert deviation(on, 10.0) < 0.3
    assert abs(on.x[-1, 0] - on.setpoint_z[-1]) < 0.01
    # The estimate converges to the true matched uncertainty.
    assert on.matched_uncertainty[-1] == pytest.approx(on.true_matched_uncertainty[-1], abs=0.5)
    # The controllers saw the filter's estimate, not the true state.
    assert not np.array_equal(on.x_measured, on.x)


def test_the_thesis_reference_model_on_the_cascade_misses_the_setpoint():
    sc = parse_scenario(dict(THESIS, baseline='cascade', reference_model='thesis'))
    on = simulate(sc, adaptation=True)
    assert abs(on.x[-1, 0] - on.setpoint_z[-1]) > 0.3          # why 'nominal' is the default


@pytest.mark.parametrize('baseline', ['cascade', 'thesis'])
def test_weights_do_not_change_on_the_ground_and_takeoff_is_smooth(baseline):
    sc = parse_scenario(dict(TAKEOFF, baseline=baseline))
    on = simulate(sc, adaptation=True)
    off = simulate(sc, adaptation=False)
    ground = on.t < 5.0
    assert on.landed[ground].all()
    assert np.array_equal(on.weights[ground], np.zeros((int(ground.sum()), 5)))
    assert np.all(on.x[:, 0] <= 0.0)
    takeoff = (on.t >= 5.0) & (on.t < 8.0)
    assert not on.landed[on.t >= 6.0].any()
    peak_on = -on.thrust_applied[takeoff].min()
    peak_off = -off.thrust_applied[takeoff].min()
    assert peak_on <= peak_off * 1.01
    assert -on.x[-1, 0] > 0.5                                   # it took off


def test_without_the_land_detector_the_weights_wind_up_on_the_ground():
    sc = parse_scenario(dict(TAKEOFF, baseline='cascade', land_detector=False))
    on = simulate(sc, adaptation=True)
    i5 = np.searchsorted(on.t, 5.0)
    assert np.abs(on.weights[i5 - 1]).max() > 0.5      # 1.06 measured (law milestone 1)


def test_linear_default_is_unchanged_by_the_new_keys():
    plain = simulate(parse_scenario(THESIS))
    explicit = simulate(parse_scenario(dict(THESIS, model='linear', baseline='thesis',
                                            land_detector=False, reference_model='thesis')))
    assert np.array_equal(plain.x, explicit.x)
    assert not plain.landed.any()


@pytest.mark.parametrize('change, key', [
    ({'model': 'quadratic'}, 'model'),
    ({'baseline': 'pid'}, 'baseline'),
    ({'reference_model': 'x'}, 'reference_model'),
    ({'vehicle': {'rotor_time_constant': -1.0}}, 'vehicle.rotor_time_constant'),
    ({'vehicle': [1]}, 'vehicle'),
    ({'state_filter': {'altitude_std': 0.0}}, 'state_filter.altitude_std'),
    ({'cascade': {'gain': 1.0}}, 'cascade: unknown key'),
    ({'land_detector': {'trigger_time': 'soon'}}, 'land_detector.trigger_time'),
])
def test_bad_model_keys_name_the_key(change, key):
    with pytest.raises(ScenarioError, match=key):
        parse_scenario(dict(THESIS, **change))
