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
import mmap
from pathlib import Path
import shutil
import sqlite3
import struct
from typing import Dict, List, Optional, Tuple
import zlib

from rosbags.rosbag2 import ReaderError, WriterError
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores, TypesysError
import yaml

from .bag_writer import (BagWriteError, DurableWriter, fsync_path, metadata_text,
                         write_atomically)
from .crash_detection import hot_journal, MCAP_MAGIC, recovery_reason, STORAGE_SUFFIXES
from .outputs import OutputError, StagedOutput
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
    lost: Dict[str, int] = field(default_factory=dict)
    """Messages lost per topic, where the bag says how many there were."""

    @property
    def messages(self) -> int:
        """Return the messages kept."""
        return sum(self.topics.values())

    def expect(self, counts: Dict[str, int]) -> None:
        """Take the source's own message counts per topic (metadata.yaml): lost = more."""
        if counts:
            self.lost = {t: n for t, n in self.lost.items() if not t.startswith('(channel')}
        for topic, n in counts.items():
            missing = max(self.lost.get(topic, 0), n - self.topics.get(topic, 0))
            if missing > 0:
                self.lost[topic] = missing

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
        lost = sum(self.lost.values())
        if lost:
            lines[0] += f'; lost {lost} messages'
        for t in sorted(set(self.topics) | set(self.lost)):
            n = self.topics.get(t, 0)
            lines.append(f'  {t}: {n}' + (f' kept, {self.lost[t]} lost' if self.lost.get(t)
                                          else ''))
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


def _source_metadata(source: Path) -> Tuple[Dict[tuple, str], Dict[str, int]]:
    """
    Read the source's metadata.yaml, when there is a readable one.

    Returns (topic, type) -> RIHS01 hash and topic -> message count.
    """
    meta = source / 'metadata.yaml' if source.is_dir() else None
    if meta is None or not meta.is_file():
        return {}, {}
    try:
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        topics = info['topics_with_message_count']
        hashes = {(t['topic_metadata']['name'], t['topic_metadata']['type']):
                  t['topic_metadata'].get('type_description_hash', '') for t in topics}
        counts = {t['topic_metadata']['name']: int(t['message_count']) for t in topics}
        return hashes, counts
    except (OSError, ValueError, yaml.YAMLError, KeyError, TypeError):   # binary text too
        return {}, {}


SQLITE_MAGIC = b'SQLite format 3\x00'


def check_source(source) -> List[Path]:
    """
    Return the storage files of ``source`` if it is a rosbag2 bag; RecoveryError (2) if not.

    Only reads: an MCAP file needs its magic and an intact header record, a
    .db3 file must be a SQLite3 database holding rosbag2's ``messages`` and
    ``topics`` tables.  Empty folders, text files, a lone metadata.yaml,
    zero-byte, truncated or random files are refused, naming the file.
    """
    source = Path(source)
    if not source.exists():
        raise RecoveryError(f'{source}: no such file or directory')
    files = _storage_files(source)
    for path in files:
        problem = _mcap_problem(path) if path.suffix == '.mcap' else _db3_problem(path)
        if problem:
            raise RecoveryError(f'{path}: {problem}; not a bag this tool can recover')
    return files


def _mcap_problem(path: Path) -> str:
    with path.open('rb') as f:
        head = f.read(len(MCAP_MAGIC) + 9)
        if len(head) < len(MCAP_MAGIC) + 9:
            return f'{len(head)} bytes, too short for an MCAP file'
        if head[:len(MCAP_MAGIC)] != MCAP_MAGIC:
            return 'no MCAP magic at its start'
        length = struct.unpack('<Q', head[len(MCAP_MAGIC) + 1:])[0]
        if head[len(MCAP_MAGIC)] != 0x01 or length > 1 << 20 \
                or len(head) + length > path.stat().st_size:
            return 'its MCAP header record is damaged'
    return ''


def _db3_problem(path: Path) -> str:
    with path.open('rb') as f:
        head = f.read(100)
    if len(head) < 100 or head[:16] != SQLITE_MAGIC:
        return 'not a SQLite3 database (no SQLite header)'
    try:
        conn = sqlite3.connect(f'file:{path}?mode=ro&immutable=1', uri=True)
        try:
            query = "SELECT name FROM sqlite_master WHERE type = 'table'"  # noqa: Q000
            names = {r[0] for r in conn.execute(query)}
        finally:
            conn.close()
    except sqlite3.Error as exc:
        return f'a damaged SQLite3 database ({exc})'
    if not {'messages', 'topics'} <= names:
        return "a SQLite3 database without rosbag2's messages and topics tables"
    return ''


