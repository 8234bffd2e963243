"""The plant's answer rule: pairing, hold, timeout, delay, drop and stamps it never published."""

from mrac_altitude.core.answers import (AnswerRule, choose_answers, DEFAULT_ADAPTIVE_HOLD,
                                        HISTORY_MARGIN_NS, Verdict)
from mrac_altitude.core.scenario import Faults
from mrac_altitude.core.units import NS_PER_S, ns_to_seconds
import numpy as np
import pytest

PERIOD = 4_000_000          # 250 Hz in ns
T0 = NS_PER_S               # lockstep starts at 1 s


def stamp(k: int) -> int:
    return T0 + k * PERIOD


def u_b(k: int) -> float:
    return -10.0 - k        # distinct per sample, so a test sees which one was applied


def u_a(k: int) -> float:
    return 0.5 + k


def run(rule: AnswerRule, n: int, answer_a=lambda k: True, answer_b=lambda k: True):
    """Publish n samples, answer each at once (unless told not to), select each interval."""
    out = []
    for k in range(n):
        rule.publish(stamp(k))
        if answer_b(k):
            rule.offer_baseline(stamp(k), u_b(k))
        if answer_a(k):
            rule.offer_adaptive(stamp(k), u_a(k))
        out.append(rule.select(stamp(k)))
    return out


def sample_of(stamp_ns):
    return None if stamp_ns is None else (stamp_ns - T0) // PERIOD


def test_without_faults_every_interval_applies_its_own_pair():
    applied = run(AnswerRule(), 50)
    for k, a in enumerate(applied):
        assert (a.thrust_baseline, a.thrust_adaptive) == (u_b(k), u_a(k))
        assert a.baseline_stamp_ns == a.adaptive_stamp_ns == stamp(k) and a.paired
        assert not a.baseline_stale and not a.adaptive_stale


def test_a_late_u_a_holds_the_previous_pair_not_a_mixed_one():
    rule = AnswerRule()
    run(rule, 5)
    rule.publish(stamp(5))
    rule.offer_baseline(stamp(5), u_b(5))          # u_a(5) not there yet
    a = rule.select(stamp(5))
    assert (a.thrust_baseline, a.thrust_adaptive) == (u_b(4), u_a(4))
    assert sample_of(a.baseline_stamp_ns) == 4 and a.paired


def test_u_a_times_out_to_zero_and_u_b_is_held_then_flagged_stale():
    # Timeout 50 ms = 12.5 periods: a pair 12 periods old still counts, 13 does not.
    # adaptive_hold and adaptive_fade 0: the rule before the hold, u_a counts as 0 at once.
    rule = AnswerRule(command_timeout=0.05, adaptive_fade=0.0, adaptive_hold=0.0)
    applied = run(rule, 40, answer_a=lambda k: k <= 10, answer_b=lambda k: k <= 20)
    for k in range(11, 23):
        assert applied[k].paired and sample_of(applied[k].baseline_stamp_ns) == 10, k
        assert applied[k].thrust_adaptive == u_a(10)
    for k in range(23, 40):
        a = applied[k]
        assert a.thrust_adaptive == 0.0 and a.adaptive_stale and not a.paired, k
        # The newest u_b (sample 20) is applied alone, held.
        assert a.thrust_baseline == u_b(20) and sample_of(a.baseline_stamp_ns) == 20
        assert a.baseline_stale == (k > 32), k       # stale from 13 periods after sample 20
    assert rule.counts['stale_adaptive_samples'] == 17
    assert rule.counts['stale_baseline_samples'] == 7
    assert rule.adaptive_seen


