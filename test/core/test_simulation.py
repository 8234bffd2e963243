"""The offline loop: scenario data (noise, thrust limits, faults), LoopConfig, refusals."""

import dataclasses

from mrac_altitude.core.augmenter import MracObaAugmenter
from mrac_altitude.core.design import (GRAVITY, ideal_weights, make_design, regressor,
                                       true_matched_uncertainty)
from mrac_altitude.core.plant import clip_thrust_ned, DEFAULT_THRUST_LIMITS, SensorNoise
from mrac_altitude.core.scenario import Faults, Noise, parse_scenario
from mrac_altitude.core.simulation import LoopConfig, sample_period_ns, simulate
import numpy as np
import pytest

SHORT = {'duration': 3.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]],
         'mass': [[0.0, 1.51], [1.0, 1.51], [2.0, 1.8]],
         'disturbance': [[0.0, 0.0], [2.0, 0.0], [2.0, -20.0]]}


def scenario(**changes):
    return parse_scenario(dict(SHORT, **changes))


def test_answer_delay_applies_the_answers_of_d_samples_earlier():
    d = 5       # the baseline alone is stable up to 7 samples late
    r = simulate(scenario(adaptation=False,
                          faults={'adaptive_delay': d * 0.004, 'baseline_delay': d * 0.004}))
    lo, hi = DEFAULT_THRUST_LIMITS
    total = r.thrust_baseline + r.thrust_adaptive
    expected = [clip_thrust_ned(total[max(k - d, 0)], lo, hi) for k in range(len(r.t))]
    np.testing.assert_array_equal(r.thrust_applied, expected)
    np.testing.assert_allclose(r.answer_lag[d:], d * 0.004, atol=1e-12)
    assert r.adaptive_applied.all()


def test_no_fault_run_applies_each_sample_its_own_answers():
    r = simulate(scenario())
    np.testing.assert_array_equal(r.thrust_applied, r.thrust_baseline + r.thrust_adaptive)
    assert np.all(r.answer_lag == 0.0)
    assert r.counts == {'baseline_accepted': 751, 'adaptive_accepted': 751}


def test_adaptive_drop_loses_its_share_and_holds_the_previous_pair():
    r = simulate(scenario(duration=20.0, faults={'adaptive_drop': 0.25, 'seed': 4}))
    lost = ~r.adaptive_applied | (r.answer_lag > 0)
    assert abs(lost.mean() - 0.25) < 0.03
    assert r.counts['adaptive_dropped'] == np.count_nonzero(r.answer_lag > 0)
    k = np.flatnonzero(r.answer_lag > 0)[0]
    # The held pair is the previous sample's answers, u_b included.
    assert r.thrust_applied[k] == r.thrust_baseline[k - 1] + r.thrust_adaptive[k - 1]
    again = simulate(scenario(duration=20.0, faults={'adaptive_drop': 0.25, 'seed': 4}))
    np.testing.assert_array_equal(again.x, r.x)


def test_delay_beyond_the_command_timeout_flies_the_baseline_alone():
    r = simulate(scenario(faults={'adaptive_delay': 0.06}), loop=LoopConfig(
        command_timeout=0.05))
    late = r.t >= 0.1
    assert not r.adaptive_applied[late].any()
    lo, hi = DEFAULT_THRUST_LIMITS
    np.testing.assert_array_equal(r.thrust_applied[late],
                                  [clip_thrust_ned(u, lo, hi) for u in r.thrust_baseline[late]])


def test_noise_comes_from_the_scenario_and_is_repeatable():
    noisy = scenario(noise={'altitude_std': 0.005, 'vertical_speed_std': 0.02, 'seed': 9})
    a, b = simulate(noisy), simulate(noisy)
    np.testing.assert_array_equal(a.thrust_baseline, b.thrust_baseline)
    clean = simulate(scenario())
    assert np.std(np.diff(a.thrust_baseline[-250:])) > 20 * np.std(np.diff(
        clean.thrust_baseline[-250:]))
    # The first measurement is exactly the state plus the seeded draw.
    first = SensorNoise(0.005, 0.02, seed=9).measure(np.zeros(2))
    assert noisy.noise == Noise(0.005, 0.02, 9)
    assert a.x_ref[0] == pytest.approx(first)


