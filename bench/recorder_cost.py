"""
What the recorder costs a lockstep flight: throughput of the loop, recorder CPU, syncs.

    source scripts/env.sh     # from the repository root
    python bench/recorder_cost.py [--repo PATH [--repo PATH ...]] [--rates 250 1000]
        [--seconds 10] [--repeat 3] [--storages mcap sqlite3] [--domain 164] [--write]

For each rate it flies a lockstep scenario (hover at 1 m, a mass step, a 50 N
disturbance step) with the nodes of each checkout given with ``--repo``
(default: this one), one flight after the other (never together; the
checkouts interleaved, so a change of the machine's load hits all alike):

* ``none``: plant, baseline and augmenter only;
* ``mcap`` / ``sqlite3``: the same with the recorder of that checkout writing
  every interface topic in that storage.

Measured per flight: wall time from the first to the last state sample at an
observer (an rclpy subscription to ``state`` in this process), hence simulated
samples per wall second; the recorder's CPU time (user + system, all threads,
from /proc/<pid>/stat, from the first state sample to 1 s after the flight, so
start-up is left out) per message it wrote; the
messages in the bag and, for recorders that log them, the number and duration
of syncs.  The median over ``--repeat`` flights is reported.  Giving the
checkout of the commit before the crash-safe recorder and this one gives the
before/after comparison; with ``--write`` the table replaces the block between
the recorder markers of docs/BENCHMARKS.md.  Every process runs under its own ROS_DOMAIN_ID with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and is stopped by its process group.
"""

import argparse
import datetime
import os
from pathlib import Path
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

HERE = Path(__file__).resolve().parents[1]
DOC = HERE / 'docs' / 'BENCHMARKS.md'
BEGIN = '<!-- recorder_cost results: begin -->'
END = '<!-- recorder_cost results: end -->'
SCENARIO = """\
duration: {seconds}
rate_hz: {rate}
reference_model: thesis
setpoint: [[0.0, 1.0]]
mass: [[0.0, 1.51], [2.0, 1.51], [2.0, 1.90]]
disturbance: [[0.0, 0.0], [4.0, 0.0], [4.0, -50.0]]
adaptation: true
"""
CLOSED = re.compile(r'closed .*?: (\d+) messages')
SYNCS = re.compile(r'(\d+) syncs, mean ([\d.]+) ms, max ([\d.]+) ms')


