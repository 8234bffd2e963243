"""
The loop's flight schema: a recorded bag as per-sample ENU columns (ROS-free).

``load_flight(path)`` turns the interface topics into per-sample ENU columns
named exactly like the simulator CSV, so ``core.analysis`` and ``plots`` serve
bags and CSVs alike.  It takes whatever ``io.bags`` opens, and refuses a bag
never closed (``io.crash_detection``) with ``BagNeedsRecovery`` naming ``recover``.
"""

from collections import defaultdict
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .bags import (BagContentError, BagNeedsRecovery, BagReadError, candidates,
                   decoded_messages, error_line, OpenedBag, READ_ERRORS, StorageFailure,
                   summarise, TopicSummary)
from .crash_detection import recovery_hint, recovery_reason
from ..core.analysis import flight_matched_uncertainty
from ..core.design import WEIGHT_COLUMNS
from ..core.units import NS_PER_S, ns_to_seconds
from ..ros.topics import (ADAPTATION_ENABLED, DISTURBANCE_ESTIMATE, PLANT_DISTURBANCE,
                          PLANT_MASS, REFERENCE, SETPOINT, STATE, THRUST_ADAPTIVE,
                          THRUST_BASELINE, THRUST_TOTAL, TOPIC_TYPES, WEIGHTS)

STATE_TYPE = TOPIC_TYPES[STATE]

Progress = Optional[Callable[[int, int], None]]


def _choose_namespace(topics: Dict[str, TopicSummary]) -> Optional[str]:
    """Namespace prefix (ending in '/') of the state topic with the most messages."""
    best = None
    for name, info in topics.items():
        if info.msgtype != STATE_TYPE or not (name == '/' + STATE or name.endswith('/' + STATE)):
            continue
        if best is None or info.count > topics[best].count:
            best = name
    return None if best is None else best[:-len(STATE)]


def _stamp_ns(msg) -> int:
    return int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)


_EXTRACT = {
    STATE: lambda m: (_stamp_ns(m), m.pose.pose.position.z, m.twist.twist.linear.z),
    REFERENCE: lambda m: (_stamp_ns(m), m.pose.pose.position.z, m.twist.twist.linear.z),
    SETPOINT: lambda m: (_stamp_ns(m), m.point.z),
    THRUST_BASELINE: lambda m: (_stamp_ns(m), m.wrench.force.z),
    THRUST_ADAPTIVE: lambda m: (_stamp_ns(m), m.wrench.force.z),
    THRUST_TOTAL: lambda m: (_stamp_ns(m), m.wrench.force.z),
    DISTURBANCE_ESTIMATE: lambda m: (_stamp_ns(m), m.wrench.force.z),
    PLANT_DISTURBANCE: lambda m: (_stamp_ns(m), m.wrench.force.z),
    ADAPTATION_ENABLED: lambda m: (float(bool(m.data)),),
    PLANT_MASS: lambda m: (float(m.data),),
    WEIGHTS: lambda m: tuple(float(x) for x in m.data),
}
"""Per topic: values taken from a message (header stamp first where there is one)."""

_BAG_TIME_TOPICS = (ADAPTATION_ENABLED, PLANT_MASS, WEIGHTS)
"""Topics without a header: placed on the time base by bag (receive) time."""


def _held(src_t: np.ndarray, values: np.ndarray, query_t: np.ndarray,
          backfill: bool) -> np.ndarray:
    """
    Sample-and-hold ``values`` (stamped ``src_t``, sorted) at ``query_t``.

    A query equal to a source time takes that sample (the last of equal ones);
    otherwise the nearest previous one.  Before the first sample: the first
    value if ``backfill``, else NaN.
    """
    idx = np.searchsorted(src_t, query_t, side='right') - 1
    out = values[np.clip(idx, 0, None)].astype(float)
    if not backfill:
        out[idx < 0] = np.nan
    return out


def _sorted(rows: List[tuple]) -> Tuple[np.ndarray, np.ndarray]:
    """(time, values...) rows -> times (int64) and values (float), sorted by time (stable)."""
    t = np.array([r[0] for r in rows], dtype=np.int64)
    v = np.array([r[1:] for r in rows], dtype=float)
    order = np.argsort(t, kind='stable')
    return t[order], v[order]


