"""
Input intake of the controllers: which state and setpoint samples are used (ROS-free).

A state sample passes, in this order:

1. *plausibility*: altitude and vertical speed finite and within
   ``IntakeLimits`` (default +-10 km, +-100 m/s);
2. *stamp*: positive, at most ``max_future`` ahead of the node clock;
3. *order*: a stamp equal to the last accepted one is a REPEAT (the lockstep
   plant's retry: answer again, do not integrate).  A later stamp, at most
   ``gap`` ahead, continues the stream and is NEW.  With ``hold_jumps``
   (strict order, for a stream that never drops a sample: the lockstep plant
   waits for every answer) it must also be at most ``jump_factor`` sample
   intervals ahead, once more for every sample refused since, and on the
   grid of the known interval: the plant's stamps lie on a fixed grid.  The
   interval is known once two consecutive steps that continue the stream agree
   (within ``GRID_TOLERANCE``), so one foreign stamp before the plant's first
   samples cannot set a grid the plant's samples only half fit.
   Without it, a jump beyond ``gap`` that lands on that grid (samples a
   subscriber dropped while it fell behind), or any jump before the interval
   is known, is NEW, flagged ``gap`` (not integrated).  Anything else (earlier than the last
   accepted stamp, or a jump further ahead off the grid) does not fit the
   stream and is held back, not processed.

Held-back samples never block the loop: ``reanchor_samples`` consecutive ones
that are consistent with each other (non-decreasing, each step at most
``gap``; the lockstep plant's retries of one stamp count) re-anchor the
stream at the newest of them, which is then NEW with ``gap`` set (integrate
nothing over the jump) and ``reanchored`` naming the reason: so a real pause
of the plant longer than ``gap`` resumes after ``reanchor_samples`` samples.
A sample behind the last accepted one that continues the stream from the
sample before it (within the jump limit of the interval known then) resumes
the stream at once: the last accepted sample was the outlier.  So a single
outlier stamp ahead of the plant's (a rogue publisher) blocks nothing: beyond
the jump limit it is dropped at no cost (the plant's next sample continues the
stream); within it, it is processed once and the plant's next sample resumes
the stream.  ``gap`` must exceed the plant's sample period.
"""

from dataclasses import dataclass
import enum
import math
from typing import List, Optional, Tuple, Union

from .units import ns_to_seconds, seconds_to_ns

ALTITUDE_LIMIT = 1.0e4
"""Default plausibility bound of altitude and altitude setpoint (m, +-)."""
VERTICAL_SPEED_LIMIT = 100.0
"""Default plausibility bound of vertical speed (m/s, +-)."""
THRUST_LIMIT = 1.0e5
"""Default plausibility bound of a thrust answer (N, +-), the largest thrust_max allowed."""
REANCHOR_SAMPLES = 3
"""Consecutive consistent held-back samples that re-anchor the stream."""
JUMP_FACTOR = 1.5
"""A step ahead by more than this many sample intervals is held back as a possible outlier."""
GRID_TOLERANCE = 0.01
"""Without strict order, a jump beyond ``gap`` that is a whole number of sample intervals
(within this fraction of one) is the plant's own grid: taken as a gap, not held back."""
"""A step ahead by more than this many sample intervals is held back as a possible outlier."""


class SampleKind(enum.Enum):
    """What a controller does with an accepted state sample."""

    NEW = 'new'
    """Process it: integrate over ``dt``."""
    REPEAT = 'repeat'
    """Same stamp as the last accepted sample (a retry): answer again, do not integrate."""


