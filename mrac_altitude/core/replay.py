"""
Replay: what MRAC-OBA would have estimated and commanded on a recorded flight.

A recorded flight is plain arrays (``RecordedFlight``: time, ENU altitude and
vertical speed, the baseline's thrust and, where known, the thrust applied and
the adaptation switch).  ``replay_flight`` runs the core's ``MracObaAugmenter``
over it, sample by sample, with the same step the augmenter node calls, and
returns what it estimated and commanded (``ReplayResult``, ENU).

The engine is the one function ``replay_flight``.  Of the augmenter node's
per-sample rules it reproduces those of a lockstep run (``use_sim_time``):

* the sample time dt from consecutive stamps; the first sample starts the
  observer at the measured state;
* a gap longer than ``state_timeout`` restarts the observer at the measured
  state (weights kept), integrating nothing over the gap;
* the applied thrust: the thrust/total stamped at the previous sample is the
  thrust applied over the interval ending at this one (none: the commanded
  u_a is assumed), as the node pairs it;
* ``reference_model: nominal``: u_b and the applied thrust offset by m_nom g;
* the land detector (``land_detector``): fed the applied thrust (this
  sample's u_b when none is known) and the measured speed; weights frozen
  while landed; or a landed flag given per sample (``RecordedFlight.landed``);
* the switch ``adaptation_enabled`` per sample (set before the sample is
  processed), a fault switching adaptation off until the switch is set true
  again.

It does not reproduce the real-time rules: the timing guard (a late answer
fades u_a out), the start disengaged until timing is seen good, the share of
u_a resumed after an interruption, the stall-fault rule, the warm start from
a weights file or the graph (``initial_weights`` does the same for a replay),
and the intake's plausibility checks and re-anchoring (a recorded flight has
passed them already).
"""

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .adaptive_law import RobustConfig
from .augmenter import DEFAULT_GAMMA, DEFAULT_TRANSITION_TIME, MracObaAugmenter
from .design import Design, GRAVITY
from .frames import (force_up_to_ned, ned_to_force_up, ned_w_to_vertical_speed,
                     ned_z_to_altitude, state_enu_to_ned)
from .land_detector import feed_land_detector, LandDetector, LandDetectorParams

DEFAULT_STATE_TIMEOUT = 0.1
"""The augmenter node's default state_timeout (s)."""


@dataclass(frozen=True)
class RecordedFlight:
    """A recorded flight as plain arrays (ENU, SI), one entry per state sample."""

    t: np.ndarray
    """Sample times (s), strictly increasing."""
    altitude: np.ndarray
    """Altitude (m, up)."""
    vertical_speed: np.ndarray
    """Vertical speed (m/s, up)."""
    thrust_baseline: np.ndarray
    """The baseline's thrust u_b at each sample (N, up); for a foreign log the thrust flown."""
    thrust_applied: Optional[np.ndarray] = None
    """Total thrust applied over the interval starting at each sample (N, up; NaN unknown)."""
    adaptation_enabled: Optional[np.ndarray] = None
    """The adaptation switch at each sample (None: always as ``ReplayConfig.enabled``)."""
    landed: Optional[np.ndarray] = None
    """Landed flag per sample (weights frozen where True); None: no such flag."""

    def __post_init__(self) -> None:
        """Check shapes and finiteness (ValueError naming the array)."""
        n = np.size(self.t)
        if n < 2:
            raise ValueError(f'a flight needs at least 2 samples, got {n}')
        for name in ('t', 'altitude', 'vertical_speed', 'thrust_baseline'):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n,):
                raise ValueError(f'{name}: {a.shape[0] if a.ndim else 0} samples, t has {n}')
            if not np.all(np.isfinite(a)):
                k = int(np.flatnonzero(~np.isfinite(a))[0])
                raise ValueError(f'{name}: non-finite value at sample {k} (t = {self.t[k]:.3f} s)')
        if not np.all(np.diff(np.asarray(self.t, dtype=float)) > 0.0):
            raise ValueError('t must be strictly increasing')
        for name in ('thrust_applied', 'adaptation_enabled', 'landed'):
            a = getattr(self, name)
            if a is not None and np.shape(a) != (n,):
                raise ValueError(f'{name}: {np.shape(a)} values, t has {n}')


@dataclass(frozen=True)
class ReplayConfig:
    """The augmenter's parameters for a replay (as the node's, SI)."""

    design: Design
    gamma: Sequence[float] = DEFAULT_GAMMA
    on_disable: str = 'freeze'
    initial_weights: Optional[Sequence[float]] = None
    robust: RobustConfig = field(default_factory=RobustConfig)
    """Robust law in the augmenter's input frame (``core.models.augmenter_robust``)."""
    transition_time: float = DEFAULT_TRANSITION_TIME
    state_timeout: float = DEFAULT_STATE_TIMEOUT
    input_offset: float = 0.0
    """Offset (N, NED) of u_b and the applied thrust: m_nom g for 'nominal', else 0."""
    land_detector: Optional[LandDetectorParams] = None
    """Run the land detector (None: off, as the node's default)."""
    enabled: bool = True
    """adaptation_enabled where the flight does not say."""


@dataclass(frozen=True)
class ReplayResult:
    """What the augmenter estimated and commanded at each sample (ENU, SI)."""

    t: np.ndarray
    ref_altitude: np.ndarray
    ref_vertical_speed: np.ndarray
    thrust_adaptive: np.ndarray
    """u_a (N, up) as the node would have published it."""
    matched_uncertainty: np.ndarray
    """What^T f (N, up), the augmenter/disturbance_estimate."""
    weights: np.ndarray
    """What (N x 5, order g, z, w, u_b, 1), the augmenter/weights."""
    hover_thrust: np.ndarray
    """Thrust (N, up) at which the estimated model holds the vehicle still (``hover_thrust``)."""
    authority: np.ndarray
    enabled: np.ndarray
    landed: np.ndarray
    faults: tuple
    """(t, reason) of every sample at which the fault rule fired."""


