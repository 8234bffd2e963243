"""
Delay sweep, 10-minute noisy hover and delay margins of the robust MRAC-OBA.

    python bench/robust_law.py [--hover-minutes 10] [--out FILE.md]

Offline and deterministic.  The delay sweep flies the thesis scenario with both
answers applied d samples late (the scenario's faults adaptive_delay and
baseline_delay, core.simulation) for the baseline alone, the thesis's law as
printed and the new default, and prints the peak deviation after the 50 N step
('diverged' when the last 2 s do not stay within 1 cm).  The hover is at 1 m,
mass 1.6 kg, noise 5 mm and 0.02 m/s, Gamma 1e4 I and 1e5 I, and the default for the
new law (test/core/hover_loop.py, the same core objects with the constant-mass plant
in closed form).  The margins come
from core/margins.py (the loop linearised at hover).
"""

import argparse
import dataclasses
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test' / 'core'))

from hover_loop import noisy_hover  # noqa: E402, I100
from mrac_altitude.core.augmenter import (DEFAULT_GAMMA, MracObaAugmenter,  # noqa: E402, I100
                                          RobustConfig)
from mrac_altitude.core.design import make_design  # noqa: E402
from mrac_altitude.core.margins import robust_report  # noqa: E402
from mrac_altitude.core.scenario import Faults, load_scenario  # noqa: E402
from mrac_altitude.core.simulation import simulate  # noqa: E402
import numpy as np  # noqa: E402
from robustness import gamma_label  # noqa: E402, I100  (bench/robustness.py)

LAWS = {
    'baseline alone': None,
    "thesis's law": lambda: MracObaAugmenter(make_design(), robust=RobustConfig.thesis()),
    'new default': lambda: MracObaAugmenter(make_design()),
}


def cell(r) -> str:
    """Peak deviation after the step (mm), or 'diverged' (last 2 s not within 1 cm)."""
    err = r.x[:, 0] - r.setpoint_z
    if not (np.all(np.isfinite(err)) and np.max(np.abs(err[r.t >= r.t[-1] - 2.0])) < 0.01):
        return 'diverged'
    return f'{1000 * np.max(np.abs(err[r.t >= 10.0])):.2f}'


def delay_table(rate: float, delays) -> str:
    """Markdown table of peak deviation per delay, one row per law."""
    thesis = load_scenario(ROOT / 'config' / 'scenarios' / 'thesis.yaml')
    lines = [f'### {rate:g} Hz, both answers d samples late', '',
             '| law | ' + ' | '.join(str(d) for d in delays) + ' |',
             '|---|' + '---|' * len(delays)]
    for name, make in LAWS.items():
        row = []
        for d in delays:
            sc = dataclasses.replace(thesis, rate_hz=rate, adaptation=make is not None,
                                     faults=Faults(adaptive_delay=d / rate,
                                                   baseline_delay=d / rate))
            with np.errstate(all='ignore'):
                row.append(cell(simulate(sc, augmenter=make() if make else None)))
        lines.append(f'| {name} | ' + ' | '.join(row) + ' |')
    return '\n'.join(lines) + '\n'


def hover_table(minutes: float) -> str:
    """Markdown table of |What| in the noisy hover."""
    marks = [t for t in (10.0, 60.0, 300.0, 600.0) if t <= 60.0 * minutes]
    lines = ['### Noisy hover (1 m, 1.6 kg, noise 5 mm and 0.02 m/s): |What|', '',
             '| law | Gamma | ' + ' | '.join(f'{t:g} s' for t in marks)
             + ' | max \\|u_a\\| (N) | max \\|z - 1 m\\| (mm) |',
             '|---|---|' + '---|' * (len(marks) + 2)]
    for name in ("thesis's law", 'new default'):
        gammas = (1e4, 1e5) if name == "thesis's law" else (1e4, DEFAULT_GAMMA[0], 1e5)
        for g in gammas:
            robust = RobustConfig.thesis() if name == "thesis's law" else RobustConfig()
            with np.errstate(all='ignore'):
                r = noisy_hover(MracObaAugmenter(make_design(), gamma=[g] * 5, robust=robust),
                                60.0 * minutes, checkpoints=marks)
            lines.append(f'| {name} | {gamma_label(g)} | '
                         + ' | '.join(f'{r["norm"].get(t, float("nan")):.3g}' for t in marks)
                         + f' | {r["max_u_a"]:.3g} | {1000 * r["max_dev"]:.3g} |')
    return '\n'.join(lines) + '\n'


def main() -> None:
    """Run everything and print (and optionally write) the markdown."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--hover-minutes', type=float, default=10.0)
    p.add_argument('--out', type=Path, default=None)
    ns = p.parse_args()
    start = time.monotonic()
    parts = ['# Robust MRAC-OBA: delay, drift and margins', '',
             'Command: `python bench/robust_law.py` (offline, deterministic).', '',
             '```', robust_report(make_design(), 250.0),
             '\n'.join(robust_report(make_design(), 50.0).splitlines()[-4:]), '```', '',
             delay_table(250.0, range(13)), delay_table(50.0, range(4)),
             hover_table(ns.hover_minutes),
             f'Run time: {time.monotonic() - start:.0f} s.', '']
    text = '\n'.join(parts)
    print(text)
    if ns.out:
        ns.out.write_text(text)


if __name__ == '__main__':
    main()