@dataclass(frozen=True)
class IntakeLimits:
    """Plausibility and timing limits of the intake (SI; stamps in ns)."""

    max_future_ns: int = seconds_to_ns(0.5)
    """Reject stamps more than this ahead of the node clock."""
    gap_ns: int = seconds_to_ns(0.1)
    """A step longer than this is a gap: not integrated (``dt`` 0), reported."""
    altitude: float = ALTITUDE_LIMIT
    vertical_speed: float = VERTICAL_SPEED_LIMIT
    reanchor_samples: int = REANCHOR_SAMPLES
    jump_factor: float = JUMP_FACTOR
    hold_jumps: bool = False
    """Hold back a jump ahead of the stream (strict order, for streams that never drop a
    sample, such as the lockstep plant's); False accepts it (a real-time subscriber
    under load drops samples when its queue overflows)."""

    def __post_init__(self) -> None:
        """Refuse limits that would make the intake reject everything or nothing."""
        for name in ('max_future_ns', 'gap_ns'):
            if int(getattr(self, name)) < 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)!r}')
        for name in ('altitude', 'vertical_speed', 'jump_factor'):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f'{name} must be positive and finite, got {v!r}')
        if int(self.reanchor_samples) < 1:
            raise ValueError(f'reanchor_samples must be >= 1, got {self.reanchor_samples!r}')


@dataclass(frozen=True)
class StateSample:
    """An accepted state sample (ENU, SI)."""

    kind: SampleKind
    t_ns: int
    altitude: float
    """m, up."""
    vertical_speed: float
    """m/s, up."""
    dt: float
    """Seconds since the previous accepted sample; 0 for the first one, a gap or a REPEAT."""
    gap: bool = False
    """True when the step from the previous sample was longer than the gap limit."""
    reanchored: str = ''
    """Non-empty when this sample re-anchored the stream: the reason, for the log."""


@dataclass(frozen=True)
class Rejection:
    """A sample the intake refused or held back; ``reason`` is for diagnostics."""

    reason: str
    held: bool = False
    """True if it was held back (it may still count towards a re-anchor)."""


