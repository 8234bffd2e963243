"""
Wall time of the lockstep thesis flight, separate processes and composed, beside a bare relay.

    source scripts/env.sh     # from the repository root
    python bench/lockstep_speed.py [--repeat 3] [--domain 64] [--no-doc]
        [--only 'loop composed + recorder' 'relay composed'] [--old-ref main]

One command, every configuration, interleaved (one of each per repetition, so
a load change hits all of them alike):

* ``loop``: ``bringup --lockstep --exit-at-end`` on the shipped thesis scenario
  (20 s, 250 Hz, 5001 samples), one process per node or ``--composed``, with
  and without ``--record`` (the package's recorder, every interface topic);
* ``relay``: ``bench/relay_node.py`` in lockstep, 5001 samples, the same three
  hops, topics, types and QoS with no maths and no telemetry, in the same
  layout, with and without the recorder (of its three topics);
* ``real time``: ``bringup --exit-at-end`` at 250 Hz (separate and composed),
  the plant's count of samples whose answers were not in within one period.

Flight time: the plant's log line of its first sample to that of its last
(``time.monotonic`` inside the plant, so start-up and shutdown are excluded);
total: the command's wall time from start to exit.  Each process runs under
``--domain`` with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.  The table is printed
and written between the result markers of docs/BENCHMARKS.md.

``--only`` runs the named configurations alone.  ``--old-ref REF`` also runs
each of them on git ref REF (``git archive`` into a temporary directory), old
right before new, and prints old against new with the load average beside
each run instead of writing the doc.
"""

import argparse
import datetime
import os
from pathlib import Path
import re
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

from doc_block import replace_block

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / 'docs' / 'BENCHMARKS.md'
BEGIN = '<!-- lockstep_speed results: begin -->'
END = '<!-- lockstep_speed results: end -->'
FLIGHT_S = 20.0
CONFIGURATIONS = tuple(f'{kind} {layout}{rec}' for layout in ('separate', 'composed')
                       for kind in ('loop', 'relay') for rec in ('', ' + recorder'))
"""The lockstep configurations (``commands``)."""
STAMP = re.compile(r'\[(\d+\.\d+)\]')
FINISHED = re.compile(r'finished after (\d+) samples in ([\d.]+) s of wall time; answers late '
                      r'\(not in within one period\) at (\d+) of (\d+) steps')


def machine_busy() -> tuple:
    """Return (busy, total) jiffies of all CPUs from /proc/stat."""
    with open('/proc/stat') as f:
        values = [int(v) for v in f.readline().split()[1:]]
    idle = values[3] + values[4]
    return sum(values) - idle, sum(values)


def _stamp(line: str) -> Optional[float]:
    m = STAMP.search(line)
    return float(m.group(1)) if m else None


def run_command(cmd: List[str], env: dict, log: Path, timeout: float) -> dict:
    """Run one configuration; return total wall time, flight time and the plant's counts."""
    start = time.monotonic()
    usage0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with log.open('w') as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True, cwd=log.parent)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        finally:
            total = time.monotonic() - start
            try:
                os.killpg(proc.pid, signal.SIGKILL)      # anything left in the group
            except ProcessLookupError:
                pass
            proc.wait()
    usage1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (usage1.ru_utime + usage1.ru_stime) - (usage0.ru_utime + usage0.ru_stime)
    text = log.read_text()
    first = next((_stamp(ln) for ln in text.splitlines()
                  if 'first sample' in ln), None)
    last = next((_stamp(ln) for ln in text.splitlines()
                 if 'finished after' in ln), None)
    res = {'code': proc.returncode, 'total': total, 'cpu': cpu,
           'flight': (last - first) if first and last else float('nan')}
    m = FINISHED.search(text)
    if m:
        res.update(samples=int(m.group(1)), late=int(m.group(3)), steps=int(m.group(4)))
    return res


def commands(work: Path, rep: int, repo: Path = REPO) -> Dict[str, List[str]]:
    """Return the command of every configuration (the bag folders are new each time)."""
    py = sys.executable
    bringup = [py, '-m', 'mrac_altitude', 'bringup', '--lockstep', '--exit-at-end',
               '--timeout', '300']
    relay = [py, str(repo / 'bench' / 'relay_node.py')]

    def bag(name: str) -> str:
        path = work / f'bag_{name}_{rep}{"_" + repo.name if repo != REPO else ""}'
        shutil.rmtree(path, ignore_errors=True)
        return str(path)

    sep_relay = ' & '.join(' '.join(relay + r) for r in (['baseline'], ['augmenter']))
    rec = [py, '-m', 'mrac_altitude', 'recorder', '--ros-args', '-p',
           '"topics:=[state, thrust/baseline, thrust/adaptive]"', '-p']
    return {
        'loop separate': bringup,
        'loop separate + recorder': bringup + ['--record', bag('loop_sep')],
        'loop composed': bringup + ['--composed'],
        'loop composed + recorder': bringup + ['--composed', '--record', bag('loop_comp')],
        'relay separate': ['bash', '-c', f'{sep_relay} & {" ".join(relay)} plant --lockstep; '
                           'kill -INT $(jobs -p); wait'],
        'relay separate + recorder': ['bash', '-c', f'{sep_relay} & '
                                      f'{" ".join(rec)} output:={bag("relay_sep")} & '
                                      f'{" ".join(relay)} plant --lockstep --wait-recorder; '
                                      'kill -INT $(jobs -p); wait'],
        'relay composed': relay + ['composed', '--lockstep'],
        'relay composed + recorder': relay + ['composed', '--lockstep', '--record',
                                              bag('relay_comp')],
    }


