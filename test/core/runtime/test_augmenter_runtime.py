"""The augmenter's ROS-free runtime: pairing, timing guard, warm start, land detector, margins."""

from concurrent.futures import Future
from dataclasses import replace

from mrac_altitude.core.augmenter import MracObaAugmenter
from mrac_altitude.core.baseline import BaselineController
from mrac_altitude.core.design import GRAVITY, make_design
from mrac_altitude.core.intake import IntakeLimits
from mrac_altitude.core.land_detector import LandDetectorParams
from mrac_altitude.core.models import augmenter_robust
from mrac_altitude.core.plant import DEFAULT_THRUST_LIMITS
from mrac_altitude.core.runtime.augmenter import (AdaptiveAnswer, AugmenterConfig,
                                                  AugmenterRuntime, check_reference,
                                                  SampleAnswer)
from mrac_altitude.core.runtime.tally import Tally
from mrac_altitude.core.units import NS_PER_S
import numpy as np
import pytest

PERIOD_NS = NS_PER_S // 250
T0_NS = NS_PER_S


class Clocks:
    """Injected clocks: node time (ns) and wall time (s), set by the test."""

    def __init__(self) -> None:
        self.node_ns = T0_NS
        self.wall = 100.0

    def clock_ns(self) -> int:
        return self.node_ns

    def wall_s(self) -> float:
        return self.wall


class Log:
    """Collects log lines."""

    def __init__(self) -> None:
        self.lines = []

    def info(self, text, **kwargs):
        self.lines.append(('info', text))

    def warn(self, text, **kwargs):
        self.lines.append(('warn', text))

    def error(self, text, **kwargs):
        self.lines.append(('error', text))


def make_runtime(lockstep=True, margins=None, warm_weights=None, **changes):
    clocks, log = Clocks(), Log()
    config = AugmenterConfig(design=make_design(), lockstep=lockstep,
                             intake=IntakeLimits(hold_jumps=lockstep), **changes)
    runtime = AugmenterRuntime(config, clocks.clock_ns, clocks.wall_s, Tally(clocks.wall_s),
                               log, margins, warm_weights)
    return runtime, clocks, log


def samples(n, mass=1.7, seed=3):
    """Fly the baseline alone: (t_ns, altitude, speed, u_b up, applied up) per sample."""
    design = make_design()
    baseline = BaselineController(design)
    rng = np.random.default_rng(seed)
    dt = PERIOD_NS / NS_PER_S
    z, w = 0.0, 0.0
    rows = []
    for k in range(n):
        y = np.array([z, w]) + rng.standard_normal(2) * [0.003, 0.01]
        u_b = baseline.step(y, -1.0, dt)
        applied = min(u_b, 0.0)
        rows.append((T0_NS + k * PERIOD_NS, -y[0], -y[1], -u_b, -applied))
        a = GRAVITY + applied / mass
        z += w * dt + 0.5 * a * dt * dt
        w += a * dt
    return rows


def test_lockstep_runtime_is_the_core_augmenter_step_for_step_across_a_toggle():
    runtime, clocks, _ = make_runtime()
    design = make_design()
    core = MracObaAugmenter(design, robust=augmenter_robust(
        0.0, thrust_limits=DEFAULT_THRUST_LIMITS))
    dt = PERIOD_NS / NS_PER_S
    applied_prev = None
    seen = 0
    for k, (t_ns, alt, speed, u_b_up, applied_up) in enumerate(samples(900)):
        clocks.node_ns = t_ns
        if k == 300:
            runtime.set_user_enabled(False)
            core.set_enabled(False)
        if k == 600:
            runtime.set_user_enabled(True)
            core.set_enabled(True)
        if k > 0:
            assert runtime.on_total(t_ns - PERIOD_NS, applied_prev).items == []
        assert runtime.on_state(t_ns, alt, speed).items == []     # waits for u_b
        out = runtime.on_baseline(t_ns, u_b_up)
        expected = core.step(np.array([-alt, -speed]), -u_b_up, dt if k else 0.0,
                             thrust_applied_ned=None if k == 0 else -applied_prev)
        (answer,) = out.items
        assert isinstance(answer, SampleAnswer)
        assert answer.answer == AdaptiveAnswer(t_ns, -expected.thrust_adaptive, u_b_up)
        np.testing.assert_allclose(answer.weights, expected.weights, rtol=0, atol=1e-12)
        assert answer.estimate_up == -expected.matched_uncertainty
        seen += abs(answer.answer.thrust_adaptive_up) > 1e-3
        applied_prev = applied_up
    assert seen > 100                    # u_a did something to compare
    # A repeat of the last sample answers it again, unchanged.
    assert runtime.on_state(t_ns, alt, speed).items == [runtime.last_answer]


