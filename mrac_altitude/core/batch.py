"""
Vectorised batch simulator: N runs, each with its own scenario, in one pass.

One numpy pass over time serves all N runs.

Every run follows exactly the per-sample order of ``core.simulation.simulate``
(measure, state filter, baseline, land detector, augmenter, answer rule,
thrust limits, plant) with the very step functions of the core modules,
called with arrays (one element per run) where ``simulate`` calls them with
floats: the vehicle (``core.vehicle``) and the linear plant
(``core.plant.linear_substeps``), the baselines (``core.baseline``,
``core.cascade``), the state filter, the land detector, the augmenter
(``core.observer.observer_advance``, ``core.augmenter.augmenter_answer`` with
``core.adaptive_law.law_step`` and every robust modification) and the answer
rule's choice (``core.answers.choose_answers``: pairing, hold, timeout,
delays; drops drawn from the run's ``faults.seed`` as the scalar rule draws
them).  test/core/test_batch.py checks random draws against ``simulate`` to
1e-9 m.  Whatever no run of the batch needs (noise, filter, detector,
cascade, vehicle, projection, hedging, answer search) is skipped for the
whole batch at that sample, and a parameter every run shares is one float.

Runs in one batch share duration, rate_hz and substeps; anything else (mass,
disturbance and setpoint profiles, Gamma, adaptation, model, baseline,
vehicle, filter, detector, noise, answer faults) is per run.  The loop
settings are ``LoopConfig``'s defaults (the nodes' defaults, as ``simulate``
without a ``loop``), e.g. ``command_timeout`` 0.05 s.  Profiles are evaluated per time
chunk: one value per run while no run's profile changes (chunks of
``CONSTANT_SAMPLES``), else one formula for every run whose breakpoints do
not fall inside the chunk and Profile's own formula for those that do.

Instead of full traces the batch returns per-run metrics (``METRICS``),
computed online; ``scalar_metrics`` computes the same from a
``SimulationResult`` so that any run can be checked with ``simulate``.
"""

from dataclasses import dataclass
from functools import partial
from typing import Dict, List, Optional, Sequence

import numpy as np

from .adaptive_law import law_step, NormalisedGradientLaw
from .answers import (choose_answers, DEFAULT_ADAPTIVE_FADE, DEFAULT_ADAPTIVE_HOLD,
                      DEFAULT_ANSWER_LIMIT, DEFAULT_COMMAND_TIMEOUT, held_adaptive_share,
                      plausible)
from .augmenter import (after_fault, augmenter_answer, augmenter_limits, DEFAULT_GAMMA,
                        discretise_observer, observer_matched_input)
from .baseline import thesis_baseline_step
from .cascade import cascade_step, CascadeGains
from .design import GRAVITY
from .elementwise import any_, per_run
from .land_detector import land_detector_step, LandDetectorParams
from .models import baseline_limits, scenario_robust
from .observer import observer_advance, observer_coefficients
from .plant import DEFAULT_THRUST_LIMITS, linear_acceleration, linear_substeps
from .scenario import Scenario
from .simulation import sample_period_ns
from .state_filter import filter_step, kalman_gain
from .units import seconds_to_ns
from .vehicle import vehicle_interval, VehicleParams

METRICS = ('peak_deviation', 'rms_error', 'rms_reference', 'peak_after_step', 'final_error',
           'max_thrust', 'diverged', 'fault')
"""Per-run metrics (ENU, SI): see ``scalar_metrics`` for the definitions."""

DIVERGED_ALTITUDE = 1.0e4
"""A run whose |altitude| passes this (m), or turns non-finite, counts as diverged."""

CHUNK_ELEMENTS = 1 << 17
"""Profile values per chunk (runs x stage times): small enough to stay in cache."""

DRAW_ELEMENTS = 1 << 21
"""Random draws held at once (samples x runs x 2): each generator is called per such block."""

CONSTANT_SAMPLES = 250
"""Samples per chunk where no run's setpoint, mass or disturbance changes."""


