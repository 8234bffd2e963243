"""
Speed of the vectorised batch simulator on the 20 s thesis scenario at 250 Hz.

    python bench/batch_speed.py [--counts 100 300 1000 3000 10000] [--repeat 2]
        [--workers 1] [--model linear]

Each run gets its own mass and disturbance (drawn), adaptation on.  Prints
runs per second per run count (best of --repeat), single process; with
--workers W it also runs W processes at once, each a batch of the largest
count, and prints the combined rate.  Results: docs/CAMPAIGNS.md.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import os
import time

from mrac_altitude.core.batch import BatchRun, simulate_batch
from mrac_altitude.core.scenario import parse_scenario
import numpy as np


def make_runs(count: int, model: str, seed: int = 0) -> list:
    """Thesis-like runs with a drawn mass change and disturbance step."""
    rng = np.random.default_rng(seed)
    runs = []
    for _ in range(count):
        m1 = float(rng.uniform(1.2, 2.2))
        d = float(rng.uniform(0.0, 60.0))
        runs.append(BatchRun(parse_scenario({
            'duration': 20.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]], 'model': model,
            'mass': [[0.0, 1.51], [5.0, 1.51], [7.0, m1]],
            'disturbance': [[0.0, 0.0], [10.0, 0.0], [10.0, -d]]})))
    return runs


def timed(count: int, model: str) -> float:
    """Wall time (s) of one batch of count runs."""
    runs = make_runs(count, model)
    t0 = time.perf_counter()
    simulate_batch(runs)
    return time.perf_counter() - t0


def main() -> None:
    """Run the benchmark and print a table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--counts', type=int, nargs='+', default=[100, 300, 1000, 3000, 10000])
    p.add_argument('--repeat', type=int, default=2)
    p.add_argument('--workers', type=int, default=1)
    p.add_argument('--model', default='linear', choices=('linear', 'nonlinear'))
    ns = p.parse_args()
    print(f'load average before: {os.getloadavg()}')
    print('| runs per batch | wall time (s) | runs/s (1 process) |')
    print('|---:|---:|---:|')
    for count in ns.counts:
        best = min(timed(count, ns.model) for _ in range(ns.repeat))
        print(f'| {count} | {best:.2f} | {count / best:.0f} |', flush=True)
    if ns.workers > 1:
        count = ns.counts[-1]
        t0 = time.perf_counter()
        with ProcessPoolExecutor(ns.workers) as pool:
            list(pool.map(timed, [count] * ns.workers, [ns.model] * ns.workers))
        wall = time.perf_counter() - t0
        print(f'{ns.workers} processes x {count} runs: {wall:.2f} s, '
              f'{ns.workers * count / wall:.0f} runs/s')
    print(f'load average after: {os.getloadavg()}')


if __name__ == '__main__':
    main()
