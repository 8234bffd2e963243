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
Python floats) and the equality test guards them.  Their products are
rounded as the scalar path's numpy ``@`` rounds them (BLAS fused
multiply-adds: ``_dot``, ``_mv``, ``_bdot``), so that a saturating run does
not drift away from ``simulate`` by the last bits.  Whatever no run of the
batch needs (noise, filter, detector, cascade, vehicle, projection, hedging,
answer search) is skipped for the whole batch at that sample.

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
from typing import Dict, List, Optional, Sequence

import numpy as np
from scipy.linalg.blas import daxpy as _daxpy

from .answers import (choose_answers, DEFAULT_ADAPTIVE_FADE, DEFAULT_ANSWER_LIMIT,
                      DEFAULT_COMMAND_TIMEOUT, held_adaptive_share, plausible)
from .augmenter import DEFAULT_GAMMA, discretise_observer, MracObaAugmenter, thrust_limits_ned
from .cascade import cascade_step, CascadeGains
from .design import GRAVITY
from .land_detector import land_detector_step, LandDetectorParams
from .models import augmenter_robust, baseline_limits, scenario_robust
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

DRAW_ELEMENTS = 1 << 21
"""Random draws held at once (samples x runs x 2): each generator is called per such block."""

CONSTANT_SAMPLES = 250
"""Samples per chunk where no run's setpoint, mass or disturbance changes."""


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


def _vecdot_numpy1(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products over the last axis, for numpy < 2 (no ``np.vecdot``)."""
    return np.einsum('...i,...i->...', a, b)


_vecdot = getattr(np, 'vecdot', _vecdot_numpy1)
"""numpy >= 2's ``vecdot`` (rows as ``a[i] @ b[i]``); numpy 1.26 (Ubuntu 24.04's
python3-numpy, what rosdep installs for Jazzy) gets einsum, equal to 1e-15
relative rather than bit for bit."""


def _fma(a, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """
    Return a * x + y per element rounded once, as BLAS rounds each term of a dot product.

    ``a`` is a float (one BLAS axpy over all runs; ``y`` is overwritten, pass
    a temporary) or an array per run (row-wise ddot of [y, a] and [1, x]).
    """
    if isinstance(a, float):
        return _daxpy(x, y, a=a)
    return _vecdot(np.stack((y, a), axis=-1), np.stack((np.ones_like(x), x), axis=-1))


def _dot(c: Sequence, xs: Sequence[np.ndarray]) -> np.ndarray:
    """Return c @ [x0, x1, ...] per run, bit for bit the scalar 1-D ``c @ x`` (ddot)."""
    if not _FAST_PRODUCTS:
        return _vecdot(np.stack(np.broadcast_arrays(*c, xs[0])[:-1], axis=-1),
                       np.stack(xs, axis=-1))
    s = c[0] * xs[0]
    for ci, xi in zip(c[1:], xs[1:]):
        s = _fma(ci, xi, s)
    return s


def _mv(m: Sequence, x0: np.ndarray, x1: np.ndarray) -> tuple:
    """Return both rows of 2x2 m times [x0, x1], bit for bit the scalar ``m @ x`` (gemv)."""
    if not _FAST_PRODUCTS:
        rows = [np.stack(np.broadcast_arrays(*row, x0)[:-1], axis=-1) for row in m]
        out = np.matmul(np.stack(rows, axis=-2), np.stack((x0, x1), axis=-1)[..., None])
        return out[..., 0, 0], out[..., 1, 0]
    return tuple(_fma(row[0], x0, row[1] * x1) for row in m)


def _fast_products_match() -> bool:
    """
    Whether the axpy form of ``_dot`` and ``_mv`` rounds as numpy's ``@`` does here.

    The scalar path's ``@`` on 1-D vectors goes through BLAS (ddot, gemv),
    which with OpenBLAS accumulates in fused multiply-adds, ddot from the
    first term on, the 2x2 gemv from the last; ``_fma`` reproduces that.
    Another BLAS may round otherwise: then the batch takes the slower
    row-by-row products (``np.vecdot``, ``np.matmul``), exact by construction.
    """
    global _FAST_PRODUCTS
    rng = np.random.default_rng(1)
    x = rng.standard_normal((3, 64)) * np.array([[1.0], [30.0], [1e3]])
    c = (float(rng.standard_normal()), rng.standard_normal(64), -0.37)
    m = ((0.93, rng.standard_normal(64)), (-2.1e-3, 1.7))
    want_dot = np.array([np.array([c[0], c[1][i], c[2]]) @ x[:, i] for i in range(64)])
    want_mv = np.array([np.array([[m[0][0], m[0][1][i]], [m[1][0], m[1][1]]]) @ x[:2, i]
                        for i in range(64)])
    _FAST_PRODUCTS = True
    fast = (np.array_equal(_dot(c, tuple(x)), want_dot)
            and np.array_equal(np.array(_mv(m, x[0], x[1])).T, want_mv))
    _FAST_PRODUCTS = fast
    return fast


_FAST_PRODUCTS = True
_fast_products_match()


def _bdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products, bit for bit what ``a[i] @ b[i]`` gives for 1-D rows."""
    return _vecdot(a, b)


