"""
MRAC observer-based augmentation (MRAC-OBA), sampled, NED.

Continuous law (thesis 3.17, 3.18, 3.28)::

    xhat' = Ar xhat + Br u_b + L (y - C xhat)        (reference model)
    e     = y - xhat
    What' = Gamma f e^T P Bo,   f = [g, z, w, u_b, 1]
    u_a   = -What^T f

The augmenter is three separable parts: the observer (core/observer.py, its
exact sampling), the update law (core/adaptive_law.py, the normalised
semi-implicit step and the robust modifications) and, here, how they are
joined: which input the observer sees, the authority fade, the output limits
and the fault rule.

The observer is fed the thrust actually applied, and why
--------------------------------------------------------
The vertical plant with its matched uncertainty (thesis 3.16) is::

    x' = Ar x + Br u_b + B (u_a + W^T f),   B = Bo m_nom / m

so, with ``observer_input='applied'`` (default), the observer is::

    xhat' = Ar xhat + Br u_b + Bo (u_a,applied + What^T f) + L (y - xhat)

with u_a,applied = (total thrust the plant applied) - u_b over the interval.
The error then obeys (B = Bo for brevity)::

    e' = (Ar - L C) e + Bo (W - What)^T f

driven by the estimation error alone: the delay between u_a and its effect,
and thrust the actuator could not give, are seen by both plant and observer
and cancel.  The adaptive loop (What -> e -> What) then no longer passes
through the transport delay, so a high Gamma does not eat the delay margin;
u_a acts as a (delayed) cancellation of the estimated uncertainty, which at
What = W* makes the vehicle behave like the reference model with its K1 and
u_b applied late, i.e. the baseline's loop with K1 added (a margin computed
in core/margins.py, printed by ``robust_report``).  Linearised at hover the
closed loop is block-triangular: the estimator (e, What) is autonomous and
stable for any delay, the plant is the delayed reference-model loop.  With
m != m_nom a coupling (m_nom/m - 1) Bo u_a,applied remains, about 20 % of
the thesis's at the thesis's 1.9 kg.  When the commanded thrust is applied at
once and unclipped, u_a,applied = -What^T f and the term vanishes: exactly
the thesis's observer (checked in test/core/test_augmenter.py).  For thrust
clipped by the actuator the same term is the pseudo-control hedge of
Johnson & Calise (2003): the reference model is moved by what the vehicle
really did, so e does not wind the weights up.  The caller passes the applied
total thrust (``thrust_applied_ned``: the plant's thrust/total, or an
autopilot's reported setpoint); without it, the commanded u_a is assumed.
``observer_input='commanded'`` keeps the thesis's observer.

Enable / disable, freeze, faults
--------------------------------
Disabled means u_a = 0: ``set_enabled`` moves the authority (the factor on u_a)
linearly to 0 or 1 over ``transition_time`` (0: at once).  The observer keeps
running; the weights are frozen while disabled (or fading out), or, with
``on_disable='reset'``, reset to their initial values once u_a has faded out.
The first enabled sample does not adapt, so with transition_time 0 it outputs
exactly -What_frozen^T f.  ``set_frozen`` holds the weights with u_a applied.

Held out, and back without a bump
---------------------------------
``set_held`` (the timing guard's hand-over to the baseline) leaves the switch
(and so the adaptation) as it is and holds u_a at the value it had: a constant
thrust, with no feedback through the late loop the guard distrusts, so the
vehicle flies as the baseline alone flies (its integrator takes any constant).
Released, u_a moves from that value to -What^T f: only the difference is faded.
Any move of u_a is a thrust ramp r (N/s) the baseline's integrator (Ki = Kt[2],
N/(m s)) follows with about r / Ki of altitude error, so a return after an
interruption lasts ``transition_time``, or |difference| / ``release_rate``
(Ki ``release_error``; DEFAULT_RELEASE_ERROR 0.5 mm) where that is longer,
but RELEASE_LONGEST (4 s) at most, so that u_a is back before it is needed.
A first engagement (held out since the start: a real-time start waiting for
good timing, in the climb) goes over ``transition_time``: the climb's own
transient takes the move there.  A permanent offset that kept u_a at its held
value is wrong: the law then learns the uncertainty at another split of u_b
and u_a and can invert the baseline's loop.  ``limit_authority`` makes the
next u_a start from a share of the last one (what the plant applied while it
did not hear this augmenter), in the same way.  A held or releasing u_a never
pulls u_b + u_a off a thrust limit u_b sits at (``off_the_limit``): the held
constant was taken at another operating point, and the baseline asks for all
it can get.  docs/ROBUSTNESS.md ("Stalls") has the numbers behind each rule.

Fault rule: if e leaves ``error_limit``, |What| the projection bound, or e,
What or u_a turn non-finite, ``step`` resets the weights to the initial ones,
disables adaptation at once (authority 0, no fade), restarts the observer
and returns a non-empty ``fault``.  Then nothing adapts until ``set_enabled``.
"""