def test_baseline_first_pairs_the_same_and_waits_are_told():
    runtime, clocks, _ = make_runtime(lockstep=False)
    (t0, alt, speed, u_b, _), (t1, alt1, speed1, u_b1, _) = samples(2)
    assert runtime.on_baseline(t0, u_b).items == []
    (first,) = runtime.on_state(t0, alt, speed).items
    assert first.answer.t_ns == t0
    assert runtime.on_state(t1, alt1, speed1).items == []
    assert runtime.waiting() is None
    clocks.wall += 1.5
    assert 'waits 1.5 s (wall time) for thrust/baseline' in runtime.waiting()
    runtime.report()
    assert runtime.tally.values['guard'] == 'engaged'     # no guard before dt > 0


def cold_start_flight(late_at=()):
    """Fly 200 samples of a real-time cold start; the applied lag is 0 but at ``late_at``."""
    runtime, clocks, log = make_runtime(lockstep=False, delay_margin=0.05,
                                        guard_resume_after=0.2)
    assert not runtime.augmenter.enabled and runtime.start_disengaged
    held = []
    rows = samples(200)
    for k, (t_ns, alt, speed, u_b, applied) in enumerate(rows):
        clocks.node_ns = t_ns + 1000
        clocks.wall += PERIOD_NS / NS_PER_S
        runtime.on_state(t_ns, alt, speed)
        runtime.on_baseline(t_ns, u_b)
        answered = rows[max(0, k - 20)][0] if k in late_at else t_ns     # 80 ms: late
        runtime.on_applied_answer(t_ns, answered, 'pair')
        runtime.on_total(t_ns, applied)
        held.append(runtime.augmenter.held)
    return runtime, log, held


def test_real_time_cold_start_engages_after_a_window_of_on_time_answers():
    runtime, log, held = cold_start_flight()
    window = runtime.guard.config.window
    # Held (u_a at the start's 0) for one window of on-time answers, not resume_after
    # (0.2 s = 50 samples here): then engaged, at full authority after the fade-in.
    assert held[window - 5] and not held[window + 5]
    assert not held[-1] and runtime.last_authority == 1.0
    assert any('start: timing good: u_a engages' in text for _, text in log.lines)
    runtime.report()
    assert runtime.tally.values['delay_margin_source'] == 'parameter delay_margin'


def test_a_late_answer_during_the_start_proof_restarts_it():
    runtime, _, held = cold_start_flight(late_at=(15,))
    first = held.index(False, 1)        # sample 0 comes before the guard
    assert first >= 15 + runtime.guard.config.window


def test_a_stamp_gap_interrupts_restarts_the_observer_and_counts():
    runtime, clocks, _ = make_runtime(lockstep=False)
    rows = samples(60)
    for t_ns, alt, speed, u_b, _ in rows[:30] + rows[55:]:
        clocks.node_ns = t_ns
        runtime.on_state(t_ns, alt, speed)
        runtime.on_baseline(t_ns, u_b)
    assert runtime.tally.counters['state_gaps'] >= 1
    assert runtime.interrupted_ns == rows[55][0]
    assert runtime.last_done_ns == rows[-1][0]


def test_land_detector_freezes_the_weights_until_take_off():
    runtime, clocks, log = make_runtime(land_detector=LandDetectorParams())
    assert runtime.landed and runtime.augmenter.frozen
    applied = None
    for t_ns, alt, speed, u_b, applied_up in samples(50):
        clocks.node_ns = t_ns
        if applied is not None:
            runtime.on_total(t_ns - PERIOD_NS, applied)
        runtime.on_state(t_ns, alt, speed)
        runtime.on_baseline(t_ns, u_b)
        applied = applied_up
    assert not runtime.landed
    assert runtime.tally.counters['land_detector_changes'] == 1
    assert any(text.startswith('land detector: in air') for _, text in log.lines)