def check_value(name: str, value: float, limit: float) -> Optional[str]:
    """Return why ``value`` is not finite within +-``limit``, or None when it is."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return f'{name} is not a number'
    if not math.isfinite(v):
        return f'non-finite {name}'
    if abs(v) > limit:
        return f'{name} {v:.6g} outside +-{limit:g}'
    return None


def check_stamp(t_ns: int, now_ns: int, max_future_ns: int) -> Optional[str]:
    """Return why a stamp is unusable (zero, negative, too far ahead), or None."""
    if t_ns <= 0:
        return 'zero or negative stamp'
    if now_ns > 0 and t_ns > now_ns + max_future_ns:
        return f'stamped {ns_to_seconds(t_ns - now_ns):.3f} s in the future'
    return None


class StateIntake:
    """
    Stamp gate, sample time, gaps and plausibility of one state stream.

    ``offer`` classifies a sample and, when it is accepted, advances the
    stream; see the module docstring for the rules.
    """

    def __init__(self, limits: IntakeLimits = IntakeLimits()) -> None:
        """Start an intake that has seen no sample."""
        self.limits = limits
        self.last_ns: Optional[int] = None
        """Stamp of the last accepted sample (ns)."""
        self.interval_ns: Optional[int] = None
        """The last sample interval that continued the stream (ns), once known."""
        self._held: List[int] = []
        self._missed = 0
        self._step_ns: Optional[int] = None
        """The last step that continued the stream (ns), the interval's candidate."""
        self._previous: Tuple[Optional[int], Optional[int]] = (None, None)

    @property
    def rate_hz(self) -> Optional[float]:
        """Return the running sample rate (Hz) from the stamps, once known."""
        if not self.interval_ns:
            return None
        return 1.0 / ns_to_seconds(self.interval_ns)

    def refused(self) -> None:
        """Note a sample refused before the intake saw it (wrong frame, unparsable)."""
        self._missed += 1

    def _max_step_ns(self) -> int:
        """
        Longest step ahead that continues the stream.

        ``gap``; with ``hold_jumps`` and a known interval, also at most jump_factor
        intervals, once more for every sample refused since the last accepted one
        (a NaN sample leaves a hole of one interval in the stream).
        """
        step = self.limits.gap_ns
        if self.interval_ns and self.limits.hold_jumps:
            step = min(step, int(self.limits.jump_factor * self.interval_ns
                                 * (1 + self._missed)))
        return step

    def _fits_grid(self, step_ns: int) -> bool:
        """
        With ``hold_jumps`` and a known interval: return True for a step on the stream's grid.

        The lockstep plant stamps every sample on its grid, so a sample off it (a
        foreign publisher's, 1 ms after the plant's) is held back rather than
        processed: processed, it would change the integrator and the observer and
        the flight would no longer be the offline run's.  Without ``hold_jumps``
        (real time) any forward step continues the stream.
        """
        return not (self.limits.hold_jumps and self.interval_ns) or self._on_grid(step_ns)

    def _on_grid(self, step_ns: int) -> bool:
        """Return True if a step is a whole number of known sample intervals (within 1 %)."""
        return self._on_grid_of(step_ns, self.interval_ns)

    @staticmethod
    def _on_grid_of(step_ns: int, interval: Optional[int]) -> bool:
        """Return True if a step is a whole number of ``interval`` (ns, within 1 %)."""
        if not interval:
            return False
        off = step_ns % interval
        return min(off, interval - off) <= GRID_TOLERANCE * interval

    def offer(self, t_ns: int, altitude: float, vertical_speed: float,
              now_ns: int = 0) -> Union[StateSample, Rejection]:
        """
        Classify one state sample stamped ``t_ns`` seen at node time ``now_ns`` (0: unknown).

        Returns a StateSample (NEW or REPEAT) or a Rejection with the reason.
        """
        lim = self.limits
        t_ns = int(t_ns)
        reason = (check_value('altitude', altitude, lim.altitude)
                  or check_value('vertical speed', vertical_speed, lim.vertical_speed)
                  or check_stamp(t_ns, int(now_ns), lim.max_future_ns))
        if reason:
            self._missed += 1
            return Rejection(reason)
        altitude, vertical_speed = float(altitude), float(vertical_speed)
        last = self.last_ns
        if last is None:
            return self._accept(t_ns, altitude, vertical_speed, 0, gap=False)
        if t_ns == last:
            self._held.clear()
            return StateSample(SampleKind.REPEAT, t_ns, altitude, vertical_speed, 0.0)
        step = t_ns - last
        if 0 < step <= self._max_step_ns() and self._fits_grid(step):
            self._held.clear()
            # A step over refused samples is several intervals: the interval stays.
            keep = self.limits.hold_jumps and self._missed and self.interval_ns
            return self._accept(t_ns, altitude, vertical_speed, step, gap=False,
                                interval_ns=None if keep else self._learned_interval(step))
        if step > 0 and not lim.hold_jumps and (not self.interval_ns or self._on_grid(step)):
            # Samples dropped by a subscriber that fell behind (its queue overflowed):
            # the plant's own grid, so a gap, taken at once (not integrated).
            self._held.clear()
            return self._accept(t_ns, altitude, vertical_speed, step, gap=True)
        resumed = self._resume(t_ns, altitude, vertical_speed)
        if resumed is not None:
            return resumed
        return self._hold(t_ns, altitude, vertical_speed, step)

    def _learned_interval(self, step_ns: int) -> Optional[int]:
        """Return the interval a continuing step sets: itself once known, else when it repeats."""
        previous, self._step_ns = self._step_ns, step_ns
        if self.interval_ns or (previous is not None
                                and abs(step_ns - previous) <= GRID_TOLERANCE * step_ns):
            return step_ns
        return None

    def _resume(self, t_ns: int, altitude: float, speed: float) -> Optional[StateSample]:
        """
        Accept a sample behind the last one that continues the stream from before it.

        Then the last accepted sample was the outlier (a rogue stamp ahead of the
        plant's): the stream resumes at once, with dt from the sample before it.
        """
        before, interval = self._previous
        if before is None or not interval or t_ns >= self.last_ns:
            return None
        step = t_ns - before
        if not 0 < step <= self.limits.jump_factor * interval * (1 + self._missed):
            return None
        if self.limits.hold_jumps and not self._on_grid_of(step, interval):
            return None
        outlier = self.last_ns
        self._held.clear()
        gap = step > self.limits.gap_ns
        sample = self._accept(t_ns, altitude, speed, step, gap=gap, interval_ns=interval,
                              reanchored=(f'resumed the stream at {ns_to_seconds(t_ns):.6f} s '
                                          'from the sample before the one stamped '
                                          f'{ns_to_seconds(outlier):.6f} s, an outlier'))
        self._previous = (before, interval)
        return sample

    def _accept(self, t_ns: int, altitude: float, speed: float, step_ns: int, gap: bool,
                reanchored: str = '', interval_ns: Optional[int] = None) -> StateSample:
        self._previous = (self.last_ns, self.interval_ns)
        self.last_ns = t_ns
        if interval_ns is not None:
            self.interval_ns = interval_ns
        self._missed = 0
        if gap:
            self._step_ns = None            # a jump is no interval
        dt = 0.0 if gap else ns_to_seconds(step_ns)
        return StateSample(SampleKind.NEW, t_ns, altitude, speed, dt, gap, reanchored)

    def _hold(self, t_ns: int, altitude: float, speed: float, step_ns: int):
        held = self._held
        chain_step = self.limits.gap_ns
        if held and not 0 <= t_ns - held[-1] <= chain_step:
            held.clear()
        held.append(t_ns)
        if step_ns < 0:
            what = f'out of order by {ns_to_seconds(-step_ns):.6f} s'
        else:
            what = f'{ns_to_seconds(step_ns):.6f} s ahead of the stream'
        if len(held) < self.limits.reanchor_samples:
            self._missed += 1
            return Rejection(f'{what} (held back, {len(held)} of '
                             f'{self.limits.reanchor_samples} to re-anchor)', held=True)
        held.clear()
        old = self.last_ns
        self.interval_ns = None
        return self._accept(t_ns, altitude, speed, step_ns, gap=True, reanchored=(
            f're-anchored at {ns_to_seconds(t_ns):.6f} s after '
            f'{self.limits.reanchor_samples} consistent samples {what} '
            f'(last accepted stamp {ns_to_seconds(old):.6f} s)'))


