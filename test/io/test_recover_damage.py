"""
recover on damaged bags: every intact chunk (MCAP) or page (SQLite3) is kept.

The expected counts come from plain readers written here (``struct`` over
the MCAP records, the SQLite file format's b-tree pages), not from the code
under test.
"""

from pathlib import Path
import shutil
import sqlite3
import struct
import zlib

from mrac_altitude.io.bag_writer import DurableWriter
from mrac_altitude.io.recovery import recover_bag, RecoveryError
from mrac_altitude.tools import recover
import pytest
from test_bag_writer_recovery import FLOAT, number, PLUGINS, read, record, TS

REAL = Path('/work/shared/realbags')
MAGIC = b'\x89MCAP0\r\n'


# --- a plain MCAP reader -----------------------------------------------------------
def mcap_chunks(data: bytes) -> list:
    """(offset, messages) of every chunk of an uncompressed MCAP file's data section."""
    pos = len(MAGIC)
    chunks = []
    while pos < len(data):
        op, length = data[pos], struct.unpack_from('<Q', data, pos + 1)[0]
        if op in (0x02, 0x0F):
            break
        if op == 0x06:
            clen = struct.unpack_from('<I', data, pos + 9 + 28)[0]
            inner = pos + 9 + 32 + clen + 8
            end, messages = pos + 9 + length, 0
            while inner < end:
                messages += data[inner] == 0x05
                inner += 9 + struct.unpack_from('<Q', data, inner + 1)[0]
            chunks.append((pos, messages))
        pos += 9 + length
    return chunks


def with_crcs(data: bytes) -> bytes:
    """Return the MCAP file with every chunk's CRC filled in (rosbags writes 0: none)."""
    out = bytearray(data)
    for pos, _ in mcap_chunks(data):
        length = struct.unpack_from('<Q', data, pos + 1)[0]
        clen = struct.unpack_from('<I', data, pos + 9 + 28)[0]
        records = data[pos + 9 + 32 + clen + 8:pos + 9 + length]
        struct.pack_into('<I', out, pos + 9 + 24, zlib.crc32(records))
    return bytes(out)


