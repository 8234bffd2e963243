"""Robust MRAC-OBA: projection, applied-thrust observer, delay, saturation, fade, faults."""

import dataclasses
import itertools
import math

from hover_loop import noisy_hover
from mrac_altitude.core.adaptive_law import NormalisedGradientLaw, RobustConfig
from mrac_altitude.core.augmenter import MracObaAugmenter
from mrac_altitude.core.design import (ideal_weight_norm_bound, ideal_weights, make_design,
                                       regressor)
from mrac_altitude.core.margins import delay_margin, robust_report
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import pytest

THESIS = {
    'duration': 20.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
    'mass': [[0.0, 1.51], [5.0, 1.51], [7.0, 1.90]],
    'disturbance': [[0.0, 0.0], [10.0, 0.0], [10.0, -50.0]],
    'reference_model': 'thesis',
}
WINDUP = {        # mass 1.3 kg, +15 N upward push for 1 s: needs less than 0 N of thrust
    'duration': 8.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]], 'mass': [[0.0, 1.3]],
    'disturbance': [[0.0, 0.0], [4.0, 0.0], [4.0, 15.0], [5.0, 15.0], [5.0, 0.0]],
    'thrust_limits': [0.0, 1000.0], 'reference_model': 'thesis',
}


def fly(spec: dict, delay: int = 0, adaptation: bool = True, augmenter=None, **kwargs):
    """Simulate with both answers ``delay`` samples late (the scenario's faults)."""
    spec = dict(spec, adaptation=adaptation)
    if delay:
        late = delay / spec['rate_hz']
        spec['faults'] = {'adaptive_delay': late, 'baseline_delay': late}
    with np.errstate(all='ignore'):
        return simulate(parse_scenario(spec), augmenter=augmenter, **kwargs)


def settled(r, tail: float = 2.0, tol: float = 0.01) -> bool:
    """Return True if the run stayed finite and its last ``tail`` s within ``tol`` m."""
    err = r.x[:, 0] - r.setpoint_z
    return bool(np.all(np.isfinite(err)) and np.max(np.abs(err[r.t >= r.t[-1] - tail])) < tol)


def peak_after(r, t0: float) -> float:
    """Largest |z - z_ref| (m) from t0 on."""
    return float(np.max(np.abs(r.x[r.t >= t0, 0] - r.setpoint_z[r.t >= t0])))


def test_projection_bound_is_max_ideal_weight_over_the_stated_box_plus_tolerance():
    d = make_design()
    rb = RobustConfig(mass_range=(1.0, 2.5), max_disturbance=40.0, projection_tolerance=0.1)
    grid = max(np.linalg.norm(ideal_weights(d, m, dist))
               for m, dist in itertools.product(np.linspace(1.0, 2.5, 31),
                                                np.linspace(-40.0, 40.0, 21)))
    assert ideal_weight_norm_bound(d, (1.0, 2.5), 40.0) == pytest.approx(grid, rel=1e-12)
    assert rb.weight_bound(d) == pytest.approx(1.1 * grid, rel=1e-12)
    # Defaults: 0.5 .. 2 x m_nom, 60 N, 25 %: W_z = 2 x 60.4 dominates.
    assert 170.0 < RobustConfig().weight_bound(d) < 185.0
    assert RobustConfig(projection=False).weight_bound(d) == np.inf


def test_projection_step_never_leaves_the_ball_and_is_inactive_inside():
    law = NormalisedGradientLaw(RobustConfig())
    law.configure(make_design())
    bound = law.weight_bound
    rng = np.random.default_rng(3)
    gamma = np.array([1e5, 1e3, 1e4, 1e4, 1e6])
    pbo = np.array([1e-3, 2.3e-3])
    g_e = np.array([1e-5, 2.6e-3])
    free = NormalisedGradientLaw(RobustConfig(projection=False))
    free.configure(make_design())
    w = np.zeros(5)
    inside_same = largest = 0
    for _ in range(2000):
        f = regressor(rng.normal(0, 2, 2), rng.normal(-20, 10))
        err = rng.normal(0.2, 0.5, 2)
        new, _ = law.update(w, f, err, 0.004, gamma, pbo, g_e, np.zeros(5))
        unprojected, _ = free.update(w, f, err, 0.004, gamma, pbo, g_e, np.zeros(5))
        assert np.linalg.norm(new) <= bound * (1 + 1e-12)
        if np.linalg.norm(unprojected) < bound / np.sqrt(1.1):
            inside_same += np.array_equal(new, unprojected)
        largest = max(largest, np.linalg.norm(unprojected))
        w = new
    assert largest > bound                       # the steps really pushed beyond the edge
    assert inside_same > 0


