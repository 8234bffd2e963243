"""
Rebuild a readable rosbag2 bag from a crashed one (ROS-free: rosbags).

* MCAP (as ``mcap recover`` does): the data section is walked record by
  record up to the first incomplete one; every complete record (chunks with
  their schemas, channels and messages) is decoded with rosbags' MCAP reader
  and written into a new bag with rosbags' Writer, which rebuilds the chunk
  and message indexes, the summary and metadata.yaml.  A chunk that does not
  decode is skipped and reported.
* SQLite3 (as ``ros2 bag reindex`` does): the database (with any journal or
  WAL beside it) is copied, opened once so SQLite rolls a hot journal back or
  replays the WAL into the copy, and metadata.yaml is rebuilt from its tables.

The original files are only ever read.  ``recover_bag`` returns a
``RecoveryReport`` (messages kept per topic, time range, what was dropped).
"""

from dataclasses import dataclass, field
from pathlib import Path
import shutil
import sqlite3
import struct
from typing import Dict, List, Optional

from rosbags.rosbag2 import ReaderError, WriterError
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores, TypesysError
import yaml

from .bag_writer import (BagWriteError, DurableWriter, fsync_path, metadata_text,
                         write_atomically)
from .bags import hot_journal, MCAP_MAGIC, recovery_reason, STORAGE_SUFFIXES
from ..core.units import ns_to_seconds

MCAP_OPCODES = range(0x01, 0x10)
"""Record opcodes the MCAP specification defines (0x01 header .. 0x0F data end)."""
MCAP_DATA_RECORDS = (0x03, 0x04, 0x05, 0x06)
"""Schema, channel, message, chunk: the records that carry the recording."""
MCAP_SECTION_END = (0x02, 0x0F)
"""Footer and data end: the data section is complete there."""


class RecoveryError(Exception):
    """A bag that cannot be recovered; ``code`` 2 for bad input, 1 for output trouble."""

    def __init__(self, message: str, code: int = 2) -> None:
        """Keep the one-line message and the exit code."""
        super().__init__(message)
        self.code = code


@dataclass
class RecoveryReport:
    """What a recovery kept and dropped."""

    source: Path
    output: Path
    storage: str
    topics: Dict[str, int] = field(default_factory=dict)
    start_ns: Optional[int] = None
    end_ns: Optional[int] = None
    dropped: List[str] = field(default_factory=list)

    @property
    def messages(self) -> int:
        """Return the messages kept."""
        return sum(self.topics.values())

    def text(self) -> str:
        """Return the report for the user: counts, time range, what was dropped."""
        if self.messages:
            span = (f'bag time {ns_to_seconds(self.start_ns):.3f} s to '
                    f'{ns_to_seconds(self.end_ns):.3f} s '
                    f'({ns_to_seconds(self.end_ns - self.start_ns):.3f} s)')
        else:
            span = 'no message'
        lines = [f'recovered {self.messages} messages ({self.storage}), {span}, '
                 f'into {self.output}']
        lines += [f'  {t}: {n}' for t, n in sorted(self.topics.items())]
        lines += [f'  dropped: {d}' for d in self.dropped]
        return '\n'.join(lines)


def default_output(source: Path) -> Path:
    """Return the recovered bag's folder beside the source: NAME_recovered (or _2, ...)."""
    stem = source.name if source.is_dir() else source.stem
    out = source.parent / f'{stem}_recovered'
    k = 2
    while out.exists():
        out = source.parent / f'{stem}_recovered_{k}'
        k += 1
    return out


def _storage_files(source: Path) -> List[Path]:
    if source.is_dir():
        files = sorted(f for f in source.iterdir() if f.suffix in STORAGE_SUFFIXES)
    elif source.suffix in STORAGE_SUFFIXES and source.is_file():
        files = [source]
    else:
        raise RecoveryError(f'{source}: not a rosbag2 folder, .mcap or .db3 file')
    if not files:
        raise RecoveryError(f'{source}: no .mcap or .db3 file to recover')
    if len({f.suffix for f in files}) > 1:
        raise RecoveryError(f'{source}: holds both .mcap and .db3 files')
    return files


