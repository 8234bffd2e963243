"""MRAC-OBA augmenter: discretisation, convergence, rates and switching."""

import dataclasses
import math

from mrac_altitude.core.adaptive_law import RobustConfig
from mrac_altitude.core.augmenter import (DEFAULT_RELEASE_ERROR, discretise_observer,
                                          MracObaAugmenter, RELEASE_LONGEST, release_rate)
from mrac_altitude.core.baseline import BaselineController
from mrac_altitude.core.design import make_design, regressor
from mrac_altitude.core.frames import altitude_to_ned_z, force_up_to_ned
from mrac_altitude.core.plant import DEFAULT_THRUST_LIMITS, VerticalPlant
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm

THESIS = {
    'duration': 20.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
    'mass': [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]],
    'disturbance': [[0.0, 0.0], [10.0, 0.0], [10.0, -50.0]],
    'reference_model': 'thesis',
}


def peak_after(result, t0):
    sel = result.t >= t0
    return np.max(np.abs(result.x[sel, 0] - result.setpoint_z[sel]))


def test_observer_discretisation_is_the_exact_hold_solution():
    d = make_design()
    dt = 0.02
    F = d.error_matrix
    phi, g_u, g_y0, g_y1, g_e = discretise_observer(d, dt)
    g0 = quad_vec(lambda s: expm(F * s), 0.0, dt)[0]
    g1 = quad_vec(lambda s: expm(F * (dt - s)) * s / dt, 0.0, dt)[0]
    np.testing.assert_allclose(phi, expm(F * dt), atol=1e-12)
    np.testing.assert_allclose(g_u, g0 @ d.Br, atol=1e-10)
    np.testing.assert_allclose(g_y0, g0 @ d.L, atol=1e-10)
    np.testing.assert_allclose(g_y1, g1 @ d.L, atol=1e-10)
    np.testing.assert_allclose(g_e, g0 @ d.Bo, atol=1e-10)


def test_update_tends_to_the_continuous_law_for_small_steps():
    d = make_design()
    aug = MracObaAugmenter(d, gamma=[1e4] * 5)
    dt = 1e-5
    aug.step([0.0, 0.0], -14.8, dt)
    y = np.array([1e-6, 2e-4])
    w0 = aug.weights.copy()
    out = aug.step(y, -14.8, dt)
    f = regressor(y, -14.8)
    continuous = dt * 1e4 * f * float(out.error @ (d.P @ d.Bo).ravel())
    assert out.loop_gain < 1e-3
    np.testing.assert_allclose(out.weights - w0, continuous, rtol=1e-3)


def test_constant_unknowns_error_vanishes_and_estimate_converges():
    sc = parse_scenario({'duration': 30.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
                         'mass': [[0.0, 1.8]], 'disturbance': [[0.0, -20.0]]})
    r = simulate(sc)
    tail = r.t >= 29.0
    e = r.x - r.x_ref
    assert np.max(np.abs(e[tail])) < 1e-5
    np.testing.assert_allclose(r.matched_uncertainty[tail], r.true_matched_uncertainty[tail],
                               atol=0.02)
    # Far from the start the estimate really moved: the truth is ~ -45 N here.
    assert abs(r.true_matched_uncertainty[-1]) > 10.0


def test_thesis_scenario_adaptation_cuts_the_disturbance_peak_tenfold():
    sc = parse_scenario(THESIS)
    without = peak_after(simulate(dataclasses.replace(sc, adaptation=False)), 10.0)
    with_mrac = peak_after(simulate(sc), 10.0)
    assert 0.09 < without < 0.12          # about 105 mm (docs/THESIS.md)
    assert with_mrac <= without / 10.0


@pytest.mark.parametrize('rate', [50.0, 100.0, 250.0, 1000.0])
def test_default_gains_are_stable_at_every_rate(rate):
    sc = parse_scenario(dict(THESIS, rate_hz=rate))
    r = simulate(sc)
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.weights))
    assert peak_after(r, 10.0) < 0.04
    tail = r.t >= 18.0
    assert np.max(np.abs(r.x[tail, 0] - r.setpoint_z[tail])) < 1e-3
    assert np.ptp(r.thrust_adaptive[tail]) < 0.5


