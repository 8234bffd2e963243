"""
The two tables of docs/CAMPAIGNS.md on the vehicle models (ROS-free, offline ``simulate``).

1. MRAC-OBA on the thesis scenario with the thesis baseline or the cascade (+ state
   filter), on the linear model or the nonlinear vehicle: peak deviations, off / on.
2. No adaptation on the ground: 5 s landed, then a 1 m take-off (nonlinear vehicle).

    PYTHONPATH=. python bench/vehicle_models.py
"""

import dataclasses
from pathlib import Path

from mrac_altitude.core.scenario import parse_scenario
from mrac_altitude.core.simulation import simulate
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
THESIS = yaml.safe_load((ROOT / 'config' / 'scenarios' / 'thesis.yaml').read_text())
SETUPS = {
    'thesis baseline, linear model': {},
    'cascade + state filter, linear model': {'baseline': 'cascade', 'state_filter': {},
                                             'reference_model': 'nominal'},
    'thesis baseline, nonlinear vehicle': {'model': 'nonlinear'},
    'cascade + state filter, nonlinear vehicle': {'model': 'nonlinear', 'baseline': 'cascade',
                                                  'state_filter': {},
                                                  'reference_model': 'nominal'},
}
TAKEOFF = {'duration': 8.0, 'rate_hz': 250.0, 'model': 'nonlinear',
           'setpoint': [[0.0, -0.5], [5.0, -0.5], [5.0, 1.0]],
           'mass': [[0.0, 1.7]], 'disturbance': [[0.0, 0.0]]}
"""As test/core/test_models.py: 5 s on the ground (setpoint below it), then 1 m."""


def run(spec: dict, adaptation: bool):
    """Simulate a scenario mapping with adaptation on or off."""
    with np.errstate(all='ignore'):
        return simulate(dataclasses.replace(parse_scenario(spec), adaptation=adaptation))


def deviation_mm(r) -> np.ndarray:
    """|altitude - setpoint| (mm) per sample, capped at 1e9 mm (a diverged run still prints)."""
    return np.minimum(1000.0 * np.abs(r.x[:, 0] - r.setpoint_z), 1e9)


def models_table() -> str:
    """Table 1: off / on peak deviations for each setup."""
    lines = ['| setup | mass change: peak deviation 5-10 s (mm) | 50 N step: peak deviation '
             'after 10 s (mm) | error at 20 s (mm) | hover thrust std 8-10 s (N) |',
             '|---|---:|---:|---:|---:|']
    for name, keys in SETUPS.items():
        cells = [[], [], [], []]
        for adaptation in (False, True):
            r = run(dict(THESIS, **keys), adaptation)
            dev, t = deviation_mm(r), r.t
            cells[0].append(dev[(t >= 5.0) & (t < 10.0)].max())
            cells[1].append(dev[t >= 10.0].max())
            cells[2].append(dev[-1])
            cells[3].append(np.std(r.thrust_applied[(t >= 8.0) & (t < 10.0)]))
        lines.append(f'| {name} | ' + ' | '.join(
            f'{a:.1f} / {b:.1f}' if i < 3 else f'{a:.2f} / {b:.2f}'
            for i, (a, b) in enumerate(cells)) + ' |')
    return '\n'.join(lines)


def takeoff_table() -> str:
    """Table 2: weights on the ground and the take-off with and without the land detector."""
    lines = ['| baseline | land detector | max \\|What\\| on the ground | take-off thrust '
             'asked, peak (N), on / off | altitude at 8 s (m) |', '|---|---|---:|---:|---:|']
    for baseline in ('cascade', 'thesis'):
        for detector in (True, False):
            spec = dict(TAKEOFF, baseline=baseline,
                        **({} if detector else {'land_detector': False}))
            runs = {a: run(spec, a) for a in (True, False)}
            sc = parse_scenario(spec)
            v = sc.models.vehicle
            on = runs[True]
            ground, takeoff = on.t < 5.0, on.t >= 5.0
            peaks = [np.clip(-(r.thrust_baseline + r.thrust_adaptive), v.thrust_min_up,
                             v.thrust_max_up)[takeoff].max() for r in (runs[True], runs[False])]
            lines.append(f'| {baseline} | {"on" if detector else "off"} | '
                         f'{np.abs(on.weights[ground]).max():.2f} | '
                         f'{peaks[0]:.2f} / {peaks[1]:.2f} | {-on.x[-1, 0]:.3f} |')
    return '\n'.join(lines)


def main() -> None:
    """Print both tables (markdown)."""
    print(models_table())
    print()
    print(takeoff_table())


if __name__ == '__main__':
    main()