def test_thrust_limits_from_the_scenario_bound_the_applied_thrust():
    r = simulate(scenario(thrust_limits=[5.0, 16.0]))
    assert np.all(-r.thrust_applied >= 5.0 - 1e-12) and np.all(-r.thrust_applied <= 16.0)
    assert np.any(-r.thrust_applied == 16.0)        # 1.8 kg needs 17.7 N: it saturates
    default = simulate(scenario())
    assert np.all(-default.thrust_applied <= DEFAULT_THRUST_LIMITS[1])


def test_loop_config_sets_substeps_start_and_baseline_limits():
    r = simulate(scenario(), loop=LoopConfig(initial_altitude=0.5, substeps=1,
                                             baseline_thrust_limits=(0.0, 16.0)))
    assert r.x[0, 0] == -0.5
    assert np.all(-r.thrust_baseline <= 16.0)
    with pytest.raises(ValueError, match='substeps'):
        LoopConfig(substeps=0)
    with pytest.raises(ValueError, match='baseline_thrust_limits'):
        LoopConfig(baseline_thrust_limits=(10.0, 5.0))


def test_a_ready_made_augmenter_refuses_what_it_would_silently_ignore():
    d = make_design()
    with pytest.raises(ValueError, match='gamma'):
        simulate(scenario(gamma=[1.0] * 5), augmenter=MracObaAugmenter(d))
    with pytest.raises(ValueError, match='adaptation: false'):
        simulate(scenario(adaptation=False), augmenter=MracObaAugmenter(d))
    with pytest.raises(ValueError, match='enabled=True'):
        simulate(scenario(), augmenter=MracObaAugmenter(d, enabled=False))
    off = simulate(scenario(adaptation=False),
                   augmenter=MracObaAugmenter(d, gamma=[5.0] * 5, enabled=False))
    assert np.all(off.thrust_adaptive == 0.0)


def test_reset_mode_through_a_ready_made_augmenter_and_a_schedule():
    aug = MracObaAugmenter(make_design(), on_disable='reset', transition_time=0.0)
    r = simulate(scenario(), augmenter=aug, schedule=[(2.5, False)])
    k = int(2.5 * 250)
    np.testing.assert_array_equal(r.weights[k:], 0.0)
    assert np.all(r.thrust_adaptive[k:] == 0.0) and np.any(r.weights[k - 1] != 0.0)


def test_true_matched_uncertainty_is_w_transpose_f_vectorised():
    d = make_design()
    rng = np.random.default_rng(0)
    m = rng.uniform(1.0, 2.0, 20)
    dist = rng.uniform(-50, 50, 20)
    x = rng.normal(size=(20, 2))
    u = rng.uniform(-40, -10, 20)
    loop = [ideal_weights(d, m[i], dist[i]) @ regressor(x[i], u[i]) for i in range(20)]
    np.testing.assert_allclose(true_matched_uncertainty(d, m, dist, x, u), loop, rtol=1e-12)
    # At the nominal mass u_b drops out (K2 = 1) and at x = 0, no push, W^T f = m g.
    for u in (-20.0, 0.0, 30.0):
        assert true_matched_uncertainty(d, 1.51, 0.0, [0.0, 0.0], u) == \
            pytest.approx(1.51 * GRAVITY, abs=1e-12)
    assert np.isnan(true_matched_uncertainty(d, np.nan, 0.0, [0.0, 0.0], 0.0))


def test_sample_period_is_the_plant_nodes_integer_nanoseconds():
    assert sample_period_ns(250.0) == 4_000_000
    assert sample_period_ns(300.0) == 3_333_333


def test_faults_do_not_touch_a_run_where_they_are_zero():
    sc = scenario()
    r = simulate(dataclasses.replace(sc, faults=Faults(seed=5)))
    np.testing.assert_array_equal(r.x, simulate(sc).x)
