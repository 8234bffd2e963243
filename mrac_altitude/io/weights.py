"""
The augmenter's saved weights What (warm start after a restart): JSON, atomic.

The file holds ``{"format": "mrac_altitude/weights", "version": 1,
"labels": ["g", "z", "w", "u_b", "1"], "weights": [5 floats], "stamp_ns": int}``
(weights of the NED regressor, as on ``augmenter/weights``).  It is written to
a temporary file in the same folder and moved over the old one with
``os.replace``, so a crash mid-write leaves the previous file whole.

A path that holds anything but a readable weights file (a text file, another
JSON, /etc/passwd) is never written over unless the caller says
``overwrite``; a directory or other non-regular file never.
"""

import json
import os
from pathlib import Path
import tempfile
from typing import Optional, Sequence, Tuple

import numpy as np

from ..core.design import REGRESSOR_LABELS
from ..core.units import ns_to_seconds

FORMAT = 'mrac_altitude/weights'
VERSION = 1
MAX_BYTES = 65536
"""Largest file read as a weights file."""


class WeightsFileError(ValueError):
    """A weights file that cannot be used; the text says why."""


def foreign_file(path: Path) -> str:
    """Say why ``path`` holds something other than our weights ('' if new or ours)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return ''
    if not path.is_file():
        return f'{path} is not a regular file'
    try:
        load_weights(path)
    except WeightsFileError as exc:
        return str(exc)
    return ''


def save_weights(path: Path, weights: Sequence[float], stamp_ns: int,
                 overwrite: bool = False) -> Path:
    """
    Write What (5 finite values) and the stamp of its sample atomically to ``path``.

    Refuses (WeightsFileError) to replace a file that is not a readable
    weights file unless ``overwrite``, and anything but a regular file always.
    """
    values = [float(w) for w in weights]
    if len(values) != len(REGRESSOR_LABELS) or not all(np.isfinite(values)):
        raise WeightsFileError(f'refusing to save weights {values!r}: need 5 finite values')
    path = Path(path)
    foreign = foreign_file(path)
    if foreign and (not overwrite or not path.is_file() or path.is_symlink()):
        raise WeightsFileError(f'{foreign}; not replacing it')
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({'format': FORMAT, 'version': VERSION,
                       'labels': list(REGRESSOR_LABELS), 'weights': values,
                       'stamp_ns': int(stamp_ns)})
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        with os.fdopen(fd, 'w') as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def load_weights(path: Path) -> Tuple[np.ndarray, int]:
    """Read (What, stamp_ns) from ``path``; WeightsFileError naming what is wrong."""
    path = Path(path)
    try:
        if not path.is_file():
            raise WeightsFileError(f'{path} is not a regular file' if path.exists()
                                   else f'cannot read {path}: no such file')
        if path.stat().st_size > MAX_BYTES:
            raise WeightsFileError(f'{path} is not a weights file ({path.stat().st_size} '
                                   f'bytes; one is about 200)')
        data = json.loads(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise WeightsFileError(f'cannot read {path}: {exc.strerror or exc}')
    except (ValueError, UnicodeDecodeError) as exc:
        raise WeightsFileError(f'{path} is not JSON: {exc}')
    if not isinstance(data, dict) or data.get('format') != FORMAT:
        raise WeightsFileError(f'{path} is not a {FORMAT} file')
    if data.get('version') != VERSION:
        raise WeightsFileError(f'{path}: version {data.get("version")!r}, expected {VERSION}')
    if data.get('labels') != list(REGRESSOR_LABELS):
        raise WeightsFileError(f'{path}: labels {data.get("labels")!r}, expected '
                               f'{list(REGRESSOR_LABELS)}')
    raw = data.get('weights')
    if (not isinstance(raw, list) or len(raw) != len(REGRESSOR_LABELS)
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw)):
        raise WeightsFileError(f'{path}: weights must be 5 numbers, got {raw!r}')
    weights = np.asarray(raw, dtype=float)
    if not np.all(np.isfinite(weights)):
        raise WeightsFileError(f'{path}: weights not finite: {raw!r}')
    stamp = data.get('stamp_ns', 0)
    if not isinstance(stamp, int) or isinstance(stamp, bool):
        raise WeightsFileError(f'{path}: stamp_ns must be an integer, got {stamp!r}')
    return weights, stamp


def warm_weights(path: str, overwrite: bool, log) -> Tuple[Optional[np.ndarray], str]:
    """
    Weights of a weights_file to warm-start from, and why it must not be saved to.

    Returns (weights or None, refusal): None when there is no file (cold start)
    or it does not load as weights; then the refusal is the reason, unless
    ``overwrite`` lets a regular file be replaced at the first save ('' refusal).
    Each case is logged.
    """
    if not path:
        return None, ''
    if not os.path.exists(path):
        log.info(f'no weights file {path} yet: cold start')
        return None, ''
    try:
        weights, stamp_ns = load_weights(path)
    except (WeightsFileError, ValueError) as exc:
        if overwrite and os.path.isfile(path) and not os.path.islink(path):
            log.warn(f'weights file ignored: {exc}; it will be replaced at the first save '
                     '(weights_overwrite is true)')
            return None, ''
        log.warn(f'weights file ignored: {exc}; it is left untouched and the weights are not '
                 'saved (give a new weights_file, or weights_overwrite:=true to replace it)')
        return None, str(exc)
    log.info(f'warm start from {path} (saved at stamp {ns_to_seconds(stamp_ns):.3f} s): '
             f'{list(weights)}')
    return weights, ''