def test_without_a_pair_the_last_u_a_is_held_then_fades_over_newer_u_b_only():
    # The augmenter stops after sample 10, the baseline after 20 (u_b 40 ms past the
    # pair): without a hold u_a(10) is held at 1 - 40 ms / 1 s of it, whatever the
    # wall time since.
    rule = AnswerRule(command_timeout=0.05, adaptive_hold=0.0)
    applied = run(rule, 300, answer_a=lambda k: k <= 10, answer_b=lambda k: k <= 20)
    for k in range(23, 300):
        a = applied[k]
        assert not a.paired and a.adaptive_stale and a.source == 'baseline', k
        assert a.adaptive_share == pytest.approx(0.96)
        assert a.thrust_adaptive == pytest.approx(0.96 * u_a(10))
    # The augmenter flies on, the baseline answers 500 ms more: faded to half.
    rule = AnswerRule(command_timeout=0.05, adaptive_hold=0.0)
    applied = run(rule, 200, answer_a=lambda k: k <= 10, answer_b=lambda k: k <= 135)
    assert applied[199].thrust_adaptive == pytest.approx(0.5 * u_a(10))
    # The default holds it whole over 2.5 s of newer u_b (a stall of the augmenter),
    # then fades it over 1 s: at 3 s of newer u_b half is left.
    assert DEFAULT_ADAPTIVE_HOLD == 2.5
    rule = AnswerRule(command_timeout=0.05)
    held = run(rule, 900, answer_a=lambda k: k <= 10, answer_b=lambda k: k <= 10 + 625)
    assert held[10 + 625].thrust_adaptive == u_a(10)
    assert held[10 + 625].source == 'baseline'       # the baseline flies on: u_a is late
    rule = AnswerRule(command_timeout=0.05)
    fading = run(rule, 900, answer_a=lambda k: k <= 10, answer_b=lambda k: k <= 10 + 750)
    assert fading[899].thrust_adaptive == pytest.approx(0.5 * u_a(10))
    # Both silent after sample 10 (a stalled baseline: the augmenter waits for it):
    # the pair is held whole, as the baseline alone holds its u_b.
    rule = AnswerRule(command_timeout=0.05)
    applied = run(rule, 300, answer_a=lambda k: k <= 10, answer_b=lambda k: k <= 10)
    for k in range(23, 300):
        a = applied[k]
        assert (a.thrust_baseline, a.thrust_adaptive) == (u_b(10), u_a(10)), k
        assert a.held_pair and a.source == 'held' and a.baseline_stale


def test_no_answer_at_all_applies_nothing_and_says_so():
    rule = AnswerRule()
    rule.publish(stamp(0))
    a = rule.select(stamp(0))
    assert (a.thrust_baseline, a.thrust_adaptive, a.baseline_stamp_ns) == (0.0, 0.0, None)
    assert a.baseline_stale and a.adaptive_stale and not rule.adaptive_seen


@pytest.mark.parametrize('samples', [1, 2, 5, 12])
def test_delay_applies_the_pair_of_d_samples_earlier_and_the_first_one_at_start(samples):
    delay = ns_to_seconds(samples * PERIOD)
    applied = run(AnswerRule(Faults(adaptive_delay=delay, baseline_delay=delay)), 40)
    for k, a in enumerate(applied):
        expected = max(k - samples, 0)
        assert sample_of(a.baseline_stamp_ns) == expected, k
        assert (a.thrust_baseline, a.thrust_adaptive) == (u_b(expected), u_a(expected))
        assert a.paired and not a.adaptive_stale


def test_a_delay_between_samples_acts_as_the_next_whole_sample():
    half = ns_to_seconds(1.5 * PERIOD)
    applied = run(AnswerRule(Faults(adaptive_delay=half, baseline_delay=half)), 10)
    assert [sample_of(a.baseline_stamp_ns) for a in applied] == [0, 0, 0, 1, 2, 3, 4, 5, 6, 7]


