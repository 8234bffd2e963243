"""PX4 ULog source: the five real logs of ../shared/realulogs, the thrust mapping, bad files."""

from pathlib import Path

from mrac_altitude.core.design import GRAVITY
from mrac_altitude.io.ulog import load_ulog, thrust_newton, thrust_normalised, UlogError
import numpy as np
import pytest
from shared_data import shared_dir

REALULOGS = shared_dir('realulogs')
GROUND_LOGS = ('sample.ulg', 'sample_appended_multiple.ulg', 'sample_log_small.ulg',
               'sample_logging_tagged_and_default_params.ulg')
FLIGHT_LOG = REALULOGS / 'sample_px4_events.ulg'


def real(name: str) -> Path:
    path = REALULOGS / name
    if not path.is_file():
        pytest.skip(f'{path} not present (the real ULogs of ../shared/realulogs)')
    return path


def test_thrust_mapping_is_linear_through_hover():
    assert thrust_newton(0.5, 0.5, 1.5) == pytest.approx(1.5 * GRAVITY)
    assert thrust_newton(0.25, 0.5, 1.5) == pytest.approx(0.75 * GRAVITY)
    x = np.linspace(0.0, 1.0, 7)
    assert thrust_normalised(thrust_newton(x, 0.45, 2.0), 0.45, 2.0) == pytest.approx(x)


def test_the_thrust_curve_of_thr_mdl_fac_keeps_hover_at_the_weight():
    # PX4's quadratic share: hover still makes m g, full command the curve's T_max.
    assert thrust_newton(0.45, 0.45, 2.0, 0.6) == pytest.approx(2.0 * GRAVITY)
    full = thrust_newton(1.0, 0.45, 2.0, 0.6)
    assert full == pytest.approx(2.0 * GRAVITY / (0.4 * 0.45 + 0.6 * 0.45 ** 2))
    assert thrust_newton(0.2, 0.45, 2.0, 0.6) < 0.2 / 0.45 * 2.0 * GRAVITY   # below linear
    for u in (0.1, 0.45, 0.9):
        assert thrust_normalised(thrust_newton(u, 0.45, 2.0, 0.6), 0.45, 2.0, 0.6) == \
            pytest.approx(u)


def test_the_flight_log_reads_its_airborne_segment():
    u = load_ulog(real('sample_px4_events.ulg'), 100.0, 1.51)
    assert u.segment == pytest.approx((16.74, 28.132), abs=1e-3)
    assert len(u.segments) == 1
    assert 9.0 < u.position_rate_hz < 10.5
    assert u.thrust_source == 'vehicle_thrust_setpoint xyz[2]'
    assert u.hover_share == 0.5
    f = u.flight
    assert np.diff(f.t) == pytest.approx(0.01)
    # climb to about 2.2 m (ENU: NED z -2.2), thrust up about hover in the air
    assert 2.0 < f.altitude.max() < 2.3
    assert np.median(thrust_normalised(f.thrust_baseline, 0.5, 1.51)[200:900]) == \
        pytest.approx(0.49, abs=0.02)
    valid = np.isfinite(u.px4_hover)
    assert 0.47 < np.nanmedian(u.px4_hover) < 0.5 and valid.sum() > 10
    assert f.landed[0] and not f.landed[500]


@pytest.mark.parametrize('name', GROUND_LOGS)
def test_ground_logs_say_no_airborne_segment(name):
    with pytest.raises(UlogError, match='no airborne segment: landed throughout') as info:
        load_ulog(real(name), 100.0, 1.51)
    assert '\n' not in str(info.value)


@pytest.mark.parametrize('size, message', [
    (10, r'not a readable ULog \(pyulog: Invalid file format \(Header too short\)\)'),
    (1000, r'the ULog holds no data \(truncated\? pyulog: File corruption detected'),
])
def test_truncated_ulog_is_one_line(tmp_path, size, message):
    cut = tmp_path / 'cut.ulg'
    cut.write_bytes(real('sample_px4_events.ulg').read_bytes()[:size])
    with pytest.raises(UlogError, match=message) as info:
        load_ulog(cut, 100.0, 1.51)
    assert '\n' not in str(info.value)
