"""
Analyse recorded flights: metrics per flight and segment, report and figures.

    python -m mrac_altitude analyze BAG_OR_CSV [BAG_OR_CSV ...] [--out DIR]
        [--disturbance-times T [T ...]] [--labels L [L ...]]

Reads rosbag2 bags (folders or single .mcap/.db3 files) and the simulator's
CSVs, runs ``core.analysis.analyse_flight`` on each, prints a metrics table and
writes DIR/metrics.json, DIR/report.md and the figures.  Exit code 2 when an
input cannot be used (the message lists what a bag holds).  A bag whose
recording was never closed (recorder killed) is refused with the ``recover``
command to run; with ``--recover`` it is recovered into DIR/recovered/ (the
original is only read) and that copy is analysed.  Exit code 2 also when
labels repeat, or when DIR holds files this package did not write
(io/outputs.py: DIR must be new, empty or hold only earlier output); 1 when
the output could not be written.  One line per problem on stderr, no traceback.
"""

import argparse
import json
import math
from pathlib import Path
import sys
from typing import Dict, List, Optional, Sequence, Tuple

from ..core.analysis import analyse_flight
from ..io.bags import BagError, BagNeedsRecovery
from ..io.csvlog import CsvFormatError, read_csv
from ..io.flight import load_flight
from ..io.outputs import OutputError, StagedOutput
from ..io.recovery import recover_bag, RecoveryError
from ..ros.topics import SETPOINT, THRUST_BASELINE

REQUIRED_BAG_TOPICS = (SETPOINT, THRUST_BASELINE)
"""Besides the state: the topics without which a bag cannot be analysed."""
PROGRESS_MIN_MESSAGES = 2000
"""Bags with at least this many messages to read report progress on stderr."""


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface of the analyser."""
    p = argparse.ArgumentParser(prog='analyze', description=__doc__.split('\n')[1])
    p.add_argument('inputs', nargs='+', type=Path, metavar='BAG_OR_CSV',
                   help='rosbag2 folder, .mcap, .db3 or simulator .csv')
    p.add_argument('--out', type=Path, default=Path('analysis'),
                   help='output directory (default: ./analysis)')
    p.add_argument('--disturbance-times', type=float, nargs='+', metavar='T',
                   help='disturbance step times (s); default: from the disturbance column')
    p.add_argument('--labels', nargs='+', metavar='L', help='one label per input')
    p.add_argument('--reference-model', choices=('thesis', 'nominal'), default='thesis',
                   help="the flight's reference model, for the true matched uncertainty of a "
                        "bag: 'thesis' (the shipped parameter file, default) or 'nominal' "
                        "(the nodes' own defaults)")
    p.add_argument('--recover', action='store_true',
                   help='recover bags whose recording was never closed into DIR/recovered/ '
                        'and analyse the recovered copies')
    return p


class _Progress:
    """Print a percentage line on stderr every 10 % of a long bag."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.next_pct = 10

    def __call__(self, done: int, total: int) -> None:
        if total < PROGRESS_MIN_MESSAGES:
            return
        pct = 100 * done // total
        while self.next_pct <= min(pct, 100):
            print(f'analyze: {self.name}: {self.next_pct} %', file=sys.stderr, flush=True)
            self.next_pct += 10


def load_input(path: Path, reference_model: str = 'thesis') -> Tuple[str, Dict]:
    """Return ('csv'|'bag', columns); raises CsvFormatError or BagError."""
    if path.suffix == '.csv':
        return 'csv', read_csv(path)
    return 'bag', load_flight(path, progress=_Progress(path.name), require=REQUIRED_BAG_TOPICS,
                              reference_model=reference_model)


def load_recovered(path: Path, out_dir: Path, reference_model: str = 'thesis'
                   ) -> Tuple[str, Dict]:
    """Recover a crashed bag into out_dir/<name>_recovered and load that copy."""
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = path.name if path.is_dir() else path.stem
    target = out_dir / f'{stem}_recovered'
    k = 2
    while target.exists():
        target = out_dir / f'{stem}_recovered_{k}'
        k += 1
    report = recover_bag(path, target)
    print(f'analyze: {path}: ' + report.text(), file=sys.stderr)
    return load_input(target, reference_model)