def recover_bag(source, out=None) -> RecoveryReport:
    """
    Rebuild a readable bag from ``source`` (folder, .mcap or .db3) into ``out``.

    ``out`` (default: ``default_output``) follows the io/outputs.py rule (new,
    empty, or an earlier recovered bag); the bag is built beside it and moved
    there only when complete.  Raises RecoveryError when the source is no bag
    or nothing is readable (code 2), or when the output cannot be written (code 1).
    """
    source = Path(source)
    files = check_source(source)
    out = Path(out) if out is not None else default_output(source)
    try:
        stage = StagedOutput(out, clean=True)
    except OutputError as exc:
        raise RecoveryError(f'cannot write {out}: {exc}', 1) from None
    try:
        with stage:
            staged = stage.bag_path()
            if files[0].suffix == '.mcap':
                report = _recover_mcap(source, files, staged)
            else:
                report = _recover_sqlite3(source, files, staged)
            report.output = out
            stage.commit()
            fsync_path(out.parent)
            return report
    except (OSError, OutputError, WriterError, BagWriteError) as exc:
        raise RecoveryError(f'cannot write {out}: {exc}', 1) from exc


# --- MCAP --------------------------------------------------------------------------
MCAP_CHUNK = 0x06
MCAP_MESSAGE_INDEX = 0x07
MCAP_COMPRESSIONS = (b'', b'zstd', b'lz4')
MCAP_INNER_RECORDS = (0x03, 0x04, 0x05)
"""Schema, channel, message: what a chunk holds."""


def _chunk_problem(buf, pos: int, length: int) -> Optional[str]:
    """Why the chunk record at ``pos`` is damaged (its fields disagree, CRC), or None."""
    body, end = pos + 9, pos + 9 + length
    if length < 40:
        return 'too short for a chunk'
    start_ns, end_ns, size, crc, clen = struct.unpack_from('<QQQII', buf, body)
    if clen > 8 or body + 32 + clen + 8 > end:
        return 'bad compression field'
    compression = bytes(buf[body + 32:body + 32 + clen])
    if compression not in MCAP_COMPRESSIONS:
        return f'unknown compression {compression[:8]!r}'
    (rlen,) = struct.unpack_from('<Q', buf, body + 32 + clen)
    if body + 40 + clen + rlen != end:
        return 'its length fields disagree'
    if start_ns > end_ns:
        return 'its time range is reversed'
    records = bytes(buf[body + 40 + clen:end])
    if not compression:
        if size != rlen:
            return 'its sizes disagree'
        raw = records
    else:
        from rosbags.rosbag2.storage_mcap import decompress
        try:
            raw = decompress(records, compression.decode(), size, 0)
        except Exception as exc:  # noqa: B902 - lz4/zstd raise their own types
            return f'does not decompress ({type(exc).__name__})'
    if crc and zlib.crc32(raw) != crc:
        return 'CRC mismatch'
    inner = 0
    while inner < len(raw):          # the records inside must tile it exactly
        if len(raw) - inner < 9 or raw[inner] not in MCAP_INNER_RECORDS:
            return f'a damaged record inside at byte {inner}'
        inner += 9 + struct.unpack_from('<Q', raw, inner + 1)[0]
    if inner != len(raw):
        return 'its last record overruns it'
    return None


def _record_problem(buf, pos: int, size: int) -> Optional[str]:
    """Why the top-level record at ``pos`` is not intact, or None."""
    if size - pos < 9:
        return 'incomplete'
    op, length = buf[pos], struct.unpack_from('<Q', buf, pos + 1)[0]
    if op not in MCAP_OPCODES:
        return f'no valid record (opcode {op:#04x})'
    if pos + 9 + length > size:
        return 'incomplete'
    if op == MCAP_CHUNK:
        return _chunk_problem(buf, pos, length)
    if op == MCAP_MESSAGE_INDEX:
        if length < 6:
            return 'bad message index'
        (alen,) = struct.unpack_from('<I', buf, pos + 11)
        if 6 + alen != length or alen % 16:
            return 'bad message index'
    return None


