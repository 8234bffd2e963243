"""
Latency, missed samples and CPU of the real-time loop against a bare rclpy relay.

    source scripts/env.sh
    python bench/loop_latency.py [--seconds 30] [--rates 250 1000] [--domain 163]

At each rate it runs, one after the other:

* ``loop``: the plant, baseline and augmenter executables in real time with the
  shipped parameters and a temporary scenario (the rate, a long duration,
  hover at 1 m, no disturbance);
* ``relay``: bench/relay_node.py plant/baseline/augmenter, the same three hops
  with no maths.

An observer process (``--role observer``, a node of its own) subscribes to
state, thrust/baseline and thrust/adaptive with qos.LOOP_QOS, like the
plant, and records the wall time (time.time_ns) of each callback.  Latency of a
sample is the arrival of its later answer minus the state's header stamp (the
plant's sample time on the system clock).  Everything runs under its own
ROS_DOMAIN_ID with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; the first 2 s after
every topic has delivered are discarded.  The table is printed and written
between the result markers of docs/BENCHMARKS.md (the rest of the file is kept).
"""

import argparse
import datetime
import json
import os
from pathlib import Path
import platform
import queue
import shlex
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mrac_altitude.core.units import NS_PER_S, seconds_to_ns
from mrac_altitude.nodes.main import run
from mrac_altitude.ros import messages as msgs, qos, topics
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / 'docs' / 'BENCHMARKS.md'
BEGIN = '<!-- loop_latency results: begin -->'
END = '<!-- loop_latency results: end -->'
WARMUP_S = 2.0
DRAIN_S = 0.5
TOPICS = (topics.STATE, topics.THRUST_BASELINE, topics.THRUST_ADAPTIVE)


# --- the observer (its own process) ------------------------------------------------
class Observer(Node):
    """Record the arrival of every state and thrust answer, keyed by stamp."""

    def __init__(self, seconds: float, out: str) -> None:
        """Subscribe like the plant; measure ``seconds`` after discovery and warm-up."""
        super().__init__('loop_latency_observer')
        self.seconds = seconds
        self.out = out
        self.arrivals: Dict[str, Dict[int, list]] = {t: {} for t in TOPICS}
        self.last_seq: Dict[str, int] = dict.fromkeys(TOPICS, 0)
        self.seq_gaps: Dict[str, int] = dict.fromkeys(TOPICS, 0)
        self.diagnostics: Dict[str, dict] = {}
        self.phase = 'discovery'
        self.first_ns: Dict[str, int] = {}
        self.window = [0, 0]
        self.pub_counts: Dict[str, int] = dict.fromkeys(TOPICS, 0)
        for topic in TOPICS:
            kind = Odometry if topic == topics.STATE else WrenchStamped
            self.create_subscription(kind, topic,
                                     lambda msg, info, topic=topic: self._on(topic, msg, info),
                                     qos.LOOP_QOS)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics,
                                 qos.DIAGNOSTICS_QOS)
        self.create_timer(0.05, self._phases)

    def _on(self, topic: str, msg, info) -> None:
        now = time.time_ns()
        self.first_ns.setdefault(topic, now)
        if self.phase not in ('measure', 'drain'):
            return
        if topic == topics.STATE and self.phase != 'measure':
            return
        seq = int(info.get('publication_sequence_number', 0) or 0)
        if seq and self.last_seq[topic] and seq > self.last_seq[topic] + 1:
            self.seq_gaps[topic] += seq - self.last_seq[topic] - 1
        self.last_seq[topic] = max(seq, self.last_seq[topic])
        stamp = msgs.stamp_to_ns(msg.header.stamp)
        # first arrival per stamp: [callback wall ns, rmw reception ns]
        self.arrivals[topic].setdefault(stamp, [now, int(info.get('received_timestamp', 0))])

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def _phases(self) -> None:
        now = time.time_ns()
        if self.phase in ('measure', 'drain'):      # another loop in the domain would show
            for topic in TOPICS:
                self.pub_counts[topic] = max(self.pub_counts[topic],
                                             self.count_publishers(topic))
        if self.phase == 'discovery' and len(self.first_ns) == len(TOPICS):
            self.phase = 'warmup'
            self.window[0] = now + seconds_to_ns(WARMUP_S)
        elif self.phase == 'warmup' and now >= self.window[0]:
            self.phase = 'measure'
            self.window[0] = now
            self._say('START')
        elif self.phase == 'measure' and now >= self.window[0] + seconds_to_ns(self.seconds):
            self.phase = 'drain'
            self.window[1] = now
            self._say('END')
        elif self.phase == 'drain' and now >= self.window[1] + seconds_to_ns(DRAIN_S):
            with open(self.out, 'w') as f:
                json.dump({'window': self.window, 'seq_gaps': self.seq_gaps,
                           'publishers': self.pub_counts,
                           'diagnostics': self.diagnostics,
                           'arrivals': {t: list(a.items()) for t, a in self.arrivals.items()}},
                          f)
            self._say('DONE')
            raise SystemExit(0)

    @staticmethod
    def _say(word: str) -> None:
        print(word, flush=True)


