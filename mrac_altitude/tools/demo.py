"""
The main job: fly the thesis experiment over ROS 2 and write a report.

Two lockstep flights of the thesis scenario, the adaptive term off and then on,
each with plant, baseline, augmenter and recorder as nodes of one process over
DDS (``bringup --composed``; ``--separate`` runs one process per node); then the
analyser on both bags.  A flight that fails, or a bag that misses samples, stops
the demo with exit code 1 before any analysis.  Writes OUT/ (default demo_output/):
bags, figures, metrics.json and report.md with a side-by-side table.

    python -m mrac_altitude demo [--out demo_output] [--scenario FILE] [--separate]

Two runs rather than one run with a live switch: the thesis compares the two
responses to the same mass change and 50 N step, which a mid-flight switch
cannot show (the switch itself is covered by the tests and by
``ros2 param set /augmenter adaptation_enabled false`` in the README).
"""

import argparse
import os
from pathlib import Path
import sys
import time
from typing import List, Optional

from . import analyze, bringup
from ..core.scenario import load_scenario, ScenarioError
from ..io.bags import summarise
from ..io.outputs import OutputError, StagedOutput
from ..ros import topics
from ..ros.paths import share_file


PER_SAMPLE_TOPICS = (topics.STATE, topics.THRUST_BASELINE, topics.THRUST_ADAPTIVE,
                     topics.THRUST_TOTAL, topics.REFERENCE, topics.DISTURBANCE_ESTIMATE,
                     topics.WEIGHTS, topics.PLANT_MASS, topics.PLANT_DISTURBANCE,
                     topics.PLANT_APPLIED_ANSWER)
"""Topics with one message per sample (thrust/total, plant/applied_answer: per interval)."""
PER_INTERVAL_TOPICS = (topics.THRUST_TOTAL, topics.PLANT_APPLIED_ANSWER)


def incomplete_topics(summary, samples: int) -> str:
    """
    Say which per-sample topics of a bag hold fewer messages than samples flown ('' if none).

    A lockstep retry republishes a sample, so a complete bag can hold more
    messages than samples, never fewer.
    """
    if summary.error:
        return summary.error
    counts = {t.lstrip('/'): s.iterated for t, s in summary.topics.items()}
    short = []
    for topic in PER_SAMPLE_TOPICS:
        need = samples - 1 if topic in PER_INTERVAL_TOPICS else samples
        have = max((n for t, n in counts.items() if t == topic or t.endswith('/' + topic)),
                   default=0)
        if have < need:
            short.append(f'{topic}: {have} of {need}')
    return ', '.join(short)


def main(args: Optional[List[str]] = None) -> int:
    """Run both flights and the analysis; returns the exit code."""
    p = argparse.ArgumentParser(prog='demo', description='MRAC-OBA thesis experiment')
    p.add_argument('--out', type=Path, default=Path('demo_output'))
    p.add_argument('--scenario', default=share_file('config', 'scenarios', 'thesis.yaml'))
    p.add_argument('--separate', action='store_true',
                   help='one process per node instead of the composed loop')
    ns = p.parse_args(args)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # Every check before anything is written: OUT must be new, empty or hold only
    # an earlier demo's output (its marker lists it); only that output is replaced.
    # Everything is built beside OUT and moved into place only when complete.
    try:
        samples = load_scenario(ns.scenario).num_samples
        stage = StagedOutput(ns.out, clean=True)
    except (ScenarioError, OutputError) as exc:
        print(f'demo: error: {exc}', file=sys.stderr)
        return 2
    with stage:
        code = _fly_and_analyze(ns, stage, samples)
        if code == 0:
            if ns.out.exists() and any(ns.out.iterdir()):
                print(f'demo: replacing the previous demo output in {ns.out}/',
                      file=sys.stderr)
            try:
                stage.commit()
            except (OutputError, OSError) as exc:
                print(f'demo: error: cannot move the output into {ns.out}: {exc}',
                      file=sys.stderr)
                return 1
            print(f'demo: output in {ns.out}/', file=sys.stderr)
        return code


def _fly_and_analyze(ns: argparse.Namespace, stage: StagedOutput, samples: int) -> int:
    """Fly both flights into the staged output and analyse them there; the exit code."""
    bags = []
    for mode in ('off', 'on'):
        bag, = stage.claim(f'bag_adaptation_{mode}')
        layout = 'separate processes' if ns.separate else 'composed'
        print(f'demo: flying {ns.scenario} with adaptation {mode} (lockstep, {layout}, '
              f'recording {bag})', file=sys.stderr, flush=True)
        start = time.monotonic()
        code = bringup.main(['--lockstep', '--scenario', str(ns.scenario), '--adaptation',
                             mode, '--record', str(bag), '--exit-at-end', '--timeout', '150']
                            + ([] if ns.separate else ['--composed']))
        if code != 0 or not bag.exists():
            print(f'demo: the flight with adaptation {mode} failed (code {code})',
                  file=sys.stderr)
            return 1
        print(f'demo: flight done in {time.monotonic() - start:.1f} s', file=sys.stderr)
        missing = incomplete_topics(summarise(bag), samples)
        if missing:
            print(f'demo: the bag of the flight with adaptation {mode} is incomplete '
                  f'({missing}; {samples} samples flown); not analysing it', file=sys.stderr)
            return 1
        bags.append(str(bag))
    # Analysed in place, the bags named relative to the output (it moves after this).
    cwd = os.getcwd()
    os.chdir(stage.path)
    try:
        return analyze.main([Path(b).name for b in bags]
                            + ['--out', str(stage.path), '--labels', 'adaptation off',
                               'adaptation on'])
    finally:
        os.chdir(cwd)


if __name__ == '__main__':
    sys.exit(main())
