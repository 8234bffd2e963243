"""The crash-safe bag writer and recovery, ROS-free: crashes simulated by copying files."""

from pathlib import Path
import shutil

from mrac_altitude.io.bag_writer import DurableWriter, RECORDING_MARK
from mrac_altitude.io.bags import BagNeedsRecovery, BagReadError, summarise
from mrac_altitude.io.crash_detection import recovery_reason
from mrac_altitude.io.flight import load_flight
from mrac_altitude.io.recovery import recover_bag, RecoveryError
from mrac_altitude.tools import recover
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_typestore, Stores
import yaml

TS = get_typestore(Stores.ROS2_JAZZY)
PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
STATE = 'nav_msgs/msg/Odometry'
FLOAT = 'std_msgs/msg/Float64'


def state(k: int) -> bytes:
    """Serialize the Odometry of sample k (stamp 1 s + k ms, altitude k mm)."""
    g = TS.types
    v3 = g['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    header = g['std_msgs/msg/Header'](
        stamp=g['builtin_interfaces/msg/Time'](sec=1, nanosec=k * 1_000_000), frame_id='odom')
    pose = g['geometry_msgs/msg/Pose'](
        position=g['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.001 * k),
        orientation=g['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    msg = g[STATE](
        header=header, child_frame_id='base_link',
        pose=g['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
        twist=g['geometry_msgs/msg/TwistWithCovariance'](
            twist=g['geometry_msgs/msg/Twist'](linear=v3, angular=v3), covariance=np.zeros(36)))
    return TS.serialize_cdr(msg, STATE)


def number(x: float) -> bytes:
    """Serialize a Float64."""
    return TS.serialize_cdr(TS.types[FLOAT](data=x), FLOAT)


def record(path: Path, storage: str, syncs: int, per_sync: int = 50, tail: int = 7,
           crash: bool = True) -> Path:
    """Write ``syncs`` synced batches and an unsynced tail; copy the folder as a crash would."""
    w = DurableWriter(path, storage_plugin=PLUGINS[storage])
    w.open()
    a = w.add_connection('/state', STATE, typestore=TS)
    b = w.add_connection('/plant/mass', FLOAT, typestore=TS)
    w.add_connection('/silent', FLOAT, typestore=TS)
    k = 0
    for _ in range(syncs):
        for _ in range(per_sync):
            w.write(a, 10_000 + k, state(k))
            w.write(b, 10_000 + k, number(1.5))
            k += 1
        assert w.sync()
    assert not w.sync()                 # nothing new
    for _ in range(tail):
        w.write(a, 10_000 + k, state(k))
        k += 1
    crashed = path.with_name(path.name + '_crashed')
    if crash:
        w._syncer.drain()               # the background fsync/metadata of the last sync done
        shutil.copytree(path, crashed)
    w.close()
    return crashed


def read(bag: Path) -> dict:
    """Topic -> [(bag time, raw)] of a bag."""
    out = {}
    with AnyReader([bag], default_typestore=TS) as reader:
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, bytes(raw)))
    return out


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_metadata_refreshed_at_each_sync_equals_rosbags_own(tmp_path, storage):
    w = DurableWriter(tmp_path / 'bag', storage_plugin=PLUGINS[storage])
    w.open()
    first = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    info = first['rosbag2_bagfile_information']
    assert info['message_count'] == 0 and info['custom_data'] == {RECORDING_MARK: 'true'}
    c = w.add_connection('/state', STATE, typestore=TS)
    for k in range(30):
        w.write(c, 100 + k, state(k))
    w.sync()
    w._syncer.drain()
    synced = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    w._syncer = None
    w.close()
    final = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert synced['rosbag2_bagfile_information'].pop('custom_data') == {RECORDING_MARK: 'true'}
    assert final['rosbag2_bagfile_information'].pop('custom_data') is None
    assert synced == final              # the same document rosbags' close writes
    # and the same as a bag written by rosbags' own Writer
    ref = Writer(tmp_path / 'ref', version=9, storage_plugin=PLUGINS[storage])
    ref.open()
    rc = ref.add_connection('/state', STATE, typestore=TS)
    for k in range(30):
        ref.write(rc, 100 + k, state(k))
    ref.close()
    theirs = yaml.safe_load((tmp_path / 'ref' / 'metadata.yaml').read_text())
    for doc in (final, theirs):
        doc['rosbag2_bagfile_information'].pop('custom_data', None)
        for key in ('relative_file_paths', 'files'):
            doc['rosbag2_bagfile_information'].pop(key)
    assert final == theirs
    assert recovery_reason(tmp_path / 'bag') is None


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_crashed_bag_is_flagged_and_recovers_every_synced_message(tmp_path, storage):
    crashed = record(tmp_path / 'bag', storage, syncs=4)
    assert recovery_reason(crashed) in ('bag.mcap has no MCAP footer',
                                        'metadata.yaml marks the recording as still in progress')
    with pytest.raises(BagNeedsRecovery, match='recover'):
        load_flight(crashed)
    assert summarise(crashed).needs_recovery
    before = {p.name: p.read_bytes() for p in crashed.iterdir()}
    report = recover_bag(crashed)
    assert {p.name: p.read_bytes() for p in crashed.iterdir()} == before     # untouched
    assert report.output == tmp_path / 'bag_crashed_recovered'
    assert recovery_reason(report.output) is None
    got = read(report.output)
    # every synced message (4 x 50 per topic), maybe the unsynced tail (SQLite: committed
    # only at the next sync, so not), in order and byte for byte
    assert [raw for _, raw in got['/state'][:200]] == [state(k) for k in range(200)]
    assert len(got['/state']) in (200, 207) and len(got['/plant/mass']) == 200
    assert got['/silent'] == []         # a topic without messages keeps its connection
    assert report.topics['/state'] == len(got['/state']) and report.start_ns == 10_000
    assert 'recovered' in report.text() and '/state' in report.text()
    meta = yaml.safe_load((report.output / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] == report.messages
    (report.output / 'notes.txt').write_text('mine')     # no longer only our output
    with pytest.raises(RecoveryError, match='notes.txt'):
        recover_bag(crashed, report.output)
    assert (report.output / 'notes.txt').read_text() == 'mine'


def test_mcap_truncated_anywhere_keeps_the_complete_chunks(tmp_path):
    record(tmp_path / 'bag', 'mcap', syncs=5, crash=False)
    data = (tmp_path / 'bag' / 'bag.mcap').read_bytes()
    kept = []
    for i, cut in enumerate(range(0, len(data), len(data) // 30)):
        d = tmp_path / f'cut{i}'
        d.mkdir()
        (d / 'x.mcap').write_bytes(data[:cut])
        try:
            kept.append(recover_bag(d).topics.get('/state', 0))
        except RecoveryError as exc:
            assert cut < 100 and exc.code == 2
            kept.append(0)
    assert kept == sorted(kept)                     # the longer the file, the more kept
    assert set(kept) <= {0, 50, 100, 150, 200, 250, 257}    # whole chunks only
    assert kept[-1] >= 250


def test_recover_command_exit_codes(tmp_path, capsys):
    crashed = record(tmp_path / 'bag', 'mcap', syncs=2)
    assert recover.main([str(tmp_path / 'bag')]) == 0          # closed cleanly: nothing to do
    assert 'nothing to recover' in capsys.readouterr().out
    assert recover.main([str(crashed), '--out', str(tmp_path / 'fixed')]) == 0
    out = capsys.readouterr().out
    assert 'recovered 200 messages' in out and 'fixed' in out
    (tmp_path / 'fixed' / 'notes.txt').write_text('mine')
    assert recover.main([str(crashed), '--out', str(tmp_path / 'fixed')]) == 1
    assert 'notes.txt' in capsys.readouterr().err
    assert recover.main([str(tmp_path / 'nothing')]) == 2
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    assert recover.main([str(crashed), '--out', str(blocker / 'sub')]) == 1
    err = capsys.readouterr().err
    assert 'cannot write' in err and 'Traceback' not in err
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk.mcap').write_bytes(b'not an mcap file at all')
    assert recover.main([str(tmp_path / 'junk')]) == 2


def test_progress_callback_errors_are_not_read_errors(tmp_path):
    w = Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    c = w.add_connection('/state', STATE, typestore=TS)
    for k in range(5):
        w.write(c, 100 + k, state(k))
    w.close()

    def broken(done, total):
        raise ZeroDivisionError('a bug in the caller')

    with pytest.raises(ZeroDivisionError):
        load_flight(tmp_path / 'bag', progress=broken)
    assert len(load_flight(tmp_path / 'bag')['t']) == 5
    # a broken storage file still reads as "cannot read", with rosbags' cause
    (tmp_path / 'bad.db3').write_bytes(b'\0' * 200)
    with pytest.raises(BagReadError, match='cannot read the bag: bad.db3: ReaderError'):
        load_flight(tmp_path / 'bad.db3')