def realtime_commands() -> Dict[str, List[str]]:
    """Return the real-time (250 Hz, 20 s thesis flight) runs of both layouts."""
    base = [sys.executable, '-m', 'mrac_altitude', 'bringup', '--exit-at-end', '--timeout', '300']
    return {'real time separate': base, 'real time composed': base + ['--composed']}


def run_env(repo: Path, domain: int) -> dict:
    """Return the environment of a run with ``repo`` first on PYTHONPATH."""
    env = os.environ.copy()
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', PYTHONPATH=str(repo) + os.pathsep
               + env.get('PYTHONPATH', ''))
    return env


def old_against_new(ns: argparse.Namespace, work: Path) -> int:
    """Run each chosen configuration on ``--old-ref`` and on this tree, old first; print."""
    old = work / 'old_tree'
    old.mkdir()
    archive = subprocess.run(['git', '-C', str(REPO), 'archive', ns.old_ref], check=True,
                             capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(old)], input=archive, check=True)
    sides = {f'old ({ns.old_ref})': old, 'new (this tree)': REPO}
    rows = []
    for rep in range(ns.repeat):
        for name in ns.only:
            for side, repo in sides.items():
                cmd = commands(work, rep, repo)[name]
                log = work / f'{name.replace(" ", "_").replace("+", "rec")}_{rep}_{repo.name}.log'
                load = os.getloadavg()[0]
                res = run_command(cmd, run_env(repo, ns.domain), log, ns.timeout)
                rows.append((name, side, res, load, os.getloadavg()[0]))
                print(f'{name}, {side} #{rep + 1}: flight {res["flight"]:.2f} s, CPU '
                      f'{res["cpu"]:.2f} s, exit {res["code"]}, load {load:.2f} -> '
                      f'{rows[-1][4]:.2f}', file=sys.stderr, flush=True)
    print('| configuration | code | flight s (x real time) | CPU s | load before -> after |')
    print('|---|---|---:|---:|---|')
    for name, side, res, before, after in rows:
        print(f'| {name} | {side} | {res["flight"]:.2f} ({FLIGHT_S / res["flight"]:.1f}x) | '
              f'{res["cpu"]:.2f} | {before:.2f} -> {after:.2f} |')
    for name in ns.only:
        best = {side: _best([r for n, s, r, _, _ in rows if n == name and s == side], 'flight')
                for side in sides}
        o, n = best.values()
        print(f'{name}: best flight old {o:.2f} s, new {n:.2f} s, new/old x{n / o:.2f}')
    return 0


def main_bench(ns: argparse.Namespace) -> int:
    """Run every configuration ``--repeat`` times, interleaved; print and write the table."""
    env = run_env(REPO, ns.domain)
    work = Path(ns.keep_logs) if ns.keep_logs else Path(tempfile.mkdtemp(prefix='lss_'))
    work.mkdir(parents=True, exist_ok=True)
    if ns.old_ref:
        try:
            return old_against_new(ns, work)
        finally:
            if not ns.keep_logs:
                shutil.rmtree(work, ignore_errors=True)
    load0 = os.getloadavg()
    busy0 = machine_busy()
    results: Dict[str, List[dict]] = {}
    for rep in range(ns.repeat):
        runs = dict(commands(work, rep))
        if ns.only:
            runs = {name: runs[name] for name in ns.only}
        elif not ns.no_realtime:
            runs.update(realtime_commands())
        for name, cmd in runs.items():
            log = work / f'{name.replace(" ", "_").replace("+", "rec")}_{rep}.log'
            res = run_command(cmd, env, log, ns.timeout)
            results.setdefault(name, []).append(res)
            print(f'{name} #{rep + 1}: flight {res["flight"]:.2f} s, total '
                  f'{res["total"]:.2f} s, CPU {res["cpu"]:.2f} s, exit {res["code"]}'
                  + (f', late {res["late"]}/{res["steps"]}' if 'late' in res else ''),
                  file=sys.stderr, flush=True)
        busy1 = machine_busy()      # the doc is rewritten after every repetition
        busy = 100.0 * (busy1[0] - busy0[0]) / max(1, busy1[1] - busy0[1])
        ns.done = rep + 1
        text = report(results, ns, load0, os.getloadavg(), busy)
        if not ns.no_doc:
            write_doc(text)
            print(f'written to {DOC}', file=sys.stderr)
    print(text)
    if not ns.keep_logs:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def _med(runs: List[dict], key: str) -> float:
    values = [r[key] for r in runs if r['code'] == 0 and r[key] == r[key]]
    return statistics.median(values) if values else float('nan')


