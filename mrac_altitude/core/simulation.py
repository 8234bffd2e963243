"""
Offline closed loop: plant + baseline + MRAC-OBA augmenter at the controller rate.

Per sample k (t_k = k / rate_hz): measure x_k (with the scenario's sensor
noise), the baseline computes u_b[k], the augmenter computes u_a[k] from
(x_k, u_b[k]), both answers go to the plant's answer rule
(``core.answers.AnswerRule``: pairing, hold, timeout and the scenario's
faults), and the plant integrates the total thrust it selects, after the
thrust limits, held until t_{k+1} (RK4 with substeps).  The ROS nodes call
exactly these core objects, one per node, in the same order, so a lockstep
run over ROS reproduces this one sample for sample, faults included.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from .answers import AnswerRule, DEFAULT_ANSWER_LIMIT, DEFAULT_COMMAND_TIMEOUT
from .augmenter import DEFAULT_GAMMA, MracObaAugmenter
from .design import Design, true_matched_uncertainty
from .frames import altitude_to_ned_z, force_up_to_ned
from .land_detector import feed_land_detector
from .models import (baseline_limits, make_baseline, make_land_detector,
                     make_scenario_plant, measure, plant_step, scenario_robust, SensorChain)
from .plant import SensorNoise
from .scenario import Scenario
from .units import NS_PER_S, ns_to_seconds


@dataclass(frozen=True)
class LoopConfig:
    """
    How the loop runs around a scenario: what the nodes' parameters set over ROS.

    The defaults are the nodes' defaults, so ``simulate(scenario)`` is what a
    lockstep flight of the shipped configuration gives.
    """

    substeps: int = 4
    """RK4 substeps per sample (plant ``substeps``)."""
    initial_altitude: float = 0.0
    """Altitude at t = 0 (m, up; plant ``initial_altitude``)."""
    command_timeout: float = DEFAULT_COMMAND_TIMEOUT
    """Without a pair of answers newer than this (s) the plant holds u_b and the last pair's
    u_a, fading (plant ``command_timeout``, core.answers rule 4)."""
    answer_limit: float = DEFAULT_ANSWER_LIMIT
    """Answers with |force| beyond this (N) are refused (plant ``thrust_answer_limit``)."""
    baseline_thrust_limits: Optional[Tuple[float, float]] = None
    """[min, max] (N, up) clamping u_b with anti-windup (the baseline node's
    ``thrust_min``/``thrust_max``); None: the vehicle's limits, as the scenario gives them
    (``core.models.baseline_limits``; ``baseline_thrust_limits: unlimited`` for none)."""

    def __post_init__(self) -> None:
        """Refuse settings the nodes' parameter ranges would refuse."""
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) \
                or self.substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {self.substeps!r}')
        if not np.isfinite(self.initial_altitude):
            raise ValueError(f'initial_altitude must be finite, got {self.initial_altitude!r}')
        limits = self.baseline_thrust_limits
        if limits is not None and not (len(limits) == 2 and 0.0 <= limits[0] < limits[1]):
            raise ValueError(f'baseline_thrust_limits must be [min, max] with 0 <= min < max, '
                             f'got {limits!r}')


@dataclass
class SimulationResult:
    """Per-sample arrays of one run, NED and SI (converted to ENU outside the core)."""

    t: np.ndarray
    x: np.ndarray
    """Plant state [z, w] (N x 2)."""
    x_measured: np.ndarray
    """The measured state y = x + noise the controllers saw (N x 2; the plant's ``state``);
    with a ``state_filter``, the filter's estimate."""
    x_ref: np.ndarray
    """Observer / reference-model state (N x 2)."""
    thrust_baseline: np.ndarray
    """u_b answered at each sample (N, NED)."""
    thrust_adaptive: np.ndarray
    """u_a answered at each sample (N, NED)."""
    thrust_applied: np.ndarray
    """Total thrust the plant applied over [t_k, t_k+1] after the answer rule and limits."""
    mass: np.ndarray
    disturbance: np.ndarray
    """True external force (N, NED)."""
    setpoint_z: np.ndarray
    weights: np.ndarray
    """What per sample (N x 5)."""
    matched_uncertainty: np.ndarray
    """Estimated What^T f (N, NED)."""
    true_matched_uncertainty: np.ndarray
    """Ideal W^T f for the true mass and disturbance (N, NED)."""
    adaptation_enabled: np.ndarray
    answer_lag: np.ndarray
    """t_k minus the stamp of the sample whose u_b was applied over [t_k, t_k+1] (s)."""
    adaptive_applied: np.ndarray
    """Whether a u_a (paired with that u_b) was applied, or it counted as 0."""
    counts: dict
    """The answer rule's counts (drops, stale intervals, ...)."""
    landed: Optional[np.ndarray] = None
    """Land detector's verdict per sample (all False without one): adaptation frozen."""


