"""Cascade baseline, state filter and land detector."""

from mrac_altitude.core.cascade import CascadeController, CascadeGains
from mrac_altitude.core.design import GRAVITY, make_design
from mrac_altitude.core.land_detector import LandDetector, LandDetectorParams
from mrac_altitude.core.options import OptionError, parse_options
from mrac_altitude.core.plant import VerticalPlant
from mrac_altitude.core.state_filter import (accelerometer_noise, kalman_gain, StateFilter,
                                             StateFilterParams)
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

DT = 0.004


def fly_cascade(mass, disturbance_up, seconds=20.0, limits=(None, None)):
    design = make_design()
    ctl = CascadeController(design, thrust_min_up=limits[0], thrust_max_up=limits[1])
    plant = VerticalPlant(lambda t: mass, lambda t: -disturbance_up)
    zs, us = [], []
    for _ in range(int(seconds / DT)):
        u = ctl.step(plant.x, -1.0, DT)
        plant.step(plant.applied_thrust(u, 0.0), DT)
        zs.append(plant.x[0])
        us.append(u)
    return np.array(zs), np.array(us), ctl


def test_cascade_hover_feedforward_and_gains():
    ctl = CascadeController(make_design())
    u = ctl.step(np.array([-1.0, 0.0]), -1.0, DT)      # at the setpoint, at rest
    assert u == pytest.approx(-1.51 * GRAVITY)
    ctl = CascadeController(make_design())
    u = ctl.step(np.array([0.0, 0.0]), -1.0, DT)       # 1 m below: v_sp = 1 m/s, a = 4
    assert u == pytest.approx(-1.51 * (GRAVITY + 4.0))
    ctl = CascadeController(make_design())
    u = ctl.step(np.array([0.0, 0.0]), -10.0, DT)      # far: v_sp limited to 3 m/s
    assert u == pytest.approx(-1.51 * (GRAVITY + 12.0))


def test_cascade_first_sample_and_a_zero_dt_neither_integrate_nor_differentiate():
    # A node knows no sample time at its first sample (dt 0) and passes 0 over a gap:
    # the first sample's answer and state do not depend on dt, and dt = 0 is no error.
    answers = []
    for dt in (0.0, DT, 1.0):
        ctl = CascadeController(make_design())
        answers.append((ctl.step(np.array([0.0, 0.0]), -1.0, dt), ctl.integral))
    assert answers[0] == answers[1] == answers[2] == (pytest.approx(-1.51 * (GRAVITY + 4.0)),
                                                      0.0)
    ctl.step(np.array([0.0, -0.1]), -1.0, DT)
    integral = ctl.integral
    assert integral > 0.0
    u = ctl.step(np.array([0.0, -0.5]), -1.0, 0.0)         # a gap: nothing integrated
    assert ctl.integral == integral and np.isfinite(u)


def test_cascade_integral_removes_an_unknown_mass_and_push():
    z, u, ctl = fly_cascade(1.9, -10.0, seconds=30.0)
    assert z[-1] == pytest.approx(-1.0, abs=1e-3)
    assert -u[-1] == pytest.approx(1.9 * GRAVITY + 10.0, rel=1e-3)


def test_cascade_anti_windup_holds_the_integral_at_a_limit():
    z, u, ctl = fly_cascade(1.51, -100.0, seconds=5.0, limits=(0.0, 40.0))
    assert np.max(-u) == pytest.approx(40.0)
    assert abs(ctl.integral) <= GRAVITY
    free_z, _, free = fly_cascade(1.51, -100.0, seconds=5.0)
    assert abs(free.integral) == pytest.approx(GRAVITY)     # the |I| <= g bound


def test_cascade_gains_are_options():
    g = parse_options('cascade', {'speed_p': 6.0}, CascadeGains)
    assert (g.altitude_p, g.speed_p) == (1.0, 6.0)
    with pytest.raises(OptionError, match='cascade.speed_max_up'):
        parse_options('cascade', {'speed_max_up': 0.0}, CascadeGains)


def test_kalman_gain_is_the_riccati_steady_state():
    p = StateFilterParams(altitude_std=0.01, acceleration_std=0.2)
    k = kalman_gain(p, DT)
    F = np.array([[1.0, DT], [0.0, 1.0]])
    G = np.array([[0.5 * DT ** 2], [DT]])
    H = np.array([[1.0, 0.0]])
    P = solve_discrete_are(F.T, H.T, G @ G.T * 0.04, np.array([[1e-4]]))
    # A fixed point of the Riccati recursion, and stable error dynamics.
    post = P - np.outer(k, H @ P)
    np.testing.assert_allclose(F @ post @ F.T + G @ G.T * 0.04, P, rtol=1e-9)
    assert np.all(np.abs(np.linalg.eigvals((np.eye(2) - np.outer(k, H)) @ F)) < 1.0)


def test_state_filter_estimates_speed_from_noisy_altitude_and_acceleration():
    p = StateFilterParams(altitude_std=0.005, acceleration_std=0.1, seed=4)
    n = 5000
    t = np.arange(n) * DT
    z = -np.sin(t)                    # NED: altitude sin t
    w = -np.cos(t)
    accel = (np.diff(w, prepend=w[0]) / DT) + accelerometer_noise(p, n)
    z_meas = z + 0.005 * np.random.default_rng(5).standard_normal(n)
    f = StateFilter(p, DT)
    est = np.array([f.step(zm, a) for zm, a in zip(z_meas, accel)])
    tail = slice(n // 2, None)
    assert np.sqrt(np.mean((est[tail, 0] - z[tail]) ** 2)) < 0.005 / 2     # smoothed
    assert np.sqrt(np.mean((est[tail, 1] - w[tail]) ** 2)) < 0.05
    assert np.array_equal(accelerometer_noise(p, 10), accelerometer_noise(p, 10))


def test_land_detector_takeoff_and_landing():
    det = LandDetector(1.51)
    hover = 1.51 * GRAVITY
    assert det.landed
    assert det.update(0.5 * hover, 0.0, DT)              # below takeoff share: still landed
    assert det.update(1.0 * hover, 0.0, DT)              # exactly hover: not yet
    assert not det.update(1.01 * hover, 0.0, DT)         # above hover: in air
    for _ in range(int(0.9 / DT)):                       # low thrust, still: 0.9 s not yet
        assert not det.update(0.2 * hover, 0.0, DT)
    for _ in range(int(0.2 / DT)):
        det.update(0.2 * hover, 0.0, DT)
    assert det.landed
    assert not det.update(0.0, 0.6, DT)                   # moving: in air again
    det2 = LandDetector(1.51, LandDetectorParams(trigger_time=0.5))
    det2.update(1.1 * hover, 0.0, DT)
    for _ in range(int(0.4 / DT)):
        det2.update(0.1 * hover, 0.0, DT)
    det2.update(0.1 * hover, 0.8, DT)                     # motion resets the timer
    for _ in range(int(0.4 / DT)):
        assert not det2.update(0.1 * hover, 0.0, DT)
    with pytest.raises(OptionError, match='land_thrust_share'):
        parse_options('land_detector', {'land_thrust_share': 2.0}, LandDetectorParams)