# --- processes ------------------------------------------------------------------------
def cpu_ticks(pid: int) -> int:
    """Return user + system clock ticks of a process (all threads) from /proc/<pid>/stat."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return int(fields[11]) + int(fields[12])       # utime, stime (fields 14, 15)


def machine_busy() -> tuple:
    """Return (busy, total) jiffies of all CPUs from /proc/stat."""
    with open('/proc/stat') as f:
        values = [int(v) for v in f.readline().split()[1:]]
    idle = values[3] + values[4]
    return sum(values) - idle, sum(values)


def stop(procs: Dict[str, subprocess.Popen], timeout: float = 5.0) -> None:
    """SIGINT every process still running, by pid; SIGKILL the ones left after ``timeout``."""
    for p in procs.values():
        if p.poll() is None:
            os.kill(p.pid, signal.SIGINT)
    deadline = time.monotonic() + timeout
    for p in procs.values():
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.kill(p.pid, signal.SIGKILL)
            p.wait()


def commands(kind: str, rate: float, scenario: str) -> Dict[str, List[str]]:
    """Return the command lines of the three nodes of a run."""
    py = [sys.executable]
    if kind == 'relay':
        relay = str(REPO / 'bench' / 'relay_node.py')
        return {'plant': py + [relay, 'plant', '--rate', f'{rate:g}'],
                'baseline': py + [relay, 'baseline'],
                'augmenter': py + [relay, 'augmenter']}
    params = ['--ros-args', '--params-file', str(REPO / 'config' / 'mrac_altitude.yaml')]
    return {'plant': py + ['-m', 'mrac_altitude', 'plant'] + params
            + ['-p', f'scenario:={scenario}', '-p', 'lockstep:=false'],
            'baseline': py + ['-m', 'mrac_altitude', 'baseline'] + params,
            'augmenter': py + ['-m', 'mrac_altitude', 'augmenter'] + params}


def write_scenario(path: Path, rate: float, seconds: float) -> None:
    """Write a hover scenario at ``rate`` lasting well beyond the run."""
    path.write_text(f'duration: {seconds + 600.0:g}\nrate_hz: {rate:g}\n'
                    'setpoint: [[0.0, 1.0]]\nmass: [[0.0, 1.51]]\n'
                    'disturbance: [[0.0, 0.0]]\n')


def run_once(kind: str, rate: float, seconds: float, env: dict, work: Path) -> dict:
    """Start one loop (or relay) and the observer, measure, stop them; return raw results."""
    scenario = work / f'scenario_{rate:g}.yaml'
    write_scenario(scenario, rate, seconds)
    out = work / f'{kind}_{rate:g}.json'
    procs: Dict[str, subprocess.Popen] = {}
    logs = []
    lines: queue.Queue = queue.Queue()
    try:
        for name, cmd in commands(kind, rate, str(scenario)).items():
            log = open(work / f'{kind}_{rate:g}_{name}.log', 'w')
            logs.append(log)
            procs[name] = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                           start_new_session=True)
        log = open(work / f'{kind}_{rate:g}_observer.log', 'w')
        logs.append(log)
        procs['observer'] = subprocess.Popen(
            [sys.executable, __file__, '--role', 'observer', '--seconds', str(seconds),
             '--out', str(out)], env=env, stdout=subprocess.PIPE, stderr=log, text=True,
            start_new_session=True)
        threading.Thread(target=lambda: [lines.put(s.strip()) for s in procs['observer'].stdout],
                         daemon=True).start()
        marks = {}
        deadline = time.monotonic() + seconds + 60.0
        while 'DONE' not in marks:
            dead = [n for n, p in procs.items() if p.poll() is not None and n != 'observer']
            if dead or procs['observer'].poll() not in (None, 0):
                raise RuntimeError(f'{kind} at {rate:g} Hz: {", ".join(dead) or "observer"} '
                                   f'exited early; logs in {work}')
            if time.monotonic() > deadline:
                raise RuntimeError(f'{kind} at {rate:g} Hz: no measurement; logs in {work}')
            try:
                word = lines.get(timeout=0.2)
            except queue.Empty:
                if procs['observer'].poll() == 0 and lines.empty() and 'DONE' not in marks:
                    raise RuntimeError(f'observer ended without DONE; logs in {work}')
                continue
            if word in ('START', 'END'):
                marks[word] = (time.monotonic(), machine_busy(),
                               {n: cpu_ticks(p.pid) for n, p in procs.items()})
            elif word == 'DONE':
                marks[word] = True
                procs['observer'].wait(10.0)
    finally:
        stop(procs)
        for log in logs:
            log.close()
    (t0, busy0, cpu0), (t1, busy1, cpu1) = marks['START'], marks['END']
    tck = os.sysconf('SC_CLK_TCK')
    raw = json.loads(out.read_text())
    raw['cpu_pct'] = {n: 100.0 * (cpu1[n] - cpu0[n]) / tck / (t1 - t0) for n in cpu0}
    raw['machine_busy_pct'] = 100.0 * (busy1[0] - busy0[0]) / max(1, busy1[1] - busy0[1])
    return raw


# --- analysis ----------------------------------------------------------------------
def analyse(raw: dict, rate: float) -> dict:
    """Compute latency percentiles (ms), missed samples and rates from the observer's records."""
    period_ns = NS_PER_S / rate
    arr = {t: {int(k): v for k, v in raw['arrivals'][t]} for t in TOPICS}
    start, end = raw['window']
    stamps = np.array(sorted(arr[topics.STATE]), dtype=np.int64)
    state_cb = np.array([arr[topics.STATE][s][0] for s in stamps], dtype=np.int64)
    nan = float('nan')

    def answer(topic: str, use: int) -> np.ndarray:
        return np.array([arr[topic].get(int(s), [nan, nan])[use] for s in stamps], dtype=float)

    both = np.fmax(answer(topics.THRUST_BASELINE, 0), answer(topics.THRUST_ADAPTIVE, 0))
    lost = (np.isnan(answer(topics.THRUST_BASELINE, 0))
            | np.isnan(answer(topics.THRUST_ADAPTIVE, 0)))
    both[lost] = nan
    both_rx = np.maximum(answer(topics.THRUST_BASELINE, 1), answer(topics.THRUST_ADAPTIVE, 1))
    lat = (both - stamps) / 1e6
    ok = ~lost
    q = (lambda x, p: float(np.percentile(x, p)) if x.size else nan)
    missed = lost | ((both - stamps) > period_ns)
    res = {
        'samples': int(stamps.size),
        'state_hz': stamps.size / ((end - start) / NS_PER_S),
        'p50': q(lat[ok], 50), 'p99': q(lat[ok], 99),
        'max': float(lat[ok].max()) if ok.any() else nan,
        'p99_rx': q(((both_rx - stamps) / 1e6)[ok & (both_rx > 0)], 99),
        'p50_from_state': q(((both - state_cb) / 1e6)[ok], 50),
        'p99_from_state': q(((both - state_cb) / 1e6)[ok], 99),
        'missed_from_state_pct': 100.0 * (lost | ((both - state_cb) > period_ns)).sum()
        / max(1, stamps.size),
        'stamp_to_state_p50': q((state_cb - stamps) / 1e6, 50),
        'stamp_to_state_max': float(((state_cb - stamps) / 1e6).max()) if stamps.size else nan,
        'missed': int(missed.sum()),
        'missed_pct': 100.0 * missed.sum() / max(1, stamps.size),
        'unanswered': int(lost.sum()),
        'seq_gaps': raw['seq_gaps'], 'publishers': raw['publishers'],
        'cpu_pct': raw['cpu_pct'],
        'machine_busy_pct': raw['machine_busy_pct'],
        'diagnostics': raw['diagnostics'],
    }
    if stamps.size > 1:      # does the stamp drift away from the wall clock over the run?
        first = stamps.size // 10 or 1
        res['stamp_drift_ms'] = float(np.median((state_cb - stamps)[-first:])
                                      - np.median((state_cb - stamps)[:first])) / 1e6
    return res


