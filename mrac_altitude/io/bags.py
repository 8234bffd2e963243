"""
Read rosbag2 recordings of the loop (ROS-free: rosbags + numpy).

``summarise(path)`` lists a bag's topics, types and counts and never raises on
a broken bag.  ``load_flight(path)`` turns the interface topics into per-sample
ENU columns named exactly like the simulator CSV, so ``core.analysis`` and
``plots`` serve bags and CSVs alike.  Both take a rosbag2 folder or a single
``.mcap`` / ``.db3`` file (metadata versions 4-9).  ``recovery_reason(path)``
tells a bag whose recording was never closed (recorder killed, power cut);
``load_flight`` refuses those with ``BagNeedsRecovery`` naming ``recover``.
"""

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
import struct
from typing import Callable, Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader as Rosbag2Reader, ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores, TypesysError
import yaml

from .bag_writer import RECORDING_MARK

from ..core.design import make_design, WEIGHT_COLUMNS
from ..core.design import true_matched_uncertainty as design_matched_uncertainty
from ..core.frames import (altitude_to_ned_z, force_up_to_ned, ned_to_force_up,
                           vertical_speed_to_ned_w)
from ..core.units import NS_PER_S, ns_to_seconds
from ..ros.topics import (ADAPTATION_ENABLED, DISTURBANCE_ESTIMATE, PLANT_DISTURBANCE,
                          PLANT_MASS, REFERENCE, SETPOINT, STATE, THRUST_ADAPTIVE,
                          THRUST_BASELINE, THRUST_TOTAL, TOPIC_TYPES, WEIGHTS)

STORAGE_SUFFIXES = ('.mcap', '.db3')
MCAP_MAGIC = b'\x89MCAP0\r\n'
SQLITE_JOURNAL_MAGIC = bytes.fromhex('d9d505f920a163d7')
"""First bytes of a SQLite rollback journal whose header was synced (a hot one)."""
RECOVER_COMMAND = 'recover'
"""The console script that rebuilds a crashed bag (tools/recover.py)."""

READ_ERRORS = (ReaderError, AnyReaderError, TypesysError, SerdeError, OSError, KeyError,
               ValueError, IndexError, struct.error, OverflowError)
"""What rosbags raises on a broken or foreign bag: its own errors, I/O, and bad content
(KeyError/ValueError/IndexError/struct.error/OverflowError from corrupt records)."""
DECODE_ERRORS = (SerdeError, TypesysError, KeyError, ValueError, IndexError, struct.error)
"""What decoding one message or registering one embedded type raises on bad content."""

STATE_TYPE = TOPIC_TYPES[STATE]

Progress = Optional[Callable[[int, int], None]]


class BagError(Exception):
    """A bag that cannot be used; the message is meant for the user."""


class BagReadError(BagError):
    """A bag that cannot be opened or read at all."""


class BagNeedsRecovery(BagReadError):
    """A bag whose recording was never closed: ``recover`` rebuilds a readable copy."""

    def __init__(self, message: str, reason: str) -> None:
        """Keep the message and the reason alone."""
        super().__init__(message)
        self.reason = reason


class BagContentError(BagError):
    """A readable bag without the topics needed; ``summary`` lists what it holds."""

    def __init__(self, message: str, summary: 'BagSummary') -> None:
        """Keep the message and the bag's summary."""
        super().__init__(message)
        self.summary = summary


@dataclass
class TopicSummary:
    """One topic of a bag."""

    topic: str
    msgtype: str
    count: int
    """Message count the bag claims (metadata or MCAP summary)."""
    iterated: int = 0
    """Messages actually read."""