def load_flight(path, progress: Progress = None, require: Sequence[str] = (),
                reference_model: str = 'thesis') -> Dict[str, np.ndarray]:
    """
    Per-sample ENU columns of a recorded flight, named like the simulator CSV.

    The time base is the state's header stamps (``t`` in s from the first one).
    Stamped topics are matched to it by header stamp (equal, else the nearest
    previous sample): thrust_*, reference, disturbance estimate and the plant's
    disturbance; the setpoint is held from its stamp.  Topics without a header
    (adaptation_enabled, plant/mass, weights) are held by bag receive time
    against the state's receive time, so they are only as well aligned as the
    recorder received them: a sample a recorder got only after a repair (a drop
    under load, repaired at the writer's next heartbeat) arrives up to 0.25 s
    late, and two recorders of one flight can place a mass step 50 samples
    apart (250 Hz).  Held values take the first value before
    their first message; matched thrusts are NaN before theirs.  Topics are
    found by suffix, so a namespaced bag works; with several namespaces the one
    with the most state messages wins.  Missing optional topics leave their
    columns out.  ``true_matched_uncertainty`` (W^T f, up) is computed from
    plant/mass, plant/disturbance and thrust/baseline with the default design of
    ``reference_model`` (core.analysis.flight_matched_uncertainty; 'thesis' for a
    flight of the shipped parameter file, 'nominal' for the nodes' defaults).

    Raises BagNeedsRecovery (a recording never closed, see recovery_reason),
    BagReadError (cannot open; the message keeps rosbags' cause) or
    BagContentError (no state topic, or a topic named in ``require`` is missing
    or of another type; the error carries the listing).  ``progress(done,
    total)`` is called while iterating; an exception it raises propagates as is.
    """
    p = Path(path)
    warnings: List[str] = []
    cands, files = candidates(p, warnings)
    reason = recovery_reason(p)
    if reason:
        raise BagNeedsRecovery(recovery_hint(p, reason), reason)
    failures = []
    for cand in cands:
        try:
            opened = OpenedBag(cand)
        except READ_ERRORS as exc:
            failures.append(f'{cand.name}: {error_line(exc)}')
            continue
        try:
            topics = opened.topics()
            ns = _choose_namespace(topics)
            # a topic of another type than the interface's is ignored (as if absent)
            usable = {name for name in _EXTRACT if ns is not None and ns + name in topics
                      and topics[ns + name].msgtype == TOPIC_TYPES[name]}
            missing = [STATE] if ns is None else [r for r in require if r not in usable]
            if missing:
                what = ', '.join(missing)
                summary = summarise(p)
                raise BagContentError(
                    f'{p}: no {what} topic (expected '
                    + ', '.join(f"'{m}' or '<namespace>/{m}' of type {TOPIC_TYPES[m]}"
                                for m in missing)
                    + f'); the bag holds:\n{summary.listing()}', summary)
            wanted = {ns + name: name for name in usable}
            conns = [c for c in opened.reader.connections if c.topic in wanted]
            total = sum(c.msgcount for c in conns)
            rows: Dict[str, List[tuple]] = defaultdict(list)
            state_rx: List[tuple] = []
            step = max(1, total // 100)
            done = 0
            if progress:
                progress(0, total)
            for conn, t_ns, msg in decoded_messages(opened, conns):
                name = wanted[conn.topic]
                values = _EXTRACT[name](msg)
                if name in _BAG_TIME_TOPICS:
                    rows[name].append((t_ns,) + values)
                else:
                    rows[name].append(values)
                if name == STATE:
                    state_rx.append((values[0], t_ns))
                done += 1
                if progress and done % step == 0:
                    progress(done, total)       # the caller's: never wrapped
            if progress:
                progress(total, total)
        except StorageFailure as exc:
            failures.append(f'{cand.name}: {exc}')
            continue
        finally:
            opened.close()
        if len(rows[STATE]) < topics[ns + STATE].count and cand.is_dir() and files:
            failures.append(f'{cand.name}: fewer state messages than the metadata claims')
            continue
        if not rows[STATE]:
            summary = summarise(p)
            raise BagContentError(f'{p}: the state topic {ns + STATE} holds no readable '
                                  f'message; the bag holds:\n{summary.listing()}', summary)
        return _columns(rows, state_rx, reference_model)
    raise BagReadError(f'{p}: cannot read the bag: ' + '; '.join(failures))


def _columns(rows: Dict[str, List[tuple]], state_rx: List[tuple],
             reference_model: str = 'thesis') -> Dict[str, np.ndarray]:
    """Build the ENU columns from the extracted rows (see load_flight)."""
    st_t, st_v = _sorted(rows[STATE])
    keep = np.concatenate([[True], np.diff(st_t) > 0])     # one sample per stamp
    st_t, st_v = st_t[keep], st_v[keep]
    rx_by_stamp = dict(reversed(state_rx))     # first reception of a stamp
    st_rx = np.array([rx_by_stamp[int(s)] for s in st_t], dtype=np.int64)
    cols: Dict[str, np.ndarray] = {
        't': ns_to_seconds(st_t - st_t[0]),
        'altitude': st_v[:, 0],
        'vertical_speed': st_v[:, 1],
    }

    def by_stamp(name: str, backfill: bool) -> Optional[np.ndarray]:
        if not rows.get(name):
            return None
        t, v = _sorted(rows[name])
        return np.column_stack([_held(t, v[:, i], st_t, backfill) for i in range(v.shape[1])])

    def by_bag_time(name: str) -> Optional[np.ndarray]:
        if not rows.get(name):
            return None
        width = max(len(r) for r in rows[name]) - 1
        if width == 0:
            return None             # e.g. augmenter/weights messages with no data
        padded = [r + (np.nan,) * (width + 1 - len(r)) for r in rows[name]]
        t, v = _sorted(padded)
        return np.column_stack([_held(t, v[:, i], st_rx, True) for i in range(v.shape[1])])

    simple = (('setpoint', SETPOINT, True), ('thrust_baseline', THRUST_BASELINE, False),
              ('thrust_adaptive', THRUST_ADAPTIVE, False),
              ('thrust_total', THRUST_TOTAL, False),
              ('disturbance_estimate', DISTURBANCE_ESTIMATE, False),
              ('disturbance', PLANT_DISTURBANCE, True))
    for column, topic, backfill in simple:
        v = by_stamp(topic, backfill)
        if v is not None:
            cols[column] = v[:, 0]
    ref = by_stamp(REFERENCE, False)
    if ref is not None:
        cols['ref_altitude'], cols['ref_vertical_speed'] = ref[:, 0], ref[:, 1]
    for column, topic in (('adaptation_enabled', ADAPTATION_ENABLED), ('mass', PLANT_MASS)):
        v = by_bag_time(topic)
        if v is not None:
            cols[column] = v[:, 0]
    w = by_bag_time(WEIGHTS)
    if w is not None and w.shape[1] == len(WEIGHT_COLUMNS):
        for i, name in enumerate(WEIGHT_COLUMNS):
            cols[name] = w[:, i]
    if all(k in cols for k in ('mass', 'disturbance', 'thrust_baseline')):
        cols['true_matched_uncertainty'] = flight_matched_uncertainty(cols, reference_model)
    return cols
