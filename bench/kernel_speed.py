"""
Old against new in one invocation: the scalar thesis run and the batch simulator.

    python bench/kernel_speed.py [--old-ref main] [--rounds 2] [--count 10000]
        [--workers 2] [--scalar-repeat 5]

Extracts ``mrac_altitude`` of git ref ``--old-ref`` (``git archive``) into a
temporary directory and runs, alternately in fresh processes with that tree or
this worktree first on PYTHONPATH (old, new, old, new, ...):

* **scalar**: ``simulate`` of config/scenarios/thesis.yaml (20 s at 250 Hz), best
  of ``--scalar-repeat`` in one process, in CPU seconds (``time.process_time``:
  less sensitive than wall time to other processes on a loaded machine);
* **batch**: bench/batch_speed.py's runs (thesis-like, drawn mass and push),
  ``--workers`` processes of ``--count`` runs each at once: runs/s over the
  wall time, and over the CPU time of the slowest worker (x workers).

Prints one row per side and round, the best of each side and new/old ratios,
with the load average (``os.getloadavg``) before and after each measurement.
Results: docs/BENCHMARKS.md.
"""

import argparse
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parent.parent

SCALAR = """
import time
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
sc = load_scenario({thesis!r})
simulate(sc)
best = min((lambda t0: (simulate(sc), time.process_time() - t0)[1])(time.process_time())
           for _ in range({repeat}))
print(best)
"""

BATCH = """
from concurrent.futures import ProcessPoolExecutor
import sys, time
sys.path.insert(0, {bench!r})
from batch_speed import make_runs
from mrac_altitude.core.batch import simulate_batch


def cpu_seconds(count):
    runs = make_runs(count, 'linear')
    t0 = time.process_time()
    simulate_batch(runs)
    return time.process_time() - t0


if __name__ == '__main__':
    with ProcessPoolExecutor({workers}) as pool:
        pool.submit(cpu_seconds, 10).result()
        t0 = time.perf_counter()
        cpu = list(pool.map(cpu_seconds, [{count}] * {workers}))
        wall = time.perf_counter() - t0
    print({workers} * {count} / wall, {workers} * {count} / max(cpu))
"""


def run(tree: Path, code: str) -> list:
    """Run code with tree first on PYTHONPATH; return the floats it prints."""
    env = dict(os.environ, PYTHONPATH=f'{tree}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    out = subprocess.run([sys.executable, '-c', code], env=env, check=True,
                         capture_output=True, text=True, cwd=tree)
    return [float(v) for v in out.stdout.split()]


def ratio(a: float, b: float) -> str:
    """Return a / b as 'x1.23' ('n/a' without b)."""
    return f'x{a / b:.2f}' if b else 'n/a'


def main() -> None:
    """Extract the old tree, alternate old and new, print the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--old-ref', default='main')
    p.add_argument('--rounds', type=int, default=2)
    p.add_argument('--count', type=int, default=10000)
    p.add_argument('--workers', type=int, default=2)
    p.add_argument('--scalar-repeat', type=int, default=5)
    p.add_argument('--scalar-only', action='store_true', help='skip the batch')
    ns = p.parse_args()
    thesis = str(ROOT / 'config' / 'scenarios' / 'thesis.yaml')
    scalar = SCALAR.format(thesis=thesis, repeat=ns.scalar_repeat)
    batch = BATCH.format(bench=str(ROOT / 'bench'), workers=ns.workers, count=ns.count)
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp)
        archive = subprocess.run(['git', '-C', str(ROOT), 'archive', ns.old_ref, 'mrac_altitude'],
                                 check=True, capture_output=True).stdout
        subprocess.run(['tar', '-x', '-C', str(old)], input=archive, check=True)
        sides = {f'old ({ns.old_ref})': old, 'new (this tree)': ROOT}
        best = {name: [math.inf, 0.0, 0.0] for name in sides}
        print(f'| round | code | thesis simulate, CPU (s) | batch {ns.workers} x {ns.count}: '
              'runs/s wall | runs/s per CPU s x workers | load before -> after |')
        print('|---:|---|---:|---:|---:|---|')
        for r in range(ns.rounds):
            for name, tree in sides.items():
                before = os.getloadavg()[0]
                (scalar_s,) = run(tree, scalar)
                wall, cpu = (math.nan, math.nan) if ns.scalar_only else run(tree, batch)
                after = os.getloadavg()[0]
                b = best[name]
                b[0] = min(b[0], scalar_s)
                b[1] = max(b[1], wall) if wall == wall else b[1]
                b[2] = max(b[2], cpu) if cpu == cpu else b[2]
                print(f'| {r + 1} | {name} | {scalar_s:.3f} | {wall:.0f} | {cpu:.0f} | '
                      f'{before:.2f} -> {after:.2f} |', flush=True)
    (o_s, o_w, o_c), (n_s, n_w, n_c) = best.values()
    print(f'\nbest: old {o_s:.3f} s, {o_w:.0f} / {o_c:.0f} runs/s; new {n_s:.3f} s, '
          f'{n_w:.0f} / {n_c:.0f} runs/s; new/old: scalar time {ratio(n_s, o_s)}, '
          f'batch wall rate {ratio(n_w, o_w)}, per CPU second {ratio(n_c, o_c)}')


if __name__ == '__main__':
    main()
