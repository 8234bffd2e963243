"""The design from a vehicle's numbers (core.vehicle_design), flown on scaled vehicles."""

from mrac_altitude.core.augmenter import effective_margin
from mrac_altitude.core.design import (make_design, THESIS_K1, THESIS_OBSERVER_GAIN)
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.core.vehicle_design import (design_vehicle, parse_vehicle_spec, SpecError)
from mrac_altitude.core.vehicle_flights import fly_design, VEHICLE_SPECS
import numpy as np
import pytest

THESIS_SPEC = {'nominal_mass': 1.51, 'mass_range': [1.057, 3.02], 'thrust_range': [0.0, 1000.0],
               'max_disturbance': 60.0, 'rate_hz': 250.0}


def test_the_thesis_vehicle_spec_gives_the_thesis_design_exactly():
    result = design_vehicle(parse_vehicle_spec(THESIS_SPEC))
    thesis = make_design()
    assert result.reference_model == 'thesis'
    assert tuple(result.design.k1) == THESIS_K1
    np.testing.assert_array_equal(result.design.L, np.array(THESIS_OBSERVER_GAIN))
    np.testing.assert_array_equal(result.design.P, thesis.P)
    np.testing.assert_array_equal(result.design.Kt, thesis.Kt)
    assert result.gamma == 1.7e4
    report = result.report()
    for text in ('delay margin', 'baseline alone', 'setpoints the thrust range allows',
                 'thrust noise', 'reference model: thesis:'):
        assert text in report


def test_a_setpoint_range_the_thesis_model_cannot_fly_chooses_the_nominal_model():
    spec = dict(THESIS_SPEC, thrust_range=[0.6, 79.35], setpoint_range=[0.5, 20.0],
                mass_range=[1.4, 1.9], max_disturbance=10.0)
    result = design_vehicle(parse_vehicle_spec(spec))
    assert result.reference_model == 'nominal'
    assert list(result.design.k1) == [0.0, 0.0]
    assert 'holds only' in dict(result.choices)['reference model']
    forced = design_vehicle(parse_vehicle_spec(dict(spec, setpoint_range=[1.0, 1.0],
                                                    reference_model='thesis')))
    assert forced.reference_model == 'thesis'


@pytest.mark.parametrize('change, key', [
    ({'mass_range': [1.6, 2.0]}, 'mass_range'),
    ({'thrust_range': [0.0, 10.0]}, 'thrust_range'),
    ({'rate_hz': 10.0}, 'rate_hz'),
    ({'nominal_mass': float('nan')}, 'nominal_mass'),
    ({'max_disturbance': float('inf')}, 'max_disturbance'),
    ({'noise': {'altitude_std': -1.0}}, 'noise.altitude_std'),
    ({'setpoint_range': [1.0, 30.0], 'reference_model': 'thesis',
      'thrust_range': [0.0, 100.0]}, 'setpoint_range'),
])
def test_bad_specs_are_refused_naming_the_key(change, key):
    with pytest.raises(SpecError) as err:
        design_vehicle(parse_vehicle_spec(dict(THESIS_SPEC, **change)))
    assert str(err.value).startswith(f'{key}:')
    assert '\n' not in str(err.value)


