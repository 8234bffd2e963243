"""Nonlinear vehicle: rotor lag, thrust limits, ground contact, ground effect, drag."""

from mrac_altitude.core.design import GRAVITY
from mrac_altitude.core.options import OptionError, parse_options
from mrac_altitude.core.vehicle import (ground_effect_ratio, NonlinearVehicle,
                                        rotor_speed_command, rotor_thrust, VehicleParams)
import numpy as np
import pytest

P = VehicleParams()
M = 1.51


def vehicle(mass=M, disturbance=0.0, **params):
    return NonlinearVehicle(lambda t: mass, lambda t: disturbance, VehicleParams(**params))


def test_defaults_are_the_documented_quad():
    assert P.thrust_min_up == pytest.approx(0.6)
    assert P.thrust_max_up == pytest.approx(79.35)
    hover = np.sqrt(M * GRAVITY / (4 * P.thrust_coefficient))
    assert hover == pytest.approx(496.9, abs=0.1)


def test_rotor_speed_follows_a_first_order_lag():
    v = vehicle(ground_effect=0.0)
    target = float(rotor_speed_command(40.0, v.params))
    dt = 0.001
    for _ in range(30):      # one time constant (30 ms)
        v.step(-40.0, dt)
    w0 = P.rotor_speed_min
    expected = target + (w0 - target) * np.exp(-1.0)
    assert v.rotor_speed == pytest.approx(expected, rel=1e-6)


def test_thrust_saturates_at_the_per_rotor_limits():
    assert rotor_speed_command(1e6, P) == pytest.approx(P.rotor_speed_max)
    assert rotor_speed_command(-5.0, P) == pytest.approx(P.rotor_speed_min)
    v = vehicle()
    for _ in range(1000):
        v.step(-1e4, 0.004)
    assert v.rotor_speed == pytest.approx(P.rotor_speed_max, rel=1e-9)
    assert v.applied_thrust(-1e4, 0.0) == pytest.approx(-P.thrust_max_up)
    assert v.applied_thrust(+3.0, 0.0) == pytest.approx(-P.thrust_min_up)


def test_starts_landed_and_never_sinks_below_ground():
    v = vehicle(disturbance=200.0)      # pushed down hard, rotors at idle
    assert v.x.tolist() == [0.0, 0.0]
    for _ in range(500):
        v.step(0.0, 0.004)
        assert v.x[0] <= 0.0 and v.x[1] <= 0.0
    assert v.x.tolist() == [0.0, 0.0]


def test_touchdown_is_inelastic_and_stays_on_the_ground():
    v = vehicle()
    v.x = np.array([-2.0, 0.0])          # 2 m up, idle thrust: falls
    for _ in range(1500):
        v.step(0.0, 0.004)
        assert v.x[0] <= 0.0
    assert v.x.tolist() == [0.0, 0.0]


def test_hover_thrust_lifts_off_and_ground_effect_helps_near_the_ground():
    assert float(ground_effect_ratio(0.0, P)) == pytest.approx(
        1.0 / (1.0 - (0.127 / 0.4) ** 2))
    assert float(ground_effect_ratio(10.0, P)) == pytest.approx(1.0, abs=1e-4)
    assert float(ground_effect_ratio(-1.0, P)) == pytest.approx(4.0 / 3.0)
    omega = 500.0
    assert float(rotor_thrust(omega, 0.0, P)) > float(rotor_thrust(omega, 1.0, P))
    # 0.97 of the weight out of ground effect: lifts off in ground effect, then settles
    # where the ground effect makes up the difference (below 0.2 m).
    v = vehicle()
    for _ in range(2500):
        v.step(-0.97 * M * GRAVITY, 0.004)
    assert -0.2 < v.x[0] < -0.01


def test_drag_opposes_motion():
    fast = vehicle(drag_coefficient=0.5)
    free = vehicle(drag_coefficient=0.0)
    for v in (fast, free):
        v.x = np.array([-100.0, 0.0])
        for _ in range(250):
            v.step(0.0, 0.004)
    assert 0.0 < fast.x[1] < free.x[1]
    assert free.x[1] == pytest.approx(GRAVITY * 1.0 - P.thrust_min_up / M, rel=1e-3)


def test_array_inputs_match_scalars():
    omega = np.array([100.0, 500.0, 900.0])
    alt = np.array([0.0, 0.3, 5.0])
    expected = [float(rotor_thrust(o, a, P)) for o, a in zip(omega, alt)]
    np.testing.assert_allclose(rotor_thrust(omega, alt, P), expected, rtol=0, atol=0)


@pytest.mark.parametrize('data, key', [
    ({'rotor_time_constant': 0.0}, 'vehicle.rotor_time_constant'),
    ({'rotor_count': 4.5}, 'vehicle.rotor_count'),
    ({'colour': 1}, 'colour'),
    ({'rotor_speed_min': 2000.0}, 'rotor_speed_min'),
    ({'ground_effect': 2.0}, 'vehicle.ground_effect'),
    ({'drag_coefficient': 'high'}, 'vehicle.drag_coefficient'),
])
def test_bad_vehicle_options_name_the_key(data, key):
    with pytest.raises(OptionError, match=key):
        parse_options('vehicle', data, VehicleParams)


def test_vehicle_options_parse():
    p = parse_options('vehicle', {'rotor_time_constant': 0.05, 'rotor_count': 6},
                      VehicleParams)
    assert (p.rotor_time_constant, p.rotor_count, p.rotor_radius) == (0.05, 6, 0.127)
    assert parse_options('vehicle', None, VehicleParams) == P
