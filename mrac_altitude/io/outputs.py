"""
The one rule for output paths: no command destroys a file it did not create.

* An output **directory** (demo --out, analyze --out) is used when it does not
  exist, is empty, or holds only this package's earlier output: every entry is
  listed in its marker file ``MARKER``, which the tools write before anything
  else.  Anything else is refused.  Only entries listed in the marker are ever
  replaced or removed.
* An output **file** (simulate --csv, --plot) must not exist, unless the user
  says ``--force``; a directory or a path under a file is always refused.
* The recorder records into a new path or an empty directory; anything else
  is refused (rosbag2's own rule, and this one).

Check first (``check_output_dir``, ``check_output_file``), write only after
every other check of the command has passed.  A command's output appears
whole or not at all: ``StagedOutput`` builds a directory in a hidden sibling
(``.NAME.partial-XXXX``) and moves it into place only when complete, and
``staged_file`` does the same for one file; after a failure the sibling is
removed (after a SIGKILL it is left, hidden, for the user to delete).
"""

import contextlib
import json
import os
from pathlib import Path
import shutil
import tempfile
from typing import Iterable, Iterator, List, Optional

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


def check_bag_output(path: Path) -> None:
    """
    Refuse a bag output that exists; an empty directory is removed (the bag is made there).

    OutputError says why; rosbag2's own rule, and the recorder's.
    """
    path = Path(path)
    if path.is_dir() and not path.is_symlink() and not any(path.iterdir()):
        try:
            path.rmdir()        # an empty directory: the bag is made in its place
        except OSError as exc:
            raise OutputError(f'output {path}: cannot use it ({exc.strerror})') from None
    if path.exists() or path.is_symlink():
        raise OutputError(f'output {path} exists already and is not an empty directory; '
                          'not overwriting it')


def _stage_root(target: Path) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f'.{target.name}.partial-', dir=target.parent))


class StagedOutput:
    """
    An output directory built beside its target and moved into place when complete.

    ``target`` is checked (``check_output_dir``) at construction.  ``path``
    gives the staged directory (created, with its marker) and ``claim`` lists
    entries in it; ``bag_path`` instead gives a not yet existing path named
    like the target (a bag writer creates it; its files are named after it).
    ``commit`` moves the result into ``target``: whole when the target does
    not exist or ``clean`` is set (the earlier output, only ours, is removed),
    else entry by entry over the target's own entries.  Used as a context
    manager, anything not committed is removed on exit.
    """

    def __init__(self, target: Path, clean: bool = False) -> None:
        """Check the target; nothing is written yet."""
        self.target = Path(target)
        self.clean = clean
        check_output_dir(self.target)
        self._root: Optional[Path] = None

    def _new(self) -> Path:
        if self._root is None:
            self._root = _stage_root(self.target)
        return self._root / self.target.name

    def bag_path(self) -> Path:
        """Not yet existing staged path for a writer that creates its own folder."""
        return self._new()

    @property
    def path(self) -> Path:
        """Return the staged output directory (created with an empty marker on first use)."""
        staged = self._new()
        if not staged.exists():
            staged.mkdir()
            _write_marker(staged, [])
        return staged

    def claim(self, *names: str) -> List[Path]:
        """List entries in the staged directory's marker; their staged paths."""
        return claim(self.path, *names)

    def mark_all(self) -> None:
        """List every entry of the staged directory in its marker (a finished bag)."""
        staged = self._new()
        _write_marker(staged, [p.name for p in staged.iterdir() if p.name != MARKER])

    def commit(self) -> Path:
        """Move the staged output into the target (checked again first); returns target."""
        staged = self._new()
        if not (staged / MARKER).exists():
            self.mark_all()
        check_output_dir(self.target)
        target = self.target
        if target.exists() and not any(target.iterdir()):
            target.rmdir()
        if not target.exists():
            os.rename(staged, target)
        elif self.clean:
            old = self._root / '.replaced'
            os.rename(target, old)
            os.rename(staged, target)
        else:
            entries = _listed(staged)
            _write_marker(target, _listed(target) + entries)
            for name in entries:
                dst = target / name
                if dst.is_dir() and not dst.is_symlink():
                    os.rename(dst, self._root / f'.replaced-{name}')
                os.replace(staged / name, dst)
        self.discard()
        return target

    def discard(self) -> None:
        """Remove the staging directory and everything in it (idempotent)."""
        if self._root is not None:
            shutil.rmtree(self._root, ignore_errors=True)
            self._root = None

    def __enter__(self) -> 'StagedOutput':
        """Return self."""
        return self

    def __exit__(self, *exc) -> None:
        """Remove whatever was not committed."""
        self.discard()


@contextlib.contextmanager
def staged_file(path: Path) -> Iterator[Path]:
    """Yield a hidden sibling path to write; it replaces ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.stem}.partial-', suffix=path.suffix,
                               dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)       # as open() would make it, not mkstemp's 0600
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
