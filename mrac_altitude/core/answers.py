"""
Which answer the plant applies at which sample: pairing, hold, timeout and faults.

The plant publishes a state sample (stamp t_k) and receives two answers to
it: u_b from the baseline and u_a from the augmenter, each stamped with the
state stamp it answers.  Over the interval [t_k, t_k+1] it applies one total
thrust.  This module is the one rule that picks it, shared by the offline
simulator (``core.simulation``) and the plant node, in lockstep and real time.

The rule, for the interval that starts at t:

1. *Own stamps only.*  An answer counts only if its stamp is one the plant
   published (``publish``).  A stamp after the newest published one is
   ``FUTURE``, one between published ones ``FOREIGN``, one older than the
   kept window ``EXPIRED``; all are counted and ignored, so no single message
   (a rogue, a clock jump) can block later valid answers.  The first answer
   to a stamp decides, whatever its value; later ones are ``REPEAT`` (the
   lockstep retry) and change nothing.  A non-finite answer, or one beyond ``answer_limit``, is
   ``IMPLAUSIBLE``.
2. *Faults.*  An answer takes effect only ``baseline_delay`` (u_b) or
   ``adaptive_delay`` (u_a) after the sample it answers, as if its message
   arrived that much later; the plant only changes thrust at samples, so a
   delay that is not a whole number of periods acts as the next whole number.
   The answers to the very first sample take effect at once (the vehicle
   starts on its controllers' first answer rather than on nothing), so the
   first few intervals of a delayed run apply the first answer.  A share
   ``adaptive_drop`` of the u_a answers is lost: decided per published sample
   from a generator seeded with ``seed``, so a run is repeatable and the
   simulator and the plant node lose the same samples.
3. *Pairing.*  u_b and u_a are applied as a pair answering the same state
   sample (the thesis's u = u_b + u_a, and u_a depends on u_b through the
   regressor): the newest sample both of whose answers are in effect.
4. *Timeout and hold.*  If that pair answers a sample more than
   ``command_timeout`` older than t (or there is none), the newest u_b in
   effect is applied, held; it is flagged stale when it too is older than
   ``command_timeout``.  With it goes the u_a of the last pair applied, held
   in full while no newer u_b is in effect (the baseline is silent too: a
   stalled baseline, plant link or machine; the pair is held as a whole, as
   the baseline alone would hold its u_b); while the augmenter alone is
   silent and the baseline flies on, held whole over ``adaptive_hold`` of u_b
   answers newer than that pair, then faded out linearly over
   ``adaptive_fade`` more (the baseline takes over the load u_a carried);
   ``held_adaptive_share`` is that factor.  A held u_a is a constant thrust:
   the baseline's loop flies as it does alone (its integrator takes any
   constant), whereas a fade is a ramp the baseline must follow, about
   ramp / Ki of altitude error (Ki = 1510 N/(m s) in the thesis design): the
   thesis's u_a carries 42-46 N at a 1 m hover (it cancels K1 x and gravity),
   and fading that over 1 s during a 0.5 s augmenter stall before the push
   cost 25 mm where the baseline alone moved 1.2 mm (bench/stalls_offline.py).
   The hold covers a stall of up to 2 s and the backlog after it; an
   augmenter that stays silent (killed, its link cut) is faded out after it.
   Dropping u_a to 0 at once instead made a 0.5 s stall of the baseline after
   the 50 N push lose 50 N for the whole stall (530 mm, against 128 mm for the
   baseline alone stalled alike).  The timeout counts from the sample's
   stamp, so an injected delay beyond it never pairs: the first sample's u_a
   is held, then fades out, as over a link that slow.

Lockstep readiness (``ready``) counts answers *received* for a stamp, whatever
their value or fate (implausible, dropped): a lost or refused answer never
stalls lockstep, and the rule above decides what is applied.

Stamps are integer nanoseconds; forces are passed through unchanged (the
simulator offers NED, and so does the plant node after ``core.frames``).

Points 2 to 4 are computed on arrays by ``plausible`` and ``choose_answers``
(one row per run): ``AnswerRule`` calls them with one row, the batch
simulator (``core.batch``) with one row per run, so the rule exists once.
"""

from collections import Counter, deque
from dataclasses import dataclass
from enum import Enum
import math
from typing import Deque, Dict, Optional, Set, Tuple

import numpy as np

from .elementwise import isfinite
from .records import frozen_record
from .scenario import Faults
from .units import seconds_to_ns

