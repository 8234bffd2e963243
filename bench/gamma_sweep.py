"""
Stability and disturbance rejection of the sampled MRAC-OBA over rate and Gamma.

    python bench/gamma_sweep.py [--out docs/GAMMA_SWEEP.md]

Runs the thesis scenario offline (core.simulation) for each rate and Gamma = g I,
with the nominal mass profile and with one ending 34 % below nominal, and reports
the peak altitude deviation after the 50 N step, or 'unstable' when the run does
not settle.  Also runs the two simplest alternatives the core's docstring argues
against (forward Euler for observer and weights; the plain zero-order hold of y),
so the choice is measured, not asserted.
"""

import argparse
import dataclasses
from pathlib import Path
import time

from mrac_altitude.core import augmenter as aug
from mrac_altitude.core.design import make_design
from mrac_altitude.core.scenario import load_scenario, Profile
from mrac_altitude.core.simulation import simulate
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RATES = (50.0, 100.0, 250.0, 1000.0)
GAMMAS = (1e3, 3e3, 1e4, 1e5, 1e6, 1e8, 1e10)


def verdict(result) -> str:
    """Peak deviation after the step in mm, or 'unstable'."""
    if not np.all(np.isfinite(result.x)):
        return 'unstable'
    tail = result.t >= result.t[-1] - 2.0
    if (np.max(np.abs(result.x[tail, 0] - result.setpoint_z[tail])) > 2e-3
            or np.ptp(result.thrust_adaptive[tail]) > 0.5):
        return 'unstable'
    after = result.t >= 10.0
    return f'{1000 * np.max(np.abs(result.x[after, 0] - result.setpoint_z[after])):.2f}'


class _EulerAugmenter(aug.MracObaAugmenter):
    """Forward Euler for observer and weights, one sample of delay (for comparison only)."""

    def step(self, y_ned, thrust_baseline_ned, dt):
        y = np.asarray(y_ned, float)
        f = aug.regressor(y, thrust_baseline_ned)
        if self._x_ref is None:
            self._x_ref = y.copy()
            self._e = np.zeros(2)
            self._f = f
        else:
            d = self.design
            if self.enabled:
                self.weights = self.weights + dt * self.gamma * self._f * float(
                    self._e @ self._pbo)
            xdot = (d.error_matrix @ self._x_ref + d.Br.ravel() * self._last_u_b
                    + d.L @ self._last_y)
            self._x_ref = self._x_ref + dt * xdot
        self._e = y - self._x_ref
        self._f = f
        self._last_y, self._last_u_b = y, float(thrust_baseline_ned)
        matched = float(self.weights @ f)
        return aug.AugmenterOutput(self._x_ref.copy(), self._e.copy(), self.weights.copy(),
                                   -matched if self.enabled else 0.0, matched,
                                   self.enabled, 0.0)


class _ZohAugmenter(aug.MracObaAugmenter):
    """The package's scheme but y held constant between samples (for comparison only)."""

    def _discrete(self, dt):
        d = super()._discrete(dt)
        return dataclasses.replace(d, g_y1=np.zeros_like(d.g_y1))


def run_table(scenario, augmenter_cls=aug.MracObaAugmenter) -> dict:
    """Verdicts per (rate, gamma)."""
    table = {}
    for rate in RATES:
        for g in GAMMAS:
            with np.errstate(all='ignore'):
                r = simulate(dataclasses.replace(scenario, rate_hz=rate),
                             augmenter=augmenter_cls(make_design(), gamma=[g] * 5))
            table[(rate, g)] = verdict(r)
    return table


def markdown(title: str, table: dict) -> str:
    """One markdown table: rows Gamma, columns rates."""
    lines = [f'### {title}', '', '| Gamma | ' + ' | '.join(f'{r:g} Hz' for r in RATES) + ' |',
             '|---|' + '---|' * len(RATES)]
    for g in GAMMAS:
        lines.append(f'| {g:.0e} I | ' + ' | '.join(table[(r, g)] for r in RATES) + ' |')
    return '\n'.join(lines) + '\n'


def main() -> None:
    """Run the sweep and write the markdown report."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    p.add_argument('--out', type=Path, default=ROOT / 'docs' / 'GAMMA_SWEEP.md')
    ns = p.parse_args()
    start = time.monotonic()
    thesis = load_scenario(ROOT / 'config' / 'scenarios' / 'thesis.yaml')
    light = dataclasses.replace(thesis, mass=Profile([0.0, 5.0, 7.0], [1.51, 1.51, 1.0]))
    baseline = {r: verdict(simulate(dataclasses.replace(thesis, rate_hz=r, adaptation=False)))
                for r in RATES}
    parts = [
        '# Gamma sweep of the sampled MRAC-OBA', '',
        'Peak altitude deviation (mm) after the 50 N step of the thesis scenario, or',
        "'unstable' (not settled within 2 mm, or u_a still moving, in the last 2 s).",
        'Command: `python bench/gamma_sweep.py` (offline, deterministic).', '',
        'Baseline alone: ' + ', '.join(f'{r:g} Hz {v} mm' for r, v in baseline.items()), '',
        markdown('The package: exact sampled observer, semi-implicit normalised update',
                 run_table(thesis)),
        markdown('The package, mass ending at 1.0 kg (34 % below nominal)', run_table(light)),
        markdown('For comparison: y held constant between samples, mass ending at 1.0 kg',
                 run_table(light, _ZohAugmenter)),
        markdown('For comparison: forward Euler for observer and weights', run_table(
            thesis, _EulerAugmenter)),
        f'Run time: {time.monotonic() - start:.0f} s.', '',
    ]
    ns.out.write_text('\n'.join(parts))
    print('\n'.join(parts))


if __name__ == '__main__':
    main()