@dataclass(frozen=True)
class BatchRun:
    """One run of a batch: a scenario (its noise included) and optional adaptation override."""

    scenario: Scenario
    adaptation: Optional[bool] = None


@dataclass
class BatchResult:
    """Per-run metrics (arrays of N) and, with ``record``, the true state per sample."""

    metrics: Dict[str, np.ndarray]
    t: np.ndarray
    x: Optional[np.ndarray] = None
    """True NED state per sample and run (samples x N x 2), only with ``record``."""


def scalar_metrics(result, scenario: Scenario, metrics_start: float = 3.0) -> Dict[str, float]:
    """
    Metrics of one SimulationResult, as the batch computes them (ENU, SI).

    peak_deviation / rms_error: max and RMS of |altitude - setpoint| from
    ``metrics_start`` (s) on; rms_reference: RMS of altitude - reference-model
    altitude there; peak_after_step: max |altitude - setpoint| from the first
    disturbance step on (NaN without one); final_error: |altitude - setpoint| at
    the end; max_thrust: largest total thrust applied (N, up); diverged: 1.0 if
    the altitude passed DIVERGED_ALTITUDE or turned non-finite; fault: 1.0 if
    the augmenter's fault rule switched adaptation off during the run.
    """
    dev = np.abs(result.x[:, 0] - result.setpoint_z)
    ref = result.x[:, 0] - result.x_ref[:, 0]
    sel = result.t >= metrics_start - 1e-12
    steps = scenario.disturbance.step_times()
    after = result.t >= (steps[0] - 1e-12 if steps.size else np.inf)
    diverged = (not np.all(np.isfinite(result.x[:, 0]))
                or np.max(np.abs(result.x[:, 0])) > DIVERGED_ALTITUDE)
    return {'peak_deviation': float(np.max(dev[sel])) if sel.any() else float('nan'),
            'rms_error': float(np.sqrt(np.mean(dev[sel] ** 2))) if sel.any() else float('nan'),
            'rms_reference': float(np.sqrt(np.mean(ref[sel] ** 2))) if sel.any()
            else float('nan'),
            'peak_after_step': float(np.max(dev[after])) if after.any() else float('nan'),
            'final_error': float(dev[-1]),
            'max_thrust': float(np.max(-result.thrust_applied)),
            'diverged': float(diverged),
            'fault': float(bool(np.any(result.adaptation_enabled[:-1]
                                       & ~result.adaptation_enabled[1:])))}


