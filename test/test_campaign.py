"""Campaigns: a real Dask cluster gives the local table, resume after a kill, worst cases."""

import csv
import dataclasses
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from mrac_altitude.core.batch import METRICS, scalar_metrics
from mrac_altitude.core.campaign import load_spec
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.tools import campaign
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SPEC = {
    'base': {'duration': 3.0, 'rate_hz': 100.0, 'setpoint': [[0.0, 1.0]],
             'mass': [[0.0, 1.51], [1.0, 1.51], [1.5, 1.9]],
             'disturbance': [[0.0, 0.0], [2.0, 0.0], [2.0, -50.0]],
             'noise': {'altitude_std': 0.002, 'vertical_speed_std': 0.01},
             'gamma': [10000.0] * 5},
    'runs': 200, 'seed': 7, 'tolerance': 0.03, 'metrics_start': 1.0, 'batch_size': 20,
    'distributions': {
        'mass[2][1]': {'uniform': [1.2, 2.2]},
        'disturbance[1][0],disturbance[2][0]': {'uniform': [1.5, 2.5]},
        'disturbance[2][1]': {'normal': [-40.0, 10.0], 'max': 0.0},
        'baseline': {'choice': ['thesis', 'cascade']},
        'gamma[*]': {'choice': [3000.0, 10000.0]},
    },
}


def env() -> dict:
    """Environment of the child processes: this checkout on the path."""
    return dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND='Agg')


def wait_for_file(path: Path, procs, timeout: float) -> None:
    """Wait, bounded, until `path` exists; fail early when a process has ended."""
    deadline = time.monotonic() + timeout
    while not path.exists():
        ended = [p.args[2] for p in procs if p.poll() is not None]
        assert not ended, f'{ended} ended before writing {path.name}'
        assert time.monotonic() < deadline, f'no {path.name} after {timeout} s'
        time.sleep(0.1)


def stop(procs) -> None:
    """End the processes' sessions: SIGTERM, then SIGKILL after a bounded wait."""
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + 20.0
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10.0)


def table(path: Path) -> list:
    """Rows of a CSV file as lists of strings."""
    with path.open(newline='') as fh:
        return list(csv.reader(fh))


@pytest.fixture(scope='module')
def spec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('spec') / 'spec.yaml'
    path.write_text(yaml.safe_dump(SPEC))
    return path


@pytest.fixture(scope='module')
def local_run(spec_file, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('local')
    assert campaign.main([str(spec_file), '--out', str(out), '--workers', '2',
                          '--no-progress']) == 0
    return out


def test_a_real_dask_cluster_gives_the_same_table_as_the_local_default(
        spec_file, local_run, tmp_path):
    # The scheduler picks its own port and writes it to a file, so no other
    # process can take the port between choosing it and binding it.
    scheduler_file = tmp_path / 'scheduler.json'
    log = (tmp_path / 'cluster.log').open('w')
    procs = [subprocess.Popen(
        [sys.executable, '-m', 'distributed.cli.dask_scheduler', '--host', '127.0.0.1',
         '--port', '0', '--dashboard-address', ':0', '--scheduler-file', str(scheduler_file)],
        env=env(), start_new_session=True, stdout=log, stderr=subprocess.STDOUT)]
    try:
        wait_for_file(scheduler_file, procs, 120.0)
        for _ in range(2):
            procs.append(subprocess.Popen(
                [sys.executable, '-m', 'distributed.cli.dask_worker',
                 '--scheduler-file', str(scheduler_file),
                 '--nthreads', '1', '--nworkers', '1', '--host', '127.0.0.1',
                 '--dashboard-address', ':0'],
                env=env(), start_new_session=True, stdout=log, stderr=subprocess.STDOUT))
        from distributed import Client
        with Client(scheduler_file=str(scheduler_file), timeout=120) as client:
            client.wait_for_workers(2, timeout=120)
            address = client.scheduler.address
        out = tmp_path / 'cluster'
        assert campaign.main([str(spec_file), '--out', str(out), '--scheduler', address,
                              '--no-progress']) == 0
    finally:
        stop(procs)
        log.close()
    local = table(local_run / 'runs.csv')
    assert len(local) == 1 + 2 * SPEC['runs']
    assert table(out / 'runs.csv') == local


def test_resume_after_a_kill_gives_the_same_table(spec_file, local_run, tmp_path):
    out = tmp_path / 'killed'
    proc = subprocess.Popen([sys.executable, '-m', 'mrac_altitude', 'campaign', str(spec_file),
                             '--out', str(out), '--workers', '1', '--no-progress'],
                            env=env(), start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    runs = out / 'runs.csv'
    try:
        deadline = time.monotonic() + 240.0
        while time.monotonic() < deadline and proc.poll() is None:
            if runs.exists() and len(runs.read_text().splitlines()) > 1:
                break
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30.0)
    partial = len(runs.read_text().splitlines()) - 1
    assert 0 < partial < 2 * SPEC['runs'], 'the kill came too late to test resuming'
    assert campaign.main([str(spec_file), '--out', str(out), '--workers', '1',
                          '--no-progress']) == 0
    assert table(runs) == table(local_run / 'runs.csv')


def test_the_worst_cases_reproduce_with_simulate(spec_file, local_run):
    spec = load_spec(spec_file)
    rows = {(int(r['id']), int(r['adaptation'])): r for r in
            csv.DictReader((local_run / 'runs.csv').open())}
    worst = sorted((local_run / 'worst').glob('worst_*.yaml'))
    assert len(worst) == 5
    for path in worst:
        draw = int(path.stem.split('_id')[1])
        scenario = load_scenario(path)
        got = scalar_metrics(simulate(scenario), scenario, spec.metrics_start)
        for m in METRICS:
            if m.startswith('rms'):     # sums in another order: the last digit may differ
                assert got[m] == pytest.approx(float(rows[(draw, 1)][m]), rel=1e-12)
            else:                       # the trajectory is the same, bit for bit
                assert got[m] == float(rows[(draw, 1)][m]), (path.name, m)
        off = scalar_metrics(simulate(dataclasses.replace(scenario, adaptation=False)),
                             scenario, spec.metrics_start)
        assert off['peak_deviation'] == float(rows[(draw, 0)]['peak_deviation'])
    assert (local_run / 'cdf_peak_deviation.png').stat().st_size > 0
    assert 'success rate' in (local_run / 'summary.md').read_text()


@pytest.mark.parametrize('change, key', [
    ({'runs': 0}, 'runs'),
    ({'colour': 1}, 'colour'),
    ({'distributions': {'mass[7][1]': {'uniform': [1.0, 2.0]}}}, r'mass\[7\]\[1\]'),
    ({'distributions': {'mass[2][1]': {'gauss': [1.0, 2.0]}}}, r'distributions.mass\[2\]\[1\]'),
    ({'distributions': {'mass[2][1]': {'uniform': [2.0, 1.0]}}}, 'uniform'),
    ({'distributions': {'mass[2][1]': {'uniform': [-2.0, -1.0]}}}, 'mass'),
    ({'base': {'duration': 1.0}}, 'base'),
])
def test_a_bad_spec_exits_2_naming_the_key(tmp_path, capsys, change, key):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(dict(SPEC, **change)))
    assert campaign.main([str(path), '--out', str(tmp_path / 'o'), '--no-progress']) == 2
    assert re.search(key, capsys.readouterr().err)


def test_shipped_specs_parse_and_the_quick_one_sorts_first():
    specs = sorted((ROOT / 'config' / 'campaigns').glob('*.yaml'))
    assert specs and specs[0].name.startswith('01_quick')
    for path in specs:
        load_spec(path)