def _resync(buf, pos: int, size: int) -> Optional[int]:
    """Offset of the next intact chunk, else of a plausible data end, at or after ``pos``."""
    p = buf.find(bytes([MCAP_CHUNK]), pos)
    while p >= 0:
        if _record_problem(buf, p, size) is None:
            return p
        p = buf.find(bytes([MCAP_CHUNK]), p + 1)
    # no intact chunk after the damage: the data end record (4 bytes of CRC), if what
    # follows it is the summary's first record or the end of the file
    p = buf.find(b'\x0f\x04\x00\x00\x00\x00\x00\x00\x00', pos)
    while p >= 0:
        after = p + 13
        if after == size or (after + 9 <= size and buf[after] in MCAP_OPCODES
                             and _record_problem(buf, after, size) is None):
            return p
        p = buf.find(b'\x0f\x04\x00\x00\x00\x00\x00\x00\x00', p + 1)
    return None


def _index_counts(buf, begin: int, end: int) -> Dict[int, int]:
    """Messages per channel id that the intact message index records in [begin, end) list."""
    counts: Dict[int, int] = {}
    pos = buf.find(bytes([MCAP_MESSAGE_INDEX]), begin)
    while 0 <= pos < end:
        if _record_problem(buf, pos, end) is None:
            (channel,) = struct.unpack_from('<H', buf, pos + 9)
            (alen,) = struct.unpack_from('<I', buf, pos + 11)
            counts[channel] = counts.get(channel, 0) + alen // 16
            pos += 9 + struct.unpack_from('<Q', buf, pos + 1)[0]
            continue
        pos = buf.find(bytes([MCAP_MESSAGE_INDEX]), pos + 1)
    return counts


def _scan(buf, size: int, start: int,
          dropped: List[str]) -> Tuple[List[tuple], List[tuple], Optional[int]]:
    """
    Intact top-level records (opcode, begin, end), damaged spans (begin, end), section end.

    The section end is the offset of the data end record (None: not reached).

    A damaged record (a length that overruns or disagrees with the chunk's own
    fields, a CRC mismatch, an unknown opcode) is skipped and the scan goes on
    at the next intact chunk; what follows the last one is the crash's tail.
    """
    records, damaged = [], []
    pos = start
    while pos < size:
        if size - pos >= 9 and buf[pos] in MCAP_SECTION_END:
            return records, damaged, pos
        problem = _record_problem(buf, pos, size)
        if problem is None:
            end = pos + 9 + struct.unpack_from('<Q', buf, pos + 1)[0]
            records.append((buf[pos], pos, end))
            pos = end
            continue
        nxt = _resync(buf, pos + 1, size)
        if nxt is None:
            kind = 'chunk' if buf[pos] == MCAP_CHUNK else 'record'
            dropped.append(f'{size - pos} trailing bytes at offset {pos} ('
                           + (f'an incomplete {kind}: the last messages before the crash)'
                              if problem == 'incomplete' else f'{problem})'))
            damaged.append((pos, size))
            break
        dropped.append(f'{nxt - pos} bytes at offset {pos} (a damaged '
                       f'{"chunk" if buf[pos] == MCAP_CHUNK else "record"}: {problem}); '
                       f'resumed at the next intact chunk')
        damaged.append((pos, nxt))
        pos = nxt
    return records, damaged, None


def _definitions(buf, size: int, damaged: List[tuple], section_end: Optional[int]) -> List[tuple]:
    """
    (begin, end) of schema and channel records outside the intact chunks.

    Those of the summary section (a closed file) and those still readable
    inside a damaged uncompressed chunk: the messages of intact chunks need
    the definitions, which a writer puts only in the chunk of a channel's
    first message.  Only definitions are taken from a damaged chunk.
    """
    spans: List[tuple] = []
    footer = size - len(MCAP_MAGIC) - 29
    if section_end is not None and footer > section_end and buf[footer] == 0x02:
        start = section_end + 9 + struct.unpack_from('<Q', buf, section_end + 1)[0]
        _definition_spans(buf, start, footer, MCAP_OPCODES, spans)
    for begin, end in damaged:
        if buf[begin] != MCAP_CHUNK or end - begin < 49:
            continue
        if struct.unpack_from('<I', buf, begin + 9 + 28)[0]:
            continue            # compressed: nothing to read without its exact length
        _definition_spans(buf, begin + 9 + 40, end, MCAP_INNER_RECORDS, spans)
    return spans