def test_lighter_than_nominal_mass_stays_stable_at_50_hz():
    sc = parse_scenario(dict(THESIS, rate_hz=50.0,
                             mass=[[0.0, 1.51], [5.0, 1.51], [7.0, 1.0]]))
    r = simulate(sc)
    assert np.all(np.isfinite(r.x))
    assert abs(r.x[-1, 0] - r.setpoint_z[-1]) < 1e-3


def test_disable_zeroes_u_a_and_reenable_starts_from_frozen_weights():
    sc = parse_scenario(THESIS)
    # transition_time 0: the instant switch (the fade has its own test).
    r = simulate(sc, schedule=[(12.0, False), (15.0, True)],
                 augmenter=MracObaAugmenter(make_design(), transition_time=0.0))
    k_off = int(round(12.0 * 250))
    k_on = int(round(15.0 * 250))
    assert np.all(r.thrust_adaptive[k_off:k_on] == 0.0)
    assert not r.adaptation_enabled[k_off:k_on].any()
    assert np.all(r.thrust_adaptive[1:k_off] != 0.0)
    # Frozen while off (from the last enabled sample on) ...
    frozen = r.weights[k_off - 1]
    np.testing.assert_array_equal(r.weights[k_off:k_on + 1],
                                  np.tile(frozen, (k_on + 1 - k_off, 1)))
    # ... and the first enabled sample is exactly -W_frozen^T f.
    f_on = regressor(r.x[k_on], r.thrust_baseline[k_on])
    assert r.thrust_adaptive[k_on] == pytest.approx(-frozen @ f_on, abs=1e-12)
    assert np.all(r.thrust_adaptive[k_on + 1:] != 0.0)


def test_reset_mode_restores_initial_weights_on_disable():
    d = make_design()
    aug = MracObaAugmenter(d, on_disable='reset', initial_weights=[1.0, 0, 0, 0, 0],
                           transition_time=0.0)
    for k in range(50):
        aug.step([0.01 * k, 0.2], -30.0, 0.004)
    assert not np.allclose(aug.weights, [1.0, 0, 0, 0, 0])
    aug.set_enabled(False)
    out = aug.step([0.5, 0.2], -30.0, 0.004)
    assert out.thrust_adaptive == 0.0
    np.testing.assert_array_equal(out.weights, [1.0, 0, 0, 0, 0])


def test_bad_inputs_raise():
    aug = MracObaAugmenter(make_design())
    with pytest.raises(ValueError):
        aug.step([np.nan, 0.0], 0.0, 0.004)
    aug.step([0.0, 0.0], 0.0, 0.004)
    with pytest.raises(ValueError, match='sample time'):
        aug.step([0.0, 0.0], 0.0, 0.0)
    with pytest.raises(ValueError, match='gamma'):
        MracObaAugmenter(make_design(), gamma=[1.0, 2.0])
    with pytest.raises(ValueError, match='on_disable'):
        MracObaAugmenter(make_design(), on_disable='drop')


def fly_with_rate_change(scenario, rate_before: float, rate_after: float, t_change: float):
    """Fly the scenario with one plant, baseline and augmenter whose rate changes once."""
    design = make_design()
    times = np.concatenate([np.arange(0.0, t_change, 1.0 / rate_before),
                            np.arange(t_change, scenario.duration + 1e-9, 1.0 / rate_after)])
    low, high = DEFAULT_THRUST_LIMITS
    plant = VerticalPlant(scenario.mass, lambda t: force_up_to_ned(scenario.disturbance(t)),
                          thrust_min_up=low, thrust_max_up=high)
    baseline = BaselineController(design)
    augmenter = MracObaAugmenter(design)
    z, u_a = np.zeros(times.size), np.zeros(times.size)
    applied = None
    for k, t in enumerate(times):
        dt = times[k] - times[k - 1] if k else 1.0 / rate_before
        y = plant.x.copy()
        u_b = baseline.step(y, altitude_to_ned_z(scenario.setpoint(t)), dt)
        out = augmenter.step(y, u_b, dt, thrust_applied_ned=applied)
        z[k], u_a[k] = y[0], out.thrust_adaptive
        applied = plant.applied_thrust(u_b, out.thrust_adaptive)
        if k + 1 < times.size:
            plant.step(applied, times[k + 1] - t)
    return times, z - altitude_to_ned_z(1.0), u_a


