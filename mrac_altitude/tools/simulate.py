"""
Offline simulator command: a scenario in closed loop, to CSV and an optional plot.

    python -m mrac_altitude.simulate SCENARIO.yaml --csv OUT.csv \
        [--adaptation on|off] [--plot OUT.png]

Also ``ros2 run mrac_altitude simulate ...``.  Exit code 2 on a bad scenario.
"""

import argparse
import dataclasses
from pathlib import Path
import sys
from typing import List, Optional

from ..core.analysis import analyse_flight
from ..core.frames import simulation_to_enu
from ..core.scenario import load_scenario, ScenarioError
from ..core.simulation import LoopConfig, simulate
from ..io.csvlog import write_csv


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface of the simulator."""
    p = argparse.ArgumentParser(prog='simulate', description=__doc__.split('\n')[0])
    p.add_argument('scenario', type=Path, help='scenario YAML (ENU)')
    p.add_argument('--csv', type=Path, required=True, help='output CSV, one row per sample')
    p.add_argument('--adaptation', choices=('on', 'off'),
                   help="override the scenario's 'adaptation'")
    p.add_argument('--plot', type=Path, help='write an overview PNG')
    p.add_argument('--substeps', type=int, default=4, help='RK4 substeps per sample')
    return p


def summary_line(label: str, cols: dict) -> str:
    """One line: peak deviation after each disturbance step and RMS vs reference."""
    segs = analyse_flight(cols)
    peaks = [d['peak_deviation'] for s in segs for d in s['disturbance_steps']]
    peak_txt = ', '.join(f'{1000 * p:.2f} mm' for p in peaks) or 'no disturbance step'
    ref = segs[0]['rms_error_reference'] if segs else float('nan')
    return (f'{label}: peak altitude deviation after disturbance step {peak_txt}; '
            f'RMS(altitude - reference) {1000 * ref:.2f} mm')


def main(args: Optional[List[str]] = None) -> int:
    """Run the simulator; returns the process exit code."""
    ns = build_parser().parse_args(args)
    try:
        scenario = load_scenario(ns.scenario)
    except ScenarioError as exc:
        print(f'simulate: error: {exc}', file=sys.stderr)
        return 2
    if ns.substeps < 1:
        print('simulate: error: --substeps must be >= 1', file=sys.stderr)
        return 2
    if ns.adaptation is not None:
        scenario = dataclasses.replace(scenario, adaptation=ns.adaptation == 'on')
    result = simulate(scenario, loop=LoopConfig(substeps=ns.substeps))
    cols = simulation_to_enu(result)
    write_csv(cols, ns.csv)
    label = 'adaptation on' if result.adaptation_enabled.any() else 'adaptation off'
    if ns.plot:
        from .plots import overview_figure
        ns.plot.parent.mkdir(parents=True, exist_ok=True)
        overview_figure({label: cols}, ns.plot)
    print(f'wrote {ns.csv} ({len(result.t)} samples at {scenario.rate_hz:g} Hz)')
    print(summary_line(label, cols))
    return 0


if __name__ == '__main__':
    sys.exit(main())
