"""The one table of executables: python -m mrac_altitude NAME, and nothing else to run."""

import importlib
from pathlib import Path
import subprocess
import sys

from mrac_altitude import executables
import pytest

ROOT = Path(__file__).resolve().parents[1]
ROS2_RUN_NAMES = {'simulate', 'plant', 'baseline', 'augmenter', 'recorder', 'loop', 'analyze',
                  'bringup', 'demo', 'campaign', 'recover', 'estimator'}


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'mrac_altitude', *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_the_table_has_every_ros2_run_name_and_each_entry_point_resolves():
    assert ROS2_RUN_NAMES <= set(executables.EXECUTABLES)
    for name, target in executables.EXECUTABLES.items():
        module, function = target.split(':')
        assert callable(getattr(importlib.import_module(module), function)), name
    assert executables.console_scripts() == [f'{n} = {t}' for n, t in
                                             executables.EXECUTABLES.items()]


def test_setup_py_builds_its_console_scripts_from_the_table():
    text = (ROOT / 'setup.py').read_text()
    assert "'console_scripts': console_scripts()" in text
    assert 'mrac_altitude.nodes.' not in text and 'mrac_altitude.tools.' not in text


def test_the_package_top_level_holds_no_shim_modules():
    top = {p.name for p in (ROOT / 'mrac_altitude').glob('*.py')}
    assert top == {'__init__.py', '__main__.py', 'executables.py'}


@pytest.mark.parametrize('args', [('nosuch',), ()])
def test_an_unknown_or_missing_name_gives_one_line_listing_the_names_and_exit_2(args):
    done = run(*args)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert all(name in lines[0] for name in executables.EXECUTABLES), lines[0]
    assert 'Traceback' not in done.stderr


def test_a_name_runs_its_executable_with_the_rest_of_the_command_line(tmp_path):
    done = run('simulate', '--help')
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith('usage: simulate')
    out = tmp_path / 'run.csv'
    done = run('simulate', str(ROOT / 'config' / 'scenarios' / 'thesis.yaml'), '--csv', str(out))
    assert done.returncode == 0, done.stderr
    assert out.read_text().startswith('t,altitude,vertical_speed')
    done = run('simulate', '/nonexistent.yaml', '--csv', str(tmp_path / 'x.csv'))
    assert done.returncode == 2 and 'Traceback' not in done.stderr
