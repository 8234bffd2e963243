"""
Design command: a vehicle spec -> node parameters, a scenario and a design report.

    python -m mrac_altitude design VEHICLE.yaml --out DIR

Also ``ros2 run mrac_altitude design ...``.  Writes into DIR (which must not
exist or be empty; an earlier output is never replaced):

* ``params.yaml``: the plant, baseline and augmenter nodes' parameters
  (``--ros-args --params-file DIR/params.yaml``; the plant flies the scenario);
* ``scenario.yaml``: the nonlinear vehicle scaled to the spec flying the design
  (``python -m mrac_altitude simulate DIR/scenario.yaml --csv F``);
* ``report.txt``: margins over the mass range with and without adaptation, the
  setpoints the thrust range allows, the predicted thrust noise, every choice
  with its reason (also printed).

The spec's keys: ``core.vehicle_design``.  Exit code 2 on bad input (one
line naming the key) or an output directory that cannot be used; nothing is
written then.
"""

import argparse
from pathlib import Path
import sys
from typing import List, Optional

import yaml

from ..core.vehicle_design import design_vehicle, load_vehicle_spec, SpecError
from ..io.outputs import OutputError, StagedOutput

HEADER = ('# Written by `python -m mrac_altitude design` from {spec}; SI, REP-103 ENU.\n'
          '# {what}\n')


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface of the design tool."""
    p = argparse.ArgumentParser(prog='design', description=__doc__.split('\n')[1])
    p.add_argument('spec', type=Path, help='vehicle spec YAML (core.vehicle_design)')
    p.add_argument('--out', type=Path, required=True,
                   help='output directory (new or empty)')
    return p


def _error(text: str) -> int:
    print(f'design: error: {text}', file=sys.stderr)
    return 2


class _Dumper(yaml.SafeDumper):
    """Every value written out (no anchors), as the package's YAML reader requires."""

    def ignore_aliases(self, data) -> bool:
        return True


def _yaml(data: dict) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=99)


def main(args: Optional[List[str]] = None) -> int:
    """Run the design tool; returns the process exit code."""
    ns = build_parser().parse_args(args)
    out = ns.out
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        return _error(f'--out {out}: exists and is not an empty directory; an earlier output '
                      'is never replaced, choose a new directory')
    try:
        stage = StagedOutput(out)
    except OutputError as exc:
        return _error(f'--out {exc}')
    try:
        result = design_vehicle(load_vehicle_spec(ns.spec))
    except SpecError as exc:
        return _error(f'{ns.spec}: {exc}')
    report = result.report()
    with stage:
        params, scenario, text = stage.claim('params.yaml', 'scenario.yaml', 'report.txt')
        scenario_path = str(out.resolve() / 'scenario.yaml')
        params.write_text(HEADER.format(spec=ns.spec.name, what='Node parameters.')
                          + _yaml(result.parameters(scenario_path)), encoding='utf-8')
        scenario.write_text(HEADER.format(spec=ns.spec.name, what='Scenario for simulate.')
                            + _yaml(result.scenario()), encoding='utf-8')
        text.write_text(report + '\n', encoding='utf-8')
        stage.commit()
    print(report)
    print(f'design: wrote {out}/params.yaml, scenario.yaml, report.txt')
    return 0