def test_nonlinear_thesis_vehicle_flies_every_setpoint_no_worse_than_its_baseline():
    spec = dict(VEHICLE_SPECS["thesis's 1.51 kg, T/W 5.4"])
    result = design_vehicle(parse_vehicle_spec(spec))
    lo, hi = result.spec.thrust_range
    # 0.5 m, a 3 m/s climb to 20 m and descent to 2 m, the mass ramp, then a 2 m climb.
    # (A 19.5 m step saturates the rotors; the augmenter then cancels the drag that
    # brakes the baseline alone, and the climb overshoots: docs/YOUR_VEHICLE.md.)
    flight = dict(result.scenario(), duration=30.0,
                  setpoint=[[0.0, 0.5], [3.0, 0.5], [9.5, 20.0], [13.0, 20.0], [19.0, 2.0],
                            [24.0, 2.0], [24.5, 4.0]],
                  mass=[[0.0, 1.51], [20.0, 1.51], [22.0, 1.51 * 1.3]],
                  disturbance=[[0.0, 0.0]])
    runs = {on: simulate(parse_scenario(dict(flight, adaptation=on))) for on in (False, True)}
    for window in ((2.0, 3.0), (12.0, 13.0), (23.0, 24.0), (29.0, 30.0)):
        errors = {}
        for on, run in runs.items():
            inside = (run.t >= window[0]) & (run.t < window[1])
            errors[on] = np.max(np.abs(run.x[inside, 0] - run.setpoint_z[inside]))
        assert errors[True] <= errors[False] + 1e-3, (window, errors)
    on = runs[True]
    airborne = on.t > 0.5
    assert np.all(-on.thrust_baseline[airborne] <= hi + 1e-9)
    assert np.all(-on.thrust_baseline[airborne] >= lo - 1e-9)
    assert np.max(np.abs(on.thrust_adaptive)) <= hi - lo


@pytest.mark.parametrize('name', ['0.03 kg, T/W 1.9', '6 kg, T/W 1.8'])
def test_designed_vehicle_flies_the_ramp_and_the_push_better_with_adaptation(name):
    spec = parse_vehicle_spec(dict(VEHICLE_SPECS[name], latency=1 / 250.0))
    result = design_vehicle(spec)
    assert min(m.adaptive for m in result.margins) >= max(
        min(m.baseline for m in result.margins) - 1, 2)       # GAMMA_RULE
    peaks = fly_design(result)
    assert not peaks.diverged_off and not peaks.diverged_on
    assert peaks.ramp_on <= 0.2 * peaks.ramp_off
    # The rotors' 30 ms lag bounds what any cancellation can do after a step push.
    assert peaks.push_on <= 0.7 * peaks.push_off
    margin = effective_margin(result.robust, spec.thrust_range)
    assert margin <= 0.02 * (spec.thrust_range[1] - spec.thrust_range[0]) + 1e-12
    assert peaks.thrust_peak_on <= spec.thrust_range[1] + margin


def test_thrust_effectiveness_sag_is_cancelled_and_refused_where_not_modelled():
    from mrac_altitude.core.batch import BatchRun, simulate_batch
    from mrac_altitude.core.scenario import ScenarioError
    result = design_vehicle(parse_vehicle_spec(dict(VEHICLE_SPECS['0.5 kg, T/W 2.5'])))
    sag = dict(result.scenario(), duration=12.0, mass=[[0.0, 0.5]], disturbance=[[0.0, 0.0]],
               thrust_effectiveness=[[0.0, 1.0], [2.0, 1.0], [10.0, 0.8]])
    peaks = {}
    for on in (False, True):
        run = simulate(parse_scenario(dict(sag, adaptation=on)))
        error = np.abs(run.x[:, 0] - run.setpoint_z)
        peaks[on] = error[run.t > 2.0].max()
        assert error[run.t > 11.0].max() < 2e-3
    assert peaks[True] < peaks[False]
    with pytest.raises(ScenarioError, match='thrust_effectiveness'):
        parse_scenario(dict(sag, thrust_effectiveness=[[0.0, 0.0]]))
    with pytest.raises(ValueError, match='thrust_effectiveness'):
        simulate_batch([BatchRun(parse_scenario(sag))])


def test_the_reports_delay_margin_matches_a_delay_sweep_of_simulate():
    from mrac_altitude.core.vehicle_flights import diverges_late
    result = design_vehicle(parse_vehicle_spec(dict(VEHICLE_SPECS['0.5 kg, T/W 2.5'])))
    nominal = [m for m in result.margins if m.mass == result.spec.nominal_mass][0]
    assert not diverges_late(result, nominal.adaptive, nominal.mass)
    assert diverges_late(result, nominal.adaptive + 1, nominal.mass)
