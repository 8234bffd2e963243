"""
Vectorised batch simulator: N runs, each with its own scenario, in one pass.

One numpy pass over time serves all N runs.

Every run follows exactly the per-sample order of ``core.simulation.simulate``
(measure, state filter, baseline, land detector, augmenter, answer rule,
thrust limits, plant) and agrees with it to 1e-9 m (test/core/test_batch.py
checks random draws).  The vehicle, cascade, state filter, land detector and
the answer rule's choice (``core.answers.choose_answers``: pairing, hold,
timeout, delays; drops drawn from the run's ``faults.seed`` as the scalar
rule draws them) are the very functions of their core modules, called with
arrays; the thesis baseline, the MRAC-OBA step and the linear plant are
written out here on arrays (their scalar classes hold per-run state in
Python floats) and the equality test guards them.

Runs in one batch share duration, rate_hz and substeps; anything else (mass,
disturbance and setpoint profiles, Gamma, adaptation, model, baseline,
vehicle, filter, detector, noise, answer faults) is per run.  The loop
settings are ``LoopConfig``'s defaults (the nodes' defaults, as ``simulate``
without a ``loop``), e.g. ``command_timeout`` 0.05 s.  Profiles are evaluated per time
chunk: one formula for every run whose breakpoints do not fall inside the
chunk, the run's own Profile for the few that do.

Instead of full traces the batch returns per-run metrics (``METRICS``),
computed online; ``scalar_metrics`` computes the same from a
``SimulationResult`` so that any run can be checked with ``simulate``.
"""

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence

import numpy as np

from .answers import choose_answers, DEFAULT_ANSWER_LIMIT, DEFAULT_COMMAND_TIMEOUT, plausible
from .augmenter import DEFAULT_GAMMA, discretise_observer, MracObaAugmenter, thrust_limits_ned
from .cascade import cascade_step, CascadeGains
from .design import GRAVITY
from .land_detector import land_detector_step, LandDetectorParams
from .models import augmenter_robust, scenario_robust
from .plant import DEFAULT_THRUST_LIMITS
from .scenario import Scenario
from .simulation import sample_period_ns
from .state_filter import filter_step, kalman_gain
from .units import seconds_to_ns
from .vehicle import (interval_mean, rotor_speed_command, rotor_thrust, vehicle_substep,
                      VehicleParams)

METRICS = ('peak_deviation', 'rms_error', 'rms_reference', 'peak_after_step', 'final_error',
           'max_thrust', 'diverged', 'fault')
"""Per-run metrics (ENU, SI): see ``scalar_metrics`` for the definitions."""

DIVERGED_ALTITUDE = 1.0e4
"""A run whose |altitude| passes this (m), or turns non-finite, counts as diverged."""

CHUNK_ELEMENTS = 1 << 17
"""Profile values per chunk (runs x stage times): small enough to stay in cache."""


@dataclass(frozen=True)
class BatchRun:
    """One run of a batch: a scenario (its noise included) and optional adaptation override."""

    scenario: Scenario
    adaptation: Optional[bool] = None


def batch_supported(scenario: Scenario) -> str:
    """
    Return why the batch cannot run a scenario ('' when it can).

    Every valid scenario runs, answer faults included; callers (core.campaign)
    keep the check so that a future scenario key the batch does not model
    falls back to ``simulate`` instead of giving wrong metrics.
    """
    return ''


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
        for i in np.nonzero(idx0 != idx1)[0]:
            out[i] = self.profiles[i](times)
        return out


