"""
A rosbag2 writer whose bag survives a crash (ROS-free: rosbags).

``DurableWriter`` is rosbags' ``Writer`` (same files, same metadata) plus
``sync()``, which makes everything written so far durable:

* MCAP: the pending chunk is closed (rosbags' own ``close_chunk``, with its
  message indexes), the file flushed and ``os.fsync``-ed.  A crash then leaves
  a file without footer whose complete chunks ``recover`` rebuilds a bag from.
* SQLite3: the open transaction is committed (rollback journal,
  ``synchronous=FULL``: the ``.db3`` alone holds every committed message, so a
  crashed bag stays readable by rosbags' read-only reader; a WAL would keep the
  last commits in a ``-wal`` file that reader ignores).

After each sync ``metadata.yaml`` is replaced atomically (temporary file,
fsync, rename, fsync of the folder) with the counts and time range of what is
durable at that moment, so a reader that trusts it never sees more than the
storage holds.  While recording, its ``custom_data`` carries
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
from typing import Dict, Optional

from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.metadata import dump_qos_v8, dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
import yaml

RECORDING_MARK = 'mrac_altitude_recording'
"""custom_data key present in metadata.yaml only while the bag is being written."""
SNAPSHOTS_KEPT = 16
"""Durable states remembered for closing after a failure (MCAP drops chunks back to these)."""
STORAGE_ERRORS = (OSError, sqlite3.Error)
"""What a storage raises when the disk (or a file-size limit) refuses a write."""


class BagWriteError(Exception):
    """The storage refused a write (disk full, file-size limit, I/O error)."""


def fsync_path(path: Path) -> None:
    """fsync a file or a folder by path (its data and, for a folder, its entries)."""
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

    def state(self) -> _McapState:
        """Return the durable state right after a sync."""
        return _McapState(self.bio.tell(), len(self.chunks), dict(self.channel_stats),
                          self.message_start_time, self.message_end_time)

    def sync(self) -> _McapState:
        """Close the pending chunk (if it holds messages), flush and fsync the file."""
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()
        os.fsync(self.bio.fileno())
        return self.state()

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
        """Commit the open transaction (durable once this returns)."""
        self.conn.commit()

    def restore(self, state) -> None:
        """Go back to the last commit."""
        with suppress(sqlite3.Error):
            self.conn.rollback()

    def close(self, version: int, metadata: str) -> None:
        """Commit the last messages, then rosbags' close (metadata row, commit, close).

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
        self.syncs = 0

    def open(self) -> None:
        """Create the folder and storage, write the first metadata.yaml (no topics yet)."""
        super().open()
        self.custom_data[RECORDING_MARK] = 'true'
        try:
            self._snapshots.append(self._snapshot(self.storage.sync()))
            self._write_metadata()
        except STORAGE_ERRORS as exc:
            self.abort()
            raise BagWriteError(f'cannot write {self.path}: {exc}') from exc

    def _snapshot(self, storage_state) -> _Snapshot:
        return _Snapshot(dict(self.counts), self.min_timestamp, self.max_timestamp,
                         storage_state)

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
        """Make every message written so far durable, then refresh metadata.yaml.

        Returns False when there was nothing new.  Raises BagWriteError when
        the storage refuses (then ``close()`` keeps the last durable state).
        """
        if self.failure is not None:
            raise BagWriteError(f'{self.path}: storage failed earlier ({self.failure})')
        if not self._dirty:
            return False
        try:
            self._snapshots.append(self._snapshot(self.storage.sync()))
        except STORAGE_ERRORS as exc:
            raise self._fail(exc, 'cannot sync') from exc
        self._dirty = False
        self.syncs += 1
        try:
            self._write_metadata()
        except OSError as exc:      # the previous metadata.yaml stays, still consistent
            raise self._fail(exc, 'cannot refresh the metadata of') from exc
        return True

    def _write_metadata(self) -> None:
        """Write metadata.yaml for the last durable state."""
        snap = self._snapshots[-1]
        text = metadata_text(self.version, self.storage_plugin.name.lower(),
                             self.storage.path.name, self.connections, snap.counts,
                             snap.min_ns, snap.max_ns, self.custom_data)
        write_atomically(self.metapath, text)

    def close(self) -> None:
        """Close cleanly (rosbags' close, then fsync); after a failure keep what was durable.

        Raises BagWriteError if not even the last durable state could be
        closed (the storage is then left as after a crash: ``recover`` it).
        """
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
