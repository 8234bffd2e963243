"""
Clean shutdown: no FATAL line and no traceback on SIGINT or SIGTERM.

Every node, the composed loop and bringup, in real time and in lockstep; their
stderr (with stdout) is read.
"""

import signal
import subprocess
import sys
import time

import pytest
from ros_harness import new_domain, PARAMS, ros_env, stop_processes

pytestmark = pytest.mark.dds

BAD = ('Traceback', 'FATAL', 'Exception in', 'KeyboardInterrupt', 'context is invalid')
"""What a clean stop never prints."""


def start(tmp_path, label: str, executable: str, *args: str) -> subprocess.Popen:
    """Start ``python -m mrac_altitude EXECUTABLE`` in its own session, output to a file."""
    log = (tmp_path / f'{label}.log').open('w')
    return subprocess.Popen([sys.executable, '-m', 'mrac_altitude', executable, *args],
                            env=ros_env(DOMAIN[0]), stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


DOMAIN = [0]


def flown(tmp_path, label: str, text: str, timeout: float = 60.0) -> bool:
    """Wait (bounded) until ``text`` appears in a log."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in (tmp_path / f'{label}.log').read_text():
            return True
        time.sleep(0.1)
    return False


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('lockstep', [False, True], ids=['real_time', 'lockstep'])
def test_every_node_stops_cleanly_mid_flight(tmp_path, sig, lockstep):
    DOMAIN[0] = new_domain()
    mode = 'true' if lockstep else 'false'
    ros = ['--ros-args', '--params-file', PARAMS, '-p', f'use_sim_time:={mode}']
    procs = {
        'recorder': start(tmp_path, 'recorder', 'recorder', '--ros-args', '-p',
                          f'output:={tmp_path / "bag"}', '-p', f'use_sim_time:={mode}'),
        'baseline': start(tmp_path, 'baseline', 'baseline', *ros),
        'augmenter': start(tmp_path, 'augmenter', 'augmenter', *ros),
        'plant': start(tmp_path, 'plant', 'plant', '--ros-args', '--params-file', PARAMS,
                       '-p', f'lockstep:={mode}', '-p', 'wait_subscribers:=3'),
    }
    try:
        # Mid-flight: the plant's timer publishes while the signal arrives.
        assert flown(tmp_path, 'plant', 'first sample after'), \
            (tmp_path / 'plant.log').read_text()[-2000:]
        time.sleep(1.0)
        for p in procs.values():
            p.send_signal(sig)
        codes = {name: p.wait(20.0) for name, p in procs.items()}
    finally:
        stop_processes(list(procs.values()))
    for name in procs:
        log = (tmp_path / f'{name}.log').read_text()
        assert not [b for b in BAD if b in log], f'{name}:\n{log[-3000:]}'
        assert codes[name] in (0, -sig, 128 + sig), (name, codes[name], log[-2000:])


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('what', ['loop', 'bringup'])
def test_loop_and_bringup_stop_cleanly(tmp_path, sig, what):
    DOMAIN[0] = new_domain()
    proc = start(tmp_path, what, what, *(['--lockstep'] if what == 'loop' else []))
    try:
        # Mid-flight (a signal while Python still imports is not a running node's stop).
        assert flown(tmp_path, what, 'first sample after'), \
            (tmp_path / f'{what}.log').read_text()[-2000:]
        time.sleep(1.0)
        assert proc.poll() is None, (tmp_path / f'{what}.log').read_text()[-2000:]
        proc.send_signal(sig)
        code = proc.wait(30.0)
    finally:
        stop_processes([proc])
    log = (tmp_path / f'{what}.log').read_text()
    assert not [b for b in BAD if b in log], log[-3000:]
    assert code in (0, -sig, 128 + sig), (code, log[-2000:])