# --- report -------------------------------------------------------------------------
def machine_facts() -> Dict[str, str]:
    """Collect nproc, CPU model, date, kernel, Python, RMW and load."""
    model = 'unknown'
    with open('/proc/cpuinfo') as f:
        for line in f:
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    return {'date': datetime.datetime.now().astimezone().isoformat(timespec='seconds'),
            'nproc': str(os.cpu_count()), 'cpu': model,
            'kernel': platform.release(), 'python': platform.python_version(),
            'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
            'load average (1/5/15 min, at start)': ' '.join(
                f'{v:.2f}' for v in os.getloadavg())}


def table(results: Dict[float, Dict[str, dict]]) -> str:
    """Format all runs and the loop / relay ratios as markdown tables."""
    head = ('| rate Hz | run | samples | state Hz | p50 ms | p99 ms | max ms '
            '| missed (> 1 period) | unanswered (observer lost msgs) '
            '| from state arrival: p50 / p99 ms, missed | '
            'CPU plant / baseline / augmenter / observer % | machine busy % |')
    rows = [head, '|' + '---|' * (head.count('|') - 1)]
    for rate, runs in results.items():
        for kind, r in runs.items():
            cpu = ' / '.join(f"{r['cpu_pct'][n]:.0f}"
                             for n in ('plant', 'baseline', 'augmenter', 'observer'))
            rows.append(f"| {rate:g} | {kind} | {r['samples']} | {r['state_hz']:.1f} | "
                        f"{r['p50']:.3f} | {r['p99']:.3f} | {r['max']:.2f} | "
                        f"{r['missed']} ({r['missed_pct']:.2f} %) | {r['unanswered']} "
                        f"({sum(r['seq_gaps'].values())}) | {r['p50_from_state']:.3f} / "
                        f"{r['p99_from_state']:.3f}, {r['missed_from_state_pct']:.2f} % | "
                        f"{cpu} | {r['machine_busy_pct']:.0f} |")
    rows.append('')
    rows.append('| rate Hz | p99 loop / p99 relay | p50 loop / p50 relay | p99 from state '
                'arrival, loop / relay | CPU (3 nodes) loop / relay |')
    rows.append('|---|---|---|---|---|')
    for rate, runs in results.items():
        lo, re_ = runs['loop'], runs['relay']
        cpu = [sum(r['cpu_pct'][n] for n in ('plant', 'baseline', 'augmenter'))
               for r in (lo, re_)]
        rows.append(f"| {rate:g} | {lo['p99'] / re_['p99']:.1f} x | "
                    f"{lo['p50'] / re_['p50']:.1f} x | "
                    f"{lo['p99_from_state'] / re_['p99_from_state']:.1f} x | "
                    f'{cpu[0] / cpu[1]:.1f} x |')
    return '\n'.join(rows)


