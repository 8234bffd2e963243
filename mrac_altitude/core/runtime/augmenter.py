"""
The augmenter node's runtime: every rule it applies per message, without ROS.

``AugmenterRuntime`` takes what the node receives as plain values (stamps in
ns; the state and the thrusts in ENU, N up, as on the topics; converted to the
core's NED here, through core.frames only) and returns what the node then
publishes.  Both clocks are injected: ``clock_ns`` (the node's clock: sim time
in lockstep) and ``wall_s`` (monotonic wall seconds), so a recorded flight can
drive it as the node does.
"""

from dataclasses import dataclass, field, replace
import math
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .tally import NullLog, Tally
from ..adaptive_law import RobustConfig
from ..answers import DEFAULT_ADAPTIVE_FADE
from ..augmenter import DEFAULT_GAMMA, MracObaAugmenter
from ..design import Design
from ..frames import force_up_to_ned, ned_to_force_up, state_enu_to_ned, state_ned_to_enu
from ..intake import (check_stamp, IntakeLimits, JUMP_FACTOR, offer_state, SampleKind,
                      StateIntake)
from ..land_detector import feed_land_detector, LandDetectorParams
from ..models import (augmenter_robust, make_land_detector, ModelOptions,
                      reference_input_offset, REFERENCE_MODELS)
from ..plant import DEFAULT_THRUST_LIMITS
from ..supervisor import (applied_lag, delay_margin_of, finite_weights, GuardConfig,
                          interruption, NEVER_APPLIED, PeriodStats, PlantShare,
                          resumed_share, stall_made, TimingGuard)
from ..units import ns_to_seconds

PENDING_LIMIT = 50
"""Unpaired states, baseline answers and applied thrusts kept (oldest dropped)."""
WAIT_LOG_S = 1.0
"""A sample unprocessed this long (s, wall time) is logged with what it waits for."""
RATE_SAMPLES = 25
"""Regular sample times whose median settles the rate (the guard's and the margin's)."""


@dataclass(frozen=True)
class AugmenterConfig:
    """What the augmenter's parameters say (units and frames as the parameters)."""

    design: Design
    gamma: Tuple[float, ...] = tuple(float(g) for g in DEFAULT_GAMMA)
    on_disable: str = 'freeze'
    initial_weights: Tuple[float, ...] = (0.0,) * 5
    transition_time: float = 0.5
    reference_model: str = 'thesis'
    thrust_limits: Tuple[float, float] = DEFAULT_THRUST_LIMITS
    """Vehicle's total thrust range (N, up)."""
    robust: RobustConfig = RobustConfig()
    """The robust law's bounds (mass range, largest disturbance, |u_a| limit); its thrust
    limits are replaced by ``thrust_limits`` in the augmenter's input frame."""
    land_detector: Optional[LandDetectorParams] = None
    """The land detector's thresholds; None: no land detector."""
    state_timeout: float = 0.1
    intake: IntakeLimits = field(default_factory=IntakeLimits)
    lockstep: bool = False
    """Inputs from a lockstep plant (the node's use_sim_time): exact replay, no guard."""
    adaptation_enabled: bool = True
    delay_margin: float = 0.0
    """Guard threshold (s); 0: the design's."""
    guard_trip_count: int = 3
    guard_window: int = 25
    guard_resume_after: float = 1.0


def check_reference(reference_model: str, k1: Sequence[float]) -> None:
    """Cross-parameter rule: the nominal reference model is the vehicle itself (K1 = 0)."""
    if reference_model not in REFERENCE_MODELS:
        raise ValueError(f"reference_model must be one of {', '.join(REFERENCE_MODELS)}, "
                         f'got {reference_model!r}')
    k1 = [float(v) for v in k1]
    if reference_model == 'nominal' and k1 != [0.0, 0.0]:
        raise ValueError("reference_model 'nominal' is the nominal vehicle (K1 = 0): k1 "
                         f'must be [0.0, 0.0], got {k1}')


class AdaptiveAnswer(NamedTuple):
    """thrust/adaptive of one sample (and u_b + u_a for thrust/command), N up."""

    t_ns: int
    thrust_adaptive_up: float
    thrust_baseline_up: float


class SampleAnswer(NamedTuple):
    """Everything the node publishes for one processed sample (ENU, N up)."""

    answer: AdaptiveAnswer
    reference: Tuple[float, float]
    """Reference model state (altitude m, vertical speed m/s)."""
    estimate_up: float
    """Matched uncertainty estimate (N, up)."""
    weights: Optional[np.ndarray]
    """What for augmenter/weights; None while a warm start waits for the graph's."""


