"""
A rosbag2 writer whose bag survives a crash (ROS-free: rosbags).

``DurableWriter`` is rosbags' ``Writer`` (same files, same metadata) plus
``sync()``, which makes everything written so far durable:

* MCAP: the pending chunk is closed (rosbags' own ``close_chunk``, with its
  message indexes) and written to the file, which a background thread then
  ``os.fsync``-s.  A crash then leaves a file without footer whose complete
  chunks ``recover`` rebuilds a bag from.
* SQLite3: the open transaction is committed (rollback journal,
  ``synchronous=FULL``: the ``.db3`` alone holds every committed message, so a
  crashed bag stays readable by rosbags' read-only reader; a WAL would keep the
  last commits in a ``-wal`` file that reader ignores).

After each sync, and after the fsync, the background thread replaces
``metadata.yaml`` atomically (temporary file, fsync, rename, fsync of the
folder) with the counts and time range of what is durable at that moment, so
a reader that trusts it never sees more than the storage holds, and the
writing thread never waits on the disk's fsync.  While recording, its ``custom_data`` carries
``RECORDING_MARK``; a clean ``close()`` removes it.

When the storage fails (disk full: ENOSPC, a file-size limit: EFBIG),
``write``/``sync`` raise ``BagWriteError`` and ``close()`` still closes the bag
cleanly with what was durable before the failure (dropping the last chunks if
the MCAP summary does not fit otherwise).
"""

from collections import defaultdict, deque
from contextlib import suppress
from dataclasses import dataclass, field
from io import BytesIO
import os
from pathlib import Path
import sqlite3
import threading
import time
from typing import Dict, List, Optional

from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.metadata import dump_qos_v8, dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
import yaml

TESTED_ROSBAGS = ('0.11.9',)
"""rosbags releases this writer was tested with: it subclasses rosbags' storage writers
(``storage_mcap.McapWriter``, ``PendingChunk``, ``storage_sqlite3.Sqlite3Writer``) and
uses ``metadata.dump_qos_v8/9``, which are not in ``rosbags.rosbag2.__all__``, so a
rosbags minor release can change them (requirements.txt pins the version;
test/io/test_bag_writer_rosbags.py fails on any other)."""
RECORDING_MARK = 'mrac_altitude_recording'
"""custom_data key present in metadata.yaml only while the bag is being written."""
SNAPSHOTS_KEPT = 16
"""Durable states remembered for closing after a failure (MCAP drops chunks back to these)."""
STORAGE_ERRORS = (OSError, sqlite3.Error)
"""What a storage raises when the disk (or a file-size limit) refuses a write."""


class BagWriteError(Exception):
    """The storage refused a write (disk full, file-size limit, I/O error)."""


def fsync_path(path: Path) -> None:
    """Flush a file or a folder to disk by path (os.fsync; for a folder, its entries)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomically(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` so a crash leaves either the old or the new file."""
    tmp = path.with_name(path.name + '.tmp')
    with tmp.open('w', encoding='utf8') as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_path(path.parent)


def metadata_text(version: int, storage_identifier: str, file_name: str, connections,
                  counts: Dict[int, int], start_ns: int, end_ns: int,
                  custom_data: Optional[Dict[str, str]] = None) -> str:
    """
    rosbag2 metadata.yaml text, laid out exactly as rosbags' ``Writer.close`` writes it.

    ``connections`` are rosbags Connections (rosbag2 ext); ``counts`` maps
    connection id to message count; ``start_ns``/``end_ns`` are the first and
    last bag times (ns; with no message rosbags' sentinels 2**63-1 and 0).
    """
    dump_qos = dump_qos_v9 if version >= 9 else dump_qos_v8
    duration = max(0, end_ns - start_ns)
    total = sum(counts.get(c.id, 0) for c in connections)
    info = {
        'version': version,
        'storage_identifier': storage_identifier,
        'relative_file_paths': [file_name],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': total,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': c.topic,
                    'type': c.msgtype,
                    'serialization_format': c.ext.serialization_format,
                    'offered_qos_profiles': dump_qos(c.ext.offered_qos_profiles),
                    'type_description_hash': c.digest,
                },
                'message_count': counts.get(c.id, 0),
            }
            for c in connections if isinstance(c.ext, ConnectionExtRosbag2)
        ],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start_ns},
                   'duration': {'nanoseconds': duration}, 'message_count': total}],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': 'rosbags',
    }
    dumper = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)
    return yaml.dump({'rosbag2_bagfile_information': info}, Dumper=dumper,
                     default_flow_style=False)


@dataclass
class _McapState:
    offset: int
    chunks: int
    channel_stats: Dict[int, int]
    start_ns: int
    end_ns: int


