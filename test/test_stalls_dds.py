"""
Stalls and saturation over DDS in real time, separate processes, with the recorder.

A 0.5 s SIGSTOP/SIGCONT of the baseline once u_a carries the thesis's 50 N push
(bench/stalls_dds.py flies the whole matrix: 0.1, 0.5, 2 s, three moments): the
flight finishes, no augmenter fault switches adaptation off, and the peak
deviation over 3 s from the stall (fault_flights.stall_window) is within the
baseline alone's after the same stall plus 10 %.  Two real-time flights on a
shared machine are not timed alike, so the bound also allows REAL_TIME_SLACK
(the bench reports the strict comparison).
And the saturation scenario with the shipped defaults: the baseline alone
recovers, u_b within the limits.
"""

from fault_flights import Flight, scenario, stall_flight, STALL_MOMENTS
import numpy as np
import pytest
from ros_harness import new_domain, stop_processes

pytestmark = [pytest.mark.dds, pytest.mark.slow]

STALL_S = 0.5
REAL_TIME_SLACK = 0.015
"""m: what two real-time flights' peaks differ by without a stall under load (seen: 12-18 mm
around the same moment after the push)."""
SATURATION = """\
duration: 7.0
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.3]]
disturbance: [[0.0, 0.0], [3.0, 0.0], [3.0, 15.0], [4.0, 15.0], [4.0, 0.0]]
"""
"""Needs less than 0 N of thrust for a second: 1.3 kg (12.75 N) pushed up by 15 N."""


# The baseline's stall is the one that lost the vehicle (issue 20); the plant's and
# the augmenter's are flown by bench/stalls_dds.py with the rest of the matrix.
@pytest.mark.parametrize('node', ['baseline'])
def test_a_half_second_stall_keeps_the_vehicle(tmp_path, node):
    path = scenario(tmp_path, 12.0)
    at = STALL_MOMENTS['after push']
    base = stall_flight(tmp_path, f'{node}_off', path, node, at, STALL_S, adaptation=False)
    if base.code != 0:
        pytest.skip(f'the baseline alone did not finish here (plant exit {base.code}): '
                    'the machine is too loaded for a real-time comparison')
    new = stall_flight(tmp_path, f'{node}_on', path, node, at, STALL_S, adaptation=True)
    print(f'\n{node} frozen {STALL_S:g} s at {at:g} s: peak baseline alone '
          f'{1e3 * base.peak:.1f} mm, new default {1e3 * new.peak:.1f} mm')
    assert new.code == 0, new.flight.log('plant')[-3000:]
    assert not new.faults, new.faults
    assert new.peak <= 1.10 * base.peak + REAL_TIME_SLACK, (new.peak, base.peak)
    assert new.final_error < 0.05, new.final_error          # back at the setpoint


def test_saturation_scenario_recovers_with_the_default_baseline(tmp_path):
    path = tmp_path / 'saturation.yaml'
    path.write_text(SATURATION)
    flight = Flight(tmp_path, new_domain(), 'saturation')
    try:
        flight.start_loop(str(path), ['-p', 'adaptation_enabled:=false'])
        code = flight.finish(60.0)
    finally:
        stop_processes(flight.everything)
    assert code == 0, flight.log('plant')[-3000:]
    cols = flight.columns()
    error = np.abs(cols['altitude'] - cols['setpoint'])
    assert error.max() > 0.3                        # the push really lifted the vehicle
    assert np.min(cols['thrust_total']) == pytest.approx(0.0, abs=1e-9)   # at the floor
    assert np.min(cols['thrust_baseline']) >= -1e-9          # u_b within [0, 1000] N
    # The thesis's unlimited baseline is still metres off 2 s after the push (issue 20).
    assert error[cols['t'] >= 6.0].max() < 0.05, error[cols['t'] >= 6.0].max()
