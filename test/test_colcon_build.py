"""The package builds with colcon as on a ROS machine, and installs where ros2 run looks."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from mrac_altitude.executables import EXECUTABLES
import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


def colcon() -> str:
    exe = Path(sys.executable).parent / 'colcon'
    found = str(exe) if exe.exists() else shutil.which('colcon')
    if not found:
        pytest.skip('colcon is not installed')
    return found


def test_colcon_build_installs_executables_and_share(tmp_path):
    src = tmp_path / 'ws' / 'src' / 'mrac_altitude'
    tracked = subprocess.run(['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
    for rel in tracked:
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, src / rel)
    ws = tmp_path / 'ws'
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE='1')
    env.pop('PYTHONPATH', None)
    proc = subprocess.run([colcon(), 'build', '--base-paths', 'src', '--event-handlers',
                           'console_direct-'], cwd=ws, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    install = ws / 'install' / 'mrac_altitude'
    lib = install / 'lib' / 'mrac_altitude'
    for name in EXECUTABLES:
        assert (lib / name).is_file(), f'{name} not in {sorted(p.name for p in lib.iterdir())}'
    share = install / 'share' / 'mrac_altitude'
    assert (share / 'package.xml').is_file()
    assert (share / 'launch' / 'mrac_altitude.launch.py').is_file()
    assert (share / 'config' / 'mrac_altitude.yaml').is_file()
    assert (share / 'config' / 'scenarios' / 'thesis.yaml').is_file()
    # The installed simulate finds the installed scenario, as `ros2 run` would run it.
    site = next((install / 'lib').glob('python3*/site-packages'))
    run_env = dict(env, PYTHONPATH=str(site), AMENT_PREFIX_PATH=str(install))
    out = tmp_path / 'run.csv'
    done = subprocess.run([str(lib / 'simulate'), str(share / 'config' / 'scenarios' /
                                                      'thesis.yaml'), '--csv', str(out)],
                          env=run_env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert out.read_text().startswith('t,altitude,vertical_speed')
    probe = subprocess.run([sys.executable, '-c', 'from mrac_altitude.ros.paths import share_file;'
                            'print(share_file("config", "mrac_altitude.yaml"))'],
                           env=run_env, capture_output=True, text=True, timeout=60)
    assert probe.stdout.strip() == str(share / 'config' / 'mrac_altitude.yaml'), probe.stderr