_FLOAT = np.dtype(float)


def _column(values: list, n: int, shape: tuple, dtype) -> np.ndarray:
    """Return the per-sample values of one record as an (n, *shape) array (zeros if none)."""
    if not values:
        return np.zeros((n,) + shape, dtype=dtype)
    if shape:
        # Per-sample float arrays (the loop's own): their bytes joined, several times
        # faster than concatenating the arrays; any other kind is concatenated.
        size = n * math.prod(shape)
        try:
            joined = b''.join(values)
        except (TypeError, BufferError):
            joined = b''
        if (dtype is float and len(joined) == 8 * size and values[0].dtype == _FLOAT
                and values[-1].dtype == _FLOAT):
            return np.frombuffer(joined, dtype=float).reshape((n,) + shape).copy()
        return np.concatenate(values).astype(dtype, copy=False).reshape((n,) + shape)
    return np.fromiter(values, dtype=dtype, count=n)


def sample_period_ns(rate_hz: float) -> int:
    """Sample period (integer ns) at a rate (Hz), as the plant node stamps its samples."""
    return int(round(NS_PER_S / rate_hz))


def _augmenter(scenario: Scenario, design: Design,
               augmenter: Optional[MracObaAugmenter]) -> MracObaAugmenter:
    if augmenter is None:
        # Told the vehicle's thrust limits (in its input frame: with the nominal reference
        # model it sees u_b + m_nom g, core.models).
        robust = scenario_robust(scenario.models, design, scenario.thrust_limits)
        return MracObaAugmenter(design, gamma=scenario.gamma or DEFAULT_GAMMA,
                                enabled=scenario.adaptation, robust=robust)
    if scenario.gamma is not None:
        raise ValueError("simulate: the scenario sets 'gamma' but a ready-made augmenter was "
                         'given; build the augmenter with that gamma, or drop the key')
    if bool(augmenter.enabled) != scenario.adaptation:
        given = 'enabled' if augmenter.enabled else 'disabled'
        raise ValueError(f'simulate: the scenario says adaptation: '
                         f'{str(scenario.adaptation).lower()} but the augmenter given is '
                         f'{given}; build it '
                         f'with enabled={scenario.adaptation}, or change the scenario')
    return augmenter


