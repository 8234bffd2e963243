"""
Flight metrics, defined once and used for simulator CSVs and bags alike.

All functions take plain arrays of one flight in any consistent frame (the
analyser passes ENU: altitude up, metres, seconds, newtons).
"""

from dataclasses import asdict, dataclass
from typing import List, Optional

import numpy as np

SETTLING_BAND = 0.02
"""Settling band for step responses: 2 % of the step size."""
RECOVERY_BAND_M = 0.02
"""Recovery band after a disturbance step: 2 cm around the setpoint."""


@dataclass(frozen=True)
class StepMetrics:
    """Response to a setpoint step from ``initial`` to ``final`` at ``t_step``."""

    t_step: float
    initial: float
    final: float
    rise_time: Optional[float]
    """Time from 10 % to 90 % of the step (s); None if not reached."""
    overshoot_pct: float
    """Peak excursion beyond the final value, in % of the step size (>= 0)."""
    settling_time: Optional[float]
    """Time after the step until the response stays within 2 % of the step (s)."""
    steady_state_error: float
    """Final value minus the mean of the response over the last 10 % of the window."""

    def as_dict(self) -> dict:
        """Plain dict for JSON."""
        return asdict(self)


@dataclass(frozen=True)
class DisturbanceMetrics:
    """Response of the tracking error to a disturbance step at ``t_step``."""

    t_step: float
    peak_deviation: float
    """Largest |altitude - setpoint| from the step to the window's end (m)."""
    recovery_time: Optional[float]
    """Time after the step until |altitude - setpoint| stays within 2 cm (s)."""

    def as_dict(self) -> dict:
        """Plain dict for JSON."""
        return asdict(self)


def _window(t: np.ndarray, t0: float, t1: Optional[float]) -> np.ndarray:
    t1 = np.inf if t1 is None else t1
    return (t >= t0) & (t <= t1)


def _time_to_stay_within(t: np.ndarray, inside: np.ndarray, t0: float) -> Optional[float]:
    """Time from t0 until ``inside`` holds for every remaining sample; None if never."""
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.nonzero(~inside)[0]
    if outside.size == 0:
        return 0.0
    last_out = outside[-1]
    return float(t[last_out + 1] - t0)


def step_metrics(t: np.ndarray, y: np.ndarray, t_step: float, initial: float, final: float,
                 t_end: Optional[float] = None) -> StepMetrics:
    """
    Rise time (10-90 %), overshoot %, 2 % settling time and steady-state error.

    The window runs from ``t_step`` to ``t_end`` (default: the end of the data).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    sel = _window(t, t_step, t_end)
    tw, yw = t[sel], y[sel]
    size = final - initial
    if tw.size < 2 or size == 0.0:
        raise ValueError('step_metrics needs a non-zero step and at least two samples')
    progress = (yw - initial) / size
    rise = None
    i10 = np.nonzero(progress >= 0.1)[0]
    i90 = np.nonzero(progress >= 0.9)[0]
    if i10.size and i90.size:
        rise = float(tw[i90[0]] - tw[i10[0]])
    overshoot = float(max(0.0, (np.max(progress) - 1.0) * 100.0))
    settling = _time_to_stay_within(tw, np.abs(yw - final) <= SETTLING_BAND * abs(size), t_step)
    tail = yw[int(0.9 * yw.size):]
    sse = float(final - np.mean(tail))
    return StepMetrics(t_step=float(t_step), initial=float(initial), final=float(final),
                       rise_time=rise, overshoot_pct=overshoot, settling_time=settling,
                       steady_state_error=sse)


def disturbance_metrics(t: np.ndarray, y: np.ndarray, setpoint: np.ndarray, t_step: float,
                        t_end: Optional[float] = None) -> DisturbanceMetrics:
    """Peak deviation from the setpoint after a disturbance step, and recovery time."""
    t = np.asarray(t, float)
    sel = _window(t, t_step, t_end)
    if np.count_nonzero(sel) < 1:
        raise ValueError(f'no samples after the disturbance step at t = {t_step}')
    dev = np.abs(np.asarray(y, float)[sel] - np.asarray(setpoint, float)[sel])
    return DisturbanceMetrics(
        t_step=float(t_step), peak_deviation=float(np.max(dev)),
        recovery_time=_time_to_stay_within(t[sel], dev <= RECOVERY_BAND_M, t_step))


def rms(x: np.ndarray) -> float:
    """Root mean square over the finite samples (a bag may miss some); NaN if none."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else float('nan')


def peak_abs(x: np.ndarray) -> float:
    """Largest absolute value over the finite samples; NaN if none."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else float('nan')


def step_times(t: np.ndarray, signal: np.ndarray, threshold: float) -> List[float]:
    """Return the times where ``signal`` jumps by more than ``threshold`` between two samples."""
    t = np.asarray(t, float)
    jumps = np.nonzero(np.abs(np.diff(np.asarray(signal, float))) > threshold)[0]
    return [float(t[i + 1]) for i in jumps]


def segments(t: np.ndarray, enabled: np.ndarray) -> List[tuple]:
    """Split a flight into (t_start, t_end, enabled) runs of constant adaptation state."""
    t = np.asarray(t, float)
    en = np.asarray(enabled, bool)
    if t.size == 0:
        return []
    edges = np.nonzero(np.diff(en.astype(int)))[0] + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [t.size]])
    return [(float(t[s]), float(t[e - 1]), bool(en[s])) for s, e in zip(starts, ends)]
