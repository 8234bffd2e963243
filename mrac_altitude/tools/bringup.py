"""
Start the loop (plant, baseline, augmenter; optionally the recorder) as processes.

For machines without ``ros2 launch``; ``launch/mrac_altitude.launch.py`` does the
same for those with it.  Each node is its own process with the shipped
parameters (``config/mrac_altitude.yaml``).  Ctrl-C or SIGTERM stops them all;
with ``--exit-at-end`` the run ends with the scenario.

    python -m mrac_altitude.bringup [--lockstep] [--namespace /uav1]
        [--scenario FILE] [--adaptation on|off] [--record BAG] [--exit-at-end]
"""

import argparse
import os
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional

from ..ros.paths import share_file

NODES = ('plant', 'baseline', 'augmenter')


def default_params_file() -> str:
    """Return the shipped parameter file."""
    return share_file('config', 'mrac_altitude.yaml')


def node_commands(ns: argparse.Namespace) -> Dict[str, List[str]]:
    """Return the command line of every process to start."""
    common = ['--ros-args', '--params-file', ns.params_file]
    if ns.namespace:
        common += ['-r', f'__ns:={ns.namespace}']
    sim_time = ['-p', f'use_sim_time:={"true" if ns.lockstep else "false"}']
    plant = ['-p', f'lockstep:={"true" if ns.lockstep else "false"}',
             '-p', f'exit_at_end:={"true" if ns.exit_at_end else "false"}']
    if ns.scenario:
        plant += ['-p', f'scenario:={ns.scenario}']
    if ns.record:
        # Start once the recorder has matched every publisher it records.
        plant += ['-p', 'wait_subscribers:=3', '-p', 'wait_for_recorder:=true',
                  '-p', 'start_delay:=0.5']
    augmenter = sim_time[:]
    if ns.adaptation:
        augmenter += ['-p', f'adaptation_enabled:={"true" if ns.adaptation == "on" else "false"}']
    cmds = {
        'plant': plant,
        'baseline': sim_time,
        'augmenter': augmenter,
    }
    py = [sys.executable, '-m']
    out = {name: py + [f'mrac_altitude.nodes.{name}'] + common + extra
           for name, extra in cmds.items()}
    if ns.record:
        rec = py + ['mrac_altitude.nodes.recorder', '--ros-args', '-p', f'output:={ns.record}',
                    '-p', f'storage:={ns.storage}'] + sim_time
        if ns.namespace:
            rec += ['-r', f'__ns:={ns.namespace}']
        out = {'recorder': rec, **out}
    return out


def stop(procs: Dict[str, subprocess.Popen], timeout: float = 5.0) -> None:
    """SIGINT every process still running, then SIGKILL after ``timeout``."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for p in procs.values():
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface."""
    p = argparse.ArgumentParser(prog='bringup', description='Start the MRAC-OBA loop.')
    p.add_argument('--lockstep', action='store_true',
                   help='plant publishes /clock and waits for every answer')
    p.add_argument('--namespace', default='', help='namespace of the whole loop')
    p.add_argument('--params-file', default=default_params_file())
    p.add_argument('--scenario', help='scenario YAML for the plant')
    p.add_argument('--adaptation', choices=('on', 'off'),
                   help='initial adaptation_enabled of the augmenter')
    p.add_argument('--record', help='also record a bag to this (new) folder')
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    p.add_argument('--exit-at-end', action='store_true', help='stop with the scenario')
    p.add_argument('--timeout', type=float, default=0.0,
                   help='stop after this many seconds of wall time (0: never)')
    return p


def main(args: Optional[List[str]] = None) -> int:
    """Start the processes and supervise them; returns the plant's exit code."""
    ns = build_parser().parse_args(args)
    procs: Dict[str, subprocess.Popen] = {}
    stopping = []

    def on_signal(signum, frame):
        stopping.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    start = time.monotonic()
    try:
        for name, cmd in node_commands(ns).items():
            procs[name] = subprocess.Popen(cmd, env=os.environ.copy())
            if name == 'recorder':
                time.sleep(1.0)         # let the recorder subscribe before the flight starts
        while not stopping:
            if procs['plant'].poll() is not None:
                break
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                print(f'bringup: {", ".join(dead)} exited; stopping', file=sys.stderr)
                break
            if ns.timeout and time.monotonic() - start > ns.timeout:
                print('bringup: timeout; stopping', file=sys.stderr)
                break
            time.sleep(0.05)
    finally:
        stop(procs)
        for s, handler in old.items():
            signal.signal(s, handler)
    code = procs['plant'].returncode if 'plant' in procs else 1
    return 0 if code in (0, -signal.SIGINT) and not stopping else (code or 0)


if __name__ == '__main__':
    sys.exit(main())