def _per_run(values: np.ndarray):
    """One float when every run has the same value, else the array (for ``_fma``)."""
    return float(values[0]) if np.all(values == values[0]) else values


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
    bands = []
    band_of = {}
    for m, d, r in zip(models, des, runs):
        key = (m, r.scenario.thrust_limits)
        try:
            band = band_of.get(key)
        except TypeError:                    # an unhashable option: no cache
            key, band = None, None
        if band is None:
            band = thrust_limits_ned(scenario_robust(m, d[0], r.scenario.thrust_limits))
            if key is not None:
                band_of[key] = band
        bands.append(band)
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
    if not np.all(np.isfinite(w_max)):
        raise ValueError('simulate_batch: the projection bound must be finite; update core.batch')
    # The observer's and the update law's matrices (floats when the runs share a design).
    phi = np.array([d[1][0] for d in des])
    g_y0 = np.array([d[1][2] for d in des])
    g_y1 = np.array([d[1][3] for d in des])
    g_u = np.array([d[1][1].ravel() for d in des])
    g_e = np.array([d[1][4].ravel() for d in des])

    def matrix(a: np.ndarray) -> tuple:
        return tuple(tuple(_per_run(a[:, r, c]) for c in range(2)) for r in range(2))

    phi_m, g_y0_m, g_y1_m = matrix(phi), matrix(g_y0), matrix(g_y1)
    g_u_v = tuple(_per_run(g_u[:, r]) for r in range(2))
    g_e_v = tuple(_per_run(g_e[:, r]) for r in range(2))
    pbo = np.array([(d[0].P @ d[0].Bo).ravel() for d in des])
    pbo_v = (_per_run(pbo[:, 0]), _per_run(pbo[:, 1]))
    pbo_ge = np.array([float(p @ g) for p, g in zip(pbo, g_e)])
    kt = np.array([d[0].Kt for d in des])
    kz, kw, kr = kt[:, 0], kt[:, 1], kt[:, 2]
    neg_kt = tuple(_per_run(-kt[:, i]) for i in range(3))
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
    any_thesis, any_cascade = (~cascade).any(), cascade.any()
    any_filter, any_detector = filtered.any(), detected.any()
    # The update law's projection, p = ((1 + eps)|W|^2 - Wmax^2) / (eps Wmax^2), in parts.
    proj_a, proj_b, proj_c = 1.0 + proj_eps, w_max ** 2, proj_eps * w_max ** 2
    fault_norm = w_max * (1.0 + 1e-9)
    err_finite = bool(np.all(np.isfinite(err_lim)))

    vehicle = _stack([m.vehicle for m in models], VehicleParams)
    gains = _stack([m.cascade for m in models], CascadeGains)
    detector = _stack([m.land_detector or LandDetectorParams() for m in models],
                      LandDetectorParams)
    # Thrust limits: linear plant 0 .. inf (simulate's defaults), vehicle its rotor range.
    lin_limits = np.array([r.scenario.thrust_limits or DEFAULT_THRUST_LIMITS for r in runs],
                          dtype=float)
    plant_lo = np.where(nonlinear, vehicle.thrust_min_up, lin_limits[:, 0])
    plant_hi = np.where(nonlinear, vehicle.thrust_max_up, lin_limits[:, 1])
    # The baseline's anti-windup limits (core.models.baseline_limits); None -> unbounded.
    base_limits = [baseline_limits(m, r.scenario.thrust_limits) for m, r in zip(models, runs)]
    base_lo = np.array([-np.inf if lo is None else lo for lo, _ in base_limits])
    base_hi = np.array([np.inf if hi is None else hi for _, hi in base_limits])
    base_bounded = bool(np.isfinite(base_lo).any() or np.isfinite(base_hi).any())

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
    xr0, xr1 = np.zeros(N), np.zeros(N)              # observer x_ref (NED z, w)
    last_y0, last_y1 = np.zeros(N), np.zeros(N)
    last_ub = np.zeros(N)
    weights = np.zeros((N, 5))
    w_sq = np.zeros(N)                 # weights @ weights of the current weights
    f = np.empty((N, 5))               # regressor [g, z, w, u_b, 1]
    f[:, 0] = GRAVITY
    f[:, 4] = 1.0
    started = np.zeros(N, dtype=bool)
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
            if first:
                integral = (hover_up - kz * y0 - kw * y1) / kr
            else:
                err = y0 - z_sp
                cand = integral + dt * err
                if base_bounded:
                    # The integrator's anti-windup (core.baseline), only where a limit is.
                    raw = -(kz * y0 + kw * y1 + kr * cand)
                    old = integral
                    lo_n, hi_n = -base_hi, -base_lo
                    for limit, beyond in ((lo_n, raw < lo_n), (hi_n, raw > hi_n)):
                        at_limit = (-limit - kz * y0 - kw * y1) / kr
                        clipped = np.clip(at_limit, np.minimum(old, cand),
                                          np.maximum(old, cand))
                        cand = np.where(beyond, clipped, cand)
                integral = cand
            u_b = _dot(neg_kt, (y0, y1, integral))
            if base_bounded:
                u_b = np.clip(u_b, -base_hi, -base_lo)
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

        # MRAC-OBA augmenter (core.augmenter with the default RobustConfig, no switching).
        ub_in = u_b + offset
        f[:, 1] = y0
        f[:, 2] = y1
        f[:, 3] = ub_in
        all_started = started.all()
        if first:
            xr0, xr1 = y0.copy(), y1.copy()
        else:
            # Observer (core.observer.advance): x_ref = phi x_ref + g_u u_b + G_y0 y(k-1)
            # + G_y1 (y - y(k-1)) [+ g_e v], with v the matched input over the interval.
            applied_in = (last_u + offset) - last_ub
            matched_input = applied_share * (applied_in + last_matched)
            if not all_started:
                matched_input = np.where(started, matched_input, 0.0)
            a_phi = _mv(phi_m, xr0, xr1)
            a_y0 = _mv(g_y0_m, last_y0, last_y1)
            a_y1 = _mv(g_y1_m, y0 - last_y0, y1 - last_y1)
            advanced = [((a_phi[r] + g_u_v[r] * last_ub) + a_y0[r]) + a_y1[r] for r in (0, 1)]
            moved = matched_input != 0.0
            if moved.all():
                advanced = [a + g_e_v[r] * matched_input for r, a in enumerate(advanced)]
            elif moved.any():
                advanced = [np.where(moved, a + g_e_v[r] * matched_input, a)
                            for r, a in enumerate(advanced)]
            if all_started:
                xr0, xr1 = advanced
            else:
                xr0 = np.where(started, advanced[0], y0)
                xr1 = np.where(started, advanced[1], y1)
        e0 = y0 - xr0
        e1 = y1 - xr1
        matched = _bdot(weights, f)
        raw = -matched
        any_adapting = adapting.any()
        if any_adapting:
            # The update law (core.adaptive_law.update, projection on, no leakage).
            all_adapting = adapting.all()
            total = ub_in + raw
            push = np.where((total > aug_hi) | (raw > ua_limit), 1.0,
                            np.where((total < aug_lo) | (raw < -ua_limit), -1.0, 0.0))
            gf = gamma * f
            fgf = _bdot(f, gf)
            kappa = dt * fgf * pbo_ge
            s_err = _dot(pbo_v, (e0, e1))
            scale = dt / (1.0 + kappa)
            new = weights + (scale * s_err)[:, None] * gf
            if push.any():
                # Hedging: no weight step that drives a saturated output deeper.
                change = _bdot(f, new - weights)
                hedge = (push != 0.0) & (fgf > 0.0) & (-change * push > 0.0)
                new = np.where(hedge[:, None], new - gf * (change / fgf)[:, None], new)
            step = new - weights
            p_proj = (proj_a * w_sq - proj_b) / proj_c
            if (p_proj > 0.0).any():
                outward = _bdot(weights, step)
                g_grad = gamma * weights
                outer = (p_proj > 0.0) & (outward > 0.0)
                step = np.where(outer[:, None], step - np.minimum(p_proj, 1.0)[:, None] * g_grad
                                * (outward / _bdot(weights, g_grad))[:, None], step)
            new = weights + step
            new_sq = _bdot(new, new)
            norm = np.sqrt(new_sq)
            clamp = norm > w_max
            if clamp.any():
                new = np.where(clamp[:, None], new * (w_max / norm)[:, None], new)
            if all_adapting:
                weights = new
            else:
                weights = np.where(adapting[:, None], new, weights)
            if all_adapting and not clamp.any():
                w_sq = new_sq
            else:
                w_sq = _bdot(weights, weights)
            matched = _bdot(weights, f) if all_adapting else np.where(adapting,
                                                                      _bdot(weights, f), matched)
            raw = -matched
        total = ub_in + raw
        above, below = total > clip_hi, total < clip_lo
        if above.any() or below.any():
            u_a = np.where(above, clip_hi - ub_in, np.where(below, clip_lo - ub_in, raw))
        else:
            u_a = raw
        u_a = np.clip(u_a, -ua_limit, ua_limit)
        if not enabled.all():
            u_a = np.where(enabled, u_a, 0.0)
        # The fault rule: e, |What| and u_a finite and within their bounds (NaN fails).
        in_bounds = ((np.abs(e0) <= err_lim[:, 0]) & (np.abs(e1) <= err_lim[:, 1])
                     & (np.sqrt(w_sq) <= fault_norm) & np.isfinite(raw))
        if not err_finite:
            in_bounds &= np.isfinite(e0) & np.isfinite(e1)
        fault = ~in_bounds
        if fault.any():
            # Initial weights, adaptation off for good, observer restarted.
            enabled = enabled & ~fault
            weights = np.where(fault[:, None], 0.0, weights)
            w_sq = _bdot(weights, weights)
            u_a = np.where(fault, 0.0, u_a)
            matched = np.where(fault, _bdot(weights, f), matched)
            faulted |= fault
            started = ~fault
        else:
            started = np.ones(N, dtype=bool) if not all_started else started
        last_y0, last_y1 = y0, y1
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
            share = np.where((pair_k >= 0) & (held_k >= 0),
                             held_adaptive_share((held_k - pair_k) * period_ns, fade_ns), 0.0)
            applied_a = np.where(paired, pair_a, share * pair_a)

        # Thrust limits and plant.
        u = np.clip(applied_b + applied_a, -plant_hi, -plant_lo)

        # Metrics and recording at this sample (true state).
        dev = np.abs(z - z_sp)
        if t >= metrics_start - 1e-12:
            np.maximum(peak, dev, out=peak)
            sum_sq += dev * dev
            r_err = z - xr0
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
            # RK4 of z' = w, w' = g + (u + d)/m with held u (as core.plant.step_plant).
            zl, wl = z, w
            if plant_constant:
                # Mass and disturbance do not change over the interval: one acceleration
                # for all stages (a1 = a_mid = a4, so k2z = k3z).
                a = GRAVITY + (u + d_c) / m_c
                half, full = (0.5 * h) * a, h * a
                dw = (h / 6.0) * (((a + 2.0 * a) + 2.0 * a) + a)
                for i in range(substeps):
                    two_k2z = 2.0 * (wl + half)
                    zl = zl + (h / 6.0) * (((wl + two_k2z) + two_k2z) + (wl + full))
                    wl = wl + dw
            else:
                a = GRAVITY + (u[:, None, None] + d_chunk[:, j]) / m_chunk[:, j]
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
            if plant_constant:
                m_st = [(m_c, m_c, m_c)] * substeps
                d_st = [(d_c, d_c, d_c)] * substeps
            else:
                m_st = [tuple(m_chunk[:, j, i, s] for s in range(3)) for i in range(substeps)]
                d_st = [tuple(d_chunk[:, j, i, s] for s in range(3)) for i in range(substeps)]
            omega_cmd = rotor_speed_command(-u, vehicle)
            zn, wn, on = z, w, omega
            thrusts = [rotor_thrust(on, -zn, vehicle)]
            for i in range(substeps):
                zn, wn, on = vehicle_substep(zn, wn, on, omega_cmd, h, m_st[i], d_st[i], vehicle)
                thrusts.append(rotor_thrust(on, -zn, vehicle))
            omega = np.where(nonlinear, on, omega)
            delivered = np.where(nonlinear, -interval_mean(thrusts), u)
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
