"""
Start the loop (plant, baseline, augmenter; optionally the estimator and the recorder).

For machines without ``ros2 launch``; ``launch/mrac_altitude.launch.py`` does the
same for those with it.  By default each node is its own process with the
shipped parameters (``config/mrac_altitude.yaml``); ``--composed`` runs them all
in one process instead (``nodes/loop.py``: fast, for simulation campaigns).
Ctrl-C or SIGTERM stops them all; with ``--exit-at-end`` the run ends with the
scenario.

    python -m mrac_altitude bringup [--lockstep] [--composed] [--namespace /uav1]
        [--scenario FILE] [--estimator] [--adaptation on|off] [--record BAG] [--exit-at-end]
        [--executor events|single] [--timeout S]

Exit code: 0 when the plant finished (or Ctrl-C stopped a healthy loop);
otherwise non-zero with a line naming the node that died and its code
(EXIT_NODE_DIED, or the node's own code), or saying that ``--timeout`` fired
(EXIT_TIMEOUT).
"""

import argparse
import os
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional

from ..ros.paths import share_file
from ..ros.startup import (add_flight_options, clock_parameters, COMPOSED_EXECUTABLE,
                           flag_parameters, LAUNCH_ARGUMENTS, PARAMS_FILE, RECORDER,
                           ros_arg)

EXIT_NODE_DIED = 1
"""A node exited (or failed to stop cleanly) before the plant finished."""
EXIT_TIMEOUT = 3
"""--timeout fired before the plant finished."""


def default_params_file() -> str:
    """Return the shipped parameter file."""
    return share_file(*PARAMS_FILE)


def _ros_args(values: dict) -> List[str]:
    """Return ``-p name:=value`` for every parameter of ``values``."""
    return [arg for name, value in values.items() for arg in ('-p', ros_arg(name, value))]


def node_commands(ns: argparse.Namespace) -> Dict[str, List[str]]:
    """Return the command line of every process to start (the recorder first)."""
    common = ['--ros-args', '--params-file', ns.params_file]
    remap = ['-r', f'__ns:={ns.namespace}'] if ns.namespace else []
    executor = ['--executor', ns.executor] if ns.executor else []
    py = [sys.executable, '-m', 'mrac_altitude']
    if ns.composed:
        flags = [f for f, on in (('--lockstep', ns.lockstep), ('--exit-at-end', ns.exit_at_end),
                                 ('--estimator', ns.estimator)) if on]
        flags += ['--scenario', ns.scenario] if ns.scenario else []
        flags += ['--adaptation', ns.adaptation] if ns.adaptation else []
        flags += ['--record', ns.record, '--storage', ns.storage] if ns.record else []
        return {COMPOSED_EXECUTABLE: py + [COMPOSED_EXECUTABLE] + executor + flags + common
                + remap}
    # As the launch file: the lockstep choice always given, the rest as the flags ask.
    clock = clock_parameters(ns.lockstep)
    out = {}
    for name, values in flag_parameters(ns).items():
        params = [] if name == RECORDER else common[1:]
        out[name] = (py + [name] + executor + ['--ros-args'] + params + remap
                     + _ros_args({**clock[name], **values}))
    return out


def stop(procs: Dict[str, subprocess.Popen], timeout: float = 20.0) -> List[str]:
    """SIGINT every process still running, SIGKILL after ``timeout``; names of the killed."""
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    killed = []
    for name, p in procs.items():
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            killed.append(name)
    return killed


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface."""
    p = argparse.ArgumentParser(prog='bringup', description='Start the MRAC-OBA loop.')
    p.add_argument('--composed', action='store_true',
                   help=LAUNCH_ARGUMENTS['composed'][1] + '; default: one process per node')
    p.add_argument('--executor', choices=('events', 'single'),
                   help="rclpy executor of every node (default: the nodes' own, events)")
    p.add_argument('--namespace', default=LAUNCH_ARGUMENTS['namespace'][0],
                   help=LAUNCH_ARGUMENTS['namespace'][1])
    p.add_argument('--params-file', default=default_params_file())
    add_flight_options(p, 'also record a bag to this (new) folder')
    p.add_argument('--timeout', type=float, default=0.0,
                   help='stop after this many seconds of wall time (0: never)')
    return p


def main(args: Optional[List[str]] = None) -> int:
    """Start the processes and supervise them; returns the exit code (see the module)."""
    ns = build_parser().parse_args(args)
    procs: Dict[str, subprocess.Popen] = {}
    stopping = []

    def on_signal(signum, frame):
        stopping.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    start = time.monotonic()
    failure = ''
    code = 0
    try:
        for name, cmd in node_commands(ns).items():
            procs[name] = subprocess.Popen(cmd, env=os.environ.copy())
        flying = COMPOSED_EXECUTABLE if ns.composed else 'plant'
        while not stopping:
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            if dead.get(flying) == 0:
                break                   # the plant finished its scenario
            if dead:
                name, rc = next(iter(dead.items()))
                who = 'the composed loop (plant, baseline, augmenter)' if ns.composed else name
                failure = f'{who} exited with code {rc} before the flight ended'
                code = rc if rc and rc > 0 else EXIT_NODE_DIED
                break
            if ns.timeout and time.monotonic() - start > ns.timeout:
                failure = f'--timeout {ns.timeout:g} s fired before the flight ended'
                code = EXIT_TIMEOUT
                break
            time.sleep(0.05)
    finally:
        killed = stop(procs)
        for s, handler in old.items():
            signal.signal(s, handler)
    if not failure:
        bad = {n: p.returncode for n, p in procs.items()
               if p.returncode not in (0, -signal.SIGINT)}
        if killed or bad:
            failure = ('did not stop cleanly: ' + ', '.join(
                [f'{n} (killed)' for n in killed]
                + [f'{n} (code {rc})' for n, rc in bad.items() if n not in killed]))
            code = EXIT_NODE_DIED
    if failure:
        print(f'bringup: {failure}; stopped the loop', file=sys.stderr)
    return code


if __name__ == '__main__':
    sys.exit(main())
