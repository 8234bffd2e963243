"""
Per-flight analysis: segments by adaptation state, and the metrics of each.

Input is a mapping of per-sample ENU columns named as in the simulator CSV
(``t``, ``altitude``, ``setpoint``, ``ref_altitude``, ``thrust_adaptive``, and
optionally ``adaptation_enabled``, ``disturbance``, ``disturbance_estimate``,
``true_matched_uncertainty``).  The same function serves CSVs and bags.
"""

from typing import Dict, List, Mapping, Optional, Sequence

import numpy as np

from .design import true_matched_uncertainty
from .frames import (altitude_to_ned_z, force_up_to_ned, ned_to_force_up,
                     vertical_speed_to_ned_w)
from .metrics import disturbance_metrics, peak_abs, rms, segments, step_metrics, step_times
from .models import default_design, reference_input_offset, REFERENCE_MODELS

SETPOINT_STEP_THRESHOLD_M = 1e-6
DISTURBANCE_STEP_THRESHOLD_N = 1.0
INITIAL_STEP_THRESHOLD_M = 0.01


def _col(cols: Mapping[str, np.ndarray], name: str) -> Optional[np.ndarray]:
    v = cols.get(name)
    if v is None:
        return None
    v = np.asarray(v, float)
    return v if v.size and np.any(np.isfinite(v)) else None


def _last(values: np.ndarray, sel: np.ndarray) -> Optional[float]:
    picked = values[sel]
    return float(picked[-1]) if picked.size else None


def _step(t: np.ndarray, alt: np.ndarray, t_step: float, initial: float, final: float,
          t_end: float) -> Dict:
    """Step metrics as a dict; a window with fewer than 2 samples gives None, too_short."""
    if np.count_nonzero((t >= t_step) & (t <= t_end)) < 2:
        return {'t_step': float(t_step), 'initial': float(initial), 'final': float(final),
                'rise_time': None, 'overshoot_pct': None, 'settling_time': None,
                'steady_state_error': None, 'too_short': True}
    return step_metrics(t, alt, t_step, initial, final, t_end).as_dict()


def analyse_flight(cols: Mapping[str, np.ndarray],
                   disturbance_times: Optional[Sequence[float]] = None) -> List[Dict]:
    """
    Metrics per segment of constant adaptation state.

    Disturbance steps come from the ``disturbance`` column (jumps over 1 N) or,
    when given, from ``disturbance_times`` (s).  Each returned dict has the
    segment's bounds and state, its setpoint steps, disturbance steps, RMS errors
    against the setpoint and the reference model, RMS and peak of u_a, and the
    final estimated vs true matched uncertainty where recorded.  A setpoint
    step whose window holds fewer than two samples has its metrics None and
    ``too_short`` True (reported as n/a).
    """
    t = np.asarray(cols['t'], float)
    alt = np.asarray(cols['altitude'], float)
    sp = np.asarray(cols['setpoint'], float)
    ref = _col(cols, 'ref_altitude')
    ua = _col(cols, 'thrust_adaptive')
    enabled = _col(cols, 'adaptation_enabled')
    enabled = (np.ones_like(t, bool) if enabled is None
               else np.nan_to_num(enabled, nan=0.0) > 0.5)
    dist = _col(cols, 'disturbance')
    est = _col(cols, 'disturbance_estimate')
    truth = _col(cols, 'true_matched_uncertainty')

    sp_steps = step_times(t, sp, SETPOINT_STEP_THRESHOLD_M)
    if disturbance_times is not None:
        d_steps = sorted(float(x) for x in disturbance_times)
    elif dist is not None:
        d_steps = step_times(t, dist, DISTURBANCE_STEP_THRESHOLD_N)
    else:
        d_steps = []
    events = sorted(set(sp_steps) | set(d_steps))

    out = []
    for index, (t0, t1, on) in enumerate(segments(t, enabled)):
        sel = (t >= t0) & (t <= t1)

        def window_end(te: float, t1: float = t1) -> float:
            later = [e for e in events if e > te and e <= t1]
            return later[0] if later else t1

        seg_steps = []
        if index == 0 and abs(alt[0] - sp[0]) > INITIAL_STEP_THRESHOLD_M:
            seg_steps.append(_step(t, alt, t0, alt[0], sp[0], window_end(t0)))
        for ts in sp_steps:
            if t0 < ts <= t1:
                i = np.searchsorted(t, ts)
                seg_steps.append(_step(t, alt, ts, sp[i - 1], sp[i], window_end(ts)))
        seg_dist = [disturbance_metrics(t, alt, sp, ts, window_end(ts))
                    for ts in d_steps if t0 <= ts <= t1]
        entry = {
            'segment': index,
            't_start': t0,
            't_end': t1,
            'adaptation': on,
            'setpoint_steps': seg_steps,
            'disturbance_steps': [d.as_dict() for d in seg_dist],
            'rms_error_setpoint': rms(alt[sel] - sp[sel]),
            'rms_error_reference': rms(alt[sel] - ref[sel]) if ref is not None else None,
            'rms_thrust_adaptive': rms(ua[sel]) if ua is not None else None,
            'peak_thrust_adaptive': peak_abs(ua[sel]) if ua is not None else None,
            'final_matched_uncertainty_estimate':
                _last(est, sel) if est is not None else None,
            'final_matched_uncertainty_true':
                _last(truth, sel) if truth is not None else None,
        }
        out.append(entry)
    return out


def flight_matched_uncertainty(cols: Mapping[str, np.ndarray],
                               reference_model: str = 'thesis') -> np.ndarray:
    """
    W^T f (N, up) per sample of a flight's ENU columns, with the default design.

    From ``mass`` (kg), ``disturbance`` (N, up), ``altitude``/``vertical_speed``
    and ``thrust_baseline`` (N, up); NaN where an input is NaN.  The design is
    the thesis's (``reference_model`` 'thesis', the shipped parameter file's) or
    its nominal model (``'nominal'``, K1 = 0, the nodes' default: u_b seen
    relative to the nominal hover thrust, as core.simulation computes it).
    """
    if reference_model not in REFERENCE_MODELS:
        raise ValueError(f"reference_model must be one of {', '.join(REFERENCE_MODELS)}, "
                         f'got {reference_model!r}')
    design = default_design(reference_model)
    offset = reference_input_offset(reference_model, design)
    x_ned = np.column_stack([altitude_to_ned_z(cols['altitude']),
                             vertical_speed_to_ned_w(cols['vertical_speed'])])
    return ned_to_force_up(true_matched_uncertainty(
        design, cols['mass'], force_up_to_ned(cols['disturbance']), x_ned,
        force_up_to_ned(cols['thrust_baseline']) + offset) - offset)