@dataclass
class Outputs:
    """What one call returns: the answers to publish, in order, and a fault's switch-off."""

    items: List[object] = field(default_factory=list)
    """SampleAnswer (a processed sample) or AdaptiveAnswer (a repeat: republish)."""
    adaptation_switched_off: bool = False
    """A fault switched adaptation off: the node sets adaptation_enabled false."""


class Margins:
    """No margin cache and no worker: the guard keeps the design's or the fallback margin."""

    def lookup(self, design, rate_hz: float, gamma, robust=None) -> Optional[float]:
        """Return no cached margin."""
        return None

    def submit(self, design, rate_hz: float, gamma, robust=None):
        """Start nothing (None: no job)."""
        return None

    def close(self) -> None:
        """Nothing to stop."""


class AugmenterRuntime:
    """
    Pairing, timing guard, warm start, land detector and margins of the MRAC-OBA augmenter.

    Inputs (the node's subscriptions): ``on_state`` (state), ``on_baseline``
    (thrust/baseline), ``on_total`` (thrust/total), ``on_applied_answer``
    (plant/applied_answer), ``set_user_enabled`` (adaptation_enabled), ``apply``
    (other live parameters); the warm start's ``offer_graph_weights`` and
    ``warm_tick``.  Each returns the Outputs the node publishes.

    Step order for one sample, once its state and its baseline answer (same
    stamp) are both in (in lockstep also the thrust applied over the interval
    before it, or a retry of the sample):

    1. dt from the last processed stamp; the interruption rule (a stamp gap or,
       in real time, as long without answering) counts the gap, and u_a resumes
       from the plant's share (the guard interrupted if below 1);
    2. a gap, a re-anchor or dt <= 0 restarts the observer (weights kept);
    3. at dt > 0 the sample time is noted (rate settling), the timing guard is
       set up or reconfigured, a computed margin collected; the age is measured;
    4. the land detector is fed (core.land_detector.feed_land_detector); a
       change re-applies the effective switch;
    5. the core step (MracObaAugmenter.step) on the NED state, u_b and the
       applied thrust (plus the reference model's input offset);
    6. a fault switches adaptation off (or, right after an interruption, is
       taken for the stall's: weights kept, u_a held out);
    7. the answer (u_a, reference, estimate, weights) is returned.
    """

    def __init__(self, config: AugmenterConfig, clock_ns: Callable[[], int],
                 wall_s: Callable[[], float], tally: Optional[Tally] = None, log=None,
                 margins=None, warm_weights: Optional[Sequence[float]] = None) -> None:
        """
        Build the core augmenter from ``config``.

        ``clock_ns``: the node's clock (ns); ``wall_s``: monotonic wall time (s);
        ``tally``: counters for diagnostics; ``log``: info/warn/error lines;
        ``margins``: the delay-margin cache and worker (io.margin_cache.MarginWorker;
        default none); ``warm_weights``: weights to warm-start from (a weights
        file's; ``start_warm`` takes them).  ValueError for a bad configuration.
        """
        self.config = config
        self.clock_ns = clock_ns
        self.wall_s = wall_s
        self.tally = Tally(wall_s) if tally is None else tally
        self.log = NullLog() if log is None else log
        self.margins = Margins() if margins is None else margins
        check_reference(config.reference_model, config.design.k1)
        lo, hi = config.thrust_limits
        if not lo < hi:
            raise ValueError(f'thrust_min ({lo:g} N) must be below thrust_max ({hi:g} N)')
        # In real time u_a engages once timing has been seen good (lockstep is exact).
        prove_timing = not config.lockstep
        self.augmenter = MracObaAugmenter(
            config.design, gamma=list(config.gamma), on_disable=config.on_disable,
            enabled=config.adaptation_enabled and warm_weights is None and not prove_timing,
            initial_weights=list(config.initial_weights),
            transition_time=config.transition_time, robust=self._robust(config.design))
        self.detector = None
        self.landed = False
        if config.land_detector is not None:
            self.detector = make_land_detector(ModelOptions(land_detector=config.land_detector),
                                               self.augmenter.design)
            self.landed = self.detector.landed
            self.augmenter.set_frozen(self.landed)
        self._warm_up()
        self.user_enabled = bool(config.adaptation_enabled)
        self.lockstep_inputs = bool(config.lockstep)
        self.fault = ''
        self.warming = False
        self.warm_deadline = 0.0
        self.warm_topic = ''
        self.warm_weights = warm_weights
        self.applied_ned: Dict[int, float] = {}
        self.age_stats = PeriodStats()
        self.lag_stats = PeriodStats()
        self.margin: Optional[float] = None
        self.margin_source = ''
        self.guard: Optional[TimingGuard] = None
        self.last_saved_ns: Optional[int] = None
        self.pending_guard_change = False
        self.margin_job = None
        self.margin_rate = 0.0
        self.sample_times: List[float] = []
        self.rate_settled = False
        self.design_margin: Optional[tuple] = None      # (rate Hz, seconds or None)
        self.start_disengaged = 'start: waiting for good timing' if prove_timing else ''
        self.cold_start = prove_timing          # the initial weights: a short proof (guard)
        self.last_authority: Optional[float] = None
        self.plant_share = PlantShare(DEFAULT_ADAPTIVE_FADE)
        self.interrupted_ns: Optional[int] = None
        self.good_weights: Optional[np.ndarray] = None
        self.state_seen_at: Optional[float] = None      # wall s of the last state
        self.retried_ns: Optional[int] = None   # a lockstep retry of an unprocessed sample
        self.waiting_since: Dict[int, float] = {}   # stamp -> wall s it began to wait
        self.starved_s = 0.0            # wall time without any state before the latest
        self.intake = StateIntake(config.intake)
        self.last_done_ns: Optional[int] = None
        self.answered_at: Optional[float] = None    # wall s of the last answer
        self.pending_state: Dict[int, tuple] = {}
        self.pending_baseline: Dict[int, float] = {}
        self.last_answer: Optional[AdaptiveAnswer] = None
        self._out = Outputs()

    # --- configuration ------------------------------------------------------------
    def _robust(self, design: Design) -> RobustConfig:
        """Return the default robust law with the vehicle's thrust limits (input frame)."""
        return augmenter_robust(self._input_offset(design), self.config.robust,
                                thrust_limits=tuple(self.config.thrust_limits))

    def _input_offset(self, design: Design) -> float:
        """Offset (N, NED) of the augmenter's thrust inputs: m_nom g for 'nominal', else 0."""
        return reference_input_offset(self.config.reference_model, design)

    def _warm_up(self) -> None:
        """Run the core once on a throwaway copy so the first real sample is not late."""
        scratch = MracObaAugmenter(self.augmenter.design, gamma=self.augmenter.gamma)
        for _ in range(3):
            scratch.step([0.0, 0.0], -10.0, 0.004)

    def apply(self, changes: dict, design: Optional[Design] = None,
              land: Optional[LandDetectorParams] = None,
              intake: Optional[IntakeLimits] = None) -> Outputs:
        """
        Apply accepted live parameter changes (name -> value).

        ``design``: the new design when a design parameter changed; ``land``: the
        land detector's thresholds when one changed; ``intake``: the intake's
        limits when one changed.
        """
        self._out = Outputs()
        live = {k: v for k, v in changes.items()
                if k in ('state_timeout', 'delay_margin', 'guard_resume_after', 'gamma',
                         'on_disable')}
        if live:
            self.config = replace(self.config, **{
                k: tuple(v) if k == 'gamma' else v for k, v in live.items()})
        if design is not None:
            self.config = replace(self.config, design=design)
            # The input offset (nominal: m_nom g) moves the limits with nominal_mass.
            self.augmenter.robust = self._robust(design)
            self.augmenter.set_design(design)
            self.log.info('design changed\n' + design.report())
        if land is not None:
            self.config = replace(self.config, land_detector=land)
        if self.detector is not None and (design is not None or land is not None):
            detector = make_land_detector(ModelOptions(land_detector=self.config.land_detector),
                                          self.augmenter.design)
            detector.landed, detector.low_time = self.detector.landed, self.detector.low_time
            self.detector = detector
        if 'gamma' in changes:
            self.augmenter.set_gamma(changes['gamma'])
        if 'on_disable' in changes:
            self.augmenter.on_disable = changes['on_disable']
        if intake is not None:
            self.intake.limits = intake
        if 'adaptation_enabled' in changes:
            self.set_user_enabled(bool(changes['adaptation_enabled']))
        if design is not None or 'gamma' in changes:
            self.design_margin = None           # recomputed for the new loop
        if self.guard is not None and (design is not None or {
                'delay_margin', 'guard_resume_after', 'gamma'} & set(changes)):
            self.pending_guard_change = True
        return self._out

    def set_user_enabled(self, enabled: bool) -> None:
        """Take the user's (or a fault's) adaptation_enabled: fades; true clears a fault."""
        if enabled != self.user_enabled:
            self.log.info(f'adaptation {"enabled" if enabled else "disabled"}')
        self.user_enabled = enabled
        if enabled and self.fault:
            self.log.info(f'fault cleared by adaptation_enabled true: {self.fault}')
            self.fault = ''
            self.tally.error('fault', False)
        self._apply_enabled()

    def _apply_enabled(self) -> None:
        """Give the core the effective switch: the user's, the guard's, faults, warm start."""
        guard = self.guard
        engaged = not self.start_disengaged if guard is None else guard.engaged
        adapting = engaged if guard is None else guard.adapting
        want = self.user_enabled and not self.fault and not self.warming
        self.augmenter.set_held(not engaged)
        self.augmenter.set_frozen(not adapting or self.landed)
        if want != self.augmenter.enabled:
            self.augmenter.set_enabled(want)

    # --- rate, guard and margin ---------------------------------------------------
    def _note_sample_time(self, dt: float) -> None:
        """Collect sample times until the rate is settled (median of RATE_SAMPLES regular ones)."""
        if self.rate_settled or dt > self.config.state_timeout:
            self.sample_times = self.sample_times or [dt]
            return
        self.sample_times.append(dt)
        if len(self.sample_times) >= RATE_SAMPLES:
            self.sample_times = [float(np.median(self.sample_times))]
            self.rate_settled = True
            self.pending_guard_change = True

    def _guard_config(self) -> GuardConfig:
        """Thresholds from the config; the margin from the design unless set."""
        cfg = self.config
        rate = 1.0 / min(self.sample_times)
        if cfg.delay_margin > 0.0:
            self.margin, self.margin_source = cfg.delay_margin, 'parameter delay_margin'
        elif self.design_margin is not None and self.design_margin[1] is not None:
            self.margin = self.design_margin[1]
            self.margin_source = f'design, linearised loop at {self.design_margin[0]:g} Hz'
        else:
            self.margin, self.margin_source = delay_margin_of(self.augmenter, rate)
            if self.rate_settled and self.design_margin is None and self._cached_margin(rate):
                return self._guard_config()
            if self.rate_settled and self.design_margin is None:
                self._start_margin_job(rate)
            if self.design_margin is None:
                self.margin_source += ' until the design margin is computed'
        return GuardConfig(delay_margin=self.margin, trip_count=cfg.guard_trip_count,
                           window=max(cfg.guard_window, cfg.guard_trip_count),
                           resume_after=cfg.guard_resume_after)

    def _cached_margin(self, rate_hz: float) -> bool:
        """Take the margin from the cache if it is there (a file read, no computing)."""
        seconds = self.margins.lookup(self.augmenter.design, round(rate_hz, 3),
                                      list(self.augmenter.gamma), self.augmenter.robust)
        if seconds is not None:
            self.design_margin = (round(rate_hz, 3), seconds)
        return seconds is not None

    def _start_margin_job(self, rate_hz: float) -> None:
        """Compute the design's delay margin in the margin worker (it takes seconds)."""
        if self.margin_job is not None or self.config.delay_margin > 0.0:
            return
        self.margin_rate = round(rate_hz, 3)
        self.margin_job = self.margins.submit(self.augmenter.design, self.margin_rate,
                                              list(self.augmenter.gamma), self.augmenter.robust)

    def _collect_margin_job(self) -> None:
        """Take the worker's margin once it is there; the guard switches to it."""
        job = self.margin_job
        if job is None or not job.done():
            return
        self.margin_job = None
        try:
            seconds = job.result()
        except Exception as exc:  # noqa: B902 - a failed computation keeps the fallback
            self.log.warn(f'delay margin not computed ({exc}); keeping {self.margin_source}')
            seconds = None
        self.design_margin = (self.margin_rate, seconds)
        if seconds is not None:
            self.guard.set_config(self._guard_config())
            self._log_margin()

    def _log_margin(self) -> None:
        self.log.info(f'timing guard: delay margin {1e3 * self.margin:.1f} ms '
                      f'({self.margin_source})')

    def close(self) -> None:
        """Stop the margin worker."""
        self.margins.close()

    def _observe_timing(self, t_ns: int, lag_s: float, what: str) -> None:
        """
        One lag observation for the guard; fade out / back in when it decides so.

        In lockstep the lags are measured and reported but the guard does not
        act: there the timing is the scenario's own (its delay faults), and the
        run must replay the offline simulator exactly.
        """
        if self.guard is not None and not self.lockstep_inputs:
            self._guard_decided(self.guard.observe(ns_to_seconds(t_ns), lag_s, what))

    def _interrupt_guard(self, t_ns: int, reason: str) -> None:
        if self.guard is not None and not self.lockstep_inputs:
            self._guard_decided(self.guard.interrupt(ns_to_seconds(t_ns), reason))

    def _prove_guard(self, reason: str) -> None:
        if self.guard is not None and not self.lockstep_inputs:
            self.log.warn(f'{reason}: u_a held at its value, adaptation frozen, until '
                          f'{self.guard.config.window} answers in a row are on time')
            self.guard.prove(reason)
            self._apply_enabled()

    def _guard_decided(self, decision) -> None:
        if decision.changed:
            if self.cold_start and decision.engaged:
                self.cold_start = False
                self.log.info('start: timing good: u_a engages')
            elif decision.engaged:
                self.log.info('timing back within the delay margin: u_a fades in from the '
                              'value it was held at')
            elif decision.adapting:
                self.log.info('timing good again: the weights adapt, u_a still held until it '
                              'fades in')
            else:
                self.log.warn(f'{decision.reason}: u_a held at its value, adaptation frozen')
            self._apply_enabled()

    def _on_fault(self, fault: str, t_ns: int) -> None:
        """Handle a core fault: adaptation off (the parameter too), ERROR diagnostic, logged."""
        self.tally.count('faults')
        if self.fault:
            return                  # already off; the core repeats it while e is out
        since = (None if self.interrupted_ns is None
                 else ns_to_seconds(t_ns - self.interrupted_ns))
        if (not self.lockstep_inputs and self.good_weights is not None
                and stall_made(since)):
            # The stall's error, not the law's (core.supervisor.stall_made): the weights
            # it had, u_a held at its value until timing is good.
            self.tally.count('stall_faults')
            self.augmenter.resume_after_fault(self.good_weights)
            self.log.warn(f"{fault} {since:.3f} s after an interruption: taken for the stall's, "
                          'weights kept, u_a held until timing is good')
            self._interrupt_guard(t_ns, 'estimation error after an interruption')
            self._apply_enabled()
            return
        self.fault = fault
        self.tally.error('fault', True, f'adaptation switched off: {fault}')
        self.log.error(f'augmenter fault, adaptation switched off and weights reset: {fault}')
        self.set_user_enabled(False)
        self._out.adaptation_switched_off = True

    # --- warm start ---------------------------------------------------------------
    def start_warm(self, wait_s: float, topic: str = 'augmenter/weights') -> bool:
        """
        Warm-start from the file's weights, or wait up to ``wait_s`` (wall time) for the graph's.

        Returns True while waiting (the node then listens on ``topic`` and calls
        ``offer_graph_weights`` and ``warm_tick``).
        """
        self.warm_topic = topic
        if self.warm_weights is not None:
            self._engage_warm(self.warm_weights, 'file')
        elif wait_s > 0.0:
            self.warming = True
            self._apply_enabled()
            self.warm_deadline = self.wall_s() + wait_s
            self.log.info(f'waiting up to {wait_s:g} s for {topic} to warm-start from')
        return self.warming

    def _engage_warm(self, weights, source: str) -> None:
        """Take warm weights; u_a fades in once the guard has seen good timing."""
        try:
            self.augmenter.set_weights(weights)     # the core validates (projection bound)
        except ValueError as exc:
            self.log.warn(f'warm-start weights from {source} ignored: {exc}')
            source = f'none ({source} refused)'
        else:
            self.start_disengaged = f'warm start from {source}: waiting for good timing'
            self.cold_start = False
            if self.guard is not None and self.guard.proving and self.last_done_ns is not None:
                # Warm weights are no cold start: the guard's full resume, not the short proof.
                self._interrupt_guard(self.last_done_ns, self.start_disengaged)
        self.tally.put('warm_start', source)
        self.warming = False
        self._apply_enabled()

    def offer_graph_weights(self, values: Sequence[float]) -> bool:
        """Weights another publisher sent on augmenter/weights; True if the wait ended."""
        if not self.warming:
            return False
        try:
            weights = finite_weights(values)
        except ValueError as exc:
            self.tally.reject(self.log, 'weights', str(exc))
            return False
        self.log.info(f'warm start from {self.warm_topic}: {list(weights)}')
        self._engage_warm(weights, 'graph')
        return True

    def warm_tick(self) -> bool:
        """End the wait for the graph's weights at its deadline (cold start); True if it ended."""
        if self.warming and self.wall_s() >= self.warm_deadline:
            self.log.info(f'no {self.warm_topic} within warm_start_wait: cold start')
            self.tally.put('warm_start', 'none (cold)')
            self.warming = False
            self._apply_enabled()
            return True
        return False

    def weights_to_save(self) -> Optional[Tuple[np.ndarray, int]]:
        """Return (What, stamp ns) to save if a sample moved them and no fault is raised."""
        last = self.last_done_ns
        if last is None or last == self.last_saved_ns or self.fault or self.warming:
            return None
        return self.augmenter.weights, last

    # --- inputs -------------------------------------------------------------------
    def on_total(self, t_ns: int, thrust_up: float) -> Outputs:
        """Thrust the plant applied over the interval from the stamp (N, up): the law's input."""
        self._out = Outputs()
        self.applied_ned[t_ns] = float(force_up_to_ned(thrust_up))
        while len(self.applied_ned) > PENDING_LIMIT:
            del self.applied_ned[min(self.applied_ned)]
        if self.lockstep_inputs:
            self._process()
        return self._out

    def on_applied_answer(self, stamp_ns: int, time_ref_ns: int, source: str) -> None:
        """Which sample's answers the plant applied over the interval: the applied lag."""
        self.plant_share.report(time_ref_ns, source)
        lag = applied_lag(stamp_ns, time_ref_ns, source)
        if lag is not None:
            self.lag_stats.add(lag)
            self._observe_timing(stamp_ns, lag, 'applied lag')

    def state_refused(self, reason: str) -> None:
        """Note a state message refused before the intake (wrong frame, unparsable)."""
        self._note_state_arrival()
        self.intake.refused()
        self.tally.reject(self.log, 'state', reason)

    def _note_state_arrival(self) -> None:
        now = self.wall_s()
        if self.state_seen_at is not None:
            self.starved_s = now - self.state_seen_at
        self.state_seen_at = now

    def on_state(self, t_ns: int, altitude: float, vertical_speed: float) -> Outputs:
        """One state sample (stamp ns, altitude m up, vertical speed m/s up)."""
        self._out = Outputs()
        self._note_state_arrival()
        sample = offer_state(self.intake, t_ns, altitude, vertical_speed, self.clock_ns(),
                             self.tally, self.log)
        if sample is None:
            return self._out
        if sample.kind is SampleKind.REPEAT:
            if self.last_answer is not None and self.last_answer.t_ns == sample.t_ns:
                self._out.items.append(self.last_answer)
            elif sample.t_ns in self.pending_state and self.lockstep_inputs:
                # The lockstep plant's retry of a sample still unprocessed: what it waits
                # for (thrust/total of the interval before) is not coming; go on without.
                self.retried_ns = sample.t_ns
                self._process()
            return self._out
        if sample.reanchored:
            self.last_done_ns = None    # the last one processed may be the outlier
        self.pending_state[sample.t_ns] = (sample.altitude, sample.vertical_speed,
                                           sample.gap or bool(sample.reanchored))
        self.waiting_since.setdefault(sample.t_ns, self.wall_s())
        self._process()
        return self._out

    def on_baseline(self, t_ns: int, thrust_up: float) -> Outputs:
        """Take the baseline's answer (stamp ns of its state, thrust N up)."""
        self._out = Outputs()
        reason = check_stamp(t_ns, self.clock_ns(), self.intake.limits.max_future_ns)
        if reason:
            self.tally.reject(self.log, 'thrust_baseline', reason)
            return self._out
        if self.last_done_ns is not None and t_ns <= self.last_done_ns:
            return self._out            # answer to a sample already processed (a retry)
        newest, interval = self.intake.last_ns, self.intake.interval_ns
        if (self.lockstep_inputs and newest is not None and interval
                and t_ns > newest + JUMP_FACTOR * interval):
            # The lockstep baseline answers the states the plant published, never one two
            # samples ahead of the newest: a foreign answer, kept out of the pairing.
            self.tally.reject(self.log, 'thrust_baseline',
                              f'stamp {ns_to_seconds(t_ns):.6f} s ahead of the state stream')
            return self._out
        if t_ns not in self.pending_baseline:
            self.waiting_since.setdefault(t_ns, self.wall_s())
        self.pending_baseline[t_ns] = thrust_up
        self._process()
        return self._out

    # --- the sample ---------------------------------------------------------------
    def _applied_ready(self) -> bool:
        """
        In lockstep, wait for the thrust applied over the last interval (exact replay).

        The plant publishes it with the next state, before any answer, but the
        executor may take thrust/baseline first; in real time nothing waits (the
        core assumes the commanded thrust when it is missing).
        """
        last = self.last_done_ns
        return (not self.lockstep_inputs or last is None or last in self.applied_ned
                or len(self.pending_state) > 2 or self.retried_ns in self.pending_state)

    def _process(self) -> None:
        """Process every state sample whose baseline answer has arrived, in order."""
        for t_ns in sorted(set(self.pending_state) & set(self.pending_baseline)):
            if not self._applied_ready():
                break
            altitude, speed, restart = self.pending_state.pop(t_ns)
            self._step(t_ns, altitude, speed, self.pending_baseline.pop(t_ns), restart)
        done = self.last_done_ns
        for t in [t for t in self.waiting_since
                  if t not in self.pending_state and t not in self.pending_baseline
                  or (done is not None and t <= done)]:
            del self.waiting_since[t]
        for pending in (self.pending_state, self.pending_baseline):
            for t in [t for t in pending if done is not None and t <= done]:
                del pending[t]      # older than what was processed: never completed
            while len(pending) > PENDING_LIMIT:
                del pending[min(pending)]
                self.tally.count('unmatched_samples')

    def _step(self, t_ns: int, altitude: float, speed: float, thrust_baseline_up: float,
              restart: bool = False) -> None:
        last = self.last_done_ns
        dt = 0.0 if last is None else ns_to_seconds(t_ns - last)
        timeout = self.config.state_timeout
        gap = last is not None and dt > timeout
        now_wall = self.wall_s()
        idle = (None if self.lockstep_inputs or self.answered_at is None
                else now_wall - self.answered_at)
        reason = interruption(dt if last is not None else None, idle, timeout)
        if reason:
            self.tally.count('state_gaps' if gap else 'answer_gaps')
            self.interrupted_ns = t_ns
            interval = self.intake.interval_ns
            share = resumed_share(self.plant_share.share, self.starved_s,
                                  dt if last is not None else 0.0, timeout,
                                  ns_to_seconds(interval) if interval else 0.0)
            # u_a is held at the share the plant applied meanwhile (core.answers rule 4)
            # while the weights catch up with the samples this augmenter missed (the
            # guard), then goes on without a step (core.augmenter: held out, and back
            # without a bump); a frozen plant (one sample further) missed nothing.
            if share < 1.0 or gap:
                self._interrupt_guard(t_ns, reason)
            if not self.lockstep_inputs:
                self.augmenter.limit_authority(share)
        if restart or gap or dt <= 0.0:
            # A gap, a re-anchor, or nothing to integrate from (no sample processed since
            # a re-anchor: a sample accepted before it whose answer came late): restart
            # the observer at y (weights kept), integrate nothing over the interval.
            self.augmenter.reset()
            last, dt = None, 0.0
        self._observe_age(t_ns, dt)
        try:
            out = self._core_step(t_ns, last, altitude, speed, thrust_baseline_up, dt)
        except ValueError as exc:
            # The core refuses what it cannot integrate; the node must not die of it.
            self.tally.reject(self.log, 'state', f'{exc}; observer restarted')
            self.augmenter.reset()
            return
        if out.fault:
            self._on_fault(out.fault, t_ns)
        else:
            self.good_weights = out.weights
        self.last_authority = out.authority
        thrust_up = float(ned_to_force_up(out.thrust_adaptive))
        estimate_up = float(ned_to_force_up(out.matched_uncertainty))
        if not (math.isfinite(thrust_up) and math.isfinite(estimate_up)):
            self.tally.reject(self.log, 'state', 'augmenter output not finite; observer '
                              'restarted')
            self.augmenter.reset()
            return
        self.last_done_ns = t_ns
        self.answered_at = now_wall
        self.tally.sample_processed()
        self.last_answer = AdaptiveAnswer(t_ns, thrust_up, thrust_baseline_up)
        self._out.items.append(SampleAnswer(self.last_answer, state_ned_to_enu(out.x_ref),
                                            estimate_up,
                                            None if self.warming else out.weights))
        self.tally.put('loop_gain_kappa', round(out.loop_gain, 4))
        self.tally.put('matched_uncertainty_n', round(estimate_up, 4))

    def _observe_age(self, t_ns: int, dt: float) -> None:
        """Measure the sample's age (clock minus stamp); set the guard up at dt > 0."""
        if dt > 0.0:
            self._note_sample_time(dt)
            if self.guard is None:
                self.guard = TimingGuard(self._guard_config())
                self._log_margin()
                if self.start_disengaged and self.cold_start:
                    self._prove_guard(self.start_disengaged)
                elif self.start_disengaged:
                    self._interrupt_guard(t_ns, self.start_disengaged)
            elif self.pending_guard_change:
                before = self.guard.config.delay_margin
                self.guard.set_config(self._guard_config())
                self.pending_guard_change = False
                if self.margin != before:
                    self._log_margin()
            else:
                self._collect_margin_job()
        age = max(0.0, ns_to_seconds(self.clock_ns() - t_ns))
        self.age_stats.add(age)         # reported, not a rule (core.supervisor says why)

    def _core_step(self, t_ns: int, last: Optional[int], altitude: float, speed: float,
                   thrust_baseline_up: float, dt: float):
        """One core step; the thrust applied over the interval ending now, if reported."""
        applied = self.applied_ned.pop(last, None) if last is not None else None
        for t in [t for t in self.applied_ned if last is not None and t < last]:
            del self.applied_ned[t]
        u_b = force_up_to_ned(thrust_baseline_up)
        y = state_enu_to_ned(altitude, speed)
        if self.detector is not None:
            landed = feed_land_detector(self.detector, u_b, applied, y[1], dt)
            if landed != self.landed:
                self.landed = landed
                self.tally.count('land_detector_changes')
                self.log.info(f'land detector: {"landed" if landed else "in air"} at '
                              f'{ns_to_seconds(t_ns):.3f} s (weights '
                              f'{"frozen" if landed else "adapting"})')
                self._apply_enabled()
        offset = self._input_offset(self.augmenter.design)
        return self.augmenter.step(y, u_b + offset, dt,
                                   thrust_applied_ned=None if applied is None
                                   else applied + offset)

    # --- reports ------------------------------------------------------------------
    def waiting(self) -> Optional[str]:
        """Say what the oldest unprocessed sample waits for, once it waited WAIT_LOG_S."""
        if not self.waiting_since:
            return None
        t_ns = min(self.waiting_since)
        waited = self.wall_s() - self.waiting_since[t_ns]
        if waited < WAIT_LOG_S:
            return None
        if t_ns not in self.pending_state:
            wanted = 'its state (a thrust/baseline came first)'
        elif t_ns not in self.pending_baseline:
            wanted = 'thrust/baseline'
        else:
            wanted = 'thrust/total of the interval before it'
        return f'sample {ns_to_seconds(t_ns):.6f} s waits {waited:.1f} s (wall time) for {wanted}'

    def report(self) -> None:
        """Put the switch, the land detector, the timing and the guard into the tally."""
        tally = self.tally
        tally.warn('baseline', len(self.pending_state) > 5,
                   'state arriving without thrust/baseline')
        tally.put('adaptation_enabled', self.user_enabled)
        tally.put('land_detector', 'off' if self.detector is None else
                  'landed' if self.landed else 'in air')
        for key, stats in (('state_age', self.age_stats), ('applied_lag', self.lag_stats)):
            taken = stats.take()
            if taken is not None:
                p50, peak, _ = taken
                tally.put(f'{key}_p50_ms', round(1e3 * p50, 3))
                tally.put(f'{key}_max_ms', 'never applied' if peak == NEVER_APPLIED
                          else round(1e3 * peak, 3))
        if self.margin is not None:
            tally.put('delay_margin_ms', round(1e3 * self.margin, 3))
            tally.put('delay_margin_source', self.margin_source)
        guard = self.guard
        tally.put('guard', 'engaged' if guard is None or guard.engaged
                  else 'adapting, u_a held out' if guard.adapting else 'faded out')
        tally.put('guard_trips', 0 if guard is None else guard.trips)
        tally.warn('timing', guard is not None and not guard.engaged,
                   f'u_a faded out: {guard.reason}' if guard is not None else '')
        if self.last_authority is not None:
            tally.put('authority', round(self.last_authority, 3))
