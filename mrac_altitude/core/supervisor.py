"""
Timing and safety guard of the adaptive term (ROS-free).

Why a guard
-----------
The adaptive loop of MRAC-OBA has a finite delay margin: with the answers
applied d samples late the closed loop is stable only up to some d_max that
depends on Gamma and the rate (issue 7: the thesis's Gamma = 1e4 I at 250 Hz
survives one sample and diverges at two).  A companion computer that is
loaded, or a link that stalls, can be later than that.  The baseline alone
tolerates more, so the safe answer to "too late" is to hand the vehicle to
the baseline: fade u_a out (bumpless) and freeze the weights so the update
law cannot wind up on an error that the delay, not the plant, produces; and
to re-engage once timing has been good for a while (hysteresis, so a loop
on the edge does not chatter between the two).  Re-engaging has two stages:
after ``adapt_share`` of that while the weights adapt again with u_a still
held out, then u_a fades in.  With the observer fed the thrust applied (u_a
held out: none), the estimation error is driven by the weight error alone,
so the weights catch up with what changed while they were frozen (a push, a
mass) before u_a acts on them; fading in stale weights instead made the
estimator's catch-up transient show in the thrust, 1.9 N from one sample to
the next after a kill and restart at Gamma 1.7e4 I.

What is measured
----------------
* the *age* of a state sample when the augmenter processes it (its clock
  minus the sample's stamp): the part of the lag spent before the augmenter;
* the *applied lag* of the answers: for the interval starting at sample k the
  plant reports (``plant/applied_answer``) which sample's answers it applied;
  k minus that sample is how late the pair took effect (``applied_lag``); an
  interval flown on u_b alone (u_a too late, dropped or missing) is infinitely
  late.

The guard decides on the applied lag, the quantity the adaptive loop's
stability depends on (it already contains the state's age: a sample processed
late is answered late).  The age is reported beside it but is not a rule: it
is measured against the augmenter's clock, so a sample clock that runs slow
(a simulator below real time) or is not synchronised with the augmenter's
makes it drift without any effect on the loop.  ``TimingGuard`` disengages
after ``trip_count`` late observations among the last ``window`` (one late
sample now and then is harmless; a run of them is what diverges), and
re-engages after ``resume_after`` seconds (sample time) without a late
observation; a real-time cold start (the initial weights, nothing to catch
up) is held out only until one ``window`` of observations in a row is on
time (``prove``).  An interruption (no samples for longer than the state timeout:
a link down, the plant paused) disengages it at once: u_a is held at its
value (core.augmenter) while the weights catch up, and goes on without a step.
"""

from collections import deque
from dataclasses import dataclass
import math
from typing import Deque, Optional, Sequence, Tuple

import numpy as np

from .answers import DEFAULT_ADAPTIVE_FADE, DEFAULT_ADAPTIVE_HOLD, held_adaptive_share
from .units import ns_to_seconds

NEVER_APPLIED = math.inf
"""Applied lag of an adaptive answer the plant never used (it flew u_b alone)."""


@dataclass(frozen=True)
class GuardConfig:
    """Thresholds of the timing guard (seconds of sample time)."""

    delay_margin: float
    """Largest lag (s) at which the adaptive loop is still stable (from the design)."""
    trip_count: int = 3
    """Late observations among the last ``window`` that disengage u_a."""
    window: int = 25
    """Number of recent observations considered (state ages and applied lags)."""
    resume_after: float = 1.0
    """Seconds (sample time) without a late observation before u_a fades back in."""
    adapt_share: float = 0.5
    """Adaptation resumes after this share of ``resume_after``, u_a still held out."""

    def __post_init__(self) -> None:
        """Refuse thresholds that make no sense, with the reason."""
        if not (math.isfinite(self.delay_margin) and self.delay_margin > 0.0):
            raise ValueError(f'delay_margin must be positive and finite, got '
                             f'{self.delay_margin!r}')
        if not 1 <= self.trip_count <= self.window:
            raise ValueError(f'trip_count must lie in 1..window ({self.window}), got '
                             f'{self.trip_count!r}')
        if not (math.isfinite(self.resume_after) and self.resume_after >= 0.0):
            raise ValueError(f'resume_after must be >= 0, got {self.resume_after!r}')
        if not (math.isfinite(self.adapt_share) and 0.0 <= self.adapt_share <= 1.0):
            raise ValueError(f'adapt_share must lie in 0..1, got {self.adapt_share!r}')


