"""
Open and list rosbag2 recordings (ROS-free: rosbags).

``summarise(path)`` lists a bag's topics, types and counts and never raises on a
broken bag.  ``OpenedBag`` opens a rosbag2 folder or a single ``.mcap`` / ``.db3``
file (metadata versions 4-9) and decodes its messages, falling back to the Jazzy
typestore; ``decoded_messages`` iterates them.  ``io.flight`` turns the loop's
topics into flight columns, ``io.crash_detection`` tells a bag never closed, and
``io.recovery`` rebuilds one.
"""

from dataclasses import dataclass, field
from pathlib import Path
import struct
from typing import Dict, Iterator, List, Optional, Tuple

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import Reader as Rosbag2Reader, ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores, TypesysError

from .crash_detection import recovery_hint, recovery_reason, STORAGE_SUFFIXES

READ_ERRORS = (ReaderError, AnyReaderError, TypesysError, SerdeError, OSError, KeyError,
               ValueError, IndexError, struct.error, OverflowError)
"""What rosbags raises on a broken or foreign bag: its own errors, I/O, and bad content
(KeyError/ValueError/IndexError/struct.error/OverflowError from corrupt records)."""
DECODE_ERRORS = (SerdeError, TypesysError, KeyError, ValueError, IndexError, struct.error)
"""What decoding one message or registering one embedded type raises on bad content."""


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


def error_line(exc: BaseException) -> str:
    """One line naming the error and its cause (``raise ... from``), if any."""
    text = str(exc).splitlines()[0][:200] if str(exc) else ''
    line = f'{type(exc).__name__}: {text}'
    cause = exc.__cause__ or exc.__context__
    if cause is not None and str(cause) and str(cause) not in text:
        line += f' (cause: {type(cause).__name__}: {str(cause).splitlines()[0][:200]})'
    return line


def candidates(path: Path, warnings: List[str]) -> Tuple[List[Path], List[Path]]:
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


class OpenedBag:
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
            self.warnings.append(f'AnyReader failed ({error_line(exc)}); read with the Jazzy '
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
                                         f'({error_line(exc)})')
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
        cands, files = candidates(p, out.warnings)
    except BagReadError as exc:
        out.error = str(exc)
        return out
    out.needs_recovery = recovery_reason(p)
    if out.needs_recovery:
        out.warnings.append(recovery_hint(p, out.needs_recovery))
    failures = []
    for cand in cands:
        try:
            opened = OpenedBag(cand)
        except READ_ERRORS as exc:      # never a traceback for a broken bag
            failures.append(f'{cand.name}: {error_line(exc)}')
            continue
        try:
            topics = opened.topics()
            start = end = None
            for conn, t_ns, _raw in opened.reader.messages():
                topics[conn.topic].iterated += 1
                start = t_ns if start is None else min(start, t_ns)
                end = t_ns if end is None else max(end, t_ns)
        except READ_ERRORS as exc:      # e.g. OverflowError from a corrupt chunk
            failures.append(f'{cand.name}: {error_line(exc)}')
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


class StorageFailure(Exception):
    """Reading or decoding a bag's messages failed; the message names the cause."""


def decoded_messages(opened: OpenedBag, conns) -> Iterator[tuple]:
    """Yield (connection, bag time ns, decoded message); read errors -> _StorageFailure."""
    messages = opened.reader.messages(connections=conns)
    while True:
        try:
            conn, t_ns, raw = next(messages)
            msg = opened.deserialize(raw, conn.msgtype)
        except StopIteration:
            return
        except READ_ERRORS as exc:
            raise StorageFailure(error_line(exc)) from exc
        yield conn, t_ns, msg