def _num(x: Optional[float], scale: float = 1.0, fmt: str = '.3f') -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return '-'
    return format(x * scale, fmt)


def table_rows(flights: Sequence[Tuple[str, List[Dict]]]) -> Tuple[List[str], List[List[str]]]:
    """Side-by-side table: one column per flight segment, one row per metric."""
    columns = [(label, seg) for label, segs in flights for seg in segs]
    header = ['metric'] + [f"{label} #{s['segment']} ({'on' if s['adaptation'] else 'off'})"
                           for label, s in columns]
    rows: List[List[str]] = []

    def add(name: str, get) -> None:
        rows.append([name] + [get(s) for _, s in columns])

    add('segment (s)', lambda s: f"{s['t_start']:.2f}-{s['t_end']:.2f}")
    add('adaptation', lambda s: 'on' if s['adaptation'] else 'off')

    def nth(events: str, j: int):
        """Cell getter for field ``key`` of the j-th entry of a segment's ``events``."""
        def field(key, scale=1.0, fmt='.3f'):
            def get(s):
                if j >= len(s[events]):
                    return ''
                event = s[events][j]
                if event.get('too_short') and event[key] is None:
                    return 'n/a'
                return _num(event[key], scale, fmt)
            return get
        return field

    n_sp = max((len(s['setpoint_steps']) for _, s in columns), default=0)
    for j in range(n_sp):
        step = nth('setpoint_steps', j)
        add(f'setpoint step {j + 1}: t (s)', step('t_step', fmt='.2f'))
        add(f'setpoint step {j + 1}: from (m)', step('initial'))
        add(f'setpoint step {j + 1}: to (m)', step('final'))
        add(f'setpoint step {j + 1}: rise time 10-90 % (s)', step('rise_time'))
        add(f'setpoint step {j + 1}: overshoot (%)', step('overshoot_pct', fmt='.2f'))
        add(f'setpoint step {j + 1}: settling time 2 % (s)', step('settling_time'))
        add(f'setpoint step {j + 1}: steady-state error (mm)',
            step('steady_state_error', 1000.0, '.2f'))
    n_d = max((len(s['disturbance_steps']) for _, s in columns), default=0)
    for j in range(n_d):
        dist = nth('disturbance_steps', j)
        add(f'disturbance step {j + 1}: t (s)', dist('t_step', fmt='.2f'))
        add(f'disturbance step {j + 1}: peak deviation (mm)',
            dist('peak_deviation', 1000.0, '.2f'))
        add(f'disturbance step {j + 1}: recovery time 2 cm (s)', dist('recovery_time'))
    add('RMS error vs setpoint (mm)', lambda s: _num(s['rms_error_setpoint'], 1000.0, '.2f'))
    add('RMS error vs reference model (mm)',
        lambda s: _num(s['rms_error_reference'], 1000.0, '.2f'))
    add('RMS u_a (N)', lambda s: _num(s['rms_thrust_adaptive']))
    add('peak |u_a| (N)', lambda s: _num(s['peak_thrust_adaptive']))
    add('final estimated matched uncertainty (N)',
        lambda s: _num(s['final_matched_uncertainty_estimate']))
    add('final true matched uncertainty (N)',
        lambda s: _num(s['final_matched_uncertainty_true']))
    return header, rows


def format_text(header: List[str], rows: List[List[str]]) -> str:
    """Aligned plain-text table."""
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    fmt = '  '.join(f'{{:{"<" if i == 0 else ">"}{w}}}' for i, w in enumerate(widths))
    return '\n'.join(fmt.format(*r) for r in [header] + rows)


