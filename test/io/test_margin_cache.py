"""The delay-margin cache and its worker process (io.margin_cache): no DDS."""

import time

from mrac_altitude.core.design import make_design
from mrac_altitude.io import margin_cache
import pytest

GAMMA = [50.0] * 5


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    """Give the test an empty cache of its own."""
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path))
    return tmp_path


def wait_done(job, timeout: float = 60.0) -> bool:
    """Poll a job (bounded)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if job.done():
            return True
        time.sleep(0.05)
    return False


def test_worker_computes_caches_and_a_second_lookup_needs_no_worker(cache_home):
    design = make_design()
    worker = margin_cache.MarginWorker()
    try:
        assert worker.lookup(design, 250.0, GAMMA) is None
        job = worker.submit(design, 250.0, GAMMA)
        assert wait_done(job)
        seconds = job.result()
        assert seconds is not None and 0.0 < seconds < 1.0
        assert worker.lookup(design, 250.0, GAMMA) == seconds
    finally:
        worker.close()


def test_a_failed_computation_is_an_error_not_a_hang(cache_home):
    worker = margin_cache.MarginWorker()
    try:
        job = worker.submit(make_design(), 250.0, [1.0])       # wrong length: refused
        assert wait_done(job)
        with pytest.raises(RuntimeError, match='gamma'):
            job.result()
    finally:
        worker.close()


def test_close_ends_a_computation_at_once(cache_home):
    # A margin that takes minutes (a slow machine): the stop must not wait for it.
    worker = margin_cache.MarginWorker()
    job = worker.submit(make_design(), 250.0, GAMMA)
    job.process.join(0.3)
    assert job.process.is_alive()
    started = time.monotonic()
    worker.close()
    assert time.monotonic() - started < 3.0
    assert not job.process.is_alive()
    assert job.done()
    with pytest.raises(RuntimeError, match='exited|pipe'):
        job.result()