DEFAULT_COMMAND_TIMEOUT = 0.05
"""Default ``command_timeout`` (s), the plant node's parameter default."""
DEFAULT_ANSWER_LIMIT = 1.0e5
"""Default largest plausible |answer| (N): the largest total thrust a scenario may allow."""
DEFAULT_ADAPTIVE_FADE = 1.0
"""Default ``adaptive_fade`` (s): a held u_a fades out over this much newer u_b (rule 4)."""
DEFAULT_ADAPTIVE_HOLD = 2.5
"""Default ``adaptive_hold`` (s): a held u_a is held whole over this much newer u_b first."""
HISTORY_MARGIN_NS = seconds_to_ns(0.25)
"""Answers are kept this long beyond the longest delay or timeout (late real-time answers)."""


class Verdict(Enum):
    """What happened to one offered answer."""

    ACCEPTED = 'accepted'
    DROPPED = 'dropped'
    """Received for a published stamp, then lost to the ``adaptive_drop`` fault."""
    REPEAT = 'repeat'
    """A second answer to a stamp already answered: the first one stays."""
    FUTURE = 'future'
    """Stamped after the newest sample the plant published."""
    FOREIGN = 'foreign'
    """Not the stamp of any sample the plant published."""
    EXPIRED = 'expired'
    """The stamp of a sample older than the kept window."""
    IMPLAUSIBLE = 'implausible'
    """Non-finite, or |value| beyond ``answer_limit``."""

    @property
    def rejected(self) -> bool:
        """Return True for an answer refused as bad input (not a repeat or a drop)."""
        return self in (Verdict.FUTURE, Verdict.FOREIGN, Verdict.EXPIRED,
                        Verdict.IMPLAUSIBLE)


@dataclass(frozen=True)
class AppliedAnswer:
    """The answers applied over one interval (forces as offered, e.g. NED)."""

    thrust_baseline: float
    """u_b applied (0 before any u_b arrived)."""
    thrust_adaptive: float
    """u_a applied (without a pair: the last pair's, held or fading, rule 4)."""
    baseline_stamp_ns: Optional[int]
    """Stamp of the state sample the applied u_b answered (None: no u_b yet)."""
    adaptive_stamp_ns: Optional[int]
    """Stamp of the sample the applied u_a answered; None without a pair (rule 4)."""
    baseline_stale: bool
    """The applied u_b answers a sample older than ``command_timeout`` (held), or none."""
    adaptive_stale: bool
    """No pair within ``command_timeout``: u_a is the last pair's, held or fading (rule 4)."""
    adaptive_share: float = 1.0
    """Share (0..1) of the last pair's u_a applied (1 for a pair; rule 4 when stale)."""
    baseline_ahead: bool = False
    """Without a pair: the u_b applied is newer than the last pair's (the baseline flies on)."""

    @property
    def paired(self) -> bool:
        """Return True when u_b and u_a answer the same state sample."""
        return self.adaptive_stamp_ns is not None

    @property
    def held_pair(self) -> bool:
        """Return True when the last pair is held whole (no newer u_b: the loop is stalled)."""
        return not self.paired and not self.baseline_ahead and self.adaptive_share >= 1.0

    @property
    def source(self) -> str:
        """Return what was applied, as the plant reports it: pair, held, baseline or none."""
        if self.paired:
            return 'pair'
        if self.baseline_stamp_ns is None:
            return 'none'
        return 'held' if self.held_pair else 'baseline'


def plausible(thrust, answer_limit):
    """Return True (per element) for a finite answer within +-``answer_limit`` (N)."""
    within = abs(thrust) <= answer_limit
    if answer_limit < math.inf:
        return within           # NaN and +-inf are not within a finite limit
    return isfinite(thrust) & within


_NEVER = np.iinfo(np.int64).max