@dataclass(frozen=True)
class GuardDecision:
    """What the guard says after an observation."""

    engaged: bool
    """True: u_a may act and adapt; False: fade u_a out (hold it out)."""
    changed: bool
    """True when this observation switched ``engaged`` or ``adapting``."""
    reason: str
    """Why the guard disengaged (or '' while engaged)."""
    adapting: bool = True
    """True: the weights may adapt (engaged, or warming up with u_a held out)."""


class TimingGuard:
    """Disengage the adaptive term when answers are later than the delay margin."""

    def __init__(self, config: GuardConfig) -> None:
        """Start engaged with no observation."""
        self.config = config
        self._late: Deque[bool] = deque(maxlen=config.window)
        self._last_late_s = -math.inf
        self.engaged = True
        self.adapting = True
        self.reason = ''
        self.trips = 0
        self._proving: Optional[int] = None     # on-time observations in a row, proving a start

    def set_config(self, config: GuardConfig) -> None:
        """Change the thresholds (e.g. a new delay margin); history is kept."""
        self.config = config
        self._late = deque(self._late, maxlen=config.window)

    def observe(self, now_s: float, lag_s: float, what: str) -> GuardDecision:
        """
        Take one observation: a lag (s) of ``what`` at sample time ``now_s`` (s).

        ``what`` names the measurement ('state age' or 'applied lag') for the
        reason given when the guard disengages.
        """
        late = not (lag_s <= self.config.delay_margin)     # NaN and inf are late
        self._late.append(late)
        if late:
            self._last_late_s = max(self._last_late_s, now_s)
        if self._proving is not None:
            self._proving = 0 if late else self._proving + 1
            if self._proving < self.config.window:
                return GuardDecision(False, False, self.reason, False)
            self._proving = None
            self.engaged = self.adapting = True
            self.reason = ''
            self._late.clear()
            return GuardDecision(True, True, '', True)
        changed = False
        adapting = self.adapting
        if self.engaged and sum(self._late) >= self.config.trip_count:
            self.engaged, changed = False, True
            self.trips += 1
            shown = 'never applied' if lag_s == NEVER_APPLIED else f'{1e3 * lag_s:.1f} ms'
            self.reason = (f'{what} {shown} beyond the delay margin '
                           f'{1e3 * self.config.delay_margin:.1f} ms '
                           f'({sum(self._late)} of the last {len(self._late)} late)')
        elif not self.engaged and now_s - self._last_late_s >= self.config.resume_after:
            self.engaged, changed = True, True
            self.reason = ''
            self._late.clear()
        self.adapting = self.engaged or (
            now_s - self._last_late_s >= self.config.adapt_share * self.config.resume_after)
        changed = changed or self.adapting != adapting
        return GuardDecision(self.engaged, changed, self.reason, self.adapting)

    def prove(self, reason: str) -> GuardDecision:
        """
        Hold out until ``window`` observations in a row are on time (a cold start).

        A cold start has nothing to catch up (the weights are the initial
        ones): a window of on-time answers proves the timing, and u_a engages
        in the climb, where the thesis's flight engages it, not near the hover,
        where moving the thesis model's 45 N is a thrust ramp the baseline
        follows tens of mm behind (docs/ROBUSTNESS.md, the cold start).
        """
        self._proving = 0
        changed = self.engaged or self.adapting
        self.engaged, self.adapting, self.reason = False, False, reason
        return GuardDecision(False, changed, reason, False)

    @property
    def proving(self) -> bool:
        """Return True while a cold start's timing is being proven (``prove``)."""
        return self._proving is not None

    def interrupt(self, now_s: float, reason: str) -> GuardDecision:
        """Disengage at once (e.g. a gap in the samples); resume as after a late sample."""
        self._proving = None
        self._last_late_s = max(self._last_late_s, now_s)
        changed = self.engaged or self.adapting
        if self.engaged:
            self.trips += 1
        self.engaged, self.adapting, self.reason = False, False, reason
        return GuardDecision(False, changed, reason, False)


