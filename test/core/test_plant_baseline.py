"""Plant integration and the baseline controller."""

from mrac_altitude.core.baseline import BaselineController
from mrac_altitude.core.design import GRAVITY, make_design
from mrac_altitude.core.plant import clip_thrust_ned, SensorNoise, step_plant, VerticalPlant
from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import pytest


def test_plant_free_fall_and_hover_are_exact():
    x = step_plant(np.array([0.0, 0.0]), 0.0, 1.0, 0.0, lambda t: 1.5, lambda t: 0.0)
    np.testing.assert_allclose(x, [0.5 * GRAVITY, GRAVITY], rtol=1e-12)   # falls down (+z)
    x = step_plant(np.array([-1.0, 0.0]), 0.0, 1.0, -1.5 * GRAVITY, lambda t: 1.5,
                   lambda t: 0.0)
    np.testing.assert_allclose(x, [-1.0, 0.0], atol=1e-12)


def test_plant_integrates_a_time_varying_force_exactly_with_rk4():
    # w' = g + d(t)/m with d = -m g + t: w = t^2 / 2, z = t^3 / 6 (RK4 is exact here).
    m = 2.0
    x = step_plant(np.zeros(2), 0.0, 2.0, 0.0, lambda t: m, lambda t: -m * GRAVITY + m * t, 3)
    np.testing.assert_allclose(x, [8.0 / 6.0, 2.0], rtol=1e-12)


def test_thrust_limits_and_plant_validation():
    assert clip_thrust_ned(-100.0, 0.0, 40.0) == -40.0
    assert clip_thrust_ned(+5.0, 0.0, 40.0) == 0.0
    with pytest.raises(ValueError):
        VerticalPlant(lambda t: 1.0, lambda t: 0.0, substeps=0)
    assert np.all(SensorNoise().measure(np.array([1.0, 2.0])) == [1.0, 2.0])
    a = SensorNoise(0.01, 0.1, seed=3).measure(np.zeros(2))
    b = SensorNoise(0.01, 0.1, seed=3).measure(np.zeros(2))
    assert np.all(a == b) and np.all(a != 0.0)


def test_baseline_alone_tracks_with_zero_steady_state_error():
    # Unknown mass and a constant push: the integral removes the offset.
    sc = parse_scenario({'duration': 15.0, 'rate_hz': 250.0,
                         'setpoint': [[0.0, 1.0], [3.0, 1.0], [3.0, 2.0]],
                         'mass': [[0.0, 1.9]], 'disturbance': [[0.0, -10.0]],
                         'adaptation': False})
    r = simulate(sc)
    assert np.all(r.thrust_adaptive == 0.0)
    assert abs(r.x[-1, 0] - (-2.0)) < 1e-6
    assert abs(r.thrust_baseline[-1] - (-(1.9 * GRAVITY + 10.0))) < 1e-4


def test_baseline_starts_at_hover_trim():
    ctl = BaselineController(make_design())
    u = ctl.step(np.array([0.0, 0.0]), -1.0, 0.004)
    assert u == pytest.approx(-1.51 * GRAVITY)


def test_anti_windup_stops_integrating_in_saturation():
    design = make_design()
    ctl = BaselineController(design, thrust_min_up=0.0, thrust_max_up=20.0)
    free = BaselineController(design)
    x = np.array([0.0, 0.0])
    for _ in range(1000):     # 4 s far below a 10 m setpoint, saturated
        u = ctl.step(x, -10.0, 0.004)
        free.step(x, -10.0, 0.004)
    assert u == -20.0
    assert abs(ctl.state.integral) < abs(free.state.integral) / 10.0