def hover_thrust(design: Design, weights: np.ndarray, x_ned: np.ndarray, u_b_input,
                 input_offset: float = 0.0):
    """
    Thrust (N, up) at which the estimated model's acceleration is zero at state x.

    The observer's model is m_nom w' = -K1 x + K2 u_b + u_a + What^T f (NED,
    the augmenter's input frame); the vehicle's total thrust is u_b + u_a -
    offset, so the thrust that holds it still is offset + What^T f - K1 x +
    (K2 - 1) u_b whatever u_a is.  At the ideal weights of a vehicle of the
    nominal mass this is m g + d.  ``weights`` (5 or N x 5), ``x_ned`` (2 or
    N x 2), ``u_b_input`` (N, NED, input frame).
    """
    w = np.asarray(weights, dtype=float)
    x = np.asarray(x_ned, dtype=float)
    u_b = np.asarray(u_b_input, dtype=float)
    matched = (w[..., 0] * GRAVITY + w[..., 1] * x[..., 0] + w[..., 2] * x[..., 1]
               + w[..., 3] * u_b + w[..., 4])
    shaping = design.k1[0] * x[..., 0] + design.k1[1] * x[..., 1]
    return input_offset + matched - shaping + (design.k2 - 1.0) * u_b


def replay_flight(flight: RecordedFlight, config: ReplayConfig) -> ReplayResult:
    """Run MRAC-OBA over ``flight`` with ``config`` (the rules in the module doc)."""
    t = np.asarray(flight.t, dtype=float)
    n = t.size
    aug = MracObaAugmenter(config.design, gamma=config.gamma, on_disable=config.on_disable,
                           enabled=_switch(flight, config, 0),
                           initial_weights=config.initial_weights, robust=config.robust,
                           transition_time=config.transition_time)
    detector = (None if config.land_detector is None
                else LandDetector(config.design.nominal_mass, config.land_detector))
    offset = config.input_offset
    out = {k: np.zeros(n) for k in ('z', 'w', 'u_a', 'matched', 'hover', 'authority')}
    weights = np.zeros((n, 5))
    enabled = np.zeros(n, dtype=bool)
    landed = np.zeros(n, dtype=bool)
    faults = []
    user = _switch(flight, config, 0)
    fault = False
    is_landed = detector.landed if detector is not None else False
    aug.set_frozen(is_landed)
    last = None
    for k in range(n):
        want = _switch(flight, config, k)
        changed = want != user
        if changed:
            user = want
            fault = fault and not want        # true clears a fault
        y = state_enu_to_ned(flight.altitude[k], flight.vertical_speed[k])
        u_b = float(force_up_to_ned(flight.thrust_baseline[k]))
        dt = 0.0 if last is None else t[k] - t[last]
        if last is not None and dt > config.state_timeout:
            aug.reset()
            dt, last = 0.0, None
        applied = None
        if last is not None and flight.thrust_applied is not None:
            value = flight.thrust_applied[last]
            applied = None if not np.isfinite(value) else float(force_up_to_ned(value))
        now_landed = is_landed
        if detector is not None:
            now_landed = feed_land_detector(detector, u_b, applied, y[1], dt)
        elif flight.landed is not None:
            now_landed = bool(flight.landed[k])
        if changed or now_landed != is_landed:
            is_landed = now_landed
            aug.set_frozen(is_landed)
            if (user and not fault) != aug.enabled:
                aug.set_enabled(user and not fault)
        step = aug.step(y, u_b + offset, dt,
                        thrust_applied_ned=None if applied is None else applied + offset)
        if step.fault:
            fault = True
            faults.append((float(t[k]), step.fault))
        out['z'][k], out['w'][k] = step.x_ref
        out['u_a'][k] = step.thrust_adaptive
        out['matched'][k] = step.matched_uncertainty
        out['authority'][k] = step.authority
        out['hover'][k] = hover_thrust(config.design, step.weights, y, u_b + offset, offset)
        weights[k] = step.weights
        enabled[k] = step.enabled
        landed[k] = is_landed
        last = k
    return ReplayResult(t=t, ref_altitude=ned_z_to_altitude(out['z']),
                        ref_vertical_speed=ned_w_to_vertical_speed(out['w']),
                        thrust_adaptive=ned_to_force_up(out['u_a']),
                        matched_uncertainty=ned_to_force_up(out['matched']),
                        weights=weights, hover_thrust=out['hover'],
                        authority=out['authority'], enabled=enabled, landed=landed,
                        faults=tuple(faults))


def _switch(flight: RecordedFlight, config: ReplayConfig, k: int) -> bool:
    """adaptation_enabled at sample k: the flight's where it says, else the config's."""
    if flight.adaptation_enabled is None:
        return bool(config.enabled)
    value = flight.adaptation_enabled[k]
    return bool(config.enabled) if not np.isfinite(value) else bool(value)


def time_within(t: np.ndarray, values: np.ndarray, band: float,
                final: Optional[float] = None) -> Optional[float]:
    """
    First time after which ``values`` stay within ``band`` of ``final`` (default: the last).

    NaN entries are skipped; None when there is no finite value.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    if not np.any(ok):
        return None
    t, v = t[ok], v[ok]
    target = v[-1] if final is None else float(final)
    outside = np.flatnonzero(np.abs(v - target) > band)
    if outside.size == 0:
        return float(t[0])
    k = int(outside[-1]) + 1
    return float(t[k]) if k < t.size else None
