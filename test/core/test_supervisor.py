"""Timing guard rules: lag beyond the delay margin fades u_a out, hysteresis brings it back."""

import math

from mrac_altitude.core.supervisor import (applied_lag, delay_margin_of, GuardConfig,
                                           interruption, NEVER_APPLIED, PeriodStats,
                                           PlantShare, resumed_share, STALL_GRACE_S,
                                           stall_made, TimingGuard)
import pytest

MARGIN = 0.008
DT = 0.004


def run(guard, lags, t0=0.0):
    """Feed one lag per sample; return the list of engaged flags."""
    return [guard.observe(t0 + k * DT, lag, 'applied lag').engaged for k, lag in enumerate(lags)]


def test_isolated_late_samples_do_not_trip_but_a_run_does():
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=3, window=25, resume_after=1.0))
    lags = [0.0] * 10 + [0.02] + [0.0] * 30 + [0.02] + [0.0] * 30
    assert all(run(guard, lags))            # 2 late in any 25: stays engaged
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=3, window=25, resume_after=1.0))
    flags = run(guard, [0.0] * 5 + [0.012, 0.0, 0.012, 0.004, 0.012])
    assert flags[:9] == [True] * 9 and flags[9] is False
    assert guard.trips == 1 and 'applied lag 12.0 ms' in guard.reason
    assert '8.0 ms' in guard.reason


def test_margin_itself_is_not_late_and_nan_or_never_applied_is():
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=1, window=1))
    assert guard.observe(0.0, MARGIN, 'state age').engaged
    assert not guard.observe(0.004, math.nan, 'state age').engaged
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=1, window=1))
    d = guard.observe(0.0, NEVER_APPLIED, 'applied lag')
    assert not d.engaged and d.changed and 'never applied' in d.reason


def test_resumes_only_after_resume_after_seconds_without_a_late_sample():
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=2, window=5, resume_after=0.5))
    run(guard, [0.02, 0.02])
    assert not guard.engaged
    t_last_late = DT
    # good samples, but one late one at 0.3 s restarts the hold
    flags = []
    for k in range(1, 400):
        t = t_last_late + k * DT
        lag = 0.02 if abs(t - 0.3) < DT / 2 else 0.0
        flags.append((t, guard.observe(t, lag, 'applied lag')))
    resumed = [t for t, d in flags if d.changed and d.engaged]
    assert len(resumed) == 1
    assert resumed[0] == pytest.approx(0.3 + 0.5, abs=DT)
    assert guard.reason == ''


def test_resuming_adapts_first_with_u_a_held_out_then_fades_u_a_in():
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=1, window=5, resume_after=1.0))
    d = guard.observe(0.0, 0.02, 'applied lag')
    assert (d.engaged, d.adapting, d.changed) == (False, False, True)
    stages = {}
    for k in range(1, 300):
        d = guard.observe(k * DT, 0.0, 'applied lag')
        if d.changed:
            stages[(d.engaged, d.adapting)] = k * DT
    # adaptation after adapt_share (0.5) of resume_after, u_a only after all of it
    assert stages[(False, True)] == pytest.approx(0.5, abs=DT / 2)
    assert stages[(True, True)] == pytest.approx(1.0, abs=DT / 2)
    # a late sample while warming up freezes the weights again at once
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=1, window=5, resume_after=1.0))
    guard.observe(0.0, 0.02, 'applied lag')
    assert guard.observe(0.6, 0.0, 'applied lag').adapting
    d = guard.observe(0.7, 0.02, 'applied lag')
    assert (d.engaged, d.adapting, d.changed) == (False, False, True)
    assert not guard.interrupt(2.0, 'no state sample for 2.000 s').adapting


def test_config_refuses_nonsense():
    with pytest.raises(ValueError, match='delay_margin'):
        GuardConfig(0.0)
    with pytest.raises(ValueError, match='trip_count'):
        GuardConfig(MARGIN, trip_count=30, window=25)
    with pytest.raises(ValueError, match='resume_after'):
        GuardConfig(MARGIN, resume_after=-1.0)
    with pytest.raises(ValueError, match='adapt_share'):
        GuardConfig(MARGIN, adapt_share=1.5)


def test_applied_lag_from_the_plants_report():
    ns = 4_000_000
    assert applied_lag(9 * ns, 6 * ns, 'pair') == pytest.approx(0.012)
    assert applied_lag(9 * ns, 9 * ns, 'pair') == 0.0
    assert applied_lag(9 * ns, 8 * ns, 'baseline') == NEVER_APPLIED     # u_a too late
    assert applied_lag(9 * ns, 0, 'none') is None


def test_period_stats_median_max_and_reset():
    stats = PeriodStats()
    assert stats.take() is None
    for v in (0.001, 0.002, 0.010, math.inf):
        stats.add(v)
    p50, peak, n = stats.take()
    assert p50 == pytest.approx(0.002) and peak == math.inf and n == 4
    assert stats.take() is None


def test_delay_margin_from_the_design_or_a_stated_fallback():
    class WithMargin:
        delay_margin = 0.024

    class WithSamples:
        delay_margin_samples = 6

    assert delay_margin_of(WithMargin(), 250.0) == (0.024, 'design')
    assert delay_margin_of(WithSamples(), 250.0) == (pytest.approx(0.024), 'design')
    margin, source = delay_margin_of(object(), 250.0)
    assert margin == pytest.approx(0.004) and 'fallback' in source