def format_markdown(header: List[str], rows: List[List[str]]) -> str:
    """Markdown table."""
    lines = ['| ' + ' | '.join(header) + ' |',
             '|' + '|'.join(['---'] + ['---:'] * (len(header) - 1)) + '|']
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines)


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def _labels(inputs: Sequence[Path], given: Optional[Sequence[str]]) -> List[str]:
    if given:
        return list(given)
    names = [p.stem if p.suffix in ('.csv', '.mcap', '.db3') else p.name for p in inputs]
    return [n if names.count(n) == 1 else f'{n} [{i + 1}]' for i, n in enumerate(names)]


def _write_outputs(ns, stage, labels, kinds, flights, results, header, rows) -> list:
    """Write metrics.json, report.md and the figures into the staged --out; figure paths."""
    from . import plots
    out = stage.path
    stage.claim('metrics.json', 'report.md', 'overview.png',
                *(f'fig_{name}.png' for name in plots.PANELS))
    figures = plots.thesis_figures(flights, out)
    figures.append(plots.overview_figure(flights, out / 'overview.png'))
    doc = {
        'inputs': [{'label': label, 'path': str(path), 'kind': kinds[label]}
                   for label, path in zip(labels, ns.inputs)],
        'disturbance_times': ns.disturbance_times,
        'flights': [{'label': label, 'segments': segs} for label, segs in results],
    }
    (out / 'metrics.json').write_text(json.dumps(_json_safe(doc), indent=2) + '\n')
    md = ['# Flight analysis', '',
          'Inputs: ' + ', '.join(f'`{p}` ({label})' for label, p in zip(labels, ns.inputs)),
          '', 'One column per flight and segment of constant adaptation state '
          '(#index, adaptation on/off).', '', format_markdown(header, rows), '',
          '## Figures', '']
    md += [f'![{p.stem}]({p.name})\n' for p in figures]
    (out / 'report.md').write_text('\n'.join(md))
    return figures


def main(args: Optional[List[str]] = None) -> int:
    """Run the analyser; returns the process exit code."""
    ns = build_parser().parse_args(args)
    if ns.labels is not None and len(ns.labels) != len(ns.inputs):
        print(f'analyze: error: {len(ns.labels)} labels for {len(ns.inputs)} inputs',
              file=sys.stderr)
        return 2
    labels = _labels(ns.inputs, ns.labels)
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        print(f'analyze: error: label(s) {", ".join(repeated)} given to more than one input; '
              'each flight needs its own label', file=sys.stderr)
        return 2
    try:
        with StagedOutput(ns.out) as stage:     # the io/outputs.py rule; whole or nothing
            return _analyze(ns, stage, labels)
    except OutputError as exc:
        print(f'analyze: error: --out {exc}', file=sys.stderr)
        return 2


def _analyze(ns, stage: StagedOutput, labels: List[str]) -> int:
    flights = {}
    kinds = {}
    errors = []
    for label, path in zip(labels, ns.inputs):
        try:
            kinds[label], flights[label] = load_input(path, ns.reference_model)
        except BagNeedsRecovery as exc:
            if not ns.recover:
                errors.append(str(exc))
                continue
            try:
                recovered, = stage.claim('recovered')
                kinds[label], flights[label] = load_recovered(path, recovered,
                                                              ns.reference_model)
            except (BagError, RecoveryError, OSError) as exc2:
                errors.append(f'{path}: recovery failed: {exc2}')
        except (BagError, CsvFormatError) as exc:
            errors.append(str(exc))
    if errors:
        for e in errors:
            print(f'analyze: error: {e}', file=sys.stderr)
        return 2

    results = [(label, analyse_flight(cols, ns.disturbance_times))
               for label, cols in flights.items()]
    header, rows = table_rows(results)
    print(format_text(header, rows))

    try:
        figures = _write_outputs(ns, stage, labels, kinds, flights, results, header, rows)
        stage.commit()
    except OutputError as exc:
        print(f'analyze: error: --out {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'analyze: error: could not write {exc.filename or ns.out}: '
              f'{exc.strerror or exc}', file=sys.stderr)
        return 1
    out = ns.out
    print(f'wrote {out / "metrics.json"}, {out / "report.md"} and {len(figures)} figures')
    return 0


if __name__ == '__main__':
    sys.exit(main())