def _source_hashes(source: Path) -> Dict[tuple, str]:
    """(topic, type) -> RIHS01 hash from the source's metadata.yaml, when there is one."""
    meta = source / 'metadata.yaml' if source.is_dir() else None
    if meta is None or not meta.is_file():
        return {}
    try:
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        return {(t['topic_metadata']['name'], t['topic_metadata']['type']):
                t['topic_metadata'].get('type_description_hash', '')
                for t in info['topics_with_message_count']}
    except (OSError, ValueError, yaml.YAMLError, KeyError, TypeError):   # binary text too
        return {}


def recover_bag(source, out=None) -> RecoveryReport:
    """
    Rebuild a readable bag from ``source`` (folder, .mcap or .db3) into ``out``.

    ``out`` (default: ``default_output``) must not exist.  Raises
    RecoveryError when the source is no bag or nothing is readable (code 2),
    or when the output cannot be written (code 1).
    """
    source = Path(source)
    if not source.exists():
        raise RecoveryError(f'{source}: no such file or directory')
    files = _storage_files(source)
    out = Path(out) if out is not None else default_output(source)
    if out.exists() or out.is_symlink():
        raise RecoveryError(f'output {out} exists already; not overwriting it')
    try:
        if files[0].suffix == '.mcap':
            return _recover_mcap(source, files, out)
        return _recover_sqlite3(source, files, out)
    except (OSError, WriterError, BagWriteError) as exc:
        raise RecoveryError(f'cannot write {out}: {exc}', 1) from exc


# --- MCAP --------------------------------------------------------------------------
def _intact_records(f, size: int, start: int, dropped: List[str]) -> List[tuple]:
    """(opcode, begin, end) of the complete top-level records of the data section."""
    records = []
    pos = start
    while pos < size:
        f.seek(pos)
        head = f.read(9)
        if len(head) < 9:
            dropped.append(f'{size - pos} trailing bytes at offset {pos} (an incomplete '
                           'record)')
            break
        op, length = head[0], struct.unpack('<Q', head[1:])[0]
        if op in MCAP_SECTION_END:
            break
        if op not in MCAP_OPCODES:
            dropped.append(f'{size - pos} bytes from offset {pos} (no valid record: '
                           f'opcode {op:#04x})')
            break
        end = pos + 9 + length
        if end > size:
            dropped.append(f'{size - pos} trailing bytes at offset {pos} (an incomplete '
                           f'{"chunk" if op == 0x06 else "record"}: the last '
                           'messages before the crash)')
            break
        records.append((op, pos, end))
        pos = end
    return records


def _rihs01(conn, hashes: Dict[tuple, str]) -> str:
    """RIHS01 of a connection: the source metadata's, else computed from its definition."""
    known = hashes.get((conn.topic, conn.msgtype))
    if known:
        return known
    store = get_typestore(Stores.EMPTY)
    try:
        store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        return store.hash_rihs01(conn.msgtype)
    except (TypesysError, KeyError, ValueError):
        jazzy = get_typestore(Stores.ROS2_JAZZY)
        if conn.msgtype in jazzy.fielddefs:
            return jazzy.hash_rihs01(conn.msgtype)
        raise


def _recover_mcap(source: Path, files: List[Path], out: Path) -> RecoveryReport:
    report = RecoveryReport(source, out, 'mcap')
    hashes = _source_hashes(source)
    writer = DurableWriter(out, storage_plugin=StoragePlugin.MCAP)
    conns_out: Dict[tuple, object] = {}
    readable = False
    writer.open()
    try:
        for path in files:
            readable |= _copy_mcap(path, writer, conns_out, hashes, report)
    except BaseException:
        writer.close()
        raise
    writer.close()
    if not readable:
        shutil.rmtree(out)
        raise RecoveryError(f'{source}: no readable MCAP file ('
                            + '; '.join(report.dropped) + ')')
    for conn in writer.connections:
        report.topics[conn.topic] = report.topics.get(conn.topic, 0) + writer.counts[conn.id]
    if writer.min_timestamp <= writer.max_timestamp:
        report.start_ns, report.end_ns = writer.min_timestamp, writer.max_timestamp
    return report