def _definition_spans(buf, pos: int, end: int, opcodes, spans: List[tuple]) -> None:
    """Walk the records in [pos, end) while their opcodes are ``opcodes``; keep 0x03, 0x04."""
    while pos + 9 <= end and buf[pos] in opcodes:
        rec_end = pos + 9 + struct.unpack_from('<Q', buf, pos + 1)[0]
        if rec_end > end:
            return
        if buf[pos] in (0x03, 0x04):
            spans.append((pos, rec_end))
        pos = rec_end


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
    hashes, counts = _source_metadata(source)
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
        raise RecoveryError(f'{source}: no readable MCAP file ('
                            + '; '.join(report.dropped) + ')')
    for conn in writer.connections:
        report.topics[conn.topic] = report.topics.get(conn.topic, 0) + writer.counts[conn.id]
    if writer.min_timestamp <= writer.max_timestamp:
        report.start_ns, report.end_ns = writer.min_timestamp, writer.max_timestamp
    report.expect(counts)
    return report


def _copy_mcap(path: Path, writer: DurableWriter, conns_out: Dict[tuple, object],
               hashes: Dict[tuple, str], report: RecoveryReport) -> bool:
    """Copy the messages of every intact chunk of one MCAP file; False if unreadable."""
    size = path.stat().st_size
    with path.open('rb') as f:
        if size < len(MCAP_MAGIC) + 9 or f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            report.dropped.append(f'{path.name}: not an MCAP file (no magic)')
            return False
        head = f.read(9)
        header_length = struct.unpack('<Q', head[1:])[0]
        if head[0] != 0x01 or len(MCAP_MAGIC) + 9 + header_length > size \
                or header_length > 1 << 20:
            report.dropped.append(f'{path.name}: no intact MCAP header record')
            return False
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            dropped: List[str] = []
            records, damaged, section_end = _scan(buf, size, len(MCAP_MAGIC) + 9
                                                  + header_length, dropped)
            report.dropped += [f'{path.name}: {d}' for d in dropped]
            reader = McapReader(path)
            reader.bio = f
            for begin, end in _definitions(buf, size, damaged, section_end):
                reader.data_start, reader.data_end = begin, end
                try:
                    reader.meta_scan()
                except (ReaderError, ValueError, KeyError, struct.error):
                    continue
            lost_index: Dict[int, int] = {}
            for begin, end in damaged:
                for channel, n in _index_counts(buf, begin, end).items():
                    lost_index[channel] = lost_index.get(channel, 0) + n
            failed_end = None
            for op, begin, end in records:
                if op == MCAP_MESSAGE_INDEX and failed_end == begin:
                    for channel, n in _index_counts(buf, begin, end).items():
                        lost_index[channel] = lost_index.get(channel, 0) + n
                    failed_end = end
                    continue
                if op not in MCAP_DATA_RECORDS:
                    continue
                reader.data_start, reader.data_end = begin, end
                try:
                    reader.meta_scan()      # schemas and channels of this record
                    messages = list(reader.messages_scan(reader.connections))
                except (ReaderError, ValueError, KeyError, struct.error) as exc:
                    report.dropped.append(f'{path.name}: record at offset {begin} '
                                          f'({end - begin} bytes) does not decode: {exc}')
                    failed_end = end
                    continue
                failed_end = None
                _write_messages(reader, messages, writer, conns_out, hashes)
            for channel, n in lost_index.items():
                known = reader.channels.get(channel)
                topic = known.topic if known is not None else f'(channel {channel})'
                report.lost[topic] = report.lost.get(topic, 0) + n
    return True


def _write_messages(reader: McapReader, messages, writer: DurableWriter,
                    conns_out: Dict[tuple, object], hashes: Dict[tuple, str]) -> None:
    """Write decoded messages, adding every channel of the reader on the way."""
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
        check = f'{exc}'
    for side in ('-journal', '-wal', '-shm'):     # what SQLite left of our copy: stale
        copy.with_name(copy.name + side).unlink(missing_ok=True)
    if check != 'ok':
        report.dropped.append(f'{db.name}: SQLite reports damage ({check.splitlines()[0]}); '
                              'every readable row copied into a new database')
        damaged = copy.with_name(copy.name + '.damaged')
        copy.rename(damaged)
        try:
            lost = _salvage_sqlite3(damaged, copy)
        except sqlite3.DatabaseError as exc:
            raise RecoveryError(f'{db}: not a readable SQLite3 database ({exc})') from exc
        damaged.unlink()
        if lost:
            report.dropped.append(f'{db.name}: {lost} message rows unreadable')
    reader = Sqlite3Reader(copy)
    try:
        reader.open()
    except ReaderError as exc:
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
    report.expect(_source_metadata(source)[1])
    return report