class _Profiles:
    """Piecewise-linear profiles of N runs, evaluated at shared times."""

    def __init__(self, profiles: Sequence) -> None:
        self.profiles = list(profiles)
        width = max(len(p.times) for p in profiles)
        n = len(profiles)
        self.times = np.full((n, width), np.inf)
        self.values = np.zeros((n, width))
        self.last = np.array([len(p.times) - 1 for p in profiles])
        for i, p in enumerate(profiles):
            self.times[i, :len(p.times)] = p.times
            self.values[i, :len(p.times)] = p.values
            self.values[i, len(p.times):] = p.values[-1]
        self.rows = np.arange(n)

    def _index(self, t: float) -> np.ndarray:
        return (self.times <= t).sum(axis=1) - 1

    def at(self, times: np.ndarray) -> np.ndarray:
        """Values (N x len(times)) at the given times, exactly as Profile computes them."""
        idx0 = self._index(float(times.min()))
        idx1 = self._index(float(times.max()))
        rows = self.rows
        hold_first = idx0 < 0
        hold_last = idx0 >= self.last
        ramp = ~hold_first & ~hold_last
        lo = np.clip(idx0, 0, self.last)
        hi = np.minimum(lo + 1, self.last)
        v_lo = np.where(hold_first, self.values[:, 0], self.values[rows, lo])
        dv = np.where(ramp, self.values[rows, hi] - self.values[rows, lo], 0.0)
        t_lo = np.where(ramp, self.times[rows, lo], 0.0)
        span = np.where(ramp, self.times[rows, hi] - self.times[rows, lo], 1.0)
        span = np.where(span > 0.0, span, 1.0)
        if dv.any():
            out = v_lo[:, None] + ((times[None, :] - t_lo[:, None]) / span[:, None]) * dv[:, None]
        else:
            # No run ramps in this chunk: the formula gives v_lo + 0.0, i.e. v_lo.
            out = np.repeat(v_lo[:, None] + 0.0, len(times), axis=1)
        inside = np.nonzero(idx0 != idx1)[0]
        if inside.size:
            out[inside] = self._rows_at(inside, times)
        return out

    def _rows_at(self, rows: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Values of the given runs at times, as ``Profile.__call__`` computes them on arrays."""
        t = times[None, :]
        idx = (self.times[rows, :, None] <= t).sum(axis=1) - 1     # searchsorted, 'right'
        last = self.last[rows, None]
        r = rows[:, None]
        lo = np.clip(idx, 0, last)
        hi = np.clip(idx + 1, 0, last)
        t_lo, t_hi = self.times[r, lo], self.times[r, hi]
        v_lo, v_hi = self.values[r, lo], self.values[r, hi]
        span = np.where(t_hi > t_lo, t_hi - t_lo, 1.0)
        frac = np.where((idx >= 0) & (idx < last), np.clip((t - t_lo) / span, 0.0, 1.0), 0.0)
        return np.where(idx < 0, self.values[r, 0], v_lo + frac * (v_hi - v_lo))

    def constant(self, t_first: float, t_last: float) -> Optional[np.ndarray]:
        """
        Each run's value (N) if it holds from t_first to t_last, else None.

        The value is what ``at`` returns for every time in between (v_lo + 0.0).
        """
        idx0 = self._index(t_first)
        if np.any(idx0 != self._index(t_last)):
            return None
        rows = self.rows
        hold_first = idx0 < 0
        hold_last = idx0 >= self.last
        lo = np.clip(idx0, 0, self.last)
        hi = np.minimum(lo + 1, self.last)
        ramp = ~hold_first & ~hold_last
        if np.any(ramp & (self.values[rows, hi] != self.values[rows, lo])):
            return None
        return np.where(hold_first, self.values[:, 0], self.values[rows, lo]) + 0.0


def _stack_runs(items: Sequence):
    """Stack per-run NamedTuples field by field (tuples component-wise) with ``per_run``."""
    first = items[0]
    fields = {}
    for name in first._fields:
        values = [getattr(item, name) for item in items]
        if isinstance(values[0], tuple):
            fields[name] = tuple(per_run([v[c] for v in values])
                                 for c in range(len(values[0])))
        elif isinstance(values[0], bool):
            fields[name] = all(values)
        else:
            fields[name] = per_run(values)
    return type(first)(**fields)


def _stack(items: Sequence, cls) -> object:
    """Return an option dataclass whose fields are arrays over runs (for array functions)."""
    names = cls.__dataclass_fields__
    return cls(**{name: np.array([getattr(item, name) for item in items], dtype=float)
                  for name in names})


def simulate_batch(runs: Sequence[BatchRun], substeps: int = 4, record: bool = False,
                   metrics_start: float = 3.0) -> BatchResult:
    """Run every run of the batch at once; see the module docstring."""
    if not runs:
        raise ValueError('simulate_batch needs at least one run')
    first = runs[0].scenario
    for r in runs:
        if (r.scenario.rate_hz, r.scenario.duration) != (first.rate_hz, first.duration):
            raise ValueError('runs of one batch must share rate_hz and duration')
        if r.scenario.thrust_effectiveness is not None:
            raise ValueError('thrust_effectiveness: not modelled by the batch simulator; fly '
                             'the scenario with simulate')
    with np.errstate(all='ignore'):
        return _simulate(list(runs), substeps, record, metrics_start)


def _simulate(runs: List[BatchRun], substeps: int, record: bool,
              metrics_start: float) -> BatchResult:
    sc0 = runs[0].scenario
    N = len(runs)
    dt = sc0.sample_time
    n = sc0.num_samples
    h = dt / substeps
    models = [r.scenario.models for r in runs]

    # --- per-run constants ------------------------------------------------------------
    designs = {}
    for m in models:
        if m.reference_model not in designs:
            d = m.design()
            designs[m.reference_model] = (d, discretise_observer(d, dt))
    des = [designs[m.reference_model] for m in models]
    # Per run: the augmenter simulate builds (core.simulation._augmenter): the robust law
    # told the vehicle's thrust limits (core.models.scenario_robust), its update law's
    # parameters and its output limits; cached per distinct (model options, limits, gamma).
    law_params, limits, shares = [], [], []
    built = {}
    for m, d, r in zip(models, des, runs):
        gamma = tuple(float(g) for g in (r.scenario.gamma or DEFAULT_GAMMA))
        key = (m, r.scenario.thrust_limits, gamma)
        try:
            entry = built.get(key)
        except TypeError:                    # an unhashable option: no cache
            key, entry = None, None
        if entry is None:
            robust = scenario_robust(m, d[0], r.scenario.thrust_limits)
            law = NormalisedGradientLaw(robust)
            law.configure(d[0])
            entry = (law.parameters(gamma, (d[0].P @ d[0].Bo).ravel(), d[1][4], np.zeros(5)),
                     augmenter_limits(robust, law.weight_bound),
                     robust.applied_share if robust.observer_input == 'applied' else 0.0)
            if key is not None:
                built[key] = entry
        law_params.append(entry[0])
        limits.append(entry[1])
        shares.append(entry[2])
    law = partial(law_step, _stack_runs(law_params))
    lim = _stack_runs(limits)
    share = per_run(shares)
    # The observer's matrices (floats where the runs share a design).
    coef = observer_coefficients(*(np.array([d[1][c] for d in des]) for c in range(5)))
    kt = np.array([d[0].Kt for d in des])
    kt = tuple(per_run(kt[:, c]) for c in range(3))
    m_nom = np.array([d[0].nominal_mass for d in des])
    offset = per_run([m.augmenter_input_offset(d[0]) for m, d in zip(models, des)])
    enabled = np.array([r.scenario.adaptation if r.adaptation is None else bool(r.adaptation)
                        for r in runs])
    nonlinear = np.array([m.model == 'nonlinear' for m in models])
    cascade = np.array([m.baseline == 'cascade' for m in models])
    filtered = np.array([m.state_filter is not None for m in models])
    detected = np.array([m.land_detector is not None for m in models])
    any_nl, any_lin = nonlinear.any(), (~nonlinear).any()
    any_thesis, any_cascade = (~cascade).any(), cascade.any()
    any_filter, any_detector = filtered.any(), detected.any()

    vehicle = _stack([m.vehicle for m in models], VehicleParams)
    gains = _stack([m.cascade for m in models], CascadeGains)
    detector = _stack([m.land_detector or LandDetectorParams() for m in models],
                      LandDetectorParams)
    # Thrust limits: linear plant 0 .. inf (simulate's defaults), vehicle its rotor range.
    lin_limits = np.array([r.scenario.thrust_limits or DEFAULT_THRUST_LIMITS for r in runs],
                          dtype=float)
    plant_lo = np.where(nonlinear, vehicle.thrust_min_up, lin_limits[:, 0])
    plant_hi = np.where(nonlinear, vehicle.thrust_max_up, lin_limits[:, 1])
    # The baselines' anti-windup limits (up; None: unbounded), core.models.baseline_limits.
    base = np.array([[np.nan if v is None else v
                      for v in baseline_limits(m, r.scenario.thrust_limits)]
                     for m, r in zip(models, runs)], dtype=float).reshape(N, 2)
    base_lo = np.where(np.isnan(base[:, 0]), -np.inf, base[:, 0])
    base_hi = np.where(np.isnan(base[:, 1]), np.inf, base[:, 1])
    base_lo_ned, base_hi_ned = per_run(-base_hi), per_run(-base_lo)

    filt_gain = np.zeros((N, 2))
    accel_rngs = []
    for i, m in enumerate(models):
        if m.state_filter is not None:
            filt_gain[i] = kalman_gain(m.state_filter, dt)
            p = m.state_filter
            accel_rngs.append((i, p.acceleration_noise * p.acceleration_std,
                               np.random.default_rng(p.seed)))
    filt_gain_t = (filt_gain[:, 0], filt_gain[:, 1])
    noise_spec = [r.scenario.noise for r in runs]
    noise_std = np.array([(0.0, 0.0) if ns is None else (ns.altitude_std, ns.vertical_speed_std)
                          for ns in noise_spec], dtype=float)
    noise_rngs = [(i, noise_std[i], np.random.default_rng(int(noise_spec[i].seed)))
                  for i in np.nonzero(np.any(noise_std != 0.0, axis=1))[0]]
    # The draws of each run's generators come chunk by chunk, in the order the scalar
    # simulator draws them (core.plant.SensorNoise, core.state_filter.accelerometer_noise).
    chunk_samples = max(1, CHUNK_ELEMENTS // (N * 3 * substeps))
    draw_samples = max(1, min(n, DRAW_ELEMENTS // (N * 2)))
    meas_noise = np.zeros((draw_samples, N, 2)) if noise_rngs else None
    accel_noise = np.zeros((draw_samples, N)) if accel_rngs else None

    setpoint = _Profiles([r.scenario.setpoint for r in runs])
    mass = _Profiles([r.scenario.mass for r in runs])
    disturbance = _Profiles([r.scenario.disturbance for r in runs])
    step_time = np.array([(lambda s: s[0] if s.size else np.inf)(
        r.scenario.disturbance.step_times()) for r in runs])
    after_from = step_time - 1e-12

    # The answer rule (core.answers): each run's delays, its drop generator, and the
    # answers of the last `window` samples, enough for the longest delay and the timeout.
    period_ns = sample_period_ns(sc0.rate_hz)
    timeout_ns = seconds_to_ns(DEFAULT_COMMAND_TIMEOUT)
    fade_ns = seconds_to_ns(DEFAULT_ADAPTIVE_FADE)
    hold_ns = seconds_to_ns(DEFAULT_ADAPTIVE_HOLD)
    faults = [r.scenario.faults for r in runs]
    delay_b_ns = np.array([seconds_to_ns(f.baseline_delay) for f in faults], dtype=np.int64)
    delay_a_ns = np.array([seconds_to_ns(f.adaptive_delay) for f in faults], dtype=np.int64)
    delays = (delay_b_ns[:, None], delay_a_ns[:, None])
    any_delay = bool(delay_b_ns.any() or delay_a_ns.any())
    window = int(max(timeout_ns // period_ns, -(-delay_b_ns.max() // period_ns),
                     -(-delay_a_ns.max() // period_ns))) + 1
    slot_k = np.full(window, -1, dtype=np.int64)      # sample index held in each slot
    # Slots x runs, so that a sample's answers are one contiguous row.
    kept_b = np.zeros((window, N), dtype=bool)
    kept_a = np.zeros((window, N), dtype=bool)
    value_b = np.zeros((window, N))
    value_a = np.zeros((window, N))
    held_k = np.full(N, -1, dtype=np.int64)           # sample of the held u_b (-1: none)
    held_b = np.zeros(N)
    pair_k = np.full(N, -1, dtype=np.int64)           # sample of the last pair applied
    pair_a = np.zeros(N)                              # its u_a (held, fading: rule 4)
    drop_rngs = [(i, f.adaptive_drop, np.random.default_rng(f.seed))
                 for i, f in enumerate(faults) if f.adaptive_drop]
    lost = np.zeros((draw_samples, N), dtype=bool) if drop_rngs else None
    rows = np.arange(N)

    # --- state ------------------------------------------------------------------------
    z = np.zeros(N)
    w = np.zeros(N)
    omega = vehicle.rotor_speed_min.copy()
    last_w = np.zeros(N)
    z_est = np.zeros(N)
    w_est = np.zeros(N)
    integral = np.zeros(N)             # thesis baseline r
    c_integral = np.zeros(N)           # cascade I
    c_last_speed = np.zeros(N)
    landed = np.ones(N, dtype=bool)
    low_time = np.zeros(N)
    last_thrust_up = np.zeros(N)
    x_ref = (np.zeros(N), np.zeros(N))               # observer x_ref (NED z, w)
    last_y = (np.zeros(N), np.zeros(N))
    last_ub = np.zeros(N)
    initial_weights = (0.0,) * 5
    weights = tuple(np.zeros(N) for _ in range(5))
    w_sq = np.zeros(N)                 # |weights|^2 of the current weights
    started = np.zeros(N, dtype=bool)
    authority = 1.0 if enabled.all() else np.where(enabled, 1.0, 0.0)
    last_matched = np.zeros(N)
    last_u = np.zeros(N)
    hover_up = m_nom * GRAVITY

    peak = np.zeros(N)
    sum_sq = np.zeros(N)
    sum_ref = np.zeros(N)
    count = 0
    peak_step = np.full(N, np.nan)
    min_u = np.full(N, np.inf)         # smallest NED thrust delivered = -max_thrust
    max_abs_z = np.zeros(N)            # NaN once z turned NaN
    faulted = np.zeros(N, dtype=bool)
    trace = np.zeros((n, N, 2)) if record else None

    def stage_times(t0: float, samples: int) -> np.ndarray:
        """Return the plant's RK4 stage times (its accumulated clock), samples from t0."""
        tt = np.add.accumulate(np.concatenate(([t0], np.full(samples - 1, dt))))
        ts = tt[:, None] + np.arange(substeps) * h
        return np.stack((ts, ts + 0.5 * h, ts + h), axis=-1).ravel()

    plant_t = 0.0
    chunk_end = 0
    draw_end = 0
    for k in range(n):
        if k == chunk_end:
            # Times the scalar code evaluates: t = k dt for the setpoint; the RK4 stage
            # times of the plant for mass and disturbance.  Where no run's profiles
            # change over the next second, one value per run serves the whole chunk.
            chunk_start = k
            chunk_end = min(n, k + CONSTANT_SAMPLES)
            stage_t = stage_times(plant_t, chunk_end - k)
            sp_c = setpoint.constant(k * dt, (chunk_end - 1) * dt)
            m_c = mass.constant(stage_t[0], stage_t.max())
            d_c = disturbance.constant(stage_t[0], stage_t.max())
            plant_constant = m_c is not None and d_c is not None
            if plant_constant:
                d_c = -d_c
            if sp_c is not None:
                z_sp = -sp_c
            if not (plant_constant and sp_c is not None):
                # A short chunk; a profile that holds still is one value per run.
                chunk_end = min(chunk_end, k + chunk_samples)
                ks = np.arange(k, chunk_end)
                shape = (N, len(ks), substeps, 3)
                if sp_c is None:
                    sp_chunk = -setpoint.at(ks * dt)
                if not plant_constant:
                    stage_t = stage_times(plant_t, len(ks))
                    m_chunk = (np.broadcast_to(m_c[:, None, None, None], shape)
                               if m_c is not None else mass.at(stage_t).reshape(shape))
                    d_chunk = -(np.broadcast_to(d_c[:, None, None, None], shape)
                                if d_c is not None else disturbance.at(stage_t).reshape(shape))
        if k == draw_end:
            draw_start = k
            draw_end = min(n, k + draw_samples)
            count_k = draw_end - k
            for i, std, rng in noise_rngs:
                meas_noise[:count_k, i, :] = std * rng.standard_normal((count_k, 2))
            for i, scale, rng in accel_rngs:
                accel_noise[:count_k, i] = scale * rng.standard_normal(count_k)
            for i, drop, rng in drop_rngs:
                lost[:count_k, i] = rng.random(count_k) < drop
        j = k - chunk_start
        jd = k - draw_start
        t = k * dt
        if sp_c is None:
            z_sp = sp_chunk[:, j]
        first = k == 0

        # Sensors: measurement (noise), then the state filter.
        if noise_rngs:
            y0 = z + meas_noise[jd, :, 0]
            y1 = w + meas_noise[jd, :, 1]
        else:
            y0, y1 = z, w
        if any_filter:
            accel = np.where(first, 0.0, (w - last_w) / dt)
            if accel_rngs:
                accel = accel + accel_noise[jd]
            fz, fw = filter_step(z_est, w_est, y0, accel, dt, filt_gain_t, first)
            z_est, w_est = fz, fw
            y0 = np.where(filtered, fz, y0)
            y1 = np.where(filtered, fw, y1)
        last_w = w

        # Baselines (NED out).
        u_b = np.zeros(N)
        if any_thesis:
            u_b, integral = thesis_baseline_step(integral, y0, y1, z_sp, dt, kt, hover_up,
                                                 base_lo_ned, base_hi_ned, first)
        if any_cascade:
            speed = -y1
            thrust_c, c_int_new = cascade_step(c_integral, c_last_speed, -y0, speed, -z_sp, dt,
                                               gains, m_nom, base_lo, base_hi, first)
            c_integral = np.where(cascade, c_int_new, c_integral)
            c_last_speed = speed
            u_b = np.where(cascade, -thrust_c, u_b)

        # Land detector freezes adaptation.
        adapting = started & enabled
        if any_detector:
            thrust_in = -u_b if first else last_thrust_up
            l_new, lt_new = land_detector_step(landed, low_time, thrust_in, -y1, dt, hover_up,
                                               detector)
            landed = np.where(detected, l_new, landed)
            low_time = lt_new
            adapting &= ~(detected & landed)

        # MRAC-OBA augmenter (core.augmenter, as MracObaAugmenter.step with no switching),
        # in its input frame u_b + offset.
        ub_in = u_b + offset
        y = (y0, y1)
        all_started = started.all()
        if first:
            x_ref = y
        else:
            matched_input = observer_matched_input(share, (last_u + offset) - last_ub,
                                                   last_matched)
            if not all_started:
                matched_input = np.where(started, matched_input, 0.0)
            x_ref = observer_advance(coef, x_ref, last_y, last_ub, y, matched_input)
            if not all_started:
                x_ref = (np.where(started, x_ref[0], y0), np.where(started, x_ref[1], y1))
        answer = augmenter_answer(weights, w_sq, y, x_ref, ub_in, adapting, authority, lim,
                                  law, dt)
        weights, w_sq = answer.weights, answer.norm2
        u_a, matched = answer.thrust_adaptive, answer.matched
        if any_(answer.fault):
            # The fault rule: initial weights, adaptation off for good, observer restarted.
            fault = answer.fault != 0
            weights, w_sq, u_a, matched = after_fault(fault, answer, initial_weights)
            enabled = enabled & ~fault
            authority = np.where(enabled, 1.0, 0.0)
            faulted |= fault
            started = ~fault
        elif not all_started:
            started = np.ones(N, dtype=bool)
        last_y = y
        last_ub = ub_in
        last_matched = matched

        # The answer rule: keep this sample's plausible answers (u_a unless dropped), then
        # pick the pair in effect or hold u_b.  Without delays, with both answers kept,
        # that is this sample's pair: the rule's result without the search.
        ok_b = plausible(u_b, DEFAULT_ANSWER_LIMIT)
        ok_a = plausible(u_a, DEFAULT_ANSWER_LIMIT)
        if drop_rngs:
            ok_a &= ~lost[jd]
        slot = k % window
        slot_k[slot] = k
        kept_b[slot] = ok_b
        kept_a[slot] = ok_a
        value_b[slot] = u_b
        value_a[slot] = u_a
        if not any_delay and ok_b.all() and ok_a.all():
            held_k[:] = k
            held_b = u_b
            pair_k[:] = k
            pair_a = u_a
            applied_b, applied_a = u_b, u_a
        else:
            age = (k - slot_k) * period_ns
            i_b, i_pair = choose_answers(age, slot_k == 0, kept_b.T, kept_a.T, *delays,
                                         timeout_ns)
            newest = np.where(i_b >= 0, slot_k[i_b], -1)
            newer = newest > held_k
            held_b = np.where(newer, value_b[i_b, rows], held_b)
            held_k = np.where(newer, newest, held_k)
            paired = i_pair >= 0
            applied_b = np.where(paired, value_b[i_pair, rows], held_b)
            pair_k = np.where(paired, slot_k[i_pair], pair_k)
            pair_a = np.where(paired, value_a[i_pair, rows], pair_a)
            held_share = np.where((pair_k >= 0) & (held_k >= 0),
                                  held_adaptive_share((held_k - pair_k) * period_ns, fade_ns,
                                                      hold_ns),
                                  0.0)
            applied_a = np.where(paired, pair_a, held_share * pair_a)

        # Thrust limits and plant.
        u = np.clip(applied_b + applied_a, -plant_hi, -plant_lo)

        # Metrics and recording at this sample (true state).
        dev = np.abs(z - z_sp)
        if t >= metrics_start - 1e-12:
            np.maximum(peak, dev, out=peak)
            sum_sq += dev * dev
            r_err = z - x_ref[0]
            sum_ref += r_err * r_err
            count += 1
        if t >= after_from.max():
            np.fmax(peak_step, dev, out=peak_step)
        elif t >= after_from.min():
            peak_step = np.where(t >= after_from, np.fmax(peak_step, dev), peak_step)
        np.maximum(max_abs_z, np.abs(z), out=max_abs_z)
        if record:
            trace[k, :, 0] = z
            trace[k, :, 1] = w
        final_dev = dev

        last = k + 1 == n
        if any_lin and not last:
            # The point mass (core.plant.linear_substeps) with held u.
            if plant_constant:
                # Mass and disturbance do not change over the interval: one acceleration.
                a = linear_acceleration(u, m_c, d_c)
                stages = [(a, a, a)] * substeps
            else:
                a = linear_acceleration(u[:, None, None], m_chunk[:, j], d_chunk[:, j])
                stages = [(a[:, i, 0], a[:, i, 1], a[:, i, 2]) for i in range(substeps)]
            zl, wl = linear_substeps(z, w, h, stages)
        delivered = u
        if any_nl:
            # core.vehicle.vehicle_interval; the rotors' mean thrust is what was applied
            if plant_constant:
                m_st = [(m_c, m_c, m_c)] * substeps
                d_st = [(d_c, d_c, d_c)] * substeps
            else:
                m_st = [tuple(m_chunk[:, j, i, s] for s in range(3)) for i in range(substeps)]
                d_st = [tuple(d_chunk[:, j, i, s] for s in range(3)) for i in range(substeps)]
            zn, wn, on, delivered_up = vehicle_interval(z, w, omega, -u, h, m_st, d_st, vehicle)
            omega = np.where(nonlinear, on, omega)
            delivered = np.where(nonlinear, -delivered_up, u)
        if any_detector:
            last_thrust_up = -delivered
        last_u = delivered
        np.minimum(min_u, delivered, out=min_u)
        if last:
            break
        if any_lin and any_nl:
            z = np.where(nonlinear, zn, zl)
            w = np.where(nonlinear, wn, wl)
        elif any_nl:
            z, w = zn, wn
        else:
            z, w = zl, wl
        plant_t += dt

    nan = np.full(N, np.nan)
    metrics = {
        'peak_deviation': peak if count else nan,
        'rms_error': np.sqrt(sum_sq / count) if count else nan,
        'rms_reference': np.sqrt(sum_ref / count) if count else nan,
        'peak_after_step': peak_step,
        'final_error': final_dev,
        'max_thrust': -min_u,
        'diverged': (~(max_abs_z <= DIVERGED_ALTITUDE)).astype(float),
        'fault': faulted.astype(float),
    }
    return BatchResult(metrics=metrics, t=np.arange(n) * dt, x=trace)
