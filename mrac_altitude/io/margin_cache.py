"""
Cache of computed delay margins (s), so a (re)started augmenter has its margin at once.

The margin of the sampled loop takes seconds to compute (core.margins); it
depends only on the design, Gamma, the robust configuration and the rate, so
it is kept in ``$XDG_CACHE_HOME/mrac_altitude/delay_margins.json`` (default
``~/.cache``), keyed by a hash of those inputs, written atomically.
"""

from concurrent.futures import Future, ProcessPoolExecutor
import hashlib
import json
import multiprocessing
import os
from pathlib import Path
import pickle
import signal
import tempfile
from typing import Optional, Sequence

from ..core.supervisor import design_delay_margin


def cache_path() -> Path:
    """Return the cache file (not created)."""
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'mrac_altitude' / 'delay_margins.json'


def margin_key(design, rate_hz: float, gamma: Sequence[float], robust=None) -> str:
    """Return a hash of everything the margin depends on."""
    blob = pickle.dumps((design, round(float(rate_hz), 6), [float(g) for g in gamma], robust))
    return hashlib.sha256(blob).hexdigest()


def _read() -> dict:
    try:
        data = json.loads(cache_path().read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def lookup(key: str) -> Optional[float]:
    """Return the cached margin (s) for ``key``, or None (also for a broken cache)."""
    value = _read().get(key)
    return float(value) if isinstance(value, (int, float)) and value > 0 else None


def store(key: str, seconds: float) -> None:
    """Add one margin to the cache (tmp file + os.replace; errors are ignored)."""
    path = cache_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        data = _read()
        data[key] = float(seconds)
        fd, tmp = tempfile.mkstemp(prefix='.margins.', dir=path.parent)
        with os.fdopen(fd, 'w') as fh:
            json.dump(data, fh)
        os.replace(tmp, path)
    except OSError:
        pass


def compute_and_cache(design, rate_hz: float, gamma: Sequence[float],
                      robust=None) -> Optional[float]:
    """Return the cached margin, or compute it (core.margins) and cache it."""
    if design is None:
        return None                     # a warm-up call: the imports only
    key = margin_key(design, rate_hz, gamma, robust)
    cached = lookup(key)
    if cached is not None:
        return cached
    seconds = design_delay_margin(design, rate_hz, gamma, robust)
    if seconds is not None:
        store(key, seconds)
    return seconds


def worker_init() -> None:
    """Initialise a margin worker: low priority, SIGINT left to its parent."""
    os.nice(10)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class MarginWorker:
    """
    The delay margins of an augmenter runtime: the cache, else one (niced) worker process.

    The worker is started only when a margin is not in the cache (and never
    for a runtime whose margin is a parameter).
    """

    def __init__(self) -> None:
        """No worker process yet."""
        self.pool: Optional[ProcessPoolExecutor] = None

    def lookup(self, design, rate_hz: float, gamma: Sequence[float], robust=None
               ) -> Optional[float]:
        """Return the cached margin (s), or None (a file read, no computing)."""
        return lookup(margin_key(design, rate_hz, list(gamma), robust))

    def submit(self, design, rate_hz: float, gamma: Sequence[float], robust=None) -> Future:
        """Compute (and cache) the margin in the worker process; a Future of seconds or None."""
        if self.pool is None:
            self.pool = ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context('spawn'),
                initializer=worker_init)
        return self.pool.submit(compute_and_cache, design, rate_hz, list(gamma), robust)

    def close(self) -> None:
        """Stop the worker process, if one was started."""
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