def test_applied_observer_is_the_thesis_observer_when_u_a_acts_at_once():
    """With u_a applied at once, u_a,applied + What^T f = 0: the thesis's observer."""
    sc = parse_scenario(THESIS)
    r = simulate(sc)
    d = make_design()
    commanded = MracObaAugmenter(d, robust=RobustConfig(observer_input='commanded'))
    applied = MracObaAugmenter(d)
    clipped = MracObaAugmenter(d)
    dt = sc.sample_time
    moved = 0.0
    for k in range(len(r.t)):
        prev = None if k == 0 else r.thrust_baseline[k - 1] + r.thrust_adaptive[k - 1]
        a = commanded.step(r.x[k], r.thrust_baseline[k], dt)
        b = applied.step(r.x[k], r.thrust_baseline[k], dt, thrust_applied_ned=prev)
        c = clipped.step(r.x[k], r.thrust_baseline[k], dt,
                         thrust_applied_ned=None if prev is None else max(prev, -20.0))
        np.testing.assert_allclose(b.x_ref, a.x_ref, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.weights, a.weights, rtol=0, atol=1e-9)
        moved = max(moved, float(np.max(np.abs(c.x_ref - a.x_ref))))
    np.testing.assert_allclose(a.x_ref, r.x_ref[-1], atol=1e-9)
    # A thrust that was not applied as commanded (clipped at 20 N up) moves the observer.
    assert moved > 1e-3


def test_no_regression_in_the_thesis_scenario():
    r = simulate(parse_scenario(THESIS))
    peak = np.max(np.abs(r.x[r.t >= 10.0, 0] - r.setpoint_z[r.t >= 10.0]))
    assert peak <= 0.005
    assert peak == pytest.approx(0.00226, abs=0.0002)


@pytest.mark.parametrize('rate,delays', [(250.0, range(13)), (50.0, range(4))])
def test_delay_sweep_stable_wherever_the_baseline_is(rate, delays):
    # Against the thesis's unlimited baseline.  With the vehicle's limits (the default)
    # the baseline alone also settles 8..10 samples late, where this law, offline and
    # without the nodes' timing guard, oscillates (59 mm peak at 8): over ROS the guard
    # hands the vehicle to the baseline beyond the delay margin (core.supervisor).
    spec = dict(THESIS, rate_hz=rate, baseline_thrust_limits='unlimited')
    peaks = {}
    baseline_ok = 0
    for delay in delays:
        base = settled(fly(spec, delay, adaptation=False))
        baseline_ok += base
        if not base:
            continue                # nothing to hold the new law to (it diverges too)
        r = fly(spec, delay)
        assert settled(r), f'{rate} Hz, {delay} samples late: diverged, baseline did not'
        peaks[delay] = peak_after(r, 10.0)
    assert baseline_ok == (8 if rate == 250.0 else 2)     # 0..7 at 250 Hz, 0..1 at 50 Hz
    if rate == 250.0:
        assert peaks[0] <= 0.005
        # The issue asks for <= 10 mm up to 2 samples: measured 5.55 and 9.75 mm with
        # Gamma 1.7e4 I (1e4 I gave 6.37 and 10.68 mm; README, "Default Gamma").
        assert peaks[1] <= 0.0060
        assert peaks[2] <= 0.0100
    # The thesis's law as printed diverges where the new default holds.
    thesis = MracObaAugmenter(make_design(), robust=RobustConfig.thesis())
    assert not settled(fly(spec, 2 if rate == 250.0 else 1, augmenter=thesis))


def test_delay_margin_is_computed_from_the_linearised_loop():
    d = make_design()
    new = delay_margin(d, 250.0)
    thesis = delay_margin(d, 250.0, robust=RobustConfig.thesis())
    base = delay_margin(d, 250.0, adaptation=False)
    assert new.samples >= 6
    assert thesis.samples <= 1
    assert base.samples >= new.samples
    assert new.spectral_radius[new.samples] < 1.0 <= new.spectral_radius[-1]
    assert new.seconds == pytest.approx(new.samples / 250.0)


