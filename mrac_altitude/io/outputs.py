"""
The one rule for output paths: no command destroys a file it did not create.

* An output **directory** (demo --out, analyze --out) is used when it does not
  exist, is empty, or holds only this package's earlier output: every entry is
  listed in its marker file ``MARKER``, which the tools write before anything
  else.  Anything else is refused.  Only entries listed in the marker are ever
  replaced or removed.
* An output **file** (simulate --csv, --plot) must not exist, unless the user
  says ``--force``; a directory or a path under a file is always refused.
* The recorder refuses any existing bag path (rosbag2's own rule).

Check first (``check_output_dir``, ``check_output_file``), write only after
every other check of the command has passed.
"""

import json
import os
from pathlib import Path
import shutil
from typing import Iterable, List

MARKER = '.mrac_altitude-output.json'
"""Marker file of an output directory: the entries this package wrote there."""


class OutputError(ValueError):
    """An output path that cannot be used; the message says why and what to do."""


def _listed(directory: Path) -> List[str]:
    marker = directory / MARKER
    try:
        data = json.loads(marker.read_text(encoding='utf-8'))
        entries = data['entries']
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise OutputError(f'{directory}: its marker {MARKER} is unreadable ({exc}); '
                          'choose a new output directory') from exc
    if not isinstance(entries, list) or not all(isinstance(e, str) for e in entries):
        raise OutputError(f'{directory}: its marker {MARKER} is not one of ours; '
                          'choose a new output directory')
    return entries


def _writable_parent(path: Path) -> None:
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f'{path}: {parent} is not a directory')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f'{path}: {parent} is not writable')


def check_output_dir(directory: Path) -> None:
    """Refuse a directory holding anything this package did not write (OutputError)."""
    directory = Path(directory)
    if not directory.exists():
        _writable_parent(directory)
        return
    if not directory.is_dir():
        raise OutputError(f'{directory}: exists and is not a directory')
    entries = sorted(p.name for p in directory.iterdir())
    if not entries:
        if not os.access(directory, os.W_OK | os.X_OK):
            raise OutputError(f'{directory}: not writable')
        return
    if MARKER not in entries:
        raise OutputError(f'{directory}: exists and holds files this tool did not write '
                          f'({", ".join(entries[:3])}{", ..." if len(entries) > 3 else ""}); '
                          'choose a new or empty directory')
    foreign = [e for e in entries if e != MARKER and e not in _listed(directory)]
    if foreign:
        raise OutputError(f'{directory}: holds files this tool did not write '
                          f'({", ".join(foreign[:3])}); choose a new or empty directory')
    if not os.access(directory, os.W_OK | os.X_OK):
        raise OutputError(f'{directory}: not writable')


def open_output_dir(directory: Path, clean: bool = False) -> Path:
    """
    Create (or reuse) a checked output directory and its marker; returns it.

    ``clean`` removes the earlier output listed in the marker (and only that).
    Call ``check_output_dir`` first.
    """
    directory = Path(directory)
    check_output_dir(directory)
    directory.mkdir(parents=True, exist_ok=True)
    marker = directory / MARKER
    listed = _listed(directory) if marker.exists() else []
    if clean:
        for name in listed:
            target = directory / name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            elif target.exists() or target.is_symlink():
                target.unlink()
        listed = []
    _write_marker(directory, listed)
    return directory


def _write_marker(directory: Path, entries: Iterable[str]) -> None:
    text = json.dumps({'tool': 'mrac_altitude', 'entries': sorted(set(entries))}, indent=1)
    (directory / MARKER).write_text(text + '\n', encoding='utf-8')


def claim(directory: Path, *names: str) -> List[Path]:
    """List entries in an opened output directory's marker before writing them; their paths."""
    directory = Path(directory)
    for name in names:
        if Path(name).name != name or name == MARKER:
            raise OutputError(f'{name!r} is not a plain entry name')
    _write_marker(directory, _listed(directory) + list(names))
    return [directory / n for n in names]


def check_output_file(path: Path, force: bool = False) -> None:
    """Refuse an output file path that exists (unless ``force``), is a directory or unwritable."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f'{path}: is a directory; give a file name')
    if path.exists() or path.is_symlink():
        if not force:
            raise OutputError(f'{path}: exists; refusing to overwrite it (use --force)')
        if not os.access(path, os.W_OK):
            raise OutputError(f'{path}: not writable')
        return
    _writable_parent(path)
