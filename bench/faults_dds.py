"""
Real-time faults over DDS, full thesis flight, three augmenter configurations.

    python bench/faults_dds.py [--fault hog|kill|cut|all] [--out DIR]

Columns: the baseline alone (adaptation_enabled false); the timing guard kept out
of the way (delay_margin 10 s, guard_resume_after 0, transition_time 0: the
adaptive term always on, switched at once, as before the guard); the new
default.  Each row is one flight of the 20 s thesis scenario in real time with
plant, baseline, augmenter and recorder as processes; the numbers come from the
bag.  Uses test/fault_flights.py (the machinery of test/test_faults_dds.py).
Needs root for the link cut (network namespaces).
"""

import argparse
from pathlib import Path
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'test'), str(ROOT)]

from fault_flights import (baseline_answer_lag, Flight, Hog,  # noqa: E402
                           largest_thrust_step, NETNS_ENV, peak_deviation, PUSH_AT, scenario,
                           VethPair)
import numpy as np  # noqa: E402
from ros_harness import new_domain, stop_processes  # noqa: E402

CONFIGS = {
    'baseline alone': ['-p', 'adaptation_enabled:=false'],
    'guard off': ['-p', 'delay_margin:=10.0', '-p', 'guard_resume_after:=0.0',
                  '-p', 'transition_time:=0.0'],
    'new default': [],
}
HOVER = ('-p', 'initial_altitude:=1.0')


def fly(flight, path, aug, during=None, plant=()):
    """Fly once; return (columns, the flight's bag), columns None when the plant failed."""
    try:
        flight.start_loop(path, aug, plant)
        if during is not None:
            during(flight)
        code = flight.finish(120.0)
    finally:
        stop_processes(flight.everything)
    return (flight.columns() if code == 0 else None), flight.bag


def row(flown, t_lost=None, t_back=None):
    """
    Return the table cells of one flight.

    After the fault's own cells: the mean lag of the baseline answers the plant
    applied from the push on (how late this flight's answers were; the peak grows
    with it), and the mean u_a over the last 4 s (about 8.2 N when u_a is back).
    """
    cols, bag = flown
    if cols is None:
        return ['diverged (plant stopped)'] * (3 if t_lost is None else 5)
    cells = [f'{1e3 * peak_deviation(cols, PUSH_AT):.1f} mm']
    if t_lost is not None:
        cells += [f'{1e3 * peak_deviation(cols, t_lost, t_back):.1f} mm',
                  f'{largest_thrust_step(cols, t_back):.2f} N']
    tail = cols['t'] >= cols['t'][-1] - 4.0
    cells += [f'{1e3 * baseline_answer_lag(bag, PUSH_AT):.1f} ms',
              f'{float(np.mean(cols["thrust_adaptive"][tail])):.2f} N']
    return cells


def main() -> int:
    """Run the chosen faults and print Markdown tables."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--fault', choices=('hog', 'kill', 'cut', 'all'), default='all')
    p.add_argument('--out', default=None, help='keep flights here (default: a temp dir)')
    a = p.parse_args()
    tmp = Path(a.out or tempfile.mkdtemp(prefix='faults_dds_'))
    tmp.mkdir(parents=True, exist_ok=True)
    path = scenario(tmp, 20.0)
    faults = ('hog', 'kill', 'cut') if a.fault == 'all' else (a.fault,)
    for fault in faults:
        print(f'\n### {fault}\n')
        extra = ' | baseline answers late by, mean | u_a over the last 4 s |'
        if fault == 'hog':
            print('| configuration | peak deviation after the push' + extra
                  + '\n|---|---:|---:|---:|')
        else:
            print('| configuration | peak deviation after the push | peak while u_a is away '
                  '| largest thrust step after its return' + extra
                  + '\n|---|---:|---:|---:|---:|---:|')
        for name, aug in CONFIGS.items():
            label = f'{fault}_{name.replace(" ", "_")}'
            if fault == 'hog':
                with Hog():
                    cells = row(fly(Flight(tmp, new_domain(), label), path, aug))
            elif fault == 'kill':
                weights = tmp / f'{label}.json'
                args = aug + ['-p', f'weights_file:={weights}']

                def kill(f, args=args):
                    f.wait_flight_time(8.0, 120.0)
                    f.kill('augmenter')
                    f.wait_flight_time(12.0, 120.0)
                    f.start_augmenter(*args)

                cells = row(fly(Flight(tmp, new_domain(), label), path, args, kill, HOVER),
                            8.0, 12.0)
            else:
                pair = VethPair(str(new_domain()))
                pair.create()
                try:
                    netns = {n: pair.ns[0] for n in ('recorder', 'watch', 'plant', 'baseline')}
                    netns['augmenter'] = pair.ns[1]

                    def cut(f):
                        f.wait_flight_time(9.0, 120.0)
                        pair.down()
                        f.wait_flight_time(11.0, 120.0)
                        pair.up()

                    cells = row(fly(Flight(tmp, new_domain(), label, netns, dict(NETNS_ENV)),
                                    path, aug, cut, HOVER), 9.0, 11.0)
                finally:
                    pair.delete()
            print(f'| {name} | ' + ' | '.join(cells) + ' |', flush=True)
    print(f'\nflights in {tmp}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