def details(results: Dict[float, Dict[str, dict]]) -> str:
    """List the secondary numbers: stamp drift, observer losses, the nodes' own counters."""
    out = []
    for rate, runs in results.items():
        for kind, r in runs.items():
            gaps = ', '.join(f'{t} {n}' for t, n in r['seq_gaps'].items())
            out.append(f'- {rate:g} Hz {kind}: stamp -> state arrival p50 '
                       f"{r['stamp_to_state_p50']:.3f} ms, max {r['stamp_to_state_max']:.2f} ms, "
                       f"drift over the run {r.get('stamp_drift_ms', float('nan')):.2f} ms; "
                       f"p99 on the rmw reception time {r['p99_rx']:.3f} ms; "
                       f'messages the observer lost (sequence gaps): {gaps}')
            crowded = {t: n for t, n in r['publishers'].items() if n != 1}
            if crowded:
                out.append(f'  - WARNING: publishers per topic not 1 (another graph in the '
                           f'domain?): {crowded}')
            for name, values in sorted(r['diagnostics'].items()):
                keep = {k: v for k, v in values.items()
                        if k.startswith(('stale', 'rejected', 'unmatched', 'state_gaps',
                                         'rate_hz', 'sample'))}
                if keep:
                    out.append(f'  - `{name}` diagnostics at the end: ' + ', '.join(
                        f'{k} {v}' for k, v in sorted(keep.items())))
    return '\n'.join(out)