def test_a_slow_u_a_link_delays_the_pair_and_beyond_the_timeout_u_b_flies_alone():
    # u_a 3 samples late, u_b on time: the pair waits for u_a (u_a depends on u_b).
    rule = AnswerRule(Faults(adaptive_delay=ns_to_seconds(3 * PERIOD)))
    applied = run(rule, 20)
    assert [sample_of(a.baseline_stamp_ns) for a in applied[3:]] == list(range(17))
    assert all(a.paired for a in applied)
    # u_a 60 ms late with a 50 ms timeout: never a pair but the first sample's, whose u_a
    # is held over adaptive_hold, then fades out over the fresh u_b applied (rule 4).
    for hold, share in ((0.0, lambda k: 1.0 - k * PERIOD / NS_PER_S), (2.5, lambda k: 1.0)):
        rule = AnswerRule(Faults(adaptive_delay=0.06), command_timeout=0.05,
                          adaptive_hold=hold)
        applied = run(rule, 40)
        for k in range(15, 40):
            a = applied[k]
            assert a.thrust_baseline == u_b(k) and not a.paired and a.source == 'baseline', k
            assert a.thrust_adaptive == pytest.approx(u_a(0) * share(k))


def test_drop_loses_the_stated_share_repeatably_per_seed():
    n = 20000
    rule = AnswerRule(Faults(adaptive_drop=0.3, seed=7))
    applied = run(rule, n)
    dropped = rule.counts['adaptive_dropped']
    assert abs(dropped / n - 0.3) < 0.015
    assert rule.counts['adaptive_accepted'] == n - dropped
    # A lost u_a leaves its sample without a pair: the previous pair is held.
    held = [a for k, a in enumerate(applied) if sample_of(a.adaptive_stamp_ns) != k]
    assert len(held) == dropped
    again = AnswerRule(Faults(adaptive_drop=0.3, seed=7))
    same = run(again, n)
    assert [a.adaptive_stamp_ns for a in same] == [a.adaptive_stamp_ns for a in applied]
    other = run(AnswerRule(Faults(adaptive_drop=0.3, seed=8)), n)
    assert [a.adaptive_stamp_ns for a in other] != [a.adaptive_stamp_ns for a in applied]


def test_drop_decisions_do_not_depend_on_retries_or_repeated_answers():
    # Lockstep republishes a sample and the controllers answer it again: the drop
    # decision belongs to the sample, so the losses equal those of a clean run.
    clean = AnswerRule(Faults(adaptive_drop=0.5, seed=3))
    run(clean, 200)
    retried = AnswerRule(Faults(adaptive_drop=0.5, seed=3))
    for k in range(200):
        for _ in range(1 + k % 3):
            retried.publish(stamp(k))
            retried.offer_baseline(stamp(k), u_b(k))
            retried.offer_adaptive(stamp(k), u_a(k))
        retried.select(stamp(k))
    assert retried.counts['adaptive_dropped'] == clean.counts['adaptive_dropped']
    assert retried.counts['adaptive_repeat'] > 0


def test_drop_everything_never_pairs_and_drop_zero_never_loses():
    applied = run(AnswerRule(Faults(adaptive_drop=1.0)), 30)
    assert not any(a.paired for a in applied)
    assert all(a.thrust_adaptive == 0.0 for a in applied)
    rule = AnswerRule(Faults(adaptive_drop=0.0))
    assert all(a.paired for a in run(rule, 30)) and rule.counts['adaptive_dropped'] == 0


def test_a_future_stamped_answer_is_ignored_and_never_blocks_later_valid_ones():
    rule = AnswerRule()
    run(rule, 3)
    rule.publish(stamp(3))
    future = 2_147_483_647 * NS_PER_S
    assert rule.offer_baseline(future, 123.0) is Verdict.FUTURE
    assert rule.offer_adaptive(future, 123.0) is Verdict.FUTURE
    assert rule.offer_baseline(stamp(4), 1.0) is Verdict.FUTURE   # not published yet
    assert rule.offer_baseline(stamp(3), u_b(3)) is Verdict.ACCEPTED
    assert rule.offer_adaptive(stamp(3), u_a(3)) is Verdict.ACCEPTED
    a = rule.select(stamp(3))
    assert (a.thrust_baseline, a.thrust_adaptive) == (u_b(3), u_a(3))
    applied = run_from(rule, 4, 30)
    assert all(x.paired and sample_of(x.baseline_stamp_ns) == k
               for k, x in zip(range(4, 30), applied))
    assert rule.counts['baseline_future'] == 2 and rule.counts['adaptive_future'] == 1
    assert Verdict.FUTURE.rejected and not Verdict.REPEAT.rejected


