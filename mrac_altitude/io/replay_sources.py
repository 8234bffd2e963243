"""
Recorded flights from rosbag2 bags for the replay (ROS-free: rosbags + numpy).

* ``own_bag_flight``: a bag of the package's recorder (``io.flight.load_flight``):
  the state, thrust/baseline, thrust/total (the thrust applied over the
  interval from its stamp) and augmenter/adaptation_enabled, with what the
  augmenter logged beside them (thrust/adaptive, augmenter/weights) for the
  round trip (a flight without the augmenter has no thrust/adaptive: what it
  would have done is the replay's answer).  A crashed bag is refused
  (``BagNeedsRecovery``); the caller recovers it first.
* ``mapped_bag_flight``: any bag, with a ``BagMapping``: the state as
  nav_msgs/Odometry or geometry_msgs/PoseStamped (the speed from a
  TwistStamped or differentiated from the position), the thrust as
  geometry_msgs/WrenchStamped or std_msgs/Float32/Float64 (by receive time),
  a scale to newtons (or a normalised thrust through ``io.ulog.thrust_newton``)
  and the frame (ENU or NED, converted in core.frames).
"""

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Dict, Optional, Tuple

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
import yaml

from .bags import BagContentError, BagReadError, READ_ERRORS, summarise
from .flight import load_flight
from .ulog import thrust_newton
from ..core.design import WEIGHT_COLUMNS
from ..core.frames import ned_w_to_vertical_speed, ned_z_to_altitude
from ..core.replay import RecordedFlight
from ..core.units import NS_PER_S
from ..ros.topics import THRUST_BASELINE

STATE_TYPES = ('nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseStamped')
SPEED_TYPES = ('geometry_msgs/msg/TwistStamped',)
THRUST_TYPES = ('geometry_msgs/msg/WrenchStamped', 'std_msgs/msg/Float32',
                'std_msgs/msg/Float64')
FRAMES = ('enu', 'ned')


class MappingError(ValueError):
    """A mapping that does not fit the bag; the one-line message names what is missing."""


@dataclass(frozen=True)
class BagMapping:
    """Which topics of a foreign bag hold the state and the thrust, and how."""

    state_topic: str = ''
    speed_topic: str = ''
    """TwistStamped with the vertical speed ('': differentiate the position)."""
    thrust_topic: str = ''
    frame: str = 'enu'
    """'enu' (z up, force up) or 'ned' (z down, force down)."""
    thrust_scale: float = 1.0
    """Newtons per unit of the thrust field (with thrust_hover: not used)."""
    thrust_hover: float = 0.0
    """> 0: the thrust is normalised and this value is hover (io.ulog.thrust_newton)."""
    mass: float = 0.0
    """Stated mass (kg) for a normalised thrust."""

    @staticmethod
    def load(path: Path, **overrides) -> 'BagMapping':
        """Read a YAML mapping file (keys: the fields); ``overrides`` (not None) win."""
        data: Dict = {}
        if path is not None:
            try:
                data = yaml.safe_load(Path(path).read_text(encoding='utf-8')) or {}
            except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
                raise MappingError(f'mapping file {path}: {str(exc).splitlines()[0]}') from None
            if not isinstance(data, dict):
                raise MappingError(f'mapping file {path}: must be a mapping of keys')
        names = {f.name for f in fields(BagMapping)}
        unknown = sorted(set(map(str, data)) - names)
        if unknown:
            raise MappingError(f'mapping: unknown key(s) {", ".join(unknown)} (known: '
                               f'{", ".join(sorted(names))})')
        data.update({k: v for k, v in overrides.items() if v is not None})
        try:
            mapping = BagMapping(**{k: (str(v) if isinstance(getattr(BagMapping, k), str)
                                        else float(v)) for k, v in data.items()})
        except (TypeError, ValueError) as exc:
            raise MappingError(f'mapping: {exc}') from None
        mapping.check()
        return mapping

    def check(self) -> None:
        """Raise MappingError for a mapping missing a topic or with values out of range."""
        if not self.state_topic or not self.thrust_topic:
            raise MappingError('mapping: state_topic and thrust_topic are needed (a mapping '
                               'file or --state-topic/--thrust-topic)')
        if self.frame not in FRAMES:
            raise MappingError(f"mapping: frame must be 'enu' or 'ned', got {self.frame!r}")
        if not (np.isfinite(self.thrust_scale) and self.thrust_scale > 0.0):
            raise MappingError(f'mapping: thrust_scale must be > 0, got {self.thrust_scale!r}')
        if self.thrust_hover and not (0.0 < self.thrust_hover and self.mass > 0.0):
            raise MappingError('mapping: a normalised thrust (thrust_hover > 0) needs mass > 0')


