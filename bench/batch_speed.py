"""
Speed of the vectorised batch simulator on the 20 s thesis scenario at 250 Hz.

    python bench/batch_speed.py [--counts 100 300 1000 3000 10000] [--repeat 2]
        [--workers 1] [--model linear] [--delays 0.012] [--drop 0.1]

Each run gets its own mass and disturbance (drawn), adaptation on; with
--delays each also gets answer delays (u_a and u_b, each drawn uniform in
0..DELAYS s) and with --drop that share of u_a answers lost (the ``faults``
keys, as 11_delays.yaml).  Prints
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


def make_runs(count: int, model: str, seed: int = 0, delays: float = 0.0,
              drop: float = 0.0) -> list:
    """Thesis-like runs with a drawn mass change and disturbance step (and faults)."""
    rng = np.random.default_rng(seed)
    fault_rng = np.random.default_rng([seed, 1])
    runs = []
    for i in range(count):
        m1 = float(rng.uniform(1.2, 2.2))
        d = float(rng.uniform(0.0, 60.0))
        data = {'duration': 20.0, 'rate_hz': 250.0, 'setpoint': [[0.0, 1.0]], 'model': model,
                'mass': [[0.0, 1.51], [5.0, 1.51], [7.0, m1]],
                'disturbance': [[0.0, 0.0], [10.0, 0.0], [10.0, -d]]}
        if delays or drop:
            data['faults'] = {'adaptive_delay': float(fault_rng.uniform(0.0, delays)),
                              'baseline_delay': float(fault_rng.uniform(0.0, delays)),
                              'adaptive_drop': drop, 'seed': i}
        runs.append(BatchRun(parse_scenario(data)))
    return runs


def timed(count: int, model: str, delays: float = 0.0, drop: float = 0.0) -> float:
    """Wall time (s) of one batch of count runs."""
    runs = make_runs(count, model, delays=delays, drop=drop)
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
    p.add_argument('--delays', type=float, default=0.0,
                   help='largest answer delay (s) drawn per run for u_a and u_b (0: none)')
    p.add_argument('--drop', type=float, default=0.0, help='share of u_a answers lost')
    ns = p.parse_args()
    faults = (ns.delays, ns.drop)
    print(f'load average before: {os.getloadavg()}')
    print('| runs per batch | wall time (s) | runs/s (1 process) |')
    print('|---:|---:|---:|')
    for count in ns.counts:
        best = min(timed(count, ns.model, *faults) for _ in range(ns.repeat))
        print(f'| {count} | {best:.2f} | {count / best:.0f} |', flush=True)
    if ns.workers > 1:
        count = ns.counts[-1]
        t0 = time.perf_counter()
        with ProcessPoolExecutor(ns.workers) as pool:
            list(pool.map(timed, [count] * ns.workers, [ns.model] * ns.workers,
                          [ns.delays] * ns.workers, [ns.drop] * ns.workers))
        wall = time.perf_counter() - t0
        print(f'{ns.workers} processes x {count} runs: {wall:.2f} s, '
              f'{ns.workers * count / wall:.0f} runs/s')
    print(f'load average after: {os.getloadavg()}')


if __name__ == '__main__':
    main()