def run_from(rule: AnswerRule, k0: int, k1: int):
    out = []
    for k in range(k0, k1):
        rule.publish(stamp(k))
        rule.offer_baseline(stamp(k), u_b(k))
        rule.offer_adaptive(stamp(k), u_a(k))
        out.append(rule.select(stamp(k)))
    return out


def test_foreign_expired_and_repeated_answers_change_nothing():
    rule = AnswerRule()
    run(rule, 5)
    rule.publish(stamp(5))
    assert rule.offer_baseline(stamp(4) + 1, 999.0) is Verdict.FOREIGN    # not our stamp
    assert rule.offer_adaptive(0, 999.0) is Verdict.EXPIRED             # before the window
    assert rule.offer_baseline(stamp(4), 999.0) is Verdict.REPEAT        # first one stays
    a = rule.select(stamp(5))
    assert (a.thrust_baseline, a.thrust_adaptive) == (u_b(4), u_a(4))
    assert not rule.ready(stamp(5))


def test_implausible_answers_are_refused_but_never_stall_lockstep():
    rule = AnswerRule(answer_limit=1.0e5)
    run(rule, 3)
    rule.publish(stamp(3))
    assert rule.offer_baseline(stamp(3), 1.0e300) is Verdict.IMPLAUSIBLE
    assert rule.offer_adaptive(stamp(3), float('nan')) is Verdict.IMPLAUSIBLE
    assert rule.ready(stamp(3))                     # answered: lockstep moves on
    a = rule.select(stamp(3))
    assert (a.thrust_baseline, a.thrust_adaptive) == (u_b(2), u_a(2))   # held pair
    # The controller's retry cannot replace the refused answer, but the next sample is fine.
    assert rule.offer_baseline(stamp(3), u_b(3)) is Verdict.REPEAT
    assert run_from(rule, 4, 5)[0].thrust_baseline == u_b(4)


def test_lockstep_readiness_needs_both_answers_unless_told_not_to_wait():
    rule = AnswerRule()
    rule.publish(stamp(0))
    assert not rule.ready(stamp(0))
    rule.offer_baseline(stamp(0), u_b(0))
    assert not rule.ready(stamp(0))
    rule.offer_adaptive(stamp(0), u_a(0))
    assert rule.ready(stamp(0)) and not rule.ready(stamp(1))
    alone = AnswerRule(wait_adaptive=False)
    alone.publish(stamp(0))
    alone.offer_baseline(stamp(0), u_b(0))
    assert alone.ready(stamp(0))
    # A dropped u_a counts as answered: lockstep never waits for a lost message.
    lossy = AnswerRule(Faults(adaptive_drop=1.0))
    lossy.publish(stamp(0))
    lossy.offer_baseline(stamp(0), u_b(0))
    assert lossy.offer_adaptive(stamp(0), u_a(0)) is Verdict.DROPPED
    assert lossy.ready(stamp(0))


