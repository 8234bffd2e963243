"""
Cache of computed delay margins (s), so a (re)started augmenter has its margin at once.

The margin of the sampled loop takes seconds to compute (core.margins); it
depends only on the design, Gamma, the robust configuration and the rate, so
it is kept in ``$XDG_CACHE_HOME/mrac_altitude/delay_margins.json`` (default
``~/.cache``), keyed by a hash of those inputs, written atomically.
"""

import hashlib
import json
import multiprocessing
import os
from pathlib import Path
import pickle
import signal
import tempfile
from typing import List, Optional, Sequence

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


def _margin_job(conn, design, rate_hz: float, gamma: Sequence[float], robust) -> None:
    """Body of the worker process: send ('ok', seconds or None) or ('error', text)."""
    worker_init()
    try:
        conn.send(('ok', compute_and_cache(design, rate_hz, gamma, robust)))
    except Exception as exc:  # noqa: B902 - reported to the parent, which keeps its fallback
        conn.send(('error', f'{type(exc).__name__}: {exc}'))
    finally:
        conn.close()


class MarginJob:
    """One margin computed in its own process: ``done()`` polls, ``result()`` returns it."""

    def __init__(self, process, conn) -> None:
        """Watch ``process`` (started), which sends its answer on ``conn``."""
        self.process = process
        self.conn = conn
        self.answer: Optional[tuple] = None

    def done(self) -> bool:
        """Return True once the answer is in, or the process ended without one."""
        if self.answer is None:
            alive = self.process.is_alive()
            try:
                if self.conn.poll():
                    self.answer = self.conn.recv()
                elif not alive:
                    self.answer = ('error', f'margin worker exited with code '
                                            f'{self.process.exitcode}')
            except (EOFError, OSError):
                self.answer = ('error', 'margin worker closed its pipe without an answer')
            if self.answer is not None:
                self.conn.close()
                self.process.join(timeout=1.0)
        return self.answer is not None

    def result(self) -> Optional[float]:
        """Return the margin (s) or None; raise RuntimeError if the computation failed."""
        if not self.done():
            raise RuntimeError('margin not computed yet')
        kind, value = self.answer
        if kind != 'ok':
            raise RuntimeError(value)
        return value

    def stop(self, timeout: float = 1.0) -> None:
        """End the process now (SIGTERM, then SIGKILL after ``timeout`` s)."""
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout)
            if self.process.is_alive():
                self.process.kill()
                self.process.join(timeout)
        self.conn.close()


class MarginWorker:
    """
    The delay margins of an augmenter runtime: the cache, else a (niced) worker process.

    A process is started only when a margin is not in the cache (and never
    for a runtime whose margin is a parameter).  ``close`` ends a process
    still computing, so a stop never waits for a margin.
    """

    def __init__(self) -> None:
        """No worker process yet."""
        self.jobs: List[MarginJob] = []

    def lookup(self, design, rate_hz: float, gamma: Sequence[float], robust=None
               ) -> Optional[float]:
        """Return the cached margin (s), or None (a file read, no computing)."""
        return lookup(margin_key(design, rate_hz, list(gamma), robust))

    def submit(self, design, rate_hz: float, gamma: Sequence[float], robust=None) -> MarginJob:
        """Compute (and cache) the margin in a worker process; the job gives seconds or None."""
        context = multiprocessing.get_context('spawn')
        receive, send = context.Pipe(duplex=False)
        process = context.Process(target=_margin_job, name='delay-margin', daemon=True,
                                  args=(send, design, rate_hz, list(gamma), robust))
        # Blocked while it starts, a Ctrl-C to the process group cannot interrupt the
        # new interpreter's imports (the mask is inherited; the parent's SIGINT waits).
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        send.close()
        job = MarginJob(process, receive)
        self.jobs = [j for j in self.jobs if not j.done()] + [job]
        return job

    def close(self) -> None:
        """End every worker process still computing."""
        for job in self.jobs:
            job.stop()
        self.jobs = []
