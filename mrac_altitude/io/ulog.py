"""
PX4 flight logs (ULog, ``.ulg``) as recorded flights for the replay (pyulog).

``load_ulog(path, rate_hz, mass)`` reads:

* ``vehicle_local_position`` z and vz (NED, the EKF's), converted to ENU
  altitude and vertical speed (core.frames) and interpolated linearly onto
  the replay's time grid (``rate_hz``);
* the normalised thrust setpoint, ``vehicle_thrust_setpoint`` xyz[2] (body
  FRD: upward thrust is negative) or, on older firmware,
  ``actuator_controls_0`` control[3] (0..1), held (zero-order) onto the grid
  and mapped to newtons by ``thrust_newton`` (``MPC_THR_HOVER`` and the stated
  mass: the one mapping);
* the airborne segments from ``vehicle_land_detected`` ``landed`` (without
  that topic: thrust above ``AIRBORNE_THRUST_SHARE`` of hover); the longest
  one is replayed;
* ``hover_thrust_estimate`` (PX4's own estimate of the normalised hover
  thrust, NaN where not ``valid``), kept on its own time stamps.

Times are seconds since the log's start.  Anything that cannot be used raises
``UlogError`` with one line naming what is missing.
"""

import contextlib
from dataclasses import dataclass
import io
from pathlib import Path
import struct
from typing import List, Optional, Tuple

import numpy as np

from ..core.design import GRAVITY
from ..core.frames import ned_w_to_vertical_speed, ned_z_to_altitude
from ..core.replay import RecordedFlight
from ..core.thrust_curve import ThrustCurve

POSITION_TOPIC = 'vehicle_local_position'
THRUST_TOPICS = (('vehicle_thrust_setpoint', 'xyz[2]', -1.0),
                 ('actuator_controls_0', 'control[3]', 1.0))
"""(topic, field, sign to upward normalised thrust), in order of preference."""
LAND_TOPIC = 'vehicle_land_detected'
GROUND_FIELDS = ('ground_contact', 'maybe_landed', 'landed')
"""Fields of vehicle_land_detected where the weights are frozen."""
HOVER_ESTIMATE_TOPIC = 'hover_thrust_estimate'
HOVER_PARAMETER = 'MPC_THR_HOVER'
CURVE_PARAMETER = 'THR_MDL_FAC'
"""PX4's thrust-curve factor (core.thrust_curve); 0 where the log lacks it."""
AIRBORNE_THRUST_SHARE = 0.3
"""Without vehicle_land_detected: airborne where thrust is above this share of hover
(PX4's LNDMC_LOW_T_THR, the package's land detector)."""
MIN_AIRBORNE_S = 2.0
"""An airborne segment shorter than this (s) is not replayed."""


class UlogError(ValueError):
    """A ULog that cannot be replayed; the one-line message names what is missing."""


def hover_curve(hover_share: float, mass: float, curve_factor: float = 0.0) -> ThrustCurve:
    """
    Return the thrust curve (core.thrust_curve, THR_MDL_FAC) on which hover_share makes m g.

    T_max = m g / ((1 - fac) h + fac h^2): the largest thrust that puts the
    hover command h of the log (MPC_THR_HOVER) at the stated mass's weight.
    """
    h, fac = float(hover_share), float(curve_factor)
    return ThrustCurve(mass * GRAVITY / ((1.0 - fac) * h + fac * h * h), fac)


def thrust_newton(normalised, hover_share: float, mass: float, curve_factor: float = 0.0):
    """
    Normalised thrust (0..1, up) -> thrust (N, up): hover_share gives m g.

    The one mapping from an autopilot's normalised thrust to newtons, through
    ``hover_curve`` (linear at ``curve_factor`` 0).
    """
    return hover_curve(hover_share, mass, curve_factor).thrust(normalised, saturate=False)


def thrust_normalised(newton, hover_share: float, mass: float, curve_factor: float = 0.0):
    """Inverse of ``thrust_newton``: thrust (N, up) -> normalised thrust (0..1)."""
    return hover_curve(hover_share, mass, curve_factor).command(np.asarray(newton, dtype=float))


