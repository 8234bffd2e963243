"""bringup and the composed loop as processes: honest exit codes, start failures, waits."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import pytest
from ros_harness import new_domain, Processes, ros_env, stop_processes

pytestmark = pytest.mark.dds

ROOT = Path(__file__).resolve().parents[1]
LONG = """\
duration: 120.0
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51]]
disturbance: [[0.0, 0.0]]
"""


def children(pid: int) -> dict:
    """Return {pid: command line} of a process's direct children."""
    out = {}
    path = Path(f'/proc/{pid}/task/{pid}/children')
    for child in path.read_text().split() if path.exists() else []:
        try:
            out[int(child)] = Path(f'/proc/{child}/cmdline').read_bytes().replace(
                b'\0', b' ').decode()
        except OSError:
            pass
    return out


def test_bringup_names_the_node_that_died_and_exits_non_zero(tmp_path):
    scenario = tmp_path / 'long.yaml'
    scenario.write_text(LONG)
    proc = subprocess.Popen([sys.executable, '-m', 'mrac_altitude', 'bringup', '--lockstep',
                             '--scenario', str(scenario), '--exit-at-end', '--timeout', '120'],
                            env=ros_env(new_domain()), stderr=subprocess.PIPE, text=True,
                            start_new_session=True, cwd=tmp_path)
    lines = []          # bringup's and its nodes' stderr (the nodes' logs), read as it comes
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60.0
        augmenter = None
        while augmenter is None and time.monotonic() < deadline:
            augmenter = next((pid for pid, cmd in children(proc.pid).items()
                              if '-m mrac_altitude augmenter ' in cmd), None)
            time.sleep(0.2)
        assert augmenter is not None, 'bringup started no augmenter'
        # Killed in flight: once the plant flies its first sample.
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not any('first sample' in ln for ln in lines):
            time.sleep(0.1)
        assert any('first sample' in ln for ln in lines), ''.join(lines)[-2000:]
        os.kill(augmenter, signal.SIGKILL)
        proc.wait(60)
        reader.join(10)
    finally:
        stop_processes([proc])
    err = ''.join(lines)
    assert proc.returncode != 0
    assert 'augmenter exited with code -9' in err, err[-2000:]
    assert not children(proc.pid)


def test_bringup_says_when_the_timeout_fired(tmp_path):
    scenario = tmp_path / 'long.yaml'
    scenario.write_text(LONG)
    proc = subprocess.run([sys.executable, '-m', 'mrac_altitude', 'bringup', '--lockstep',
                           '--composed', '--scenario', str(scenario), '--exit-at-end',
                           '--timeout', '8'], env=ros_env(new_domain()), capture_output=True,
                          text=True, timeout=90, cwd=tmp_path)
    assert proc.returncode == 3, proc.stderr[-2000:]
    assert '--timeout 8 s fired' in proc.stderr


@pytest.mark.parametrize('executable, args, text', [
    ('baseline', ['-p', 'poles:=[-5.0, -5.0, -5.0]'], 'baseline_poles must be distinct'),
    ('augmenter', ['-p', 'gamma:=[1.0]'], 'bad parameter: gamma'),
    ('plant', ['-p', 'thrust_min:=10.0', '-p', 'thrust_max:=5.0'], 'thrust_min'),
    ('plant', ['-p', 'scenario:=/nonexistent.yaml'], 'bad scenario'),
    ('estimator', ['-p', 'scenario:=/nonexistent.yaml'], 'estimator: '),
    ('loop', ['-p', 'poles:=[-5.0, -5.0, -5.0]'], 'baseline_poles must be distinct'),
])
def test_a_node_refused_at_start_says_why_in_one_line_and_exits_2(tmp_path, executable,
                                                                  args, text):
    procs = Processes(new_domain(), tmp_path)
    try:
        proc = procs.start(executable, *args, name='node')
        proc.wait(60)
    finally:
        procs.close()
    log = procs.log('node')
    assert proc.returncode == 2, log
    assert text in log and 'Traceback' not in log, log


def test_lockstep_plant_ignores_use_sim_time_and_says_why_it_waits(tmp_path):
    procs = Processes(new_domain(), tmp_path)
    try:
        proc = procs.start('plant', '-p', 'lockstep:=true', '-p', 'use_sim_time:=true',
                           name='plant')
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and 'waiting' not in procs.log('plant'):
            time.sleep(0.5)
    finally:
        procs.close()
    log = procs.log('plant')
    assert proc.returncode == 0, log
    assert 'use_sim_time:=true ignored' in log
    assert 'for: 2 subscribers on /state (have 0)' in log, log


def test_the_launch_file_describes_both_layouts():
    path = ROOT / 'launch' / 'mrac_altitude.launch.py'
    compile(path.read_text(), str(path), 'exec')      # valid Python everywhere
    pytest.importorskip('launch_ros', reason='launch_ros is not installed (PyPI venv)')
    import importlib.util
    spec = importlib.util.spec_from_file_location('launch_file', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    try:
        description = module.generate_launch_description()
    except Exception as exc:  # noqa: B902 - package share not installed outside colcon
        pytest.skip(f'mrac_altitude is not installed as an ament package: {exc}')
    executables = [getattr(e, 'node_executable', None) for e in description.entities]
    assert {'plant', 'baseline', 'augmenter', 'loop'} <= set(executables)