class DurableMcapWriter(McapWriter):
    """rosbags' MCAP storage writer with ``sync()`` and a close that survives a full disk."""

    def __init__(self, path: Path, compression) -> None:
        """Create the file (rosbags writes the header) and make the header durable."""
        super().__init__(path, compression)
        self.sync()
        self.fsync()

    def state(self) -> _McapState:
        """Return the durable state right after a sync."""
        return _McapState(self.bio.tell(), len(self.chunks), dict(self.channel_stats),
                          self.message_start_time, self.message_end_time)

    def sync(self) -> _McapState:
        """
        Close the pending chunk (if it holds messages) and write it to the file.

        Safe against a SIGKILL once this returns (the data is in the OS);
        ``fsync()`` then makes it safe against a power cut.
        """
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()
        return self.state()

    def fsync(self) -> None:
        """Flush the file to disk (may run in another thread than the writes)."""
        os.fsync(self.bio.fileno())

    def restore(self, state: _McapState) -> None:
        """Go back to a durable state: truncate the file there, forget later chunks."""
        with suppress(OSError):     # the buffered file may fail again on close: dropped
            self.bio.close()
        self.bio = self.path.open('r+b')
        os.ftruncate(self.bio.fileno(), state.offset)
        self.bio.seek(state.offset)
        del self.chunks[state.chunks:]
        self.channel_stats = {cid: state.channel_stats.get(cid, 0)
                              for cid in self.channel_stats}
        self.message_start_time, self.message_end_time = state.start_ns, state.end_ns
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))

    def close(self, version: int, metadata: str) -> None:
        """Close the last chunk, write rosbags' summary and footer, then fsync."""
        super().close(version, metadata)
        fsync_path(self.path)


class DurableSqlite3Writer(Sqlite3Writer):
    """rosbags' SQLite3 storage writer committing on ``sync()``."""

    def __init__(self, path: Path, compression) -> None:
        """Create the database (rosbags' schema), rollback journal, synchronous=FULL."""
        super().__init__(path, compression)
        self.conn.execute('PRAGMA journal_mode=DELETE')
        self.conn.execute('PRAGMA synchronous=FULL')

    def sync(self) -> None:
        """Commit the open transaction (durable once this returns: synchronous=FULL)."""
        self.conn.commit()

    def fsync(self) -> None:
        """Nothing to do: the commit was durable already."""

    def restore(self, state) -> None:
        """Go back to the last commit."""
        with suppress(sqlite3.Error):
            self.conn.rollback()

    def close(self, version: int, metadata: str) -> None:
        """
        Commit the last messages, then close as rosbags does: metadata row, commit.

        A failing commit of messages raises (the writer then goes back to the
        last sync); no room for rosbags' metadata row only skips that row.
        """
        self.conn.commit()
        try:
            super().close(version, metadata)
        except sqlite3.Error:
            with suppress(sqlite3.Error):
                self.conn.rollback()
            self.conn.close()


@dataclass
class _Snapshot:
    counts: Dict[int, int]
    min_ns: int
    max_ns: int
    storage: object = field(default=None)
    connections: list = field(default_factory=list)
    custom_data: Dict[str, str] = field(default_factory=dict)