class SetpointIntake:
    """Stamp and range checks of the altitude setpoint topic (ENU)."""

    def __init__(self, max_future_ns: int = seconds_to_ns(0.5),
                 altitude_limit: float = ALTITUDE_LIMIT) -> None:
        """Accept setpoints within +-``altitude_limit`` m, stamped at most max_future ahead."""
        self.max_future_ns = int(max_future_ns)
        self.altitude_limit = float(altitude_limit)
        self.last_ns: Optional[int] = None

    def offer(self, t_ns: int, altitude: float, now_ns: int = 0) -> Optional[str]:
        """Return None when the setpoint is accepted (and remembered), else the reason."""
        reason = (check_value('setpoint', altitude, self.altitude_limit)
                  or check_stamp(int(t_ns), int(now_ns), self.max_future_ns))
        if reason:
            return reason
        if self.last_ns is not None and t_ns < self.last_ns:
            # A setpoint comes on change only: an older one may be overtaken; a newer
            # one always wins, and a bad future stamp is bounded by max_future.
            return f'out of order by {ns_to_seconds(self.last_ns - t_ns):.6f} s'
        self.last_ns = int(t_ns)
        return None


def offer_state(intake: StateIntake, t_ns: int, altitude: float, vertical_speed: float,
                now_ns: int, tally, log) -> Optional[StateSample]:
    """
    Offer one parsed state sample (ENU, stamp in ns) to a controller's intake.

    Returns the accepted StateSample (NEW or REPEAT), or None after counting and
    logging (throttled, through ``tally``) the rejection; a re-anchor is logged
    with its reason, a re-anchor and a gap are counted.
    """
    out = intake.offer(t_ns, altitude, vertical_speed, now_ns)
    if isinstance(out, Rejection):
        tally.reject(log, 'state_held' if out.held else 'state', out.reason)
        return None
    if out.reanchored:
        tally.count('state_reanchored')
        log.warn(f'state: {out.reanchored}')
    if out.gap:
        tally.count('state_gaps')
    return out
