"""StateIntake and SetpointIntake: stamps, gaps, plausibility, re-anchoring."""

import math

from hypothesis import example, given, settings, strategies as st
from mrac_altitude.core.intake import (IntakeLimits, Rejection, SampleKind, SetpointIntake,
                                       StateIntake, StateSample)
from mrac_altitude.core.units import seconds_to_ns
import pytest

PERIOD = seconds_to_ns(0.004)
T0 = seconds_to_ns(1.0)


def feed(intake, k, now=0, alt=1.0, vz=0.0):
    return intake.offer(T0 + k * PERIOD, alt, vz, now)


def test_stream_gives_new_with_dt_then_repeat():
    intake = StateIntake()
    first = feed(intake, 0)
    assert first.kind is SampleKind.NEW and first.dt == 0.0
    second = feed(intake, 1)
    assert second.kind is SampleKind.NEW and second.dt == pytest.approx(0.004)
    assert feed(intake, 1).kind is SampleKind.REPEAT
    assert intake.rate_hz is None               # known once two steps agree
    assert feed(intake, 2).dt == pytest.approx(0.004)
    assert intake.rate_hz == pytest.approx(250.0)


@pytest.mark.parametrize('alt, vz, stamp, reason', [
    (math.nan, 0.0, T0, 'non-finite altitude'),
    (1.0, math.inf, T0, 'non-finite vertical speed'),
    (1e300, 0.0, T0, 'altitude 1e+300 outside'),
    (1.0, -150.0, T0, 'vertical speed -150 outside'),
    (1.0, 0.0, 0, 'zero or negative stamp'),
    (1.0, 0.0, -5, 'zero or negative stamp'),
    (1.0, 0.0, T0 + seconds_to_ns(2.0), 'in the future'),
])
def test_implausible_values_and_stamps_are_rejected(alt, vz, stamp, reason):
    intake = StateIntake()
    out = intake.offer(stamp, alt, vz, now_ns=T0)
    assert isinstance(out, Rejection) and reason in out.reason
    assert intake.last_ns is None


def test_a_jump_on_the_grid_is_a_gap_taken_at_once():
    intake = StateIntake()
    for k in range(3):
        feed(intake, k)
    out = feed(intake, 80)          # a subscriber that fell behind: its queue dropped 77
    assert out.kind is SampleKind.NEW and out.gap and out.dt == 0.0
    assert feed(intake, 81).dt == pytest.approx(0.004)


def test_an_off_grid_jump_beyond_the_gap_re_anchors_after_three_samples():
    intake = StateIntake()
    for k in range(3):
        feed(intake, k)
    pause = 2 * PERIOD + seconds_to_ns(0.5011)
    outs = [intake.offer(T0 + pause + k * PERIOD, 1.0, 0.0) for k in range(3)]
    assert all(isinstance(o, Rejection) and o.held for o in outs[:2])
    assert outs[2].kind is SampleKind.NEW and outs[2].gap and outs[2].dt == 0.0
    assert 'ahead of the stream' in outs[2].reanchored


def test_a_refused_sample_leaves_a_hole_the_stream_continues_over():
    intake = StateIntake(IntakeLimits(hold_jumps=True))
    for k in range(3):
        feed(intake, k)
    assert isinstance(feed(intake, 3, alt=math.nan), Rejection)
    out = feed(intake, 4)
    assert out.kind is SampleKind.NEW and out.dt == pytest.approx(0.008)


def test_an_outlier_ahead_of_the_stream_is_dropped_and_costs_no_sample():
    intake = StateIntake(IntakeLimits(hold_jumps=True))
    for k in range(5):
        feed(intake, k)
    rogue = intake.offer(T0 + 4 * PERIOD + seconds_to_ns(0.2), 5.0, 0.0)
    assert isinstance(rogue, Rejection) and rogue.held and 'ahead' in rogue.reason
    nxt = feed(intake, 5)
    assert nxt.kind is SampleKind.NEW and nxt.dt == pytest.approx(0.004) and not nxt.gap


def test_without_strict_order_a_jump_is_taken_and_an_outlier_is_left_at_once():
    intake = StateIntake()
    for k in range(5):
        feed(intake, k)
    jump = feed(intake, 7)          # two samples dropped by a full queue: integrated
    assert jump.kind is SampleKind.NEW and jump.dt == pytest.approx(0.012)
    far = intake.offer(T0 + 7 * PERIOD + seconds_to_ns(0.2), 5.0, 0.0)
    assert isinstance(far, Rejection) and far.held       # beyond the gap: held, dropped
    assert feed(intake, 8).dt == pytest.approx(0.004)
    near = intake.offer(T0 + 8 * PERIOD + seconds_to_ns(0.05), 5.0, 0.0)
    assert near.kind is SampleKind.NEW                   # within the gap: taken once
    resumed = feed(intake, 9)       # continues from sample 8: the rogue was the outlier
    assert resumed.kind is SampleKind.NEW and 'outlier' in resumed.reanchored
    assert resumed.dt == pytest.approx(0.004) and not resumed.gap
    assert feed(intake, 10).dt == pytest.approx(0.004) and intake.rate_hz == pytest.approx(250)