class _Syncer(threading.Thread):
    """
    Background fsync and metadata.yaml refresh, so the writing thread never waits on disk.

    Jobs coalesce: a newer snapshot replaces one still waiting (its fsync covers
    the older data too).
    """

    def __init__(self, writer: 'DurableWriter') -> None:
        super().__init__(name='bag-syncer', daemon=True)
        self._writer = writer
        self._cond = threading.Condition()
        self._job: Optional[_Snapshot] = None
        self._busy = False
        self._stopping = False
        self.seconds: List[float] = []

    def submit(self, snap: _Snapshot) -> None:
        with self._cond:
            self._job = snap
            self._cond.notify()

    def run(self) -> None:
        while True:
            with self._cond:
                while self._job is None and not self._stopping:
                    self._cond.wait()
                if self._job is None:
                    return
                snap, self._job, self._busy = self._job, None, True
            t0 = time.perf_counter()
            try:
                self._writer.storage.fsync()
                self._writer._write_metadata(snap)
            except OSError as exc:      # the previous metadata.yaml stays, still consistent
                self._writer.failure = exc
            self.seconds.append(time.perf_counter() - t0)
            with self._cond:
                self._busy = False
                self._cond.notify_all()

    def drain(self) -> None:
        """Finish the waiting job, then end the thread."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self.join()


class DurableWriter(Writer):
    """
    rosbags' rosbag2 ``Writer`` whose bag survives a crash (see the module docstring).

    Use as rosbags' Writer, and call ``sync()`` at least every second.
    ``failure`` holds the storage error once one happened (then writes are
    refused and ``close()`` keeps what was durable).
    """

    STORAGE_PLUGINS = {
        StoragePlugin.SQLITE3: DurableSqlite3Writer,
        StoragePlugin.MCAP: DurableMcapWriter,
    }

    def __init__(self, path, *, version: int = 9,
                 storage_plugin: StoragePlugin = StoragePlugin.MCAP) -> None:
        """Prepare a new bag at ``path`` (refused if it exists, as rosbags does)."""
        super().__init__(path, version=version, storage_plugin=storage_plugin)
        self.failure: Optional[BaseException] = None
        self._snapshots: deque = deque(maxlen=SNAPSHOTS_KEPT)
        self._dirty = False
        self._syncer: Optional[_Syncer] = None
        self.syncs = 0

    def open(self) -> None:  # noqa: A003 - rosbags' Writer API
        """Create the folder and storage, write the first metadata.yaml (no topics yet)."""
        super().open()
        self.custom_data[RECORDING_MARK] = 'true'
        try:
            self._snapshots.append(self._snapshot(self.storage.sync()))
            self._write_metadata(self._snapshots[-1])
        except STORAGE_ERRORS as exc:
            self.abort()
            raise BagWriteError(f'cannot write {self.path}: {exc}') from exc
        self._syncer = _Syncer(self)
        self._syncer.start()

    @property
    def fsync_seconds(self) -> List[float]:
        """Durations of the background fsync + metadata refreshes so far (s)."""
        return self._syncer.seconds if self._syncer else []

    def _snapshot(self, storage_state) -> _Snapshot:
        return _Snapshot(dict(self.counts), self.min_timestamp, self.max_timestamp,
                         storage_state, list(self.connections), dict(self.custom_data))

    def _fail(self, exc: BaseException, what: str) -> BagWriteError:
        self.failure = exc
        code = getattr(exc, 'sqlite_errorname', '')     # e.g. SQLITE_FULL, SQLITE_IOERR_WRITE
        return BagWriteError(f'{what} {self.path}: {exc}' + (f' ({code})' if code else ''))

    def add_connection(self, *args, **kwargs):
        """Add a connection as rosbags does (refused after a storage failure)."""
        if self.failure is not None:
            raise BagWriteError(f'{self.path}: storage failed earlier ({self.failure})')
        try:
            return super().add_connection(*args, **kwargs)
        except STORAGE_ERRORS as exc:
            raise self._fail(exc, 'cannot write to') from exc

    def write(self, connection, timestamp: int, data) -> None:
        """Write one serialized message (BagWriteError when the storage refuses it)."""
        if self.failure is not None:
            raise BagWriteError(f'{self.path}: storage failed earlier ({self.failure})')
        try:
            super().write(connection, timestamp, data)
        except STORAGE_ERRORS as exc:
            raise self._fail(exc, 'cannot write to') from exc
        self._dirty = True

    def sync(self) -> bool:
        """
        Write every message so far to the storage; fsync and metadata.yaml follow.

        MCAP: the chunk is closed and written (safe against a SIGKILL when this
        returns); SQLite3: committed (durable when this returns).  A background
        thread then fsyncs the file and replaces metadata.yaml with this state,
        so the caller never waits on the disk.  Returns False when there was
        nothing new.  Raises BagWriteError when the storage refuses (then
        ``close()`` keeps the last durable state).
        """
        if self.failure is not None:
            raise BagWriteError(f'{self.path}: storage failed earlier ({self.failure})')
        if not self._dirty:
            return False
        try:
            snap = self._snapshot(self.storage.sync())
        except STORAGE_ERRORS as exc:
            raise self._fail(exc, 'cannot sync') from exc
        self._snapshots.append(snap)
        self._dirty = False
        self.syncs += 1
        self._syncer.submit(snap)
        return True

    def _write_metadata(self, snap: _Snapshot) -> None:
        """Write metadata.yaml for a durable state."""
        text = metadata_text(self.version, self.storage_plugin.name.lower(),
                             self.storage.path.name, snap.connections, snap.counts,
                             snap.min_ns, snap.max_ns, snap.custom_data)
        write_atomically(self.metapath, text)

    def close(self) -> None:
        """
        Close cleanly (rosbags' close, then fsync); after a failure keep what was durable.

        Raises BagWriteError if not even the last durable state could be
        closed (the storage is then left as after a crash: ``recover`` it).
        """
        if self._syncer is not None:
            self._syncer.drain()
        self.custom_data.pop(RECORDING_MARK, None)
        if self.failure is None:
            try:
                super().close()
            except STORAGE_ERRORS as exc:
                self.failure = exc
            else:
                fsync_path(self.metapath)
                fsync_path(self.path)
                return
        while self._snapshots:
            snap = self._snapshots.pop()
            self.counts = dict(snap.counts)
            self.min_timestamp, self.max_timestamp = snap.min_ns, snap.max_ns
            try:
                self.storage.restore(snap.storage)
                super().close()
            except STORAGE_ERRORS:
                continue
            with suppress(OSError):
                fsync_path(self.metapath)
                fsync_path(self.path)
            return
        with suppress(*STORAGE_ERRORS):
            self.abort()
        raise BagWriteError(f'could not close {self.path} after {self.failure}; '
                            'recover it with `recover`')

    @property
    def durable_count(self) -> int:
        """Messages durable in the storage (as of the last sync)."""
        return sum(self._snapshots[-1].counts.values()) if self._snapshots else 0
