"""Scenario model keys: the cascade + state filter experiment, and no adaptation on the ground."""

import dataclasses

from mrac_altitude.core.models import make_scenario_plant, plant_step
from mrac_altitude.core.plant import VerticalPlant
from mrac_altitude.core.scenario import parse_scenario, ScenarioError
from mrac_altitude.core.simulation import LoopConfig, simulate as simulate_scenario
from mrac_altitude.core.vehicle import NonlinearVehicle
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
    # Mass ramp 1.51 -> 1.90 kg at 5-7 s: 335 mm sag with the PX4 gains alone, 14 mm with MRAC.
    assert deviation(off, 5.0, 10.0) > 0.3
    assert deviation(on, 5.0, 10.0) < 0.02
    # 50 N step: beyond the cascade's integrator (|I| <= g), it falls away (35 m);
    # with MRAC the peak is 159 mm (default Gamma) and it is back within 1 cm at the end.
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
    # The spike the controllers ask for: u_b + u_a within the rotors' range.  (What the
    # rotors deliver, thrust_applied, adds ground effect, which depends on the path.)
    vehicle = sc.models.vehicle
    asked = {k: np.clip(-(r.thrust_baseline + r.thrust_adaptive)[takeoff],
                        vehicle.thrust_min_up, vehicle.thrust_max_up)
             for k, r in (('on', on), ('off', off))}
    assert asked['on'].max() <= asked['off'].max() * 1.01
    # and no chatter once in the air: the observer is fed what the rotors delivered
    hover = on.t >= 7.0
    assert np.std(on.thrust_applied[hover]) <= max(2.0 * np.std(off.thrust_applied[hover]), 0.1)
    assert -on.x[-1, 0] > 0.5                                   # it took off


def test_without_the_land_detector_the_weights_wind_up_on_the_ground():
    sc = parse_scenario(dict(TAKEOFF, baseline='cascade', land_detector=False))
    on = simulate(sc, adaptation=True)
    i5 = np.searchsorted(on.t, 5.0)
    assert np.abs(on.weights[i5 - 1]).max() > 0.5      # 1.06 measured (law milestone 1)


def test_linear_default_is_unchanged_by_the_new_keys():
    plain = simulate(parse_scenario(THESIS))
    explicit = simulate(parse_scenario(dict(THESIS, model='linear', baseline='thesis',
                                            land_detector=False, reference_model='nominal')))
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


NONLINEAR_FLIGHT = {'duration': 4.0, 'rate_hz': 250.0, 'model': 'nonlinear',
                    'land_detector': False,
                    'setpoint': [[0.0, 1.0], [2.5, 1.0], [2.5, 1.5]],
                    'mass': [[0.0, 1.51], [1.0, 1.51], [2.0, 1.90]],
                    'disturbance': [[0.0, 0.0], [3.0, 0.0], [3.0, -20.0]]}
"""Take-off from the ground, a mass ramp, a setpoint step and a push (the ROS test's)."""


def test_plant_step_flies_the_nonlinear_vehicle_exactly_as_simulate():
    # The plant node builds its plant with make_scenario_plant and flies each sample with
    # plant_step: fed the answers simulate applied, it must retrace simulate bit for bit.
    sc = parse_scenario(NONLINEAR_FLIGHT)
    run = simulate_scenario(sc)
    plant = make_scenario_plant(sc.models, sc.mass, sc.disturbance)
    assert isinstance(plant, NonlinearVehicle)
    for k in range(len(run.t)):
        assert np.array_equal(plant.x, run.x[k]), k
        # No faults: the pair applied over [t_k, t_k+1] is sample k's answers.
        u = plant_step(plant, run.thrust_baseline[k], run.thrust_adaptive[k], sc.sample_time)
        assert u == run.thrust_applied[k], k
    # The nonlinear vehicle: landed at 0 at the start, thrust bounded by the rotors; the
    # augmenter is told their range (saturation awareness: u_b + u_a at most 1 N beyond).
    vehicle = sc.models.vehicle
    assert np.array_equal(run.x[0], [0.0, 0.0])
    asked = -(run.thrust_baseline + run.thrust_adaptive)
    assert vehicle.thrust_max_up <= asked.max() <= vehicle.thrust_max_up + 1.0 + 1e-9
    assert asked.min() >= vehicle.thrust_min_up - 1.0 - 1e-9
    # what the rotors delivered (thrust_applied) lags what they were asked
    delivered = -run.thrust_applied
    assert vehicle.thrust_min_up <= delivered.min() and delivered.max() < asked.max() - 1.0
    # The linear point mass fed the same thrusts flies elsewhere (rotor lag, drag, ground).
    linear = VerticalPlant(sc.mass, lambda t: -sc.disturbance(t), substeps=4)
    for k in range(len(run.t) - 1):
        linear.step(run.thrust_applied[k], sc.sample_time)
    assert abs(linear.x[0] - run.x[-1, 0]) > 0.01


def test_the_nonlinear_vehicle_refuses_another_initial_altitude():
    sc = parse_scenario(NONLINEAR_FLIGHT)
    with pytest.raises(ValueError, match='initial_altitude: 0.5 m .*starts landed'):
        simulate_scenario(sc, loop=LoopConfig(initial_altitude=0.5))
    linear = parse_scenario(dict(NONLINEAR_FLIGHT, model='linear'))
    plant = make_scenario_plant(linear.models, linear.mass, linear.disturbance,
                                initial_altitude=0.5, thrust_limits=(1.0, 30.0))
    assert isinstance(plant, VerticalPlant) and np.array_equal(plant.x, [-0.5, 0.0])
    assert plant_step(plant, -100.0, 0.0, 0.004) == -30.0
