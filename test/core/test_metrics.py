"""Metrics on synthetic signals with known answers, and against python-control."""

import control
from mrac_altitude.core.analysis import analyse_flight
from mrac_altitude.core.design import make_design
from mrac_altitude.core.metrics import (disturbance_metrics, peak_abs, rms, segments,
                                        SETTLING_BAND, step_metrics)
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import pytest


def test_first_order_step():
    tau = 0.5
    t = np.linspace(0.0, 10.0, 100001)
    y = 2.0 * (1.0 - np.exp(-t / tau))
    m = step_metrics(t, y, 0.0, 0.0, 2.0)
    assert m.rise_time == pytest.approx(tau * np.log(9.0), abs=1e-3)
    assert m.settling_time == pytest.approx(tau * np.log(50.0), abs=1e-3)
    assert m.overshoot_pct == 0.0
    assert abs(m.steady_state_error) < 1e-6


def test_second_order_step_overshoot():
    zeta, wn = 0.3, 4.0
    wd = wn * np.sqrt(1 - zeta ** 2)
    t = np.linspace(0.0, 15.0, 150001)
    y = 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta ** 2)
                                        * np.sin(wd * t))
    m = step_metrics(t, y, 0.0, 0.0, 1.0)
    expected = 100.0 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta ** 2))
    assert m.overshoot_pct == pytest.approx(expected, abs=0.01)
    assert 2.0 < m.settling_time < 4.0 / (zeta * wn) + 0.5


def test_disturbance_bump_peak_and_recovery():
    t = np.linspace(0.0, 10.0, 10001)
    dev = np.where(t >= 2.0, 0.1 * np.exp(-(t - 2.0)), 0.0)   # 10 cm, decays
    m = disturbance_metrics(t, 1.0 - dev, np.ones_like(t), 2.0)
    assert m.peak_deviation == pytest.approx(0.1, abs=1e-9)
    assert m.recovery_time == pytest.approx(np.log(5.0), abs=2e-3)   # 0.1 e^-t = 0.02


def test_rms_peak_and_segments():
    assert rms(np.array([3.0, -3.0])) == 3.0
    assert rms(np.array([3.0, np.nan, -3.0])) == 3.0      # gaps in a bag are left out
    assert peak_abs(np.array([1.0, -4.0])) == 4.0
    t = np.arange(6.0)
    assert segments(t, np.array([1, 1, 0, 0, 0, 1])) == [
        (0.0, 1.0, True), (2.0, 4.0, False), (5.0, 5.0, True)]


def test_analyse_flight_splits_by_adaptation_and_finds_steps():
    t = np.linspace(0.0, 20.0, 2001)
    sp = np.ones_like(t)
    alt = 1.0 - np.where(t >= 5.0, 0.05 * np.exp(-(t - 5.0)), 0.0) \
        - np.where(t >= 15.0, 0.2 * np.exp(-(t - 15.0)), 0.0)
    cols = {'t': t, 'altitude': alt, 'setpoint': sp, 'ref_altitude': sp,
            'thrust_adaptive': np.where(t < 10.0, 1.0, 0.0),
            'adaptation_enabled': (t < 10.0).astype(float),
            'disturbance': np.where((t >= 5.0) & (t < 10.0), -50.0, 0.0)
            + np.where(t >= 15.0, -50.0, 0.0)}
    segs = analyse_flight(cols)
    assert [s['adaptation'] for s in segs] == [True, False]
    assert segs[0]['disturbance_steps'][0]['peak_deviation'] == pytest.approx(0.05, abs=1e-3)
    assert segs[1]['disturbance_steps'][-1]['peak_deviation'] == pytest.approx(0.2, abs=1e-3)
    assert segs[0]['rms_thrust_adaptive'] == 1.0 and segs[1]['peak_thrust_adaptive'] == 0.0


def _step_info(t, y, t_step, initial, final, t_end=np.inf):
    """python-control's step_info on the same window, shifted to start at 0 from 0."""
    sel = (t >= t_step) & (t <= t_end)
    return control.step_info(y[sel] - initial, T=t[sel] - t_step, yfinal=final - initial,
                             SettlingTimeThreshold=SETTLING_BAND, RiseTimeLimits=(0.1, 0.9))


def _assert_same(ours, info):
    assert ours.rise_time == pytest.approx(info['RiseTime'], abs=1e-12)
    assert ours.settling_time == pytest.approx(info['SettlingTime'], abs=1e-12)
    assert ours.overshoot_pct == pytest.approx(info['Overshoot'], abs=1e-9)


def test_step_metrics_agree_with_python_control_on_an_lti_response():
    # The baseline on the thesis's reference model: z_ref -> z, a third-order system.
    d = make_design()
    a1 = np.block([[d.Ar, np.zeros((2, 1))], [np.array([[1.0, 0.0, 0.0]])]])
    b1 = np.vstack([d.Br, [[0.0]]])
    closed = control.ss(a1 - b1 @ d.Kt.reshape(1, 3), [[0.0], [0.0], [-1.0]],
                        [[1.0, 0.0, 0.0]], [[0.0]])
    t = np.linspace(0.0, 4.0, 40001)
    y = control.step_response(closed, t).outputs
    ours = step_metrics(t, y, 0.0, 0.0, 1.0)
    _assert_same(ours, control.step_info(y, T=t, yfinal=1.0))
    assert 0.3 < ours.rise_time < 1.0 and ours.settling_time > ours.rise_time


def test_step_metrics_agree_with_python_control_on_a_simulated_flight():
    # The core's own closed loop with adaptation and a vehicle heavier than nominal:
    # a 1 m step up at t = 0, then a 0.5 m step down at t = 3 s, at 250 Hz.
    scenario = parse_scenario({'duration': 7.0, 'rate_hz': 250.0,
                               'setpoint': [[0.0, 1.0], [3.0, 1.0], [3.0, 0.5]],
                               'mass': [[0.0, 1.8]], 'disturbance': [[0.0, 0.0]]})
    result = simulate(scenario)
    t, altitude = result.t, -result.x[:, 0]
    for t_step, t_end, initial, final in ((0.0, 3.0, 0.0, 1.0), (3.0, 7.0, 1.0, 0.5)):
        ours = step_metrics(t, altitude, t_step, initial, final, t_end)
        _assert_same(ours, _step_info(t, altitude, t_step, initial, final, t_end))
        assert ours.rise_time is not None and ours.settling_time is not None


@pytest.mark.parametrize('zeta', [0.2, 0.7, 1.5])
def test_step_metrics_agree_with_python_control_over_damping(zeta):
    t = np.linspace(0.0, 12.0, 24001)
    y = control.step_response(control.tf([4.0], [1.0, 4.0 * zeta, 4.0]), t).outputs
    y = 0.3 + 2.0 * y       # from 0.3 to 2.3, starting at t = 0
    _assert_same(step_metrics(t, y, 0.0, 0.3, 2.3), _step_info(t, y, 0.0, 0.3, 2.3))