def test_an_outlier_accepted_first_is_left_behind_after_three_samples():
    intake = StateIntake()
    assert intake.offer(T0 + seconds_to_ns(0.3), 9.0, 0.0).kind is SampleKind.NEW
    outs = [feed(intake, k) for k in range(3)]
    assert all(isinstance(o, Rejection) for o in outs[:2])
    assert outs[2].kind is SampleKind.NEW and outs[2].gap
    assert 're-anchored' in outs[2].reanchored and 'out of order' in outs[2].reanchored
    assert feed(intake, 3).dt == pytest.approx(0.004)


def test_retries_of_one_stamp_re_anchor_in_lockstep():
    intake = StateIntake()
    intake.offer(T0 + PERIOD // 2, 1.0, 0.0)      # ahead of the plant's grid, accepted first
    outs = [feed(intake, 0) for _ in range(3)]      # the lockstep plant retries sample 0
    assert outs[-1].kind is SampleKind.NEW


def test_limits_refuse_nonsense():
    with pytest.raises(ValueError, match='altitude'):
        IntakeLimits(altitude=0.0)
    with pytest.raises(ValueError, match='reanchor_samples'):
        IntakeLimits(reanchor_samples=0)


def test_setpoint_intake_checks_stamp_range_and_order():
    sp = SetpointIntake()
    assert 'outside' in sp.offer(T0, 1e300)
    assert 'zero' in sp.offer(0, 1.0)
    assert 'future' in sp.offer(T0 + seconds_to_ns(5.0), 1.0, now_ns=T0)
    assert sp.offer(T0, 1.0) is None
    assert 'out of order' in sp.offer(T0 - 1, 2.0)
    assert sp.offer(T0 + 1, 2.0) is None


bad_stamp = st.integers(min_value=-10 ** 10, max_value=10 ** 12)
value = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                  st.floats(min_value=-50.0, max_value=50.0))


@settings(max_examples=300, deadline=None)
# Found by this test: a foreign stamp (1 ns) before a stream twice as fast as its first step.
@example(prefix=[(0, 0.0, 0.0), (1, 0.0, 0.0)], start=19101954, period=9455467, strict=True)
@given(prefix=st.lists(st.tuples(bad_stamp, value, value), max_size=30),
       start=st.integers(min_value=1, max_value=10 ** 12),
       period=st.integers(min_value=seconds_to_ns(0.0002), max_value=seconds_to_ns(0.05)),
       strict=st.booleans())
def test_never_non_finite_and_never_blocked_after_ten_valid_samples(
        prefix, start, period, strict):
    intake = StateIntake(IntakeLimits(hold_jumps=strict))
    for t_ns, alt, vz in prefix:
        out = intake.offer(t_ns, alt, vz)
        if isinstance(out, StateSample):
            assert all(math.isfinite(v) for v in (out.altitude, out.vertical_speed, out.dt))
    # The plant's stream resumes anywhere (also behind the garbage's stamps).
    outs = [intake.offer(start + k * period, 1.0, 0.0, now_ns=start + k * period)
            for k in range(10)]
    assert isinstance(outs[-1], StateSample) and outs[-1].kind is SampleKind.NEW
    for out in outs:
        if isinstance(out, StateSample):
            assert all(math.isfinite(v) for v in (out.altitude, out.vertical_speed, out.dt))


def test_strict_order_continues_the_stream_only_on_its_grid():
    """The issue's rogue: a state 1 ms after the plant's changes nothing in lockstep."""
    period = 4_000_000
    intake = StateIntake(IntakeLimits(hold_jumps=True))
    for k in range(1, 6):
        assert intake.offer(k * period, 1.0, 0.0).kind is SampleKind.NEW
    rogue = intake.offer(5 * period + 1_000_000, 5.0, 0.0)
    assert isinstance(rogue, Rejection) and rogue.held
    nxt = intake.offer(6 * period, 1.0, 0.0)
    assert nxt.kind is SampleKind.NEW and nxt.dt == pytest.approx(0.004) and not nxt.gap
    assert intake.interval_ns == period
    # A refused sample leaves a hole of one interval; the interval stays the plant's.
    assert isinstance(intake.offer(7 * period, float('nan'), 0.0), Rejection)
    assert intake.offer(8 * period, 1.0, 0.0).kind is SampleKind.NEW
    assert intake.interval_ns == period
    assert intake.offer(9 * period, 1.0, 0.0).dt == pytest.approx(0.004)