def interruption(stamp_gap_s: Optional[float], idle_s: Optional[float],
                 timeout_s: float) -> Optional[str]:
    """
    Why the plant has flown without this augmenter's u_a for a while, or None.

    ``stamp_gap_s``: time between this state sample's stamp and the last one
    answered (sample time); ``idle_s``: wall time (the augmenter's monotonic
    clock) since it last answered a sample, None in lockstep, where wall time
    does not count.  Either beyond ``timeout_s`` (the state timeout, longer than
    the plant's u_a timeout) means the plant applied no u_a meanwhile: u_a must
    restart from 0 authority and fade in, not jump back.

    Idle time, not the sample's age (augmenter clock minus stamp), catches a
    link that comes back and delivers what it held (stamps without a gap) and
    a stalled augmenter: the age is a comparison of two processes' clocks, and
    a real-time plant whose timer missed ticks stamps its samples ever later
    than wall time (20.144 s for a 20 s flight), so an age rule kept u_a out
    for the rest of a flight after the plant's first hiccup.
    """
    if stamp_gap_s is not None and stamp_gap_s > timeout_s:
        return f'no state sample for {stamp_gap_s:.3f} s'
    if idle_s is not None and idle_s > timeout_s:
        return f'no state sample answered for {idle_s:.3f} s'
    return None


def applied_lag(stamp_ns: int, time_ref_ns: int, source: str) -> Optional[float]:
    """
    Lag (s) of the answers the plant applied over the interval from ``stamp_ns``.

    From the plant's report (``plant/applied_answer``): ``time_ref_ns`` is the
    state sample whose u_b it applied, ``source`` 'pair' when u_a of that
    sample was applied with it, 'baseline' when u_b flew on without a u_a to
    pair with it (too late, dropped or missing: NEVER_APPLIED); 'held' (the
    last pair held whole, no newer u_b: the loop, not u_a, stalled) and
    anything else (no answer yet): None, no observation.  A stall is one event
    that ends, not the sustained lateness beyond the delay margin that the
    guard is there for; after it the pairs' own lags say whether timing is good.
    """
    if source == 'pair':
        return ns_to_seconds(int(stamp_ns) - int(time_ref_ns))
    if source == 'baseline':
        return NEVER_APPLIED
    return None


class PlantShare:
    """
    The share of u_a the plant applied, followed from its reports (``plant/applied_answer``).

    The plant's rule (core.answers rule 4): a pair applies u_a in full; without
    one the last pair's u_a is held whole while no newer u_b is in effect, and
    over ``hold_s`` of newer u_b, then fades over ``fade_s`` more.  After an
    interruption the augmenter resumes from this share (``share``), so its
    next u_a continues what the plant applied, without a step either way:
    whole after a stalled baseline or plant or a short stall of its own,
    partly or fully faded after a longer one or a cut link.
    """

    def __init__(self, fade_s: float, hold_s: float = DEFAULT_ADAPTIVE_HOLD) -> None:
        """Follow a plant whose held u_a is held ``hold_s``, then fades over ``fade_s`` (s)."""
        self._fade_ns = int(round(fade_s * 1e9))
        self._hold_ns = int(round(hold_s * 1e9))
        self._pair_ns: Optional[int] = None
        self.share = 1.0
        """Share (0..1) of u_a applied over the latest interval reported."""

    def report(self, time_ref_ns: int, source: str) -> float:
        """Take one report: the u_b sample applied and the source; return the share."""
        if source in ('pair', 'held'):
            if source == 'pair':
                self._pair_ns = int(time_ref_ns)
            self.share = 1.0
        elif source == 'baseline':
            self.share = (0.0 if self._pair_ns is None else float(
                held_adaptive_share(int(time_ref_ns) - self._pair_ns, self._fade_ns,
                                    self._hold_ns)))
        return self.share


def resumed_share(plant_share: float, starved_s: float, stamp_gap_s: float,
                  timeout_s: float, interval_s: float = 0.0,
                  fade_s: Optional[float] = None, hold_s: Optional[float] = None) -> float:
    """
    Return the authority (0..1) u_a resumes from after an interruption.

    ``plant_share``: the share the plant's last report gave (``PlantShare``);
    ``starved_s``: wall time without any state sample before this one, beyond
    ``timeout_s`` when this augmenter itself was frozen or its link cut (not
    when it only waited for a stalled baseline: states kept coming); then the
    reports of the interruption may not have arrived yet, and the plant's
    hold and fade (``hold_s``, ``fade_s``: core.answers' defaults when None)
    over the ``stamp_gap_s`` it flew without this augmenter is assumed,
    as if the baseline flew on (the smaller of the two wins).  The stamp gap
    counts beyond one sample ``interval_s``: a plant that froze steps on by one
    sample, with nothing flown without this augmenter meanwhile.
    """
    share = float(plant_share)
    if starved_s > timeout_s:
        fade_ns = int(round((DEFAULT_ADAPTIVE_FADE if fade_s is None else fade_s) * 1e9))
        missed_ns = int(round(max(0.0, stamp_gap_s - interval_s) * 1e9))
        hold_ns = int(round((DEFAULT_ADAPTIVE_HOLD if hold_s is None else hold_s) * 1e9))
        share = min(share, float(held_adaptive_share(missed_ns, fade_ns, hold_ns)))
    return share


