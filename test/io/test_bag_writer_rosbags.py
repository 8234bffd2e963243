"""The crash-safe writer relies on rosbags internals: only tested rosbags releases pass."""

from importlib.metadata import version
import inspect

from mrac_altitude.io.bag_writer import TESTED_ROSBAGS
from rosbags.rosbag2 import metadata, storage_mcap, storage_sqlite3


def test_the_installed_rosbags_is_a_release_the_writer_was_tested_with():
    installed = version('rosbags')
    assert installed in TESTED_ROSBAGS, (
        f'rosbags {installed} is installed, but mrac_altitude.io.bag_writer was tested only '
        f'with {", ".join(TESTED_ROSBAGS)}: it subclasses rosbags internals that a minor '
        'release can change. Run test/io/test_bag_writer_recovery.py and '
        'test/test_recorder_crash.py with it, then add it to TESTED_ROSBAGS.')


def test_the_internals_the_writer_uses_are_there():
    for owner, name in ((storage_mcap, 'McapWriter'), (storage_mcap, 'PendingChunk'),
                        (storage_sqlite3, 'Sqlite3Writer'), (metadata, 'dump_qos_v8'),
                        (metadata, 'dump_qos_v9')):
        assert hasattr(owner, name), f'rosbags has no {owner.__name__}.{name} any more'
    assert 'close_chunk' in dict(inspect.getmembers(storage_mcap.McapWriter)), \
        'rosbags McapWriter has no close_chunk any more'
