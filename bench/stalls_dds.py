"""
Stalls over DDS in real time: one node frozen (SIGSTOP/SIGCONT) during the thesis flight.

    python bench/stalls_dds.py [--nodes plant baseline augmenter] [--seconds 0.1 0.5 2]
                               [--moments early 'mass change' 'after push'] [--out FILE]

Each cell is two real-time flights of the thesis scenario cut to 13 s with plant,
baseline, augmenter and recorder as separate processes (test/fault_flights.py):
the baseline alone (adaptation_enabled false) and the new default, with the same
node frozen for the same time at the same flight time.  It gives the peak
|altitude - setpoint| over 3 s from the stall's start, ending before the push for
a stall before it (mm, from the bag; fault_flights.stall_window) for both and
the augmenter faults of the adaptive flight, and each flight's timing: the share
of the plant's steps whose answers came in later than one period, and how often
the augmenter's timing guard held u_a for answers beyond the delay margin (a
flight with poor timing is a flight of the machine, not of the stall).  Writes
the markdown table between the stall markers of docs/ROBUSTNESS.md (or
``--out``) and prints it.
"""

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'test'), str(ROOT)]

from doc_block import replace_block  # noqa: E402
from fault_flights import NODE_NAMES, scenario, stall_flight, STALL_MOMENTS  # noqa: E402

BEGIN = '<!-- BEGIN bench/stalls_dds.py: generated, edit the script instead -->'
END = '<!-- END bench/stalls_dds.py -->'


def cell(node: str, moment: str, seconds: float, tmp: Path, path: str) -> list:
    """Fly the pair of one cell; return its table cells."""
    at = STALL_MOMENTS[moment]
    out = {}
    for adaptation in (False, True):
        label = f'{node}_{moment.replace(" ", "_")}_{seconds:g}_{int(adaptation)}'
        out[adaptation] = stall_flight(tmp, label, path, node, at, seconds, adaptation)

    def mm(r) -> str:
        return f'{1e3 * r.peak:.1f}' if r.code == 0 else f'plant exit {r.code}'

    base, new = out[False], out[True]

    def timing(r) -> str:
        return f'{100 * r.late_share:.0f} % / {r.guard_trips}'

    verdict = ('ok' if new.code == 0 and new.peak <= 1.10 * base.peak + 1e-3 and not new.faults
               else 'WORSE')
    command = (f'`python bench/stalls_dds.py --nodes {node} --seconds {seconds:g} '
               f"--moments '{moment}'`")
    return [node, f'{seconds:g} s', f'{moment} ({at:g} s)', mm(base), mm(new),
            str(len(new.faults)), timing(base), timing(new), verdict, command]


def main(args=None) -> None:
    """Fly the selected matrix and write the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--nodes', nargs='+', default=list(NODE_NAMES), choices=NODE_NAMES)
    p.add_argument('--seconds', nargs='+', type=float, default=[0.1, 0.5, 2.0])
    p.add_argument('--moments', nargs='+', default=list(STALL_MOMENTS), choices=STALL_MOMENTS)
    p.add_argument('--out', type=Path, default=ROOT / 'docs' / 'ROBUSTNESS.md')
    ns = p.parse_args(args)
    start = time.monotonic()
    load = os.getloadavg()
    rows = []
    todo = [(node, seconds, moment) for seconds in ns.seconds for node in ns.nodes
            for moment in ns.moments]
    with tempfile.TemporaryDirectory(prefix='stalls_') as tmp:
        path = scenario(Path(tmp), 13.0)
        for node, seconds, moment in todo:
            rows.append(cell(node, moment, seconds, Path(tmp), path))
            print(' | '.join(rows[-1]), flush=True)
            # Written after every row, so a cut-short run keeps what it flew.
            write(ns.out, rows, len(todo), time.monotonic() - start, load)


def write(out: Path, rows: list, planned: int, elapsed: float, load: tuple) -> None:
    """Write the rows flown so far between the markers of ``out``."""
    header = ['node frozen', 'for', 'at', 'baseline alone (mm)', 'new default (mm)',
              'augmenter faults', 'late steps / guard trips, alone',
              'late steps / guard trips, default', 'within baseline + 10 %', 'reproduce']
    lines = [BEGIN, '| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    lines += ['', f'({len(rows)} of {planned} rows, {elapsed:.0f} s; load average '
              f'{load[0]:.1f} {load[1]:.1f} {load[2]:.1f} at the start.)', END]
    replace_block(out, BEGIN, END, '\n'.join(lines))


if __name__ == '__main__':
    main()
