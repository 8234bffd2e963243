"""End to end: the main job on a shortened thesis scenario, over DDS, with bags."""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
from ros_harness import new_domain, ros_env

pytestmark = [pytest.mark.dds, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
SHORT = """\
duration: 4.0
rate_hz: 250.0
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [1.0, 1.51], [2.0, 1.90]]
disturbance: [[0.0, 0.0], [3.0, 0.0], [3.0, -50.0]]
"""


def test_main_job_writes_report_figures_and_bags(tmp_path):
    scenario = tmp_path / 'short.yaml'
    scenario.write_text(SHORT)
    out = tmp_path / 'demo_output'
    proc = subprocess.run([sys.executable, '-m', 'mrac_altitude', 'demo', '--out', str(out),
                           '--scenario', str(scenario)], env=ros_env(new_domain()),
                          capture_output=True, text=True, timeout=240, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    for name in ('report.md', 'metrics.json', 'fig_altitude.png', 'fig_thrust.png',
                 'fig_speed_disturbance.png', 'fig_estimation_error.png',
                 'bag_adaptation_off/metadata.yaml', 'bag_adaptation_on/metadata.yaml'):
        assert (out / name).exists(), name
    metrics = json.loads((out / 'metrics.json').read_text())
    text = json.dumps(metrics)
    assert 'peak_deviation' in text
    report = (out / 'report.md').read_text()
    assert 'adaptation off' in report and 'adaptation on' in report
    assert 'peak deviation' in proc.stdout
    assert 'incomplete' not in proc.stderr          # every sample of every topic recorded
    # No process of the loop is left behind.
    left = subprocess.run(['pgrep', '-f', f'output:={out}'], capture_output=True, text=True)
    assert left.stdout.strip() == ''
    assert os.path.getsize(out / 'fig_altitude.png') > 10000
