"""Design checks against the sample rate, and the public value checks (core.design)."""

from mrac_altitude.core.design import (baseline_discrete_matrix, BASELINE_POLE_DT_LIMIT,
                                       check_gamma, check_poles, check_rate, check_values,
                                       DesignError, GAMMA_MAX, make_design,
                                       OBSERVER_POLE_DT_LIMIT)
import numpy as np
import pytest


@pytest.mark.parametrize('rate_hz', [20.0, 50.0, 250.0, 1000.0, 5000.0])
def test_the_thesis_design_passes_at_the_rates_it_is_flown(rate_hz):
    check_rate(make_design(), rate_hz)


def test_fast_observer_and_baseline_poles_are_refused_for_the_rate():
    with pytest.raises(DesignError, match=r'observer pole 143.8 .* too fast for 10 Hz'):
        check_rate(make_design(), 10.0)
    fast = make_design(baseline_poles=[-1.0e5, -2.0e5, -3.0e5])
    with pytest.raises(DesignError, match=r'baseline pole 3e\+05 .* 250 Hz: \|pole\| dt = 1'):
        check_rate(fast, 250.0)
    check_rate(fast, 1.0e6)                   # fine for a controller sampling at 1 MHz


def test_the_pole_limits_are_the_documented_ones():
    design = make_design(baseline_poles=[-10.0, -20.0, -40.0])
    check_rate(design, 40.0 / BASELINE_POLE_DT_LIMIT)
    with pytest.raises(DesignError, match='too fast'):
        check_rate(design, 0.99 * 40.0 / BASELINE_POLE_DT_LIMIT)
    assert OBSERVER_POLE_DT_LIMIT > BASELINE_POLE_DT_LIMIT


def test_the_sampled_baseline_loop_matches_a_brute_force_simulation():
    # The 3x3 map must reproduce core.baseline on the reference model, sample for sample.
    from mrac_altitude.core.baseline import BaselineController
    from scipy.integrate import solve_ivp
    design, dt = make_design(), 0.02
    ctrl = BaselineController(design)
    x = np.array([0.3, -0.1])
    ctrl.reset(x)
    q = np.array([x[0], x[1], ctrl.state.integral])
    M = baseline_discrete_matrix(design, dt)
    for _ in range(20):
        u = ctrl.step(x, 0.0, dt)
        sol = solve_ivp(lambda t, s: design.Ar @ s + design.Br.ravel() * u, (0.0, dt), x,
                        rtol=1e-11, atol=1e-12)
        q = M @ q
        x = sol.y[:, -1]
        assert np.allclose(q, [x[0], x[1], ctrl.state.integral], rtol=1e-7, atol=1e-7)


def test_the_sampled_baseline_can_be_unstable_within_the_pole_limit():
    design = make_design(baseline_poles=[-45.0, -49.0, -49.9])
    radius = np.max(np.abs(np.linalg.eigvals(baseline_discrete_matrix(design, 1 / 50.0))))
    assert 49.9 / 50.0 <= BASELINE_POLE_DT_LIMIT and radius >= 1.0
    with pytest.raises(DesignError, match='sampled baseline loop is unstable at 50 Hz'):
        check_rate(design, 50.0)


@pytest.mark.parametrize('value, words', [
    ([], 'must have 3 values, got 0'),
    ([float('nan')] * 3, 'finite'),
    ([1.0] * 100000, 'got 100000'),
    ('abc', 'numbers'),
])
def test_value_checks_refuse_empty_nan_and_huge_lists(value, words):
    with pytest.raises(DesignError, match=words):
        check_values('gains', value, 3)


def test_pole_and_gamma_checks():
    with pytest.raises(DesignError, match='negative'):
        check_poles('observer_poles', [-1.0, 0.0], 2)
    with pytest.raises(DesignError, match='gamma values must lie'):
        check_gamma([1.0e308] + [1.0] * 4)
    with pytest.raises(DesignError, match='gamma values must lie'):
        check_gamma([-1.0] + [1.0] * 4)
    assert check_gamma([GAMMA_MAX] * 5).tolist() == [GAMMA_MAX] * 5
