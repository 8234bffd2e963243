"""The replay core: a recorded flight as arrays -> what MRAC-OBA estimated and commanded."""

from mrac_altitude.core.design import GRAVITY, make_design
from mrac_altitude.core.models import augmenter_robust, reference_input_offset
from mrac_altitude.core.replay import RecordedFlight, replay_flight, ReplayConfig, time_within
import numpy as np
import pytest

RATE = 100.0


def hover_flight(mass: float, seconds: float = 6.0, **extra) -> RecordedFlight:
    """Return a vehicle of ``mass`` held still at 1 m by its own autopilot (thrust = m g)."""
    n = int(seconds * RATE)
    t = np.arange(n) / RATE
    return RecordedFlight(t=t, altitude=np.ones(n), vertical_speed=np.zeros(n),
                          thrust_baseline=np.full(n, mass * GRAVITY),
                          thrust_applied=np.full(n, mass * GRAVITY), **extra)


def nominal_config(**kw) -> ReplayConfig:
    design = make_design(nominal_mass=1.51, k1=[0.0, 0.0])
    offset = reference_input_offset('nominal', design)
    return ReplayConfig(design=design, input_offset=offset,
                        robust=augmenter_robust(offset, thrust_limits=(0.0, 100.0)), **kw)


def test_hover_thrust_estimate_finds_the_heavier_vehicle():
    result = replay_flight(hover_flight(1.8), nominal_config())
    assert result.hover_thrust[0] == pytest.approx(1.51 * GRAVITY)     # the prior
    assert result.hover_thrust[-1] == pytest.approx(1.8 * GRAVITY, rel=2e-3)
    assert result.faults == ()
    # u_a would have cancelled the extra weight the nominal model did not expect
    assert result.thrust_adaptive[-1] == pytest.approx((1.8 - 1.51) * GRAVITY, rel=2e-2)


def test_switched_off_means_no_u_a_and_frozen_weights():
    n = int(6.0 * RATE)
    switch = np.ones(n)
    switch[n // 2:] = 0.0
    cfg = nominal_config(transition_time=0.0)
    result = replay_flight(hover_flight(1.8, adaptation_enabled=switch), cfg)
    assert np.all(result.thrust_adaptive[n // 2:] == 0.0)
    assert np.all(result.weights[n // 2:] == result.weights[n // 2])
    assert not result.enabled[-1] and result.enabled[0]


def test_landed_flag_freezes_the_weights():
    n = int(6.0 * RATE)
    landed = np.zeros(n, dtype=bool)
    landed[:n // 2] = True
    result = replay_flight(hover_flight(1.8, landed=landed), nominal_config())
    assert np.all(result.weights[:n // 2] == 0.0)
    assert np.any(result.weights[-1] != 0.0)


def test_gap_restarts_the_observer_at_the_measured_state():
    flight = hover_flight(1.8)
    t = flight.t.copy()
    t[300:] += 1.0                      # a 1 s hole in the recording
    alt = flight.altitude.copy()
    alt[300:] = 2.0
    gapped = RecordedFlight(t=t, altitude=alt, vertical_speed=flight.vertical_speed,
                            thrust_baseline=flight.thrust_baseline)
    result = replay_flight(gapped, nominal_config())
    assert result.ref_altitude[300] == 2.0      # restarted at y, not integrated over the gap


@pytest.mark.parametrize('change, message', [
    ({'t': np.zeros(10)}, 'strictly increasing'),
    ({'altitude': np.r_[np.zeros(9), np.nan]}, 'altitude: non-finite value at sample 9'),
    ({'thrust_baseline': np.zeros(3)}, 'thrust_baseline: 3 samples'),
])
def test_bad_arrays_are_named(change, message):
    base = {'t': np.arange(10) / RATE, 'altitude': np.zeros(10),
            'vertical_speed': np.zeros(10), 'thrust_baseline': np.zeros(10)}
    base.update(change)
    with pytest.raises(ValueError, match=message):
        RecordedFlight(**base)


def test_time_within_band():
    t = np.arange(6.0)
    assert time_within(t, np.array([0.0, 1.0, 0.5, 0.51, 0.5, 0.5]), 0.02) == 2.0
    assert time_within(t, np.array([0.5] * 6), 0.02) == 0.0
    assert time_within(t, np.full(6, np.nan), 0.02) is None
    assert time_within(t, np.array([0.0, np.nan, 0.3, 0.3, 0.3, 0.0]), 0.02, final=0.3) is None