def write_doc(text: str) -> None:
    """Put ``text`` between the markers of docs/BENCHMARKS.md (make the file if needed)."""
    block = f'{BEGIN}\n{text}\n{END}'
    if DOC.exists() and BEGIN in DOC.read_text() and END in DOC.read_text():
        old = DOC.read_text()
        new = old[:old.index(BEGIN)] + block + old[old.index(END) + len(END):]
    else:
        DOC.parent.mkdir(parents=True, exist_ok=True)
        new = f'# Benchmarks\n\n## Loop latency (`bench/loop_latency.py`)\n\n{block}\n'
    DOC.write_text(new)


def main_bench(ns: argparse.Namespace) -> int:
    """Run every rate, loop then relay; print and record the table."""
    env = os.environ.copy()
    env['ROS_DOMAIN_ID'] = str(ns.domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(REPO), env.get('PYTHONPATH')) if p)
    env['PYTHONUNBUFFERED'] = '1'
    facts = machine_facts()
    command = 'python bench/loop_latency.py ' + ' '.join(shlex.quote(a) for a in sys.argv[1:])
    results: Dict[float, Dict[str, dict]] = {}
    with tempfile.TemporaryDirectory(prefix='loop_latency_') as tmp:
        work = Path(ns.keep_logs) if ns.keep_logs else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for rate in ns.rates:
            for kind in ('loop', 'relay'):
                print(f'{kind} at {rate:g} Hz for {ns.seconds:g} s ...', file=sys.stderr,
                      flush=True)
                results.setdefault(rate, {})[kind] = analyse(
                    run_once(kind, rate, ns.seconds, env, work), rate)
    text = '\n'.join([
        f'Command (from the repository root, after `source scripts/env.sh`): `{command}`',
        '', 'Machine: ' + '; '.join(f'{k} {v}' for k, v in facts.items()) + '.', '',
        f'{ns.seconds:g} s measured per run after discovery and {WARMUP_S:g} s of warm-up, '
        f'ROS_DOMAIN_ID {ns.domain}, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.  Latency = '
        'arrival of the later of the two answers at the observer minus the state stamp.', '',
        table(results), '', details(results)])
    print(text)
    if not ns.no_doc:
        write_doc(text)
        print(f'\nwritten to {DOC}', file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Build the command-line interface."""
    p = argparse.ArgumentParser(prog='loop_latency', description=__doc__.split('\n')[1])
    p.add_argument('--seconds', type=float, default=30.0, help='measured seconds per run')
    p.add_argument('--rates', type=float, nargs='+', default=[250.0, 1000.0])
    p.add_argument('--domain', type=int, default=163, help='ROS_DOMAIN_ID of the runs')
    p.add_argument('--keep-logs', default='', help='keep node logs and raw records here')
    p.add_argument('--no-doc', action='store_true', help='do not update docs/BENCHMARKS.md')
    p.add_argument('--role', choices=('bench', 'observer'), default='bench',
                   help=argparse.SUPPRESS)
    p.add_argument('--out', help=argparse.SUPPRESS)
    return p


def main(args: Optional[List[str]] = None) -> int:
    """Run the benchmark, or (``--role observer``) be its observer."""
    ns = build_parser().parse_args(args)
    if ns.role == 'observer':
        return run(lambda: Observer(ns.seconds, ns.out), sys.argv[:1])
    return main_bench(ns)


if __name__ == '__main__':
    raise SystemExit(main())