def _copy_mcap(path: Path, writer: DurableWriter, conns_out: Dict[tuple, object],
               hashes: Dict[tuple, str], report: RecoveryReport) -> bool:
    """Copy the messages of every intact chunk of one MCAP file; False if unreadable."""
    reader = McapReader(path)
    size = path.stat().st_size
    with path.open('rb') as f:
        reader.bio = f
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            report.dropped.append(f'{path.name}: not an MCAP file (no magic)')
            return False
        head = f.read(9)
        if len(head) < 9 or head[0] != 0x01:
            report.dropped.append(f'{path.name}: no MCAP header record')
            return False
        data_start = len(MCAP_MAGIC) + 9 + struct.unpack('<Q', head[1:])[0]
        dropped: List[str] = []
        records = _intact_records(f, size, data_start, dropped)
        report.dropped += [f'{path.name}: {d}' for d in dropped]
        for op, begin, end in records:
            if op not in MCAP_DATA_RECORDS:
                continue
            reader.data_start, reader.data_end = begin, end
            try:
                reader.meta_scan()      # schemas and channels of this record
                messages = list(reader.messages_scan(reader.connections))
            except (ReaderError, ValueError, KeyError, struct.error) as exc:
                report.dropped.append(f'{path.name}: record at offset {begin} '
                                      f'({end - begin} bytes) does not decode: {exc}')
                continue
            dsts = {}
            for conn in reader.connections:     # every channel, also those without messages
                key = (conn.topic, conn.msgtype, repr(conn.ext))
                if key not in conns_out:
                    conns_out[key] = writer.add_connection(
                        conn.topic, conn.msgtype, msgdef=conn.msgdef.data,
                        rihs01=_rihs01(conn, hashes),
                        serialization_format=conn.ext.serialization_format,
                        offered_qos_profiles=conn.ext.offered_qos_profiles)
                dsts[conn.id] = conns_out[key]
            for conn, t_ns, data in messages:
                writer.write(dsts[conn.id], t_ns, data)
    return True


# --- SQLite3 -----------------------------------------------------------------------
def _recover_sqlite3(source: Path, files: List[Path], out: Path) -> RecoveryReport:
    if len(files) > 1:
        raise RecoveryError(f'{source}: {len(files)} database files (split bags are not '
                            'supported)')
    db = files[0]
    report = RecoveryReport(source, out, 'sqlite3')
    out.mkdir(parents=True)
    copy = out / f'{out.name}.db3'
    shutil.copyfile(db, copy)
    for side in ('-journal', '-wal'):
        src = db.with_name(db.name + side)
        if src.exists():
            shutil.copyfile(src, copy.with_name(copy.name + side))
            if side == '-journal' and hot_journal(src):
                report.dropped.append(f'{src.name}: a hot journal; SQLite rolled the '
                                      'interrupted commit back on the copy')
            elif side == '-wal' and src.stat().st_size:
                report.dropped.append(f'{src.name}: replayed into the copy by SQLite')
    try:
        conn = sqlite3.connect(copy)
        try:
            check = conn.execute('PRAGMA quick_check').fetchone()[0]
            conn.execute('PRAGMA wal_checkpoint(TRUNCATE)')
            conn.execute('PRAGMA journal_mode=DELETE')
            conn.commit()
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        shutil.rmtree(out)
        raise RecoveryError(f'{db}: not a readable SQLite3 database ({exc})') from exc
    for side in ('-journal', '-wal', '-shm'):     # what SQLite left of our copy: stale
        copy.with_name(copy.name + side).unlink(missing_ok=True)
    if check != 'ok':
        report.dropped.append(f'{db.name}: SQLite quick_check reports: {check}')
    reader = Sqlite3Reader(copy)
    try:
        reader.open()
    except ReaderError as exc:
        shutil.rmtree(out)
        raise RecoveryError(f'{db}: not a rosbag2 database ({exc})') from exc
    try:
        conns = list(reader.connections)      # close() clears the reader's list
        counts = {c.id: c.msgcount for c in conns}
        meta = reader.metadata
        start, end = ((meta.start_time, meta.end_time - 1) if meta.message_count
                      else (2**63 - 1, 0))
        text = metadata_text(9, 'sqlite3', copy.name, conns, counts, start, end)
    finally:
        reader.close()
    write_atomically(out / 'metadata.yaml', text)
    fsync_path(copy)
    fsync_path(out)
    report.topics = {c.topic: c.msgcount for c in conns}
    if meta.message_count:
        report.start_ns, report.end_ns = start, end
    return report


def needs_recovery(source) -> Optional[str]:
    """Why ``source`` needs recovery (see io.bags.recovery_reason), or None."""
    return recovery_reason(source)