def test_a_rogue_before_every_answer_leaves_a_lockstep_run_unchanged():
    """Lockstep: step on readiness; a rogue's future and foreign stamps change nothing."""
    def lockstep(rogue: bool):
        rule = AnswerRule(Faults(adaptive_delay=0.008, baseline_delay=0.008,
                                 adaptive_drop=0.2, seed=1))
        applied = []
        for k in range(300):
            rule.publish(stamp(k))
            if rogue:
                rule.offer_baseline(stamp(k) + 10 * PERIOD, 1e3)
                rule.offer_adaptive(stamp(k) - 1, -1e3)
            assert not rule.ready(stamp(k))
            rule.offer_baseline(stamp(k), u_b(k))
            rule.offer_adaptive(stamp(k), u_a(k))
            assert rule.ready(stamp(k)), k          # would deadlock otherwise
            applied.append(rule.select(stamp(k)))
        return applied, rule.counts

    clean, _ = lockstep(False)
    poisoned, counts = lockstep(True)
    assert poisoned == clean
    assert counts['baseline_future'] == 300
    # Just before sample k: foreign, except before sample 0, which is before the window.
    assert counts['adaptive_foreign'] == 299 and counts['adaptive_expired'] == 1


def test_publishing_backwards_is_an_error_and_a_retry_is_not():
    rule = AnswerRule()
    rule.publish(stamp(2))
    rule.publish(stamp(2))
    with pytest.raises(ValueError, match='increase'):
        rule.publish(stamp(1))


@pytest.mark.parametrize('kwargs, name', [
    ({'faults': Faults(adaptive_delay=-0.1)}, 'adaptive_delay'),
    ({'faults': Faults(baseline_delay=float('inf'))}, 'baseline_delay'),
    ({'faults': Faults(adaptive_drop=1.5)}, 'adaptive_drop'),
    ({'command_timeout': -1.0}, 'command_timeout'),
    ({'answer_limit': 0.0}, 'answer_limit'),
])
def test_bad_settings_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        AnswerRule(**kwargs)


def test_memory_stays_bounded_over_a_long_run():
    rule = AnswerRule(Faults(adaptive_delay=0.02))
    run(rule, 20000)
    window = (50_000_000 + HISTORY_MARGIN_NS) // PERIOD + 2
    assert len(rule._stamps) <= window
    assert max(len(v) for v in rule._values.values()) <= window
    assert np.isfinite(rule.select(stamp(19999)).thrust_baseline)


def test_the_undelayed_shortcut_is_the_array_rule_and_rows_are_independent():
    # select() skips choose_answers when a sample is answered in full without delays;
    # the array rule (what the batch simulator calls) must agree at every sample.
    rng = np.random.default_rng(3)
    rule = AnswerRule(Faults(adaptive_drop=0.3, seed=4))
    for k in range(400):
        rule.publish(stamp(k))
        if rng.random() < 0.9:
            rule.offer_baseline(stamp(k), u_b(k) if rng.random() < 0.9 else float('nan'))
        if rng.random() < 0.9:
            rule.offer_adaptive(stamp(k), u_a(k))
        searched = rule._search(stamp(k))
        applied = rule.select(stamp(k))
        assert applied.adaptive_stamp_ns == searched[1], k
    # choose_answers on two rows at once gives each row's own answer.
    age = np.array([[0, 4, 8, 12], [0, 4, 8, 12]], dtype=np.int64)
    first = np.array([False, False, False, True])
    kept_b = np.array([[True, True, True, True], [False, True, True, True]])
    kept_a = np.array([[False, True, True, True], [True, True, False, True]])
    newest, pair = choose_answers(age, first, kept_b, kept_a, np.array([[5], [0]]),
                                  np.array([[0], [0]]), 10)
    assert newest.tolist() == [2, 1] and pair.tolist() == [2, 1]
    for row in range(2):
        one = choose_answers(age[row], first, kept_b[row], kept_a[row], [5, 0][row], 0, 10)
        assert (int(one[0]), int(one[1])) == (newest[row], pair[row])
    # No u_a kept: no pair.  Delays beyond every age: only the first sample is in effect,
    # and it pairs only within the timeout.
    assert choose_answers(age[0], first, kept_b[0], ~kept_b[0], 0, 0, 12)[1] == -1
    assert choose_answers(age[0], first, kept_b[0], kept_b[0], 100, 100, 12)[1] == 3
    assert choose_answers(age[0], first, kept_b[0], kept_b[0], 100, 100, 11)[1] == -1