@dataclass(frozen=True)
class UlogFlight:
    """The replayed airborne segment of a ULog and what else the replay compares."""

    flight: RecordedFlight
    """On the replay grid; ``t`` in s since the log's start."""
    hover_share: float
    """MPC_THR_HOVER (normalised)."""
    mass: float
    """The stated mass (kg) of the thrust mapping."""
    curve_factor: float
    """THR_MDL_FAC of the log (0: linear), the thrust curve of the mapping."""
    thrust_source: str
    """'topic field' the thrust was read from."""
    segment: Tuple[float, float]
    """Start and end (s) of the replayed airborne segment."""
    segments: List[Tuple[float, float]]
    """Every airborne segment (s)."""
    position_rate_hz: float
    """Median rate of vehicle_local_position in the segment."""
    px4_hover_t: Optional[np.ndarray] = None
    px4_hover: Optional[np.ndarray] = None
    """PX4's hover_thrust_estimate (normalised, NaN where not valid), or None."""


def _read(path: Path):
    """Open with pyulog; UlogError (pyulog's own message, one line) when it cannot."""
    from pyulog import ULog
    from pyulog.core import ULogException
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed):
            ulog = ULog(str(path))
    except (ULogException, OSError, ValueError, IndexError, KeyError, UnicodeDecodeError,
            TypeError, EOFError, struct.error) as exc:
        raise UlogError(f'{path}: not a readable ULog (pyulog: {exc})') from None
    said = '; '.join(line.strip() for line in printed.getvalue().splitlines() if line.strip())
    if not ulog.data_list:
        raise UlogError(f'{path}: the ULog holds no data (truncated? pyulog: '
                        f'{said or "no data messages"})')
    return ulog, said


def _topic(ulog, name: str):
    """Return the data of topic ``name`` (instance 0) or None."""
    found = [d for d in ulog.data_list if d.name == name]
    if not found:
        return None
    return min(found, key=lambda d: d.multi_id).data


def _seconds(ulog, stamps_us) -> np.ndarray:
    return (np.asarray(stamps_us, dtype=np.int64) - int(ulog.start_timestamp)) * 1e-6


def _field(path, data, topic: str, name: str) -> np.ndarray:
    if data is None or name not in data:
        raise UlogError(f'{path}: no {topic}.{name} in the log')
    return np.asarray(data[name], dtype=float)


def airborne_segments(t: np.ndarray, landed: np.ndarray,
                      t_end: float) -> List[Tuple[float, float]]:
    """Intervals (s) where the ``landed`` flag (held from each stamp) is false, up to t_end."""
    out = []
    start = None
    for ti, flag in zip(t, landed):
        if not flag and start is None:
            start = ti
        elif flag and start is not None:
            out.append((float(start), float(ti)))
            start = None
    if start is not None and t_end > start:
        out.append((float(start), float(t_end)))
    return out