def _best(runs: List[dict], key: str) -> float:
    values = [r[key] for r in runs if r['code'] == 0 and r[key] == r[key]]
    return min(values) if values else float('nan')


def _range(runs: List[dict], key: str) -> str:
    values = [r[key] for r in runs if r['code'] == 0 and r[key] == r[key]]
    return f'{min(values):.2f}-{max(values):.2f}' if values else 'failed'


def report(results: Dict[str, List[dict]], ns, load0, load1, busy: float) -> str:
    """Format the runs, the ratios and the goals as markdown."""
    facts = (f"date {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}; "
             f'nproc {os.cpu_count()}; load average (1/5/15 min) at start '
             f'{" ".join(f"{v:.1f}" for v in load0)}, at end '
             f'{" ".join(f"{v:.1f}" for v in load1)}; machine busy over the runs {busy:.0f} %')
    lines = [f'Command (from the repository root, after `source scripts/env.sh`): '
             f'`python bench/lockstep_speed.py --repeat {ns.repeat}` ({ns.done} of {ns.repeat} '
             'repetitions done)', '', f'Machine: {facts}.',
             '', 'Lockstep thesis flight (5001 samples, 20 s of flight). Median of the '
             "runs (range in brackets); flight = first to last sample in the plant's log, "
             "total = the command's wall time with start-up and shutdown, CPU = user + "
             'system seconds of all its processes (what a loaded machine cannot inflate '
             'the way it inflates wall time).', '',
             '| configuration | loop flight s | loop total s | loop CPU s | relay flight s '
             '| relay CPU s | loop / relay (flight, median / best) | loop / relay (CPU) '
             '| x real time (loop flight, median / best) |',
             '|---|---|---|---|---|---|---|---|---|']
    for layout in ('separate', 'composed'):
        for rec in ('', ' + recorder'):
            loop = results.get(f'loop {layout}{rec}', [])
            relay = results.get(f'relay {layout}{rec}', [])
            lf, rf = _med(loop, 'flight'), _med(relay, 'flight')
            lb, rb = _best(loop, 'flight'), _best(relay, 'flight')
            lc, rc = _med(loop, 'cpu'), _med(relay, 'cpu')
            lines.append(f'| {layout}{rec} | {lf:.2f} ({_range(loop, "flight")}) | '
                         f'{_med(loop, "total"):.2f} | {lc:.2f} | '
                         f'{rf:.2f} ({_range(relay, "flight")}) | {rc:.2f} | '
                         f'{lf / rf:.2f} / {lb / rb:.2f} | {lc / rc:.2f} | '
                         f'{FLIGHT_S / lf:.1f} / {FLIGHT_S / lb:.1f} |')
    rt = {k: v for k, v in results.items() if k.startswith('real time')}
    if rt:
        lines += ['', 'Real time, 250 Hz thesis flight (the plant counts a step whose answers '
                  'to the previous sample were not in within one period):', '',
                  '| layout | answered within one period (per run) |', '|---|---|']
        for name, runs in rt.items():
            shares = [f'{100.0 * (1 - r["late"] / r["steps"]):.2f} %' for r in runs
                      if 'late' in r]
            lines.append(f'| {name[len("real time "):]} | {", ".join(shares) or "failed"} |')
    return '\n'.join(lines)


def write_doc(text: str) -> None:
    """Replace the block between the markers in docs/BENCHMARKS.md (append if missing)."""
    replace_block(DOC, BEGIN, END, f'{BEGIN}\n{text}\n{END}', default='# Benchmarks\n')


def build_parser() -> argparse.ArgumentParser:
    """Build the command-line interface."""
    p = argparse.ArgumentParser(prog='lockstep_speed', description=__doc__.split('\n')[1])
    p.add_argument('--repeat', type=int, default=3, help='runs of every configuration')
    p.add_argument('--domain', type=int, default=64, help='ROS_DOMAIN_ID of the runs')
    p.add_argument('--timeout', type=float, default=400.0, help='per run (s)')
    p.add_argument('--no-realtime', action='store_true', help='skip the real-time runs')
    p.add_argument('--keep-logs', default='', help='keep the logs (and bags) here')
    p.add_argument('--no-doc', action='store_true', help='do not update docs/BENCHMARKS.md')
    p.add_argument('--only', nargs='+', default=[], choices=CONFIGURATIONS,
                   metavar='CONFIGURATION', help='run only these lockstep configurations')
    p.add_argument('--old-ref', default='', help='also run --only on this git ref, old first')
    return p


def main(args: Optional[List[str]] = None) -> int:
    """Run the benchmark."""
    ns = build_parser().parse_args(args)
    if ns.old_ref and not ns.only:
        ns.only = ['loop composed + recorder', 'relay composed']
    return main_bench(ns)


if __name__ == '__main__':
    raise SystemExit(main())