@dataclass
class BagSummary:
    """What a bag holds, or why it cannot be read (``error``)."""

    path: str
    opened_as: Optional[str] = None
    topics: Dict[str, TopicSummary] = field(default_factory=dict)
    start_ns: Optional[int] = None
    end_ns: Optional[int] = None
    warnings: List[str] = field(default_factory=list)
    error: Optional[str] = None
    needs_recovery: Optional[str] = None
    """Why the recording was never closed (see recovery_reason), or None."""

    @property
    def ok(self) -> bool:
        """Return True when the bag could be read."""
        return self.error is None

    def listing(self) -> str:
        """Return one line per topic: name, type, count (or the error)."""
        if not self.ok:
            return f'  (unreadable: {self.error})'
        if not self.topics:
            return '  (no topics)'
        width = max(len(t) for t in self.topics)
        twidth = max(len(s.msgtype) for s in self.topics.values())
        lines = [f'  {s.topic:{width}}  {s.msgtype:{twidth}}  {s.iterated}'
                 + (f' (of {s.count} claimed)' if s.iterated != s.count else '')
                 for s in sorted(self.topics.values(), key=lambda s: s.topic)]
        lines += [f'  warning: {w}' for w in self.warnings]
        return '\n'.join(lines)


def _err(exc: BaseException) -> str:
    """One line naming the error and its cause (``raise ... from``), if any."""
    text = str(exc).splitlines()[0][:200] if str(exc) else ''
    line = f'{type(exc).__name__}: {text}'
    cause = exc.__cause__ or exc.__context__
    if cause is not None and str(cause) and str(cause) not in text:
        line += f' (cause: {type(cause).__name__}: {str(cause).splitlines()[0][:200]})'
    return line


def _mcap_closed(path: Path) -> bool:
    """Return True when an MCAP file ends with the closing magic (footer written)."""
    with path.open('rb') as f:
        f.seek(0, 2)
        if f.tell() < 2 * len(MCAP_MAGIC):
            return False
        f.seek(-len(MCAP_MAGIC), 2)
        return f.read() == MCAP_MAGIC


def hot_journal(journal: Path) -> bool:
    """Return True for a SQLite rollback journal that SQLite would roll back (valid header)."""
    if not journal.is_file():
        return False
    with journal.open('rb') as f:
        return f.read(len(SQLITE_JOURNAL_MAGIC)) == SQLITE_JOURNAL_MAGIC


def recovery_reason(path) -> Optional[str]:
    """
    Why a bag's recording was never closed, or None when it was (or it is not a bag).

    A bag needs recovery when an MCAP storage file has no footer, when
    metadata.yaml still marks a recording in progress (our recorder's
    RECORDING_MARK, removed by a clean close), when a SQLite3 database has a
    hot ``-journal`` beside it, or when a folder with storage files has no
    metadata.yaml (rosbag2's ``ros2 bag reindex`` case).  I/O errors count as
    "not a bag we can judge" (None): reading then reports them.
    """
    p = Path(path)
    try:
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix in STORAGE_SUFFIXES)
            meta = p / 'metadata.yaml'
        elif p.suffix in STORAGE_SUFFIXES and p.is_file():
            files, meta = [p], None
        else:
            return None
        for f in files:
            if f.suffix == '.mcap' and not _mcap_closed(f):
                return f'{f.name} has no MCAP footer'
            if f.suffix == '.db3' and hot_journal(f.with_name(f.name + '-journal')):
                return (f'{f.name} has a hot journal beside it (the recorder stopped '
                        'while committing)')
        if meta is None or not files:
            return None
        if not meta.exists():
            return 'no metadata.yaml'
        info = yaml.safe_load(meta.read_text()) or {}
        custom = (info.get('rosbag2_bagfile_information') or {}).get('custom_data') or {}
        if isinstance(custom, dict) and RECORDING_MARK in custom:
            return 'metadata.yaml marks the recording as still in progress'
    except (OSError, ValueError, yaml.YAMLError, AttributeError):   # ValueError: not UTF-8
        return None
    return None


def recovery_hint(path, reason: str) -> str:
    """Return the user message for a bag that needs recovery: why, and the command."""
    return (f'{path}: the recording was not closed ({reason}; was the recorder killed '
            f'before closing?): rebuild it with `{RECOVER_COMMAND} {path}` '
            f'(ros2 run mrac_altitude {RECOVER_COMMAND}), or analyze it with --recover')