SALVAGE_BLOCK = 256
"""Rows read per query while salvaging; a block that fails is read row by row."""


def _salvage_sqlite3(damaged: Path, clean: Path) -> int:
    """
    Copy every readable row of a damaged database into a new one (same schema).

    Tables are read by rowid in blocks; a block whose pages are damaged is
    read row by row, and the rows SQLite cannot read are skipped.  Returns
    the number of unreadable ``messages`` rows.
    """
    src = sqlite3.connect(f'file:{damaged}?mode=ro', uri=True)
    dst = sqlite3.connect(clean)
    lost = 0
    try:
        query = ('SELECT type, name, sql FROM sqlite_master WHERE sql IS NOT NULL '
                 "AND name NOT LIKE 'sqlite_%'")  # noqa: Q000
        schema = src.execute(query).fetchall()
        for kind, _, sql in schema:
            if kind == 'table':
                dst.execute(sql)
        for kind, name, _ in schema:
            if kind == 'table':
                n = _salvage_table(src, dst, name)
                lost += n if name == 'messages' else 0
        for kind, _, sql in schema:
            if kind == 'index':
                dst.execute(sql)
        dst.commit()
    finally:
        src.close()
        dst.close()
    return lost


def _salvage_table(src, dst, name: str) -> int:
    """Copy the readable rows of one table (by rowid); returns the unreadable ones."""
    quoted = '"' + name.replace('"', '""') + '"'
    width = len(src.execute(f'PRAGMA table_info({quoted})').fetchall())
    select = f'SELECT rowid, * FROM {quoted} WHERE rowid BETWEEN ? AND ?'
    try:
        last = src.execute(f'SELECT max(rowid) FROM {quoted}').fetchone()[0]
    except sqlite3.DatabaseError:
        last = None
    lost, block, empty = 0, 0, 0
    while last is None and empty < 64 or last is not None and block * SALVAGE_BLOCK <= last:
        lo, hi = block * SALVAGE_BLOCK, (block + 1) * SALVAGE_BLOCK - 1
        block += 1
        try:
            rows = src.execute(select, (lo, hi)).fetchall()
        except sqlite3.DatabaseError:
            rows = []
            for rowid in range(lo, hi + 1):
                try:        # a point lookup: a range would step into the next page
                    rows += src.execute(f'SELECT rowid, * FROM {quoted} WHERE rowid = ?',
                                        (rowid,)).fetchall()
                except sqlite3.DatabaseError:
                    lost += 1
        empty = 0 if rows else empty + 1
        dst.executemany(f'INSERT INTO {quoted} VALUES ({", ".join("?" * width)})',
                        [row[1:] for row in rows])
    return lost


def needs_recovery(source) -> Optional[str]:
    """
    Why ``source`` needs recovery, or None.

    A recording never closed (io.crash_detection.recovery_reason), or a closed one with
    damage: an MCAP record that is not intact, or a database SQLite's
    quick_check finds fault with.  Reads every storage file once.
    """
    reason = recovery_reason(source)
    if reason:
        return reason
    for path in _storage_files(Path(source)):
        if path.suffix == '.mcap':
            reason = _mcap_damage(path)
        else:
            try:
                conn = sqlite3.connect(f'file:{path}?mode=ro&immutable=1', uri=True)
                try:
                    check = conn.execute('PRAGMA quick_check').fetchone()[0]
                finally:
                    conn.close()
            except sqlite3.DatabaseError as exc:
                check = str(exc)
            reason = '' if check == 'ok' else f'{path.name} is damaged: {check.splitlines()[0]}'
        if reason:
            return reason
    return None


def _mcap_damage(path: Path) -> str:
    """'' when every record of an MCAP file's data section is intact, else where not."""
    size = path.stat().st_size
    with path.open('rb') as f:
        head = f.read(len(MCAP_MAGIC) + 9)
        start = len(head) + struct.unpack('<Q', head[len(MCAP_MAGIC) + 1:])[0]
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            dropped: List[str] = []
            _scan(buf, size, start, dropped)
    return f'{path.name}: {dropped[0]}' if dropped else ''
