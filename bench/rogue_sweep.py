"""
Rogue messages in lockstep over DDS: the wide seeded sweep of test/test_rogue.py.

    python bench/rogue_sweep.py [--seeds 1 40] [--count 6] [--duration 3]

Each seed is one lockstep flight (plant, baseline, augmenter as processes) of
the sweep's scenario with ``count`` single messages drawn from the seed
(test/rogue_flights.py: any input topic; stamped in the past or the future,
on or off the grid, far ahead, or a true duplicate of the loop's own; each at
its own moment, 10-90 % of the flight).  Every flight must finish and equal
the offline run to 1e-6 m.  Prints one line per flight, the (topic, stamp
kind) pairs covered and the count that failed; exit status 1 if any did.
"""

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'test'), str(ROOT)]

from rogue_flights import (describe, fly, INPUT_TOPICS, kinds_covered, ROGUE,  # noqa: E402
                           rogue_case, write_scenario)
from ros_harness import new_domain, Probe, Processes  # noqa: E402


def main(args=None) -> int:
    """Fly the sweep; return 1 if a flight stopped or differed from the offline run."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--seeds', nargs=2, type=int, default=[1, 40], metavar=('FIRST', 'LAST'))
    p.add_argument('--count', type=int, default=6, help='messages per flight')
    p.add_argument('--duration', type=float, default=3.0, help='flight (s of sample time)')
    ns = p.parse_args(args)
    start = time.monotonic()
    load = os.getloadavg()
    cases = {}
    failed = []
    with tempfile.TemporaryDirectory(prefix='rogue_') as tmp:
        for seed in range(ns.seeds[0], ns.seeds[1] + 1):
            folder = Path(tmp) / f'seed{seed}'
            folder.mkdir()
            path = write_scenario(folder, ns.duration)
            messages = rogue_case(seed, ns.count)
            cases[seed] = messages
            procs = Processes(new_domain(), folder)
            probe = Probe(procs.domain, name=ROGUE)
            try:
                result = fly(procs, probe, path, messages)
            finally:
                probe.close()
                procs.close()
            good = result.finished and result.error is not None and result.error < 1e-6
            if not good:
                failed.append(seed)
            shown = 'stopped' if not result.finished else (
                f'{result.samples[0]} of {result.samples[1]} samples' if result.error is None
                else f'{result.error:.1e} m')
            print(f'seed {seed}: {"ok" if good else "FAILED"} ({shown}): {describe(messages)}',
                  flush=True)
    covered = kinds_covered(cases)
    print(f'\n{len(cases)} flights, {sum(len(m) for m in cases.values())} messages, '
          f'{len(covered)} (topic, stamp kind) pairs of {len(INPUT_TOPICS) * 6}; '
          f'{len(failed)} failed {failed}; {time.monotonic() - start:.0f} s, load average '
          f'{load[0]:.1f} {load[1]:.1f} {load[2]:.1f} at the start')
    return 1 if failed else 0


if __name__ == '__main__':
    raise SystemExit(main())