@pytest.mark.parametrize('rate_after', [1000.0, 50.0])
def test_one_augmenter_follows_a_change_of_its_sample_rate(rate_after):
    # The same objects go from 250 Hz to another rate mid-flight, before the mass ramp
    # and the 50 N step: dt comes from the caller, so from then on the loop must behave
    # like one flown at the new rate all along.
    sc = parse_scenario(THESIS)
    t, error, u_a = fly_with_rate_change(sc, 250.0, rate_after, 4.0)
    assert np.all(np.isfinite(error)) and np.all(np.isfinite(u_a))
    k = np.searchsorted(t, 4.0)
    assert abs(u_a[k] - u_a[k - 1]) < 0.05           # no kick at the change (hovering)
    switched = np.max(np.abs(error[t >= 10.0]))
    fresh = peak_after(simulate(dataclasses.replace(sc, rate_hz=rate_after)), 10.0)
    always_250 = peak_after(simulate(sc), 10.0)
    assert switched == pytest.approx(fresh, rel=0.05)
    assert abs(switched - always_250) > 0.2 * always_250     # the rate really changed
    assert np.max(np.abs(error[t >= 18.0])) < 1e-3


def test_rate_change_is_handled_by_the_sample_time():
    # The same augmenter serves any rate: dt comes from the caller.  Gamma 1e4 I is
    # the gain of the thesis's continuous-time reference answer (THESIS-NOTES: ~1.6 mm).
    sc = dataclasses.replace(parse_scenario(THESIS), gamma=(1.0e4,) * 5)
    fast = simulate(dataclasses.replace(sc, rate_hz=1000.0))
    slow = simulate(sc)
    assert abs(peak_after(fast, 10.0) - 0.0017) < 0.0005    # ~ continuous time answer
    assert peak_after(slow, 10.0) < 0.004


def test_first_sample_ignores_dt_even_zero_as_a_node_passes_it():
    # A node knows no sample time before its second sample (and after a restart).
    aug = MracObaAugmenter(make_design())
    first = aug.step(np.array([-1.0, 0.0]), -15.0, 0.0)
    assert first.fault == '' and np.array_equal(first.x_ref, [-1.0, 0.0])
    second = aug.step(np.array([-1.0, 0.01]), -15.0, 0.004, thrust_applied_ned=-15.0)
    assert second.loop_gain > 0.0 and not np.array_equal(second.weights, np.zeros(5))
    aug.reset()
    assert aug.step(np.array([-1.0, 0.0]), -15.0, 0.0).fault == ''


def test_a_release_after_a_hold_moves_u_a_at_most_two_periods_per_sample():
    # A late sample after the guard releases u_a: the blend towards the computed u_a
    # moves by two sample periods' worth at most, not by the whole time missed.
    aug = MracObaAugmenter(make_design(), gamma=[0.0] * 5, transition_time=0.5,
                           initial_weights=[0.0, 0.0, 0.0, 0.0, 10.0], release_error=math.inf)
    aug.set_held(True)
    y, u_b, period = np.array([-1.0, 0.0]), -14.8, 0.004
    outputs = [aug.step(y, u_b, period).thrust_adaptive for _ in range(10)]
    assert outputs[-1] == 0.0                   # held at the start's u_a
    aug.set_held(False)
    outputs += [aug.step(y, u_b, period).thrust_adaptive for _ in range(5)]
    late = aug.step(y, u_b, 5 * period).thrust_adaptive
    per_period = 10.0 * period / 0.5            # the blend's move per sample period (N)
    assert abs(outputs[-1] - outputs[-2]) == pytest.approx(per_period, rel=1e-9)
    assert abs(late - outputs[-1]) <= 2 * per_period + 1e-12