from dataclasses import dataclass
from functools import partial
import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .adaptive_law import law_step, NormalisedGradientLaw, RobustConfig
from .design import Design, GRAVITY
from .elementwise import all_, any_, clip, dot, isfinite, sqrt, where
from .observer import discretise_observer, ReferenceObserver
from .records import frozen_record

__all__ = ['AugmenterOutput', 'check_gamma', 'DEFAULT_GAMMA', 'DEFAULT_TRANSITION_TIME',
           'discretise_observer', 'MracObaAugmenter', 'ON_DISABLE_MODES', 'RobustConfig']

ON_DISABLE_MODES = ('freeze', 'reset')
_FLOAT = np.dtype(float)

DEFAULT_GAMMA = (1.7e4, 1.7e4, 1.7e4, 1.7e4, 1.7e4)
"""Default diagonal of Gamma (order g, z, w, u_b, 1); see README for the choice."""
DEFAULT_TRANSITION_TIME = 0.5
"""Default fade time (s) of u_a when adaptation is switched."""


@dataclass(frozen=True)
class AugmenterOutput:
    """One sample of the augmenter (all NED, SI)."""

    x_ref: np.ndarray
    """Observer / reference-model state xhat = [z, w] at this sample."""
    error: np.ndarray
    """State estimation error e = y - xhat."""
    weights: np.ndarray
    """What used for this sample's u_a (order g, z, w, u_b, 1)."""
    thrust_adaptive: float
    """u_a (N, NED) after fade and limits; 0 when disabled."""
    matched_uncertainty: float
    """What^T f (N, NED): the estimated total matched uncertainty."""
    enabled: bool
    """Adaptation switched on (u_a may still be fading in)."""
    loop_gain: float
    """kappa of the normalised update at this sample (0 when it did not adapt)."""
    fault: str = ''
    """Why the fault rule fired at this sample ('' when it did not)."""
    saturated: bool = False
    """u_b - What^T f lay beyond the thrust limits or |u_a| beyond its limit."""
    authority: float = 1.0
    """Fade factor (0..1) applied to -What^T f."""
    frozen: bool = False
    """The weights were held at this sample (set_frozen, disabled or fading out)."""