def damage_mcap(data: bytes, pos: int, where: str) -> bytes:
    """Damage the chunk at ``pos``: its length field, its CRC or a byte of its payload."""
    out = bytearray(data)
    if where == 'length':
        length = struct.unpack_from('<Q', data, pos + 1)[0]
        struct.pack_into('<Q', out, pos + 1, length + 4321)
    elif where == 'length_huge':
        struct.pack_into('<Q', out, pos + 1, 2 ** 62)
    elif where == 'crc':
        out[pos + 9 + 24] ^= 0xFF
    elif where == 'payload':
        length = struct.unpack_from('<Q', data, pos + 1)[0]
        out[pos + 9 + length // 2] ^= 0x5A
    else:
        raise ValueError(where)
    return bytes(out)


@pytest.fixture(scope='module')
def mcap_bag(tmp_path_factory) -> Path:
    """Write a closed MCAP bag of 6 chunks of 100 messages and a tail chunk, with CRCs."""
    root = tmp_path_factory.mktemp('mcap')
    record(root / 'bag', 'mcap', syncs=6, crash=False)
    path = root / 'bag' / 'bag.mcap'
    path.write_bytes(with_crcs(path.read_bytes()))
    return root / 'bag'


@pytest.mark.parametrize('where', ['length', 'length_huge', 'crc', 'payload'])
@pytest.mark.parametrize('which', [0, 3, -1])
def test_one_damaged_mcap_chunk_loses_only_its_messages(mcap_bag, tmp_path, where, which):
    data = (mcap_bag / 'bag.mcap').read_bytes()
    chunks = mcap_chunks(data)
    assert len(chunks) == 7 and sum(n for _, n in chunks) == 607
    pos, lost = chunks[which]
    bad = tmp_path / 'bad'
    shutil.copytree(mcap_bag, bad)
    (bad / 'bag.mcap').write_bytes(damage_mcap(data, pos, where))
    report = recover_bag(bad, tmp_path / 'out')
    assert report.messages == 607 - lost, report.text()
    assert sum(report.lost.values()) == lost, report.text()
    got = read(tmp_path / 'out')
    assert sum(len(v) for v in got.values()) == 607 - lost
    assert f'lost {lost} messages' in report.text()


def test_recover_finds_the_damaged_chunk_of_a_closed_bag(mcap_bag, tmp_path, capsys):
    data = (mcap_bag / 'bag.mcap').read_bytes()
    pos, lost = mcap_chunks(data)[2]
    bad = tmp_path / 'bad'
    shutil.copytree(mcap_bag, bad)
    (bad / 'bag.mcap').write_bytes(damage_mcap(data, pos, 'length'))
    assert recover.main([str(bad), '--out', str(tmp_path / 'o')]) == 0
    out = capsys.readouterr().out
    assert 'damaged chunk' in out and f'recovered {607 - lost} messages' in out


def test_an_unclosed_mcap_with_a_damaged_chunk_keeps_the_others(tmp_path):
    crashed = record(tmp_path / 'bag', 'mcap', syncs=5)
    path = next(crashed.glob('*.mcap'))
    data = with_crcs(path.read_bytes())
    chunks = mcap_chunks(data)
    pos, lost = chunks[1]
    path.write_bytes(damage_mcap(data, pos, 'length'))
    report = recover_bag(crashed, tmp_path / 'out')
    assert report.messages == sum(n for _, n in chunks) - lost


# --- SQLite3: a plain b-tree page reader --------------------------------------------
def leaf_pages(db: Path, table: str = 'messages') -> list:
    """(page number, cells) of the table's b-tree leaf pages, read with struct."""
    with sqlite3.connect(db) as conn:
        root = conn.execute('SELECT rootpage FROM sqlite_master WHERE name = ?',
                            (table,)).fetchone()[0]
    data = db.read_bytes()
    size = struct.unpack_from('>H', data, 16)[0]
    size = 65536 if size == 1 else size
    leaves, todo = [], [root]
    while todo:
        page = todo.pop()
        base = (page - 1) * size
        head = base + (100 if page == 1 else 0)
        kind, cells = data[head], struct.unpack_from('>H', data, head + 3)[0]
        if kind == 0x0D:
            leaves.append((page, cells))
        elif kind == 0x05:
            todo.append(struct.unpack_from('>I', data, head + 8)[0])
            for i in range(cells):
                ptr = struct.unpack_from('>H', data, head + 12 + 2 * i)[0]
                todo.append(struct.unpack_from('>I', data, base + ptr)[0])
        else:
            raise AssertionError(f'page {page}: type {kind:#x}')
    return sorted(leaves)


def damage_page(db: Path, page: int, where: str) -> None:
    """Damage one b-tree page: its type byte, its cell count or its cell pointers."""
    data = bytearray(db.read_bytes())
    size = struct.unpack_from('>H', data, 16)[0]
    head = (page - 1) * size + (100 if page == 1 else 0)
    if where == 'type':
        data[head] = 0x42
    elif where == 'count':
        struct.pack_into('>H', data, head + 3, 0xFFFF)
    elif where == 'pointers':
        cells = struct.unpack_from('>H', data, head + 3)[0]
        for i in range(cells):
            struct.pack_into('>H', data, head + 8 + 2 * i, 3)
    db.write_bytes(bytes(data))


@pytest.mark.parametrize('where', ['type', 'count', 'pointers'])
def test_one_damaged_sqlite3_page_loses_only_its_rows(tmp_path, where):
    record(tmp_path / 'bag', 'sqlite3', syncs=6, crash=False)
    db = tmp_path / 'bag' / 'bag.db3'
    with sqlite3.connect(db) as conn:
        total = conn.execute('SELECT count(*) FROM messages').fetchone()[0]
    leaves = leaf_pages(db)
    assert len(leaves) > 10 and sum(c for _, c in leaves) == total
    page, lost = leaves[len(leaves) // 2]
    damage_page(db, page, where)
    report = recover_bag(tmp_path / 'bag', tmp_path / 'out')
    assert report.messages == total - lost, report.text()
    assert sum(report.lost.values()) == lost
    assert sum(len(v) for v in read(tmp_path / 'out').values()) == total - lost


@pytest.mark.skipif(not (REAL / 'ros-demo_rosbag').is_dir(),
                    reason='the real bags of /work/shared/realbags are not on this machine')
def test_a_real_sqlite3_bag_with_a_damaged_page(tmp_path):
    bag = tmp_path / 'bag'
    shutil.copytree(REAL / 'ros-demo_rosbag', bag)
    for f in bag.iterdir():
        f.chmod(0o644)
    db = next(bag.glob('*.db3'))
    leaves = leaf_pages(db)
    page, lost = leaves[len(leaves) // 3]
    damage_page(db, page, 'count')
    report = recover_bag(bag, tmp_path / 'out')
    assert report.messages == 645 - lost and report.lost == {'/sensors/imu/data': lost}


REAL_COUNTS = {'ros2_jazzy_tutorial_subset': 2519, 'rosbag2_mcap_cdr_test': 7,
               'rosbag2_sqlite3_cdr_test': 7, 'ros-demo_rosbag': 645,
               'stinger-software_test_bag': 104}


@pytest.mark.parametrize('name', sorted(REAL_COUNTS))
def test_recover_force_keeps_every_message_of_a_real_bag(tmp_path, name):
    if not (REAL / name).is_dir():
        pytest.skip(f'{REAL / name} is not on this machine')
    report = recover_bag(REAL / name, tmp_path / 'out')
    assert report.messages == REAL_COUNTS[name] and not report.lost, report.text()


def test_recovering_again_replaces_only_its_own_output(mcap_bag, tmp_path):
    out = tmp_path / 'out'
    recover_bag(mcap_bag, out)
    recover_bag(mcap_bag, out)          # an earlier recovered bag: replaced
    (out / 'notes.txt').write_text('mine')
    with pytest.raises(RecoveryError, match='notes.txt'):
        recover_bag(mcap_bag, out)
    assert (out / 'notes.txt').read_text() == 'mine'
    assert not [p for p in tmp_path.iterdir() if '.partial' in p.name]


def test_bytes_that_look_like_the_data_end_do_not_stop_the_scan(tmp_path):
    # Bag times 1000 .. 1599 ns: 1039 is 0f 04 00 .. 00, the data end record's opening.
    w = DurableWriter(tmp_path / 'bag', storage_plugin=PLUGINS['mcap'])
    w.open()
    conn = w.add_connection('/plant/mass', FLOAT, typestore=TS)
    for k in range(600):
        w.write(conn, 1000 + k, number(1.5))
        if k % 100 == 99:
            w.sync()
    w.close()
    path = tmp_path / 'bag' / 'bag.mcap'
    data = path.read_bytes()
    assert b'\x0f\x04\x00\x00\x00\x00\x00\x00\x00' in data[:mcap_chunks(data)[1][0]]
    chunks = mcap_chunks(data)
    path.write_bytes(damage_mcap(data, chunks[0][0], 'length'))
    report = recover_bag(tmp_path / 'bag', tmp_path / 'out')
    assert report.messages == 600 - chunks[0][1], report.text()