def test_warm_start_from_file_graph_or_cold():
    weights = [0.1, 0.0, 0.0, 0.0, 0.2]
    runtime, _, _ = make_runtime(warm_weights=weights)
    assert not runtime.augmenter.enabled        # not until the warm start engages
    assert runtime.start_warm(0.0) is False
    np.testing.assert_array_equal(runtime.augmenter.weights, weights)
    assert runtime.tally.values['warm_start'] == 'file' and runtime.augmenter.enabled

    runtime, clocks, _ = make_runtime()
    assert runtime.start_warm(2.0) is True and runtime.warming
    assert not runtime.augmenter.enabled
    assert runtime.offer_graph_weights([float('nan')] * 5) is False
    assert runtime.tally.counters['rejected_weights'] == 1
    assert runtime.offer_graph_weights(weights) is True
    assert runtime.tally.values['warm_start'] == 'graph' and not runtime.warming

    runtime, clocks, _ = make_runtime()
    runtime.start_warm(2.0)
    assert runtime.warm_tick() is False
    clocks.wall += 2.0
    assert runtime.warm_tick() is True
    assert runtime.tally.values['warm_start'] == 'none (cold)' and runtime.augmenter.enabled
    assert runtime.weights_to_save() is None            # no sample yet


class FakeMargins:
    """A margin cache that misses, and a worker whose job the test completes."""

    def __init__(self) -> None:
        self.jobs = []

    def lookup(self, design, rate_hz, gamma, robust=None):
        return None

    def submit(self, design, rate_hz, gamma, robust=None):
        self.jobs.append(Future())
        return self.jobs[-1]

    def close(self):
        self.closed = True


def test_margin_is_computed_once_the_rate_settles_and_the_guard_takes_it():
    margins = FakeMargins()
    runtime, clocks, log = make_runtime(lockstep=False, margins=margins)
    rows = samples(80)
    for t_ns, alt, speed, u_b, _ in rows[:40]:
        clocks.node_ns = t_ns
        runtime.on_state(t_ns, alt, speed)
        runtime.on_baseline(t_ns, u_b)
    assert runtime.rate_settled and len(margins.jobs) == 1
    assert 'until the design margin is computed' in runtime.margin_source
    margins.jobs[0].set_result(0.0123)
    for t_ns, alt, speed, u_b, _ in rows[40:]:
        clocks.node_ns = t_ns
        runtime.on_state(t_ns, alt, speed)
        runtime.on_baseline(t_ns, u_b)
    assert runtime.guard.config.delay_margin == 0.0123
    assert runtime.margin_source == 'design, linearised loop at 250 Hz'
    runtime.close()
    assert margins.closed


def test_a_fault_switches_adaptation_off_and_says_so():
    runtime, clocks, log = make_runtime()
    real_step = runtime.augmenter.step
    runtime.augmenter.step = lambda *a, **k: replace(real_step(*a, **k), fault='e out')
    t_ns, alt, speed, u_b, _ = samples(1)[0]
    runtime.on_state(t_ns, alt, speed)
    out = runtime.on_baseline(t_ns, u_b)
    assert out.adaptation_switched_off and len(out.items) == 1
    assert not runtime.user_enabled and not runtime.augmenter.enabled
    assert runtime.tally.errors['fault'] == 'adaptation switched off: e out'
    runtime.set_user_enabled(True)
    assert runtime.fault == '' and 'fault' not in runtime.tally.errors


def test_foreign_and_future_baseline_answers_are_rejected():
    runtime, clocks, _ = make_runtime()
    rows = samples(3)
    for t_ns, alt, speed, u_b, _ in rows:      # the grid is known once two steps agree
        clocks.node_ns = t_ns
        runtime.on_state(t_ns, alt, speed)
    assert runtime.on_baseline(rows[2][0] + 5 * PERIOD_NS, 10.0).items == []
    assert runtime.on_baseline(clocks.node_ns + NS_PER_S, 10.0).items == []
    assert runtime.tally.counters['rejected_thrust_baseline'] == 2


def test_configuration_rules():
    with pytest.raises(ValueError, match='k1 must be'):
        check_reference('nominal', [1.0, 2.0])
    with pytest.raises(ValueError, match='reference_model must be one of'):
        check_reference('other', [0.0, 0.0])
    with pytest.raises(ValueError, match='thrust_min'):
        make_runtime(thrust_limits=(30.0, 10.0))
