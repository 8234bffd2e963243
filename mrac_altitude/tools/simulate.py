"""
Offline simulator command: a scenario in closed loop, to CSV and an optional plot.

    python -m mrac_altitude simulate SCENARIO.yaml --csv OUT.csv \
        [--adaptation on|off] [--plot OUT.png]

Also ``ros2 run mrac_altitude simulate ...``.  Exit code 2 on bad input (a bad
scenario, too many samples to hold in memory, an output path that cannot be
used: an existing file is not overwritten without ``--force``), 1 when an
output could not be written; one line on stderr, no traceback.
"""

import argparse
import dataclasses
from pathlib import Path
import sys
from typing import List, Optional

from ..core.analysis import analyse_flight
from ..core.augmenter import DEFAULT_GAMMA
from ..core.design import make_design
from ..core.frames import simulation_to_enu
from ..core.margins import robust_report
from ..core.scenario import load_scenario, ScenarioError
from ..core.simulation import LoopConfig, simulate
from ..io.csvlog import write_csv
from ..io.outputs import check_output_file, OutputError, staged_file

MAX_SAMPLES = 2_000_000
"""Most samples one run holds in memory (about 0.5 kB each with the CSV columns)."""
MAX_SUBSTEPS = 1000


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface of the simulator."""
    p = argparse.ArgumentParser(prog='simulate', description=__doc__.split('\n')[0])
    p.add_argument('scenario', type=Path, help='scenario YAML (ENU)')
    p.add_argument('--csv', type=Path, required=True, help='output CSV, one row per sample')
    p.add_argument('--adaptation', choices=('on', 'off'),
                   help="override the scenario's 'adaptation'")
    p.add_argument('--plot', type=Path, help='write an overview PNG')
    p.add_argument('--substeps', type=int, default=4,
                   help=f'RK4 substeps per sample (1..{MAX_SUBSTEPS})')
    p.add_argument('--force', action='store_true',
                   help='overwrite existing --csv / --plot files')
    p.add_argument('--design-report', action='store_true',
                   help="print the design report (matrices, the robust law's bounds and the "
                        "delay margins at the scenario's rate) before the run")
    return p


def summary_line(label: str, cols: dict) -> str:
    """One line: peak deviation after each disturbance step and RMS vs reference."""
    segs = analyse_flight(cols)
    peaks = [d['peak_deviation'] for s in segs for d in s['disturbance_steps']]
    peak_txt = ', '.join(f'{1000 * p:.2f} mm' for p in peaks) or 'no disturbance step'
    ref = segs[0]['rms_error_reference'] if segs else float('nan')
    return (f'{label}: peak altitude deviation after disturbance step {peak_txt}; '
            f'RMS(altitude - reference) {1000 * ref:.2f} mm')


def _error(text: str, code: int = 2) -> int:
    print(f'simulate: error: {text}', file=sys.stderr)
    return code


def main(args: Optional[List[str]] = None) -> int:
    """Run the simulator; returns the process exit code."""
    ns = build_parser().parse_args(args)
    if not 1 <= ns.substeps <= MAX_SUBSTEPS:
        return _error(f'--substeps must be within 1..{MAX_SUBSTEPS}, got {ns.substeps}')
    try:
        scenario = load_scenario(ns.scenario)
        for out in [ns.csv] + ([ns.plot] if ns.plot else []):
            check_output_file(out, ns.force)
    except (ScenarioError, OutputError) as exc:
        return _error(str(exc))
    if ns.plot and ns.plot.resolve() == ns.csv.resolve():
        return _error('--csv and --plot name the same file')
    needed = scenario.duration * scenario.rate_hz + 1.0       # float: may exceed any int64
    if needed > MAX_SAMPLES:
        count = scenario.num_samples if needed < 1e18 else f'{needed:.3g}'
        return _error(f'{ns.scenario}: duration {scenario.duration:g} s at '
                      f'{scenario.rate_hz:g} Hz needs {count} samples; '
                      f'one run holds at most {MAX_SAMPLES} (shorten duration or lower rate_hz)')
    if ns.adaptation is not None:
        scenario = dataclasses.replace(scenario, adaptation=ns.adaptation == 'on')
    if ns.design_report:
        design = make_design()
        print(design.report())
        print(robust_report(design, scenario.rate_hz, scenario.gamma or DEFAULT_GAMMA))
    try:
        result = simulate(scenario, loop=LoopConfig(substeps=ns.substeps))
    except MemoryError:
        return _error(f'not enough memory for {scenario.num_samples} samples', 1)
    cols = simulation_to_enu(result)
    label = 'adaptation on' if result.adaptation_enabled.any() else 'adaptation off'
    try:
        # Each file appears whole or not at all (written beside it, then renamed).
        with staged_file(ns.csv) as tmp:
            write_csv(cols, tmp)
        if ns.plot:
            from .plots import overview_figure
            with staged_file(ns.plot) as tmp:
                overview_figure({label: cols}, tmp)
    except OSError as exc:
        return _error(f'could not write {exc.filename or ns.csv}: {exc.strerror or exc}', 1)
    print(f'wrote {ns.csv} ({len(result.t)} samples at {scenario.rate_hz:g} Hz)')
    print(summary_line(label, cols))
    return 0


if __name__ == '__main__':
    sys.exit(main())
