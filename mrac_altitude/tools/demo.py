"""
The main job: fly the thesis experiment over ROS 2 and write a report.

Two lockstep flights of the thesis scenario, the adaptive term off and then on,
each with plant, baseline, augmenter and recorder as separate processes over
DDS; then the analyser on both bags.  Writes OUT/ (default demo_output/):
bags, figures, metrics.json and report.md with a side-by-side table.

    python -m mrac_altitude.demo [--out demo_output] [--scenario FILE]

Two runs rather than one run with a live switch: the thesis compares the two
responses to the same mass change and 50 N step, which a mid-flight switch
cannot show (the switch itself is covered by the tests and by
``ros2 param set /augmenter adaptation_enabled false`` in the README).
"""

import argparse
import os
from pathlib import Path
import shutil
import sys
import time
from typing import List, Optional

from . import analyze, bringup
from ..io.bags import summarise
from ..ros import topics
from ..ros.paths import share_file


def main(args: Optional[List[str]] = None) -> int:
    """Run both flights and the analysis; returns the exit code."""
    p = argparse.ArgumentParser(prog='demo', description='MRAC-OBA thesis experiment')
    p.add_argument('--out', type=Path, default=Path('demo_output'))
    p.add_argument('--scenario', default=share_file('config', 'scenarios', 'thesis.yaml'))
    ns = p.parse_args(args)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if ns.out.exists():
        print(f'demo: replacing the previous {ns.out}/', file=sys.stderr)
        shutil.rmtree(ns.out)
    ns.out.mkdir(parents=True)
    bags = []
    for mode in ('off', 'on'):
        bag = ns.out / f'bag_adaptation_{mode}'
        print(f'demo: flying {ns.scenario} with adaptation {mode} (lockstep, recording '
              f'{bag})', file=sys.stderr, flush=True)
        start = time.monotonic()
        code = bringup.main(['--lockstep', '--scenario', str(ns.scenario), '--adaptation',
                             mode, '--record', str(bag), '--exit-at-end', '--timeout', '75'])
        if code != 0 or not bag.exists():
            print(f'demo: the flight with adaptation {mode} failed (code {code})',
                  file=sys.stderr)
            return 1
        print(f'demo: flight done in {time.monotonic() - start:.1f} s', file=sys.stderr)
        summary = summarise(bag)
        # One message per sample on every per-sample topic (thrust/total and
        # plant/applied_answer: one per interval, so one fewer); setpoint and
        # adaptation state come on change.
        on_change = (topics.DIAGNOSTICS, topics.SETPOINT, topics.ADAPTATION_ENABLED)
        counts = {t: s.iterated + t.endswith((topics.THRUST_TOTAL, topics.PLANT_APPLIED_ANSWER))
                  for t, s in summary.topics.items() if not t.endswith(on_change)}
        if len(set(counts.values())) > 1:
            print(f'demo: warning: the bag is incomplete: {counts}', file=sys.stderr)
        bags.append(str(bag))
    return analyze.main(bags + ['--out', str(ns.out), '--labels', 'adaptation off',
                                'adaptation on'])


if __name__ == '__main__':
    sys.exit(main())