def test_an_interruption_disengages_at_once_and_resumes_after_the_hold():
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=3, window=25, resume_after=0.5))
    d = guard.interrupt(10.0, 'no state sample for 2.000 s')
    assert d.changed and not d.engaged and guard.reason.startswith('no state sample')
    assert not guard.observe(10.3, 0.0, 'applied lag').engaged
    d = guard.observe(10.5, 0.0, 'applied lag')
    assert d.engaged and d.changed


def test_a_cold_start_is_proven_by_one_window_of_on_time_observations():
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=3, window=5, resume_after=10.0))
    decision = guard.prove('start')
    assert not decision.engaged and not decision.adapting and guard.proving
    times = iter(0.004 * k for k in range(100))
    for _ in range(3):
        assert not guard.observe(next(times), 0.0, 'applied lag').engaged
    assert not guard.observe(next(times), 2 * MARGIN, 'applied lag').engaged   # restarts
    for _ in range(4):
        assert not guard.observe(next(times), 0.0, 'applied lag').engaged
    decision = guard.observe(next(times), 0.0, 'applied lag')
    # The fifth in a row, long before resume_after (10 s): engaged and adapting.
    assert decision.engaged and decision.adapting and decision.changed
    assert not guard.proving


def test_an_interruption_during_the_proof_needs_the_full_resume():
    guard = TimingGuard(GuardConfig(MARGIN, trip_count=3, window=5, resume_after=1.0))
    guard.prove('start')
    guard.interrupt(0.0, 'no state sample for 0.2 s')
    assert not guard.proving
    assert not any(guard.observe(0.004 * k, 0.0, 'applied lag').engaged for k in range(1, 200))
    assert guard.observe(1.0, 0.0, 'applied lag').engaged


def test_interruption_is_a_stamp_gap_or_idle_wall_time_never_an_offset_clock():
    # a 2 s link cut whose held samples come back without a gap in their stamps:
    # the augmenter answered nothing for 2 s of wall time
    assert interruption(0.004, 2.0, 0.1) == 'no state sample answered for 2.000 s'
    # a gap in the stamps (the plant paused, samples lost)
    assert interruption(0.3, 0.001, 0.1) == 'no state sample for 0.300 s'
    # steady samples answered every 4 ms: nothing, however far the sample clock lags
    # wall time (the rule takes no age, so a plant that slipped 144 ms cannot trip it)
    assert interruption(0.004, 0.004, 0.1) is None
    # lockstep (no wall time), or the first sample (nothing answered yet)
    assert interruption(0.004, None, 0.1) is None
    assert interruption(None, None, 0.1) is None
    assert interruption(0.1, 0.1, 0.1) is None          # at the timeout is not beyond it


def test_plant_share_follows_the_plants_hold_and_fade():
    share = PlantShare(1.0, hold_s=0.0)
    assert share.report(0, 'baseline') == 0.0               # no pair yet: nothing held
    assert share.report(10 ** 9, 'pair') == 1.0
    assert share.report(10 ** 9, 'held') == 1.0              # the whole pair held
    assert share.report(10 ** 9 + 250_000_000, 'baseline') == pytest.approx(0.75)
    assert share.report(10 ** 9 + 2 * 10 ** 9, 'baseline') == 0.0
    # The default holds it whole over 2.5 s of newer u_b, then fades it over 1 s.
    share = PlantShare(1.0)
    assert share.report(10 ** 9, 'pair') == 1.0
    assert share.report(10 ** 9 + 2 * 10 ** 9, 'baseline') == 1.0
    assert share.report(10 ** 9 + 3 * 10 ** 9, 'baseline') == pytest.approx(0.5)


def test_u_a_resumes_from_what_the_plant_applied():
    # A stalled baseline (states kept coming): the plant held the pair, u_a goes on.
    assert resumed_share(1.0, starved_s=0.01, stamp_gap_s=0.5, timeout_s=0.1) == 1.0
    # A frozen plant: one sample further, nothing flown meanwhile.
    assert resumed_share(1.0, 2.0, 0.004, 0.1, interval_s=0.004) == 1.0
    # This augmenter frozen (no states) for 0.5 s while the baseline flew on: the plant
    # held u_a whole (its hold, 2.5 s); without the hold it faded to half.
    assert resumed_share(1.0, 0.5, 0.504, 0.1, interval_s=0.004) == 1.0
    assert resumed_share(1.0, 0.5, 0.504, 0.1, interval_s=0.004,
                         hold_s=0.0) == pytest.approx(0.5)
    assert resumed_share(1.0, 3.0, 3.004, 0.1, interval_s=0.004) == pytest.approx(0.5)
    # The plant's reports win when they say less.
    assert resumed_share(0.2, 0.5, 0.104, 0.1, interval_s=0.004) == pytest.approx(0.2)


def test_a_fault_soon_after_an_interruption_is_the_stalls():
    assert stall_made(0.5) and stall_made(0.0)
    assert not stall_made(None)                 # no interruption: the law's
    assert not stall_made(STALL_GRACE_S + 0.1)  # long after it: the law's


def test_held_intervals_are_no_timing_observation():
    assert applied_lag(10, 10, 'held') is None
    assert applied_lag(10, 10, 'baseline') == NEVER_APPLIED