def _youngest(age_ns: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Index along the last axis of the smallest age where mask holds, -1 where none."""
    age_ns = np.asarray(age_ns)
    mask = np.asarray(mask)
    if age_ns.ndim == 1 and mask.ndim > 1:
        # The candidates' ages shared by all runs (the batch): walk them from the oldest
        # to the youngest, the first index winning ties, as argmin does; faster than a
        # row-wise argmin over many runs.
        out = np.full(mask.shape[:-1], -1, dtype=np.intp)
        for c in np.argsort(age_ns, kind='stable')[::-1]:
            out = np.where(mask[..., c], c, out)
        return out
    index = np.argmin(np.where(mask, age_ns, _NEVER), axis=-1)
    return np.where(mask.any(axis=-1), index, -1)


def held_adaptive_share(baseline_ahead_ns, fade_ns, hold_ns=0):
    """
    Share (0..1, per element) of the last pair's u_a the plant applies without a pair.

    ``baseline_ahead_ns``: the stamp of the u_b in effect minus that pair's
    (0 while the baseline is silent too: held in full); ``hold_ns``: held in
    full up to this far ahead; ``fade_ns``: then the fade (0: u_a counts as 0
    at once).  Rule 4 of the module doc.
    """
    ahead = np.asarray(baseline_ahead_ns, dtype=float) - float(hold_ns)
    if not fade_ns:
        return np.where(ahead <= 0, 1.0, 0.0)
    return np.clip(1.0 - ahead / float(fade_ns), 0.0, 1.0)


def choose_answers(age_ns: np.ndarray, first: np.ndarray, baseline_kept: np.ndarray,
                   adaptive_kept: np.ndarray, baseline_delay_ns, adaptive_delay_ns,
                   timeout_ns) -> Tuple[np.ndarray, np.ndarray]:
    """
    Pick the answers in effect at t (rules 2 to 4 of the module doc), on arrays.

    Candidates (answered samples, in any order) lie along the last axis, runs
    along the leading ones: ``age_ns`` is t minus the sample's stamp (integer
    ns), ``first`` marks the first published sample, ``baseline_kept`` /
    ``adaptive_kept`` a plausible answer that was kept (not dropped).  The
    delays and the timeout (integer ns) are scalars or broadcast per run.
    Returns (newest_baseline, pair), per run the candidate index of the
    youngest sample whose u_b is in effect, and of the youngest one within
    the timeout whose u_b and u_a both are; -1 where there is none.
    """
    baseline = baseline_kept & (age_ns >= 0) & (first | (age_ns >= baseline_delay_ns))
    pair = (baseline & adaptive_kept & (age_ns <= timeout_ns)
            & (first | (age_ns >= adaptive_delay_ns)))
    return _youngest(age_ns, baseline), _youngest(age_ns, pair)


# The verdicts as module constants: a member looked up on the Enum class is a slow call.
(_ACCEPTED, _DROPPED, _REPEAT, _FUTURE, _FOREIGN, _EXPIRED, _IMPLAUSIBLE) = (
    Verdict.ACCEPTED, Verdict.DROPPED, Verdict.REPEAT, Verdict.FUTURE, Verdict.FOREIGN,
    Verdict.EXPIRED, Verdict.IMPLAUSIBLE)

_COUNT_KEYS = {(which, v.value): f'{which}_{v.value}' for which in ('baseline', 'adaptive')
               for v in Verdict}
"""The count each verdict adds to (``AnswerRule.counts``), per answer (keyed by value: an
Enum member's hash is a Python call)."""


class AnswerRule:
    """
    The plant's answer bookkeeping: publish stamps, offer answers, select per interval.

    ``faults`` (delays in s, drop share, seed), ``command_timeout`` (s),
    ``adaptive_hold`` and ``adaptive_fade`` (s, rule 4), ``wait_adaptive``
    (lockstep also waits for u_a) and ``answer_limit`` (N, the largest
    plausible |answer|).  Counts of every verdict and of stale
    intervals are kept in ``counts`` (keys ``baseline_<verdict>``,
    ``adaptive_<verdict>``, ``stale_baseline_samples``, ``stale_adaptive_samples``).
    """

    def __init__(self, faults: Faults = Faults(),
                 command_timeout: float = DEFAULT_COMMAND_TIMEOUT,
                 wait_adaptive: bool = True,
                 answer_limit: float = DEFAULT_ANSWER_LIMIT,
                 adaptive_fade: float = DEFAULT_ADAPTIVE_FADE,
                 adaptive_hold: float = DEFAULT_ADAPTIVE_HOLD) -> None:
        """Validate the settings; raises ValueError naming the bad one."""
        for name, value in (('adaptive_fade', adaptive_fade), ('adaptive_hold', adaptive_hold)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0 s, got {value!r}')
        self._fade_ns = seconds_to_ns(adaptive_fade)
        self._hold_ns = seconds_to_ns(adaptive_hold)
        self._pair: Optional[tuple] = None          # (stamp, u_a) of the last pair applied
        for name, value in (('adaptive_delay', faults.adaptive_delay),
                            ('baseline_delay', faults.baseline_delay)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0 s, got {value!r}')
        if not 0.0 <= faults.adaptive_drop <= 1.0:
            raise ValueError(f'adaptive_drop must be within 0..1, got {faults.adaptive_drop!r}')
        if not (math.isfinite(answer_limit) and answer_limit > 0.0):
            raise ValueError(f'answer_limit must be positive and finite, got {answer_limit!r}')
        self.faults = faults
        self.wait_adaptive = bool(wait_adaptive)
        self.answer_limit = float(answer_limit)
        self._delay_ns = {'baseline': seconds_to_ns(faults.baseline_delay),
                          'adaptive': seconds_to_ns(faults.adaptive_delay)}
        self._undelayed = not any(self._delay_ns.values())
        self._drop = faults.adaptive_drop
        self.set_command_timeout(command_timeout)
        self._rng = np.random.default_rng(faults.seed)
        self._stamps: Deque[int] = deque()          # published, increasing
        self._lost: Dict[int, bool] = {}            # published stamp -> its u_a is lost
        self._values: Dict[str, Dict[int, float]] = {'baseline': {}, 'adaptive': {}}
        self._received: Dict[str, Set[int]] = {'baseline': set(), 'adaptive': set()}
        self._books = {which: (which == 'adaptive', self._values[which],
                               self._received[which],
                               {v.value: _COUNT_KEYS[which, v.value] for v in Verdict})
                       for which in ('baseline', 'adaptive')}
        """Per answer kind: (is u_a, accepted values, stamps received, count key per verdict)."""
        self._first: Optional[int] = None
        self._held: Optional[tuple] = None          # (stamp, u_b) newest u_b in effect
        self._adaptive_seen = False
        self.counts: Counter = Counter()

    def set_command_timeout(self, command_timeout: float) -> None:
        """Change ``command_timeout`` (s) from the next selection on."""
        if not (math.isfinite(command_timeout) and command_timeout >= 0.0):
            raise ValueError(f'command_timeout must be finite and >= 0 s, got '
                             f'{command_timeout!r}')
        self._timeout_ns = seconds_to_ns(command_timeout)
        self._horizon_ns = max(self._timeout_ns, *self._delay_ns.values()) + HISTORY_MARGIN_NS

    # --- the plant's side -----------------------------------------------------
    def publish(self, stamp_ns: int) -> None:
        """
        Record that the plant published the state sample stamped ``stamp_ns``.

        Publishing the newest stamp again (a retry) changes nothing; an older
        one is a programming error (ValueError).
        """
        stamp_ns = int(stamp_ns)
        stamps = self._stamps
        if stamps:
            if stamp_ns <= stamps[-1]:
                if stamp_ns == stamps[-1]:
                    return
                raise ValueError(f'stamps must increase: {stamp_ns} after {stamps[-1]}')
        else:
            self._first = stamp_ns
        stamps.append(stamp_ns)
        drop = self._drop
        self._lost[stamp_ns] = bool(drop) and bool(self._rng.random() < drop)
        oldest = stamp_ns - self._horizon_ns
        if stamps[0] < oldest:
            values_b, values_a = self._values['baseline'], self._values['adaptive']
            received_b, received_a = self._received['baseline'], self._received['adaptive']
            while stamps[0] < oldest:
                old = stamps.popleft()
                del self._lost[old]
                values_b.pop(old, None)
                values_a.pop(old, None)
                received_b.discard(old)
                received_a.discard(old)

    def offer_baseline(self, stamp_ns: int, thrust: float) -> Verdict:
        """Offer a u_b answer to the sample stamped ``stamp_ns``; returns its verdict."""
        return self._offer(self._books['baseline'], int(stamp_ns), float(thrust))

    def offer_adaptive(self, stamp_ns: int, thrust: float) -> Verdict:
        """Offer a u_a answer to the sample stamped ``stamp_ns``; returns its verdict."""
        return self._offer(self._books['adaptive'], int(stamp_ns), float(thrust))

    def _offer(self, book: tuple, stamp_ns: int, thrust: float) -> Verdict:
        """Judge one answer (rule 1, drops of rule 2), keep it if accepted, and count it."""
        adaptive, values, received, keys = book
        stamps = self._stamps
        lost = self._lost.get(stamp_ns)
        if not stamps or stamp_ns > stamps[-1]:
            verdict = _FUTURE
        elif lost is None:
            verdict = _EXPIRED if stamp_ns < stamps[0] else _FOREIGN
        elif stamp_ns in received:
            verdict = _REPEAT
        else:
            received.add(stamp_ns)
            if adaptive:
                self._adaptive_seen = True
            if not plausible(thrust, self.answer_limit):
                verdict = _IMPLAUSIBLE
            elif adaptive and lost:
                verdict = _DROPPED
            else:
                values[stamp_ns] = thrust
                verdict = _ACCEPTED
        self.counts[keys[verdict._value_]] += 1
        return verdict

    def ready(self, stamp_ns: int) -> bool:
        """Lockstep: return True once the sample's answers were received (any verdict)."""
        return (stamp_ns in self._received['baseline']
                and (not self.wait_adaptive or stamp_ns in self._received['adaptive']))

    def missing(self, stamp_ns: int) -> list:
        """Return the topics whose answer to the sample stamped ``stamp_ns`` lockstep awaits."""
        wanted = [('baseline', 'thrust/baseline')]
        if self.wait_adaptive:
            wanted.append(('adaptive', 'thrust/adaptive'))
        return [topic for which, topic in wanted if stamp_ns not in self._received[which]]

    @property
    def adaptive_seen(self) -> bool:
        """Return True once any u_a answer to a published stamp was received."""
        return self._adaptive_seen

    def _search(self, t_ns: int) -> Tuple[Optional[int], Optional[int]]:
        """Return the stamps (newest u_b in effect, pair) at ``t_ns`` by ``choose_answers``."""
        baseline, adaptive = self._values['baseline'], self._values['adaptive']
        # Candidates: every sample within the timeout (a pair) and every one newer than
        # the held u_b (a newer u_b to hold); older ones cannot change the choice.
        held = self._held[0] if self._held is not None else None
        candidates = []
        for s in reversed(self._stamps):
            if held is not None and s <= held and t_ns - s > self._timeout_ns:
                break
            candidates.append(s)
        if not candidates:
            return None, None
        age = t_ns - np.array(candidates, dtype=np.int64)
        i_b, i_pair = choose_answers(
            age, age == t_ns - self._first, np.array([s in baseline for s in candidates]),
            np.array([s in adaptive for s in candidates]), self._delay_ns['baseline'],
            self._delay_ns['adaptive'], self._timeout_ns)
        return (candidates[i_b] if i_b >= 0 else None,
                candidates[i_pair] if i_pair >= 0 else None)

    def select(self, t_ns: int) -> AppliedAnswer:
        """Return the answers to apply over the interval that starts at ``t_ns`` (module doc)."""
        t_ns = int(t_ns)
        baseline, adaptive = self._values['baseline'], self._values['adaptive']
        newest_b: Optional[int]
        pair: Optional[int]
        if t_ns in baseline and t_ns in adaptive and self._undelayed:
            # Without delays a sample answered in full is its own pair and the newest u_b:
            # choose_answers' result, without building the arrays (the common lockstep case).
            newest_b = pair = t_ns
        else:
            newest_b, pair = self._search(t_ns)
        if newest_b is not None and (self._held is None or newest_b > self._held[0]):
            self._held = (newest_b, baseline[newest_b])
        if pair is not None:
            applied = frozen_record(AppliedAnswer, thrust_baseline=baseline[pair],
                                    thrust_adaptive=adaptive[pair], baseline_stamp_ns=pair,
                                    adaptive_stamp_ns=pair, baseline_stale=False,
                                    adaptive_stale=False, adaptive_share=1.0,
                                    baseline_ahead=False)
            self._pair = (pair, adaptive[pair])
        else:
            b_stamp, u_b = self._held if self._held is not None else (None, 0.0)
            stale = b_stamp is None or t_ns - b_stamp > self._timeout_ns
            share, u_a, ahead = 0.0, 0.0, False
            if self._pair is not None and b_stamp is not None:
                share = float(held_adaptive_share(b_stamp - self._pair[0], self._fade_ns,
                                                  self._hold_ns))
                u_a = share * self._pair[1]
                ahead = b_stamp > self._pair[0]
            applied = AppliedAnswer(u_b, u_a, b_stamp, None, stale, True, share, ahead)
            self.counts['stale_adaptive_samples'] += 1
        if applied.baseline_stale:
            self.counts['stale_baseline_samples'] += 1
        return applied