def _env(repo: Path, domain: int) -> Dict[str, str]:
    env = os.environ.copy()
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = str(repo)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _stop(procs: List[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    deadline = time.monotonic() + 10.0
    for p in procs:
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def fly(repo: Path, domain: int, rate: float, seconds: float, storage: Optional[str],
        work: Path) -> dict:
    """One lockstep flight; returns its measurements."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from nav_msgs.msg import Odometry

    scenario = work / f'scenario_{rate:g}.yaml'
    scenario.write_text(SCENARIO.format(seconds=seconds, rate=rate))
    params = str(repo / 'config' / 'mrac_altitude.yaml')
    env = _env(repo, domain)
    py = [sys.executable, '-m', 'mrac_altitude']
    logs = {}

    def start(name: str, cmd: List[str]) -> subprocess.Popen:
        logs[name] = work / f'{name}.log'
        # cwd: the work folder, so `python -m` finds the package of ``repo`` only
        return subprocess.Popen(py + cmd, env=env, cwd=work, stdout=logs[name].open('w'),
                                stderr=subprocess.STDOUT, start_new_session=True)

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('recorder_cost_observer', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    arrivals: List[float] = []
    node.create_subscription(Odometry, 'state', lambda m: arrivals.append(time.monotonic()),
                             QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                                        reliability=ReliabilityPolicy.RELIABLE))
    procs = []
    out = {'storage': storage or 'none', 'rate': rate}
    try:
        common = ['--ros-args', '--params-file', params, '-p', 'use_sim_time:=true']
        procs.append(start('baseline', ['baseline'] + common))
        procs.append(start('augmenter', ['augmenter'] + common))
        rec = None
        if storage:
            bag = work / f'bag_{storage}_{rate:g}_{time.monotonic_ns()}'
            rec = start('recorder', ['recorder', '--ros-args', '-p',
                                     f'output:={bag}', '-p', f'storage:={storage}',
                                     '-p', 'use_sim_time:=true'])
            procs.append(rec)
        plant_args = ['plant', '--ros-args', '--params-file', params,
                      '-p', f'scenario:={scenario}', '-p', 'lockstep:=true',
                      '-p', 'exit_at_end:=true', '-p', 'start_delay:=2.0',
                      '-p', f'wait_subscribers:={4 if storage else 3}']
        if storage:
            plant_args += ['-p', 'wait_for_recorder:=true']
        plant = start('plant', plant_args)
        procs.append(plant)
        deadline = time.monotonic() + 60.0 + 20.0 * seconds
        cpu0 = None
        while plant.poll() is None and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
            if cpu0 is None and arrivals and rec is not None:
                cpu0 = _cpu_seconds(rec.pid)    # start-up (imports, discovery) left out
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        if rec is not None and rec.poll() is None and cpu0 is not None:
            out['recorder_cpu_s'] = _cpu_seconds(rec.pid) - cpu0
    finally:
        _stop(procs)
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    samples = int(round(seconds * rate)) + 1
    out['ok'] = plant.returncode == 0 and len(arrivals) >= samples
    out['wall_s'] = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else float('nan')
    out['samples_per_s'] = (len(arrivals) - 1) / out['wall_s'] if len(arrivals) > 1 else 0.0
    if storage:
        text = logs['recorder'].read_text()
        m = CLOSED.search(text)
        out['messages'] = int(m.group(1)) if m else 0
        s = SYNCS.search(text)
        if s:
            out['syncs'], out['sync_mean_ms'], out['sync_max_ms'] = (
                int(s.group(1)), float(s.group(2)), float(s.group(3)))
        if out['messages'] and 'recorder_cpu_s' in out:
            out['cpu_us_per_msg'] = 1e6 * out['recorder_cpu_s'] / out['messages']
    return out


def _median(runs: List[dict], key: str) -> Optional[float]:
    vals = [r[key] for r in runs if key in r]
    return statistics.median(vals) if vals else None


def _fmt(x: Optional[float], fmt: str = '.1f') -> str:
    return '-' if x is None else format(x, fmt)


def table(results: Dict[tuple, List[dict]]) -> str:
    """Markdown table of the medians."""
    lines = ['| checkout | rate Hz | recorder | flights ok | samples / wall s | '
             'loop slowdown vs none | messages in bag | recorder CPU s | CPU us / message | '
             'syncs (mean / max ms) |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for (repo, rate, storage), runs in sorted(results.items(), key=lambda kv: (
            kv[0][1], kv[0][2] != 'none', kv[0][2], kv[0][0])):
        base = _median(results.get((repo, rate, 'none'), []), 'samples_per_s')
        sps = _median(runs, 'samples_per_s')
        slow = f'{base / sps:.2f} x' if base and sps and storage != 'none' else '-'
        syncs = _median(runs, 'syncs')
        sync_txt = (f"{syncs:.0f} ({_fmt(_median(runs, 'sync_mean_ms'))} / "
                    f"{_fmt(_median(runs, 'sync_max_ms'))})" if syncs is not None else '-')
        ok = f"{sum(r['ok'] for r in runs)}/{len(runs)}"
        lines.append(f'| {repo} | {rate:g} | {storage} | {ok} | '
                     f"{_fmt(sps)} | {slow} | {_fmt(_median(runs, 'messages'), '.0f')} | "
                     f"{_fmt(_median(runs, 'recorder_cpu_s'), '.2f')} | "
                     f"{_fmt(_median(runs, 'cpu_us_per_msg'), '.0f')} | {sync_txt} |")
    return '\n'.join(lines)


def _git_rev(repo: Path) -> str:
    try:
        return subprocess.run(['git', '-C', str(repo), 'rev-parse', '--short', 'HEAD'],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'


def main(args: Optional[List[str]] = None) -> int:
    """Run the flights, print (and with --write, store) the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--repo', type=Path, action='append',
                   help='checkout whose nodes fly (repeatable; default: this one)')
    p.add_argument('--rates', type=float, nargs='+', default=[250.0, 1000.0])
    p.add_argument('--seconds', type=float, default=10.0, help='simulated time per flight')
    p.add_argument('--repeat', type=int, default=3)
    p.add_argument('--storages', nargs='+', default=['mcap', 'sqlite3'])
    p.add_argument('--domain', type=int, default=164)
    p.add_argument('--write', action='store_true',
                   help='put the table into docs/BENCHMARKS.md (recorder markers)')
    ns = p.parse_args(args)
    repos = [r.resolve() for r in (ns.repo or [HERE])]
    names = {r: _git_rev(r) if (r / '.git').exists() else r.name for r in repos}
    results: Dict[tuple, List[dict]] = {}
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix='recorder_cost_') as tmp:
        for rate in ns.rates:
            for k in range(ns.repeat):
                for repo in repos:
                    for storage in [None] + ns.storages:
                        work = Path(tmp) / f'{names[repo]}_{rate:g}_{storage}_{k}'
                        work.mkdir()
                        r = fly(repo, ns.domain, rate, ns.seconds, storage, work)
                        results.setdefault((names[repo], rate, storage or 'none'), []).append(r)
                        print(f'{names[repo]} {rate:g} Hz {storage or "none"} #{k + 1}: {r}',
                              file=sys.stderr, flush=True)
    load = os.getloadavg()
    head = (f'{datetime.datetime.now().isoformat(timespec="seconds")}: '
            f'`python bench/recorder_cost.py '
            + ' '.join(f'--repo {names[r]}' for r in repos)
            + f' --rates {" ".join(f"{r:g}" for r in ns.rates)} --seconds {ns.seconds:g} '
            f'--repeat {ns.repeat}`; nproc {os.cpu_count()}; load average (1/5/15 min) at '
            f'the start {load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f}, at the end '
            f'{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}.')
    text = head + '\n\n' + table(results)
    print(text)
    if ns.write:
        doc = DOC.read_text()
        if BEGIN not in doc:
            doc += f'\n{BEGIN}\n{END}\n'
        before, rest = doc.split(BEGIN, 1)
        after = rest.split(END, 1)[1]
        DOC.write_text(before + BEGIN + '\n' + text + '\n' + END + after)
    return 0 if all(r['ok'] for runs in results.values() for r in runs) else 1


if __name__ == '__main__':
    sys.exit(main())