def load_ulog(path, rate_hz: float, mass: float, hover_share: Optional[float] = None,
              min_airborne: float = MIN_AIRBORNE_S) -> UlogFlight:
    """Read a ULog's longest airborne segment onto a ``rate_hz`` grid (module doc)."""
    path = Path(path)
    if not path.is_file():
        raise UlogError(f'{path}: no such file')
    ulog, _said = _read(path)
    pos = _topic(ulog, POSITION_TOPIC)
    if pos is None:
        raise UlogError(f'{path}: no {POSITION_TOPIC} in the log (the altitude and vertical '
                        'speed)')
    pos_t = _seconds(ulog, pos['timestamp'])
    z = _field(path, pos, POSITION_TOPIC, 'z')
    vz = _field(path, pos, POSITION_TOPIC, 'vz')
    for topic, name, sign in THRUST_TOPICS:
        data = _topic(ulog, topic)
        if data is not None and name in data:
            thr_t = _seconds(ulog, data['timestamp'])
            thr = sign * np.asarray(data[name], dtype=float)
            source = f'{topic} {name}'
            break
    else:
        raise UlogError(f'{path}: no thrust setpoint in the log (neither '
                        + ' nor '.join(f'{t}.{f}' for t, f, _ in THRUST_TOPICS) + ')')
    if hover_share is None:
        hover_share = ulog.initial_parameters.get(HOVER_PARAMETER)
        if hover_share is None:
            raise UlogError(f'{path}: no parameter {HOVER_PARAMETER} in the log (give '
                            '--hover-thrust)')
    hover_share = float(hover_share)
    if not 0.0 < hover_share < 1.0:
        raise UlogError(f'{path}: {HOVER_PARAMETER} = {hover_share:g} is not in (0, 1)')
    t_end = float(min(pos_t[-1], thr_t[-1]))
    segments, how = _airborne(ulog, path, pos_t, thr_t, thr, hover_share, t_end)
    if not segments:
        raise UlogError(f'{path}: no airborne segment: landed throughout ({how})')
    start, end = max(segments, key=lambda s: s[1] - s[0])
    if end - start < min_airborne:
        raise UlogError(f'{path}: no airborne segment: landed throughout but for '
                        f'{end - start:.2f} s ({start:.2f}-{end:.2f} s), shorter than '
                        f'{min_airborne:g} s ({how})')
    inside = (pos_t >= start) & (pos_t <= end)
    rate_in = float(1.0 / np.median(np.diff(pos_t[inside]))) if inside.sum() > 1 else 0.0
    grid = start + np.arange(int(np.floor((end - start) * rate_hz)) + 1) / rate_hz
    held = np.clip(np.searchsorted(thr_t, grid, side='right') - 1, 0, None)
    curve_factor = float(ulog.initial_parameters.get(CURVE_PARAMETER, 0.0))
    if not 0.0 <= curve_factor <= 1.0:
        raise UlogError(f'{path}: {CURVE_PARAMETER} = {curve_factor:g} is not in [0, 1]')
    thrust_up = thrust_newton(thr[held], hover_share, mass, curve_factor)
    flight = RecordedFlight(
        t=grid, altitude=ned_z_to_altitude(np.interp(grid, pos_t, z)),
        vertical_speed=ned_w_to_vertical_speed(np.interp(grid, pos_t, vz)),
        thrust_baseline=thrust_up, thrust_applied=thrust_up,
        landed=_ground_contact(ulog, grid))
    hte = _topic(ulog, HOVER_ESTIMATE_TOPIC)
    px4_t = px4 = None
    if hte is not None and 'hover_thrust' in hte:
        px4_t = _seconds(ulog, hte['timestamp'])
        px4 = np.asarray(hte['hover_thrust'], dtype=float)
        if 'valid' in hte:
            px4 = np.where(np.asarray(hte['valid']) > 0, px4, np.nan)
    return UlogFlight(flight=flight, hover_share=hover_share, mass=float(mass),
                      curve_factor=curve_factor,
                      thrust_source=source, segment=(start, end), segments=segments,
                      position_rate_hz=rate_in, px4_hover_t=px4_t, px4_hover=px4)


def _ground_contact(ulog, grid: np.ndarray) -> Optional[np.ndarray]:
    """
    PX4's land detector's earlier stages held on the grid: ground_contact or maybe_landed.

    The weights are frozen there (the package's rule while landed): the ground's
    reaction is no part of the vehicle to estimate.  None without the topic.
    """
    land = _topic(ulog, LAND_TOPIC)
    if land is None:
        return None
    stages = [np.asarray(land[f]) > 0 for f in GROUND_FIELDS if f in land]
    if not stages:
        return None
    land_t = np.clip(_seconds(ulog, land['timestamp']), 0.0, None)
    order = np.argsort(land_t, kind='stable')
    flag = np.logical_or.reduce(stages)[order]
    held = np.searchsorted(land_t[order], grid, side='right') - 1
    return np.where(held >= 0, flag[np.clip(held, 0, None)], True)


def _airborne(ulog, path, pos_t, thr_t, thr, hover_share, t_end):
    """Airborne segments and how they were found."""
    land = _topic(ulog, LAND_TOPIC)
    if land is not None and 'landed' in land:
        land_t = _seconds(ulog, land['timestamp'])
        ok = land_t <= t_end
        # a stamp before the log's start (pyulog wraps it) counts from the start
        land_t = np.clip(land_t[ok], 0.0, None)
        order = np.argsort(land_t, kind='stable')
        flags = np.asarray(land['landed'])[ok][order] > 0
        return (airborne_segments(land_t[order], flags, t_end),
                f'{LAND_TOPIC}.landed')
    flags = thr < AIRBORNE_THRUST_SHARE * hover_share
    return (airborne_segments(thr_t, flags, t_end),
            f'no {LAND_TOPIC}; thrust below {AIRBORNE_THRUST_SHARE:g} of '
            f'{HOVER_PARAMETER}')