def simulate(scenario: Scenario, design: Optional[Design] = None,
             loop: LoopConfig = LoopConfig(),
             schedule: Optional[Sequence[Tuple[float, bool]]] = None,
             augmenter: Optional[MracObaAugmenter] = None) -> SimulationResult:
    """
    Run a scenario in closed loop and return per-sample arrays (NED).

    The scenario is the experiment (profiles, adaptation, gamma, noise, thrust
    limits, faults); ``loop`` is how the loop runs (the nodes' parameters).
    ``schedule`` is an optional list of (t, enabled) switches of the adaptive
    term, applied at the first sample at or after t, as a live parameter
    change would be.  ``augmenter`` replaces the default one (another law, or
    another ``on_disable``); it must agree with the scenario's ``adaptation``,
    and the scenario must not set ``gamma`` (ValueError otherwise, instead of
    silently ignoring either).  The recorded x is the true state; the
    controllers see it with the scenario's noise.
    """
    design = design or scenario.models.design()
    models = scenario.models
    augmenter = _augmenter(scenario, design, augmenter)
    dt = scenario.sample_time
    period_ns = sample_period_ns(scenario.rate_hz)
    n = scenario.num_samples
    baseline = make_baseline(models, design, *baseline_limits(
        models, scenario.thrust_limits, loop.baseline_thrust_limits))
    plant = make_scenario_plant(models, scenario.mass, scenario.disturbance,
                                initial_altitude=loop.initial_altitude, substeps=loop.substeps,
                                thrust_limits=scenario.thrust_limits,
                                effectiveness=scenario.thrust_effectiveness)
    sensors = SensorChain(models, dt, n)
    detector = make_land_detector(models, design)
    input_offset = models.augmenter_input_offset(design)
    noise_spec = scenario.noise
    noise = (SensorNoise(noise_spec.altitude_std, noise_spec.vertical_speed_std, noise_spec.seed)
             if noise_spec is not None else SensorNoise())
    rule = AnswerRule(scenario.faults, loop.command_timeout, answer_limit=loop.answer_limit)
    switches = sorted(schedule or [])

    # Per-sample values are gathered in lists (cheaper per sample than numpy item stores)
    # and made arrays once at the end.
    names = ('t', 'thrust_baseline', 'thrust_adaptive', 'thrust_applied', 'setpoint_z',
             'matched_uncertainty', 'answer_lag', 'x', 'x_measured', 'x_ref', 'weights',
             'adaptation_enabled', 'adaptive_applied', 'landed')
    lists = {name: [] for name in names}
    (rec_t, rec_ub, rec_ua, rec_u, rec_sp, rec_mu, rec_lag, rec_x, rec_y, rec_ref, rec_w,
     rec_en, rec_paired, rec_landed) = (lists[name].append for name in names)
    imu = getattr(plant, 'accelerometer_ned', None)     # a plant with its own IMU
    setpoint = scenario.setpoint
    # The per-sample calls, looked up once.
    observe, publish, baseline_step, augmenter_step = (sensors.observe, rule.publish,
                                                       baseline.step, augmenter.step)
    offer_baseline, offer_adaptive, select = (rule.offer_baseline, rule.offer_adaptive,
                                              rule.select)
    thrust_applied = None   # total thrust (NED) over the interval that ended at sample k
    for k in range(n):
        t = k * dt
        t_ns = k * period_ns
        while switches and switches[0][0] <= t + 1e-12:
            augmenter.set_enabled(switches.pop(0)[1])
        x = plant.x.copy()
        y = observe(x, measure(plant, noise), None if imu is None else imu())
        publish(t_ns)
        z_ref = altitude_to_ned_z(setpoint(t))
        u_b = baseline_step(y, z_ref, dt)
        landed = False
        if detector is not None:
            landed = bool(feed_land_detector(detector, u_b, thrust_applied, y[1], dt))
            augmenter.set_frozen(landed)
        out = augmenter_step(y, u_b + input_offset, dt,
                             thrust_applied_ned=(None if thrust_applied is None
                                                 else thrust_applied + input_offset))
        offer_baseline(t_ns, u_b)
        offer_adaptive(t_ns, out.thrust_adaptive)
        applied = select(t_ns)
        # The plant's sample interval (the plant node's too); after the last sample the
        # state it reaches is not recorded.
        u = plant_step(plant, applied.thrust_baseline, applied.thrust_adaptive, dt)
        thrust_applied = u
        rec_t(t)
        rec_x(x)
        rec_y(y)
        rec_ref(out.x_ref)
        rec_w(out.weights)
        rec_en(out.enabled)
        rec_paired(applied.paired)
        rec_landed(landed)
        rec_ub(u_b)
        rec_ua(out.thrust_adaptive)
        rec_u(u)
        rec_sp(z_ref)
        rec_mu(out.matched_uncertainty)
        rec_lag(math.nan if applied.baseline_stamp_ns is None
                else ns_to_seconds(t_ns - applied.baseline_stamp_ns))
    rec = {name: _column(lists[name], n, shape, dtype) for name, shape, dtype in (
        ('t', (), float), ('thrust_baseline', (), float), ('thrust_adaptive', (), float),
        ('thrust_applied', (), float), ('setpoint_z', (), float),
        ('matched_uncertainty', (), float), ('answer_lag', (), float))}
    rec_x = _column(lists['x'], n, (2,), float)
    rec_y = _column(lists['x_measured'], n, (2,), float)
    rec_ref = _column(lists['x_ref'], n, (2,), float)
    rec_w = _column(lists['weights'], n, (5,), float)
    rec_en = _column(lists['adaptation_enabled'], n, (), bool)
    rec_paired = _column(lists['adaptive_applied'], n, (), bool)
    rec_landed = _column(lists['landed'], n, (), bool)
    rec['mass'] = np.asarray(scenario.mass(rec['t']), dtype=float)
    rec['disturbance'] = force_up_to_ned(np.asarray(scenario.disturbance(rec['t']), float))
    true_w = true_matched_uncertainty(design, rec['mass'], rec['disturbance'], rec_x,
                                      rec['thrust_baseline'] + input_offset) - input_offset
    return SimulationResult(x=rec_x, x_measured=rec_y, x_ref=rec_ref, weights=rec_w,
                            adaptation_enabled=rec_en,
                            true_matched_uncertainty=true_w, adaptive_applied=rec_paired,
                            counts=dict(rule.counts), landed=rec_landed,
                            **rec)
