"""
Tell a rosbag2 recording that was never closed (ROS-free).

A recorder killed, or a power cut, leaves an MCAP file without its footer, a
SQLite3 database with a hot journal, or metadata.yaml still marked as recording.
``recovery_reason(path)`` names the case; ``io.recovery`` rebuilds such a bag.
"""

from pathlib import Path
from typing import Optional

import yaml

from .bag_writer import RECORDING_MARK

STORAGE_SUFFIXES = ('.mcap', '.db3')
MCAP_MAGIC = b'\x89MCAP0\r\n'
SQLITE_JOURNAL_MAGIC = bytes.fromhex('d9d505f920a163d7')
"""First bytes of a SQLite rollback journal whose header was synced (a hot one)."""
RECOVER_COMMAND = 'recover'
"""The console script that rebuilds a crashed bag (tools/recover.py)."""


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