def test_default_gamma_keeps_the_delay_margin_over_the_stated_mass_range():
    # The default Gamma and the stated mass range are chosen together: at both ends
    # of the range the linearised loop tolerates 7 samples (28 ms) at 250 Hz, more
    # than the 6; just below the range's light end (0.68 m_nom) the margin of
    # Gamma 1.7e4 I collapses to 1 sample, where 1e4 I still has 7 (README).
    d = make_design()
    m_lo, m_hi = RobustConfig().mass_range_for(d)
    assert m_lo == pytest.approx(0.7 * d.nominal_mass)
    for mass in (m_lo, m_hi):
        assert delay_margin(d, 250.0, mass=mass, max_delay=8).samples >= 7
    below = 0.67 * d.nominal_mass
    assert delay_margin(d, 250.0, mass=below, max_delay=8).samples <= 1
    assert delay_margin(d, 250.0, (1.0e4,) * 5, mass=below, max_delay=8).samples >= 7


def test_saturation_windup_case_keeps_the_command_within_limits_and_recovers():
    margin = RobustConfig().saturation_margin
    # The baseline has the vehicle's limits and its anti-windup by default: with the
    # thesis's unlimited baseline u_b alone winds up to -1260 N, beyond anything u_a may
    # correct.
    r = fly(WINDUP)
    command_up = -(r.thrust_baseline + r.thrust_adaptive)
    assert command_up.min() >= -margin - 1e-9
    assert np.min(-r.thrust_applied) == 0.0        # the plant really hit its lower limit
    dev = np.abs(r.x[:, 0] - r.setpoint_z)
    assert dev.max() > 0.5                          # the push really lifted the vehicle
    beyond = r.t[dev > 0.05]
    assert beyond[-1] <= 5.0 + 2.0            # back within 5 cm at most 2 s after the push
    assert np.linalg.norm(r.weights, axis=1).max() < 5.0      # no weight windup
    thesis = fly(WINDUP, augmenter=MracObaAugmenter(make_design(), robust=RobustConfig.thesis()))
    assert (-(thesis.thrust_baseline + thesis.thrust_adaptive)).min() < -100.0


def test_saturation_windup_case_recovers_with_the_baseline_alone_by_default():
    # The case: the thesis's unlimited baseline winds up to -4687 N and is still
    # metres off 2 s after the push; the default (the vehicle's limits) recovers.
    late = {}
    for limits in ('vehicle', 'unlimited'):
        r = fly(dict(WINDUP, baseline_thrust_limits=limits), adaptation=False)
        dev = np.abs(r.x[:, 0] - r.setpoint_z)
        late[limits] = dev[r.t >= 7.0].max()
        if limits == 'vehicle':
            assert (-r.thrust_baseline).min() >= 0.0        # u_b within the limits
    assert late['vehicle'] < 0.05
    assert late['unlimited'] > 1.0


def test_adaptive_thrust_limit_bounds_u_a():
    r = simulate(parse_scenario(THESIS), augmenter=MracObaAugmenter(
        make_design(), robust=RobustConfig(adaptive_thrust_limit=20.0)))
    assert np.max(np.abs(r.thrust_adaptive)) == pytest.approx(20.0)
    assert np.all(np.isfinite(r.x))


def test_toggle_fades_total_thrust_by_at_most_1_n_per_sample():
    sc = parse_scenario(THESIS)
    schedule = [(12.0, False), (15.0, True)]
    r = simulate(sc, schedule=schedule)
    window = (r.t >= 11.9) & (r.t <= 16.0)
    assert np.max(np.abs(np.diff(r.thrust_applied[window]))) <= 1.0
    k_off = int(round(12.0 * 250))
    assert r.thrust_adaptive[k_off + 125] == 0.0        # faded out after 0.5 s
    assert abs(r.thrust_adaptive[k_off + 60]) > 1.0     # ... and not before
    instant = simulate(sc, schedule=schedule,
                       augmenter=MracObaAugmenter(make_design(), transition_time=0.0))
    assert np.max(np.abs(np.diff(instant.thrust_applied[window]))) > 5.0