def _bdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products, bit for bit what ``a[i] @ b[i]`` gives for 1-D rows."""
    return np.matmul(a[:, None, :], b[:, :, None])[:, 0, 0]


def _bmv(m: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Row-wise matrix-vector products, bit for bit what ``m[i] @ x[i]`` gives."""
    return np.matmul(m, x[:, :, None])[:, :, 0]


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
        why = batch_supported(r.scenario)
        if why:
            raise ValueError(f'simulate_batch: {why}')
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
            # The augmenter simulate builds: its limits and projection bound.
            aug = MracObaAugmenter(d, robust=augmenter_robust(m.augmenter_input_offset(d)))
            designs[m.reference_model] = (d, discretise_observer(d, dt), aug)
    des = [designs[m.reference_model] for m in models]
    # per run: the vehicle's thrust limits, as simulate tells its augmenter (core.models)
    bands = [thrust_limits_ned(scenario_robust(m, d[0], r.scenario.thrust_limits))
             for m, d, r in zip(models, des, runs)]
    aug_lo = np.array([b[0][0] for b in bands])
    aug_hi = np.array([b[0][1] for b in bands])
    clip_lo = np.array([b[1][0] for b in bands])
    clip_hi = np.array([b[1][1] for b in bands])
    ua_limit = np.array([d[2].robust.adaptive_thrust_limit for d in des])
    w_max = np.array([d[2].weight_bound for d in des])
    proj_eps = np.array([d[2].robust.projection_epsilon for d in des])
    err_lim = np.array([d[2].robust.error_limit for d in des])
    applied_share = np.array([d[2].robust.applied_share for d in des])
    for d in des:
        rb = d[2].robust
        if (rb.leakage != 'none' or rb.dead_zone_noise is not None
                or rb.observer_input != 'applied' or not rb.fault_checks):
            raise ValueError('simulate_batch: the default RobustConfig changed; update core.batch')
    phi = np.array([d[1][0] for d in des])
    g_u = np.array([d[1][1].ravel() for d in des])
    g_y0 = np.array([d[1][2] for d in des])
    g_y1 = np.array([d[1][3] for d in des])
    g_e = np.array([d[1][4].ravel() for d in des])
    pbo = np.array([(d[0].P @ d[0].Bo).ravel() for d in des])
    pbo_ge = np.array([float(p @ g) for p, g in zip(pbo, g_e)])
    kt = np.array([d[0].Kt for d in des])
    m_nom = np.array([d[0].nominal_mass for d in des])
    offset = np.array([m.augmenter_input_offset(d[0]) for m, d in zip(models, des)])
    gamma = np.array([r.scenario.gamma or DEFAULT_GAMMA for r in runs], dtype=float)
    enabled = np.array([r.scenario.adaptation if r.adaptation is None else bool(r.adaptation)
                        for r in runs])
    nonlinear = np.array([m.model == 'nonlinear' for m in models])
    cascade = np.array([m.baseline == 'cascade' for m in models])
    filtered = np.array([m.state_filter is not None for m in models])
    detected = np.array([m.land_detector is not None for m in models])
    any_nl, any_lin = nonlinear.any(), (~nonlinear).any()

    vehicle = _stack([m.vehicle for m in models], VehicleParams)
    gains = _stack([m.cascade for m in models], CascadeGains)
    detector = _stack([m.land_detector or LandDetectorParams() for m in models],
                      LandDetectorParams)
    # Thrust limits: linear plant 0 .. inf (simulate's defaults), vehicle its rotor range.
    lin_limits = np.array([r.scenario.thrust_limits or DEFAULT_THRUST_LIMITS for r in runs],
                          dtype=float)
    plant_lo = np.where(nonlinear, vehicle.thrust_min_up, lin_limits[:, 0])
    plant_hi = np.where(nonlinear, vehicle.thrust_max_up, lin_limits[:, 1])
    base_lo = np.where(nonlinear, vehicle.thrust_min_up, -np.inf)     # None -> unbounded
    base_hi = np.where(nonlinear, vehicle.thrust_max_up, np.inf)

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
    meas_noise = np.zeros((chunk_samples, N, 2))
    accel_noise = np.zeros((chunk_samples, N))

    setpoint = _Profiles([r.scenario.setpoint for r in runs])
    mass = _Profiles([r.scenario.mass for r in runs])
    disturbance = _Profiles([r.scenario.disturbance for r in runs])
    step_time = np.array([(lambda s: s[0] if s.size else np.inf)(
        r.scenario.disturbance.step_times()) for r in runs])

    # The answer rule (core.answers): each run's delays, its drop generator, and the
    # answers of the last `window` samples, enough for the longest delay and the timeout.
    period_ns = sample_period_ns(sc0.rate_hz)
    timeout_ns = seconds_to_ns(DEFAULT_COMMAND_TIMEOUT)
    faults = [r.scenario.faults for r in runs]
    delay_b_ns = np.array([seconds_to_ns(f.baseline_delay) for f in faults], dtype=np.int64)
    delay_a_ns = np.array([seconds_to_ns(f.adaptive_delay) for f in faults], dtype=np.int64)
    delays = (delay_b_ns[:, None], delay_a_ns[:, None])
    any_delay = bool(delay_b_ns.any() or delay_a_ns.any())
    window = int(max(timeout_ns // period_ns, -(-delay_b_ns.max() // period_ns),
                     -(-delay_a_ns.max() // period_ns))) + 1
    slot_k = np.full(window, -1, dtype=np.int64)      # sample index held in each slot
    kept_b = np.zeros((N, window), dtype=bool)
    kept_a = np.zeros((N, window), dtype=bool)
    value_b = np.zeros((N, window))
    value_a = np.zeros((N, window))
    held_k = np.full(N, -1, dtype=np.int64)           # sample of the held u_b (-1: none)
    held_b = np.zeros(N)
    drop_rngs = [(i, f.adaptive_drop, np.random.default_rng(f.seed))
                 for i, f in enumerate(faults) if f.adaptive_drop]
    lost = np.zeros((chunk_samples, N), dtype=bool)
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
    x_ref = np.zeros((N, 2))
    last_y = np.zeros((N, 2))
    last_ub = np.zeros(N)
    weights = np.zeros((N, 5))
    started = np.zeros(N, dtype=bool)
    last_matched = np.zeros(N)
    last_u = np.zeros(N)
    hover_up = m_nom * GRAVITY

    peak = np.zeros(N)
    sum_sq = np.zeros(N)
    sum_ref = np.zeros(N)
    count = 0
    peak_step = np.full(N, np.nan)
    max_thrust = np.full(N, -np.inf)
    diverged = np.zeros(N, dtype=bool)
    faulted = np.zeros(N, dtype=bool)
    trace = np.zeros((n, N, 2)) if record else None

    plant_t = 0.0
    chunk_end = 0
    for k in range(n):
        if k == chunk_end:
            # Times the scalar code evaluates: t = k dt for the setpoint; the RK4 stage
            # times of the plant (its own accumulated clock) for mass and disturbance.
            chunk_end = min(n, k + chunk_samples)
            ks = np.arange(k, chunk_end)
            sp_chunk = -setpoint.at(ks * dt)
            stage_t = []
            tt = plant_t
            for _ in ks:
                for i in range(substeps):
                    ts = tt + i * h
                    stage_t.extend((ts, ts + 0.5 * h, ts + h))
                tt += dt
            stage_t = np.array(stage_t)
            m_chunk = mass.at(stage_t).reshape(N, len(ks), substeps, 3)
            d_chunk = -disturbance.at(stage_t).reshape(N, len(ks), substeps, 3)
            chunk_start = k
            for i, std, rng in noise_rngs:
                meas_noise[:len(ks), i, :] = std * rng.standard_normal((len(ks), 2))
            for i, scale, rng in accel_rngs:
                accel_noise[:len(ks), i] = scale * rng.standard_normal(len(ks))
            for i, drop, rng in drop_rngs:
                lost[:len(ks), i] = rng.random(len(ks)) < drop
        j = k - chunk_start
        t = k * dt

        # Sensors: measurement (noise), then the state filter.
        y0 = z + meas_noise[j, :, 0]
        y1 = w + meas_noise[j, :, 1]
        if filtered.any():
            accel = np.where(k == 0, 0.0, (w - last_w) / dt) + accel_noise[j]
            fz, fw = filter_step(z_est, w_est, y0, accel, dt, filt_gain_t, k == 0)
            z_est, w_est = fz, fw
            y0 = np.where(filtered, fz, y0)
            y1 = np.where(filtered, fw, y1)
        last_w = w
        z_sp = sp_chunk[:, j]

        # Baselines (NED out).
        u_b = np.zeros(N)
        if (~cascade).any():
            kz, kw, kr = kt[:, 0], kt[:, 1], kt[:, 2]
            if k == 0:
                integral = (hover_up - kz * y0 - kw * y1) / kr
            else:
                err = y0 - z_sp
                cand = integral + dt * err
                raw = -(kz * y0 + kw * y1 + kr * cand)
                old = integral
                lo_n, hi_n = -base_hi, -base_lo
                for limit, beyond in ((lo_n, raw < lo_n), (hi_n, raw > hi_n)):
                    at_limit = (-limit - kz * y0 - kw * y1) / kr
                    clipped = np.clip(at_limit, np.minimum(old, cand), np.maximum(old, cand))
                    cand = np.where(beyond, clipped, cand)
                integral = cand
            u_thesis = np.clip(_bdot(-kt, np.stack((y0, y1, integral), axis=1)), -base_hi,
                               -base_lo)
            u_b = u_thesis
        if cascade.any():
            speed = -y1
            thrust_c, c_int_new = cascade_step(c_integral, c_last_speed, -y0, speed, -z_sp, dt,
                                               gains, m_nom, base_lo, base_hi, k == 0)
            c_integral = np.where(cascade, c_int_new, c_integral)
            c_last_speed = speed
            u_b = np.where(cascade, -thrust_c, u_b)

        # Land detector freezes adaptation.
        frozen = np.zeros(N, dtype=bool)
        if detected.any():
            thrust_in = -u_b if k == 0 else last_thrust_up
            l_new, lt_new = land_detector_step(landed, low_time, thrust_in, -y1, dt, hover_up,
                                               detector)
            landed = np.where(detected, l_new, landed)
            low_time = lt_new
            frozen = detected & landed

        # MRAC-OBA augmenter (core.augmenter with the default RobustConfig, no switching).
        ub_in = u_b + offset
        y = np.stack((y0, y1), axis=1)
        f = np.stack((np.full(N, GRAVITY), y0, y1, ub_in, np.ones(N)), axis=1)
        applied_in = (last_u + offset) - last_ub
        matched_input = np.where(started, applied_share * (applied_in + last_matched), 0.0)
        advanced = (_bmv(phi, x_ref) + g_u * last_ub[:, None] + _bmv(g_y0, last_y)
                    + _bmv(g_y1, y - last_y))
        advanced = np.where((matched_input != 0.0)[:, None],
                            advanced + g_e * matched_input[:, None], advanced)
        x_ref = np.where(started[:, None], advanced, y)
        error = y - x_ref
        matched = _bdot(weights, f)
        adapting = started & enabled & ~frozen
        raw = -matched
        total = ub_in + raw
        push = np.where((total > aug_hi) | (raw > ua_limit), 1.0,
                        np.where((total < aug_lo) | (raw < -ua_limit), -1.0, 0.0))
        if adapting.any():
            gf = gamma * f
            fgf = _bdot(f, gf)
            kappa = dt * fgf * pbo_ge
            s_err = _bdot(error, pbo)
            scale = dt / (1.0 + kappa)
            new = weights + (scale * s_err)[:, None] * gf
            change = _bdot(f, new - weights)
            hedge = (push != 0.0) & (fgf > 0.0) & (-change * push > 0.0)
            new = np.where(hedge[:, None], new - gf * (change / fgf)[:, None], new)
            step = new - weights
            norm2 = _bdot(weights, weights)
            p_proj = ((1.0 + proj_eps) * norm2 - w_max ** 2) / (proj_eps * w_max ** 2)
            outward = _bdot(weights, step)
            g_grad = gamma * weights
            outer = (p_proj > 0.0) & (outward > 0.0)
            step = np.where(outer[:, None], step - np.minimum(p_proj, 1.0)[:, None] * g_grad
                            * (outward / _bdot(weights, g_grad))[:, None], step)
            new = weights + step
            norm = np.sqrt(_bdot(new, new))
            new = np.where((norm > w_max)[:, None], new * (w_max / norm)[:, None], new)
            weights = np.where(adapting[:, None], new, weights)
            matched = np.where(adapting, _bdot(weights, f), matched)
            raw = -matched
        total = ub_in + raw
        u_a = np.where(total > clip_hi, clip_hi - ub_in, np.where(total < clip_lo,
                                                                  clip_lo - ub_in, raw))
        u_a = np.clip(u_a, -ua_limit, ua_limit)
        u_a = np.where(enabled, u_a, 0.0)
        fault = (~np.isfinite(error).all(axis=1) | ~np.isfinite(weights).all(axis=1)
                 | ~np.isfinite(raw) | (np.abs(error[:, 0]) > err_lim[:, 0])
                 | (np.abs(error[:, 1]) > err_lim[:, 1])
                 | (np.sqrt(_bdot(weights, weights)) > w_max * (1.0 + 1e-9)))
        if fault.any():
            # The fault rule: initial weights, adaptation off for good, observer restarted.
            enabled = enabled & ~fault
            weights = np.where(fault[:, None], 0.0, weights)
            u_a = np.where(fault, 0.0, u_a)
            matched = np.where(fault, _bdot(weights, f), matched)
        faulted |= fault
        started = ~fault
        last_y = y
        last_ub = ub_in
        last_matched = matched

        # The answer rule: keep this sample's plausible answers (u_a unless dropped), then
        # pick the pair in effect or hold u_b.  Without delays, with both answers kept,
        # that is this sample's pair: the rule's result without the search.
        ok_b = plausible(u_b, DEFAULT_ANSWER_LIMIT)
        ok_a = plausible(u_a, DEFAULT_ANSWER_LIMIT) & ~lost[j]
        slot = k % window
        slot_k[slot] = k
        kept_b[:, slot] = ok_b
        kept_a[:, slot] = ok_a
        value_b[:, slot] = u_b
        value_a[:, slot] = u_a
        if not any_delay and ok_b.all() and ok_a.all():
            held_k[:] = k
            held_b = u_b
            applied_b, applied_a = u_b, u_a
        else:
            age = (k - slot_k) * period_ns
            i_b, i_pair = choose_answers(age, slot_k == 0, kept_b, kept_a, *delays, timeout_ns)
            newest = np.where(i_b >= 0, slot_k[i_b], -1)
            newer = newest > held_k
            held_b = np.where(newer, value_b[rows, i_b], held_b)
            held_k = np.where(newer, newest, held_k)
            paired = i_pair >= 0
            applied_b = np.where(paired, value_b[rows, i_pair], held_b)
            applied_a = np.where(paired, value_a[rows, i_pair], 0.0)

        # Thrust limits and plant.
        u = np.clip(applied_b + applied_a, -plant_hi, -plant_lo)

        # Metrics and recording at this sample (true state).
        dev = np.abs(z - z_sp)
        if t >= metrics_start - 1e-12:
            peak = np.maximum(peak, dev)
            sum_sq += dev * dev
            r_err = z - x_ref[:, 0]
            sum_ref += r_err * r_err
            count += 1
        after = t >= step_time - 1e-12
        peak_step = np.where(after, np.fmax(peak_step, dev), peak_step)
        diverged |= ~np.isfinite(z) | (np.abs(z) > DIVERGED_ALTITUDE)
        if record:
            trace[k, :, 0] = z
            trace[k, :, 1] = w
        final_dev = dev

        m_st = m_chunk[:, j]
        d_st = d_chunk[:, j]
        if any_lin:
            # RK4 of z' = w, w' = g + (u + d)/m with held u (as core.plant.step_plant).
            a = GRAVITY + (u[:, None, None] + d_st) / m_st
            zl, wl = z, w
            for i in range(substeps):
                a1, a_mid, a4 = a[:, i, 0], a[:, i, 1], a[:, i, 2]
                k2z = wl + 0.5 * h * a1
                k3z = wl + 0.5 * h * a_mid
                k4z = wl + h * a_mid
                zl = zl + (h / 6.0) * (wl + 2.0 * k2z + 2.0 * k3z + k4z)
                wl = wl + (h / 6.0) * (a1 + 2.0 * a_mid + 2.0 * a_mid + a4)
        delivered = u
        if any_nl:
            # as core.vehicle.NonlinearVehicle.step; the rotors' mean thrust is what was applied
            omega_cmd = rotor_speed_command(-u, vehicle)
            zn, wn, on = z, w, omega
            thrusts = [rotor_thrust(on, -zn, vehicle)]
            for i in range(substeps):
                zn, wn, on = vehicle_substep(
                    zn, wn, on, omega_cmd, h, (m_st[:, i, 0], m_st[:, i, 1], m_st[:, i, 2]),
                    (d_st[:, i, 0], d_st[:, i, 1], d_st[:, i, 2]), vehicle)
                thrusts.append(rotor_thrust(on, -zn, vehicle))
            omega = np.where(nonlinear, on, omega)
            delivered = np.where(nonlinear, -interval_mean(thrusts), u)
        last_thrust_up = -delivered
        last_u = delivered
        max_thrust = np.maximum(max_thrust, -delivered)
        if k + 1 == n:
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
        'max_thrust': max_thrust,
        'diverged': diverged.astype(float),
        'fault': faulted.astype(float),
    }
    return BatchResult(metrics=metrics, t=np.arange(n) * dt, x=trace)