def check_gamma(gamma: Sequence[float]) -> np.ndarray:
    """Return Gamma's diagonal as an array; ValueError unless 5 finite values >= 0."""
    try:
        g = np.asarray(gamma, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise ValueError(f'gamma must be 5 finite non-negative values, got {gamma!r}') from exc
    if g.shape != (5,) or not np.all(np.isfinite(g)) or np.any(g < 0.0):
        raise ValueError(f'gamma must be 5 finite non-negative values, got {gamma!r}')
    return g


SATURATION_MARGIN_SHARE = 0.02
"""The clip band's margin is at most this share of the thrust range (N per N)."""


def thrust_limits_ned(robust: RobustConfig) -> Tuple[Tuple[float, float], Tuple[float, float]]:
    """
    Return the vehicle's total thrust limits in NED, and the band u_b + u_a is clipped to.

    ``robust.thrust_limits`` is [min, max] (N, up); NED thrust is u = -T, so that
    is [-max, -min]; the clip band is wider by ``saturation_margin`` (N) each side, or
    by SATURATION_MARGIN_SHARE of the range where that is less (a small vehicle).
    """
    lo_up, hi_up = (float(v) for v in robust.thrust_limits)
    margin = effective_margin(robust)
    return (-hi_up, -lo_up), (-hi_up - margin, -lo_up + margin)


def effective_margin(robust: RobustConfig,
                     thrust_limits: Optional[Tuple[float, float]] = None) -> float:
    """
    Return the margin (N) by which u_b + u_a may pass the thrust limits.

    The configured ``saturation_margin``, at most SATURATION_MARGIN_SHARE of the range
    (``thrust_limits``, N up; default the robust law's).
    """
    lo_up, hi_up = robust.thrust_limits if thrust_limits is None else thrust_limits
    return min(float(robust.saturation_margin),
               SATURATION_MARGIN_SHARE * (float(hi_up) - float(lo_up)))


class AugmenterLimits(NamedTuple):
    """The augmenter's output limits and fault bounds: floats, or arrays over runs (NED)."""

    limits_ned: tuple
    """Total thrust limits (lo, hi) in NED: beyond them the output is saturated."""
    clip_ned: tuple
    """Band (lo, hi) that u_b + u_a is clipped to."""
    adaptive_limit: object
    """|u_a| <= this (N)."""
    error_limit: tuple
    """|e| beyond (m, m/s) is a fault (inf: no bound)."""
    weight_limit: object
    """|What| beyond this is a fault (inf: no bound)."""
    bounded: bool
    """Every bound above is finite (then the bounds alone catch non-finite values)."""


def augmenter_limits(robust: RobustConfig, weight_bound: float) -> AugmenterLimits:
    """``AugmenterLimits`` of one run's robust config and projection bound."""
    limits, band = thrust_limits_ned(robust)
    if robust.fault_checks:
        error_limit = (float(robust.error_limit[0]), float(robust.error_limit[1]))
        weight_limit = float(weight_bound) * (1.0 + 1e-9)
    else:
        error_limit, weight_limit = (math.inf, math.inf), math.inf
    bounded = all(math.isfinite(v) for v in error_limit + (weight_limit,))
    return AugmenterLimits(limits, band, float(robust.adaptive_thrust_limit), error_limit,
                           weight_limit, bounded)


DEFAULT_RELEASE_ERROR = 0.5e-3
"""Altitude error (m) a release of a held u_a may cost the baseline: its move's rate bound."""

BLEND_PERIODS = 2.0
"""A release blends u_a towards the computed value by at most this many sample periods
per sample (the period taken as the shortest dt seen)."""


def release_rate(design: Design, release_error: float) -> float:
    """
    Rate bound (N/s) of a released u_a's move: the baseline's Ki times ``release_error``.

    The baseline's integrator (Ki = Kt[2], N/(m s)) follows a thrust ramp r
    (N/s) with an altitude error of about r / Ki, so a move at this rate costs
    about ``release_error`` (m).  inf (no bound) without an integral gain.
    """
    ki = abs(float(design.Kt[2]))
    rate = ki * float(release_error)
    return rate if math.isfinite(ki) and ki > 0.0 and rate > 0.0 else math.inf


RELEASE_LONGEST = 4.0
"""Longest a release lasts (s; transition_time where that is longer): u_a must be back
before it is needed again (a real-time start engages at 1-2 s, the thesis's push is at 10 s)."""


def release_time(delta: float, transition_time: float, rate: float,
                 longest: float = RELEASE_LONGEST) -> float:
    """
    Duration (s) of a release that moves u_a by ``delta`` (N).

    ``transition_time``, or ``|delta| / rate`` where that is longer, but no
    longer than ``longest``; 0 (at once) with a transition_time of 0.
    """
    if transition_time <= 0.0:
        return 0.0
    return max(transition_time, min(longest, abs(float(delta)) / rate))


FAULT_REASONS = ('', 'non-finite estimation error, weights or u_a', 'estimation error',
                 'weights')
"""Fault codes of ``fault_code``: 0 none, 1 non-finite, 2 |e| beyond, 3 |What| beyond."""


def saturation_push(u_b, raw, lim: AugmenterLimits):
    """Sign (1.0, -1.0; 0.0: none) of a u_a change that drives a saturated output deeper."""
    lo, hi = lim.limits_ned
    total = u_b + raw
    limit = lim.adaptive_limit
    up = (total > hi) | (raw > limit)
    down = (total < lo) | (raw < -limit)
    if up is False and down is False:       # one run, not saturated
        return 0.0
    return where(up, 1.0, where(down, -1.0, 0.0))


def limit_adaptive(u_b, u_a, lim: AugmenterLimits):
    """Clip u_a: u_b + u_a within the limits plus margin, then |u_a| <= its limit."""
    lo, hi = lim.clip_ned
    total = u_b + u_a
    over, under = total > hi, total < lo
    if over is not False or under is not False:     # (one run within the band: as is)
        u_a = where(over, hi - u_b, where(under, lo - u_b, u_a))
    return clip(u_a, -lim.adaptive_limit, lim.adaptive_limit)


LIMIT_TOLERANCE = 1e-9
"""N: u_b this close to a thrust limit sits at it (the baseline clipped it there)."""


def off_the_limit(u_b: float, u_a: float, lim: AugmenterLimits) -> float:
    """
    Cut a held or releasing u_a that would pull u_b + u_a off the thrust limit u_b sits at.

    With u_b at the minimum thrust (NED: at or above ``limits_ned[1]``) u_a adds no
    thrust (u_a >= 0), at the maximum it takes none away (u_a <= 0); else unchanged.
    """
    lo, hi = lim.limits_ned
    if u_b >= hi - LIMIT_TOLERANCE:
        return max(u_a, 0.0)
    if u_b <= lo + LIMIT_TOLERANCE:
        return min(u_a, 0.0)
    return u_a


def fault_code(e_z, e_w, norm2, raw, lim: AugmenterLimits):
    """Apply the fault rule: 0 where e, |What| and u_a are finite and in bounds, else why."""
    l_z, l_w = lim.error_limit
    ok = ((abs(e_z) <= l_z) & (abs(e_w) <= l_w) & (sqrt(norm2) <= lim.weight_limit)
          & isfinite(raw))
    if not lim.bounded:
        ok = ok & isfinite(e_z) & isfinite(e_w) & isfinite(norm2)
    if ok is True or all_(ok):
        return 0
    finite = isfinite(e_z) & isfinite(e_w) & isfinite(norm2) & isfinite(raw)
    beyond = (abs(e_z) > l_z) | (abs(e_w) > l_w)
    return where(finite, where(ok, 0, where(beyond, 2, 3)), 1)


def observer_matched_input(share, applied_adaptive, last_matched):
    """
    Return the matched input v the observer holds over the last interval (module doc).

    ``applied_adaptive`` is the u_a the plant applied (its total thrust minus the
    last u_b), ``last_matched`` the last What^T f; ``share`` the applied_share
    (0 for the thesis's commanded observer).
    """
    return share * (applied_adaptive + last_matched)


class AugmenterAnswer(NamedTuple):
    """What ``augmenter_answer`` returns (floats, or arrays over runs)."""

    weights: tuple
    norm2: object
    """|What|^2 of the weights returned."""
    thrust_adaptive: object
    matched: object
    raw: object
    """-What^T f before authority and limits."""
    push: object
    loop_gain: object
    fault: object
    """``fault_code``: 0 where none."""
    error: tuple
    regressor: tuple


def augmenter_answer(weights: tuple, norm2, y: tuple, x_ref: tuple, u_b, adapting,
                     authority, lim: AugmenterLimits, law, dt: float,
                     offset=0.0) -> AugmenterAnswer:
    """
    One sample of the augmenter after its observer; floats or arrays over runs.

    y, x_ref: measured and observer state (z, w); u_b the baseline's answer in
    the augmenter's input frame; ``adapting`` where the weights may move this
    sample; ``authority`` the fade factor on -What^T f; ``law`` the update law
    ``law(weights, f, e, dt, push, norm2) -> (new, kappa, |new|^2 or None)``
    (``core.adaptive_law.law_step`` with its parameters; only called, and so only
    needed, where ``adapting``).  ``norm2`` is |What|^2
    (None: computed).  The weights adapt (saturation-aware, judged on the u_a
    commanded: -What^T f + ``offset``), u_a = -What^T f + ``offset`` is faded
    and limited, and the fault rule is evaluated; the caller applies its
    consequence (``after_fault``).
    """
    y0, y1 = y
    e = (y0 - x_ref[0], y1 - x_ref[1])
    f = (GRAVITY, y0, y1, u_b, 1.0)
    w0, w1, w2, w3, w4 = weights
    matched = w0 * GRAVITY + w1 * y0 + w2 * y1 + w3 * u_b + w4 * 1.0     # dot(weights, f)
    raw = -matched
    push = saturation_push(u_b, raw + offset, lim)
    kappa = 0.0
    if adapting is True or (adapting is not False and any_(adapting)):
        new, kappa, new_norm2 = law(weights, f, e, dt, push, norm2)
        if adapting is True or all_(adapting):
            weights, norm2 = new, new_norm2
            w0, w1, w2, w3, w4 = weights
            matched = w0 * GRAVITY + w1 * y0 + w2 * y1 + w3 * u_b + w4 * 1.0
        else:
            weights = tuple(where(adapting, n, w) for n, w in zip(new, weights))
            keep = new_norm2 is None or norm2 is None
            norm2 = None if keep else where(adapting, new_norm2, norm2)
            kappa = where(adapting, kappa, 0.0)
            matched = where(adapting, dot(weights, f), matched)
        raw = -matched
    if norm2 is None:
        norm2 = dot(weights, weights)
    commanded = raw + offset
    u_a = (commanded if isinstance(authority, float) and authority == 1.0
           else authority * commanded)
    # Disabled means u_a == 0 exactly: the limits only ever shrink an active u_a.
    active = authority > 0.0
    u_a = limit_adaptive(u_b, u_a, lim) if active is True else where(
        active, limit_adaptive(u_b, u_a, lim), 0.0)
    return AugmenterAnswer(weights, norm2, u_a, matched, raw, push, kappa,
                           fault_code(e[0], e[1], norm2, raw, lim), e, f)


def after_fault(fault, answer: AugmenterAnswer, initial_weights: tuple) -> tuple:
    """
    Apply the fault rule's consequence where it fired: (weights, |W|^2, u_a, matched).

    The weights go back to the initial ones and u_a to 0 (the caller also
    disables adaptation and restarts the observer there).
    """
    weights = tuple(where(fault, w0, w) for w0, w in zip(initial_weights, answer.weights))
    norm2 = where(fault, dot(initial_weights, initial_weights), answer.norm2)
    matched = where(fault, dot(weights, answer.regressor), answer.matched)
    return weights, norm2, where(fault, 0.0, answer.thrust_adaptive), matched


class MracObaAugmenter:
    """Sampled MRAC-OBA augmenter: observer, update law, u_a, fade, limits, faults (NED)."""

    def __init__(self, design: Design, gamma: Sequence[float] = DEFAULT_GAMMA,
                 on_disable: str = 'freeze', enabled: bool = True,
                 initial_weights: Optional[Sequence[float]] = None,
                 robust: RobustConfig = RobustConfig(),
                 transition_time: float = DEFAULT_TRANSITION_TIME,
                 law: Optional[NormalisedGradientLaw] = None,
                 observer: Optional[ReferenceObserver] = None,
                 release_error: float = DEFAULT_RELEASE_ERROR) -> None:
        """
        Build the augmenter; ``gamma`` is the diagonal of Gamma (5 values >= 0).

        ``law`` and ``observer`` replace the package's update law and observer (for
        comparisons, bench/gamma_sweep.py); they take ``robust`` as they are given.
        ``release_error`` (m, > 0; inf: no bound) sizes the rate bound of a release
        (``release_rate``).
        """
        if not isinstance(robust, RobustConfig):
            raise ValueError(f'robust must be a RobustConfig, got {robust!r}')
        self.robust = robust
        self.law = law if law is not None else NormalisedGradientLaw(robust)
        self.observer = observer if observer is not None else ReferenceObserver(design)
        self.gamma = check_gamma(gamma)
        if on_disable not in ON_DISABLE_MODES:
            raise ValueError(f'on_disable must be one of {ON_DISABLE_MODES}, got {on_disable!r}')
        self.on_disable = on_disable
        self.set_transition_time(transition_time)
        self.release_error = float(release_error)
        if not (self.release_error > 0.0):
            raise ValueError(f'release_error must be > 0, got {release_error!r}')
        self.design = design
        self._configure(design)
        w0 = np.zeros(5) if initial_weights is None else self._check_weights(initial_weights)
        self.initial_weights = w0
        self.weights = w0.copy()
        self.enabled = bool(enabled)
        self.frozen = False
        self.held = False
        self.authority = 1.0 if self.enabled else 0.0
        self._enabled_last_sample = self.enabled
        self._reset_pending = False
        self._last_u_b = 0.0
        self._last_u_a = 0.0
        self._last_matched = 0.0
        self._blend_from: Optional[float] = None    # u_a a release moves away from
        self._blend_rate = math.inf                 # its rate bound (N/s)
        self._engaged = False                       # u_a has been applied (not held) once
        self._blend = 0.0                            # how far (0..1)
        self._shortest_dt = math.inf                 # s: the sample period, as seen
        self._held_value: Optional[float] = None    # u_a (N, NED) held while held
        self._resume_from: Optional[float] = None   # u_a the next output continues
        self._fault_u_a = 0.0                        # u_a before the last fault
        self._plain_observer: tuple = (None, False)  # (observer, its own advance)

    # --- configuration ---------------------------------------------------------
    def _configure(self, design: Design) -> None:
        self._pbo = (design.P @ design.Bo).ravel()
        self.law.configure(design)
        self._lim = augmenter_limits(self.robust, self.law.weight_bound)
        self._law_cache = None
        self.release_rate = release_rate(design, self.release_error)

    @property
    def weight_bound(self) -> float:
        """Projection radius W_max (inf without projection)."""
        return self.law.weight_bound

    def _check_weights(self, weights: Sequence[float]) -> np.ndarray:
        try:
            w = np.asarray(weights, dtype=float).ravel()
        except (TypeError, ValueError) as exc:
            raise ValueError(f'weights must be 5 finite values, got {weights!r}') from exc
        if w.shape != (5,) or not np.all(np.isfinite(w)):
            raise ValueError(f'weights must be 5 finite values, got {weights!r}')
        if np.linalg.norm(w) > self.weight_bound:
            raise ValueError(f'weights {w.tolist()} lie outside the projection bound '
                             f'|W| <= {self.weight_bound:.4g}')
        return w

    @staticmethod
    def _check_gamma(gamma: Sequence[float]) -> np.ndarray:
        """Validate gamma (kept for callers of the old name; use ``check_gamma``)."""
        return check_gamma(gamma)

    def set_gamma(self, gamma: Sequence[float]) -> None:
        """Change the adaptation gains (diagonal of Gamma) from the next sample."""
        self.gamma = check_gamma(gamma)

    def set_transition_time(self, transition_time: float) -> None:
        """Fade time (s, >= 0) of u_a after ``set_enabled``; 0 switches at once."""
        t = float(transition_time)
        if not (np.isfinite(t) and t >= 0.0):
            raise ValueError(f'transition_time must be finite and >= 0, got {transition_time!r}')
        self.transition_time = t

    def set_design(self, design: Design) -> None:
        """Swap the design (gains, L, P) from the next sample; state and weights stay."""
        self.design = design
        self.observer.set_design(design)
        self._configure(design)

    def set_enabled(self, enabled: bool) -> None:
        """Switch the adaptive term; u_a fades over transition_time from the next sample."""
        enabled = bool(enabled)
        if self.enabled and not enabled and self.on_disable == 'reset':
            self._reset_pending = True
        if enabled:
            self._reset_pending = False
        self.enabled = enabled

    def limit_authority(self, share: float) -> None:
        """
        Continue from ``share`` (0..1) of the last u_a: the next u_a (or the held one) is that.

        After an interruption: the share of u_a the plant applied meanwhile
        (core.answers rule 4), so the next u_a continues it without a step
        (0 where the plant flew on without u_a); 1 changes nothing.
        """
        share = float(np.clip(share, 0.0, 1.0))
        if share >= 1.0:
            return
        if self.held:
            last = self._last_u_a if self._held_value is None else self._held_value
            self._held_value = share * last
        else:
            self._resume_from = share * self._last_u_a

    def resume_after_fault(self, weights: Sequence[float]) -> None:
        """
        Undo the fault rule's switch-off: weights back to ``weights``, switched on again.

        For a fault the caller has taken for a stall's (core.supervisor.stall_made):
        u_a goes on from its value before the fault (or is held there, ``set_held``),
        so only the fault's own sample flew without it.
        """
        self.weights = self._check_weights(weights)
        self.enabled = True
        self._enabled_last_sample = False      # the first sample back does not adapt
        self.authority = 1.0
        self._last_u_a = self._resume_from = self._fault_u_a

    def set_held(self, held: bool) -> None:
        """
        Hold u_a out (True: authority fades to 0 and stays there) or release it (False).

        Unlike ``set_enabled(False)`` the switch stays as it is, so the weights keep
        adapting unless frozen (``set_frozen``) and ``on_disable='reset'`` does not
        apply: the timing guard's warm-up, where the weights catch up with what
        changed while u_a was out before it goes on.  While held u_a keeps the value
        it had (``limit_authority`` may lower it); released, it goes on from there
        (module doc: held out, and back without a bump).
        """
        held = bool(held)
        if self.held and not held and self._held_value is not None:
            self._resume_from = self._held_value
        if held and not self.held:
            self._held_value = None         # taken at the next sample: the last u_a
        self.held = held

    def set_frozen(self, frozen: bool) -> None:
        """Hold the weights (True) or let them adapt again (False); u_a stays applied."""
        self.frozen = bool(frozen)

    def set_weights(self, weights: Sequence[float]) -> None:
        """Warm start: What from now on (5 finite values within the projection bound)."""
        self.weights = self._check_weights(weights)

    def reset(self) -> None:
        """Forget the observer state (next sample restarts it); weights are kept."""
        self.observer.reset()

    # --- the sample --------------------------------------------------------------
    def _law(self, dt: float):
        """Return the update law as ``augmenter_answer`` calls it (kernel, or swapped law)."""
        if type(self.law).update is not NormalisedGradientLaw.update:
            return self._swapped_law
        cached = self._law_cache
        observer = self.observer
        if (cached is not None and getattr(observer, '_plain_discrete', False)
                and cached[0] is observer._cache and cached[0].dt == dt
                and cached[1] is self.gamma and cached[2] is self.initial_weights
                and cached[3] == (self.law.weight_bound, self.law.dead_zone)):
            return cached[4]        # as below: discrete(dt) would give cached[0]
        d = self.observer.discrete(dt)
        if (cached is None or cached[0] is not d or cached[1] is not self.gamma
                or cached[2] is not self.initial_weights
                or cached[3] != (self.law.weight_bound, self.law.dead_zone)):
            params = self.law.parameters(self.gamma, self._pbo, d.g_e, self.initial_weights)
            cached = (d, self.gamma, self.initial_weights,
                      (self.law.weight_bound, self.law.dead_zone), partial(law_step, params))
            self._law_cache = cached
        return cached[4]

    def _swapped_law(self, weights, f, error, dt, push, norm2):
        """Call a law given to the constructor with its public contract (arrays)."""
        d = self.observer.discrete(dt)
        new, kappa = self.law.update(np.array(weights, dtype=float), np.array(f, dtype=float),
                                     np.array(error, dtype=float), dt, self.gamma, self._pbo,
                                     d.g_e, self.initial_weights, int(push))
        return tuple(np.asarray(new, dtype=float).tolist()), float(kappa), None

    def step(self, y_ned: np.ndarray, thrust_baseline_ned: float, dt: float,
             thrust_applied_ned: Optional[float] = None) -> AugmenterOutput:
        """
        Process one sample: y = [z, w] measured, u_b at this sample, dt since last.

        ``thrust_applied_ned`` is the total thrust (u_b + u_a, N, NED) the plant
        applied over the interval that ended at this sample; None assumes the
        commanded one.  On the first sample (or after ``reset``) the observer
        starts at y and dt is ignored.  Raises ValueError for non-finite inputs.
        """
        y = y_ned
        if type(y) is not np.ndarray or y.dtype is not _FLOAT or y.shape != (2,):
            y = np.asarray(y_ned, dtype=float).reshape(2)
        y_values = y0, y1 = y.tolist()
        u_b = float(thrust_baseline_ned)
        if not (math.isfinite(y0) and math.isfinite(y1) and math.isfinite(u_b)):
            raise ValueError('augmenter inputs must be finite')
        if thrust_applied_ned is not None and not math.isfinite(thrust_applied_ned):
            raise ValueError('thrust_applied_ned must be finite')
        observer = self.observer
        plain = self._plain_observer
        if plain[0] is not observer:
            # The observer's own advance (not a replacement's): given y's floats too.
            plain = self._plain_observer = (
                observer, type(observer).advance is ReferenceObserver.advance)
        plain = plain[1]
        started = observer.x_ref is not None if plain else observer.started
        matched_input = 0.0
        robust = self.robust
        if started and robust.observer_input == 'applied':
            applied = (self._last_u_a if thrust_applied_ned is None
                       else float(thrust_applied_ned) - self._last_u_b)
            matched_input = observer_matched_input(robust.applied_share, applied,
                                                   self._last_matched)
        if plain:
            x_ref, x_values = observer.advance_values(y, y_values, dt, matched_input)
        else:
            x_ref = observer.advance(y, dt, matched_input)
            x_values = tuple(x_ref.tolist())
        enabled = self.enabled
        if self.authority != (1.0 if enabled else 0.0) or self._reset_pending:
            self._fade(dt if started else 0.0)
        adapting = started and enabled and self._enabled_last_sample and not self.frozen
        weights = tuple(self.weights.tolist())
        held = self.held
        offset = (self._offset(weights, (GRAVITY, y0, y1, u_b, 1.0))
                  if held or self._resume_from is not None else 0.0)
        lim = self._lim
        out = augmenter_answer(weights, None, y_values, x_values,
                               u_b, adapting, self.authority, lim,
                               self._law(dt) if adapting else None, dt, offset)
        saturated = (out.push != 0.0
                     or saturation_push(u_b, out.raw + offset, lim) != 0.0)
        weights, u_a, matched = out.weights, out.thrust_adaptive, out.matched
        if started and dt > 0.0:
            self._shortest_dt = min(self._shortest_dt, dt)
        if held:
            # Disabled while held: the held value fades out with the authority.
            value = self._held_value if self.enabled else self.authority * self._held_value
            cut = off_the_limit(u_b, value, self._lim) if value else 0.0
            if cut != value and self.enabled:
                self._held_value = cut          # held at the cut value from now on
            u_a = float(limit_adaptive(u_b, cut, self._lim)) if cut else 0.0
        elif self._blend_from is not None and self.enabled:
            # One sample moves the blend by at most two sample periods' worth: after a
            # late sample the plant would otherwise see the missed samples' move at once.
            # The move lasts transition_time, or longer where it is too large for the
            # baseline's integrator to follow within release_error (module doc).
            moved = min(dt, BLEND_PERIODS * self._shortest_dt)
            span = release_time(u_a - self._blend_from, self.transition_time,
                                self._blend_rate)
            step = moved / span if span > 0.0 else 1.0
            self._blend = min(1.0, self._blend + step)
            value = self._blend_from + self._blend * (u_a - self._blend_from)
            cut = off_the_limit(u_b, value, self._lim)
            if cut != value and self._blend < 1.0:
                self._blend_from, self._blend = cut, 0.0    # the move goes on from there
            u_a = float(limit_adaptive(u_b, cut, self._lim))
            if self._blend >= 1.0:
                self._blend_from = None
        else:
            self._blend_from = None
        fault = self._fault_reason(out) if out.fault else ''
        if fault:
            self._fault_u_a = self._last_u_a if self._held_value is None else self._held_value
            self._held_value = self._resume_from = self._blend_from = None
            weights, _, u_a, matched = after_fault(True, out, tuple(self.initial_weights))
            self.enabled = False
            self.authority = 0.0
            self._reset_pending = False
            observer.reset()
        else:
            observer.hold(y, u_b)
        self.weights = np.array(weights)
        self._last_u_b = u_b
        self._last_u_a = u_a
        self._engaged = self._engaged or (u_a != 0.0 and not held)
        self._last_matched = matched
        self._enabled_last_sample = self.enabled
        return frozen_record(
            AugmenterOutput,
            x_ref=x_ref, error=y - x_ref, weights=self.weights.copy(),
            thrust_adaptive=u_a, matched_uncertainty=matched, enabled=self.enabled,
            loop_gain=float(out.loop_gain), fault=fault, saturated=saturated,
            authority=self.authority,
            frozen=not adapting and (self.frozen or not self.enabled))

    def _offset(self, weights: tuple, f: tuple) -> float:
        """
        Return the offset on -What^T f (before this sample's update) for this sample.

        Held: the one that gives the held value (the law judges saturation on the
        u_a commanded); released (or told a share by ``limit_authority``): 0, and
        the move from the value it goes on from starts (module doc).
        """
        if self.held:
            if self._held_value is None:
                self._held_value = self._last_u_a
            if self.authority > 0.0:
                return self._held_value / self.authority + dot(weights, f)
            return 0.0
        if self._resume_from is not None:
            self._blend_from, self._blend = self._resume_from, 0.0
            self._resume_from = self._held_value = None
            # A first engagement (held out since the start: the climb) goes over
            # transition_time; a return after an interruption is rate-bound (module doc).
            self._blend_rate = self.release_rate if self._engaged else math.inf
        return 0.0

    def _fade(self, dt: float) -> None:
        """Move the authority towards 1 (enabled) or 0 over transition_time."""
        target = 1.0 if self.enabled else 0.0
        if self.authority != target:
            if self.transition_time <= 0.0:
                self.authority = target
            else:
                move = dt / self.transition_time
                self.authority = (min(target, self.authority + move) if target > self.authority
                                  else max(target, self.authority - move))
        if self._reset_pending and self.authority == 0.0:
            self.weights = self.initial_weights.copy()
            self._reset_pending = False

    def _fault_reason(self, out: AugmenterAnswer) -> str:
        """Return the fault rule's reason for ``out.fault`` ('' when it did not fire)."""
        code = int(out.fault)
        if code == 0:
            return ''
        if code == 1:
            return FAULT_REASONS[1]
        if code == 2:
            e_z, e_w = out.error
            limit = self.robust.error_limit
            return (f'estimation error e = [{e_z:.4g} m, {e_w:.4g} m/s] beyond '
                    f'[{limit[0]:g} m, {limit[1]:g} m/s]')
        return (f'|What| = {math.sqrt(out.norm2):.4g} beyond the projection bound '
                f'{self.weight_bound:.4g}')