@dataclass(frozen=True)
class BagFlight:
    """A recorded flight from a bag, and what its augmenter logged (own bags)."""

    flight: RecordedFlight
    logged: Dict[str, np.ndarray]
    """The bag's ENU columns (own bags: io.flight.load_flight's), or {}."""
    rate_hz: float
    """Median state rate of the bag."""


def _rate(t: np.ndarray) -> float:
    return float(1.0 / np.median(np.diff(t)))


def own_bag_flight(path) -> BagFlight:
    """Return the replay input of a bag of the package's recorder, and its logged columns."""
    cols = load_flight(path, require=(THRUST_BASELINE,))
    if cols['t'].size < 2:
        raise BagContentError(f'{path}: fewer than 2 state samples', summarise(path))
    enabled = cols.get('adaptation_enabled')
    flight = RecordedFlight(t=cols['t'], altitude=cols['altitude'],
                            vertical_speed=cols['vertical_speed'],
                            thrust_baseline=_filled(cols['thrust_baseline']),
                            thrust_applied=cols.get('thrust_total'),
                            adaptation_enabled=enabled)
    return BagFlight(flight, cols, _rate(cols['t']))


def _filled(values: np.ndarray) -> np.ndarray:
    """Return a matched column, its leading NaN (before the first message) set to the first."""
    finite = np.flatnonzero(np.isfinite(values))
    if finite.size == 0:
        raise MappingError('the thrust topic holds no value at any state sample')
    out = np.array(values, dtype=float)
    out[:finite[0]] = out[finite[0]]
    return out


def is_own_bag(path) -> bool:
    """Return True when the bag holds the package's state and thrust/baseline topics."""
    summary = summarise(path)
    if not summary.ok:
        return False
    ends = [name for name in summary.topics if name.endswith('/' + THRUST_BASELINE)]
    return bool(ends) and any(name.endswith('/state') for name in summary.topics)