def _candidates(path: Path, warnings: List[str]) -> Tuple[List[Path], List[Path]]:
    """Paths to try (folder first, then its storage files); BagReadError if none."""
    if not path.exists():
        raise BagReadError(f'{path}: no such file or directory')
    if path.is_dir():
        files = sorted(f for f in path.iterdir() if f.suffix in STORAGE_SUFFIXES)
        cands = [path] if (path / 'metadata.yaml').exists() else []
        if not cands:
            warnings.append('no metadata.yaml (recording not closed cleanly?); '
                            'trying the storage files')
        cands += files
        if not cands:
            raise BagReadError(f'{path}: not a rosbag2 folder (no metadata.yaml, '
                               'no .mcap/.db3 file)')
        return cands, files
    if path.suffix in STORAGE_SUFFIXES:
        return [path], []
    raise BagReadError(f'{path}: unsupported file type {path.suffix!r} (expected a rosbag2 '
                       'folder, a .mcap or a .db3 file)')


class _Opened:
    """An open reader and a deserialiser that falls back to the Jazzy typestore."""

    def __init__(self, target: Path) -> None:
        self.warnings: List[str] = []
        self._jazzy = get_typestore(Stores.ROS2_JAZZY)
        try:
            self.reader = AnyReader([target], default_typestore=self._jazzy)
            self.reader.open()
            self._deser = self.reader.deserialize
        except (FileNotFoundError, IsADirectoryError, PermissionError):
            raise
        except (AnyReaderError, TypesysError) as exc:
            # e.g. an embedded schema rosbags cannot parse: list with the raw reader.
            self.warnings.append(f'AnyReader failed ({_err(exc)}); read with the Jazzy '
                                 'typestore')
            self.reader = Rosbag2Reader(target)
            self.reader.open()
            store = get_typestore(Stores.ROS2_JAZZY)
            for conn in self.reader.connections:
                msgdef = getattr(conn, 'msgdef', None)
                if (conn.msgtype in store.fielddefs or msgdef is None
                        or msgdef.format != MessageDefinitionFormat.MSG):
                    continue
                try:
                    store.register(get_types_from_msg(msgdef.data, conn.msgtype))
                except DECODE_ERRORS as exc:
                    self.warnings.append(f'{conn.topic}: type {conn.msgtype} not decodable '
                                         f'({_err(exc)})')
            self._deser = store.deserialize_cdr

    def deserialize(self, raw, msgtype: str):
        """Decode with the bag's types, else with the Jazzy typestore."""
        try:
            return self._deser(raw, msgtype)
        except DECODE_ERRORS:
            if msgtype in self._jazzy.fielddefs:
                return self._jazzy.deserialize_cdr(raw, msgtype)
            raise

    def topics(self) -> Dict[str, TopicSummary]:
        """Claimed topics, types and counts (connections of one topic merged)."""
        out: Dict[str, TopicSummary] = {}
        for conn in self.reader.connections:
            entry = out.setdefault(conn.topic, TopicSummary(conn.topic, conn.msgtype, 0))
            entry.count += conn.msgcount
        return out

    def close(self) -> None:
        """Close the reader."""
        self.reader.close()