def test_fault_resets_weights_disables_and_reports():
    d = make_design()
    w0 = [0.5, 0.0, 0.0, 0.0, 0.0]
    aug = MracObaAugmenter(d, initial_weights=w0)
    for k in range(20):
        out = aug.step([-0.01 * k, -0.1], -20.0, 0.004)
    assert out.fault == '' and not np.allclose(out.weights, w0)
    out = aug.step([-5.0, -0.1], -20.0, 0.004)          # e far beyond error_limit
    assert 'estimation error' in out.fault
    assert not out.enabled and out.authority == 0.0 and out.thrust_adaptive == 0.0
    np.testing.assert_array_equal(out.weights, w0)
    out = aug.step([-5.0, -0.1], -20.0, 0.004)
    assert out.fault == '' and out.thrust_adaptive == 0.0 and not out.enabled
    # Non-finite weights (e.g. a bad warm start bypassing set_weights) are a fault too.
    aug.set_enabled(True)
    aug.weights = np.array([np.nan, 0, 0, 0, 0])
    out = aug.step([-5.0, -0.1], -20.0, 0.004)
    assert 'non-finite' in out.fault
    np.testing.assert_array_equal(aug.weights, w0)


def test_set_weights_is_validated_and_set_frozen_holds_the_weights():
    d = make_design()
    aug = MracObaAugmenter(d)
    with pytest.raises(ValueError, match='projection bound'):
        aug.set_weights([1000.0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match='5 finite'):
        aug.set_weights([1.0, np.inf, 0, 0, 0])
    aug.set_weights([1.0, 2.0, 0, 0, 0])
    aug.step([0.0, 0.0], -20.0, 0.004)
    aug.set_frozen(True)
    out = aug.step([0.01, 0.1], -20.0, 0.004)
    assert out.frozen and out.enabled
    np.testing.assert_array_equal(out.weights, [1.0, 2.0, 0, 0, 0])
    assert out.thrust_adaptive == pytest.approx(-(1.0 * 9.81 + 2.0 * 0.01))
    aug.set_frozen(False)
    out = aug.step([0.02, 0.1], -20.0, 0.004)
    assert not out.frozen and not np.array_equal(out.weights, [1.0, 2.0, 0, 0, 0])


def test_held_u_a_keeps_its_value_while_the_weights_adapt_and_goes_on_without_a_step():
    d = make_design()
    # No rate bound on the release (release_error inf): it lasts transition_time.
    aug = MracObaAugmenter(d, transition_time=0.04, on_disable='reset',
                           release_error=math.inf)
    aug.set_weights([1.0, 2.0, 0, 0, 0])
    first = aug.step([0.0, 0.0], -20.0, 0.004)
    aug.set_held(True)
    outs = [aug.step([0.01 * k, 0.1], -20.0, 0.004) for k in range(1, 16)]
    # held: a constant thrust, the value it had (no feedback), authority untouched
    assert all(o.thrust_adaptive == first.thrust_adaptive for o in outs)
    assert all(o.authority == 1.0 and o.enabled and not o.frozen for o in outs)
    # still adapting (a disabled term would hold them, and 'reset' would reset them)
    assert not np.array_equal(outs[-1].weights, outs[-2].weights)
    assert np.linalg.norm(outs[-1].weights - [1.0, 2.0, 0, 0, 0]) > 1e-3
    assert outs[-1].matched_uncertainty != pytest.approx(-first.thrust_adaptive)
    aug.set_held(False)
    back = [aug.step([0.15, 0.1], -20.0, 0.004) for _ in range(12)]
    # from the held value to -What^T f over transition_time (10 samples), no step
    for prev, out in zip([outs[-1]] + back[:-1], back):
        assert abs(out.thrust_adaptive - prev.thrust_adaptive) < 0.2 * abs(
            back[-1].thrust_adaptive - first.thrust_adaptive) + 1e-9
    assert back[-1].thrust_adaptive == pytest.approx(-back[-1].matched_uncertainty)
    # the plant applied only a share of it meanwhile: held at that share
    aug.set_held(True)
    aug.step([0.15, 0.1], -20.0, 0.004)
    aug.limit_authority(0.5)
    held = aug.step([0.15, 0.1], -20.0, 0.004)
    assert held.thrust_adaptive == pytest.approx(0.5 * back[-1].thrust_adaptive)
    # disabled: the held value and the offset fade out with the authority, to 0 exactly
    aug.set_enabled(False)
    gone = [aug.step([0.15, 0.1], -20.0, 0.004) for _ in range(12)]
    assert gone[0].thrust_adaptive == pytest.approx(0.9 * held.thrust_adaptive)
    assert gone[-1].thrust_adaptive == 0.0


def test_leakage_pulls_weights_back_and_dead_zone_ignores_noise_sized_errors():
    d = make_design()
    pbo = (d.P @ d.Bo).ravel()
    g_e = np.array([1e-5, 2.6e-3])
    f = regressor(np.array([-1.0, 0.0]), -60.0)
    gamma = np.full(5, 1e4)
    w = np.array([2.0, 0, 0, 0, -5.0])
    sigma = NormalisedGradientLaw(RobustConfig(leakage='sigma', leakage_gain=1.0))
    sigma.configure(d)
    new, _ = sigma.update(w, f, np.zeros(2), 0.004, gamma, pbo, g_e, np.zeros(5))
    assert np.all(np.abs(new) < np.abs(w) + 1e-15) and np.linalg.norm(new) < 0.9 * 5.39
    zone = NormalisedGradientLaw(RobustConfig(dead_zone_noise=(0.005, 0.02)))
    zone.configure(d)
    assert zone.dead_zone == pytest.approx(3.0 * np.hypot(pbo[0] * 0.005, pbo[1] * 0.02))
    small = np.array([0.0, 0.5 * zone.dead_zone / pbo[1]])
    new, _ = zone.update(w, f, small, 0.004, gamma, pbo, g_e, np.zeros(5))
    np.testing.assert_array_equal(new, w)
    new, _ = zone.update(w, f, 4.0 * small, 0.004, gamma, pbo, g_e, np.zeros(5))
    assert not np.array_equal(new, w)


@pytest.mark.parametrize('gamma', [1e4, 1e5])
def test_ten_minute_noisy_hover_keeps_weights_within_the_projection_bound(gamma):
    # Mass 1.6 kg, noise 5 mm and 0.02 m/s, 150 000 samples (the thesis's law at 1e5 I
    # diverges here: |u_a| 5e10 N before 10 min, bench numbers in the law's report).
    aug = MracObaAugmenter(make_design(), gamma=[gamma] * 5)
    r = noisy_hover(aug, 600.0)
    assert r['max_norm'] <= aug.weight_bound * (1 + 1e-9)
    assert set(r['norm']) == {10.0, 60.0, 300.0, 600.0}
    assert r['max_dev'] < 0.1
    assert r['max_u_a'] <= RobustConfig().adaptive_thrust_limit


def test_bench_law_swap_without_private_attributes():
    """Another law is passed in; the augmenter calls it with the public contract."""
    calls = []

    class Frozen(NormalisedGradientLaw):

        def update(self, weights, *args, **kwargs):
            calls.append(1)
            return weights, 0.0

    sc = dataclasses.replace(parse_scenario(THESIS), duration=1.0)
    r = simulate(sc, augmenter=MracObaAugmenter(make_design(), law=Frozen()))
    assert len(calls) == len(r.t) - 1 and np.all(r.weights == 0.0)


def test_report_prints_the_bound_and_bad_config_is_refused():
    text = robust_report(make_design(), 250.0, with_margins=False)
    assert 'W_max = 176.7' in text and 'mass 1.057 .. 3.020 kg' in text
    with pytest.raises(ValueError, match='leakage'):
        RobustConfig(leakage='lots')
    with pytest.raises(ValueError, match='thrust_limits'):
        RobustConfig(thrust_limits=(10.0, 5.0))
    with pytest.raises(ValueError, match='mass_range'):
        RobustConfig(mass_range=(2.0, 1.0)).weight_bound(make_design())
    with pytest.raises(ValueError, match='projection bound'):
        MracObaAugmenter(make_design(), initial_weights=[500.0, 0, 0, 0, 0])


def test_a_fault_taken_for_a_stalls_goes_on_from_u_a_before_it():
    d = make_design()
    aug = MracObaAugmenter(d, robust=RobustConfig(error_limit=(0.5, 10.0)))
    aug.set_weights([1.0, 2.0, 0, 0, 0])
    before = aug.step([0.0, 0.0], -20.0, 0.004)
    good = before.weights.copy()
    out = aug.step([0.9, 0.0], -20.0, 0.004)          # e beyond 0.5 m: the fault rule
    assert out.fault and out.thrust_adaptive == 0.0 and not aug.enabled
    aug.resume_after_fault(good)
    aug.set_held(True)
    held = aug.step([0.9, 0.0], -20.0, 0.004)
    assert aug.enabled and held.thrust_adaptive == pytest.approx(before.thrust_adaptive)