@pytest.mark.parametrize('target', [0.2, 2.0, 10.0])
def test_a_release_moves_u_a_no_faster_than_the_baselines_integrator_follows(target):
    # Engaged, then held at -target while What changes to 0: released, u_a moves from
    # the held value to -What^T f (0) over transition_time, or over |delta| /
    # (Ki release_error) where that is longer, but over RELEASE_LONGEST at most.
    design = make_design()
    aug = MracObaAugmenter(design, gamma=[0.0] * 5, transition_time=0.5,
                           initial_weights=[0.0, 0.0, 0.0, 0.0, target])
    rate = release_rate(design, DEFAULT_RELEASE_ERROR)
    assert aug.release_rate == rate == pytest.approx(design.Kt[2] * DEFAULT_RELEASE_ERROR)
    y, u_b, period = np.array([-1.0, 0.0]), -14.8, 0.004
    assert aug.step(y, u_b, period).thrust_adaptive == pytest.approx(-target)   # engaged
    aug.set_held(True)
    assert [aug.step(y, u_b, period).thrust_adaptive for _ in range(5)] == \
        pytest.approx([-target] * 5)
    aug.set_weights([0.0] * 5)
    aug.set_held(False)
    span = max(0.5, min(RELEASE_LONGEST, target / rate))
    assert span == {0.2: 0.5, 10.0: RELEASE_LONGEST}.get(target, target / rate)
    samples = int(round(span / period))
    outputs = [aug.step(y, u_b, period).thrust_adaptive for _ in range(samples + 2)]
    moves = np.abs(np.diff([-target] + outputs))
    assert np.max(moves) == pytest.approx(target * period / span, rel=1e-6)
    assert np.max(moves) <= max(rate, target / 0.5, target / RELEASE_LONGEST) * period * (
        1 + 1e-9)
    assert outputs[samples - 2] < -1e-9                   # still moving ...
    assert outputs[-1] == pytest.approx(0.0, abs=1e-12)   # ... there after span


def test_a_first_engagement_goes_over_transition_time_whatever_its_size():
    # Held out from the start (a real-time start waits for good timing, in the climb):
    # the first release is not rate-bound, so u_a is in when the vehicle reaches its hover.
    design = make_design()
    aug = MracObaAugmenter(design, gamma=[0.0] * 5, transition_time=0.5,
                           initial_weights=[0.0, 0.0, 0.0, 0.0, 10.0])
    aug.set_held(True)
    y, u_b, period = np.array([-1.0, 0.0]), -14.8, 0.004
    assert [aug.step(y, u_b, period).thrust_adaptive for _ in range(5)] == [0.0] * 5
    aug.set_held(False)
    outputs = [aug.step(y, u_b, period).thrust_adaptive for _ in range(int(0.5 / period) + 2)]
    moves = np.abs(np.diff([0.0] + outputs))
    assert np.max(moves) == pytest.approx(10.0 * period / 0.5, rel=1e-6)   # 10 N in 0.5 s
    assert outputs[-1] == pytest.approx(-10.0)


def test_a_held_u_a_does_not_pull_the_total_off_the_thrust_limit_the_baseline_sits_at():
    # u_b at the minimum thrust (0 N up): a held u_a that adds thrust is cut to 0 and held
    # there (no step back when u_b leaves the limit); at the maximum it takes none away.
    robust = RobustConfig(thrust_limits=(0.0, 100.0))
    aug = MracObaAugmenter(make_design(), gamma=[0.0] * 5, transition_time=0.5, robust=robust,
                           initial_weights=[0.0, 0.0, 0.0, 0.0, 3.0])
    y, period = np.array([-1.0, 0.0]), 0.004
    assert aug.step(y, -14.8, period).thrust_adaptive == pytest.approx(-3.0)
    aug.set_held(True)
    assert aug.step(y, -14.8, period).thrust_adaptive == pytest.approx(-3.0)
    assert aug.step(y, 0.0, period).thrust_adaptive == 0.0          # at the minimum: cut
    assert aug.step(y, -14.8, period).thrust_adaptive == 0.0        # held at the cut value
    aug.set_held(False)
    back = [aug.step(y, -14.8, period).thrust_adaptive for _ in range(10)]
    assert back[0] < 0.0 and abs(back[0]) < 0.1                     # moves on from 0
    held = MracObaAugmenter(make_design(), gamma=[0.0] * 5, robust=robust,
                            initial_weights=[0.0, 0.0, 0.0, 0.0, -3.0])
    assert held.step(y, -14.8, period).thrust_adaptive == pytest.approx(3.0)
    held.set_held(True)
    assert held.step(y, -100.0, period).thrust_adaptive == 0.0      # at the maximum: cut
    assert held.step(y, -50.0, period).thrust_adaptive == 0.0
    free = MracObaAugmenter(make_design(), gamma=[0.0] * 5, robust=robust,
                            initial_weights=[0.0, 0.0, 0.0, 0.0, 3.0])
    assert free.step(y, 0.0, period).thrust_adaptive == pytest.approx(-3.0)  # not held: as is