def summarise(path) -> BagSummary:
    """
    List a bag's topics, types and counts; never raises on a broken bag.

    Every message is iterated (not decoded), so the counts are what can really
    be read.  A folder whose metadata promises more messages than it yields
    (QoS quirks of old writers) is retried through its storage file.  On
    failure ``error`` holds one line and ``topics`` is empty.
    """
    p = Path(path)
    out = BagSummary(path=str(p))
    try:
        cands, files = _candidates(p, out.warnings)
    except BagReadError as exc:
        out.error = str(exc)
        return out
    out.needs_recovery = recovery_reason(p)
    if out.needs_recovery:
        out.warnings.append(recovery_hint(p, out.needs_recovery))
    failures = []
    for cand in cands:
        try:
            opened = _Opened(cand)
        except READ_ERRORS as exc:      # never a traceback for a broken bag
            failures.append(f'{cand.name}: {_err(exc)}')
            continue
        try:
            topics = opened.topics()
            start = end = None
            for conn, t_ns, _raw in opened.reader.messages():
                topics[conn.topic].iterated += 1
                start = t_ns if start is None else min(start, t_ns)
                end = t_ns if end is None else max(end, t_ns)
        except READ_ERRORS as exc:      # e.g. OverflowError from a corrupt chunk
            failures.append(f'{cand.name}: {_err(exc)}')
            continue
        finally:
            opened.close()
        claimed = sum(t.count for t in topics.values())
        got = sum(t.iterated for t in topics.values())
        if got < claimed and cand.is_dir() and files:
            failures.append(f'{cand.name}: metadata claims {claimed} messages, {got} readable')
            continue
        out.opened_as = str(cand)
        out.topics = topics
        out.start_ns, out.end_ns = start, end
        out.warnings += failures + opened.warnings
        return out
    if out.needs_recovery:
        out.error = recovery_hint(p, out.needs_recovery) + ': ' + '; '.join(failures)
    else:
        out.error = f'{p}: cannot read the bag: ' + '; '.join(failures)
    return out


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


def load_flight(path, progress: Progress = None,
                require: Sequence[str] = ()) -> Dict[str, np.ndarray]:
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
    plant/mass, plant/disturbance and thrust/baseline with the default design.

    Raises BagNeedsRecovery (a recording never closed, see recovery_reason),
    BagReadError (cannot open; the message keeps rosbags' cause) or
    BagContentError (no state topic, or a topic named in ``require`` is missing
    or of another type; the error carries the listing).  ``progress(done,
    total)`` is called while iterating; an exception it raises propagates as is.
    """
    p = Path(path)
    warnings: List[str] = []
    cands, files = _candidates(p, warnings)
    reason = recovery_reason(p)
    if reason:
        raise BagNeedsRecovery(recovery_hint(p, reason), reason)
    failures = []
    for cand in cands:
        try:
            opened = _Opened(cand)
        except READ_ERRORS as exc:
            failures.append(f'{cand.name}: {_err(exc)}')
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
            for conn, t_ns, msg in _decoded(opened, conns):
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
        except _StorageFailure as exc:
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
        return _columns(rows, state_rx)
    raise BagReadError(f'{p}: cannot read the bag: ' + '; '.join(failures))


class _StorageFailure(Exception):
    """Reading or decoding a bag's messages failed; the message names the cause."""


def _decoded(opened: _Opened, conns) -> Iterator[tuple]:
    """Yield (connection, bag time ns, decoded message); read errors -> _StorageFailure."""
    messages = opened.reader.messages(connections=conns)
    while True:
        try:
            conn, t_ns, raw = next(messages)
            msg = opened.deserialize(raw, conn.msgtype)
        except StopIteration:
            return
        except READ_ERRORS as exc:
            raise _StorageFailure(_err(exc)) from exc
        yield conn, t_ns, msg


def _columns(rows: Dict[str, List[tuple]], state_rx: List[tuple]) -> Dict[str, np.ndarray]:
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
        cols['true_matched_uncertainty'] = true_matched_uncertainty(cols)
    return cols


def true_matched_uncertainty(cols: Dict[str, np.ndarray]) -> np.ndarray:
    """W^T f (N, up) per sample from ENU mass, disturbance, state and u_b (NaN where missing)."""
    x_ned = np.column_stack([altitude_to_ned_z(cols['altitude']),
                             vertical_speed_to_ned_w(cols['vertical_speed'])])
    return ned_to_force_up(design_matched_uncertainty(
        make_design(), cols['mass'], force_up_to_ned(cols['disturbance']), x_ned,
        force_up_to_ned(cols['thrust_baseline'])))