def mapped_bag_flight(path, mapping: BagMapping) -> BagFlight:
    """Return the replay input of any bag through ``mapping`` (MappingError: what is missing)."""
    summary = summarise(path)
    if not summary.ok:
        raise BagReadError(summary.error)
    roles = [('state', mapping.state_topic, STATE_TYPES),
             ('thrust', mapping.thrust_topic, THRUST_TYPES)]
    if mapping.speed_topic:
        roles.append(('speed', mapping.speed_topic, SPEED_TYPES))
    for role, topic, types in roles:
        info = summary.topics.get(topic)
        if info is None:
            held = ', '.join(f'{s.topic} ({s.msgtype})' for s in summary.topics.values())
            raise MappingError(f'{path}: no {role} topic {topic} (of type {" or ".join(types)}); '
                               f'the bag holds: {held}')
        if info.msgtype not in types:
            raise MappingError(f'{path}: {role} topic {topic} is {info.msgtype}, not '
                               + ' or '.join(types))
    wanted = {topic for _, topic, _ in roles}
    rows = _read_rows(Path(summary.opened_as or path), wanted)
    st_t, st = rows[mapping.state_topic]
    if st_t.size < 3:
        raise MappingError(f'{path}: {mapping.state_topic} holds {st_t.size} samples, '
                           'at least 3 are needed')
    keep = np.concatenate([[True], np.diff(st_t) > 0])
    st_t, st = st_t[keep], st[keep]
    t = (st_t - st_t[0]) / NS_PER_S
    z = st[:, 0]
    if mapping.speed_topic:
        sp_t, sp = rows[mapping.speed_topic]
        speed = np.interp(st_t, sp_t, sp[:, 0])
    elif np.all(np.isfinite(st[:, 1])):
        speed = st[:, 1]
    else:
        speed = np.gradient(z, t)
    th_t, th = rows[mapping.thrust_topic]
    held = np.searchsorted(th_t, st_t, side='right') - 1
    thrust = np.where(held >= 0, th[np.clip(held, 0, None), 0], np.nan)
    if mapping.frame == 'ned':
        z, speed, thrust = ned_z_to_altitude(z), ned_w_to_vertical_speed(speed), -thrust
    if mapping.thrust_hover:
        thrust = thrust_newton(thrust, mapping.thrust_hover, mapping.mass)
    else:
        thrust = thrust * mapping.thrust_scale
    thrust = _filled(thrust)
    flight = RecordedFlight(t=t, altitude=z, vertical_speed=speed, thrust_baseline=thrust,
                            thrust_applied=thrust)
    return BagFlight(flight, {}, _rate(t))


def _stamp(msg, t_bag: int) -> int:
    header = getattr(msg, 'header', None)
    if header is None:
        return t_bag
    return int(header.stamp.sec) * NS_PER_S + int(header.stamp.nanosec)


def _value(msg) -> Tuple[float, float]:
    """(z or force, speed or NaN) of a mapped message, in its own frame."""
    name = type(msg).__name__
    if hasattr(msg, 'pose') and hasattr(msg.pose, 'pose'):          # Odometry
        return float(msg.pose.pose.position.z), float(msg.twist.twist.linear.z)
    if hasattr(msg, 'pose'):                                        # PoseStamped
        return float(msg.pose.position.z), float('nan')
    if hasattr(msg, 'twist'):                                       # TwistStamped
        return float(msg.twist.linear.z), float('nan')
    if hasattr(msg, 'wrench'):
        return float(msg.wrench.force.z), float('nan')
    if hasattr(msg, 'data'):
        return float(msg.data), float('nan')
    raise MappingError(f'cannot read a value from a {name}')


def _read_rows(path: Path, wanted) -> Dict[str, Tuple[np.ndarray, np.ndarray]]:
    """Per mapped topic: stamps (ns, sorted) and values (n x 2)."""
    rows: Dict[str, list] = {topic: [] for topic in wanted}
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            conns = [c for c in reader.connections if c.topic in wanted]
            for conn, t_bag, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                rows[conn.topic].append((_stamp(msg, t_bag),) + _value(msg))
    except READ_ERRORS as exc:
        raise BagReadError(f'{path}: cannot read the bag: {type(exc).__name__}: '
                           f'{str(exc).splitlines()[0] if str(exc) else ""}') from None
    out = {}
    for topic, got in rows.items():
        if not got:
            raise MappingError(f'{path}: topic {topic} holds no readable message')
        stamps = np.array([r[0] for r in got], dtype=np.int64)
        values = np.array([r[1:] for r in got], dtype=float)
        order = np.argsort(stamps, kind='stable')
        out[topic] = (stamps[order], values[order])
    return out


def logged_weights(cols: Dict[str, np.ndarray]) -> Optional[np.ndarray]:
    """Return the bag's augmenter/weights columns as N x 5, or None."""
    if not all(c in cols for c in WEIGHT_COLUMNS):
        return None
    return np.column_stack([cols[c] for c in WEIGHT_COLUMNS])
