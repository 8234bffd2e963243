"""Fixtures shared by the ROS tests (helpers to import live in ros_harness.py)."""

import pytest
from ros_harness import new_domain, Probe, Processes


@pytest.fixture
def loop(tmp_path):
    """Yield processes and a probe on a fresh domain; everything ended afterwards."""
    domain = new_domain()
    procs = Processes(domain, tmp_path)
    probe = Probe(domain)
    yield procs, probe, tmp_path
    probe.close()
    procs.close()