STALL_GRACE_S = 2.0
"""A fault this soon (s of sample time) after an interruption is taken for the stall's."""


def stall_made(since_interruption_s: Optional[float], grace_s: float = STALL_GRACE_S) -> bool:
    """
    Return True when an estimation-error fault is the stall's, not the law's.

    ``since_interruption_s``: sample time since the last interruption (a gap in
    the samples, a re-anchor, a wall-time pause; None: none yet).  A stall
    makes the vehicle, the observer and the answers part ways for a moment: the
    observer restarts at the gap, but the samples just around it (a backlog
    answered late, a u_b the plant no longer keeps) can still throw e out of
    bounds, and a vehicle that fell metres while its baseline was stalled keeps
    doing so while it recovers.  Within ``grace_s`` after an interruption every
    such fault restarts the observer and hands u_a to the guard (held at its
    value before the fault, going on once timing is good) with the weights it
    had; a fault later than that is the law's and switches adaptation off for
    good.
    """
    return since_interruption_s is not None and 0.0 <= since_interruption_s <= grace_s


class PeriodStats:
    """Median and largest value of a measurement over one reporting period."""

    def __init__(self) -> None:
        """Start empty."""
        self._values: list = []

    def add(self, value: float) -> None:
        """Add one value (non-finite values count towards the maximum only)."""
        self._values.append(float(value))

    def take(self) -> Optional[Tuple[float, float, int]]:
        """Return (p50, max, count) of the period and start a new one; None if empty."""
        if not self._values:
            return None
        values = np.asarray(self._values)
        self._values = []
        finite = values[np.isfinite(values)]
        p50 = float(np.median(finite)) if finite.size else math.inf
        return p50, float(np.max(values)), int(values.size)


def delay_margin_of(source, rate_hz: Optional[float] = None,
                    fallback_samples: float = 1.0) -> Tuple[float, str]:
    """
    Delay margin (s) the design gives, and where it came from.

    Looks for a ``delay_margin`` (s) or ``delay_margin_samples`` on ``source``
    (the core augmenter or its design); without one, ``fallback_samples``
    samples at ``rate_hz`` (the thesis law at 250 Hz tolerates one sample).
    """
    for obj in (source, getattr(source, 'design', None)):
        if obj is None:
            continue
        value = getattr(obj, 'delay_margin', None)
        value = value() if callable(value) else value
        if value is not None and math.isfinite(value) and value > 0.0:
            return float(value), 'design'
        samples = getattr(obj, 'delay_margin_samples', None)
        samples = samples() if callable(samples) else samples
        if samples is not None and rate_hz and math.isfinite(samples) and samples > 0:
            return float(samples) / rate_hz, 'design'
    rate = rate_hz or 250.0
    return fallback_samples / rate, f'fallback: {fallback_samples:g} sample at {rate:g} Hz'


def finite_weights(values: Sequence[float], size: int = 5) -> np.ndarray:
    """Return ``values`` as an array of ``size`` finite floats; ValueError otherwise."""
    w = np.asarray(values, dtype=float).ravel()
    if w.shape != (size,) or not np.all(np.isfinite(w)):
        raise ValueError(f'weights must be {size} finite values, got {list(values)!r}')
    return w


def design_delay_margin(design, rate_hz: float, gamma: Sequence[float],
                        robust=None) -> Optional[float]:
    """
    Delay margin (s) of the sampled loop from the core's linearisation, if it has one.

    Seconds of compute (core.margins steps the loop's Jacobian for every delay),
    so the node runs it in a worker process.  None when the core has no
    ``margins`` module or the loop is unstable even without delay.
    """
    try:
        from .margins import delay_margin
    except ImportError:
        return None
    if design is None:
        return None                     # a warm-up call: the imports only
    kwargs = {} if robust is None else {'robust': robust}
    margin = delay_margin(design, rate_hz, gamma, **kwargs)
    return margin.seconds if margin.samples >= 1 else None
